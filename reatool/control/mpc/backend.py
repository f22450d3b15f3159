"""Stepping logic shared by the MPC back ends: references, fallback, statistics."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from reatool.control.mpc.problem import MPCProblem
from reatool.errors import ComputationError, InputError

__all__ = ["MPCSolution", "MPCBackend", "evaluate"]

_REL = 1e-6  # "beyond a hard limit" means by more than this, relative


@dataclass
class MPCSolution:
    """One MPC solve.

    Attributes
    ----------
    u0 : numpy.ndarray, shape (m,)
        The move to apply (the fallback action when ``fallback`` is True).
    U : numpy.ndarray, shape (N, m)
        Predicted inputs (zeros after a fallback).
    X : numpy.ndarray, shape (N+1, n)
        Predicted states.
    slack : numpy.ndarray, shape (N, n_s)
        Stroke slack [m] beyond the limit, per sample k = 1..N.
    status : str
        The back end's status ("solved", "max_iter_reached", "error: …").
    fallback : bool
        True when the move is the fallback action.
    solve_ms : float
        Wall time of the whole step (updates, solve(s), extraction) [ms].
    iterations : int
        Solver iterations (summed over re-linearisations).
    violations : dict
        Counts on the predicted trajectory, true (bilinear) products:
        "stroke", "power", "generation", "storage"; and "linearised_power",
        "linearised_generation" on the frozen-velocity products the QP imposed.
    energy : numpy.ndarray or None
        Predicted stored energy E[0..N] [J] (true products) when a store is modelled.
    """

    u0: np.ndarray
    U: np.ndarray
    X: np.ndarray
    slack: np.ndarray
    status: str
    fallback: bool
    solve_ms: float
    iterations: int = 0
    violations: dict = field(default_factory=dict)
    energy: np.ndarray | None = None


class MPCBackend:
    """Common stepping logic: linearisation references, re-linearisation, fallback, stats.

    Subclasses implement :meth:`_solve_qp` (``x0, W, lo, hi, c, E0 -> (ok, status, U,
    slack, iterations)`` in SI).

    Parameters
    ----------
    problem : MPCProblem
    fallback : {"lqr", "passive"}
        Safe action on infeasibility or solver failure: the discrete LQR move clipped to
        the exact first-move bounds, or zero.
    sl_iterations : int
        Successive linearisations per step for the bilinear constraints (>= 1).
    """

    name = "base"

    def __init__(self, problem: MPCProblem, *, fallback: str = "lqr", sl_iterations: int = 1):
        if fallback not in ("lqr", "passive"):
            raise InputError(f"fallback must be 'lqr' or 'passive', got {fallback!r}",
                             key="fallback")
        if int(sl_iterations) < 1:
            raise InputError("sl_iterations must be >= 1", key="sl_iterations")
        self.problem = problem
        self.fallback_mode = fallback
        self.sl_iterations = int(sl_iterations)
        self._U_prev: np.ndarray | None = None
        self.stats: dict = {"solve_ms": [], "fallbacks": 0, "iterations": [], "reasons": []}

    def reset(self) -> None:
        """Forget the previous solution (warm start and linearisation reference)."""
        self._U_prev = None
        self.stats = {"solve_ms": [], "fallbacks": 0, "iterations": [], "reasons": []}

    def _reference_inputs(self, x0) -> np.ndarray:
        pb = self.problem
        if self._U_prev is None:  # the discrete LQR's closed-loop moves from x0
            U = np.empty((pb.N, pb.n_u))
            x = np.asarray(x0, float)
            Acl = pb.Ad - pb.Bd @ pb.K_lqr
            for k in range(pb.N):
                U[k] = -pb.K_lqr @ x
                x = Acl @ x
            return U
        U = np.empty_like(self._U_prev)
        U[:-1] = self._U_prev[1:]
        U[-1] = self._U_prev[-1]
        return U

    def _solve_qp(self, x0, W, lo, hi, c, E0):  # pragma: no cover - abstract
        raise NotImplementedError

    def solve(self, x0, w=None, energy: float | None = None, w_now=None) -> MPCSolution:
        """One MPC step from the measured state.

        Parameters
        ----------
        x0 : array_like, shape (n,)
            Current state (SI).
        w : array_like, optional
            Disturbance: None (no preview), a vector held over the horizon, or an (N, p)
            preview.
        energy : float, optional
            Current stored energy [J] (required with a store; default half the capacity).
        w_now : array_like, optional
            The disturbance measured now: without a preview, it is held over the first
            hold for the exact energy check of the first move (the prediction itself
            keeps w = 0).

        Returns
        -------
        MPCSolution
            Never raises on a solver failure: the fallback move is returned instead.
        """
        t0 = time.perf_counter()
        pb = self.problem
        x0 = np.asarray(x0, dtype=float).ravel()
        E0 = None
        if pb.capacity is not None:
            E0 = 0.5 * pb.capacity if energy is None else float(energy)
        lo0, hi0 = pb.first_move_bounds(x0) if np.all(np.isfinite(x0)) else (
            np.zeros(pb.n_u), np.zeros(pb.n_u))
        status, ok, iters = "unsolved", False, 0
        U = slack = None
        V = c = W = None
        exact = getattr(self, "exact_bilinear", False)
        try:
            W = pb.preview(w)
            if not np.all(np.isfinite(x0)):
                raise ComputationError("non-finite state")
            U_ref = self._reference_inputs(x0)
            for _ in range(self.sl_iterations if pb.bilinear and not exact else 1):
                if pb.bilinear:
                    V, c = pb.reference(x0, U_ref, W)
                lo, hi = pb.input_bounds(None if exact else V)
                ok, status, U_new, slack, it = self._solve_qp(x0, W, lo, hi, c, E0)
                iters += it
                if not ok:
                    break
                U = U_new
                U_ref = U
        except Exception as exc:  # a solver failure must never crash the run
            ok, status = False, f"error: {type(exc).__name__}: {exc}"
        N, m = pb.N, pb.n_u
        if ok:
            U = np.clip(U, lo, hi)  # solver tolerance: the hard bounds hold exactly
            u0 = np.clip(U[0], lo0, hi0)
            if pb.capacity is not None:  # the first hold's energy exactly, not linearised
                u0 = pb.store_safe(x0, u0, E0, self._w_first(W, w, w_now))
            U[0] = u0
            self._U_prev = U
            X, counts, E = evaluate(pb, x0, U, W, E0, None if exact else V,
                                       None if exact else c)
        else:
            u0 = pb.safe_action(x0, lo0, hi0, self.fallback_mode, E0,
                                self._w_first(W, w, w_now))
            self._U_prev = None
            U = np.zeros((N, m))
            U[0] = u0
            slack = np.zeros((N, pb.n_s))
            X = np.full((N + 1, pb.n_x), np.nan)
            counts, E = {}, None
            self.stats["fallbacks"] += 1
            self.stats["reasons"].append(status)
        ms = 1e3 * (time.perf_counter() - t0)
        self.stats["solve_ms"].append(ms)
        self.stats["iterations"].append(iters)
        return MPCSolution(u0=u0, U=U, X=X, slack=slack, status=status, fallback=not ok,
                           solve_ms=ms, iterations=iters, violations=counts, energy=E)

    def _w_first(self, W, w, w_now):
        """The disturbance over the first hold: the preview's, else the measured one."""
        pb = self.problem
        if not pb.n_w:
            return None
        if w is not None and isinstance(W, np.ndarray):
            return W[0]
        if w_now is not None:
            a = np.asarray(w_now, float).ravel()
            return a if a.size == pb.n_w and np.all(np.isfinite(a)) else None
        return None

    def report(self) -> dict:
        """{"median_ms", "max_ms", "fallbacks"} over the steps so far.

        Returns
        -------
        dict
            The median and largest solve time [ms] and the number of fallback moves.
        """
        t = np.asarray(self.stats["solve_ms"])
        return {
            "median_ms": float(np.median(t)) if t.size else 0.0,
            "max_ms": float(np.max(t)) if t.size else 0.0,
            "fallbacks": int(self.stats["fallbacks"]),
        }


