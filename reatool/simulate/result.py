"""Time histories of a closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Result", "FLOW_NAMES"]

FLOW_NAMES = ("wind", "ground", "actuator", "viscous", "hysteretic")


@dataclass
class Result:
    """One run: time histories (SI) at the integration steps ``t_i = i·dt``.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
    x : numpy.ndarray, shape (N, n_x)
        States at the start of each step.
    y : numpy.ndarray, shape (N, n_y)
        Named outputs with the input applied during the step.
    u : numpy.ndarray, shape (N, n_u)
        Input applied during each step (after delay and limits).
    work : numpy.ndarray, shape (N + 1, 5)
        Cumulative energy flows [J] at ``t_0 … t_N`` (wind, ground, actuator, viscous,
        hysteretic), integrated with the states.
    x_final : numpy.ndarray
        The state at ``t_N`` = duration.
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

    def output(self, name: str) -> np.ndarray:
        """The time history of a named output."""
        return self.y[:, self.output_names.index(name)]

    def state(self, name: str) -> np.ndarray:
        """The time history of a named state."""
        return self.x[:, self.state_names.index(name)]
