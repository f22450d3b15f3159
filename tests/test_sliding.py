"""Sliding-mode surfaces and control law, against the seed's Ex. 6.1, independent
eigen/LQR computations and a simulation of the reaching phase."""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import linear_sum_assignment

from reatool.control.base import DesignContext
from reatool.control.sliding import (
    SlidingController,
    equivalent_control,
    regular_form,
    sliding_poles,
    surface_pole_placement,
    surface_quadratic,
)
from reatool.errors import InputError

MS, CS, KS, MD, CD, KD = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73  # kip, in, s
S_PP = np.array([8.4465, 3.0023, 252.6342, 5.4442])  # Ex. 6.1, poles {-1, -2, -3}
S_QM = np.array([-16.4580, 0.4905, 13.2634, 0.7506])  # Ex. 6.1, Q = diag(2000, 1, 1, 1)
PSI_PP = np.array([-247.1900, -0.4162, 3.5027, 2.9695])  # the seed's S A for S_PP
SB_INV_PP = 4.1568  # the seed's (S B)^-1 for S_PP
Q_EX = np.diag([2000.0, 1, 1, 1])


def sdof_tmd():
    """States [zs, zd, zs', zd'] (zd relative to the structure), kip-in-s.

    ms zs'' = -cs zs' - ks zs + cd zd' + kd zd - u + f;  md (zs'' + zd'') = -cd zd' - kd zd + u
    """
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-KS / MS, KD / MS, -CS / MS, CD / MS]
    A[3] = [KS / MS, -KD / MD - KD / MS, CS / MS, -CD / MD - CD / MS]
    B = np.array([[0.0], [0.0], [-1.0 / MS], [1.0 / MD + 1.0 / MS]])
    return A, B


def random_system(rng, n, m):
    while True:
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, m))
        ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
        if np.linalg.matrix_rank(ctrb) == n:
            return A, B


def ctx(A, B):
    return DesignContext(plant=SimpleNamespace(n_u=B.shape[1]),
                         linear=SimpleNamespace(A=A, B=B, H=None), sample_time=0.1, dt=0.01)


def same_direction(S, ref):
    """S (1 x n) and ref agree up to a nonzero factor: scale S to ref's largest entry."""
    S = np.ravel(S)
    i = int(np.argmax(np.abs(ref)))
    return S * (ref[i] / S[i])


def reduced_poles(A, B, S):
    """Eigenvalues of the sliding motion, computed without the regular form.

    On S x = 0 the equivalent control gives x' = (I - B (S B)^-1 S) A x, which keeps
    x in ker S; in an orthonormal basis N of ker S it is xi' = N' (...) A N xi.
    """
    N = sla.null_space(S)
    Aeq = (np.eye(A.shape[0]) - B @ np.linalg.solve(S @ B, S)) @ A
    return np.linalg.eigvals(N.T @ Aeq @ N)


def assert_same_poles(a, b, rtol=1e-7):
    """Equal as sets: each requested pole matched to its nearest computed one."""
    a, b = np.asarray(a, complex).ravel(), np.asarray(b, complex).ravel()
    assert a.size == b.size
    dist = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(dist)
    np.testing.assert_allclose(a[i], b[j], rtol=rtol, atol=rtol)


# ---------------------------------------------------------------- regular form


def _check_regular_form(B):
    n, m = B.shape
    T = regular_form(B)
    np.testing.assert_allclose(T @ T.T, np.eye(n), atol=1e-12)
    TB = T @ B
    np.testing.assert_allclose(TB[: n - m], 0.0, atol=1e-12 * np.abs(B).max())
    assert abs(np.linalg.det(TB[n - m:])) > 1e-9 * np.abs(B).max() ** m


def test_regular_form_sdof():
    _check_regular_form(sdof_tmd()[1])


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 8), m=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_regular_form_random(n, m, seed):
    m = min(m, n - 1)
    _check_regular_form(np.random.default_rng(seed).normal(size=(n, m)))


