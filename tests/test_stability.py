"""Stability of the sampled, delayed proportional loop (reatool.control.stability), against
the seed's Ex. 4.1 root locus, a zero-order-hold discretisation with input delay built
here from scipy's matrix exponential, and closed-loop runs of the simulation engine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool.control.proportional import Proportional
from reatool.control.stability import (
    critical_delay,
    critical_gain,
    critical_sample_time,
    root_locus,
    sampled_loop,
    spectral_radius,
)
from reatool.dynamics import build_plant
from reatool.errors import ComputationError
from reatool.model import load_model
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions

MS, CS, KS, MD, CD, KD = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73  # kip, in, s
IN = 0.0254
KIP = 4448.2216152605
MODELS = Path(__file__).resolve().parent.parent / "models"


def sdof():
    """Ex. 4.1 linear model, states [zs, zd, zs', zd'] (kip, in, s); y = zs."""
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-KS / MS, KD / MS, -CS / MS, CD / MS]
    A[3] = [KS / MS, -KD / MD - KD / MS, CS / MS, -CD / MD - CD / MS]
    B = np.array([[0.0], [0.0], [-1.0 / MS], [1.0 / MD + 1.0 / MS]])
    C = np.array([[1.0, 0.0, 0.0, 0.0]])
    return A, B, C


def _hold(A, B, tau):
    """The map of [x; u] over tau with u held: expm([[A, B], [0, 0]] tau)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    return sla.expm(M * tau)


def lifted_map(A, B, C, K, Ts, Td):
    """One-sample map of u[k] = K y[k] held over Ts and applied Td late, built here.

    The state carries the last q + 1 commands, z = [x; u[k-1]; ...; u[k-q-1]] with
    q = floor(Td / Ts).  Within [kTs, (k+1)Ts) the plant first (for r = Td - q Ts)
    sees u[k-q-1], then u[k-q].  Each piece is a held-input exponential, composed as
    linear maps on [x; every command in the register].
    """
    n, m = B.shape
    q = int(np.floor(Td / Ts + 1e-9))
    r = Td - q * Ts
    if r < 1e-9 * Ts:
        r = 0.0
    L = q + 1  # commands u[k], u[k-1], ..., u[k-q]; u[k-q-1] = oldest kept
    N = n + (L + 1) * m  # x, u[k], u[k-1], ..., u[k-q-1] during the sample

    def piece(tau, j):  # advance x over tau with command u[k-j] acting
        M = np.eye(N)
        E = _hold(A, B, tau)
        cols = slice(n + j * m, n + (j + 1) * m)
        M[:n, :] = 0.0
        M[:n, :n] = E[:n, :n]
        M[:n, cols] = E[:n, n:]
        return M

    # from z = [x; u[k-1..k-q-1]] to w = [x; u[k]; u[k-1..k-q-1]]
    expand = np.zeros((N, n + L * m))
    expand[:n, :n] = np.eye(n)
    expand[n:n + m, :n] = K * C
    expand[n + m:, n:] = np.eye(L * m)
    advance = piece(Ts - r, q) @ piece(r, q + 1)
    # drop the oldest command: z_next = [x; u[k], ..., u[k-q]]
    shrink = np.zeros((n + L * m, N))
    shrink[:, :n + L * m] = np.eye(n + L * m)
    return shrink @ advance @ expand


def rho(F):
    return float(np.abs(np.linalg.eigvals(F)).max())


def test_continuous_critical_gain_is_the_seeds():
    A, B, C = sdof()
    k = critical_gain(A, B, C, sign=-1)
    assert k == pytest.approx(-2.54, rel=0.01)  # seed Ex. 4.1, Fig. 4.4
    # two poles cross into the right half plane there (numpy eigenvalues here)
    re_below = np.linalg.eigvals(A + 0.999 * k * B @ C).real
    re_above = np.linalg.eigvals(A + 1.001 * k * B @ C).real
    assert re_below.max() < 0 < re_above.max()
    assert np.sum(re_above > 0) == 2
    # the root locus helper gives the same eigenvalues
    lam = root_locus(A, B, C, [k * 1.001])[0]
    np.testing.assert_allclose(np.sort_complex(lam),
                               np.sort_complex(np.linalg.eigvals(A + 1.001 * k * B @ C)),
                               rtol=1e-10)
    # positive feedback gains never destabilise the continuous loop (root locus to +inf)
    assert critical_gain(A, B, C, sign=1, k_max=1e4) is None


@pytest.mark.parametrize("K,Ts,Td", [(15.0, 0.05, 0.0), (15.0, 0.1, 0.1), (15.0, 0.05, 0.17),
                                     (-2.0, 0.1, 0.23), (40.0, 0.02, 0.055)])
def test_sampled_loop_matches_the_zoh_discretisation_with_delay(K, Ts, Td):
    A, B, C = sdof()
    F_ref = lifted_map(A, B, C, K, Ts, Td)
    F = sampled_loop(A, B, C, K, Ts, Td)
    assert F.shape == F_ref.shape
    ev_ref = np.sort_complex(np.linalg.eigvals(F_ref))
    ev = np.sort_complex(np.linalg.eigvals(F))
    np.testing.assert_allclose(ev, ev_ref, atol=1e-9)
    assert spectral_radius(F) == pytest.approx(rho(F_ref), abs=1e-12)


