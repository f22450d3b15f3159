r"""Numerical building blocks shared by the design, simulation and analysis layers.

- :func:`zoh`: exact zero-order-hold discretisation with the input integral,
  :math:`\begin{bmatrix} A_{d} & B_{d} \\ 0 & I \end{bmatrix} = \exp\left(\begin{bmatrix} A & B \\ 0
  & 0 \end{bmatrix} T\right)`;
- :func:`zoh_with_integrals`: the same and the integrals of the state over the hold
  (for energies over a sample);
- :func:`zoh_quadratic`: the exact step of :math:`\dot{x} = A x + B u + H w` with :math:`u` held and
  :math:`w` the quadratic through its values at the start, middle and end of the step;
- :func:`solve_care`, :func:`care`: the stabilising solution of the continuous algebraic
  Riccati equation (balanced; scipy's for small systems, the Hamiltonian's ordered Schur
  form for large ones, refined by Newton–Kleinman steps to convergence and accepted only
  with a small residual and a stabilising gain), with the path it took;
- :func:`solve_dare`, :func:`dare_gain`: the same for the discrete algebraic Riccati
  equation, and the discrete LQR gain (with the Riccati recursion as an optional
  fallback);
- :func:`expm_mx`: the matrix exponential of a CasADi MX matrix (scaling and squaring of
  a Taylor series), differentiable in its entries;
- :func:`compile_function`, :func:`compile_shared`: a CasADi Function or C source
  compiled with the system C compiler, in a temporary directory that is always removed,
  the shared library cached by a hash of the graph (:func:`cache_directory`);
- :func:`jit_options`: CasADi's own options for compiling a Function (its generated
  files in the temporary directory; no cache);
- :func:`c_compiler`: the one probe for the system C compiler (``$CC``, else ``gcc``,
  else ``cc``) that every compile uses; :func:`c_source`: the package's C sources
  (``reatool/data/c``);
- :func:`blas_threads`: a context in which BLAS/LAPACK run on a given number of threads.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla

from reatool.cachedir import cache_directory as _cache_directory
from reatool.errors import ComputationError, InputError

__all__ = ["zoh", "zoh_with_integrals", "zoh_quadratic", "care", "solve_care", "solve_dare",
           "dare_gain", "expm_mx",
           "jit_options", "blas_threads", "compile_function", "compile_shared",
           "load_compiled", "cache_directory", "compiler_available", "c_compiler",
           "c_literal",
           "c_source", "evaluate_into_arrays", "distinct_rows", "block_diagonal",
           "affine_part"]

CARE_SMALL = 64
"""Systems up to this many states start from scipy's ``solve_continuous_are`` (QZ of the
extended pencil); larger ones from the balanced Hamiltonian's Schur form (see
:func:`solve_care`)."""


def _check_sample_time(sample_time: float) -> float:
    T = float(sample_time)
    if not (np.isfinite(T) and T > 0):
        raise InputError(f"sample time must be positive, got {sample_time!r}",
                         key="sample_time")
    return T


def zoh(A: Any, B: Any, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact zero-order-hold discretisation of :math:`\dot{x} = A x + B u`.

    :math:`\begin{bmatrix} A_{d} & B_{d} \\ 0 & I \end{bmatrix} = \exp\left(\begin{bmatrix} A & B \\
    0 & 0 \end{bmatrix} T\right)`, so that :math:`x_{k+1} = A_{d} x_{k} + B_{d} u_{k}` when
    :math:`u` is held over :math:`[kT, (k+1)T)`.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
        Input matrix (several input groups, e.g. ``hstack([B, H])``, may be stacked).
    sample_time : float
        Hold period :math:`T` > 0.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
        :math:`\int_{0}^{T} \exp(A s) \, ds \cdot B`.

    Examples
    --------
    >>> Ad, Bd = zoh([[0.0]], [[1.0]], 0.5)
    >>> float(Ad[0, 0]), float(Bd[0, 0])
    (1.0, 0.5)
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    T = _check_sample_time(sample_time)
    n, m = B.shape
    if A.shape != (n, n):
        raise ValueError(f"A must be {n}x{n}, got shape {A.shape}")
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = sla.expm(M * T)
    return E[:n, :n], E[:n, n:]


def zoh_with_integrals(A: Any, G: Any, sample_time: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Zero-order hold of :math:`\dot{x} = A x + G v` and the integrals over the hold.

    One exponential of :math:`Y = \begin{bmatrix} Z & I \\ 0 & 0 \end{bmatrix}` with
    :math:`Z = \begin{bmatrix} A & G \\ 0 & 0 \end{bmatrix}`: :math:`\exp(Y T)` holds
    :math:`\exp(Z T)` and its integral over :math:`[0, T]`.

    Parameters
    ----------
    A : array-like, (n, n)
        The state matrix.
    G : array-like, (n, m)
        The input matrix of the held inputs :math:`v`.
    sample_time : float
        The hold interval :math:`T` [s], positive and finite.

    Returns
    -------
    Ad, Gd : ndarray
        :math:`x_{k+1} = A_{d} x_{k} + G_{d} v_{k}`.
    Aq, Gq : ndarray
        :math:`\int_{0}^{T} x(s) \, ds = A_{q} x_{k} + G_{q} v_{k}`.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    G = np.asarray(G, dtype=float).reshape(n, -1)
    T = _check_sample_time(sample_time)
    nz = n + G.shape[1]
    Y = np.zeros((2 * nz, 2 * nz))
    Y[:n, :n] = A
    Y[:n, n:nz] = G
    Y[:nz, nz:] = np.eye(nz)
    E = sla.expm(Y * T)
    Phi, Int = E[:nz, :nz], E[:nz, nz:]
    return Phi[:n, :n], Phi[:n, n:], Int[:n, :n], Int[:n, n:]


def quadratic_coefficients(n_w: int, dt: float) -> np.ndarray:
    r""":math:`L` with :math:`[c_{0}; c_{1}; 2 c_{2}] = L [w_{a}; w_{m}; w_{b}]` for
    :math:`w(\tau) = c_{0} + c_{1} \tau + c_{2} \tau^{2}` through the values at
    :math:`\tau = 0, \mathit{dt}/2, \mathit{dt}`."""
    I = np.eye(n_w)
    L = np.zeros((3 * n_w, 3 * n_w))
    L[:n_w, :n_w] = I
    L[n_w:2 * n_w] = np.hstack([-3 * I, 4 * I, -I]) / dt
    L[2 * n_w:] = 2 * np.hstack([2 * I, -4 * I, 2 * I]) / dt ** 2
    return L


def quadratic_augmented(A: Any, B: Any, H: Any) -> np.ndarray:
    r"""The generator of :math:`[x, u, v_{0}, v_{1}, v_{2}]` with :math:`w = v_{0}`,
    :math:`\dot{v}_{0} = v_{1}`, :math:`\dot{v}_{1} = v_{2}`, :math:`\dot{v}_{2} = 0` and :math:`u`
    held (see :func:`zoh_quadratic`)."""
    A, B, H = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, H))
    nx, nu, nw = A.shape[0], B.shape[1], H.shape[1]
    n = nx + nu + 3 * nw
    M = np.zeros((n, n))
    M[:nx, :nx] = A
    M[:nx, nx:nx + nu] = B
    o = nx + nu
    M[:nx, o:o + nw] = H
    M[o:o + nw, o + nw:o + 2 * nw] = np.eye(nw)
    M[o + nw:o + 2 * nw, o + 2 * nw:] = np.eye(nw)
    return M


SQUARE_STATES = CARE_SMALL
"""Above this many states :func:`zoh_quadratic` squares the half step's exponential for
the full step (one exponential of the augmented generator instead of two: ~0.4 s at 402
states)."""


def zoh_quadratic(A: Any, B: Any, H: Any, dt: float
                  ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    r"""Exact step of :math:`\dot{x} = A x + B u + H w` with :math:`u` held and :math:`w` quadratic.

    :math:`w` is the quadratic through :math:`w_{3} = [w_{a}; w_{m}; w_{b}]`, its values at the
    start, middle and end of the step.

    Parameters
    ----------
    A : array-like, (nx, nx)
        The state matrix.
    B : array-like, (nx, nu)
        The input matrix of the held input :math:`u`.
    H : array-like, (nx, nw)
        The input matrix of the disturbance :math:`w`.
    dt : float
        The step [s].

    Returns
    -------
    list of (Φ, Γu, Γw)
        :math:`x(\tau) = \Phi x + \Gamma_{u} u + \Gamma_{w} w_{3}` for :math:`\tau = \mathit{dt}/2`
        and :math:`\tau = \mathit{dt}`, in that order.
    """
    A = np.atleast_2d(np.asarray(A, float))
    B = np.atleast_2d(np.asarray(B, float))
    H = np.atleast_2d(np.asarray(H, float))
    nx, nu, nw = A.shape[0], B.shape[1], H.shape[1]
    M = quadratic_augmented(A, B, H)
    L = quadratic_coefficients(nw, dt)
    o = nx + nu
    if nx > SQUARE_STATES:  # the full step as the square of the half step's exponential
        Eh = sla.expm(M * (0.5 * dt))
        Es = (Eh[:nx], (Eh @ Eh)[:nx])
    else:  # two exponentials: the square of the half step's differs in the last bits,
        Es = tuple(sla.expm(M * tau)[:nx] for tau in (0.5 * dt, dt))  # which adaptive
        # controllers amplify (the models of the dissertation's examples)
    out = [(E[:, :nx], E[:, nx:o], E[:, o:] @ L) for E in Es]
    if nx > SQUARE_STATES:  # subnormal entries (far floors' coupling over one step,
        # < 2.2e-308) made every product with the step's matrices ~20 % slower
        out = [tuple(np.where(np.abs(m) < np.finfo(float).tiny, 0.0, m) for m in t)
               for t in out]
    return out


EPS = float(np.finfo(float).eps)

RICCATI_ACCEPT = 1e-8
"""The largest residual a Riccati solution is accepted with (:func:`solve_care`,
:func:`solve_dare`): the equation's residual relative to the sum of its terms'
magnitudes, entry by entry — a backward error, invariant under a scaling of the states
or of the weights (the solution is exact for weights changed by this fraction of the
terms)."""

NEWTON_STEPS = 60
"""At most this many Newton steps refine a Riccati solution (far from the solution each
step about halves the error; near it each doubles the correct digits)."""


def _relative(F: np.ndarray, scale: np.ndarray) -> float:
    r""":math:`\max |F_{ij}| / \mathrm{scale}_{ij}` (0/0 read as 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(F == 0, 0.0, np.abs(F) / scale)
    return float(r.max()) if r.size else 0.0


def _hamiltonian_scaling(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> np.ndarray:
    r"""Powers of two :math:`d` that balance the Hamiltonian
    :math:`\begin{bmatrix} A & -G \\ -Q & -A^{\mathsf{T}} \end{bmatrix}` by the symplectic
    similarity :math:`\operatorname{diag}(d, 1/d)` (Benner's balancing, as scipy's solvers do): the
    states :math:`x = \operatorname{diag}(1/d) \tilde{x}` give :math:`\tilde{A} = D A D^{-1}`,
    :math:`\tilde{G} = D G D`, :math:`\tilde{Q} = D^{-1} Q D^{-1}`, :math:`P = D \tilde{P} D` with
    :math:`D = \operatorname{diag}(d)` — the state and weight scales equalised, which the Schur form
    and the Lyapunov solves need when the weights span many decades."""
    n = A.shape[0]
    M = np.abs(np.block([[A, G], [Q, A.T]]))
    np.fill_diagonal(M, 0.0)
    if not np.any(M):
        return np.ones(n)
    _, (s, _) = sla.matrix_balance(M, separate=True, permute=False)
    ls = np.log2(s)
    return 2.0 ** np.clip(np.round(0.5 * (ls[n:] - ls[:n])), -120, 120)


def _care_function(A: np.ndarray, C: np.ndarray, Q: np.ndarray, P: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    r""":math:`F(P) = A^{\mathsf{T}} P + P A - P G P + Q` with :math:`G = C C^{\mathsf{T}}` and the
    sum of its terms' magnitudes, entry by entry."""
    AtP, PC = A.T @ P, P @ C
    F = AtP + AtP.T - PC @ PC.T + Q
    M = np.abs(A).T @ np.abs(P)
    aPC = np.abs(PC)
    return 0.5 * (F + F.T), M + M.T + aPC @ aPC.T + np.abs(Q)


def _care_newton(A: np.ndarray, C: np.ndarray, Q: np.ndarray, P: np.ndarray
                 ) -> tuple[np.ndarray, float, int]:
    r"""Newton–Kleinman steps from :math:`P` (:math:`G = C C^{\mathsf{T}}`) until the residual stops
    decreasing.

    Each step solves :math:`(A - G P)^{\mathsf{T}} D + D (A - G P) = -F(P)` for the correction
    :math:`D` (the Lyapunov solver's error then scales with :math:`D`, not with :math:`P`).  The
    first step may raise the residual (the start is not a Newton iterate); a later step that no
    longer gains a factor 2 ends the iteration (the rounding floor).

    Returns
    -------
    P : ndarray
        The iterate with the smallest residual.
    residual : float
        Its residual (:data:`RICCATI_ACCEPT`'s measure).
    steps : int
        The Newton steps taken.
    """
    F, scale = _care_function(A, C, Q, P)
    r = _relative(F, scale)
    best, r_best, prev, steps = P, r, r, 0
    while steps < NEWTON_STEPS and r > 4 * EPS:
        try:
            D = sla.solve_continuous_lyapunov((A - C @ (P @ C).T).T, -F)
        except (np.linalg.LinAlgError, ValueError):
            break
        X = P + 0.5 * (D + D.T)
        Fx, sx = _care_function(A, C, Q, X)
        rx = _relative(Fx, sx)
        if not np.isfinite(rx):
            break
        steps += 1
        P, F, r = X, Fx, rx
        if r < r_best:
            best, r_best = P, r
        if steps > 1 and r > 0.5 * prev:
            break
        prev = r
    return best, r_best, steps


def solve_care(A: Any, B: Any, Q: Any, R: Any, N: Any = None
               ) -> tuple[np.ndarray, dict]:
    r"""Certified stabilising solution of
    :math:`A^{\mathsf{T}} P + P A - (P B + N) R^{-1} (B^{\mathsf{T}} P + N^{\mathsf{T}}) + Q = 0`.

    The problem is balanced first, by a symplectic diagonal scaling of its Hamiltonian
    with powers of two (weights such as :math:`Q = 10^{8}` on displacements and :math:`R = 10^{-6}`
    on a force, SI, span 14 decades; the Schur form and the Lyapunov solves lose those digits
    unscaled). Above :data:`CARE_SMALL` states the start is the balanced Hamiltonian's ordered real
    Schur form (Laub's method, :math:`P = U_{21} U_{11}^{-1}`; scipy's QZ of the :math:`2n + m`
    pencil costs seconds there and loses digits); up to it, and wherever that start
    fails, :func:`scipy.linalg.solve_continuous_are`.  A start is refined by
    Newton–Kleinman steps to convergence (scipy's only when its residual is above
    :data:`RICCATI_ACCEPT`) and accepted only with a residual below
    :data:`RICCATI_ACCEPT` and a stabilising gain (:math:`A - B K` Hurwitz).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n)
    R : array_like, shape (m, m)
    N : array_like, shape (n, m), optional
        Cross weight.

    Returns
    -------
    P : ndarray, shape (n, n)
    info : dict
        ``method`` (``"schur+newton"``, ``"scipy"`` or ``"scipy+newton"``: the start and
        whether Newton steps refined it), ``residual`` (of the returned :math:`P`, the
        measure of :data:`RICCATI_ACCEPT`), ``newton_steps``.

    Raises
    ------
    numpy.linalg.LinAlgError
        No stabilising solution that the residual certifies.
    """
    A, B, Q, R = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, Q, R))
    n = A.shape[0]
    A0, B0, Q0, R0, N0 = A, B, Q, R, N
    if N is not None:  # u = v - R⁻¹N'x removes the cross weight
        N = np.asarray(N, float).reshape(n, -1)
        RiNt = np.linalg.solve(R, N.T)
        A, Q = A - B @ RiNt, Q - N @ RiNt
    Q = 0.5 * (Q + Q.T)
    # G = B R⁻¹ B' = C C' with C = B L⁻ᵀ, R = L L' (PGP in n² m operations)
    C = sla.solve_triangular(np.linalg.cholesky(0.5 * (R + R.T)), B.T, lower=True).T
    G = C @ C.T
    d = _hamiltonian_scaling(A, G, Q)
    dd = np.outer(d, d)
    As, Cs, Gs, Qs = d[:, None] * A / d[None, :], d[:, None] * C, G * dd, Q / dd

    def scipy_start() -> np.ndarray:
        return sla.solve_continuous_are(A0, B0, Q0, R0, s=N0)

    def schur_start() -> np.ndarray:
        H = np.block([[As, -Gs], [-Qs, -As.T]])
        _, U, sdim = sla.schur(H, sort="lhp")
        if sdim != n:
            raise np.linalg.LinAlgError("the Hamiltonian has eigenvalues on the imaginary "
                                        "axis")
        Ps = np.linalg.solve(U[:n, :n].T, U[n:, :n].T).T
        return dd * Ps

    starts = ([("scipy", scipy_start), ("schur", schur_start)] if n <= CARE_SMALL else
              [("schur", schur_start), ("scipy", scipy_start)])
    found: list[str] = []
    for name, start in starts:
        try:
            P = start()
        except (np.linalg.LinAlgError, ValueError) as exc:
            found.append(f"{name}: {exc}")
            continue
        if not np.all(np.isfinite(P)):
            found.append(f"{name}: not finite")
            continue
        P = 0.5 * (P + P.T)
        steps = 0
        r = _relative(*_care_function(A, C, Q, P))
        if name == "schur" or not r <= RICCATI_ACCEPT:
            # the residual is the same in the balanced coordinates (entry by entry,
            # relative to the terms: a diagonal scaling cancels)
            Ps, r, steps = _care_newton(As, Cs, Qs, P / dd)
            P = dd * Ps
        if not (r <= RICCATI_ACCEPT and np.all(np.isfinite(P))):
            found.append(f"{name}: residual {r:.2g} above the accepted {RICCATI_ACCEPT:g}")
            continue
        if np.linalg.eigvals(A - C @ (P @ C).T).real.max() >= 0:
            found.append(f"{name}: not stabilising")
            continue
        method = "schur+newton" if name == "schur" else (
            "scipy+newton" if steps else "scipy")
        return P, {"method": method, "residual": r, "newton_steps": steps}
    raise np.linalg.LinAlgError("no certified stabilising solution (" + "; ".join(found)
                                + ")")


def care(A: Any, B: Any, Q: Any, R: Any, N: Any = None) -> np.ndarray:
    r"""Stabilising solution :math:`P` of
    :math:`A^{\mathsf{T}} P + P A - (P B + N) R^{-1} (B^{\mathsf{T}} P + N^{\mathsf{T}}) + Q = 0`.

    :func:`solve_care`'s solution (without its report).

    Parameters
    ----------
    A, B, Q, R, N : array_like
        As for :func:`solve_care`.

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    numpy.linalg.LinAlgError
        No certified stabilising solution.
    """
    return solve_care(A, B, Q, R, N)[0]


def _dare_function(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                   M: np.ndarray, P: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r""":math:`F(P) = A^{\mathsf{T}} P A - P - (A^{\mathsf{T}} P B + M)(R + B^{\mathsf{T}} P
    B)^{-1}(B^{\mathsf{T}} P A + M^{\mathsf{T}}) + Q`, the sum of its terms' magnitudes entry by
    entry, and the gain :math:`K = (R + B^{\mathsf{T}} P B)^{-1}(B^{\mathsf{T}} P A +
    M^{\mathsf{T}})`."""
    PA, PB = P @ A, P @ B
    L = A.T @ PB + M
    K = np.linalg.solve(R + B.T @ PB, L.T)
    F = A.T @ PA - P - L @ K + Q
    scale = (np.abs(A).T @ (np.abs(P) @ np.abs(A)) + np.abs(P) + np.abs(L) @ np.abs(K)
             + np.abs(Q))
    return 0.5 * (F + F.T), scale, K


def _dare_newton(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 M: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, float, int]:
    r"""Newton (Hewer) steps for the DARE from :math:`P`, as :func:`_care_newton`: each solves
    :math:`A_{\mathrm{cl}}^{\mathsf{T}} D A_{\mathrm{cl}} - D + F(P) = 0` with
    :math:`A_{\mathrm{cl}} = A - B K(P)` for the correction :math:`D`."""
    F, scale, K = _dare_function(A, B, Q, R, M, P)
    r = _relative(F, scale)
    best, r_best, prev, steps = P, r, r, 0
    while steps < NEWTON_STEPS and r > 4 * EPS:
        try:
            D = sla.solve_discrete_lyapunov((A - B @ K).T, F)
        except (np.linalg.LinAlgError, ValueError):
            break
        X = P + 0.5 * (D + D.T)
        try:
            Fx, sx, Kx = _dare_function(A, B, Q, R, M, X)
        except np.linalg.LinAlgError:
            break
        rx = _relative(Fx, sx)
        if not np.isfinite(rx):
            break
        steps += 1
        P, F, K, r = X, Fx, Kx, rx
        if r < r_best:
            best, r_best = P, r
        if steps > 1 and r > 0.5 * prev:
            break
        prev = r
    return best, r_best, steps


def solve_dare(A: Any, B: Any, Q: Any, R: Any, M: Any = None
               ) -> tuple[np.ndarray, dict]:
    r"""Certified stabilising solution of the discrete algebraic Riccati equation
    :math:`A^{\mathsf{T}} P A - P - (A^{\mathsf{T}} P B + M)(R + B^{\mathsf{T}} P
    B)^{-1}(B^{\mathsf{T}} P A + M^{\mathsf{T}}) + Q = 0`.

    Up to :data:`CARE_SMALL` states :func:`scipy.linalg.solve_discrete_are`'s solution,
    of the problem as given and, where that fails, of the problem balanced
    (as for :func:`solve_care`), refined by Newton (Hewer) steps where its residual is
    above :data:`RICCATI_ACCEPT`; above :data:`CARE_SMALL` states, and where those fail,
    the ordered Schur form of the balanced problem's symplectic matrix
    :math:`\begin{bmatrix} A + G A^{-\mathsf{T}} Q & -G A^{-\mathsf{T}} \\ -A^{-\mathsf{T}} Q &
    A^{-\mathsf{T}} \end{bmatrix}` (:math:`G = B R^{-1} B^{\mathsf{T}}`, :math:`A` invertible as a
    sampled plant's is) refined by Newton steps to convergence.  A solution is accepted only with a
    residual below :data:`RICCATI_ACCEPT` and a stabilising gain (:math:`A - B K` inside the unit
    circle).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n)
    R : array_like, shape (m, m)
    M : array_like, shape (n, m), optional
        Cross weight.

    Returns
    -------
    P : ndarray, shape (n, n)
    info : dict
        ``method`` (``"scipy"``, ``"scipy balanced"`` or ``"schur"``, with ``"+newton"``
        where Newton steps refined it), ``residual``, ``newton_steps`` (as
        :func:`solve_care`'s).

    Raises
    ------
    numpy.linalg.LinAlgError
        No stabilising solution that the residual certifies.
    """
    A, B, Q, R = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, Q, R))
    n, m = B.shape
    Mz = np.zeros((n, m)) if M is None else np.asarray(M, float).reshape(n, m)
    Q = 0.5 * (Q + Q.T)
    try:
        G = B @ np.linalg.solve(R, B.T)
    except np.linalg.LinAlgError:  # a singular R (R + B'PB may not be): scale by B B'
        G = B @ B.T
    d = _hamiltonian_scaling(A, 0.5 * (G + G.T), Q)
    dd = np.outer(d, d)
    As, Bs, Qs, Ms = d[:, None] * A / d[None, :], d[:, None] * B, Q / dd, Mz / d[:, None]

    def plain() -> np.ndarray:
        return sla.solve_discrete_are(A, B, Q, R, s=M if M is None else Mz)

    def balanced() -> np.ndarray:
        return dd * sla.solve_discrete_are(As, Bs, Qs, R, s=Ms)

    def schur() -> np.ndarray:
        # the symplectic matrix of the balanced problem without its cross weight
        RiMt = np.linalg.solve(R, Ms.T)
        Ab, Qb = As - Bs @ RiMt, Qs - Ms @ RiMt
        Gb = Bs @ np.linalg.solve(R, Bs.T)
        Ai = np.linalg.inv(Ab.T)
        Z = np.block([[Ab + Gb @ Ai @ Qb, -Gb @ Ai], [-Ai @ Qb, Ai]])
        if not np.all(np.isfinite(Z)):
            raise np.linalg.LinAlgError("the state matrix is singular")
        _, U, sdim = sla.schur(Z, sort="iuc")
        if sdim != n:
            raise np.linalg.LinAlgError("the symplectic matrix has eigenvalues on the "
                                        "unit circle")
        return dd * np.linalg.solve(U[:n, :n].T, U[n:, :n].T).T

    found: list[str] = []
    starts = [("scipy", plain), ("scipy balanced", balanced), ("schur", schur)]
    if n > CARE_SMALL:  # the 2n symplectic matrix's Schur form before the 2n + m pencil
        starts = [starts[2], starts[0]]
    for name, start in starts:
        try:
            P = start()
            if not np.all(np.isfinite(P)):
                raise ValueError("not finite")
            P = 0.5 * (P + P.T)
            F, scale, _ = _dare_function(A, B, Q, R, Mz, P)
        except (np.linalg.LinAlgError, ValueError) as exc:
            found.append(f"{name}: {exc}")
            continue
        r, steps = _relative(F, scale), 0
        if name == "schur" or not r <= RICCATI_ACCEPT:
            Ps, r, steps = _dare_newton(As, Bs, Qs, R, Ms, P / dd)
            P = dd * Ps
            P = 0.5 * (P + P.T)
            try:
                F, scale, _ = _dare_function(A, B, Q, R, Mz, P)
            except np.linalg.LinAlgError as exc:
                found.append(f"{name}: {exc}")
                continue
            r = _relative(F, scale)
        if not (r <= RICCATI_ACCEPT and np.all(np.isfinite(P))):
            found.append(f"{name}: residual {r:.2g} above the accepted {RICCATI_ACCEPT:g}")
            continue
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + Mz.T)
        if np.abs(np.linalg.eigvals(A - B @ K)).max() >= 1:
            found.append(f"{name}: not stabilising")
            continue
        return P, {"method": name + ("+newton" if steps else ""), "residual": r,
                   "newton_steps": steps}
    raise np.linalg.LinAlgError("no certified stabilising solution (" + "; ".join(found)
                                + ")")


