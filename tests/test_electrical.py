"""Electrical side of the regenerative actuator (seed 10.6-10.8) against independent numbers.

Anchors: the seed's machine equations (10.46-10.57) written out again here with numpy and
integrated with scipy, closed forms (R-L step responses, PWM ripple, the hysteresis bound
of a floating neutral, the curtailed torque at the over-voltage limit), energy balances
computed from the time histories, and the checked Ex. 10.1 LQR gain (kip, in).
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from conftest import load_example, one_line, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from reatool.electrical.averaged import AveragedModel, couple_to_mechanics
from reatool.electrical.build import actuator_electrical, electrical_model
from reatool.electrical.drive import (
    HysteresisControl,
    PWMControl,
    TorqueDrive,
    generation_command,
)
from reatool.electrical.machine import BLDCMachine, conduction_pattern, emf_shape
from reatool.electrical.motion import PrescribedMotion
from reatool.electrical.storage import (
    Battery,
    Supercapacitor,
    VoltageSource,
    store_from_table,
)
from reatool.electrical.switching import MAX_BYTES, SwitchingModel
from reatool.errors import InputError
from reatool.units import UnitSystem

# Ex. 10.6 machine (poles not given by the seed: 2 assumed)
RS, LS, KB, VDC = 0.11, 50e-6, 0.24588, 500.0
MC = BLDCMachine(Rs=RS, Ls=LS, Kb=KB, poles=2, rated_power=50e3, voltage=VDC)
PWM = TorqueDrive(MC, PWMControl(25e3))


# -- independent restatement of the seed's phase-a emf (Fig. 10.33) -----------------------
def fa_ref(theta):
    th = np.mod(theta, 2 * np.pi)
    return np.interp(th, [0, np.pi / 6, 5 * np.pi / 6, 7 * np.pi / 6, 11 * np.pi / 6, 2 * np.pi],
                     [0, 1, 1, -1, -1, 0])


def shapes_ref(theta_e):
    return np.array([fa_ref(theta_e), fa_ref(theta_e - 2 * np.pi / 3),
                     fa_ref(theta_e + 2 * np.pi / 3)])


def pattern_ref(theta_e):
    f = shapes_ref(theta_e)
    return np.where(np.abs(f) > 1 - 1e-12, np.sign(f), 0.0)


def rhs_ref(P, omega, theta0, v_leg):
    """Eq. 10.51 with the floating neutral, in the test's own words."""
    def f(t, i):
        th_e = P / 2 * (theta0 + omega * t)
        e = KB * P / 2 * omega * shapes_ref(th_e)
        vn = (v_leg.sum() - e.sum()) / 3.0
        return (v_leg - vn - RS * i - e) / LS
    return f


# -- machine ------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(st.floats(-50.0, 50.0))
def test_emf_shape_is_the_trapezoid_of_fig_10_33(theta):
    np.testing.assert_allclose(emf_shape(theta), shapes_ref(theta), atol=1e-9)


def test_conduction_pattern_two_flat_phases_per_sector():
    rng = np.random.default_rng(1)
    th = rng.uniform(-20, 20, 2000)
    # keep away from the sector boundaries (30 + 60 k degrees)
    off = np.mod(th - np.pi / 6, np.pi / 3)
    th = th[(off > 1e-6) & (off < np.pi / 3 - 1e-6)]
    g = conduction_pattern(th)
    np.testing.assert_array_equal(g, pattern_ref(th).T)
    assert np.all(np.count_nonzero(g, axis=1) == 2)
    np.testing.assert_array_equal(g.sum(axis=1), 0.0)


@pytest.mark.parametrize("poles", [2, 4, 8])
def test_torque_constant_and_back_emf(poles):
    mc = BLDCMachine(Rs=RS, Ls=LS, Kb=KB, poles=poles)
    rng = np.random.default_rng(poles)
    th = rng.uniform(-10, 10, 500)
    current = rng.uniform(-300, 300, 500)
    i = pattern_ref(th).T * current[:, None]
    # two phases on their flat tops carry I: Te = P Kb I (the seed's I* = Te*/(2 Kb), P = 2)
    np.testing.assert_allclose(mc.torque(i, th), poles * KB * current, rtol=1e-12)
    # flat-top emf = Kb * electrical speed (eq. 10.46)
    w_m = 123.0
    e = mc.back_emf(np.pi / 2, w_m)  # phase a flat at 90 degrees
    assert e[0] == pytest.approx(KB * poles / 2 * w_m, rel=1e-12)
    # Te * omega_m = sum(e_k i_k) for any currents summing to zero (eqs. 10.52-10.53)
    ia, ib = rng.normal(size=(2, 500)) * 50
    ii = np.stack([ia, ib, -ia - ib], axis=1)
    p_emf = np.sum(KB * poles / 2 * w_m * shapes_ref(th).T * ii, axis=1)
    np.testing.assert_allclose(mc.torque(ii, th) * w_m, p_emf, rtol=1e-10, atol=1e-9)


