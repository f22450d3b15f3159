r"""Robustness margins of a sampled loop broken at the actuator input.

The loop transfer :math:`L(z)` at the plant input (the commands; negative feedback, return
difference :math:`I + L`) of a sampled loop is given as a discrete state space
:math:`(A, B, C, D)` at the sample time :math:`T`.  On a frequency grid up to the Nyquist
frequency :math:`\pi/T` this module reports, with :math:`S = (I + L)^{-1}`:

- per loop (every other loop closed, :math:`l_{i} = 1/S_{ii} - 1`): the classical gain margins
  (the factors by which that loop's gain may fall and rise before the loop is unstable:
  :math:`1/|l_{i}|` where :math:`l_{i}` crosses the negative real axis) and the phase margin (where
  :math:`|l_{i}| = 1`), and the balanced disk margin
  :math:`\alpha_{i} = 1/\max|S_{ii} - \tfrac{1}{2}|` (gains in
  :math:`[(2 - \alpha)/(2 + \alpha), (2 + \alpha)/(2 - \alpha)]` and phases within
  :math:`\pm 2 \arctan(\alpha/2)`, together);
- for several inputs, the multivariable disk margin
  :math:`\alpha = 1/\max \bar{\sigma}(S - \tfrac{1}{2} I)` (an unstructured bound: simultaneous
  independent changes at every input within it keep the loop stable);
- the sensitivity peak :math:`\|S\|_{\infty} = \max \bar{\sigma}(S)`.

The grid brackets each crossing and each peak; the crossings are then found on the
response itself (Brent's root finder between the two grid points) and the peaks
maximised on it (bounded Brent between the grid point's neighbours), so the margins do
not depend on the grid's spacing (a peak between two grid points would make a margin
optimistic).

The margins are those of the linear loop; a loop that is not stable as it stands has none
(``stable`` is false and the margins are left out).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["loop_margins", "frequency_grid", "disk_range", "frequency_response"]


def frequency_grid(A: np.ndarray, T: float, n: int = 4000) -> np.ndarray:
    r"""Frequencies [rad/s] from well below the loop's slowest pole to the Nyquist
    frequency :math:`\pi/T`, log-spaced, with the poles' own frequencies added.

    Parameters
    ----------
    A : ndarray
        The loop's state matrix (discrete).
    T : float
        Sample time [s].
    n : int
        Number of log-spaced points.

    Returns
    -------
    ndarray
    """
    nyq = np.pi / T
    lam = np.linalg.eigvals(A) if A.size else np.zeros(0)
    lam = lam[np.abs(lam) > 0]
    w = np.abs(np.angle(lam)) / T
    w = w[w > 0]
    lo = max(min(w.min() / 100 if w.size else nyq * 1e-5, nyq * 1e-3), nyq * 1e-7)
    grid = np.logspace(np.log10(lo), np.log10(nyq), n)
    return np.unique(np.concatenate([grid, w[w < nyq]]))


def disk_range(alpha: float) -> tuple[list[float], float]:
    r"""The gain interval and phase [deg] a balanced disk margin ``alpha`` allows.

    Parameters
    ----------
    alpha : float

    Returns
    -------
    (list of float, float)
        ``[low, high]`` gain factors (``high = inf`` from :math:`\alpha \ge 2`) and the phase.
    """
    if alpha >= 2.0:
        return [(2 - min(alpha, 2.0)) / (2 + alpha), float("inf")], 90.0
    return ([(2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)],
            float(np.degrees(2 * np.arctan(alpha / 2))))


def frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       T: float, omega: np.ndarray) -> np.ndarray:
    r""":math:`L(e^{j\omega T})` of a discrete state space on the frequencies ``omega`` [rad/s].

    Parameters
    ----------
    A, B, C, D : ndarray
    T : float
        Sample time [s].
    omega : ndarray

    Returns
    -------
    ndarray, complex, (n_omega, n_out, n_in)
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    return _response(A, B, C, D, np.exp(1j * np.asarray(omega, float) * T))


def _response(A, B, C, D, z):
    n = A.shape[0]
    if n == 0:
        return np.repeat(D[None].astype(complex), z.size, axis=0)
    out = np.empty((z.size, C.shape[0], B.shape[1]), complex)
    eye = np.eye(n)
    for k, zk in enumerate(z):
        out[k] = C @ np.linalg.solve(zk * eye - A, B) + D
    return out


XTOL = 1e-12
"""The relative frequency tolerance of the crossings and peaks found on the response."""


def _crossings(f: np.ndarray, w: np.ndarray, g: Callable[[float], float]) -> list[float]:
    """The frequencies where :math:`g` (sampled as ``f`` on the grid ``w``) changes sign:
    its roots between each pair of grid points where ``f`` does."""
    from scipy.optimize import brentq  # on first use (a run that needs no margins)

    s = np.sign(f)
    return [float(brentq(g, w[i], w[i + 1], xtol=XTOL * w[i + 1], rtol=4 * np.finfo(float).eps))
            for i in np.flatnonzero(s[:-1] * s[1:] < 0)]


