"""Speed of the closed-loop engine against what a user would otherwise write.

Measured in one run, reported as ratios:

1. SDOF+TMD under saturated state feedback, 100 s at 100 Hz: reatool's compiled runs
   (the compiled matrix-form loop, and the symbolic run Function compiled by CasADi)
   against a per-sample ``solve_ivp`` loop and against two C recurrences compiled with
   ``gcc -O3`` (exact discretisation): one that computes the wind inside, one that reads
   a precomputed forcing array.
2. 8-story building with Bouc–Wen stories and a TMD (RK4, 20 s at 100 Hz) against a
   per-sample ``solve_ivp`` loop.
3. 1,000 gain sets as one batch (the gain sets as rows of one state matrix, BLAS
   products) against a NumPy recurrence vectorised over the gain sets written here and
   against 1,000 sequential compiled runs (one compiled run timed, times 1,000).

Run: ``python benchmarks/bench_simulate.py`` (writes benchmarks/results/simulate.txt).
"""

from __future__ import annotations

import ctypes
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from reatool.control.basic import StateFeedback
from reatool.dynamics import build_plant, linearize
from reatool.excitation import Wind
from reatool.model import model_from_dict
from reatool.numerics import blas_threads, zoh_quadratic
from reatool.simulation import ClosedLoop, batch_state_feedback, design
from reatool.simulation._matrix_loop import step_disturbance
from reatool.simulation.disturbance import sample_data
from reatool.simulation.options import RunOptions

ROOT = Path(__file__).resolve().parents[1]
KIP = 4448.2216152605
LINES: list[str] = []


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def best(fn, repeat: int = 5) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def sdof_plant():
    d = tomllib.loads((ROOT / "models" / "sdof_tmd.toml").read_text())
    del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def wind_si():
    return Wind(amplitude=9.75 * KIP, frequency=1.0)


C_SOURCE = r"""
#include <math.h>
void run(int N, double dt, int nx, const double *Phi, const double *Gu, const double *Gw,
         const double *K, double umax, double p, double *peak) {
    double x[32] = {0}, xn[32];
    for (int i = 0; i < nx; ++i) peak[i] = 0.0;
    for (int k = 0; k < N; ++k) {
        double t = k * dt, w[3];
        for (int j = 0; j < 3; ++j) {
            double s = t + 0.5 * j * dt;
            w[j] = p * (3*sin(s) + 7*sin(2*s) + 5*sin(3*s) + 4*sin(4*s));
        }
        double u = 0.0;
        for (int i = 0; i < nx; ++i) u -= K[i] * x[i];
        if (u > umax) u = umax; else if (u < -umax) u = -umax;
        for (int i = 0; i < nx; ++i) {
            double a = Gu[i] * u;
            for (int j = 0; j < nx; ++j) a += Phi[i * nx + j] * x[j];
            for (int j = 0; j < 3; ++j) a += Gw[i * 3 + j] * w[j];
            xn[i] = a;
        }
        for (int i = 0; i < nx; ++i) {
            x[i] = xn[i];
            if (fabs(x[i]) > peak[i]) peak[i] = fabs(x[i]);
        }
    }
}
"""


C_PRECOMPUTED = r"""
#include <math.h>
void run(int N, int nx, const double *Phi, const double *Gu, const double *F,
         const double *K, double umax, double *peak) {
    double x[32] = {0}, xn[32];
    for (int i = 0; i < nx; ++i) peak[i] = 0.0;
    for (int k = 0; k < N; ++k) {
        double u = 0.0;
        for (int i = 0; i < nx; ++i) u -= K[i] * x[i];
        if (u > umax) u = umax; else if (u < -umax) u = -umax;
        for (int i = 0; i < nx; ++i) {
            double a = Gu[i] * u + F[k * nx + i];
            for (int j = 0; j < nx; ++j) a += Phi[i * nx + j] * x[j];
            xn[i] = a;
        }
        for (int i = 0; i < nx; ++i) {
            x[i] = xn[i];
            if (fabs(x[i]) > peak[i]) peak[i] = fabs(x[i]);
        }
    }
}
"""