def test_phase_equations_rl_step_responses():
    # standstill, leg voltages (V, 0, 0): v_as = 2V/3, v_bs = v_cs = -V/3
    tau = LS / RS
    t = np.linspace(0, 3 * tau, 7)
    v = np.array([VDC, 0.0, 0.0])
    sol = solve_ivp(lambda _t, i: MC.phase_current_derivative(i, v, 0.0, 0.0), (0, t[-1]),
                    np.zeros(3), t_eval=t, rtol=1e-10, atol=1e-10)
    ia = 2 * VDC / 3 / RS * (1 - np.exp(-t / tau))
    np.testing.assert_allclose(sol.y[0], ia, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(sol.y[1], -ia / 2, rtol=1e-7, atol=1e-6)
    # rotor held at 60 degrees (f = 1, -1, 0) with the emf acting: v_n = V/3 and the steady
    # state ((2V/3 - E), (E - V/3), -V/3)/R has zero derivative
    w = 400.0
    E = KB * w
    i_ss = np.array([2 * VDC / 3 - E, E - VDC / 3, -VDC / 3]) / RS
    np.testing.assert_allclose(MC.phase_current_derivative(i_ss, v, np.pi / 3, w), 0.0,
                               atol=1e-6)
    ref = rhs_ref(2, w, np.pi / 3, v)
    i_any = np.array([30.0, -70.0, 40.0])
    np.testing.assert_allclose(MC.phase_current_derivative(i_any, v, np.pi / 3, w),
                               ref(0.0, i_any), rtol=1e-12)


# -- switching model ----------------------------------------------------------------------
def pwm_reference(omega, theta0, te, duration, f_sw=25e3, P=2):
    """Regularly sampled PI + emf feed-forward PWM, integrated between the switching
    instants with scipy (the same control law, written independently)."""
    th_half = 0.5 / f_sw
    kp = LS * 2 * np.pi * f_sw / 10
    ki = kp * RS / LS
    i = np.zeros(3)
    xi = np.zeros(3)
    out = []
    for k in range(int(round(duration / th_half))):
        t0 = k * th_half
        th_e = P / 2 * (theta0 + omega * t0)
        i_ref = te / (P * KB) * pattern_ref(th_e)
        err = i_ref - i
        ff = KB * P / 2 * omega * shapes_ref(th_e + P / 2 * omega * th_half / 2)

        def duty(x, err=err, ff=ff):
            v = kp * err + x + ff
            return 0.5 + (v - v.mean()) / VDC

        if np.all(np.abs(duty(xi) - 0.5) < 0.5):
            xi = xi + ki * th_half * err
        d = np.clip(duty(xi), 0.0, 1.0)
        if k % 2 == 0:  # rising carrier: leg high until d*Th
            edges = t0 + d * th_half
            hi = lambda tm, e=edges: (tm < e).astype(float)  # noqa: E731
        else:
            edges = t0 + (1 - d) * th_half
            hi = lambda tm, e=edges: (tm > e).astype(float)  # noqa: E731
        cuts = np.unique(np.concatenate([[t0, t0 + th_half], np.clip(edges, t0, t0 + th_half)]))
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if b - a < 1e-15:
                continue
            v = hi(0.5 * (a + b)) * VDC
            sol = solve_ivp(rhs_ref(P, omega, theta0, v), (a, b), i, method="DOP853",
                            rtol=1e-11, atol=1e-10)
            i = sol.y[:, -1]
        out.append(i.copy())
    return np.array(out)


def test_switching_model_matches_scipy_reference_through_a_commutation():
    omega, theta0, te = 400.0, np.deg2rad(26.0), 40.0  # commutation at 30 deg: t = 0.17 ms
    dur = 0.6e-3
    r = SwitchingModel(PWM).simulate(dur, te, PrescribedMotion.constant_speed(omega, theta0))
    ref = pwm_reference(omega, theta0, te, dur)
    at_samples = r.currents[19::20]
    assert at_samples.shape == ref.shape
    assert np.abs(ref).max() > 50  # currents built up, and a commutation happened
    assert np.count_nonzero(np.abs(ref[-1]) > 20) == 2 and abs(ref[0, 2]) > 1
    np.testing.assert_allclose(at_samples, ref, atol=0.02)


def test_switching_energy_balance_from_time_histories():
    cases = [
        (PWM, VoltageSource(VDC), 0.0, lambda t: np.where(t < 0.004, 50.0, -50.0)),
        (PWM, VoltageSource(VDC, 0.05), 300.0, lambda t: np.where(t < 0.004, 40.0, -45.0)),
        (TorqueDrive(MC, HysteresisControl(8.0), on_state_drop=1.5), VoltageSource(VDC, 0.05),
         -250.0, lambda t: np.where(t < 0.003, -30.0, 45.0)),
    ]
    for drive, store, w, cmd in cases:
        sm = SwitchingModel(drive, store, dt=1e-7)
        r = sm.simulate(0.008, cmd, PrescribedMotion.constant_speed(w, 0.4))
        i = np.vstack([np.zeros(3), r.currents])
        te = np.concatenate([[0.0], r.torque])
        dt = r.dt
        e_dc = np.sum(r.v_dc * r.i_dc) * dt
        e_cu = RS * np.trapezoid(np.sum(i * i, axis=1), dx=dt)
        w_mech = np.trapezoid(te * w, dx=dt)
        e_conv = drive.on_state_drop * np.trapezoid(np.abs(i).sum(axis=1), dx=dt)
        d_mag = 0.5 * LS * np.sum(i[-1] ** 2)
        scale = e_cu + abs(w_mech) + abs(e_dc)
        assert abs(e_dc - e_cu - w_mech - e_conv - d_mag) < 2e-3 * scale
        # the run's own account closes to rounding; the 3-wire constraint holds
        assert abs(r.energy.residual()) < 1e-9 * scale
        assert np.abs(r.currents.sum(axis=1)).max() < 1e-8
        assert r.energy.copper == pytest.approx(e_cu, rel=2e-3)
        assert r.energy.mechanical == pytest.approx(w_mech, rel=5e-3, abs=1e-3 * scale)
        # store side: energy out of the source = link energy + loss in its resistance
        assert abs(r.energy.store_residual()) < 1e-9 * scale
        if store.resistance > 0:
            np.testing.assert_allclose(r.v_dc, VDC - store.resistance * r.i_dc, atol=25.0)


def test_pwm_torque_ripple_and_mean_at_standstill():
    te = 50.0
    r = SwitchingModel(PWM).simulate(0.004, te, PrescribedMotion.constant_speed(0.0, 0.0))
    late = r.t > 0.002
    T = r.torque[late]
    # mean over whole carrier periods follows the command (the PI loop has no offset)
    assert T.mean() == pytest.approx(te, rel=2e-3)
    # ripple: the conducting pair's line voltage switches 0/V at D = 2 Rs I/V, so
    # Te p-p = Kb V D (1-D) Th / Ls (P = 2, rotor at 0: Te = Kb (i_c - i_b))
    I = te / (2 * KB)
    D = 2 * RS * I / VDC
    pp = KB * VDC * D * (1 - D) * (0.5 / 25e3) / LS
    assert T.max() - T.min() == pytest.approx(pp, rel=0.08)
    # phase a stays at zero (the seed's Fig. 10.37 remark) up to the idle phase's ripple
    assert np.abs(r.currents[late, 0]).max() < VDC * D * (0.5 / 25e3) / (3 * LS)
    assert r.switching_frequency() == pytest.approx([25e3] * 3, rel=1e-3)


@pytest.mark.parametrize("theta0, omega", [(0.0, 0.0), (0.3, 0.0), (0.0, 300.0)])
def test_hysteresis_tracks_the_command_within_the_band(theta0, omega):
    h, dt = 8.0, 1e-7
    drive = TorqueDrive(MC, HysteresisControl(h))
    r = SwitchingModel(drive, dt=dt).simulate(
        0.006, 40.0, PrescribedMotion.constant_speed(omega, theta0))
    # settled: 0.3 ms after the start and after every commutation
    sector = np.floor(np.mod(r.theta_e - np.pi / 6, 2 * np.pi) / (np.pi / 3))
    change = np.concatenate([[True], np.diff(sector) != 0])
    last = np.maximum.accumulate(np.where(change, r.t, -np.inf))
    ok = (r.t - last > 0.3e-3) & (r.t > 0.3e-3)
    i_ref = 40.0 / (2 * KB) * pattern_ref(r.theta_e).T
    err_i = np.abs(r.currents - i_ref)[ok]
    step = (VDC + 2 * KB * abs(omega)) / LS * dt  # one step's travel past the band
    # comparators on a floating neutral: a current error can reach twice the band
    assert err_i.max() <= 2 * h + step
    assert err_i.max() > h  # and the band is actually used
    bound = KB * np.abs(shapes_ref(r.theta_e[ok])).sum(axis=0) * (2 * h + step)
    assert np.all(np.abs(r.torque - r.torque_reference)[ok] <= bound)
    # and on average well inside the torque band P Kb h of the two conducting phases
    assert abs(np.mean((r.torque - 40.0)[ok])) < 0.25 * 2 * KB * h


# -- averaged model and its link to the switching model ------------------------------------
def test_averaged_energies_match_the_switching_model():
    """Stated accuracy: within 1 % of the window's gross energy (|W_mech| + E_cu + |E_dc|),
    below the speed where 4 E = V_dc (here 508 rad/s; see the next test above it)."""
    cmd = (np.array([0.0, 0.005, 0.01, 0.015]), np.array([40.0, -30.0, 20.0, -40.0]))
    motion = PrescribedMotion.constant_speed(300.0, 0.1)
    for store in (VoltageSource(VDC), Battery(capacity=360.0, voltage_full=520.0,
                                              voltage_empty=480.0, resistance=0.05)):
        sw = SwitchingModel(PWM, store).simulate(0.02, cmd, motion).energy
        # no link capacitor in the switching model: the store sees the pulsed current
        av = AveragedModel(PWM, store, link="pulsed").simulate(0.02, cmd, motion,
                                                               dt=2e-5).energy
        gross = abs(sw.mechanical) + sw.copper + abs(sw.dc)
        for k in ("dc", "copper", "mechanical", "store_change", "store_loss"):
            assert abs(getattr(av, k) - getattr(sw, k)) < 0.01 * gross, k
        assert abs(av.residual()) < 1e-9 * gross


def test_commutation_torque_dip_only_when_motoring_above_v_over_4e():
    """Known result for 120-degree drives (Carlson, Lajoie-Mazenc, Fagundes 1992): with
    V_dc < 4E the incoming phase current cannot rise as fast as the outgoing one decays
    while motoring, so the torque dips at every commutation; regenerating it hardly does,
    and below 4E = V_dc neither does.  The averaged model does not represent the dip."""
    def mean_torque(te, w):
        r = SwitchingModel(PWM).simulate(0.008, te, PrescribedMotion.constant_speed(w, 0.1))
        return r.torque_mean[r.t > 1e-3].mean()

    assert 4 * KB * 400.0 < VDC < 4 * KB * 800.0
    assert mean_torque(40.0, 400.0) == pytest.approx(40.0, rel=2e-3)
    assert mean_torque(40.0, 800.0) < 0.95 * 40.0
    assert mean_torque(-40.0, 800.0) == pytest.approx(-40.0, rel=2e-2)


def test_averaged_step_agrees_with_scipy_on_its_ode():
    store = Battery(capacity=50.0, voltage_full=540.0, voltage_empty=460.0, resistance=0.08,
                    initial_soc=0.6)
    am = AveragedModel(PWM, store)
    dt, n = 1e-3, 30
    t = np.arange(n) * dt
    cmd = 60 * np.sin(2 * np.pi * 20 * t) - 10
    w = 500 * np.cos(2 * np.pi * 7 * (t + dt / 2))
    r = am.simulate(n * dt, (t, cmd), PrescribedMotion.from_samples(t + dt / 2, w), dt=dt)
    f = am.ode()
    x = am.initial_state()
    for k in range(n):
        sol = solve_ivp(lambda _t, xx, k=k: np.asarray(f(xx, cmd[k], r.omega_m[k], am.p0)[0])
                        .ravel(), (0, dt), x, method="Radau", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
    xe = r.states[-1]
    assert xe[0] == pytest.approx(x[0], abs=1e-6 * 60)  # torque
    assert xe[1] - 0.6 == pytest.approx(x[1] - 0.6, rel=5e-4)  # state of charge
    for j in range(2, 8):  # energies
        assert xe[j] == pytest.approx(x[j], rel=2e-3, abs=1e-4 * abs(x[4]))


def test_couple_to_mechanics_uses_n_times_stroke_velocity():
    store = VoltageSource(VDC, 0.1)
    am = AveragedModel(PWM, store)
    n = 2 * np.pi / 3.3e-3
    g = couple_to_mechanics(am)
    x = am.initial_state(torque=20.0)
    v = 0.3
    xdot, te, y = g(x, 35.0, v, am.p0, n)
    xdot2, y2 = am.ode()(x, 35.0, n * v, am.p0)
    np.testing.assert_allclose(np.asarray(xdot), np.asarray(xdot2), rtol=1e-14)
    assert float(te) == pytest.approx(20.0)
    assert float(xdot[6]) == pytest.approx(20.0 * n * v)  # dW_mech/dt = Te * n * v


# -- storage, protection, modes ------------------------------------------------------------
def test_terminal_voltage_closed_form():
    s = VoltageSource(VDC, 0.1)
    for p in (-2e5, 0.0, 1e5, 5e5):
        i, v, served = s.current_for_power(0.0, p)
        assert v * i == pytest.approx(p, rel=1e-12, abs=1e-9)
        assert v == pytest.approx(VDC - 0.1 * i)
        assert served == p
    # beyond the maximum power V²/4R the source serves that maximum at V/2
    i, v, served = s.current_for_power(0.0, 1e7)
    assert served == pytest.approx(VDC ** 2 / 0.4)
    assert v == pytest.approx(VDC / 2)


def test_over_voltage_protection_curtails_regeneration():
    r_s, vmax, w = 0.1, 520.0, 800.0
    store = VoltageSource(VDC, r_s, voltage_max=vmax)
    am = AveragedModel(PWM, store)
    r = am.simulate(0.05, -250.0, w, dt=1e-4)
    v = r.outputs["v_dc"]
    assert v.max() <= vmax + 1e-6
    assert r.outputs["i_dc"].min() >= -(vmax - VDC) / r_s * (1 + 1e-9)
    # curtailed torque: Te w + 2 Rs (Te/2Kb)^2 = -vmax (vmax - V)/R, the root nearer zero
    p_ch = vmax * (vmax - VDC) / r_s
    roots = np.roots([2 * RS / (2 * KB) ** 2, w, p_ch])
    te_cf = roots[np.argmin(np.abs(roots))].real
    assert r.torque[-1] == pytest.approx(te_cf, rel=1e-4)
    assert -250.0 < te_cf < 0
    # without the limit the same command drives the terminal voltage higher
    free = AveragedModel(PWM, VoltageSource(VDC, r_s)).simulate(0.05, -250.0, w, dt=1e-4)
    assert free.outputs["v_dc"].max() > vmax + 5


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(soc0=st.floats(0.0, 1.0), te=st.floats(-200.0, 200.0), w=st.floats(-900.0, 900.0))
def test_battery_state_of_charge_stays_in_range(soc0, te, w):
    # a tiny battery (36 C) that fills or empties within the run
    store = Battery(capacity=36.0, voltage_full=520.0, voltage_empty=470.0, resistance=0.05,
                    initial_soc=soc0, band=0.02)
    r = AveragedModel(PWM, store).simulate(1.0, te, w, dt=2e-3)
    soc = r.store_state
    assert np.all(np.isfinite(r.states))
    assert soc.min() >= 0.0 and soc.max() <= 1.0
    q = soc * store.capacity  # the charge never leaves [0, capacity]
    assert q.min() >= 0.0 and q.max() <= store.capacity


def test_full_and_empty_stores_are_handled():
    # regenerating into a nearly full battery: the torque is curtailed to zero, SOC -> 1
    full = Battery(capacity=36.0, voltage_full=520.0, voltage_empty=470.0, resistance=0.05,
                   initial_soc=0.97)
    r = AveragedModel(PWM, full).simulate(2.0, -100.0, 600.0, dt=1e-3)
    assert r.store_state.max() <= 1.0 and r.store_state[-1] > 0.98
    assert abs(r.torque[-1]) < 0.05 * 100.0
    assert r.outputs["curtailment"][-1] < 0.05
    # motoring from a nearly empty supercapacitor: the voltage never leaves its window
    cap = Supercapacitor(capacitance=0.5, voltage_max=560.0, voltage_min=300.0,
                         resistance=0.02, initial_voltage=310.0)
    r = AveragedModel(PWM, cap).simulate(2.0, 100.0, 600.0, dt=1e-3)
    assert r.store_state.min() >= 300.0 and r.store_state.max() <= 560.0
    soc = r.outputs["state_of_charge"]
    assert soc.min() >= 0.0 and soc.max() <= 1.0
    assert abs(r.torque[-1]) < 5.0
    # charging it to the top: curtailed at v_max
    cap_hi = Supercapacitor(capacitance=0.5, voltage_max=560.0, voltage_min=300.0,
                            resistance=0.02, initial_voltage=550.0)
    r = AveragedModel(PWM, cap_hi).simulate(2.0, -100.0, 600.0, dt=1e-3)
    assert r.store_state.max() <= 560.0 and r.outputs["v_dc"].max() <= 560.0 + 1e-6
    # the switching model with a battery that fills inside the window does not crash
    tiny = Battery(capacity=0.5, voltage_full=520.0, voltage_empty=470.0, resistance=0.05,
                   initial_soc=0.9)
    rs = SwitchingModel(PWM, tiny).simulate(0.01, -60.0, 600.0)
    assert 0.9 < rs.store_state.max() <= 1.0 and np.all(np.isfinite(rs.currents))


def test_two_quadrant_generation_mode():
    drive = TorqueDrive(MC, PWMControl(25e3), quadrants=2)
    motion = PrescribedMotion.sinusoidal(400.0, 2.0)
    r = AveragedModel(drive).simulate(1.0, 50.0, motion, dt=1e-4)
    p_mech = r.outputs["p_mechanical"]
    assert p_mech.max() <= 1e-3 * np.abs(p_mech).max()  # never motoring
    assert np.abs(p_mech).max() > 0.5 * 50 * 400  # but generating half the time
    # the seed's generation command: a magnitude against the motion
    np.testing.assert_array_equal(generation_command(30.0, np.array([-2.0, 0.0, 3.0])),
                                  [30.0, 0.0, -30.0])
    cmd = lambda t: generation_command(50.0, motion.speed(t))  # noqa: E731
    g = AveragedModel(PWM).simulate(1.0, cmd, motion, dt=1e-4)
    e = g.energy
    # recovered: 50 N*m against |omega| = 400 |sin|, two periods in 1 s; copper 2 Rs I^2
    assert e.mechanical == pytest.approx(-50.0 * 400.0 * 2 / np.pi, rel=5e-3)
    assert e.copper == pytest.approx(2 * RS * (50.0 / (2 * KB)) ** 2, rel=5e-3)
    assert e.dc == pytest.approx(e.mechanical + e.copper, rel=5e-3) and e.dc < 0


# -- input tables ------------------------------------------------------------------------------
def test_machine_table_units_and_errors():
    key = "damper[1].actuator.machine"
    t = {"rated_power": "50 kW", "voltage": "500 V", "Rs": "0.11 ohm", "Ls": "50 uH",
         "Kb": "0.24588 V*s/rad", "poles": 4}
    mc = BLDCMachine.from_table(t, UnitSystem("in", "kip", "s"), "m.toml", key)
    assert (mc.rated_power, mc.voltage, mc.Rs, mc.poles) == (5e4, 500.0, 0.11, 4)
    assert mc.Ls == pytest.approx(5e-5) and mc.Kb == pytest.approx(0.24588)
    # bare numbers: electrical kinds in SI, power in the file's units (kip*in/s)
    bare = {"rated_power": 1.0, "voltage": 500, "Rs": 0.11, "Ls": 5e-5, "Kb": 0.24588}
    mc = BLDCMachine.from_table(bare, UnitSystem("in", "kip", "s"), "m.toml", key)
    assert mc.rated_power == pytest.approx(4448.2216152605 * 0.0254)
    assert mc.poles == 2 and mc.Ls == 5e-5
    bad = [({**t, "Rz": 1.0}, "Rz", "unknown key"), ({k: v for k, v in t.items() if k != "Rs"},
                                                     "Rs", "missing"),
           ({**t, "Rs": "0.11 H"}, "Rs", "wrong dimension"), ({**t, "Ls": "-5 uH"}, "Ls",
                                                               "positive"),
           ({**t, "poles": 3}, "poles", "even"), ({**t, "Kb": "0.2 V"}, "Kb", "dimension")]
    for table, k, words in bad:
        with pytest.raises(InputError) as exc:
            BLDCMachine.from_table(table, UnitSystem(), "m.toml", key)
        msg = str(exc.value)
        assert msg.startswith(f"m.toml: {key}.{k}:") and words in msg and "\n" not in msg


def test_drive_and_storage_tables():
    d = TorqueDrive.from_table({"control": "hysteresis", "band": "5 A", "quadrants": 2,
                                "torque_limit": "0.5 kN*m", "on_state_drop": 1.2}, MC)
    assert isinstance(d.control, HysteresisControl) and d.control.band == 5.0
    assert (d.quadrants, d.torque_limit, d.on_state_drop) == (2, 500.0, 1.2)
    p = TorqueDrive.from_table({"switching_frequency": "20 kHz"}, MC)
    assert p.control.frequency == 2e4 and p.control.sample_time == 2.5e-5
    with pytest.raises(InputError, match="drive.band: missing"):
        TorqueDrive.from_table({"control": "hysteresis"}, MC, file="f.toml", key="drive")
    b = store_from_table({"kind": "battery", "capacity": "10 A*h", "voltage": "500 V",
                          "resistance": "20 mohm", "initial_soc": 0.8})
    assert b.capacity == pytest.approx(36000.0) and b.voltage_full == 500.0
    assert b.resistance == pytest.approx(0.02) and b.initial_state() == 0.8
    c = store_from_table({"kind": "supercapacitor", "capacitance": "20 F", "esr": "10 mohm",
                          "voltage_max": "560 V", "voltage_min": "280 V"})
    assert c.initial_state() == 560.0 and c.state_of_charge(280.0) == 0.0
    assert c.energy(560.0) == pytest.approx(0.5 * 20 * 560 ** 2)
    for table, words in [({"kind": "flywheel"}, "kind"),
                         ({"kind": "battery", "capacity": "1 V", "voltage": 500}, "capacity"),
                         ({"kind": "battery", "capacity": 10.0}, "voltage"),
                         ({"kind": "source", "voltage": 500, "initial_soc": 1}, "initial_soc"),
                         ({"kind": "battery", "capacity": 1.0, "voltage": 5.0,
                           "initial_soc": 1.5}, "initial_soc")]:
        with pytest.raises(InputError, match=words):
            store_from_table(table, file="s.toml")


def test_actuator_tables_to_a_model_of_either_fidelity():
    machine = {"rated_power": "50 kW", "voltage": "500 V", "Rs": "0.11 ohm", "Ls": "50 uH",
               "Kb": "0.24588 V*s/rad"}
    drive, store = actuator_electrical(machine)
    assert isinstance(store, VoltageSource) and store.voltage == 500.0
    assert drive.control.frequency == 25e3 and drive.quadrants == 4
    drive, store = actuator_electrical(machine, {"control": "hysteresis", "band": 4.0},
                                       {"kind": "battery", "capacity": "2 A*h",
                                        "voltage": "480 V"}, key="damper[2].actuator")
    assert isinstance(electrical_model(drive, store), AveragedModel)
    assert isinstance(electrical_model(drive, store, "switching", dt=2e-7), SwitchingModel)
    with pytest.raises(InputError, match="fidelity"):
        electrical_model(drive, store, "quasi-static")
    with pytest.raises(InputError, match=r"damper\[2\]\.actuator\.storage\.kind"):
        actuator_electrical(machine, None, {"kind": "flywheel"}, key="damper[2].actuator")


# -- studies ------------------------------------------------------------------------------------
def test_ex10_1_lqr_motion_reproduces_the_checked_gain():
    mot = load_example("ex10_7_terminal_voltage")["ex10_1_lqr_motion"](duration=1.0)
    np.testing.assert_allclose(mot["K"], [-108.2373, 3.1268, 82.6489, 4.9192], rtol=1e-4)
    assert mot["ratio"] == pytest.approx(2 * np.pi / 3.3e-3)


def test_examples_run_and_write_figures(tmp_path):
    ex10_6 = load_example("ex10_6_drive")["main"]
    ex10_7 = load_example("ex10_7_terminal_voltage")["main"]
    assert ex10_6(["--out", str(tmp_path / "a"), "--duration", "0.004"]) == 0
    for f in ("fig10_35_torque_command.png", "fig10_36_electromagnetic_torque.png",
              "fig10_37_phase_currents.png", "ex10_6_table.md", "ex10_6_table.json"):
        assert (tmp_path / "a" / f).stat().st_size > 0
    assert ex10_7(["--out", str(tmp_path / "b"), "--duration", "5"]) == 0
    for f in ("fig10_38_line_current.png", "fig10_39_terminal_voltage.png", "ex10_7_table.md"):
        assert (tmp_path / "b" / f).stat().st_size > 0
    bad = tmp_path / "bad.toml"
    bad.write_text('machine = { Rs = "1 H" }\n')
    assert ex10_6(["--out", str(tmp_path / "c"), "--study", str(bad)]) == 2


# -- refusals: nonsense store voltages, a switching window beyond any memory -------------

def test_battery_voltage_full_below_empty_is_refused_naming_both_keys():
    """A battery whose open-circuit voltage would fall as it charges (and terminal
    limits the wrong way round) is refused in one line naming the keys, from a file, the
    Python API and a sizing template alike; a flat curve (full = empty) stays allowed."""
    table = {"kind": "battery", "capacity": 3600.0, "voltage_full": 480.0,
             "voltage_empty": 520.0}
    with pytest.raises(InputError) as exc:
        store_from_table(table, file="m.toml", key="damper.actuator.storage")
    assert str(exc.value) == ("m.toml: damper.actuator.storage: voltage_full (480 V) must be "
                              "at least voltage_empty (520 V)")
    with pytest.raises(InputError, match="voltage_full .* voltage_empty"):
        Battery(capacity=1.0, voltage_full=400.0, voltage_empty=500.0)
    with pytest.raises(InputError, match="voltage_max .* must exceed voltage_min"):
        Battery(capacity=1.0, voltage_full=500.0, voltage_empty=500.0, voltage_min=510.0,
                voltage_max=490.0)
    with pytest.raises(InputError, match="voltage_max .* must exceed voltage_min"):
        Supercapacitor(capacitance=1.0, voltage_max=300.0, voltage_min=400.0)
    with pytest.raises(InputError, match="voltage_max .* must exceed voltage_min"):
        VoltageSource(500.0, voltage_min=450.0, voltage_max=450.0)
    assert Battery(capacity=1.0, voltage_full=500.0, voltage_empty=500.0).voltage_full == 500.0


def test_sizing_template_with_voltage_full_below_empty_is_refused(tmp_path, capsys):
    """``size-storage`` refuses such a battery template when it reads the study (exit 2,
    one line), instead of sizing it."""
    text = Path("studies/storage_sizing.toml").read_text(encoding="utf-8").replace(
        '"../models/', f'"{Path("models").resolve()}/').replace(
        'voltage_full = "520 V", voltage_empty = "480 V"',
        'voltage_full = "480 V", voltage_empty = "520 V"')
    study = tmp_path / "s.toml"
    study.write_text(text, encoding="utf-8")
    code, _, err = run_cli(capsys, "size-storage", study, "--json")
    assert code == 2
    assert one_line(err).endswith("sizing.battery: voltage_full (480 V) must be at least "
                                  "voltage_empty (520 V)")


def test_switching_memory_is_estimated_before_anything_is_allocated():
    """The estimate bounds what a window allocates (numpy's peak under tracemalloc);
    50 s at 1 µs sub-steps (about 22 GiB) is refused at once, naming the key and the
    size."""
    sm = SwitchingModel(TorqueDrive(MC, PWMControl(25e3)))
    motion = PrescribedMotion.constant_speed(300.0, 0.0)
    sm.simulate(0.001, 10.0, motion)  # compiled once
    tracemalloc.start()
    try:
        sm.simulate(0.05, 10.0, motion)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= sm.memory(0.05) <= 3 * peak
    assert sm.memory(50.0) == pytest.approx(2.33e10, rel=0.05)
    assert sm.memory(50.0) > MAX_BYTES
    t0 = time.perf_counter()
    with pytest.raises(InputError) as exc:
        sm.simulate(50.0, 10.0, motion)
    assert time.perf_counter() - t0 < 1.0
    assert exc.value.key == "duration"
    assert "50 s" in str(exc.value) and "GiB" in str(exc.value)


def test_study_switching_window_beyond_memory_is_refused(tmp_path, capsys):
    """``window = 1e6`` replays the whole 12 s run at 1 µs (about 5 GiB): exit 2, one
    line naming the study, ``electrical.window`` and the size."""
    text = Path("studies/ex10_7_sliding.toml").read_text(encoding="utf-8")
    text = text.replace('"../models/', f'"{Path("models").resolve()}/')
    text = text.replace("duration = 50.0", "duration = 12.0")
    text = text.replace('fidelity = "averaged"', 'fidelity = "switching"\nwindow = 1e6')
    study = tmp_path / "w.toml"
    study.write_text(text, encoding="utf-8")
    code, _, err = run_cli(capsys, "run", study, "--json")
    assert code == 2
    line = one_line(err)
    assert f"{study}: electrical.window: a switching window of 11.99 s" in line
    assert "GiB" in line
