"""Frequency responses of a study's linear loops (``reatool frequency``), checked against
python-control on systems built here from the exported linearisation and gains."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import reatool as rt
from reatool.analysis.covariance import NotLinearLoop
from reatool.analysis.frequency import _Resolvent, bode_figure, frequency_response
from reatool.cli import main

control = pytest.importorskip("control")

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "rms_kanai_tajimi.toml"
LQ = ('[[controller]]\nname = "LQ"\nkind = "lqr"\nQ = { default = 0.0, "floor1.z" = 1e5, '
      '"floor8.z" = 1e5 }\nR = 0.0001\n')


def _write(tmp_path, controllers, dt=0.01, sample_time=0.01):
    f = tmp_path / "s.toml"
    f.write_text(f'model = "{ROOT / "models" / "fixed8_tmd.toml"}"\nnonlinear = false\n'
                 f"duration = 10.0\ndt = {dt}\nsample_time = {sample_time}\n\n"
                 '[[excitation]]\nkind = "kanai-tajimi"\nfrequency = "15.6 rad/s"\n'
                 f'damping = 0.6\nS0 = "0.01 m^2/s^3"\nrecord_dt = {dt}\n\n{controllers}')
    return f


def _reference(study, ctrl, output, e_w, e_u):
    """The loop as control.ss from rt.linear_model and rt.controller_system."""
    lm = rt.linear_model(study.plant)
    A, B, E = (np.asarray(m, float) for m in (lm.A, lm.B, lm.E))
    C, D, F = (np.asarray(m, float) for m in (lm.C, lm.D, lm.F))
    Kx = np.zeros((B.shape[1], A.shape[0]))
    Kw = np.zeros((B.shape[1], E.shape[1]))
    dist = [s.replace(".", "__") for s in lm.disturbances]
    states = [s.replace(".", "__") for s in lm.states]
    if ctrl.kind != "passive":  # passive: no law (u = 0)
        K = rt.controller_system(ctrl)
        for j, lab in enumerate(K.input_labels):
            if lab in dist:
                Kw[:, dist.index(lab)] = K.D[:, j]
            else:
                Kx[:, states.index(lab)] = K.D[:, j]
    r = list(lm.outputs).index(output)
    bs = E @ e_w + B @ (Kw @ e_w + e_u)
    sys = control.ss(A + B @ Kx, bs.reshape(-1, 1), (C[r] + D[r] @ Kx).reshape(1, -1),
                     [[F[r] @ e_w + D[r] @ (Kw @ e_w + e_u)]])
    return sys, (A, B, E, C, D, F, Kx, Kw, r)


def _close(r, G, tol=1e-9):
    """Magnitude and phase of ``r`` against the complex ``G``: the response to ``tol`` of
    its peak, the phase to ``tol`` rad where ``|G|`` is above 1e-3 of the peak (further
    below, the rounding of a cancellation shows in the angle)."""
    peak = np.abs(G).max()
    assert np.max(np.abs(r.magnitude * np.exp(1j * np.radians(r.phase_deg)) - G)) \
        <= tol * peak
    assert np.max(np.abs(r.magnitude - np.abs(G))) <= tol * peak
    big = np.abs(G) > 1e-3 * peak
    dphi = np.angle(np.exp(1j * (np.radians(r.phase_deg[big]) - np.angle(G[big]))))
    assert np.max(np.abs(dphi)) < tol


@pytest.mark.parametrize("inp", ["ground", "tmd.force"])
def test_continuous_loops_equal_python_control(inp):
    study = rt.load_study(STUDY)
    plant = study.plant
    f = np.logspace(-2, 1.5, 300)
    nw, nu = plant.n_w, plant.n_u
    e_w = np.asarray(plant.ground_loading(), float) if inp == "ground" else np.zeros(nw)
    e_u = np.zeros(nu) if inp == "ground" else np.eye(nu)[plant.input_names.index(inp)]
    for c in study.controllers:
        r = frequency_response(plant, c, study.options, "floor8.acc", inp, f,
                               nonlinear=study.nonlinear, excitations=study.excitations)
        sys, (A, B, E, C, D, F, Kx, Kw, row) = _reference(study, c, "floor8.acc", e_w, e_u)
        resp = control.frequency_response(sys, 2 * np.pi * f)
        G = np.asarray(resp.complex).ravel()
        assert r.form == "continuous"
        _close(r, G)
        # H2 from a Lyapunov solution here; Hinf above the max of a dense grid
        Ac = sys.A
        if abs(sys.D[0, 0]) == 0:
            P = sla.solve_continuous_lyapunov(Ac, -sys.B @ sys.B.T)
            assert r.h2 == pytest.approx(float(np.sqrt((sys.C @ P @ sys.C.T)[0, 0])),
                                         rel=1e-8)
        else:
            assert r.h2 == np.inf
        dense = np.abs(np.asarray(control.frequency_response(
            sys, np.logspace(-3, 3, 200000)).complex).ravel()).max()
        assert dense <= r.hinf * (1 + 1e-9)
        assert r.hinf == pytest.approx(dense, rel=1e-5)


def test_sampled_lqr_equals_discretised_loop(tmp_path):
    f = _write(tmp_path, LQ.replace('R = 0.0001\n', 'R = 0.0001\ndiscrete = true\n'),
               dt=0.02, sample_time=0.02)
    study = rt.load_study(f)
    plant, c = study.plant, study.controllers[0]
    fr = np.logspace(-2, np.log10(20.0), 200)
    r = frequency_response(plant, c, study.options, "floor8.disp", "ground", fr,
                           nonlinear=False, excitations=study.excitations)
    assert r.form == "sampled" and r.sample_time == pytest.approx(0.02)
    lm = rt.linear_model(plant)
    A, B, E = (np.asarray(m, float) for m in (lm.A, lm.B, lm.E))
    C, D = np.asarray(lm.C, float), np.asarray(lm.D, float)
    K = rt.controller_system(c)
    Kx = np.zeros((B.shape[1], A.shape[0]))
    names = [s.replace(".", "__") for s in lm.states]
    for j, lab in enumerate(K.input_labels):
        Kx[:, names.index(lab)] = K.D[:, j]
    g = np.asarray(plant.ground_loading(), float)
    row = list(lm.outputs).index("floor8.disp")
    open_loop = control.ss(A, np.hstack([B, (E @ g).reshape(-1, 1)]), C[row:row + 1],
                           np.hstack([D[row:row + 1], [[0.0]]]))
    d = control.c2d(open_loop, 0.02, "zoh")
    nu = B.shape[1]
    loop = control.ss(d.A + d.B[:, :nu] @ Kx, d.B[:, nu:], d.C + d.D[:, :nu] @ Kx,
                      d.D[:, nu:], 0.02)
    G = np.asarray(control.frequency_response(loop, 2 * np.pi * fr).complex).ravel()
    _close(r, G)
    P = sla.solve_discrete_lyapunov(loop.A, loop.B @ loop.B.T)
    h2 = float(np.sqrt((loop.C @ P @ loop.C.T + loop.D @ loop.D.T)[0, 0]))
    assert r.h2 == pytest.approx(h2, rel=1e-8)
    w = np.linspace(0, np.pi / 0.02, 200001)
    dense = np.abs(np.asarray(control.frequency_response(loop, w).complex).ravel()).max()
    assert dense <= r.hinf * (1 + 1e-9) and r.hinf == pytest.approx(dense, rel=1e-5)


def test_frequency_command_json_and_figure(tmp_path, capsys):
    assert main(["frequency", str(STUDY), "--output", "floor8.acc", "--input", "ground",
                 "--points", "40", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["controller"] for r in out["runs"]] == ["passive", "LQ"]
    for r in out["runs"]:
        assert len(r["frequency_hz"]) == len(r["magnitude"]) == len(r["phase_deg"]) == 40
        assert r["form"] == "continuous" and r["hinf"] >= max(r["magnitude"])
    # the LQ loop damps the resonance of the passive one
    assert out["runs"][1]["hinf"] < out["runs"][0]["hinf"]
    assert (tmp_path / "bode.png").stat().st_size > 0
    study = rt.load_study(STUDY)
    fig = bode_figure([frequency_response(study.plant, study.controllers[0], study.options,
                                          "floor8.acc", "ground", [0.5, 1.0])])
    assert len(fig.axes) == 2


@pytest.mark.parametrize("args, what", [
    (["--output", "floor99.acc", "--input", "ground"], "floor99.acc"),
    (["--output", "floor8.acc", "--input", "roof.force"], "roof.force"),
    (["--output", "floor8.acc", "--input", "ground", "--points", "0"], "no points"),
    (["--output", "floor8.acc", "--input", "ground", "--fmin", "2", "--fmax", "1"],
     "no points"),
])
def test_bad_input_is_one_line(args, what, capsys):
    assert main(["frequency", str(STUDY), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and what in err and "Traceback" not in err


def test_nonlinear_controller_is_refused(tmp_path, capsys):
    f = _write(tmp_path, LQ.replace("R = 0.0001\n", "R = 0.0001\nforce_limit = 100.0\n"))
    assert main(["frequency", str(f), "--output", "floor8.acc", "--input", "ground"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a linear law" in err
    assert "transfer function" in err


def test_sixty_story_wind_loop_is_fast_and_equals_python_control():
    """The 122-state closed loop of the 60-story study: a modal evaluation (one
    eigen-decomposition, not one dense solve per frequency: the latter took minutes here)."""
    study = rt.load_study(ROOT / "studies" / "wind_60story.toml")
    plant, c = study.plant, study.controllers[0]
    f = np.logspace(-2, 0.5, 60)
    t0 = time.perf_counter()
    r = frequency_response(plant, c, study.options, "floor60.acc", "wind", f,
                           nonlinear=False, excitations=study.excitations)
    assert time.perf_counter() - t0 < 30.0
    e_w = np.asarray(plant.wind_loading(), float) @ np.ones(len(plant.loaded_levels))
    sys, _ = _reference(study, c, "floor60.acc", e_w, np.zeros(plant.n_u))
    G = np.asarray(control.frequency_response(sys, 2 * np.pi * f).complex).ravel()
    _close(r, G)


def test_nearly_defective_loop_falls_back_to_a_solve():
    """A Jordan block (eigenvectors parallel): the Hessenberg solve, equal to python-control."""
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    B, C = np.array([[0.0], [0.0], [1.0]]), np.array([[1.0, 0.0, 0.0]])
    f = np.logspace(-2, 1, 50)
    res = _Resolvent(A, B, C, 0.5, None)
    assert not res.modal
    G = np.asarray(control.frequency_response(control.ss(A, B, C, [[0.5]]),
                                              2 * np.pi * f).complex).ravel()
    np.testing.assert_allclose(res(f), G, rtol=1e-12, atol=1e-14)
    # the closed form 1/(s+1)^3 + 0.5
    s = 2j * np.pi * f
    np.testing.assert_allclose(res(f), 1 / (s + 1) ** 3 + 0.5, rtol=1e-12)


def test_frequency_command_says_why_h2_is_infinite(capsys):
    """An actuator force reaches the absolute acceleration directly (D != 0, checked
    here on the exported linearisation): H2 is infinite, and the line says why."""
    study = rt.load_study(STUDY)
    lm = rt.linear_model(study.plant)
    D = np.asarray(lm.D)[lm.outputs.index("floor8.acc"), lm.inputs.index("tmd.force")]
    assert D != 0
    assert main(["frequency", str(STUDY), "--output", "floor8.acc", "--input", "tmd.force",
                 "--points", "20"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert all("H2 = inf (direct feedthrough of the input), Hinf = " in ln for ln in lines)
    assert main(["frequency", str(STUDY), "--output", "floor8.acc", "--input", "ground",
                 "--points", "20"]) == 0
    assert "feedthrough" not in capsys.readouterr().out


_SENSORS = [{"name": "a1", "measures": "floor1.acc", "noise": 0.05, "seed": 3,
             "filter": {"kind": "butterworth", "order": 2, "cutoff": "8 Hz"},
             "gain_error": 0.03},
            {"name": "s", "measures": "tmd.stroke", "noise": 1e-3, "seed": 4}]


def _reading_reference(plant, c, output, e_w, e_u, T):
    """The sampled loop of a controller on sensors, interconnected by python-control from
    the zero-order-hold plant (control.c2d of rt.linear_model), a one-sample delay of the
    held input where the sensors read it, the sensors' filters and gain errors, and the
    exported controller from readings to command (rt.controller_system)."""
    lm = rt.linear_model(plant)
    A, B, E = (np.asarray(m, float) for m in (lm.A, lm.B, lm.E))
    C, D, F = (np.asarray(m, float) for m in (lm.C, lm.D, lm.F))
    sa = c.sensor_array
    rows = [list(lm.outputs).index(s.measures) for s in sa.specs]
    r = list(lm.outputs).index(output)
    nu, ns = B.shape[1], len(rows)
    g = (E @ e_w).reshape(-1, 1)
    # plant inputs: the applied input, the channel in; outputs: the measured signals without
    # their input term (the sensors read the held input: added through the delay), the output
    P = control.c2d(control.ss(A, np.hstack([B, g]), np.vstack([C[rows], C[r:r + 1]]),
                               np.vstack([np.hstack([0 * D[rows], F[rows] @ e_w[:, None]]),
                                          np.hstack([D[r:r + 1], F[r:r + 1] @ e_w[:, None]])])),
                    T, "zoh")
    P = control.ss(P.A, P.B, P.C, P.D, T, inputs=[f"ua{i}" for i in range(nu)] + ["in"],
                   outputs=[f"m0_{i}" for i in range(ns)] + ["y"])
    delay = control.ss(np.zeros((nu, nu)), np.eye(nu), np.eye(nu), np.zeros((nu, nu)), T,
                       inputs=[f"ua{i}" for i in range(nu)],
                       outputs=[f"up{i}" for i in range(nu)])
    Dm = control.ss([], [], [], np.hstack([np.eye(ns), D[rows]]), T,
                    inputs=[f"m0_{i}" for i in range(ns)] + [f"up{i}" for i in range(nu)],
                    outputs=[f"m{i}" for i in range(ns)])
    gain = np.diag([1.0 + s.gain_error for s in sa.specs])
    K = rt.controller_system(c)
    filt = control.ss(sa.Af, sa.Bf, gain @ sa.Cf, gain @ sa.Df, T,
                      inputs=[f"m{i}" for i in range(ns)], outputs=list(K.input_labels))
    add = control.ss([], [], [], np.hstack([np.eye(nu), e_u[:, None]]), T,
                     inputs=list(K.output_labels) + ["in"],
                     outputs=[f"ua{i}" for i in range(nu)])
    return control.interconnect([P, delay, Dm, filt, K, add], inplist=["in"], outlist=["y"],
                                dt=T)


@pytest.mark.parametrize("kind,form,inp", [("lqg", "current", "ground"),
                                           ("lqg", "predictor", "tmd.force"),
                                           ("h2", "current", "ground")])
def test_loops_on_sensors_equal_the_interconnected_sampled_loop(kind, form, inp):
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    T = 0.02
    if kind == "lqg":
        c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                          sensors=_SENSORS, process_noise=1.0, form=form)
    else:
        c = rt.controller(plant, "h2", name="H2", R=0.1, sensors=_SENSORS, form=form,
                          output_weights={"floor1.drift": 2000.0, "floor1.acc": 1.0},
                          process_noise=1.0)
    opts = rt.RunOptions(duration=10.0, dt=T, sample_time=T)
    nw, nu = plant.n_w, plant.n_u
    e_w = np.asarray(plant.ground_loading(), float) if inp == "ground" else np.zeros(nw)
    e_u = np.zeros(nu) if inp == "ground" else np.eye(nu)[plant.input_names.index(inp)]
    fr = np.logspace(-2, np.log10(0.49 / T), 300)
    r = frequency_response(plant, c, opts, "floor1.disp", inp, fr, nonlinear=False)
    assert r.form == "sampled" and r.sample_time == pytest.approx(T)
    ref = _reading_reference(plant, c, "floor1.disp", e_w, e_u, T)
    G = np.asarray(control.frequency_response(ref, 2 * np.pi * fr).complex).ravel()
    _close(r, G, tol=1e-8)
    # H2 as the impulse response's energy (its gains span seven decades in SI: a Lyapunov
    # solution of the unbalanced loop keeps only a few digits)
    x, energy = ref.B[:, 0].copy(), float(ref.D[0, 0]) ** 2
    for _ in range(20000):
        energy += float(ref.C[0] @ x) ** 2
        x = ref.A @ x
    assert r.h2 == pytest.approx(np.sqrt(energy), rel=1e-8)
    w = np.linspace(0, np.pi / T, 100001)
    dense = np.abs(np.asarray(control.frequency_response(ref, w).complex).ravel()).max()
    assert dense <= r.hinf * (1 + 1e-9) and r.hinf == pytest.approx(dense, rel=1e-5)


def test_shipped_lqg_study_gives_every_loop_a_response(capsys):
    code = main(["frequency", str(ROOT / "studies" / "eval_fixed8_rea_lqg.toml"), "--output",
                 "floor8.drift", "--input", "ground", "--points", "40", "--json"])
    assert code == 0
    runs = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["runs"]}
    assert set(runs) == {"passive", "LQ", "LQG", "H2", "LQG-roof"}
    for name in ("LQG", "H2", "LQG-roof"):
        assert runs[name]["form"] == "sampled" and 0 < runs[name]["h2"] < np.inf


def test_a_gain_error_of_the_stroke_sensor_destabilises_the_lqg():
    """The claim of the sensors page: the loop's spectral radius (of the matrix the
    interconnected reference steps) 0.994 without, 1.005 with a 3 % stroke gain error; the
    frequency response's norms are then infinite."""
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    T = 0.02
    opts = rt.RunOptions(duration=10.0, dt=T, sample_time=T)
    e_w = np.asarray(plant.ground_loading(), float)
    radius = {}
    for err in (0.0, 0.03):
        sensors = [dict(_SENSORS[0], gain_error=0.0), dict(_SENSORS[1], gain_error=err)]
        c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                          sensors=sensors, process_noise=1.0)
        r = frequency_response(plant, c, opts, "floor1.disp", "ground", [0.5],
                               nonlinear=False)
        ref = _reading_reference(plant, c, "floor1.disp", e_w, np.zeros(plant.n_u), T)
        radius[err] = float(np.abs(np.linalg.eigvals(ref.A)).max())
        assert (r.h2 == np.inf) == (radius[err] > 1)
    assert radius[0.0] == pytest.approx(0.994, abs=5e-4)
    assert radius[0.03] == pytest.approx(1.005, abs=5e-4)


