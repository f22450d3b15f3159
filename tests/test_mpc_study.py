"""MPC studies through the engine and ``reatool run``.

Checked against quantities computed here from the time histories and closed forms:

- the preview offered by the engine (``DesignContext.extra["disturbance"]``) is the
  seed's wind ``f = p (3 sin t + 7 sin 2t + 5 sin 3t + 4 sin 4t)`` written out by hand, in
  the (N, n_w) layout the MPC reads, and an MPC fed that hand-written wind moves as the
  engine-wired one does;
- hard limits at every sample of the engine's run: |u| <= u_max at every step, the power
  u_k·s'(t_k) within ±P_max and <= 0 (generation only) at every sample instant, the
  store's charge E_0 − Σ u_j Δs_j (exact for a held force) within [0, capacity];
- the JSON's violation counts equal counts made here from the time histories;
- every study ships and runs (shortened copies keep the tests fast).
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from reatool.cli import main
from reatool.control.base import Controller
from reatool.report.constraints import active_fraction
from reatool.study import run_study, study_from_dict
from reatool.study.run import run_controller

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
KIP = 4448.2216152605          # N
REL = 1e-6                     # the contract's tolerance on hard limits


def shortened(name: str, duration: float, controllers: list[str] | None = None):
    """A shipped study with a shorter duration (and only some controllers)."""
    path = STUDIES / name
    data = tomllib.loads(path.read_text())
    data["duration"] = duration
    if controllers is not None:
        data["controller"] = [c for c in data["controller"] if c["name"] in controllers]
    return study_from_dict(data, path)


def seed_wind(t: np.ndarray, p: float) -> np.ndarray:
    """The seed's wind f(t) = p (3 sin t + 7 sin 2t + 5 sin 3t + 4 sin 4t), omega = 1."""
    return p * (3 * np.sin(t) + 7 * np.sin(2 * t) + 5 * np.sin(3 * t) + 4 * np.sin(4 * t))


def samples(run) -> dict:
    """Per controller sample k: the applied force u_k, the stroke velocity at t_k, the
    force held just before t_k, and the store's charge change −Σ u_j Δs_j up to t_k."""
    res = run.result
    n_sub = round(res.info["sample_time"] / res.dt)
    k = np.arange(0, res.t.size, n_sub)
    u = res.u[:, 0]
    s = res.output("tmd.stroke")
    v = res.output("tmd.stroke_velocity")
    work = np.concatenate([[0.0], np.cumsum(u[:-1] * np.diff(s))])  # ∫ u ds, exact (ZOH)
    return {"u": u[k], "v": v[k], "u_prev": np.concatenate([[0.0], u[k[1:] - 1]]),
            "work": work[k]}


# ------------------------------------------------------------------------ (a) preview
class _Spy(Controller):
    """Passive; keeps the design context it was given."""

    def design(self, ctx):
        super().design(ctx)
        self.ctx = ctx


