"""Sweeps: grids, parameter paths, execution paths, failures, resumable results, CLI.

Numbers come from elsewhere: the seed's Table 4.1 (proportional K = 15) and Table 5.1
(LQR Q = diag(2000, 1, 1, 1), R = 0.1) for the SDOF + TMD under its wind; numpy's
logspace definition 10**exponent written out; model-parameter points against the same
study loaded from a hand-edited model file (the ordinary ``reatool run`` path, one
design per point) — the batched CasADi map must reproduce it.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from reatool.cli import main
from reatool.errors import InputError
from reatool.report.markdown import sweep_report
from reatool.report.sweep_plots import parameter_label
from reatool.study import load_study, run_study
from reatool.sweep import (
    apply_values,
    batchable,
    prepare_sweep,
    read_points,
    resolve_path,
    run_sweep,
    sweep_axes,
    sweep_points,
)

ROOT = Path(__file__).resolve().parent.parent
SDOF = ROOT / "models" / "sdof_tmd.toml"
IN = 0.0254

WIND = """
[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"
"""


def _study(tmp_path: Path, body: str, *, duration: float = 100.0, linear: bool = True,
           model: Path = SDOF, name: str = "s.toml") -> Path:
    head = (f'model = "{model}"\n'
            f'hysteresis = {"false" if linear else "true"}\n'
            f'nonlinear = {"false" if linear else "true"}\n'
            f"duration = {duration}\ndt = 0.01\nsample_time = 0.1\ndelay = 0.0\n")
    p = tmp_path / name
    p.write_text(head + WIND + body, encoding="utf-8")
    return p


P_CTRL = """
[[controller]]
name = "P"
kind = "proportional"
output = "floor1.disp"
gain = 15
"""

LQ_CTRL = """
[[controller]]
name = "LQ"
kind = "lqr"
Q = [1000, 1, 1, 1]
R = 0.1
"""


def _value(df, metric, controller=None, **params):
    sel = df["metric"] == metric
    if controller is not None:
        sel &= df["controller"] == controller
    for k, v in params.items():
        sel &= df[k.replace("__", ".")] == v
    vals = df.loc[sel, "value"].to_numpy(float)
    assert vals.size == 1, (metric, params, vals)
    return float(vals[0])


# --- grids ----------------------------------------------------------------------------

def test_linspace_logspace_grid_and_zip():
    raw = {"sweep": [{"path": "a", "logspace": [-3, 1, 5]},
                     {"path": "b", "linspace": [0.0, 1.0, 3]},
                     {"path": "c", "values": [7]}]}
    axes = sweep_axes(raw)
    np.testing.assert_allclose(axes[0].values, [1e-3, 1e-2, 1e-1, 1.0, 10.0], rtol=1e-14)
    assert axes[1].values == [0.0, 0.5, 1.0]
    pts = sweep_points(axes)
    assert len(pts) == 15
    assert pts[0] == {"a": 1e-3, "b": 0.0, "c": 7} and pts[1]["b"] == 0.5  # last fastest
    z = sweep_points(sweep_axes({"sweep": [{"path": "a", "values": [1, 2]},
                                           {"path": "b", "values": [3, 4]}]}), "zip")
    assert z == [{"a": 1, "b": 3}, {"a": 2, "b": 4}]
    with pytest.raises(InputError, match="one length"):
        sweep_points(sweep_axes({"sweep": [{"path": "a", "values": [1, 2]},
                                           {"path": "b", "values": [3]}]}), "zip")


@pytest.mark.parametrize("table, match", [
    ({"path": "a", "values": []}, "empty value list"),
    ({"path": "a"}, "exactly one of"),
    ({"path": "a", "values": [1], "linspace": [0, 1, 2]}, "exactly one of"),
    ({"values": [1]}, "path"),
    ({"path": "a", "linspace": [0, 1]}, r"\[a, b, n\]"),
    ({"path": "a", "values": [1], "step": 2}, "unknown key"),
])
def test_bad_sweep_tables(table, match):
    with pytest.raises(InputError, match=match) as exc:
        sweep_axes({"sweep": [table]}, "study.toml")
    assert "\n" not in str(exc.value) and "study.toml" in str(exc.value)


def test_unknown_path_lists_the_valid_ones_on_one_line(tmp_path):
    p = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "damper.tmd.mas"\nvalues = [1]\n')
    with pytest.raises(InputError) as exc:
        prepare_sweep(p)
    msg = str(exc.value)
    assert "\n" not in msg and "damper.tmd.mas" in msg and "sweep[1].path" in msg
    for valid in ("controller.P.gain", "controller.P.force_limit", "delay", "sample_time",
                  "story.floor1.stiffness", "damper.tmd.mass"):
        assert valid in msg
    # the same through the CLI: exit 2, one line on stderr
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2


def test_weight_entries_by_state_name_in_every_form():
    states = ["floor1.z", "tmd.z", "floor1.v", "tmd.v"]
    model = {"story": [{"name": "floor1", "mass": 1.0}], "damper": [{"name": "tmd",
                                                                     "mass": 1.0}]}
    for Q, want in ((5.0, [2000, 5.0, 5.0, 5.0]),
                    ([1, 2, 3, 4], [2000, 2, 3, 4]),
                    ({"default": 1, "tmd.v": 9}, {"default": 1, "tmd.v": 9,
                                                  "floor1.z": 2000}),
                    ([[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 4]], None)):
        study = {"controller": [{"name": "LQ", "kind": "lqr", "Q": Q, "R": 0.1}]}
        pp = resolve_path("controller.LQ.Q.floor1.z", study, model, states, ["tmd.force"])
        s, _ = apply_values(study, model, [(pp, 2000)], states, ["tmd.force"])
        got = s["controller"][0]["Q"]
        if want is None:
            assert got[0][0] == 2000 and got[1][1] == 2
        else:
            assert got == want
        assert study["controller"][0]["Q"] == Q  # the nominal study is not touched
    # model parameters by story index or name
    pp1 = resolve_path("story.1.mass", {"controller": []}, model, states, [])
    pp2 = resolve_path("story.floor1.mass", {"controller": []}, model, states, [])
    assert pp1.location == pp2.location


# --- execution ------------------------------------------------------------------------

def test_gain_sweep_reproduces_seed_table_4_1_and_the_gain_trend(tmp_path):
    """Seed Table 4.1 (K = 15) and its Figs. 4.9-4.11 text: the peak displacement barely
    falls above K = 7 and rises again beyond K = 50; the peak force grows with K."""
    p = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\n'
               'values = [2, 7, 15, 50, 100]\n')
    df = run_sweep(p)
    assert set(df["status"]) == {"ok"}
    g = "controller__P__gain"
    assert _value(df, "floor1.disp.peak", **{g: 15}) / IN == pytest.approx(0.9765, rel=1e-3)
    assert _value(df, "floor1.disp.rms", **{g: 15}) / IN == pytest.approx(0.3342, rel=1e-3)
    assert _value(df, "tmd.stroke.peak", **{g: 15}) / IN == pytest.approx(26.04, rel=2e-3)
    assert _value(df, "tmd.stroke.rms", **{g: 15}) / IN == pytest.approx(11.58, rel=2e-3)
    disp = [_value(df, "floor1.disp.peak", **{g: k}) for k in (2, 7, 15, 50, 100)]
    force = [_value(df, "tmd.force.peak", **{g: k}) for k in (2, 7, 15, 50, 100)]
    assert disp[0] > 1.5 * disp[1]                  # large gain in reduction up to K = 7
    assert abs(disp[2] - disp[1]) < 0.1 * disp[1]   # little beyond
    assert disp[4] > disp[3]                        # rises again past K = 50
    assert np.all(np.diff(force) > 0)


def test_lqr_weight_sweep_redesigns_and_reproduces_table_5_1(tmp_path):
    """Q11 by state name: 2000 on top of Q = [1000, 1, 1, 1] is the seed's Ex. 5.1 design."""
    p = _study(tmp_path, P_CTRL + LQ_CTRL + '[[sweep]]\npath = "controller.LQ.Q.floor1.z"\n'
               'values = [2000]\n[[sweep]]\npath = "controller.LQ.R"\nvalues = [0.1, 1.0]\n')
    df = run_sweep(p)
    assert set(df["controller"]) == {"LQ"}          # only the swept controller is run
    kw = {"controller__LQ__Q__floor1__z": 2000, "controller__LQ__R": 0.1}
    assert _value(df, "floor1.disp.peak", **kw) / IN == pytest.approx(0.9148, rel=1e-3)
    assert _value(df, "floor1.disp.rms", **kw) / IN == pytest.approx(0.4801, rel=1e-3)
    assert _value(df, "tmd.stroke.peak", **kw) / IN == pytest.approx(20.86, rel=2e-3)
    # a larger input weight: less force, more displacement
    kw1 = dict(kw, controller__LQ__R=1.0)
    assert _value(df, "tmd.force.peak", **kw1) < _value(df, "tmd.force.peak", **kw)
    assert _value(df, "floor1.disp.peak", **kw1) > _value(df, "floor1.disp.peak", **kw)


def test_model_sweep_batched_matches_the_study_loaded_from_an_edited_model(tmp_path):
    """Damper mass on the nonlinear (Bouc-Wen) SDOF: passive and P run as one mapped
    Function, LQ is redesigned; each point against run_study of a hand-edited model."""
    body = ('[[controller]]\nname = "passive"\nkind = "passive"\n' + P_CTRL + LQ_CTRL +
            '[[sweep]]\npath = "damper.tmd.mass"\nvalues = [1.04, 4.16]\n')
    p = _study(tmp_path, body, duration=20.0, linear=False)
    study = load_study(p)
    setup = prepare_sweep(study)
    assert batchable(setup, study, "passive")[0] and batchable(setup, study, "P")[0]
    assert not batchable(setup, study, "LQ")[0]
    df = run_sweep(study, workers=2)
    text = SDOF.read_text(encoding="utf-8")
    assert "mass = 2.08\n" in text
    for m in (1.04, 4.16):
        mp = tmp_path / f"m{m}.toml"
        mp.write_text(text.replace("mass = 2.08\n", f"mass = {m}\n"), encoding="utf-8")
        ref = run_study(load_study(_study(tmp_path, body.split("[[sweep]]")[0], duration=20.0,
                                          linear=False, model=mp, name=f"r{m}.toml")))
        for r in ref:
            for metric in ("floor1.disp.peak", "floor1.drift.rms", "tmd.stroke.peak",
                           "tmd.force.peak", "energy.drawn"):
                want = r.metrics.value(metric)
                got = _value(df, metric, r.name, damper__tmd__mass=m)
                assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (r.name, metric)
    # the mass matters (a detuned damper does worse than the seed's 2.08)
    assert (_value(df, "floor1.disp.peak", "passive", damper__tmd__mass=1.04)
            != _value(df, "floor1.disp.peak", "passive", damper__tmd__mass=4.16))



def test_a_resumed_batched_sweep_gives_the_same_bits(tmp_path):
    """A model sweep's points run as the columns of one batch; a resumed sweep's batch
    holds fewer points, and each point's numbers must not depend on that (the engine is
    chosen for the whole sweep: the Bouc-Wen SDOF runs compiled for eight points and would
    run on CasADi's virtual machine for four, equal only to ~1e-15)."""
    body = ('[[controller]]\nname = "passive"\nkind = "passive"\n'
            '[[sweep]]\npath = "damper.tmd.mass"\n'
            'values = [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5]\n')
    p = _study(tmp_path, body, duration=20.0, linear=False)
    out = tmp_path / "out"
    full = run_sweep(p, out=out)
    lines = (out / "points.jsonl").read_text().splitlines(keepends=True)
    assert len(lines) == 8
    (out / "points.jsonl").write_text("".join(lines[:4]))
    computed = []
    df = run_sweep(p, out=out, resume=True, on_point=lambda r: computed.append(r["point"]))
    assert sorted(computed) == [4, 5, 6, 7]
    a = full.set_index(["point", "metric"])["value"]
    b = df.set_index(["point", "metric"])["value"]
    np.testing.assert_array_equal(b.loc[a.index].to_numpy(), a.to_numpy())

def test_failing_points_are_recorded_and_the_others_go_on(tmp_path):
    """A negative mass (invalid model) and a destabilising gain (below the critical
    gain -2.54 of seed Ex. 4.1) fail with their reasons; the other point runs."""
    p = _study(tmp_path, '[[controller]]\nname = "passive"\nkind = "passive"\n' + P_CTRL +
               '[[sweep]]\npath = "damper.tmd.mass"\nvalues = [-1.0, 2.08]\n', duration=10)
    df = run_sweep(p)
    bad = df[df["damper.tmd.mass"] == -1.0]
    assert set(bad["status"]) == {"failed"} and set(bad["controller"]) == {"passive", "P"}
    assert bad["reason"].str.contains("mass").all()
    assert set(df[df["damper.tmd.mass"] == 2.08]["status"]) == {"ok"}
    p2 = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\n'
                'values = [-1000, 15]\n', duration=20, name="g.toml")
    df2 = run_sweep(p2)
    bad = df2[df2["controller.P.gain"] == -1000]
    assert list(bad["status"]) == ["failed"] and "diverged" in bad["reason"].iloc[0]
    assert _value(df2, "floor1.disp.peak", controller__P__gain=15) > 0


