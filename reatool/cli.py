"""The ``reatool`` command: check | design | run | sweep | sensitivity | report.

Exit status 0 on success, 2 on bad input (one line on stderr naming the file and key),
1 on a failure of the computation.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

import numpy as np

from reatool.errors import ComputationError, InputError

__all__ = ["main"]

COMMANDS: dict[str, tuple[str, Callable]] = {}


def command(name: str, help: str):
    """Register a sub-command: ``@command(name, help)`` on ``def f(args)``; an attribute
    ``f.configure(parser)`` adds its options."""

    def deco(fn):
        COMMANDS[name] = (help, fn)
        return fn

    return deco


def _check_configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI)")


@command("check", "validate a model file and summarise it")
def cmd_check(args: argparse.Namespace) -> int:
    """Validate a model and print masses, states, frequencies and damping ratios."""
    from reatool.dynamics import build_plant, linearize, modal_analysis
    from reatool.model import load_model

    model = load_model(args.model)
    plant = build_plant(model)
    modes = modal_analysis(linearize(plant))
    if args.json:
        print(json.dumps({
            "name": model.name,
            "states": plant.state_names,
            "inputs": plant.input_names,
            "disturbances": plant.disturbance_names,
            "outputs": plant.output_names,
            "frequencies_hz": [float(v) for v in modes.frequencies_hz],
            "damping_ratios": [float(v) for v in modes.damping_ratios],
        }))
        return 0
    U = model.units
    ms = U.scale("mass")
    print(f"{model.name}  ({args.model})")
    print(f"  coordinates: {model.coordinates};  units: {U.length}, {U.force}, {U.time}")
    print(f"  masses [{U.label('mass')}]:")
    for m in plant.topology.masses:
        el = m.element
        parent = "ground" if m.parent < 0 else plant.topology.masses[m.parent].name
        extra = []
        if getattr(el, "hysteresis", None) is not None:
            extra.append("Bouc–Wen")
        act = getattr(el, "actuator", None)
        if act is not None:
            extra.append(f"actuator: J·n² = {act.inertia * act.ratio ** 2 / ms:.4g}, "
                         f"B·n² = {act.damping * act.ratio ** 2 / U.scale('damping'):.4g} "
                         f"{U.label('damping')}, n = {act.ratio:.4g} rad/m")
        note = f"  ({'; '.join(extra)})" if extra else ""
        print(f"    {m.name:<10} {el.mass / ms:12.5g}   on {parent}{note}")
    print(f"  states ({plant.n_x}): {', '.join(plant.state_names)}")
    print(f"  inputs: {', '.join(plant.input_names)}")
    print(f"  disturbances: {', '.join(plant.disturbance_names)}")
    print(f"  outputs ({plant.n_y}): {', '.join(plant.output_names)}")
    print("  modes (linearised at rest):")
    print("     #   f [Hz]    zeta")
    for i, (fr, ze) in enumerate(zip(modes.frequencies_hz, modes.damping_ratios, strict=True)):
        print(f"    {i + 1:2d}  {fr:8.4f}  {ze:7.4f}")
    return 0


cmd_check.configure = _check_configure


def _load_commands() -> None:
    """Import the modules that register further sub-commands: ``reatool.commands`` and
    every ``reatool.cmd_*`` module (one per feature, so that features stay apart)."""
    import importlib
    import pkgutil

    import reatool

    names = ["reatool.commands"] + sorted(
        f"reatool.{m.name}" for m in pkgutil.iter_modules(reatool.__path__)
        if m.name.startswith("cmd_"))
    for mod in names:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # usage errors are bad input: exit 2, one line
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    _load_commands()
    parser = _Parser(prog="reatool", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_, fn) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=(fn.__doc__ or help_).strip())
        getattr(fn, "configure", lambda _: None)(p)
        p.set_defaults(_fn=fn)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    np.seterr(all="ignore")
    try:
        return int(args._fn(args) or 0)
    except InputError as exc:
        print(f"reatool {args.command}: {exc}", file=sys.stderr)
        return 2
    except ComputationError as exc:
        print(f"reatool {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # python -m reatool.cli: use the imported module's registry
    from reatool.cli import main as _main

    sys.exit(_main())
