"""The ``vm`` engine's whole run as one CasADi Function: time and peak memory of the run
built with CasADi's ``mapaccum`` (the fixed inputs ``p`` and ``pa`` repeated into one
column per sample; the engine's former build) against
:func:`reatool.simulation.accumulate.accumulate` (the same tower of unrolled loops, the
fixed inputs handed to every call once; :meth:`ClosedLoop.function` today), and the run
memory estimate (:func:`reatool.simulation.memory.run_memory`) against the peak.

Each case runs ``run_study(..., engine="vm")`` (the loop's set-up, the Function's build,
its evaluation, the histories and the metrics: what ``reatool run --engine vm`` does) in
a fresh interpreter, once per variant; ``mapaccum`` replaces
:meth:`ClosedLoop.function` there by the same sample accumulated with ``mapaccum``.  The
peak is the growth of the kernel's peak resident size (``VmHWM``) over the run; the times
the run's wall-clock and CPU time (the CPU time is the steadier figure on a shared
machine).  Both variants' state histories are compared bit for bit.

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
from reatool.simulation import ClosedLoop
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


study, variant = sys.argv[1], sys.argv[2]
if variant == "mapaccum":
    ClosedLoop.function = mapaccum_function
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
    proc = subprocess.run([sys.executable, "-c", CHILD, str(study), variant],
                          capture_output=True, text=True, timeout=1200)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    py = ".".join(map(str, sys.version_info[:3]))
    say(f"# the vm engine's run: mapaccum against accumulate ({time.strftime('%Y-%m-%d')}, "
        f"python {py})")
    say()
    say("run_study(engine='vm'), passive, linear, wind; a fresh interpreter per run; peak: "
        "growth of VmHWM over the run")
    say(f"machine: {os.cpu_count()} cores, load average at the start "
        f"{os.getloadavg()[0]:.1f} (wall times rise with the load; CPU times much less)")
    say()
    say(f"{'case':25s} {'steps':>6s} | {'mapaccum':^24s} | {'accumulate':^24s} | "
        f"{'CPU':>5s} {'peak':>5s} | {'estimate':^16s} | same")
    say(f"{'':25s} {'':6s} | {'wall':>6s} {'CPU':>6s} {'peak':>10s} | "
        f"{'wall':>6s} {'CPU':>6s} {'peak':>10s} | {'ratio':>11s} | {'':7s} {'/peak':>8s} |")
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, model, duration, ts) in enumerate(CASES):
            study = Path(tmp) / f"case{k}.toml"
            study.write_text(STUDY.format(model=(ROOT / "models" / model).as_posix(),
                                          duration=duration, sample_time=ts),
                             encoding="utf-8")
            old, new = child(study, "mapaccum"), child(study, "accumulate")
            same = "yes" if old["digest"] == new["digest"] else "NO"
            cells = [f"{r['time']:5.2f}s {r['cpu']:5.2f}s {r['grown'] / 2**20:6.0f} MiB"
                     for r in (old, new)]
            say(f"{label:25s} {new['steps']:6d} | {cells[0]} | {cells[1]} | "
                f"{old['cpu'] / new['cpu']:4.1f}x {old['grown'] / new['grown']:4.1f}x | "
                f"{new['est'] / 2**20:3.0f} MiB {new['est'] / new['grown']:5.2f}x | {same}")
    say()
    say("estimate: run_memory(...).total for the accumulated run (the engine's); "
        "est/peak against its measured peak")
    out = ROOT / "benchmarks" / "results" / "vm_run.txt"
    out.write_text("\n".join(LINES) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