def c_precomputed(lin, K, dt, W3, umax):
    """The C recurrence reading the forcing ``Γw w3`` of every step from an array
    (computed here with NumPy, not timed); returns a callable."""
    tmp = Path(tempfile.mkdtemp())
    (tmp / "pre.c").write_text(C_PRECOMPUTED)
    subprocess.run(["gcc", "-O3", "-march=native", "-fPIC", "-shared", "-o", str(tmp / "pre.so"),
                    str(tmp / "pre.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(tmp / "pre.so"))
    (_, _, _), (Phi, Gu, Gw) = zoh_quadratic(lin.A, lin.B, lin.H, dt)
    F = np.ascontiguousarray(W3 @ Gw.T)
    dp = ctypes.POINTER(ctypes.c_double)
    lib.run.argtypes = [ctypes.c_int, ctypes.c_int, dp, dp, dp, dp, ctypes.c_double, dp]
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (Phi, Gu.ravel(), F, K.ravel())]
    peak = np.zeros(Phi.shape[0])

    def call():
        lib.run(F.shape[0], Phi.shape[0], *[a.ctypes.data_as(dp) for a in arrs], umax,
                peak.ctypes.data_as(dp))
        return peak

    return call


def c_recurrence(lin, K, dt, N, umax, p):
    """Compile the C recurrence; return a callable and the compile time."""
    tmp = Path(tempfile.mkdtemp())
    (tmp / "rec.c").write_text(C_SOURCE)
    t = time.perf_counter()
    subprocess.run(["gcc", "-O3", "-march=native", "-fPIC", "-shared", "-o", str(tmp / "rec.so"),
                    str(tmp / "rec.c"), "-lm"], check=True)
    t_compile = time.perf_counter() - t
    lib = ctypes.CDLL(str(tmp / "rec.so"))
    (_, _, _), (Phi, Gu, Gw3) = zoh_quadratic(lin.A, lin.B, lin.H, dt)
    nx = Phi.shape[0]
    # the wind acts on floor1 only (row 0 of w); pick its three columns of Gw
    nw = lin.H.shape[1]
    Gw = Gw3[:, [0, nw, 2 * nw]].copy()
    dp = ctypes.POINTER(ctypes.c_double)
    lib.run.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_int, dp, dp, dp, dp,
                        ctypes.c_double, ctypes.c_double, dp]
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (Phi, Gu.ravel(), Gw, K.ravel())]
    peak = np.zeros(nx)

    def call():
        lib.run(N, dt, nx, *[a.ctypes.data_as(dp) for a in arrs], umax, p,
                peak.ctypes.data_as(dp))
        return peak

    return call, t_compile


def numpy_rhs(plant, bw=None):
    """The right-hand side a user writes in NumPy: ``A x + B u + H w`` — exact for the
    linear building and for the z, v rows of a Bouc–Wen one (its restoring force is
    linear in drift and ν) — with the Bouc–Wen rate law for the ν rows."""
    lin = linearize(plant)
    A, B, H = lin.A, lin.B, lin.H
    n = plant.n_measured // 2
    rows = np.arange(plant.n_measured, plant.n_x)
    stories = [plant.state_index(s.replace(".bw", ".v")) for s in plant.state_names[2 * n:]]

    def rhs(t, x, u, w):
        dx = A @ x + B @ u + H @ w
        if bw is not None and rows.size:
            Ah, be, ga, ne, Dy = bw
            zd, nu = x[stories], x[rows]
            dx[rows] = (Ah * zd - be * np.abs(zd) * np.abs(nu) ** (ne - 1) * nu
                        - ga * zd * np.abs(nu) ** ne) / Dy
        return dx

    return rhs


