"""Actuator models: how the delayed, held command becomes the plant's input in a step.

The closed loop (:class:`~reatool.simulation.closed_loop.ClosedLoop`) hands each
integration step's command to its actuator model, which applies it and integrates the
plant over the step::

    u_applied, x_next, flows, a_next, records = actuator.apply(
        u_cmd, x, a, params=pa, p=p, w3=w3, integrate=integrate)

with ``a`` the model's own state (carried in the run state), ``pa`` its numeric
parameters (an input of the compiled run, so that other values need no rebuild),
``integrate(u) -> (x_next, flows)`` the plant's step with ``u`` held, and ``records``
its per-step time histories (beyond ``X, Y, U, Ework``).  The plant's step itself can
carry a *stage rule* ``u_applied = rule(u_held, x)`` that acts at every integration
stage (:attr:`Actuator.stage_rule`).

Implementations:

- :class:`Actuator`: ideal (the input is the command);
- :class:`DriveRule`: a drive rule of the controller applied continuously (the
  2-quadrant generation mode: the sign opposing the stroke velocity at every stage);
- :class:`~reatool.simulation.electrical.ElectricalActuators`: the averaged electrical
  model of each electrical actuator (machine, drive, store) in the loop.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

__all__ = ["Actuator", "DriveRule", "actuator_for"]


class Actuator:
    """The ideal actuator: the plant's input is the command, no state, no records.

    Subclasses override :meth:`apply` and, when they carry state or records,
    :attr:`n_state`, :meth:`initial_state`, :attr:`records`, :meth:`params` and
    :meth:`histories`.
    """

    n_state: int = 0
    records: tuple[tuple[str, int], ...] = ()
    stage_rule: Callable | None = None
    differentiable: bool = True
    """Whether a run through this model can be differentiated with respect to ``p``."""

    def initial_state(self) -> np.ndarray:
        """The model's state at the start of a run.

        Returns
        -------
        numpy.ndarray
            Length :attr:`n_state` (zeros here).
        """
        return np.zeros(self.n_state)

    def params(self) -> np.ndarray:
        """Numeric parameters, an input of the compiled run.

        Returns
        -------
        numpy.ndarray
            The parameter vector (empty here).
        """
        return np.zeros(0)

    def apply(self, u_cmd, x, a, *, params, p, w3, integrate):
        """One integration step with the command ``u_cmd`` held (CasADi expressions).

        Parameters
        ----------
        u_cmd : casadi.SX or casadi.MX
            The delayed, held command (n_u).
        x : casadi.SX or casadi.MX
            Plant state at the step's start.
        a : casadi.SX or casadi.MX
            The model's state at the step's start (length :attr:`n_state`).
        params : casadi.SX or casadi.MX
            The model's numeric parameters (:meth:`params`).
        p : casadi.SX or casadi.MX
            The plant's parameters.
        w3 : casadi.SX or casadi.MX
            The disturbance at the step's start, middle and end.
        integrate : callable
            ``integrate(u) -> (x_next, flows)``: the plant's step with ``u`` held.

        Returns
        -------
        u_applied, x_next, flows, a_next, records
            ``records``: one column per entry of :attr:`records`.
        """
        x1, flows = integrate(u_cmd)
        return u_cmd, x1, flows, a, []

    def histories(self, records: dict, a_final: np.ndarray, t: np.ndarray) -> dict:
        """Named time histories of the model from a run's unpacked records (none here).

        Parameters
        ----------
        records : dict of str to numpy.ndarray
            The run's per-step records (:meth:`RunLayout.unpack
            <reatool.simulation.layout.RunLayout.unpack>`).
        a_final : numpy.ndarray
            The model's state after the last sample.
        t : numpy.ndarray
            The step instants [s].

        Returns
        -------
        dict
            Name to history (empty here).
        """
        return {}


class DriveRule(Actuator):
    """A continuous drive rule ``u_applied = rule(u_held, x_measured)``.

    The rule acts at every integration stage of the plant's step (RK4), so that e.g. the
    2-quadrant generation mode opposes the stroke velocity at every instant of a hold,
    not only at the samples.

    Parameters
    ----------
    rule : callable
        ``rule(u, x_measured)`` with CasADi operations (a controller's ``actuation``).
    n_x, n_u, n_measured : int
        Sizes of the plant state, input and measured states.
    """

    differentiable = False

    def __init__(self, rule: Callable, n_x: int, n_u: int, n_measured: int):
        u = ca.SX.sym("u", n_u)
        x = ca.SX.sym("x", n_x)
        self.stage_rule = ca.Function("actuation", [u, x], [ca.vec(rule(u, x[:n_measured]))])

    def apply(self, u_cmd, x, a, *, params, p, w3, integrate):
        """The rule at the step's start is recorded; the step integrates it per stage.

        Parameters
        ----------
        u_cmd, x, a, params, p, w3, integrate
            As :meth:`Actuator.apply`.

        Returns
        -------
        u_applied, x_next, flows, a_next, records
            ``u_applied`` the rule at the step's start; no records.
        """
        x1, flows = integrate(u_cmd)
        return self.stage_rule(u_cmd, x), x1, flows, a, []


def actuator_for(controller, plant, n_x: int) -> Actuator:
    """The actuator model a controller asks for: a :class:`DriveRule` where it has a
    continuous drive rule (``actuation(u, x)``), else the ideal :class:`Actuator`.

    Parameters
    ----------
    controller : Controller
        A designed controller.
    plant : Plant
        The run's plant.
    n_x : int
        Length of the state the loop integrates (the model plant's).

    Returns
    -------
    Actuator
    """
    rule = getattr(controller, "actuation", None)
    if rule is None:
        return Actuator()
    return DriveRule(rule, n_x, plant.n_u, plant.n_measured)
