"""The one C compiler probe ($CC) and the package's C sources."""

from __future__ import annotations

import shutil
import stat
import tomllib
from pathlib import Path

import pytest

from reatool import numerics
from reatool.control.basic import Passive
from reatool.dynamics import build_plant
from reatool.electrical import compiled as electrical_compiled
from reatool.export import compile_shared, write_c
from reatool.model import load_model
from reatool.simulation import RunOptions, design

ROOT = Path(__file__).resolve().parents[1]
GCC = shutil.which("gcc") or shutil.which("cc")
needs_cc = pytest.mark.skipif(GCC is None, reason="needs a C compiler")


def _wrapper(tmp_path: Path) -> tuple[Path, Path]:
    """A compiler that logs its calls and hands them to the real one."""
    log = tmp_path / "cc.log"
    cc = tmp_path / "mycc"
    cc.write_text(f'#!/bin/sh\necho "$@" >> {log}\nexec {GCC} "$@"\n')
    cc.chmod(cc.stat().st_mode | stat.S_IEXEC)
    return cc, log


@needs_cc
def test_every_compile_uses_cc(tmp_path, monkeypatch):
    cc, log = _wrapper(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("REATOOL_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("REATOOL_NO_JIT", raising=False)
    assert numerics.c_compiler() == str(cc)
    assert electrical_compiled._jit_available()
    # the run-time kernels
    lib = numerics.load_compiled("void f(void) {}\n", ("-O2",), "f", "f", [])
    assert lib is not None and log.read_text().count("-shared") == 1
    # CasADi's JIT options name the same compiler
    assert numerics.jit_options()["jit_options"]["compiler"] == str(cc)
    # an exported controller's library (this one ignored $CC)
    plant = build_plant(load_model(ROOT / "models" / "sdof_tmd.toml"), hysteresis=False)
    opt = RunOptions(1.0, 0.01, 0.1)
    ctrl = design(plant, Passive(), opt, nonlinear=False)
    e = write_c(ctrl, plant, tmp_path, options=opt, nonlinear=False)
    compile_shared(e, tmp_path / "passive.so")
    assert log.read_text().count("-shared") == 2 and (tmp_path / "passive.so").exists()


def test_cc_not_found_means_no_compiler(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("PATH", str(tmp_path))  # no gcc or cc to fall back on
    assert numerics.c_compiler() is None
    assert not numerics.compiler_available()
    assert not electrical_compiled._jit_available()


def test_cache_key_includes_the_source_text():
    src = numerics.c_source("modal.c")
    assert numerics.compiled_path(src) != numerics.compiled_path(src.replace("8", "4", 1))
    assert numerics.compiled_path(src) == numerics.compiled_path(src)


def test_c_sources_are_package_data():
    folder = ROOT / "reatool" / "data" / "c"
    names = {"cloop.c", "modal.c", "batch.c", "mpc_qp.c", "mpc_step.c"}
    assert names <= {p.name for p in folder.iterdir()}
    for name in names:
        assert numerics.c_source(name) == (folder / name).read_text(encoding="utf-8")
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["reatool"]
    assert "data/**/*" in globs
    assert "recursive-include reatool/data/c" in (ROOT / "MANIFEST.in").read_text()


def test_no_c_source_left_in_python_strings():
    for path in (ROOT / "reatool").rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "#include <math.h>\n#include <std" not in text, path
