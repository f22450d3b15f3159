"""The engine at the size of real buildings: many columns at once, the engine
paths against each other and against independent recurrences, compiled code in a cache,
the Riccati solver for large systems."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool import numerics
from reatool.control.basic import Passive, StateFeedback
from reatool.control.lqr import LQRController
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import ComputationError
from reatool.excitation import Wind
from reatool.excitation.synthetic import kanai_tajimi
from reatool.model import model_from_dict
from reatool.numerics import care
from reatool.simulation import ClosedLoop, design
from reatool.simulation.closed_loop import ENGINES
from reatool.simulation.options import RunOptions

ROOT = Path(__file__).resolve().parents[1]
KIP = 4448.2216152605
FIELDS = ("x", "y", "u", "work", "x_final")


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """Compiled code goes to this test's own cache."""
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))


def building(n: int, hysteresis: bool = False):
    stories = []
    for i in range(n):
        s = {"name": f"floor{i + 1}", "mass": 345.6, "damping": 490.0 * (1 - 0.5 * i / n),
             "stiffness": 3.4e5 * (1 - 0.6 * i / n)}
        if hysteresis:
            s["hysteresis"] = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5, "n": 2,
                               "yield_displacement": 0.01}
        stories.append(s)
    d = {"name": "b", "units": {"length": "m", "force": "kN", "time": "s"}, "story": stories,
         "damper": [{"name": "tmd", "host": f"floor{n}", "mass": 0.02 * 345.6 * n,
                     "damping": 50.0, "stiffness": 800.0}]}
    return build_plant(model_from_dict(d))


def sdof(hysteresis: bool):
    d = tomllib.loads((ROOT / "models" / "sdof_tmd.toml").read_text())
    if not hysteresis:
        del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def lqr_loop(plant, opt, force_limit=None):
    nm = plant.n_measured
    Q = np.zeros((nm, nm))
    Q[0, 0] = 1e5
    c = design(plant, LQRController(Q, np.array([[1e-10]]), force_limit=force_limit), opt,
               [wind8()])
    return ClosedLoop(plant, c, opt)


def wind8():
    return Wind(amplitude=43.37e3, frequency=1.0, profile="linear")


def quake(seed: int, duration: float = 12.0):
    return kanai_tajimi(duration, 0.01, ground_frequency=15.6, ground_damping=0.6, peak=2.0,
                        seed=seed)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def same(r1, r2, tol: float) -> None:
    for f in FIELDS:
        a, b = getattr(r1, f), getattr(r2, f)
        assert a.shape == b.shape, f
        assert rel(a, b) <= tol, (f, rel(a, b))


# --- the Riccati solver for large systems -------------------------------------------------

def riccati_residual(A, B, Q, R, N, P) -> float:
    """The residual of the CARE relative to its largest term."""
    Nm = np.zeros(B.shape) if N is None else N
    K = np.linalg.solve(R, B.T @ P + Nm.T)
    terms = [A.T @ P, P @ A, (P @ B + Nm) @ K, Q]
    return float(np.abs(terms[0] + terms[1] - terms[2] + terms[3]).max()
                 / max(np.abs(t).max() for t in terms))


@pytest.mark.parametrize("cross", [False, True])
def test_care_large_satisfies_the_riccati_equation_and_equals_scipy(cross):
    rng = np.random.default_rng(3)
    n, m = numerics.CARE_SMALL + 16, 20
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
    B = rng.normal(size=(n, m))
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    N = 0.05 * rng.normal(size=(n, m)) if cross else None
    P = care(A, B, Q, R, N)
    assert riccati_residual(A, B, Q, R, N, P) < 1e-13
    np.testing.assert_allclose(P, sla.solve_continuous_are(A, B, Q, R, s=N), rtol=1e-10,
                               atol=1e-12 * np.abs(P).max())


def test_care_of_a_building_is_more_accurate_than_scipys():
    """82 states (40 stories), SI weights of a drift (the LQR of a study): the refined
    solution satisfies the equation to 1e-13 of its terms, scipy's to about 1e-12; the
    gains agree to 1e-8."""
    lin = mechanical(linearize(building(40)))
    n = lin.A.shape[0]
    Q = np.zeros((n, n))
    Q[0, 0] = 1e5
    R = np.array([[1e-10]])
    P = care(lin.A, lin.B, Q, R)
    Ps = sla.solve_continuous_are(lin.A, lin.B, Q, R)
    assert riccati_residual(lin.A, lin.B, Q, R, None, P) < 1e-13
    assert (riccati_residual(lin.A, lin.B, Q, R, None, P)
            <= riccati_residual(lin.A, lin.B, Q, R, None, Ps))
    K, Ks = (np.linalg.solve(R, lin.B.T @ X) for X in (P, Ps))
    assert rel(K, Ks) < 1e-8


