"""The one parameter-path resolver: sweeps, events, sensitivities and optimisation accept
the same paths, an unknown path names the nearest, values applied through it land where
the files and the plant hold them; the one run-option reader."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

import pytest

from reatool.analysis.sensitivity import sensitivities
from reatool.cli import main
from reatool.dynamics.paths import model_paths, parameter_index
from reatool.errors import InputError
from reatool.model.table import Table
from reatool.simulation import run_options
from reatool.simulation.run import read_run_options
from reatool.study import load_study, study_from_dict
from reatool.study.paths import study_source, study_with_values
from reatool.sweep import sweep_setup
from reatool.units import UnitSystem

ROOT = Path(__file__).resolve().parents[1]
SDOF = ROOT / "studies" / "sensitivity_sdof.toml"
PLAN = ROOT / "studies" / "plan_fixed8_ecc5_quake.toml"
KIP_PER_IN = 4448.2216152605 / 0.0254        # N/m of 1 kip/in (NIST)


@pytest.fixture(scope="module")
def sdof():
    return load_study(SDOF)


@pytest.fixture(scope="module")
def plan():
    return load_study(PLAN)


def test_a_path_of_both_former_systems_resolves_to_the_plants_parameter(sdof):
    params = sdof.plant.parameter_paths()
    src = study_source(sdof)
    both = [p for p in params if src.resolve(p).location[0] == "model"]
    # every stored number of the model that is a parameter: the story's and the damper's
    assert {"story.1.stiffness", "story.floor1.stiffness", "damper.tmd.mass",
            "damper.tmd.stiffness"} <= set(both)
    for p in both:
        assert src.resolve(p).index == params[p]
        assert model_paths(sdof.plant)[p] == params[p]
        assert parameter_index(p, sdof.plant) == params[p]


@pytest.mark.parametrize("path", ["story.1.stiffness", "story.floor1.stiffness"])
def test_a_value_applied_lands_in_the_plant_in_si(sdof, path):
    st = study_with_values(sdof, {path: 52.0})          # kip/in, the model file's unit
    i = st.plant.parameter_paths()[path]
    assert st.plant.p0[i] == pytest.approx(52.0 * KIP_PER_IN, rel=1e-12)
    st = study_with_values(sdof, {path: "2 kN/m"})
    assert st.plant.p0[i] == pytest.approx(2000.0, rel=1e-12)


def test_a_plant_parameter_the_file_does_not_hold_is_set_in_p(plan):
    src = study_source(plan)
    params = plan.plant.parameter_paths()
    for path in ("story.1.rotational_inertia", "story.floor1.center_of_mass.x",
                 "damper.tmd_x.actuator.backdrive_efficiency"):
        pp = src.resolve(path)
        assert (pp.target, pp.location, pp.index) == ("model", ("parameter", params[path]),
                                                      params[path])
    st = src.with_values({"story.1.rotational_inertia": "2e6 t*m^2",
                          "story.floor1.center_of_mass.x": "50 cm"})
    assert st.plant.p0[params["story.1.rotational_inertia"]] == pytest.approx(2e9)
    assert st.plant.p0[params["story.floor1.center_of_mass.x"]] == pytest.approx(0.5)
    others = [i for i in range(len(plan.plant.p0)) if i not in
              (params["story.1.rotational_inertia"], params["story.floor1.center_of_mass.x"])]
    assert (st.plant.p0[others] == plan.plant.p0[others]).all()
    # a sweep accepts the same paths
    assert sweep_setup(plan, ["story.1.rotational_inertia"]).resolved()[0].index == \
        params["story.1.rotational_inertia"]


def test_a_model_value_is_swept_not_changed_by_an_event_or_differentiated(plan, sdof):
    src = study_source(plan)
    for path in ("story.floor1.height", "story.1.radius_of_gyration",
                 "story.floor1.element.frame_xs.position"):
        pp = src.resolve(path)
        assert pp.target == "model" and pp.index is None and pp.location[0] == "model"
        with pytest.raises(InputError, match="a model value, not a parameter of the plant"):
            parameter_index(path, plan.plant, use="changed by an event")
    st = src.with_values({"story.floor1.height": 4.0})
    assert st.model.stories[0].height == pytest.approx(4.0)
    with pytest.raises(InputError, match="model value.*not differentiated"):
        sensitivities(sdof, ["story.floor1.hysteresis.alpha"], ["floor1.disp.rms"])


def test_an_unknown_path_names_the_nearest_everywhere(sdof, tmp_path):
    with pytest.raises(InputError, match=r"did you mean damper\.tmd\.stiffness\?"):
        study_source(sdof).resolve("damper.tmd.stifness")
    with pytest.raises(InputError, match=r"did you mean damper\.tmd\.stiffness\?"):
        sweep_setup(sdof, ["damper.tmd.stifness"])
    with pytest.raises(InputError, match=r"did you mean damper\.tmd\.stiffness\?"):
        parameter_index("damper.tmd.stifness", sdof.plant)
    with pytest.raises(InputError, match=r"did you mean damper\.tmd\.stiffness\?"):
        sensitivities(sdof, ["damper.tmd.stifness"], ["floor1.disp.rms"])
    data = tomllib.loads(SDOF.read_text(encoding="utf-8"))
    data["model"] = str(ROOT / "models" / "sdof_tmd.toml")
    data["event"] = [{"time": 10.0, "path": "damper.tmd.stifness", "factor": 0.5}]
    with pytest.raises(InputError, match=r"did you mean damper\.tmd\.stiffness\?") as info:
        study_from_dict(data, tmp_path / "s.toml")
    assert info.value.key == "event[1].path"


def test_excitation_keys_and_run_options_are_paths(sdof):
    src = study_source(sdof)
    pp = src.resolve("excitation.1.frequency")
    assert (pp.target, pp.location) == ("excitation", ("excitation", 0, "frequency"))
    st = src.with_values({"excitation.1.frequency": "2 rad/s", "delay": 0.1})
    assert st.excitations[0].frequency == pytest.approx(2.0)
    assert st.options.delay == pytest.approx(0.1)
    with pytest.raises(InputError, match="no excitation '2'"):
        src.resolve("excitation.2.frequency")


def test_the_digest_is_the_hash_of_the_parsed_files(sdof):
    study = tomllib.loads(SDOF.read_text(encoding="utf-8"))
    model = tomllib.loads((ROOT / "models" / "sdof_tmd.toml").read_text(encoding="utf-8"))
    text = json.dumps([study, model], sort_keys=True, default=str).encode()
    assert study_source(sdof).digest() == hashlib.sha256(text).hexdigest()


@pytest.mark.parametrize("keys", [
    {"duration": "20 s", "dt": "10 ms", "sample_time": 0.1, "delay": "0.2 s"},
    {"duration": 5.0, "dt": 0.01, "method": "rk4", "substeps": 4, "power_limit": "2 kW"},
])
def test_keywords_and_a_study_table_read_the_same_options(keys):
    from_table = read_run_options(Table(dict(keys), "s.toml", "", UnitSystem()))
    assert run_options(**keys) == from_table
    assert from_table.duration == pytest.approx(20.0 if "delay" in keys else 5.0)


def test_the_keyword_reader_keeps_its_messages():
    with pytest.raises(InputError, match=r"missing run option \(give options= or duration"):
        run_options(duration=1.0)
    with pytest.raises(InputError, match="unknown run option 'foo'"):
        run_options(duration=1.0, dt=0.1, foo=1)
    with pytest.raises(InputError, match="must be positive"):
        run_options(duration=1.0, dt=-0.1)


def test_an_event_on_a_plant_parameter_the_file_does_not_hold(plan, tmp_path):
    data = tomllib.loads(PLAN.read_text(encoding="utf-8"))
    data["model"] = str((PLAN.parent / data["model"]).resolve())
    data["event"] = [{"time": 2.0, "path": "story.1.rotational_inertia",
                      "value": "2e6 t*m^2"}]
    st = study_from_dict(data, tmp_path / "s.toml")
    ev = st.events[0]
    assert ev.path == "story.1.rotational_inertia" and ev.value == pytest.approx(2e9)


def test_check_refuses_a_model_value_as_a_sensitivity_parameter(tmp_path, capsys):
    text = SDOF.read_text(encoding="utf-8").replace(
        '"../models/sdof_tmd.toml"', json.dumps(str(ROOT / "models" / "sdof_tmd.toml")))
    text = text.replace('wrt = ["story.1.mass",', 'wrt = ["story.floor1.hysteresis.alpha",')
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{p}: sensitivity.wrt[1]: story.floor1.hysteresis.alpha is a model value" in err
