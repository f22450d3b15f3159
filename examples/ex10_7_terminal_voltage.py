"""Dissertation Ex. 10.7 (Figs. 10.38-10.39): terminal voltage of a source with 0.1 Ω, open loop.

    python examples/ex10_7_terminal_voltage.py [--out DIR] [--study FILE] [--duration T]

Reads its settings from ``studies/electrical/ex10_7.toml`` (or ``--study``), writes the
figures (PNG) and a table (``ex10_7_table.md``, ``ex10_7_table.json``) into DIR (default
``out/ex10_7``) and prints the table's rows as JSON lines.

The averaged electrical model is driven by the rotor motion and torque command of the
dissertation's Ex. 10.1 *LQR* run (:func:`ex10_1_lqr_motion`: the SDOF + TMD + actuator of
``models/sdof_tmd_rea.toml``, its gain reproduces the checked anchor
K = [-108.2373, 3.1268, 82.6489, 4.9192] and Table 10.1's LQR peaks), and reports the
terminal-voltage ripple with the dissertation's assumption (lossless, torque = command), with the
copper loss, with the link-voltage limit and with an over-voltage protection.  The dissertation
drives the actuator with its sliding-mode controller in the closed loop: that is
``examples/ex10_7_sliding.py``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from reatool.cli import ArgumentParser, run_guarded
from reatool.control.lqr import lqr
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.electrical import (
    AveragedModel,
    BLDCMachine,
    PrescribedMotion,
    TorqueDrive,
    store_from_table,
)
from reatool.model import load_model
from reatool.model.table import Table, read_toml
from reatool.numerics import zoh
from reatool.report.figure import new_figure, save_figure
from reatool.report.markdown import records_table
from reatool.units import UnitSystem

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "electrical" / "ex10_7.toml"
MODEL = ROOT / "models" / "sdof_tmd_rea.toml"


def ex10_1_lqr_motion(duration: float = 100.0, dt: float = 1e-3, sample_time: float = 0.01,
                      model: str | Path = MODEL) -> dict[str, Any]:
    """Rotor speed and torque command of the dissertation's Ex. 10.1 LQR run.

    The SDOF structure + TMD (Ex. 4.1) with the actuator of Ex. 10.1 (the model file),
    linearised at rest on its mechanical states ``[zs, zd, zs', zd']`` in the file's units
    (kip, in, torque in kip·in); LQR Q = diag(2000, 1, 1, 1), R = 0.1 in those units; wind
    ``9.75 (3 sin t + 7 sin 2t + 5 sin 3t + 4 sin 4t)`` kip on the floor, sampled at the
    middle of each step of ``dt``, for ``duration``; the torque is held over
    ``sample_time``; exact zero-order-hold steps.

    Returns
    -------
    dict with ``t`` [s], ``torque`` [N·m], ``omega`` [rad/s], ``K`` (the gain, file units),
    ``zs_peak`` [in], ``stroke_peak`` [in], ``torque_peak`` [kip·in], ``ratio`` [rad/m].
    """
    m = load_model(model)
    plant = build_plant(m)
    lin = mechanical(linearize(plant))
    sx = np.asarray(plant.measured_state_scale, float)  # SI per file unit
    su = np.asarray(plant.input_scale, float)
    iw = plant.disturbance_names.index(f"{m.stories[0].name}.wind")
    sw = float(plant.disturbance_scale[iw])
    A = lin.A * sx[None, :] / sx[:, None]
    Bu = lin.B * su[None, :] / sx[:, None]
    Bw = lin.H[:, [iw]] * sw / sx[:, None]
    K, _, _ = lqr(A, Bu, np.diag([2000.0, 1, 1, 1]), 0.1)
    gain = K.ravel()
    Ad, Bd = zoh(A, np.hstack([Bu, Bw]), dt)  # (u, f) held over dt
    N = int(round(duration / dt))
    hold = max(1, int(round(sample_time / dt)))
    t = np.arange(N) * dt
    tm = t + 0.5 * dt  # wind sampled at each step's middle
    f = 9.75 * (3 * np.sin(tm) + 7 * np.sin(2 * tm) + 5 * np.sin(3 * tm) + 4 * np.sin(4 * tm))
    Bdu, Bdf = Bd[:, 0], Bd[:, 1]
    x = np.zeros(4)
    xs = np.empty((N, 4))
    us = np.empty(N)
    u = 0.0
    for k in range(N):
        if k % hold == 0:
            u = -gain @ x
        xs[k] = x
        us[k] = u
        x = Ad @ x + Bdu * u + Bdf * f[k]
    ratio = m.dampers[0].actuator.ratio
    return {"t": t, "torque": us * su[0], "omega": ratio * sx[3] * xs[:, 3], "K": gain,
            "zs_peak": float(np.abs(xs[:, 0]).max()),
            "stroke_peak": float(np.abs(xs[:, 1]).max()),
            "torque_peak": float(np.abs(us).max()), "ratio": ratio}


def read_settings(path: str | Path, duration: float | None = None) -> dict[str, Any]:
    """The study file's settings (electrical bare numbers SI), with drive and stores built."""
    units = UnitSystem()
    t = Table(read_toml(path), path, "", units)
    machine = BLDCMachine.from_table(t.raw("machine"), units, t.file, "machine")
    storage = t.raw("storage")
    cfg = {
        "name": t.string("name"),
        "duration": t.quantity("duration", "time", positive=True),
        "dt": t.quantity("dt", "time", positive=True),
        "sample_time": t.quantity("sample_time", "time", positive=True),
        "drive": TorqueDrive.from_table(t.raw("drive"), machine, units, t.file, "drive"),
        "store": store_from_table(storage, units, t.file, "storage"),
        "protected_store": store_from_table(
            {**storage, "voltage_max": t.raw("protected_voltage_max")}, units, t.file,
            "storage"),
    }
    t.finish()
    if duration is not None:
        cfg["duration"] = float(duration)
    return cfg


