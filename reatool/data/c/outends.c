/* Trapezoidal integrals of outputs over a run's steps from their values at each step's
   start and end, the step's input held (reatool/simulation/_matrices.py,
   OutputMap.step_integrals), without forming their histories.

   Per step i the linear rows v_k = sum_j L[k, j] z[j] (CSR: lp, li, lv; summed over j in
   order) at its start, z = (x_i, u_i, w_i), and at its end, z = (x_{i+1}, u_i, 0) (the
   entries of w skipped: they are the last of z); each output y_r = v[ra[r]] (rb[r] < 0)
   or v[ra[r]] * v[rb[r]].  The samples are the times t_0, t_0 + dt, t_1, t_1 + dt, ...
   with the values y_r(start of step i), y_r(end of step i); each interval adds
   (0.5 (t_b - t_a)) (f_b + f_a) to the running integral of y_r, of max(y_r, 0) and of
   max(-y_r, 0) (in order, as numpy's cumulative sum of the trapezoids).  At every sample
   the integrals of y are summed over the outputs (as numpy sums a short row: in order
   below 8 outputs, else in 8 partial sums) and their largest and smallest sums kept.

   out: per output its three integrals at the end (3 nr), then the largest and smallest
   sum (0 at t_0 counted) and the largest over the steps' starts of sum_r max(y_r, 0).
   A NaN value makes the extremes NaN (as numpy's max).  work: nl + 4 nr doubles.
   Compiled without contracting products into fused multiply-adds (numpy's rounding). */
#include <math.h>

static double row_sum(int n, const double *a) {
  if (n < 8) {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += a[i];
    return s;
  }
  double r[8];
  for (int l = 0; l < 8; ++l) r[l] = a[l];
  int i = 8;
  for (; i + 8 <= n; i += 8)
    for (int l = 0; l < 8; ++l) r[l] += a[i + l];
  double s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
  for (; i < n; ++i) s += a[i];
  return s;
}

static void rows(int nl, const int *lp, const int *li, const double *lv, int nzu,
                 const double *x, const double *u, const double *w, int nx, double *v) {
  for (int k = 0; k < nl; ++k) {
    double a = 0.0;
    for (int q = lp[k]; q < lp[k + 1]; ++q) {
      const int j = li[q];
      if (j < nx) a += lv[q] * x[j];
      else if (j < nzu) a += lv[q] * u[j - nx];
      else if (w) a += lv[q] * w[j - nzu];
    }
    v[k] = a;
  }
}

static void outputs(int nr, const int *ra, const int *rb, const double *v, double *y) {
  for (int r = 0; r < nr; ++r) y[r] = rb[r] < 0 ? v[ra[r]] : v[ra[r]] * v[rb[r]];
}

static double pmax(double a) { return isnan(a) || a > 0.0 ? a : 0.0; }  /* np.maximum(a, 0) */

static void track(double s, double *hi, double *lo) {
  if (isnan(s) || isnan(*hi)) { *hi = NAN; *lo = NAN; return; }
  if (s > *hi) *hi = s;
  if (s < *lo) *lo = s;
}

void out_ends(int S, int nx, int nu, int wstride, const double *X, const double *U,
              const double *W, const double *xf, const double *t, double dt, int nl,
              const int *lp, const int *li, const double *lv, int nr, const int *ra,
              const int *rb, double *out, double *work) {
  double *v = work, *y0 = v + nl, *y1 = y0 + nr, *E = y1 + nr, *pos = E + nr;
  double *neg = out + 2 * nr;
  const int nzu = nx + nu;
  for (int r = 0; r < nr; ++r) { E[r] = 0.0; pos[r] = 0.0; neg[r] = 0.0; }
  double hi = 0.0, lo = 0.0, ppk = -INFINITY;
  int pk_nan = 0;
  if (S > 0) {  /* the first step's start */
    rows(nl, lp, li, lv, nzu, X, U, W, nx, v);
    outputs(nr, ra, rb, v, y0);
  }
  for (int i = 0; i < S; ++i) {
    const double *u = U + (long)i * nu;
    const double *x1 = i + 1 < S ? X + (long)(i + 1) * nx : xf;
    double tmp[nr > 0 ? nr : 1];
    for (int r = 0; r < nr; ++r) tmp[r] = pmax(y0[r]);
    const double ps = row_sum(nr, tmp);
    if (isnan(ps)) pk_nan = 1;
    else if (ps > ppk) ppk = ps;
    rows(nl, lp, li, lv, nzu, x1, u, 0, nx, v);  /* the end: x_{i+1}, u_i, w = 0 */
    outputs(nr, ra, rb, v, y1);
    const double ta = t[i], tb = t[i] + dt;
    const double h1 = 0.5 * (tb - ta);
    for (int r = 0; r < nr; ++r) {
      const double a = y0[r], b = y1[r];
      E[r] += h1 * (b + a);
      pos[r] += h1 * (pmax(b) + pmax(a));
      neg[r] += h1 * (pmax(-b) + pmax(-a));
    }
    track(row_sum(nr, E), &hi, &lo);
    if (i + 1 < S) {  /* the interval to the next step's start */
      rows(nl, lp, li, lv, nzu, x1, U + (long)(i + 1) * nu, W + (long)(i + 1) * wstride,
           nx, v);
      outputs(nr, ra, rb, v, y0);
      const double h2 = 0.5 * (t[i + 1] - tb);
      for (int r = 0; r < nr; ++r) {
        const double a = y1[r], b = y0[r];
        E[r] += h2 * (b + a);
        pos[r] += h2 * (pmax(b) + pmax(a));
        neg[r] += h2 * (pmax(-b) + pmax(-a));
      }
      track(row_sum(nr, E), &hi, &lo);
    }
  }
  for (int r = 0; r < nr; ++r) { out[r] = E[r]; out[nr + r] = pos[r]; }
  out[3 * nr] = hi;
  out[3 * nr + 1] = lo;
  out[3 * nr + 2] = pk_nan ? NAN : (S > 0 ? ppk : 0.0);
}
