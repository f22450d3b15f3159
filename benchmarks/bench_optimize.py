"""Design by optimisation: IPOPT with exact AD gradients against scipy's SLSQP with
finite-difference gradients and against a grid sweep of the same budget of runs.

Case: Warburton's TMD problem (studies/optimize_warburton.toml: undamped 1 Hz primary,
mu = 0.02, the impulse form of white-noise ground acceleration, 60 s at dt = 0.01 s;
variables the damper's stiffness and damping, log-scaled), whose optimum is known in
closed form.  Every method works on the same normalised variables and the same
closed-loop runs (:class:`reatool.optimize.DesignEvaluator`: a value is one run, a
value-and-gradient one forward and one reverse sweep):

- ``reatool optimize`` (IPOPT, limited-memory Hessian, exact gradients);
- scipy SLSQP with its own finite-difference gradients (``jac=None``: n + 1 runs per
  gradient), the same tolerance on the objective;
- a grid in the normalised variables with as many points as the runs IPOPT needed
  (a gradient evaluation counted as one run, favouring the grid), its best point.

With ``--fixed8`` the 8-story FEMA P695 case (studies/optimize_fixed8_fema.toml, 4 records,
4 variables, 2 constraints) is added: IPOPT against the grid of the same budget (SLSQP's
finite differences would need 5 runs of the 4 records per gradient).

Run: ``python benchmarks/bench_optimize.py [--fixed8]`` (writes
benchmarks/results/optimize.txt).
"""

from __future__ import annotations

import argparse
import itertools
import math
import platform
import time
from datetime import date
from pathlib import Path

import casadi
import numpy as np
from scipy.optimize import minimize

from reatool.errors import ComputationError
from reatool.optimize import DesignEvaluator, aggregate, optimize, problem_from_study
from reatool.study import load_study

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results" / "optimize.txt"


def _warburton(x, mu=0.02, M=10000.0, K=394784.176):
    m = mu * M
    wd = math.sqrt(x[0] / m)
    f_w = math.sqrt(1 - mu / 2) / (1 + mu)
    z_w = math.sqrt(mu * (1 - mu / 4) / (4 * (1 + mu) * (1 - mu / 2)))
    return wd / math.sqrt(K / M) / f_w - 1, x[1] / (2 * m * wd) / z_w - 1


def _scaling(problem):
    lo = np.array([math.log(v.lower) if v.log else v.lower for v in problem.variables])
    hi = np.array([math.log(v.upper) if v.log else v.upper for v in problem.variables])
    log = np.array([v.log for v in problem.variables])

    def x_of(z):
        u = lo + np.asarray(z, float) * (hi - lo)
        u[log] = np.exp(u[log])
        return u

    def z_of(x):
        u = np.array(x, float)
        u[log] = np.log(u[log])
        return (u - lo) / (hi - lo)

    return x_of, z_of


def _feasible(problem, pv) -> bool:
    for i, con in enumerate(problem.constraints, start=1):
        vals = pv.smooth[i] if con.aggregate == "max" else [aggregate(pv.smooth[i], con)[0]]
        for v in vals:
            if con.upper is not None and v > con.upper or con.lower is not None and v < con.lower:
                return False
    return True


def _grid(ev, problem, budget: int):
    x_of, _ = _scaling(problem)
    n = len(problem.variables)
    per = max(2, int(math.floor(budget ** (1.0 / n) + 1e-9)))
    axis = np.linspace(0.0, 1.0, per)
    best, best_x, runs = math.inf, None, 0
    t0 = time.perf_counter()
    for z in itertools.product(axis, repeat=n):
        x = x_of(np.array(z))
        runs += 1
        try:
            pv = ev.evaluate(x, gradient=False)
        except ComputationError:   # a diverging corner of the grid counts as infeasible
            continue
        f = aggregate(pv.smooth[0], problem.objective)[0]
        if _feasible(problem, pv) and f < best:
            best, best_x = f, x
    return best, best_x, runs, per, time.perf_counter() - t0


