"""2-quadrant generation mode (reatool.control.generation) and its study kind: the power
sign at the sample instants (plant outputs evaluated here), closed-loop runs, the safety
hand-over against an LQR gain from scipy, and the Ex. 10.1 study against Table 10.1."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool.control.base import DesignContext
from reatool.control.generation import Generation, SafetyMonitor
from reatool.control.lqr import LQRController
from reatool.control.registry import make_controller
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import InputError
from reatool.excitation import Wind
from reatool.model import model_from_dict
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions
from reatool.study import load_study, run_study, study_from_dict

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
IN = 0.0254
KIP = 4448.2216152605
KIPIN = KIP * IN


def linear_plant(name: str):
    """The model without its Bouc–Wen table (the seed's linear model)."""
    data = tomllib.loads((MODELS / name).read_text())
    for st in data["story"]:
        st.pop("hysteresis", None)
    return build_plant(model_from_dict(data, source=str(MODELS / name)))


@pytest.fixture(scope="module")
def rea():
    return linear_plant("sdof_tmd_rea.toml")


@pytest.fixture(scope="module")
def tmd():
    return linear_plant("sdof_tmd.toml")


def designed(c, plant, Ts=0.01):
    c.design(DesignContext(plant=plant, linear=mechanical(linearize(plant)), sample_time=Ts,
                           dt=0.01))
    return c


def _power_at(plant, x, u):
    y = np.array(plant.h(x, u, np.zeros(plant.n_w), plant.p0)).ravel()
    return y[plant.output_index("tmd.power")], y[plant.output_index("tmd.stroke_velocity")]


@pytest.mark.parametrize("which", ["rea", "tmd"])
def test_power_is_never_positive_where_the_command_is_decided(which, request):
    plant = request.getfixturevalue(which)
    cmd = 3.0 * (KIPIN if which == "rea" else KIP)
    c = designed(Generation(cmd, name="GEN"), plant)
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = rng.normal(size=plant.n_x) * np.array([0.02, 0.3, 0.03, 0.5])
        u = np.asarray(c.law(x, np.zeros(plant.n_w), np.zeros(0), 0.0)[0]).ravel()
        p, sv = _power_at(plant, x, u)
        # the plant's own power output, at the state the sign was decided from
        assert p <= 0.0
        assert abs(u[0]) == pytest.approx(cmd)
        assert np.sign(u[0]) == -np.sign(sv)
        # the symbolic law gives the same command
        import casadi as ca

        us = np.array(c.law(ca.DM(x), ca.DM.zeros(plant.n_w), ca.DM.zeros(0), 0.0)[0]).ravel()
        np.testing.assert_allclose(us, u, rtol=0, atol=0)


def test_band_smooths_and_keeps_the_sign(rea):
    band = 0.01  # m/s
    c = designed(Generation(2.0, band=band, name="GEN"), rea)
    for sv in (-0.03, -0.004, 0.0, 0.002, 0.5):
        x = np.array([0.01, 0.0, 0.02, sv])  # stroke velocity = tmd.v (interstory)
        u = float(np.asarray(c.law(x, None, np.zeros(0), 0.0)[0]).ravel()[0])
        assert u == pytest.approx(-2.0 * np.clip(sv / band, -1, 1), abs=1e-15)
        assert _power_at(rea, x, [u])[0] <= 0.0


def _wind(p_kip=9.75):
    return [Wind(amplitude=p_kip * KIP, frequency=1.0)]


@pytest.mark.parametrize("which,cmd", [("rea", 3.0 * KIPIN), ("tmd", 3.0 * KIP)])
def test_run_with_sample_time_dt_never_motors_at_a_step(which, cmd, request):
    """With sample_time = dt every recorded step (its start) is a sample instant: there
    the power is -command·|stroke velocity| <= 0.  (Between steps nothing is claimed.)"""
    plant = request.getfixturevalue(which)
    opt = RunOptions(duration=30.0, dt=0.01, sample_time=0.01)
    res = simulate(plant, Generation(cmd, name="GEN"), _wind(), opt, nonlinear=False)
    p = res.y[:, res.output_names.index("tmd.power")]
    sv = res.y[:, res.output_names.index("tmd.stroke_velocity")]
    assert np.abs(p).max() > 0
    assert np.all(p <= 1e-9 * np.abs(p).max())
    # exactly: p = -cmd_force |sv| (force = n Te with an actuator)
    f = res.y[:, res.output_names.index("tmd.force")]
    np.testing.assert_allclose(p, f * sv, rtol=1e-9, atol=1e-12 * np.abs(p).max())
    assert np.all(f * sv <= 1e-9 * np.abs(p).max())
    # the energy recovered: the actuator work is negative
    assert np.trapezoid(p, res.t) < 0


def test_held_command_never_motors_within_a_hold(rea):
    """Held over 0.1 s (10 steps), the command's sign is set by the 2-quadrant drive at
    every integration stage: the power is <= 0 at every step, not only at the samples,
    the integrated actuator work never increases, and the energy balance still closes."""
    from reatool.analysis import energy_balance

    opt = RunOptions(duration=30.0, dt=0.01, sample_time=0.1)
    res = simulate(rea, Generation(3.0 * KIPIN, name="GEN"), _wind(), opt, nonlinear=False)
    p = res.y[:, res.output_names.index("tmd.power")]
    assert np.abs(p).max() > 0
    assert np.all(p <= 1e-12 * np.abs(p).max())
    work = res.work[:, 2]  # cumulative actuator work on the structure [J]
    assert np.all(np.diff(work) <= 1e-12 * np.abs(work).max())
    assert work[-1] < 0  # it generated
    eb = energy_balance(res, rea)
    assert abs(eb.residual) < 1e-3


def test_seed_ex10_2_command_only_generates(rea):
    """The seed's 5.65 kN·m through the 3.3 mm screw locks the damper; held or not, the
    drive only brakes: the actuator's integrated work never increases."""
    opt = RunOptions(duration=10.0, dt=0.01, sample_time=0.01)
    res = simulate(rea, Generation(5650.0, name="GEN"), _wind(), opt, nonlinear=False)
    work = res.work[:, 2]
    assert np.all(np.diff(work) <= 1e-9 * max(1.0, np.abs(work).max()))


def _lqr_gain_file(A, B, Q, R):
    P = sla.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(np.atleast_2d(R), B.T @ P)


def test_safety_monitor_hands_over_to_the_lqr(rea):
    limit = 1.0 * IN
    Q_file = np.diag([2000.0, 1, 1, 1])
    sx = rea.measured_state_scale
    su = rea.input_scale
    lq = LQRController(np.diag(1 / sx) @ Q_file @ np.diag(1 / sx),
                       np.array([[0.1 / su[0] ** 2]]))
    gen = Generation(3.0 * KIPIN, name="GEN", safety=SafetyMonitor("floor1.disp", limit, lq))
    opt = RunOptions(duration=20.0, dt=0.01, sample_time=0.01)
    res = simulate(rea, gen, _wind(), opt, nonlinear=False)
    assert gen.symbolic and res.info["engine"] in ("vm", "blas", "compiled")  # CasADi law
    lin = mechanical(linearize(rea))
    Af = lin.A * sx[None, :] / sx[:, None]
    Bf = lin.B * su[None, :] / sx[:, None]
    K_file = _lqr_gain_file(Af, Bf, Q_file, np.array([[0.1]]))
    np.testing.assert_allclose(K_file, [[-108.2373, 3.1268, 82.6489, 4.9192]], rtol=1e-4)
    xf = res.x[:, :4] / sx[None, :]
    u_lq = -(xf @ K_file.T).ravel() * su[0]
    disp = res.y[:, res.output_names.index("floor1.disp")]
    sv = res.y[:, res.output_names.index("tmd.stroke_velocity")]
    over = np.abs(disp) > limit
    assert 0 < over.sum() < over.size  # both modes occur
    np.testing.assert_allclose(res.u[over, 0], u_lq[over], rtol=1e-6, atol=1e-9)
    # generating: the command's magnitude against the stroke velocity; the drive's sign
    # is regularised below the velocity the command stops in two steps (v_b = 2 u g dt)
    g = abs(float(lin.B[lin.state_names.index("tmd.v"), 0]))
    vb = 2 * 3.0 * KIPIN * g * 0.01
    expect = -3.0 * KIPIN * np.clip(sv / vb, -1, 1)
    np.testing.assert_allclose(res.u[~over, 0], expect[~over], rtol=1e-9,
                               atol=1e-9 * 3.0 * KIPIN)
    fast = ~over & (np.abs(sv) > vb)
    assert 0 < fast.sum() < (~over).sum()  # full command while moving, braking near rest
    # the Python loop over the samples agrees (a drive rule: no matrix form; reached by
    # the former path value only)
    with pytest.warns(DeprecationWarning):
        res2 = simulate(rea, gen, _wind(), opt, nonlinear=False, path="stepping")
    np.testing.assert_allclose(res2.u, res.u, rtol=1e-9, atol=1e-9 * np.abs(res.u).max())


STUDY = {
    "model": str(MODELS / "sdof_tmd_rea.toml"),
    "hysteresis": False, "nonlinear": False, "duration": 10.0, "dt": 0.01,
    "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
    "controller": [
        {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1},
        {"name": "GEN", "kind": "generation", "command": "5.65 kN*m",
         "safety": {"output": "floor1.disp", "limit": 1.5, "controller": "LQ"}},
    ],
}


def _write(tmp_path, data) -> Path:
    def val(v):
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(val(e) for e in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(e)}" for k, e in v.items()) + " }"
        return repr(v)

    lines = [f"{k} = {val(v)}" for k, v in data.items() if not isinstance(v, list)
             or not v or not isinstance(v[0], dict)]
    for k, v in data.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            for tab in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {val(e)}" for kk, e in tab.items()]
    p = tmp_path / "study.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_study_kind_generation_with_safety_by_name(tmp_path):
    study = load_study(_write(tmp_path, STUDY))
    gen = study.controller("GEN")
    assert isinstance(gen, Generation)
    assert gen.command[0] == pytest.approx(5650.0)  # N*m
    assert gen.safety.limit == pytest.approx(1.5 * IN)
    assert gen.safety.controller.kind == "lqr"
    runs = run_study(study)
    res = runs[1].result
    p = res.y[:, res.output_names.index("tmd.power")]
    disp = res.y[:, res.output_names.index("floor1.disp")]
    gen_steps = np.abs(disp) <= 1.5 * IN
    assert np.all(p[gen_steps] <= 1e-9 * np.abs(p).max())


