"""Controllers exported as standalone C (reatool.export.ccode, .mpc_c), compiled with gcc
and called through ctypes sample by sample along Python closed-loop runs: the same
commands to 1e-12 relative (learning controllers: the same trajectory of weights), MPC
within its solver's tolerance.

Cheap by default: every CasADi-written kind compiled into one library in one gcc call,
one MPC with a stroke limit (its soft QP) and generation only (successive
linearisation).  ``REATOOL_SLOW=1`` adds an MPC with a power limit and the 8-story MPC.
"""

from __future__ import annotations

import ctypes
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from reatool.export import compile_shared, write_c
from reatool.export.mpc_c import write_mpc_c
from reatool.simulation import ClosedLoop
from reatool.study import run_study, study_from_dict

ROOT = Path(__file__).resolve().parent.parent
LONG = os.environ.get("REATOOL_SLOW", "0") not in ("", "0")
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
D = ctypes.POINTER(ctypes.c_double)

Q = [2000, 1, 1, 1]
CONTROLLERS = [
    {"name": "P", "kind": "proportional", "output": "floor1.disp", "gain": 15},
    {"name": "FF", "kind": "feedforward", "gain": 0.12},
    {"name": "SF", "kind": "state-feedback", "gain": [-15.0, 0.0, 0.0, 0.0],
     "force_limit": 20.0},
    {"name": "LQ", "kind": "lqr", "Q": Q, "R": 0.1, "force_limit": 20.0},
    {"name": "SM", "kind": "sliding", "method": "quadratic", "Q": Q, "force_limit": 20.0,
     "boundary_layer": 0.05},
    {"name": "SMsign", "kind": "sliding", "poles": [-1, -2, -3], "force_limit": 20.0},
    {"name": "GEN", "kind": "generation", "command": 20.0,
     "safety": {"output": "floor1.disp", "limit": 0.8, "controller": "LQ"}},
    {"name": "NN", "kind": "neural", "inputs": ["floor1.disp"], "input_scale": 0.05,
     "output_gain": 15.0, "learning_rate": 1.0, "gradient": "sign"},
    {"name": "NN-model", "kind": "neural", "inputs": ["floor1.disp"], "input_scale": 0.05,
     "output_gain": 15.0, "learning_rate": 1400.0, "gradient": "model",
     "initial_weights": "random", "seed": 3},
    {"name": "FZ", "kind": "fuzzy", "inputs": ["floor1.disp", "floor1.vel"],
     "training": {"controller": "P", "pairs": 30}, "width": 0.1, "learning_rate": 0.01,
     "momentum": 0.95, "adapt": ["output_centers", "input_centers", "widths"]},
]


def _study(controllers, model="sdof_tmd", duration=20.0, nonlinear=False, **extra):
    return study_from_dict({
        "model": str(ROOT / "models" / f"{model}.toml"), "hysteresis": False,
        "nonlinear": nonlinear, "duration": duration, "dt": 0.01, "sample_time": 0.1,
        "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
        "controller": controllers, **extra}, path=ROOT / "studies" / "export_test.toml")


class CLaw:
    """An exported controller in a shared library."""

    def __init__(self, lib, export):
        self.export, self.name, self.sizes = export, export.name, export.sizes
        self.step_f = getattr(lib, f"{self.name}_step")
        self.z = np.zeros(max(1, self.sizes["NZ"]))
        assert getattr(lib, f"{self.name}_init")(self.z.ctypes.data_as(D)) == 0
        self.drive_f = getattr(lib, f"{self.name}_drive", None)

    def step(self, x, d):
        x = np.ascontiguousarray(x, float)
        d = np.ascontiguousarray(d, float)
        u = np.zeros(self.sizes["NU"])
        flag = self.step_f(x.ctypes.data_as(D), d.ctypes.data_as(D),
                           self.z.ctypes.data_as(D), u.ctypes.data_as(D))
        return flag, u


