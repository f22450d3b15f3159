"""An MPC controller as standalone C: the condensed QP through OSQP's code generation.

:func:`write_mpc_c` writes, for a designed :class:`~reatool.control.mpc.MPCController`,

- ``DIR/NAME_osqp/``: OSQP's embedded solver (``osqp.OSQP.codegen``, osqp >= 1.0, mode
  "matrices": adaptive rho) with one workspace for the QP with a hard stroke limit
  (``NAME_hard_workspace.c``) and, with a stroke limit, one for the soft QP
  (``NAME_soft_workspace.c``);
- ``DIR/NAME.c`` and ``DIR/NAME.h``: the same entry points as every exported controller
  (:mod:`reatool.export.ccode`), ``NAME_init(z)`` and ``NAME_step(x, d, z, u)``.

One ``NAME_step`` is one MPC step of the Python back end
(:class:`~reatool.control.mpc.osqp_backend.OSQPMPC`): the measured state enters the
QP's linear term (``q = qx x``) and the stroke rows' bounds; the move bounds come from
the force limit and, for a power limit or generation only, from the previous solution's
predicted conjugate velocity (successive linearisation, ``sl_iterations`` times); the
hard-stroke QP is solved first and the soft one only when it is infeasible or stops at
its iteration limit; each warm-starts from its own previous solution shifted by one
sample; the solution is clipped to the exact first-move bounds.  When no QP is solved
the fallback is as in Python: the discrete LQR move clipped to the first-move bounds
(``fallback = "lqr"``) or zero (``"passive"``); ``NAME_step`` then returns 1 (0 when the
move is the QP's).  ``NAME_init`` forgets the previous solution (warm starts) and
restores the solvers' initial step size rho (adaptive rho changes it during a run).

The embedded OSQP does not polish its solution, so the commands agree with the Python
controller's to the solver's tolerance (``eps_abs``, ``eps_rel``), not to round-off.

Not exported (an :class:`~reatool.errors.InputError` says so): an energy store
(``storage``: it changes the QP's matrix every step) and ``preview = true`` (the
future disturbance is not known to ``NAME_step``; ``preview = "hold"`` holds ``d``).
"""

from __future__ import annotations

import shutil
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from reatool.control.base import plant_and_controller
from reatool.control.mpc.osqp_backend import OSQPMPC
from reatool.errors import InputError
from reatool.export.ccode import (
    CExport,
    c_comment,
    c_identifier,
    c_literal,
    c_string,
    check_not_other,
    header_guard,
    header_lines,
)
from reatool.files import atomic_write_text

__all__ = ["write_mpc_c", "osqp_version", "OSQP_MIN"]

OSQP_MIN = (1, 0)
"""The oldest osqp whose code generation this module uses."""


def osqp_version() -> tuple[int, ...] | None:
    """The installed osqp's version as a tuple (None when it is not installed)."""
    try:
        text = version("osqp")
    except PackageNotFoundError:
        return None
    parts = []
    for p in text.split(".")[:3]:
        digits = "".join(ch for ch in p if ch.isdigit())
        parts.append(int(digits or 0))
    return tuple(parts)


def _check_exportable(c, options) -> None:
    key = f"controller.{c.name}"
    v = osqp_version()
    if v is None or v[:2] < OSQP_MIN:
        found = "not installed" if v is None else ".".join(map(str, v))
        raise InputError(f"the C export of MPC needs osqp >= 1.0 (its code generation); "
                         f"osqp is {found}: pip install 'osqp>=1.0'", key=key)
    if c.storage is not None:
        raise InputError("an MPC with an energy store (storage) changes its QP's matrix "
                         "every step; its C export is not supported", key=f"{key}.storage")
    if c.preview is True:
        raise InputError("preview = true needs the future disturbance, which NAME_step "
                         "does not get; export with preview = false (or \"hold\")",
                         key=f"{key}.preview")
    if options is not None and options.power_limit is not None:
        raise InputError("a run-level power_limit on an MPC is not exported; give the "
                         "MPC its own power_limit", key="power_limit")