def test_regular_form_rejects_rank_deficient_b():
    with pytest.raises(InputError, match="full column rank"):
        regular_form(np.array([[1.0, 2.0], [2.0, 4.0], [0.0, 0.0]]))
    with pytest.raises(InputError, match="fewer inputs"):
        regular_form(np.eye(2))


# ---------------------------------------------------------------- the seed's anchors


def test_example_6_1_pole_placement():
    A, B = sdof_tmd()
    S = surface_pole_placement(A, B, [-1, -2, -3])
    np.testing.assert_allclose(same_direction(S, S_PP), S_PP, atol=1e-4)
    assert_same_poles(reduced_poles(A, B, S), [-1, -2, -3])
    # the seed's psi = S A and (S B)^-1 (their product is independent of the scale of S)
    np.testing.assert_allclose((S @ A).ravel() / (S @ B).item(), PSI_PP * SB_INV_PP,
                               rtol=2e-4, atol=1e-3)


def test_example_6_1_quadratic_minimisation():
    A, B = sdof_tmd()
    S = surface_quadratic(A, B, Q_EX)
    np.testing.assert_allclose(same_direction(S, S_QM), S_QM, atol=1e-4)
    # the dissertation's printed S A = [-12.5128 -0.4162 -0.1671 0.4576] has a typo in
    # the third entry, which is -16.71
    psi_seed = np.array([-12.5128, -0.4162, -16.71, 0.4576])
    Ss = same_direction(S, S_QM)
    np.testing.assert_allclose(Ss @ A, psi_seed, rtol=1e-3)


def test_quadratic_surface_is_the_cheap_control_limit():
    """As R -> 0, the LQR gain's direction tends to the optimal sliding surface."""
    A, B = sdof_tmd()
    S = surface_quadratic(A, B, Q_EX).ravel()
    P = sla.solve_continuous_are(A, B, Q_EX, np.array([[1e-10]]))
    K = (B.T @ P).ravel()
    np.testing.assert_allclose(K / np.linalg.norm(K) * np.sign(K[0] * S[0]),
                               S / np.linalg.norm(S), atol=1e-4)


def _sliding_cost(A, B, S, Q, y0):
    """integral x'Qx dt of the sliding motion that starts on S x = 0 with the component
    y0 (orthogonal to range B) given, as in the seed's z1(t0)."""
    x0 = y0 - B @ np.linalg.solve(S @ B, S @ y0)
    N = sla.null_space(S)
    Aeq = (np.eye(A.shape[0]) - B @ np.linalg.solve(S @ B, S)) @ A
    Ar = N.T @ Aeq @ N
    X = sla.solve_continuous_lyapunov(Ar.T, -(N.T @ Q @ N))
    xi0 = N.T @ x0
    return xi0 @ X @ xi0


@pytest.mark.parametrize("seed", range(4))
def test_quadratic_surface_is_optimal(seed):
    rng = np.random.default_rng(seed)
    n, m = 5, int(1 + seed % 2)
    A, B = random_system(rng, n, m)
    L = rng.normal(size=(n, n))
    Q = L @ L.T + 0.2 * np.eye(n)
    S = surface_quadratic(A, B, Q)
    assert np.all(reduced_poles(A, B, S).real < 0)
    Pperp = np.eye(n) - B @ np.linalg.pinv(B)
    for _ in range(3):
        y0 = Pperp @ rng.normal(size=n)
        J = _sliding_cost(A, B, S, Q, y0)
        for _ in range(5):
            dS = 1e-3 * np.abs(S).max() * rng.normal(size=S.shape)
            Sp = S + dS
            if np.max(reduced_poles(A, B, Sp).real) < 0:
                assert _sliding_cost(A, B, Sp, Q, y0) >= J * (1 - 1e-9)


# ---------------------------------------------------------------- pole placement


