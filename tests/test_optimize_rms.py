"""Stationary RMS objectives and constraints: ``rms(<output>)`` in ``[optimize]``.

Independent references, all computed here:

- the continuous Lyapunov equation (``scipy.linalg.solve_continuous_lyapunov``) of the
  SDOF + TMD written out by hand, driven by white noise (the shipped study) or through
  the Kanai–Tajimi filter written out by hand (a passive loop held over its samples is
  the continuous one at the sample instants);
- for a sampled state feedback (sample time five steps), the discrete Lyapunov equation
  (``scipy.linalg.solve_discrete_lyapunov``) of ``Φ(Ts) + Γ(Ts) K`` with the noise's
  covariance integrated by quadrature (``scipy.integrate.quad_vec``, not Van Loan's
  exponential), the output variance averaged over the steps of a sample;
- central finite differences of the values for the gradients;
- Warburton's closed form (Warburton 1982, Earthquake Engng Struct. Dyn. 10:381–401,
  undamped primary, white-noise ground acceleration, the primary's displacement relative
  to the ground): frequency ratio ``sqrt(1 − μ/2)/(1 + μ)``, damping ratio
  ``sqrt(μ (1 − μ/4) / (4 (1 + μ)(1 − μ/2)))``, checked here against the minimum of the
  hand-written white-noise variance (scipy's Nelder–Mead).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg as sla
import scipy.optimize

import reatool as rt
from reatool.analysis.covariance import stationary_response, stein
from reatool.analysis.covariance_grad import StationaryGradient
from reatool.cli import main
from reatool.optimization import DesignEvaluator, optimize, problem_from_study
from reatool.report.optimize_plots import optimize_table
from reatool.study import load_study

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "optimize_warburton_rms.toml"
MODEL = ROOT / "models" / "sdof_warburton.toml"
M1, K1, M2 = 10000.0, 394784.176, 200.0        # the model file's numbers (SI)
MU = M2 / M1
S0 = 0.01                                       # the study's white noise
WG, ZG = 1000.0, 0.7                            # a Kanai–Tajimi filter of its variants
WHITE = 'kind = "white-noise"\nS0 = "0.01 m^2/s^3"\nrecord_dt = 0.001\nseed = 1'
SOIL = ('kind = "kanai-tajimi"\nfrequency = "1000 rad/s"\ndamping = 0.7\n'
        'S0 = "0.01 m^2/s^3"\nrecord_dt = 0.001\nseed = 1')


def _variance(k2: float, c2: float, *, filtered: bool = False, wg: float = WG,
              stroke: bool = False) -> float:
    """The primary's drift variance (or the damper's stroke's): 2-DOF by hand
    (displacements relative to the ground), ground acceleration white (intensity S0) or
    Kanai–Tajimi filtered."""
    # x = (x1, x2, v1, v2); m1 x1'' = -K1 x1 + k2 (x2 - x1) + c2 (v2 - v1) - m1 a
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-(K1 + k2) / M1, k2 / M1, -c2 / M1, c2 / M1]
    A[3] = [k2 / M2, -k2 / M2, c2 / M2, -c2 / M2]
    h = np.array([0.0, 0.0, -1.0, -1.0])      # x'' = ... - a_g
    if filtered:
        # y'' + 2 zg wg y' + wg^2 y = -n,  a_g = -(2 zg wg y' + wg^2 y)
        Af = np.array([[0.0, 1.0], [-wg ** 2, -2 * ZG * wg]])
        Cf = np.array([-wg ** 2, -2 * ZG * wg])
        Aa = np.block([[A, np.outer(h, Cf)], [np.zeros((2, 4)), Af]])
        G = np.array([0, 0, 0, 0, 0, -1.0])
    else:
        Aa, G = A, h
    P = sla.solve_continuous_lyapunov(Aa, -2 * math.pi * S0 * np.outer(G, G))
    if stroke:
        return float(P[1, 1] - 2 * P[0, 1] + P[0, 0])
    return float(P[0, 0])


def _ratios(k2: float, c2: float) -> tuple[float, float]:
    wd = math.sqrt(k2 / M2)
    return wd / math.sqrt(K1 / M1), c2 / (2 * M2 * wd)


def _warburton(mu: float) -> tuple[float, float]:
    return (math.sqrt(1 - mu / 2) / (1 + mu),
            math.sqrt(mu * (1 - mu / 4) / (4 * (1 + mu) * (1 - mu / 2))))


def _minimum(filtered: bool) -> np.ndarray:
    res = scipy.optimize.minimize(
        lambda z: math.log(_variance(math.exp(z[0]), math.exp(z[1]), filtered=filtered)),
        [math.log(7000.0), math.log(300.0)], method="Nelder-Mead",
        options={"xatol": 1e-11, "fatol": 1e-15, "maxiter": 4000})
    return np.exp(res.x)


def test_warburton_closed_form_is_the_white_noise_minimum():
    """The formulas quoted (and used below) are the minimum of the white-noise variance."""
    f, z = _ratios(*_minimum(filtered=False))
    f_w, z_w = _warburton(MU)
    assert f == pytest.approx(f_w, rel=1e-7)
    assert z == pytest.approx(z_w, rel=1e-6)


def test_value_equals_the_continuous_lyapunov_solution():
    st = load_study(STUDY)
    ev = DesignEvaluator(st, problem_from_study(st))
    for k2, c2 in [(7000.0, 300.0), (7513.2, 172.08), (11000.0, 60.0)]:
        pv = ev.evaluate(np.array([k2, c2]), gradient=False)
        assert pv.exact[0, 0] == pytest.approx(math.sqrt(_variance(k2, c2)), rel=1e-9)


def test_objective_equals_reatool_rms(capsys):
    """The study's objective at its own values is what ``reatool rms`` prints."""
    assert main(["rms", str(STUDY), "--json"]) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    st = load_study(STUDY)
    ev = DesignEvaluator(st, problem_from_study(st))
    pv = ev.evaluate(ev.start, gradient=False)
    assert pv.exact[0, 0] == pytest.approx(runs[0]["rms"]["floor1.drift"], rel=1e-10)