def dare_gain(A: Any, B: Any, Q: Any, R: Any, M: Any = None, *,
              recursion_fallback: bool = False, horizon: int = 0
              ) -> tuple[np.ndarray, np.ndarray, str]:
    r"""Discrete LQR: :math:`u_{k} = -K x_{k}` minimising
    :math:`\sum x^{\mathsf{T}} Q x + u^{\mathsf{T}} R u + 2 x^{\mathsf{T}} M u`.

    Parameters
    ----------
    A, B : array_like
        Discrete-time model :math:`x_{k+1} = A x_{k} + B u_{k}`.
    Q, R, M : array_like
        Weights (:math:`M` the cross weight, optional).
    recursion_fallback : bool
        Where the DARE has no stabilising solution (a mode on the unit circle that the
        input cannot reach), iterate the Riccati difference equation instead (the
        cost-to-go of a long finite horizon).
    horizon : int
        With the fallback: at least :math:`\max(2000, 50 \cdot \text{horizon})` iterations are
        allowed.

    Returns
    -------
    K : ndarray, shape (m, n)
        :math:`K = (R + B^{\mathsf{T}} P B)^{-1}(B^{\mathsf{T}} P A + M^{\mathsf{T}})`.
    P : ndarray, shape (n, n)
    source : {"dare", "riccati recursion"}

    Raises
    ------
    ComputationError
        No stabilising solution (and no fallback, or a diverging recursion).
    """
    A, B, Q, R = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, Q, R))
    Mc = None if M is None else np.atleast_2d(np.asarray(M, float))
    source = "dare"
    try:
        P, _ = solve_dare(A, B, Q, R, Mc)
    except (np.linalg.LinAlgError, ValueError) as exc:
        if not recursion_fallback:
            raise ComputationError(f"discrete LQR: the Riccati equation: {exc}") from None
        source = "riccati recursion"
        Mr = np.zeros((A.shape[0], B.shape[1])) if Mc is None else Mc
        P = Q.copy()
        for _ in range(max(2000, 50 * horizon)):
            G = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + Mr.T)
            Pn = Q + A.T @ P @ A - (A.T @ P @ B + Mr) @ G
            Pn = 0.5 * (Pn + Pn.T)
            done = np.max(np.abs(Pn - P)) <= 1e-12 * max(1.0, np.max(np.abs(Pn)))
            P = Pn
            if done:
                break
        if not np.all(np.isfinite(P)):
            raise ComputationError("the discrete Riccati equation has no solution and "
                                   "its recursion diverges") from None
    rhs = B.T @ P @ A if Mc is None else B.T @ P @ A + Mc.T
    K = np.linalg.solve(R + B.T @ P @ B, rhs)
    return K, P, source


