"""Output directories, concurrent sweeps, schedulers and workers.

- ``--out`` naming a file, a read-only or unwritable directory: one line, exit 2, before
  any work; a full disk while writing: one line, exit 1, and what was in the directory
  is byte for byte what it was (a real tiny tmpfs where this test may mount one, else a
  write that raises ENOSPC);
- ``reatool report`` on a directory with garbage ``metrics.csv`` / ``sweep.json``;
- sweeps: every point failing (exit 1, one line, records on disk), a corrupt
  ``sweep.json`` with and without ``--resume``, a different sweep without
  ``--overwrite``, a second writer (refused while the first runs; its lock is stale once
  it is killed and ``--resume`` completes the sweep, no point twice);
- ``--scheduler`` malformed, closed, or answered by a plain web server;
- pool workers end when their parent is killed.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import one_line, run_cli

import reatool.sweep.cluster as cluster
from reatool.cli import main
from reatool.errors import ComputationError, InputError
from reatool.files import LOCK_NAME, DirectoryLock, atomic_write_text, check_output_dir, staged
from reatool.sweep.store import read_points

ROOT = Path(__file__).resolve().parents[1]
SDOF = (ROOT / "models" / "sdof_tmd.toml").as_posix()
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

STUDY = f"""\
model = "{SDOF}"
hysteresis = false
nonlinear = false
duration = {{duration}}
dt = 0.01
sample_time = 0.1

