"""The points of a sweep: ``[[sweep]]`` tables and ``sweep_mode`` (the study-file contract).

::

    sweep_mode = "grid"                 # default: every combination; "zip": side by side

    [[sweep]]
    path = "controller.P.gain"
    values = [5, 10, 15]                # or
    # linspace = [a, b, n]              # numpy.linspace(a, b, n)
    # logspace = [a, b, n]              # numpy.logspace(a, b, n): exponents, 10**a … 10**b

Values are bare numbers in the model file's units or strings with a unit (``values``
only).  Points are numbered from 0 in grid order (the last sweep varies fastest).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from reatool.errors import InputError

__all__ = ["SweepAxis", "sweep_axes", "sweep_points"]

_KEYS = {"path", "values", "linspace", "logspace"}


class SweepAxis:
    """One ``[[sweep]]`` table: a path and its values.

    Attributes
    ----------
    path : str
    values : list
        Python numbers (or quantity strings).
    key : str
        Key path of the table in the study (``sweep[1]``).
    """

    def __init__(self, path: str, values: list, key: str):
        self.path, self.values, self.key = path, values, key

    def __repr__(self) -> str:
        return f"SweepAxis({self.path!r}, {self.values!r})"


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _spaced(spec: Any, kind: str, file: str | None, key: str) -> list[float]:
    if (not isinstance(spec, list) or len(spec) != 3 or not all(_number(v) for v in spec)):
        raise InputError(f"expected [a, b, n] (numbers, n a whole number), got {spec!r}",
                         file, key)
    a, b, n = spec
    if isinstance(n, float) and not n.is_integer() or n < 1:
        raise InputError(f"n must be a positive whole number, got {n!r}", file, key)
    fn = np.linspace if kind == "linspace" else np.logspace
    return [float(v) for v in fn(float(a), float(b), int(n))]


def sweep_axes(study_raw: dict, file: str | None = None) -> list[SweepAxis]:
    """The ``[[sweep]]`` tables of a parsed study.

    Raises
    ------
    InputError
        No sweep, a table without ``path`` or with none or several of ``values``,
        ``linspace``, ``logspace``, an empty value list, unknown keys, a path swept twice.
    """
    tabs = study_raw.get("sweep")
    if tabs is None:
        raise InputError("the study has no [[sweep]] table", file, "sweep")
    if isinstance(tabs, dict):
        tabs = [tabs]
    if not isinstance(tabs, list) or not tabs:
        raise InputError("expected one or more [[sweep]] tables", file, "sweep")
    axes, seen = [], set()
    for i, t in enumerate(tabs):
        key = f"sweep[{i + 1}]"
        if not isinstance(t, dict):
            raise InputError("expected a table", file, key)
        extra = sorted(set(t) - _KEYS)
        if extra:
            raise InputError(f"unknown key {extra[0]!r} (expected path and one of values, "
                             "linspace, logspace)", file, f"{key}.{extra[0]}")
        path = t.get("path")
        if not isinstance(path, str) or not path:
            raise InputError("missing (a parameter path such as controller.LQ.R)", file,
                             f"{key}.path")
        given = [k for k in ("values", "linspace", "logspace") if k in t]
        if len(given) != 1:
            raise InputError("give exactly one of values, linspace, logspace", file, key)
        how = given[0]
        if how == "values":
            vals = t["values"]
            if not isinstance(vals, list):
                vals = [vals]
            if not vals:
                raise InputError("empty value list", file, f"{key}.values")
            for v in vals:
                if not (_number(v) or isinstance(v, str)):
                    raise InputError(f"expected numbers or quantity strings, got {v!r}",
                                     file, f"{key}.values")
            values = [float(v) if isinstance(v, float) else v for v in vals]
        else:
            values = _spaced(t[how], how, file, f"{key}.{how}")
        if path in seen:
            raise InputError(f"path {path!r} is swept twice", file, f"{key}.path")
        seen.add(path)
        axes.append(SweepAxis(path, values, key))
    return axes


def sweep_points(axes: list[SweepAxis], mode: str = "grid", file: str | None = None
                 ) -> list[dict[str, Any]]:
    """The points of a sweep: one ``{path: value}`` per point, in order.

    Parameters
    ----------
    axes : list of SweepAxis
    mode : {"grid", "zip"}
        ``grid``: the product of the axes (the last varies fastest); ``zip``: the i-th
        value of every axis together (equal lengths).
    """
    if mode not in ("grid", "zip"):
        raise InputError(f"expected \"grid\" or \"zip\", got {mode!r}", file, "sweep_mode")
    paths = [a.path for a in axes]
    if mode == "zip":
        n = {len(a.values) for a in axes}
        if len(n) > 1:
            raise InputError("sweep_mode = \"zip\" needs value lists of one length, got "
                             + ", ".join(f"{a.path}: {len(a.values)}" for a in axes),
                             file, "sweep_mode")
        combos = zip(*[a.values for a in axes], strict=True)
    else:
        combos = itertools.product(*[a.values for a in axes])
    return [dict(zip(paths, c, strict=True)) for c in combos]