def expm_mx(M: Any, norm0: float) -> Any:
    r""":math:`\exp(M)` of a CasADi MX matrix by scaling and squaring a degree-18 Taylor series.

    Parameters
    ----------
    M : casadi.MX
        Square matrix (any expression of parameters).
    norm0 : float
        The 1-norm of :math:`M` at the nominal point: it fixes the number of squarings
        (so that the graph does not branch on the parameters).

    Returns
    -------
    casadi.MX
        Equal to ``scipy.linalg.expm`` to round-off near the nominal point, and
        differentiable in the entries of :math:`M`.
    """
    import casadi as ca

    s = max(0, int(np.ceil(np.log2(max(norm0, 1e-300) / 0.25)))) if norm0 > 0.25 else 0
    X = M / (2.0 ** s)
    n = M.shape[0]
    E = ca.MX.eye(n)
    term = ca.MX.eye(n)
    for k in range(1, 19):
        term = ca.mtimes(term, X) / k
        E = E + term
    for _ in range(s):
        E = ca.mtimes(E, E)
    return E


AFFINE_RTOL = 1e-9
"""How closely a map must equal its Jacobian's product at random points to be taken as
affine (:func:`affine_part`), relative to the terms' magnitudes."""


def affine_part(y: Any, v: Any) -> tuple[np.ndarray, np.ndarray] | None:
    r"""The Jacobian :math:`J` and the value :math:`y_0` at zero of a CasADi expression that is
    affine in ``v`` (:math:`y = J v + y_0`), or None.

    None where the Jacobian depends on ``v`` (a limit), ``y`` has free symbols besides
    ``v``, its numbers are not finite, or at random points of magnitudes 1e-3, 1 and 1e3
    ``y`` is not :math:`J v + y_0` to :data:`AFFINE_RTOL` of the terms (a switching law: ``sign``
    and branches with constant values have a zero Jacobian).

    Parameters
    ----------
    y : casadi.SX
        A column.
    v : casadi.SX
        A column of symbols.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray) or None
        ``J`` (rows of ``y`` by entries of ``v``) and ``y0``.
    """
    import casadi as ca  # on first use

    J = ca.jacobian(y, v)
    if ca.depends_on(J, v):
        return None
    f = ca.Function("affine_part", [v], [J, y])
    try:
        J0, y0 = f(np.zeros(v.numel()))
    except RuntimeError:  # a free symbol besides v
        return None
    Jv = np.array(J0, float).reshape(y.numel(), v.numel())
    y0 = np.array(y0, float).ravel()
    if not (np.all(np.isfinite(Jv)) and np.all(np.isfinite(y0))):
        return None
    rng = np.random.default_rng(0)
    for scale in (1e-3, 1.0, 1e3):  # the map at points of several magnitudes
        pt = rng.normal(size=v.numel()) * scale
        got = np.array(f(pt)[1], float).ravel()
        scale_terms = np.abs(Jv) @ np.abs(pt) + np.abs(y0) + np.abs(got)
        if not np.all(np.abs(got - (Jv @ pt + y0)) <= AFFINE_RTOL * scale_terms + 1e-300):
            return None
    return Jv, y0


