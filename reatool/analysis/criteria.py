"""Evaluation criteria of structural control: the benchmark set J1–J17, regeneration
(R1–R7), the electrical account (E1–E4) and the wind set (W1–W12), from a run's time
histories and its baseline's.

Two steps: :func:`run_responses` reduces one run to the numbers the criteria need
(peaks, RMS, energies, counts — JSON-safe, SI, so that a stored evaluation can be
re-normalised), and :func:`criteria` divides a run's by its baseline's (the
uncontrolled or passive run on the same record and intensity).  :data:`ALL_CRITERIA`
describes each criterion in a line; the definitions, their normalisations and the
baselines are in the documentation's theory chapter, "Evaluation criteria"
(``docs/theory/criteria.rst``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from reatool.analysis.energy import result_energy_totals
from reatool.errors import InputError
from reatool.units import G0

__all__ = ["CRITERIA", "REGENERATION", "STORAGE", "STORAGE_KINDS", "ELECTRICAL", "WIND",
           "OMITTED", "ALL_CRITERIA", "run_responses",
           "criteria", "criterion_names", "check_criteria", "measured_count",
           "describe_criteria", "plan_histories"]

CRITERIA: dict[str, str] = {
    "J1": "peak drift ratio max|d_i/h_i| / baseline",
    "J2": "peak absolute floor acceleration max|a_i| / baseline",
    "J3": "peak base shear max|V_b| / baseline",
    "J4": "normed drift ratio max_i ||d_i/h_i|| / baseline",
    "J5": "normed floor acceleration max_i ||a_i|| / baseline",
    "J6": "normed base shear ||V_b|| / baseline",
    "J7": "peak ductility max|d_i|/Dy_i of the Bouc-Wen stories / baseline",
    "J8": "hysteretic work of the stories / the baseline's input energy",
    "J10": "normed ductility max_i ||d_i||/Dy_i / baseline",
    "J11": "peak actuator force max|f_l| / W",
    "J12": "peak stroke max|s_l| / the baseline's peak floor displacement",
    "J13": "peak actuator power max_t sum_l max(p_l, 0) / (baseline peak floor velocity * W)",
    "J14": "mean actuator power (1/t_f) int sum_l max(p_l, 0) dt / (baseline peak floor "
           "velocity * W)",
    "J15": "number of actuated dampers",
    "J16": "number of measured quantities the control law reads",
    "J17": "number of controller states",
}
"""The benchmark criteria (Ohtori et al. 2004, as numbered in reatool) → description."""

REGENERATION: dict[str, str] = {
    "R1": "energy recovered / energy drawn without regeneration",
    "R2": "net energy drawn over the run [J]",
    "R3": "energy capacity of an ideal store, max E - min E of the net energy [J]",
}
"""Criteria of regenerative actuators."""

STORAGE: dict[str, str] = {
    "R4": "charge capacity of the smallest battery that keeps the SoC in the window [C]",
    "R5": "usable energy of that battery within the SoC window [J]",
    "R6": "capacitance of the smallest supercapacitor that keeps the SoC in the window [F]",
    "R7": "usable energy of that supercapacitor within the SoC window [J]",
}
"""Store sizes of a study with a ``[sizing]`` table, per store kind."""
STORAGE_KINDS: dict[str, tuple[str, str]] = {"battery": ("R4", "R5"),
                                             "supercapacitor": ("R6", "R7")}
"""Store kind → (size criterion, usable-energy criterion)."""

ELECTRICAL: dict[str, str] = {
    "E1": "energy drawn from the stores [J]",
    "E2": "energy returned to the stores [J]",
    "E3": "electrical losses: copper + converter + store series resistance [J]",
    "E4": "energy the link needed or returned beyond the stores' limits (unmet) [J]",
}
"""The electrical account of a coupled run (fidelity averaged)."""

WIND: dict[str, str] = {
    "W1": "max over floors of RMS acceleration / baseline",
    "W2": "mean over floors of RMS acceleration / baseline",
    "W3": "max over floors of RMS displacement / baseline",
    "W4": "mean over floors of RMS displacement / baseline",
    "W5": "max RMS stroke / baseline RMS top-floor displacement",
    "W6": "max RMS actuator power [W]",
    "W7": "max over floors of peak acceleration / baseline",
    "W8": "mean over floors of peak acceleration / baseline",
    "W9": "max over floors of peak displacement / baseline",
    "W10": "mean over floors of peak displacement / baseline",
    "W11": "max peak stroke / baseline peak top-floor displacement",
    "W12": "max peak actuator power [W]",
}
"""The wind set (Yang et al. 2004), for wind excitations."""

OMITTED: dict[str, str] = {
    "J9": "Ohtori et al.'s ratio of plastic connections: the shear-building model has "
          "story springs, not connections, and smooth Bouc-Wen yielding (nothing to count)",
}
"""Benchmark criteria not computed, and why."""

ALL_CRITERIA: dict[str, str] = {**CRITERIA, **REGENERATION, **STORAGE, **ELECTRICAL, **WIND}


def criterion_names(*, wind: bool = False, electrical: bool = False,
                    storage: Sequence[str] = ()) -> list[str]:
    """The criteria computed for a run: the wind set only for wind excitations, the
    electrical account (E1–E4) only for coupled runs, the store sizes (R4–R7) only for
    the store kinds given (a ``[sizing]`` table's ``kinds``).

    Parameters
    ----------
    wind : bool
        Add the wind set W1–W12.
    electrical : bool
        Add the electrical account E1–E4.
    storage : sequence of str
        The store kinds whose sizes R4–R7 to add (``"battery"``, ``"supercapacitor"``).

    Returns
    -------
    list of str
    """
    sizes = [j for k in STORAGE_KINDS if k in storage for j in STORAGE_KINDS[k]]
    return (list(CRITERIA) + list(REGENERATION) + sizes
            + (list(ELECTRICAL) if electrical else []) + (list(WIND) if wind else []))


def check_criteria(names: Sequence[str], file=None, key: str = "criteria") -> list[str]:
    """Validate a list of criterion names (``["J1", "J3"]``).

    Parameters
    ----------
    names : sequence of str
        The criteria asked for.
    file : str or Path, optional
        Where they were given, for messages.
    key : str
        The key or option that gave them.

    Returns
    -------
    list of str
        The names, checked, in the order given.

    Raises
    ------
    InputError
        An unknown or omitted criterion, naming ``file`` and ``key``.
    """
    out = []
    for i, n in enumerate(names):
        if n in OMITTED:
            raise InputError(f"criterion {n!r} is not computed: {OMITTED[n]}", file,
                             f"{key}[{i + 1}]")
        if n not in ALL_CRITERIA:
            raise InputError(f"unknown criterion {n!r} (known: {', '.join(ALL_CRITERIA)})",
                             file, f"{key}[{i + 1}]")
        out.append(n)
    return out


def describe_criteria(names: Sequence[str], uses_heights: bool = True) -> dict[str, str]:
    """``{J: description}``; without story heights J1 and J4 say they use drifts.

    Parameters
    ----------
    names : sequence of str
        Criterion names.
    uses_heights : bool
        Whether every story has a height (J1 and J4 are drift ratios).

    Returns
    -------
    dict
    """
    out = {n: ALL_CRITERIA[n] for n in names}
    if not uses_heights:
        for n, what in (("J1", "peak drift max|d_i| / baseline (no story heights: drifts, "
                               "not drift ratios)"),
                        ("J4", "normed drift max_i ||d_i|| / baseline (no story heights: "
                               "drifts, not drift ratios)")):
            if n in out:
                out[n] = what
    return out


def measured_count(controller, plant) -> int:
    """How many measured quantities a control law reads (criterion J16).

    For a controller that reads sensors (an estimator, or a proportional law on one
    reading), its sensors; for another symbolic law, the entries of the measured state
    and of the disturbance vector on which the command or the controller's next state
    depends structurally (CasADi's Jacobian sparsity); for a law that solves a problem
    on line, the full measured state (plus the disturbance for a preview); 0 for a
    passive controller.

    Parameters
    ----------
    controller : Controller
        A designed controller.
    plant : Plant
        Its plant.

    Returns
    -------
    int
    """
    if getattr(controller, "kind", "passive") == "passive":
        return 0
    if callable(getattr(controller, "reading_law", None)):
        return len(controller.sensors)
    nx, nw = plant.n_measured, plant.n_w
    if not getattr(controller, "symbolic", True):
        return nx + (nw if getattr(controller, "preview", False) else 0)
    x, w = ca.SX.sym("x", nx), ca.SX.sym("w", nw)
    z, t = ca.SX.sym("z", controller.n_state), ca.SX.sym("t")
    u, zn = controller.law(x, w, z, t)
    out = ca.vertcat(ca.vec(ca.SX(u)), ca.vec(ca.SX(zn)))
    if out.numel() == 0:
        return 0
    J = ca.jacobian(out, ca.vertcat(x, w)).sparsity()
    return int(len(set(J.get_col())))


def plan_histories(result, model) -> dict:
    """The time histories the criteria reduce, as columns per story or level.

    ``drifts[i]``: story i's drifts — the story drift of a planar model; of a plan
    model every element's drift along its line and the x and y drifts at the plate's
    four corners (so the peak over them is the largest edge drift of the story).
    ``acc``, ``disp``, ``vel`` per level: planar ``<level>.acc`` …; plan the x and y
    components at the plan origin (``acc_x``, ``acc_y`` …).  ``base_shear``: ``base.shear``,
    or ``base.shear_x`` and ``base.shear_y``.  ``ductility``: drift / Dy of every Bouc–Wen
    story (planar) or element (plan).

    Parameters
    ----------
    result : Result
        A run.
    model : Model
        The run's model (planar or plan; heights, Bouc–Wen stories).
    """
    names = _plan_names(model)
    out = result.output
    return {"drifts": [[out(n) for n in cols] for cols in names["drifts"]],
            "acc": [[out(n) for n in cols] for cols in names["acc"]],
            "disp": [[out(n) for n in cols] for cols in names["disp"]],
            "vel": [[out(n) for n in cols] for cols in names["vel"]],
            "base_shear": [out(n) for n in names["base_shear"]],
            "ductility": [out(n) / dy for n, dy in names["ductility"]]}


def _plan_names(model) -> dict:
    """The outputs of :func:`plan_histories`, by name, in its structure (``ductility``:
    ``(drift output, yield displacement)`` pairs)."""
    stories, levels = list(model.stories), list(model.levels)
    if not model.plan:
        return {"drifts": [[f"{s.name}.drift"] for s in stories],
                "acc": [[f"{lv.name}.acc"] for lv in levels],
                "disp": [[f"{lv.name}.disp"] for lv in levels],
                "vel": [[f"{lv.name}.vel"] for lv in levels],
                "base_shear": ["base.shear"],
                "ductility": [(f"{s.name}.drift", s.hysteresis.yield_displacement)
                              for s in stories if s.hysteresis is not None]}
    corners = ("sw", "se", "ne", "nw")
    return {
        "drifts": [[f"{s.name}.{e.name}.drift" for e in s.elements]
                   + [f"{s.name}.corner_{c}.drift_{d}" for c in corners
                      for d in ("x", "y")] for s in stories],
        "acc": [[f"{lv.name}.acc_x", f"{lv.name}.acc_y"] for lv in levels],
        "disp": [[f"{lv.name}.disp_x", f"{lv.name}.disp_y"] for lv in levels],
        "vel": [[f"{lv.name}.vel_x", f"{lv.name}.vel_y"] for lv in levels],
        "base_shear": ["base.shear_x", "base.shear_y"],
        "ductility": [(f"{s.name}.{e.name}.drift", e.hysteresis.yield_displacement)
                      for s in stories for e in s.elements if e.hysteresis is not None]}


def _stats_by_name(result, names: list[str]) -> dict[str, tuple[float, float]]:
    """``{output: (peak, rms)}`` over the run's steps (:meth:`Result.output_stats`: one
    pass over the records where the engine deferred the outputs)."""
    wanted = list(dict.fromkeys(names))
    peak, rms = result.output_stats(wanted)
    return {n: (float(a), float(b)) for n, a, b in zip(wanted, peak, rms, strict=True)}


def run_responses(result, plant, controller=None, p=None, *,
                  n_measured: int | None = None) -> dict:
    """The numbers of one run that the criteria need (SI, JSON-safe).

    Parameters
    ----------
    result : Result
    plant : Plant
        The plant of the run (names, masses, heights, yield displacements).
    controller : Controller, optional
        The run's designed controller (J15–J17); None counts as passive.
    p : array-like, optional
        Parameter values of the run (default ``plant.p0``).
    n_measured : int, optional
        :func:`measured_count` of ``controller`` when the caller has it (it depends on
        the controller only: an evaluation counts once per designed controller, not per
        run); None counts here.

    Returns
    -------
    dict
        Peaks, RMS values, energies and counts (SI), the input of :func:`criteria`.

    Examples
    --------
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> quake = rt.load_record("elcentro").truncated(10.0)
    >>> res = rt.simulate(plant, rt.passive(plant), quake, duration="10 s", dt="0.01 s")
    >>> r = rt.run_responses(res, plant)
    >>> sorted(r)[:4]
    ['acc_peak', 'acc_profile', 'acc_rms', 'acc_rms_floors']
    """
    model = plant.model
    stories = list(model.stories)
    levels = list(model.levels)
    heights = [s.height for s in stories]
    uses_heights = all(h is not None for h in heights)
    names = _plan_names(model)
    dampers = list(model.dampers)
    force_names = [f"{dm.name}.force" for dm in dampers]
    stroke_names = [f"{dm.name}.stroke" for dm in dampers]
    power_names = [f"{dm.name}.power" for dm in dampers]
    st_ = _stats_by_name(result, [n for cols in names["drifts"] for n in cols]
                         + [n for k in ("acc", "disp", "vel") for cols in names[k]
                            for n in cols] + names["base_shear"] + force_names + stroke_names
                         + power_names)
    # a story's drift ratios d / h: their peak is the drifts' divided by h (division by a
    # positive number keeps the order), their RMS the drifts' divided by h
    scale = [h if uses_heights else 1.0 for h in heights]
    ratio_peak = [max(st_[n][0] / scale[i] for n in cols)
                  for i, cols in enumerate(names["drifts"])]
    ratio_rms = [max(st_[n][1] / scale[i] for n in cols) for i, cols in enumerate(names["drifts"])]

    def level(kind: str, k: int) -> list[float]:  # a level's largest, over its columns
        return [max(st_[n][k] for n in cols) for cols in names[kind]]

    def overall(kind: str, k: int) -> float:
        return max(level(kind, k))

    if names["ductility"]:
        duct_peak = max(st_[n][0] / dy for n, dy in names["ductility"])
        duct_rms = max(st_[n][1] / dy for n, dy in names["ductility"])
        flows = dict(zip(("wind", "ground", "actuator", "viscous", "hysteretic"),
                         result.work[-1], strict=False))
        hyst_work = float(flows.get("hysteretic", math.nan))
    else:
        duct_peak, duct_rms, hyst_work = None, None, None
    work = result.work[-1] if result.work.shape[1] else np.full(5, math.nan)
    input_energy = float(work[0] + work[1])
    n_steps = result.t.size
    f_peak = np.array([st_[n][0] for n in force_names])
    s_peak = [st_[n][0] for n in stroke_names]
    s_rms = [st_[n][1] for n in stroke_names]
    energy = result_energy_totals(result, plant, p)
    t_f = float(result.t[-1] + result.dt)
    st = model.structure  # from matrices: the mass moving with the ground, ιᵀ M ι
    structure = (sum(lv.mass for lv in levels) if st is None else
                 float(st.influence[st.directions[0]] @ st.mass
                       @ st.influence[st.directions[0]]))
    mass = structure + sum(dm.mass for dm in dampers)
    kind = getattr(controller, "kind", "passive") if controller is not None else "passive"
    return {
        "uses_heights": uses_heights,
        "drift_ratio_peak": float(max(ratio_peak)),
        "drift_ratio_rms": float(max(ratio_rms)),
        "acc_peak": float(overall("acc", 0)),
        "acc_rms": float(overall("acc", 1)),
        "base_shear_peak": float(max(st_[n][0] for n in names["base_shear"])),
        "base_shear_rms": float(max(st_[n][1] for n in names["base_shear"])),
        "ductility_peak": duct_peak,
        "ductility_rms": duct_rms,
        "hysteretic_work": hyst_work,
        "input_energy": input_energy,
        "force_peak": float(f_peak.max()) if dampers else 0.0,
        "stroke_peak": float(max(s_peak)) if dampers else 0.0,
        "power_peak": float(energy.power_peak) if dampers else 0.0,
        "power_mean": float(energy.without_regen_peak / t_f),
        "disp_peak": float(overall("disp", 0)),
        "vel_peak": float(overall("vel", 0)),
        "weight": float(G0 * mass),
        "structure_weight": float(G0 * structure),
        "duration": t_f,
        "n_actuated": int(np.count_nonzero(f_peak > 0.0)) if dampers else 0,
        "n_measured": 0 if controller is None else (
            measured_count(controller, plant) if n_measured is None else int(n_measured)),
        "n_controller_states": 0 if controller is None or kind == "passive"
        else int(controller.n_state),
        "recovered": float(energy.recovered),
        "without_regen": float(energy.without_regen_peak),
        "net": float(energy.drawn),
        "store_range": float(energy.net_peak - energy.net_min) if n_steps else 0.0,
        "floors": [lv.name for lv in levels],
        "stories": [st.name for st in stories],
        "drift_ratio_profile": [float(v) for v in ratio_peak],
        "acc_profile": level("acc", 0),
        "acc_rms_floors": level("acc", 1),
        "disp_rms_floors": level("disp", 1),
        "disp_peak_floors": level("disp", 0),
        "stroke_rms": float(max(s_rms)) if dampers else 0.0,
        "power_rms": float(max(st_[n][1] for n in power_names)) if dampers else 0.0,
        "power_abs_peak": float(max(st_[n][0] for n in power_names)) if dampers else 0.0,
    }


def _ratio(a, b) -> float | None:
    if a is None or b is None:
        return None
    a, b = float(a), float(b)
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0.0:
        return None
    return a / b


def _floorwise(a: list, b: list) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(b > 0, a / np.where(b > 0, b, 1.0), np.nan)
    return r


def _agg(r: np.ndarray, how) -> float | None:
    r = r[np.isfinite(r)]
    return float(how(r)) if r.size else None


def _storage(sizes: dict | None) -> dict[str, float | None]:
    """R4–R7 from ``responses["storage"]`` (``{kind: {"size", "usable_energy"}}``)."""
    out: dict[str, float | None] = {}
    for kind, (js, je) in STORAGE_KINDS.items():
        got = (sizes or {}).get(kind)
        out[js] = None if got is None else float(got["size"])
        out[je] = None if got is None else float(got["usable_energy"])
    return out


def _electrical(acc: dict | None) -> dict[str, float | None]:
    """E1–E4 from ``responses["electrical"]`` (a coupled run's electrical summary)."""
    if not acc or "store_out" not in acc:
        return dict.fromkeys(ELECTRICAL)
    return {"E1": float(acc["store_out"]), "E2": float(acc["store_in"]),
            "E3": float(acc["copper"] + acc["converter"] + acc["store_loss"]),
            "E4": float(acc["unmet"])}


def criteria(run: dict, baseline: dict, names: Sequence[str] | None = None, *,
             weight: str = "total") -> dict[str, float | None]:
    """The criteria of a run (its :func:`run_responses`) against its baseline's.

    Parameters
    ----------
    run, baseline : dict
        :func:`run_responses` of the run and of the baseline run on the same record and
        intensity (the baseline: the passive run, or the building without its dampers
        for Ohtori et al.'s normalisation — its responses are those of its own plant).
    names : sequence of str, optional
        The criteria wanted (default :func:`criterion_names` with the wind set, the
        electrical account and the store sizes).
    weight : {"total", "structure"}
        The seismic weight W of J11, J13 and J14: g × every mass, dampers included
        (the default), or g × the levels' masses without the dampers (the benchmark
        papers' building weight).

    Returns
    -------
    dict
        ``{J: value}``; None where a criterion does not apply (no Bouc–Wen stories, a
        zero baseline value).

    Examples
    --------
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> quake = rt.load_record("elcentro").truncated(10.0)
    >>> run = {"duration": "10 s", "dt": "0.01 s", "sample_time": "0.1 s"}
    >>> lq = rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1)
    >>> base = rt.run_responses(rt.simulate(plant, rt.passive(plant), quake, **run), plant)
    >>> mine = rt.run_responses(rt.simulate(plant, lq, quake, **run), plant, lq)
    >>> j = rt.criteria(mine, base, ["J1", "J2"])
    >>> sorted(j), all(v > 0 for v in j.values())
    (['J1', 'J2'], True)
    """
    for what, d in (("run", run), ("baseline", baseline)):
        if not isinstance(d, dict) or "weight" not in d:
            raise InputError("criteria: expected the responses of a run "
                             f"(reatool.run_responses(result, plant)), got "
                             f"{type(d).__name__}", key=what)
    if weight not in ("total", "structure"):
        raise InputError(f"expected \"total\" or \"structure\", got {weight!r}",
                         key="weight")
    r, b = run, baseline
    W = r["weight"] if weight == "total" else r.get("structure_weight")
    if W is None:  # responses stored before the structure's weight was recorded
        W = math.nan
    vb = b["vel_peak"] * W
    rms_a = _floorwise(r["acc_rms_floors"], b["acc_rms_floors"])
    rms_x = _floorwise(r["disp_rms_floors"], b["disp_rms_floors"])
    pk_a = _floorwise(r["acc_profile"], b["acc_profile"])
    pk_x = _floorwise(r["disp_peak_floors"], b["disp_peak_floors"])
    values = {
        "J1": _ratio(r["drift_ratio_peak"], b["drift_ratio_peak"]),
        "J2": _ratio(r["acc_peak"], b["acc_peak"]),
        "J3": _ratio(r["base_shear_peak"], b["base_shear_peak"]),
        "J4": _ratio(r["drift_ratio_rms"], b["drift_ratio_rms"]),
        "J5": _ratio(r["acc_rms"], b["acc_rms"]),
        "J6": _ratio(r["base_shear_rms"], b["base_shear_rms"]),
        "J7": _ratio(r["ductility_peak"], b["ductility_peak"]),
        "J8": _ratio(r["hysteretic_work"], b["input_energy"]),
        "J10": _ratio(r["ductility_rms"], b["ductility_rms"]),
        "J11": _ratio(r["force_peak"], W),
        "J12": _ratio(r["stroke_peak"], b["disp_peak"]),
        "J13": _ratio(r["power_peak"], vb),
        "J14": _ratio(r["power_mean"], vb),
        "J15": float(r["n_actuated"]),
        "J16": float(r["n_measured"]),
        "J17": float(r["n_controller_states"]),
        "R1": _ratio(r["recovered"], r["without_regen"]),
        "R2": float(r["net"]),
        "R3": float(r["store_range"]),
        **_storage(r.get("storage")),
        **_electrical(r.get("electrical")),
        "W1": _agg(rms_a, np.max), "W2": _agg(rms_a, np.mean),
        "W3": _agg(rms_x, np.max), "W4": _agg(rms_x, np.mean),
        "W5": _ratio(r["stroke_rms"], b["disp_rms_floors"][-1]),
        "W6": float(r["power_rms"]),
        "W7": _agg(pk_a, np.max), "W8": _agg(pk_a, np.mean),
        "W9": _agg(pk_x, np.max), "W10": _agg(pk_x, np.mean),
        "W11": _ratio(r["stroke_peak"], b["disp_peak_floors"][-1]),
        "W12": float(r["power_abs_peak"]),
    }
    wanted = (criterion_names(wind=True, electrical=True, storage=tuple(STORAGE_KINDS))
              if names is None else list(names))
    return {n: values[n] for n in wanted}