def test_engine_offers_the_runs_disturbance_as_preview():
    study = shortened("mpc_sdof_wind.toml", 1.0, ["LQR"])
    spy = _Spy(name="spy")
    run_controller(study, spy)
    preview = spy.ctx.extra["disturbance"]
    t = 3.7 + 0.1 * np.arange(20)
    w = preview(t)
    names = study.plant.disturbance_names
    assert w.shape == (t.size, len(names))  # (N, n_w): MPCController's preview_source
    np.testing.assert_allclose(w[:, names.index("floor1.wind")], seed_wind(t, 9.75 * KIP),
                               rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(w[:, names.index("ground.acc")], 0.0)


def test_engine_preview_on_the_8_story_profile():
    study = shortened("mpc_fixed8_wind.toml", 1.0, ["LQR"])
    spy = _Spy(name="spy")
    run_controller(study, spy)
    t = np.linspace(0.0, 20.0, 41)
    w = spy.ctx.extra["disturbance"](t)
    names = study.plant.disturbance_names
    for i in range(1, 9):  # f_i = (i/8) p (...), p = 43.37 kN
        np.testing.assert_allclose(w[:, names.index(f"floor{i}.wind")],
                                   i / 8 * seed_wind(t, 43.37e3), rtol=1e-12, atol=1e-6)


def test_preview_changes_the_run_and_both_meet_the_force_limit():
    study = shortened("mpc_sdof_wind.toml", 10.0, ["MPC", "MPC_preview"])
    blind, seeing = run_study(study)
    umax = 20.0 * KIP
    for run in (blind, seeing):
        assert np.abs(run.result.u).max() <= umax * (1 + REL)
        assert run.as_json()["violations"]["force"] == 0
    assert np.abs(blind.result.u - seeing.result.u).max() > 0.1 * umax
    # an MPC told the hand-written wind moves as the engine-wired one does
    hand = study.controller("MPC_preview")
    hand.preview_source = lambda t: np.column_stack([seed_wind(np.asarray(t), 9.75 * KIP),
                                                     0.0 * np.asarray(t)])
    again = run_controller(study, hand)
    np.testing.assert_allclose(again.result.u, seeing.result.u, atol=1e-3 * umax)


# ------------------------------------------------------------------ (d) hard limits
@pytest.fixture(scope="module")
def generation_runs():
    study = shortened("mpc_generation.toml", 100.0)  # the shipped study, ~5 s
    return study, {r.name: r for r in run_study(study)}


def test_force_limit_at_every_step(generation_runs):
    _, runs = generation_runs
    for name in ("MPC", "MPC_P5", "MPC_gen", "MPC_store"):
        assert np.abs(runs[name].result.u).max() <= 20.0 * KIP * (1 + REL), name


def test_generation_only_never_motors_at_the_sample_instants(generation_runs):
    _, runs = generation_runs
    g = samples(runs["MPC_gen"])
    p = g["u"] * g["v"]
    scale = 20.0 * KIP * np.abs(g["v"]).max()
    assert p.max() <= 1e-9 * scale
    assert p.min() < -0.05 * scale  # it does act (generates)
    free = samples(runs["MPC"])
    assert (free["u"] * free["v"]).max() > 0.1 * scale  # unconstrained, it motors


def test_power_limit_at_every_sample_instant_and_counts(generation_runs):
    _, runs = generation_runs
    run = runs["MPC_P5"]
    g = samples(run)
    pmax = 5e3
    start = np.abs(g["u"] * g["v"])
    assert start.max() <= pmax * (1 + REL)
    assert active_fraction(start, pmax) > 0.2  # the limit binds
    # the contract's count: samples where the move now or the one held until now breaks
    # the limit (the latter is not guaranteed by the linearised problem)
    end = np.abs(g["u_prev"] * g["v"])
    counted = int(np.sum((start > pmax * (1 + REL)) | (end > pmax * (1 + REL))))
    assert run.as_json()["violations"]["power"] == counted


def test_store_charge_within_capacity_and_counts(generation_runs):
    _, runs = generation_runs
    run = runs["MPC_store"]
    cap, e0 = 50e3, 10e3
    charge = e0 - samples(run)["work"]
    assert charge.min() >= -1e-4 * cap  # OSQP's tolerance: a few 1e-5 of the capacity
    assert charge.max() <= cap * (1 + 1e-4)
    assert charge.min() < 0.01 * cap  # the store runs empty: the constraint binds
    counted = int(np.sum((charge < -REL * cap) | (charge > cap * (1 + REL))))
    assert run.as_json()["violations"]["storage"] == counted


def test_the_power_budget_changes_the_outcome(generation_runs):
    _, runs = generation_runs
    peak = {n: r.metrics.value("floor1.disp.peak") for n, r in runs.items()}
    assert peak["MPC"] < peak["MPC_P5"] < peak["MPC_gen"] < peak["passive"]
    assert peak["MPC_gen"] > 1.5 * peak["MPC"]
    gen = runs["MPC_gen"].metrics.energy
    assert gen.recovered > 0 and gen.drawn < 0  # it only recovers (net)
    # the seed's rule-based generation mode at the same force locks the damper instead
    assert peak["GEN"] > peak["passive"] > peak["MPC_gen"]
    assert runs["GEN"].metrics.value("tmd.stroke.peak") < 0.2 * runs["MPC_gen"].metrics.value(
        "tmd.stroke.peak")


# ------------------------------------------------------------------- reatool run
def _short_copy(name: str, tmp_path: Path, duration: float) -> Path:
    text = (STUDIES / name).read_text()
    text = re.sub(r"(?m)^duration = .*$", f"duration = {duration}", text)
    text = text.replace('model = "../models/', f'model = "{(ROOT / "models").as_posix()}/')
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["mpc_sdof_wind.toml", "mpc_generation.toml",
                                  "mpc_fixed8_wind.toml"])
def test_reatool_run_json_has_solver_and_violations(name, tmp_path, capsys):
    path = _short_copy(name, tmp_path, 4.0)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    kinds = {c["name"]: c["kind"] for c in tomllib.loads(path.read_text())["controller"]}
    assert [r["controller"] for r in data["runs"]] == list(kinds)
    for r in data["runs"]:
        png = out / f"constraints_{r['controller']}.png"
        if kinds[r["controller"]] != "mpc":
            assert "solver" not in r and "violations" not in r and not png.exists()
            continue
        assert set(r["solver"]) == {"median_ms", "max_ms", "fallbacks"}
        assert 0 < r["solver"]["median_ms"] <= r["solver"]["max_ms"]
        assert r["solver"]["fallbacks"] == 0
        assert {"force", "stroke", "power", "storage"} <= set(r["violations"])
        assert r["violations"]["force"] == 0
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20e3


