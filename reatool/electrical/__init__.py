"""Electrical side of the regenerative actuator (dissertation sections 10.5-10.8).

- `machine`: PM brushless DC machine in the a-b-c frame (trapezoidal emf, 3-wire star).
- `drive`: torque drive - current commands, PWM or hysteresis current control, 2-quadrant
  generation mode, torque curtailment near a full/empty store and the voltage limits.
- `storage`: ideal source behind a resistance, battery, supercapacitor.
- `switching`: PWM-resolved model for short windows (compiled exact steps).
- `averaged`: torque-source model for whole runs (CasADi; `couple_to_mechanics`).
- `energy`: the energy account both models report.
- `motion`: prescribed rotor motion and command signals (standalone runs).
- `build`: an actuator's machine/drive/storage tables to a model of the chosen fidelity.
- `coupling`: a study's ``[electrical]`` table (fidelity ideal/averaged/switching); the
  coupled closed loop itself is `reatool.simulation.electrical`.

Storage sizing runs studies: `reatool.study.sizing` (``reatool size-storage``).  The
dissertation's Ex. 10.6 and 10.7 are scripts in ``examples/`` at the repository root.
"""

from reatool.lazy import lazy_names

# name -> module: imported on first use (PEP 562), so that reading a model file (which
# needs only the table readers of ``build``) does not import every electrical model
_API = {
    "AveragedModel": "averaged",
    "AveragedResult": "averaged",
    "couple_to_mechanics": "averaged",
    "actuator_electrical": "build",
    "electrical_model": "build",
    "HysteresisControl": "drive",
    "PWMControl": "drive",
    "TorqueDrive": "drive",
    "generation_command": "drive",
    "EnergyAccount": "energy",
    "BLDCMachine": "machine",
    "conduction_pattern": "machine",
    "emf_shape": "machine",
    "PrescribedMotion": "motion",
    "held_signal": "motion",
    "square_wave": "motion",
    "Battery": "storage",
    "Store": "storage",
    "Supercapacitor": "storage",
    "VoltageSource": "storage",
    "store_from_table": "storage",
    "SwitchingModel": "switching",
    "SwitchingResult": "switching",
}


__getattr__, __dir__ = lazy_names(__name__, _API, globals())


__all__ = [
    "AveragedModel", "AveragedResult", "couple_to_mechanics", "HysteresisControl",
    "PWMControl", "TorqueDrive", "generation_command", "EnergyAccount", "BLDCMachine",
    "conduction_pattern", "emf_shape", "PrescribedMotion", "held_signal", "square_wave",
    "Battery", "Store",
    "Supercapacitor", "VoltageSource", "store_from_table", "SwitchingModel", "SwitchingResult",
    "actuator_electrical", "electrical_model",
]
