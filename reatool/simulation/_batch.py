"""Many linear state-feedback runs as one batch: gain sets as the rows of a state matrix.

For a linear plant the exact step is a matrix map, so ``B`` gain sets run together as
``X⁺ = X Φᵀ + U Γuᵀ + F`` with ``X`` of shape (B, n_x) — one matrix–matrix product per
step (BLAS), the disturbance's part ``F`` shared by the batch and computed for the whole
run at once — while peaks, sums of squares and the actuator energies accumulate for
chunks of steps (matrix–matrix products again; no time histories are kept).  Up to
:data:`~reatool.simulation._cloop.OWN_KERNEL_STATES` states (where BLAS products of so few
columns cost mostly their calls) the same loop runs as C compiled for the sizes, in blocks
of 16 gain sets (four vectors of four) that each run the whole run in registers and the
first-level cache.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reatool.dynamics import linearize
from reatool.numerics import blas_threads, c_source, load_compiled, zoh_quadratic
from reatool.simulation._cloop import FLAGS, OWN_KERNEL_STATES
from reatool.simulation._matrix_loop import step_disturbance
from reatool.simulation.disturbance import sample_data
from reatool.simulation.options import RunOptions

__all__ = ["BatchMetrics", "batch_state_feedback"]

_CHUNK_VALUES = 1 << 21
"""States kept at a time (a chunk of steps × gain sets × states)."""


@dataclass
class BatchMetrics:
    """Peak and RMS of every output, and actuator energies, per gain set (SI).

    Attributes
    ----------
    peak, rms : numpy.ndarray, shape (B, n_y)
    energy_net, energy_without_regen : numpy.ndarray, shape (B,)
        ``Σ_d ∫ p_d dt`` and ``Σ_d ∫ max(p_d, 0) dt`` over the dampers at the end of the
        run, by the quadrature of :func:`reatool.analysis.energy.result_energy` (per
        step the trapezoid of the power at its start and end under its held command):
        the run metrics' ``energy.drawn`` and ``energy.without_regen_peak``.
    output_names : list of str
    """

    peak: np.ndarray
    rms: np.ndarray
    energy_net: np.ndarray
    energy_without_regen: np.ndarray
    output_names: list[str]


def batch_state_feedback(plant, gains: np.ndarray, excitations: Sequence,
                         options: RunOptions, *, outputs: Sequence[str] | None = None,
                         compile: bool = False, function_only: bool = False):
    """Run ``u = sat(−K_b x)`` for every gain set ``K_b`` on the linearised plant.

    Parameters
    ----------
    plant : Plant
    gains : array-like, shape (B, n_u, n_x) or (B, n_x) for one input
        SI gains.
    excitations : sequence
    options : RunOptions
        ``force_limit`` saturates every input; zero delay.
    outputs : sequence of str, optional
        The outputs whose peak and RMS are wanted (default: all); the actuator energies
        are always accumulated.
    compile : bool
        Unused (the batch is C up to 32 states, BLAS products above; kept for callers
        that ask).
    function_only : bool
        Return ``(run, ())`` instead of running: ``run()`` runs the batch and returns
        its :class:`BatchMetrics` (for benchmarks: everything before it is set up).

    Returns
    -------
    BatchMetrics
    """
    K = np.asarray(gains, float)
    if K.ndim == 2:
        K = K[:, None, :]
    Bn, nu, nx = K.shape
    if options.delay:
        raise ValueError("batch_state_feedback has no actuator delay; use "
                         "reatool.simulation.ClosedLoop")
    lin = linearize(plant)
    dt, n_sub, N = options.dt, options.n_sub, options.n_samples
    (_, _, _), (Phi, Gu, Gw) = zoh_quadratic(lin.A, lin.B, lin.H, dt)
    all_names = lin.output_names
    powers = plant.outputs_of("power")
    power_all = [s.name for s in powers]
    force_rows = [all_names.index(plant.output_of(s.element, "force").name) for s in powers]
    vel_rows = [all_names.index(plant.output_of(s.element, "stroke_velocity").name)
                for s in powers]
    names = list(all_names) if outputs is None else list(outputs)
    for n in names:
        if n not in all_names:
            raise KeyError(f"unknown output {n!r}; known: {', '.join(all_names)}")
    sel = [all_names.index(n) for n in names]
    power_rows = [i for i, n in enumerate(names) if n in power_all]
    power_of = [power_all.index(names[i]) for i in power_rows]
    C, D, Dw = lin.C[sel], lin.D[sel], lin.Dw[sel]
    Cf, Df, Cv = lin.C[force_rows], lin.D[force_rows], lin.C[vel_rows]
    nw = plant.n_w
    W3 = step_disturbance(sample_data(excitations, plant, options), nw, n_sub)
    F = W3 @ Gw.T  # the disturbance's part of every step, shared by the batch
    Yw = W3[:, :nw] @ Dw.T
    PhiT, GuT, CT, DT = Phi.T.copy(), Gu.T.copy(), C.T.copy(), D.T.copy()
    CfT, DfT, CvT = Cf.T.copy(), Df.T.copy(), Cv.T.copy()
    lim = options.force_limit
    S = N * n_sub
    chunk = max(1, min(S, _CHUNK_VALUES // max(1, Bn * nx)))

    lib = _kernel(nx, nu, len(names), len(power_all)) if nx <= OWN_KERNEL_STATES else None

    # the C loop's arguments, once: gain sets last (the inner loop), padded to whole
    # blocks with zero gains: K as (n_u, n_x, B), results as (·, B)
    Bp = -(-Bn // _LANES) * _LANES
    Kt = np.zeros((nu, nx, Bp))
    Kt[:, :, :Bn] = K.transpose(1, 2, 0)
    prow = np.full(len(names), -1, np.int32)
    prow[power_rows] = power_of
    arrs = [np.ascontiguousarray(a, float) for a in (Phi, Gu, F, Kt, C, D, Yw, Cf, Df, Cv)]

    def run_c() -> BatchMetrics:
        peak = np.zeros((len(names), Bp))
        sq = np.zeros_like(peak)
        e = np.zeros((2, Bp))
        lib.batch_run(Bp, nx, nu, len(names), len(power_all), S, n_sub,
                      -1.0 if lim is None else float(lim), float(dt),
                      *(a.ctypes.data for a in arrs), prow.ctypes.data, peak.ctypes.data,
                      sq.ctypes.data, e.ctypes.data)
        return BatchMetrics(peak[:, :Bn].T.copy(), np.sqrt(sq[:, :Bn].T / S),
                            e[0, :Bn].copy(), e[1, :Bn].copy(), list(names))

    def run() -> BatchMetrics:
        if lib is not None:
            return run_c()
        X = np.zeros((Bn, nx))
        peak = np.zeros((Bn, len(names)))
        sq = np.zeros_like(peak)
        e = np.zeros((Bn, 2))
        Xs = np.empty((chunk + 1, Bn, nx))  # the state after the chunk's last step too
        Us = np.empty((chunk, Bn, nu))

        def accumulate(m: int, s0: int) -> None:
            Xc, Uc = Xs[:m], Us[:m]
            Y = Xc @ CT + Uc @ DT + Yw[s0:s0 + m, None, :]
            if power_all:
                FX, DU, VX = Xc @ CfT, Uc @ DfT, Xc @ CvT
                P = (FX + DU) * VX
                Y[..., power_rows] = P[..., power_of]
                # each step's end, its command held: the next step's state (the chunk's
                # last one after it)
                Xn = Xs[m:m + 1]
                FXe = np.concatenate([FX[1:], Xn @ CfT])
                VXe = np.concatenate([VX[1:], Xn @ CvT])
                Pe = (FXe + DU) * VXe
                e[:, 0] += 0.5 * dt * (P.sum(axis=-1) + Pe.sum(axis=-1)).sum(axis=0)
                e[:, 1] += 0.5 * dt * (np.maximum(P, 0).sum(axis=-1)
                                       + np.maximum(Pe, 0).sum(axis=-1)).sum(axis=0)
            np.maximum(peak, np.abs(Y).max(axis=0), out=peak)
            sq[...] += np.einsum("mbi,mbi->bi", Y, Y)

        with blas_threads(1):
            s0 = 0
            for k in range(N):
                U = -np.einsum("bij,bj->bi", K, X)
                if lim is not None:
                    np.clip(U, -lim, lim, out=U)
                for _ in range(n_sub):
                    s = k * n_sub + _
                    i = s - s0
                    Xs[i], Us[i] = X, U
                    X = X @ PhiT + U @ GuT + F[s]
                    Xs[i + 1] = X
                    if i == chunk - 1 or s == S - 1:
                        accumulate(i + 1, s0)
                        s0 = s + 1
        return BatchMetrics(peak, np.sqrt(sq / S), e[:, 0].copy(), e[:, 1].copy(),
                            list(names))

    if function_only:
        return run, ()
    return run()


_LANES = 16
"""Gain sets stepped together by the C loop (four vectors of four; a batch is padded to a
multiple with zero gains, whose results are dropped)."""


@functools.cache
def _kernel(nx: int, nu: int, ny: int, npw: int) -> ctypes.CDLL | None:
    """The compiled loop of :func:`batch_state_feedback` for these sizes (constants of
    the code: its small loops unrolled; None without a compiler)."""
    head = f"#define NX {nx}\n#define NU {nu}\n#define NY {ny}\n#define NPW {npw}\n"
    return load_compiled(head + c_source("batch.c"), FLAGS, "reatool_batch", "batch_run",
                         [ctypes.c_int] * 7 + [ctypes.c_double] * 2 + [ctypes.c_void_p] * 14)
