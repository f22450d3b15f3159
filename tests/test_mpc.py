"""MPC against independent computations.

The structures are built by hand here (the dissertation's SDOF+TMD, and the seed's 8-story
fixed-base building with a top TMD, Table 4.2), discretised with scipy's
``cont2discrete``; the discrete LQR comes from ``scipy.linalg.solve_discrete_are``; the
constrained reference solutions are cvxpy problems written here (states as variables,
solved by Clarabel), independent of reatool's formulation.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad_vec
from scipy.signal import cont2discrete

from reatool.control.base import DesignContext
from reatool.control.mpc import MPCController, MPCProblem, discretize, make_backend
from reatool.control.mpc.cvxpy_backend import CvxpyMPC
from reatool.control.mpc.nlp import IpoptMPC, nmpc_ipopt
from reatool.control.mpc.osqp_backend import OSQPMPC
from reatool.errors import InputError

KIP, INCH = 4448.2216152605, 0.0254
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- models
def chain(ms, cs, ks, md, cd, kd):
    """Shear building + top TMD in interstory coordinates; force between TMD and top floor.

    Returns A, B, H (one force per floor, then ground acceleration), Cs (stroke row),
    Cv (stroke velocity row).
    """
    ms, cs, ks = (np.atleast_1d(np.asarray(a, float)) for a in (ms, cs, ks))
    ns, nm = ms.size, ms.size + 1
    mass = np.r_[ms, md]
    K, C = np.zeros((nm, nm)), np.zeros((nm, nm))
    for M, vals, vd in ((K, ks, kd), (C, cs, cd)):
        for i in range(ns):
            M[i, i] += vals[i]
            if i:
                M[i - 1, i - 1] += vals[i]
                M[i, i - 1] -= vals[i]
                M[i - 1, i] -= vals[i]
        j, t = ns, ns - 1
        M[j, j] += vd
        M[t, t] += vd
        M[j, t] -= vd
        M[t, j] -= vd
    T = np.tril(np.ones((nm, nm)))  # absolute = T · interstory
    T[ns, :] = 1
    Mz, Kz, Cz = T.T @ np.diag(mass) @ T, T.T @ K @ T, T.T @ C @ T
    Mi = np.linalg.inv(Mz)
    A = np.block([[np.zeros((nm, nm)), np.eye(nm)], [-Mi @ Kz, -Mi @ Cz]])
    fu = np.zeros(nm)
    fu[ns], fu[ns - 1] = 1.0, -1.0
    B = np.r_[np.zeros(nm), Mi @ T.T @ fu].reshape(-1, 1)
    Hf = np.vstack([np.zeros((nm, ns)), Mi @ T.T @ np.eye(nm)[:, :ns]])
    Hg = np.r_[np.zeros(nm), -Mi @ T.T @ mass].reshape(-1, 1)
    Cs = np.eye(2 * nm)[[ns]]
    Cv = np.eye(2 * nm)[[nm + ns]]
    return A, B, np.hstack([Hf, Hg]), Cs, Cv


def sdof():
    mu = KIP / INCH  # kip·s²/in in kg
    return chain([104 * mu], [2.08 * mu], [104 * mu], 2.08 * mu, 0.137 * mu, 1.73 * mu)


def eight_story():
    c = np.array([490, 467, 410, 386, 348, 298, 243, 196]) * 1e3
    k = np.array([3.40, 3.26, 2.85, 2.69, 2.43, 2.07, 1.69, 1.37]) * 1e8
    return chain([345.6e3] * 8, c, k, 172.8e3, 76.98e3, 843.97e3)


def zoh(A, B, H, Ts):
    """Independent ZOH discretisation (scipy)."""
    G = np.hstack([B, H])
    Ad, Gd, *_ = cont2discrete((A, G, np.eye(A.shape[0]), 0 * G), Ts, method="zoh")
    return Ad, Gd[:, : B.shape[1]], Gd[:, B.shape[1] :]


def dlqr(Ad, Bd, Q, R):
    P = sla.solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad), P


def sdof_weights():
    """The Ex. 5.1 Q = diag(2000, 1, 1, 1), R = 0.1 in kip/in, in SI."""
    sx = np.full(4, INCH)
    return np.diag(np.array([2000.0, 1, 1, 1]) / sx**2), np.array([[0.1 / KIP**2]])


def eight_weights():
    Q = np.zeros((18, 18))
    Q[:8, :8] = np.eye(8) / 0.01**2  # interstory drifts, per cm
    return Q, np.array([[1e-12]])  # per MN


def wind8(t):
    """Seed Ex. 4.3 wind: f_i = (i/8) p (3 sin t + 7 sin 2t + 5 sin 3t + 4 sin 4t)."""
    t = np.atleast_1d(t)
    f = 43.37e3 * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t) + 4 * np.sin(4 * t))
    return np.column_stack([f * (i + 1) / 8 for i in range(8)] + [0 * t])


def psd_sqrt(W):
    w, V = np.linalg.eigh(W)
    return V * np.sqrt(np.maximum(w, 0.0))


def reference_qp(Ad, Bd, Q, R, P, N, x0, umax=None, Cs=None, smax=None, Ed=None, W=None):
    """Hard-constrained finite-horizon problem, states as variables, Clarabel.

    Returns (status, first move).  Scaled by hand: u in units of umax (or 1 MN), the cost
    by x0'P x0.
    """
    n, m = Bd.shape
    us = umax if umax is not None else 1e6
    c = float(x0 @ P @ x0) or 1.0
    X = cp.Variable((N + 1, n))
    U = cp.Variable((N, m))
    dist = 0 if W is None else (W @ Ed.T)
    cons = [X[0] == x0, X[1:] == X[:-1] @ Ad.T + us * U @ Bd.T + dist]
    if umax is not None:
        cons.append(cp.abs(U) <= 1)
    if smax is not None:
        cons.append(cp.abs(X[1:] @ Cs.T) <= smax)
    cost = (cp.sum_squares(X[:-1] @ psd_sqrt(Q)) + us**2 * cp.sum_squares(U @ psd_sqrt(R))
            + cp.sum_squares(X[N] @ psd_sqrt(P))) / c
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL")
    return prob.status, (None if U.value is None else us * U.value[0])


def linear_plant(A, B, H, Cs, Cv):
    """A LinearPlant stand-in with the contract's names (one damper 'tmd' on the top)."""
    n = A.shape[0]
    nm = n // 2
    floors = [f"floor{i + 1}" for i in range(nm - 1)]
    C = np.vstack([np.eye(n)[: nm - 1], Cs, Cv])
    outs = [f"{f}.drift" for f in floors] + ["tmd.stroke", "tmd.stroke_velocity"]
    return SimpleNamespace(
        A=A, B=B, H=H, C=C, D=np.zeros((C.shape[0], 1)), Dw=np.zeros((C.shape[0], H.shape[1])),
        state_names=[f"{f}.z" for f in floors] + ["tmd.z"] + [f"{f}.v" for f in floors]
        + ["tmd.v"],
        input_names=["tmd.force"], output_names=outs,
        disturbance_names=[f"{f}.force" for f in floors] + ["ground.acc"])