def block_diagonal(*blocks: np.ndarray) -> np.ndarray:
    """The matrices ``blocks`` along the diagonal of one (as ``scipy.linalg.block_diag``
    for 2-D arrays, without its per-call overhead: a design builds several for its
    sensors' filters).

    Parameters
    ----------
    *blocks : numpy.ndarray, 2-D
        Each may have zero rows or columns.

    Returns
    -------
    numpy.ndarray, shape (sum of rows, sum of columns)
    """
    mats = [np.asarray(b, float) for b in blocks]
    out = np.zeros((sum(m.shape[0] for m in mats), sum(m.shape[1] for m in mats)))
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def distinct_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a real array, compared bit for bit (``-0.0`` is not ``0.0``):
    runs from equal states step through the same numbers, so they are computed once.

    Parameters
    ----------
    a : numpy.ndarray, shape (rows, n)

    Returns
    -------
    first : numpy.ndarray of int
        The first row of each distinct one, in the order of their bits.
    inverse : numpy.ndarray of int, shape (rows,)
        Each row's index in ``first``.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    bits = a.view(np.int64) if a.shape[1] else np.zeros((a.shape[0], 1), np.int64)
    _, first, inverse = np.unique(bits, axis=0, return_index=True, return_inverse=True)
    return first, np.asarray(inverse).reshape(-1)


