"""Hostile input to the model, study and record readers: one line, exit 2.

Every case is checked through the loader (an InputError naming the file, the key path and
the reason, on one line) and through the command line (``reatool check MODEL`` or
``reatool run STUDY``: exit status 2 and one line on stderr, no traceback); one case of
each kind also as a subprocess, under a time limit (a hang fails it).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import GOOD_MODEL, MODELS_DIR

from reatool.cli import main
from reatool.errors import InputError
from reatool.model import load_model, model_from_dict
from reatool.study import load_study, study_from_dict

BIG = "1" + "0" * 400  # an integer too large for a float
SDOF = str(MODELS_DIR / "sdof_tmd.toml")


@dataclass(frozen=True)
class Case:
    """A bad file: its text, the key path its error names (None: the file) and the reason."""

    id: str
    text: str
    key: str | None
    reason: str


def _model(old: str, new: str) -> str:
    assert old in GOOD_MODEL, old
    return GOOD_MODEL.replace(old, new, 1)


_UNITS = 'units = { length = "in", force = "kip", time = "s" }'
_HYST = "alpha = 0.1\nA = 1.0\nbeta = 0.18\ngamma = 0.18\nn = 2\nyield_displacement = 1.0"


def _hyst(**over) -> str:
    text = _HYST
    for k, v in over.items():
        line = next(ln for ln in _HYST.splitlines() if ln.startswith(f"{k} ="))
        text = text.replace(line, f"{k} = {v}")
    return _model(_HYST, text)


MODEL_CASES = [
    # 1. integers too large for a float
    Case("huge-mass", _model("mass = 104.0", f"mass = {BIG}"), "story[1].mass",
         "401 digits is too large"),
    Case("huge-negative-damping", _model("damping = 2.08", f"damping = -{BIG}"),
         "story[1].damping", "too large"),
    Case("huge-int-in-a-list", _model("mass = 104.0", f"mass = [1, {BIG}]"), "story[1].mass[2]",
         "too large"),
    Case("5000-digit-int", _model("mass = 104.0", "mass = " + "9" * 5000), None,
         "cannot read the file"),
    Case("huge-in-si", _model("mass = 104.0", "mass = 1e306"), "story[1].mass",
         "too large in SI"),
    Case("huge-string", _model("mass = 104.0", 'mass = "1e400 kg"'), "story[1].mass",
         "too large"),
    Case("huge-electrical", _model("screw_efficiency = 1.0", "screw_efficiency = 1.0\n"
                                   "[damper.actuator.machine]\nrated_power = \"5 kW\"\n"
                                   f"voltage = 500\nRs = {BIG}\nLs = \"50 uH\"\nKb = 0.24588"),
         "damper[1].actuator.machine.Rs", "too large"),
    # 2. nesting
    Case("deep-array", _model("mass = 104.0", "mass = " + "[" * 3000 + "1" + "]" * 3000),
         None, "nest too deeply"),
    Case("deep-inline-table", _model(_UNITS, "units = " + "{a = " * 3000 + "1" + "}" * 3000),
         None, "nest too deeply"),
    Case("moderately-deep-array", _model("mass = 104.0", "mass = " + "[" * 200 + "1" + "]" * 200),
         "story[1].mass", "nest deeper than 32"),
    # 3. unit strings are not evaluated
    Case("power-tower", _model("stiffness = 104.0", 'stiffness = "10**10**10 kN/m"'),
         "story[1].stiffness", "not evaluated"),
    Case("huge-exponent", _model("mass = 104.0", 'mass = "1 kg**99999999"'), "story[1].mass",
         "at most 12"),
    Case("units-power-tower", _model(_UNITS, 'units = { length = "10**10**10 m" }'),
         "units.length", "not a unit of length"),
    Case("units-unknown", _model(_UNITS, 'units = { force = "blargh" }'), "units.force",
         "not a unit of force"),
    Case("electrical-power-tower", _model("screw_efficiency = 1.0", "screw_efficiency = 1.0\n"
                                          "[damper.actuator.machine]\nrated_power = \"5 kW\"\n"
                                          "voltage = 500\nRs = 0.1\nLs = \"10**10**10 H\"\n"
                                          "Kb = 0.24588"),
         "damper[1].actuator.machine.Ls", "not evaluated"),
    # 4. a quantity string must start with a number
    Case("no-number", _model("stiffness = 104.0", 'stiffness = "kN/m"'), "story[1].stiffness",
         "must start with a number"),
    Case("pitch-without-number", _model('screw_pitch = "3.3 mm"', 'screw_pitch = "mm/rev"'),
         "damper[1].actuator.screw_pitch", "must start with a number"),
    # 5. Bouc–Wen outside its bounded region
    Case("bouc-wen-both-negative", _hyst(beta=-1, gamma=-1), "story[1].hysteresis",
         "beta + gamma must be positive"),
    Case("bouc-wen-sum-zero", _hyst(beta=0.1, gamma=-0.1), "story[1].hysteresis",
         "beta + gamma must be positive"),
    Case("bouc-wen-negative-beta", _hyst(beta=-0.1, gamma=0.5), "story[1].hysteresis.beta",
         "must not be negative"),
    Case("bouc-wen-A-zero", _hyst(A=0), "story[1].hysteresis.A", "positive"),
    Case("bouc-wen-n-below-1", _hyst(n=0.5), "story[1].hysteresis.n", "at least 1"),
    Case("bouc-wen-alpha", _hyst(alpha=1.5), "story[1].hysteresis.alpha", "[0, 1]"),
    Case("bouc-wen-yield", _hyst(yield_displacement=0), "story[1].hysteresis.yield_displacement",
         "positive"),
    # siblings: wrong types and non-finite values
    Case("string-for-table", _model("[story.hysteresis]\n", 'hysteresis = "x"\n[story.y]\n'),
         "story[1].hysteresis", "expected a table"),
    Case("list-for-number", _model("mass = 104.0", "mass = [104.0]"), "story[1].mass",
         "got list"),
    Case("nan", _model("mass = 104.0", "mass = nan"), "story[1].mass", "finite"),
    Case("inf-string", _model("mass = 104.0", 'mass = "inf kg"'), "story[1].mass",
         "must start with a number"),
    Case("date", _model("mass = 104.0", "mass = 1979-05-27"), "story[1].mass", "got date"),
    Case("units-a-string", _model(_UNITS, 'units = "SI"'), "units", "expected a table"),
]


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


def _check_error(err: InputError, path: Path, case: Case) -> None:
    assert err.file == str(path), str(err)
    assert err.key == case.key or (case.key is not None and (err.key or "").startswith(
        case.key)), str(err)
    assert case.reason in err.reason, str(err)
    _one_line(str(err))


@pytest.mark.parametrize("case", MODEL_CASES, ids=lambda c: c.id)
def test_bad_model_loader_and_check(case: Case, tmp_path: Path, capsys):
    path = tmp_path / f"{case.id}.toml"
    path.write_text(case.text, encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_model(path)
    _check_error(info.value, path, case)
    assert main(["check", str(path)]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    line = _one_line(cap.err)
    assert str(path) in line and case.reason in line
    if case.key is not None:
        assert f": {case.key}" in line


def test_deep_dict_given_to_model_from_dict():
    deep: object = 1.0
    for _ in range(5000):
        deep = {"a": deep}
    with pytest.raises(InputError, match="nest deeper than 32") as info:
        model_from_dict({"story": [{"mass": 1.0, "stiffness": 1.0, "x": deep}]}, "m.toml")
    assert info.value.key.startswith("story[1].x.a.a")
    deep = [1.0]
    for _ in range(5000):
        deep = [deep]
    with pytest.raises(InputError, match="nest deeper than 32"):
        study_from_dict({"model": SDOF, "duration": deep}, "s.toml")


# --- studies and records -------------------------------------------------------------------
STUDY = f"""\
model = "{SDOF}"
hysteresis = false
nonlinear = false
duration = 10.0
dt = 0.01
sample_time = 0.1
{{extra}}
[[excitation]]
{{excitation}}

