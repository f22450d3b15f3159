"""Sensors (reatool.dynamics.sensors) and the study's [[sensor]] tables.

Independent references: sample statistics of the generated noise (RMS, autocorrelation
against the 1/sqrt(N) band of white noise), the filter's frequency response evaluated
here from its state space against the Butterworth magnitude, rounding done here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import reatool as rt
from reatool.dynamics.sensors import LCG_MODULUS, SensorArray, sensor_from_table
from reatool.errors import InputError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def sdof():
    return rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)


@pytest.fixture(scope="module")
def lin(sdof):
    return rt.mechanical(rt.linearize(sdof))


def _array(plant, lin, tables, T=0.01):
    specs = [sensor_from_table(t, plant, key=f"sensor[{i + 1}]") for i, t in enumerate(tables)]
    return SensorArray(specs, plant, lin, T)


def _readings(sa, n, x=None, u=None, w=None, plant=None):
    s = sa.initial_state()
    out = []
    x = np.zeros(sa.C.shape[1]) if x is None else x
    u = np.zeros(sa.D.shape[1]) if u is None else u
    w = np.zeros(sa.F.shape[1]) if w is None else w
    for _ in range(n):
        r, s = sa.read(x, u, w, s)
        out.append(r)
    return np.array(out)


def test_noise_rms_and_whiteness(sdof, lin):
    sigma = 0.05  # in/s^2 (the model's units)
    sa = _array(sdof, lin, [{"name": "a", "measures": "floor1.acc", "noise": sigma,
                             "seed": 7},
                            {"name": "b", "measures": "floor1.acc", "noise": sigma,
                             "seed": 8}])
    N = 20000
    r = _readings(sa, N)
    sig_si = sigma * 0.0254
    for j in range(2):
        v = r[:, j]
        assert abs(np.mean(v)) < 4 * sig_si / np.sqrt(N)
        assert abs(np.std(v) / sig_si - 1) < 4 / np.sqrt(2 * N)  # ~3 % at N = 20000
        v = v - v.mean()
        rho = [np.dot(v[:-k], v[k:]) / np.dot(v, v) for k in range(1, 31)]
        assert np.max(np.abs(rho)) < 4.5 / np.sqrt(N)
        # Gaussian: the fraction beyond 2 sigma (4.55 %)
        assert abs(np.mean(np.abs(v) > 2 * sig_si) - 0.0455) < 0.006
    cross = np.corrcoef(r[:, 0], r[:, 1])[0, 1]
    assert abs(cross) < 4.5 / np.sqrt(N)
    # seeded: the same seed draws the same numbers, another seed others
    again = _readings(_array(sdof, lin, [{"name": "a", "measures": "floor1.acc",
                                          "noise": sigma, "seed": 7}]), 50)
    assert np.array_equal(again[:, 0], r[:50, 0])


def test_generator_state_stays_exact_integers(sdof, lin):
    sa = _array(sdof, lin, [{"name": "a", "measures": "floor1.acc", "noise": 1.0}])
    s = sa.initial_state()
    for _ in range(1000):
        _, s = sa.read(np.zeros(4), np.zeros(1), np.zeros(sdof.n_w), s)
        assert s[0] == np.floor(s[0]) and 1 <= s[0] < LCG_MODULUS
    # Park-Miller with multiplier 48271 from state 1: 48271, 48271^2 mod m, ...
    g, m = 1, 2 ** 31 - 1
    ref = []
    for _ in range(6):
        g = (48271 * g) % m
        ref.append(g)
    x = 1.0
    got = []
    for _ in range(6):
        x = np.fmod(48271.0 * x, LCG_MODULUS)
        got.append(int(x))
    assert got == ref


def test_symbolic_reading_equals_numeric(sdof, lin):
    tables = [{"name": "a", "measures": "floor1.acc", "noise": 0.1, "seed": 3,
               "bias": 0.01, "gain_error": 0.02,
               "filter": {"kind": "butterworth", "order": 3, "cutoff": "10 Hz"},
               "quantization": {"bits": 12, "range": 50.0}, "saturation": 40.0},
              {"name": "s", "measures": "tmd.stroke", "noise": 0.001}]
    sa = _array(sdof, lin, tables)
    xs, us = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    ws, ss_ = ca.SX.sym("w", sdof.n_w), ca.SX.sym("s", sa.n_state)
    r, s1 = sa.read(xs, us, ws, ss_)
    f = ca.Function("f", [xs, us, ws, ss_], [r, s1])
    rng = np.random.default_rng(1)
    s = sa.initial_state()
    for _ in range(20):
        x, u, w = rng.normal(size=4), rng.normal(size=1) * 1e3, rng.normal(size=sdof.n_w)
        rn, sn = sa.read(x, u, w, s)
        rs, ssym = (np.array(v, float).ravel() for v in f(x, u, w, s))
        assert np.allclose(rn, rs, rtol=1e-14, atol=1e-14)
        assert np.array_equal(sn[sa.n_filter:], ssym[sa.n_filter:])
        s = sn


def test_measurement_rows_have_the_direct_terms(sdof, lin):
    sa = _array(sdof, lin, [{"name": "a", "measures": "floor1.acc"},
                            {"name": "g", "measures": "ground.acc"}])
    # floor acceleration of the SDOF: the control force's reaction -u/ms (seed Ex. 4.1)
    i = lin.output_names.index("floor1.acc")
    assert np.array_equal(sa.D[0], lin.D[i]) and abs(sa.D[0, 0]) > 0
    assert np.array_equal(sa.F[1], np.eye(sdof.n_w)[sdof.disturbance_names.index("ground.acc")])
    x = np.array([0.01, 0.02, 0.1, -0.2])
    u = np.array([3.0])
    w = np.zeros(sdof.n_w)
    w[sdof.disturbance_names.index("ground.acc")] = 0.7
    r, _ = sa.read(x, u, w, sa.initial_state())
    y = sdof.output_function(["floor1.acc"])(x, u, w, sdof.p0)
    assert np.isclose(r[0], float(y), rtol=1e-12)  # the plant is linear: exact
    assert r[1] == 0.7


def test_filter_cutoff_quantization_saturation(sdof, lin):
    T = 0.01
    sa = _array(sdof, lin, [{"name": "a", "measures": "floor1.acc",
                             "filter": {"order": 4, "cutoff": "8 Hz"}}], T)
    A, B, C, D = sa.Af, sa.Bf, sa.Cf, sa.Df
    for f, want in ((8.0, 1 / np.sqrt(2)), (0.0, 1.0), (2.0, 1 / np.sqrt(1 + (
            np.tan(np.pi * 2.0 * T) / np.tan(np.pi * 8.0 * T)) ** 8))):
        z = np.exp(2j * np.pi * f * T)
        H = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D
        assert abs(abs(H[0, 0]) - want) < 1e-10
    q = {"bits": 8, "range": 10.0}
    sa = _array(sdof, lin, [{"name": "g", "measures": "ground.acc", "quantization": q},
                            {"name": "h", "measures": "ground.acc", "saturation": 1.0,
                             "bias": 0.5, "gain_error": 0.1}])
    gi = sdof.disturbance_names.index("ground.acc")
    step = 2 * 10.0 * 0.0254 / 2 ** 8
    # an 8-bit two's-complement converter: the codes -128 ... 127 (256 of them)
    for a in (0.0123, -0.0456, 0.3, 9.0, -9.0, 0.254 - 0.4 * step, -0.254 + 0.4 * step):
        w = np.zeros(sdof.n_w)
        w[gi] = a
        r, _ = sa.read(np.zeros(4), np.zeros(1), w, sa.initial_state())
        assert np.isclose(r[0], step * np.clip(np.round(a / step), -128, 127), atol=1e-15)
        bias = 0.5 * 0.0254
        assert np.isclose(r[1], np.clip(1.1 * a + bias, -0.0254, 0.0254), rtol=1e-14)


def test_bad_sensor_tables(sdof, lin):
    with pytest.raises(InputError, match=r"sensor\[1\]\.measures: the plant has no output "
                       r"'floor1.ac' \(did you mean floor1.acc\?\)"):
        sensor_from_table({"name": "a", "measures": "floor1.ac"}, sdof, key="sensor[1]")
    with pytest.raises(InputError, match=r"sensor\[1\]\.nosie: unknown key \(did you mean "
                       r"noise\?\)"):
        sensor_from_table({"name": "a", "measures": "floor1.acc", "nosie": 1},
                          sdof, key="sensor[1]")
    with pytest.raises(InputError, match="noise: must not be negative"):
        sensor_from_table({"name": "a", "measures": "floor1.acc", "noise": -1}, sdof)
    with pytest.raises(InputError, match=r"filter\.cutof: unknown key"):
        sensor_from_table({"name": "a", "measures": "floor1.acc",
                           "filter": {"cutoff": "1 Hz", "cutof": 2}}, sdof)
    with pytest.raises(InputError, match=r"cutoff 60 Hz is not below the Nyquist "
                       r"frequency 50 Hz"):
        _array(sdof, lin, [{"name": "a", "measures": "floor1.acc",
                            "filter": {"cutoff": "60 Hz"}}], 0.01)


STUDY = """
model = "{root}/models/sdof_tmd.toml"
nonlinear = false
duration = 5.0
dt = 0.01
sample_time = 0.02

