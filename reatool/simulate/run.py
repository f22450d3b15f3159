"""``simulate``: design a controller and run it in closed loop, in one call."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from reatool.control.base import Controller
from reatool.dynamics import linearize
from reatool.errors import InputError
from reatool.simulate.actuator import Actuator
from reatool.simulate.closed_loop import ClosedLoop
from reatool.simulate.design import design
from reatool.simulate.electrical import ElectricalActuators
from reatool.simulate.events import Event, run_with_events
from reatool.simulate.memory import require_run_memory
from reatool.simulate.options import RunOptions
from reatool.simulate.result import Result
from reatool.units import UnitSystem, to_si

__all__ = ["simulate", "run_options", "excitation_list"]

_SI = UnitSystem()
_KINDS = {"duration": "time", "dt": "time", "sample_time": "time", "delay": "time",
          "power_limit": "power"}


def excitation_list(excitations: Any) -> list:
    """One excitation object (wind, ground record) or a sequence of them, as a list."""
    if excitations is None:
        return []
    if hasattr(excitations, "force") or hasattr(excitations, "at"):
        return [excitations]
    return list(excitations)


def run_options(plant=None, **keys: Any) -> RunOptions:
    """:class:`RunOptions` from keywords, quantity strings accepted (``"100 s"``).

    Bare numbers are SI.  ``force_limit`` is a force, or a torque where the plant's
    inputs are torques (``"2 kN*m"``).

    Examples
    --------
    >>> run_options(duration="100 s", dt="10 ms", sample_time=0.1).n_sub
    10
    """
    out: dict[str, Any] = {}
    for k, v in keys.items():
        if v is None:
            continue
        if k in _KINDS:
            out[k] = to_si(v, _KINDS[k], _SI, key=k)
        elif k == "force_limit":
            kind = "force"
            if plant is not None and all(n.endswith(".torque") for n in plant.input_names):
                kind = "torque"
            out[k] = to_si(v, kind, _SI, key=k)
        elif k in ("method", "substeps", "energy"):
            out[k] = v
        else:
            raise InputError(f"unknown run option {k!r} (duration, dt, sample_time, delay, "
                             "force_limit, power_limit, method, substeps, energy)", key=k)
    for k in ("duration", "dt"):
        if k not in out:
            raise InputError("missing run option (give options= or duration and dt)", key=k)
    return RunOptions(**out)


def simulate(plant, controller: Controller, excitations: Any,
             options: RunOptions | None = None, *, nonlinear: bool = True,
             engine: str = "auto", compile: bool = False, p=None, x0=None,
             electrical: Mapping | None = None, actuator: Actuator | None = None,
             events: Sequence[Event] = (), path: str | None = None,
             **run_keys: Any) -> Result:
    """Design a controller for a run and run it in closed loop.

    Parameters
    ----------
    plant : Plant
        The symbolic plant (:func:`reatool.dynamics.build_plant`).
    controller : Controller
        Designed here for this run (its design context: the plant at ``p``, the run's
        sample time, step, delay and excitations).
    excitations : excitation or sequence
        Wind and ground-motion objects acting together.
    options : RunOptions, optional
        The run options; or give them as keywords (``duration="100 s"``, ``dt``,
        ``sample_time``, ``delay``, ``force_limit``, ``power_limit``, ``method``,
        ``substeps``, ``energy``; quantity strings or SI numbers).
    nonlinear : bool
        False: run the linearised plant.
    engine : {"auto", "vm", "jit", "blas", "compiled", "modal"}
        The engine the run takes (:meth:`ClosedLoop.run`; ``auto``: the fastest the
        loop admits by its estimate).
    compile : bool
        ``auto``: take a compiled engine.
    p, x0 : array-like, optional
        Parameter values and initial state.
    electrical : mapping, optional
        ``{damper: AveragedModel}``: the electrical models of actuators in the loop
        (:mod:`reatool.simulate.electrical`); the result's ``electrical`` holds their
        histories.
    actuator : Actuator, optional
        Another actuator model (default: ideal, or the controller's drive rule).
    events : sequence of Event
        Model-parameter changes during the run (:mod:`reatool.simulate.events`); the
        controller is designed for the building before the first.
    path : str, optional
        Deprecated: the former name of ``engine``.

    Returns
    -------
    Result

    Raises
    ------
    InputError
        A run that needs more memory than the machine has available
        (:func:`reatool.simulate.memory.require_run_memory`), and bad options.

    Examples
    --------
    The dissertation's Ex. 5.1 (Table 5.1: LQ peak displacement 0.9148 in):

    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> lq = rt.lqr(plant, Q={"floor1.z": 2000, "default": 1}, R=0.1)
    >>> res = rt.simulate(plant, lq, rt.Wind("9.75 kip", "1 rad/s"),
    ...                   duration="100 s", dt="0.01 s", sample_time="0.1 s")
    >>> round(float(abs(res.output("floor1.disp")).max()) / 0.0254, 4)   # in
    0.9149
    """
    if options is None:
        options = run_options(plant, **run_keys)
    elif run_keys:
        raise InputError(f"give the run options either as options= or as keywords, not "
                         f"both ({', '.join(run_keys)})")
    excitations = excitation_list(excitations)
    if electrical is not None:
        if actuator is not None:
            raise InputError("give either electrical models or an actuator model")
        actuator = ElectricalActuators(plant, electrical, options.dt)
    require_run_memory(plant, options, nonlinear=nonlinear, actuator=actuator,
                       symbolic=controller.symbolic
                       and (path or engine) not in ("stepping", "blas"))
    lin = linearize(plant, p=p)  # once: the design and the loop take it
    design(controller, plant, options, excitations, nonlinear=nonlinear, p=p,
           linearization=lin)
    if events:
        return run_with_events(plant, controller, excitations, options, events,
                               nonlinear=nonlinear, engine=engine, compile=compile, p=p,
                               x0=x0, actuator=actuator, path=path)
    loop = ClosedLoop(plant, controller, options, nonlinear=nonlinear, p=p, x0=x0,
                      actuator=actuator, linearization=lin)
    return loop.run(excitations, engine, compile, path=path)
