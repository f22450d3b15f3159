"""Speed of output feedback: an LQG loop against the full-state LQR loop, measured in one run.

Target: an LQG loop runs on the compiled and modal engines at no more than 1.5x the
full-state loop's time.

Problems (every contestant in the same run, the same machine and load):

- the 8-story building with its REA-driven roof damper (models/fixed8_tmd_rea.toml, the
  shipped evaluation studies/eval_fixed8_rea_lqg.toml) over its eight FEMA P695
  far-field records (each its length plus 5 s), the records as columns of one call; the
  controller sampled at 0.01 s and, so that the modal engine may run it (one integration
  step per sample), dt = 0.01 s here instead of the study's 0.005 s. Controllers: the
  study's LQ (full state); its LQG (accelerometers on floors 2, 5, 8 with 20 Hz
  Butterworth filters and the motor's encoder); LQG-disp, the same LQR on a Kalman
  estimate from the encoder and the roof's displacement (studies/
  robust_fixed8_lqg_stiffness.toml's sensors, no filters);
- the 60-story building (studies/wind_60story.toml: 122 states, 10 minutes of turbulent
  wind on every story, 12000 samples of 0.05 s): its LQ against an LQG from accelerometers
  on floors 20, 40 and 60 (0.002 g RMS) and the encoder (5e-4 rad), the wind white of
  5 kN per story in the filter's model.

Per contestant and engine: end to end (the design, the loop's set-up and the run of
every column: a fresh controller each repeat, compiled code in the disk cache) and
stepping only (the engine's run of the columns on a loop already set up), the best of
``--repeats`` rounds (default 3) in which the contestants of a problem and engine run in
turn after one warm-up each; the LQG's ratio to the LQR's on the same engine and problem.

Run: ``python benchmarks/bench_sensors.py`` (writes benchmarks/results/sensors.txt).

What the runs of results/sensors.txt show (a 2-core machine shared with other jobs, load
~1-4, one BLAS thread: ``OPENBLAS_NUM_THREADS=1``, which the header states — with more, idle
BLAS threads spinning under load made the CPU seconds meaningless; wall-clock differences
below ~30 % on the 8-story's 0.05 s runs are noise, the CPU seconds are steadier):

- compiled: every LQG within the target; the 8-story LQG behind filtered
  accelerometers at 1.44x the LQR's CPU time end to end and 1.16x stepping (another
  run 1.45 / 1.16; interleaved rounds best of 10: 1.47 / 1.21; was 1.56 / 1.65 and
  1.53 / 1.60 with its law generated: per column and sample the readings, filters,
  estimator terms and four noise generators, whose libm fmod was most of the law's
  time).  Where the controller is affine in the plant state, the disturbance and its
  own stepped state (the modal engine's state law, the held input a state entry), the
  loop runs it as data: one product per column and sample, its row in registers, the
  noise generators stepped beforehand in the library once per distinct starting state
  (the C run 12.2 -> 5.5 ms against the LQR's 2.3).  What remains end to end is the
  set-up the LQR has not: the estimator's design and law (~5 ms), the state law
  (~5 ms).  Above 64 rows (the 60-story's estimator) the law stays generated code with
  the estimator's update a product with data (127 x 127, own kernel or BLAS; the
  library's source went from 1.2 MB to 142 kB, a fresh compile of a new design from
  17.6 s to 0.5 s, the loop's step from ~13 us to ~2 us a sample); fmod of whole
  numbers is the integers' remainder in all generated code (bit-identical; 60-story
  LQG stepping 0.191 -> 0.158 s CPU, old and new code measured one after the other).
  results/sensors.txt: ``--repeats 5`` at load ~1.2-1.8;
- modal: the 60-story LQG at 1.37x the LQR's CPU time end to end and 1.19x stepping,
  the 8-story LQG-disp at 1.28x / 1.21x (target met; were 1.59 / 1.52 and 1.66 / 1.38;
  an earlier run of the same code 1.33 / 1.26 and 1.32 / 1.42).
  The state law's Jacobian is one tangent graph of the seed alone (checked not to read
  the point: the Jacobian is constant), evaluated along every direction and read from
  the evaluation buffer — the same numbers bit for bit as the forward derivatives at two
  points it replaces (60-story set-up of the law ~0.07 -> ~0.02 s CPU).  What remains
  is that plant and estimate are one system of 249 states against the plant's 122: its
  eigen-decomposition (~0.045 s against ~0.006 s), the forcing's product and the
  states formed from the modes for the energy balance (twice the LQR's).  The noise
  generators' sequence is stepped once for columns that start from the same state (a
  record suite: 8-story 8.0 -> 1.3 ms), its evaluation buffers kept;
- the modal engine took no LQG from accelerometers behind anti-aliasing filters (its
  eigenvector basis has a condition of 5.7e10: the filters' pole pair five times, in the
  loop's filter states and in the estimate's).  It now runs it in a block-diagonal form
  (one 10-state block for that cluster, the other modes by their eigenvalues; the
  transform's condition 5e4 in the balanced coordinates), its commands within 1.3e-11
  of the compiled engine's.  The 8-story LQG's CPU ratio to the LQ on the modal engine:
  1.39 / 1.34 in an earlier results/sensors.txt (its LQ measured slow there; 1.13 / 0.96
  in the current one); runs of the three
  contestants interleaved, 15 rounds each, best of each: 1.47-1.57 end to end, 1.34-1.38
  stepping (LQG-disp 1.24-1.31 / 1.17-1.18; the compiled LQG 1.60 / 1.63 in the same
  way).  What the LQG adds to the LQ's ~30 ms: the state law and its Function (~10 ms,
  as LQG-disp), the filtered Kalman design (~2 ms), the noise sequences (~2 ms) and the
  block form (~1.2 ms beyond the eigenvectors: a real Schur form, the cluster moved up
  by LAPACK's trsen, an inverse); its stepping is a 10 x 10 product a sample.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from dataclasses import replace
from importlib.metadata import version
from pathlib import Path

import numpy as np

from reatool.evaluation import context, prepare_evaluation
from reatool.numerics import blas_threads
from reatool.simulation import ClosedLoop, design
from reatool.simulation._engines import choose
from reatool.simulation._modal import ModalLoop, modal_form, state_law
from reatool.study.study import load_study

ROOT = Path(__file__).resolve().parents[1]
LINES: list[str] = []
TARGET = 1.5

ROBUST_SENSORS = '''
[[sensor]]
name = "enc"
measures = "tmd.angle"
noise = 0.01
seed = 1

[[sensor]]
name = "roof"
measures = "floor8.disp"
noise = "2 mm"
seed = 2

[[controller]]
name = "LQG-disp"
kind = "lqg"
Q = { default = 0.0, @Q@ }
R = 0.01
sensors = ["enc", "roof"]
process_noise = { "ground.acc" = "0.5 m/s^2" }
'''.replace("@Q@", ", ".join(f'"floor{i}.z" = 500' for i in range(1, 9)))

TALL_SENSORS = '''
[[sensor]]
name = "a20"
measures = "floor20.acc"
noise = "0.002 g"
seed = 20

[[sensor]]
name = "a40"
measures = "floor40.acc"
noise = "0.002 g"
seed = 40

[[sensor]]
name = "a60"
measures = "floor60.acc"
noise = "0.002 g"
seed = 60

[[sensor]]
name = "encoder"
measures = "tmd.angle"
noise = 5e-4
seed = 9

[[controller]]
name = "LQG"
kind = "lqg"
Q = { default = 1e4, "tmd.z" = 0.0, "tmd.v" = 0.0 }
R = 1.0
discrete = true
sensors = ["a20", "a40", "a60", "encoder"]
process_noise = "5 kN"
'''


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def study_file(tmp: Path, name: str, edit) -> Path:
    """A copy of a shipped study with its model (and suite) paths made absolute."""
    text = (ROOT / "studies" / name).read_text()
    text = text.replace('model = "../models/', f'model = "{ROOT}/models/')
    text = text.replace('suite = "suites/', f'suite = "{ROOT}/studies/suites/')
    out = tmp / name
    out.write_text(edit(text))
    return out


def eight_story(tmp: Path) -> Path:
    def edit(text: str) -> str:
        text = text.replace("dt = 0.005", "dt = 0.01")
        return text + ROBUST_SENSORS
    return study_file(tmp, "eval_fixed8_rea_lqg.toml", edit)


def tall(tmp: Path) -> Path:
    def edit(text: str) -> str:
        return text.split("[comfort]")[0] + TALL_SENSORS
    return study_file(tmp, "wind_60story.toml", edit)


def measure(path: Path, name: str, sets, durations, engine: str, repeats: int,
            warm: bool = True) -> dict:
    """End-to-end and stepping times of one controller on one engine (best of repeats,
    after a warm-up run unless ``warm`` is False), and its first column's command
    history."""
    ends, steps, cpus, scpus, u = [], [], [], [], None
    info = ""
    for rep in range(0 if warm else 1, repeats + 1):  # 0: a warm-up (imports, libraries)
        st = load_study(path)
        opt = st.options if durations is None else _options(st, max(durations))
        c = st.controller(name)
        t0, c0 = time.perf_counter(), time.process_time()
        design(st.plant, c, opt, sets[0], nonlinear=st.nonlinear)
        loop = ClosedLoop(st.plant, c, opt, nonlinear=st.nonlinear)
        try:
            res = loop.run_batch(sets, durations=durations, engine=engine)
        except ValueError as exc:  # the engine does not admit the loop
            return {"refused": str(exc).split(" (")[0][:90], "why": _why(loop)}
        end, cpu = time.perf_counter() - t0, time.process_time() - c0
        u = res[0].u.copy()
        eng = choose(loop, engine)
        init = np.repeat(loop.initial_state()[None, :], len(sets), axis=0)
        n = [loop.N] * len(sets) if durations is None else [
            round(d / opt.Ts) for d in durations]
        t0, c0 = time.perf_counter(), time.process_time()
        with blas_threads(1):  # as a run's call
            eng.run_columns(sets, init, n)
        if rep:
            ends.append(end)
            steps.append(time.perf_counter() - t0)
            cpus.append(cpu)
            scpus.append(time.process_time() - c0)
        info = f"{loop.layout.n_x} + {loop.layout.n_z} states"
        if engine == "modal":
            form = loop.modal_loop.form
            info += f", cond {form.condition:.0e}"
            if form.blocks:
                info += f", blocks {'+'.join(str(b.shape[0]) for b in form.blocks)}"
    return {"end": min(ends, default=np.nan), "step": min(steps, default=np.nan), "u": u,
            "cpu": min(cpus, default=np.nan), "scpu": min(scpus, default=np.nan),
            "info": info}


def _options(st, duration: float):
    return replace(st.options, duration=duration)


def _why(loop) -> str:
    """Why the modal engine refuses a loop (its structure, or its modes)."""
    if not loop.modal_possible:
        return "not one linear sampled system (steps per sample, delay or actuator)"
    z0 = loop.layout.split(loop.initial_state())["z"]
    law = state_law(loop.control_at_own_command, loop.p, z0)
    if law is None:
        return "the law is not affine"
    A = ModalLoop.state_matrix(loop.matrices, law)
    lam, V = np.linalg.eig(A)
    cond = np.linalg.norm(V, 1) * np.linalg.norm(np.linalg.inv(V), 1)
    assert modal_form(A) is None
    return (f"its eigenvector basis has condition {cond:.1e} (> 1e5), and no block form "
            "within it")


def table(title: str, path: Path, names: list[str], sets, durations, repeats: int) -> None:
    say()
    say(title)
    for engine in ("compiled", "modal"):
        # warmed up once each, then measured in turn round by round (the best of each), so
        # that a change of the machine's load meets every contestant alike
        got = {n: measure(path, n, sets, durations, engine, 0) for n in names}
        for _ in range(repeats):
            for n in names:
                if "refused" in got[n]:
                    continue
                g = measure(path, n, sets, durations, engine, 1, warm=False)
                for k in ("end", "step", "cpu", "scpu"):
                    got[n][k] = np.fmin(got[n][k], g[k])
                got[n]["u"], got[n]["info"] = g["u"], g["info"]
        base = got[names[0]]
        for n in names:
            g = got[n]
            if "refused" in g:
                say(f"  {engine:9s} {n:9s} refused: {g['why']}")
                continue
            line = (f"  {engine:9s} {n:9s} ({g['info']:>38s})  end to end {g['end']:6.3f} s"
                    f"  stepping {g['step']:6.3f} s  cpu {g['cpu']:6.3f} / {g['scpu']:6.3f} s")
            if n != names[0] and "refused" not in base:
                re, rs = g["end"] / base["end"], g["step"] / base["step"]
                rc, rsc = g["cpu"] / base["cpu"], g["scpu"] / base["scpu"]
                ok = "met" if max(re, rs) <= TARGET else "NOT met"
                ok_cpu = "met" if max(rc, rsc) <= TARGET else "NOT met"
                line += (f"  ratio {re:4.2f} / {rs:4.2f} ({ok})  cpu ratio {rc:4.2f} / "
                         f"{rsc:4.2f} ({ok_cpu})")
            say(line)
        compiled = {n: g for n, g in got.items() if "u" in g}
        if engine == "modal":
            for n, g in compiled.items():
                ref = measure(path, n, sets[:1], None if durations is None else durations[:1],
                              "compiled", 0)
                d = np.abs(g["u"] - ref["u"]).max() / np.abs(ref["u"]).max()
                say(f"    {n}: modal vs compiled commands (first column) max rel diff {d:.1e}")


def main() -> None:
    repeats = int(sys.argv[sys.argv.index("--repeats") + 1]) if "--repeats" in sys.argv else 3
    say("Output feedback benchmark: LQG vs full-state LQR on the compiled and modal engines")
    say(f"python {platform.python_version()}, {platform.machine()}, casadi {version('casadi')}, "
        f"numpy {np.__version__}, {os.cpu_count()} cores")
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    say(f"BLAS threads: {threads} (the stepping runs on one, as a run's call does)")
    load0 = os.getloadavg()
    say(f"load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        p8 = eight_story(tmp)
        setup = prepare_evaluation(ROOT / "studies" / "eval_fixed8_rea_lqg.toml")
        ctx = context(setup)
        records = list(dict.fromkeys(p["record"] for p in setup.points))
        sets = [ctx.excitations(r, 1.0) for r in records]
        durations = [ctx.duration(ex) for ex in sets]
        samples = round(sum(durations) / 0.01)
        table(f"8-story + REA damper, {len(sets)} far-field records as columns "
              f"({samples} samples of 0.01 s in all), dt = 0.01 s",
              p8, ["LQ", "LQG", "LQG-disp"], sets, durations, repeats)
        p60 = tall(tmp)
        st = load_study(p60)
        table("60-story + REA damper, 10 min of turbulent wind (12000 samples of 0.05 s)",
              p60, ["LQ", "LQG"], [st.excitations], None, repeats)
    load1 = os.getloadavg()
    say()
    say(f"load average at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} "
        "(2 cores shared with other jobs: times are wall-clock)")
    say("ratio = LQG / LQR on the same engine and problem, end to end / stepping; "
        f"target <= {TARGET}")
    say("cpu = CPU seconds of this process, end to end / stepping (less sensitive to the "
        "other jobs' load than wall-clock); cpu ratio = LQG / LQR of those")
    out = ROOT / "benchmarks" / "results" / "sensors.txt"
    out.write_text("\n".join(LINES) + "\n")


if __name__ == "__main__":
    main()