def ctx_for(A, B, H, Cs, Cv, Ts, extra=None):
    return DesignContext(plant=None, linear=linear_plant(A, B, H, Cs, Cv), sample_time=Ts,
                         dt=Ts, extra=extra or {})


@pytest.fixture(scope="module")
def eight():
    A, B, H, Cs, Cv = eight_story()
    Ts = 0.1
    Ad, Bd, Ed = zoh(A, B, H, Ts)
    Q, R = eight_weights()
    return SimpleNamespace(A=A, B=B, H=H, Cs=Cs, Cv=Cv, Ts=Ts, Ad=Ad, Bd=Bd, Ed=Ed, Q=Q, R=R)


def closed_loop(Ad, Bd, Ed, law, steps, Ts, wind=None):
    """Exact discrete simulation (ZOH of u and of the wind at the samples)."""
    x = np.zeros(Ad.shape[0])
    X, U = [], []
    for k in range(steps):
        u = np.atleast_1d(law(x, k * Ts))
        X.append(x)
        U.append(u)
        w = np.zeros(Ed.shape[1]) if wind is None else wind(k * Ts)[0]
        x = Ad @ x + Bd @ u + Ed @ w
    return np.array(X), np.array(U)


# --------------------------------------------------------------------------- discretisation
def test_discretize_matches_scipy_and_quadrature():
    A, B, H, *_ = sdof()
    Ts = 0.1
    dm = discretize(A, B, H, Ts)
    Ad, Bd, Ed = zoh(A, B, H, Ts)
    np.testing.assert_allclose(dm.Ad, Ad, atol=1e-12)
    np.testing.assert_allclose(dm.Bd, Bd, rtol=1e-10, atol=1e-20)
    np.testing.assert_allclose(dm.Ed, Ed, rtol=1e-10, atol=1e-20)
    Aq, _ = quad_vec(lambda t: sla.expm(A * t), 0, Ts, epsabs=1e-14)
    Bq, _ = quad_vec(lambda t: zoh(A, B, H, t)[1] if t > 0 else 0 * B, 0, Ts, epsabs=1e-16)
    np.testing.assert_allclose(dm.Aq, Aq, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(dm.Bq, Bq, rtol=1e-7, atol=1e-16)


# --------------------------------------------------------------------------- LQR equivalence
@pytest.mark.parametrize("backend", ["osqp", "clarabel"])
@pytest.mark.parametrize("system", ["sdof", "eight"])
def test_unconstrained_first_move_equals_dlqr(backend, system, eight):
    if system == "sdof":
        A, B, H, Cs, Cv = sdof()
        Ts, N = 0.1, 15
        Ad, Bd, Ed = zoh(A, B, H, Ts)
        Q, R = sdof_weights()
        scale = np.r_[np.full(2, 0.02), np.full(2, 0.05)]
        limits = dict(force_limit=1e9, Cs=Cs, stroke_limit=100.0)
    else:
        Ad, Bd, Ed, Q, R, Cs = eight.Ad, eight.Bd, eight.Ed, eight.Q, eight.R, eight.Cs
        N = 30
        scale = np.r_[np.full(9, 0.01), np.full(9, 0.03)]
        limits = dict(force_limit=1e9, Cs=Cs, stroke_limit=100.0)
    K, _ = dlqr(Ad, Bd, Q, R)
    pb = MPCProblem(Ad, Bd, Q, R, N, Ed=Ed, **limits)
    solver = OSQPMPC(pb) if backend == "osqp" else CvxpyMPC(pb, solver="CLARABEL")
    rng = np.random.default_rng(1)
    for _ in range(3):
        x0 = rng.normal(size=Ad.shape[0]) * scale
        sol = solver.solve(x0)
        assert not sol.fallback and np.all(sol.slack == 0)
        u_lqr = -K @ x0
        np.testing.assert_allclose(sol.u0, u_lqr, rtol=1e-6, atol=1e-9 * abs(u_lqr[0]))


def test_terminal_cost_matters_for_short_horizons(eight):
    """Without the Riccati terminal cost a short horizon's move is not the LQR's."""
    K, _ = dlqr(eight.Ad, eight.Bd, eight.Q, eight.R)
    pb = MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, 3, terminal=None)
    x0 = np.r_[np.full(9, 0.01), np.zeros(9)]
    u = OSQPMPC(pb).solve(x0).u0
    assert abs(u[0] + K[0] @ x0) > 0.05 * abs(K[0] @ x0)


