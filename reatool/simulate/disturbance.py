"""The disturbance vector w(t) of a plant from a set of excitations acting together."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["disturbance", "sample_data", "disturbance_preview"]


def disturbance(excitations: Sequence, plant, t: np.ndarray) -> np.ndarray:
    """Evaluate ``w`` (one force per level, then the ground acceleration) at times ``t``.

    Each excitation enters through the plant's maps (:meth:`Plant.wind_loading`,
    :meth:`Plant.ground_loading`), which place it along its ``direction`` in a plan
    model.

    Parameters
    ----------
    excitations : sequence
        Objects with ``force(t, n)`` (wind: forces on the ``n`` stories, bottom to top;
        the base of an isolated building carries none) or ``at(t)`` (a ground
        acceleration record [m/s²]).
    plant : Plant
    t : numpy.ndarray

    Returns
    -------
    numpy.ndarray, shape (n_w, len(t))
    """
    t = np.asarray(t, float)
    w = np.zeros((plant.n_w, t.size))
    n = len(plant.loaded_levels)
    for ex in excitations:
        direction = getattr(ex, "direction", None)
        if hasattr(ex, "force"):
            f = np.asarray(ex.force(t, n), float).reshape(n, t.size)
            L = plant.wind_loading(direction, getattr(ex, "position", None))
            for i in range(n):  # w[rows] += weight · f_i (exact for the planar 0/1 map)
                for row in np.flatnonzero(L[:, i]):
                    w[row, :] += f[i] if L[row, i] == 1.0 else L[row, i] * f[i]
        elif hasattr(ex, "at"):
            g = plant.ground_loading(direction)
            a = np.asarray(ex.at(t), float)
            for row in np.flatnonzero(g):
                w[row, :] += a if g[row] == 1.0 else g[row] * a
        else:
            raise TypeError(f"not an excitation: {ex!r}")
    return w


def sample_data(excitations: Sequence, plant, options, t0: float = 0.0) -> np.ndarray:
    """The disturbance of a run on the half-step grid, one column per controller sample.

    Column ``k`` holds ``[w(t_k), w(t_k + dt/2), …, w(t_k + n_sub·dt)]`` (``2 n_sub + 1``
    values of every entry of ``w``, stacked), ``t_k = t0 + k·Ts``: what a sample's
    ``n_sub`` integration steps read (each step the quadratic through its start, middle
    and end values).

    Parameters
    ----------
    excitations : sequence
    plant : Plant
    options : RunOptions
    t0 : float
        Time of the run's first sample [s].

    Returns
    -------
    numpy.ndarray, shape (n_w·(2 n_sub + 1), n_samples)
    """
    n_sub, N = options.n_sub, options.n_samples
    t = np.arange(2 * n_sub * N + 1) * (options.dt / 2)
    if t0:
        t = t + t0
    w = disturbance(excitations, plant, t)  # (n_w, 2 n_sub N + 1)
    idx = (2 * n_sub * np.arange(N))[:, None] + np.arange(2 * n_sub + 1)[None, :]
    return w[:, idx].transpose(1, 2, 0).reshape(N, -1).T


def disturbance_preview(excitations: Sequence, plant):
    """The run's disturbance as a function of time, for controllers with a preview.

    Returns
    -------
    callable
        ``preview(t) -> w`` with ``t`` an array of times [s] (N,) and ``w`` of shape
        (N, n_w), one row per time (the transpose of :func:`disturbance`).
    """
    excitations = list(excitations)

    def preview(t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        return disturbance(excitations, plant, t).T

    return preview
