"""Electrical quantities at the file boundary, and strict reading of small parameter tables.

The model file's unit system (length, force, time) defines no electrical unit, so a bare
number for an electrical quantity (voltage, resistance, inductance, capacitance, current,
charge, emf constant) is read in SI: V, Ω, H, F, A, C, V·s/rad.  Quantities that the file's
unit system does define (power, energy, torque, time, frequency) follow the contract: bare
numbers are in the file's units (``rated_power = 50000`` in a kip-inch file is 50000
kip·in/s).  Any value may be a string with its own unit (``"50 kW"``, ``"0.11 ohm"``,
``"50 uH"``, ``"100 A*h"``, ``"0.24588 V*s/rad"``); pint treats ``rad`` as dimensionless.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reatool.errors import InputError, unknown_key
from reatool.units import DIMENSIONS, UnitSystem, finite_number, quantity_to, to_si

__all__ = ["ELECTRICAL_UNITS", "REQUIRED", "MAX_INT", "quantity_to_si", "Field", "read_fields"]

MAX_INT = 2**31 - 1
"""Largest integer (in size) accepted in an ``"int"`` field (pole counts, quadrants)."""

REQUIRED: Any = object()
"""Default of a `Field` that must be present."""

ELECTRICAL_UNITS: dict[str, str] = {
    "voltage": "V",
    "current": "A",
    "resistance": "ohm",
    "inductance": "H",
    "capacitance": "F",
    "charge": "C",
    "emf_constant": "V*s",  # V·s/rad = N·m/A
}
"""SI unit of each electrical kind (bare numbers are read in these units)."""


def quantity_to_si(value: Any, kind: str, units: UnitSystem, *, file: str | Path | None = None,
                   key: str | None = None) -> float:
    """Convert a file value of an electrical or mechanical kind to SI.

    Parameters
    ----------
    value : float, int or str
        A bare number or a string with its own unit.
    kind : str
        A key of `ELECTRICAL_UNITS` or of `reatool.units.DIMENSIONS`.
    units : UnitSystem
        The file's unit system (used for bare numbers of mechanical kinds).
    file, key : str, optional
        Location for error messages.

    Returns
    -------
    float
        The value in SI (`ELECTRICAL_UNITS`, or the mechanical kind's SI unit).

    Raises
    ------
    InputError
        Wrong type, unreadable quantity or wrong dimension.
    """
    fname = None if file is None else str(file)
    if kind in DIMENSIONS:
        return to_si(value, kind, units, key=key, file=fname)
    if kind not in ELECTRICAL_UNITS:
        raise KeyError(kind)
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise InputError(f"expected a number or a quantity string, got {value!r}", fname, key)
    if not isinstance(value, str):
        return finite_number(value, file=fname, key=key)
    si = ELECTRICAL_UNITS[kind]
    return quantity_to(value, si, what=f"a {kind} in {si}", file=fname, key=key)


@dataclass(frozen=True)
class Field:
    """One key of a parameter table.

    Attributes
    ----------
    name : str
        The key in the file.
    kind : str
        Unit kind (`quantity_to_si`), ``"number"`` (dimensionless float), ``"int"`` or
        ``"str"``.
    default : Any
        Value when absent; `REQUIRED` makes the key required.
    positive, nonnegative : bool
        Range checks on numeric values.
    choices : tuple, optional
        Allowed values (strings or ints).
    attr : str, optional
        The attribute name it fills (defaults to ``name``).
    """

    name: str
    kind: str
    default: Any = REQUIRED
    positive: bool = False
    nonnegative: bool = False
    choices: tuple | None = None
    attr: str | None = None


def read_fields(table: Mapping[str, Any], fields: list[Field], units: UnitSystem,
                file: str | Path | None, key: str, *, ignore: tuple[str, ...] = ()
                ) -> dict[str, Any]:
    """Read a table strictly: unknown keys, missing keys, wrong units → InputError.

    Parameters
    ----------
    table : mapping
        The parsed TOML table.
    fields : list of Field
        The accepted keys.
    units : UnitSystem
        The file's unit system.
    file : str or Path, optional
        The file, for messages.
    key : str
        The table's key path (``damper[1].actuator.machine``).
    ignore : tuple of str
        Keys that are accepted but read elsewhere (``kind``).

    Returns
    -------
    dict
        Attribute name → SI value.
    """
    fname = None if file is None else str(file)
    if not isinstance(table, Mapping):
        raise InputError(f"expected a table, got {type(table).__name__}", fname, key)
    known = {f.name for f in fields} | set(ignore)
    for k in table:
        if k not in known:
            raise InputError(unknown_key(k, known, f"accepted: {', '.join(sorted(known))}"), fname,
                             f"{key}.{k}")
    out: dict[str, Any] = {}
    for f in fields:
        fkey = f"{key}.{f.name}"
        if f.name not in table:
            if f.default is REQUIRED:
                raise InputError("missing required key", fname, fkey)
            out[f.attr or f.name] = f.default
            continue
        raw = table[f.name]
        if f.kind == "str":
            if not isinstance(raw, str):
                raise InputError(f"expected a string, got {raw!r}", fname, fkey)
            val: Any = raw
        elif f.kind == "int":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise InputError(f"expected an integer, got {raw!r}", fname, fkey)
            if abs(raw) > MAX_INT:
                raise InputError(f"must be at most {MAX_INT} in size", fname, fkey)
            val = raw
        elif f.kind == "number":
            if isinstance(raw, bool) or not isinstance(raw, int | float):
                raise InputError(f"expected a number, got {raw!r}", fname, fkey)
            val = finite_number(raw, file=fname, key=fkey)
        else:
            val = quantity_to_si(raw, f.kind, units, file=fname, key=fkey)
        if f.choices is not None and val not in f.choices:
            raise InputError(f"must be one of {', '.join(map(str, f.choices))}, got {val!r}",
                             fname, fkey)
        if f.positive and not val > 0:
            raise InputError(f"must be positive, got {raw!r}", fname, fkey)
        if f.nonnegative and not val >= 0:
            raise InputError(f"must not be negative, got {raw!r}", fname, fkey)
        out[f.attr or f.name] = val
    return out
