"""Speed at the size of real buildings, against what a user writes instead.

1. N-story shear buildings (N = 1, 2, 5, 10, 20, 50, 100, 200) with a tuned mass damper
   on the top floor (2N + 2 states), linear, LQR state feedback designed by reatool,
   20 s at dt = Ts = 0.01 s (2,000 samples), no energy accounting.  Columns: build (model
   to a runnable loop, with the design), compile (the C loop, cold cache), one run under
   wind (compiled; also the BLAS stepping path), 44 records at once (one call) against
   44 separate compiled runs, 1,000 gain sets at once (peaks and RMS of four outputs);
   against a NumPy exact-ZOH loop one record at a time and all 44 records as one matrix
   recurrence, a C loop with precomputed forcing (dense matrix–vector, gcc -O3) and the
   per-sample solve_ivp loop (timed over the first second, scaled to 20 s for N > 20).
   A growth exponent is fitted to each column (N ≥ 10).
2. Bouc–Wen stories (every story hysteretic), velocity feedback, RK4, 20 s at 100 Hz:
   8 and 100 stories against a NumPy RK4 loop, a C RK4 loop with the same step (dense
   linear part) and the per-sample solve_ivp loop.
3. End to end: ``reatool run`` of a 200-story study (10 s, passive + LQR), of the
   quickstart against benchmarks/quickstart_numpy.py, and ``reatool --help``.
4. The issue's targets, met or not, with the numbers.

The 44 records are synthetic Kanai–Tajimi ground motions (seeds 0–43, peak 3 m/s²).
Times are the best of several repetitions (0.25 s of them at least; single-threaded
BLAS); pin to one core on a shared machine: ``taskset -c 0 python
benchmarks/bench_scale.py`` (``--quick``: N up to 50).  Writes
benchmarks/results/scale.txt.
"""

from __future__ import annotations

import ctypes
import os
import platform
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CACHE = tempfile.mkdtemp(prefix="reatool-bench-cache-")
os.environ["REATOOL_CACHE"] = CACHE  # a cold cache: compile times are compile times

from reatool.control.basic import StateFeedback  # noqa: E402
from reatool.control.lqr import LQRController  # noqa: E402
from reatool.dynamics import build_plant, linearize  # noqa: E402
from reatool.excitation import Wind  # noqa: E402
from reatool.excitation.synthetic import kanai_tajimi  # noqa: E402
from reatool.model import model_from_dict  # noqa: E402
from reatool.numerics import blas_threads, zoh  # noqa: E402
from reatool.simulation import (  # noqa: E402
    ClosedLoop,
    batch_state_feedback,  # noqa: E402
    design,
)
from reatool.simulation._matrix_loop import (  # noqa: E402
    active_entries,
    compact_w3,
    step_disturbance,
)
from reatool.simulation.disturbance import sample_data  # noqa: E402
from reatool.simulation.options import RunOptions  # noqa: E402

LINES: list[str] = []
NS = (1, 2, 5, 10, 20, 50, 100, 200)
DURATION, DT = 20.0, 0.01
N_REC, N_GAINS = 44, 1000
BW = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5, "n": 2, "yield_displacement": 0.01}


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def best(fn, repeat: int = 5, budget: float = 0.25) -> float:
    """The best time of at least ``repeat`` calls, called again until ``budget`` seconds
    are spent (at most 1000 calls): a sub-millisecond call gets enough tries for a noisy
    machine's best, and every contestant the same rule."""
    ts: list[float] = []
    start = time.perf_counter()
    while len(ts) < repeat or (time.perf_counter() - start < budget and len(ts) < 1000):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def reps(n: int) -> int:
    return 5 if n <= 20 else (3 if n <= 50 else 2)


def model_dict(n: int, hysteresis: bool = False) -> dict:
    """An n-story shear building (m, kN, s) with a mass damper on the top floor."""
    stories = []
    for i in range(n):
        s = {"name": f"floor{i + 1}", "mass": 345.6,
             "damping": 490.0 * (1 - 0.5 * i / n), "stiffness": 3.4e5 * (1 - 0.6 * i / n)}
        if hysteresis:
            s["hysteresis"] = dict(BW)
        stories.append(s)
    return {"name": f"{n}-story", "units": {"length": "m", "force": "kN", "time": "s"},
            "story": stories,
            "damper": [{"name": "tmd", "host": f"floor{n}", "mass": 0.02 * 345.6 * n,
                        "damping": 50.0, "stiffness": 800.0}]}


