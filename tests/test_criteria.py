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
