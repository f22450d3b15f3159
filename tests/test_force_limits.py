"""Force limits in force units through the ball screw, per damper, and 0 = off.

Anchors: the screw's ratio n = 2π/pitch and the back-driving efficiency written here (the
machine torque at which the screw transmits F is η_b F / n); a passive run; a sweep whose
first point is 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from reatool.errors import InputError
from reatool.study import run_study, study_from_dict
from reatool.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
REA = str(ROOT / "models" / "sdof_tmd_rea.toml")
KIP, INCH = 4448.2216152605, 0.0254

MIXED = """
name = "mixed inputs"
units = { length = "m", force = "kN", time = "s" }
[[story]]
mass = 200.0
damping = 20.0
stiffness = 2.0e4
[[story]]
mass = 200.0
damping = 20.0
stiffness = 2.0e4
[[damper]]
name = "low"
host = "floor1"
mass = 5.0
damping = 0.5
stiffness = 400.0
[[damper]]
name = "top"
host = "floor2"
mass = 8.0
damping = 0.5
stiffness = 600.0
[damper.actuator]
inertia = "0.05 kg*m^2"
screw_pitch = "20 mm"
screw_efficiency = 0.9
backdrive_efficiency = 0.8
"""


def _study(tmp_path, model, controllers, **over):
    d = {"model": str(model), "hysteresis": False, "duration": 20.0, "dt": 0.01,
         "sample_time": 0.01,
         "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
         "controller": controllers}
    d.update(over)
    return study_from_dict(d, tmp_path / "s.toml")


@pytest.mark.parametrize("efficiency", [1.0, 0.9])
def test_a_force_limit_on_a_torque_damper_caps_the_force(tmp_path, efficiency):
    mp = tmp_path / "m.toml"
    mp.write_text(Path(REA).read_text().replace("screw_efficiency = 1.0",
                                                f"screw_efficiency = {efficiency}"))
    lq = {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1,
          "force_limit": "300 kN"}
    st = _study(tmp_path, mp, [lq])
    c = st.controller("LQ")
    n = 2 * math.pi / 3.3e-3
    assert c.force_limit == pytest.approx(efficiency * 300e3 / n, rel=1e-12)
    (r,) = run_study(st)
    F = r.result.output("tmd.force")
    # never beyond the limit whichever way the power flows; reached while back-driven
    assert np.abs(F).max() <= 300e3 * (1 + 1e-9)
    assert np.abs(F).max() >= 300e3 * (1 - 1e-3)
    assert np.abs(r.result.output("tmd.torque")).max() == pytest.approx(c.force_limit,
                                                                         rel=1e-12)


def test_per_damper_limits_on_mixed_inputs(tmp_path):
    mp = tmp_path / "mixed.toml"
    mp.write_text(MIXED)
    lq = {"name": "LQ", "kind": "lqr", "Q": 1.0, "R": 1e-6,
          "force_limit": {"low": "2 kN", "top": "3 kN"}}
    st = _study(tmp_path, mp, [lq], excitation=[{"kind": "wind", "amplitude": 5.0,
                                                 "frequency": "5 rad/s"}])
    c = st.controller("LQ")
    n = 2 * math.pi / 0.02
    np.testing.assert_allclose(c.force_limit, [2e3, 0.8 * 3e3 / n], rtol=1e-12)
    (r,) = run_study(st)
    assert np.abs(r.result.output("low.force")).max() == pytest.approx(2e3, rel=1e-12)
    assert np.abs(r.result.output("top.force")).max() <= 3e3 * (1 + 1e-9)
    # one damper limited, the other not
    lq["force_limit"] = {"top": "5 N*m"}
    c = _study(tmp_path, mp, [lq]).controller("LQ")
    assert np.isinf(c.force_limit[0]) and c.force_limit[1] == pytest.approx(5.0)


@pytest.mark.parametrize("value, key, words", [
    (2.0, "controller.LQ.force_limit", "both force and torque"),
    ({"nope": "1 kN"}, "controller.LQ.force_limit.nope", "no damper named"),
    ({"low": "1 N*m"}, "controller.LQ.force_limit.low", "dimension"),
    ("-1 kN", "controller.LQ.force_limit", "must not be negative"),
])
def test_bad_limits_are_located(tmp_path, value, key, words):
    mp = tmp_path / "mixed.toml"
    mp.write_text(MIXED)
    with pytest.raises(InputError) as exc:
        _study(tmp_path, mp, [{"name": "LQ", "kind": "lqr", "Q": 1.0, "R": 1.0,
                               "force_limit": value}])
    assert exc.value.key == key and words in str(exc.value), str(exc.value)


def test_a_limit_of_zero_switches_the_actuator_off(tmp_path):
    model = ROOT / "models" / "sdof_tmd.toml"
    lq = {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1, "force_limit": 0}
    st = _study(tmp_path, model, [lq, {"name": "passive", "kind": "passive"}],
                nonlinear=False)
    off, passive = run_study(st)
    assert not off.result.u.any()
    np.testing.assert_array_equal(off.result.x, passive.result.x)


def test_a_force_limit_sweep_starts_at_zero(tmp_path):
    model = ROOT / "models" / "sdof_tmd.toml"
    lq = {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1, "force_limit": 37.0}
    st = _study(tmp_path, model, [lq], nonlinear=False, duration=10.0,
                sweep=[{"path": "controller.LQ.force_limit", "values": [0.0, 5.0]}])
    df = run_sweep(st, out=tmp_path / "sw")
    assert set(df["status"]) == {"ok"}
    rows = df[df["metric"] == "tmd.force.peak"].sort_values("controller.LQ.force_limit")
    assert rows["value"].tolist() == [0.0, pytest.approx(5 * KIP, rel=1e-12)]