# --------------------------------------------------------------------------- constraints
def test_hard_force_limit_met_at_every_sample(eight):
    umax = 5e5
    pb = MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, 30, Ed=eight.Ed, force_limit=umax,
                    Cs=eight.Cs, stroke_limit=0.6)
    solver = OSQPMPC(pb)
    X, U = closed_loop(eight.Ad, eight.Bd, eight.Ed, lambda x, t: solver.solve(x).u0, 150,
                       eight.Ts, wind8)
    assert np.max(np.abs(U)) <= umax  # exactly: the move is clipped to the hard bounds
    assert np.sum(np.abs(U) >= umax * (1 - 1e-9)) > 10  # and the limit was active
    K, _ = dlqr(eight.Ad, eight.Bd, eight.Q, eight.R)
    assert np.max(np.abs(X @ K.T)) > 1.5 * umax  # the LQR would have exceeded it
    assert solver.stats["fallbacks"] == 0


def test_first_move_matches_clarabel_with_active_constraints(eight):
    """OSQP (condensed, soft stroke) against an independent hard-constrained Clarabel
    solve at closed-loop states where the constraints are active: 1e-4 of u_max."""
    umax, smax, N = 5e5, 0.6, 30
    _, P = dlqr(eight.Ad, eight.Bd, eight.Q, eight.R)
    pb = MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, N, Ed=eight.Ed, force_limit=umax,
                    Cs=eight.Cs, stroke_limit=smax)
    solver = OSQPMPC(pb)
    mine = CvxpyMPC(pb, solver="CLARABEL")
    states, moves = [], []

    def law(x, t):
        sol = solver.solve(x)
        states.append(x)
        moves.append(sol.u0)
        return sol.u0

    closed_loop(eight.Ad, eight.Bd, eight.Ed, law, 90, eight.Ts, wind8)
    checked = 0
    for k in range(50, 90, 4):
        x0 = states[k]
        status, u_ref = reference_qp(eight.Ad, eight.Bd, eight.Q, eight.R, P, N, x0, umax,
                                     eight.Cs, smax)
        if status != "optimal":
            continue
        checked += 1
        assert abs(moves[k][0] - u_ref[0]) <= 1e-4 * umax
        assert abs(mine.solve(x0).u0[0] - u_ref[0]) <= 1e-4 * umax
    assert checked >= 5
    assert np.sum(np.abs(np.array(moves)[50:90]) >= umax * (1 - 1e-9)) > 0


