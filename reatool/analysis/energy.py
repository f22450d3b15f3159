r"""Actuator energy with and without regeneration, and the energy balance of a run.

Actuator power ``p_d`` (the output ``<damper>.power``: force × stroke velocity of a
force input, the machine's :math:`T_e \dot\theta` of an actuator — what the source supplies, before
electrical losses and including the ball screw's) is positive while the actuator motors
and negative while it generates.  From it (dissertation chapters 4 and 10):

- energy drawn **with regeneration** :math:`E(t) = \sum_d \int_0^t p_d\,\mathrm{d}t` (the recovered
  energy is stored and used again; one source feeds all dampers), its running maximum over the
  run ``net_peak`` (the dissertation's "max. energy with regeneration": the capacity the source
  must supply) and its final value ``drawn`` :math:`= E(T)`;
- energy drawn **without regeneration** :math:`\sum_d \int \max(p_d, 0)\,\mathrm{d}t` (negative
  power is dissipated as heat; each actuator separately), which never decreases, so its peak is
  its final value ``without_regen_peak``;
- :math:`\mathrm{recovered} = \sum_d \int \max(-p_d, 0)\,\mathrm{d}t` (so
  :math:`E(T) = \mathrm{without} - \mathrm{recovered}`);
- :math:`\mathrm{reduction} = 100 \cdot (\mathrm{without\_regen\_peak} - \mathrm{net\_peak}) /
  \mathrm{without\_regen\_peak}` [%].

Integrals are trapezoidal on the samples given.  For a :class:`~reatool.simulation.Result`
:func:`power_samples` supplies both one-sided limits at every step boundary (the input
is held within a step and jumps at its end), so that the trapezoid of each step uses the
input of that step only.

The energy balance (all in J, at the end of the run) is
:math:`W_\mathrm{wind} + W_\mathrm{ground} + W_\mathrm{actuator} = E_\mathrm{kin} +
E_\mathrm{pot} + W_\mathrm{viscous} + W_\mathrm{hysteretic} + W_\mathrm{screw}`
with the cumulative flows integrated by the engine (``Result.work``) and the stored
energies of the final state (``plant.energy``).  ``W_actuator`` is the drives' work (the
machines' :math:`\int T_e \dot\theta\,\mathrm{d}t`), ``W_screw`` what the ball screws lose of it.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass
from typing import Any, cast

import casadi as ca
import numpy as np

from reatool.errors import InputError

__all__ = ["cumulative_trapezoid", "running_max", "ActuatorEnergy", "actuator_energy",
           "power_samples", "result_energy", "EnergyTotals", "result_energy_totals",
           "EnergyBalance", "energy_balance"]


def cumulative_trapezoid(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Cumulative trapezoidal integral of ``f(t)`` along axis 0, starting at 0.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Non-decreasing times (repeated times, zero-length intervals, are allowed).
    f : numpy.ndarray, shape (N,) or (N, m)

    Returns
    -------
    numpy.ndarray
        Same shape as ``f``; entry ``i`` is the integral from ``t[0]`` to ``t[i]``.
    """
    t = np.asarray(t, float)
    f = np.asarray(f, float)
    if f.shape[0] != t.size:
        raise ValueError(f"t has {t.size} samples, f has {f.shape[0]}")
    dt = np.diff(t).reshape((-1,) + (1,) * (f.ndim - 1))
    inc = 0.5 * dt * (f[1:] + f[:-1])
    out = np.zeros_like(f)
    out[1:] = np.cumsum(inc, axis=0)
    return out


def running_max(a: np.ndarray) -> np.ndarray:
    """Running maximum along axis 0 (``numpy.maximum.accumulate``).

    Parameters
    ----------
    a : array-like
        Samples along axis 0.

    Returns
    -------
    ndarray
        The same shape: entry ``k`` the largest of ``a[:k+1]``.
    """
    return np.maximum.accumulate(np.asarray(a, float), axis=0)


