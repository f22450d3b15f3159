"""The generation mode on a state estimate: the estimator models the 2-quadrant drive.

The drive does not apply the command: it brakes the stroke velocity of the moment, so an
estimator that takes the command as the applied input drifts away from the state.  The
reference is the true state of the run (the estimate is not read by the law: the run is
the full-state generation run), and the estimate must tend to it as the sensors' noise
goes to zero.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.errors import InputError
from reatool.export.ccode import compile_shared, write_c
from reatool.numerics import compiler_available
from reatool.simulation import RunOptions

ROOT = Path(__file__).resolve().parents[1]

STUDY = """
name = "generation on an estimate"
model = "{model}"
hysteresis = false
nonlinear = false
duration = 20.0
dt = 0.01
sample_time = 0.01

[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"

[[sensor]]
name = "d"
measures = "floor1.disp"
noise = {noise_d}

[[sensor]]
name = "e"
measures = "tmd.angle"
noise = {noise_e}

[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1

[[controller]]
name = "GEN"
kind = "generation"
command = "5.65 kN*m"

[[controller]]
name = "GENK"
kind = "generation"
command = "5.65 kN*m"
sensors = ["d", "e"]
estimator = "kalman"
process_noise = 1.0
{extra}
"""


def _study(tmp_path: Path, scale: float = 1.0, extra: str = "") -> Path:
    f = tmp_path / f"gen_{scale:g}.toml"
    f.write_text(STUDY.format(model=(ROOT / "models/sdof_tmd_rea.toml").as_posix(),
                              noise_d=1e-3 * scale, noise_e=1e-2 * scale, extra=extra))
    return f


def _estimates(c, run, n_w: int) -> np.ndarray:
    """The controller's one-step predictions x(k+1|k) along the run (the sensors read
    the run's states: linear plant, no direct terms, the run's noise stream)."""
    z = c.initial_state()
    out = []
    for k in range(len(run.t)):
        _, z = c.law(run.x[k], np.zeros(n_w), z, run.t[k])
        out.append(np.asarray(z[:4], float).copy())
    return np.array(out)


def test_safety_monitor_on_an_estimate_is_refused(tmp_path):
    f = _study(tmp_path, extra='safety = { output = "floor1.disp", limit = 1.5, '
                              'controller = "LQ" }')
    with pytest.raises(InputError) as exc:
        rt.load_study(f)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "controller.GENK.safety" in msg and f.name in msg
    assert "the estimator's model does not know" in msg


def test_estimate_tracks_the_generation_run(tmp_path):
    errors = []
    for scale in (1.0, 0.01):
        st = rt.load_study(_study(tmp_path, scale))
        c = {k.name: k for k in st.controllers}
        keys = dict(duration=20.0, dt=0.01, sample_time=0.01, nonlinear=False)
        full = rt.simulate(st.plant, c["GEN"], st.excitations, **keys)
        run = rt.simulate(st.plant, c["GENK"], st.excitations, **keys)
        # the law does not read the estimate: the run is the full-state run (but for the
        # first sample, where the full-state command is zero at rest)
        a, b = full.output("floor1.disp"), run.output("floor1.disp")
        assert np.max(np.abs(a - b)) <= 1e-6 * np.max(np.abs(a))
        xe = _estimates(c["GENK"], run, st.plant.n_w)
        peak = np.max(np.abs(run.x), axis=0)
        errors.append(np.max(np.abs(xe[:-1] - run.x[1:]), axis=0) / peak)
    nominal, small = errors
    # floor displacement, stroke, floor velocity (the locked stroke's tiny velocity is
    # driven within the sample by the unmodelled wind): with the command taken as the
    # applied input the estimate of the displacement is off by 2.6 times its peak
    assert nominal[0] < 0.08 and nominal[2] < 0.3
    assert small[0] < 2e-3 and small[1] < 0.03 and small[2] < 0.03
    assert np.all(small[:3] < nominal[:3] / 3)


def test_estimator_model_holds_the_drive_brake(tmp_path):
    st = rt.load_study(_study(tmp_path))
    c = {k.name: k for k in st.controllers}["GENK"]
    rt.design(st.plant, c, sample_time=0.01, dt=0.01, nonlinear=False)
    lin = rt.mechanical(rt.linearize(st.plant))
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float)
    sv = lin.output_index("tmd.stroke_velocity")
    Csv = np.asarray(lin.C, float)[sv]
    g = abs(float(Csv @ B[:, 0]))
    # the drive within its band: torque = -(stroke velocity) / (2 g dt), the brake that
    # stops the stroke in two steps
    Ab = A - np.outer(B[:, 0], Csv) / (2 * g * 0.01)
    Ad = sla.expm(Ab * 0.01)
    got = c.design_.model.A
    assert np.max(np.abs(got - Ad)) <= 1e-10 * np.max(np.abs(Ad))
    # its fastest mode: the stroke velocity braked at the rate 1 / (2 dt)
    rate = np.min(np.log(np.abs(np.linalg.eigvals(Ad)))) / 0.01
    assert rate == pytest.approx(-50.0, rel=2e-3)


@pytest.mark.skipif(not compiler_available(), reason="no C compiler")
def test_c_step_holds_the_drive_model(tmp_path):
    """The exported C step (from the readings) computes the braked estimator as the
    Python sample law does: commands and estimator states along readings of a run."""
    st = rt.load_study(_study(tmp_path))
    c = {k.name: k for k in st.controllers}["GENK"]
    opts = RunOptions(duration=5.0, dt=0.01, sample_time=0.01)
    run = rt.simulate(st.plant, c, st.excitations, opts, nonlinear=False)
    # readings of the run's states at the samples (no direct terms), with noise
    sa = c.sensor_array
    rng = np.random.default_rng(1)
    Y = (run.x @ sa.C.T) + rng.normal(0.0, 1.0, (len(run.t), sa.n_sensors)) * np.sqrt(
        sa.noise_variances)
    e = write_c(st.plant, c, tmp_path, options=opts, nonlinear=False)
    lib = ctypes.CDLL(str(compile_shared(e, tmp_path / "lib.so")))
    D = ctypes.POINTER(ctypes.c_double)
    step = getattr(lib, f"{e.name}_step")
    step.argtypes = [D, D, D]
    z = np.zeros(e.sizes["NZ"])
    assert getattr(lib, f"{e.name}_init")(z.ctypes.data_as(D)) == 0
    zp = c.reading_state()
    u = np.zeros(st.plant.n_u)
    nw = st.plant.n_w
    worst = 0.0
    for k, y in enumerate(Y):
        y = np.ascontiguousarray(y)
        assert step(y.ctypes.data_as(D), z.ctypes.data_as(D), u.ctypes.data_as(D)) == 0
        up, zp = c.reading_law(y, zp, np.zeros(nw), run.t[k])
        assert np.max(np.abs(u - up)) <= 1e-12 * max(1.0, float(np.max(np.abs(up))))
        worst = max(worst, float(np.max(np.abs(z - zp) / (np.abs(zp) + 1e-300))))
    assert worst <= 1e-9
    # the held-input register is the drive's input (a brake of a few N*m), not the
    # command of 5.65 kN*m
    assert 0 < np.max(np.abs(zp[4:])) < 100.0
