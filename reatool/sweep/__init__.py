"""Parameter sweeps of a study: paths, grids, execution (batched, pool, Dask), results.

>>> from reatool.sweep import run_sweep
>>> df = run_sweep("studies/sweep_ex4_1_gain.toml", out="out/gain")   # doctest: +SKIP
"""

from reatool.sweep.cluster import dask_client
from reatool.sweep.grid import SweepAxis, sweep_axes, sweep_points
from reatool.sweep.paths import ParamPath, apply_values, resolve_path, valid_paths
from reatool.sweep.run import (
    Progress,
    SweepSetup,
    batchable,
    point_study,
    prepare_sweep,
    run_point,
    run_sweep,
    run_sweep_store,
    sweep_setup,
)
from reatool.sweep.store import SweepStore, read_points

__all__ = ["SweepAxis", "sweep_axes", "sweep_points", "ParamPath", "apply_values",
           "resolve_path", "valid_paths", "SweepSetup", "batchable", "point_study",
           "prepare_sweep", "sweep_setup", "run_point", "run_sweep", "run_sweep_store",
           "SweepStore", "read_points",
           "dask_client", "Progress"]
