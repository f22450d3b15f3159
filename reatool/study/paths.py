"""Parameter paths: the one resolver of sweeps, events, sensitivities and optimisation
(the study-file contract, docs/reference/study_file.rst).

A path names one number of a study or of its model:

- a model parameter or model value (:mod:`reatool.dynamics.paths`): the plant's
  parameter names (``story.floor1.stiffness``, ``story.1.stiffness``,
  ``damper.tmd.actuator.screw_pitch``, a plan level's ``story.floor1.rotational_inertia``
  …) and the model file's other numbers in the same scheme (``story.floor1.height``,
  ``….element.<element>.position``);
- ``controller.<name>.<key>``: a key of a ``[[controller]]`` table (``controller.P.gain``,
  ``controller.SM.force_limit``); a weight entry by state or input name
  (``controller.LQ.Q.floor1.z``, ``controller.LQ.R.tmd.force``) whatever form the weight
  has in the file (number q·I, diagonal list, full matrix, table by name); nested tables
  by dots (``controller.G.safety.limit``);
- run options by their study key: ``delay``, ``sample_time``, ``dt``, ``duration``;
- ``excitation.<i>.<key>``: a key of the i-th ``[[excitation]]`` table (from 1), as
  ``frequency`` of a harmonic load;
- ``sensor.<name>.<key>``: a number of a ``[[sensor]]`` table (``sensor.a8.noise``,
  ``sensor.a8.bias``, ``sensor.a8.gain_error``, ``sensor.a8.saturation``) or of its
  sub-tables (``sensor.a8.filter.cutoff``, ``sensor.a8.filter.order``,
  ``sensor.a8.quantization.bits``); every controller that reads the sensor reads the
  value; ``sensor.<name>.level``: where the sensor is — the level (from 1, bottom; the
  model's ``[[story]]`` tables in order) whose signal it measures, the same signal
  (``sensor.a8.level = 4`` makes ``measures = "floor8.acc"`` read ``"floor4.acc"``), so
  that the estimator is designed and run on the sensor at that level;
  ``sensor.<name>.measures``: the signal itself, by output name (``"floor4.drift"``).

:func:`resolve_path` resolves a path to what it targets (:class:`ParamPath`; an unknown
path names the nearest accepted one); :meth:`StudySource.with_values` (and
:func:`study_with_values`) gives the study with values applied.  Values are what the
files hold: bare numbers in the model file's units (weights and gains too), or strings
with their own unit.  A value is applied to deep copies of the study's files, which are
then loaded and validated as usual, so a value that makes the model invalid (a negative
mass) fails as that file would; a plant parameter the model file does not hold in that
form (a plan level's ``rotational_inertia``, an actuator's ``backdrive_efficiency``) is
set in the plant's parameter vector ``p0`` of the loaded study.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from reatool.control.registry import make_controller
from reatool.dynamics import build_plant
from reatool.dynamics.paths import (
    apply_model_values,
    file_location,
    file_model_paths,
    model_path_kind,
    unknown_path,
)
from reatool.errors import InputError
from reatool.model import model_from_dict
from reatool.study.study import Study, study_from_dict
from reatool.units import to_si

__all__ = ["RUN_OPTIONS", "WEIGHT_KEYS", "ParamPath", "resolve_path", "valid_paths",
           "apply_values", "StudySource", "study_source", "study_with_values", "study_inputs"]

RUN_OPTIONS: dict[str, str] = {"delay": "time", "sample_time": "time", "dt": "time",
                               "duration": "time"}
"""Run options a path may set, with their kind of quantity."""

WEIGHT_KEYS = ("Q", "R")
"""Controller keys holding a weighting matrix (entries addressed by state/input name)."""


@dataclass(frozen=True)
class ParamPath:
    """A resolved parameter path.

    Attributes
    ----------
    path : str
        As written in the study.
    target : {"controller", "run", "model", "excitation", "sensor"}
    location : tuple
        ``("controller", index, key, rest)`` with ``rest`` a state/input name or a dotted
        sub-path (or ""); ``("run", key)``; ``("excitation", index, key)``;
        ``("sensor", index, key, rest)`` (``rest`` a sub-table's key or "");
        ``("model", section, index, sub, key)`` for a number of the model file (see
        :func:`reatool.dynamics.paths.file_location`), ``("parameter", index)`` for a plant
        parameter the file does not hold in that form.
    controller : str or None
        The controller's name (controller paths).
    kind : str or None
        Kind of quantity of the value (``"mass"``, ``"time"`` …) where known, for labels.
    index : int or None
        A model path's entry of the plant's parameter vector ``p`` (None: a model value
        that is not a parameter, or not a model path).
    """

    path: str
    target: str
    location: tuple
    controller: str | None = None
    kind: str | None = None
    index: int | None = None


def _controller_names(study_raw: Mapping) -> list[str]:
    tabs = study_raw.get("controller", [])
    return [str(t.get("name", t.get("kind", ""))) for t in tabs if isinstance(t, dict)]


def _numeric_keys(table: Mapping) -> list[str]:
    return [k for k, v in table.items() if k not in {"name", "host", "direction"}
            and not isinstance(v, dict)
            and not (isinstance(v, list) and v and isinstance(v[0], dict))]


SENSOR_VALUES = ("noise", "bias", "gain_error", "saturation", "seed")
"""The numbers of a ``[[sensor]]`` table a path may set (also where the table omits
them)."""


def _sensor_tables(study_raw: Mapping) -> list[dict]:
    tabs = study_raw.get("sensor", []) or []
    return [t for t in tabs if isinstance(t, dict)] if isinstance(tabs, list) else []


def _levels(model_raw: Mapping, state_names: list[str]) -> list[str]:
    """The levels a sensor may be placed at, bottom to top: the ``[[story]]`` tables'
    names (default ``floor<i>``), or the structure's (the states' prefixes that are
    neither a damper nor the base)."""
    stories = model_raw.get("story")
    if isinstance(stories, list) and stories:
        return [str(t.get("name", f"floor{i + 1}")) if isinstance(t, dict) else ""
                for i, t in enumerate(stories)]
    dampers = {str(t.get("name", f"damper{i + 1}"))
               for i, t in enumerate(model_raw.get("damper", []) or []) if isinstance(t, dict)}
    out: list[str] = []
    for s in state_names:
        head = s.split(".")[0]
        if head not in dampers and head != "base" and head not in out:
            out.append(head)
    return out


def _level_signal(measures: Any, levels: list[str]) -> str | None:
    """The signal of a level a sensor measures (``"acc"`` of ``"floor8.acc"``), or None."""
    head, _, rest = str(measures).partition(".")
    return rest if head in levels and rest else None


def _placed(tab: Mapping, value: Any, levels: list[str], path: str) -> str:
    """``measures`` of a sensor moved to level ``value`` (from 1)."""
    n = len(levels)
    whole = (not isinstance(value, bool) and isinstance(value, int | float)
             and float(value).is_integer())
    if not whole or not 1 <= int(value) <= n:
        raise InputError(f"a sensor's level is a whole number from 1 to {n} (bottom to top: "
                         f"{', '.join(levels)}), got {value!r}", key=path)
    signal = _level_signal(tab.get("measures"), levels)
    if signal is None:  # pragma: no cover - resolve_path checked it
        raise InputError(f"the sensor measures {tab.get('measures')!r}, not a level's signal",
                         key=path)
    return f"{levels[int(value) - 1]}.{signal}"


def _sensor_paths(study_raw: Mapping, levels: list[str] | None = None) -> list[str]:
    out = []
    for tab in _sensor_tables(study_raw):
        name = str(tab.get("name", ""))
        out += [f"sensor.{name}.{k}" for k in SENSOR_VALUES]
        out.append(f"sensor.{name}.measures")
        if levels and _level_signal(tab.get("measures"), levels) is not None:
            out.append(f"sensor.{name}.level")
        for sub in ("filter", "quantization"):
            if isinstance(tab.get(sub), dict):
                out += [f"sensor.{name}.{sub}.{k}" for k in tab[sub] if k != "kind"]
    return out


def _sensor_location(path: str, study_raw: Mapping) -> tuple | None:
    """``("sensor", index, key, rest)`` of a sensor path, or None."""
    tabs = _sensor_tables(study_raw)
    names = [str(t.get("name", "")) for t in tabs]
    for i in sorted(range(len(names)), key=lambda j: -len(names[j])):
        prefix = f"sensor.{names[i]}."
        if not path.startswith(prefix):
            continue
        parts = path[len(prefix):].split(".")
        tab = tabs[i]
        if len(parts) == 1 and parts[0] in (*SENSOR_VALUES, "level", "measures"):
            return ("sensor", i, parts[0], "")
        if (len(parts) == 2 and parts[0] in ("filter", "quantization")
                and isinstance(tab.get(parts[0]), dict) and parts[1] in tab[parts[0]]
                and parts[1] != "kind"):
            return ("sensor", i, parts[0], parts[1])
        return None
    return None


def valid_paths(study_raw: Mapping, model_raw: Mapping, state_names: list[str],
                input_names: list[str], parameters: Mapping[str, int] | None = None
                ) -> list[str]:
    """Every parameter path of a study (for messages).

    Parameters
    ----------
    study_raw, model_raw : mapping
        The parsed study and model files.
    state_names, input_names : list of str
        The plant's measured state names and input names (weight entries).
    parameters : mapping of str to int, optional
        The plant's parameter paths (:meth:`reatool.dynamics.Plant.parameter_paths`).

    Returns
    -------
    list of str
        Controller paths, run options, excitation keys, model paths.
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
    for i, tab in enumerate(study_raw.get("excitation", []) or []):
        if isinstance(tab, dict):
            out += [f"excitation.{i + 1}.{k}" for k in _numeric_keys(tab) if k != "kind"]
    out += _sensor_paths(study_raw, _levels(model_raw, state_names))
    model = list(dict.fromkeys(list(parameters or {}) + file_model_paths(model_raw)))
    return out + model


