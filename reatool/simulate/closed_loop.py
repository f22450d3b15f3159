"""The closed loop of plant, controller and excitation, run two ways.

One controller sample (``Ts = n_sub·dt``) is the unit of both paths:

1. the controller reads the sampled state and the measured disturbance and returns a
   command (and its next internal state);
2. limits (saturation, power limit) are applied and the command enters the actuator's
   delay line (``delay`` in whole steps of ``dt``);
3. ``n_sub`` plant steps integrate with the delayed, held input.

*symbolic*: the controller is written in CasADi, the sample is one Function and the
run its ``mapaccum`` over the samples — one compiled Function, batchable with ``map``
and differentiable with respect to the parameters.  *stepping*: the same plant part of
the sample as a Function, called from a Python loop that evaluates the controller
(MPC, Python callables).  Both use the same arithmetic and agree to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from reatool.control.base import Controller, DesignContext
from reatool.dynamics import linearize, mechanical
from reatool.errors import ComputationError, InputError
from reatool.numerics import expm_mx, jit_options, quadratic_augmented, quadratic_coefficients
from reatool.simulate.disturbance import disturbance
from reatool.simulate.options import RunOptions
from reatool.simulate.result import Result
from reatool.simulate.step import N_FLOWS, _flows, linear_view, step_function

__all__ = ["ClosedLoop", "simulate", "disturbance_preview"]

BLOWUP = 1e6
"""A run whose displacement or velocity exceeds this magnitude (m, m/s) has diverged;
outputs only need to stay finite (forces and powers are large numbers in SI)."""


def disturbance_preview(excitations: Sequence, plant):
    """The run's disturbance as a function of time, for controllers with a preview.

    Parameters
    ----------
    excitations : sequence
        The run's wind and ground-motion objects (see
        :func:`reatool.simulate.disturbance.disturbance`).
    plant : Plant

    Returns
    -------
    callable
        ``preview(t) -> w`` with ``t`` an array of times [s] (N,) and ``w`` of shape
        (N, n_w), one row per time: the layout of
        :class:`~reatool.control.mpc.MPCController`'s ``preview_source``
        (the transpose of :func:`~reatool.simulate.disturbance.disturbance`).
    """
    excitations = list(excitations)

    def preview(t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        return disturbance(excitations, plant, t).T

    return preview


class ClosedLoop:
    """A closed-loop run of a plant with one controller.

    Parameters
    ----------
    plant : Plant
        The symbolic plant (:func:`reatool.dynamics.build_plant`).
    controller : Controller
    excitations : sequence
        Wind and ground-motion objects (see :func:`reatool.simulate.disturbance`).
    options : RunOptions
    nonlinear : bool
        False: run the linearisation at rest instead of the plant.
    p : array-like, optional
        Parameter values (default ``plant.p0``).
    x0 : array-like, optional
        Initial state (default at rest).
    """

    def __init__(self, plant, controller: Controller, excitations: Sequence,
                 options: RunOptions, *, nonlinear: bool = True, p=None, x0=None):
        self.options = opt = options
        self.plant = plant
        self.p = np.asarray(plant.p0 if p is None else p, float)
        self.lin = linearize(plant, p=self.p)  # the exact discretisation uses these values
        linear = (not nonlinear) or not plant.hysteretic
        if opt.method == "rk4" and nonlinear:
            linear = False
        self.model_plant = linear_view(plant, self.lin) if linear else plant
        self.controller = controller
        self.x0 = np.zeros(plant.n_x) if x0 is None else np.asarray(x0, float)
        # controllers measure the mechanical states and design on their linearisation;
        # a preview of the run's disturbance is offered to those that look ahead (MPC)
        # (stop-gap until the lead's closed-loop core: a trial run, for the fuzzy rule
        # base, with this run's excitation, dt, sample time and delay only)
        def trial_run(c, duration, nonlinear=True):
            return simulate(plant, c, excitations, RunOptions(
                duration=duration, dt=opt.dt, sample_time=opt.Ts, delay=opt.delay),
                nonlinear=nonlinear)

        controller.design(DesignContext(plant=plant, linear=mechanical(self.lin),
                                        sample_time=opt.Ts,
                                        dt=opt.dt, delay=opt.delay,
                                        extra={"disturbance": disturbance_preview(
                                            excitations, plant)}, trial_run=trial_run))
        self.n_sub, self.N = opt.n_sub, opt.n_samples
        self.D = opt.delay_steps
        self.L = -((0 - self.D) // self.n_sub) + 1  # delay-line length in samples
        self.step = step_function(self.model_plant, opt.dt, opt.method, opt.substeps,
                                  opt.energy)
        # a drive rule of the controller that acts continuously (2-quadrant mode)
        self.actuation = self._actuation_function()
        self.applied_step = self.step if self.actuation is None else step_function(
            self.model_plant, opt.dt, "rk4", opt.substeps, opt.energy, self.actuation)
        self._build_sample()
        self._data = None

    # --- the pieces of one sample -----------------------------------------------
    def _offset(self, j: int) -> int:
        """Which delay-line entry (0: this sample's command) acts in sub-step j."""
        return -((j - self.D) // self.n_sub)

    def _actuation_function(self):
        """The controller's continuous drive rule ``u_applied = rule(u_held, x)`` as a
        CasADi Function of the full state (None without one)."""
        rule = getattr(self.controller, "actuation", None)
        if rule is None:
            return None
        pl = self.plant
        u = ca.SX.sym("u", pl.n_u)
        x = ca.SX.sym("x", self.model_plant.n_x)
        return ca.Function("actuation", [u, x], [ca.vec(rule(u, x[:pl.n_measured]))])

    def _substeps(self, x, E, buf, Wk, p, step, *extra):
        """The ``n_sub`` plant steps of one sample with the delayed, held input.

        Returns the state and energy flows after the sample and, per sub-step, the
        state, outputs, applied input and cumulative flows at its start.
        """
        h, nu, nw = self.model_plant.h, self.plant.n_u, self.plant.n_w
        xs, ys, us, es = [], [], [], []
        for j in range(self.n_sub):
            o = self._offset(j)
            uj = buf[o * nu:(o + 1) * nu]
            w3 = Wk[2 * j * nw:(2 * j + 3) * nw]
            ua = uj if self.actuation is None else self.actuation(uj, x)  # at step start
            xs.append(x)
            ys.append(h(x, ua, w3[:nw], p))
            us.append(ua)
            es.append(E)
            x, flows = step(x, uj, w3, p, *extra)
            E = E + flows
        return x, E, xs, ys, us, es

    def _build_sample(self) -> None:
        pl, nu, nw, n_sub = self.model_plant, self.plant.n_u, self.plant.n_w, self.n_sub
        nx = pl.n_x
        x = ca.SX.sym("x", nx)
        buf = ca.SX.sym("buf", nu * self.L)
        Wk = ca.SX.sym("W", nw * (2 * n_sub + 1))
        p = ca.SX.sym("p", pl.n_p)
        E = ca.SX.sym("E", N_FLOWS if self.options.energy else 0)
        xi, Ei, xs, ys, us, es = self._substeps(x, E, buf, Wk, p, self.applied_step)
        self.plant_sample = ca.Function(
            "plant_sample", [x, buf, Wk, p, E],
            [xi, Ei, ca.horzcat(*xs), ca.horzcat(*ys), ca.horzcat(*us), ca.horzcat(*es)],
            ["x", "buf", "W", "p", "E"], ["x_next", "E_next", "X", "Y", "U", "Ework"])
        # limits on the command, from the sampled state
        u = ca.SX.sym("u", nu)
        self.limit = ca.Function("limit", [u, x, p], [self._limits(u, x, p)])

    def _limits(self, u, x, p):
        opt = self.options
        if opt.force_limit is not None:
            u = ca.fmin(ca.fmax(u, -opt.force_limit), opt.force_limit)
        if opt.power_limit is not None:
            pl = self.plant
            power = ca.vertcat(*[pl.h(x, u, ca.DM.zeros(pl.n_w), p)[pl.output_index(
                f"{name.split('.')[0]}.power")] for name in pl.input_names])
            g = ca.diag(ca.jacobian(power, u))  # power = u·g(x): stroke velocity (× n)
            lim = opt.power_limit / ca.fmax(ca.fabs(g), 1e-12)
            u = ca.fmin(ca.fmax(u, -lim), lim)
        return u

    def _law_function(self) -> ca.Function:
        c, pl = self.controller, self.plant
        x = ca.SX.sym("x", pl.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", c.n_state)
        t = ca.SX.sym("t")
        u, zn = c.law(x[:pl.n_measured], w, z, t)
        return ca.Function("law", [x, w, z, t], [ca.vec(ca.SX(u)), ca.vec(ca.SX(zn))])

    # --- data -------------------------------------------------------------------
    def data(self, excitations) -> np.ndarray:
        """Disturbance on the half-step grid, one column per sample (n_w·(2n_sub+1), N)."""
        return self.data_of(excitations, self.plant, self.options)

    @staticmethod
    def data_of(excitations, plant, opt: RunOptions) -> np.ndarray:
        """:meth:`data` for a plant and run options."""
        n_sub, N = opt.n_sub, opt.n_samples
        t = np.arange(2 * n_sub * N + 1) * (opt.dt / 2)
        w = disturbance(excitations, plant, t)  # (n_w, 2 n_sub N + 1)
        idx = (2 * n_sub * np.arange(N))[:, None] + np.arange(2 * n_sub + 1)[None, :]
        return w[:, idx].transpose(1, 2, 0).reshape(N, -1).T  # column k: [w(t_k + j dt/2)]

    # --- symbolic path -------------------------------------------------------------
    def symbolic_function(self, W: np.ndarray, compile: bool = False) -> ca.Function:
        """The whole run as one Function ``run(p) -> (acc, X, Y, U, Ework)``.

        The disturbance data and initial conditions are constants of the graph.  With
        the exact discretisation (linear runs) the step matrices are numbers computed at
        this loop's parameters, so ``p`` then acts only on the outputs: map or
        differentiate over ``p`` with ``RunOptions(method="rk4")``.
        """
        c, pl, nu = self.controller, self.plant, self.plant.n_u
        law = self._law_function()
        nx, nz, nb = self.model_plant.n_x, c.n_state, nu * self.L
        ne = N_FLOWS if self.options.energy else 0
        acc = ca.SX.sym("acc", nx + nz + nb + ne)
        Wk = ca.SX.sym("W", W.shape[0])
        tk = ca.SX.sym("t")
        p = ca.SX.sym("p", pl.n_p)
        x, z = acc[:nx], acc[nx:nx + nz]
        buf, E = acc[nx + nz:nx + nz + nb], acc[nx + nz + nb:]
        u_cmd, z_next = law(x, Wk[:pl.n_w], z, tk)
        u_cmd = self.limit(u_cmd, x, p)
        buf = ca.vertcat(u_cmd, buf[:nb - nu]) if nb > nu else u_cmd
        x1, E1, X, Y, U, Ew = self.plant_sample(x, buf, Wk, p, E)
        out = ca.vertcat(ca.vec(X), ca.vec(Y), ca.vec(U), ca.vec(Ew))
        sample = ca.Function("sample", [acc, Wk, tk, p],
                             [ca.vertcat(x1, z_next, buf, E1), out])
        run = sample.mapaccum("run", self.N)
        P = ca.MX.sym("p", pl.n_p)
        acc0 = np.concatenate([self.x0, c.initial_state(), np.zeros(nb + ne)])
        tgrid = np.arange(self.N) * self.options.Ts
        A, O = run(ca.DM(acc0), ca.DM(W), ca.DM(tgrid[None, :]), P)
        opts = jit_options(compile)
        return ca.Function("closed_loop", [P], [A, O], ["p"], ["acc", "out"], opts)

    def parametric_function(self, W: np.ndarray, law=None, n_theta: int = 0,
                            compile: bool = False, *, outputs: Sequence[int] | None = None,
                            base: int | None = None) -> ca.Function:
        """The whole run as ``run(p, theta) -> (acc, out)``, differentiable in both.

        Unlike :meth:`symbolic_function`, the plant's dynamics follow ``p`` everywhere: a
        linear run's exact discretisation is rebuilt from the linearisation at rest *as a
        function of p* (the matrix exponential by scaling and squaring of a Taylor series,
        equal to ``scipy.linalg.expm`` to round-off at any ``p``); an RK4 run integrates
        ``plant.f`` with ``p`` (as :meth:`symbolic_function` does).  At ``p = self.p`` the
        outputs equal those of :meth:`symbolic_function` to round-off.

        Parameters
        ----------
        W : numpy.ndarray
            Disturbance data (:meth:`data`).
        law : callable, optional
            ``law(x, w, z, t, theta) -> (u, z_next)`` on the measured states, written with
            CasADi operations; default the controller's own ``law`` (``theta`` unused).
        n_theta : int
            Length of the controller parameter vector ``theta``.
        compile : bool
            JIT-compile with the system C compiler.
        outputs : sequence of int, optional
            Only these plant outputs (indices into ``plant.output_names``): ``out`` then
            holds, per sample, ``vec(Y[outputs])`` (len(outputs) × n_sub, column j the
            sub-step j) and nothing else — fewer outputs make reverse mode cheaper.
        base : int, optional
            ``mapaccum``'s nesting base (CasADi's default 10; a flat map, ``base`` ≥ N,
            has a cheaper reverse sweep for a few hundred samples).

        Returns
        -------
        casadi.Function
            Inputs ``p`` (n_p), ``theta`` (n_theta); outputs ``acc`` and ``out`` laid out
            as those of :meth:`symbolic_function` (or as ``outputs`` says).
        """
        if self.actuation is not None:
            raise InputError(f"controller {self.controller.name!r} acts through a "
                             "continuous drive rule (2-quadrant mode): its run is not "
                             "differentiated", key=f"controller.{self.controller.name}")
        c, pl, nu = self.controller, self.plant, self.plant.n_u
        nx, nz, nb = self.model_plant.n_x, c.n_state, nu * self.L
        ne = N_FLOWS if self.options.energy else 0
        x = ca.SX.sym("x", pl.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", nz)
        t = ca.SX.sym("t")
        th = ca.SX.sym("theta", n_theta)
        if law is None:
            u_law, z_law = c.law(x[:pl.n_measured], w, z, t)
        else:
            u_law, z_law = law(x[:pl.n_measured], w, z, t, th)
        law_f = ca.Function("law", [x, w, z, t, th],
                            [ca.vec(ca.SX(u_law)), ca.vec(ca.SX(z_law))])
        step, n_d, d_of_p = self._differentiable_step()
        acc = ca.SX.sym("acc", nx + nz + nb + ne)
        Wk = ca.SX.sym("W", W.shape[0])
        tk = ca.SX.sym("t")
        p = ca.SX.sym("p", pl.n_p)
        Dk = ca.SX.sym("D", n_d)
        xk, zk = acc[:nx], acc[nx:nx + nz]
        buf, E = acc[nx + nz:nx + nz + nb], acc[nx + nz + nb:]
        u_cmd, z_next = law_f(xk, Wk[:pl.n_w], zk, tk, th)
        u_cmd = self.limit(u_cmd, xk, p)
        buf = ca.vertcat(u_cmd, buf[:nb - nu]) if nb > nu else u_cmd
        xi, Ei, xs, ys, us, es = self._substeps(xk, E, buf, Wk, p, step, Dk)
        if outputs is None:
            out = ca.vertcat(ca.vec(ca.horzcat(*xs)), ca.vec(ca.horzcat(*ys)),
                             ca.vec(ca.horzcat(*us)), ca.vec(ca.horzcat(*es)))
        else:
            out = ca.vec(ca.horzcat(*ys)[list(outputs), :])
        sample = ca.Function("sample", [acc, Wk, tk, p, Dk, th],
                             [ca.vertcat(xi, z_next, buf, Ei), out])
        run = sample.mapaccum("run", self.N, [0], [0],
                              {} if base is None else {"base": int(base)})
        P = ca.MX.sym("p", pl.n_p)
        TH = ca.MX.sym("theta", n_theta)
        acc0 = np.concatenate([self.x0, c.initial_state(), np.zeros(nb + ne)])
        tgrid = np.arange(self.N) * self.options.Ts
        A, O = run(ca.DM(acc0), ca.DM(W), ca.DM(tgrid[None, :]), P, d_of_p(P), TH)
        opts = jit_options(compile)
        return ca.Function("closed_loop_p", [P, TH], [A, O], ["p", "theta"],
                           ["acc", "out"], opts)

    def _differentiable_step(self):
        """``(step(x, u, w3, p, D) -> (x_next, flows), n_D, D_of_p)``: the plant step with
        its discretisation data ``D`` as an input, and ``D`` as an MX function of ``p``
        (empty for RK4, whose step reads ``p`` directly)."""
        mp, opt = self.model_plant, self.options
        linear = getattr(mp, "linear", None) is not None
        method = opt.method
        if method == "auto":
            method = "exact" if linear else "rk4"
        if method != "exact":
            rk = step_function(mp, opt.dt, method, opt.substeps, opt.energy)
            x, u = ca.SX.sym("x", mp.n_x), ca.SX.sym("u", mp.n_u)
            w3, p = ca.SX.sym("w3", 3 * mp.n_w), ca.SX.sym("p", mp.n_p)
            D = ca.SX.sym("D", 0)
            x1, e = rk(x, u, w3, p)
            f = ca.Function("plant_step_p", [x, u, w3, p, D], [x1, e])
            return f, 0, lambda P: ca.MX(0, 1)
        return _exact_parametric(self.plant, mp, opt.dt, opt.energy)

    def run(self, excitations, path: str = "auto", compile: bool = False) -> Result:
        """Run the closed loop.

        Parameters
        ----------
        excitations : sequence
        path : {"auto", "symbolic", "stepping"}
            ``auto``: symbolic for symbolic controllers.
        compile : bool
            JIT-compile the symbolic run with the system C compiler.
        """
        W = self.data(excitations)
        if path == "auto":
            path = "symbolic" if self.controller.symbolic else "stepping"
        if path == "symbolic":
            if not self.controller.symbolic:
                raise ValueError(f"controller {self.controller.name!r} is not symbolic")
            F = self.symbolic_function(W, compile=compile)
            A, O = F(self.p)
            A, O = np.array(A), np.array(O)
            final = A[:, -1]
        else:
            O, final = self._stepping(W)
        return self._result(O, final, path)

    def command(self, law, x, w, z, t):
        """One controller sample evaluated from Python, with the limits applied.

        Parameters
        ----------
        law : casadi.Function or None
            :meth:`_law_function` for a symbolic controller; None to call ``law`` of a
            numeric one (MPC, Python callables) on the measured states.
        x, w, z, t
            Plant state, measured disturbance, controller state, time.

        Returns
        -------
        u, z_next : numpy.ndarray
        """
        c = self.controller
        if law is not None:
            u, zn = law(x, w, z, t)
            u, zn = np.array(u).ravel(), np.array(zn).ravel()
        else:
            u, zn = c.law(x[:self.plant.n_measured], w, z, t)
            u, zn = np.asarray(u, float).ravel(), np.asarray(zn, float).ravel()
        return np.array(self.limit(u, x, self.p)).ravel(), zn

    def _stepping(self, W: np.ndarray):
        def advance(x, buf, w, E, extra):
            x1, E1, *blocks = self.plant_sample(x, buf, w, self.p, E)
            return x1, E1, extra, blocks

        return self.stepping_loop(W, advance, np.zeros(0))

    def stepping_loop(self, W: np.ndarray, advance, extra0: np.ndarray):
        """The stepping path: controller samples from Python, the plant part by ``advance``.

        Parameters
        ----------
        W : numpy.ndarray
            Disturbance data, one column per sample (:meth:`data`).
        advance : callable
            ``advance(x, buf, W[:, k], E, extra) -> (x_next, E_next, extra_next, blocks)``
            with ``blocks`` the per-sub-step records (X, Y, U, Ework, …); ``extra`` is
            any further state the caller integrates (an electrical model's).
        extra0 : numpy.ndarray
            Its initial value.

        Returns
        -------
        O, final : numpy.ndarray
            Records, one column per sample, and ``[x, z, buf, E, extra]`` at the end.
        """
        c, pl, nu = self.controller, self.plant, self.plant.n_u
        law = self._law_function() if c.symbolic else None
        x, z = self.x0.copy(), np.asarray(c.initial_state(), float)
        buf = np.zeros(nu * self.L)
        E = np.zeros(N_FLOWS if self.options.energy else 0)
        extra = np.asarray(extra0, float)
        outs = []
        for k in range(self.N):
            u, zn = self.command(law, x, W[:pl.n_w, k], z, k * self.options.Ts)
            buf = np.concatenate([u, buf[:buf.size - nu]])
            x1, E1, extra1, blocks = advance(x, buf, W[:, k], E, extra)
            outs.append(np.concatenate([np.array(b).ravel(order="F") for b in blocks]))
            x, z, E = np.array(x1).ravel(), zn, np.array(E1).ravel()
            extra = np.array(extra1).ravel()
            if not np.all(np.isfinite(x)) or np.abs(x).max() > BLOWUP:
                break
        return np.array(outs).T, np.concatenate([x, z, buf, E, extra])

    def _result(self, O: np.ndarray, final: np.ndarray, path: str) -> Result:
        pl, n_sub = self.plant, self.n_sub
        nx, ny, nu = self.model_plant.n_x, pl.n_y, pl.n_u
        ne = N_FLOWS if self.options.energy else 0
        sizes = [nx, ny, nu, ne]
        cols = O.shape[1]
        blocks, r = [], 0
        for s in sizes:
            blk = O[r:r + s * n_sub, :].reshape(s, n_sub, cols, order="F")
            blocks.append(blk.transpose(2, 1, 0).reshape(cols * n_sub, s))
            r += s * n_sub
        X, Y, U, Ew = blocks
        t = np.arange(X.shape[0]) * self.options.dt
        nz, nb = self.controller.n_state, nu * self.L
        x_final = final[:nx]
        E_final = final[nx + nz + nb:]
        work = np.vstack([Ew, E_final[None, :]]) if ne else np.zeros((X.shape[0] + 1, 0))
        res = Result(self.controller.name, t, X, Y, U, work, x_final, list(pl.state_names),
                     list(pl.output_names), list(pl.input_names), self.options.dt,
                     {"path": path, "sample_time": self.options.Ts,
                      "delay": self.options.delay})
        _check_divergence(res)
        return res


def _exact_parametric(plant, mp, dt: float, energy: bool):
    """The exact step of a linear view with its matrices functions of ``p`` (see
    :func:`reatool.numerics.zoh_quadratic` for the augmented exponential)."""
    nx, nu, nw = mp.n_x, mp.n_u, mp.n_w
    xs, us, ws, ps = plant.x, plant.u, plant.w, plant.p
    xdot = plant.f(xs, us, ws, ps)
    jac = ca.Function("AB", [xs, us, ws, ps], [ca.jacobian(xdot, xs), ca.jacobian(xdot, us),
                                                ca.jacobian(xdot, ws)])
    o = nx + nu
    L = quadratic_coefficients(nw, dt)
    A0, B0, H0 = (np.array(m) for m in jac(np.zeros(nx), np.zeros(nu), np.zeros(nw), mp.p0))
    M0 = quadratic_augmented(A0, B0, H0)
    Mc = M0.copy()
    Mc[:nx] = 0.0
    z3 = (ca.DM.zeros(nx), ca.DM.zeros(nu), ca.DM.zeros(nw))

    def d_of_p(P):
        A, B, H = jac(*z3, P)
        top = ca.horzcat(A, B, H, ca.MX.zeros(nx, 2 * nw))
        M = ca.vertcat(top, ca.MX(ca.DM(Mc[nx:])))
        parts = []
        for tau in (dt, 0.5 * dt):
            norm0 = float(np.abs(M0 * tau).sum(axis=0).max())
            E = expm_mx(M * tau, norm0)[:nx, :]
            parts += [ca.vec(E[:, :nx]), ca.vec(E[:, nx:o]),
                      ca.vec(ca.mtimes(E[:, o:], ca.DM(L)))]
        return ca.vertcat(*parts)

    sizes = [nx * nx, nx * nu, nx * 3 * nw] * 2
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    w3 = ca.SX.sym("w3", 3 * nw)
    p = ca.SX.sym("p", mp.n_p)
    D = ca.SX.sym("D", sum(sizes))
    mats, r = [], 0
    for s, cols in zip(sizes, [nx, nu, 3 * nw] * 2, strict=True):
        mats.append(ca.reshape(D[r:r + s], nx, cols))
        r += s
    P1, U1, W1, Pm, Um, Wm = mats
    x1 = ca.mtimes(P1, x) + ca.mtimes(U1, u) + ca.mtimes(W1, w3)
    if energy:
        xm = ca.mtimes(Pm, x) + ca.mtimes(Um, u) + ca.mtimes(Wm, w3)
        wa, wm, wb = w3[:nw], w3[nw:2 * nw], w3[2 * nw:]
        e = dt / 6 * (_flows(mp, x, u, wa, p) + 4 * _flows(mp, xm, u, wm, p)
                      + _flows(mp, x1, u, wb, p))
    else:
        e = ca.SX.zeros(0)
    f = ca.Function("plant_step_p", [x, u, w3, p, D], [x1, e])
    return f, sum(sizes), d_of_p


def _check_divergence(res: Result) -> None:
    bad = ~np.isfinite(res.y)
    badx = ~np.isfinite(res.x) | (np.abs(res.x) > BLOWUP)
    rows = np.flatnonzero(bad.any(axis=1) | badx.any(axis=1))
    if rows.size == 0 and len(res.t) * res.dt + 1e-12 >= res.info.get("duration", 0):
        return
    if rows.size == 0:
        i = len(res.t) - 1
    else:
        i = rows[0]
    cols = np.flatnonzero(bad[i])
    if cols.size:
        name = res.output_names[cols[0]]
        value = res.y[i, cols[0]]
    else:
        j = np.flatnonzero(badx[i])[0]
        name, value = res.state_names[j], res.x[i, j]
    raise ComputationError(
        f"the run with controller {res.controller!r} diverged at t = {res.t[i]:.4g} s: "
        f"{name} = {value:.3g} (SI); is the feedback unstable?")


def simulate(plant, controller: Controller, excitations: Sequence, options: RunOptions, *,
             nonlinear: bool = True, path: str = "auto", compile: bool = False,
             p=None, x0=None) -> Result:
    """Run one closed loop (see :class:`ClosedLoop`).

    Parameters
    ----------
    plant : Plant
    controller : Controller
    excitations : sequence
        Wind and ground-motion objects acting together.
    options : RunOptions
    nonlinear : bool
        False: run the linearised plant.
    path : {"auto", "symbolic", "stepping"}
    compile : bool
        JIT-compile the symbolic run.
    p, x0 : array-like, optional
        Parameter values and initial state.

    Returns
    -------
    Result
    """
    loop = ClosedLoop(plant, controller, excitations, options, nonlinear=nonlinear, p=p, x0=x0)
    return loop.run(excitations, path=path, compile=compile)
