"""The closed-loop engine against independent integrations (scipy) of the same loop."""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from reatool import numerics
from reatool.analysis.energy import result_energy
from reatool.analysis.metrics import metric_names, run_metrics
from reatool.control.basic import Passive, StateFeedback
from reatool.dynamics import build_plant, linearize
from reatool.errors import ComputationError, InputError
from reatool.excitation import Wind
from reatool.model import model_from_dict
from reatool.simulation import ClosedLoop, design, simulate, step
from reatool.simulation import _batch as batch
from reatool.simulation._engines import Engine, choose
from reatool.simulation.options import RunOptions

MODELS = Path(__file__).resolve().parents[1] / "models"
KIP, INCH = 4448.2216152605, 0.0254
MS, CS, KS = 104.0, 2.08, 104.0  # kip, in, s
MD, CD, KD = 2.08, 0.137, 1.73


def sdof(hysteresis: bool):
    d = tomllib.loads((MODELS / "sdof_tmd.toml").read_text())
    if not hysteresis:
        del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def wind_file_units(t):
    return 9.75 * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t) + 4 * np.sin(4 * t))


def rhs_file_units(t, x, u, bw=None):
    """Eq. 3.14 with the damper, in kip/in/s, written out by hand (zd relative)."""
    zs, zd, vs, vd = x[:4]
    f = wind_file_units(t)
    if bw is None:
        Fs = KS * zs
    else:
        a, A, be, ga, n, Dy = bw
        Fs = a * KS * zs + (1 - a) * KS * Dy * x[4]
    acc_s = (-CS * vs - Fs + CD * vd + KD * zd - u + f) / MS
    acc_d = (-CD * vd - KD * zd + u) / MD - acc_s
    dx = [vs, vd, acc_s, acc_d]
    if bw is not None:
        a, A, be, ga, n, Dy = bw
        nu = x[4]
        dx.append((A * vs - be * abs(vs) * abs(nu) ** (n - 1) * nu - ga * vs * abs(nu) ** n) / Dy)
    return dx


def reference_loop(K_file, Ts, delay, duration, bw=None, limit=None):
    """A solve_ivp per sample with a held, delayed input — the baseline a user writes."""
    n = 5 if bw is not None else 4
    x = np.zeros(n)
    d = round(delay / Ts)
    queue = [0.0] * d
    out_t, out_x = [], []
    for k in range(round(duration / Ts)):
        u = -float(K_file @ x[:4])  # controllers measure the mechanical states
        if limit is not None:
            u = float(np.clip(u, -limit, limit))
        queue.append(u)
        ua = queue.pop(0)
        sol = solve_ivp(rhs_file_units, (k * Ts, (k + 1) * Ts), x, args=(ua, bw), rtol=1e-11,
                        atol=1e-13, method="DOP853")
        x = sol.y[:, -1]
        out_t.append((k + 1) * Ts)
        out_x.append(x.copy())
    return np.array(out_t), np.array(out_x)


def si_gain(plant, K_file):
    s_x = plant.measured_state_scale
    return (np.atleast_2d(K_file) / s_x[None, :]) * plant.input_scale[:, None]


def wind():
    return Wind(amplitude=9.75 * KIP, frequency=1.0)


@pytest.mark.parametrize("hysteresis", [False, True])
def test_sampled_delayed_saturated_feedback_matches_scipy(hysteresis):
    plant = sdof(hysteresis)
    K_file = np.array([-128.0780, 1.8746, 37.5252, 5.8866])
    opt = RunOptions(duration=20.0, dt=0.01, sample_time=0.1, delay=0.2, force_limit=30 * KIP,
                     substeps=2)
    res = simulate(plant, StateFeedback(si_gain(plant, K_file), force_limit=None), [wind()],
                   opt)
    bw = (0.1, 1.0, 0.18, 0.18, 2.0, 1.0) if hysteresis else None
    t_ref, x_ref = reference_loop(K_file, 0.1, 0.2, 20.0, bw=bw, limit=30.0)
    # our states at the sample instants t = (k+1) Ts are rows (k+1)*10 of res.x
    idx = np.round(t_ref[:-1] / 0.01).astype(int)
    ours = res.x[idx] / plant.state_scale[None, :]
    ref = x_ref[:-1]
    scale = np.abs(ref[:, :4]).max(axis=0)
    err = (np.abs(ours[:, :4] - ref[:, :4]) / scale).max()
    assert err < (1e-7 if not hysteresis else 1e-5)
    np.testing.assert_allclose(res.x_final / plant.state_scale, x_ref[-1],
                               atol=1e-5 * scale.max())
    assert np.abs(res.u).max() <= 30 * KIP * (1 + 1e-12)


