"""The Riccati solvers on poorly scaled weights: tall shear buildings with a mass damper on
the top floor, ``Q = 1e8`` on every displacement state and 1 on every velocity, ``R = 1e-6``
(SI), against scipy — its solution polished by Kleinman's (Hewer's) policy iteration, each
gain evaluated by scipy's Lyapunov solver — and against the optimality of the gain itself
(a gain is optimal when the policy evaluation of its closed loop gives it back).

``REATOOL_SLOW=1`` adds the 402-state comparison with scipy's own solver (a minute: scipy's
QZ of the 805-column pencil); the cheap form checks the 402-state gain's optimality.
"""

from __future__ import annotations

import functools
import os

import numpy as np
import pytest
import scipy.linalg as sla

from reatool import numerics
from reatool.control.base import DesignContext
from reatool.control.lqr import LQRController, dlqr, lqr
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import ComputationError
from reatool.model import model_from_dict
from reatool.numerics import solve_care, solve_dare, zoh

LONG = os.environ.get("REATOOL_SLOW", "0") not in ("", "0")
R_SI = np.array([[1e-6]])
DT = 0.01


def building_plant(n: int):
    """An n-story shear building (m, kN, s; 2n + 2 states) with a mass damper on the top
    floor, as the scale benchmark's."""
    stories = [{"name": f"floor{i + 1}", "mass": 345.6, "damping": 490.0 * (1 - 0.5 * i / n),
                "stiffness": 3.4e5 * (1 - 0.6 * i / n)} for i in range(n)]
    d = {"name": f"{n}-story", "units": {"length": "m", "force": "kN", "time": "s"},
         "story": stories,
         "damper": [{"name": "tmd", "host": f"floor{n}", "mass": 0.02 * 345.6 * n,
                     "damping": 50.0, "stiffness": 800.0}]}
    return build_plant(model_from_dict(d))


@functools.cache
def problem(n: int):
    """``A, B, Q`` of the n-story building: Q = 1e8 on the displacements, 1 on the
    velocities (the state is [displacements; velocities]); built once per size."""
    plant = building_plant(n)
    lin = mechanical(linearize(plant))
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float)
    names = plant.measured_state_names
    q = np.array([1e8 if s.endswith(".z") else 1.0 for s in names])
    assert q.sum() == 1e8 * (n + 1) + (n + 1)  # n floors and the damper, z and v each
    return A, B, np.diag(q)


def continuous_cost(A, B, Q, R, K) -> tuple[float, np.ndarray]:
    """``trace(P_K)`` of the closed loop ``u = -K x`` and the gain ``R⁻¹ B' P_K`` of its
    policy evaluation (scipy's Lyapunov solver)."""
    Acl = A - B @ K
    assert np.linalg.eigvals(Acl).real.max() < 0
    PK = sla.solve_continuous_lyapunov(Acl.T, -(Q + K.T @ R @ K))
    PK = 0.5 * (PK + PK.T)
    return float(np.trace(PK)), np.linalg.solve(R, B.T @ PK)


def discrete_cost(A, B, Q, R, K) -> tuple[float, np.ndarray]:
    """The same for ``x+ = A x + B u``: ``trace(P_K)`` and ``(R + B'P_K B)⁻¹ B'P_K A``."""
    Acl = A - B @ K
    assert np.abs(np.linalg.eigvals(Acl)).max() < 1
    PK = sla.solve_discrete_lyapunov(Acl.T, Q + K.T @ R @ K)
    PK = 0.5 * (PK + PK.T)
    return float(np.trace(PK)), np.linalg.solve(R + B.T @ PK @ B, B.T @ PK @ A)


def polished(cost, K: np.ndarray, steps: int = 8) -> tuple[np.ndarray, float]:
    """Kleinman's policy iteration from the gain ``K`` until the gain stops changing."""
    for _ in range(steps):
        c, Kn = cost(K)
        done = np.abs(Kn - K).max() <= 1e-12 * np.abs(Kn).max()
        K = Kn
        if done:
            break
    return K, cost(K)[0]


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def assert_optimal_continuous(A, B, Q, R, K, K_ref, cost_ref):
    cost, K_again = continuous_cost(A, B, Q, R, K)
    assert rel(K, K_ref) < 1e-6, rel(K, K_ref)
    assert abs(cost - cost_ref) <= 1e-9 * cost_ref, cost / cost_ref - 1
    assert rel(K_again, K) < 1e-6  # the policy evaluation gives the gain back


