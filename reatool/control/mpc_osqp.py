"""Condensed linear MPC driven directly through the OSQP Python API.

Decision variables ``z = [U/su, slack/s_max]`` (inputs over the horizon, nondimensional,
and one stroke slack per constrained stroke and sample).  The states are eliminated
(``X = Phi x0 + Gamma U + Psi W``), so the QP matrices are built once; each step only
updates ``q`` (linear in x0 and the preview), the bounds (stroke rows, and the input
bounds from the force limit and the frozen-velocity power / generation constraints) and,
with an energy store, the store rows' coefficients (which makes OSQP refactorise).
OSQP warm-starts from the previous step's solution shifted by one sample.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from reatool.control.mpc_backend import MPCBackend
from reatool.control.mpc_problem import MPCProblem

__all__ = ["OSQPMPC", "DEFAULT_OSQP_SETTINGS"]

DEFAULT_OSQP_SETTINGS: dict = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 4000,
    "polishing": True,
    "polish_refine_iter": 3,
    "warm_starting": True,
    "verbose": False,
    "check_termination": 5,
    "adaptive_rho": True,
    "adaptive_rho_interval": 25,
}

_OK = {osqp.SolverStatus.OSQP_SOLVED: "solved",
       osqp.SolverStatus.OSQP_SOLVED_INACCURATE: "solved inaccurate"}


class OSQPMPC(MPCBackend):
    """The condensed, nondimensional QP of an :class:`MPCProblem`, solved by OSQP.

    Parameters
    ----------
    problem : MPCProblem
    settings : dict, optional
        OSQP settings overriding :data:`DEFAULT_OSQP_SETTINGS` (e.g. ``max_iter``).
    fallback, sl_iterations
        See :class:`~reatool.control.mpc_problem.MPCBackend`.
    shift : bool
        Warm-start from the previous solution shifted by one sample (default) rather
        than from the previous solution as it is.
    """

    name = "osqp"

    def __init__(self, problem: MPCProblem, *, settings: dict | None = None,
                 fallback: str = "lqr", sl_iterations: int = 1, shift: bool = True):
        super().__init__(problem, fallback=fallback, sl_iterations=sl_iterations)
        pb = problem
        N, m, ns = pb.N, pb.n_u, pb.n_s
        self.shift = shift
        nu, ne = N * m, N * ns
        self.nu, self.ne = nu, ne
        c = pb.cost_scale
        su = pb.su_full
        # cost: J/c = ½ z'Pz + q'z (+ const), P = 2 Su H Su / c
        Pu = 2.0 * pb.H * np.outer(su, su) / c
        P = sp.block_diag([sp.csc_matrix(np.triu(Pu)), pb.rho2 * sp.eye(ne)], format="csc")
        self._qx = 2.0 * (su[:, None] * pb.Fx) / c
        self._qw = 2.0 * (su[:, None] * pb.Fw) / c
        self._q = np.concatenate([np.zeros(nu), np.full(ne, pb.rho)])
        blocks = [[sp.eye(nu), None]]
        lo_rows, hi_rows = [np.zeros(nu)], [np.zeros(nu)]
        if ns:
            S = pb.Su * su[None, :] / pb._s_lim[:, None]
            S = sp.csc_matrix(S)
            Ie = sp.eye(ne)
            blocks += [[None, Ie], [S, Ie], [S, -Ie]]
            self._sx = pb.Sx / pb._s_lim[:, None]
            self._sw = pb.Sw / pb._s_lim[:, None]
            lo_rows += [np.zeros(ne), np.zeros(ne), np.full(ne, -np.inf)]
            hi_rows += [np.full(ne, np.inf), np.full(ne, np.inf), np.zeros(ne)]
        self._store_rows = None
        if pb.capacity is not None:
            # lower-triangular pattern: row k holds u_i, i <= k (placeholders, set per step)
            rows, cols = np.tril_indices(N)
            R = np.repeat(rows, m)
            C = (cols[:, None] * m + np.arange(m)[None, :]).ravel()
            St = sp.csc_matrix((np.ones(R.size), (R, C)), shape=(N, nu))
            blocks += [[St, None] if ne else [St]]
            lo_rows.append(np.zeros(N))
            hi_rows.append(np.zeros(N))
        if ne == 0:
            blocks = [[b[0]] for b in blocks]
        # (first row, rows, rows per sample) of each block, for shifting warm starts
        self._row_blocks = [(0, nu, m)]
        if ns:
            self._row_blocks += [(nu + i * ne, ne, ns) for i in range(3)]
        if pb.capacity is not None:
            self._row_blocks.append((nu + 3 * ne, N, 1))
        # A dummy variable fixed by an equality row keeps the active set non-empty: OSQP
        # 1.x prints "Polishing not needed" to stdout, whatever `verbose` says, otherwise.
        A = sp.block_diag([sp.bmat(blocks, format="csc"), sp.eye(1)], format="csc")
        P = sp.block_diag([P, sp.eye(1)], format="csc")
        self._q = np.concatenate([self._q, [0.0]])
        lo_rows.append(np.zeros(1))
        hi_rows.append(np.zeros(1))
        A.sort_indices()
        self._A = A
        self._n_rows = A.shape[0]
        self._l = np.concatenate(lo_rows)
        self._u = np.concatenate(hi_rows)
        if pb.capacity is not None:
            r0 = nu + 3 * ne
            col_of = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
            sel = np.nonzero((A.indices >= r0) & (A.indices < r0 + N))[0]
            self._store_idx = sel
            self._store_k = A.indices[sel] - r0  # row k
            cu = col_of[sel]  # column = i*m + j
            self._store_i, self._store_j = cu // m, cu % m
            self._store_rows = slice(r0, r0 + N)
        self.settings = dict(DEFAULT_OSQP_SETTINGS)
        self.settings.update(settings or {})
        self.solver = osqp.OSQP()
        # q = 0 at setup: OSQP's cost scaling then follows P, not the large slack penalty
        self.solver.setup(P, np.zeros_like(self._q), A, self._l.copy(), self._u.copy(),
                          **self.settings)
        self._z_prev = None
        self._y_prev = None

    def _shift_rows(self, y: np.ndarray) -> np.ndarray:
        """Constraint duals moved one sample earlier, block by block."""
        ys = y.copy()
        for start, size, step in self._row_blocks:
            blk = slice(start, start + size - step)
            ys[blk] = y[start + step : start + size]
        return ys

    def reset(self) -> None:
        super().reset()
        self._z_prev = self._y_prev = None

    def _solve_qp(self, x0, W, lo, hi, c, E0):
        pb = self.problem
        N, m, nu, ne = pb.N, pb.n_u, self.nu, self.ne
        q = self._q
        q[:nu] = self._qx @ x0
        Wf = W.ravel()
        if pb.n_w:
            q[:nu] += self._qw @ Wf
        su = pb.su_full
        l, u = self._l, self._u
        l[:nu] = lo.ravel() / su
        u[:nu] = hi.ravel() / su
        if ne:
            d = self._sx @ x0
            if pb.n_w:
                d += self._sw @ Wf
            l[nu + ne : nu + 2 * ne] = -1.0 - d
            u[nu + 2 * ne : nu + 3 * ne] = 1.0 - d
        upd = {"q": q, "l": l, "u": u}
        if self._store_rows is not None:
            vals = -c[self._store_i, self._store_j] * pb.su[self._store_j] / pb.capacity
            emin, emax = pb.energy_bounds(E0)
            l[self._store_rows] = (emin - E0) / pb.capacity
            u[self._store_rows] = (emax - E0) / pb.capacity
            upd["Ax"] = vals
            upd["Ax_idx"] = self._store_idx
        self.solver.update(**upd)
        if self._z_prev is not None:
            self.solver.warm_start(x=self._z_prev, y=self._y_prev)
        res = self.solver.solve(raise_error=False)
        st = res.info.status_val
        ok = st in _OK
        status = _OK.get(st, str(res.info.status))
        its = int(res.info.iter)
        if not ok:
            self._z_prev = self._y_prev = None
            return False, status, None, None, its
        z = res.x
        U = (z[:nu] * su).reshape(N, m)
        slack = (z[nu : nu + ne] * np.tile(pb.s_max, N)).reshape(N, pb.n_s) if ne else np.zeros((N, 0))
        if self.shift:
            zs = z.copy()
            zs[: nu - m] = z[m:nu]
            if ne:
                ns = pb.n_s
                zs[nu : nu + ne - ns] = z[nu + ns : nu + ne]
            self._z_prev = zs
            self._y_prev = self._shift_rows(res.y)
        else:
            self._z_prev, self._y_prev = z.copy(), res.y.copy()
        return True, status, U, np.maximum(slack, 0.0), its
