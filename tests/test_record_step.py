"""A ground record and the run's step: the record is its samples joined by straight lines,
zero a record step beyond either end (no jump where it does not end at zero), stepped
exactly where its samples fall on the run's steps; a record sampled finer than the step
is read through the quadratic with its mean over each step, and the study says so.

The references are independent: scipy's ``lsim`` and an ``expm`` discretisation of the
linearised plant written here, both with the record's own samples (zero samples
appended) and a first-order hold between them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import lsim

import reatool as rt
from reatool.control.base import Controller
from reatool.evaluation import run_batch
from reatool.excitation import GroundRecord, load_record
from reatool.simulation import ClosedLoop, RunOptions, design
from reatool.simulation.disturbance import record_step_notes

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "sdof_tmd.toml"


def _plant(model=MODEL):
    return rt.build_plant(rt.load_model(model), hysteresis=False)


def _ground_column(plant):
    lin = rt.linearize(plant)
    return lin.A, lin.H @ plant.ground_loading(None)


def _exact(A, g, acc, h, steps):
    """x'' = A x + g a_g from rest, a_g the samples ``acc`` (step h, zero after them)
    joined by straight lines: the states at 0, h, …, steps·h (augmented expm)."""
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[n, n + 1] = A, g, 1.0
    E = expm(M * h)
    a = np.zeros(steps + 1)
    a[:min(acc.size, steps + 1)] = acc[:steps + 1]
    x, out = np.zeros(n), [np.zeros(n)]
    for i in range(steps):
        x = E[:n, :n] @ x + E[:n, n] * a[i] + E[:n, n + 1] * (a[i + 1] - a[i]) / h
        out.append(x)
    return np.array(out)


def test_the_record_as_a_function_of_time():
    rec = GroundRecord(dt=0.01, acc=[1.0, 2.0, 4.0], start=0.5)
    t = [0.48, 0.49, 0.495, 0.5, 0.515, 0.52, 0.525, 0.53, 0.6]
    np.testing.assert_allclose(rec.at(t), [0, 0, 0.5, 1, 3, 4, 2, 0, 0], atol=1e-12)
    # the integral: trapezoids over the knots (-0.01: 0, 0: 1, …, 0.03: 0)
    assert rec.integral(0.6) == pytest.approx(0.01 * (0.5 + 1.5 + 3 + 2), rel=1e-12)
    assert rec.integral(0.515) == pytest.approx(0.01 * (0.5 + 1.5) + 0.005 * 2.5, rel=1e-12)


@pytest.mark.parametrize("path", ["symbolic", "stepping"])
def test_a_record_that_does_not_end_at_zero_is_stepped_exactly(path):
    """El Centro cut at 4.05 s ends at a large acceleration inside a controller sample; the
    run goes on to 6 s.  Passive SDOF + TMD against lsim of the linear plant with the
    record's samples and zeros after (the record returns to zero over one step)."""
    plant = _plant()
    rec = load_record("elcentro").truncated(4.05)
    assert abs(rec.acc[-1]) > 0.05 * rec.peak
    res = rt.simulate(plant, Controller(name="passive"), [rec], duration="6 s", dt="0.01 s",
                      sample_time="0.1 s", nonlinear=False, path=path)
    A, g = _ground_column(plant)
    t = np.arange(600) * 0.01
    u = np.zeros(600)
    u[:rec.n] = rec.acc
    _, _, x = lsim((A, g[:, None], np.eye(4), np.zeros((4, 1))), u, t)
    scale = np.abs(x).max(axis=0)
    np.testing.assert_allclose(res.x / scale, x / scale, rtol=0, atol=1e-9)


def test_batched_columns_read_the_same_record_ends():
    """The matrix-form engine (records as columns): each column ends at its own sample."""
    plant = _plant()
    recs = [load_record("elcentro").truncated(d) for d in (2.03, 3.57)]
    opt = RunOptions(5.0, 0.01, 0.1)
    c = design(plant, Controller(name="passive"), opt, (), nonlinear=False)
    loop = ClosedLoop(plant, c, opt, nonlinear=False)
    out = run_batch(loop, [[r] for r in recs], durations=[5.0, 5.0])
    A, g = _ground_column(plant)
    for rec, res in zip(recs, out, strict=True):
        ref = _exact(A, g, rec.acc, 0.01, 500)[:500]
        scale = np.abs(ref).max(axis=0)
        np.testing.assert_allclose(res.x / scale, ref / scale, rtol=0, atol=1e-9)


def _fine_record():
    """El Centro's first 12 s of samples taken 0.005 s apart: a 0.005 s record whose
    every other sample is off the straight line between its neighbours."""
    base = load_record("elcentro")
    return GroundRecord(dt=0.005, acc=base.acc[:2400].copy(), name="fine")


