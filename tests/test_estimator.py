"""Kalman filters, observers and output feedback (reatool.control.estimator).

Independent references: python-control's ``dlqe`` on the sampled model computed here
with scipy's matrix exponential, eigenvalues of the loop assembled here from the
controller's own symbolic law and the exact sampled plant, the full-state LQR run.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

import reatool as rt
from reatool.control.estimator import OutputFeedback, SampledModel, check_pair, observability
from reatool.errors import InputError
from reatool.numerics import compiler_available

control = pytest.importorskip("control")

ROOT = Path(__file__).resolve().parent.parent
Q8 = {"default": 0.0, **{f"floor{i}.z": 1e5 for i in range(1, 9)}}


@pytest.fixture(scope="module")
def plant8():
    return rt.build_plant(rt.load_model(ROOT / "models/fixed8_tmd.toml"), hysteresis=False)


@pytest.fixture(scope="module")
def sdof():
    return rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)


@pytest.fixture(scope="module")
def quake():
    return rt.load_study(ROOT / "studies/ex5_2_quake.toml").excitations


def _sampled(plant, T):
    """``Ad, Bd, Gd`` of the mechanical linearisation held over ``T`` (scipy)."""
    lin = rt.mechanical(rt.linearize(plant))
    A, B, H = lin.A, lin.B, lin.H
    n, m = A.shape[0], B.shape[1] + H.shape[1]
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n], Mx[:n, n:] = A, np.hstack([B, H])
    E = sla.expm(Mx * T)
    return lin, E[:n, :n], E[:n, n:n + B.shape[1]], E[:n, n + B.shape[1]:]


def _rows(lin, names):
    idx = [lin.output_names.index(n) for n in names]
    return lin.C[idx], lin.D[idx], lin.Dw[idx]


def _match(a, b):
    """Largest distance between two sets of eigenvalues paired one to one."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.size == b.size
    d = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(d)
    return float(d[r, c].max())


def _accel_lqg(plant, floors=(2, 5, 8), noise=0.02, **keys):
    sensors = [{"name": f"a{i}", "measures": f"floor{i}.acc", "noise": noise, "seed": i}
               for i in floors]
    return rt.controller(plant, "lqg", name="LQG", Q=Q8, R=1e-4, sensors=sensors,
                         **keys)


@pytest.mark.parametrize("form", ["predictor", "current"])
def test_kalman_gain_equals_python_control_dlqe(plant8, quake, form):
    T = 0.01
    c = _accel_lqg(plant8, process_noise="0.5 m/s^2", form=form)
    rt.design(plant8, c, sample_time=T, excitations=quake)
    lin, Ad, Bd, Gd = _sampled(plant8, T)
    C, D, F = _rows(lin, ["floor2.acc", "floor5.acc", "floor8.acc"])
    g = plant8.disturbance_names.index("ground.acc")
    assert np.allclose(F[:, g], 0.0, atol=1e-12)  # absolute accelerations: no direct ag
    QN = np.array([[0.5 ** 2]])
    RN = np.eye(3) * 0.02 ** 2
    L, P, _ = control.dlqe(Ad, Gd[:, [g]], C, QN, RN)
    d = c.design_
    assert np.max(np.abs(d.L - L)) <= 1e-8 * np.max(np.abs(L))
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    assert np.max(np.abs(d.M - M)) <= 1e-8 * np.max(np.abs(M))
    want = d.M if form == "current" else d.L
    assert np.allclose(np.array(c.design_summary()["estimator_gain"]), want, rtol=0, atol=0)


def _loop_eigenvalues(plant, c, T):
    """Eigenvalues of one sample of the loop: the plant held over ``T`` (scipy) and the
    controller's own symbolic law, linearised at rest (noise generators left out)."""
    lin, Ad, Bd, Gd = _sampled(plant, T)
    n = Ad.shape[0]
    x = ca.SX.sym("x", n)
    z = ca.SX.sym("z", c.n_state)
    w = ca.DM.zeros(plant.n_w)
    u, zn = c.law(x, w, z, 0.0)
    xn = ca.mtimes(ca.DM(Ad), x) + ca.mtimes(ca.DM(Bd), u)
    s = ca.vertcat(x, z)
    J = np.array(ca.Function("J", [s], [ca.jacobian(ca.vertcat(xn, zn), s)])(
        np.r_[np.zeros(n), c.initial_state()]))
    nx = c.design_.model.A.shape[0]
    sa = c.sensor_array
    rng = n + nx + plant.n_u + sa.n_filter + np.arange(sa.n_noise)
    keep = np.setdiff1d(np.arange(J.shape[0]), rng)
    return np.linalg.eigvals(J[np.ix_(keep, keep)]), (Ad, Bd, C_of(lin, c))


def C_of(lin, c):
    return _rows(lin, [s.measures for s in c.sensors])[0]


