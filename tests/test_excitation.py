"""Excitations: wind closed form, record readers against PEER/numpy, Kanai–Tajimi PSD."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy import signal

import reatool
from reatool.errors import InputError
from reatool.excitation import (
    GroundRecord,
    Wind,
    excitation_from_table,
    kanai_tajimi,
    load_record,
    read_at2,
    read_text,
)
from reatool.units import UnitSystem

G = 9.80665  # standard gravity, m/s^2 (by definition)
INCH = 0.0254  # m (by definition)
KIP = 4448.2216152605  # N (1000 lbf, by definition)
KIPS_IN = UnitSystem(length="in", force="kip", time="s")
SI = UnitSystem()
KEY = "excitation[1]"


def seed_wind(t, p=1.0, omega=1.0):
    """The seed's eq. 3.166, written out."""
    return p * (3 * np.sin(omega * t) + 7 * np.sin(2 * omega * t) + 5 * np.sin(3 * omega * t)
                + 4 * np.sin(4 * omega * t))


# --- wind ------------------------------------------------------------------------------------
def test_wind_matches_closed_form_at_random_times():
    wind = Wind.from_table({"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"},
                           KIPS_IN, "s.toml", KEY)
    t = np.random.default_rng(3).uniform(0, 100, 200)
    f = wind.force(t, 1)
    assert f.shape == (1, 200)
    np.testing.assert_allclose(f[0], seed_wind(t, 9.75 * KIP, 1.0), rtol=1e-12, atol=1e-9)


def test_wind_frequency_units():
    t = np.linspace(0, 10, 37)
    w_hz = Wind.from_table({"amplitude": 1.0, "frequency": "0.5 Hz"}, SI, "s.toml", KEY)
    np.testing.assert_allclose(w_hz.force(t, 1)[0], seed_wind(t, 1.0, np.pi), atol=1e-12)
    w_min = Wind.from_table({"amplitude": 1.0, "frequency": 2.0}, UnitSystem(time="min"),
                            "s.toml", KEY)
    np.testing.assert_allclose(w_min.frequency, 2.0 / 60.0, rtol=1e-14)


def test_wind_linear_profile_weights_i_over_n():
    wind = Wind(amplitude=43.37e3, frequency=1.0, profile="linear")
    t = np.random.default_rng(4).uniform(0, 20, 50)
    f = wind.force(t, 8)
    assert f.shape == (8, 50)
    for i in range(1, 9):
        np.testing.assert_allclose(f[i - 1], i / 8 * seed_wind(t, 43.37e3), rtol=1e-12,
                                   atol=1e-8)
    np.testing.assert_allclose(Wind(1.0, 1.0).force(t, 3), np.tile(seed_wind(t), (3, 1)),
                               atol=1e-12)
    explicit = Wind(1.0, 1.0, profile=[0.5, 0.0, 2.0]).force(t, 3)
    np.testing.assert_allclose(explicit, np.outer([0.5, 0.0, 2.0], seed_wind(t)), atol=1e-12)


@pytest.mark.parametrize("sym", [ca.SX, ca.MX])
def test_wind_symbolic_equals_numeric(sym):
    wind = Wind(amplitude=2.5, frequency=1.3, harmonics=(1.0, -2.0, 0.5), profile="linear",
                start=1.0, stop=7.0)
    t = sym.sym("t")
    fun = ca.Function("wind", [t], [wind.symbolic(t, 4)])
    times = np.concatenate([np.random.default_rng(5).uniform(-2, 10, 40), [1.0, 7.0]])
    got = np.hstack([np.array(fun(ti)) for ti in times])
    expected = np.outer(np.arange(1, 5) / 4,
                        2.5 * (np.sin(1.3 * times) - 2 * np.sin(2.6 * times)
                               + 0.5 * np.sin(3.9 * times)))
    expected[:, (times < 1.0) | (times >= 7.0)] = 0.0
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_wind_start_stop_window():
    wind = Wind.from_table({"amplitude": 1.0, "frequency": 1.0, "start": 2.0, "stop": "5 s"},
                           SI, "s.toml", KEY)
    t = np.array([0.0, 1.999, 2.0, 3.3, 4.999, 5.0, 8.0])
    expected = np.where((t >= 2.0) & (t < 5.0), seed_wind(t), 0.0)
    np.testing.assert_allclose(wind.force(t, 1)[0], expected, atol=1e-12)
    assert wind.force(t, 1)[0, 3] != 0.0
    only_start = Wind(1.0, 1.0, start=2.0).force(t, 1)[0]
    np.testing.assert_allclose(only_start, np.where(t >= 2.0, seed_wind(t), 0.0), atol=1e-12)


