"""Package names that load their submodule when first used (PEP 562).

A subpackage whose names live in heavy submodules declares ``{name: submodule}`` and
gets its module-level ``__getattr__`` and ``__dir__`` from :func:`lazy_names`, so that
importing the package costs nothing until a name is used.

Examples
--------
>>> import reatool.export as ex
>>> "to_control" in dir(ex)
True
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_names"]


def lazy_names(package: str, names: Mapping[str, str], namespace: dict[str, Any]
               ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` of a package whose ``names`` (name → submodule) load on
    first use; a loaded name is kept in the package's ``namespace`` (its globals()).

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : mapping
        Public name → submodule (relative to the package) that defines it.
    namespace : dict
        The package's ``globals()``.

    Returns
    -------
    __getattr__ : callable
        Loads a name of ``names`` from its submodule (AttributeError for other names).
    __dir__ : callable
        The package's names, loaded or not, sorted.
    """

    def __getattr__(name: str) -> Any:
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__
