"""Many linear state-feedback runs as one batch: the batch dimension inside the graph.

For a linear plant the sample step is a matrix map, so ``B`` gain sets run together as
``X_{k+1} = Φ X_k + Γu U_k + Γw w_k`` with ``X`` of shape (n_x, B) — one CasADi
Function whose matrix products span the batch — while peaks, sums of squares and the
actuator energies accumulate inside the graph (no time histories are kept).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from reatool.dynamics import linearize
from reatool.numerics import jit_options, zoh_quadratic
from reatool.simulate.disturbance import sample_data
from reatool.simulate.options import RunOptions

__all__ = ["BatchMetrics", "batch_state_feedback"]


@dataclass
class BatchMetrics:
    """Peak and RMS of every output, and actuator energies, per gain set (SI).

    Attributes
    ----------
    peak, rms : numpy.ndarray, shape (B, n_y)
    energy_net, energy_without_regen : numpy.ndarray, shape (B,)
        ∫ p dt and ∫ max(p, 0) dt summed over the dampers, at the end of the run.
    output_names : list of str
    """

    peak: np.ndarray
    rms: np.ndarray
    energy_net: np.ndarray
    energy_without_regen: np.ndarray
    output_names: list[str]


def _affine(pairs: list[tuple[ca.MX, np.ndarray]], offset: ca.MX | None = None) -> ca.MX:
    """``Σ X_i @ M_i + 1 offsetᵀ`` for (B, n_i) batches and numeric (n_i, m) matrices.

    Built column by column from scalar multiples of contiguous columns of the ``X_i``
    plus a scalar: loops the compiler vectorises, where a general sparse product has
    indirect indexing and a repmat an extra pass.
    """
    m = pairs[0][1].shape[1]
    cols = []
    for j in range(m):
        terms = [float(M[k, j]) * X[:, k] for X, M in pairs for k in range(M.shape[0])
                 if M[k, j] != 0.0]
        col = sum(terms[1:], terms[0]) if terms else ca.MX.zeros(pairs[0][0].shape[0], 1)
        cols.append(col if offset is None else col + offset[j])
    return ca.horzcat(*cols)


def _fold(f: ca.Function, N: int) -> ca.Function:
    """``f`` applied ``N`` times, returning only the final accumulator.

    ``mapaccum`` keeps every intermediate accumulator, which for a large batch is
    gigabytes; two nested levels of about √N keep only √N of them.
    """
    inner = max((d for d in range(1, int(np.sqrt(N)) + 1) if N % d == 0), default=1)
    outer = N // inner
    a = ca.MX.sym("a", f.size_in(0))
    w = ca.MX.sym("w", f.size1_in(1), inner)
    k = ca.MX.sym("k", f.size_in(2))
    last = f.mapaccum("fold_inner", inner)(a, w, k)[:, -f.size2_in(0):]
    g = ca.Function("fold_step", [a, w, k], [last])
    b = ca.MX.sym("b", f.size_in(0))
    W = ca.MX.sym("W", f.size1_in(1), N)
    kk = ca.MX.sym("kk", f.size_in(2))
    out = g.mapaccum("fold_outer", outer)(b, W, kk)[:, -f.size2_in(0):]
    return ca.Function("fold", [b, W, kk], [out])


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
        JIT-compile the batch Function.
    function_only : bool
        Return the Function ``run(K, W)`` (final accumulators) and its arguments instead
        of running it (for benchmarks); K of shape (B, n_u·n_x), W the disturbance data.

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
                         "reatool.simulate.ClosedLoop")
    lin = linearize(plant)
    dt, n_sub, N = options.dt, options.n_sub, options.n_samples
    (_, _, _), (Phi, Gu, Gw) = zoh_quadratic(lin.A, lin.B, lin.H, dt)
    all_names = lin.output_names
    power_all = [n for n in all_names if n.endswith(".power")]
    force_rows = [all_names.index(n.replace(".power", ".force")) for n in power_all]
    vel_rows = [all_names.index(n.replace(".power", ".stroke_velocity")) for n in power_all]
    names = list(all_names) if outputs is None else list(outputs)
    for n in names:
        if n not in all_names:
            raise KeyError(f"unknown output {n!r}; known: {', '.join(all_names)}")
    sel = [all_names.index(n) for n in names]
    power_rows = [i for i, n in enumerate(names) if n.endswith(".power")]
    power_of = [power_all.index(names[i]) for i in power_rows]
    C, D, Dw = lin.C[sel], lin.D[sel], lin.Dw[sel]
    Cf, Df, Cv = lin.C[force_rows], lin.D[force_rows], lin.C[vel_rows]
    # data: per sample, the disturbance at each sub-step's 3 points (shared by the batch)
    W = sample_data(excitations, plant, options)
    nw = plant.n_w
    DM = ca.DM
    ny, nd = len(names), len(power_all)
    # the batch runs along the rows: column slices of a (B, ·) matrix are contiguous
    cols = np.cumsum([0, nx, ny, ny, nd, nd, 2])
    # several samples per accumulator update: mapaccum copies the (B, ·) accumulator
    # once per call, so grouping samples amortises that copy
    group = max(g for g in (1, 2, 4, 5, 8, 10) if N % g == 0)
    acc = ca.MX.sym("acc", Bn, int(cols[-1]))
    X, peak, sq, peakP, sqP, e = (acc[:, cols[i]:cols[i + 1]] for i in range(6))
    Wg = ca.MX.sym("W", W.shape[0] * group)
    Ks = ca.MX.sym("K", Bn, nx * nu)  # row b = [K_b[0, :], K_b[1, :], …]
    for g in range(group):
        Wk = Wg[g * W.shape[0]:(g + 1) * W.shape[0]]
        U = ca.horzcat(*[-sum((Ks[:, i * nx + k] * X[:, k] for k in range(1, nx)),
                              Ks[:, i * nx] * X[:, 0]) for i in range(nu)])
        if options.force_limit is not None:
            U = ca.fmin(ca.fmax(U, -options.force_limit), options.force_limit)
        for j in range(n_sub):
            w3 = Wk[2 * j * nw:(2 * j + 3) * nw]
            Y = _affine([(X, C.T), (U, D.T)], ca.mtimes(DM(Dw), w3[:nw]))
            peak = ca.fmax(peak, ca.fabs(Y))
            sq = sq + Y * Y
            if nd:
                P = _affine([(X, Cf.T), (U, Df.T)]) * _affine([(X, Cv.T)])
                peakP = ca.fmax(peakP, ca.fabs(P))
                sqP = sqP + P * P
                p_tot = sum((P[:, k] for k in range(1, nd)), P[:, 0])
                e = e + dt * ca.horzcat(p_tot, ca.fmax(p_tot, 0))
            X = _affine([(X, Phi.T), (U, Gu.T)], ca.mtimes(DM(Gw), w3))
    sample = ca.Function("batch_sample", [acc, Wg, Ks],
                         [ca.horzcat(X, peak, sq, peakP, sqP, e)])
    W = W.T.reshape(N // group, -1).T  # column: the data of `group` consecutive samples
    N = N // group
    run = _fold(sample, N)
    Kin = ca.MX.sym("K", Bn, nx * nu)
    # data and zero initial accumulators are inputs, not constants: keeps the C code small
    Win = ca.MX.sym("W", *W.shape)
    acc0 = ca.MX.sym("acc0", Bn, int(cols[-1]))
    out = run(acc0, Win, Kin)
    # -O2: gcc -O3 takes minutes on the batch loops (fixed trip counts) for no gain
    opts = jit_options(compile)
    F = ca.Function("batch", [Kin, Win, acc0], [out], opts)
    Kmat = K.reshape(Bn, nu * nx)
    args = (Kmat, W, np.zeros((Bn, int(cols[-1]))))
    if function_only:
        return F, args
    A = np.array(F(*args))
    part = [A[:, cols[i]:cols[i + 1]] for i in range(6)]
    n_steps = options.n_samples * n_sub
    peak, sq = part[1].copy(), part[2].copy()
    peak[:, power_rows], sq[:, power_rows] = part[3][:, power_of], part[4][:, power_of]
    return BatchMetrics(peak, np.sqrt(sq / n_steps), part[5][:, 0], part[5][:, 1],
                        list(names))
