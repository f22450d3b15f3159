"""Runs that must not crash, hang or lie: size checks before
allocation, unstable loops that stay under the divergence threshold, divergence messages
that fit the case, and studies in which one controller fails.

The spectral radii are checked against a discretisation written here (the SDOF + TMD
equations from the model file's numbers, scipy's zero-order hold, and for delays a
composition of the sub-steps), the memory estimates against the peak resident size the
operating system measures and against tracemalloc.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import one_line, run_cli
from scipy.signal import cont2discrete

from reatool.cli import main
from reatool.control.mpc.model import condensed_bytes
from reatool.control.mpc.problem import MPCProblem
from reatool.errors import ComputationError, InputError
from reatool.resources import available_memory, format_bytes, require_memory
from reatool.simulation.diagnosis import RK4_LIMIT
from reatool.study import load_study, run_study, run_study_failures
from reatool.study.checks import BALANCE_LIMIT, DRIFT_RATIO_LIMIT, run_checks

ROOT = Path(__file__).resolve().parents[1]
SDOF = (ROOT / "models" / "sdof_tmd.toml").as_posix()
FIXED8 = (ROOT / "models" / "fixed8_tmd.toml").as_posix()
KIP_PER_IN = 4448.2216152605 / 0.0254  # kip/in, kip*s/in, kip*s^2/in -> SI

STUDY = """\
model = "{model}"
hysteresis = false
nonlinear = false
duration = {duration}
dt = {dt}
sample_time = {sample_time}
{extra}
[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"

[[controller]]
name = "passive"
kind = "passive"
{controllers}
"""


def write_study(tmp_path: Path, name: str = "s.toml", *, duration="20.0", dt="0.01",
                sample_time="0.1", extra="", controllers="", model=SDOF) -> Path:
    path = tmp_path / name
    path.write_text(STUDY.format(model=model, duration=duration, dt=dt,
                                 sample_time=sample_time, extra=extra,
                                 controllers=controllers), encoding="utf-8")
    return path


# --- the SDOF + TMD of the model file, written here --------------------------------------
def sdof_tmd() -> tuple[np.ndarray, np.ndarray]:
    """``x' = A x + B u`` of models/sdof_tmd.toml (interstory coordinates, SI): states
    [floor1.z, tmd.z, floor1.v, tmd.v], u the force on the damper (minus on the floor)."""
    m1, c1, k1 = 104.0 * KIP_PER_IN, 2.08 * KIP_PER_IN, 104.0 * KIP_PER_IN
    m2, c2, k2 = 2.08 * KIP_PER_IN, 0.137 * KIP_PER_IN, 1.73 * KIP_PER_IN
    M = np.array([[m1 + m2, m2], [m2, m2]])
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)],
                  [-Minv @ np.diag([k1, k2]), -Minv @ np.diag([c1, c2])]])
    B = np.concatenate([np.zeros(2), Minv @ [0.0, 1.0]]).reshape(4, 1)
    return A, B


def delayed_radius(A, B, K, Ts: float, dt: float, delay: float) -> float:
    """Spectral radius of ``u = −K x`` sampled every Ts, applied ``delay`` late (a multiple
    of dt), by composing the exact dt-steps of one sample on ``[x, u_previous]``."""
    n, m = B.shape
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(n), np.zeros((n, m))), dt, method="zoh")
    n_sub, D = round(Ts / dt), round(delay / dt)
    assert D <= n_sub
    # [x; u_prev] -> [x; u_prev] over one sample; the new command is -K x_k
    x_k = np.hstack([np.eye(n), np.zeros((n, m))])
    u_new = -K @ x_k
    u_old = np.hstack([np.zeros((m, n)), np.eye(m)])
    X = x_k.copy()
    for j in range(n_sub):
        u = u_old if j < D else u_new
        X = Ad @ X + Bd @ u
    M = np.vstack([X, u_new])
    return float(np.abs(np.linalg.eigvals(M)).max())


# --- 1. size checks before allocation ----------------------------------------------------
@pytest.mark.parametrize("duration,dt,sample_time,extra,key,figure", [
    ("1e9", "0.01", "0.1", "", "duration", "TiB"),
    ("1e6", "1e-7", "1e-7", "", "duration", "PiB"),
    ("10.0", "0.01", "0.1", 'substeps = 1000000000000\nmethod = "rk4"', "substeps", "PiB"),
])
def test_runs_too_large_for_the_memory_are_refused_with_the_figure(
        duration, dt, sample_time, extra, key, figure, tmp_path, capsys):
    study = write_study(tmp_path, duration=duration, dt=dt, sample_time=sample_time,
                        extra=extra)
    start = time.perf_counter()
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "out")
    assert time.perf_counter() - start < 30
    assert code == 2 and out == ""
    line = one_line(err)
    assert f"{study}: {key}: " in line and "needs about" in line and figure in line
    assert "more than the" in line and "of memory available" in line
    assert not (tmp_path / "out").exists()


def test_mpc_horizon_too_large_is_refused_before_its_matrices(tmp_path, capsys):
    study = write_study(tmp_path, controllers=(
        '[[controller]]\nname = "MPC"\nkind = "mpc"\nhorizon = 100000\nQ = [1, 1, 1, 1]\n'
        "R = 1e-6\nforce_limit = 20.0\n"))
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "out")
    assert code == 2
    line = one_line(err)
    assert f"{study}: controller.MPC.horizon: the condensed MPC problem (horizon 100000) " \
           "needs about" in line and "TiB" in line
    code, out, err = run_cli(capsys, "design", SDOF, "--controller", "mpc", "--Q", "1",
                             "--R", "1", "--sample-time", "0.1", "--horizon", "100000")
    assert code == 2 and "--horizon: the condensed MPC problem" in one_line(err)


def test_condensed_bytes_bounds_what_the_problem_allocates():
    """tracemalloc sees NumPy's allocations: the estimate is an upper bound within 3x."""
    A, B = sdof_tmd()
    dm = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, method="zoh")
    Ad, Bd = dm[0], dm[1]
    Ed = np.ones((4, 2)) * 1e-3
    N = 150
    tracemalloc.start()
    MPCProblem(Ad, Bd, np.eye(4), np.eye(1), N, Ed=Ed, Cs=np.array([[0, 1.0, 0, 0]]),
               stroke_limit=0.5, Cv=np.array([[0, 0, 0, 1.0]]), power_limit=1e4)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    est = condensed_bytes(4, 1, 2, N)
    assert peak <= est <= 3 * peak, (peak, est)