def evaluate_into_arrays(F: Any, args: Sequence) -> list[np.ndarray]:
    """Evaluate a CasADi Function with its outputs written straight into NumPy arrays.

    ``F(*args)`` returns CasADi matrices, and their conversion (``np.array``) costs a
    whole run's records more than once again in time and memory; evaluated through
    :meth:`casadi.Function.buffer` with NumPy memory as its results, each output is
    written once, in place, by the same evaluation (the same numbers bit for bit).

    Parameters
    ----------
    F : casadi.Function
        Its inputs dense.
    args : sequence of array_like
        Per input of ``F`` its numbers (as many as the input has entries, column-major
        where it is a matrix).

    Returns
    -------
    list of numpy.ndarray
        Per output of ``F`` its dense matrix (Fortran-ordered, shape ``F.size_out(i)``;
        entries outside a sparse output's pattern zero).

    Raises
    ------
    ValueError
        An input of the wrong size or a sparse input.
    RuntimeError
        The evaluation failed.
    """
    buf, evaluate = F.buffer()
    keep = []
    for i, a in enumerate(args):
        sp = F.sparsity_in(i)
        v = np.asarray(a, dtype=float)
        v = np.ascontiguousarray(v.T if v.ndim == 2 else v).ravel()  # column-major
        if not sp.is_dense() or v.size != sp.numel():
            raise ValueError(f"{F.name()}: input {F.name_in(i)!r} has {v.size} numbers, "
                             f"expected a dense {sp.size1()}x{sp.size2()}")
        keep.append(v)
        buf.set_arg(i, v.data)
    outs, scatter = [], []
    for i in range(F.n_out()):
        sp = F.sparsity_out(i)
        # C-ordered transpose: CasADi's column-major order; written whole where dense
        full = (np.empty if sp.is_dense() else np.zeros)((sp.size2(), sp.size1()))
        if sp.is_dense():
            buf.set_res(i, full.data)
        else:
            nz = np.empty(sp.nnz())
            buf.set_res(i, nz.data)
            scatter.append((full, nz, sp))
        outs.append(full.T)
    evaluate()
    if buf.ret() != 0:
        raise RuntimeError(f"{F.name()}: evaluation failed (status {buf.ret()})")
    for full, nz, sp in scatter:
        full[np.asarray(sp.get_col(), int), np.asarray(sp.row(), int)] = nz
    return outs


