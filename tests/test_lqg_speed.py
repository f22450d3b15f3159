"""Estimator loops at the speed of full-state ones: the run checks read the law's gain
without the margins' frequency sweep, and the modal engine steps a linear estimator
loop (plant, sensor filters, estimate) with the sensor noise as an input sequence."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from test_scale import FIELDS, building, quake, rel, wind8

import reatool as rt
from reatool.cli import main
from reatool.control import estimator, margins
from reatool.dynamics.sensors import generator_sequence
from reatool.numerics import compiler_available
from reatool.simulation import ClosedLoop, design
from reatool.simulation._modal import state_law
from reatool.simulation.diagnosis import linear_gain, loop_spectral_radius
from reatool.simulation.options import RunOptions

ROOT = Path(__file__).resolve().parent.parent
Q8 = {"default": 0.0, **{f"floor{i}.z": 1e5 for i in range(1, 9)}}


@pytest.fixture(scope="module")
def plant8():
    return rt.build_plant(rt.load_model(ROOT / "models/fixed8_tmd.toml"), hysteresis=False)


def same(r1, r2, tol: float) -> None:
    """Every record of two runs equal to ``tol`` (relative to the largest value)."""
    for f in FIELDS:
        a, b = getattr(r1, f), getattr(r2, f)
        assert a.shape == b.shape, f
        if b.size:
            assert rel(a, b) <= tol, (f, rel(a, b))


def _lqg(plant, sensors, **keys):
    return rt.controller(plant, "lqg", name="LQG", Q=Q8, R=1e-4, sensors=sensors,
                         process_noise=1.0, **keys)


def test_the_run_checks_read_an_lqg_gain_without_its_margins(plant8, monkeypatch):
    """The spectral radius a run reports for a nominal LQG (its whole loop's) equals its
    LQR gain's on the sampled model, the estimator's poles being faster (scipy's expm and
    eigenvalues here); the margins' sweep of 4000 frequencies (most of an LQG run's time)
    is not needed for it."""
    sensors = [{"name": "a8", "measures": "floor8.acc", "noise": 0.02, "seed": 1},
               {"name": "s", "measures": "tmd.stroke", "noise": 1e-4, "seed": 2}]
    c = rt.design(plant8, _lqg(plant8, sensors), sample_time=0.01, nonlinear=False)
    lq = rt.design(plant8, rt.controller(plant8, "lqr", name="LQ", Q=Q8, R=1e-4),
                   sample_time=0.01, nonlinear=False)

    def refuse(*args, **kwargs):
        raise AssertionError("margins computed")

    monkeypatch.setattr(margins, "_response", refuse)
    K = linear_gain(c)
    assert K is not None and np.allclose(K, lq.K, rtol=1e-12, atol=0)
    lin = rt.mechanical(rt.linearize(plant8))
    n, m = lin.A.shape[0], lin.B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = lin.A, lin.B
    E = sla.expm(M * 0.01)
    rho = max(abs(np.linalg.eigvals(E[:n, :n] - E[:n, n:] @ K)))
    assert abs(loop_spectral_radius(c, 0.01) - rho) < 1e-9


# --- the modal engine for estimator loops -------------------------------------------------

def _tall_lqg(n: int = 15):
    plant = building(n)  # 2 n + 2 states: above the modal engine's threshold
    Q = {"default": 0.0, **{f"floor{i}.z": 1e5 for i in range(1, n + 1)}}
    sensors = [{"name": "roof", "measures": f"floor{n}.disp", "noise": 2e-3, "seed": 1},
               {"name": "mid", "measures": f"floor{n // 2}.disp", "noise": 2e-3, "seed": 4},
               {"name": "stroke", "measures": "tmd.stroke", "noise": 1e-3, "seed": 2}]
    lqg = rt.controller(plant, "lqg", name="LQG", Q=Q, R=1e-4, sensors=sensors,
                        process_noise=1.0)
    lq = rt.controller(plant, "lqr", name="LQ", Q=Q, R=1e-4)
    return plant, lqg, lq


@pytest.fixture(scope="module")
def tall():
    plant, lqg, lq = _tall_lqg()
    opt = RunOptions(8.0, 0.01, 0.01, energy=False)
    loops = {}
    for c in (lqg, lq):
        d = design(plant, c, opt, [wind8()])
        loops[c.name] = ClosedLoop(plant, d, opt)
    return loops


def test_an_lqg_loop_on_the_modal_engine_equals_the_compiled_one(tall):
    """Plant, estimate and held input as one linear system, the sensors' noise an input
    sequence: records, final run state (estimate, noise generators) to 1e-9 of the
    stepping engine's, for records of different lengths in one call."""
    loop = tall["LQG"]
    ml = loop.modal_loop
    assert ml is not None and ml.state is not None
    assert ml.state.exo.size == 3  # the three noise generators step on their own
    sets = [[quake(1, 8.0)], [quake(2, 8.0).scaled(2.0)], [wind8()]]
    durations = [8.0, 5.0, 8.0]
    modal = loop.run_batch(sets, durations=durations, engine="modal")
    ref = loop.run_batch(sets, durations=durations, engine="blas")
    for a, b in zip(modal, ref, strict=True):
        assert a.info["engine"] == "modal" and b.info["engine"] == "blas"
        same(a, b, 1e-9)
        fa, fb = a.final, b.final
        assert rel(fa.z, fb.z) < 1e-9 and rel(fa.x, fb.x) < 1e-9
        assert np.array_equal(fa.z[-3:], fb.z[-3:])  # the generators' integer states
    if compiler_available():
        c = loop.run_batch(sets[:1], durations=durations[:1], engine="compiled")[0]
        same(modal[0], c, 1e-9)


