"""Units at the boundary: numbers in files carry the file's units, strings their own.

Everything inside reatool is SI.  This module turns a file value (a bare number in the
file's declared unit system, or a string such as ``"0.1 kg*m^2"``) into an SI float, and
back for display.  ``g`` in a record or peak means standard gravity, never the gram.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import pint

from reatool.errors import InputError

__all__ = ["UnitSystem", "registry", "to_si", "quantity_dimension", "G0"]

G0 = 9.80665
"""Standard gravity [m/s²]."""

# Physical dimension of each kind of quantity, in terms of (length, force, time, angle).
# Each entry: exponents of (length, force, time); angles (rad) are dimensionless in pint.
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "length": (1, 0, 0),
    "force": (0, 1, 0),
    "time": (0, 0, 1),
    "frequency": (0, 0, -1),
    "mass": (-1, 1, 2),  # force * time^2 / length
    "damping": (-1, 1, 1),  # force * time / length
    "stiffness": (-1, 1, 0),  # force / length
    "velocity": (1, 0, -1),
    "acceleration": (1, 0, -2),
    "inertia": (1, 1, 2),  # kg m^2 = N m s^2
    "rotary_damping": (1, 1, 1),  # N m s / rad
    "torque": (1, 1, 0),
    "energy": (1, 1, 0),
    "power": (1, 1, -1),
    "dimensionless": (0, 0, 0),
    "per_length": (-1, 0, 0),
}


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    """The shared pint registry (``g`` stays the gram; use ``g0`` for gravity)."""
    ureg = pint.UnitRegistry()
    return ureg


def _si_unit(kind: str) -> str:
    el, ef, et = DIMENSIONS[kind]
    return f"m**{el} * N**{ef} * s**{et}"


@dataclass(frozen=True)
class UnitSystem:
    """The unit system of a file: a length, a force and a time unit.

    Parameters
    ----------
    length, force, time : str
        pint unit expressions, e.g. ``"in"``, ``"kip"``, ``"s"``.
    """

    length: str = "m"
    force: str = "N"
    time: str = "s"

    def unit(self, kind: str) -> str:
        """The unit expression of a kind of quantity in this system (``"kip/in"``)."""
        el, ef, et = DIMENSIONS[kind]
        parts = []
        for name, e in ((self.length, el), (self.force, ef), (self.time, et)):
            if e:
                parts.append(f"({name})**{e}")
        return " * ".join(parts) if parts else "dimensionless"

    def scale(self, kind: str) -> float:
        """SI value of one unit of ``kind`` in this system (1 in → 0.0254)."""
        return _scale(self.unit(kind), _si_unit(kind))

    def label(self, kind: str) -> str:
        """A short human label for the unit of ``kind`` (``kip/in``)."""
        el, ef, et = DIMENSIONS[kind]
        num, den = [], []
        for name, e in ((self.force, ef), (self.length, el), (self.time, et)):
            if e > 0:
                num.append(name if e == 1 else f"{name}^{e}")
            elif e < 0:
                den.append(name if e == -1 else f"{name}^{-e}")
        text = "*".join(num) if num else ("1" if den else "-")
        return text + ("/" + "/".join(den) if den else "")


@lru_cache(maxsize=256)
def _scale(unit: str, si: str) -> float:
    ureg = registry()
    return float(ureg.Quantity(1.0, unit).to(si).magnitude)


def quantity_dimension(kind: str):
    """The pint dimensionality of a kind of quantity."""
    ureg = registry()
    return ureg.Quantity(1.0, _si_unit(kind)).dimensionality


def _normalise_unit_text(text: str) -> str:
    # "g" alone (or as a unit factor of an acceleration) means standard gravity here.
    import re

    return re.sub(r"(?<![A-Za-z_])g(?![A-Za-z_0-9])", "g0", text)


def to_si(value: object, kind: str, units: UnitSystem, *, key: str | None = None,
          file: str | None = None, gravity_g: bool = False) -> float:
    """Convert a file value to SI.

    Parameters
    ----------
    value : float, int or str
        A bare number (in ``units``) or a string with its own unit.
    kind : str
        The kind of quantity (a key of ``DIMENSIONS``), which fixes the dimension.
    units : UnitSystem
        The file's unit system, for bare numbers.
    key, file : str, optional
        Where the value came from, for the error message.
    gravity_g : bool
        Read a bare ``g`` unit as standard gravity (accelerations).

    Raises
    ------
    InputError
        Wrong type, unparsable string, or a unit of the wrong dimension.
    """
    ureg = registry()
    if isinstance(value, bool):
        raise InputError(f"expected a number or a quantity string, got {value!r}", file, key)
    if isinstance(value, int | float):
        return float(value) * units.scale(kind)
    if not isinstance(value, str):
        raise InputError(
            f"expected a number or a quantity string, got {type(value).__name__}", file, key
        )
    text = value.strip()
    if gravity_g or kind == "acceleration":
        text = _normalise_unit_text(text)
    try:
        q = ureg.Quantity(text)
    except Exception as exc:  # pint raises several types
        raise InputError(f"cannot read {value!r} as a quantity ({exc})", file, key) from None
    si = _si_unit(kind)
    if not isinstance(q, ureg.Quantity) or q.dimensionless and DIMENSIONS[kind] != (0, 0, 0):
        if DIMENSIONS[kind] == (0, 0, 0):
            return float(q.magnitude if hasattr(q, "magnitude") else q)
        raise InputError(f"{value!r} has no unit; expected a {kind} in {units.unit(kind)}", file,
                         key)
    try:
        return float(q.to(si).magnitude)
    except pint.DimensionalityError:
        raise InputError(
            f"{value!r} has the wrong dimension for a {kind} ({q.dimensionality} "
            f"is not {quantity_dimension(kind)})", file, key) from None


def unit_scale_of(unit: str, kind: str, *, file: str | None = None, key: str | None = None,
                  gravity_g: bool = True) -> float:
    """SI value of one ``unit`` of ``kind`` (``unit_scale_of("g", "acceleration")`` = 9.80665)."""
    return to_si(f"1 {unit}", kind, UnitSystem(), key=key, file=file, gravity_g=gravity_g)