def solve_ivp_loop(plant, rhs, K, Ts, duration, excite, umax, rtol=1e-8):
    """The baseline: one solve_ivp per sample step with the input held."""
    x = np.zeros(plant.n_x)
    n = round(duration / Ts)
    peak = np.zeros(plant.n_x)
    for k in range(n):
        u = np.clip(-(K @ x[:K.shape[1]]), -umax, umax)  # mechanical states
        sol = solve_ivp(lambda t, xx, u=u: rhs(t, xx, u, excite(t)), (k * Ts, (k + 1) * Ts),
                        x, rtol=rtol, atol=1e-12)
        x = sol.y[:, -1]
        peak = np.maximum(peak, np.abs(x))
    return peak


def bench_sdof() -> None:
    say("## 1. SDOF+TMD, saturated LQR state feedback, 100 s at 100 Hz (dt = Ts = 0.01 s)")
    plant = sdof_plant()
    Kf = np.array([[-128.0780, 1.8746, 37.5252, 5.8866]])
    K = (Kf / plant.state_scale[None, :]) * plant.input_scale[:, None]
    umax = 20 * KIP
    wind = wind_si()
    opt = RunOptions(100.0, 0.01, 0.01, force_limit=umax, energy=False)
    t = time.perf_counter()
    loop = ClosedLoop(plant, design(plant, StateFeedback(K), opt, [wind]), opt)
    W = loop.data([wind])
    _ = loop.c_loop.source
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    _ = loop.c_loop.library
    t_compile = time.perf_counter() - t
    # the compiled loop on prepared data (the disturbance of every step, the initial
    # state): what the "compiled run" measured
    W3 = step_disturbance(W, plant.n_w, 1)
    init = loop.initial_state()[None, :]
    times = np.arange(loop.N) * opt.Ts
    ml, core = loop.matrix_loop, loop.c_loop.core

    def engine():
        with blas_threads(1):
            return ml.run(W3[None, :, :], init, times, [loop.N], core)

    engine()
    t_ours = best(engine, 20)
    t_full = best(lambda: loop.run([wind], engine="compiled"), 10)
    t = time.perf_counter()
    F_mx = loop.function(W)
    t_build_sym = time.perf_counter() - t
    t = time.perf_counter()
    F = loop.function(W, compile=True)
    t_compile_sym = time.perf_counter() - t
    F(plant.p0, [])
    t_jit = best(lambda: F(plant.p0, []), 20)
    t_mx = best(lambda: F_mx(plant.p0, []), 3)
    A, O = F(plant.p0, [])
    lin = linearize(plant)
    c_call, c_compile = c_recurrence(lin, K, 0.01, 10000, umax, 9.75 * KIP)
    c_call()
    t_c = best(c_call, 50)
    c_pre = c_precomputed(lin, K, 0.01, W3, umax)
    c_pre()
    t_cpre = best(c_pre, 50)
    # the C loops and reatool compute the same answer
    peak_c, peak_pre = c_call().copy(), c_pre().copy()
    X = np.array(O)[: plant.n_x, :]  # states at the step starts (one sub-step per sample)
    peak_ours = np.maximum(np.abs(X).max(axis=1), np.abs(np.array(A)[: plant.n_x, -1]))
    res = engine()[0]
    peak_loop = np.maximum(np.abs(res.records["X"]).max(axis=0), np.abs(res.final[:4]))
    agree = max(np.abs(peak_c - peak_ours).max(), np.abs(peak_pre - peak_ours).max(),
                np.abs(peak_loop - peak_ours).max()) / np.abs(peak_c).max()
    wind_w = lambda t: np.array([wind.force(np.array([t]), 1)[0, 0], 0.0])  # noqa: E731
    t = time.perf_counter()
    peak_ivp = solve_ivp_loop(plant, numpy_rhs(plant), K, 0.01, 100.0, wind_w, umax)
    t_ivp = time.perf_counter() - t
    agree_ivp = np.abs(peak_ivp - peak_ours).max() / np.abs(peak_ivp).max()
    say(f"reatool compiled loop: build {t_build:.3f} s, compile (gcc) {t_compile:.3f} s")
    say(f"reatool compiled loop run    {t_ours * 1e3:8.3f} ms   (with data and Result: "
        f"{t_full * 1e3:.2f} ms)")
    say(f"reatool symbolic run: build {t_build_sym:.3f} s, compile {t_compile_sym:.3f} s, "
        f"run {t_jit * 1e3:.3f} ms compiled, {t_mx * 1e3:.2f} ms uncompiled (VM)")
    say(f"C recurrence, wind inside    {t_c * 1e3:8.3f} ms   (compile {c_compile:.2f} s)")
    say(f"C recurrence, forcing array  {t_cpre * 1e3:8.3f} ms")
    say(f"solve_ivp loop               {t_ivp * 1e3:8.1f} ms")
    say(f"speed-up vs solve_ivp loop: {t_ivp / t_ours:8.0f}x   (target >= 300x)")
    say(f"ratio to the C recurrence with the wind inside:  {t_ours / t_c:6.2f}x (symbolic "
        f"compiled {t_jit / t_c:.2f}x)   (target <= 5x)")
    say(f"ratio to the C recurrence with a forcing array:  {t_ours / t_cpre:6.2f}x (symbolic "
        f"compiled {t_jit / t_cpre:.2f}x)")
    say(f"peak-state agreement: C {agree:.1e}, solve_ivp {agree_ivp:.1e} (relative)")
    say()


