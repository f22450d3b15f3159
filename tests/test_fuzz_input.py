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

import datetime as dt
import faulthandler
import math
import os
import re
import time
import tomllib
from pathlib import Path

import pytest
from conftest import MODELS_DIR
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reatool.errors import InputError
from reatool.model import load_model
from reatool.study import load_study

LONG = os.environ.get("REATOOL_SLOW", "0") not in ("", "0")
N_MODELS = 2000 if LONG else 50
N_STUDIES = 300 if LONG else 15
TIME_LIMIT = 5.0  # seconds per file (the slowest valid model loads in ~0.05 s)
SHIPPED = {p.stem: tomllib.loads(p.read_text(encoding="utf-8"))
           for p in sorted(MODELS_DIR.glob("*.toml"))}


# --- a small TOML writer (inline tables and arrays only) ----------------------------------
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b",
            "\f": "\\f"}


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, dt.date | dt.datetime | dt.time):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """``doc`` as TOML text (every table inline), readable back by tomllib."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in doc.items())


# --- mutations ----------------------------------------------------------------------------
def _nested(depth: int, leaf) -> list:
    out = leaf
    for _ in range(depth):
        out = [out]
    return out


_QUANTITY_UNITS = ["kg", "kN/m", "m", "mm/rev", "kip*s^2/in", "N*m*s/rad", "g", "rad/s", "Hz",
                   "V", "ohm", "uH", "A*h", "kW", "s", "**2", "^99", "(((m", "m^-1^-1", "",
                   "10**10**10 m", "blargh", "kg·m²", "1/s", "%", "°"]
_NUMBERS = st.one_of(
    st.integers(-10, 10),
    st.integers(-(2**70), 2**70),
    st.sampled_from([10**400, -(10**400), 2**1024, 10**308, 0, -1]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
)
_SCALARS = st.one_of(
    _NUMBERS,
    st.booleans(),
    st.text(max_size=20),
    st.builds(lambda n, u: f"{n} {u}".strip(), _NUMBERS, st.sampled_from(_QUANTITY_UNITS)),
    st.sampled_from(_QUANTITY_UNITS),
    st.dates(),
    st.sampled_from(["floor1", "tmd", "base", "ground", "in", "kip", "interstory", "ground"]),
)
_VALUES = st.one_of(
    _SCALARS,
    st.lists(_SCALARS, max_size=4),
    st.dictionaries(st.sampled_from(["mass", "stiffness", "x", "name", "A"]), _SCALARS,
                    max_size=3),
    st.builds(_nested, st.integers(1, 120), _SCALARS),
    st.lists(st.dictionaries(st.sampled_from(["mass", "stiffness", "damping"]), _NUMBERS,
                             max_size=3), max_size=3),
)


def _containers(doc) -> list:
    """Every dict and list inside ``doc`` (``doc`` first), iteratively."""
    out, stack = [], [doc]
    while stack:
        c = stack.pop()
        out.append(c)
        children = c.values() if isinstance(c, dict) else c
        stack.extend(x for x in children if isinstance(x, dict | list))
    return out


def _mutate(data: st.DataObject, doc: dict, n_max: int = 4) -> dict:
    for _ in range(data.draw(st.integers(1, n_max), label="mutations")):
        containers = [c for c in _containers(doc) if c]
        target = data.draw(st.sampled_from(containers), label="container")
        keys = list(target) if isinstance(target, dict) else list(range(len(target)))
        op = data.draw(st.sampled_from(["drop", "replace", "replace", "add"]), label="op")
        if op == "add" and isinstance(target, dict):
            target[data.draw(st.sampled_from(["colour", "mass", "A", "units", "x"]))] = \
                data.draw(_VALUES, label="added")
            continue
        k = data.draw(st.sampled_from(keys), label="key")
        if op == "drop":
            del target[k]
        else:
            target[k] = data.draw(_VALUES, label="value")
    return doc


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
    doc = _mutate(data, tomllib.loads(to_toml(SHIPPED[name])))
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
    doc = _mutate(data, doc, n_max=3)
    doc["controller"] = controllers
    path = tmp_path / "mutated.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    _assert_loads_or_one_line(load_study, path)


def test_the_writer_round_trips_the_shipped_models():
    for doc in SHIPPED.values():
        assert tomllib.loads(to_toml(doc)) == doc
