"""Parameter paths of a sweep: the study's one resolver (:mod:`reatool.study.paths`),
under its former name."""

from __future__ import annotations

from reatool.study.paths import (
    RUN_OPTIONS,
    WEIGHT_KEYS,
    ParamPath,
    apply_values,
    resolve_path,
    valid_paths,
)

__all__ = ["RUN_OPTIONS", "WEIGHT_KEYS", "ParamPath", "resolve_path", "valid_paths",
           "apply_values"]