def resolve_path(path: str, study_raw: Mapping, model_raw: Mapping, state_names: list[str],
                 input_names: list[str], *, file: str | None = None,
                 key: str | None = None, parameters: Mapping[str, int] | None = None
                 ) -> ParamPath:
    """Resolve a parameter path against a study's files (and its plant's parameters).

    Parameters
    ----------
    path : str
    study_raw, model_raw : mapping
        The parsed study and model files.
    state_names, input_names : list of str
        Measured state names and input names of the plant (weight entries).
    file, key : str, optional
        Where the path was written (messages).
    parameters : mapping of str to int, optional
        The plant's parameter paths (:meth:`reatool.dynamics.Plant.parameter_paths`):
        accepted as model paths, with their index.  Without it only the numbers of the
        model file are model paths.

    Returns
    -------
    ParamPath

    Raises
    ------
    InputError
        An unknown path: the nearest accepted one, then the valid ones, on one line.
    """
    def unknown(why: str = "") -> InputError:
        valid = valid_paths(study_raw, model_raw, state_names, input_names, parameters)
        exc = unknown_path(path, valid, file, key)
        if why:
            exc = InputError(exc.reason.replace(f"{path!r}", f"{path!r}{why}", 1), file, key)
        return exc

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
        elif rest and not (isinstance(tab.get(k), dict) and rest in tab[k]):
            # (a key that holds dots itself, "ground.acc" of a process_noise table, is
            # one entry; otherwise the dots walk nested tables)
            sub = tab.get(k)
            for r in parts[3:-1]:
                sub = sub.get(r) if isinstance(sub, dict) else None
            if not isinstance(sub, dict) or parts[-1] not in sub:
                raise unknown()
        elif k not in tab and k != "force_limit":
            raise unknown()
        kind = "force" if k == "force_limit" else None
        return ParamPath(path, "controller", ("controller", idx, k, rest), cname, kind)
    if head == "excitation" and len(parts) == 3:
        tabs = [t for t in study_raw.get("excitation", []) or [] if isinstance(t, dict)]
        if not (parts[1].isdigit() and 1 <= int(parts[1]) <= len(tabs)):
            raise unknown(f": no excitation {parts[1]!r} (1 to {len(tabs)})")
        if parts[2] in ("kind", ""):
            raise unknown()
        return ParamPath(path, "excitation", ("excitation", int(parts[1]) - 1, parts[2]))
    if head == "sensor":
        loc = _sensor_location(path, study_raw)
        if loc is None:
            names = [str(t.get("name", "")) for t in _sensor_tables(study_raw)]
            if len(parts) < 3 or not any(path.startswith(f"sensor.{n}.") for n in names):
                raise unknown(f": no [[sensor]] named {parts[1] if len(parts) > 1 else ''!r}")
            raise unknown()
        if loc[2] == "level":
            levels = _levels(model_raw, state_names)
            measures = _sensor_tables(study_raw)[loc[1]].get("measures")
            if _level_signal(measures, levels) is None:
                raise InputError(f"{path}: the sensor measures {measures!r}, not a signal of "
                                 f"a level ({', '.join(levels)})", file, key)
        return ParamPath(path, "sensor", loc)
    index = (parameters or {}).get(path)
    found = file_location(path, model_raw)
    if found is not None:
        return ParamPath(path, "model", ("model",) + found[0], kind=found[1], index=index)
    if index is not None:
        return ParamPath(path, "model", ("parameter", index), kind=model_path_kind(path),
                         index=index)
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


