"""A sampled loop's H2 norm on a continuous loop's scale: the discrete norm of a loop
sampled at T is about sqrt(T) times the continuous one, so ``reatool frequency`` also
gives ``h2_continuous = h2 / sqrt(T)``; checked against the continuous SDOF + TMD loop's
norm from scipy's Lyapunov solution (matrices built here, python-control's lqr)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.analysis.frequency import frequency_response
from reatool.cli import main

control = pytest.importorskip("control")

ROOT = Path(__file__).resolve().parent.parent


def _continuous_h2():
    ms, cs, ks, md, cd, kd = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-ks / ms, kd / ms, -cs / ms, cd / ms],
                  [ks / ms, -kd * (1 / md + 1 / ms), cs / ms, -cd * (1 / md + 1 / ms)]])
    B = np.array([[0], [0], [-1 / ms], [1 / md + 1 / ms]])
    G = np.array([[0], [0], [-1.0], [0]])
    K, _, _ = control.lqr(A, B, np.diag([2000.0, 1, 1, 1]), np.array([[0.1]]))
    Ac = A - B @ K
    P = sla.solve_continuous_lyapunov(Ac, -G @ G.T)
    return float(np.sqrt(P[0, 0]))           # floor1.disp = zs


def test_a_sampled_loops_h2_on_the_continuous_scale():
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    T = 0.002
    opts = rt.RunOptions(duration=1.0, dt=T, sample_time=T)
    c = rt.controller(plant, "lqr", name="LQd", Q=[2000, 1, 1, 1], R=0.1, discrete=True)
    r = frequency_response(plant, c, opts, "floor1.disp", "ground", [0.1, 1.0],
                           nonlinear=False)
    ref = _continuous_h2()
    assert r.form == "sampled"
    assert r.h2_continuous == pytest.approx(ref, rel=1e-2)
    assert r.h2 == pytest.approx(ref * np.sqrt(T), rel=1e-2)
    assert r.as_json()["h2_continuous"] == r.h2_continuous


def test_the_frequency_command_states_the_scale(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(f'model = "{ROOT / "models" / "sdof_tmd.toml"}"\nhysteresis = false\n'
                 'nonlinear = false\nduration = 1.0\ndt = 0.002\nsample_time = 0.002\n\n'
                 '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n\n'
                 '[[controller]]\nname = "LQ"\nkind = "lqr"\nQ = [2000, 1, 1, 1]\nR = 0.1\n\n'
                 '[[controller]]\nname = "LQd"\nkind = "lqr"\nQ = [2000, 1, 1, 1]\nR = 0.1\n'
                 'discrete = true\n')
    assert main(["frequency", str(f), "--output", "floor1.disp", "--input", "ground",
                 "--points", "20", "--json"]) == 0
    runs = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["runs"]}
    ref = _continuous_h2()
    assert runs["LQ"]["form"] == "continuous"
    assert runs["LQ"]["h2_continuous"] == runs["LQ"]["h2"] == pytest.approx(ref, rel=1e-6)
    assert runs["LQd"]["h2_continuous"] == pytest.approx(ref, rel=1e-2)
    assert main(["frequency", str(f), "--output", "floor1.disp", "--input", "ground",
                 "--points", "20"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("LQd")][0]
    assert "H2/sqrt(Ts) = " in line and "continuous scale" in line
