"""Model-parameter paths: the model part of the one parameter-path resolver.

A model path names one number of a plant's model.  The canonical names are the plant's
(:meth:`reatool.dynamics.Plant.parameter_paths`: ``story.floor1.stiffness``,
``story.1.stiffness``, ``damper.tmd.actuator.screw_pitch``, a plan level's
``story.floor1.rotational_inertia`` and ``story.floor1.center_of_mass.x``,
``damper.tmd.actuator.backdrive_efficiency`` …), each an entry of the parameter vector
``p``.  Model values that are not entries of ``p`` but numbers of the model file are
added in the same naming scheme (``story.<i or name>.<key>`` with ``i`` from 1 at the
bottom, ``story.<…>.hysteresis.<key>``, ``base.<key>``, ``damper.<name>.<key>``,
``damper.<name>.actuator.<key>``, a plan level's ``….element.<element>.<key>``): a
story's ``height``, a plan level's ``radius_of_gyration`` and ``center_of_mass`` (the
file's pair), an element's ``position``, a Bouc–Wen table's keys.

:func:`model_paths` lists them (with their index into ``p``, None for a model value),
:func:`file_location` finds a path's number in a model file and
:func:`apply_model_values` sets it; :func:`parameter_index` is the form for runs that
change ``p`` (events, sensitivities), which refuse a model value that is not a
parameter with that reason.  :mod:`reatool.study.paths` composes these with the
controller, run-option and excitation paths into the one resolver.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from reatool.errors import InputError, nearest

__all__ = ["model_paths", "file_model_paths", "parameter_index", "apply_model_values",
           "model_path_kind", "unknown_path", "file_location", "is_model_value"]

_MODEL_KINDS = {"mass": "mass", "damping": "damping", "stiffness": "stiffness",
                "yield_displacement": "length", "inertia": "inertia",
                "screw_pitch": "length"}
_ACTUATOR_KINDS = {"damping": "rotary_damping", "inertia": "inertia",
                   "screw_pitch": "length", "screw_efficiency": "dimensionless",
                   "backdrive_efficiency": "dimensionless"}
_PLANT_KINDS = {"rotational_inertia": "inertia", "x": "length", "y": "length",
                "height": "length", "radius_of_gyration": "length",
                "center_of_mass": "length", "position": "length"}
_NOT_PARAMETERS = {"name", "host", "direction"}


def _story_names(model_raw: Mapping) -> list[str]:
    return [str(s.get("name", f"floor{i + 1}")) for i, s in
            enumerate(model_raw.get("story", []) or [])]


def _damper_names(model_raw: Mapping) -> list[str]:
    return [str(d.get("name", f"damper{i + 1}")) for i, d in
            enumerate(model_raw.get("damper", []) or [])]


def _numeric_keys(table: Mapping) -> list[str]:
    return [k for k, v in table.items() if k not in _NOT_PARAMETERS and not isinstance(v, dict)
            and not (isinstance(v, list) and v and isinstance(v[0], dict))]


def _element_names(level: Mapping) -> list[str]:
    els = level.get("element", []) if isinstance(level, dict) else []
    return [str(e.get("name", f"element{i + 1}")) for i, e in enumerate(els or [])
            if isinstance(e, dict)]


def _element_paths(label: str, level: Mapping) -> list[str]:
    out = []
    for nm, e in zip(_element_names(level), level.get("element", []) or [], strict=True):
        out += [f"{label}.element.{nm}.{k}" for k in _numeric_keys(e)]
        if isinstance(e.get("hysteresis"), dict):
            out += [f"{label}.element.{nm}.hysteresis.{k}"
                    for k in _numeric_keys(e["hysteresis"])]
    return out


def _element_location(level: Mapping, rest: list[str]) -> tuple[tuple, str] | None:
    """``(sub, key)`` of ``element.<name>.<key>`` / ``element.<name>.hysteresis.<key>``."""
    if len(rest) not in (3, 4) or rest[0] != "element":
        return None
    names = _element_names(level)
    if rest[1] not in names:
        return None
    sub: tuple = ("element", names.index(rest[1]))
    tab = level["element"][sub[1]]
    if len(rest) == 4:
        if rest[2] != "hysteresis" or not isinstance(tab.get("hysteresis"), dict):
            return None
        sub, tab = sub + ("hysteresis",), tab["hysteresis"]
    return (sub, rest[-1]) if rest[-1] in _numeric_keys(tab) else None


def file_model_paths(model_raw: Mapping) -> list[str]:
    """Every model path of the numbers a model file holds.

    Parameters
    ----------
    model_raw : mapping
        The parsed model file.

    Returns
    -------
    list of str
        ``base.<key>``, ``story.<name>.<key>``, ``damper.<name>.<key>`` … in file order
        (stories by name, ``floor<i>`` when unnamed).
    """
    out: list[str] = []
    base = model_raw.get("base")
    if isinstance(base, dict):
        out += [f"base.{k}" for k in _numeric_keys(base)] + _element_paths("base", base)
    for nm, st in zip(_story_names(model_raw), model_raw.get("story", []) or [],
                      strict=True):
        label = f"story.{nm}"
        out += [f"{label}.{k}" for k in _numeric_keys(st)] + _element_paths(label, st)
        if isinstance(st.get("hysteresis"), dict):
            out += [f"{label}.hysteresis.{k}" for k in _numeric_keys(st["hysteresis"])]
    for nm, d in zip(_damper_names(model_raw), model_raw.get("damper", []) or [], strict=True):
        out += [f"damper.{nm}.{k}" for k in _numeric_keys(d)]
        if isinstance(d.get("actuator"), dict):
            out += [f"damper.{nm}.actuator.{k}" for k in _numeric_keys(d["actuator"])]
    return out


def file_location(path: str, model_raw: Mapping) -> tuple[tuple, str | None] | None:
    """Where a model path's number is in a model file.

    Parameters
    ----------
    path : str
    model_raw : mapping
        The parsed model file.

    Returns
    -------
    ((str, int or None, str or tuple, str), str or None) or None
        ``((section, index, sub, key), kind)``: ``section`` in base/story/damper,
        ``index`` into its list (None for base), ``sub`` "", "hysteresis", "actuator"
        or the steps ``("element", i[, "hysteresis"])``; the value's kind of quantity
        where known.  None where the file holds no such number.
    """
    parts = path.split(".")
    head = parts[0]
    if head in ("story", "base") and "element" in parts[1:3]:  # plan: an element's key
        if head == "base":
            level, idx, rest = model_raw.get("base"), None, parts[1:]
        else:
            tabs = model_raw.get("story", []) or []
            idx = _level_index(parts[1], _story_names(model_raw), len(tabs))
            if idx is None:
                return None
            level, rest = tabs[idx], parts[2:]
        found = _element_location(level, rest) if isinstance(level, dict) else None
        if found is None:
            return None
        sub, k = found
        kind = ({"yield_displacement": "length"} if "hysteresis" in sub
                else _MODEL_KINDS).get(k, "dimensionless" if "hysteresis" in sub else None)
        return (head, idx, sub, k), kind
    if head == "base" and len(parts) == 2:
        base = model_raw.get("base")
        if not isinstance(base, dict) or parts[1] not in _numeric_keys(base):
            return None
        return ("base", None, "", parts[1]), _MODEL_KINDS.get(parts[1])
    if head in ("story", "damper") and len(parts) in (3, 4):
        tabs = model_raw.get(head, []) or []
        if head == "story":
            idx = _level_index(parts[1], _story_names(model_raw), len(tabs))
        else:
            names = _damper_names(model_raw)
            idx = names.index(parts[1]) if parts[1] in names else None
        if idx is None:
            return None
        tab = tabs[idx]
        sub = ""
        if len(parts) == 4:
            sub = parts[2]
            if (head, sub) not in (("story", "hysteresis"), ("damper", "actuator")):
                return None
            tab = tab.get(sub)
            if not isinstance(tab, dict):
                return None
        k = parts[-1]
        if k not in _numeric_keys(tab):
            return None
        kinds = _ACTUATOR_KINDS if sub == "actuator" else (
            {"yield_displacement": "length"} if sub == "hysteresis" else _MODEL_KINDS)
        return (head, idx, sub, k), kinds.get(k, "dimensionless" if sub else None)
    return None


def _level_index(ident: str, names: list[str], n: int) -> int | None:
    if ident in names:
        return names.index(ident)
    if ident.isdigit() and 1 <= int(ident) <= n:
        return int(ident) - 1
    return None


def model_path_kind(path: str) -> str:
    """The kind of quantity of a model path's value (for its units).

    Parameters
    ----------
    path : str
        A model path.

    Returns
    -------
    str
        A kind of :data:`reatool.units.DIMENSIONS` (``"dimensionless"`` when unknown).
    """
    parts = path.split(".")
    last = parts[-1]
    if len(parts) > 2 and parts[-2] == "actuator":
        return _ACTUATOR_KINDS.get(last, "dimensionless")
    if len(parts) > 2 and parts[-2] == "center_of_mass":
        return "length"
    if "hysteresis" in parts[:-1]:
        return "length" if last == "yield_displacement" else "dimensionless"
    return _MODEL_KINDS.get(last) or _PLANT_KINDS.get(last, "dimensionless")


def model_paths(plant: Any) -> dict[str, int | None]:
    """Every accepted model path of a plant: parameter → its index in ``p``, model value →
    None.

    Parameters
    ----------
    plant : Plant
        The plant (its model file's numbers from ``plant.model.raw`` where it was read
        from one).

    Returns
    -------
    dict of str to (int or None)
        The plant's parameter paths first (:meth:`Plant.parameter_paths`), then the model
        file's other numbers.
    """
    out: dict[str, int | None] = dict(plant.parameter_paths())
    for p in file_model_paths(getattr(plant.model, "raw", None) or {}):
        out.setdefault(p, None)
    return out


def unknown_path(path: object, valid: list[str], file: str | None = None,
                 key: str | None = None, what: str = "parameter path") -> InputError:
    """The error for an unknown path: the nearest accepted one, then every valid one.

    Parameters
    ----------
    path : object
        The path as written.
    valid : list of str
        The accepted paths.
    file, key : str, optional
        Location (as in :class:`InputError`).
    what : str
        What the path names (``"parameter path"``, ``"model parameter"``).

    Returns
    -------
    InputError
        To raise.
    """
    near = nearest(path, valid) if isinstance(path, str) else None
    hint = "" if near is None else f"did you mean {near}?; "
    return InputError(f"unknown {what} {path!r} ({hint}valid: {', '.join(valid)})", file, key)


def parameter_index(path: str, plant: Any, *, file: str | None = None,
                    key: str | None = None, use: str = "changed during a run") -> int:
    """The entry of ``p`` a model path names (events, sensitivities).

    Parameters
    ----------
    path : str
    plant : Plant
    file, key : str, optional
        Where the path was written (messages).
    use : str
        What is done with the parameter, for the message on a model value that is not one
        (``"changed during a run"``, ``"differentiated"``).

    Returns
    -------
    int
        Index into ``plant.p0``.

    Raises
    ------
    InputError
        An unknown path (with the nearest accepted one), or a model value that is not a
        parameter of the plant (a story's height: it can be swept, not {use}).
    """
    params = plant.parameter_paths()
    if isinstance(path, str) and path in params:
        return params[path]
    if is_model_value(path, plant):
        raise InputError(f"{path} is a model value, not a parameter of the plant: it can be "
                         f"swept (reatool sweep), not {use}", file, key)
    known = model_paths(plant)
    near = nearest(path, known) if isinstance(path, str) else None
    hint = "" if near is None else f" (did you mean {near}?)"
    raise InputError(f"unknown model parameter {path!r}{hint}; known: {', '.join(known)}",
                     file, key)


def is_model_value(path: object, plant: Any) -> bool:
    """Whether a path names a number of the model file that is not a plant parameter.

    Parameters
    ----------
    path : object
        The path as written.
    plant : Plant

    Returns
    -------
    bool
        True for a story's height, a plan level's radius of gyration … (in either story
        form, ``story.1.height`` or ``story.floor1.height``).
    """
    if not isinstance(path, str) or path in plant.parameter_paths():
        return False
    return file_location(path, getattr(plant.model, "raw", None) or {}) is not None


def apply_model_values(model_raw: dict, assignment: list[tuple[tuple, Any]]) -> None:
    """Set numbers of a model file's contents in place.

    Parameters
    ----------
    model_raw : dict
        The parsed model file (changed).
    assignment : list of (location, value)
        :attr:`ModelPath.location` tuples and values as the file holds them.
    """
    for (section, idx, sub, k), value in assignment:
        tab = model_raw[section] if idx is None else model_raw[section][idx]
        for step in (sub if isinstance(sub, tuple) else (sub,) if sub else ()):
            tab = tab[step]
        tab[k] = value