def bench_8story_bouc_wen() -> None:
    say("## 2. 8-story, Bouc–Wen stories + top TMD, LQR-type feedback, RK4, 20 s at 100 Hz")
    d = tomllib.loads((ROOT / "models" / "fixed8_tmd.toml").read_text())
    for st in d["story"]:
        st["hysteresis"] = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5, "n": 2,
                            "yield_displacement": 0.01}
    plant = build_plant(model_from_dict(d))
    wind = Wind(amplitude=43.37e3, frequency=1.0, profile="linear")
    K = np.zeros((1, plant.n_measured))
    K[0, plant.state_index("floor8.v")] = -2e5  # a velocity feedback
    umax = 500e3
    opt = RunOptions(20.0, 0.01, 0.01, force_limit=umax, energy=False)
    t = time.perf_counter()
    loop = ClosedLoop(plant, design(plant, StateFeedback(K), opt, [wind]), opt)
    W = loop.data([wind])
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    F = loop.function(W, compile=True)
    t_compile = time.perf_counter() - t
    F(plant.p0, [])
    t_ours = best(lambda: F(plant.p0, []), 5)
    A, O = F(plant.p0, [])

    def w_of(t):
        return np.concatenate([wind.force(np.array([t]), 8)[:, 0], [0.0]])

    t = time.perf_counter()
    rhs = numpy_rhs(plant, bw=(1.0, 0.5, 0.5, 2.0, 0.01))
    peak_ivp = solve_ivp_loop(plant, rhs, K, 0.01, 20.0, w_of, umax)
    t_ivp = time.perf_counter() - t
    X = np.array(O)[: plant.n_x, :]
    peak = np.maximum(np.abs(X).max(axis=1), np.abs(np.array(A)[: plant.n_x, -1]))
    agree = np.abs(peak[:18] - peak_ivp[:18]).max() / np.abs(peak_ivp[:18]).max()
    say(f"reatool build {t_build:.3f} s, compile {t_compile:.2f} s, run {t_ours * 1e3:.2f} ms")
    say(f"solve_ivp loop {t_ivp:.2f} s")
    say(f"speed-up vs solve_ivp loop: {t_ivp / t_ours:8.0f}x   (target >= 50x)")
    say(f"peak-state agreement with solve_ivp (rtol 1e-8): {agree:.1e}")
    say()