def wind():
    return Wind(amplitude=43.37e3, frequency=1.0, profile="linear")


def records() -> list:
    return [kanai_tajimi(DURATION + 1.0, 0.01, ground_frequency=15.6, ground_damping=0.6,
                         peak=3.0, seed=i, name=f"kt{i}") for i in range(N_REC)]


# --- what a user writes ---------------------------------------------------------------

C_LINEAR = r"""
#include <math.h>
#include <string.h>
/* x+ = Phi x + Gu u + F_k, u = -K x: dense row-major matrix-vector, forcing precomputed */
void run(int N, int nx, const double *Phi, const double *Gu, const double *K,
         const double *F, double *X) {
    double x[1024], xn[1024];
    memset(x, 0, sizeof(double) * nx);
    for (int k = 0; k < N; ++k) {
        double u = 0.0;
        for (int i = 0; i < nx; ++i) u -= K[i] * x[i];
        memcpy(X + (size_t)k * nx, x, sizeof(double) * nx);  /* the state at the step's start */
        for (int i = 0; i < nx; ++i) {
            double a = F[(size_t)k * nx + i] + Gu[i] * u;
            const double *r = Phi + (size_t)i * nx;
            for (int j = 0; j < nx; ++j) a += r[j] * x[j];
            xn[i] = a;
        }
        memcpy(x, xn, sizeof(double) * nx);
    }
}

/* RK4 of x' = A x + B u + H w with the Bouc-Wen rows nu' = rate(rd, nu), the same step:
   dense A (rows of the nu states zero), w the quadratic through its 3 values (Hw given) */
static void rhs(int nx, int nm, int nh, const double *A, const double *Bu, const double *Hw,
                const double *x, const int *vrow, const double *bw, double *d) {
    for (int i = 0; i < nx; ++i) {
        double a = Bu[i] + Hw[i];
        const double *r = A + i * nx;
        for (int j = 0; j < nx; ++j) a += r[j] * x[j];
        d[i] = a;
    }
    for (int h = 0; h < nh; ++h) {
        double rd = x[vrow[h]], nu = x[nm + h], an = fabs(nu) + 1e-300;
        d[nm + h] = (bw[0] * rd - bw[1] * fabs(rd) * pow(an, bw[3] - 1) * nu
                     - bw[2] * rd * pow(an, bw[3])) / bw[4];
    }
}
void run_rk4(int N, int nx, int nm, int nh, double dt, const double *A, const double *B,
             const double *K, double umax, const double *Hw3, const int *vrow,
             const double *bw, double *X) {
    double x[2048], k1[2048], k2[2048], k3[2048], k4[2048], xs[2048], Bu[2048], Hw[2048];
    memset(x, 0, sizeof(double) * nx);
    for (int k = 0; k < N; ++k) {
        double u = 0.0;
        for (int i = 0; i < nm; ++i) u -= K[i] * x[i];
        if (u > umax) u = umax; else if (u < -umax) u = -umax;
        for (int i = 0; i < nx; ++i) Bu[i] = B[i] * u;
        const double *H0 = Hw3 + (size_t)k * 3 * nx, *Hm = H0 + nx, *H1 = Hm + nx;
        rhs(nx, nm, nh, A, Bu, H0, x, vrow, bw, k1);
        for (int i = 0; i < nx; ++i) xs[i] = x[i] + 0.5 * dt * k1[i];
        rhs(nx, nm, nh, A, Bu, Hm, xs, vrow, bw, k2);
        for (int i = 0; i < nx; ++i) xs[i] = x[i] + 0.5 * dt * k2[i];
        rhs(nx, nm, nh, A, Bu, Hm, xs, vrow, bw, k3);
        for (int i = 0; i < nx; ++i) xs[i] = x[i] + dt * k3[i];
        rhs(nx, nm, nh, A, Bu, H1, xs, vrow, bw, k4);
        for (int i = 0; i < nx; ++i) x[i] += dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        memcpy(X + (size_t)k * nx, x, sizeof(double) * nx);
    }
}
"""