def test_lqr_of_a_100_story_building_is_stabilising():
    plant = building(100)
    lin = mechanical(linearize(plant))
    n = lin.A.shape[0]
    Q = np.zeros((n, n))
    Q[0, 0] = 1e5
    P = care(lin.A, lin.B, Q, np.array([[1e-10]]))
    K = np.linalg.solve(np.array([[1e-10]]), lin.B.T @ P)
    assert np.linalg.eigvals(lin.A - lin.B @ K).real.max() < 0


# --- engine paths agree ------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["exact", "rk4_bouc_wen", "rk4_linear"])
def test_every_engine_gives_the_symbolic_run(case):
    """Symbolic (CasADi graph), stepping (numpy) and compiled (C loop): the same records,
    the same energy flows, to round-off — with delay, saturation and a held sample."""
    if case == "exact":
        plant = sdof(False)
        opt = RunOptions(10.0, 0.01, 0.05, delay=0.02, force_limit=8 * KIP)
    elif case == "rk4_bouc_wen":
        plant = sdof(True)
        opt = RunOptions(10.0, 0.01, 0.05, delay=0.02, force_limit=8 * KIP, substeps=2)
    else:
        plant = sdof(False)
        opt = RunOptions(10.0, 0.01, 0.05, method="rk4", force_limit=8 * KIP)
    K = np.array([[-128.0780, 1.8746, 37.5252, 5.8866]])
    K = K / plant.measured_state_scale[None, :] * plant.input_scale[:, None]
    loop = ClosedLoop(plant, design(plant, StateFeedback(K), opt), opt)
    ex = [Wind(amplitude=9.75 * KIP, frequency=1.0)]
    ref = loop.run(ex, engine="vm")
    assert ref.info["engine"] == "vm"
    for engine in ("blas", "compiled"):
        r = loop.run(ex, engine=engine)
        assert r.info["engine"] == engine
        same(r, ref, 1e-11)
    assert np.abs(ref.work[-1]).max() > 0


def test_the_symbolic_graph_of_a_linear_run_is_matrix_products():
    """A 50-story building: the sample keeps one matrix–vector product per step (MX)
    instead of ~N² scalar operations, and runs like the stepping engines."""
    plant = building(50)
    opt = RunOptions(2.0, 0.01, 0.01)
    loop = lqr_loop(plant, opt)
    assert not loop.plant_sample.is_a("SXFunction")
    assert loop.plant_sample.n_instructions() < 200
    ex = [wind8()]
    same(loop.run(ex, engine="vm"), loop.run(ex, engine="blas"), 1e-10)


def test_exact_step_against_a_numpy_recurrence_written_here():
    """The compiled loop of a 20-story building against x⁺ = Φx + Γu u + Γw w with
    Φ, Γ from scipy's expm here (the wind at the step's start, middle and end as a
    quadratic: the three columns of Γw of the polynomial's coefficients)."""
    plant = building(20)
    opt = RunOptions(4.0, 0.01, 0.01, energy=False)
    loop = lqr_loop(plant, opt)
    res = loop.run([wind8()], engine="compiled")
    lin = linearize(plant)
    nx, nw = plant.n_x, plant.n_w
    dt = 0.01
    # w(τ) = c0 + c1 τ + c2 τ²: augment with c0, c1, 2 c2 (v0' = v1, v1' = v2)
    M = np.zeros((nx + 1 + 3 * nw,) * 2)
    M[:nx, :nx], M[:nx, nx:nx + 1], M[:nx, nx + 1:nx + 1 + nw] = lin.A, lin.B, lin.H
    o = nx + 1
    M[o:o + nw, o + nw:o + 2 * nw] = np.eye(nw)
    M[o + nw:o + 2 * nw, o + 2 * nw:] = np.eye(nw)
    E = sla.expm(M * dt)[:nx]
    Phi, Gu, Gc = E[:, :nx], E[:, nx:o], E[:, o:]
    w = wind8()
    K = loop.controller.K
    x = np.zeros(nx)
    for k in range(400):
        t = k * dt
        wa, wm, wb = (np.r_[w.force(np.array([t + s]), 20)[:, 0], 0.0] for s in (0, dt / 2, dt))
        c0, c1, c2 = wa, (4 * wm - 3 * wa - wb) / dt, 2 * (2 * wa - 4 * wm + 2 * wb) / dt ** 2
        u = -(K @ x)
        assert rel(res.x[k], x) < 1e-9 if k else True
        x = Phi @ x + Gu @ u + Gc @ np.r_[c0, c1, c2]
    assert rel(res.x_final, x) < 1e-9


