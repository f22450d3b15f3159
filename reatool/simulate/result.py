"""Time histories of a closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Result", "FLOW_NAMES"]

FLOW_NAMES = ("wind", "ground", "actuator", "viscous", "hysteretic", "screw")


@dataclass
class Result:
    """One run: time histories (SI) at the integration steps ``t_i = i·dt``.

    Attributes
    ----------
    controller : str
        The controller's name.
    t : numpy.ndarray, shape (N,)
    x : numpy.ndarray, shape (N, n_x)
        States at the start of each step.
    y : numpy.ndarray, shape (N, n_y)
        Named outputs with the input applied during the step.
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
        How the run was made (engine path, sample time, delay, …).
    final : RunState or None
        The run state at the end (plant, controller, delay line, energies, actuator
        models): a run started from it continues this one.
    electrical : dict
        ``{damper: ElectricalHistory}`` of the actuators with an electrical model in the
        loop (:mod:`reatool.simulate.electrical`); empty otherwise.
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

    def rows(self, start: int, stop: int) -> Result:
        """The part of the run from step ``start`` to step ``stop`` (exclusive)."""
        final = self.x_final if stop >= len(self.t) else self.x[stop]
        return Result(self.controller, self.t[start:stop], self.x[start:stop],
                      self.y[start:stop], self.u[start:stop], self.work[start:stop + 1],
                      final, self.state_names, self.output_names, self.input_names, self.dt,
                      dict(self.info))

    def output(self, name: str) -> np.ndarray:
        """The time history of a named output."""
        return self.y[:, self.output_names.index(name)]

    def state(self, name: str) -> np.ndarray:
        """The time history of a named state."""
        return self.x[:, self.state_names.index(name)]

    def to_pandas(self):
        """The time histories as a :class:`pandas.DataFrame` indexed by time [s].

        Columns: every output by name, then every applied input as ``<input>.applied``
        (so that ``tmd.force`` the output and the input the actuator applied never share
        a name), then every state as ``state:<name>`` — all SI.

        Examples
        --------
        >>> df = result.to_pandas()          # doctest: +SKIP
        >>> df["floor1.disp"].abs().max()    # doctest: +SKIP
        """
        import pandas as pd

        data = {n: self.y[:, i] for i, n in enumerate(self.output_names)}
        data.update({f"{n}.applied": self.u[:, i] for i, n in enumerate(self.input_names)})
        data.update({f"state:{n}": self.x[:, i] for i, n in enumerate(self.state_names)})
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"))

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
            Label of the y axis' unit (default SI).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if not names:
            names = tuple(n for n in self.output_names if n.endswith(".disp"))
        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 3.5))
        else:
            fig = ax.figure
        for n in names:
            y = self.output(n) if n in self.output_names else self.state(n)
            s = scale.get(n, 1.0) if isinstance(scale, dict) else (scale or 1.0)
            ax.plot(self.t, y / s, label=n, lw=1.0)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"[{unit}]" if unit else "SI")
        ax.set_title(self.controller)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        fig.tight_layout()
        return fig
