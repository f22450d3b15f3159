"""
Dissertation tables 4.1 and 4.6: proportional and feedforward control
=====================================================================

The shipped study ``ex4_1_wind.toml``: the SDOF structure with its mass damper under
the Ex. 4.1 wind, passive, proportional feedback of the structure's displacement
(``u = +15 zs``, kip/in) and feedforward of the measured wind force (``u = 0.12 f``).
The table prints our value beside the dissertation's and the relative difference.
Its passive row does not reproduce (see ``studies/README.md``: the same model gives a
3.45 in peak, the dissertation prints 4.63 in).
"""

# %%
from reatool.cli.examples import example_path
from reatool.report.plots import plot_displacement, plot_stroke
from reatool.report.tables import metrics_table
from reatool.study import load_study, run_study

study = load_study(example_path("studies/ex4_1_wind.toml"))
runs = run_study(study)
print(metrics_table(study, runs))

# %%
# The figures ``reatool run`` writes, here returned as Figures.
figures = [plot_displacement(runs, study.plant, study.display_units),
           plot_stroke(runs, study.plant, study.display_units)]
