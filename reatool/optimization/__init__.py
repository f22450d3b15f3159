"""Design by optimisation: model, actuator and controller numbers chosen together by IPOPT
with exact gradients through the closed-loop runs.

>>> import reatool as rt
>>> res = rt.optimize("studies/optimize_warburton.toml")   # doctest: +SKIP
>>> res.optimum, res.as_json()["constraints"]                # doctest: +SKIP

- :mod:`reatool.optimization.problem`: the study's ``[optimize]`` table;
- :mod:`reatool.optimization.quantities`: what can be optimised or constrained;
- :mod:`reatool.optimization.evaluate`: values and exact AD gradients at a design point;
- :mod:`reatool.optimization.solve`: the NLP, IPOPT, multipliers and the local check.
"""

from reatool.optimization.evaluate import Case, DesignEvaluator, PointValues
from reatool.optimization.problem import (
    Constraint,
    Objective,
    OptimizeProblem,
    Variable,
    problem_from_study,
)
from reatool.optimization.quantities import CRITERION_QUANTITIES, GROUPS, check_quantity
from reatool.optimization.solve import OptimizeResult, aggregate, local_check, optimize

__all__ = ["Case", "DesignEvaluator", "PointValues", "Constraint", "Objective",
           "OptimizeProblem", "Variable", "problem_from_study", "CRITERION_QUANTITIES",
           "GROUPS", "check_quantity", "OptimizeResult", "aggregate", "local_check",
           "optimize"]