@pytest.mark.parametrize("model,duration,sample_time", [
    (SDOF, "1500.0", "0.1"),  # 150 000 steps, ten per sample
    (SDOF, "1000.0", "0.01"),  # 100 000 samples of one step
    (FIXED8, "300.0", "0.1"),  # 30 000 steps of the 8-story plant
])
def test_run_estimate_follows_the_measured_peak(model, duration, sample_time, tmp_path):
    """A long symbolic run: the estimate against the growth of the peak resident size
    (the kernel's VmHWM) during the run, in a fresh interpreter.

    Not ru_maxrss: Linux keeps it across fork and exec, so a child of a large pytest
    process starts with the parent's peak and a run smaller than that shows no growth
    (seen in the full suite: 0 bytes)."""
    study = write_study(tmp_path, duration=duration, sample_time=sample_time, model=model)
    code = f"""
import json, resource
def peak():
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
from reatool.study import load_study, run_study
from reatool.simulation.memory import run_memory
s = load_study({str(study)!r})
est = run_memory(s.plant, s.options, nonlinear=s.nonlinear).total
r0 = peak()
run_study(s, controllers=["passive"], engine="vm")
r1 = peak()
print(json.dumps([est, r1 - r0]))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    est, grown = json.loads(proc.stdout)
    assert grown > 100e6  # the run is large enough to be measured
    # never much below the peak, nor far above it (alone the estimate is 1.15-1.45x the
    # peak; a whole run built with mapaccum, which repeats the parameters over the
    # samples, peaked at 5.3-5.4x the memory of this one)
    assert 0.8 * grown <= est <= 2.0 * grown, (format_bytes(est), format_bytes(grown))


def test_available_memory_is_the_kernels_figure():
    text = Path("/proc/meminfo").read_text() if Path("/proc/meminfo").is_file() else ""
    m = re.search(r"^MemAvailable:\s+(\d+) kB", text, re.M)
    if m is None:
        pytest.skip("no /proc/meminfo")
    kernel = int(m.group(1)) * 1024
    assert available_memory() == pytest.approx(kernel, rel=0.1)


def test_require_memory_states_both_figures():
    require_memory(1023, "x", available=1024)
    with pytest.raises(InputError) as info:
        require_memory(3 * 2**40, "the thing", key="k", hint="less", available=2**30)
    assert str(info.value) == ("k: the thing needs about 3 TiB, more than the 1 GiB of "
                               "memory available; less")
    assert format_bytes(1536) == "1.5 KiB" and format_bytes(100) == "100 bytes"


SWEEP = """
[[sweep]]
path = "controller.P.gain"
values = [5, 10, 15, 20]
"""
P = '[[controller]]\nname = "P"\nkind = "proportional"\noutput = "floor1.disp"\ngain = 15\n'


def test_pool_larger_than_the_memory_is_refused(tmp_path, capsys, monkeypatch):
    import reatool.sweep.pool as pool

    study = write_study(tmp_path, controllers=P, extra=SWEEP)
    monkeypatch.setattr(pool, "available_memory", lambda: 400 * 2**20)
    code, out, err = run_cli(capsys, "sweep", study, "--workers", "4", "--no-plots",
                             "--out", tmp_path / "out")
    assert code == 2
    line = one_line(err)
    assert "--workers: running 4 worker processes" in line and "MiB" in line
    assert "use --workers 2 or fewer" in line


BATCHED = f"""\
model = "{SDOF}"
duration = 10.0
dt = 0.01
sample_time = 0.1
[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"
[[controller]]
name = "passive"
kind = "passive"
{P}
[[sweep]]
path = "damper.tmd.mass"
values = [1.8, 2.0, 2.08, 2.2, 2.4]
"""


def test_batched_chunks_shrink_to_the_memory(tmp_path, monkeypatch):
    """A model sweep of fixed gains on the Bouc–Wen plant runs batched; with room for two
    points per call the results are those of the unconstrained batch."""
    import reatool.sweep.pool as pool
    from reatool.simulation.memory import run_memory
    from reatool.sweep import batchable, prepare_sweep, run_sweep

    study = tmp_path / "s.toml"
    study.write_text(BATCHED, encoding="utf-8")
    s = load_study(study)
    setup = prepare_sweep(s)
    assert all(batchable(setup, s, n)[0] for n in ("passive", "P"))
    full = run_sweep(s)
    one = run_memory(s.plant, s.options, nonlinear=s.nonlinear).total
    assert pool.batch_size(s, 8) == 8
    monkeypatch.setattr(pool, "available_memory", lambda: int(2.5 * one))
    assert pool.batch_size(s, 8) == 2
    small = run_sweep(s)
    assert (full["status"] == "ok").all()
    assert np.allclose(full["value"].to_numpy(float), small["value"].to_numpy(float),
                       rtol=1e-12, equal_nan=True)
    monkeypatch.setattr(pool, "available_memory", lambda: int(0.5 * one))
    assert pool.batch_size(s, 8) == 1  # and the batched run itself is refused: recorded
    monkeypatch.setattr("reatool.resources.available_memory", lambda: int(0.5 * one))
    failed = run_sweep(s)
    assert (failed["status"] == "failed").all()
    assert failed["reason"].str.contains("the batched run").all()


# --- 2. unstable loops below the divergence threshold ------------------------------------
def test_unstable_proportional_loop_is_reported_with_its_spectral_radius(tmp_path, capsys):
    """P = −5 kip/in on the displacement (the issue's case): 100 s stay below the
    threshold, but the sampled loop's spectral radius exceeds one."""
    study = write_study(tmp_path, duration="100.0", controllers=P.replace("15", "-5"))
    runs = run_study(load_study(study))
    A, B = sdof_tmd()
    K = np.array([[5.0 * KIP_PER_IN, 0, 0, 0]])  # u = −K x = −5 z1 (SI)
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, method="zoh")
    expected = float(np.abs(np.linalg.eigvals(Ad - Bd @ K)).max())
    assert expected > 1.0
    rho = runs[1].checks["spectral_radius"]
    assert rho == pytest.approx(expected, rel=1e-9)
    assert runs[0].checks["spectral_radius"] is None  # passive: no linear feedback
    (warning,) = runs[1].warnings
    assert warning.startswith(f"{study}: controller.P: the sampled linear loop of this "
                              "proportional design is unstable")
    assert f"spectral radius {expected:.6g} > 1" in warning

    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "o")
    assert code == 0
    assert f"reatool run: warning: {warning}" in err.splitlines()
    table = {ln.split()[0]: ln.split() for ln in out.splitlines()
             if "loop.spectral_radius" in ln}
    assert float(table["P"][3]) == pytest.approx(expected, rel=1e-4)
    assert "unstable" in " ".join(table["P"])
    assert f"  warning: {warning}" in out
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--json", "--out",
                             tmp_path / "o")
    doc = json.loads(out)
    assert code == 0 and doc["warnings"] == [warning]
    assert doc["runs"][1]["warnings"] == [warning] and "warnings" not in doc["runs"][0]


