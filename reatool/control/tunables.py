"""A designed controller's differentiable numbers: :class:`Tunables`.

``Controller.tunables(ctx)`` writes the controller's law as a function of a parameter
vector ``θ`` (SI) so that a closed-loop run can be differentiated with respect to it
(:mod:`reatool.analysis.sensitivity`), and says which study paths (``controller.LQ.R``)
move which entries of ``θ`` and how the design follows a model parameter.  The helpers
below build the gain laws ``u = sat(K·s)`` that the linear kinds share.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["Tunables", "gain_law", "unit_vector", "add_limit_path", "add_vector_gain_paths"]


@dataclass
class Tunables:
    """A controller's law as a function of a parameter vector ``θ``.

    Attributes
    ----------
    theta0 : numpy.ndarray
        Nominal ``θ`` (SI).
    law : callable or None
        ``law(x, w, z, t, θ) -> (u, z_next)``; None: the controller's own law (no ``θ``).
    paths : dict
        ``{path: (P, dθ/dP)}`` for every parameter path of this controller.
    model_dtheta : callable or None
        ``model_dtheta(i) -> dθ/dp_i``: how the design follows model parameter ``i``
        (None: it does not).
    note : str or None
        Set when the design depends on the model but is held fixed.
    """

    theta0: np.ndarray
    law: Callable | None
    paths: dict[str, tuple[float, np.ndarray]]
    model_dtheta: Callable | None = None
    note: str | None = None


def gain_law(K0: np.ndarray, force_limit: float | None,
             signal: Callable) -> tuple[np.ndarray, Callable]:
    """``θ = [vec(K) row by row, (force_limit)]`` and the law ``u = sat(signal(K, x, w))``.

    Parameters
    ----------
    K0 : numpy.ndarray, shape (n_u, k)
        The nominal gain.
    force_limit : float or None
        The saturation (the last entry of ``θ`` when given).
    signal : callable
        ``signal(K, x, w) -> u`` in CasADi: ``-K x`` for state feedback, ``K (C x)`` for
        an output, ``K (s·w)`` for a measured disturbance.

    Returns
    -------
    theta0 : numpy.ndarray
    law : callable
        ``law(x, w, z, t, θ) -> (u, z)``.
    """
    nu = K0.shape[0]
    nk = K0.size
    theta0 = np.concatenate([K0.ravel(), [] if force_limit is None else [float(force_limit)]])

    def law(x, w, z, t, th):
        K = ca.reshape(th[:nk], K0.shape[1], nu).T  # row-major θ
        u = signal(K, x, w)
        if force_limit is not None:
            u = ca.fmin(ca.fmax(u, -th[nk]), th[nk])
        return u, z

    return theta0, law


def unit_vector(n: int, i: int | Sequence[int]) -> np.ndarray:
    """``e_i`` of length ``n`` (ones at every index of ``i``)."""
    e = np.zeros(n)
    e[i] = 1.0
    return e


def add_limit_path(paths: dict, name: str, force_limit: float | None, n_theta: int) -> None:
    """``controller.<name>.force_limit`` → the last entry of ``θ`` (where there is a limit)."""
    if force_limit is not None:
        paths[f"controller.{name}.force_limit"] = (float(force_limit),
                                                   unit_vector(n_theta, n_theta - 1))


def add_vector_gain_paths(paths: dict, name: str, K: np.ndarray, input_names: Sequence[str],
                          n_theta: int) -> None:
    """``controller.<name>.gain`` (all entries at once, where they are equal) and
    ``controller.<name>.gain.<input>`` (with several inputs) of a gain vector ``θ[:n_u]``."""
    pre = f"controller.{name}.gain"
    if np.allclose(K, K[0]):
        paths[pre] = (float(K[0]), unit_vector(n_theta, list(range(K.size))))
    if K.size > 1:
        for i, n in enumerate(input_names):
            paths[f"{pre}.{n}"] = (float(K[i]), unit_vector(n_theta, i))
