"""Evaluations of studies with an ``[electrical]`` coupling, ``[[event]]`` tables or a
``[sizing]`` table: every record's run equals ``reatool run`` of the study with that
record as its excitation (a study file written per record, run by run_study), and the
store size per record equals size_store run directly on that record."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS_DIR, elcentro_windows

from reatool.analysis.criteria import criteria, run_responses
from reatool.cli import main
from reatool.electrical.storage import Battery
from reatool.evaluation import run_evaluation
from reatool.excitation import load_record
from reatool.simulation import ClosedLoop, ElectricalActuators, design
from reatool.study import load_study, run_study
from reatool.study.sizing import size_store

ROOT = Path(__file__).resolve().parents[1]
TAIL = 0.5




ELECTRICAL = """
[electrical]
fidelity = "averaged"

[electrical.tmd]
drive = { control = "pwm", switching_frequency = "25 kHz" }

[electrical.tmd.machine]
rated_power = "50 kW"
voltage = "500 V"
Rs = "0.11 ohm"
Ls = "50 uH"
Kb = "0.24588 V*s/rad"
poles = 2

[electrical.tmd.storage]
kind = "battery"
capacity = "2 A*h"
voltage_full = "520 V"
voltage_empty = "480 V"
resistance = "0.05 ohm"
"""

SIZING = """
[sizing]
damper = "tmd"
soc_window = [0.2, 0.8]
initial_soc = 0.5
kinds = ["battery"]
battery = { voltage_full = "520 V", voltage_empty = "480 V", resistance = "0.05 ohm" }

[[sizing.case]]
name = "El Centro"
excitation = [{ kind = "ground", record = "elcentro" }]
"""


def _study_text(model: str, duration: float, excitation: str, extra: str,
                controllers: str) -> str:
    return f"""
