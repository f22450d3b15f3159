"""Each evaluation criterion against an independent numpy computation from a run's time
histories (the base shear from the first story's spring and dashpot, the energies by the
trapezoid rule, the weight from the model file's masses)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import MODELS_DIR

import reatool as rt
from reatool.analysis.criteria import (
    OMITTED,
    check_criteria,
    criteria,
    describe_criteria,
    run_responses,
)
from reatool.control.base import Controller
from reatool.errors import InputError
from reatool.excitation import load_record

G0 = 9.80665


def _runs(model_file, controller_of, seconds, dt, scale, nonlinear=True, hysteresis=True):
    model = rt.load_model(MODELS_DIR / model_file)
    plant = rt.build_plant(model, hysteresis=hysteresis)
    rec = load_record("elcentro").times(scale)
    out = []
    for c in (Controller(name="passive"), controller_of(plant)):
        res = rt.simulate(plant, c, [rec], duration=seconds, dt=dt, sample_time=dt,
                          nonlinear=nonlinear)
        out.append((c, res))
    return plant, rec, out


def _col(res, name):
    return res.y[:, res.output_names.index(name)]


def _rms(y):
    return np.sqrt(np.mean(np.square(y)))


@pytest.fixture(scope="module")
def fixed8():
    return _runs("fixed8_tmd_rea.toml",
                 lambda pl: rt.lqr(pl, Q={"default": 1.0, "floor1.z": 1e3}, R=1e-4),
                 8.0, 0.002, 1.0)


def test_benchmark_criteria_from_the_time_histories(fixed8):
    plant, rec, [(cb, base), (c, run)] = fixed8
    model = plant.model
    J = criteria(run_responses(run, plant, c), run_responses(base, plant, cb))
    stories = [s.name for s in model.stories]
    floors = [lv.name for lv in model.levels]

    def drift_ratio(res):
        return np.column_stack([_col(res, f"{s}.drift") / 3.5 for s in stories])

    def acc(res):
        return np.column_stack([_col(res, f"{f}.acc") for f in floors])

    def base_shear(res):  # first story: k d + c d'
        st = model.stories[0]
        return st.stiffness * _col(res, "floor1.drift") + st.damping * res.x[:, plant.state_index(
            "floor1.v")]

    assert J["J1"] == pytest.approx(np.abs(drift_ratio(run)).max()
                                    / np.abs(drift_ratio(base)).max(), rel=1e-12)
    assert J["J2"] == pytest.approx(np.abs(acc(run)).max() / np.abs(acc(base)).max(), rel=1e-12)
    assert J["J3"] == pytest.approx(np.abs(base_shear(run)).max()
                                    / np.abs(base_shear(base)).max(), rel=1e-9)
    rms_dr = lambda r: max(_rms(drift_ratio(r)[:, i]) for i in range(8))  # noqa: E731
    rms_a = lambda r: max(_rms(acc(r)[:, i]) for i in range(8))  # noqa: E731
    assert J["J4"] == pytest.approx(rms_dr(run) / rms_dr(base), rel=1e-12)
    assert J["J5"] == pytest.approx(rms_a(run) / rms_a(base), rel=1e-12)
    assert J["J6"] == pytest.approx(_rms(base_shear(run)) / _rms(base_shear(base)), rel=1e-9)
    assert J["J7"] is None and J["J8"] is None and J["J10"] is None  # no Bouc-Wen stories
    W = G0 * (8 * 345.6e3 + 172.8e3)  # the model file's masses (t), no J n^2
    force = _col(run, "tmd.force")
    stroke = _col(run, "tmd.stroke")
    power = _col(run, "tmd.power")
    x_peak = max(np.abs(_col(base, f"{f}.disp")).max() for f in floors)
    v_peak = max(np.abs(_col(base, f"{f}.vel")).max() for f in floors)
    t_f = run.t[-1] + run.dt
    assert J["J11"] == pytest.approx(np.abs(force).max() / W, rel=1e-12)
    assert J["J12"] == pytest.approx(np.abs(stroke).max() / x_peak, rel=1e-12)
    assert J["J13"] == pytest.approx(np.maximum(power, 0).max() / (v_peak * W), rel=1e-12)
    # energies: the force is held over each step while the stroke velocity moves on, so
    # each step's power runs from F_i v_i to F_i v_(i+1) (trapezoid; the last step left out)
    F, V = force[:-1], _col(run, "tmd.stroke_velocity")
    pa, pb = F * V[:-1], F * V[1:]
    dt = run.dt

    def integral(f):
        return 0.5 * dt * np.sum(f(pa) + f(pb))

    drawn = integral(lambda p: np.maximum(p, 0))
    recovered = integral(lambda p: np.maximum(-p, 0))
    assert J["J14"] == pytest.approx(drawn / t_f / (v_peak * W), rel=1e-3)
    assert (J["J15"], J["J16"], J["J17"]) == (1.0, 18.0, 0.0)  # LQR: all 18 states
    assert J["R1"] == pytest.approx(recovered / drawn, rel=1e-3)
    net = np.concatenate([[0.0], np.cumsum(0.5 * dt * (pa + pb))])
    assert J["R2"] == pytest.approx(net[-1], rel=1e-3, abs=1e-3 * np.abs(net).max())
    assert J["R3"] == pytest.approx(net.max() - net.min(), rel=1e-3)
    # the wind set, floor by floor
    ra = [_rms(_col(run, f"{f}.acc")) / _rms(_col(base, f"{f}.acc")) for f in floors]
    px = [np.abs(_col(run, f"{f}.disp")).max() / np.abs(_col(base, f"{f}.disp")).max()
          for f in floors]
    assert J["W1"] == pytest.approx(max(ra), rel=1e-12)
    assert J["W2"] == pytest.approx(np.mean(ra), rel=1e-12)
    assert J["W9"] == pytest.approx(max(px), rel=1e-12)
    assert J["W10"] == pytest.approx(np.mean(px), rel=1e-12)
    assert J["W11"] == pytest.approx(np.abs(stroke).max()
                                     / np.abs(_col(base, "floor8.disp")).max(), rel=1e-12)
    assert J["W12"] == pytest.approx(np.abs(power).max(), rel=1e-12)
    # the baseline against itself: 1 for every normalised criterion
    Jb = criteria(run_responses(base, plant, cb), run_responses(base, plant, cb))
    for k in ("J1", "J2", "J3", "J4", "J5", "J6", "W1", "W2", "W3", "W4"):
        assert Jb[k] == pytest.approx(1.0, rel=1e-14)
    assert (Jb["J11"], Jb["J15"], Jb["J16"]) == (0.0, 0.0, 0.0)


def test_hysteretic_criteria_and_drifts_without_heights():
    plant, rec, [(cb, base), (c, run)] = _runs(
        "sdof_tmd.toml", lambda pl: rt.proportional(pl, output="floor1.disp", gain=15),
        10.0, 0.002, 1.0)
    st = plant.model.stories[0]
    hy = st.hysteresis
    rb, rr = run_responses(base, plant, cb), run_responses(run, plant, c)
    J = criteria(rr, rb)
    Dy = hy.yield_displacement
    d_run, d_base = _col(run, "floor1.drift"), _col(base, "floor1.drift")
    assert np.abs(d_base).max() > Dy  # the record makes the story yield
    assert J["J7"] == pytest.approx(np.abs(d_run).max() / np.abs(d_base).max(), rel=1e-12)
    assert J["J10"] == pytest.approx(_rms(d_run) / _rms(d_base), rel=1e-12)
    assert not rr["uses_heights"]  # no heights: J1 uses drifts
    assert J["J1"] == pytest.approx(np.abs(d_run).max() / np.abs(d_base).max(), rel=1e-12)
    assert "drifts, not drift ratios" in describe_criteria(["J1", "J4"], False)["J1"]

    def hyst_work(res):  # int (1 - a) k Dy nu d' dt, trapezoid
        f_h = (1 - hy.alpha) * st.stiffness * Dy * res.x[:, plant.state_index("floor1.bw")]
        return np.trapezoid(f_h * res.x[:, plant.state_index("floor1.v")], res.t)

    masses = np.array([m.element.mass for m in plant.topology.masses])
    vel = np.column_stack([_col(base, "floor1.vel"), _col(base, "floor1.vel")
                           + base.x[:, plant.state_index("tmd.v")]])
    ag = rec.at(base.t)
    e_in = np.trapezoid(-ag * (vel @ masses), base.t)
    assert J["J8"] == pytest.approx(hyst_work(run) / e_in, rel=2e-3)
    assert J["J16"] == 1.0 and J["J17"] == 0.0  # proportional on one output


def test_criterion_names_are_checked():
    assert check_criteria(["J1", "R1", "W3"]) == ["J1", "R1", "W3"]
    with pytest.raises(InputError, match=r"s\.toml: criteria\[2\]: unknown criterion 'J99'"):
        check_criteria(["J1", "J99"], "s.toml")
    with pytest.raises(InputError, match="J9.*not computed"):
        check_criteria(["J9"])
    assert "J9" in OMITTED


# --- plan models: drifts over the elements and corners, both directions -----------------

def _plan_model():
    """A 3-story plan, mass eccentric, the x-frames of story 1 Bouc–Wen, two dampers at
    a corner (x and y), story heights 3.5 m (SI)."""
    stories = []
    for i, (m, k) in enumerate(((3.0e5, 6.0e7), (2.8e5, 5.0e7), (2.5e5, 4.0e7))):
        els = []
        for name, d, pos, kk in (("xs", "x", [0.0, -8.0], k / 2), ("xn", "x", [3.0, 8.0], k / 2),
                                 ("yw", "y", [-12.0, 1.0], 0.4 * k),
                                 ("ye", "30 deg", [12.0, -2.0], 0.4 * k)):
            e = {"name": name, "direction": d, "position": pos, "stiffness": kk,
                 "damping": 2e-3 * kk}
            if i == 0 and name.startswith("x"):
                e["hysteresis"] = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5,
                                   "n": 1.5, "yield_displacement": 0.01}
            els.append(e)
        stories.append({"name": f"floor{i + 1}", "mass": m, "rotational_inertia": 49.0 * m,
                        "center_of_mass": [2.0, -1.0], "height": 3.5, "element": els})
    dampers = [{"name": n, "host": "floor3", "position": [12.0, 8.0], "direction": d,
                "mass": 1.5e4, "stiffness": 1.0e6, "damping": 2.0e4} for n, d in
               (("tx", "x"), ("ty", "y"))]
    return rt.model_from_dict({"plan": True, "story": stories, "damper": dampers})


def test_plan_criteria_from_the_time_histories():
    from dataclasses import replace

    model = _plan_model()
    plant = rt.build_plant(model)
    rec = load_record("elcentro").times(1.2)
    ex = [rec, replace(rec, direction=(0.0, 1.0)).times(0.7)]
    K = np.zeros((plant.n_u, plant.n_measured))
    K[0, plant.state_index("tx.v")] = -2e4
    K[1, plant.state_index("ty.v")] = -2e4
    runs = []
    for c in (Controller(name="passive"), rt.state_feedback(plant, gain=K)):
        res = rt.simulate(plant, c, ex, duration=10.0, dt=0.005, sample_time=0.005,
                          nonlinear=True)
        runs.append((c, res, run_responses(res, plant, c)))
    (_, rb, b), (c, rr, r) = runs
    J = criteria(r, b)

    def drifts(res, i):  # every element and every corner drift of story i, both ways
        st = f"floor{i}"
        names = [n for n in res.output_names if n.startswith(st + ".") and
                 (n.endswith(".drift") or ".corner_" in n and ".drift_" in n)]
        assert len(names) == 4 + 8
        return np.column_stack([_col(res, n) for n in names]) / 3.5

    def floors(res, q):
        return np.column_stack([_col(res, f"floor{i}.{q}_{d}") for i in (1, 2, 3)
                                for d in "xy"])

    for res, resp in ((rr, r), (rb, b)):
        d = [drifts(res, i) for i in (1, 2, 3)]
        assert resp["drift_ratio_peak"] == pytest.approx(max(np.abs(x).max() for x in d),
                                                         rel=1e-12)
        assert resp["drift_ratio_rms"] == pytest.approx(
            max(np.sqrt(np.mean(x ** 2, axis=0)).max() for x in d), rel=1e-12)
    acc = [floors(res, "acc") for res in (rr, rb)]
    assert J["J2"] == pytest.approx(np.abs(acc[0]).max() / np.abs(acc[1]).max(), rel=1e-12)
    assert J["J5"] == pytest.approx(np.sqrt(np.mean(acc[0] ** 2, axis=0)).max()
                                    / np.sqrt(np.mean(acc[1] ** 2, axis=0)).max(), rel=1e-12)
    # the base shear in x and y from the first story's elements: Σ (force along the
    # element) × its direction, the forces the model reports per element
    def shear(res):
        c30 = np.cos(np.radians(30))
        vx = _col(res, "floor1.xs.force") + _col(res, "floor1.xn.force") \
            + c30 * _col(res, "floor1.ye.force")
        vy = _col(res, "floor1.yw.force") + 0.5 * _col(res, "floor1.ye.force")
        return vx, vy
    vr, vbl = shear(rr), shear(rb)
    assert J["J3"] == pytest.approx(max(np.abs(v).max() for v in vr)
                                    / max(np.abs(v).max() for v in vbl), rel=1e-9)
    assert J["J6"] == pytest.approx(max(_rms(v) for v in vr) / max(_rms(v) for v in vbl),
                                    rel=1e-9)
    # ductility: the Bouc-Wen x-frames of story 1, drift over Dy = 1 cm
    du = [np.column_stack([_col(res, f"floor1.{e}.drift") for e in ("xs", "xn")]) / 0.01
          for res in (rr, rb)]
    assert J["J7"] == pytest.approx(np.abs(du[0]).max() / np.abs(du[1]).max(), rel=1e-12)
    assert b["ductility_peak"] > 1.0  # they yield
    disp_b = np.abs(floors(rb, "disp")).max()
    strokes = np.abs(np.column_stack([_col(rr, f"{n}.stroke") for n in ("tx", "ty")])).max()
    assert J["J12"] == pytest.approx(strokes / disp_b, rel=1e-12)
    W = G0 * (3.0e5 + 2.8e5 + 2.5e5 + 2 * 1.5e4)
    forces = np.abs(np.column_stack([_col(rr, f"{n}.force") for n in ("tx", "ty")])).max()
    assert J["J11"] == pytest.approx(forces / W, rel=1e-12)
    assert J["J8"] is not None and J["J8"] > 0 and J["J15"] == 2.0
    assert all(0 < J[k] < 1.5 for k in ("J1", "J2", "J3", "J4", "J5", "J6"))


def test_structure_weight_leaves_the_dampers_out(fixed8):
    """weight = "structure": W = g × the levels' masses (the model file's, t), without the
    damper's; the criteria that do not read W are unchanged."""
    plant, rec, [(cb, base), (c, run)] = fixed8
    r, b = run_responses(run, plant, c), run_responses(base, plant, cb)
    total, structure = criteria(r, b), criteria(r, b, weight="structure")
    W = G0 * 8 * 345.6e3
    force, power = _col(run, "tmd.force"), _col(run, "tmd.power")
    v_peak = max(np.abs(_col(base, f"{f}.vel")).max() for f in
                 [lv.name for lv in plant.model.levels])
    assert structure["J11"] == pytest.approx(np.abs(force).max() / W, rel=1e-12)
    assert structure["J13"] == pytest.approx(np.maximum(power, 0).max() / (v_peak * W),
                                             rel=1e-12)
    ratio = (8 * 345.6e3 + 172.8e3) / (8 * 345.6e3)
    for k in ("J11", "J13", "J14"):
        assert structure[k] == pytest.approx(total[k] * ratio, rel=1e-12)
    for k in ("J1", "J2", "J3", "J12", "R1", "W1"):
        assert structure[k] == total[k]
    with pytest.raises(InputError, match="structure"):
        criteria(r, b, weight="building")
    old = {k: v for k, v in r.items() if k != "structure_weight"}  # stored before it existed
    assert criteria(old, b, ["J11"], weight="structure") == {"J11": None}