def test_symbolic_and_stepping_paths_agree():
    plant = sdof(True)
    K_file = np.array([-128.0780, 1.8746, 37.5252, 5.8866])
    opt = RunOptions(duration=10.0, dt=0.01, sample_time=0.05, delay=0.03, force_limit=25 * KIP)
    c = StateFeedback(si_gain(plant, K_file))
    a = simulate(plant, c, [wind()], opt, engine="vm")
    b = simulate(plant, c, [wind()], opt, engine="blas")
    for name in ("y", "x", "u", "work"):
        A, B = getattr(a, name), getattr(b, name)
        assert np.abs(A - B).max() <= 1e-9 * np.abs(A).max()


def test_exact_and_rk4_agree_on_a_linear_plant():
    plant = sdof(False)
    c = StateFeedback(si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866]))
    ex = simulate(plant, c, [wind()], RunOptions(50.0, 0.01, 0.1, method="exact"))
    rk = simulate(plant, c, [wind()], RunOptions(50.0, 0.01, 0.1, method="rk4", substeps=2))
    d = ex.output("floor1.disp")
    assert np.abs(d - rk.output("floor1.disp")).max() < 1e-8 * np.abs(d).max()


def test_passive_wind_response_equals_solve_ivp():
    plant = sdof(False)
    res = simulate(plant, Passive(), [wind()], RunOptions(30.0, 0.01))
    sol = solve_ivp(rhs_file_units, (0, 30), np.zeros(4), args=(0.0,), rtol=1e-11, atol=1e-13,
                    t_eval=res.t, method="DOP853")
    zs = res.output("floor1.disp") / INCH
    assert np.abs(zs - sol.y[0]).max() < 1e-7 * np.abs(sol.y[0]).max()
    stroke = res.output("tmd.stroke") / INCH
    assert np.abs(stroke - sol.y[1]).max() < 1e-7 * np.abs(sol.y[1]).max()


def test_power_limit_holds_at_every_sample():
    plant = sdof(False)
    c = StateFeedback(si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866]))
    P = 2000.0  # W
    res = simulate(plant, c, [wind()], RunOptions(20.0, 0.01, 0.1, power_limit=P))
    # at the sample instants the commanded power is within the limit
    k = np.arange(0, len(res.t), 10)
    power = res.output("tmd.power")[k]
    assert np.abs(power).max() <= P * (1 + 1e-9)
    assert np.abs(power).max() > 0.5 * P  # the limit is active


def test_divergence_names_time_and_output():
    plant = sdof(False)
    c = StateFeedback(si_gain(plant, [500.0, 0, 0, 0]))  # u = -500 zs: destabilising
    with pytest.raises(ComputationError, match=r"diverged at t = .* s: \S+"):
        simulate(plant, c, [wind()], RunOptions(200.0, 0.01, 0.1))


@pytest.mark.parametrize("kw,key", [
    (dict(duration=10, dt=0.0), "dt"),
    (dict(duration=10, dt=-0.01), "dt"),
    (dict(duration=10, dt=0.01, sample_time=0.015), "sample_time"),
    (dict(duration=10, dt=0.01, delay=0.005), "delay"),
    (dict(duration=10.05, dt=0.01, sample_time=0.1), "duration"),
])
def test_bad_run_options(kw, key):
    with pytest.raises(InputError, match=key):
        RunOptions(**kw)


