r"""2-quadrant generation mode of the regenerative actuator (dissertation ch. 10.2–10.3).

In the generation mode the actuator works strictly as a generator (quadrants II and IV
of the dissertation's Fig. 10.2): the controller commands a force or torque of a given
magnitude whose polarity opposes the damper's stroke velocity,

:math:`u_{i} = -\text{command}_{i} \cdot \operatorname{sgn}(\dot{s}_{i})`         (or
:math:`-\text{command}_{i} \cdot \operatorname{sat}(\dot{s}_{i} / \text{band}_{i})`),

with :math:`\dot{s}_{i}` the stroke velocity of the damper that input :math:`i` drives.  The damper
force is :math:`u` itself without an actuator model and :math:`n \cdot T_{e}` with one
(:math:`n > 0` the screw ratio), so force and command have the same sign and the actuator power
:math:`p_{i} = \text{force}_{i} \cdot \dot{s}_{i}` is never positive.

What is guaranteed.  The sampled law fixes the command's magnitude (held over the
sample, delayed, limited); the sign is the drive's: :meth:`Generation.actuation` is
applied by the engine at every integration stage with the state of that stage, so the
force opposes the stroke velocity *of the moment* and the power is never positive,
within a hold as at the samples, and the integrated actuator work never increases
(tested).  :math:`\operatorname{sgn}(\dot{s})` is regularised as
:math:`\operatorname{sat}(\dot{s} / v_{b})` with :math:`v_{b} = 2 |u| g \, \mathit{dt}` (:math:`g` =
stroke acceleration per unit input): the velocity the command stops in two steps.  Below it the
drive brakes like a damper that holds the stroke — the physics of a brake that cannot exceed what
stops the motion — and the integration stays stable and energy-consistent even for commands that
lock the damper (the dissertation's Ex. 10.2/10.4). With ``band`` the shape is
:math:`\operatorname{sat}(\dot{s} / \text{band})` with the full (saturated) command as magnitude.  A
run with this rule is integrated by RK4 and is not differentiated by ``reatool sensitivity``.

Safety monitor (seed: "the controller has to monitor the structure's response, making
sure that it is always within the safety limits").  With ``safety`` the controller
hands over to another, 4-quadrant controller while :math:`|\text{output}| > \text{limit}` (decided
at the sample for the command, and by the drive rule at the state of each stage; no hysteresis: back
to generation as soon as the response is within the limit).  The switch is a CasADi ``if_else``, so
the whole controller stays symbolic; the other controller must be symbolic too.  Its internal state
(if any) is carried and updated at every sample, so that it is warm when it takes over.

On a state estimate (``sensors`` and ``estimator``) the estimator is designed on the model
braked by the drive (:meth:`Generation.drive_gain`: within its band the drive is the linear
brake :math:`-K x` for every command), not with the command as the applied input.  A safety
monitor is refused there: the drive hands over on the true response at every stage, which
the controller deciding on its estimate does not know.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reatool.control._spec import ControllerSpec
from reatool.control.base import Controller, DesignContext
from reatool.control.tunables import limit_entries
from reatool.errors import ComputationError, InputError
from reatool.units import to_si

__all__ = ["Generation", "SafetyMonitor"]


def _is_casadi(x: Any) -> bool:
    return isinstance(x, ca.SX | ca.MX | ca.DM)


@dataclass
class SafetyMonitor:
    r"""Hand over to ``controller`` while :math:`|\text{output}| > \text{limit}`.

    Attributes
    ----------
    output : str
        A plant output that depends on the state only (a displacement, drift, stroke,
        velocity).
    limit : float
        Threshold, SI (in the output's kind: m, m/s).
    controller : Controller
        A symbolic (4-quadrant) controller, designed together with the generation mode.
    """

    output: str
    limit: float
    controller: Controller


def _row(lin, name: str, key: str) -> np.ndarray:
    if name not in lin.output_names:
        raise InputError(f"unknown output {name!r}; known: {', '.join(lin.output_names)}",
                         key=key)
    i = lin.output_index(name)
    if np.any(np.asarray(lin.D)[i]) or np.any(np.asarray(lin.Dw)[i]):
        raise InputError(f"output {name!r} depends on the input or the disturbance; "
                         "monitor a displacement, drift, stroke or velocity", key=key)
    return np.asarray(lin.C, float)[i]


class Generation(Controller):
    r"""Generation-only command
    :math:`u = -\text{command} \cdot \operatorname{sgn}(\text{stroke velocity})`.

    Parameters
    ----------
    command : float or sequence of float
        Magnitude of the force (or torque, with an actuator) command, SI; one for all
        inputs or one per input; non-negative.
    band : float or sequence of float, optional
        Stroke-velocity band [m/s]: :math:`\operatorname{sgn}(\dot{s})` is replaced by
        :math:`\operatorname{sat}(\dot{s} / \text{band})` (a smooth start against chattering around
        :math:`\dot{s} = 0`; the power stays :math:`\le 0`).
    safety : SafetyMonitor, optional
        Hand-over to a 4-quadrant controller while a response exceeds a limit.
    name : str
    force_limit : float, optional
        Saturation of each input, SI.

    Attributes
    ----------
    Csv : ndarray, shape (n_u, n_x)
        Rows of the stroke velocities in the measured (mechanical) state, after design.
    Cy : ndarray, shape (n_x,)
        Row of the monitored output (with ``safety``).
    """

    kind = "generation"
    symbolic = True

    def __init__(self, command: float | Sequence[float] = 0.0, *,
                 band: float | Sequence[float] | None = None,
                 safety: SafetyMonitor | None = None, name: str = "GEN",
                 force_limit: float | None = None):
        super().__init__(name=name, force_limit=force_limit)
        c = np.atleast_1d(np.asarray(command, float)).ravel()
        if c.size == 0 or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise InputError(f"command must be a non-negative magnitude, got {command!r}",
                             key=self._key("command"))
        self.command = c
        if band is not None:
            b = np.atleast_1d(np.asarray(band, float)).ravel()
            if b.size == 0 or not np.all(np.isfinite(b)) or np.any(b <= 0):
                raise InputError(f"band must be positive, got {band!r}", key=self._key("band"))
            self.band: np.ndarray | None = b
        else:
            self.band = None
        if safety is not None:
            if not (np.isfinite(safety.limit) and safety.limit > 0):
                raise InputError(f"must be positive, got {safety.limit!r}",
                                 key=self._key("safety.limit"))
            if not getattr(safety.controller, "symbolic", False):
                raise InputError(f"controller {safety.controller.name!r} is not symbolic; "
                                 "the safety monitor needs a controller written in CasADi "
                                 "(proportional, lqr, sliding, state-feedback …)",
                                 key=self._key("safety.controller"))
            if isinstance(safety.controller, Generation):
                raise InputError("the safety controller must be a 4-quadrant controller, "
                                 "not another generation mode",
                                 key=self._key("safety.controller"))
        self.safety = safety
        self.Csv: np.ndarray | None = None
        self.Cy: np.ndarray | None = None

    @classmethod
    def from_table(cls, spec: ControllerSpec) -> Generation:
        """Keys: ``command`` (force/torque magnitude, one or one per input), ``band``
        (optional stroke velocity), ``safety = {output, limit, controller}`` (controller:
        the name of another controller of the study, or an inline table),
        ``force_limit``.

        Parameters
        ----------
        spec : ControllerSpec
            The ``[[controller]]`` table, with its plant and the model file's units.

        Returns
        -------
        Generation
            Not yet designed.
        """
        pl, t = spec.plant, spec.table
        command = spec.input_values("command", "command")
        if np.any(command < 0):
            raise spec.error("command", "must be a magnitude (not negative)")
        band = None
        if t.has("band"):
            braw = t.raw("band")
            bvals = braw if isinstance(braw, list) else [braw]
            band = np.array([to_si(v, "velocity", spec.units, key=spec.key("band"),
                                   file=spec.file) for v in bvals])
            if not np.all(np.isfinite(band) & (band > 0)):
                raise spec.error("band", "must be positive")
        safety = None
        st = t.sub("safety", None)
        if st is not None:
            output = st.string("output")
            if output not in pl.output_names:
                raise st.error("output", f"unknown output {output!r}; known: "
                               f"{', '.join(pl.output_names)}")
            kind = pl.output_kinds[pl.output_index(output)]
            if kind not in ("length", "velocity"):
                raise st.error("output", f"output {output!r} is a {kind}; monitor a "
                               "displacement, drift, stroke or velocity")
            limit = st.quantity("limit", kind, positive=True)
            other = spec.other_controller(
                st, "controller", inline_name="safety", forbid_kind="generation",
                forbid_reason="must be a 4-quadrant controller, not another generation mode")
            if not other.symbolic:
                raise st.error("controller", f"controller {other.name!r} ({other.kind}) is "
                               "not symbolic; the safety monitor needs a controller written "
                               "in CasADi (proportional, lqr, sliding, state-feedback …)")
            st.finish()
            safety = SafetyMonitor(output, limit, other)
        try:
            return cls(command, band=band, safety=safety, name=spec.name,
                       force_limit=spec.force_limit())
        except InputError as exc:
            raise exc.located(spec.file) from None

    @property
    def depends_on_model(self) -> bool:
        """That of the safety controller (False without one: the drive rule reads only
        which states are stroke velocities)."""
        return self.safety is not None and self.safety.controller.depends_on_model

    @property
    def depends_on_excitation(self) -> bool:
        """That of the safety controller (False without one)."""
        return self.safety is not None and self.safety.controller.depends_on_excitation

    def _key(self, member: str) -> str:
        return f"controller.{self.name}.{member}"

    def compute_design(self, ctx: DesignContext) -> None:
        """Find the stroke velocities (and the monitored output) in the measured state.

        Parameters
        ----------
        ctx : DesignContext
            The plant, its linearisation and the run's sample time, step and delay.

        Raises
        ------
        InputError
            A command or band with neither 1 nor one value per input.
        """
        super().compute_design(ctx)
        lin = ctx.linear
        m = len(lin.input_names)
        self.n_input = m
        for arr, what in ((self.command, "command"), (self.band, "band")):
            if arr is not None and arr.size not in (1, m):
                raise InputError(f"expected 1 or {m} values (one per input: "
                                 f"{', '.join(lin.input_names)}), got {arr.size}",
                                 key=self._key(what))
        self._cmd = np.broadcast_to(self.command, (m,)).copy()
        self._band = None if self.band is None else np.broadcast_to(self.band, (m,)).copy()
        self.Csv = np.vstack([
            _row(lin, ctx.plant.output_of(d, "stroke_velocity").name, self._key("command"))
            for d in ctx.plant.damper_names])
        # stroke acceleration per unit of each input, and the step of the drive rule
        self._g = np.abs(np.einsum("ij,ji->i", self.Csv, np.asarray(lin.B)))
        self._dt = float(ctx.dt)
        if self.safety is not None:
            self.Cy = _row(lin, self.safety.output, self._key("safety.output"))
            self.safety.controller.design(ctx)
            self.n_state = self.safety.controller.n_state
        else:
            self.n_state = 0

    def initial_state(self) -> np.ndarray:
        """The safety controller's initial state (empty without one).

        Returns
        -------
        ndarray, (n_state,)
        """
        if self.safety is None:
            return np.zeros(0)
        return np.asarray(self.safety.controller.initial_state(), float)

    def generating(self, x):
        r"""The generation command (before saturation and the safety hand-over).

        Parameters
        ----------
        x : array-like or casadi.SX, (n_measured,)
            The measured mechanical state (SI).

        Returns
        -------
        ndarray or casadi expression, (n_u,)
            :math:`-\text{command} \cdot \operatorname{sgn}(\dot{s})` (with a ``band``: the stroke
            velocity over the band, clipped to :math:`[-1, 1]`, in place of the sign).
        """
        if self.Csv is None:
            raise ComputationError(f"controller {self.name!r} used before design()")
        if _is_casadi(x):
            v = ca.mtimes(ca.DM(self.Csv), x)
            if self._band is None:
                s = ca.sign(v)
            else:
                s = ca.fmin(ca.fmax(v / ca.DM(self._band), -1), 1)
            return -ca.DM(self._cmd) * s
        v = self.Csv @ np.asarray(x, float).ravel()
        s = np.sign(v) if self._band is None else np.clip(v / self._band, -1.0, 1.0)
        return -self._cmd * s

    def law(self, x, w, z, t):
        r""":math:`u = \operatorname{sat}(-\text{command} \cdot \operatorname{sgn}(\dot{s}))`, or
        the safety controller's while :math:`|y| > \text{limit}`.

        Parameters
        ----------
        x : array-like or casadi.SX, (n_measured,)
            The measured mechanical state (SI).
        w : array-like or casadi.SX, (n_w,)
            The disturbance (SI).
        z : array-like or casadi.SX, (n_state,)
            The controller's state.
        t : float or casadi.SX
            Time [s].

        Returns
        -------
        u : array-like, shape (n_u,)
            The commanded input (before the engine's saturation and delay).
        z_next : array-like, shape (n_state,)
            The next controller state.
        """
        u = self.generating(x)
        if self.safety is None:
            return self.saturate(u), z
        other = self.safety.controller
        u_o, z_o = other.law(x, w, z, t)
        over = self.handed_over(x)
        if _is_casadi(x) or _is_casadi(u_o):
            u = ca.if_else(over, ca.vec(u_o), ca.vec(u))
            z_next = ca.vec(z_o) if self.n_state else z
            return self.saturate(u), z_next
        u = np.asarray(u_o, float).ravel() if over else u
        return self.saturate(u), z_o

    def actuation(self, u, x):
        r"""The 2-quadrant drive, applied by the engine at every integration stage.

        The sampled law fixes the magnitude of the command; the drive gives it the sign
        opposing the stroke velocity of the moment, so the power
        :math:`-|u| \, \dot{s} \operatorname{sat}(\dot{s}/v_{b})` (or
        :math:`-M \dot{s} \operatorname{sat}(\dot{s}/\text{band})`) is never positive — within a
        hold as at the samples.  While the safety monitor hands over (:math:`|y| > \text{limit}` at
        that state) the held 4-quadrant command acts unchanged.

        Parameters
        ----------
        u : casadi.SX
            The held (delayed, limited) command.
        x : casadi.SX
            The measured (mechanical) state at the stage.

        Returns
        -------
        casadi expression, (n_u,)
            The input the drive applies.
        """
        gen = self.drive_rule(u, x)
        if self.safety is None:
            return gen
        return ca.if_else(self.handed_over(x), u, gen)

    def _magnitude(self) -> np.ndarray:
        """The band rule's magnitude: the command, saturated."""
        if self.force_limit is None:
            return self._cmd
        return np.minimum(self._cmd, np.broadcast_to(
            np.asarray(limit_entries(self.force_limit), float), self._cmd.shape))

    def drive_band(self, u):
        r"""The stroke-velocity band :math:`v_{b}` of the drive rule, per input.

        Parameters
        ----------
        u : array-like or casadi.SX, (n_u,)
            The held command.

        Returns
        -------
        ndarray or casadi expression, (n_u,)
            ``band``, or :math:`\max(2 |u| g \, \mathit{dt}, 10^{-12})` without one: within it
            the drive is the linear brake of :meth:`drive_gain`.
        """
        if self._band is not None:
            return ca.DM(self._band) if _is_casadi(u) else self._band
        if _is_casadi(u):
            return ca.fmax(2 * ca.fabs(u) * ca.DM(self._g) * self._dt, 1e-12)
        return np.maximum(2 * np.abs(np.asarray(u, float).ravel()) * self._g * self._dt,
                          1e-12)

    def drive_rule(self, u, x):
        r"""The generation drive's input at state :math:`x` (numpy or CasADi), without the
        safety hand-over: :math:`-|u| \operatorname{sat}(\dot{s}/v_{b})` (with a ``band``:
        :math:`-M \operatorname{sat}(\dot{s}/\text{band})`).

        Parameters
        ----------
        u : array-like or casadi.SX, (n_u,)
            The held command.
        x : array-like or casadi.SX, (n_measured,)
            The mechanical state.

        Returns
        -------
        ndarray or casadi expression, (n_u,)
        """
        if self.Csv is None:
            raise ComputationError(f"controller {self.name!r} used before design()")
        vb = self.drive_band(u)
        if _is_casadi(u) or _is_casadi(x):
            # sgn(ṡ) regularised over the velocity the command would stop in two steps
            # (v_b = 2 |u| g dt, g = dṡ'/du): below it the drive brakes like a damper
            # that holds the stroke, so the integration stays stable and the energy
            # consistent even when the command is large enough to lock the damper
            v = ca.mtimes(ca.DM(self.Csv), x)
            mag = ca.fabs(u) if self._band is None else ca.DM(self._magnitude())
            return -mag * ca.fmin(ca.fmax(v / vb, -1), 1)
        v = self.Csv @ np.asarray(x, float).ravel()
        mag = np.abs(np.asarray(u, float).ravel()) if self._band is None else self._magnitude()
        return -mag * np.clip(v / vb, -1.0, 1.0)

    def drive_gain(self) -> np.ndarray:
        r"""The drive within its band as a linear brake: input :math:`= -K x`.

        Without a ``band`` :math:`K_{i} = \text{C}_{\dot{s},i} / (2 g_{i} \, \mathit{dt})`, the
        same for every command (the drive brakes the stroke velocity to rest in two steps);
        with one :math:`K_{i} = M_{i} \, \text{C}_{\dot{s},i} / \text{band}_{i}`.  A state
        estimator models the generation mode with it (the input the drive applies is not
        the command but this brake of the true stroke velocity).

        Returns
        -------
        ndarray, (n_u, n_measured)
        """
        if self.Csv is None:
            raise ComputationError(f"controller {self.name!r} used before design()")
        if self._band is None:
            k = 1.0 / (2.0 * np.maximum(self._g, 1e-300) * self._dt)
        else:
            k = self._magnitude() / self._band
        return k[:, None] * self.Csv

    def handed_over(self, x) -> bool | Any:
        """Whether the safety controller acts at state :math:`x` (numpy or CasADi).

        Parameters
        ----------
        x : array-like or casadi.SX, (n_measured,)
            The measured mechanical state (SI).

        Returns
        -------
        bool or casadi expression
            False without a safety monitor.
        """
        if self.safety is None:
            return False
        if _is_casadi(x):
            return ca.fabs(ca.mtimes(ca.DM(self.Cy).T, x)) > self.safety.limit
        return abs(float(self.Cy @ np.asarray(x, float).ravel())) > self.safety.limit
