"""
A tall building: 50 stories with a tuned mass damper on the roof
================================================================

A model need not be a file: here a 50-story shear building is generated as a dict
(uniform floors of 1000 t, a first-mode period near 5 s, 2 % modal damping in the first
two modes through ``damping = {ratio, modes}``) with a mass damper on the roof, tuned by
Den Hartog's rule for 2 % of the first mode's modal mass (:func:`reatool.tune_tmd`).
Passive against a discrete LQR on the damper's force under 20 s of the El Centro
record: 102 states, and each closed-loop run is one CasADi ``Function``.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

import reatool as rt

n = 50
data = {
    "name": "50-story shear building with a roof TMD",
    "units": {"length": "m", "force": "kN", "time": "s"},
    "damping": {"ratio": 0.02, "modes": [1, 2]},
    "story": [{"mass": "1000 t", "stiffness": 1.6e6, "height": 4.0} for _ in range(n)],
    "damper": [{"name": "tmd", "host": f"floor{n}", "mass": "1 t", "stiffness": 1.0}],
}
tuning = rt.tune_tmd(rt.model_from_dict(data), "tmd", mass_ratio=0.02)
print(f"first mode {2 * np.pi / tuning.host_frequency:.2f} s, modal mass "
      f"{tuning.modal_mass / 1e3:.0f} t; TMD {tuning.mass / 1e3:.0f} t, "
      f"k = {tuning.stiffness / 1e3:.1f} kN/m, c = {tuning.damping / 1e3:.1f} kN s/m")

data["damper"][0].update(mass=f"{tuning.mass} kg", stiffness=f"{tuning.stiffness} N/m",
                         damping=f"{tuning.damping} N*s/m")
plant = rt.build_plant(rt.model_from_dict(data), hysteresis=False)
print(f"{len(plant.state_names)} states, {len(plant.output_names)} outputs")

# %%
# The LQR weights the stories' drifts and velocities, not the damper's own stroke
# (weights by state name, in the model's units: m, kN); designed for the plant sampled
# every 0.02 s.
quake = rt.load_record("elcentro")
lq = rt.lqr(plant, Q={"default": 1e5, "tmd.z": 0, "tmd.v": 0}, R=1e-5, discrete=True)
run = {"duration": "20 s", "dt": "0.02 s", "sample_time": "0.02 s", "nonlinear": False}
runs = {"passive": rt.simulate(plant, rt.passive(plant), quake, **run),
        "LQ": rt.simulate(plant, lq, quake, **run)}

top = f"floor{n}"
print(f"{'':8} {'roof disp [m]':>14} {'roof acc [g]':>13} {'stroke [m]':>11} "
      f"{'force [kN]':>11}")
for name, r in runs.items():
    print(f"{name:8} {abs(r.output(top + '.disp')).max():14.3f} "
          f"{abs(r.output(top + '.acc')).max() / 9.80665:13.3f} "
          f"{abs(r.output('tmd.stroke')).max():11.3f} "
          f"{abs(r.output('tmd.force')).max() / 1e3:11.0f}")

# %%
# Peak displacement (relative to the ground) and peak absolute acceleration of every
# floor.
fig, axes = plt.subplots(1, 2, figsize=(7, 4.5), sharey=True)
floors = np.arange(1, n + 1)
for name, r in runs.items():
    axes[0].plot([abs(r.output(f"floor{i}.disp")).max() for i in floors], floors,
                 label=name)
    axes[1].plot([abs(r.output(f"floor{i}.acc")).max() / 9.80665 for i in floors], floors,
                 label=name)
axes[0].set_xlabel("peak displacement [m]")
axes[1].set_xlabel("peak acceleration [g]")
axes[0].set_ylabel("floor")
axes[0].legend()
for ax in axes:
    ax.grid(True, alpha=0.3)
fig.tight_layout()