def test_batch_equals_single_runs():
    plant = sdof(False)
    K0 = si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866])[0]
    gains = np.array([K0, 0.7 * K0, 1.3 * K0])
    opt = RunOptions(20.0, 0.01, 0.01, force_limit=15 * KIP, energy=False)
    bm = batch.batch_state_feedback(plant, gains, [wind()], opt)
    for b in range(3):
        r = simulate(plant, StateFeedback(gains[b:b + 1]), [wind()], opt)
        np.testing.assert_allclose(bm.peak[b], np.abs(r.y).max(axis=0), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(bm.rms[b], np.sqrt((r.y ** 2).mean(axis=0)), rtol=1e-8,
                                   atol=1e-12)
        # the run's energies by the trapezoid of each step's power at its start and end
        # under its held command: f(x, u) v(x), the end from the next step's state
        p0 = r.output("tmd.power")
        u = r.output("tmd.force")  # the force input held over the step (ideal actuator)
        lin = linearize(plant)
        v_row = lin.C[lin.output_names.index("tmd.stroke_velocity")]
        v_end = np.append(r.output("tmd.stroke_velocity")[1:], v_row @ r.final.x)
        p1 = u * v_end
        net = np.sum(0.5 * 0.01 * (p0 + p1))
        pos = np.sum(0.5 * 0.01 * (np.maximum(p0, 0) + np.maximum(p1, 0)))
        assert bm.energy_net[b] == pytest.approx(net, rel=1e-9)
        assert bm.energy_without_regen[b] == pytest.approx(pos, rel=1e-9)
        m = result_energy(r, plant)  # the run metrics' quadrature: the same numbers
        assert bm.energy_net[b] == pytest.approx(m.drawn, rel=1e-9)
        assert bm.energy_without_regen[b] == pytest.approx(m.without_regen_peak,
                                                           rel=1e-9)


def test_batch_compiled_loop_equals_the_numpy_loop(monkeypatch):
    """The C loop of the gain sets against the numpy loop: a held sample (Ts = 5 dt), a
    force limit that acts, a batch not a whole number of blocks; without the limit a
    diverging gain set, whose peaks are NaN in both."""
    if not numerics.compiler_available():
        pytest.skip("no C compiler")
    plant = sdof(False)
    K0 = si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866])[0]
    outs = ["floor1.drift", "tmd.stroke", "tmd.force", "tmd.power"]
    assert batch._kernel(plant.n_x, 1, len(outs), 1) is not None  # the sizes run here
    cases = [(K0[None, :] * np.linspace(0.5, 1.5, 7)[:, None],
              RunOptions(20.0, 0.01, 0.05, force_limit=5 * KIP, energy=False)),
             (np.array([K0, 300 * K0]), RunOptions(20.0, 0.01, 0.05, energy=False))]
    results = []
    for gains, opt in cases:
        with np.errstate(all="ignore"):
            compiled = batch.batch_state_feedback(plant, gains, [wind()], opt, outputs=outs)
            with monkeypatch.context() as m:
                m.setattr(batch, "_kernel", lambda *sizes: None)
                plain = batch.batch_state_feedback(plant, gains, [wind()], opt,
                                                   outputs=outs)
        for f in ("peak", "rms", "energy_net", "energy_without_regen"):
            np.testing.assert_allclose(getattr(compiled, f), getattr(plain, f),
                                       rtol=1e-12, atol=1e-300)
        results.append(plain)
    u = np.abs(results[0].peak[:, outs.index("tmd.force")])
    assert np.all(u <= 5 * KIP * (1 + 1e-12)) and np.any(u >= 5 * KIP * (1 - 1e-12))
    assert np.all(np.isfinite(results[1].peak[0])) and np.all(np.isnan(results[1].peak[1]))


