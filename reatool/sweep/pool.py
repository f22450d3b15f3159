"""Worker processes of a sweep: their number, their memory, their lifetime.

A pool of ``--workers`` processes runs one point each at a time; each needs a point's run
(:func:`reatool.simulation.memory.run_memory`) and the interpreter (:data:`WORKER_BYTES`):
:func:`pool_size` refuses a pool that would not fit in the memory available, and
:func:`batch_size` shrinks a batched call's points to what fits.  Workers end with their
parent (:func:`die_with_parent`, the pool's initializer); :func:`run_in_pool` is the one
pool that sweeps and evaluations run their points in.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time

from reatool.resources import available_memory, format_bytes, require_memory
from reatool.simulation.memory import run_memory

__all__ = ["die_with_parent", "run_in_pool", "WORKER_BYTES", "point_bytes", "batch_size",
           "pool_size"]


def die_with_parent(parent: int) -> None:
    """Initializer of a pool worker: end the worker when its parent (the sweep) dies.

    On Linux the kernel sends the worker SIGKILL when the parent exits
    (``prctl(PR_SET_PDEATHSIG)`` through ctypes); elsewhere, or where that fails, a
    daemon thread checks ``os.getppid()`` every second.  Without either, workers whose
    parent was killed would run their points to the end and wait for more.

    Parameters
    ----------
    parent : int
        The parent's pid (as seen before the fork: a parent that died before this call
        is caught too).
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, signal.SIGKILL, 0, 0, 0) == 0:  # 1: PR_SET_PDEATHSIG
                if os.getppid() != parent:
                    os._exit(1)
                return
        except (OSError, AttributeError):  # pragma: no cover - no usable libc
            pass
    threading.Thread(target=_watch_parent, args=(parent,), name="reatool-parent-watch",
                     daemon=True).start()


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(1.0)


WORKER_BYTES = 150 * 2 ** 20
"""Memory of one pool worker besides its run (the interpreter with NumPy and CasADi)."""


def point_bytes(st) -> float:
    """The estimated memory of one point's run (the nominal study's).

    Parameters
    ----------
    st : Study
        The sweep's nominal study (its plant and run options).

    Returns
    -------
    float
        [bytes] (:func:`reatool.simulation.memory.run_memory`).
    """
    return run_memory(st.plant, st.options, nonlinear=st.nonlinear).total


def batch_size(st, chunk: int) -> int:
    """At most ``chunk`` points per mapped call, fewer where their runs would not fit.

    Parameters
    ----------
    st : Study
        The sweep's nominal study.
    chunk : int
        The points asked for per call.

    Returns
    -------
    int
        At least 1; ``chunk`` where the available memory is not known.
    """
    avail = available_memory()
    if avail is None:
        return chunk
    return int(max(1, min(chunk, avail // max(point_bytes(st), 1.0))))


def pool_size(st, workers: int, n_points: int) -> int:
    """Processes of the pool: no more than points; refused where they would not fit.

    Parameters
    ----------
    st : Study
        The sweep's nominal study.
    workers : int
        The processes asked for (``--workers``).
    n_points : int
        The points to run.

    Returns
    -------
    int
        At least 1.

    Raises
    ------
    InputError
        ``workers`` processes, each with a point's run, need more memory than is
        available (keyed ``--workers``).
    """
    workers = max(1, min(workers, n_points))
    each = point_bytes(st) + WORKER_BYTES
    avail = available_memory()
    fit = None if avail is None else int(avail // each)
    require_memory(workers * each, f"running {workers} worker processes (each a point's run, "
                   f"about {format_bytes(each)})", key="--workers",
                   hint=f"use --workers {max(fit or 1, 1)} or fewer", available=avail)
    return workers


def run_in_pool(fn, calls, workers: int, finish) -> None:
    """Run ``fn(*args)`` for each ``args`` of ``calls`` in ``workers`` processes and hand
    each result to ``finish`` as it completes.

    Processes are forked where the platform can (no re-import of the caller's
    ``__main__``: scripts without a main guard work; no start-up import of casadi in
    every worker), else spawned; each ends with its parent (:func:`die_with_parent`).
    An error (or an interrupt) cancels the calls not yet started and is raised.

    Parameters
    ----------
    fn : callable
        A picklable function (a module's top-level function where processes are spawned).
    calls : iterable of tuple
        The argument tuples, one call each.
    workers : int
        Processes.
    finish : callable
        ``finish(result)``, called in this process in the order the calls complete.
    """
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                                initializer=die_with_parent, initargs=(os.getpid(),)) as ex:
        futs = [ex.submit(fn, *args) for args in calls]
        try:
            for f in cf.as_completed(futs):
                finish(f.result())
        except BaseException:
            for f in futs:
                f.cancel()
            raise