def test_soft_stroke_keeps_the_problem_feasible():
    """A stroke beyond its limit that no admissible force can bring back in one sample:
    the hard problem is infeasible (Clarabel says so), the soft one is solved, the slack
    and the predicted violation are reported."""
    A, B, H, Cs, Cv = sdof()
    Ts, N = 0.1, 10
    Ad, Bd, Ed = zoh(A, B, H, Ts)
    Q, R = sdof_weights()
    _, P = dlqr(Ad, Bd, Q, R)
    umax, smax = 1e3, 0.1
    x0 = np.array([0.0, 0.12, 0.0, 0.5])  # stroke 12 cm moving outward at 0.5 m/s
    status, _ = reference_qp(Ad, Bd, Q, R, P, N, x0, umax, Cs, smax)
    assert status == "infeasible"
    pb = MPCProblem(Ad, Bd, Q, R, N, force_limit=umax, Cs=Cs, stroke_limit=smax)
    for solver in (OSQPMPC(pb), CvxpyMPC(pb, solver="CLARABEL")):
        sol = solver.solve(x0)
        assert not sol.fallback, sol.status
        s = sol.X[1:] @ Cs.T
        assert sol.violations["stroke"] == int(np.sum(np.abs(s) > smax * (1 + 1e-6))) > 0
        # slack = what lies beyond the limit (to the solver's tolerance)
        np.testing.assert_allclose(sol.slack[:, 0], np.maximum(np.abs(s[:, 0]) - smax, 0),
                                   atol=1e-4 * smax)
        assert np.all(np.abs(sol.U) <= umax)


def test_power_and_generation_only_on_the_linearised_trajectory():
    """At the first solve the reference is the discrete LQR rollout: the moves meet the
    frozen-velocity products exactly; the true products are counted as reported."""
    A, B, H, Cs, Cv = sdof()
    Ts, N = 0.1, 20
    Ad, Bd, Ed = zoh(A, B, H, Ts)
    Q, R = sdof_weights()
    K, _ = dlqr(Ad, Bd, Q, R)
    Pmax, umax = 2e3, 3e4
    x0 = np.array([0.02, -0.05, 0.05, 0.3])
    pb = MPCProblem(Ad, Bd, Q, R, N, force_limit=umax, Cv=Cv, power_limit=Pmax,
                    generation_only=True)
    sol = OSQPMPC(pb).solve(x0)
    assert not sol.fallback
    # the reference, recomputed here: LQR rollout
    x, Xr = x0.copy(), [x0.copy()]
    for _ in range(N):
        x = (Ad - Bd @ K) @ x
        Xr.append(x)
    v_ref = (np.array(Xr) @ Cv.T)[:, 0]
    u = sol.U[:, 0]
    tol = 1e-5 * Pmax
    for v in (v_ref[:-1], v_ref[1:]):
        assert np.all(np.abs(u * v) <= Pmax + tol)
        assert np.all(u * v <= tol)
    # the first move at the sample instant: exact
    v0 = Cv[0] @ x0
    assert abs(sol.u0[0] * v0) <= Pmax and sol.u0[0] * v0 <= 0
    # true products on the new prediction, counted here
    Xp = [x0]
    for k in range(N):
        Xp.append(Ad @ Xp[-1] + Bd[:, 0] * u[k])
    v = (np.array(Xp) @ Cv.T)[:, 0]
    pw = np.stack([u * v[:-1], u * v[1:]])
    n_pow = int(np.sum(np.any(np.abs(pw) > Pmax * (1 + 1e-6), axis=0)))
    n_gen = int(np.sum(np.any(pw > 1e-6 * Pmax, axis=0)))
    assert sol.violations["power"] == n_pow
    assert sol.violations["generation"] == n_gen
    assert sol.violations["linearised_power"] == 0
    assert sol.violations["linearised_generation"] == 0


