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
        Number of displacement states (default: half the states that are not Bouc–Wen
        variables, :attr:`~reatool.dynamics.linearize.LinearPlant.n_mechanical`).

    Returns
    -------
    Modes
        Frequencies [Hz], damping ratios and mode shapes, slowest first.

    Notes
    -----
    Raises `ComputationError` when ``A`` is not finite.

    Eigenvalues at (numerically) zero — the Bouc–Wen variables linearised at rest are
    integrators of the drift rate — are not modes and are left out.

    Examples
    --------
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> modes = rt.modal_analysis(rt.linearize(plant))
    >>> (1 / modes.frequencies_hz).round(2), modes.damping_ratios.round(3)
    (array([7.13, 6.07]), array([0.028, 0.018]))
    """
    if n_dof is None:
        n_dof = lin.n_mechanical // 2
    if not np.all(np.isfinite(lin.A)):
        raise ComputationError("the linearised plant has non-finite entries (overflow: "
                               "check the magnitudes of masses and stiffnesses)")
    lam, vec = np.linalg.eig(lin.A)
    scale = max(np.abs(lam).max(), 1.0)
    keep = np.abs(lam) > 1e-9 * scale
    lam, vec = lam[keep], vec[:, keep]
    osc = lam.imag > 1e-12 * scale
    wn = list(np.abs(lam[osc]))
    zeta = list(-lam[osc].real / np.abs(lam[osc]))
    eig = list(lam[osc])
    vecs = [vec[:, i] for i in np.flatnonzero(osc)]
    # an overdamped mode is a pair of real eigenvalues λ1, λ2 (ζ > 1): ωn = √(λ1 λ2),
    # ζ = −(λ1 + λ2)/(2 ωn); pairs are formed from the real eigenvalues sorted by size
    # (exact for one overdamped mode, a convention for several)
    real = np.flatnonzero(np.abs(lam.imag) <= 1e-12 * scale)
    real = real[np.argsort(np.abs(lam[real].real))]
    for a, b in zip(real[0::2], real[1::2], strict=False):
        l1, l2 = lam[a].real, lam[b].real
        w = np.sqrt(l1 * l2) if l1 * l2 > 0 else abs(l1)
        wn.append(w)
        zeta.append(-(l1 + l2) / (2 * w))
        eig.append(lam[a])
        vecs.append(vec[:, a])
    if len(real) % 2:  # an unpaired real eigenvalue: a first-order mode
        i = real[-1]
        wn.append(abs(lam[i].real))
        zeta.append(1.0)
        eig.append(lam[i])
        vecs.append(vec[:, i])
    wn, zeta, lam = np.array(wn), np.array(zeta), np.array(eig)
    vec = np.array(vecs).T if vecs else np.zeros((lin.A.shape[0], 0))
    order = np.argsort(wn)
    lam, vec, wn, zeta = lam[order], vec[:, order], wn[order], zeta[order]
    shapes = vec[:n_dof, :]
    big = np.take_along_axis(shapes, np.abs(shapes).argmax(axis=0)[None, :], axis=0)
    shapes = np.real(shapes / big)
    return Modes(wn / (2 * np.pi), zeta, shapes, lam)
