"""TOML writing and hypothesis mutations shared by the fuzz tests.

:func:`to_toml` writes a parsed document back as TOML (every table inline) so that it
reads back equal; :func:`mutate` drops keys, replaces values by TOML values of other
types (huge integers, NaN and infinities, nested arrays, inline tables, dates, random
and quantity-like strings) and adds unknown keys.
"""

from __future__ import annotations

import datetime as dt
import math
import re

from hypothesis import strategies as st

__all__ = ["to_toml", "mutate", "VALUES", "NUMBERS"]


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
NUMBERS = st.one_of(
    st.integers(-10, 10),
    st.integers(-(2**70), 2**70),
    st.sampled_from([10**400, -(10**400), 2**1024, 10**308, 0, -1]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
)
_SCALARS = st.one_of(
    NUMBERS,
    st.booleans(),
    st.text(max_size=20),
    st.builds(lambda n, u: f"{n} {u}".strip(), NUMBERS, st.sampled_from(_QUANTITY_UNITS)),
    st.sampled_from(_QUANTITY_UNITS),
    st.dates(),
    st.sampled_from(["floor1", "tmd", "base", "ground", "in", "kip", "interstory", "ground"]),
)
VALUES = st.one_of(
    _SCALARS,
    st.lists(_SCALARS, max_size=4),
    st.dictionaries(st.sampled_from(["mass", "stiffness", "x", "name", "A"]), _SCALARS,
                    max_size=3),
    st.builds(_nested, st.integers(1, 120), _SCALARS),
    st.lists(st.dictionaries(st.sampled_from(["mass", "stiffness", "damping"]), NUMBERS,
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


def mutate(data: st.DataObject, doc: dict, n_max: int = 4) -> dict:
    for _ in range(data.draw(st.integers(1, n_max), label="mutations")):
        containers = [c for c in _containers(doc) if c]
        target = data.draw(st.sampled_from(containers), label="container")
        keys = list(target) if isinstance(target, dict) else list(range(len(target)))
        op = data.draw(st.sampled_from(["drop", "replace", "replace", "add"]), label="op")
        if op == "add" and isinstance(target, dict):
            target[data.draw(st.sampled_from(["colour", "mass", "A", "units", "x"]))] = \
                data.draw(VALUES, label="added")
            continue
        k = data.draw(st.sampled_from(keys), label="key")
        if op == "drop":
            del target[k]
        else:
            target[k] = data.draw(VALUES, label="value")
    return doc