# --- the continuous equation ---------------------------------------------------------------

def test_care_102_states_poorly_scaled_weights_is_scipys_optimum():
    """50 stories: the old path's gain was 59 % off scipy's and its cost 104 % above."""
    A, B, Q = problem(50)
    assert A.shape == (102, 102)
    K_scipy = np.linalg.solve(R_SI, B.T @ sla.solve_continuous_are(A, B, Q, R_SI))
    cost_scipy = continuous_cost(A, B, Q, R_SI, K_scipy)[0]
    K_ref, cost_ref = polished(lambda K: continuous_cost(A, B, Q, R_SI, K), K_scipy)
    assert rel(K_ref, K_scipy) < 1e-5  # scipy's own gain, to its accuracy
    K, _, eigs = lqr(A, B, Q, R_SI)
    assert eigs.real.max() < 0
    assert_optimal_continuous(A, B, Q, R_SI, K, K_ref, cost_ref)
    assert continuous_cost(A, B, Q, R_SI, K)[0] <= cost_scipy * (1 + 1e-9)


def test_care_402_states_poorly_scaled_weights_is_optimal():
    """200 stories (first-mode damping 2e-4): the gain is the fixed point of its own
    policy evaluation (the old path's was 60 % off, its cost 9.3 times the optimum)."""
    A, B, Q = problem(200)
    assert A.shape == (402, 402)
    P, info = solve_care(A, B, Q, R_SI)
    assert info["method"] == "schur+newton" and info["residual"] < 1e-12
    K = np.linalg.solve(R_SI, B.T @ P)
    cost, K_again = continuous_cost(A, B, Q, R_SI, K)
    assert rel(K_again, K) < 1e-6, rel(K_again, K)
    cost_next = continuous_cost(A, B, Q, R_SI, K_again)[0]
    assert abs(cost_next - cost) <= 1e-9 * cost


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="REATOOL_SLOW=1")
def test_care_402_states_against_scipy():
    A, B, Q = problem(200)
    K_scipy = np.linalg.solve(R_SI, B.T @ sla.solve_continuous_are(A, B, Q, R_SI))
    cost_scipy = continuous_cost(A, B, Q, R_SI, K_scipy)[0]
    K_ref, cost_ref = polished(lambda K: continuous_cost(A, B, Q, R_SI, K), K_scipy)
    K, _, _ = lqr(A, B, Q, R_SI)
    assert_optimal_continuous(A, B, Q, R_SI, K, K_ref, cost_ref)
    assert continuous_cost(A, B, Q, R_SI, K)[0] <= cost_scipy * (1 + 1e-9)


def test_care_falls_back_to_scipy_where_the_schur_start_fails(monkeypatch):
    """A Schur form that the fast path cannot use (here: every eigenvalue counted on the
    wrong side) is not an answer: scipy's solution is, and the report says so."""
    A, B, Q = problem(40)
    real_schur = sla.schur

    def broken(H, sort=None, **kw):
        T, U, sdim = real_schur(H, sort=sort, **kw)
        return T, U, sdim - 1

    monkeypatch.setattr(numerics.sla, "schur", broken)
    P, info = solve_care(A, B, Q, R_SI)
    assert info["method"].startswith("scipy") and info["residual"] < 1e-8
    K = np.linalg.solve(R_SI, B.T @ P)
    K_scipy = np.linalg.solve(R_SI, B.T @ sla.solve_continuous_are(A, B, Q, R_SI))
    assert rel(K, K_scipy) < 1e-5


def test_care_refuses_an_uncertified_solution():
    """An unstabilisable mode: no start gives a stabilising, certified solution."""
    A = np.diag(np.r_[1.0, -np.arange(1.0, 80.0)])
    B = np.zeros((80, 1))
    B[1:, 0] = 1.0
    with pytest.raises(np.linalg.LinAlgError, match="no certified stabilising solution"):
        solve_care(A, B, np.eye(80), np.eye(1))
    with pytest.raises(ComputationError):
        lqr(A, B, np.eye(80), np.eye(1))


