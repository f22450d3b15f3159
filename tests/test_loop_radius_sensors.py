"""The stability check of a run on an estimate judges the loop that runs: the plant, the
sensors' filters and gain errors, the Kalman filter and the gain, built here by hand from
the SDOF + TMD matrices (in, kip, s: the model's units, in which the Python API reads
its numbers), python-control's ``lqr``/``dlqe`` and scipy's
Butterworth filter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

import reatool as rt
from reatool.dynamics.linearize import linearize, mechanical
from reatool.simulation.diagnosis import loop_spectral_radius

control = pytest.importorskip("control")

ROOT = Path(__file__).resolve().parent.parent
T = 0.02


def _sensors(gain_error):
    return [{"name": "a", "measures": "floor1.acc", "noise": 0.05, "seed": 3,
             "filter": {"kind": "butterworth", "order": 2, "cutoff": "8 Hz"}},
            {"name": "s", "measures": "tmd.stroke", "noise": 1e-3, "seed": 4,
             "gain_error": gain_error}]


def _zoh(A, B, tau=T):
    n, m = B.shape
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * tau)
    return E[:n, :n], E[:n, n:]


def _plant(ks):
    """States [zs, zd, zs', zd'] (zd relative to the structure), force on the damper;
    disturbances: the wind on the structure, the ground acceleration."""
    ms, cs, md, cd, kd = 104.0, 2.08, 2.08, 0.137, 1.73
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-ks / ms, kd / ms, -cs / ms, cd / ms],
                  [ks / ms, -kd * (1 / md + 1 / ms), cs / ms, -cd * (1 / md + 1 / ms)]])
    B = np.array([[0], [0], [-1 / ms], [1 / md + 1 / ms]])
    G = np.array([[0, 0], [0, 0], [1 / ms, -1.0], [-1 / ms, 0]])
    return A, B, G


def _reference_radius(gain_error, ks_true=104.0, delay=0.0):
    """Spectral radius of the sampled LQG loop: state [x, s_f, u_{k-1}, x_hat (6)]; an
    actuator delay d <= T applies u_{k-1} over the first d of each sample."""
    A, B, G = _plant(104.0)
    K, _, _ = control.lqr(A, B, np.diag([2000.0, 1, 1, 1]), np.array([[0.1]]))
    b, a = ss.butter(2, 8.0, fs=1 / T)
    Af, Bf, Cf, Df = (np.atleast_2d(v) for v in ss.tf2ss(b, a))

    def model(A, B, G):
        Ad, BG = _zoh(A, np.hstack([B, G]))
        Bd, Gd = BG[:, :1], BG[:, 1:]
        E0, Bd = _zoh(A, B, T - delay)
        B1 = E0 @ _zoh(A, B, delay)[1]
        cacc, dacc = A[2], B[2, 0]          # floor1's absolute acceleration
        Aa = np.zeros((6, 6))
        Aa[:4, :4], Aa[4:, :4], Aa[4:, 4:] = Ad, Bf @ cacc[None], Af
        Ba = np.vstack([Bd, np.zeros((2, 1))])
        Bp = np.vstack([B1, Bf * dacc])      # the held input u_{k-1}
        Ga = np.vstack([Gd, Bf @ np.array([[G[2, 0], 0.0]])])  # the wind reaches the filter
        Ca = np.zeros((2, 6))
        Ca[0, :4], Ca[0, 4:], Ca[1, 1] = Df[0, 0] * cacc, Cf[0], 1.0
        Da = np.array([[Df[0, 0] * dacc], [0.0]])
        return Aa, Ba, Bp, Ga, Ca, Da

    Aa, Ba, Bp, Ga, Ca, Da = model(A, B, G)
    # no excitation given: the process noise (1 kip, 1 in/s^2) on every entry; the wind
    # reaches the accelerometer directly (F), correlating the readings' and process noise
    Fa = np.zeros((2, 2))
    Fa[0, 0] = Df[0, 0] * G[2, 0]
    S = Ga @ Fa.T
    R = np.diag([0.05 ** 2, 1e-3 ** 2]) + Fa @ Fa.T
    P = sla.solve_discrete_are(Aa.T, Ca.T, Ga @ Ga.T, R, s=S)
    Sig = Ca @ P @ Ca.T + R
    M, N = P @ Ca.T @ np.linalg.inv(Sig), S @ np.linalg.inv(Sig)
    if Fa[0, 0] == 0:  # python-control's dlqe where the loads do not enter the readings
        raise AssertionError("the wind should reach the accelerometer")
    At, Bt, Bpt, _, Ct, Dt = model(*_plant(ks_true))
    E = np.diag([1.0, 1.0 + gain_error])
    Ka = np.hstack([K, np.zeros((1, 2))])
    n = 13
    X, Up, Xp = (np.zeros((6, n)), np.zeros((1, n)), np.zeros((6, n)))
    X[:, :6], Up[0, 6], Xp[:, 7:] = np.eye(6), 1.0, np.eye(6)
    e = E @ (Ct @ X + Dt @ Up) - Ca @ Xp - Da @ Up      # the innovation
    xc = Xp + M @ e
    u = -Ka @ xc
    F = np.vstack([At @ X + Bt @ u + Bpt @ Up, u, Aa @ xc + Ba @ u + Bp @ Up + N @ e])
    return float(np.abs(np.linalg.eigvals(F)).max())


@pytest.mark.parametrize("gain_error", [0.0, 0.03])
def test_an_lqg_run_is_judged_on_its_whole_loop(gain_error):
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=_sensors(gain_error), process_noise=1.0)
    rt.design(plant, c, sample_time=T)
    ref = _reference_radius(gain_error)
    assert loop_spectral_radius(c, T) == pytest.approx(ref, rel=1e-9)
    # 0.994 on the true state; 1.005 with the gain error: the run diverges
    assert (ref > 1.0) == (gain_error > 0)


def test_a_nominal_lqg_on_a_stiffer_building(tmp_path):
    """A design held on the nominal model (a sweep's ``sweep_design = "nominal"``): the
    sensors read the run's building, the estimator keeps its model."""
    text = (ROOT / "models/sdof_tmd.toml").read_text()
    assert text.count("stiffness = 104.0") == 1
    f = tmp_path / "stiff.toml"
    f.write_text(text.replace("stiffness = 104.0", "stiffness = 130.0"))
    nominal = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    stiff = rt.build_plant(rt.load_model(f), hysteresis=False)
    c = rt.controller(nominal, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=_sensors(0.0), process_noise=1.0)
    rt.design(nominal, c, sample_time=T)
    rho = loop_spectral_radius(c, T, linear=mechanical(linearize(stiff)), plant=stiff)
    assert rho == pytest.approx(_reference_radius(0.0, ks_true=130.0), rel=1e-9)
    assert rho != pytest.approx(_reference_radius(0.0), rel=1e-6)


@pytest.mark.parametrize("gain_error", [0.0, 0.2])
def test_proportional_feedback_of_a_filtered_reading_is_judged_with_its_filter(gain_error):
    """u = +K r of a displacement sensor behind a 2 Hz Butterworth filter: the filter's lag
    makes the loop unstable (1.0007 against 0.9997 on the true displacement)."""
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    sensor = {"name": "d", "measures": "floor1.disp", "noise": 1e-3, "seed": 1,
              "gain_error": gain_error,
              "filter": {"kind": "butterworth", "order": 2, "cutoff": "2 Hz"}}
    c = rt.controller(plant, "proportional", name="P", output="floor1.disp", gain=100.0,
                      sensors=[sensor])
    rt.design(plant, c, sample_time=T)
    A, B, _ = _plant(104.0)
    Ad, Bd = _zoh(A, B)
    b, a = ss.butter(2, 2.0, fs=1 / T)
    Af, Bf, Cf, Df = (np.atleast_2d(v) for v in ss.tf2ss(b, a))
    Cy = np.array([[1.0, 0, 0, 0]])
    g = 100.0 * (1 + gain_error)
    F = np.block([[Ad + g * Bd @ Df @ Cy, g * Bd @ Cf], [Bf @ Cy, Af]])
    ref = float(np.abs(np.linalg.eigvals(F)).max())
    assert ref > 1.0
    assert loop_spectral_radius(c, T) == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("delay", [0.005, 0.02])
def test_a_delayed_lqg_loop(delay):
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=_sensors(0.03), process_noise=1.0)
    rt.design(plant, c, sample_time=T, delay=delay, dt=0.005, duration=1.0)
    ref = _reference_radius(0.03, delay=delay)
    assert loop_spectral_radius(c, T, delay) == pytest.approx(ref, rel=1e-9)


def test_no_radius_for_a_delay_the_estimator_does_not_model():
    """Beyond a sample the estimator's model holds one sample of the delay: its loop is
    not the run's, and no spectral radius is given for it."""
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=_sensors(0.0), process_noise=1.0)
    rt.design(plant, c, sample_time=T, delay=0.03, dt=0.005, duration=1.0)
    assert loop_spectral_radius(c, T, 0.03) is None