def test_spectral_radius_follows_the_delay(tmp_path):
    """LQR-like fixed gain with an actuator delay of 5 steps of a 10-step sample."""
    gain = "[50, 0, 10, 0]"  # kip/in and kip*s/in on floor1.z and floor1.v
    ctrl = f'[[controller]]\nname = "SF"\nkind = "state-feedback"\ngain = {gain}\n'
    study = write_study(tmp_path, controllers=ctrl, extra="delay = 0.05")
    (_, sf) = run_study(load_study(study))
    A, B = sdof_tmd()
    K = np.array([[50.0, 0, 10.0, 0]]) * KIP_PER_IN
    assert sf.checks["spectral_radius"] == pytest.approx(
        delayed_radius(A, B, K, 0.1, 0.01, 0.05), rel=1e-9)
    assert sf.checks["spectral_radius"] != pytest.approx(
        delayed_radius(A, B, K, 0.1, 0.01, 0.0), rel=1e-6)


def test_design_warns_of_an_unstable_closed_loop(capsys):
    code, out, err = run_cli(capsys, "design", SDOF, "--controller", "proportional",
                             "--output", "floor1.disp", "--gain=-5", "--sample-time", "0.1",
                             "--json")
    rep = json.loads(out)
    A, B = sdof_tmd()
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, method="zoh")
    rho = float(np.abs(np.linalg.eigvals(Ad - Bd @ np.array([[5.0 * KIP_PER_IN, 0, 0, 0]])))
                .max())
    assert code == 0 and rep["spectral_radius"] == pytest.approx(rho, rel=1e-9)
    (w,) = rep["warnings"]
    assert "sampled closed loop is unstable" in w and err.strip() == f"reatool design: " \
                                                                      f"warning: {w}"
    code, out, err = run_cli(capsys, "design", SDOF, "--controller", "proportional",
                             "--output", "floor1.disp", "--gain=15", "--json")
    rep = json.loads(out)
    assert rep["warnings"] == [] and "spectral_radius" not in rep and err == ""
    growth = np.linalg.eigvals(A - B @ np.array([[-15.0 * KIP_PER_IN, 0, 0, 0]])).real.max()
    assert growth < 0