def _arr(ctype: str, var: str, values) -> str:
    vals = np.asarray(values, float).ravel()
    if vals.size == 0:
        return f"static const {ctype} {var}[1] = {{0}};"
    body = ",".join(c_literal(v) for v in vals)
    return f"static const {ctype} {var}[{vals.size}] = {{{body}}};"


def _int_arr(var: str, values) -> str:
    vals = [int(v) for v in values] or [0]
    return f"static const int {var}[{len(vals)}] = {{{', '.join(map(str, vals))}}};"


def _qp_c(name: str, tag: str, lay: dict, m: int, ns: int) -> list[str]:
    """Constants and state of one QP (hard or soft)."""
    q, lo, hi = (np.asarray(lay[k], float) for k in ("q", "l", "u"))
    inf = 1e30  # OSQP_INFTY: what the Python interface clips to
    lo, hi = np.maximum(lo, -inf), np.minimum(hi, inf)
    nv, nc = q.size, lo.size
    pre = f"{name}_{tag}"
    sl = lay["stroke_lo"]
    sh = lay["stroke_hi"]
    blocks = [v for b in lay["row_blocks"] for v in b]
    out = [f"/* the {tag} QP: {nv} variables, {nc} constraint rows */",
           _arr("double", f"{pre}_q0", q), _arr("double", f"{pre}_l0", lo),
           _arr("double", f"{pre}_u0", hi),
           f"static double {pre}_q[{nv}], {pre}_l[{nc}], {pre}_u[{nc}];",
           f"static double {pre}_zp[{nv}], {pre}_yp[{nc}];",
           _int_arr(f"{pre}_blocks", blocks),
           f"static {name}_qp {pre} = {{&{pre}_solver, {nv}, {nc}, {lay['ne']}, "
           f"{-1 if sl is None else sl.start}, {-1 if sh is None else sh.start}, "
           f"{pre}_q0, {pre}_l0, {pre}_u0, {pre}_q, {pre}_l, {pre}_u, {pre}_zp, {pre}_yp, "
           f"{pre}_blocks, {len(lay['row_blocks'])}, 0, 0}};"]
    return out


_QP_CODE = r"""
typedef struct {
  OSQPSolver *s;
  int nv, nc, ne, s_lo, s_hi;
  const double *q0, *l0, *u0;
  double *q, *l, *u, *zp, *yp;
  const int *blocks;
  int nblocks, warm, ready;
} @_qp;

static void @_mv(const double *M, int r, int c, const double *v, double *out, int add) {
  int i, j;
  for (i = 0; i < r; ++i) {
    double s = add ? out[i] : 0.0;
    const double *row = M + (long)i * c;
    for (j = 0; j < c; ++j) s += row[j] * v[j];
    out[i] = s;
  }
}

static double @_clip(double v, double lo, double hi) {
  return v < lo ? lo : (v > hi ? hi : v);
}

static double @_inf(double v) {  /* what the Python interface does: clip to OSQP_INFTY */
  return v > OSQP_INFTY ? OSQP_INFTY : (v < -OSQP_INFTY ? -OSQP_INFTY : v);
}

/* One QP solve (the Python _CondensedQP.solve): 1 solved, 0 not; U in SI. */
static int @_solve(@_qp *qp, const double *x0, const double *W, const double *lo,
                    const double *hi, double *U, OSQPInt *status) {
  int i, k;
  OSQPInt st;
  const OSQPFloat *z, *y;
  if (!qp->ready) {
    for (i = 0; i < qp->nv; ++i) qp->q[i] = qp->q0[i];
    for (i = 0; i < qp->nc; ++i) { qp->l[i] = qp->l0[i]; qp->u[i] = qp->u0[i]; }
    qp->ready = 1;
  }
  @_mv(@_qx, @_NUQ, @_NX, x0, qp->q, 0);
  if (@_NWQ) @_mv(@_qw, @_NUQ, @_NWQ, W, qp->q, 1);
  for (i = 0; i < @_NUQ; ++i) {
    qp->l[i] = @_inf(lo[i] / @_su[i]);
    qp->u[i] = @_inf(hi[i] / @_su[i]);
  }
  if (qp->s_lo >= 0) {
    double d[@_NSQ + 1];
    @_mv(@_sx, @_NSQ, @_NX, x0, d, 0);
    if (@_NWQ) @_mv(@_sw, @_NSQ, @_NWQ, W, d, 1);
    for (i = 0; i < @_NSQ; ++i) {
      qp->l[qp->s_lo + i] = -1.0 - d[i];
      qp->u[qp->s_hi + i] = 1.0 - d[i];
    }
  }
  osqp_update_data_vec(qp->s, qp->q, qp->l, qp->u);
  if (qp->warm) osqp_warm_start(qp->s, qp->zp, qp->yp);
  osqp_solve(qp->s);
  st = qp->s->info->status_val;
  *status = st;
  if (st != OSQP_SOLVED && st != OSQP_SOLVED_INACCURATE) {
    qp->warm = 0;
    return 0;
  }
  z = qp->s->solution->x;
  y = qp->s->solution->y;
  for (i = 0; i < @_NUQ; ++i) U[i] = z[i] * @_su[i];
  /* warm start for the next sample: the solution shifted by one sample */
  for (i = 0; i < qp->nv; ++i) qp->zp[i] = z[i];
  for (i = 0; i < @_NUQ - @_NU; ++i) qp->zp[i] = z[i + @_NU];
  for (i = 0; i < qp->ne - @_NS; ++i) qp->zp[@_NUQ + i] = z[@_NUQ + @_NS + i];
  for (i = 0; i < qp->nc; ++i) qp->yp[i] = y[i];
  for (k = 0; k < qp->nblocks; ++k) {
    int start = qp->blocks[3 * k], size = qp->blocks[3 * k + 1], step = qp->blocks[3 * k + 2];
    for (i = 0; i < size - step; ++i) qp->yp[start + i] = y[start + step + i];
  }
  qp->warm = 1;
  return 1;
}
"""

