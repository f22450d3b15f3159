"""The vm and jit engines evaluate the whole-run Function straight into NumPy arrays
(``evaluate_into_arrays``): the same numbers bit for bit as CasADi's own call with its
matrices converted by NumPy."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from reatool.numerics import compiler_available
from reatool.simulation import ClosedLoop, design
from reatool.simulation._engines import JitEngine, SymbolicEngine, evaluate_into_arrays
from reatool.study import load_study

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies"


def test_outputs_against_closed_form_dense_and_sparse():
    """A Function with a matrix input, a dense matrix output and a sparse one (the
    pattern scattered into zeros): against the numbers worked out by hand."""
    M, c = ca.MX.sym("M", 2, 3), ca.MX.sym("c")
    # nonzeros in column-major order: (2, 0) takes c, (0, 1) takes 2 c
    sparse = ca.MX(ca.Sparsity.triplet(3, 2, [0, 2], [1, 0]), ca.vertcat(c, 2 * c))
    F = ca.Function("f", [M, c], [c * M, sparse, ca.MX(0, 1)])
    m = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    dense, sp, empty = evaluate_into_arrays(F, [m, 0.5])
    np.testing.assert_array_equal(dense, 0.5 * m)
    np.testing.assert_array_equal(sp, [[0.0, 1.0], [0.0, 0.0], [0.5, 0.0]])
    assert empty.shape == (0, 1)
    with pytest.raises(ValueError, match="input 'i0' has 5 numbers, expected a dense 2x3"):
        evaluate_into_arrays(F, [np.ones(5), 0.5])


def _loop(study, controller, n_samples, **changes):
    st = load_study(STUDIES / study)
    opts = dataclasses.replace(st.options, duration=n_samples * st.options.Ts, **changes)
    c = design(st.plant, st.controller(controller), opts, st.excitations,
               nonlinear=st.nonlinear)
    return st, ClosedLoop(st.plant, c, opts, nonlinear=st.nonlinear)


def _reference(loop, excitations, n):
    """The former conversion: CasADi's call, its matrices converted by NumPy."""
    F = loop.function(loop.data(excitations))
    A, O = F(loop.p, loop.actuator.params())
    O, A = np.array(O)[:, :n], np.array(A)[:, :n]
    return loop.layout.unpack(O), A[:, -1]


CASES = [
    ("ex4_1_wind.toml", "P", {}),  # exact step, ten steps per sample
    ("ex4_1_wind.toml", "P", {"method": "rk4", "substeps": 2}),  # RK4 steps
    ("ex5_4_fixed8_lqr.toml", "LQ", {}),  # 8-story, one step per sample
    ("eval_fixed8_rea_lqg.toml", "LQG", {}),  # a controller state (the estimate)
    ("ex10_1_rea.toml", "SM", {}),  # sliding mode through the actuator's limits
    ("faults_sdof.toml", "LQ", {}),  # an actuator model with parameters (pa)
]


@pytest.mark.parametrize(("study", "controller", "changes"), CASES)
def test_vm_engine_equals_the_converted_call_bit_for_bit(study, controller, changes):
    """Over 237 samples (a tower of 100, 10 and 1 steps), the whole run and a column cut
    short after 200 samples: every record and the run state after the last sample equal
    the converted call's bit for bit."""
    st, loop = _loop(study, controller, 237, **changes)
    assert loop.N == 237
    for n in (237, 200):
        (got,) = SymbolicEngine(loop).run_columns([st.excitations], [None], [n])
        records, final = _reference(loop, st.excitations, n)
        assert got.n_samples == n
        assert got.records.keys() == records.keys()
        for name, want in records.items():
            assert got.records[name].shape == want.shape, name
            assert np.array_equal(got.records[name], want), name
        assert np.array_equal(got.final, final)
        assert np.abs(records["X"]).max() > 0


@pytest.mark.skipif(not compiler_available(), reason="no C compiler")
def test_jit_engine_equals_the_converted_call_bit_for_bit():
    """The compiled run (an actuator model with parameters) against the converted call of
    the same compiled Function."""
    st, loop = _loop("faults_sdof.toml", "LQ", 57)
    (got,) = JitEngine(loop).run_columns([st.excitations], [None], [57])
    F = loop.function(loop.data(st.excitations), compile=True)
    A, O = F(loop.p, loop.actuator.params())
    records = loop.layout.unpack(np.array(O))
    for name, want in records.items():
        assert np.array_equal(got.records[name], want), name
    assert np.array_equal(got.final, np.array(A)[:, -1])


PEAK = r"""
import json, sys
from pathlib import Path
import numpy as np
from reatool.simulation import ClosedLoop, design, _engines
from reatool.study import load_study


def status(key):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024


st = load_study(Path(sys.argv[1]))
c = design(st.plant, st.controller("P"), st.options, st.excitations, nonlinear=st.nonlinear)
loop = ClosedLoop(st.plant, c, st.options, nonlinear=st.nonlinear)
if sys.argv[2] == "converted":  # the former evaluation: the call, its matrices converted
    _engines.evaluate_into_arrays = lambda F, args: [np.array(m) for m in F(*args)]
engine = _engines.SymbolicEngine(loop)
engine.run_columns([st.excitations], [None], [5])  # the loop's one-time set-up
with open("/proc/self/clear_refs", "w") as fh:  # reset the peak resident size (VmHWM)
    fh.write("5")
r0 = status("VmRSS")
(col,) = engine.run_columns([st.excitations], [None], [loop.N])
grown = status("VmHWM") - r0
print(json.dumps(grown / sum(v.nbytes for v in col.records.values())))
"""


def _writable_clear_refs() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _writable_clear_refs(), reason="no resettable peak resident size")
def test_whole_run_peak_is_a_few_copies_of_its_records(tmp_path):
    """100 000 SDOF steps (10 000 samples of ten): after the loop's one-time set-up, the
    peak resident size grows over the engine's run by less than seven times its records'
    bytes (measured 4.7x: the run's work vector joins them, the Function writes them
    once into NumPy); evaluated by the call with its matrices converted it grew 10.8x."""
    text = (STUDIES / "ex4_1_wind.toml").read_text(encoding="utf-8")
    long = text.replace('model = "../models/', f'model = "{(ROOT / "models").as_posix()}/')
    long = long.replace("duration = 100.0", "duration = 1000.0")
    assert long.count((ROOT / "models").as_posix()) == 1 and "duration = 1000.0" in long
    study = tmp_path / "long.toml"
    study.write_text(long, encoding="utf-8")
    proc = subprocess.run([sys.executable, "-c", PEAK, str(study), "buffers"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout) < 7.0
