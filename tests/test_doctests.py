"""The Examples sections of reatool's docstrings run as doctests.

Every module of the package (the command line's ``__main__`` modules excepted) is
searched for ``>>>`` examples; they run from the repository root, so that they can name
the shipped models and studies by their paths (``models/sdof_tmd.toml``).  Examples that
are too slow for the suite, or need a scheduler, are marked ``# doctest: +SKIP``.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import reatool

ROOT = Path(__file__).resolve().parent.parent
_SKIP = {"reatool.__main__", "reatool.cli.__main__"}


def _modules() -> list[str]:
    names = ["reatool"]
    for info in pkgutil.walk_packages(reatool.__path__, "reatool."):
        if info.name not in _SKIP:
            names.append(info.name)
    return names


def _with_examples() -> list[str]:
    finder = doctest.DocTestFinder(exclude_empty=True)
    out = []
    for name in _modules():
        try:
            module = importlib.import_module(name)
        except ImportError:  # an optional dependency that is not installed
            continue
        if any(t.examples for t in finder.find(module, name)):
            out.append(name)
    return out


MODULES = _with_examples()


def test_examples_are_found():
    assert {"reatool.model.keys", "reatool.simulation.run"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    with np.printoptions(legacy="1.25"):
        for test in finder.find(module, name):
            if test.examples:
                runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} failing example(s) in {name}"
