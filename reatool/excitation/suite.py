"""Record suites: the sets of ground motions that controllers are evaluated on.

:func:`load_suite` reads a suite from

- a suite file (TOML, below);
- a directory: every PEER AT2 file in it (``*.AT2``, any case), in name order;
- ``fema-p695:far-field``, ``fema-p695:near-field`` (also ``near-field-pulse``,
  ``near-field-no-pulse``): a FEMA P695 set (:mod:`reatool.excitation.fema`, the
  optional extra ``reatool[records]``);
- one record (an embedded name such as ``elcentro``, an AT2 or a text file): a suite
  of one.

A file is a suite file when its name ends in ``.toml``, or when (any other name but
``*.AT2``) its text is TOML holding at least one of the keys ``record``, ``fema_p695``
or ``directory`` — so a suite saved as ``suite.txt`` is read as a suite, not as a text
record; any other file is read as a record.  What is not a regular file (a FIFO, a
device) is refused before it is opened.

A suite file (relative paths from its directory; bare numbers SI — m/s², s; strings
with their own unit, ``g`` = standard gravity)::

    name = "far-field, two pairs"     # optional (default: the file's stem)
    description = "…"                 # optional
    fema_p695 = "far-field"           # optional: the records of a FEMA P695 set
    directory = "records"             # optional: every AT2 file of a directory
    select = ["RSN953_*", "RSN960_*"] # optional: keep records whose names match
                                      # (shell patterns), in this order
    max_duration = "20 s"             # optional: cut every record to this length
                                      # (quick checks; the criteria then describe the
                                      # cut records)
    scale_to = { pga = "0.4 g" }      # optional, see reatool.excitation.scaling
    scales = [0.5, 1.0, 1.5]          # optional intensity list (default [1.0])

    [[record]]                        # any number, after the set and directory ones
    file = "rec/A.AT2"                # an AT2 or text file, or
    name = "elcentro"                 # an embedded record; with file: its name
    unit = "g"                        # text files: unit of the values
    record_dt = 0.01                  # one-column text files: the step [s]
    scale = 1.2                       # optional factor of this record
    normalization = 0.65              # optional FEMA P695 normalisation factor
    pair = "EQ1"                      # optional: this record and one other [[record]]
                                      # with the same pair are the two horizontal
                                      # components of one ground motion (first along
                                      # x, second along y)

Every record of a suite has its own name (both components of a FEMA P695 pair are two
records); a name used twice is refused.  The two components of a FEMA P695 record are a
pair of their own (``meta["pair"]``, ``RSN953``); :attr:`RecordSuite.pairs` lists the
pairs, which an evaluation of a plan model runs as one bidirectional excitation (planar
models run every component on its own).  A ``pair`` name given to one record only, or to
more than two, is refused.  Any other key, a missing or malformed record
file, a bad ``scale_to`` raise :class:`~reatool.errors.InputError` naming the file and
the key.
"""

from __future__ import annotations

import fnmatch
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from reatool.errors import InputError
from reatool.excitation._tables import check_keys, is_number
from reatool.excitation.fema import FEMA_SETS, fema_p695_records
from reatool.excitation.records import EMBEDDED_RECORDS, GroundRecord, load_record, read_at2
from reatool.excitation.scaling import (
    ScaleTarget,
    scale_factors,
    scale_list,
    scale_target_from_table,
)
from reatool.files import read_input_text, regular_file
from reatool.units import UnitSystem, finite_number, to_si

__all__ = ["RecordSuite", "load_suite", "suite_from_dict", "FEMA_PREFIX"]

FEMA_PREFIX = "fema-p695:"
_SI = UnitSystem()
_TOP = ("name", "description", "fema_p695", "directory", "select", "max_duration",
        "scale_to", "scales", "record")
_SUITE_KEYS = frozenset({"record", "fema_p695", "directory"})
"""The keys that make a TOML file a suite file (at least one of them is needed)."""
_RECORD = ("file", "name", "unit", "record_dt", "scale", "normalization", "pair")


