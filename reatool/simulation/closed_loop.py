r"""The closed loop of plant, designed controller and actuator model: the run engine.

One controller sample (:math:`T_s = n_\mathrm{sub}\,\mathrm{d}t`) is the unit of every run:

1. the controller reads the sampled state and the measured disturbance and returns a
   command (and its next internal state);
2. limits (saturation, power limit) are applied and the command enters the actuator's
   delay line (``delay`` in whole steps of ``dt``);
3. ``n_sub`` integration steps, each handing the delayed, held command to the actuator
   model (:mod:`reatool.simulation.actuator`), which applies it and integrates the plant.

The run state between samples and the per-step records are laid out by one
:class:`~reatool.simulation.layout.RunLayout`; the symbolic pieces of the sample are built
by :mod:`reatool.simulation._sample`.  The loop runs on one of the engines of
:mod:`reatool.simulation._engines` (:data:`ENGINES`: the whole run as one CasADi Function,
``vm``/``jit``, batchable with ``map`` and differentiable with respect to the parameters,
:meth:`ClosedLoop.function`, :meth:`ClosedLoop.differentiable_function`; the matrix-form
loop on numpy, ``blas``, or as C, ``compiled``; the modal loop, ``modal``), chosen by
``engine=`` (``auto``: the least estimated time among those the loop admits).  Every
engine returns its columns' records to :meth:`ClosedLoop.result_from_records`, the one
place that builds results; all engines agree to round-off.  :meth:`ClosedLoop.run` runs
one column, :meth:`ClosedLoop.run_batch` many (records, parameter sets) in one call.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from functools import cached_property

import casadi as ca
import numpy as np

from reatool.control.base import Controller
from reatool.dynamics import linearize
from reatool.dynamics.sensors import SensorArray
from reatool.errors import ComputationError, InputError
from reatool.numerics import blas_threads, compile_function
from reatool.simulation._cloop import LAW_ROWS, CLoop, LinearLaw, held_control
from reatool.simulation._engines import ENGINES, candidates, choose, engine_name
from reatool.simulation._matrices import LoopMatrices, loop_matrices
from reatool.simulation._matrix_loop import MatrixLoop
from reatool.simulation._modal import ModalLoop, state_law
from reatool.simulation._mpc_loop import MPCCLoop
from reatool.simulation._rows import RowCall
from reatool.simulation._sample import limits, plant_sample, sample_function
from reatool.simulation.accumulate import accumulate
from reatool.simulation.actuator import Actuator, DriveRule, actuator_for
from reatool.simulation.diagnosis import divergence_hint
from reatool.simulation.disturbance import sample_data
from reatool.simulation.layout import BLOWUP, RunLayout, RunState, first_divergence
from reatool.simulation.options import RunOptions
from reatool.simulation.result import Result
from reatool.simulation.step import (
    N_FLOWS,
    linear_view,
    parametric_step,
    step_function,
    uses_linear_model,
)

__all__ = ["ClosedLoop", "ENGINES"]


class ClosedLoop:
    """A closed-loop run of a plant with one designed controller.

    Parameters
    ----------
    plant : Plant
        The symbolic plant (:func:`reatool.dynamics.build_plant`).
    controller : Controller
        A designed controller (:func:`reatool.simulation.design`).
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
    linearization : LinearPlant, optional
        :func:`reatool.dynamics.linearize` of the plant at ``p``, where the caller has it
        (default: taken here).
    linear : bool, optional
        Whether the run integrates that linearisation
        (:func:`~reatool.simulation.step.uses_linear_model`), where the caller has it
        (default: computed here).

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
                 t0: float = 0.0, linearization=None, linear: bool | None = None):
        if not getattr(controller, "designed", True):
            raise ValueError(f"controller {controller.name!r} is not designed; design it "
                             "first (reatool.simulation.design) or use reatool.simulation")
        self.options = opt = options
        self.plant = plant
        self.controller = controller
        self.t0 = float(t0)
        self.p = np.asarray(plant.p0 if p is None else p, float)
        # the exact discretisation uses these values (the run's design may hand them over)
        self.lin = linearize(plant, p=self.p) if linearization is None else linearization
        self.nonlinear = bool(nonlinear)
        self.linear = (uses_linear_model(plant, nonlinear, opt.method) if linear is None
                       else bool(linear))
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
        linear run, RK4 otherwise: :func:`reatool.simulation.step.step_function`)."""
        opt = self.options
        rtol, atol = opt.tolerances
        return step_function(self.model_plant, opt.dt, opt.method, opt.substeps,
                             opt.energy, self.actuator.stage_rule, rtol=rtol, atol=atol)

    @cached_property
    def matrices(self) -> LoopMatrices | None:
        """The plant part in matrix form (:func:`reatool.simulation._matrices.loop_matrices`),
        or None: an actuator model other than the ideal one or a continuous drive rule, a
        plant without one, or ``method = "cvodes"``.  A continuous drive rule
        (:class:`~reatool.simulation.actuator.DriveRule`) makes the step RK4, as
        :func:`~reatool.simulation.step.step_function` integrates it, with the rule
        applied at every stage (:attr:`LoopMatrices.drive`)."""
        rule = self.actuator.stage_rule if type(self.actuator) is DriveRule else None
        if ((type(self.actuator) is not Actuator and rule is None)
                or self.options.method == "cvodes"):
            return None
        opt = self.options
        mats = loop_matrices(self.plant, self.model_plant, self.lin, opt.dt,
                             "rk4" if rule is not None else opt.method, opt.substeps,
                             opt.energy, self.p)
        if mats is None or not isinstance(rule, ca.Function):
            return mats
        return replace(mats, drive=rule, drive_calls={})

    def offset(self, j: int) -> int:
        r"""Which delay-line entry (0: this sample's command) acts in sub-step ``j``.

        Parameters
        ----------
        j : int
            Integration step within the sample (0 to ``n_sub - 1``).

        Returns
        -------
        int
            Index into the delay line (0 the newest command),
            :math:`-\lfloor (j - D) / n_\mathrm{sub} \rfloor` for a delay of ``D`` steps.
        """
        return -((j - self.D) // self.n_sub)

    @cached_property
    def plant_sample(self) -> ca.Function:
        """The plant part of one sample ``(x, buf, W, p, E, a, pa) -> (x_next, E_next,
        a_next, records)`` (:func:`reatool.simulation._sample.plant_sample`)."""
        return plant_sample(self)

    @cached_property
    def limit(self) -> ca.Function:
        """The limits on the command from the sampled state: ``limit(u, x, p)``."""
        u = ca.SX.sym("u", self.plant.n_u)
        x = ca.SX.sym("x", self.model_plant.n_x)
        p = ca.SX.sym("p", self.plant.n_p)
        return ca.Function("limit", [u, x, p], [limits(self, u, x, p)])

    def law_function(self, law: Callable | None = None, n_theta: int = 0, *,
                     held: bool = False, deferred: bool = False) -> ca.Function:
        """The controller's sample law as a Function ``(x, w, z, t, theta) -> (u, z_next)``
        of the full plant state (the controller reads the measured part).

        Parameters
        ----------
        law : callable, optional
            ``law(x, w, z, t, theta) -> (u, z_next)`` on the measured states, written with
            CasADi operations; default the controller's own ``law`` (``theta`` unused).
        n_theta : int
            Length of ``theta``.
        held : bool
            Add a sixth input ``u_held`` (n_u): the input the actuator holds at the sample
            (the delay line's newest entry, the previous command after the run's limits),
            at which a controller's sensors read the plant (:meth:`reads_held`).  Without
            it they read at the controller's own previous command (before the run's
            limits: the same where no run-level limit cuts it).
        deferred : bool
            For an estimator (:attr:`estimate_product`): ``z_next`` without the term of
            the estimator's state matrix, and a third output ``estimate``, the vector it
            multiplies (the compiled loop adds the product, the matrix as data).

        Returns
        -------
        casadi.Function
            Inputs ``x`` (n_x), ``w`` (n_w), ``z`` (controller state), ``t``, ``theta``
            [, ``u_held``]; outputs ``u`` (n_u, before the limits) and ``z_next``
            [, ``estimate``].
        """
        c, pl = self.controller, self.plant
        x = ca.SX.sym("x", pl.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", c.n_state)
        t = ca.SX.sym("t")
        th = ca.SX.sym("theta", n_theta)
        uh = ca.SX.sym("u_held", pl.n_u)
        ins, names = [x, w, z, t, th], ["x", "w", "z", "t", "theta"]
        if held:
            ins, names = ins + [uh], names + ["u_held"]
        outs, onames = self._law_terms(x, w, z, t, th, uh if held else None, law, deferred)
        return ca.Function("law", ins, outs, names, onames)

    def _law_terms(self, x, w, z, t, th, uh, law: Callable | None, deferred: bool
                   ) -> tuple[list, list[str]]:
        """The outputs of :meth:`law_function` (and their names) on the symbols given:
        ``uh`` the held input the sensors read (None: the controller's own command)."""
        c, pl = self.controller, self.plant
        taken: list = []
        kw = {}
        if deferred:
            def product(A, v):  # the term left out, its vector an output
                taken.append(ca.vec(v))
                return ca.SX.zeros(A.shape[0], 1)

            kw = {"product": product}
        if law is None:
            u, zn = c.law(x[:pl.n_measured], w, z, t, **self._reads(x, w, uh), **kw)
        else:
            u, zn = law(x[:pl.n_measured], w, z, t, th)
        outs, onames = [ca.vec(ca.SX(u)), ca.vec(ca.SX(zn))], ["u", "z_next"]
        if deferred:
            if len(taken) != 1:  # pragma: no cover - a law that skips its product
                raise ComputationError(f"controller {c.name!r}: its law took "
                                       f"{len(taken)} estimator products, not one")
            outs, onames = outs + taken, onames + ["estimate"]
        return outs, onames

    @property
    def noise_entries(self) -> np.ndarray | None:
        """The controller state's entries that are its sensors' noise generators (a
        controller that reads ``[[sensor]]`` readings: its ``noise_entries``), or None."""
        entries = getattr(self.controller, "noise_entries", None)
        return None if entries is None else np.asarray(entries, int)

    @property
    def estimate_product(self) -> np.ndarray | None:
        """The estimator's state matrix whose product with the estimate the compiled
        loop takes as data (a controller whose ``law`` takes ``product``: its
        ``estimate_matrix``, updating the first entries of its state), or None."""
        c = self.controller
        if not c.symbolic or "product" not in inspect.signature(c.law).parameters:
            return None
        A = getattr(c, "estimate_matrix", None)
        return None if A is None else np.asarray(A, float)

    @cached_property
    def reads_held(self) -> bool:
        """Whether the controller's sensors read the plant's outputs, which depend on the
        input the actuator holds (then :attr:`control` takes that input as a sixth
        argument, and every engine passes its delay line's newest entry)."""
        return bool(self._reads(np.zeros(self.plant.n_x), np.zeros(self.plant.n_w)))

    def _reads(self, x, w, u_held=None) -> dict:
        """The true measured signals for a controller with sensors: ``{"outputs":
        outputs(u_prev) -> y}``, the plant's own output expressions at the full state
        ``x``, the held input, ``w`` and this loop's parameters (a swept stiffness, a
        Bouc–Wen story); ``{}`` for a controller without sensors.  The held input is
        ``u_held`` where given — the input the actuator holds over the sample before,
        after the run's force and power limits, so that a load cell or an
        accelerometer's direct term reads the force the actuator applied — else the
        controller's own previous command ``u_prev`` (before the run's limits)."""
        sa = getattr(self.controller, "sensor_array", None)
        # a wrapper whose law takes no outputs (held measurements) reads as before
        if (not isinstance(sa, SensorArray)
                or "outputs" not in inspect.signature(self.controller.law).parameters):
            return {}
        measure, p = sa.measurement_function(self.plant), self.p

        def outputs(up):
            return measure(x, up if u_held is None else u_held, w, p)

        if isinstance(x, ca.SX | ca.MX):
            return {"outputs": outputs}
        return {"outputs": lambda up: np.array(outputs(up), float).ravel()}

    # --- data -------------------------------------------------------------------
    def data(self, excitations: Sequence) -> np.ndarray:
        """Disturbance on the half-step grid, one column per sample
        (:func:`reatool.simulation.disturbance.sample_data`).

        Parameters
        ----------
        excitations : sequence
            Wind and ground-motion objects acting together.

        Returns
        -------
        numpy.ndarray
            Shape :meth:`data_shape`, SI.
        """
        return sample_data(excitations, self.plant, self.options, self.t0)

    def data_shape(self) -> tuple[int, int]:
        """The shape of :meth:`data`: ``(n_w * (2 * n_sub + 1), n_samples)``.

        Returns
        -------
        (int, int)
        """
        return self.plant.n_w * (2 * self.n_sub + 1), self.N

    def initial_state(self, initial: RunState | np.ndarray | None = None) -> np.ndarray:
        """The run-state vector at the first sample: at rest (``x0``), the controller's
        and actuator's initial states — or a given :class:`RunState` (or its vector).

        Parameters
        ----------
        initial : RunState or numpy.ndarray, optional
            The state to start from (a vector is returned as given); default at rest.

        Returns
        -------
        numpy.ndarray
            The run-state vector (:attr:`layout`).
        """
        if isinstance(initial, np.ndarray):
            return initial
        if initial is not None:
            return initial.vector()
        lay = self.layout
        return lay.pack(self.x0, self.controller.initial_state(), np.zeros(lay.n_buf),
                        np.zeros(lay.n_e), self.actuator.initial_state())

    def times(self) -> np.ndarray:
        """The sample instants [s].

        Returns
        -------
        numpy.ndarray, shape (n_samples,)
        """
        t = np.arange(self.N) * self.options.Ts
        return t + self.t0 if self.t0 else t

    # --- the whole run as one Function (the vm and jit engines) ------------------------
    def function(self, W: np.ndarray, compile: bool = False,
                 initial: RunState | np.ndarray | None = None) -> ca.Function:
        """The whole run as one Function ``run(p, pa) -> (acc, out)``.

        ``acc`` (run state after each sample, one column per sample) and ``out`` (the
        records, one column per sample) are laid out by :attr:`layout`.  The
        disturbance data and initial conditions are constants of the graph; the sample
        Function is accumulated over the run with ``p`` and ``pa`` passed to every sample
        once (:func:`~reatool.simulation.accumulate.accumulate`).  With the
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

        Returns
        -------
        casadi.Function
            Inputs ``p`` (n_p) and ``pa`` (the actuator parameters, absent when there are
            none); outputs ``acc`` and ``out``.
        """
        if not self.controller.symbolic:
            raise ValueError(f"controller {self.controller.name!r} is not symbolic")
        sample = sample_function(self, self.law_function(held=True), None, 0, 0, None)
        # the disturbance and the times change from sample to sample; p (and pa) are
        # passed once, not repeated over the samples (as mapaccum would)
        run = accumulate(sample, self.N, 2, base=10)
        P = ca.MX.sym("p", self.plant.n_p)
        PA = ca.MX.sym("pa", self.actuator.params().size)
        args = [ca.DM(self.initial_state(initial)), ca.DM(W), ca.DM(self.times()[None, :]),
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
        function of p* (:func:`reatool.simulation.step.parametric_step`); an RK4 run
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
            The longest unrolled loop of the run (default 10, as ``mapaccum``'s):
            :func:`~reatool.simulation.accumulate.accumulate`.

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
        sample = sample_function(self, self.law_function(law, n_theta, held=True), step, n_d,
                                 n_theta, outputs)
        # the fixed inputs (p, D(p), theta) passed once, not repeated over the samples
        run = accumulate(sample, self.N, 2, base=10 if base is None else int(base))
        P = ca.MX.sym("p", self.plant.n_p)
        TH = ca.MX.sym("theta", n_theta)
        WS = ca.MX.sym("w", *self.data_shape()) if W is None else ca.DM(W)
        args = [ca.DM(self.initial_state()), WS, ca.DM(self.times()[None, :]), P]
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

        Returns
        -------
        numpy.ndarray or casadi.MX
            Of the type of ``O``: a 1-D array for numbers, a 1 × n_samples·n_sub row for
            CasADi expressions.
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

    # --- the command, and the loops the other engines step ------------------------------
    def command(self, law: ca.Function | None, x, w, z, t, u_held=None):
        """One controller sample evaluated from Python, with the limits applied.

        Parameters
        ----------
        law : casadi.Function or None
            :meth:`law_function` for a symbolic controller (with ``held``: then
            ``u_held`` is its sixth input); None to call ``law`` of a numeric one (MPC,
            Python callables) on the measured states.
        x, w, z, t
            Plant state, measured disturbance, controller state, time.
        u_held : numpy.ndarray, optional
            The input the actuator holds at the sample (the delay line's newest entry),
            which the controller's sensors read; default its own previous command.

        Returns
        -------
        u, z_next : numpy.ndarray
        """
        c = self.controller
        if law is not None:
            held = () if law.n_in() < 6 else (
                np.zeros(self.plant.n_u) if u_held is None else u_held,)
            u, zn = law(x, w, z, t, np.zeros(0), *held)
            u, zn = np.array(u).ravel(), np.array(zn).ravel()
        else:
            u, zn = c.law(x[:self.plant.n_measured], w, z, t,
                          **self._reads(x, w, u_held))
            u, zn = np.asarray(u, float).ravel(), np.asarray(zn, float).ravel()
        return np.array(self.limit(u, x, self.p)).ravel(), zn

    @cached_property
    def control(self) -> ca.Function:
        """The limited command of one sample: ``(x, w, z, t, p[, u_held]) -> (u, z_next)``
        (a symbolic controller's law and the limits; the matrix-form engines call it).
        ``u_held``, the delay line's newest entry, only where the controller's sensors
        read it (:attr:`reads_held`)."""
        return self._control(self.reads_held)

    @cached_property
    def control_at_own_command(self) -> ca.Function:
        """:attr:`control` without the input ``u_held``: the sensors read the plant at the
        controller's own previous command — the modal engine's form, which it admits only
        for unlimited loops without delay, where the two are the same input."""
        return self._control(False)

    def _control(self, held: bool, deferred: bool = False) -> ca.Function:
        """:attr:`control`, with the input ``u_held`` or (``held`` false) with the
        sensors reading at the controller's own previous command; ``deferred``: with
        the estimator's product left out (:meth:`law_function`)."""
        pl, c = self.plant, self.controller
        x = ca.SX.sym("x", self.model_plant.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", c.n_state)
        t = ca.SX.sym("t")
        p = ca.SX.sym("p", pl.n_p)
        uh = ca.SX.sym("u_held", pl.n_u)
        ins, names = [x, w, z, t, p], ["x", "w", "z", "t", "p"]
        # the law's terms on these symbols (the law's Function not built and called)
        u, zn, *extra = self._law_terms(x, w, z, t, ca.SX(0, 1), uh if held else None,
                                        None, deferred)[0]
        if held:
            ins, names = ins + [uh], names + ["u_held"]
        return ca.Function("control", ins, [self.limit(u, x, p), zn, *extra], names,
                           ["u", "z_next"] + ["estimate"] * len(extra))

    @property
    def modal_possible(self) -> bool:
        """Whether the loop's structure admits the ``modal`` engine: a symbolic
        controller and :meth:`ModalLoop.admits <reatool.simulation._modal.ModalLoop.admits>`
        (whether the command is affine and the modes well conditioned is
        :attr:`modal_loop`'s to find)."""
        return self.controller.symbolic and ModalLoop.admits(self.matrices, self.layout)

    @cached_property
    def modal_loop(self) -> ModalLoop | None:
        """The loop in modal coordinates (:class:`~reatool.simulation._modal.ModalLoop`), or
        None where it has none."""
        if not self.modal_possible:
            return None
        z0 = self.layout.split(self.initial_state())["z"]
        A = self.estimate_product
        if A is not None:  # the law's graph without the estimator's product (folded)
            return ModalLoop.build(self.matrices, self.layout,
                                   self._control(False, deferred=True), z0, A,
                                   self.noise_entries)
        return ModalLoop.build(self.matrices, self.layout, self.control_at_own_command, z0,
                               noise=self.noise_entries)

    @cached_property
    def c_loop(self) -> CLoop:
        """The compiled core of :attr:`matrix_loop` (:class:`~reatool.simulation._cloop.
        CLoop`; compiled when first used, cached by its source).  An estimator's update
        with its state matrix is a product with data there (:attr:`estimate_product`):
        the code does not hold the filter's gains' largest matrix."""
        A = self.estimate_product
        if A is None:
            return CLoop(self.matrix_loop, self.control)
        return CLoop(self.matrix_loop, self._deferred_control, A, law=self.linear_law)

    @cached_property
    def _deferred_control(self) -> ca.Function:
        """The compiled loop's control with the estimator's product left out."""
        return self._control(self.reads_held, deferred=True)

    @cached_property
    def linear_law(self) -> LinearLaw | None:
        """The compiled loop's controller as data (:class:`~reatool.simulation._cloop.
        LinearLaw`: an estimator's loop whose command and next state are affine in the
        plant state, the disturbance and the stepped controller state, its noise
        generators stepping on their own), or None (not affine, or no estimator)."""
        A = self.estimate_product
        # rows beyond LAW_ROWS run the generated law: a state far larger (its free
        # part, the noise generators, is a few entries) is not tried
        if A is None or self.plant.n_u + self.controller.n_state > 2 * LAW_ROWS:
            return None
        st = self.layout.split(self.initial_state())
        g = held_control(self._deferred_control)
        law = state_law(g, self.p, np.r_[st["z"], st["buf"][:self.plant.n_u]], A,
                        self.noise_entries)
        if law is None or law.K.shape[0] != self.plant.n_u + law.lin.size + law.out.size:
            return None
        try:
            out = LinearLaw(law, self.controller.n_state, self.layout.n_x)
        except ValueError:  # pragma: no cover - a held input that is not the command
            return None
        return out if out.rows <= LAW_ROWS else None

    @cached_property
    def mpc_c_loop(self) -> MPCCLoop:
        """The compiled loop of an MPC controller with its OSQP-generated solver
        (:class:`~reatool.simulation._mpc_loop.MPCCLoop`; compiled when first used)."""
        return MPCCLoop(self.matrix_loop, self.limit, self.controller, self.plant, self.p)

    @cached_property
    def matrix_loop(self) -> MatrixLoop:
        """The matrix-form engine of this loop (:class:`~reatool.simulation._matrix_loop.
        MatrixLoop`) with the controller evaluated on every column."""
        offsets = [self.offset(j) for j in range(self.n_sub)]
        if self.controller.symbolic:
            p, calls = self.p, {}
            held = self.reads_held  # the Function built when first called (the
            # compiled engine builds its own)

            def control(X, w0, Z, t, Uh):
                c = X.shape[0]
                if c not in calls:  # mapped over the columns, t and p shared
                    calls[c] = RowCall(self.control, c, shared=(3, 4))
                return calls[c](X, w0, Z, t, p, *((Uh,) if held else ()))
        else:
            def control(X, w0, Z, t, Uh):
                if X.shape[0] != 1:
                    raise ValueError(f"controller {self.controller.name!r} is evaluated "
                                     "from Python: one column at a time")
                u, zn = self.command(None, X[0], w0[0], Z[0], t, Uh[0])
                return u[None, :], zn[None, :]
        return MatrixLoop(self.matrices, self.layout, offsets, control)

    # --- running ------------------------------------------------------------------------
    def engine(self, engine: str = "auto", compile: bool = False, calls: int = 1,
               columns: int = 1) -> str:
        """The engine (:data:`ENGINES`) a run takes: ``engine`` itself, or for ``auto``
        the least estimated time among those the loop admits (:meth:`estimates`) for
        ``columns`` columns in one call and a compile shared by ``calls`` calls
        (:func:`reatool.simulation._engines.choose`).

        Parameters
        ----------
        engine : str
            An engine name of :data:`ENGINES`, or ``"auto"`` (a former ``path`` name reads too).
        compile : bool
            ``auto``: allow a compiled engine.
        calls : int
            Calls sharing one compile (spreads the compile time).
        columns : int
            Columns run in one call (spreads the modal engine's set-up).

        Returns
        -------
        str
            The engine's name.
        """
        return choose(self, engine_name(engine, None), compile, calls, columns).name

    def estimates(self, calls: int = 1, columns: int = 1, compile: bool = False
                  ) -> dict[str, float]:
        """Estimated seconds per run (column) of each engine ``auto`` chooses among
        (:func:`reatool.simulation._engines.candidates`; ``compiled`` with its compile
        spread over the columns of ``calls`` calls, ``modal`` with its set-up spread over
        ``columns`` columns in one call).

        Parameters
        ----------
        calls : int
            Calls sharing one compile.
        columns : int
            Columns run in one call.
        compile : bool
            Whether the compiled engine is a candidate.

        Returns
        -------
        dict of str to float
            Per engine name, estimated seconds per column.
        """
        return {e.name: e.cost(calls, columns) for e in candidates(self, compile)}

    def run(self, excitations: Sequence, engine: str = "auto", compile: bool = False, *,
            initial: RunState | None = None, actuator_params: np.ndarray | None = None,
            path: str | None = None) -> Result:
        """Run the closed loop under excitations.

        Parameters
        ----------
        excitations : sequence
            Wind and ground-motion objects acting together.
        engine : {"auto", "vm", "jit", "blas", "compiled", "modal"}
            The engine (:data:`ENGINES`; ``auto``: :meth:`engine`).
        compile : bool
            ``auto``: a compiled engine (``compiled``; ``jit`` for a loop without a
            matrix form).
        initial : RunState, optional
            Continue from this state (e.g. another run's ``Result.final``).
        actuator_params : numpy.ndarray, optional
            The actuator model's parameters (default its own :meth:`Actuator.params`).
        path : str, optional
            Deprecated: the former name of ``engine`` (``"symbolic"``, ``"stepping"``
            and the engine names still read).

        Returns
        -------
        Result
            ``info["engine"]`` names the engine that ran.

        Raises
        ------
        ComputationError
            The run diverged.
        """
        eng = choose(self, engine_name(engine, path), compile)
        if initial is None:  # a run from rest: nothing left over from an earlier run
            self.controller.start_run()
        init = self.initial_state(initial)
        with blas_threads(1):
            col = eng.run_columns([excitations], init[None, :], [self.N], actuator_params)[0]
        return self.result_from_records(col.records, col.final, eng.name)

    def run_batch(self, excitation_sets: Sequence[Sequence], *,
                  durations: Sequence[float] | None = None, parameters=None,
                  engine: str = "auto", path: str | None = None) -> list[Result]:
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
        engine : {"auto", "vm", "jit", "blas", "compiled", "modal"}
            As :meth:`run`.
        path : str, optional
            Deprecated: the former name of ``engine``.

        Returns
        -------
        list of Result
            In column order; ``info["engine"]`` says how they were computed.

        Raises
        ------
        ComputationError
            A column diverged (the message names the column).
        """
        out = self._columns(excitation_sets, durations, parameters,
                            engine_name(engine, path), None)
        for k, r in enumerate(out):
            if isinstance(r, ComputationError):
                raise ComputationError(f"column {k}: {r}") from None
        return out

    def run_columns(self, excitation_sets: Sequence[Sequence], *,
                    durations: Sequence[float] | None = None, parameters=None,
                    engine: str = "auto", workers: int | None = None,
                    path: str | None = None) -> list[Result | ComputationError]:
        """:meth:`run_batch` with a diverged column's error in its place instead of
        raised (sweeps record failed points and go on).

        ``workers``: threads for groups of columns with their own parameters (default:
        the machine's cores).

        Parameters
        ----------
        excitation_sets : sequence of sequences
            Per column, the excitations acting together.
        durations : sequence of float, optional
            Per column a duration [s] up to the loop's (as :meth:`run_batch`).
        parameters : array-like, shape (n_p, k), optional
            Per column the plant's parameter values (default: this loop's).
        engine : str
            As :meth:`run`.
        workers : int, optional
            Threads for groups of columns with their own parameters (default: the machine's
            cores).
        path : str, optional
            Deprecated: the former name of ``engine``.

        Returns
        -------
        list of Result or ComputationError
            In column order; a diverged column's error in its place.
        """
        return self._columns(excitation_sets, durations, parameters,
                             engine_name(engine, path), workers)

    def _columns(self, excitation_sets: Sequence[Sequence], durations, parameters,
                 engine: str, workers: int | None) -> list[Result | ComputationError]:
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
                                      [n_samples[j] for j in cols], engine,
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
                      engine: str = "auto", calls: int = 1
                      ) -> list[Result | ComputationError]:
        """Columns at this loop's parameters (see :meth:`run_columns`).

        Parameters
        ----------
        excitation_sets : sequence of sequences
            Per column, the excitations acting together.
        n_samples : sequence of int
            Per column, the samples to run (up to the loop's).
        engine : str
            An engine name or ``"auto"``.
        calls : int
            Calls sharing one compile (for ``auto``'s choice).

        Returns
        -------
        list of Result or ComputationError
            In column order; a diverged column's error in its place.
        """
        eng = choose(self, engine, calls=calls, columns=len(excitation_sets))
        init = np.repeat(self.initial_state()[None, :], len(excitation_sets), axis=0)
        with blas_threads(1):
            cols = eng.run_columns(excitation_sets, init, n_samples)
        return [self._checked(lambda col=col: self.result_from_records(
            col.records, col.final, eng.name)) for col in cols]

    @staticmethod
    def _checked(make: Callable) -> Result | ComputationError:
        try:
            return make()
        except ComputationError as exc:
            return exc

    def result(self, O: np.ndarray, final: np.ndarray, engine: str = "vm") -> Result:
        """The :class:`Result` of a run's records (one column per sample) and final run
        state.

        Parameters
        ----------
        O : numpy.ndarray, shape (record_size, n_samples)
            The run's records (:attr:`layout`).
        final : numpy.ndarray
            The run-state vector after the last sample.
        engine : str
            The engine's name, recorded in ``info["engine"]``.

        Returns
        -------
        Result

        Raises
        ------
        ComputationError
            The run diverged (which state or output, and when).
        """
        return self.result_from_records(self.layout.unpack(O), final, engine)

    def result_from_records(self, rec: dict[str, np.ndarray], final: np.ndarray,
                            engine: str) -> Result:
        """The :class:`Result` of per-step records ``{name: (n_steps, size)}`` and the
        final run state (see :meth:`result`): the one place where every engine's columns
        become results (times, energies, electrical histories, the divergence check).

        Parameters
        ----------
        rec : dict of str to numpy.ndarray
            Per record name, its history with one row per integration step
            (:meth:`RunLayout.unpack <reatool.simulation.layout.RunLayout.unpack>`).
        final : numpy.ndarray
            The run-state vector after the last sample.
        engine : str
            The engine's name, recorded in ``info["engine"]``.

        Returns
        -------
        Result
            With its electrical histories (``electrical``).

        Raises
        ------
        ComputationError
            The run diverged.
        """
        pl, lay = self.plant, self.layout
        X, Y, U, Ew = rec["X"], rec["Y"], rec["U"], rec["Ework"]
        n = U.shape[0]  # X may be deferred (the modal engine)
        t = self.t0 + np.arange(n) * self.options.dt if self.t0 else (
            np.arange(n) * self.options.dt)
        state = lay.state(final)
        work = np.vstack([Ew, state.E[None, :]]) if lay.n_e else np.zeros((n + 1, 0))
        res = Result(self.controller.name, t, X, Y, U, work, state.x, list(pl.state_names),
                     list(pl.output_names), list(pl.input_names), self.options.dt,
                     {"engine": engine, "sample_time": self.options.Ts,
                      "delay": self.options.delay, **self.method_info()}, final=state,
                     signals=pl.signals)
        self.check(res)
        res.electrical = self.actuator.histories(rec, state.a, t)
        return res

    def method_info(self) -> dict:
        """How the run integrates the plant: ``{"method": "exact" | "rk4" | "cvodes"}``,
        with ``substeps`` for RK4 and ``rtol``/``atol`` for CVODES
        (``Result.info`` of every run of this loop).

        Returns
        -------
        dict
        """
        opt = self.options
        if opt.method == "cvodes":
            rtol, atol = opt.tolerances
            return {"method": "cvodes", "rtol": rtol, "atol": atol}
        exact = opt.method != "rk4" and self.linear and self.actuator.stage_rule is None
        return {"method": "exact"} if exact else {"method": "rk4", "substeps": opt.substeps}

    def check(self, res: Result) -> None:
        """Raise :class:`ComputationError` if a run diverged (a state beyond
        :data:`~reatool.simulation.layout.BLOWUP` or a non-finite output), naming what
        diverged and when, with what fits the case
        (:func:`~reatool.simulation.diagnosis.divergence_hint`).

        Parameters
        ----------
        res : Result
            A run of this loop.

        Raises
        ------
        ComputationError
            The run diverged.
        """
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
        outputs, e.g. of :meth:`differentiable_function`.

        Parameters
        ----------
        acc : numpy.ndarray
            Run states, one column per sample (:attr:`layout`).
        out : numpy.ndarray
            The run's ``out`` (any layout: only its finiteness is checked).

        Raises
        ------
        ComputationError
            The run diverged.
        """
        x = self.layout.split(np.asarray(acc, float))["x"]
        hit = first_divergence(x.T, None)
        if hit is None and np.all(np.isfinite(out)):
            return
        k = hit[0] if hit is not None else out.shape[1] - 1
        what = "" if hit is None else f": {self.plant.state_names[hit[1]]} = {x[hit[1], k]:.3g}"
        raise ComputationError(f"the run with controller {self.controller.name!r} diverged "
                               f"near t = {self.t0 + (k + 1) * self.options.Ts:.4g} s{what} "
                               f"(SI); {divergence_hint(self)}")
