"""Speed of the electrical models against a scipy ``solve_ivp`` implementation of the same
equations, as ratios measured in one run.

1. Switching model, a 20 ms window of the Ex. 10.6 drive (25 kHz regularly sampled PWM,
   PI + emf feed-forward, rotor at 300 rad/s, ±50 N·m square command): reatool's compiled
   exact-step loop (1 µs steps) against ``solve_ivp`` (DOP853) integrating the phase
   equations between the switching instants of every half carrier period.  Reported with
   the largest difference of the phase currents at the sampling instants.
2. Averaged model, a 100 s run (the Ex. 10.1 LQR rotor speed and torque command, a 500 V
   source behind 0.1 Ω, inputs held over 1 ms): reatool's compiled exact-lag step against
   ``solve_ivp`` (LSODA: the 64 µs torque lag makes the ODE stiff) on the model's own
   right-hand side, evaluated through numpy-wrapped CasADi (``ode()``).  Reported with
   the difference of the final energies, and with the difference over the first 5 s from
   a tight reference (Radau on each held interval).

Run: ``python benchmarks/bench_electrical.py`` (writes benchmarks/results/electrical.txt).
"""

from __future__ import annotations

import runpy
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from reatool.electrical.averaged import AveragedModel
from reatool.electrical.compiled import clear_cache
from reatool.electrical.drive import PWMControl, TorqueDrive
from reatool.electrical.machine import BLDCMachine
from reatool.electrical.motion import PrescribedMotion
from reatool.electrical.storage import VoltageSource
from reatool.electrical.switching import SwitchingModel

ROOT = Path(__file__).resolve().parents[1]
# the Ex. 10.1 LQR run's rotor motion, as the Ex. 10.7 example script computes it
ex10_1_lqr_motion = runpy.run_path(str(ROOT / "examples" / "ex10_7_terminal_voltage.py"),
                                   run_name="examples.ex10_7_terminal_voltage")[
                                       "ex10_1_lqr_motion"]
LINES: list[str] = []
RS, LS, KB, VDC, P = 0.11, 50e-6, 0.24588, 500.0, 2
F_SW = 25e3


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def best(fn, repeat: int = 3) -> tuple[float, object]:
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


# -- what a user would write with scipy -----------------------------------------------------
def fa(theta):
    th = np.mod(theta, 2 * np.pi)
    return np.interp(th, [0, np.pi / 6, 5 * np.pi / 6, 7 * np.pi / 6, 11 * np.pi / 6, 2 * np.pi],
                     [0, 1, 1, -1, -1, 0])


def shapes(theta_e):
    return np.array([fa(theta_e), fa(theta_e - 2 * np.pi / 3), fa(theta_e + 2 * np.pi / 3)])


def scipy_switching(omega, theta0, command, duration):
    th_half = 0.5 / F_SW
    kp = LS * 2 * np.pi * F_SW / 10
    ki = kp * RS / LS
    i = np.zeros(3)
    xi = np.zeros(3)
    out = []

    def rhs(t, cur, v):
        th_e = P / 2 * (theta0 + omega * t)
        e = KB * P / 2 * omega * shapes(th_e)
        vn = (v.sum() - e.sum()) / 3.0
        return (v - vn - RS * cur - e) / LS

    for k in range(int(round(duration / th_half))):
        t0 = k * th_half
        th_e = P / 2 * (theta0 + omega * t0)
        f = shapes(th_e)
        g = np.where(np.abs(f) > 1 - 1e-12, np.sign(f), 0.0)
        err = command(t0) / (P * KB) * g - i
        ff = KB * P / 2 * omega * shapes(th_e + P / 2 * omega * th_half / 2)

        def duty(x, err=err, ff=ff):
            v = kp * err + x + ff
            return 0.5 + (v - v.mean()) / VDC

        if np.all(np.abs(duty(xi) - 0.5) < 0.5):
            xi = xi + ki * th_half * err
        d = np.clip(duty(xi), 0.0, 1.0)
        rising = k % 2 == 0
        edges = t0 + (d if rising else 1 - d) * th_half
        cuts = np.unique(np.concatenate([[t0, t0 + th_half], edges]))
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if b - a < 1e-15:
                continue
            tm = 0.5 * (a + b)
            s = (tm < edges) if rising else (tm > edges)
            sol = solve_ivp(rhs, (a, b), i, method="DOP853", rtol=1e-8, atol=1e-8,
                            args=(s * VDC,))
            i = sol.y[:, -1]
        out.append(i.copy())
    return np.array(out)


