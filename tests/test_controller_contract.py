"""The controller contract (reatool.control.base): tunables of an LQR design against
central differences of scipy's Riccati gains, design summaries against scipy and the
seed's anchors, which designs depend on the model, the registry's import errors."""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool.control import registry
from reatool.control.base import Controller, DesignContext
from reatool.control.registry import make_controller
from reatool.dynamics import build_plant, linearize, mechanical
from reatool.errors import InputError
from reatool.model import model_from_dict

MODELS = Path(__file__).resolve().parent.parent / "models"
KIP, INCH = 4448.2216152605, 0.0254
S_PP = np.array([8.4465, 3.0023, 252.6342, 5.4442])  # seed Ex. 6.1, poles {-1, -2, -3}
PSI_PP = np.array([-247.1900, -0.4162, 3.5027, 2.9695])  # its S A
K_EX51 = [-128.0780, 1.8746, 37.5252, 5.8866]


@pytest.fixture(scope="module")
def plant():
    d = tomllib.loads((MODELS / "sdof_tmd.toml").read_text())
    del d["story"][0]["hysteresis"]
    return build_plant(model_from_dict(d))


def ctx_of(plant, p=None, Ts=0.1):
    return DesignContext(plant=plant, linear=mechanical(linearize(plant, p=p)),
                         sample_time=Ts, dt=0.01)


def designed(plant, table, **ctx):
    c = make_controller(table, plant)
    c.design(ctx_of(plant, **ctx))
    return c


def care_gain(A, B, Q, R):
    P = sla.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def close(a, b, rtol):
    """Equal to ``rtol`` of the largest entry (central differences of an entry near zero
    carry round-off of that size)."""
    b = np.ravel(b)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * np.abs(b).max())


LQ = {"name": "LQ", "kind": "lqr", "Q": [2000, 1, 1, 1], "R": 0.1, "force_limit": 30}


def test_lqr_tunables_dK_dR_and_dQ_are_central_differences_of_scipy_care(plant):
    c = designed(plant, LQ)
    tun = c.tunables()
    lin = mechanical(linearize(plant))
    Q, R = np.asarray(c.Q, float), np.atleast_2d(c.R)
    K0 = care_gain(lin.A, lin.B, Q, R)
    np.testing.assert_allclose(tun.theta0[:4], K0.ravel(), rtol=1e-9)
    assert tun.theta0[4] == pytest.approx(30 * KIP)            # force_limit, last in θ
    R0, dtheta = tun.paths["controller.LQ.R"]
    assert R0 == pytest.approx(R[0, 0])
    h = 1e-4 * R0
    fd = (care_gain(lin.A, lin.B, Q, R + h) - care_gain(lin.A, lin.B, Q, R - h)) / (2 * h)
    close(dtheta[:4], fd, 1e-6)
    assert dtheta[4] == 0.0
    q0, dtheta = tun.paths["controller.LQ.Q.floor1.z"]
    E = np.zeros((4, 4))
    E[0, 0] = h = 1e-4 * q0
    fd = (care_gain(lin.A, lin.B, Q + E, R) - care_gain(lin.A, lin.B, Q - E, R)) / (2 * h)
    close(dtheta[:4], fd, 1e-6)
    lim, dtheta = tun.paths["controller.LQ.force_limit"]
    assert lim == pytest.approx(30 * KIP) and list(dtheta) == [0, 0, 0, 0, 1]


def test_lqr_model_derivative_is_the_slope_of_redesigns(plant):
    c = designed(plant, LQ)
    tun = c.tunables()
    Q, R = np.asarray(c.Q, float), np.atleast_2d(c.R)
    i = plant.param_names.index("story.floor1.stiffness")
    h = 1e-5 * plant.p0[i]
    gains = []
    for s in (1, -1):
        p = np.array(plant.p0, float)
        p[i] += s * h
        lin = mechanical(linearize(plant, p=p))
        gains.append(care_gain(lin.A, lin.B, Q, R))
    fd = (gains[0] - gains[1]) / (2 * h)
    close(tun.model_dtheta(i)[:4], fd, 1e-5)


def test_tunables_of_the_other_kinds(plant):
    P = designed(plant, {"name": "P", "kind": "proportional", "output": "floor1.disp",
                         "gain": 15})
    tun = P.tunables()
    assert tun.theta0 == pytest.approx([15 * KIP / INCH])
    assert list(tun.paths) == ["controller.P.gain"] and tun.note is None
    SF = designed(plant, {"name": "SF", "kind": "state-feedback", "gain": K_EX51})
    assert set(SF.tunables().paths) == {f"controller.SF.gain.{s}"
                                        for s in plant.measured_state_names}
    dLQ = designed(plant, {**LQ, "discrete": True})
    assert dLQ.tunables().note and not any(".Q." in p for p in dLQ.tunables().paths)
    SM = designed(plant, {"name": "SM", "kind": "sliding", "poles": [-1, -2, -3]})
    tun = SM.tunables()
    assert tun.law is None and tun.theta0.size == 0 and "held fixed" in tun.note
    assert designed(plant, {"name": "x", "kind": "passive"}).tunables().note is None


