"""Mutated model and study files: every one loads or is refused with one line, quickly.

Starting from the shipped models (and a small study around the SDOF model), hypothesis
drops keys, replaces values by TOML values of other types (huge integers, NaN and
infinities, nested arrays, inline tables, dates, random and quantity-like strings) and adds
unknown keys; the files are written as TOML and read by :func:`load_model` /
:func:`load_study`, which must return or raise :class:`InputError` whose message is one
line naming the file, each within a time limit.

Cheap by default (50 model files, 15 studies); ``REATOOL_SLOW=1`` runs the long form
(2000 and 300).
"""

from __future__ import annotations

import faulthandler
import os
import time
import tomllib
from pathlib import Path

import pytest
from conftest import MODELS_DIR
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toml_fuzz import mutate, to_toml

from reatool.errors import InputError
from reatool.model import load_model
from reatool.study import load_study

LONG = os.environ.get("REATOOL_SLOW", "0") not in ("", "0")
N_MODELS = 2000 if LONG else 50
N_STUDIES = 300 if LONG else 15
TIME_LIMIT = 5.0  # seconds per file (the slowest valid model loads in ~0.05 s)
SHIPPED = {p.stem: tomllib.loads(p.read_text(encoding="utf-8"))
           for p in sorted(MODELS_DIR.glob("*.toml"))}


def _assert_loads_or_one_line(load, path: Path) -> None:
    faulthandler.dump_traceback_later(60, exit=True)  # a hang ends the run, with a trace
    start = time.perf_counter()
    try:
        load(path)
    except InputError as exc:
        text = str(exc)
        assert "\n" not in text and "\r" not in text, text
        assert str(path) in text, text
    finally:
        faulthandler.cancel_dump_traceback_later()
    assert time.perf_counter() - start < TIME_LIMIT, path.read_text(encoding="utf-8")[:500]


@pytest.mark.slow
@settings(max_examples=N_MODELS, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_mutated_models_load_or_fail_with_one_line(data, tmp_path: Path):
    name = data.draw(st.sampled_from(sorted(SHIPPED)), label="model")
    doc = mutate(data, tomllib.loads(to_toml(SHIPPED[name])))
    path = tmp_path / "mutated.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    _assert_loads_or_one_line(load_model, path)


_STUDY = {
    "model": str(MODELS_DIR / "sdof_tmd.toml"), "hysteresis": False, "nonlinear": False,
    "duration": 5.0, "dt": 0.01, "sample_time": 0.1, "delay": 0.0,
    "display_units": {"length": "cm"},
    "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s",
                    "harmonics": [3, 7, 5, 4], "start": 0.0, "stop": 4.0},
                   {"kind": "ground", "record": "elcentro", "peak": "0.3 g", "start": 0.5},
                   {"kind": "synthetic", "ground_frequency": "15.6 rad/s",
                    "ground_damping": 0.6, "intensity": "0.01 m^2/s^3", "duration": 2.0,
                    "seed": 1, "envelope": {"rise": 0.5, "hold": 1.0, "decay": 0.5}}],
    "controller": [{"name": "passive", "kind": "passive"}],
    "reference": {"source": "x", "passive": {"floor1.disp.peak": 1.0}},
}


@pytest.mark.slow
@settings(max_examples=N_STUDIES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_mutated_studies_load_or_fail_with_one_line(data, tmp_path: Path):
    """Mutations of the run options, excitations, reference and display units."""
    doc = tomllib.loads(to_toml(_STUDY))
    controllers = doc.pop("controller")
    doc = mutate(data, doc, n_max=3)
    doc["controller"] = controllers
    path = tmp_path / "mutated.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    _assert_loads_or_one_line(load_study, path)


def test_the_writer_round_trips_the_shipped_models():
    for doc in SHIPPED.values():
        assert tomllib.loads(to_toml(doc)) == doc