[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"

[[controller]]
name = "P"
kind = "proportional"
output = "floor1.disp"
gain = 15
{{extra}}
"""
SWEEP = '[[sweep]]\npath = "controller.P.gain"\nvalues = [5, 10, 15]\n'


def write_study(tmp_path: Path, name="s.toml", *, duration="10.0", extra=SWEEP) -> Path:
    path = tmp_path / name
    path.write_text(STUDY.format(duration=duration, extra=extra), encoding="utf-8")
    return path


def snapshot(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.iterdir()) if p.is_file()}


def sizing_study() -> Path:
    return ROOT / "studies" / "storage_sizing.toml"


# --- --out that is not a writable directory ----------------------------------------------
def _commands(tmp_path: Path, out: Path) -> list[list]:
    study = write_study(tmp_path)
    sens = ROOT / "studies" / "sensitivity_sdof.toml"
    return [["run", study, "--no-plots", "--out", out],
            ["sweep", study, "--no-plots", "--out", out],
            ["sensitivity", sens, "--out", out],
            ["size-storage", sizing_study(), "--out", out]]


def test_out_naming_a_file_is_refused_before_any_work(tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("keep me\n")
    for argv in _commands(tmp_path, target):
        start = time.perf_counter()
        code, out, err = run_cli(capsys, *argv)
        assert code == 2 and out == "", (argv[0], err)
        assert one_line(err) == (f"reatool {argv[0]}: {target}: --out: exists and is not a "
                                 "directory; give a directory (it is created if missing)")
        assert time.perf_counter() - start < 10  # refused before the computation
    assert target.read_text() == "keep me\n"
    code, out, err = run_cli(capsys, "run", write_study(tmp_path), "--out",
                             target / "sub")
    assert code == 2 and "cannot be created" in one_line(err)


def test_unwritable_out_is_refused(tmp_path, capsys, monkeypatch):
    """A write probe that fails as on a read-only file system (works as root too)."""
    import tempfile

    real = tempfile.mkstemp

    def read_only(*args, dir=None, **kw):
        if dir is not None and Path(dir).resolve() == (tmp_path / "ro").resolve():
            raise OSError(errno.EROFS, "Read-only file system")
        return real(*args, dir=dir, **kw)

    (tmp_path / "ro").mkdir()
    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    for argv in _commands(tmp_path, tmp_path / "ro" / "new"):
        code, out, err = run_cli(capsys, *argv)
        assert code == 2, (argv[0], err)
        assert one_line(err).endswith(": --out: cannot be written (in "
                                      f"{tmp_path / 'ro'}): Read-only file system")
    with pytest.raises(InputError, match="Read-only file system"):
        check_output_dir(tmp_path / "ro")


@pytest.mark.skipif(IS_ROOT, reason="root writes whatever the mode")
def test_read_only_directory_by_mode(tmp_path, capsys):  # pragma: no cover - non-root CI
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, out, err = run_cli(capsys, "run", write_study(tmp_path), "--out", ro)
        assert code == 2 and "cannot be written" in one_line(err)
    finally:
        ro.chmod(0o700)


@contextlib.contextmanager
def tiny_tmpfs(path: Path, size: str, options: str = ""):
    """A tmpfs of ``size`` mounted at ``path`` (skips the test where that is not allowed)."""
    path.mkdir()
    opts = f"size={size}" + (f",{options}" if options else "")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip()})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_read_only_file_system(tmp_path, capsys):
    if not IS_ROOT:
        pytest.skip("mounting needs root")
    with tiny_tmpfs(tmp_path / "ro", "1m", "ro") as ro:
        for argv in _commands(tmp_path, ro):
            code, out, err = run_cli(capsys, *argv)
            assert code == 2, (argv[0], err)
            assert one_line(err).endswith(f"{ro}: --out: cannot be written: Read-only file "
                                          "system")


def _fill_up(d: Path, leave: int) -> None:
    """Fill the file system of ``d`` until about ``leave`` bytes are left."""
    free = os.statvfs(d).f_bavail * os.statvfs(d).f_frsize
    with open(d / f"filler{leave}", "wb") as fh:
        with contextlib.suppress(OSError):
            fh.write(b"\0" * max(free - leave, 0))


def test_full_disk_leaves_the_directory_as_it_was(tmp_path, capsys):
    if not IS_ROOT:
        pytest.skip("mounting needs root")
    study = write_study(tmp_path, duration="60.0", extra="")
    with tiny_tmpfs(tmp_path / "full", "3m") as full:
        code, out, err = run_cli(capsys, "run", study, "--no-plots", "--out", full)
        assert code == 0, err
        _fill_up(full, 64 * 1024)
        before = snapshot(full)
        code, out, err = run_cli(capsys, "run", study, "--out", full)
        assert code == 1 and out == ""
        assert one_line(err) == (f"reatool run: cannot write {full}: No space left on device "
                                 f"(nothing in {full} was changed)")
        assert snapshot(full) == before and not any(p.name.startswith(".reatool")
                                                    for p in full.iterdir())
        _fill_up(full, 0)
        before = snapshot(full)
        code, out, err = run_cli(capsys, "sweep", write_study(tmp_path, "w.toml"),
                                 "--no-plots", "--out", full)
        assert code == 1 and one_line(err) == (f"reatool sweep: cannot write {full / LOCK_NAME}"
                                               ": No space left on device")
        assert snapshot(full) == before and not (full / LOCK_NAME).exists()


def test_a_failing_write_damages_nothing(tmp_path, capsys, monkeypatch):
    """ENOSPC from the time-history writer, as a full disk would raise it."""
    import reatool.cli.run as cli_run

    study = write_study(tmp_path, extra="")
    out = tmp_path / "out"
    assert main(["run", str(study), "--no-plots", "--out", str(out)]) == 0
    capsys.readouterr()
    before = snapshot(out)
    real = cli_run.write_time_history

    def no_space(path, *args, **kw):
        real(path, *args, **kw)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cli_run, "write_time_history", no_space)
    code, text, err = run_cli(capsys, "run", study, "--out", out)
    assert code == 1 and one_line(err) == (f"reatool run: cannot write {out}: No space left "
                                           f"on device (nothing in {out} was changed)")
    assert snapshot(out) == before and [p.name for p in out.iterdir()
                                        if p.name.startswith(".")] == []


def test_staged_and_atomic_writes(tmp_path, monkeypatch):
    out = tmp_path / "o"
    with staged(out) as stage:
        (stage / "a.txt").write_text("new")
    assert (out / "a.txt").read_text() == "new" and len(list(out.iterdir())) == 1
    with pytest.raises(ComputationError, match="nothing in"), staged(out) as stage:
        (stage / "a.txt").write_text("newer")
        raise OSError(errno.ENOSPC, "No space left on device")
    assert (out / "a.txt").read_text() == "new" and len(list(out.iterdir())) == 1
    atomic_write_text(out / "a.txt", "atomic")
    import tempfile

    def fails(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "mkstemp", fails)
    with pytest.raises(ComputationError, match="left as it was"):
        atomic_write_text(out / "a.txt", "lost")
    assert (out / "a.txt").read_text() == "atomic"


# --- reatool report on garbage ------------------------------------------------------------
@pytest.mark.parametrize("name,content,reason", [
    ("metrics.csv", b"garbage,,\x00\n\"unterminated", "missing column(s)"),
    ("metrics.csv", b"\xff\xfe\x00garbage", "cannot read it"),
    ("metrics.csv", b"controller,metric,value_display,unit_display\nP,x\n",
     "row 2 does not match"),
    ("sweep.json", b"{not json", "cannot read it"),
    ("sweep.json", b"[]", "expected an object"),
    ("sweep.json", b'{"paths": 3, "points": []}', "expected an object"),
    ("sweep.json", b'{"paths": [], "points": []}', "no points"),
    ("sweep.json", b"[" * 100000, "cannot read it"),
])
def test_report_on_garbage_is_one_line(name, content, reason, tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / name).write_bytes(content)
    code, out, err = run_cli(capsys, "report", d)
    assert code == 2 and out == ""
    line = one_line(err)
    assert line.startswith(f"reatool report: {d / name}: is not ") and reason in line
    assert not (d / "report.md").exists()


def test_report_skips_garbage_point_lines(tmp_path, capsys):
    study = write_study(tmp_path)
    out = tmp_path / "sw"
    assert main(["sweep", str(study), "--no-plots", "--out", str(out)]) == 0
    with open(out / "points.jsonl", "a") as fh:
        fh.write('{"point": 7, "params": 3, "rows": "x"}\n{"point": 8, "rows": [1]}\n')
    capsys.readouterr()
    code, text, err = run_cli(capsys, "report", out)
    assert code == 0, err
    report = (out / "report.md").read_text()
    assert "3 points, 3 computed" in report


# --- sweeps: failures, corrupt records, other sweeps, a second writer ----------------------
def test_every_point_failing_exits_1_with_one_line(tmp_path, capsys):
    study = write_study(tmp_path, extra=SWEEP.replace("[5, 10, 15]", "[-500, -600]"))
    out = tmp_path / "sw"
    code, text, err = run_cli(capsys, "sweep", study, "--out", out)
    assert code == 1 and text == ""
    line = one_line(err)
    assert line.startswith("reatool sweep: all 2 points failed (first: point 0: the run with "
                           "controller 'P' diverged") and line.endswith(f"are in {out}/")
    recs = read_points(out / "points.jsonl")
    assert sorted(recs) == [0, 1] and {r["status"] for r in recs.values()} == {"failed"}
    code, text, err = run_cli(capsys, "sweep", study, "--out", out, "--json", "--resume")
    assert code == 1 and len(json.loads(text)["points"]) == 2
    code, text, err = run_cli(capsys, "report", out)
    assert code == 0 and "## Failed points" in (out / "report.md").read_text()


def test_some_points_failing_still_exit_0(tmp_path, capsys):
    study = write_study(tmp_path, extra=SWEEP.replace("[5, 10, 15]", "[15, -500]"))
    code, text, err = run_cli(capsys, "sweep", study, "--no-plots", "--out", tmp_path / "o")
    assert code == 0 and one_line(err).startswith("reatool sweep: 1 of 2 points failed")


@pytest.mark.parametrize("content", ["{broken", "[]", '{"paths": "x"}'])
def test_corrupt_sweep_json(content, tmp_path, capsys):
    study = write_study(tmp_path)
    out = tmp_path / "sw"
    out.mkdir()
    (out / "sweep.json").write_text(content)
    for extra in (["--resume"], []):
        code, text, err = run_cli(capsys, "sweep", study, "--no-plots", "--out", out, *extra)
        assert code == 2
        line = one_line(err)
        assert line.startswith(f"reatool sweep: {out / 'sweep.json'}: is not the record of a "
                               "sweep") and "--overwrite" in line
        assert (out / "sweep.json").read_text() == content and not (out / LOCK_NAME).exists()
    code, text, err = run_cli(capsys, "sweep", study, "--no-plots", "--out", out, "--overwrite")
    assert code == 0 and len(read_points(out / "points.jsonl")) == 3


def test_a_different_sweep_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "sw"
    first = write_study(tmp_path, "a.toml")
    assert main(["sweep", str(first), "--no-plots", "--out", str(out)]) == 0
    before = snapshot(out)
    other = write_study(tmp_path, "b.toml", extra=SWEEP.replace("[5, 10, 15]", "[1, 2]"))
    capsys.readouterr()
    code, text, err = run_cli(capsys, "sweep", other, "--no-plots", "--out", out)
    assert code == 2
    assert one_line(err) == (f"reatool sweep: {out}: holds the results of a different sweep "
                             "(controller.P.gain, 3 points); give --overwrite to replace "
                             "them, or another --out")
    assert snapshot(out) == before
    code, text, err = run_cli(capsys, "sweep", other, "--no-plots", "--out", out,
                              "--resume", "--overwrite")
    assert code == 2 and "not both" in one_line(err)
    # the same sweep again is no damage: it is recomputed
    assert main(["sweep", str(first), "--no-plots", "--out", str(out)]) == 0
    assert len(read_points(out / "points.jsonl")) == 3
    code, text, err = run_cli(capsys, "sweep", other, "--no-plots", "--out", out,
                              "--overwrite")
    assert code == 0 and sorted(read_points(out / "points.jsonl")) == [0, 1]


def test_directory_lock(tmp_path):
    a = DirectoryLock(tmp_path / "d", "writer A")
    a.acquire()
    owner = (tmp_path / "d" / LOCK_NAME).read_text()
    assert owner.startswith(f"writer A (pid {os.getpid()} on ")
    with pytest.raises(InputError) as info:
        DirectoryLock(tmp_path / "d", "writer B").acquire()
    assert str(info.value) == (f"{tmp_path / 'd'}: is being written by {owner.strip()}; wait "
                               "until it finishes or give another --out")
    a.release()
    assert not (tmp_path / "d" / LOCK_NAME).exists()
    # a lock file left by a dead writer (no flock held) is stale: taken over
    (tmp_path / "d" / LOCK_NAME).write_text("reatool sweep (pid 999999 on x, since then)\n")
    with DirectoryLock(tmp_path / "d", "writer C") as c:
        assert c.took_over == "reatool sweep (pid 999999 on x, since then)"
    assert not (tmp_path / "d" / LOCK_NAME).exists()


MPC_SWEEP = """
[[controller]]
name = "MPC"
kind = "mpc"
horizon = 20
Q = [2000, 1, 1, 1]
R = 0.1
force_limit = 20.0

[[sweep]]
path = "controller.MPC.R"
values = [0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0]
"""


def _children(pid: int) -> set[int]:
    """Live Python processes whose parent is ``pid`` (from /proc/*/stat): the pool's
    workers, not a compiler the parent runs for a moment (``cc --version``, a JIT)."""
    out = set()
    for p in Path("/proc").glob("[0-9]*"):
        try:
            head, rest = (p / "stat").read_text().rsplit(")", 1)
            fields = rest.split()
        except (OSError, IndexError, ValueError):
            continue
        comm = head.split("(", 1)[-1]
        if int(fields[1]) == pid and fields[0] not in ("Z", "X") and comm.startswith("python"):
            out.add(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _reatool(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "reatool.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, MPLBACKEND="Agg"))


def _wait_for(cond, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_second_sweep_into_one_directory_is_refused_and_a_killed_ones_lock_is_stale(
        tmp_path, capsys):
    study = write_study(tmp_path, duration="100.0", extra=MPC_SWEEP)
    out = tmp_path / "sw"
    first = _reatool("sweep", study, "--no-plots", "--out", out)
    try:
        _wait_for(lambda: (out / LOCK_NAME).is_file() and (out / LOCK_NAME).read_text(),
                  120, "the first sweep's lock")
        code, text, err = run_cli(capsys, "sweep", study, "--no-plots", "--out", out,
                                  "--resume")
        assert code == 2
        assert one_line(err).startswith(f"reatool sweep: {out}: is being written by "
                                        f"reatool sweep (pid {first.pid} on ")
        _wait_for(lambda: len(read_points(out / "points.jsonl")) >= 1, 120, "a point")
    finally:
        first.send_signal(signal.SIGKILL)
        first.communicate()
    assert (out / LOCK_NAME).is_file()  # left behind by the killed sweep
    done = len(read_points(out / "points.jsonl"))
    assert 1 <= done < 8
    code, text, err = run_cli(capsys, "sweep", study, "--no-plots", "--out", out, "--resume")
    assert code == 0, err
    recs = read_points(out / "points.jsonl")
    assert sorted(recs) == list(range(8))
    lines = (out / "points.jsonl").read_text().strip().splitlines()
    assert len(lines) == 8  # no point twice
    rows = (out / "results.csv").read_text().strip().splitlines()[1:]
    assert len(rows) == len({tuple(r.split(",")[:4]) for r in rows})
    assert not (out / LOCK_NAME).exists()


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc (Linux)")
def test_workers_end_when_their_parent_is_killed(tmp_path):
    # long enough that the workers are still busy when the parent is killed (a point of
    # 100 s took about 0.15 s here, so the whole sweep ended before the check)
    study = write_study(tmp_path, duration="2000.0", extra=MPC_SWEEP)
    parent = _reatool("sweep", study, "--no-plots", "--workers", "2", "--out", tmp_path / "o")
    try:
        _wait_for(lambda: len(_children(parent.pid)) >= 2, 120, "two workers")
        workers = _children(parent.pid)
        time.sleep(1.0)  # let them take a point each
        assert all(_alive(w) for w in workers)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.communicate()
    _wait_for(lambda: not any(_alive(w) for w in workers), 10, "the workers to end")


def test_watchdog_ends_a_worker_whose_parent_died(tmp_path):
    """Where PR_SET_PDEATHSIG is missing the getppid watchdog does it (forced here)."""
    marker = tmp_path / "grandchild.pid"
    code = f"""
import os, time
import reatool.sweep.pool as r
r.sys.platform = "other"          # no prctl: the watchdog thread
if os.fork() == 0:                # the child, parent of the 'worker'
    if os.fork() == 0:            # the 'worker'
        r.die_with_parent(os.getppid())
        open({str(marker)!r}, "w").write(str(os.getpid()))
        time.sleep(60)
        os._exit(0)
    time.sleep(1.0)
    os._exit(0)                   # the worker's parent dies
"""
    subprocess.run([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, timeout=60, check=True)
    _wait_for(lambda: marker.is_file() and marker.read_text(), 30, "the worker")
    worker = int(marker.read_text())
    _wait_for(lambda: not _alive(worker), 10, "the orphaned worker to end")


# --- --scheduler ----------------------------------------------------------------------------
@pytest.mark.parametrize("address,reason", [
    ("not an address", "'not an address' is not a scheduler address; give scheme://host:port"),
    ("127.0.0.1", "'127.0.0.1' has no port; give scheme://host:port"),
    ("tcp://127.0.0.1:99999", "the port must be a number from 1 to 65535"),
    ("tcp://127.0.0.1:", "the port must be a number"),
    ("tcp:// :8786", "is not a scheduler address"),
])
def test_malformed_scheduler_address(address, reason, tmp_path, capsys):
    pytest.importorskip("distributed")
    study = write_study(tmp_path)
    code, out, err = run_cli(capsys, "sweep", study, "--scheduler", address, "--out",
                             tmp_path / "o")
    line = one_line(err)
    assert code == 2 and line.startswith("reatool sweep: --scheduler: ") and reason in line
    assert not (tmp_path / "o").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_scheduler_where_nothing_listens(tmp_path, capsys):
    pytest.importorskip("distributed")
    port = _free_port()
    code, out, err = run_cli(capsys, "sweep", write_study(tmp_path), "--scheduler",
                             f"tcp://127.0.0.1:{port}", "--out", tmp_path / "o")
    assert code == 2 and one_line(err) == (f"reatool sweep: --scheduler: cannot use the Dask "
                                           f"scheduler at tcp://127.0.0.1:{port}: Connection "
                                           "refused")


def test_scheduler_answered_by_a_web_server(tmp_path, capsys, monkeypatch):
    """A plain HTTP server on loopback: once a hang; now one line after the timeout."""
    pytest.importorskip("distributed")
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                             http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    monkeypatch.setattr(cluster, "SCHEDULER_TIMEOUT", 1.0)
    try:
        port = server.server_address[1]
        start = time.perf_counter()
        code, out, err = run_cli(capsys, "sweep", write_study(tmp_path), "--scheduler",
                                 f"127.0.0.1:{port}", "--out", tmp_path / "o")
        assert time.perf_counter() - start < 10
    finally:
        server.shutdown()
        server.server_close()
    assert code == 2 and one_line(err) == (
        f"reatool sweep: --scheduler: cannot use the Dask scheduler at 127.0.0.1:{port}: "
        "something answers there but sent no Dask handshake within 1 s (is it a Dask "
        "scheduler?)")
    assert not (tmp_path / "o").exists()


def test_scheduler_answering_garbage(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)

    def answer():
        with contextlib.suppress(OSError):
            conn, _ = srv.accept()
            conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")
            time.sleep(0.5)
            conn.close()

    threading.Thread(target=answer, daemon=True).start()
    monkeypatch.setattr(cluster, "SCHEDULER_TIMEOUT", 2.0)
    try:
        code, out, err = run_cli(capsys, "sweep", write_study(tmp_path), "--scheduler",
                                 f"tcp://127.0.0.1:{srv.getsockname()[1]}", "--out",
                                 tmp_path / "o")
    finally:
        srv.close()
    assert code == 2 and one_line(err).endswith("something answers there but not as a Dask "
                                                "scheduler")


def test_resume_drops_records_that_are_not_this_sweeps(tmp_path, capsys):
    study = write_study(tmp_path)
    out = tmp_path / "sw"
    assert main(["sweep", str(study), "--no-plots", "--out", str(out)]) == 0
    lines = (out / "points.jsonl").read_text().splitlines()
    bad = json.loads(lines[1])
    bad["params"] = {"controller.P.gain": 999}
    (out / "points.jsonl").write_text("\n".join(
        [lines[0], json.dumps(bad), '{"point": 55, "params": {}, "status": "ok", "rows": []}',
         '{"point": 2, "params": {"controller.P.gain": 15}, "status": "ok", "rows": [1]}',
         ""]))
    capsys.readouterr()
    code, text, err = run_cli(capsys, "sweep", study, "--no-plots", "--out", out, "--resume",
                              "--json")
    assert code == 0, err
    pts = json.loads(text)["points"]
    assert [p["point"] for p in pts] == [0, 1, 2]
    assert [p["params"]["controller.P.gain"] for p in pts] == [5, 10, 15]
    assert all(p["status"] == "ok" and p["runs"] for p in pts)


def test_json_piped_into_a_reader_that_stops_early_is_not_an_error():
    """`reatool … --json | head -c 20`: the reader closes the pipe after 20 bytes of a
    large output; the command ends with status 0 and nothing on stderr (no
    BrokenPipeError traceback, no 'Exception ignored' at the interpreter's exit)."""
    import subprocess
    import sys

    code = ("import sys; from reatool.cli import run_guarded; "
            "sys.exit(run_guarded('reatool x', lambda: print('[' + '1, ' * 2_000_000 + '1]')))")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    head = proc.stdout.read(20)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0
    assert head.startswith(b"[1, 1")
    assert err == ""