def test_wind_harmonic_terms_rebuild_the_force():
    wind = Wind(amplitude=3.0, frequency=0.7, profile=[1.0, 2.0])
    t = np.linspace(0, 30, 101)
    total = sum(np.outer(w, a * np.sin(om * t)) for w, om, a in wind.harmonic_terms(2))
    np.testing.assert_allclose(total, np.outer([1.0, 2.0], seed_wind(t, 3.0, 0.7)), atol=1e-12)
    omegas = [om for _, om, _ in wind.harmonic_terms(2)]
    np.testing.assert_allclose(omegas, [0.7, 1.4, 2.1, 2.8])


@pytest.mark.parametrize("table, bad_key", [
    ({"amplitude": 1.0, "frequency": 1.0, "gust": 2}, "gust"),
    ({"frequency": 1.0}, "amplitude"),
    ({"amplitude": 1.0}, "frequency"),
    ({"amplitude": "3 m", "frequency": 1.0}, "amplitude"),
    ({"amplitude": 1.0, "frequency": "1 m"}, "frequency"),
    ({"amplitude": 1.0, "frequency": -1.0}, "frequency"),
    ({"amplitude": 1.0, "frequency": 1.0, "harmonics": "3,7"}, "harmonics"),
    ({"amplitude": 1.0, "frequency": 1.0, "harmonics": []}, "harmonics"),
    ({"amplitude": 1.0, "frequency": 1.0, "profile": "parabolic"}, "profile"),
    ({"amplitude": 1.0, "frequency": 1.0, "start": 5.0, "stop": 2.0}, "stop"),
    ({"amplitude": 1.0, "frequency": 1.0, "start": "2 kg"}, "start"),
    ({"kind": "ground", "amplitude": 1.0, "frequency": 1.0}, "kind"),
])
def test_wind_bad_tables(table, bad_key):
    with pytest.raises(InputError) as info:
        Wind.from_table(table, SI, "study.toml", KEY)
    assert f"{KEY}.{bad_key}" in str(info.value)
    assert "study.toml" in str(info.value)
    assert "\n" not in str(info.value)


def test_wind_profile_length_must_match_levels():
    wind = Wind.from_table({"amplitude": 1.0, "frequency": 1.0, "profile": [1, 2, 3]}, SI,
                           "study.toml", KEY)
    assert wind.force(np.array([0.5]), 3).shape == (3, 1)
    with pytest.raises(InputError, match=r"excitation\[1\]\.profile"):
        wind.force(np.array([0.5]), 4)
    with pytest.raises(InputError, match=r"excitation\[1\]\.profile"):
        wind.harmonic_terms(2)


# --- records: AT2 ----------------------------------------------------------------------------
def test_embedded_elcentro_matches_provenance():
    rec = load_record("elcentro")
    assert rec.n == 5372
    assert rec.dt == pytest.approx(0.01, abs=1e-15)
    assert rec.peak / G == pytest.approx(0.2808, abs=5e-5)
    assert rec.peak_time == pytest.approx(2.18, abs=1e-9)
    assert "PEER" in rec.source