_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)


def c_library() -> tuple[ctypes.CDLL, float]:
    tmp = Path(tempfile.mkdtemp())
    (tmp / "user.c").write_text(C_LINEAR)
    t = time.perf_counter()
    subprocess.run(["gcc", "-O3", "-march=native", "-fPIC", "-shared", "-o",
                    str(tmp / "user.so"), str(tmp / "user.c"), "-lm"], check=True)
    t_c = time.perf_counter() - t
    lib = ctypes.CDLL(str(tmp / "user.so"))
    lib.run.argtypes = [ctypes.c_int, ctypes.c_int] + [_DP] * 5
    lib.run_rk4.argtypes = ([ctypes.c_int] * 4 + [ctypes.c_double] + [_DP] * 3
                            + [ctypes.c_double, _DP, _IP, _DP, _DP])
    return lib, t_c


def ptr(a):
    return a.ctypes.data_as(_IP if a.dtype == np.int32 else _DP)


def user_matrices(plant, dt):
    """Exact ZOH of the building (input and disturbance held over the step)."""
    lin = linearize(plant)
    Phi, G = zoh(lin.A, np.hstack([lin.B, lin.H]), dt)
    return lin, Phi, G[:, :plant.n_u], G[:, plant.n_u:]


def numpy_loop(Phi, Gu, Gw, K, Wk):
    """The NumPy exact-ZOH loop a user writes: one column, or a matrix of them."""
    x = np.zeros((Phi.shape[0],) + Wk.shape[2:])
    X = np.empty((Wk.shape[0],) + x.shape)
    for k in range(Wk.shape[0]):
        u = -(K @ x)
        X[k] = x
        x = Phi @ x + Gu @ u + Gw @ Wk[k]
    return X


def ivp_loop(plant, K, wfun, n_samples, dt):
    lin = linearize(plant)
    A, B, H = lin.A, lin.B, lin.H
    x = np.zeros(plant.n_x)
    for k in range(n_samples):
        u = -(K @ x)
        sol = solve_ivp(lambda t, xx, u=u: A @ xx + B @ u + H @ wfun(t), (k * dt, (k + 1) * dt),
                        x, rtol=1e-8, atol=1e-12)
        x = sol.y[:, -1]
    return x


def wind_w(plant, n):
    w = wind()
    nw = plant.n_w

    def f(t):
        out = np.zeros(nw)
        out[:n] = w.force(np.array([t]), n)[:, 0]
        return out

    return f