@dataclass
class RecordSuite:
    """A set of ground-motion records and how they are scaled.

    Attributes
    ----------
    name : str
    records : list of GroundRecord
        The records as read (per-record ``scale`` and ``max_duration`` applied), before
        ``scale_to``.
    scale_to : ScaleTarget or None
    scales : tuple of float
        Intensity factors (incremental analysis); ``(1.0,)`` by default.
    source : str
        Where the suite came from (file, directory, set).
    description : str or None
    """

    name: str
    records: list[GroundRecord]
    scale_to: ScaleTarget | None = None
    scales: tuple[float, ...] = (1.0,)
    source: str = ""
    description: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        """The records' names, in suite order."""
        return [r.name for r in self.records]

    @property
    def pairs(self) -> dict[str, tuple[str, str]]:
        """The pairs of components (``meta["pair"]``) whose two records are both in the
        suite: pair name → (first, second) record names, in suite order."""
        groups: dict[str, list[str]] = {}
        for r in self.records:
            p = r.meta.get("pair")
            if p is not None:
                groups.setdefault(str(p), []).append(r.name)
        return {p: (g[0], g[1]) for p, g in groups.items() if len(g) == 2}

    @property
    def needs_first_mode(self) -> bool:
        """Whether ``scale_to`` refers to the model's first-mode period."""
        return self.scale_to is not None and self.scale_to.needs_first_mode

    def factors(self, first_mode_period: float | None = None) -> list[float]:
        """Each record's ``scale_to`` factor (1 without a target).

        Parameters
        ----------
        first_mode_period : float, optional
            The model's first-mode period [s], for a ``scale_to`` period of ``"first-mode"``.

        Returns
        -------
        list of float
            One per record, in order.
        """
        if self.scale_to is None:
            return [1.0] * len(self.records)
        return scale_factors(self.records, self.scale_to, first_mode_period)

    def scaled(self, first_mode_period: float | None = None) -> list[GroundRecord]:
        """The records scaled to ``scale_to`` (the factor in ``meta["scale_factor"]``).

        Parameters
        ----------
        first_mode_period : float, optional
            The model's first-mode period [s], for a ``scale_to`` period of ``"first-mode"``.

        Returns
        -------
        list of GroundRecord
        """
        return [replace(r.times(f), meta={**r.meta, "scale_factor": f})
                for r, f in zip(self.records, self.factors(first_mode_period), strict=True)]

    def with_scales(self, scales) -> RecordSuite:
        """The same suite with another intensity list.

        Parameters
        ----------
        scales : iterable of float
            The intensity factors (:func:`~reatool.excitation.scaling.scale_list`).

        Returns
        -------
        RecordSuite

        Raises
        ------
        InputError
            A bad list (named ``--scales``).
        """
        return replace(self, scales=scale_list(list(scales), key="--scales"))

    def describe(self) -> str:
        """One line for reports.

        Returns
        -------
        str
            The name, the number of records, how they are scaled and the intensity factors.
        """
        how = self.scale_to.describe() if self.scale_to is not None else "records as given"
        sc = ", ".join(f"{s:g}" for s in self.scales)
        return f"{self.name}: {len(self.records)} records; {how}; intensity factors {sc}"


def load_suite(spec: str | Path, *, base_dir: str | Path | None = None, file: Any = None,
               key: str | None = None) -> RecordSuite:
    """A suite from a suite file, a directory of AT2 files, a FEMA P695 set or a record.

    Parameters
    ----------
    spec : str or Path
        See the module docstring.
    base_dir : str or Path, optional
        Directory of a relative ``spec`` (a study file's).
    file, key : optional
        Where ``spec`` was given (a study file and key, or a command-line option), for
        messages.

    Returns
    -------
    RecordSuite
        The records with their scale factors.

    Raises
    ------
    InputError
        One line naming the file and key.

    Examples
    --------
    >>> import reatool as rt
    >>> suite = rt.load_suite("elcentro")          # one record: a suite of one
    >>> [r.name for r in suite.records], suite.scales
    (['elcentro'], (1.0,))
    """
    text = str(spec).strip()
    if not text:
        raise InputError("expected a suite file, a directory of AT2 files, "
                         f"{FEMA_PREFIX}far-field|near-field or a record", file, key)
    if text.lower().startswith(FEMA_PREFIX):
        set_name = text[len(FEMA_PREFIX):]
        try:
            recs = fema_p695_records(set_name)
        except InputError as exc:
            raise InputError(exc.reason, file, key) from None
        return RecordSuite(f"FEMA P695 {set_name}", recs, source=text)
    if text.lower() in EMBEDDED_RECORDS:
        rec = load_record(text)
        return RecordSuite(rec.name, [rec], source=text)
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.is_dir():
        return RecordSuite(path.name, _directory(path, file, key), source=str(path))
    if not path.exists():
        raise InputError(f"{path}: no such suite file, directory or record (a suite is a "
                         f"TOML file, a directory of AT2 files, {FEMA_PREFIX}far-field or "
                         f"{FEMA_PREFIX}near-field)", file, key)
    regular_file(path, file, key, "suite file or record file")  # no FIFO, no /dev/zero
    if path.suffix.lower() == ".toml":
        return suite_from_dict(_read_toml(path), path)
    if path.suffix.lower() != ".at2":
        table = _suite_table(path)
        if table is not None:
            return suite_from_dict(table, path)
    rec = load_record(path, file=file, key=key)
    return RecordSuite(rec.name, [rec], source=str(path))


