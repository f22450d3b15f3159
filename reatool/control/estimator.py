r"""State estimators and output feedback: a controller that sees what its sensors see.

:class:`OutputFeedback` wraps any state-feedback law (LQR, a given gain, a sliding
surface, the generation mode, MPC, a neural controller): at each sample it reads the
sensors (:class:`reatool.dynamics.sensors.SensorArray`: noise, filters, converter),
updates an estimate of the mechanical state and hands the estimate to the inner law in
place of the true state.  ``kind = "lqg"`` is the LQR with a Kalman filter.

The estimator is designed on the sampled model of the loop: the mechanical
linearisation held over the sample time :math:`T` (zero-order hold),
:math:`x_{k+1} = A x_{k} + B u_{k} + G w_{k}`, augmented with the sensors' filters
:math:`\xi_{k+1} = A_{f} \xi_{k} + B_{f} (C x_{k} + D u_{k-1} + F w_{k})`, and the readings
:math:`r_{k} = C_{f} \xi_{k} + D_{f} (C x_{k} + D u_{k-1} + F w_{k}) + v_{k}` (:math:`u_{k-1}`: the
input held at the sample, the previous command, known to the estimator).  With the innovation
:math:`e_{k} = r_{k} - C_{a} \hat{x}_{k|k-1} - D_{a} u_{k-1}`:

- ``form = "current"`` (default): :math:`\hat{x}_{k|k} = \hat{x}_{k|k-1} + M e_{k}`, the law reads
  :math:`\hat{x}_{k|k}`,
  :math:`\hat{x}_{k+1|k} = A_{a} \hat{x}_{k|k} + B_{a} u_{k} + B_{p} u_{k-1} + N e_{k}`;
- ``form = "predictor"``: the law reads :math:`\hat{x}_{k|k-1}` (one sample older, no direct
  path from the reading to the command),
  :math:`\hat{x}_{k+1|k} = A_{a} \hat{x}_{k|k-1} + B_{a} u_{k} + B_{p} u_{k-1} + L e_{k}`,
  :math:`L = A_{a} M + N`.

``estimator = "kalman"``: the steady-state Kalman filter.  A random ground motion that
carries its shaping filter (:class:`~reatool.excitation.stochastic.StochasticRecord`:
``kind = "kanai-tajimi"`` …) is modelled by it: the filter's states are augmented into
the model, driven by white noise of its intensity (the sampled covariance by Van Loan's
exponential).  Any other load is white on the disturbance entries the run's excitations
load (every entry where the design is made without excitations), held over the sample,
of RMS ``process_noise`` per sample
(the entry's unit: a force for wind, an acceleration for a ground motion; a number for
every entry, a quantity string for the entries of its dimension, or a table by
disturbance name with a ``default``), plus optional white noise on the mechanical
states (``state_noise``, RMS per sample, by state name); the readings' noise is the
sensors' (:math:`\mathrm{noise}^{2}` plus the converter's :math:`\mathrm{step}^{2}/12`), correlated
with the process noise through the direct terms :math:`F` of the loads.  The Riccati equation is
:func:`reatool.numerics.solve_dare`'s; the a-priori covariance :math:`P` gives
:math:`\Sigma = C_{a} P C_{a}^{\mathsf{T}} + R`, :math:`M = P C_{a}^{\mathsf{T}} \Sigma^{-1}`,
:math:`N = S \Sigma^{-1}`, :math:`L = (A_{a} P C_{a}^{\mathsf{T}} + S) \Sigma^{-1}`.

``estimator_time = "continuous"`` (a Kalman filter under a continuous LQR design):
besides the sampled filter that runs, the continuous steady-state filter of
:math:`\dot{x} = A x + B u + G w`, :math:`y = C x + D u + F w + v` (no sensor filters; a random
ground motion's shaping filter augmented, driven by white noise of its intensity),
:math:`w` and :math:`v` white of intensities :math:`\sigma_{w}^{2} T` and :math:`\sigma_{v}^{2} T`
(the held sample's variance over its length), :math:`L = (P C^{\mathsf{T}} + S) R^{-1}` from
:func:`reatool.numerics.solve_care`: a design and analysis output
(:func:`continuous_kalman_gains`); a sampled loop runs the discrete filter.

``estimator = "observer"``: a Luenberger observer with the continuous poles
``observer_poles`` [1/s] (mapped to :math:`\exp(p T)`, placed by
:func:`scipy.signal.place_poles`).

A pair :math:`(A_{a}, C_{a})` with a mode the sensors cannot see is refused (an estimate of it
would be a guess: add a sensor that sees it); a mode they barely see is reported as a warning that
names it.  The estimator's state and the sensors' (filters, noise generators) live in the
controller state :math:`z`: :math:`[\hat{x}, u_{k-1}, \text{sensors}, \text{inner law's}]`.  An
actuator delay :math:`d \le T` is in the model (:math:`x_{k+1} = A x + B_{0} u_{k} + B_{1} u_{k-1}`,
:func:`sampled_model`).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import warnings
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reatool.control._spec import ControllerSpec
from reatool.control.base import Controller, DesignContext
from reatool.control.estimator_model import sampled_model_derivative
from reatool.control.estimator_tunables import (
    output_feedback_tunables,
    sensor_feedback_tunables,
)
from reatool.control.kalman_noise import noise_terms
from reatool.control.lqr import LQRController
from reatool.control.margins import loop_margins
from reatool.control.summary import continuous_poles, poles_json
from reatool.control.tunables import Tunables
from reatool.dynamics.sensors import SensorArray, SensorSpec, read_sensor
from reatool.errors import ComputationError, InputError
from reatool.model.table import Table
from reatool.numerics import block_diagonal, solve_care, solve_dare, zoh
from reatool.units import is_unit_of, parse_quantity, to_si

__all__ = ["ESTIMATORS", "FORMS", "ESTIMATOR_KEYS", "WRAPPABLE_KINDS", "SampledModel",
           "sampled_model", "ShapedEntries", "shaping_filters", "kalman_gains",
           "ESTIMATOR_TIMES", "continuous_kalman_gains",
           "observer_gains", "observability", "check_pair",
           "EstimatorDesign", "OutputFeedback", "LQGController", "SensorFeedback",
           "reads_sensors",
           "output_feedback"]

ESTIMATORS = ("kalman", "observer")
"""The estimators a controller may have."""
FORMS = ("current", "predictor")
r"""The forms of an estimator: the law reads :math:`\hat{x}_{k|k}` or :math:`\hat{x}_{k|k-1}`."""
ESTIMATOR_TIMES = ("discrete", "continuous")
"""``estimator_time``: the Kalman filter reported is the sampled one, or the continuous
one (a design and analysis output; the sampled loop runs the discrete filter)."""
ESTIMATOR_KEYS = ("sensors", "estimator", "form", "process_noise", "state_noise",
                  "observer_poles", "estimator_time", "noise_scale")
"""The keys an output-feedback controller reads besides its inner law's."""
WRAPPABLE_KINDS = ("lqr", "state-feedback", "sliding", "generation", "mpc", "neural")
"""The kinds whose law reads the state and may read an estimate instead."""

SAFETY_ON_ESTIMATE = (
    "a generation mode with a safety monitor cannot run on an estimate: its drive hands "
    "over on the true response at every integration stage and then applies the held "
    "generation command as a 4-quadrant torque, which the estimator's model does not know "
    "(drop the safety monitor or the estimator)")
"""Why :class:`OutputFeedback` refuses a law with a safety monitor."""

UNOBSERVABLE = 1e-10
"""A mode whose measure (see :func:`observability`) is below this is not seen."""
WEAKLY_OBSERVABLE = 1e-6
"""Below this a mode is seen so weakly that the design warns."""


@dataclass
class SampledModel:
    """The estimator's model (see the module docstring), SI.

    Attributes
    ----------
    A, B, Bp, G : ndarray
        :math:`x_{k+1} = A x_{k} + B u_{k} + B_{p} u_{k-1} + G w_{k} + n_{k}` on ``[mechanical;
        shaping filters; sensor filters]``.
    C, Dp, F : ndarray
        :math:`r_{k} = C x_{k} + D_{p} u_{k-1} + F w_{k} + v_{k}`.
    n_m, n_f : int
        Mechanical and sensor-filter states.
    T : float
    state_names : list of str
    n_p : int
        States of the random excitations' shaping filters (after the mechanical ones).
    Qn : ndarray or None
        Covariance of :math:`n_{k}`, the sampled white noise that drives the shaping filters.
    shaped : tuple of int
        The entries of :math:`w` the shaping filters model (their :math:`G` and :math:`F` columns
        are zero).
    delay : float
        The actuator delay the model holds (:math:`B_{p}` carries the previous command's part).
    """

    A: np.ndarray
    B: np.ndarray
    Bp: np.ndarray
    G: np.ndarray
    C: np.ndarray
    Dp: np.ndarray
    F: np.ndarray
    n_m: int
    n_f: int
    T: float
    state_names: list
    n_p: int = 0
    Qn: np.ndarray | None = None
    shaped: tuple = ()
    delay: float = 0.0


@dataclass
class ShapedEntries:
    r"""A random ground motion's process model: :math:`w = g a_{g}`, :math:`a_{g} = C z`,
    :math:`\dot{z} = A z + B n`, :math:`n` white of two-sided intensity ``intensity`` per rad/s.

    Attributes
    ----------
    g : ndarray, (n_w,)
    A, B, C : ndarray
    intensity : float
    name : str
    """

    g: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    intensity: float
    name: str = ""