@pytest.mark.parametrize(
    "n, m, poles",
    [(4, 1, [-1, -2, -3]), (6, 2, [-1, -2, -1 + 2j, -1 - 2j]), (5, 3, [-0.5, -4]),
     (6, 3, [-1, -1, -2])],
)
def test_pole_placement_random(n, m, poles):
    rng = np.random.default_rng(n * 10 + m)
    A, B = random_system(rng, n, m)
    S = surface_pole_placement(A, B, poles)
    assert S.shape == (m, n)
    assert_same_poles(reduced_poles(A, B, S), poles, rtol=1e-6)
    assert_same_poles(sliding_poles(A, B, S), poles, rtol=1e-6)


def test_pole_placement_errors():
    A, B = sdof_tmd()
    with pytest.raises(InputError, match="expected 3 poles"):
        surface_pole_placement(A, B, [-1, -2])
    with pytest.raises(InputError, match="negative real"):
        surface_pole_placement(A, B, [-1, -2, 3])


def test_equivalent_control_keeps_sigma_constant():
    rng = np.random.default_rng(3)
    A, B = random_system(rng, 5, 2)
    S = surface_pole_placement(A, B, [-1, -2, -3])
    x = rng.normal(size=5)
    Hw = rng.normal(size=5)
    u = equivalent_control(A, B, S, x, Hw)
    np.testing.assert_allclose(S @ (A @ x + B @ u + Hw), 0.0, atol=1e-10)


# ---------------------------------------------------------------- control law


def seed_law(x, psi, sb_inv, S, g):
    """The seed's switched gains: k_j > psi_j where sigma x_j > 0, < psi_j where < 0;
    here k_j = g |psi_j| sgn(sigma x_j); u = (S B)^-1 u*, u* = -k x (eq. 6.61-6.74)."""
    sigma = S @ x
    k = g * np.abs(psi) * np.sign(sigma * x)
    return sb_inv * -(k @ x)


def test_law_matches_the_seeds_gains():
    A, B = sdof_tmd()
    c = SlidingController(name="SM", method="pole-placement", poles=[-1, -2, -3], gain_margin=1.3)
    c.design(ctx(A, B))
    assert c.kind == "sliding" and c.symbolic and c.n_input == 1
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.normal(size=4)
        u, _ = c.law(x, None, None, 0.0)
        assert u.shape == (1,)
        assert u[0] == pytest.approx(seed_law(x, PSI_PP, SB_INV_PP, S_PP, 1.3), rel=2e-3)


