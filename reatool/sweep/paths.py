"""Parameter paths of a sweep and how a value is applied (the study-file contract,
docs/reference/study_file.rst).

A path names one number of a study or of its model file:

- ``controller.<name>.<key>``: a key of a ``[[controller]]`` table (``controller.P.gain``,
  ``controller.SM.force_limit``); a weight entry by state or input name
  (``controller.LQ.Q.floor1.z``, ``controller.LQ.R.tmd.force``) whatever form the weight
  has in the file (number q·I, diagonal list, full matrix, table by name); nested tables
  by dots (``controller.G.safety.limit``);
- run options by their study key: ``delay``, ``sample_time``, ``dt``, ``duration``;
- model parameters: ``base.<key>``, ``story.<i or name>.<key>`` (i from 1, bottom),
  ``story.<i or name>.hysteresis.<key>``, ``damper.<name>.<key>``,
  ``damper.<name>.actuator.<key>``; plan models (``plan = true``) also
  ``story.<i or name>.element.<element>.<key>`` (``story.floor1.element.frame_A.stiffness``),
  ``….element.<element>.hysteresis.<key>`` and ``base.element.<element>.<key>``.

Values are what the files hold: bare numbers in the model file's units (weights and
gains too), or strings with their own unit.  A value is applied to deep copies of the
parsed study and model files, which are then loaded and validated as usual, so a value
that makes the model invalid (a negative mass) fails as that file would.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from reatool.errors import InputError, nearest

__all__ = ["RUN_OPTIONS", "ParamPath", "resolve_path", "valid_paths", "apply_values"]

RUN_OPTIONS: dict[str, str] = {"delay": "time", "sample_time": "time", "dt": "time",
                               "duration": "time"}
"""Run options a sweep may set, with their kind of quantity."""

WEIGHT_KEYS = ("Q", "R")
"""Controller keys holding a weighting matrix (entries addressed by state/input name)."""

_MODEL_KINDS = {"mass": "mass", "damping": "damping", "stiffness": "stiffness",
                "yield_displacement": "length", "inertia": "inertia",
                "screw_pitch": "length"}
_ACTUATOR_KINDS = {"damping": "rotary_damping", "inertia": "inertia",
                   "screw_pitch": "length", "screw_efficiency": "dimensionless"}
_NOT_PARAMETERS = {"name", "host", "direction"}


@dataclass(frozen=True)
class ParamPath:
    """A resolved parameter path.

    Attributes
    ----------
    path : str
        As written in the study.
    target : {"controller", "run", "model"}
    location : tuple
        ``("controller", index, key, rest)`` with ``rest`` a state/input name or a dotted
        sub-path (or ""); ``("run", key)``; ``("model", section, index, sub, key)`` with
        ``section`` in base/story/damper, ``index`` into its list (None for base) and
        ``sub`` "", "hysteresis" or "actuator" (plan elements: the steps
        ``("element", i)`` or ``("element", i, "hysteresis")``).
    controller : str or None
        The controller's name (controller paths).
    kind : str or None
        Kind of quantity of the value (``"mass"``, ``"time"`` …) where known, for labels.
    """

    path: str
    target: str
    location: tuple
    controller: str | None = None
    kind: str | None = None


def _controller_names(study_raw: dict) -> list[str]:
    tabs = study_raw.get("controller", [])
    return [str(t.get("name", t.get("kind", ""))) for t in tabs if isinstance(t, dict)]


def _story_names(model_raw: dict) -> list[str]:
    return [str(s.get("name", f"floor{i + 1}")) for i, s in
            enumerate(model_raw.get("story", []) or [])]


def _damper_names(model_raw: dict) -> list[str]:
    return [str(d.get("name", f"damper{i + 1}")) for i, d in
            enumerate(model_raw.get("damper", []) or [])]


def _numeric_keys(table: dict) -> list[str]:
    return [k for k, v in table.items() if k not in _NOT_PARAMETERS and not isinstance(v, dict)
            and not (isinstance(v, list) and v and isinstance(v[0], dict))]


def _element_names(level: dict) -> list[str]:
    els = level.get("element", []) if isinstance(level, dict) else []
    return [str(e.get("name", f"element{i + 1}")) for i, e in enumerate(els or [])
            if isinstance(e, dict)]


def _element_paths(label: str, level: dict) -> list[str]:
    out = []
    for nm, e in zip(_element_names(level), level.get("element", []) or [], strict=True):
        out += [f"{label}.element.{nm}.{k}" for k in _numeric_keys(e)]
        if isinstance(e.get("hysteresis"), dict):
            out += [f"{label}.element.{nm}.hysteresis.{k}"
                    for k in _numeric_keys(e["hysteresis"])]
    return out


def _element_location(level: dict, rest: list[str]) -> tuple[tuple, str] | None:
    """``(sub, key)`` of ``element.<name>.<key>`` / ``element.<name>.hysteresis.<key>``
    in a plan level's table (``sub`` the steps from the level to the key's table)."""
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


def valid_paths(study_raw: dict, model_raw: dict, state_names: list[str],
                input_names: list[str]) -> list[str]:
    """Every parameter path of a study (for messages).

    Parameters
    ----------
    study_raw, model_raw : dict
        The parsed study and model files.
    state_names, input_names : list of str
        The plant's measured state names and input names (weight entries).
    """
    out: list[str] = []
    for name, tab in zip(_controller_names(study_raw), study_raw.get("controller", []),
                         strict=True):
        keys = [k for k in tab if k not in ("name", "kind")]
        if "force_limit" not in keys:
            keys.append("force_limit")
        for k in keys:
            if k in WEIGHT_KEYS:
                names = state_names if k == "Q" else input_names
                out += [f"controller.{name}.{k}"] + [f"controller.{name}.{k}.{s}"
                                                    for s in names]
            elif isinstance(tab.get(k), dict):
                out += [f"controller.{name}.{k}.{s}" for s in _numeric_keys(tab[k])]
            else:
                out.append(f"controller.{name}.{k}")
    out += list(RUN_OPTIONS)
    base = model_raw.get("base")
    if isinstance(base, dict):
        out += [f"base.{k}" for k in _numeric_keys(base)] + _element_paths("base", base)
    for i, (nm, st) in enumerate(zip(_story_names(model_raw), model_raw.get("story", []) or [],
                                     strict=True)):
        label = f"story.{i + 1}" if nm == f"floor{i + 1}" and "name" not in st else f"story.{nm}"
        out += [f"{label}.{k}" for k in _numeric_keys(st)] + _element_paths(label, st)
        if isinstance(st.get("hysteresis"), dict):
            out += [f"{label}.hysteresis.{k}" for k in _numeric_keys(st["hysteresis"])]
    for nm, d in zip(_damper_names(model_raw), model_raw.get("damper", []) or [], strict=True):
        out += [f"damper.{nm}.{k}" for k in _numeric_keys(d)]
        if isinstance(d.get("actuator"), dict):
            out += [f"damper.{nm}.actuator.{k}" for k in _numeric_keys(d["actuator"])]
    return out


def resolve_path(path: str, study_raw: dict, model_raw: dict, state_names: list[str],
                 input_names: list[str], *, file: str | None = None,
                 key: str | None = None) -> ParamPath:
    """Resolve a parameter path against a study and its model.

    Parameters
    ----------
    path : str
    study_raw, model_raw : dict
        The parsed study and model files.
    state_names, input_names : list of str
        Measured state names and input names of the plant (weight entries).
    file, key : str, optional
        Where the path was written (messages).

    Raises
    ------
    InputError
        An unknown path; the message lists the valid ones on one line.
    """
    def unknown(why: str = "") -> InputError:
        valid = valid_paths(study_raw, model_raw, state_names, input_names)
        near = nearest(path, valid)
        hint = "" if near is None else f"did you mean {near}?; "
        return InputError(f"unknown parameter path {path!r}{why} ({hint}valid: "
                          f"{', '.join(valid)})", file, key)

    if not isinstance(path, str) or not path:
        raise InputError("expected a parameter path (a string)", file, key)
    parts = path.split(".")
    head = parts[0]
    if path in RUN_OPTIONS:
        return ParamPath(path, "run", ("run", path), kind=RUN_OPTIONS[path])
    if head == "controller" and len(parts) >= 3:
        names = _controller_names(study_raw)
        # controller names may not hold dots, keys may (state names): split after the name
        cname = parts[1]
        if cname not in names:
            raise unknown(f": no controller {cname!r}")
        idx = names.index(cname)
        tab = study_raw["controller"][idx]
        k, rest = parts[2], ".".join(parts[3:])
        if k in ("name", "kind"):
            raise unknown()
        if k in WEIGHT_KEYS and rest:
            names_ok = state_names if k == "Q" else input_names
            if rest not in names_ok or k not in tab:
                raise unknown()
        elif rest:
            sub = tab.get(k)
            for r in parts[3:-1]:
                sub = sub.get(r) if isinstance(sub, dict) else None
            if not isinstance(sub, dict) or parts[-1] not in sub:
                raise unknown()
        elif k not in tab and k != "force_limit":
            raise unknown()
        kind = "force" if k == "force_limit" else None
        return ParamPath(path, "controller", ("controller", idx, k, rest), cname, kind)
    if head in ("story", "base") and "element" in parts[1:3]:  # plan: an element's key
        if head == "base":
            level, idx, rest = model_raw.get("base"), None, parts[1:]
        else:
            names, tabs = _story_names(model_raw), model_raw.get("story", []) or []
            ident = parts[1]
            if ident in names:
                idx = names.index(ident)
            elif ident.isdigit() and 1 <= int(ident) <= len(tabs):
                idx = int(ident) - 1
            else:
                raise unknown(f": no story {ident!r}")
            level, rest = tabs[idx], parts[2:]
        found = _element_location(level, rest) if isinstance(level, dict) else None
        if found is None:
            raise unknown()
        sub, k = found
        kind = ({"yield_displacement": "length"} if "hysteresis" in sub
                else _MODEL_KINDS).get(k, "dimensionless" if "hysteresis" in sub else None)
        return ParamPath(path, "model", ("model", head, idx, sub, k), kind=kind)
    if head == "base" and len(parts) == 2:
        base = model_raw.get("base")
        if not isinstance(base, dict) or parts[1] not in _numeric_keys(base):
            raise unknown()
        return ParamPath(path, "model", ("model", "base", None, "", parts[1]),
                         kind=_MODEL_KINDS.get(parts[1]))
    if head in ("story", "damper") and len(parts) in (3, 4):
        names = _story_names(model_raw) if head == "story" else _damper_names(model_raw)
        tabs = model_raw.get(head, []) or []
        ident = parts[1]
        if ident in names:
            idx = names.index(ident)
        elif head == "story" and ident.isdigit() and 1 <= int(ident) <= len(tabs):
            idx = int(ident) - 1
        else:
            raise unknown(f": no {head} {ident!r}")
        tab = tabs[idx]
        sub = ""
        if len(parts) == 4:
            sub = parts[2]
            if (head, sub) not in (("story", "hysteresis"), ("damper", "actuator")):
                raise unknown()
            tab = tab.get(sub)
            if not isinstance(tab, dict):
                raise unknown(f": the {head} has no {sub} table")
        k = parts[-1]
        if k not in _numeric_keys(tab):
            raise unknown()
        kinds = _ACTUATOR_KINDS if sub == "actuator" else (
            {"yield_displacement": "length"} if sub == "hysteresis" else _MODEL_KINDS)
        return ParamPath(path, "model", ("model", head, idx, sub, k),
                         kind=kinds.get(k, "dimensionless" if sub else None))
    raise unknown()


def _set_weight(tab: dict, key: str, entry: str, names: list[str], value: Any) -> None:
    cur = tab.get(key)
    n = len(names)
    i = names.index(entry)
    if isinstance(cur, dict):
        cur[entry] = value
    elif isinstance(cur, list) and cur and isinstance(cur[0], list):
        cur[i][i] = value
    elif isinstance(cur, list):
        if len(cur) != n:
            raise InputError(f"cannot set one entry of a {len(cur)}-entry weight list "
                             f"(expected {n})", key=key)
        cur[i] = value
    else:
        diag = [cur] * n
        diag[i] = value
        tab[key] = diag


def apply_values(study_raw: dict, model_raw: dict, assignment: list[tuple[ParamPath, Any]],
                 state_names: list[str], input_names: list[str]) -> tuple[dict, dict]:
    """Deep copies of the parsed study and model files with values applied.

    Parameters
    ----------
    study_raw, model_raw : dict
    assignment : list of (ParamPath, value)
    state_names, input_names : list of str
        Measured state names and input names (weight entries by name).

    Returns
    -------
    (dict, dict)
        The study and the model file contents.
    """
    s, m = copy.deepcopy(study_raw), copy.deepcopy(model_raw)
    for pp, value in assignment:
        loc = pp.location
        if loc[0] == "run":
            s[loc[1]] = value
        elif loc[0] == "controller":
            _, idx, k, rest = loc
            tab = s["controller"][idx]
            if k in WEIGHT_KEYS and rest:
                _set_weight(tab, k, rest, state_names if k == "Q" else input_names, value)
            elif rest:
                sub = tab[k]
                parts = rest.split(".")
                for r in parts[:-1]:
                    sub = sub[r]
                sub[parts[-1]] = value
            else:
                tab[k] = value
        else:
            _, section, idx, sub, k = loc
            tab = m[section] if idx is None else m[section][idx]
            for step in (sub if isinstance(sub, tuple) else (sub,) if sub else ()):
                tab = tab[step]
            tab[k] = value
    return s, m
