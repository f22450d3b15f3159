"""Sensitivities that say when they do not apply.

Anchors: runs of the study at a parameter and at it times (1 ± h), from the simulator
(not the sensitivity module): a sliding-mode law without a boundary layer gives a metric
that jumps (no derivative), with a boundary layer one whose central difference the AD
derivative matches.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reatool.analysis.sensitivity import sensitivities
from reatool.control.sliding import SlidingController
from reatool.errors import InputError
from reatool.simulation import ClosedLoop, design
from reatool.study import study_from_dict

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "models" / "sdof_tmd.toml")


def _study(tmp_path, controllers, **over):
    d = {"model": MODEL, "hysteresis": False, "nonlinear": False, "duration": 20.0,
         "dt": 0.01, "sample_time": 0.1,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": controllers}
    d.update(over)
    return study_from_dict(d, tmp_path / "s.toml")


def _rms(study, k_factor: float, phi=None) -> float:
    """floor1.drift RMS of the Q-M sliding run with the story stiffness scaled, the
    design held fixed (as the sensitivity holds a sliding design)."""
    plant = study.plant
    c = SlidingController("quadratic", Q=study.controllers[0].Q, boundary_layer=phi,
                          name="SM")
    design(plant, c, study.options, study.excitations, nonlinear=False)
    p = plant.p0.copy()
    p[plant.param_index("story.floor1.stiffness")] *= k_factor
    loop = ClosedLoop(plant, c, study.options, nonlinear=False, p=p)
    y = loop.run(study.excitations).output("floor1.drift")
    return float(np.sqrt(np.mean(y ** 2)))


def _rms_scan(study, factors: np.ndarray) -> np.ndarray:
    """floor1.drift RMS of the sliding run (design fixed) at k·factor, all factors in one
    mapped call of the run Function (RK4: p enters the dynamics)."""
    plant = study.plant
    c = SlidingController("quadratic", Q=study.controllers[0].Q, name="SM")
    design(plant, c, study.options, study.excitations, nonlinear=False)
    loop = ClosedLoop(plant, c, study.options)
    F = loop.function(loop.data(study.excitations))
    P = np.repeat(plant.p0[:, None], factors.size, axis=1)
    P[plant.param_index("story.floor1.stiffness")] *= factors
    _, O = F.map(factors.size)(P, np.zeros((0, factors.size)))
    O = np.array(O)
    no, iy = O.shape[1] // factors.size, plant.output_index("floor1.drift")
    return np.array([np.sqrt(np.mean(np.asarray(loop.output_history(
        O[:, j * no:(j + 1) * no], iy)) ** 2)) for j in range(factors.size)])


def test_a_switching_law_has_no_derivative_and_says_so(tmp_path):
    sm = {"name": "SM", "kind": "sliding", "method": "quadratic", "Q": [2000, 1, 1, 1]}
    lq = {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1}
    st = _study(tmp_path, [sm, lq], method="rk4")
    # the metric jumps: over 400 steps of 2.5e-5 in k, the largest change is a hundred
    # times the typical one (a switch that flips sides)
    J = _rms_scan(st, 1 + np.arange(400) * 2.5e-5)
    dJ = np.abs(np.diff(J))
    assert dJ.max() > 100 * np.median(dJ) and dJ.max() > 1e-3 * J[0]
    runs = sensitivities(st, ["story.floor1.stiffness"], ["floor1.drift.rms"])
    assert [(r.controller, r.validity) for r in runs] == [("SM", "unavailable"),
                                                         ("LQ", "derivative")]
    sm_run = runs[0]
    assert sm_run.value is None and sm_run.gradient == {"story.floor1.stiffness": None}
    assert "boundary_layer" in sm_run.notes[0]
    assert sm_run.as_json()["validity"] == "unavailable"
    # only switching controllers asked: refused with the reason
    with pytest.raises(InputError, match="switches discontinuously"):
        sensitivities(st, ["story.floor1.stiffness"], ["floor1.drift.rms"],
                      controllers=["SM"])


def test_with_a_boundary_layer_the_derivative_is_the_slope(tmp_path):
    phi = 0.5  # m/s (a layer much thinner than the motion over a sample chatters)
    sm = {"name": "SM", "kind": "sliding", "method": "quadratic", "Q": [2000, 1, 1, 1],
          "boundary_layer": f"{phi} m/s"}
    st = _study(tmp_path, [sm])
    (r,) = sensitivities(st, ["story.floor1.stiffness"], ["floor1.drift.rms"])
    assert r.validity == "derivative" and r.value is not None
    h = 1e-4
    k = st.plant.p0[st.plant.param_index("story.floor1.stiffness")]
    fd = (_rms(st, 1 + h, phi) - _rms(st, 1 - h, phi)) / (2 * h * k)
    assert r.gradient["story.floor1.stiffness"] == pytest.approx(fd, rel=1e-3)


def test_mpc_is_reported_not_skipped(tmp_path):
    lq = {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1}
    mpc = {"name": "MPC", "kind": "mpc", "Q": [2000, 1, 1, 1], "R": 0.1, "horizon": 5,
           "force_limit": 20.0}
    st = _study(tmp_path, [lq, mpc], duration=2.0)
    runs = sensitivities(st, ["story.floor1.mass"], ["floor1.disp.rms", "tmd.stroke.rms"])
    assert [(r.controller, r.metric, r.validity) for r in runs] == [
        ("LQ", "floor1.disp.rms", "derivative"), ("LQ", "tmd.stroke.rms", "derivative"),
        ("MPC", "floor1.disp.rms", "unavailable"), ("MPC", "tmd.stroke.rms", "unavailable")]
    assert "sweep the parameter" in runs[2].notes[0]


def test_cli_reports_the_unavailable_controller(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("\n".join([f'model = "{MODEL}"', "hysteresis = false", "nonlinear = false",
                            "duration = 5.0", "dt = 0.01", "sample_time = 0.1",
                            "[[excitation]]", 'kind = "wind"', "amplitude = 9.75",
                            'frequency = "1 rad/s"',
                            "[[controller]]", 'name = "LQ"', 'kind = "lqr"',
                            "Q = [2000, 1, 1, 1]", "R = 0.1",
                            "[[controller]]", 'name = "GEN"', 'kind = "generation"',
                            "command = 2.0"]) + "\n")
    base = [sys.executable, "-m", "reatool", "sensitivity", str(p), "--wrt",
            "damper.tmd.mass", "--metric", "floor1.disp.rms", "--no-plots"]
    out = subprocess.run(base + ["--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    runs = json.loads(out.stdout)["runs"]
    assert [(r["controller"], r.get("validity", "derivative")) for r in runs] == [
        ("LQ", "derivative"), ("GEN", "unavailable")]
    assert runs[1]["value"] is None and "actuator model" in runs[1]["notes"][0]
    text = subprocess.run(base, capture_output=True, text=True)
    assert text.returncode == 0 and "GEN  floor1.disp.rms: not available" in text.stdout