@pytest.mark.parametrize("form", ["predictor", "current"])
def test_separation_of_closed_loop_poles(plant8, quake, form):
    T = 0.01
    c = _accel_lqg(plant8, process_noise=0.5, form=form)
    rt.design(plant8, c, sample_time=T, excitations=quake)
    eig, (Ad, Bd, C) = _loop_eigenvalues(plant8, c, T)
    K = c.inner.K
    g = plant8.disturbance_names.index("ground.acc")
    L, _, _ = control.dlqe(Ad, _sampled(plant8, T)[3][:, [g]], C, [[0.25]],
                           np.eye(3) * 0.02 ** 2)
    union = np.concatenate([np.linalg.eigvals(Ad - Bd @ K), np.linalg.eigvals(Ad - L @ C),
                            np.zeros(plant8.n_u)])
    assert _match(eig, union) < 1e-8
    rep = c.design_summary()
    got = np.array([complex(*p) for p in rep["discrete_poles"]])
    assert _match(got, union[:-plant8.n_u]) < 1e-8
    cl = np.array([complex(*p) for p in rep["closed_loop_poles"]])
    assert _match(cl, np.log(union[:-plant8.n_u].astype(complex)) / T) < 1e-6


def test_separation_with_filters_and_observer(sdof):
    T = 0.02
    sensors = [{"name": "a", "measures": "floor1.acc", "noise": 0.01,
                "filter": {"kind": "bessel", "order": 2, "cutoff": "5 Hz"}},
               {"name": "s", "measures": "tmd.stroke", "noise": 0.001}]
    poles = [-6, -7, -8, -9, -10, -11]
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, sensors=sensors,
                      estimator="observer", observer_poles=poles)
    rt.design(sdof, c, sample_time=T)
    d = c.design_
    assert d.model.n_f == 2
    assert _match(np.linalg.eigvals(d.model.A - d.L @ d.model.C), np.exp(np.array(poles) * T)
                  ) < 1e-8
    eig, (Ad, Bd, _) = _loop_eigenvalues(sdof, c, T)
    Af = c.sensor_array.Af
    union = np.concatenate([np.linalg.eigvals(Ad - Bd @ c.inner.K), np.linalg.eigvals(Af),
                            np.exp(np.array(poles) * T), np.zeros(sdof.n_u)])
    assert _match(eig, union) < 1e-8


def test_lqg_tends_to_lqr_as_noise_vanishes(sdof):
    study = rt.load_study(ROOT / "studies/ex4_1_wind.toml")
    ex = study.excitations
    full = ["floor1.drift", "tmd.stroke", "floor1.vel", "tmd.stroke_velocity"]
    keys = dict(duration=20.0, dt=0.01, sample_time=0.1, nonlinear=False)
    lq = rt.simulate(sdof, rt.controller(sdof, "lqr", name="LQ", Q=[2000, 1, 1, 1], R=0.1),
                     ex, **keys)
    ref = lq.output("floor1.drift")
    errs = []
    for noise in (1e-3, 1e-6, 1e-9):
        sensors = [{"name": f"s{i}", "measures": m, "noise": noise, "seed": i}
                   for i, m in enumerate(full)]
        c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                          sensors=sensors, process_noise=1.0, state_noise=1e-3)
        r = rt.simulate(sdof, c, ex, **keys)
        errs.append(np.max(np.abs(r.output("floor1.drift") - ref)) / np.max(np.abs(ref)))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-7


def test_accelerometer_lqg_compiled_equals_vm(plant8):
    if not compiler_available():
        pytest.skip("no C compiler")
    study = rt.load_study(ROOT / "studies/ex5_4_fixed8_lqr.toml")
    keys = dict(duration=2.0, dt=0.002, sample_time=0.002, nonlinear=False)
    runs = {}
    for eng in ("vm", "compiled"):
        c = _accel_lqg(plant8, process_noise=1.0)
        runs[eng] = rt.simulate(plant8, c, study.excitations, engine=eng, **keys)
        assert runs[eng].info["engine"] == eng
    for name in ("floor8.drift", "tmd.stroke", "tmd.force"):
        a, b = runs["vm"].output(name), runs["compiled"].output(name)
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))


def test_wrapper_on_state_feedback_kinds(sdof):
    sensors = [{"name": "d", "measures": "floor1.drift", "noise": 1e-3},
               {"name": "s", "measures": "tmd.stroke", "noise": 1e-3}]
    K = [[-128.0780, 1.8746, 37.5252, 5.8866]]
    for kind, keys in (("state-feedback", {"gain": K}),
                       ("lqr", {"Q": [2000, 1, 1, 1], "R": 0.1}),
                       ("sliding", {"poles": [-1, -2, -3]})):
        c = rt.controller(sdof, kind, name="X", sensors=sensors, estimator="kalman",
                          process_noise=1.0, **keys)
        assert isinstance(c, OutputFeedback) and c.kind == kind
        r = rt.simulate(sdof, c, "elcentro", duration=5.0, dt=0.01, sample_time=0.02,
                        nonlinear=False)
        assert np.all(np.isfinite(r.output("floor1.drift")))