def test_a_record_finer_than_the_step_is_read_by_its_mean_over_each_step():
    """Passive 8-story building (18 states) on a 0.005 s record at dt = 0.01 s against the
    exact response to that record (expm at the record's samples): within 1e-6 of the
    largest state (the quadratic through the samples was 1e-4 off); at dt = 0.005 s the
    run is exact."""
    plant = _plant(ROOT / "models" / "fixed8_tmd.toml")
    rec = _fine_record()
    A, g = _ground_column(plant)
    ref = _exact(A, g, rec.acc, 0.005, 3000)  # 15 s
    scale = np.abs(ref).max(axis=0)
    c = Controller(name="passive")
    coarse = rt.simulate(plant, c, [rec], duration="15 s", dt="0.01 s", nonlinear=False)
    err = np.abs(coarse.x - ref[:-1:2]).max() / scale.max()
    assert err < 3e-6
    peaks = np.abs(coarse.x).max(axis=0)
    np.testing.assert_allclose(peaks / scale, np.abs(ref[:-1:2]).max(axis=0) / scale,
                               rtol=0, atol=3e-6)
    fine = rt.simulate(plant, c, [rec], duration="15 s", dt="0.005 s", nonlinear=False)
    assert np.abs(fine.x - ref[:-1]).max() / scale.max() < 1e-11
    # the same record stepped by hand through the quadratic through its samples (what a
    # run read before): 100 times further off
    n = A.shape[0]
    M = np.zeros((n + 3, n + 3))
    M[:n, :n], M[:n, n], M[n, n + 1], M[n + 1, n + 2] = A, g, 1.0, 1.0
    E = expm(M * 0.01)
    a = np.zeros(3001)
    a[:rec.n] = rec.acc
    x, naive = np.zeros(n), [np.zeros(n)]
    for i in range(0, 2998, 2):
        wa, wm, wb = a[i], a[i + 1], a[i + 2]
        c0, c1, c2 = wa, (-3 * wa + 4 * wm - wb) / 0.01, 2 * (wa - 2 * wm + wb) / 0.01 ** 2
        x = E[:n, :n] @ x + E[:n, n] * c0 + E[:n, n + 1] * c1 + E[:n, n + 2] * 2 * c2
        naive.append(x)
    naive_err = np.abs(np.array(naive) - ref[:-1:2]).max() / scale.max()
    assert naive_err > 100 * err


def test_engines_agree_on_a_fine_record():
    plant = _plant()
    rec = _fine_record().truncated(6.0)
    c = Controller(name="passive")
    kw = dict(duration="8 s", dt="0.01 s", sample_time="0.05 s", nonlinear=False)
    a = rt.simulate(plant, c, [rec], path="symbolic", **kw)
    b = rt.simulate(plant, c, [rec], path="stepping", **kw)
    opt = RunOptions(8.0, 0.01, 0.05)
    loop = ClosedLoop(plant, design(plant, Controller(name="passive"), opt, (),
                                    nonlinear=False), opt, nonlinear=False)
    (col,) = run_batch(loop, [[rec]], durations=[8.0])
    scale = np.abs(a.x).max()
    assert np.abs(a.x - b.x).max() < 1e-12 * scale
    assert np.abs(a.x - col.x).max() < 1e-12 * scale


def test_records_off_the_step_are_named_records_on_it_are_not(tmp_path):
    opt = RunOptions(duration=20.0, dt=0.01)
    assert record_step_notes([load_record("elcentro")], opt) == []
    assert record_step_notes([load_record("elcentro").shifted(0.02)], opt) == []
    (note,) = record_step_notes([_fine_record()], opt)
    assert "fine" in note and "0.005 s" in note and "1,200 of the run's" in note
    (note,) = record_step_notes([load_record("elcentro").shifted(0.005)], opt)
    assert "0.01 s" in note
    # a study with a 0.005 s text record says so among its warnings
    rec = tmp_path / "fine.txt"
    rec.write_text("\n".join(f"{v:.6e}" for v in _fine_record().acc[:1000]) + "\n")
    study = tmp_path / "s.toml"
    study.write_text(f'model = "{MODEL}"\nhysteresis = false\nduration = 4.0\ndt = 0.01\n'
                     f'[[excitation]]\nkind = "ground"\nrecord = "{rec}"\nunit = "m/s^2"\n'
                     'record_dt = 0.005\n[[controller]]\nname = "p"\nkind = "passive"\n')
    warnings = rt.load_study(study).warnings
    assert any("excitation[1]" in w and "0.005 s" in w for w in warnings), warnings
