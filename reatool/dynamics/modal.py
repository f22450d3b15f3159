"""Modal analysis of a linearised plant: natural frequencies, damping ratios, shapes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reatool.dynamics.linearize import LinearPlant
from reatool.errors import ComputationError

__all__ = ["Modes", "modal_analysis"]


@dataclass
class Modes:
    """Oscillatory modes, ascending in frequency.

    Attributes
    ----------
    frequencies_hz : numpy.ndarray
        Undamped natural frequencies |λ|/2π [Hz].
    damping_ratios : numpy.ndarray
        −Re(λ)/|λ|.
    shapes : numpy.ndarray
        Displacement parts of the eigenvectors, one column per mode, normalised to a
        largest entry of 1.
    eigenvalues : numpy.ndarray
        The eigenvalue with positive imaginary part of each mode (or the real one).
    """

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray
    eigenvalues: np.ndarray


def modal_analysis(lin: LinearPlant, n_dof: int | None = None) -> Modes:
    """Modes of ``A`` (the passive plant: inputs held at zero).

    Parameters
    ----------
    lin : LinearPlant
    n_dof : int, optional
        Number of displacement states (default: the states named ``*.z``).

    Notes
    -----
    Raises `ComputationError` when ``A`` is not finite.

    Eigenvalues at (numerically) zero — the Bouc–Wen variables linearised at rest are
    integrators of the drift rate — are not modes and are left out.
    """
    if n_dof is None:
        n_dof = sum(name.endswith(".z") for name in lin.state_names)
    if not np.all(np.isfinite(lin.A)):
        raise ComputationError("the linearised plant has non-finite entries (overflow: "
                               "check the magnitudes of masses and stiffnesses)")
    lam, vec = np.linalg.eig(lin.A)
    scale = max(np.abs(lam).max(), 1.0)
    keep = (np.abs(lam) > 1e-9 * scale) & (lam.imag >= -1e-12 * scale)
    lam, vec = lam[keep], vec[:, keep]
    # real pairs (overdamped) would appear twice for one mode: keep complex ones first
    wn = np.abs(lam)
    zeta = -lam.real / wn
    order = np.argsort(wn)
    lam, vec, wn, zeta = lam[order], vec[:, order], wn[order], zeta[order]
    shapes = vec[:n_dof, :]
    big = np.take_along_axis(shapes, np.abs(shapes).argmax(axis=0)[None, :], axis=0)
    shapes = np.real(shapes / big)
    return Modes(wn / (2 * np.pi), zeta, shapes, lam)
