"""Model files: loading with units into SI, defaults, and one-line errors for bad input."""

from __future__ import annotations

import math

import pytest
from conftest import GOOD_MODEL, MODELS_DIR, BadCase

from reatool.errors import InputError
from reatool.model import load_model, model_from_dict

# Unit factors written out here, independent of pint.
KIP = 4448.2216152605  # N
INCH = 0.0254  # m
KIP_MASS = KIP / INCH  # kg in one kip*s^2/in


def test_good_model_in_si(load_text):
    m = load_text(GOOD_MODEL)
    assert m.name == "two-story test building"
    assert m.coordinates == "interstory"
    assert [lv.name for lv in m.levels] == ["base", "floor1", "floor2"]
    assert m.base is not None and m.base.is_base
    assert [s.name for s in m.stories] == ["floor1", "floor2"]
    f1 = m.levels[1]
    assert f1.mass == pytest.approx(104.0 * KIP_MASS, rel=1e-12)
    assert f1.damping == pytest.approx(2.08 * KIP / INCH, rel=1e-12)
    assert f1.stiffness == pytest.approx(104.0 * KIP / INCH, rel=1e-12)
    hy = f1.hysteresis
    assert (hy.alpha, hy.A, hy.beta, hy.gamma, hy.n) == (0.1, 1.0, 0.18, 0.18, 2.0)
    assert hy.yield_displacement == pytest.approx(INCH, rel=1e-12)
    assert m.levels[2].hysteresis is None
    tmd, bmd = m.dampers
    assert (tmd.name, tmd.host, bmd.name, bmd.host) == ("tmd", "floor2", "bmd", "base")
    act = tmd.actuator
    assert act.inertia == pytest.approx(0.1)
    assert act.damping == pytest.approx(5.34e-4)  # rad is dimensionless
    assert act.screw_pitch == pytest.approx(3.3e-3)
    assert act.ratio == pytest.approx(2 * math.pi / 3.3e-3, rel=1e-12)
    assert bmd.actuator is None
    assert bmd.mass == pytest.approx(3.0 * KIP_MASS, rel=1e-12)


def test_defaults(load_text):
    m = load_text('[[story]]\nmass = 2.0\nstiffness = 3.0\n[[story]]\nmass = 1.0\n'
                  'stiffness = 4.0\n[[damper]]\nmass = 0.1\nstiffness = 0.2\n', name="plain.toml")
    assert m.name == "plain"  # file stem
    assert m.coordinates == "interstory"
    assert m.units.length == "m" and m.units.force == "N" and m.units.time == "s"
    assert [s.name for s in m.stories] == ["floor1", "floor2"]
    assert m.base is None
    (d,) = m.dampers
    assert (d.name, d.host, d.damping, d.actuator) == ("damper1", "floor2", 0.0, None)
    assert m.levels[0].damping == 0.0 and m.levels[0].hysteresis is None


def test_quantity_strings_carry_their_units(load_text):
    text = GOOD_MODEL.replace("mass = 104.0", 'mass = "104 kip*s^2/in"').replace(
        "stiffness = 90.0", 'stiffness = "90 kN/m"')
    m = load_text(text)
    assert m.levels[1].mass == pytest.approx(104.0 * KIP_MASS, rel=1e-12)
    assert m.levels[2].stiffness == pytest.approx(90e3, rel=1e-12)
    # a bare "g" in a mass is the gram (only accelerations read g as gravity)
    m = load_text(GOOD_MODEL.replace("mass = 3.0", 'mass = "5000 g"'))
    assert m.dampers[1].mass == pytest.approx(5.0)


@pytest.mark.parametrize("pitch", ["3.3 mm/rev", "3.3 mm / rev", "3.3 mm/revolution",
                                   "3.3 mm/turn", "0.33 cm", "3.3e-3 m"])
def test_screw_pitch_per_revolution(load_text, pitch):
    ref = load_text(GOOD_MODEL).dampers[0].actuator
    act = load_text(GOOD_MODEL.replace('"3.3 mm"', f'"{pitch}"')).dampers[0].actuator
    assert act.screw_pitch == pytest.approx(3.3e-3, rel=1e-12)
    assert act.ratio == pytest.approx(ref.ratio, rel=1e-12)


def test_efficiency_enters_the_ratio_in_the_seed_reading(load_text):
    act = load_text(GOOD_MODEL.replace("screw_efficiency = 1.0", "screw_efficiency = 0.9\n"
                                       'screw_model = "ratio"')).dampers[0].actuator
    assert act.ratio == pytest.approx(2 * math.pi * 0.9 / 3.3e-3, rel=1e-12)
    assert not act.lossy


def test_efficiency_is_a_loss_by_default(load_text):
    act = load_text(GOOD_MODEL.replace("screw_efficiency = 1.0", "screw_efficiency = 0.9")
                    ).dampers[0].actuator
    assert act.ratio == pytest.approx(2 * math.pi / 3.3e-3, rel=1e-12)
    assert act.screw_model == "loss" and act.backdrive == 0.9 and act.lossy
    act = load_text(GOOD_MODEL.replace("screw_efficiency = 1.0", "screw_efficiency = 0.9\n"
                                       "backdrive_efficiency = 0.8\n"
                                       'loss_smoothing = "2 mm/s"')).dampers[0].actuator
    assert (act.backdrive, act.loss_smoothing) == (0.8, pytest.approx(2e-3))


