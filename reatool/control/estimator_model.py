r"""How an estimator's sampled model moves with a model parameter.

An estimator (:mod:`reatool.control.estimator`) is designed on the sampled model of the
loop, built from the plant's linearisation at rest :math:`(A, B, H)` and its sensors'
rows :math:`(C, D, F)` (:class:`~reatool.dynamics.sensors.SensorArray`).  A model
parameter :math:`p_i` (a story's stiffness, a damper's mass …) moves all of them; this
module gives their derivatives and those of the sampled model:

- the continuous matrices by algorithmic differentiation of the plant's symbolic
  equations and of the sensors' output expressions
  (:func:`parameter_directions`: :math:`\partial A/\partial p_i` … as the Jacobians of
  :math:`\partial f/\partial x` … in the direction :math:`e_i`);
- the zero-order hold :math:`\exp(\begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix} T)` and
  Van Loan's exponential of the shaping filters' noise by the Fréchet derivative of the
  matrix exponential (:func:`scipy.linalg.expm_frechet`);
- the augmentation with the sensors' filters (which do not depend on the model) by the
  product rule (:func:`sampled_model_derivative`, the same steps as
  :func:`reatool.control.estimator.sampled_model`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla

__all__ = ["parameter_directions", "zoh_derivative", "sampled_model_derivative"]

MODEL_MATRICES = ("A", "B", "Bp", "G", "C", "Dp", "F")
"""The matrices of the sampled model (:class:`~reatool.control.estimator.SampledModel`)."""


def parameter_directions(plant: Any, measure: ca.Function, p: np.ndarray | None = None
                         ) -> Callable[[int], dict]:
    r"""The derivatives of the linearisation at rest and of the sensors' rows with respect
    to one plant parameter.

    Parameters
    ----------
    plant : Plant
        The plant (its symbols ``x, u, w, p`` and dynamics ``f``).
    measure : casadi.Function
        ``measure(x, u, w, p) -> y``: the sensors' output expressions
        (:meth:`~reatool.dynamics.sensors.SensorArray.measurement_function`).
    p : numpy.ndarray, optional
        The parameters (default ``plant.p0``).

    Returns
    -------
    callable
        ``of(i) -> {"A", "B", "H", "C", "D", "F": d(.)/dp_i}`` (SI), with
        :math:`A = \partial f/\partial x`, :math:`B = \partial f/\partial u`,
        :math:`H = \partial f/\partial w`, :math:`C = \partial y/\partial x`,
        :math:`D = \partial y/\partial u`, :math:`F = \partial y/\partial w` at rest.
    """
    x, u, w, ps = plant.x, plant.u, plant.w, plant.p
    xdot = plant.f(x, u, w, ps)
    y = measure(x, u, w, ps)
    mats = [ca.jacobian(e, v) for e in (xdot, y) for v in (x, u, w)]
    dp = ca.SX.sym("dp", plant.n_p)
    dmats = [ca.reshape(ca.jtimes(ca.vec(m), ps, dp), m.shape[0], m.shape[1]) for m in mats]
    fun = ca.Function("dlinear", [x, u, w, ps, dp], dmats)
    at = [np.zeros(plant.n_x), np.zeros(plant.n_u), np.zeros(plant.n_w),
          np.asarray(plant.p0 if p is None else p, float)]

    def of(i: int) -> dict:
        e = np.zeros(plant.n_p)
        e[i] = 1.0
        out = fun(*at, e)
        return {k: np.array(v, float).reshape(m.shape)
                for k, v, m in zip(("A", "B", "H", "C", "D", "F"), out, mats, strict=True)}

    return of


def zoh_derivative(A: np.ndarray, B: np.ndarray, dA: np.ndarray, dB: np.ndarray,
                   T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The zero-order hold :math:`(A_d, B_d)` (:func:`reatool.numerics.zoh`) and its
    derivative for a change :math:`(\mathrm{d}A, \mathrm{d}B)`: the Fréchet derivative of
    :math:`\exp(M T)`, :math:`M = \begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix}`, in the
    direction :math:`\mathrm{d}M = \begin{bmatrix} \mathrm{d}A & \mathrm{d}B \\ 0 & 0
    \end{bmatrix}`.

    Parameters
    ----------
    A, B : numpy.ndarray
        ``(n, n)``, ``(n, m)``.
    dA, dB : numpy.ndarray
        Their changes.
    T : float
        The hold [s].

    Returns
    -------
    Ad, Bd, dAd, dBd : numpy.ndarray
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    dM = np.zeros_like(M)
    M[:n, :n], M[:n, n:] = A, B
    dM[:n, :n], dM[:n, n:] = dA, dB
    E, dE = sla.expm_frechet(M * T, dM * T)
    return E[:n, :n], E[:n, n:], dE[:n, :n], dE[:n, n:]


def _van_loan_derivative(A: np.ndarray, dA: np.ndarray, BWB: np.ndarray, T: float
                         ) -> np.ndarray:
    r"""The derivative of :math:`\int_{0}^{T} e^{A\tau} W e^{A^{\mathsf{T}}\tau} d\tau`
    (Van Loan's exponential, :math:`W` fixed) for a change :math:`\mathrm{d}A`."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    dM = np.zeros_like(M)
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, BWB, A.T
    dM[:n, :n], dM[n:, n:] = -dA, dA.T
    E, dE = sla.expm_frechet(M * T, dM * T)
    dQ = dE[n:, n:].T @ E[:n, n:] + E[n:, n:].T @ dE[:n, n:]
    return 0.5 * (dQ + dQ.T)


def sampled_model_derivative(linear: Any, sensors: Any, d: dict, sample_time: float,
                             shaped: Sequence = (), delay: float = 0.0) -> dict:
    r"""The derivative of :func:`reatool.control.estimator.sampled_model` for a change of
    the continuous model.

    Parameters
    ----------
    linear : LinearPlant
        The mechanical linearisation the model was built on.
    sensors : SensorArray
        Its sensors (their rows ``C, D, F`` and filters).
    d : dict
        The change: ``A, B, H`` of the linearisation, ``C, D, F`` of the sensors' rows
        (:func:`parameter_directions`).
    sample_time : float
        [s].
    shaped : sequence of ShapedEntries
        The random ground motions' shaping filters (they do not depend on the model).
    delay : float
        The actuator delay the model holds [s].

    Returns
    -------
    dict
        ``A, B, Bp, G, C, Dp, F`` of the sampled model's change and ``Qn`` (the change of
        the shaping filters' sampled noise covariance; None without them).
    """
    A, B, H = (np.asarray(m, float) for m in (linear.A, linear.B, linear.H))
    dA, dB, dH = (np.asarray(d[k], float).reshape(np.shape(v))
                  for k, v in (("A", A), ("B", B), ("H", H)))
    n, nu, nw = A.shape[0], B.shape[1], H.shape[1]
    s = sensors
    F0 = s.F.copy()
    dC0, dD, dF0 = (np.asarray(d[k], float).reshape(np.shape(v))
                    for k, v in (("C", s.C), ("D", s.D), ("F", s.F)))
    dF0 = dF0.copy()
    T = float(sample_time)
    np_ = sum(sh.A.shape[0] for sh in shaped)
    dQn = None
    if np_:
        Ac = np.zeros((n + np_, n + np_))
        dAc = np.zeros_like(Ac)
        Ac[:n, :n], dAc[:n, :n] = A, dA
        Bn = np.zeros((n + np_, len(shaped)))
        dCz = np.zeros((s.n_sensors, np_))
        W = np.zeros((len(shaped), len(shaped)))
        mask = np.zeros(nw, bool)
        o = n
        for j, sh in enumerate(shaped):
            k = sh.A.shape[0]
            gC = np.outer(sh.g, sh.C.ravel())
            Ac[:n, o:o + k], dAc[:n, o:o + k] = H @ gC, dH @ gC
            Ac[o:o + k, o:o + k] = sh.A
            Bn[o:o + k, j] = sh.B.ravel()
            dCz[:, o - n:o - n + k] = dF0 @ gC
            W[j, j] = 2.0 * np.pi * sh.intensity
            mask |= sh.g != 0
            o += k
        Hw, dHw = H.copy(), dH.copy()
        Hw[:, mask] = dHw[:, mask] = 0.0
        F0[:, mask] = dF0[:, mask] = 0.0
        Bc = np.vstack([np.hstack([B, Hw]), np.zeros((np_, nu + nw))])
        dBc = np.vstack([np.hstack([dB, dHw]), np.zeros((np_, nu + nw))])
        _, _, dAd, dBH = zoh_derivative(Ac, Bc, dAc, dBc, T)
        dQn = _van_loan_derivative(Ac, dAc, Bn @ W @ Bn.T, T)
        dC0 = np.hstack([dC0, dCz])
        Acur, dAcur = Ac, dAc
    else:
        _, _, dAd, dBH = zoh_derivative(A, np.hstack([B, H]), dA, np.hstack([dB, dH]), T)
        Acur, dAcur = A, dA
    dBd, dGd = dBH[:, :nu], dBH[:, nu:]
    na = n + np_
    dB1 = np.zeros((na, nu))
    if delay > 0:
        Bcur = np.vstack([B, np.zeros((np_, nu))])
        dBcur = np.vstack([dB, np.zeros((np_, nu))])
        _, Gdl, _, dGdl = zoh_derivative(Acur, Bcur, dAcur, dBcur, delay)
        if delay < T:
            E2, _, dE2, dBd = zoh_derivative(Acur, Bcur, dAcur, dBcur, T - delay)
            dB1 = dE2 @ Gdl + E2 @ dGdl
        else:
            dB1, dBd = dGdl, np.zeros((na, nu))
    nf = s.n_filter
    out = {"A": np.block([[dAd, np.zeros((na, nf))], [s.Bf @ dC0, np.zeros((nf, nf))]]),
           "B": np.vstack([dBd, np.zeros((nf, nu))]),
           "Bp": np.vstack([dB1, s.Bf @ dD]),
           "G": np.vstack([dGd, s.Bf @ dF0]).reshape(na + nf, nw),
           "C": np.hstack([s.Df @ dC0, np.zeros((s.n_sensors, nf))]),
           "Dp": s.Df @ dD, "F": s.Df @ dF0, "Qn": None}
    if dQn is not None:
        Q = np.zeros((na + nf, na + nf))
        Q[:na, :na] = dQn
        out["Qn"] = Q
    return out