_STEP_CODE = r"""
/* as after setup (the Python reset): the setup's step size rho, the iterate at zero */
static void @_restart(@_qp *qp) {
  int i;
  qp->warm = 0;
  osqp_update_rho(qp->s, @_RHO0);
  for (i = 0; i < qp->nv; ++i) qp->zp[i] = 0.0;
  for (i = 0; i < qp->nc; ++i) qp->yp[i] = 0.0;
  osqp_warm_start(qp->s, qp->zp, qp->yp);
}

static double @_Uprev[@_NUQ];
static int @_have_prev = 0;
static int @_last = 0;

int @_init(double *z) {
  (void)z;
  @_have_prev = 0;
  @_last = 0;
  @_restart(&@_hard);
  if (@_HAS_SOFT) @_restart(&@_SOFT);
  return 0;
}

int @_last_status(void) { return @_last; }

/* the QPs in the Python order: hard first, the soft one when the hard one is
   infeasible or stops at its iteration limit */
static int @_solve_qp(const double *x0, const double *W, const double *lo, const double *hi,
                      double *U) {
  OSQPInt st = 0;
  if (@_solve(&@_hard, x0, W, lo, hi, U, &st)) { @_last = 0; return 1; }
  if (!@_HAS_SOFT || !(st == OSQP_PRIMAL_INFEASIBLE || st == OSQP_PRIMAL_INFEASIBLE_INACCURATE
                       || st == OSQP_MAX_ITER_REACHED)) return 0;
  if (@_solve(&@_SOFT, x0, W, lo, hi, U, &st)) { @_last = 1; return 1; }
  return 0;
}

static void @_input_bounds(const double *V, double *lo, double *hi) {
  int k, j, e;
  for (k = 0; k < @_N; ++k)
    for (j = 0; j < @_NU; ++j) {
      lo[k * @_NU + j] = -@_umax[j];
      hi[k * @_NU + j] = @_umax[j];
    }
  if (!V) return;
  for (e = 0; e < 2; ++e)
    for (k = 0; k < @_N; ++k)
      for (j = 0; j < @_NU; ++j) {
        double v = V[(k + e) * @_NU + j];
        int i = k * @_NU + j;
        if (@_HAS_PMAX) {
          double cap = fabs(v) > 0 ? @_pmax[j] / fabs(v) : INFINITY;
          if (-cap > lo[i]) lo[i] = -cap;
          if (cap < hi[i]) hi[i] = cap;
        }
        if (@_GEN_ONLY) {
          if (v > 0 && hi[i] > 0) hi[i] = 0;
          if (v < 0 && lo[i] < 0) lo[i] = 0;
        }
      }
}

int @_step(const double *x, const double *d, double *z, double *u) {
  double W[@_NWQ + 1], lo0[@_NU], hi0[@_NU], v0[@_NU];
  double lo[@_NUQ], hi[@_NUQ], U[@_NUQ], Uref[@_NUQ], Unew[@_NUQ], V[(@_N + 1) * @_NU];
  int i, j, k, it, ok = 0, finite = 1;
  (void)z;
  if (!x || !u || (@_USES_D && !d)) return -1;
  for (i = 0; i < @_NWQ; ++i) W[i] = @_USES_D ? d[i % @_NW] : 0.0;
  for (i = 0; i < @_NX; ++i) if (!isfinite(x[i])) finite = 0;
  for (j = 0; j < @_NU; ++j) { lo0[j] = -@_umax[j]; hi0[j] = @_umax[j]; }
  if (!finite) {
    for (j = 0; j < @_NU; ++j) lo0[j] = hi0[j] = 0.0;
  } else if (@_HAS_PMAX || @_GEN_ONLY) {
    @_mv(@_Cv, @_NU, @_NX, x, v0, 0);
    for (j = 0; j < @_NU; ++j) {
      if (@_HAS_PMAX) {
        double cap = fabs(v0[j]) > 0 ? @_pmax[j] / fabs(v0[j]) : INFINITY;
        if (-cap > lo0[j]) lo0[j] = -cap;
        if (cap < hi0[j]) hi0[j] = cap;
      }
      if (@_GEN_ONLY) {
        if (v0[j] > 0 && hi0[j] > 0) hi0[j] = 0;
        if (v0[j] < 0 && lo0[j] < 0) lo0[j] = 0;
      }
    }
  }
  if (finite) {
    if (@_BILINEAR) {
      if (@_have_prev) {
        for (i = 0; i < @_NUQ - @_NU; ++i) Uref[i] = @_Uprev[i + @_NU];
        for (j = 0; j < @_NU; ++j) Uref[@_NUQ - @_NU + j] = @_Uprev[@_NUQ - @_NU + j];
      } else {  /* the discrete LQR's closed-loop moves from x */
        double xs[@_NX], xn[@_NX];
        for (i = 0; i < @_NX; ++i) xs[i] = x[i];
        for (k = 0; k < @_N; ++k) {
          @_mv(@_K, @_NU, @_NX, xs, Uref + k * @_NU, 0);
          for (j = 0; j < @_NU; ++j) Uref[k * @_NU + j] = -Uref[k * @_NU + j];
          @_mv(@_Acl, @_NX, @_NX, xs, xn, 0);
          for (i = 0; i < @_NX; ++i) xs[i] = xn[i];
        }
      }
    }
    for (it = 0; it < (@_BILINEAR ? @_SL_ITER : 1); ++it) {
      if (@_BILINEAR) {
        @_mv(@_Vx, (@_N + 1) * @_NU, @_NX, x, V, 0);
        @_mv(@_Vu, (@_N + 1) * @_NU, @_NUQ, Uref, V, 1);
        if (@_NWQ) @_mv(@_Vw, (@_N + 1) * @_NU, @_NWQ, W, V, 1);
        @_mv(@_Cv, @_NU, @_NX, x, V, 0);  /* measured: exact */
        @_input_bounds(V, lo, hi);
      } else {
        @_input_bounds(0, lo, hi);
      }
      ok = @_solve_qp(x, W, lo, hi, Unew);
      if (!ok) break;
      for (i = 0; i < @_NUQ; ++i) { U[i] = Unew[i]; Uref[i] = Unew[i]; }
    }
  }
  if (ok) {
    for (i = 0; i < @_NUQ; ++i) U[i] = @_clip(U[i], lo[i], hi[i]);
    for (j = 0; j < @_NU; ++j) U[j] = @_clip(U[j], lo0[j], hi0[j]);
    for (i = 0; i < @_NUQ; ++i) @_Uprev[i] = U[i];
    @_have_prev = 1;
    for (j = 0; j < @_NU; ++j) u[j] = @_clip(U[j], -@_ulim[j], @_ulim[j]);
    return 0;
  }
  @_have_prev = 0;
  @_last = -1;
  if (@_FALLBACK_LQR) {
    int bad = 0;
    @_mv(@_K, @_NU, @_NX, x, u, 0);
    for (j = 0; j < @_NU; ++j) {
      u[j] = @_clip(-u[j], lo0[j], hi0[j]);
      if (!isfinite(u[j])) bad = 1;
    }
    if (bad) for (j = 0; j < @_NU; ++j) u[j] = 0.0;
  } else {
    for (j = 0; j < @_NU; ++j) u[j] = 0.0;
  }
  for (j = 0; j < @_NU; ++j) u[j] = @_clip(u[j], -@_ulim[j], @_ulim[j]);
  return 1;
}
"""