@dataclass(frozen=True)
class ActuatorEnergy:
    r"""Energy drawn by the actuators of a run (SI: J, s).

    Attributes
    ----------
    t : numpy.ndarray
        Times of the cumulative curves.
    net : numpy.ndarray
        :math:`E(t) = \sum_d \int p_d\,\mathrm{d}t`, with regeneration.
    without_regen : numpy.ndarray
        :math:`\sum_d \int \max(p_d, 0)\,\mathrm{d}t`.
    recovered_curve : numpy.ndarray
        :math:`\sum_d \int \max(-p_d, 0)\,\mathrm{d}t`.
    net_peak : float
        ``max_t E(t)`` (0 at least: :math:`E(0) = 0`).
    without_regen_peak : float
        Final (= largest) value of ``without_regen``.
    recovered : float
        Final value of ``recovered_curve``.
    drawn : float
        ``E(T)``, the net energy drawn over the run.
    reduction : float or None
        :math:`100\,(\mathrm{without\_regen\_peak} - \mathrm{net\_peak}) /
        \mathrm{without\_regen\_peak}` [%]; None when no energy is drawn at all (passive runs).
    """

    t: np.ndarray
    net: np.ndarray
    without_regen: np.ndarray
    recovered_curve: np.ndarray
    net_peak: float
    without_regen_peak: float
    recovered: float
    drawn: float
    reduction: float | None

    def as_dict(self) -> dict[str, float | None]:
        """``{"net_peak", "without_regen_peak", "recovered", "reduction"}`` (J, %).

        Returns
        -------
        dict of str to float or None
            The four fields (energies [J], the reduction [%]).
        """
        return {"net_peak": self.net_peak, "without_regen_peak": self.without_regen_peak,
                "recovered": self.recovered, "reduction": self.reduction}


def actuator_energy(t: np.ndarray, power: np.ndarray) -> ActuatorEnergy:
    """Energy with and without regeneration from sampled actuator power.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times [s], non-decreasing.
    power : numpy.ndarray, shape (N,) or (N, n_dampers)
        Power of each actuator [W] (force × stroke velocity).

    Returns
    -------
    ActuatorEnergy
    """
    t = np.asarray(t, float)
    p = np.asarray(power, float)
    if p.ndim == 1:
        p = p[:, None]
    if t.size == 0:
        raise ValueError("no samples")
    net = cumulative_trapezoid(t, p).sum(axis=1)
    pos = cumulative_trapezoid(t, np.maximum(p, 0.0)).sum(axis=1)
    neg = cumulative_trapezoid(t, np.maximum(-p, 0.0)).sum(axis=1)
    net_peak = float(running_max(net)[-1])
    without = float(pos[-1])
    reduction = 100.0 * (without - net_peak) / without if without > 0 else None
    return ActuatorEnergy(t=t, net=net, without_regen=pos, recovered_curve=neg,
                          net_peak=net_peak, without_regen_peak=without,
                          recovered=float(neg[-1]), drawn=float(net[-1]), reduction=reduction)


def _damper_names(plant) -> list[str]:
    return [d.name for d in plant.model.dampers]


