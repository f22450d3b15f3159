r"""The differentiable numbers of an output-feedback controller: its sensors' and its
Kalman filter's (:meth:`OutputFeedback.tunables
<reatool.control.estimator.OutputFeedback.tunables>`).

The law of a controller on an estimate is written as a function of

.. math::

   \theta = [\theta_\mathrm{inner},\ \text{gain},\ (N),\ \text{noise RMS},\
   \text{bias},\ \text{gain error},\ (\text{filters}),\ (\text{model}),\ p]

(matrices row by row)

— the inner law's own numbers (an LQR's gain …), the estimator's gain on the innovation
(``M`` in the current form, with the noise-correlation gain ``N``; ``L`` in the predictor
form), then, per sensor, the RMS of its noise (the sensors that have noise: the noise
stream is a fixed, seeded sequence of unit draws scaled by the RMS), its bias and its
gain error; with a Kalman filter on filtered sensors also the filters' matrices
``Af, Bf, Cf, Df``; where the estimator follows the model, its model
``A, B, Bp, C, Dp`` (which holds the filters); last, the plant's parameters ``p`` at
which the sensors read the plant (their output expressions).  Paths (SI values):

- ``sensor.<name>.noise``: the reading's noise *and* the Kalman filter designed with it
  (:math:`R_v = \mathrm{noise}^2 + \mathrm{step}^2/12`), through the implicit
  derivative of the filter's Riccati equation (:func:`kalman_gain_derivative`); an
  observer's gain does not depend on it;
- ``sensor.<name>.bias``, ``sensor.<name>.gain_error``: the reading only (the estimator
  is designed on the nominal sensor and does not know them);
- ``controller.<name>.process_noise.<disturbance>`` (one loaded entry's RMS per sample)
  and ``controller.<name>.process_noise`` (every white entry, where they are equal): the
  Kalman filter's process model;
- ``sensor.<name>.filter.cutoff`` [Hz] (a Kalman filter): the sensor's digital filter
  (:func:`filter_derivative`), the estimator's model that holds it and the gains
  redesigned on that model (the Riccati derivative with the model's change);
- ``controller.<name>.noise_scale``: the factor :math:`s` of the readings' noise the
  filter is designed with (:math:`R_v = s^2 (\mathrm{noise}^2 + \mathrm{step}^2/12)`;
  the run's noise is unchanged);
- the inner law's paths (``controller.<name>.Q.<state>``, ``.R``, ``.force_limit``).

A model parameter :math:`p_i` (``story.<i>.stiffness``, ``damper.<name>.mass`` …) moves
the plant *and* the designs on it, so that the derivative is the slope of a sweep of
:math:`p_i` with the designs redone at every point:

- the readings: the plant's own output expressions at the run's state and parameters
  (the :math:`p` block of :math:`\theta`), as in a run;
- the inner law's design, as without an estimator (a continuous LQR's Riccati
  derivative);
- the estimator's model: the linearisation's and the sensors' rows' derivatives by AD of
  the plant's symbolic equations, the sampled model's by the Fréchet derivative of the
  zero-order hold's (and the shaping filters' Van Loan) exponential
  (:mod:`reatool.control.estimator_model`);
- its gains: a Kalman filter's through the Riccati derivative with the model's change
  (:func:`kalman_gain_derivative`, with the change of the shaping filters' sampled
  noise), an observer's on one reading by the implicit function of the placement
  (:func:`observer_gain_derivative`: its poles held).

Held fixed (a note says so): an observer on several readings (scipy's robust placement
picks one of the many gains that place the same poles, not a smooth function of the
model) or with repeated poles keeps its model and gains; a plant whose sensors read
states beyond the measured ones (a hysteretic story's) keeps its whole design fixed.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla

from reatool.control.estimator_model import parameter_directions
from reatool.control.kalman_noise import noise_terms, noise_terms_change
from reatool.control.tunables import (
    Tunables,
    add_limit_path,
    add_vector_gain_paths,
    limit_entries,
    unit_vector,
)

__all__ = ["kalman_gain_derivative", "filter_derivative", "observer_gain_derivative",
           "output_feedback_tunables", "sensor_feedback_tunables"]


def kalman_gain_derivative(A: np.ndarray, G: np.ndarray, C: np.ndarray, F: np.ndarray,
                           gains: dict, dQw: np.ndarray, dRv: np.ndarray,
                           dQx: np.ndarray | None = None, *, Qw: np.ndarray | None = None,
                           dA: np.ndarray | None = None, dG: np.ndarray | None = None,
                           dC: np.ndarray | None = None, dF: np.ndarray | None = None
                           ) -> dict:
    r"""The change of a steady-state discrete Kalman filter's gains (:func:`reatool.control.
    estimator.kalman_gains`) for a change of its noise covariances and of its model.

    With :math:`Q = G Q_w G^{\mathsf T} + Q_x`, :math:`S = G Q_w F^{\mathsf T}`,
    :math:`R = R_v + F Q_w F^{\mathsf T}`, the a-priori covariance solves
    :math:`P = A P A^{\mathsf T} + Q - W \Sigma^{-1} W^{\mathsf T}`
    (:math:`W = A P C^{\mathsf T} + S`, :math:`\Sigma = C P C^{\mathsf T} + R`); its
    derivative is the discrete Lyapunov equation

    .. math::

       \mathrm{d}P = A_L\,\mathrm{d}P\,A_L^{\mathsf T} + E, \qquad A_L = A - L C,

       E = \mathrm{d}A\,P A^{\mathsf T} + A P\,\mathrm{d}A^{\mathsf T} + \mathrm{d}Q
       - \mathrm{d}W L^{\mathsf T} - L\,\mathrm{d}W^{\mathsf T}
       + L\,\mathrm{d}\Sigma_0 L^{\mathsf T},

    with :math:`\mathrm{d}W = \mathrm{d}A\,P C^{\mathsf T} + A P\,\mathrm{d}C^{\mathsf T}
    + \mathrm{d}S` and :math:`\mathrm{d}\Sigma_0 = \mathrm{d}C\,P C^{\mathsf T}
    + C P\,\mathrm{d}C^{\mathsf T} + \mathrm{d}R`; then
    :math:`\mathrm{d}\Sigma = C\,\mathrm{d}P\,C^{\mathsf T} + \mathrm{d}\Sigma_0`,
    :math:`\mathrm{d}M = (\mathrm{d}P\,C^{\mathsf T} + P\,\mathrm{d}C^{\mathsf T}
    - M\,\mathrm{d}\Sigma)\Sigma^{-1}`,
    :math:`\mathrm{d}N = (\mathrm{d}S - N\,\mathrm{d}\Sigma)\Sigma^{-1}` and
    :math:`\mathrm{d}L = \mathrm{d}A\,M + A\,\mathrm{d}M + \mathrm{d}N`.

    Parameters
    ----------
    A, G, C, F : numpy.ndarray
        The model (``F`` the direct term of ``w`` in the readings).
    gains : dict
        The filter: ``P``, ``Sigma``, ``M``, ``N``, ``L`` (``kalman_gains``' result).
    dQw : numpy.ndarray, (n_w, n_w)
        The change of the disturbance's covariance.
    dRv : numpy.ndarray, (p, p)
        The change of the readings' noise covariance.
    dQx : numpy.ndarray, (n, n), optional
        The change of the extra process noise.
    Qw : numpy.ndarray, optional
        The disturbance's covariance (needed with ``dG`` or ``dF``).
    dA, dG, dC, dF : numpy.ndarray, optional
        The change of the model.

    Returns
    -------
    dict
        ``dP``, ``dM``, ``dN``, ``dL``.
    """
    P, Sig, M, N, L = (np.asarray(gains[k], float) for k in ("P", "Sigma", "M", "N", "L"))
    dA = np.zeros_like(A) if dA is None else dA
    dC = np.zeros_like(C) if dC is None else dC
    dQ, dS, dR = noise_terms_change(G, Qw, F, dQw, dRv, dQx, dG, dF)
    AL = A - L @ C
    dW = dA @ P @ C.T + A @ P @ dC.T + dS
    dS0 = dC @ P @ C.T + C @ P @ dC.T + dR
    E = dA @ P @ A.T + A @ P @ dA.T + dQ - dW @ L.T - L @ dW.T + L @ dS0 @ L.T
    dP = sla.solve_discrete_lyapunov(AL, 0.5 * (E + E.T))
    dP = 0.5 * (dP + dP.T)
    dSig = C @ dP @ C.T + dS0
    dM = np.linalg.solve(Sig.T, (dP @ C.T + P @ dC.T - M @ dSig).T).T
    dN = np.linalg.solve(Sig.T, (dS - N @ dSig).T).T
    return {"dP": dP, "dM": dM, "dN": dN, "dL": dA @ M + A @ dM + dN}


def filter_derivative(kind: str, order: int, cutoff: float, T: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The derivative of a sensor's digital low-pass filter ``(A, B, C, D)`` with
    respect to its cutoff [per Hz].

    The realization is scipy's (``butter`` / ``bessel(norm="mag")`` at the sample rate
    :math:`1/T`, then ``zpk2ss``: the controllable canonical form of the transfer
    function): the analog prototype's poles :math:`p_i` scaled by the pre-warped
    :math:`\omega = 4 \tan(\pi f T)` (normalised frequency), mapped by the bilinear
    transform :math:`z_i = (4 + \omega p_i)/(4 - \omega p_i)`, the zeros at :math:`-1`
    and the gain :math:`k \omega^n / \prod_i (4 - \omega p_i)`; the derivatives of the
    polynomial coefficients follow from
    :math:`\mathrm{d}z_i/\mathrm{d}\omega = 8 p_i / (4 - \omega p_i)^2`.

    Parameters
    ----------
    kind : {"butterworth", "bessel"}
    order : int
    cutoff : float
        [Hz].
    T : float
        The sample time [s].

    Returns
    -------
    dA, dB, dC, dD : numpy.ndarray
        Shaped as the filter's ``(n, n), (n, 1), (1, n), (1, 1)``.
    """
    import scipy.signal as ss  # on first use

    _, p0, k0 = ss.buttap(order) if kind == "butterworth" else ss.besselap(order,
                                                                            norm="mag")
    n = order
    x = np.pi * cutoff * T
    wo, dwo = 4.0 * np.tan(x), 4.0 * np.pi * T / np.cos(x) ** 2
    den = 4.0 - wo * p0
    pd = (4.0 + wo * p0) / den
    dpd = 8.0 * p0 / den ** 2 * dwo
    kd = float(np.real(k0 * wo ** n / np.prod(den)))
    dkd = kd * float(np.real(n / wo + np.sum(p0 / den))) * dwo
    a = np.real(np.poly(pd))
    da = np.zeros(n + 1, complex)
    for i in range(n):
        da[1:] -= dpd[i] * np.poly(np.delete(pd, i))
    da = np.real(da)
    binom = np.real(np.poly(-np.ones(n)))
    b, db = kd * binom, dkd * binom
    dA = np.zeros((n, n))
    dA[0] = -da[1:]
    dC = (db[1:] - db[0] * a[1:] - b[0] * da[1:]).reshape(1, n)
    return dA, np.zeros((n, 1)), dC, np.array([[db[0]]])


def output_feedback_tunables(c: Any, ctx: Any, model_of: Callable | None = None,
                             model_derivative: Callable | None = None) -> Tunables:
    r"""The law of an output-feedback controller as a function of :math:`\theta` (the
    module docstring).

    Parameters
    ----------
    c : OutputFeedback
        A designed controller on an estimate.
    ctx : DesignContext
        The context it was designed in.
    model_of : callable, optional
        ``model_of(sensors) -> SampledModel``: the estimator's model built on sensors
        with other filter matrices (as designed otherwise); with it, a Kalman filter on
        filtered sensors has the paths ``sensor.<name>.filter.cutoff``.
    model_derivative : callable, optional
        ``model_derivative(sensors, d) -> dict``: the change of the estimator's model for
        a change ``d`` of the linearisation and of the sensors' rows
        (:func:`reatool.control.estimator_model.sampled_model_derivative`); with it, the
        estimator follows a model parameter (its model and gains redesigned).

    Returns
    -------
    Tunables
    """
    d, sa = c.parts()
    m = d.model
    pl = ctx.plant
    if pl.n_measured != pl.n_x:  # the law reads the measured states, the sensors more
        return Tunables(np.zeros(0), None, {}, note=(
            f"controller {c.name!r}: its sensors read plant states beyond the measured "
            "ones (a hysteretic story): its design is held fixed and its numbers are not "
            "parameters here"))
    nx, nu, nss = m.A.shape[0], c.n_input, sa.n_state
    ns, nn = sa.n_sensors, sa.n_noise
    p = m.C.shape[0]
    ti = c.inner.tunables(ctx)
    n_i = ti.theta0.size
    current = d.form == "current"
    G1 = np.asarray(d.M if current else d.L, float).reshape(nx, p)
    Nc = np.asarray(d.N, float).reshape(nx, p)
    specs = sa.specs
    kalman = d.kind == "kalman" and getattr(d, "covariances", None) is not None
    filtered = kalman and sa.n_filter > 0 and model_of is not None
    # the estimator follows a model parameter: a Kalman filter (its Riccati derivative),
    # an observer on one reading (its placed gain is unique); an observer on several
    # readings is placed by scipy's robust iteration among many gains of the same poles
    placed_one = d.kind == "observer" and p == 1 and _distinct(np.asarray(d.poles))
    follows = model_derivative is not None and (kalman or placed_one)
    filt = [np.asarray(v, float) for v in (sa.Af, sa.Bf, sa.Cf, sa.Df)] if filtered else []
    mats = ([np.asarray(v, float) for v in (m.A, m.B, m.Bp, m.C, m.Dp)]
            if filtered or follows else [])
    p0 = np.asarray(pl.p0, float)
    blocks = [ti.theta0, G1.ravel()] + ([Nc.ravel()] if current else []) + [
        np.array([specs[i].noise for i in sa.noisy], float),
        np.array([s.bias for s in specs], float),
        np.array([s.gain_error for s in specs], float)] + [v.ravel() for v in filt + mats] \
        + [p0]
    theta0 = np.concatenate(blocks)
    nt = theta0.size
    o_g = n_i
    o_n = o_g + G1.size
    o_s = o_n + (Nc.size if current else 0)
    o_b = o_s + nn
    o_e = o_b + ns
    o_f = o_e + ns
    o_m = o_f + sum(v.size for v in filt)
    o_p = o_m + sum(v.size for v in mats)  # the plant's parameters the sensors read
    inner_law = ti.law
    if inner_law is None:
        def inner_law(x, w, z, t, th):
            return c.inner.law(x, w, z, t)
    measure = sa.measurement_function(pl)
    fixed = [ca.DM(np.asarray(v, float)) for v in (m.A, m.B, m.Bp, m.C, m.Dp)]

    def law(x, w, z, t, th):
        z = ca.vec(z)
        xh, up = z[:nx], z[nx:nx + nu]
        s, zi = z[nx + nu:nx + nu + nss], z[nx + nu + nss:]
        y = measure(x, up, w, th[o_p:])
        Am, Bm, Bpm, Cm, Dpm = _unpack(th, o_m, mats) if mats else fixed
        r, s1 = sa.read(x, up, w, s, y, noise=th[o_s:o_b] if nn else None,
                        bias=th[o_b:o_e], gain_error=th[o_e:o_f],
                        filters=tuple(_unpack(th, o_f, filt)) if filtered else None)
        innov = r - ca.mtimes(Cm, xh) - ca.mtimes(Dpm, up)
        K1 = ca.reshape(th[o_g:o_n], p, nx).T  # row-major θ
        if current:
            xr = xh + ca.mtimes(K1, innov)
            Nn = ca.reshape(th[o_n:o_s], p, nx).T
        else:
            xr, Nn = xh, K1
        u, zi1 = inner_law(xr[:m.n_m], w, zi, t, th[:n_i])
        u = ca.vec(u)
        xn = ca.mtimes(Am, xr) + ca.mtimes(Bm, u) + ca.mtimes(Bpm, up) + ca.mtimes(Nn, innov)
        parts = [xn, u] + ([s1] if nss else []) + ([ca.vec(zi1)] if c.inner.n_state else [])
        return u, ca.vertcat(*parts)

    pad = np.zeros(nt - n_i)
    paths: dict[str, tuple[float, np.ndarray]] = {
        k: (v, np.concatenate([dv, pad])) for k, (v, dv) in ti.paths.items()}
    gain_dir = _gain_directions(d, nt, o_g, o_n, current) if kalman else None
    nw = pl.n_w
    for j, i in enumerate(sa.noisy):
        s = specs[i]
        dth = unit_vector(nt, o_s + j)
        if gain_dir is not None:
            dRv = np.zeros((ns, ns))
            dRv[i, i] = 2.0 * s.noise * d.covariances.get("noise_scale", 1.0) ** 2
            dth = dth + gain_dir(np.zeros((nw, nw)), dRv)
        paths[f"sensor.{s.name}.noise"] = (float(s.noise), dth)
    for i, s in enumerate(specs):
        paths[f"sensor.{s.name}.bias"] = (float(s.bias), unit_vector(nt, o_b + i))
        paths[f"sensor.{s.name}.gain_error"] = (float(s.gain_error), unit_vector(nt, o_e + i))
    if gain_dir is not None:
        _process_paths(c, d, pl, paths, gain_dir)
    if filtered and gain_dir is not None and model_of is not None:
        _cutoff_paths(sa, d, nt, o_f, o_m, o_p, paths, gain_dir, model_of)
    inner_dtheta = ti.model_dtheta
    estimator_dtheta = None
    if follows and model_derivative is not None:
        of = parameter_directions(pl, measure)
        if kalman:
            assert gain_dir is not None
            estimator_dtheta = _kalman_model_direction(sa, d, nt, o_m, gain_dir, of,
                                                       model_derivative)
        else:
            estimator_dtheta = _observer_model_direction(sa, d, nt, o_g, o_n, o_m, of,
                                                         model_derivative)

    def model_dtheta(i: int) -> np.ndarray:
        dth = (np.concatenate([inner_dtheta(i), pad]) if inner_dtheta is not None
               else np.zeros(nt))
        if estimator_dtheta is not None:
            dth = dth + estimator_dtheta(i)
        dth[o_p + i] = 1.0  # the readings: the plant's outputs at the run's parameters
        return dth

    note = None
    if not follows:
        why = ""
        if d.kind == "observer":
            why = (" (an observer on several readings: its gain is one of many that place "
                   "the same poles)" if p > 1 else " (an observer with repeated poles)")
        note = (f"controller {c.name!r}: its estimator's model and gains are held at the "
                f"nominal model with respect to model parameters{why}")
    if ti.note:
        note = ti.note if note is None else f"{ti.note}; {note}"
    return Tunables(theta0, law, paths, model_dtheta, note)


def sensor_feedback_tunables(c: Any, ctx: Any) -> Tunables:
    r"""The law :math:`u = \mathrm{sat}(K r)` of a proportional controller on one
    sensor's reading as a function of :math:`\theta = [K,\ (\text{force limit}),\
    (\text{noise RMS}),\ \text{bias},\ \text{gain error},\ (\text{filter}),\ p]`:
    paths ``controller.<name>.gain`` (``.gain.<input>``), ``.force_limit`` and the
    sensor's ``noise``, ``bias``, ``gain_error`` and ``filter.cutoff`` (its digital
    filter, :func:`filter_derivative`); a model parameter moves the reading (the plant's
    output expression at the run's parameters ``p``), not the given gain.

    Parameters
    ----------
    c : SensorFeedback
        A designed controller.
    ctx : DesignContext
        The context it was designed in.

    Returns
    -------
    Tunables
    """
    c.require_design()
    sa = c.sensor_array
    pl = ctx.plant
    if pl.n_measured != pl.n_x:
        return Tunables(np.zeros(0), None, {}, note=(
            f"controller {c.name!r}: its sensor reads plant states beyond the measured "
            "ones (a hysteretic story): its numbers are not parameters here"))
    nu, nss, nn = c.n_input, sa.n_state, sa.n_noise
    K0 = np.asarray(c.inner.K, float).ravel() * np.ones(nu)
    lim = limit_entries(c.force_limit)
    spec = sa.specs[0]
    filt = [np.asarray(v, float) for v in (sa.Af, sa.Bf, sa.Cf, sa.Df)] \
        if sa.n_filter else []
    p0 = np.asarray(pl.p0, float)
    theta0 = np.concatenate([K0, lim, [spec.noise] * nn, [spec.bias, spec.gain_error]]
                            + [v.ravel() for v in filt] + [p0])
    nt = theta0.size
    o_l = nu
    o_s = o_l + lim.size
    o_b = o_s + nn
    o_f = o_b + 2
    o_p = nt - p0.size  # the plant's parameters the sensor reads
    measure = sa.measurement_function(pl)

    def law(x, w, z, t, th):
        z = ca.vec(z)
        up, s = z[:nu], z[nu:nu + nss]
        r, s1 = sa.read(x, up, w, s, measure(x, up, w, th[o_p:]),
                        noise=th[o_s:o_b] if nn else None, bias=th[o_b:o_b + 1],
                        gain_error=th[o_b + 1:o_f],
                        filters=tuple(_unpack(th, o_f, filt)) if filt else None)
        u = th[:nu] * r[0]
        if lim.size:
            L = th[o_l] if lim.size == 1 else th[o_l:o_s]
            u = ca.fmin(ca.fmax(u, -L), L)
        return u, ca.vertcat(u, *([s1] if nss else []))

    paths: dict[str, tuple[float, np.ndarray]] = {}
    add_vector_gain_paths(paths, c.name, K0, pl.input_names, nt)
    add_limit_path(paths, c.name, c.force_limit, o_s, pl.input_names)
    paths = {k: (v, np.concatenate([dv, np.zeros(nt - dv.size)]))
             for k, (v, dv) in paths.items()}
    if nn:
        paths[f"sensor.{spec.name}.noise"] = (float(spec.noise), unit_vector(nt, o_s))
    paths[f"sensor.{spec.name}.bias"] = (float(spec.bias), unit_vector(nt, o_b))
    paths[f"sensor.{spec.name}.gain_error"] = (float(spec.gain_error),
                                               unit_vector(nt, o_b + 1))
    if filt:
        f = spec.filter
        dth = np.zeros(nt)
        dth[o_f:o_p] = np.concatenate([np.asarray(v, float).ravel() for v in
                                       filter_derivative(f.kind, f.order, f.cutoff, sa.T)])
        paths[f"sensor.{spec.name}.filter.cutoff"] = (float(f.cutoff), dth)

    def model_dtheta(i: int) -> np.ndarray:  # the reading follows; the gain is given
        return unit_vector(nt, o_p + i)

    return Tunables(theta0, law, paths, model_dtheta)


def _unpack(th, offset: int, like: list) -> list:
    """Matrices shaped as ``like`` from ``th[offset:]`` (row by row)."""
    out = []
    for v in like:
        r, k = v.shape
        out.append(ca.reshape(th[offset:offset + r * k], k, r).T if r * k
                   else ca.DM.zeros(r, k))
        offset += r * k
    return out


def _cutoff_paths(sa, d, nt: int, o_f: int, o_m: int, o_p: int, paths: dict, gain_dir,
                  model_of: Callable) -> None:
    """``sensor.<name>.filter.cutoff``: the filter in the reading, the estimator's model
    (linear in the filter's matrices: its change is the model built on the filter's
    change less the model built on no filter) and the Kalman gains."""
    m = d.model
    shapes = [np.shape(v) for v in (sa.Af, sa.Bf, sa.Cf, sa.Df)]

    def on(Af, Bf, Cf, Df):
        s2 = copy.copy(sa)
        s2.Af, s2.Bf, s2.Cf, s2.Df = Af, Bf, Cf, Df
        return model_of(s2)

    base = on(*(np.zeros(sh) for sh in shapes))
    o = 0
    for i, spec in enumerate(sa.specs):
        f = spec.filter
        if f is None:
            continue
        dA, dB, dC, dD = filter_derivative(f.kind, f.order, f.cutoff, sa.T)
        k = f.order
        dPhi = [np.zeros(sh) for sh in shapes]
        dPhi[0][o:o + k, o:o + k] = dA
        dPhi[1][o:o + k, i:i + 1] = dB
        dPhi[2][i:i + 1, o:o + k] = dC
        dPhi[3][i, i] = dD[0, 0]
        o += k
        dm = on(*dPhi)
        dmod = {n: np.asarray(getattr(dm, n), float) - np.asarray(getattr(base, n), float)
                for n in ("A", "B", "Bp", "G", "C", "Dp", "F")}
        nw = m.G.shape[1]
        dth = gain_dir(np.zeros((nw, nw)), np.zeros((sa.n_sensors, sa.n_sensors)),
                       dA=dmod["A"], dG=dmod["G"], dC=dmod["C"],
                       dF=dmod["F"].reshape(m.C.shape[0], nw))
        dth[o_f:o_m] = np.concatenate([v.ravel() for v in dPhi])
        dth[o_m:o_p] = np.concatenate([dmod[n].ravel() for n in ("A", "B", "Bp", "C", "Dp")])
        paths[f"sensor.{spec.name}.filter.cutoff"] = (float(f.cutoff), dth)


def _model_block(dm: dict) -> np.ndarray:
    """The change of the model's block of θ: ``A, B, Bp, C, Dp`` row by row."""
    return np.concatenate([np.asarray(dm[n], float).ravel()
                           for n in ("A", "B", "Bp", "C", "Dp")])


def _kalman_model_direction(sa, d, nt: int, o_m: int, gain_dir, of: Callable,
                            model_derivative: Callable) -> Callable:
    """``dtheta(i)`` of a Kalman filter for model parameter ``i``: its model's change and
    its gains redesigned on it (the Riccati derivative with the model's change and the
    change of the shaping filters' sampled noise)."""
    m = d.model
    nw, ns = m.G.shape[1], sa.n_sensors
    o_p = o_m + sum(np.size(getattr(m, n)) for n in ("A", "B", "Bp", "C", "Dp"))

    def dtheta(i: int) -> np.ndarray:
        dm = model_derivative(sa, of(i))
        out = gain_dir(np.zeros((nw, nw)), np.zeros((ns, ns)), dA=dm["A"], dG=dm["G"],
                       dC=dm["C"], dF=dm["F"].reshape(m.C.shape[0], nw), dQx=dm["Qn"])
        out[o_m:o_p] = _model_block(dm)
        return out

    return dtheta


def observer_gain_derivative(A: np.ndarray, C: np.ndarray, L: np.ndarray,
                             dA: np.ndarray, dC: np.ndarray) -> np.ndarray:
    r"""The change of the gain :math:`L` that places the poles of :math:`A - L C` (one
    reading) for a change of :math:`A` and :math:`C`, the poles held.

    With :math:`A_L = A - L C = V \Lambda V^{-1}` (distinct poles; :math:`u_j` the rows of
    :math:`V^{-1}`), each pole's change
    :math:`u_j (\mathrm{d}A - \mathrm{d}L\,C - L\,\mathrm{d}C) v_j` is zero: :math:`n`
    equations :math:`(u_j\,\mathrm{d}L)(C v_j) = u_j (\mathrm{d}A - L\,\mathrm{d}C) v_j`
    for the :math:`n` entries of :math:`\mathrm{d}L` (the implicit function of the
    placement; one reading's gain is unique).

    Parameters
    ----------
    A, C, L : numpy.ndarray
        ``(n, n)``, ``(1, n)``, ``(n, 1)``: the model and the placed gain.
    dA, dC : numpy.ndarray
        The model's change.

    Returns
    -------
    numpy.ndarray, (n, 1)
        :math:`\mathrm{d}L`.

    Raises
    ------
    ValueError
        Repeated poles (their eigenvectors do not determine the change) or more than
        one reading.
    """
    if C.shape[0] != 1:
        raise ValueError("the placed gain of several readings is not unique")
    lam, V = np.linalg.eig(A - L @ C)
    if not _distinct(lam):
        raise ValueError("repeated observer poles")
    U = np.linalg.inv(V)
    c = (C @ V).ravel()
    rhs = np.einsum("ij,jk,ki->i", U, dA - L @ dC, V)
    dL = np.linalg.solve(U * c[:, None], rhs)
    return np.real(dL).reshape(-1, 1)


def _distinct(lam: np.ndarray) -> bool:
    """Whether the poles are distinct (relative gap above 1e-9)."""
    if lam.size < 2:
        return True
    gap = np.abs(lam[:, None] - lam[None, :]) + np.diag(np.full(lam.size, np.inf))
    return bool(gap.min() > 1e-9 * max(1.0, float(np.abs(lam).max())))


def _observer_model_direction(sa, d, nt: int, o_g: int, o_n: int, o_m: int, of: Callable,
                              model_derivative: Callable) -> Callable:
    """``dtheta(i)`` of an observer on one reading for model parameter ``i``: its model's
    change and its gain placed again on it (:func:`observer_gain_derivative`; the current
    form's :math:`M = A^{-1} L`)."""
    m = d.model
    A, C = (np.asarray(v, float) for v in (m.A, m.C))
    L = np.asarray(d.L, float).reshape(A.shape[0], 1)
    M = np.asarray(d.M, float).reshape(A.shape[0], 1)
    o_p = o_m + sum(np.size(getattr(m, n)) for n in ("A", "B", "Bp", "C", "Dp"))

    def dtheta(i: int) -> np.ndarray:
        dm = model_derivative(sa, of(i))
        dL = observer_gain_derivative(A, C, L, dm["A"], dm["C"])
        out = np.zeros(nt)
        if d.form == "current":  # N = 0 stays
            out[o_g:o_n] = np.linalg.solve(A, dL - dm["A"] @ M).ravel()
        else:
            out[o_g:o_n] = dL.ravel()
        out[o_m:o_p] = _model_block(dm)
        return out

    return dtheta


def _gain_directions(d, nt: int, o_g: int, o_n: int, current: bool) -> Callable:
    """``gain_dir(dQw, dRv, **model_change) -> dtheta`` of a Kalman filter."""
    cov = d.covariances
    from_design = _kalman(d, cov)
    m = d.model
    A, G, C = (np.asarray(v, float) for v in (m.A, m.G, m.C))
    F = np.asarray(m.F, float).reshape(C.shape[0], G.shape[1])
    Qw = np.asarray(cov["Qw"], float)

    def gain_dir(dQw: np.ndarray, dRv: np.ndarray, **dmodel) -> np.ndarray:
        dg = kalman_gain_derivative(A, G, C, F, from_design, dQw, dRv, Qw=Qw, **dmodel)
        out = np.zeros(nt)
        if current:
            out[o_g:o_n] = dg["dM"].ravel()
            out[o_n:o_n + dg["dN"].size] = dg["dN"].ravel()
        else:
            out[o_g:o_n] = dg["dL"].ravel()
        return out

    return gain_dir


def _kalman(d, cov: dict) -> dict:
    """The filter at its design: ``P`` and the gains from it."""
    m = d.model
    A, G, C = (np.asarray(v, float) for v in (m.A, m.G, m.C))
    F = np.asarray(m.F, float).reshape(C.shape[0], G.shape[1])
    Qw, Rv = (np.asarray(cov[k], float) for k in ("Qw", "Rv"))
    _, S, R = noise_terms(G, Qw, F, Rv)
    P = np.asarray(cov["P"], float)
    Sig = C @ P @ C.T + R
    M = np.linalg.solve(Sig.T, (P @ C.T).T).T
    N = np.linalg.solve(Sig.T, S.T).T
    return {"P": P, "Sigma": Sig, "M": M, "N": N, "L": A @ M + N}


def _process_paths(c, d, pl, paths: dict, gain_dir) -> None:
    """``controller.<name>.process_noise(.<entry>)`` and ``.noise_scale``."""
    cov = d.covariances
    Qw = np.asarray(cov["Qw"], float)
    Rv = np.asarray(cov["Rv"], float)
    nw = Qw.shape[0]
    pre = f"controller.{c.name}"
    if c.process_noise is not None:
        sig = np.sqrt(np.clip(np.diag(Qw), 0.0, None))
        entries = [j for j in range(nw) if sig[j] > 0]
        for j in entries:
            dQw = np.zeros((nw, nw))
            dQw[j, j] = 2.0 * sig[j]
            paths[f"{pre}.process_noise.{pl.disturbance_names[j]}"] = (
                float(sig[j]), gain_dir(dQw, np.zeros_like(Rv)))
        if entries and np.allclose(sig[entries], sig[entries[0]], rtol=1e-12, atol=0):
            dQw = np.diag(np.where(sig > 0, 2.0 * sig, 0.0))
            paths[f"{pre}.process_noise"] = (float(sig[entries[0]]),
                                             gain_dir(dQw, np.zeros_like(Rv)))
    scale = float(cov.get("noise_scale", 1.0))
    # Rv = s² V: dRv/ds = 2 Rv / s
    paths[f"{pre}.noise_scale"] = (scale, gain_dir(np.zeros((nw, nw)), 2.0 * Rv / scale))
