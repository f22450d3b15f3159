"""The OpenSeesPy script of reatool.export.opensees against ``reatool run`` (passive):
linear and Bouc–Wen buildings under El Centro, peak floor displacements and drifts
within 0.5 %.  The script runs as a user would run it (``python model.py --record …``),
in its own process.  OpenSees integrates with Newmark's average acceleration at dt/4
(its period error at the 8-story building's higher modes is ~0.5 % at dt = 0.01 s);
reatool with its exact discretisation (linear) or RK4 at dt (Bouc–Wen).

Plan models go through the same script: a rigid plate per level (a node at
its centre of mass with m, m, J, each element a zeroLength spring and dashpot along its
line at its position, rigidly linked to the level and the one below), under El Centro
along x and the same record scaled along y, the x, y displacements and rotations at the
plan origin and every element's drift within the same 0.5 % — an eccentric 8-story
building with two REA dampers, and a 3-story eccentric plan with Bouc–Wen elements.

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


PEAK_Y = 2.0  # m/s^2: the y component of the plan runs (El Centro again, scaled)


def _compare(tmp_path, model: str | Path, hysteresis: bool, duration: float = 20.0):
    path = model if isinstance(model, Path) else ROOT / "models" / f"{model}.toml"
    excitation = [{"kind": "ground", "record": "elcentro", "peak": f"{PEAK} m/s^2"}]
    study = study_from_dict({
        "model": str(path), "hysteresis": hysteresis,
        "nonlinear": True, "duration": duration, "dt": 0.01,
        "excitation": excitation, "controller": [{"name": "passive", "kind": "passive"}]},
        path=ROOT / "studies" / "export_test.toml")
    plan = study.model.plan
    if plan:  # bidirectional: the same record along y at its own peak
        excitation[0]["direction"] = "x"
        excitation.append({"kind": "ground", "record": "elcentro", "direction": "y",
                           "peak": f"{PEAK_Y} m/s^2"})
        study = study_from_dict({
            "model": str(path), "hysteresis": hysteresis, "nonlinear": True,
            "duration": duration, "dt": 0.01, "excitation": excitation,
            "controller": [{"name": "passive", "kind": "passive"}]},
            path=ROOT / "studies" / "export_test.toml")
    res = run_study(study)[0].result
    script = write_opensees(study.plant.model, tmp_path / "model.py")
    out = tmp_path / "out.csv"
    extra = (["--record-y", str(RECORD), "--peak-y", repr(PEAK_Y / 9.80665)] if plan
             else [])
    subprocess.run([sys.executable, str(script), "--record", str(RECORD), "--unit", "g",
                    "--peak", repr(PEAK / 9.80665), *extra, "--dt", "0.0025", "--duration",
                    repr(duration), "--out", str(out)], check=True, capture_output=True,
                   cwd=tmp_path)
    header = out.read_text().splitlines()[0].split(",")
    levels = study.model.levels
    keys = ("disp_x", "disp_y", "rot") if plan else ("disp",)
    units = {"rot": "rad"}
    assert header == ["t [s]"] + [f"{lv.name}.{k} [{units.get(k, 'm')}]" for lv in levels
                                  for k in keys]
    data = np.genfromtxt(out, delimiter=",", skip_header=1)
    np.testing.assert_allclose(data[:, 0], 0.0025 * np.arange(data.shape[0]), atol=1e-9)
    n = len(keys)
    below = np.zeros((data.shape[0], n))
    worst = 0.0

    def peak_error(ours, theirs):
        a, b = np.abs(ours).max(), np.abs(theirs).max()
        return abs(b - a) / a

    for i, lv in enumerate(levels):
        q = data[:, 1 + n * i:1 + n * (i + 1)]
        for j, k in enumerate(keys):
            worst = max(worst, peak_error(res.output(f"{lv.name}.{k}"), q[:, j]))
        if plan:  # each element's drift a^T (q_level - q_below), a = [c, s, s px - c py]
            for e in lv.elements:
                drift = (q - below) @ np.asarray(e.row)
                worst = max(worst, peak_error(res.output(f"{lv.name}.{e.name}.drift"), drift))
        else:
            worst = max(worst, peak_error(res.output(f"{lv.name}.drift"), q[:, 0] - below[:, 0]))
        below = q
    assert worst < 5e-3, f"peak displacements/drifts differ by {100 * worst:.3f} %"
    return worst


def _plan3_bouc_wen(path: Path) -> Path:
    """A 3-story eccentric plan (SI) whose x-frames yield (Bouc–Wen), a damper along y."""
    lines = ["plan = true"]
    for i, (m, k) in enumerate(((3.0e5, 6.0e7), (2.8e5, 5.0e7), (2.5e5, 4.0e7))):
        lines += ["[[story]]", f'name = "floor{i + 1}"', f"mass = {m}",
                  f"rotational_inertia = {m * 49.0}", "center_of_mass = [2.0, -1.0]"]
        for name, d, pos, kk in (("xs", '"x"', "[0.0, -8.0]", k / 2),
                                 ("xn", '"x"', "[3.0, 8.0]", k / 2),
                                 ("yw", '"y"', "[-12.0, 1.0]", 0.8 * k / 2),
                                 ("yo", '"20 deg"', "[12.0, -2.0]", 0.8 * k / 2)):
            lines += ["[[story.element]]", f'name = "{name}"', f"direction = {d}",
                      f"position = {pos}", f"stiffness = {kk}", f"damping = {kk * 1e-3}"]
            if name.startswith("x"):
                lines += ["[story.element.hysteresis]", "alpha = 0.1", "A = 1.0",
                          "beta = 0.5", "gamma = 0.5", "n = 1.5",
                          'yield_displacement = "1 cm"']
    lines += ["[[damper]]", 'name = "tmd"', 'host = "floor3"', "position = [10.0, 6.0]",
              'direction = "y"', "mass = 1.5e4", "stiffness = 1.0e6", "damping = 2.0e4"]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_opensees_agrees_on_a_plan_building(tmp_path):
    _compare(tmp_path, "plan8_ecc15_rea", False)


def test_opensees_agrees_on_a_bouc_wen_plan_building(tmp_path):
    _compare(tmp_path, _plan3_bouc_wen(tmp_path / "plan3.toml"), True)


def test_an_oblique_damper_is_refused_with_one_line(tmp_path):
    from reatool.errors import InputError
    from reatool.model import load_model

    text = _plan3_bouc_wen(tmp_path / "p.toml").read_text().replace(
        'direction = "y"\nmass', 'direction = "30 deg"\nmass')
    (tmp_path / "p.toml").write_text(text)
    with pytest.raises(InputError, match="along x or y") as err:
        write_opensees(load_model(tmp_path / "p.toml"), tmp_path / "m.py")
    assert "damper.tmd.direction" in str(err.value)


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


def test_a_base_relative_rayleigh_mass_term_is_refused(tmp_path):
    from reatool.errors import InputError
    from reatool.model import model_from_dict

    model = model_from_dict({"story": [{"name": "floor1", "mass": 1e5, "stiffness": 1e7}],
                             "base": {"mass": 1e5, "stiffness": 1e6},
                             "rayleigh": {"alpha": 0.1, "beta": 1e-3}})
    with pytest.raises(InputError, match="rayleigh"):
        write_opensees(model, tmp_path / "m.py")
