"""The 2-quadrant generation mode as columns: its drive rule, applied at every RK4 stage
with that stage's state, in the matrix-form loops (``blas``: numpy, ``compiled``: the C
loop with the rule's CasADi-generated code) — records of different lengths in one call,
each column equal to its own run on the symbolic engine (CasADi's graph of the RK4 step
with the rule, another implementation) to 1e-12, with and without Bouc–Wen stories and
the safety monitor; a linear loop against an RK4 written here with the drive rule from
its definition; the power never positive within a hold on the compiled engine."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import numpy as np
import pytest
from conftest import MODELS_DIR, elcentro_windows

import reatool as rt
from reatool.analysis.criteria import criteria, run_responses
from reatool.control.base import Controller
from reatool.control.generation import Generation, SafetyMonitor
from reatool.control.lqr import LQRController
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.evaluation import run_evaluation
from reatool.excitation.synthetic import kanai_tajimi
from reatool.model import model_from_dict
from reatool.simulation import ClosedLoop, design
from reatool.simulation._engines import SymbolicEngine
from reatool.simulation._matrix_loop import expand_w3
from reatool.simulation.disturbance import step_data
from reatool.simulation.options import RunOptions
from reatool.study import load_study

FIELDS = ("x", "y", "u", "work", "x_final")
IN = 0.0254
KIP = 4448.2216152605
KIPIN = KIP * IN


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))


def rea_plant(hysteresis: bool):
    """The Ex. 10.1 SDOF with its REA-driven damper (torque input), Bouc–Wen or not."""
    path = MODELS_DIR / "sdof_tmd_rea.toml"
    data = tomllib.loads(path.read_text())
    if not hysteresis:
        for st in data["story"]:
            st.pop("hysteresis", None)
    return build_plant(model_from_dict(data, source=str(path)))


def bouc_wen_building(n: int = 4):
    """An n-story shear building (m, kN, s), every story Bouc–Wen, a top mass damper
    driven by a force."""
    bw = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5, "n": 2,
          "yield_displacement": 0.015}
    stories = [{"name": f"floor{i + 1}", "mass": 345.6, "damping": 490.0,
                "stiffness": 3.4e5 * (1 - 0.5 * i / n), "hysteresis": dict(bw)}
               for i in range(n)]
    d = {"name": "bw", "units": {"length": "m", "force": "kN", "time": "s"},
         "story": stories, "damper": [{"name": "tmd", "host": f"floor{n}",
                                       "mass": 0.02 * 345.6 * n, "damping": 50.0,
                                       "stiffness": 800.0}]}
    return build_plant(model_from_dict(d))


def quake(seed: int, duration: float, peak: float = 3.0):
    return kanai_tajimi(duration, 0.01, ground_frequency=15.6, ground_damping=0.6,
                        peak=peak, seed=seed)


def rel(a, b) -> float:
    if np.size(b) == 0:
        return 0.0
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def same(r, ref, tol: float = 1e-12) -> None:
    for f in FIELDS:
        a, b = getattr(r, f), getattr(ref, f)
        assert a.shape == b.shape, f
        assert rel(a, b) <= tol, (f, rel(a, b))


def lqr_for(plant):
    sx, su = plant.measured_state_scale, plant.input_scale
    Q = np.diag(1 / sx) @ np.diag([2000.0, 1, 1, 1]) @ np.diag(1 / sx)
    return LQRController(Q, np.array([[0.1 / su[0] ** 2]]), name="LQ")


def columns_equal_separate_runs(plant, gen, opt, nonlinear, sets, durations, engine):
    c = design(plant, gen, opt, nonlinear=nonlinear)
    loop = ClosedLoop(plant, c, opt, nonlinear=nonlinear)
    assert loop.matrices is not None and loop.matrices.drive is not None
    batch = loop.run_batch(sets, durations=durations, engine=engine)
    for ex, d, r in zip(sets, durations, batch, strict=True):
        assert r.info["engine"] == engine
        sep = ClosedLoop(plant, c, replace(opt, duration=d), nonlinear=nonlinear).run(
            ex, engine="vm")
        assert sep.info["engine"] == "vm"
        same(r, sep)
    return batch


@pytest.mark.parametrize("engine", ["compiled", "blas"])
@pytest.mark.parametrize("hysteresis", [False, True])
def test_generation_columns_equal_separate_symbolic_runs(engine, hysteresis):
    """The seed's REA SDOF (linear, or its Bouc–Wen story), the generation mode with its
    safety monitor handing over to an LQR, held over 5 steps: three records of different
    lengths and intensities in one call, each equal to its own ``vm`` run."""
    plant = rea_plant(hysteresis)
    opt = RunOptions(6.0, 0.01, 0.05)
    gen = Generation(3.0 * KIPIN, name="GEN",
                     safety=SafetyMonitor("floor1.disp", 0.5 * IN, lqr_for(plant)))
    q = [quake(s, 6.0) for s in range(3)]
    sets = [[q[0]], [q[1].scaled(0.5)], [q[2].scaled(4.0)]]
    batch = columns_equal_separate_runs(plant, gen, opt, hysteresis, sets, [6.0, 3.0, 4.5],
                                        engine)
    # both modes acted: generating (power <= 0) and handed over to the LQR (beyond 0.5 in)
    disp = np.abs(batch[2].output("floor1.disp")).max()
    assert disp > 0.5 * IN
    assert np.abs(batch[1].output("floor1.disp")).max() < disp


def test_bouc_wen_building_with_delay_and_substeps_as_columns():
    """A 4-story Bouc–Wen building, the damper force opposing its stroke (a force
    limit), a delay of one step and two RK4 sub-steps: compiled columns equal ``vm``."""
    plant = bouc_wen_building()
    opt = RunOptions(4.0, 0.005, 0.02, delay=0.005, substeps=2)
    gen = Generation(80e3, name="GEN", force_limit=60e3)
    q = [quake(s, 4.0) for s in range(2)]
    columns_equal_separate_runs(plant, gen, opt, True, [[q[0]], [q[1].scaled(3.0)]],
                                [4.0, 2.0], "compiled")


def test_band_and_force_limit_as_columns():
    """The smooth shape sat(stroke velocity / band) with the saturated command as
    magnitude, on the Bouc–Wen REA SDOF: compiled columns equal ``vm``."""
    plant = rea_plant(True)
    opt = RunOptions(4.0, 0.01, 0.02)
    gen = Generation(8.0 * KIPIN, band=0.02, force_limit=5.0 * KIPIN, name="GEN")
    q = [quake(s, 4.0) for s in range(2)]
    columns_equal_separate_runs(plant, gen, opt, True, [[q[0]], [q[1].scaled(2.0)]],
                                [4.0, 3.0], "compiled")


def test_auto_takes_the_columns_for_a_suite():
    plant = rea_plant(True)
    opt = RunOptions(30.0, 0.005, 0.01)
    c = design(plant, Generation(3.0 * KIPIN, name="GEN"), opt, nonlinear=True)
    loop = ClosedLoop(plant, c, opt, nonlinear=True)
    assert loop.engine("auto", columns=44) == "compiled"
    assert set(loop.estimates()) >= {"vm", "blas", "compiled"}


def _rk4_reference(plant, cmd, opt, excitation):
    """The linear plant :math:`\\dot x = A x + B u + H w` under the generation mode,
    written here from its definition: at each sample the command
    :math:`-\\text{cmd}\\,\\operatorname{sgn}(\\dot s)`, held; at every RK4 stage the drive's
    :math:`-|u| \\operatorname{sat}(\\dot s / v_b)`, :math:`v_b = 2 |u| g\\,\\mathit{dt}`,
    :math:`g = |c_{\\dot s} B|`; the disturbance at the stages from the run's data."""
    lin = mechanical(linearize(plant))
    A, B, H = (np.asarray(m, float) for m in (lin.A, lin.B, lin.H))
    csv = np.asarray(lin.C, float)[lin.output_index("tmd.stroke_velocity")]
    g = abs(csv @ B[:, 0])
    dt, n_sub = opt.dt, opt.n_sub
    loop_w = ClosedLoop(plant, design(plant, Generation(cmd), opt, nonlinear=False), opt,
                        nonlinear=False)
    W3, active = step_data([[excitation]], plant, loop_w.options, 0.0)
    W3 = expand_w3(W3[0], active, plant.n_w)
    nw = plant.n_w
    x = np.zeros(plant.n_x)
    X = []
    u = 0.0
    for s in range(opt.n_samples * n_sub):
        if s % n_sub == 0:
            u = -cmd * np.sign(csv @ x)
        wa, wm, wb = W3[s, :nw], W3[s, nw:2 * nw], W3[s, 2 * nw:]

        def f(xx, w, u=u):
            vb = max(2 * abs(u) * g * dt, 1e-12)
            ua = -abs(u) * np.clip(csv @ xx / vb, -1.0, 1.0)
            return A @ xx + B[:, 0] * ua + H @ w

        X.append(x)
        k1 = f(x, wa)
        k2 = f(x + 0.5 * dt * k1, wm)
        k3 = f(x + 0.5 * dt * k2, wm)
        k4 = f(x + dt * k3, wb)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(X)