def _replay(study, run, claw):
    """Python's commands and controller states along the run, and the C's."""
    c, pl = run.controller, study.plant
    loop = ClosedLoop(pl, c, study.options, nonlinear=study.nonlinear)
    W = loop.data(study.excitations)
    law = loop.law_function() if c.symbolic else None
    n_sub, n = study.options.n_sub, pl.n_measured
    z = np.asarray(c.initial_state(), float)
    rows = []
    for k in range(study.options.n_samples):
        x = run.result.x[k * n_sub]
        w = W[:pl.n_w, k]
        u_py, z = loop.command(law, x, w, z, k * study.options.Ts)
        flag, u_c = claw.step(x[:n], w)
        rows.append((u_py, u_c, z.copy(), claw.z[:c.n_state].copy(), flag,
                     run.result.u[k * n_sub]))
    return rows


@pytest.fixture(scope="module")
def symbolic(tmp_path_factory):
    out = tmp_path_factory.mktemp("c")
    study = _study(CONTROLLERS)
    runs = run_study(study)
    exports = [write_c(study.plant, r.controller, out, options=study.options,
                       nonlinear=study.nonlinear) for r in runs]
    lib = ctypes.CDLL(str(compile_shared(exports, out / "controllers.so")))
    return study, {r.name: (r, CLaw(lib, e)) for r, e in zip(runs, exports, strict=True)}


@pytest.mark.parametrize("name", [c["name"] for c in CONTROLLERS])
def test_c_law_gives_the_python_commands(symbolic, name):
    study, laws = symbolic
    run, claw = laws[name]
    rows = _replay(study, run, claw)
    U_py = np.array([r[0] for r in rows])
    U_c = np.array([r[1] for r in rows])
    scale = np.abs(U_py).max()
    assert scale > 0
    assert all(r[4] == 0 for r in rows)
    np.testing.assert_allclose(U_c, U_py, rtol=0, atol=1e-12 * scale)
    if run.controller.n_state:  # the learning state (weights, previous samples)
        Z_py = np.array([r[2] for r in rows])
        Z_c = np.array([r[3] for r in rows])
        np.testing.assert_allclose(Z_c, Z_py, rtol=0, atol=1e-12 * np.abs(Z_py).max())
        assert np.ptp(Z_py[:, 0]) > 0  # the weights do move
    if name != "GEN":  # what the engine applied (ideal actuator, no delay) is the command
        np.testing.assert_allclose(np.array([r[5] for r in rows]), U_py, rtol=1e-12,
                                   atol=1e-12 * scale)
    else:  # the drive rule: the command's sign from the stroke velocity of the moment
        c = run.controller
        x = run.result.x[37 * study.options.n_sub][:study.plant.n_measured]
        u = np.array([rows[37][0][0]])
        ua = np.zeros(1)
        x_c = np.ascontiguousarray(x)
        claw.drive_f(u.ctypes.data_as(D), x_c.ctypes.data_as(D), ua.ctypes.data_as(D))
        np.testing.assert_allclose(ua, np.array(c.actuation(u, x)).ravel(), rtol=1e-12)


