"""The points of a sweep: ``[[sweep]]`` tables and ``sweep_mode`` (the study-file contract).

The tables are read with the study (:mod:`reatool.study.sections`, where the file's form
is described): the names are kept here for the sweep's callers.
"""

from __future__ import annotations

from reatool.study.sections import MAX_SWEEP_POINTS, SweepAxis, sweep_axes, sweep_points

__all__ = ["SweepAxis", "sweep_axes", "sweep_points", "MAX_SWEEP_POINTS"]