class _Metrics:
    def __init__(self, values: dict):
        self.values = values

    def value(self, name):
        return self.values.get(name)


def _fake_study(stories, outputs=(), dampers=()):
    model = SimpleNamespace(stories=stories, dampers=dampers)
    plant = SimpleNamespace(model=model, output_names=list(outputs))
    return SimpleNamespace(plant=plant, options=SimpleNamespace(Ts=0.1, delay=0.0),
                           path="s.toml")


def test_drift_ratio_check_with_and_without_heights():
    passive = SimpleNamespace(kind="passive", name="passive", designed=False, context=None)
    s1, s2 = SimpleNamespace(name="floor1", height=3.0), SimpleNamespace(name="floor2",
                                                                          height=4.0)
    m = _Metrics({"floor1.drift.peak": 0.2, "floor2.drift.peak": 0.5})
    checks, warnings = run_checks(_fake_study([s1, s2]), passive, m)
    assert checks["drift_ratio"] == {"story": "floor2", "peak": pytest.approx(0.125)}
    assert 0.125 > DRIFT_RATIO_LIMIT
    (w,) = warnings
    assert w.startswith("s.toml: controller.passive: the peak drift ratio of floor2 is 12.5 %")
    checks, warnings = run_checks(_fake_study([s1, s2]), passive,
                                  _Metrics({"floor1.drift.peak": 0.2,
                                            "floor2.drift.peak": 0.3}))
    assert checks["drift_ratio"] == {"story": "floor2", "peak": pytest.approx(0.3 / 4.0)}
    assert warnings == []
    # the outputs of a model with heights (drift_ratio) are used as they are
    checks, _ = run_checks(_fake_study([SimpleNamespace(name="floor1")],
                                       outputs=["floor1.drift_ratio"]), passive,
                           _Metrics({"floor1.drift_ratio.peak": 0.01}))
    assert checks["drift_ratio"] == {"story": "floor1", "peak": 0.01}
    # no heights: skipped, and said
    checks, warnings = run_checks(_fake_study([SimpleNamespace(name="floor1")]), passive,
                                  _Metrics({"floor1.drift.peak": 9.0}))
    assert checks["drift_ratio"].startswith("skipped: the model gives no story heights")
    assert warnings == []


