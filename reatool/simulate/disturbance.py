"""The disturbance vector w(t) of a plant from a set of excitations acting together."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["disturbance"]


def disturbance(excitations: Sequence, plant, t: np.ndarray) -> np.ndarray:
    """Evaluate ``w`` (one force per level, then the ground acceleration) at times ``t``.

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
    stories = [i for i, name in enumerate(plant.disturbance_names[:-1])
               if name != "base.wind"]
    for ex in excitations:
        if hasattr(ex, "force"):
            w[stories, :] += np.asarray(ex.force(t, len(stories)), float).reshape(
                len(stories), t.size)
        elif hasattr(ex, "at"):
            w[-1, :] += np.asarray(ex.at(t), float)
        else:
            raise TypeError(f"not an excitation: {ex!r}")
    return w