def test_no_delay_is_the_plain_zoh_closed_loop():
    A, B, C = sdof()
    E = _hold(A, B, 0.1)
    Ad, Bd = E[:4, :4], E[:4, 4:]
    ref = np.abs(np.linalg.eigvals(Ad + 15.0 * Bd @ C)).max()
    assert rho(lifted_map(A, B, C, 15.0, 0.1, 0.0)) == pytest.approx(ref, rel=1e-12)
    assert spectral_radius(sampled_loop(A, B, C, 15.0, 0.1)) == pytest.approx(ref, rel=1e-12)


def test_sampling_and_delay_move_the_critical_gain():
    A, B, C = sdof()
    # fast sampling tends to the continuous critical gain
    k_fast = critical_gain(A, B, C, sign=-1, sample_time=1e-3)
    assert k_fast == pytest.approx(critical_gain(A, B, C, sign=-1), rel=5e-3)
    # positive gains: the continuous loop has no critical gain, the sampled one has, and
    # a longer hold or an actuator delay lowers it
    crit = {}
    for Ts, Td in ((0.1, 0.0), (0.2, 0.0), (0.1, 0.05), (0.1, 0.1)):
        k = critical_gain(A, B, C, sign=1, sample_time=Ts, delay=Td, k_max=1e4)
        assert k is not None and k > 0
        # bracketed by the spectral radius of the discretisation built here
        assert rho(lifted_map(A, B, C, 0.999 * k, Ts, Td)) < 1.0
        assert rho(lifted_map(A, B, C, 1.001 * k, Ts, Td)) > 1.0
        crit[(Ts, Td)] = k
    assert crit[(0.2, 0.0)] < crit[(0.1, 0.0)]
    assert crit[(0.1, 0.1)] < crit[(0.1, 0.05)] < crit[(0.1, 0.0)]


def test_critical_delay_and_sample_time_at_k15():
    """Ours: Td ≈ 0.171 s at Tm = 0.05 s and Tm ≈ 0.393 s at Td = 0 (the seed reports
    ≈ 0.35 s and ≈ 0.20 s for Ex. 4.1: not reproduced; see the report)."""
    A, B, C = sdof()
    td = critical_delay(A, B, C, 15.0, 0.05)
    assert rho(lifted_map(A, B, C, 15.0, 0.05, 0.995 * td)) < 1.0
    assert rho(lifted_map(A, B, C, 15.0, 0.05, 1.005 * td)) > 1.0
    assert td == pytest.approx(0.1706, abs=2e-3)
    tm = critical_sample_time(A, B, C, 15.0)
    assert rho(lifted_map(A, B, C, 15.0, 0.995 * tm, 0.0)) < 1.0
    assert rho(lifted_map(A, B, C, 15.0, 1.005 * tm, 0.0)) > 1.0
    assert tm == pytest.approx(0.3934, abs=2e-3)


def _late_over_early(delay: float, x0_file: np.ndarray) -> float:
    """Peak damper stroke over the last 10 s over that of the first 10 s of a free run
    from ``x0_file`` (in, in/s) with u = +15 zs (kip/in), Tm = 0.05 s, the linearised
    plant, 60 s."""
    plant = build_plant(load_model(MODELS / "sdof_tmd.toml"))
    K = 15.0 * KIP / IN
    opt = RunOptions(duration=60.0, dt=0.01, sample_time=0.05, delay=delay, energy=False)
    x0 = np.zeros(plant.n_x)
    for name, v in zip(["floor1.z", "tmd.z", "floor1.v", "tmd.v"], x0_file, strict=True):
        x0[plant.state_index(name)] = v * IN
    x0[plant.state_index("floor1.bw")] = x0_file[0]  # at rest-consistent: nu = z / Dy (1 in)
    res = simulate(plant, Proportional("floor1.disp", K, name="P"), [], opt, nonlinear=False,
                   x0=x0)
    s = np.abs(res.y[:, res.output_names.index("tmd.stroke")])
    n10 = round(10.0 / 0.01)
    return float(s[-n10:].max() / s[:n10].max())


def test_simulation_below_and_above_the_critical_delay():
    """The critical mode grows by rho^(50 s / Tm) between the first and the last 10 s.

    Near the critical delay the loop is only marginally (un)stable (rho - 1 ~ 6e-5 per
    sample), so the run starts on the critical mode (the x part of its eigenvector in
    the lifted map built here) to keep the other modes from masking it.
    """
    A, B, C = sdof()
    td = critical_delay(A, B, C, 15.0, 0.05)
    below, above = np.floor(td / 0.01) * 0.01, np.ceil(td / 0.01) * 0.01  # dt multiples
    assert below < td < above
    ev, V = np.linalg.eig(lifted_map(A, B, C, 15.0, 0.05, td))
    i = int(np.argmax(np.abs(ev)))
    v = np.real(V[:4, i] / V[0, i])
    r_below = _late_over_early(below, v)
    assert r_below < 1.0  # decays
    try:
        r_above = _late_over_early(above, v)
    except ComputationError:
        r_above = np.inf
    assert r_above > 1.0  # grows
    for d, r in ((below, r_below), (above, r_above)):
        theory = rho(lifted_map(A, B, C, 15.0, 0.05, d)) ** (50.0 / 0.05)
        assert r == pytest.approx(theory, abs=0.03)
