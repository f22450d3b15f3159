"""Reading TOML tables with located errors: one helper serves models and studies.

Parsed files are checked once (:func:`check_structure`): tables and arrays nest at most
:data:`MAX_DEPTH` levels, so that no walker over them (copies, flattening, comparisons)
can exhaust the stack, and no integer is too large for a float, so that no reader of a
number (a mass, a gain, a weight) can overflow converting it.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from reatool.errors import InputError, nearest, unknown_key
from reatool.files import read_input_text
from reatool.units import UnitSystem, finite_number, to_si

__all__ = ["Table", "read_toml", "check_structure", "MAX_DEPTH", "nearest", "unknown_key"]

_MISSING = object()

MAX_DEPTH = 32
"""Deepest nesting of tables and arrays accepted in a file (real files use fewer than 8)."""


def check_structure(data: Any, file: str | Path | None = None, limit: int = MAX_DEPTH) -> None:
    """Refuse nesting deeper than ``limit`` and integers too large for a float.

    An iterative walk (it cannot itself run out of stack).

    Parameters
    ----------
    data : dict or list
        A file's parsed content.
    file : str or Path, optional
        The file (named in errors).
    limit : int
        The deepest nesting accepted.

    Raises
    ------
    InputError
        Naming the key path of the first offending value.
    """
    fname = None if file is None else str(file)
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        value, depth, path = stack.pop()
        if depth >= limit:
            raise InputError(f"tables and arrays nest deeper than {limit} levels here",
                             fname, path or None)
        pairs = value.items() if isinstance(value, dict) else enumerate(value)
        for k, v in pairs:
            if isinstance(v, dict | list):
                sub = (f"{path}.{k}" if path else str(k)) if isinstance(value, dict) \
                    else f"{path}[{k + 1}]"
                stack.append((v, depth + 1, sub))
            elif isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > 1023:
                sub = (f"{path}.{k}" if path else str(k)) if isinstance(value, dict) \
                    else f"{path}[{k + 1}]"
                finite_number(v, file=fname, key=sub)  # raises: too large for a float


def read_toml(path: str | Path) -> dict:
    """Read a TOML file, turning I/O and syntax errors into one-line InputErrors.

    Also refused with one line: a directory, a FIFO or device (not a regular file), a
    file that is not UTF-8 (a UTF-8 byte-order mark is accepted), nesting deeper
    than :data:`MAX_DEPTH`, integers too long for Python to read (over 4300 digits).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
        The file's tables.

    Raises
    ------
    InputError
        Any of the above, naming the file.
    """
    p = Path(path)
    text = read_input_text(p, what="TOML file")  # a regular file; a byte-order mark dropped
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"TOML syntax error: {exc}", p) from None
    except RecursionError:
        raise InputError(f"tables or arrays nest too deeply to read (at most {MAX_DEPTH} "
                         "levels)", p) from None
    except (ValueError, MemoryError) as exc:  # e.g. an integer of more than 4300 digits
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot read the file ({reason})", p) from None
    check_structure(data, p)
    return data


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
        if not path:  # a whole file, perhaps given as a dict rather than read by read_toml
            check_structure(data, self.file)
        self.data = data
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        """Full key path of a member.

        Parameters
        ----------
        name : str
            The member's key in this table.

        Returns
        -------
        str
            ``path.name`` (``name`` alone at the top level).
        """
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str | None, reason: str) -> InputError:
        """An InputError located at a member (or at the table itself).

        Parameters
        ----------
        name : str or None
            The member's key (None: the table itself).
        reason : str
            What is wrong.

        Returns
        -------
        InputError
            Not raised: the caller raises it.
        """
        return InputError(reason, self.file, self.key(name) if name else (self.path or None))

    def has(self, name: str) -> bool:
        """Whether the member is present.

        Parameters
        ----------
        name : str
            The member's key in this table.

        Returns
        -------
        bool
        """
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The member as read, or ``default``; missing and required → InputError.

        Marks the member as read (:meth:`finish`).  A required member that is missing while
        a key close to its name is present is reported as that unknown key.

        Parameters
        ----------
        name : str
            The member's key in this table.
        default : object, optional
            The value where the member is absent (without one, the member is required).

        Returns
        -------
        object
            The value as TOML gave it.

        Raises
        ------
        InputError
            The member is missing and required.
        """
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            # a typo of a required key is reported as the unknown key it is
            typo = nearest(name, [k for k in self.data if k not in self._used])
            if typo is not None and nearest(typo, [name]) == name:
                raise self.error(typo, f"unknown key (did you mean {name}?)")
            raise self.error(name, "missing required key")
        return default

    def quantity(self, name: str, kind: str, default: Any = _MISSING, *, positive: bool = False,
                 nonnegative: bool = False) -> float | None:
        """A physical quantity in SI (bare numbers in the file's units).

        Parameters
        ----------
        name : str
            The member's key in this table.
        kind : str
            The quantity's kind (a key of `reatool.units.DIMENSIONS`: ``"length"``, ``"mass"``, …).
        default : object, optional
            The value where the member is absent (without one, the member is required).
        positive, nonnegative : bool
            Refuse values that are not above zero / below zero.

        Returns
        -------
        float or None
            The value in SI; None where the member (or its default) is None.

        Raises
        ------
        InputError
            Missing and required, unreadable, of the wrong dimension, not finite, or out of
            the sign asked for.
        """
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
        """A dimensionless number.

        Parameters
        ----------
        name : str
            The member's key in this table.
        default : object, optional
            The value where the member is absent (without one, the member is required).
        positive, nonnegative : bool
            Refuse values that are not above zero / below zero.

        Returns
        -------
        float

        Raises
        ------
        InputError
            The member is missing and required, or its value is of the wrong type.
        """
        return self.quantity(name, "dimensionless", default, positive=positive,
                             nonnegative=nonnegative)

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None
               ) -> str:
        """A string member, optionally one of ``choices``.

        Parameters
        ----------
        name : str
            The member's key in this table.
        default : object, optional
            The value where the member is absent (without one, the member is required).
        choices : tuple of str, optional
            The accepted values.

        Returns
        -------
        str or None
            None only where the member is absent and ``default`` is None.

        Raises
        ------
        InputError
            Missing and required, not a string, or not one of ``choices``.
        """
        value = self.raw(name, default)
        if value is None and default is None:
            return None
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {type(value).__name__}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """A boolean member.

        Parameters
        ----------
        name : str
            The member's key in this table.
        default : object, optional
            The value where the member is absent (without one, the member is required).

        Returns
        -------
        bool

        Raises
        ------
        InputError
            The member is missing and required, or its value is of the wrong type.
        """
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

    def sub(self, name: str, default: Any = _MISSING) -> Table | None:
        """A sub-table (or None where absent and ``default`` is None).

        Parameters
        ----------
        name : str
            The member's key in this table.
        default : object, optional
            The value where the member is absent (without one, the member is required).

        Returns
        -------
        Table or None
            With this table's file and units; its path is the member's key.

        Raises
        ------
        InputError
            The member is missing and required, or its value is of the wrong type.
        """
        value = self.raw(name, default)
        if value is None:
            return None
        return Table(value, self.file, self.key(name), self.units)

    def subs(self, name: str, *, required: bool = False) -> list[Table]:
        """An array of tables (``[[story]]``).

        Parameters
        ----------
        name : str
            The member's key in this table.
        required : bool
            Refuse an absent or empty array.

        Returns
        -------
        list of Table
            Their paths ``name[1]``, ``name[2]``, … (counted from 1).

        Raises
        ------
        InputError
            The member is missing and required, or its value is of the wrong type.
        """
        value = self.raw(name, _MISSING if required else [])
        if not isinstance(value, list):
            raise self.error(name, "expected an array of tables ([[" + name + "]])")
        if required and not value:
            raise self.error(name, "must have at least one entry")
        return [Table(v, self.file, f"{self.key(name)}[{i + 1}]", self.units)
                for i, v in enumerate(value)]

    def finish(self, accepted: Iterable[str] = ()) -> None:
        """Raise on the first key that was never read (an unknown key).

        Parameters
        ----------
        accepted : iterable of str, optional
            Keys the table accepts besides those read (the nearest of them and of the
            keys read is named in the message).
        """
        for name in self.data:
            if name not in self._used:
                raise self.error(name, unknown_key(name, set(self._used) | set(accepted)))
