"""
A parameter sweep: the proportional gain (Ex. 4.1, Figs. 4.9–4.11)
==================================================================

``studies/sweep_ex4_1_gain.toml`` sweeps the gain ``K`` of ``u = +K zs`` over twelve
values (the full 100 s runs; each point is a study of its own, run here in this
process).  ``reatool sweep`` does the same from the command line (``--workers N`` for
processes, ``--scheduler ADDRESS`` for a Dask cluster); ``rt.run_sweep`` returns the
tidy table.  The dissertation: increasing the gain above about 7 brings no significant
reduction of the peak displacement, which grows again beyond about 50, while force and
stroke grow with the gain.
"""

# %%
import matplotlib.pyplot as plt

import reatool as rt
from reatool.cli.examples import example_path

study = rt.load_study(example_path("studies/sweep_ex4_1_gain.toml"))
df = rt.run_sweep(study)
print(df.head(8).to_string())

# %%
# One row per point, controller and metric (SI).  Pivot the peaks against the gain.
peaks = df[df.metric.isin(["floor1.disp.peak", "tmd.stroke.peak", "tmd.force.peak"])]
table = peaks.pivot_table(index="controller.P.gain", columns="metric", values="value")
units = study.display_units                    # the model file's: in, kip
table[["floor1.disp.peak", "tmd.stroke.peak"]] /= units.scale("length")
table["tmd.force.peak"] /= units.scale("force")
print(table.round(3).to_string())

fig, axes = plt.subplots(1, 3, figsize=(10, 3))
for ax, (col, label) in zip(axes, [("floor1.disp.peak", "peak displacement [in]"),
                                   ("tmd.force.peak", "peak force [kip]"),
                                   ("tmd.stroke.peak", "peak stroke [in]")], strict=True):
    ax.semilogx(table.index, table[col], "o-")
    ax.set_xlabel("gain K [kip/in]")
    ax.set_title(label, fontsize="medium")
    ax.grid(True, alpha=0.3)
fig.tight_layout()
