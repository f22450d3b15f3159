"""Reading TOML tables with located errors: one helper serves models and studies."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from reatool.errors import InputError
from reatool.units import UnitSystem, to_si

__all__ = ["Table", "read_toml"]

_MISSING = object()


def read_toml(path: str | Path) -> dict:
    """Read a TOML file, turning I/O and syntax errors into one-line InputErrors."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the file ({exc})", p) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"TOML syntax error: {exc}", p) from None


class Table:
    """A TOML table being validated: typed getters, unit conversion, unknown-key check.

    Parameters
    ----------
    data : dict
        The table.
    file : str or Path
        The file it came from (for messages).
    path : str
        Its key path in the file (``story[2]``); empty at top level.
    units : UnitSystem
        Unit system for bare numbers.
    """

    def __init__(self, data: Any, file: str | Path | None, path: str, units: UnitSystem):
        self.file = None if file is None else str(file)
        self.path = path
        self.units = units
        if not isinstance(data, dict):
            raise InputError(f"expected a table, got {type(data).__name__}", self.file,
                             path or None)
        self.data = data
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        """Full key path of a member."""
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str | None, reason: str) -> InputError:
        """An InputError located at a member (or at the table itself)."""
        return InputError(reason, self.file, self.key(name) if name else (self.path or None))

    def has(self, name: str) -> bool:
        """Whether the member is present."""
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The member as read, or ``default``; missing and required → InputError."""
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "missing required key")
        return default

    def quantity(self, name: str, kind: str, default: Any = _MISSING, *, positive: bool = False,
                 nonnegative: bool = False) -> float | None:
        """A physical quantity in SI (bare numbers in the file's units)."""
        value = self.raw(name, default)
        if value is None:
            return None
        si = to_si(value, kind, self.units, key=self.key(name), file=self.file)
        if si != si or si in (float("inf"), float("-inf")):
            raise self.error(name, f"must be finite, got {value!r}")
        if positive and not si > 0:
            raise self.error(name, f"must be positive, got {value!r}")
        if nonnegative and si < 0:
            raise self.error(name, f"must not be negative, got {value!r}")
        return si

    def number(self, name: str, default: Any = _MISSING, *, positive: bool = False,
               nonnegative: bool = False) -> float:
        """A dimensionless number."""
        return self.quantity(name, "dimensionless", default, positive=positive,
                             nonnegative=nonnegative)

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None
               ) -> str:
        """A string member, optionally one of ``choices``."""
        value = self.raw(name, default)
        if value is None and default is None:
            return None
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {type(value).__name__}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """A boolean member."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

    def sub(self, name: str, default: Any = _MISSING) -> Table | None:
        """A sub-table (or None where absent and ``default`` is None)."""
        value = self.raw(name, default)
        if value is None:
            return None
        return Table(value, self.file, self.key(name), self.units)

    def subs(self, name: str, *, required: bool = False) -> list[Table]:
        """An array of tables (``[[story]]``)."""
        value = self.raw(name, _MISSING if required else [])
        if not isinstance(value, list):
            raise self.error(name, "expected an array of tables ([[" + name + "]])")
        if required and not value:
            raise self.error(name, "must have at least one entry")
        return [Table(v, self.file, f"{self.key(name)}[{i + 1}]", self.units)
                for i, v in enumerate(value)]

    def finish(self) -> None:
        """Raise on the first key that was never read (an unknown key)."""
        for name in self.data:
            if name not in self._used:
                raise self.error(name, "unknown key")