def test_interrupted_sweep_resumes_without_losing_or_duplicating_rows(tmp_path):
    p = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\n'
               'values = [5, 10, 15, 20]\n', duration=10)
    out = tmp_path / "out"
    full = run_sweep(p, out=out)
    n_rows = len(full)
    # cut the files as a kill would: two complete points, a half-written line, and
    # orphan CSV rows of a point whose record never made it
    lines = (out / "points.jsonl").read_text().splitlines(keepends=True)
    (out / "points.jsonl").write_text("".join(lines[:2]) + lines[2][:40])
    with open(out / "results.csv", "a") as fh:
        fh.write("3,20,P,floor1.disp.peak,0.1,ok,\n")
    computed = []
    df = run_sweep(p, out=out, resume=True, on_point=lambda r: computed.append(r["point"]))
    assert sorted(computed) == [2, 3]
    assert len(df) == n_rows
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    keys = [(r["point"], r["controller"], r["metric"]) for r in rows]
    assert len(keys) == len(set(keys)) == n_rows
    a = full.set_index(["point", "metric"])["value"]
    b = df.set_index(["point", "metric"])["value"]
    np.testing.assert_allclose(b.loc[a.index].to_numpy(), a.to_numpy(), rtol=0, atol=0)
    assert sorted(read_points(out / "points.jsonl")) == [0, 1, 2, 3]
    # nothing left: a second resume computes nothing
    again = []
    run_sweep(p, out=out, resume=True, on_point=lambda r: again.append(r))
    assert again == []
    # another sweep in the same directory is refused on resume
    p3 = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\n'
                'values = [1]\n', duration=10, name="other.toml")
    with pytest.raises(InputError, match="different sweep"):
        run_sweep(p3, out=out, resume=True)
    # the same paths and values on an edited study are refused too (stale results)
    p4 = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\n'
                'values = [5, 10, 15, 20]\n', duration=20)
    assert p4 == p
    with pytest.raises(InputError, match="different study or model"):
        run_sweep(p4, out=out, resume=True)


