#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
/* Per column b and step k < nsteps[b]: q_{k+1} = lam q_k + G w_k + g0 (q: the real parts
   of the modes, then their imaginary parts; G w_k + g0 in Q's row k + 1 already where
   given) and u_k = KV q_k + Kw w_k + u0, from q_0 = q0[b].  Q: every step's q (NULL: not
   kept, two rows in turn); qlast: q after the last step; qmax: the largest |q_k|, k <
   nsteps[b] (NAN where q is not finite at the end: a linear recurrence stays so).  Every
   inner loop runs over contiguous modes (vectorised); the dot products keep 8 partial
   sums. */
/* One step of the modes: mx = max(mx, |q|), qn = (G w + g0 unless given) + lam q; its own
   function so that its pointers are known apart (the loops vectorise). */
static void step(int m, int nf, int given, const double* restrict q, double* restrict qn,
                 double* restrict mx, const double* restrict GT, const double* restrict g0,
                 const double* restrict lr, const double* restrict li,
                 const double* restrict w) {
  const int m2 = 2 * m;
  for (int j = 0; j < m2; ++j) {
    const double a = fabs(q[j]);
    mx[j] = a > mx[j] ? a : mx[j];
  }
  if (!given && nf == 3) {  /* one entry of w (a ground motion) */
    const double w0 = w[0], w1 = w[1], w2 = w[2];
    for (int j = 0; j < m2; ++j)
      qn[j] = (g0[j] + GT[j] * w0) + (GT[m2 + j] * w1 + GT[2 * m2 + j] * w2);
  } else if (!given) {
    for (int j = 0; j < m2; ++j) qn[j] = g0[j];
    for (int a = 0; a < nf; ++a)
      for (int j = 0; j < m2; ++j) qn[j] += GT[(size_t)a * m2 + j] * w[a];
  }
  for (int j = 0; j < m; ++j) {
    const double r = q[j], s = q[m + j];
    qn[j] += lr[j] * r - li[j] * s;
    qn[m + j] += lr[j] * s + li[j] * r;
  }
}

void modal_run(int c, int S, int m, int nf, int nu, int given, const int* nsteps,
               const double* W3, const double* GT, const double* g0, const double* lam,
               const double* KV, const double* Kw, const double* u0, const double* q0,
               double* Q, double* qlast, double* qmax, double* U) {
  const int m2 = 2 * m;
  const double* restrict lr = lam;
  const double* restrict li = lam + m;
  double* ring = malloc(sizeof(double) * (2 * m2 + 1));
  double* restrict mx = malloc(sizeof(double) * (m2 + 1));  /* apart: no alias with q */
  for (int b = 0; b < c; ++b) {
    const double* wb = W3 + (size_t)b * S * nf;
    double* ub = U + (size_t)b * S * nu;
    double* qb = Q ? Q + (size_t)b * (S + 1) * m2 : ring;
    memcpy(qb, q0 + (size_t)b * m2, sizeof(double) * m2);
    for (int j = 0; j < m2; ++j) mx[j] = 0.0;
    const int n = nsteps[b];
    for (int k = 0; k < n; ++k) {
      const double* w = wb + (size_t)k * nf;
      const double* restrict q = Q ? qb + (size_t)k * m2 : ring + (k & 1) * m2;
      double* restrict qn = Q ? qb + (size_t)(k + 1) * m2 : ring + ((k + 1) & 1) * m2;
      step(m, nf, given, q, qn, mx, GT, g0, lr, li, w);
      for (int i = 0; i < nu; ++i) {
        const double* restrict kv = KV + (size_t)i * m2;
        double acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        int j = 0;
        for (; j + 8 <= m2; j += 8)
          for (int l = 0; l < 8; ++l) acc[l] += kv[j + l] * q[j + l];
        double a = u0[i];
        for (; j < m2; ++j) a += kv[j] * q[j];
        for (int l = 0; l < 8; ++l) a += acc[l];
        for (int r = 0; r < nf; ++r) a += Kw[(size_t)i * nf + r] * w[r];
        ub[(size_t)k * nu + i] = a;
      }
    }
    const double* last = Q ? qb + (size_t)n * m2 : ring + (n & 1) * m2;
    double top = 0.0;
    int finite = 1;
    for (int j = 0; j < m2; ++j) {
      qlast[(size_t)b * m2 + j] = last[j];
      finite &= isfinite(last[j]) != 0;
      top = mx[j] > top ? mx[j] : top;
    }
    qmax[b] = finite ? top : NAN;
  }
  free(ring);
  free(mx);
}
