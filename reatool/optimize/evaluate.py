"""Values and exact gradients of an optimisation's quantities at a design point.

A design point ``x`` (the variables in file units) is applied to the study's files as a
sweep applies its values (:func:`reatool.sweep.point_study`: loaded and validated), the
controller is designed at the point and its differentiable numbers read
(:meth:`Controller.tunables <reatool.control.base.Controller.tunables>`).  Each case's
whole closed-loop run is one CasADi Function of ``v = [p, θ]``
(:meth:`ClosedLoop.differentiable_function
<reatool.simulate.ClosedLoop.differentiable_function>`, built once from the starting
design: the plant's structure does not change with the values), and the quantities'
Jacobian with respect to ``v`` comes from one reverse (adjoint) sweep.  The chain rule to
``x`` is ``dv/dx``: a model variable moves its entry of ``p`` and, for a continuous LQR,
the redesigned gain through the Riccati derivative (``Tunables.model_dtheta``, as in
:mod:`reatool.analysis.sensitivity`); a controller variable moves ``θ``
(``Tunables.paths``); both scaled by the file-unit → SI factor of the path.  The
electrical quantities (``energy.drawn_electrical``, ``line_voltage.peak``) read a third
part of ``v``, the machines' ``Rs``, ``Kb`` and drives' ``on_state_drop`` (from the
study's machine tables), which the variables ``electrical.<damper>.machine.Kb`` … move;
they do not change the run (its actuator is the ideal torque source).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from reatool.analysis.sensitivity import refusal
from reatool.control.tunables import Tunables
from reatool.errors import ComputationError, InputError
from reatool.evaluation import EvaluationContext, prepare_evaluation
from reatool.optimize.problem import OptimizeProblem
from reatool.optimize.quantities import (
    ElectricalParameters,
    electrical_dampers,
    quantity_expressions,
    quantity_outputs,
)
from reatool.simulate import ClosedLoop, design_context
from reatool.study import study_from_dict
from reatool.sweep import point_study, sweep_setup

__all__ = ["Case", "PointValues", "DesignEvaluator", "MAPACCUM_BASE", "ELECTRICAL_FIELDS"]

MAPACCUM_BASE = 20
"""``mapaccum`` nesting base of the differentiated runs (as the sensitivities')."""

ELECTRICAL_FIELDS = ("machine.Rs", "machine.Kb", "drive.on_state_drop")
"""The machine and drive numbers a variable ``electrical.<damper>.<field>`` may set (SI,
as the electrical tables' bare numbers): they enter only the electrical quantities."""


@dataclass
class Case:
    """One run the quantities are computed over: a label, its excitations, options."""

    label: str
    excitations: list
    options: object


@dataclass
class PointValues:
    """The quantities at one design point (SI), per quantity then per case.

    Attributes
    ----------
    x : numpy.ndarray
        The point (file units).
    exact, smooth : numpy.ndarray, shape (n_quantities, n_cases)
    gradient : numpy.ndarray, shape (n_quantities, n_cases, n_x) or None
        ``d smooth / dx`` (file units of x); None for a values-only evaluation.
    """

    x: np.ndarray
    exact: np.ndarray
    smooth: np.ndarray
    gradient: np.ndarray | None


class DesignEvaluator:
    """The quantities of an ``[optimize]`` problem as functions of its variables.

    Parameters
    ----------
    study : Study
    problem : OptimizeProblem

    Attributes
    ----------
    quantities : list of str
        The objective's quantity, then each constraint's.
    cases : list of Case
    start : numpy.ndarray
        The starting point (file units): given, or the study's own values.
    factors : numpy.ndarray
        SI value per file-unit value of each variable.
    evaluations : int
        Value-and-gradient evaluations so far (each runs every case once forward and once
        backward).

    Raises
    ------
    InputError
        An unknown or non-differentiable path, a controller without derivatives, a case
        that cannot be built.

    Examples
    --------
    The REA study's energy drawn from the store and its gradient in the screw pitch [in]
    and the machine's emf constant [V*s/rad], against a central difference:

    >>> import numpy as np
    >>> from reatool.study import load_study
    >>> from reatool.optimize import problem_from_study
    >>> st = load_study("studies/optimize_rea_energy.toml")
    >>> ev = DesignEvaluator(st, problem_from_study(st))
    >>> ev.quantities
    ['energy.drawn_electrical', 'floor1.drift.peak', 'tmd.line_voltage.peak']
    >>> pv = ev.evaluate(ev.start)
    >>> pv.exact.shape, pv.gradient.shape    # (quantities, cases[, variables])
    ((3, 1), (3, 1, 2))
    >>> h = 1e-4 * ev.start[1]
    >>> up, down = ev.start + [0, h], ev.start - [0, h]
    >>> fd = (ev.evaluate(up, False).smooth - ev.evaluate(down, False).smooth) / (2 * h)
    >>> bool(np.allclose(pv.gradient[:, 0, 1], fd[:, 0], rtol=1e-6, atol=1e-9))
    True
    """

    def __init__(self, study, problem: OptimizeProblem):
        self.study, self.problem = study, problem
        self.file = problem.file
        vs = problem.variables
        self.paths = [v.path for v in vs]
        self.quantities = [problem.objective.quantity] + [c.quantity
                                                          for c in problem.constraints]
        self.windows = [problem.objective.start_time] + [c.start_time
                                                         for c in problem.constraints]
        self._electrical_setup(study, vs)
        run_vars = [v for v in vs if v.path not in self._e_paths]
        self.setup = sweep_setup(study, [v.path for v in run_vars],
                                 [f"{v.key}.path" for v in run_vars])
        c0 = study.controller(problem.controller)
        why = refusal(c0)
        if why is not None:
            raise InputError(f"controller {c0.name!r} cannot be optimised by gradient: {why}",
                             self.file, "optimize.controller")
        self.cases = self._cases()
        self.evaluations = 0
        # the file-unit -> SI factor of each path, at a point where every value is nonzero
        ref = np.array([v.start if v.start not in (None, 0.0) else
                        (v.lower if v.lower != 0 else v.upper) for v in vs])
        si_ref = self._si_values(*self._design(ref)[1:], x=ref)
        self.factors = si_ref / ref
        _, plant0, c_nom, tun_nom = self._design(None)
        si_nom = self._si_values(plant0, c_nom, tun_nom)
        start = []
        for v, s_nom, f in zip(vs, si_nom, self.factors, strict=True):
            s = v.start if v.start is not None else s_nom / f
            if v.start is None and not v.lower - 1e-12 * abs(v.lower) <= s \
                    <= v.upper + 1e-12 * abs(v.upper):
                raise InputError(f"the study's value {s:g} of {v.path} is outside [{v.lower:g}, "
                                 f"{v.upper:g}]; give start", self.file, f"{v.key}.start")
            start.append(min(max(s, v.lower), v.upper))
        self.start = np.array(start)
        self._build()

    # --- the machines' numbers -------------------------------------------------------------
    def _electrical_setup(self, study, vs) -> None:
        """The electrical part of ``v``: names ``(damper, field)``, values, variables."""
        plant = study.plant
        needed = []
        for q in self.quantities:
            for d in electrical_dampers(q, plant):
                if d not in needed:
                    needed.append(d)
        self._e_paths: dict[str, int] = {}
        tables = getattr(study.electrical, "tables", {}) or {}
        for v in vs:
            if not v.path.startswith("electrical."):
                continue
            parts = v.path.split(".", 2)
            if len(parts) < 3 or parts[2] not in ELECTRICAL_FIELDS:
                raise InputError(f"{v.path}: expected electrical.<damper>.<field> with field "
                                 f"one of {', '.join(ELECTRICAL_FIELDS)}", self.file,
                                 f"{v.key}.path")
            if parts[1] not in tables:
                raise InputError(f"{v.path}: damper {parts[1]!r} has no machine table "
                                 "([damper.actuator.machine] or [electrical.<damper>])",
                                 self.file, f"{v.key}.path")
            if not any(electrical_dampers(q, plant) for q in self.quantities):
                raise InputError(f"{v.path} moves only the electrical quantities "
                                 "(energy.drawn_electrical, line_voltage.peak), which the "
                                 "objective and constraints do not use", self.file,
                                 f"{v.key}.path")
            if parts[1] not in needed:
                needed.append(parts[1])
        missing = [d for d in needed if d not in tables]
        if missing:
            raise InputError(f"the electrical quantities need a machine table for "
                             f"{', '.join(missing)} ([damper.actuator.machine] in the model "
                             "or [electrical.<damper>] machine = {…} in the study)", self.file,
                             "optimize")
        models = study.electrical.models() if needed else {}
        self._e_names = [(d, f) for d in needed for f in ELECTRICAL_FIELDS]
        vals, self._poles = [], {}
        for d in needed:
            dr = models[d].drive
            vals += [dr.machine.Rs, dr.machine.Kb, dr.on_state_drop]
            self._poles[d] = int(dr.machine.poles)
        self._e0 = np.array(vals, float)
        for v in vs:
            if v.path.startswith("electrical."):
                _, d, f = v.path.split(".", 2)
                self._e_paths[v.path] = self._e_names.index((d, f))

    def _e_values(self, x: np.ndarray | None) -> np.ndarray:
        """The electrical part of ``v`` at a point (None: the study's)."""
        e = self._e0.copy()
        if x is not None:
            for path, val in zip(self.paths, x, strict=True):
                if path in self._e_paths:
                    e[self._e_paths[path]] = float(val)
        return e

    def electrical_parameters(self, e) -> dict[str, ElectricalParameters]:
        """``{damper: ElectricalParameters}`` from the electrical part ``e`` of ``v``."""
        out = {}
        for j, d in enumerate(dict.fromkeys(d for d, _ in self._e_names)):
            out[d] = ElectricalParameters(Rs=e[3 * j], Kb=e[3 * j + 1], poles=self._poles[d],
                                          on_state_drop=e[3 * j + 2])
        return out

    # --- cases ---------------------------------------------------------------------------
    def _cases(self) -> list[Case]:
        st, cs = self.study, self.problem.cases
        if cs.kind == "study":
            return [Case("study", list(st.excitations), st.options)]
        if cs.kind == "excitation":
            out = []
            for i, val in enumerate(cs.values):
                raw = copy.deepcopy(st.raw)
                raw["excitation"][0][cs.key] = val
                raw.pop("optimize", None)
                try:
                    s = study_from_dict(raw, st.path)
                except InputError as exc:
                    raise InputError(f"case {i + 1} ({cs.key} = {val!r}): {exc.reason}",
                                     self.file, f"optimize.cases.values[{i + 1}]") from None
                out.append(Case(f"{cs.key}={val}", list(s.excitations), s.options))
            return out
        if st.path is None:
            raise InputError("cases = \"suite\" needs a study file", None, "optimize.cases")
        setup = prepare_evaluation(Path(st.path))
        ctx = EvaluationContext(setup)
        names = setup.records
        chosen = names if cs.records is None else cs.records
        for r in chosen:
            if r not in names:
                raise InputError(f"no record {r!r} in the suite (it has {', '.join(names)})",
                                 self.file, "optimize.records")
        out = []
        for r in chosen:
            ex = ctx.excitations(r, cs.scale)
            out.append(Case(r, ex, ctx.options(ctx.duration(ex))))
        return out

    # --- one design point ------------------------------------------------------------------
    def _design(self, x: np.ndarray | None):
        """(study, plant, designed controller, tunables) at a point (None: the study)."""
        st = self.study if x is None else point_study(
            self.setup, {p: float(v) for p, v in zip(self.paths, x, strict=True)
                         if p not in self._e_paths})
        c = st.controller(self.problem.controller)
        case = self.cases[0]
        opts = dataclasses.replace(case.options, energy=False)
        try:
            ctx = design_context(st.plant, opts, case.excitations, nonlinear=st.nonlinear)
            c.design(ctx)
        except InputError as exc:
            raise exc.located(st.path) from None
        return st, st.plant, c, c.tunables(ctx)

    def _si_values(self, plant, c, tun: Tunables, x: np.ndarray | None = None) -> np.ndarray:
        model = plant.parameter_paths()
        e = self._e_values(x)
        out = []
        for v in self.problem.variables:
            if v.path in self._e_paths:
                out.append(float(e[self._e_paths[v.path]]))
            elif v.path in model:
                out.append(float(plant.p0[model[v.path]]))
            elif v.path in tun.paths:
                out.append(float(tun.paths[v.path][0]))
            else:
                known = sorted(tun.paths)
                raise InputError(
                    f"{v.path} is not a differentiable parameter of the runs of controller "
                    f"{c.name!r} (model parameters, or its own: "
                    f"{', '.join(known) if known else 'none'})", self.file, f"{v.key}.path")
        return np.array(out)

    def _directions(self, plant, tun: Tunables) -> np.ndarray:
        """``dv/dx`` (n_p + n_θ + n_e) × n_x, file units of x."""
        model = plant.parameter_paths()
        n_p, n_t = plant.n_p, tun.theta0.size
        S = np.zeros((n_p + n_t + self._e0.size, len(self.paths)))
        for k, path in enumerate(self.paths):
            f = self.factors[k]
            if path in self._e_paths:
                S[n_p + n_t + self._e_paths[path], k] = f
            elif path in model:
                i = model[path]
                S[i, k] = f
                if tun.model_dtheta is not None:
                    S[n_p:n_p + n_t, k] = f * tun.model_dtheta(i)
            else:
                S[n_p:n_p + n_t, k] = f * tun.paths[path][1]
        return S

    # --- the differentiated runs -------------------------------------------------------------
    def _build(self) -> None:
        """One value function (exact, smooth) and one Jacobian function per case."""
        st, plant, c, tun = self._design(self.start)
        self._plant_paths = list(plant.parameter_paths())
        self._n_theta = tun.theta0.size
        pr = self.problem
        outs = sorted({i for q in self.quantities for i in quantity_outputs(q, plant)})
        n_t = tun.theta0.size
        n_v = plant.n_p + n_t + self._e0.size
        V = ca.MX.sym("v", n_v)
        P, TH = V[:plant.n_p], V[plant.n_p:plant.n_p + n_t]
        elec = self.electrical_parameters(V[plant.n_p + n_t:])
        v0 = np.concatenate([plant.p0, tun.theta0, self._e_values(self.start)])
        self._values, self._jacobians = [], []
        for case in self.cases:
            opts = dataclasses.replace(case.options, energy=False)
            try:
                loop = ClosedLoop(plant, c, opts, nonlinear=st.nonlinear)
                W = loop.data(case.excitations)
                F = loop.differentiable_function(W, tun.law, tun.theta0.size, outputs=outs,
                                                 base=min(loop.N, MAPACCUM_BASE))
            except InputError as exc:
                raise exc.located(st.path) from None
            A, O = F(P, TH)
            firsts = [min(int(math.ceil(t0 / opts.dt - 1e-9)), loop.N * loop.n_sub - 1)
                      for t0 in self.windows]
            exact = [quantity_expressions(loop, q, A, O, P, outs, first=f, electrical=elec)[0]
                     for q, f in zip(self.quantities, firsts, strict=True)]
            e0 = np.array(ca.Function("e", [V], [ca.vertcat(*exact)])(v0)).ravel()
            if not np.all(np.isfinite(e0)):
                raise ComputationError(f"case {case.label}: the starting design's run is not "
                                       "finite (diverging?)")
            smooth = [quantity_expressions(loop, q, A, O, P, outs, first=f,
                                           smooth=pr.smooth, sharpness=pr.sharpness,
                                           reference=abs(r) or 1.0, electrical=elec)[1]
                      for q, f, r in zip(self.quantities, firsts, e0, strict=True)]
            E, S = ca.vertcat(*exact), ca.vertcat(*smooth)
            self._values.append(ca.Function("values", [V], [E, S]))
            self._jacobians.append(ca.Function("values_jacobian", [V], [E, S, ca.jacobian(S, V)]))

    def evaluate(self, x, gradient: bool = True) -> PointValues:
        """The quantities (and their smooth gradients) at ``x`` (file units).

        Raises
        ------
        InputError
            A value the model or study does not accept.
        ComputationError
            A diverging run, a point whose plant has another structure.
        """
        x = np.asarray(x, float)
        st, plant, c, tun = self._design(x)
        if list(plant.parameter_paths()) != self._plant_paths \
                or tun.theta0.size != self._n_theta:
            raise ComputationError("the plant or controller structure changed between design "
                                   "points")
        v = np.concatenate([plant.p0, tun.theta0, self._e_values(x)])
        nq, nc = len(self.quantities), len(self.cases)
        ex, sm = np.zeros((nq, nc)), np.zeros((nq, nc))
        G = np.zeros((nq, nc, x.size)) if gradient else None
        S = self._directions(plant, tun) if gradient else None
        for j in range(nc):
            if gradient:
                e, s, J = self._jacobians[j](v)
                G[:, j, :] = np.array(J) @ S
            else:
                e, s = self._values[j](v)
            ex[:, j] = np.array(e).ravel()
            sm[:, j] = np.array(s).ravel()
        self.evaluations += 1
        if not (np.all(np.isfinite(ex)) and np.all(np.isfinite(sm))):
            raise ComputationError(f"a run diverged at the design {self.describe(x)}")
        return PointValues(x, ex, sm, G)

    def describe(self, x) -> str:
        """``path = value, …`` (file units)."""
        return ", ".join(f"{p} = {float(v):.6g}" for p, v in zip(self.paths, x, strict=True))
