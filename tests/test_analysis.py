"""Metrics and energy against numpy/scipy on synthetic arrays and closed forms; the energy
balance of engine runs (linear, Bouc–Wen, ground motion) against the plant's stored
energy; the step-consistent actuator energy against the engine's own flow integration."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid as scipy_cumtrapz

from reatool.analysis import (
    actuator_energy,
    cumulative_trapezoid,
    displacement_force_ratio,
    energy_balance,
    output_statistics,
    peak,
    power_samples,
    result_energy,
    rms,
    run_metrics,
    running_max,
)
from reatool.control.basic import Passive, StateFeedback
from reatool.dynamics import build_plant
from reatool.excitation import Wind, load_record
from reatool.model import load_model, model_from_dict
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions
from reatool.simulation.result import Result

MODELS = Path(__file__).resolve().parents[1] / "models"
KIP, INCH = 4448.2216152605, 0.0254
K_LQ_FILE = np.array([-128.0780, 1.8746, 37.5252, 5.8866])  # Ex. 5.1, checked by scipy's CARE


def sdof(hysteresis: bool = False):
    d = tomllib.loads((MODELS / "sdof_tmd.toml").read_text())
    if not hysteresis:
        del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def seed_wind():
    return Wind(amplitude=9.75 * KIP, frequency=1.0)


def si_gain(plant, K_file):
    s_x = plant.measured_state_scale  # controllers measure the mechanical states
    return (np.atleast_2d(K_file) / s_x[None, :]) * plant.input_scale[:, None]


# --- synthetic arrays ------------------------------------------------------------------------

def test_peak_and_rms_match_numpy():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(500, 3)) * [1.0, 5.0, 0.1] + [0.0, -2.0, 0.3]
    assert np.allclose(peak(a), [np.abs(a[:, j]).max() for j in range(3)])
    assert np.allclose(rms(a), [np.sqrt(np.mean(a[:, j] ** 2)) for j in range(3)])
    # closed form: RMS of a sine over whole periods is amplitude / sqrt(2)
    t = np.linspace(0, 4 * np.pi, 4001)[:-1]
    assert rms(3.0 * np.sin(t)) == pytest.approx(3.0 / np.sqrt(2), rel=1e-12)


def test_cumulative_trapezoid_and_running_max_match_scipy_and_a_loop():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.0, 0.2, 300))
    t[50] = t[49]  # a zero-length interval (a jump) is allowed
    f = rng.normal(size=(300, 2))
    ours = cumulative_trapezoid(t, f)
    ref = np.vstack([np.zeros((1, 2)), scipy_cumtrapz(f, t, axis=0)])
    assert np.allclose(ours, ref, rtol=1e-12, atol=1e-12)
    g = rng.normal(size=200)
    loop, best = [], -np.inf
    for v in g:
        best = max(best, v)
        loop.append(best)
    assert np.array_equal(running_max(g), loop)


def test_actuator_energy_closed_form_of_a_sine_power():
    # p = P sin t over k periods: E(t) = P (1 - cos t) peaks at 2P; each period draws 2P
    # and returns 2P.
    P, k = 5.0, 3
    t = np.linspace(0, 2 * np.pi * k, 60001)
    e = actuator_energy(t, P * np.sin(t))
    assert e.net_peak == pytest.approx(2 * P, rel=1e-6)
    assert e.without_regen_peak == pytest.approx(2 * P * k, rel=1e-6)
    assert e.recovered == pytest.approx(2 * P * k, rel=1e-6)
    assert e.drawn == pytest.approx(0.0, abs=1e-6)
    assert e.reduction == pytest.approx(100 * (2 * P * k - 2 * P) / (2 * P * k), rel=1e-6)
    assert np.allclose(e.net, P * (1 - np.cos(t)), atol=1e-6)


def test_actuator_energy_matches_numpy_on_random_power_of_two_dampers():
    rng = np.random.default_rng(3)
    t = np.arange(400) * 0.05
    p = rng.normal(size=(400, 2)) + [0.3, -0.2]
    e = actuator_energy(t, p)
    net = np.array([np.trapezoid(p[:i + 1].sum(axis=1), t[:i + 1]) for i in range(t.size)])
    pos = sum(np.trapezoid(np.maximum(p[:, j], 0), t) for j in range(2))
    neg = sum(np.trapezoid(np.maximum(-p[:, j], 0), t) for j in range(2))
    assert np.allclose(e.net, net, atol=1e-12)
    assert e.net_peak == pytest.approx(max(net.max(), 0.0), abs=1e-12)
    assert e.without_regen_peak == pytest.approx(pos, rel=1e-12)
    assert e.recovered == pytest.approx(neg, rel=1e-12)
    assert e.reduction == pytest.approx(100 * (pos - e.net_peak) / pos, rel=1e-12)


def test_without_regeneration_is_per_actuator():
    # one actuator motoring while the other generates the same power: the shared source
    # sees nothing with regeneration, but without it each actuator's motoring is paid
    t = np.linspace(0, 2 * np.pi, 20001)
    p = np.column_stack([np.sin(t), -np.sin(t)])
    e = actuator_energy(t, p)
    assert np.allclose(e.net, 0.0, atol=1e-12)
    assert e.without_regen_peak == pytest.approx(4.0, rel=1e-6)
    assert e.reduction == pytest.approx(100.0)


def test_displacement_force_ratio_on_synthetic_histories():
    plant = sdof()
    t = np.arange(1000) * 0.01
    y = np.zeros((t.size, plant.n_y))
    disp = 0.02 * np.sin(t)
    force = 3000.0 * np.cos(2 * t)
    y[:, plant.output_index("floor1.disp")] = disp
    y[:, plant.output_index("tmd.force")] = force
    res = Result("x", t, np.zeros((t.size, plant.n_x)), y, force[:, None],
                 np.zeros((t.size + 1, 5)), np.zeros(plant.n_x), plant.state_names,
                 plant.output_names, plant.input_names, 0.01)
    assert displacement_force_ratio(res, plant) == pytest.approx(
        np.abs(disp).max() / np.abs(force).max(), rel=1e-12)
    stats = output_statistics(res)
    assert stats["floor1.disp"]["peak"] == pytest.approx(np.abs(disp).max())
    assert stats["tmd.force"]["rms"] == pytest.approx(np.sqrt(np.mean(force ** 2)))
    res.y[:, plant.output_index("tmd.force")] = 0.0
    assert displacement_force_ratio(res, plant) is None


# --- engine runs ---------------------------------------------------------------------------

OPT20 = RunOptions(duration=20.0, dt=0.01, sample_time=0.1)


def test_power_samples_are_force_times_stroke_velocity_of_each_step():
    plant = sdof()
    res = simulate(plant, StateFeedback(si_gain(plant, K_LQ_FILE), name="LQ"), [seed_wind()],
                   OPT20, nonlinear=False)
    t2, p2 = power_samples(res, plant)
    # interstory coordinates: the stroke velocity is the damper's velocity state tmd.v
    v = np.vstack([res.x, res.x_final[None, :]])[:, plant.state_index("tmd.v")]
    u = res.u[:, 0]
    assert np.allclose(t2[0::2], res.t) and np.allclose(t2[1::2], res.t + res.dt)
    assert np.allclose(p2[0::2, 0], u * v[:-1], rtol=1e-12, atol=1e-9)
    assert np.allclose(p2[1::2, 0], u * v[1:], rtol=1e-12, atol=1e-9)
    # the trapezoid of the step-consistent samples agrees with the engine's integration
    # of the actuator flow (Simpson on the exact states)
    e = result_energy(res, plant)
    assert e.drawn == pytest.approx(res.work[-1, 2], rel=1e-4)


@pytest.mark.parametrize("case", ["passive", "lqr", "8-story"])
def test_energy_balance_of_linear_runs(case):
    if case == "8-story":
        plant = build_plant(load_model(MODELS / "fixed8_tmd.toml"))
        ctrl, ex = Passive(), [Wind(amplitude=43370.0, frequency=1.0, profile="linear")]
    else:
        plant = sdof()
        ctrl = Passive() if case == "passive" else StateFeedback(si_gain(plant, K_LQ_FILE))
        ex = [seed_wind()]
    res = simulate(plant, ctrl, ex, OPT20, nonlinear=False)
    b = energy_balance(res, plant)
    assert abs(b.residual) < 1e-6
    assert b.wind > 0 and b.viscous > 0
    # the check can fail: leaving out the viscous loss breaks the balance
    assert abs(b.wind + b.actuator - b.kinetic - b.potential) / b.wind > 1e-2


def test_energy_balance_of_a_bouc_wen_run_under_ground_motion_and_wind():
    plant = sdof(hysteresis=True)
    rec = load_record("elcentro").scaled(17.53 * INCH)
    res = simulate(plant, StateFeedback(si_gain(plant, K_LQ_FILE)),
                   [seed_wind(), rec], OPT20, nonlinear=True)
    b = energy_balance(res, plant)
    assert abs(b.residual) < 1e-3
    assert b.hysteretic > 0 and b.ground != 0.0
    m = run_metrics(res, plant)
    assert m.balance.residual == b.residual
    assert m.value("energy.net_peak") == m.energy.net_peak
    assert m.value("floor1.disp.peak") == pytest.approx(np.abs(res.output("floor1.disp")).max())
    with pytest.raises(KeyError):
        m.value("floor1.nothing.peak")
