r"""The matrix form of a closed loop's plant: constant matrices and elementwise terms.

For a run whose plant part is linear (the exact discretisation of the linearised plant)
or linear up to the hysteresis (RK4 on Bouc–Wen stories), one integration step is

- ``exact``: :math:`x^{+} = \Phi x + \Gamma_u u + \Gamma_w w_3`
  (:func:`reatool.numerics.zoh_quadratic`);
- ``rk4``: classic RK4 of :math:`f(x, u, w) = A_0 x + B u + H w`, the Bouc–Wen rows replaced
  by :math:`\dot\nu = \mathrm{rate}(R x, \nu)` story by story (:meth:`Plant.hysteresis_rates
  <reatool.dynamics.plant.Plant.hysteresis_rates>`; :math:`A_0` is sparse),

so that a step costs matrix products (O(n²), or O(nnz) for the sparse :math:`A_0`) instead of
a symbolic graph that grows with the building.  The outputs are :math:`y = C x + D u + D_w w`
except the rows that are not linear (the powers, force × stroke velocity), which the
plant's own output function computes; the energy flows are quadratic forms
:math:`\tfrac12 z^{\mathsf T} H_i z` of :math:`z = [x; u; w]` (their Hessians, extracted once).
Every piece is checked against the plant's own functions at random points when it is built; a plant
whose structure does not fit (a nonlinear element that is not Bouc–Wen) has no matrix
form (:func:`loop_matrices` returns None) and runs on the symbolic graph.

:class:`LoopMatrices` evaluates these pieces on many rows at once (one row per step and
column): the engines (:mod:`reatool.simulation._matrix_loop`) step the state and compute outputs
and energies after the loop as matrix–matrix products.
"""

from __future__ import annotations

import ctypes
import functools
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import casadi as ca
import numpy as np
import scipy.sparse as sp

from reatool.numerics import c_source, load_compiled, zoh_quadratic
from reatool.simulation._rows import RowCall
from reatool.simulation.result import StepIntegrals
from reatool.simulation.step import N_FLOWS, flow_terms

__all__ = ["LoopMatrices", "OutputMap", "QuadraticForms", "agrees", "loop_matrices",
           "output_map", "quadratic_forms"]

_CHECK_RTOL = 1e-9


def _points(plant, k: int, seed: int = 0) -> list[tuple[np.ndarray, ...]]:
    """Random points (x, u, w) of typical size for structure checks."""
    rng = np.random.default_rng(seed)
    nm = plant.n_measured
    out = []
    for _ in range(k):
        x = rng.uniform(-1, 1, plant.n_x)
        x[:nm] *= 1e-2 * plant.state_scale[:nm]
        x[nm:] *= 0.5
        u = rng.uniform(-1, 1, plant.n_u) * plant.input_scale * 10.0
        w = rng.uniform(-1, 1, plant.n_w) * plant.disturbance_scale * 10.0
        out.append((x, u, w))
    return out


