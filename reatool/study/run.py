"""Run every controller of a study and compute its metrics."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from reatool.analysis.metrics import RunMetrics, run_metrics
from reatool.control.base import Controller
from reatool.errors import ComputationError, InputError
from reatool.simulate.closed_loop import simulate
from reatool.simulate.result import Result
from reatool.study.study import Study

__all__ = ["StudyRun", "run_controller", "run_study"]


@dataclass
class StudyRun:
    """One controller's run of a study.

    Attributes
    ----------
    controller : Controller
        The designed controller.
    result : Result
        Time histories (SI).
    metrics : RunMetrics
    """

    controller: Controller
    result: Result
    metrics: RunMetrics

    @property
    def name(self) -> str:
        """The controller's name."""
        return self.controller.name

    def solver_summary(self) -> dict | None:
        """{"median_ms", "max_ms", "fallbacks"} of a controller that solves a problem on
        line (MPC: :meth:`~reatool.control.mpc.MPCController.solver_report`); else None."""
        report = getattr(self.controller, "solver_report", None)
        return None if report is None else dict(report())

    def violations(self) -> dict | None:
        """Samples at which the run broke a hard limit by more than 1e-6 relative (MPC).

        Returns
        -------
        dict or None
            ``{"force", "stroke", "power", "storage", "generation"}`` (counts; the
            generation-only constraint is counted apart from the power limit), or None
            for controllers that do not count them.
        """
        if self.solver_summary() is None:
            return None
        counted = getattr(self.controller, "stats", {}).get("violations", {})
        return {k: int(counted.get(k, 0))
                for k in ("force", "stroke", "power", "storage", "generation")}

    def as_json(self) -> dict:
        """The run's entry of ``reatool run --json`` (SI): the metrics'
        (:meth:`~reatool.analysis.metrics.RunMetrics.as_json`), plus "solver" and
        "violations" for MPC runs."""
        out = self.metrics.as_json()
        solver = self.solver_summary()
        if solver is not None:
            out["solver"] = solver
            out["violations"] = self.violations()
        return out


def run_controller(study: Study, controller: Controller, *, path: str = "auto",
                   compile: bool = False) -> StudyRun:
    """Design and run one controller under the study's excitations.

    Parameters
    ----------
    study : Study
    controller : Controller
    path : {"auto", "symbolic", "stepping"}
        Engine path (see :func:`reatool.simulate.closed_loop.simulate`).
    compile : bool
        JIT-compile the symbolic run.

    Raises
    ------
    InputError
        A design that does not fit the plant (located in the study file).
    ComputationError
        A failed design or a diverging run (the message names the controller).
    """
    try:
        result = simulate(study.plant, controller, study.excitations, study.options,
                          nonlinear=study.nonlinear, path=path, compile=compile)
    except InputError as exc:
        raise exc.located(study.path) from None
    except ComputationError as exc:
        msg = str(exc)
        if repr(controller.name) not in msg:
            msg = f"controller {controller.name!r}: {msg}"
        raise ComputationError(msg) from None
    return StudyRun(controller, result, run_metrics(result, study.plant))


def run_study(study: Study, *, controllers: Sequence[str] | None = None, path: str = "auto",
              compile: bool = False) -> list[StudyRun]:
    """Run the study's controllers (all, or those named) in file order.

    Parameters
    ----------
    study : Study
    controllers : sequence of str, optional
        Names of the controllers to run (default: all).
    path, compile
        See :func:`run_controller`.

    Returns
    -------
    list of StudyRun
    """
    chosen = study.controllers if controllers is None else [study.controller(n)
                                                            for n in controllers]
    return [run_controller(study, c, path=path, compile=compile) for c in chosen]
