"""``reatool export MODEL|STUDY|SWEEP_DIR --format FORMAT --out PATH [--controller NAME]
[--json]``: hand a model, a designed controller or results to other tools."""

from __future__ import annotations

import argparse
import json
import pprint
from pathlib import Path

from reatool.dynamics import build_plant
from reatool.errors import InputError
from reatool.export import controller_gains, linear_model, write_c
from reatool.export.histories import write_history, write_netcdf, write_sweep_table
from reatool.export.mpc_c import write_mpc_c
from reatool.export.names import control_names
from reatool.export.opensees import write_opensees
from reatool.jsonsafe import json_safe
from reatool.model import load_model
from reatool.model.table import read_toml
from reatool.simulate import design
from reatool.study import load_study, run_study
from reatool.sweep import SweepStore, read_points

__all__ = ["FORMATS", "configure", "run"]

FORMATS = ("npz", "mat", "json", "python-control", "scipy", "c", "opensees", "netcdf",
           "csv", "parquet")


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool export``."""
    p.add_argument("input", metavar="MODEL|STUDY|SWEEP_DIR",
                   help="model file, study file (TOML) or sweep output directory")
    p.add_argument("--format", required=True, choices=FORMATS, help="what to write")
    p.add_argument("--out", required=True, metavar="PATH",
                   help="file to write (a directory for --format c)")
    p.add_argument("--controller", metavar="NAME",
                   help="a controller of the study (its gain, its C code, its run)")
    p.add_argument("--json", action="store_true",
                   help="print what was written as one JSON object")


def _is_study(path: Path) -> bool:
    return "model" in read_toml(path)


def _source(path: Path, controller: str | None):
    """(study or None, model, plant, designed controller or None)."""
    if not path.exists():
        raise InputError("file not found", str(path))
    if not _is_study(path):
        if controller is not None:
            raise InputError("a model file has no controllers; give a study file",
                             str(path), "--controller")
        model = load_model(path)
        return None, model, build_plant(model), None
    study = load_study(path)
    c = None
    if controller is not None:
        try:
            c = study.controller(controller)
        except KeyError as exc:
            raise InputError(str(exc.args[0]), str(path), "--controller") from None
        try:
            design(study.plant, c, study.options, study.excitations,
                   nonlinear=study.nonlinear)
        except InputError as exc:
            raise exc.located(str(path)) from None
    return study, study.model, study.plant, c


def _out_file(out: Path) -> Path:
    if not out.parent.is_dir():
        raise InputError("the output directory does not exist", str(out), "--out")
    return out


def _script(kind: str, lm, controller) -> str:
    mats = {k: v.tolist() for k, v in lm.matrices().items()}
    lines = [f'"""{kind} model of {lm.name!r}, written by reatool (SI): '
             "x' = A x + B u + E w, y = C x + D u + F w.", "",
             "The system's inputs are [u, w]; signal names with '.' written as '__' "
             "(reatool.export.names).", '"""', "", "import numpy as np"]
    lines.append("import control" if kind == "python-control" else "import scipy.signal")
    lines += ["", *[f"{k} = np.array({pprint.pformat(v, width=92)})" for k, v in mats.items()],
              f"STATES = {control_names(lm.states)!r}",
              f"INPUTS = {control_names(lm.inputs)!r}",
              f"DISTURBANCES = {control_names(lm.disturbances)!r}",
              f"OUTPUTS = {control_names(lm.outputs)!r}",
              f"UNITS = {pprint.pformat(lm.units, width=92)}", ""]
    if kind == "python-control":
        lines += ["sys = control.ss(A, np.hstack([B, E]), C, np.hstack([D, F]),",
                  "                 inputs=INPUTS + DISTURBANCES, outputs=OUTPUTS, "
                  "states=STATES, name='model')"]
    else:
        lines += ["sys = scipy.signal.StateSpace(A, np.hstack([B, E]), C, np.hstack([D, F]))"]
    if controller is not None:
        Kx, Kw, dt = controller_gains(controller)
        lines += ["", f"# controller {controller.name!r} ({controller.kind}): "
                  "u = KX x + KW w (SI)",
                  f"KX = np.array({Kx.tolist()!r})", f"KW = np.array({Kw.tolist()!r})",
                  f"CONTROLLER_DT = {dt!r}  # None: continuous"]
        if kind == "python-control":
            lines += ["ctrl = control.ss(np.zeros((0, 0)), np.zeros((0, KX.shape[1] + "
                      "KW.shape[1])), np.zeros((KX.shape[0], 0)),",
                      "                  np.hstack([KX, KW]), dt=CONTROLLER_DT or 0,",
                      "                  inputs=STATES + DISTURBANCES, outputs=INPUTS, "
                      f"name={controller.name.replace('-', '_')!r})"]
    return "\n".join(lines) + "\n"


