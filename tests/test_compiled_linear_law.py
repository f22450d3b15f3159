"""The compiled loop runs a linear controller with a state (an LQG behind filtered
accelerometers) as data: one product per column and sample, its noise generators
stepped beforehand once per distinct starting state."""

from __future__ import annotations

import ctypes
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_scale import quake, rel

import reatool as rt
from reatool.numerics import compile_shared, compiler_available
from reatool.simulation import ClosedLoop, design
from reatool.simulation._cloop import _FMOD_C
from reatool.simulation.options import RunOptions
from reatool.study.study import load_study

ROOT = Path(__file__).resolve().parent.parent
FIELDS = ("x", "y", "u", "work", "x_final")

pytestmark = pytest.mark.skipif(not compiler_available(), reason="no C compiler")


@pytest.fixture(scope="module")
def study():
    return load_study(ROOT / "studies" / "eval_fixed8_rea_lqg.toml")


def _loop(study, name: str, duration: float, t0: float = 0.0, controller=None
          ) -> ClosedLoop:
    """A loop of the study's controller ``name`` (designed here, or ``controller``)."""
    opt = replace(study.options, duration=duration)
    c = controller
    if c is None:
        c = study.controller(name)
        design(study.plant, c, opt, [quake(1, duration)], nonlinear=study.nonlinear)
    return ClosedLoop(study.plant, c, opt, nonlinear=study.nonlinear, t0=t0)


@pytest.fixture(scope="module")
def lqg(study):
    return _loop(study, "LQG", 6.0)


def same(a, b, tol: float) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape, f
        if y.size:
            assert rel(x, y) <= tol, (f, rel(x, y))


def test_an_lqg_behind_filters_runs_compiled_as_data_equal_to_the_blas_engine(lqg):
    """The shipped study's LQG (accelerometers behind 20 Hz filters, the encoder, two
    steps per sample): the compiled loop holds no generated law, and columns of
    different lengths in one call equal the blas engine's runs (the law and the
    estimator's product evaluated in CasADi and numpy) to 1e-12, their final run states
    (estimate, filters and held input to 1e-11 or 1e-12 of the largest plant state,
    the noise generators exactly) too."""
    law = lqg.linear_law
    assert law is not None and law.law.exo.size == 4  # the four sensors' generators
    assert "int reatool_control(const" not in lqg.c_loop.source
    sets = [[quake(1, 6.0)], [quake(2, 6.0).scaled(2.0)], [quake(3, 6.0)]]
    durations = [6.0, 3.5, 5.0]
    got = lqg.run_batch(sets, durations=durations, engine="compiled")
    ref = lqg.run_batch(sets, durations=durations, engine="blas")
    for a, b in zip(got, ref, strict=True):
        assert a.info["engine"] == "compiled" and b.info["engine"] == "blas"
        same(a, b, 1e-12)
        state = np.setdiff1d(np.arange(a.final.z.size), law.law.exo)
        np.testing.assert_allclose(a.final.z[state], b.final.z[state], rtol=1e-11,
                                   atol=1e-12 * np.abs(b.x).max())
        assert np.array_equal(a.final.z[law.law.exo], b.final.z[law.law.exo])
        assert np.abs(a.final.buf - b.final.buf).max() <= 1e-12 * np.abs(b.u).max()


def test_a_compiled_lqg_run_continued_from_its_final_state_is_the_whole_run(study, lqg):
    """The run state the compiled loop ends in (the controller's state formed from the
    law's row and the stepped generators) continues the run: two halves equal the whole
    run (the vm engine's, the symbolic graph) to 1e-12."""
    ex = [quake(4, 6.0)]
    whole = lqg.run(ex, engine="vm")
    first = _loop(study, "LQG", 3.0, controller=lqg.controller)
    a = first.run(ex, engine="compiled")
    second = _loop(study, "LQG", 3.0, t0=3.0, controller=lqg.controller)
    b = second.run(ex, engine="compiled", initial=a.final)
    assert rel(np.concatenate([a.u, b.u]), whole.u) < 1e-12
    assert rel(np.vstack([a.x, b.x]), whole.x) < 1e-12
    state = np.setdiff1d(np.arange(b.final.z.size), lqg.linear_law.law.exo)
    np.testing.assert_allclose(b.final.z[state], whole.final.z[state], rtol=1e-11,
                               atol=1e-12 * np.abs(whole.x).max())
    exo = lqg.linear_law.law.exo
    assert np.array_equal(b.final.z[exo], whole.final.z[exo])


def test_the_generators_stepped_in_the_library_are_park_and_millers_recurrence(lqg):
    """The noise generators' states after a run are the minimal standard generator's
    recurrence (two draws a sample, computed here in Python's integers) from the
    sensors' seeds, exactly."""
    law = lqg.linear_law
    exo = law.law.exo
    z0 = lqg.layout.split(lqg.initial_state())["z"][exo]
    res = lqg.run([quake(5, 6.0)], engine="compiled")
    a, m = 48271, 2 ** 31 - 1
    want = []
    for s in z0.astype(int):
        s = int(s)
        for _ in range(2 * lqg.N):
            s = a * s % m
        want.append(s)
    np.testing.assert_array_equal(res.final.z[exo], np.array(want, float))