def test_power_and_generation_met_at_every_sample_closed_loop(eight):
    pb = MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, 20, Ed=eight.Ed, force_limit=5e5,
                    Cs=eight.Cs, stroke_limit=0.6, Cv=eight.Cv, power_limit=1e5,
                    generation_only=True)
    solver = OSQPMPC(pb)
    X, U = closed_loop(eight.Ad, eight.Bd, eight.Ed, lambda x, t: solver.solve(x).u0, 80,
                       eight.Ts, wind8)
    p = U[:, 0] * (X @ eight.Cv.T)[:, 0]
    assert np.all(np.abs(p) <= 1e5) and np.all(p <= 0)
    assert np.min(p) < -0.5e5  # the power limit was reached
    assert solver.stats["fallbacks"] == 0


def test_ipopt_exact_bilinear_and_convex_agreement():
    """IPOPT on the same problem: equal to OSQP without bilinear constraints; with a
    power limit, the true products on its own prediction meet the limit."""
    A, B, H, Cs, Cv = sdof()
    Ts, N = 0.1, 15
    Ad, Bd, Ed = zoh(A, B, H, Ts)
    Q, R = sdof_weights()
    umax = 3e4
    x0 = np.array([0.03, -0.05, 0.05, 0.3])
    pb = MPCProblem(Ad, Bd, Q, R, N, force_limit=umax, Cs=Cs, stroke_limit=0.12)
    u_qp = OSQPMPC(pb).solve(x0).u0
    sol = nmpc_ipopt(pb, x0)
    assert not sol.fallback, sol.status
    assert abs(sol.u0[0] - u_qp[0]) <= 1e-4 * umax
    Pmax = 2e3
    pb2 = MPCProblem(Ad, Bd, Q, R, N, force_limit=umax, Cv=Cv, power_limit=Pmax)
    sol2 = IpoptMPC(pb2).solve(x0)
    assert not sol2.fallback, sol2.status
    Xp = [x0]
    for k in range(N):
        Xp.append(Ad @ Xp[-1] + Bd[:, 0] * sol2.U[k, 0])
    v = (np.array(Xp) @ Cv.T)[:, 0]
    u = sol2.U[:, 0]
    assert np.all(np.abs(u * v[:-1]) <= Pmax * (1 + 1e-5))
    assert np.all(np.abs(u * v[1:]) <= Pmax * (1 + 1e-5))
    assert sol2.violations["power"] == 0


def test_energy_store_stays_within_capacity():
    """The store's energy, computed here from the exact work u·Δstroke of each hold under
    wind, stays in [0, capacity] while both bounds are reached."""
    A, B, H, Cs, Cv = sdof()
    Ts, N = 0.1, 20
    Q, R = sdof_weights()
    cap, e0 = 400.0, 50.0
    ctl = MPCController(name="MPC", horizon=N, Q=Q, R=R, force_limit=2e4,
                        storage={"capacity": cap, "initial": e0})
    ctl.design(ctx_for(A, B, H, Cs, Cv, Ts))
    Ad, Bd, Ed = zoh(A, B, H, Ts)

    def wind(t):
        f = 9.75 * KIP * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t)
                          + 4 * np.sin(4 * t))
        return np.array([f, 0.0])

    x = np.zeros(4)
    z = ctl.initial_state()
    E, Es, moves = e0, [], []
    for k in range(250):
        w = wind(k * Ts)
        u, z = ctl.law(x, w, z, k * Ts)
        x_next = Ad @ x + Bd @ u + Ed @ w
        E -= u[0] * (Cs[0] @ x_next - Cs[0] @ x)  # work of the actuator on the damper
        Es.append(E)
        moves.append(u[0])
        x = x_next
    Es = np.array(Es)
    assert np.min(Es) >= -1e-9 * cap and np.max(Es) <= cap * (1 + 1e-9)
    assert np.max(Es) > 0.99 * cap and np.min(Es[50:]) < 0.01 * cap  # both bounds reached
    assert np.max(np.abs(moves)) == pytest.approx(2e4)
    assert ctl.stats["violations"]["storage"] == 0
    # the controller's own bookkeeping agrees with the exact work
    assert abs(z[0] - Es[-2]) <= 1e-9 * cap


