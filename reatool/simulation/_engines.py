"""The engines a closed loop runs on, behind one protocol.

Every engine takes columns — per column the excitations acting together, the run state
it starts from and the samples it runs — and returns per column its records
(:class:`~reatool.simulation._matrix_loop.ColumnRun`): the states, outputs, inputs and energy
flows of every step and the run state after its last sample.  The loop
(:class:`~reatool.simulation.closed_loop.ClosedLoop`) turns those into results in one
place (:meth:`~reatool.simulation.closed_loop.ClosedLoop.result_from_records`: times,
energies, the divergence check), whatever the engine.

Engines (``Result.info["engine"]``, :data:`ENGINES`):

``vm``
    CasADi's virtual machine: for a symbolic controller the whole run as one Function
    (accumulated over the samples, :meth:`ClosedLoop.function`); for a controller
    evaluated from Python (MPC, callables) a loop over the samples that calls the
    plant's sample Function.
``jit``
    The whole-run Function compiled by the system C compiler.
``blas``
    The loop with the plant part in matrix form, many columns at once, the products by
    numpy/BLAS (:class:`~reatool.simulation._matrix_loop.MatrixLoop`).
``compiled``
    That loop as C with the controller's generated code
    (:class:`~reatool.simulation._cloop.CLoop`); for an MPC, with its OSQP-generated
    solver (:class:`~reatool.simulation._mpc_loop.MPCCLoop`).
``modal``
    A linear loop under an affine command stepped mode by mode
    (:class:`~reatool.simulation._modal.ModalLoop`); with an estimator's state, the
    plant and the estimate as one linear system, the sensors' noise an input sequence
    (:class:`~reatool.simulation._modal.StateLaw`).

The gain-set batch (:class:`~reatool.simulation._batch.GainSetEngine`, ``batch``)
implements the protocol with columns that are gain sets instead of excitations, and
per column metrics instead of records (it keeps no histories).

``engine="auto"`` takes, among the engines the loop admits (:func:`candidates`), the one
with the least estimated time (:meth:`Engine.cost`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from reatool.control.mpc.csolver import mpc_solver_support
from reatool.errors import InputError
from reatool.numerics import compiler_available, evaluate_into_arrays
from reatool.simulation._matrix_loop import EXPAND_STATES, ColumnRun
from reatool.simulation._modal import MAX_CONDITION
from reatool.simulation.disturbance import step_data
from reatool.simulation.layout import BLOWUP

__all__ = ["ENGINES", "MODAL_STATES", "Engine", "candidates", "choose"]

ENGINES = ("vm", "jit", "blas", "compiled", "modal")
"""The engines a run may take (``engine=``, with ``"auto"``; ``Result.info["engine"]``)."""

MODAL_STATES = EXPAND_STATES
"""Above this many states ``auto`` may choose the ``modal`` engine (below, the stepping
engines give the symbolic graph's bits: :data:`~reatool.simulation._matrix_loop.EXPAND_STATES`)."""

_OLD_PATHS = ("symbolic", "stepping")
"""The former ``path`` values that are not engine names (``auto``, ``compiled`` and
``modal`` are both)."""


class Engine:
    """One way of running a closed loop's columns.

    Parameters
    ----------
    loop : ClosedLoop
        The loop whose pieces (matrices, Functions, layout) the engine runs.
    """

    name = "vm"
    """The engine's name (one of :data:`ENGINES`)."""

    def __init__(self, loop):
        self.loop = loop

    def available(self) -> bool:
        """Whether the engine can run the loop after all (the part of its admissibility
        that costs a computation: the modal engine's affine law and eigenvectors)."""
        return True

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        """Estimated seconds per column of a run.

        Parameters
        ----------
        calls : int
            Calls of the loop that share a compile (a sweep's points).
        columns : int
            Columns run in one call (a record suite).

        Returns
        -------
        float
        """
        raise NotImplementedError

    def run_columns(self, inputs: Sequence[Sequence], initial: np.ndarray,
                    n_samples: Sequence[int], actuator_params: np.ndarray | None = None
                    ) -> list[ColumnRun]:
        """Run columns.

        Parameters
        ----------
        inputs : sequence of sequences
            Per column its data: the excitations acting together (the gain-set
            engine: a gain set).
        initial : numpy.ndarray, shape (columns, layout.size)
            Per column the run state at its first sample.
        n_samples : sequence of int
            Per column the samples to run (at most the loop's).
        actuator_params : numpy.ndarray, optional
            The actuator model's parameters (default its own).

        Returns
        -------
        list of ColumnRun
            In column order; a diverged column ends after the sample where it diverged
            (the whole-run Function: at the end).
        """
        raise NotImplementedError


# --- estimates ----------------------------------------------------------------------------
# The constants were measured on a 2-core Xeon (benchmarks/results/scale.txt): the
# symbolic graph costs ~30 µs per step to build, the stepping loop ~10 µs of Python per
# sample and ~5 µs per step, an RK4 step in Python ~150 µs; products run at ~1 ns per
# entry (BLAS), ~2 ns in CasADi's virtual machine, ~0.5 ns compiled; the modal engine's
# eigenvectors ~5 ns n³, its steps ~3 µs each for all columns and ~4 ns per mode and
# column.

def _sizes(loop) -> tuple[int, int, int]:
    n = loop.layout.n_x
    return n, loop.N, loop.N * loop.n_sub


class SymbolicEngine(Engine):
    """``vm``: the whole run as one CasADi Function (:meth:`ClosedLoop.function`)."""

    name = "vm"
    compile = False

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        mats = self.loop.matrices
        n, _, S = _sizes(self.loop)
        if mats is not None and mats.kind == "rk4":
            return 0.03 + S * (30e-6 + mats.substeps * 4 * 8e-9 * n * n)
        return 0.03 + S * (30e-6 + 2e-9 * n * n)

    def run_columns(self, inputs, initial, n_samples, actuator_params=None):
        loop = self.loop
        pa = loop.actuator.params() if actuator_params is None else actuator_params
        out = []
        for ex, init, n in zip(inputs, initial, n_samples, strict=True):
            F = loop.function(loop.data(ex), compile=self.compile, initial=init)
            A, O = evaluate_into_arrays(F, [loop.p, pa])
            final = A[:, n - 1].copy()  # the run state after the last sample asked for
            del A
            out.append(ColumnRun(loop.layout.unpack(O[:, :n]), final, int(n)))
        return out


class JitEngine(SymbolicEngine):
    """``jit``: :class:`SymbolicEngine` compiled with the system C compiler."""

    name = "jit"
    compile = True

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        n, _, S = _sizes(self.loop)
        return 0.03 + S * (30e-6 + 0.5e-9 * n * n) + 2.0 / max(1, calls)


class SteppingEngine(Engine):
    """``vm`` for a controller evaluated from Python: a loop over the samples that calls
    the plant's sample Function (:attr:`ClosedLoop.plant_sample`)."""

    name = "vm"

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        _, N, S = _sizes(self.loop)
        return N * 10e-6 + S * 150e-6

    def run_columns(self, inputs, initial, n_samples, actuator_params=None):
        return [self.column(self.loop.data(ex), init, int(n), actuator_params)
                for ex, init, n in zip(inputs, initial, n_samples, strict=True)]

    def column(self, W: np.ndarray, init: np.ndarray, n: int,
               actuator_params: np.ndarray | None = None) -> ColumnRun:
        """One column from its disturbance data ``W``
        (:meth:`ClosedLoop.data`); the loop stops after a sample whose state diverged."""
        loop = self.loop
        c, nu, lay = loop.controller, loop.plant.n_u, loop.layout
        law = loop.law_function(held=True) if c.symbolic else None
        b = lay.split(init)
        x, z, buf, E, a = (np.array(b[k], float) for k in ("x", "z", "buf", "E", "a"))
        pa = loop.actuator.params() if actuator_params is None else actuator_params
        times = loop.times()
        outs = []
        for k in range(n):
            u, zn = loop.command(law, x, W[:loop.plant.n_w, k], z, times[k], buf[:nu])
            buf = np.concatenate([u, buf[:buf.size - nu]])
            x1, E1, a1, rec = loop.plant_sample(x, buf, W[:, k], loop.p, E, a, pa)
            outs.append(np.array(rec).ravel())
            x, z, E, a = (np.array(v).ravel() for v in (x1, zn, E1, a1))
            if not np.all(np.isfinite(x)) or np.abs(x).max() > BLOWUP:
                break
        O = np.array(outs).T
        return ColumnRun(lay.unpack(O), lay.pack(x, z, buf, E, a), len(outs))


class BlasEngine(Engine):
    """``blas``: the matrix-form loop, many columns at once (:attr:`ClosedLoop.
    matrix_loop`)."""

    name = "blas"

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        mats = self.loop.matrices
        n, N, S = _sizes(self.loop)
        if mats.kind == "exact":
            return N * 10e-6 + S * (5e-6 + 1e-9 * n * n)
        nnz = mats.A0.nnz + n
        # a drive rule: one mapped call of it per stage (and one for the step's record)
        drive = 0.0 if mats.drive is None else 5 * 20e-6
        return N * 10e-6 + S * mats.substeps * (150e-6 + drive + 4e-9 * nnz)

    def core(self):
        """The loop's core (None: :meth:`MatrixLoop.core_blas`)."""
        return None

    def run_columns(self, inputs, initial, n_samples, actuator_params=None):
        loop = self.loop
        W3, active = step_data(inputs, loop.plant, loop.options, loop.t0, max(n_samples))
        return loop.matrix_loop.run(W3, initial, loop.times(), n_samples, self.core(),
                                    active)


class CompiledEngine(BlasEngine):
    """``compiled``: the matrix-form loop as C (:attr:`ClosedLoop.c_loop`)."""

    name = "compiled"

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        # the compile counted whether or not it is cached: the engine, and so the last
        # bits of the numbers, never depend on the cache's state; one compile serves
        # every column of every call (the estimate is per column)
        mats = self.loop.matrices
        n, N, S = _sizes(self.loop)
        if mats.kind == "exact":
            run_c = N * 0.3e-6 + S * (0.1e-6 + 0.5e-9 * n * n)
        else:
            nnz = mats.A0.nnz + n
            drive = 0.0 if mats.drive is None else 0.1e-6 + 1e-9 * mats.n_u * n
            run_c = N * 0.3e-6 + S * mats.substeps * 4 * (0.2e-6 + drive + 1e-9 * nnz)
        return run_c + 0.4 / max(1, calls * columns)

    def core(self):
        return self.loop.c_loop.core


class MPCCompiledEngine(BlasEngine):
    """``compiled`` for an MPC controller: the compiled loop with the controller's
    OSQP-generated solver (:attr:`ClosedLoop.mpc_c_loop`), a suite's records as columns
    run one after another, each from a fresh solver."""

    name = "compiled"

    @staticmethod
    def admits(loop) -> bool:
        """Whether a loop can run so: a C compiler, a designed MPC whose solver has a C
        form (:func:`~reatool.control.mpc.csolver.mpc_solver_support`) and a plant part
        in matrix form (linear, or RK4 with Bouc–Wen rows)."""
        mats = loop.matrices
        return (compiler_available() and mats is not None
                and mpc_solver_support(loop.controller) is None)

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        n, N, S = _sizes(self.loop)
        return N * 0.1e-3 + S * (0.1e-6 + 0.5e-9 * n * n) + 5.0 / max(1, calls * columns)

    def core(self):
        return self.loop.mpc_c_loop.core


class ModalEngine(Engine):
    """``modal``: the loop in modal coordinates (:attr:`ClosedLoop.modal_loop`)."""

    name = "modal"

    def available(self) -> bool:
        return self.loop.modal_loop is not None

    def cost(self, calls: int = 1, columns: int = 1) -> float:
        # the set-up (eigenvectors) is this loop's: parameter groups and sweep points
        # each pay their own, only the columns of one call share it
        n, _, S = _sizes(self.loop)
        columns = max(1, columns)
        nz = self.loop.layout.n_z
        if nz:  # the controller's state steps in the modes too; its free part (the
            # noise) is stepped beforehand in CasADi's virtual machine, ~1 µs a sample
            n += nz
            return ((0.01 + 5e-9 * n ** 3) / columns + 1e-3 / columns + 1e-4
                    + S * (3e-6 + 1e-6 + 4e-9 * n))
        return ((0.01 + 5e-9 * n ** 3) / columns + (1e-3 + S * 3e-6) / columns + 1e-4
                + S * 4e-9 * n)

    def run_columns(self, inputs, initial, n_samples, actuator_params=None):
        loop = self.loop
        W3, active = step_data(inputs, loop.plant, loop.options, loop.t0, max(n_samples))
        return loop.modal_loop.run(W3, initial, n_samples, active, loop.times())


# --- the choice ---------------------------------------------------------------------------

def candidates(loop, compile: bool = False) -> list[Engine]:
    """The engines ``auto`` chooses among for a loop.

    A symbolic controller whose loop has a matrix form: ``vm``, ``blas``, ``compiled``
    (with a C compiler) and ``modal`` (above :data:`MODAL_STATES` states where the
    loop's structure admits it) — with ``compile`` only ``compiled``.  A ``cvodes`` run:
    ``vm`` only (CasADi's integrator is neither compiled nor in matrix form).  Without a matrix
    form ``vm`` (``jit`` with ``compile``).  An MPC whose solver has a C form on a
    plant part in matrix form (linear or Bouc–Wen): ``compiled``.  Another controller evaluated from
    Python: ``blas`` with a matrix form, else ``vm``.

    Parameters
    ----------
    loop : ClosedLoop
    compile : bool
        Ask for a compiled engine.

    Returns
    -------
    list of Engine
    """
    mats = loop.matrices
    if loop.options.method == "cvodes":  # an integrator: CasADi's virtual machine only
        return [SymbolicEngine(loop) if loop.controller.symbolic else SteppingEngine(loop)]
    if not loop.controller.symbolic:
        if MPCCompiledEngine.admits(loop):  # the QP solves in C: far less than Python's
            return [MPCCompiledEngine(loop)]
        return [BlasEngine(loop) if mats is not None else SteppingEngine(loop)]
    if mats is None:
        return [JitEngine(loop) if compile else SymbolicEngine(loop)]
    if compile and compiler_available():
        return [CompiledEngine(loop)]
    out: list[Engine] = [SymbolicEngine(loop), BlasEngine(loop)]
    if loop.layout.n_x > MODAL_STATES and loop.modal_possible:
        out.append(ModalEngine(loop))
    if compiler_available():
        out.append(CompiledEngine(loop))
    return out


def named(loop, engine: str) -> Engine:
    """The engine called ``engine`` (one of :data:`ENGINES`) for a loop.

    Raises
    ------
    ValueError
        The loop cannot run on it (why, and what it needs): an InputError (key
        ``engine``) where the loop's structure refuses the engine (no matrix form, no
        modal form), so that the command line reports it on one line.
    InputError
        A ``cvodes`` run on another engine than ``vm``.
    """
    c = loop.controller
    if engine == "vm":
        return SymbolicEngine(loop) if c.symbolic else SteppingEngine(loop)
    if loop.options.method == "cvodes" and engine in ENGINES:
        raise InputError(f"method = \"cvodes\" runs on the vm engine only, not {engine} "
                         "(its integrator is neither compiled nor in matrix form)",
                         key="engine")
    if engine == "compiled" and not c.symbolic:
        if MPCCompiledEngine.admits(loop):
            return MPCCompiledEngine(loop)
        why = mpc_solver_support(c)
        if why not in (None, "not an MPC controller"):
            raise ValueError(f"MPC controller {c.name!r} cannot run compiled: {why}")
    if engine in ("jit", "compiled") and not c.symbolic:
        raise ValueError(f"controller {c.name!r} is not symbolic")
    if engine == "jit":
        return JitEngine(loop)
    if engine in ("blas", "compiled") and loop.matrices is None:
        raise InputError(f"the {engine} engine needs a plant part in matrix form (an ideal "
                         "actuator, a linear or Bouc–Wen plant)", key="engine")
    if engine == "blas":
        return BlasEngine(loop)
    if engine == "compiled":
        return CompiledEngine(loop)
    if engine != "modal":
        raise ValueError(f"engine must be one of auto, {', '.join(ENGINES)}, got {engine!r}")
    if not c.symbolic or loop.modal_loop is None:
        who = f"controller {c.name!r} (kind {c.kind})"
        if not c.symbolic:
            why = "its law is not written in CasADi"
        elif not loop.modal_possible:
            why = ("its loop is not one linear sampled system here (the modal engine needs a "
                   "plant stepped exactly, an ideal actuator, one step per sample, no delay)")
        else:
            why = ("its command is not affine in the state and disturbance (a limit, a "
                   "switch, a converter; a controller state must step linearly or on its own "
                   "as a noise generator), or its modes are not conditioned within "
                   f"{MAX_CONDITION:g} even in block form")
        raise InputError(f"the modal engine cannot run {who}: {why}", key="engine")
    return ModalEngine(loop)


def _from_path(loop, path: str, compile: bool) -> Engine:
    """The engine of a former ``path`` value (``symbolic``, ``stepping``)."""
    c = loop.controller
    if loop.options.method == "cvodes" and (path == "stepping" or c.symbolic):
        return SymbolicEngine(loop) if c.symbolic else SteppingEngine(loop)
    if path == "symbolic":
        if not c.symbolic:
            raise ValueError(f"controller {c.name!r} is not symbolic")
        return JitEngine(loop) if compile else SymbolicEngine(loop)
    return BlasEngine(loop) if loop.matrices is not None else SteppingEngine(loop)


def engine_name(engine: str | None, path: str | None, stacklevel: int = 3) -> str:
    """The engine name of a call's ``engine`` and its deprecated ``path`` (former values
    kept: ``symbolic``, ``stepping``; a warning says what to write instead).

    Parameters
    ----------
    engine : str or None
        ``"auto"`` or one of :data:`ENGINES` (or a former path value).
    path : str or None
        The deprecated keyword.
    stacklevel : int
        Of the warning (the caller's caller by default).

    Returns
    -------
    str
        ``"auto"``, an engine name, or ``"symbolic"``/``"stepping"`` for
        :func:`choose` to map.
    """
    if path is not None:
        if engine not in (None, "auto") and engine != path:
            raise ValueError(f"give engine= ({engine!r}) or the former path= ({path!r}), "
                             "not both")
        warnings.warn("path= is deprecated: use engine= ('auto', 'vm', 'jit', 'blas', "
                      "'compiled', 'modal')", DeprecationWarning, stacklevel=stacklevel)
        engine = path
    elif engine in _OLD_PATHS:
        warnings.warn(f"engine {engine!r} is a former path value: use 'vm' (symbolic), "
                      "'blas' or 'auto'", DeprecationWarning, stacklevel=stacklevel)
    engine = "auto" if engine is None else engine
    if engine not in ("auto", *ENGINES, *_OLD_PATHS):
        raise ValueError(f"engine must be one of auto, {', '.join(ENGINES)}, got {engine!r}")
    return engine


def choose(loop, engine: str = "auto", compile: bool = False, calls: int = 1,
           columns: int = 1) -> Engine:
    """The engine a run of a loop takes.

    Parameters
    ----------
    loop : ClosedLoop
    engine : str
        ``"auto"`` (the least :meth:`Engine.cost` of :func:`candidates` that is
        :meth:`~Engine.available`), one of :data:`ENGINES`, or a former path value
        (``"symbolic"``, ``"stepping"``; see :func:`engine_name`).
    compile : bool
        ``auto``: take a compiled engine (``compiled``, or ``jit`` without a matrix
        form); with ``"symbolic"``: ``jit``.
    calls, columns : int
        See :meth:`Engine.cost`.

    Returns
    -------
    Engine

    Raises
    ------
    ValueError
        An engine the loop cannot run on.
    """
    if engine in _OLD_PATHS:
        return _from_path(loop, engine, compile)
    if engine != "auto":
        return named(loop, engine)
    ranked = sorted(candidates(loop, compile), key=lambda e: e.cost(calls, columns))
    return next(e for e in ranked if e.available())