[[controller]]
name = "passive"
kind = "passive"
"""
WIND = 'kind = "wind"\namplitude = 9.75\nfrequency = "1 rad/s"'


def _study(excitation: str = WIND, extra: str = "") -> str:
    return STUDY.format(excitation=excitation, extra=extra)


def _ground(**keys: str) -> str:
    return 'kind = "ground"\n' + "\n".join(f"{k} = {v}" for k, v in keys.items())


STUDY_CASES = [
    Case("huge-duration", _study().replace("duration = 10.0", f"duration = {BIG}"), "duration",
         "too large"),
    Case("huge-duration-float", _study().replace("duration = 10.0", "duration = 1e400"),
         "duration", "finite"),
    Case("huge-harmonic", _study(WIND + f"\nharmonics = [3, {BIG}]"), "excitation[1].harmonics[2]",
         "too large"),
    Case("frequency-power-tower", _study(WIND.replace('"1 rad/s"', '"10**10 Hz"')),
         "excitation[1].frequency", "not evaluated"),
    Case("huge-reference", _study() + f'[reference]\n[reference.passive]\n"floor1.disp.peak" = '
         f"{BIG}\n", "reference.passive.floor1.disp.peak", "too large"),
    Case("huge-synthetic-damping", _study('kind = "synthetic"\nground_frequency = "15.6 rad/s"\n'
                                          f'ground_damping = {BIG}\npeak = "0.3 g"'),
         "excitation[1].ground_damping", "too large"),
    Case("synthetic-intensity-power-tower",
         _study('kind = "synthetic"\nground_frequency = "15.6 rad/s"\nground_damping = 0.6\n'
                'intensity = "10**10**10 m^2/s^3"'), "excitation[1].intensity", "not evaluated"),
    Case("deep-units", _study(extra="display_units = " + "{a = " * 3000 + "1" + "}" * 3000),
         None, "nest too deeply"),
    Case("peak-without-number", _study(_ground(record='"elcentro"', peak='"g"')),
         "excitation[1].peak", "must start with a number"),
    # 6. record paths
    Case("record-directory", _study(_ground(record='"."')), "excitation[1].record",
         "is a directory"),
    Case("record-missing", _study(_ground(record='"nope.txt"', unit='"g"', record_dt="0.01")),
         "excitation[1].record", "file not found"),
    Case("record-missing-no-unit", _study(_ground(record='"nope.txt"')), "excitation[1].record",
         "file not found"),
    Case("record-empty", _study(_ground(record='"empty.txt"', unit='"g"', record_dt="0.01")),
         "excitation[1].record", "no values"),
    Case("record-not-numbers", _study(_ground(record='"words.txt"', unit='"g"',
                                              record_dt="0.01")),
         "excitation[1].record", "cannot read"),
    Case("record-dt-negative", _study(_ground(record='"one.txt"', unit='"g"',
                                              record_dt="-0.01")),
         "excitation[1].record_dt", "must be positive"),
    Case("record-dt-zero", _study(_ground(record='"one.txt"', unit='"g"', record_dt="0")),
         "excitation[1].record_dt", "must be positive"),
    Case("record-unit-power-tower", _study(_ground(record='"one.txt"', unit='"10**10 m/s^2"',
                                                   record_dt="0.01")),
         "excitation[1].unit", "unexpected"),
    Case("record-unit-unknown", _study(_ground(record='"one.txt"', unit='"blargh"',
                                               record_dt="0.01")),
         "excitation[1].unit", "not defined"),
    Case("model-is-a-directory", _study().replace(SDOF, "."), "model", "is a directory"),
    Case("model-tilde-user", _study().replace(SDOF, "~no_such_user_here/m.toml"), "model",
         "cannot expand"),
]


def _write_study(case: Case, tmp_path: Path) -> Path:
    (tmp_path / "empty.txt").write_text("", encoding="utf-8")
    (tmp_path / "words.txt").write_text("acceleration\n0.1\nnot a number\n", encoding="utf-8")
    (tmp_path / "one.txt").write_text("0.1\n0.2\n-0.1\n", encoding="utf-8")
    path = tmp_path / f"{case.id}.toml"
    path.write_text(case.text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case", STUDY_CASES, ids=lambda c: c.id)
def test_bad_study_loader_and_run(case: Case, tmp_path: Path, capsys):
    path = _write_study(case, tmp_path)
    with pytest.raises(InputError) as info:
        load_study(path)
    _check_error(info.value, path, case)
    assert main(["run", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    line = _one_line(cap.err)
    assert str(path) in line and case.reason in line
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(os.geteuid() == 0 if hasattr(os, "geteuid") else True,
                    reason="root reads files whatever their mode")
def test_unreadable_record(tmp_path: Path):
    case = Case("record-unreadable", _study(_ground(record='"one.txt"', unit='"g"',
                                                    record_dt="0.01")),
                "excitation[1].record", "permission denied")
    path = _write_study(case, tmp_path)
    (tmp_path / "one.txt").chmod(0)
    with pytest.raises(InputError) as info:
        load_study(path)
    _check_error(info.value, path, case)


# --- the command line as a subprocess, one case of each kind, under a time limit ----------
_SUBPROCESS = {
    "check": ["huge-mass", "deep-array", "power-tower", "no-number", "bouc-wen-both-negative"],
    "run": ["huge-duration", "record-directory"],
}


def test_bad_input_subprocesses(tmp_path: Path):
    """All at once (each a fresh interpreter), each within 60 s: no hang, no traceback."""
    procs = []
    by_id = {c.id: c for c in MODEL_CASES + STUDY_CASES}
    for command, ids in _SUBPROCESS.items():
        for cid in ids:
            case = by_id[cid]
            d = tmp_path / cid
            d.mkdir()
            path = _write_study(case, d)
            args = [str(path)] + (["--no-plots", "--out", str(d / "out")] if command == "run"
                                  else [])
            procs.append((case, path, subprocess.Popen(
                [sys.executable, "-m", "reatool.cli", command, *args],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    try:
        for case, path, proc in procs:
            out, err = proc.communicate(timeout=120)
            assert proc.returncode == 2, (case.id, err[-2000:])
            assert out == ""
            line = _one_line(err)
            assert path.name in line and case.reason in line, line
    finally:
        for _, _, proc in procs:
            if proc.poll() is None:
                proc.kill()


# --- 5. the Bouc–Wen region is where the hysteretic variable stays bounded ---------------
def _bouc_wen_peaks(params: np.ndarray, n_exp: float = 2.0) -> np.ndarray:
    """max |nu| under cycles of growing amplitude (z/Dy up to ~80), RK4 written here."""
    A, beta, gamma = params.T
    dt, T = 2e-3, 30.0

    def zdot(t):
        return 20.0 * np.cos(t) * (1.0 + t / 10.0)

    def f(t, nu):
        zd = zdot(t)
        a = np.abs(nu)
        return A * zd - beta * abs(zd) * a ** (n_exp - 1) * nu - gamma * zd * a**n_exp

    nu = np.zeros(len(params))
    peak = np.zeros(len(params))
    t = 0.0
    for _ in range(int(T / dt)):
        k1 = f(t, nu)
        k2 = f(t + dt / 2, nu + dt / 2 * k1)
        k3 = f(t + dt / 2, nu + dt / 2 * k2)
        k4 = f(t + dt, nu + dt * k3)
        nu = np.clip(nu + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), -1e6, 1e6)
        peak = np.maximum(peak, np.abs(nu))
        t += dt
    return peak


def test_bouc_wen_region_is_where_nu_stays_bounded(tmp_path: Path):
    grid = [(1.0, b, g) for b in (-0.1, 0.05, 0.18, 0.3) for g in (-0.3, -0.05, 0.18, 0.5)]
    accepted = []
    for A, b, g in grid:
        text = _hyst(A=A, beta=b, gamma=g)
        try:
            model_from_dict(tomllib.loads(text), "m.toml")
            accepted.append(True)
        except InputError as exc:
            assert "beta" in exc.reason
            accepted.append(False)
    peaks = _bouc_wen_peaks(np.array(grid))
    for (A, b, g), ok, peak in zip(grid, accepted, peaks, strict=True):
        if ok:  # below the ultimate value (A/(beta + gamma))^(1/n), up to the RK4 error
            assert peak <= (A / (b + g)) ** 0.5 * (1 + 1e-6), (b, g, peak)
        else:  # far beyond any ultimate value of the accepted sets (at most 3.2 here)
            assert peak > 20.0, (b, g, peak)
    # beta >= 0 and beta + gamma > 0: (0.05, 0.18), (0.05, 0.5), (0.18, -0.05), (0.18, 0.18),
    # (0.18, 0.5), (0.3, -0.05), (0.3, 0.18), (0.3, 0.5)
    assert sum(accepted) == 8


# --- 7. warnings: legitimate but certainly mistaken settings ------------------------------
@pytest.mark.parametrize("excitation,extra,key,reason", [
    (WIND + "\nstart = 20.0", "", "excitation[1].start", "the wind starts at 20 s"),
    (WIND + "\nstart = 10.0", "", "excitation[1].start", "never acts"),
    (WIND + "\nstop = -1.0", "", "excitation[1].stop", "before the run starts"),
    (_ground(record='"elcentro"', start="12.0"), "", "excitation[1].start",
     "the record starts at 12 s"),
    (_ground(record='"elcentro"', start="-100.0"), "", "excitation[1].start",
     "before the run starts"),
])
def test_warnings(excitation, extra, key, reason, tmp_path: Path):
    path = tmp_path / "s.toml"
    path.write_text(_study(excitation, extra), encoding="utf-8")
    (warning,) = load_study(path).warnings
    assert warning.startswith(f"{path}: {key}: ") and reason in warning, warning
    assert "\n" not in warning


@pytest.mark.parametrize("delay", ["10.0", "12.0"])
def test_a_delay_that_outlasts_the_run_is_refused(delay, tmp_path: Path):
    path = tmp_path / "s.toml"
    path.write_text(_study(WIND, f"delay = {delay}"), encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_study(path)
    assert str(info.value).startswith(f"{path}: delay: ") and "ever act" in info.value.reason


def test_no_warnings_for_ordinary_settings(tmp_path: Path):
    path = tmp_path / "s.toml"
    path.write_text(_study(WIND + "\nstart = 2.0\nstop = 8.0", "delay = 0.1"), encoding="utf-8")
    assert load_study(path).warnings == []
    path.write_text(_study(_ground(record='"elcentro"', start="-5.0")), encoding="utf-8")
    assert load_study(path).warnings == []


# --- siblings: the file itself, and keys that would break the one line --------------------
def test_a_directory_or_a_nul_path_is_one_line(tmp_path: Path, capsys):
    assert main(["check", str(tmp_path)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(tmp_path) in line and "is a directory" in line
    with pytest.raises(InputError, match="cannot read the file"):
        load_model(str(tmp_path / "a\0b.toml"))


def test_control_characters_in_keys_stay_on_one_line(tmp_path: Path, capsys):
    path = tmp_path / "m.toml"
    path.write_text('"bad\\nkey\\u0000" = 1\n' + GOOD_MODEL, encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_model(path)
    assert info.value.key == "bad\nkey\0"  # the key as written, escaped only when shown
    assert str(info.value) == f"{path}: bad\\nkey\\x00: unknown key"
    assert main(["check", str(path)]) == 2
    assert _one_line(capsys.readouterr().err).endswith("bad\\nkey\\x00: unknown key")