[[excitation]]
kind = "ground"
record = "elcentro"

[[sensor]]
name = "d"
measures = "floor1.drift"
noise = 0.001

[[sensor]]
name = "stroke"
measures = "tmd.stroke"
noise = 0.001

[[controller]]
name = "LQG"
kind = "lqg"
Q = [2000, 1, 1, 1]
R = 0.1
sensors = [{sensors}]
process_noise = "0.1 m/s^2"
"""


def test_study_sensor_tables(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(STUDY.format(root=ROOT, sensors='"d", "stroke"'))
    st = rt.load_study(p)
    assert st.sensors.names == ["d", "stroke"]
    c = st.controllers[0]
    assert [s.name for s in c.sensors] == ["d", "stroke"] and c.kind == "lqg"
    p.write_text(STUDY.format(root=ROOT, sensors='"d", "strok"'))
    with pytest.raises(InputError, match=r"controller\[1\]\.sensors\[2\]: no \[\[sensor\]\] "
                       r"named 'strok' \(did you mean stroke\?\)"):
        rt.load_study(p)


def test_cli_one_line_exit_2(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(STUDY.format(root=ROOT, sensors='"d", "stroke"').replace(
        'measures = "tmd.stroke"', 'measures = "tmd.strok"'))
    res = subprocess.run([sys.executable, "-m", "reatool", "check", str(p)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "did you mean tmd.stroke?" in lines[0]
    p.write_text(STUDY.format(root=ROOT, sensors='"d"').replace(
        'noise = 0.001\n\n[[sensor]]\nname = "stroke"',
        'noise = 0.0\n\n[[sensor]]\nname = "stroke"'))
    res = subprocess.run([sys.executable, "-m", "reatool", "run", str(p), "--json"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs noise > 0" in lines[0]


def test_proportional_feedback_of_a_sensor_reading(sdof):
    study = rt.load_study(ROOT / "studies/ex4_1_wind.toml")
    keys = dict(duration=10.0, dt=0.01, sample_time=0.1, nonlinear=False)
    ref = rt.simulate(sdof, rt.controller(sdof, "proportional", name="P",
                                          output="floor1.disp", gain=15), study.excitations,
                      **keys)
    clean = [{"name": "d", "measures": "floor1.disp"}]
    r = rt.simulate(sdof, rt.controller(sdof, "proportional", name="P", output="floor1.disp",
                                        gain=15, sensors=clean), study.excitations, **keys)
    a, b = ref.output("floor1.disp"), r.output("floor1.disp")
    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))
    noisy = [{"name": "d", "measures": "floor1.disp", "noise": 0.01, "seed": 4}]
    c = rt.controller(sdof, "proportional", name="P", output="floor1.disp", gain=15,
                      sensors=noisy)
    r = rt.simulate(sdof, c, study.excitations, **keys)
    # the first command is K times the first noise draw: Box-Muller on Park-Miller from
    # the generator's first state, written out here
    g0 = int(c.sensor_array.initial_state()[0])
    g1 = (48271 * g0) % (2 ** 31 - 1)
    g2 = (48271 * g1) % (2 ** 31 - 1)
    m = 2 ** 31 - 1
    v0 = 0.01 * 0.0254 * np.sqrt(-2 * np.log(g1 / m)) * np.cos(2 * np.pi * g2 / m)
    K_si = 15 * 4448.2216152605 / 0.0254
    assert np.isclose(r.output("tmd.force")[0], K_si * v0, rtol=1e-12)
    with pytest.raises(InputError, match="reads one sensor, of its output 'floor1.disp'"):
        rt.controller(sdof, "proportional", name="P", output="floor1.disp", gain=15,
                      sensors=[{"name": "s", "measures": "tmd.stroke"}])


def test_check_refuses_a_cutoff_above_nyquist(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(STUDY.format(root=ROOT, sensors='"d", "stroke"').replace(
        'measures = "tmd.stroke"\n', 'measures = "tmd.stroke"\nfilter = { cutoff = "30 Hz" }\n'))
    res = subprocess.run([sys.executable, "-m", "reatool", "check", str(p)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "sensors[2].filter.cutoff: filter cutoff 30 Hz is not below " \
        "the Nyquist frequency 25 Hz" in lines[0]


def test_motor_encoder_angle_and_speed():
    rea = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd_rea.toml"), hysteresis=False)
    lin = rt.mechanical(rt.linearize(rea))
    sa = _array(rea, lin, [{"name": "enc", "measures": "tmd.angle", "noise": 0.0},
                           {"name": "tach", "measures": "tmd.speed"}])
    x = np.array([0.01, 0.02, 0.1, -0.3])  # floor1.z, tmd.z, velocities (SI)
    r, _ = sa.read(x, np.zeros(rea.n_u), np.zeros(rea.n_w), sa.initial_state())
    n = 2 * np.pi / 3.3e-3  # the model's 3.3 mm pitch, efficiency 1 (Ex. 10.1)
    assert np.allclose(r, [n * 0.02, n * -0.3], rtol=1e-12)
    with pytest.raises(InputError, match="did you mean tmd.angle"):
        sensor_from_table({"name": "e", "measures": "tmd.angel"}, rea)
