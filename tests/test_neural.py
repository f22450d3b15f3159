"""Neural-network direct control (seed ch. 7): one update against back-propagation written
out by hand, the model gradient against scipy's zero-order hold, both engine paths, on-line
adaptation, seeded reproducibility, study keys in file units, and Table 7.1's displacement."""

from __future__ import annotations

import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.signal import cont2discrete

from reatool.control.base import DesignContext
from reatool.control.learning.neural import NeuralController, initial_weights
from reatool.control.registry import make_controller
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import InputError
from reatool.excitation import Wind
from reatool.model import model_from_dict
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions

ROOT = Path(__file__).resolve().parents[1]
KIP, INCH = 4448.2216152605, 0.0254
MS, CS, KS = 104.0, 2.08, 104.0  # kip, in, s (seed Ex. 4.1)
MD, CD, KD = 2.08, 0.137, 1.73


@pytest.fixture(scope="module")
def plant():
    d = tomllib.loads((ROOT / "models" / "sdof_tmd.toml").read_text())
    del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def ctx_of(plant, Ts=0.1):
    return DesignContext(plant=plant, linear=mechanical(linearize(plant)), sample_time=Ts,
                         dt=0.01)


def wind():
    return Wind(amplitude=9.75 * KIP, frequency=1.0)


def network(plant, gradient="sign", eta=0.7, weights=None, inputs=("floor1.disp",),
            ki=(0.05 / INCH,), limit=None):
    c = NeuralController(list(inputs), ki, 15 * KIP, eta, name="NN", hidden=7, weights=weights,
                         gradient=gradient, force_limit=limit)
    c.design(ctx_of(plant))
    return c


def tanh_net(W1, W2, x):
    h = np.tanh(W1 @ x)
    return h, np.tanh(W2 @ h)


@pytest.mark.parametrize("gradient", ["sign", "difference", "model"])
def test_one_update_is_a_back_propagation_step(plant, gradient):
    rng = np.random.default_rng(4)
    W1, W2 = rng.normal(size=(7, 2)), rng.normal(size=(1, 7))
    c = network(plant, gradient, eta=0.7, weights=(W1, W2),
                inputs=("floor1.disp", "floor1.vel"), ki=(0.05 / INCH, 0.03 / INCH))
    x = rng.normal(size=4) * 0.02                     # [zs, zd, zs', zd'] (SI)
    xp, yp = rng.normal(size=2), 0.3                 # previous inputs, y (inches)
    up, up2 = 3.0 * KIP, -2.0 * KIP
    z = np.concatenate([W1.ravel(), W2.ravel(), xp, [yp, up, up2]])
    u, zn = c.law(x, np.zeros(2), z, 0.0)

    # by hand: the structure's displacement relative to the ground is zs (interstory
    # coordinates of a one-story building); its velocity zs'
    y_in = x[0] / INCH
    e = -y_in
    if gradient == "model":
        # one-sample ZOH gain of the hand-built SDOF+TMD (file units: in per kip)
        A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                      [-KS / MS, KD / MS, -CS / MS, CD / MS],
                      [KS / MS, -KD * (1 / MD + 1 / MS), CS / MS, -CD * (1 / MD + 1 / MS)]])
        B = np.array([[0], [0], [-1 / MS], [1 / MD + 1 / MS]])
        _, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), 0.1, "zoh")
        s = Bd[0, 0] * 15.0                            # dy[in]/da = dy/du[in/kip] * Ko[kip]
    else:
        s = np.sign(y_in - yp) * np.sign(up - up2)
        s = -s if gradient == "sign" else s
    h, a = tanh_net(W1, W2, xp)
    d2 = (1 - a ** 2) * e * s
    d1 = (1 - h ** 2) * (W2.T @ d2)
    W2n = W2 + 0.7 * np.outer(d2, h)
    W1n = W1 + 0.7 * np.outer(d1, xp)
    xin = np.array([0.05 * x[0], 0.03 * x[2]]) / INCH
    _, an = tanh_net(W1n, W2n, xin)
    assert np.allclose(zn[:14], W1n.ravel(), rtol=1e-12, atol=1e-14)
    assert np.allclose(zn[14:21], W2n.ravel(), rtol=1e-12, atol=1e-14)
    assert np.allclose(zn[21:23], xin) and zn[23] == pytest.approx(y_in)
    assert u[0] == pytest.approx(15 * KIP * an[0], rel=1e-12)
    assert zn[24] == pytest.approx(u[0]) and zn[25] == pytest.approx(up)
    # the same law written on symbols
    xs, zs = ca.SX.sym("x", 4), ca.SX.sym("z", z.size)
    us, zns = c.law(xs, ca.SX.zeros(2), zs, 0.0)
    f = ca.Function("f", [xs, zs], [us, zns])
    uu, zz = f(x, z)
    assert np.allclose(np.array(uu).ravel(), u, rtol=1e-13)
    assert np.allclose(np.array(zz).ravel(), zn, rtol=1e-13)


