"""
MPC with power, generation-only and storage limits
==================================================

``studies/mpc_generation.toml``: one MPC (the weights of Ex. 5.1, a 2 s horizon, a
20 kip force limit) with and without a 5 kW power limit, restricted to generation
(force × stroke velocity ≤ 0: a purely regenerative actuator), and drawing from a
50 kJ store, beside the dissertation's 2-quadrant generation mode.  Shortened to 20 s
of the 100 s study.  The table adds the solver's times and the samples where a hard
limit was exceeded (counted, never hidden).
"""

# %%
import tomllib

from reatool.cli.examples import example_path
from reatool.report.plots import plot_actuator
from reatool.report.tables import metrics_table
from reatool.study import run_study, study_from_dict

path = example_path("studies/mpc_generation.toml")
data = tomllib.loads(path.read_text())
data["duration"] = 20.0
study = study_from_dict(data, path)
runs = run_study(study)
print(metrics_table(study, runs))

# %%
for r in runs:
    s = r.solver_summary()
    if s is not None:
        print(f"{r.name:<10} median {s['median_ms']:.2f} ms, max {s['max_ms']:.2f} ms, "
              f"violations {r.violations()}")

# %%
# Force, power and energy of the generation-only MPC and of the store-limited one.
figures = [plot_actuator(r, study.plant, study.display_units)
           for r in runs if r.name in ("MPC_gen", "MPC_store")]