def fit(ns, ts) -> float:
    pts = [(n, t) for n, t in zip(ns, ts, strict=True) if n >= 10 and t and t > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


# --- 1. linear buildings ------------------------------------------------------------------

def engine_time(loop, ex, core, repeat: int) -> float:
    """The engine's call on prepared data: the disturbance of every step (the entries
    that act, as ``ClosedLoop.run`` samples them) and the initial state given (as the
    NumPy and C loops get theirs, the C loop its forcing precomputed), records X, Y, U
    (and energies where the run has them) returned."""
    n_w = loop.plant.n_w
    W3 = step_disturbance(loop.data(ex), n_w, loop.n_sub)[None, :, :]
    active = active_entries(W3, n_w)
    W3 = np.ascontiguousarray(compact_w3(W3, active, n_w))
    init = loop.initial_state()[None, :]
    times = np.arange(loop.N) * loop.options.Ts
    ml = loop.matrix_loop

    def call():
        with blas_threads(1):
            return ml.run(W3, init, times, [loop.N], core, active)

    call()
    return best(call, repeat)


def linear_row(n: int, lib, recs, opt) -> list:
    """One row of the linear table (see the module docstring)."""
    r = reps(n)
    t = time.perf_counter()
    plant = build_plant(model_from_dict(model_dict(n)))
    nm = plant.n_measured
    Q = np.zeros((nm, nm))
    for i in range(n):
        Q[i, i] = 1e5
    c = design(plant, LQRController(Q, np.array([[1e-10]])), opt, [wind()])
    loop = ClosedLoop(plant, c, opt)
    _ = loop.c_loop.source  # everything but the compile
    _ = loop.modal_loop  # the modal engine's eigenvectors
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    _ = loop.c_loop.library
    t_compile = time.perf_counter() - t
    ex = [wind()]
    t_run = engine_time(loop, ex, loop.c_loop.core, r)
    t_api = best(lambda: loop.run(ex, engine="compiled"), r)
    t_blas = best(lambda: loop.run(ex, engine="blas"), r)
    sets = [[rec] for rec in recs]
    loop.run_batch(sets[:2], engine="compiled")
    # the one call on the modal engine where the loop has one, else compiled (as the
    # separate runs: its code compiled already)
    p44 = "modal" if loop.modal_loop is not None else "compiled"
    eng44 = loop.run_batch(sets, engine=p44)[0].info["engine"]
    t_44 = best(lambda: loop.run_batch(sets, engine=p44), max(1, r - 1))
    t_sep = best(lambda: [loop.run(s, engine="compiled") for s in sets], max(1, r - 1))
    # what a record-suite evaluation reads: the peaks of four outputs of every record
    outs = [f"floor{n}.disp", "tmd.stroke", "tmd.force", "tmd.power"]

    def peaks(results):
        return [[np.abs(res.output(o)).max() for o in outs] for res in results]

    t_44p = best(lambda: peaks(loop.run_batch(sets, engine=p44)), max(1, r - 1))
    t_sepp = best(lambda: peaks([loop.run(s, engine="compiled") for s in sets]), max(1, r - 1))
    # 1,000 gain sets: the design's gain scaled by 0.7 ... 1.3
    K = c.K
    scale = np.linspace(0.7, 1.3, N_GAINS)
    gains = K[None, :, :] * scale[:, None, None]
    run_k, _ = batch_state_feedback(plant, gains, ex, opt, outputs=outs,
                                    function_only=True)
    t_k = best(run_k, 1 if n >= 50 else 2)
    # the user's NumPy loop, the same plant and gain (held wind, exact ZOH)
    lin, Phi, Gu, Gw = user_matrices(plant, DT)
    W = sample_data(ex, plant, opt)  # the wind at the samples (first row block)
    Wk = W[:plant.n_w, :].T.copy()
    t_np = best(lambda: numpy_loop(Phi, Gu, Gw, K, Wk), r)
    Wr = np.stack([step_disturbance(sample_data(s, plant, opt), plant.n_w, 1)[:, :plant.n_w]
                   for s in sets], axis=2)  # (steps, n_w, 44)
    t_np44 = best(lambda: numpy_loop(Phi, Gu, Gw, K, Wr), max(1, r - 2))
    F = Wk @ Gw.T
    Xc = np.zeros((Wk.shape[0], plant.n_x))
    PhiC, GuC, KC, FC = (np.ascontiguousarray(a) for a in (Phi, Gu[:, 0], K[0], F))
    t_c = best(lambda: lib.run(Wk.shape[0], plant.n_x, ptr(PhiC), ptr(GuC), ptr(KC),
                               ptr(FC), ptr(Xc)), r)
    X_np = numpy_loop(Phi, Gu, Gw, K, Wk)
    agree = float(np.abs(Xc - X_np).max() / np.abs(X_np).max())
    # reatool's own (quadratic-wind) run against solve_ivp, first second
    n_ivp = 2000 if n <= 20 else 100
    t = time.perf_counter()
    x_ivp = ivp_loop(plant, K, wind_w(plant, n), n_ivp, DT)
    t_ivp = (time.perf_counter() - t) * 2000 / n_ivp
    res = loop.run(ex, engine="compiled")
    x_ours = res.x[n_ivp] if n_ivp < res.x.shape[0] else res.x_final
    agree_ivp = float(np.abs(x_ours - x_ivp).max() / np.abs(x_ivp).max())
    return [n, plant.n_x, t_build, t_compile, t_run * 1e3, t_api * 1e3, t_blas * 1e3,
            t_44 * 1e3, t_sep * 1e3, t_44p * 1e3, t_sepp * 1e3, t_k * 1e3, t_np * 1e3,
            t_np44 * 1e3, t_c * 1e3, t_ivp * 1e3, max(agree, agree_ivp), eng44]


def bench_linear(ns) -> dict:
    say("## 1. Linear N-story buildings + top TMD, LQR, 20 s at dt = Ts = 0.01 s (times in ms, "
        "build and compile in s)")
    lib, _ = c_library()
    recs = records()
    opt = RunOptions(DURATION, DT, DT, energy=False)
    cols = ["N", "states", "build s", "compile s", "run", "run API", "run blas", "44 rec",
            "44 sep", "44 rec+pk", "44 sep+pk", "1000 K", "np loop", "np 44", "C loop", "ivp",
            "agree", "44 engine"]
    say("| " + " | ".join(cols) + " |")
    say("|" + "---|" * len(cols))
    out: dict = {c: [] for c in cols}
    for n in ns:
        row = linear_row(n, lib, recs, opt)
        for k, v in zip(cols, row, strict=True):
            out[k].append(v)
        say("| " + " | ".join(_fmt(v) for v in row) + " |")
    say()
    say("fitted growth exponents (time ~ N^a, N >= 10): " + ", ".join(
        f"{k} {fit(out['N'], out[k]):.2f}" for k in cols[2:-2]))
    say("columns: run = reatool's compiled loop on prepared data (the acting disturbance "
        "entries of every step: what the NumPy and C loops get, the C loop its forcing "
        "precomputed; records X, Y, U), run API = ClosedLoop.run "
        "(data, loop, Result), run blas = the stepping path (numpy, ClosedLoop.run), 44 rec "
        "= run_batch of 44 records (one call; 44 engine: modal where the loop has it — "
        "what ClosedLoop.engine chooses for 44 columns above 24 states — else compiled; "
        "modal keeps the states in modal coordinates and forms them when read), 44 "
        "sep = 44 separate compiled runs (each Result's states formed), +pk = and the peaks "
        "of four outputs of every record read (top-floor displacement, stroke, force, "
        "power: what a record-suite evaluation reads), 1000 K = batch_state_feedback of "
        "1,000 gain sets, np "
        "loop / np 44 = the user's NumPy exact-ZOH loop (one record / 44 as one matrix "
        "recurrence; states only), C loop = gcc -O3 dense matrix-vector with precomputed "
        "forcing (states only), ivp = per-sample solve_ivp (N > 20: first second x 20), "
        "agree = largest relative state difference (C vs NumPy, reatool vs solve_ivp)")
    say()
    return out


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, int | np.integer):
        return str(v)
    if v < 1e-3:
        return f"{v:.1e}"
    return f"{v:.3g}" if v < 100 else f"{v:.0f}"


