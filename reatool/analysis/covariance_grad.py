r"""Exact gradients of stationary RMS responses: the Lyapunov equation differentiated.

The stationary mean square of an output of a linear sampled loop under random ground
motion (:mod:`reatool.analysis.covariance`) is, with the loop's matrices functions of a
parameter vector ``v`` (the plant's parameters ``p`` and a controller's differentiable
numbers :math:`\theta`),

.. math::

    J(v) = \mathrm{mean}_j \left[ l_j(v) P l_j(v)^{\mathsf T} + c Q_j(v) c^{\mathsf T} \right],
    \qquad P = M(v) P M(v)^{\mathsf T} + Q_e(v),

``l_j`` the output's row of ``L_j`` and ``c`` its row of ``C_a`` (the notation of that
module).  Its derivative follows from one more Stein equation, the **adjoint**

.. math::

    \Lambda = M^{\mathsf T} \Lambda M + R, \qquad R = \mathrm{mean}_j\, l_j^{\mathsf T} l_j,

because the Lagrangian
:math:`\tilde J(v; P, \Lambda) = \mathrm{mean}_j [l_j P l_j^{\mathsf T} + c Q_j c^{\mathsf T}] +
\mathrm{tr}(\Lambda (M P M^{\mathsf T} + Q_e - P))` equals ``J`` wherever ``P`` solves the
covariance equation, and its partial
derivative in ``P`` vanishes wherever :math:`\Lambda` solves the adjoint one:
:math:`\mathrm{d}J/\mathrm{d}v = \partial\tilde J/\partial v`
with ``P`` and :math:`\Lambda` held.  An output that is the product of two linear ones (a drive's
power) has the mean square :math:`\mathrm{mean}_j (S_{aa} S_{bb} + 2 S_{ab}^{2})` (Isserlis'
theorem, ``S`` the
step's output covariance): the same holds with :math:`R = \partial J/\partial P` (symmetrised),
which AD gives.  That partial derivative is taken by CasADi's automatic
differentiation through the loop's construction — the plant's Jacobians at rest as
functions of ``p``, the controller's gain as a function of :math:`\theta`, the exact zero-order
hold and Van Loan's noise integral through a differentiable matrix exponential
(:func:`reatool.numerics.expm_mx`, on the matrices balanced by a diagonal similarity so
that a stiff shaping filter beside the structure costs few squarings) — so the gradient
is exact to round-off: one Stein solution for the covariance, one adjoint per output and
one reverse sweep, whatever the number of parameters.

The model is checked against :func:`reatool.analysis.covariance.loop_model` at the
starting values (the same loop, built the other way), and a loop that covariance
analysis refuses (limits, a controller with a state, a nonlinear plant) is refused here
with the same one line; so is a controller that reads sensors (an estimator), whose
RMS covariance analysis gives but whose gradient is not modelled here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla

from reatool.analysis.covariance import (
    NotLinearLoop,
    loop_model,
    stein,
    stochastic_excitations,
)
from reatool.errors import ComputationError, InputError
from reatool.excitation.turbulence import TurbulentWind
from reatool.numerics import expm_mx
from reatool.simulation.closed_loop import ClosedLoop

__all__ = ["StationaryGradient", "StationaryValues", "MODEL_MATCH", "MARGINAL"]

MARGINAL = 1e-10
"""A sampled loop whose spectral radius is within this of one is taken as not stable (an
integrator, such as a Bouc–Wen variable linearised at rest, rounds to either side)."""

MODEL_MATCH = 1e-9
"""Largest relative difference accepted between the differentiable loop model and
:func:`~reatool.analysis.covariance.loop_model` at the starting values."""


@dataclass
class StationaryValues:
    r"""Stationary RMS values of some outputs and their derivatives (SI).

    Attributes
    ----------
    rms : numpy.ndarray, shape (n_outputs,)
    gradient : numpy.ndarray, shape (n_outputs, n_v) or None
        :math:`\mathrm{d}\,\mathrm{rms} / \mathrm{d}v`.
    spectral_radius : float
        Of the sampled loop.
    """

    rms: np.ndarray
    gradient: np.ndarray | None
    spectral_radius: float


class StationaryGradient:
    r"""The stationary RMS of outputs of a linear loop as a differentiable function of
    :math:`v = [p, \theta]` (module notes).

    Parameters
    ----------
    loop : ClosedLoop
        The loop of a designed controller (its options fix the step, the sample time and
        the delay; its plant the structure).
    excitations : sequence of StochasticRecord
        Stationary ground motions (their shaping filters are fixed).
    outputs : sequence of int
        The plant outputs (indices) whose RMS is wanted; each linear in the state or a
        product of two linear ones (the covariance analysis' ``products``).
    law : callable, optional
        :math:`\mathrm{law}(x, w, z, t, \theta) \to (u, z)` (:attr:`Tunables.law
        <reatool.control.tunables.Tunables.law>`); None: the controller's own law.
    theta0 : array-like, optional
        The controller's numbers :math:`\theta` at the loop's design (empty by default).

    Raises
    ------
    NotLinearLoop
        The loop is not linear (:func:`~reatool.analysis.covariance.linear_loop`).
    InputError
        An excitation that is not stochastic, an output that is neither linear in the
        state nor a product of two linear ones.
    ComputationError
        The differentiable model differs from the covariance analysis' one.

    Examples
    --------
    >>> import reatool as rt
    >>> from reatool.study import load_study
    >>> st = load_study("studies/rms_kanai_tajimi.toml")
    >>> c = rt.design(st.plant, st.controller("passive"), st.options, st.excitations,
    ...               nonlinear=False)
    >>> loop = rt.ClosedLoop(st.plant, c, st.options, nonlinear=False)
    >>> sg = StationaryGradient(loop, st.excitations, [st.plant.output_index("floor8.acc")])
    >>> vals = sg.evaluate(st.plant.p0, gradient=True)
    >>> vals.rms.shape, vals.gradient.shape == (1, st.plant.n_p)
    ((1,), True)
    """

    def __init__(self, loop: ClosedLoop, excitations: Sequence, outputs: Sequence[int], *,
                 law: Callable | None = None, theta0=None):
        excitations = stochastic_excitations(excitations)
        if any(isinstance(ex, TurbulentWind) for ex in excitations):
            raise InputError("rms objectives and constraints take stochastic ground motion "
                             "only: a turbulent wind's model is not differentiated (reatool "
                             "rms gives its RMS)", key="excitation")
        model = loop_model(loop, excitations)   # refuses a loop that is not linear
        if model.reader is not None:
            raise NotLinearLoop(f"controller {loop.controller.name!r} reads sensors: the "
                                "gradient of its stationary RMS is not modelled (reatool "
                                "rms gives the RMS; a sweep or an optimisation on runs)")
        plant = loop.plant
        names = list(plant.output_names)
        products = {r: (a, b) for r, a, b in model.products}
        self.outputs = [int(r) for r in outputs]
        self._rows: list[int] = []      # the linear rows the outputs need
        self._specs: list[tuple[int, int | None]] = []

        def row(r: int) -> int:
            if r not in self._rows:
                self._rows.append(r)
            return self._rows.index(r)

        feed = set(model.feedthrough_rows)
        for r in self.outputs:
            a, b = products.get(r, (r, r))
            if {r, a, b} & feed:
                raise InputError(f"{names[r]} has a direct feedthrough of the white-noise "
                                 "ground acceleration: its variance is infinite",
                                 key="optimize")
            if r in model.nonlinear_rows:
                raise InputError(f"{names[r]} is not linear in the state, nor a product of "
                                 "two linear outputs: it has no stationary RMS here",
                                 key="optimize")
            if r in products:
                a, b = products[r]
                self._specs.append((row(a), row(b)))
            else:
                self._specs.append((row(r), None))
        self.theta0 = np.zeros(0) if theta0 is None else np.asarray(theta0, float).ravel()
        self.n_p, self.n_t = plant.n_p, self.theta0.size
        self.dt = loop.options.dt
        self.offsets = [loop.offset(j) for j in range(loop.options.n_sub)]
        self._matrices = self._continuous(loop, excitations, law)
        self._check(loop, model)
        self._built: dict[tuple[int, int], tuple[ca.Function, ca.Function, ca.Function]] = {}

    # --- the continuous augmented loop as a function of v ---------------------------------
    def _continuous(self, loop: ClosedLoop, excitations, law) -> ca.Function:
        """``v -> (A_a, B_a, K_a, C_a, D)`` of the augmented loop (rows of the outputs)."""
        plant = loop.plant
        nx, nu, nw = plant.n_x, plant.n_u, plant.n_w
        xs, us, ws, ps = plant.x, plant.u, plant.w, plant.p
        xdot = plant.f(xs, us, ws, ps)
        y = plant.h(xs, us, ws, ps)
        jac = ca.Function("lin", [xs, us, ws, ps],
                          [ca.jacobian(xdot, xs), ca.jacobian(xdot, us),
                           ca.jacobian(xdot, ws), ca.jacobian(y, xs), ca.jacobian(y, us),
                           ca.jacobian(y, ws)])
        lf = loop.law_function(law, self.n_t)
        x = ca.SX.sym("x", nx)
        w = ca.SX.sym("w", nw)
        th = ca.SX.sym("theta", self.n_t)
        u = lf(x, w, ca.SX(0, 1), 0.0, th)[0]
        gains = ca.Function("gains", [x, w, th], [ca.jacobian(u, x), ca.jacobian(u, w)])
        filters = [ex.process for ex in excitations]
        nz = sum(f.n for f in filters)
        Af = np.zeros((nz, nz))
        Bf = np.zeros((nz, len(filters)))
        GC = np.zeros((nw, nz))
        GD = np.zeros((nw, len(filters)))   # white noise straight into the plant
        W = np.zeros((len(filters), len(filters)))
        i = 0
        for k, (ex, f) in enumerate(zip(excitations, filters, strict=True)):
            g = np.asarray(plant.ground_loading(getattr(ex, "direction", None)), float)
            Af[i:i + f.n, i:i + f.n] = f.A
            Bf[i:i + f.n, k] = f.B[:, 0]
            GC[:, i:i + f.n] = np.outer(g, f.C[0])
            GD[:, k] = g * f.D[0, 0]
            W[k, k] = 2.0 * np.pi * f.intensity
            i += f.n
        self.n_x, self.n_z, self.n_u = nx, nz, nu
        V = ca.MX.sym("v", self.n_p + self.n_t)
        A, B, H, C, D, Dw = jac(ca.DM.zeros(nx), ca.DM.zeros(nu), ca.DM.zeros(nw),
                                V[:self.n_p])
        Ga = ca.vertcat(ca.mtimes(H, ca.DM(GD)), ca.DM(Bf))
        GWG = ca.mtimes(ca.mtimes(Ga, ca.DM(W)), Ga.T)
        Kx, Kw = gains(ca.DM.zeros(nx), ca.DM.zeros(nw), V[self.n_p:])
        rows = self._rows
        Aa = ca.vertcat(ca.horzcat(A, ca.mtimes(H, ca.DM(GC))),
                        ca.horzcat(ca.MX.zeros(nz, nx), ca.DM(Af)))
        Ba = ca.vertcat(B, ca.MX.zeros(nz, nu))
        Ka = ca.horzcat(Kx, ca.mtimes(Kw, ca.DM(GC)))
        Ca = ca.horzcat(C[rows, :], ca.mtimes(Dw[rows, :], ca.DM(GC)))
        return ca.Function("augmented", [V], [Aa, Ba, Ka, Ca, D[rows, :], GWG])

    def _check(self, loop: ClosedLoop, model) -> None:
        """The model at the loop's values against :func:`loop_model`'s."""
        v0 = np.concatenate([loop.p, self.theta0])
        got = [np.array(m, float) for m in self._matrices(v0)[:5]]
        rows = self._rows
        want = [model.A, model.B, model.K, model.C[rows], model.D[rows]]
        for name, a, b in zip(("A", "B", "K", "C", "D"), got, want, strict=True):
            scale = max(float(np.max(np.abs(b), initial=0.0)), 1e-300)
            if a.shape != b.shape or float(np.max(np.abs(a - b), initial=0.0)) > \
                    MODEL_MATCH * scale:
                raise ComputationError(f"the differentiable loop model's {name} differs from "
                                       "the covariance analysis' (a controller law whose "
                                       "gain is not its tunable law?)")

    # --- the sampled loop, its covariance and the Lagrangian --------------------------------
    def _balancing(self, v: np.ndarray) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
        """The squarings and the diagonal similarity scalings of the two exponentials at
        ``v``: balanced (powers of two, :func:`scipy.linalg.matrix_balance`), a stiff
        filter beside the structure needs ten fewer squarings, each losing digits."""
        mats = self._matrices(v)
        Aa, Ba, GWG = (np.array(mats[i], float) for i in (0, 1, 5))
        n, m = Aa.shape[0], Ba.shape[1]
        E = np.block([[Aa, Ba], [np.zeros((m, n + m))]]) * self.dt
        V = np.block([[-Aa, GWG], [np.zeros((n, n)), Aa.T]]) * self.dt
        s, ts = [], []
        for X in (E, V):
            Xb, (t, _) = sla.matrix_balance(X, permute=False, separate=True)
            norm = float(np.abs(Xb).sum(axis=0).max())
            s.append(max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0)
            ts.append(t)
        return (s[0], s[1]), ts[0], ts[1]

    @staticmethod
    def _expm(X, t, s: int):
        r"""``expm(X)`` through the similarity :math:`\mathrm{diag}(t)^{-1} X \mathrm{diag}(t)` (any
        ``t``: exact)."""
        R = ca.mtimes(1.0 / t, t.T)            # R_ij = t_j / t_i
        return expm_mx(X * R, 0.25 * 2.0 ** s) * R.T

    def _functions(self, s: tuple[int, int]
                   ) -> tuple[ca.Function, ca.Function, ca.Function]:
        r"""``parts(v, t_E, t_V) -> (M, Q_e)``,
        :math:`\mathrm{mean\_square}(v, t_E, t_V, P) \to (J, [\partial J_k/\partial P])` and
        :math:`\mathrm{lagrangian}(v, t_E, t_V, P, \Lambda) \to (\tilde J, \mathrm{d}\tilde
        J/\mathrm{d}v)` built with ``s`` squarings of the two exponentials."""
        if s in self._built:
            return self._built[s]
        n_v = self.n_p + self.n_t
        V = ca.MX.sym("v", n_v)
        Aa, Ba, Ka, Ca, Dd, GWG = self._matrices(V)
        n, nu = self.n_x + self.n_z, self.n_u
        tE, tV = ca.MX.sym("t_E", n + nu), ca.MX.sym("t_V", 2 * n)
        E = self._expm(ca.vertcat(ca.horzcat(Aa, Ba), ca.MX.zeros(nu, n + nu)) * self.dt,
                       tE, s[0])
        Phi, Gam = E[:n, :n], E[:n, n:]
        VL = self._expm(ca.vertcat(ca.horzcat(-Aa, GWG),
                                   ca.horzcat(ca.MX.zeros(n, n), Aa.T)) * self.dt, tV, s[1])
        Q1 = ca.mtimes(Phi, VL[:n, n:])    # Van Loan (1978): F22ᵀ F12
        Q1 = 0.5 * (Q1 + Q1.T)
        m = max(self.offsets)
        ne = n + m * nu
        U = []
        for o in range(m + 1):
            if o == 0:
                U.append(ca.horzcat(Ka, ca.MX.zeros(nu, m * nu)))
            else:
                r = np.zeros((nu, ne))
                r[:, n + (o - 1) * nu:n + o * nu] = np.eye(nu)
                U.append(ca.MX(ca.DM(r)))
        Xi = ca.MX(ca.DM(np.hstack([np.eye(n), np.zeros((n, m * nu))])))
        Q = ca.MX.zeros(n, n)
        Ls, Cq = [], []
        for o in self.offsets:
            Ls.append(ca.mtimes(Ca, Xi) + ca.mtimes(Dd, U[o]))
            Cq.append(ca.mtimes(ca.mtimes(Ca, Q), Ca.T))
            Xi, Q = ca.mtimes(Phi, Xi) + ca.mtimes(Gam, U[o]), \
                ca.mtimes(ca.mtimes(Phi, Q), Phi.T) + Q1
        if m:
            shift = np.zeros(((m - 1) * nu, ne))
            shift[:, n:n + (m - 1) * nu] = np.eye((m - 1) * nu)
            M = ca.vertcat(Xi, U[0], ca.MX(ca.DM(shift)))
        else:
            M = Xi
        Q = 0.5 * (Q + Q.T)
        Qe = ca.diagcat(Q, ca.MX.zeros(m * nu, m * nu)) if m else Q
        parts = ca.Function("parts", [V, tE, tV], [M, Qe])
        P = ca.MX.sym("P", ne, ne)
        nj = len(Ls)

        def cov(j: int, a: int, b: int):
            """Step ``j``'s covariance of linear rows ``a`` and ``b``."""
            return ca.mtimes(ca.mtimes(Ls[j][a, :], P), Ls[j][b, :].T) + Cq[j][a, b]

        J = []
        for a, b in self._specs:
            if b is None:
                J.append(sum(cov(j, a, a) for j in range(nj)) / nj)
            else:   # Isserlis: E[(y_a y_b)^2] = S_aa S_bb + 2 S_ab^2
                J.append(sum(cov(j, a, a) * cov(j, b, b) + 2.0 * cov(j, a, b) ** 2
                             for j in range(nj)) / nj)
        n_out = len(J)
        Jv = ca.vertcat(*J)
        objective = ca.Function("mean_square", [V, tE, tV, P],
                                [Jv, ca.horzcat(*[ca.gradient(Jr, P) for Jr in J])])
        Lam = ca.MX.sym("Lambda", ne, ne * n_out)
        res = ca.mtimes(ca.mtimes(M, P), M.T) + Qe - P
        Jt = ca.vertcat(*[J[k] + ca.dot(Lam[:, k * ne:(k + 1) * ne], res)
                          for k in range(n_out)])
        lag = ca.Function("lagrangian_gradient", [V, tE, tV, P, Lam],
                          [Jt, ca.jacobian(Jt, V)])
        self._built[s] = (parts, objective, lag)
        return parts, objective, lag

    def evaluate(self, v, gradient: bool = True) -> StationaryValues:
        r"""The outputs' stationary RMS at ``v`` (and its gradient).

        Parameters
        ----------
        v : array-like
            :math:`[p, \theta]` (SI).
        gradient : bool
            Also :math:`\mathrm{d}\,\mathrm{rms} / \mathrm{d}v` (one adjoint Stein equation per
            output).

        Returns
        -------
        StationaryValues

        Raises
        ------
        ComputationError
            An unstable sampled loop (no stationary response), a Stein solution that does
            not meet its residual check.
        """
        v = np.asarray(v, float).ravel()
        s, tE, tV = self._balancing(v)
        parts, objective, lag = self._functions(s)
        M, Qe = (np.array(a, float) for a in parts(v, tE, tV))
        rho = float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0
        if not rho < 1.0 - MARGINAL:
            raise ComputationError(f"the sampled linear loop is not stable (spectral radius "
                                   f"{rho:.12g}, not below 1): no stationary response")
        P = stein(M, Qe)
        ms, R = (np.array(a, float) for a in objective(v, tE, tV, P))
        ms = ms.ravel()
        if np.any(ms < 0):
            raise ComputationError("a negative stationary mean square (round-off of a "
                                   "badly scaled loop)")
        rms = np.sqrt(ms)
        if not gradient:
            return StationaryValues(rms, None, rho)
        ne = M.shape[0]
        lams = []
        for k in range(ms.size):
            Rk = R[:, k * ne:(k + 1) * ne]
            lams.append(stein(M.T, 0.5 * (Rk + Rk.T)))   # the adjoint equation
        _, dJ = lag(v, tE, tV, P, np.hstack(lams))
        dJ = np.array(dJ, float).reshape(ms.size, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            G = np.where(rms[:, None] > 0, dJ / (2.0 * rms[:, None]), 0.0)
        return StationaryValues(rms, G, rho)