def test_lqg_on_every_state_with_vanishing_noise_tends_to_the_sampled_lqr():
    """Every state measured, the noise shrinking: the LQG's sampled loop tends to the
    discrete LQR's, whose response the other branch of the command gives (the gap falls
    with the noise's variance)."""
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    T = 0.02
    opts = rt.RunOptions(duration=10.0, dt=T, sample_time=T)
    fr = np.logspace(-1, np.log10(0.45 / T), 120)
    lqr = rt.controller(plant, "lqr", name="LQR", Q=[2000, 1, 1, 1], R=0.1, discrete=True)
    want = frequency_response(plant, lqr, opts, "floor1.drift", "ground", fr, nonlinear=False)
    G = want.magnitude * np.exp(1j * np.radians(want.phase_deg))
    gaps = []
    for eps in (1e-4, 1e-6):
        sensors = [{"name": n, "measures": m, "noise": eps, "seed": i + 1}
                   for i, (n, m) in enumerate((("d1", "floor1.disp"), ("v1", "floor1.vel"),
                                               ("s1", "tmd.stroke"),
                                               ("w1", "tmd.stroke_velocity")))]
        c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1, discrete=True,
                          sensors=sensors, process_noise=1.0, state_noise=1e-3)
        r = frequency_response(plant, c, opts, "floor1.drift", "ground", fr, nonlinear=False)
        got = r.magnitude * np.exp(1j * np.radians(r.phase_deg))
        gaps.append(float(np.max(np.abs(got - G)) / np.max(np.abs(G))))
    assert gaps[1] < 1e-9 and gaps[1] < gaps[0] / 3000  # 5.1e-8, 5.7e-12


def test_a_loop_on_sensors_with_a_delay_is_refused_in_one_line():
    """Its estimator models the delay, which the transfer function leaves out: the loop
    without it would not be the one that runs."""
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    c = rt.controller(plant, "lqg", name="LQG", Q=[2000, 1, 1, 1], R=0.1,
                      sensors=_SENSORS, process_noise=1.0)
    opts = rt.RunOptions(duration=10.0, dt=0.01, sample_time=0.02, delay=0.01)
    with pytest.raises(NotLinearLoop, match="actuator delay of 0.01 s: its estimator's "
                       "model holds the delay"):
        frequency_response(plant, c, opts, "floor1.disp", "ground", [0.5], nonlinear=False)