def test_run_function_maps_over_parameter_sets():
    """The compiled run is a Function of the plant parameters: Function.map batches it."""
    from reatool.simulation import ClosedLoop, design

    plant = sdof(False)
    opt = RunOptions(10.0, 0.01, 0.1, method="rk4", energy=False)
    loop = ClosedLoop(plant, design(plant, Passive(), opt), opt)
    F = loop.function(loop.data([wind()]))
    ik = plant.param_index("story.floor1.stiffness")
    P = np.repeat(plant.p0[:, None], 3, axis=1)
    P[ik] *= [0.8, 1.0, 1.25]
    acc, _ = F.map(3)(P, np.zeros((0, 3)))
    finals = np.array(acc)[: plant.n_x].reshape(plant.n_x, -1)
    # each column equals a separate run with that stiffness (independent reference: the
    # hand-written equations of motion integrated by solve_ivp)
    for b, scale in enumerate([0.8, 1.0, 1.25]):
        def rhs(t, x, scale=scale):
            zs, zd, vs, vd = x
            acc_s = (-CS * vs - KS * scale * zs + CD * vd + KD * zd + wind_file_units(t)) / MS
            return [vs, vd, acc_s, (-CD * vd - KD * zd) / MD - acc_s]

        sol = solve_ivp(rhs, (0, 10), np.zeros(4), rtol=1e-11, atol=1e-13, method="DOP853")
        final = np.array(acc)[: plant.n_x, (b + 1) * opt.n_samples - 1] / plant.state_scale
        np.testing.assert_allclose(final, sol.y[:, -1], rtol=1e-6, atol=1e-9)
    assert finals.shape[1] == 3 * opt.n_samples


def test_parameters_given_to_a_linear_run_enter_its_exact_discretisation():
    plant = sdof(False)
    p = plant.p0.copy()
    p[plant.param_index("story.floor1.stiffness")] *= 1.3
    exact = simulate(plant, Passive(), [wind()], RunOptions(20.0, 0.01), p=p)
    rk4 = simulate(plant, Passive(), [wind()], RunOptions(20.0, 0.01, method="rk4"), p=p)
    d = rk4.output("floor1.disp")
    assert np.abs(exact.output("floor1.disp") - d).max() < 1e-7 * np.abs(d).max()