def export(args: argparse.Namespace) -> dict:
    """Do the export; the ``--json`` summary (an InputError names the input file)."""
    try:
        return _export(args)
    except InputError as exc:
        raise exc.located(args.input) from None


def _export(args: argparse.Namespace) -> dict:
    src = Path(args.input)
    out = Path(args.out)
    fmt = args.format
    if fmt == "parquet":
        if not (src.is_dir() and (src / "sweep.json").is_file()):
            raise InputError("--format parquet takes a sweep output directory (with "
                             "sweep.json)", str(src))
        sig = json.loads((src / "sweep.json").read_text(encoding="utf-8"))
        store = SweepStore(None, sig)
        for rec in read_points(src / "points.jsonl").values():
            store.write(rec)
        plant = load_study(sig["study"]).plant if sig.get("study") else None
        files = write_sweep_table(store, plant, _out_file(out))
        return {"format": fmt, "files": [str(f) for f in files]}
    if src.is_dir():
        raise InputError("expected a model or study file (a directory is a sweep output: "
                         "--format parquet)", str(src))
    study, model, plant, c = _source(src, args.controller)
    if fmt in ("npz", "mat", "json"):
        lm = linear_model(plant, controller=c)
        return {"format": fmt, "files": [str(lm.save(_out_file(out), fmt))],
                "states": lm.states, "inputs": lm.inputs,
                "controller": None if c is None else c.name}
    if fmt in ("python-control", "scipy"):
        lm = linear_model(plant)
        _out_file(out).write_text(_script(fmt, lm, c), encoding="utf-8")
        return {"format": fmt, "files": [str(out)]}
    if fmt == "c":
        if c is None:
            raise InputError("--format c needs --controller NAME (a study's controller)",
                             str(src), "--controller")
        if not out.exists():
            _out_file(out)
            out.mkdir()
        if c.kind == "mpc":
            e = write_mpc_c(plant, c, out, options=study.options)
        else:
            e = write_c(plant, c, out, options=study.options, nonlinear=study.nonlinear)
        return e.as_json()
    if fmt == "opensees":
        return {"format": fmt, "files": [str(write_opensees(plant.model, _out_file(out)))]}
    # time histories of the study's runs
    if study is None:
        raise InputError(f"--format {fmt} writes the time histories of a study's runs; "
                         "give a study file", str(src))
    names = None if args.controller is None else [args.controller]
    if fmt == "csv" and names is None:
        if len(study.controllers) != 1:
            raise InputError("--format csv writes one run; give --controller NAME (the "
                             "study has " + ", ".join(x.name for x in study.controllers)
                             + ")", str(src), "--controller")
    _out_file(out)
    runs = run_study(study, controllers=names)
    if fmt == "csv":
        return {"format": fmt, "files": [str(write_history(out, runs[0].result, plant,
                                                           "csv"))]}
    return {"format": fmt, "files": [str(write_netcdf([r.result for r in runs], plant,
                                                      out))],
            "controllers": [r.name for r in runs]}


def run(args: argparse.Namespace) -> int:
    """Write a model, a controller or results for other tools (SI throughout).

    npz | mat | json: the linearised model x' = A x + B u + E w, y = C x + D u + F w (at
    rest, Bouc-Wen variables substituted) with the names and units of every signal; with
    --controller the designed gain or surface in SI.  python-control | scipy: a Python
    file that builds that system (signal names with '.' written as '__').  c: the
    controller's sample law as DIR/NAME.c and DIR/NAME.h (NAME_init, NAME_step; MPC
    through OSQP's code generation).  opensees: an OpenSeesPy script of the building
    (run it with --record FILE --out OUT.csv).  netcdf | csv: time histories of the
    study's runs.  parquet: a sweep output directory's table with a units sidecar.
    """
    summary = export(args)
    if args.json:
        print(json.dumps(json_safe(summary)))
    else:
        print("wrote " + ", ".join(summary["files"]))
    return 0
