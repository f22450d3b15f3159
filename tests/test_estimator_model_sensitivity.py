"""Derivatives of a run on an estimate with respect to *model* parameters: the plant, the
sensors' readings and the estimator designed on the model all follow the parameter.

Independent reference: central differences of runs made here from model files written
with the parameter at ``P ± h`` (``h = 3e-4 P``) and studies loaded from them, so that
the plant, the inner LQR, the sampled model and the Kalman filter's Riccati equation or
the observer's pole placement (scipy) are all built anew at each value.  Agreement to
rel 1e-5 (measured: 1e-8 to 3e-8 for the structure's parameters, 1.7e-6 for the screw's
pitch, whose differences carry the larger truncation error of the inertia ``n^2 J``);
with the estimator held at the nominal model the derivatives were off by 12 % to a
factor 20 (and of the wrong sign for the damper's mass).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal as ss

import reatool as rt
from reatool.analysis.energy import result_energy
from reatool.control.estimator_tunables import observer_gain_derivative
from reatool.control.kalman_noise import noise_terms, noise_terms_change
from reatool.optimization import DesignEvaluator, problem_from_study
from reatool.study import load_study

ROOT = Path(__file__).resolve().parent.parent
KIP_PER_IN = 4448.2216152605 / 0.0254  # the models' stiffness and mass units in SI

STUDY = """
model = "{model}"
hysteresis = false
nonlinear = false
duration = 3.0
dt = 0.01
sample_time = 0.02
delay = {delay}

{excitation}

[[sensor]]
name = "a1"
measures = "floor1.acc"
noise = 0.05
seed = 2
{filter}

[[sensor]]
name = "s"
measures = "{second}"
noise = {noise2}

