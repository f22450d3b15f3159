"""Hostile names, files and folders for the generated code and the written files.

- names that reach generated code (a model's free-text ``name``, story and damper names,
  controller names) can neither become code nor break it: the exported OpenSees,
  python-control and scipy scripts run and hold the name as text, the C compiles; C
  prefixes and index macros that two names share are refused with one line naming both;
- two ``[[sizing.case]]`` tables with one name are refused;
- ``reatool run`` into another study's folder leaves that study's time histories not
  beside the new metrics;
- a full disk leaves no part of an exported file; written files honour the umask;
- ``export --format parquet`` on garbage ``sweep.json``, ``--out`` that is a file or a
  directory: one line, exit 2, before the work;
- FIFOs and devices as inputs, a byte-order mark, a suite not named ``*.toml``, a
  spectrum at 10⁸ periods.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from conftest import one_line, run_cli

import reatool as rt
from reatool.errors import ComputationError, InputError
from reatool.files import atomic_write, atomic_write_text, file_mode, read_input_text
from reatool.model import model_from_dict

ROOT = Path(__file__).resolve().parents[1]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
GCC = shutil.which("gcc")

MODEL = """\
name = {name}
coordinates = "interstory"

[[story]]
name = "{s1}"
mass = 1000.0
damping = 100.0
stiffness = 40000.0
{more}
[[damper]]
name = "tmd"
host = "{host}"
mass = 20.0
damping = 5.0
stiffness = 800.0
"""

STORY2 = """
[[story]]
name = "{s2}"
mass = 1000.0
damping = 100.0
stiffness = 40000.0
"""

STUDY = """\
model = "{model}"
duration = 1.0
dt = 0.01
{extra}
[[excitation]]
kind = "ground"
record = "elcentro"
{controllers}"""

LQ = """
[[controller]]
name = "{name}"
kind = "lqr"
Q = [{q}]
R = 0.001
"""


def toml_string(text: str) -> str:
    return json.dumps(text)  # a TOML basic string: JSON's escapes are TOML's


def write_model(d: Path, name: str = "m", s1: str = "floor1", s2: str | None = None,
                file: str = "m.toml") -> Path:
    more = "" if s2 is None else STORY2.format(s2=s2)
    p = d / file
    p.write_text(MODEL.format(name=toml_string(name), s1=s1, more=more,
                              host=s1 if s2 is None else s2), encoding="utf-8")
    return p


def write_study(d: Path, model: Path, names=("LQ",), file: str = "s.toml",
                extra: str = "") -> Path:
    n = 2 * (model.read_text().count("[[story]]") + 1)  # states: stories and the damper
    q = ", ".join(["1"] * n)
    p = d / file
    p.write_text(STUDY.format(model=model.as_posix(), extra=extra, controllers="".join(
        LQ.format(name=c, q=q) for c in names)), encoding="utf-8")
    return p


EVIL = 'x"""; open("MARK", "w").write("pwned"); """'
EVIL_NEWLINE = 'x\n"""\nopen("MARK", "w").write("pwned")\n"""'


def run_script(path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, path.name, *args], cwd=path.parent,
                          capture_output=True, text=True, timeout=120)


# --- names in generated Python ----------------------------------------------------------
@pytest.mark.parametrize("evil", [EVIL, EVIL_NEWLINE])
def test_opensees_script_holds_the_name_as_text(tmp_path, capsys, evil):
    model = write_model(tmp_path, evil)
    code, out, err = run_cli(capsys, "export", model, "--format", "opensees", "--out",
                             tmp_path / "os_model.py")
    assert code == 0, err
    proc = run_script(tmp_path / "os_model.py", "--help")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "MARK").exists()
    ns: dict = {}
    source = (tmp_path / "os_model.py").read_text(encoding="utf-8")
    exec(compile(source.split("\n# --- runner ---", 1)[0].split("def import_opensees")[0],
                 "os_model.py", "exec"), ns)
    assert ns["__doc__"].startswith(f"OpenSeesPy model of {evil!r}, written by reatool")
    assert ns["MODEL"]["name"] == evil


@pytest.mark.parametrize("fmt", ["python-control", "scipy"])
@pytest.mark.parametrize("evil", [EVIL, EVIL_NEWLINE])
def test_python_scripts_hold_the_name_as_text(tmp_path, capsys, fmt, evil):
    if fmt == "python-control":
        pytest.importorskip("control")
    study = write_study(tmp_path, write_model(tmp_path, evil))
    script = tmp_path / "sys_model.py"
    code, out, err = run_cli(capsys, "export", study, "--format", fmt, "--out", script,
                             "--controller", "LQ")
    assert code == 0, err
    proc = subprocess.run([sys.executable, "-c", "import runpy, json; ns = runpy.run_path("
                           "'sys_model.py'); print(json.dumps([ns['__doc__'], ns['A'].tolist()"
                           "]))"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "MARK").exists()
    doc, A = json.loads(proc.stdout)
    assert doc.startswith(f"{fmt} model of {evil!r}, written by reatool")
    # the matrix of x' = A x: floor and damper (interstory coordinates), by hand
    m1, m2, k1, c1, k2, c2 = 1000.0, 20.0, 40000.0, 100.0, 800.0, 5.0
    M = np.array([[m1 + m2, m2], [m2, m2]])
    K, C = np.diag([k1, k2]), np.diag([c1, c2])
    Minv = scipy.linalg.inv(M)
    ref = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
    np.testing.assert_allclose(np.array(A), ref, rtol=1e-12, atol=1e-12)


# --- names in generated C -----------------------------------------------------------------
def _compiles(c_file: Path) -> None:
    proc = subprocess.run([GCC, "-std=c99", "-Wall", "-Werror", "-fsyntax-only",
                           f"-I{c_file.parent}", str(c_file)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.skipif(GCC is None, reason="needs gcc")
@pytest.mark.parametrize("evil", ["x */ #error injected /*", 'q"\\\n#error x', EVIL_NEWLINE])
def test_c_comments_hold_any_model_name(tmp_path, capsys, evil):
    study = write_study(tmp_path, write_model(tmp_path, evil))
    code, out, err = run_cli(capsys, "export", study, "--format", "c", "--controller", "LQ",
                             "--out", tmp_path / "c")
    assert code == 0, err
    _compiles(tmp_path / "c" / "LQ.c")


@pytest.mark.skipif(GCC is None, reason="needs gcc")
@pytest.mark.parametrize(("name", "prefix"), [("LQ+-1", "LQ_1"), ("_", "c"), ("1st", "c_1st"),
                                              ("a__b-", "a_b")])
def test_any_controller_name_gives_a_valid_prefix(tmp_path, capsys, name, prefix):
    study = write_study(tmp_path, write_model(tmp_path), names=(name,))
    code, out, err = run_cli(capsys, "export", study, "--format", "c", "--controller", name,
                             "--out", tmp_path / "c", "--json")
    assert code == 0, err
    assert json.loads(out)["name"] == prefix
    _compiles(tmp_path / "c" / f"{prefix}.c")


@pytest.mark.parametrize(("s1", "s2"), [("a-b", "a_b"), ("Floor", "floor")])
def test_colliding_index_macros_are_refused(tmp_path, capsys, s1, s2):
    study = write_study(tmp_path, write_model(tmp_path, s1=s1, s2=s2))
    code, out, err = run_cli(capsys, "export", study, "--format", "c", "--controller", "LQ",
                             "--out", tmp_path / "c")
    assert code == 2
    line = one_line(err)
    assert f"'{s1}.z'" in line and f"'{s2}.z'" in line and "one C index macro" in line
    assert not (tmp_path / "c" / "LQ.c").exists()


def test_colliding_controller_prefixes_are_refused(tmp_path, capsys):
    model = write_model(tmp_path)
    both = write_study(tmp_path, model, names=("LQ-1", "LQ_1"))
    code, out, err = run_cli(capsys, "export", both, "--format", "c", "--controller",
                             "LQ_1", "--out", tmp_path / "c")
    assert code == 2
    assert "controllers 'LQ-1' and 'LQ_1' are both written as C LQ_1" in one_line(err)
    # two studies, one folder: the second does not overwrite the first's LQ_1.c
    one = write_study(tmp_path, model, names=("LQ-1",), file="one.toml")
    two = write_study(tmp_path, model, names=("LQ+1",), file="two.toml")
    assert run_cli(capsys, "export", one, "--format", "c", "--controller", "LQ-1", "--out",
                   tmp_path / "d")[0] == 0
    before = (tmp_path / "d" / "LQ_1.c").read_bytes()
    code, out, err = run_cli(capsys, "export", two, "--format", "c", "--controller", "LQ+1",
                             "--out", tmp_path / "d")
    assert code == 2 and "holds the code of controller 'LQ-1', not of 'LQ+1'" in one_line(err)
    assert (tmp_path / "d" / "LQ_1.c").read_bytes() == before


# --- wrong numbers ------------------------------------------------------------------------
def test_duplicate_sizing_case_names_are_refused(tmp_path, capsys):
    text = (ROOT / "studies" / "storage_sizing.toml").read_text(encoding="utf-8")
    text = text.replace('name = "El Centro"', 'name = "wind"')
    text = text.replace('"../models/', f'"{(ROOT / "models").as_posix()}/')
    p = tmp_path / "sz.toml"
    p.write_text(text, encoding="utf-8")
    code, out, err = run_cli(capsys, "size-storage", p, "--out", tmp_path / "o")
    assert code == 2
    assert one_line(err).endswith("sizing.case[2].name: duplicate case name 'wind' (also "
                                  "sizing.case[1]); every case needs its own name")


def test_run_into_another_studys_folder(tmp_path, capsys):
    model = write_model(tmp_path)
    a = write_study(tmp_path, model, names=("LQ",), file="a.toml")
    b = write_study(tmp_path, model, names=("H",), file="b.toml")
    out = tmp_path / "out"
    (out).mkdir()
    (out / "notes.txt").write_text("mine")
    assert run_cli(capsys, "run", a, "--no-plots", "--out", out)[0] == 0
    assert (out / "LQ.npz").is_file()
    assert run_cli(capsys, "run", b, "--no-plots", "--out", out)[0] == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["H.npz", "metrics.csv", "notes.txt", "reatool-run.json"]
    with np.load(out / "H.npz") as z:
        assert str(z["controller"]) == "H"


# --- full disks, permissions --------------------------------------------------------------
def _no_space_after(real, nbytes: int = 10):
    """A writer that writes ``nbytes`` of its output and then fails as a full disk."""

    def write(fh, *args, **kw):
        fh.write(b"\x93NUMPY"[:nbytes])
        raise OSError(errno.ENOSPC, "No space left on device")

    return write


def test_a_full_disk_keeps_the_old_npz(tmp_path, capsys, monkeypatch):
    study = write_study(tmp_path, write_model(tmp_path))
    out = tmp_path / "lin.npz"
    assert run_cli(capsys, "export", study, "--format", "npz", "--out", out)[0] == 0
    before = out.read_bytes()
    monkeypatch.setattr(np, "savez", _no_space_after(np.savez))
    code, text, err = run_cli(capsys, "export", study, "--format", "npz", "--out", out)
    assert code == 1 and "No space left on device" in one_line(err)
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


@contextlib.contextmanager
def tiny_tmpfs(path: Path, size: str):
    path.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip()})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def _fill_up(d: Path) -> None:
    with contextlib.suppress(OSError), open(d / "filler", "wb", buffering=0) as fh:
        while True:
            fh.write(b"\0" * 4096)


@pytest.mark.skipif(not IS_ROOT, reason="mounting needs root")
def test_a_really_full_disk_leaves_no_part_of_a_file(tmp_path, capsys):
    study = write_study(tmp_path, write_model(tmp_path))
    with tiny_tmpfs(tmp_path / "full", "1m") as full:
        (full / "c").mkdir()
        _fill_up(full)
        for fmt, target in (("npz", full / "a.npz"), ("json", full / "a.json"),
                            ("scipy", full / "a.py"), ("opensees", full / "os.py"),
                            ("c", full / "c")):
            code, out, err = run_cli(capsys, "export", study, "--format", fmt, "--out",
                                     target, *(["--controller", "LQ"] if fmt == "c" else []))
            assert code == 1 and "No space left on device" in one_line(err), (fmt, err)
            left = [p for p in (target.iterdir() if target.is_dir() else [target])
                    if p.exists()]
            assert left == [], fmt
        assert sorted(p.name for p in full.iterdir()) == ["c", "filler"]


def test_written_files_honour_the_umask(tmp_path, capsys):
    study = write_study(tmp_path, write_model(tmp_path))
    old = os.umask(0o027)
    try:
        assert run_cli(capsys, "export", study, "--format", "json", "--out",
                       tmp_path / "a.json")[0] == 0
        assert run_cli(capsys, "export", study, "--format", "c", "--controller", "LQ",
                       "--out", tmp_path / "c")[0] == 0
        os.umask(0o002)
        assert run_cli(capsys, "export", study, "--format", "opensees", "--out",
                       tmp_path / "os.py")[0] == 0
        atomic_write_text(tmp_path / "t.txt", "x")
        assert file_mode() == 0o664
    finally:
        os.umask(old)
    modes = {p: (tmp_path / p).stat().st_mode & 0o777
             for p in ("a.json", "c/LQ.c", "c/LQ.h", "os.py", "t.txt")}
    assert modes == {"a.json": 0o640, "c/LQ.c": 0o640, "c/LQ.h": 0o640, "os.py": 0o664,
                     "t.txt": 0o664}


def test_atomic_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "f.bin"
    atomic_write(p, lambda fh: fh.write(b"old"))

    def half(fh):
        fh.write(b"ne")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(ComputationError, match="left as it was"):
        atomic_write(p, half)
    assert p.read_bytes() == b"old" and [q.name for q in tmp_path.iterdir()] == ["f.bin"]


# --- tracebacks and late errors -----------------------------------------------------------
@pytest.mark.parametrize(("content", "reason"), [
    ("garbage{", "is not the record of a sweep"),
    ("[1, 2]", "is not the record of a sweep"),
    ("", "is not the record of a sweep"),
    ('{"paths": ["k"], "points": [{"k": 1}]}', None),
    ('{"paths": ["k"], "points": [], "study": 5}', '"study" is not a path'),
])
def test_parquet_of_a_garbage_sweep(tmp_path, capsys, content, reason):
    pytest.importorskip("pyarrow")
    d = tmp_path / "sweep"
    d.mkdir()
    (d / "sweep.json").write_text(content, encoding="utf-8")
    (d / "points.jsonl").write_text(json.dumps(
        {"point": 0, "params": {"k": 1}, "status": "ok",
         "rows": [{"controller": "P", "metric": "floor1.disp.peak", "value": 0.1,
                   "status": "ok"}]}) + "\n" + json.dumps({"point": 1, "status": "ok"})
        + "\n", encoding="utf-8")
    code, out, err = run_cli(capsys, "export", d, "--format", "parquet", "--out",
                             tmp_path / "t.parquet")
    if reason is None:  # no study named: the table without units (point 1 is no point)
        assert code == 2 and "point 1 is not a point record" in one_line(err)
        (d / "points.jsonl").write_text(
            (d / "points.jsonl").read_text().splitlines()[0] + "\n")
        code, out, err = run_cli(capsys, "export", d, "--format", "parquet", "--out",
                                 tmp_path / "t.parquet")
        assert code == 0, err
        import pandas as pd

        df = pd.read_parquet(tmp_path / "t.parquet")
        assert df["value"].tolist() == [0.1] and df["unit"].tolist() == [""]
        return
    assert code == 2 and reason in one_line(err)


def test_out_is_checked_before_the_work(tmp_path, capsys):
    study = write_study(tmp_path, write_model(tmp_path))
    a_file = tmp_path / "a_file"
    a_file.write_text("keep")
    code, out, err = run_cli(capsys, "export", study, "--format", "c", "--controller", "LQ",
                             "--out", a_file)
    assert code == 2 and one_line(err).endswith(
        "a_file: --out: exists and is not a directory; give a directory (it is created if "
        "missing)")
    code, out, err = run_cli(capsys, "export", study, "--format", "npz", "--out", tmp_path)
    assert code == 2 and one_line(err).endswith("--out: is a directory; give the file to "
                                                "write")
    code, out, err = run_cli(capsys, "spectrum", "elcentro", "--out", a_file)
    assert code == 2 and "a_file: --out: exists and is not a directory" in one_line(err)
    assert a_file.read_text() == "keep"


def test_spectrum_at_too_many_periods(capsys):
    code, out, err = run_cli(capsys, "spectrum", "elcentro", "--periods", "0.02,10,100000000",
                             "--no-plots")
    assert code == 2 and one_line(err) == (
        "reatool spectrum: --periods: N = 100000000 periods: at most 100,000 (each is a pass "
        "over every record); give fewer")


# --- inputs that are not regular files ----------------------------------------------------
@pytest.fixture
def fifo(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    p = tmp_path / "pipe.toml"
    os.mkfifo(p)
    return p


LOADERS = {"model": "rt.load_model(p)", "study": "rt.load_study(p)",
           "suite": "rt.load_suite(str(p))", "record": "rt.load_record(p, unit='g')"}


def _load_in_child(what: str, path: Path) -> str:
    """The error line of loading ``path`` in a child process, which is killed (the test
    failing) if it blocks or reads without end."""
    code = ("import sys, reatool as rt\nfrom pathlib import Path\n"
            f"p = Path({str(path)!r})\n"
            f"try:\n    {LOADERS[what]}\nexcept rt.InputError as exc:\n    print(exc)\n")
    def limit() -> None:  # a reader of /dev/zero fails at 4 GiB, not at the machine's end
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=60, env={**os.environ, "PYTHONPATH": os.pathsep.join(
                                  [str(ROOT), os.environ.get("PYTHONPATH", "")])},
                              preexec_fn=limit if os.name == "posix" else None)
    except subprocess.TimeoutExpired:
        pytest.fail(f"loading {path} as a {what} blocked")
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


@pytest.mark.parametrize("what", list(LOADERS))
def test_a_fifo_or_device_as_input_is_refused(tmp_path, fifo, what):
    for path in (fifo, Path("/dev/zero")):
        if path.exists():
            line = _load_in_child(what, path)
            assert "is not a regular file" in line, line


def test_a_device_as_the_studys_model(tmp_path):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    study = write_study(tmp_path, write_model(tmp_path))
    study.write_text(study.read_text().replace((tmp_path / "m.toml").as_posix(), "/dev/zero"))
    assert _load_in_child("study", study) == (
        f"{study}: model: /dev/zero: is not a regular file (a device); give a model file")


def test_a_byte_order_mark_is_accepted(tmp_path):
    model = write_model(tmp_path)
    plain = rt.load_model(model)
    model.write_bytes(b"\xef\xbb\xbf" + model.read_bytes())
    with_bom = rt.load_model(model)
    assert with_bom.levels == plain.levels and with_bom.name == plain.name
    assert read_input_text(model).startswith("name")


def test_a_suite_file_is_told_by_its_content(tmp_path):
    suite = tmp_path / "suite.txt"
    suite.write_text('name = "two"\nscales = [1.0, 2.0]\n[[record]]\nname = "elcentro"\n')
    s = rt.load_suite(str(suite))
    assert s.name == "two" and s.scales == (1.0, 2.0) and s.names == ["elcentro"]
    # a two-column text file is still read as a record (which needs its unit)
    rec = tmp_path / "rec.txt"
    rec.write_text("0.00 0.0\n0.01 1.0\n0.02 0.0\n")
    with pytest.raises(InputError, match="text records need a unit"):
        rt.load_suite(str(rec), key="RECORD|SUITE")


def test_model_dict_unchanged_by_name_checks():
    # the free-text model name is kept as given (escaped where it is written)
    data = {"name": EVIL, "story": [{"name": "floor1", "mass": 1.0, "stiffness": 1.0}]}
    assert model_from_dict(data).name == EVIL
