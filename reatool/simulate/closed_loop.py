"""The closed loop of plant, designed controller and actuator model: the run engine.

One controller sample (``Ts = n_sub·dt``) is the unit of every run:

1. the controller reads the sampled state and the measured disturbance and returns a
   command (and its next internal state);
2. limits (saturation, power limit) are applied and the command enters the actuator's
   delay line (``delay`` in whole steps of ``dt``);
3. ``n_sub`` integration steps, each handing the delayed, held command to the actuator
   model (:mod:`reatool.simulate.actuator`), which applies it and integrates the plant.

The run state between samples and the per-step records are laid out by one
:class:`~reatool.simulate.layout.RunLayout`.  Two engine paths share that one sample:

*symbolic*: the controller is written in CasADi, the sample is one Function and the run
its ``mapaccum`` over the samples — one Function, batchable with ``map`` and
differentiable with respect to the parameters (:meth:`ClosedLoop.function`,
:meth:`ClosedLoop.differentiable_function`).  A linear plant enters that graph as
constant matrices (one matrix–vector product per step, :mod:`~reatool.simulate.matrices`),
expanded into scalar operations only for small models.  *stepping*: a Python loop over
the samples that evaluates the controller (MPC, Python callables; :meth:`ClosedLoop.
stepping`); where the plant part has a matrix form it is stepped with numpy (BLAS) for
many columns at once (:mod:`~reatool.simulate.engine`), else its sample Function is
called.  *compiled*: that matrix-form loop as C, with the controller's generated code
(:mod:`~reatool.simulate.cloop`).  All paths use the same arithmetic and agree to
round-off.  :meth:`ClosedLoop.run` chooses the path and engine by the size of the
problem (:meth:`ClosedLoop.engine`), :meth:`ClosedLoop.run_batch` runs many columns
(records, parameter sets) in one call.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import cached_property

import casadi as ca
import numpy as np

from reatool.control.base import Controller
from reatool.dynamics import linearize
from reatool.errors import ComputationError, InputError
from reatool.numerics import blas_threads, compile_function, compiler_available
from reatool.simulate.actuator import Actuator, actuator_for
from reatool.simulate.cloop import CLoop
from reatool.simulate.diagnosis import divergence_hint
from reatool.simulate.disturbance import sample_data, step_data
from reatool.simulate.engine import EXPAND_STATES, MatrixLoop
from reatool.simulate.layout import BLOWUP, RunLayout, RunState, first_divergence
from reatool.simulate.matrices import LoopMatrices, loop_matrices
from reatool.simulate.modal import ModalLoop
from reatool.simulate.options import RunOptions
from reatool.simulate.result import Result
from reatool.simulate.rows import RowCall
from reatool.simulate.step import (
    N_FLOWS,
    flow_terms,
    linear_view,
    parametric_step,
    step_function,
    uses_linear_model,
)

__all__ = ["ClosedLoop", "PATHS", "ENGINES"]

PATHS = ("auto", "symbolic", "stepping", "compiled", "modal")
ENGINES = ("vm", "jit", "blas", "compiled", "modal")
"""How a run was computed (``Result.info["engine"]``): ``vm`` — CasADi's virtual
machine (the symbolic run Function, or the stepping loop's plant Function); ``jit`` —
the symbolic run Function compiled by the system C compiler; ``blas`` — the stepping loop
with the plant part in matrix form (numpy/BLAS products); ``compiled`` — that loop
compiled as C together with the controller's generated code; ``modal`` — a linear loop
under an affine command stepped mode by mode (:mod:`~reatool.simulate.modal`)."""

MODAL_STATES = EXPAND_STATES
"""Above this many states ``auto`` may choose the ``modal`` engine (below, the stepping
engines give the symbolic graph's bits: :data:`~reatool.simulate.engine.EXPAND_STATES`)."""



class ClosedLoop:
    """A closed-loop run of a plant with one designed controller.

    Parameters
    ----------
    plant : Plant
        The symbolic plant (:func:`reatool.dynamics.build_plant`).
    controller : Controller
        A designed controller (:func:`reatool.simulate.design`).
    options : RunOptions
    nonlinear : bool
        False: run the linearisation at rest instead of the plant.
    p : array-like, optional
        Parameter values (default ``plant.p0``).
    x0 : array-like, optional
        Initial state (default at rest).
    actuator : Actuator, optional
        The actuator model (default: ideal, or the controller's continuous drive rule).
    t0 : float
        Time of the first sample [s] (a run continued from another one).

    Examples
    --------
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> opts = rt.RunOptions(duration=2.0, dt=0.01, sample_time=0.1)
    >>> lq = rt.design(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1), opts, nonlinear=False)
    >>> loop = rt.ClosedLoop(plant, lq, opts, nonlinear=False)
    >>> res = loop.run([rt.Wind("9.75 kip", "1 rad/s")])
    >>> res.x.shape                 # 200 steps of 0.01 s, 4 states
    (200, 4)
    """

    def __init__(self, plant, controller: Controller, options: RunOptions, *,
                 nonlinear: bool = True, p=None, x0=None, actuator: Actuator | None = None,
                 t0: float = 0.0):
        if not getattr(controller, "designed", True):
            raise ValueError(f"controller {controller.name!r} is not designed; design it "
                             "first (reatool.simulate.design) or use reatool.simulate")
        self.options = opt = options
        self.plant = plant
        self.controller = controller
        self.t0 = float(t0)
        self.p = np.asarray(plant.p0 if p is None else p, float)
        self.lin = linearize(plant, p=self.p)  # the exact discretisation uses these values
        self.nonlinear = bool(nonlinear)
        self.linear = uses_linear_model(plant, nonlinear, opt.method)
        lossy = plant.screw_losses(self.p)
        if lossy and not self.nonlinear:
            raise InputError(f"the ball screw of {', '.join(lossy)} loses energy (efficiency "
                             "below 1), which the plant linearised at rest drops: run with "
                             "nonlinear = true", key="nonlinear")
        if lossy:  # lossy only at these parameters: integrate the plant's own f
            self.linear = False
        self.model_plant = linear_view(plant, self.lin) if self.linear else plant
        self.x0 = np.zeros(plant.n_x) if x0 is None else np.asarray(x0, float)
        self.n_sub, self.N = opt.n_sub, opt.n_samples
        self.D = opt.delay_steps
        self.L = -((0 - self.D) // self.n_sub) + 1  # delay-line length in samples
        self.actuator = (actuator_for(controller, plant, self.model_plant.n_x)
                         if actuator is None else actuator)
        nu = plant.n_u
        ne = N_FLOWS if opt.energy else 0
        self.layout = RunLayout(
            self.model_plant.n_x, controller.n_state, nu * self.L, ne,
            self.actuator.n_state,
            (("X", self.model_plant.n_x), ("Y", plant.n_y), ("U", nu), ("Ework", ne))
            + tuple(self.actuator.records), self.n_sub)

    # --- the pieces of one sample -----------------------------------------------
    @cached_property
    def step(self) -> ca.Function:
        """The plant step ``(x_next, flows) = step(x, u, w3, p)`` (symbolic; exact for a
        linear run, RK4 otherwise: :func:`reatool.simulate.step.step_function`)."""
        opt = self.options
        return step_function(self.model_plant, opt.dt, opt.method, opt.substeps,
                             opt.energy, self.actuator.stage_rule)

    @cached_property
    def matrices(self) -> LoopMatrices | None:
        """The plant part in matrix form (:func:`reatool.simulate.matrices.loop_matrices`),
        or None: an actuator model other than the ideal one, a continuous drive rule, or a
        plant without one."""
        if type(self.actuator) is not Actuator:
            return None
        opt = self.options
        return loop_matrices(self.plant, self.model_plant, self.lin, opt.dt, opt.method,
                             opt.substeps, opt.energy, self.p)

    def offset(self, j: int) -> int:
        """Which delay-line entry (0: this sample's command) acts in sub-step ``j``."""
        return -((j - self.D) // self.n_sub)

    def _steps(self, x, E, a, buf, Wk, p, pa, step, *extra, outputs=None):
        """The ``n_sub`` integration steps of one sample with the delayed, held input.

        ``outputs(x, u, w, p)``: the outputs of a step (default the plant's ``h``).
        Returns the state, flows and actuator state after the sample and the per-step
        records ``{name: [column per step]}``.
        """
        h = self.model_plant.h if outputs is None else outputs
        nu, nw = self.plant.n_u, self.plant.n_w
        rec = {name: [] for name, _ in self.layout.records}
        act = self.actuator
        for j in range(self.n_sub):
            o = self.offset(j)
            uj = buf[o * nu:(o + 1) * nu]
            w3 = Wk[2 * j * nw:(2 * j + 3) * nw]
            rec["X"].append(x)
            rec["Ework"].append(E)

            def integrate(u, x=x, w3=w3):
                return step(x, u, w3, p, *extra)

            ua, x, flows, a, extra_rec = act.apply(uj, x, a, params=pa, p=p, w3=w3,
                                                   integrate=integrate)
            rec["Y"].append(h(rec["X"][-1], ua, w3[:nw], p))
            rec["U"].append(ua)
            for (name, _), col in zip(act.records, extra_rec, strict=True):
                rec[name].append(col)
            E = E + flows
        return x, E, a, rec

    @cached_property
    def plant_sample(self) -> ca.Function:
        """The plant part of one sample ``(x, buf, W, p, E, a, pa) -> (x_next, E_next,
        a_next, records)``: the integration steps with the delayed, held input.

        With a matrix form of an exact step, built from its constant matrices (MX;
        expanded into scalar operations up to :data:`EXPAND_STATES` states).
        """
        pl, nw, n_sub = self.model_plant, self.plant.n_w, self.n_sub
        lay = self.layout
        mats = self.matrices
        matrix = mats is not None and mats.kind == "exact"
        S = ca.MX if matrix else ca.SX
        x = S.sym("x", pl.n_x)
        buf = S.sym("buf", lay.n_buf)
        Wk = S.sym("W", nw * (2 * n_sub + 1))
        p = S.sym("p", pl.n_p)
        E = S.sym("E", lay.n_e)
        a = S.sym("a", lay.n_a)
        pa = S.sym("pa", self.actuator.params().size)
        if matrix:
            x1, E1, a1, rec = self._steps(x, E, a, buf, Wk, p, pa, self._matrix_step(mats),
                                          outputs=self._matrix_outputs(mats))
        else:
            x1, E1, a1, rec = self._steps(x, E, a, buf, Wk, p, pa, self.step)
        f = ca.Function("plant_sample", [x, buf, Wk, p, E, a, pa],
                        [x1, E1, a1, lay.record_column(rec)],
                        ["x", "buf", "W", "p", "E", "a", "pa"],
                        ["x_next", "E_next", "a_next", "records"])
        return f.expand() if matrix and pl.n_x <= EXPAND_STATES else f

    def _matrix_step(self, mats: LoopMatrices) -> Callable:
        """The exact step with its constant matrices: ``(x, u, w3, p) -> (x_next, flows)``
        (MX), the flows by Simpson's rule as :func:`~reatool.simulate.step.step_function`."""
        DM, nw, dt = ca.DM, self.plant.n_w, self.options.dt
        P1, U1, W1, Pm, Um, Wm = (DM(m) for m in (mats.P1, mats.U1, mats.W1, mats.Pm,
                                                   mats.Um, mats.Wm))
        energy = self.layout.n_e > 0
        pl = self.model_plant

        def step(x, u, w3, p):
            x1 = ca.mtimes(P1, x) + ca.mtimes(U1, u) + ca.mtimes(W1, w3)
            if not energy:
                return x1, ca.MX(0, 1)
            xm = ca.mtimes(Pm, x) + ca.mtimes(Um, u) + ca.mtimes(Wm, w3)
            wa, wm, wb = w3[:nw], w3[nw:2 * nw], w3[2 * nw:]
            e = dt / 6 * (flow_terms(pl, x, u, wa, p) + 4 * flow_terms(pl, xm, u, wm, p)
                          + flow_terms(pl, x1, u, wb, p))
            return x1, e

        return step

    def _matrix_outputs(self, mats: LoopMatrices) -> Callable:
        """``(x, u, w, p) -> y`` with the constant output matrices (MX); the products of
        two linear rows as products, other rows that are not linear from the plant's own
        expressions."""
        om = mats.outputs
        C, D, Dw = ca.DM(om.C), ca.DM(om.D), ca.DM(om.Dw)

        def outputs(x, u, w, p):
            y = ca.mtimes(C, x) + ca.mtimes(D, u) + ca.mtimes(Dw, w)
            for r, a, b in om.products:
                y[r] = y[a] * y[b]
            if om.rows:
                y[om.rows] = om.h_rows(x, u, w, p)
            return y

        return outputs

    @cached_property
    def limit(self) -> ca.Function:
        """The limits on the command from the sampled state: ``limit(u, x, p)``."""
        u = ca.SX.sym("u", self.plant.n_u)
        x = ca.SX.sym("x", self.model_plant.n_x)
        p = ca.SX.sym("p", self.plant.n_p)
        return ca.Function("limit", [u, x, p], [self._limits(u, x, p)])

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

    def law_function(self, law: Callable | None = None, n_theta: int = 0) -> ca.Function:
        """The controller's sample law as a Function ``(x, w, z, t, theta) -> (u, z_next)``
        of the full plant state (the controller reads the measured part).

        Parameters
        ----------
        law : callable, optional
            ``law(x, w, z, t, theta) -> (u, z_next)`` on the measured states, written with
            CasADi operations; default the controller's own ``law`` (``theta`` unused).
        n_theta : int
            Length of ``theta``.
        """
        c, pl = self.controller, self.plant
        x = ca.SX.sym("x", pl.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", c.n_state)
        t = ca.SX.sym("t")
        th = ca.SX.sym("theta", n_theta)
        if law is None:
            u, zn = c.law(x[:pl.n_measured], w, z, t)
        else:
            u, zn = law(x[:pl.n_measured], w, z, t, th)
        return ca.Function("law", [x, w, z, t, th], [ca.vec(ca.SX(u)), ca.vec(ca.SX(zn))],
                           ["x", "w", "z", "t", "theta"], ["u", "z_next"])

    # --- data -------------------------------------------------------------------
    def data(self, excitations: Sequence) -> np.ndarray:
        """Disturbance on the half-step grid, one column per sample
        (:func:`reatool.simulate.disturbance.sample_data`)."""
        return sample_data(excitations, self.plant, self.options, self.t0)

    def data_shape(self) -> tuple[int, int]:
        """The shape of :meth:`data`: ``(n_w·(2 n_sub + 1), n_samples)``."""
        return self.plant.n_w * (2 * self.n_sub + 1), self.N

    def initial_state(self, initial: RunState | None = None) -> np.ndarray:
        """The run-state vector at the first sample: at rest (``x0``), the controller's
        and actuator's initial states — or a given :class:`RunState`."""
        if initial is not None:
            return initial.vector()
        lay = self.layout
        return lay.pack(self.x0, self.controller.initial_state(), np.zeros(lay.n_buf),
                        np.zeros(lay.n_e), self.actuator.initial_state())

    def _times(self) -> np.ndarray:
        t = np.arange(self.N) * self.options.Ts
        return t + self.t0 if self.t0 else t

    # --- symbolic path -------------------------------------------------------------
    def _sample(self, law_f: ca.Function, step, n_d: int, n_theta: int,
                outputs: Sequence[int] | None) -> ca.Function:
        """One sample ``(acc, W, t, p[, pa][, D][, theta]) -> (acc_next, records)``; the
        inputs in brackets only where they are not empty (empty inputs make CasADi's
        ``mapaccum`` slower to build and its generated code warn)."""
        lay, pl, nu = self.layout, self.plant, self.plant.n_u
        # the plant's sample may keep its matrix products (MX): then so does this one
        S = ca.MX if step is None and not self.plant_sample.is_a("SXFunction") else ca.SX
        acc = S.sym("acc", lay.size)
        Wk = S.sym("W", pl.n_w * (2 * self.n_sub + 1))
        tk = S.sym("t")
        p = S.sym("p", pl.n_p)
        pa = S.sym("pa", self.actuator.params().size)
        Dk = S.sym("D", n_d)
        th = S.sym("theta", n_theta)
        b = lay.split(acc)
        u_cmd, z_next = law_f(b["x"], Wk[:pl.n_w], b["z"], tk, th)
        u_cmd = self.limit(u_cmd, b["x"], p)
        nb = lay.n_buf
        buf = ca.vertcat(u_cmd, b["buf"][:nb - nu]) if nb > nu else u_cmd
        if step is None:
            x1, E1, a1, out = self.plant_sample(b["x"], buf, Wk, p, b["E"], b["a"], pa)
        else:
            x1, E1, a1, rec = self._steps(b["x"], b["E"], b["a"], buf, Wk, p, pa, step, Dk)
            if outputs is None:
                out = lay.record_column(rec)
            else:
                out = ca.vec(ca.horzcat(*rec["Y"])[list(outputs), :])
        inputs = [acc, Wk, tk, p] + [v for v in (pa, Dk, th) if v.numel()]
        f = ca.Function("sample", inputs, [lay.pack(x1, z_next, buf, E1, a1), out])
        return f.expand() if S is ca.MX and lay.n_x <= EXPAND_STATES else f

    def function(self, W: np.ndarray, compile: bool = False,
                 initial: RunState | None = None) -> ca.Function:
        """The whole run as one Function ``run(p, pa) -> (acc, out)``.

        ``acc`` (run state after each sample, one column per sample) and ``out`` (the
        records, one column per sample) are laid out by :attr:`layout`.  The
        disturbance data and initial conditions are constants of the graph.  With the
        exact discretisation (linear runs) the step matrices are numbers computed at this
        loop's parameters, so ``p`` then acts only on the outputs: map or differentiate
        over ``p`` with ``RunOptions(method="rk4")`` or :meth:`differentiable_function`.

        Parameters
        ----------
        W : numpy.ndarray
            Disturbance data (:meth:`data`).
        compile : bool
            Compile with the system C compiler (cached by the graph:
            :func:`reatool.numerics.compile_function`).
        initial : RunState, optional
            Start from this state instead of rest.
        """
        if not self.controller.symbolic:
            raise ValueError(f"controller {self.controller.name!r} is not symbolic")
        sample = self._sample(self.law_function(), None, 0, 0, None)
        run = sample.mapaccum("run", self.N)
        P = ca.MX.sym("p", self.plant.n_p)
        PA = ca.MX.sym("pa", self.actuator.params().size)
        args = [ca.DM(self.initial_state(initial)), ca.DM(W), ca.DM(self._times()[None, :]),
                P] + ([PA] if PA.numel() else [])
        A, O = run(*args)
        F = ca.Function("closed_loop", [P, PA], [A, O], ["p", "pa"], ["acc", "out"])
        return compile_function(F) if compile else F

    def differentiable_function(self, W: np.ndarray | None, law: Callable | None = None,
                                n_theta: int = 0, compile: bool = False, *,
                                outputs: Sequence[int] | None = None,
                                base: int | None = None) -> ca.Function:
        """The whole run as ``run(p, theta) -> (acc, out)``, differentiable in both.

        Unlike :meth:`function`, the plant's dynamics follow ``p`` everywhere: a linear
        run's exact discretisation is rebuilt from the linearisation at rest *as a
        function of p* (:func:`reatool.simulate.step.parametric_step`); an RK4 run
        integrates ``plant.f`` with ``p``.  At ``p = self.p`` the outputs equal those of
        :meth:`function` to round-off.

        Parameters
        ----------
        W : numpy.ndarray or None
            Disturbance data (:meth:`data`), fixed in the graph; None: the data become
            the function's third input ``w`` (the shape :meth:`data` returns), so that
            one graph serves many excitations (``F.map`` over cases, each case's data
            a block of columns).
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
            sub-step j) and nothing else — fewer outputs make reverse mode cheaper
            (:meth:`output_history` reads either layout).
        base : int, optional
            ``mapaccum``'s nesting base (CasADi's default 10).

        Returns
        -------
        casadi.Function
            Inputs ``p`` (n_p), ``theta`` (n_theta) and, with ``W = None``, ``w``;
            outputs ``acc`` and ``out``.
        """
        if not self.actuator.differentiable:
            raise InputError(f"controller {self.controller.name!r} acts through an actuator "
                             "model that is not differentiated (a continuous drive rule or "
                             "an electrical drive)", key=f"controller.{self.controller.name}")
        opt = self.options
        step, n_d, d_of_p = parametric_step(self.plant, self.model_plant, opt.dt, opt.method,
                                            opt.substeps, opt.energy)
        sample = self._sample(self.law_function(law, n_theta), step, n_d, n_theta, outputs)
        run = sample.mapaccum("run", self.N, [0], [0],
                              {} if base is None else {"base": int(base)})
        P = ca.MX.sym("p", self.plant.n_p)
        TH = ca.MX.sym("theta", n_theta)
        WS = ca.MX.sym("w", *self.data_shape()) if W is None else ca.DM(W)
        args = [ca.DM(self.initial_state()), WS, ca.DM(self._times()[None, :]), P]
        args += [d_of_p(P)] if n_d else []
        args += [TH] if n_theta else []
        A, O = run(*args)
        ins, names = ([P, TH], ["p", "theta"]) if W is not None else \
            ([P, TH, WS], ["p", "theta", "w"])
        F = ca.Function("closed_loop_p", ins, [A, O], names, ["acc", "out"])
        return compile_function(F) if compile else F

    def output_history(self, O, output: int, outputs: Sequence[int] | None = None):
        """One output's time history (1 × n_samples·n_sub) from a run's ``out``.

        Parameters
        ----------
        O : numpy.ndarray or casadi.MX
            The ``out`` of :meth:`function` or :meth:`differentiable_function`.
        output : int
            Index into ``plant.output_names``.
        outputs : sequence of int, optional
            The ``outputs`` the run was built with (default: the full layout).
        """
        if outputs is None:
            return self.layout.record_matrix(O, "Y")[output, :]
        rows = list(outputs)
        M = O.shape[1] * self.n_sub
        if isinstance(O, ca.SX | ca.MX | ca.DM):
            Y = ca.reshape(O, len(rows), M)
        else:
            Y = np.reshape(O, (len(rows), M), order="F")
        return Y[rows.index(output), :]

    # --- stepping path ----------------------------------------------------------------
    def command(self, law: ca.Function | None, x, w, z, t):
        """One controller sample evaluated from Python, with the limits applied.

        Parameters
        ----------
        law : casadi.Function or None
            :meth:`law_function` for a symbolic controller; None to call ``law`` of a
            numeric one (MPC, Python callables) on the measured states.
        x, w, z, t
            Plant state, measured disturbance, controller state, time.

        Returns
        -------
        u, z_next : numpy.ndarray
        """
        c = self.controller
        if law is not None:
            u, zn = law(x, w, z, t, np.zeros(0))
            u, zn = np.array(u).ravel(), np.array(zn).ravel()
        else:
            u, zn = c.law(x[:self.plant.n_measured], w, z, t)
            u, zn = np.asarray(u, float).ravel(), np.asarray(zn, float).ravel()
        return np.array(self.limit(u, x, self.p)).ravel(), zn

    def stepping(self, W: np.ndarray, initial: RunState | None = None,
                 actuator_params: np.ndarray | None = None, n_samples: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The stepping path with the plant's sample Function: controller samples from
        Python, the plant part in CasADi (for runs without a matrix form; :meth:`run`
        steps those with one through :meth:`run_columns`).

        Returns
        -------
        O, final : numpy.ndarray
            Records, one column per sample (:attr:`layout`), and the run state at the
            end; the loop stops after a sample whose state diverged.
        """
        c, nu, lay = self.controller, self.plant.n_u, self.layout
        law = self.law_function() if c.symbolic else None
        b = lay.split(self.initial_state(initial))
        x, z, buf, E, a = (np.array(b[k], float) for k in ("x", "z", "buf", "E", "a"))
        pa = self.actuator.params() if actuator_params is None else actuator_params
        times = self._times()
        outs = []
        for k in range(self.N if n_samples is None else n_samples):
            u, zn = self.command(law, x, W[:self.plant.n_w, k], z, times[k])
            buf = np.concatenate([u, buf[:buf.size - nu]])
            x1, E1, a1, rec = self.plant_sample(x, buf, W[:, k], self.p, E, a, pa)
            outs.append(np.array(rec).ravel())
            x, z, E, a = (np.array(v).ravel() for v in (x1, zn, E1, a1))
            if not np.all(np.isfinite(x)) or np.abs(x).max() > BLOWUP:
                break
        return np.array(outs).T, lay.pack(x, z, buf, E, a)

    @cached_property
    def control(self) -> ca.Function:
        """The limited command of one sample: ``(x, w, z, t, p) -> (u, z_next)`` (a
        symbolic controller's law and the limits; the matrix-form engines call it)."""
        pl, c = self.plant, self.controller
        x = ca.SX.sym("x", self.model_plant.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", c.n_state)
        t = ca.SX.sym("t")
        p = ca.SX.sym("p", pl.n_p)
        u, zn = self.law_function()(x, w, z, t, ca.SX(0, 1))
        return ca.Function("control", [x, w, z, t, p], [self.limit(u, x, p), zn],
                           ["x", "w", "z", "t", "p"], ["u", "z_next"])

    @property
    def modal_possible(self) -> bool:
        """Whether the loop's structure admits the ``modal`` engine: a symbolic
        controller and :meth:`ModalLoop.admits <reatool.simulate.modal.ModalLoop.admits>`
        (whether the command is affine and the modes well conditioned is
        :attr:`modal_loop`'s to find)."""
        return self.controller.symbolic and ModalLoop.admits(self.matrices, self.layout)

    @cached_property
    def modal_loop(self) -> ModalLoop | None:
        """The loop in modal coordinates (:class:`~reatool.simulate.modal.ModalLoop`), or
        None where it has none."""
        if not self.modal_possible:
            return None
        return ModalLoop.build(self.matrices, self.layout, self.control)

    @cached_property
    def c_loop(self) -> CLoop:
        """The compiled core of :attr:`matrix_loop` (:class:`~reatool.simulate.cloop.
        CLoop`; compiled when first used, cached by its source)."""
        return CLoop(self.matrix_loop, self.control)

    @cached_property
    def matrix_loop(self) -> MatrixLoop:
        """The matrix-form engine of this loop (:class:`~reatool.simulate.engine.
        MatrixLoop`) with the controller evaluated on every column."""
        offsets = [self.offset(j) for j in range(self.n_sub)]
        if self.controller.symbolic:
            F, p, calls = self.control, self.p, {}

            def control(X, w0, Z, t):
                c = X.shape[0]
                if c not in calls:  # mapped over the columns, t and p shared
                    calls[c] = RowCall(F, c, shared=(3, 4))
                return calls[c](X, w0, Z, t, p)
        else:
            def control(X, w0, Z, t):
                if X.shape[0] != 1:
                    raise ValueError(f"controller {self.controller.name!r} is evaluated "
                                     "from Python: one column at a time")
                u, zn = self.command(None, X[0], w0[0], Z[0], t)
                return u[None, :], zn[None, :]
        return MatrixLoop(self.matrices, self.layout, offsets, control)

    # --- running ------------------------------------------------------------------------
    def path(self, path: str = "auto") -> str:
        """The engine path a run takes: ``symbolic`` for symbolic controllers, else
        ``stepping`` (``path`` forces one; a non-symbolic controller cannot run
        symbolically; ``compiled`` needs a symbolic controller and a matrix form,
        ``modal`` a :attr:`modal_loop`)."""
        if path not in PATHS:
            raise ValueError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
        if path == "auto":
            return "symbolic" if self.controller.symbolic else "stepping"
        if path in ("symbolic", "compiled") and not self.controller.symbolic:
            raise ValueError(f"controller {self.controller.name!r} is not symbolic")
        if path == "compiled" and self.matrices is None:
            raise ValueError("the compiled loop needs a plant part in matrix form (an ideal "
                             "actuator, a linear or Bouc–Wen plant)")
        if path == "modal" and self.modal_loop is None:
            raise ValueError("the modal engine needs a linear plant stepped exactly, an ideal "
                             "actuator, one step per sample, no delay and a command affine "
                             "in the state and disturbance, with well-conditioned modes")
        return path

    def engine(self, path: str = "auto", compile: bool = False, calls: int = 1,
               columns: int = 1) -> str:
        """The engine (:data:`ENGINES`) that :meth:`run` uses.

        ``auto``: a symbolic controller whose loop has a matrix form runs on the engine
        with the least estimated time (:meth:`estimates`) for ``columns`` columns in one
        call — ``compiled`` where ``compile`` asks for it or its compile pays over
        ``calls`` calls (a sweep's points), whether or not its code is cached (the choice
        never depends on the cache), ``modal`` where its set-up pays, else ``blas`` or
        ``vm``.  Without a matrix form ``vm`` (``jit`` with ``compile``).  Non-symbolic
        controllers step: ``blas`` or ``vm``.
        """
        use = self.path(path)
        if use in ("compiled", "modal"):
            return use
        mats = self.matrices if path in ("auto", "stepping") else None
        if use == "stepping":
            return "blas" if mats is not None else "vm"
        if path == "symbolic" or mats is None:
            return "jit" if compile else "vm"
        if compile and compiler_available():
            return "compiled"
        est = self.estimates(calls, columns)
        best = min(est, key=est.get)
        if best == "modal" and self.modal_loop is None:  # not affine, or ill-conditioned
            del est["modal"]
            best = min(est, key=est.get)
        return best

    def estimates(self, calls: int = 1, columns: int = 1) -> dict[str, float]:
        """Estimated seconds per run (column) of each engine a matrix-form loop can take
        (``vm``, ``blas``; with a C compiler ``compiled``, its compile spread over
        ``calls`` calls; ``modal`` above :data:`MODAL_STATES` states where
        :attr:`modal_possible`, its set-up and per-step cost spread over ``columns``
        columns in one call).

        The constants were measured on a 2-core Xeon (benchmarks/results/scale.txt): the
        symbolic graph costs ~30 µs per step to build, the stepping loop ~10 µs of
        Python per sample and ~5 µs per step, an RK4 step in Python ~150 µs; products run
        at ~1 ns per entry (BLAS), ~2 ns in CasADi's virtual machine, ~0.5 ns compiled;
        the modal engine's eigenvectors ~5 ns n³, its steps ~3 µs each for all columns
        and ~4 ns per mode and column.
        """
        mats, lay = self.matrices, self.layout
        n, N, S = lay.n_x, self.N, self.N * self.n_sub
        if mats.kind == "exact":
            blas = N * 10e-6 + S * (5e-6 + 1e-9 * n * n)
            vm = 0.03 + S * (30e-6 + 2e-9 * n * n)
            run_c = N * 0.3e-6 + S * (0.1e-6 + 0.5e-9 * n * n)
        else:
            nnz = mats.A0.nnz + n
            blas = N * 10e-6 + S * mats.substeps * (150e-6 + 4e-9 * nnz)
            vm = 0.03 + S * (30e-6 + mats.substeps * 4 * 8e-9 * n * n)
            run_c = N * 0.3e-6 + S * mats.substeps * 4 * (0.2e-6 + 1e-9 * nnz)
        out = {"vm": vm, "blas": blas}
        if n > MODAL_STATES and self.modal_possible:
            columns = max(1, columns)
            # the set-up (eigenvectors) is this loop's: parameter groups and sweep points
            # each pay their own, only the columns of one call share it
            out["modal"] = ((0.01 + 5e-9 * n ** 3) / columns
                            + (1e-3 + S * 3e-6) / columns + 1e-4 + S * 4e-9 * n)
        if compiler_available():  # the compile counted whether or not it is cached: the
            # engine, and so the last bits of the numbers, never depend on the cache's state
            out["compiled"] = run_c + 0.4 / max(1, calls)
        return out

    def run(self, excitations: Sequence, path: str = "auto", compile: bool = False, *,
            initial: RunState | None = None,
            actuator_params: np.ndarray | None = None) -> Result:
        """Run the closed loop under excitations.

        Parameters
        ----------
        excitations : sequence
            Wind and ground-motion objects acting together.
        path : {"auto", "symbolic", "stepping", "compiled", "modal"}
            See :meth:`path`; the engine it runs on: :meth:`engine`.
        compile : bool
            Compile: the symbolic run with the system C compiler (``jit``), or the
            matrix-form loop (``compiled``).
        initial : RunState, optional
            Continue from this state (e.g. another run's ``Result.final``).
        actuator_params : numpy.ndarray, optional
            The actuator model's parameters (default its own :meth:`Actuator.params`).

        Raises
        ------
        ComputationError
            The run diverged.
        """
        use = self.path(path)
        engine = self.engine(path, compile)
        if initial is None:  # a run from rest: nothing left over from an earlier run
            self.controller.start_run()
        if engine in ("blas", "compiled", "modal"):
            out = self._columns([excitations], self.initial_state(initial)[None, :],
                                [self.N], engine)
            col = out[0]
            return self.result_from_records(col.records, col.final, use, engine)
        W = self.data(excitations)
        pa = self.actuator.params() if actuator_params is None else actuator_params
        with blas_threads(1):
            if use == "symbolic":
                A, O = self.function(W, compile=compile, initial=initial)(self.p, pa)
                O, final = np.array(O), np.array(A)[:, -1]
            else:
                O, final = self.stepping(W, initial, pa)
        return self.result(O, final, use, engine)

    def _columns(self, excitation_sets: Sequence[Sequence], init: np.ndarray,
                 n_samples: Sequence[int], engine: str):
        """Run columns (one per excitation set) on a matrix-form engine (``blas``,
        ``compiled`` or ``modal``), with the disturbance entries the sets load
        (:func:`~reatool.simulate.disturbance.step_data`)."""
        ml = self.matrix_loop
        W3, active = step_data(excitation_sets, self.plant, self.options, self.t0)
        with blas_threads(1):
            if engine == "modal":
                return self.modal_loop.run(W3, init, n_samples, active)
            core = self.c_loop.core if engine == "compiled" else None
            return ml.run(W3, init, self._times(), n_samples, core, active)

    def run_batch(self, excitation_sets: Sequence[Sequence], *,
                  durations: Sequence[float] | None = None, parameters=None,
                  path: str = "auto") -> list[Result]:
        """Many runs of this loop in one call: one column per excitation set.

        Records, scaled records and parameter sets are columns of one state matrix
        stepped together where the loop has a matrix form (a step is one matrix–matrix
        product); otherwise the symbolic run Function is mapped over the columns on
        threads.  Each result equals a separate :meth:`run` (to round-off).

        Parameters
        ----------
        excitation_sets : sequence of sequences
            Per column, the excitations acting together (as :meth:`run` takes them).
        durations : sequence of float, optional
            Per column a duration [s] up to the loop's (a whole number of samples): that
            column's result is truncated to it (by causality, the start of a longer run
            is the shorter run).
        parameters : array-like, shape (n_p, k), optional
            Per column the plant's parameter values (default: this loop's); columns
            with other values run on their own matrices (the designed controller is
            the same: for model sweeps of designs that do not depend on the model).
        path : {"auto", "symbolic", "stepping", "compiled", "modal"}
            As :meth:`run`.

        Returns
        -------
        list of Result
            In column order; ``info["engine"]`` says how they were computed.

        Raises
        ------
        ComputationError
            A column diverged (the message names the column).
        """
        out = self.run_columns(excitation_sets, durations=durations, parameters=parameters,
                               path=path)
        for k, r in enumerate(out):
            if isinstance(r, ComputationError):
                raise ComputationError(f"column {k}: {r}") from None
        return out

    def run_columns(self, excitation_sets: Sequence[Sequence], *,
                    durations: Sequence[float] | None = None, parameters=None,
                    path: str = "auto", workers: int | None = None
                    ) -> list[Result | ComputationError]:
        """:meth:`run_batch` with a diverged column's error in its place instead of
        raised (sweeps record failed points and go on).

        ``workers``: threads for groups of columns with their own parameters (default:
        the machine's cores).
        """
        k = len(excitation_sets)
        if k == 0:
            return []
        n_samples = [self.N] * k
        if durations is not None:
            if len(durations) != k:
                raise ValueError(f"{len(durations)} durations for {k} columns")
            n_samples = []
            for d in durations:
                n = round(float(d) / self.options.Ts)
                if not (0 < n <= self.N) or abs(n * self.options.Ts - d) > 1e-9 * max(1, d):
                    raise InputError(f"a column's duration {d:g} s must be a whole number "
                                     f"of samples ({self.options.Ts:g} s) up to the run's "
                                     f"{self.options.duration:g} s", key="duration")
                n_samples.append(n)
        P = np.repeat(self.p[:, None], k, axis=1) if parameters is None else np.asarray(
            parameters, float).reshape(self.plant.n_p, k)
        groups: dict[bytes, list[int]] = {}
        for j in range(k):
            groups.setdefault(P[:, j].tobytes(), []).append(j)

        def run_group(cols: list[int]) -> list:
            loop = self if np.array_equal(P[:, cols[0]], self.p) else ClosedLoop(
                self.plant, self.controller, self.options, nonlinear=self.nonlinear,
                p=P[:, cols[0]], x0=self.x0, actuator=self.actuator, t0=self.t0)
            return loop.group_results([excitation_sets[j] for j in cols],
                                      [n_samples[j] for j in cols], path,
                                      calls=len(groups))

        items = list(groups.values())
        n_threads = min(len(items), workers or os.cpu_count() or 1)
        if n_threads > 1:
            with ThreadPoolExecutor(n_threads) as ex:
                parts = list(ex.map(run_group, items))
        else:
            parts = [run_group(cols) for cols in items]
        out: list = [None] * k
        for cols, res in zip(items, parts, strict=True):
            for j, r in zip(cols, res, strict=True):
                out[j] = r
        return out

    def group_results(self, excitation_sets: Sequence[Sequence], n_samples: Sequence[int],
                      path: str = "auto", calls: int = 1) -> list[Result | ComputationError]:
        """Columns at this loop's parameters (see :meth:`run_columns`)."""
        use = self.path(path)
        engine = self.engine(path, calls=calls, columns=len(excitation_sets))
        init = self.initial_state()
        out: list[Result | ComputationError] = []
        if engine in ("blas", "compiled", "modal"):
            cols = self._columns(excitation_sets,
                                 np.repeat(init[None, :], len(excitation_sets), axis=0),
                                 n_samples,
                                 engine)
            for col in cols:
                out.append(self._checked(lambda col=col: self.result_from_records(
                    col.records, col.final, use, engine)))
            return out
        pa = self.actuator.params()
        Ws = [self.data(ex) for ex in excitation_sets]
        with blas_threads(1):
            for W, n in zip(Ws, n_samples, strict=True):
                if use == "symbolic":
                    A, O = self.function(W)(self.p, pa)
                    O, A = np.array(O)[:, :n], np.array(A)[:, :n]
                    out.append(self._checked(lambda O=O, A=A: self.result(
                        O, A[:, -1], use, engine)))
                else:
                    O, final = self.stepping(W, n_samples=n)
                    out.append(self._checked(lambda O=O, final=final: self.result(
                        O, final, use, engine)))
        return out

    @staticmethod
    def _checked(make: Callable) -> Result | ComputationError:
        try:
            return make()
        except ComputationError as exc:
            return exc

    def result(self, O: np.ndarray, final: np.ndarray, path: str,
               engine: str | None = None) -> Result:
        """The :class:`Result` of a run's records (one column per sample) and final run
        state.

        Raises
        ------
        ComputationError
            The run diverged (which state or output, and when).
        """
        return self.result_from_records(self.layout.unpack(O), final, path, engine)

    def result_from_records(self, rec: dict[str, np.ndarray], final: np.ndarray, path: str,
                            engine: str | None = None) -> Result:
        """The :class:`Result` of per-step records ``{name: (n_steps, size)}`` and the
        final run state (see :meth:`result`)."""
        pl, lay = self.plant, self.layout
        X, Y, U, Ew = rec["X"], rec["Y"], rec["U"], rec["Ework"]
        n = U.shape[0]  # X may be deferred (the modal engine)
        t = self.t0 + np.arange(n) * self.options.dt if self.t0 else (
            np.arange(n) * self.options.dt)
        state = lay.state(final)
        work = np.vstack([Ew, state.E[None, :]]) if lay.n_e else np.zeros((n + 1, 0))
        if engine is None:
            engine = "vm" if path != "compiled" else "compiled"
        res = Result(self.controller.name, t, X, Y, U, work, state.x, list(pl.state_names),
                     list(pl.output_names), list(pl.input_names), self.options.dt,
                     {"path": path, "engine": engine, "sample_time": self.options.Ts,
                      "delay": self.options.delay}, final=state)
        self.check(res)
        res.electrical = self.actuator.histories(rec, state.a, t)
        return res

    def check(self, res: Result) -> None:
        """Raise :class:`ComputationError` if a run diverged (a state beyond
        :data:`~reatool.simulate.layout.BLOWUP` or a non-finite output), naming what
        diverged and when, with what fits the case
        (:func:`~reatool.simulate.diagnosis.divergence_hint`)."""
        # outputs not yet computed are linear in finite, bounded states, inputs and data:
        # finite; they are computed only to name what diverged.  States not yet computed
        # are bounded by their deferred bound (the modal engine's)
        if not res.states_computed and res.state_bound() <= BLOWUP:
            hit = None
        else:
            hit = first_divergence(res.x, res.y if res.outputs_computed else None)
        if hit is None and (res.final is None or first_divergence(res.final.x[None, :])
                            is None):
            return
        if not res.outputs_computed:
            hit = first_divergence(res.x, res.y)
        if hit is None:
            i, name, value = len(res.t) - 1, None, None
            j = first_divergence(res.final.x[None, :])[1]
            name, value, when = res.state_names[j], res.final.x[j], res.t[-1] + res.dt
        else:
            i, j, is_output = hit
            name = (res.output_names if is_output else res.state_names)[j]
            value = (res.y if is_output else res.x)[i, j]
            when = res.t[i]
        raise ComputationError(
            f"the run with controller {res.controller!r} diverged at t = {when:.4g} s: "
            f"{name} = {value:.3g} (SI); {divergence_hint(self)}")

    def check_states(self, acc: np.ndarray, out: np.ndarray) -> None:
        """:meth:`check` for a run given as its run states (one column per sample) and
        outputs, e.g. of :meth:`differentiable_function`."""
        x = self.layout.split(np.asarray(acc, float))["x"]
        hit = first_divergence(x.T, None)
        if hit is None and np.all(np.isfinite(out)):
            return
        k = hit[0] if hit is not None else out.shape[1] - 1
        what = "" if hit is None else f": {self.plant.state_names[hit[1]]} = {x[hit[1], k]:.3g}"
        raise ComputationError(f"the run with controller {self.controller.name!r} diverged "
                               f"near t = {self.t0 + (k + 1) * self.options.Ts:.4g} s{what} "
                               f"(SI); {divergence_hint(self)}")
