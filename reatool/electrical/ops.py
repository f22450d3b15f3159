"""Elementary functions that work on numpy arrays and on CasADi expressions alike.

The electrical models are written once; whether they are evaluated on numbers (tests,
plots) or built into a CasADi graph (the compiled switching step, the averaged model in a
symbolic closed loop) is decided by the type of the arguments.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

_CA = (ca.SX, ca.MX, ca.DM)


def symbolic(*xs: Any) -> bool:
    """Whether any argument is a CasADi matrix (SX, MX or DM)."""
    return any(isinstance(x, _CA) for x in xs)


def floor(x: Any) -> Any:
    return ca.floor(x) if symbolic(x) else np.floor(x)


def fabs(x: Any) -> Any:
    return ca.fabs(x) if symbolic(x) else np.abs(x)


def sign(x: Any) -> Any:
    return ca.sign(x) if symbolic(x) else np.sign(x)


def exp(x: Any) -> Any:
    return ca.exp(x) if symbolic(x) else np.exp(x)


def sqrt(x: Any) -> Any:
    return ca.sqrt(x) if symbolic(x) else np.sqrt(x)


def fmin(a: Any, b: Any) -> Any:
    return ca.fmin(a, b) if symbolic(a, b) else np.minimum(a, b)


def fmax(a: Any, b: Any) -> Any:
    return ca.fmax(a, b) if symbolic(a, b) else np.maximum(a, b)


def clip(x: Any, lo: Any, hi: Any) -> Any:
    return fmin(fmax(x, lo), hi)


def if_else(cond: Any, a: Any, b: Any) -> Any:
    """``a`` where ``cond`` else ``b`` (both evaluated)."""
    if symbolic(cond, a, b):
        return ca.if_else(cond, a, b)
    return np.where(cond, a, b)


def as_float(x: Any) -> Any:
    """Comparison results as 0.0/1.0 (numpy booleans become floats)."""
    return x if symbolic(x) else np.asarray(x, dtype=float)


def wrap(x: Any, period: float) -> Any:
    """``x`` modulo ``period`` in [0, period)."""
    return x - period * floor(x / period)


def stack3(a: Any, b: Any, c: Any) -> Any:
    """Three phase quantities as a 3-vector (CasADi) or along a last axis (numpy)."""
    if symbolic(a, b, c):
        return ca.vertcat(a, b, c)
    return np.stack(np.broadcast_arrays(a, b, c), axis=-1)


def split3(x: Any) -> tuple[Any, Any, Any]:
    """The three phase components of a 3-vector or of an array with last axis 3."""
    if symbolic(x):
        return x[0], x[1], x[2]
    x = np.asarray(x, dtype=float)
    return x[..., 0], x[..., 1], x[..., 2]


def total3(x: Any) -> Any:
    """Sum over the three phases."""
    a, b, c = split3(x)
    return a + b + c


NO_LIMIT = 1e300
"""What `first_crossing` returns where there is no crossing."""


def first_crossing(a: Any, b: Any, h: Any) -> Any:
    """The smallest ``σ ≥ 0`` where ``a σ + b σ²`` rises through ``h ≥ 0``.

    :data:`NO_LIMIT` where it never does.  The roots are taken in the form without
    cancellation: ``2h/(a + √(a² + 4bh))`` for ``a > 0``, ``(√(a² + 4bh) − a)/(2b)``
    where the quadratic first dips (``a ≤ 0 < b``).
    """
    disc = a * a + 4.0 * b * h
    s = sqrt(fmax(disc, 0.0))
    up = 2.0 * h / if_else(a > 0, a + s, 1.0 + 0.0 * a)
    back = (s - a) / if_else(b > 0, 2.0 * b, 1.0 + 0.0 * b)
    return if_else(a > 0, if_else(disc >= 0, up, NO_LIMIT + 0.0 * a),
                   if_else(b > 0, back, NO_LIMIT + 0.0 * a))
