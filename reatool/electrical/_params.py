"""Symbolic twins of parameter dataclasses: the same model code builds parametric graphs.

`symbolic_twin` copies a (nested) frozen dataclass with every finite float field replaced
by a CasADi SX symbol named by its path (``machine.Rs``).  The compiled functions take the
parameter vector as an input, so one compilation serves every parameter value (and the
lead's closed loop can differentiate with respect to any of them).  Integers, booleans,
strings and non-finite floats (``inf`` meaning "no limit", ``nan`` meaning "default")
stay numeric: they change the structure of the graph, and are part of `structure_key`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import casadi as ca

__all__ = ["symbolic_twin", "structure_key"]


def symbolic_twin(obj: Any, prefix: str) -> tuple[Any, list[ca.SX], list[str], list[float]]:
    """Replace the finite float fields of ``obj`` (recursively) by SX symbols.

    Parameters
    ----------
    obj : dataclass instance
        A drive, machine or store (nested dataclasses are visited).
    prefix : str
        The symbols' name prefix (``"drive"`` gives ``drive.machine.Rs``).

    Returns
    -------
    twin, symbols, names, values
        The copy with symbols, the symbols, their dotted names and the replaced values.
    """
    syms: list[ca.SX] = []
    names: list[str] = []
    vals: list[float] = []

    def visit(o: Any, path: str) -> Any:
        if not dataclasses.is_dataclass(o):
            return o
        changes = {}
        for f in dataclasses.fields(o):
            v = getattr(o, f.name)
            p = f"{path}.{f.name}" if path else f.name
            if dataclasses.is_dataclass(v):
                changes[f.name] = visit(v, p)
            elif isinstance(v, float) and math.isfinite(v):
                s = ca.SX.sym(p)
                syms.append(s)
                names.append(p)
                vals.append(v)
                changes[f.name] = s
        return dataclasses.replace(o, **changes)

    twin = visit(obj, prefix)
    return twin, syms, names, vals


def structure_key(obj: Any) -> tuple:
    """What fixes the graph's structure: types and the non-float (or non-finite) fields.

    Parameters
    ----------
    obj : object
        A dataclass instance (visited recursively), or any hashable value.

    Returns
    -------
    tuple
        Equal for two objects that differ only in finite float fields.
    """
    if not dataclasses.is_dataclass(obj):
        return (obj,)
    key: list[Any] = [type(obj).__name__]
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            key.append((f.name, structure_key(v)))
        elif isinstance(v, float) and math.isfinite(v):
            key.append((f.name, "float"))
        elif isinstance(v, float):
            key.append((f.name, "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")))
        else:
            key.append((f.name, v))
    return tuple(key)
