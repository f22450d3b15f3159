"""Adaptive fuzzy control (seed ch. 8): eq. 8.7 written out in numpy for random inputs and
parameters, one sign-approximated update with momentum by hand (8.29–8.33), the model
gradient against finite differences, training pairs against the proportional law, both
engine paths, on-line adaptation, study keys, and Table 8.1's displacement."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from reatool.control.base import DesignContext
from reatool.control.learning.fuzzy import FuzzyController
from reatool.control.proportional import Proportional
from reatool.control.registry import make_controller
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import InputError
from reatool.excitation import Wind
from reatool.model import model_from_dict
from reatool.simulation import simulate
from reatool.simulation.disturbance import disturbance_preview
from reatool.simulation.options import RunOptions

ROOT = Path(__file__).resolve().parents[1]
KIP, INCH = 4448.2216152605, 0.0254


@pytest.fixture(scope="module")
def plant():
    d = tomllib.loads((ROOT / "models" / "sdof_tmd.toml").read_text())
    del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def wind():
    return Wind(amplitude=9.75 * KIP, frequency=1.0)


def ctx_of(plant, Ts=0.1, excitations=None):
    extra, trial_run = {}, None
    if excitations is not None:  # what a closed loop offers: the preview and a trial run
        extra = {"disturbance": disturbance_preview(excitations, plant)}

        def trial_run(c, duration, nonlinear=True):
            return simulate(plant, c, excitations,
                            RunOptions(duration=duration, dt=0.01, sample_time=Ts),
                            nonlinear=nonlinear)

    return DesignContext(plant=plant, linear=mechanical(linearize(plant)), sample_time=Ts,
                         dt=0.01, extra=extra, trial_run=trial_run)


def eq_8_7(x1, x2, ubar, c1, c2, s1, s2):
    mu1 = np.exp(-((x1 - c1) / s1) ** 2)
    mu2 = np.exp(-((x2 - c2) / s2) ** 2)
    return np.sum(ubar * mu1 * mu2) / np.sum(mu1 * mu2)


def random_rules(rng, M):
    return np.column_stack([rng.uniform(-1, 1, M), rng.uniform(-1, 1, M),
                            rng.uniform(-15, 15, M)])


def fuzzy(plant, rules, **kw):
    c = FuzzyController(["floor1.disp", "floor1.vel"], rules, name="F", **kw)
    c.design(ctx_of(plant))
    return c


def test_output_equals_eq_8_7_for_random_inputs_and_parameters(plant):
    rng = np.random.default_rng(0)
    for M in (1, 7, 50):
        c = fuzzy(plant, random_rules(rng, M), width=0.3, learning_rate=0.0)
        for _ in range(5):
            theta = np.concatenate([rng.uniform(-15, 15, M), rng.uniform(-1, 1, 2 * M),
                                    rng.uniform(0.2, 1.0, 2 * M)])
            x1, x2 = rng.uniform(-1, 1, 2)
            u, _ = c.output(x1, x2, theta)
            ref = eq_8_7(x1, x2, *(theta[i * M:(i + 1) * M] for i in range(5)))
            assert float(u) == pytest.approx(ref, rel=1e-12, abs=1e-12)
        # through the law (no learning): u_k = 8.7 at the measured inputs, in SI
        x = np.array([0.3 * INCH, 0.0, -0.2 * INCH, 0.0])
        z = c.initial_state()
        u, _ = c.law(x, np.zeros(2), z, 0.0)
        R = c.rules
        ref = eq_8_7(0.3, -0.2, R[:, 2], R[:, 0], R[:, 1], 0.3, 0.3)
        assert u[0] == pytest.approx(ref * KIP, rel=1e-10)


@pytest.mark.parametrize("gradient", ["sign", "difference"])
def test_one_update_is_the_sign_approximated_step_with_momentum(plant, gradient):
    rng = np.random.default_rng(1)
    M = 6
    c = fuzzy(plant, random_rules(rng, M), width=[0.4, 0.5], learning_rate=0.05,
              momentum=0.8, adapt=["output_centers", "input_centers", "widths"],
              gradient=gradient)
    theta = np.concatenate([rng.uniform(-15, 15, M), rng.uniform(-1, 1, 2 * M),
                            rng.uniform(0.3, 0.8, 2 * M)])
    dth = rng.normal(size=5 * M) * 0.01
    xp, yp, up, up2 = rng.uniform(-1, 1, 2), 0.1, 2.0 * KIP, 5.0 * KIP
    z = np.concatenate([theta, dth, xp, [yp, up, up2]])
    x = np.array([0.4 * INCH, 0.01, 0.3 * INCH, -0.02])
    u, zn = c.law(x, np.zeros(2), z, 0.0)

    ubar, c1, c2, s1, s2 = (theta[i * M:(i + 1) * M] for i in range(5))
    y = 0.4                                      # inches: zs of the one-story building
    e = -y
    s = np.sign(y - yp) * np.sign(up - up2)      # = -1 here
    s = -s if gradient == "sign" else s
    uprev = eq_8_7(xp[0], xp[1], ubar, c1, c2, s1, s2)
    g = 0.05 * e * s * np.concatenate([np.ones(M), np.sign((ubar - uprev) * (xp[0] - c1)),
                                       np.sign((ubar - uprev) * (xp[1] - c2)),
                                       np.sign(ubar - uprev), np.sign(ubar - uprev)])
    dnew = 0.8 * dth + 0.2 * g
    tnew = theta + dnew
    assert np.allclose(zn[:5 * M], tnew, rtol=1e-12, atol=1e-14)
    assert np.allclose(zn[5 * M:10 * M], dnew, rtol=1e-12, atol=1e-14)
    ref = eq_8_7(0.4, 0.3, *(tnew[i * M:(i + 1) * M] for i in range(5)))
    assert u[0] == pytest.approx(ref * KIP, rel=1e-10)
    assert np.allclose(zn[10 * M:], [0.4, 0.3, 0.4, u[0], up])


def test_model_gradient_is_the_exact_gradient_of_eq_8_7(plant):
    rng = np.random.default_rng(2)
    M = 5
    c = fuzzy(plant, random_rules(rng, M), width=0.5, learning_rate=3.0, momentum=0.0,
              adapt=["output_centers", "input_centers", "widths"], gradient="model")
    theta = np.concatenate([rng.uniform(-15, 15, M), rng.uniform(-1, 1, 2 * M),
                            rng.uniform(0.4, 0.8, 2 * M)])
    xp = rng.uniform(-0.5, 0.5, 2)
    z = np.concatenate([theta, np.zeros(5 * M), xp, [0.0, 0.0, 0.0]])
    _, zn = c.law(np.array([0.2 * INCH, 0, 0, 0]), np.zeros(2), z, 0.0)
    grad = np.zeros(5 * M)
    for i in range(5 * M):
        d = np.zeros(5 * M)
        d[i] = 1e-6
        fp = eq_8_7(*xp, *((theta + d)[j * M:(j + 1) * M] for j in range(5)))
        fm = eq_8_7(*xp, *((theta - d)[j * M:(j + 1) * M] for j in range(5)))
        grad[i] = (fp - fm) / 2e-6
    step = 3.0 * (-0.2) * c.model_gradient * grad
    assert np.allclose(zn[:5 * M] - theta, step, rtol=1e-6, atol=1e-12)
    # the model's one-sample gain: dy[in]/du[kip] of the SDOF under a held force (<0)
    assert -6e-5 < c.model_gradient < -4e-5


def test_rules_are_pairs_recorded_from_the_training_run(plant):
    P = Proportional("floor1.disp", 15 * KIP / INCH, name="P")
    c = FuzzyController(["floor1.disp", "floor1.vel"], None, name="F", trainer=P, pairs=20,
                        training_duration=20.0, training_nonlinear=False)
    c.design(ctx_of(plant, excitations=[wind()]))
    R = c.rules
    assert R.shape == (20, 3)
    assert np.allclose(R[:, 2], 15.0 * R[:, 0], rtol=1e-12)        # u = +15 zs (kip, in)
    ref = simulate(plant, Proportional("floor1.disp", 15 * KIP / INCH, name="P"), [wind()],
                   RunOptions(duration=20.0, dt=0.01, sample_time=0.1))
    t = (np.arange(20) + 1) * 1.0 - 0.1                            # every 1 s, last 19.9 s
    rows = np.round(t / 0.01).astype(int)
    assert np.allclose(R[:, 0], ref.output("floor1.disp")[rows] / INCH, rtol=1e-9)
    assert np.allclose(R[:, 1], ref.output("floor1.vel")[rows] / INCH, rtol=1e-9)


def test_symbolic_and_stepping_paths_give_the_same_run(plant):
    rng = np.random.default_rng(3)
    c = fuzzy(plant, random_rules(rng, 12), width=0.3, learning_rate=0.02,
              adapt=["output_centers", "input_centers", "widths"], force_limit=12 * KIP)
    opt = RunOptions(duration=20.0, dt=0.01, sample_time=0.1)
    a = simulate(plant, c, [wind()], opt, engine="vm")
    b = simulate(plant, c, [wind()], opt, engine="blas")
    assert np.max(np.abs(a.y - b.y) / (np.abs(a.y).max(axis=0) + 1e-30)) < 1e-9
    assert np.abs(a.u).max() <= 12 * KIP * (1 + 1e-12)


def test_model_gradient_adaptation_lowers_the_error_of_a_weak_rule_base(plant):
    # rules of a weak proportional feedback (u = +3 zs); 150 s of stationary wind
    P = Proportional("floor1.disp", 3 * KIP / INCH, name="P")
    opt = RunOptions(duration=150.0, dt=0.01, sample_time=0.1)

    def run(eta):
        c = FuzzyController(["floor1.disp", "floor1.vel"], None, name="F", width=0.1,
                            learning_rate=eta, momentum=0.95, adapt=["output_centers"],
                            gradient="model", trainer=P, pairs=30, training_duration=30.0)
        return simulate(plant, c, [wind()], opt).output("floor1.disp")

    y, y0 = run(1e4), run(0.0)
    n = y.size // 3

    def rms(v):
        return float(np.sqrt(np.mean(v ** 2)))

    assert rms(y[-n:]) < 0.7 * rms(y[:n])
    assert rms(y[-n:]) < 0.5 * rms(y0[-n:])


def test_study_keys(plant, tmp_path):
    f = tmp_path / "s.toml"
    p = {"name": "P", "kind": "proportional", "output": "floor1.disp", "gain": 15}
    t = {"name": "F", "kind": "fuzzy", "inputs": ["floor1.disp", "floor1.vel"],
         "training": {"controller": p, "pairs": 10, "duration": 5.0}, "width": [0.1, 0.2],
         "learning_rate": 0.02, "momentum": 0.9, "adapt": ["widths"], "force_limit": 20}
    c = make_controller(t, plant, file=f)
    assert c.pairs == 10 and c.training_duration == 5.0 and np.allclose(c.width, [0.1, 0.2])
    assert c.adapt == ("widths",) and c.force_limit == pytest.approx(20 * KIP)
    assert np.allclose(c.trainer.gain, 15 * KIP / INCH, rtol=1e-12)
    for bad, key in [({"inputs": ["floor1.disp"]}, "inputs"),
                     ({"inputs": ["floor1.disp", "tmd.force"]}, "inputs"),
                     ({"adapt": ["gains"]}, "adapt"), ({"momentum": 1.0}, "momentum"),
                     ({"training": {"controller": "nobody"}}, "training.controller"),
                     ({"training": {"controller": p, "bogus": 1}}, "training.bogus"),
                     ({"gradient": "exact"}, "gradient")]:
        with pytest.raises(InputError, match=f"controller.F.{key}"):
            make_controller({**t, **bad}, plant, file=f)


def test_ex8_1_peak_displacement_reproduces_table_8_1():
    from reatool.study import load_study
    from reatool.study.run import run_controller

    st = load_study(ROOT / "studies" / "ex8_1_fuzzy.toml")
    run = run_controller(st, st.controller("fuzzy"))
    peak = run.metrics.as_json()["metrics"]["floor1.disp"]["peak"] / INCH
    assert peak == pytest.approx(0.9760, rel=0.02)          # seed Table 8.1