def apply_values(study_raw: Mapping, model_raw: Mapping,
                 assignment: list[tuple[ParamPath, Any]], state_names: list[str],
                 input_names: list[str]) -> tuple[dict, dict]:
    """Deep copies of the parsed study and model files with values applied.

    Parameters
    ----------
    study_raw, model_raw : mapping
    assignment : list of (ParamPath, value)
        Plant parameters the file does not hold (``("parameter", i)`` locations) are
        left out: :meth:`StudySource.with_values` sets them in the plant.
    state_names, input_names : list of str
        Measured state names and input names (weight entries by name).

    Returns
    -------
    (dict, dict)
        The study and the model file contents.
    """
    s, m = copy.deepcopy(dict(study_raw)), copy.deepcopy(dict(model_raw))
    for pp, value in assignment:
        loc = pp.location
        if loc[0] == "run":
            s[loc[1]] = value
        elif loc[0] == "excitation":
            s["excitation"][loc[1]][loc[2]] = value
        elif loc[0] == "controller":
            _, idx, k, rest = loc
            tab = s["controller"][idx]
            if k in WEIGHT_KEYS and rest:
                _set_weight(tab, k, rest, state_names if k == "Q" else input_names, value)
            elif rest and isinstance(tab[k], dict) and rest in tab[k]:
                tab[k][rest] = value
            elif rest:
                sub = tab[k]
                parts = rest.split(".")
                for r in parts[:-1]:
                    sub = sub[r]
                sub[parts[-1]] = value
            else:
                tab[k] = value
        elif loc[0] == "sensor":
            _, idx, k, rest = loc
            tab = _sensor_tables(s)[idx]
            if k == "level":
                tab["measures"] = _placed(tab, value, _levels(m, state_names), pp.path)
            elif rest:
                tab[k][rest] = value
            else:
                tab[k] = value
        elif loc[0] == "model":
            apply_model_values(m, [(loc[1:], value)])
    return s, m


