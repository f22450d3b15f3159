"""Symbolic plant, linearisation and modes against hand-derived equations and the seed.

Every reference here is built inside the test: the SDOF+TMD matrices written out by hand
(eq. 3.31–3.32), mass and stiffness matrices assembled by hand, the actuator equations
of eq. 10.9–10.15 written out, scipy's CARE, central finite differences.
"""

from __future__ import annotations

import math
import os

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig
from conftest import parsed_model
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reatool.dynamics import build_plant, linearize, modal_analysis
from reatool.model import model_from_dict

KIP = 4448.2216152605  # N, written out independently of pint
INCH = 0.0254  # m
KIP_MASS = KIP / INCH  # kg in one kip*s^2/in

# Ex. 4.1 in file units (kip, in, s)
MS, CS, KS = 104.0, 2.08, 104.0
MD, CD, KD = 2.08, 0.137, 1.73


def _linear(data: dict, coordinates: str | None = None) -> dict:
    """The parsed model with every story's hysteresis removed."""
    for s in data["story"]:
        s.pop("hysteresis", None)
    if coordinates is not None:
        data["coordinates"] = coordinates
    return data


def _plant(data: dict, source: str = "test.toml"):
    return build_plant(model_from_dict(data, source=source))


def _file_units(plant, lin):
    """A, B, H in the model file's units."""
    sx, su, sw = plant.state_scale, plant.input_scale, plant.disturbance_scale
    A = lin.A * sx[None, :] / sx[:, None]
    B = lin.B * su[None, :] / sx[:, None]
    H = lin.H * sw[None, :] / sx[:, None]
    return A, B, H


def _sdof_hand(ms, cs, ks, md, cd, kd):
    """Eq. 3.31–3.32: states [zs, zd, zs', zd'], zd relative to the structure.

    ms (zs'' + ag) = -cs zs' - ks zs + cd zd' + kd zd - u + f
    md (zs'' + zd'' + ag) = -cd zd' - kd zd + u
    """
    # zs'' row (coefficients of zs, zd, zs', zd'); zd'' = (damper row)/md - zs'' - ag
    rs = np.array([-ks, kd, -cs, cd]) / ms
    rd = np.array([0.0, -kd, 0.0, -cd]) / md - rs
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2], A[3] = rs, rd
    B = np.array([0, 0, -1 / ms, 1 / md + 1 / ms])[:, None]
    # columns: wind on the structure, ground acceleration
    H = np.array([[0, 0], [0, 0], [1 / ms, -1.0], [-1 / ms, 0.0]])
    return A, B, H


