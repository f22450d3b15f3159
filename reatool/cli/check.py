"""``reatool check MODEL [--json]``: validate a model file and summarise it."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from reatool.control.tmd import detuning_warnings
from reatool.dynamics import build_plant, linearize, modal_analysis
from reatool.model import load_model

__all__ = ["configure", "run", "undamped_frequencies_hz"]


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool check``."""
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI)")


def undamped_frequencies_hz(plant) -> np.ndarray:
    """Natural frequencies [Hz] of the plant linearised at rest with every dashpot (story,
    base, damper, rotor and Rayleigh damping) removed, ascending."""
    p = np.array(plant.p0, float)
    for i, name in enumerate(plant.param_names):
        if name.endswith(".damping") or name.startswith("rayleigh."):
            p[i] = 0.0
    return modal_analysis(linearize(plant, p=p)).frequencies_hz


def _damping_line(model) -> str | None:
    if model.rayleigh is None:
        return None
    alpha, beta = model.rayleigh
    req = model.damping_request
    asked = ""
    if req is not None:
        asked = ("; damping ratio " + ", ".join(f"{z:g}" for z in req["ratio"])
                 + " at story mode" + ("s " if len(req["modes"]) > 1 else " ")
                 + ", ".join(str(m) for m in req["modes"]) + " (fixed base)")
    return (f"  story damping: Rayleigh C = alpha M + beta K, alpha = {alpha:.6g} 1/s, "
            f"beta = {beta:.6g} s{asked}")


def run(args: argparse.Namespace) -> int:
    """Validate a model and print masses, states, frequencies and damping ratios.

    Frequencies are |λ|/2π of the damped system linearised at rest (``frequencies_hz``,
    with ``damping_ratios`` −Re λ/|λ|) and of the same system with every dashpot removed
    (``undamped_frequencies_hz``).  A damper whose actuator's reflected inertia J·n²
    moves its frequency more than 5 % from its passive tuning is warned about (stderr,
    and ``warnings`` in the JSON).
    """
    model = load_model(args.model)
    plant = build_plant(model)
    modes = modal_analysis(linearize(plant))
    undamped = undamped_frequencies_hz(plant)
    warnings = list(model.warnings) + detuning_warnings(model)
    for w in warnings:
        print(f"reatool check: warning: {w}", file=sys.stderr)
    if args.json:
        out = {
            "name": model.name,
            "states": plant.state_names,
            "inputs": plant.input_names,
            "disturbances": plant.disturbance_names,
            "outputs": plant.output_names,
            "frequencies_hz": [float(v) for v in modes.frequencies_hz],
            "damping_ratios": [float(v) for v in modes.damping_ratios],
            "undamped_frequencies_hz": [float(v) for v in undamped],
            "frequencies_note": "frequencies_hz: |lambda|/2pi of the damped system "
                                "linearised at rest; undamped_frequencies_hz: the same "
                                "system with every dashpot removed",
            "warnings": warnings,
        }
        if model.rayleigh is not None:
            out["rayleigh"] = {"alpha": model.rayleigh[0], "beta": model.rayleigh[1]}
            if model.damping_request is not None:
                out["rayleigh"]["requested"] = model.damping_request
        print(json.dumps(out))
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
            screw = (f"screw efficiency {act.screw_efficiency:g}"
                     + (f"/{act.backdrive:g} back-driven, a loss" if act.lossy else "")
                     + (" in the ratio (screw_model = 'ratio')" if act.screw_model == "ratio"
                        else ""))
            extra.append(f"actuator: J·n² = {act.inertia * act.ratio ** 2 / ms:.4g}, "
                         f"B·n² = {act.damping * act.ratio ** 2 / U.scale('damping'):.4g} "
                         f"{U.label('damping')}, n = {act.ratio:.4g} rad/m, {screw}")
        note = f"  ({'; '.join(extra)})" if extra else ""
        print(f"    {m.name:<10} {el.mass / ms:12.5g}   on {parent}{note}")
    line = _damping_line(model)
    if line:
        print(line)
    print(f"  states ({plant.n_x}): {', '.join(plant.state_names)}")
    print(f"  inputs: {', '.join(plant.input_names)}")
    print(f"  disturbances: {', '.join(plant.disturbance_names)}")
    print(f"  outputs ({plant.n_y}): {', '.join(plant.output_names)}")
    print("  modes (linearised at rest; f = |λ|/2π of the damped system, zeta = −Re λ/|λ|; "
          "undamped: every dashpot removed):")
    print("     #   f [Hz]    zeta   undamped f [Hz]")
    for i, (fr, ze) in enumerate(zip(modes.frequencies_hz, modes.damping_ratios, strict=True)):
        fu = f"{undamped[i]:10.4f}" if i < len(undamped) else " " * 6 + "–"
        print(f"    {i + 1:2d}  {fr:8.4f}  {ze:7.4f}  {fu}")
    return 0
