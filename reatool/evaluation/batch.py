"""Many excitation sets (records) through one designed closed loop.

:func:`run_batch` is the one entry point of the evaluation's runs: the records as
columns of one state matrix (:meth:`ClosedLoop.run_batch
<reatool.simulation.ClosedLoop.run_batch>`, equal to separate runs to round-off), on a
loop as long as the longest run (each column is cut to its own duration: by causality
the start of a longer run is the shorter run).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from reatool.simulation import ClosedLoop, Result

__all__ = ["run_batch"]


def run_batch(loop: ClosedLoop, excitation_sets: Sequence[Sequence], *,
              durations: Sequence[float] | None = None,
              parameters: Sequence | None = None, engine: str = "auto",
              path: str | None = None) -> list[Result]:
    """Run a designed closed loop under several excitation sets.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop (its plant, designed controller, options, actuator, ``x0``).
    excitation_sets : sequence of sequences
        One list of excitations (acting together) per run.
    durations : sequence of float, optional
        Each run's duration [s] (whole multiples of the sample time; default the loop's).
    parameters : sequence of array-like, optional
        Each run's parameter vector ``p`` (default the loop's).
    engine : {"auto", "vm", "jit", "blas", "compiled", "modal"}
        The engine (:meth:`ClosedLoop.run`).
    path : str, optional
        Deprecated: the former name of ``engine``.

    Returns
    -------
    list of Result
        One per excitation set, as :meth:`ClosedLoop.run` would return it.

    Raises
    ------
    ComputationError
        A run that diverged.
    """
    if durations is not None:
        longest = max(float(d) for d in durations)
        if longest > loop.options.duration * (1 + 1e-12):
            loop = ClosedLoop(loop.plant, loop.controller,
                              replace(loop.options, duration=longest),
                              nonlinear=not loop.linear, p=loop.p, x0=loop.x0,
                              actuator=loop.actuator, t0=loop.t0)
    P = None if parameters is None else np.column_stack(
        [np.asarray(v, float).ravel() for v in parameters])
    return loop.run_batch(excitation_sets, durations=durations, parameters=P, engine=engine,
                          path=path)