def test_cli_json_pool_plots_and_report(tmp_path, capsys):
    p = _study(tmp_path, '[[controller]]\nname = "passive"\nkind = "passive"\n' + P_CTRL +
               '[[sweep]]\npath = "controller.P.gain"\nvalues = [1, 10, 100]\n'
               '[[sweep]]\npath = "delay"\nvalues = [0.0, 0.05]\n', duration=10)
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out), "--workers", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    pts = data["points"]
    assert len(pts) == 6 and all(pt["status"] == "ok" for pt in pts)
    assert pts[1]["params"] == {"controller.P.gain": 1, "delay": 0.05}
    run = pts[0]["runs"][0]
    assert set(run) >= {"controller", "metrics", "energy", "energy_balance_residual"}
    assert [r["controller"] for r in pts[0]["runs"]] == ["passive", "P"]
    # the delay is applied: gain 100 with and without a delay differ
    peak = {(pt["params"]["controller.P.gain"], pt["params"]["delay"]):
            pt["runs"][1]["metrics"]["floor1.disp"]["peak"] for pt in pts}
    assert peak[(100, 0.0)] != peak[(100, 0.05)]
    for f in ("sweep_controller_P_gain.png", "sweep_delay.png", "tradeoff_drift_force.png",
              "tradeoff_energy_stroke.png"):
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "![sweep controller P gain](sweep_controller_P_gain.png)" in md
    assert "| point | controller.P.gain | delay | controller |" in md
    assert "floor1.disp.peak [in]" in md
    assert "| `controller.P.gain` | kip/in | 1, 10, 100 |" in md and "| `delay` | s |" in md