[[controller]]
name = "C"
kind = "lqg"
Q = [2000, 1, 1, 1]
R = 0.1
sensors = {sensors}
form = "{form}"
{estimator}
"""

ELCENTRO = '[[excitation]]\nkind = "ground"\nrecord = "elcentro"'
KANAI_TAJIMI = """[[excitation]]
kind = "kanai-tajimi"
frequency = "15.6 rad/s"
damping = 0.6
S0 = "0.01 m^2/s^3"
record_dt = 0.01
seed = 1"""
FILTER = 'filter = { kind = "butterworth", order = 2, cutoff = 8.0 }'

KALMAN = dict(delay=0.0, excitation=ELCENTRO, filter="", second="tmd.stroke", noise2=0.001,
              sensors='["a1", "s"]', estimator="process_noise = 1.0")
CASES = {
    "kalman": KALMAN,
    "kalman-filtered": {**KALMAN, "filter": FILTER},
    "observer": {**KALMAN, "sensors": '["s"]',
                 "estimator": 'estimator = "observer"\nobserver_poles = [-8, -9, -10, -11]'},
    # the shaping filter's states and sampled noise (Van Loan) and a delayed actuator
    "kalman-shaped": {**KALMAN, "delay": 0.01, "excitation": KANAI_TAJIMI, "estimator": ""},
}

# (path, the text in the model file, its value there, the SI per file unit)
STIFFNESS = ("story.1.stiffness", "stiffness = 104.0", 104.0, KIP_PER_IN)
TMD_MASS = ("damper.tmd.mass", "mass = 2.08", 2.08, KIP_PER_IN)
PITCH = ("damper.tmd.actuator.screw_pitch", 'screw_pitch = "3.3 mm"', 3.3, 1e-3)


def _study(tmp_path, model: str, case: dict, form: str = "current", change=None):
    """The study on ``model`` with one number of its file replaced."""
    text = (ROOT / "models" / model).read_text()
    if change is not None:
        (_, where, value, _), v = change
        assert where in text
        text = text.replace(where, where.replace(f"{value!r}", f"{v!r}"))
    n = len(list(tmp_path.iterdir()))
    m = tmp_path / f"m{n}.toml"
    m.write_text(text)
    s = tmp_path / f"s{n}.toml"
    text = STUDY.format(model=m.as_posix(), form=form,
                        **{k: v for k, v in case.items() if k != "given"})
    if case.get("given"):  # the inner law a given gain
        text = text.replace('kind = "lqg"\nQ = [2000, 1, 1, 1]\nR = 0.1',
                            'kind = "state-feedback"\ngain = [-15.0, 0, 0, 0]')
    s.write_text(text)
    return load_study(s)


def _metric(st, metric: str) -> float:
    res = rt.simulate(st.plant, st.controller("C"), st.excitations, st.options,
                      nonlinear=False)
    if metric == "energy.drawn":
        return float(result_energy(res, st.plant).drawn)
    y = np.asarray(res.output(metric.rsplit(".", 1)[0]))
    return float(np.sqrt(np.mean(y ** 2)))


def _check(tmp_path, model, case, params, metrics, form="current"):
    st = _study(tmp_path, model, case, form)
    runs = rt.sensitivities(st, [p[0] for p in params], metrics)
    for r in runs:
        assert r.value == pytest.approx(_metric(st, r.metric), rel=1e-10)
        assert not any("held at the nominal model" in n for n in r.notes), r.notes
        for par in params:
            path, _, P, si = par
            h = 3e-4 * P
            hi = _metric(_study(tmp_path, model, case, form, (par, P + h)), r.metric)
            lo = _metric(_study(tmp_path, model, case, form, (par, P - h)), r.metric)
            fd = (hi - lo) / (2 * h * si)
            assert abs(fd) > 0
            assert r.gradient[path] == pytest.approx(fd, rel=1e-5), (r.metric, path)


@pytest.mark.parametrize("form", ["current", "predictor"])
@pytest.mark.parametrize("name", ["kalman", "kalman-filtered", "observer"])
def test_an_estimator_follows_the_structure(tmp_path, name, form):
    _check(tmp_path, "sdof_tmd.toml", CASES[name], [STIFFNESS, TMD_MASS],
           ["floor1.drift.rms"], form)


def test_a_given_gain_on_a_kalman_estimate(tmp_path):
    """The gain stays (u = +15 floor1.z, a state-feedback law); the filter follows."""
    case = {**KALMAN, "estimator": 'estimator = "kalman"\nprocess_noise = 1.0',
            "given": True}
    assert "state-feedback" in _study(tmp_path, "sdof_tmd.toml", case).path.read_text()
    _check(tmp_path, "sdof_tmd.toml", case, [STIFFNESS, TMD_MASS], ["floor1.drift.rms"])


def test_a_kalman_filter_on_a_shaping_filter_with_a_delay(tmp_path):
    _check(tmp_path, "sdof_tmd.toml", CASES["kalman-shaped"], [STIFFNESS, TMD_MASS],
           ["floor1.drift.rms"])


def test_the_motor_encoder_follows_the_screw(tmp_path):
    """An actuator's encoder reads n * stroke with n of the screw's pitch: its row, the
    model and the filter move with the pitch; the energy drawn follows too."""
    case = {**KALMAN, "second": "tmd.angle", "noise2": 0.01}
    _check(tmp_path, "sdof_tmd_rea.toml", case, [STIFFNESS, PITCH],
           ["floor1.drift.rms", "energy.drawn"])


def test_an_observer_on_several_readings_is_held_and_says_so(tmp_path):
    case = {**KALMAN, "estimator": ('estimator = "observer"\n'
                                    'observer_poles = [-8, -9, -10, -11]')}
    st = _study(tmp_path, "sdof_tmd.toml", case)
    (r,) = rt.sensitivities(st, ["story.1.stiffness"], ["floor1.drift.rms"])
    assert any("held at the nominal model" in n and "several readings" in n
               for n in r.notes), r.notes


def test_observer_gain_derivative_equals_differences_of_scipys_placement():
    rng = np.random.default_rng(4)
    n = 5
    A = rng.normal(size=(n, n))
    C = rng.normal(size=(1, n))
    dA, dC = rng.normal(size=(n, n)), rng.normal(size=(1, n))
    poles = np.array([0.5, 0.6 + 0.2j, 0.6 - 0.2j, -0.3, 0.1])

    def gain(e):
        res = ss.place_poles((A + e * dA).T, (C + e * dC).T, poles)
        return np.asarray(res.gain_matrix, float).T

    L = gain(0.0)
    h = 1e-6
    fd = (gain(h) - gain(-h)) / (2 * h)
    dL = observer_gain_derivative(A, C, L, dA, dC)
    assert np.max(np.abs(dL - fd)) <= 1e-6 * np.max(np.abs(fd))
    with pytest.raises(ValueError, match="not unique"):
        observer_gain_derivative(A, np.vstack([C, C]), np.zeros((n, 2)), dA, dC)


PROPORTIONAL = """
model = "{model}"
hysteresis = false
nonlinear = false
duration = 3.0
dt = 0.01
sample_time = 0.02

[[excitation]]
kind = "ground"
record = "elcentro"

[[sensor]]
name = "e"
measures = "tmd.stroke"
noise = 0.01
filter = {{ kind = "bessel", order = 2, cutoff = 6.0 }}

