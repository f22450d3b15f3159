"""The ``[optimize]`` table of a study: variables, objective, constraints, cases.

::

    [optimize]
    controller = "passive"             # whose runs (default: the study's only controller)
    objective = "floor1.drift.rms"     # or { quantity = "J1", aggregate = "max" }
    smooth = "pnorm"                   # surrogate of peaks while optimising ("lse")
    sharpness = 16
    cases = { key = "frequency", values = ["5 rad/s", "6 rad/s"] }   # or "suite"
    max_iterations = 100
    tolerance = 1e-6                   # IPOPT's tol (scaled problem)
    check = { span = 0.02, points = 2 }   # the local sweep around the optimum

    [[optimize.variable]]
    path = "damper.tmd.stiffness"      # a sweep path (reatool.sweep.paths)
    lower = 100.0                      # file units, as in sweeps
    upper = 1000.0
    log = true                         # optimise log(value)
    start = 300.0                      # default: the study's value

    [[optimize.constraint]]
    quantity = "tmd.stroke.peak"
    upper = "0.5 m"                    # a quantity string, or a bare number in SI
    # lower = ...

**Cases** (what a quantity is computed over): without ``cases``, one run under the
study's excitations; ``cases = { key, values }``: one run per value of that key of the
study's (single) ``[[excitation]]`` table; ``cases = "suite"``: one run per record of the
study's ``suite`` (``suite = …``, scaled as ``reatool evaluate`` scales it), optionally
``records = [...]`` (a subset by name) and ``scale`` (one intensity factor).  A
quantity's ``aggregate`` over the cases is ``max`` (the default: every case; solved
exactly in epigraph form, one constraint per case), ``mean`` or ``percentile`` (with
``percentile = 84``).

Values of variables are what the files hold (bare numbers in the model file's units);
every bad entry is an :class:`~reatool.errors.InputError` naming the file and key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from reatool.analysis.smooth import DEFAULT_SHARPNESS, SMOOTH_KINDS
from reatool.errors import InputError, unknown_key
from reatool.optimize.quantities import check_quantity, si_unit
from reatool.sweep.paths import RUN_OPTIONS
from reatool.units import quantity_to

__all__ = ["Variable", "Objective", "Constraint", "Cases", "OptimizeProblem",
           "problem_from_study", "AGGREGATES"]

AGGREGATES = ("max", "mean", "percentile")

_TOP_KEYS = ("controller", "objective", "variable", "constraint", "smooth", "sharpness",
             "cases", "records", "scale", "max_iterations", "tolerance", "check")
_VAR_KEYS = ("path", "lower", "upper", "log", "start")
_QUANTITY_KEYS = ("quantity", "aggregate", "percentile", "from")
_CONSTRAINT_KEYS = _QUANTITY_KEYS + ("upper", "lower")


@dataclass
class Variable:
    """A design variable (file units, as the sweep's values).

    Attributes
    ----------
    path : str
    lower, upper : float
    log : bool
        Optimised in ``log(value)`` (then ``lower > 0``).
    start : float or None
        None: the study's own value.
    key : str
        Its key in the study file (error messages).
    """

    path: str
    lower: float
    upper: float
    log: bool = False
    start: float | None = None
    key: str = ""


@dataclass
class Objective:
    """A quantity (:mod:`reatool.optimize.quantities`) aggregated over the cases.

    Attributes
    ----------
    quantity : str
    aggregate : {"max", "mean", "percentile"}
    percentile : float
    start_time : float
        Samples before this time [s] are left out (steady-state windows).
    key : str
    """

    quantity: str
    aggregate: str = "max"
    percentile: float = 84.0
    start_time: float = 0.0
    key: str = "optimize.objective"


@dataclass
class Constraint(Objective):
    """A quantity with limits (SI; None: no limit on that side)."""

    upper: float | None = None
    lower: float | None = None


@dataclass
class Cases:
    """What the quantities are computed over (see the module docstring).

    Attributes
    ----------
    kind : {"study", "excitation", "suite"}
    key : str or None
        ``excitation``: the swept key of the excitation table.
    values : list
        ``excitation``: its values.
    records : list of str or None
        ``suite``: a subset of its records.
    scale : float
        ``suite``: the intensity factor.
    """

    kind: str = "study"
    key: str | None = None
    values: list = field(default_factory=list)
    records: list[str] | None = None
    scale: float = 1.0


@dataclass
class OptimizeProblem:
    """The parsed ``[optimize]`` table."""

    controller: str
    variables: list[Variable]
    objective: Objective
    constraints: list[Constraint]
    cases: Cases
    smooth: str = "pnorm"
    sharpness: float | None = None
    max_iterations: int = 100
    tolerance: float = 1e-6
    check_span: float = 0.02
    check_points: int = 2
    file: str | None = None

    @property
    def sharpness_used(self) -> float:
        """The smooth peak's sharpness (the default where not given)."""
        return DEFAULT_SHARPNESS[self.smooth] if self.sharpness is None else self.sharpness


def _err(reason: str, file, key: str) -> InputError:
    return InputError(reason, file, key)


def _number(v: Any, file, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(f"expected a finite number, got {v!r}", file, key)
    return float(v)


def _keys(table: dict, known: tuple, file, key: str) -> None:
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise _err(unknown_key(unknown[0], known, f"known: {', '.join(known)}"), file,
                   f"{key}.{unknown[0]}")


def _variable(t: Any, file, key: str) -> Variable:
    if not isinstance(t, dict):
        raise _err("expected a table with path, lower, upper", file, key)
    _keys(t, _VAR_KEYS, file, key)
    for k in ("path", "lower", "upper"):
        if k not in t:
            raise _err("missing required key", file, f"{key}.{k}")
    path = t["path"]
    if not isinstance(path, str) or not path:
        raise _err("expected a parameter path such as \"damper.tmd.stiffness\"", file,
                   f"{key}.path")
    if path in RUN_OPTIONS:
        raise _err(f"{path} is a whole number of steps, not differentiable; sweep it instead "
                   "(reatool sweep)", file, f"{key}.path")
    lo = _number(t["lower"], file, f"{key}.lower")
    hi = _number(t["upper"], file, f"{key}.upper")
    if not lo < hi:
        raise _err(f"the bounds are reversed or empty: lower = {lo:g} >= upper = {hi:g}",
                   file, f"{key}.upper")
    log = t.get("log", False)
    if not isinstance(log, bool):
        raise _err("expected true or false", file, f"{key}.log")
    if log and lo <= 0:
        raise _err(f"a log-scaled variable needs lower > 0, got {lo:g}", file, f"{key}.lower")
    start = None
    if "start" in t:
        start = _number(t["start"], file, f"{key}.start")
        if not lo <= start <= hi:
            raise _err(f"start {start:g} is outside [{lo:g}, {hi:g}]", file, f"{key}.start")
    return Variable(path, lo, hi, log, start, key)


def _quantity(t: Any, file, key: str, cls, known: tuple):
    if isinstance(t, str):
        t = {"quantity": t}
    if not isinstance(t, dict):
        raise _err("expected a quantity name or a table with quantity = …", file, key)
    _keys(t, known, file, key)
    if "quantity" not in t:
        raise _err("missing required key", file, f"{key}.quantity")
    q = t["quantity"]
    if not isinstance(q, str):
        raise _err("expected a quantity name such as \"floor1.drift.rms\"", file,
                   f"{key}.quantity")
    agg = t.get("aggregate", "max")
    if agg not in AGGREGATES:
        raise _err(f"unknown aggregate {agg!r} (known: {', '.join(AGGREGATES)})", file,
                   f"{key}.aggregate")
    pct = _number(t.get("percentile", 84.0), file, f"{key}.percentile")
    if not 0 <= pct <= 100:
        raise _err(f"expected a percentile in [0, 100], got {pct:g}", file, f"{key}.percentile")
    t0 = t.get("from", 0.0)
    if isinstance(t0, str):
        t0 = quantity_to(t0, "s", what="time", file=file, key=f"{key}.from")
    t0 = _number(t0, file, f"{key}.from")
    return cls(q, agg, pct, t0, key), t


def _limit(v: Any, quantity: str, plant, file, key: str) -> float:
    if isinstance(v, str):
        unit = si_unit(quantity, plant)
        return quantity_to(v, unit or "dimensionless", what=quantity, file=file, key=key)
    return _number(v, file, key)


def _cases(raw: dict, study, file) -> Cases:
    c = raw.get("cases")
    records = raw.get("records")
    scale = raw.get("scale", 1.0)
    if c is None:
        if records is not None:
            raise _err("records need cases = \"suite\"", file, "optimize.records")
        return Cases()
    if c == "suite":
        if records is not None and (not isinstance(records, list) or not records
                                    or not all(isinstance(r, str) for r in records)):
            raise _err("expected a non-empty list of record names", file, "optimize.records")
        sc = _number(scale, file, "optimize.scale")
        if not sc > 0:
            raise _err(f"must be positive, got {sc:g}", file, "optimize.scale")
        return Cases("suite", records=records, scale=sc)
    if not isinstance(c, dict):
        raise _err("expected \"suite\" or a table { key = …, values = [...] }", file,
                   "optimize.cases")
    _keys(c, ("key", "values"), file, "optimize.cases")
    exc = study.raw.get("excitation")
    if not isinstance(exc, list) or len(exc) != 1:
        raise _err("cases = { key, values } varies the study's one [[excitation]] table; the "
                   "study has " + str(len(exc) if isinstance(exc, list) else 0), file,
                   "optimize.cases")
    k, vals = c.get("key"), c.get("values")
    if not isinstance(k, str) or k == "kind":
        raise _err("expected the name of a key of the [[excitation]] table", file,
                   "optimize.cases.key")
    if not isinstance(vals, list) or not vals:
        raise _err("expected a non-empty list of values", file, "optimize.cases.values")
    return Cases("excitation", key=k, values=list(vals))


def problem_from_study(study) -> OptimizeProblem:
    """Read and check a study's ``[optimize]`` table.

    Parameters
    ----------
    study : Study

    Raises
    ------
    InputError
        No table, an unknown key, reversed bounds, a start outside its bounds, an unknown
        or non-differentiable quantity, a bad aggregate, limit or case list, an unknown
        controller.  (Unknown parameter paths are found when the problem is set up.)

    Examples
    --------
    >>> from reatool.study import load_study
    >>> pr = problem_from_study(load_study("studies/optimize_rea_energy.toml"))
    >>> pr.objective.quantity, [v.path for v in pr.variables]
    ('energy.drawn_electrical', ['damper.tmd.actuator.screw_pitch', 'electrical.tmd.machine.Kb'])
    >>> [(c.quantity, round(c.upper, 3)) for c in pr.constraints]   # limits in SI
    [('floor1.drift.peak', 0.023), ('tmd.line_voltage.peak', 700.0)]
    """
    file = None if study.path is None else str(study.path)
    raw = study.raw.get("optimize")
    if not isinstance(raw, dict):
        raise _err("the study has no [optimize] table", file, "optimize")
    _keys(raw, _TOP_KEYS, file, "optimize")
    names = [c.name for c in study.controllers]
    name = raw.get("controller")
    if name is None:
        if len(names) != 1:
            raise _err(f"name the controller whose runs are optimised (the study has "
                       f"{', '.join(names)})", file, "optimize.controller")
        name = names[0]
    if name not in names:
        raise _err(f"no controller {name!r} (the study has {', '.join(names)})", file,
                   "optimize.controller")
    tabs = raw.get("variable")
    if not isinstance(tabs, list) or not tabs:
        raise _err("give at least one [[optimize.variable]] table", file, "optimize.variable")
    variables = [_variable(t, file, f"optimize.variable[{i + 1}]") for i, t in enumerate(tabs)]
    seen = set()
    for v in variables:
        if v.path in seen:
            raise _err(f"variable {v.path!r} given twice", file, f"{v.key}.path")
        seen.add(v.path)
    if "objective" not in raw:
        raise _err("missing required key", file, "optimize.objective")
    objective, _ = _quantity(raw["objective"], file, "optimize.objective", Objective,
                             _QUANTITY_KEYS)
    check_quantity(objective.quantity, study.plant, file, f"{objective.key}")
    constraints = []
    ctabs = raw.get("constraint", [])
    if not isinstance(ctabs, list):
        raise _err("expected [[optimize.constraint]] tables", file, "optimize.constraint")
    for i, t in enumerate(ctabs):
        key = f"optimize.constraint[{i + 1}]"
        con, t = _quantity(t, file, key, Constraint, _CONSTRAINT_KEYS)
        check_quantity(con.quantity, study.plant, file, key)
        for side in ("upper", "lower"):
            if side in t:
                setattr(con, side, _limit(t[side], con.quantity, study.plant, file,
                                          f"{key}.{side}"))
        if con.upper is None and con.lower is None:
            raise _err("give upper or lower (or both)", file, key)
        if con.upper is not None and con.lower is not None and not con.lower < con.upper:
            raise _err(f"the limits are reversed: lower = {con.lower:g} >= upper = "
                       f"{con.upper:g}", file, f"{key}.upper")
        constraints.append(con)
    smooth = raw.get("smooth", "pnorm")
    if smooth not in SMOOTH_KINDS:
        raise _err(f"unknown smooth peak {smooth!r} (known: {', '.join(SMOOTH_KINDS)})", file,
                   "optimize.smooth")
    sharp = raw.get("sharpness")
    if sharp is not None:
        sharp = _number(sharp, file, "optimize.sharpness")
        if not sharp > 0:
            raise _err(f"must be positive, got {sharp:g}", file, "optimize.sharpness")
    iters = raw.get("max_iterations", 100)
    if isinstance(iters, bool) or not isinstance(iters, int) or iters < 1:
        raise _err(f"expected a positive whole number, got {iters!r}", file,
                   "optimize.max_iterations")
    tol = _number(raw.get("tolerance", 1e-6), file, "optimize.tolerance")
    if not tol > 0:
        raise _err(f"must be positive, got {tol:g}", file, "optimize.tolerance")
    check = raw.get("check", {})
    if not isinstance(check, dict):
        raise _err("expected a table { span = 0.02, points = 2 }", file, "optimize.check")
    _keys(check, ("span", "points"), file, "optimize.check")
    span = _number(check.get("span", 0.02), file, "optimize.check.span")
    pts = check.get("points", 2)
    if isinstance(pts, bool) or not isinstance(pts, int) or pts < 0:
        raise _err(f"expected a whole number >= 0, got {pts!r}", file, "optimize.check.points")
    if not 0 < span < 1:
        raise _err(f"expected a relative span in (0, 1), got {span:g}", file,
                   "optimize.check.span")
    return OptimizeProblem(controller=name, variables=variables, objective=objective,
                           constraints=constraints, cases=_cases(raw, study, file),
                           smooth=smooth, sharpness=sharp, max_iterations=iters,
                           tolerance=tol, check_span=span, check_points=pts, file=file)