def run(cfg: dict[str, Any], out: Path) -> list[dict[str, Any]]:
    """Run the Ex. 10.7 variants; write figures and tables into ``out``; return the rows."""
    out.mkdir(parents=True, exist_ok=True)
    drive, store, vmax = cfg["drive"], cfg["store"], cfg["protected_store"]
    mc = drive.machine
    dur, dt = cfg["duration"], cfg["dt"]
    mot = ex10_1_lqr_motion(dur, dt, cfg["sample_time"])
    motion = PrescribedMotion.from_samples(mot["t"], mot["omega"])
    command = (mot["t"], mot["torque"])
    v0 = float(store.open_circuit_voltage(store.initial_state()))
    lossless = TorqueDrive(BLDCMachine(Rs=1e-9, Ls=mc.Ls, Kb=mc.Kb, poles=mc.poles,
                                       rated_power=mc.rated_power, voltage=mc.voltage),
                           drive.control)
    variants = [
        ("the dissertation's assumption: lossless, Te = Te*", lossless, store, False, math.inf),
        ("copper loss, no voltage limit", drive, store, False, None),
        ("copper loss, link-voltage limit", drive, store, True, None),
        (f"copper loss, over-voltage protection at {vmax.voltage_max:g} V", drive, vmax,
         False, None),
    ]
    rows, results = [], {}
    for label, dr, st, vl, bw in variants:
        am = AveragedModel(dr, st, voltage_limit=vl, bandwidth=bw)
        t0 = time.perf_counter()
        r = am.simulate(dur, command, motion, dt=dt)
        el = time.perf_counter() - t0
        results[label] = r
        v, i = r.outputs["v_dc"], r.outputs["i_dc"]
        e = r.energy
        te_err = r.outputs["torque"] - np.interp(r.t[1:], mot["t"], mot["torque"])
        rows.append({"variant": label, "V_min [V]": float(v.min()), "V_max [V]": float(v.max()),
                     "time above base speed [%]": float(np.mean(
                         2 * mc.Kb * mc.pole_pairs * np.abs(r.omega_m) > v) * 100),
                     "ripple p-p [% of V0]": float((v.max() - v.min()) / v0 * 100),
                     "i_dc min [A]": float(i.min()), "i_dc max [A]": float(i.max()),
                     "max |Te-Te*| [N·m]": float(np.abs(te_err).max()),
                     "W_mech [kJ]": e.mechanical / 1e3, "E_cu [kJ]": e.copper / 1e3,
                     "E_dc [kJ]": e.dc / 1e3, "store loss [kJ]": e.store_loss / 1e3,
                     "store change [kJ]": e.store_change / 1e3,
                     "balance residual [J]": e.residual(), "run [s]": el})
    plot(results, mot, out)
    head = (f"# {cfg['name']}\n\nProxy motion: Ex. 10.1 LQR run, gain K = "
            f"{np.array2string(mot['K'], precision=4)}, zs peak {mot['zs_peak']:.4f} in, "
            f"stroke peak {mot['stroke_peak']:.3f} in, torque peak {mot['torque_peak']:.4f} "
            f"kip·in (dissertation Table 10.1: 0.9114, 21.444, 3.3567); peak speed "
            f"{np.abs(mot['omega']).max():.0f} rad/s.  The dissertation reports about 15 % "
            f"peak-to-peak ripple with its sliding-mode controller.\n\n")
    (out / "ex10_7_table.md").write_text(head + records_table(rows) + "\n", encoding="utf-8")
    (out / "ex10_7_table.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return rows


def plot(results: dict, mot: dict, out: Path) -> None:
    """Figs. 10.38-10.39 (the dissertation's assumption and copper loss) and the variants."""
    for fig_name, key, ylabel, title in (
            ("fig10_38_line_current.png", "i_dc", "line current [A]",
             "Fig. 10.38: line current (Ex. 10.1 LQR motion)"),
            ("fig10_39_terminal_voltage.png", "v_dc", "terminal voltage [V]",
             "Fig. 10.39: terminal voltage, 0.1 Ω source")):
        fig = new_figure((7, 3.8))
        ax = fig.add_subplot()
        for label, r in list(results.items())[:2]:
            ax.plot(r.t[1:], r.outputs[key], lw=0.6, label=label)
        ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        save_figure(fig, out / fig_name)
    fig = new_figure((7, 5.5))
    axs = fig.subplots(2, 1, sharex=True)
    for label, r in list(results.items())[1:]:
        axs[0].plot(r.t[1:], r.outputs["torque"], lw=0.5, label=label)
        axs[1].plot(r.t[1:], r.outputs["v_dc"], lw=0.5, label=label)
    axs[0].plot(mot["t"], mot["torque"], "k", lw=0.4, label="Te* (LQR)")
    axs[0].set(ylabel="Te [N·m]", title="Ex. 10.7 variants")
    axs[1].set(xlabel="time [s]", ylabel="terminal voltage [V]")
    axs[0].legend(fontsize=6)
    save_figure(fig, out / "ex10_7_variants.png")


def main(argv: list[str] | None = None) -> int:
    """Command line of the script; exit status as ``reatool``'s (2 on bad input)."""
    ap = ArgumentParser(prog="ex10_7_terminal_voltage.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/ex10_7", help="output directory (default out/ex10_7)")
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