def test_report_of_a_run_directory_and_bad_directory(tmp_path, capsys):
    p = _study(tmp_path, P_CTRL, duration=10)
    out = tmp_path / "run"
    assert main(["run", str(p), "--out", str(out)]) == 0
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "| floor1.disp.peak | in |" in md and "![displacement](displacement.png)" in md
    capsys.readouterr()
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "neither a sweep" in err


def test_log_axes_when_values_span_decades():
    from reatool.report.sweep_plots import spans_decades

    assert spans_decades([1, 10, 100]) and not spans_decades([1, 10, 99])
    assert not spans_decades([0, 10, 1000]) and not spans_decades([-1, 100])
    assert spans_decades([0, 10, 1000], zeros=True)  # a passive damper's zero force
    assert not spans_decades([-5, 10, 1000], zeros=True)


def test_progress_bar_shows_points_and_time_left(tmp_path, capsys, monkeypatch):
    p = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\n'
               'values = [5, 15]\n', duration=5)
    monkeypatch.setenv("REATOOL_PROGRESS_INTERVAL", "0")  # not a terminal: every line
    run_sweep(p, progress=True)
    err = capsys.readouterr().err
    assert "1/2 points" in err and "2/2 points" in err and "0:00 left" in err
    run_sweep(p)  # progress off in the tests (conftest): nothing on stderr
    assert capsys.readouterr().err == ""


