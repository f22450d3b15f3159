"""The simplest controllers: passive, an open-loop signal, linear state feedback."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from reatool.control.base import Controller, DesignContext

__all__ = ["Passive", "OpenLoop", "StateFeedback", "matvec"]


def matvec(K: np.ndarray, x):
    """``K @ x`` for a numeric matrix and a CasADi or numpy vector."""
    if isinstance(x, ca.SX | ca.MX | ca.DM):
        return ca.mtimes(ca.DM(K), x)
    return np.asarray(K) @ np.asarray(x)


class Passive(Controller):
    """No command: the damper (and the actuator's reflected inertia and damping) only."""

    kind = "passive"


class OpenLoop(Controller):
    """A prescribed force/torque signal ``u(t)``.

    Parameters
    ----------
    signal : callable
        ``signal(t) -> u`` written with CasADi operations (``casadi.sin`` …) so that it
        accepts a symbolic time; or numbers.
    """

    kind = "open-loop"

    def __init__(self, signal: Callable, name: str = "open-loop",
                 force_limit: float | None = None):
        super().__init__(name, force_limit)
        self.signal = signal

    def law(self, x, w, z, t):
        """``u = signal(t)``."""
        return self.saturate(self.signal(t)), z


class StateFeedback(Controller):
    """Linear state feedback ``u = −K x`` (SI gain).

    Parameters
    ----------
    K : array-like, shape (n_u, n_x)
    """

    kind = "state-feedback"

    def __init__(self, K, name: str = "state-feedback", force_limit: float | None = None):
        super().__init__(name, force_limit)
        self.K = np.atleast_2d(np.asarray(K, float))

    def design(self, ctx: DesignContext) -> None:
        """Check the gain's shape against the plant."""
        super().design(ctx)
        n_x = ctx.linear.A.shape[0]
        if self.K.shape != (ctx.plant.n_u, n_x):
            from reatool.errors import InputError

            states = ", ".join(ctx.linear.state_names)
            raise InputError(f"gain has shape {self.K.shape}, the plant needs "
                             f"{(ctx.plant.n_u, n_x)} ({states})",
                             key=f"controller.{self.name}.gain")

    def law(self, x, w, z, t):
        """``u = sat(−K x)``."""
        return self.saturate(-matvec(self.K, x)), z
