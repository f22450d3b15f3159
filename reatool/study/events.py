"""``[[event]]`` tables of a study: the building changes during the run.

::

    [[event]]
    time = 50.0                       # s, bare numbers in the model's time unit; a
                                      # sample instant inside the run
    path = "story.floor1.stiffness"   # a model parameter, as in sweeps
    factor = 0.75                     # new = factor × old   (or)
    # value = 78.0                    # the new value (model units, or a quantity string)

    [[event]]
    time = 60.0
    actuator_fault = "tmd"            # the damper's actuator stops: passive from then on

    [[event]]
    time = 70.0
    sensor_fault = "floor1.z"         # a measured state reads its value at 70 s from then on

The run switches at the sample boundary; controllers keep the design made for the
building before the first event (see :mod:`reatool.simulation.events` and
:mod:`reatool.simulation.faults`).
"""

from __future__ import annotations

from reatool.dynamics.paths import model_path_kind, parameter_index
from reatool.errors import InputError
from reatool.model.table import Table
from reatool.simulation.events import Event
from reatool.simulation.faults import ActuatorFault, SensorFault

__all__ = ["events_from_tables", "parameter_kind"]

_POSITIVE = ("mass", "stiffness", "yield_displacement", "inertia", "screw_pitch")


def parameter_kind(path: str) -> str:
    """The kind of quantity of a model-parameter path (for its units).

    Parameters
    ----------
    path : str
        A model-parameter path (``"story.floor1.stiffness"``; see
        :func:`reatool.dynamics.paths.model_path_kind`).

    Returns
    -------
    str
        A quantity kind of :mod:`reatool.units` (``"stiffness"``, ``"rotary_damping"``;
        ``"dimensionless"`` for a name it does not know).
    """
    return model_path_kind(path)


def events_from_tables(tables: list[Table], plant) -> list:
    """The study's events, validated against the plant's parameters (SI values).

    Parameters
    ----------
    tables : list of Table
        The study file's ``[[event]]`` tables.
    plant : Plant
        The study's plant (its parameter paths, dampers and measured states).

    Returns
    -------
    list of Event, ActuatorFault, SensorFault

    Raises
    ------
    InputError
        An unknown path, damper or state; neither or both of ``factor`` and ``value``;
        more than one of ``path``, ``actuator_fault`` and ``sensor_fault``; a value the
        model would not accept (a non-positive mass or stiffness); an unknown key.
    """
    out = []
    for t in tables:
        time = t.quantity("time", "time", nonnegative=True)
        kinds = [k for k in ("path", "actuator_fault", "sensor_fault") if t.has(k)]
        if len(kinds) != 1:
            raise t.error(None, "give one of path (with factor or value), actuator_fault "
                          "or sensor_fault")
        if kinds[0] == "actuator_fault":
            damper = t.string("actuator_fault")
            names = plant.damper_names
            if damper not in names:
                raise t.error("actuator_fault", f"no damper named {damper!r} with an "
                              f"actuator or force input (dampers: {', '.join(names)})")
            t.finish()
            out.append(ActuatorFault(time, damper, key=t.path))
            continue
        if kinds[0] == "sensor_fault":
            state = t.string("sensor_fault")
            if state not in plant.measured_state_names:
                raise t.error("sensor_fault", f"unknown measured state {state!r}; known: "
                              f"{', '.join(plant.measured_state_names)}")
            t.finish()
            out.append(SensorFault(time, state, key=t.path))
            continue
        path = t.string("path")
        parameter_index(path, plant, file=t.file, key=t.key("path"),
                        use="changed by an event")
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
