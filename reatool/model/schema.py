"""The validated building model: plain dataclasses, all numbers SI."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from reatool.units import UnitSystem

__all__ = ["Hysteresis", "Level", "Actuator", "Damper", "Model", "SCREW_MODELS"]


@dataclass(frozen=True)
class Hysteresis:
    """Bouc–Wen hysteresis of a story (seed eq. 3.11–3.12).

    Restoring force ``F = alpha k z + (1 - alpha) k Dy nu`` with
    ``nu' = (A z' - beta |z'| |nu|^(n-1) nu - gamma z' |nu|^n) / Dy``.

    The loader accepts only the region where ``nu`` stays bounded for every displacement
    history: ``A > 0``, ``beta >= 0``, ``beta + gamma > 0`` (then
    ``|nu| < (A / (beta + gamma))^(1/n)``), ``n >= 1``, ``0 <= alpha <= 1``, ``Dy > 0``.
    """

    alpha: float
    A: float
    beta: float
    gamma: float
    n: float
    yield_displacement: float


@dataclass(frozen=True)
class Level:
    """A mass of the structure linked to the level below: the base or a story.

    ``height`` [m] (stories only, optional): the story's height, for its drift ratio
    ``<floor>.drift_ratio`` = drift / height.
    """

    name: str
    mass: float
    damping: float
    stiffness: float
    hysteresis: Hysteresis | None = None
    is_base: bool = False
    height: float | None = None


SCREW_MODELS = ("loss", "seed-ratio")
"""How a ball screw's efficiency enters (:class:`Actuator`)."""


@dataclass(frozen=True)
class Actuator:
    """Regenerative electric actuator: ball screw + PM brushless DC machine.

    The screw turns a stroke ``s`` into a rotor angle ``theta = ratio * s``.

    ``screw_model = "loss"`` (the default): the kinematics are ``ratio = 2 pi / pitch``
    whatever the efficiency; the efficiency is a loss of the force the screw transmits,
    ``F = eta ratio Te`` while the machine drives the screw (``Te theta' > 0``) and
    ``F = ratio Te / eta_b`` while the screw back-drives the machine, with a smooth
    transition over ``|s'| ≲ loss_smoothing`` (:func:`reatool.dynamics.plant.screw_torque`).
    ``screw_model = "seed-ratio"``: the seed's reading (Ex. 10.1), ``ratio = 2 pi eta /
    pitch`` and no loss — a lossless screw with a shorter lead.  The two agree at
    ``eta = 1``.
    """

    inertia: float
    damping: float
    screw_pitch: float
    screw_efficiency: float = 1.0
    machine: dict | None = None
    drive: dict | None = None
    storage: dict | None = None
    """``machine``, ``drive`` and ``storage``: the raw electrical tables
    (``[damper.actuator.machine]`` …), validated when loaded and read by
    :func:`reatool.electrical.actuator_electrical`; None when absent."""
    screw_model: str = "loss"
    backdrive_efficiency: float | None = None
    """``eta_b``, the efficiency while the screw back-drives the machine (default the
    ``screw_efficiency``)."""
    loss_smoothing: float = 1e-3
    """Stroke velocity [m/s] over which the force factor passes from back-driving to
    motoring (the factor is within 1 % of its limit beyond 3 widths)."""

    @property
    def ratio(self) -> float:
        """Transformation ratio n [rad/m]: ``2π/pitch``, or ``2π·efficiency/pitch`` with
        ``screw_model = "seed-ratio"``."""
        eta = self.screw_efficiency if self.screw_model == "seed-ratio" else 1.0
        return 2.0 * math.pi * eta / self.screw_pitch

    @property
    def backdrive(self) -> float:
        """The back-driving efficiency ``eta_b`` (the efficiency where none is given)."""
        return (self.screw_efficiency if self.backdrive_efficiency is None
                else self.backdrive_efficiency)

    @property
    def lossy(self) -> bool:
        """Whether the screw loses energy (``screw_model = "loss"`` with an efficiency
        below 1): its force then depends on the sign of the power, a nonlinearity."""
        return self.screw_model == "loss" and min(self.screw_efficiency, self.backdrive) < 1.0


@dataclass(frozen=True)
class Damper:
    """A mass damper attached to a host level (a story or the base)."""

    name: str
    host: str
    mass: float
    damping: float
    stiffness: float
    actuator: Actuator | None = None


@dataclass(frozen=True)
class Model:
    """A building with mass dampers, validated and in SI.

    Attributes
    ----------
    levels : list of Level
        The base (if any) then the stories, bottom to top.
    dampers : list of Damper
        In file order.
    units : UnitSystem
        The file's units, used for display and for weights given in file units.
    """

    name: str
    units: UnitSystem
    coordinates: str
    levels: tuple[Level, ...]
    dampers: tuple[Damper, ...] = ()
    source: str | None = None
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    rayleigh: tuple[float, float] | None = None
    """``(alpha, beta)`` [1/s, s] of the stories' classical damping matrix
    ``C = alpha M + beta K`` (stories only, relative to the base or the ground), from the
    model-level ``rayleigh`` or ``damping`` table; None: the stories' own dashpots."""
    damping_request: dict | None = None
    """What the model-level ``damping = {ratio, modes}`` table asked (``ratio`` per mode,
    ``modes`` from 1), for reports; None otherwise."""

    @property
    def base(self) -> Level | None:
        """The base-isolation level, or None for a fixed-base building."""
        return self.levels[0] if self.levels and self.levels[0].is_base else None

    @property
    def stories(self) -> tuple[Level, ...]:
        """The stories, bottom to top."""
        return tuple(lv for lv in self.levels if not lv.is_base)

    @property
    def hysteretic(self) -> bool:
        """Whether any level has Bouc–Wen hysteresis."""
        return any(lv.hysteresis is not None for lv in self.levels)

    def without_hysteresis(self) -> Model:
        """The same building with linear elastic stories of stiffness ``k`` (every
        Bouc–Wen table dropped: the seed's "linear model"; a study's
        ``hysteresis = false``)."""
        return replace(self, levels=tuple(replace(lv, hysteresis=None) for lv in self.levels))
