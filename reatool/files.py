"""Output directories: checked before a computation, written so that a failure damages
nothing, and held by one writer at a time.

- :func:`check_output_dir`: before the work starts, an ``--out`` that names a file, or a
  directory that cannot be created or written (read-only, no permission), is refused
  with one line (:class:`~reatool.errors.InputError`);
- :func:`staged`: the files of a command are written into a hidden staging directory
  inside the output directory and moved into place (``os.replace``, atomic) only when
  all of them are written — a full disk or any other failure leaves what was there
  untouched and raises one :class:`~reatool.errors.ComputationError`;
  :func:`atomic_write` (bytes through a callback) and :func:`atomic_write_text` do the
  same for one file: every file reatool writes outside a staging directory goes through
  them, so that a full disk never leaves a part of a file (a 0-byte NPZ, a truncated C
  source) where the whole was expected;
- written files get the permissions an ordinary ``open`` gives them (``0666`` less the
  umask), not the ``0600`` of a temporary file;
- :func:`regular_file` and :func:`read_input_text`: every reader of an input file (a
  model, a study, a record, a suite) refuses, before opening it, what is not a regular
  file — a FIFO would block the reader forever, ``/dev/zero`` would be read without
  end — and reads UTF-8 text with or without a byte-order mark;
- :class:`DirectoryLock`: a lock file ``.reatool.lock`` holding the owner's pid, host
  and start time; a second writer is refused with one line naming the owner.  Where
  ``fcntl`` exists the lock is an ``flock`` on that file, which the kernel releases when
  its owner dies (a stale lock file is then taken over); elsewhere a lock file whose pid
  no longer runs is stale.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import socket
import stat
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

from reatool.errors import ComputationError, InputError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

__all__ = ["check_output_dir", "staged", "atomic_write", "atomic_write_text", "write_error",
           "DirectoryLock", "LOCK_NAME", "regular_file", "read_input_text", "file_mode"]

LOCK_NAME = ".reatool.lock"
_STAGING = ".reatool-staging-"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


class _WriteFailed(ComputationError):
    """A failed write of :func:`atomic_write`, with the OSError that caused it (so that
    :func:`staged` reports the failure as its own)."""

    def __init__(self, message: str, cause: OSError):
        super().__init__(message)
        self.cause = cause


def write_error(exc: OSError, path: str | Path, note: str = "") -> ComputationError:
    """The one-line error of a failed write (a full disk, a vanished directory).

    Parameters
    ----------
    exc : OSError
        The failure.
    path : str or Path
        The file or directory being written.
    note : str
        Added in parentheses (``"the file was left as it was"``).

    Returns
    -------
    ComputationError
        Not raised: the caller raises it.
    """
    return _WriteFailed(f"cannot write {path}: {_reason(exc)}" + (f" ({note})" if note
                                                                   else ""), exc)


def check_output_dir(path: str | Path, *, key: str | None = "--out") -> Path:
    """Check, before any work, that ``path`` can be (or is) a writable directory.

    Nothing is created: an existing directory is probed by creating and removing a
    temporary file in it; a missing one by the same probe in its nearest existing
    ancestor.

    Parameters
    ----------
    path : str or Path
        The output directory (``~`` expanded).
    key : str or None
        The option named in errors.

    Returns
    -------
    Path
        ``path``, expanded.

    Raises
    ------
    InputError
        ``path`` is a file (or another non-directory), or it cannot be created or
        written (read-only file system, no permission), keyed ``key``.
    """
    out = Path(path).expanduser()
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory; give a directory (it is created "
                         "if missing)", str(out), key)
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise InputError(f"cannot be created: {probe} is not a directory", str(out), key)
    try:
        fd, name = tempfile.mkstemp(prefix=".reatool-probe-", dir=probe)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        where = "" if probe == out else f" (in {probe})"
        raise InputError(f"cannot be written{where}: {_reason(exc)}", str(out), key) from None
    return out


@contextlib.contextmanager
def staged(out: str | Path) -> Iterator[Path]:
    """Write a command's files into a staging directory, then move them into ``out``.

    Yields the staging directory (inside ``out``, so that the moves are renames on one
    file system).  On success every file written there (not subdirectories) replaces
    its namesake in ``out``; on any failure the staging directory is removed and ``out``
    keeps what it held (or, if it was created here, is removed again when empty).

    Parameters
    ----------
    out : str or Path
        The output directory (created if missing).

    Yields
    ------
    Path
        The staging directory.

    Raises
    ------
    ComputationError
        ``out`` cannot be created, or a file cannot be written (e.g. the disk is full).
    """
    out = Path(out)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=_STAGING, dir=out))
    except OSError as exc:
        raise write_error(exc, out) from None
    done = False
    try:
        try:
            yield stage
        except OSError as exc:
            raise write_error(exc, out, f"nothing in {out} was changed") from None
        except _WriteFailed as exc:  # a file written atomically inside the stage
            raise write_error(exc.cause, out, f"nothing in {out} was changed") from None
        try:
            for f in sorted(stage.iterdir()):
                if f.is_file():
                    os.replace(f, out / f.name)
        except OSError as exc:
            raise write_error(exc, out) from None
        done = True
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if created and not done:  # a directory made for nothing is not left behind
            with contextlib.suppress(OSError):
                out.rmdir()


def file_mode() -> int:
    """The permissions ``open`` gives a new file: ``0o666`` less the process's umask."""
    mask = None
    try:  # Linux: read it without changing it (os.umask would, for every thread)
        with open("/proc/self/status", encoding="ascii") as fh:
            mask = next((int(line.split()[1], 8) for line in fh
                         if line.startswith("Umask:")), None)
    except (OSError, ValueError, IndexError):
        pass
    if mask is None:
        mask = os.umask(0o022)  # set and restore: the portable way to read it
        os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object], *,
                 by_path: Callable[[Path], object] | None = None) -> Path:
    """Write a file through a temporary file in its directory and a rename.

    ``write(fh)`` writes the content into the binary file object ``fh``; only when it
    returns and the file is flushed and closed does the file replace ``path`` (atomic,
    ``os.replace``), with the permissions of :func:`file_mode`.  The file at ``path`` is
    therefore either the old one or the whole new one — never a part (a full disk).

    Parameters
    ----------
    path : str or Path
        The file to write; its directory must exist.
    write : callable
        Called once with the open temporary file (None with ``by_path``).
    by_path : callable, optional
        For writers that take a file name only (netCDF): called once with the
        temporary file's path instead of ``write``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ComputationError
        The file cannot be written (``path`` is left as it was).
    """
    path = Path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            if by_path is None:
                write(fh)
                fh.flush()
        if by_path is not None:
            by_path(Path(tmp))
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise write_error(exc, path, "the file was left as it was") from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename: the
    file is either the old one or the new one, never a part (see :func:`atomic_write`).

    Parameters
    ----------
    path : str or Path
        The file.
    text : str
        Its new content.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ComputationError
        The file cannot be written (``path`` is left as it was).
    """
    data = text.encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(data))


def regular_file(path: str | Path, file: str | Path | None = None, key: str | None = None,
                 what: str = "file") -> Path:
    """Check, without opening it, that ``path`` is an existing, readable regular file.

    Parameters
    ----------
    path : str or Path
        The input file.
    file, key : optional
        Where the path was given (a study file and its key); the error is then located
        there and names the path in its reason, else it is located at the path itself.
    what : str
        What the file should be, for the messages (``"record file"``).

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Not found, a directory, not a regular file (a FIFO, a device such as
        ``/dev/zero``, a socket) or not readable — each said as such.
    """
    p = Path(path)

    def fail(reason: str) -> InputError:
        if file is not None or key is not None:
            return InputError(f"{p}: {reason}", file, key)
        return InputError(reason, p)

    try:
        st = p.stat()
    except FileNotFoundError:
        raise fail("file not found") from None
    except PermissionError:
        raise fail("cannot be read (permission denied)") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL character in the path
        raise fail(f"cannot read the file ({exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise fail(f"is a directory, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a named pipe" if stat.S_ISFIFO(st.st_mode) else
                "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a plain file")
        raise fail(f"is not a regular file ({kind}); give a {what}")
    if not os.access(p, os.R_OK):
        raise fail("cannot be read (permission denied)")
    return p


def read_input_text(path: str | Path, file: str | Path | None = None,
                    key: str | None = None, what: str = "file") -> str:
    """The UTF-8 text of an input file, checked by :func:`regular_file` first; a
    byte-order mark at its start is dropped (editors on Windows write one).

    Parameters
    ----------
    path : str or Path
        The input file.
    file, key : optional
        Where the path was given (a study file and its key), for the messages.
    what : str
        What the file should be, for the messages (``"TOML file"``).

    Returns
    -------
    str
        The file's text, without a byte-order mark.

    Raises
    ------
    InputError
        See :func:`regular_file`; also a file that is not UTF-8 text or cannot be read.
    """
    p = regular_file(path, file, key, what)

    def fail(reason: str) -> InputError:
        if file is not None or key is not None:
            return InputError(f"{p}: {reason}", file, key)
        return InputError(reason, p)

    try:
        return p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:  # removed since the check
        raise fail("file not found") from None
    except PermissionError:
        raise fail("cannot be read (permission denied)") from None
    except UnicodeDecodeError as exc:
        raise fail(f"cannot read the file: not UTF-8 text ({exc.reason} at byte "
                   f"{exc.start})") from None
    except (OSError, ValueError) as exc:
        raise fail(f"cannot read the file ({exc})") from None


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # pragma: no cover
        return False
    return True


class DirectoryLock:
    """One writer per output directory: ``DIR/.reatool.lock`` (see the module docstring).

    Parameters
    ----------
    directory : str or Path
        The output directory (created if missing).
    what : str
        The writer, in the file and in the message to a second one (``"reatool sweep"``).

    Examples
    --------
    >>> with DirectoryLock("out/study", "reatool sweep"):      # doctest: +SKIP
    ...     ...                                                 # write into out/study
    """

    def __init__(self, directory: str | Path, what: str = "reatool"):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.what = what
        self._fd: int | None = None
        self.took_over: str | None = None
        """The stale owner's line, where a lock left by a dead writer was taken over."""

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def _owner(self) -> str:
        try:
            return self.path.read_text(encoding="utf-8", errors="replace").strip()
        except OSError:
            return ""

    def _refuse(self, owner: str) -> InputError:
        who = owner or "another process"
        return InputError(f"is being written by {who}; wait until it finishes or give "
                          "another --out", str(self.directory))

    def acquire(self) -> None:
        """Take the lock.

        Raises
        ------
        InputError
            Another live writer holds it.
        ComputationError
            The lock file cannot be written.
        """
        if self._fd is not None:
            return
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            for _ in range(50):
                fd = self._try_once()
                if fd is not None:
                    break
            else:  # pragma: no cover - the file kept being replaced under us
                raise self._refuse(self._owner())
        except OSError as exc:
            raise write_error(exc, self.path) from None
        self._fd = fd
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        line = f"{self.what} (pid {os.getpid()} on {socket.gethostname()}, since {stamp})"
        try:
            os.ftruncate(fd, 0)
            os.write(fd, (line + "\n").encode())
        except OSError as exc:  # e.g. a full disk: leave no lock file behind
            self.release()
            raise write_error(exc, self.path) from None

    def _try_once(self) -> int | None:
        """One attempt: the locked descriptor, None to try again; raises when held."""
        if fcntl is None:  # pragma: no cover - exercised on non-POSIX systems only
            return self._try_pid_file()
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise self._refuse(self._owner()) from None
            raise
        try:  # the file we locked must still be the one at the path (not unlinked)
            same = os.path.samestat(os.fstat(fd), os.stat(self.path))
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            return None
        old = os.read(fd, 4096).decode(errors="replace").strip()
        self.took_over = old or None
        return fd

    def _try_pid_file(self) -> int | None:  # pragma: no cover - non-POSIX
        try:
            return os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            owner = self._owner()
            pid = next((int(w.rstrip(",)")) for w in owner.split()
                        if w.rstrip(",)").isdigit()), -1)
            if _pid_alive(pid):
                raise self._refuse(owner) from None
            self.took_over = owner or None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            return None

    def release(self) -> None:
        """Give the lock up and remove the lock file."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            os.close(self._fd)
        self._fd = None