def test_an_lqg_run_continued_on_the_modal_engine_is_the_whole_run(tall):
    """The run state the modal engine ends in (the estimate, the held input formed from
    the last sample, the generators) continues the run as the stepping engine does."""
    loop = tall["LQG"]
    ex = [quake(3, 8.0)]
    whole = loop.run(ex, engine="blas")
    opt = RunOptions(4.0, 0.01, 0.01, energy=False)
    first = ClosedLoop(loop.plant, loop.controller, opt)
    a = first.run(ex, engine="modal")
    second = ClosedLoop(loop.plant, loop.controller, opt, t0=4.0)
    b = second.run(ex, engine="modal", initial=a.final)
    assert rel(np.vstack([a.x, b.x]), whole.x) < 1e-9
    assert rel(np.concatenate([a.u, b.u]), whole.u) < 1e-9


def test_auto_takes_the_modal_engine_for_an_lqg_where_it_does_for_the_lqr(tall):
    picks = {cols: {name: tall[name].engine(columns=cols) for name in ("LQ", "LQG")}
             for cols in (1, 8, 44)}
    assert picks[44]["LQ"] == "modal"
    for got in picks.values():
        assert (got["LQG"] == "modal") == (got["LQ"] == "modal"), picks


def test_a_noise_term_is_read_as_an_input_sequence():
    """The state law of a hand-written controller: an integrator of the first state,
    plus a free generator that the command reads nonlinearly (a square of its state)."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 2), ("w", 1), ("z", 2), ("t", 1),
                                                   ("p", 1)))
    u = -3.0 * x[0] - 0.5 * z[0] + 2.0 * w[0] + z[1] ** 2
    zn = ca.vertcat(0.9 * z[0] + x[1], ca.fmod(7.0 * z[1], 11.0))
    law = state_law(ca.Function("c", [x, w, z, t, p], [u, zn]), np.zeros(1),
                    np.array([0.0, 3.0]))
    assert law is not None
    assert law.lin.tolist() == [0] and law.exo.tolist() == [1] and law.out.size == 0
    np.testing.assert_array_equal(law.K, [[-3.0, 0.0, -0.5], [0.0, 1.0, 0.9]])
    np.testing.assert_array_equal(law.Kw, [[2.0], [0.0]])
    ZE, E = law.sequence(np.array([3.0]), np.arange(4) * 0.1)
    seq = [3.0]
    for _ in range(4):
        seq.append((7.0 * seq[-1]) % 11.0)
    np.testing.assert_array_equal(ZE.ravel(), seq)
    H = law.c + E @ law.P.T  # the terms h of the command and the integrator
    np.testing.assert_allclose(H[:, 0], np.array(seq[:4]) ** 2, rtol=1e-14, atol=0)
    np.testing.assert_allclose(H[:, 1], 0.0, rtol=0, atol=1e-14)
    # a limit on the command: not affine
    lim = ca.Function("c", [x, w, z, t, p], [ca.fmin(ca.fmax(u, -1), 1), zn])
    assert state_law(lim, np.zeros(1), np.array([0.0, 3.0])) is None


def test_the_same_kalman_filter_is_designed_once_with_the_same_numbers(plant8, monkeypatch):
    """An evaluation designs an LQG afresh for every record: the filter's Riccati
    equation is solved once for the same model and noise, the gains equal a design
    without the cache (python-control's dlqe, the test of the estimator's own file, is
    the independent check of the gains themselves)."""
    sensors = [{"name": "a8", "measures": "floor8.acc", "noise": 0.02, "seed": 1},
               {"name": "s", "measures": "tmd.stroke", "noise": 1e-4, "seed": 2}]
    calls = []
    solve = estimator.solve_dare
    monkeypatch.setattr(estimator, "solve_dare", lambda *a, **k: calls.append(1) or solve(
        *a, **k))
    estimator._KALMAN_CACHE.clear()
    gains = [rt.design(plant8, _lqg(plant8, sensors), sample_time=0.01,
                       nonlinear=False).design_.gain for _ in range(3)]
    assert len(calls) == 1
    assert all(np.array_equal(g, gains[0]) for g in gains)
    estimator._KALMAN_CACHE.clear()
    fresh = rt.design(plant8, _lqg(plant8, sensors), sample_time=0.01,
                      nonlinear=False).design_.gain
    assert len(calls) == 2 and np.array_equal(fresh, gains[0])
    other = rt.design(plant8, _lqg(plant8, [dict(sensors[0], noise=0.03), sensors[1]]),
                      sample_time=0.01, nonlinear=False).design_.gain
    assert len(calls) == 3 and not np.allclose(other, gains[0])


def test_accelerometers_without_filters_run_modal_their_held_input_formed_at_the_end():
    """An accelerometer reads the held input through its direct term and the estimator
    subtracts its model of it: exactly nothing reads the register of the held input,
    which is formed at the end instead of stepped (a mode at zero whose basis would
    be defective); the run equals the stepping engine's."""
    n = 15
    plant = building(n)
    Q = {"default": 0.0, **{f"floor{i}.z": 1e5 for i in range(1, n + 1)}}
    sensors = [{"name": f"a{i}", "measures": f"floor{i}.acc", "noise": 0.02, "seed": i}
               for i in (5, 10, 15)] + [{"name": "s", "measures": "tmd.stroke",
                                         "noise": 1e-3, "seed": 1}]
    c = rt.controller(plant, "lqg", name="LQG", Q=Q, R=1e-4, sensors=sensors,
                      process_noise=1.0)
    opt = RunOptions(6.0, 0.01, 0.01, energy=False)
    loop = ClosedLoop(plant, design(plant, c, opt, [wind8()]), opt)
    ml = loop.modal_loop
    assert ml is not None and ml.state.out.size == plant.n_u
    assert ml.state.exo.size == 4
    ex = [quake(7, 6.0)]
    a, b = loop.run(ex, engine="modal"), loop.run(ex, engine="blas")
    same(a, b, 1e-9)
    assert rel(a.final.z, b.final.z) < 1e-9