def test_compiled_generation_equals_an_rk4_written_here():
    plant = rea_plant(False)
    opt = RunOptions(5.0, 0.01, 0.05)
    cmd = 3.0 * KIPIN
    ex = quake(7, 5.0)
    c = design(plant, Generation(cmd, name="GEN"), opt, nonlinear=False)
    res = ClosedLoop(plant, c, opt, nonlinear=False).run([ex], engine="compiled")
    ref = _rk4_reference(plant, cmd, opt, ex)
    assert np.abs(ref).max() > 0
    assert rel(res.x, ref) < 1e-12


@pytest.mark.parametrize("engine", ["compiled", "blas"])
def test_held_command_never_motors_within_a_hold_as_columns(engine):
    """Held over 10 steps, the drive's sign at every stage: on the column engines the
    power is <= 0 at every step, the actuator work never increases, and it generated."""
    plant = rea_plant(False)
    opt = RunOptions(10.0, 0.01, 0.1)
    c = design(plant, Generation(3.0 * KIPIN, name="GEN"), opt, nonlinear=False)
    loop = ClosedLoop(plant, c, opt, nonlinear=False)
    for res in loop.run_batch([[quake(1, 10.0)], [quake(2, 10.0, 6.0)]], engine=engine):
        p = res.y[:, res.output_names.index("tmd.power")]
        assert np.abs(p).max() > 0
        assert np.all(p <= 1e-12 * np.abs(p).max())
        work = res.work[:, 2]
        assert np.all(np.diff(work) <= 1e-12 * np.abs(work).max())
        assert work[-1] < 0


