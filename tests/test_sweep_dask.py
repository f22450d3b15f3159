"""Sweeps on a Dask cluster: a LocalCluster of two worker processes on loopback.

A worker killed in the middle of the sweep (SIGKILL while it holds a point) must
neither lose nor duplicate rows: the result equals the in-process sweep, row for row.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from reatool.sweep import run_sweep  # noqa: E402

SDOF = Path(__file__).resolve().parent.parent / "models" / "sdof_tmd.toml"

STUDY = f"""
model = "{SDOF}"
hysteresis = false
nonlinear = false
duration = 40.0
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

[[sweep]]
path = "controller.P.gain"
values = [1, 2, 3, 4, 5, 7, 10, 12, 15, 20, 25, 30]
"""


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=40) as c:
        yield c


def test_killed_worker_neither_loses_nor_duplicates_rows(tmp_path, cluster):
    study = tmp_path / "s.toml"
    study.write_text(STUDY, encoding="utf-8")
    local = run_sweep(study)
    killed = []

    with distributed.Client(cluster.scheduler_address) as ctl:
        def on_point(rec):
            if killed:
                return
            # kill a worker that holds a point right now (or else any): SIGKILL to a
            # worker process of this test's own cluster
            held = ctl.processing()
            busy = sorted(held, key=lambda w: -len(held[w]))
            pid = ctl.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed.append((busy[0], len(held[busy[0]])))

        df = run_sweep(study, out=tmp_path / "out", scheduler=ctl, on_point=on_point)
    assert killed
    key = ["point", "controller", "metric"]
    assert not df.duplicated(key).any()
    assert len(df) == len(local) and sorted(df["point"].unique()) == list(range(12))
    a = local.set_index(key)["value"]
    b = df.set_index(key)["value"].loc[a.index]
    np.testing.assert_allclose(b.to_numpy(float), a.to_numpy(float), rtol=1e-12, atol=0)
    # the file written from the client holds each row once, too
    import pandas as pd

    on_disk = pd.read_csv(tmp_path / "out" / "results.csv")
    assert len(on_disk) == len(local) and not on_disk.duplicated(key).any()


def test_scheduler_address_passes_the_handshake_probe(tmp_path, cluster, capsys):
    """An address string (not a Client): the probe that refuses web servers must let a
    real scheduler through, and the sweep equals the in-process one."""
    from reatool.cli import main

    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("values = [1, 2, 3, 4, 5, 7, 10, 12, 15, 20, 25, 30]",
                                   "values = [5, 15]"), encoding="utf-8")
    assert cluster.scheduler_address.startswith("tcp://")
    code = main(["sweep", str(study), "--scheduler", cluster.scheduler_address, "--json",
                 "--no-plots", "--out", str(tmp_path / "out")])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    points = json.loads(cap.out)["points"]
    local = run_sweep(study)
    got = {(p["point"], r["controller"]): r["metrics"]["floor1.disp"]["peak"]
           for p in points for r in p["runs"]}
    want = local[local["metric"] == "floor1.disp.peak"]
    assert len(got) == len(want) == 2
    for _, row in want.iterrows():
        assert got[(row["point"], row["controller"])] == row["value"]
