"""``reatool check`` designs the loops on sensors as a run would first: what a run refuses
(a Kalman sensor without noise, no process model, a mode no sensor sees) is refused by the
check, one line naming the file and the key, exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from reatool.cli import main

ROOT = Path(__file__).resolve().parent.parent
BASE = f"""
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
noise = {{noise}}

[[sensor]]
name = "g"
measures = "ground.acc"
noise = 0.01

[[controller]]
name = "LQG"
kind = "lqg"
Q = [2000, 1, 1, 1]
R = 0.1
sensors = {{sensors}}
process_noise = {{process}}
"""


def _write(tmp_path, noise="1e-3", sensors='["a", "s"]', process="1.0"):
    f = tmp_path / "s.toml"
    f.write_text(BASE.format(noise=noise, sensors=sensors, process=process))
    return f


def test_a_valid_lqg_study_checks(tmp_path, capsys):
    assert main(["check", str(_write(tmp_path))]) == 0
    assert "valid" in capsys.readouterr().out


@pytest.mark.parametrize("keys,key,reason", [
    ({"noise": "0.0"}, "controller.LQG.sensors", "has no noise"),
    ({"process": "0.0"}, "controller.LQG.process_noise", "needs a process model"),
    ({"sensors": '["g"]'}, "controller.LQG.sensors", "not observable"),
])
def test_what_a_run_refuses_the_check_refuses(tmp_path, capsys, keys, key, reason):
    f = _write(tmp_path, **keys)
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert str(f) in err[0] and key in err[0] and reason in err[0]
    assert "Traceback" not in err[0]