model = "{(MODELS_DIR / model).as_posix()}"
hysteresis = false
nonlinear = false
duration = {duration!r}
dt = 0.01
sample_time = 0.01
tail = {TAIL!r}
{excitation}
{controllers}
{extra}
"""


LQ = """
[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1
"""
PASSIVE = """
[[controller]]
name = "passive"
kind = "passive"
"""


def _setup(tmp_path: Path, model: str, extra: str, n: int = 2, seconds: float = 2.0,
           controllers: str = PASSIVE + LQ):
    recs = elcentro_windows(tmp_path / "rec", n, seconds, start=150, stride=100)
    study = tmp_path / "s.toml"
    study.write_text(_study_text(model, 10.0, '[[excitation]]\nkind = "ground"\n'
                                 'record = "elcentro"\n', extra, controllers))
    return study, recs


def _per_record_study(tmp_path: Path, model: str, extra: str, rec: Path,
                      controllers: str = PASSIVE + LQ) -> Path:
    """The study with the record as its excitation and its run length (record + tail)."""
    end = load_record(str(rec)).end
    duration = math.ceil((end + TAIL) / 0.01 - 1e-9) * 0.01
    p = tmp_path / f"one_{rec.stem}.toml"
    p.write_text(_study_text(model, duration, f'[[excitation]]\nkind = "ground"\n'
                             f'record = "{rec.as_posix()}"\n', extra, controllers))
    return p


def test_electrical_study_evaluation_equals_reatool_run_per_record(tmp_path):
    study, recs = _setup(tmp_path, "sdof_tmd_rea.toml", ELECTRICAL)
    setup, store = run_evaluation(study, tmp_path / "rec")
    assert setup.coupled and setup.one_by_one
    assert {"E1", "E2", "E3", "E4", "R1", "R3"} <= set(setup.criteria)
    assert any("[electrical] coupling is applied" in n for n in setup.notes)
    assert all(r["status"] == "ok" for r in store.records.values())
    by_record = {r["params"]["record"]: r for r in store.records.values()}
    for rec in recs:
        runs = run_study(load_study(_per_record_study(tmp_path, "sdof_tmd_rea.toml",
                                                      ELECTRICAL, rec)))
        point = by_record[rec.stem]
        for sr, got in zip(runs, point["runs"], strict=True):
            assert got["controller"] == sr.name
            acc = got["responses"]["electrical"]
            for k in ("store_out", "store_in", "copper", "converter", "store_loss", "unmet",
                      "mechanical", "soc_min", "soc_max"):
                assert acc[k] == pytest.approx(sr.electrical[k], rel=1e-9, abs=1e-9), k
            e = sr.electrical
            j = got["criteria"]
            assert j["E1"] == pytest.approx(e["store_out"], rel=1e-9)
            assert j["E2"] == pytest.approx(e["store_in"], rel=1e-9)
            assert j["E3"] == pytest.approx(e["copper"] + e["converter"] + e["store_loss"],
                                            rel=1e-9)
            assert j["E4"] == pytest.approx(e["unmet"], rel=1e-9, abs=1e-9)
        # the LQ run draws and returns energy through a lossy link
        lq = point["runs"][1]["criteria"]
        assert lq["E1"] > 0 and lq["E2"] > 0 and lq["E3"] > 0
        # the mechanical criteria of the coupled runs too
        plant = load_study(study).plant
        base = run_responses(runs[0].result, plant, runs[0].controller)
        mine = run_responses(runs[1].result, plant, runs[1].controller)
        expect = criteria(mine, base, ["J1", "J2", "J11", "R1"])
        for k, v in expect.items():
            assert point["runs"][1]["criteria"][k] == pytest.approx(v, rel=1e-9), k


EVENT = """
[[event]]
time = 1.5
path = "story.floor1.stiffness"
factor = 0.6
"""


def test_event_study_evaluation_applies_the_events_per_record(tmp_path):
    study, recs = _setup(tmp_path, "sdof_tmd.toml", EVENT, seconds=3.0)
    setup, store = run_evaluation(study, tmp_path / "rec", criteria=["J1", "J2", "J3"])
    assert setup.events and any("[[event]] tables are applied" in n for n in setup.notes)
    plain = tmp_path / "plain"
    plain.mkdir()
    study0, _ = _setup(plain, "sdof_tmd.toml", "", seconds=3.0)
    _, store0 = run_evaluation(study0, plain / "rec", criteria=["J1", "J2", "J3"])
    by_record = {r["params"]["record"]: r for r in store.records.values()}
    by_record0 = {r["params"]["record"]: r for r in store0.records.values()}
    for rec in recs:
        runs = run_study(load_study(_per_record_study(tmp_path, "sdof_tmd.toml", EVENT,
                                                      rec)))
        assert runs[0].result.info["events"]  # the reference runs have the event
        plant = load_study(study).plant
        base = run_responses(runs[0].result, plant, runs[0].controller)
        mine = run_responses(runs[1].result, plant, runs[1].controller)
        expect = criteria(mine, base, ["J1", "J2", "J3"])
        got = by_record[rec.stem]["runs"][1]["criteria"]
        for k, v in expect.items():
            assert got[k] == pytest.approx(v, rel=1e-9), k
        # the peaks of the baseline itself: the softened building
        assert by_record[rec.stem]["runs"][0]["responses"]["disp_peak"] == pytest.approx(
            base["disp_peak"], rel=1e-9)
        assert by_record[rec.stem]["runs"][0]["responses"]["disp_peak"] != pytest.approx(
            by_record0[rec.stem]["runs"][0]["responses"]["disp_peak"], rel=1e-6)


def test_store_size_per_record_equals_size_store(tmp_path, capsys):
    study, recs = _setup(tmp_path, "sdof_tmd_rea.toml", ELECTRICAL + SIZING, n=1,
                         seconds=2.0, controllers=LQ)
    out = tmp_path / "out"
    assert main(["evaluate", str(study), "--suite", str(tmp_path / "rec"), "--json",
                 "--no-plots", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {"R4", "R5"} <= set(res["criteria"]) and "R6" not in res["criteria"]
    got = {r["controller"]: r["criteria"] for r in res["runs"]}
    # the summary over the suite (one record: max = median = p84), the tidy table, the
    # report
    assert res["summary"]["LQ"]["R4"]["max"] == got["LQ"]["R4"]
    with (out / "evaluation.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["criterion"] == "R4"]
    assert [float(r["value"]) for r in rows if r["controller"] == "LQ"] == [got["LQ"]["R4"]]
    assert main(["report", str(out)]) == 0
    assert "| R4 |" in (out / "report.md").read_text()
    # directly: the record's study, the controller designed for it, a loop with a stiff
    # battery of the template, size_store
    st = load_study(_per_record_study(tmp_path, "sdof_tmd_rea.toml", ELECTRICAL + SIZING,
                                      recs[0], controllers=LQ))
    template = Battery(capacity=1.0, voltage_full=520.0, voltage_empty=480.0,
                       resistance=0.05, initial_soc=0.5)
    stiff = Battery(capacity=1e9, voltage_full=520.0, voltage_empty=480.0, resistance=0.05,
                    initial_soc=0.5)
    c = design(st.plant, st.controller("LQ"), st.options, st.excitations,
               nonlinear=st.nonlinear)
    models = st.electrical.models(storage={"tmd": stiff})
    loop = ClosedLoop(st.plant, c, st.options, nonlinear=st.nonlinear,
                      actuator=ElectricalActuators(st.plant, models, st.options.dt))
    ref = size_store(loop, "tmd", template, (0.2, 0.8), 0.5, excitations=st.excitations)
    assert ref["size"] > 0
    assert got["LQ"]["R4"] == pytest.approx(ref["size"], rel=1e-9)
    assert got["LQ"]["R5"] == pytest.approx(ref["usable_energy"], rel=1e-9)
    # usable energy of a linear-OCV battery between the window's ends (closed form)
    q, lo, hi = ref["size"], 0.2, 0.8
    ocv = lambda s: 480.0 * s + 20.0 * s * s  # noqa: E731 - ∫ (480 + 40 s) ds
    assert got["LQ"]["R5"] == pytest.approx(q * (ocv(hi) - ocv(lo)), rel=1e-12)
    # the run at that size keeps the state of charge inside the window, and barely
    sized = Battery(capacity=q, voltage_full=520.0, voltage_empty=480.0, resistance=0.05,
                    initial_soc=0.5)
    st2 = load_study(_per_record_study(tmp_path, "sdof_tmd_rea.toml", ELECTRICAL, recs[0],
                                       controllers=LQ))
    c2 = design(st2.plant, st2.controller("LQ"), st2.options, st2.excitations,
                nonlinear=False)
    loop2 = ClosedLoop(st2.plant, c2, st2.options, nonlinear=False,
                       actuator=ElectricalActuators(
                           st2.plant, st2.electrical.models(storage={"tmd": sized}),
                           st2.options.dt))
    soc = loop2.run(st2.excitations).electrical["tmd"].state_of_charge()
    assert soc.min() >= lo - 1e-6 and soc.max() <= hi + 1e-6
    assert min(soc.min() - lo, hi - soc.max()) < 0.01 * (hi - lo)
    assert np.isfinite(soc).all()


def test_a_relative_study_path_finds_its_suite_key(tmp_path, monkeypatch):
    """A study given by a relative path with ``suite = "…"`` relative to it (as
    ``reatool evaluate studies/eval_sdof_ida.toml`` from the repository root)."""
    d = tmp_path / "studies"
    d.mkdir()
    elcentro_windows(d / "rec", 1, 1.0, start=150, stride=100)
    (d / "suite.toml").write_text('directory = "rec"\n')
    (d / "s.toml").write_text(_study_text("sdof_tmd.toml", 10.0, 'suite = "suite.toml"\n'
                                          '[[excitation]]\nkind = "ground"\n'
                                          'record = "elcentro"\n', "", LQ))
    monkeypatch.chdir(tmp_path)
    setup, store = run_evaluation("studies/s.toml", criteria=["J1"])
    assert setup.records == ["R0"] and len(store.records) == 1