def test_symbolic_and_stepping_paths_give_the_same_run(plant):
    c = network(plant, "sign", eta=1.0, limit=10 * KIP)
    opt = RunOptions(duration=20.0, dt=0.01, sample_time=0.1)
    a = simulate(plant, c, [wind()], opt, engine="vm")
    b = simulate(plant, c, [wind()], opt, engine="blas")
    assert np.max(np.abs(a.y - b.y) / (np.abs(a.y).max(axis=0) + 1e-30)) < 1e-9
    assert np.abs(a.u).max() <= 10 * KIP * (1 + 1e-12)


def test_adaptation_lowers_the_error_over_a_long_stationary_wind_run(plant):
    opt = RunOptions(duration=150.0, dt=0.01, sample_time=0.1)
    W = initial_weights(7, 1, 1, "random", seed=1)
    learn = simulate(plant, network(plant, "sign", 1.0, W), [wind()], opt)
    fixed = simulate(plant, network(plant, "sign", 0.0, W), [wind()], opt)
    y, y0 = learn.output("floor1.disp"), fixed.output("floor1.disp")
    n = y.size // 3

    def rms(v):
        return float(np.sqrt(np.mean(v ** 2)))

    assert rms(y[-n:]) < 0.5 * rms(y[:n])
    assert rms(y[-n:]) < 0.5 * rms(y0[-n:])


def test_random_initial_weights_are_reproducible_for_a_seed(plant):
    a1, b1 = initial_weights(7, 2, 1, "random", seed=5)
    a2, b2 = initial_weights(7, 2, 1, "random", seed=5)
    a3, _ = initial_weights(7, 2, 1, "random", seed=6)
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2) and not np.array_equal(a1, a3)
    assert np.all(np.abs(a1) <= 1) and np.all(initial_weights(7, 2, 1, 1.0)[0] == 1.0)
    opt = RunOptions(duration=10.0, dt=0.01, sample_time=0.1)
    r1 = simulate(plant, network(plant, weights=initial_weights(7, 1, 1, "random", seed=5)),
                  [wind()], opt)
    r2 = simulate(plant, network(plant, weights=initial_weights(7, 1, 1, "random", seed=5)),
                  [wind()], opt)
    assert np.array_equal(r1.y, r2.y)