@pytest.mark.parametrize("change,key", [
    ({"command": -1.0}, "controller.GEN.command"),
    ({"safety": {"output": "floor1.disp", "limit": 1.5, "controller": "nope"}},
     "controller.GEN.safety.controller"),
    ({"safety": {"output": "floor1.acc", "limit": 1.5, "controller": "LQ"}},
     "controller.GEN.safety.output"),
    ({"safety": {"output": "floor1.disp", "limit": -1, "controller": "LQ"}},
     "controller.GEN.safety.limit"),
    ({"safety": {"output": "floor1.disp", "limit": 1, "controller": "GEN"}},
     "controller.GEN.safety.controller"),
    ({"safety": {"output": "floor1.disp", "limit": 1, "controller": "M"}},
     "controller.GEN.safety.controller"),
    ({"colour": 1}, "controller.GEN.colour"),
])
def test_bad_generation_tables(tmp_path, change, key):
    data = copy.deepcopy(STUDY)
    data["controller"].append({"name": "M", "kind": "mpc", "Q": [1, 1, 1, 1], "R": 1.0})
    data["controller"][1].update(change)
    with pytest.raises(InputError) as exc:
        load_study(_write(tmp_path, data))
    assert exc.value.key == key
    assert str(tmp_path / "study.toml") in str(exc.value)


