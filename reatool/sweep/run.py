"""Running a sweep: a batch of columns, process pool or Dask cluster.

Every point is the study with the point's values applied to its files
(:mod:`reatool.study.paths`), loaded and validated as a study, and run with
:func:`reatool.study.run_controller`.  Where a swept value only changes the closed loop's
parameter vector ``p``, the points of a controller are one call instead:

**Batched** (``batch="auto"``) when every swept path is a model parameter and, for each
controller run, its design does not depend on the model (:attr:`Controller.depends_on_model
<reatool.control.base.Controller.depends_on_model>`: ``passive``, ``open-loop``,
``state-feedback`` (fixed gains), ``feedforward``, ``proportional`` on a displacement,
drift, velocity or stroke, ``generation`` whose safety controller is one of these) and the
actuators have no electrical model in the loop: the points are the columns of one batch,
:meth:`ClosedLoop.run_columns <reatool.simulation.ClosedLoop.run_columns>` — the
controller designed once, each point's plant at its own parameters (a linear run's exact
discretisation at them), the columns on threads (``workers``), the loop compiled once for
all of them where a compiler is there.

With ``sweep_design = "nominal"`` a model sweep holds every design on the nominal model
(a robustness sweep: the LQR gain, an estimator's gains designed once, each point's
plant run with them), batched as above; a sweep that could not keep them is refused.

Otherwise controllers designed on the model (``lqr``, ``sliding``, ``mpc``, ``neural``,
``fuzzy``) are redesigned at every point (an LQR gain depends on masses and
stiffnesses), as are all controller-option and run-option sweeps: one study per point,
in a process pool (``workers`` > 1), on a Dask cluster (``scheduler``) or in-process.
A point that fails (a value that makes the model invalid, a diverging run) is recorded
as failed with its reason; the others go on.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from reatool.analysis.metrics import metric_names, metric_quantity, run_metrics
from reatool.dynamics import linearize, mechanical
from reatool.errors import ComputationError, InputError
from reatool.progress import Hook as ProgressHook
from reatool.progress import task as progress_task
from reatool.simulation import ClosedLoop, design
from reatool.simulation.memory import require_run_memory
from reatool.study import Study, as_study, run_controller
from reatool.study.checks import run_checks
from reatool.study.paths import ParamPath, StudySource, study_source
from reatool.study.run import StudyRun, electrical_summary
from reatool.sweep.cluster import close_client, dask_client
from reatool.sweep.pool import batch_size, pool_size, run_in_pool
from reatool.sweep.store import SweepStore
from reatool.units import to_si

__all__ = ["SweepSetup", "prepare_sweep", "sweep_setup", "point_study", "run_point", "run_sweep",
           "run_sweep_store",
           "batchable", "dask_client", "Progress"]


@dataclass
class SweepSetup:
    """What every point needs (picklable: the study's source and plain lists).

    Attributes
    ----------
    source : StudySource
        The study as its files hold it (values are applied to it, its digest is the
        inputs' fingerprint).
    study_path : str or None
    model_path : str
    paths : list of str
        Swept parameter paths.
    points : list of dict
        ``{path: value}`` per point.
    controllers : list of str
        Controllers run at every point (all, or for controller-only sweeps the swept ones).
    state_names, input_names : list of str
        Measured states and inputs of the nominal plant (weight entries by name).
    """

    source: StudySource
    study_path: str | None
    model_path: str
    paths: list[str]
    points: list[dict]
    controllers: list[str]
    state_names: list[str] = field(default_factory=list)
    input_names: list[str] = field(default_factory=list)
    hysteresis: bool = True

    def resolved(self) -> list[ParamPath]:
        """The swept paths, resolved.

        Returns
        -------
        list of ParamPath
        """
        return [self.source.resolve(p) for p in self.paths]

    @property
    def model_only(self) -> bool:
        """Every swept path is a model parameter."""
        return all(pp.target == "model" for pp in self.resolved())

    def signature(self) -> dict:
        """What is swept (stored beside the results; resume checks it).

        Returns
        -------
        dict
            The study file, paths, points, controllers and the digest of the study's
            inputs (a resumed sweep must compute the same thing, not only sweep the same
            values).
        """
        study = None if self.study_path is None else str(Path(self.study_path).resolve())
        return {"study": study, "paths": self.paths, "points": self.points,
                "controllers": self.controllers, "inputs": self.source.digest()}


def _load(study):
    return as_study(study)


def prepare_sweep(study) -> SweepSetup:
    """Read a study's ``[[sweep]]`` tables and resolve their paths.

    Parameters
    ----------
    study : str, Path or Study

    Returns
    -------
    SweepSetup

    Raises
    ------
    InputError
        No sweep, an empty value list, an unknown path (listing the valid ones), a bad
        ``sweep_mode``.
    """

    st = _load(study)
    file = None if st.path is None else str(st.path)
    section = st.sweep
    if section is None:
        raise InputError("the study has no [[sweep]] table", file, "sweep")
    axes = list(section.axes)
    points = section.points(file)
    base = sweep_setup(st, [a.path for a in axes], [f"{a.key}.path" for a in axes])
    resolved = base.resolved()
    for axis, pp in zip(axes, resolved, strict=True):
        _check_kind(axis, pp, st, file)
    names = [c.name for c in st.controllers]
    if all(pp.target == "controller" for pp in resolved):
        swept = {pp.controller for pp in resolved}
        grown = True
        while grown:  # and every controller built with a swept one (transitively)
            before = len(swept)
            swept |= {c.name for c in st.controllers if swept & set(c.references)}
            grown = len(swept) > before
        chosen = [n for n in names if n in swept]
    else:
        chosen = names
    return replace(base, paths=[a.path for a in axes], points=points, controllers=chosen)


def _check_kind(axis, pp: ParamPath, st: Study, file: str | None) -> None:
    """A quantity string of a swept value has the kind of its path (before any run)."""
    if pp.kind is None:
        return
    for i, v in enumerate(axis.values):
        if isinstance(v, str):
            to_si(v, pp.kind, st.model.units, key=f"{axis.key}.values[{i + 1}]", file=file)


def sweep_setup(study, paths: list[str], keys: list[str] | None = None) -> SweepSetup:
    """A :class:`SweepSetup` for given parameter paths, without ``[[sweep]]`` tables
    (no points; every controller): what :func:`point_study` needs to apply values.

    Parameters
    ----------
    study : str, Path or Study
    paths : list of str
        Parameter paths (see :mod:`reatool.study.paths`).
    keys : list of str, optional
        The study key of each path, for error messages (default ``"path"``).

    Returns
    -------
    SweepSetup

    Raises
    ------
    InputError
        An unknown path (listing the valid ones), located at its key.
    """
    st = _load(study)
    file = None if st.path is None else str(st.path)
    try:
        source = study_source(st)
    except InputError:
        raise InputError("a sweep applies its values to the study's model file; this "
                         "study's model was not read from one", file, "model") from None
    keys = keys or ["path"] * len(paths)
    for path, key in zip(paths, keys, strict=True):
        source.resolve(path, key=key)
    return SweepSetup(source=source, study_path=file, model_path=source.model_path,
                      paths=list(paths), points=[],
                      controllers=[c.name for c in st.controllers],
                      state_names=source.state_names, input_names=source.input_names,
                      hysteresis=st.hysteresis)


def point_study(setup: SweepSetup, params: dict) -> Study:
    """The study of one point: its values applied, loaded and validated.

    Parameters
    ----------
    setup : SweepSetup
    params : dict
        ``{path: value}`` of the swept paths.

    Returns
    -------
    Study

    Raises
    ------
    InputError
        A value the study or model does not accept (a negative mass, a delay that is not
        a multiple of dt).
    """
    return setup.source.with_values({p: params[p] for p in setup.paths})


def _reason(exc: BaseException) -> str:
    if isinstance(exc, InputError | ComputationError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def _rows(name: str, metrics, plant) -> list[dict]:

    rows = []
    for m in metric_names(plant):
        v = metrics.value(m)
        quantity, stat = metric_quantity(m, plant)  # what it is, as data for the reports
        rows.append({"controller": name, "metric": m,
                     "value": None if v is None or not math.isfinite(v) else float(v),
                     "status": "ok", "reason": "", "output_quantity": quantity,
                     "statistic": stat})
    return rows


def _failed_row(name: str, reason: str) -> dict:
    return {"controller": name, "metric": "", "value": None, "status": "failed",
            "reason": reason}


def _record(pid: int, params: dict, runs: list[dict], rows: list[dict],
            failures: list[str]) -> dict:
    return {"point": pid, "params": params, "status": "failed" if failures else "ok",
            "reason": "; ".join(failures), "runs": runs, "rows": rows}


def run_point(setup: SweepSetup, pid: int, params: dict) -> dict:
    """Run one point (in-process, in a pool worker or on a Dask worker).

    Parameters
    ----------
    setup : SweepSetup
        The sweep.
    pid : int
        The point's number.
    params : dict
        ``{path: value}`` of the point.

    Returns
    -------
    dict
        ``{"point", "params", "status", "reason", "runs", "rows"}``; failures are
        recorded, not raised.
    """

    try:
        study = point_study(setup, params)
    except Exception as exc:  # noqa: BLE001 - any failure of a point is recorded
        reason = _reason(exc)
        return _record(pid, params, [], [_failed_row(c, reason) for c in setup.controllers],
                       [reason])
    runs, rows, failures = [], [], []
    for name in setup.controllers:
        try:
            r = run_controller(study, study.controller(name))
        except Exception as exc:  # noqa: BLE001
            reason = _reason(exc)
            failures.append(reason)
            rows.append(_failed_row(name, reason))
            continue
        runs.append(r.as_json())
        rows += _rows(name, r.metrics, study.plant)
    return _record(pid, params, runs, rows, failures)


# --- batched path ---------------------------------------------------------------------

def held_design(study) -> bool:
    """Whether the study holds every design on its nominal model (``sweep_design =
    "nominal"``): a robustness sweep, each point's plant run with the nominal design.

    Parameters
    ----------
    study : Study

    Returns
    -------
    bool
    """
    return getattr(getattr(study, "sweep", None), "design", "per-point") == "nominal"


def _check_held(setup: SweepSetup, study, batch: str, scheduler: Any) -> None:
    """Refuse a held-design sweep that would redesign some controller."""
    why = None
    if batch == "never" or scheduler is not None:
        why = "it runs as batches of columns in this process (no --batch never, no scheduler)"
    else:
        for n in setup.controllers:
            ok, reason = batchable(setup, study, n)
            if not ok:
                why = f"controller {n!r}: {reason}"
                break
    if why:
        raise InputError(f"sweep_design = \"nominal\" holds each design on the nominal "
                         f"model, but {why}", setup.study_path, "sweep_design")


def batchable(setup: SweepSetup, study, name: str) -> tuple[bool, str]:
    """Whether a controller's points can run as one batch of columns, and why (not).

    Parameters
    ----------
    setup : SweepSetup
    study : Study
        The nominal study.
    name : str
        The controller.

    Returns
    -------
    tuple
        ``(batchable, reason)``.
    """
    if not setup.model_only:
        return False, "a controller or run option is swept (one design per point)"
    c = study.controller(name)
    if c.depends_on_model and not held_design(study):
        return False, f"a {c.kind} design depends on the model (redesigned per point)"
    if not c.symbolic:
        return False, "the controller is not symbolic"
    settings = getattr(study, "electrical", None)
    if settings is not None and settings.coupled:
        return False, "the actuators' electrical models are in the loop (run point by point)"
    if getattr(study, "events", ()):
        return False, "the study has events (run point by point)"
    return True, ("model parameters are the columns of one batch (ClosedLoop.run_columns: "
                  "each point's plant at its parameters, one designed controller)")


def _batch(setup: SweepSetup, study, name: str, items: list[tuple[int, dict]],
           workers: int, cache: dict | None = None
           ) -> dict[int, tuple[dict | None, list[dict], str | None]]:
    """Run one controller at several points as one batch
    (:meth:`reatool.simulation.ClosedLoop.run_columns`).

    ``cache`` keeps the controller's design and closed loop between calls.
    Returns ``{pid: (run_json | None, rows, failure reason | None)}``.
    """

    out: dict[int, tuple[dict | None, list[dict], str | None]] = {}
    cols, good = [], []
    pps = setup.resolved()
    for pid, params in items:
        try:
            plant = setup.source.plant_with_values({pp.path: params[pp.path] for pp in pps})
            if plant.param_names != study.plant.param_names:
                raise ComputationError("the point's model has other parameters")
        except Exception as exc:  # noqa: BLE001
            reason = _reason(exc)
            out[pid] = (None, [_failed_row(name, reason)], reason)
            continue
        cols.append(np.asarray(plant.p0, float))
        good.append((pid, plant))
    if not good:
        return out
    cache = {} if cache is None else cache
    try:  # all the points' time histories at once
        require_run_memory(study.plant, study.options, nonlinear=study.nonlinear,
                           columns=len(good), what="the batched run")
    except InputError as exc:
        reason = _reason(exc.located(setup.study_path))
        for pid, _ in good:
            out[pid] = (None, [_failed_row(name, reason)], reason)
        return out
    if name not in cache:
        ctrl = design(study.plant, study.controller(name), study.options, study.excitations,
                      nonlinear=study.nonlinear)
        loop = ClosedLoop(study.plant, ctrl, study.options, nonlinear=study.nonlinear)
        # one engine for all the sweep's points (each its own parameter group, one compile
        # shared by all): a point's last bits do not depend on the batch it ran in (a
        # resumed sweep's last batch holds fewer points)
        cache[name] = (ctrl, loop, loop.engine("auto", calls=len(setup.points)))
    ctrl, loop, engine = cache[name]
    n = len(good)
    results = loop.run_columns([study.excitations] * n, parameters=np.column_stack(cols),
                               engine=engine, workers=max(1, workers))
    for j, (pid, plant) in enumerate(good):
        try:
            res = results[j]
            if isinstance(res, Exception):
                raise res
            res.info["batched"] = True
            metrics = run_metrics(res, plant, cols[j])
        except Exception as exc:  # noqa: BLE001
            reason = _reason(exc)
            if repr(name) not in reason:
                reason = f"controller {name!r}: {reason}"
            out[pid] = (None, [_failed_row(name, reason)], reason)
            continue
        settings = getattr(study, "electrical", None)
        summary = None if settings is None else electrical_summary(study, res, None)
        checks, warnings = run_checks(study, ctrl, metrics, plant=plant,
                                      linear=mechanical(linearize(plant)))
        run = StudyRun(ctrl, res, metrics, summary, checks=checks, warnings=warnings)
        out[pid] = (run.as_json(), _rows(name, metrics, plant), None)
    return out


# --- progress --------------------------------------------------------------------------

class Progress:
    """The progress of a sweep's or an evaluation's points (see :mod:`reatool.progress`).

    Parameters
    ----------
    total : int
        Number of points.
    enabled : bool or callable, optional
        True: shown (a bar on a terminal, lines elsewhere); False: not; a callable: a
        :data:`~reatool.progress.Hook`; None (default): as :func:`reatool.progress.reporting`
        chose (a bar on a terminal, a line every few seconds elsewhere).
    label : str
        The bar's first word (``sweep``, ``evaluate``).
    unit : str
        What a point is (``point``, ``run``).
    """

    def __init__(self, total: int, enabled: bool | ProgressHook | None = None,
                 label: str = "sweep", unit: str = "point"):
        self.total, self.label = total, label
        self._task = progress_task(label, total, unit=unit, how=enabled)

    @property
    def done(self) -> int:
        """Points counted so far."""
        return self._task.done

    def update(self, n: int = 1) -> None:
        """Count ``n`` more points done.

        Parameters
        ----------
        n : int
            Points finished since the last call.
        """
        self._task.advance(n)

    def close(self) -> None:
        """End the progress (a bar is completed)."""
        self._task.close()


# --- the sweep ---------------------------------------------------------------------------

def _token(setup: SweepSetup) -> str:
    text = json.dumps(setup.signature(), sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def run_sweep(study, *, out: str | Path | None = None, workers: int = 1,
              resume: bool = False, overwrite: bool = False, scheduler: Any = None,
              batch: str = "auto", progress: bool | ProgressHook | None = None,
              on_point: Callable[[dict], None] | None = None, store: bool | None = None):
    """Run a study's sweep and return its tidy table.

    :func:`run_sweep_store` runs the same and returns the store (the files of ``out``).

    Parameters
    ----------
    study : str, Path or Study
        A study with ``[[sweep]]`` tables.
    out : str or Path, optional
        Output directory (``sweep.json``, ``results.csv``, ``points.jsonl``; see
        :mod:`reatool.sweep.store`); None keeps the results in memory.
    workers : int
        Processes for point-by-point runs (1: in this process), threads of a batch.
    resume : bool
        Compute only the points missing from ``out``.
    overwrite : bool
        Replace the results of a different sweep held in ``out`` (refused otherwise).
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (or client): points are submitted to the cluster, rows
        written here as they complete (keyed by point, so a point that is recomputed
        after a worker died is stored once).
    batch : {"auto", "never"}
        ``auto``: one batch of columns where the module docstring allows it.
    progress : bool or callable, optional
        Progress of the points on stderr (see :class:`Progress`; default: as
        :func:`reatool.progress.reporting` chose), or a hook called with each
        :class:`~reatool.progress.ProgressUpdate`.
    on_point : callable, optional
        Called with each finished point's record.
    store : bool, optional
        Deprecated: :func:`run_sweep_store` returns the store.

    Returns
    -------
    pandas.DataFrame
        One row per point × controller × metric: ``point``, one column per swept path,
        ``controller``, ``metric``, ``value`` (SI), ``status``, ``reason``.

    Raises
    ------
    InputError
        A bad sweep definition (see :func:`prepare_sweep`); an ``out`` that another
        sweep is writing, or that holds a different sweep (see
        :class:`~reatool.sweep.store.SweepStore`); a bad scheduler address.

    Examples
    --------
    >>> import reatool as rt
    >>> from reatool.study import study_from_dict
    >>> study = study_from_dict({
    ...     "model": "models/sdof_tmd.toml", "hysteresis": False, "nonlinear": False,
    ...     "duration": 10.0, "dt": 0.01,
    ...     "excitation": [{"kind": "wind", "amplitude": 9.75, "frequency": "1 rad/s"}],
    ...     "controller": [{"name": "P", "kind": "proportional", "output": "floor1.disp",
    ...                     "gain": 15}],
    ...     "sweep": [{"path": "controller.P.gain", "values": [5, 15]}]})
    >>> df = rt.run_sweep(study)
    >>> sorted(int(g) for g in df["controller.P.gain"].unique())
    [5, 15]
    """
    keys = dict(out=out, workers=workers, resume=resume, overwrite=overwrite,
                scheduler=scheduler, batch=batch, progress=progress, on_point=on_point)
    if store:
        warnings.warn("run_sweep(..., store=True) is deprecated: run_sweep_store(...) "
                      "returns the store", FutureWarning, stacklevel=2)
        return run_sweep_store(study, **keys)
    return run_sweep_store(study, **keys).dataframe()


def run_sweep_store(study, *, out: str | Path | None = None, workers: int = 1,
                    resume: bool = False, overwrite: bool = False, scheduler: Any = None,
                    batch: str = "auto", progress: bool | ProgressHook | None = None,
                    on_point: Callable[[dict], None] | None = None) -> SweepStore:
    """Run a study's sweep and return its store.

    Parameters
    ----------
    study : str, Path or Study
        A study with ``[[sweep]]`` tables.
    out, workers, resume, overwrite, scheduler, batch, progress, on_point
        As in :func:`run_sweep`.

    Returns
    -------
    SweepStore
        The points' records (and, with ``out``, their files); ``.dataframe()`` is
        :func:`run_sweep`'s table.

    Raises
    ------
    InputError
        As :func:`run_sweep`.
    """
    st = _load(study)
    setup = prepare_sweep(st)
    if held_design(st):
        _check_held(setup, st, batch, scheduler)
    client = None if scheduler is None else dask_client(scheduler)  # before any file
    try:
        db = SweepStore(out, setup.signature(), resume=resume, overwrite=overwrite)
    except BaseException:
        close_client(client)
        raise
    todo = [(i, p) for i, p in enumerate(setup.points) if i not in db.done]
    bar = Progress(len(todo), progress)

    def finish(rec: dict) -> None:
        if db.write(rec):
            bar.update()
            if on_point is not None:
                on_point(rec)

    try:
        if todo:
            if client is not None:
                _run_dask(setup, todo, client[0], finish)
            else:
                _run_local(setup, st, todo, workers, batch, finish)
    finally:
        bar.close()
        db.close()
        close_client(client)
    return db


def _run_local(setup: SweepSetup, st, todo, workers: int, batch: str, finish) -> None:
    batched = [] if batch == "never" else [n for n in setup.controllers
                                           if batchable(setup, st, n)[0]]
    if batched:
        chunk = batch_size(st, max(8, 2 * workers))
        cache: dict = {}
        others = [n for n in setup.controllers if n not in batched]
        for k in range(0, len(todo), chunk):
            items = todo[k:k + chunk]
            res = {n: _batch(setup, st, n, items, workers, cache) for n in batched}
            rest = {}
            if others:
                sub = replace(setup, controllers=others)
                rest = {pid: run_point(sub, pid, params) for pid, params in items}
            for pid, params in items:
                runs, rows, fails = [], [], []
                for n in setup.controllers:
                    if n in res:
                        rj, rr, why = res[n][pid]
                        if rj is not None:
                            runs.append(rj)
                        rows += rr
                        if why:
                            fails.append(why)
                    else:
                        rec = rest[pid]
                        c_rows = [r for r in rec["rows"] if r["controller"] == n]
                        rows += c_rows
                        runs += [r for r in rec["runs"] if r["controller"] == n]
                        fails += [r["reason"] for r in c_rows if r["status"] == "failed"]
                finish(_record(pid, params, runs, rows, list(dict.fromkeys(fails))))
        return
    if workers <= 1:
        for pid, params in todo:
            finish(run_point(setup, pid, params))
        return
    workers = pool_size(st, workers, len(todo))
    run_in_pool(run_point, [(setup, pid, params) for pid, params in todo], workers, finish)


def _run_dask(setup: SweepSetup, todo, client, finish) -> None:
    from distributed import as_completed

    token = _token(setup)
    futs = [client.submit(run_point, setup, pid, params, key=f"reatool-point-{token}-{pid}",
                          pure=False, retries=3) for pid, params in todo]
    for f in as_completed(futs):
        finish(f.result())