# --------------------------------------------------------------------------- SDOF+TMD
def test_sdof_tmd_matrices_eq_3_31():
    plant = _plant(_linear(parsed_model("sdof_tmd")))
    assert plant.state_names == ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]
    assert plant.input_names == ["tmd.force"]
    assert plant.disturbance_names == ["floor1.wind", "ground.acc"]
    lin = linearize(plant)
    A_ref, B_ref, H_ref = _sdof_hand(MS, CS, KS, MD, CD, KD)
    # the hand-derived columns, literally
    np.testing.assert_allclose(B_ref[:, 0], [0, 0, -1 / MS, 1 / MD + 1 / MS])
    np.testing.assert_allclose(H_ref[:, 0], [0, 0, 1 / MS, -1 / MS])
    np.testing.assert_allclose(H_ref[:, 1], [0, 0, -1, 0])
    A, B, H = _file_units(plant, lin)
    np.testing.assert_allclose(A, A_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(B, B_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(H, H_ref, rtol=1e-12, atol=1e-14)
    # in SI, with the unit factors written out here
    A_si, B_si, H_si = _sdof_hand(MS * KIP_MASS, CS * KIP / INCH, KS * KIP / INCH,
                                  MD * KIP_MASS, CD * KIP / INCH, KD * KIP / INCH)
    np.testing.assert_allclose(lin.A, A_si, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(lin.B, B_si, rtol=1e-10, atol=1e-20)
    np.testing.assert_allclose(lin.H, H_si, rtol=1e-10, atol=1e-20)
    np.testing.assert_allclose(plant.state_scale, [INCH, INCH, INCH, INCH], rtol=1e-12)
    np.testing.assert_allclose(plant.input_scale, [KIP], rtol=1e-12)
    np.testing.assert_allclose(plant.disturbance_scale, [KIP, INCH], rtol=1e-12)
    # output rows in file units: absolute acceleration, ground-relative displacement
    so = plant.output_scale
    C = lin.C * plant.state_scale[None, :] / so[:, None]
    D = lin.D * plant.input_scale[None, :] / so[:, None]
    Dw = lin.Dw * plant.disturbance_scale[None, :] / so[:, None]
    acc, disp = plant.output_index("floor1.acc"), plant.output_index("floor1.disp")
    np.testing.assert_allclose(C[acc], A_ref[2], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(D[acc], [-1 / MS], rtol=1e-12)
    np.testing.assert_allclose(Dw[acc], [1 / MS, 0.0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(C[disp], [1, 0, 0, 0], atol=1e-14)
    scales = {"floor1.drift": INCH, "floor1.vel": INCH, "floor1.acc": INCH,
              "tmd.force": KIP, "tmd.power": KIP * INCH, "tmd.stroke_velocity": INCH}
    for name, ref in scales.items():
        assert so[plant.output_index(name)] == pytest.approx(ref, rel=1e-12), name


def test_lqr_ex_5_1():
    plant = _plant(_linear(parsed_model("sdof_tmd")))
    A, B, _ = _file_units(plant, linearize(plant))
    Q, R = np.diag([2000.0, 1, 1, 1]), np.array([[0.1]])
    X = sla.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ X).ravel()
    np.testing.assert_allclose(K, [-128.0780, 1.8746, 37.5252, 5.8866], atol=6e-4)


# --------------------------------------------------------------------------- actuator
def _rea_hand(ms, cs, ks, md, cd, kd, J, Brot, n):
    """Eq. 10.9–10.15 written out, states [zs, zd, zs', zd'], input Te, SI.

    u = n (Te - J θ'' - B θ'),  θ = n zd:
    ms (zs'' + ag) = -cs zs' - ks zs + cd zd' + kd zd - u + f
    md (zs'' + zd'' + ag) = -cd zd' - kd zd + u
    The rotor terms act on the stroke zd only.
    """
    Jn2, Bn2 = J * n * n, Brot * n * n
    # unknowns [zs'', zd'']; M acc = F_x x + F_u Te + F_w [f, ag]
    M = np.array([[ms, -Jn2], [md, md + Jn2]])
    Fx = np.array([[-ks, kd, -cs, cd + Bn2], [0.0, -kd, 0.0, -(cd + Bn2)]])
    Fu = np.array([[-n], [n]])
    Fw = np.array([[1.0, -ms], [0.0, -md]])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:] = np.linalg.solve(M, Fx)
    B = np.vstack([np.zeros((2, 1)), np.linalg.solve(M, Fu)])
    H = np.vstack([np.zeros((2, 2)), np.linalg.solve(M, Fw)])
    return A, B, H


def _actuator_si(data: dict):
    a = data["damper"][0]["actuator"]
    assert a["inertia"] == "0.1 kg*m^2" and a["damping"] == "5.34e-4 N*m*s/rad"
    assert a["screw_pitch"] == "3.3 mm"
    return 0.1, 5.34e-4, 3.3e-3


@pytest.mark.parametrize("efficiency, screw_model", [(1.0, "loss"), (0.9, "ratio"),
                                                    (0.9, "loss")])
def test_actuator_reflected_mass_and_damping(efficiency, screw_model):
    """The seed's reading puts the efficiency into the ratio (n = 2π η/pitch); as a loss
    it leaves the kinematics n = 2π/pitch, and at rest (zero power) the screw transmits
    n·Te: the linearisation is the lossless screw's."""
    data = _linear(parsed_model("sdof_tmd_rea"))
    data["damper"][0]["actuator"]["screw_efficiency"] = efficiency
    data["damper"][0]["actuator"]["screw_model"] = screw_model
    J, Brot, pitch = _actuator_si(data)
    n = 2 * math.pi * (efficiency if screw_model == "ratio" else 1.0) / pitch
    plant = _plant(data)
    assert plant.input_names == ["tmd.torque"]
    lin = linearize(plant)
    si = (MS * KIP_MASS, CS * KIP / INCH, KS * KIP / INCH, MD * KIP_MASS, CD * KIP / INCH,
          KD * KIP / INCH)
    A_ref, B_ref, H_ref = _rea_hand(*si, J, Brot, n)
    np.testing.assert_allclose(lin.A, A_ref, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(lin.B, B_ref, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(lin.H, H_ref, rtol=1e-10, atol=1e-16)
    # the force output is n·Te, the torque output Te
    y = np.array(plant.h(np.zeros(4), [2.0], np.zeros(2), plant.p0)).ravel()
    assert y[plant.output_index("tmd.force")] == pytest.approx(2.0 * n, rel=1e-12)
    assert y[plant.output_index("tmd.torque")] == pytest.approx(2.0, rel=1e-12)


def test_actuator_damper_sees_md_plus_Jn2():
    """With the structure clamped (huge ms, ks), the REA damper and a force-input damper of
    mass md + J n² and damping cd + B n² have the same modes and the same torque path."""
    J, Brot, pitch = 0.1, 5.34e-4, 3.3e-3
    n = 2 * math.pi / pitch
    Jn2, Bn2 = J * n * n / KIP_MASS, Brot * n * n / (KIP / INCH)  # in file units
    rea = _linear(parsed_model("sdof_tmd_rea"))
    clamp = {"mass": MS * 1e6, "stiffness": KS * 1e9, "damping": CS * 1e7}  # ~32 rad/s
    rea["story"][0].update(clamp)
    force = _linear(parsed_model("sdof_tmd"))
    force["story"][0].update(clamp)
    force["damper"][0].update(mass=MD + Jn2, damping=CD + Bn2)
    la, lf = linearize(_plant(rea)), linearize(_plant(force))
    ev = lambda A: np.sort_complex(np.linalg.eigvals(A))  # noqa: E731
    # the damper's pair (the structure's pair is far away)
    da = ev(la.A)[np.abs(ev(la.A)) < 5]
    df = ev(lf.A)[np.abs(ev(lf.A)) < 5]
    np.testing.assert_allclose(da, df, rtol=1e-6)
    closed = np.roots([MD + Jn2, CD + Bn2, KD])
    np.testing.assert_allclose(np.sort_complex(da), np.sort_complex(closed), rtol=1e-6)
    # stroke acceleration per unit torque = n / (md + J n²)
    assert la.B[3, 0] == pytest.approx(n * lf.B[3, 0], rel=1e-6)
    # reflected mass is large here: the unclamped systems are different
    assert Jn2 > 0.1 * MD


def test_lqr_ex_10_1():
    plant = _plant(_linear(parsed_model("sdof_tmd_rea")))
    A, B, _ = _file_units(plant, linearize(plant))
    # torque in the file's force*length unit, kip*in
    np.testing.assert_allclose(plant.input_scale, [KIP * INCH], rtol=1e-12)
    Q, R = np.diag([2000.0, 1, 1, 1]), np.array([[0.1]])
    X = sla.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ X).ravel()
    np.testing.assert_allclose(K, [-108.2373, 3.1268, 82.6489, 4.9192], atol=6e-4)


# --------------------------------------------------------------------------- 8 stories
M8 = 345.6
K8 = [3.40e5, 3.26e5, 2.85e5, 2.69e5, 2.43e5, 2.07e5, 1.69e5, 1.37e5]
MTMD, KTMD = 172.8, 843.97


def _undamped(data: dict) -> dict:
    for t in [data.get("base"), *data["story"], *data["damper"]]:
        if t is not None:
            t["damping"] = 0.0
        if t is not None and "actuator" in t:
            t["actuator"]["damping"] = 0.0
    return data


def _hand_frequencies(masses, links):
    """Undamped natural frequencies [Hz] of masses joined by springs (i, parent, k),
    in ground coordinates: eigenvalues of M⁻¹K."""
    K = np.zeros((len(masses), len(masses)))
    for i, p, k in links:
        K[i, i] += k
        if p >= 0:
            K[p, p] += k
            K[i, p] -= k
            K[p, i] -= k
    w2 = sla.eigh(K, np.diag(masses), eigvals_only=True)
    w2b = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag(masses), K)).real)
    np.testing.assert_allclose(w2, w2b, rtol=1e-9)
    return np.sqrt(w2) / (2 * np.pi)


@pytest.mark.parametrize("coordinates", ["interstory", "ground"])
def test_fixed8_undamped_frequencies(coordinates):
    data = _undamped(parsed_model("fixed8_tmd"))
    data["coordinates"] = coordinates
    plant = _plant(data)
    masses = [M8] * 8 + [MTMD]
    links = [(i, i - 1, K8[i]) for i in range(8)] + [(8, 7, KTMD)]
    ref = _hand_frequencies(masses, links)
    modes = modal_analysis(linearize(plant))
    np.testing.assert_allclose(modes.frequencies_hz, ref, rtol=1e-8)
    np.testing.assert_allclose(modes.damping_ratios, 0.0, atol=1e-8)


@pytest.mark.parametrize("model", ["base_isolated8_tmd", "base_isolated8_tmd_rea"])
def test_base_isolated8_undamped_frequencies(model):
    data = _undamped(parsed_model(model))
    plant = _plant(data)
    assert plant.state_names[0] == "base.z" and plant.state_names[9] == "tmd.z"
    mt = MTMD
    if "actuator" in data["damper"][0]:
        # an undamped REA damper alone: reflected inertia adds to the damper's own mass
        # only on the stroke; check the force-input case by hand and the REA case by the
        # generalised eigenproblem with M + J n² t tᵀ.
        J, pitch = 3.0, 0.025
        jn2 = J * (2 * math.pi / pitch) ** 2 / 1e3  # tonnes
    else:
        jn2 = 0.0
    masses = [450.0] + [M8] * 8 + [mt]
    links = [(0, -1, 18050.0)] + [(i + 1, i, K8[i]) for i in range(8)] + [(9, 0, KTMD)]
    if jn2 == 0.0:
        ref = _hand_frequencies(masses, links)
    else:
        K = np.zeros((10, 10))
        for i, p, k in links:
            K[i, i] += k
            if p >= 0:
                K[p, p] += k
                K[i, p] -= k
                K[p, i] -= k
        t = np.zeros(10)
        t[9], t[0] = 1.0, -1.0
        ref = np.sqrt(sla.eigh(K, np.diag(masses) + jn2 * np.outer(t, t),
                               eigvals_only=True)) / (2 * np.pi)
    modes = modal_analysis(linearize(plant))
    np.testing.assert_allclose(modes.frequencies_hz, ref, rtol=1e-8)


# --------------------------------------------------------------------------- coordinates
def _simulate(lin, t, u, w):
    sys_ = sig.StateSpace(lin.A, np.hstack([lin.B, lin.H]), lin.C, np.hstack([lin.D, lin.Dw]))
    _, y, _ = sig.lsim(sys_, np.hstack([u, w]), t)
    return y


def _inputs(plant, t, seed=0):
    rng = np.random.default_rng(seed)
    nw = plant.n_w
    w = np.zeros((len(t), nw))
    for i in range(nw - 1):  # wind on each level, in file units -> SI
        w[:, i] = sum(rng.normal() * np.sin((k + 1) * (0.7 + 0.3 * i) * t) for k in range(3))
    w[:, -1] = np.sin(5 * t) * np.exp(-0.3 * t)  # ground acceleration
    w *= plant.disturbance_scale
    u = 0.3 * np.sin(2 * t[:, None] + np.arange(plant.n_u)) * plant.input_scale
    return u, w


@pytest.mark.parametrize("model", ["fixed8_tmd_rea", "base_isolated8_tmd", "sdof_tmd"])
def test_ground_and_interstory_agree(model):
    pi = _plant(parsed_model(model))
    data = parsed_model(model)
    data["coordinates"] = "ground"
    pg = _plant(data)
    assert pi.output_names == pg.output_names and pi.input_names == pg.input_names
    li, lg = linearize(pi), linearize(pg)
    mi, mg = modal_analysis(li), modal_analysis(lg)
    np.testing.assert_allclose(mi.frequencies_hz, mg.frequencies_hz, rtol=1e-9)
    np.testing.assert_allclose(mi.damping_ratios, mg.damping_ratios, rtol=1e-7, atol=1e-12)
    t = np.linspace(0.0, 10.0, 2001)
    u, w = _inputs(pi, t)
    yi, yg = _simulate(li, t, u, w), _simulate(lg, t, u, w)
    for name in ("floor1.disp", "floor1.drift", "floor1.acc", "tmd.stroke",
                 "tmd.stroke_velocity", "tmd.force"):
        k = pi.output_names.index(name)
        ref = np.abs(yi[:, k]).max()
        assert ref > 0, name
        np.testing.assert_allclose(yg[:, k], yi[:, k], atol=1e-8 * ref, err_msg=name)
    top = [s for s in pi.output_names if s.endswith(".disp")][-1]
    k = pi.output_names.index(top)
    np.testing.assert_allclose(yg[:, k], yi[:, k], atol=1e-8 * np.abs(yi[:, k]).max())


BW3 = """\
name = "3-story Bouc-Wen building, base-isolated, two dampers"
units = { length = "m", force = "kN", time = "s" }
coordinates = "interstory"

[base]
mass = 300.0
damping = 30.0
stiffness = 9000.0

[[story]]
mass = 200.0
damping = 300.0
stiffness = 1.5e5
[story.hysteresis]
alpha = 0.2
A = 1.0
beta = 0.3
gamma = 0.15
n = 1.5
yield_displacement = 0.02

[[story]]
mass = 180.0
damping = 250.0
stiffness = 1.2e5
[story.hysteresis]
alpha = 0.1
A = 0.8
beta = 0.2
gamma = 0.25
n = 2
yield_displacement = "15 mm"

[[story]]
mass = 150.0
damping = 200.0
stiffness = 1.0e5

[[damper]]
name = "top"
host = "floor3"
mass = 10.0
damping = 8.0
stiffness = 400.0
[damper.actuator]
inertia = "0.5 kg*m^2"
damping = "0.02 N*m*s/rad"
screw_pitch = "20 mm"
screw_efficiency = 0.9

[[damper]]
name = "low"
host = "floor1"
mass = 5.0
damping = 3.0
stiffness = 300.0
"""


def _bw3(load_text, coordinates="interstory"):
    return build_plant(load_text(BW3.replace('coordinates = "interstory"',
                                             f'coordinates = "{coordinates}"')))


def _rk4_sim(plant, x0, U, W, dt):
    x, u, w = ca.SX.sym("x", plant.n_x), ca.SX.sym("u", plant.n_u), ca.SX.sym("w", plant.n_w)
    p = ca.DM(plant.p0)
    f = lambda x_: plant.f(x_, u, w, p)  # noqa: E731
    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    step = ca.Function("step", [x, u, w], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    N = U.shape[0]
    X = np.array(step.mapaccum(N)(x0, U.T, W.T))
    X = np.hstack([np.asarray(x0).reshape(-1, 1), X[:, :-1]])
    Y = np.array(plant.h.map(N)(X, U.T, W.T, ca.repmat(p, 1, N)))
    return Y.T


def test_ground_and_interstory_agree_nonlinear(load_text):
    """The Bouc–Wen building simulated (RK4) in both coordinates gives the same outputs."""
    pi, pg = _bw3(load_text), _bw3(load_text, "ground")
    dt, N = 2e-3, 2000
    t = np.arange(N) * dt
    u, w = _inputs(pi, t, seed=3)
    w[:, :-1] *= 300.0  # strong enough to yield
    w[:, -1] *= 3.0
    yi = _rk4_sim(pi, np.zeros(pi.n_x), u, w, dt)
    yg = _rk4_sim(pg, np.zeros(pg.n_x), u, w, dt)
    k = pi.output_index("floor1.drift")
    assert np.abs(yi[:, k]).max() > 0.02  # beyond the yield displacement
    for name in pi.output_names:
        k = pi.output_index(name)
        ref = np.abs(yi[:, k]).max()
        np.testing.assert_allclose(yg[:, k], yi[:, k], atol=1e-8 * ref + 1e-300, err_msg=name)


# --------------------------------------------------------------------------- Bouc–Wen
def _freq_response(lin, out, inp, omegas):
    k = lin.output_names.index(out)
    j = lin.disturbance_names.index(inp)
    n = lin.A.shape[0]
    return np.array([lin.C[k] @ np.linalg.solve(1j * om * np.eye(n) - lin.A, lin.H[:, j])
                     + lin.Dw[k, j] for om in omegas])


@pytest.mark.parametrize("A_bw", [1.0, 0.5])
def test_bouc_wen_at_rest_is_linear(A_bw):
    """Linearised at rest, F = αkz + (1−α)kDyν with ν' = A z'/Dy: a linear spring of
    stiffness k(α + (1−α)A), so A = 1 gives the linear model."""
    bw = parsed_model("sdof_tmd")
    bw["story"][0]["hysteresis"]["A"] = A_bw
    alpha = bw["story"][0]["hysteresis"]["alpha"]
    lin_data = _linear(parsed_model("sdof_tmd"))
    lin_data["story"][0]["stiffness"] = KS * (alpha + (1 - alpha) * A_bw)
    lb, ll = linearize(_plant(bw)), linearize(_plant(lin_data))
    assert lb.A.shape == (5, 5) and ll.A.shape == (4, 4)
    assert lb.state_names[-1] == "floor1.bw"
    omegas = np.array([0.1, 0.5, 0.9, 1.0, 1.05, 2.0, 10.0])
    for out in ("floor1.disp", "tmd.stroke", "floor1.acc"):
        for inp in ("floor1.wind", "ground.acc"):
            gb = _freq_response(lb, out, inp, omegas)
            gl = _freq_response(ll, out, inp, omegas)
            np.testing.assert_allclose(gb, gl, rtol=1e-9, err_msg=f"{inp}->{out}")
    # and in time, with lsim
    plant = _plant(parsed_model("sdof_tmd"))
    t = np.linspace(0, 30, 3001)
    u, w = _inputs(plant, t, seed=1)
    yb, yl = _simulate(lb, t, u, w), _simulate(ll, t, u, w)
    k = lb.output_names.index("floor1.disp")
    np.testing.assert_allclose(yb[:, k], yl[:, k], atol=1e-8 * np.abs(yl[:, k]).max())


def test_bouc_wen_rate_equation(load_text):
    """ν' of eq. 3.12 and the restoring force of eq. 3.11 at a hand-picked state."""
    plant = _bw3(load_text)
    x = np.zeros(plant.n_x)
    z1, v1, nu1 = 0.01, 0.2, -0.4
    x[plant.state_index("floor1.z")] = z1
    x[plant.state_index("floor1.v")] = v1
    x[plant.state_index("floor1.bw")] = nu1
    xdot = np.array(plant.f(x, np.zeros(plant.n_u), np.zeros(plant.n_w), plant.p0)).ravel()
    al, A, be, ga, n, Dy = 0.2, 1.0, 0.3, 0.15, 1.5, 0.02
    nudot = (A * v1 - be * abs(v1) * abs(nu1) ** (n - 1) * nu1 - ga * v1 * abs(nu1) ** n) / Dy
    assert xdot[plant.state_index("floor1.bw")] == pytest.approx(nudot, rel=1e-12)
    # base and floor1 accelerations from the link forces
    k1, c1, m_b, m_1 = 1.5e8, 3e5, 3e5, 2e5
    F1 = c1 * v1 + al * k1 * z1 + (1 - al) * k1 * Dy * nu1
    # floor1 pushes floor2 through nothing (its drift is zero), the low damper is at rest
    qdd_base = F1 / m_b
    qdd_1 = -F1 / m_1
    assert xdot[plant.state_index("base.v")] == pytest.approx(qdd_base, rel=1e-10)
    assert xdot[plant.state_index("floor1.v")] == pytest.approx(qdd_1 - qdd_base, rel=1e-10)


# --------------------------------------------------------------------------- Jacobians
def _fd_jacobian(fun, x0, h):
    cols = []
    for i in range(len(x0)):
        e = np.zeros(len(x0))
        e[i] = h[i]
        cols.append((fun(x0 + e) - fun(x0 - e)) / (2 * h[i]))
    return np.column_stack(cols)


def _check_jacobians(plant, rng):
    nd = sum(s.endswith(".z") for s in plant.state_names)
    nh = plant.n_x - 2 * nd
    x_typ = np.r_[np.full(nd, 0.02), np.full(nd, 0.2), np.full(nh, 0.5)]
    x0 = x_typ * rng.uniform(0.3, 1.0, plant.n_x) * rng.choice([-1, 1], plant.n_x)
    u_typ = plant.input_scale * 10.0
    w_typ = plant.disturbance_scale * 10.0
    u0 = u_typ * rng.uniform(-1, 1, plant.n_u)
    w0 = w_typ * rng.uniform(-1, 1, plant.n_w)
    lin = linearize(plant, x0, u0, w0)
    p = plant.p0

    def fx(xx):
        return np.array(plant.f(xx, u0, w0, p)).ravel()

    def fu(uu):
        return np.array(plant.f(x0, uu, w0, p)).ravel()

    def fw(ww):
        return np.array(plant.f(x0, u0, ww, p)).ravel()

    def hx(xx):
        return np.array(plant.h(xx, u0, w0, p)).ravel()

    def hu(uu):
        return np.array(plant.h(x0, uu, w0, p)).ravel()

    def hw(ww):
        return np.array(plant.h(x0, u0, ww, p)).ravel()

    eps = 1e-5
    for (ad_x, ad_u, ad_w), (gx, gu, gw) in (((lin.A, lin.B, lin.H), (fx, fu, fw)),
                                             ((lin.C, lin.D, lin.Dw), (hx, hu, hw))):
        ad = np.hstack([ad_x, ad_u, ad_w])
        fd = np.hstack([_fd_jacobian(gx, x0, eps * x_typ), _fd_jacobian(gu, u0, eps * u_typ),
                        _fd_jacobian(gw, w0, eps * w_typ)])
        typ = np.r_[x_typ, u_typ, w_typ]
        # in typical units of each input: relative 1e-6 entrywise, where an entry is not
        # negligible (1e-4) against the largest of its row (the output's sensitivity)
        ad_s, err = ad * typ, np.abs(fd - ad) * typ
        row = np.abs(ad_s).max(axis=1, keepdims=True)
        bad = err > 1e-6 * np.maximum(np.abs(ad_s), 1e-4 * row)
        assert not bad.any(), (np.argwhere(bad), ad[bad], fd[bad])
    return lin


def test_jacobians_bouc_wen_sdof():
    plant = _plant(parsed_model("sdof_tmd"))
    lin = _check_jacobians(plant, np.random.default_rng(11))
    # away from rest the hysteresis really shows in A (not the linear values)
    at_rest = linearize(plant)
    k = plant.state_index("floor1.bw")
    assert abs(lin.A[k, 2] - at_rest.A[k, 2]) > 1e-3 * abs(at_rest.A[k, 2])


def test_jacobians_bouc_wen_building(load_text):
    for coordinates in ("interstory", "ground"):
        plant = _bw3(load_text, coordinates)
        assert plant.state_names == [
            "base.z", "floor1.z", "floor2.z", "floor3.z", "top.z", "low.z",
            "base.v", "floor1.v", "floor2.v", "floor3.v", "top.v", "low.v",
            "floor1.bw", "floor2.bw"]
        assert plant.input_names == ["top.torque", "low.force"]
        _check_jacobians(plant, np.random.default_rng(5))


# --------------------------------------------------------------------------- outputs
def test_outputs_by_hand(load_text):
    plant = _bw3(load_text)
    rng = np.random.default_rng(2)
    x = rng.normal(size=plant.n_x) * 0.01
    x[plant.state_index("top.v")] = -0.02  # 20 widths: the screw is back-driven
    u = np.array([3.0, 500.0])
    w = rng.normal(size=plant.n_w) * 100
    y = np.array(plant.h(x, u, w, plant.p0)).ravel()
    xdot = np.array(plant.f(x, u, w, plant.p0)).ravel()
    Y = dict(zip(plant.output_names, y, strict=True))
    z, v, a = x[:6], x[6:12], xdot[6:12]
    chain = {"base": [0], "floor1": [0, 1], "floor2": [0, 1, 2], "floor3": [0, 1, 2, 3]}
    for i, name in enumerate(chain):
        assert Y[f"{name}.drift"] == pytest.approx(z[i])
        assert Y[f"{name}.disp"] == pytest.approx(z[chain[name]].sum())
        assert Y[f"{name}.vel"] == pytest.approx(v[chain[name]].sum())
        assert Y[f"{name}.acc"] == pytest.approx(a[chain[name]].sum() + w[-1])
    n = 2 * math.pi / 0.02  # θ = 2π s/pitch; efficiency 0.9 is a loss
    assert Y["top.stroke"] == pytest.approx(z[4]) and Y["low.stroke"] == pytest.approx(z[5])
    assert Y["top.stroke_velocity"] == pytest.approx(v[4])
    assert Y["top.torque"] == pytest.approx(3.0)
    # Te θ' < 0: the stroke back-drives the machine, F = n Te / η (back-driving efficiency
    # defaults to η)
    assert Y["top.force"] == pytest.approx(3.0 * n / 0.9)
    assert Y["low.force"] == pytest.approx(500.0)
    assert Y["top.power"] == pytest.approx(3.0 * n * v[4])
    assert Y["low.power"] == pytest.approx(500.0 * v[5])
    assert "low.torque" not in Y


def test_torque_outputs_follow_their_dampers(load_text):
    """A passive damper before actuated ones: each torque output is its own damper's input
    (regression: torque outputs were indexed by damper but stored per actuator)."""
    text = BW3.split("[[damper]]")[0] + """
[[damper]]
name = "low"
host = "floor1"
mass = 5.0
stiffness = 300.0

[[damper]]
name = "top"
host = "floor3"
mass = 10.0
stiffness = 400.0
[damper.actuator]
inertia = 0.5
screw_pitch = "20 mm"
screw_efficiency = 0.9

[[damper]]
name = "mid"
host = "floor2"
mass = 5.0
stiffness = 300.0
[damper.actuator]
inertia = 0.3
screw_pitch = "40 mm"
"""
    plant = build_plant(load_text(text))
    assert plant.input_names == ["low.force", "top.torque", "mid.torque"]
    u = np.array([7.0, 3.0, 5.0])
    y = np.array(plant.h(np.zeros(plant.n_x), u, np.zeros(plant.n_w), plant.p0)).ravel()
    Y = dict(zip(plant.output_names, y, strict=True))
    assert "low.torque" not in Y
    assert Y["low.force"] == pytest.approx(7.0)
    assert Y["top.torque"] == pytest.approx(3.0)
    assert Y["mid.torque"] == pytest.approx(5.0)
    # at rest (zero power) the lossy screw transmits n·Te with n = 2π/pitch
    assert Y["top.force"] == pytest.approx(3.0 * 2 * math.pi / 0.02)
    assert Y["mid.force"] == pytest.approx(5.0 * 2 * math.pi / 0.04)


# --------------------------------------------------------------------------- energy
def test_energy_linear_sdof_by_hand():
    plant = _plant(_linear(parsed_model("sdof_tmd")))
    ms, md = MS * KIP_MASS, MD * KIP_MASS
    ks, kd = KS * KIP / INCH, KD * KIP / INCH
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = rng.normal(size=4) * [0.05, 0.3, 0.2, 1.0]
        r = x[:2]
        v = np.array([x[2], x[2] + x[3]])  # velocities relative to the ground
        E_kin, E_pot = (float(e) for e in plant.energy(x, 0, 0, plant.p0)[:2])
        ref = 0.5 * v @ np.diag([ms, md]) @ v + 0.5 * r @ np.diag([ks, kd]) @ r
        assert E_kin + E_pot == pytest.approx(ref, rel=1e-12)
        assert E_kin == pytest.approx(0.5 * v @ np.diag([ms, md]) @ v, rel=1e-12)


def test_energy_rotor_kinetic_energy():
    plant = _plant(_linear(parsed_model("sdof_tmd_rea")))
    J, n = 0.1, 2 * math.pi / 3.3e-3
    ms, md = MS * KIP_MASS, MD * KIP_MASS
    x = np.array([0.01, 0.02, 0.1, -0.3])
    v = np.array([x[2], x[2] + x[3]])
    E_kin = float(plant.energy(x, 0, 0, plant.p0)[0])
    assert E_kin == pytest.approx(0.5 * (ms * v[0] ** 2 + md * v[1] ** 2)
                                  + 0.5 * J * (n * x[3]) ** 2, rel=1e-12)


@pytest.mark.parametrize("which", ["sdof_tmd_rea", "bw3", "bw3-ground"])
def test_power_balance(which, load_text):
    """d(E_kin + E_pot)/dt along f = P_wind + P_ground + P_actuator − P_viscous − P_hyst
    − P_screw (bw3 has a screw of efficiency 0.9)."""
    plant = _plant(parsed_model(which)) if which.startswith("sdof") else _bw3(
        load_text, "ground" if which.endswith("ground") else "interstory")
    rng = np.random.default_rng(8)
    x = rng.normal(size=plant.n_x) * 0.02
    u = rng.normal(size=plant.n_u) * plant.input_scale
    w = rng.normal(size=plant.n_w) * plant.disturbance_scale * 5

    def E(xx):
        out = plant.energy(xx, u, w, plant.p0)
        return float(out[0]) + float(out[1])

    xdot = np.array(plant.f(x, u, w, plant.p0)).ravel()
    h = 1e-6
    dEdt = (E(x + h * xdot) - E(x - h * xdot)) / (2 * h)
    _, _, Pw, Pg, Pa, Pv, Ph, Ps = (float(e) for e in plant.energy(x, u, w, plant.p0))
    rhs = Pw + Pg + Pa - Pv - Ph - Ps
    assert Ps >= 0 and (Ps > 1e-3 * abs(Pa)) == which.startswith("bw3")
    assert dEdt == pytest.approx(rhs, rel=1e-6, abs=1e-9 * max(abs(Pw), abs(Pv), abs(Pa)))


# --------------------------------------------------------------------------- property
N_EXAMPLES = int(os.environ.get("REATOOL_HYPOTHESIS_EXAMPLES", "20"))


@st.composite
def buildings(draw):
    """Random buildings as dicts (units m, kN, s: masses in tonnes)."""
    n_st = draw(st.integers(1, 4))
    pos = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False))  # noqa: E731

    def level(m_lo, m_hi, k_lo, k_hi, hyst):
        m, k = pos(m_lo, m_hi), pos(k_lo, k_hi)
        c = 2 * pos(0.01, 0.2) * math.sqrt(k * m)
        t = {"mass": m, "damping": c, "stiffness": k}
        if hyst and draw(st.booleans()):
            beta = pos(0.0, 0.5)  # gamma > -beta: the bounded Bouc–Wen region
            t["hysteresis"] = {"alpha": pos(0.05, 1.0), "A": pos(0.5, 1.5),
                               "beta": beta, "gamma": pos(max(-0.2, 0.01 - beta), 0.5),
                               "n": pos(1.0, 3.0), "yield_displacement": pos(0.005, 0.05)}
        return t

    data = {"units": {"length": "m", "force": "kN", "time": "s"},
            "story": [level(10, 500, 1e3, 1e5, True) for _ in range(n_st)]}
    hosts = [f"floor{i + 1}" for i in range(n_st)]
    if draw(st.booleans()):
        data["base"] = level(10, 500, 10, 1e3, False)
        hosts.append("base")
    dampers = []
    for i in range(draw(st.integers(1, 3))):
        d = level(0.5, 30, 1, 1e3, False)
        d["name"] = f"d{i}"
        d["host"] = draw(st.sampled_from(hosts))
        if draw(st.booleans()):
            d["actuator"] = {"inertia": pos(1e-3, 1.0), "damping": pos(0.0, 0.1),
                             "screw_pitch": f"{pos(5.0, 50.0)} mm",
                             "screw_efficiency": pos(0.5, 1.0)}
        dampers.append(d)
    data["damper"] = dampers
    return data


@settings(max_examples=N_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(buildings())
def test_random_buildings_passive_stable_and_coordinate_free(data):
    data["coordinates"] = "interstory"
    pi = _plant(data)
    data["coordinates"] = "ground"
    pg = _plant(data)
    li, lg = linearize(pi), linearize(pg)
    nh = sum("hysteresis" in s for s in data["story"])
    for lin in (li, lg):
        lam = np.linalg.eigvals(lin.A)
        tiny = np.abs(lam) < 1e-9 * np.abs(lin.A).max()
        # the Bouc–Wen variables linearised at rest are pure integrators, nothing else is
        assert tiny.sum() == nh
        assert np.all(lam[~tiny].real < 0), lam
    ai = np.linalg.eigvals(li.A)
    ag = np.linalg.eigvals(lg.A)
    scale = np.abs(ai).max()
    np.testing.assert_allclose(np.sort(np.abs(ai)), np.sort(np.abs(ag)), atol=1e-9 * scale,
                               rtol=1e-8)
    np.testing.assert_allclose(np.sort(ai.real), np.sort(ag.real), atol=1e-9 * scale,
                               rtol=1e-8)
    mi, mg = modal_analysis(li), modal_analysis(lg)
    np.testing.assert_allclose(mi.frequencies_hz, mg.frequencies_hz, rtol=1e-7)
    # same transfer function from the top wind to the top displacement
    top = pi.output_names.index(f"floor{len(data['story'])}.disp")
    assert top == pg.output_names.index(f"floor{len(data['story'])}.disp")
    wi = len(li.disturbance_names) - 2
    om = 0.7 * np.sqrt(scale)
    n = li.A.shape[0]
    gi = li.C[top] @ np.linalg.solve(1j * om * np.eye(n) - li.A, li.H[:, wi])
    gg = lg.C[top] @ np.linalg.solve(1j * om * np.eye(n) - lg.A, lg.H[:, wi])
    assert abs(gi - gg) <= 1e-7 * abs(gi)


def test_an_overdamped_story_is_one_mode_with_its_damping_ratio():
    """m = 1, c = 10, k = 1: ωn = 1 rad/s and ζ = c / (2√(km)) = 5 (closed form)."""
    from reatool.dynamics import build_plant, linearize, modal_analysis
    from reatool.model import model_from_dict

    m = model_from_dict({"story": [{"mass": 1.0, "damping": 10.0, "stiffness": 1.0}]})
    modes = modal_analysis(linearize(build_plant(m)))
    assert modes.frequencies_hz == pytest.approx([1 / (2 * np.pi)], rel=1e-9)
    assert modes.damping_ratios == pytest.approx([5.0], rel=1e-9)