def test_gradient_equals_central_differences():
    st = load_study(STUDY)
    ev = DesignEvaluator(st, problem_from_study(st))
    x = np.array([6500.0, 400.0])
    pv = ev.evaluate(x)
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (ev.evaluate(xp, False).exact[0, 0] - ev.evaluate(xm, False).exact[0, 0]) / (2 * h)
        assert pv.gradient[0, 0, k] == pytest.approx(fd, rel=1e-6)
    # and against the hand-written variance's central difference
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (math.sqrt(_variance(*xp)) - math.sqrt(_variance(*xm))) / (2 * h)
        assert pv.gradient[0, 0, k] == pytest.approx(fd, rel=1e-6)


def test_shipped_study_recovers_warburtons_optimum():
    t0 = time.perf_counter()
    res = optimize(STUDY)
    elapsed = time.perf_counter() - t0
    assert res.success and res.status == "Solve_Succeeded"
    f, z = _ratios(*res.optimum)
    # white noise: Warburton's closed form (measured 2.0e-9 and 1.3e-7, IPOPT's tolerance)
    f_w, z_w = _warburton(MU)
    assert f == pytest.approx(f_w, rel=1e-6)
    assert z == pytest.approx(z_w, rel=1e-6)
    assert not any(r["better"] for r in res.check)
    assert res.objective() == pytest.approx(math.sqrt(_variance(*res.optimum)), rel=1e-9)
    assert elapsed < 30.0                   # measured about 0.6 s (no run is simulated)


def _sampled_study(tmp_path: Path, body: list[str], controller: list[str] | None = None,
                   excitation: list[str] | None = None, top: tuple[str, ...] = ()) -> Path:
    ctrl = controller or ["[[controller]]", 'name = "SF"', 'kind = "state-feedback"',
                          "gain = [-20000.0, 0.0, -3000.0, 0.0]"]
    exc = excitation or ["[[excitation]]", 'kind = "kanai-tajimi"', 'frequency = "15 rad/s"',
                         "damping = 0.4", 'S0 = "0.01 m^2/s^3"', "record_dt = 0.01",
                         "seed = 1"]
    p = tmp_path / f"s{len(list(tmp_path.iterdir()))}.toml"
    p.write_text("\n".join([f'model = "{MODEL}"', "nonlinear = false", "duration = 5.0",
                            "dt = 0.01", "sample_time = 0.05", *top] + exc + ctrl + body)
                 + "\n")
    return p


