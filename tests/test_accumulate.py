"""A step accumulated over a run with fixed inputs passed once (simulation.accumulate)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from reatool.simulation import ClosedLoop, design, design_context
from reatool.simulation._sample import sample_function
from reatool.simulation.accumulate import accumulate
from reatool.simulation.step import parametric_step
from reatool.study import load_study

ROOT = Path(__file__).resolve().parent.parent
FIXED8 = ROOT / "studies" / "optimize_fixed8_fema.toml"


@pytest.mark.parametrize(("n", "base"), [(1, 3), (3, 3), (7, 3), (9, 3), (10, 3), (29, 3),
                                         (400, 20), (437, 20)])
def test_linear_recurrence_closed_form(n, base):
    """x_{j+1} = a x_j + u_j: x_n = a^n x_0 + sum_k a^(n-1-k) u_k, y_j = 2 x_j."""
    x, u, a = ca.MX.sym("x"), ca.MX.sym("u"), ca.MX.sym("a")
    f = ca.Function("f", [x, u, a], [a * x + u, 2 * x])
    F = accumulate(f, n, 1, base=base)
    rng = np.random.default_rng(n)
    us, a0, x0 = rng.normal(size=n), 0.97, 0.3
    X, Y = (np.array(m).ravel() for m in F(x0, ca.DM(us[None, :]), a0))
    want = np.array([a0 ** (j + 1) * x0 + sum(a0 ** (j - k) * us[k] for k in range(j + 1))
                     for j in range(n)])
    np.testing.assert_allclose(X, want, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Y, 2 * np.concatenate([[x0], want[:-1]]), rtol=1e-12,
                               atol=1e-14)
    assert F.name() == "run"


def _numpy_run(x0, U, M, c):
    """x_{j+1} = tanh(M x_j) + c * (U_j[:, 0] - U_j[:, 1]); y_j = sum(x_j)."""
    x, X, Y = x0, [], []
    for j in range(U.shape[1] // 2):
        u = U[:, 2 * j:2 * j + 2]
        Y.append(x.sum())
        x = np.tanh(M @ x) + c * (u[:, 0] - u[:, 1])
        X.append(x)
    return np.array(X).T, np.array(Y)


def test_vector_step_and_its_derivatives_against_numpy():
    """A nonlinear vector step with a two-column step input and a matrix held fixed: the
    run equals a numpy loop, and its derivatives in the fixed inputs (forward and
    reverse) equal central differences of that loop."""
    n, nx = 23, 3
    x, u = ca.MX.sym("x", nx), ca.MX.sym("u", nx, 2)
    M, c = ca.MX.sym("M", nx, nx), ca.MX.sym("c")
    f = ca.Function("f", [x, u, M, c], [ca.tanh(M @ x) + c * (u[:, 0] - u[:, 1]),
                                        ca.sum1(x)])
    F = accumulate(f, n, 1, base=4)
    rng = np.random.default_rng(1)
    x0, U = rng.normal(size=nx), rng.normal(size=(nx, 2 * n))
    M0, c0 = 0.5 * rng.normal(size=(nx, nx)), 0.7
    X, Y = (np.array(m) for m in F(x0, U, M0, c0))
    Xr, Yr = _numpy_run(x0, U, M0, c0)
    np.testing.assert_allclose(X, Xr, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(Y.ravel(), Yr, rtol=1e-13, atol=1e-14)
    # d(sum of the last state and every y)/d(M, c): reverse, forward, central differences
    xs, Us = ca.MX.sym("x0", nx), ca.MX.sym("U", nx, 2 * n)
    Ms, cs = ca.MX.sym("M", nx, nx), ca.MX.sym("c")
    Xs, Ys = F(xs, Us, Ms, cs)
    J = ca.sum1(Xs[:, -1]) + ca.sum2(Ys)
    theta = ca.vertcat(ca.vec(Ms), cs)
    grad = ca.Function("g", [xs, Us, Ms, cs], [ca.gradient(J, theta),
                                               ca.jacobian(J, theta)])
    g_rev, g_fwd = (np.array(m).ravel() for m in grad(x0, U, M0, c0))

    def objective(t):
        Xt, Yt = _numpy_run(x0, U, t[:-1].reshape(nx, nx, order="F"), t[-1])
        return Xt[:, -1].sum() + Yt.sum()

    t0, h = np.concatenate([M0.ravel(order="F"), [c0]]), 1e-6
    fd = np.array([(objective(t0 + h * e) - objective(t0 - h * e)) / (2 * h)
                   for e in np.eye(t0.size)])
    np.testing.assert_allclose(g_rev, fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(g_fwd, fd, rtol=1e-6, atol=1e-8)


def test_bad_arguments():
    x, a = ca.MX.sym("x"), ca.MX.sym("a")
    f = ca.Function("f", [x, a], [a * x])
    with pytest.raises(ValueError, match="n must be at least 1"):
        accumulate(f, 0, 1)
    with pytest.raises(ValueError, match="base must be at least 2"):
        accumulate(f, 5, 1, base=1)
    with pytest.raises(ValueError, match="n_mapped must be in 0 … 1"):
        accumulate(f, 5, 2)


def test_differentiable_run_holds_its_fixed_inputs_once():
    """The differentiated 8-story run (exact step rebuilt from p: its matrices D(p), 1656
    numbers) and its derivatives never hold p, D(p) and the controller's numbers
    repeated over the samples: their working memory stays below half of one such copy
    (CasADi's mapaccum repeated them: 1.6x, 5.6x and 4.2x of it)."""
    st = load_study(FIXED8)
    c = st.controller("LQ")
    ctx = design_context(st.plant, st.options, st.excitations, nonlinear=False)
    c.design(ctx)
    tun = c.tunables(ctx)
    opts = dataclasses.replace(st.options, energy=False, duration=10.0)
    loop = ClosedLoop(st.plant, c, opts, nonlinear=False)
    F = loop.differentiable_function(None, tun.law, tun.theta0.size, base=20)
    _, n_d, _ = parametric_step(loop.plant, loop.model_plant, opts.dt, opts.method,
                                opts.substeps, False)
    repeated = (st.plant.n_p + n_d + tun.theta0.size) * loop.N
    for G in (F, F.forward(1), F.reverse(1)):
        assert G.sz_w() < repeated / 2, G.name()


STUDIES = ROOT / "studies"


@pytest.mark.parametrize(("study", "controller"), [
    ("ex4_1_wind.toml", "P"),  # exact step, ten steps per sample
    ("ex5_4_fixed8_lqr.toml", "LQ"),  # 8-story, one step per sample
    ("ex10_1_rea.toml", "SM"),  # sliding mode through the actuator's limits
    ("faults_sdof.toml", "LQ"),  # an actuator model with parameters (pa)
])
def test_whole_run_equals_casadis_mapaccum_bit_for_bit(study, controller):
    """The vm engine's run (:meth:`ClosedLoop.function`, accumulated with p and pa passed
    once) against CasADi's own ``mapaccum`` of the same sample, which repeats them over
    the samples: the same numbers bit for bit, over 437 samples (a tower of 100, 10 and 1
    steps) and in every run state after a sample."""
    st = load_study(STUDIES / study)
    opts = dataclasses.replace(st.options, duration=437 * st.options.Ts)
    c = design(st.plant, st.controller(controller), opts, st.excitations,
               nonlinear=st.nonlinear)
    loop = ClosedLoop(st.plant, c, opts, nonlinear=st.nonlinear)
    W = loop.data(st.excitations)
    F = loop.function(W)
    sample = sample_function(loop, loop.law_function(held=True), None, 0, 0, None)
    P, PA = ca.MX.sym("p", loop.plant.n_p), ca.MX.sym("pa", loop.actuator.params().size)
    A, O = sample.mapaccum("run", loop.N)(ca.DM(loop.initial_state()), ca.DM(W),
                                          ca.DM(loop.times()[None, :]), P,
                                          *([PA] if PA.numel() else []))
    G = ca.Function("reference", [P, PA], [A, O])
    pa = loop.actuator.params()
    got, want = F(loop.p, pa), G(loop.p, pa)
    assert loop.N == 437 and np.array(got[1]).shape[1] == 437
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(np.array(g), np.array(w))
    assert np.isfinite(np.array(got[1])).all() and np.abs(np.array(got[1])).max() > 0