def jit_options(compile: bool = True, flags: tuple[str, ...] = ("-O2",)) -> dict:
    """CasADi Function options that JIT-compile with the system C compiler.

    Parameters
    ----------
    compile : bool
        False gives no options (the Function runs in CasADi's virtual machine).
    flags : tuple of str
        Compiler flags (``-O2``: ``-O3`` took minutes on long fixed-trip loops).

    Returns
    -------
    dict
    """
    if not compile:
        return {}
    import tempfile

    # the generated C and object files go to the temporary directory, not the user's
    # current directory
    opts: dict[str, Any] = {"flags": list(flags), "verbose": False,
                            "directory": tempfile.gettempdir()}
    cc = c_compiler()
    if cc is not None:  # the compiler every other compile uses ($CC)
        opts["compiler"] = cc
    return {"jit": True, "compiler": "shell", "jit_options": opts}


@contextlib.contextmanager
def blas_threads(n: int = 1) -> Iterator[None]:
    """Run BLAS/LAPACK on at most :math:`n` threads inside the block.

    The matrices of a building model (tens to hundreds of states) are too small for
    threads to pay, and where cores are shared (sweeps in a process pool, a busy
    machine) OpenBLAS threads waiting for each other made an eigenvalue problem of 200
    states 50 times slower.  Uses threadpoolctl where it is installed; else does nothing.

    Parameters
    ----------
    n : int
        The most threads BLAS may use in the block.

    Yields
    ------
    None
    """
    controller = _threadpools()
    if controller is None or all(  # already at most n (e.g. OPENBLAS_NUM_THREADS=1): a
            # limit costs ~0.1 ms, as much as a small run
            (lc.num_threads or 1) <= n for lc in controller.lib_controllers
            if lc.user_api == "blas"):
        yield
        return
    with controller.limit(limits=n, user_api="blas"):
        yield


