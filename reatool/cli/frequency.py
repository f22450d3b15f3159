"""``reatool frequency STUDY --output Y --input U``: magnitude and phase of a study's
passive and linear closed loops from one input to one output, with H2 and H∞ norms
(:mod:`reatool.analysis.frequency`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from reatool.analysis.covariance import NotLinearLoop
from reatool.analysis.frequency import bode_figure, default_grid, frequency_response
from reatool.errors import InputError
from reatool.jsonsafe import json_safe
from reatool.study import load_study

__all__ = ["configure", "run"]


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool frequency``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("study", help="study file (TOML)")
    p.add_argument("--output", required=True, help="an output of the plant (floor8.acc)")
    p.add_argument("--input", required=True,
                   help="ground, wind (a unit force on every level), a disturbance or an "
                   "actuator input (tmd.force)")
    p.add_argument("--fmin", type=float, default=None, help="lowest frequency [Hz]")
    p.add_argument("--fmax", type=float, default=None, help="highest frequency [Hz]")
    p.add_argument("--points", type=int, default=500, help="grid points (log-spaced)")
    p.add_argument("--json", action="store_true",
                   help='print {"runs": [{"controller", "frequency_hz", "magnitude", '
                   '"phase_deg", "h2", "hinf", "form"}]} (SI)')
    p.add_argument("--out", default=None, help="directory for the Bode figure (bode.png)")


def run(args: argparse.Namespace) -> int:
    """Frequency responses of every linear controller of a study.

    For the open loop (passive) and every linear closed loop (state feedback, LQR,
    proportional, feedforward, without limits; LQG, H2 and the other laws on an
    estimate of the sensors' readings): magnitude and phase from --input to --output
    over a log-spaced grid (default: a tenth of the lowest mode to ten times the
    highest), and the channel's H2 and H∞ norms.  A continuous law gives the continuous
    transfer function ("form": "continuous"); a discrete design, and a controller that
    reads sensors (with their filters, without their noise), its sampled loop's
    zero-order-hold transfer function ("form": "sampled").  A loop that is not
    linear is refused with one line on stderr; if every loop is, or an output or input
    does not exist, or the grid has no points, the exit status is 2.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    study = load_study(args.study)
    plant = study.plant
    try:
        grid = None
        if args.fmin is not None or args.fmax is not None or args.points != 500:
            grid = default_grid(plant, points=args.points, fmin=args.fmin, fmax=args.fmax)
        runs, refused = [], []
        for c in study.controllers:
            try:
                runs.append(frequency_response(plant, c, study.options, args.output,
                                               args.input, grid, nonlinear=study.nonlinear,
                                               excitations=study.excitations))
            except NotLinearLoop as exc:
                refused.append({"controller": c.name, "reason": exc.reason})
                print(f"reatool frequency: {exc.reason}", file=sys.stderr)
    except InputError as exc:
        raise exc.located(study.path) from None
    if args.out is not None and runs:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        bode_figure(runs, f"{study.name}\n{args.output} / {args.input}").savefig(
            out / "bode.png", dpi=120)
    if args.json:
        print(json.dumps(json_safe({"runs": [r.as_json() for r in runs],
                                    "refused": refused})))
    else:
        for r in runs:
            k = int(r.magnitude.argmax())
            # H2 infinite on a stable loop (finite Hinf): the input reaches the output
            why = (" (direct feedthrough of the input)"
                   if math.isinf(r.h2) and math.isfinite(r.hinf) else "")
            print(f"{r.controller} ({r.form}): H2 = {r.h2:.6g}{why}, Hinf = {r.hinf:.6g}, "
                  f"peak on the grid {r.magnitude[k]:.6g} at {r.frequency_hz[k]:.4g} Hz")
    return 0 if runs else 2