@dataclass
class StudySource:
    """A study as its files hold it: what a study with values applied is built from
    (picklable: plain dicts and strings, sent to a sweep's workers).

    Commands read a study's typed sections; this is the one place that holds the parsed
    files, to apply values to them and to fingerprint a study's inputs (:meth:`digest`).

    Attributes
    ----------
    study_path : str or None
    model_path : str
        The model file as the study read it.
    state_names, input_names : list of str
        Measured states and inputs of the nominal plant (weight entries by name).
    parameters : dict of str to int
        The plant's parameter paths (:meth:`reatool.dynamics.Plant.parameter_paths`).
    hysteresis : bool
        Whether the study keeps the model's Bouc–Wen tables.
    """

    study_path: str | None
    model_path: str
    state_names: list[str] = field(default_factory=list)
    input_names: list[str] = field(default_factory=list)
    parameters: dict[str, int] = field(default_factory=dict)
    hysteresis: bool = True
    study_data: dict = field(default_factory=dict, repr=False)
    model_data: dict = field(default_factory=dict, repr=False)

    def resolve(self, path: str, key: str | None = None) -> ParamPath:
        """Resolve a parameter path (see :func:`resolve_path`).

        Parameters
        ----------
        path : str
        key : str, optional
            Where the path was written (messages; the file is the study's).

        Returns
        -------
        ParamPath
        """
        return resolve_path(path, self.study_data, self.model_data, self.state_names,
                            self.input_names, file=self.study_path, key=key,
                            parameters=self.parameters)

    def valid_paths(self) -> list[str]:
        """Every accepted parameter path.

        Returns
        -------
        list of str
        """
        return valid_paths(self.study_data, self.model_data, self.state_names, self.input_names,
                           self.parameters)

    def digest(self) -> str:
        """A fingerprint of the study's inputs: the SHA-256 of its parsed files.

        Returns
        -------
        str
            Hex digest (a resumed sweep or evaluation checks that it computes the same
            thing, not only the same values).
        """
        return hashlib.sha256(_inputs_text(self.study_data, self.model_data)).hexdigest()

    def with_values(self, values: Mapping[str, Any], *, without: tuple[str, ...] = ()
                    ) -> Study:
        """The study with values applied, loaded and validated.

        Parameters
        ----------
        values : mapping of str to value
            ``{path: value}``, values as the files hold them (bare numbers in the model
            file's units, or quantity strings).
        without : tuple of str
            Top-level study tables to drop (``("optimize",)``: a case of an optimisation).

        Returns
        -------
        Study

        Raises
        ------
        InputError
            An unknown path; a value the study or model does not accept (a negative mass, a
            delay that is not a multiple of dt).
        """
        pps = [self.resolve(p) for p in values]
        assignment = [(pp, values[pp.path]) for pp in pps]
        s_raw, m_raw = apply_values(self.study_data, self.model_data, assignment, self.state_names,
                                    self.input_names)
        for k in without:
            s_raw.pop(k, None)
        study = study_from_dict(s_raw, self.study_path)
        if not any(pp.target == "model" for pp in pps):
            return study
        plant = self._plant(m_raw, assignment)
        controllers = [make_controller(t, plant, file=self.study_path,
                                       key=f"controller[{i + 1}]", options=study.options,
                                       base_dir=study.base_dir,
                                       siblings=study.controller_tables)
                       for i, t in enumerate(study.controller_tables)]
        return replace(study, model=plant.model, plant=plant, controllers=controllers)

    def plant_with_values(self, values: Mapping[str, Any]) -> Any:
        """The plant of the study's model with model values applied (the controllers and
        run options untouched: a batch of points of one design).

        Parameters
        ----------
        values : mapping of str to value
            ``{path: value}`` of model paths.

        Returns
        -------
        Plant

        Raises
        ------
        InputError
            An unknown path, a value the model does not accept.
        """
        assignment = [(pp, values[pp.path]) for pp in (self.resolve(p) for p in values)]
        _, m_raw = apply_values({}, self.model_data,
                                [(pp, v) for pp, v in assignment if pp.target == "model"],
                                self.state_names, self.input_names)
        return self._plant(m_raw, assignment)

    def _plant(self, m_raw: dict, assignment: list[tuple[ParamPath, Any]]) -> Any:
        """The validated model's plant, plant parameters the file does not hold set."""
        model = model_from_dict(m_raw, source=self.model_path)
        if not self.hysteresis:
            model = model.without_hysteresis()
        plant = build_plant(model)
        direct = [(pp, v) for pp, v in assignment if pp.location[0] == "parameter"]
        if direct:
            p0 = np.array(plant.p0, float)
            for pp, v in direct:
                kind = pp.kind or "dimensionless"
                p0[pp.location[1]] = (to_si(v, kind, model.units, key=pp.path,
                                            file=self.study_path) if isinstance(v, str)
                                      else float(v) * model.units.scale(kind))
            plant = replace(plant, p0=p0)
        return plant


