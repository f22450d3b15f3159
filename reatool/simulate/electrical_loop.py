"""The closed loop with the averaged electrical model of each actuator in it.

Composed from :class:`~reatool.simulate.closed_loop.ClosedLoop` (controller design, law,
limits, delay line, the plant's integration step and the disturbance data), without a
hook in it: one controller sample is rebuilt here with, in every integration step ``dt``
and for every damper whose actuator has an electrical model
(:class:`~reatool.electrical.averaged.AveragedModel`):

1. the rotor speed at the step's start ``ω0 = n · stroke_velocity`` (``n`` the ball
   screw's ratio, from the plant's own parameters ``screw_pitch`` and
   ``screw_efficiency``) and the delayed, held torque command ``Te*`` give the drive's
   reference (mode, store protection, link-voltage limit) and the step's mean
   electromagnetic torque ``Te_mean`` (exact first-order lag of the current loop);
2. the plant steps with ``Te_mean`` held as its ``"<damper>.torque"`` input, instead of
   the command;
3. the electrical state steps with the work the plant received,
   ``Te_mean · n · Δstroke`` (so the mechanical term of the electrical energy account is
   the actuator work of the mechanical energy balance, up to the plant integrator's
   quadrature of ``∫ u θ' dt``), the copper, converter and magnetic terms, the link
   current and the store.

Dampers without an electrical model keep the ideal actuator (input = command).  The
result is the usual :class:`~reatool.simulate.result.Result` (``u`` the applied torques)
plus, per electrical damper, an :class:`ElectricalHistory` with its time histories and
:class:`~reatool.electrical.energy.EnergyAccount`.  Both engine paths exist: *symbolic*
(one ``mapaccum`` over the samples) and *stepping* (a Python loop over the samples, for
controllers that are not CasADi expressions, e.g. MPC); they agree to round-off.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from reatool.control.base import Controller
from reatool.electrical.averaged import OUTPUT_NAMES, STATE_NAMES, AveragedModel
from reatool.electrical.energy import EnergyAccount
from reatool.errors import ComputationError, InputError
from reatool.numerics import jit_options
from reatool.simulate.closed_loop import ClosedLoop, _check_divergence
from reatool.simulate.options import RunOptions
from reatool.simulate.result import Result
from reatool.simulate.step import N_FLOWS

__all__ = ["ElectricalHistory", "ElectricalRun", "ElectricalLoop", "simulate_electrical"]

_NE = len(STATE_NAMES)
_NYE = len(OUTPUT_NAMES)


@dataclass
class ElectricalHistory:
    """One actuator's electrical time histories in a coupled run (SI).

    Attributes
    ----------
    damper : str
    t : ndarray (N,)
        Step start times [s] (the run's ``Result.t``).
    states : ndarray (N+1, 8)
        Electrical states (`reatool.electrical.averaged.STATE_NAMES`) at ``t`` and at
        the run's end.
    outputs : dict of ndarray (N,)
        Step outputs (`reatool.electrical.averaged.OUTPUT_NAMES`).
    torque_command : ndarray (N,)
        The delayed, limited controller command ``Te*`` acting in each step [N·m].
    torque_applied : ndarray (N,)
        The mean electromagnetic torque the plant received in each step [N·m].
    model : AveragedModel
    energy : EnergyAccount
        Over the run.
    """

    damper: str
    t: np.ndarray
    states: np.ndarray
    outputs: dict
    torque_command: np.ndarray
    torque_applied: np.ndarray
    model: AveragedModel
    energy: EnergyAccount

    def store_energy(self) -> np.ndarray:
        """The store's energy at ``t`` and at the end [J] (its `Store.energy`)."""
        return np.asarray(self.model.store.energy(self.states[:, 1]), float)

    def state_of_charge(self) -> np.ndarray:
        """State of charge at ``t`` and at the end (NaN for a plain voltage source)."""
        soc = self.model.store.state_of_charge(self.states[:, 1])
        return np.broadcast_to(np.asarray(soc, float), self.states[:, 1].shape).copy()

    def summary(self) -> dict:
        """Energies [J], store state, link current and voltage of the run (SI).

        Keys: ``mechanical`` (∫Te ω dt), ``copper``, ``converter``, ``magnetic_change``,
        ``dc`` (delivered into the inverter), ``store_loss`` (series resistance),
        ``store_out``/``store_in`` (energy that left/entered the store's internal source,
        summed over the steps), ``store_change``, ``soc_min``/``soc_max`` (None for a
        voltage source), ``v_dc_min``/``v_dc_max`` [V], ``ripple_pp`` (peak-to-peak
        terminal voltage over the initial open-circuit voltage), ``i_dc_min``/
        ``i_dc_max`` [A], ``curtailed_steps`` (steps where the store protection scaled
        the command), ``balance_residual`` (``dc - mechanical - copper - converter -
        magnetic_change``, J) and ``terminal_residual`` (``-store_change - store_loss -
        dc``, J; nonzero only where an empty/full store was clamped).
        """
        e = self.energy
        dE = np.diff(self.store_energy())
        soc = self.state_of_charge()
        v, i = self.outputs["v_dc"], self.outputs["i_dc"]
        st = self.model.store
        v0 = float(st.open_circuit_voltage(st.initial_state()))
        finite = np.isfinite(soc)
        return {
            "mechanical": e.mechanical, "copper": e.copper, "converter": e.converter,
            "magnetic_change": e.magnetic_change, "dc": e.dc, "store_loss": e.store_loss,
            "store_out": float(-dE[dE < 0].sum()), "store_in": float(dE[dE > 0].sum()),
            "store_change": e.store_change,
            "soc_min": float(soc[finite].min()) if finite.any() else None,
            "soc_max": float(soc[finite].max()) if finite.any() else None,
            "v_dc_min": float(v.min()), "v_dc_max": float(v.max()),
            "ripple_pp": float((v.max() - v.min()) / v0),
            "i_dc_min": float(i.min()), "i_dc_max": float(i.max()),
            "curtailed_steps": int(np.count_nonzero(self.outputs["curtailment"] < 1 - 1e-9)),
            "balance_residual": e.residual(), "terminal_residual": e.store_residual(),
        }


@dataclass
class ElectricalRun:
    """A coupled run: the mechanical :class:`Result` and the electrical histories."""

    result: Result
    electrical: dict[str, ElectricalHistory]


class ElectricalLoop:
    """A closed loop whose actuators have averaged electrical models.

    Parameters
    ----------
    plant : Plant
    controller : Controller
    excitations : sequence
    options : RunOptions
    electrical : mapping
        ``{damper name: AveragedModel}``; each damper must have an actuator (torque input).
    nonlinear : bool
    p, x0 : array-like, optional
        Plant parameters and initial state (as :class:`ClosedLoop`).
    """

    def __init__(self, plant, controller: Controller, excitations: Sequence,
                 options: RunOptions, electrical: Mapping[str, AveragedModel], *,
                 nonlinear: bool = True, p=None, x0=None):
        self.loop = loop = ClosedLoop(plant, controller, excitations, options,
                                      nonlinear=nonlinear, p=p, x0=x0)
        self.plant, self.controller, self.options = plant, controller, options
        self.models = dict(electrical)
        self._wire()
        self._build_sample()
        self.N, self.n_sub, self.L = loop.N, loop.n_sub, loop.L

    def replace_models(self, electrical: Mapping[str, AveragedModel]) -> None:
        """Swap in models of the same structure (other parameter values, other initial
        stores) without rebuilding the sample: their parameters are inputs of the graph.

        Raises
        ------
        ValueError
            A model whose structure (fidelity options, store kind, limits) differs.
        """
        new = dict(electrical)
        if list(new) != self.dampers:
            raise ValueError(f"expected models for {self.dampers}, got {list(new)}")
        for name, m in new.items():
            if m._key != self.models[name]._key:
                raise ValueError(f"the model of {name!r} has another structure")
        self.models = new
        self.pe0 = np.concatenate([m.p0 for m in new.values()])

    # --- wiring ----------------------------------------------------------------------
    def _wire(self) -> None:
        pl = self.plant
        self.dampers = list(self.models)
        self.k_in, self.i_sv, self.i_st, self.n_expr = [], [], [], []
        for name in self.dampers:
            if f"{name}.torque" not in pl.input_names:
                raise InputError(f"damper {name!r} has no actuator (torque input); the "
                                 "electrical model needs one", key=f"electrical.{name}")
            self.k_in.append(pl.input_names.index(f"{name}.torque"))
            self.i_sv.append(pl.output_index(f"{name}.stroke_velocity"))
            self.i_st.append(pl.output_index(f"{name}.stroke"))
            self.n_expr.append((pl.param_names.index(f"damper.{name}.actuator.screw_pitch"),
                                pl.param_names.index(
                                    f"damper.{name}.actuator.screw_efficiency")))
        self.pe0 = np.concatenate([m.p0 for m in self.models.values()]) if self.models \
            else np.zeros(0)
        self.pe_sizes = [m.p0.size for m in self.models.values()]

    def _ratio(self, p, d: int):
        ip, ie = self.n_expr[d]
        return 2.0 * math.pi * p[ie] / p[ip]

    def _build_sample(self) -> None:
        loop, pl = self.loop, self.loop.model_plant
        nu, nw, n_sub, dt = self.plant.n_u, self.plant.n_w, loop.n_sub, self.options.dt
        nd = len(self.dampers)
        steps = [m.coupled_step_function(dt) for m in self.models.values()]
        x = ca.SX.sym("x", pl.n_x)
        xe = ca.SX.sym("xe", _NE * nd)
        buf = ca.SX.sym("buf", nu * loop.L)
        Wk = ca.SX.sym("W", nw * (2 * n_sub + 1))
        p = ca.SX.sym("p", pl.n_p)
        pe = ca.SX.sym("pe", int(sum(self.pe_sizes)))
        E = ca.SX.sym("E", N_FLOWS if self.options.energy else 0)
        pes, o = [], 0
        for s in self.pe_sizes:
            pes.append(pe[o:o + s])
            o += s
        cols = {k: [] for k in ("X", "Y", "U", "E", "XE", "YE", "C")}
        xi, xei, Ei = x, xe, E
        for j in range(n_sub):
            o = loop._offset(j)
            u_cmd = buf[o * nu:(o + 1) * nu]
            w3 = Wk[2 * j * nw:(2 * j + 3) * nw]
            y0 = pl.h(xi, u_cmd, w3[:nw], p)
            u_app = [u_cmd[k] for k in range(nu)]
            w_ref = []
            for d in range(nd):
                w0 = self._ratio(p, d) * y0[self.i_sv[d]]
                w_ref.append(w0)
                te = steps[d](xei[d * _NE:(d + 1) * _NE], u_cmd[self.k_in[d]], w0, 0.0,
                              pes[d])[2]
                u_app[self.k_in[d]] = te
            u_app = ca.vertcat(*u_app)
            cols["X"].append(xi)
            cols["Y"].append(pl.h(xi, u_app, w3[:nw], p))
            cols["U"].append(u_app)
            cols["E"].append(Ei)
            cols["XE"].append(xei)
            cols["C"].append(u_cmd)
            x1, flows = loop.step(xi, u_app, w3, p)
            y1 = pl.h(x1, u_app, w3[2 * nw:], p)
            xen, yes = [], []
            for d in range(nd):
                ds = y1[self.i_st[d]] - y0[self.i_st[d]]
                w_work = self._ratio(p, d) * ds / dt
                xn, ye, _ = steps[d](xei[d * _NE:(d + 1) * _NE], u_cmd[self.k_in[d]],
                                     w_ref[d], w_work, pes[d])
                xen.append(xn)
                yes.append(ye)
            cols["YE"].append(ca.vertcat(*yes) if yes else ca.SX(0, 1))
            xi, Ei = x1, Ei + flows
            xei = ca.vertcat(*xen) if xen else xei
        self.sample = ca.Function(
            "electrical_sample", [x, xe, buf, Wk, p, pe, E],
            [xi, xei, Ei] + [ca.horzcat(*cols[k]) for k in ("X", "Y", "U", "E", "XE", "YE",
                                                            "C")],
            ["x", "xe", "buf", "W", "p", "pe", "E"],
            ["x_next", "xe_next", "E_next", "X", "Y", "U", "Ework", "XE", "YE", "C"])

    def _sizes(self) -> list[int]:
        nd = len(self.dampers)
        return [self.loop.model_plant.n_x, self.plant.n_y, self.plant.n_u,
                N_FLOWS if self.options.energy else 0, _NE * nd, _NYE * nd, self.plant.n_u]

    def initial_electrical_state(self) -> np.ndarray:
        """Every model's initial state (zero torque, store at its initial state)."""
        if not self.models:
            return np.zeros(0)
        return np.concatenate([m.initial_state() for m in self.models.values()])

    # --- paths -------------------------------------------------------------------------
    def symbolic_function(self, W: np.ndarray, compile: bool = False) -> ca.Function:
        """The whole coupled run as one Function ``run(p, pe) -> (acc, out)``."""
        loop, pl, c = self.loop, self.plant, self.controller
        law = loop._law_function()
        nu = pl.n_u
        nx, nz, nb = loop.model_plant.n_x, c.n_state, nu * loop.L
        ne = N_FLOWS if self.options.energy else 0
        nxe = _NE * len(self.dampers)
        acc = ca.SX.sym("acc", nx + nz + nb + ne + nxe)
        Wk = ca.SX.sym("W", W.shape[0])
        tk = ca.SX.sym("t")
        p = ca.SX.sym("p", pl.n_p)
        pe = ca.SX.sym("pe", self.pe0.size)
        x, z = acc[:nx], acc[nx:nx + nz]
        buf = acc[nx + nz:nx + nz + nb]
        E = acc[nx + nz + nb:nx + nz + nb + ne]
        xe = acc[nx + nz + nb + ne:]
        u_cmd, z_next = law(x, Wk[:pl.n_w], z, tk)
        u_cmd = loop.limit(u_cmd, x, p)
        buf = ca.vertcat(u_cmd, buf[:nb - nu]) if nb > nu else u_cmd
        x1, xe1, E1, *blocks = self.sample(x, xe, buf, Wk, p, pe, E)
        out = ca.vertcat(*[ca.vec(b) for b in blocks])
        sample = ca.Function("sample", [acc, Wk, tk, p, pe],
                             [ca.vertcat(x1, z_next, buf, E1, xe1), out])
        run = sample.mapaccum("run", self.N)
        P = ca.MX.sym("p", pl.n_p)
        PE = ca.MX.sym("pe", self.pe0.size)
        acc0 = np.concatenate([loop.x0, c.initial_state(), np.zeros(nb + ne),
                               self.initial_electrical_state()])
        tgrid = np.arange(self.N) * self.options.Ts
        A, O = run(ca.DM(acc0), ca.DM(W), ca.DM(tgrid[None, :]), P, PE)
        opts = jit_options(compile)
        return ca.Function("electrical_closed_loop", [P, PE], [A, O], ["p", "pe"],
                           ["acc", "out"], opts)

    def run(self, excitations, path: str = "auto", compile: bool = False) -> ElectricalRun:
        """Run the coupled loop (``path`` as :meth:`ClosedLoop.run`)."""
        W = self.loop.data(excitations)
        if path == "auto":
            path = "symbolic" if self.controller.symbolic else "stepping"
        if path == "symbolic":
            if not self.controller.symbolic:
                raise ValueError(f"controller {self.controller.name!r} is not symbolic")
            F = self.symbolic_function(W, compile=compile)
            A, O = F(self.loop.p, self.pe0)
            O, final = np.array(O), np.array(A)[:, -1]
        else:
            O, final = self._stepping(W)
        return self._result(O, final, path)

    def _stepping(self, W: np.ndarray):
        def advance(x, buf, w, E, xe):
            x1, xe1, E1, *blocks = self.sample(x, xe, buf, w, self.loop.p, self.pe0, E)
            return x1, E1, xe1, blocks

        return self.loop.stepping_loop(W, advance, self.initial_electrical_state())

    def _result(self, O: np.ndarray, final: np.ndarray, path: str) -> ElectricalRun:
        loop, pl, n_sub = self.loop, self.plant, self.n_sub
        sizes = self._sizes()
        cols = O.shape[1]
        blocks, r = [], 0
        for s in sizes:
            blk = O[r:r + s * n_sub, :].reshape(s, n_sub, cols, order="F")
            blocks.append(blk.transpose(2, 1, 0).reshape(cols * n_sub, s))
            r += s * n_sub
        X, Y, U, Ew, XE, YE, C = blocks
        nx, nz, nb = sizes[0], self.controller.n_state, pl.n_u * loop.L
        ne = sizes[3]
        E_final = final[nx + nz + nb:nx + nz + nb + ne]
        xe_final = final[nx + nz + nb + ne:]
        t = np.arange(X.shape[0]) * self.options.dt
        work = np.vstack([Ew, E_final[None, :]]) if ne else np.zeros((X.shape[0] + 1, 0))
        res = Result(self.controller.name, t, X, Y, U, work, final[:nx],
                     list(pl.state_names), list(pl.output_names), list(pl.input_names),
                     self.options.dt, {"path": path, "sample_time": self.options.Ts,
                                       "delay": self.options.delay, "electrical": "averaged"})
        _check_divergence(res)
        hist = {}
        for d, (name, model) in enumerate(self.models.items()):
            states = np.vstack([XE[:, d * _NE:(d + 1) * _NE],
                                xe_final[None, d * _NE:(d + 1) * _NE]])
            ys = YE[:, d * _NYE:(d + 1) * _NYE]
            if not np.all(np.isfinite(states)):
                raise ComputationError(f"the electrical model of damper {name!r} diverged "
                                       f"with controller {self.controller.name!r}")
            outputs = {k: ys[:, j] for j, k in enumerate(OUTPUT_NAMES)}
            hist[name] = ElectricalHistory(
                damper=name, t=t, states=states, outputs=outputs,
                torque_command=C[:, self.k_in[d]], torque_applied=U[:, self.k_in[d]],
                model=model, energy=_account(model, states))
        return ElectricalRun(res, hist)


def _account(model: AveragedModel, states: np.ndarray) -> EnergyAccount:
    w = states[-1] - states[0]
    kt = float(model.drive.machine.torque_constant)
    w_mag = float(model.drive.machine.Ls) * (states[-1, 0] ** 2 - states[0, 0] ** 2) / kt ** 2
    return EnergyAccount(dc=float(w[2]), copper=float(w[4]), converter=float(w[5]),
                         mechanical=float(w[6]), magnetic_change=float(w_mag),
                         store_change=-float(w[3]), store_loss=float(w[7]))


def simulate_electrical(plant, controller: Controller, excitations: Sequence,
                        options: RunOptions, electrical: Mapping[str, AveragedModel], *,
                        nonlinear: bool = True, path: str = "auto", compile: bool = False,
                        p=None, x0=None) -> ElectricalRun:
    """Run one closed loop with averaged electrical actuators (see :class:`ElectricalLoop`).

    Parameters
    ----------
    plant, controller, excitations, options, nonlinear, path, compile, p, x0
        As :func:`reatool.simulate.closed_loop.simulate`.
    electrical : mapping
        ``{damper name: AveragedModel}``.

    Returns
    -------
    ElectricalRun
    """
    loop = ElectricalLoop(plant, controller, excitations, options, electrical,
                          nonlinear=nonlinear, p=p, x0=x0)
    return loop.run(excitations, path=path, compile=compile)