def test_the_held_input_of_a_tall_buildings_lqg_is_read_by_nothing_exactly():
    """On the 60-story building under its turbulent wind (122 states, an estimator
    from three accelerometers and the encoder) the cancellation of the held input's direct term
    is exact in the law's Jacobian (forward derivatives; adjoints summed in another
    order leave round-off there, and a mode at zero whose basis has condition ~1e9)."""
    study = rt.load_study(ROOT / "studies/wind_60story.toml")
    plant = study.plant
    sensors = [{"name": f"a{i}", "measures": f"floor{i}.acc", "noise": 0.02, "seed": i}
               for i in (20, 40, 60)] + [{"name": "e", "measures": "tmd.angle",
                                          "noise": 5e-4, "seed": 9}]
    Q = {"default": 1e4, "tmd.z": 0.0, "tmd.v": 0.0}
    c = rt.controller(plant, "lqg", name="LQG", Q=Q, R=1e6, discrete=True,
                      sensors=sensors, process_noise=5e3)
    opt = RunOptions(1.0, 0.05, 0.05, energy=False)
    loop = ClosedLoop(plant, design(plant, c, opt, study.excitations), opt, nonlinear=False)
    ml = loop.modal_loop
    assert ml is not None and ml.state.out.size == 1
    assert ml.form.condition < 1e5


