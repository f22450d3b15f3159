"""Errors that reach the user as one line.

`InputError` is bad input (a model, study or record file, a command-line option):
the CLI prints ``file: key: reason`` and exits with status 2.  `ComputationError`
is a failure of the computation itself (a divergence, a solver that gives up): exit 1.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = ["InputError", "ComputationError", "unknown_name", "nearest", "unknown_key"]


class InputError(ValueError):
    """Bad input, located by file and key path.

    Parameters
    ----------
    reason : str
        What is wrong, in one sentence.
    file : str or Path, optional
        The file the input came from.
    key : str, optional
        The dotted key path inside that file (``story[2].mass``).

    Examples
    --------
    >>> from reatool.errors import InputError
    >>> err = InputError("must be positive", "model.toml", "story[1].mass")
    >>> str(err)
    'model.toml: story[1].mass: must be positive'
    >>> err.key, err.reason
    ('story[1].mass', 'must be positive')
    """

    def __init__(self, reason: str, file: str | Path | None = None, key: str | None = None):
        self.reason = reason
        self.file = None if file is None else str(file)
        self.key = key
        super().__init__(self.__str__())

    def located(self, file: str | Path | None = None, key: str | None = None) -> InputError:
        """Return a copy with the file and/or key filled in where still missing.

        Parameters
        ----------
        file : str or Path, optional
            The file, used where the error names none.
        key : str, optional
            The key, used where the error names none.

        Returns
        -------
        InputError
            The same reason; the error's own file and key where it had them.
        """
        return InputError(self.reason, self.file or file, self.key or key)

    def __str__(self) -> str:
        parts = [p for p in (self.file, self.key) if p]
        return _one_line(": ".join([*parts, self.reason]))


def _one_line(text: str) -> str:
    """Control characters (a newline in a quoted TOML key, a NUL in a path) escaped."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


class ComputationError(RuntimeError):
    """A computation that failed (divergence, solver failure); CLI exit status 1.

    Examples
    --------
    >>> from reatool.errors import ComputationError
    >>> try:
    ...     raise ComputationError("the run diverged at t = 3 s")
    ... except ComputationError as exc:
    ...     print(exc)
    the run diverged at t = 3 s
    """


def unknown_name(name: object, known: Sequence[str], what: str, *,
                 where: str | None = None, key: str | None = None,
                 file: str | Path | None = None) -> InputError:
    """The error for a name that is not one of ``known``, with the nearest ones.

    Parameters
    ----------
    name : object
        The name given.
    known : sequence of str
        The valid names.
    what : str
        What a name names (``"output"``, ``"key"``).
    where : str, optional
        Where the valid names are listed in full (``"Result.output_names"``), said when
        there are too many to print.
    key, file : str, optional
        Location of the input, as in :class:`InputError`.

    Returns
    -------
    InputError
        To raise.

    Examples
    --------
    >>> print(unknown_name("tmd.strok", ["floor1.disp", "tmd.stroke"], "output"))
    unknown output 'tmd.strok' (did you mean tmd.stroke?); valid: floor1.disp, tmd.stroke
    """
    known = list(known)
    near = difflib.get_close_matches(str(name), known, n=3, cutoff=0.8)
    hint = f" (did you mean {' or '.join(near)}?)" if near else ""
    if len(known) <= 24:
        listed = f"; valid: {', '.join(known)}" if known else "; there are none"
    else:
        listed = (f"; {len(known)} valid, e.g. {', '.join(known[:6])}"
                  + (f" (all in {where})" if where else ""))
    return InputError(f"unknown {what} {name!r}{hint}{listed}", file, key)


def nearest(name: str, accepted: Iterable[str]) -> str | None:
    """The accepted key nearest to ``name`` (a likely typo's intent), or None.

    Parameters
    ----------
    name : str
        A key as written.
    accepted : iterable of str
        The keys the table accepts.

    Returns
    -------
    str or None
        The closest accepted key (``difflib`` ratio at least 0.75), None if none is close.

    Examples
    --------
    >>> from reatool.errors import nearest
    >>> nearest("stifness", ["mass", "stiffness", "damping"])
    'stiffness'
    """
    if not isinstance(name, str):
        return None
    choices = sorted({a for a in accepted if isinstance(a, str) and a != name})
    found = difflib.get_close_matches(name, choices, n=1, cutoff=0.75)
    return found[0] if found else None


def unknown_key(name: str, accepted: Iterable[str], listing: str | None = None) -> str:
    """The reason of an unknown key: ``"unknown key"``, with the nearest accepted one.

    Parameters
    ----------
    name : str
        The key as written.
    accepted : iterable of str
        The keys the table accepts.
    listing : str, optional
        Said in parentheses when no accepted key is near (``"accepted: a, b"``).

    Returns
    -------
    str
        ``"unknown key (did you mean stiffness?)"``, else ``"unknown key (listing)"`` or
        ``"unknown key"``.

    Examples
    --------
    >>> from reatool.errors import unknown_key
    >>> unknown_key("stifness", ["mass", "stiffness"])
    'unknown key (did you mean stiffness?)'
    >>> unknown_key("colour", ["mass", "stiffness"], "accepted: mass, stiffness")
    'unknown key (accepted: mass, stiffness)'
    """
    near = nearest(name, accepted)
    if near is not None:
        return f"unknown key (did you mean {near}?)"
    return "unknown key" if listing is None else f"unknown key ({listing})"
