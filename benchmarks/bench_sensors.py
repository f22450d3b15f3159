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

What results/sensors.txt shows (``--repeats 9``, one BLAS thread:
``OPENBLAS_NUM_THREADS=1``, which the header states; 2 cores shared with other jobs, whose
load slows every contestant ~1.6x at times — the ratios of one run are measured in the
same rounds, so a change of load meets them alike):

- every LQG within the target on both engines, end to end and stepping: the 8-story LQG
  behind filtered accelerometers at 1.37 / 1.22 (compiled) and 1.43 / 1.24 (modal), the
  8-story LQG-disp at 1.27 / 1.11 and 1.23 / 1.09, the 60-story LQG at 1.30 / 1.17 and
  1.32 / 1.33.  Eight runs on one day, during the last changes and after them, put the
  modal 8-story filtered LQG at 1.34 to 1.43 end to end and 1.24 to 1.32 stepping, once
  at 1.50 / 1.43 (a load that slowed every contestant 1.7x); the version before them
  measured 1.52 to 1.59 / 1.35 to 1.45.
- What the modal LQG adds to the LQR's time is mostly set-up: the estimator's design
  (~1 ms), its law's graph (~2 ms: a CasADi operation costs ~22 us a Python call
  whatever its size, so the sensors' readings are formed for all sensors at once), the
  state law that finds it affine (~3.5 ms), the block form (~1.8 ms beyond the LQR's
  eigenvectors); in the stepping, 50 modal coordinates instead of 18 (the plant's states
  formed from them, ~3 ms) and the noise draws (0.7 ms: the generators' integer
  recurrence in closed form and numpy's Box-Muller for every sample at once, where the
  virtual machine took 2 to 2.7 ms one sample after another).  On a record suite longer
  than this one's 28000 samples the end-to-end ratio tends to the stepping one.

How the engines run it.  Compiled: where the controller is affine in the plant state,
the disturbance and its own stepped state (the modal engine's state law, the held input
a state entry), the loop runs it as data, one product per column and sample, the noise
generators stepped beforehand in the library once per distinct starting state (the C
run 12.2 -> 5.5 ms against the LQR's 2.3; it was generated code, 1.56 / 1.65); above 64
rows (the 60-story's estimator) the law stays generated code with the estimator's update
a product with data (127 x 127; a fresh compile of a new design 17.6 s -> 0.5 s), and
fmod of whole numbers is the integers' remainder in all generated code (bit-identical;
60-story LQG stepping 0.191 -> 0.158 s).  Modal: plant and controller state are one
sampled system; the filters' pole pair appears five times (in the loop's filter states
and in the estimate's), so the eigenvector basis has condition 5.7e10, and the engine
takes a block-diagonal form instead (one 10-state block for that cluster, the other
modes by their eigenvalues; the transform's condition 5e4 in balanced coordinates), its
commands within 1.3e-11 of the compiled engine's.  The contestants of a problem and
engine run in turn, round by round (a change of load meets them alike; measured back to
back instead, the modal 8-story LQG's ratio moved by 0.2 from run to run).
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
