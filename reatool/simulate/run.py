"""``simulate``: design a controller and run it in closed loop, in one call."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

from reatool.control.base import Controller
from reatool.errors import InputError
from reatool.model.table import Table
from reatool.simulate.actuator import Actuator
from reatool.simulate.closed_loop import ClosedLoop
from reatool.simulate.design import design
from reatool.simulate.electrical import ElectricalActuators
from reatool.simulate.events import Event, run_with_events
from reatool.simulate.memory import require_run_memory
from reatool.simulate.options import RunOptions
from reatool.simulate.result import Result
from reatool.units import UnitSystem, to_si

__all__ = ["simulate", "run_options", "read_run_options", "RUN_OPTION_KEYS", "excitation_list"]

_SI = UnitSystem()
RUN_OPTION_KEYS = ("duration", "dt", "sample_time", "delay", "method", "substeps",
                   "power_limit")
"""The run options a study file gives at its top level (and ``run_options`` takes)."""


def excitation_list(excitations: Any) -> list:
    """One excitation object (wind, ground record) or a sequence of them, as a list."""
    if excitations is None:
        return []
    if hasattr(excitations, "force") or hasattr(excitations, "at"):
        return [excitations]
    return list(excitations)


def read_run_options(t: Table) -> RunOptions:
    """The run options of a table: a study file's top level, or keywords.

    The one reader of :data:`RUN_OPTION_KEYS` (bare numbers in the table's units).

    Parameters
    ----------
    t : Table
        The table (its other keys are left to the caller).

    Returns
    -------
    RunOptions

    Raises
    ------
    InputError
        A missing duration or dt, a non-positive time, a negative delay, an unknown
        method, substeps not a positive whole number, a sample time or delay that is not
        a whole multiple of dt; located at the table's file and key.
    """
    duration = t.quantity("duration", "time", positive=True)
    dt = t.quantity("dt", "time", positive=True)
    ts = t.quantity("sample_time", "time", None, positive=True)
    delay = t.quantity("delay", "time", 0.0, nonnegative=True)
    method = t.string("method", "auto", ("auto", "exact", "rk4"))
    # a limit on |force × stroke velocity| of every damper, applied by the engine to
    # every controller's command at each sample
    power_limit = t.quantity("power_limit", "power", None, positive=True)
    substeps = t.raw("substeps", 1)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise t.error("substeps", f"expected a positive whole number, got {substeps!r}")
    try:
        return RunOptions(duration=duration, dt=dt, sample_time=ts, delay=delay,
                          method=method, substeps=substeps, power_limit=power_limit)
    except InputError as exc:
        raise exc.located(t.file) from None


def run_options(plant=None, **keys: Any) -> RunOptions:
    """:class:`RunOptions` from keywords, quantity strings accepted (``"100 s"``).

    Bare numbers are SI.  ``force_limit`` is a force, or a torque where the plant's
    inputs are torques (``"2 kN*m"``).  Read as a study file's options are
    (:func:`read_run_options`).

    Parameters
    ----------
    plant : Plant, optional
        Tells whether ``force_limit`` is a torque.
    **keys
        ``duration``, ``dt``, ``sample_time``, ``delay``, ``method``, ``substeps``,
        ``power_limit``, ``force_limit``, ``energy`` (None: not given).

    Returns
    -------
    RunOptions

    Examples
    --------
    >>> run_options(duration="100 s", dt="10 ms", sample_time=0.1).n_sub
    10
    """
    given = {k: v for k, v in keys.items() if v is not None}
    for k in given:
        if k not in RUN_OPTION_KEYS and k not in ("force_limit", "energy"):
            raise InputError(f"unknown run option {k!r} (duration, dt, sample_time, delay, "
                             "force_limit, power_limit, method, substeps, energy)", key=k)
    for k in ("duration", "dt"):
        if k not in given:
            raise InputError("missing run option (give options= or duration and dt)", key=k)
    opts = read_run_options(Table({k: v for k, v in given.items() if k in RUN_OPTION_KEYS},
                                  None, "", _SI))
    extra: dict[str, Any] = {}
    if "force_limit" in given:
        kind = "force"
        if plant is not None and all(n.endswith(".torque") for n in plant.input_names):
            kind = "torque"
        extra["force_limit"] = to_si(given["force_limit"], kind, _SI, key="force_limit")
    if "energy" in given:
        extra["energy"] = given["energy"]
    return replace(opts, **extra) if extra else opts


def simulate(plant, controller: Controller, excitations: Any,
             options: RunOptions | None = None, *, nonlinear: bool = True,
             path: str = "auto", compile: bool = False, p=None, x0=None,
             electrical: Mapping | None = None, actuator: Actuator | None = None,
             events: Sequence[Event] = (), **run_keys: Any) -> Result:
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
    path : {"auto", "symbolic", "stepping"}
        Engine path (see :meth:`ClosedLoop.path`).
    compile : bool
        JIT-compile the symbolic run.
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
                       symbolic=controller.symbolic and path != "stepping")
    design(controller, plant, options, excitations, nonlinear=nonlinear, p=p)
    if events:
        return run_with_events(plant, controller, excitations, options, events,
                               nonlinear=nonlinear, path=path, compile=compile, p=p, x0=x0,
                               actuator=actuator)
    loop = ClosedLoop(plant, controller, options, nonlinear=nonlinear, p=p, x0=x0,
                      actuator=actuator)
    return loop.run(excitations, path=path, compile=compile)
