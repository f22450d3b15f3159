"""Dissertation Ex. 10.6 (Figs. 10.35-10.37): torque drive of the PM brushless DC machine.

    python examples/ex10_6_drive.py [--out DIR] [--study FILE] [--duration T]

Reads its settings from ``studies/electrical/ex10_6.toml`` (or ``--study``), writes the
figures (PNG) and a table (``ex10_6_table.md``, ``ex10_6_table.json``) into DIR (default
``out/ex10_6``) and prints the table's rows as JSON lines.

The 50 kW, 500 V machine (Rs = 0.11 Ω, Ls = 50 µH, Kb = 0.24588 V·s/rad), 25 kHz PWM, a
torque command over 20 ms.  The dissertation's command waveform and rotor position cannot be read
from the OCR'd figure; the study uses a ±50 N·m square wave (period 10 ms) and a rotor held
at electrical angle 0, where phase a's emf ramps through zero and its current command is
zero for either sign of the torque (the dissertation: "the phase current in phase a remains zero
due to the rotor position").  The pole number is not given; 2 is assumed.  A second case
turns the rotor at 300 rad/s (commutations, motoring and regeneration), the averaged model
runs the same windows, and a hysteresis current control runs the first case.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from reatool.cli import ArgumentParser, run_guarded
from reatool.electrical import (
    AveragedModel,
    BLDCMachine,
    HysteresisControl,
    PrescribedMotion,
    SwitchingModel,
    TorqueDrive,
    emf_shape,
    square_wave,
    store_from_table,
)
from reatool.model.table import Table, read_toml
from reatool.report.figure import new_figure, save_figure
from reatool.report.markdown import records_table
from reatool.units import UnitSystem

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "electrical" / "ex10_6.toml"
MS = 1e3  # time axes in ms


def read_settings(path: str | Path, duration: float | None = None) -> dict[str, Any]:
    """The study file's settings (electrical bare numbers SI), with drive and store built."""
    units = UnitSystem()
    t = Table(read_toml(path), path, "", units)
    machine = BLDCMachine.from_table(t.raw("machine"), units, t.file, "machine")
    cmd = t.sub("command")
    kind = cmd.string("kind", choices=("square", "steps"))
    if kind == "square":
        amplitude = cmd.number("amplitude")
        command: Any = square_wave(amplitude, cmd.quantity("period", "time", positive=True))
    else:
        amplitude = 0.0
        command = (np.asarray(cmd.raw("times"), float), np.asarray(cmd.raw("values"), float))
    cmd.finish()
    cases = []
    for c in t.subs("cases", required=True):
        cases.append({"name": c.string("name"), "speed": c.quantity("speed", "frequency"),
                      "angle": c.number("angle")})
        c.finish()
    cfg = {
        "name": t.string("name"),
        "duration": t.quantity("duration", "time", positive=True),
        "drive": TorqueDrive.from_table(t.raw("drive"), machine, units, t.file, "drive"),
        "store": store_from_table(t.raw("storage"), units, t.file, "storage"),
        "command": command, "amplitude": amplitude, "cases": cases,
        "hysteresis_band": t.number("hysteresis_band", positive=True),
        "averaged_dt": t.quantity("averaged_dt", "time", positive=True),
    }
    t.finish()
    if duration is not None:
        cfg["duration"] = float(duration)
    return cfg


def settled(t: np.ndarray, cmd: np.ndarray, theta_e: np.ndarray, after: float) -> np.ndarray:
    """Samples at least ``after`` seconds past a command step or a commutation."""
    sector = np.floor(((theta_e - np.pi / 6) % (2 * np.pi)) / (np.pi / 3))
    change = np.concatenate([[True], (np.diff(cmd) != 0) | (np.diff(sector) != 0)])
    last = np.maximum.accumulate(np.where(change, t, -np.inf))
    return t - last >= after


def torque_error_row(r, case: str, control: str) -> dict[str, Any]:
    """Settled torque error of a switching run."""
    ok = settled(r.t, r.torque_reference, r.theta_e, 0.5e-3)
    err = (r.torque - r.torque_reference)[ok]
    return {"case": case, "control": control,
            "settled |Te-Te*| max [N·m]": float(np.abs(err).max()),
            "settled Te-Te* mean [N·m]": float(err.mean()),
            "settled Te-Te* rms [N·m]": float(err.std()),
            "ripple p-p [N·m]": float(err.max() - err.min())}


