"""Study files (model, run options, excitations, controllers) and running them."""

from reatool.study.run import StudyFailure, StudyRun, run_controller, run_study
from reatool.study.study import Study, display_scale, load_study, study_from_dict

__all__ = ["Study", "load_study", "study_from_dict", "display_scale", "StudyRun",
           "StudyFailure", "run_controller", "run_study"]