def _gain_body(quantity: str = "rms(floor1.drift)") -> list[str]:
    return ["[optimize]", f'objective = "{quantity}"',
            "[[optimize.variable]]", 'path = "damper.tmd.stiffness"', "lower = 3000.0",
            "upper = 12000.0",
            "[[optimize.variable]]", 'path = "damper.tmd.damping"', "lower = 50.0",
            "upper = 2000.0",
            "[[optimize.constraint]]", 'quantity = "rms(tmd.force)"', "upper = 1e6"]


def _discrete_reference(st, K: np.ndarray, out: str) -> float:
    """The sampled loop's output variance averaged over a sample, by scipy alone."""
    return float(np.mean(_discrete_covariances(st, K, [out])[:, 0, 0]))


def _discrete_covariances(st, K: np.ndarray, outs: list[str]) -> np.ndarray:
    """The covariances of outputs at each step of a sample (n_sub × k × k), scipy alone."""
    plant = st.plant
    lin = rt.linearize(plant)
    A, B, H = lin.A, lin.B, lin.H
    g = plant.ground_loading()
    Af = np.array([[0.0, 1.0], [-15.0 ** 2, -2 * 0.4 * 15.0]])
    Cf = np.array([-15.0 ** 2, -2 * 0.4 * 15.0])
    n = A.shape[0]
    Aa = np.block([[A, np.outer(H @ g, Cf)], [np.zeros((2, n)), Af]])
    Ba = np.vstack([B, np.zeros((2, B.shape[1]))])
    Ka = np.hstack([-K, np.zeros((K.shape[0], 2))])
    G = np.zeros(n + 2)
    G[-1] = -1.0
    GW = 2 * math.pi * 0.01 * np.outer(G, G)

    def steps(tau):
        Phi = sla.expm(Aa * tau)
        Gam = scipy.integrate.quad_vec(lambda s: sla.expm(Aa * s) @ Ba, 0.0, tau,
                                       epsabs=1e-14, epsrel=1e-12)[0]
        Q = scipy.integrate.quad_vec(lambda s: sla.expm(Aa * s) @ GW @ sla.expm(Aa * s).T,
                                     0.0, tau, epsabs=1e-16, epsrel=1e-12)[0]
        return Phi, Gam, Q

    dt, n_sub = st.options.dt, st.options.n_sub
    Phi, Gam, Q = steps(dt * n_sub)
    P = sla.solve_discrete_lyapunov(Phi + Gam @ Ka, Q)
    rows = [lin.output_index(o) for o in outs]
    c = np.hstack([lin.C[rows], np.zeros((len(rows), 2))])
    d = lin.D[rows]
    cov = []
    for j in range(n_sub):
        Pj, Gj, Qj = steps(j * dt) if j else (np.eye(n + 2), np.zeros_like(Ba),
                                               np.zeros((n + 2, n + 2)))
        L = c @ (Pj + Gj @ Ka) + d @ Ka
        cov.append(L @ P @ L.T + c @ Qj @ c.T)
    return np.array(cov)


def test_sampled_state_feedback_against_the_discrete_lyapunov_equation(tmp_path):
    st = load_study(_sampled_study(tmp_path, _gain_body()))
    ev = DesignEvaluator(st, problem_from_study(st))
    assert ev.quantities == ["rms(floor1.drift)", "rms(tmd.force)"]
    pv = ev.evaluate(ev.start, gradient=False)
    K = np.array([[-20000.0, 0.0, -3000.0, 0.0]])
    for i, out in enumerate(("floor1.drift", "tmd.force")):
        assert pv.exact[i, 0] == pytest.approx(math.sqrt(_discrete_reference(st, K, out)),
                                               rel=1e-8)


def test_sampled_loop_gradients_equal_central_differences(tmp_path):
    st = load_study(_sampled_study(tmp_path, _gain_body()))
    ev = DesignEvaluator(st, problem_from_study(st))
    x = np.array([6800.0, 250.0])
    pv = ev.evaluate(x)
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (ev.evaluate(xp, False).exact - ev.evaluate(xm, False).exact) / (2 * h)
        np.testing.assert_allclose(pv.gradient[:, 0, k], fd[:, 0], rtol=1e-6)


