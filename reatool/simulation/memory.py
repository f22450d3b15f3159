"""The memory a closed-loop run needs, estimated before anything is built.

A run keeps, for every integration step (``n_samples * n_sub`` of them), one column of
records — the state, outputs, applied inputs, energy flows and the actuator model's
records, 8 bytes each — and holds them about three times at its peak (the engine's
output matrix, the unpacked histories and what the result derives from them); besides,
the run state after every sample (twice), the disturbance on the half-step grid with the
arrays that gather it, the symbolic graph of one sample (``n_sub`` steps, each
``substeps`` RK4 steps of four evaluations of the plant's equations, unrolled; about 150
bytes per node, twice: the plant's sample and the closed loop's) and, on the symbolic
path (the whole run as one CasADi Function of the samples,
:func:`~reatool.simulation.accumulate.accumulate`),
about :data:`RUN_BYTES` more per recorded value: the run's work vector holds every
sample's records and joins them while the Function writes its output straight into
NumPy memory (no CasADi matrix of the records, no conversion).  Measured with CasADi
3.8 over 16 runs of 20 000 to 300 000 steps on the SDOF and the 8-story plants, exact
and RK4 steps, one and ten steps per sample: 17–56 bytes per recorded value beyond the
three copies; the spread follows the number of samples (the accumulated run's tower of
loops: a count of samples with many non-zero digits adds loops whose outputs the work
vector joins, e.g. 10 000 samples 18 bytes, 12 000 samples 39, 137 000 one-step samples
55); shorter runs add a few MB that the other parts cover.
:func:`require_run_memory` refuses, with the figure, a run that needs more than the
machine has (:mod:`reatool.resources`).
"""

from __future__ import annotations

from dataclasses import dataclass

from reatool.resources import MATRIX_BYTES, require_memory
from reatool.simulation.options import RunOptions
from reatool.simulation.step import N_FLOWS, uses_linear_model

__all__ = ["RunMemory", "run_memory", "require_run_memory", "NODE_BYTES", "RUN_BYTES"]

NODE_BYTES = 150
"""Bytes per node of a CasADi SX graph (measured ~100 with the Function around it)."""

RUN_BYTES = 48
"""Bytes per recorded value (step and record) that the symbolic run holds beyond the
histories' three copies (measured 17–56)."""


@dataclass(frozen=True)
class RunMemory:
    """The parts of a run's memory estimate [bytes]."""

    steps: int
    """Integration steps of the run (``n_samples · n_sub``)."""
    values: int
    """Values recorded per step."""
    history: float
    """Time histories (records with their copies, the run states) and, on the symbolic
    path, what the run's Function holds of them."""
    disturbance: float
    """The disturbance on the half-step grid and the arrays that gather it."""
    graph: float
    """The symbolic sample (unrolled steps)."""

    @property
    def total(self) -> float:
        """The estimate [bytes]."""
        return self.history + self.disturbance + self.graph


def _nodes(f) -> int:
    try:
        return int(f.n_nodes())
    except (AttributeError, RuntimeError):  # an MX Function without node count
        return 1000


def run_memory(plant, options: RunOptions, *, nonlinear: bool = True, actuator=None,
               symbolic: bool = True, columns: int = 1,
               linear: bool | None = None) -> RunMemory:
    """Estimate the memory of a run (see the module docstring).

    Parameters
    ----------
    plant : Plant
    options : RunOptions
    nonlinear : bool
        The run integrates the plant's own equations (RK4) rather than its linearisation.
    actuator : Actuator, optional
        The actuator model (its records and state count).
    symbolic : bool
        The run takes the symbolic path (the whole run as one Function), not the
        stepping loop.
    columns : int
        Runs computed at once (a batched sweep's points).
    linear : bool, optional
        The run integrates the plant's linearisation at rest
        (:func:`~reatool.simulation.step.uses_linear_model`, computed from ``nonlinear``
        and the method where not given: a caller that builds the loop too passes its
        value).

    Returns
    -------
    RunMemory
        The estimate's parts [bytes].
    """
    N, n_sub = int(options.n_samples), int(options.n_sub)
    steps = N * n_sub
    n_rec = sum(int(s) for _, s in getattr(actuator, "records", ()))
    n_e = N_FLOWS if options.energy else 0
    values = plant.n_x + plant.n_y + plant.n_u + n_e + n_rec
    n_buf = plant.n_u * (options.delay_steps // max(n_sub, 1) + 2)
    state = plant.n_x + n_buf + n_e + int(getattr(actuator, "n_state", 0)) + 16
    history = columns * MATRIX_BYTES * (3.0 * steps * values + 2.0 * N * state)
    if symbolic:  # one column at a time: the run's work vector, output and conversion
        history += RUN_BYTES * float(steps) * values
    disturbance = MATRIX_BYTES * 2.0 * steps * (2 + 3 * plant.n_w)
    rk4 = (getattr(actuator, "stage_rule", None) is not None or options.method == "rk4"
           or not (uses_linear_model(plant, nonlinear, options.method) if linear is None
                   else linear))
    f, e, h = _nodes(plant.f), _nodes(plant.energy), _nodes(plant.h)
    if rk4:
        per_step = 4 * int(options.substeps) * (f + (e if n_e else 0))
    else:
        per_step = 2 * plant.n_x * (plant.n_x + plant.n_u + 3 * plant.n_w) + 3 * e
    graph = 2.0 * NODE_BYTES * n_sub * (per_step + h)
    return RunMemory(steps, values, history, disturbance, graph)


def require_run_memory(plant, options: RunOptions, *, nonlinear: bool = True,
                       actuator=None, symbolic: bool = True, columns: int = 1,
                       what: str = "the run", linear: bool | None = None) -> RunMemory:
    """:func:`run_memory`, refused with the figure where it exceeds the memory available.

    Parameters
    ----------
    plant, options, nonlinear, actuator, symbolic, columns, linear
        See :func:`run_memory`.
    what : str
        What the message names (default ``"the run"``).

    Returns
    -------
    RunMemory
        The estimate, where it fits.

    Raises
    ------
    InputError
        Keyed ``duration`` (the time histories dominate) or ``substeps`` /
        ``sample_time`` (the unrolled graph of one sample does).
    """
    m = run_memory(plant, options, nonlinear=nonlinear, actuator=actuator, symbolic=symbolic,
                   columns=columns, linear=linear)
    if m.graph > m.history + m.disturbance:
        key = "substeps" if options.substeps > 1 else "sample_time"
        detail = (f" (its symbolic sample unrolls {options.n_sub:,} steps × "
                  f"{options.substeps:,} RK4 sub-steps)")
        hint = "use fewer RK4 substeps or a shorter sample_time (fewer steps per sample)"
    else:
        key = "duration"
        detail = (f" ({m.steps:,} steps × {m.values} values × 8 bytes"
                  + (f" × {columns} points" if columns > 1 else "")
                  + ": the time histories with their copies, the disturbance data and the "
                  "symbolic run)")
        hint = "shorten duration or enlarge dt"
    require_memory(m.total, what + detail, key=key, hint=hint)
    return m
