"""The disturbance vector w(t) of a plant from a set of excitations acting together."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["disturbance", "sample_data", "disturbance_preview", "loaded_entries", "step_data"]


def _loadings(excitations: Sequence, plant) -> list[tuple[object, str, np.ndarray]]:
    """Per excitation how it enters ``w``: ``(ex, "force", L)`` or ``(ex, "at", g)``."""
    out = []
    for ex in excitations:
        direction = getattr(ex, "direction", None)
        if hasattr(ex, "force"):
            out.append((ex, "force", plant.wind_loading(direction,
                                                        getattr(ex, "position", None))))
        elif hasattr(ex, "at"):
            out.append((ex, "at", plant.ground_loading(direction)))
        else:
            raise TypeError(f"not an excitation: {ex!r}")
    return out


def loaded_entries(excitations: Sequence, plant) -> np.ndarray:
    """The entries of ``w`` that the excitations load (the others stay zero), sorted."""
    rows: set[int] = set()
    for _, kind, L in _loadings(excitations, plant):
        rows.update(int(r) for r in np.flatnonzero(L.any(axis=1) if kind == "force" else L))
    return np.array(sorted(rows), int)


def disturbance(excitations: Sequence, plant, t: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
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
    rows : numpy.ndarray of int, optional
        Only these entries of ``w`` (at least those :func:`loaded_entries` gives).

    Returns
    -------
    numpy.ndarray, shape (n_w, len(t)) or (len(rows), len(t))
    """
    t = np.asarray(t, float)
    rows = np.arange(plant.n_w) if rows is None else np.asarray(rows, int)
    where = {int(r): i for i, r in enumerate(rows)}
    w = np.zeros((len(rows), t.size))
    n = len(plant.loaded_levels)
    for ex, kind, L in _loadings(excitations, plant):
        if kind == "force":
            f = np.asarray(ex.force(t, n), float).reshape(n, t.size)
            for i in range(n):  # w[rows] += weight · f_i (exact for the planar 0/1 map)
                for row in np.flatnonzero(L[:, i]):
                    r = where[int(row)]
                    w[r, :] += f[i] if L[row, i] == 1.0 else L[row, i] * f[i]
        else:
            a = np.asarray(ex.at(t), float)
            for row in np.flatnonzero(L):
                r = where[int(row)]
                w[r, :] += a if L[row] == 1.0 else L[row] * a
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
    t = _half_grid(options, t0)
    w = disturbance(excitations, plant, t)  # (n_w, 2 n_sub N + 1)
    idx = (2 * n_sub * np.arange(N))[:, None] + np.arange(2 * n_sub + 1)[None, :]
    return w[:, idx].transpose(1, 2, 0).reshape(N, -1).T


def _half_grid(options, t0: float) -> np.ndarray:
    t = np.arange(2 * options.n_sub * options.n_samples + 1) * (options.dt / 2)
    return t + t0 if t0 else t


def step_data(excitation_sets: Sequence[Sequence], plant, options, t0: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
    """The disturbance of runs per integration step, only the entries of ``w`` some set
    loads: what the matrix-form engines read.

    Parameters
    ----------
    excitation_sets : sequence of sequences
        Per column (run), the excitations acting together.
    plant : Plant
    options : RunOptions
    t0 : float
        Time of the first sample [s].

    Returns
    -------
    W3 : numpy.ndarray, shape (n_columns, n_samples n_sub, 3 n_a)
        Per column and step the values at its start, middle and end of the entries
        ``active`` (the values :func:`sample_data` holds, in the order of
        :func:`reatool.simulate._matrix_loop.step_disturbance`, the other entries left out).
    active : numpy.ndarray of int, shape (n_a,)
    """
    sets = [list(s) for s in excitation_sets]
    active = np.array(sorted(set().union(*(loaded_entries(s, plant).tolist()
                                          for s in sets))), int)
    t = _half_grid(options, t0)
    S = options.n_sub * options.n_samples
    na = len(active)
    W3 = np.empty((len(sets), S, 3 * na))
    for c, s in enumerate(sets):
        w = disturbance(s, plant, t, active)  # (n_a, 2 S + 1)
        for m in range(3):
            W3[c, :, m * na:(m + 1) * na] = w[:, m:m + 2 * S:2].T
    return W3, active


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
