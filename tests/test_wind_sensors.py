"""The 60-story wind study with real sensors (``studies/wind_60story_sensors.toml``):
passive, full-state LQ, LQG and H2 acceleration feedback from four accelerometers, the
damper motor's encoder and its current.

The loss from partial, noisy measurement that ``studies/README.md`` states is the
stationary RMS of each sampled loop, computed here by a spectral integral independent of
the time-domain runs and of the library's covariance analysis (which refuses a controller
with a state): the plant sampled exactly (command held, the floor forces linear over each
step, as the run applies them), the sensors' readings built from the plant's output rows
(the encoder through the screw's ratio 2π/pitch, from the model file), the controller
from the readings to the command as a discrete state space, and
``σ² = ∫ H_F S_F H_Fᴴ df + Σ_i σ_i² 2T ∫ |H_v,i|² df`` over 0 … Nyquist with the wind's
one-sided cross-spectral matrix ``S_F`` and the sensors' white noise of variance ``σ_i²``
per sample.  The runs are checked against it (ergodic tolerance), and it against the
numbers the README quotes.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import reatool as rt
from reatool.analysis.covariance import linear_loop
from reatool.control.estimator import OutputFeedback
from reatool.numerics import blas_threads
from reatool.simulation.closed_loop import ClosedLoop
from reatool.simulation.design import design

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "wind_60story_sensors.toml"
G = 9.80665

# What studies/README.md states [SI]: the stationary RMS by the spectral integral
# (roof and floor-58 accelerations, actuator force) ...
STATIONARY = {"passive": (0.009634, 0.008982, 0.0), "LQ": (0.004289, 0.004806, 66706.0),
              "LQG": (0.004430, 0.004771, 54255.0), "H2": (0.004432, 0.004787, 64693.0)}
# ... and the 10-minute run (seed 1, the whole run, as `reatool run` prints it): the roof's
# RMS and peak acceleration, the peak stroke and the peak force.
RUN = {"passive": (0.0090027, 0.036399, 0.05535, 0.0),
       "LQ": (0.0040868, 0.014163, 0.28887, 157750.0),
       "LQG": (0.0042299, 0.014672, 0.31877, 161630.0),
       "H2": (0.0042325, 0.015874, 0.37864, 190800.0)}
OUTPUTS = ["floor60.acc", "floor58.acc", "tmd.force"]


_LOOPS: dict = {}


def _plant_rows(study, names):
    """Rows ``C, D, Dw`` of the named plant outputs (the plant's linearisation at rest)."""
    if id(study) not in _LOOPS:
        lq = next(c for c in study.controllers if c.name == "LQ")
        design(study.plant, lq, study.options, study.excitations, nonlinear=False)
        _LOOPS[id(study)] = (study, linear_loop(ClosedLoop(study.plant, lq, study.options,
                                                            nonlinear=False)))
    ll = _LOOPS[id(study)][1]
    idx = [list(study.plant.output_names).index(n) for n in names]
    return ll, ll.C[idx], ll.D[idx], ll.Dw[idx]


def _sensor_rows(study, raw):
    """The readings ``r = Cr x + Dr u_{k-1} + Fr w + v`` of the study's sensors and their
    noise variances, from the plant's output rows and the file's numbers (SI)."""
    pitch = 0.020  # models/fixed60_tmd_rea.toml: screw_pitch = "20 mm"
    n = 2 * math.pi / pitch
    rows, var = [], []
    for s in raw["sensor"]:
        m = s["measures"]
        if m.endswith(".acc"):
            out, scale = m, 1.0
            sigma = float(s["noise"].split()[0]) * G
        elif m == "tmd.angle":
            out, scale, sigma = "tmd.stroke", n, float(s["noise"])
        else:
            assert m == "tmd.torque" and s["noise"] == "5 N*m"
            out, scale, sigma = m, 1.0, 5.0
        rows.append((s["name"], out, scale))
        var.append(sigma ** 2)
    ll, C, D, Dw = _plant_rows(study, [r[1] for r in rows])
    sc = np.array([r[2] for r in rows])[:, None]
    return ll, sc * C, sc * D, sc * Dw, np.array(var), [r[0] for r in rows]


def stationary_rms(study, raw, controller, outputs, csd=None):
    """The stationary RMS of ``outputs`` of one controller's sampled loop (see the module
    docstring), SI; ``csd(f)`` in place of the wind's cross-spectral matrix."""
    ll, Cs, Ds, Fs, var, names = _sensor_rows(study, raw)
    design(study.plant, controller, study.options, study.excitations, nonlinear=False)
    L = study.plant.wind_loading()
    T = study.options.Ts
    nx, nu, nw = ll.A.shape[0], ll.B.shape[1], L.shape[1]
    M = np.zeros((nx + nu + 2 * nw,) * 2)
    M[:nx, :nx], M[:nx, nx:nx + nu] = ll.A, ll.B
    M[:nx, nx + nu:nx + nu + nw] = ll.H @ L
    M[nx + nu:nx + nu + nw, nx + nu + nw:] = np.eye(nw) / T
    E = expm(M * T)
    Phi, Gu = E[:nx, :nx], E[:nx, nx:nx + nu]
    G0, G1 = E[:nx, nx + nu:nx + nu + nw], E[:nx, nx + nu + nw:]
    if isinstance(controller, OutputFeedback):
        spec = next(c for c in raw["controller"] if c["name"] == controller.name)
        assert spec["sensors"] == names  # the readings in the file's order
        Ak, Bk, Ck, Dk = controller.reading_system()
        nz = Ak.shape[0]
        S = np.hstack([np.zeros((nu, nz - nu)), np.eye(nu)])  # u_{k-1}, the last block
        Cr, Dr, Fr, noise = Cs, Ds, Fs, var
    else:  # a static law u = Kx x + Kw w: it reads [x; w], without noise
        lc = linear_loop(ClosedLoop(study.plant, controller, study.options, nonlinear=False))
        nz, nwd = 0, ll.H.shape[1]
        Ak, Bk = np.zeros((0, 0)), np.zeros((0, nx + nwd))
        Ck, Dk = np.zeros((nu, 0)), np.hstack([lc.Kx, lc.Kw])
        S = np.zeros((nu, 0))
        Cr = np.vstack([np.eye(nx), np.zeros((nwd, nx))])
        Dr = np.zeros((nx + nwd, nu))
        Fr = np.vstack([np.zeros((nx, nwd)), np.eye(nwd)])
        noise = np.zeros(nx + nwd)
    # u_k = Dk Cr x + (Ck + Dk Dr S) ζ + Dk Fr w + Dk v
    Ux, Uz, Uw, Uv = Dk @ Cr, Ck + Dk @ Dr @ S, Dk @ Fr @ L, Dk
    Acl = np.block([[Phi + Gu @ Ux, Gu @ Uz], [Bk @ Cr, Ak + Bk @ Dr @ S]])
    B0 = np.vstack([G0 - G1 + Gu @ Uw, Bk @ Fr @ L])  # F_k
    B1 = np.vstack([G1, np.zeros((nz, nw))])  # F_{k+1}
    Bv = np.vstack([Gu @ Uv, Bk])
    lam, V = np.linalg.eig(Acl)
    assert np.abs(lam).max() < 1.0
    P0, P1, Pv = (np.linalg.solve(V, X) for X in (B0, B1, Bv))
    f = np.concatenate([np.linspace(1e-4, 1.0, 4000), np.linspace(1.0, 0.5 / T, 1000)[1:]])
    wind = study.excitations[0]
    csd = [(wind.force_csd if csd is None else csd)(f[s:s + 250])
           for s in range(0, f.size, 250)]
    out = {}
    for name in outputs:
        _, Cy, Dy, Dwy = _plant_rows(study, [name])
        Cy, Dy, Dwy = Cy[0], Dy[0], Dwy[0]
        cv = np.concatenate([Cy + Dy @ Ux, Dy @ Uz]) @ V
        DF, Dv = Dwy @ L + Dy @ Uw, Dy @ Uv
        total = np.zeros(f.size)
        for j, s in enumerate(range(0, f.size, 250)):
            z = np.exp(2j * np.pi * f[s:s + 250] * T)
            r = cv[None] / (z[:, None] - lam[None])
            HF = np.einsum("fk,fkw->fw", r, P0[None] + z[:, None, None] * P1[None]) + DF
            Hv = r @ Pv + Dv
            total[s:s + 250] = (np.real(np.einsum("fi,fij,fj->f", HF, csd[j], HF.conj()))
                                + 2 * T * (np.abs(Hv) ** 2) @ noise)
        out[name] = float(np.sqrt(np.trapezoid(total, f)))
    return out


@pytest.fixture(scope="module")
def study():
    raw = tomllib.loads(STUDY.read_text(encoding="utf-8"))
    return rt.load_study(STUDY), raw


def test_study_has_the_four_controllers_and_six_sensors(study):
    st, raw = study
    assert [(c.name, c.kind) for c in st.controllers] == [
        ("passive", "passive"), ("LQ", "lqr"), ("LQG", "lqg"), ("H2", "h2")]
    names = [s["name"] for s in raw["sensor"]]
    assert names == ["a60", "a45", "a30", "a15", "encoder", "current"]
    # LQG: the LQ's weights on the estimate
    lq, lqg = (next(c for c in raw["controller"] if c["name"] == n) for n in ("LQ", "LQG"))
    assert (lqg["Q"], lqg["R"], lqg["discrete"]) == (lq["Q"], lq["R"], lq["discrete"])
    # the accelerometers' noise: 22.5 micro-g/sqrt(Hz) over the 10 Hz Nyquist band
    assert 22.5e-6 * math.sqrt(0.5 / st.options.Ts) == pytest.approx(7e-5, rel=0.02)


def test_kalman_filter_learns_nothing_from_the_current(study):
    """An ideal current loop makes the current the command the controller knows: the
    reading's row is zero on the state and its Kalman gain column vanishes."""
    st, raw = study
    _, Cs, Ds, Fs, _, names = _sensor_rows(st, raw)
    i = names.index("current")
    assert not Cs[i].any() and not Fs[i].any() and Ds[i] == pytest.approx([1.0])
    lqg = st.controllers[2]
    design(st.plant, lqg, st.options, st.excitations, nonlinear=False)
    d = lqg.parts()[0]
    # the estimator's reading rows are the plant's output rows (encoder: 2π/pitch × stroke)
    np.testing.assert_allclose(d.model.C, Cs, rtol=1e-9, atol=1e-12 * np.abs(Cs).max())
    M = d.M * np.sqrt(_sensor_rows(st, raw)[4])[None]  # per unit of each reading's noise
    assert np.abs(M[:, i]).max() < 1e-9 * np.abs(M).max()


def test_stationary_loss_from_partial_noisy_measurement(study):
    """The stated stationary RMS and the loss: LQG and H2 (at the LQ's RMS force) lose
    3.3 % of roof acceleration against the full-state LQ."""
    st, raw = study
    got = {c.name: stationary_rms(st, raw, c, OUTPUTS) for c in st.controllers}
    for name, stated in STATIONARY.items():
        for out, v in zip(OUTPUTS, stated, strict=True):
            assert got[name][out] == pytest.approx(v, rel=1e-3, abs=1e-9), (name, out)
    roof = {k: v["floor60.acc"] for k, v in got.items()}
    assert roof["LQG"] / roof["LQ"] - 1 == pytest.approx(0.033, abs=0.001)
    assert roof["H2"] / roof["LQ"] - 1 == pytest.approx(0.033, abs=0.001)
    assert got["H2"]["tmd.force"] == pytest.approx(got["LQ"]["tmd.force"], rel=0.04)
    # 2.6 % of what the LQ takes off the passive damper's roof acceleration
    share = (roof["LQG"] - roof["LQ"]) / (roof["passive"] - roof["LQ"])
    assert share == pytest.approx(0.026, abs=0.001)


def test_sensor_noise_is_a_small_part_of_the_loss(study, monkeypatch):
    """Without the sensors' noise (the same filter) the LQG's roof RMS is 0.004389 m/s²:
    the noise adds 0.9 %, the rest of the loss is the estimate's error under the wind."""
    st, raw = study
    rows = _sensor_rows

    def noiseless(s, r):
        ll, C, D, F, var, names = rows(s, r)
        return ll, C, D, F, 0.0 * var, names

    monkeypatch.setattr(f"{__name__}._sensor_rows", noiseless)
    quiet = stationary_rms(st, raw, st.controllers[2], ["floor60.acc"])["floor60.acc"]
    assert quiet == pytest.approx(0.004389, rel=1e-3)
    assert STATIONARY["LQG"][0] / quiet - 1 == pytest.approx(0.009, abs=0.001)


def test_study_runs_match_the_spectral_integral_and_the_stated_numbers(study):
    """The shipped study as it is (about 30 s): its 10-minute runs' numbers as stated,
    their comfort verdicts, and their roof RMS after the first minute within the ergodic
    tolerance of the stationary RMS (12 %, as for the full-state study: one 540 s record
    of a response with a ~21 s envelope correlation time scatters by about 5 %)."""
    from reatool.study import run_study
    from reatool.study.comfort import comfort_of_result
    st, raw = study
    with blas_threads(1):  # as the command line: the run's checks solve 245-state systems
        runs = run_study(st, progress=False)
    assert [r.name for r in runs] == ["passive", "LQ", "LQG", "H2"]
    for r in runs:
        c = comfort_of_result(st, r.result)
        assert c.output == "floor60.acc" and len(c.curves) == 7
        # the passive damper exceeds AIJ H-10, H-30 and H-50; every controller meets all
        assert len(c.met) == (4 if r.name == "passive" else 7), r.name
        a = r.result.output("floor60.acc")
        f = np.abs(r.result.output("tmd.force")).max()
        s = np.abs(r.result.output("tmd.stroke")).max()
        got = (math.sqrt(np.mean(a ** 2)), np.abs(a).max(), s, f)
        for g, v in zip(got, RUN[r.name], strict=True):
            assert g == pytest.approx(v, rel=1e-4, abs=1e-9), r.name
        tail = a[int(60.0 / st.options.dt):]
        assert math.sqrt(np.mean(tail ** 2)) == pytest.approx(STATIONARY[r.name][0],
                                                               rel=0.12), r.name
    loss = RUN["LQG"][0] / RUN["LQ"][0] - 1
    assert loss == pytest.approx(0.035, abs=0.001)


def test_rms_command_computes_every_loop_with_the_sensor_noise(study, capsys):
    """``reatool rms`` on the study: every loop by its covariance analysis, the LQG and H2
    with their estimators and the sensors' noise, within 6 % of the exact spectral
    integral (the wind's rational low-rank model, as for the full-state study), and the
    part of the sensors' noise as the spectral integral gives it for the LQG (0.9 %)."""
    from reatool.cli import main
    st, raw = study
    with blas_threads(1):
        assert main(["rms", str(STUDY), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["refused"] == []
    by = {r["controller"]: r for r in doc["runs"]}
    assert sorted(by) == ["H2", "LQ", "LQG", "passive"]
    for name, r in by.items():
        for out, v in zip(OUTPUTS, STATIONARY[name], strict=True):
            assert r["rms"][out] == pytest.approx(v, rel=0.06, abs=1e-9), (name, out)
        assert ("rms_without_noise" in r) == (name in ("LQG", "H2")), name
    for name in ("LQG", "H2"):
        r = by[name]
        assert "readings of a60, a45, a30, a15, encoder, current" in r["method"]
        noise = r["rms"]["floor60.acc"] / r["rms_without_noise"]["floor60.acc"] - 1
        assert 0 < noise < 0.02, name
    lqg = by["LQG"]
    assert lqg["rms"]["floor60.acc"] / lqg["rms_without_noise"]["floor60.acc"] - 1 == (
        pytest.approx(0.009, abs=0.002))


def test_rms_of_the_estimator_loops_is_the_spectral_integral_of_its_wind_model(study):
    """The covariance analysis of the LQG and H2 loops (plant, wind filter, sensors and
    their noise, Kalman filter, held command) equals the spectral integral above with the
    rational wind model's own cross-spectra in place of the exact ones,
    ``G(f) = 4π H Hᴴ``, ``H = C (2πif − A)⁻¹ B`` (unit two-sided white noise per rad/s):
    what is left of the 4 % between ``reatool rms`` and the exact integral is the wind
    model's, as for the full-state loops.  Within 0.5 %, the passive loop's own
    difference (0.33 % on the roof acceleration, 0.02 % on the force: the integral stops
    at the Nyquist frequency, and the accelerations carry the force directly)."""
    from reatool.analysis.covariance import loop_model, stationary_response
    st, raw = study
    lq = st.controllers[1]
    design(st.plant, lq, st.options, st.excitations, nonlinear=False)
    wf = loop_model(ClosedLoop(st.plant, lq, st.options, nonlinear=False),
                    st.excitations).wind_filters[0]

    def csd(f):
        eye = np.eye(wf.A.shape[0])
        H = np.array([wf.C @ np.linalg.solve(2j * np.pi * fk * eye - wf.A, wf.B) for fk in f])
        return 4 * np.pi * H @ np.conj(np.transpose(H, (0, 2, 1)))

    with blas_threads(1):
        for c in (st.controllers[0], st.controllers[2], st.controllers[3]):
            spectral = stationary_rms(st, raw, c, OUTPUTS, csd=csd)
            got = stationary_response(st.plant, c, st.options, st.excitations).rms
            for out in OUTPUTS:
                assert got[out] == pytest.approx(spectral[out], rel=5e-3, abs=1e-9), (
                    c.name, out, got[out] / max(spectral[out], 1e-300) - 1)


def test_the_kalman_filters_wind_noise_is_the_best_of_those_tried(study):
    """The LQG's process noise, 3 kN per floor per sample, gives the least stationary
    roof RMS of 1, 3, 10 and 30 kN (0.004628, 0.004430, 0.004624, 0.004942 m/s²)."""
    from reatool.study import study_from_dict
    _, raw = study
    got = {}
    for q in ("1 kN", "3 kN", "10 kN", "30 kN"):
        r = copy.deepcopy(raw)
        next(c for c in r["controller"] if c["name"] == "LQG")["process_noise"] = q
        st = study_from_dict(r, STUDY)
        got[q] = stationary_rms(st, r, st.controllers[2], ["floor60.acc"])["floor60.acc"]
    assert list(got.values()) == pytest.approx([0.004628, 0.004430, 0.004624, 0.004942],
                                               rel=1e-3)
    assert min(got, key=got.get) == "3 kN"