def test_an_energy_balance_that_does_not_close_is_a_warning(tmp_path):
    """The generation mode of Ex. 10.1 hands over to its LQ inside integration steps: its
    energy balance closes to 3.8 % only, and the run says so; the residual falls with the
    step (as the warning says) and the exact runs beside it close to round-off."""
    text = (ROOT / "studies" / "ex10_1_rea.toml").read_text().replace(
        'model = "../models/', f'model = "{ROOT}/models/').replace("duration = 50.0",
                                                                  "duration = 20.0")
    residuals = {}
    for dt in ("0.01", "0.0025"):
        f = tmp_path / f"s{dt}.toml"
        f.write_text(text.replace("\ndt = 0.01\n", f"\ndt = {dt}\n"))
        runs = {r.name: r for r in run_study(load_study(f), controllers=["LQ", "GEN"])}
        gen = runs["GEN"]
        residuals[dt] = abs(gen.metrics.balance.residual)
        assert (residuals[dt] > BALANCE_LIMIT) == any(
            "the energy balance closes only to" in w for w in gen.warnings)
        assert abs(runs["LQ"].metrics.balance.residual) < 1e-9
        assert not any("energy balance" in w for w in runs["LQ"].warnings)
    assert residuals["0.01"] > BALANCE_LIMIT
    assert residuals["0.0025"] < residuals["0.01"] / 2


def test_stroke_beyond_the_mpc_limit_is_a_warning(tmp_path):
    ctrl = ('[[controller]]\nname = "MPC"\nkind = "mpc"\nhorizon = 10\nQ = [2000, 1, 1, 1]\n'
            "R = 0.1\nforce_limit = 20.0\nstroke_limit = 5.0\n")
    study = write_study(tmp_path, controllers=ctrl, duration="10.0")
    (passive, mpc) = run_study(load_study(study))
    peak = mpc.metrics.value("tmd.stroke.peak")
    assert mpc.checks["stroke"]["limit"] == pytest.approx(5.0 * 0.0254)
    assert mpc.checks["stroke"]["peaks"]["tmd"] == peak
    beyond = peak > 5.0 * 0.0254 * (1 + 1e-6)
    assert beyond == any("stroke peaks at" in w for w in mpc.warnings)
    assert beyond  # the soft limit is exceeded under this wind (counted as violations)
    assert mpc.violations()["stroke"] > 0
    assert passive.checks["stroke"] is None


