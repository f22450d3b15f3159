"""Study-file events: a model parameter changes, an actuator stops or a sensor sticks at a
sample instant during the run.

Anchors: the exact zero-order-hold recurrence of the SDOF + TMD written here from the
hand-assembled matrices (B, wind and ground inputs), switched to the damaged
story stiffness, to a zero input or to a held measurement at the event; per-segment
statistics recomputed from the time histories.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool.errors import InputError
from reatool.report.plots import event_times, plot_displacement
from reatool.report.tables import segments_table
from reatool.study import load_study, run_study, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "models" / "sdof_tmd.toml")
KIP, INCH = 4448.2216152605, 0.0254
MS, CS, KS, MD, CD, KD = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73   # kip, in, s


def study_dict(**over) -> dict:
    d = {"model": MODEL, "hysteresis": False, "nonlinear": False, "duration": 20.0,
         "dt": 0.01, "sample_time": 0.1,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": [{"name": "passive", "kind": "passive"}],
         "event": [{"time": 8.0, "path": "story.floor1.stiffness", "factor": 0.75}]}
    d.update(over)
    return d


def _matrices(ks):
    """SDOF + TMD, states [zs, zd, zs', zd'] (zd relative to the structure), file units."""
    M = np.array([[MS, 0.0], [MD, MD]])
    C = np.array([[CS, -CD], [0.0, CD]])
    K = np.array([[ks, -KD], [0.0, KD]])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    H = np.concatenate([np.zeros(2), Mi @ np.array([1.0, 0.0])])[:, None]
    return A, H


def _exact_run(duration, dt, t_event, factor):
    """The exact step with the wind quadratic over each step (start, middle, end)."""
    def wind(t):
        return 9.75 * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t)
                       + 4 * np.sin(4 * t))

    def step_matrices(ks):
        A, H = _matrices(ks)
        # augmented [x, c0, c1, c2] with w(τ) = c0 + c1 τ + c2 τ²
        M = np.zeros((7, 7))
        M[:4, :4], M[:4, 4:5] = A, H
        M[4, 5], M[5, 6] = 1.0, 2.0
        E = sla.expm(M * dt)
        return E[:4, :4], E[:4, 4:]

    n = round(duration / dt)
    ke = round(t_event / dt)
    x = np.zeros(4)
    xs = np.empty((n, 4))
    Phi, G = step_matrices(KS)
    for k in range(n):
        if k == ke:
            Phi, G = step_matrices(KS * factor)
        xs[k] = x
        t = k * dt
        wa, wm, wb = wind(t), wind(t + dt / 2), wind(t + dt)
        c = np.array([wa, (-3 * wa + 4 * wm - wb) / dt, (2 * wa - 4 * wm + 2 * wb) / dt ** 2])
        x = Phi @ x + G @ c
    return xs


def test_an_event_run_equals_the_exact_recurrence_of_the_changed_model(tmp_path):
    st = study_from_dict(study_dict(), tmp_path / "s.toml")
    (r,) = run_study(st)
    ref = _exact_run(20.0, 0.01, 8.0, 0.75)
    zs = r.result.state("floor1.z") / INCH
    np.testing.assert_allclose(zs, ref[:, 0], rtol=0, atol=1e-10 * np.abs(ref[:, 0]).max())
    # the model before the event is the nominal one (the recurrence without the event
    # agrees up to 8 s and not after)
    intact = _exact_run(20.0, 0.01, 8.0, 1.0)
    np.testing.assert_allclose(zs[:800], intact[:800, 0], atol=1e-10 * np.abs(ref).max())
    assert np.abs(zs[800:] - intact[800:, 0]).max() > 1e-3
    # the energy balance still closes over the joined run (its work counters carry over)
    assert abs(r.metrics.balance.residual) < 1e-8


def test_per_segment_statistics_and_json(tmp_path):
    p = tmp_path / "ev.toml"
    d = study_dict()
    text = "\n".join([f'model = "{MODEL}"', "hysteresis = false", "nonlinear = false",
                      "duration = 20.0", "dt = 0.01", "sample_time = 0.1",
                      "[[excitation]]", 'kind = "wind"', "amplitude = 9.75",
                      'frequency = "1 rad/s"', "[[controller]]", 'name = "passive"',
                      'kind = "passive"', "[[event]]", "time = 8.0",
                      'path = "story.1.stiffness"', "value = 78.0"])
    p.write_text(text + "\n")
    del d
    out = subprocess.run([sys.executable, "-m", "reatool", "run", str(p), "--json", "--no-plots",
                          "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    run = json.loads(out.stdout)["runs"][0]
    assert run["events"] == [{"time": 8.0, "path": "story.1.stiffness",
                              "value": pytest.approx(78.0 * KIP / INCH)}]
    hist = np.load(tmp_path / "o" / "passive.npz")
    y = hist["y"][:, list(hist["output_names"]).index("floor1.disp")]
    before, after = run["segments"]
    assert (before["start"], before["end"], after["start"], after["end"]) == (0, 8, 8, 20)
    assert before["outputs"]["floor1.disp"]["peak"] == pytest.approx(np.abs(y[:800]).max())
    assert after["outputs"]["floor1.disp"]["rms"] == pytest.approx(
        np.sqrt(np.mean(y[800:] ** 2)))
    # value = 78 kip/in is the factor 0.75 of 104: the same run
    ref = _exact_run(20.0, 0.01, 8.0, 0.75)
    assert np.abs(hist["x"][:, 0] / INCH - ref[:, 0]).max() < 1e-10 * np.abs(ref).max()


@pytest.mark.parametrize("event, key, words", [
    ({"time": 8.0, "path": "story.9.stiffness", "factor": 0.5}, "event[1].path",
     "unknown model parameter"),
    ({"time": 8.0, "path": "story.1.stiffness"}, "event[1]", "either factor or value"),
    ({"time": 8.0, "path": "story.1.stiffness", "factor": 0.5, "value": 3.0}, "event[1]",
     "either factor or value"),
    ({"time": 8.05, "path": "story.1.stiffness", "factor": 0.5}, "event[1].time",
     "sample instant"),
    ({"time": 30.0, "path": "story.1.stiffness", "factor": 0.5}, "event[1].time",
     "sample instant"),
    ({"time": 8.0, "path": "story.1.stiffness", "factor": -0.5}, "event[1].factor",
     "positive"),
    ({"time": 8.0, "path": "story.1.mass", "value": "1 m"}, "event[1].value", "dimension"),
    ({"time": 8.0, "path": "story.1.stiffness", "factor": 0.5, "at": 3}, "event[1].at",
     "unknown key"),
])
def test_bad_events_are_located(tmp_path, event, key, words):
    with pytest.raises(InputError) as exc:
        st = study_from_dict(study_dict(event=[event]), tmp_path / "s.toml")
        run_study(st)
    msg = str(exc.value)
    assert msg.startswith(f"{tmp_path / 's.toml'}: {key}") and words in msg, msg
    assert "\n" not in msg


def test_adaptation_study_applies_its_stiffness_loss():
    st = load_study(ROOT / "studies" / "adaptation_stiffness_loss.toml")
    assert [e.describe() for e in st.events] == [
        {"time": 50.0, "path": "story.floor1.stiffness", "factor": 0.75}]


# --- faults: an actuator that stops, a sensor that sticks ------------------------------
K_LQ = np.array([-128.0780, 1.8746, 37.5252, 5.8866])  # Ex. 5.1 (kip, in, s)


def _controlled_run(duration, dt, Ts, K, t_event, fault):
    """The exact ZOH recurrence with u = −K x_measured held over each sample (the force
    on the damper, its reaction on the structure: B = M⁻¹ [−1, 1]); from ``t_event`` on
    ``fault = "actuator"`` holds u = 0, ``fault = "sensor"`` holds the measured zs at its
    value at ``t_event``."""
    def wind(t):
        return 9.75 * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t)
                       + 4 * np.sin(4 * t))

    A, H = _matrices(KS)
    Mi = np.linalg.inv(np.array([[MS, 0.0], [MD, MD]]))
    B = np.concatenate([np.zeros(2), Mi @ np.array([-1.0, 1.0])])
    # augmented [x, u, c0, c1, c2]: u held, w(τ) = c0 + c1 τ + c2 τ²
    M = np.zeros((8, 8))
    M[:4, :4], M[:4, 4], M[:4, 5] = A, B, H[:, 0]
    M[5, 6], M[6, 7] = 1.0, 2.0
    E = sla.expm(M * dt)
    Phi, Gu, Gw = E[:4, :4], E[:4, 4], E[:4, 5:]
    n, n_sub, ke = round(duration / dt), round(Ts / dt), round(t_event / dt)
    x = np.zeros(4)
    xs = np.empty((n, 4))
    held = None
    u = 0.0
    for k in range(n):
        if k % n_sub == 0:
            xm = x.copy()
            if k >= ke and fault == "sensor":
                held = x[0] if held is None else held
                xm[0] = held
            u = 0.0 if (k >= ke and fault == "actuator") else -K @ xm
        xs[k] = x
        t = k * dt
        wa, wm, wb = wind(t), wind(t + dt / 2), wind(t + dt)
        c = np.array([wa, (-3 * wa + 4 * wm - wb) / dt, (2 * wa - 4 * wm + 2 * wb) / dt ** 2])
        x = Phi @ x + Gu * u + Gw @ c
    return xs


@pytest.mark.parametrize("fault, table", [
    ("actuator", {"time": 8.0, "actuator_fault": "tmd"}),
    ("sensor", {"time": 8.0, "sensor_fault": "floor1.z"}),
])
def test_a_fault_run_equals_the_exact_recurrence(tmp_path, fault, table):
    """Before the fault the loop is the nominal one; after it the damper is passive (or
    the controller reads a stuck sensor): the run equals the recurrence switched at the
    fault, to 1e-10 (linear, exact ZOH)."""
    sf = {"name": "SF", "kind": "state-feedback", "gain": K_LQ.tolist()}
    st = study_from_dict(study_dict(controller=[sf], event=[table]), tmp_path / "s.toml")
    (r,) = run_study(st)
    ref = _controlled_run(20.0, 0.01, 0.1, K_LQ, 8.0, fault)
    for j, name in enumerate(["floor1.z", "tmd.z", "floor1.v", "tmd.v"]):
        got = r.result.state(name) / INCH
        np.testing.assert_allclose(got, ref[:, j], rtol=0, atol=1e-10 * np.abs(ref[:, j]).max())
    # the fault changed the run (the recurrence without it differs after 8 s)
    intact = _controlled_run(20.0, 0.01, 0.1, K_LQ, 1e9, fault)
    assert np.abs(ref[800:, 0] - intact[800:, 0]).max() > 1e-2 * np.abs(intact[:, 0]).max()
    u = r.result.u[:, 0]
    if fault == "actuator":
        assert not u[800:].any() and np.abs(u[:800]).max() > 0
    assert r.result.info["events"] == [dict(table)]
    assert abs(r.metrics.balance.residual) < 1e-8


def test_faults_and_a_model_change_together(tmp_path):
    """A stiffness loss at 8 s and the actuator's failure at 12 s: the passive run of the
    damaged building from 12 s (the recurrence with the damaged stiffness from 8 s and
    u = 0 from 12 s is the passive recurrence there: compare with the passive study)."""
    sf = {"name": "SF", "kind": "state-feedback", "gain": K_LQ.tolist()}
    ev = [{"time": 8.0, "path": "story.floor1.stiffness", "factor": 0.75},
          {"time": 12.0, "actuator_fault": "tmd"}]
    (r,) = run_study(study_from_dict(study_dict(controller=[sf], event=ev), tmp_path / "a"))
    assert [e.get("path", e.get("actuator_fault")) for e in r.result.info["events"]] == [
        "story.floor1.stiffness", "tmd"]
    assert [(s["start"], s["end"]) for s in r.result.info["segments"]] == [
        (0, 8), (8, 12), (12, 20)]
    assert not r.result.u[1200:].any()
    assert abs(r.metrics.balance.residual) < 1e-8


@pytest.mark.parametrize("event, key, words", [
    ({"time": 8.0, "actuator_fault": "nope"}, "event[1].actuator_fault", "no damper"),
    ({"time": 8.0, "sensor_fault": "floor1.bw"}, "event[1].sensor_fault", "measured state"),
    ({"time": 8.0, "actuator_fault": "tmd", "path": "story.1.stiffness", "factor": 0.5},
     "event[1]", "give one of"),
    ({"time": 8.05, "sensor_fault": "floor1.z"}, "event[1].time", "sample instant"),
])
def test_bad_fault_events_are_located(tmp_path, event, key, words):
    with pytest.raises(InputError) as exc:
        run_study(study_from_dict(study_dict(event=[event]), tmp_path / "s.toml"))
    msg = str(exc.value)
    assert msg.startswith(f"{tmp_path / 's.toml'}: {key}") and words in msg, msg


def test_the_run_output_marks_the_events(tmp_path):
    sf = {"name": "SF", "kind": "state-feedback", "gain": K_LQ.tolist()}
    st = study_from_dict(study_dict(controller=[sf], event=[
        {"time": 8.0, "sensor_fault": "floor1.z"}, {"time": 12.0, "actuator_fault": "tmd"}]),
        tmp_path / "s.toml")
    runs = run_study(st)
    assert event_times(runs) == [8.0, 12.0]
    fig = plot_displacement(runs, st.plant, st.display_units)
    lines = [ln for ln in fig.axes[0].lines if ln.get_linestyle() == ":"]
    assert sorted(ln.get_xdata()[0] for ln in lines) == [8.0, 12.0]
    text = segments_table(st, runs)
    assert "sensor floor1.z held at 8 s" in text and "actuator of tmd off at 12 s" in text


def test_faults_study_reads_its_events():
    st = load_study(ROOT / "studies" / "faults_sdof.toml")
    assert [e.describe() for e in st.events] == [
        {"time": 40.0, "sensor_fault": "floor1.z"}, {"time": 70.0, "actuator_fault": "tmd"}]
