"""The ball screw's efficiency as a loss.

Anchors: the natural frequencies of the hand-assembled SDOF + TMD with the rotor's
reflected inertia J n², n = 2π/pitch (scipy's eigenvalues); the closed form of the loss of
a motoring-only run, (1 − η) ∫ Te θ' dt; a run at η = 1 with the gain scaled by η, which
transmits the same force (η n Te) and so moves the building the same way.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.analysis.energy import energy_balance, result_energy
from reatool.dynamics import build_plant, linearize, modal_analysis
from reatool.errors import InputError
from reatool.model import model_from_dict
from reatool.model.table import read_toml
from reatool.simulation import ClosedLoop
from reatool.study import run_study, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
KIP, INCH = 4448.2216152605, 0.0254
KIP_MASS = KIP / INCH  # kip·s²/in in kg


def _data(efficiency: float, **actuator) -> dict:
    data = read_toml(ROOT / "models" / "sdof_tmd_rea.toml")
    data["story"][0].pop("hysteresis")
    data["damper"][0]["actuator"].update(screw_efficiency=efficiency, **actuator)
    return data


def _plant(efficiency: float, **actuator):
    return build_plant(model_from_dict(copy.deepcopy(_data(efficiency, **actuator))))


def test_efficiency_leaves_every_natural_frequency_unchanged():
    f1 = modal_analysis(linearize(_plant(1.0))).frequencies_hz
    f9 = modal_analysis(linearize(_plant(0.9))).frequencies_hz
    np.testing.assert_allclose(f9, f1, rtol=1e-12, atol=0)
    # against the hand-assembled model: the damper sees md + J n² and cd + B n² with
    # n = 2π/pitch (|λ|/2π of the first-order system, the frequencies modal_analysis gives)
    n = 2 * math.pi / 3.3e-3
    ms, md = 104.0 * KIP_MASS, 2.08 * KIP_MASS
    cs, cd, ks, kd = (v * KIP / INCH for v in (2.08, 0.137, 104.0, 1.73))
    M = np.array([[ms + md, md], [md, md + 0.1 * n ** 2]])  # [zs, zd], zd relative
    C = np.diag([cs, cd + 5.34e-4 * n ** 2])
    K = np.diag([ks, kd])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    lam = sla.eigvals(A)
    ref = np.sort(np.abs(lam[lam.imag > 0])) / (2 * np.pi)
    np.testing.assert_allclose(f9, ref, rtol=1e-10)
    # the seed's reading shortens the lead instead: other modes
    fs = modal_analysis(linearize(_plant(0.9, screw_model="ratio"))).frequencies_hz
    assert np.abs(fs / f1 - 1).max() > 5e-3


def test_transmitted_force_motoring_and_back_driven():
    pl = _plant(0.9, backdrive_efficiency=0.8)
    n = 2 * math.pi / 3.3e-3
    y = {}
    for v in (0.05, -0.05):  # 50 widths of the smoothing
        x = np.array([0.0, 0.0, 0.0, v])
        out = np.array(pl.h(x, [100.0], np.zeros(pl.n_w), pl.p0)).ravel()
        y[v] = dict(zip(pl.output_names, out, strict=True))
        e = [float(q) for q in pl.energy(x, [100.0], np.zeros(pl.n_w), pl.p0)]
        # the drive's power is Te θ', the screw loses the rest of what it transmits
        assert e[4] == pytest.approx(100.0 * n * v, rel=1e-12)
        assert e[7] == pytest.approx(e[4] - y[v]["tmd.force"] * v, rel=1e-9)
        assert e[7] > 0
    assert y[0.05]["tmd.force"] == pytest.approx(0.9 * n * 100.0, rel=1e-12)
    assert y[-0.05]["tmd.force"] == pytest.approx(n * 100.0 / 0.8, rel=1e-12)
    assert y[0.05]["tmd.power"] == pytest.approx(n * 100.0 * 0.05, rel=1e-12)


def test_the_transition_is_differentiable_and_never_generates():
    pl = _plant(0.9)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    F = pl.h(x, u, ca.DM.zeros(pl.n_w), pl.p0)[pl.output_index("tmd.force")]
    dF = ca.Function("dF", [x, u], [ca.jacobian(F, x)[3], F])
    v = np.linspace(-5e-3, 5e-3, 2001)
    for te in (50.0, -50.0):
        d = np.array([float(dF([0, 0, 0, vi], te)[0]) for vi in v])
        assert np.all(np.isfinite(d)) and np.abs(np.diff(d)).max() < 5e-2 * np.abs(d).max()
        loss = [float(pl.energy([0, 0, 0, vi], [te], np.zeros(pl.n_w), pl.p0)[7]) for vi in v]
        assert min(loss) >= 0.0


def _feedback_run(efficiency: float, c: float):
    """u = +c·s' (state feedback on the stroke velocity): the machine always motors."""
    pl = _plant(efficiency)
    ctl = rt.state_feedback(pl, gain=[0, 0, 0, -c])
    wind = rt.Wind(amplitude="9.75 kip", frequency="1 rad/s")
    res = rt.simulate(pl, ctl, wind, duration=50, dt=0.001, method="rk4")
    return pl, res