# --- 2. Bouc–Wen ------------------------------------------------------------------------

def bouc_wen_case(n: int, lib) -> dict:
    """One building of section 2."""
    d = model_dict(n, True)
    if n == 8:
        d = tomllib.loads((ROOT / "models" / "fixed8_tmd.toml").read_text())
        for st in d["story"]:
            st["hysteresis"] = dict(BW)
    plant = build_plant(model_from_dict(d))
    top = d["story"][-1]["name"]
    K = np.zeros((1, plant.n_measured))
    K[0, plant.state_index(f"{top}.v")] = -2e5
    umax = 500e3
    opt = RunOptions(DURATION, DT, DT, force_limit=umax, energy=False)
    ex = [Wind(amplitude=43.37e3, frequency=1.0, profile="linear")]
    t = time.perf_counter()
    loop = ClosedLoop(plant, design(plant, StateFeedback(K), opt, ex), opt)
    _ = loop.c_loop.source
    _ = loop.c_loop.library
    t_bc = time.perf_counter() - t
    r = 5 if n <= 8 else 2
    t_run = engine_time(loop, ex, loop.c_loop.core, r)
    t_api = best(lambda: loop.run(ex, engine="compiled"), r)
    res = loop.run(ex, engine="compiled")
    t_jit = None
    if n <= 8:  # the symbolic graph compiled by CasADi (the engine before the matrix-form loops)
        F = loop.function(loop.data(ex), compile=True)
        F(plant.p0, [])
        t_jit = best(lambda: F(plant.p0, []), 5)
    # the user's loops: the same RK4 step
    lin = linearize(plant)
    nm, nx = plant.n_measured, plant.n_x
    R, rate = plant.hysteresis_rates()
    vrow = np.array([int(np.flatnonzero(R[h])[-1]) for h in range(R.shape[0])], np.int32)
    A0 = lin.A.copy()
    A0[nm:] = 0.0
    W3 = step_disturbance(loop.data(ex), plant.n_w, 1)
    Hw3 = np.hstack([W3[:, k * plant.n_w:(k + 1) * plant.n_w] @ lin.H.T for k in range(3)])
    bw = np.array([BW["A"], BW["beta"], BW["gamma"], BW["n"], BW["yield_displacement"]])
    Xc = np.zeros((W3.shape[0], nx))
    args = (W3.shape[0], nx, nm, nx - nm, DT, ptr(np.ascontiguousarray(A0)),
            ptr(np.ascontiguousarray(lin.B[:, 0])), ptr(np.ascontiguousarray(K[0])),
            umax, ptr(np.ascontiguousarray(Hw3)), ptr(vrow), ptr(bw), ptr(Xc))
    t_c = best(lambda: lib.run_rk4(*args), r)
    agree_c = float(np.abs(Xc[-1] - res.x_final).max() / np.abs(res.x_final).max())

    def numpy_rk4():
        x = np.zeros(nx)
        B0 = lin.B[:, 0]
        for k in range(W3.shape[0]):
            u = float(np.clip(-(K[0] @ x[:nm]), -umax, umax))

            def f(xx, Hw, u=u):
                dx = A0 @ xx + B0 * u + Hw
                rd, nu = xx[vrow], xx[nm:]
                an = np.abs(nu) + 1e-300
                dx[nm:] = (bw[0] * rd - bw[1] * np.abs(rd) * an ** (bw[3] - 1) * nu
                           - bw[2] * rd * an ** bw[3]) / bw[4]
                return dx
            H0, Hm, H1 = Hw3[k, :nx], Hw3[k, nx:2 * nx], Hw3[k, 2 * nx:]
            k1 = f(x, H0)
            k2 = f(x + 0.5 * DT * k1, Hm)
            k3 = f(x + 0.5 * DT * k2, Hm)
            k4 = f(x + DT * k3, H1)
            x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    t_np = best(numpy_rk4, 1 if n > 8 else 2)
    n_ivp = 2000 if n <= 8 else 50
    wfun = wind_w(plant, len(d["story"]))

    def rhs(t, xx, u):
        dx = A0 @ xx + lin.B[:, 0] * u + lin.H @ wfun(t)
        dx[nm:] = np.array(rate(R @ xx, xx[nm:], plant.p0)).ravel()
        return dx

    t = time.perf_counter()
    x = np.zeros(nx)
    for k in range(n_ivp):
        u = float(np.clip(-(K[0] @ x[:nm]), -umax, umax))
        x = solve_ivp(rhs, (k * DT, (k + 1) * DT), x, args=(u,), rtol=1e-8,
                      atol=1e-12).y[:, -1]
    t_ivp = (time.perf_counter() - t) * 2000 / n_ivp
    say(f"{n}-story ({nx} states): reatool compiled run {t_run * 1e3:.2f} ms on prepared "
        f"data ({t_api * 1e3:.2f} ms through ClosedLoop.run; build + compile {t_bc:.2f} s)"
        + (f", CasADi-compiled symbolic run {t_jit * 1e3:.2f} ms" if t_jit else ""))
    say(f"   C RK4 loop (dense linear part) {t_c * 1e3:.2f} ms, NumPy RK4 loop "
        f"{t_np * 1e3:.0f} ms, solve_ivp loop {t_ivp:.1f} s"
        + (" (first 0.5 s x 40)" if n_ivp < 2000 else ""))
    say(f"   ratios: solve_ivp / reatool {t_ivp / t_run:.0f}x, NumPy / reatool "
        f"{t_np / t_run:.1f}x, reatool / C {t_run / t_c:.2f}x; final-state agreement "
        f"with the C loop {agree_c:.1e}")
    return dict(run=t_run, bc=t_bc, c=t_c, np=t_np, ivp=t_ivp, jit=t_jit)


