"""LQR design and weighting matrices, against the seed's Ex. 5.1, scipy, python-control
and closed forms."""

from __future__ import annotations

import json
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from conftest import MODELS_DIR
from scipy.signal import cont2discrete

from reatool.cli import main
from reatool.control.base import DesignContext
from reatool.control.lqr import LQRController, c2d_zoh, dlqr, linear_feedback, lqr
from reatool.control.weights import (
    energy_weights,
    from_si_weights,
    gain_to_file_units,
    gain_to_si,
    potential_energy_weights,
    to_si_weights,
    velocity_weights,
    weight_matrix,
)
from reatool.errors import ComputationError, InputError

control = pytest.importorskip("control")

# SDOF structure + TMD of the seed's Ex. 4.1 in kip, in, s (mass in kip s^2/in).
MS, CS, KS, MD, CD, KD = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73
K_EX51 = np.array([-128.0780, 1.8746, 37.5252, 5.8866])
KIP = 4448.2216152605  # N
INCH = 0.0254  # m


def sdof_tmd(ms=MS, cs=CS, ks=KS, md=MD, cd=CD, kd=KD):
    """States [zs, zd, zs', zd'] (zd relative to the structure).

    ms zs'' = -cs zs' - ks zs + cd zd' + kd zd - u + f
    md (zs'' + zd'') = -cd zd' - kd zd + u
    """
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-ks / ms, kd / ms, -cs / ms, cd / ms]
    # zd'' = (-cd zd' - kd zd + u)/md - zs''
    A[3] = [ks / ms, -kd / md - kd / ms, cs / ms, -cd / md - cd / ms]
    B = np.array([[0.0], [0.0], [-1.0 / ms], [1.0 / md + 1.0 / ms]])
    H = np.array([[0.0, 0.0], [0.0, 0.0], [1.0 / ms, -1.0], [-1.0 / ms, 0.0]])  # wind, ground
    return A, B, H


def random_system(rng, n, m):
    """A random stable, controllable pair."""
    while True:
        A = rng.normal(size=(n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 1.0)) * np.eye(n)
        B = rng.normal(size=(n, m))
        ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
        if np.linalg.matrix_rank(ctrb) == n:
            return A, B


def random_weights(rng, n, m):
    L = rng.normal(size=(n, n))
    Q = L @ L.T + 0.1 * np.eye(n)
    M = rng.normal(size=(m, m))
    R = M @ M.T + 0.5 * np.eye(m)
    return Q, R


# ---------------------------------------------------------------- the seed's anchor


def test_example_5_1_gain():
    A, B, _ = sdof_tmd()
    K, P, eigs = lqr(A, B, np.diag([2000.0, 1, 1, 1]), 0.1)
    np.testing.assert_allclose(K.ravel(), K_EX51, atol=5e-5)
    np.testing.assert_allclose(np.sort_complex(eigs), np.sort_complex(np.linalg.eigvals(A - B @ K)))
    assert np.all(eigs.real < 0)


def test_example_5_1_in_si_units_with_converted_weights():
    """Designing in SI from converted weights gives the file-unit gain back."""
    mass = KIP / INCH  # 1 kip s^2/in in kg
    A, B, _ = sdof_tmd(MS * mass, CS * KIP / INCH, KS * KIP / INCH,
                       MD * mass, CD * KIP / INCH, KD * KIP / INCH)
    s_x = np.array([INCH, INCH, INCH, INCH])
    s_u = np.array([KIP])
    names = ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]
    Q = weight_matrix({"floor1.z": 2000, "default": 1}, names, s_x, key="Q")
    R = weight_matrix(0.1, ["tmd.force"], s_u, key="R", require="pd")
    K_si, _, _ = lqr(A, B, Q, R)
    np.testing.assert_allclose(gain_to_file_units(K_si, s_u, s_x).ravel(), K_EX51, atol=5e-5)
    # K_EX51 is rounded to 4 decimals (1.8746: 3e-5 relative)
    np.testing.assert_allclose(gain_to_si(K_EX51, s_u, s_x).ravel(), K_si.ravel(), rtol=5e-5)


# ---------------------------------------------------------------- closed forms