def bench_batch(n_sets: int = 1000) -> None:
    say(f"## 3. {n_sets} gain sets, SDOF+TMD, 100 s at 100 Hz: peak and RMS of drift, "
        "displacement, stroke, force, power; actuator energies")
    plant = sdof_plant()
    Kf = np.array([-128.0780, 1.8746, 37.5252, 5.8866])
    K0 = Kf / plant.state_scale * plant.input_scale[0]
    rng = np.random.default_rng(1)
    Ks = K0[None, :] * (1 + 0.3 * rng.uniform(-1, 1, (n_sets, 1)))
    umax = 20 * KIP
    wind = wind_si()
    opt = RunOptions(100.0, 0.01, 0.01, force_limit=umax, energy=False)
    t = time.perf_counter()
    outs = ["floor1.drift", "floor1.disp", "tmd.stroke", "tmd.force", "tmd.power"]
    run, _ = batch_state_feedback(plant, Ks, [wind], opt, outputs=outs, function_only=True)
    t_build = time.perf_counter() - t
    run()
    t_batch = best(run, 3)
    bm = run()
    # NumPy recurrence vectorised over the gain sets, same discretisation and outputs
    lin = linearize(plant)
    (_, _, _), (Phi, Gu, Gw) = zoh_quadratic(lin.A, lin.B, lin.H, 0.01)
    W = sample_data([wind], plant, opt)
    sel = [lin.output_names.index(n) for n in outs]
    C, D, Dw = lin.C[sel], lin.D[sel], lin.Dw[sel]
    names = lin.output_names
    Cf, Df = lin.C[names.index("tmd.force")], lin.D[names.index("tmd.force")]
    Cv = lin.C[names.index("tmd.stroke_velocity")]
    pr = outs.index("tmd.power")

    def numpy_run():
        X = np.zeros((4, n_sets))
        peak = np.zeros((C.shape[0], n_sets))
        sq = np.zeros_like(peak)
        KT = Ks.T
        for k in range(W.shape[1]):
            w3 = W[:, k]
            U = np.clip(-(KT * X).sum(axis=0, keepdims=True), -umax, umax)
            Y = C @ X + D @ U + (Dw @ w3[:2])[:, None]
            Y[pr] = (Cf @ X + Df @ U) * (Cv @ X)
            np.maximum(peak, np.abs(Y), out=peak)
            sq += Y * Y
            X = Phi @ X + Gu @ U + (Gw @ w3)[:, None]
        return peak, sq

    t_np = best(numpy_run, 1)
    peak_np, _ = numpy_run()
    agree = np.abs(bm.peak.T - peak_np).max() / np.abs(peak_np).max()
    # one compiled run of the loop with one gain set (the others cost the same), x 1000
    loop = ClosedLoop(plant, design(plant, StateFeedback(Ks[:1]), opt, [wind]), opt)
    _ = loop.c_loop.library
    W3 = step_disturbance(loop.data([wind]), plant.n_w, 1)[None, :, :]
    init = loop.initial_state()[None, :]
    times = np.arange(loop.N) * opt.Ts
    ml, core = loop.matrix_loop, loop.c_loop.core
    t_one = best(lambda: ml.run(W3, init, times, [loop.N], core), 10)
    t_seq = t_one * n_sets
    say(f"reatool batch setup {t_build:.2f} s, run {t_batch:.3f} s")
    say(f"NumPy vectorised recurrence {t_np:.3f} s; {n_sets} sequential compiled runs "
        f"{t_seq:.3f} s (one timed: {t_one * 1e3:.3f} ms)")
    say(f"batch / NumPy: {t_batch / t_np:.2f}x  (target <= 2x)")
    say(f"sequential / batch: {t_seq / t_batch:.1f}x  (target >= 10x)")
    say(f"peak agreement with NumPy: {agree:.1e}")
    say()


def main() -> None:
    py = sys.version.split()[0]
    say(f"# reatool simulation benchmarks ({time.strftime('%Y-%m-%d')}, python {py})")
    say()
    bench_sdof()
    bench_8story_bouc_wen()
    bench_batch()
    out = ROOT / "benchmarks" / "results" / "simulate.txt"
    out.write_text("\n".join(LINES) + "\n")


if __name__ == "__main__":
    main()
