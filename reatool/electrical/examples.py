"""The seed's electrical examples as runnable studies (Ex. 10.6 and Ex. 10.7).

``python -m reatool.electrical.examples ex10_6 --out DIR [--study FILE]`` writes the
figures (PNG) and a small table (Markdown and JSON).  The built-in study settings are the
ones in ``studies/electrical/<name>.toml``; ``--study`` runs another file of the same form.

Ex. 10.6 (Figs. 10.35-10.37): the 50 kW, 500 V machine (Rs = 0.11 Ω, Ls = 50 µH,
Kb = 0.24588 V·s/rad), 25 kHz PWM, a torque command over 20 ms.  The seed's command
waveform and rotor position cannot be read from the OCR'd figure; the study uses a
±50 N·m square wave (period 10 ms) and a rotor held at electrical angle 0, where phase a's
emf ramps through zero and its current command is zero for either sign of the torque (the
seed: "the phase current in phase a remains zero due to the rotor position").  The pole
number is not given; 2 is assumed.  A second case turns the rotor at 300 rad/s
(commutations, motoring and regeneration), and the averaged model runs the same windows.

Ex. 10.7 (Figs. 10.38-10.39): the seed drives the actuator with the Ex. 10.1 sliding-mode
controller and a source of 0.1 Ω.  ``ex10_7_sliding`` runs exactly that, with the averaged
electrical model in the closed loop (``studies/ex10_7_sliding.toml``, a regular study;
also ``reatool run``), beside the seed's assumptions.  ``ex10_7`` (the earlier, open-loop
variant) prescribes the rotor motion and torque of the Ex. 10.1
*LQR* run (SDOF + TMD + actuator built here by hand; its gain reproduces the checked anchor
K = [-108.2373, 3.1268, 82.6489, 4.9192] and Table 10.1's LQR peaks), and reports the
terminal-voltage ripple with the seed's assumption (lossless, torque = command), with the
copper loss, and with the link-voltage limit.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from reatool.electrical.averaged import AveragedModel
from reatool.electrical.drive import TorqueDrive
from reatool.electrical.machine import BLDCMachine, emf_shape
from reatool.electrical.motion import PrescribedMotion
from reatool.electrical.storage import store_from_table
from reatool.electrical.switching import SwitchingModel
from reatool.errors import ComputationError, InputError
from reatool.units import UnitSystem

__all__ = ["EX10_6", "EX10_7", "run_ex10_6", "run_ex10_7", "ex10_1_lqr_motion",
           "run_ex10_7_sliding", "EX10_7_SLIDING", "main"]

_MACHINE = {"rated_power": "50 kW", "voltage": "500 V", "Rs": "0.11 ohm", "Ls": "50 uH",
            "Kb": "0.24588 V*s/rad", "poles": 2}

EX10_6: dict[str, Any] = {
    "name": "Ex. 10.6: torque drive of the PM brushless DC machine",
    "duration": 0.02,
    "machine": dict(_MACHINE),
    "drive": {"control": "pwm", "switching_frequency": "25 kHz"},
    "storage": {"kind": "source", "voltage": "500 V"},
    "command": {"kind": "square", "amplitude": 50.0, "period": 0.01},
    "cases": [{"name": "standstill", "speed": 0.0, "angle": 0.0},
              {"name": "300 rad/s", "speed": 300.0, "angle": 0.0}],
    "hysteresis_band": 10.0,
    "averaged_dt": 1e-6,
}
"""Built-in settings of the Ex. 10.6 study (as ``studies/electrical/ex10_6.toml``)."""

EX10_7: dict[str, Any] = {
    "name": "Ex. 10.7: terminal voltage of a source with 0.1 ohm",
    "duration": 100.0,
    "machine": dict(_MACHINE),
    "drive": {"control": "pwm", "switching_frequency": "25 kHz"},
    "storage": {"kind": "source", "voltage": "500 V", "resistance": "0.1 ohm"},
    "dt": 1e-3,
    "sample_time": 0.01,
    "protected_voltage_max": "520 V",
}
"""Built-in settings of the Ex. 10.7 study (as ``studies/electrical/ex10_7.toml``)."""

_KIP_IN = 4448.2216152605 * 0.0254  # N·m per kip·in


# -- shared -------------------------------------------------------------------------------
def _drive(cfg: dict, file: str | None) -> tuple[TorqueDrive, Any]:
    units = UnitSystem()
    mc = BLDCMachine.from_table(cfg["machine"], units, file, "machine")
    drive = TorqueDrive.from_table(cfg["drive"], mc, units, file, "drive")
    store = store_from_table(cfg["storage"], units, file, "storage")
    return drive, store


def _square(amplitude: float, period: float):
    return lambda t: np.where((np.asarray(t) % period) < 0.5 * period, amplitude, -amplitude)


def _command(cfg: dict, file: str | None):
    c = cfg["command"]
    if c.get("kind") == "square":
        return _square(float(c["amplitude"]), float(c["period"]))
    if c.get("kind") == "steps":
        return (np.asarray(c["times"], float), np.asarray(c["values"], float))
    raise InputError("command.kind must be \"square\" or \"steps\"", file, "command.kind")


def _settled(t: np.ndarray, cmd: np.ndarray, theta_e: np.ndarray, after: float) -> np.ndarray:
    """Samples at least ``after`` seconds past a command step or a commutation."""
    sector = np.floor(((theta_e - np.pi / 6) % (2 * np.pi)) / (np.pi / 3))
    change = np.concatenate([[True], (np.diff(cmd) != 0) | (np.diff(sector) != 0)])
    last = np.maximum.accumulate(np.where(change, t, -np.inf))
    return t - last >= after


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _md_table(rows: list[dict], cols: list[str]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(out) + "\n"


# -- Ex. 10.6 -----------------------------------------------------------------------------
def run_ex10_6(out: Path, cfg: dict | None = None, file: str | None = None) -> dict:
    """Run the Ex. 10.6 study; write figures and tables into ``out``; return the table."""
    cfg = copy.deepcopy(EX10_6 if cfg is None else cfg)
    out.mkdir(parents=True, exist_ok=True)
    drive, store = _drive(cfg, file)
    mc = drive.machine
    cmd = _command(cfg, file)
    dur = float(cfg["duration"])
    plt = _plt()
    rows = []
    runs = {}
    for case in cfg["cases"]:
        motion = PrescribedMotion.constant_speed(float(case["speed"]), float(case["angle"]))
        sm = SwitchingModel(drive, store)
        r = sm.simulate(dur, cmd, motion)  # compiles on first use
        t0 = time.perf_counter()
        r = sm.simulate(dur, cmd, motion)
        t_sw = time.perf_counter() - t0
        am = AveragedModel(drive, store)
        a = am.simulate(dur, cmd, motion, dt=float(cfg["averaged_dt"]))
        runs[case["name"]] = (r, a)
        ok = _settled(r.t, r.torque_reference, r.theta_e, 0.5e-3)
        err = (r.torque - r.torque_reference)[ok]
        e_sw, e_av = r.energy, a.energy
        gross = abs(e_sw.mechanical) + e_sw.copper + abs(e_sw.dc)
        # closed-form PWM torque ripple at standstill (two phases, D = 2 Rs I / V_dc)
        vdc = float(store.open_circuit_voltage(store.initial_state()))
        i_amp = float(cfg["command"].get("amplitude", 0.0)) / mc.torque_constant
        d = (2 * mc.Rs * i_amp + 2 * mc.Kb * mc.pole_pairs * float(case["speed"])) / vdc
        th = drive.control.sample_time if hasattr(drive.control, "sample_time") else math.nan
        ripple_cf = mc.pole_pairs * mc.Kb * vdc * d * (1 - d) * th / mc.Ls
        rows.append({
            "case": case["name"], "control": type(drive.control).__name__,
            "settled |Te-Te*| max [N·m]": float(np.abs(err).max()),
            "settled Te-Te* mean [N·m]": float(err.mean()),
            "settled Te-Te* rms [N·m]": float(err.std()),
            "ripple p-p [N·m]": float(err.max() - err.min()),
            "ripple p-p expected [N·m]": float(ripple_cf),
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
    from reatool.electrical.drive import HysteresisControl

    first = cfg["cases"][0]
    hd = TorqueDrive(mc, HysteresisControl(float(cfg["hysteresis_band"])))
    hm = SwitchingModel(hd, store)
    motion = PrescribedMotion.constant_speed(float(first["speed"]), float(first["angle"]))
    rh = hm.simulate(dur, cmd, motion)
    ok = _settled(rh.t, rh.torque_reference, rh.theta_e, 0.5e-3)
    err = (rh.torque - rh.torque_reference)[ok]
    f = np.abs(emf_shape(rh.theta_e[ok])).sum(axis=1)
    band_t = mc.pole_pairs * mc.Kb * f * 2 * hd.control.band
    rows.append({"case": first["name"] + f", band ±{hd.control.band:g} A",
                 "control": "HysteresisControl",
                 "settled |Te-Te*| max [N·m]": float(np.abs(err).max()),
                 "settled Te-Te* mean [N·m]": float(err.mean()),
                 "settled Te-Te* rms [N·m]": float(err.std()),
                 "ripple p-p [N·m]": float(err.max() - err.min()),
                 "ripple p-p expected [N·m]": float(2 * band_t.max()),
                 "f_sw [kHz]": float(rh.switching_frequency().mean() / 1e3),
                 "E_dc sw [J]": rh.energy.dc, "E_cu sw [J]": rh.energy.copper,
                 "W_mech sw [J]": rh.energy.mechanical,
                 "balance residual [J]": rh.energy.residual()})

    # figures 10.35-10.37 (first case), and the moving-rotor case
    name0 = cfg["cases"][0]["name"]
    r, a = runs[name0]
    ms = 1e3
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(r.t * ms, r.torque_command, lw=1.2)
    ax.set(xlabel="time [ms]", ylabel="Te* [N·m]", title="Fig. 10.35: torque command")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig10_35_torque_command.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(r.t * ms, r.torque, lw=0.4, label="switching model (25 kHz PWM)")
    ax.plot(a.t * ms, a.torque, lw=1.0, label="averaged model")
    ax.set(xlabel="time [ms]", ylabel="Te [N·m]", title="Fig. 10.36: electromagnetic torque")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig10_36_electromagnetic_torque.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for k, ph in enumerate("abc"):
        ax.plot(r.t * ms, r.currents[:, k], lw=0.5, label=f"i_{ph}s")
    ax.set(xlabel="time [ms]", ylabel="current [A]", title="Fig. 10.37: phase currents")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig10_37_phase_currents.png", dpi=120)
    plt.close(fig)
    for case in cfg["cases"][1:]:
        r, a = runs[case["name"]]
        fig, axs = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        axs[0].plot(r.t * ms, r.torque, lw=0.4, label="Te (switching)")
        axs[0].plot(r.t * ms, r.torque_command, lw=1.0, label="Te*")
        axs[0].plot(a.t * ms, a.torque, lw=1.0, label="Te (averaged)")
        axs[0].set(ylabel="torque [N·m]", title=f"Ex. 10.6 at {case['name']}")
        axs[0].legend(fontsize=8)
        for k, ph in enumerate("abc"):
            axs[1].plot(r.t * ms, r.currents[:, k], lw=0.5, label=f"i_{ph}s")
        axs[1].set(xlabel="time [ms]", ylabel="current [A]")
        axs[1].legend(fontsize=8)
        fig.tight_layout()
        slug = case["name"].replace(" ", "_").replace("/", "_per_")
        fig.savefig(out / f"ex10_6_{slug}.png", dpi=120)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(rh.t * ms, rh.torque, lw=0.3, label=f"hysteresis ±{hd.control.band:g} A")
    ax.plot(rh.t * ms, rh.torque_command, lw=1.0, label="Te*")
    ax.set(xlabel="time [ms]", ylabel="Te [N·m]", title="Ex. 10.6 with hysteresis control")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "ex10_6_hysteresis.png", dpi=120)
    plt.close(fig)

    cols = list(rows[0].keys())
    notes = ("\n\"Settled\": samples at least 0.5 ms after a command step or a commutation.  "
             "Expected ripple: PWM, the closed form (P/2) Kb V D(1-D) (T/2)/Ls of the "
             "conducting pair (D = (2 Rs I + 2 E)/V, T the carrier period, idle phase neglected); "
             "hysteresis, the bound ±(P/2) Kb Σ|f_k| 2·band (independent comparators on a "
             "floating neutral let a current error reach twice the band).  \"gross\" = "
             "|W_mech| + E_cu + |E_dc| of the switching run.\n")
    text = f"# {cfg['name']}\n\n" + _md_table(rows, cols) + notes
    (out / "ex10_6_table.md").write_text(text, encoding="utf-8")
    (out / "ex10_6_table.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return {"rows": rows}


# -- Ex. 10.7 -----------------------------------------------------------------------------
def ex10_1_lqr_motion(duration: float = 100.0, dt: float = 1e-3, sample_time: float = 0.01
                      ) -> dict[str, np.ndarray]:
    """Rotor speed and torque command of the seed's Ex. 10.1 LQR run (SI).

    SDOF structure + TMD (Ex. 4.1, kips and inches) with the actuator of Ex. 10.1
    (J = 0.1 kg·m², B = 5.34e-4 N·m·s/rad, pitch 3.3 mm, efficiency 1) and LQR
    Q = diag(2000, 1, 1, 1), R = 0.1 on ``[zs, zd, zs', zd']`` with torque input in kip·in;
    wind ``9.75 (3 sin t + 7 sin 2t + 5 sin 3t + 4 sin 4t)`` kip for ``duration``; the
    torque is held over ``sample_time``.  Built here (not from the plant) so the
    electrical study runs standalone.

    Returns
    -------
    dict with ``t`` [s], ``torque`` [N·m], ``omega`` [rad/s], ``K`` (the gain, file units),
    ``zs_peak`` [in], ``stroke_peak`` [in], ``torque_peak`` [kip·in], ``ratio`` [rad/m].
    """
    import scipy.linalg as sla

    ms, cs, ks = 104.0, 2.08, 104.0
    md, cd, kd = 2.08, 0.137, 1.73
    J = 0.1 / _KIP_IN
    B = 5.34e-4 / _KIP_IN
    n = 2 * np.pi / (3.3e-3 / 0.0254)  # rad/in
    Jn2, Bn2 = J * n * n, B * n * n
    M = np.array([[ms, -Jn2], [md, md + Jn2]])
    C = np.array([[cs, -(cd + Bn2)], [0.0, cd + Bn2]])
    K = np.array([[ks, -kd], [0.0, kd]])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    Bu = np.concatenate([np.zeros(2), Mi @ np.array([-n, n])])[:, None]
    Bw = np.concatenate([np.zeros(2), Mi @ np.array([1.0, 0.0])])[:, None]
    Q = np.diag([2000.0, 1, 1, 1])
    P = sla.solve_continuous_are(A, Bu, Q, np.array([[0.1]]))
    gain = (Bu.T @ P / 0.1).ravel()
    N = int(round(duration / dt))
    hold = max(1, int(round(sample_time / dt)))
    # exact ZOH step for (u, f) held over dt
    big = np.zeros((6, 6))
    big[:4, :4] = A * dt
    big[:4, 4:] = np.hstack([Bu, Bw]) * dt
    E = sla.expm(big)
    Ad, Bd = E[:4, :4], E[:4, 4:]
    x = np.zeros(4)
    t = np.arange(N) * dt
    tm = t + 0.5 * dt  # wind sampled at each step's middle
    f = 9.75 * (3 * np.sin(tm) + 7 * np.sin(2 * tm) + 5 * np.sin(3 * tm) + 4 * np.sin(4 * tm))
    Bdu, Bdf = Bd[:, 0], Bd[:, 1]
    xs = np.empty((N, 4))
    us = np.empty(N)
    u = 0.0
    for k in range(N):
        if k % hold == 0:
            u = -gain @ x
        xs[k] = x
        us[k] = u
        x = Ad @ x + Bdu * u + Bdf * f[k]
    return {"t": t, "torque": us * _KIP_IN, "omega": n * xs[:, 3], "K": gain,
            "zs_peak": float(np.abs(xs[:, 0]).max()),
            "stroke_peak": float(np.abs(xs[:, 1]).max()),
            "torque_peak": float(np.abs(us).max()), "ratio": n / 0.0254}


def run_ex10_7(out: Path, cfg: dict | None = None, file: str | None = None) -> dict:
    """Run the Ex. 10.7 study; write figures and tables into ``out``; return the table."""
    cfg = copy.deepcopy(EX10_7 if cfg is None else cfg)
    out.mkdir(parents=True, exist_ok=True)
    drive, store = _drive(cfg, file)
    mc = drive.machine
    dur, dt = float(cfg["duration"]), float(cfg["dt"])
    mot = ex10_1_lqr_motion(dur, dt, float(cfg["sample_time"]))
    motion = PrescribedMotion.from_samples(mot["t"], mot["omega"])
    command = (mot["t"], mot["torque"])
    v0 = float(store.open_circuit_voltage(store.initial_state()))
    lossless = TorqueDrive(BLDCMachine(Rs=1e-9, Ls=mc.Ls, Kb=mc.Kb, poles=mc.poles,
                                       rated_power=mc.rated_power, voltage=mc.voltage),
                           drive.control)
    vmax = store_from_table({**cfg["storage"], "voltage_max": cfg["protected_voltage_max"]},
                            UnitSystem(), file, "storage")
    variants = [
        ("seed's assumption: lossless, Te = Te*", lossless, store, False, math.inf),
        ("copper loss, no voltage limit", drive, store, False, None),
        ("copper loss, link-voltage limit", drive, store, True, None),
        (f"copper loss, over-voltage protection at {vmax.voltage_max:g} V", drive, vmax,
         False, None),
    ]
    rows = []
    results = {}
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
    plt = _plt()
    for fig_name, key, ylabel, title in (
            ("fig10_38_line_current.png", "i_dc", "line current [A]",
             "Fig. 10.38: line current (Ex. 10.1 LQR motion)"),
            ("fig10_39_terminal_voltage.png", "v_dc", "terminal voltage [V]",
             "Fig. 10.39: terminal voltage, 0.1 Ω source")):
        fig, ax = plt.subplots(figsize=(7, 3.8))
        for label, r in list(results.items())[:2]:
            ax.plot(r.t[1:], r.outputs[key], lw=0.6, label=label)
        ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / fig_name, dpi=120)
        plt.close(fig)
    fig, axs = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for label, r in list(results.items())[1:]:
        axs[0].plot(r.t[1:], r.outputs["torque"], lw=0.5, label=label)
        axs[1].plot(r.t[1:], r.outputs["v_dc"], lw=0.5, label=label)
    axs[0].plot(mot["t"], mot["torque"], "k", lw=0.4, label="Te* (LQR)")
    axs[0].set(ylabel="Te [N·m]", title="Ex. 10.7 variants")
    axs[1].set(xlabel="time [s]", ylabel="terminal voltage [V]")
    axs[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "ex10_7_variants.png", dpi=120)
    plt.close(fig)
    head = (f"# {cfg['name']}\n\nProxy motion: Ex. 10.1 LQR run, gain K = "
            f"{np.array2string(mot['K'], precision=4)}, zs peak {mot['zs_peak']:.4f} in, "
            f"stroke peak {mot['stroke_peak']:.3f} in, torque peak {mot['torque_peak']:.4f} "
            f"kip·in (seed Table 10.1: 0.9114, 21.444, 3.3567); peak speed "
            f"{np.abs(mot['omega']).max():.0f} rad/s.  The seed reports about 15 % "
            f"peak-to-peak ripple with its sliding-mode controller.\n\n")
    (out / "ex10_7_table.md").write_text(head + _md_table(rows, list(rows[0].keys())),
                                         encoding="utf-8")
    (out / "ex10_7_table.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return {"rows": rows, "motion": {k: mot[k] for k in ("zs_peak", "stroke_peak",
                                                         "torque_peak")}}


# -- Ex. 10.7 in the closed loop ----------------------------------------------------------
EX10_7_SLIDING = Path(__file__).resolve().parents[2] / "studies" / "ex10_7_sliding.toml"
"""The coupled Ex. 10.7 study (sliding mode in the loop with the averaged model)."""


def run_ex10_7_sliding(out: Path, study: str | Path | None = None) -> dict:
    """Ex. 10.7 with the seed's sliding-mode controller in the loop (a study file).

    Runs every controller of the study (default ``studies/ex10_7_sliding.toml``) with the
    study's electrical model, and each once more with the seed's assumptions (lossless
    machine, torque = command, no link-voltage limit; the same 0.1 Ω source); writes the
    line current and terminal voltage (Figs. 10.38-10.39) and a table.
    """
    import dataclasses

    from reatool.simulate import simulate
    from reatool.study import load_study, run_study

    st = load_study(study or EX10_7_SLIDING)
    if not st.electrical.coupled:
        raise InputError("the study needs fidelity = \"averaged\" and a machine",
                         st.path, "electrical.fidelity")
    out.mkdir(parents=True, exist_ok=True)
    rows, curves = [], {}
    runs = run_study(st)
    for r in runs:
        for label, hists, res in (("coupled", r.electrical_histories, r.result),):
            curves[(r.name, label)] = (res, hists)
        seed_models = {}
        for name, m in st.electrical.models().items():
            mc = m.drive.machine
            lossless = dataclasses.replace(m.drive, machine=dataclasses.replace(mc, Rs=1e-9))
            seed_models[name] = AveragedModel(lossless, m.store, bandwidth=math.inf,
                                              voltage_limit=False, ripple_loss=False)
        st2 = load_study(st.path)
        seed = simulate(st2.plant, st2.controller(r.name), st2.excitations, st2.options,
                        electrical=seed_models, nonlinear=st2.nonlinear)
        curves[(r.name, "seed's assumptions")] = (seed, seed.electrical)
    inch = 0.0254
    for (cname, label), (res, hists) in curves.items():
        for dname, h in hists.items():
            s = h.summary()
            rows.append({"controller": cname, "electrical model": label,
                         "floor1.disp peak [in]": float(np.abs(res.output(
                             f"{st.model.stories[0].name}.disp")).max() / inch),
                         "stroke peak [in]": float(np.abs(res.output(
                             f"{dname}.stroke")).max() / inch),
                         "Te* peak [N·m]": float(np.abs(h.torque_command).max()),
                         "Te peak [N·m]": float(np.abs(h.torque_applied).max()),
                         "i_dc min [A]": s["i_dc_min"], "i_dc max [A]": s["i_dc_max"],
                         "V_t min [V]": s["v_dc_min"], "V_t max [V]": s["v_dc_max"],
                         "ripple p-p [%]": 100 * s["ripple_pp"],
                         "W_mech [kJ]": s["mechanical"] / 1e3,
                         "E_cu [kJ]": s["copper"] / 1e3,
                         "out/in of source [kJ]": f"{s['store_out'] / 1e3:.4g} / "
                                                  f"{s['store_in'] / 1e3:.4g}"})
    plt = _plt()
    for fig_name, key, ylabel, title in (
            ("fig10_38_line_current_sm.png", "i_dc", "line current [A]",
             "Fig. 10.38: line current, sliding mode in the loop"),
            ("fig10_39_terminal_voltage_sm.png", "v_dc", "terminal voltage [V]",
             "Fig. 10.39: terminal voltage, 0.1 Ω source, sliding mode in the loop")):
        fig, ax = plt.subplots(figsize=(7, 3.8))
        for (cname, label), (res, hists) in curves.items():
            if cname != runs[0].name:
                continue
            for h in hists.values():
                ax.plot(res.t, h.outputs[key], lw=0.5, label=f"{cname}, {label}")
        ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / fig_name, dpi=120)
        plt.close(fig)
    head = (f"# {st.name}\n\nThe seed reports about 15 % peak-to-peak terminal-voltage "
            "ripple (Fig. 10.39) with its sliding-mode controller.\n\n")
    (out / "ex10_7_sliding_table.md").write_text(head + _md_table(rows, list(rows[0].keys())),
                                                 encoding="utf-8")
    (out / "ex10_7_sliding_table.json").write_text(json.dumps(rows, indent=1),
                                                   encoding="utf-8")
    return {"rows": rows}


# -- command line -------------------------------------------------------------------------
_RUNNERS = {"ex10_6": (run_ex10_6, EX10_6), "ex10_7": (run_ex10_7, EX10_7),
            "ex10_7_sliding": (None, None)}


def load_study(path: str | Path, defaults: dict) -> dict:
    """Read a study TOML; keys missing from it take the built-in ``defaults``."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("file not found", p) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"TOML syntax error: {exc}", p) from None
    for k in data:
        if k not in defaults:
            raise InputError(f"unknown key (accepted: {', '.join(defaults)})", p, k)
    return {**copy.deepcopy(defaults), **data}


def main(argv: list[str] | None = None) -> int:
    """``python -m reatool.electrical.examples NAME --out DIR [--study FILE]``."""
    ap = argparse.ArgumentParser(prog="python -m reatool.electrical.examples",
                                 description="Run the seed's electrical examples.")
    ap.add_argument("name", choices=sorted(_RUNNERS))
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--study", help="study TOML (default: the built-in settings)")
    ap.add_argument("--duration", type=float, help="override the study's duration [s]")
    args = ap.parse_args(argv)
    run, defaults = _RUNNERS[args.name]
    try:
        if run is None:  # a regular study file (reatool.study), run coupled
            if args.duration is not None:
                raise InputError("--duration: set duration in the study file", None,
                                 "--duration")
            res = run_ex10_7_sliding(Path(args.out), args.study)
            for row in res["rows"]:
                print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                                  for k, v in row.items()}))
            return 0
        cfg = load_study(args.study, defaults) if args.study else copy.deepcopy(defaults)
        if args.duration is not None:
            cfg["duration"] = args.duration
        res = run(Path(args.out), cfg, args.study)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ComputationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for row in res["rows"]:
        print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                          for k, v in row.items()}))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