@pytest.mark.parametrize("a, b, q, r", [(-0.5, 2.0, 3.0, 0.7), (1.2, -0.4, 5.0, 0.1)])
def test_scalar_lqr_closed_form(a, b, q, r):
    # 2 a P - b^2 P^2 / r + q = 0, P > 0
    P = (a * r + np.sqrt(a**2 * r**2 + b**2 * q * r)) / b**2
    K, Pc, eigs = lqr([[a]], [[b]], [[q]], [[r]])
    assert Pc[0, 0] == pytest.approx(P, rel=1e-10)
    assert K[0, 0] == pytest.approx(b * P / r, rel=1e-10)
    assert eigs[0].real == pytest.approx(-np.sqrt(a**2 + b**2 * q / r), rel=1e-10)


def test_zoh_scalar_closed_form():
    a, b, T = -0.8, 1.7, 0.3
    Ad, Bd = c2d_zoh([[a]], [[b]], T)
    assert Ad[0, 0] == pytest.approx(np.exp(a * T), rel=1e-12)
    assert Bd[0, 0] == pytest.approx(b * (np.exp(a * T) - 1) / a, rel=1e-12)


def test_zoh_double_integrator_closed_form():
    T = 0.25
    Ad, Bd = c2d_zoh([[0, 1], [0, 0]], [[0], [1]], T)
    np.testing.assert_allclose(Ad, [[1, T], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(Bd, [[T**2 / 2], [T]], atol=1e-14)


# ---------------------------------------------------------------- scipy / python-control


@pytest.mark.parametrize("seed", range(6))
def test_lqr_matches_scipy_and_python_control(seed):
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 7)), int(rng.integers(1, 3))
    A, B = random_system(rng, n, m)
    Q, R = random_weights(rng, n, m)
    K, P, eigs = lqr(A, B, Q, R)
    P_ref = sla.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ P_ref), rtol=1e-8, atol=1e-10)
    K_c, S_c, E_c = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(K, K_c, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(eigs), np.sort_complex(E_c), rtol=1e-7, atol=1e-9)


def test_lqr_cross_term_matches_python_control():
    rng = np.random.default_rng(11)
    A, B = random_system(rng, 4, 2)
    Q, R = random_weights(rng, 4, 2)
    N = 0.05 * rng.normal(size=(4, 2))
    K, _, _ = lqr(A, B, Q, R, N)
    K_c, _, _ = control.lqr(A, B, Q, R, N)
    np.testing.assert_allclose(K, K_c, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_dlqr_matches_scipy_and_python_control(seed):
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(2, 7)), int(rng.integers(1, 3))
    A, B = random_system(rng, n, m)
    Q, R = random_weights(rng, n, m)
    T = float(rng.uniform(0.01, 0.5))
    K, P, eigs, Ad, Bd = dlqr(A, B, Q, R, T)
    Ad_ref, Bd_ref, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, m))), T, method="zoh")
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-10, atol=1e-12)
    P_ref = sla.solve_discrete_are(Ad_ref, Bd_ref, Q, R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-10)
    K_c, _, E_c = control.dlqr(Ad_ref, Bd_ref, Q, R)
    np.testing.assert_allclose(K, K_c, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(eigs), np.sort_complex(E_c), rtol=1e-7, atol=1e-9)
    assert np.all(np.abs(eigs) < 1)


def test_dlqr_discretises_the_disturbance_matrix():
    A, B, H = sdof_tmd()
    T = 0.1
    *_, Ad, Bd, Hd = dlqr(A, B, np.diag([2000.0, 1, 1, 1]), 0.1, T, H)
    _, Hd_ref, *_ = cont2discrete((A, H, np.eye(4), np.zeros((4, 2))), T, method="zoh")
    np.testing.assert_allclose(Hd, Hd_ref, rtol=1e-10, atol=1e-13)


def test_dlqr_approaches_lqr_for_fast_sampling():
    """Sampled weights sum Q, R over samples ~ (1/T) integral: K_d -> K_c as T -> 0."""
    A, B, _ = sdof_tmd()
    Q, R = np.diag([2000.0, 1, 1, 1]), np.array([[0.1]])
    T = 1e-4
    K_d, *_ = dlqr(A, B, Q * T, R * T, T)
    np.testing.assert_allclose(K_d.ravel(), K_EX51, rtol=2e-3)