def test_standalone_program(symbolic, tmp_path):
    """The README's use: a C program that includes NAME.h, calls NAME_init and NAME_step
    (d and z NULL for the LQR), built with gcc and libm only."""
    import subprocess

    study, laws = symbolic
    run, claw = laws["LQ"]
    src = Path(claw.export.c_path)
    (tmp_path / "main.c").write_text("""
#include <stdio.h>
#include "LQ.h"
int main(void) {
  double x[LQ_NX] = {0.01, -0.02, 0.03, 0.5}, u[LQ_NU];
  if (LQ_init(NULL) || LQ_step(x, NULL, NULL, u)) return 1;
  printf("%s %s %.17g\\n", LQ_x_names[LQ_X_TMD_V], LQ_u_names[0], u[LQ_U_TMD_FORCE]);
  return 0;
}
""")
    exe = tmp_path / "lq"
    subprocess.run(["gcc", "-O2", f"-I{src.parent}", str(tmp_path / "main.c"), str(src),
                    "-o", str(exe), "-lm"], check=True, capture_output=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    state, inp, value = out.split()
    c = run.controller
    want = np.clip(-c.K @ np.array([0.01, -0.02, 0.03, 0.5]), -c.force_limit, c.force_limit)
    assert (state, inp) == ("tmd.v", "tmd.force")
    assert float(value) == pytest.approx(float(want[0]), rel=1e-14)
    assert claw.sizes == {"NX": 4, "ND": 2, "NZ": 0, "NU": 1}
    fz = laws["FZ"]
    assert fz[1].sizes["NZ"] == fz[0].controller.n_state > 0


def _mpc_check(study, out, name, rel=1e-4):
    runs = run_study(study, controllers=[name])
    # a fresh design for the export (its QP solver as set up, before any solve)
    c = study.controller(name)
    e = write_mpc_c(study.plant, c, out, options=study.options)
    lib = ctypes.CDLL(str(compile_shared(e, out / f"{name}.so")))
    claw = CLaw(lib, e)
    rows = _replay(study, runs[0], claw)
    U_py = np.array([r[0] for r in rows])
    U_c = np.array([r[1] for r in rows])
    umax = c.problem.u_max.max()
    assert np.abs(U_c - U_py).max() <= rel * umax
    fallbacks_c = sum(r[4] == 1 for r in rows)
    assert fallbacks_c == runs[0].controller.stats["fallbacks"]
    return c, U_py


def test_mpc_c_within_solver_tolerance(tmp_path):
    mpc = {"name": "MPC", "kind": "mpc", "horizon": 20, "Q": Q, "R": 0.1,
           "force_limit": 20.0, "stroke_limit": 20.0, "generation_only": True}
    study = _study([mpc], duration=30.0)
    c, U = _mpc_check(study, tmp_path, "MPC")
    assert c.backend.stats["soft_solves"] > 0  # the soft QP was needed and exported
    assert np.abs(U).max() > 0.5 * c.problem.u_max.max()


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="REATOOL_SLOW=1")
def test_mpc_c_power_limit_and_eight_story(tmp_path):
    mpc = {"name": "MPC", "kind": "mpc", "horizon": 20, "Q": Q, "R": 0.1,
           "force_limit": 20.0, "power_limit": "5 kW"}
    _mpc_check(_study([mpc]), tmp_path, "MPC")
    q = {"default": 1.0, **{f"floor{i}.z": 1e6 for i in range(1, 9)}}
    mpc8 = {"name": "MPC8", "kind": "mpc", "horizon": 50, "Q": q, "R": 1e-3,
            "force_limit": 100.0}
    st = study_from_dict({
        "model": str(ROOT / "models" / "fixed8_tmd.toml"), "nonlinear": False,
        "duration": 20.0, "dt": 0.01, "sample_time": 0.1,
        "excitation": [{"kind": "wind", "amplitude": 43.37, "frequency": "1 rad/s",
                        "profile": "linear"}], "controller": [mpc8]},
        path=ROOT / "studies" / "export_test.toml")
    _mpc_check(st, tmp_path, "MPC8")


def test_mpc_runs_repeat_from_a_reset_in_python_and_c(tmp_path):
    """Adaptive rho changes the solver's step size during a run; a reset (Python) and
    NAME_init (C) restore the setup's, so a second run of the same designed controller
    solves the same QPs in the same iterations: the same commands, bit for bit (before,
    the second run started from the first run's last rho and its commands differed)."""
    mpc = {"name": "MPC", "kind": "mpc", "horizon": 20, "Q": Q, "R": 0.1,
           "force_limit": 20.0, "stroke_limit": 20.0, "generation_only": True}
    study = _study([mpc], duration=30.0)
    run = run_study(study)[0]
    c = run.controller
    first = list(c.stats["iterations"])
    loop = ClosedLoop(study.plant, c, study.options, nonlinear=study.nonlinear)
    again = loop.run(study.excitations)
    assert list(c.stats["iterations"]) == first
    np.testing.assert_array_equal(again.u, run.result.u)
    # the C: two passes from NAME_init over the same states give the same commands
    fresh = study.controller("MPC")
    e = write_mpc_c(study.plant, fresh, tmp_path, options=study.options)
    lib = ctypes.CDLL(str(compile_shared(e, tmp_path / "MPC.so")))
    claw = CLaw(lib, e)
    passes = []
    for _ in range(2):
        assert lib.MPC_init(claw.z.ctypes.data_as(D)) == 0
        passes.append(np.array([r[1] for r in _replay(study, run, claw)]))
    np.testing.assert_array_equal(passes[0], passes[1])