def test_observability_measure_finds_an_unseen_mode():
    A = np.diag([0.9, 0.5])
    lam, meas = observability(A, np.array([[1.0, 0.0]]))
    assert meas[np.argmin(np.abs(lam - 0.5))] == 0.0
    assert meas[np.argmin(np.abs(lam - 0.9))] == 1.0


def test_bad_estimator_inputs(sdof):
    sens = [{"name": "g", "measures": "ground.acc", "noise": 0.1}]
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, sensors=sens,
                      process_noise=1.0)
    with pytest.raises(InputError, match="do not see .*not observable"):
        rt.design(sdof, c, sample_time=0.1)
    quiet = [{"name": "d", "measures": "floor1.drift"}]
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, sensors=quiet,
                      process_noise=1.0)
    with pytest.raises(InputError, match="no noise: a Kalman filter needs noise > 0"):
        rt.design(sdof, c, sample_time=0.1)
    fast = [{"name": "a", "measures": "floor1.acc", "noise": 0.1,
             "filter": {"order": 2, "cutoff": "6 Hz"}}]
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, sensors=fast,
                      process_noise=1.0)
    with pytest.raises(InputError, match="not below the Nyquist frequency 5 Hz"):
        rt.design(sdof, c, sample_time=0.1)
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, sensors=quiet[:0]
                      + [{"name": "d", "measures": "floor1.drift", "noise": 0.01}])
    with pytest.raises(InputError, match="process_noise: a Kalman filter needs a process "
                       "model"):
        rt.design(sdof, c, sample_time=0.1)
    with pytest.raises(InputError, match="cannot run on an estimate"):
        rt.controller(sdof, "proportional", name="P", output="floor1.disp", gain=15,
                      sensors=fast, estimator="kalman", process_noise=1.0)
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, sensors=quiet,
                      estimator="observer", observer_poles=[-1, -2])
    with pytest.raises(InputError, match="expected 4 observer poles"):
        rt.design(sdof, c, sample_time=0.1)


def test_nearly_unobservable_mode_warns_with_its_frequency():
    T = 0.01
    s = -0.5 + 2j * np.pi * 1.5  # a 1.5 Hz mode, lightly damped
    A = np.array([[np.exp(s * T).real, -np.exp(s * T).imag],
                  [np.exp(s * T).imag, np.exp(s * T).real]])
    A = sla.block_diag(A, [[0.9]])
    C = np.array([[1e-8, 0.0, 1.0]])
    model = SampledModel(A, np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)), C,
                         np.zeros((1, 1)), np.zeros((1, 1)), 3, 0, T, ["a", "b", "c"])
    out = check_pair(model, ["acc"], strict=True, key="controller.X.sensors")
    assert len(out) == 1 and "barely see the mode at 1.5" in out[0]
    model.C = np.array([[0.0, 0.0, 1.0]])
    with pytest.raises(InputError, match="do not see the mode at 1.5"):
        check_pair(model, ["acc"], strict=True, key="controller.X.sensors")