# --- 3. divergence messages that fit the case ---------------------------------------------
def test_feedback_divergence_names_the_state_and_the_loops_radius(tmp_path, capsys):
    study = write_study(tmp_path, controllers=P.replace("15", "-500"))
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "o")
    line = one_line(err)
    m = re.search(r"diverged at t = ([\d.]+) s: (\S+) = (\S+) \(SI\); the sampled linear "
                  r"loop of this proportional design is unstable \(spectral radius (\S+) > 1",
                  line)
    assert code == 1 and m, line
    assert m.group(2) in ("floor1.z", "tmd.z", "floor1.v", "tmd.v")
    assert abs(float(m.group(3))) > 1e6
    A, B = sdof_tmd()
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, method="zoh")
    rho = np.abs(np.linalg.eigvals(Ad - Bd @ np.array([[500.0 * KIP_PER_IN, 0, 0, 0]]))).max()
    assert float(m.group(4)) == pytest.approx(rho, rel=1e-3)
    # a run diverging at 1e6 from 1 m grows by rho per sample: about log(1e6)/log(rho)
    assert float(m.group(1)) == pytest.approx(0.1 * np.log(1e6) / np.log(rho), rel=0.5)


STIFF = """\
name = "stiff Bouc-Wen SDOF"
units = { length = "m", force = "N", time = "s" }
[[story]]
name = "floor1"
mass = 1.0
damping = 0.5
stiffness = 10000.0
[story.hysteresis]
alpha = 0.5
A = 1.0
beta = 0.5
gamma = 0.5
n = 1
yield_displacement = 0.01
"""


@pytest.mark.parametrize("dt,diverges", [("0.05", True), ("0.005", False)])
def test_passive_divergence_points_at_the_time_step(dt, diverges, tmp_path, capsys):
    """A passive Bouc–Wen run integrated by RK4 with ω·dt = 5 (ω = √(k/m) = 100 rad/s)."""
    (tmp_path / "m.toml").write_text(STIFF, encoding="utf-8")
    study = tmp_path / "s.toml"
    study.write_text(f'model = "m.toml"\nduration = 2.0\ndt = {dt}\n[[excitation]]\n'
                     'kind = "ground"\nrecord = "elcentro"\n[[controller]]\nname = "passive"'
                     '\nkind = "passive"\n', encoding="utf-8")
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "o")
    if not diverges:
        assert code == 0
        return
    line = one_line(err)
    assert code == 1 and "is the feedback unstable" not in line
    m = re.search(r"fastest mode of the linearised plant \(([\d.]+) rad/s.*ω·h = ([\d.]+) > "
                  r"([\d.]+)", line)
    assert m, line
    omega = np.abs(np.linalg.eigvals([[0.0, 1.0], [-10000.0, -0.5]])).max()  # elastic at rest
    assert float(m.group(1)) == pytest.approx(omega, rel=1e-3)
    assert float(m.group(2)) == pytest.approx(omega * float(dt), rel=1e-2)
    assert float(m.group(3)) == RK4_LIMIT and "reduce dt or raise substeps" in line
    assert "no linear feedback to judge (a passive controller)" in line


def test_stable_linear_passive_run_blames_the_excitation(tmp_path):
    study = write_study(tmp_path, duration="20.0")
    study.write_text(study.read_text().replace("amplitude = 9.75", "amplitude = 1e12"))
    with pytest.raises(ComputationError) as info:
        run_study(load_study(study))
    assert "integrated exactly" in str(info.value) and "excitation" in str(info.value)