def write_mpc_c(plant, controller, out_dir: str | Path, *, options=None,
                name: str | None = None) -> CExport:
    """Write a designed MPC controller as standalone C (see the module docstring).

    Parameters
    ----------
    plant : Plant
        The plant the controller was designed on.
    controller : MPCController
        Designed (its :class:`~reatool.control.mpc.MPCProblem` is exported; the solver
        is OSQP whatever the controller's back end, with its ``solver_options``).
    out_dir : str or Path
        An existing directory.
    options : RunOptions, optional
        The run whose force limit also applies.
    name : str, optional
        The C prefix (default :func:`~reatool.export.ccode.c_identifier` of the name).

    Returns
    -------
    CExport
        With the OSQP sources and workspaces as ``extra_sources`` and their include
        directories.
    """
    plant, controller = plant_and_controller(plant, controller, "write_mpc_c")
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("the output directory does not exist", str(out), "--out")
    c = controller
    c.require_design()
    _check_exportable(c, options)
    name = c_identifier(name or c.name)
    check_not_other(out / f"{name}.h", c.name)
    pb = c.problem
    settings = c.solver_options if c.backend_name == "osqp" else None
    fresh = OSQPMPC(pb, settings=settings, fallback=c.fallback,
                    sl_iterations=c.sl_iterations)
    N, m, n, p, ns = pb.N, pb.n_u, pb.n_x, pb.n_w, pb.n_s
    osqp_dir = out / f"{name}_osqp"
    qps = [("hard", fresh.hard)] + ([("soft", fresh.soft)] if fresh.soft is not None else [])
    for tag, qp in qps:
        qp.layout()["solver"].codegen(str(osqp_dir), parameters="matrices",
                                      extension_name=None, force_rewrite=True,
                                      prefix=f"{name}_{tag}_")
    for extra in ("emosqp.c", "Makefile"):  # a sample main() and its makefile
        (osqp_dir / extra).unlink(missing_ok=True)
    u_max = np.full(m, np.inf) if pb.u_max is None else np.asarray(pb.u_max, float)
    ulim = np.full(m, np.inf)
    if options is not None and options.force_limit is not None:
        ulim[:] = float(options.force_limit)
    hard = fresh.hard.layout()
    soft = fresh.soft.layout() if fresh.soft is not None else None
    any_lay = hard
    nuq, nwq = N * m, N * p
    uses_d = c.preview == "hold" and p > 0
    consts = [
        f"#define {name}_N {N}", f"#define {name}_NUQ {nuq}", f"#define {name}_NWQ {nwq}",
        f"#define {name}_NW {max(p, 1)}", f"#define {name}_NS {ns}",
        f"#define {name}_NSQ {N * ns}", f"#define {name}_HAS_SOFT {int(soft is not None)}",
        f"#define {name}_SOFT {name}_{'soft' if soft is not None else 'hard'}",
        f"#define {name}_BILINEAR {int(pb.bilinear)}",
        f"#define {name}_HAS_PMAX {int(pb.p_max is not None)}",
        f"#define {name}_GEN_ONLY {int(pb.generation_only)}",
        f"#define {name}_SL_ITER {int(c.sl_iterations)}",
        f"#define {name}_RHO0 {c_literal(fresh.hard.rho0 if fresh.hard else fresh.soft.rho0)}",
        f"#define {name}_FALLBACK_LQR {int(c.fallback == 'lqr')}",
        _arr("double", f"{name}_su", pb.su_full), _arr("double", f"{name}_umax", u_max),
        _arr("double", f"{name}_ulim", ulim),
        _arr("double", f"{name}_pmax", np.zeros(m) if pb.p_max is None else pb.p_max),
        _arr("double", f"{name}_qx", any_lay["qx"]),
        _arr("double", f"{name}_qw", any_lay["qw"] if nwq else []),
        _arr("double", f"{name}_sx", any_lay["sx"] if ns else []),
        _arr("double", f"{name}_sw", any_lay["sw"] if ns and nwq else []),
        _arr("double", f"{name}_K", pb.K_lqr),
        _arr("double", f"{name}_Acl", pb.Ad - pb.Bd @ pb.K_lqr),
        _arr("double", f"{name}_Cv", pb.Cv if pb.Cv is not None else np.zeros((m, n))),
        _arr("double", f"{name}_Vx", pb.Vx if pb.bilinear else []),
        _arr("double", f"{name}_Vu", pb.Vu if pb.bilinear else []),
        _arr("double", f"{name}_Vw", pb.Vw if pb.bilinear and nwq else [])]
    sizes = {"NX": n, "ND": plant.n_w, "NZ": 0, "NU": m}
    h = header_lines(name, c, plant, sizes, uses_d, float(c.sample_time),
                     note=f"   MPC, horizon {N}, the condensed QP solved by OSQP's embedded "
                          "code (see NAME_osqp/).")
    h += ["/* 0: the hard-stroke QP's move, 1: the soft QP's, -1: the fallback */",
          f"int {name}_last_status(void);", "", "#ifdef __cplusplus", "}", "#endif", "",
          f"#endif /* {header_guard(name)} */", ""]

    def sub(text: str) -> str:
        return text.replace("@_", f"{name}_").replace("@", name)

    body = [f"/* {name}.c: MPC controller {c_comment(c.name)} generated by reatool (SI). */",
            "#include <math.h>", '#include "osqp.h"',
            *[f'#include "{name}_{tag}_workspace.h"' for tag, _ in qps],
            f'#include "{name}.h"', "", *consts, "", sub(_QP_CODE),
            *_qp_c(name, "hard", hard, m, ns)]
    if soft is not None:
        body += _qp_c(name, "soft", soft, m, ns)
    body += [f"const char *const {name}_x_names[{n}] = {{"
             + ", ".join(c_string(s) for s in plant.measured_state_names) + "};"]
    if plant.n_w:
        body += [f"const char *const {name}_d_names[{plant.n_w}] = {{"
                 + ", ".join(c_string(s) for s in plant.disturbance_names) + "};"]
    body += [f"const char *const {name}_u_names[{m}] = {{"
             + ", ".join(c_string(s) for s in plant.input_names) + "};", sub(_STEP_CODE)]
    c_path, h_path = out / f"{name}.c", out / f"{name}.h"
    atomic_write_text(c_path, "\n".join(body))  # whole files or the old ones
    atomic_write_text(h_path, "\n".join(h))
    srcs = sorted((osqp_dir / "src").glob("*.c")) + [osqp_dir / f"{name}_{tag}_workspace.c"
                                                     for tag, _ in qps]
    incs = [osqp_dir, osqp_dir / "inc" / "public", osqp_dir / "inc" / "private"]
    return CExport(name, c_path, h_path, sizes, uses_d, srcs, incs)


def remove_export(export: CExport) -> None:
    """Delete the files of an MPC export (its OSQP directory too)."""
    shutil.rmtree(export.c_path.parent / f"{export.name}_osqp", ignore_errors=True)
    export.c_path.unlink(missing_ok=True)
    export.h_path.unlink(missing_ok=True)
