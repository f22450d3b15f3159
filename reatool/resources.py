"""The machine's memory, and refusing what would not fit in it.

A computation whose size follows from its input (a run's time histories, a batch of sweep
points, the condensed matrices of an MPC problem) estimates the memory it needs before it
allocates anything and calls :func:`require_memory`, which refuses — one line with the
figure — what exceeds the memory available now (``psutil`` where it is installed,
``MemAvailable`` of ``/proc/meminfo`` otherwise).  The estimates are upper bounds of the
arrays' sizes with the copies the computation makes; they are not exact.
"""

from __future__ import annotations

import math

from reatool.errors import InputError

__all__ = ["available_memory", "format_bytes", "require_memory", "MATRIX_BYTES"]

MATRIX_BYTES = 8
"""Bytes of one float64 entry."""


def available_memory() -> int | None:
    """Memory available to a new allocation now [bytes], or None where unknown.

    ``psutil.virtual_memory().available`` where psutil is installed, else
    ``MemAvailable`` from ``/proc/meminfo`` (Linux).

    Returns
    -------
    int or None
        The available memory [bytes]; None where neither source is available.
    """
    try:
        import psutil  # optional
    except ImportError:
        psutil = None
    if psutil is not None:
        try:
            return int(psutil.virtual_memory().available)
        except (OSError, AttributeError, RuntimeError):  # pragma: no cover - odd platforms
            pass
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def format_bytes(n: float) -> str:
    """``n`` bytes for a reader: ``"1.46 TiB"``, ``"640 KiB"``, ``"3.2e+12 PiB"``.

    Parameters
    ----------
    n : float
        A number of bytes (infinity reads "an unbounded amount").

    Returns
    -------
    str
        The number with a binary prefix, three significant digits (whole bytes below 1 KiB).
    """
    if not math.isfinite(n):
        return "an unbounded amount"
    units = ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB")
    v, i = float(n), 0
    while v >= 1024 and i < len(units) - 1:
        v, i = v / 1024, i + 1
    return f"{v:.0f} bytes" if i == 0 else f"{v:.3g} {units[i]}"


def require_memory(nbytes: float, what: str, *, key: str | None = None, hint: str = "",
                   available: int | None = None) -> None:
    """Refuse a computation that needs more memory than is available.

    Parameters
    ----------
    nbytes : float
        The estimate [bytes].
    what : str
        What needs it (``"the run"``), the subject of the message.
    key : str, optional
        The input key that sets the size (``"duration"``, ``"horizon"``).
    hint : str
        What to change, appended to the message.
    available : int, optional
        The memory available (default :func:`available_memory`); where unknown only
        sizes beyond any machine's (2**60 bytes) are refused.

    Raises
    ------
    InputError
        ``nbytes`` exceeds what is available.
    """
    avail = available_memory() if available is None else available
    limit = float(2 ** 60) if avail is None else float(avail)
    if not nbytes > limit:
        return
    have = ("" if avail is None else
            f", more than the {format_bytes(avail)} of memory available")
    raise InputError(f"{what} needs about {format_bytes(nbytes)}{have}"
                     + (f"; {hint}" if hint else ""), key=key)
