"""The OpenSeesPy script of reatool.export.opensees against ``reatool run`` (passive):
linear and Bouc–Wen buildings under El Centro, peak floor displacements and drifts
within 0.5 %.  The script runs as a user would run it (``python model.py --record …``),
in its own process.  OpenSees integrates with Newmark's average acceleration at dt/4
(its period error at the 8-story building's higher modes is ~0.5 % at dt = 0.01 s);
reatool with its exact discretisation (linear) or RK4 at dt (Bouc–Wen).

Models with an actuator are exported with the rotor's reflected damping B n² on the
damper's dashpot and its reflected inertia J n² as an ``inerter`` element (the idle
actuator of a passive run); they are checked here too.  Cheap by default; REATOOL_SLOW=1
adds the base-isolated Bouc–Wen building and the 8-story REA building.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reatool.export import write_opensees
from reatool.study import run_study, study_from_dict

ROOT = Path(__file__).resolve().parent.parent
RECORD = ROOT / "reatool" / "data" / "elcentro_1940_ns.AT2"
LONG = os.environ.get("REATOOL_SLOW", "0") not in ("", "0")
pytestmark = pytest.mark.skipif(importlib.util.find_spec("openseespy") is None,
                                reason="openseespy is not installed (reatool[opensees])")
PEAK = 3.0  # m/s^2: the Bouc-Wen stories yield


def _compare(tmp_path, model: str, hysteresis: bool, duration: float = 20.0):
    study = study_from_dict({
        "model": str(ROOT / "models" / f"{model}.toml"), "hysteresis": hysteresis,
        "nonlinear": True, "duration": duration, "dt": 0.01,
        "excitation": [{"kind": "ground", "record": "elcentro", "peak": f"{PEAK} m/s^2"}],
        "controller": [{"name": "passive", "kind": "passive"}]},
        path=ROOT / "studies" / "export_test.toml")
    res = run_study(study)[0].result
    script = write_opensees(study.plant.model, tmp_path / "model.py")
    out = tmp_path / "out.csv"
    subprocess.run([sys.executable, str(script), "--record", str(RECORD), "--unit", "g",
                    "--peak", repr(PEAK / 9.80665), "--dt", "0.0025", "--duration",
                    repr(duration), "--out", str(out)], check=True, capture_output=True,
                   cwd=tmp_path)
    header = out.read_text().splitlines()[0].split(",")
    levels = [lv.name for lv in study.model.levels]
    assert header == ["t [s]"] + [f"{n}.disp [m]" for n in levels]
    data = np.genfromtxt(out, delimiter=",", skip_header=1)
    np.testing.assert_allclose(data[:, 0], 0.0025 * np.arange(data.shape[0]), atol=1e-9)
    below = np.zeros(data.shape[0])
    worst = 0.0
    for i, n in enumerate(levels):
        disp = data[:, i + 1]
        for ours, theirs in ((res.output(f"{n}.disp"), disp),
                             (res.output(f"{n}.drift"), disp - below)):
            a, b = np.abs(ours).max(), np.abs(theirs).max()
            worst = max(worst, abs(b - a) / a)
        below = disp
    assert worst < 5e-3, f"peak displacements/drifts differ by {100 * worst:.3f} %"
    return worst


@pytest.mark.parametrize("model,hysteresis", [("sdof_tmd", False), ("sdof_tmd", True),
                                              ("sdof_tmd_rea", True), ("fixed8_tmd", False)])
def test_opensees_agrees_with_reatool(tmp_path, model, hysteresis):
    _compare(tmp_path, model, hysteresis)


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="REATOOL_SLOW=1")
@pytest.mark.parametrize("model,hysteresis", [("base_isolated8_tmd_rea", True),
                                              ("fixed8_tmd_rea", False)])
def test_opensees_agrees_long(tmp_path, model, hysteresis):
    _compare(tmp_path, model, hysteresis, duration=53.7)


def test_bouc_wen_parameters_are_mapped(tmp_path):
    from reatool.model import load_model

    script = write_opensees(load_model(ROOT / "models" / "sdof_tmd.toml"),
                            tmp_path / "m.py").read_text()
    assert '"BoucWen"' in script and "gamma\"] / dyn" in script
    assert "'yield_displacement': 0.0254" in script  # 1 in, SI


def test_script_bad_arguments(tmp_path):
    from reatool.model import load_model

    script = write_opensees(load_model(ROOT / "models" / "sdof_tmd.toml"),
                            tmp_path / "m.py")
    res = subprocess.run([sys.executable, str(script), "--record", str(tmp_path / "no.txt"),
                          "--unit", "g", "--out", str(tmp_path / "o.csv")],
                         capture_output=True, text=True)
    assert res.returncode != 0 and "Traceback" not in res.stderr
    res = subprocess.run([sys.executable, str(script), "--record", str(RECORD), "--unit",
                          "furlong", "--out", str(tmp_path / "o.csv")],
                         capture_output=True, text=True)
    assert res.returncode != 0 and "--unit" in res.stderr
