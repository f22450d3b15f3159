"""The Python entry points a textbook reader can guess: ``(plant, controller, ...)``
everywhere, real functions with real signatures, one return type per function, the
files' quantity strings, and one-line errors for what a careless script passes.

References are computed here: scipy's Riccati solutions, closed-form unit conversions.
"""

from __future__ import annotations

import inspect
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.study import StudyFailure, StudyRun
from reatool.sweep import SweepStore

ROOT = Path(__file__).resolve().parents[1]
SDOF = ROOT / "models" / "sdof_tmd.toml"
G0 = 9.80665
INCH = 0.0254


@pytest.fixture(scope="module")
def plant():
    return rt.build_plant(rt.load_model(SDOF), hysteresis=False)


def _sdof_ab(plant):
    """The plant's mechanical linearisation, SI."""
    lin = rt.mechanical(rt.linearize(plant))
    return np.asarray(lin.A, float), np.asarray(lin.B, float)


def test_simulate_and_optimize_are_functions_with_their_signatures():
    import reatool.optimization  # noqa: F401  (importing the subpackages must not hide them)
    import reatool.simulation.closed_loop  # noqa: F401

    for f in (rt.simulate, rt.optimize):
        assert inspect.isfunction(f), f
    assert list(inspect.signature(rt.simulate).parameters)[:3] == [
        "plant", "controller", "excitations"]
    assert "study" in inspect.signature(rt.optimize).parameters
    assert rt.simulate.__doc__.startswith("Design a controller for a run")


def test_plant_first_everywhere():
    for f in (rt.simulate, rt.design, rt.write_c):
        assert list(inspect.signature(f).parameters)[:2] == ["plant", "controller"], f


def test_design_without_a_run_gives_the_discrete_lqr_gain(plant):
    """rt.design(plant, ctrl, sample_time=...) designs without a run; the sampled LQR
    gain equals scipy's DARE on the ZOH-discretised plant (weights in SI)."""
    Ts = 0.1
    lq = rt.design(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1, discrete=True),
                   sample_time=f"{Ts} s")
    A, B = _sdof_ab(plant)
    n, m = A.shape[0], B.shape[1]
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
    Ad, Bd = E[:n, :n], E[:n, n:]
    kip = 4448.2216152605
    sx = np.full(4, INCH)
    Q = np.diag(np.array([2000.0, 1, 1, 1]) / sx**2)
    R = np.array([[0.1 / kip**2]])
    K = np.asarray(lq.K, float)
    P = sla.solve_discrete_are(Ad, Bd, Q, R)   # the sum of x_k' Q x_k + u_k' R u_k
    K_dare = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(K, K_dare, rtol=1e-8)
    system = rt.controller_system(lq)  # exportable without a run
    np.testing.assert_allclose(np.asarray(system.D), -K, rtol=1e-12, atol=0)


def test_design_without_a_run_equals_the_continuous_care_gain(plant):
    lq = rt.design(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1), sample_time="0.01 s")
    A, B = _sdof_ab(plant)
    kip = 4448.2216152605
    Q = np.diag(np.array([2000.0, 1, 1, 1]) / np.full(4, INCH) ** 2)
    R = np.array([[0.1 / kip**2]])
    P = sla.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(np.asarray(lq.K, float), np.linalg.solve(R, B.T @ P),
                               rtol=1e-8)


def test_the_old_argument_order_still_works_with_a_deprecation_message(plant):
    opts = rt.run_options(duration=1.0, dt=0.01)
    new = rt.design(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1), opts)
    with pytest.warns(FutureWarning, match=r"design\(plant, controller"):
        old = rt.design(rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1), plant, opts)
    np.testing.assert_array_equal(np.asarray(old.K), np.asarray(new.K))


def test_design_needs_a_sample_time(plant):
    with pytest.raises(rt.InputError, match="sample time"):
        rt.design(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1))


def test_factories_have_explicit_parameters(plant):
    for f, keys in ((rt.mpc, {"Q", "R", "horizon", "stroke_limit", "power_limit"}),
                    (rt.neural, {"inputs", "hidden", "input_scale", "output_gain"}),
                    (rt.fuzzy, {"inputs", "training", "width", "momentum"}),
                    (rt.sliding, {"method", "poles", "Q", "gains"})):
        params = inspect.signature(f).parameters
        assert keys <= set(params), (f, keys - set(params))
        assert not any(p.kind is p.VAR_KEYWORD for p in params.values()), f
    sm = rt.sliding(plant, method="quadratic", Q=[2000, 1, 1, 1])
    assert sm.kind == "sliding"
    with pytest.raises(rt.InputError, match="must be one of"):
        rt.sliding(plant, method="quadratics", Q=[2000, 1, 1, 1])


def test_quantity_strings_for_records():
    rec = rt.load_record("elcentro")
    assert rec.scaled("0.35 g").peak == pytest.approx(0.35 * G0, rel=1e-12)
    assert rec.scaled("17.53 in/s^2").peak == pytest.approx(17.53 * INCH, rel=1e-12)
    assert rec.scaled(2.0).peak == pytest.approx(2.0, rel=1e-12)
    loaded = rt.load_record("elcentro", peak="0.35 g")
    assert loaded.peak == pytest.approx(0.35 * G0, rel=1e-12)
    np.testing.assert_allclose(loaded.acc, rec.acc * (0.35 * G0 / rec.peak), rtol=1e-12)
    with pytest.raises(rt.InputError, match="peak"):
        rec.scaled("3 m")