def test_lqr_design_reports_the_riccati_path():
    """The design summary (``reatool design --json``) says which path solved the
    equation and with what residual."""
    plant = building_plant(50)
    A, B, Qp = problem(50)
    c = LQRController(Qp, R_SI)
    c.design(DesignContext(plant=plant, linear=mechanical(linearize(plant)), sample_time=DT,
                           dt=DT))
    s = c.design_summary()
    assert s["riccati"]["method"] == "schur+newton"
    assert s["riccati"]["residual"] < 1e-12
    K_scipy = np.linalg.solve(R_SI, B.T @ sla.solve_continuous_are(A, B, Qp, R_SI))
    K_ref, _ = polished(lambda K: continuous_cost(A, B, Qp, R_SI, K), K_scipy)
    assert rel(np.asarray(s["si"]["gain"]), K_ref) < 1e-6


# --- the discrete equation -----------------------------------------------------------------

def test_dare_102_states_poorly_scaled_weights_is_scipys_optimum():
    A, B, Q = problem(50)
    Ad, Bd = zoh(A, B, DT)
    Ps = sla.solve_discrete_are(Ad, Bd, Q, R_SI)
    K_scipy = np.linalg.solve(R_SI + Bd.T @ Ps @ Bd, Bd.T @ Ps @ Ad)
    cost_scipy = discrete_cost(Ad, Bd, Q, R_SI, K_scipy)[0]
    K_ref, cost_ref = polished(lambda K: discrete_cost(Ad, Bd, Q, R_SI, K), K_scipy)
    report: dict = {}
    K, _, eigs, _, _ = dlqr(A, B, Q, R_SI, DT, report=report)
    assert np.abs(eigs).max() < 1
    assert report["residual"] < 1e-12
    cost, K_again = discrete_cost(Ad, Bd, Q, R_SI, K)
    assert rel(K, K_ref) < 1e-6, rel(K, K_ref)
    assert abs(cost - cost_ref) <= 1e-9 * cost_ref
    assert cost <= cost_scipy * (1 + 1e-9)
    assert rel(K_again, K) < 1e-6


def test_dare_402_states_poorly_scaled_weights_is_optimal():
    """The gain is the fixed point of its policy evaluation (scipy's solver, which the
    old path used, gives up on this one: see the slow test below)."""
    A, B, Q = problem(200)
    Ad, Bd = zoh(A, B, DT)
    P, info = solve_dare(Ad, Bd, Q, R_SI)
    assert info["residual"] < 1e-12
    K = np.linalg.solve(R_SI + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    cost, K_again = discrete_cost(Ad, Bd, Q, R_SI, K)
    assert rel(K_again, K) < 1e-6, rel(K_again, K)
    assert abs(discrete_cost(Ad, Bd, Q, R_SI, K_again)[0] - cost) <= 1e-9 * cost


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="REATOOL_SLOW=1")
def test_dare_402_states_scipy_gives_up():
    A, B, Q = problem(200)
    Ad, Bd = zoh(A, B, DT)
    with pytest.raises(ValueError, match="ill-conditioned"):
        sla.solve_discrete_are(Ad, Bd, Q, R_SI)


def test_small_well_scaled_problems_keep_scipys_solution():
    """Up to 64 states a certified scipy solution is returned as it is (the shipped
    studies' numbers)."""
    A, B, Q = problem(8)
    R = np.array([[1e-10]])
    P, info = solve_care(A, B, Q, R)
    assert info == {"method": "scipy", "residual": info["residual"], "newton_steps": 0}
    np.testing.assert_array_equal(P, sla.solve_continuous_are(A, B, Q, R))
    Ad, Bd = zoh(A, B, DT)
    P, info = solve_dare(Ad, Bd, Q, R)
    assert info["method"] == "scipy"
    np.testing.assert_array_equal(P, sla.solve_discrete_are(Ad, Bd, Q, R))