def test_read_at2_file_matches_embedded():
    shipped = read_at2(Path(reatool.__file__).parent / "data" / "elcentro_1940_ns.AT2")
    assert shipped.n == 5372
    np.testing.assert_array_equal(shipped.acc, load_record("ELCENTRO").acc)


def _write_at2(path, values, dt, old_header=False):
    lines = ["PEER NGA STRONG MOTION DATABASE RECORD", "Test event", "ACCELERATION IN G",
             f"{len(values)}   {dt:.4f}   NPTS, DT" if old_header else
             f"NPTS= {len(values):6d}, DT= {dt:.4f} SEC,"]
    body = np.array2string(np.asarray(values), separator=" ", threshold=10**6,
                           floatmode="unique", max_line_width=80)[1:-1]
    path.write_text("\n".join(lines) + "\n" + body + "\n")


@pytest.mark.parametrize("old_header", [False, True])
def test_read_at2_numpy_written(tmp_path, old_header):
    values = np.random.default_rng(6).normal(0, 0.1, 23)
    path = tmp_path / "rec.AT2"
    _write_at2(path, values, 0.005, old_header)
    rec = read_at2(path)
    assert rec.n == 23 and rec.dt == 0.005
    np.testing.assert_array_equal(rec.acc, values * G)


# --- records: text ---------------------------------------------------------------------------
def test_read_text_two_columns_in_g_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    t = 0.02 * np.arange(200)
    values = rng.normal(0, 0.2, 200)
    path = tmp_path / "rec.csv"
    np.savetxt(path, np.column_stack([t, values]), delimiter=",", header="time,acc_g",
               fmt="%.17g")
    rec = read_text(path, "g")
    assert rec.n == 200
    assert rec.dt == pytest.approx(0.02, rel=1e-12)
    assert rec.start == 0.0
    np.testing.assert_array_equal(rec.acc, values * G)


def test_read_text_one_column_in_inch_round_trip(tmp_path):
    values = np.random.default_rng(8).normal(0, 10.0, 150)
    path = tmp_path / "rec.txt"
    np.savetxt(path, values, fmt="%.17g", header="accelerations in in/s^2")
    rec = read_text(path, "in/s^2", record_dt=0.01)
    assert rec.dt == 0.01 and rec.n == 150
    np.testing.assert_allclose(rec.acc, values * INCH, rtol=1e-15, atol=0)


def test_read_text_separators_comments_header_and_units(tmp_path):
    path = tmp_path / "rec.dat"
    path.write_text("# a comment\nTime;Accel\n0.5; 1.0   # inline\n0.6;-2.0\n\n0.7 ; 4\n")
    rec = read_text(path, "cm/s^2")
    np.testing.assert_allclose(rec.acc, [0.01, -0.02, 0.04], rtol=1e-15)
    assert rec.start == 0.5 and rec.dt == pytest.approx(0.1)
    path.write_text("0 1\n0.1 1\n")
    assert read_text(path, "g").acc[0] == G
    assert read_text(path, "m/s^2").acc[0] == 1.0


