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
:meth:`ClosedLoop.differentiable_function`).  *stepping*: the plant part of the sample as
a Function, called from a Python loop that evaluates the controller (MPC, Python
callables; :meth:`ClosedLoop.stepping`).  Both use the same arithmetic and agree to
round-off.  :meth:`ClosedLoop.run` chooses the path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from reatool.control.base import Controller
from reatool.dynamics import linearize
from reatool.errors import ComputationError, InputError
from reatool.numerics import jit_options
from reatool.simulate.actuator import Actuator, actuator_for
from reatool.simulate.diagnosis import divergence_hint
from reatool.simulate.disturbance import sample_data
from reatool.simulate.layout import BLOWUP, RunLayout, RunState, first_divergence
from reatool.simulate.options import RunOptions
from reatool.simulate.result import Result
from reatool.simulate.step import (
    N_FLOWS,
    linear_view,
    parametric_step,
    step_function,
    uses_linear_model,
)

__all__ = ["ClosedLoop", "PATHS"]

PATHS = ("auto", "symbolic", "stepping")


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
    >>> lq = rt.design(rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1), plant, opts, nonlinear=False)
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
        self.linear = uses_linear_model(plant, nonlinear, opt.method)
        self.model_plant = linear_view(plant, self.lin) if self.linear else plant
        self.x0 = np.zeros(plant.n_x) if x0 is None else np.asarray(x0, float)
        self.n_sub, self.N = opt.n_sub, opt.n_samples
        self.D = opt.delay_steps
        self.L = -((0 - self.D) // self.n_sub) + 1  # delay-line length in samples
        self.actuator = (actuator_for(controller, plant, self.model_plant.n_x)
                         if actuator is None else actuator)
        self.step = step_function(self.model_plant, opt.dt, opt.method, opt.substeps,
                                  opt.energy, self.actuator.stage_rule)
        nu = plant.n_u
        ne = N_FLOWS if opt.energy else 0
        self.layout = RunLayout(
            self.model_plant.n_x, controller.n_state, nu * self.L, ne,
            self.actuator.n_state,
            (("X", self.model_plant.n_x), ("Y", plant.n_y), ("U", nu), ("Ework", ne))
            + tuple(self.actuator.records), self.n_sub)
        self._build()

    # --- the pieces of one sample -----------------------------------------------
    def offset(self, j: int) -> int:
        """Which delay-line entry (0: this sample's command) acts in sub-step ``j``."""
        return -((j - self.D) // self.n_sub)

    def _steps(self, x, E, a, buf, Wk, p, pa, step, *extra):
        """The ``n_sub`` integration steps of one sample with the delayed, held input.

        Returns the state, flows and actuator state after the sample and the per-step
        records ``{name: [column per step]}``.
        """
        h, nu, nw = self.model_plant.h, self.plant.n_u, self.plant.n_w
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

    def _build(self) -> None:
        pl, nu, nw, n_sub = self.model_plant, self.plant.n_u, self.plant.n_w, self.n_sub
        lay = self.layout
        x = ca.SX.sym("x", pl.n_x)
        buf = ca.SX.sym("buf", lay.n_buf)
        Wk = ca.SX.sym("W", nw * (2 * n_sub + 1))
        p = ca.SX.sym("p", pl.n_p)
        E = ca.SX.sym("E", lay.n_e)
        a = ca.SX.sym("a", lay.n_a)
        pa = ca.SX.sym("pa", self.actuator.params().size)
        x1, E1, a1, rec = self._steps(x, E, a, buf, Wk, p, pa, self.step)
        self.plant_sample = ca.Function(
            "plant_sample", [x, buf, Wk, p, E, a, pa], [x1, E1, a1, lay.record_column(rec)],
            ["x", "buf", "W", "p", "E", "a", "pa"], ["x_next", "E_next", "a_next", "records"])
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
        acc = ca.SX.sym("acc", lay.size)
        Wk = ca.SX.sym("W", pl.n_w * (2 * self.n_sub + 1))
        tk = ca.SX.sym("t")
        p = ca.SX.sym("p", pl.n_p)
        pa = ca.SX.sym("pa", self.actuator.params().size)
        Dk = ca.SX.sym("D", n_d)
        th = ca.SX.sym("theta", n_theta)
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
        return ca.Function("sample", inputs, [lay.pack(x1, z_next, buf, E1, a1), out])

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
            JIT-compile with the system C compiler.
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
        return ca.Function("closed_loop", [P, PA], [A, O], ["p", "pa"], ["acc", "out"],
                           jit_options(compile))

    def differentiable_function(self, W: np.ndarray, law: Callable | None = None,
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
            sub-step j) and nothing else — fewer outputs make reverse mode cheaper
            (:meth:`output_history` reads either layout).
        base : int, optional
            ``mapaccum``'s nesting base (CasADi's default 10).

        Returns
        -------
        casadi.Function
            Inputs ``p`` (n_p), ``theta`` (n_theta); outputs ``acc`` and ``out``.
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
        args = [ca.DM(self.initial_state()), ca.DM(W), ca.DM(self._times()[None, :]), P]
        args += [d_of_p(P)] if n_d else []
        args += [TH] if n_theta else []
        A, O = run(*args)
        return ca.Function("closed_loop_p", [P, TH], [A, O], ["p", "theta"], ["acc", "out"],
                           jit_options(compile))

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
                 actuator_params: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The stepping path: controller samples from Python, the plant part compiled.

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
        for k in range(self.N):
            u, zn = self.command(law, x, W[:self.plant.n_w, k], z, times[k])
            buf = np.concatenate([u, buf[:buf.size - nu]])
            x1, E1, a1, rec = self.plant_sample(x, buf, W[:, k], self.p, E, a, pa)
            outs.append(np.array(rec).ravel())
            x, z, E, a = (np.array(v).ravel() for v in (x1, zn, E1, a1))
            if not np.all(np.isfinite(x)) or np.abs(x).max() > BLOWUP:
                break
        return np.array(outs).T, lay.pack(x, z, buf, E, a)

    # --- running ------------------------------------------------------------------------
    def path(self, path: str = "auto") -> str:
        """The engine path a run takes: ``symbolic`` for symbolic controllers, else
        ``stepping`` (``path`` forces one; a non-symbolic controller cannot run
        symbolically)."""
        if path not in PATHS:
            raise ValueError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
        if path == "auto":
            return "symbolic" if self.controller.symbolic else "stepping"
        if path == "symbolic" and not self.controller.symbolic:
            raise ValueError(f"controller {self.controller.name!r} is not symbolic")
        return path

    def run(self, excitations: Sequence, path: str = "auto", compile: bool = False, *,
            initial: RunState | None = None,
            actuator_params: np.ndarray | None = None) -> Result:
        """Run the closed loop under excitations.

        Parameters
        ----------
        excitations : sequence
            Wind and ground-motion objects acting together.
        path : {"auto", "symbolic", "stepping"}
            See :meth:`path`.
        compile : bool
            JIT-compile the symbolic run with the system C compiler.
        initial : RunState, optional
            Continue from this state (e.g. another run's ``Result.final``).
        actuator_params : numpy.ndarray, optional
            The actuator model's parameters (default its own :meth:`Actuator.params`).

        Raises
        ------
        ComputationError
            The run diverged.
        """
        W = self.data(excitations)
        use = self.path(path)
        pa = self.actuator.params() if actuator_params is None else actuator_params
        if initial is None:  # a run from rest: nothing left over from an earlier run
            self.controller.start_run()
        if use == "symbolic":
            A, O = self.function(W, compile=compile, initial=initial)(self.p, pa)
            O, final = np.array(O), np.array(A)[:, -1]
        else:
            O, final = self.stepping(W, initial, pa)
        return self.result(O, final, use)

    def result(self, O: np.ndarray, final: np.ndarray, path: str) -> Result:
        """The :class:`Result` of a run's records and final run state.

        Raises
        ------
        ComputationError
            The run diverged (which state or output, and when).
        """
        pl, lay = self.plant, self.layout
        rec = lay.unpack(O)
        X, Y, U, Ew = rec["X"], rec["Y"], rec["U"], rec["Ework"]
        t = self.t0 + np.arange(X.shape[0]) * self.options.dt if self.t0 else (
            np.arange(X.shape[0]) * self.options.dt)
        state = lay.state(final)
        work = np.vstack([Ew, state.E[None, :]]) if lay.n_e else np.zeros((X.shape[0] + 1, 0))
        res = Result(self.controller.name, t, X, Y, U, work, state.x, list(pl.state_names),
                     list(pl.output_names), list(pl.input_names), self.options.dt,
                     {"path": path, "sample_time": self.options.Ts,
                      "delay": self.options.delay}, final=state)
        self.check(res)
        res.electrical = self.actuator.histories(rec, state.a, t)
        return res

    def check(self, res: Result) -> None:
        """Raise :class:`ComputationError` if a run diverged (a state beyond
        :data:`~reatool.simulate.layout.BLOWUP` or a non-finite output), naming what
        diverged and when, with what fits the case
        (:func:`~reatool.simulate.diagnosis.divergence_hint`)."""
        hit = first_divergence(res.x, res.y)
        if hit is None and (res.final is None or first_divergence(res.final.x[None, :])
                            is None):
            return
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