def test_an_engine_the_loop_refuses_is_one_line_exit_2(tmp_path, capsys):
    """``reatool run --engine modal`` on an LQG stepped twice per sample (the robustness
    study's) names the file, the key and the reason on one line, exit status 2."""
    study = ROOT / "studies/robust_fixed8_lqg_stiffness.toml"
    code = main(["run", str(study), "--engine", "modal", "--no-plots", "--out",
                 str(tmp_path / "out")])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert str(study) in lines[0] and ": engine: " in lines[0]
    assert "one step per sample" in lines[0] and "Traceback" not in err


# --- the compiled engine: the estimator's matrix as data -----------------------------------

def test_the_compiled_lqg_takes_the_estimators_matrix_as_data(tall):
    """The estimate's update with its state matrix (the sampled model's, scipy's expm
    of the building here) is a product with data in the compiled loop, not generated
    code: the library's source is not much larger than the LQR's (the matrix's
    ~1000 entries as code made it five times as large), and the runs of one and three
    columns (a matrix-vector and a matrix-matrix product) equal the blas engine's,
    which evaluates the law with the product in CasADi, to 1e-12."""
    if not compiler_available():
        pytest.skip("no C compiler")
    loop, lq = tall["LQG"], tall["LQ"]
    c = loop.controller
    n = loop.plant.n_x
    lin = rt.mechanical(rt.linearize(loop.plant))
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = lin.A, lin.B
    A = loop.estimate_product
    assert A is not None and A.shape == (c.parts()[0].model.A.shape[0],) * 2
    np.testing.assert_allclose(A[:n, :n], sla.expm(M * 0.01)[:n, :n], rtol=0, atol=1e-12)
    assert len(loop.c_loop.source) < 2 * len(lq.c_loop.source)
    sets = [[quake(1, 8.0)], [quake(2, 8.0).scaled(2.0)], [wind8()]]
    for batch in (sets[:1], sets):
        got = loop.run_batch(batch, engine="compiled")
        ref = loop.run_batch(batch, engine="blas")
        for a, b in zip(got, ref, strict=True):
            assert a.info["engine"] == "compiled"
            same(a, b, 1e-12)
            assert rel(a.final.z[:A.shape[0]], b.final.z[:A.shape[0]]) < 1e-12


