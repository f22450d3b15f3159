"""Hostile inputs that used to be accepted as nonsense, exhaust resources or mislead.

Each case is one clear line (an InputError; exit status 2 on the command line), a
correct run with a warning where the input makes nothing act, or a documented refusal.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from conftest import MODELS_DIR

import reatool.evaluation.run as evaluation_run
from reatool.cli import main
from reatool.control.base import Controller
from reatool.dynamics import build_plant
from reatool.errors import InputError
from reatool.evaluation import run_evaluation
from reatool.evaluation.run import pool_size
from reatool.excitation import load_record, read_at2
from reatool.excitation.scaling import scale_list
from reatool.model import load_model, model_from_dict
from reatool.simulation import simulate
from reatool.study import run_study, study_from_dict
from reatool.units import UnitSystem, direction_vector, to_si

SI = {"length": "m", "force": "N", "time": "s"}


def _planar(mass=1e5, stiffness=1e7, damper=None) -> dict:
    d = {"units": SI, "story": [{"mass": mass, "stiffness": stiffness}]}
    if damper is not None:
        d["damper"] = [damper]
    return d


def _element(direction, position, k=1e7) -> dict:
    return {"direction": direction, "position": list(position), "stiffness": k}


def _plan(elements, **level) -> dict:
    lv = {"mass": 1e5, "element": elements, **level}
    if "rotational_inertia" not in lv:
        lv["radius_of_gyration"] = 5.0
    return {"units": SI, "plan": True, "story": [lv]}


FOUR = [_element("x", (0, -10)), _element("x", (0, 10)), _element("y", (-10, 0)),
        _element("y", (10, 0))]


# --- numbers outside any physical range ---------------------------------------------------
@pytest.mark.parametrize("member, value", [
    ("mass", 1e300), ("mass", 1e-300), ("mass", 10 ** 60),
    ("stiffness", 1e300), ("stiffness", 1e-300), ("stiffness", 10 ** 60),
])
def test_absurd_masses_and_stiffnesses_are_refused_naming_the_key(member, value):
    d = _planar(**{member: value})
    with pytest.raises(InputError) as exc:
        model_from_dict(d)
    assert exc.value.key == f"story[1].{member}"
    assert "outside the physical range" in exc.value.reason


def test_a_heavy_story_on_a_soft_spring_is_refused_by_its_frequency():
    # both values plausible on their own; f = sqrt(k/m)/2pi = 1.6e-8 Hz: no structure
    k, m = 1e-3, 1e11
    assert math.sqrt(k / m) / (2 * math.pi) < 1e-6
    with pytest.raises(InputError, match="natural frequency of 1.59e-08 Hz") as exc:
        model_from_dict(_planar(mass=m, stiffness=k))
    assert exc.value.key == "story[1]"


def test_masses_twelve_orders_apart_are_refused():
    d = _planar(mass=1e11, stiffness=1e12, damper={"mass": 1e-2, "stiffness": 1.0})
    with pytest.raises(InputError, match="times smaller") as exc:
        model_from_dict(d)
    assert exc.value.key == "damper[1].mass"


def test_a_tiny_rotational_inertia_is_refused():
    with pytest.raises(InputError) as exc:
        model_from_dict(_plan(FOUR, rotational_inertia=1e-30))
    assert exc.value.key == "story[1].rotational_inertia"


def test_a_small_inertia_within_the_range_is_refused_by_the_torsional_frequency():
    # J = 1e-9 kg m^2 against k_theta = 4 * 1e7 * 100 N m: a 5e7 Hz torsional mode
    kth = 4 * 1e7 * 10.0 ** 2
    assert math.sqrt(kth / 1e-9) / (2 * math.pi) > 1e6
    with pytest.raises(InputError, match="natural frequency") as exc:
        model_from_dict(_plan(FOUR, rotational_inertia=1e-9))
    assert exc.value.key == "story[1]"


@pytest.mark.parametrize("elements, free", [
    ([_element("x", (0, -10)), _element("x", (0, 10))], "translate along 90 deg"),
    ([_element("x", (0, 0)), _element("y", (0, 0)), _element("30 deg", (0, 0))],
     "free to rotate"),
    ([_element("x", (0, 5)), _element("y", (3, 5)), _element([1, 1], (5, 7))],
     "free to rotate"),   # every line through (3, 5)
])
def test_a_plan_level_that_is_a_mechanism_is_refused_naming_it(elements, free):
    with pytest.raises(InputError, match="mechanism") as exc:
        model_from_dict(_plan(elements))
    assert exc.value.key == "story[1]"
    assert free in exc.value.reason


def test_a_centre_of_mass_far_off_the_plate_is_warned_about():
    m = model_from_dict(_plan(FOUR, center_of_mass=[490.0, 0.0]))
    assert any("centre of mass (490, 0) m lies outside" in w for w in m.warnings)
    assert not model_from_dict(_plan(FOUR, center_of_mass=[1.0, 0.0])).warnings


def test_a_direction_of_1e300_degrees_is_refused():
    with pytest.raises(InputError, match="more than a full turn"):
        direction_vector("1e300 deg", key="direction")
    with pytest.raises(InputError, match="more than a full turn"):
        model_from_dict(_plan([*FOUR, _element("1e300 deg", (0, 0))]))
    c, s = direction_vector("-90 deg")
    assert (c, s) == pytest.approx((0.0, -1.0))


def test_every_shipped_model_passes_the_checks():
    for path in sorted(MODELS_DIR.glob("*.toml")):
        load_model(path)


# --- numpy numbers in the Python API ------------------------------------------------------
def test_numpy_scalars_are_numbers():
    assert to_si(np.int64(3), "length", UnitSystem()) == 3.0
    assert to_si(np.float32(0.5), "length", UnitSystem()) == 0.5
    m = model_from_dict({"story": [{"mass": np.int64(20), "stiffness": np.int32(4000)}]})
    assert (m.levels[0].mass, m.levels[0].stiffness) == (20.0, 4000.0)
    with pytest.raises(InputError, match="expected a number"):
        to_si(np.bool_(True), "length", UnitSystem())
    three = [{"mass": 1e5, "stiffness": 1e8}] * 3
    a = model_from_dict({"damping": {"ratio": np.float32(0.02),
                                     "modes": [np.int64(1), np.int64(2)]}, "story": three})
    b = model_from_dict({"damping": {"ratio": float(np.float32(0.02)), "modes": [1, 2]},
                         "story": three})
    assert a.rayleigh == b.rayleigh


# --- AT2 headers ----------------------------------------------------------------------------
def _at2(tmp_path, header4: str, values=(0.01, 0.02, -0.01, 0.0, 0.015), lines3=None):
    head = lines3 if lines3 is not None else ["PEER NGA", "test record", "ACCELERATION IN G"]
    p = tmp_path / "rec.AT2"
    p.write_text("\n".join([*head, header4, " ".join(f"{v:.6e}" for v in values)]) + "\n")
    return p


@pytest.mark.parametrize("header, reason", [
    ("NPTS=     5, DT= 1e300 SEC", "outside 1e-05 to 1 s"),
    ("NPTS=     5, DT= 1e-15 SEC", "outside 1e-05 to 1 s"),
    ("NPTS= 5.7, DT= .0100 SEC", "must be a whole number of samples"),
    ("NPTS= 500.7, DT= .0100 SEC", "must be a whole number of samples"),
    ("5.5   0.0100   NPTS, DT", "must be a whole number of samples"),
])
def test_absurd_at2_headers_are_refused(tmp_path, header, reason):
    with pytest.raises(InputError, match=reason):
        read_at2(_at2(tmp_path, header))


def test_a_truncated_at2_header_says_so(tmp_path):
    # the header lost its lines: line 4 holds data, which used to read as "DT = -0.04"
    p = _at2(tmp_path, "  -.4000000E-01   .3000000E-01   .2000000E-01",
             lines3=["PEER NGA", "   .1000000E-01   .2000000E-01", "   .3000000E-01"])
    with pytest.raises(InputError, match="the header is truncated or unreadable"):
        read_at2(p)


def test_good_at2_headers_still_read(tmp_path):
    assert read_at2(_at2(tmp_path, "NPTS=     5, DT=   .0050 SEC,")).dt == 0.005
    assert read_at2(_at2(tmp_path, "5   0.0200   NPTS, DT")).dt == 0.02
    assert read_at2(_at2(tmp_path, "NPTS= 5., DT= 1.0D-02 SEC")).n == 5


# --- excitations and controllers that never act: a warning -----------------------------------
def _study(excitation: dict, controllers: list[dict] | None = None, **top) -> dict:
    return {"name": "t", "model": str(MODELS_DIR / "sdof_tmd.toml"), "hysteresis": False,
            "nonlinear": False, "duration": 2.0, "dt": 0.01, "sample_time": 0.1,
            "excitation": [excitation],
            "controller": controllers or [{"name": "passive", "kind": "passive"}], **top}


WIND = {"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}


@pytest.mark.parametrize("change, member", [
    ({"profile": [0]}, "profile"), ({"harmonics": [0, 0]}, "harmonics"),
    ({"amplitude": 0}, "amplitude"),
])
def test_a_wind_that_exerts_no_force_is_warned_about(change, member):
    st = study_from_dict(_study({**WIND, **change}))
    (w,) = st.warnings
    assert f"excitation[1].{member}" in w and "never acts" in w or "loads no level" in w
    assert not study_from_dict(_study(WIND)).warnings


def _text_record(tmp_path, values) -> str:
    p = tmp_path / "rec.txt"
    p.write_text("\n".join(f"{v}" for v in values) + "\n")
    return str(p)


@pytest.mark.parametrize("values, reason", [
    ([0.0] * 500, "all zero"), ([0.1, 0.2], "only 2 samples"),
])
def test_records_that_never_act_are_warned_about(tmp_path, values, reason):
    ex = {"kind": "ground", "record": _text_record(tmp_path, values), "unit": "g",
          "record_dt": 0.01}
    st = study_from_dict(_study(ex))
    (w,) = st.warnings
    assert "excitation[1].record" in w and reason in w
    ex["record"] = _text_record(tmp_path, np.sin(np.arange(500) * 0.1))
    assert not study_from_dict(_study(ex)).warnings


NN = {"name": "NN", "kind": "neural", "inputs": ["floor1.disp"], "input_scale": 1.0,
      "output_gain": 10}


def test_a_neural_network_too_large_for_memory_is_refused_before_allocating():
    with pytest.raises(InputError, match="needs about .* more than") as exc:
        study_from_dict(_study(WIND, [{**NN, "hidden": 100_000_000}]))
    assert exc.value.key == "controller.NN.hidden"


def test_a_neural_network_with_zero_input_scale_warns_that_it_never_acts():
    st = study_from_dict(_study(WIND, [{**NN, "input_scale": 0}]))
    (run,) = run_study(st)
    assert any("input_scale is zero" in w for w in run.controller.warnings)
    assert float(np.abs(run.result.u).max()) == 0.0  # indeed: no command at all
    (run,) = run_study(study_from_dict(_study(WIND, [NN])))
    assert not run.controller.warnings and float(np.abs(run.result.u).max()) > 0.0


def test_feedforward_of_the_wind_in_a_ground_motion_study_warns():
    quake = {"kind": "ground", "record": "elcentro"}
    ff = {"name": "FF", "kind": "feedforward", "gain": 0.12}
    (run,) = run_study(study_from_dict(_study(quake, [ff])))
    assert any("no excitation of the run loads" in w for w in run.controller.warnings)
    assert float(np.abs(run.result.u).max()) == 0.0
    (run,) = run_study(study_from_dict(_study(quake, [{**ff, "disturbance": "ground.acc"}])))
    assert not run.controller.warnings


# --- the Python API: shortcuts and types -----------------------------------------------------
def test_a_record_name_is_an_excitation_in_simulate():
    plant = build_plant(load_model(MODELS_DIR / "sdof_tmd.toml"), hysteresis=False)
    res = simulate(plant, Controller(name="passive"), "elcentro", duration=2.0, dt=0.01)
    ref = simulate(plant, Controller(name="passive"), load_record("elcentro"), duration=2.0,
                   dt=0.01)
    assert np.array_equal(res.x, ref.x) and np.abs(res.x).max() > 0
    with pytest.raises(InputError, match="expected an excitation .* got int 3"):
        simulate(plant, Controller(name="passive"), [3], duration=2.0, dt=0.01)


def test_build_plant_refuses_a_string_for_hysteresis():
    model = load_model(MODELS_DIR / "sdof_tmd.toml")
    with pytest.raises(InputError, match="expected True or False, got 'no'"):
        build_plant(model, hysteresis="no")
    assert "floor1.bw" not in build_plant(model, hysteresis=False).state_names


# --- the command line -------------------------------------------------------------------------
SDOF = str(MODELS_DIR / "sdof_tmd.toml")


@pytest.mark.parametrize("mu", ["1e6", "-0.02", "0", "nan"])
def test_design_refuses_a_mass_ratio_outside_0_1(mu, capsys):
    assert main(["design", SDOF, "--tmd", "tmd", "--mass-ratio", mu]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "the mass ratio must be in (0, 1]" in err


def test_design_tunes_a_sensible_mass_ratio(capsys):
    assert main(["design", SDOF, "--tmd", "tmd", "--mass-ratio", "0.05", "--json"]) == 0


def test_scales_far_beyond_an_intensity_are_refused():
    with pytest.raises(InputError, match="not an intensity factor") as exc:
        scale_list([0.5, 1e300])
    assert exc.value.key == "scales[2]"
    assert scale_list([0.25, 4.0]) == (0.25, 4.0)


QUAKE = str(Path(__file__).parent.parent / "studies" / "ex5_2_quake.toml")


def test_evaluate_refuses_an_empty_criteria_list(tmp_path, capsys):
    assert main(["evaluate", QUAKE, "--suite", "elcentro", "--criteria", "",
                 "--out", str(tmp_path / "e"), "--no-plots"]) == 2
    assert "give at least one criterion" in capsys.readouterr().err
    with pytest.raises(InputError, match="at least one criterion"):
        run_evaluation(QUAKE, "elcentro", criteria=[])


def test_evaluate_refuses_to_resume_for_criteria_it_did_not_compute(tmp_path, capsys):
    out = str(tmp_path / "e")
    base = ["evaluate", QUAKE, "--suite", "elcentro", "--out", out, "--no-plots"]
    assert main([*base, "--criteria", "J1", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main([*base, "--criteria", "J2", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "the finished points have no J2" in err and err.count("\n") == 1
    assert main([*base, "--criteria", "J1", "--resume", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    j1 = doc["summary"]["LQ"]["J1"]["max"]  # the stored value, not a dash
    assert isinstance(j1, float) and j1 > 0
    assert j1 == first["summary"]["LQ"]["J1"]["max"]


def test_the_pool_is_no_larger_than_the_work_and_the_cpus(tmp_path, monkeypatch):
    assert pool_size(100_000, 1, cpus=2) == 1
    assert pool_size(100_000, 3, cpus=2) == 2
    assert pool_size(3, 10, cpus=8) == 3
    seen = []
    monkeypatch.setattr(evaluation_run, "run_in_pool",
                        lambda fn, calls, workers, finish: seen.append(workers) or
                        [finish(fn(*c)) for c in calls])
    monkeypatch.setattr(evaluation_run.os, "sched_getaffinity", lambda pid: {0, 1},
                        raising=False)
    run_evaluation(QUAKE, "elcentro", scales=[1.0], criteria=["J1"], workers=100_000,
                   out=tmp_path / "one")
    assert seen == []  # one point: no pool at all
    run_evaluation(QUAKE, "elcentro", scales=[0.5, 1.0, 2.0], criteria=["J1"],
                   workers=100_000, out=tmp_path / "three")
    assert seen == [2]


def test_an_evaluation_whose_every_run_fails_exits_1(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(f"""name = "unstable"
model = "{SDOF}"
hysteresis = false
nonlinear = false
duration = 5.0
dt = 0.01
sample_time = 0.01
baseline = "P"
[[excitation]]
kind = "ground"
record = "elcentro"
[[controller]]
name = "P"
kind = "proportional"
output = "floor1.disp"
gain = -1e9
""")
    assert main(["evaluate", str(study), "--suite", "elcentro", "--out",
                 str(tmp_path / "e")]) == 1
    assert "runs failed" in capsys.readouterr().err


# --- check of a tall building: fast, and the same lowest modes -----------------------------
def _tall(n: int, hysteresis: bool = False) -> str:
    lines = ['units = { length = "m", force = "N", time = "s" }']
    for i in range(n):
        lines += ["[[story]]", "mass = 3.0e5", f"stiffness = {4.0e8 - 1.0e5 * i}",
                  "damping = 2.0e5"]
        if hysteresis and i == 0:
            lines += ["[story.hysteresis]", "alpha = 0.1", "A = 0.5", "beta = 0.5",
                      "gamma = 0.5", "n = 1", "yield_displacement = 0.02"]
    lines += ["[[damper]]", "mass = 1.0e6", "stiffness = 5.0e5", "damping = 4.0e4"]
    return "\n".join(lines) + "\n"


def _tall_reference(n: int, tangent: float = 1.0, damped: bool = True):
    """|λ|/2π, ζ of the chain with its top damper, assembled here (ground coordinates)."""
    m = np.array([3.0e5] * n + [1.0e6])
    k = np.array([4.0e8 - 1.0e5 * i for i in range(n)] + [5.0e5])
    k[0] *= tangent  # a Bouc-Wen story at rest: (alpha + (1 - alpha) A) k
    c = np.array([2.0e5] * n + [4.0e4]) * damped
    K, C = np.zeros((n + 1, n + 1)), np.zeros((n + 1, n + 1))
    for j in range(n + 1):
        par = j - 1 if j < n else n - 1
        for mat, v in ((K, k[j]), (C, c[j])):
            mat[j, j] += v
            if par >= 0:
                mat[par, par] += v
                mat[j, par] -= v
                mat[par, j] -= v
    A = np.block([[np.zeros((n + 1, n + 1)), np.eye(n + 1)],
                  [-K / m[:, None], -C / m[:, None]]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)


@pytest.mark.parametrize("hysteresis", [False, True])
def test_check_of_a_tall_building_reports_its_lowest_modes(tmp_path, capsys, hysteresis):
    n = 250  # beyond the dense limit
    path = tmp_path / "tall.toml"
    path.write_text(_tall(n, hysteresis))
    assert main(["check", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert "lowest 20 modes of 251" in doc["modes_note"]
    f_ref, z_ref = _tall_reference(n, 0.1 + 0.9 * 0.5 if hysteresis else 1.0)
    np.testing.assert_allclose(doc["frequencies_hz"], f_ref[:20], rtol=1e-9)
    np.testing.assert_allclose(doc["damping_ratios"], z_ref[:20], rtol=1e-7)
    f_und, _ = _tall_reference(n, 0.1 + 0.9 * 0.5 if hysteresis else 1.0, damped=False)
    np.testing.assert_allclose(doc["undamped_frequencies_hz"], f_und[:20], rtol=1e-9)
    assert main(["check", str(path)]) == 0
    text = capsys.readouterr().out
    assert "(the lowest 20 modes of 251 degrees of freedom" in text
    assert f"{f_ref[19]:8.4f}" in text.splitlines()[-1]


def test_check_of_a_2000_story_building_takes_seconds(tmp_path):
    path = tmp_path / "tall.toml"
    path.write_text(_tall(2000))
    t0 = time.process_time()
    assert main(["check", str(path), "--json"]) == 0
    assert time.process_time() - t0 < 20.0  # was > 120 s (600 stories: 89 s)


def test_check_of_a_tall_plan_building_reports_its_lowest_modes(tmp_path, capsys):
    n, m, J, k, e = 70, 3.0e5, 3.0e5 * 40.0, 2.0e8, (1.0, -0.5)
    els = [("x", (0.0, -10.0)), ("x", (0.0, 10.0)), ("y", (-10.0, 0.0)), ("y", (10.0, 0.0))]
    lines = ['units = { length = "m", force = "N", time = "s" }', "plan = true"]
    for _ in range(n):
        lines += ["[[story]]", f"mass = {m}", f"rotational_inertia = {J}",
                  f"center_of_mass = [{e[0]}, {e[1]}]"]
        for d, (px, py) in els:
            lines += ["[[story.element]]", f'direction = "{d}"', f"position = [{px}, {py}]",
                      f"stiffness = {k}", "damping = 1.0e5"]
    path = tmp_path / "plan.toml"
    path.write_text("\n".join(lines) + "\n")
    assert main(["check", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert "of 210 degrees of freedom" in doc["modes_note"]
    # K phi = w^2 M phi, assembled here: rows a = [c, s, s px - c py], mass about the origin
    Kl = sum(k * np.outer(a, a) for a in ([1, 0, 10.0], [1, 0, -10.0], [0, 1, -10.0],
                                          [0, 1, 10.0]))
    Ml = np.array([[m, 0, -m * e[1]], [0, m, m * e[0]],
                   [-m * e[1], m * e[0], J + m * (e[0] ** 2 + e[1] ** 2)]])
    K, M = np.zeros((3 * n, 3 * n)), np.kron(np.eye(n), Ml)
    for i in range(n):
        b = slice(3 * i, 3 * i + 3)
        K[b, b] += Kl
        if i > 0:
            c = slice(3 * i - 3, 3 * i)
            K[c, c] += Kl
            K[b, c] -= Kl
            K[c, b] -= Kl
    f_ref = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)) / (2 * np.pi)
    np.testing.assert_allclose(doc["undamped_frequencies_hz"], f_ref[:20], rtol=1e-9)
