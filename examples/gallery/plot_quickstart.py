"""
Quickstart in Python
====================

The README's Python example: the dissertation's SDOF structure with a tuned mass
damper (Ex. 4.1), LQR state feedback with the weights of Ex. 5.1 given in the model
file's units (kip and inches), under the Ex. 4.1 wind, sampled every 0.1 s.
"""

# %%
# Load the model, build its equations without the Bouc–Wen hysteresis (the
# dissertation's linear model) and design an LQR with weights by state name.
# ``example_path`` finds the shipped model (in a clone: ``models/sdof_tmd.toml``;
# ``reatool examples copy quickstart .`` puts a copy next to you).
import reatool as rt
from reatool.cli.examples import example_path

m = rt.load_model(example_path("models/sdof_tmd.toml"))
plant = rt.build_plant(m, hysteresis=False)
print(plant.state_names)
ctrl = rt.lqr(plant, Q={"floor1.z": 2000, "default": 1}, R=0.1)

# %%
# ``rt.simulate`` designs the controller for this run (sample time, delay) and runs
# the closed loop; run options take quantity strings.
res = rt.simulate(plant, ctrl, rt.Wind("9.75 kip", "1 rad/s"),
                  duration="100 s", dt="0.01 s", sample_time="0.1 s")
peak = abs(res.output("floor1.disp")).max() / 0.0254
print(f"peak displacement {peak:.4f} in (dissertation Table 5.1: 0.9148 in)")

# %%
# The time history as a matplotlib Figure, and as a pandas DataFrame (SI).
fig = res.plot("floor1.disp", "tmd.stroke", scale=0.0254, unit="in")
df = res.to_pandas()
print(df[["floor1.disp", "tmd.stroke", "tmd.force"]].describe().loc[["max", "min", "std"]])