def test_a_state_law_folds_an_estimators_product_given_as_data():
    """A controller whose next state lacks the product ``A v`` (the compiled loop's
    form): the state law is that of the whole law, written out here by hand."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 2), ("w", 1), ("z", 3), ("t", 1),
                                                   ("p", 1)))
    A = np.array([[0.9, 0.2], [-0.1, 0.3]])
    u = -3.0 * x[0] - 0.5 * z[0] + 2.0 * w[0] + z[2] ** 2
    v = ca.vertcat(z[0] + x[1], z[1] - w[0])
    zn = ca.vertcat(x[0], 0.5 * z[1], ca.fmod(7.0 * z[2], 11.0))
    law = state_law(ca.Function("c", [x, w, z, t, p], [u, zn, v]), np.zeros(1),
                    np.array([0.0, 0.0, 3.0]), A)
    assert law is not None
    assert law.lin.tolist() == [0, 1] and law.exo.tolist() == [2] and law.out.size == 0
    np.testing.assert_allclose(law.K, [[-3.0, 0.0, -0.5, 0.0], [1.0, 0.9, 0.9, 0.2],
                                       [0.0, -0.1, -0.1, 0.8]], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(law.Kw, [[2.0], [-0.2], [-0.3]], rtol=1e-15, atol=1e-15)
    ZE, E = law.sequence(np.array([3.0]), np.arange(3) * 0.1)
    H = law.c + E @ law.P.T
    np.testing.assert_allclose(H[:, 0], np.array([3.0, 10.0, 4.0]) ** 2, rtol=1e-14)
    np.testing.assert_allclose(H[:, 1:], 0.0, rtol=0, atol=1e-14)


def test_the_modal_lqg_folds_the_estimators_product(tall):
    """The modal engine's state law of an LQG is built from the law without the
    estimator's product and that product's matrix: its run equals the blas engine's
    (which evaluates the whole law) to 1e-9, as before."""
    loop = tall["LQG"]
    assert loop.estimate_product is not None
    ml = loop.modal_loop
    assert ml is not None and ml.state is not None
    ex = [quake(5, 8.0)]
    same(loop.run(ex, engine="modal"), loop.run(ex, engine="blas"), 1e-9)


def test_a_long_noise_sequence_is_the_generators_recurrence():
    """The free part stepped over more samples than one call takes (in chunks): the
    states are Park and Miller's recurrence computed here in integers, the terms the
    command reads their function, sample by sample."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 1), ("w", 1), ("z", 2), ("t", 1),
                                                   ("p", 1)))
    a, m = 48271, 2 ** 31 - 1
    u = -2.0 * x[0] - z[0] + 1e-9 * z[1]
    zn = ca.vertcat(0.5 * z[0] + x[0], ca.fmod(a * z[1], m))
    law = state_law(ca.Function("c", [x, w, z, t, p], [u, zn]), np.zeros(1),
                    np.array([0.0, 12345.0]))
    assert law is not None and law.exo.tolist() == [1]
    N = 2345
    ZE, E = law.sequence(np.array([12345.0]), np.arange(N) * 0.01)
    seq = [12345]
    for _ in range(N):
        seq.append(a * seq[-1] % m)
    assert ZE.shape == (N + 1, 1) and E.shape[0] == N
    np.testing.assert_array_equal(ZE.ravel(), np.array(seq, float))
    H = law.c + E @ law.P.T
    np.testing.assert_allclose(H[:, 0], 1e-9 * np.array(seq[:N], float), rtol=1e-14)


