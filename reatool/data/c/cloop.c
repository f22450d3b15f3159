#include <math.h>
#include <string.h>
#include <stdlib.h>

typedef void (*dgemm_t)(char*, char*, int*, int*, int*, double*, double*, int*, double*,
                        int*, double*, double*, int*);
typedef void (*dgemv_t)(char*, int*, int*, double*, double*, int*, double*, int*, double*,
                        double*, int*);

/* y (c rows of NCOL) += x (c rows of M) * AT (M x NCOL), all row-major */
static void own_gemm(int c, int M, int NCOL, const double* restrict x,
                     const double* restrict AT, double* restrict y) {
  for (int b = 0; b < c; ++b) {
    double* restrict yb = y + (size_t)b * NCOL;
    const double* restrict xb = x + (size_t)b * M;
    for (int k = 0; k < M; ++k) {
      const double s = xb[k];
      const double* restrict a = AT + (size_t)k * NCOL;
      for (int i = 0; i < NCOL; ++i) yb[i] += a[i] * s;
    }
  }
}

/* y (c x NCOL) += x (c x M) AT: BLAS where given (column-major view of the same data) */
static void gemm(void* fp, void* fv, int c, int M, int NCOL, const double* x,
                 const double* AT, double* y) {
  if (fp == NULL || M == 0) { own_gemm(c, M, NCOL, x, AT, y); return; }
  char nn = 'N'; double one = 1.0; int m = NCOL, n = c, k = M, inc = 1;
  if (c == 1 && fv != NULL) {
    ((dgemv_t)fv)(&nn, &m, &k, &one, (double*)AT, &m, (double*)x, &inc, &one, y, &inc);
    return;
  }
  ((dgemm_t)fp)(&nn, &nn, &m, &n, &k, &one, (double*)AT, &m, (double*)x, &k, &one, y, &m);
}

static int diverged(const double* x) {
  for (int i = 0; i < NX; ++i) if (!(fabs(x[i]) <= BLOWUP_)) return 1;
  return 0;
}

/* ½ zᵀ U z for the forms: the rows of U that hold entries in CSR (row pointers qp),
   zr the entry of z of each such row, qf the first row of each form (NFORM + 1) */
static void forms(const int* qp, const int* qi, const double* qv, const int* zr,
                  const int* qf, const double* z, double* out) {
  for (int f = 0; f < NFORM; ++f) {
    double s = 0.0;
    for (int j = qf[f]; j < qf[f + 1]; ++j) {
      double a = 0.0;
      for (int k = qp[j]; k < qp[j + 1]; ++k) a += qv[k] * z[qi[k]];
      s += z[zr[j]] * a;
    }
    out[f] = 0.5 * s;
  }
}

static void* work_alloc(casadi_int n, size_t size) { return calloc(n > 0 ? n : 1, size); }

/* A generated function's work vectors, of the sizes its _work function states (at least
   min_arg and min_res pointers) */
typedef struct {
  const double** arg;
  double** res;
  casadi_int* iw;
  double* w;
} Work;
typedef int (*WorkSizes)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);

static Work work_new(WorkSizes sizes, casadi_int min_arg, casadi_int min_res) {
  casadi_int sa, sr, si, sw;
  sizes(&sa, &sr, &si, &sw);
  Work k = {work_alloc(sa < min_arg ? min_arg : sa, sizeof(double*)),
            work_alloc(sr < min_res ? min_res : sr, sizeof(double*)),
            work_alloc(si, sizeof(casadi_int)), work_alloc(sw, sizeof(double))};
  return k;
}

static void work_free(Work k) {
  free((void*)k.arg);
  free(k.res);
  free(k.iw);
  free(k.w);
}

#if NLAW
/* A linear controller as data (the law affine in the loop's state): per column the
   row r = c + L v of its command u and next state, v = [x; z; w_active; e_k] (of z the
   first NL entries, of v the NV entries L reads: LAW_I), e_k the free part's inputs of
   the sample (the noise generators' terms, stepped beforehand once per distinct
   starting state: law_sequence).  The state the loop keeps is that row, r = [u; z]:
   its first entries are the held input.  Set per thread before a run (set_law), so the
   run's signature is the loop's. */