@pytest.mark.parametrize("E0", [0.0, 400.0])
def test_store_safe_move_at_an_empty_or_full_store(E0):
    """At a bound of the store, the cut move keeps the first hold's energy E0 - ∫u dv
    (computed here with the exact ZOH step) in [0, capacity]; a move that leaves from
    the start is cut to zero, one that goes back inside is kept.  (A move draining an
    empty store from the start was once kept whole: the quadratic's root at t = 0 was
    not counted, and a shipped study's store went to -2.2 kJ.)"""
    A, B, H, Cs, Cv = sdof()
    Ts, cap = 0.1, 400.0
    Q, R = sdof_weights()
    ctl = MPCController(name="MPC", horizon=5, Q=Q, R=R, force_limit=2e4,
                        storage={"capacity": cap, "initial": 50.0})
    ctl.design(ctx_for(A, B, H, Cs, Cv, Ts))
    pb = ctl.problem
    Ad, Bd, _ = zoh(A, B, H, Ts)

    def energy_after(x0, u):
        x1 = Ad @ x0 + Bd @ u
        return E0 - u[0] * (Cs[0] @ x1 - Cs[0] @ x0)

    out_at_once = kept = 0
    for x0 in (np.array([0.0, 0.0, 0.3, -0.4]), np.array([0.0, 0.0, -0.3, 0.4])):
        for f in (-2e4, -5e3, 5e3, 2e4):
            u = np.array([f])
            safe = pb.store_safe(x0, u, E0)
            assert -1e-9 * cap <= energy_after(x0, safe) <= cap * (1 + 1e-9), (x0, f)
            if not 0.0 <= energy_after(x0, 1e-3 * u) <= cap:   # leaves from the start
                out_at_once += 1
                np.testing.assert_array_equal(safe, np.zeros(1))
            elif 0.0 <= energy_after(x0, u) <= cap:
                kept += 1
                np.testing.assert_array_equal(safe, u)
    assert out_at_once and kept                # both kinds of move are checked


# --------------------------------------------------------------------------- disturbances
def test_preview_first_move_matches_independent_solve(eight):
    umax, N = 5e5, 30
    _, P = dlqr(eight.Ad, eight.Bd, eight.Q, eight.R)
    pb = MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, N, Ed=eight.Ed, force_limit=umax)
    x0 = np.r_[np.full(9, 0.004), np.zeros(9)]
    W = wind8(3.0 + eight.Ts * np.arange(N))
    sol = OSQPMPC(pb).solve(x0, W)
    status, u_ref = reference_qp(eight.Ad, eight.Bd, eight.Q, eight.R, P, N, x0, umax,
                                 Ed=eight.Ed, W=W)
    assert status == "optimal"
    assert abs(sol.u0[0] - u_ref[0]) <= 1e-4 * umax
    _, u_blind = reference_qp(eight.Ad, eight.Bd, eight.Q, eight.R, P, N, x0, umax)
    assert abs(u_blind[0] - u_ref[0]) > 1e-2 * umax  # the preview changes the move


def test_controller_preview_source_and_times(eight):
    seen = []

    def source(t):
        seen.append(np.array(t))
        return wind8(t)

    ctl = MPCController(name="P", horizon=10, Q=eight.Q, R=eight.R, force_limit=5e5,
                        preview=True, preview_source=source)
    ctl.design(ctx_for(eight.A, eight.B, eight.H, eight.Cs, eight.Cv, eight.Ts))
    ctl.law(np.zeros(18), wind8(2.0)[0], ctl.initial_state(), 2.0)
    np.testing.assert_allclose(seen[0], 2.0 + 0.1 * np.arange(10))
    with pytest.raises(InputError, match="preview"):
        MPCController(name="P", horizon=10, Q=eight.Q, R=eight.R, preview=True).design(
            ctx_for(eight.A, eight.B, eight.H, eight.Cs, eight.Cv, eight.Ts))