def test_design_cli_reports_the_separated_poles(tmp_path):
    import json
    import subprocess
    import sys
    args = [sys.executable, "-m", "reatool", "design", str(ROOT / "models/sdof_tmd.toml"),
            "--controller", "lqg", "--Q", "2000,1,1,1", "--R", "0.1", "--sensors",
            "floor1.drift,tmd.stroke", "--noise", "0.05,0.01", "--process-noise", "1",
            "--sample-time", "0.05", "--json"]
    res = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)
    cl = np.array([complex(*p) for p in rep["closed_loop_poles"]])
    parts = np.array([complex(*p) for p in rep["controller_poles"] + rep["estimator_poles"]])
    assert _match(cl, parts) < 1e-12
    assert np.array(rep["estimator_gain"]).shape == (4, 2)
    assert set(rep["noise_model"]["sensors"]) == {"floor1.drift", "tmd.stroke"}
    # the estimator's poles from python-control's dlqe on the sampled model
    sdof = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"))
    lin, Ad, _, Gd = _sampled(sdof, 0.05)
    C, _, F = _rows(lin, ["floor1.drift", "tmd.stroke"])
    assert np.array_equal(F, np.zeros_like(F))  # no load enters these readings
    kip, inch = 4448.2216152605, 0.0254
    QN = np.eye(sdof.n_w) * kip ** 2
    QN[sdof.disturbance_names.index("ground.acc")] *= (inch / kip) ** 2
    RN = np.diag([(0.05 * inch) ** 2, (0.01 * inch) ** 2])
    L, _, E = control.dlqe(Ad, Gd, C, QN, RN)
    got = np.array([complex(*p) for p in rep["estimator_discrete_poles"]])
    assert _match(got, E) < 1e-9
    res = subprocess.run(args[:-1] + ["--sensors", "floor1.ac,tmd.stroke"], capture_output=True,
                         text=True, cwd=tmp_path)
    assert res.returncode == 2 and "did you mean floor1.acc?" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_kalman_with_the_shaping_filter_of_a_random_ground_motion(plant8):
    from scipy.integrate import quad_vec

    from reatool.excitation.stochastic import kanai_tajimi_filter, stochastic_ground

    T = 0.01
    kt = kanai_tajimi_filter(15.6, 0.6, 0.01)
    rec = stochastic_ground(kt, 4.0, 0.01, seed=3)
    floors = ["floor2.acc", "floor5.acc", "floor8.acc"]
    c = _accel_lqg(plant8)  # no process_noise: the filter is the process model
    rt.design(plant8, c, sample_time=T, excitations=[rec])
    # the augmented model written out here: x' = A x + H g a_g, a_g = Cf z, z' = Af z + Bf n
    lin = rt.mechanical(rt.linearize(plant8))
    n = lin.A.shape[0]
    g = np.zeros(plant8.n_w)
    g[plant8.disturbance_names.index("ground.acc")] = 1.0
    Ac = np.block([[lin.A, lin.H @ np.outer(g, kt.C)], [np.zeros((2, n)), kt.A]])
    Bn = np.vstack([np.zeros((n, 1)), kt.B])
    Ad = sla.expm(Ac * T)
    Wn = 2 * np.pi * kt.intensity
    Qd = quad_vec(lambda s: sla.expm(Ac * s) @ Bn @ Bn.T @ sla.expm(Ac.T * s) * Wn, 0, T,
                  epsabs=1e-16, epsrel=1e-12)[0]
    C, _, F = _rows(lin, floors)
    Ca = np.hstack([C, F @ np.outer(g, kt.C)])
    RN = np.eye(3) * 0.02 ** 2
    L, _, _ = control.dlqe(Ad, np.eye(n + 2), Ca, Qd, RN)
    d = c.design_
    assert d.model.n_p == 2 and d.model.A.shape == (n + 2, n + 2)
    assert np.max(np.abs(d.L - L)) <= 1e-8 * np.max(np.abs(L))
    rep = c.design_summary()
    assert rep["noise_model"]["shaping_filters"][0]["S0"] == kt.intensity
    assert rep["noise_model"]["process"]["entries"] == []
    # the loop separates; the filter's own poles are not the loop's
    eig, (Ad8, Bd8, C8) = _loop_eigenvalues(plant8, c, T)
    union = np.concatenate([np.linalg.eigvals(Ad8 - Bd8 @ c.inner.K), d.poles,
                            np.zeros(plant8.n_u)])
    assert _match(eig, union) < 1e-8
    r = rt.simulate(plant8, c, [rec], duration=4.0, dt=T, sample_time=T, nonlinear=False)
    assert np.all(np.isfinite(r.output("floor8.drift")))


def _filtered_lqg(sdof, form: str, T: float):
    """The SDOF LQG of the margin tests, designed: an accelerometer and the stroke behind a
    10 Hz filter, in the estimator's ``form``."""
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, form=form,
                      sensors=[{"name": "a", "measures": "floor1.acc", "noise": 0.05},
                               {"name": "s", "measures": "tmd.stroke", "noise": 0.01,
                                "filter": {"order": 2, "cutoff": "10 Hz"}}],
                      process_noise=1.0)
    rt.design(sdof, c, sample_time=T)
    return c


@pytest.mark.parametrize("form", ["current", "predictor"])
def test_margins_at_the_actuator_input(sdof, form):
    import warnings

    T = 0.02
    c = _filtered_lqg(sdof, form, T)
    A, B, C, D = c.loop_at_input()
    # the loop closed again has the separated poles (and the held-input registers at 0)
    Acl = A - B @ C
    d = c.design_
    union = np.concatenate([c.controller_poles(), d.poles, np.zeros(2 * sdof.n_u)])
    assert _match(np.linalg.eigvals(Acl), union) < 1e-8
    rep = c.design_summary()
    mg, sf = rep["margins"], rep["state_feedback_margins"]
    L = control.ss(A, B, C, D, T)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, sm, *_ = control.stability_margins(L)
        w = np.logspace(-3, np.log10(np.pi / T), 4000)
        dm, dgm, dpm = control.disk_margins(L, w)
    loop = mg["loops"][0]
    assert np.isclose(loop["gain_margin"][1], gm, rtol=1e-3)
    assert np.isclose(loop["phase_margin_deg"], abs(pm), rtol=1e-3)
    assert np.isclose(mg["sensitivity_peak"], 1 / sm, rtol=1e-3)
    assert np.isclose(loop["disk_margin"], dm, rtol=1e-4)
    assert np.isclose(20 * np.log10(loop["disk_gain_margin"][1]), dgm, rtol=1e-4)
    assert np.isclose(loop["disk_phase_margin_deg"], dpm, rtol=1e-4)
    # the same gain on the true state: python-control on K (zI - A)^-1 B
    Ad, Bd = d.model.A[:4, :4], d.model.B[:4]
    Lsf = control.ss(Ad, Bd, c.inner.K, 0, T)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dm_sf = control.disk_margins(Lsf, w)[0]
    assert np.isclose(sf["disk_margin"], dm_sf, rtol=1e-4)
    # the known loss of margins of LQG against the full-state LQR
    assert mg["disk_margin"] < 0.5 * sf["disk_margin"]
    assert mg["sensitivity_peak"] > sf["sensitivity_peak"]