def test_shipped_models_load():
    files = sorted(MODELS_DIR.glob("*.toml"))
    assert len(files) >= 6
    for path in files:
        m = load_model(path)
        assert m.stories and m.dampers, path
    fixed = load_model(MODELS_DIR / "fixed8_tmd.toml")
    assert [s.stiffness for s in fixed.stories] == pytest.approx(
        [3.40e8, 3.26e8, 2.85e8, 2.69e8, 2.43e8, 2.07e8, 1.69e8, 1.37e8])
    assert fixed.dampers[0].mass == pytest.approx(172.8e3)
    assert fixed.dampers[0].stiffness == pytest.approx(843.97e3)


def test_model_from_dict_matches_file(model_dict):
    data = model_dict("sdof_tmd_rea")
    a = model_from_dict(data, source="x.toml")
    b = load_model(MODELS_DIR / "sdof_tmd_rea.toml")
    assert a.levels == b.levels and a.dampers == b.dampers and a.units == b.units


def test_bad_input_error(bad_case: BadCase, bad_file):
    with pytest.raises(InputError) as info:
        load_model(bad_file)
    err = info.value
    text = str(err)
    assert "\n" not in text
    assert bad_file.name in text
    assert err.file is not None and err.file.endswith(bad_file.name)
    assert bad_case.reason in err.reason
    assert err.key == bad_case.key
    where = f"{bad_file.name}: {bad_case.key}: " if bad_case.key else f"{bad_file.name}: "
    assert text.endswith(where + err.reason)


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ("alpha = 0.1", "alpha = 1.5", "story[1].hysteresis.alpha", "[0, 1]"),
        ("n = 2", "n = 0.5", "story[1].hysteresis.n", "at least 1"),
        ("yield_displacement = 1.0", "yield_displacement = 0", "story[1].hysteresis"
         ".yield_displacement", "positive"),
        ("screw_efficiency = 1.0", "screw_efficiency = 1.2", "damper[1].actuator"
         ".screw_efficiency", "exceed 1"),
        ("screw_efficiency = 1.0", "backdrive_efficiency = 1.1", "damper[1].actuator"
         ".backdrive_efficiency", "exceed 1"),
        ("screw_efficiency = 1.0", 'screw_model = "lossy"', "damper[1].actuator"
         ".screw_model", "must be one of"),
        ("screw_efficiency = 1.0", 'screw_model = "ratio"\nbackdrive_efficiency = 0.9',
         "damper[1].actuator.backdrive_efficiency", "applies to"),
        ("screw_efficiency = 1.0", 'loss_smoothing = "1 mm"', "damper[1].actuator"
         ".loss_smoothing", "dimension"),
        ('screw_pitch = "3.3 mm"', 'screw_pitch = "3.3"', "damper[1].actuator.screw_pitch",
         "no unit"),
        ("mass = 104.0", "mass = nan", "story[1].mass", "finite"),
        ("mass = 104.0", "mass = [1.0]", "story[1].mass", "expected a number"),
        ('name = "floor1"', 'name = "base"', "story[1].name", "not a valid name"),
        ('name = "floor1"', 'name = 3', "story[1].name", "expected a string"),
        (None, "damper = 3\n" + GOOD_MODEL.split("[[damper]]")[0], "damper",
         "array of tables"),
    ],
)
def test_more_bad_values(write_toml, old, new, key, reason):
    if old is None:
        text = new
    else:
        assert old in GOOD_MODEL
        text = GOOD_MODEL.replace(old, new, 1)
    path = write_toml(text, name="bad.toml")
    with pytest.raises(InputError) as info:
        load_model(path)
    assert info.value.key == key
    assert reason in info.value.reason
    assert "bad.toml" in str(info.value)


def test_base_cannot_be_hysteretic(write_toml):
    path = write_toml(GOOD_MODEL.replace("stiffness = 20.0", "stiffness = 20.0\n"
                                         "[base.hysteresis]\nalpha = 0.1\nbeta = 0.1\n"
                                         "gamma = 0.1\nn = 1\nyield_displacement = 1.0"))
    with pytest.raises(InputError) as info:
        load_model(path)
    assert info.value.key == "base.hysteresis"
    assert "unknown key" in info.value.reason


def test_model_from_dict_without_file_names_the_key():
    with pytest.raises(InputError) as info:
        model_from_dict({"story": [{"mass": 1.0}]})
    assert str(info.value) == "story[1].stiffness: missing required key"


def test_model_from_dict_leaves_its_input_alone(model_dict):
    """Regression: "3.3 mm/rev" used to be rewritten in the caller's dict."""
    import copy

    data = model_dict("sdof_tmd_rea")
    data["damper"][0]["actuator"]["screw_pitch"] = "3.3 mm/rev"
    before = copy.deepcopy(data)
    m = model_from_dict(data, source="x.toml")
    assert data == before
    assert m.dampers[0].actuator.screw_pitch == pytest.approx(3.3e-3)
    assert model_from_dict(data).dampers == m.dampers