def test_study_keys_in_file_units(plant):
    t = {"name": "NN", "kind": "neural", "inputs": ["floor1.disp", "floor1.vel"],
         "input_scale": [0.05, 0.02], "output_gain": 15, "learning_rate": 0.3,
         "initial_weights": "random", "seed": 2, "hidden": 5, "force_limit": 5}
    c = make_controller(t, plant)
    assert np.allclose(c.input_scale, [0.05 / INCH, 0.02 / INCH])
    assert c.output_gain == pytest.approx([15 * KIP]) and c.force_limit == pytest.approx(5 * KIP)
    assert np.array_equal(c.weights[0], np.random.default_rng(2).uniform(-1, 1, (5, 2)))
    assert c.learning_rate == 0.3 and c.hidden == 5
    for bad, key in [({"inputs": ["tmd.force"]}, "inputs"), ({"inputs": "nope"}, "inputs"),
                     ({"gradient": "exact"}, "gradient"), ({"hidden": 0}, "hidden"),
                     ({"initial_weights": "zeros"}, "initial_weights"),
                     ({"bogus": 1}, "bogus")]:
        with pytest.raises(InputError, match=f"controller.NN.{key}"):
            make_controller({**t, **bad}, plant)


def test_ex7_1_peak_displacement_reproduces_table_7_1():
    from reatool.study import load_study
    from reatool.study.run import run_controller

    st = load_study(ROOT / "studies" / "ex7_1_neural.toml")
    run = run_controller(st, st.controller("NN"))
    peak = run.metrics.as_json()["metrics"]["floor1.disp"]["peak"] / INCH
    assert peak == pytest.approx(1.0078, rel=0.01)          # seed Table 7.1


# --- a parameter step during a run (reatool.simulation.events) -------------------------------

def test_stiffness_step_of_a_passive_run_matches_solve_ivp(plant):
    from scipy.integrate import solve_ivp

    from reatool.control.base import Controller
    from reatool.simulation import Event

    opt = RunOptions(duration=40.0, dt=0.01, sample_time=0.1)
    res = simulate(plant, Controller(), [wind()], opt,
                   events=[Event(20.0, "story.floor1.stiffness", factor=0.75)])

    def rhs(t, x):                                     # file units (in, kip, s)
        ks = KS * (0.75 if t >= 20.0 else 1.0)
        zs, zd, vs, vd = x
        fs = 9.75 * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t) + 4 * np.sin(4 * t))
        fd = KD * zd + CD * vd
        a_s = (fs - ks * zs - CS * vs + fd) / MS
        return [vs, vd, a_s, -fd / MD - a_s]

    sol = solve_ivp(rhs, (0.0, 40.0), [0, 0, 0, 0], t_eval=res.t, rtol=1e-11, atol=1e-12,
                    method="DOP853", max_step=0.01)
    zs = res.state("floor1.z") / INCH
    assert np.max(np.abs(zs - sol.y[0])) < 1e-5 * np.abs(sol.y[0]).max()
    assert res.info["events"] == [{"time": 20.0, "path": "story.floor1.stiffness",
                                   "factor": 0.75}]
    # and the intact building differs after the step (the change took effect)
    intact = simulate(plant, Controller(), [wind()], opt,
                      events=[Event(20.0, "story.floor1.stiffness", factor=1.0)])
    assert np.max(np.abs(intact.state("floor1.z") / INCH - zs)) > 0.1


def test_a_unit_step_joins_to_the_uninterrupted_learning_run(plant):
    from reatool.simulation import Event

    opt = RunOptions(duration=20.0, dt=0.01, sample_time=0.1, method="rk4")
    c = network(plant, "sign", 1.0)
    joined = simulate(plant, c, [wind()], opt,
                      events=[Event(8.0, "story.floor1.stiffness", factor=1.0)])
    whole = simulate(plant, c, [wind()], opt)
    assert joined.y.shape == whole.y.shape
    assert np.max(np.abs(joined.y - whole.y) / (np.abs(whole.y).max(axis=0) + 1e-30)) < 1e-9
    assert np.allclose(joined.work, whole.work, rtol=1e-9, atol=1e-9 * np.abs(whole.work).max())
    with pytest.raises(InputError, match="event.time: the event time 8.05 s must be a sample"):
        simulate(plant, c, [wind()], opt,
                 events=[Event(8.05, "story.floor1.stiffness", factor=0.75)])
