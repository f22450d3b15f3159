"""sphinx-gallery helpers: an image scraper for the figures a gallery script holds, and
the order of the gallery's examples.

reatool's plot functions return a matplotlib ``Figure`` made without pyplot (no global
state, see ``reatool.report.figure``), so sphinx-gallery's matplotlib scraper, which
collects pyplot's open figures, does not see them.  This scraper shows every ``Figure``
that a code block left in a variable of the script (or in a list or tuple of them), once,
in the order the variables were made.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ORDER", "figure_variables", "gallery_order"]

_SHOWN = "_reatool_gallery_shown"

ORDER = ("plot_quickstart.py", "plot_seed_tables.py", "plot_sweep_gain.py",
         "plot_sensitivity.py", "plot_mpc_generation.py")
"""Examples in reading order; others follow by file name."""


def gallery_order(filename: str) -> tuple[int, str]:
    """Sort key of ``within_subsection_order``: :data:`ORDER`, then by file name."""
    name = Path(filename).name
    return (ORDER.index(name) if name in ORDER else len(ORDER), name)


def figure_variables(block, block_vars, gallery_conf, **kwargs):
    """Save the script's new, not-pyplot figures and return their reST."""
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    pyplot = {id(plt.figure(n)) for n in plt.get_fignums()}
    paths = []
    for value in list(block_vars["example_globals"].values()):
        for fig in value if isinstance(value, list | tuple) else (value,):
            if (isinstance(fig, Figure) and id(fig) not in pyplot
                    and not getattr(fig, _SHOWN, False)):
                path = next(block_vars["image_path_iterator"])
                if fig.canvas is None or not hasattr(fig.canvas, "print_png"):
                    FigureCanvasAgg(fig)
                fig.savefig(path, dpi=90, bbox_inches="tight")
                setattr(fig, _SHOWN, True)
                paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])