def _read_toml(path: Path) -> dict:
    text = read_input_text(path, what="suite file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"TOML syntax error: {exc}", path) from None
    except (RecursionError, ValueError, MemoryError) as exc:
        raise InputError(f"cannot read the file ({type(exc).__name__})", path) from None


def _suite_table(path: Path) -> dict | None:
    """The table of a suite file not named ``*.toml``: a file whose text is TOML holding
    one of the keys ``record``, ``fema_p695`` or ``directory``; None for anything else
    (a text record, which then reads as one)."""
    try:
        table = tomllib.loads(read_input_text(path, what="suite file or record file"))
    except (tomllib.TOMLDecodeError, RecursionError, ValueError, MemoryError):
        return None
    return table if _SUITE_KEYS & table.keys() else None


def _directory(path: Path, file: Any, key: str | None) -> list[GroundRecord]:
    files = sorted(p for p in path.iterdir() if p.suffix.lower() == ".at2" and p.is_file())
    if not files:
        raise InputError(f"{path}: the directory holds no AT2 files", file, key)
    out = []
    for p in files:
        try:
            out.append(read_at2(p))
        except InputError as exc:  # located in the suite file where there is one
            if file is None and key is None:
                raise
            raise InputError(f"record {exc.file}: {exc.reason}", file, key) from None
    return out


def _string(table: dict, name: str, file: Any, key: str) -> str:
    v = table[name]
    if not isinstance(v, str) or not v.strip():
        raise InputError("expected a non-empty string", file, key)
    return v


def suite_from_dict(data: dict, path: str | Path | None = None) -> RecordSuite:
    """A suite from a parsed suite file (see the module docstring).

    Parameters
    ----------
    data : dict
        The suite file's tables.
    path : str or Path, optional
        The file (relative record paths start at its directory; default: the current
        directory; its stem is the default name).

    Returns
    -------
    RecordSuite

    Raises
    ------
    InputError
        An unknown key, a bad record, set, selection or scale (naming the file and key).
    """
    p = None if path is None else Path(path)
    file = None if p is None else str(p)
    base = Path(".") if p is None else p.parent
    check_keys(data, _TOP, file, None)
    name = _string(data, "name", file, "name") if "name" in data else (
        p.stem if p is not None else "suite")
    description = _string(data, "description", file, "description") \
        if "description" in data else None
    records: list[GroundRecord] = []
    if "fema_p695" in data:
        set_name = data["fema_p695"]
        if set_name not in FEMA_SETS:
            raise InputError(f"unknown FEMA P695 set {set_name!r} (known: "
                             f"{', '.join(FEMA_SETS)})", file, "fema_p695")
        try:
            records += fema_p695_records(set_name)
        except InputError as exc:
            raise InputError(exc.reason, file, "fema_p695") from None
    if "directory" in data:
        d = Path(_string(data, "directory", file, "directory")).expanduser()
        d = d if d.is_absolute() else base / d
        if not d.is_dir():
            raise InputError(f"{d}: not a directory", file, "directory")
        records += _directory(d, file, "directory")
    tables = data.get("record", [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise InputError("expected an array of tables ([[record]])", file, "record")
    declared: dict[str, list[int]] = {}
    for i, t in enumerate(tables):
        records.append(_record(t, file, f"record[{i + 1}]", base))
        if "pair" in t:
            declared.setdefault(records[-1].meta["pair"], []).append(i + 1)
    for pair, where in declared.items():
        if len(where) != 2:
            raise InputError(f"pair {pair!r} names {len(where)} record(s) "
                             f"({', '.join(f'record[{k}]' for k in where)}); a pair is two "
                             "components", file, f"record[{where[0]}].pair")
    if "select" in data:
        records = _select(records, data["select"], file)
    if not records:
        raise InputError("the suite has no records (give fema_p695, directory or [[record]] "
                         "tables)", file, None)
    counts: dict[str, int] = {}
    for r in records:
        if r.meta.get("pair") is not None:
            counts[str(r.meta["pair"])] = counts.get(str(r.meta["pair"]), 0) + 1
    for pair, k in counts.items():
        if k > 2:
            raise InputError(f"{k} records of the suite belong to pair {pair!r}; a pair is "
                             "two components", file, "record")
    seen: dict[str, int] = {}
    for i, r in enumerate(records):
        if r.name in seen:
            raise InputError(f"two records are named {r.name!r} (records {seen[r.name] + 1} "
                             f"and {i + 1}); give one of them another name", file, "record")
        seen[r.name] = i
    if "max_duration" in data:
        cut = to_si(data["max_duration"], "time", _SI, key="max_duration", file=file)
        if not cut > 0:
            raise InputError(f"must be positive, got {data['max_duration']!r}", file,
                             "max_duration")
        short = [r for r in records if cut < r.dt]
        if short:
            raise InputError(f"{cut:g} s is shorter than one step of record {short[0].name!r} "
                             f"({short[0].dt:g} s): a record needs at least 2 samples", file,
                             "max_duration")
        records = [r.truncated(cut) if r.duration > cut else r for r in records]
    scale_to = (scale_target_from_table(data["scale_to"], file, "scale_to")
                if "scale_to" in data else None)
    scales = scale_list(data["scales"], file) if "scales" in data else (1.0,)
    if scale_to is not None and not scale_to.needs_first_mode:
        scale_factors(records, scale_to)  # a record that cannot be scaled fails here
    return RecordSuite(name, records, scale_to, scales, source=file or "", description=description)


def _record(t: dict, file: Any, key: str, base: Path) -> GroundRecord:
    check_keys(t, _RECORD, file, key)
    if "file" not in t and "name" not in t:
        raise InputError("expected file = \"…\" (an AT2 or text record) or name = "
                         f"\"{next(iter(EMBEDDED_RECORDS))}\" (an embedded record)", file, key)
    record_dt = None
    if "record_dt" in t:
        record_dt = to_si(t["record_dt"], "time", _SI, key=f"{key}.record_dt", file=file)
        if not record_dt > 0:
            raise InputError(f"must be positive, got {t['record_dt']!r}", file,
                             f"{key}.record_dt")
    unit = t.get("unit")
    if unit is not None and not isinstance(unit, str):
        raise InputError(f"expected a unit string such as \"g\", got {unit!r}", file,
                         f"{key}.unit")
    spec = t["file"] if "file" in t else t["name"]
    if not isinstance(spec, str):
        raise InputError("expected a string", file, f"{key}.{'file' if 'file' in t else 'name'}")
    try:
        rec = load_record(spec, unit=unit, record_dt=record_dt, base_dir=base, file=file,
                          key=key)
    except InputError as exc:  # load_record names the member "record": here "file"/"name"
        where = exc.key or key
        if where == f"{key}.record":
            where = f"{key}.{'file' if 'file' in t else 'name'}"
        raise InputError(exc.reason, file, where) from None
    if "file" in t and "name" in t:
        rec = replace(rec, name=_string(t, "name", file, f"{key}.name"))
    meta = dict(rec.meta)
    if "scale" in t:
        s = _positive(t["scale"], file, f"{key}.scale")
        rec = rec.times(s)
        meta["record_scale"] = s
    if "normalization" in t:
        meta["normalization_factor"] = _positive(t["normalization"], file,
                                                 f"{key}.normalization")
    if "pair" in t:
        meta["pair"] = _string(t, "pair", file, f"{key}.pair")
    return replace(rec, meta=meta)


def _positive(v: Any, file: Any, key: str) -> float:
    if not is_number(v):
        raise InputError(f"expected a number, got {v!r}", file, key)
    x = finite_number(v, file=file, key=key)
    if not x > 0 or not math.isfinite(x):
        raise InputError(f"must be positive, got {v!r}", file, key)
    return x


def _select(records: list[GroundRecord], patterns: Any, file: Any) -> list[GroundRecord]:
    if isinstance(patterns, str):
        patterns = [patterns]
    if not isinstance(patterns, list) or not all(isinstance(s, str) for s in patterns):
        raise InputError("expected a list of record names or shell patterns", file, "select")
    out: list[GroundRecord] = []
    for i, pat in enumerate(patterns):
        hits = [r for r in records if fnmatch.fnmatchcase(r.name, pat) and r not in out]
        if not hits and not any(fnmatch.fnmatchcase(r.name, pat) for r in records):
            raise InputError(f"no record of the suite matches {pat!r}", file, f"select[{i + 1}]")
        out += hits
    return out
