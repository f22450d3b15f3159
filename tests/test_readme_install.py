"""The README's installation commands are the ones tested, and the wheel's work as written.

The shell blocks of the README's "Installation and quickstart" section must be exactly
:data:`FROM_A_CLONE`, :data:`FROM_A_WHEEL` and :data:`FOR_THE_TESTS` (so that an edit of
either side shows here).  The wheel's block is then run line by line with bash in a copy
of the repository, with ``python`` a fresh virtual environment's whose dependencies
come from this environment (a ``.pth`` line, so nothing is fetched for them): the wheel
builds, installs, its console script copies the quickstart and runs it, and the
``reatool`` that ran is the installed wheel's, not this tree.  (The clone's
``pip install -e .`` and the dev extra are what ``.ci/run`` itself does.)
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FROM_A_CLONE = ["python -m pip install -e .",
                "reatool run studies/quickstart.toml"]
FROM_A_WHEEL = ["python -m pip wheel --no-deps -w dist .",
                "python -m pip install dist/reatool-*.whl",
                "reatool examples copy quickstart demo",
                "reatool run demo/quickstart.toml"]
FOR_THE_TESTS = ['python -m pip install -e ".[dev]"',
                 "python -m pytest -q -n 2"]


def install_blocks() -> list[list[str]]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Installation and quickstart\n", 1)[1].split("\n## ", 1)[0]
    return [block.strip().splitlines()
            for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def test_readme_install_blocks_are_the_tested_ones():
    assert install_blocks() == [FROM_A_CLONE, FROM_A_WHEEL, FOR_THE_TESTS]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert FOR_THE_TESTS[-1] in ci  # CI runs the README's test command
    assert "pip install reatool" not in (ROOT / "README.md").read_text(encoding="utf-8")


def _copy_of_the_repository(dest: Path) -> Path:
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True,
                             capture_output=True).stdout.decode().split("\0")
    for name in filter(None, tracked):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def test_readme_wheel_block_runs_as_written(tmp_path):
    clone = _copy_of_the_repository(tmp_path / "clone")
    venv = tmp_path / "venv"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env)
    site = Path(subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()"
         "['purelib'])"], check=True, capture_output=True, text=True, env=env).stdout.strip())
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "reatool_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    env["PATH"] = os.pathsep.join([str(venv / "bin"), env.get("PATH", "")])
    env.pop("VIRTUAL_ENV", None)
    script = "set -euo pipefail\n" + "\n".join(FROM_A_WHEEL) + "\n"
    out = subprocess.run(["bash", "-c", script], cwd=clone, env=env, capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert (clone / "out" / "quickstart" / "metrics.csv").is_file()
    where = subprocess.run(["python", "-c", "import reatool; print(reatool.__file__)"],
                           cwd=tmp_path, env=env, check=True, capture_output=True, text=True)
    assert Path(where.stdout.strip()).is_relative_to(site)
