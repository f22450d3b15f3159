"""Response spectra: the Nigam–Jennings recurrence against closed forms, an independent
Newmark (average acceleration) integration written here, and the FEMA P695 package's
stored spectra; the ASCE 7 design spectrum at hand-computed points."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from reatool.errors import InputError
from reatool.excitation import load_record
from reatool.excitation.fema import fema_p695_available, fema_p695_records
from reatool.excitation.spectra import (
    asce7_design_spectrum,
    recurrence,
    response_spectrum,
    sdof_response,
    suite_spectra,
)

G0 = 9.80665


def test_undamped_harmonic_closed_form():
    # u'' + w^2 u = -A sin(W t) from rest: u = -A/(w^2 - W^2) (sin W t - (W/w) sin w t)
    T, A, W = 1.0, 2.0, 2 * math.pi / 0.7
    w = 2 * math.pi / T
    dt = 1e-4
    t = np.arange(0, 10.0, dt)
    u = sdof_response(A * np.sin(W * t), dt, T, 0.0)
    exact = -A / (w ** 2 - W ** 2) * (np.sin(W * t) - W / w * np.sin(w * t))
    # the recurrence is exact for a piecewise-linear input; a sinusoid sampled at dt
    # differs from its chords by about (W dt)^2 / 8
    np.testing.assert_allclose(u, exact, atol=2e-6 * np.abs(exact).max())
    sd = response_spectrum((A * np.sin(W * t), dt), [T], 0.0).sd[0]
    assert sd == pytest.approx(np.abs(exact).max(), rel=2e-6)


def test_exact_for_a_piecewise_linear_input_on_a_coarse_step():
    # a ramp a = c t is linear on every step: u = -(c/w^2)(t - sin(w t)/w) to round-off,
    # here with an initial value a(0) != 0 too (a = a0 + c t)
    T, c, a0, dt = 0.8, 3.0, 1.5, 0.05
    w = 2 * math.pi / T
    t = np.arange(0, 6.0, dt)
    u = sdof_response(a0 + c * t, dt, T, 0.0)
    exact = -(c / w ** 2) * (t - np.sin(w * t) / w) - (a0 / w ** 2) * (1 - np.cos(w * t))
    np.testing.assert_allclose(u, exact, atol=1e-12 * np.abs(exact).max())


@pytest.mark.parametrize("T, zeta, dt", [(1.0, 0.05, 0.01), (0.05, 0.02, 0.01),
                                         (3.0, 0.0, 0.005), (0.3, 0.3, 0.02)])
def test_recurrence_matches_the_matrix_exponential(T, zeta, dt):
    # states [u, u', a, a'] with a linear over the step: the augmented exponential
    w = 2 * math.pi / T
    M = np.zeros((4, 4))
    M[0, 1], M[1, 0], M[1, 1], M[1, 2], M[2, 3] = 1, -w * w, -2 * zeta * w, -1, 1
    E = expm(M * dt)
    A, B = recurrence(T, zeta, dt)
    np.testing.assert_allclose(A, E[:2, :2], atol=1e-13)
    np.testing.assert_allclose(B[:, 0], E[:2, 2] - E[:2, 3] / dt,
                               atol=1e-11 * np.abs(E[:2, 2]).max())
    np.testing.assert_allclose(B[:, 1], E[:2, 3] / dt, atol=1e-11 * np.abs(E[:2, 3]).max())


def _newmark(acc, dt, T, zeta, sub=20):
    """Newmark average acceleration (beta = 1/4, gamma = 1/2), the record linearly
    interpolated on dt/sub; the peak |u| at the record's samples."""
    w = 2 * math.pi / T
    h = dt / sub
    t_rec = dt * np.arange(acc.size)
    t = np.arange(0, t_rec[-1] + 1e-12, h)
    p = -np.interp(t, t_rec, acc)
    k, c = w * w, 2 * zeta * w
    kh = k + 2 * c / h + 4 / h ** 2
    u, v = 0.0, 0.0
    a = p[0] - c * v - k * u
    peak = 0.0
    for i in range(1, t.size):
        rhs = p[i] + (4 / h ** 2) * u + (4 / h) * v + a + c * (2 * u / h + v)
        un = rhs / kh
        vn = 2 * (un - u) / h - v
        a = 4 * (un - u) / h ** 2 - 4 * v / h - a
        u, v = un, vn
        if i % sub == 0:
            peak = max(peak, abs(u))
    return peak


def test_spectrum_agrees_with_an_independent_newmark_integration():
    rec = load_record("elcentro").truncated(15.0)
    periods = [0.1, 0.5, 1.0, 2.0, 4.0]
    for zeta in (0.02, 0.05):
        s = response_spectrum(rec, periods, zeta)
        ref = [_newmark(rec.acc, rec.dt, T, zeta) for T in periods]
        np.testing.assert_allclose(s.sd, ref, rtol=2e-3)
        np.testing.assert_allclose(s.psa, (2 * np.pi / np.array(periods)) ** 2 * s.sd,
                                   rtol=1e-14)
        np.testing.assert_allclose(s.psv, 2 * np.pi / np.array(periods) * s.sd, rtol=1e-14)


@pytest.mark.skipif(not fema_p695_available(), reason="needs the extra reatool[records]")
def test_far_field_spectra_match_the_packages_stored_spectra():
    from fema_p695 import groundmotions  # its stored 5 % PSA [g], computed independently

    rs = groundmotions.load_ground_motions("farfield").response_spectra
    recs = fema_p695_records("far-field")
    for r in recs[::9]:
        x = rs.sel(record=r.meta["id"], component=r.meta["component"])
        keep = x.period.values >= 0.6
        T = x.period.values[keep][::20]
        ref = x.pseudo_accel.values[keep][::20]
        np.testing.assert_allclose(response_spectrum(r, T, 0.05).psa / G0, ref, rtol=5e-3)


def test_suite_percentiles():
    rec = load_record("elcentro").truncated(10.0)
    recs = [rec.times(f) for f in (0.5, 1.0, 2.0)]
    ss = suite_spectra(recs, [0.5, 1.0], 0.05)
    single = response_spectrum(rec, [0.5, 1.0], 0.05).psa
    np.testing.assert_allclose(ss.median, single, rtol=1e-12)
    np.testing.assert_allclose(ss.percentile(84.0), np.percentile(
        [0.5 * single, single, 2 * single], 84.0, axis=0), rtol=1e-12)
    js = ss.as_json()
    assert set(js) == {"damping", "period", "records", "p16", "median", "p84"}


def test_asce7_design_spectrum_by_hand():
    # SDS = 1.0 g, SD1 = 0.6 g, TL = 8 s: T0 = 0.12 s, TS = 0.6 s
    T = [0.0, 0.06, 0.12, 0.3, 0.6, 1.2, 8.0, 10.0]
    expected = [0.4, 0.7, 1.0, 1.0, 1.0, 0.5, 0.075, 0.048]
    np.testing.assert_allclose(asce7_design_spectrum(T, 1.0, 0.6, 8.0) / G0, expected,
                               rtol=1e-12)
    with pytest.raises(InputError, match="SD1 must be positive"):
        asce7_design_spectrum(T, 1.0, 0.0)


def test_bad_period_or_damping():
    with pytest.raises(InputError, match="period"):
        response_spectrum((np.zeros(10), 0.01), [0.0])
    with pytest.raises(InputError, match="damping"):
        response_spectrum((np.zeros(10), 0.01), [1.0], 1.0)
