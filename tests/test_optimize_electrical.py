"""The electrical quantities of ``reatool optimize``: the energy drawn from
the store with the machine's copper and converter losses, and the drive's line voltage,
as functions of the screw pitch and the machine's torque constant.

What they are checked against: the averaged electrical model (reatool.electrical.averaged)
coupled into the closed loop of the same design and run on its own (``fidelity =
"averaged"`` with the torque following its command: infinite bandwidth, no ripple
estimate, no voltage limit, a stiff lossless source), the closed form of the line voltage
from the run's own torque and stroke-velocity histories, and central differences.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reatool.cli import main
from reatool.optimization import DesignEvaluator, problem_from_study
from reatool.study import load_study, run_study

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "models" / "sdof_tmd_rea.toml"


def _study(tmp_path: Path, kb: float = 0.24588, pitch: str = "3.3 mm",
           fidelity: str = "ideal", variables: bool = True, extra: str = "") -> Path:
    model = tmp_path / f"m_{pitch.replace(' ', '')}.toml"
    model.write_text(MODEL.read_text().replace('screw_pitch = "3.3 mm"',
                                               f'screw_pitch = "{pitch}"'))
    body = f'''
model = "{model}"
hysteresis = false
nonlinear = false
duration = 10.0
dt = 0.01
sample_time = 0.01

[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"

[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1

[electrical]
fidelity = "{fidelity}"
bandwidth = "inf"
voltage_limit = false
ripple_loss = false

[electrical.tmd]
drive = {{ control = "pwm", switching_frequency = "25 kHz", on_state_drop = "1.5 V" }}
storage = {{ kind = "source", voltage = "5000 V" }}

[electrical.tmd.machine]
rated_power = "50 kW"
voltage = "500 V"
Rs = "0.11 ohm"
Ls = "50 uH"
Kb = {kb}
poles = 2
'''
    if variables:
        body += '''
[optimize]
objective = "energy.drawn_electrical"
smooth = "lse"
sharpness = 200

[[optimize.variable]]
path = "damper.tmd.actuator.screw_pitch"
lower = 0.04
upper = 0.4
log = true

[[optimize.variable]]
path = "electrical.tmd.machine.Kb"
lower = 0.05
upper = 2.0
log = true

[[optimize.constraint]]
quantity = "tmd.line_voltage.peak"
upper = "2000 V"
''' + extra
    p = tmp_path / f"s_{fidelity}_{kb}_{pitch.replace(' ', '')}.toml"
    p.write_text(body)
    return p


WORK = """
[[optimize.constraint]]
quantity = "energy.drawn"
upper = "1 GJ"
"""


@pytest.fixture(scope="module")
def evaluator(tmp_path_factory):
    # energy.drawn (the work alone) as a slack constraint: a third quantity to compare
    st = load_study(_study(tmp_path_factory.mktemp("ev"), extra=WORK))
    return DesignEvaluator(st, problem_from_study(st))


@pytest.mark.parametrize("pitch_in, kb", [(3.3 / 25.4, 0.24588), (0.25, 0.6)])
def test_energy_drawn_equals_the_averaged_electrical_run(tmp_path, evaluator, pitch_in, kb):
    pv = evaluator.evaluate(np.array([pitch_in, kb]), gradient=False)
    energy = pv.exact[0, 0]
    st = load_study(_study(tmp_path, kb=kb, pitch=f"{pitch_in} in", fidelity="averaged",
                           variables=False))
    run = run_study(st, controllers=["LQ"])[0]
    el = run.as_json()["electrical"]
    # the averaged run's account: link energy = work + copper + converter + magnetic change
    assert el["copper"] > 0.1 * abs(el["mechanical"])      # the losses matter here
    assert el["converter"] > 0
    drawn = el["mechanical"] + el["copper"] + el["converter"]
    assert energy == pytest.approx(drawn, rel=2e-3)
    # the losses alone (the quantity minus its work part, energy.drawn) to rounding
    work = pv.exact[2, 0]
    assert energy - work == pytest.approx(el["copper"] + el["converter"], rel=1e-6)
    assert work == pytest.approx(el["mechanical"], rel=2e-3, abs=1e-3 * drawn)



def test_line_voltage_is_the_closed_form_of_the_run(tmp_path, evaluator):
    x = np.array([0.2, 0.5])
    pv = evaluator.evaluate(x, gradient=False)
    st = load_study(_study(tmp_path, kb=0.5, pitch="0.2 in", variables=False))
    res = run_study(st, controllers=["LQ"])[0].result
    n = 2 * np.pi / (0.2 * 0.0254)                 # screw ratio [rad/m], efficiency 1
    te = res.output("tmd.torque")                   # N*m
    omega = n * res.output("tmd.stroke_velocity")
    v = 2 * 0.5 * omega + 2 * 0.11 * te / (2 * 0.5)
    assert pv.exact[1, 0] == pytest.approx(np.abs(v).max(), rel=1e-9)


def test_gradients_in_pitch_and_torque_constant_equal_central_differences(evaluator):
    x = np.array([0.15, 0.4])
    g = evaluator.evaluate(x).gradient[:, 0, :]
    for k in range(2):
        h = 1e-5 * x[k]
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (evaluator.evaluate(xp, False).smooth - evaluator.evaluate(xm, False).smooth)
        np.testing.assert_allclose(g[:, k], fd[:, 0] / (2 * h), rtol=1e-5,
                                   atol=1e-7 * np.abs(fd[:, 0]).max() / h)
    # the torque constant moves the losses and the voltage, not the run's work
    assert g[2, 1] == 0.0
    # copper + converter: d/dKb of (2 Rs Σ Te² dt)/(2 Kb)² + (2 V_on Σ|Te| dt)/(2 Kb)
    pv = evaluator.evaluate(x, False)
    losses = pv.exact[0, 0] - pv.exact[2, 0]
    assert -g[0, 1] < 2 * losses / x[1] and -g[0, 1] > losses / x[1]


@pytest.mark.parametrize("path, why", [
    ("electrical.tmd.machine.Ls", "field one of"),
    ("electrical.other.machine.Kb", "no machine table"),
])
def test_bad_electrical_variables_exit_2_with_one_line(tmp_path, capsys, path, why):
    p = _study(tmp_path)
    p.write_text(p.read_text().replace('path = "electrical.tmd.machine.Kb"', f'path = "{path}"'))
    assert main(["optimize", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and why in err


def test_torque_constant_alone_needs_an_electrical_quantity(tmp_path, capsys):
    p = _study(tmp_path)
    p.write_text(p.read_text().replace('objective = "energy.drawn_electrical"',
                                       'objective = "energy.drawn"')
                 .replace('quantity = "tmd.line_voltage.peak"', 'quantity = "tmd.stroke.peak"')
                 .replace('upper = "2000 V"', 'upper = "100 in"'))
    assert main(["optimize", str(p)]) == 2
    assert "moves only the electrical quantities" in capsys.readouterr().err
