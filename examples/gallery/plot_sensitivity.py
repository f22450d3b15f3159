"""
Which numbers matter: a sensitivity ranking by AD
=================================================

``studies/sensitivity_sdof.toml``: derivatives of the RMS displacement of the SDOF
structure with respect to its model and controller parameters, by algorithmic
differentiation through the whole sampled run (the exact discretisation is rebuilt as
a function of the parameters, and the LQR is redesigned with the model).  Elasticities
``(P/J)·dJ/dP`` rank them: a 1 % change of the parameter changes the metric by that
many per cent.  A shortened run (20 s instead of 100 s) keeps the build quick.
"""

# %%
import tomllib

import reatool as rt
from reatool.cli.examples import example_path
from reatool.report.sensitivity_plots import plot_elasticities, sensitivity_table
from reatool.study import study_from_dict

path = example_path("studies/sensitivity_sdof.toml")
data = tomllib.loads(path.read_text())
data["duration"] = 20.0
study = study_from_dict(data, path)

runs = rt.sensitivities(study, wrt=data["sensitivity"]["wrt"],
                        metrics=["floor1.disp.rms", "tmd.stroke.rms"],
                        controllers=["P", "LQ"])
print(sensitivity_table(runs))

# %%
# The largest elasticities first.
for r in runs[:1]:
    for p, _value, _grad, elasticity in r.ranked()[:4]:
        print(f"{r.controller} {r.metric}: {p:<28} elasticity {elasticity:+.3f}")
fig = plot_elasticities(runs)