def test_a_state_law_of_a_dense_linear_law_is_its_matrices():
    """A controller written as dense matrices (every entry read): the state law's
    matrices are those matrices, exactly; the same law with a bilinear term (its
    Jacobian depends on the point) is not affine."""
    rng = np.random.default_rng(3)
    nx, nw, nz = 5, 2, 4
    Ku, Kz = rng.normal(size=(1, nx + nz)), rng.normal(size=(nz, nx + nz)) * 0.3
    Wu, Wz = rng.normal(size=(1, nw)), rng.normal(size=(nz, nw))
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", nx), ("w", nw), ("z", nz),
                                                   ("t", 1), ("p", 1)))
    xz = ca.vertcat(x, z)
    u = ca.mtimes(ca.DM(Ku), xz) + ca.mtimes(ca.DM(Wu), w)
    zn = ca.mtimes(ca.DM(Kz), xz) + ca.mtimes(ca.DM(Wz), w)
    law = state_law(ca.Function("c", [x, w, z, t, p], [u, zn]), np.zeros(1), np.zeros(nz))
    assert law is not None and law.lin.tolist() == list(range(nz)) and law.exo.size == 0
    np.testing.assert_allclose(law.K, np.vstack([Ku, Kz]), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(law.Kw, np.vstack([Wu, Wz]), rtol=1e-15, atol=1e-15)
    bilinear = ca.Function("c", [x, w, z, t, p], [u + 1e-3 * x[0] * z[1], zn])
    assert state_law(bilinear, np.zeros(1), np.zeros(nz)) is None


def test_a_law_whose_tangent_reads_the_point_is_checked_at_two():
    """A limit far beyond every checked point (the tangent's graph reads the point): the
    Jacobian is taken at two points and the law admitted with its matrices; the same
    limit within reach is refused."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 2), ("w", 1), ("z", 1), ("t", 1),
                                                   ("p", 1)))
    u = -3.0 * x[0] - 0.5 * z[0] + 2.0 * w[0]
    zn = 0.9 * z[0] + x[1]
    far = state_law(ca.Function("c", [x, w, z, t, p], [ca.fmin(u, 1e30), zn]),
                    np.zeros(1), np.zeros(1))
    assert far is not None
    np.testing.assert_array_equal(far.K, [[-3.0, 0.0, -0.5], [0.0, 1.0, 0.9]])
    np.testing.assert_array_equal(far.Kw, [[2.0], [0.0]])
    near = ca.Function("c", [x, w, z, t, p], [ca.fmin(u, 1e2), zn])
    assert state_law(near, np.zeros(1), np.zeros(1)) is None


def test_columns_with_the_same_seeds_have_the_same_noise():
    """Several columns, two of them from the same generator state: each column's
    states are Park and Miller's recurrence from its own start, computed here in
    integers (those stepped once for the two that share it)."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 1), ("w", 1), ("z", 2), ("t", 1),
                                                   ("p", 1)))
    a, m = 48271, 2 ** 31 - 1
    u = -2.0 * x[0] - z[0] + 1e-9 * z[1]
    zn = ca.vertcat(0.5 * z[0] + x[0], ca.fmod(a * z[1], m))
    law = state_law(ca.Function("c", [x, w, z, t, p], [u, zn]), np.zeros(1),
                    np.array([0.0, 12345.0]))
    assert law is not None
    N, starts = 1234, [12345, 777, 12345]
    ZE, E = law.sequences(np.array(starts, float)[:, None], np.arange(N) * 0.01)
    assert ZE.shape == (3, N + 1, 1) and E.shape[:2] == (3, N)
    for b, s0 in enumerate(starts):
        seq = [s0]
        for _ in range(N):
            seq.append(a * seq[-1] % m)
        np.testing.assert_array_equal(ZE[b, :, 0], np.array(seq, float))
    np.testing.assert_array_equal(E[0], E[2])
    assert not np.array_equal(E[0], E[1])


