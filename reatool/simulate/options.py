"""Options of a closed-loop run: duration, steps, sampling, delay, limits."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reatool.errors import InputError

__all__ = ["RunOptions"]


@dataclass(frozen=True)
class RunOptions:
    """How a run is integrated and sampled (all SI).

    Parameters
    ----------
    duration : float
        Simulated time [s].
    dt : float
        Integration step [s].
    sample_time : float, optional
        Controller sample time (zero-order hold; the dissertation's measurement time Tm);
        a whole multiple of ``dt``. Default ``dt``.
    delay : float
        Actuator delay Td [s], a whole multiple of ``dt``.
    force_limit : float, optional
        Saturation of every input (force, or torque with an actuator).
    power_limit : float, optional
        Limit on |force × stroke velocity| of every damper [W].
    method : str
        ``"auto"`` (exact discretisation where the plant is linear, RK4 otherwise),
        ``"exact"`` or ``"rk4"``.
    substeps : int
        RK4 sub-steps per ``dt`` (for stiff hysteresis); only for runs integrated by
        RK4 (``method = "exact"`` with ``substeps > 1`` is refused; a run that
        ``"auto"`` steps exactly does not read it).
    energy : bool
        Integrate the energy flows (for the energy balance).

    Raises
    ------
    InputError
        A step, duration or sample time that is not positive, a sample time or delay that
        is not a whole multiple of ``dt``, a duration that is not a whole number of
        samples, a delay at least as long as the run (no controller would ever act),
        an unknown method, ``substeps`` that is not a positive whole number or is given
        with ``method = "exact"``.  :meth:`check_plant` refuses ``method = "exact"`` for
        a run that integrates hysteresis.

    Examples
    --------
    >>> from reatool.simulate import RunOptions
    >>> opts = RunOptions(duration=10.0, dt=0.01, sample_time=0.1)
    >>> opts.n_sub, opts.n_samples
    (10, 100)
    """

    duration: float
    dt: float
    sample_time: float | None = None
    delay: float = 0.0
    force_limit: float | None = None
    power_limit: float | None = None
    method: str = "auto"
    substeps: int = 1
    energy: bool = True

    def __post_init__(self) -> None:
        if not self.dt > 0:
            raise InputError(f"must be positive, got {self.dt}", key="dt")
        if not self.duration > 0:
            raise InputError(f"must be positive, got {self.duration}", key="duration")
        if self.sample_time is not None and not self.sample_time > 0:
            raise InputError(f"must be positive, got {self.sample_time}", key="sample_time")
        if self.delay < 0:
            raise InputError(f"must not be negative, got {self.delay}", key="delay")
        if self.method not in ("auto", "exact", "rk4"):
            raise InputError(f"must be auto, exact or rk4, got {self.method!r}", key="method")
        if (isinstance(self.substeps, bool) or not isinstance(self.substeps, int | np.integer)
                or self.substeps < 1):
            raise InputError(f"expected a positive whole number, got {self.substeps!r}",
                             key="substeps")
        if self.method == "exact" and self.substeps > 1:
            raise InputError(f"{self.substeps} RK4 sub-steps do not apply: method = \"exact\" "
                             "steps each dt exactly (drop substeps, or use method = \"rk4\")",
                             key="substeps")
        for name, value in (("sample_time", self.Ts), ("delay", self.delay)):
            _multiple(name, value, self.dt)
        _multiple("duration", self.duration, self.Ts)
        if self.delay >= self.duration:
            raise InputError(f"the actuator delay ({self.delay:g} s) is not shorter than the "
                             f"run's duration ({self.duration:g} s): no controller would ever "
                             "act (run a passive controller instead)", key="delay")

    def check_plant(self, plant, nonlinear: bool = True) -> None:
        """Refuse options that the plant cannot be run with.

        Parameters
        ----------
        plant : Plant
            The plant run (its ``hysteretic`` flag).
        nonlinear : bool
            Whether the run integrates the plant's own equations (False: its
            linearisation).

        Raises
        ------
        InputError
            ``method = "exact"`` for a run that integrates Bouc–Wen hysteresis (the exact
            step needs a linear plant).
        """
        if self.method == "exact" and nonlinear and getattr(plant, "hysteretic", False):
            raise InputError("\"exact\" needs a linear plant, and this run "
                             "integrates Bouc-Wen hysteresis (use method = \"auto\" or "
                             "\"rk4\", or nonlinear = false for its linearisation)",
                             key="method")

    @property
    def Ts(self) -> float:
        """The controller sample time [s]."""
        return self.dt if self.sample_time is None else self.sample_time

    @property
    def n_sub(self) -> int:
        """Integration steps per sample."""
        return round(self.Ts / self.dt)

    @property
    def n_samples(self) -> int:
        """Number of controller samples in the run."""
        return round(self.duration / self.Ts)

    @property
    def delay_steps(self) -> int:
        """The actuator delay in integration steps."""
        return round(self.delay / self.dt)


def _multiple(name: str, value: float, dt: float) -> None:
    ratio = value / dt
    if not math.isfinite(ratio):
        raise InputError(f"{value} s is too many steps of {dt} s for a number", key=name)
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        raise InputError(f"{value} s is not a whole multiple of {dt} s", key=name)