def test_depends_on_model(plant):
    tables = {
        "passive": ({"kind": "passive"}, False),
        "open-loop": ({"kind": "open-loop", "signal": [[0, 0], [1, 1]]}, False),
        "state-feedback": ({"kind": "state-feedback", "gain": K_EX51}, False),
        "feedforward": ({"kind": "feedforward", "gain": 0.12}, False),
        "P-disp": ({"kind": "proportional", "output": "floor1.disp", "gain": 1}, False),
        "P-stroke": ({"kind": "proportional", "output": "tmd.stroke", "gain": 1}, False),
        "lqr": ({"kind": "lqr", "Q": [1, 1, 1, 1], "R": 1}, True),
        "sliding": ({"kind": "sliding", "poles": [-1, -2, -3]}, True),
        "mpc": ({"kind": "mpc", "Q": [1, 1, 1, 1], "R": 1}, True),
        "neural": ({"kind": "neural", "inputs": ["floor1.disp"], "input_scale": 1,
                    "output_gain": 10}, True),
        "fuzzy": ({"kind": "fuzzy", "inputs": ["floor1.disp", "floor1.vel"],
                   "training": {"controller": {"kind": "passive"}, "duration": 1.0}}, True),
        "generation": ({"kind": "generation", "command": 1.0}, False),
        "generation-lqr": ({"kind": "generation", "command": 1.0,
                            "safety": {"output": "floor1.disp", "limit": 1.0,
                                       "controller": "LQ"}}, True),
        "generation-P": ({"kind": "generation", "command": 1.0,
                          "safety": {"output": "floor1.disp", "limit": 1.0,
                                     "controller": {"kind": "proportional",
                                                    "output": "floor1.drift", "gain": 1}}},
                         False),
    }
    siblings = [LQ]
    for name, (table, expected) in tables.items():
        c = make_controller({"name": name, **table}, plant, siblings=siblings)
        assert c.depends_on_model is expected, name


def test_designed_is_set_by_design(plant):
    c = make_controller(LQ, plant)
    assert not c.designed
    with pytest.raises(Exception, match="before design"):
        c.law(np.zeros(4), None, None, 0.0)
    c.design(ctx_of(plant))
    assert c.designed and c.context is not None
    bad = make_controller({"name": "P", "kind": "proportional", "output": "floor1.disp",
                           "gain": 1}, plant)
    bad.output = "nope"
    with pytest.raises(InputError):
        bad.design(ctx_of(plant))
    assert not bad.designed


def test_design_summary_lqr_against_scipy_and_the_seed(plant):
    s = designed(plant, LQ).design_summary()
    np.testing.assert_allclose(s["gain"], [K_EX51], rtol=1e-4)          # Ex. 5.1, file units
    lin = mechanical(linearize(plant))
    K = care_gain(lin.A, lin.B, np.diag(1 / plant.measured_state_scale ** 2) *
                  np.diag([2000.0, 1, 1, 1]), np.array([[0.1 / KIP ** 2]]))
    np.testing.assert_allclose(s["si"]["gain"], K, rtol=1e-7)
    poles = sorted(np.linalg.eigvals(lin.A - lin.B @ K), key=lambda z: (z.real, z.imag))
    np.testing.assert_allclose([complex(*p) for p in s["closed_loop_poles"]], poles,
                               rtol=1e-8)
    assert s["units"]["state"] == ["in", "in", "in/s", "in/s"]
    # sampled: the discrete design's poles, log(z)/T
    s = designed(plant, {**LQ, "discrete": True}).design_summary()
    Ad, Bd = (np.asarray(m) for m in _zoh(lin.A, lin.B, 0.1))
    Qs = np.diag([2000.0, 1, 1, 1]) / np.outer(plant.measured_state_scale,
                                               plant.measured_state_scale)
    Rs = np.array([[0.1 / KIP ** 2]])
    P = sla.solve_discrete_are(Ad, Bd, Qs, Rs)
    Kd = np.linalg.solve(Rs + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(s["si"]["gain"], Kd, rtol=1e-7)
    z = sorted(np.linalg.eigvals(Ad - Bd @ Kd), key=lambda v: (v.real, v.imag))
    np.testing.assert_allclose(sorted([complex(*p) for p in s["discrete_poles"]],
                                      key=lambda v: (v.real, v.imag)), z, rtol=1e-7)


def _zoh(A, B, T):
    n, m = B.shape
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * T)
    return E[:n, :n], E[:n, n:]


