"""Sensitivities by AD against central finite differences of the ordinary pipeline.

The reference values come from runs that do not use the code under test: the plant's
nominal parameters replaced (``dataclasses.replace(plant, p0=…)``, so that the ordinary
linearisation, scipy's ``expm`` discretisation and the LQR redesign all follow), or the
controller rebuilt with a perturbed gain/weight, run by
:func:`reatool.simulation.closed_loop.simulate`, with the metrics of
:mod:`reatool.analysis.metrics` / :mod:`reatool.analysis.energy` or written out here with
numpy.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from reatool.analysis.energy import result_energy
from reatool.analysis.sensitivity import sensitivities
from reatool.cli import main
from reatool.control.basic import StateFeedback
from reatool.control.lqr import LQRController, lqr, lqr_gain_derivative
from reatool.control.proportional import Proportional
from reatool.errors import InputError
from reatool.model.table import read_toml
from reatool.numerics import expm_mx
from reatool.simulation import ClosedLoop, design, simulate
from reatool.study import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "studies" / "quickstart.toml"
SDOF_STUDY = ROOT / "studies" / "sensitivity_sdof.toml"


def _study(duration=8.0, extra_controllers=(), **top):
    d = read_toml(QUICKSTART)
    d["duration"] = duration
    d.pop("reference", None)
    d.update(top)
    d["controller"] = list(d["controller"]) + list(extra_controllers)
    return study_from_dict(d, QUICKSTART)


@pytest.fixture(scope="module")
def study():
    return _study(extra_controllers=[{"name": "P", "kind": "proportional",
                                      "output": "floor1.disp", "gain": 15}])


def _metric(result, plant, metric, ref=None):
    """Metrics computed independently of the sensitivity module."""
    if metric == "energy.drawn":
        return result_energy(result, plant).drawn
    out, _, stat = metric.rpartition(".")
    y = result.output(out)
    if stat == "rms":
        return float(np.sqrt(np.mean(y ** 2)))
    if stat == "peak":
        return float(np.max(np.abs(y)))
    q = 16.0  # the q-mean, default sharpness
    return float(ref * np.mean(np.abs(y / ref) ** q) ** (1 / q))


def _run(study, controller, plant=None):
    plant = plant or study.plant
    return simulate(plant, controller, study.excitations, study.options,
                    nonlinear=study.nonlinear, engine="vm")


def _fd_model(study, controller_factory, index, metric, h=1e-4, ref=None):
    plant = study.plant
    vals = []
    for s in (1, -1):
        p = plant.p0.copy()
        p[index] *= 1 + s * h
        pl = dataclasses.replace(plant, p0=p)
        vals.append(_metric(_run(study, controller_factory(), pl), pl, metric, ref))
    return (vals[0] - vals[1]) / (2 * h * plant.p0[index])


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


SMOOTH = ("floor1.disp.rms", "tmd.stroke.rms", "energy.drawn", "floor1.disp.smooth_peak")


def _lq(study):
    c = study.controller("LQ")
    return lambda: LQRController(c.Q, c.R, name="LQ")


def test_value_equals_the_ordinary_run(study):
    runs = sensitivities(study, ["story.1.stiffness"], list(SMOOTH[:3]) + ["tmd.stroke.peak"],
                         controllers=["LQ"])
    res = _run(study, _lq(study)())
    for r in runs:
        assert _rel(r.value, _metric(res, study.plant, r.metric)) < 1e-9, r.metric


@pytest.mark.parametrize("path", ["story.1.stiffness", "damper.tmd.mass",
                                  "damper.tmd.damping"])
def test_model_parameters_lqr_redesigned_against_central_differences(study, path):
    i = study.plant.parameter_paths()[path]
    runs = sensitivities(study, [path], list(SMOOTH), controllers=["LQ"])
    for r in runs:
        ref = r.value if r.metric.endswith("smooth_peak") else None
        if ref is not None:  # the q-mean's scale: the nominal peak (held fixed)
            ref = _metric(_run(study, _lq(study)()), study.plant, "floor1.disp.peak")
        fd = _fd_model(study, _lq(study), i, r.metric, ref=ref)
        assert _rel(r.gradient[path], fd) < 1e-5, (r.metric, r.gradient[path], fd)
        assert r.elasticity[path] == pytest.approx(r.parameters[path] / r.value * fd,
                                                   rel=1e-5)


def test_exact_peak_derivative_at_the_argmax(study):
    path = "story.floor1.stiffness"
    i = study.plant.param_names.index(path)
    (r,) = sensitivities(study, [path], ["floor1.disp.peak"], controllers=["P"])
    c = study.controller("P")
    fd = _fd_model(study, lambda: Proportional("floor1.disp", c.K, name="P"), i,
                   "floor1.disp.peak", h=1e-6)
    assert _rel(r.gradient[path], fd) < 1e-4


def test_controller_parameters_against_central_differences(study):
    lq, P = study.controller("LQ"), study.controller("P")
    wrt = ["controller.LQ.R", "controller.LQ.Q.floor1.z", "controller.LQ.Q.tmd.v",
           "controller.P.gain"]
    runs = {(r.controller, r.metric): r for r in
            sensitivities(study, wrt, ["tmd.stroke.rms", "energy.drawn"],
                          controllers=["LQ", "P"])}
    h = 1e-4
    for metric in ("tmd.stroke.rms", "energy.drawn"):
        def lq_with(dQ=None, dR=0.0, metric=metric):
            Q = np.array(lq.Q, float) + (0 if dQ is None else dQ)
            return _metric(_run(study, LQRController(Q, np.atleast_2d(lq.R) + dR, name="LQ")),
                           study.plant, metric)
        R0 = float(np.atleast_2d(lq.R)[0, 0])
        fd = (lq_with(dR=h * R0) - lq_with(dR=-h * R0)) / (2 * h * R0)
        assert _rel(runs["LQ", metric].gradient["controller.LQ.R"], fd) < 1e-5
        for j, name in ((0, "floor1.z"), (3, "tmd.v")):
            E = np.zeros((4, 4))
            E[j, j] = h * lq.Q[j, j]
            fd = (lq_with(E) - lq_with(-E)) / (2 * E[j, j])
            assert _rel(runs["LQ", metric].gradient[f"controller.LQ.Q.{name}"], fd) < 1e-5
        K = float(P.K[0])
        vals = [_metric(_run(study, Proportional("floor1.disp", [K * (1 + s * h)], name="P")),
                        study.plant, metric) for s in (1, -1)]
        fd = (vals[0] - vals[1]) / (2 * h * K)
        assert _rel(runs["P", metric].gradient["controller.P.gain"], fd) < 1e-5
        # the LQ run does not depend on P's gain, and vice versa
        assert runs["LQ", metric].gradient["controller.P.gain"] == 0.0
        assert runs["P", metric].gradient["controller.LQ.R"] == 0.0


def test_force_limit_and_state_feedback_gain():
    K = np.array([[-128.0780, 1.8746, 37.5252, 5.8866]])  # Ex. 5.1 LQR gain (kip, in)
    st = _study(duration=6.0, extra_controllers=[{
        "name": "SF", "kind": "state-feedback", "gain": K.tolist(), "force_limit": 8.0}])
    c = st.controller("SF")
    wrt = ["controller.SF.force_limit", "controller.SF.gain.floor1.v"]
    (r,) = sensitivities(st, wrt, ["tmd.stroke.rms"], controllers=["SF"])
    h = 1e-5
    lim = c.force_limit
    vals = [_metric(_run(st, StateFeedback(c.K, name="SF", force_limit=lim * (1 + s * h))),
                    st.plant, "tmd.stroke.rms") for s in (1, -1)]
    fd = (vals[0] - vals[1]) / (2 * h * lim)
    assert abs(fd) > 0  # the limit is active in this run
    assert _rel(r.gradient["controller.SF.force_limit"], fd) < 1e-4
    Kp = c.K.copy()
    dk = h * Kp[0, 2]
    vals = []
    for s in (1, -1):
        Kq = Kp.copy()
        Kq[0, 2] += s * dk
        vals.append(_metric(_run(st, StateFeedback(Kq, name="SF", force_limit=lim)), st.plant,
                            "tmd.stroke.rms"))
    assert _rel(r.gradient["controller.SF.gain.floor1.v"], (vals[0] - vals[1]) / (2 * dk)) \
        < 1e-4


def test_forward_and_reverse_modes_agree(study):
    wrt = ["story.1.mass", "damper.tmd.stiffness", "controller.LQ.R"]
    fw = sensitivities(study, wrt, ["floor1.disp.rms"], controllers=["LQ"], mode="forward")
    rv = sensitivities(study, wrt, ["floor1.disp.rms"], controllers=["LQ"], mode="reverse")
    assert fw[0].mode == "forward" and rv[0].mode == "reverse"
    for p in wrt:
        assert _rel(fw[0].gradient[p], rv[0].gradient[p]) < 1e-9


def test_nonlinear_bouc_wen_run_rk4():
    st = _study(duration=4.0, hysteresis=True, nonlinear=True)
    path = "story.1.hysteresis.alpha"
    i = st.plant.parameter_paths()[path]
    (r,) = sensitivities(st, [path], ["floor1.disp.rms"], controllers=["passive"])
    from reatool.control.basic import Passive
    fd = _fd_model(st, lambda: Passive(name="passive"), i, "floor1.disp.rms", h=1e-5)
    assert _rel(r.gradient[path], fd) < 1e-5


def test_care_derivative_against_scipy_differences():
    rng = np.random.default_rng(3)
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-1.0, 0.8, -0.02, 0.01], [1, -0.9, 0.02, -0.03]])
    B = np.array([[0], [0], [-0.01], [1.0]])
    Q, R = np.diag([2000.0, 1, 1, 1]), np.array([[0.1]])
    K, P, _ = lqr(A, B, Q, R)
    dA, dB = rng.normal(size=A.shape) * 0.01, rng.normal(size=B.shape) * 0.01
    dQ = np.diag(rng.uniform(size=4))
    dR = np.array([[0.03]])
    h = 1e-6
    Kp = lqr(A + h * dA, B + h * dB, Q + h * dQ, R + h * dR)[0]
    Km = lqr(A - h * dA, B - h * dB, Q - h * dQ, R - h * dR)[0]
    np.testing.assert_allclose(lqr_gain_derivative(A, B, Q, R, K, P, dA, dB, dQ, dR),
                               (Kp - Km) / (2 * h), rtol=1e-6, atol=1e-8)


def test_symbolic_expm_matches_scipy():
    rng = np.random.default_rng(0)
    for scale in (0.01, 1.0, 30.0):
        M = rng.normal(size=(7, 7)) * scale
        X = ca.MX.sym("X", 7, 7)
        f = ca.Function("e", [X], [expm_mx(X, float(np.abs(M).sum(axis=0).max()))])
        np.testing.assert_allclose(np.array(f(M)), sla.expm(M), rtol=1e-11,
                                   atol=1e-13 * np.abs(sla.expm(M)).max())


def test_parametric_run_follows_p_like_a_rebuilt_plant(study):
    """At p ≠ p0 the parametric run equals the ordinary run of a plant built at p."""
    c = study.controller("P")
    p1 = study.plant.p0 * np.array([1.1, 0.9, 1.2, 1.05, 0.8, 1.3])
    pl1 = dataclasses.replace(study.plant, p0=p1)
    ref = _run(study, Proportional("floor1.disp", c.K, name="P"), pl1)
    ctrl = design(study.plant, Proportional("floor1.disp", c.K, name="P"), study.options,
                  study.excitations, nonlinear=False)
    loop = ClosedLoop(study.plant, ctrl, study.options, nonlinear=False)
    F = loop.differentiable_function(loop.data(study.excitations))
    A, O = (np.array(m) for m in F(p1, ca.DM(0, 1)))
    res = loop.result(O, A[:, -1])
    np.testing.assert_allclose(res.y, ref.y, rtol=1e-9, atol=1e-12 * np.abs(ref.y).max())


def test_bad_paths_and_metrics(study):
    with pytest.raises(InputError, match=r"unknown parameter 'story.9.stiffness'; valid: "
                                         r".*story\.1\.stiffness.*controller\.LQ\.R"):
        sensitivities(study, ["story.9.stiffness"], ["floor1.disp.rms"])
    with pytest.raises(InputError, match="no controller 'XX'"):
        sensitivities(study, ["controller.XX.gain"], ["floor1.disp.rms"])
    with pytest.raises(InputError, match="not differentiable"):
        sensitivities(study, ["delay"], ["floor1.disp.rms"])
    with pytest.raises(InputError, match="cannot differentiate metric 'energy.net_peak'"):
        sensitivities(study, ["story.1.mass"], ["energy.net_peak"])
    assert "\n" not in str(pytest.raises(InputError, sensitivities, study, ["x.y"],
                                         ["floor1.disp.rms"]).value)


def test_cli_json_and_plot(tmp_path, capsys):
    code = main(["sensitivity", str(SDOF_STUDY), "--wrt", "story.1.stiffness",
                 "damper.tmd.mass", "--metric", "floor1.disp.rms", "--json",
                 "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    assert [r["controller"] for r in data["runs"]] == [c["name"] for c in
                                                       read_toml(SDOF_STUDY)["controller"]]
    for r in data["runs"]:
        assert r["metric"] == "floor1.disp.rms"
        assert set(r["gradient"]) == set(r["elasticity"]) == {"story.1.stiffness",
                                                              "damper.tmd.mass"}
        for p, g in r["gradient"].items():
            assert r["elasticity"][p] == pytest.approx(r["parameters"][p] / r["value"] * g)
    assert (tmp_path / "sensitivity_floor1.disp.rms.png").stat().st_size > 1000


def test_cli_bad_path_exit_2(capsys):
    code = main(["sensitivity", str(SDOF_STUDY), "--wrt", "story.1.stifness", "--metric",
                 "floor1.disp.rms", "--json"])
    _, err = capsys.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "story.1.stiffness" in err


def test_log_sum_exp_smooth_peak_bounds_and_derivative(study):
    path = "damper.tmd.stiffness"
    i = study.plant.parameter_paths()[path]
    (r,) = sensitivities(study, [path], ["tmd.stroke.smooth_peak"], controllers=["P"],
                         smooth="lse", sharpness=40.0)
    c = study.controller("P")
    res = _run(study, Proportional("floor1.disp", c.K, name="P"))
    y = res.output("tmd.stroke")
    peak = np.abs(y).max()

    def lse(y, ref=peak, s=40.0):  # written out: (1/beta) log sum (e^{beta y} + e^{-beta y})
        b = s / ref
        return float(np.log(np.sum(np.exp(b * y) + np.exp(-b * y))) / b)

    assert r.value == pytest.approx(lse(y), rel=1e-10)
    assert peak <= r.value <= peak + peak * np.log(2 * y.size) / 40.0
    vals = []
    for s in (1, -1):
        p = study.plant.p0.copy()
        p[i] *= 1 + s * 1e-4
        pl = dataclasses.replace(study.plant, p0=p)
        vals.append(lse(_run(study, Proportional("floor1.disp", c.K, name="P"), pl)
                        .output("tmd.stroke")))
    fd = (vals[0] - vals[1]) / (2e-4 * study.plant.p0[i])
    assert _rel(r.gradient[path], fd) < 1e-5


def test_peak_of_a_zero_signal_has_no_derivative(study):
    (r,) = sensitivities(study, ["story.1.mass"], ["tmd.force.peak"], controllers=["passive"])
    assert r.value == 0.0
    assert r.gradient["story.1.mass"] is None and r.elasticity["story.1.mass"] is None
    assert any("more than one sample" in n for n in r.notes)


def test_cli_uses_the_study_table_and_ranks(tmp_path, capsys):
    study = tmp_path / "s.toml"
    text = SDOF_STUDY.read_text().replace("duration = 100.0", "duration = 10.0")
    text = text.replace('../models/sdof_tmd.toml', (ROOT / "models" / "sdof_tmd.toml")
                        .as_posix())
    study.write_text(text)
    code = main(["sensitivity", str(study), "--controller", "LQ", "--no-plots"])
    out, err = capsys.readouterr()
    assert code == 0, err
    blocks = [b for b in out.split("\n\n") if b.startswith("LQ")]
    assert len(blocks) == len(read_toml(SDOF_STUDY)["sensitivity"]["metric"])
    for b in blocks:
        rows = [ln.split() for ln in b.splitlines()[2:] if ln.strip()[:1].isdigit()]
        el = [abs(float(r[-1])) for r in rows]
        assert el == sorted(el, reverse=True) and len(rows) == 9


@pytest.mark.parametrize("nonlinear", [False, True])
def test_bouc_wen_model_lqr_redesigned_on_the_mechanical_states(nonlinear):
    """With hysteresis the LQR is designed on the mechanical states (ν = G z substituted);
    its redesign follows alpha and the stiffness.  Linearised at rest the Bouc–Wen force
    is alpha·k·r + (1 − alpha)·k·Dy·(A/Dy)·r = k·r whatever alpha: there the derivative
    with respect to alpha vanishes (compared as an elasticity, absolutely)."""
    st = _study(duration=4.0, hysteresis=True, nonlinear=nonlinear)
    wrt = ["story.1.hysteresis.alpha", "story.1.stiffness"]
    (r,) = sensitivities(st, wrt, ["tmd.stroke.rms"], controllers=["LQ"])
    for path in wrt:
        i = st.plant.parameter_paths()[path]
        fd = _fd_model(st, _lq(st), i, "tmd.stroke.rms", h=1e-5)
        e_fd = r.parameters[path] / r.value * fd
        if not nonlinear and "alpha" in path:
            assert abs(r.elasticity[path]) < 1e-9 and abs(e_fd) < 1e-7
        else:
            assert abs(e_fd) > 1e-3
            assert _rel(r.gradient[path], fd) < 1e-5, (path, r.gradient[path], fd)


REA_STUDY = ROOT / "studies" / "ex10_1_rea.toml"


def test_actuator_parameters_of_an_rea_damper():
    d = read_toml(REA_STUDY)
    d.update(duration=2.0)
    d.pop("reference", None)
    d["controller"] = [c for c in d["controller"] if c["name"] in ("LQ", "SM")]
    # a boundary layer makes the sliding law continuous (without one it has no derivative)
    d["controller"] += [dict(c, name="SM_BL", boundary_layer="0.5 m/s")
                        for c in d["controller"] if c["name"] == "SM"]
    st = study_from_dict(d, REA_STUDY)
    wrt = ["damper.tmd.actuator.inertia", "damper.tmd.actuator.screw_pitch"]
    runs = {r.controller: r for r in sensitivities(st, wrt, ["floor1.disp.rms"])}
    for path in wrt:
        i = st.plant.param_names.index(path)
        fd = _fd_model(st, _lq(st), i, "floor1.disp.rms")
        assert _rel(runs["LQ"].gradient[path], fd) < 1e-5, path
    # sliding mode: differentiated with its design held fixed, and said so
    assert any("held fixed" in n for n in runs["SM_BL"].notes)
    assert runs["SM"].validity == "unavailable" and runs["SM"].value is None
