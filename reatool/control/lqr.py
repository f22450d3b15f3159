"""Linear quadratic regulator (seed chapter 5), continuous and sampled.

The design minimises ``J = integral(x' Q x + u' R u + 2 x' N u) dt`` for
``x' = A x + B u``; the optimal input is ``u = -K x`` with
``K = R^-1 (B' P + N')`` and ``P`` the stabilising solution of the continuous algebraic
Riccati equation ``A' P + P A - (P B + N) R^-1 (B' P + N') + Q = 0``.

The sampled version (:func:`dlqr`) holds ``u`` constant over each sample (zero-order
hold), discretises the plant exactly,
``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] T)``, and minimises the sum
``sum_k x_k' Q x_k + u_k' R u_k + 2 x_k' N u_k`` through the discrete Riccati equation;
``K = (R + Bd' P Bd)^-1 (Bd' P Ad + N')``.

Both work on plain numpy matrices in whatever consistent units the caller uses;
:class:`LQRController` designs on the SI linearisation of the plant, with SI weights
(see :mod:`reatool.control.weights` for the conversion from the model file's units).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla

from reatool.control.base import Controller, DesignContext
from reatool.errors import ComputationError, InputError
from reatool.numerics import dare_gain
from reatool.numerics import zoh as c2d_zoh

__all__ = ["lqr", "dlqr", "c2d_zoh", "linear_feedback", "LQRController"]


def _as_matrices(A: Any, B: Any) -> tuple[np.ndarray, np.ndarray]:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A.shape}")
    if B.shape[0] != n:
        raise ValueError(f"B must have {n} rows, got shape {B.shape}")
    return A, B


def _weights(
    Q: Any, R: Any, N: Any, n: int, m: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if Q.shape != (n, n):
        raise InputError(f"expected a {n}x{n} state weight, got shape {Q.shape}", key="Q")
    if R.shape != (m, m):
        raise InputError(f"expected a {m}x{m} input weight, got shape {R.shape}", key="R")
    if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(R))):
        raise InputError("weights must be finite", key="Q" if not np.all(np.isfinite(Q)) else "R")
    Q = 0.5 * (Q + Q.T)
    R = 0.5 * (R + R.T)
    if np.linalg.eigvalsh(R).min() <= 0:
        raise InputError("the input weight must be positive definite", key="R")
    if N is not None:
        N = np.asarray(N, dtype=float).reshape(n, m)
    return Q, R, N


def lqr(
    A: Any, B: Any, Q: Any, R: Any, N: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time LQR gain of ``u = -K x``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n)
        State weight (symmetric, positive semidefinite).
    R : array_like, shape (m, m) or scalar when m = 1
        Input weight (symmetric, positive definite).
    N : array_like, shape (n, m), optional
        Cross weight of ``2 x' N u``.

    Returns
    -------
    K : ndarray, shape (m, n)
        Optimal gain, ``u = -K x``.
    P : ndarray, shape (n, n)
        Stabilising solution of the algebraic Riccati equation.
    eigs : ndarray, shape (n,)
        Closed-loop eigenvalues, of ``A - B K``.

    Raises
    ------
    InputError
        Weights of the wrong size, or an input weight that is not positive definite.
    ComputationError
        No stabilising solution (e.g. ``(A, B)`` not stabilisable, or ``(Q, A)`` with
        unobservable modes on the imaginary axis).
    """
    A, B = _as_matrices(A, B)
    n, m = B.shape
    Q, R, N = _weights(Q, R, N, n, m)
    try:
        P = sla.solve_continuous_are(A, B, Q, R, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ComputationError(f"LQR: the Riccati equation has no stabilising solution "
                               f"({exc})") from None
    BtP = B.T @ P if N is None else B.T @ P + N.T
    K = np.linalg.solve(R, BtP)
    eigs = np.linalg.eigvals(A - B @ K)
    if not np.all(np.isfinite(K)) or np.max(eigs.real) >= 0:
        raise ComputationError("LQR: the design does not stabilise the plant")
    return K, P, eigs


def dlqr(
    A: Any,
    B: Any,
    Q: Any,
    R: Any,
    sample_time: float,
    H: Any = None,
    *,
    N: Any = None,
) -> tuple[np.ndarray, ...]:
    """LQR of the plant sampled with a zero-order hold.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous-time state matrix.
    B : array_like, shape (n, m)
        Continuous-time input matrix.
    Q : array_like, shape (n, n)
        Weight on the sampled states ``x_k``.
    R : array_like, shape (m, m)
        Weight on the held inputs ``u_k``.
    sample_time : float
        Sample (hold) time ``T`` [s].
    H : array_like, shape (n, n_w), optional
        Continuous-time disturbance matrix; when given it is discretised with the same
        hold and returned as a sixth element ``Hd`` (the design does not depend on it).
    N : array_like, shape (n, m), optional
        Cross weight of ``2 x_k' N u_k``.

    Returns
    -------
    K : ndarray, shape (m, n)
        Gain of ``u_k = -K x_k``.
    P : ndarray, shape (n, n)
        Stabilising solution of the discrete algebraic Riccati equation.
    eigs : ndarray, shape (n,)
        Closed-loop eigenvalues of ``Ad - Bd K`` (inside the unit circle).
    Ad, Bd : ndarray
        The zero-order-hold discretisation of ``(A, B)``.
    Hd : ndarray, shape (n, n_w)
        Only when ``H`` is given: its zero-order-hold discretisation.

    Raises
    ------
    InputError, ComputationError
        As for :func:`lqr`.
    """
    A, B = _as_matrices(A, B)
    n, m = B.shape
    Q, R, N = _weights(Q, R, N, n, m)
    if H is not None:
        H = np.asarray(H, dtype=float)
        if H.ndim == 1:
            H = H.reshape(-1, 1)
        if H.shape[0] != n:
            raise ValueError(f"H must have {n} rows, got shape {H.shape}")
        Ad, BHd = c2d_zoh(A, np.hstack([B, H]), sample_time)
        Bd, Hd = BHd[:, :m], BHd[:, m:]
    else:
        Ad, Bd = c2d_zoh(A, B, sample_time)
    K, P, _ = dare_gain(Ad, Bd, Q, R, N)
    eigs = np.linalg.eigvals(Ad - Bd @ K)
    if not np.all(np.isfinite(K)) or np.max(np.abs(eigs)) >= 1:
        raise ComputationError("discrete LQR: the design does not stabilise the plant")
    if H is not None:
        return K, P, eigs, Ad, Bd, Hd
    return K, P, eigs, Ad, Bd


def _is_casadi(x: Any) -> bool:
    import casadi as ca

    return isinstance(x, ca.SX | ca.MX | ca.DM)


def linear_feedback(K: np.ndarray, x: Any) -> Any:
    """``-K x`` for a numpy gain and a numpy or CasADi (SX/MX/DM) state.

    A numpy ``x`` of shape (n,) gives shape (m,); CasADi values give an (m, 1) column.
    """
    if _is_casadi(x):
        import casadi as ca

        return -ca.mtimes(ca.DM(np.asarray(K, dtype=float)), x)
    return -(np.asarray(K, dtype=float) @ np.asarray(x, dtype=float))


class LQRController(Controller):
    """Full-state LQR feedback ``u = sat(-K x)``, designed on the linearised plant.

    Parameters
    ----------
    name : str
        The controller's name in the study.
    Q : array_like, shape (n_x, n_x)
        State weight, SI (the caller converts the study's weights, see
        :func:`reatool.control.weights.weight_matrix`).
    R : array_like, shape (n_u, n_u) or scalar for one input
        Input weight, SI.
    N : array_like, shape (n_x, n_u), optional
        Cross weight, SI.
    discrete : bool
        False: continuous design (:func:`lqr`), the seed's choice, applied through the
        engine's sample-and-hold.  True: design for the sampled plant at
        ``ctx.sample_time`` (:func:`dlqr`).
    force_limit : float, optional
        Saturation of each input, SI force (or torque with an actuator).

    Attributes
    ----------
    K : ndarray, shape (n_u, n_x)
        The gain after :meth:`design`.
    P : ndarray
        The Riccati solution.
    eigs : ndarray
        Closed-loop eigenvalues (continuous, or of the sampled loop when discrete).

    Notes
    -----
    Subclasses that obtain their gain differently override :meth:`compute_gain`;
    :meth:`design` and :meth:`law` then need no change.
    """

    kind = "lqr"
    symbolic = True

    def __init__(
        self,
        name: str = "LQ",
        Q: Any = None,
        R: Any = None,
        *,
        N: Any = None,
        discrete: bool = False,
        force_limit: float | None = None,
    ):
        super().__init__(name, force_limit)
        self.Q = Q
        self.R = R
        self.N = N
        self.discrete = bool(discrete)
        self.K: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.eigs: np.ndarray | None = None

    def compute_gain(self, A: np.ndarray, B: np.ndarray, ctx: DesignContext) -> np.ndarray:
        """Compute the gain from the linearisation; sets :attr:`P` and :attr:`eigs`."""
        if self.Q is None or self.R is None:
            key = "Q" if self.Q is None else "R"
            raise InputError("LQR needs both Q and R", key=f"controller.{self.name}.{key}")
        try:
            if self.discrete:
                K, P, eigs, _, _ = dlqr(A, B, self.Q, self.R, ctx.sample_time, N=self.N)
            else:
                K, P, eigs = lqr(A, B, self.Q, self.R, N=self.N)
        except InputError as exc:
            raise InputError(exc.reason, exc.file,
                             f"controller.{self.name}.{exc.key}" if exc.key else None) from None
        self.P, self.eigs = P, eigs
        return K

    def design(self, ctx: DesignContext) -> None:
        """Design the gain on ``ctx.linear.A``, ``ctx.linear.B``."""
        A, B = _as_matrices(ctx.linear.A, ctx.linear.B)
        self.n_input = B.shape[1]
        K = np.atleast_2d(np.asarray(self.compute_gain(A, B, ctx), dtype=float))
        if K.shape != (B.shape[1], A.shape[0]):
            raise InputError(f"expected a {B.shape[1]}x{A.shape[0]} gain, got shape {K.shape}",
                             key=f"controller.{self.name}.gain")
        self.K = K

    def law(self, x: Any, w: Any, z: Any, t: Any) -> tuple[Any, Any]:
        """``u = sat(-K x)``; no controller state.  Accepts numpy or CasADi values."""
        if self.K is None:
            raise ComputationError(f"controller {self.name!r} used before design()")
        return self.saturate(linear_feedback(self.K, x)), z
