r"""The noise terms of a Kalman filter's Riccati equation and their change.

A model :math:`x_{k+1} = A x + G w + n`, :math:`y = C x + F w + v` with
:math:`\operatorname{cov} w = Q_w`, :math:`\operatorname{cov} n = Q_x`,
:math:`\operatorname{cov} v = R_v` has the process noise
:math:`Q = G Q_w G^{\mathsf T} + Q_x`, its correlation with the readings
:math:`S = G Q_w F^{\mathsf T}` and the readings' noise
:math:`R = R_v + F Q_w F^{\mathsf T}` (the same for the discrete and the continuous
filter: :func:`reatool.control.estimator.kalman_gains`,
:func:`~reatool.control.estimator.continuous_kalman_gains`).  Their change for a change
of the covariances and of :math:`G, F` is the product rule on the same products
(:func:`noise_terms_change`, used by
:func:`reatool.control.estimator_tunables.kalman_gain_derivative`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["noise_terms", "noise_terms_change"]


def _loads(Ga: np.ndarray, W: np.ndarray, Gb: np.ndarray, Fa: np.ndarray, Fb: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r""":math:`(G_a W G_b^{\mathsf T},\ G_a W F_b^{\mathsf T},\ F_a W F_b^{\mathsf T})`."""
    return Ga @ W @ Gb.T, Ga @ W @ Fb.T, Fa @ W @ Fb.T


def noise_terms(G: np.ndarray, Qw: np.ndarray, F: np.ndarray, Rv: np.ndarray,
                Qx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The Riccati equation's :math:`Q`, :math:`S` and :math:`R` (the module docstring).

    Parameters
    ----------
    G : numpy.ndarray, (n, n_w)
    Qw : numpy.ndarray, (n_w, n_w)
    F : numpy.ndarray, (p, n_w)
    Rv : numpy.ndarray, (p, p)
    Qx : numpy.ndarray, (n, n), optional

    Returns
    -------
    Q, S, R : numpy.ndarray
        ``(n, n)``, ``(n, p)``, ``(p, p)``.
    """
    Q, S, R = _loads(G, Qw, G, F, F)
    return Q + (0 if Qx is None else Qx), S, np.asarray(Rv, float) + R


def noise_terms_change(G: np.ndarray, Qw: np.ndarray | None, F: np.ndarray, dQw: np.ndarray,
                       dRv: np.ndarray, dQx: np.ndarray | None = None,
                       dG: np.ndarray | None = None, dF: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The change of :func:`noise_terms` for a change of :math:`Q_w, R_v, Q_x, G, F`:
    :math:`\mathrm{d}Q = G\,\mathrm{d}Q_w G^{\mathsf T} + \mathrm{d}G\,Q_w G^{\mathsf T}
    + G Q_w\,\mathrm{d}G^{\mathsf T} + \mathrm{d}Q_x`, and alike for :math:`S`, :math:`R`.

    Parameters
    ----------
    G, Qw, F : numpy.ndarray
        As in :func:`noise_terms` (``Qw`` needed only with ``dG`` or ``dF``).
    dQw, dRv : numpy.ndarray
        The covariances' changes.
    dQx : numpy.ndarray, optional
        The change of the extra process noise.
    dG, dF : numpy.ndarray, optional
        The model's change.

    Returns
    -------
    dQ, dS, dR : numpy.ndarray
    """
    dQ, dS, dR = _loads(G, dQw, G, F, F)
    dQ = dQ + (0 if dQx is None else dQx)
    dR = np.asarray(dRv, float) + dR
    if dG is not None or dF is not None:
        dG = np.zeros_like(G) if dG is None else dG
        dF = np.zeros_like(F) if dF is None else dF
        Qw = np.asarray(Qw, float)
        for t in (_loads(dG, Qw, G, dF, F), _loads(G, Qw, dG, F, dF)):
            dQ, dS, dR = dQ + t[0], dS + t[1], dR + t[2]
    return dQ, dS, dR
