"""Faults during a run: an actuator that stops, a sensor that sticks.

Two events besides the model-parameter changes of :mod:`reatool.simulation.events`, both at
a sample instant and lasting to the end of the run:

- :class:`ActuatorFault` (``actuator_fault = "tmd"``): the damper's actuator produces no
  more force (or torque): its input is held at zero and the damper is passive from then
  on (a rotor keeps its inertia and viscous reaction, which are part of the plant).  The
  run's actuator model is wrapped (:class:`PassiveInputs`) so that the damper's input is
  zero whatever the controller commands;
- :class:`SensorFault` (``sensor_fault = "floor1.z"``): a measured state reads the value it
  had at the fault's instant from then on.  The controller is wrapped
  (:class:`HeldMeasurements`) so that its law sees the held value; its design is not
  changed, and a learning controller keeps adapting, on what it measures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reatool.simulation.actuator import Actuator

__all__ = ["ActuatorFault", "SensorFault", "PassiveInputs", "HeldMeasurements"]


@dataclass(frozen=True)
class ActuatorFault:
    """From ``time`` on, the actuator of ``damper`` produces no force.

    Parameters
    ----------
    time : float
        A sample instant inside the run [s].
    damper : str
    key : str, optional
        Where the event was given (messages).

    Examples
    --------
    >>> import reatool as rt
    >>> rt.ActuatorFault(time=60.0, damper="tmd").damper
    'tmd'
    """

    time: float
    damper: str
    key: str | None = None

    def describe(self) -> dict:
        """``{"time", "actuator_fault"}``.

        Returns
        -------
        dict
        """
        return {"time": self.time, "actuator_fault": self.damper}


@dataclass(frozen=True)
class SensorFault:
    """From ``time`` on, the measured state ``state`` reads its value at ``time``.

    Parameters
    ----------
    time : float
        A sample instant inside the run [s].
    state : str
        A measured state (``"floor1.z"``, ``"tmd.v"``).
    key : str, optional

    Examples
    --------
    >>> import reatool as rt
    >>> rt.SensorFault(time=70.0, state="floor1.z").state
    'floor1.z'
    """

    time: float
    state: str
    key: str | None = None

    def describe(self) -> dict:
        """``{"time", "sensor_fault"}``.

        Returns
        -------
        dict
        """
        return {"time": self.time, "sensor_fault": self.state}


class PassiveInputs(Actuator):
    """An actuator model whose inputs ``off`` are held at zero, around another one.

    Parameters
    ----------
    inner : Actuator
        The run's actuator model (ideal, or the controller's drive rule).
    n_u : int
        Number of plant inputs.
    off : iterable of int
        Indices of the inputs held at zero.
    """

    def __init__(self, inner: Actuator, n_u: int, off):
        self.inner = inner
        self.off = sorted(set(off))
        keep = np.ones(n_u)
        keep[self.off] = 0.0
        self._keep = ca.DM(keep)
        self.n_state = inner.n_state
        self.records = inner.records
        self.differentiable = inner.differentiable
        rule = inner.stage_rule
        if rule is None:
            self.stage_rule = None
        else:
            u = ca.SX.sym("u", n_u)
            x = ca.SX.sym("x", rule.size1_in(1))
            self.stage_rule = ca.Function("actuation", [u, x],
                                          [self._keep * rule(self._keep * u, x)])

    def initial_state(self) -> np.ndarray:
        """The inner model's initial state.

        Returns
        -------
        numpy.ndarray
        """
        return self.inner.initial_state()

    def params(self) -> np.ndarray:
        """The inner model's parameters.

        Returns
        -------
        numpy.ndarray
        """
        return self.inner.params()

    def apply(self, u_cmd, x, a, *, params, p, w3, integrate):
        """The inner model's step with the faulted inputs' commands at zero.

        Parameters
        ----------
        u_cmd, x, a, params, p, w3, integrate
            As :meth:`Actuator.apply <reatool.simulation.actuator.Actuator.apply>`.

        Returns
        -------
        u_applied, x_next, flows, a_next, records
            The inner model's, with the faulted inputs at zero.
        """
        u_a, x1, flows, a1, rec = self.inner.apply(self._keep * u_cmd, x, a, params=params,
                                                   p=p, w3=w3, integrate=integrate)
        return self._keep * u_a, x1, flows, a1, rec

    def histories(self, records: dict, a_final: np.ndarray, t: np.ndarray) -> dict:
        """The inner model's histories.

        Parameters
        ----------
        records, a_final, t
            As :meth:`Actuator.histories <reatool.simulation.actuator.Actuator.histories>`.

        Returns
        -------
        dict
        """
        return self.inner.histories(records, a_final, t)


class HeldMeasurements:
    """A designed controller whose law sees some measured states held at fixed values.

    Every attribute but :meth:`law` is the wrapped controller's (its name, state,
    symbolic flag, drive rule).

    Parameters
    ----------
    inner : Controller
        Designed.
    held : dict
        ``{index into the measured state: value (SI)}``.
    """

    def __init__(self, inner, held: dict[int, float]):
        self.inner = inner
        self.held = dict(held)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def measured(self, x):
        """``x`` with the held entries replaced (numpy or CasADi).

        Parameters
        ----------
        x : numpy.ndarray or casadi.SX or casadi.MX or casadi.DM
            The measured state (SI).

        Returns
        -------
        numpy.ndarray or casadi expression
            Of the type of ``x`` (a copy for numpy).
        """
        if isinstance(x, ca.SX | ca.MX | ca.DM):
            n = x.shape[0]
            keep = np.ones(n)
            vals = np.zeros(n)
            for i, v in self.held.items():
                keep[i], vals[i] = 0.0, v
            return ca.DM(keep) * x + ca.DM(vals)
        xh = np.array(x, float)
        for i, v in self.held.items():
            xh[i] = v
        return xh

    def law(self, x, w, z, t):
        """The wrapped controller's law on the measured state with the held entries.

        Parameters
        ----------
        x : numpy.ndarray or casadi expression
            The measured state.
        w : numpy.ndarray or casadi expression
            The measured disturbance.
        z : numpy.ndarray or casadi expression
            The controller's internal state.
        t : float or casadi expression
            Time [s].

        Returns
        -------
        u, z_next
            The wrapped controller's command and next internal state.
        """
        return self.inner.law(self.measured(x), w, z, t)
