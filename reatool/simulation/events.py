"""Runs in which the building changes: model-parameter events and faults at sample instants.

An :class:`Event` changes one model parameter at a time ``t`` (a loss of story
stiffness, a heavier damper); an :class:`~reatool.simulation.faults.ActuatorFault` stops
a damper's actuator, a :class:`~reatool.simulation.faults.SensorFault` holds a measured
state at its value (:mod:`reatool.simulation.faults`).  The run is integrated in segments
between events: each segment is a closed loop of the plant at that segment's parameters
(its exact discretisation, or RK4, as the run asks), with the faults so far, started from
the previous segment's final :class:`~reatool.simulation.layout.RunState` — plant,
controller state (learned weights), delay line and energy counters carry over.  The
controller is designed once, for the building before the first event, and is not
redesigned: a fixed design faces the changed building; learning controllers keep
adapting.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reatool.control.base import Controller
from reatool.dynamics.paths import parameter_index
from reatool.errors import InputError
from reatool.simulation.actuator import Actuator, actuator_for
from reatool.simulation.closed_loop import ClosedLoop
from reatool.simulation.faults import ActuatorFault, HeldMeasurements, PassiveInputs, SensorFault
from reatool.simulation.options import RunOptions
from reatool.simulation.result import Result

__all__ = ["Event", "run_with_events"]


@dataclass(frozen=True)
class Event:
    """A step change of one model parameter during a run.

    Parameters
    ----------
    time : float
        When [s]: a sample instant inside the run.
    path : str
        A model-parameter path (:meth:`reatool.dynamics.Plant.parameter_paths`, e.g.
        ``"story.floor1.stiffness"`` or ``"story.1.stiffness"``).
    factor : float, optional
        New value = factor × the value before the event.
    value : float, optional
        Or the new value (SI).
    key : str, optional
        Where the event was given (messages).

    Examples
    --------
    >>> import reatool as rt
    >>> rt.Event(time=50.0, path="story.floor1.stiffness", factor=0.75).factor
    0.75
    """

    time: float
    path: str
    factor: float | None = None
    value: float | None = None
    key: str | None = None

    def __post_init__(self) -> None:
        key = self.key or "event"
        if (self.factor is None) == (self.value is None):
            raise InputError("give either factor or value", key=key)
        for name in ("time", "factor", "value"):
            v = getattr(self, name)
            if v is None and name != "time":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise InputError(f"{name}: expected a number, got {type(v).__name__}", key=key)
            if not np.isfinite(v):
                raise InputError(f"{name}: must be finite, got {v}", key=key)
        if self.time < 0:
            raise InputError(f"time: must not be negative, got {self.time}", key=key)
        if not isinstance(self.path, str):
            raise InputError(f"path: expected a string, got {type(self.path).__name__}",
                             key=key)

    def apply(self, p: np.ndarray, index: int) -> np.ndarray:
        """The parameter vector after the event.

        Parameters
        ----------
        p : numpy.ndarray
            The parameter vector before the event (SI).
        index : int
            The entry of the event's parameter (:attr:`path`).

        Returns
        -------
        numpy.ndarray
            A copy with that entry changed.
        """
        q = np.array(p, float)
        q[index] = q[index] * self.factor if self.factor is not None else self.value
        return q

    def describe(self) -> dict:
        """``{"time", "path", "factor" | "value"}`` (SI).

        Returns
        -------
        dict
        """
        out: dict = {"time": self.time, "path": self.path}
        if self.factor is not None:
            out["factor"] = self.factor
        else:
            out["value"] = self.value
        return out


def _target(ev, plant, paths: dict) -> int:
    """The index an event acts on: a parameter, an input, a measured state."""
    key = ev.key or "event"
    if isinstance(ev, ActuatorFault):
        names = plant.damper_names
        if ev.damper not in names:
            raise InputError(f"no damper named {ev.damper!r} with an input (dampers: "
                             f"{', '.join(names)})", key=f"{key}.actuator_fault")
        return names.index(ev.damper)
    if isinstance(ev, SensorFault):
        names = plant.measured_state_names
        if ev.state not in names:
            raise InputError(f"unknown measured state {ev.state!r}; known: "
                             f"{', '.join(names)}", key=f"{key}.sensor_fault")
        return names.index(ev.state)
    if ev.path in paths:
        return paths[ev.path]
    return parameter_index(ev.path, plant, key=f"{key}.path", use="changed by an event")


def _segments(events: Sequence, plant, options: RunOptions) -> list[tuple[int, list]]:
    """``[(first sample, [(event, index)])]`` in time order, validated."""
    paths = plant.parameter_paths()
    at: dict[int, list] = {}
    for ev in events:
        key = ev.key or "event"
        index = _target(ev, plant, paths)
        k = round(ev.time / options.Ts)
        if not (0 < k < options.n_samples) or abs(k * options.Ts - ev.time) > 1e-9 * max(
                1.0, abs(ev.time)):
            raise InputError(f"the event time {ev.time:g} s must be a sample instant inside "
                             f"the run (a multiple of {options.Ts:g} s between 0 and "
                             f"{options.duration:g} s)", key=f"{key}.time")
        at.setdefault(k, []).append((ev, index))
    return sorted(at.items())


def run_with_events(plant, controller: Controller, excitations: Sequence,
                    options: RunOptions, events: Sequence, *, nonlinear: bool = True,
                    engine: str = "auto", compile: bool = False, p=None, x0=None,
                    actuator: Actuator | None = None, path: str | None = None) -> Result:
    """Run a designed controller through a run whose model parameters change at events.

    Parameters
    ----------
    plant : Plant
    controller : Controller
        Designed (for the building before the first event).
    excitations : sequence
    options : RunOptions
    events : sequence of Event, ActuatorFault, SensorFault
    nonlinear, engine, compile, p, x0, path
        As :func:`reatool.simulation.simulate`.
    actuator : Actuator, optional
        The actuator model (ideal or the controller's drive rule by default; electrical
        actuator models are not supported across events).

    Returns
    -------
    Result
        The joined run; ``info["events"]`` lists the events (SI, in time order),
        ``info["segments"]``
        the segments between them (``start``, ``end`` [s] and their ``rows``),
        ``info["final_parameters"]`` the parameters after the last event and
        ``info["event_work"]`` the stored energy the changes added [J] (kinetic plus
        potential at the new parameters minus at the old ones, at each event's state).
    """
    if actuator is not None and actuator.n_state:
        raise InputError("events in a run with electrical actuator models are not "
                         "supported", key="event")
    segs = _segments(events, plant, options)
    pv = np.array(plant.p0 if p is None else p, float)
    starts = [0] + [k for k, _ in segs]
    ends = [k for k, _ in segs] + [options.n_samples]
    parts: list[Result] = []
    state = None
    event_work = 0.0
    off: set[int] = set()  # inputs of failed actuators
    held: dict[int, float] = {}  # measured states of failed sensors: their values
    for i, (k0, k1) in enumerate(zip(starts, ends, strict=True)):
        if i > 0:
            before = _stored(plant, state.x, pv)
            for ev, idx in segs[i - 1][1]:
                if isinstance(ev, ActuatorFault):
                    off.add(idx)
                elif isinstance(ev, SensorFault):
                    held.setdefault(idx, float(state.x[idx]))
                else:
                    pv = ev.apply(pv, idx)
            # the change of the stored energy at the event (a spring that softens
            # releases its energy): a term of the energy balance
            event_work += _stored(plant, state.x, pv) - before
        opt = dataclasses.replace(options, duration=(k1 - k0) * options.Ts)
        ctrl = HeldMeasurements(controller, held) if held else controller
        act = actuator
        if off:
            act = PassiveInputs(actuator_for(controller, plant, plant.n_x) if act is None
                                else act, plant.n_u, off)
        loop = ClosedLoop(plant, ctrl, opt, nonlinear=nonlinear, p=pv, x0=x0,
                          actuator=act, t0=k0 * options.Ts)
        r = loop.run(excitations, engine, compile, initial=state, path=path)
        parts.append(r)
        state = r.final
    first, last = parts[0], parts[-1]
    n_sub = options.n_sub
    info = dict(first.info, events=[ev.describe() for _, evs in segs for ev, _ in evs],
                segments=[{"start": k0 * options.Ts, "end": k1 * options.Ts,
                           "rows": [k0 * n_sub, k1 * n_sub]}
                          for k0, k1 in zip(starts, ends, strict=True)],
                final_parameters=pv, event_work=event_work)
    return Result(first.controller, np.concatenate([r.t for r in parts]),
                  np.vstack([r.x for r in parts]), np.vstack([r.y for r in parts]),
                  np.vstack([r.u for r in parts]),
                  np.vstack([r.work[:-1] for r in parts[:-1]] + [last.work]),
                  last.x_final, list(first.state_names), list(first.output_names),
                  list(first.input_names), first.dt, info, final=last.final,
                  signals=first.signals)


def _stored(plant, x: np.ndarray, p: np.ndarray) -> float:
    """Kinetic plus potential energy of a state [J] (they depend on the state only)."""
    e = plant.energy(x, np.zeros(plant.n_u), np.zeros(plant.n_w), p)
    return float(e[0]) + float(e[1])
