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
