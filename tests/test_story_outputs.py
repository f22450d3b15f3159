"""Story heights, drift ratios, story and base shears, accelerations shown in g.

The shears are checked against the links' spring and dashpot forces recomputed here from
the time histories, and the base shear also against −Σ mᵢ aᵢ over every mass above the
ground (absolute accelerations from the equations of motion): with a regenerative
actuator the rotors' reflected inertia J n² is no part of that sum.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import MODELS_DIR

import reatool as rt
from reatool.errors import InputError
from reatool.excitation import load_record
from reatool.model import model_from_dict
from reatool.model.table import read_toml
from reatool.simulation.disturbance import disturbance
from reatool.study import study_from_dict

G0 = 9.80665


def _run(model, seconds=6.0, dt=0.002, nonlinear=True):
    plant = rt.build_plant(model)
    rec = load_record("elcentro").scaled(2.0)
    c = rt.lqr(plant, Q={"default": 1.0}, R=1e-4) if plant.n_u else None
    c = c if c is not None else rt.control.base.Controller()
    res = rt.simulate(plant, c, [rec], duration=seconds, dt=dt, nonlinear=nonlinear)
    return plant, rec, res


def _absolute_accelerations(plant, rec, res):
    """Absolute acceleration of every mass (ground-relative coordinates), from f."""
    p = plant.p0
    w = disturbance([rec], plant, res.t)
    T = plant.topology.relative
    P = T if plant.model.coordinates == "interstory" else np.eye(plant.topology.n)
    n = plant.topology.n
    acc = np.empty((res.t.size, n))
    for i in range(res.t.size):
        xdot = np.array(plant.f(res.x[i], res.u[i], w[:, i], p)).ravel()
        acc[i] = np.linalg.solve(P, xdot[n:2 * n]) + w[-1, i]
    return acc


def test_fixed_base_shears_are_the_story_spring_and_dashpot_forces():
    model = rt.load_model(MODELS_DIR / "fixed8_tmd.toml")
    plant, rec, res = _run(model)
    for st in model.stories:
        d = res.output(f"{st.name}.drift")
        dv = res.state(f"{st.name}.v")  # interstory coordinates: the drift velocity
        np.testing.assert_allclose(res.output(f"{st.name}.shear"),
                                   st.stiffness * d + st.damping * dv,
                                   rtol=1e-12, atol=1e-9 * st.stiffness * abs(d).max())
        # drift ratio with the assumed 3.5 m stories
        assert st.height == 3.5
        np.testing.assert_allclose(res.output(f"{st.name}.drift_ratio"), d / 3.5, rtol=1e-12,
                                   atol=1e-18)
    np.testing.assert_array_equal(res.output("base.shear"), res.output("floor1.shear"))
    # the ground reaction: minus the sum of every mass times its absolute acceleration
    acc = _absolute_accelerations(plant, rec, res)
    masses = np.array([m.element.mass for m in plant.topology.masses])
    vb = res.output("base.shear")
    np.testing.assert_allclose(vb, -acc @ masses, rtol=1e-8, atol=1e-8 * abs(vb).max())


def test_base_isolated_rea_ground_reaction_has_no_reflected_rotor_inertia():
    model = rt.load_model(MODELS_DIR / "base_isolated8_tmd_rea.toml")
    plant, rec, res = _run(model, seconds=4.0)
    base = model.base
    vb = res.output("base.shear")
    assert plant.output_names.count("base.shear") == 1  # the base level's shear
    np.testing.assert_allclose(vb, base.stiffness * res.output("base.drift")
                               + base.damping * res.state("base.v"),
                               rtol=1e-10, atol=1e-10 * abs(vb).max())
    acc = _absolute_accelerations(plant, rec, res)
    masses = np.array([m.element.mass for m in plant.topology.masses])
    np.testing.assert_allclose(vb, -acc @ masses, rtol=1e-8, atol=1e-8 * abs(vb).max())
    # adding the reflected inertia J n² as a mass at the damper would be visibly wrong
    d = model.dampers[0]
    jn2 = d.actuator.inertia * d.actuator.ratio ** 2
    assert jn2 > 0.5 * d.mass
    wrong = -acc @ masses - jn2 * acc[:, plant.topology.index("tmd")]
    assert np.abs(wrong - vb).max() > 0.05 * np.abs(vb).max()


def test_hysteretic_story_shear_includes_the_bouc_wen_force():
    model = rt.load_model(MODELS_DIR / "sdof_tmd.toml")
    plant, rec, res = _run(model, seconds=5.0, dt=0.005)
    st = model.stories[0]
    hy = st.hysteresis
    d, dv, nu = res.output("floor1.drift"), res.state("floor1.v"), res.state("floor1.bw")
    expected = (st.damping * dv + hy.alpha * st.stiffness * d
                + (1 - hy.alpha) * st.stiffness * hy.yield_displacement * nu)
    np.testing.assert_allclose(res.output("floor1.shear"), expected, rtol=1e-10,
                               atol=1e-10 * abs(expected).max())
    assert "floor1.drift_ratio" not in plant.output_names  # no height: no drift ratio


def _model_dict(height):
    data = read_toml(MODELS_DIR / "fixed8_tmd.toml")
    data["story"][1]["height"] = height
    return data


@pytest.mark.parametrize("height", [0.0, -3.0, "-3 m"])
def test_non_positive_height_is_one_line_naming_the_key(height):
    with pytest.raises(InputError) as exc:
        model_from_dict(_model_dict(height), source="models/x.toml")
    msg = str(exc.value)
    assert "models/x.toml" in msg and "story[2].height" in msg and "positive" in msg
    assert "\n" not in msg


def test_height_with_its_own_unit_and_not_on_the_base():
    m = model_from_dict(_model_dict("12 ft"), source="x.toml")
    assert m.stories[1].height == pytest.approx(12 * 0.3048, rel=1e-12)
    data = read_toml(MODELS_DIR / "base_isolated8_tmd.toml")
    data["base"]["height"] = 1.0
    with pytest.raises(InputError, match=r"base\.height: unknown key"):
        model_from_dict(data, source="x.toml")


def _study(display):
    return {"model": str(MODELS_DIR / "fixed8_tmd.toml"), "duration": 1.0, "dt": 0.01,
            "display_units": display,
            "excitation": [{"kind": "ground", "record": "elcentro"}],
            "controller": [{"name": "passive", "kind": "passive"}]}


def test_display_units_show_accelerations_in_g():
    st = study_from_dict(_study({"acceleration": "g", "length": "cm"}), "s.toml")
    u = st.display_units
    assert u.scale("acceleration") == G0 and u.label("acceleration") == "g"
    assert u.scale("length") == pytest.approx(0.01)
    assert st.plant.output_kinds[st.plant.output_index("floor3.acc")] == "acceleration"
    assert study_from_dict(_study({"acceleration": "cm/s^2"}), "s.toml").display_units \
        .scale("acceleration") == pytest.approx(0.01)
    with pytest.raises(InputError, match=r"s\.toml: display_units\.acceleration: 'kN'"):
        study_from_dict(_study({"acceleration": "kN"}), "s.toml")
