"""Every command on random model and study files: success, or exit 1/2 with one line.

Hypothesis builds a model (one to three stories, optional Bouc–Wen, base isolation, zero
to two dampers with or without an actuator, random but positive numbers) and a study
around it (short runs, one or two excitations, controllers of most kinds with random
gains — some of them destabilising —, optionally a sweep, a [sensitivity] table, events,
limits), then mutates either file or neither (:func:`toml_fuzz.mutate`).  Every command
— ``check``, ``design``, ``run``, ``sweep``, ``sensitivity``, ``report`` (of the run's
and the sweep's directories) and ``size-storage`` — must return 0, or 1 / 2 with exactly
one line on stderr besides warnings, never raise (a traceback), and finish within
:data:`TIME_LIMIT`.

Cheap by default (a few dozen commands over :data:`N_CASES` cases); ``REATOOL_SLOW=1``
runs the long form.
"""

from __future__ import annotations

import faulthandler
import os
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from toml_fuzz import mutate, to_toml

from reatool.cli import main

LONG = os.environ.get("REATOOL_SLOW", "0") not in ("", "0")
N_CASES = 300 if LONG else 25
TIME_LIMIT = 90.0  # seconds per command (runs are a few seconds of simulated time)

POSITIVE = st.floats(0.05, 500.0, allow_nan=False, allow_infinity=False)
GAIN = st.one_of(st.floats(-200.0, 200.0, allow_nan=False), st.sampled_from([0.0, 15.0]))


@st.composite
def models(draw) -> dict:
    n_st = draw(st.integers(1, 3))
    doc: dict = {"name": "fuzzed building",
                 "units": draw(st.sampled_from([{"length": "in", "force": "kip", "time": "s"},
                                                {"length": "m", "force": "kN", "time": "s"}]))}
    if draw(st.booleans()):
        doc["base"] = {"mass": draw(POSITIVE), "damping": draw(POSITIVE) / 10,
                       "stiffness": draw(POSITIVE)}
    stories = []
    for i in range(n_st):
        s = {"name": f"floor{i + 1}", "mass": draw(POSITIVE), "damping": draw(POSITIVE) / 10,
             "stiffness": draw(POSITIVE)}
        if draw(st.booleans()):
            beta = draw(st.floats(0.0, 1.0))
            s["hysteresis"] = {"alpha": draw(st.floats(0.0, 1.0)), "A": 1.0, "beta": beta,
                               "gamma": draw(st.floats(0.05 - beta, 1.0)),
                               "n": draw(st.sampled_from([1, 2])),
                               "yield_displacement": draw(POSITIVE) / 100}
        stories.append(s)
    doc["story"] = stories
    dampers = []
    for j in range(draw(st.sampled_from([0, 1, 1, 2]))):
        d = {"name": f"tmd{j + 1}", "host": draw(st.sampled_from(
            [s["name"] for s in stories] + (["base"] if "base" in doc else []))),
             "mass": draw(POSITIVE) / 20, "damping": draw(POSITIVE) / 100,
             "stiffness": draw(POSITIVE) / 20}
        if draw(st.booleans()):
            d["actuator"] = {"inertia": "0.1 kg*m^2", "damping": "5.34e-4 N*m*s/rad",
                             "screw_pitch": "3.3 mm", "screw_efficiency": 1.0}
        dampers.append(d)
    if dampers:
        doc["damper"] = dampers
    return doc


def _states(model: dict) -> list[str]:
    masses = (["base"] if "base" in model else []) + [s["name"] for s in model["story"]] + [
        d["name"] for d in model.get("damper", [])]
    return [f"{m}.z" for m in masses] + [f"{m}.v" for m in masses]


@st.composite
def controllers(draw, model: dict) -> list[dict]:
    top = model["story"][-1]["name"]
    n = len(_states(model))
    pool = {
        "passive": lambda: {"kind": "passive"},
        "P": lambda: {"kind": "proportional", "output": f"{top}.disp", "gain": draw(GAIN)},
        "FF": lambda: {"kind": "feedforward", "gain": draw(st.floats(-1.0, 1.0))},
        "SF": lambda: {"kind": "state-feedback", "gain": [draw(GAIN) for _ in range(n)]},
        "LQ": lambda: {"kind": "lqr", "Q": [draw(POSITIVE) for _ in range(n)],
                       "R": draw(st.floats(1e-4, 10.0))},
        "SM": lambda: {"kind": "sliding", "method": "quadratic",
                       "Q": [draw(POSITIVE) for _ in range(n)]},
        "MPC": lambda: {"kind": "mpc", "horizon": draw(st.integers(1, 8)),
                        "Q": [draw(POSITIVE) for _ in range(n)], "R": 1.0,
                        "force_limit": draw(POSITIVE)},
        "NN": lambda: {"kind": "neural", "inputs": [f"{top}.disp"],
                       "learning_rate": draw(st.floats(0.0, 1e3))},
    }
    names = draw(st.lists(st.sampled_from(sorted(pool)), min_size=1, max_size=3,
                          unique=True))
    out = []
    for name in names:
        table = {"name": name, **pool[name]()}
        if name not in ("passive", "MPC") and draw(st.booleans()):
            table["force_limit"] = draw(POSITIVE)
        out.append(table)
    return out