def run(cfg: dict[str, Any], out: Path) -> list[dict[str, Any]]:
    """Run the Ex. 10.6 cases; write figures and tables into ``out``; return the rows."""
    out.mkdir(parents=True, exist_ok=True)
    drive, store, cmd, dur = cfg["drive"], cfg["store"], cfg["command"], cfg["duration"]
    mc = drive.machine
    rows, runs = [], {}
    for case in cfg["cases"]:
        motion = PrescribedMotion.constant_speed(case["speed"], case["angle"])
        sm = SwitchingModel(drive, store)
        r = sm.simulate(dur, cmd, motion)  # compiles on first use
        t0 = time.perf_counter()
        r = sm.simulate(dur, cmd, motion)
        t_sw = time.perf_counter() - t0
        a = AveragedModel(drive, store).simulate(dur, cmd, motion, dt=cfg["averaged_dt"])
        runs[case["name"]] = (r, a)
        e_sw, e_av = r.energy, a.energy
        gross = abs(e_sw.mechanical) + e_sw.copper + abs(e_sw.dc)
        # closed-form PWM torque ripple (two phases, D = (2 Rs I + 2 E) / V_dc)
        vdc = float(store.open_circuit_voltage(store.initial_state()))
        i_amp = cfg["amplitude"] / mc.torque_constant
        d = (2 * mc.Rs * i_amp + 2 * mc.Kb * mc.pole_pairs * case["speed"]) / vdc
        th = getattr(drive.control, "sample_time", float("nan"))
        rows.append({
            **torque_error_row(r, case["name"], type(drive.control).__name__),
            "ripple p-p expected [N·m]": float(mc.pole_pairs * mc.Kb * vdc * d * (1 - d)
                                               * th / mc.Ls),
            "f_sw [kHz]": float(r.switching_frequency().mean() / 1e3),
            "E_dc sw [J]": e_sw.dc, "E_dc avg [J]": e_av.dc,
            "E_cu sw [J]": e_sw.copper, "E_cu avg [J]": e_av.copper,
            "W_mech sw [J]": e_sw.mechanical, "W_mech avg [J]": e_av.mechanical,
            "max |avg-sw|/gross": max(abs(e_sw.dc - e_av.dc), abs(e_sw.copper - e_av.copper),
                                      abs(e_sw.mechanical - e_av.mechanical)) / gross,
            "balance residual [J]": e_sw.residual(),
            "switching run (compiled) [s]": t_sw,
        })
    # hysteresis variant of the first case
    first = cfg["cases"][0]
    hd = TorqueDrive(mc, HysteresisControl(cfg["hysteresis_band"]))
    motion = PrescribedMotion.constant_speed(first["speed"], first["angle"])
    rh = SwitchingModel(hd, store).simulate(dur, cmd, motion)
    ok = settled(rh.t, rh.torque_reference, rh.theta_e, 0.5e-3)
    f = np.abs(emf_shape(rh.theta_e[ok])).sum(axis=1)
    band_t = mc.pole_pairs * mc.Kb * f * 2 * hd.control.band
    rows.append({**torque_error_row(rh, first["name"] + f", band ±{hd.control.band:g} A",
                                    "HysteresisControl"),
                 "ripple p-p expected [N·m]": float(2 * band_t.max()),
                 "f_sw [kHz]": float(rh.switching_frequency().mean() / 1e3),
                 "E_dc sw [J]": rh.energy.dc, "E_cu sw [J]": rh.energy.copper,
                 "W_mech sw [J]": rh.energy.mechanical,
                 "balance residual [J]": rh.energy.residual()})
    plot(cfg, runs, rh, hd.control.band, out)
    notes = ("\n\"Settled\": samples at least 0.5 ms after a command step or a commutation.  "
             "Expected ripple: PWM, the closed form (P/2) Kb V D(1-D) (T/2)/Ls of the "
             "conducting pair (D = (2 Rs I + 2 E)/V, T the carrier period, idle phase neglected); "
             "hysteresis, the bound ±(P/2) Kb Σ|f_k| 2·band (independent comparators on a "
             "floating neutral let a current error reach twice the band).  \"gross\" = "
             "|W_mech| + E_cu + |E_dc| of the switching run.\n")
    text = f"# {cfg['name']}\n\n" + records_table(rows) + "\n" + notes
    (out / "ex10_6_table.md").write_text(text, encoding="utf-8")
    (out / "ex10_6_table.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return rows


def plot(cfg: dict[str, Any], runs: dict, rh, band: float, out: Path) -> None:
    """Figs. 10.35-10.37 (first case), the other cases and the hysteresis run."""
    r, a = runs[cfg["cases"][0]["name"]]
    for name, title, ylabel, curves in (
            ("fig10_35_torque_command.png", "Fig. 10.35: torque command", "Te* [N·m]",
             [(r.t, r.torque_command, 1.2, None)]),
            ("fig10_36_electromagnetic_torque.png", "Fig. 10.36: electromagnetic torque",
             "Te [N·m]", [(r.t, r.torque, 0.4, "switching model (25 kHz PWM)"),
                          (a.t, a.torque, 1.0, "averaged model")]),
            ("fig10_37_phase_currents.png", "Fig. 10.37: phase currents", "current [A]",
             [(r.t, r.currents[:, k], 0.5, f"i_{ph}s") for k, ph in enumerate("abc")])):
        fig = new_figure((6, 3.5))
        ax = fig.add_subplot()
        for t, y, lw, label in curves:
            ax.plot(t * MS, y, lw=lw, label=label)
        ax.set(xlabel="time [ms]", ylabel=ylabel, title=title)
        if curves[0][3] is not None:
            ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save_figure(fig, out / name)
    for case in cfg["cases"][1:]:
        r, a = runs[case["name"]]
        fig = new_figure((7, 6))
        axs = fig.subplots(2, 1, sharex=True)
        axs[0].plot(r.t * MS, r.torque, lw=0.4, label="Te (switching)")
        axs[0].plot(r.t * MS, r.torque_command, lw=1.0, label="Te*")
        axs[0].plot(a.t * MS, a.torque, lw=1.0, label="Te (averaged)")
        axs[0].set(ylabel="torque [N·m]", title=f"Ex. 10.6 at {case['name']}")
        axs[0].legend(fontsize=8)
        for k, ph in enumerate("abc"):
            axs[1].plot(r.t * MS, r.currents[:, k], lw=0.5, label=f"i_{ph}s")
        axs[1].set(xlabel="time [ms]", ylabel="current [A]")
        axs[1].legend(fontsize=8)
        slug = case["name"].replace(" ", "_").replace("/", "_per_")
        save_figure(fig, out / f"ex10_6_{slug}.png")
    fig = new_figure((6, 3.5))
    ax = fig.add_subplot()
    ax.plot(rh.t * MS, rh.torque, lw=0.3, label=f"hysteresis ±{band:g} A")
    ax.plot(rh.t * MS, rh.torque_command, lw=1.0, label="Te*")
    ax.set(xlabel="time [ms]", ylabel="Te [N·m]", title="Ex. 10.6 with hysteresis control")
    ax.legend(fontsize=8)
    save_figure(fig, out / "ex10_6_hysteresis.png")


def main(argv: list[str] | None = None) -> int:
    """Command line of the script; exit status as ``reatool``'s (2 on bad input)."""
    ap = ArgumentParser(prog="ex10_6_drive.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/ex10_6", help="output directory (default out/ex10_6)")
    ap.add_argument("--study", default=str(STUDY), help="settings file (default %(default)s)")
    ap.add_argument("--duration", type=float, help="override the study's duration [s]")
    args = ap.parse_args(argv)

    def go() -> int:
        for row in run(read_settings(args.study, args.duration), Path(args.out)):
            print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                              for k, v in row.items()}))
        return 0

    return run_guarded(ap.prog, go)


if __name__ == "__main__":
    sys.exit(main())