@pytest.mark.parametrize("form", ["current", "predictor"])
def test_margins_are_found_on_the_response_not_the_grid(sdof, form):
    """The crossings and peaks that the grid brackets are solved on the response: the
    loop scaled by the gain margin has a pole on the unit circle (numpy's eigenvalues at
    1e-8 either side), the loop's magnitude is 1 at the phase margin's frequency and its
    phase gives the margin (python-control's evalfr), and the sensitivity peak and the
    disk margin are those of python-control on a grid 10,000 times denser around them."""
    import warnings

    T = 0.02
    c = _filtered_lqg(sdof, form, T)
    A, B, C, D = c.loop_at_input()
    mg = c.design_summary()["margins"]
    loop = mg["loops"][0]
    L = control.ss(A, B, C, D, T)
    g = loop["gain_margin"][1]

    def radius(k):
        return np.max(np.abs(np.linalg.eigvals(A - B @ np.linalg.solve(
            np.eye(1) + k * D, k * C))))

    assert radius(g * (1 - 1e-8)) < 1 < radius(g * (1 + 1e-8))
    lc = control.evalfr(L, np.exp(1j * loop["gain_crossover_rad_s"] * T))
    assert abs(abs(lc) - 1) < 1e-10
    assert abs(180 - abs(np.degrees(np.angle(lc))) - loop["phase_margin_deg"]) < 1e-8
    w = np.logspace(-3, np.log10(np.pi / T), 4000)
    fine = np.linspace(0.999, 1.001, 20001) * mg["sensitivity_peak_rad_s"]
    peak = np.max([abs(1 / (1 + control.evalfr(L, np.exp(1j * x * T)))) for x in fine])
    assert peak * (1 - 1e-12) <= mg["sensitivity_peak"] <= peak * (1 + 1e-9)
    S = np.array([1 / (1 + control.evalfr(L, np.exp(1j * x * T))) for x in w])
    w0 = w[np.argmax(np.abs(S - 0.5))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dm_grid = control.disk_margins(L, w)[0]
        dm_fine = control.disk_margins(L, np.linspace(0.998, 1.002, 40001) * w0)[0]
    assert dm_fine * (1 - 1e-9) <= loop["disk_margin"] <= dm_fine * (1 + 1e-12)
    assert loop["disk_margin"] <= dm_grid  # the grid's is optimistic, if at all


def test_h2_regulator_weights_outputs_with_their_direct_terms(plant8, quake):
    W = {**{f"floor{i}.drift": 1e6 for i in range(1, 9)}, "floor8.acc": 1.0}
    sens = [{"name": f"a{i}", "measures": f"floor{i}.acc", "noise": 0.02, "seed": i}
            for i in (2, 5, 8)]
    c = rt.controller(plant8, "h2", name="H2", output_weights=W, R=1e-4, sensors=sens,
                      process_noise={"ground.acc": "0.5 m/s^2"})
    rt.design(plant8, c, sample_time=0.005, excitations=quake)
    assert c.kind == "h2"
    lin = rt.mechanical(rt.linearize(plant8))
    names = [f"floor{i}.drift" for i in range(1, 9)] + ["floor8.acc"]
    Cz, Dz, _ = _rows(lin, names)
    # weights per squared file unit (m, kN): drifts in m, the acceleration in m/s^2
    Wz = np.diag([1e6] * 8 + [1.0])
    Q, N = Cz.T @ Wz @ Cz, Cz.T @ Wz @ Dz
    R = np.array([[1e-4 / 1e6]]) + Dz.T @ Wz @ Dz  # R in kN^-2 -> N^-2
    assert abs(N).max() > 0  # the acceleration's direct term of the input
    P = sla.solve_continuous_are(lin.A, lin.B, Q, R, s=N)
    K = np.linalg.solve(R, lin.B.T @ P + N.T)
    assert np.max(np.abs(c.inner.K - K)) <= 1e-8 * np.max(np.abs(K))
    with pytest.raises(InputError, match="output_weights: expected a table"):
        rt.controller(plant8, "h2", name="H2", output_weights=1.0, R=1e-4, sensors=sens,
                      process_noise=1.0)


def test_mimo_margins_two_dampers_in_plan():
    plant = rt.build_plant(rt.load_model(ROOT / "models/plan8_ecc5_rea.toml"),
                           hysteresis=False)
    outs = ["floor4.acc_x", "floor4.acc_y", "floor8.acc_x", "floor8.acc_y",
            "tmd_x.stroke", "tmd_y.stroke"]
    sens = [{"name": f"s{i}", "measures": m, "noise": 0.01 if "acc" in m else 1e-3,
             "seed": i} for i, m in enumerate(outs)]
    c = rt.controller(plant, "lqg", name="LQG", Q={"default": 1.0}, R=1e-3, sensors=sens,
                      process_noise={"default": 1.0})
    rt.design(plant, c, sample_time=0.01)
    mg = c.design_summary()["margins"]
    assert mg["stable"] and [lp["input"] for lp in mg["loops"]] == plant.input_names
    assert mg["disk_margin"] <= min(lp["disk_margin"] for lp in mg["loops"]) + 1e-12
    A, B, C, D = c.loop_at_input()

    def radius(gains):
        G = np.diag(gains)
        return np.max(np.abs(np.linalg.eigvals(A - B @ G @ C)))

    checked = 0
    for i, lp in enumerate(mg["loops"]):
        low, high = lp["gain_margin"]
        for g in (high, low):
            if 0 < g < np.inf:  # loop i alone scaled to its margin: stability ends there
                inside = np.ones(2)
                inside[i] = g * (1 - 1e-7) if g > 1 else g * (1 + 1e-7)
                outside = np.ones(2)
                outside[i] = g * (1 + 1e-7) if g > 1 else g * (1 - 1e-7)
                assert radius(inside) < 1 < radius(outside)
                checked += 1
    assert checked >= 2


def test_margins_figure(sdof, tmp_path):
    import warnings

    from reatool.report.margins_plots import plot_margins

    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=[{"name": "a", "measures": "floor1.acc", "noise": 0.05},
                               {"name": "s", "measures": "tmd.stroke", "noise": 0.01}],
                      process_noise=1.0)
    rt.design(sdof, c, sample_time=0.02)
    fig = plot_margins(c, title="SDOF LQG", path=tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 0
    axn, axs = fig.axes
    peak = max(np.max(line.get_ydata()) for line in axs.lines[:1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sm = control.stability_margins(control.ss(*c.loop_at_input(), 0.02))[2]
    assert np.isclose(peak, 1 / sm, rtol=1e-3)
    with pytest.raises(InputError, match="margins need a linear gain law"):
        s = rt.controller(sdof, "sliding", name="SM", poles=[-1, -2, -3], estimator="kalman",
                          sensors=[{"name": "d", "measures": "floor1.drift", "noise": 1e-3},
                                   {"name": "s", "measures": "tmd.stroke", "noise": 1e-3}],
                          process_noise=1.0)
        rt.design(sdof, s, sample_time=0.02)
        plot_margins(s)


@pytest.mark.parametrize("delay", [0.004, 0.01])
def test_actuator_delay_in_the_estimators_model(sdof, delay):
    T, dt = 0.01, 0.002
    c = rt.controller(sdof, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=[{"name": "a", "measures": "floor1.acc", "noise": 0.05},
                               {"name": "s", "measures": "tmd.stroke", "noise": 0.01}],
                      process_noise=1.0)
    rt.design(sdof, c, sample_time=T, dt=dt, delay=delay, duration=1.0)
    assert not c.warnings
    lin, Ad, Bd, Gd = _sampled(sdof, T)
    # the plant over one sample: u(k-1) for the delay, then u(k) (scipy, written out here)
    n = Ad.shape[0]
    B0 = _sampled_b(lin, T - delay)
    B1 = sla.expm(lin.A * (T - delay)) @ _sampled_b(lin, delay)
    x = ca.SX.sym("x", n)
    z = ca.SX.sym("z", c.n_state)
    u, zn = c.law(x, ca.DM.zeros(sdof.n_w), z, 0.0)
    nx = c.design_.model.A.shape[0]
    up = z[nx:nx + sdof.n_u]  # the previous command, kept in the controller state
    xn = ca.mtimes(ca.DM(Ad), x) + ca.mtimes(ca.DM(B0), u) + ca.mtimes(ca.DM(B1), up)
    s = ca.vertcat(x, z)
    J = np.array(ca.Function("J", [s], [ca.jacobian(ca.vertcat(xn, zn), s)])(
        np.r_[np.zeros(n), c.initial_state()]))
    sa = c.sensor_array
    rng = n + nx + sdof.n_u + sa.n_filter + np.arange(sa.n_noise)
    keep = np.setdiff1d(np.arange(J.shape[0]), rng)
    eig = np.linalg.eigvals(J[np.ix_(keep, keep)])
    K = c.inner.K
    aug = np.block([[Ad - B0 @ K, B1], [-K, np.zeros((1, 1))]])
    union = np.concatenate([np.linalg.eigvals(aug), c.design_.poles])
    assert _match(eig, union) < 1e-8
    rep = c.design_summary()
    got = np.array([complex(*p) for p in rep["discrete_poles"]])
    assert _match(got, union) < 1e-8
    assert rep["margins"]["stable"]


def _sampled_b(lin, t):
    n, m = lin.A.shape[0], lin.B.shape[1]
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n], Mx[:n, n:] = lin.A, lin.B
    return sla.expm(Mx * t)[:n, n:]


def test_design_cli_margins_of_a_sampled_lqr(tmp_path):
    import json
    import subprocess
    import sys
    import warnings

    args = [sys.executable, "-m", "reatool", "design", str(ROOT / "models/sdof_tmd.toml"),
            "--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0.1", "--sample-time",
            "0.1", "--json"]
    res = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)
    sdof = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"))
    _, Ad, Bd, _ = _sampled(sdof, 0.1)
    K = np.array(rep["gain"])  # SI (file units under file_units)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, pm, sm, *_ = control.stability_margins(control.ss(Ad, Bd, K, 0, 0.1))
    loop = rep["margins"]["loops"][0]
    # the gain margin where the loop's phase crosses at the Nyquist frequency (z = -1),
    # which python-control's stability_margins does not report (inf): from the
    # closed-loop eigenvalues instead
    g = loop["gain_margin"][1]
    radius = [np.max(np.abs(np.linalg.eigvals(Ad - f * g * Bd @ K))) for f in (0.999, 1.001)]
    assert radius[0] < 1 < radius[1]
    assert np.isclose(loop["phase_margin_deg"], abs(pm), rtol=1e-3)
    assert np.isclose(rep["margins"]["sensitivity_peak"], 1 / sm, rtol=1e-3)


def test_generation_mode_on_an_estimate_keeps_its_drive():
    study = rt.load_study(ROOT / "studies/ex10_2_generation_wind.toml")
    rea = study.plant
    sens = [{"name": "a", "measures": "floor1.acc", "noise": 0.01},
            {"name": "e", "measures": "tmd.angle", "noise": 1e-3}]
    keys = dict(duration=10.0, dt=0.01, sample_time=0.01, nonlinear=False)
    ref = rt.simulate(rea, rt.controller(rea, "generation", name="GEN", command="5.65 kN*m"),
                      study.excitations, **keys)
    c = rt.controller(rea, "generation", name="GEN", command="5.65 kN*m", sensors=sens,
                      estimator="kalman", process_noise=1.0)
    assert callable(c.actuation)
    r = rt.simulate(rea, c, study.excitations, **keys)
    # a constant magnitude whose sign the drive gives from the stroke velocity of the
    # moment: the estimate hardly matters (without the drive the run differs by 17 %)
    a, b = ref.output("floor1.disp"), r.output("floor1.disp")
    assert np.max(np.abs(a - b)) <= 1e-6 * np.max(np.abs(a))
    assert np.max(r.output("tmd.power")) <= 0.0


def test_mpc_and_neural_laws_on_an_estimate(sdof):
    ex = rt.load_study(ROOT / "studies/ex4_1_wind.toml").excitations
    sens = [{"name": "d", "measures": "floor1.drift", "noise": 1e-3},
            {"name": "s", "measures": "tmd.stroke", "noise": 1e-3},
            {"name": "a", "measures": "floor1.acc", "noise": 0.05,
             "filter": {"order": 2, "cutoff": "2 Hz"},
             "quantization": {"bits": 12, "range": 100}}]
    keys = dict(duration=5.0, dt=0.01, sample_time=0.1, nonlinear=False)
    mpc = dict(horizon=5, Q=[2000, 1, 1, 1], R=0.1)
    full = rt.simulate(sdof, rt.controller(sdof, "mpc", name="M", **mpc), ex, **keys)
    c = rt.controller(sdof, "mpc", name="M", sensors=sens, estimator="kalman",
                      process_noise=1.0, **mpc)
    assert not c.symbolic and not c.continuous_law
    r = rt.simulate(sdof, c, ex, **keys)
    a, b = full.output("floor1.disp"), r.output("floor1.disp")
    assert 0 < np.max(np.abs(a - b)) < 0.05 * np.max(np.abs(a))
    c = rt.controller(sdof, "neural", name="N", inputs=["floor1.disp"], input_scale=1.0,
                      output_gain=10.0, sensors=sens[:2], estimator="kalman",
                      process_noise=1.0)
    r = rt.simulate(sdof, c, ex, **keys)
    assert np.all(np.isfinite(r.output("floor1.disp")))


def test_continuous_kalman_gain_equals_python_control_lqe(plant8):
    T = 0.01
    c = _accel_lqg(plant8, process_noise="0.5 m/s^2", estimator_time="continuous")
    rt.design(plant8, c, sample_time=T)
    lin = rt.mechanical(rt.linearize(plant8))
    C, _, F = _rows(lin, ["floor2.acc", "floor5.acc", "floor8.acc"])
    # the white load on every disturbance entry: intensity = RMS per sample² × T
    sig = np.zeros(plant8.n_w)
    sig[plant8.disturbance_names.index("ground.acc")] = 0.5
    QN = np.diag(sig ** 2) * T
    RN = np.eye(3) * 0.02 ** 2 * T
    assert np.array_equal(F @ QN, np.zeros_like(F))  # no correlation (absolute accelerations)
    L, _, E = control.lqe(lin.A, lin.H, C, QN, RN)
    rep = c.design_summary()
    got = np.array(rep["estimator_gain"])
    assert np.max(np.abs(got - L)) <= 1e-8 * np.max(np.abs(L))
    assert _match([complex(*p) for p in rep["estimator_poles"]], E) <= 1e-8 * np.max(np.abs(E))
    # the run keeps the sampled filter
    assert np.array_equal(np.array(rep["estimator_sampled_gain"]), c.design_.M)
    assert rep["estimator"]["time"] == "continuous"


def test_continuous_kalman_refuses_bad_keys(sdof):
    s = [{"name": "d", "measures": "floor1.drift", "noise": 0.05}]
    for keys, msg in (({"estimator_time": "analog"}, "estimator_time"),
                      ({"estimator_time": "continuous", "discrete": True}, "discrete"),
                      ({"estimator_time": "continuous", "estimator": "observer",
                        "observer_poles": [-10, -11, -12, -13]}, "Kalman")):
        with pytest.raises(InputError, match=msg) as err:
            rt.controller(sdof, "lqg", name="L", Q=[2000, 1, 1, 1], R=0.1, sensors=s,
                          process_noise=1.0, **keys)
        assert len(str(err.value).splitlines()) == 1


def test_design_cli_reports_the_continuous_kalman_filter(plant8, tmp_path):
    import json
    import subprocess
    import sys
    T = 0.01
    args = [sys.executable, "-m", "reatool", "design", str(ROOT / "models/fixed8_tmd.toml"),
            "--controller", "lqg", "--Q", "1", "--R", "1e-4", "--sensors",
            "floor2.acc,floor5.acc,floor8.acc", "--noise", "0.02", "--process-noise",
            "ground.acc=0.5,default=0", "--sample-time", str(T), "--estimator-time",
            "continuous", "--json"]
    res = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)
    lin = rt.mechanical(rt.linearize(plant8))
    C, _, _ = _rows(lin, ["floor2.acc", "floor5.acc", "floor8.acc"])
    g = plant8.disturbance_names.index("ground.acc")
    L, _, E = control.lqe(lin.A, lin.H[:, [g]], C, [[0.5 ** 2 * T]], np.eye(3) * 0.02 ** 2 * T)
    assert np.max(np.abs(np.array(rep["estimator_gain"]) - L)) <= 1e-8 * np.max(np.abs(L))
    assert _match([complex(*p) for p in rep["estimator_poles"]], E) <= 1e-8 * np.max(np.abs(E))
    # the run's filter is the sampled one: python-control's dlqe on the held model
    _, Ad, _, Gd = _sampled(plant8, T)
    _, _, Ez = control.dlqe(Ad, Gd[:, [g]], C, [[0.5 ** 2]], np.eye(3) * 0.02 ** 2)
    assert _match([complex(*p) for p in rep["estimator_discrete_poles"]], Ez) < 1e-9
    res = subprocess.run(args[:-1] + ["--controller", "lqr"], capture_output=True, text=True,
                         cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_continuous_kalman_refuses_sensor_filters(sdof):
    s = [{"name": "a", "measures": "floor1.acc", "noise": 0.05,
          "filter": {"kind": "butterworth", "order": 2, "cutoff": "20 Hz"}}]
    c = rt.lqg(sdof, [2000, 1, 1, 1], 0.1, s, process_noise=1.0, estimator_time="continuous")
    with pytest.raises(InputError, match="estimator_time: .*without sensor filters") as err:
        rt.design(sdof, c, sample_time=0.01)
    assert len(str(err.value).splitlines()) == 1


def test_continuous_kalman_with_the_shaping_filter(plant8):
    from reatool.excitation.stochastic import kanai_tajimi_filter, stochastic_ground

    T = 0.01
    kt = kanai_tajimi_filter(15.6, 0.6, 0.01)
    rec = stochastic_ground(kt, 4.0, 0.01, seed=3)
    c = _accel_lqg(plant8, estimator_time="continuous")
    rt.design(plant8, c, sample_time=T, excitations=[rec])
    lin = rt.mechanical(rt.linearize(plant8))
    n = lin.A.shape[0]
    g = np.zeros(plant8.n_w)
    g[plant8.disturbance_names.index("ground.acc")] = 1.0
    Ac = np.block([[lin.A, lin.H @ np.outer(g, kt.C)], [np.zeros((2, n)), kt.A]])
    Bn = np.vstack([np.zeros((n, 1)), kt.B])
    C, _, F = _rows(lin, ["floor2.acc", "floor5.acc", "floor8.acc"])
    Ca = np.hstack([C, F @ np.outer(g, kt.C)])
    L, _, E = control.lqe(Ac, Bn, Ca, [[2 * np.pi * kt.intensity]], np.eye(3) * 0.02 ** 2 * T)
    rep = c.design_summary()
    got = np.array(rep["estimator_gain"])
    assert got.shape == L.shape and np.max(np.abs(got - L)) <= 1e-8 * np.max(np.abs(L))
    assert _match([complex(*p) for p in rep["estimator_poles"]], E) <= 1e-8 * np.max(np.abs(E))
