"""The study file read once: unknown keys named with the nearest accepted one, the
sweep, evaluation, sensitivity and optimize sections checked when the study is read,
and ``reatool check STUDY``."""

from __future__ import annotations

import copy
import json
import os
import time
from pathlib import Path

import pytest
from toml_fuzz import to_toml

from reatool.cli import main
from reatool.errors import InputError
from reatool.model import load_model, model_from_dict
from reatool.model.table import read_toml
from reatool.optimization import problem_from_study
from reatool.study import load_study, study_from_dict
from reatool.study.sections import read_sizing
from reatool.sweep import prepare_sweep
from reatool.units import UnitSystem

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
MODEL = str(ROOT / "models" / "sdof_tmd.toml")

_MODEL = {"units": {"length": "m", "force": "N", "time": "s"},
          "story": [{"name": "floor1", "mass": 1000.0, "stiffness": 4.0e5, "damping": 0.0}]}


def base(**over) -> dict:
    d = {"model": MODEL, "hysteresis": False, "nonlinear": False, "duration": 2.0,
         "dt": 0.01, "sample_time": 0.1,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": [{"name": "passive", "kind": "passive"}]}
    d.update(over)
    return d


def load(d: dict, tmp_path: Path):
    return study_from_dict(d, tmp_path / "s.toml")


# --- unknown keys ----------------------------------------------------------------------

def test_a_typo_of_a_required_model_key_is_an_unknown_key_with_the_nearest():
    m = copy.deepcopy(_MODEL)
    m["story"][0]["stifness"] = m["story"][0].pop("stiffness")
    with pytest.raises(InputError) as info:
        model_from_dict(m, source="m.toml")
    assert str(info.value) == "m.toml: story[1].stifness: unknown key (did you mean stiffness?)"


def test_a_typo_of_an_optional_model_key_names_the_nearest():
    m = copy.deepcopy(_MODEL)
    m["story"][0]["dampng"] = m["story"][0].pop("damping")
    with pytest.raises(InputError) as info:
        model_from_dict(m, source="m.toml")
    assert str(info.value) == "m.toml: story[1].dampng: unknown key (did you mean damping?)"


def test_a_key_far_from_every_accepted_one_is_only_unknown():
    m = copy.deepcopy(_MODEL)
    m["story"][0]["colour"] = "red"
    with pytest.raises(InputError) as info:
        model_from_dict(m, source="m.toml")
    assert str(info.value) == "m.toml: story[1].colour: unknown key"


def test_a_missing_key_without_a_typo_stays_missing():
    m = copy.deepcopy(_MODEL)
    del m["story"][0]["stiffness"]
    with pytest.raises(InputError) as info:
        model_from_dict(m, source="m.toml")
    assert str(info.value) == "m.toml: story[1].stiffness: missing required key"


@pytest.mark.parametrize(("typo", "meant"), [("duraton", "duration"),
                                             ("sample_tme", "sample_time")])
def test_a_typo_of_a_study_key_is_an_unknown_key_with_the_nearest(tmp_path, typo, meant):
    d = base()
    d[typo] = d.pop(meant)
    with pytest.raises(InputError) as info:
        load(d, tmp_path)
    assert info.value.key == typo
    assert info.value.reason == f"unknown key (did you mean {meant}?)"


def test_a_typo_in_an_excitation_table_names_the_nearest(tmp_path):
    d = base(excitation=[{"kind": "wind", "amplitude": 9.75, "frequncy": "1 rad/s"}])
    with pytest.raises(InputError) as info:
        load(d, tmp_path)
    assert info.value.key == "excitation[1].frequncy"
    assert "did you mean frequency?" in info.value.reason


# --- sweeps: values and size checked when the study is read ----------------------------

def _sweep_study(tmp_path: Path, sweep: str, top: str = "") -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(f'model = "{MODEL}"\nhysteresis = false\nnonlinear = false\n{top}'
                 'duration = 1.0\ndt = 0.01\n'
                 '[[excitation]]\nkind = "wind"\namplitude = 9.75\nfrequency = "1 rad/s"\n'
                 '[[controller]]\nname = "passive"\nkind = "passive"\n' + sweep,
                 encoding="utf-8")
    return p


def test_sweep_values_that_are_not_numbers_are_refused_when_read(tmp_path, capsys):
    p = _sweep_study(tmp_path, '[[sweep]]\npath = "damper.tmd.stiffness"\n'
                     'values = ["a", "b"]\n')
    with pytest.raises(InputError) as info:
        load_study(p)
    assert info.value.key == "sweep[1].values[1]"
    assert "'a' is not a number with a unit" in info.value.reason
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sweep[1].values[1]" in err


def test_sweep_values_of_the_wrong_kind_are_refused_before_the_run(tmp_path):
    p = _sweep_study(tmp_path, '[[sweep]]\npath = "damper.tmd.stiffness"\n'
                     'values = ["1 kg", "2 kg"]\n')
    with pytest.raises(InputError) as info:
        prepare_sweep(p)
    assert info.value.key == "sweep[1].values[1]"


def test_sweep_values_with_units_of_the_path_kind_are_kept(tmp_path):
    p = _sweep_study(tmp_path, '[[sweep]]\npath = "damper.tmd.stiffness"\n'
                     'values = ["1 kip/in", 2.0]\n')
    setup = prepare_sweep(p)
    assert [pt["damper.tmd.stiffness"] for pt in setup.points] == ["1 kip/in", 2.0]


@pytest.mark.parametrize(("sweep", "count"), [
    ('[[sweep]]\npath = "damper.tmd.stiffness"\nlinspace = [1, 2, 1000000]\n', 1_000_000),
    ("".join(f'[[sweep]]\npath = "{p}"\nlinspace = [1, 2, 1000]\n'
             for p in ("damper.tmd.stiffness", "damper.tmd.mass", "damper.tmd.damping")),
     1_000_000_000),
    ('[[sweep]]\npath = "damper.tmd.stiffness"\nvalues = [' + ", ".join(["1.0"] * 200_000)
     + "]\n", 200_000),
])
def test_a_sweep_too_large_is_refused_with_its_count_before_allocation(tmp_path, sweep,
                                                                       count):
    p = _sweep_study(tmp_path, sweep)
    t0 = time.perf_counter()
    with pytest.raises(InputError) as info:
        load_study(p)
    assert time.perf_counter() - t0 < 5.0
    assert f"{count:,} sweep points exceed the limit of 100,000" in info.value.reason
    assert "sweep_max_points" in info.value.reason


def test_sweep_max_points_allows_a_larger_sweep(tmp_path):
    sweep = "".join(f'[[sweep]]\npath = "{p}"\nlinspace = [1, 2, 400]\n'
                    for p in ("damper.tmd.stiffness", "damper.tmd.mass"))
    with pytest.raises(InputError, match="160,000 sweep points"):
        load_study(_sweep_study(tmp_path, sweep))
    st = load_study(_sweep_study(tmp_path, sweep, "sweep_max_points = 200000\n"))
    assert st.sweep.max_points == 200_000
    assert len(st.sweep.points()) == 400 * 400


def test_sweep_mode_without_a_sweep_is_refused(tmp_path):
    with pytest.raises(InputError) as info:
        load_study(_sweep_study(tmp_path, "", 'sweep_mode = "zip"\n'))
    assert info.value.key == "sweep_mode"


# --- other sections read with the study ---------------------------------------------------

def test_evaluation_keys_are_read_with_the_study(tmp_path):
    st = load(base(baseline="passive", tail="2 s", criteria=["J1", "J3"]), tmp_path)
    assert st.evaluation.baseline == "passive" and st.evaluation.tail == 2.0
    assert st.evaluation.criteria == ("J1", "J3")
    with pytest.raises(InputError) as info:
        load(base(criteria=["J1", "J99"]), tmp_path)
    assert info.value.key == "criteria[2]"
    with pytest.raises(InputError) as info:
        load(base(tail=-1.0), tmp_path)
    assert info.value.key == "tail"
    assert load(base(weight="structure"), tmp_path).evaluation.weight == "structure"
    with pytest.raises(InputError) as info:
        load(base(weight="heavy"), tmp_path)
    assert info.value.key == "weight"


def test_sensitivity_tables_are_read_with_the_study(tmp_path):
    st = load(base(sensitivity={"wrt": "damper.tmd.stiffness", "metric": ["floor1.disp.rms"]}),
              tmp_path)
    (t,) = st.sensitivity.tables
    assert t.wrt == ("damper.tmd.stiffness",) and t.metric == ("floor1.disp.rms",)
    with pytest.raises(InputError) as info:
        load(base(sensitivity={"wrt": "damper.tmd.stiffness", "metrc": ["x"]}), tmp_path)
    assert info.value.key == "sensitivity.metrc"
    assert info.value.reason == "unknown key (did you mean metric?)"


def test_two_sizing_cases_of_one_name_are_refused():
    wind = [{"kind": "wind", "amplitude": 1.0, "frequency": "1 rad/s"}]
    sz = {"case": [{"name": "wind", "excitation": wind}, {"name": "wind", "excitation": wind}]}
    with pytest.raises(InputError) as info:
        read_sizing(sz, None, UnitSystem(), "s.toml")
    assert str(info.value) == ("s.toml: sizing.case[2].name: duplicate case name 'wind' "
                               "(also sizing.case[1]); every case needs its own name")


_OPTIMIZE = {"objective": "floor1.disp.rms",
             "variable": [{"path": "damper.tmd.stiffness", "lower": 1.0, "upper": 100.0}]}


def test_optimize_cases_suite_without_a_suite_is_refused(tmp_path):
    st = load(base(optimize={**_OPTIMIZE, "cases": "suite"}), tmp_path)
    with pytest.raises(InputError) as info:
        problem_from_study(st)
    assert info.value.key == "optimize.cases"
    assert "the study has no suite" in info.value.reason


def test_optimize_table_is_read_with_the_study(tmp_path):
    st = load(base(optimize=_OPTIMIZE), tmp_path)
    assert st.optimize.variables[0].path == "damper.tmd.stiffness"
    with pytest.raises(InputError) as info:
        load(base(optimize={**_OPTIMIZE, "max_iteration": 5}), tmp_path)
    assert info.value.key == "optimize.max_iteration"
    assert info.value.reason == "unknown key (did you mean max_iterations?)"
    bad = {**_OPTIMIZE, "variable": [{"path": "damper.tmd.stiffness", "lower": 5.0,
                                      "upper": 1.0}]}
    with pytest.raises(InputError) as info:
        load(base(optimize=bad), tmp_path)
    assert info.value.key == "optimize.variable[1].upper"


# --- reatool check STUDY ----------------------------------------------------------------

def test_check_a_shipped_study_reports_its_sections(capsys):
    assert main(["check", str(STUDIES / "sweep_lqr_R.toml"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["kind"] == "study" and rep["controllers"] == ["LQ"]
    assert rep["sections"]["sweep"]["paths"] == ["controller.LQ.R"]
    assert rep["sections"]["sweep"]["points"] == 9
    assert main(["check", str(STUDIES / "quickstart.toml")]) == 0
    assert "a study, valid" in capsys.readouterr().out


@pytest.mark.parametrize(("over", "key", "reason"), [
    ({"criteria": ["J1", "J99"]}, "criteria[2]", "unknown criterion 'J99'"),
    ({"baseline": "nobody"}, "baseline", "no controller named 'nobody'"),
    ({"optimize": {"controller": "nobody", "objective": "floor1.disp.rms"},
      "variable": None}, "optimize.controller", "no controller 'nobody'"),
    ({"sensitivity": {"wrt": "damper.tmd.stifness", "metric": "floor1.disp.rms"}},
     "sensitivity.wrt", "unknown parameter 'damper.tmd.stifness'"),
    ({"sensitivity": {"wrt": "damper.tmd.stiffness", "metric": "floor1.dsp.rms"}},
     "sensitivity.metric", "cannot differentiate metric 'floor1.dsp.rms'"),
    ({"sweep": [{"path": "damper.tmd.stifness", "values": [1.0]}]}, "sweep[1].path",
     "unknown parameter path 'damper.tmd.stifness'"),
])
def test_check_a_study_finds_what_only_its_commands_read(tmp_path, capsys, over, key, reason):
    d = base(**{k: v for k, v in over.items() if k != "variable"})
    if "optimize" in over:
        d["optimize"] = dict(over["optimize"])
        d["optimize"]["variable"] = [{"path": "damper.tmd.stiffness", "lower": 1.0,
                                      "upper": 100.0}]
    p = tmp_path / "study.toml"
    p.write_text(to_toml(d), encoding="utf-8")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"{p}: {key}: " in err and reason in err, err


# --- files that are not regular files, byte-order marks ---------------------------------

def test_a_byte_order_mark_is_accepted(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("\ufeff" + 'units = { length = "m", force = "N", time = "s" }\n'
                 "[[story]]\nmass = 1000.0\nstiffness = 4.0e5\n", encoding="utf-8")
    assert load_model(p).stories[0].mass == 1000.0


def test_a_device_as_the_model_is_refused_at_once(tmp_path):
    d = base(model="/dev/zero")
    with pytest.raises(InputError) as info:
        load(d, tmp_path)
    assert info.value.key == "model" and "not a regular file" in info.value.reason
    with pytest.raises(InputError, match="not a regular file"):
        read_toml("/dev/zero")


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "m.toml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        read_toml(fifo)


def test_an_unknown_sweep_or_event_path_names_the_nearest(tmp_path):
    p = _sweep_study(tmp_path, '[[sweep]]\npath = "damper.tmd.stifness"\nvalues = [1.0]\n')
    with pytest.raises(InputError) as info:
        prepare_sweep(p)
    assert "(did you mean damper.tmd.stiffness?; valid: " in info.value.reason
    d = base(event=[{"time": 1.0, "path": "damper.tmd.stifness", "factor": 0.5}])
    with pytest.raises(InputError) as info:
        load(d, tmp_path)
    assert info.value.key == "event[1].path"
    assert "(did you mean damper.tmd.stiffness?)" in info.value.reason