def bench_bouc_wen(ns=(8, 100)) -> dict:
    say("## 2. Bouc–Wen stories (all hysteretic) + top TMD, velocity feedback, RK4, 20 s at "
        "100 Hz")
    lib, _ = c_library()
    out = {}
    for n in ns:
        out[n] = bouc_wen_case(n, lib)
    say()
    return out


# --- 3. end to end ------------------------------------------------------------------------

def reatool_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "reatool", *args]


def timed(cmd, repeat: int, cwd=None) -> float:
    """Median wall time of new processes, after one that writes the bytecode caches (as an
    installed package has them: PYTHONDONTWRITEBYTECODE is dropped)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=cwd)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=cwd)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_end_to_end() -> dict:
    say("## 3. End to end (median of repeated runs, new processes)")
    tmp = Path(tempfile.mkdtemp())
    d = model_dict(200)
    lines = [f'name = "{d["name"]}"', 'units = { length = "m", force = "kN", time = "s" }', ""]
    for s in d["story"]:
        lines += ["[[story]]", f'name = "{s["name"]}"', f"mass = {s['mass']}",
                  f"damping = {s['damping']!r}", f"stiffness = {s['stiffness']!r}", ""]
    dm = d["damper"][0]
    lines += ["[[damper]]", f'name = "{dm["name"]}"', f'host = "{dm["host"]}"',
              f"mass = {dm['mass']!r}", f"damping = {dm['damping']}",
              f"stiffness = {dm['stiffness']}"]
    (tmp / "b200.toml").write_text("\n".join(lines) + "\n")
    (tmp / "s200.toml").write_text("""name = "200-story, passive and LQR"