def shaping_filters(plant: Any, excitations: Any) -> list[ShapedEntries]:
    """The process models of the random ground motions among ``excitations`` (those that
    carry their shaping filter, :class:`~reatool.excitation.stochastic.StochasticRecord`).

    Parameters
    ----------
    plant : Plant
    excitations : sequence

    Returns
    -------
    list of ShapedEntries
    """
    out = []
    for ex in excitations or ():
        proc = getattr(ex, "process", None)
        if proc is None or not hasattr(ex, "at") or np.any(np.asarray(proc.D) != 0):
            continue  # no filter, or one with a white direct term (then white)
        g = np.asarray(plant.ground_loading(getattr(ex, "direction", None)), float)
        out.append(ShapedEntries(g, np.asarray(proc.A, float), np.asarray(proc.B, float),
                                 np.asarray(proc.C, float), float(proc.intensity),
                                 getattr(proc, "name", "") or "shaping"))
    return out


def _van_loan(A: np.ndarray, BWB: np.ndarray, T: float) -> np.ndarray:
    r""":math:`\int_{0}^{T} e^{A\tau} B W B^{\mathsf{T}} e^{A^{\mathsf{T}}\tau} \, d\tau` (Van
    Loan's exponential)."""
    import scipy.linalg as sla  # on first use

    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, BWB, A.T
    E = sla.expm(M * T)
    Q = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Q + Q.T)


def sampled_model(linear: Any, sensors: SensorArray, sample_time: float,
                  shaped: Any = (), delay: float = 0.0) -> SampledModel:
    r"""The sampled, filter-augmented model of the loop the estimator is designed on.

    Parameters
    ----------
    linear : LinearPlant
        The mechanical linearisation (continuous, SI).
    sensors : SensorArray
    sample_time : float
        [s].
    shaped : sequence of ShapedEntries, optional
        Random ground motions modelled by their shaping filters (augmented; their
        entries of :math:`w` are then not white).
    delay : float
        Actuator delay :math:`d` [s], :math:`0 \le d \le T`: the previous command acts over the
        first :math:`d` of each sample, :math:`x_{k+1} = A x + B_{0} u_{k} + B_{1} u_{k-1}` with
        :math:`B_{0} = \int_{0}^{T-d} e^{A\sigma} \, d\sigma \, B` and
        :math:`B_{1} = e^{A(T-d)} \int_{0}^{d} e^{A\sigma} \, d\sigma \, B`.

    Returns
    -------
    SampledModel
    """
    A, B, H = (np.asarray(m, float) for m in (linear.A, linear.B, linear.H))
    n, nu, nw = A.shape[0], B.shape[1], H.shape[1]
    s = sensors
    C0, F0 = s.C, s.F.copy()
    T = float(sample_time)
    Qn = None
    names = list(linear.state_names)
    np_ = sum(sh.A.shape[0] for sh in shaped)
    H_white = H.copy()
    if np_:
        Ac = np.zeros((n + np_, n + np_))
        Ac[:n, :n] = A
        Bn = np.zeros((n + np_, len(shaped)))
        Cz = np.zeros((s.n_sensors, np_))
        o = n
        mask = np.zeros(nw, bool)
        W = np.zeros((len(shaped), len(shaped)))
        for j, sh in enumerate(shaped):
            k = sh.A.shape[0]
            Ac[:n, o:o + k] = H @ np.outer(sh.g, sh.C.ravel())
            Ac[o:o + k, o:o + k] = sh.A
            Bn[o:o + k, j] = sh.B.ravel()
            Cz[:, o - n:o - n + k] = F0 @ np.outer(sh.g, sh.C.ravel())
            W[j, j] = 2.0 * np.pi * sh.intensity
            mask |= sh.g != 0
            names += [f"{sh.name}{i + 1}" for i in range(k)]
            o += k
        H_white[:, mask] = 0.0
        F0[:, mask] = 0.0
        Bc = np.vstack([np.hstack([B, H_white]), np.zeros((np_, nu + nw))])
        Ad, BH = zoh(Ac, Bc, T)
        Qn = _van_loan(Ac, Bn @ W @ Bn.T, T)
        C0 = np.hstack([C0, Cz])
        shaped_entries = tuple(int(i) for i in np.flatnonzero(mask))
    else:
        Ad, BH = zoh(A, np.hstack([B, H]), T)
        shaped_entries = ()
    Bd, Gd = BH[:, :nu], BH[:, nu:]
    na = n + np_
    B1 = np.zeros((na, nu))
    if delay > 0:
        Acur = Ac if np_ else A
        Bcur = np.vstack([B, np.zeros((np_, nu))])
        _, Gdl = zoh(Acur, Bcur, delay)
        if delay < T:
            E2, Bd = zoh(Acur, Bcur, T - delay)
            B1 = E2 @ Gdl
        else:  # a whole sample: the previous command acts throughout
            B1, Bd = Gdl, np.zeros((na, nu))
    nf = s.n_filter
    Aa = np.block([[Ad, np.zeros((na, nf))], [s.Bf @ C0, s.Af]])
    Ba = np.vstack([Bd, np.zeros((nf, nu))])
    Bp = np.vstack([B1, s.Bf @ s.D])
    Ga = np.vstack([Gd, s.Bf @ F0])
    Ca = np.hstack([s.Df @ C0, s.Cf])
    if Qn is not None:
        Qfull = np.zeros((na + nf, na + nf))
        Qfull[:na, :na] = Qn
        Qn = Qfull
    names += [f"filter{i + 1}" for i in range(nf)]
    return SampledModel(Aa, Ba, Bp, Ga.reshape(na + nf, nw), Ca, s.Df @ s.D, s.Df @ F0, n,
                        nf, T, names, np_, Qn, shaped_entries, float(delay))