def test_lqr_errors():
    A, B, _ = sdof_tmd()
    with pytest.raises(InputError, match="4x4"):
        lqr(A, B, np.eye(3), 0.1)
    with pytest.raises(InputError, match="positive definite"):
        lqr(A, B, np.eye(4), 0.0)
    with pytest.raises(ComputationError):  # an unstable mode that B cannot reach
        lqr(np.diag([1.0, -1.0]), [[0.0], [1.0]], np.eye(2), 1.0)


# ---------------------------------------------------------------- controller


def _ctx(A, B, H=None, sample_time=0.1, dt=0.01):
    plant = SimpleNamespace(n_u=B.shape[1], n_x=A.shape[0])
    return DesignContext(plant=plant, linear=SimpleNamespace(A=A, B=B, H=H),
                         sample_time=sample_time, dt=dt)


def test_controller_numpy_and_casadi_agree_with_the_anchor():
    A, B, H = sdof_tmd()
    c = LQRController(name="LQ", Q=np.diag([2000.0, 1, 1, 1]), R=0.1)
    c.design(_ctx(A, B, H))
    assert c.kind == "lqr" and c.symbolic and c.n_input == 1
    x = np.array([0.3, -1.2, 0.05, 2.0])
    u, z = c.law(x, np.zeros(2), c.initial_state(), 0.0)
    assert np.ndim(u) == 1 and u.shape == (1,)
    assert u[0] == pytest.approx(-K_EX51 @ x, abs=1e-3)
    for sym in (ca.SX, ca.MX):
        xs = sym.sym("x", 4)
        us, _ = c.law(xs, sym.sym("w", 2), sym.sym("z", 0), 0.0)
        f = ca.Function("f", [xs], [us])
        assert float(f(x)) == pytest.approx(u[0], rel=1e-12)


def test_controller_saturates():
    A, B, H = sdof_tmd()
    c = LQRController(name="LQ", Q=np.diag([2000.0, 1, 1, 1]), R=0.1, force_limit=15.0)
    c.design(_ctx(A, B, H))
    x = np.array([1.0, 0.0, 0.0, 0.0])  # -K x = +128 > 15
    assert c.law(x, None, None, 0.0)[0][0] == pytest.approx(15.0)
    assert c.law(-x, None, None, 0.0)[0][0] == pytest.approx(-15.0)
    xs = ca.SX.sym("x", 4)
    f = ca.Function("f", [xs], [c.law(xs, None, None, 0.0)[0]])
    assert float(f(x)) == pytest.approx(15.0)
    assert float(f(0.01 * x)) == pytest.approx(-K_EX51 @ (0.01 * x), abs=1e-4)


def test_controller_discrete_design_matches_python_control():
    A, B, H = sdof_tmd()
    Q = np.diag([2000.0, 1, 1, 1])
    c = LQRController(name="LQd", Q=Q, R=0.1, discrete=True)
    c.design(_ctx(A, B, H, sample_time=0.1))
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, method="zoh")
    K_c, _, _ = control.dlqr(Ad, Bd, Q, 0.1)
    np.testing.assert_allclose(c.K, K_c, rtol=1e-7)


def test_controller_errors_name_the_key():
    A, B, H = sdof_tmd()
    c = LQRController(name="LQ", Q=np.eye(3), R=0.1)
    with pytest.raises(InputError, match=r"controller\.LQ\.Q"):
        c.design(_ctx(A, B, H))
    with pytest.raises(InputError, match=r"controller\.LQ\.R"):
        LQRController(name="LQ", Q=np.eye(4)).design(_ctx(A, B, H))


def test_controller_subclass_hook():
    class Fixed(LQRController):
        kind = "state-feedback"

        def compute_gain(self, A, B, ctx):
            return np.array([[1.0, 2.0, 3.0, 4.0]])

    A, B, H = sdof_tmd()
    c = Fixed(name="K")
    c.design(_ctx(A, B, H))
    assert c.law(np.ones(4), None, None, 0.0)[0][0] == pytest.approx(-10.0)