# --- many columns ------------------------------------------------------------------------------

def test_run_batch_equals_separate_runs():
    """Records of different lengths, a wind, a scaled record: one call, each column equal
    to its own ClosedLoop.run (a shorter duration: the truncation of the longer run)."""
    plant = building(8)
    opt = RunOptions(12.0, 0.01, 0.02, delay=0.02)
    loop = lqr_loop(plant, opt, force_limit=3e5)
    q = [quake(s) for s in range(3)]
    sets = [[q[0]], [q[1]], [q[2].scaled(4.0)], [wind8()], [wind8(), q[0]]]
    durations = [12.0, 6.0, 12.0, 10.0, 12.0]
    for engine in ("blas", "compiled", "vm"):
        batch = loop.run_batch(sets, durations=durations, engine=engine)
        for ex, d, r in zip(sets, durations, batch, strict=True):
            o = RunOptions(d, 0.01, 0.02, delay=0.02)
            sep = ClosedLoop(plant, loop.controller, o).run(ex, engine=engine)
            same(r, sep, 1e-10)
            assert r.info["engine"] in ENGINES


def test_run_batch_with_parameter_columns_equals_runs_at_those_parameters():
    plant = building(5)
    opt = RunOptions(8.0, 0.01, 0.01)
    loop = lqr_loop(plant, opt)
    P = np.repeat(plant.p0[:, None], 3, axis=1)
    k = plant.param_index("story.floor1.stiffness")
    P[k] *= [0.8, 1.0, 1.2]
    ex = [quake(7, 8.0)]
    batch = loop.run_batch([ex] * 3, parameters=P)
    for j in range(3):
        sep = ClosedLoop(plant, loop.controller, opt, p=P[:, j]).run(ex)
        same(batch[j], sep, 1e-10)
    assert rel(batch[0].x, batch[2].x) > 1e-3  # the stiffness matters


def test_a_diverging_column_is_named_and_the_others_are_kept():
    plant = sdof(False)
    opt = RunOptions(60.0, 0.01, 0.1)
    c = design(plant, StateFeedback(np.array([[500 * KIP / 0.0254, 0, 0, 0]])), opt)  # unstable
    loop = ClosedLoop(plant, c, opt)
    ok = design(plant, Passive(), opt)
    good = ClosedLoop(plant, ok, opt).run([Wind(amplitude=9.75 * KIP, frequency=1.0)])
    out = loop.run_columns([[Wind(amplitude=9.75 * KIP, frequency=1.0)]], engine="blas")
    assert isinstance(out[0], ComputationError) and "diverged" in str(out[0])
    with pytest.raises(ComputationError, match="column 0"):
        loop.run_batch([[Wind(amplitude=9.75 * KIP, frequency=1.0)]], engine="compiled")
    assert good.info["engine"] in ENGINES


# --- compiled code: temporary files and the cache ----------------------------------------

