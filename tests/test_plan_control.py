"""Plan models under the electrical loop and TMD tuning on plan models.

Anchors, as for the planar tests (tests/test_electrical_loop.py, tests/test_store_limits.py):
the plant's own integrated actuator work, each damper's torque times its rotor's travel
from the output histories, the battery's energy from its state of charge by the closed
form ``Q (V_e s + (V_f - V_e) s²/2)`` written here; for the tuning, the planar model's
tuning and an eigen-solution of K, M assembled here from the issue's formulas.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from reatool.analysis.energy import energy_balance
from reatool.cli import main
from reatool.control.tmd import tune_tmd
from reatool.electrical import AveragedModel, BLDCMachine, TorqueDrive
from reatool.electrical.storage import Battery
from reatool.model import model_from_dict
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions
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


# --- TMD tuning on plan models ------------------------------------------------------
MS = [3.0e5, 2.8e5, 2.5e5]          # floor masses [kg]
KX = [4.0e8, 3.5e8, 3.0e8]          # total x stiffness per story [N/m]
KY = [3.0e8, 2.6e8, 2.2e8]
HALF, RG = 10.0, 7.0                # frames at ±10 m, radius of gyration [m]
ACT = {"inertia": 0.01, "damping": 0.02, "screw_pitch": 0.025}


def _damper(name, direction, position=(HALF, HALF)):
    return {"name": name, "host": "floor3", "mass": 9.0e3, "stiffness": 1.0e6,
            "damping": 1.0e4, "position": list(position), "direction": direction,
            "actuator": dict(ACT)}


def _plan(com=(0.0, 0.0)):
    stories = [{"name": f"floor{i + 1}", "mass": MS[i], "rotational_inertia": MS[i] * RG ** 2,
                "center_of_mass": list(com), "element": [
                    {"name": "xs", "direction": "x", "position": [0.0, -HALF],
                     "stiffness": KX[i] / 2},
                    {"name": "xn", "direction": "x", "position": [0.0, HALF],
                     "stiffness": KX[i] / 2},
                    {"name": "yw", "direction": "y", "position": [-HALF, 0.0],
                     "stiffness": KY[i] / 2},
                    {"name": "ye", "direction": "y", "position": [HALF, 0.0],
                     "stiffness": KY[i] / 2}]} for i in range(3)]
    return model_from_dict({"plan": True, "story": stories, "damper": [
        _damper("tmd_x", "x"), _damper("tmd_y", "y"), _damper("tmd_c", "x", (0.0, 0.0))]})


def _planar(k):
    return model_from_dict({"story": [{"name": f"floor{i + 1}", "mass": MS[i],
                                       "stiffness": k[i], "damping": 0.0}
                                      for i in range(3)],
                            "damper": [{k2: v for k2, v in _damper("tmd", "x").items()
                                        if k2 not in ("position", "direction")}]})


@pytest.mark.parametrize("rule", ["den-hartog", "warburton"])
@pytest.mark.parametrize("damper,k", [("tmd_x", KX), ("tmd_y", KY), ("tmd_c", KX)])
def test_tmd_tuning_on_a_symmetric_plan_equals_the_planar_one(rule, damper, k):
    plan, planar = _plan(), _planar(k)
    for mode in (1, 2):
        a = tune_tmd(plan, damper, rule, mode=mode).as_dict()
        b = tune_tmd(planar, "tmd", rule, mode=mode).as_dict()
        for key in ("host_frequency", "modal_mass", "mass_ratio", "reflected_inertia",
                    "frequency", "stiffness", "total_damping", "damping"):
            assert a[key] == pytest.approx(b[key], rel=1e-10), key
    # a planar-style mass ratio too
    a = tune_tmd(plan, damper, rule, mass_ratio=0.03)
    assert a.stiffness == pytest.approx(
        tune_tmd(planar, "tmd", rule, mass_ratio=0.03).stiffness, rel=1e-10)


def test_tmd_modal_mass_on_an_eccentric_plan_is_the_independent_one():
    ex, ey = 2.0, -1.0
    model = _plan((ex, ey))
    # K, M from the formulas: a = [c, s, s px - c py], the floor's mass matrix
    K, Mm = np.zeros((9, 9)), np.zeros((9, 9))
    for i in range(3):
        b = slice(3 * i, 3 * i + 3)
        m, J = MS[i], MS[i] * RG ** 2
        Mm[b, b] = [[m, 0, -m * ey], [0, m, m * ex], [-m * ey, m * ex, J + m * (ex ** 2 + ey ** 2)]]
        lines = (((1, 0), (0, -HALF), KX[i] / 2), ((1, 0), (0, HALF), KX[i] / 2),
                 ((0, 1), (-HALF, 0), KY[i] / 2), ((0, 1), (HALF, 0), KY[i] / 2))
        for (c, s), (px, py), kk in lines:
            a = np.array([c, s, s * px - c * py])
            T = np.zeros(9)
            T[3 * i:3 * i + 3] = a
            if i > 0:
                T[3 * i - 3:3 * i] = -a
            K += kk * np.outer(T, T)
    w2, V = scipy.linalg.eigh(K, Mm)
    for name, (c, s) in (("tmd_x", (1.0, 0.0)), ("tmd_y", (0.0, 1.0))):
        a = np.array([c, s, s * HALF - c * HALF])        # the damper's line at the roof corner
        n = np.array([-s, c, c * HALF + s * HALF])       # across it
        roof = V[6:9]
        along, across = np.abs(a @ roof), np.abs(n @ roof)
        j = next(j for j in range(9) if along[j] > across[j])
        phi = V[:, j] / (a @ roof[:, j])
        t = tune_tmd(model, name)
        assert t.host_frequency == pytest.approx(math.sqrt(w2[j]), rel=1e-10)
        assert t.modal_mass == pytest.approx(phi @ Mm @ phi, rel=1e-8)
        jn2 = ACT["inertia"] * (2 * math.pi / ACT["screw_pitch"]) ** 2
        assert t.effective_mass == pytest.approx(9.0e3 + jn2, rel=1e-12)
        assert t.mass_ratio == pytest.approx((9.0e3 + jn2) / (phi @ Mm @ phi), rel=1e-8)
    # the eccentricity couples y and torsion: the y damper's modal mass differs from the
    # translational one (the symmetric plan's)
    assert tune_tmd(model, "tmd_y").modal_mass != pytest.approx(
        tune_tmd(_plan(), "tmd_y").modal_mass, rel=1e-3)


def test_design_tmd_cli_on_a_plan_model(capsys):
    assert main(["design", PLAN8, "--tmd", "tmd_y", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["damper"] == "tmd_y" and rep["modal_mass"] > 0