def test_linear_feedback_shapes():
    K = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    np.testing.assert_allclose(linear_feedback(K, [1.0, -1.0]), [1.0, 1.0, 1.0])
    assert linear_feedback(K, ca.DM([1.0, -1.0])).shape == (3, 1)


# ---------------------------------------------------------------- weights

NAMES = ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]


def test_weight_matrix_forms():
    np.testing.assert_array_equal(weight_matrix(2.0, NAMES), 2 * np.eye(4))
    np.testing.assert_array_equal(weight_matrix([2000, 1, 1, 1], NAMES), np.diag([2000, 1, 1, 1]))
    full = [[2, 1, 0, 0], [1, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    np.testing.assert_array_equal(weight_matrix(full, NAMES), np.array(full, float))
    np.testing.assert_array_equal(weight_matrix({"floor1.z": 2000, "default": 1}, NAMES),
                                  np.diag([2000, 1, 1, 1]))
    np.testing.assert_array_equal(weight_matrix({"tmd.v": 3}, NAMES), np.diag([0, 0, 0, 3]))
    # TOML: Q = { floor1.z = 2000, default = 1 } arrives as a nested table
    np.testing.assert_array_equal(weight_matrix({"floor1": {"z": 2000}, "default": 1}, NAMES),
                                  np.diag([2000, 1, 1, 1]))


def test_weight_matrix_scale_to_si():
    s = np.array([0.0254, 0.0254, 0.5, 2.0])
    W = weight_matrix([[2, 1, 0, 0], [1, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], NAMES, s)
    x_file = np.array([0.3, -0.7, 1.1, 0.2])
    W_file = np.array([[2, 1, 0, 0], [1, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], float)
    # the quadratic form has the same value in both unit systems
    assert (s * x_file) @ W @ (s * x_file) == pytest.approx(x_file @ W_file @ x_file)
    np.testing.assert_allclose(from_si_weights(to_si_weights(W_file, s), s), W_file)


@pytest.mark.parametrize(
    "spec, match",
    [
        ([1, 2, 3], "expected 4 diagonal"),
        ([[1, 0], [0, 1]], "4x4"),
        ({"floor9.z": 1, "default": 1}, "floor9.z"),
        ({"default": "x"}, "number"),
        ([1, 2, True, 4], "numbers"),
        ("2000", "numbers"),
        ([[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "symmetric"),
        ([1, -1, 1, 1], "semidefinite"),
        ([1, float("nan"), 1, 1], "finite"),
    ],
)
def test_weight_matrix_errors_name_the_key(spec, match):
    with pytest.raises(InputError, match=match) as err:
        weight_matrix(spec, NAMES, file="study.toml", key="controller.LQ.Q")
    assert str(err.value).startswith("study.toml: controller.LQ.Q")


def test_weight_matrix_definite_input_weight():
    with pytest.raises(InputError, match="positive definite"):
        weight_matrix(0.0, ["u"], key="R", require="pd")


@pytest.mark.parametrize("r", [1e-12, 1e-17, 3e-100])
def test_small_input_weights_are_definite(r):
    """Definiteness is judged against the matrix's own scale: a small input weight
    (``R = 1e-17`` with forces in N) is as definite as ``R = 1``; converted to SI with
    the file unit's scale (kip) as any other."""
    np.testing.assert_array_equal(weight_matrix(r, ["u"], require="pd"), [[r]])
    W = weight_matrix([r, 2 * r], ["u1", "u2"], [KIP, 2 * KIP], require="pd")
    np.testing.assert_allclose(np.diag(W), [r / KIP**2, 2 * r / (4 * KIP**2)], rtol=1e-15)


def test_lqr_with_a_small_si_input_weight_matches_python_control():
    """The Ex. 4.1 structure in SI with ``Q`` on the two displacements [1/m²] and
    ``R = 1e-17`` [1/N²]: scipy's solution alone misses the accepted residual; refined,
    the gain is python-control's to its accuracy."""
    A, B, _ = sdof_tmd()
    B = B * INCH / KIP  # kip -> N, in -> m (A is the same in any length unit)
    Q = np.diag([1.0, 1.0, 0.0, 0.0])
    R = weight_matrix(1e-17, ["u"], require="pd")
    report: dict = {}
    K, _, eigs = lqr(A, B, Q, R, report=report)
    Kc, _, _ = control.lqr(A, B, Q, R)
    assert eigs.real.max() < 0
    assert report["residual"] < 1e-12
    np.testing.assert_allclose(K, Kc, rtol=0, atol=1e-5 * np.abs(Kc).max())


@pytest.mark.parametrize("spec, match", [
    (1e-300, "numerically singular"),
    ([1.0, 1e-14], "numerically singular"),
    (-1e-17, "positive definite: it has the negative eigenvalue -1e-17"),
    ([[1.0, 2.0], [2.0, 1.0]], "positive definite: it has the negative eigenvalue -1"),
    (0.0, "positive definite: it is zero"),
])
def test_input_weight_refusals_say_why(spec, match):
    names = ["u"] if np.ndim(spec) == 0 else ["u1", "u2"]
    with pytest.raises(InputError, match=match) as err:
        weight_matrix(spec, names, file="study.toml", key="controller.LQ.R", require="pd")
    assert str(err.value).startswith("study.toml: controller.LQ.R")
    assert "\n" not in str(err.value)


def test_a_small_indefinite_state_weight_is_refused():
    """Negative relative to the matrix's own scale: refused however small (an absolute
    tolerance of 1e-12 let this through)."""
    W = 1e-20 * np.array([[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(InputError, match="semidefinite"):
        weight_matrix(W, ["a", "b"], require="psd")
    np.testing.assert_array_equal(weight_matrix(1e-300, ["a"], require="psd"), [[1e-300]])


def test_lqr_refuses_a_numerically_singular_input_weight():
    A, B, _ = sdof_tmd()
    with pytest.raises(InputError, match="numerically singular"):
        lqr(A, B, np.eye(4), 1e-300)


def test_design_json_reports_the_riccati_path(capsys):
    assert main(["design", str(MODELS_DIR / "sdof_tmd.toml"), "--controller", "lqr", "--Q",
                 "2000,1,1,1", "--R", "1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["riccati"]["method"] == "scipy"
    assert rep["riccati"]["newton_steps"] == 0 and rep["riccati"]["residual"] < 1e-8


def test_gain_conversion_closed_form():
    K = np.array([[1.0, 2.0, 3.0]])
    s_u, s_x = np.array([10.0]), np.array([2.0, 4.0, 0.5])
    np.testing.assert_allclose(gain_to_file_units(K, s_u, s_x), [[0.2, 0.8, 0.15]])
    np.testing.assert_allclose(gain_to_si([[0.2, 0.8, 0.15]], s_u, s_x), K)


def test_energy_weights_two_story():
    """x'Qx/2 = alpha * strain energy + beta * kinetic energy; R = G' K^-1 G."""
    k1, k2, m1, m2 = 3.0, 2.0, 1.5, 0.5
    K = np.array([[k1 + k2, -k2], [-k2, k2]])  # displacements relative to the ground
    M = np.diag([m1, m2])
    G = np.array([[1.0], [-1.0]])  # an actuator between the floors
    alpha, beta = 2.0, 0.3
    Q, R = energy_weights(K, M, G, alpha, beta)
    z, v = np.array([0.4, -0.1]), np.array([1.2, 0.7])
    strain = 0.5 * k1 * z[0] ** 2 + 0.5 * k2 * (z[1] - z[0]) ** 2
    kinetic = 0.5 * m1 * v[0] ** 2 + 0.5 * m2 * v[1] ** 2
    x = np.concatenate([z, v])
    assert 0.5 * x @ Q @ x == pytest.approx(alpha * strain + beta * kinetic)
    # static drift of story 2 under a unit pair of forces is 1/k2; work = 1/k2
    assert R[0, 0] == pytest.approx(1.0 / k2)
    Qp = potential_energy_weights(K)
    assert 0.5 * x @ Qp @ x == pytest.approx(strain)
    Qv = velocity_weights(2)
    assert x @ Qv @ x == pytest.approx(v @ v)
