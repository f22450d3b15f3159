"""Switching model: the inverter's PWM or hysteresis switching resolved (short windows).

State per step: the three phase currents, the PI integrators, the held leg duty ratios
(PWM) or switch states (hysteresis), the measured link voltage, the store's state, the
held torque reference and the energy accumulators.  Each step of ``dt`` (1 µs for 25 kHz
PWM with 20 steps per half carrier period) applies, per leg, the exact volt-seconds of the
switching pattern inside the step (the fraction of the step during which the carrier is
below the leg's duty ratio), and integrates the phase equations exactly for that constant
voltage (``i(t) = i_ss + (i_0 - i_ss) e^{-t Rs/Ls}``), with the emf at the step's middle
angle.  The losses and works over the step are the exact integrals of that solution, so the
link energy equals copper + converter loss + mechanical work + change of magnetic energy to
rounding.  Hysteresis comparators act at the start of each step (choose ``dt`` small: the
current moves up to ``V_dc dt/Ls`` past the band in one step).

The rotor motion is prescribed (`reatool.electrical.motion.PrescribedMotion`), so the model
runs without the mechanical plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reatool.electrical import _math as m
from reatool.electrical._compile import cached_loop
from reatool.electrical._params import structure_key, symbolic_twin
from reatool.electrical.drive import HysteresisControl, PWMControl, TorqueDrive
from reatool.electrical.energy import EnergyAccount
from reatool.electrical.machine import emf_shape
from reatool.electrical.motion import PrescribedMotion, as_signal
from reatool.electrical.storage import Store, VoltageSource
from reatool.errors import InputError

__all__ = ["SwitchingModel", "SwitchingResult"]

_NX = 17  # i(3), xi(3), hold(3), v_meas, x_store, te_held, W_dc, W_store, W_cu, W_conv, W_mech
_NU = 7  # te_cmd, theta_e0, theta_e1, omega_m, carrier0, carrier1, sample
_Y = ["i_a", "i_b", "i_c", "torque", "torque_mean", "torque_ref", "v_dc", "i_dc",
      "s_a", "s_b", "s_c", "store_loss"]


@dataclass
class SwitchingResult:
    """Time histories of a switching run (SI), sampled at the end of each step.

    Attributes
    ----------
    t : ndarray (N,)
        Step end times [s].
    currents : ndarray (N, 3)
        Phase currents [A].
    torque : ndarray (N,)
        Electromagnetic torque at the step ends [N·m].
    torque_mean : ndarray (N,)
        Torque averaged over each step (mechanical power / speed) [N·m].
    torque_reference : ndarray (N,)
        The drive's torque reference (after mode and protection) [N·m].
    torque_command : ndarray (N,)
        The command given [N·m] (at the step starts).
    v_dc, i_dc : ndarray (N,)
        Link voltage and current averaged over each step [V], [A].
    switches : ndarray (N, 3)
        Leg on-fractions of each step (0/1 for hysteresis).
    theta_e, omega_m : ndarray (N,)
        Electrical angle at the step ends [rad], mechanical speed [rad/s].
    store_state : ndarray (N,)
        The store's state after each step.
    energy : EnergyAccount
        Energies over the run.
    energy_history : dict of ndarray
        Cumulative ``dc``, ``store``, ``copper``, ``converter``, ``mechanical`` [J].
    dt : float
        Step [s].
    """

    t: np.ndarray
    currents: np.ndarray
    torque: np.ndarray
    torque_mean: np.ndarray
    torque_reference: np.ndarray
    torque_command: np.ndarray
    v_dc: np.ndarray
    i_dc: np.ndarray
    switches: np.ndarray
    theta_e: np.ndarray
    omega_m: np.ndarray
    store_state: np.ndarray
    energy: EnergyAccount
    energy_history: dict
    dt: float

    def switching_frequency(self) -> np.ndarray:
        """Average switching frequency of each leg [Hz] (on-off transitions / 2 / time)."""
        s = np.round(self.switches) if self.switches.size else self.switches
        edges = np.abs(np.diff(s, axis=0)).sum(axis=0)
        return edges / 2.0 / (self.t[-1] - self.t[0] + self.dt)


class SwitchingModel:
    """The drive, machine and DC-link store with the switching resolved.

    Parameters
    ----------
    drive : TorqueDrive
        Machine, current control (PWM or hysteresis), mode and limits.
    store : Store, optional
        DC-link source or store (default: a stiff source at the machine's rated voltage).
    dt : float, optional
        Step [s]; hysteresis only (default 0.1 µs).  For PWM the step is half a carrier
        period divided by ``substeps``.
    substeps : int
        Steps per half carrier period (PWM).
    jit : bool, optional
        Compile the loop with the C compiler (default: if one is found).
    """

    def __init__(self, drive: TorqueDrive, store: Store | None = None, *,
                 dt: float | None = None, substeps: int = 20, jit: bool | None = None):
        self.drive = drive
        if store is None:
            if not math.isfinite(drive.machine.voltage):
                raise InputError("no store given and the machine has no rated voltage")
            store = VoltageSource(drive.machine.voltage)
        self.store = store
        if isinstance(drive.control, PWMControl):
            self.substeps = int(substeps)
            if self.substeps < 1:
                raise InputError(f"substeps must be >= 1, got {substeps}")
            self.dt = drive.control.sample_time / self.substeps
        else:
            self.substeps = 1
            self.dt = 1e-7 if dt is None else float(dt)
            if not self.dt > 0:
                raise InputError(f"dt must be positive, got {dt}")
        self.jit = jit
        twin_d, syms_d, names_d, vals_d = symbolic_twin(drive, "drive")
        twin_s, syms_s, names_s, vals_s = symbolic_twin(store, "store")
        self._twin = (twin_d, twin_s)
        self._psyms = syms_d + syms_s
        self.param_names = names_d + names_s
        self.p0 = np.array(vals_d + vals_s, float)
        self._key = ("switching", structure_key(drive), structure_key(store), self.dt)

    # -- the step ----------------------------------------------------------------------
    def step_function(self) -> ca.Function:
        """``step(x, u, p) -> (x_next, y)`` (see the module docstring for x, u, y)."""
        drive, store = self._twin
        x = ca.SX.sym("x", _NX)
        u = ca.SX.sym("u", _NU)
        p = ca.vertcat(*self._psyms) if self._psyms else ca.SX(0, 1)
        xn, y = _step(drive, store, self.dt, x, u)
        return ca.Function("switching_step", [x, u, p], [xn, y],
                           ["x", "u", "p"], ["x_next", "y"])

    def initial_state(self) -> np.ndarray:
        """Zero currents and energies, store at its initial state."""
        x0 = np.zeros(_NX)
        xs = self.store.initial_state()
        x0[6:9] = 0.5 if isinstance(self.drive.control, PWMControl) else 0.0
        x0[9] = float(self.store.open_circuit_voltage(xs))
        x0[10] = xs
        return x0

    def inputs(self, duration: float, torque_command: Any, motion: PrescribedMotion
               ) -> tuple[np.ndarray, np.ndarray]:
        """Step start times and the 7 × N input matrix for a run."""
        n = int(math.ceil(duration / self.dt - 1e-9))
        k = np.arange(n)
        t0 = k * self.dt
        t1 = (k + 1) * self.dt
        pp = self.drive.machine.pole_pairs
        cmd = as_signal(torque_command)
        u = np.empty((_NU, n))
        u[0] = cmd(t0)
        u[1] = pp * motion.angle(t0)
        u[2] = pp * motion.angle(t1)
        u[3] = motion.speed(0.5 * (t0 + t1))
        if isinstance(self.drive.control, PWMControl):
            ns = self.substeps
            j = k % (2 * ns)
            rising = j < ns
            c0 = np.where(rising, j / ns, 1.0 - (j - ns) / ns)
            u[4] = c0
            u[5] = np.where(rising, c0 + 1.0 / ns, c0 - 1.0 / ns)
            u[6] = (j % ns == 0).astype(float)
        else:
            u[4] = 0.0
            u[5] = 1.0
            u[6] = 1.0
        return t0, u

    def simulate(self, duration: float, torque_command: Any,
                 motion: PrescribedMotion | float = 0.0, *, chunk: int = 4000,
                 x0: np.ndarray | None = None) -> SwitchingResult:
        """Run a window.

        Parameters
        ----------
        duration : float
            Window length [s].
        torque_command : float, callable or (t, values)
            Torque command ``Te*(t)`` [N·m] (read at each step start; the PWM drive samples
            it at the carrier's peaks and valleys).
        motion : PrescribedMotion or float
            Rotor motion, or a constant mechanical speed [rad/s] from angle 0.
        chunk : int
            Steps per compiled call.
        x0 : ndarray, optional
            Initial state (`initial_state` by default).
        """
        if not isinstance(motion, PrescribedMotion):
            motion = PrescribedMotion.constant_speed(float(motion))
        t0, u = self.inputs(duration, torque_command, motion)
        loop = cached_loop(self._key, self.step_function, chunk, self.jit)
        x_init = self.initial_state() if x0 is None else np.asarray(x0, float)
        xs, ys = loop.run(x_init, u, self.p0)
        if not np.all(np.isfinite(xs[-1])):
            from reatool.errors import ComputationError

            raise ComputationError("switching model diverged (non-finite state)")
        return self._result(t0, u, x_init, xs, ys)

    def _result(self, t0: np.ndarray, u: np.ndarray, x_init: np.ndarray, xs: np.ndarray,
                ys: np.ndarray) -> SwitchingResult:
        mc = self.drive.machine
        i_end = xs[-1, 0:3]
        w_mag = 0.5 * mc.Ls * (np.sum(i_end ** 2) - np.sum(x_init[0:3] ** 2))
        w = xs[-1, 12:17] - x_init[12:17]
        xs_end = xs[-1, 10]
        store_change = float(self.store.energy(xs_end) - self.store.energy(x_init[10]))
        acc = EnergyAccount(dc=float(w[0]), copper=float(w[2]), converter=float(w[3]),
                            mechanical=float(w[4]), magnetic_change=float(w_mag),
                            store_change=store_change, store_loss=float(ys[:, 11].sum()))
        hist = {name: xs[:, 12 + j] - x_init[12 + j]
                for j, name in enumerate(("dc", "store", "copper", "converter", "mechanical"))}
        return SwitchingResult(
            t=t0 + self.dt, currents=ys[:, 0:3], torque=ys[:, 3], torque_mean=ys[:, 4],
            torque_reference=ys[:, 5], torque_command=u[0].copy(), v_dc=ys[:, 6],
            i_dc=ys[:, 7], switches=ys[:, 8:11], theta_e=u[2].copy(), omega_m=u[3].copy(),
            store_state=xs[:, 10], energy=acc, energy_history=hist, dt=self.dt)


def _step(drive: TorqueDrive, store: Store, dt: float, x: Any, u: Any) -> tuple[Any, Any]:
    """One step of the switching model (CasADi SX)."""
    mc = drive.machine
    i0 = x[0:3]
    xi = x[3:6]
    hold = x[6:9]
    v_meas = x[9]
    xs = x[10]
    te_held = x[11]
    te_cmd, th0, th1, w, c0, c1, smp = (u[k] for k in range(_NU))
    thm = 0.5 * (th0 + th1)
    ctl = drive.control

    # sampling instant: torque reference (mode, limits, store protection), current commands
    te_new, _ = drive.reference(te_cmd, w, store, xs)
    is_smp = smp > 0.5
    te_ref = ca.if_else(is_smp, te_new, te_held)
    i_ref = drive.current_references(te_ref, th0)
    err = i_ref - i0

    if isinstance(ctl, PWMControl):
        kp, ki = ctl.gains(mc)
        th = ctl.sample_time
        v_ff = 0.0 * err
        if ctl.feedforward:
            w_e = mc.pole_pairs * w
            v_ff = mc.back_emf(th0 + 0.5 * w_e * th, w)
        v_link = m.fmax(v_meas, 1e-6)

        def duty_of(xi_: Any) -> Any:
            v = kp * err + xi_ + v_ff
            return 0.5 + (v - m.total3(v) / 3.0) / v_link

        # conditional integration (anti-windup): integrate only while no leg saturates
        free = m.as_float(m.total3(m.as_float(m.fabs(duty_of(xi) - 0.5) < 0.5)) > 2.5)
        xi_new = xi + free * ki * th * err
        duty = m.clip(duty_of(xi_new), 0.0, 1.0)
        xi_next = ca.if_else(is_smp, xi_new, xi)
        hold_next = ca.if_else(is_smp, duty, hold)
        r = m.clip((hold_next - c0) / (c1 - c0), 0.0, 1.0)
        frac = ca.if_else(c1 > c0, r, 1.0 - r)
    elif isinstance(ctl, HysteresisControl):
        h = ctl.band
        frac = ca.if_else(err > h, 1.0 + 0.0 * hold, ca.if_else(err < -h, 0.0 * hold, hold))
        hold_next = frac
        xi_next = xi
    else:  # pragma: no cover - guarded by TorqueDrive's type
        raise TypeError(type(ctl))

    voc = store.open_circuit_voltage(xs)
    r_s = store.resistance
    i_dc0 = m.total3(frac * i0)
    v_dc = voc - r_s * i_dc0
    v_leg = frac * v_dc - drive.on_state_drop * ca.sign(i0)
    e = mc.back_emf(thm, w)
    u_ph = (v_leg - m.total3(v_leg) / 3.0) - (e - m.total3(e) / 3.0)

    a = ca.exp(-mc.Rs * dt / mc.Ls)
    b = 1.0 - a
    tau = mc.Ls / mc.Rs
    i_ss = u_ph / mc.Rs
    d0 = i0 - i_ss
    i1 = i_ss + d0 * a
    int_i = i_ss * dt + d0 * tau * b
    int_i2 = i_ss * i_ss * dt + 2.0 * i_ss * d0 * tau * b + d0 * d0 * tau * 0.5 * b * (1.0 + a)

    w_cu = mc.Rs * m.total3(int_i2)
    w_mech = m.total3(e * int_i)
    w_conv = drive.on_state_drop * m.total3(ca.sign(i0) * int_i)
    q_dc = m.total3(frac * int_i)
    w_dc = v_dc * q_dc
    i_dc = q_dc / dt
    xs1 = store.clamp(xs + store.derivative(xs, i_dc) * dt)
    w_store = store.energy(xs) - store.energy(xs1)
    store_loss = r_s * i_dc0 * q_dc

    f1 = emf_shape(th1)
    fm = emf_shape(thm)
    te_end = mc.pole_pairs * mc.Kb * m.total3(f1 * i1)
    te_mean = mc.pole_pairs * mc.Kb * m.total3(fm * int_i) / dt

    xn = ca.vertcat(i1, xi_next, hold_next, v_dc, xs1, te_ref,
                    x[12] + w_dc, x[13] + w_store, x[14] + w_cu, x[15] + w_conv, x[16] + w_mech)
    y = ca.vertcat(i1, te_end, te_mean, te_ref, v_dc, i_dc, frac, store_loss)
    return xn, y
