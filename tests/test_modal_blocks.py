"""The modal engine's block form: clusters of close or repeated eigenvalues (a Jordan
block, the same filter in a loop and in its estimate) stepped as small dense blocks —
against a recurrence x⁺ = A x + G w written here, numpy's condition numbers and the
compiled engine."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool.simulation import ClosedLoop, design
from reatool.simulation import _modal as modal
from reatool.simulation._matrices import LoopMatrices, OutputMap
from reatool.simulation._modal import AffineLaw, ModalLoop, modal_form
from reatool.study.study import load_study

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))


def similar(J: np.ndarray, seed: int) -> np.ndarray:
    """``S J S⁻¹`` for a random, moderately conditioned ``S``."""
    rng = np.random.default_rng(seed)
    S = np.eye(J.shape[0]) + 0.3 * rng.normal(size=J.shape)
    return S @ J @ np.linalg.inv(S)


def jordan() -> np.ndarray:
    """A Jordan block of size 3 at 0.9, a pair, two real modes: no eigenvector basis."""
    J = np.zeros((7, 7))
    J[:3, :3] = [[0.9, 1.0, 0.0], [0.0, 0.9, 1.0], [0.0, 0.0, 0.9]]
    J[3:5, 3:5] = [[0.6, 0.5], [-0.5, 0.6]]
    J[5, 5], J[6, 6] = -0.4, 0.2
    return similar(J, 1)


def triple() -> np.ndarray:
    """0.7 three times (diagonalisable), a pair near it, two real modes."""
    J = np.diag([0.7, 0.7, 0.7, 0.0, 0.0, -0.3, 0.95])
    J[3:5, 3:5] = [[0.5, 0.4], [-0.4, 0.5]]
    return similar(J, 2)


def nearly_defective() -> np.ndarray:
    """Three eigenvalues 1e-7 apart, chained: diagonalisable, but its eigenvector
    basis is conditioned ~1e14 (the diagonal form refuses it)."""
    d = 1e-7
    J = np.diag([0.8, 0.8 + d, 0.8 + 2 * d, 0.3, -0.5, 0.1])
    J[0, 1] = J[1, 2] = 1.0
    return similar(J, 3)


def loop_of(A: np.ndarray, form, n_w: int = 2) -> ModalLoop:
    """A loop x⁺ = A x + W1 w3 (no command) in the form ``form``."""
    n = A.shape[0]
    rng = np.random.default_rng(7)
    W1 = rng.normal(size=(n, 3 * n_w))
    outputs = OutputMap(np.eye(n), np.zeros((n, 1)), np.zeros((n, n_w)), [], [], None)
    mats = LoopMatrices("exact", 0.01, 1, n, 1, n_w, outputs, None, np.zeros(0),
                        P1=A, U1=np.zeros((n, 1)), W1=W1)
    law = AffineLaw(np.zeros((1, n)), np.zeros((1, n_w)), np.zeros(1))
    return ModalLoop(mats, None, law, form)


def direct(A: np.ndarray, W1: np.ndarray, W3: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """x⁺ = A x + W1 w3 step by step (rows: steps + 1)."""
    X = np.empty((W3.shape[0] + 1, A.shape[0]))
    X[0] = x0
    for k in range(W3.shape[0]):
        X[k + 1] = A @ X[k] + W1 @ W3[k]
    return X


def block_condition(A: np.ndarray, form) -> float:
    """The 1-norm condition of the block transform in the balanced coordinates, from
    the form's real columns (a pair's two modes rebuilt as complex ones) by numpy."""
    m = form.lam.size
    V = (form.Vq[:, :m] - 1j * form.Vq[:, m:2 * m]) / np.where(form.lam.imag > 0, 2, 1)
    pair = form.lam.imag > 0
    X = np.hstack([V, V[:, pair].conj(), form.Vq[:, 2 * m:]])
    _, (d, _) = sla.matrix_balance(A, permute=False, separate=True)
    Xb = X / d[:, None]
    return float(np.linalg.norm(Xb, 1) * np.linalg.norm(np.linalg.inv(Xb), 1))


@pytest.mark.parametrize("make, kind, sizes", [(jordan, "auto", [3]),
                                               (triple, "block", [3]),
                                               (nearly_defective, "auto", [3])])
@pytest.mark.parametrize("compiled", [True, False])
def test_block_form_steps_as_the_direct_recurrence(make, kind, sizes, compiled,
                                                   monkeypatch):
    """A Jordan block, a threefold (diagonalisable) and a nearly defective cluster: the
    modal recurrence (C kernel and numpy) equals x⁺ = A x + G w to 1e-10, the modes'
    eigenvalues are scipy's, the states within the form's bound."""
    A = make()
    if kind == "auto":  # the eigenvectors are refused: the clusters become blocks
        assert modal_form(A, kind="diagonal") is None
    form = modal_form(A, kind=kind)
    assert form is not None
    assert sorted(b.shape[0] for b in form.blocks) == sizes
    ev = np.sort_complex(sla.eigvals(A))
    got = np.r_[form.lam, form.lam[form.lam.imag > 0].conj(),
                *[sla.eigvals(b) for b in form.blocks]]
    assert np.abs(np.sort_complex(got) - ev).max() < 1e-4  # a Jordan block's: ~eps^(1/3)
    assert form.condition == pytest.approx(block_condition(A, form), rel=1e-9)
    assert form.condition < modal.MAX_CONDITION
    if not compiled:
        monkeypatch.setattr(modal, "_kernel", lambda: None)
    loop = loop_of(A, form)
    rng = np.random.default_rng(11)
    S = 400
    W3 = rng.normal(size=(2, S, 6))
    x0 = rng.normal(size=(2, A.shape[0]))
    Q, U, q_last, q_max = loop.core(W3, x0, np.arange(2), [S, S - 150], store=True)
    for b, n in enumerate([S, S - 150]):
        ref = direct(A, loop.mats.W1, W3[b, :n], x0[b])
        X = Q[b, :n + 1] @ form.Vq.T
        scale = np.abs(ref).max()
        assert np.abs(X - ref).max() <= 1e-10 * scale
        assert np.abs(q_last[b] @ form.Vq.T - ref[n]).max() <= 1e-10 * scale
        assert q_max[b] == pytest.approx(np.abs(Q[b, :n]).max(), rel=1e-14)
        assert np.abs(ref[:n]).max() <= form.bound(q_max[b]) * (1 + 1e-12)


def test_diagonalisable_matrices_keep_the_eigenvector_form():
    """A matrix whose eigenvectors are well conditioned keeps the diagonal form: no
    blocks, the same numbers as the eigenvector form alone."""
    A = similar(np.diag([0.9, -0.3, 0.5, 0.1]), 5)
    auto, diag = modal_form(A), modal_form(A, kind="diagonal")
    assert not auto.blocks and auto.Vq.shape == (4, 8)
    assert np.array_equal(auto.Vq, diag.Vq) and np.array_equal(auto.Winv, diag.Winv)
    with pytest.raises(ValueError, match="kind"):
        modal_form(A, kind="schur")


def eight_story_lqg(tmp_path: Path):
    """The shipped 8-story LQG behind filtered accelerometers at dt = 0.01 s (one
    integration step per sample: the modal engine's structure)."""
    text = (ROOT / "studies" / "eval_fixed8_rea_lqg.toml").read_text()
    text = text.replace('model = "../models/', f'model = "{ROOT}/models/')
    text = text.replace('suite = "suites/', f'suite = "{ROOT}/studies/suites/')
    text = text.replace("dt = 0.005", "dt = 0.01")
    path = tmp_path / "lqg.toml"
    path.write_text(text)
    return load_study(path)


@pytest.mark.parametrize("energy", [True, False])
def test_the_filtered_8_story_lqg_runs_modal_as_compiled(tmp_path, energy):
    """The filters' poles repeat (in the loop and in the estimate): the eigenvector basis
    is refused, the block form runs it; its commands, outputs and states equal the
    compiled engine's to 1e-9 of each one's peak (energy on: the states formed; off:
    read through the deferred outputs)."""
    st = eight_story_lqg(tmp_path)
    opt = replace(st.options, duration=12.0, energy=energy)
    c = st.controller("LQG")
    design(st.plant, c, opt, st.excitations, nonlinear=st.nonlinear)
    loop = ClosedLoop(st.plant, c, opt, nonlinear=st.nonlinear)
    ml = loop.modal_loop
    assert ml is not None and ml.form.blocks
    law = ml.state
    A = ModalLoop.state_matrix(loop.matrices, law)
    assert modal_form(A, kind="diagonal") is None  # the eigenvectors: refused
    lam, V = np.linalg.eig(A)
    assert np.linalg.cond(V, 1) > 1e8
    assert ml.form.condition == pytest.approx(block_condition(A, ml.form), rel=1e-9)
    sets = [st.excitations, [e.scaled(0.5) for e in st.excitations]]
    got = loop.run_batch(sets, durations=[12.0, 9.0], engine="modal")
    ref = loop.run_batch(sets, durations=[12.0, 9.0], engine="compiled")
    for r1, r2 in zip(got, ref, strict=True):
        assert r1.info["engine"] == "modal" and r2.info["engine"] == "compiled"
        for f in ("u", "y", "x"):
            a, b = np.asarray(getattr(r1, f)), np.asarray(getattr(r2, f))
            assert a.shape == b.shape
            peak = np.maximum(np.abs(b).max(axis=0), 1e-300)
            assert (np.abs(a - b).max(axis=0) / peak).max() <= 1e-9, f


def test_clusters_above_the_largest_block_and_forms_without_one_are_refused(monkeypatch):
    """A cluster larger than MAX_BLOCK is refused (its dense block is the product with
    the whole matrix); so is an ill-conditioned basis without close eigenvalues (the
    eigenvectors the diagonal form refuses: the other engines run such a loop)."""
    A = jordan()
    assert modal_form(A) is not None
    monkeypatch.setattr(modal, "MAX_BLOCK", 2)
    assert modal_form(A) is None
    B = np.array([[0.5, 1e6], [0.0, 0.7]])  # eigenvector basis conditioned ~1e7
    lam, V = np.linalg.eig(B)
    assert np.linalg.cond(V, 1) > 1e6
    assert modal_form(B) is None
