"""Proportional feedback of a named output and feedforward of the measured wind.

Seed chapter 4: ``u = K·y`` with ``y`` an output such as the top-floor or the base
displacement relative to the ground (note the sign: the seed's gain is positive for a
stabilising feedback), and ``u = K·f`` with ``f`` the measured wind force.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from reatool.control.base import Controller, DesignContext
from reatool.errors import InputError

__all__ = ["Proportional", "Feedforward"]


def _gain_vector(gain, n_u: int, key: str) -> np.ndarray:
    K = np.atleast_1d(np.asarray(gain, float)).ravel()
    if K.size == 1:
        K = np.repeat(K, n_u)
    if K.size != n_u:
        raise InputError(f"expected {n_u} gain(s), one per input, got {K.size}", key=key)
    return K


class Proportional(Controller):
    """``u = K·y`` of one named output (SI gain: input per output unit).

    Parameters
    ----------
    output : str
        A plant output name, e.g. ``"floor8.disp"``.
    gain : float or sequence
        One gain, or one per input.
    """

    kind = "proportional"

    def __init__(self, output: str, gain, name: str = "P", force_limit: float | None = None):
        super().__init__(name, force_limit)
        self.output = output
        self.gain = gain

    def design(self, ctx: DesignContext) -> None:
        """Resolve the output and the gain against the plant."""
        super().design(ctx)
        pl = ctx.plant
        if self.output not in pl.output_names:
            raise InputError(f"unknown output {self.output!r}; known: "
                             f"{', '.join(pl.output_names)}",
                             key=f"controller.{self.name}.output")
        self.K = _gain_vector(self.gain, pl.n_u, f"controller.{self.name}.gain")
        lin = ctx.linear  # on the measured (mechanical) states
        iy = lin.output_index(self.output)
        if np.any(lin.D[iy]) or np.any(lin.Dw[iy]):
            raise InputError(f"output {self.output!r} depends on the input; feed back a "
                             "displacement, drift, velocity or stroke",
                             key=f"controller.{self.name}.output")
        self.C = lin.C[iy].reshape(1, -1)

    def measured(self, x):
        """The fed-back output from the (sampled) state."""
        if isinstance(x, ca.SX | ca.MX | ca.DM):
            return ca.mtimes(ca.DM(self.C), x)
        return float(self.C @ np.asarray(x))

    def law(self, x, w, z, t):
        """``u = sat(K y)``."""
        y = self.measured(x)
        if isinstance(y, ca.SX | ca.MX | ca.DM):
            return self.saturate(ca.DM(self.K) * y), z
        return self.saturate(self.K * y), z

    def gain_matrix(self) -> np.ndarray:
        """The equivalent state feedback ``u = −K_x x`` (``K_x = −K C``) of the linear plant."""
        return -np.outer(self.K, self.C)


class Feedforward(Controller):
    """``u = K·f``: feedforward of the measured wind force (seed Ex. 4.5).

    Parameters
    ----------
    gain : float or sequence
        Input per unit of the measured force (SI).
    disturbance : str, optional
        The disturbance to feed forward (e.g. ``"floor8.wind"``); default the total wind
        force on the building (sum over the floors).
    """

    kind = "feedforward"

    def __init__(self, gain, disturbance: str | None = None, name: str = "FF",
                 force_limit: float | None = None):
        super().__init__(name, force_limit)
        self.gain = gain
        self.disturbance = disturbance

    def design(self, ctx: DesignContext) -> None:
        """Pick the measured disturbance."""
        super().design(ctx)
        pl = ctx.plant
        names = pl.disturbance_names
        sel = np.zeros(pl.n_w)
        if self.disturbance is None:
            sel[[i for i, n in enumerate(names) if n.endswith(".wind")]] = 1.0
        elif self.disturbance in names:
            sel[names.index(self.disturbance)] = 1.0
        else:
            raise InputError(f"unknown disturbance {self.disturbance!r}; known: "
                             f"{', '.join(names)}", key=f"controller.{self.name}.disturbance")
        self.K = _gain_vector(self.gain, pl.n_u, f"controller.{self.name}.gain")
        self.selector = sel

    def law(self, x, w, z, t):
        """``u = sat(K f)``."""
        if isinstance(w, ca.SX | ca.MX | ca.DM):
            f = ca.dot(ca.DM(self.selector), w)
            return self.saturate(ca.DM(self.K) * f), z
        return self.saturate(self.K * float(self.selector @ np.asarray(w))), z
