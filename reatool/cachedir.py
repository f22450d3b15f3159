"""Where reatool keeps what it computes once per machine (compiled code, unit factors)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["cache_directory"]


def cache_directory(kind: str) -> Path:
    """The directory of a kind of cached data (``"jit"``, ``"units"``), created.

    ``$REATOOL_CACHE/<kind>``, else ``$XDG_CACHE_HOME/reatool/<kind>``
    (``~/.cache/reatool/<kind>``); where that cannot be written, one under the temporary
    directory.

    Parameters
    ----------
    kind : str
        The kind of cached data, a subdirectory name (``"jit"``, ``"units"``).

    Returns
    -------
    Path
        The directory, existing and writable.
    """
    base = os.environ.get("REATOOL_CACHE")
    if not base:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                ".cache")
        base = os.path.join(xdg, "reatool")
    path = Path(base) / kind
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    path = Path(tempfile.gettempdir()) / f"reatool-{os.getuid()}" / kind
    path.mkdir(parents=True, exist_ok=True)
    return path
