"""``reatool rms STUDY [--json]``: the stationary RMS of every output of a study's linear
loops under its stochastic ground motion (covariance analysis,
:mod:`reatool.analysis.covariance`)."""

from __future__ import annotations

import argparse
import json
import sys

from reatool.analysis.covariance import NotLinearLoop, stationary_response, stochastic_excitations
from reatool.analysis.metrics import metric_kind
from reatool.errors import InputError
from reatool.jsonsafe import json_safe
from reatool.progress import task as progress_task
from reatool.study import load_study
from reatool.study.comfort import comfort_of_rms
from reatool.study.study import display_scale

__all__ = ["configure", "run"]


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool rms``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("study", help="study file (TOML) with a kanai-tajimi, clough-penzien or "
                   "turbulent-wind excitation")
    p.add_argument("--json", action="store_true",
                   help='print {"runs": [{"controller", "rms": {output: value}, "method"}], '
                   '"refused"} (SI; "fit_error" under turbulent wind, "rms_without_noise" '
                   'for a controller that reads sensors)')


def _table(study, responses, comfort) -> str:
    units, plant = study.display_units, study.plant
    lines = [study.name, f"  stationary RMS, display units ({units.length}, {units.force}, "
             f"{units.time})", ""]
    # a mean wind gives every output a mean: a column beside the controller's RMS
    with_mean = [any(o in r.mean and o in r.rms and not o.endswith(".power")
                     for o in r.mean) for r in responses]
    names = []
    for r, m in zip(responses, with_mean, strict=True):
        names += [r.controller] + ([f"{r.controller} mean"] if m else [])
        if r.rms_without_noise is not None:  # the loss from the sensors' noise beside it
            names.append(f"{r.controller} quiet")
    head = f"  {'output':<22} {'unit':<10}" + "".join(f" {n:>12}" for n in names)
    lines += [head, "  " + "-" * (len(head) - 2)]
    for out in plant.output_names:
        if not any(out in r.rms for r in responses):
            continue
        scale, label = display_scale(metric_kind(f"{out}.rms", plant), units)
        row = f"  {out:<22} {label:<10}"
        for r, m in zip(responses, with_mean, strict=True):
            values = [r.rms.get(out), r.mean.get(out)] if m else [r.rms.get(out)]
            if r.rms_without_noise is not None:
                values.append(r.rms_without_noise.get(out))
            for v in values:
                row += f" {'-' if v is None else format(v / scale, '.5g'):>12}"
        lines.append(row)
    skipped: dict[str, list[str]] = {}  # reason -> outputs, over every run
    for out in plant.output_names:
        reason = next((r.skipped[out] for r in responses if out in r.skipped), None)
        if reason is not None:
            skipped.setdefault(reason, []).append(out)
    if skipped:
        lines.append("  not in the table: " + "; ".join(
            f"{', '.join(outs)} ({reason})" for reason, outs in skipped.items()))
    if any(r.rms_without_noise is not None for r in responses):
        lines.append("  quiet: the same loop with its sensors' noise off")
    for r, m in zip(responses, with_mean, strict=True):
        lines.append(f"\n  {r.controller}: {r.method} (spectral radius "
                     f"{r.spectral_radius:.6g})")
        if m:
            continue
        for out, v in r.mean.items():
            scale, label = display_scale(metric_kind(f"{out}.rms", plant), units)
            lines.append(f"  {r.controller}: mean {out} = {v / scale:.5g} {label}")
    for r, c in zip(responses, comfort, strict=True):
        if c is not None:
            lines += [""] + c.lines(r.controller)
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """The stationary RMS of every output, for every linear controller of a study.

    The study's excitations must all be stationary random ground motions
    (kind = "kanai-tajimi" or "clough-penzien") or turbulent winds (kind =
    "turbulent-wind": its rational low-rank model, whose error "fit_error" states, and
    the static response to its mean part); each linear loop (passive, state
    feedback, LQR, proportional, feedforward, without limits, on a linear
    plant; LQG, H2 and observer loops on their sensors' readings, with the readings'
    white noise) is augmented with their shaping filters and its exact stationary
    covariance solved from the discrete Lyapunov equation of the sampled loop.  Prints a
    table of the RMS of every output in display units (the actuator powers' means below
    it; a "quiet" column, the RMS with the sensors' noise off, beside a controller that
    reads sensors), or with --json {"runs": [{"controller", "rms": {output: value},
    "method", "mean", "rms_without_noise"}], "refused": [{"controller", "reason"}]} in
    SI.  A loop that is not linear (limits, a saturating sensor, a converter that clips,
    sliding, MPC, learning, Bouc–Wen stories) is refused with one line on stderr that
    points to reatool run with the stochastic excitation (a Monte Carlo); if every loop
    is refused, or the study's excitation is not stochastic, the exit status is 2.
    A study with a [comfort] table (or under turbulent wind) adds each run's comfort
    criteria (its top floor's peak acceleration, RMS × the peak factor, against the
    ISO 10137 and AIJ curves: reatool.analysis.comfort), "comfort" in the JSON.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    study = load_study(args.study)
    try:
        excitations = stochastic_excitations(study.excitations)
    except InputError as exc:
        raise exc.located(study.path) from None
    if study.events:
        raise InputError("events change the building during the run: no stationary "
                         "response; use reatool run", study.path, "event")
    responses, refused = [], []
    with progress_task("rms", len(study.controllers), unit="controller") as bar:
        for c in study.controllers:
            try:
                responses.append(stationary_response(study.plant, c, study.options,
                                                     excitations, nonlinear=study.nonlinear))
            except NotLinearLoop as exc:
                refused.append({"controller": c.name, "reason": exc.reason})
                print(f"reatool rms: {exc.reason}", file=sys.stderr)
            bar.advance()
    comfort = [comfort_of_rms(study, r.rms) for r in responses]
    if args.json:
        runs = [r.as_json() for r in responses]
        for entry, judged in zip(runs, comfort, strict=True):
            if judged is not None:
                entry["comfort"] = judged.as_json()
        print(json.dumps(json_safe({"runs": runs, "refused": refused})))
    elif responses:
        print(_table(study, responses, comfort))
    return 0 if responses else 2
