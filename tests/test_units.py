"""The quantity grammar at the unit boundary: what it reads (checked against pint directly,
in a registry of the test's own), what it refuses with one line, and that reading a unit
never evaluates arithmetic."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import pint
import pytest

from reatool.errors import InputError
from reatool.units import (
    MAX_EXPONENT,
    UnitSystem,
    angular_frequency_to_si,
    finite_number,
    is_unit_of,
    parse_quantity,
    quantity_to,
    to_si,
    unit_scale_of,
)

UREG = pint.UnitRegistry()  # the test's own registry: an independent conversion
G0 = 9.80665
KIP_IN = UnitSystem("in", "kip", "s")

# Every kind of quantity string the project's files, tests and README use.
ACCEPTED = [
    ("0.1 kg*m^2", "inertia", "0.1 kg*m**2"),
    ("5.34e-4 N*m*s/rad", "rotary_damping", "5.34e-4 N*m*s"),
    ("3.3 mm", "length", None),
    ("3.3e-3 m", "length", None),
    ("0.33 cm", "length", None),
    ("17.53 in/s^2", "acceleration", "17.53 in/s**2"),
    ("2.226 m/s^2", "acceleration", "2.226 m/s**2"),
    ("1 rad/s", "frequency", "1 /s"),
    ("15.6 rad/s", "frequency", "15.6 /s"),
    ("0.5 Hz", "frequency", None),
    ("9.75 kip", "force", None),
    ("44.482216 kN", "force", None),
    ("104 kip*s^2/in", "mass", "104 kip*s**2/in"),
    ("90 kN/m", "stiffness", None),
    ("2 kN*m", "torque", None),
    ("5.65 kN*m", "torque", None),
    ("8.2382 MJ", "energy", None),
    ("954.8924 kW", "power", None),
    ("10 ms", "time", None),
    ("0.5 min", "time", None),
    ("10s", "time", "10 s"),
    ("1 kN m", "torque", "1 kN*m"),
    ("1 kg·m²", "inertia", "1 kg*m**2"),
    ("1 N*m*s/rad", "rotary_damping", "1 N*m*s"),
    ("1 (kN*m)/s", "power", "1 kN*m/s"),
    ("1 m s^-2", "acceleration", "1 m/s**2"),
    ("1 m*s**(-2)", "acceleration", "1 m/s**2"),
    ("-5 kN", "force", None),
    ("+2.5e3 N", "force", "2500 N"),
    (".5 m", "length", "0.5 m"),
]


@pytest.mark.parametrize("text,kind,pint_text", ACCEPTED, ids=[a[0] for a in ACCEPTED])
def test_accepted_strings_match_pint(text, kind, pint_text):
    expected = UREG.Quantity(pint_text or text).to_base_units().magnitude
    assert to_si(text, kind, UnitSystem()) == pytest.approx(expected, rel=1e-14)
    # a unit system for bare numbers plays no part in a string with its own unit
    assert to_si(text, kind, KIP_IN) == pytest.approx(expected, rel=1e-14)


def test_g_is_standard_gravity_for_accelerations_and_degrees_are_angles():
    assert to_si("0.4 g", "acceleration", UnitSystem()) == pytest.approx(0.4 * G0, rel=1e-15)
    assert to_si("1 g", "acceleration", UnitSystem()) == pytest.approx(G0, rel=1e-15)
    assert unit_scale_of("g", "acceleration") == pytest.approx(G0, rel=1e-15)
    assert unit_scale_of("in/s^2", "acceleration") == pytest.approx(0.0254, rel=1e-15)
    assert to_si("90 deg", "dimensionless", UnitSystem()) == pytest.approx(math.pi / 2)
    assert to_si("45 °", "dimensionless", UnitSystem()) == pytest.approx(math.pi / 4)
    assert to_si("50 %", "dimensionless", UnitSystem()) == pytest.approx(0.5)
    assert to_si("0.5", "dimensionless", UnitSystem()) == 0.5


def test_electrical_units_and_hertz_as_cycles():
    assert quantity_to("50 uH", "H", what="an inductance") == pytest.approx(50e-6, rel=1e-15)
    assert quantity_to("20 mohm", "ohm", what="a resistance") == pytest.approx(0.02)
    assert quantity_to("10 A*h", "C", what="a charge") == pytest.approx(36000.0)
    assert quantity_to("0.24588 V*s/rad", "V*s", what="an emf constant") == pytest.approx(
        0.24588)
    assert angular_frequency_to_si("0.5 Hz", UnitSystem()) == pytest.approx(math.pi)
    assert angular_frequency_to_si("2 kHz", UnitSystem()) == pytest.approx(4000 * math.pi)
    assert angular_frequency_to_si("1 rad/s", UnitSystem()) == pytest.approx(1.0)
    assert angular_frequency_to_si(2.0, UnitSystem(time="min")) == pytest.approx(2.0 / 60)


def test_bare_numbers_in_the_file_units():
    assert to_si(104.0, "stiffness", KIP_IN) == pytest.approx(104.0 * 4448.2216152605 / 0.0254,
                                                              rel=1e-14)
    assert to_si(3, "length", KIP_IN) == pytest.approx(3 * 0.0254, rel=1e-15)


REFUSED = [
    ("10**10**10 kN/m", "stiffness", "not evaluated"),
    ("2*3 kN/m", "stiffness", "not evaluated"),
    ("1e3^2 kN/m", "stiffness", "not evaluated"),
    ("kN/m", "stiffness", "must start with a number"),
    ("inf kN/m", "stiffness", "must start with a number"),
    ("nan m", "length", "must start with a number"),
    ("1,5 m", "length", "unexpected ','"),
    ("1e400 kN/m", "stiffness", "too large"),
    ("1e308 kip", "force", "finite"),
    ("1 kg**99999999", "mass", f"at most {MAX_EXPONENT}"),
    ("1 m^13", "length", f"at most {MAX_EXPONENT}"),
    ("1 ((m^4)^4)", "length", "nested exponents multiply"),
    ("1 m^0.5", "length", "whole number"),
    ("1 " + "(" * 30 + "kg" + ")" * 30, "mass", "nest deeper"),
    ("1 (kg", "mass", "unbalanced"),
    ("1 kg)", "mass", "unexpected ')'"),
    ("1 kg*", "mass", "ends where a unit name is expected"),
    ("1 kg; import os", "mass", "unexpected ';'"),
    ("1 " + "m*" * 150 + "m", "length", "at most 200 characters"),
    ("1 blargh", "length", "not defined"),
    ("3 kg", "length", "wrong dimension"),
    ("3 rad", "mass", "has no unit"),
    ("3", "mass", "has no unit"),
    ("", "mass", "must start with a number"),
]


@pytest.mark.parametrize("text,kind,reason", REFUSED, ids=[r[0][:30] for r in REFUSED])
def test_refused_strings_one_line_and_fast(text, kind, reason):
    start = time.perf_counter()
    with pytest.raises(InputError) as info:
        to_si(text, kind, UnitSystem(), file="m.toml", key="story[1].x")
    assert time.perf_counter() - start < 1.0
    err = info.value
    assert (err.file, err.key) == ("m.toml", "story[1].x")
    assert reason in err.reason, str(err)
    assert "\n" not in str(err)


@pytest.mark.parametrize("value,reason", [
    (10**400, "401 digits is too large"), (-(10**400), "too large"),
    (float("nan"), "finite"), (float("inf"), "finite"), (True, "expected a number"),
    ("3", "expected a number"), ([1.0], "expected a number")])
def test_finite_number(value, reason):
    with pytest.raises(InputError) as info:
        finite_number(value, file="f.toml", key="k")
    assert reason in str(info.value) and "\n" not in str(info.value)
    assert finite_number(2**1000) == float(2**1000)


def test_bare_number_too_large_in_si():
    with pytest.raises(InputError, match="too large in SI"):
        to_si(1e306, "force", KIP_IN)


def test_unit_of_a_unit_system():
    assert is_unit_of("in", "length") and is_unit_of("kip", "force") and is_unit_of("s", "time")
    assert is_unit_of("kN", "force") and is_unit_of("ms", "time")
    for bad in ("2 in", "kN", "10**10**10 m", "blargh", "", "m^99", 3, None):
        assert not is_unit_of(bad, "length"), bad


def test_importing_the_units_does_not_build_pint(tmp_path):
    # a cold cache of pint's answers (a warm one spares pint altogether: next test)
    env = dict(os.environ, REATOOL_CACHE=str(tmp_path))
    code = ("import sys, reatool.units, reatool.model; "
            "print('pint' in sys.modules); reatool.units.to_si('1 mm', 'length', "
            "reatool.units.UnitSystem()); print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env=env)
    assert out.stdout.split() == ["False", "True"], out.stderr


def test_units_seen_before_need_no_pint_and_give_pints_numbers(tmp_path):
    """pint's answers are kept in the cache directory: a second process converts the
    same units without importing pint, to the same bits."""
    import pint

    env = dict(os.environ, REATOOL_CACHE=str(tmp_path))
    code = ("import sys, reatool.units as u; s = u.UnitSystem('in', 'kip', 's'); "
            "print(repr(s.scale('mass')), repr(u.to_si('5.34e-4 N*m*s/rad', "
            "'rotary_damping', s)), repr(u.angular_frequency_to_si('0.5 Hz', s)), "
            "u.is_unit_of('kN', 'force'), 'pint' in sys.modules)")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=60, env=env).stdout.split() for _ in range(2)]
    assert runs[0][-1] == "True" and runs[1][-1] == "False", runs
    assert runs[0][:-1] == runs[1][:-1]
    ureg = pint.UnitRegistry()
    assert float(runs[1][0]) == ureg.Quantity(1.0, "kip*s**2/in").to("kg").magnitude
    assert runs[1][3] == "True"


def test_parse_quantity_splits_without_evaluating():
    assert parse_quantity("3.3 mm") == (3.3, "mm")
    assert parse_quantity(" 5.34e-4 N*m*s/rad ") == (5.34e-4, "N*m*s/rad")
    assert parse_quantity("17.53 in/s^2") == (17.53, "in/s**2")
    assert parse_quantity("0.4 g", gravity_g=True) == (0.4, "g0")
    assert parse_quantity("0.4 g") == (0.4, "g")  # the gram, where no acceleration is meant
    assert parse_quantity("2 kg m^-2") == (2.0, "kg*m**(-2)")
    assert parse_quantity("0.5") == (0.5, "")