model = "b200.toml"
nonlinear = false
duration = 10.0
dt = 0.01
sample_time = 0.01

[[excitation]]
kind = "wind"
amplitude = 43.37
frequency = "1 rad/s"
profile = "linear"

[[controller]]
name = "passive"
kind = "passive"

[[controller]]
name = "LQ"
kind = "lqr"
Q = { default = 0.0, "floor1.z" = 1e5, "floor100.z" = 1e5, "floor200.z" = 1e5 }
R = 0.0001
""")
    t200 = timed(reatool_cmd("run", str(tmp / "s200.toml"), "--no-plots", "--out",
                             str(tmp / "o200")), 3)
    say(f"reatool run (200 stories, 402 states, 10 s, passive + LQR incl. design, "
        f"--no-plots): {t200:.2f} s")
    t_q = timed(reatool_cmd("run", str(ROOT / "studies" / "quickstart.toml"), "--no-plots",
                            "--out", str(tmp / "oq")), 7)
    t_np = timed([sys.executable, str(ROOT / "benchmarks" / "quickstart_numpy.py")], 7)
    say(f"reatool run studies/quickstart.toml --no-plots: {t_q:.3f} s; the NumPy script "
        f"(benchmarks/quickstart_numpy.py): {t_np:.3f} s; ratio {t_q / t_np:.2f}x")
    t_h = timed(reatool_cmd("--help"), 9)
    say(f"reatool --help: {t_h:.3f} s")
    say()
    return dict(t200=t200, quick=t_q, numpy=t_np, help=t_h)


# --- 4. targets ---------------------------------------------------------------------------

def targets(lin: dict, bw: dict, e2e: dict | None) -> None:
    say("## 4. Targets")
    say("| target | measured | met |")
    say("|---|---|---|")

    def row(name, value, ok):
        say(f"| {name} | {value} | {'yes' if ok else 'NO'} |")

    ns = lin["N"]
    worst_np = max(r / n for r, n in zip(lin["run"], lin["np loop"], strict=True))
    row("every N: one run at least as fast as the NumPy exact-ZOH loop",
        "run / NumPy loop at most " + f"{worst_np:.2f}x (" + ", ".join(
            f"N={n}: {r / p:.2f}" for n, r, p in zip(ns, lin["run"], lin["np loop"],
                                                      strict=True)) + ")", worst_np <= 1.0)
    ok = True
    parts = []
    for n, r, c in zip(ns, lin["run"], lin["C loop"], strict=True):
        lim = 2.0 if n >= 10 else 3.0
        ok &= r / c <= lim
        parts.append(f"N={n}: {r / c:.2f}")
    row("within 2x of the C loop for N >= 10 (3x below)", ", ".join(parts), ok)
    for n, lim in ((100, 5.0), (200, 15.0)):
        if n in ns:
            i = ns.index(n)
            tot = lin["build s"][i] + lin["compile s"][i]
            row(f"build + compile of a linear {n}-story run under {lim:g} s", f"{tot:.2f} s",
                tot < lim)
    a = fit(ns, lin["compile s"])
    row("compile time grows no faster than N^2", f"exponent {a:.2f}", a <= 2.0)
    if e2e:
        row("200-story 10 s passive + LQR from reatool run under 5 s", f"{e2e['t200']:.2f} s",
            e2e["t200"] < 5.0)
    if 50 in ns:
        i = ns.index(50)
        ratio = lin["44 sep"][i] / lin["44 rec"][i]
        pk = lin["44 sep+pk"][i] / lin["44 rec+pk"][i]
        row("44 records x 50 stories in one call >= 5x faster than 44 separate compiled runs",
            f"{ratio:.1f}x ({lin['44 rec'][i]:.0f} ms vs {lin['44 sep'][i]:.0f} ms, "
            f"{lin['44 engine'][i]}, states formed when read; with four outputs' peaks "
            f"read: {pk:.1f}x)",
            ratio >= 5.0)
    if 8 in bw:
        b = bw[8]
        row("8-story Bouc–Wen RK4 >= 250x the solve_ivp loop", f"{b['ivp'] / b['run']:.0f}x",
            b["ivp"] / b["run"] >= 250)
        row("8-story Bouc–Wen RK4 >= 30x a NumPy RK4 loop", f"{b['np'] / b['run']:.1f}x",
            b["np"] / b["run"] >= 30)
    if 100 in bw:
        b = bw[100]
        row("100-story Bouc–Wen within 3x of a C RK4 loop", f"{b['run'] / b['c']:.2f}x",
            b["run"] / b["c"] <= 3.0)
        row("100-story Bouc–Wen build + compile under 10 s", f"{b['bc']:.2f} s", b["bc"] < 10)
    if e2e:
        row("reatool run --no-plots of the quickstart within 2x of the NumPy script",
            f"{e2e['quick'] / e2e['numpy']:.2f}x ({e2e['quick']:.3f} s vs "
            f"{e2e['numpy']:.3f} s)", e2e["quick"] / e2e["numpy"] <= 2.0)
        row("reatool --help under 0.2 s", f"{e2e['help']:.3f} s", e2e["help"] < 0.2)
    say()


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout
    gcc = gcc.splitlines()[0] if gcc else "?"
    return (f"{model}, {os.cpu_count()} cores (affinity {len(os.sched_getaffinity(0))}); "
            f"python {sys.version.split()[0]}, numpy {np.__version__}, scipy "
            f"{scipy.__version__}, casadi {ca.__version__}, {gcc}")


def main() -> None:
    quick = "--quick" in sys.argv
    ns = tuple(n for n in NS if not quick or n <= 50)
    say(f"# reatool at the size of real buildings ({time.strftime('%Y-%m-%d %H:%M')})")
    say()
    say(f"machine: {machine()}")
    say(f"load average at start: {os.getloadavg()[0]:.2f}")
    say()
    lin = bench_linear(ns)
    bw = bench_bouc_wen((8,) if quick else (8, 100))
    e2e = None if quick else bench_end_to_end()
    targets(lin, bw, e2e)
    say(f"load average at the end: {os.getloadavg()[0]:.2f}")
    out = ROOT / "benchmarks" / "results" / ("scale_quick.txt" if quick else "scale.txt")
    out.write_text("\n".join(LINES) + "\n")


if __name__ == "__main__":
    main()