static _Thread_local const double* LAW_LT = NULL;  /* L^T of the read entries, row-major */
static _Thread_local const double* LAW_C = NULL;
static _Thread_local const double* LAW_E = NULL;  /* (sequences, NT, NE) */
static _Thread_local const int* LAW_I = NULL;  /* NV indices into v */
static _Thread_local const int* LAW_COL = NULL;  /* per column its sequence in LAW_E */
static _Thread_local int NV = 0;  /* the entries L reads */
void set_law(const double* LT, const double* C, const double* E, const int* I, int nv,
             const int* col) {
  LAW_LT = LT; LAW_C = C; LAW_E = E; LAW_I = I; NV = nv; LAW_COL = col;
}

/* r (NR) = c + L v of one column (L^T as LT, the nv entries read I), v's entries
   gathered first, the row in registers (NR a constant) */
static inline void law_row(const double* restrict v, double* restrict r,
                           double* restrict vg, const double* restrict LT,
                           const double* restrict C, const int* restrict I, int nv) {
  for (int k = 0; k < nv; ++k) vg[k] = v[I[k]];
  double acc[NR];
  for (int i = 0; i < NR; ++i) acc[i] = C[i];
  for (int k = 0; k < nv; ++k) {
    const double s = vg[k];
    const double* restrict a = LT + (size_t)k * NR;
    for (int i = 0; i < NR; ++i) acc[i] += a[i] * s;
  }
  for (int i = 0; i < NR; ++i) r[i] = acc[i];
}

/* The free part's sequence from ze0 over N samples: ZE (N + 1 rows of NEZ, ZE[0] = ze0)
   and the inputs E (N rows of NE), the generated (ze, t) -> (ze+, e) of each sample */
int law_sequence(int N, const double* ze0, const double* times, double* ZE, double* E) {
  Work fk = work_new(reatool_free_work, 2, 2);
  if (NEZ > 0) memcpy(ZE, ze0, sizeof(double) * NEZ);
  for (int k = 0; k < N; ++k) {
    fk.arg[0] = ZE + (size_t)k * NEZ; fk.arg[1] = times + k;
    fk.res[0] = ZE + (size_t)(k + 1) * NEZ; fk.res[1] = E + (size_t)k * NE;
    reatool_free(fk.arg, fk.res, fk.iw, fk.w, 0);
  }
  work_free(fk);
  return 0;
}
#endif

#if NEST > 0
/* An estimator's update with its state matrix A (NEST x NEST, given as A^T row-major),
   data of the loop: the control's third output v, and zn[0:NEST] += A v per column.
   Set per thread before a run (set_estimate), so the run's signature is the loop's. */
static _Thread_local const double* EST_AT = NULL;
void set_estimate(const double* AT) { EST_AT = AT; }

static void estimate_product(void* fp, void* fv, int c, const double* v, double* av,
                             double* zn) {
  memset(av, 0, sizeof(double) * (size_t)c * NEST);
  gemm(NEST > OWNK ? fp : NULL, fv, c, NEST, NEST, v, EST_AT, av);
  for (int b = 0; b < c; ++b)
    for (int i = 0; i < NEST; ++i) zn[(size_t)b * NZC + i] += av[(size_t)b * NEST + i];
}
#endif

