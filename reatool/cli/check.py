"""``reatool check MODEL [--json]``: validate a model file and summarise it."""

from __future__ import annotations

import argparse
import json

from reatool.dynamics import build_plant, linearize, modal_analysis
from reatool.model import load_model

__all__ = ["configure", "run"]


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool check``."""
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI)")


def run(args: argparse.Namespace) -> int:
    """Validate a model and print masses, states, frequencies and damping ratios."""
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