def test_the_generators_sequence_is_their_recurrence_and_box_muller():
    """The noise generators stepped over every sample at once: the states are Park and
    Miller's recurrence, two steps a sample, computed here in Python's integers, and the
    draws the Box–Muller transform of each sample's two states with Python's math (to a
    unit in the last place: numpy's logarithm is vectorised)."""
    a, m = 48271, 2 ** 31 - 1
    starts, N = [[12345.0, 1.0], [m - 1.0, 777.0]], 3001
    G, D = generator_sequence(np.array(starts), N)
    assert G.shape == (2, N + 1, 2) and D.shape == (2, N, 2)
    for b, row in enumerate(starts):
        for j, g0 in enumerate(row):
            g, states, draws = int(g0), [int(g0)], []
            for _ in range(N):
                g1 = a * g % m
                g = a * g1 % m
                states.append(g)
                draws.append(math.sqrt(-2.0 * math.log(g1 / m))
                             * math.cos(2.0 * math.pi * g / m))
            np.testing.assert_array_equal(G[b, :, j], np.array(states, float))
            np.testing.assert_allclose(D[b, :, j], draws, rtol=4e-16, atol=4e-16)


def test_an_lqgs_noise_terms_are_affine_in_the_draws(tall):
    """The modal engine's state law of an LQG takes its sensors' draws as the terms'
    inputs: the terms it forms from the draws equal the law's own terms evaluated
    sample by sample (the state law found without the generators named: the graph's
    rows at each generator state) to 1e-12 of their size."""
    loop = tall["LQG"]
    ml = loop.modal_loop
    assert ml is not None and ml.state is not None and ml.state.noise
    st = ml.state
    assert np.array_equal(loop.noise_entries, st.exo)
    z0 = loop.layout.split(loop.initial_state())["z"]
    generic = state_law(loop._control(False, deferred=True), loop.p, z0,
                        loop.estimate_product)
    assert generic is not None and not generic.noise
    np.testing.assert_array_equal(generic.K, st.K)
    times = np.arange(400) * 0.01
    ZE, E = st.sequence(z0[st.exo], times)
    ZEg, Eg = generic.sequence(z0[st.exo], times)
    np.testing.assert_array_equal(ZE, ZEg)
    H, Hg = st.c + E @ st.P.T, generic.c + Eg @ generic.P.T
    assert np.abs(H - Hg).max() <= 1e-12 * np.abs(Hg).max()


def test_a_free_part_that_is_not_the_generators_is_stepped_as_before():
    """Entries named as noise generators that step otherwise (a recurrence of their
    own): the state law steps its free part through its graph, its terms as before."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 2), ("w", 1), ("z", 2), ("t", 1),
                                                   ("p", 1)))
    u = -3.0 * x[0] - 0.5 * z[0] + 2.0 * w[0] + z[1] ** 2
    zn = ca.vertcat(0.9 * z[0] + x[1], ca.fmod(7.0 * z[1], 11.0))
    law = state_law(ca.Function("c", [x, w, z, t, p], [u, zn]), np.zeros(1),
                    np.array([0.0, 3.0]), noise=np.array([1]))
    assert law is not None and not law.noise
    ZE, E = law.sequence(np.array([3.0]), np.arange(4) * 0.1)
    np.testing.assert_array_equal(ZE.ravel(), [3.0, 10.0, 4.0, 6.0, 9.0])


def test_generator_states_that_are_not_whole_numbers_are_stepped_through_the_graph(tall):
    """A start that no generator reaches (not a whole number): the free part is stepped
    through its graph (the recurrence and draws of ``fmod`` on those numbers, here in
    Python's floating point), not the integers' closed form."""
    st = tall["LQG"].modal_loop.state
    start = np.array([12345.5, 7.25, 99.0])
    ZE, E = st.sequence(start, np.arange(5) * 0.01)
    a, m = 48271.0, 2147483647.0
    g = start.copy()
    for k in range(5):
        g1 = np.fmod(a * g, m)
        g2 = np.fmod(a * g1, m)
        np.testing.assert_allclose(E[k], np.sqrt(-2.0 * np.log(g1 / m))
                                   * np.cos(2.0 * math.pi * g2 / m), rtol=1e-13)
        g = g2
        np.testing.assert_array_equal(ZE[k + 1], g)