int run(int k0, int k1, int c, int S, int NT, int NA, const int* AIDX, const double* FM,
        const double* F, const double* W3, const double* times,
        const double* p, const double* M1, const double* M2,
        const int* ap, const int* ai, const double* av,
        const int* rp, const int* ri, const double* rv,
        const int* qp, const int* qi, const double* qv,
        double* x, double* z, double* buf, int* alive, int* done,
        double* X, double* U, double* FL, double* ZS, double* BS, double* finals,
        void* gemm_fp, void* gemv_fp, const int* NS, const int* QZR, const int* QF) {
  /* NS: per column the samples it runs (NULL: all); a column ends after its last sample
     or the sample where it diverged (alive 0, done its samples, finals its run state)
     and is not stepped further */
#if NLAW
  double* lr = malloc(sizeof(double) * ((size_t)c * NR + 1));  /* per column its row r */
  double vall[NX + NL + NW + NE + 1];  /* one column's v */
  double vg[NX + NL + NW + NE + 1];  /* its entries L reads */
  /* this thread's law, read once */
  const double* LT = LAW_LT; const double* LC = LAW_C; const double* LE = LAW_E;
  const int* LI = LAW_I; const int* LCOL = LAW_COL; const int nv = NV;
#else
  /* at least 6 arguments: arg[5] is the held input, a sixth input where sensors read it */
  Work ck = work_new(reatool_control_work, 6, 0);
#endif
#if NH > 0
  Work rk = work_new(reatool_rate_work, 0, 0);
#endif
#if NDRIVE
  /* the drive rule (u_held, x) -> u_applied, at every RK4 stage */
  Work dk = work_new(reatool_drive_work, 0, 0);
#endif
  double* ucmd = malloc(sizeof(double) * (c * NU + 1));
  double* zn = malloc(sizeof(double) * (c * NZC + 1));
  double* y = malloc(sizeof(double) * (c * NX + 1));
  double* ujs = malloc(sizeof(double) * (c * NU + 1));
  double* wfull = calloc(NW + 1, sizeof(double));  /* one column's w (the others zero) */
#if NEST > 0
  double* ev = calloc((size_t)c * NEST, sizeof(double));  /* the estimates v */
  double* eav = malloc(sizeof(double) * (size_t)c * NEST);  /* their products A v */
#endif
  double* xc = x;  /* the current state: x or the scratch y (swapped each step) */
  int n_alive = 0;
  for (int b = 0; b < c; ++b) n_alive += alive[b];
  for (int k = k0; k < k1 && n_alive > 0; ++k) {
    const double t = times[k];
    if (ZS) {
      for (int b = 0; b < c; ++b) {
        if (!alive[b]) continue;
        memcpy(ZS + ((size_t)b * NT + k) * NZC, z + (size_t)b * NZC, sizeof(double) * NZC);
        memcpy(BS + ((size_t)b * NT + k) * NB, buf + (size_t)b * NB, sizeof(double) * NB);
      }
    }
#if NLAW
    for (int b = 0; b < c; ++b) {  /* the command and next state of every column */
      if (!alive[b]) continue;
      const double* wk = W3 + ((size_t)b * S + (size_t)k * NSUB) * 3 * NA;
      const double* eb = LE + ((size_t)LCOL[b] * NT + k) * NE;
      memcpy(vall, xc + (size_t)b * NX, sizeof(double) * NX);
      memcpy(vall + NX, z + (size_t)b * NZC, sizeof(double) * NL);
      for (int a = 0; a < NA; ++a) vall[NX + NL + a] = wk[a];
      for (int j = 0; j < NE; ++j) vall[NX + NL + NA + j] = eb[j];
      double* rb = lr + (size_t)b * NR;
      law_row(vall, rb, vg, LT, LC, LI, nv);
      memcpy(ucmd + (size_t)b * NU, rb, sizeof(double) * NU);
      memcpy(zn + (size_t)b * NZC, rb, sizeof(double) * NZC);
    }
#else
    for (int b = 0; b < c; ++b) {  /* the command of every column */
      if (!alive[b]) continue;
      const double* wk = W3 + ((size_t)b * S + (size_t)k * NSUB) * 3 * NA;
      for (int a = 0; a < NA; ++a) wfull[AIDX[a]] = wk[a];
      ck.arg[0] = xc + (size_t)b * NX;
      ck.arg[1] = wfull;
      ck.arg[2] = z + (size_t)b * NZC;
      ck.arg[3] = &t;
      ck.arg[4] = p;
      ck.arg[5] = buf + (size_t)b * NB;  /* the delay line's newest entry */
      ck.res[0] = ucmd + (size_t)b * NU;
      ck.res[1] = zn + (size_t)b * NZC;
#if NEST > 0
      ck.res[2] = ev + (size_t)b * NEST;
#endif
      reatool_control(ck.arg, ck.res, ck.iw, ck.w, 0);
    }
#if NEST > 0
    estimate_product(gemm_fp, gemv_fp, c, ev, eav, zn);
#endif
#endif
    for (int b = 0; b < c; ++b) {  /* the delay line */
      if (!alive[b]) continue;
      double* bb = buf + (size_t)b * NB;
      if (NB > NU) memmove(bb + NU, bb, sizeof(double) * (NB - NU));
      memcpy(bb, ucmd + (size_t)b * NU, sizeof(double) * NU);
    }
    for (int j = 0; j < NSUB; ++j) {
      const size_t sg = (size_t)k * NSUB + j;   /* step of the run */
      const size_t sc = (size_t)(k - k0) * NSUB + j;  /* step within the chunk (F) */
      const size_t SC = (size_t)(k1 - k0) * NSUB;  /* steps of the chunk */
      const int o = OFFSETS[j];
      for (int b = 0; b < c; ++b) {
        if (!alive[b]) continue;
        memcpy(ujs + (size_t)b * NU, buf + (size_t)b * NB + o * NU, sizeof(double) * NU);
        memcpy(X + ((size_t)b * S + sg) * NX, xc + (size_t)b * NX, sizeof(double) * NX);
        memcpy(U + ((size_t)b * S + sg) * NU, ujs + (size_t)b * NU, sizeof(double) * NU);
#if NDRIVE
        /* the input applied at the step's start: the drive rule at that state */
        dk.arg[0] = ujs + (size_t)b * NU; dk.arg[1] = xc + (size_t)b * NX;
        dk.res[0] = U + ((size_t)b * S + sg) * NU;
        reatool_drive(dk.arg, dk.res, dk.iw, dk.w, 0);
#endif
      }
#if EXACT
      for (int b = 0; b < c; ++b) {  /* the forcing: given (F) or FM w3 of the entries */
        const double* wb = W3 + ((size_t)b * S + sg) * 3 * NA;
        double* yb = y + (size_t)b * NX;
        if (F) { memcpy(yb, F + ((size_t)b * SC + sc) * NX, sizeof(double) * NX); continue; }
        for (int i = 0; i < NX; ++i) {
          double a = 0.0;
          const double* r = FM + (size_t)i * 3 * NA;
          for (int q = 0; q < 3 * NA; ++q) a += r[q] * wb[q];
          yb[i] = a;
        }
      }
      gemm(NX > OWNK ? gemm_fp : NULL, gemv_fp, c, NX, NX, xc, M1, y);
      gemm(NX > OWNK ? gemm_fp : NULL, gemv_fp, c, NU, NX, ujs, M2, y);
      { double* t_ = xc; xc = y; y = t_; }  /* the step's result is the state */
#else
      for (int b = 0; b < c; ++b) {
        if (!alive[b]) continue;  /* ended or diverged: not stepped */
        double* xb = xc + (size_t)b * NX;
        const double* ub = ujs + (size_t)b * NU;
        const double* wb = W3 + ((size_t)b * S + sg) * 3 * NA;
        double Fb[3 * NX];  /* H w at start, middle and end */
        if (F) memcpy(Fb, F + ((size_t)b * SC + sc) * 3 * NX, sizeof(double) * 3 * NX);
        else for (int m = 0; m < 3; ++m)
          for (int i = 0; i < NX; ++i) {
            double a = 0.0;
            for (int q = 0; q < NA; ++q) a += FM[(size_t)i * NA + q] * wb[m * NA + q];
            Fb[m * NX + i] = a;
          }
        double xs[NX], kk[4][NX], e[NFORM_ > 0 ? NFORM_ : 1];
        double ek[4][NFORM_ > 0 ? NFORM_ : 1];
        double zz[NZ];
        double Bu[NX];
        for (int i = 0; i < NX; ++i) Bu[i] = 0.0;
        for (int q = 0; q < NU; ++q) for (int i = 0; i < NX; ++i) Bu[i] += M1[q * NX + i] * ub[q];
        for (int f = 0; f < NFORM; ++f) e[f] = 0.0;
        const double h = 1.0 / NSTEPS;
        for (int ss = 0; ss < NSTEPS; ++ss) {
          const double s0 = ss * h;
          for (int st = 0; st < 4; ++st) {
            const double s = st == 0 ? s0 : (st == 3 ? s0 + h : s0 + 0.5 * h);
            const double cA = (2 * s - 1) * (s - 1), cM = 4 * s * (1 - s), cB = s * (2 * s - 1);
            const double fac = st == 0 ? 0.0 : (st == 3 ? DT * h : 0.5 * DT * h);
            for (int i = 0; i < NX; ++i) xs[i] = st == 0 ? xb[i] : xb[i] + fac * kk[st - 1][i];
#if NDRIVE
            /* the drive rule at this stage's state gives the stage's input */
            double ua[NU > 0 ? NU : 1];
            dk.arg[0] = ub; dk.arg[1] = xs; dk.res[0] = ua;
            reatool_drive(dk.arg, dk.res, dk.iw, dk.w, 0);
            for (int i = 0; i < NX; ++i) Bu[i] = 0.0;
            for (int q = 0; q < NU; ++q)
              for (int i = 0; i < NX; ++i) Bu[i] += M1[q * NX + i] * ua[q];
            const double* us = ua;
#else
            const double* us = ub;
#endif
            double* d = kk[st];
            for (int i = 0; i < NX; ++i) {
              double a = 0.0;
              for (int q = ap[i]; q < ap[i + 1]; ++q) a += av[q] * xs[ai[q]];
              d[i] = a + Bu[i] + (Fb[i] * cA + Fb[NX + i] * cM + Fb[2 * NX + i] * cB);
            }
#if NH > 0
            double rd[NH];
            for (int r = 0; r < NH; ++r) {
              double a = 0.0;
              for (int q = rp[r]; q < rp[r + 1]; ++q) a += rv[q] * xs[ri[q]];
              rd[r] = a;
            }
            rk.arg[0] = rd; rk.arg[1] = xs + NU0; rk.arg[2] = p;
            rk.res[0] = d + NU0;
            reatool_rate(rk.arg, rk.res, rk.iw, rk.w, 0);
#endif
            if (NFORM > 0) {
              for (int i = 0; i < NX; ++i) zz[i] = xs[i];
              for (int q = 0; q < NU; ++q) zz[NX + q] = us[q];
              for (int q = 0; q < NW; ++q) zz[NX + NU + q] = 0.0;
              for (int q = 0; q < NA; ++q)
                zz[NX + NU + AIDX[q]] = wb[q] * cA + wb[NA + q] * cM + wb[2 * NA + q] * cB;
              forms(qp, qi, qv, QZR, QF, zz, ek[st]);
            }
          }
          for (int i = 0; i < NX; ++i)
            xb[i] = xb[i] + DT * h / 6 * (kk[0][i] + 2 * kk[1][i] + 2 * kk[2][i] + kk[3][i]);
          for (int f = 0; f < NFORM; ++f)
            e[f] = e[f] + DT * h / 6 * (ek[0][f] + 2 * ek[1][f] + 2 * ek[2][f] + ek[3][f]);
        }
        if (NFORM > 0) memcpy(FL + ((size_t)b * S + sg) * NFORM, e, sizeof(double) * NFORM);
      }
#endif
    }
    if (NZC > 0) memcpy(z, zn, sizeof(double) * c * NZC);
    for (int b = 0; b < c; ++b) {
      if (alive[b] && (diverged(xc + (size_t)b * NX) || (NS && k + 1 >= NS[b]))) {
        alive[b] = 0;
        done[b] = k + 1;
        --n_alive;
        double* fb = finals + (size_t)b * (NX + NZC + NB);
        memcpy(fb, xc + (size_t)b * NX, sizeof(double) * NX);
        memcpy(fb + NX, z + (size_t)b * NZC, sizeof(double) * NZC);
        memcpy(fb + NX + NZC, buf + (size_t)b * NB, sizeof(double) * NB);
      }
    }
  }
  if (xc != x) { memcpy(x, xc, sizeof(double) * c * NX); y = xc; }
#if NLAW
  free(lr);
#else
  work_free(ck);
#endif
  free(ucmd); free(zn); free(y); free(ujs);
  free(wfull);
#if NEST > 0
  free(ev); free(eav);
#endif
#if NH > 0
  work_free(rk);
#endif
#if NDRIVE
  work_free(dk);
#endif
  return n_alive;
}