# --------------------------------------------------------------------------- controller
def test_controller_closed_loop_sdof_hard_limits_and_report():
    A, B, H, Cs, Cv = sdof()
    Ts = 0.1
    Q, R = sdof_weights()
    umax = 37.0 * KIP
    ctl = MPCController(name="MPC", horizon=20, Q=Q, R=R, force_limit=umax, stroke_limit=0.5,
                        power_limit=5e4)
    ctl.design(ctx_for(A, B, H, Cs, Cv, Ts))
    assert ctl.kind == "mpc" and ctl.symbolic is False
    Ad, Bd, Ed = zoh(A, B, H, Ts)

    def wind(t):  # the Ex. 4.1 SDOF wind, p = 9.75 kip, ω = 1 rad/s
        f = 9.75 * KIP * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t)
                          + 4 * np.sin(4 * t))
        return np.array([[f, 0.0]])

    z = ctl.initial_state()

    def law(x, t):
        nonlocal z
        u, z = ctl.law(x, wind(t)[0], z, t)
        return u

    X, U = closed_loop(Ad, Bd, Ed, law, 200, Ts, wind)
    assert np.max(np.abs(U)) <= umax
    assert np.max(np.abs(U[:, 0] * X[:, 3])) <= 5e4
    rep = ctl.solver_report()
    assert set(rep) == {"median_ms", "max_ms", "fallbacks"} and rep["fallbacks"] == 0
    assert len(ctl.stats["solve_ms"]) == 200
    assert ctl.stats["violations"]["force"] == 0
    n_stroke = int(np.sum(np.abs(X[:, 1]) > 0.5 * (1 + 1e-6)))
    assert ctl.stats["violations"]["stroke"] == n_stroke


# --------------------------------------------------------------------------- failures
def test_forced_solver_failure_falls_back_and_is_counted(eight):
    umax = 5e5
    K, _ = dlqr(eight.Ad, eight.Bd, eight.Q, eight.R)
    pb = MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, 20, Ed=eight.Ed, force_limit=umax,
                    Cs=eight.Cs, stroke_limit=0.6)
    solver = OSQPMPC(pb, settings={"max_iter": 1, "check_termination": 1})
    flags = []

    def law(x, t):
        sol = solver.solve(x)
        flags.append(sol.fallback)
        return sol.u0

    X, U = closed_loop(eight.Ad, eight.Bd, eight.Ed, law, 40, eight.Ts, wind8)
    flags = np.array(flags)
    assert solver.stats["fallbacks"] == flags.sum() >= 35  # (x = 0 is solved in 1 iteration)
    assert len(solver.stats["reasons"]) == flags.sum()
    np.testing.assert_allclose(U[flags, 0], np.clip(-(X[flags] @ K.T)[:, 0], -umax, umax),
                               rtol=1e-9, atol=1e-6)
    assert np.max(np.abs(U)) == pytest.approx(umax)  # saturated LQR, not a crash
    passive = make_backend(pb, "osqp", solver_options={"max_iter": 1, "check_termination": 1},
                           fallback="passive")
    assert np.all(passive.solve(X[-1]).u0 == 0) and passive.stats["fallbacks"] == 1
    sol = OSQPMPC(pb).solve(np.full(18, np.nan))  # garbage in: passive move, reported
    assert sol.fallback and np.all(sol.u0 == 0) and "non-finite" in sol.status


def test_controller_reports_fallbacks_without_crashing(eight):
    ctl = MPCController(name="M", horizon=10, Q=eight.Q, R=eight.R, force_limit=5e5,
                        stroke_limit=0.6, solver_options={"max_iter": 1,
                                                          "check_termination": 1})
    ctl.design(ctx_for(eight.A, eight.B, eight.H, eight.Cs, eight.Cv, eight.Ts))
    x = np.r_[np.full(9, 0.01), np.zeros(9)]
    for _ in range(3):
        u, _ = ctl.law(x, np.zeros(9), ctl.initial_state(), 0.0)
        assert np.all(np.isfinite(u)) and abs(u[0]) <= 5e5
    assert ctl.solver_report()["fallbacks"] == 3
    assert ctl.stats["reasons"][0] == "maximum iterations reached"