@st.composite
def studies(draw, model: dict) -> dict:
    dt = draw(st.sampled_from([0.005, 0.01, 0.02]))
    k = draw(st.sampled_from([1, 2, 5, 10]))
    duration = dt * k * draw(st.integers(5, 100))
    doc: dict = {"model": "model.toml", "duration": duration, "dt": dt,
                 "sample_time": dt * k,
                 "hysteresis": draw(st.booleans()), "nonlinear": draw(st.booleans())}
    if draw(st.booleans()):
        doc["delay"] = dt * draw(st.integers(0, 3 * k))
    exc = []
    if draw(st.booleans()):
        exc.append({"kind": "wind", "amplitude": draw(POSITIVE) / 10, "frequency": "1 rad/s"})
    if draw(st.booleans()) or not exc:
        exc.append({"kind": "ground", "record": "elcentro",
                    "peak": draw(st.sampled_from(["0.1 g", "0.3 g", "3 g"]))})
    doc["excitation"] = exc
    ctrl = draw(controllers(model))
    doc["controller"] = ctrl
    first = model["story"][0]["name"]
    top = model["story"][-1]["name"]
    if draw(st.booleans()):
        path = draw(st.sampled_from([f"story.{first}.stiffness", "delay",
                                     f"controller.{ctrl[0]['name']}.force_limit"]))
        doc["sweep"] = [{"path": path, "values": [1.0 * dt * k, 2.0 * dt * k]
                         if path == "delay" else [draw(POSITIVE), draw(POSITIVE)]}]
    if draw(st.booleans()):
        doc["sensitivity"] = {"wrt": [f"story.{first}.stiffness"],
                              "metric": f"{top}.disp.rms"}
    return doc


def _command(argv: list, tmp: Path) -> int:
    """Run one command in-process: 0, or 1/2 with one line; no exception; in time."""
    faulthandler.dump_traceback_later(2 * TIME_LIMIT, exit=True, file=sys.__stderr__)
    start = time.perf_counter()
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    finally:
        faulthandler.cancel_dump_traceback_later()
    elapsed = time.perf_counter() - start
    assert elapsed < TIME_LIMIT, (argv, elapsed)
    return code


def _check(code, err: str, argv) -> None:
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code:
        lines = [ln for ln in err.strip().splitlines() if ": warning: " not in ln]
        assert len(lines) == 1, (argv, err)


@pytest.mark.slow
@settings(max_examples=N_CASES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_every_command_succeeds_or_fails_with_one_line(data, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("case")
    model = data.draw(models(), label="model")
    study = data.draw(studies(model), label="study")
    top = model["story"][-1]["name"]
    which = data.draw(st.sampled_from(["none", "model", "study"]), label="mutated")
    if which == "model":
        model = mutate(data, model, n_max=2)
    elif which == "study":
        keep = study.pop("model")
        study = mutate(data, study, n_max=2)
        study["model"] = keep
    (tmp / "model.toml").write_text(to_toml(model), encoding="utf-8")
    (tmp / "study.toml").write_text(to_toml(study), encoding="utf-8")
    plots = [] if data.draw(st.booleans(), label="plots") else ["--no-plots"]
    kind = data.draw(st.sampled_from(["lqr", "proportional", "feedforward", "sliding", "mpc"]),
                     label="design")
    design = {"lqr": ["--Q", "1", "--R", "0.1"],
              "proportional": ["--output", f"{top}.disp",
                               "--gain=-5"],
              "feedforward": ["--gain", "0.1"], "sliding": ["--method", "quadratic",
                                                           "--Q", "1"],
              "mpc": ["--Q", "1", "--R", "1", "--sample-time", "0.1", "--horizon", "5"]}[kind]
    commands = [
        ["check", tmp / "model.toml"],
        ["design", tmp / "model.toml", "--controller", kind, *design],
        ["run", tmp / "study.toml", "--out", tmp / "run", *plots],
        ["sweep", tmp / "study.toml", "--out", tmp / "sweep", "--no-plots"],
        ["sensitivity", tmp / "study.toml", "--no-plots", "--json"],
        ["report", tmp / "run"],
        ["report", tmp / "sweep"],
        ["size-storage", tmp / "study.toml", "--out", tmp / "sizing"],
    ]
    capsys.readouterr()
    for argv in commands:
        code = _command(argv, tmp)
        cap = capsys.readouterr()
        event(f"{argv[0]} -> {code}")
        _check(code, cap.err, argv)
