"""Study files: loading (SI, defaults, located errors), the controller registry's unit
conversions, and the seed's reproductions (checked values: Tables 4.1, 4.3, 4.6, 5.1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reatool.control.base import DesignContext
from reatool.control.registry import CONTROLLER_KINDS, known_kinds, make_controller
from reatool.dynamics import linearize
from reatool.errors import InputError
from reatool.study import load_study, run_study, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
MODEL = str(ROOT / "models" / "sdof_tmd.toml")
KIP, INCH, CM = 4448.2216152605, 0.0254, 0.01


def base(**over) -> dict:
    d = {"model": MODEL, "hysteresis": False, "nonlinear": False, "duration": 10.0,
         "dt": 0.01, "sample_time": 0.1,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": [{"name": "passive", "kind": "passive"}]}
    d.update(over)
    return d


def load(d: dict, tmp_path: Path):
    return study_from_dict(d, tmp_path / "s.toml")


def design(study, name):
    c = study.controller(name)
    pl = study.plant
    c.design(DesignContext(plant=pl, linear=linearize(pl), sample_time=study.options.Ts,
                           dt=study.options.dt))
    return c


# --- loading -------------------------------------------------------------------------------

def test_quickstart_loads_in_si_with_the_seed_lqr_gain():
    s = load_study(STUDIES / "quickstart.toml")
    assert s.options.duration == 100.0 and s.options.dt == 0.01 and s.options.Ts == 0.1
    assert s.options.delay == 0.0 and s.nonlinear is False
    assert s.plant.state_names == ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]  # no Bouc–Wen
    assert s.excitations[0].amplitude == pytest.approx(9.75 * KIP)
    assert [c.name for c in s.controllers] == ["passive", "LQ"]
    lq = design(s, "LQ")
    K_file = lq.K / s.plant.input_scale[:, None] * s.plant.state_scale[None, :]
    assert np.allclose(K_file, [[-128.0780, 1.8746, 37.5252, 5.8866]], rtol=2e-5, atol=1e-4)
    assert s.reference["LQ"]["floor1.disp.peak"] == pytest.approx(0.9148 * INCH)


def test_hysteresis_is_kept_by_default(tmp_path):
    d = base()
    del d["hysteresis"]
    assert load(d, tmp_path).plant.state_names[-1] == "floor1.bw"


def test_times_with_units_and_display_units(tmp_path):
    d = base(duration="0.5 min", dt="10 ms", display_units={"length": "cm"},
             reference={"passive": {"floor1.disp.peak": 2.0, "tmd.stroke.rms": "1 in"}})
    s = load(d, tmp_path)
    assert s.options.duration == pytest.approx(30.0) and s.options.dt == pytest.approx(0.01)
    assert s.display_units.length == "cm" and s.display_units.force == "kip"
    assert s.reference["passive"]["floor1.disp.peak"] == pytest.approx(2.0 * CM)
    assert s.reference["passive"]["tmd.stroke.rms"] == pytest.approx(INCH)


def test_relative_record_paths_are_taken_from_the_study_file(tmp_path):
    (tmp_path / "rec").mkdir()
    t = np.arange(200) * 0.02
    np.savetxt(tmp_path / "rec" / "a.csv", np.column_stack([t, 0.1 * np.sin(t)]),
               delimiter=",")
    d = base(excitation=[{"kind": "ground", "record": "rec/a.csv", "unit": "g"}])
    s = load(d, tmp_path)
    assert s.excitations[0].at(np.array([t[7]]))[0] == pytest.approx(
        0.1 * np.sin(t[7]) * 9.80665)


BAD = [
    ("unknown top-level key", {"sampletime": 0.1}, "sampletime", "unknown key"),
    ("missing model", {"model": "nowhere.toml"}, "model", "not found"),
    ("non-positive dt", {"dt": 0.0}, "dt", "positive"),
    ("negative dt", {"dt": -0.01}, "dt", "positive"),
    ("sample time not a multiple", {"sample_time": 0.015}, "sample_time", "multiple"),
    ("duration not a multiple", {"duration": 10.05}, "duration", "multiple"),
    ("dt of the wrong unit", {"dt": "0.01 m"}, "dt", "dimension"),
    ("no excitation", {"excitation": []}, "excitation", "at least one"),
    ("bad excitation kind", {"excitation": [{"kind": "tornado"}]}, "excitation[1].kind",
     "unknown excitation kind"),
    ("unknown excitation key", {"excitation": [{"kind": "wind", "amplitude": 1,
                                                "frequency": 1, "gust": 2}]},
     "excitation[1].gust", "unknown key"),
    ("wind profile of the wrong length", {"excitation": [{"kind": "wind", "amplitude": 1,
                                                          "frequency": 1,
                                                          "profile": [1, 2]}]},
     "excitation[1].profile", "levels"),
    ("unknown controller key", {"controller": [{"kind": "passive", "gain": 1}]},
     "controller.passive.gain", "unknown key"),
    ("unknown controller kind", {"controller": [{"kind": "pid"}]}, "controller[1].kind",
     "known: "),
    ("duplicate controller", {"controller": [{"kind": "passive"}, {"kind": "passive"}]},
     "controller[2].name", "duplicate"),
    ("bad Q size", {"controller": [{"kind": "lqr", "Q": [1, 1], "R": 1}]},
     "controller.lqr.Q", "4 diagonal"),
    ("state-feedback gain size", {"controller": [{"kind": "state-feedback",
                                                  "gain": [1, 2, 3]}]},
     "controller.state-feedback.gain", "1x4"),
    ("unknown proportional output", {"controller": [{"kind": "proportional",
                                                     "output": "floor9.disp", "gain": 1}]},
     "controller.proportional.output", "unknown output"),
    ("reference to an unknown controller", {"reference": {"LQ": {"floor1.disp.peak": 1}}},
     "reference.LQ", "no controller"),
    ("reference to an unknown metric", {"reference": {"passive": {"floor1.disp.max": 1}}},
     "reference.passive.floor1.disp.max", "unknown metric"),
    ("force limit of the wrong unit", {"controller": [{"kind": "lqr", "Q": [1, 1, 1, 1],
                                                       "R": 1, "force_limit": "3 m"}]},
     "controller.lqr.force_limit", "dimension"),
]


@pytest.mark.parametrize("what,over,key,reason", BAD, ids=[b[0] for b in BAD])
def test_bad_studies_raise_located_input_errors(tmp_path, what, over, key, reason):
    with pytest.raises(InputError) as info:
        load(base(**over), tmp_path)
    err = info.value
    assert err.file == str(tmp_path / "s.toml"), what
    assert err.key == key, (what, str(err))
    assert reason in err.reason, (what, str(err))
    assert "\n" not in str(err)


def test_missing_model_key(tmp_path):
    d = base()
    del d["model"]
    with pytest.raises(InputError) as info:
        load(d, tmp_path)
    assert info.value.key == "model" and "missing" in info.value.reason


def test_unknown_kind_lists_the_registered_kinds(tmp_path):
    with pytest.raises(InputError) as info:
        load(base(controller=[{"kind": "pid"}]), tmp_path)
    for kind in ("passive", "open-loop", "state-feedback", "lqr", "proportional",
                 "feedforward"):
        assert kind in info.value.reason
    assert set(known_kinds()) <= set(CONTROLLER_KINDS)


# --- registry: conversions from file units -------------------------------------------------

def test_force_limit_in_file_units_and_with_a_unit(tmp_path):
    d = base(controller=[
        {"name": "a", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1, "force_limit": 10},
        {"name": "b", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1,
         "force_limit": "44.482216 kN"}])
    s = load(d, tmp_path)
    assert s.controller("a").force_limit == pytest.approx(10 * KIP)
    assert s.controller("b").force_limit == pytest.approx(10 * KIP, rel=1e-7)
    run = run_study(s, controllers=["a"])[0]
    f = run.result.output("tmd.force")
    assert np.abs(f).max() == pytest.approx(10 * KIP, rel=1e-12)  # it saturates


def test_open_loop_sine_and_points_are_held_at_the_samples(tmp_path):
    d = base(excitation=[{"kind": "wind", "amplitude": 0.0, "frequency": 1.0}], controller=[
        {"name": "sine", "kind": "open-loop",
         "signal": {"kind": "sine", "amplitude": 2.0, "frequency": "0.5 Hz", "phase": 0.3}},
        {"name": "pts", "kind": "open-loop", "signal": [[0, 0], [2, 4], [5, -1]]}])
    s = load(d, tmp_path)
    runs = {r.name: r for r in run_study(s)}
    t = runs["sine"].result.t
    tk = np.floor(t / 0.1 + 1e-9) * 0.1  # zero-order hold at the controller samples
    assert np.allclose(runs["sine"].result.u[:, 0] / KIP, 2.0 * np.sin(np.pi * tk + 0.3),
                       atol=1e-12)
    assert np.allclose(runs["pts"].result.u[:, 0] / KIP, np.interp(tk, [0, 2, 5], [0, 4, -1]),
                       atol=1e-12)


def test_state_feedback_gain_in_file_units_reproduces_table_5_1(tmp_path):
    # the seed's Ex. 5.1 gain (kip, in) given directly: the seed's LQ row of Table 5.1
    d = base(duration=100.0, controller=[
        {"name": "K", "kind": "state-feedback", "gain": [-128.0780, 1.8746, 37.5252, 5.8866]}])
    m = run_study(load(d, tmp_path))[0].metrics
    assert m.value("floor1.disp.peak") / INCH == pytest.approx(0.9148, rel=1e-3)
    assert m.value("floor1.disp.rms") / INCH == pytest.approx(0.4801, rel=1e-3)
    assert m.value("tmd.stroke.peak") / INCH == pytest.approx(20.86, rel=1e-3)
    assert m.value("tmd.stroke.rms") / INCH == pytest.approx(10.03, rel=1e-3)


def test_make_controller_outside_a_study():
    s = load_study(STUDIES / "quickstart.toml")
    c = make_controller({"kind": "proportional", "output": "floor1.disp", "gain": 15},
                        s.plant, file="x.toml", key="controller[1]")
    assert c.name == "proportional"
    assert c.gain == pytest.approx([15 * KIP / INCH])


# --- the seed's reproductions (checked values) --------------------------------------------

def _in(m, name):
    return m.value(name) / INCH


def test_ex4_1_and_ex4_5_wind_reproduce_tables_4_1_and_4_6():
    s = load_study(STUDIES / "ex4_1_wind.toml")
    runs = {r.name: r.metrics for r in run_study(s)}
    P, FF, pas = runs["P"], runs["FF"], runs["passive"]
    # proportional K = 15 (u = +15 zs): 0.9765 / 0.3342 / 26.04 / 11.58
    assert _in(P, "floor1.disp.peak") == pytest.approx(0.9765, rel=1e-3)
    assert _in(P, "floor1.disp.rms") == pytest.approx(0.3342, rel=1e-3)
    assert _in(P, "tmd.stroke.peak") == pytest.approx(26.04, rel=2e-3)
    assert _in(P, "tmd.stroke.rms") == pytest.approx(11.58, rel=1e-3)
    # feedforward u = 0.12 f: 1.868 / 0.977 / 18.40 / 10.02
    assert _in(FF, "floor1.disp.peak") == pytest.approx(1.868, rel=1e-3)
    assert _in(FF, "floor1.disp.rms") == pytest.approx(0.977, rel=1e-3)
    assert _in(FF, "tmd.stroke.peak") == pytest.approx(18.40, rel=2e-3)
    assert _in(FF, "tmd.stroke.rms") == pytest.approx(10.02, rel=1e-3)
    # the seed's passive peak (4.6275 in) does not reproduce: 3.45 in from the same model
    assert _in(pas, "floor1.disp.peak") == pytest.approx(3.45, rel=2e-3)
    assert s.reference["passive"]["floor1.disp.peak"] / INCH == pytest.approx(4.6275)
    # u = K y with the gain in kip/in: the peak force is K times the sampled peak y
    assert P.disp_force_ratio * 15 * KIP / INCH == pytest.approx(1.0, abs=2e-3)


def test_quickstart_lqr_reproduces_table_5_1():
    s = load_study(STUDIES / "quickstart.toml")
    m = run_study(s, controllers=["LQ"])[0].metrics
    assert _in(m, "floor1.disp.peak") == pytest.approx(0.9148, rel=1e-3)
    assert _in(m, "floor1.disp.rms") == pytest.approx(0.4801, rel=1e-3)
    assert _in(m, "tmd.stroke.peak") == pytest.approx(20.86, rel=1e-3)
    assert _in(m, "tmd.stroke.rms") == pytest.approx(10.03, rel=1e-3)
    assert abs(m.balance.residual) < 1e-6


def test_ex4_3_passive_8_story_reproduces_table_4_3():
    s = load_study(STUDIES / "ex4_3_fixed8_wind.toml")
    assert s.options.duration == 20.0
    m = run_study(s)[0].metrics
    seed_drift = [1.9067, 1.9321, 2.0803, 1.9949, 1.8995, 1.7791, 1.5231, 0.9532]  # cm
    ours = [m.value(f"floor{i}.drift.peak") / CM for i in range(1, 9)]
    assert np.allclose(ours, seed_drift, rtol=1e-3, atol=0)
    assert m.value("floor8.disp.peak") / CM == pytest.approx(14.067, rel=1e-3)
    assert m.value("tmd.stroke.peak") / CM == pytest.approx(24.49, rel=2e-3)
    # the reference table in the study holds the same seed numbers
    assert s.reference["passive"]["floor3.drift.peak"] / CM == pytest.approx(2.0803)


def test_a_study_power_limit_holds_for_every_controller(tmp_path):
    """``power_limit`` (model units: kip·in/s here) caps |force × stroke velocity| at the
    samples, checked on the time histories."""
    d = base(power_limit="2 kW", controller=[
        {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1}])
    s = load(d, tmp_path)
    assert s.options.power_limit == pytest.approx(2000.0)
    run = run_study(s)[0]
    k = np.arange(0, len(run.result.t), 10)  # sample instants (Ts = 10 dt)
    p = run.result.output("tmd.power")[k]
    assert np.abs(p).max() <= 2000.0 * (1 + 1e-9)
    assert np.abs(p).max() > 1000.0
    with pytest.raises(InputError, match=r"power_limit"):
        load(base(power_limit="2 kg"), tmp_path)
