"""Many excitation sets (records) through one designed closed loop.

:func:`run_batch` is the one entry point of the evaluation's runs.  The engine's
``ClosedLoop.run_batch(excitation_sets, *, durations=None, parameters=None,
path="auto") -> list[Result]`` (issue 12: the records as columns of one state matrix,
equal to separate runs to 1e-10) is used where the engine has it.  Until then the
FALLBACK below runs the sets one by one with :meth:`ClosedLoop.run` — the same
signature and results, so that the switch is this one function (delete the fallback
branch once the engine's method has landed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from reatool.simulate import ClosedLoop, Result

__all__ = ["run_batch"]


def run_batch(loop: ClosedLoop, excitation_sets: Sequence[Sequence], *,
              durations: Sequence[float] | None = None,
              parameters: Sequence | None = None, path: str = "auto") -> list[Result]:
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
    path : {"auto", "symbolic", "stepping"}
        Engine path.

    Returns
    -------
    list of Result
        One per excitation set, as :meth:`ClosedLoop.run` would return it.

    Raises
    ------
    ComputationError
        A run that diverged.
    """
    engine = getattr(loop, "run_batch", None)
    if engine is not None:  # the engine's batched runs (issue 12)
        return engine(excitation_sets, durations=durations, parameters=parameters, path=path)
    # FALLBACK (until ClosedLoop.run_batch lands): one ClosedLoop.run per set
    n = len(excitation_sets)
    out = []
    for k in range(n):
        opt = loop.options if durations is None else replace(loop.options,
                                                              duration=float(durations[k]))
        p = loop.p if parameters is None else np.asarray(parameters[k], float)
        if opt == loop.options and np.array_equal(p, loop.p):
            one = loop
        else:
            # nonlinear = not loop.linear gives the loop's model again (uses_linear_model)
            one = ClosedLoop(loop.plant, loop.controller, opt, nonlinear=not loop.linear,
                             p=p, x0=loop.x0, actuator=loop.actuator, t0=loop.t0)
        out.append(one.run(list(excitation_sets[k]), path=path))
    return out
