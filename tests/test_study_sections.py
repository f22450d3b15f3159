"""The study file read once: unknown keys named with the nearest accepted one, the
sweep, evaluation, sensitivity and optimize sections checked when the study is read,
and ``reatool check STUDY``."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from reatool.errors import InputError
from reatool.model import model_from_dict
from reatool.study import study_from_dict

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
