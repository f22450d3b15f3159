"""The one topology of every building: masses on a tree rooted at the ground.

Each mass (the base, a story, a damper) hangs from a parent (the ground, the level
below, the damper's host) through a spring and a dashpot.  The matrix ``T`` maps
displacements relative to the ground ``q`` to displacements relative to the parent
``r = T q`` (interstory drift, damper stroke).  SDOF, fixed-base and base-isolated
buildings are all this tree; nothing else in reatool branches on the topology.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reatool.model.schema import Damper, Level, Model

__all__ = ["Mass", "Topology", "topology"]


@dataclass(frozen=True)
class Mass:
    """A mass of the tree and the link to its parent (index -1: the ground)."""

    name: str
    parent: int
    element: Level | Damper

    @property
    def is_damper(self) -> bool:
        """Whether this mass is a mass damper."""
        return isinstance(self.element, Damper)


@dataclass(frozen=True)
class Topology:
    """Masses in state order (base, stories bottom to top, dampers) and their links."""

    masses: tuple[Mass, ...]

    @property
    def n(self) -> int:
        """Number of masses (degrees of freedom)."""
        return len(self.masses)

    def index(self, name: str) -> int:
        """Position of a mass by name."""
        for i, m in enumerate(self.masses):
            if m.name == name:
                return i
        raise KeyError(name)

    @property
    def relative(self) -> np.ndarray:
        """``T`` with ``r = T q``: row j is e_j − e_parent(j)."""
        T = np.eye(self.n)
        for j, m in enumerate(self.masses):
            if m.parent >= 0:
                T[j, m.parent] = -1.0
        return T

    @property
    def levels(self) -> list[int]:
        """Indices of the building levels (base and stories), bottom to top."""
        return [i for i, m in enumerate(self.masses) if not m.is_damper]

    @property
    def dampers(self) -> list[int]:
        """Indices of the dampers, in file order."""
        return [i for i, m in enumerate(self.masses) if m.is_damper]


def topology(model: Model) -> Topology:
    """Build the mass tree of a model."""
    masses: list[Mass] = []
    for i, lv in enumerate(model.levels):
        masses.append(Mass(lv.name, i - 1, lv))
    names = [m.name for m in masses]
    for d in model.dampers:
        masses.append(Mass(d.name, names.index(d.host), d))
    return Topology(tuple(masses))
