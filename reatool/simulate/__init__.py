"""The closed-loop engine: designed controller + plant + actuator model + excitations.

- :func:`simulate`: design a controller for a run and run it (one call);
- :func:`design`, :func:`design_context`: the design before a run;
- :class:`ClosedLoop`: the run engine (one sample laid out by :class:`RunLayout`, the
  symbolic and stepping paths, the differentiable run);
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

from reatool.simulate.actuator import Actuator, DriveRule
from reatool.simulate.closed_loop import ClosedLoop
from reatool.simulate.design import design, design_context
from reatool.simulate.electrical import ElectricalActuators, ElectricalHistory
from reatool.simulate.events import Event, run_with_events
from reatool.simulate.layout import BLOWUP, RunLayout, RunState
from reatool.simulate.options import RunOptions
from reatool.simulate.result import FLOW_NAMES, Result
from reatool.simulate.run import run_options, simulate

__all__ = ["simulate", "design", "design_context", "ClosedLoop", "Actuator", "DriveRule",
           "ElectricalActuators", "ElectricalHistory", "Event", "run_with_events",
           "RunLayout", "RunState", "BLOWUP", "RunOptions", "Result", "FLOW_NAMES",
           "run_options"]