IDA_STUDY = """
model = "{model}"
nonlinear = true
duration = 10.0
dt = 0.005
sample_time = 0.01
tail = 1.0

[[excitation]]
kind = "ground"
record = "elcentro"

[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1

[[controller]]
name = "GEN"
kind = "generation"
command = 3.0
safety = {{ output = "floor1.disp", limit = 1.0, controller = "LQ" }}
"""


def _alone(study, record, scale: float, name: str) -> dict:
    """One controller on one scaled record, designed and run on its own on the
    symbolic engine (``reatool.simulate``, no evaluation code)."""
    st = load_study(study)
    rec = record.times(scale)
    duration = np.ceil((rec.end + 1.0) / 0.01 - 1e-9) * 0.01
    c = Controller(name="passive") if name == "passive" else st.controller(name)
    res = rt.simulate(st.plant, c, [rec], duration=duration, dt=0.005, sample_time=0.01,
                      nonlinear=True, engine="vm")
    return run_responses(res, st.plant, c)


def test_a_generation_mode_ida_runs_as_columns_and_equals_runs_alone(tmp_path, monkeypatch):
    """An incremental analysis of the Bouc–Wen REA SDOF with the generation mode (and its
    safety hand-over): the evaluation runs it without CasADi's virtual machine (the
    symbolic engine refuses here), and every point's criteria equal those of its runs
    made alone on the symbolic engine to 1e-12."""
    study = tmp_path / "ida.toml"
    study.write_text(IDA_STUDY.format(model=(MODELS_DIR / "sdof_tmd_rea.toml").as_posix()))
    elcentro_windows(tmp_path / "rec", 3, 4.0)
    suite = tmp_path / "suite.toml"
    suite.write_text('directory = "rec"\nscale_to = { pga = "3 g" }\n')

    def refuse(*args, **kwargs):
        raise AssertionError("the evaluation ran on the vm engine")

    with monkeypatch.context() as m:
        m.setattr(SymbolicEngine, "run_columns", refuse)
        setup, store = run_evaluation(study, suite, scales=[0.1, 0.5])
    assert setup.controllers == ["passive", "LQ", "GEN"]
    recs = {r.name: r for r in rt.load_suite(suite).scaled()}
    ok = 0
    for point in store.records.values():
        assert point["status"] == "ok", point["reason"]
        params = point["params"]
        base = _alone(study, recs[params["record"]], params["scale"], "passive")
        for run in point["runs"]:
            mine = _alone(study, recs[params["record"]], params["scale"], run["controller"])
            for j, v in criteria(mine, base, list(run["criteria"])).items():
                if v is None:
                    assert run["criteria"][j] is None
                else:
                    assert run["criteria"][j] == pytest.approx(v, rel=1e-12, abs=1e-300), j
            ok += 1
    assert ok == 3 * 2 * 3