# --- 4. one failing controller does not discard the study ---------------------------------
def test_one_diverging_controller_keeps_the_others(tmp_path, capsys):
    ff = '[[controller]]\nname = "FF"\nkind = "feedforward"\ngain = 0.12\n'
    study = write_study(tmp_path, controllers=P.replace("15", "-500") + ff)
    s = load_study(study)
    with pytest.raises(ComputationError, match="'P'"):
        run_study(s)  # the default is unchanged
    runs, failures = run_study_failures(s)
    assert [r.name for r in runs] == ["passive", "FF"]
    assert [f.controller for f in failures] == ["P"] and "diverged" in failures[0].reason
    out = tmp_path / "out"
    code, text, err = run_cli(capsys, "run", study, "--no-plots", "--out", out, "--json")
    doc = json.loads(text)
    assert code == 1 and [r["controller"] for r in doc["runs"]] == ["passive", "FF"]
    assert doc["failures"] == [{"controller": "P", "reason": failures[0].reason}]
    line = one_line(err)
    assert line == (f"reatool run: {failures[0].reason} (the results of passive, FF are in "
                    f"{out}/)")
    assert {p.name for p in out.iterdir()} == {"passive.npz", "FF.npz", "metrics.csv",
                                               "reatool-run.json"}
    csv_text = (out / "metrics.csv").read_text()
    assert "\nFF," in csv_text and "\nP," not in csv_text
    peak = doc["runs"][1]["metrics"]["floor1.disp"]["peak"]
    npz = np.load(out / "FF.npz")
    y = npz["y"][:, list(npz["output_names"]).index("floor1.disp")]
    assert np.abs(y).max() == pytest.approx(peak, rel=1e-12)


def test_every_controller_failing_writes_nothing(tmp_path, capsys):
    study = write_study(tmp_path, controllers=P.replace("15", "-500"))
    study.write_text(study.read_text().replace('name = "passive"\nkind = "passive"\n', (
        'name = "SF"\nkind = "state-feedback"\ngain = [1000, 0, 0, 0]\n')))
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "o")
    line = one_line(err)
    assert code == 1 and out == ""
    assert line.startswith("reatool run: 2 of 2 controllers failed: the run with controller "
                           "'SF' diverged") and "; the run with controller 'P' diverged" in line
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_sampled_loop_of_the_test_agrees_with_scipy_without_delay():
    """The test's own sub-step composition against scipy's ZOH (no delay)."""
    A, B = sdof_tmd()
    K = np.array([[30.0, 0, 5.0, 0]]) * KIP_PER_IN
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, method="zoh")
    direct = np.abs(np.linalg.eigvals(Ad - Bd @ K)).max()
    # one more independent form: the matrix exponential of the augmented system
    E = sla.expm(np.block([[A, B], [np.zeros((1, 5))]]) * 0.1)
    assert np.allclose(E[:4, :4], Ad) and np.allclose(E[:4, 4:], Bd)
    assert delayed_radius(A, B, K, 0.1, 0.01, 0.0) == pytest.approx(direct, rel=1e-9)


# --- siblings the command-line fuzzing found ------------------------------------------------
def test_sensitivity_of_a_run_too_large_is_refused(tmp_path, capsys):
    study = write_study(tmp_path, duration="1e9", extra=(
        '[sensitivity]\nwrt = ["story.floor1.stiffness"]\nmetric = "floor1.disp.rms"'),
        controllers=P)
    code, out, err = run_cli(capsys, "sensitivity", study, "--no-plots")
    line = one_line(err)
    assert code == 2 and f"{study}: duration: the differentiated run (" in line
    assert "needs about" in line and "TiB" in line


def test_controllers_on_a_model_without_inputs_are_refused(tmp_path, capsys):
    model = tmp_path / "m.toml"
    model.write_text('name = "no damper"\n[[story]]\nmass = 1.0\nstiffness = 1.0\n')
    study = write_study(tmp_path, model=model.as_posix(), controllers=P)
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "o")
    assert code == 2 and one_line(err) == (
        f"reatool run: {study}: controller.P.kind: the model has no damper that takes an "
        "input: a proportional controller has nothing to drive (add a [[damper]], or use "
        "passive)")
    study.write_text(study.read_text().replace(P, ""))
    assert main(["run", str(study), "--no-plots", "--out", str(tmp_path / "o")]) == 0
    code, out, err = run_cli(capsys, "design", model, "--controller", "lqr", "--Q", "1",
                             "--R", "1")
    assert code == 2 and "--controller: the model has no damper" in one_line(err)


def test_a_step_count_beyond_a_float_is_one_line(tmp_path, capsys):
    study = write_study(tmp_path, dt="5e-324", sample_time="5e-324", duration="1.0")
    code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", tmp_path / "o")
    assert code == 2 and "too many steps" in one_line(err)
