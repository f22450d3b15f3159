"""Evaluations over record suites: batched runs equal per-record runs, per-record designs
of controllers that read the excitation, the JSON shape, resuming a killed evaluation,
bad input in one line (exit 2)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS_DIR, elcentro_windows
from scipy.signal import lsim

import reatool as rt
from reatool.analysis.criteria import criteria, run_responses
from reatool.cli import main
from reatool.control.base import Controller
from reatool.evaluation import prepare_evaluation, run_batch, run_evaluation
from reatool.excitation import load_record
from reatool.simulation import ClosedLoop, design
from reatool.study import load_study

ROOT = Path(__file__).resolve().parents[1]




STUDY = """
model = "{model}"
hysteresis = {hyst}
nonlinear = {nonlin}
duration = 10.0
dt = {dt}
sample_time = {ts}
tail = 1.0
{extra}
[[excitation]]
kind = "ground"
record = "elcentro"

[[controller]]
name = "P"
kind = "proportional"
output = "floor1.disp"
gain = 15

[[controller]]
name = "LQ"
kind = "lqr"
Q = [2000, 1, 1, 1]
R = 0.1
{more}
"""


def _study(tmp_path: Path, extra: str = "", more: str = "", *, hyst="false", nonlin="false",
           dt="0.01", ts="0.1", name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(STUDY.format(model=(MODELS_DIR / "sdof_tmd.toml").as_posix(), hyst=hyst,
                              nonlin=nonlin, dt=dt, ts=ts, extra=extra, more=more))
    return p


def _suite(tmp_path: Path, body: str = "", n: int = 3, seconds: float = 4.0) -> Path:
    elcentro_windows(tmp_path / "rec", n, seconds)
    p = tmp_path / "suite.toml"
    p.write_text('directory = "rec"\n' + body)
    return p


def _per_record(study_path, record, scale, name, tail=1.0):
    """One controller on one record, designed and run on its own (no evaluation code)."""
    st = load_study(study_path)
    rec = record.times(scale)
    Ts = st.options.Ts
    duration = np.ceil((rec.end + tail) / Ts - 1e-9) * Ts
    c = Controller(name="passive") if name == "passive" else st.controller(name)
    res = rt.simulate(st.plant, c, [rec], duration=duration, dt=st.options.dt,
                      sample_time=Ts, nonlinear=st.nonlinear)
    return run_responses(res, st.plant, c)


def test_batched_suite_equals_per_record_runs(tmp_path):
    study = _study(tmp_path, hyst="true", nonlin="true", dt="0.005", ts="0.01")
    suite = _suite(tmp_path, "scale_to = { pga = \"0.3 g\" }\n")
    setup, store = run_evaluation(study, suite, scales=[0.5, 1.0])
    assert setup.baseline == "passive" and setup.controllers == ["passive", "P", "LQ"]
    assert len(store.records) == 6 and all(r["status"] == "ok" for r in store.records.values())
    recs = {r.name: r for r in rt.load_suite(suite).scaled()}
    for rec_ in store.records.values():
        params = rec_["params"]
        base = _per_record(study, recs[params["record"]], params["scale"], "passive")
        for run in rec_["runs"]:
            mine = _per_record(study, recs[params["record"]], params["scale"],
                               run["controller"])
            expect = criteria(mine, base, list(run["criteria"]))
            for j, v in expect.items():
                if v is None:
                    assert run["criteria"][j] is None
                else:
                    assert run["criteria"][j] == pytest.approx(v, rel=1e-10, abs=1e-300), j
    # run_batch against separate closed loops, output by output
    st = load_study(study)
    c = design(st.plant, st.controller("LQ"), st.options, (), nonlinear=st.nonlinear)
    loop = ClosedLoop(st.plant, c, st.options, nonlinear=st.nonlinear)
    sets = [[r] for r in recs.values()]
    durations = [np.ceil((r.end + 1.0) / 0.01 - 1e-9) * 0.01 for r in recs.values()]
    batch = run_batch(loop, sets, durations=durations)
    for ex, d, res in zip(sets, durations, batch, strict=True):
        opt = rt.RunOptions(duration=d, dt=0.005, sample_time=0.01)
        one = ClosedLoop(st.plant, c, opt, nonlinear=st.nonlinear).run(ex)
        np.testing.assert_allclose(res.y, one.y, rtol=1e-10, atol=1e-10 * np.abs(one.y).max())


def test_controllers_that_read_the_excitation_are_designed_per_record(tmp_path):
    fuzzy = """
