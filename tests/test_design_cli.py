"""``reatool design``: gains and surfaces against the seed's anchors (Ex. 5.1, 6.1, 10.1),
scipy's Riccati solutions and eigenvalues of a hand-built SDOF model; bad options exit 2;
the study kind ``sliding``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from reatool.cli import main
from reatool.control.registry import make_controller
from reatool.control.sliding import SlidingController
from reatool.dynamics import build_plant
from reatool.errors import InputError
from reatool.model import load_model

MODELS = Path(__file__).resolve().parent.parent / "models"
TMD = str(MODELS / "sdof_tmd.toml")
REA = str(MODELS / "sdof_tmd_rea.toml")
MS, CS, KS, MD, CD, KD = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73  # kip, in, s
K_EX51 = [-128.0780, 1.8746, 37.5252, 5.8866]
K_EX101 = [-108.2373, 3.1268, 82.6489, 4.9192]
S_PP = np.array([8.4465, 3.0023, 252.6342, 5.4442])  # Ex. 6.1, poles {-1, -2, -3}
S_QM = np.array([-16.4580, 0.4905, 13.2634, 0.7506])  # Ex. 6.1, Q = diag(2000, 1, 1, 1)
PSI_PP = np.array([-247.1900, -0.4162, 3.5027, 2.9695])  # the seed's S A for S_PP
PSI_REA = np.array([26.0162, 0.4202, 34.0752, -0.9640])  # Ex. 10.1, S A (QM), its scale
KIPIN = 4448.2216152605 * 0.0254  # N*m


def sdof(actuator: bool = False):
    """States [zs, zd, zs', zd'] (kip, in, s); input the damper force (kip), or with the
    Ex. 10.1 actuator the motor torque Te (kip*in): u = n (Te - J theta'' - B theta'),
    theta = n zd, so the damper equation gains J n^2 zd'' + B n^2 zd' and the structure's
    the reaction."""
    J = B_rot = n = 0.0
    if actuator:
        J = 0.1 / KIPIN  # kip*in*s^2
        B_rot = 5.34e-4 / KIPIN  # kip*in*s
        n = 2 * np.pi / (3.3e-3 / 0.0254)  # rad/in
    # M q'' + C q' + K q = G u, q = [zs, zd]
    M = np.array([[MS, -J * n**2], [MD, MD + J * n**2]])
    Cm = np.array([[CS, -CD - B_rot * n**2], [0.0, CD + B_rot * n**2]])
    Km = np.array([[KS, -KD], [0.0, KD]])
    G = np.array([[-1.0], [1.0]]) * (n if actuator else 1.0)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ Km, -Mi @ Cm]])
    B = np.vstack([np.zeros((2, 1)), Mi @ G])
    return A, B


def design_json(capsys, *argv):
    rc = main(["design", *argv, "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    return json.loads(out)


def poles(rep):
    return np.array([complex(re, im) for re, im in rep["closed_loop_poles"]])


def same(a, b, tol=1e-6):
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    d = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(d)
    return len(a) == len(b) and bool(np.all(d[i, j] <= tol * np.maximum(1, np.abs(b[j]))))


def test_hand_built_model_is_design_md():
    A, B = sdof()
    np.testing.assert_allclose(B.ravel(), [0, 0, -1 / MS, 1 / MD + 1 / MS], rtol=1e-14)


@pytest.mark.parametrize("model,actuator,anchor", [(TMD, False, K_EX51),
                                                   (REA, True, K_EX101)])
def test_lqr_gain_and_poles(capsys, model, actuator, anchor):
    rep = design_json(capsys, model, "--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0.1")
    assert rep["controller"] == "lqr"
    assert rep["states"] == ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]
    assert rep["file_units"]["units"]["state"] == ["in", "in", "in/s", "in/s"]
    assert rep["file_units"]["units"]["input"] == ["kip*in" if actuator else "kip"]
    K = np.array(rep["file_units"]["gain"])
    np.testing.assert_allclose(K, [anchor], rtol=1e-4)  # seed Ex. 5.1 / 10.1
    A, B = sdof(actuator)
    P = sla.solve_continuous_are(A, B, np.diag([2000.0, 1, 1, 1]), np.array([[0.1]]))
    np.testing.assert_allclose(K, B.T @ P / 0.1, rtol=1e-7)
    assert same(poles(rep), np.linalg.eigvals(A - B @ K))


def test_sampled_lqr_is_the_dare_design(capsys):
    T = 0.1
    rep = design_json(capsys, TMD, "--controller", "lqr", "--Q", "2000,1,1,1", "--R",
                      "0.1", "--sample-time", str(T))
    A, B = sdof()
    E = sla.expm(np.block([[A, B], [np.zeros((1, 5))]]) * T)
    Ad, Bd = E[:4, :4], E[:4, 4:]
    Q, R = np.diag([2000.0, 1, 1, 1]), np.array([[0.1]])
    P = sla.solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(rep["file_units"]["gain"], K, rtol=1e-7)
    z = np.linalg.eigvals(Ad - Bd @ K)
    assert same([complex(*p) for p in rep["discrete_poles"]], z)
    assert same(poles(rep), np.log(z) / T)
    # the MPC's unconstrained gain (terminal weight = DARE) is the same
    rep2 = design_json(capsys, TMD, "--controller", "mpc", "--Q", "2000,1,1,1", "--R",
                       "0.1", "--sample-time", str(T), "--horizon", "10")
    np.testing.assert_allclose(rep2["file_units"]["gain"], K, rtol=1e-7)


def test_full_matrix_weight(capsys):
    Q = np.diag([2000.0, 1, 1, 1])
    Q[0, 2] = Q[2, 0] = 3.0
    rep = design_json(capsys, TMD, "--controller", "lqr", "--Q",
                      ",".join(str(v) for v in Q.ravel()), "--R", "0.1")
    A, B = sdof()
    P = sla.solve_continuous_are(A, B, Q, np.array([[0.1]]))
    np.testing.assert_allclose(rep["file_units"]["gain"], B.T @ P / 0.1, rtol=1e-7)


def test_proportional(capsys):
    rep = design_json(capsys, TMD, "--controller", "proportional", "--output",
                      "floor1.disp", "--gain", "15")
    np.testing.assert_allclose(rep["file_units"]["gain"], [[-15.0, 0, 0, 0]], atol=1e-12)
    A, B = sdof()
    C = np.array([[1.0, 0, 0, 0]])
    assert same(poles(rep), np.linalg.eigvals(A + 15.0 * B @ C))
    rep = design_json(capsys, TMD, "--controller", "proportional", "--output",
                      "floor1.disp", "--gain", "15", "--sample-time", "0.1")
    E = sla.expm(np.block([[A, B], [np.zeros((1, 5))]]) * 0.1)
    z = np.linalg.eigvals(E[:4, :4] + 15.0 * E[:4, 4:] @ C)
    assert same(poles(rep), np.log(z) / 0.1)


def test_feedforward_leaves_the_poles(capsys):
    rep = design_json(capsys, TMD, "--controller", "feedforward", "--gain", "0.12")
    np.testing.assert_allclose(rep["file_units"]["gain"], np.zeros((1, 4)))
    assert rep["file_units"]["feedforward_gain"] == [[pytest.approx(0.12)]]
    A, _ = sdof()
    assert same(poles(rep), np.linalg.eigvals(A))


def _unit(v):
    v = np.asarray(v, float).ravel()
    return v / np.linalg.norm(v) * np.sign(v[np.argmax(np.abs(v))])


def _sliding_motion(A, B, S):
    """Eigenvalues of the motion on S x = 0 with the equivalent control, in a basis of
    the null space of S (no regular form)."""
    S = np.atleast_2d(S)
    N = sla.null_space(S)
    Aeq = A - B @ np.linalg.solve(S @ B, S @ A)
    return np.linalg.eigvals(np.linalg.pinv(N) @ Aeq @ N)


def test_sliding_pole_placement(capsys):
    rep = design_json(capsys, TMD, "--controller", "sliding", "--poles=-1,-2,-3")
    S = np.array(rep["file_units"]["surface"])
    np.testing.assert_allclose(_unit(S), _unit(S_PP), atol=2e-5)
    # at the seed's own scale, so are S A and (S B)^-1
    np.testing.assert_allclose(S.ravel(), S_PP, rtol=2e-4)
    np.testing.assert_allclose(np.array(rep["file_units"]["SA"]).ravel(), PSI_PP, rtol=3e-4,
                               atol=1e-4)
    assert 1 / rep["file_units"]["SB"][0][0] == pytest.approx(4.1568, rel=1e-4)
    A, B = sdof()
    np.testing.assert_allclose(rep["file_units"]["SA"], S @ A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rep["file_units"]["SB"], S @ B, rtol=1e-9)
    assert same(poles(rep), [-1, -2, -3])
    assert same(poles(rep), _sliding_motion(A, B, S))


@pytest.mark.parametrize("model,actuator", [(TMD, False), (REA, True)])
def test_sliding_quadratic(capsys, model, actuator):
    rep = design_json(capsys, model, "--controller", "sliding", "--method", "quadratic",
                      "--Q", "2000,1,1,1")
    S = np.array(rep["file_units"]["surface"])
    A, B = sdof(actuator)
    if actuator:  # the seed prints S A of Ex. 10.1 (at another scale)
        np.testing.assert_allclose(_unit(rep["file_units"]["SA"]), _unit(PSI_REA), atol=3e-4)
    else:
        np.testing.assert_allclose(_unit(S), _unit(S_QM), atol=2e-5)
    assert same(poles(rep), _sliding_motion(A, B, S))
    # the equivalent control: the sliding poles and one zero (sigma held, not driven)
    eq = np.array([complex(*p) for p in rep["equivalent_control_poles"]])
    assert np.sum(np.abs(eq) < 1e-8) == 1 and same(eq[np.abs(eq) >= 1e-8], poles(rep))


@pytest.mark.parametrize("argv,key", [
    (["--controller", "lqr", "--Q", "2000,1,1", "--R", "0.1"], "--Q"),
    (["--controller", "lqr", "--Q", "2000,1,1,1"], "--R"),
    (["--controller", "lqr", "--Q", "2000,1,x,1", "--R", "0.1"], "--Q"),
    (["--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0"], "--R"),
    (["--controller", "proportional", "--output", "nope", "--gain", "1"], "--output"),
    (["--controller", "proportional", "--output", "tmd.force", "--gain", "1"], "--output"),
    (["--controller", "sliding", "--poles=-1,-2"], "--poles"),
    (["--controller", "sliding", "--poles=-1,2,-3"], "--poles"),
    (["--controller", "sliding", "--method", "quadratic", "--Q", "1,1"], "--Q"),
    (["--controller", "sliding", "--poles=-1,-2,-3", "--sample-time", "0.1"],
     "--sample-time"),
    (["--controller", "mpc", "--Q", "2000,1,1,1", "--R", "0.1"], "--sample-time"),
    (["--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0.1", "--gain", "3"], "--gain"),
    (["--controller", "frob"], "--controller"),
])
def test_bad_options_exit_2_with_one_line(capsys, argv, key):
    try:
        rc = main(["design", TMD, *argv])
    except SystemExit as exc:  # argparse usage errors
        rc = exc.code
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert key in err
    assert "Traceback" not in err


def test_text_output(capsys):
    assert main(["design", TMD, "--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "-128.078" in out and "closed-loop poles" in out


def test_study_kind_sliding():
    plant = build_plant(load_model(TMD))
    c = make_controller({"name": "SM", "kind": "sliding", "method": "quadratic",
                         "Q": {"floor1.z": 2000, "default": 1}, "gain_margin": 2.0,
                         "boundary_layer": 0.01, "force_limit": 37.0}, plant)
    assert isinstance(c, SlidingController)
    assert c.gain_margin == 2.0 and c.force_limit == pytest.approx(37.0 * 4448.2216152605)
    s = plant.measured_state_scale
    np.testing.assert_allclose(c.Q, np.diag([2000.0, 1, 1, 1]) / np.outer(s, s), rtol=1e-12)
    c = make_controller({"name": "SM", "kind": "sliding", "poles": [-1, [-2, 1], [-2, -1]]},
                        plant)
    np.testing.assert_allclose(np.sort_complex(c.poles), [-2 - 1j, -2 + 1j, -1])
    for bad, key in (({"method": "quadratic"}, "controller.SM.Q"),
                     ({"poles": [-1, -2, -3], "Q": [1, 1, 1, 1]}, "controller.SM.Q"),
                     ({"poles": "x"}, "controller.SM.poles"),
                     ({"poles": [-1, -2, -3], "gain_margin": 0.5}, "controller.SM.gain_margin"),
                     ({"poles": [-1, -2, -3], "method": "lqr"}, "controller.SM.method")):
        with pytest.raises(InputError) as exc:
            make_controller({"name": "SM", "kind": "sliding", **bad}, plant, file="s.toml")
        assert exc.value.key == key


def test_json_is_si_with_file_units_beside(capsys):
    """Like every --json, design's is SI; the file-unit values sit under file_units."""
    rep = design_json(capsys, TMD, "--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0.1")
    kip, inch = 4448.2216152605, 0.0254
    np.testing.assert_allclose(rep["gain"], [np.array(K_EX51) * kip / inch], rtol=1e-4)
    A, B = sdof()
    P = sla.solve_continuous_are(A, B, np.diag([2000.0, 1, 1, 1]), np.array([[0.1]]))
    np.testing.assert_allclose(rep["gain"], B.T @ P / 0.1 * kip / inch, rtol=1e-7)
    assert rep["units"]["state"] == ["m", "m", "m/s", "m/s"]
    assert rep["units"]["input"] == ["N"]
    assert rep["file_units"]["units"]["state"] == ["in", "in", "in/s", "in/s"]
    assert "si" not in rep
    rep = design_json(capsys, TMD, "--controller", "sliding", "--poles=-1,-2,-3")
    S = np.array(rep["surface"])          # the designed surface, SI states
    np.testing.assert_allclose(_unit(S * inch), _unit(S_PP),
                               atol=2e-5)
    rep = design_json(capsys, TMD, "--controller", "feedforward", "--gain", "0.12")
    assert rep["feedforward_gain"] == [[pytest.approx(0.12)]]   # N per N = kip per kip


def test_weights_by_name(capsys):
    by_list = design_json(capsys, TMD, "--controller", "lqr", "--Q", "2000,1,1,1",
                          "--R", "0.1")
    by_name = design_json(capsys, TMD, "--controller", "lqr", "--Q",
                          "floor1.z=2000,default=1", "--R", "tmd.force=0.1")
    np.testing.assert_allclose(by_name["gain"], by_list["gain"], rtol=1e-12)
    for bad in ("floor9.z=1,default=1", "floor1.z=x", "floor1.z=1,floor1.z=2", "=3"):
        rc = main(["design", TMD, "--controller", "lqr", "--Q", bad, "--R", "0.1"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and "--Q" in err, (bad, err)
