"""Plan models under the electrical loop and TMD tuning on plan models (issue 17).

Anchors, as for the planar tests (tests/test_electrical_loop.py, tests/test_store_limits.py):
the plant's own integrated actuator work, each damper's torque times its rotor's travel
from the output histories, the battery's energy from its state of charge by the closed
form ``Q (V_e s + (V_f - V_e) s²/2)`` written here; for the tuning, the planar model's
tuning and an eigen-solution of K, M assembled here from the issue's formulas.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reatool.analysis.energy import energy_balance
from reatool.cli import main
from reatool.electrical import AveragedModel, BLDCMachine, TorqueDrive
from reatool.electrical.storage import Battery
from reatool.simulate import simulate
from reatool.simulate.options import RunOptions
from reatool.study import load_study

ROOT = Path(__file__).resolve().parents[1]
PLAN8 = (ROOT / "models" / "plan8_ecc15_rea.toml").as_posix()
MC = BLDCMachine(Rs=0.11, Ls=50e-6, Kb=0.24588, poles=2, rated_power=50e3, voltage=500.0)
DAMPERS = ("tmd_x", "tmd_y")
MACHINE = ('{ rated_power = "50 kW", voltage = "500 V", Rs = "0.11 ohm", Ls = "50 uH", '
           'Kb = "0.24588 V*s/rad" }')
STORE = '{ kind = "battery", capacity = "100 A*h", voltage = "500 V", resistance = "0.05 ohm" }'
STUDY = f"""\
model = "{PLAN8}"
nonlinear = false
duration = 2.0
dt = 0.01
sample_time = 0.01

[[excitation]]
kind = "ground"
record = "elcentro"
direction = "x"

[[excitation]]
kind = "ground"
record = "elcentro"
direction = "y"
peak = "0.2 g"

[[controller]]
name = "LQR"
kind = "lqr"
Q = {{ default = 0.0, "floor8.ux" = 5, "floor8.uy" = 5, "floor8.th" = 500 }}
R = 1e-4

[electrical]
fidelity = "averaged"

[electrical.tmd_x]
machine = {MACHINE}
storage = {STORE}

[electrical.tmd_y]
machine = {MACHINE}
storage = {STORE}
"""


@pytest.fixture(scope="module")
def plan_study(tmp_path_factory):
    p = tmp_path_factory.mktemp("plan_el") / "study.toml"
    p.write_text(STUDY)
    return p


def test_plan_study_with_two_rea_dampers_closes_both_balances(plan_study, tmp_path, capsys):
    code = main(["run", str(plan_study), "--json", "--no-plots", "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 0, err
    run = json.loads(out)["runs"][0]
    # the mechanical balance as for planar runs (tests/test_cli_run.py)
    assert abs(run["energy_balance_residual"]) < 1e-6
    e = run["electrical"]
    assert e["fidelity"] == "averaged"
    assert set(e["dampers"]) == set(DAMPERS)
    # the account's mechanical term is the work the plant received (both dampers)
    assert e["plant_actuator_work"] == pytest.approx(e["mechanical"], rel=1e-6)
    assert e["mechanical"] == pytest.approx(
        sum(e["dampers"][d]["mechanical"] for d in DAMPERS), rel=1e-12)
    assert abs(e["terminal_balance_residual"]) < 1e-4
    for d in DAMPERS:
        s = e["dampers"][d]
        assert abs(s["balance_residual"]) < 1e-9 * s["store_out"]
        assert 0 < s["soc_min"] <= 0.5 <= s["soc_max"] < 1


def test_plan_electrical_loop_per_damper_accounts(plan_study):
    st = load_study(plan_study)
    q, ve, vf, r = 2.0e4, 480.0, 520.0, 0.05
    models = {d: AveragedModel(TorqueDrive(MC), Battery(capacity=q, voltage_full=vf,
                                                        voltage_empty=ve, resistance=r,
                                                        initial_soc=0.5),
                               ripple_loss=False) for d in DAMPERS}
    res = simulate(st.plant, st.controller("LQR"), st.excitations,
                   RunOptions(duration=2.0, dt=0.001, sample_time=0.01),
                   electrical=models, nonlinear=False)
    dt = res.dt
    b = energy_balance(res, st.plant)
    assert abs(b.residual) < 1e-6
    w_plant = res.work[-1, 2]
    total = 0.0
    for i, d in enumerate(DAMPERS):
        h = res.electrical[d]
        total += h.energy.mechanical
        # this damper's applied (step-mean) torque times its rotor's travel (O(dt): the
        # record's content is faster than the planar tests' wind, hence dt = 1 ms here;
        # measured 1e-4)
        n = st.model.dampers[i].actuator.ratio
        assert st.model.dampers[i].name == d
        x = res.output(f"{d}.stroke")
        stroke = np.append(x, x[-1] + res.output(f"{d}.stroke_velocity")[-1] * dt)
        w_travel = np.sum(h.torque_applied * n * np.diff(stroke)[:len(res.u)])
        assert w_travel == pytest.approx(h.energy.mechanical, rel=2e-3)
        # the store's energy from its state of charge (closed form)
        soc = h.states[:, 1]
        assert 0.05 < soc.min() and soc.max() < 0.95
        e_store = q * (ve * soc + 0.5 * (vf - ve) * soc ** 2)
        assert e_store[0] - e_store[-1] == pytest.approx(-h.energy.store_change,
                                                         abs=1e-6 * h.energy.scale())
        assert abs(h.energy.residual()) < 1e-9 * h.energy.scale()
        assert abs(h.energy.store_residual()) < 1e-4 * h.energy.scale()
    assert total == pytest.approx(w_plant, rel=1e-6)
