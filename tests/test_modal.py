"""The modal engine: a linear loop under an affine command stepped mode by mode,
its states formed when read — against the direct-product engines, scipy's eigenvectors
and a recurrence written here."""

from __future__ import annotations

import pickle
import warnings

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from test_scale import FIELDS, building, quake, rel, wind8

from reatool import numerics
from reatool.control.basic import Passive, StateFeedback
from reatool.control.lqr import LQRController
from reatool.errors import ComputationError
from reatool.simulation import ClosedLoop, design
from reatool.simulation import _modal as modal
from reatool.simulation._modal import affine_law, modal_form
from reatool.simulation.disturbance import step_data
from reatool.simulation.options import RunOptions


def same(r1, r2, tol: float) -> None:
    """Every record of two runs equal to ``tol`` (relative to the largest value)."""
    for f in FIELDS:
        a, b = getattr(r1, f), getattr(r2, f)
        assert a.shape == b.shape, f
        if b.size:
            assert rel(a, b) <= tol, (f, rel(a, b))


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))


def lqr(plant, opt, force_limit=None):
    nm = plant.n_measured
    Q = np.zeros((nm, nm))
    Q[np.arange(plant.n_x // 2 - 1), np.arange(plant.n_x // 2 - 1)] = 1e5
    c = design(plant, LQRController(Q, np.array([[1e-10]]), force_limit=force_limit), opt,
               [wind8()])
    return ClosedLoop(plant, c, opt)


@pytest.fixture(scope="module")
def loop15():
    plant = building(15)  # 32 states: above MODAL_STATES
    opt = RunOptions(8.0, 0.01, 0.01, energy=False)
    return lqr(plant, opt)


def test_modal_form_reconstructs_the_matrix_and_its_powers():
    """x = Vq q with q the real and imaginary parts of Winv x, and A's action is each
    mode multiplied by its eigenvalue (checked against A itself, and the eigenvalues
    against scipy's)."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(9, 9)) / 3
    form = modal_form(A)
    assert form is not None
    m = form.lam.size
    x = rng.normal(size=9)
    xi = form.Winv @ x
    assert rel(form.Vq @ np.r_[xi.real, xi.imag], x) < 1e-12
    xi1 = form.lam * xi
    assert rel(form.Vq @ np.r_[xi1.real, xi1.imag], A @ x) < 1e-12
    ev = np.sort_complex(sla.eigvals(A))
    kept = np.sort_complex(np.r_[form.lam, form.lam[form.lam.imag > 0].conj()])
    assert np.allclose(kept, ev, atol=1e-12)
    assert m == 9 - int((ev.imag < 0).sum())
    # a Jordan block has no basis of eigenvectors: refused by the diagonal form, one
    # dense block of the block form
    J = np.array([[0.9, 1.0], [0.0, 0.9]])
    assert modal_form(J, kind="diagonal") is None
    assert [b.shape for b in modal_form(J).blocks] == [(2, 2)]


def test_a_switching_law_with_a_zero_jacobian_is_not_affine():
    """sign() and a branch between constants have a zero Jacobian everywhere: the points
    test refuses them (taken as affine, they would run as u = u(0))."""
    x, w, z, t, p = (ca.SX.sym(n, k) for n, k in (("x", 4), ("w", 2), ("z", 0), ("t", 1),
                                                    ("p", 1)))
    laws = [affine_law(ca.Function("c", [x, w, z, t, p], [u, z]), np.zeros(1))
            for u in (-2000 * ca.sign(x[1]), ca.if_else(x[1] > 0, -2000, 2000),
                      3 * x[0] - 2 * w[1] + 1.5)]
    assert laws[0] is None and laws[1] is None
    assert np.allclose(laws[2].Kx, [[3, 0, 0, 0]]) and np.allclose(laws[2].Kw, [[0, -2]])
    assert np.allclose(laws[2].u0, [1.5])


def test_the_affine_law_of_state_feedback_passive_and_a_limited_lqr(loop15):
    plant, opt = loop15.plant, loop15.options
    law = affine_law(loop15.control, loop15.p)
    u_lin = law.Kx @ np.ones(plant.n_x)
    # the command of the loop itself at a state of ones, no disturbance
    u = np.array(loop15.control(np.ones(plant.n_x), np.zeros(plant.n_w),
                                np.zeros(0), 0.0, loop15.p)[0]).ravel()
    assert rel(u_lin, u) < 1e-12 and np.abs(law.Kw).max() == 0 and law.u0 == 0
    passive = ClosedLoop(plant, design(plant, Passive(), opt), opt)
    assert np.abs(affine_law(passive.control, passive.p).Kx).max() == 0
    limited = lqr(plant, opt, force_limit=1e4)
    assert affine_law(limited.control, limited.p) is None
    assert limited.modal_loop is None
    name = limited.controller.name
    with pytest.raises(ValueError, match=f"modal engine cannot run controller '{name}' "
                       r"\(kind lqr\): its command is not affine"):
        limited.run([wind8()], engine="modal")
    delayed = ClosedLoop(plant, loop15.controller,
                         RunOptions(8.0, 0.01, 0.01, delay=0.02, energy=False))
    assert not delayed.modal_possible and delayed.engine(columns=44) != "modal"
    with pytest.raises(ValueError, match="its loop is not one linear sampled system here"):
        delayed.run([wind8()], engine="modal")


def test_modal_runs_equal_the_direct_product_engines(loop15):
    """Records of different lengths, a scaled record and a wind in one call: every field
    equal to the stepping engine's (x⁺ = Φ x + Γ u + F as products) to 1e-9."""
    q = [quake(s, 8.0) for s in range(3)]
    sets = [[q[0]], [q[1].scaled(3.0)], [wind8()], [wind8(), q[2]]]
    durations = [8.0, 5.0, 8.0, 6.5]
    modal = loop15.run_batch(sets, durations=durations, engine="modal")
    ref = loop15.run_batch(sets, durations=durations, engine="blas")
    for a, b in zip(modal, ref, strict=True):
        assert a.info["engine"] == "modal" and b.info["engine"] == "blas"
        assert not a.states_computed and not a.outputs_computed
        assert rel(a.state("floor3.z"), b.state("floor3.z")) < 1e-9  # one state alone
        assert rel(a.output("tmd.power"), b.output("tmd.power")) < 1e-9
        assert not a.states_computed
        same(a, b, 1e-9)
    assert loop15.engine(columns=44) == "modal"


def test_modal_run_against_a_recurrence_written_here(loop15):
    """x⁺ = (Φ + Γ K) x + W1 w3 with Φ, Γ, W1 the loop's step matrices and K = -c.K, a
    product per step here."""
    ex = [quake(5, 8.0)]
    res = loop15.run(ex, engine="modal")
    mats, K = loop15.matrices, loop15.controller.K
    W3 = loop15.run_batch([ex], engine="modal")  # same call twice: deterministic
    same(res, W3[0], 0.0)
    W, active = step_data([ex], loop15.plant, loop15.options, 0.0)
    F = mats.forcing(W[0], active)
    x = np.zeros(mats.n_x)
    X = []
    for k in range(loop15.N):
        X.append(x)
        x = mats.P1 @ x + mats.U1 @ (-(K @ x)) + F[k]
    assert rel(res.x, np.array(X)) < 1e-9 and rel(res.x_final, x) < 1e-9


def test_the_numpy_core_without_a_compiler_gives_the_compiled_kernels_numbers(
        loop15, monkeypatch):
    if not numerics.compiler_available():
        pytest.skip("no C compiler")
    assert modal._kernel() is not None  # the C kernel compiles
    small = lqr(building(3), loop15.options)  # wind on 3 stories: 9 values per step
    cases = [(loop15, [[quake(2, 8.0)], [quake(3, 8.0)]], [8.0, 5.0]),  # kept in no Q
             (loop15, [[quake(2, 8.0)], [wind8()]], None),  # the forcing beforehand
             (small, [[wind8()], [quake(4, 8.0)]], [8.0, 6.0])]
    runs = [[c.run_batch(ex, durations=d, engine="modal") for c, ex, d in cases]]
    monkeypatch.setattr(modal, "_kernel", lambda: None)
    runs.append([c.run_batch(ex, durations=d, engine="modal") for c, ex, d in cases])
    for compiled, plain in zip(*runs, strict=True):
        for a, b in zip(plain, compiled, strict=True):
            same(a, b, 1e-12)


def test_deferred_states_travel_as_numbers_and_energy_is_the_stepping_engines(loop15):
    ex = [quake(1, 8.0)]
    res = loop15.run(ex, engine="modal")
    back = pickle.loads(pickle.dumps(res))  # the states formed on the way
    assert back.states_computed and rel(back.x, loop15.run(ex, engine="blas").x) < 1e-9
    plant = loop15.plant
    opt = RunOptions(8.0, 0.01, 0.01, energy=True)
    loop = ClosedLoop(plant, loop15.controller, opt)
    a, b = loop.run(ex, engine="modal"), loop.run(ex, engine="blas")
    same(a, b, 1e-9)
    assert np.abs(a.work[-1]).max() > 0


def test_a_diverging_modal_run_is_reported_as_the_stepping_engines():
    plant = building(15)
    opt = RunOptions(20.0, 0.01, 0.01, energy=False)
    K = np.zeros((1, plant.n_measured))
    K[0, 0] = 1e9  # too stiff for the step: a mode with |λ| = 1.03, unstable
    loop = ClosedLoop(plant, design(plant, StateFeedback(K), opt), opt)
    assert loop.modal_loop is not None
    msgs = []
    for engine in ("modal", "blas"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no overflow past the divergence
            with pytest.raises(ComputationError, match="diverged") as err:
                loop.run([wind8()], engine=engine)
        msgs.append(str(err.value).split(":")[0])
    assert msgs[0] == msgs[1]
