"""``[[event]]`` tables of a study: the building changes during the run.

::

    [[event]]
    time = 50.0                       # s, bare numbers in the model's time unit; a
                                      # sample instant inside the run
    path = "story.floor1.stiffness"   # a model parameter, as in sweeps
    factor = 0.75                     # new = factor × old   (or)
    # value = 78.0                    # the new value (model units, or a quantity string)

The run switches at the sample boundary; controllers keep the design made for the
building before the first event (see :mod:`reatool.simulate.events`).
"""

from __future__ import annotations

from reatool.errors import InputError
from reatool.model.table import Table
from reatool.simulate.events import Event

__all__ = ["events_from_tables", "parameter_kind"]

_KINDS = {"mass": "mass", "damping": "damping", "stiffness": "stiffness",
          "yield_displacement": "length", "inertia": "inertia", "screw_pitch": "length"}
_POSITIVE = ("mass", "stiffness", "yield_displacement", "inertia", "screw_pitch")


def parameter_kind(path: str) -> str:
    """The kind of quantity of a model-parameter path (for its units)."""
    parts = path.split(".")
    last = parts[-1]
    if last == "damping" and len(parts) > 1 and parts[-2] == "actuator":
        return "rotary_damping"
    return _KINDS.get(last, "dimensionless")


def events_from_tables(tables: list[Table], plant) -> list[Event]:
    """The study's events, validated against the plant's parameters (SI values).

    Raises
    ------
    InputError
        An unknown path, neither or both of ``factor`` and ``value``, a value the model
        would not accept (a non-positive mass or stiffness), an unknown key.
    """
    paths = plant.parameter_paths()
    out = []
    for t in tables:
        time = t.quantity("time", "time", nonnegative=True)
        path = t.string("path")
        if path not in paths:
            raise t.error("path", f"unknown model parameter {path!r}; known: "
                          f"{', '.join(paths)}")
        if t.has("factor") == t.has("value"):
            raise t.error(None, "give either factor or value")
        last = path.split(".")[-1]
        positive = last in _POSITIVE
        factor = value = None
        if t.has("factor"):
            factor = t.number("factor", positive=positive, nonnegative=not positive)
        else:
            value = t.quantity("value", parameter_kind(path), positive=positive,
                               nonnegative=not positive)
        t.finish()
        try:
            out.append(Event(time, path, factor, value, key=t.path))
        except InputError as exc:
            raise exc.located(t.file) from None
    return out
