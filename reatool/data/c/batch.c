#include <math.h>
#include <stddef.h>
#include <string.h>
/* B gain sets (a multiple of 4 G), n states, n_u inputs, S steps of dt (n_sub per sample,
   the command held over a sample): u = clip(-K x), x+ = Phi x + Gu u + F_s; per output
   its peak and sum of squares (power rows r: prow[r] >= 0, the product of a force and a
   stroke velocity), e = the power integrated, summed over the dampers, all of it and its
   positive parts: per step the trapezoid of each damper's power at the step's start and
   end under the step's held command (the quadrature of the run metrics).
   K and the results have the gain sets as their last axis.  Each block of G vectors of
   four gain sets (v4: one AVX register) runs the whole run, the G vectors' independent
   chains interleaved; the sizes n, n_u, n_y and the number of power rows are constants
   of the code (NX, NU, NY, NPW). */
#define G 4
typedef double v4 __attribute__((vector_size(32)));
typedef long long m4 __attribute__((vector_size(32)));
static inline v4 vsel(m4 m, v4 a, v4 b) { return (v4)(((m4)a & m) | ((m4)b & ~m)); }
/* max(a, 0) that keeps NaN (one compare: a <= 0 is false for NaN) */
static inline v4 vpos(v4 a) { return (v4)((m4)a & ~(a <= 0.0)); }

void batch_run(int B, int n_, int nu_, int ny_, int npw_, int S, int n_sub, double lim,
               double dt, const double* Phi, const double* Gu, const double* F,
               const double* K, const double* C, const double* D, const double* Yw,
               const double* Cf, const double* Df, const double* Cv, const int* prow,
               double* peak, double* sq, double* e) {
  enum { n = NX, nu = NU, ny = NY, npw = NPW, nq = NPW > 0 ? NPW : 1 };
  (void)n_; (void)nu_; (void)ny_; (void)npw_;
  const v4 zero = {0.0, 0.0, 0.0, 0.0};
  const v4 hi = zero + lim;
  for (int b0 = 0; b0 < B; b0 += 4 * G) {
    v4 x[n][G], xn[n][G], u[nu][G], k[nu][n][G], p[nq][G], pk[ny][G], sr[ny][G];
    v4 p0[G], p0p[G];  /* the summed power at the step's start, and of its positive parts */
    v4 en[G], ep[G];
    for (int g = 0; g < G; ++g) {
      for (int i = 0; i < nu; ++i)
        for (int j = 0; j < n; ++j)
          memcpy(&k[i][j][g], K + ((size_t)i * n + j) * B + b0 + 4 * g, sizeof(v4));
      for (int j = 0; j < n; ++j) x[j][g] = zero;
      for (int r = 0; r < ny; ++r) pk[r][g] = sr[r][g] = zero;
      en[g] = ep[g] = zero;
    }
    for (int s = 0, held = 0; s < S; ++s, held = held + 1 == n_sub ? 0 : held + 1) {
      for (int g = 0; g < G; ++g) {
        if (held == 0)  /* the command of the sample */
          for (int i = 0; i < nu; ++i) {
            v4 a = zero;
            for (int j = 0; j < n; ++j) a -= k[i][j][g] * x[j][g];
            if (lim >= 0) {
              a = vsel(a > hi, hi, a);
              a = vsel(a < -hi, -hi, a);
            }
            u[i][g] = a;
          }
        v4 pt = zero, pp = zero;
        for (int q = 0; q < npw; ++q) {  /* power = (Cf x + Df u)(Cv x) */
          v4 f = zero, v = zero;
          for (int j = 0; j < n; ++j) {
            f += Cf[(size_t)q * n + j] * x[j][g];
            v += Cv[(size_t)q * n + j] * x[j][g];
          }
          for (int i = 0; i < nu; ++i) f += Df[(size_t)q * nu + i] * u[i][g];
          p[q][g] = f * v;
          pt += p[q][g];
          pp += vpos(p[q][g]);
        }
        p0[g] = pt;
        p0p[g] = pp;
        for (int r = 0; r < ny; ++r) {  /* y = C x + D u + Yw_s */
          v4 y;
          if (prow[r] >= 0) {
            y = p[prow[r]][g];
          } else {
            y = zero + Yw[(size_t)s * ny + r];
            for (int j = 0; j < n; ++j) y += C[(size_t)r * n + j] * x[j][g];
            for (int i = 0; i < nu; ++i) y += D[(size_t)r * nu + i] * u[i][g];
          }
          const v4 a = vsel(y < zero, -y, y);
          pk[r][g] = vsel((a > pk[r][g]) | (a != a), a, pk[r][g]);  /* NaN stays */
          sr[r][g] += y * y;
        }
        for (int i = 0; i < n; ++i) {  /* the step */
          v4 a = zero + F[(size_t)s * n + i];
          for (int j = 0; j < n; ++j) a += Phi[(size_t)i * n + j] * x[j][g];
          for (int m = 0; m < nu; ++m) a += Gu[(size_t)i * nu + m] * u[m][g];
          xn[i][g] = a;
        }
        v4 pe = zero, pep = zero;  /* the power at the step's end, the command held */
        for (int q = 0; q < npw; ++q) {
          v4 f = zero, v = zero;
          for (int j = 0; j < n; ++j) {
            f += Cf[(size_t)q * n + j] * xn[j][g];
            v += Cv[(size_t)q * n + j] * xn[j][g];
          }
          for (int i = 0; i < nu; ++i) f += Df[(size_t)q * nu + i] * u[i][g];
          const v4 pq = f * v;
          pe += pq;
          pep += vpos(pq);
        }
        en[g] += (0.5 * dt) * (p0[g] + pe);
        ep[g] += (0.5 * dt) * (p0p[g] + pep);
      }
      for (int i = 0; i < n; ++i)
        for (int g = 0; g < G; ++g) x[i][g] = xn[i][g];
    }
    for (int g = 0; g < G; ++g) {
      const size_t o = (size_t)b0 + 4 * g;
      for (int r = 0; r < ny; ++r) {
        memcpy(peak + (size_t)r * B + o, &pk[r][g], sizeof(v4));
        memcpy(sq + (size_t)r * B + o, &sr[r][g], sizeof(v4));
      }
      const v4 e0 = npw > 0 ? en[g] : zero, e1 = npw > 0 ? ep[g] : zero;
      memcpy(e + o, &e0, sizeof(v4));
      memcpy(e + B + o, &e1, sizeof(v4));
    }
  }
}
