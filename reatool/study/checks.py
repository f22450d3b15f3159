"""Checks of a finished run that a quiet exit status would hide.

A run can stay below the divergence threshold and still be nonsense: an unstable linear
loop whose response grows for the whole run, a drift no building survives, a stroke far
beyond the damper's travel.  :func:`run_checks` reports, for one controller's run:

- ``spectral_radius``: of the sampled, delayed linear loop of a linear design
  (:func:`reatool.simulation.diagnosis.loop_spectral_radius`; None for controllers that are
  not a linear feedback) — a warning above one;
- ``drift_ratio``: the peak interstory drift over the story height, worst story, where
  the model gives heights (the ``<floor>.drift_ratio`` outputs, or ``height`` of each
  story) — a warning above :data:`DRIFT_RATIO_LIMIT`; without heights the check is
  skipped and says so;
- ``stroke``: each damper's peak stroke against the controller's ``stroke_limit`` (MPC)
  — a warning beyond it (relative 1e-6, as the violation counts);
- the energy balance: a warning where its residual exceeds :data:`BALANCE_LIMIT` of the
  energy that flowed (an exact run closes to ~1e-10, an RK4 run of a smooth plant to
  ~1e-4; beyond, the integration is that inaccurate: a drive or law that switches within
  the steps, or too long a step).

Every warning is one line, ``<study file>: controller.<name>: <what>``.
"""

from __future__ import annotations

import math

from reatool.simulation.diagnosis import loop_spectral_radius

__all__ = ["run_checks", "DRIFT_RATIO_LIMIT", "BALANCE_LIMIT"]

DRIFT_RATIO_LIMIT = 0.10
"""A peak interstory drift ratio above 10 % is beyond collapse for any structure."""

BALANCE_LIMIT = 1e-3
"""The largest relative residual of a run's energy balance taken without a warning."""


def _drift_ratio(plant, metrics) -> tuple[dict | str, str | None]:
    """``({"story", "peak"} | "skipped: …", warning text or None)``."""
    stories = list(plant.model.stories)
    names = set(plant.output_names)
    peaks = []
    for s in stories:
        if f"{s.name}.drift_ratio" in names:
            v = metrics.value(f"{s.name}.drift_ratio.peak")
        else:
            h = getattr(s, "height", None)
            # a plan story: its largest edge drift (the corners' drifts along x and y)
            d = metrics.value(f"{s.name}.edge_drift.peak" if getattr(plant, "plan", False)
                              else f"{s.name}.drift.peak")
            if h is None or d is None or not h > 0:
                return ("skipped: the model gives no story heights (drift ratios need a "
                        "height per story)"), None
            v = d / h
        if v is None or not math.isfinite(v):
            return "skipped: a drift is not finite", None
        peaks.append((float(v), s.name))
    peak, story = max(peaks)
    out = {"story": story, "peak": peak}
    if peak > DRIFT_RATIO_LIMIT:
        return out, (f"the peak drift ratio of {story} is {100 * peak:.3g} % (over "
                     f"{100 * DRIFT_RATIO_LIMIT:g} %: beyond what a building survives; the "
                     "response is not plausible)")
    return out, None


def _strokes(controller, plant, metrics) -> tuple[dict | None, list[str]]:
    limit = getattr(controller, "stroke_limit", None)
    if limit is None:
        return None, []
    try:
        limit = float(limit)
    except (TypeError, ValueError):
        return None, []
    out, warnings = {"limit": limit, "peaks": {}}, []
    for d in plant.model.dampers:
        v = metrics.value(f"{d.name}.stroke.peak")
        if v is None:
            continue
        out["peaks"][d.name] = float(v)
        if v > limit * (1 + 1e-6):
            warnings.append(f"damper {d.name}'s stroke peaks at {v:.4g} m, beyond its "
                            f"stroke_limit of {limit:.4g} m (SI)")
    return out, warnings


def run_checks(study, controller, metrics, *, plant=None, linear=None
               ) -> tuple[dict, list[str]]:
    """The checks of one controller's run of a study (see the module docstring).

    Parameters
    ----------
    study : Study
    controller : Controller
        Designed for the run.
    metrics : RunMetrics
        The run's metrics.
    plant, linear : optional
        The run's plant and its mechanical linearisation where they are not the study's
        and the design's (a batched sweep point).

    Returns
    -------
    checks : dict
        ``{"spectral_radius": float | None, "drift_ratio": {"story", "peak"} | str,
        "stroke": {"limit", "peaks"} | None}`` (SI).
    warnings : list of str
        One line each.
    """
    plant, opt = study.plant if plant is None else plant, study.options
    warnings: list[str] = []
    rho = loop_spectral_radius(controller, opt.Ts, opt.delay, linear=linear,
                               plant=plant if linear is not None else None)
    if rho is not None and rho > 1.0 + 1e-9:
        warnings.append(f"the sampled linear loop of this {controller.kind} design is "
                        f"unstable (spectral radius {rho:.6g} > 1 at sample time {opt.Ts:g} "
                        f"s, delay {opt.delay:g} s): its response grows until a limit, the "
                        "nonlinearity or the end of the run stops it")
    drift, w = _drift_ratio(plant, metrics)
    if w:
        warnings.append(w)
    stroke, ws = _strokes(controller, plant, metrics)
    warnings += ws
    balance = getattr(metrics, "balance", None)
    residual = None if balance is None else balance.residual
    if residual is not None and math.isfinite(residual) and abs(residual) > BALANCE_LIMIT:
        warnings.append(f"the energy balance closes only to {100 * abs(residual):.2g} % of "
                        "the energy that flowed: the run's integration is that inaccurate (a "
                        "drive or law that switches within its steps, or too long a step; a "
                        "smaller dt reduces it)")
    where = f"{study.path}: " if study.path else ""
    lines = [f"{where}controller.{controller.name}: {w}" for w in warnings]
    return {"spectral_radius": rho, "drift_ratio": drift, "stroke": stroke}, lines