def agrees(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Elementwise: ``a`` equals ``b`` to 1e-9 of ``scale`` (the structure checks' test of
    an expression against its matrix form at random points)."""
    return np.abs(a - b) <= _CHECK_RTOL * scale + 1e-300


# --- outputs -------------------------------------------------------------------------

@dataclass
class OutputMap:
    """:math:`y = C x + D u + D_w w`; the rows that are not linear as products of two linear
    rows (:attr:`products`, e.g. power = force × stroke velocity) or from ``h_rows``.

    Attributes
    ----------
    C, D, Dw : numpy.ndarray
        The output Jacobians at rest.
    products : list of (int, int, int)
        ``(r, a, b)``: :math:`y_r = y_a y_b`.
    rows : list of int
        Other outputs that are not linear.
    h_rows : casadi.Function or None
        ``(x, u, w, p) -> y[rows]``, the plant's own expressions of those rows.
    """

    C: np.ndarray
    D: np.ndarray
    Dw: np.ndarray
    products: list[tuple[int, int, int]]
    rows: list[int]
    h_rows: ca.Function | None

    def __post_init__(self) -> None:
        # one dense product for the states (BLAS beat sparse and block products of the
        # structured rows here), the disturbance's few entries as a sparse matrix
        self._CT = np.ascontiguousarray(np.asarray(self.C, float).T)
        self._DT = np.ascontiguousarray(np.asarray(self.D, float).T)
        Dw = np.asarray(self.Dw, float)
        sparse = np.count_nonzero(Dw) < 0.1 * Dw.size
        self._Dw = sp.csr_matrix(Dw) if sparse else np.ascontiguousarray(Dw.T)
        self._dw_rows: dict[int, np.ndarray | bool] = {}

    def uses_disturbance(self, r: int) -> bool:
        """Whether output ``r`` reads the disturbance (:meth:`row` needs ``Wa``)."""
        if r in self.rows:
            return True
        prod = next(((a, b) for q, a, b in self.products if q == r), None)
        if prod is not None:
            return self.uses_disturbance(prod[0]) or self.uses_disturbance(prod[1])
        if sp.issparse(self._Dw):
            return self._Dw.indptr[r + 1] > self._Dw.indptr[r]
        return bool(np.any(self._Dw[:, r]))

    def row(self, r: int, X: np.ndarray, U: np.ndarray, Wa: np.ndarray | None,
            p: np.ndarray) -> np.ndarray:
        """Output ``r`` alone of many steps (as column ``r`` of :meth:`__call__`; ``Wa``
        may be None where it does not read the disturbance,
        :meth:`uses_disturbance`)."""
        if r in self.rows:
            return self(X, U, Wa, p)[:, r]
        prod = next(((a, b) for q, a, b in self.products if q == r), None)
        if prod is not None:
            return self.row(prod[0], X, U, Wa, p) * self.row(prod[1], X, U, Wa, p)
        y = X @ self._CT[:, r]
        y += U @ self._DT[:, r]
        if sp.issparse(self._Dw):
            d = self._dw_rows.get(r)
            if d is None:  # the row as a dense vector (None: no entry), kept for reads
                row = self._Dw.getrow(r)
                d = self._dw_rows[r] = row.toarray().ravel() if row.nnz else False
            if d is not False:
                y += Wa @ d
        elif np.any(self._Dw[:, r]):  # a dense Dw: Wa is None where its column is zero
            y += Wa @ self._Dw[:, r]
        return y

    def stats(self, rows: Sequence[int], X: np.ndarray, U: np.ndarray, W: np.ndarray,
              active: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Peak magnitude and RMS over many steps of outputs ``rows``, without forming
        their histories (compiled: one pass over the records).

        Parameters
        ----------
        rows : sequence of int
            Outputs (linear rows or products of two).
        X, U : numpy.ndarray
            States and inputs of the steps (rows).
        W : numpy.ndarray
            Rows whose first ``len(active)`` entries are the entries ``active`` of ``w``
            at each step's start (the other entries zero).
        active : numpy.ndarray of int

        Returns
        -------
        (numpy.ndarray, numpy.ndarray) or None
            The largest magnitude and the root mean square per row (as numpy's
            reductions of the rows' histories, to round-off); None where the kernel does
            not apply (a row from the plant's own expressions, no steps, no compiler).
        """
        rows = [int(r) for r in rows]
        S = X.shape[0]
        lib = _stats_kernel()
        if lib is None or S == 0 or any(r in self.rows for r in rows):
            return None
        active = np.asarray(active, int)
        plan = self._stats_plan(tuple(rows), tuple(active.tolist()))
        lp, li, lv, ra, rb = plan
        X, U, W = _kernel_records(X, U, W, active.size)
        na = active.size
        nr = len(rows)
        out = np.empty(2 * nr)
        # the kernel's blocks of _STATS_BLOCK steps and _STATS_LANES partial sums
        work = np.empty(_STATS_BLOCK * (X.shape[1] + U.shape[1] + na + lp.size - 1)
                        + 2 * _STATS_LANES * nr)
        lib.out_stats(S, X.shape[1], U.shape[1], na, W.strides[0] // 8, X.ctypes.data,
                      U.ctypes.data, W.ctypes.data, lp.size - 1, lp.ctypes.data,
                      li.ctypes.data, lv.ctypes.data, nr, ra.ctypes.data, rb.ctypes.data,
                      out.ctypes.data, out[nr:].ctypes.data, work.ctypes.data)
        return out[:nr], np.sqrt(out[nr:] / S)

    def step_integrals(self, rows: Sequence[int], X: np.ndarray, U: np.ndarray,
                       W: np.ndarray, active: np.ndarray, x_final: np.ndarray,
                       t: np.ndarray, dt: float) -> StepIntegrals | None:
        r"""Trapezoidal integrals over many steps of outputs ``rows`` from their values at
        each step's start and end with the step's input held, without forming their
        histories (compiled: one pass over the records).

        The samples are :math:`t_0, t_0 + \mathrm{d}t, t_1, t_1 + \mathrm{d}t, \ldots`
        with the values :math:`y(x_i, u_i, w_i)` and :math:`y(x_{i+1}, u_i, 0)` (the last
        step's end: ``x_final``); the trapezoids of :math:`y`, :math:`\max(y, 0)` and
        :math:`\max(-y, 0)` are summed in order, as numpy's cumulative sum.

        Parameters
        ----------
        rows : sequence of int
            Outputs (linear rows or products of two).
        X, U : numpy.ndarray
            States and inputs of the steps (rows).
        W : numpy.ndarray
            Rows whose first ``len(active)`` entries are the entries ``active`` of ``w``
            at each step's start.
        active : numpy.ndarray of int
        x_final : numpy.ndarray
            The state after the last step.
        t : numpy.ndarray
            The steps' start times.
        dt : float
            The step.

        Returns
        -------
        StepIntegrals or None
            None where the kernel does not apply (a row from the plant's own
            expressions, no compiler).
        """
        rows = [int(r) for r in rows]
        S = X.shape[0]
        lib = _ends_kernel()
        if lib is None or any(r in self.rows for r in rows):
            return None
        active = np.asarray(active, int)
        lp, li, lv, ra, rb = self._stats_plan(tuple(rows), tuple(active.tolist()))
        X, U, W = _kernel_records(X, U, W, active.size)
        xf = np.ascontiguousarray(x_final, float)
        t = np.ascontiguousarray(t, float)
        nr = len(rows)
        out = np.empty(3 * nr + 3)
        work = np.empty(lp.size - 1 + 4 * nr + 1)
        lib.out_ends(S, X.shape[1], U.shape[1], W.strides[0] // 8, X.ctypes.data,
                     U.ctypes.data, W.ctypes.data, xf.ctypes.data, t.ctypes.data,
                     float(dt), lp.size - 1, lp.ctypes.data, li.ctypes.data, lv.ctypes.data,
                     nr, ra.ctypes.data, rb.ctypes.data, out.ctypes.data, work.ctypes.data)
        return StepIntegrals(out[:nr].copy(), out[nr:2 * nr].copy(), out[2 * nr:3 * nr].copy(),
                             float(out[3 * nr]), float(out[3 * nr + 1]),
                             float(out[3 * nr + 2]))

    def _stats_plan(self, rows: tuple[int, ...], active: tuple[int, ...]) -> tuple:
        """The kernel's description of ``rows`` (cached): the CSR of the linear rows they
        read over ``(x, u, w[active])`` and per row its one or two linear rows."""
        cache = self.__dict__.setdefault("_plans", {})
        hit = cache.get((rows, active))
        if hit is not None:
            return hit
        prods = {q: (a, b) for q, a, b in self.products}
        lin: dict[int, int] = {}
        ra, rb = [], []
        for r in rows:
            a, b = prods.get(r, (r, None))
            ra.append(lin.setdefault(a, len(lin)))
            rb.append(-1 if b is None else lin.setdefault(b, len(lin)))
        Dw = (cast(sp.csr_matrix, self._Dw).toarray().T if sp.issparse(self._Dw)
              else self._Dw)  # (n_w, n_y)
        M = np.vstack([self._CT, self._DT, Dw[list(active), :]]).T[list(lin)]
        L = sp.csr_matrix(M)
        L.sort_indices()
        hit = (L.indptr.astype(np.int32), np.append(L.indices, 0).astype(np.int32),
               np.append(L.data, 0.0), np.array(ra, np.int32), np.array(rb, np.int32))
        cache[(rows, active)] = hit
        return hit

    def __call__(self, X: np.ndarray, U: np.ndarray, Wa: np.ndarray, p: np.ndarray
                 ) -> np.ndarray:
        """Outputs of many steps: rows of ``X, U, Wa`` (one per step) → rows of ``Y``."""
        Y = X @ self._CT
        Y += U @ self._DT
        if sp.issparse(self._Dw):
            if self._Dw.nnz:
                Y += (self._Dw @ np.ascontiguousarray(Wa.T)).T
        else:
            Y += Wa @ self._Dw
        for r, a, b in self.products:
            Y[:, r] = Y[:, a] * Y[:, b]
        if self.rows:
            Y[:, self.rows] = np.array(self.h_rows(X.T, U.T, Wa.T, p), float).reshape(
                len(self.rows), -1).T
        return Y


def _kernel_records(X: np.ndarray, U: np.ndarray, W: np.ndarray, na: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States, inputs and disturbance rows as the compiled output kernels read them:
    contiguous, ``W`` with its first ``na`` entries per row at a row stride (a dummy row
    of zeros where none act or there are no steps)."""
    S = X.shape[0]
    X = np.ascontiguousarray(X, float)
    U = np.ascontiguousarray(U, float)
    if W.ndim != 2 or W.shape[0] != S or W.shape[1] < na or W.strides[1] != 8:
        W = np.ascontiguousarray(np.reshape(W, (S, -1))[:, :na], float)
    if na == 0 or S == 0:
        W = np.zeros((max(S, 1), 1))
    return X, U, W


@functools.cache
def _ends_kernel() -> ctypes.CDLL | None:
    """The compiled kernel of :meth:`OutputMap.step_integrals` (None without a compiler;
    products not fused into multiply-adds: numpy's rounding of the trapezoids)."""
    return load_compiled(c_source("outends.c"), ("-O2", "-ffp-contract=off"),
                         "reatool_outends", "out_ends",
                         [ctypes.c_int] * 4 + [ctypes.c_void_p] * 5 + [ctypes.c_double]
                         + [ctypes.c_int] + [ctypes.c_void_p] * 3 + [ctypes.c_int]
                         + [ctypes.c_void_p] * 4)


_STATS_BLOCK, _STATS_LANES = 64, 8
"""Steps per block and partial sums of outstats.c (its BLOCK and LANES)."""


@functools.cache
def _stats_kernel() -> ctypes.CDLL | None:
    """The compiled kernel of :meth:`OutputMap.stats` (None without a compiler)."""
    return load_compiled(c_source("outstats.c"), ("-O3", "-march=native"),
                         "reatool_outstats", "out_stats",
                         [ctypes.c_int] * 5 + [ctypes.c_void_p] * 3 + [ctypes.c_int]
                         + [ctypes.c_void_p] * 3 + [ctypes.c_int] + [ctypes.c_void_p] * 5)


def output_map(plant, lin, p: np.ndarray) -> OutputMap:
    """The :class:`OutputMap` of ``plant.h`` at ``p``: its linear rows found by testing
    ``h`` against :math:`C x + D u + D_w w` at random points (outputs vanish at rest), the
    others matched to products of two linear rows there, or else kept as ``h_rows``."""
    C, D, Dw = lin.C, lin.D, lin.Dw
    pts = _points(plant, 3, seed=1)
    bad = np.zeros(plant.n_y, bool)
    ys, ylins = [], []
    for x, u, w in pts:
        y = np.array(plant.h(x, u, w, p), float).ravel()
        y_lin = C @ x + D @ u + Dw @ w
        scale = (np.abs(C) @ np.abs(x) + np.abs(D) @ np.abs(u) + np.abs(Dw) @ np.abs(w)
                 + np.abs(y))
        bad |= ~agrees(y, y_lin, scale)
        ys.append(y)
        ylins.append(y_lin)
    Y, L = np.array(ys), np.array(ylins)  # (points, n_y)
    good = np.flatnonzero(~bad)
    products, rows = [], []
    for r in np.flatnonzero(bad):
        prod = L[:, good, None] * L[:, None, good]  # (points, good, good)
        ok = np.all(agrees(prod, Y[:, r, None, None], np.abs(prod) + np.abs(Y[:, r, None, None])),
                    axis=0)
        hit = np.argwhere(ok)
        if hit.size:
            products.append((int(r), int(good[hit[0, 0]]), int(good[hit[0, 1]])))
        else:
            rows.append(int(r))
    h_rows = None
    if rows:
        xs, us, ws, ps = plant.x, plant.u, plant.w, plant.p
        h_rows = ca.Function("h_rows", [xs, us, ws, ps], [plant.h(xs, us, ws, ps)[rows]])
    return OutputMap(C, D, Dw, products, rows, h_rows)


# --- energy flows as quadratic forms ----------------------------------------------------

@dataclass
class QuadraticForms:
    r""":math:`q_i(z) = \tfrac12 z^{\mathsf T} H_i z` for several symmetric ``H_i``.

    Attributes
    ----------
    blocks : list of (numpy.ndarray, numpy.ndarray)
        Per form, the indices ``J`` of the entries of ``z`` it involves and the dense
        block ``H_i[J, J]`` (matrix–matrix products for many rows at once).
    upper : list of scipy.sparse.csr_matrix
        Per form, ``H_i`` with the strict upper triangle doubled and the diagonal kept,
        lower triangle dropped (:math:`q_i = \tfrac12 z^{\mathsf T} U_i z`; for the compiled loop).
    """

    blocks: list[tuple[np.ndarray, np.ndarray]]
    upper: list[sp.csr_matrix]

    def __post_init__(self) -> None:
        # how to evaluate each form on many rows: a diagonal one elementwise, one that only
        # couples two disjoint sets of entries (the wind's power: forces × velocities) as
        # a bilinear form, the others on their dense block
        self._plan = []
        for J, Hb in self.blocks:
            if J.size == 0:
                self._plan.append(("zero",))
            elif not np.any(Hb - np.diag(np.diag(Hb))):
                self._plan.append(("diag", J, 0.5 * np.diag(Hb).copy()))
            else:
                split = _bipartite(Hb)
                if split is None:
                    self._plan.append(("dense", J, Hb))
                else:
                    r, c = split
                    self._plan.append(("bilinear", J[r], J[c],
                                       np.ascontiguousarray(Hb[np.ix_(r, c)])))

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """Every form on every row of ``Z`` → shape (rows, forms)."""
        out = np.empty((Z.shape[0], len(self.blocks)))
        for i, plan in enumerate(self._plan):
            if plan[0] == "zero":
                out[:, i] = 0.0
            elif plan[0] == "diag":
                ZJ = Z[:, plan[1]]
                out[:, i] = (ZJ * ZJ) @ plan[2]
            elif plan[0] == "bilinear":
                out[:, i] = np.einsum("ij,ij->i", Z[:, plan[1]] @ plan[3], Z[:, plan[2]])
            else:
                ZJ = Z[:, plan[1]]
                out[:, i] = 0.5 * np.einsum("ij,ij->i", ZJ @ plan[2], ZJ)
        return out


def _bipartite(H: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Index sets ``(r, c)`` with ``H`` zero within each (and on the diagonal), or None."""
    n = H.shape[0]
    if np.any(np.diag(H)):
        return None
    side = np.full(n, -1)
    A = H != 0
    for start in range(n):
        if side[start] >= 0:
            continue
        side[start] = 0
        stack = [start]
        while stack:
            k = stack.pop()
            for j in np.flatnonzero(A[k]):
                if side[j] < 0:
                    side[j] = 1 - side[k]
                    stack.append(j)
                elif side[j] == side[k]:
                    return None
    return np.flatnonzero(side == 0), np.flatnonzero(side == 1)


def quadratic_forms(fun: ca.Function, n_z: int, points: list[np.ndarray]
                    ) -> QuadraticForms | None:
    r"""The Hessians of a Function ``z -> q`` (a column of forms quadratic in ``z``).

    The gradient is linear in ``z``: :math:`\nabla q_i(z) = H_i z`; evaluated at the columns of a
    seed matrix from a column colouring of the Hessians' sparsity, it gives every
    entry.  Returns None where ``q`` is not a homogeneous quadratic form (checked at
    ``points``).
    """
    z = ca.SX.sym("z", n_z)
    q = fun(z)
    m = q.numel()
    G = ca.jacobian(q, z)  # m x n_z, rows H_i z
    g = ca.Function("grad", [z], [ca.vec(G.T)])
    pattern = ca.jacobian_sparsity(ca.vec(G.T), z)  # (n_z m) x n_z
    colors = pattern.uni_coloring()  # n_z x n_colors
    seeds = np.array(ca.DM(colors, 1), float)
    R = np.array(g(seeds), float).reshape(n_z * m, -1)
    rows, cols = (np.array(v, dtype=int) for v in pattern.get_triplet())
    color_of = np.array(ca.DM(colors, 1)).argmax(axis=1)
    vals = R[rows, color_of[cols]]
    blocks, upper = [], []
    for i in range(m):
        sel = (rows >= i * n_z) & (rows < (i + 1) * n_z)
        r, c, v = rows[sel] - i * n_z, cols[sel], vals[sel]
        H = sp.csr_matrix((v, (r, c)), shape=(n_z, n_z))
        H = 0.5 * (H + H.T)
        J = np.unique(np.concatenate([H.tocoo().row, H.tocoo().col]))
        blocks.append((J, H[J][:, J].toarray()))
        U = sp.triu(H, 1) * 2.0 + sp.diags(H.diagonal())
        upper.append(sp.csr_matrix(U))
    forms = QuadraticForms(blocks, upper)
    for zp in points:  # a homogeneous quadratic form, and nothing else?
        ref = np.array(fun(zp), float).ravel()
        got = forms(zp[None, :])[0]
        scale = np.array([0.5 * np.abs(zp[J]) @ np.abs(Hb) @ np.abs(zp[J]) if J.size else 0.0
                          for J, Hb in blocks]) + np.abs(ref)
        if not np.all(agrees(got, ref, scale)):
            return None
    return forms


def _flow_function(plant, p: np.ndarray) -> ca.Function:
    """``z = [x; u; w] -> `` the :data:`~reatool.simulation.step.N_FLOWS` energy flows
    (:func:`~reatool.simulation.step.flow_terms`) at ``p``."""
    nx, nu = plant.n_x, plant.n_u
    z = ca.SX.sym("z", nx + nu + plant.n_w)
    e = flow_terms(plant, z[:nx], z[nx:nx + nu], z[nx + nu:], ca.DM(p))
    return ca.Function("flows", [z], [e])


# --- the loop's plant in matrix form ------------------------------------------------------

@dataclass
class LoopMatrices:
    """One integration step, the outputs and the energy flows as matrices (SI).

    Attributes
    ----------
    kind : {"exact", "rk4"}
    dt : float
    substeps : int
        RK4 sub-steps per ``dt``.
    n_x, n_u, n_w : int
    P1, U1, W1 : numpy.ndarray or None
        Exact step: :math:`x^{+} = P_1 x + U_1 u + W_1 w_3`.
    Pm, Um, Wm : numpy.ndarray or None
        Exact step: the state at mid-step (the energy's Simpson rule).
    A0 : scipy.sparse.csr_matrix or None
        RK4: the state matrix with the Bouc–Wen rows zero.
    B, H : numpy.ndarray or None
        RK4: input and disturbance matrices.
    R : numpy.ndarray or None
        RK4: drift velocities of the hysteretic stories, :math:`r_d = R x`.
    rate : casadi.Function or None
        RK4: ``(rd, nu, p) -> nu_dot`` (:meth:`Plant.hysteresis_rates`); None without
        hysteresis.
    nu0 : int
        RK4: the first Bouc–Wen row of the state.
    drive : casadi.Function or None
        RK4: a continuous drive rule ``(u_held, x) -> u_applied`` applied at every
        stage with that stage's state (:attr:`Actuator.stage_rule
        <reatool.simulation.actuator.Actuator.stage_rule>`, the 2-quadrant generation
        mode); None: the input is the held command.
    outputs : OutputMap
    flows : QuadraticForms or None
        The energy flows (None: a run without energy).
    p : numpy.ndarray
        The parameters the matrices were computed at.
    """

    kind: str
    dt: float
    substeps: int
    n_x: int
    n_u: int
    n_w: int
    outputs: OutputMap
    flows: QuadraticForms | None
    p: np.ndarray
    P1: np.ndarray | None = None
    U1: np.ndarray | None = None
    W1: np.ndarray | None = None
    Pm: np.ndarray | None = None
    Um: np.ndarray | None = None
    Wm: np.ndarray | None = None
    A0: sp.csr_matrix | None = None
    B: np.ndarray | None = None
    H: np.ndarray | None = None
    R: np.ndarray | None = None
    rate: ca.Function | None = None
    nu0: int = 0
    drive: ca.Function | None = None
    calls: dict = field(default_factory=dict, repr=False, compare=False)
    """Mapped, buffered calls of :attr:`rate` by number of rows."""
    drive_calls: dict = field(default_factory=dict, repr=False, compare=False)
    """Mapped, buffered calls of :attr:`drive` by number of rows."""

    def applied(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The input the plant receives for the held command ``u`` at states ``x``
        (rows, one per column): :attr:`drive` applied row by row, or ``u`` itself."""
        if self.drive is None:
            return u
        c = x.shape[0]
        if c not in self.drive_calls:
            self.drive_calls[c] = RowCall(self.drive, c)
        return self.drive_calls[c](u, x)[0]

    @property
    def n_h(self) -> int:
        """Number of Bouc–Wen variables stepped elementwise (0 for a linear plant)."""
        return 0 if self.rate is None else self.n_x - self.nu0

    # --- many rows at once ------------------------------------------------------------
    def forcing_matrix(self, active: np.ndarray | None = None) -> np.ndarray:
        """The matrix of :meth:`forcing` for the entries ``active`` of ``w``: ``exact``
        the columns of ``W1`` of their start, middle and end values (n_x × 3 n_a);
        ``rk4`` the columns of ``H`` (n_x × n_a)."""
        idx = np.arange(self.n_w) if active is None else np.asarray(active, int)
        if self.kind == "exact":
            return self.W1[:, np.concatenate([idx + k * self.n_w for k in range(3)])]
        return self.H[:, idx]

    def forcing(self, W3: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """The disturbance's part of each step, one row per step (and column).

        ``exact``: ``W1 w3`` (rows of length n_x); ``rk4``: ``H w`` at the step's start,
        middle and end (rows of length 3 n_x).  ``W3``: rows of ``w3`` (leading axes
        kept), all entries of ``w`` or, given ``active``, only those (compact rows of
        length 3 n_a, :func:`reatool.simulation._matrix_loop.compact_w3`; the others are zero
        and skipped — a ground motion leaves every wind force zero).
        """
        M = self.forcing_matrix(active)
        if self.kind == "exact":
            return W3 @ M.T
        na = M.shape[1]
        return np.concatenate([W3[..., k * na:(k + 1) * na] @ M.T for k in range(3)],
                              axis=-1)

    def energy_exact(self, X: np.ndarray, U: np.ndarray, W3: np.ndarray,
                     X1: np.ndarray) -> np.ndarray:
        """Exact steps: the flows integrated over each step (Simpson's rule on the
        exact states at start, middle and end); rows: steps."""
        nw = self.n_w
        Xm = X @ self.Pm.T + U @ self.Um.T + W3 @ self.Wm.T
        fa = self.flows(np.hstack([X, U, W3[:, :nw]]))
        fm = self.flows(np.hstack([Xm, U, W3[:, nw:2 * nw]]))
        fb = self.flows(np.hstack([X1, U, W3[:, 2 * nw:]]))
        return self.dt / 6 * (fa + 4 * fm + fb)

    def rk4_step(self, x: np.ndarray, u: np.ndarray, Fw: np.ndarray, w3: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of rows ``x`` (one per column) with ``u`` held.

        ``Fw``: :meth:`forcing` rows, ``w3``: the disturbance at start, middle, end.
        Returns the next states and the flows integrated over the step (rows ×
        :data:`~reatool.simulation.step.N_FLOWS`, zeros without energy).  With a
        :attr:`drive` rule the input of each stage is the rule at that stage's state.
        """
        nx, nw, dt, n = self.n_x, self.n_w, self.dt, self.substeps
        Hw = (Fw[:, :nx], Fw[:, nx:2 * nx], Fw[:, 2 * nx:])
        wa, wm, wb = w3[:, :nw], w3[:, nw:2 * nw], w3[:, 2 * nw:]
        Bu = None if self.drive is not None else u @ self.B.T
        rate = None
        if self.rate is not None:
            c = x.shape[0]
            if c not in self.calls:
                self.calls[c] = RowCall(self.rate, c, shared=(2,))
            rate = self.calls[c]

        def rhs(xx, s):
            ca_, cm, cb = (2 * s - 1) * (s - 1), 4 * s * (1 - s), s * (2 * s - 1)
            # a drive rule acts at every stage on the state of that stage
            uu = u if self.drive is None else self.applied(u, xx)
            Bs = Bu if Bu is not None else uu @ self.B.T
            dx = (self.A0 @ xx.T).T + Bs + (Hw[0] * ca_ + Hw[1] * cm + Hw[2] * cb)
            if self.rate is not None:
                dx[:, self.nu0:] = rate(xx @ self.R.T, xx[:, self.nu0:], self.p)[0]
            if self.flows is None:
                return dx, 0.0
            w = wa * ca_ + wm * cm + wb * cb
            return dx, self.flows(np.hstack([xx, uu, w]))

        h = 1.0 / n
        e = np.zeros((x.shape[0], N_FLOWS))
        for i in range(n):
            s0 = i * h
            k1, e1 = rhs(x, s0)
            k2, e2 = rhs(x + 0.5 * dt * h * k1, s0 + 0.5 * h)
            k3, e3 = rhs(x + 0.5 * dt * h * k2, s0 + 0.5 * h)
            k4, e4 = rhs(x + dt * h * k3, s0 + h)
            x = x + dt * h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            e = e + dt * h / 6 * (e1 + 2 * e2 + 2 * e3 + e4)
        return x, e


def loop_matrices(plant, model_plant, lin, dt: float, method: str, substeps: int,
                  energy: bool, p: np.ndarray) -> LoopMatrices | None:
    """The matrix form of a loop's plant part, or None where it has none.

    Parameters
    ----------
    plant : Plant
        The symbolic plant.
    model_plant : Plant
        What the loop integrates: ``plant`` or its linear view
        (:func:`reatool.simulation.step.linear_view`).
    lin : LinearPlant
        The linearisation at rest at ``p``.
    dt, method, substeps, energy
        As the run's options (``method`` "auto", "exact" or "rk4").
    p : numpy.ndarray
        Parameter values.
    """
    linear_view = getattr(model_plant, "linear", None) is not None
    kind = ("exact" if linear_view else "rk4") if method == "auto" else method
    if kind == "exact" and not linear_view:
        return None
    if plant.screw_losses(p):  # the loss makes force × velocity nonlinear: no matrix form
        return None
    key = (linear_view, kind, float(dt), int(substeps), bool(energy),
           np.asarray(p, float).tobytes())
    cache = _CACHE.setdefault(id(plant), {})
    if not cache:
        weakref.finalize(plant, _CACHE.pop, id(plant), None)
    if key not in cache:
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[key] = _loop_matrices(plant, model_plant, lin, dt, kind, substeps, energy, p)
    return cache[key]


_CACHE: dict[int, dict] = {}
"""Matrix forms per plant (the loops of a study's controllers share them)."""


def _loop_matrices(plant, model_plant, lin, dt, kind, substeps, energy, p):
    linear_view = getattr(model_plant, "linear", None) is not None
    outputs = output_map(plant, lin, p)
    flows = None
    if energy:
        pts = [np.concatenate(z) for z in _points(plant, 2, seed=2)]
        flows = quadratic_forms(_flow_function(plant, p), plant.n_x + plant.n_u + plant.n_w,
                                pts)
        if flows is None:
            return None
    common = dict(dt=float(dt), substeps=int(substeps), n_x=plant.n_x, n_u=plant.n_u,
                  n_w=plant.n_w, outputs=outputs, flows=flows, p=np.array(p, float))
    if kind == "exact":
        (Pm, Um, Wm), (P1, U1, W1) = zoh_quadratic(lin.A, lin.B, lin.H, dt)
        return LoopMatrices("exact", P1=P1, U1=U1, W1=W1, Pm=Pm, Um=Um, Wm=Wm, **common)
    A0 = np.array(lin.A, float)
    rate, R, nu0 = None, None, plant.n_x
    if not linear_view and plant.n_x > plant.n_measured:  # Bouc–Wen rows
        R, rate = plant.hysteresis_rates()
        nu0 = plant.n_measured
        A0[nu0:] = 0.0
    mats = LoopMatrices("rk4", A0=sp.csr_matrix(A0), B=np.array(lin.B, float),
                        H=np.array(lin.H, float), R=R, rate=rate, nu0=nu0, **common)
    # the plant's own f, at random points: the matrix form must reproduce it
    for x, u, w in _points(model_plant, 3, seed=3):
        ref = np.array(model_plant.f(x, u, w, p), float).ravel()
        got = A0 @ x + lin.B @ u + lin.H @ w
        if rate is not None:
            got[nu0:] = np.array(rate(R @ x, x[nu0:], p), float).ravel()
        scale = np.abs(A0) @ np.abs(x) + np.abs(lin.B) @ np.abs(u) + np.abs(lin.H) @ np.abs(w)
        if not np.all(agrees(got, ref, scale + np.abs(ref))):
            return None
    return mats