@pytest.fixture
def text_files(tmp_path):
    files = {
        "empty.csv": "# only a comment\n",
        "nan.csv": "0,1\n0.01,nan\n0.02,3\n",
        "inf.csv": "0,1\n0.01,inf\n0.02,3\n",
        "decreasing.csv": "0,1\n0.02,2\n0.01,3\n",
        "repeated.csv": "0,1\n0.01,2\n0.01,3\n",
        "nonuniform.csv": "0,1\n0.01,2\n0.03,3\n0.04,1\n",
        "garbage.csv": "t,a\n0,1\nfoo,bar\n",
        "three.csv": "0,1,2\n0.01,2,3\n",
        "ragged.csv": "0,1\n0.01\n",
        "one_column.txt": "1\n2\n3\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return tmp_path


@pytest.mark.parametrize("table, bad_key", [
    ({"record": "missing.csv", "unit": "g"}, "record"),
    ({"record": "empty.csv", "unit": "g"}, "record"),
    ({"record": "nan.csv", "unit": "g"}, "record"),
    ({"record": "inf.csv", "unit": "g"}, "record"),
    ({"record": "decreasing.csv", "unit": "g"}, "record"),
    ({"record": "repeated.csv", "unit": "g"}, "record"),
    ({"record": "nonuniform.csv", "unit": "g"}, "record"),
    ({"record": "garbage.csv", "unit": "g"}, "record"),
    ({"record": "three.csv", "unit": "g"}, "record"),
    ({"record": "ragged.csv", "unit": "g"}, "record"),
    ({"record": "one_column.txt", "unit": "g"}, "record_dt"),
    ({"record": "one_column.txt", "unit": "m/s", "record_dt": 0.01}, "unit"),
    ({"record": "one_column.txt", "unit": "parsec", "record_dt": 0.01}, "unit"),
    ({"record": "one_column.txt", "record_dt": 0.01}, "unit"),
    ({"record": "one_column.txt", "unit": "g", "record_dt": "1 m"}, "record_dt"),
    ({"record": "one_column.txt", "unit": "g", "record_dt": -0.01}, "record_dt"),
    ({"record": "nonuniform.csv", "unit": 9.8}, "unit"),
    ({"record": "elcentro", "unit": "m/s^2"}, "unit"),
    ({"record": "elcentro", "record_dt": 0.01}, "record_dt"),
    ({"record": "elcentro", "peak": "3 m"}, "peak"),
    ({"record": "elcentro", "peak": -1.0}, "peak"),
    ({"record": "elcentro", "start": "1 kg"}, "start"),
    ({"record": "elcentro", "scale": 2.0}, "scale"),
    ({"unit": "g"}, "record"),
    ({"record": 3}, "record"),
    ({"record": "missing.AT2"}, "record"),
])
def test_ground_bad_inputs_name_the_key(text_files, table, bad_key):
    with pytest.raises(InputError) as info:
        GroundRecord.from_table({"kind": "ground", **table}, SI, "study.toml", KEY,
                                base_dir=text_files)
    message = str(info.value)
    assert message.startswith("study.toml: ")
    assert f"{KEY}.{bad_key}" in message
    assert "\n" not in message


def test_bad_at2_count(tmp_path):
    path = tmp_path / "short.AT2"
    _write_at2(path, np.ones(10), 0.01)
    path.write_text(path.read_text().replace("NPTS=     10", "NPTS=     12"))
    with pytest.raises(InputError, match="NPTS"):
        read_at2(path)
    with pytest.raises(InputError, match=r"excitation\[1\]\.record"):
        load_record("short.AT2", base_dir=tmp_path, file="s.toml", key=KEY)


def test_direct_reader_errors_name_the_record_file(tmp_path):
    with pytest.raises(InputError, match="nothere.csv"):
        read_text(tmp_path / "nothere.csv", "g")


# --- records: operations ---------------------------------------------------------------------
def test_scaling_to_a_peak():
    rec = load_record("elcentro")
    for peak, units in (("17.53 in/s^2", SI), (17.53, KIPS_IN)):
        scaled = GroundRecord.from_table({"kind": "ground", "record": "elcentro",
                                          "peak": peak}, units, "s.toml", KEY)
        assert scaled.peak == pytest.approx(17.53 * INCH, rel=1e-14)
        np.testing.assert_allclose(scaled.acc, rec.acc * (17.53 * INCH / (0.2807955 * G)),
                                   rtol=1e-12)
    in_g = GroundRecord.from_table({"kind": "ground", "record": "elcentro", "peak": "0.3 g"},
                                   SI, "s.toml", KEY)
    assert in_g.peak == pytest.approx(0.3 * G, rel=1e-14)
    assert rec.scaled(2.0).peak == pytest.approx(2.0, rel=1e-15)


def test_resampled_equals_numpy_interp():
    rec = load_record("elcentro")
    t_old = 0.01 * np.arange(5372)
    for dt in (0.003, 0.02, 0.0125):
        res = rec.resampled(dt)
        t_new = dt * np.arange(int(np.floor(53.71 / dt + 1e-9)) + 1)
        assert res.n == t_new.size and res.dt == dt
        np.testing.assert_allclose(res.acc, np.interp(t_new, t_old, rec.acc), rtol=0,
                                   atol=1e-12)


def test_at_interpolates_and_is_zero_outside():
    """Straight lines between the samples and to a zero sample one step beyond each end."""
    rec = GroundRecord(dt=0.5, acc=np.array([1.0, 3.0, -1.0]), start=2.0)
    np.testing.assert_allclose(rec.at([0.0, 1.5, 1.99, 2.0, 2.25, 2.75, 3.0, 3.01, 3.5, 10.0]),
                               [0.0, 0.0, 0.98, 1.0, 2.0, 1.0, -1.0, -0.98, 0.0, 0.0])
    shifted = GroundRecord.from_table({"kind": "ground", "record": "elcentro", "start": 1.5},
                                      SI, "s.toml", KEY)
    base = load_record("elcentro")
    assert shifted.at(1.5 + 2.18) == pytest.approx(base.at(2.18))
    assert shifted.at(1.0) == 0.0 and shifted.duration == pytest.approx(53.71)


def test_record_dataclass_rejects_bad_values():
    with pytest.raises(InputError):
        GroundRecord(dt=0.01, acc=np.array([0.0, np.nan]))
    with pytest.raises(InputError):
        GroundRecord(dt=0.0, acc=np.array([0.0, 1.0]))
    with pytest.raises(InputError):
        GroundRecord(dt=0.01, acc=np.array([1.0]))


# --- Kanai–Tajimi ----------------------------------------------------------------------------
def kt_closed_form(omega, s0, wg, zg):
    """Two-sided KT PSD per rad/s (written here independently of the package)."""
    num = wg**4 + 4 * zg**2 * wg**2 * omega**2
    return s0 * num / ((wg**2 - omega**2) ** 2 + 4 * zg**2 * wg**2 * omega**2)


def test_kanai_tajimi_psd_matches_closed_form():
    wg, zg, s0, dt = 15.6, 0.6, 0.01, 0.01
    rec = kanai_tajimi(2**18 * dt, dt, ground_frequency=wg, ground_damping=zg, intensity=s0,
                       seed=11)
    # welch: one-sided density per Hz, G(f) = 4π S(2πf) for a two-sided S per rad/s
    f, psd = signal.welch(rec.acc, fs=1 / dt, nperseg=2048)
    omega = 2 * np.pi * f
    band = (omega > 0.2 * wg) & (omega < 3 * wg)
    ratio = psd[band] / (4 * np.pi) / kt_closed_form(omega[band], s0, wg, zg)
    assert band.sum() > 100
    assert abs(ratio.mean() - 1) < 0.03
    assert np.all(np.abs(ratio - 1) < 0.25)
    # variance: ∫ S dω over all ω = π S0 ω_g (1 + 4ζ²)/(2ζ), by residues
    var = np.pi * s0 * wg * (1 + 4 * zg**2) / (2 * zg)
    assert np.var(rec.acc) == pytest.approx(var, rel=0.04)


def test_kanai_tajimi_is_reproducible_and_scalable():
    kw = dict(ground_frequency=12.0, ground_damping=0.4, intensity=0.02)
    a = kanai_tajimi(20.0, 0.01, seed=5, **kw)
    b = kanai_tajimi(20.0, 0.01, seed=5, **kw)
    c = kanai_tajimi(20.0, 0.01, seed=6, **kw)
    assert a.n == 2001
    np.testing.assert_array_equal(a.acc, b.acc)
    assert not np.allclose(a.acc, c.acc)
    p = kanai_tajimi(20.0, 0.01, seed=5, ground_frequency=12.0, ground_damping=0.4, peak=3.0)
    assert p.peak == pytest.approx(3.0, rel=1e-14)
    np.testing.assert_allclose(p.acc / np.abs(p.acc).max(), a.acc / np.abs(a.acc).max(),
                               rtol=0, atol=1e-12)


def test_kanai_tajimi_envelope_and_table():
    table = {"kind": "synthetic", "ground_frequency": "2 Hz", "ground_damping": 0.5,
             "intensity": "0.01 m^2/s^3", "duration": 10.0, "seed": 3,
             "envelope": {"rise": 2.0, "hold": 3.0, "decay": 0.5}}
    rec = excitation_from_table(table, SI, "s.toml", KEY)
    plain = kanai_tajimi(10.0, 0.01, ground_frequency=4 * np.pi, ground_damping=0.5,
                         intensity=0.01, seed=3)
    t = 0.01 * np.arange(1001)
    env = np.where(t < 2, (t / 2) ** 2, np.where(t < 5, 1.0, np.exp(-0.5 * (t - 5))))
    np.testing.assert_allclose(rec.acc, plain.acc * env, rtol=1e-12, atol=1e-15)
    # bare intensity in the model's units: in^2/s^3
    inch = excitation_from_table({**table, "intensity": 1.0, "envelope": "none"}, KIPS_IN,
                                 "s.toml", KEY)
    ref = kanai_tajimi(10.0, 0.01, ground_frequency=4 * np.pi, ground_damping=0.5,
                       intensity=INCH**2, seed=3)
    np.testing.assert_allclose(inch.acc, ref.acc, rtol=1e-12)
    # duration from the study
    short = excitation_from_table({k: v for k, v in table.items() if k != "duration"}, SI,
                                  "s.toml", KEY, duration=4.0)
    assert short.duration == pytest.approx(4.0)


@pytest.mark.parametrize("table, bad_key", [
    ({"ground_damping": 0.6, "intensity": 0.01, "duration": 5}, "ground_frequency"),
    ({"ground_frequency": 15.6, "intensity": 0.01, "duration": 5}, "ground_damping"),
    ({"ground_frequency": 15.6, "ground_damping": -0.1, "intensity": 0.01, "duration": 5},
     "ground_damping"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "duration": 5}, "intensity"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": 0.01, "peak": 1.0,
      "duration": 5}, "intensity"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": "1 m", "duration": 5},
     "intensity"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": 0.01}, "duration"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": 0.01, "duration": 5,
      "seed": 1.5}, "seed"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": 0.01, "duration": 5,
      "envelope": {"rise": 1.0, "hold": 1.0}}, "envelope.decay"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": 0.01, "duration": 5,
      "model": "clough-penzien"}, "model"),
    ({"ground_frequency": 15.6, "ground_damping": 0.6, "intensity": 0.01, "duration": 5,
      "colour": "pink"}, "colour"),
])
def test_synthetic_bad_tables(table, bad_key):
    with pytest.raises(InputError) as info:
        excitation_from_table({"kind": "synthetic", **table}, SI, "study.toml", KEY)
    assert f"{KEY}.{bad_key}" in str(info.value)


def test_dispatcher():
    assert isinstance(excitation_from_table({"kind": "wind", "amplitude": 1.0,
                                             "frequency": 1.0}, SI, "s.toml", KEY), Wind)
    rec = excitation_from_table({"kind": "ground", "record": "elcentro"}, SI, "s.toml", KEY)
    assert isinstance(rec, GroundRecord) and rec.n == 5372
    for table, bad in (({"record": "elcentro"}, "kind"), ({"kind": "tsunami"}, "kind")):
        with pytest.raises(InputError, match=rf"excitation\[1\]\.{bad}"):
            excitation_from_table(table, SI, "s.toml", KEY)
