"""Run options and run inputs that cannot give a meaningful run are refused at once, with
one line naming the key: a delay that outlasts the run, ``method = "exact"`` with
hysteresis or with RK4 sub-steps, an initial state with NaN, an evaluation tail too long
for memory, a suite cut shorter than a record step."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import reatool as rt
from reatool.control.base import Controller
from reatool.errors import InputError
from reatool.evaluation import prepare_evaluation
from reatool.excitation.suite import load_suite
from reatool.simulation import ClosedLoop, RunOptions, design

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "sdof_tmd.toml"


def _study(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(f'model = "{MODEL}"\n' + body)
    return p


# --- delay --------------------------------------------------------------------------------
@pytest.mark.parametrize("delay", [20.0, 1000.0])
def test_delay_not_shorter_than_the_run_is_refused(delay):
    with pytest.raises(InputError) as err:
        RunOptions(duration=20.0, dt=0.01, delay=delay)
    assert err.value.key == "delay" and "ever act" in err.value.reason


def test_delay_just_shorter_than_the_run_is_accepted():
    assert RunOptions(duration=20.0, dt=0.01, delay=19.99).delay_steps == 1999


def test_cli_refuses_a_long_delay_at_once(tmp_path):
    study = _study(tmp_path, 'duration = 20.0\ndt = 0.01\ndelay = 1000.0\n'
                   '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n'
                   '[[controller]]\nname = "LQ"\nkind = "lqr"\nQ = [2000, 1, 1, 1]\nR = 0.1\n')
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "reatool", "run", str(study)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert time.perf_counter() - t0 < 60
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "delay" in lines[0] and "s.toml" in lines[0]


def test_api_refuses_a_long_delay():
    plant = rt.build_plant(rt.load_model(MODEL), hysteresis=False)
    lq = rt.lqr(plant, Q={"floor1.z": 2000, "default": 1}, R=0.1)
    with pytest.raises(InputError, match="delay"):
        rt.simulate(plant, lq, rt.load_record("elcentro"), duration="20 s", dt="0.01 s",
                    delay="1000 s")


# --- method = "exact" ---------------------------------------------------------------------
def test_exact_with_bouc_wen_is_one_line_exit_2(tmp_path):
    study = _study(tmp_path, 'nonlinear = true\nduration = 2.0\ndt = 0.01\nmethod = "exact"\n'
                   '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n'
                   '[[controller]]\nname = "passive"\nkind = "passive"\n')
    out = subprocess.run([sys.executable, "-m", "reatool", "run", str(study)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "method" in lines[0] and "linear plant" in lines[0]
    assert "Traceback" not in out.stderr


def test_exact_with_bouc_wen_refused_by_the_api_and_the_linearisation_accepted():
    plant = rt.build_plant(rt.load_model(MODEL))  # with its Bouc-Wen story
    assert plant.hysteretic
    opt = RunOptions(duration=1.0, dt=0.01, method="exact")
    with pytest.raises(InputError) as err:
        rt.simulate(plant, rt.passive(plant), rt.load_record("elcentro"), opt)
    assert err.value.key == "method"
    res = rt.simulate(plant, rt.passive(plant), rt.load_record("elcentro"), opt, nonlinear=False)
    assert np.all(np.isfinite(res.x))


def test_exact_with_substeps_is_refused():
    with pytest.raises(InputError) as err:
        RunOptions(duration=1.0, dt=0.01, method="exact", substeps=4)
    assert err.value.key == "substeps" and "rk4" in err.value.reason
    assert RunOptions(duration=1.0, dt=0.01, method="rk4", substeps=4).substeps == 4


@pytest.mark.parametrize("substeps", [0, -1, 1.5, True, "2"])
def test_substeps_must_be_a_positive_whole_number(substeps):
    with pytest.raises(InputError) as err:
        RunOptions(duration=1.0, dt=0.01, substeps=substeps)
    assert err.value.key == "substeps"


# --- x0 -----------------------------------------------------------------------------------
@pytest.mark.parametrize("x0, what", [([0.0, np.nan, 0.0, 0.0], "NaN"),
                                      ([0.0, 0.0, np.inf, 0.0], "NaN or infinite"),
                                      ([0.0, 0.0], "expected 4 values")])
def test_bad_x0_is_refused_as_input(x0, what):
    plant = rt.build_plant(rt.load_model(MODEL), hysteresis=False)
    with pytest.raises(InputError) as err:
        rt.simulate(plant, rt.passive(plant), rt.load_record("elcentro"), duration="1 s",
                    dt="0.01 s", x0=x0)
    assert err.value.key == "x0" and what in err.value.reason


def test_finite_x0_runs_free_vibration():
    """A passive run from a displaced state without excitation: the first step is the
    free response, exp(A dt) x0 (scipy)."""
    plant = rt.build_plant(rt.load_model(MODEL), hysteresis=False)
    lin = rt.linearize(plant)
    x0 = np.array([0.01, 0.0, 0.0, 0.0])
    res = rt.simulate(plant, rt.passive(plant), [], duration="0.1 s", dt="0.01 s", x0=x0)
    np.testing.assert_allclose(res.x[1], expm(lin.A * 0.01) @ x0, rtol=1e-10, atol=1e-16)


# --- evaluation tail ----------------------------------------------------------------------
def test_huge_tail_is_refused_before_any_run(tmp_path):
    study = _study(tmp_path, 'hysteresis = false\nnonlinear = false\nduration = 10.0\n'
                   'dt = 0.01\ntail = 1e9\nsuite = "elcentro"\n'
                   '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n'
                   '[[controller]]\nname = "passive"\nkind = "passive"\n')
    with pytest.raises(InputError) as err:
        prepare_evaluation(study)
    assert err.value.key == "tail" and "memory" in err.value.reason
    out = subprocess.run([sys.executable, "-m", "reatool", "evaluate", str(study)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "tail" in out.stderr


def test_ordinary_tail_is_accepted(tmp_path):
    study = _study(tmp_path, 'hysteresis = false\nnonlinear = false\nduration = 10.0\n'
                   'dt = 0.01\ntail = 5.0\nsuite = "elcentro"\n'
                   '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n'
                   '[[controller]]\nname = "passive"\nkind = "passive"\n')
    assert prepare_evaluation(study).tail == 5.0


def test_exact_with_bouc_wen_refused_by_an_evaluation(tmp_path):
    study = _study(tmp_path, 'duration = 10.0\ndt = 0.01\nmethod = "exact"\n'
                   'suite = "elcentro"\n'
                   '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n'
                   '[[controller]]\nname = "passive"\nkind = "passive"\n')
    with pytest.raises(InputError) as err:
        prepare_evaluation(study)
    assert err.value.key == "method" and err.value.file == str(study)


# --- suite cut ----------------------------------------------------------------------------
def test_suite_cut_shorter_than_a_record_step_is_refused(tmp_path):
    suite = tmp_path / "cut.toml"
    suite.write_text('max_duration = "0.001 s"\n[[record]]\nname = "elcentro"\n')
    with pytest.raises(InputError) as err:
        load_suite(str(suite))
    assert err.value.key == "max_duration" and "0.01 s" in err.value.reason
    suite.write_text('max_duration = "0.05 s"\n[[record]]\nname = "elcentro"\n')
    (rec,) = load_suite(str(suite)).records
    assert rec.n == 6  # 0.05 s of a 0.01 s record: samples at 0, 0.01, …, 0.05


def test_exact_with_bouc_wen_is_input_error_on_every_engine_entry():
    """A loop built directly (sweeps, evaluations) refuses it as bad input too."""
    plant = rt.build_plant(rt.load_model(MODEL))
    opt = RunOptions(duration=1.0, dt=0.01, method="exact")
    c = design(plant, Controller(name="p"), opt, (), nonlinear=True)
    with pytest.raises(InputError) as err:
        ClosedLoop(plant, c, opt, nonlinear=True).run([rt.load_record("elcentro")])
    assert err.value.key == "method"