# --------------------------------------------------------------------------- bad input
def test_bad_input_is_reported_with_its_key(eight):
    with pytest.raises(InputError, match="horizon"):
        MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, 0)
    with pytest.raises(InputError, match="Q"):
        MPCProblem(eight.Ad, eight.Bd, np.eye(3), eight.R, 5)
    with pytest.raises(InputError, match="power_limit"):
        MPCProblem(eight.Ad, eight.Bd, eight.Q, eight.R, 5, power_limit=1e5)
    with pytest.raises(InputError, match="controller.M.backend"):
        MPCController(name="M", Q=eight.Q, R=eight.R, backend="gurobi")
    lp = linear_plant(eight.A, eight.B, eight.H, eight.Cs, eight.Cv)
    lp.output_names = [nm.replace("stroke", "travel") for nm in lp.output_names]
    ctx = DesignContext(plant=None, linear=lp, sample_time=0.1, dt=0.1)
    with pytest.raises(InputError, match="tmd.stroke"):
        MPCController(name="M", Q=eight.Q, R=eight.R).design(ctx)


# --------------------------------------------------------------------------- with the engine
def test_study_keys_are_converted_to_si():
    from reatool.control.registry import make_controller
    from reatool.dynamics import build_plant
    from reatool.model import load_model

    plant = build_plant(load_model(ROOT / "models" / "sdof_tmd.toml"))  # kip, in
    c = make_controller({"name": "MPC", "kind": "mpc", "horizon": 25,
                         "Q": {"floor1.z": 2000, "tmd.z": 1, "floor1.v": 1, "tmd.v": 1},
                         "R": 0.1, "force_limit": 37,
                         "stroke_limit": 20, "power_limit": "10 kW",
                         "storage": {"capacity": "2 kJ"}, "generation_only": True}, plant)
    assert isinstance(c, MPCController) and c.horizon == 25
    assert c.force_limit == pytest.approx(37 * KIP)
    assert c.stroke_limit == pytest.approx(20 * INCH)
    assert c.power_limit == pytest.approx(1e4)
    assert c.storage == pytest.approx({"capacity": 2e3, "initial": 1e3})
    np.testing.assert_allclose(np.diag(c.Q)[:4], np.array([2000, 1, 1, 1]) / INCH**2)
    assert c.R[0, 0] == pytest.approx(0.1 / KIP**2)
    with pytest.raises(InputError, match="controller.MPC.horizon"):
        make_controller({"name": "MPC", "kind": "mpc", "horizon": 0, "Q": 1, "R": 1}, plant)


def test_engine_run_with_an_actuator_plant():
    """The REA plant (torque input): the power's conjugate velocity is n·stroke velocity
    with n = 2π·efficiency/pitch; a run through the engine meets the torque limit."""
    from reatool.dynamics import build_plant
    from reatool.excitation import Wind
    from reatool.model import load_model
    from reatool.simulation import simulate
    from reatool.simulation.options import RunOptions

    plant = build_plant(load_model(ROOT / "models" / "sdof_tmd_rea.toml"))
    n = 2 * np.pi * 1.0 / 3.3e-3
    # the states the controller measures (a plant may carry more, e.g. Bouc-Wen)
    names = list(getattr(plant, "measured_state_names", plant.state_names))
    q = {"floor1.z": 2000.0, "tmd.z": 1.0, "floor1.v": 1.0, "tmd.v": 1.0}
    Q = np.diag([q.get(nm, 0.0) / INCH**2 for nm in names])
    tmax = 10.0  # N·m (37 kip / n would be 86 N·m)
    c = MPCController(name="MPC", horizon=20, Q=Q, R=0.1 * (n / KIP) ** 2, force_limit=tmax,
                      stroke_limit=0.5, power_limit=2e3)
    res = simulate(plant, c, [Wind(amplitude=9.75 * KIP, frequency=1.0)],
                   RunOptions(duration=20.0, dt=0.01, sample_time=0.1), nonlinear=False)
    sv = np.eye(len(names))[names.index("tmd.v")]
    np.testing.assert_allclose(c._Cv[0], n * sv, rtol=1e-9)
    torque = res.y[:, res.output_names.index("tmd.torque")]
    assert np.max(np.abs(torque)) <= tmax * (1 + 1e-12)
    assert np.max(np.abs(torque)) == pytest.approx(tmax)
    rep = c.solver_report()
    assert rep["fallbacks"] == 0 and len(c.stats["solve_ms"]) == 200
