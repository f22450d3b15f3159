"""A swept entry of a controller's table whose key holds dots itself (the disturbance
``"ground.acc"`` of a ``process_noise`` table): the Kalman filter at the swept value equals
python-control's ``dlqe`` on the SDOF + TMD matrices built here (SI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.study.paths import study_with_values

control = pytest.importorskip("control")

ROOT = Path(__file__).resolve().parent.parent
IN = 0.0254
STUDY = f"""
model = "{ROOT / 'models' / 'sdof_tmd.toml'}"
hysteresis = false
nonlinear = false
duration = 2.0
dt = 0.02
sample_time = 0.02

[[excitation]]
kind = "ground"
record = "elcentro"

[[sensor]]
name = "a"
measures = "floor1.acc"
noise = 0.05

[[sensor]]
name = "s"
measures = "tmd.stroke"
noise = 1e-3

[[controller]]
name = "LQG"
kind = "lqg"
Q = [2000, 1, 1, 1]
R = 0.1
sensors = ["a", "s"]
process_noise = {{ "ground.acc" = 1.0 }}

[[sweep]]
path = "controller.LQG.process_noise.ground.acc"
values = [1.0, 3.0]
"""


def _dlqe_gain(process_rms):
    """The current-form gain M = P C^T (C P C^T + R)^-1 (SI, no load in the readings)."""
    ms, cs, ks, md, cd, kd = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-ks / ms, kd / ms, -cs / ms, cd / ms],
                  [ks / ms, -kd * (1 / md + 1 / ms), cs / ms, -cd * (1 / md + 1 / ms)]])
    G = np.array([[0], [0], [-1.0], [0]])
    E = sla.expm(np.block([[A, G], [np.zeros((1, 5))]]) * 0.02)
    C = np.vstack([A[2], [0, 1.0, 0, 0]])        # floor1's absolute acceleration, stroke
    Rv = np.diag([(0.05 * IN) ** 2, (1e-3 * IN) ** 2])
    _, P, _ = control.dlqe(E[:4, :4], E[:4, 4:], C, np.array([[(process_rms * IN) ** 2]]), Rv)
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + Rv)


def test_a_process_noise_entry_is_a_sweep_path(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(STUDY)
    study = rt.load_study(f)
    assert [a.values for a in study.sweep.axes] == [[1.0, 3.0]]
    for value in (1.0, 3.0):
        point = study_with_values(study, {"controller.LQG.process_noise.ground.acc": value})
        c = point.controller("LQG")
        rt.design(point.plant, c, point.options, point.excitations, nonlinear=False)
        M = c.parts()[0].gain
        ref = _dlqe_gain(value)
        np.testing.assert_allclose(M, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