def power_samples(result, plant, p=None, *, start_power: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    r"""Actuator power of a run with both one-sided limits at each step boundary.

    Within step ``i`` (:math:`t_i \le t < t_{i+1}`) the input ``u_i`` is held; the power runs
    from ``p(x_i, u_i)`` to :math:`p(x_{i+1}, u_i)` (the output ``<damper>.power``: force ×
    stroke velocity of a force input, :math:`T_e \dot\theta` of a machine).  The samples returned
    are :math:`t = [t_0, t_1, t_1, t_2, t_2, \ldots, t_N]` with those two values per step, so that a
    trapezoid over them integrates each step with its own input.

    Parameters
    ----------
    result : Result
    plant : Plant
    p : array-like, optional
        Parameter values of the run (default ``plant.p0``); used for the power at the
        end of each step.
    start_power : numpy.ndarray, shape (N, n_dampers), optional
        The outputs ``<damper>.power`` of the run (the power at the start of each step),
        where the caller has read them already; read from ``result`` when None.

    Returns
    -------
    t : numpy.ndarray, shape (2N,)
    power : numpy.ndarray, shape (2N, n_dampers)
    """
    names = _damper_names(plant)
    N = result.t.size
    t2 = np.column_stack([result.t, result.t + result.dt]).ravel()
    if not names:
        return t2, np.zeros((2 * N, 0))
    power = [f"{d}.power" for d in names]
    P0 = (np.column_stack([result.output(n) for n in power]) if start_power is None
          else np.asarray(start_power, float)).reshape(N, len(power))
    pv = plant.p0 if p is None else np.asarray(p, float)
    f = _outputs_at(plant, tuple(power))
    # the end of step i is the start of step i + 1 (the last: the final state); only the
    # entries the power reads are copied
    x_next = np.vstack([result.x[1:, f.ix], result.x_final[None, f.ix]])
    P1 = f.selected(x_next, result.u[:, f.iu], pv)
    p2 = np.stack([P0, P1], axis=1).reshape(2 * N, len(names))
    return t2, p2


_CHUNK = 2048
"""Steps per call of the mapped output Function (the last call padded)."""


class _OutputsAt:
    """Named outputs of a plant at many steps, ``w = 0``: the plant's own expressions
    (:meth:`Plant.output_function`) reduced to the entries of ``x`` and ``u`` they read,
    mapped over a fixed number of steps and expanded, called through a
    :meth:`casadi.Function.buffer` on preallocated arrays — built once per plant and
    names (a map per run length cost as long as a run, converting the arguments to
    CasADi's matrices as long again)."""

    def __init__(self, plant, names: tuple[str, ...]):
        f = plant.output_function(list(names))
        x, u, w = (ca.SX.sym(k, n) for k, n in (("x", plant.n_x), ("u", plant.n_u),
                                                  ("w", plant.n_w)))
        y = f(x, u, w, plant.p)
        self.ix, self.iu, iw = (np.unique(np.array(ca.jacobian_sparsity(y, v).get_col(),
                                                   dtype=int)) for v in (x, u, w))
        fun = ca.Function("outputs_at", [x[self.ix.tolist()], u[self.iu.tolist()],
                                         w[iw.tolist()], plant.p], [y])
        F = fun.map("outputs_at_map", "serial", _CHUNK, [2, 3], []).expand()
        self.buf, self.ev = F.buffer()
        self.X = np.zeros((_CHUNK, len(self.ix)))
        self.U = np.zeros((_CHUNK, len(self.iu)))
        self.w = np.zeros(len(iw))
        self.p = np.zeros(fun.nnz_in(3))
        self.Y = np.zeros((_CHUNK, len(names)))
        buf: Any = self.buf  # the stubs want a size; the arrays' own is used
        for i, v in enumerate((self.X, self.U, self.w, self.p)):
            buf.set_arg(i, memoryview(cast(Any, v)))
        buf.set_res(0, memoryview(cast(Any, self.Y)))
        self.lock = threading.Lock()  # one buffer: one call at a time (Dask's threads)

    def __call__(self, X: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Rows of states ``X`` and inputs ``U`` (one per step) → rows of outputs."""
        return self.selected(X[:, self.ix], U[:, self.iu], p)

    def selected(self, X: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """As :meth:`__call__` with only the entries ``ix`` of the states and ``iu`` of
        the inputs given (the columns of ``X`` and ``U``)."""
        N = X.shape[0]
        out = np.empty((N, self.Y.shape[1]))
        with self.lock:
            self._fill(X, U, p, out)
        return out

    def _fill(self, X: np.ndarray, U: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
        N = X.shape[0]
        self.p[:] = np.asarray(p, float).ravel()
        for s in range(0, N, _CHUNK):
            e = min(N, s + _CHUNK)
            self.X[:e - s] = X[s:e]
            self.U[:e - s] = U[s:e]
            self.X[e - s:] = 0.0
            self.U[e - s:] = 0.0
            self.ev()
            out[s:e] = self.Y[:e - s]


_OUTPUTS_AT: dict[int, dict] = {}


def _outputs_at(plant, names: tuple[str, ...]) -> _OutputsAt:
    """The plant's :class:`_OutputsAt` of ``names`` (cached while the plant lives)."""
    cache = _OUTPUTS_AT.get(id(plant))
    if cache is None:
        cache = _OUTPUTS_AT[id(plant)] = {}
        weakref.finalize(plant, _OUTPUTS_AT.pop, id(plant), None)
    if names not in cache:
        cache[names] = _OutputsAt(plant, names)
    return cache[names]


def result_energy(result, plant, p=None, *, start_power: np.ndarray | None = None
                  ) -> ActuatorEnergy:
    """:func:`actuator_energy` of a run (see :func:`power_samples`).

    Parameters
    ----------
    result : Result
        A run.
    plant : Plant
        Its plant.
    p : array-like, optional
        Parameter values of the run (default ``plant.p0``).
    start_power : numpy.ndarray, shape (N, n_dampers), optional
        The run's outputs ``<damper>.power`` where the caller has them
        (:func:`power_samples`).

    Returns
    -------
    ActuatorEnergy
    """
    return actuator_energy(*power_samples(result, plant, p, start_power=start_power))


@dataclass(frozen=True)
class EnergyTotals:
    r"""The numbers of a run's :class:`ActuatorEnergy` without its curves (SI: J, W).

    Attributes
    ----------
    net_peak, net_min : float
        The largest and smallest energy drawn with regeneration over the run (0 at the
        start counted).
    without_regen_peak, recovered, drawn : float
        As :class:`ActuatorEnergy`.
    power_peak : float
        The largest over the steps' starts of :math:`\sum_d \max(p_d, 0)`.
    """

    net_peak: float
    net_min: float
    without_regen_peak: float
    recovered: float
    drawn: float
    power_peak: float


def result_energy_totals(result, plant, p=None) -> EnergyTotals:
    """The totals of :func:`result_energy` and the peak actuator power of a run.

    Computed in one pass over the engine's records where it kept them
    (:meth:`Result.step_integrals <reatool.simulation.Result.step_integrals>`), else
    from :func:`result_energy`'s curves: the same numbers to round-off.

    Parameters
    ----------
    result : Result
        A run.
    plant : Plant
        Its plant.
    p : array-like, optional
        Parameter values of the run (default ``plant.p0``).

    Returns
    -------
    EnergyTotals
    """
    names = [f"{d}.power" for d in _damper_names(plant)]
    if not names:
        return EnergyTotals(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    pv = plant.p0 if p is None else np.asarray(p, float)
    got = result.step_integrals(names, pv) if result.t.size else None
    if got is not None:
        return EnergyTotals(net_peak=got.sum_max, net_min=got.sum_min,
                            without_regen_peak=float(np.sum(got.positive)),
                            recovered=float(np.sum(got.negative)),
                            drawn=float(np.sum(got.total)),
                            power_peak=got.start_positive_peak)
    pw = np.column_stack([result.output(n) for n in names])
    e = result_energy(result, plant, p, start_power=pw)
    return EnergyTotals(net_peak=e.net_peak, net_min=float(e.net.min()),
                        without_regen_peak=e.without_regen_peak, recovered=e.recovered,
                        drawn=e.drawn, power_peak=float(np.maximum(pw, 0.0).sum(axis=1).max()))


@dataclass(frozen=True)
class EnergyBalance:
    r"""The energy balance at the end of a run [J].

    :math:`\mathrm{residual} = (\mathrm{wind} + \mathrm{ground} + \mathrm{actuator} +
    \mathrm{event} - \mathrm{kinetic} - \mathrm{potential} - \mathrm{viscous} -
    \mathrm{hysteretic} - \mathrm{screw}) / S`, :math:`S` the sum of the absolute values of
    those terms; 0 when all vanish.
    ``event`` is the stored energy that model-parameter events added (0 without).
    """

    wind: float
    ground: float
    actuator: float
    viscous: float
    hysteretic: float
    kinetic: float
    potential: float
    residual: float
    event: float = 0.0
    """Stored energy added by model-parameter events during the run."""
    screw: float = 0.0
    """Energy lost in the actuators' ball screws (efficiency below 1)."""


def energy_balance(result, plant, p=None) -> EnergyBalance:
    """Energy balance of a run from its integrated flows and its final state.

    Parameters
    ----------
    result : Result
        With ``work`` (run with ``RunOptions(energy=True)``, the default).
    plant : Plant
    p : array-like, optional
        Parameter values of the run at its end (default: after the run's events, see
        :func:`reatool.simulation.run_with_events`, else ``plant.p0``).

    Returns
    -------
    EnergyBalance
        The stored energies come from ``plant.energy(x_final, u_last, 0, p)`` (kinetic
        and potential energy depend on the state only).

    Raises
    ------
    InputError
        ``result`` is not a run of ``plant`` (other states), or has no energy flows.

    Examples
    --------
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> res = rt.simulate(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1),
    ...                   rt.Wind("9.75 kip", "1 rad/s"), duration="10 s", dt="0.01 s",
    ...                   sample_time="0.1 s")
    >>> b = rt.energy_balance(res, plant)
    >>> abs(b.residual) < 1e-9           # the terms close (relative to their sum)
    True
    """
    if not hasattr(result, "work") or not hasattr(plant, "state_names"):
        raise InputError(f"energy_balance: expected a run's Result and its Plant, got "
                         f"{type(result).__name__} and {type(plant).__name__}")
    if list(result.state_names) != list(plant.state_names):
        raise InputError("energy_balance: the result is not a run of this plant (its states "
                         f"are {len(result.state_names)}, the plant's "
                         f"{len(plant.state_names)}, or named otherwise)", key="plant")
    if result.work.shape[1] < 5:
        raise InputError("the run has no energy flows (RunOptions(energy=False))")
    wind, ground, act, visc, hyst = (float(v) for v in result.work[-1, :5])
    screw = float(result.work[-1, 5]) if result.work.shape[1] > 5 else 0.0
    if p is None:
        p = result.info.get("final_parameters", plant.p0)
    pv = np.asarray(p, float)
    event = float(result.info.get("event_work", 0.0))
    u_last = result.u[-1] if result.u.shape[0] else np.zeros(plant.n_u)
    e = plant.energy(result.x_final, u_last, np.zeros(plant.n_w), pv)
    kin, pot = float(e[0]), float(e[1])
    terms = np.array([wind, ground, act, -kin, -pot, -visc, -hyst] + ([event] if event else [])
                     + ([-screw] if screw else []))
    scale = float(np.abs(terms).sum())
    residual = float(terms.sum() / scale) if scale > 0 else 0.0
    return EnergyBalance(wind=wind, ground=ground, actuator=act, viscous=visc, hysteretic=hyst,
                         kinetic=kin, potential=pot, residual=residual, event=event,
                         screw=screw)