@functools.lru_cache(maxsize=1)
def _threadpools() -> Any:
    """threadpoolctl's controller of the loaded BLAS libraries (found once: scanning the
    process's libraries costs a millisecond)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - optional
        return None
    return ThreadpoolController()


# --- compiling with a cache -------------------------------------------------------------

def cache_directory() -> Path:
    """Where compiled code is kept (:func:`reatool.cachedir.cache_directory` ``"jit"``:
    ``$REATOOL_CACHE/jit``, else ``~/.cache/reatool/jit``).

    Returns
    -------
    Path
        The directory, created.
    """
    return _cache_directory("jit")


def c_compiler() -> str | None:
    """The system C compiler every compile of reatool uses, or None where there is none.

    Returns
    -------
    str or None
        The path of ``$CC`` where it is set (a name on ``PATH`` or a path), else of
        ``gcc``; else of ``cc``.
    """
    cc = os.environ.get("CC", "").strip() or "gcc"
    return shutil.which(cc) or shutil.which("cc")


def compiler_available() -> bool:
    """Whether a C compiler is there (:func:`c_compiler`) and ``REATOOL_NO_JIT`` is not
    set.

    Returns
    -------
    bool
    """
    return not os.environ.get("REATOOL_NO_JIT") and c_compiler() is not None


@functools.cache
def c_literal(v: float) -> str:
    """A double as a C literal that reads back exactly (``repr``; inf/nan as macros).

    Parameters
    ----------
    v : float
        The number.

    Returns
    -------
    str
        ``repr(v)``, ``NAN``, ``INFINITY`` or ``(-INFINITY)``.
    """
    v = float(v)
    if np.isnan(v):
        return "NAN"
    if np.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(v)


def c_source(name: str) -> str:
    """The text of one of the package's C sources.

    Parameters
    ----------
    name : str
        The file name in ``reatool/data/c`` (e.g. ``"modal.c"``).

    Returns
    -------
    str
    """
    return resources.files("reatool").joinpath("data", "c", name).read_text(encoding="utf-8")


@functools.cache
def _compiler_id(cc: str | None) -> str:
    cc = cc or "none"
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return cc + out.stdout.splitlines()[0] if out.stdout else cc
    except (OSError, subprocess.SubprocessError):
        return cc


def _key(parts: Sequence[bytes]) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()[:40]


def load_compiled(source: str, flags: Sequence[str], name: str, function: str,
                  argtypes: Sequence) -> ctypes.CDLL | None:
    """C ``source`` compiled (:func:`compile_shared`) and loaded, its ``function`` given
    ``argtypes`` and no result; None without a compiler or where the compile fails (the
    caller then runs its numpy path).

    Parameters
    ----------
    source : str
        The C source.
    flags : sequence of str
        The compiler's flags (``("-O2",)``).
    name : str
        The library's base name.
    function : str
        The C function to set up.
    argtypes : sequence
        Its ``ctypes`` argument types.

    Returns
    -------
    ctypes.CDLL or None
        The loaded library; None without a compiler or when the compile fails.
    """
    if not compiler_available():
        return None
    try:
        lib = ctypes.CDLL(str(compile_shared(source, flags, name=name)))
    except (ComputationError, OSError):  # pragma: no cover - a compiler that fails
        return None
    fn = getattr(lib, function)
    fn.restype = None
    fn.argtypes = list(argtypes)
    return lib


def compiled_path(source: str | bytes, flags: Sequence[str] = ("-O2",)) -> Path:
    """Where :func:`compile_shared` keeps the library of ``source`` (C source, or any
    bytes that identify it; the file may not exist yet)."""
    data = source.encode() if isinstance(source, str) else source
    key = _key([data, " ".join(flags).encode(), _compiler_id(c_compiler()).encode()])
    return cache_directory() / f"{key}.so"


def compile_shared(source: str, flags: Sequence[str] = ("-O2",), *,
                   name: str = "code", key: bytes | None = None) -> Path:
    """Compile C ``source`` into a shared library (cached) and return its path.

    The source is written and compiled in a temporary directory that is removed
    afterwards, also when the compile fails or is interrupted; the library moves into
    the cache (:func:`cache_directory`) under a hash of the source, the flags and the
    compiler, so that the same code is compiled once.

    Parameters
    ----------
    source : str
        The C source.
    flags : sequence of str
        The compiler's flags.
    name : str
        The base name of the source and library files while compiling.
    key : bytes, optional
        Accepted but not used: the library is cached under the hash of ``source``,
        ``flags`` and the compiler (:func:`compiled_path`).

    Returns
    -------
    Path
        The shared library in the cache.

    Raises
    ------
    ComputationError
        No compiler, or the compile failed.
    """
    target = compiled_path(source, flags)
    if target.exists():
        return target
    cc = c_compiler()
    if cc is None or os.environ.get("REATOOL_NO_JIT"):
        raise ComputationError("no C compiler to compile with (install gcc, or run "
                               "uncompiled)")
    with tempfile.TemporaryDirectory(prefix="reatool-jit-") as tmp:
        src = Path(tmp) / f"{name}.c"
        src.write_text(source)
        lib = Path(tmp) / f"{name}.so"
        cmd = [cc, *flags, "-fPIC", "-shared", str(src), "-o", str(lib), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
        if res.returncode != 0:
            raise ComputationError(f"the C compiler failed: {res.stderr.strip()[:500]}")
        # into the cache atomically (a temporary name in the cache, then rename)
        fd, part = tempfile.mkstemp(dir=target.parent, prefix=".part-", suffix=".so")
        os.close(fd)
        try:
            shutil.copyfile(lib, part)
            os.replace(part, target)
        finally:
            if os.path.exists(part):
                os.remove(part)
    return target


def compile_function(F: Any, flags: Sequence[str] = ("-O2",)) -> Any:
    """A CasADi Function compiled with the system C compiler (cached by its graph).

    The key is a hash of the Function's serialisation, so that a repeated run or sweep
    loads the library compiled before instead of compiling again.

    Parameters
    ----------
    F : casadi.Function
        The Function to compile.
    flags : sequence of str
        The compiler's flags.

    Returns
    -------
    casadi.Function
        The compiled Function (``casadi.external``), same inputs and outputs.
    """
    import casadi as ca

    name = F.name()
    key = F.serialize().encode() + ca.__version__.encode()
    path = compiled_path(key, flags)
    if not path.exists():
        path = compile_shared(_generated_source(F), flags, name=name, key=key)
    return ca.external(name, str(path))


def _generated_source(F: Any) -> str:
    """The C code CasADi generates for :math:`F` (in a temporary directory)."""
    import casadi as ca

    with tempfile.TemporaryDirectory(prefix="reatool-cg-") as tmp:
        cg = ca.CodeGenerator(f"{F.name()}.c", {"with_header": False})
        cg.add(F)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{F.name()}.c").read_text()
