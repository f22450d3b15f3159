"""An evaluation's results: per-controller statistics over the suite and the JSON shape.

``reatool evaluate --json`` prints::

    {"criteria": {J: description}, "omitted": {J: reason}, "baseline": NAME,
     "suite": "…", "notes": […],
     "runs": [{"controller", "record", "scale", "criteria": {J: value}}],
     "summary": {controller: {J: {"max", "median", "p84"}}},
     "summary_by_scale": {scale: {controller: {J: {…}}}}     # several scales only
     "failed": [{"controller", "record", "scale", "reason"}]}

The summary is over every record (and scale) of the suite: the maximum (the benchmark
problems' figure), the median and the 84th percentile (numpy's linear interpolation)
of the values that apply (None values are left out; all None gives None).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from reatool.analysis.criteria import OMITTED, describe_criteria

__all__ = ["statistics", "summary", "evaluation_json", "runs_of", "uses_heights"]


def statistics(values: Iterable[float | None]) -> dict[str, float | None]:
    """``{"max", "median", "p84"}`` of the values that are not None.

    Parameters
    ----------
    values : iterable of float or None
        The values of one criterion (None and non-finite values are left out).

    Returns
    -------
    dict of str to float or None
        All None where no value is left.
    """
    v = np.array([x for x in values if x is not None], float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"max": None, "median": None, "p84": None}
    return {"max": float(v.max()), "median": float(np.median(v)),
            "p84": float(np.percentile(v, 84.0))}


def runs_of(records: dict[int, dict]) -> list[dict]:
    """Every run entry of the stored points, in point order.

    Parameters
    ----------
    records : dict of int to dict
        The stored point records (``SweepStore.records``).

    Returns
    -------
    list of dict
    """
    return [r for pid in sorted(records) for r in records[pid].get("runs", [])]


def summary(runs: list[dict], controllers: list[str], criteria: list[str]) -> dict:
    """``{controller: {J: {"max", "median", "p84"}}}`` over the runs given.

    Parameters
    ----------
    runs : list of dict
        Run entries (:func:`runs_of`); runs without criteria (failed ones) are left out.
    controllers : list of str
        The controllers to summarise.
    criteria : list of str
        The criteria (``"J1"``…).

    Returns
    -------
    dict
    """
    out = {}
    for c in controllers:
        mine = [r for r in runs if r["controller"] == c and r.get("criteria")]
        out[c] = {j: statistics(r["criteria"].get(j) for r in mine) for j in criteria}
    return out


def uses_heights(runs: list[dict]) -> bool:
    """Whether J1/J4 are drift ratios (every story had a height) in these runs.

    Parameters
    ----------
    runs : list of dict
        Run entries (:func:`runs_of`).

    Returns
    -------
    bool
        True also where no run has responses.
    """
    flags = [r["responses"]["uses_heights"] for r in runs if r.get("responses")]
    return all(flags) if flags else True


def evaluation_json(signature: dict, records: dict[int, dict]) -> dict:
    """The ``--json`` object of an evaluation (see the module docstring).

    Parameters
    ----------
    signature : dict
        The evaluation's signature (``EvaluationStore.signature``).
    records : mapping
        Its stored records.

    Returns
    -------
    dict
        JSON-safe, SI.

    Examples
    --------
    >>> import reatool as rt
    >>> setup, store = rt.run_evaluation("studies/ex5_2_quake.toml", "elcentro",
    ...                                  criteria=["J1"])
    >>> result = rt.evaluation_json(store.signature, store.records)
    >>> result["baseline"], [r["controller"] for r in result["runs"]]
    ('passive', ['passive', 'LQ'])
    """
    runs = runs_of(records)
    crit = list(signature["criteria"])
    ctrls = list(signature["controllers"])
    scales = list(dict.fromkeys(p["scale"] for p in signature["points"]))
    out = {"criteria": describe_criteria(crit, uses_heights(runs)),
           "omitted": dict(OMITTED), "baseline": signature["baseline"],
           "suite": signature.get("suite"), "notes": list(signature.get("notes", [])),
           "runs": [{"controller": r["controller"], "record": r["record"],
                     "scale": r["scale"], "criteria": r["criteria"]}
                    for r in runs if r["status"] == "ok"],
           "summary": summary(runs, ctrls, crit)}
    if len(scales) > 1:
        out["summary_by_scale"] = {
            str(s): summary([r for r in runs if r["scale"] == s], ctrls, crit)
            for s in scales}
    out["failed"] = [{"controller": r["controller"], "record": r["record"],
                      "scale": r["scale"], "reason": r["reason"]}
                     for r in runs if r["status"] != "ok"]
    missing = len(signature["points"]) - len(records)
    if missing:
        out["missing_points"] = missing
    return out