def _inputs_text(study_data: Mapping, model_data: Mapping) -> bytes:
    return json.dumps([study_data, model_data], sort_keys=True, default=str).encode()


def study_inputs(study: Study) -> bytes:
    """A study's inputs as canonical text: its parsed study and model files as JSON with
    sorted keys (what a fingerprint of the inputs hashes, :meth:`StudySource.digest`).

    Parameters
    ----------
    study : Study

    Returns
    -------
    bytes
        UTF-8 JSON.
    """
    return _inputs_text(study.raw, study.model.raw)


def study_source(study: Study) -> StudySource:
    """The files a loaded study was read from (:class:`StudySource`).

    Parameters
    ----------
    study : Study

    Returns
    -------
    StudySource

    Raises
    ------
    InputError
        A study whose model was not read from a model file (nothing to apply values to).
    """
    file = None if study.path is None else str(study.path)
    if study.model.source is None or not study.model.raw:
        raise InputError("values are applied to the study's model file; this study's model "
                         "was not read from one", file, "model")
    return StudySource(study_path=file, model_path=str(Path(study.model.source)),
                       state_names=list(study.plant.measured_state_names),
                       input_names=list(study.plant.input_names),
                       parameters=dict(study.plant.parameter_paths()),
                       hysteresis=study.hysteresis, study_data=copy.deepcopy(study.raw),
                       model_data=copy.deepcopy(study.model.raw))


def study_with_values(study: Study, values: Mapping[str, Any]) -> Study:
    """A study with values applied (see :meth:`StudySource.with_values`).

    Parameters
    ----------
    study : Study
    values : mapping of str to value
        ``{path: value}``.

    Returns
    -------
    Study
    """
    return study_source(study).with_values(values)