def test_compiling_leaves_no_files_behind_and_a_second_compile_is_a_cache_hit(
        tmp_path, monkeypatch):
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(numerics.tempfile, "tempdir", str(tmp))  # this test's own
    plant = sdof(False)
    opt = RunOptions(5.0, 0.01, 0.1)
    loop = ClosedLoop(plant, design(plant, Passive(), opt), opt)
    ex = [Wind(amplitude=9.75 * KIP, frequency=1.0)]
    W = loop.data(ex)
    F1 = loop.function(W, compile=True)
    r = loop.run(ex, engine="compiled")
    assert r.info["engine"] == "compiled"
    # nothing in the working directory (CasADi's jit_tmp*.c, tmp_casadi_compiler_shell*.o)
    # nor in the temporary directory: the build directories are removed
    assert sorted(os.listdir(work)) == []
    assert sorted(os.listdir(tmp)) == []
    calls = []
    real_run = numerics.subprocess.run

    def counting(cmd, *a, **k):
        calls.append(cmd)
        return real_run(cmd, *a, **k)

    monkeypatch.setattr(numerics.subprocess, "run", counting)
    F2 = ClosedLoop(plant, design(plant, Passive(), opt), opt).function(W, compile=True)
    loop2 = ClosedLoop(plant, design(plant, Passive(), opt), opt)
    assert loop2.engine(compile=True) == "compiled"
    r2 = loop2.run(ex, compile=True)  # its loop is in the cache: not compiled again
    assert [c for c in calls if "-shared" in c] == []  # nothing compiled again
    np.testing.assert_array_equal(np.array(F1(plant.p0, [])[0]), np.array(F2(plant.p0, [])[0]))
    same(r2, r, 0.0)


def test_an_interrupted_compile_removes_its_build_directory(tmp_path, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(numerics.tempfile, "tempdir", str(tmp))
    monkeypatch.setattr(numerics.subprocess, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        numerics.compile_shared("int f(void) { return 1; }\n", name="f")
    assert sorted(os.listdir(tmp)) == [] and sorted(os.listdir(work)) == []
    assert not numerics.compiled_path("int f(void) { return 1; }\n").exists()


# --- the engine a run takes --------------------------------------------------------------------

def _cheapest_available(loop, **kw):
    """The engine ``auto`` must take: the least estimate among the candidates that can
    run the loop (the modal engine needs an affine law and well-conditioned modes)."""
    est = loop.estimates(**kw)
    for name in sorted(est, key=est.get):
        if name != "modal" or loop.modal_loop is not None:
            return name
    raise AssertionError("no engine")


def test_auto_takes_the_cheapest_admissible_engine_and_it_is_correct():
    small = sdof(False)
    opt = RunOptions(5.0, 0.01, 0.1)
    loop = ClosedLoop(small, design(Passive(), small, opt), opt)
    ex = [Wind(amplitude=9.75 * KIP, frequency=1.0)]
    ref = loop.run(ex, engine="vm")  # the whole run as one CasADi Function
    for kw in ({}, {"calls": 50}, {"columns": 44}):
        chosen = loop.engine("auto", **kw)
        assert chosen == _cheapest_available(loop, **kw)
        same(loop.run(ex, engine=chosen), ref, 1e-10)
    # with compile: a compiled engine; every named engine is the engine asked for
    assert set(loop.estimates(compile=True)) == {"compiled"}
    assert loop.engine("auto", compile=True) == "compiled"
    for name in ("vm", "jit", "blas", "compiled"):
        assert loop.engine(name) == name
    with pytest.raises(ValueError, match="engine must be one of"):
        loop.engine("fast")
    # the former path values still read, with a warning
    with pytest.warns(DeprecationWarning, match="former path"):
        assert loop.engine("symbolic") == "vm"
    with pytest.warns(DeprecationWarning, match="path= is deprecated"):
        assert loop.run(ex, path="stepping").info["engine"] == "blas"
    big = building(100)
    opt = RunOptions(20.0, 0.01, 0.01, delay=0.01)  # a delay: no modal engine
    loop = ClosedLoop(big, design(big, Passive(), opt), opt)
    assert set(loop.estimates()) == {"vm", "blas", "compiled"}  # a delayed loop's
    for kw in ({}, {"calls": 50}):
        assert loop.engine("auto", **kw) == _cheapest_available(loop, **kw)
    # without the delay the modal engine is a candidate too
    for duration in (20.0, 2.0):
        opt = RunOptions(duration, 0.01, 0.01)
        loop = ClosedLoop(big, design(big, Passive(), opt), opt)
        assert set(loop.estimates()) == {"vm", "blas", "compiled", "modal"}
        for kw in ({}, {"calls": 50}, {"columns": 44}):
            assert loop.engine("auto", **kw) == _cheapest_available(loop, **kw)
    short = RunOptions(1.0, 0.01, 0.01)
    loop = ClosedLoop(big, design(big, Passive(), short), short)
    ex = [quake(3, 1.0)]
    chosen = loop.engine("auto", columns=44)
    same(loop.run_batch([ex], engine=chosen)[0], loop.run(ex, engine="blas"), 1e-9)
