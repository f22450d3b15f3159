#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
/* Per column b and step k < nsteps[b]: q_{k+1} = T q_k + G w_k + g0 (q: the real parts
   of the m modes, then their imaginary parts, then the nb blocks' coordinates; T: each
   mode times its eigenvalue, each block's coordinates times its dense matrix; G w_k + g0
   in Q's row k + 1 already where given) and u_k = KV q_k + Kw w_k + u0, from q_0 =
   q0[b].  Q: every step's q (NULL: not kept, two rows in turn); qlast: q after the last
   step; qmax: the largest |q_k|, k < nsteps[b] (NAN where q is not finite at the end: a
   linear recurrence stays so).  Every inner loop over the modes runs over contiguous
   modes (vectorised); the dot products keep 8 partial sums. */
/* One step of the modes: mx = max(mx, |q|), qn = (G w + g0 unless given) + T q; its own
   function so that its pointers are known apart (the loops vectorise).  mt = 2 m plus
   the blocks' sizes (bsz, their matrices row-major one after the other in B). */
static void step(int m, int mt, int nblk, int nf, int given, const double* restrict q,
                 double* restrict qn, double* restrict mx, const double* restrict GT,
                 const double* restrict g0, const double* restrict lr,
                 const double* restrict li, const int* restrict bsz,
                 const double* restrict B, const double* restrict w) {
  for (int j = 0; j < mt; ++j) {
    const double a = fabs(q[j]);
    mx[j] = a > mx[j] ? a : mx[j];
  }
  if (!given && nf == 3) {  /* one entry of w (a ground motion) */
    const double w0 = w[0], w1 = w[1], w2 = w[2];
    for (int j = 0; j < mt; ++j)
      qn[j] = (g0[j] + GT[j] * w0) + (GT[mt + j] * w1 + GT[2 * mt + j] * w2);
  } else if (!given) {
    for (int j = 0; j < mt; ++j) qn[j] = g0[j];
    for (int a = 0; a < nf; ++a)
      for (int j = 0; j < mt; ++j) qn[j] += GT[(size_t)a * mt + j] * w[a];
  }
  for (int j = 0; j < m; ++j) {
    const double r = q[j], s = q[m + j];
    qn[j] += lr[j] * r - li[j] * s;
    qn[m + j] += lr[j] * s + li[j] * r;
  }
  int off = 2 * m;
  for (int b = 0; b < nblk; ++b) {  /* a block: a small dense product */
    const int k = bsz[b];
    const double* restrict qb = q + off;
    for (int i = 0; i < k; ++i) {
      const double* restrict row = B + (size_t)i * k;
      double a = 0.0;
      for (int j = 0; j < k; ++j) a += row[j] * qb[j];
      qn[off + i] += a;
    }
    B += (size_t)k * k;
    off += k;
  }
}

void modal_run(int c, int S, int m, int nblk, int nf, int nu, int given,
               const int* nsteps, const int* bsz, const double* W3, const double* GT,
               const double* g0, const double* lam, const double* B, const double* KV,
               const double* Kw, const double* u0, const double* q0, double* Q,
               double* qlast, double* qmax, double* U) {
  int mt = 2 * m;
  for (int b = 0; b < nblk; ++b) mt += bsz[b];
  const double* restrict lr = lam;
  const double* restrict li = lam + m;
  double* ring = malloc(sizeof(double) * (2 * mt + 1));
  double* restrict mx = malloc(sizeof(double) * (mt + 1));  /* apart: no alias with q */
  for (int b = 0; b < c; ++b) {
    const double* wb = W3 + (size_t)b * S * nf;
    double* ub = U + (size_t)b * S * nu;
    double* qb = Q ? Q + (size_t)b * (S + 1) * mt : ring;
    memcpy(qb, q0 + (size_t)b * mt, sizeof(double) * mt);
    for (int j = 0; j < mt; ++j) mx[j] = 0.0;
    const int n = nsteps[b];
    for (int k = 0; k < n; ++k) {
      const double* w = wb + (size_t)k * nf;
      const double* restrict q = Q ? qb + (size_t)k * mt : ring + (k & 1) * mt;
      double* restrict qn = Q ? qb + (size_t)(k + 1) * mt : ring + ((k + 1) & 1) * mt;
      step(m, mt, nblk, nf, given, q, qn, mx, GT, g0, lr, li, bsz, B, w);
      for (int i = 0; i < nu; ++i) {
        const double* restrict kv = KV + (size_t)i * mt;
        double acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        int j = 0;
        for (; j + 8 <= mt; j += 8)
          for (int l = 0; l < 8; ++l) acc[l] += kv[j + l] * q[j + l];
        double a = u0[i];
        for (; j < mt; ++j) a += kv[j] * q[j];
        for (int l = 0; l < 8; ++l) a += acc[l];
        for (int r = 0; r < nf; ++r) a += Kw[(size_t)i * nf + r] * w[r];
        ub[(size_t)k * nu + i] = a;
      }
    }
    const double* last = Q ? qb + (size_t)n * mt : ring + (n & 1) * mt;
    double top = 0.0;
    int finite = 1;
    for (int j = 0; j < mt; ++j) {
      qlast[(size_t)b * mt + j] = last[j];
      finite &= isfinite(last[j]) != 0;
      top = mx[j] > top ? mx[j] : top;
    }
    qmax[b] = finite ? top : NAN;
  }
  free(ring);
  free(mx);
}