def main() -> None:
    mc = BLDCMachine(Rs=RS, Ls=LS, Kb=KB, poles=P, rated_power=50e3, voltage=VDC)
    drive = TorqueDrive(mc, PWMControl(F_SW))

    say("# Electrical models: reatool against scipy solve_ivp (one run, same machine)")
    say()
    # 1. switching window
    omega, theta0, dur = 300.0, 0.1, 0.02

    def command(t):
        return np.where((np.asarray(t) % 0.01) < 0.005, 50.0, -50.0)

    motion = PrescribedMotion.constant_speed(omega, theta0)
    clear_cache()
    t = time.perf_counter()
    r = SwitchingModel(drive).simulate(dur, command, motion)
    first = time.perf_counter() - t
    t_rea, r = best(lambda: SwitchingModel(drive).simulate(dur, command, motion), 5)
    t_sp, ref = best(lambda: scipy_switching(omega, theta0, command, dur), 1)
    diff = np.abs(r.currents[19::20] - ref).max()
    say("1. Switching model, 20 ms at 25 kHz PWM (1000 half carrier periods, 20,000 steps)")
    say(f"   reatool compiled loop      {t_rea * 1e3:9.2f} ms  (first call incl. compile "
        f"{first:.2f} s)")
    say(f"   scipy solve_ivp segments   {t_sp * 1e3:9.1f} ms")
    say(f"   ratio                      {t_sp / t_rea:9.0f} x")
    say(f"   max |i_rea - i_scipy| at the samples: {diff:.2e} A "
        f"(peak current {np.abs(ref).max():.0f} A)")
    say()

    # 2. averaged 100 s run
    mot = ex10_1_lqr_motion(100.0, 1e-3, 0.01)
    tt, w, te = mot["t"], mot["omega"], mot["torque"]
    dt = 1e-3
    store = VoltageSource(VDC, 0.1)
    am = AveragedModel(drive, store, voltage_limit=False)
    motion2 = PrescribedMotion.from_samples(tt, w)
    clear_cache()
    t = time.perf_counter()
    ra = am.simulate(100.0, (tt, te), motion2, dt=dt)
    first = time.perf_counter() - t
    t_rea, ra = best(lambda: am.simulate(100.0, (tt, te), motion2, dt=dt), 3)
    f = am.ode()
    w_step = ra.omega_m
    cmd_step = ra.torque_command
    p0 = am.p0

    def rhs(tq, x):
        k = min(int(tq / dt), len(cmd_step) - 1)
        return np.asarray(f(x, cmd_step[k], w_step[k], p0)[0]).ravel()

    def run_scipy():
        return solve_ivp(rhs, (0.0, 100.0), am.initial_state(), method="LSODA",
                         max_step=dt, rtol=1e-6, atol=1e-6)

    t_sp, sol = best(run_scipy, 1)
    xe, xs = ra.states[-1], sol.y[:, -1]
    gross = np.sum(np.abs(ra.outputs["p_mechanical"])) * dt  # ∫|Te ω| dt
    rel = max(abs(xe[j] - xs[j]) for j in (2, 3, 4, 6)) / gross
    # who is right: a tight reference (Radau per held interval) over the first 5 s
    n5 = int(round(5.0 / dt))
    x = am.initial_state()
    for k in range(n5):
        x = solve_ivp(lambda _t, xx, k=k: np.asarray(f(xx, cmd_step[k], w_step[k], p0)[0])
                      .ravel(), (0.0, dt), x, method="Radau", rtol=1e-10, atol=1e-9).y[:, -1]
    g5 = np.sum(np.abs(ra.outputs["p_mechanical"][:n5])) * dt
    rel5 = max(abs(ra.states[n5, j] - x[j]) for j in (2, 3, 4, 6)) / g5
    say("2. Averaged model, 100 s with inputs held over 1 ms (100,000 steps)")
    say(f"   reatool compiled loop      {t_rea * 1e3:9.2f} ms  (first call incl. compile "
        f"{first:.2f} s)")
    say(f"   scipy solve_ivp (LSODA)    {t_sp * 1e3:9.1f} ms  ({sol.nfev} rhs calls)")
    say(f"   ratio                      {t_sp / t_rea:9.0f} x")
    say(f"   final energies (dc, store, copper, mechanical): largest difference "
        f"{rel:.1e} of the gross mechanical energy ∫|Te ω| dt = {gross / 1e3:.0f} kJ")
    say(f"   against a tight reference (Radau per held interval, first 5 s): {rel5:.1e} "
        f"(the difference above is LSODA's, at rtol 1e-6)")
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "electrical.txt").write_text("\n".join(LINES) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