def test_motoring_only_run_draws_more_by_the_loss():
    eta, c = 0.9, 1e-3
    p9, r9 = _feedback_run(eta, c)
    p1, r1 = _feedback_run(1.0, eta * c)  # transmits the same force η n c s'
    assert r9.output("tmd.power").min() >= 0.0  # motoring only
    # (up to the smoothing: within 3 mm/s of a reversal the loss is below (1 − η) Te θ')
    np.testing.assert_allclose(r9.output("floor1.disp"), r1.output("floor1.disp"),
                               atol=1e-7 * np.abs(r1.output("floor1.disp")).max())
    e9, e1 = result_energy(r9, p9).drawn, result_energy(r1, p1).drawn
    loss = (1 - eta) * e9  # the loss of a motoring-only run, closed form
    assert e9 - e1 == pytest.approx(loss, rel=2e-5)
    b9 = energy_balance(r9, p9)
    assert b9.screw == pytest.approx(loss, rel=2e-5)
    assert abs(b9.residual) < 1e-9


def test_energy_balance_closes_with_the_screw_loss():
    pl = _plant(0.9)
    lq = rt.lqr(pl, Q=[2000, 1, 1, 1], R=0.1)
    wind = rt.Wind(amplitude="9.75 kip", frequency="1 rad/s")
    res = rt.simulate(pl, lq, wind, duration=50, dt=0.01, sample_time=0.01)
    assert pl.nonlinear_terms == ("screw loss of tmd",)  # RK4 on the lossy plant
    b = energy_balance(res, pl)
    assert b.screw > 0.5 * abs(b.actuator)  # a recirculating LQ loses much of its flow
    assert abs(b.residual) < 1e-6
    without = (b.wind + b.ground + b.actuator - b.kinetic - b.potential - b.viscous)
    assert abs(without) > 1e3 * abs(b.residual) * (abs(b.actuator) + abs(b.wind))


def test_seed_ratio_keeps_the_seed_anchor():
    """Ex. 10.1 with η = 1 in both readings: the checked LQR gain (kip, in)."""
    for model in ("loss", "ratio"):
        pl = _plant(1.0, screw_model=model)
        lq = rt.lqr(pl, Q=[2000, 1, 1, 1], R=0.1)
        rt.design(pl, lq, rt.run_options(duration=1, dt=0.01))
        K = lq.design_summary()["gain"][0]
        np.testing.assert_allclose(K, [-108.2373, 3.1268, 82.6489, 4.9192], atol=6e-4)


