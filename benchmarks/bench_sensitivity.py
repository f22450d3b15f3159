"""Cost of AD sensitivities against one run and against central differences.

Case: the dissertation's 8-story fixed-base building with a top TMD under wind (Ex. 4.3 study,
20 s, dt = 0.01 s, Ts = 0.1 s: 200 samples × 10 steps) under the Ex. 5.1-type LQR;
metric ``floor8.disp.rms``; 20 parameters: the 8 stories' stiffness and damping, the
TMD's mass, damping and stiffness, and the LQR's R (the LQR redesigned with the model).

Timed, all in this one process, median of repeated calls:

- one run: the run Function ``ClosedLoop.function`` as ``reatool run`` builds
  and calls it (every output, energy flows);
- the value and the 20-entry gradient in reverse (adjoint) mode — one evaluation of the
  CasADi Function [J, ∇J] through the mapaccum, as ``sensitivities`` builds it (only the
  outputs the metric reads, no energy flows, a flat mapaccum) — plus the projection on
  the 20 directions (the Riccati derivatives are computed once per design, before;
  ``sensitivities`` end to end, graph building included, is reported apart);
- forward mode with 1 and 20 directions (the choice of :data:`FORWARD_MAX`);
- central differences: 41 evaluations of the run Function (a lower bound: the ordinary
  pipeline would also rebuild and redesign at each point).

Uncompiled Functions (MX virtual machine, the default of ``reatool run`` and of
``reatool sensitivity``) are measured; ``--jit`` adds JIT-compiled ones (gcc -O2), each
against the run in the same form — slow to build: gcc needs minutes for the derivative
code of a 200-sample mapaccum.

Run: ``python benchmarks/bench_sensitivity.py`` (writes
benchmarks/results/sensitivity.txt).
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from reatool.analysis.sensitivity import (
    _base,
    _make_loop,
    metric_expression,
    metric_outputs,
    sensitivities,
)
from reatool.model.table import read_toml
from reatool.numerics import jit_options
from reatool.simulation import ClosedLoop
from reatool.study import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "ex4_3_fixed8_wind.toml"
METRIC = "floor8.disp.rms"


def _study():
    d = read_toml(STUDY)
    d.pop("reference", None)
    d["controller"] = [{"name": "LQ", "kind": "lqr", "Q": {"floor8.z": 2000.0,
                                                           "default": 1.0}, "R": 1e-4}]
    return study_from_dict(d, STUDY)


def _wrt(study) -> list[str]:
    paths = [f"story.{i}.{k}" for i in range(1, 9) for k in ("stiffness", "damping")]
    return paths + ["damper.tmd.mass", "damper.tmd.damping", "damper.tmd.stiffness",
                    "controller.LQ.R"]


def _median_time(f, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> int:
    lines = [f"# reatool sensitivity benchmark ({time.strftime('%Y-%m-%d')}, python "
             f"{platform.python_version()}, casadi {ca.__version__}; "
             "2 cores shared with other jobs)", ""]
    study = _study()
    wrt = _wrt(study)
    assert len(wrt) == 20
    c = study.controller("LQ")
    loop, ctx = _make_loop(study, c)
    tun = c.tunables(ctx)
    W = loop.data(study.excitations)
    pl = study.plant
    # the run as `reatool run` builds it (energy flows and every output)
    ordinary = ClosedLoop(pl, c, study.options, nonlinear=study.nonlinear)
    n_p, n_t = pl.n_p, tun.theta0.size
    idx = pl.parameter_paths()
    S = np.zeros((n_p + n_t, len(wrt)))
    for k, path in enumerate(wrt):
        if path in idx:
            S[idx[path], k] = 1.0
            S[n_p:, k] = tun.model_dtheta(idx[path])
        else:
            S[n_p:, k] = tun.paths[path][1]
    v0 = np.concatenate([loop.p, tun.theta0])
    lines.append(f"case: 8-story + TMD, LQR, wind, {study.options.duration:g} s, "
                 f"dt {study.options.dt:g} s, {loop.N} samples x {loop.n_sub} steps; "
                 f"metric {METRIC}; {len(wrt)} parameters")
    results = {}
    for compiled in ((False, True) if "--jit" in sys.argv else (False,)):
        label = "JIT (gcc -O2)" if compiled else "MX (uncompiled)"
        t0 = time.perf_counter()
        run = ordinary.function(W, compile=compiled)
        outs = metric_outputs(METRIC, pl)
        Fp = loop.differentiable_function(W, tun.law, n_t, outputs=outs, base=_base(loop.N))
        V = ca.MX.sym("v", n_p + n_t)
        A, O = Fp(V[:n_p], V[n_p:])
        A0, O0 = (np.array(m) for m in Fp(loop.p, tun.theta0))
        J, _, _ = metric_expression(loop, METRIC, A, O, V[:n_p], (A0, O0), outputs=outs)
        opts = jit_options(compiled)
        rev = ca.Function("rev", [V], [J, ca.gradient(J, V)], opts)
        fw1 = ca.Function("fw1", [V], [J, ca.jtimes(J, V, ca.DM(S[:, :1]))], opts)
        fw20 = ca.Function("fw20", [V], [J, ca.jtimes(J, V, ca.DM(S))], opts)
        val = ca.Function("val", [V], [J], opts)
        build = time.perf_counter() - t0
        rev(v0), fw1(v0), fw20(v0), val(v0), run(loop.p, [])  # warm up (JIT compiles here)
        rep = 5 if not compiled else 20
        t_run = _median_time(lambda run=run: run(loop.p, []), rep)
        t_val = _median_time(lambda val=val: val(v0), rep)

        def reverse(rev=rev):
            Jv, g = rev(v0)
            return S.T @ np.array(g).ravel()

        t_rev = _median_time(reverse, rep)
        t_fw1 = _median_time(lambda fw1=fw1: fw1(v0), rep)
        t_fw20 = _median_time(lambda fw20=fw20: fw20(v0), max(2, rep // 4))
        t_cd = 41 * t_run
        g_rev = reverse()
        g_fw = np.array(fw20(v0)[1]).ravel()
        agree = float(np.max(np.abs(g_rev - g_fw) / np.maximum(np.abs(g_rev), 1e-300)))
        results[compiled] = (t_run, t_rev)
        lines += ["", f"## {label}  (graphs built in {build:.2f} s incl. compilation)",
                  f"one run (ClosedLoop.function)    {1e3 * t_run:9.2f} ms",
                  f"value only (parametric + metric) {1e3 * t_val:9.2f} ms   "
                  f"({t_val / t_run:.2f}x run)",
                  f"value + gradient, reverse        {1e3 * t_rev:9.2f} ms   "
                  f"({t_rev / t_run:.2f}x run)   target <= 5x: "
                  f"{'met' if t_rev / t_run <= 5 else 'NOT MET'}",
                  f"  (reverse / value-only of the same reduced graph: {t_rev / t_val:.2f}x)",
                  f"forward, 1 direction             {1e3 * t_fw1:9.2f} ms   "
                  f"({t_fw1 / t_run:.2f}x run)",
                  f"forward, 20 directions           {1e3 * t_fw20:9.2f} ms   "
                  f"({t_fw20 / t_run:.2f}x run)",
                  f"central differences (41 runs)    {1e3 * t_cd:9.2f} ms   (41x run)",
                  f"reverse vs forward gradients agree to {agree:.1e} (relative)"]
    # end to end through the public API (graph building, design, Riccati derivatives)
    t0 = time.perf_counter()
    (r,) = sensitivities(study, wrt, [METRIC])
    t_api = time.perf_counter() - t0
    top = ", ".join(f"{p} {e:+.3g}" for p, _, _, e in r.ranked()[:5])
    lines += ["", f"sensitivities() end to end (build + design + run + gradient, MX): "
              f"{t_api:.2f} s; mode {r.mode}",
              f"largest elasticities: {top}"]
    text = "\n".join(lines) + "\n"
    out = ROOT / "benchmarks" / "results" / "sensitivity.txt"
    out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