def test_force_limit_sweep_saturates_at_each_limit(tmp_path):
    """controller.LQ.force_limit (a key the table does not hold yet): the peak force of
    the saturated LQR equals each limit (kip), which is below the unlimited 37.3 kip."""
    p = _study(tmp_path, LQ_CTRL + '[[sweep]]\npath = "controller.LQ.force_limit"\n'
               'values = [10, 20]\n', duration=30)
    df = run_sweep(p)
    kip = 4448.2216152605
    for lim in (10, 20):
        got = _value(df, "tmd.force.peak", controller__LQ__force_limit=lim)
        assert got == pytest.approx(lim * kip, rel=1e-9)


try:
    from hypothesis import given, settings
    from hypothesis import strategies as hs
except ImportError:  # pragma: no cover
    given = None

if given is not None:
    @settings(max_examples=30, deadline=None)
    @given(hs.lists(hs.integers(1, 4), min_size=1, max_size=3))
    def test_grid_has_every_combination_once(sizes):
        raw = {"sweep": [{"path": f"p{i}", "values": list(range(n))}
                         for i, n in enumerate(sizes)]}
        pts = sweep_points(sweep_axes(raw))
        assert len(pts) == int(np.prod(sizes))
        assert len({tuple(sorted(p.items())) for p in pts}) == len(pts)


