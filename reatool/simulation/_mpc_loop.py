"""MPC in the compiled loop: the ``compiled`` engine of an MPC controller.

The loop of :class:`~reatool.simulation._cloop.CLoop` with the command of every sample
from the controller's OSQP-generated solver
(:func:`~reatool.control.mpc.csolver.write_mpc_solver`) instead of CasADi-generated
code: the MPC step on the measured states, then the loop's limits (CasADi-generated,
as the other controllers').  An MPC run then costs its QP solves, not Python.

The solver keeps its warm starts and step size between samples, so the columns (a
suite's records) run one after another, each from a fresh solver (``init`` before its
first sample): independent runs, as separate runs from rest.  Per sample the C loop
records the solve time, the solver's status (0 the hard-stroke QP's move, 1 the soft
QP's, -1 the fallback) and the MPC's move before the loop's limits; the controller's
statistics are filled from them after each column
(:meth:`~reatool.control.mpc.MPCController.record_run`).

An MPC run on an estimate (``estimator`` and ``sensors``) runs so too: per sample the
sensors' readings (their noise, filters and converter: CasADi-generated code of the
plant's outputs, as the Python loop reads them), then the solver's
``reatool_mpc_read_step`` — the estimator's update, the MPC step on the estimate, the
next estimate — and the limits; the statistics count on the estimate, as in Python.

The embedded OSQP does not polish its solution: the commands agree with the Python
back end's to the solver's tolerance (``eps_abs``, ``eps_rel``), not to round-off.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from reatool.control.mpc.csolver import mpc_of, write_mpc_solver
from reatool.errors import ComputationError
from reatool.numerics import c_compiler, c_source, compiled_path
from reatool.simulation._cloop import (
    FLAGS,
    OWN_KERNEL_STATES,
    CLoop,
    renamed,
    with_pow_products,
)
from reatool.simulation.layout import BLOWUP

__all__ = ["MPCCLoop", "ESTIMATE_FLAGS"]

_PREFIX = "reatool_mpc"
ESTIMATE_FLAGS = (*FLAGS, "-ffp-contract=off")
"""The flags of the compiled loop of an MPC on an estimate: each product and sum rounded
as CasADi's virtual machine and numpy round them (no fused multiply-add), so that the
sensors' readings are the Python loop's to the last bit — the estimator and the MPC, a
controller that is often unstable on its own, would amplify a difference of round-off
(the exported C compiled with these flags gives the run's commands to round-off)."""

_LOCKS: dict[str, threading.Lock] = {}
_LOCKS_LOCK = threading.Lock()


def _lock(path: Path) -> threading.Lock:
    """One lock per library: its solver's state is the library's (threads share it)."""
    with _LOCKS_LOCK:
        return _LOCKS.setdefault(str(path), threading.Lock())


_RECORDS = """
#include <time.h>
static double *reatool_rec_ms = 0, *reatool_rec_u = 0, *reatool_rec_x = 0;
static int *reatool_rec_st = 0, *reatool_rec_it = 0;
static long reatool_rec_k = 0;

/* where the next column's per-sample records go (NULL: none) */
void reatool_mpc_records(double *ms, int *st, double *u, int *it, double *x) {
  reatool_rec_ms = ms; reatool_rec_st = st; reatool_rec_u = u; reatool_rec_it = it;
  reatool_rec_x = x; reatool_rec_k = 0;
}

/* one sample's records: the solve time, status, iterations, move and the state read */
static void reatool_record(const struct timespec *t0, const struct timespec *t1, int st,
                           const double *u, const double *x) {
  int j;
  if (!reatool_rec_ms) return;
  reatool_rec_ms[reatool_rec_k] = 1e3 * (t1->tv_sec - t0->tv_sec)
                                  + 1e-6 * (t1->tv_nsec - t0->tv_nsec);
  reatool_rec_st[reatool_rec_k] = st;
  reatool_rec_it[reatool_rec_k] = reatool_mpc_iterations();
  for (j = 0; j < NU; ++j) reatool_rec_u[reatool_rec_k * NU + j] = u[j];
  for (j = 0; j < NXM; ++j) reatool_rec_x[reatool_rec_k * NXM + j] = x[j];
  ++reatool_rec_k;
}
"""

_GLUE = """
int reatool_control_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,
                         casadi_int *sz_w) {
  int r = reatool_limit_work(sz_arg, sz_res, sz_iw, sz_w);
  if (*sz_arg < 6) *sz_arg = 6;
  if (*sz_res < 2) *sz_res = 2;
  return r;
}

/* (x, w, z, t, p) -> (u, z_next): the MPC move on the measured states, then the limits */
int reatool_control(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                    casadi_real *w, int mem) {
  double u[NU];
  const casadi_real *la[8];
  casadi_real *lr[4];
  struct timespec t0, t1;
  int flag;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  flag = reatool_mpc_step(arg[0], arg[1], 0, u);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  reatool_record(&t0, &t1, flag == 0 ? reatool_mpc_last_status() : -1, u, arg[0]);
  la[0] = u; la[1] = arg[0]; la[2] = arg[4];
  lr[0] = res[0];
  return reatool_limit(la, lr, iw, w, mem);
}
"""

_GLUE_ESTIMATE = """
#include <string.h>

int reatool_control_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,
                         casadi_int *sz_w) {
  casadi_int a, r, i, v;
  int f = reatool_limit_work(sz_arg, sz_res, sz_iw, sz_w);
  if (f) return f;
  f = reatool_read_work(&a, &r, &i, &v);
  if (a > *sz_arg) *sz_arg = a;
  if (r > *sz_res) *sz_res = r;
  if (i > *sz_iw) *sz_iw = i;
  if (v > *sz_w) *sz_w = v;
  if (*sz_arg < 6) *sz_arg = 6;
  if (*sz_res < 2) *sz_res = 2;
  return f;
}

/* (x, w, z, t, p, u_held) -> (u, z_next) with z = [estimate, previous move, sensors]:
   the sensors' readings at the held input (generated code), the estimator's update and
   the MPC move on the estimate (the solver's read_step), then the limits */
int reatool_control(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                    casadi_real *w, int mem) {
  double u[NU], r[NYS], zc[NEC + 1], sn[NSEN + 1], xr[NXM + 1];
  const casadi_real *la[8];
  casadi_real *lr[4];
  struct timespec t0, t1;
  int flag;
  la[0] = arg[0]; la[1] = arg[1]; la[2] = arg[2]; la[3] = arg[5];
  lr[0] = r; lr[1] = sn;
  flag = reatool_read(la, lr, iw, w, mem);
  if (flag) return flag;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  flag = reatool_mpc_read_step(r, arg[2], arg[1], u, zc, xr);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  reatool_record(&t0, &t1, flag == 0 ? reatool_mpc_last_status() : -1, u, xr);
  memcpy(res[1], zc, sizeof(double) * NEC);
  memcpy(res[1] + NEC, sn, sizeof(double) * NSEN);
  la[0] = u; la[1] = arg[0]; la[2] = arg[4];
  lr[0] = res[0];
  return reatool_limit(la, lr, iw, w, mem);
}
"""


class MPCCLoop(CLoop):
    """The compiled loop of an MPC controller.

    Parameters
    ----------
    matrix_loop : MatrixLoop
        The loop's matrix form (its ``control`` is not used).
    limit : casadi.Function
        ``(x, u, p) -> u_limited``: the loop's limits on a command.
    controller : MPCController or OutputFeedback
        Designed; its solver runs as C (an MPC run on an estimate: the estimator's
        update too, :func:`~reatool.control.mpc.csolver.mpc_of`).
    plant : Plant, optional
        The loop's plant: needed by an MPC run on an estimate (its sensors read the
        plant's outputs).
    p : array_like, optional
        The loop's parameter values (default ``plant.p0``).
    """

    def __init__(self, matrix_loop, limit: ca.Function, controller, plant=None, p=None):
        super().__init__(matrix_loop, limit)
        self.controller = controller
        mpc = mpc_of(controller)
        if mpc is None:
            raise ValueError(f"controller {getattr(controller, 'name', '?')!r} is not an MPC")
        self.mpc = mpc
        self.estimates = mpc is not controller
        if self.estimates and plant is None:
            raise ValueError("an MPC on an estimate needs the loop's plant (its sensors)")
        self.plant = plant
        self.p = None if plant is None else np.asarray(plant.p0 if p is None else p, float)
        self._dir = Path(tempfile.mkdtemp(prefix="reatool-mpc-"))

    def reading(self) -> ca.Function:
        r"""The sensors' readings of an MPC on an estimate: ``(x, w, z, u_held) -> (r,
        s_next)`` with the plant's full state ``x``, the controller state
        :math:`z = [\hat x, u_{k-1}, s]` (:math:`s` the sensors' states), the input the
        actuator holds ``u_held`` (the delay line's newest entry: :math:`u_{k-1}` after
        the run's limits) and the loop's parameters — what the Python loop's
        :meth:`~reatool.control.estimator.OutputFeedback.law` reads.

        Returns
        -------
        casadi.Function
            ``reatool_read``.
        """
        c, pl = self.controller, self.plant
        assert pl is not None and self.p is not None  # __init__: an estimate needs them
        d, sa = c.parts()
        ne, nu, ns = d.model.A.shape[0], c.n_input, sa.n_state
        x = ca.SX.sym("x", pl.n_x)
        w = ca.SX.sym("w", pl.n_w)
        z = ca.SX.sym("z", c.n_state)
        uh = ca.SX.sym("u_held", pl.n_u)
        up, s = z[ne:ne + nu], z[ne + nu:ne + nu + ns]
        y = sa.measurement_function(pl)(x, uh, w, ca.DM(self.p))
        r, s1 = sa.read(x[:pl.n_measured], up, w, s, y)
        return ca.Function("reatool_read", [x, w, z, uh],
                           [ca.densify(ca.vec(ca.SX(r))), ca.densify(ca.vec(ca.SX(s1)))])

    def __del__(self):
        shutil.rmtree(getattr(self, "_dir", ""), ignore_errors=True)

    @cached_property
    def solver(self):
        """The generated solver's files (:class:`~reatool.control.mpc.csolver.MPCSolverC`)."""
        return write_mpc_solver(self.controller, self._dir, _PREFIX)

    @cached_property
    def source(self) -> str:
        """The loop's C source: sizes, the limits' generated code, the glue, the loop (the
        solver's files are compiled with it)."""
        ml, mats, lay = self.ml, self.ml.mats, self.ml.layout
        cg = ca.CodeGenerator("reatool_loop.c", {"with_header": False})
        cg.add(renamed(self.control, "reatool_limit"))
        rate = mats.rate if mats.kind == "rk4" else None
        n_h = mats.n_h if rate is not None else 0
        if rate is not None:  # the Bouc–Wen rows of the RK4 step, as the other loop's
            cg.add(renamed(rate, "reatool_rate"))
        pb = self.mpc.problem
        assert pb is not None  # designed (mpc_solver_support)
        extra = {"NXM": pb.n_x}
        if self.estimates:
            d, sa = self.controller.parts()
            cg.add(self.reading())
            ne = d.model.A.shape[0] + self.controller.n_input
            extra.update({"NYS": len(self.controller.sensors), "NEC": ne,
                          "NSEN": sa.n_state})
            if self.mpc.n_state or self.controller.n_state != ne + sa.n_state:
                raise ComputationError("the compiled MPC loop on an estimate takes an MPC "
                                       "without a state of its own")
        n_forms = 0 if mats.flows is None else len(mats.flows.upper)
        defs = {
            "NX": mats.n_x, "NU": mats.n_u, "NW": mats.n_w, "NZC": lay.n_z, "NB": lay.n_buf,
            "NSUB": lay.n_sub, "NZ": mats.n_x + mats.n_u + mats.n_w,
            "NFORM": n_forms if mats.kind == "rk4" else 0,
            "NFORM_": n_forms if mats.kind == "rk4" else 0,
            "NH": n_h, "NU0": mats.nu0, "EXACT": int(mats.kind == "exact"),
            "OWNK": OWN_KERNEL_STATES, "NSTEPS": mats.substeps, "DT": repr(float(mats.dt)),
            "BLOWUP_": repr(BLOWUP), **extra,
        }
        head = "#define _POSIX_C_SOURCE 199309L\n"
        head += "".join(f"#define {k} {v}\n" for k, v in defs.items())
        offs = ", ".join(str(o) for o in ml.offsets)
        head += f"static const int OFFSETS[{len(ml.offsets)}] = {{{offs}}};\n"
        head += (f"int {_PREFIX}_init(double *z);\nint {_PREFIX}_last_status(void);\n"
                 f"int {_PREFIX}_iterations(void);\n"
                 f"int {_PREFIX}_step(const double *x, const double *d, double *z, "
                 "double *u);\n")
        if self.estimates:
            head += (f"int {_PREFIX}_read_step(const double *r, const double *zc, "
                     "const double *d, double *u, double *zc_next, double *x_used);\n")
        glue = _GLUE_ESTIMATE if self.estimates else _GLUE
        body = cg.dump()
        if n_h:  # the Bouc–Wen exponents as products, as the other controllers' loop
            body = with_pow_products(body)
        return head + body + _RECORDS + glue + c_source("cloop.c")

    @property
    def flags(self) -> tuple[str, ...]:
        """The compiler's flags: the compiled loop's; on an estimate, without contracting
        products and sums into fused operations (:data:`ESTIMATE_FLAGS`)."""
        return ESTIMATE_FLAGS if self.estimates else FLAGS

    def _key(self) -> str:
        parts = [self.source] + [Path(s).read_text(errors="replace")
                                 for s in self.solver.sources]
        return "\n".join(parts)

    def cached(self) -> bool:
        """Whether the library is compiled already (in the cache)."""
        return compiled_path(self._key(), self.flags).exists()

    @cached_property
    def library(self) -> ctypes.CDLL:
        """The compiled library: the loop and the solver (compiled now where it is not
        cached, under a hash of every source)."""
        key = self._key()
        target = compiled_path(key, self.flags)
        if not target.exists():
            _compile(self.source, self.solver, target, self.flags)
        lib = ctypes.CDLL(str(target))
        self._lock = _lock(target)
        lib.run.restype = ctypes.c_int
        lib.run.argtypes = [ctypes.c_int] * 6 + [ctypes.c_void_p] * 33
        lib.reatool_mpc_init.restype = ctypes.c_int
        lib.reatool_mpc_init.argtypes = [ctypes.c_void_p]
        lib.reatool_mpc_records.restype = None
        lib.reatool_mpc_records.argtypes = [ctypes.c_void_p] * 5
        return lib

    def core(self, W3, state, times, N, X, U, flows, Zs, Bs, active, n_samples=None):
        """:meth:`CLoop.core` column after column, each from a fresh solver; the
        controller's statistics are filled after each column."""
        lib = self.library
        c = state[0].shape[0]
        ns = [N] * c if n_samples is None else [min(int(n), N) for n in n_samples]
        n_meas, m = int(self.mpc.problem.n_x), self.ml.mats.n_u
        done = np.zeros(c, int)
        finals = []

        def part(a, sl):
            return None if a is None else a[sl]

        with self._lock:
            for b in range(c):
                ms, u0, xs = np.zeros(N), np.zeros((N, m)), np.zeros((N, n_meas))
                st, its = np.zeros(N, np.int32), np.zeros(N, np.int32)
                lib.reatool_mpc_init(None)
                lib.reatool_mpc_records(ms.ctypes.data, st.ctypes.data, u0.ctypes.data,
                                        its.ctypes.data, xs.ctypes.data)
                sl = slice(b, b + 1)
                init = [np.ascontiguousarray(s[sl]) for s in state]
                try:
                    d, f = super().core(W3[sl], init, times, N, X[sl], U[sl], part(flows, sl),
                                        part(Zs, sl), part(Bs, sl), active, [ns[b]])
                finally:
                    lib.reatool_mpc_records(None, None, None, None, None)
                k = done[b] = int(d[0])
                finals.append(f[0])
                # the states the MPC read: measured, or the estimate
                self.mpc.record_run(xs[:k], u0[:k], ms[:k], st[:k], its[:k])
        return done, finals


def _compile(source: str, solver, target: Path, flags: tuple[str, ...]) -> None:
    """Compile the loop's source with the solver's files into ``target`` (atomically)."""
    cc = c_compiler()
    if cc is None or os.environ.get("REATOOL_NO_JIT"):
        raise ComputationError("no C compiler to compile with (install gcc, or run "
                               "uncompiled)")
    with tempfile.TemporaryDirectory(prefix="reatool-jit-") as tmp:
        src = Path(tmp) / "reatool_mpc_loop.c"
        src.write_text(source)
        lib = Path(tmp) / "reatool_mpc_loop.so"
        incs = [f"-I{d}" for d in solver.include_dirs]
        cmd = [cc, *flags, "-fPIC", "-shared", *incs, str(src),
               *[str(s) for s in solver.sources], "-o", str(lib), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
        if res.returncode != 0:
            raise ComputationError(f"the C compiler failed: {res.stderr.strip()[:500]}")
        tag = hashlib.sha256(os.urandom(8)).hexdigest()[:8]
        part = target.parent / f".part-{tag}.so"
        shutil.copyfile(lib, part)
        os.replace(part, target)
