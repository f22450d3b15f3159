"""Buildings that move in plan: the plan kinematics against independent
assemblies — planar models for a symmetric plan, a scipy generalized eigenproblem built
here from the documented formulas for an eccentric one, a rotated building for a damper
along 30° — the energy balance of plan runs, and the bad inputs."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from reatool.analysis import energy_balance
from reatool.cli import main
from reatool.control.basic import Passive, StateFeedback
from reatool.dynamics import build_plant, linearize, modal_analysis
from reatool.errors import InputError
from reatool.excitation import Wind, load_record
from reatool.model import model_from_dict
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions

M = [3.0e5, 2.8e5, 2.5e5]          # floor masses [kg]
KX = [4.0e8, 3.5e8, 3.0e8]         # total x stiffness per story [N/m]
KY = [3.0e8, 2.6e8, 2.2e8]
CX = [4.0e5, 3.5e5, 3.0e5]         # total x damping per story [N s/m]
CY = [3.0e5, 2.6e5, 2.2e5]
A, B = 12.0, 8.0                   # y-frames at x = ±A, x-frames at y = ±B [m]
RG = 7.0                           # radius of gyration [m]
OPT = RunOptions(duration=8.0, dt=0.01, sample_time=0.01)


def rot(v, angle):
    c, s = math.cos(angle), math.sin(angle)
    return [c * v[0] - s * v[1], s * v[0] + c * v[1]]


def plan_dict(com=(0.0, 0.0), damping=True, dampers=(), angle=0.0, extra=None):
    """A 3-story plan model (SI), every point and direction rotated by ``angle``."""
    stories = []
    for i in range(3):
        f = 1.0 if damping else 0.0
        els = [
            {"name": "xs", "direction": rot([1, 0], angle), "position": rot([0.0, -B], angle),
             "stiffness": KX[i] / 2, "damping": f * CX[i] / 2},
            {"name": "xn", "direction": rot([1, 0], angle), "position": rot([3.0, B], angle),
             "stiffness": KX[i] / 2, "damping": f * CX[i] / 2},
            {"name": "yw", "direction": rot([0, 1], angle), "position": rot([-A, 1.0], angle),
             "stiffness": KY[i] / 2, "damping": f * CY[i] / 2},
            {"name": "ye", "direction": rot([0, 1], angle), "position": rot([A, -2.0], angle),
             "stiffness": KY[i] / 2, "damping": f * CY[i] / 2},
        ]
        stories.append({"name": f"floor{i + 1}", "mass": M[i],
                        "rotational_inertia": M[i] * RG ** 2,
                        "center_of_mass": rot(list(com), angle), "element": els})
    d = {"plan": True, "story": stories, "damper": copy.deepcopy(list(dampers))}
    for dm in d["damper"]:
        dm["position"] = rot(dm["position"], angle)
        if isinstance(dm["direction"], list):
            dm["direction"] = rot(dm["direction"], angle)
    d.update(extra or {})
    return d


def planar_dict(mass, k, c, damper=None):
    d = {"story": [{"name": f"floor{i + 1}", "mass": mass[i], "stiffness": k[i],
                    "damping": c[i]} for i in range(3)]}
    if damper is not None:
        d["damper"] = [damper]
    return d


def freqs(plant):
    return np.sort(modal_analysis(linearize(plant)).frequencies_hz)


TMD = {"name": "tmd", "host": "floor3", "mass": 1.5e4, "stiffness": 1.2e6, "damping": 2.0e4}


# --- symmetric plan: x, y and torsion decouple into the planar models -------------------

def test_a_symmetric_plan_decouples_into_the_planar_models():
    # x-frames at y = ±B and y-frames at x = ±A (the element points along their own
    # lines are anywhere: xn at x = 3, yw at y = 1); centre of mass at the origin, a
    # damper at the origin along x
    plan = build_plant(model_from_dict(plan_dict(dampers=[
        {**TMD, "position": [0.0, 0.0], "direction": [1.0, 0.0]}])))
    px = build_plant(model_from_dict(planar_dict(M, KX, CX, TMD)))
    py = build_plant(model_from_dict(planar_dict(M, KY, CY)))
    J = [m * RG ** 2 for m in M]
    kt = [KX[i] * B ** 2 + KY[i] * A ** 2 for i in range(3)]  # Σ k a₃², a₃ = s pₓ − c p_y
    ct = [CX[i] * B ** 2 + CY[i] * A ** 2 for i in range(3)]
    pt = build_plant(model_from_dict(planar_dict(J, kt, ct)))
    expect = np.sort(np.concatenate([freqs(px), freqs(py), freqs(pt)]))
    assert np.allclose(freqs(plan), expect, rtol=1e-10, atol=0)

    rec = load_record("elcentro").truncated(8.0)
    for direction, planar, key in (("x", px, "disp_x"), ("y", py, "disp_y")):
        along = (1.0, 0.0) if direction == "x" else (0.0, 1.0)
        res = simulate(plan, Passive(), [replace(rec, direction=along)], OPT,
                       nonlinear=False)
        ref = simulate(planar, Passive(), [rec], OPT, nonlinear=False)
        for i in range(3):
            y, yr = res.output(f"floor{i + 1}.{key}"), ref.output(f"floor{i + 1}.disp")
            assert np.max(np.abs(y - yr)) <= 1e-10 * np.max(np.abs(yr))
            assert np.max(np.abs(res.output(f"floor{i + 1}.rot"))) <= 1e-10 * np.max(
                np.abs(yr)) / A
            other = "disp_y" if key == "disp_x" else "disp_x"
            assert np.max(np.abs(res.output(f"floor{i + 1}.{other}"))) <= 1e-10 * np.max(
                np.abs(yr))
        if direction == "x":
            s, sr = res.output("tmd.stroke"), ref.output("tmd.stroke")
            assert np.max(np.abs(s - sr)) <= 1e-10 * np.max(np.abs(sr))


# --- eccentric plan: frequencies from an independent assembly ---------------------------

def assemble(d):
    """K and M of a fixed-base plan model dict from the documented formulas."""
    n = 3 * len(d["story"])
    K, Mm = np.zeros((n, n)), np.zeros((n, n))
    for i, st in enumerate(d["story"]):
        m, J = st["mass"], st["rotational_inertia"]
        ex, ey = st["center_of_mass"]
        Mm[3 * i:3 * i + 3, 3 * i:3 * i + 3] = [[m, 0, -m * ey], [0, m, m * ex],
                                                [-m * ey, m * ex, J + m * (ex ** 2 + ey ** 2)]]
        for e in st["element"]:
            c, s = np.array(e["direction"]) / np.hypot(*e["direction"])
            px, py = e["position"]
            a = np.zeros(n)
            a[3 * i:3 * i + 3] = [c, s, s * px - c * py]
            if i > 0:
                a[3 * i - 3:3 * i] = [-c, -s, -(s * px - c * py)]
            K += e["stiffness"] * np.outer(a, a)
    return K, Mm


def test_eccentric_frequencies_equal_an_independent_generalized_eigenproblem():
    d = plan_dict(com=(2.5, -1.2), damping=False)
    d["story"][1]["element"][2]["direction"] = [math.cos(0.4), math.sin(0.4)]  # 0.4 rad
    d["story"][2]["center_of_mass"] = [-1.0, 3.0]
    K, Mm = assemble(d)
    w2 = scipy.linalg.eigh(K, Mm, eigvals_only=True)
    expect = np.sqrt(w2) / (2 * np.pi)
    got = freqs(build_plant(model_from_dict(d)))
    assert np.allclose(got, expect, rtol=1e-8, atol=0)
    # an eccentric plan couples: every mode moves in y and twists
    assert not np.allclose(got, freqs(build_plant(model_from_dict(plan_dict(damping=False)))))


# --- a damper along 30° is the x-damper of the rotated building -------------------------

def test_a_damper_along_30_degrees_equals_the_x_damper_of_a_rotated_building():
    th = math.radians(30)
    damper = {**TMD, "position": [6.0, 4.0], "direction": [1.0, 0.0]}
    # building B: the damper along x; building A: B rotated by +30° about the origin,
    # its damper along 30° (read from an angle string)
    dB = plan_dict(com=(1.5, -0.8), dampers=[damper])
    dA = plan_dict(com=(1.5, -0.8), dampers=[damper], angle=th)
    dA["damper"][0]["direction"] = "30 deg"
    pA, pB = (build_plant(model_from_dict(d)) for d in (dA, dB))
    assert np.allclose(freqs(pA), freqs(pB), rtol=1e-10, atol=0)
    rec = load_record("elcentro").truncated(8.0)
    ra = simulate(pA, Passive(), [replace(rec, direction=(math.cos(th), math.sin(th)))],
                  OPT, nonlinear=False)
    rb = simulate(pB, Passive(), [rec], OPT, nonlinear=False)  # x by default
    sb = rb.output("tmd.stroke")
    assert np.max(np.abs(ra.output("tmd.stroke") - sb)) <= 1e-9 * np.max(np.abs(sb))
    for i in (1, 3):
        xb, yb = rb.output(f"floor{i}.disp_x"), rb.output(f"floor{i}.disp_y")
        xa, ya = rot([xb, yb], th)
        scale = np.max(np.abs(xb))
        assert np.max(np.abs(ra.output(f"floor{i}.disp_x") - xa)) <= 1e-9 * scale
        assert np.max(np.abs(ra.output(f"floor{i}.disp_y") - ya)) <= 1e-9 * scale
        assert np.max(np.abs(ra.output(f"floor{i}.rot") - rb.output(f"floor{i}.rot"))) \
            <= 1e-9 * np.max(np.abs(rb.output(f"floor{i}.rot")))


# --- energy balance ---------------------------------------------------------------------

@pytest.mark.parametrize("base", [False, True])
def test_energy_balance_of_plan_runs_closes(base):
    d = plan_dict(com=(2.0, 1.0), dampers=[
        {**TMD, "name": "tx", "position": [A, B], "direction": "x"},
        {**TMD, "name": "ty", "position": [A, B], "direction": "y",
         "actuator": {"inertia": 0.1, "damping": 5e-4, "screw_pitch": 0.01}}],
        extra={"rayleigh": {"alpha": 0.05, "beta": 1e-4}})
    for st in d["story"]:
        for e in st["element"]:
            e["damping"] = 0.0
    if base:
        d["base"] = {"mass": 4e5, "rotational_inertia": 4e5 * 50.0, "center_of_mass": [0, 0],
                     "element": [{"name": "iso_x", "direction": "x", "position": [0, 0],
                                  "stiffness": 2e7, "damping": 1e5},
                                 {"name": "iso_y1", "direction": "y", "position": [-A, 0],
                                  "stiffness": 1e7, "damping": 5e4},
                                 {"name": "iso_y2", "direction": "y", "position": [A, 0],
                                  "stiffness": 1e7, "damping": 5e4}]}
    plant = build_plant(model_from_dict(d))
    rec = load_record("elcentro")
    ex = [rec, replace(rec, direction=(0.0, 1.0)).times(0.6),
          Wind(amplitude=2e5, frequency=1.3, direction=(0.6, 0.8), position=(3.0, 2.0))]
    K = np.zeros((plant.n_u, plant.n_measured))
    K[0, plant.state_index("tx.v")] = -3e4
    K[1, plant.state_index("ty.v")] = -20.0
    res = simulate(plant, StateFeedback(K), ex, OPT, nonlinear=False)
    b = energy_balance(res, plant)
    assert abs(b.residual) < 1e-6
    assert b.ground != 0 and b.wind != 0 and b.viscous > 0 and b.actuator != 0
    # leaving out the viscous loss breaks it
    assert abs(b.ground + b.wind + b.actuator - b.kinetic - b.potential) > 1e-2 * b.viscous


# --- bad inputs ---------------------------------------------------------------------------

def test_a_zero_length_direction_is_refused():
    d = plan_dict()
    d["story"][1]["element"][0]["direction"] = [0.0, 0.0]
    with pytest.raises(InputError, match=r"story\[2\]\.element\[1\]\.direction.*zero length"):
        model_from_dict(d)


@pytest.mark.parametrize("where", ["element", "damper"])
def test_a_missing_position_is_refused(where):
    """An element's line and a plan damper need a point: one line naming the key (it
    was a TypeError in the row a = [c, s, s px - c py])."""
    if where == "element":
        d = plan_dict()
        del d["story"][0]["element"][1]["position"]
        key = r"story\[1\]\.element\[2\]\.position"
    else:
        d = plan_dict(dampers=[{**TMD, "position": [0.0, 0.0], "direction": "x"}])
        del d["damper"][0]["position"]
        key = r"damper\[1\]\.position"
    with pytest.raises(InputError, match=key):
        model_from_dict(d)


def test_a_damper_outside_the_plate_is_warned_about():
    inside = model_from_dict(plan_dict(dampers=[{**TMD, "position": [A, B],
                                                 "direction": "x"}]))
    assert inside.warnings == ()
    m = model_from_dict(plan_dict(dampers=[{**TMD, "position": [A + 5, 0.0],
                                            "direction": "x"}]), source="m.toml")
    assert len(m.warnings) == 1
    assert "damper[1].position" in m.warnings[0] and "bounding box" in m.warnings[0]


def test_a_planar_key_in_a_plan_model_is_one_line_exit_2(tmp_path, capsys):
    text = ("plan = true\n[[story]]\nmass = 1000.0\nrotational_inertia = 5000.0\n"
            "stiffness = 1e6\n[[story.element]]\ndirection = \"x\"\n"
            "position = [0.0, 0.0]\nstiffness = 1e6\n")
    f = tmp_path / "m.toml"
    f.write_text(text)
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "story[1].stiffness" in err[0] and "planar" in err[0]


# --- downstream: sweeps over element parameters, sensitivities, linear export -------------

def _toml(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(float(value))


def write_plan_model(path, d) -> None:
    lines = ["plan = true"]
    for st in d["story"]:
        lines.append("[[story]]")
        lines += [f"{k} = {_toml(v)}" for k, v in st.items() if k != "element"]
        for e in st["element"]:
            lines.append("[[story.element]]")
            lines += [f"{k} = {_toml(v)}" for k, v in e.items()]
    for dm in d.get("damper", []):
        lines.append("[[damper]]")
        lines += [f"{k} = {_toml(v)}" for k, v in dm.items()]
    path.write_text("\n".join(lines) + "\n")


def test_a_sweep_over_an_element_stiffness_equals_the_edited_models(tmp_path, capsys):
    import json

    d = plan_dict(com=(2.0, 0.0), dampers=[{**TMD, "position": [A, B], "direction": "y"}])
    write_plan_model(tmp_path / "m.toml", d)
    (tmp_path / "s.toml").write_text(
        'model = "m.toml"\nduration = 4.0\ndt = 0.01\nsample_time = 0.01\n'
        '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\ndirection = "30 deg"\n'
        '[[controller]]\nname = "passive"\nkind = "passive"\n'
        '[[sweep]]\npath = "story.floor1.element.ye.stiffness"\nvalues = [1.0e8, 3.0e8]\n')
    assert main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"),
                 "--json"]) == 0
    pts = json.loads(capsys.readouterr().out)["points"]
    rec = replace(load_record("elcentro"), direction=(math.cos(math.pi / 6), 0.5))
    for pt, k in zip(pts, (1.0e8, 3.0e8), strict=True):
        edited = copy.deepcopy(d)
        edited["story"][0]["element"][3]["stiffness"] = k
        res = simulate(build_plant(model_from_dict(edited)), Passive(), [rec],
                       RunOptions(duration=4.0, dt=0.01, sample_time=0.01), nonlinear=False)
        got = pt["runs"][0]["metrics"]
        for name in ("floor3.rot", "floor1.ye.drift", "tmd.stroke"):
            assert got[name]["peak"] == pytest.approx(np.max(np.abs(res.output(name))),
                                                      rel=1e-9)
        assert got["floor2.edge_drift"]["peak"] == pytest.approx(max(
            np.max(np.abs(res.output(f"floor2.corner_{c}.drift_{a}")))
            for c in ("sw", "se", "ne", "nw") for a in "xy"), rel=1e-9)


def test_element_parameters_are_plant_parameters_by_name_and_number():
    plant = build_plant(model_from_dict(plan_dict(com=(1.0, 2.0))))
    paths = plant.parameter_paths()
    i = paths["story.floor2.element.xn.stiffness"]
    assert paths["story.2.element.xn.stiffness"] == i and plant.p0[i] == KX[1] / 2
    assert plant.p0[paths["story.floor3.center_of_mass.y"]] == 2.0
    assert plant.p0[paths["story.floor1.rotational_inertia"]] == M[0] * RG ** 2


def test_sensitivity_to_an_element_stiffness_matches_finite_differences(tmp_path):
    from reatool.analysis.sensitivity import sensitivities
    from reatool.study import load_study

    d = plan_dict(com=(2.0, 0.0), dampers=[{**TMD, "position": [A, B], "direction": "y"}])
    write_plan_model(tmp_path / "m.toml", d)
    study_text = ('model = "m.toml"\nduration = 4.0\ndt = 0.01\nsample_time = 0.01\n'
                  '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\ndirection = "y"\n'
                  '[[controller]]\nname = "passive"\nkind = "passive"\n')
    (tmp_path / "s.toml").write_text(study_text)
    path = "story.floor1.element.ye.stiffness"
    (run,) = sensitivities(load_study(tmp_path / "s.toml"), [path], ["floor3.rot.rms"])
    assert run.validity == "derivative"
    k0, h = KY[0] / 2, 1e-4 * KY[0] / 2
    rec = replace(load_record("elcentro"), direction=(0.0, 1.0))
    rms = []
    for k in (k0 - h, k0 + h):
        e = copy.deepcopy(d)
        e["story"][0]["element"][3]["stiffness"] = k
        res = simulate(build_plant(model_from_dict(e)), Passive(), [rec],
                       RunOptions(duration=4.0, dt=0.01, sample_time=0.01), nonlinear=False)
        rms.append(np.sqrt(np.mean(res.output("floor3.rot") ** 2)))
    assert run.gradient[path] == pytest.approx((rms[1] - rms[0]) / (2 * h), rel=1e-4)


def test_bouc_wen_elements_dissipate_and_the_balance_closes():
    d = plan_dict(com=(2.0, 1.0))
    for st in d["story"][:2]:
        st["element"][0]["hysteresis"] = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5,
                                          "n": 2.0, "yield_displacement": 0.002}
    plant = build_plant(model_from_dict(d))
    assert plant.state_names[-2:] == ["floor1.xs.bw", "floor2.xs.bw"]
    assert plant.nonlinear_terms == ("hysteresis of floor1.xs", "hysteresis of floor2.xs")
    rec = load_record("elcentro").times(2.0)
    res = simulate(plant, Passive(), [rec, replace(rec, direction=(0.0, 1.0))],
                   RunOptions(duration=6.0, dt=0.005, sample_time=0.005), nonlinear=True)
    b = energy_balance(res, plant)
    assert b.hysteretic > 0 and abs(b.residual) < 1e-3
    lin = build_plant(model_from_dict(d), hysteresis=False)
    assert lin.n_x == plant.n_x - 2  # the linear building drops the Bouc–Wen states


def test_modal_damping_of_a_plan_model_hits_the_requested_ratios():
    d = plan_dict(com=(2.5, -1.0), damping=False,
                  extra={"damping": {"ratio": [0.02, 0.05], "modes": [1, 4]}})
    modes = modal_analysis(linearize(build_plant(model_from_dict(d))))
    K, Mm = assemble(d)
    w = np.sqrt(scipy.linalg.eigh(K, Mm, eigvals_only=True))
    order = np.argsort(modes.frequencies_hz)
    # Rayleigh damping keeps the undamped mode shapes: mode i has ζ = α/(2ω) + βω/2
    zeta = modes.damping_ratios[order]
    assert zeta[0] == pytest.approx(0.02, rel=1e-6) and zeta[3] == pytest.approx(0.05, rel=1e-6)
    wd = 2 * np.pi * modes.frequencies_hz[order]
    assert np.allclose(wd, w, rtol=1e-9)  # |λ| of a classically damped mode is ω