def test_every_engine_gives_the_same_metrics_and_the_batch_its_energies():
    """The same run on every engine (and the gain-set batch): every run metric to 1e-9."""
    plant = sdof(False)
    K = si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866])
    opt = RunOptions(20.0, 0.01, 0.01)  # one step per sample, no delay: modal admits it
    engines = ["vm", "blas", "modal"] + (["jit", "compiled"] if numerics.compiler_available()
                                         else [])
    runs = {e: simulate(plant, StateFeedback(K), [wind()], opt, engine=e) for e in engines}
    assert {e: r.info["engine"] for e, r in runs.items()} == {e: e for e in engines}
    metrics = {e: run_metrics(r, plant) for e, r in runs.items()}
    names = metric_names(plant)
    ref = metrics["vm"]
    scale = {n: abs(ref.value(n) or 0.0) for n in names}
    for e, m in metrics.items():
        for n in names:
            a, b = m.value(n), ref.value(n)
            if b is None:
                assert a is None, (e, n)
                continue
            tol = 1e-9 * max(scale[n], 1e-300)
            if n == "energy_balance.residual":  # a ratio of sums near round-off itself
                tol = 1e-9
            assert abs(a - b) <= tol, (e, n, a, b)
    assert ref.energy.drawn != 0 and ref.value("tmd.power.peak") > 0
    bm = batch.batch_state_feedback(plant, K, [wind()], opt)
    for i, n in enumerate(bm.output_names):
        assert bm.peak[0, i] == pytest.approx(ref.value(f"{n}.peak"), rel=1e-9, abs=1e-300)
        assert bm.rms[0, i] == pytest.approx(ref.value(f"{n}.rms"), rel=1e-9, abs=1e-300)
    assert bm.energy_net[0] == pytest.approx(ref.energy.drawn, rel=1e-9)
    assert bm.energy_without_regen[0] == pytest.approx(ref.energy.without_regen_peak, rel=1e-9)
    # the batch behind the engine protocol, its columns gain sets: each column's metrics
    # equal every engine's for the same gains, by the C loop and by the numpy loop
    softer = simulate(plant, StateFeedback(0.7 * K), [wind()], opt, engine="vm")
    refs = [metrics, {"vm": run_metrics(softer, plant)}]
    kept = [n for n in names if n.endswith((".peak", ".rms"))
            and n.rpartition(".")[0] in plant.output_names]
    kept += ["energy.drawn", "energy.without_regen_peak"]
    for kernel in (True, False):
        with pytest.MonkeyPatch.context() as mp:
            if not kernel:
                mp.setattr(batch, "_kernel", lambda *sizes: None)
            engine = batch.GainSetEngine(plant, [wind()], opt)
            assert isinstance(engine, Engine) and engine.compiled == (
                kernel and numerics.compiler_available())
            cols = engine.run_columns([K[0], 0.7 * K[0]], np.zeros((2, plant.n_x)),
                                      [opt.n_samples] * 2)
        assert [c.n_samples for c in cols] == [opt.n_samples] * 2
        assert all(c.records == {} for c in cols)  # no histories kept
        for col, by_engine in zip(cols, refs, strict=True):
            for e, m in by_engine.items():
                for n in kept:
                    assert col.value(n) == pytest.approx(m.value(n), rel=1e-9,
                                                         abs=1e-300), (kernel, e, n)
    with pytest.raises(KeyError, match="energy.drawn"):
        cols[0].value("floor1.drift.smooth_peak")
    with pytest.raises(ValueError, match="at rest"):
        engine.run_columns([K[0]], np.ones((1, plant.n_x)), [opt.n_samples])
    # the estimate: the C batch of many gain sets is cheaper per set than a compiled run
    if numerics.compiler_available():
        engine = batch.GainSetEngine(plant, [wind()], opt)
        loop = ClosedLoop(plant, design(plant, StateFeedback(K), opt), opt)
        loop_cost = choose(loop, "compiled").cost()
        assert 0 < engine.cost(columns=1000) < loop_cost


def test_former_path_values_still_run_with_a_deprecation_warning():
    plant = sdof(False)
    K = si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866])
    opt = RunOptions(5.0, 0.01, 0.1, energy=False)
    new = {e: simulate(plant, StateFeedback(K), [wind()], opt, engine=e) for e in ("vm", "blas")}
    for path, engine in (("symbolic", "vm"), ("stepping", "blas"), ("auto", None)):
        with pytest.warns(DeprecationWarning, match="path= is deprecated"):
            old = simulate(plant, StateFeedback(K), [wind()], opt, path=path)
        if engine is not None:
            assert old.info["engine"] == engine
            np.testing.assert_array_equal(old.y, new[engine].y)
    with pytest.raises(ValueError, match="not both"):
        simulate(plant, StateFeedback(K), [wind()], opt, engine="vm", path="stepping")


def test_a_run_decides_once_whether_it_integrates_the_linear_model(monkeypatch):
    """The memory estimate and the loop share one decision: the plant's hysteresis is
    asked once per run."""
    calls = []
    real = step.uses_linear_model

    def counted(*args):
        calls.append(args)
        return real(*args)

    for mod in ("run", "memory", "closed_loop"):
        module = importlib.import_module(f"reatool.simulation.{mod}")
        if hasattr(module, "uses_linear_model"):
            monkeypatch.setattr(module, "uses_linear_model", counted)
    plant = sdof(True)
    K = si_gain(plant, [-128.0780, 1.8746, 37.5252, 5.8866])
    r = simulate(plant, StateFeedback(K), [wind()], RunOptions(2.0, 0.01, 0.1),
                 nonlinear=False)
    assert len(calls) == 1 and len(r.t) == 200
