"""A run in which one model parameter changes by a factor at a given time.

The seed's Fig. 6.7 loss of stiffness: :func:`run_parameter_step` runs two segments and
carries the plant and controller states across the change; :func:`shifted` gives the
excitations seen from a later start.  ``python -m reatool.study.parameter_step STUDY
--parameter P --factor F --at T`` runs every controller of a study so (moved here from
``reatool.control.learning`` unchanged; to be replaced by study-file events).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from reatool.control.base import Controller, DesignContext
from reatool.errors import ComputationError, InputError
from reatool.simulate.closed_loop import ClosedLoop
from reatool.simulate.result import Result
from reatool.study.study import load_study

__all__ = ["shifted", "run_parameter_step", "ParameterStep", "main"]


class _Shifted:
    def __init__(self, ex, shift: float):
        self.ex, self.shift = ex, shift
        if hasattr(ex, "force"):
            self.force = lambda t, n: ex.force(np.asarray(t, float) + shift, n)
        else:
            self.at = lambda t: ex.at(np.asarray(t, float) + shift)


def shifted(excitations: Sequence, shift: float) -> list:
    """The excitations seen from ``t = shift`` on (``e'(t) = e(t + shift)``)."""
    return [_Shifted(ex, shift) for ex in excitations]


class _Resumed(Controller):
    """A designed controller resumed from a given internal state (no re-design)."""

    def __init__(self, inner: Controller, z0: np.ndarray):
        super().__init__(name=inner.name, force_limit=inner.force_limit)
        self.inner, self.z0 = inner, np.asarray(z0, float)
        self.kind, self.symbolic = inner.kind, inner.symbolic
        self.n_state, self.n_input = inner.n_state, inner.n_input

    def compute_design(self, ctx: DesignContext) -> None:
        """Keep the design made before the change (the intact building's)."""

    def initial_state(self) -> np.ndarray:
        return self.z0

    def law(self, x, w, z, t):
        return self.inner.law(x, w, z, t)


class ParameterStep:
    """A step change of one model parameter during a run.

    Parameters
    ----------
    parameter : str
        A plant parameter name (``plant.param_names``, e.g. ``"story.floor1.stiffness"``).
    factor : float
        New value = factor × nominal (0.75: a 25 % loss).
    at : float
        Time of the change [s], a whole multiple of the sample time.
    """

    def __init__(self, parameter: str, factor: float, at: float):
        self.parameter, self.factor, self.at = parameter, float(factor), float(at)


def run_parameter_step(plant, controller: Controller, excitations: Sequence, options,
                       step: ParameterStep, *, nonlinear: bool = True,
                       path: str = "auto"):
    """Run a closed loop in which a parameter steps at ``step.at``.

    The run is integrated in two segments: up to ``step.at`` with the nominal
    parameters, then with the changed one, starting from the first segment's final
    plant state, controller state (adaptive weights) and energy counters, under the
    excitation shifted in time.  Both segments integrate the plant's own equations
    with RK4 (``method = "rk4"``, the study's ``substeps``): the engine's exact step of
    a linear plant is built at the nominal parameters and would not see the change.
    Controllers are designed once, on the nominal (intact) plant — a fixed design does
    not know about the change; learning controllers keep adapting.  The actuator delay
    line is not carried over, so ``options.delay`` must be 0.

    Parameters
    ----------
    plant : Plant
    controller : Controller
    excitations : sequence
    options : RunOptions
    step : ParameterStep
    nonlinear : bool
    path : {"auto", "symbolic", "stepping"}

    Returns
    -------
    Result
        The joined run (time from 0 to ``options.duration``); ``info["parameter_step"]``
        describes the change.
    """
    if options.delay:
        raise InputError("a parameter step needs delay = 0", key="delay")
    if plant.hysteretic and not nonlinear:
        raise InputError("a parameter step needs the plant's own equations: the "
                         "linearised hysteretic plant is fixed at the nominal parameters",
                         key="nonlinear")
    # the engine's exact linear step is fixed at the nominal parameters; RK4 on the
    # plant's own equations sees p (for a plant without hysteresis they are linear)
    options = replace(options, method="rk4")
    nonlinear = True
    if step.parameter not in plant.param_names:
        raise InputError(f"unknown parameter {step.parameter!r}; known: "
                         f"{', '.join(plant.param_names)}", key="parameter_step.parameter")
    n_first = round(step.at / options.Ts)
    if not (0 < n_first < options.n_samples) or abs(n_first * options.Ts - step.at) > 1e-9:
        raise InputError(f"the step time {step.at} s must be a sample instant inside the run",
                         key="parameter_step.at")
    p1 = np.array(plant.p0, float)
    p2 = p1.copy()
    p2[plant.param_names.index(step.parameter)] *= step.factor
    opt1 = replace(options, duration=n_first * options.Ts)
    opt2 = replace(options, duration=options.duration - n_first * options.Ts)

    loop1 = ClosedLoop(plant, controller, excitations, opt1, nonlinear=nonlinear, p=p1)
    use = path if path != "auto" else ("symbolic" if controller.symbolic else "stepping")
    W1 = loop1.data(excitations)
    if use == "symbolic":
        A, O = loop1.symbolic_function(W1)(p1)
        O, final = np.array(O), np.array(A)[:, -1]
    else:
        O, final = loop1._stepping(W1)
    r1 = loop1._result(O, final, use)
    nx, nz = loop1.model_plant.n_x, controller.n_state
    resumed = _Resumed(controller, final[nx:nx + nz])
    ex2 = shifted(excitations, n_first * options.Ts)
    loop2 = ClosedLoop(plant, resumed, ex2, opt2, nonlinear=nonlinear, p=p2, x0=final[:nx])
    r2 = loop2.run(ex2, path=use)
    work2 = r2.work + r1.work[-1][None, :]
    res = Result(controller.name, np.concatenate([r1.t, r2.t + r1.t[-1] + options.dt]),
                 np.vstack([r1.x, r2.x]), np.vstack([r1.y, r2.y]), np.vstack([r1.u, r2.u]),
                 np.vstack([r1.work[:-1], work2]), r2.x_final, list(r1.state_names),
                 list(r1.output_names), list(r1.input_names), options.dt,
                 dict(r1.info, parameter_step={"parameter": step.parameter,
                                               "factor": step.factor, "at": step.at}))
    return res


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m reatool.study.parameter_step STUDY --parameter P --factor F --at T``.

    Runs every controller of a study with a step change of one model parameter (see
    :func:`run_parameter_step`) and prints, per controller, the peak and RMS of an
    output before and after the change, and after it for the intact building
    (``--output``, default the first floor's displacement), in the model's units;
    ``--json``: SI.
    """
    ap = argparse.ArgumentParser(prog="python -m reatool.study.parameter_step",
                                 description=main.__doc__.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("--parameter", required=True, help="e.g. story.floor1.stiffness")
    ap.add_argument("--factor", type=float, required=True, help="new/nominal, e.g. 0.75")
    ap.add_argument("--at", type=float, required=True, help="time of the change [s]")
    ap.add_argument("--output", default=None)
    ap.add_argument("--controllers", default=None, help="comma-separated names")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        st = load_study(args.study)
        pl = st.plant
        out = args.output or next(n for n in pl.output_names if n.endswith(".disp"))
        if out not in pl.output_names:
            raise InputError(f"unknown output {out!r}", key="--output")
        names = None if args.controllers is None else args.controllers.split(",")
        chosen = [c for c in st.controllers if names is None or c.name in names]
        step = ParameterStep(args.parameter, args.factor, args.at)
        scale = pl.output_scale[pl.output_index(out)]
        rows = []
        for c in chosen:
            res = run_parameter_step(pl, c, st.excitations, st.options, step,
                                     nonlinear=st.nonlinear)
            intact = run_parameter_step(pl, c, st.excitations, st.options,
                                        ParameterStep(step.parameter, 1.0, step.at),
                                        nonlinear=st.nonlinear)
            y, y0 = res.output(out), intact.output(out)
            after = res.t >= step.at
            rows.append({"controller": c.name, "output": out,
                         "peak_before": _peak(y[~after]), "rms_before": _rms(y[~after]),
                         "peak_after": _peak(y[after]), "rms_after": _rms(y[after]),
                         "peak_after_intact": _peak(y0[after]),
                         "rms_after_intact": _rms(y0[after])})
    except (InputError, ComputationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, InputError) else 1
    if args.json:
        print(json.dumps({"parameter_step": vars(step), "runs": rows}, indent=1))
        return 0
    unit = st.model.units.label(pl.output_kinds[pl.output_index(out)])
    print(f"{st.name}\n  {step.parameter} x {step.factor} at t = {step.at} s; {out} [{unit}]")
    keys = ("peak_before", "rms_before", "peak_after", "rms_after", "peak_after_intact",
            "rms_after_intact")
    print(f"  {'controller':14s}" + "".join(f"{k:>18s}" for k in keys))
    for r in rows:
        print(f"  {r['controller']:14s}" + "".join(f"{r[k] / scale:18.4g}" for k in keys))
    return 0


def _peak(v: np.ndarray) -> float:
    return float(np.abs(v).max())


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v ** 2)))


if __name__ == "__main__":
    raise SystemExit(main())
