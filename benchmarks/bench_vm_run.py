"""The ``vm`` engine's whole run as one CasADi Function: time and peak memory of the run
built with CasADi's ``mapaccum`` (the fixed inputs ``p`` and ``pa`` repeated into one
column per sample; the engine's former build), with
:func:`reatool.simulation.accumulate.accumulate` (the same tower of unrolled loops, the
fixed inputs handed to every call once; :meth:`ClosedLoop.function` today) and its
records converted from CasADi's matrices by ``np.array``, and the same accumulated run
evaluated straight into NumPy arrays (``Function.buffer``, the engine today), with the
run memory estimate (:func:`reatool.simulation.memory.run_memory`) against the peak.

Each case runs ``run_study(..., engine="vm")`` (the loop's set-up, the Function's build,
its evaluation, the histories and the metrics: what ``reatool run --engine vm`` does) in
a fresh interpreter, three times per variant (the least times are reported);
``mapaccum`` replaces :meth:`ClosedLoop.function` there by the same sample accumulated
with ``mapaccum``, and ``mapaccum`` and ``accumulate`` evaluate the Function by its call
with the results converted (the engine's former evaluation).  The peak is the growth of
the kernel's peak resident size (``VmHWM``) over the run; the times the run's wall-clock
and CPU time (the CPU time is the steadier figure on a shared machine).  The variants'
state histories are compared bit for bit.  For the SDOF cases the evaluation alone is
timed too (the call, the call with its results converted, the evaluation into buffers).

Cases: the SDOF + TMD (models/sdof_tmd.toml, linear, wind) at 10 steps per sample over
10 000, 100 000 and 300 000 steps and at one step per sample over 100 000; the 8-story
(models/fixed8_tmd.toml) at 10 steps per sample over 60 000 steps.

Run: ``python benchmarks/bench_vm_run.py`` (writes benchmarks/results/vm_run.txt).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINES: list[str] = []
REPEATS = 3
"""Runs per variant and case (the least times are reported)."""

STUDY = """\
model = "{model}"
hysteresis = false
nonlinear = false
duration = {duration}
dt = 0.01
sample_time = {sample_time}
[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"
[[controller]]
name = "passive"
kind = "passive"
"""

CHILD = r"""
import hashlib, json, sys, time
import casadi as ca
import numpy as np
from reatool.simulation import ClosedLoop, _engines
from reatool.simulation._sample import sample_function
from reatool.simulation.memory import run_memory
from reatool.study import load_study, run_study


def peak():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024


def mapaccum_function(self, W, compile=False, initial=None):
    sample = sample_function(self, self.law_function(held=True), None, 0, 0, None)
    run = sample.mapaccum("run", self.N)
    P = ca.MX.sym("p", self.plant.n_p)
    PA = ca.MX.sym("pa", self.actuator.params().size)
    args = [ca.DM(self.initial_state(initial)), ca.DM(W), ca.DM(self.times()[None, :]),
            P] + ([PA] if PA.numel() else [])
    A, O = run(*args)
    return ca.Function("closed_loop", [P, PA], [A, O], ["p", "pa"], ["acc", "out"])


def converted(F, args):
    return [np.array(m) for m in F(*args)]


study, variant = sys.argv[1], sys.argv[2]
if variant == "mapaccum":
    ClosedLoop.function = mapaccum_function
if variant in ("mapaccum", "accumulate"):
    _engines.evaluate_into_arrays = converted
s = load_study(study)
est = run_memory(s.plant, s.options, nonlinear=s.nonlinear).total
r0 = peak()
t, c = time.perf_counter(), time.process_time()
(r,) = run_study(s, controllers=["passive"], engine="vm")
elapsed, cpu = time.perf_counter() - t, time.process_time() - c
grown = peak() - r0
digest = hashlib.sha256(np.ascontiguousarray(r.result.x).tobytes()
                        + np.ascontiguousarray(r.result.y).tobytes()).hexdigest()
print(json.dumps({"time": elapsed, "cpu": cpu, "grown": grown, "est": est, "digest": digest,
                  "steps": s.options.n_samples * s.options.n_sub}))
"""

STAGE = r"""
import json, sys, time
import numpy as np
from reatool.simulation import ClosedLoop, design
from reatool.simulation._engines import evaluate_into_arrays
from reatool.study import load_study

s = load_study(sys.argv[1])
c = design(s.plant, s.controller("passive"), s.options, s.excitations, nonlinear=s.nonlinear)
loop = ClosedLoop(s.plant, c, s.options, nonlinear=s.nonlinear)
F = loop.function(loop.data(s.excitations))
pa = loop.actuator.params()
out = {}
for name in ("call", "converted", "buffers"):
    best = float("inf")
    for _ in range(3):
        t = time.process_time()
        if name == "buffers":
            A, O = evaluate_into_arrays(F, [loop.p, pa])
        else:
            A, O = F(loop.p, pa)
            if name == "converted":
                A, O = np.array(A), np.array(O)
        best = min(best, time.process_time() - t)
        del A, O
    out[name] = best
print(json.dumps(out))
"""

CASES = [  # (label, model, duration [s], sample time [s])
    ("SDOF, 10 steps/sample", "sdof_tmd.toml", 100.0, 0.1),
    ("SDOF, 10 steps/sample", "sdof_tmd.toml", 1000.0, 0.1),
    ("SDOF, 10 steps/sample", "sdof_tmd.toml", 3000.0, 0.1),
    ("SDOF, 1 step/sample", "sdof_tmd.toml", 1000.0, 0.01),
    ("8-story, 10 steps/sample", "fixed8_tmd.toml", 600.0, 0.1),
]


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def child(study: Path, variant: str) -> dict:
    """The variant's run, :data:`REPEATS` times (each in its own interpreter): the least
    wall and CPU times, the peak of the first (the same every time)."""
    runs = []
    for _ in range(REPEATS):
        proc = subprocess.run([sys.executable, "-c", CHILD, str(study), variant],
                              capture_output=True, text=True, timeout=1200)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-2000:])
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    best = dict(runs[0])
    best["time"] = min(r["time"] for r in runs)
    best["cpu"] = min(r["cpu"] for r in runs)
    assert len({r["digest"] for r in runs}) == 1
    return best


VARIANTS = ("mapaccum", "accumulate", "buffers")


def stage(study: Path) -> dict:
    """The evaluation alone in a fresh interpreter: CPU times [s] of the run's call,
    the call converted and the evaluation into buffers."""
    proc = subprocess.run([sys.executable, "-c", STAGE, str(study)], capture_output=True,
                          text=True, timeout=1200)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    py = ".".join(map(str, sys.version_info[:3]))
    say(f"# the vm engine's run: mapaccum, accumulate, accumulate into NumPy buffers "
        f"({time.strftime('%Y-%m-%d')}, python {py})")
    say()
    say(f"run_study(engine='vm'), passive, linear, wind; a fresh interpreter per run, "
        f"{REPEATS} runs each (least times); peak: growth of VmHWM over the run")
    say("mapaccum, accumulate: the run's records converted from CasADi matrices "
        "(np.array); buffers: written by the Function into NumPy arrays (today's engine)")
    say(f"machine: {os.cpu_count()} cores, load average at the start "
        f"{os.getloadavg()[0]:.1f} (wall times rise with the load; CPU times much less)")
    say()
    head = " | ".join(f"{v:^24s}" for v in VARIANTS)
    say(f"{'case':25s} {'steps':>6s} | {head} | {'acc./buf.':^11s} | {'estimate':^16s} | same")
    sub = " | ".join(f"{'wall':>6s} {'CPU':>6s} {'peak':>10s}" for _ in VARIANTS)
    say(f"{'':25s} {'':6s} | {sub} | {'CPU':>5s} {'peak':>5s} | {'':7s} {'/peak':>8s} |")
    loads, stages = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, model, duration, ts) in enumerate(CASES):
            study = Path(tmp) / f"case{k}.toml"
            study.write_text(STUDY.format(model=(ROOT / "models" / model).as_posix(),
                                          duration=duration, sample_time=ts),
                             encoding="utf-8")
            loads.append(os.getloadavg()[0])
            runs = [child(study, v) for v in VARIANTS]
            old, new = runs[1], runs[2]
            same = "yes" if len({r["digest"] for r in runs}) == 1 else "NO"
            cells = " | ".join(f"{r['time']:5.2f}s {r['cpu']:5.2f}s {r['grown'] / 2**20:6.0f} MiB"
                               for r in runs)
            say(f"{label:25s} {new['steps']:6d} | {cells} | "
                f"{old['cpu'] / new['cpu']:4.1f}x {old['grown'] / new['grown']:4.1f}x | "
                f"{new['est'] / 2**20:3.0f} MiB {new['est'] / new['grown']:5.2f}x | {same}")
            if k < 4:
                stages.append((label, new["steps"], stage(study)))
    say()
    say("the evaluation alone (CPU, least of 3 in one interpreter): the accumulated "
        "run's call, the call with its results converted, the evaluation into buffers")
    for label, steps, t in stages:
        say(f"{label:25s} {steps:6d} | call {t['call']:5.3f}s | converted "
            f"{t['converted']:5.3f}s | buffers {t['buffers']:5.3f}s | "
            f"{t['converted'] / t['buffers']:4.1f}x")
    say()
    say("acc./buf.: accumulate (converted) over buffers; estimate: run_memory(...).total "
        "against the buffers run's peak; same: the three state histories bit for bit")
    say(f"load average (1 min) before each case: {', '.join(f'{v:.1f}' for v in loads)}; "
        f"at the end {os.getloadavg()[0]:.1f}")
    out = ROOT / "benchmarks" / "results" / "vm_run.txt"
    out.write_text("\n".join(LINES) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
