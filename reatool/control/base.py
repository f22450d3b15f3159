"""The controller interface that the simulation engine drives.

A controller is designed once from a :class:`DesignContext` (the symbolic plant, its
linearisation, the sample time) and then evaluated once per sample:

``u, z_next = controller.law(x, w, z, t)``

with ``x`` the measured (sampled) state, ``w`` the measured disturbance vector
(floor forces, then ground acceleration), ``z`` the controller's own state (adaptive
weights, previous samples, delay lines of its own) and ``t`` the sample time instant.
Symbolic controllers (``symbolic = True``) write ``law`` with CasADi operations so
that it accepts ``casadi.SX``/``MX`` as well as numbers: the engine then compiles the
whole closed-loop run into one Function.  Controllers that solve a problem on line
(MPC) or a user's Python callable set ``symbolic = False``; the engine then calls
``law`` with numpy arrays from its stepping loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Controller", "DesignContext"]


@dataclass
class DesignContext:
    """What a controller design may use.

    Attributes
    ----------
    plant : reatool.dynamics.Plant
        The symbolic plant (CasADi), with names and unit scales.
    linear : reatool.dynamics.LinearPlant
        Its linearisation at rest (continuous time, SI).
    sample_time : float
        Controller sample time [s] (zero-order hold); ``dt`` where none is given.
    dt : float
        Integration step [s].
    delay : float
        Actuator delay [s].
    extra : dict
        ``"disturbance"``: ``preview(t) -> w`` (N, n_w), the run's disturbance (for
        controllers that look ahead).
    trial_run : callable or None
        ``trial_run(controller, duration, nonlinear=...) -> Result``: another controller
        run under the same excitations and run options (e.g. to train on); supplied by
        the simulation layer.
    """

    plant: Any
    linear: Any
    sample_time: float
    dt: float
    delay: float = 0.0
    extra: dict = field(default_factory=dict)
    trial_run: Callable | None = None


class Controller:
    """Base class: passive by default (zero input, no state).

    Subclasses set ``name``, ``force_limit`` (SI force or torque, or None), override
    :meth:`design` and :meth:`law`, and, when they carry state, :attr:`n_state` and
    :meth:`initial_state`.
    """

    kind: str = "passive"
    symbolic: bool = True

    def __init__(self, name: str = "passive", force_limit: float | None = None):
        self.name = name
        self.force_limit = force_limit
        self.n_input = 0
        self.n_state = 0

    def design(self, ctx: DesignContext) -> None:
        """Design from the plant; called once before a run."""
        self.n_input = ctx.plant.n_u

    def initial_state(self) -> np.ndarray:
        """The controller state at t = 0."""
        return np.zeros(self.n_state)

    def law(self, x, w, z, t):
        """Control input and next controller state from one sample.

        Returns
        -------
        u : array-like, shape (n_u,)
            The commanded input (before the engine's saturation and delay).
        z_next : array-like, shape (n_state,)
        """
        return np.zeros(self.n_input), z

    def saturate(self, u):
        """Clip ``u`` to ``force_limit`` (works on CasADi and numpy values)."""
        if self.force_limit is None:
            return u
        import casadi as ca

        lim = float(self.force_limit)
        if isinstance(u, ca.SX | ca.MX | ca.DM):
            return ca.fmin(ca.fmax(u, -lim), lim)
        return np.clip(u, -lim, lim)
