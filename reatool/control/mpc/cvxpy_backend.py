"""Linear MPC through cvxpy: a parametrized (DPP) problem built once.

The sparse (states kept as variables) form of the same nondimensional problem as
:class:`reatool.control.mpc.osqp_backend.OSQPMPC`: the same scaling, cost normalisation, stroke
penalty, frozen-velocity bounds and store rows, so that the two back ends have the same
optimum.  The current state, the disturbance over the horizon, the input bounds and the
store's coefficients are cvxpy Parameters; each step sets them and re-solves with any
cvxpy solver (OSQP by default, CLARABEL for an independent interior-point cross-check).
"""

from __future__ import annotations

import numpy as np

from reatool.control.mpc.backend import MPCBackend
from reatool.control.mpc.problem import MPCProblem
from reatool.errors import InputError

__all__ = ["CvxpyMPC"]

_BIG = 1e6  # nondimensional stand-in for an infinite input bound
_OK = ("optimal", "optimal_inaccurate")


def cvxpy_module():
    """cvxpy, imported when a back end is built (importing it takes about a second, which
    only runs with this back end should pay)."""
    import cvxpy

    return cvxpy


def _psd_factor(W: np.ndarray) -> np.ndarray:
    """L with L L' = W for a symmetric positive semidefinite W (tiny negatives dropped)."""
    w, V = np.linalg.eigh(0.5 * (W + W.T))
    keep = w > 1e-14 * max(1.0, float(np.max(np.abs(w))))
    return V[:, keep] * np.sqrt(w[keep])


class CvxpyMPC(MPCBackend):
    """An :class:`MPCProblem` as a DPP cvxpy problem.

    Parameters
    ----------
    problem : MPCProblem
    solver : str
        A cvxpy solver name ("OSQP", "CLARABEL", …).
    solver_options : dict, optional
        Passed to ``Problem.solve`` (e.g. ``{"eps_abs": 1e-8}`` for OSQP).
    fallback, sl_iterations
        See :class:`~reatool.control.mpc.backend.MPCBackend`.
    hard_first : bool
        With a stroke limit, solve the hard-stroke problem first and the soft one only
        when it is infeasible (as :class:`~reatool.control.mpc.osqp_backend.OSQPMPC`).
    """

    name = "cvxpy"

    def __init__(self, problem: MPCProblem, *, solver: str = "OSQP",
                 solver_options: dict | None = None, fallback: str = "lqr",
                 sl_iterations: int = 1, hard_first: bool = True):
        super().__init__(problem, fallback=fallback, sl_iterations=sl_iterations)
        self.cp = cp = cvxpy_module()
        if solver.upper() not in cp.installed_solvers():
            raise InputError(f"cvxpy solver {solver!r} is not installed "
                             f"(installed: {', '.join(cp.installed_solvers())})", key="solver")
        self.solver = solver.upper()
        self.solver_options = dict(solver_options or {})
        if self.solver == "OSQP":
            self.solver_options.setdefault("eps_abs", 1e-6)
            self.solver_options.setdefault("eps_rel", 1e-6)
            self.solver_options.setdefault("max_iter", 4000)
            self.solver_options.setdefault("polish", True)
        pb = problem
        N, n, m, ns = pb.N, pb.n_x, pb.n_u, pb.n_s
        sx, su, c = pb.sx, pb.su, pb.cost_scale
        At = pb.Ad * sx[None, :] / sx[:, None]
        Bt = pb.Bd * su[None, :] / sx[:, None]
        Wst = np.block([[pb.Q * np.outer(sx, sx), pb.M * np.outer(sx, su)],
                        [pb.M.T * np.outer(su, sx), pb.R * np.outer(su, su)]]) / c
        Lst = _psd_factor(Wst)
        Lp = _psd_factor(pb.P * np.outer(sx, sx) / c)
        self.x0 = cp.Parameter(n)
        self.d = cp.Parameter((N, n))  # Ed w_k / sx
        self.lo = cp.Parameter((N, m))
        self.hi = cp.Parameter((N, m))
        if pb.capacity is not None:
            self.E0 = cp.Parameter()
            self.emin = cp.Parameter()
            self.emax = cp.Parameter()
            self.cst = cp.Parameter((N, m))  # c_k,j su_j / capacity

        def build(soft: bool):
            X = cp.Variable((N + 1, n))
            U = cp.Variable((N, m))
            cons = [X[0] == self.x0, X[1:] == X[:-1] @ At.T + U @ Bt.T + self.d,
                    U >= self.lo, U <= self.hi]
            obj = cp.sum_squares(cp.hstack([X[:-1], U]) @ Lst)
            if Lp.size:
                obj = obj + cp.sum_squares(X[N] @ Lp)
            eps = None
            if ns:
                S = (pb.Cs * sx[None, :] / pb.s_max[:, None]).T  # n × ns
                s = X[1:] @ S
                if soft:
                    eps = cp.Variable((N, ns))
                    cons += [s <= 1 + eps, s >= -1 - eps, eps >= 0]
                    obj = obj + pb.rho * cp.sum(eps) + 0.5 * pb.rho2 * cp.sum_squares(eps)
                else:
                    cons += [s <= 1, s >= -1]
            if pb.capacity is not None:
                E = cp.Variable(N + 1)
                cons += [E[0] == self.E0,
                         E[1:] == E[:-1] - cp.sum(cp.multiply(self.cst, U), axis=1),
                         E[1:] >= self.emin, E[1:] <= self.emax]
            prob = cp.Problem(cp.Minimize(obj), cons)
            if not prob.is_dcp(dpp=True):  # pragma: no cover - a formulation bug
                raise RuntimeError("MPC problem is not DPP")
            return prob, U, eps

        # as the OSQP back end: the hard-stroke problem first, the soft one if infeasible
        self.stages = [build(soft=False)] if (hard_first or not ns) else []
        if ns:
            self.stages.append(build(soft=True))
        self.stats["soft_solves"] = 0

    def _solve_qp(self, x0, W, lo, hi, c, E0):
        pb = self.problem
        self.x0.value = x0 / pb.sx
        self.d.value = (W @ pb.Ed.T) / pb.sx if pb.n_w else np.zeros((pb.N, pb.n_x))
        self.lo.value = np.clip(lo / pb.su, -_BIG, _BIG)
        self.hi.value = np.clip(hi / pb.su, -_BIG, _BIG)
        if pb.capacity is not None:
            emin, emax = pb.energy_bounds(E0)
            self.E0.value = E0 / pb.capacity
            self.emin.value = emin / pb.capacity
            self.emax.value = emax / pb.capacity
            self.cst.value = c * pb.su[None, :] / pb.capacity
        its = 0
        for i, (prob, U, eps) in enumerate(self.stages):
            if eps is not None:
                self.stats["soft_solves"] += 1
            try:
                prob.solve(solver=self.solver, warm_start=True, **self.solver_options)
                status = prob.status
            except self.cp.error.SolverError as exc:
                status = f"solver error: {exc}"
            st = prob.solver_stats
            its += int(st.num_iters or 0) if st is not None else 0
            if status in _OK and U.value is not None:
                Us = U.value * pb.su[None, :]
                slack = (np.maximum(eps.value, 0.0) * pb.s_max[None, :] if eps is not None
                         else np.zeros((pb.N, pb.n_s)))
                return True, status, Us, slack, its
            if i + 1 < len(self.stages) and not str(status).startswith(("infeasible",
                                                                       "solver error")):
                break  # only infeasibility (or a solver that gave up) moves on to soft
        return False, str(status), None, None, its
