"""Study files (model, run options, excitations, controllers) and running them."""

from reatool.study.run import (
    StudyFailure,
    StudyRun,
    run_controller,
    run_study,
    run_study_failures,
    study_sensitivities,
)
from reatool.study.study import Study, as_study, display_scale, load_study, study_from_dict

__all__ = ["Study", "load_study", "as_study", "study_from_dict", "display_scale", "StudyRun",
           "StudyFailure", "run_controller", "run_study", "run_study_failures",
           "study_sensitivities", "sensitivities"]

sensitivities = study_sensitivities
"""``rt.sensitivities``: :func:`study_sensitivities` (a study or a study file)."""
