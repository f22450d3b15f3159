"""Hostile cases found by an independent review of the command line.

- A C export whose second file cannot be written (a full disk, here a file-size limit)
  leaves both files as they were: never a new header beside an old source (whose sizes
  the header no longer describes) or a header without its source.
- ``export --out DIR/FILE`` where ``DIR`` is a file names that file, not a missing
  directory.
- ``Wind(None, …)`` and other values that are not numbers (a list, a boolean, an integer
  too large for a float) are one clear InputError naming the argument, not a bare
  TypeError or OverflowError from ``float`` — nor, for ``True``, a wind of 1 N.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS_DIR

from reatool.cli import main
from reatool.errors import InputError
from reatool.excitation import Wind

ROOT = Path(__file__).resolve().parent.parent
LIMIT = 4096  # bytes: the 8-story LQ.h (about 2.2 kB) fits, its LQ.c (about 6.5 kB) not


def _study(path: Path, model: str) -> Path:
    path.write_text("\n".join([
        f'model = "{MODELS_DIR / model}"', "hysteresis = false", "nonlinear = false",
        "duration = 2.0", "dt = 0.01", "sample_time = 0.01",
        "[[excitation]]", 'kind = "wind"', "amplitude = 1.0", 'frequency = "6 rad/s"',
        "[[controller]]", 'name = "LQ"', 'kind = "lqr"', "Q = 1.0", "R = 1e-3"]) + "\n")
    return path


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="no file-size limit")
def test_c_export_that_cannot_finish_leaves_both_files_as_they_were(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    small = _study(tmp_path / "sdof.toml", "sdof_tmd.toml")
    assert main(["export", str(small), "--format", "c", "--controller", "LQ",
                 "--out", str(out)]) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    assert set(before) == {"LQ.c", "LQ.h"}
    assert b"#define LQ_NX 4\n" in before["LQ.h"]  # the SDOF's 4 states
    big = _study(tmp_path / "fixed8.toml", "fixed8_tmd.toml")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "reatool", "export", str(big), "--format", "c",
                        "--controller", "LQ", "--out", str(out)], capture_output=True,
                       text=True, env=env, preexec_fn=_limited, timeout=300)
    assert r.returncode == 1, r.stderr
    lines = [s for s in r.stderr.splitlines() if s.strip()]
    assert len(lines) == 1 and "File too large" in lines[0] and "Traceback" not in r.stderr
    after = {f.name: f.read_bytes() for f in out.iterdir()}
    assert after == before  # the old pair, whole; no staging left behind
    # without the limit the same export writes the 8-story pair (18 states)
    assert main(["export", str(big), "--format", "c", "--controller", "LQ",
                 "--out", str(out)]) == 0
    assert b"#define LQ_NX 18\n" in (out / "LQ.h").read_bytes()
    assert (out / "LQ.c").stat().st_size > LIMIT


def test_export_out_below_a_file_names_the_file(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    code = main(["export", str(MODELS_DIR / "sdof_tmd.toml"), "--format", "npz",
                 "--out", str(blocker / "model.npz")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert f"{blocker} is not a directory" in err and "does not exist" not in err
    assert blocker.read_text() == "x"


NOT_NUMBERS = {"None": None, "list": [1.0], "bool": True, "huge int": 10 ** 400}
WIND_CASES = [(arg, bad) for arg in ("amplitude", "frequency", "start")
              for bad in NOT_NUMBERS if not (arg == "start" and bad == "None")]  # the default


@pytest.mark.parametrize(("arg", "bad"), WIND_CASES, ids=[f"{a}-{b}" for a, b in WIND_CASES])
def test_wind_numbers_that_are_not_numbers_are_refused(arg, bad):
    kw = {"amplitude": 1.0, "frequency": 1.0, arg: NOT_NUMBERS[bad]}
    with pytest.raises(InputError, match=arg):
        Wind(**kw)


def test_wind_numpy_numbers_and_quantities_are_accepted():
    w = Wind(np.int64(3), np.float32(0.5), start=np.float64(1.5))
    assert (w.amplitude, w.frequency, w.start) == (3.0, 0.5, 1.5)
    assert Wind("1 kip", "1 Hz").amplitude == pytest.approx(4448.2216152605)  # 1 kip in N
    assert Wind("1 kip", "1 Hz").frequency == pytest.approx(2 * np.pi)