def test_lqr_redesigned_at_every_point_and_a_delay(tmp_path):
    """A continuous LQR whose gain follows the model (the Riccati derivative), its weight
    a variable, an actuator delay of two steps: gradients against central differences."""
    ctrl = ["[[controller]]", 'name = "LQ"', 'kind = "lqr"', "Q = [1e7, 1, 1, 1]",
            "R = 1e-3"]
    body = ["[optimize]", 'objective = "rms(floor1.acc)"',
            "[[optimize.variable]]", 'path = "damper.tmd.damping"', "lower = 50.0",
            "upper = 2000.0", "log = true",
            "[[optimize.variable]]", 'path = "controller.LQ.R"', "lower = 1e-5",
            "upper = 1.0", "log = true"]
    st = load_study(_sampled_study(tmp_path, body, ctrl, top=("delay = 0.02",)))
    assert st.options.delay_steps == 2
    ev = DesignEvaluator(st, problem_from_study(st))
    x = np.array([400.0, 2e-3])
    pv = ev.evaluate(x)
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (ev.evaluate(xp, False).exact - ev.evaluate(xm, False).exact) / (2 * h)
        np.testing.assert_allclose(pv.gradient[:, 0, k], fd[:, 0], rtol=1e-6)


def test_eight_stories_equal_reatool_rms_and_central_differences():
    """The 8-story study of ``reatool rms`` (passive and LQ): the differentiable model
    gives the covariance analysis' numbers, and its gradient in a story stiffness and
    the damper's damping equals central differences."""
    st = load_study(ROOT / "studies" / "rms_kanai_tajimi.toml")
    outs = ["floor8.acc", "floor1.drift", "tmd.stroke", "tmd.power"]
    rows = [st.plant.output_index(o) for o in outs]
    paths = st.plant.parameter_paths()
    for name in ("passive", "LQ"):
        sr = stationary_response(st.plant, st.controller(name), st.options, st.excitations)
        c = rt.design(st.plant, st.controller(name), st.options, st.excitations,
                      nonlinear=False)
        loop = rt.ClosedLoop(st.plant, c, st.options, nonlinear=False)
        sg = StationaryGradient(loop, st.excitations, rows)
        p0 = st.plant.p0
        got = sg.evaluate(p0)
        np.testing.assert_allclose(got.rms, [sr.rms[o] for o in outs], rtol=1e-9)
        for path in ("story.floor3.stiffness", "damper.tmd.damping"):
            i = paths[path]
            h = 1e-4 * p0[i]
            pp, pm = p0.copy(), p0.copy()
            pp[i] += h
            pm[i] -= h
            fd = (sg.evaluate(pp, False).rms - sg.evaluate(pm, False).rms) / (2 * h)
            np.testing.assert_allclose(got.gradient[:, i], fd, rtol=1e-6)


def test_stein_against_scipy():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(6, 6))
    M *= 0.9 / max(abs(np.linalg.eigvals(M)))
    Q = rng.normal(size=(6, 6))
    Q = Q @ Q.T
    np.testing.assert_allclose(stein(M, Q), sla.solve_discrete_lyapunov(M, Q), rtol=1e-9,
                               atol=1e-12)


