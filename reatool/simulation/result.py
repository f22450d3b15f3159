"""Time histories of a closed-loop run."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from html import escape
from typing import Any

import numpy as np

from reatool.dynamics.plant import state_kind
from reatool.errors import unknown_name
from reatool.units import UnitSystem

__all__ = ["Result", "DeferredOutputs", "FLOW_NAMES", "StepIntegrals"]

HTML_ROWS = 40
"""Rows of the notebook summaries (``_repr_html_``) before the rest is counted, not shown."""

FLOW_NAMES = ("wind", "ground", "actuator", "viscous", "hysteretic", "screw")


@dataclass(frozen=True)
class StepIntegrals:
    r"""Trapezoidal integrals of outputs over a run (:meth:`Result.step_integrals`), from
    their values at each step's start, :math:`y(x_i, u_i, w_i)`, and end with the
    step's input held, :math:`y(x_{i+1}, u_i, 0)`, at the samples
    :math:`t_0, t_0 + \mathrm{d}t, t_1, t_1 + \mathrm{d}t, \ldots`

    Attributes
    ----------
    total, positive, negative : numpy.ndarray
        Per output the integrals of :math:`y`, :math:`\max(y, 0)` and :math:`\max(-y, 0)`
        over the run.
    sum_max, sum_min : float
        Over the samples, the largest and smallest sum over the outputs of their running
        integrals of :math:`y` (0 at the start counted).
    start_positive_peak : float
        The largest over the steps' starts of :math:`\sum \max(y, 0)` over the outputs.
    """

    total: np.ndarray
    positive: np.ndarray
    negative: np.ndarray
    sum_max: float
    sum_min: float
    start_positive_peak: float


class DeferredOutputs:
    """A run's outputs (or states) computed when first read (the matrix-form engines
    record states and inputs, the modal engine modal coordinates; the outputs are products
    of those, and a run often reads few of them).

    Parameters
    ----------
    every : callable
        ``every() -> numpy.ndarray`` (n_steps × n): every output (state).
    row : callable
        ``row(i) -> numpy.ndarray`` (n_steps,): output (state) ``i`` alone.
    bound : float, optional
        An upper bound on every value's magnitude, known without computing them
        (``inf``: none known); a non-finite value makes it ``nan``.
    stats : callable, optional
        ``stats(rows) -> (peak, rms)`` or None: the largest magnitude and the RMS over the steps
        of outputs ``rows`` without forming their histories (None where it does not
        apply; :meth:`Result.output_stats` then reads the histories).
    integrals : callable, optional
        ``integrals(rows, t, dt, x_final, p) -> StepIntegrals`` or None:
        :meth:`Result.step_integrals` of outputs ``rows`` over the steps starting at ``t``
        (the last one ending in ``x_final``), their ends at parameters ``p`` (None where
        it does not apply, e.g. ``p`` is not the run's).
    """

    def __init__(self, every: Callable[[], np.ndarray], row: Callable[[int], np.ndarray],
                 bound: float = np.inf,
                 stats: Callable[[list[int]], tuple[np.ndarray, np.ndarray] | None]
                 | None = None,
                 integrals: Callable[..., StepIntegrals | None] | None = None):
        self.every, self.row, self.bound = every, row, float(bound)
        self.stats = stats
        self.integrals = integrals


@dataclass
class Result:
    r"""One run: time histories (SI) at the integration steps :math:`t_i = i\,\mathrm{d}t`.

    Attributes
    ----------
    controller : str
        The controller's name.
    t : numpy.ndarray, shape (N,)
    x : numpy.ndarray, shape (N, n_x)
        States at the start of each step (computed when first read where the engine gave
        them as :class:`DeferredOutputs`: the modal engine; :meth:`state` then computes
        only the one asked for).
    y : numpy.ndarray, shape (N, n_y)
        Named outputs with the input applied during the step (computed when first read
        where the engine gave them as :class:`DeferredOutputs`; :meth:`output` then
        computes only the one asked for).
    u : numpy.ndarray, shape (N, n_u)
        Input applied during each step (after delay, limits and the actuator model).
    work : numpy.ndarray, shape (N + 1, 6)
        Cumulative energy flows [J] at ``t_0 … t_N`` (:data:`FLOW_NAMES`), integrated
        with the states.
    x_final : numpy.ndarray
        The state at ``t_N`` = duration.
    state_names, output_names, input_names : list of str
    dt : float
        Integration step [s].
    info : dict
        How the run was made (``engine``, sample time, delay, …).
    final : RunState or None
        The run state at the end (plant, controller, delay line, energies, actuator
        models): a run started from it continues this one.
    electrical : dict
        ``{damper: ElectricalHistory}`` of the actuators with an electrical model in the
        loop (:mod:`reatool.simulation.electrical`); empty otherwise.
    signals : dict
        ``{name: Signal}`` of every output and input (the plant's descriptors: element,
        quantity, kind and unit).

    Examples
    --------
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> res = rt.simulate(plant, rt.passive(plant), rt.Wind("9.75 kip", "1 rad/s"),
    ...                   duration="2 s", dt="0.01 s")
    >>> float(res.t[-1]), res.output("floor1.disp").shape
    (1.99, (200,))
    >>> list(res.to_pandas().columns[:3])
    ['floor1.drift', 'floor1.disp', 'floor1.vel']
    """

    controller: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    work: np.ndarray
    x_final: np.ndarray
    state_names: list[str]
    output_names: list[str]
    input_names: list[str]
    dt: float
    info: dict = field(default_factory=dict)
    final: Any = None
    electrical: dict = field(default_factory=dict)
    signals: dict = field(default_factory=dict)

    def rows(self, start: int, stop: int) -> Result:
        """The part of the run from step ``start`` to step ``stop`` (exclusive).

        Parameters
        ----------
        start : int
            First step (a row of :attr:`t`).
        stop : int
            The step after the last.

        Returns
        -------
        Result
            Its work rows ``start`` to ``stop`` inclusive (the flows at the part's end); its
            final state the state at step ``stop`` (the run's own at the end); ``info`` copied,
            no ``final`` run state and no electrical histories.
        """
        final = self.x_final if stop >= len(self.t) else self.x[stop]
        return Result(self.controller, self.t[start:stop], self.x[start:stop],
                      self.y[start:stop], self.u[start:stop], self.work[start:stop + 1],
                      final, self.state_names, self.output_names, self.input_names, self.dt,
                      dict(self.info), signals=self.signals)

    def output(self, name: str) -> np.ndarray:
        """The time history of a named output.

        Parameters
        ----------
        name : str
            One of :attr:`output_names` (``"floor1.disp"``).

        Returns
        -------
        numpy.ndarray
            Its value at every step (SI).

        Raises
        ------
        InputError
            An unknown name (the message lists the nearest valid ones).
        """
        return self._column("_y", self.output_names, name, "output")

    def output_stats(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """The peak magnitude and the RMS over the run's steps of named outputs.

        Where the engine deferred the outputs, computed from its records in one pass
        without forming the histories; else from :meth:`output`.

        Parameters
        ----------
        names : sequence of str
            Outputs of :attr:`output_names`.

        Returns
        -------
        peak, rms : numpy.ndarray, shape (len(names),)
            The largest magnitude (0 without steps) and the root mean square of each (SI).

        Raises
        ------
        InputError
            An unknown name (the message lists the nearest valid ones).
        """
        names, rows = self._output_rows(names)
        data = self.__dict__["_y"]
        if isinstance(data, DeferredOutputs) and data.stats is not None and names:
            got = data.stats(rows)
            if got is not None:
                return got
        peak, rms = np.zeros(len(names)), np.zeros(len(names))
        for k, name in enumerate(names):
            y = self.output(name)
            peak[k] = np.max(np.abs(y)) if y.size else 0.0
            rms[k] = np.sqrt(np.mean(np.square(y))) if y.size else np.nan
        return peak, rms

    def step_integrals(self, names: Sequence[str], p: np.ndarray) -> StepIntegrals | None:
        """Trapezoidal integrals of named outputs over the run from their values at each
        step's start and at its end with the step's input held and no disturbance (as
        the actuator energy integrates the power), computed from the engine's records in
        one pass without forming the histories.

        Parameters
        ----------
        names : sequence of str
            Outputs of :attr:`output_names`.
        p : numpy.ndarray
            The parameters of the outputs at the steps' ends.

        Returns
        -------
        StepIntegrals or None
            None where the engine kept no such records (the caller then integrates the
            histories), or ``p`` is not the run's own.

        Raises
        ------
        InputError
            An unknown name (the message lists the nearest valid ones).
        """
        _, rows = self._output_rows(names)
        data = self.__dict__["_y"]
        if not isinstance(data, DeferredOutputs) or data.integrals is None:
            return None
        return data.integrals(rows, self.t, float(self.dt), self.x_final,
                              np.asarray(p, float))

    def _output_rows(self, names: Sequence[str]) -> tuple[list[str], list[int]]:
        """The names as a list and their rows in :attr:`output_names` (an unknown name
        raises, with the nearest valid ones)."""
        names = list(names)
        for name in names:
            if name not in self.output_names:
                raise unknown_name(name, self.output_names, "output",
                                   where="Result.output_names")
        return names, [self.output_names.index(n) for n in names]

    def _column(self, attr: str, names: list[str], name: str, what: str) -> np.ndarray:
        """One named column of the outputs (``_y``) or states (``_x``), deferred or not."""
        if name not in names:
            raise unknown_name(name, names, what, where=f"Result.{what}_names")
        i = names.index(name)
        data = self.__dict__[attr]
        return data.row(i) if isinstance(data, DeferredOutputs) else data[:, i]

    @property
    def outputs_computed(self) -> bool:
        """Whether :attr:`y` holds numbers already (not :class:`DeferredOutputs`)."""
        return not isinstance(self.__dict__["_y"], DeferredOutputs)

    @property
    def states_computed(self) -> bool:
        """Whether :attr:`x` holds numbers already (not :class:`DeferredOutputs`)."""
        return not isinstance(self.__dict__["_x"], DeferredOutputs)

    def state_bound(self) -> float:
        """An upper bound on the magnitude of every state of the run (the largest one
        where :attr:`x` is computed; else the deferred states' bound, ``inf`` when none
        is known, ``nan`` when a value is not finite).

        Returns
        -------
        float
            [m, m/s and the other states' SI units].
        """
        x = self.__dict__["_x"]
        if isinstance(x, DeferredOutputs):
            return x.bound
        if x.size == 0:
            return 0.0
        m = float(np.abs(x).max())
        return m if np.all(np.isfinite(x)) else float("nan")

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_y"] = self.y  # the numbers travel, not the functions that make them
        state["_x"] = self.x
        return state

    def state(self, name: str) -> np.ndarray:
        """The time history of a named state.

        Parameters
        ----------
        name : str
            One of :attr:`state_names` (``"tmd.z"``).

        Returns
        -------
        numpy.ndarray
            Its value at every step (SI).

        Raises
        ------
        InputError
            An unknown name (the message lists the nearest valid ones).
        """
        return self._column("_x", self.state_names, name, "state")

    def signal_names(self) -> list[str]:
        """The labelled signals of :meth:`to_pandas` and :meth:`to_xarray`, in order.

        Every output by name (``tmd.force``: the force the actuator applies), then every
        applied input as ``<input>.applied`` (``tmd.force.applied``: the input after the
        delay, the limits and the actuator model — never the same name as the output),
        then every state as ``state:<name>`` (``state:floor1.z``), then the cumulative
        energy flows at the start of each step as ``work.<flow>`` [J].

        Returns
        -------
        list of str
        """
        return ([*self.output_names] + [f"{n}.applied" for n in self.input_names]
                + [f"state:{n}" for n in self.state_names]
                + [f"work.{n}" for n in FLOW_NAMES[:self.work.shape[1]]])

    def units(self, plant=None) -> dict[str, str]:
        """The SI unit of every signal of :meth:`signal_names` (``"m"``, ``"N*m"``, ``"-"``).

        Parameters
        ----------
        plant : Plant, optional
            The run's plant, whose signal descriptors give the units where the result
            does not carry them (:attr:`signals`); a signal neither knows gets ``""``.

        Returns
        -------
        dict
            ``{signal name: SI unit}``.
        """
        si = UnitSystem(power="W", energy="J")
        signals = dict(self.signals)
        if plant is not None:
            signals.update(plant.signals)
        out: dict[str, str] = {}
        for n in self.output_names:
            out[n] = signals[n].unit if n in signals else ""
        for n in self.input_names:
            out[f"{n}.applied"] = signals[n].unit if n in signals else ""
        for n in self.state_names:
            kind = state_kind(n)
            out[f"state:{n}"] = "-" if kind == "dimensionless" else si.label(kind)
        for n in FLOW_NAMES[:self.work.shape[1]]:
            out[f"work.{n}"] = si.label("energy")
        return out

    def _columns(self) -> np.ndarray:
        return np.column_stack([self.y, self.u, self.x, self.work[:len(self.t)]])

    def to_pandas(self, plant=None):
        """The time histories as a :class:`pandas.DataFrame` indexed by time ``t`` [s].

        Columns: :meth:`signal_names` (outputs by name, inputs as ``<input>.applied``,
        states as ``state:<name>``, energy flows as ``work.<flow>``), all SI; their units
        in ``df.attrs["units"]`` (:meth:`units`).

        Parameters
        ----------
        plant : Plant, optional
            See :meth:`units`.

        Returns
        -------
        pandas.DataFrame

        Examples
        --------
        >>> df = result.to_pandas()          # doctest: +SKIP
        >>> df["floor1.disp"].abs().max()    # doctest: +SKIP
        """
        import pandas as pd

        names = self.signal_names()
        df = pd.DataFrame(self._columns(), columns=names, index=pd.Index(self.t, name="t"))
        df.attrs["units"] = self.units(plant)
        df.attrs["controller"] = self.controller
        return df

    def to_xarray(self, plant=None):
        """The time histories as an :class:`xarray.DataArray` with dims time × signal.

        Coordinates ``time`` [s] and ``signal`` (:meth:`signal_names`), along ``signal``
        also ``unit`` (SI, :meth:`units`) and ``role`` (``output``, ``input``, ``state``,
        ``work``); attributes ``controller``, ``dt`` [s] and ``units`` (one string,
        ``"signal=unit; …"``, for file formats whose attributes are strings).  Needs
        ``xarray`` (an optional dependency: ``pip install xarray``).

        Parameters
        ----------
        plant : Plant, optional
            See :meth:`units`.

        Returns
        -------
        xarray.DataArray
        """
        try:
            import xarray as xr
        except ImportError as exc:  # an optional dependency
            raise ImportError("Result.to_xarray needs xarray (pip install xarray)") from exc
        names = self.signal_names()
        units = self.units(plant)
        roles = (["output"] * len(self.output_names) + ["input"] * len(self.input_names)
                 + ["state"] * len(self.state_names) + ["work"] * self.work.shape[1])
        return xr.DataArray(
            self._columns(), dims=("time", "signal"),
            coords={"time": ("time", self.t, {"units": "s"}), "signal": names,
                    "unit": ("signal", [units[n] for n in names]),
                    "role": ("signal", roles)},
            name="history",
            attrs={"controller": self.controller, "dt": self.dt,
                   "units": "; ".join(f"{n}={units[n]}" for n in names)})

    def plot(self, *names: str, ax=None, scale: float | dict | None = None,
             unit: str | None = None):
        """Plot named outputs (or states) against time and return the Figure.

        Parameters
        ----------
        *names : str
            Output or state names (default: every displacement output).
        ax : matplotlib.axes.Axes, optional
            Draw into this axes (default: a new figure).
        scale : float or dict, optional
            Divide each history by this (one number, or ``{name: number}``), e.g. the SI
            value of a display unit.
        unit : str, optional
            Label of the y axis' unit (default: the SI unit of the histories).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if not names:
            names = tuple(n for n, s in self.signals.items() if s.quantity == "disp")
        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 3.5))
        else:
            fig = ax.figure
        for n in names:
            if n not in self.output_names and n not in self.state_names:
                raise unknown_name(n, [*self.output_names, *self.state_names],
                                   "output or state", where="Result.output_names")
            y = self.output(n) if n in self.output_names else self.state(n)
            s = scale.get(n, 1.0) if isinstance(scale, dict) else (scale or 1.0)
            ax.plot(self.t, y / s, label=n, lw=1.0)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(self._axis_label(names, unit))
        ax.set_title(self.controller)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                  fontsize="small")  # beside the axes, off the data
        fig.tight_layout()
        return fig


    def _repr_html_(self) -> str:
        """A summary for notebooks: the run's settings and, per output, its SI unit, peak
        of the absolute value and RMS (the first :data:`HTML_ROWS` outputs)."""
        n = len(self.t)
        head = (f"<b>Result</b> of <b>{escape(str(self.controller))}</b>: {n} steps of "
                f"dt = {self.dt:g} s ({n * self.dt:g} s)")
        engine = self.info.get("engine")
        if engine:
            head += f", engine {escape(str(engine))}"
        units = self.units()
        rows = []
        shown = self.output_names[:HTML_ROWS]
        for name in shown:
            y = np.asarray(self.output(name), float)
            peak = float(np.max(np.abs(y))) if y.size else float("nan")
            rms = float(np.sqrt(np.mean(y ** 2))) if y.size else float("nan")
            rows.append(f"<tr><td>{escape(name)}</td><td>{escape(units.get(name) or '-')}"
                        f"</td><td>{peak:.4g}</td><td>{rms:.4g}</td></tr>")
        more = len(self.output_names) - len(shown)
        tail = f"<p>… and {more} more outputs (Result.output_names)</p>" if more > 0 else ""
        return (f"<div><p>{head}</p><table><thead><tr><th>output</th><th>unit (SI)</th>"
                f"<th>peak |y|</th><th>RMS</th></tr></thead><tbody>{''.join(rows)}"
                f"</tbody></table>{tail}</div>")

    def _axis_label(self, names: tuple[str, ...], unit: str | None) -> str:
        """The y axis' label: the histories' quantity (when they share one) and unit."""
        kinds, units = set(), set()
        si_units = self.units()
        for n in names:
            sig = self.signals.get(n)
            if sig is not None:
                kinds.add(sig.kind)
            elif n in self.state_names:
                kinds.add(state_kind(n))
            else:
                kinds.add("")
            units.add(si_units.get(n) or si_units.get(f"state:{n}", ""))
        kind = kinds.pop().replace("_", " ") if len(kinds) == 1 else ""
        if not unit:
            unit = units.pop() if len(units) == 1 else ""
        if not unit:
            return kind or "value"
        return f"{kind} [{unit}]" if kind else f"[{unit}]"


def _deferred(key: str, doc: str) -> property:
    """A field of :class:`Result` that may be given as :class:`DeferredOutputs` and is
    computed when first read."""

    def get(self: Result) -> np.ndarray:
        v = self.__dict__[key]
        if isinstance(v, DeferredOutputs):
            v = self.__dict__[key] = v.every()
        return v

    def put(self: Result, value) -> None:
        self.__dict__[key] = value

    return property(get, put, doc=doc)


Result.y = _deferred(  # type: ignore[assignment]
    "_y", "numpy.ndarray, shape (N, n_y): the named outputs (see the class notes).")
Result.x = _deferred(  # type: ignore[assignment]
    "_x", "numpy.ndarray, shape (N, n_x): the states (see the class notes).")
