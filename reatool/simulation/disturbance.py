"""The disturbance vector w(t) of a plant from a set of excitations acting together.

The engines read the disturbance per integration step as the quadratic through its
values at the step's start, middle and end (:doc:`/theory/discretisation`).  A wind is
sampled there.  A ground record is its samples joined by straight lines
(:meth:`reatool.excitation.GroundRecord.at`); where no record sample falls strictly
inside a step (the record's step a whole multiple of the run's, its samples on the
run's steps) that quadratic is the record itself and the run is exact for it.  Where
record samples fall inside a step (a record sampled finer than the run's step, or off
its grid), a quadratic cannot follow the record's kinks: the step's middle value is then
set so that the quadratic has the record's mean over the step (its integral, and for a
kink at the middle also its first moment, are the record's), not the record's value
there.  Such a run is not exact for the record; :func:`record_step_notes` says so, with
the step that would be.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["disturbance", "sample_data", "disturbance_preview", "loaded_entries", "step_data",
           "record_step_notes"]

_ON_GRID = 1e-9
"""A record sample within this fraction of a step of a step boundary is on it."""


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
    """The entries of ``w`` that the excitations load (the others stay zero), sorted.

    Parameters
    ----------
    excitations : sequence
        Wind and ground-motion objects acting together.
    plant : Plant
        The plant whose ``w`` they load.

    Returns
    -------
    numpy.ndarray of int
        Indices into ``w``, ascending.

    Raises
    ------
    TypeError
        An object that is no excitation.
    """
    rows: set[int] = set()
    for _, kind, L in _loadings(excitations, plant):
        rows.update(int(r) for r in np.flatnonzero(L.any(axis=1) if kind == "force" else L))
    return np.array(sorted(rows), int)


def _inside(record, t: np.ndarray) -> np.ndarray:
    """Per step of the half-step grid ``t`` (steps :math:`[t_{2j}, t_{2j+2}]`), whether a knot
    of the record (:attr:`GroundRecord.knots`) falls strictly inside it."""
    tk = record.knots[0]
    ta, tb = t[0:-1:2], t[2::2]
    tol = _ON_GRID * (tb - ta)
    return np.searchsorted(tk, tb - tol, "left") > np.searchsorted(tk, ta + tol, "right")


def _record_values(record, t: np.ndarray, half_steps: bool) -> np.ndarray:
    """The record at ``t``; on a half-step grid the middle value of each step that a
    record sample falls inside is that of the quadratic with the record's mean over the
    step (Simpson: mean = (a + 4 m + b) / 6)."""
    a = np.asarray(record.at(t), float)
    if not half_steps or t.size < 3 or not hasattr(record, "integral"):
        return a
    inside = np.flatnonzero(_inside(record, t))
    if inside.size:
        a = a.copy()
        ta, tb = t[2 * inside], t[2 * inside + 2]
        I = np.asarray(record.integral(np.concatenate([ta, tb])), float)
        mean = (I[inside.size:] - I[:inside.size]) / (tb - ta)
        a[2 * inside + 1] = (6.0 * mean - a[2 * inside] - a[2 * inside + 2]) / 4.0
    return a


def record_step_notes(excitations: Sequence, options, t0: float = 0.0) -> list[str]:
    """One line per ground record whose samples fall inside the run's integration steps
    (sampled finer than ``dt``, or off its grid): the run reads it through one quadratic
    per step with the record's mean over the step (see the module notes), not exactly.

    Parameters
    ----------
    excitations : sequence
    options : RunOptions
    t0 : float
        Time of the run's first sample [s].

    Returns
    -------
    list of str
    """
    out = []
    end = t0 + options.duration
    for ex in excitations:
        if not (hasattr(ex, "at") and hasattr(ex, "knots")):
            continue
        tk = ex.knots[0]
        r = (tk[(tk > t0) & (tk < end)] - t0) / options.dt  # knots in the run, in steps
        off = np.abs(r - np.round(r)) > _ON_GRID
        steps = int(np.unique(np.floor(r[off])).size)
        if steps:
            name = getattr(ex, "name", "") or "a ground record"
            out.append(f"record {name} (step {ex.dt:g} s) has samples inside {steps:,} of the "
                       f"run's {options.dt:g} s steps: each such step reads it as the "
                       "quadratic with the record's mean over the step, not exactly "
                       f"(dt = {ex.dt:g} s steps it exactly)")
    return out


def disturbance(excitations: Sequence, plant, t: np.ndarray,
                rows: np.ndarray | None = None, *, half_steps: bool = False) -> np.ndarray:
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
    half_steps : bool
        ``t`` is a run's half-step grid (start, middle, end of each step, shared ends):
        a record's middle value in a step that record samples fall inside is the
        quadratic's that has the record's mean over the step (module notes).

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
            a = _record_values(ex, t, half_steps)
            for row in np.flatnonzero(L):
                r = where[int(row)]
                w[r, :] += a if L[row] == 1.0 else L[row] * a
    return w


def sample_data(excitations: Sequence, plant, options, t0: float = 0.0) -> np.ndarray:
    r"""The disturbance of a run on the half-step grid, one column per controller sample.

    Column ``k`` holds
    :math:`[w(t_k), w(t_k + \mathrm{d}t/2), \ldots, w(t_k + n_\mathrm{sub}\,\mathrm{d}t)]`
    (:math:`2 n_\mathrm{sub} + 1`
    values of every entry of ``w``, stacked), :math:`t_k = t_0 + k T_s`: what a sample's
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
    w = disturbance(excitations, plant, t, half_steps=True)  # (n_w, 2 n_sub N + 1)
    idx = (2 * n_sub * np.arange(N))[:, None] + np.arange(2 * n_sub + 1)[None, :]
    return w[:, idx].transpose(1, 2, 0).reshape(N, -1).T


def _half_grid(options, t0: float) -> np.ndarray:
    t = np.arange(2 * options.n_sub * options.n_samples + 1) * (options.dt / 2)
    return t + t0 if t0 else t


def step_data(excitation_sets: Sequence[Sequence], plant, options, t0: float = 0.0,
              n_samples: int | None = None) -> tuple[np.ndarray, np.ndarray]:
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
    n_samples : int, optional
        Only the first ``n_samples`` samples (the longest column of a batch shorter than
        the run; default all of ``options``).

    Returns
    -------
    W3 : numpy.ndarray, shape (n_columns, n_samples n_sub, 3 n_a)
        Per column and step the values at its start, middle and end of the entries
        ``active`` (the values :func:`sample_data` holds, in the order of
        :func:`reatool.simulation._matrix_loop.step_disturbance`, the other entries left out).
    active : numpy.ndarray of int, shape (n_a,)
    """
    sets = [list(s) for s in excitation_sets]
    active = np.array(sorted(set().union(*(loaded_entries(s, plant).tolist()
                                          for s in sets))), int)
    N = options.n_samples if n_samples is None else min(int(n_samples), options.n_samples)
    S = options.n_sub * N
    t = _half_grid(options, t0)[:2 * S + 1]
    na = len(active)
    W3 = np.empty((len(sets), S, 3 * na))
    for c, s in enumerate(sets):
        w = disturbance(s, plant, t, active, half_steps=True)  # (n_a, 2 S + 1)
        for m in range(3):
            W3[c, :, m * na:(m + 1) * na] = w[:, m:m + 2 * S:2].T
    return W3, active


def disturbance_preview(excitations: Sequence, plant):
    """The run's disturbance as a function of time, for controllers with a preview.

    Parameters
    ----------
    excitations : sequence
        Wind and ground-motion objects acting together.
    plant : Plant
        The plant whose ``w`` they load.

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