def observability(A: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""How well each mode of :math:`A` is seen through :math:`C`: :math:`\|\tilde{C} v_{i}\|` of
    each unit eigenvector :math:`v_{i}` (:math:`\tilde{C}`: each row of :math:`C` of unit norm),
    relative to the best seen mode's.

    Parameters
    ----------
    A : ndarray, (n, n)
    C : ndarray, (p, n)

    Returns
    -------
    eigenvalues : ndarray, complex, (n,)
    measure : ndarray, (n,)
        In :math:`[0, 1]`: 0 for a mode the rows of :math:`C` do not see, 1 for the best seen.
    """
    A, C = np.atleast_2d(A), np.atleast_2d(C)
    norms = np.linalg.norm(C, axis=1)
    Cn = C / np.where(norms > 0, norms, 1.0)[:, None]
    lam, V = np.linalg.eig(A)
    V = V / np.linalg.norm(V, axis=0)
    seen = np.linalg.norm(Cn @ V, axis=0)
    top = float(seen.max()) if seen.size else 0.0
    return lam, (seen / top if top > 0 else seen)


def _mode_text(lam: complex, T: float) -> str:
    s = complex(np.log(complex(lam))) / T if lam != 0 else complex(-np.inf)
    if not np.isfinite(s):
        return "a mode at z = 0"
    f = abs(s) / (2 * np.pi)
    zeta = -s.real / abs(s) if abs(s) > 0 else 1.0
    return f"the mode at {f:.4g} Hz (damping ratio {zeta:.3g}, |z| = {abs(lam):.6g})"


def check_pair(model: SampledModel, names: list[str], *, strict: bool, key: str
               ) -> list[str]:
    """Refuse a pair the sensors cannot estimate; the warnings of one barely seen.

    Parameters
    ----------
    model : SampledModel
    names : list of str
        The sensors (messages).
    strict : bool
        Refuse any mode not seen (an observer places every pole); else only an unstable
        one (a Kalman filter needs a detectable pair).
    key : str
        Key path of the messages.

    Returns
    -------
    list of str
        Warnings.

    Raises
    ------
    InputError
        A mode not seen (not detectable, or not observable where ``strict``).
    """
    lam, meas = observability(model.A, model.C)
    sensors = ", ".join(names)
    out = []
    blind = [i for i in range(lam.size) if meas[i] < UNOBSERVABLE]
    for i in blind:
        if strict or abs(lam[i]) >= 1.0 - 1e-12:
            what = "observable" if strict else "detectable"
            raise InputError(f"the sensors ({sensors}) do not see {_mode_text(lam[i], model.T)}"
                             f": the pair is not {what} (add a sensor that measures it)",
                             key=key)
    if lam.size:
        i = int(np.argmin(meas))
        if meas[i] < WEAKLY_OBSERVABLE:
            out.append(f"{key}: the sensors ({sensors}) barely see "
                       f"{_mode_text(lam[i], model.T)} (observability measure "
                       f"{meas[i]:.2e}); its estimate will be poor")
    return out


def _filter_noise(A, G, C, Qw, Rv, F, Qx):
    r""":math:`A`, :math:`C` and the filter's Riccati terms: the process noise
    :math:`Q = G Q_{w} G^{\mathsf{T}} + Q_{x}`, its correlation with the readings
    :math:`S = G Q_{w} F^{\mathsf{T}}` and their noise :math:`R = R_{v} + F Q_{w} F^{\mathsf{T}}`
    (the same for the discrete and the continuous filter)."""
    A, G, C = (np.atleast_2d(np.asarray(m, float)) for m in (A, G, C))
    p = C.shape[0]
    F = np.zeros((p, G.shape[1])) if F is None else np.asarray(F, float).reshape(p, -1)
    Q, S, R = noise_terms(G, Qw, F, Rv, Qx)
    return A, C, Q, S, R


def kalman_gains(A: np.ndarray, G: np.ndarray, C: np.ndarray, Qw: np.ndarray,
                 Rv: np.ndarray, F: np.ndarray | None = None,
                 Qx: np.ndarray | None = None) -> dict:
    r"""The steady-state discrete Kalman filter of :math:`x_{k+1} = A x + G w + (\text{known})`,
    :math:`y = C x + F w + v + (\text{known})`, :math:`\operatorname{cov} w = Q_{w}`,
    :math:`\operatorname{cov} v = R_{v}`, extra process noise :math:`Q_{x}` on the states.

    Parameters
    ----------
    A, G, C : ndarray
    Qw : ndarray, (n_w, n_w)
    Rv : ndarray, (p, p)
    F : ndarray, (p, n_w), optional
        The direct term of :math:`w` in the readings (the correlation of the noises).
    Qx : ndarray, (n, n), optional

    Returns
    -------
    dict
        ``P`` (a-priori covariance), ``Sigma`` (innovation covariance), ``M`` (current
        gain), ``N`` (the noise-correlation gain), ``L`` (predictor gain,
        :math:`A M + N`), ``poles`` (:math:`\operatorname{eig}(A - L C)`), ``riccati`` (the solver's
        report).

    Raises
    ------
    numpy.linalg.LinAlgError
        No stabilising solution.
    """
    A, C, Q, S, R = _filter_noise(A, G, C, Qw, Rv, F, Qx)
    n, p = A.shape[0], C.shape[0]
    P, info = solve_dare(A.T, C.T, Q, R, S)
    Sigma = C @ P @ C.T + R
    M = np.linalg.solve(Sigma.T, (P @ C.T).T).T
    N = np.linalg.solve(Sigma.T, S.T).T
    L = A @ M + N
    return {"P": P, "Sigma": Sigma, "M": M, "N": N.reshape(n, p), "L": L,
            "poles": np.linalg.eigvals(A - L @ C), "riccati": info}


_KALMAN_CACHE: dict[bytes, dict] = {}
_KALMAN_CACHE_SIZE = 32


def _kalman_cached(A, G, C, Qw, Rv, F, Qx) -> dict:
    """:func:`kalman_gains`, remembered by the values of its arguments (an evaluation
    designs the same filter again for every record of a suite); copies of the numbers."""
    parts = [np.ascontiguousarray(np.asarray(m, float)) for m in (A, G, C, Qw, Rv, F, Qx)]
    key = hashlib.sha256(b"".join(repr(m.shape).encode() + m.tobytes() for m in parts)
                         ).digest()
    hit = _KALMAN_CACHE.get(key)
    if hit is None:
        hit = kalman_gains(A, G, C, Qw, Rv, F, Qx)
        if len(_KALMAN_CACHE) >= _KALMAN_CACHE_SIZE:
            _KALMAN_CACHE.pop(next(iter(_KALMAN_CACHE)))
        _KALMAN_CACHE[key] = hit
    return copy.deepcopy(hit)


def continuous_kalman_gains(A: np.ndarray, G: np.ndarray, C: np.ndarray, Qw: np.ndarray,
                            Rv: np.ndarray, F: np.ndarray | None = None,
                            Qx: np.ndarray | None = None) -> dict:
    r"""The steady-state continuous Kalman filter of :math:`\dot{x} = A x + G w + (\text{known})`,
    :math:`y = C x + F w + v + (\text{known})`, :math:`w`, :math:`v` white of intensities
    :math:`Q_{w}`, :math:`R_{v}`, extra process noise of intensity :math:`Q_{x}` on the states.

    Parameters
    ----------
    A, G, C : ndarray
    Qw : ndarray, (n_w, n_w)
    Rv : ndarray, (p, p)
    F : ndarray, (p, n_w), optional
        The direct term of :math:`w` in the readings (the correlation of the noises).
    Qx : ndarray, (n, n), optional

    Returns
    -------
    dict
        ``P`` (the error covariance), :math:`L = (P C^{\mathsf{T}} + S) R^{-1}`
        (:math:`S = G Q_{w} F^{\mathsf{T}}`, :math:`R = R_{v} + F Q_{w} F^{\mathsf{T}}`), ``poles``
        (:math:`\operatorname{eig}(A - L C)`), ``riccati`` (:func:`reatool.numerics.solve_care`'s
        report).

    Raises
    ------
    numpy.linalg.LinAlgError
        No stabilising solution.
    """
    A, C, Q, S, R = _filter_noise(A, G, C, Qw, Rv, F, Qx)
    n, p = A.shape[0], C.shape[0]
    P, info = solve_care(A.T, C.T, Q, R, S)
    L = np.linalg.solve(R.T, (P @ C.T + S).T).T.reshape(n, p)
    return {"P": P, "L": L, "poles": np.linalg.eigvals(A - L @ C), "riccati": info}


def observer_gains(A: np.ndarray, C: np.ndarray, poles_z: np.ndarray) -> dict:
    r"""A Luenberger observer with the discrete poles ``poles_z``
    (:math:`\operatorname{eig}(A - L C)`).

    Parameters
    ----------
    A, C : ndarray
    poles_z : ndarray
        Discrete poles (conjugate pairs complete).

    Returns
    -------
    dict
        ``L`` (predictor gain), :math:`M = A^{-1} L` (current gain), ``N`` (zero), ``poles``.
    """
    import scipy.signal as ss  # on first use: importing it costs a run's set-up

    A, C = np.atleast_2d(A), np.atleast_2d(C)
    with warnings.catch_warnings():  # the robustness iteration's: the poles are checked
        warnings.simplefilter("ignore", UserWarning)
        res = ss.place_poles(A.T, C.T, np.asarray(poles_z))
    L = np.asarray(res.gain_matrix, float).T
    got = np.sort_complex(np.linalg.eigvals(A - L @ C))
    want = np.sort_complex(np.asarray(poles_z, complex))
    if np.max(np.abs(got - want)) > 1e-6 * max(1.0, float(np.max(np.abs(want)))):
        raise ValueError("the placed poles are not the ones asked for (ill-conditioned)")
    return {"L": L, "M": np.linalg.solve(A, L), "N": np.zeros_like(L),
            "poles": np.linalg.eigvals(A - L @ C)}


@dataclass
class EstimatorDesign:
    r"""A designed estimator (see the module docstring).

    Attributes
    ----------
    kind, form : str
    model : SampledModel
    L, M, N : ndarray
        Predictor, current and correlation gains (SI).
    poles : ndarray
        Discrete poles :math:`\operatorname{eig}(A_{a} - L C_{a})`.
    noise : dict
        The noise model used.
    riccati : dict or None
    """

    kind: str
    form: str
    model: SampledModel
    L: np.ndarray
    M: np.ndarray
    N: np.ndarray
    poles: np.ndarray
    noise: dict
    riccati: dict | None = None
    continuous: dict | None = None
    """``estimator_time = "continuous"``: :func:`continuous_kalman_gains`' result."""
    covariances: dict | None = None
    """A Kalman filter's ``Qw``, ``Rv``, ``Qx``, ``P`` and ``noise_scale`` (SI)."""

    @property
    def gain(self) -> np.ndarray:
        """The gain on the innovation of the estimate the law reads: :math:`M` (current) or
        :math:`L` (predictor)."""
        return self.M if self.form == "current" else self.L


def _sensor_entries(spec: ControllerSpec, t: Table) -> list[SensorSpec]:
    value = t.raw("sensors")
    if not isinstance(value, list) or not value:
        raise t.error("sensors", "expected a list of sensors: names of the study's "
                      "[[sensor]] tables, or inline sensor tables")
    out = []
    for i, entry in enumerate(value):
        key = f"{t.key('sensors')}[{i + 1}]"
        if isinstance(entry, str):
            raise InputError(f"no [[sensor]] named {entry!r} in the study", t.file, key)
        if not isinstance(entry, dict):
            raise InputError("expected a sensor table or a sensor's name", t.file, key)
        sensor = read_sensor(Table(entry, t.file, key, t.units), spec.plant)
        T = getattr(spec.options, "Ts", None)
        if sensor.filter is not None and T:  # known before the design: say so now
            nyquist = 0.5 / float(T)
            if not sensor.filter.cutoff < nyquist:
                raise InputError(f"filter cutoff {sensor.filter.cutoff:g} Hz is not below "
                                 f"the Nyquist frequency {nyquist:g} Hz of the sample time "
                                 f"{float(T):g} s", t.file, f"{key}.filter.cutoff")
        out.append(sensor)
    names = [s.name for s in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise t.error("sensors", f"sensor named twice: {', '.join(dup)}")
    return out


def _rms_table(value: Any, names: list[str], kinds: list[str], t: Table, key: str
               ) -> np.ndarray:
    """RMS values per named entry: one for every entry, or a table by name (with
    ``default``, 0 where absent), each a number (file units) or a quantity string."""
    units = t.units

    def one(v: Any, kind: str, k: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float | str):
            raise InputError("expected a number or a quantity string", t.file, k)
        si = to_si(v, kind, units, key=k, file=t.file)
        if not (np.isfinite(si) and si >= 0):
            raise InputError(f"must be a non-negative RMS, got {v!r}", t.file, k)
        return si

    if isinstance(value, dict):
        flat: dict[str, Any] = {}

        def walk(d: dict, prefix: str) -> None:
            for k, v in d.items():
                if isinstance(v, dict):
                    walk(v, f"{prefix}{k}.")
                else:
                    flat[f"{prefix}{k}"] = v
        walk(value, "")
        unknown = [k for k in flat if k != "default" and k not in names]
        if unknown:
            raise InputError(f"unknown name {unknown[0]!r} (e.g. {', '.join(names[:3])})",
                             t.file, f"{t.key(key)}.{unknown[0]}")
        dflt = flat.get("default", 0.0)
        return np.array([one(flat.get(n, dflt), kd, f"{t.key(key)}.{n}")
                         for n, kd in zip(names, kinds, strict=True)])
    if isinstance(value, str):  # a quantity: the entries of its dimension
        _, unit = parse_quantity(value, gravity_g=True)
        fits = [is_unit_of(unit, kd) for kd in kinds]
        if not any(fits):
            raise InputError(f"{value!r} is none of {', '.join(sorted(set(kinds)))}",
                             t.file, t.key(key))
        return np.array([one(value, kd, t.key(key)) if f else 0.0
                         for kd, f in zip(kinds, fits, strict=True)])
    return np.array([one(value, kd, t.key(key)) for kd in kinds])


class OutputFeedback(Controller):
    """A state-feedback law run on the estimate of a Kalman filter or an observer.

    Parameters
    ----------
    inner : Controller
        The law (it is designed as on its own, on the full state).
    sensors : sequence of SensorSpec
    estimator : str
        ``"kalman"`` or ``"observer"``.
    form : str
        ``"current"`` or ``"predictor"``.
    process_noise : ndarray or None
        RMS per sample of each disturbance entry (SI), for a Kalman filter; None: no
        white load (a random excitation's shaping filter or ``state_noise`` is then the
        process model).
    state_noise : ndarray, optional
        RMS per sample of each mechanical state (SI).
    observer_poles : ndarray, optional
        Continuous poles [1/s] of an observer.
    name : str
    estimator_time : str
        ``"discrete"`` or ``"continuous"`` (:data:`ESTIMATOR_TIMES`): the latter also
        designs the continuous Kalman filter, reported by :meth:`design_summary`.
    noise_scale : float
        A Kalman filter is designed with the readings' noise variances times the
        square of this factor (the run's noise is the sensors').

    Attributes
    ----------
    design_ : EstimatorDesign
        After :meth:`design`.
    sensor_array : SensorArray
        After :meth:`design`.
    """

    kind = "output-feedback"
    sampling = "required"
    noise_stream = 0
    """The sensors' noise stream (:meth:`SensorArray.initial_state
    <reatool.dynamics.sensors.SensorArray.initial_state>`): 0 in a run, the record's in
    an evaluation."""

    def __init__(self, inner: Controller, sensors, *, estimator: str = "kalman",
                 form: str = "current", process_noise: Any = None, state_noise: Any = None,
                 observer_poles: Any = None, name: str | None = None,
                 estimator_time: str = "discrete", noise_scale: float = 1.0):
        super().__init__(name=inner.name if name is None else name,
                         force_limit=inner.force_limit)
        self.inner = inner
        self.sensors = tuple(sensors)
        self.estimator = estimator
        self.form = form
        self.process_noise = process_noise
        self.state_noise = state_noise
        self.observer_poles = observer_poles
        self.estimator_time = estimator_time
        self.noise_scale = float(noise_scale)
        self.symbolic = inner.symbolic
        self.references = tuple(getattr(inner, "references", ()))
        self.kind = inner.kind
        self.design_: EstimatorDesign | None = None
        self.sensor_array: SensorArray | None = None
        self.key = f"controller.{self.name}"
        if callable(getattr(inner, "actuation", None)):
            # a drive rule of the held command (the generation mode's 2-quadrant drive):
            # the drive's own, at every integration stage, as without an estimator
            self.actuation = inner.actuation
        if getattr(inner, "safety", None) is not None:
            raise InputError(SAFETY_ON_ESTIMATE, key=f"{self.key}.safety")

    @property
    def depends_on_model(self) -> bool:
        """True: the estimator is designed on the model."""
        return True

    @property
    def depends_on_excitation(self) -> bool:
        """True for a Kalman filter (its process model is the run's loaded entries or its
        ground motion's shaping filter), else the inner law's."""
        return self.estimator == "kalman" or self.inner.depends_on_excitation

    @property
    def continuous_law(self) -> bool:
        """False with a converter or a saturating sensor, else the inner law's."""
        if any(s.quantization is not None or s.saturation is not None for s in self.sensors):
            return False
        return self.inner.continuous_law

    def start_run(self) -> None:
        """The inner law's."""
        self.inner.start_run()

    # --- design -------------------------------------------------------------------
    def compute_design(self, ctx: DesignContext) -> None:
        """Design the inner law on the full state, then the estimator.

        Parameters
        ----------
        ctx : DesignContext

        Raises
        ------
        InputError
            A filter cutoff above the Nyquist frequency, a sensor without noise under a
            Kalman filter, a pair the sensors cannot estimate, observer poles of the
            wrong number.
        """
        self.inner.design(ctx)
        self.warnings.extend(self.inner.warnings)
        self.n_input = ctx.plant.n_u
        T = float(ctx.sample_time)
        sa = SensorArray(self.sensors, ctx.plant, ctx.linear, T)
        shaped = (shaping_filters(ctx.plant, ctx.extra.get("excitations", ()))
                  if self.estimator == "kalman" else [])
        delay = float(ctx.delay)
        if delay > T * (1 + 1e-9):
            self.warnings.append(f"{self.key}: the actuator delay ({delay:g} s) is longer "
                                 f"than a sample ({T:g} s); the estimator's model holds one "
                                 "sample of it")
        model = sampled_model(self.model_linear(ctx), sa, T, shaped, min(delay, T))
        names = sa.names
        if self.estimator == "kalman":
            zero = [s.name for s in self.sensors if not s.noise_variance > 0]
            if zero:
                raise InputError(f"sensor {zero[0]} has no noise: a Kalman filter needs "
                                 "noise > 0 on every sensor (or a quantization)",
                                 key=f"{self.key}.sensors")
            self.warnings.extend(check_pair(model, names, strict=True,
                                            key=f"{self.key}.sensors"))
            pl = ctx.plant
            sigma_w = (np.zeros(pl.n_w) if self.process_noise is None else
                       np.asarray(self.process_noise, float).ravel())
            loaded = ctx.extra.get("loaded")
            mask = np.zeros(pl.n_w, bool)
            if loaded is None:
                mask[:] = True
            else:
                mask[np.asarray(list(loaded), int)] = True
            mask[list(model.shaped)] = False  # modelled by their shaping filters
            Qw = np.diag(np.where(mask, sigma_w ** 2, 0.0))
            nx = model.A.shape[0]
            Qx = np.zeros((nx, nx)) if model.Qn is None else model.Qn.copy()
            if self.state_noise is not None:
                sn = np.asarray(self.state_noise, float).ravel()
                Qx[:model.n_m, :model.n_m] += np.diag(sn ** 2)
            if not (np.any(Qw) or np.any(Qx)):
                raise InputError("a Kalman filter needs a process model: process_noise on "
                                 "the loaded disturbance entries, state_noise, or a random "
                                 "excitation's shaping filter", key=f"{self.key}.process_noise")
            Rv = np.diag(sa.noise_variances) * self.noise_scale ** 2
            try:
                g = _kalman_cached(model.A, model.G, model.C, Qw, Rv, model.F, Qx)
            except np.linalg.LinAlgError as exc:
                raise InputError(f"no steady-state Kalman filter for these sensors and "
                                 f"noise ({exc})", key=f"{self.key}.sensors") from None
            white = [i for i in np.flatnonzero(mask) if sigma_w[i] > 0]
            noise: dict[str, Any] = {
                "process": {"kind": "white, held over the sample",
                            "entries": [pl.disturbance_names[i] for i in white],
                            "rms": {pl.disturbance_names[i]: float(sigma_w[i])
                                    for i in white}},
                "sensors": sa.noise_model()}
            if self.noise_scale != 1.0:
                noise["noise_scale"] = self.noise_scale
            if shaped:
                noise["shaping_filters"] = [
                    {"name": sh.name, "entries": [pl.disturbance_names[i] for i in
                                                  np.flatnonzero(sh.g)],
                     "S0": sh.intensity, "states": int(sh.A.shape[0])} for sh in shaped]
            if self.state_noise is not None:
                noise["state_rms"] = dict(zip(model.state_names,
                                              np.asarray(self.state_noise, float).tolist(),
                                              strict=False))
            self.design_ = EstimatorDesign("kalman", self.form, model, g["L"], g["M"], g["N"],
                                           g["poles"], noise, dict(g["riccati"]))
            self.design_.covariances = {"Qw": Qw, "Rv": Rv, "Qx": Qx, "P": g["P"],
                                        "noise_scale": self.noise_scale}
            if self.estimator_time == "continuous":
                self.design_.continuous = self._continuous_filter(ctx, sa, shaped, Qw, T)
        else:
            self.warnings.extend(check_pair(model, names, strict=True,
                                            key=f"{self.key}.sensors"))
            poles = np.asarray(self.observer_poles, complex).ravel()
            nx = model.A.shape[0]
            if poles.size != nx:
                raise InputError(f"expected {nx} observer poles (the states "
                                 f"{', '.join(model.state_names)}), got {poles.size}",
                                 key=f"{self.key}.observer_poles")
            try:
                g = observer_gains(model.A, model.C, np.exp(poles * T))
            except ValueError as exc:
                raise InputError(f"cannot place these observer poles ({exc})",
                                 key=f"{self.key}.observer_poles") from None
            self.design_ = EstimatorDesign("observer", self.form, model, g["L"], g["M"],
                                           g["N"], g["poles"],
                                           {"sensors": sa.noise_model()})
        self.sensor_array = sa
        self.n_state = nx + ctx.plant.n_u + sa.n_state + self.inner.n_state

    def _continuous_filter(self, ctx: DesignContext, sa: SensorArray, shaped: list,
                           Qw: np.ndarray, T: float) -> dict:
        """The continuous Kalman filter on the mechanical model and the shaping filters
        (the white loads' and sensors' intensities: the sampled variances times :math:`T`)."""
        key = f"{self.key}.estimator_time"
        filt = [s.name for s in self.sensors if s.filter is not None]
        if filt:
            raise InputError(f"a continuous Kalman filter is designed without sensor "
                             f"filters (sensor {filt[0]} has one)", key=key)
        lin = ctx.linear
        A, H = np.asarray(lin.A, float), np.asarray(lin.H, float)
        n = A.shape[0]
        C, F = sa.C.copy(), sa.F.copy()
        Qx = np.zeros((n, n))
        if self.state_noise is not None:
            Qx += np.diag(np.asarray(self.state_noise, float).ravel() ** 2) * T
        if shaped:  # x' = A x + H g C z, z' = Af z + Bf n, n of intensity 2π S0
            blocks_A, blocks_Q, cols_C = [A], [Qx], [C]
            mask = np.zeros(H.shape[1], bool)
            top = []
            for sh in shaped:
                top.append(H @ np.outer(sh.g, sh.C.ravel()))
                cols_C.append(F @ np.outer(sh.g, sh.C.ravel()))
                blocks_A.append(sh.A)
                blocks_Q.append(2.0 * np.pi * sh.intensity * np.outer(sh.B, sh.B))
                mask |= sh.g != 0
            A = block_diagonal(*blocks_A)
            A[:n, n:] = np.hstack(top)
            Qx = block_diagonal(*blocks_Q)
            C = np.hstack(cols_C)
            H, F = H.copy(), F.copy()
            H[:, mask] = 0.0
            F[:, mask] = 0.0
            H = np.vstack([H, np.zeros((A.shape[0] - n, H.shape[1]))])
        try:
            g = continuous_kalman_gains(A, H, C, Qw * T, np.diag(sa.noise_variances) * T,
                                        F, Qx)
        except np.linalg.LinAlgError as exc:
            raise InputError(f"no steady-state continuous Kalman filter for these sensors "
                             f"and noise ({exc})", key=key) from None
        return g

    def _drive_gain(self) -> np.ndarray | None:
        gain = getattr(self.inner, "drive_gain", None)
        return np.asarray(gain(), float) if callable(gain) else None

    def model_linear(self, ctx: DesignContext) -> Any:
        r"""The continuous model the estimator is designed on: the mechanical
        linearisation, with a 2-quadrant drive's brake (a law with ``drive_gain``, the
        generation mode) in it.

        The generation drive does not apply the command: within its band it brakes the
        stroke velocity of the moment, input :math:`= -K x` at every instant, so the
        estimator's model is :math:`\dot{x} = (A - B K) x + H w` and its input the drive's
        input beyond the brake (zero within the band).

        Parameters
        ----------
        ctx : DesignContext

        Returns
        -------
        LinearPlant
        """
        K = self._drive_gain()
        lin = ctx.linear
        if K is None:
            return lin
        return dataclasses.replace(lin, A=np.asarray(lin.A, float)
                                   - np.asarray(lin.B, float) @ K)

    def tunables(self, ctx: DesignContext | None = None) -> Tunables:
        """The law with the sensors' and the Kalman filter's numbers as parameters, the
        estimator's model and gains following a model parameter
        (:func:`reatool.control.estimator_tunables.output_feedback_tunables`).

        Parameters
        ----------
        ctx : DesignContext, optional
            The context it was designed in (default :attr:`context`).

        Returns
        -------
        Tunables

        Raises
        ------
        InputError
            A generation mode (its estimator's model holds the drive's brake).
        """
        ctx = self.context_or_last(ctx)
        T = float(ctx.sample_time)
        shaped = (shaping_filters(ctx.plant, ctx.extra.get("excitations", ()))
                  if self.estimator == "kalman" else [])
        delay = min(float(ctx.delay), T)
        if self._drive_gain() is not None:
            raise InputError("a generation mode on an estimate has no tunable numbers: its "
                             "estimator's model holds the drive's brake", key=self.key)
        return output_feedback_tunables(
            self, ctx, lambda sa: sampled_model(ctx.linear, sa, T, shaped, delay),
            lambda sa, d: sampled_model_derivative(ctx.linear, sa, d, T, shaped, delay))

    def parts(self) -> tuple[EstimatorDesign, SensorArray]:
        """The designed estimator and sensors (after :meth:`design`).

        Returns
        -------
        (EstimatorDesign, SensorArray)
        """
        self.require_design()
        if self.design_ is None or self.sensor_array is None:  # pragma: no cover
            raise ComputationError(f"controller {self.name!r} is not designed yet")
        return self.design_, self.sensor_array

    def initial_state(self) -> np.ndarray:
        r""":math:`[\hat{x} = 0, u_{-1} = 0, \text{the sensors' state}, \text{the inner law's}]`.

        Returns
        -------
        ndarray
        """
        d, sa = self.parts()
        nx = d.model.A.shape[0]
        return np.concatenate([np.zeros(nx + self.n_input), sa.initial_state(self.noise_stream),
                               np.asarray(self.inner.initial_state(), float).ravel()])

    # --- the law ------------------------------------------------------------------
    def law(self, x, w, z, t, outputs=None, product=None):
        r"""Read the sensors, update the estimate, run the inner law on it.

        Parameters
        ----------
        x : array-like or casadi.SX, (n_measured,)
            The true mechanical state (what the sensors measure).
        w : array-like or casadi.SX, (n_w,)
            The disturbance (what the sensors measure of it).
        z : array-like or casadi.SX, (n_state,)
            :math:`[\hat{x}, u_{k-1}, \text{sensors}, \text{inner}]`.
        t : float or casadi.SX
            Time [s].
        outputs : callable, optional
            ``outputs(u_prev) -> y``: the plant's true measured signals at the held input
            (a run passes :meth:`SensorArray.measurement_function
            <reatool.dynamics.sensors.SensorArray.measurement_function>` at the plant's
            full state and parameters, and at the input its actuator holds — the
            previous command after the run's force and power limits, which this
            controller does not know — in place of ``u_prev``); default the design rows
            of the nominal linearisation at ``u_prev``.
        product : callable, optional
            ``product(A, v)``: the term :math:`A v` of the estimate's update with
            :attr:`estimate_matrix` (see :meth:`reading_law`).

        Returns
        -------
        u : (n_u,)
        z_next : (n_state,)

        Notes
        -----
        The estimator's model input is the controller's own previous command
        :math:`u_{k-1}` (in ``z``, after its own ``force_limit`` but before the run's
        limits): a controller knows its command, not the limits of the run it is put in.
        The sensors, being the plant's, read the force the actuator applied.
        """
        d, sa = self.parts()
        nx, nu, ns = d.model.A.shape[0], self.n_input, sa.n_state
        sym = any(isinstance(v, ca.SX | ca.MX) for v in (x, w, z))
        z = ca.vec(z) if sym else np.asarray(z, float).ravel()
        xh, up = z[:nx], z[nx:nx + nu]
        s, zi = z[nx + nu:nx + nu + ns], z[nx + nu + ns:]
        r, s1 = sa.read(x, up, w, s, None if outputs is None else outputs(up))
        if sym:
            u, zc1 = self.reading_law(r, ca.vertcat(xh, up, zi), w, t, product)
            parts = [zc1[:nx + nu], s1] + ([zc1[nx + nu:]] if self.inner.n_state else [])
            return u, ca.vertcat(*parts)
        u, zc1 = self.reading_law(r, np.concatenate([xh, up, zi]), w, t, product)
        parts = [zc1[:nx + nu], np.asarray(s1, float).ravel()]
        if self.inner.n_state:
            parts.append(zc1[nx + nu:])
        return u, np.concatenate(parts)

    @property
    def n_reading_state(self) -> int:
        r"""The controller's state without the sensors':
        :math:`[\hat{x}, u_{k-1}, \text{inner law's}]` (after :meth:`design`)."""
        d, sa = self.parts()
        return d.model.A.shape[0] + self.n_input + self.inner.n_state

    def reading_state(self) -> np.ndarray:
        r"""The initial state of :meth:`reading_law`:
        :math:`[\hat{x} = 0, u_{-1} = 0, \text{the inner law's}]`.

        Returns
        -------
        ndarray, (n_reading_state,)
        """
        d, _ = self.parts()
        return np.concatenate([np.zeros(d.model.A.shape[0] + self.n_input),
                               np.asarray(self.inner.initial_state(), float).ravel()])

    @property
    def noise_entries(self) -> np.ndarray:
        r"""The entries of the state that are the sensors' noise generators (after
        :meth:`design`; :attr:`SensorArray.noise_entries
        <reatool.dynamics.sensors.SensorArray.noise_entries>` after :math:`[\hat{x},
        u_{k-1}]`)."""
        d, sa = self.parts()
        return d.model.A.shape[0] + self.n_input + sa.noise_entries

    @property
    def estimate_matrix(self) -> np.ndarray:
        r"""The estimator's state matrix :math:`A_{a}` (after :meth:`design`): the
        estimate's update is :math:`\hat{x}^{+} = A_{a} v + \ldots` with ``v`` the estimate
        the law reads (:meth:`reading_law`), the first entries of the next state.  A
        compiled loop may take the product :math:`A_{a} v` as a product with data
        (``product`` of :meth:`law`) instead of generated code."""
        return self.parts()[0].model.A

    def reading_law(self, r, zc, w, t, product=None):
        r"""One sample from the sensors' readings: update the estimate, run the inner law
        on it — what a controller on hardware computes (the sensors, their filters and
        noise being the instruments', outside it).

        Parameters
        ----------
        r : array-like or casadi.SX, (n_sensors,)
            The readings (SI), in the order of :attr:`sensors`.
        zc : array-like or casadi.SX, (n_reading_state,)
            :math:`[\hat{x}, u_{k-1}, \text{inner}]`.
        w : array-like or casadi.SX, (n_w,)
            Handed to the inner law (a law on the estimate reads none).
        t : float or casadi.SX
            Time [s].
        product : callable, optional
            ``product(A, v) -> A v`` for the term of :attr:`estimate_matrix` in the
            estimate's update, added last (default the product itself, added first).

        Returns
        -------
        u : (n_u,)
            The command (before the run's limits).
        zc_next : (n_reading_state,)
        """
        d, _ = self.parts()
        m = d.model
        nx, nu = m.A.shape[0], self.n_input
        sym = any(isinstance(v, ca.SX | ca.MX) for v in (r, w, zc))
        if sym:
            zc = ca.vec(zc)
            r = ca.vec(r) if isinstance(r, ca.SX | ca.MX) else ca.DM(r)

            def mv(M, v):
                return ca.mtimes(ca.DM(M), v) if M.size else ca.DM.zeros(M.shape[0], 1)
        else:
            zc = np.asarray(zc, float).ravel()
            r = np.asarray(r, float).ravel()

            def mv(M, v):
                return M @ np.asarray(v, float).ravel()
        xh, up, zi = zc[:nx], zc[nx:nx + nu], zc[nx + nu:]
        innov = r - mv(m.C, xh) - mv(m.Dp, up)
        if d.form == "current":
            xr = xh + mv(d.M, innov)
            Nn = d.N
        else:
            xr, Nn = xh, d.L
        u, zi1 = self.inner.law(xr[:m.n_m], w, zi, t)
        K = self._drive_gain()
        if sym:
            u = ca.vec(ca.SX(u) if not isinstance(u, ca.SX | ca.MX) else u)
            ub, Bpu = (u, mv(m.Bp, up)) if K is None else self._drive_input(u, xr, up, mv)
            if product is None:
                xn = mv(m.A, xr) + mv(m.B, ub) + Bpu + mv(Nn, innov)
            else:
                xn = mv(m.B, ub) + Bpu + mv(Nn, innov) + product(m.A, xr)
            un = u if K is None else ca.vec(self.inner.drive_rule(u, xn[:m.n_m]))
            parts = [xn, un] + ([ca.vec(zi1)] if self.inner.n_state else [])
            return u, ca.vertcat(*parts)
        u = np.asarray(u, float).ravel()
        ub, Bpu = (u, mv(m.Bp, up)) if K is None else self._drive_input(u, xr, up, mv)
        if product is None:
            xn = mv(m.A, xr) + mv(m.B, ub) + Bpu + mv(Nn, innov)
        else:
            xn = mv(m.B, ub) + Bpu + mv(Nn, innov) + product(m.A, xr)
        un = u if K is None else np.asarray(self.inner.drive_rule(u, xn[:m.n_m]), float).ravel()
        parts = [xn, un]
        if self.inner.n_state:
            parts.append(np.asarray(zi1, float).ravel())
        return u, np.concatenate(parts)

    def _drive_input(self, u, xr, up, mv):
        r"""A 2-quadrant drive's input terms of the estimate's update (:meth:`model_linear`):
        the drive's input beyond its brake, :math:`u_{d}(\hat{x}) + K \hat{x}` (the drive
        rule at the estimate the law reads; zero within the band), held, and the previous
        sample's: the register holds the input the drive applied at the sample (the drive
        rule at the predicted estimate), which the sensors' direct terms and filters read,
        and the delayed part of the model takes its part beyond the brake."""
        m = self.parts()[0].model
        K = self._drive_gain()
        nm = m.n_m
        ub = self.inner.drive_rule(u, xr[:nm]) + mv(K, xr[:nm])
        Bm, Bf = m.Bp.copy(), m.Bp.copy()
        Bm[nm:] = 0.0
        Bf[:nm] = 0.0
        return ub, mv(Bm, up + mv(K, xr[:nm])) + mv(Bf, up)

    # --- reports ------------------------------------------------------------------
    def controller_poles(self) -> np.ndarray | None:
        r"""The discrete poles of the state feedback on the augmented sampled model
        (:math:`\operatorname{eig}(A - B K)` and the filters'), where the inner law is a linear
        gain.

        Returns
        -------
        ndarray or None
        """
        K = getattr(self.inner, "K", None)
        if K is None or self.inner.kind not in ("lqr", "state-feedback"):
            return None
        m = self.parts()[0].model
        K = np.atleast_2d(np.asarray(K, float))
        keep = np.r_[np.arange(m.n_m), m.n_m + m.n_p + np.arange(m.n_f)]
        Ka = np.hstack([K, np.zeros((K.shape[0], m.n_f))])
        Acl = (m.A[np.ix_(keep, keep)] - m.B[keep] @ Ka)
        if m.delay == 0:  # the held-input register: poles at z = 0, left out
            return np.linalg.eigvals(Acl)
        nu = K.shape[0]
        Aug = np.block([[Acl, m.Bp[keep]], [-Ka, np.zeros((nu, nu))]])
        return np.linalg.eigvals(Aug)

    def _linear_gain(self) -> np.ndarray | None:
        K = getattr(self.inner, "K", None)
        if K is None or self.inner.kind not in ("lqr", "state-feedback"):
            return None
        return np.atleast_2d(np.asarray(K, float))

    def reading_system(self) -> tuple[np.ndarray, ...] | None:
        r"""The controller from the readings to the commands, for a linear law: the
        estimator and the gain, :math:`\zeta_{k+1} = A_{k} \zeta_{k} + B_{k} r_{k}`,
        :math:`u_{k} = C_{k} \zeta_{k} + D_{k} r_{k}` on :math:`\zeta = [\hat{x}, u_{k-1}]` (the
        state of :meth:`reading_law`), before any limit.

        Returns
        -------
        (Ak, Bk, Ck, Dk) or None
            Discrete state space at the design's sample time (SI); None for a law that
            is not a linear gain.
        """
        K = self._linear_gain()
        if K is None:
            return None
        d = self.parts()[0]
        m = d.model
        nu = K.shape[0]
        nx = m.A.shape[0]
        ns = m.C.shape[0]
        Ka = np.hstack([K, np.zeros((nu, nx - m.n_m))])
        E = np.hstack([-m.C, -m.Dp, np.eye(ns)])
        base = np.hstack([np.eye(nx), np.zeros((nx, nu + ns))])
        if d.form == "current":
            Xc, Nn = base + d.M @ E, d.N
        else:
            Xc, Nn = base, d.L
        U = -Ka @ Xc
        Xn = m.A @ Xc + m.B @ U + np.hstack([np.zeros((nx, nx)), m.Bp,
                                             np.zeros((nx, ns))]) + Nn @ E
        nk = nx + nu
        Ak = np.vstack([Xn[:, :nk], U[:, :nk]])
        Bk = np.vstack([Xn[:, nk:], U[:, nk:]])
        return Ak, Bk, U[:, :nk], U[:, nk:]

    def loop_at_input(self) -> tuple[np.ndarray, ...] | None:
        """:math:`L(z)` of the sampled loop broken at the plant input, for a linear law.

        The plant (the mechanical states, the sensors' filters and the register of the
        held input) in series with the controller from the readings to the commands (the
        estimator and the gain); negative feedback, :math:`L = -K(z) P(z)`.

        Returns
        -------
        (A, B, C, D) or None
            Discrete state space at the design's sample time; None for a law that is not
            a linear gain.
        """
        K = self._linear_gain()
        if K is None:
            return None
        d = self.parts()[0]
        m = d.model
        nu = K.shape[0]
        keep = np.r_[np.arange(m.n_m), m.n_m + m.n_p + np.arange(m.n_f)]
        # the plant: [x (mechanical, sensor filters), u_{k-1}]
        Ap = np.block([[m.A[np.ix_(keep, keep)], m.Bp[keep]],
                       [np.zeros((nu, keep.size + nu))]])
        Bpl = np.vstack([m.B[keep], np.eye(nu)])
        Cp = np.hstack([m.C[:, keep], m.Dp])
        ks = self.reading_system()
        assert ks is not None
        Ak, Bk, Ck, Dk = ks
        nk = Ak.shape[0]
        A = np.block([[Ap, np.zeros((Ap.shape[0], nk))], [Bk @ Cp, Ak]])
        B = np.vstack([Bpl, np.zeros((nk, nu))])
        C = -np.hstack([Dk @ Cp, Ck])
        return A, B, C, np.zeros((nu, nu))

    def loop_matrix(self, plant: Any = None, linear: Any = None) -> np.ndarray | None:
        r"""The one-sample map of the sampled closed loop as it runs, for a linear law.

        The plant's mechanical states, the sensors' filters and the held input, with the
        readings the sensors give (their gain errors: :math:`(1+\epsilon)` times the nominal
        row), fed to the controller from the readings to the commands
        (:meth:`reading_system`, designed on the nominal sensors and model).  Unlike the
        separated poles of :meth:`design_summary`, a gain error or a plant other than the
        design's moves them.

        Parameters
        ----------
        plant : Plant, optional
            The run's plant, with ``linear``, where it is not the design's.
        linear : LinearPlant, optional
            The run's mechanical linearisation (continuous, SI).

        Returns
        -------
        numpy.ndarray or None
            The transition matrix of :math:`[x, s_f, u_{k-1}, \zeta]`; None for a law that
            is not a linear gain.
        """
        K = self._linear_gain()
        if K is None:
            return None
        d, sa = self.parts()
        m = d.model
        nu = K.shape[0]
        if linear is not None and plant is not None and self.context is not None \
                and linear is not self.context.linear:
            sa = SensorArray(sa.specs, plant, linear, m.T)
            m = sampled_model(linear, sa, m.T, delay=m.delay)
        keep = np.r_[np.arange(m.n_m), m.n_m + m.n_p + np.arange(m.n_f)]
        Ap = np.block([[m.A[np.ix_(keep, keep)], m.Bp[keep]],
                       [np.zeros((nu, keep.size + nu))]])
        Bpl = np.vstack([m.B[keep], np.eye(nu)])
        gain = np.diag([1.0 + float(s.gain_error) for s in sa.specs])
        Cp = gain @ np.hstack([m.C[:, keep], m.Dp])
        ks = self.reading_system()
        assert ks is not None
        Ak, Bk, Ck, Dk = ks
        return np.block([[Ap + Bpl @ Dk @ Cp, Bpl @ Ck], [Bk @ Cp, Ak]])

    def state_feedback_loop(self) -> tuple[np.ndarray, ...] | None:
        """:math:`L(z) = K (z I - A)^{-1} B` of the same gain on the true (sampled) state: the
        margins the estimator costs are the difference.

        Returns
        -------
        (A, B, C, D) or None
        """
        K = self._linear_gain()
        if K is None:
            return None
        m = self.parts()[0].model
        n, nu = m.n_m, K.shape[0]
        if m.delay == 0:
            return m.A[:n, :n], m.B[:n], K, np.zeros((nu, nu))
        A = np.block([[m.A[:n, :n], m.Bp[:n]], [np.zeros((nu, n + nu))]])
        B = np.vstack([m.B[:n], np.eye(nu)])
        return A, B, np.hstack([K, np.zeros((nu, nu))]), np.zeros((nu, nu))

    def margins(self) -> dict | None:
        """The loop's margins at the actuator input and those of the state feedback on
        the true state (:func:`reatool.control.margins.loop_margins`).

        Returns
        -------
        dict or None
            ``{"output_feedback": …, "state_feedback": …}``; None for a law that is not a
            linear gain.
        """
        loop = self.loop_at_input()
        if loop is None:
            return None
        T = self.parts()[0].model.T
        names = list(self.context.plant.input_names) if self.context is not None else None
        sf = self.state_feedback_loop()
        assert sf is not None
        return {"output_feedback": loop_margins(*loop, T, names),
                "state_feedback": loop_margins(*sf, T, names)}

    def design_summary(self, units=None, *, sample_time: float | None = None) -> dict:
        r"""The inner law's summary with the estimator's.

        ``sensors``, ``estimator`` (kind, form, states), ``estimator_gain`` (SI: states of
        the estimate by sensors, the gain on the innovation of the estimate the law
        reads), ``estimator_prediction_gain`` (:math:`L`), ``margins`` and
        ``state_feedback_margins`` (a linear law: the loop's at the actuator input, and
        the same gain's on the true state, :meth:`margins`), ``estimator_poles`` (continuous,
        :math:`\log(z)/T`) and ``estimator_discrete_poles``; for a linear inner law
        ``controller_poles`` and ``closed_loop_poles`` (= controller ∪ estimator, the
        separation of a linear loop; ``discrete_poles`` the same in z) — the loop also
        has one pole at z = 0 per input, the register of the held input; ``noise_model``.
        With ``estimator_time = "continuous"``: ``estimator_gain`` and ``estimator_poles``
        are the continuous filter's (:math:`L`, :math:`\operatorname{eig}(A - L C)`), the run's
        sampled filter's are ``estimator_sampled_gain`` and ``estimator_sampled_poles``.

        Parameters
        ----------
        units : UnitSystem, optional
        sample_time : float, optional
            Ignored: the loop is sampled at the design's sample time.

        Returns
        -------
        dict
        """
        d = self.parts()[0]
        T = d.model.T
        try:
            out = dict(self.inner.design_summary(units, sample_time=T))
        except InputError:
            out = {}
        out["sensors"] = [s.name for s in self.sensors]
        out["estimator"] = {"kind": d.kind, "form": d.form, "states": d.model.state_names,
                            "sample_time": T}
        out["estimator_gain"] = d.gain.tolist()
        out["estimator_prediction_gain"] = d.L.tolist()
        out["estimator_discrete_poles"] = poles_json(d.poles)
        out["estimator_poles"] = poles_json(continuous_poles(d.poles, T))
        if d.continuous is not None:  # the continuous filter's; the run's sampled one
            out["estimator"]["time"] = "continuous"
            out["estimator_sampled_gain"] = out["estimator_gain"]
            out["estimator_sampled_poles"] = out["estimator_poles"]
            out["estimator_gain"] = d.continuous["L"].tolist()
            out["estimator_poles"] = poles_json(d.continuous["poles"])
            out["estimator_riccati_continuous"] = dict(d.continuous["riccati"])
        zc = self.controller_poles()
        if zc is not None:
            zall = np.concatenate([zc, d.poles])
            out["controller_discrete_poles"] = poles_json(zc)
            out["controller_poles"] = poles_json(continuous_poles(zc, T))
            out["discrete_poles"] = poles_json(zall)
            out["closed_loop_poles"] = poles_json(continuous_poles(zall, T))
            est = ("estimator_sampled_poles" if d.continuous is not None else
                   "estimator_poles")
            out["poles_note"] = ("sampled loop (zero-order hold, T = sample_time) with the "
                                 "estimator: closed_loop_poles = controller_poles ∪ "
                                 f"{est} (log(z)/T, 1/s); " + (
                                     "controller_poles include the register of the "
                                     "delayed input" if d.model.delay > 0 else
                                     "the held-input register adds one pole at z = 0 per "
                                     "input"))
        else:
            out.pop("closed_loop_poles", None)
            out.pop("discrete_poles", None)
        mg = self.margins()
        if mg is not None:
            out["margins"] = mg["output_feedback"]
            out["state_feedback_margins"] = mg["state_feedback"]
        out["noise_model"] = d.noise
        if d.riccati:
            out["estimator_riccati"] = d.riccati
        si = dict(out.get("si", {}))
        si["estimator_gain"] = out["estimator_gain"]
        out["si"] = si
        return out


class SensorFeedback(Controller):
    r"""``kind = "proportional"`` with one sensor and no estimator:
    :math:`u = \operatorname{sat}(K r)`, the reading :math:`r` of the sensor (its noise, filter,
    converter) in place of the output.

    Parameters
    ----------
    inner : Proportional
        The proportional law (its ``output`` is what the sensor measures).
    sensor : SensorSpec
    """

    kind = "proportional"
    sampling = "required"
    noise_stream = 0
    """The sensor's noise stream (as :attr:`OutputFeedback.noise_stream`)."""

    def __init__(self, inner: Controller, sensor: SensorSpec):
        super().__init__(name=inner.name, force_limit=inner.force_limit)
        self.inner = inner
        self.sensors = (sensor,)
        self.sensor_array: SensorArray | None = None

    @property
    def depends_on_model(self) -> bool:
        """The proportional law's."""
        return self.inner.depends_on_model

    @property
    def continuous_law(self) -> bool:
        """False with a converter or a saturating sensor."""
        s = self.sensors[0]
        return s.quantization is None and s.saturation is None

    def compute_design(self, ctx: DesignContext) -> None:
        """The proportional law's design and the sensor at the sample time.

        Parameters
        ----------
        ctx : DesignContext

        Raises
        ------
        InputError
            A filter cutoff above the Nyquist frequency.
        """
        self.inner.design(ctx)
        self.warnings.extend(self.inner.warnings)
        self.n_input = ctx.plant.n_u
        self.sensor_array = SensorArray(self.sensors, ctx.plant, ctx.linear,
                                        float(ctx.sample_time))
        self.n_state = self.n_input + self.sensor_array.n_state

    def initial_state(self) -> np.ndarray:
        r""":math:`[u_{-1} = 0, \text{the sensor's state}]`.

        Returns
        -------
        ndarray
        """
        self.require_design()
        assert self.sensor_array is not None
        return np.concatenate([np.zeros(self.n_input),
                               self.sensor_array.initial_state(self.noise_stream)])

    @property
    def noise_entries(self) -> np.ndarray:
        r"""The entries of the state that are the sensors' noise generators (after
        :meth:`design`; :attr:`SensorArray.noise_entries
        <reatool.dynamics.sensors.SensorArray.noise_entries>` after :math:`u_{k-1}`)."""
        self.require_design()
        assert self.sensor_array is not None
        return self.n_input + self.sensor_array.noise_entries

    def law(self, x, w, z, t, outputs=None):
        r""":math:`u = \operatorname{sat}(K r)` with :math:`r` the sensor's reading.

        Parameters
        ----------
        x : array-like or casadi.SX, (n_measured,)
        w : array-like or casadi.SX, (n_w,)
        z : array-like or casadi.SX, (n_state,)
            :math:`[u_{k-1}, \text{the sensor's state}]`.
        t : float or casadi.SX
        outputs : callable, optional
            ``outputs(u_prev) -> y``: the true measured signal (as
            :meth:`OutputFeedback.law`: a run reads it at the input its actuator holds).

        Returns
        -------
        u : (n_u,)
        z_next : (n_state,)
        """
        self.require_design()
        sa = self.sensor_array
        assert sa is not None
        nu = self.n_input
        sym = any(isinstance(v, ca.SX | ca.MX) for v in (x, w, z))
        z = ca.vec(z) if sym else np.asarray(z, float).ravel()
        r, s1 = sa.read(x, z[:nu], w, z[nu:],
                        None if outputs is None else outputs(z[:nu]))
        u, _ = self.reading_law(r, z[:nu], w, t)
        if sym:
            return u, ca.vertcat(u, s1)
        return u, np.concatenate([u, np.asarray(s1, float).ravel()])

    def tunables(self, ctx: DesignContext | None = None) -> Tunables:
        """The law with the gain, the limit and the sensor's numbers as parameters
        (:func:`reatool.control.estimator_tunables.sensor_feedback_tunables`).

        Parameters
        ----------
        ctx : DesignContext, optional
            The context it was designed in (default :attr:`context`).

        Returns
        -------
        Tunables
        """
        return sensor_feedback_tunables(self, self.context_or_last(ctx))

    @property
    def n_reading_state(self) -> int:
        """The state of :meth:`reading_law`: the previous command."""
        return int(self.n_input)

    def reading_state(self) -> np.ndarray:
        """The initial state of :meth:`reading_law`: :math:`u_{-1} = 0`.

        Returns
        -------
        ndarray
        """
        self.require_design()
        return np.zeros(self.n_input)

    def reading_law(self, r, zc, w, t):
        r""":math:`u = \operatorname{sat}(K r)` from the sensor's reading (what a controller on
        hardware computes).

        Parameters
        ----------
        r : array-like or casadi.SX, (1,)
            The reading (SI).
        zc : array-like or casadi.SX, (n_u,)
            The previous command.
        w : array-like or casadi.SX
            Unused.
        t : float or casadi.SX
            Unused.

        Returns
        -------
        u : (n_u,)
        zc_next : (n_u,)
            The command.
        """
        K = np.asarray(self.inner.K, float).ravel()
        if any(isinstance(v, ca.SX | ca.MX) for v in (r, zc)):
            u = self.saturate(ca.DM(K) * r[0])
            return u, u
        u = np.asarray(self.saturate(K * float(np.ravel(r)[0])), float).ravel()
        return u, u

    def loop_matrix(self, plant: Any = None, linear: Any = None, delay: float = 0.0
                    ) -> np.ndarray:
        r"""The one-sample map of the sampled loop :math:`u_{k} = K r_{k}` as it runs.

        The plant's mechanical states, the sensor's filter and the held input it reads,
        with the sensor's gain error :math:`(1+\epsilon)`; no limit, converter or noise.

        Parameters
        ----------
        plant : Plant, optional
            The run's plant, with ``linear``, where it is not the design's.
        linear : LinearPlant, optional
            The run's mechanical linearisation (continuous, SI).
        delay : float
            The run's actuator delay [s], at most one sample.

        Returns
        -------
        numpy.ndarray
            The transition matrix of :math:`[x, s_f, u_{k-1}]`.
        """
        self.require_design()
        sa = self.sensor_array
        assert sa is not None and self.context is not None
        if linear is None or plant is None:
            linear, plant = self.context.linear, self.context.plant
        else:
            sa = SensorArray(sa.specs, plant, linear, sa.T)
        m = sampled_model(linear, sa, sa.T, delay=min(float(delay), sa.T))
        inner: Any = self.inner
        K = np.array(inner.K, dtype=float).reshape(-1, 1) * (1.0 + sa.specs[0].gain_error)
        return np.block([[m.A + m.B @ K @ m.C, m.Bp + m.B @ K @ m.Dp],
                         [K @ m.C, K @ m.Dp]])

    def design_summary(self, units=None, *, sample_time: float | None = None) -> dict:
        """The proportional law's summary with the sensor's noise model.

        Parameters
        ----------
        units : UnitSystem, optional
        sample_time : float, optional

        Returns
        -------
        dict
        """
        out = dict(self.inner.design_summary(units, sample_time=sample_time))
        assert self.sensor_array is not None
        out["sensors"] = [self.sensors[0].name]
        out["noise_model"] = {"sensors": self.sensor_array.noise_model()}
        return out


def output_feedback(inner: Controller, spec: ControllerSpec, *, default: str | None = None
                    ) -> Controller:
    """Read the estimator keys (:data:`ESTIMATOR_KEYS`) of a controller table and wrap
    the inner law (a proportional law with one sensor and no estimator: feedback of the
    sensor's reading, :class:`SensorFeedback`).

    Parameters
    ----------
    inner : Controller
        The law read from the same table.
    spec : ControllerSpec
    default : str, optional
        The estimator where the table names none (``"kalman"`` for ``lqg``); None:
        ``estimator`` is required.

    Returns
    -------
    OutputFeedback or SensorFeedback

    Raises
    ------
    InputError
        Missing or bad keys.
    """
    t = spec.table
    if spec.kind == "proportional" and not t.has("estimator"):
        sensors = _sensor_entries(spec, t)
        out = getattr(inner, "output", None)
        if len(sensors) != 1 or sensors[0].measures != out:
            raise t.error("sensors", f"a proportional controller reads one sensor, of its "
                          f"output {out!r}")
        return SensorFeedback(inner, sensors[0])
    if spec.kind not in (*WRAPPABLE_KINDS, "lqg", "h2"):
        raise t.error("estimator" if t.has("estimator") else "sensors",
                      f"a {spec.kind} controller does not read the state: it cannot run on "
                      f"an estimate (kinds that can: {', '.join(WRAPPABLE_KINDS)})")
    if getattr(inner, "safety", None) is not None:
        raise t.error("safety", SAFETY_ON_ESTIMATE)
    estimator = t.string("estimator", default, ESTIMATORS)
    if estimator is None:
        raise t.error("estimator", "missing required key (sensors are given: "
                      "\"kalman\" or \"observer\")")
    sensors = _sensor_entries(spec, t)
    form = t.string("form", "current", FORMS)
    etime = t.string("estimator_time", "discrete", ESTIMATOR_TIMES)
    if etime == "continuous" and estimator != "kalman":
        raise t.error("estimator_time", "a continuous estimator is a Kalman filter "
                      "(estimator = \"kalman\")")
    if etime == "continuous" and getattr(inner, "discrete", False):
        raise t.error("estimator_time", "the LQR's design is discrete (discrete = true): "
                      "its estimator is the discrete one")
    pl = spec.plant
    process = state = poles = None
    if estimator == "kalman":
        pv = t.raw("process_noise", None)
        if pv is not None:
            process = _rms_table(pv, list(pl.disturbance_names),
                                 [s.kind for s in pl.disturbances], t, "process_noise")
        sv = t.raw("state_noise", None)
        if sv is not None:
            state = _rms_table(sv, list(pl.measured_state_names),
                               [s.kind for s in pl.states[:pl.n_measured]], t,
                               "state_noise")
    else:
        poles = spec.poles("observer_poles")
    scale = t.number("noise_scale", 1.0, positive=True)
    return OutputFeedback(inner, sensors, estimator=estimator, form=form,
                          process_noise=process, state_noise=state, observer_poles=poles,
                          name=spec.name, estimator_time=etime, noise_scale=scale)


class LQGController(OutputFeedback):
    """``kind = "lqg"``: the LQR (``Q``, ``R``, ``discrete`` as the ``lqr`` kind reads
    them) on the estimate of a Kalman filter (``estimator = "observer"`` for a
    Luenberger observer); keys :data:`ESTIMATOR_KEYS`.
    """

    @classmethod
    def from_table(cls, spec: ControllerSpec) -> OutputFeedback:
        """The LQR's keys and the estimator's.

        Parameters
        ----------
        spec : ControllerSpec

        Returns
        -------
        OutputFeedback
            Of kind ``lqg``.
        """
        inner = LQRController.from_table(spec)
        inner.name = spec.name
        c = output_feedback(inner, spec, default="kalman")
        assert isinstance(c, OutputFeedback)
        c.__class__ = cls
        c.kind = "lqg"
        return c


def reads_sensors(controller: Any) -> bool:
    """Whether a designed controller reads ``[[sensor]]`` readings through its own law (an
    estimator, or a proportional law on one reading) rather than the state.

    Parameters
    ----------
    controller : Controller

    Returns
    -------
    bool
    """
    return (callable(getattr(controller, "reading_law", None))
            and isinstance(getattr(controller, "sensor_array", None), SensorArray))
