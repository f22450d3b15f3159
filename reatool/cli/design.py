"""``reatool design MODEL --controller KIND [--Q ..] [--R ..] [--output NAME] [--gain K]
[--poles=-1,-2,-3] [--method pole-placement|quadratic] [--sample-time T] [--horizon N]
[--json]``: design a controller on a model's linearisation at rest."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from reatool.control.base import DesignContext
from reatool.control.lqr import c2d_zoh, dlqr
from reatool.control.registry import make_controller
from reatool.control.sliding import regular_form, sliding_poles
from reatool.control.weights import gain_to_file_units, surface_to_file_units
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import InputError
from reatool.jsonsafe import json_safe
from reatool.model import load_model
from reatool.units import to_si

__all__ = ["DESIGN_KINDS", "configure", "design_report", "run"]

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
    if key.startswith(prefix):
        key = "--" + key[len(prefix):].split(".")[0].replace("_", "-")
    elif key in ("Q", "R", "poles"):
        key = "--" + key
    return InputError(exc.reason, None, key or None)


def _poles_json(poles) -> list:
    poles = np.asarray(poles, complex).ravel()
    poles = poles[np.lexsort((poles.imag, poles.real))]
    return [[float(p.real), float(p.imag)] for p in poles]


def _continuous(z: np.ndarray, T: float) -> np.ndarray:
    """Discrete eigenvalues mapped to continuous ones, ``log(z)/T`` (principal branch)."""
    z = np.asarray(z, complex)
    with np.errstate(divide="ignore"):
        return np.log(z) / T


def design_report(model_path: str, kind: str, *, Q: str | None = None, R: str | None = None,
                  output: str | None = None, gain: str | None = None,
                  poles: str | None = None, method: str | None = None,
                  sample_time: str | None = None, horizon: int | None = None) -> dict:
    """Design a controller on the mechanical linearisation at rest of a model.

    Parameters are the command-line options as strings (comma-separated lists).

    Returns
    -------
    dict
        The ``reatool design --json`` object: ``controller``, ``states`` (the measured
        state names), ``units`` (``state``, ``input`` labels and a ``gain`` description),
        ``gain`` (``u = −K x``, file units) or, for sliding mode, ``surface``, ``SA``,
        ``SB`` (file units), ``closed_loop_poles`` ([re, im] pairs, 1/s), ``sample_time``
        (s or None) and ``poles_note``.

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
    U = model.units
    names = list(plant.measured_state_names)
    sx = np.asarray(plant.measured_state_scale, float)
    su = np.asarray(plant.input_scale, float)
    n, m = len(names), plant.n_u
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float)
    state_labels = [U.label("length") if s.endswith(".z") else U.label("velocity")
                    for s in names]
    input_labels = [U.label("torque") if s.endswith(".torque") else U.label("force")
                    for s in plant.input_names]
    T = None
    if sample_time is not None:
        T = to_si(_numbers(sample_time, "--sample-time")[0], "time", U, key="--sample-time")
        if not T > 0:
            raise InputError(f"must be positive, got {sample_time!r}", key="--sample-time")
        if kind in ("sliding", "feedforward"):
            raise InputError(f"a {kind} design is continuous; --sample-time applies to "
                             "proportional, lqr and mpc", key="--sample-time")
    if kind == "mpc" and T is None:
        raise InputError("MPC is designed for a sample time; give --sample-time",
                         key="--sample-time")

    def unused(*opts):
        given = {"--Q": Q, "--R": R, "--output": output, "--gain": gain, "--poles": poles,
                 "--method": method, "--horizon": horizon}
        for o in opts:
            if given[o] is not None:
                raise InputError(f"does not apply to --controller {kind}", key=o)

    table: dict = {"kind": kind, "name": kind}
    if kind == "proportional":
        unused("--Q", "--R", "--poles", "--method", "--horizon")
        if output is None:
            raise InputError("missing (the fed-back output)", key="--output")
        table.update(output=output, gain=_numbers(gain, "--gain"))
    elif kind == "feedforward":
        unused("--Q", "--R", "--output", "--poles", "--method", "--horizon")
        table.update(gain=_numbers(gain, "--gain"))
    elif kind in ("lqr", "mpc"):
        unused("--output", "--gain", "--poles", "--method")
        if kind == "lqr":
            unused("--horizon")
        table.update(Q=_weight_spec(Q, "--Q", n), R=_weight_spec(R, "--R", m))
        table["discrete"] = T is not None  # always for mpc (checked above)
        if kind == "mpc":
            table["kind"] = "lqr"  # the gain of the unconstrained MPC (see below)
            if horizon is not None and horizon < 1:
                raise InputError(f"must be a positive integer, got {horizon}", key="--horizon")
    elif kind == "sliding":
        unused("--R", "--output", "--gain", "--horizon")
        meth = method or "pole-placement"
        table["method"] = meth
        if meth == "pole-placement":
            unused("--Q")
            pv = _numbers(poles, "--poles", complex_ok=True)
            table["poles"] = [p.real if p.imag == 0 else [p.real, p.imag] for p in pv]
        else:
            unused("--poles")
            table["Q"] = _weight_spec(Q, "--Q", n)
    ctx = DesignContext(plant=plant, linear=lin, sample_time=T if T is not None else 0.0,
                        dt=T if T is not None else 0.0)
    try:
        c = make_controller(table, plant, file=None, key=f"controller.{kind}")
        c.design(ctx)
    except InputError as exc:
        raise _cli_key(exc, kind) from None

    out: dict = {"controller": kind, "states": names,
                 "units": {"state": state_labels, "input": input_labels},
                 "sample_time": T}
    if kind == "sliding":
        S_si = np.asarray(c.S, float)
        # normalise as the regular form of the file-unit plant: S T_f' = [S1, I]
        Bf = B * su[None, :] / sx[:, None]
        Tf = regular_form(Bf)
        S_f = surface_to_file_units(S_si, sx)
        S_f = np.linalg.solve((S_f @ Tf.T)[:, n - m:], S_f)  # [S1, I] T_f
        S_f = ((Tf @ Bf)[n - m:, :]).T @ S_f  # B2' [S1, I] T_f: the seed's scale, S B > 0
        Af = A * sx[None, :] / sx[:, None]
        out["surface"] = S_f.tolist()
        out["SA"] = (S_f @ Af).tolist()
        out["SB"] = (S_f @ Bf).tolist()
        out["units"]["gain"] = ("sigma = S x with x in the file's units (" +
                                ", ".join(state_labels) + "); S = B2' [S1, I] T "
                                "in the regular form T B = [0; B2] of the file-unit plant "
                                "(the seed's scale; S B = B2' B2)")
        out["closed_loop_poles"] = _poles_json(sliding_poles(A, B, S_si))
        Aeq = A - B @ np.linalg.solve(S_si @ B, S_si @ A)
        out["equivalent_control_poles"] = _poles_json(np.linalg.eigvals(Aeq))
        out["poles_note"] = ("closed_loop_poles: the n - m poles of the sliding motion on "
                             "S x = 0 (continuous, 1/s); equivalent_control_poles: "
                             "eig(A - B (S B)^-1 S A), the same plus m zeros (sigma is held, "
                             "not driven, by the equivalent control; the switching law "
                             "reaches the surface)")
        return out
    if kind == "proportional":
        K_si = c.gain_matrix() + 0.0  # no negative zeros
    elif kind == "feedforward":
        K_si = np.zeros((m, n))
        iw = [i for i, nm in enumerate(plant.disturbance_names) if nm.endswith(".wind")]
        s_w = float(plant.disturbance_scale[iw[0]]) if iw else 1.0
        out["feedforward_gain"] = [[float(k) * s_w / float(su[i])]
                                   for i, k in enumerate(c.K)]
        out["units"]["feedforward_gain"] = (f"{input_labels[0]} per {U.label('force')} of "
                                            "the measured wind force (u = K f)")
    else:
        K_si = np.asarray(c.K, float)
    out["gain"] = gain_to_file_units(K_si, su, sx).tolist()
    out["units"]["gain"] = ("u = -K x: " + ", ".join(sorted(set(input_labels))) +
                            " per unit of each state (" + ", ".join(state_labels) + ")")
    if kind == "mpc":
        out["horizon"] = horizon or 20
    if T is None:
        out["closed_loop_poles"] = _poles_json(np.linalg.eigvals(A - B @ K_si))
        out["poles_note"] = "continuous closed loop: eig(A - B K), 1/s"
    else:
        if kind in ("lqr", "mpc"):
            _, _, z, _, _ = dlqr(A, B, c.Q, c.R, T)
        else:
            Ad, Bd = c2d_zoh(A, B, T)
            z = np.linalg.eigvals(Ad - Bd @ K_si)
        out["discrete_poles"] = _poles_json(z)
        out["closed_loop_poles"] = _poles_json(_continuous(z, T))
        out["poles_note"] = ("sampled design (zero-order hold, T = sample_time): "
                             "discrete_poles are eig(Ad - Bd K); closed_loop_poles are "
                             "log(z)/T (principal branch), 1/s" +
                             ("; the unconstrained MPC with its default terminal weight "
                              "(the DARE solution) applies this discrete LQR gain, whatever "
                              "the horizon" if kind == "mpc" else ""))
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
    return 0