@pytest.mark.parametrize("change, key, words", [
    (('objective = "rms(floor1.drift)"', 'objective = "rms(floor9.drift)"'),
     "optimize.objective", "not a differentiable quantity"),
    (('objective = "rms(floor1.drift)"',
      'objective = { quantity = "rms(floor1.drift)", from = "2 s" }'),
     "optimize.objective.from", "time window"),
    ((WHITE,
      'kind = "wind"\namplitude = "1 kN"\nfrequency = "6 rad/s"'),
     "excitation[1].kind", "not a stochastic excitation"),
    (('name = "passive"\nkind = "passive"',
      'name = "passive"\nkind = "state-feedback"\ngain = [-2e4, 0, -3e3, 0]\n'
      'force_limit = 10.0'),
     "optimize.objective", "not a linear law"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, change, key, words):
    text = STUDY.read_text().replace('"../models/', f'"{ROOT}/models/')
    assert change[0] in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(change[0], change[1]))
    assert main(["optimize", str(p), "--no-check"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(p) in err and key in err and words in err


def test_product_output_by_isserlis(tmp_path):
    """rms(tmd.power), the drive's power force × stroke velocity: Gaussian, so
    E[(F v)^2] = S_FF S_vv + 2 S_Fv^2 at each step (Isserlis), averaged over a sample;
    against scipy's discrete Lyapunov solution, its gradient against central differences."""
    st = load_study(_sampled_study(tmp_path, _gain_body("rms(tmd.power)")))
    ev = DesignEvaluator(st, problem_from_study(st))
    pv = ev.evaluate(ev.start)
    S = _discrete_covariances(st, np.array([[-20000.0, 0.0, -3000.0, 0.0]]),
                              ["tmd.force", "tmd.stroke_velocity"])
    ms = np.mean(S[:, 0, 0] * S[:, 1, 1] + 2 * S[:, 0, 1] ** 2)
    assert pv.exact[0, 0] == pytest.approx(math.sqrt(ms), rel=1e-8)
    x = np.array([6800.0, 250.0])
    pv = ev.evaluate(x)
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (ev.evaluate(xp, False).exact - ev.evaluate(xm, False).exact) / (2 * h)
        np.testing.assert_allclose(pv.gradient[:, 0, k], fd[:, 0], rtol=1e-6)


def test_mixed_with_a_run_quantity(tmp_path):
    """A stationary objective beside a run's constraint: both in one evaluation, the run
    quantity's value as without the stationary one, the gradients as central differences."""
    variables = _gain_body()[2:-3]
    con = ["[[optimize.constraint]]", 'quantity = "tmd.stroke.peak"', "upper = 1.0"]
    st = load_study(_sampled_study(tmp_path, ["[optimize]", 'objective = "rms(floor1.drift)"']
                                   + variables + con))
    ev = DesignEvaluator(st, problem_from_study(st))
    assert ev.stationary == [0]
    x = np.array([6800.0, 250.0])
    pv = ev.evaluate(x)
    st2 = load_study(_sampled_study(tmp_path, ["[optimize]", 'objective = "tmd.stroke.peak"']
                                    + variables))
    pv2 = DesignEvaluator(st2, problem_from_study(st2)).evaluate(x)
    assert pv.exact[1, 0] == pytest.approx(pv2.exact[0, 0], rel=1e-12)
    np.testing.assert_allclose(pv.gradient[1, 0], pv2.gradient[0, 0], rtol=1e-10)
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (ev.evaluate(xp, False).smooth - ev.evaluate(xm, False).smooth) / (2 * h)
        np.testing.assert_allclose(pv.gradient[:, 0, k], fd[:, 0], rtol=1e-5)


def _warburton_variant(tmp_path: Path, old: str, new: str, soil: bool = False) -> Path:
    text = STUDY.read_text().replace('"../models/', f'"{ROOT}/models/')
    assert WHITE in text
    if soil:  # the Kanai–Tajimi stand-in for white noise, its soil frequency varied
        text = text.replace(WHITE, SOIL)
    assert old in text
    p = tmp_path / f"w{len(list(tmp_path.iterdir()))}.toml"
    p.write_text(text.replace(old, new))
    return p


def test_cases_over_the_soil_frequency(tmp_path):
    """One covariance per case (the excitation's frequency), the worst case minimised in
    epigraph form."""
    p = _warburton_variant(tmp_path, 'objective = "rms(floor1.drift)"',
                           'objective = "rms(floor1.drift)"\n'
                           'cases = { key = "frequency", values = ["1000 rad/s", "8 rad/s"] }',
                           soil=True)
    st = load_study(p)
    ev = DesignEvaluator(st, problem_from_study(st))
    x = np.array([7000.0, 300.0])
    pv = ev.evaluate(x, gradient=False)
    for j, wg in enumerate((1000.0, 8.0)):
        assert pv.exact[0, j] == pytest.approx(math.sqrt(_variance(*x, filtered=True, wg=wg)),
                                               rel=1e-9)
    res = optimize(st, check=False)
    assert res.success
    worst = scipy.optimize.minimize(
        lambda z: max(_variance(math.exp(z[0]), math.exp(z[1]), filtered=True, wg=wg)
                      for wg in (1000.0, 8.0)),
        np.log(res.optimum), method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-16, "maxiter": 4000})
    assert res.objective() == pytest.approx(math.sqrt(worst.fun), rel=1e-6)


def test_active_stationary_stroke_limit(tmp_path):
    """rms(tmd.stroke) <= L below its value at Warburton's optimum: the limit is active and
    met, the optimum that of scipy's SLSQP on the hand-written variances."""
    limit = 0.9 * math.sqrt(_variance(7513.2, 172.08, stroke=True))
    p = _warburton_variant(tmp_path, 'objective = "rms(floor1.drift)"',
                           'objective = "rms(floor1.drift)"\n\n[[optimize.constraint]]\n'
                           f'quantity = "rms(tmd.stroke)"\nupper = {limit!r}')
    res = optimize(p, check=False)
    assert res.success
    con = res.constraints[0]
    assert con["active"] and con["form"] == "exact"
    assert con["exact"] == pytest.approx(limit, rel=1e-6)
    assert con["exact"] == pytest.approx(math.sqrt(_variance(*res.optimum, stroke=True)),
                                         rel=1e-9)
    ref = scipy.optimize.minimize(
        lambda z: math.sqrt(_variance(*np.exp(z))) / 0.04, np.log([7513.2, 400.0]),
        method="SLSQP", constraints=[{"type": "ineq", "fun": lambda z: 1.0 - math.sqrt(
            _variance(*np.exp(z), stroke=True)) / limit}],
        options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    np.testing.assert_allclose(res.optimum, np.exp(ref.x), rtol=1e-4)
    assert res.objective() == pytest.approx(math.sqrt(_variance(*np.exp(ref.x))), rel=1e-7)
    assert con["price"] < 0          # a tighter stroke limit costs drift


EIGHT = """name = "8-story, LQ weight against the stationary drifts"
model = "{model}"
nonlinear = false
duration = 10.0
dt = 0.005
sample_time = 0.005

[[excitation]]
kind = "kanai-tajimi"
frequency = "15.6 rad/s"
damping = 0.6
S0 = "0.01 m^2/s^3"
record_dt = 0.005
seed = 1

[[controller]]
name = "LQ"
kind = "lqr"
Q = {{ default = 0.0, {weights} }}
R = 0.0001

[optimize]
objective = "{objective}"

[[optimize.variable]]
path = "controller.LQ.R"
lower = 1e-5
upper = 1e-2
log = true

[[optimize.constraint]]
quantity = "rms(drift)"
upper = "{limit} m"
"""


def _eight(tmp_path: Path, objective: str = "rms(tmd.force)", limit: float = 0.0055) -> Path:
    p = tmp_path / f"e{len(list(tmp_path.iterdir()))}.toml"
    weights = ", ".join(f'"floor{i}.z" = 1e5' for i in range(1, 9))   # the Ex. 5.4 LQ
    p.write_text(EIGHT.format(model=ROOT / "models" / "fixed8_tmd.toml", objective=objective,
                              limit=limit, weights=weights))
    return p


def _drifts(st, R: float) -> np.ndarray:
    """The eight stationary drift RMS values of ``reatool rms`` at an LQ weight."""
    src = st.path.read_text().replace("R = 0.0001", f"R = {R!r}")
    p = st.path.with_name("probe.toml")
    p.write_text(src)
    s2 = load_study(p)
    sr = stationary_response(s2.plant, s2.controller("LQ"), s2.options, s2.excitations)
    return np.array([sr.rms[f"floor{i}.drift"] for i in range(1, 9)])


def test_group_maximum_values_and_gradients(tmp_path):
    """rms(drift): the largest of the eight stationary drifts; its surrogate's gradient and
    its members' (the samples of an upper limit) against central differences."""
    st = load_study(_eight(tmp_path, objective="rms(drift)"))
    ev = DesignEvaluator(st, problem_from_study(st))
    assert ev.sampled == [1] and ev.sample_slices[(1, 0)] == slice(0, 8)
    x = np.array([3e-4])
    pv = ev.evaluate(x)
    ref = _drifts(st, 3e-4)
    np.testing.assert_allclose(pv.samples, ref, rtol=1e-9)
    assert pv.exact[0, 0] == pytest.approx(ref.max(), rel=1e-9)
    h = 1e-5 * x[0]
    up, down = ev.evaluate(x + h, False), ev.evaluate(x - h, False)
    np.testing.assert_allclose(pv.gradient[:, 0, 0], (up.smooth - down.smooth)[:, 0] / (2 * h),
                               rtol=1e-5)
    np.testing.assert_allclose(pv.sample_gradient[:, 0], (up.samples - down.samples) / (2 * h),
                               rtol=1e-5)


def test_group_limit_met_exactly_on_every_member(tmp_path):
    """Least control force subject to every stationary drift <= 5.5 mm: the limit binds
    on the worst story, exactly, at the largest weight that meets it."""
    res = optimize(_eight(tmp_path), check=False)
    assert res.success
    con = res.constraints[0]
    assert con["form"] == "samples" and con["active"]
    assert con["exact"] == pytest.approx(0.0055, rel=1e-6)
    st = load_study(_eight(tmp_path))
    R = float(res.optimum[0])
    assert _drifts(st, R).max() == pytest.approx(0.0055, rel=1e-6)
    assert _drifts(st, R * (1 + 1e-3)).max() > 0.0055     # a larger weight breaks it


def test_marginal_loop_is_one_line_exit_1(tmp_path, capsys):
    """A Bouc–Wen story linearised at rest keeps an integrator (spectral radius 1 to
    round-off, either side): no stationary response, as reatool rms says."""
    p = tmp_path / "bw.toml"
    p.write_text("\n".join([
        f'model = "{ROOT / "models" / "sdof_tmd.toml"}"', "nonlinear = false",
        "duration = 10.0", "dt = 0.01", "sample_time = 0.1",
        "[[excitation]]", 'kind = "kanai-tajimi"', 'frequency = "15 rad/s"', "damping = 0.5",
        'S0 = "0.01 m^2/s^3"',
        "[[controller]]", 'name = "LQ"', 'kind = "lqr"', "Q = [2000, 1, 1, 1]", "R = 0.1",
        "[optimize]", 'objective = "rms(floor1.drift)"',
        "[[optimize.variable]]", 'path = "controller.LQ.R"', "lower = 0.001", "upper = 10.0",
        "log = true"]) + "\n")
    assert main(["optimize", str(p), "--no-check"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not stable" in err and "Traceback" not in err


def test_optimize_table_header_says_stationary_rms(capsys):
    """A problem of stationary RMS only simulates no run and smooths no peak: the table
    says so (not "pnorm peaks, sharpness 16", not "run evaluations")."""
    assert main(["optimize", str(STUDY), "--no-check", "--max-iterations", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "covariance evaluations" in lines[0] and "run evaluations" not in lines[0]
    head = next(ln for ln in lines if ln.startswith("quantity"))
    assert head.startswith("quantity (stationary RMS)  ") and "start exact" in head
    assert not any("sharpness" in ln or "pnorm" in ln for ln in lines)


def test_optimize_table_header_groups_and_mixed():
    """The header for a group's largest RMS (a smoothed maximum) and for a problem that
    mixes runs' peaks with stationary RMS."""
    def res(*quantities):
        q = {"quantity": "", "aggregate": "max", "exact": 1.0, "smooth": 1.0}
        pt = {"variables": {}, "quantities": {f"q{i}": dict(q, quantity=n)
                                              for i, n in enumerate(quantities)}}
        return {"status": "Solve_Succeeded", "iterations": 1, "evaluations": 3,
                "time": 0.1, "setup_time": 0.1, "smooth": "pnorm", "sharpness": 16.0,
                "cases": ["a"], "start": pt, "optimum": pt, "bounds": {},
                "constraints": [], "check": []}

    group = optimize_table(res("rms(drift)"))
    assert "quantity (stationary RMS; a group's largest by pnorm, sharpness 16)" in group
    assert "covariance evaluations" in group
    mixed = optimize_table(res("acc.peak", "rms(floor1.drift)"))
    assert "quantity (pnorm peaks, sharpness 16; rms(...): stationary RMS)" in mixed
    assert "3 run evaluations" in mixed
    peaks = optimize_table(res("acc.peak"))
    assert "quantity (pnorm peaks, sharpness 16)  " in peaks and "run evaluations" in peaks