def test_inline_safety_controller_without_a_file(rea):
    table = {"name": "GEN", "kind": "generation", "command": 3.0,
             "safety": {"output": "floor1.disp", "limit": 1.0,
                        "controller": {"kind": "proportional", "output": "floor1.disp",
                                       "gain": 15}}}
    c = make_controller(table, rea)
    assert c.safety.controller.kind == "proportional"
    with pytest.raises(InputError):
        bad = copy.deepcopy(table)
        bad["safety"]["controller"] = "LQ"  # a name, but no study to look it up in
        make_controller(bad, rea)
    # a study given as a dict: the name is looked up among its own controller tables
    # (before, the study file was read again, and a study without a file could not do it)
    st = study_from_dict(copy.deepcopy(STUDY))
    assert st.controller("GEN").safety.controller.kind == "lqr"
    bad = copy.deepcopy(STUDY)
    bad["controller"][1]["safety"]["controller"] = "LQR"
    with pytest.raises(InputError, match="no controller named 'LQR'"):
        study_from_dict(bad)


def test_ex10_1_study_against_table_10_1():
    """Seed Table 10.1: P and LQ reproduce (sample time 0.01 s; at the Ex. 4.1 Tm = 0.1 s
    the LQ loop with the actuator's fast pole at -37/s is unstable); the passive and
    sliding rows do not (see studies/README.md)."""
    study = load_study(ROOT / "studies" / "ex10_1_rea.toml")
    runs = {r.name: r for r in run_study(study, controllers=["P", "LQ"])}
    ref = study.reference
    for name, tol in (("P", 0.04), ("LQ", 0.005)):
        for metric in ("floor1.disp.peak", "tmd.stroke.peak", "tmd.torque.peak"):
            value = runs[name].metrics.value(metric)
            assert value == pytest.approx(ref[name][metric], rel=tol), (name, metric)
