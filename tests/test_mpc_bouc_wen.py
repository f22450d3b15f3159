"""MPC on a Bouc–Wen plant in the compiled loop: the OSQP-generated solver called from the
C loop that steps the plant by RK4 with the hysteretic rows (the Bouc–Wen rates'
generated code), as the other controllers' compiled loop.

The compiled run's commands are checked against an independent solve of the same QP at
the same measured states (cvxpy with Clarabel), against the Python loop's (osqp's
Python interface, the plant stepped by numpy) to the solver's tolerance, and the
story goes beyond yield; a suite's records as columns equal separate runs from rest.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from reatool.control.mpc.cvxpy_backend import CvxpyMPC
from reatool.simulation import ClosedLoop
from reatool.study import study_from_dict
from reatool.study.run import run_controller

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
osqp = pytest.importorskip("osqp")

IN = 0.0254


def _study(peak="120 in/s^2", duration=20.0):
    mpc = {"name": "MPC", "kind": "mpc", "horizon": 20, "Q": [2000, 1, 1, 1], "R": 0.1,
           "force_limit": 20.0, "stroke_limit": 20.0}
    return study_from_dict({
        "model": str(ROOT / "models" / "sdof_tmd.toml"), "hysteresis": True,
        "nonlinear": True, "duration": duration, "dt": 0.01, "sample_time": 0.1,
        "excitation": [{"kind": "ground", "record": "elcentro", "peak": peak}],
        "controller": [mpc]}, path=ROOT / "studies" / "mpc_bouc_wen_test.toml")


@pytest.fixture(scope="module")
def runs():
    st = _study()
    py = run_controller(st, st.controller("MPC"), engine="blas")
    c = st.controller("MPC")
    cr = run_controller(st, c, engine="auto")
    return st, py, cr


def test_auto_takes_the_compiled_solver_on_a_bouc_wen_plant(runs):
    st, py, cr = runs
    assert st.plant.hysteretic
    loop = ClosedLoop(st.plant, cr.controller, st.options, nonlinear=True)
    assert loop.matrices.kind == "rk4" and loop.matrices.n_h == 1
    assert cr.result.info["engine"] == "compiled"
    assert py.result.info["engine"] == "blas"
    # beyond yield (Dy = 1 in): the hysteretic rows act
    assert np.abs(cr.result.output("floor1.drift")).max() > 2.0 * IN


def test_commands_are_the_qp_solutions_and_the_python_loops(runs):
    """At the measured states of the compiled run its move is the QP's solution as an
    interior-point solver finds it, and the run follows the Python loop's to the
    solver's tolerance (the states to 1e-5 of their peak)."""
    st, py, cr = runs
    c, res = cr.controller, cr.result
    limit = float(c.problem.u_max.max())
    n_sub, n = st.options.n_sub, st.plant.n_measured
    ref = CvxpyMPC(c.problem, solver="CLARABEL")
    err = [np.abs(res.u[k * n_sub] - ref.solve(res.x[k * n_sub, :n]).u0).max()
           for k in range(0, st.options.n_samples, 4)]
    assert max(err) <= 1e-3 * limit
    assert np.median(err) <= 1e-5 * limit
    assert np.abs(res.u).max() <= limit * (1 + 1e-9)
    assert np.abs(res.u).max() > 0.5 * limit  # the limit is active
    np.testing.assert_allclose(res.u, py.result.u, rtol=0, atol=1e-4 * limit)
    x_py = py.result.x
    assert np.abs(res.x - x_py).max() <= 1e-5 * np.abs(x_py).max()
    assert cr.violations()["force"] == 0


def test_records_as_columns_equal_separate_runs(runs):
    st, _, cr = runs
    c = cr.controller
    loop = ClosedLoop(st.plant, c, st.options, nonlinear=True)
    sets = [_study(peak=p).excitations for p in ("40 in/s^2", "120 in/s^2", "200 in/s^2")]
    durations = [20.0, 12.0, 16.0]
    batch = loop.run_batch(sets, durations=durations, engine="compiled")
    for ex, d, r in zip(sets, durations, batch, strict=True):
        alone = ClosedLoop(st.plant, c, replace(st.options, duration=d),
                           nonlinear=True).run(ex, engine="compiled")
        assert r.info["engine"] == "compiled"
        np.testing.assert_array_equal(r.u, alone.u)
        np.testing.assert_array_equal(r.x, alone.x)
    np.testing.assert_array_equal(batch[1].x, cr.result.x[:batch[1].x.shape[0]])


def test_an_mpc_on_an_estimate_on_a_bouc_wen_plant():
    """A Kalman filter on a filtered accelerometer and a stroke sensor feeding the MPC,
    the story beyond yield: compiled (the sensors' generated code, the estimator's
    update and the solver in C) as the Python loop to the solver's tolerance."""
    sensors = [{"name": "a1", "measures": "floor1.acc", "noise": 0.05, "seed": 3,
                "filter": {"kind": "butterworth", "order": 2, "cutoff": "8 Hz"}},
               {"name": "s", "measures": "tmd.stroke", "noise": 1e-3, "seed": 4}]
    mpc = {"name": "MPC", "kind": "mpc", "horizon": 20, "Q": [2000, 1, 1, 1], "R": 0.1,
           "force_limit": 20.0, "stroke_limit": 20.0, "sensors": ["a1", "s"],
           "estimator": "kalman", "process_noise": 1.0}
    st = study_from_dict({
        "model": str(ROOT / "models" / "sdof_tmd.toml"), "hysteresis": True,
        "nonlinear": True, "duration": 10.0, "dt": 0.01, "sample_time": 0.02,
        "excitation": [{"kind": "ground", "record": "elcentro", "peak": "120 in/s^2"}],
        "sensor": sensors, "controller": [mpc]},
        path=ROOT / "studies" / "mpc_bouc_wen_estimate_test.toml")
    py = run_controller(st, st.controller("MPC"), engine="blas").result
    cr = run_controller(st, st.controller("MPC"))  # auto
    res = cr.result
    assert res.info["engine"] == "compiled"
    limit = float(cr.controller.inner.problem.u_max.max())
    np.testing.assert_allclose(res.u, py.u, rtol=0, atol=1e-4 * limit)
    assert np.abs(res.x - py.x).max() <= 1e-5 * np.abs(py.x).max()
    assert np.abs(res.output("floor1.drift")).max() > 2.0 * IN