def test_simulate_refuses_no_excitation_and_bad_vectors(plant):
    run = {"duration": "1 s", "dt": "0.01 s"}
    with pytest.raises(rt.InputError, match="no excitation"):
        rt.simulate(plant, rt.passive(plant), None, **run)
    with pytest.raises(rt.InputError, match="controller"):
        rt.simulate(plant, None, [], **run)
    with pytest.raises(rt.InputError, match=r"x0: expected 4 values"):
        rt.simulate(plant, rt.passive(plant), [], x0=[0.1, 0.0], **run)
    with pytest.raises(rt.InputError, match=r"x0: 1 NaN or infinite value\(s\) \(first: tmd.z"):
        rt.simulate(plant, rt.passive(plant), [], x0=[0.1, math.nan, 0, 0], **run)
    with pytest.raises(rt.InputError, match=r"p: expected \d+ numbers"):
        rt.simulate(plant, rt.passive(plant), [], p=[1.0], **run)
    # a free vibration from x0 is what [] asks for: the TMD's stroke moves
    res = rt.simulate(plant, rt.passive(plant), [], x0=[0.01, 0, 0, 0], **run)
    assert np.abs(res.output("tmd.stroke")).max() > 0


def test_unknown_outputs_name_the_valid_ones(plant):
    res = rt.simulate(plant, rt.passive(plant), [], x0=[0.01, 0, 0, 0],
                      duration="0.1 s", dt="0.01 s")
    with pytest.raises(rt.InputError, match=r"unknown output 'floor9\.disp' \(did you mean "
                                            r"floor1\.disp\?\); valid: .*tmd\.stroke"):
        res.output("floor9.disp")
    with pytest.raises(rt.InputError, match="unknown output or state 'nope'"):
        res.plot("nope")
    with pytest.raises(rt.InputError, match="unknown state"):
        res.state("tmd.x")


def test_events_checked_and_one_event_accepted(plant):
    with pytest.raises(rt.InputError, match="time: must be finite"):
        rt.Event(time=math.nan, path="story.floor1.stiffness", factor=0.5)
    with pytest.raises(rt.InputError, match="factor: expected a number"):
        rt.Event(time=1.0, path="story.floor1.stiffness", factor="half")
    ev = rt.Event(time=0.5, path="story.floor1.stiffness", factor=0.5)
    run = {"duration": "1 s", "dt": "0.01 s"}
    one = rt.simulate(plant, rt.passive(plant), [], x0=[0.01, 0, 0, 0], events=ev, **run)
    listed = rt.simulate(plant, rt.passive(plant), [], x0=[0.01, 0, 0, 0], events=[ev], **run)
    np.testing.assert_array_equal(one.x, listed.x)


def test_python_api_errors_are_one_line(plant):
    res = rt.simulate(plant, rt.passive(plant), [], x0=[0.01, 0, 0, 0],
                      duration="0.1 s", dt="0.01 s")
    other = rt.build_plant(rt.load_model(ROOT / "models" / "fixed8_tmd.toml"),
                           hysteresis=False)
    cases = [
        (lambda: rt.build_plant(None), "expected a model"),
        (lambda: rt.criteria(None, None), "expected the responses of a run"),
        (lambda: rt.energy_balance(res, other), "not a run of this plant"),
        (lambda: rt.to_control(None), "expected a plant"),
        (lambda: rt.run_study("nope.toml"), "not found"),
        (lambda: rt.run_study(None), "expected a study file's path"),
    ]
    for call, message in cases:
        with pytest.raises(rt.InputError, match=message):
            call()


def test_paths_accepted_where_a_study_or_model_is_taken():
    plant = rt.build_plant(SDOF, hysteresis=False)
    assert plant.state_names == ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]
    study = ROOT / "studies" / "sensitivity_sdof.toml"
    by_path = rt.sensitivities(str(study), ["damper.tmd.stiffness"], ["floor1.disp.rms"])
    by_study = rt.sensitivities(rt.load_study(study), ["damper.tmd.stiffness"],
                                ["floor1.disp.rms"])
    assert by_path[0].gradient == by_study[0].gradient


def test_one_return_type_per_function(tmp_path):
    study = rt.load_study(ROOT / "studies" / "quickstart.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        runs = rt.run_study(study, controllers=["passive"])
    assert isinstance(runs, list) and all(isinstance(r, StudyRun) for r in runs)
    done, failed = rt.run_study_failures(study, controllers=["passive"])
    assert [r.name for r in done] == ["passive"] and failed == []
    assert all(isinstance(f, StudyFailure) for f in failed)
    with pytest.warns(FutureWarning, match="run_study_failures"):
        pair = rt.run_study(study, controllers=["passive"], keep_going=True)
    assert isinstance(pair, tuple)

    from reatool.study import study_from_dict
    from reatool.sweep import run_sweep_store

    sweep = study_from_dict({
        "model": str(SDOF), "hysteresis": False, "nonlinear": False,
        "duration": 2.0, "dt": 0.01,
        "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
        "controller": [{"name": "P", "kind": "proportional", "output": "floor1.disp",
                        "gain": 15}],
        "sweep": [{"path": "controller.P.gain", "values": [5, 15]}]})
    assert isinstance(rt.run_sweep(sweep), pd.DataFrame)
    assert isinstance(run_sweep_store(sweep), SweepStore)