def test_law_casadi_matches_numpy():
    rng = np.random.default_rng(5)
    A, B = random_system(rng, 5, 2)
    for bl in (None, [0.05, 0.2]):
        c = SlidingController(name="SM", method="quadratic", Q=np.eye(5), boundary_layer=bl,
                              force_limit=3.0)
        c.design(ctx(A, B))
        for sym in (ca.SX, ca.MX):
            xs = sym.sym("x", 5)
            f = ca.Function("f", [xs], [c.law(xs, None, None, 0.0)[0],
                                         c.reaching_condition(xs)])
            for _ in range(5):
                x = rng.normal(size=5)
                u, rc = f(x)
                np.testing.assert_allclose(np.array(u).ravel(), c.law(x, None, None, 0.0)[0],
                                           rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(np.array(rc).ravel(), c.reaching_condition(x),
                                           rtol=1e-10, atol=1e-12)


def test_boundary_layer_and_saturation():
    A, B = sdof_tmd()
    phi = 0.5
    c = SlidingController(name="SM", poles=[-1, -2, -3], boundary_layer=phi, force_limit=15.0)
    c.design(ctx(A, B))
    S = c.S.ravel()
    psi = (c.S @ A).ravel()
    sbi = 1.0 / (c.S @ B).item()
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = 0.01 * rng.normal(size=4)
        sig = S @ x
        expected = sbi * -1.5 * np.clip(sig / phi, -1, 1) * (np.abs(psi) @ np.abs(x))
        expected = np.clip(expected, -15.0, 15.0)
        assert c.law(x, None, None, 0.0)[0][0] == pytest.approx(expected, rel=1e-12, abs=1e-14)
    big = np.array([5.0, 0.0, 0.0, 0.0])
    assert abs(c.law(big, None, None, 0.0)[0][0]) == pytest.approx(15.0)


def test_controller_errors():
    with pytest.raises(InputError, match=r"controller\.SM\.method"):
        SlidingController(name="SM", method="lyapunov")
    with pytest.raises(InputError, match=r"controller\.SM\.gain_margin"):
        SlidingController(name="SM", poles=[-1, -2, -3], gain_margin=1.0)
    A, B = sdof_tmd()
    with pytest.raises(InputError, match=r"controller\.SM\.poles"):
        SlidingController(name="SM", poles=[-1, -2]).design(ctx(A, B))
    with pytest.raises(InputError, match=r"controller\.SM\.Q"):
        SlidingController(name="SM", method="quadratic").design(ctx(A, B))


# ---------------------------------------------------------------- reaching phase


def _simulate_reaching(A, B, c, x0, t_end):
    m = B.shape[1]

    def rhs(t, x):
        return A @ x + B @ c.law(x, None, None, t)[0]

    events = []
    for i in range(m):
        def ev(t, x, i=i):
            return (c.S @ x)[i]
        ev.terminal = True
        events.append(ev)
    sol = solve_ivp(rhs, (0.0, t_end), x0, events=events, max_step=0.01, rtol=1e-9,
                    atol=1e-12, dense_output=True)
    assert sol.status in (0, 1)
    return sol


def _check_reaching(A, B, c, sol):
    t_reach = sol.t[-1]
    ts = np.linspace(0.0, t_reach, 400)[:-1]
    for t in ts:
        x = sol.sol(t)
        sig = c.S @ x
        if np.all(np.abs(sig) < 1e-9):
            continue
        sigdot = c.S @ (A @ x + B @ c.law(x, None, None, t)[0])  # the plant's motion
        rc = sig * sigdot
        off = np.abs(sig) > 1e-9 * np.abs(c.S).max() * np.abs(x).max()
        assert np.all(rc[off] < 0), (t, rc)
        np.testing.assert_allclose(c.reaching_condition(x), rc, rtol=1e-9, atol=1e-300)


@pytest.mark.parametrize("method", ["pole-placement", "quadratic"])
@pytest.mark.parametrize("x0", [[1.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
def test_reaching_condition_in_simulation_sdof(method, x0):
    """Unforced linear plant, no saturation, no boundary layer, starting off the surface.

    From x0 = e4 (damper velocity) sigma * psi x > 0, so a margin below 1 would fail.
    """
    A, B = sdof_tmd()
    c = SlidingController(name="SM", method=method, poles=[-1, -2, -3], Q=Q_EX)
    c.design(ctx(A, B))
    x0 = np.array(x0)
    sol = _simulate_reaching(A, B, c, x0, 20.0)
    assert sol.status == 1, "the surface was not reached"
    _check_reaching(A, B, c, sol)
    # |sigma| decreases monotonically along the recorded trajectory
    sig = np.abs(c.S @ sol.y).ravel()
    assert np.all(np.diff(sig) <= 1e-12 * sig[0])


def test_reaching_condition_in_simulation_two_inputs():
    rng = np.random.default_rng(7)
    A, B = random_system(rng, 4, 2)
    c = SlidingController(name="SM", poles=[-1, -2], gain_margin=2.0)
    c.design(ctx(A, B))
    sol = _simulate_reaching(A, B, c, rng.normal(size=4), 20.0)
    _check_reaching(A, B, c, sol)


def test_repeated_poles_for_one_input():
    """scipy's place_poles refuses a pole repeated more often than rank(B); with one
    input the surface exists (Ackermann). Independent check: the characteristic
    polynomial of the sliding motion (null space of S, no regular form) is (s + 1)^3."""
    A, B = sdof_tmd()
    S = surface_pole_placement(A, B, [-1.0, -1.0, -1.0])
    N = sla.null_space(S)
    Aeq = (np.eye(A.shape[0]) - B @ np.linalg.solve(S @ B, S)) @ A
    np.testing.assert_allclose(np.poly(N.T @ Aeq @ N), [1.0, 3.0, 3.0, 1.0], atol=1e-9)