def test_mpc_summary_is_the_dare_gain(plant):
    c = designed(plant, {"name": "M", "kind": "mpc", "Q": [2000, 1, 1, 1], "R": 0.1,
                         "horizon": 10})
    s = c.design_summary()
    lin = mechanical(linearize(plant))
    Ad, Bd = _zoh(lin.A, lin.B, 0.1)
    Qs = np.asarray(c.Q, float)
    Rs = np.atleast_2d(c.R)
    P = sla.solve_discrete_are(Ad, Bd, Qs, Rs)
    Kd = np.linalg.solve(Rs + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(s["si"]["gain"], Kd, rtol=1e-7)
    assert s["horizon"] == 10 and "discrete_poles" in s


def test_design_summary_sliding_at_the_seeds_scale(plant):
    s = designed(plant, {"name": "SM", "kind": "sliding", "poles": [-1, -2, -3]}
                 ).design_summary()
    np.testing.assert_allclose(np.ravel(s["surface"]), S_PP, rtol=2e-4)   # Ex. 6.1
    np.testing.assert_allclose(np.ravel(s["SA"]), PSI_PP, rtol=3e-4, atol=1e-4)
    np.testing.assert_allclose(sorted(p[0] for p in s["closed_loop_poles"]), [-3, -2, -1],
                               rtol=1e-8)


def test_design_summary_feedforward_and_passive(plant):
    s = designed(plant, {"name": "FF", "kind": "feedforward", "gain": 0.12}).design_summary()
    assert s["feedforward_gain"] == [[pytest.approx(0.12)]]
    assert np.all(np.asarray(s["gain"]) == 0)
    with pytest.raises(InputError, match="no gain"):
        designed(plant, {"name": "x", "kind": "passive"}).design_summary()


def test_unknown_kind_lists_the_kinds_without_importing_them(plant):
    with pytest.raises(InputError) as info:
        make_controller({"kind": "pid"}, plant)
    assert info.value.key == "controller.kind"
    for kind in registry.known_kinds():
        assert kind in info.value.reason


def test_an_import_error_is_reported_as_what_it_is(plant, monkeypatch):
    real = importlib.import_module

    def missing_package(name, *args):
        if name.endswith("neural"):
            raise ModuleNotFoundError("No module named 'torch'", name="torch")
        return real(name, *args)

    monkeypatch.setattr(registry.importlib, "import_module", missing_package)
    table = {"kind": "neural", "inputs": ["floor1.disp"], "input_scale": 1,
             "output_gain": 10}
    with pytest.raises(InputError, match="'neural' needs the package 'torch'"):
        make_controller(table, plant)

    def broken(name, *args):
        if name.endswith("neural"):
            raise NameError("name 'np' is not defined")
        return real(name, *args)

    monkeypatch.setattr(registry.importlib, "import_module", broken)
    with pytest.raises(NameError):                     # a bug, not an unknown kind
        make_controller(table, plant)


def test_circular_references_are_an_input_error(plant):
    a = {"name": "G", "kind": "generation", "command": 1.0,
         "safety": {"output": "floor1.disp", "limit": 1.0, "controller": "F"}}
    b = {"name": "F", "kind": "fuzzy", "inputs": ["floor1.disp", "floor1.vel"],
         "training": {"controller": "G", "duration": 1.0}}
    with pytest.raises(InputError, match="circular"):
        make_controller(a, plant, siblings=[a, b])


def test_the_base_class_is_passive(plant):
    c = Controller(name="x")
    c.design(ctx_of(plant))
    u, z = c.law(np.zeros(4), np.zeros(2), c.initial_state(), 0.0)
    assert list(u) == [0.0] and c.designed


def test_named_references_follow_the_swept_study(tmp_path):
    from reatool.sweep import prepare_sweep
    from reatool.sweep.run import point_study

    text = (Path(__file__).resolve().parent.parent / "studies" /
            "ex10_2_torque_sweep.toml").read_text()
    text = text.replace('command = 50.0            # kip*in (swept)',
                        'command = 50.0\nsafety = { output = "floor1.disp", limit = 0.05, '
                        'controller = "LQ" }')
    text = text.replace('"../models/', f'"{MODELS}/')
    text = text.split("[[sweep]]")[0] + (
        '[[controller]]\nname = "LQ"\nkind = "lqr"\nQ = [2000, 1, 1, 1]\nR = 0.1\n\n'
        '[[sweep]]\npath = "controller.LQ.R"\nvalues = [100.0]\n')
    f = tmp_path / "s.toml"
    f.write_text(text)
    setup = prepare_sweep(f)
    st = point_study(setup, {"controller.LQ.R": 100.0})
    kip_in = KIP * INCH
    safety = st.controller("GEN").safety.controller
    assert np.atleast_2d(safety.R)[0, 0] == pytest.approx(100.0 / kip_in ** 2, rel=1e-12)
    # a model parameter swept: the controllers are rebuilt, the name still found
    f.write_text(text.replace('path = "controller.LQ.R"\nvalues = [100.0]',
                              'path = "damper.tmd.mass"\nvalues = [2.2]'))
    st = point_study(prepare_sweep(f), {"damper.tmd.mass": 2.2})
    assert st.controller("GEN").safety.controller.kind == "lqr"