def test_state_weight_labels_take_the_state_unit(tmp_path):
    """An LQ weight on a displacement is per length², on a velocity per velocity²
    (the SDOF model's file units: inches and inches per second)."""
    p = _study(tmp_path, LQ_CTRL + '[[sweep]]\npath = "controller.LQ.Q.floor1.z"\n'
               'values = [2000]\n[[sweep]]\npath = "controller.LQ.Q.tmd.v"\nvalues = [1]\n')
    study = load_study(p)
    labels = [parameter_label(pp, study) for pp in prepare_sweep(study).resolved()]
    assert labels == ["controller.LQ.Q.floor1.z [1/(in)^2 (LQ cost weight)]",
                      "controller.LQ.Q.tmd.v [1/(in/s)^2 (LQ cost weight)]"]
    # a plan model (SI file units): a rotation is an angle, a plan displacement a length
    lq = '[[controller]]\nname = "LQ"\nkind = "lqr"\nQ = 1\nR = 1e-12\n'
    p = _study(tmp_path, lq + '[[sweep]]\npath = "controller.LQ.Q.floor3.th"\nvalues = [2]\n'
               '[[sweep]]\npath = "controller.LQ.Q.floor3.ux"\nvalues = [2]\n'
               '[[sweep]]\npath = "controller.LQ.Q.floor3.vth"\nvalues = [2]\n',
               model=SDOF.parent / "plan8_ecc5_rea.toml", duration=10, name="plan.toml")
    study = load_study(p)
    labels = [parameter_label(pp, study) for pp in prepare_sweep(study).resolved()]
    assert labels == ["controller.LQ.Q.floor3.th [1/(rad)^2 (LQ cost weight)]",
                      "controller.LQ.Q.floor3.ux [1/(m)^2 (LQ cost weight)]",
                      "controller.LQ.Q.floor3.vth [1/(1/s)^2 (LQ cost weight)]"]


def test_report_without_the_study_shows_peaks_by_their_output_quantity(tmp_path):
    """The records' rows say what each metric is (its output's quantity and statistic):
    without the study file the report shows the displacement, stroke and force peaks
    and the energy drawn, with the stored values."""
    p = _study(tmp_path, P_CTRL + '[[sweep]]\npath = "controller.P.gain"\nvalues = [10]\n',
               duration=5.0)
    out = tmp_path / "out"
    df = run_sweep(p, out=out)
    rows = [json.loads(line) for line in (out / "points.jsonl").read_text().splitlines()]
    kinds = {r["metric"]: (r["output_quantity"], r["statistic"]) for r in rows[0]["rows"]}
    assert kinds["tmd.stroke.rms"] == ("stroke", "rms") and kinds["energy.drawn"] == ("", "")
    p.unlink()
    text = sweep_report(out)
    head = next(line for line in text.splitlines() if line.startswith("| point"))
    shown = [c.strip().split(" [")[0] for c in head.strip("|").split("|")][3:]
    assert shown == ["floor1.disp.peak", "tmd.stroke.peak", "tmd.force.peak", "energy.drawn"]
    row = next(line for line in text.splitlines() if line.startswith("| 0"))
    value = float(row.strip("|").split("|")[3])
    assert value == pytest.approx(_value(df, "floor1.disp.peak"), rel=1e-4)
