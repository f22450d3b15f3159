"""The electrical model inside the mechanical closed loop (reatool.simulation.electrical).

Anchors: the ideal-actuator engine run (`reatool.simulation.simulate`) for a lossless,
very fast drive; the plant's own integrated actuator work; the store's energy from its
state of charge by the closed form ``Q (V_e s + (V_f - V_e) s²/2)`` written here; copper
and store losses re-summed from the time histories (``2 Rs (Te/kt)²``, ``R i²`` with
``i = -Q Δs/Δt``); the SOC range [0, 1] under a demand that overdraws the store.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_example

from reatool.cli import main
from reatool.electrical import AveragedModel, BLDCMachine, PWMControl, TorqueDrive
from reatool.electrical.storage import Battery, Supercapacitor, VoltageSource
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions
from reatool.study import load_study, run_study

ROOT = Path(__file__).resolve().parents[1]
EX10_1 = ROOT / "studies" / "ex10_1_rea.toml"
MODEL = (ROOT / "models" / "sdof_tmd_rea.toml").as_posix()
RS, LS, KB = 0.11, 50e-6, 0.24588
MC = BLDCMachine(Rs=RS, Ls=LS, Kb=KB, poles=2, rated_power=50e3, voltage=500.0)
KT = 2 * KB  # P Kb, two phases conducting


@pytest.fixture(scope="module")
def study():
    return load_study(EX10_1)


def _options(duration=10.0):
    return RunOptions(duration=duration, dt=0.01, sample_time=0.01)


def _run(study, model, controller="LQ", duration=10.0, path="auto"):
    return simulate(study.plant, study.controller(controller), study.excitations,
                    _options(duration), electrical={"tmd": model},
                    nonlinear=study.nonlinear, path=path)


def test_fast_lossless_drive_equals_the_ideal_actuator(study):
    ideal = simulate(study.plant, study.controller("LQ"), study.excitations, _options(),
                     nonlinear=False)
    lossless = TorqueDrive(BLDCMachine(Rs=1e-9, Ls=LS, Kb=KB, poles=2), PWMControl(25e3))
    scale = np.abs(ideal.x).max(axis=0)
    # infinite bandwidth: the torque is the command, the runs agree to round-off
    inf = _run(study, AveragedModel(lossless, VoltageSource(500.0), bandwidth=math.inf,
                                    voltage_limit=False, ripple_loss=False))
    assert np.max(np.abs(inf.x - ideal.x) / scale) < 1e-12
    # 1e7 rad/s (time constant 0.1 us against dt = 10 ms): within 1e-6 of each state's peak
    # (measured 1.2e-8)
    fast = _run(study, AveragedModel(lossless, VoltageSource(500.0), bandwidth=1e7,
                                     voltage_limit=False, ripple_loss=False))
    assert np.max(np.abs(fast.x - ideal.x) / scale) < 1e-6
    np.testing.assert_allclose(fast.u, ideal.u, atol=1e-4 * np.abs(ideal.u).max())
    # the plant saw the electromagnetic torque; the commands were the ideal run's
    h = fast.electrical["tmd"]
    np.testing.assert_allclose(h.torque_command, ideal.u[:, 0], rtol=1e-4,
                               atol=1e-4 * np.abs(ideal.u).max())
    # lossless: the source delivered the mechanical work of the ideal run
    assert h.energy.copper < 1e-6 * abs(h.energy.mechanical)
    assert h.energy.mechanical == pytest.approx(ideal.work[-1, 2], rel=1e-4)
    mag = LS * (h.states[-1, 0] ** 2 - h.states[0, 0] ** 2) / KT ** 2
    assert h.energy.dc == pytest.approx(ideal.work[-1, 2] + mag, rel=1e-4)


def test_stepping_path_agrees_with_the_symbolic_one(study):
    model = AveragedModel(TorqueDrive(MC), VoltageSource(500.0, 0.1))
    a = _run(study, model, duration=2.0, path="symbolic")
    b = _run(study, model, duration=2.0, path="stepping")
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.electrical["tmd"].states, b.electrical["tmd"].states,
                               rtol=1e-9, atol=1e-6)


def test_energy_balance_extended_to_the_terminals(study):
    q, ve, vf, r = 2.0e4, 480.0, 520.0, 0.05
    bat = Battery(capacity=q, voltage_full=vf, voltage_empty=ve, resistance=r,
                  initial_soc=0.5)
    run = _run(study, AveragedModel(TorqueDrive(MC), bat, ripple_loss=False))
    res, h = run, run.electrical["tmd"]
    dt = res.dt
    soc = h.states[:, 1]
    assert 0.05 < soc.min() and soc.max() < 0.95  # no clamping, no curtailment by SOC
    # store energy from the SOC (closed form written here)
    e_store = q * (ve * soc + 0.5 * (vf - ve) * soc ** 2)
    drawn = e_store[0] - e_store[-1]
    # the plant's own actuator work (its integrated energy flow, Simpson per step)
    w_plant = res.work[-1, 2]
    # the torque the plant saw times the rotor's travel, from the output histories
    n = study.model.dampers[0].actuator.ratio
    stroke = np.append(res.output("tmd.stroke"), np.nan)
    stroke[-1] = res.output("tmd.stroke")[-1] + res.output("tmd.stroke_velocity")[-1] * dt
    w_travel = np.sum(res.u[:, 0] * n * np.diff(stroke)[:len(res.u)])
    # losses re-summed: copper 2 Rs (Te/kt)² with the applied (step-mean) torque, store
    # loss R i² with the current from the SOC's change
    copper = np.sum(2 * RS * (h.torque_applied / KT) ** 2) * dt
    i_store = -q * np.diff(soc) / dt
    store_loss = np.sum(r * i_store ** 2) * dt
    mag = LS * (h.states[-1, 0] ** 2 - h.states[0, 0] ** 2) / KT ** 2
    total = drawn
    scale = max(abs(drawn), copper, abs(w_plant))
    # the electrical account's mechanical term is the work the plant received
    assert h.energy.mechanical == pytest.approx(w_plant, rel=1e-6)
    assert w_travel == pytest.approx(w_plant, rel=2e-3)
    # terminals: energy out of the store = mechanical work + copper + store loss (+ magnetic)
    # (to 1e-3 of the largest term; measured 7e-6: the re-summed copper loss uses the
    # step-mean torque, the model integrates Te² through the current loop's lag)
    assert total == pytest.approx(w_plant + copper + store_loss + mag, abs=1e-3 * scale)
    # the model's own terms close to round-off
    assert abs(h.energy.residual()) < 1e-9 * h.energy.scale()
    # store side: the step's current is drawn at the step's starting open-circuit voltage
    # (explicit in the SOC over dt = 10 ms), so it closes to O(dt), here ~1e-5
    assert abs(h.energy.store_residual()) < 1e-4 * h.energy.scale()


@pytest.mark.parametrize("store", [
    Battery(capacity=50.0, voltage_full=500.0, voltage_empty=500.0, resistance=0.05,
            initial_soc=0.5),
    Supercapacitor(capacitance=0.5, voltage_max=520.0, voltage_min=300.0, resistance=0.01,
                   initial_voltage=450.0),
], ids=["battery", "supercapacitor"])
def test_overdrawn_store_stays_within_its_range(study, store):
    # LQ draws ~1 MJ over 10 s: far above the 25 kJ (battery) or 23 kJ (capacitor) stored
    run = _run(study, AveragedModel(TorqueDrive(MC), store))
    h = run.electrical["tmd"]
    soc = h.state_of_charge()
    assert np.all(np.isfinite(soc))
    assert soc.min() >= 0.0 and soc.max() <= 1.0
    assert soc.min() < 0.05  # it was emptied (the demand overdraws it)
    s = h.summary()
    assert s["curtailed_steps"] > 0
    if isinstance(store, Supercapacitor):
        assert np.all(h.states[:, 1] <= store.voltage_max + 1e-9)
        assert np.all(h.states[:, 1] >= store.voltage_min - 1e-9)
    # the controller's command was curtailed, not the mechanics broken
    assert np.all(np.isfinite(run.x))
    assert np.abs(h.torque_applied).max() <= np.abs(h.torque_command).max() + 1e-9


STUDY = f"""\
model = "{MODEL}"
hysteresis = false
nonlinear = false
duration = 2.0
dt = 0.01
sample_time = 0.01