def warburton(lines: list[str]) -> None:
    path = ROOT / "studies" / "optimize_warburton.toml"
    res = optimize(load_study(path), check=False)
    f_ip = res.objective(kind="smooth")
    lines += ["## Warburton (studies/optimize_warburton.toml: 2 variables, 6000 steps per run)",
              f"IPOPT + AD gradients   {res.iterations:4d} iterations  {res.evaluations:4d} "
              f"evaluations  {res.time:7.2f} s   J* = {f_ip:.9g}   tuning/damping errors "
              + "{:.1e} / {:.1e}".format(*map(abs, _warburton(res.optimum)))]
    st = load_study(path)
    problem = problem_from_study(st)
    ev = DesignEvaluator(st, problem)
    x_of, z_of = _scaling(problem)
    f0 = aggregate(ev.evaluate(ev.start, gradient=False).smooth[0], problem.objective)[0]
    ev.evaluations = 0
    t0 = time.perf_counter()

    def fun(z):
        pv = ev.evaluate(x_of(np.clip(z, 0, 1)), gradient=False)
        return aggregate(pv.smooth[0], problem.objective)[0] / f0

    sol = minimize(fun, z_of(ev.start), method="SLSQP", bounds=[(0, 1)] * 2,
                   options={"ftol": 1e-12, "maxiter": 200})
    t_sl = time.perf_counter() - t0
    x_sl = x_of(np.clip(sol.x, 0, 1))
    lines.append(f"SLSQP + FD gradients   {sol.nit:4d} iterations  {ev.evaluations:4d} runs"
                 f"         {t_sl:7.2f} s   J* = {sol.fun * f0:.9g}   tuning/damping errors "
                 + "{:.1e} / {:.1e}".format(*map(abs, _warburton(x_sl))))
    best, bx, runs, per, t_g = _grid(ev, problem, res.evaluations)
    lines.append(f"grid {per}x{per} (same budget)  {runs:4d} runs         {t_g:7.2f} s   "
                 f"best J = {best:.9g} ({(best / f_ip - 1) * 100:+.2f} %)   tuning/damping "
                 "errors {:.1e} / {:.1e}".format(*map(abs, _warburton(bx))))
    lines.append("")


def fixed8(lines: list[str]) -> None:
    path = ROOT / "studies" / "optimize_fixed8_fema.toml"
    res = optimize(load_study(path), check=False)
    f_ip = res.objective(kind="exact")
    lines += ["## 8-story + REA TMD over 4 FEMA P695 records "
              "(studies/optimize_fixed8_fema.toml: 4 variables, 2 constraints x 4 records)",
              f"IPOPT + AD gradients   {res.iterations:4d} iterations  {res.evaluations:4d} "
              f"evaluations  {res.time:7.1f} s (set-up {res.setup_time:.1f} s)   "
              f"J1* = {f_ip:.6g} (start {res.objective('start'):.6g}), {res.status}"]
    st = load_study(path)
    problem = problem_from_study(st)
    ev = DesignEvaluator(st, problem)
    best, bx, runs, per, t_g = _grid(ev, problem, res.evaluations)
    if bx is None:
        lines.append(f"grid {per}^4 (same budget)  {runs:4d} runs  {t_g:7.1f} s   no feasible "
                     "point")
    else:
        pv = ev.evaluate(bx, gradient=False)
        lines.append(f"grid {per}^4 (same budget)  {runs:4d} runs  {t_g:7.1f} s   best "
                     f"feasible J1 = {aggregate(pv.exact[0], problem.objective)[0]:.6g}")
    lines.append("")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fixed8", action="store_true", help="add the 8-story FEMA case")
    args = ap.parse_args()
    lines = [f"# reatool optimize benchmark ({date.today()}, python "
             f"{platform.python_version()}, casadi {casadi.__version__}; 2 cores shared "
             "with other jobs)", ""]
    warburton(lines)
    if args.fixed8:
        fixed8(lines)
    text = "\n".join(lines) + "\n"
    print(text, end="")
    OUT.write_text(text)


if __name__ == "__main__":
    main()