def _peak(f: np.ndarray, w: np.ndarray, g: Callable[[float], float]) -> tuple[float, float]:
    """The largest value of :math:`g` (sampled as ``f`` on the grid ``w``) and its
    frequency: maximised between the neighbours of the grid's largest point (never below
    that point's value)."""
    from scipy.optimize import minimize_scalar  # on first use

    k = int(np.argmax(f))
    best = (float(f[k]), float(w[k]))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    if hi > lo:
        r = minimize_scalar(lambda x: -g(x), bounds=(lo, hi), method="bounded",
                            options={"xatol": XTOL * hi})
        if -r.fun > best[0]:
            best = (float(-r.fun), float(r.x))
    return best


def _classical(l: np.ndarray, w: np.ndarray, li: Callable[[float], complex]) -> dict:
    """Gain and phase margins of one loop's response :math:`l` on the grid :math:`w`,
    its crossings found on the response ``li(omega)``."""
    lower, upper, gm_w = 0.0, float("inf"), []
    for wx in _crossings(l.imag, w, lambda x: li(x).imag):
        v = li(wx)
        if v.real < 0:
            g = 1.0 / abs(v.real)
            gm_w.append(wx)
            if g > 1:
                upper = min(upper, g)
            else:
                lower = max(lower, g)
    pm, pm_w = float("inf"), None
    for wx in _crossings(np.abs(l) - 1.0, w, lambda x: abs(li(x)) - 1.0):
        p = 180.0 - abs(np.degrees(np.angle(li(wx))))
        if p < pm:
            pm, pm_w = float(p), wx
    return {"gain_margin": [lower, upper], "phase_margin_deg": pm,
            "phase_crossover_rad_s": gm_w, "gain_crossover_rad_s": pm_w}


def loop_margins(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float,
                 names: list[str] | None = None, omega: np.ndarray | None = None) -> dict:
    """The margins of a sampled loop broken at the plant input (module docstring).

    Parameters
    ----------
    A, B, C, D : ndarray
        :math:`L(z)` (inputs = outputs = the commands).
    T : float
        Sample time [s].
    names : list of str, optional
        The inputs' names.
    omega : ndarray, optional
        Frequencies [rad/s] (default :func:`frequency_grid`).

    Returns
    -------
    dict
        ``stable``, ``loops`` (per input: ``input``, ``gain_margin`` ``[low, high]``,
        ``phase_margin_deg``, ``disk_margin``, ``disk_gain_margin``,
        ``disk_phase_margin_deg``), ``disk_margin`` (multivariable with several inputs,
        else the loop's), ``sensitivity_peak``, ``sensitivity_peak_rad_s``,
        ``frequencies`` (the grid's range, rad/s), ``note``.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    m = B.shape[1]
    names = list(names) if names is not None else [f"u{i + 1}" for i in range(m)]
    Acl = A - B @ np.linalg.solve(np.eye(m) + D, C)
    stable = bool(np.all(np.abs(np.linalg.eigvals(Acl)) < 1.0)) if A.size else True
    out: dict = {"stable": stable, "sample_time": T,
                 "note": "loop broken at the actuator input (the commands), negative "
                         "feedback; per loop with the other loops closed; disk margins "
                         "balanced (skew 0)"}
    if not stable:
        out["note"] += "; the loop is not stable: no margins"
        return out
    w = frequency_grid(A, T) if omega is None else np.asarray(omega, float)
    eye = np.eye(m)

    def S_at(x: float) -> np.ndarray:  # the sensitivity at one frequency
        return np.linalg.inv(eye + _response(A, B, C, D, np.exp(1j * np.array([x]) * T))[0])

    def sigma(M: np.ndarray) -> float:
        return float(np.linalg.svd(M, compute_uv=False)[0])

    Lw = _response(A, B, C, D, np.exp(1j * w * T))
    S = np.linalg.inv(eye[None] + Lw)
    sig_S = np.linalg.svd(S, compute_uv=False)[:, 0]
    half = np.linalg.svd(S - 0.5 * eye[None], compute_uv=False)[:, 0]
    loops = []
    for i in range(m):
        c = _classical(1.0 / S[:, i, i] - 1.0, w,
                       lambda x, i=i: complex(1.0 / S_at(x)[i, i] - 1.0))
        a = 1.0 / _peak(np.abs(S[:, i, i] - 0.5), w,
                        lambda x, i=i: float(abs(S_at(x)[i, i] - 0.5)))[0]
        g, p = disk_range(a)
        loops.append({"input": names[i], **c, "disk_margin": a, "disk_gain_margin": g,
                      "disk_phase_margin_deg": p})
    peak, w_peak = _peak(sig_S, w, lambda x: sigma(S_at(x)))
    out.update({"loops": loops,
                "disk_margin": 1.0 / _peak(half, w, lambda x: sigma(S_at(x) - 0.5 * eye))[0],
                "sensitivity_peak": peak, "sensitivity_peak_rad_s": w_peak,
                "frequencies": [float(w[0]), float(w[-1])]})
    g, p = disk_range(out["disk_margin"])
    out["disk_gain_margin"], out["disk_phase_margin_deg"] = g, p
    return out