def evaluate(pb: MPCProblem, x0, U, W, E0=None, V_ref=None, c_ref=None):
    """Predicted trajectory and its violations with the true bilinear products.

    Parameters
    ----------
    pb : MPCProblem
        The problem.
    x0 : array-like, (n,)
        The measured state.
    U : array-like, (N, n_u) or (N n_u,)
        The moves over the horizon.
    W : array-like, (N, n_w)
        The disturbance over the horizon (its preview).
    E0 : float, optional
        The stored energy now [J] (store rows counted only with it).
    V_ref : ndarray, (N+1, n_u), optional
        The frozen reference velocities (counts of the linearised power and generation rows).
    c_ref : ndarray, (N, n_u), optional
        The reference's work per unit move and hold (count of the linearised store rows).

    Returns
    -------
    X : numpy.ndarray (N+1, n)
    counts : dict
        "stroke", "power", "generation", "storage" (true products on the prediction)
        and, when the frozen references are given, "linearised_power",
        "linearised_generation", "linearised_storage".
    energy : numpy.ndarray or None
    """
    U = np.asarray(U, float).reshape(pb.N, pb.n_u)
    X = pb.predict(x0, U, W)
    out = {"stroke": 0, "power": 0, "generation": 0, "storage": 0}
    energy = None
    if pb.n_s:
        s = X[1:] @ pb.Cs.T
        out["stroke"] = int(np.sum(np.abs(s) > pb.s_max * (1 + _REL)))
    if pb.Cv is not None:
        V = X @ pb.Cv.T
        gtol = _REL * (pb.p_max if pb.p_max is not None
                       else np.maximum(pb.su * np.abs(V).max(axis=0), 1e-300))
        for key, Vv in (("", V), ("linearised_", V_ref)):
            if Vv is None:
                continue
            prods = np.stack([U * Vv[:-1], U * Vv[1:]])
            if pb.p_max is not None:
                out[key + "power"] = int(np.sum(
                    np.any(np.abs(prods) > pb.p_max * (1 + _REL), axis=0)))
            if pb.generation_only:
                out[key + "generation"] = int(np.sum(np.any(prods > gtol, axis=0)))
        if pb.capacity is not None and E0 is not None:
            # true work per hold: u_k * Cv * integral of x over the hold (new prediction)
            Wf = np.ravel(W) if pb.n_w else np.zeros(0)
            c = pb.Qx @ x0 + pb.Qu @ np.ravel(U)
            if pb.n_w:
                c = c + pb.Qw @ Wf
            c = c.reshape(pb.N, pb.n_u)
            energy = E0 - np.concatenate([[0.0], np.cumsum(np.sum(U * c, axis=1))])
            emin, emax = pb.energy_bounds(E0)
            tol = _REL * pb.capacity
            out["storage"] = int(np.sum((energy[1:] < emin - tol) | (energy[1:] > emax + tol)))
            if c_ref is not None:
                e_lin = E0 - np.cumsum(np.sum(U * c_ref, axis=1))
                out["linearised_storage"] = int(np.sum((e_lin < emin - tol)
                                                       | (e_lin > emax + tol)))
    return X, out, energy
