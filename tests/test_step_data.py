"""The disturbance the matrix-form engines read, cut to a batch's longest column: a
ground record's values at each step's start, middle and end against numpy's linear
interpolation of its samples."""

from __future__ import annotations

import numpy as np
from conftest import MODELS_DIR

import reatool as rt
from reatool.simulation.disturbance import step_data
from reatool.simulation.options import RunOptions


def test_step_data_of_the_first_samples_only_is_the_record_there():
    plant = rt.build_plant(rt.load_model(MODELS_DIR / "sdof_tmd.toml"), hysteresis=False)
    quake = rt.load_record("elcentro")
    opt = RunOptions(8.0, 0.005, 0.02)  # 400 samples of 4 steps
    quakes = [quake, quake.scaled(2.0)]
    W3, active = step_data([[q] for q in quakes], plant, opt, n_samples=37)
    assert W3.shape == (2, 37 * 4, 3 * active.size) and active.size == 1
    t = np.arange(37 * 4) * 0.005
    for c, q in enumerate(quakes):
        tk, ak = q.knots
        for m, frac in enumerate((0.0, 0.5, 1.0)):  # start, middle, end of each step
            ref = np.interp(t + frac * 0.005, tk, ak)
            np.testing.assert_allclose(W3[c, :, m], ref, rtol=1e-13,
                                       atol=1e-13 * np.abs(ak).max())
    full, _ = step_data([[quake]], plant, opt)
    assert full.shape == (1, 400 * 4, 3)