[[controller]]
name = "C"
kind = "proportional"
output = "tmd.stroke"
gain = 0.5
sensors = ["e"]
"""


def test_proportional_feedback_of_a_reading_follows_the_model(tmp_path):
    """The given gain stays, the reading is the plant's output at the run's parameters:
    no note of a design held fixed."""
    def study(change=None):
        text = (ROOT / "models/sdof_tmd_rea.toml").read_text()
        if change is not None:
            (_, where, value, _), v = change
            text = text.replace(where, where.replace(f"{value!r}", f"{v!r}"))
        n = len(list(tmp_path.iterdir()))
        (tmp_path / f"m{n}.toml").write_text(text)
        s = tmp_path / f"s{n}.toml"
        s.write_text(PROPORTIONAL.format(model=(tmp_path / f"m{n}.toml").as_posix()))
        return load_study(s)

    st = study()
    (r,) = rt.sensitivities(st, [STIFFNESS[0], PITCH[0]], ["floor1.drift.rms"])
    assert r.value == pytest.approx(_metric(st, "floor1.drift.rms"), rel=1e-10)
    assert not r.notes
    for par in (STIFFNESS, PITCH):
        P, h = par[2], 3e-4 * par[2]
        fd = (_metric(study((par, P + h)), "floor1.drift.rms")
              - _metric(study((par, P - h)), "floor1.drift.rms")) / (2 * h * par[3])
        assert r.gradient[par[0]] == pytest.approx(fd, rel=1e-5), par[0]


def test_noise_terms_and_their_change():
    """Q, S, R as written out here; their change equals central differences (whose error
    is O(h^2) of these cubic forms: 1e-8 at h = 1e-4)."""
    rng = np.random.default_rng(7)
    n, nw, p = 4, 2, 3
    G, F = rng.normal(size=(n, nw)), rng.normal(size=(p, nw))
    W = rng.normal(size=(nw, nw))
    Qw, Rv, Qx = W @ W.T, np.diag(rng.uniform(1, 2, p)), np.diag(rng.uniform(0, 1, n))
    Q, S, R = noise_terms(G, Qw, F, Rv, Qx)
    assert np.allclose(Q, G @ Qw @ G.T + Qx, rtol=1e-14, atol=0)
    assert np.allclose(S, G @ Qw @ F.T, rtol=1e-14, atol=0)
    assert np.allclose(R, Rv + F @ Qw @ F.T, rtol=1e-14, atol=0)
    dG, dF, dQw = rng.normal(size=G.shape), rng.normal(size=F.shape), np.eye(nw)
    dRv, dQx = np.eye(p), np.eye(n)
    h = 1e-4
    hi = noise_terms(G + h * dG, Qw + h * dQw, F + h * dF, Rv + h * dRv, Qx + h * dQx)
    lo = noise_terms(G - h * dG, Qw - h * dQw, F - h * dF, Rv - h * dRv, Qx - h * dQx)
    got = noise_terms_change(G, Qw, F, dQw, dRv, dQx, dG, dF)
    for a, b, c in zip(got, hi, lo, strict=True):
        assert np.allclose(a, (b - c) / (2 * h), rtol=1e-6, atol=1e-7)


def test_optimising_a_model_parameter_redesigns_the_estimator(tmp_path):
    """An ``[[optimize.variable]]`` on the structure: at a point away from the study's
    value the run is that of the study rebuilt there (the Kalman filter's model and
    gains, the readings at that point, not the first design's), and its gradient the
    differences of such runs."""
    case = {**KALMAN, "filter": FILTER}
    st = _study(tmp_path, "sdof_tmd.toml", case)
    text = st.path.read_text() + ('\n[optimize]\nobjective = "floor1.drift.rms"\n'
                                  '[[optimize.variable]]\npath = "story.1.stiffness"\n'
                                  'lower = 50.0\nupper = 200.0\n')
    st.path.write_text(text)
    st = load_study(st.path)
    ev = DesignEvaluator(st, problem_from_study(st))
    k = 120.0
    pv = ev.evaluate(np.array([k]))
    at = _study(tmp_path, "sdof_tmd.toml", case, change=(STIFFNESS, k))
    assert pv.smooth[0, 0] == pytest.approx(_metric(at, "floor1.drift.rms"), rel=1e-10)
    h = 3e-4 * k
    fd = (_metric(_study(tmp_path, "sdof_tmd.toml", case, change=(STIFFNESS, k + h)),
                  "floor1.drift.rms")
          - _metric(_study(tmp_path, "sdof_tmd.toml", case, change=(STIFFNESS, k - h)),
                    "floor1.drift.rms")) / (2 * h)
    assert pv.gradient[0, 0][0] == pytest.approx(fd, rel=1e-5)


def test_a_hysteretic_story_keeps_the_design_and_says_so(tmp_path):
    st = _study(tmp_path, "sdof_tmd.toml", KALMAN)
    st.path.write_text(st.path.read_text().replace("hysteresis = false", "hysteresis = true"))
    st = load_study(st.path)
    (r,) = rt.sensitivities(st, ["story.1.stiffness"], ["floor1.drift.rms"])
    assert any("hysteretic story" in n and "held fixed" in n for n in r.notes), r.notes
