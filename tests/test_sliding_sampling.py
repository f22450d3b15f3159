"""Sliding mode a user can run: the boundary layer is a velocity, the
"offset" reading of eq. 6.70-6.73, and design-time warnings about the sample time.

Anchors: the regular form written here (a state along the input direction B/|B| at speed
v has σ = v); the runs themselves (a design warned about diverges, one not warned about
does not); π/Ts.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reatool.cli import main
from reatool.control.registry import make_controller
from reatool.dynamics import build_plant
from reatool.errors import ComputationError
from reatool.model import load_model
from reatool.simulation import design_context
from reatool.study import load_study, run_study, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "models" / "sdof_tmd.toml")
INCH = 0.0254


def _study(tmp_path, controllers, **over):
    d = {"model": MODEL, "hysteresis": False, "nonlinear": False, "duration": 10.0,
         "dt": 0.01, "sample_time": 0.1,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": controllers}
    d.update(over)
    return study_from_dict(d, tmp_path / "s.toml")


def test_sigma_is_a_velocity_and_so_is_the_boundary_layer(tmp_path):
    sm = {"name": "SM", "kind": "sliding", "poles": [-1, -2, -3], "boundary_layer": 0.5}
    st = _study(tmp_path, [sm, dict(sm, name="SM2", boundary_layer="1.27 cm/s")])
    a, b = st.controllers
    assert a.boundary_layer[0] == pytest.approx(0.5 * INCH, rel=1e-12)  # in/s: the model's
    assert b.boundary_layer[0] == pytest.approx(0.0127, rel=1e-12)
    (ra, rb) = run_study(st)
    np.testing.assert_allclose(ra.result.x, rb.result.x, rtol=1e-12, atol=1e-15)
    # a state along the input direction at speed v (m/s) has σ = ±v (the sign of the
    # regular form's basis)
    B = a.B.ravel()
    for v in (0.3, -2.0):
        assert abs(float(a.sigma(B / np.linalg.norm(B) * v)[0])) == pytest.approx(abs(v),
                                                                                rel=1e-12)


def test_offset_reading_is_the_equivalent_control_plus_a_switch(tmp_path):
    sm = {"name": "SM", "kind": "sliding", "poles": [-1, -2, -3], "gains": "offset",
          "gain_margin": 1.2}
    st = _study(tmp_path, [sm])
    c = st.controllers[0]
    c.design(design_context(st.plant, st.options))
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = rng.normal(size=4) * 0.01
        sig = c.S @ x
        u_eq = -np.linalg.solve(c.S @ c.B, c.S @ c.A @ x)
        sw = -(0.2 * np.sign(sig) * (np.abs(c.S @ c.A) @ np.abs(x)))
        expected = u_eq + np.linalg.solve(c.S @ c.B, sw)
        np.testing.assert_allclose(c.law(x, None, None, 0.0)[0], expected, rtol=1e-12)
        # the reaching condition of eq. 6.72-6.73 on the nominal plant
        assert c.reaching_condition(x)[0] < 0


@pytest.mark.parametrize("poles, sample_time, words", [
    ([-1012, -2, -3], 0.01, ["faster than pi/Ts = 314.2 /s", "diverges"]),
    ([-5, -2, -3], 0.1, ["diverges"]),
    ([-1, -2, -3], 0.1, []),
])
def test_design_time_warnings_and_what_the_run_does(tmp_path, poles, sample_time, words):
    sm = {"name": "SM", "kind": "sliding", "poles": poles}
    st = _study(tmp_path, [sm], sample_time=sample_time, duration=5.0)
    try:
        run_study(st)
        diverged = False
    except ComputationError:
        diverged = True
    c = st.controllers[0]
    assert len(c.warnings) == len(words)
    for w, text in zip(c.warnings, words, strict=True):
        assert text in w
    # warned: the run diverges; not warned: it runs
    assert diverged == bool(words)


def test_run_and_design_print_the_warnings(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("\n".join([f'model = "{MODEL}"', "hysteresis = false", "nonlinear = false",
                            "duration = 1.0", "dt = 0.01", "sample_time = 0.1",
                            "[[excitation]]", 'kind = "wind"', "amplitude = 0.0",
                            'frequency = "1 rad/s"', "[[controller]]", 'name = "SM"',
                            'kind = "sliding"', "poles = [-5, -2, -3]", "force_limit = 15"])
                 + "\n")
    out = subprocess.run([sys.executable, "-m", "reatool", "run", str(p), "--json",
                          "--no-plots", "--out", str(tmp_path / "o")], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr  # no wind: at rest, nothing to diverge
    warnings = json.loads(out.stdout)["warnings"]
    assert any(w.startswith("controller 'SM': the sampled loop") for w in warnings)
    assert "reatool run: warning: controller 'SM': the sampled loop" in out.stderr
    rc = main(["design", MODEL, "--controller", "sliding", "--poles=-5,-2,-3", "--hold",
               "0.1", "--json"])
    assert rc == 0


def test_design_hold_is_for_continuous_designs(capsys):
    assert main(["design", MODEL, "--controller", "lqr", "--Q", "2000,1,1,1", "--R", "0.1",
                 "--hold", "0.1"]) == 2
    assert "--hold" in capsys.readouterr().err


def test_sliding_kind_reads_gains():
    plant = build_plant(load_model(MODEL))
    c = make_controller({"name": "SM", "kind": "sliding", "poles": [-1, -2, -3],
                         "gains": "offset"}, plant)
    assert c.gains == "offset"


def test_the_offset_reading_reproduces_table_6_1_and_fig_6_8():
    """Seed Table 6.1 (15 kip limit) and Fig. 6.8 (208 / 64 kip without a limit)."""
    st = load_study(ROOT / "studies" / "ex6_1_sliding_offset.toml")
    runs = {r.name: r for r in run_study(st)}
    table = {"SM_PP": (0.9052, 0.3037, 34.1406, 11.9539),
             "SM_QM": (0.9246, 0.4291, 33.3344, 13.6624)}
    for name, ref in table.items():
        m = runs[name].metrics
        got = [m.value(k) / INCH for k in ("floor1.disp.peak", "floor1.disp.rms",
                                            "tmd.stroke.peak", "tmd.stroke.rms")]
        np.testing.assert_allclose(got, ref, rtol=3e-3)
    kip = 4448.2216152605
    force = {n: runs[n].metrics.value("tmd.force.peak") / kip for n in ("SM_PP_free",
                                                                        "SM_QM_free")}
    assert force == {"SM_PP_free": pytest.approx(208, rel=5e-3),
                     "SM_QM_free": pytest.approx(64, rel=5e-3)}