def test_the_libraries_fmod_is_libms_for_every_argument(tmp_path, monkeypatch):
    """The whole-number remainder the generated code takes for ``fmod`` (a generator's
    congruence) equals Python's ``math.fmod`` bit for bit (numpy's for non-finite
    arguments): whole numbers below 2^53, signed zeros, fractions, negative, huge and
    non-finite arguments (those by libm's fmod)."""
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))
    src = _FMOD_C + "double f(double x, double y) { return reatool_fmod(x, y); }\n"
    lib = ctypes.CDLL(str(compile_shared("#include <math.h>\n" + src, ("-O2",),
                                         name="fmod_test")))
    lib.f.restype, lib.f.argtypes = ctypes.c_double, [ctypes.c_double] * 2
    rng = np.random.default_rng(3)
    m = 2147483647.0
    cases = [(48271.0 * s, m) for s in rng.integers(1, 2 ** 31 - 1, 200)]
    cases += [(float(x), float(y)) for x, y in zip(rng.uniform(-1e6, 1e6, 100),
                                                  rng.uniform(0.1, 1e3, 100), strict=True)]
    cases += [(2.0 ** 53, 3.0), (2.0 ** 53 + 2.0, 7.0), (1e300, 7.0), (-14.0, 4.0),
              (14.0, -4.0), (0.0, 5.0), (-0.0, 5.0), (5.0, 0.5), (7.0, 2.0 ** 60),
              (float("inf"), 3.0), (3.0, float("inf")), (float("nan"), 2.0)]
    for x, y in cases:
        finite = math.isfinite(x) and math.isfinite(y)
        with np.errstate(invalid="ignore"):
            want = math.fmod(x, y) if finite else float(np.fmod(x, y))
        got = lib.f(x, y)
        assert (math.isnan(got) and math.isnan(want)) or (
            got == want and math.copysign(1, got) == math.copysign(1, want)), (x, y)


def test_a_law_that_is_not_affine_runs_the_generated_code(tmp_path):
    """A quantised encoder (a converter: not affine) keeps the generated law, whose
    compiled run equals the blas engine's to 1e-12 as before."""
    text = (ROOT / "studies" / "eval_fixed8_rea_lqg.toml").read_text()
    text = text.replace('model = "../models/', f'model = "{ROOT}/models/')
    text = text.replace('suite = "suites/', f'suite = "{ROOT}/studies/suites/')
    text = text.replace("seed = 9\n", "seed = 9\nquantization = { bits = 20, range = 30.0 }\n")
    path = tmp_path / "quantised.toml"
    path.write_text(text)
    loop = _loop(load_study(path), "LQG", 3.0)
    assert loop.estimate_product is not None and loop.linear_law is None
    assert "int reatool_control(const" in loop.c_loop.source
    ex = [quake(6, 3.0)]
    same(loop.run(ex, engine="compiled"), loop.run(ex, engine="blas"), 1e-12)


def test_an_lqg_of_two_dampers_runs_compiled_as_data_equal_to_the_blas_engine():
    """Two dampers (a plan-irregular building, accelerometers in both directions): the
    held input's two entries are the law's first two rows, and the compiled runs of two
    columns of different lengths equal the blas engine's to 1e-12."""
    plant = rt.build_plant(rt.load_model(ROOT / "models/plan8_ecc5_rea.toml"),
                           hysteresis=False)
    outs = ["floor4.acc_x", "floor8.acc_y", "tmd_x.stroke", "tmd_y.stroke"]
    sens = [{"name": f"s{i}", "measures": m, "noise": 0.01 if "acc" in m else 1e-3,
             "seed": i + 1} for i, m in enumerate(outs)]
    c = rt.controller(plant, "lqg", name="LQG", Q={"default": 1.0}, R=1e-3, sensors=sens,
                      process_noise={"default": 1.0})
    opt = RunOptions(3.0, 0.01, 0.01)
    design(plant, c, opt, [quake(1, 3.0)])
    loop = ClosedLoop(plant, c, opt)
    assert plant.n_u == 2 and loop.linear_law is not None
    sets = [[quake(1, 3.0)], [quake(2, 3.0)]]
    got = loop.run_batch(sets, durations=[3.0, 2.0], engine="compiled")
    ref = loop.run_batch(sets, durations=[3.0, 2.0], engine="blas")
    for a, b in zip(got, ref, strict=True):
        same(a, b, 1e-12)
        assert np.abs(a.final.buf - b.final.buf).max() <= 1e-12 * np.abs(b.u).max()
