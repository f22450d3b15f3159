"""``reatool design MODEL --controller KIND [--Q ..] [--R ..] [--output NAME] [--gain K]
[--poles=-1,-2,-3] [--method pole-placement|quadratic] [--sample-time T] [--horizon N]
[--json]``: design a controller on a model's linearisation at rest."""

from __future__ import annotations

import argparse
import json
import math
import sys

from reatool.control.base import DesignContext
from reatool.control.registry import make_controller
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import InputError
from reatool.jsonsafe import json_safe
from reatool.model import load_model
from reatool.units import to_si

__all__ = ["DESIGN_KINDS", "configure", "design_report", "stability", "run"]

DESIGN_KINDS = ("proportional", "feedforward", "lqr", "sliding", "mpc")


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool design``."""
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--controller", required=True, choices=DESIGN_KINDS,
                   help="controller family")
    p.add_argument("--Q", metavar="LIST", help="state weight: q (q I), n diagonal entries or n*n "
                   "entries of the full matrix, comma-separated, in the model file's units "
                   "(lqr, sliding --method quadratic, mpc)")
    p.add_argument("--R", metavar="LIST", help="input weight: m diagonal entries or m*m "
                   "(lqr, mpc)")
    p.add_argument("--output", metavar="NAME", help="fed-back output (proportional)")
    p.add_argument("--gain", metavar="K", help="gain, one or one per input, in the file's "
                   "units (proportional: u = +K y; feedforward: u = K f)")
    p.add_argument("--poles", metavar="LIST", help="sliding-motion poles [1/s], n - m of "
                   "them (write --poles=-1,-2,-3; complex as -1+2j)")
    p.add_argument("--method", choices=("pole-placement", "quadratic"),
                   help="sliding surface design (default pole-placement)")
    p.add_argument("--sample-time", metavar="T", dest="sample_time",
                   help="design for the plant sampled with a zero-order hold (lqr: discrete "
                   "LQR; proportional: the sampled loop; mpc: required); bare numbers in the "
                   "model's time unit")
    p.add_argument("--horizon", metavar="N", type=int, default=None,
                   help="MPC prediction horizon (default 20)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _numbers(text: str | None, option: str, *, complex_ok: bool = False) -> list:
    if text is None:
        raise InputError("missing (a comma-separated list of numbers)", key=option)
    out = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            v = complex(part.replace("i", "j")) if complex_ok else float(part)
        except ValueError:
            raise InputError(f"expected comma-separated numbers, got {text!r}",
                             key=option) from None
        if not (math.isfinite(abs(v))):
            raise InputError(f"must be finite, got {text!r}", key=option)
        out.append(v)
    return out


def _weight_spec(text: str | None, option: str, n: int) -> list:
    """A comma list as a diagonal (n numbers) or a full matrix (n*n numbers, by rows)."""
    vals = _numbers(text, option)
    if len(vals) == n:
        return vals
    if len(vals) == 1:
        return vals[0]  # q * I
    if len(vals) == n * n and n > 1:
        return [vals[i * n:(i + 1) * n] for i in range(n)]
    full = f" or {n * n} entries of the full matrix" if n > 1 else ""
    raise InputError(f"expected 1 (q I) or {n} diagonal entries{full}, got {len(vals)}",
                     key=option)


def _cli_key(exc, kind: str):
    """An InputError from a controller table, re-keyed to the command-line option."""
    key = exc.key or ""
    prefix = f"controller.{kind}."
    if key == f"{prefix}kind":  # the kind itself: the option that names it
        key = "--controller"
    elif key.startswith(prefix):
        key = "--" + key[len(prefix):].split(".")[0].replace("_", "-")
    elif key in ("Q", "R", "poles"):
        key = "--" + key
    return InputError(exc.reason, None, key or None)


def design_report(model_path: str, kind: str, *, Q: str | None = None, R: str | None = None,
                  output: str | None = None, gain: str | None = None,
                  poles: str | None = None, method: str | None = None,
                  sample_time: str | None = None, horizon: int | None = None) -> dict:
    """Design a controller on the mechanical linearisation at rest of a model.

    The options become the keys of a ``[[controller]]`` table of that kind (``--Q`` →
    ``Q`` …; an option the kind does not take is refused), the controller designs on the
    model and reports itself (:meth:`Controller.design_summary
    <reatool.control.base.Controller.design_summary>`).

    Parameters are the command-line options as strings (comma-separated lists).

    Returns
    -------
    dict
        The ``reatool design --json`` object: ``controller``, ``sample_time`` (s or
        None) and the controller's design summary (``states``, ``units``, ``gain`` or
        ``surface``/``SA``/``SB``, ``closed_loop_poles``, ``poles_note``, ``si`` …),
        ``spectral_radius`` (sampled gain designs) and ``warnings`` (an unstable closed
        loop; see :func:`stability`).

    Raises
    ------
    InputError
        A bad option (keyed by the option, e.g. ``--Q``) or a bad model file.
    ComputationError
        The design fails (no stabilising Riccati solution, poles that cannot be placed).
    """
    model = load_model(model_path)
    plant = build_plant(model)
    lin = mechanical(linearize(plant))
    n, m = plant.n_measured, plant.n_u
    T = None
    if sample_time is not None:
        T = to_si(_numbers(sample_time, "--sample-time")[0], "time", model.units,
                  key="--sample-time")
        if not T > 0:
            raise InputError(f"must be positive, got {sample_time!r}", key="--sample-time")
    options = {"--Q": Q, "--R": R, "--output": output, "--gain": gain, "--poles": poles,
               "--method": method, "--horizon": horizon}
    table: dict = {"kind": kind, "name": kind}
    if Q is not None:
        table["Q"] = _weight_spec(Q, "--Q", n)
    if R is not None:
        table["R"] = _weight_spec(R, "--R", m)
    if output is not None:
        table["output"] = output
    if gain is not None:
        table["gain"] = _numbers(gain, "--gain")
    if poles is not None:
        table["poles"] = [p.real if p.imag == 0 else [p.real, p.imag]
                          for p in _numbers(poles, "--poles", complex_ok=True)]
    if method is not None:
        table["method"] = method
    if horizon is not None:
        table["horizon"] = horizon
    if T is not None and kind == "lqr":
        table["discrete"] = True  # --sample-time: the LQR of the sampled plant
    ctx = DesignContext(plant=plant, linear=lin, sample_time=T if T is not None else 0.0,
                        dt=T if T is not None else 0.0)
    try:
        c = make_controller(table, plant, file=None, key=f"controller.{kind}")
        if T is not None and c.sampling == "never":
            raise InputError(f"a {kind} design is continuous; --sample-time applies to "
                             "sampled designs (proportional, lqr, mpc)", key="--sample-time")
        if T is None and c.sampling == "required":
            raise InputError(f"{kind} is designed for a sample time; give --sample-time",
                             key="--sample-time")
        c.design(ctx)
        summary = c.design_summary(sample_time=T)
    except InputError as exc:
        err = _cli_key(exc, kind)
        if err.reason == "unknown key" and err.key in options:
            raise InputError(f"does not apply to --controller {kind}", key=err.key) from None
        raise err from None
    rep = {"controller": kind, "sample_time": T, **summary}
    rep.update(stability(summary, T))
    return rep


def stability(summary: dict, sample_time: float | None) -> dict:
    """``{"spectral_radius" (sampled designs), "warnings"}`` of a gain design's summary.

    A sampled loop is unstable when its spectral radius, the largest ``|z|`` of its
    discrete poles, exceeds one; a continuous one when a closed-loop pole has a positive
    real part.  Sliding surfaces (no gain) are not judged here.
    """
    if "gain" not in summary or "surface" in summary:
        return {"warnings": []}
    out: dict = {"warnings": []}
    if "discrete_poles" in summary:
        rho = max((abs(complex(re, im)) for re, im in summary["discrete_poles"]), default=0.0)
        out["spectral_radius"] = rho
        if rho > 1.0 + 1e-9:
            out["warnings"].append(f"the sampled closed loop is unstable (spectral radius "
                                   f"{rho:.6g} > 1 at T = {sample_time:g} s)")
    else:
        growth = max((re for re, _ in summary["closed_loop_poles"]), default=-1.0)
        if growth > 1e-9:
            out["warnings"].append(f"the continuous closed loop is unstable (a pole with "
                                   f"real part {growth:.6g} 1/s)")
    return out


def run(args: argparse.Namespace) -> int:
    """Design a controller on the mechanical linearisation at rest of MODEL.

    Prints the gain (u = -K x) or the sliding surface (sigma = S x) in the model file's
    units and the closed-loop poles [1/s]; with --json one object {"controller", "states",
    "units", "gain" | "surface", "SA", "SB", "closed_loop_poles", ...}. A sampled design
    (--sample-time) also gives its discrete poles, mapped to continuous ones by log(z)/T.
    """
    rep = design_report(args.model, args.controller, Q=args.Q, R=args.R, output=args.output,
                        gain=args.gain, poles=args.poles, method=args.method,
                        sample_time=args.sample_time, horizon=args.horizon)
    for w in rep["warnings"]:
        print(f"reatool design: warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(json_safe(rep)))
        return 0
    print(f"{args.controller} design on {args.model}"
          + (f" (sampled, T = {rep['sample_time']:g} s)" if rep["sample_time"] else ""))
    print("  states: " + ", ".join(f"{s} [{u}]" for s, u in
                                   zip(rep["states"], rep["units"]["state"], strict=True)))
    mat = rep.get("surface", rep.get("gain"))
    label = "surface S (sigma = S x)" if "surface" in rep else "gain K (u = -K x)"
    print(f"  {label}:")
    for row in mat:
        print("    [" + "  ".join(f"{v:12.6g}" for v in row) + "]")
    if "surface" in rep:
        print("  S A: " + "; ".join("[" + "  ".join(f"{v:.6g}" for v in r) + "]"
                                    for r in rep["SA"]))
        print("  S B: " + "; ".join("[" + "  ".join(f"{v:.6g}" for v in r) + "]"
                                    for r in rep["SB"]))
    if "feedforward_gain" in rep:
        print(f"  feedforward gain: {rep['feedforward_gain']} "
              f"({rep['units']['feedforward_gain']})")
    print(f"  units: {rep['units']['gain']}")
    print("  closed-loop poles [1/s]:")
    for re_, im in rep["closed_loop_poles"]:
        print(f"    {re_:12.6g} {'+' if im >= 0 else '-'} {abs(im):.6g}j")
    print(f"  ({rep['poles_note']})")
    if "spectral_radius" in rep:
        print(f"  spectral radius of the sampled loop: {rep['spectral_radius']:.6g}")
    for w in rep["warnings"]:
        print(f"  warning: {w}")
    return 0
