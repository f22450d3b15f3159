"""``reatool check FILE [--json]``: validate a model or a study file and summarise it.

A study file (one with a ``model`` key) is loaded as every command loads it, and each of
its sections is checked as far as the command that runs it would before any run: the
sweep's paths and values (:func:`reatool.sweep.prepare_sweep`), the evaluation's suite,
baseline and criteria (:func:`reatool.evaluation.prepare_evaluation`), the optimisation
problem and its variables' paths (:func:`reatool.optimization.problem_from_study`), the
sensitivities' parameters and metrics, the storage sizing.  The first problem is one
line naming the file and the key (exit 2).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from reatool.analysis.sensitivity import metric_outputs
from reatool.control.estimator import OutputFeedback, SensorFeedback
from reatool.control.lqr import LQRController
from reatool.control.tmd import detuning_warnings
from reatool.dynamics import build_plant, linearize, mechanical, modal_analysis
from reatool.dynamics.paths import is_model_value
from reatool.dynamics.reduction import reduce_linear
from reatool.errors import ComputationError, InputError, nearest
from reatool.evaluation import prepare_evaluation
from reatool.model import load_model
from reatool.model.table import read_toml
from reatool.optimization import problem_from_study
from reatool.simulation.design import design
from reatool.study import Study, load_study
from reatool.study.sizing import load_sizing
from reatool.sweep import prepare_sweep, sweep_setup

__all__ = ["configure", "run", "undamped_frequencies_hz", "sparse_modes", "DENSE_LIMIT",
           "MODES_SHOWN", "check_study"]

DENSE_LIMIT = 200
"""Degrees of freedom up to which every mode is computed (dense eigenvalues of the state
matrix); a larger model gets its :data:`MODES_SHOWN` lowest (:func:`sparse_modes`)."""

MODES_SHOWN = 20
"""The modes reported for a model of more than :data:`DENSE_LIMIT` degrees of freedom."""


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool check``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("model", metavar="FILE", help="model or study file (TOML)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI)")


def undamped_frequencies_hz(plant) -> np.ndarray:
    """Natural frequencies [Hz] of the plant linearised at rest with every dashpot (story,
    base, damper, rotor and Rayleigh damping) removed, ascending.

    Parameters
    ----------
    plant : Plant
        The symbolic plant.
        The symbolic plant.

    Returns
    -------
    numpy.ndarray
        [Hz], one per oscillating mode.
    """
    return modal_analysis(linearize(plant, p=_undamped_p(plant))).frequencies_hz


def _undamped_p(plant) -> np.ndarray:
    p = np.array(plant.p0, float)
    for i, name in enumerate(plant.param_names):
        if name.endswith(".damping") or name.startswith("rayleigh."):
            p[i] = 0.0
    return p


def sparse_modes(plant, p=None, count: int = MODES_SHOWN) -> tuple[np.ndarray, np.ndarray]:
    r"""The ``count`` lowest modes of the plant linearised at rest, by sparse eigenvalues.

    The state matrix is the sparse Jacobian of the plant (build it in ground coordinates,
    where it is banded), its Bouc–Wen variables substituted as in
    :func:`reatool.dynamics.mechanical`; the eigenvalues nearest zero come from ARPACK in
    shift-invert mode: ``n`` operations per iteration instead of the :math:`n^{3}` of every mode.

    Parameters
    ----------
    plant : Plant
        The symbolic plant.
    p : array-like, optional
        Parameter values (default ``plant.p0``).
    count : int
        The modes wanted.

    Returns
    -------
    frequencies_hz, damping_ratios : numpy.ndarray
        :math:`|\lambda|/2\pi` and :math:`-\mathrm{Re}\,\lambda/|\lambda|` of the oscillatory modes,
        ascending in frequency.
    """
    p = plant.p0 if p is None else np.asarray(p, float)
    x = plant.x
    rate = plant.f(x, np.zeros(plant.n_u), np.zeros(plant.n_w), p)
    J = ca.Function("A", [x], [ca.jacobian(rate, x)])
    A = scipy.sparse.csc_matrix(J(np.zeros(plant.n_x)).sparse())
    nm = plant.n_mechanical
    n = nm // 2
    if nm < plant.n_x:  # ν = G z along every motion from rest (see mechanical)
        G = A[nm:, n:nm]
        A = (A[:nm, :nm] + scipy.sparse.hstack(
            [A[:nm, nm:] @ G, scipy.sparse.csc_matrix((nm, nm - n))])).tocsc()
    k = min(2 * count + 2, nm - 2)
    try:
        lam = scipy.sparse.linalg.eigs(A, k=k, sigma=0.0, return_eigenvectors=False)
    except (RuntimeError, scipy.sparse.linalg.ArpackError) as exc:
        raise ComputationError(f"the sparse eigenvalue solver failed ({exc})") from None
    scale = max(float(np.abs(lam).max()), 1.0)
    lam = lam[lam.imag > 1e-9 * scale]
    lam = lam[np.argsort(np.abs(lam))][:count]
    return np.abs(lam) / (2.0 * np.pi), -lam.real / np.abs(lam)


def _damping_line(model) -> str | None:
    if model.rayleigh is None:
        return None
    alpha, beta = model.rayleigh
    req = model.damping_request
    asked = ""
    if req is not None:
        asked = ("; damping ratio " + ", ".join(f"{z:g}" for z in req["ratio"])
                 + " at story mode" + ("s " if len(req["modes"]) > 1 else " ")
                 + ", ".join(str(m) for m in req["modes"]) + " (fixed base)")
    return (f"  story damping: Rayleigh C = alpha M + beta K, alpha = {alpha:.6g} 1/s, "
            f"beta = {beta:.6g} s{asked}")


def _check_sensitivity(study: Study) -> list[dict]:
    """The ``[sensitivity]`` tables' parameters and metrics, as far as known before a
    controller is designed (a controller's tunables are checked when it is)."""
    out = []
    model_paths = study.plant.parameter_paths()
    names = [c.name for c in study.controllers]
    for t in study.sensitivity.tables:
        for i, p in enumerate(t.wrt or ()):
            key = f"{t.key}.wrt" if len(t.wrt) == 1 else f"{t.key}.wrt[{i + 1}]"
            head = p.split(".")
            if head[0] == "controller":
                if len(head) < 3 or head[1] not in names:
                    raise InputError(f"unknown parameter {p!r}: no controller "
                                     f"{head[1] if len(head) > 1 else ''!r} (the study has "
                                     f"{', '.join(names)})", study.path, key)
            elif is_model_value(p, study.plant):
                raise InputError(f"{p} is a model value, not a parameter of the plant: it "
                                 "can be swept (reatool sweep), not differentiated",
                                 study.path, key)
            elif p not in model_paths:
                near = nearest(p, model_paths)
                hint = "" if near is None else f" (did you mean {near}?)"
                raise InputError(f"unknown parameter {p!r}{hint}; valid: "
                                 f"{', '.join(model_paths)}", study.path, key)
        for i, m in enumerate(t.metric or ()):
            key = f"{t.key}.metric" if len(t.metric) == 1 else f"{t.key}.metric[{i + 1}]"
            try:
                metric_outputs(m, study.plant)
            except InputError as exc:
                raise InputError(exc.reason, study.path, key) from None
        out.append({"key": t.key, "wrt": list(t.wrt or ()), "metric": list(t.metric or ())})
    return out


def check_study(path: str) -> dict:
    """Load a study and check every section it has as its command would.

    Parameters
    ----------
    path : str
        The study file.

    Returns
    -------
    dict
        ``{"kind": "study", "name", "model", "controllers", "excitations", "sections",
        "warnings"}``; ``sections`` has an entry per section present.

    Raises
    ------
    InputError
        The first problem, naming the file and the key.
    """
    data = read_toml(path)
    if data.get("sizing") is not None and "excitation" not in data:
        return _check_sizing_study(path)
    st = load_study(path)
    sections: dict = {}
    if st.sweep is not None:
        setup = prepare_sweep(st)
        sections["sweep"] = {"paths": setup.paths, "mode": st.sweep.mode,
                             "points": len(setup.points), "controllers": setup.controllers}
    ev = st.evaluation
    if any(v is not None for v in (ev.baseline, ev.tail, ev.suite, ev.criteria, ev.weight)):
        es = prepare_evaluation(st)
        sections["evaluation"] = {"suite": es.suite, "baseline": es.baseline,
                                  "records": len(es.records), "scales": list(es.scales),
                                  "criteria": es.criteria}
    if st.optimize is not None:
        pr = problem_from_study(st)
        run_vars = [v for v in pr.variables if not v.path.startswith("electrical.")]
        sweep_setup(st, [v.path for v in run_vars], [f"{v.key}.path" for v in run_vars])
        sections["optimize"] = {"controller": pr.controller,
                                "variables": [v.path for v in pr.variables],
                                "objective": pr.objective.quantity,
                                "constraints": [c.quantity for c in pr.constraints],
                                "cases": pr.cases.kind}
    if st.sensitivity is not None:
        sections["sensitivity"] = _check_sensitivity(st)
    if st.sizing is not None:
        sections["sizing"] = {"damper": st.sizing.damper, "kinds": list(st.sizing.kinds)}
    reductions = _check_reductions(st)
    if reductions:
        sections["reduction"] = reductions
    warnings = list(st.warnings) + _check_estimators(st)
    return {"kind": "study", "name": st.name, "model": st.model.name,
            "model_file": st.model.source, "states": st.plant.n_x,
            "controllers": [c.name for c in st.controllers],
            "excitations": len(st.excitations), "events": len(st.events),
            "sections": sections, "warnings": warnings}


def _check_estimators(st: Study) -> list[str]:
    """Design the loops on sensors whose design is a gain and an estimator (LQG, H2, a
    gain on an estimate, a proportional law on a reading), as a run would first: the
    refusals of a Kalman filter or observer (a sensor without noise, no process model, a
    mode the sensors do not see) come here, not at run time.  Returns their warnings."""
    out: list[str] = []
    for c in st.controllers:
        if not (isinstance(c, SensorFeedback) or (isinstance(c, OutputFeedback)
                                                  and isinstance(c.inner, LQRController))):
            continue
        try:
            design(st.plant, c, st.options, st.excitations, nonlinear=st.nonlinear)
        except InputError as exc:
            raise exc.located(st.path) from None
        out += [w for w in c.warnings if w not in out]
    return out


def _check_reductions(st: Study) -> dict:
    """The reduced model each controller with a ``reduction`` is designed on: its error
    (:meth:`reatool.dynamics.reduction.Reduction.summary`), by controller name."""
    out = {}
    lin = None
    for c in st.controllers:
        spec = getattr(c, "reduction", None)
        if spec is None:
            continue
        if lin is None:
            lin = mechanical(linearize(st.plant))
        try:
            out[c.name] = reduce_linear(lin, spec).summary()
        except InputError as exc:
            key = exc.key or "reduction"
            raise InputError(exc.reason, st.path, f"controller.{c.name}.{key}") from None
    return out


def _check_sizing_study(path: str) -> dict:
    """A sizing study (its excitations in ``[[sizing.case]]`` tables)."""
    spec, cases = load_sizing(path)
    st = cases[0].study
    return {"kind": "study", "name": st.name, "model": st.model.name,
            "model_file": st.model.source, "states": st.plant.n_x,
            "controllers": [c.name for c in st.controllers],
            "excitations": sum(len(c.study.excitations) for c in cases),
            "events": len(st.events),
            "sections": {"sizing": {"damper": spec.damper, "kinds": list(spec.kinds),
                                    "cases": [c.name for c in cases]}},
            "warnings": [w for c in cases for w in c.study.warnings]}


def _is_study(path: str) -> bool:
    try:
        data = read_toml(path)
    except InputError:
        return False  # load_model names the problem
    return "model" in data


def _print_study(rep: dict, path: str) -> None:
    print(f"{rep['name']}  ({path}): a study, valid")
    print(f"  model: {rep['model']} ({rep['model_file']}), {rep['states']} states")
    print(f"  controllers: {', '.join(rep['controllers'])}")
    print(f"  excitations: {rep['excitations']};  events: {rep['events']}")
    sec = rep["sections"]
    if "sweep" in sec:
        s = sec["sweep"]
        print(f"  sweep: {', '.join(s['paths'])} ({s['mode']}, {s['points']} points)")
    if "evaluation" in sec:
        e = sec["evaluation"]
        print(f"  evaluation: suite {e['suite'] or 'the study excitations'}, "
              f"{e['records']} records x {len(e['scales'])} scales, baseline {e['baseline']}")
    if "optimize" in sec:
        o = sec["optimize"]
        print(f"  optimize: {o['objective']} over {', '.join(o['variables'])} "
              f"({len(o['constraints'])} constraints, cases: {o['cases']})")
    for t in sec.get("sensitivity", []):
        print(f"  {t['key']}: {', '.join(t['metric']) or '(--metric)'} w.r.t. "
              f"{', '.join(t['wrt']) or '(--wrt)'}")
    if "sizing" in sec:
        z = sec["sizing"]
        print(f"  sizing: the store of {z['damper']} ({', '.join(z['kinds'])})")
    for name, r in sec.get("reduction", {}).items():
        bound = ("" if r["error_bound"] is None else
                 f", H-infinity error bound 2*sum(discarded HSVs) = {r['error_bound']:.4g} "
                 f"(largest HSV {r['hankel_singular_values'][0]:.4g})")
        print(f"  reduction ({name}): {r['method']} truncation, {r['order']} of "
              f"{r['full_states']} states{bound}")
        print("    kept modes [Hz]: " + ", ".join(
            f"{m['f_hz']:.4g} (full {m['full_f_hz']:.4g})" for m in r["kept_modes"])
            + f"; largest frequency mismatch {r['max_frequency_error']:.2g}")
        if r["note"]:
            print(f"    ({r['note']})")


def run(args: argparse.Namespace) -> int:
    """Validate a model and print masses, states, frequencies and damping ratios.

    A study file is validated section by section instead (:func:`check_study`) and
    summarised.

    Frequencies are |λ|/2π of the damped system linearised at rest (``frequencies_hz``,
    with ``damping_ratios`` −Re λ/|λ|) and of the same system with every dashpot removed
    (``undamped_frequencies_hz``).  A damper whose actuator's reflected inertia J·n²
    moves its frequency more than 5 % from its passive tuning is warned about (stderr,
    and ``warnings`` in the JSON).  A model of more than :data:`DENSE_LIMIT` degrees of
    freedom reports its :data:`MODES_SHOWN` lowest modes (``modes_note`` in the JSON).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the options of :func:`configure`).

    Returns
    -------
    int
        The exit status (0; bad input raises InputError, which the command line reports
        with status 2).
    """
    if _is_study(args.model):
        rep = check_study(args.model)
        for w in rep["warnings"]:
            print(f"reatool check: warning: {w}", file=sys.stderr)
        if args.json:
            print(json.dumps(rep))
        else:
            _print_study(rep, args.model)
        return 0
    model = load_model(args.model)
    n_dof = (len(model.levels) * (3 if model.plan else 1) if model.structure is None
             else model.structure.n) + len(model.dampers)
    if n_dof <= DENSE_LIMIT:
        plant = build_plant(model)
        modes = modal_analysis(linearize(plant))
        freqs, zetas = modes.frequencies_hz, modes.damping_ratios
        undamped = undamped_frequencies_hz(plant)
        modes_note = None
    else:  # the same plant in ground coordinates: banded, the same modes
        plant = build_plant(replace(model, coordinates="ground"))
        freqs, zetas = sparse_modes(plant)
        undamped = sparse_modes(plant, _undamped_p(plant))[0]
        modes_note = (f"the lowest {len(freqs)} modes of {n_dof} degrees of freedom (more "
                      f"than {DENSE_LIMIT}: sparse eigenvalues nearest zero)")
    warnings = list(model.warnings) + detuning_warnings(model)
    for w in warnings:
        print(f"reatool check: warning: {w}", file=sys.stderr)
    if args.json:
        out = {
            "name": model.name,
            "states": plant.state_names,
            "inputs": plant.input_names,
            "disturbances": plant.disturbance_names,
            "outputs": plant.output_names,
            "frequencies_hz": [float(v) for v in freqs],
            "damping_ratios": [float(v) for v in zetas],
            "undamped_frequencies_hz": [float(v) for v in undamped],
            "frequencies_note": "frequencies_hz: |lambda|/2pi of the damped system "
                                "linearised at rest; undamped_frequencies_hz: the same "
                                "system with every dashpot removed",
            "warnings": warnings,
        }
        if modes_note is not None:
            out["modes_note"] = modes_note
        if model.rayleigh is not None:
            out["rayleigh"] = {"alpha": model.rayleigh[0], "beta": model.rayleigh[1]}
            if model.damping_request is not None:
                out["rayleigh"]["requested"] = model.damping_request
        print(json.dumps(out))
        return 0
    U = model.units
    ms = U.scale("mass")
    print(f"{model.name}  ({args.model})")
    print(f"  coordinates: {model.coordinates};  units: {U.length}, {U.force}, {U.time}")
    print(f"  masses [{U.label('mass')}]:")
    for m in plant.topology.masses:
        el = m.element
        parent = (el.host if m.is_damper  # (a modal structure's damper: on its point)
                  else None if model.structure is not None  # a coordinate: no host
                  else "ground" if m.parent < 0 else plant.topology.masses[m.parent].name)
        extra = []
        if getattr(el, "hysteresis", None) is not None:
            extra.append("Bouc–Wen")
        act = getattr(el, "actuator", None)
        if act is not None:
            screw = (f"screw efficiency {act.screw_efficiency:g}"
                     + (f"/{act.backdrive:g} back-driven, a loss" if act.lossy else "")
                     + (" in the ratio (screw_model = 'ratio')" if act.screw_model == "ratio"
                        else ""))
            extra.append(f"actuator: J·n² = {act.inertia * act.ratio ** 2 / ms:.4g} "
                         f"{U.label('mass')}, "
                         f"B·n² = {act.damping * act.ratio ** 2 / U.scale('damping'):.4g} "
                         f"{U.label('damping')}, n = {act.ratio:.4g} rad/m, {screw}")
        note = f"  ({'; '.join(extra)})" if extra else ""
        on = "" if parent is None else f"   on {parent}"
        print(f"    {m.name:<10} {el.mass / ms:12.5g}{on}{note}")
    st = model.structure
    if st is not None:  # a structure from matrices or modal data
        print(f"  structure: {st.kind}, {st.n} coordinates" + (
            f" ({len(st.condensed)} massless degrees of freedom of {len(st.all_dofs)} "
            "condensed statically)" if st.condensed else "")
            + (f" at {len(st.points)} named points" if st.shapes is not None else ""))
    line = _damping_line(model)
    if line:
        print(line)
    print(f"  states ({plant.n_x}): {', '.join(plant.state_names)}")
    print(f"  inputs: {', '.join(plant.input_names)}")
    print(f"  disturbances: {', '.join(plant.disturbance_names)}")
    print(f"  outputs ({plant.n_y}): {', '.join(plant.output_names)}")
    print("  modes (linearised at rest; f = |λ|/2π of the damped system, zeta = −Re λ/|λ|; "
          "undamped: every dashpot removed):")
    if modes_note is not None:
        print(f"  ({modes_note})")
    print("     #   f [Hz]    zeta   undamped f [Hz]")
    for i, (fr, ze) in enumerate(zip(freqs, zetas, strict=True)):
        fu = f"{undamped[i]:10.4f}" if i < len(undamped) else " " * 6 + "–"
        print(f"    {i + 1:2d}  {fr:8.4f}  {ze:7.4f}  {fu}")
    return 0