[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"

[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1

[electrical]
fidelity = "averaged"

[electrical.tmd]
machine = {{ rated_power = "50 kW", voltage = "500 V", Rs = "0.11 ohm", Ls = "50 uH", \
Kb = "0.24588 V*s/rad" }}
storage = {{ kind = "battery", capacity = "100 A*h", voltage = "500 V", \
resistance = "0.05 ohm" }}
"""


def test_study_runs_report_an_electrical_object(tmp_path, capsys):
    p = tmp_path / "study.toml"
    p.write_text(STUDY)
    code = main(["run", str(p), "--json", "--no-plots", "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 0, err
    run = json.loads(out)["runs"][0]
    assert {"controller", "metrics", "energy", "energy_balance_residual"} <= set(run)
    e = run["electrical"]
    assert e["fidelity"] == "averaged"
    for k in ("copper", "converter", "store_in", "store_out", "soc_min", "soc_max"):
        assert e[k] is not None
    assert 0 < e["soc_min"] <= 0.5 <= e["soc_max"] < 1
    # terminals to structure: out of the battery = plant work + losses (+ magnetic), to
    # the battery's explicit charge update (1e-4)
    assert e["plant_actuator_work"] == pytest.approx(e["mechanical"], rel=1e-6)
    assert abs(e["terminal_balance_residual"]) < 1e-4
    # the energy left the 500 V, 100 A·h battery: its SOC fell by store_out - store_in
    q = 100 * 3600.0
    assert (e["store_out"] - e["store_in"]) == pytest.approx(
        (0.5 - e["dampers"]["tmd"]["soc_min"]) * q * 500, rel=0.5)
    # ideal studies keep their keys and gain an ideal account
    st = load_study(EX10_1)
    st.options = _options(1.0)
    r = run_study(st, controllers=["LQ"])[0].as_json()
    e = r["electrical"]
    assert e["fidelity"] == "ideal"
    assert e["copper"] == 0.0
    # the source delivers the actuator's gross drawn energy and takes back the recovered
    # (reatool.analysis.energy's metrics, from the power outputs)
    assert e["store_out"] == pytest.approx(r["energy"]["without_regen_peak"], rel=2e-3)
    assert e["store_in"] == pytest.approx(r["energy"]["recovered"], rel=2e-3)
    assert e["store_out"] - e["store_in"] == pytest.approx(e["mechanical"], rel=1e-9)


@pytest.mark.parametrize("replace,key", [
    ('fidelity = "averaged"', 'fidelity = "exact"'),
    ('Rs = "0.11 ohm"', 'Rs = "0.11 kg"'),
    ('resistance = "0.05 ohm" }}', 'resistance = "0.05 ohm", foo = 1 }}'),
    ('[electrical.tmd]', '[electrical.floor1]'),
])
def test_bad_electrical_tables_exit_2_with_one_line(tmp_path, capsys, replace, key):
    text = STUDY.replace(replace.replace("}}", "}"), key.replace("}}", "}"))
    assert text != STUDY
    p = tmp_path / "study.toml"
    p.write_text(text)
    code = main(["run", str(p), "--json", "--no-plots", "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "study.toml" in lines[0] and "electrical" in lines[0]


MODEL_TEXT = (ROOT / "models" / "sdof_tmd_rea.toml").read_text() + """
[damper.actuator.machine]
rated_power = "50 kW"
voltage = "500 V"
Rs = "0.11 ohm"
Ls = "50 uH"
Kb = "0.24588 V*s/rad"

[damper.actuator.drive]
control = "pwm"
switching_frequency = "25 kHz"

[damper.actuator.storage]
kind = "supercapacitor"
capacitance = "50 F"
voltage_max = "520 V"
voltage_min = "260 V"
"""


@pytest.mark.parametrize("replace,by,where", [
    ('switching_frequency = "25 kHz"', 'switching_frequency = "25 V"',
     "actuator.drive.switching_frequency"),
    ('capacitance = "50 F"', 'capacitance = "50 F"\nesr_ohm = 1', "actuator.storage.esr_ohm"),
    ('control = "pwm"', 'control = "pwm"\nband = 3', "actuator.drive.band"),
])
def test_bad_model_electrical_tables_exit_2_with_one_line(tmp_path, capsys, replace, by, where):
    good = tmp_path / "good.toml"
    good.write_text(MODEL_TEXT)
    assert main(["check", str(good)]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad.toml"
    bad.write_text(MODEL_TEXT.replace(replace, by))
    code = main(["check", str(bad)])
    _, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "bad.toml" in lines[0] and where in lines[0]


def test_switching_fidelity_replays_a_window_that_matches_the_averaged_model(tmp_path):
    """Below base speed (here |ω| < 140 rad/s, a tenth of the Ex. 4.1 wind) the PWM-resolved
    replay of the coupled run's 20 ms of largest link power gives the averaged model's
    energies within 1 % (measured 0.02 % on the DC energy)."""
    from reatool.model.table import read_toml
    from reatool.study import study_from_dict

    p = tmp_path / "study.toml"
    p.write_text(STUDY.replace('fidelity = "averaged"',
                               'fidelity = "switching"\nlink = "pulsed"\nwindow = 0.02')
                 .replace("amplitude = 9.75", "amplitude = 0.975")
                 .replace("duration = 2.0", "duration = 4.0"))
    st = study_from_dict(read_toml(p), p)
    run = run_study(st)[0]
    w = run.electrical["switching_window"]["tmd"]
    assert w["duration"] == pytest.approx(0.02)
    av, sw = w["averaged"], w["switching"]
    gross = abs(sw["mechanical"]) + sw["copper"] + abs(sw["dc"])
    for k in ("dc", "copper", "mechanical"):
        assert abs(av[k] - sw[k]) < 0.01 * gross, k


SIZING = f"""\
model = "{MODEL}"
hysteresis = false
nonlinear = false
duration = 3.0
dt = 0.01
sample_time = 0.01

[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1

[electrical]
fidelity = "averaged"
[electrical.tmd]
machine = {{ rated_power = "50 kW", voltage = "500 V", Rs = "0.11 ohm", Ls = "50 uH", \
Kb = "0.24588 V*s/rad" }}

[sizing]
soc_window = [0.2, 0.8]
initial_soc = 0.5
kinds = ["KIND"]
battery = {{ voltage_full = "520 V", voltage_empty = "480 V", resistance = "0.05 ohm" }}
supercapacitor = {{ voltage_max = "520 V", voltage_min = "260 V", esr = "0.01 ohm" }}

[[sizing.case]]
name = "wind"
excitation = [{{ kind = "wind", amplitude = 9.75, frequency = "1 rad/s" }}]
"""


@pytest.mark.parametrize("kind", ["battery", "supercapacitor"])
def test_sized_store_is_the_smallest_that_keeps_the_window(tmp_path, study, kind):
    p = tmp_path / "sizing.toml"
    p.write_text(SIZING.replace("KIND", kind))
    assert main(["size-storage", str(p), "--out", str(tmp_path / "o")]) == 0
    res = json.loads((tmp_path / "o" / "sizing.json").read_text())
    (r,) = res["results"]
    size = r["size"]
    assert size > 0 and r["kind"] == kind
    # independent check with the coupled loop: the found size holds the window, 3 % less
    # does not
    machine = BLDCMachine(Rs=RS, Ls=LS, Kb=KB, poles=2, rated_power=50e3, voltage=500.0)

    def soc_range(x):
        if kind == "battery":
            store = Battery(capacity=x, voltage_full=520.0, voltage_empty=480.0,
                            resistance=0.05, initial_soc=0.5)
        else:
            v0 = math.sqrt(260.0 ** 2 + 0.5 * (520.0 ** 2 - 260.0 ** 2))
            store = Supercapacitor(capacitance=x, voltage_max=520.0, voltage_min=260.0,
                                   resistance=0.01, initial_voltage=v0)
        h = _run(study, AveragedModel(TorqueDrive(machine), store), duration=3.0)
        soc = h.electrical["tmd"].state_of_charge()
        return soc.min(), soc.max()

    lo, hi = soc_range(size)
    assert lo >= 0.2 - 1e-6 and hi <= 0.8 + 1e-6
    assert soc_range(0.97 * size)[0] < 0.2
    # usable energy between the window's states of charge, by the closed forms
    if kind == "battery":
        e = size * (480 * 0.6 + 0.5 * 40 * (0.8 ** 2 - 0.2 ** 2))
    else:
        e = 0.5 * size * 0.6 * (520.0 ** 2 - 260.0 ** 2)
    assert r["usable_energy"] == pytest.approx(e, rel=1e-9)
    assert (tmp_path / "o" / "sizing.md").read_text().count("| LQ |") == 1


def test_bad_sizing_table_exits_2(tmp_path, capsys):
    p = tmp_path / "sizing.toml"
    p.write_text(SIZING.replace("KIND", "battery").replace('resistance = "0.05 ohm"',
                                                       'resistance = "0.05 ohm", capacity = 3'))
    assert main(["size-storage", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sizing.battery.capacity" in err[0]


def test_ex10_7_sliding_example_writes_its_figures(tmp_path):
    examples_main = load_example("ex10_7_sliding")["main"]

    text = (ROOT / "studies" / "ex10_7_sliding.toml").read_text().replace(
        '"../models/', f'"{ROOT.as_posix()}/models/')
    text = text.replace("duration = 50.0", "duration = 2.0")
    p = tmp_path / "ex10_7.toml"
    p.write_text(text)
    assert examples_main(["--out", str(tmp_path / "o"), "--study", str(p)]) == 0
    rows = json.loads((tmp_path / "o" / "ex10_7_sliding_table.json").read_text())
    assert {r["electrical model"] for r in rows} == {"coupled", "the dissertation's assumptions"}
    for r in rows:  # the terminal voltage is the source's 500 V minus 0.1 Ω times i_dc
        assert r["V_t min [V]"] == pytest.approx(500 - 0.1 * r["i_dc max [A]"], rel=1e-9)
        assert r["V_t max [V]"] == pytest.approx(500 - 0.1 * r["i_dc min [A]"], rel=1e-9)
    for f in ("fig10_38_line_current_sm.png", "fig10_39_terminal_voltage_sm.png"):
        assert (tmp_path / "o" / f).stat().st_size > 1000


@pytest.mark.parametrize("r", [0.0, 0.1])
def test_voltage_limit_at_full_duty_matches_the_switching_model(r):
    """A command far above what the link can drive at 350 rad/s (4E < V_t: no commutation
    dip): at duty 1 the link carries the phase current, so I = (V_oc - 2E)/(2 Rs + R)
    (closed form); the PWM-resolved model's mean torque is within 7 % below it (measured
    6.2 % with R = 0, 3.7 % with 0.1 Ω: regular sampling and commutations), the averaged
    model's equals it."""
    from reatool.electrical.switching import SwitchingModel

    w, vdc = 350.0, 500.0
    drive = TorqueDrive(MC, PWMControl(25e3))
    src = VoltageSource(vdc, r)
    sw = SwitchingModel(drive, src).simulate(0.02, 1000.0, w)
    te_sw = sw.torque_mean[sw.t > 0.005].mean()
    closed = (vdc - 2 * KB * w) / (2 * RS + r) * KT
    av = AveragedModel(drive, src, link="pulsed").simulate(0.02, 1000.0, w, dt=1e-4)
    assert av.outputs["torque"][-1] == pytest.approx(closed, rel=1e-6)
    assert te_sw == pytest.approx(closed, rel=0.07)
    assert te_sw < closed
