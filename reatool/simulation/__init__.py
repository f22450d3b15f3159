"""The closed-loop engine: designed controller + plant + actuator model + excitations.

- :func:`simulate`: design a controller for a run and run it (one call);
- :func:`design`, :func:`design_context`: the design before a run;
- :class:`ClosedLoop`: the closed loop (one sample laid out by :class:`RunLayout`, run
  on one of the :data:`ENGINES`, the differentiable run);
- :func:`batch_state_feedback`: many linear state-feedback gain sets in one batch (peaks,
  RMS and actuator energies, :class:`BatchMetrics`);
- actuator models: :class:`Actuator` (ideal), :class:`DriveRule`,
  :class:`ElectricalActuators`;
- :class:`RunOptions`, :class:`Result`, :class:`RunState`.

``import reatool as rt; rt.simulate(...)`` is the function :func:`simulate`.

Examples
--------
>>> import reatool as rt
>>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"))
>>> res = rt.simulate(plant, rt.passive(plant), rt.Wind("9.75 kip", "1 rad/s"),
...                   duration="20 s", dt="0.01 s")
>>> len(res.t)   # steps of 10 ms
2000
"""

from reatool.simulation._batch import BatchMetrics, batch_state_feedback
from reatool.simulation.actuator import Actuator, DriveRule
from reatool.simulation.closed_loop import ENGINES, ClosedLoop
from reatool.simulation.design import design, design_context
from reatool.simulation.electrical import ElectricalActuators, ElectricalHistory
from reatool.simulation.events import Event, run_with_events
from reatool.simulation.layout import BLOWUP, RunLayout, RunState
from reatool.simulation.options import RunOptions
from reatool.simulation.result import FLOW_NAMES, Result
from reatool.simulation.run import run_options, simulate

__all__ = ["simulate", "design", "design_context", "ClosedLoop", "Actuator", "DriveRule",
           "ElectricalActuators", "ElectricalHistory", "Event", "run_with_events",
           "RunLayout", "RunState", "BLOWUP", "RunOptions", "Result", "FLOW_NAMES",
           "run_options", "ENGINES", "batch_state_feedback", "BatchMetrics"]

