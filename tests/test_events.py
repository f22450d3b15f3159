"""Study-file events: a model parameter changes at a sample instant during the run.

Anchors: the exact zero-order-hold recurrence of the SDOF + TMD written here from the
hand-assembled matrices (design.md: B, wind and ground inputs), switched to the damaged
story stiffness at the event; per-segment statistics recomputed from the time histories.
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