[[controller]]
name = "fuzzy"
kind = "fuzzy"
inputs = ["floor1.disp", "floor1.vel"]
training = { controller = "P", pairs = 20 }
width = 0.10
learning_rate = 0.01
"""
    study = _study(tmp_path, more=fuzzy)
    suite = _suite(tmp_path, n=2)
    st = load_study(study)
    assert st.controller("fuzzy").depends_on_excitation
    assert not st.controller("LQ").depends_on_excitation
    _, store = run_evaluation(study, suite)
    recs = {r.name: r for r in rt.load_suite(suite).records}
    values = []
    for rec_ in store.records.values():
        name = rec_["params"]["record"]
        base = _per_record(study, recs[name], 1.0, "passive")
        mine = _per_record(study, recs[name], 1.0, "fuzzy")
        run = next(r for r in rec_["runs"] if r["controller"] == "fuzzy")
        assert run["criteria"]["J1"] == pytest.approx(criteria(mine, base)["J1"], rel=1e-10)
        values.append(run["criteria"]["J1"])
    assert values[0] != values[1]


def test_json_shape_and_cli(tmp_path, capsys):
    study = _study(tmp_path, extra='criteria = ["J1", "J3", "J11", "R1"]')
    suite = _suite(tmp_path, n=2)
    out = tmp_path / "out"
    rc = main(["evaluate", str(study), "--suite", str(suite), "--scales", "0.5,1",
               "--out", str(out), "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert {"criteria", "baseline", "runs", "summary"} <= set(res)
    assert list(res["criteria"]) == ["J1", "J3", "J11", "R1"]
    assert "drifts, not drift ratios" in res["criteria"]["J1"]  # the SDOF has no height
    assert res["baseline"] == "passive" and "J9" in res["omitted"]
    assert len(res["runs"]) == 2 * 2 * 3
    assert set(res["runs"][0]) == {"controller", "record", "scale", "criteria"}
    lq = [r["criteria"]["J1"] for r in res["runs"] if r["controller"] == "LQ"]
    s = res["summary"]["LQ"]["J1"]
    assert s["max"] == pytest.approx(max(lq)) and s["median"] == pytest.approx(np.median(lq))
    assert s["p84"] == pytest.approx(np.percentile(lq, 84))
    assert set(res["summary_by_scale"]) == {"0.5", "1.0"}
    lines = (out / "evaluation.csv").read_text().splitlines()
    assert lines[0] == "record,scale,controller,criterion,value,status,reason"
    assert len(lines) == 1 + 2 * 2 * 3 * 4
    assert {p.name for p in out.glob("*.png")} == {"criteria.png", "profiles.png",
                                                   "intensity.png"}
    assert main(["report", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "## Criteria over the suite" in text and "criteria.png" in text


def test_a_killed_evaluation_resumes_with_nothing_lost_or_duplicated(tmp_path):
    study = _study(tmp_path, hyst="true", nonlin="true", dt="0.005", ts="0.01")
    suite = _suite(tmp_path, "scales = [0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8]\n", n=4,
                   seconds=6.0)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "reatool", "evaluate", str(study),
                             "--suite", str(suite), "--out", str(out), "--no-plots"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    jsonl = out / "runs.jsonl"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        if jsonl.is_file() and jsonl.read_text().count("\n") >= 8:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    killed = proc.poll() is None
    if killed:
        proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = jsonl.read_text().count("\n")
    assert done_before >= 8
    if killed:
        assert done_before < 32
    # a point cut off in the middle of its line, and an orphan table row
    with open(jsonl, "a") as fh:
        fh.write('{"point": 31, "params": {"record": "R3", "sca')
    with open(out / "evaluation.csv", "a") as fh:
        fh.write("R3,1.8,LQ,J1,0.5,ok,\n")
    setup, store = run_evaluation(study, suite, out=out, resume=True)
    lines = [json.loads(x) for x in jsonl.read_text().splitlines()]
    assert sorted(r["point"] for r in lines) == list(range(32))
    rows = (out / "evaluation.csv").read_text().splitlines()[1:]
    keys = [tuple(r.split(",")[:4]) for r in rows]
    assert len(keys) == len(set(keys)) == 32 * 3 * len(setup.criteria)
    # the same numbers as an evaluation that was never interrupted
    _, clean = run_evaluation(study, suite)
    for pid, rec_ in clean.records.items():
        assert store.records[pid]["runs"] == json.loads(json.dumps(rec_["runs"]))



def test_a_resumed_batch_of_fewer_points_gives_the_same_bits(tmp_path):
    """A resumed evaluation's last batch holds fewer points than the batches before it:
    each point's numbers must not depend on that (the engine, and so the last bits, is
    chosen for the whole evaluation, not per batch: a passive Bouc–Wen loop runs a few
    columns on CasADi's virtual machine and many compiled, equal only to ~1e-15)."""
    study = _study(tmp_path, hyst="true", nonlin="true", dt="0.005", ts="0.01")
    suite = _suite(tmp_path, "scales = [1.0, 1.8]\n", n=4, seconds=6.0)
    full = tmp_path / "full"
    _, clean = run_evaluation(study, suite, out=full)
    part = tmp_path / "part"
    shutil.copytree(full, part)
    lines = (part / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 8
    (part / "runs.jsonl").write_text("\n".join(lines[:5]) + "\n")  # 3 points to run
    _, resumed = run_evaluation(study, suite, out=part, resume=True)
    for pid in range(5, 8):
        assert resumed.records[pid]["runs"] == json.loads(json.dumps(
            clean.records[pid]["runs"])), pid


BAD_MODEL_HEIGHT = '''
name = "bad"
units = { length = "m", force = "kN", time = "s" }
[[story]]
mass = 100.0
stiffness = 1e4
height = 0.0
[[damper]]
mass = 1.0
stiffness = 10.0
'''


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    study = _study(tmp_path)
    suite = _suite(tmp_path, n=1)
    cases = []
    p = tmp_path / "missing.toml"
    p.write_text('[[record]]\nfile = "rec/nope.AT2"\n')
    cases.append((["--suite", str(p)], [str(p), "record[1].file", "file not found"]))
    (tmp_path / "badrec").mkdir()
    (tmp_path / "badrec" / "bad.AT2").write_text("a\nb\nc\nNPTS= 9, DT= 0.01\n0.1 0.2 x\n")
    p = tmp_path / "malformed.toml"
    p.write_text('[[record]]\nfile = "badrec/bad.AT2"\n')
    cases.append((["--suite", str(p)], [str(p), "record[1].file", "cannot read 'x'"]))
    p = tmp_path / "malformed_dir.toml"
    p.write_text('directory = "badrec"\n')
    cases.append((["--suite", str(p)], [f"{p}: directory: record", "bad.AT2", "line 5"]))
    cases.append((["--suite", str(suite), "--criteria", "J1,J42"],
                  ["--criteria[2]", "unknown criterion 'J42'"]))
    cases.append((["--suite", str(suite), "--scales", "1,-2"], ["--scales[2]", "positive"]))
    for args, parts in cases:
        assert main(["evaluate", str(study), *args, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and all(x in err for x in parts), err
    s2 = _study(tmp_path, extra='criteria = ["J1", "JX"]', name="s2.toml")
    assert main(["evaluate", str(s2), "--suite", str(suite)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{s2}: criteria[2]: unknown criterion 'JX'" in err and "\n" not in err
    s3 = _study(tmp_path, extra='baseline = "nobody"', name="s3.toml")
    assert main(["evaluate", str(s3), "--suite", str(suite)]) == 2
    assert f"{s3}: baseline: no controller named 'nobody'" in capsys.readouterr().err
    model = tmp_path / "m.toml"
    model.write_text(BAD_MODEL_HEIGHT)
    s4 = tmp_path / "s4.toml"
    s4.write_text(f'model = "{model}"\nduration = 1.0\ndt = 0.01\n'
                  '[[excitation]]\nkind = "ground"\nrecord = "elcentro"\n'
                  '[[controller]]\nname = "p"\nkind = "passive"\n')
    assert main(["evaluate", str(s4), "--suite", str(suite)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{model}: story[1].height: must be positive" in err and "\n" not in err


def test_spectrum_cli(tmp_path, capsys):
    out = tmp_path / "sp"
    assert main(["spectrum", "elcentro", "--sds", "1.0", "--sd1", "0.6", "--json",
                 "--out", str(out), "--periods", "0.1,4,20"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["period"]) == 20 and res["target"]["psa"][0] > 0
    ref = rt.response_spectrum(load_record("elcentro"), res["period"]).psa
    np.testing.assert_allclose(res["median"]["psa"], ref, rtol=1e-12)
    assert (out / "spectrum.png").is_file()
    assert main(["spectrum", "nothing-here.AT2"]) == 2
    assert "no such suite" in capsys.readouterr().err
    assert main(["spectrum", "elcentro", "--sds", "1.0"]) == 2
    assert "--sds" in capsys.readouterr().err


def test_wind_study_evaluates_its_own_excitation_with_the_wind_set(tmp_path, capsys):
    study = ROOT / "studies" / "ex4_1_wind.toml"
    text = study.read_text().replace('model = "../models/', f'model = "{MODELS_DIR}/')
    p = tmp_path / "w.toml"
    p.write_text(text.replace("duration = 100.0", "duration = 20.0"))
    rc = main(["evaluate", str(p), "--json", "--no-plots", "--out", str(tmp_path / "o"),
               "--scales", "1,2"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert "W1" in res["criteria"] and res["suite"] is None
    p_runs = [r for r in res["runs"] if r["controller"] == "P"]
    assert [r["record"] for r in p_runs] == ["study", "study"]
    # a linear model: doubling the wind changes no ratio
    assert p_runs[0]["criteria"]["W1"] == pytest.approx(p_runs[1]["criteria"]["W1"], rel=1e-9)


def test_on_a_dask_cluster_equals_in_process(tmp_path):
    distributed = pytest.importorskip("distributed")
    study = _study(tmp_path)
    suite = _suite(tmp_path, "scales = [0.5, 1.0]\n", n=2)
    _, local = run_evaluation(study, suite)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=40) as cluster:
        _, remote = run_evaluation(study, suite, out=tmp_path / "dask",
                                   scheduler=cluster.scheduler_address)
    assert sorted(remote.records) == sorted(local.records) == [0, 1, 2, 3]
    for pid, rec_ in local.records.items():
        assert remote.records[pid]["runs"] == json.loads(json.dumps(rec_["runs"]))


@pytest.mark.parametrize("argv", [["--help"], ["evaluate", "--help"], ["spectrum", "--help"]])
def test_help_texts(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    assert "usage: reatool" in capsys.readouterr().out


def test_a_different_evaluation_into_a_used_directory_needs_overwrite(tmp_path, capsys):
    """As for sweeps: a directory holding another evaluation (other scales) is refused
    with one line (exit 2) and kept; --overwrite replaces it; the lock is released."""
    study = _study(tmp_path)
    suite = _suite(tmp_path, n=2, seconds=2.0)
    out = tmp_path / "out"
    base = ["evaluate", str(study), "--suite", str(suite), "--out", str(out), "--no-plots"]
    assert main(base + ["--scales", "1"]) == 0
    before = (out / "evaluation.csv").read_text()
    capsys.readouterr()
    assert main(base + ["--scales", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--overwrite" in err[0] and "evaluation" in err[0]
    assert (out / "evaluation.csv").read_text() == before
    assert not (out / ".reatool.lock").exists()
    assert main(base + ["--scales", "0.5", "--overwrite"]) == 0
    assert ",0.5," in (out / "evaluation.csv").read_text()


def test_relative_suite_of_a_study_loaded_by_a_relative_path(tmp_path, monkeypatch):
    # studies/x.toml with suite = "suites/s.toml": resolved against the study's directory
    # once (it was resolved twice when the study's own path was relative)
    sub = tmp_path / "studies"
    (sub / "suites").mkdir(parents=True)
    elcentro_windows(sub / "suites" / "rec", 2, 4.0)
    (sub / "suites" / "s.toml").write_text('directory = "rec"\n')
    study = _study(sub, extra='suite = "suites/s.toml"')
    monkeypatch.chdir(tmp_path)
    setup = prepare_evaluation(Path("studies") / study.name)
    assert setup.records == ["R0", "R1"]
    assert setup.records == [r.name for r in rt.load_suite(sub / "suites" / "s.toml").records]


def test_uncontrolled_baseline_and_structure_weight_by_hand(tmp_path):
    """baseline = "uncontrolled" divides by the building without its damper (Ohtori et al.
    2004's normalisation) and weight = "structure" takes W without the damper's mass: J1,
    J2, J11, J12, J13 of LQ against the bare SDOF's response computed here (scipy lsim of
    m x'' + c x' + k x = -m a_g, the record's samples joined by straight lines)."""
    study = _study(tmp_path, extra='baseline = "uncontrolled"\nweight = "structure"\n'
                   'criteria = ["J1", "J2", "J11", "J12", "J13"]')
    suite = tmp_path / "one.toml"
    suite.write_text('max_duration = "4 s"\n[[record]]\nname = "elcentro"\n')
    setup, store = run_evaluation(study, suite)
    assert setup.baseline == "uncontrolled" and setup.uncontrolled_baseline
    assert setup.controllers == ["uncontrolled", "P", "LQ"] and setup.weight == "structure"
    got = {r["controller"]: r for r in store.records[0]["runs"]}
    assert all(r["status"] == "ok" for r in got.values())
    assert got["uncontrolled"]["criteria"]["J1"] == 1.0
    # by hand: the bare story (SI) under the record, 5 s (4 s record + 1 s tail)
    st = load_study(study)
    story = st.model.stories[0]
    m, c, k = story.mass, story.damping, story.stiffness
    rec = load_record("elcentro").truncated(4.0)
    t = np.arange(500) * 0.01
    ag = np.interp(t, rec.time, rec.acc, right=0.0)
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [-k / m, -c / m]])
    _, y, _ = lsim((A, np.array([[0.0], [-1.0]]), C, np.zeros((3, 1))), ag, t)
    x_b, v_b, a_b = (np.abs(y[:, i]).max() for i in range(3))
    # the LQ run on the study's plant
    lq = st.controller("LQ")
    res = rt.simulate(st.plant, lq, [rec], duration=5.0, dt=0.01, sample_time=0.1,
                      nonlinear=False)
    out = {n: res.y[:, res.output_names.index(n)] for n in res.output_names}
    W = 9.80665 * m
    J = got["LQ"]["criteria"]
    assert J["J1"] == pytest.approx(np.abs(out["floor1.drift"]).max() / x_b, rel=1e-6)
    assert J["J2"] == pytest.approx(np.abs(out["floor1.acc"]).max() / a_b, rel=1e-6)
    assert J["J11"] == pytest.approx(np.abs(out["tmd.force"]).max() / W, rel=1e-9)
    assert J["J12"] == pytest.approx(np.abs(out["tmd.stroke"]).max() / x_b, rel=1e-6)
    assert J["J13"] == pytest.approx(np.maximum(out["tmd.power"], 0).max() / (v_b * W),
                                     rel=1e-6)
    # the passive-baseline default divides by the damper left in place instead
    default, store2 = run_evaluation(_study(tmp_path, extra='criteria = ["J1"]',
                                            name="d.toml"), suite)
    assert default.baseline == "passive" and default.weight == "total"
    j_default = {r["controller"]: r["criteria"] for r in store2.records[0]["runs"]}
    assert j_default["LQ"]["J1"] != pytest.approx(J["J1"], rel=1e-3)


def test_uncontrolled_baseline_refusals(tmp_path, capsys):
    suite = _suite(tmp_path, n=1)
    clash = _study(tmp_path, extra='baseline = "uncontrolled"', name="clash.toml",
                   more='[[controller]]\nname = "uncontrolled"\nkind = "passive"\n')
    with pytest.raises(rt.InputError, match="named 'uncontrolled'"):
        prepare_evaluation(clash, suite)
    bad = _study(tmp_path, extra='weight = "building"', name="w.toml")
    assert main(["evaluate", str(bad), "--suite", str(suite)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{bad}: weight: expected" in err and "\n" not in err


def test_shipped_evaluation_against_the_uncontrolled_building():
    """studies/eval_fixed8_uncontrolled.toml: the bare 8-story building is the baseline
    (every criterion 1 for it), the passive damper alone lowers the peak drift ratio, and
    J11 = max|f| / (g × the 8 stories' 345.6 t, the model file's masses) for LQ."""
    study = ROOT / "studies" / "eval_fixed8_uncontrolled.toml"
    setup, store = run_evaluation(study)
    assert setup.uncontrolled_baseline and setup.weight == "structure"
    (point,) = store.records.values()
    runs = {r["controller"]: r for r in point["runs"]}
    assert all(r["status"] == "ok" for r in runs.values())
    assert runs["uncontrolled"]["criteria"]["J1"] == 1.0
    assert runs["uncontrolled"]["responses"]["force_peak"] == 0.0
    assert runs["passive"]["criteria"]["J1"] < 1.0
    lq = runs["LQ"]
    W = 9.80665 * 8 * 345.6e3
    assert lq["criteria"]["J11"] == pytest.approx(lq["responses"]["force_peak"] / W,
                                                  rel=1e-12)
    assert lq["criteria"]["J1"] < runs["passive"]["criteria"]["J1"]
