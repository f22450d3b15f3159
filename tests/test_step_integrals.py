"""The actuator energy of a run integrated from the engine's records in one compiled pass
(no power history formed): against scipy's trapezoids of the power the plant's own output
expressions give at each step's start and end on the symbolic engine's run; the energy
flows of the compiled RK4 step under several disturbances against the symbolic run's."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from reatool.analysis.energy import result_energy, result_energy_totals
from reatool.control.lqr import LQRController
from reatool.dynamics import build_plant
from reatool.errors import InputError
from reatool.excitation.synthetic import kanai_tajimi
from reatool.excitation.wind import Wind
from reatool.model import model_from_dict
from reatool.numerics import compiler_available
from reatool.simulation import ClosedLoop, design
from reatool.simulation.options import RunOptions

pytestmark = pytest.mark.skipif(not compiler_available(), reason="needs a C compiler")

BW = {"alpha": 0.1, "A": 1.0, "beta": 0.5, "gamma": 0.5, "n": 2,
      "yield_displacement": 0.015}


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def case():
    plant = build_plant(model_from_dict({
        "name": "bw", "units": {"length": "m", "force": "kN", "time": "s"},
        "story": [{"name": f"floor{i + 1}", "mass": 345.6, "damping": 490.0,
                   "stiffness": 3.4e5 * (1 - 0.5 * i / 3), "height": 3.5,
                   "hysteresis": dict(BW)} for i in range(3)],
        "damper": [{"name": f"tmd{k + 1}", "host": f"floor{3 - k}", "mass": 0.01 * 345.6 * 3,
                    "damping": 50.0, "stiffness": 800.0} for k in range(2)]}))
    nm = plant.n_measured
    Q = np.zeros((nm, nm))
    for i in range(3):
        j = plant.state_index(f"floor{i + 1}.z")
        Q[j, j] = 1e5
    opt = RunOptions(4.0, 0.005, 0.02)
    c = design(plant, LQRController(Q, 1e-9 * np.eye(plant.n_u), force_limit=40e3), opt, ())
    quake = kanai_tajimi(4.0, 0.01, ground_frequency=15.6, ground_damping=0.6, peak=3.0,
                         seed=3)
    loop = ClosedLoop(plant, c, opt, nonlinear=True)
    col = loop.run_batch([[quake]], engine="compiled")[0]
    sep = loop.run([quake], engine="vm")
    return plant, col, sep


def reference(plant, sep, names):
    """scipy's trapezoids of the power at each step's start (the symbolic run's outputs)
    and end (the plant's own expression at the next state, the step's input, w = 0)."""
    f = plant.output_function(names)
    x, u, w = (ca.SX.sym(k, n) for k, n in (("x", plant.n_x), ("u", plant.n_u),
                                              ("w", plant.n_w)))
    F = ca.Function("f", [x, u, w], [f(x, u, w, plant.p0)])
    x1 = np.vstack([sep.x[1:], sep.x_final[None, :]])
    N = sep.t.size
    P0 = np.column_stack([sep.output(n) for n in names])
    P1 = np.array(F.map(N)(x1.T, sep.u.T, np.zeros((plant.n_w, N))), float).T
    t2 = np.column_stack([sep.t, sep.t + sep.dt]).ravel()
    p2 = np.stack([P0, P1], axis=1).reshape(2 * N, len(names))
    cum = cumulative_trapezoid(p2, t2, axis=0, initial=0.0)
    pos = cumulative_trapezoid(np.maximum(p2, 0), t2, axis=0, initial=0.0)[-1]
    neg = cumulative_trapezoid(np.maximum(-p2, 0), t2, axis=0, initial=0.0)[-1]
    net = cum.sum(axis=1)
    return cum[-1], pos, neg, net.max(), net.min(), np.maximum(P0, 0).sum(axis=1).max()


def test_step_integrals_equal_scipys_trapezoids_of_the_symbolic_runs_power(case):
    plant, col, sep = case
    assert col.info["engine"] == "compiled" and sep.info["engine"] == "vm"
    names = ["tmd1.power", "tmd2.power"]
    got = col.step_integrals(names, plant.p0)
    assert got is not None and not col.outputs_computed  # no history formed
    total, pos, neg, hi, lo, peak = reference(plant, sep, names)
    scale = pos + neg
    assert np.all(pos > 0) and np.all(neg > 0)  # the actuators motor and generate
    np.testing.assert_allclose(got.total, total, rtol=0, atol=1e-12 * scale.max())
    np.testing.assert_allclose(got.positive, pos, rtol=1e-12)
    np.testing.assert_allclose(got.negative, neg, rtol=1e-12)
    assert got.sum_max == pytest.approx(hi, rel=1e-12)
    assert got.sum_min == pytest.approx(lo, rel=1e-12)
    assert got.start_positive_peak == pytest.approx(peak, rel=1e-12)


def test_energy_totals_fast_and_from_the_curves_agree(case):
    plant, col, sep = case
    for run in (col, sep):  # one pass over the records; the curves of the histories
        e, t = result_energy(run, plant), result_energy_totals(run, plant)
        assert t.net_peak == pytest.approx(e.net_peak, rel=1e-12)
        assert t.net_min == pytest.approx(e.net.min(), rel=1e-12)
        assert t.without_regen_peak == pytest.approx(e.without_regen_peak, rel=1e-12)
        assert t.recovered == pytest.approx(e.recovered, rel=1e-12)
        assert t.drawn == pytest.approx(e.drawn, rel=1e-12,
                                        abs=1e-12 * e.without_regen_peak)


def test_step_integrals_only_of_the_runs_own_records_and_parameters(case):
    plant, col, sep = case
    assert sep.step_integrals(["tmd1.power"], plant.p0) is None  # histories, no records
    p = plant.p0.copy()
    p[0] = 1.01 * p[0] + 1.0
    assert col.step_integrals(["tmd1.power"], p) is None  # not the run's parameters
    with pytest.raises(InputError, match="tmd9.power"):
        col.step_integrals(["tmd9.power"], plant.p0)


def test_energy_flows_of_ground_and_wind_together_equal_the_symbolic_runs(case):
    """The compiled RK4 step integrates the flows of the disturbance entries that act
    only (the others are zero at every step): under the ground motion and wind together
    every flow — the wind's work too — equals the symbolic engine's to 1e-12."""
    plant, col, _ = case
    quake = kanai_tajimi(3.0, 0.01, ground_frequency=15.6, ground_damping=0.6, peak=2.0,
                         seed=5)
    ex = [quake, Wind(amplitude=60e3, frequency=1.2, profile="linear")]
    c = design(plant, LQRController(np.eye(plant.n_measured), 1e-9 * np.eye(plant.n_u),
                                    force_limit=40e3), RunOptions(3.0, 0.005, 0.02), ())
    loop = ClosedLoop(plant, c, RunOptions(3.0, 0.005, 0.02), nonlinear=True)
    a = loop.run_batch([ex, [quake]], engine="compiled")
    b = [loop.run(ex, engine="vm"), loop.run([quake], engine="vm")]
    for r, ref in zip(a, b, strict=True):
        assert r.info["engine"] == "compiled"
        scale = np.abs(ref.work).max(axis=0) + 1e-300
        assert np.max(np.abs(r.work - ref.work) / scale) < 1e-12
    assert abs(a[0].work[-1, 0]) > 1e-6 * np.abs(a[0].work[-1]).max()  # the wind's work
    assert a[1].work[-1, 0] == 0.0  # no wind
