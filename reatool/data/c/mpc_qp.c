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