def test_linear_run_of_a_lossy_screw_is_refused(tmp_path):
    mp = tmp_path / "m.toml"
    text = (ROOT / "models" / "sdof_tmd_rea.toml").read_text().replace(
        "screw_efficiency = 1.0", "screw_efficiency = 0.9")
    mp.write_text(text)
    d = {"model": str(mp), "nonlinear": False, "hysteresis": False, "duration": 1.0,
         "dt": 0.01, "excitation": [{"kind": "wind", "amplitude": 1.0, "frequency": 1.0}],
         "controller": [{"kind": "passive"}]}
    with pytest.raises(InputError) as exc:
        study_from_dict(d, tmp_path / "s.toml")
    assert exc.value.key == "nonlinear" and "ratio" in str(exc.value)


def test_the_electrical_account_includes_the_screw_loss(tmp_path):
    """Averaged drive in the loop, η = 0.9: the drive's mechanical work is the machine's
    (the plant's actuator flow, Te θ'), the structure gets that less the screw's loss, and
    the store's energy closes on it (terminal balance)."""
    mp = tmp_path / "m.toml"
    mp.write_text((ROOT / "models" / "sdof_tmd_rea.toml").read_text().replace(
        "screw_efficiency = 1.0", "screw_efficiency = 0.9"))
    d = {"model": str(mp), "hysteresis": False, "duration": 5.0, "dt": 0.01,
         "sample_time": 0.01,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": [{"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1}],
         "electrical": {"fidelity": "averaged", "tmd": {
             "machine": {"rated_power": "50 kW", "voltage": "500 V", "Rs": "0.11 ohm",
                         "Ls": "50 uH", "Kb": "0.24588 V*s/rad", "poles": 2},
             "drive": {"control": "pwm", "switching_frequency": "25 kHz"},
             "storage": {"kind": "source", "voltage": "500 V", "resistance": "0.1 ohm"}}}}
    (r,) = run_study(study_from_dict(d, tmp_path / "s.toml"))
    e = r.electrical
    b = r.metrics.balance
    assert e["mechanical"] == pytest.approx(b.actuator, rel=1e-6)
    assert e["screw_loss"] == pytest.approx(b.screw, rel=1e-12) and b.screw > 0
    assert abs(e["terminal_balance_residual"]) < 1e-6
    assert abs(b.residual) < 1e-6
    # the structure's share, from the force and stroke-velocity histories (held force,
    # trapezoid in the velocity; close to the integrated flow)
    F, V = r.result.output("tmd.force"), r.result.output("tmd.stroke_velocity")
    structure = np.sum(F[:-1] * (V[:-1] + V[1:]) / 2) * r.result.dt
    assert structure == pytest.approx(b.actuator - b.screw, rel=2e-2)


def test_a_closed_loop_refuses_the_linear_model_of_a_lossy_screw():
    """The API refuses what the study file refuses: nonlinear=False would drop the loss."""
    pl = _plant(0.9)
    opt = rt.run_options(duration=1, dt=0.01)
    ctl = rt.design(pl, rt.state_feedback(pl, gain=[0, 0, 0, -1e-3]), opt)
    with pytest.raises(InputError) as exc:
        ClosedLoop(pl, ctl, opt, nonlinear=False)
    assert exc.value.key == "nonlinear" and "tmd" in str(exc.value)
    assert "\n" not in str(exc.value)
    ClosedLoop(pl, ctl, opt)  # nonlinear: the loss is integrated


def test_old_screw_model_name_reads_with_a_deprecation_message():
    """``screw_model = "seed-ratio"`` (the old name) is the ``"ratio"`` reading, and says so."""
    with pytest.warns(FutureWarning, match="deprecated, write 'ratio'"):
        old = modal_analysis(linearize(_plant(0.9, screw_model="seed-ratio"))).frequencies_hz
    new = modal_analysis(linearize(_plant(0.9, screw_model="ratio"))).frequencies_hz
    assert np.array_equal(old, new)