def test_reatool_run_table_has_a_solver_line(tmp_path, capsys):
    path = _short_copy("mpc_sdof_wind.toml", tmp_path, 2.0)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    text = capsys.readouterr().out
    lines = [ln for ln in text.splitlines() if "solver: median" in ln]
    assert [ln.split()[0] for ln in lines] == ["MPC", "MPC_preview"]
    assert all("violations (samples): force 0" in ln for ln in lines)


def test_active_fraction_closed_form():
    assert active_fraction(np.array([0.0, 0.5, 0.9995, -1.2]), 1.0) == 0.5
    assert active_fraction(np.array([[0.0, 1.0], [0.2, 0.1]]), 1.0) == 0.5
    assert active_fraction(np.array([3.0]), None) == 0.0


def test_sdof_study_state_feedback_row_reproduces_seed_table_4_1():
    """SF is u = +15 zs, below the 20 kip limit: the seed's P row (Table 4.1)."""
    study = shortened("mpc_sdof_wind.toml", 100.0, ["SF"])
    (run,) = run_study(study)
    inch = 0.0254
    got = [run.metrics.value(m) / inch for m in ("floor1.disp.peak", "floor1.disp.rms",
                                                 "tmd.stroke.peak", "tmd.stroke.rms")]
    np.testing.assert_allclose(got, [0.9765, 0.3342, 26.04, 11.58], rtol=2e-3)
    assert run.metrics.value("tmd.force.peak") < 20.0 * KIP


def _mpc_first_move(table: dict, x0_file: np.ndarray) -> tuple[float, object]:
    from reatool.control.base import DesignContext
    from reatool.control.registry import make_controller
    from reatool.dynamics import build_plant, linearize, mechanical
    from reatool.model import model_from_dict

    d = tomllib.loads((ROOT / "models" / "sdof_tmd.toml").read_text())
    del d["story"][0]["hysteresis"]
    plant = build_plant(model_from_dict(d))
    c = make_controller(table, plant)
    c.design(DesignContext(plant=plant, linear=mechanical(linearize(plant)),
                           sample_time=0.1, dt=0.01))
    x = x0_file * plant.measured_state_scale
    u, _ = c.law(x, np.zeros(plant.n_w), c.initial_state(), 0.0)
    return float(np.ravel(u)[0]) / plant.input_scale[0], plant


def test_output_weights_and_terminal_cost_from_a_study_table():
    """``output_weights`` on floor1.disp (= floor1.z here) in file units, on top of
    Q = [0, 1, 1, 1], is the cost Q = diag(2000, 1, 1, 1): with the Riccati terminal
    cost and no active constraint the first move equals scipy's discrete LQR, computed
    here from the hand-written SDOF matrices (kip, in, s)."""
    import scipy.linalg as sla

    ms, cs, ks, md, cd, kd = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-ks / ms, kd / ms, -cs / ms, cd / ms],
                  [ks / ms, -kd / md - kd / ms, cs / ms, -cd / md - cd / ms]])
    B = np.array([[0], [0], [-1 / ms], [1 / md + 1 / ms]])
    M = sla.expm(np.block([[A, B], [np.zeros((1, 5))]]) * 0.1)
    Ad, Bd = M[:4, :4], M[:4, 4:]
    Q, R = np.diag([2000.0, 1, 1, 1]), np.array([[0.1]])
    P = sla.solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    x0 = np.array([0.5, 2.0, -0.3, 1.0])  # in, in/s
    u_lqr = float(-(K @ x0)[0])
    table = {"name": "M", "kind": "mpc", "horizon": 30, "Q": [0, 1, 1, 1], "R": 0.1,
             "output_weights": {"floor1": {"disp": 2000}}}
    u, _ = _mpc_first_move(table, x0)
    assert u == pytest.approx(u_lqr, rel=1e-4)
    # without the terminal cost a short horizon moves differently
    u_short, _ = _mpc_first_move({**table, "horizon": 3, "terminal": "none"}, x0)
    assert abs(u_short - u_lqr) > 1e-3 * abs(u_lqr)
    with pytest.raises(Exception, match=r"output_weights\.floor9\.disp: unknown output"):
        _mpc_first_move({**table, "output_weights": {"floor9.disp": 1}}, x0)
