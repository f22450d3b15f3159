"""Linear closed loops in modal coordinates: the ``modal`` engine.

A loop whose plant steps exactly (``x⁺ = P1 x + U1 u + W1 w3``,
:class:`~reatool.simulate.matrices.LoopMatrices`) under a command that is affine in the
state and the disturbance (``u = Kx x + Kw w + u0``: state feedback, LQR, proportional
feedback and feedforward without limits), with no controller state, no delay and one
integration step per sample, is the linear recurrence

    x⁺ = A x + G w3 + g0,   A = P1 + U1 Kx.

In the eigenvectors of ``A = V Λ V⁻¹`` every mode steps alone, ``ξ⁺ = λ ξ + V⁻¹(G w3 +
g0)``: O(n) per column and step instead of the O(n²) of the product with ``A``.  The
run keeps the states in real modal coordinates ``q`` (real and imaginary parts of the
real modes and of one mode of each complex pair) and gives them as ``x = Vq q`` when read
(:class:`~reatool.simulate.result.DeferredOutputs`); the inputs ``U = (Kx Vq) q + …``
and the outputs ``Y = (C Vq) q + D U + Dw w`` are products with ``q`` directly.  A
record suite read by its peaks never forms the states.

The eigenvector basis must be well conditioned (:data:`MAX_CONDITION`); the results
equal the other engines' to round-off times its condition number.  A column whose
bound on ``|x|`` (:meth:`ModalForm.bound`) exceeds
:data:`~reatool.simulate.layout.BLOWUP` has its states formed, so that divergence is
found and reported as on the other engines.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sl

from reatool.errors import ComputationError
from reatool.numerics import compile_shared, compiler_available
from reatool.simulate.cloop import FORCING_IN_LOOP
from reatool.simulate.engine import ColumnRun, column_energy, column_outputs
from reatool.simulate.layout import BLOWUP, RunLayout
from reatool.simulate.matrices import LoopMatrices, OutputMap
from reatool.simulate.result import DeferredOutputs

__all__ = ["AffineLaw", "MAX_CONDITION", "ModalForm", "ModalLoop", "affine_law",
           "modal_form"]

MAX_CONDITION = 1e5
"""The largest 1-norm condition number of the eigenvector basis the modal engine takes
(its results differ from a direct product's by round-off times this)."""


@dataclass(frozen=True)
class AffineLaw:
    """A command ``u = Kx x + Kw w + u0`` (numbers in SI)."""

    Kx: np.ndarray
    Kw: np.ndarray
    u0: np.ndarray


def affine_law(control: ca.Function, p: np.ndarray) -> AffineLaw | None:
    """The command of a loop's control Function as an affine law, or None.

    Parameters
    ----------
    control : casadi.Function
        ``(x, w, z, t, p) -> (u, z_next)`` (:attr:`ClosedLoop.control`).
    p : numpy.ndarray
        The parameter values.

    Returns
    -------
    AffineLaw or None
        None where the controller has a state, the command depends on time, or its
        Jacobian with respect to ``(x, w)`` is not constant (a limit, a switching law).
    """
    if control.size1_in(2) != 0:
        return None
    x = ca.SX.sym("x", control.size1_in(0))
    w = ca.SX.sym("w", control.size1_in(1))
    t = ca.SX.sym("t")
    try:
        u = control(x, w, ca.SX(0, 1), t, ca.DM(p))[0]
    except RuntimeError:  # pragma: no cover - a control that does not take SX
        return None
    xw = ca.vertcat(x, w)
    J = ca.jacobian(u, xw)
    if ca.depends_on(u, t) or ca.depends_on(J, ca.vertcat(xw, t)):
        return None
    f = ca.Function("affine", [xw], [J, u])
    Jv, u0 = (np.array(v, float) for v in f(np.zeros(xw.numel())))
    if not (np.all(np.isfinite(Jv)) and np.all(np.isfinite(u0))):
        return None
    n = x.numel()
    return AffineLaw(Jv[:, :n], Jv[:, n:], u0.ravel())


@dataclass(frozen=True)
class ModalForm:
    """``A = V Λ V⁻¹`` with one mode of each complex pair.

    Attributes
    ----------
    lam : numpy.ndarray, complex, shape (m,)
        The eigenvalues kept: the real ones and one of each conjugate pair.
    Vq : numpy.ndarray, shape (n, 2 m)
        ``x = Vq q`` for the real modal coordinates ``q`` (the real parts of the kept
        modes, then their imaginary parts).
    Winv : numpy.ndarray, complex, shape (m, n)
        The rows of ``V⁻¹`` of the kept modes: ``ξ = Winv x``.
    condition : float
        The 1-norm condition number of ``V``.
    """

    lam: np.ndarray
    Vq: np.ndarray
    Winv: np.ndarray
    condition: float

    def bound(self, q_max: float) -> float:
        """An upper bound on ``|x|`` for modal coordinates of magnitude at most
        ``q_max``."""
        return float(np.abs(self.Vq).sum(axis=1).max()) * q_max


def modal_form(A: np.ndarray, max_condition: float = MAX_CONDITION) -> ModalForm | None:
    """The :class:`ModalForm` of a real matrix, or None where its eigenvector basis is
    worse conditioned than ``max_condition`` (or defective)."""
    A = np.asarray(A, float)
    n = A.shape[0]
    if n == 0 or not np.all(np.isfinite(A)):
        return None
    lam, V = sl.eig(A)
    pos, neg = lam.imag > 0, lam.imag < 0
    if pos.sum() != neg.sum():  # pragma: no cover - LAPACK returns conjugate pairs
        return None
    try:
        Vinv = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return None
    cond = float(np.linalg.norm(V, 1) * np.linalg.norm(Vinv, 1))
    if not np.isfinite(cond) or cond > max_condition:
        return None
    keep = ~neg
    Vk = V[:, keep]
    scale = np.where(pos[keep], 2.0, 1.0)  # a pair's two modes: twice the real part
    m = int(keep.sum())
    Vq = np.empty((n, 2 * m))
    Vq[:, :m] = Vk.real * scale
    Vq[:, m:] = -Vk.imag * scale
    return ModalForm(lam[keep], Vq, Vinv[keep], cond)


class ModalLoop:
    """The samples of an exact-step loop under an affine command, in modal coordinates.

    Parameters
    ----------
    mats : LoopMatrices
        An exact step (``kind == "exact"``).
    layout : RunLayout
        One step per sample, no controller state, a delay line of one command.
    law : AffineLaw
    form : ModalForm
        Of ``mats.P1 + mats.U1 law.Kx``.
    """

    def __init__(self, mats: LoopMatrices, layout: RunLayout, law: AffineLaw,
                 form: ModalForm):
        self.mats, self.layout, self.law, self.form = mats, layout, law, form
        om = mats.outputs
        # the outputs' linear rows straight from q (the rows that need the plant's own
        # expressions take the states)
        self.outputs_q = None if om.rows else OutputMap(
            om.C @ form.Vq, om.D, om.Dw, om.products, [], None)
        self._KV = np.ascontiguousarray((law.Kx @ form.Vq).T)

    @classmethod
    def build(cls, mats: LoopMatrices | None, layout: RunLayout, control: ca.Function
              ) -> ModalLoop | None:
        """The modal loop of a closed loop's pieces, or None where it has none (see the
        module notes)."""
        if mats is None or mats.kind != "exact" or layout.n_sub != 1 or layout.n_z:
            return None
        if layout.n_buf != mats.n_u:
            return None
        law = affine_law(control, mats.p)
        if law is None:
            return None
        form = modal_form(mats.P1 + mats.U1 @ law.Kx)
        return None if form is None else cls(mats, layout, law, form)

    def forcing_matrix(self, active: np.ndarray) -> np.ndarray:
        """``G`` of the module notes in modal coordinates for the disturbance entries
        ``active`` (rows of ``3 n_a`` values: start, middle, end): shape (m, 3 n_a)."""
        mats, law = self.mats, self.law
        G = mats.forcing_matrix(active).copy()
        na = len(active)
        G[:, :na] += mats.U1 @ law.Kw[:, active]  # the command reads w at the start
        return self.form.Winv @ G

    def run(self, W3: np.ndarray, init: np.ndarray, n_samples, active: np.ndarray
            ) -> list[ColumnRun]:
        """Run every column (arguments as :meth:`~reatool.simulate.engine.MatrixLoop.run`:
        ``W3`` compact, holding the entries ``active``; one step per sample)."""
        mats, lay, form = self.mats, self.layout, self.form
        active = np.asarray(active, int)
        c = init.shape[0]
        S = int(max(n_samples))
        W3 = np.ascontiguousarray(W3[:, :S], float)
        blocks = lay.split(init.T)
        x0, E0, a0 = blocks["x"].T, blocks["E"].T, blocks["a"].T
        Q, U = self.core(W3, x0, active)
        out = []
        for b in range(c):
            n = int(n_samples[b])
            Qb, Ub, Wb = Q[b, :n], U[b, :n], W3[b, :n]
            xf = form.Vq @ Q[b, n]
            q_max = float(np.abs(Qb).max()) if n else 0.0
            bound = form.bound(q_max) if np.isfinite(q_max) else float("nan")
            # the states formed where a divergence is possible, the energy flows or an
            # output needs them; else deferred, and the outputs products with q
            if bound <= BLOWUP and not lay.n_e and self.outputs_q is not None:
                Xb = DeferredOutputs(lambda Qb=Qb: Qb @ form.Vq.T,
                                     lambda i, Qb=Qb: Qb @ form.Vq[i], bound)
                Y = column_outputs(self.outputs_q, Qb, Ub, Wb, active, mats.p)
            else:
                Xb = Qb @ form.Vq.T
                Y = column_outputs(mats.outputs, Xb, Ub, Wb, active, mats.p)
            if lay.n_e:
                E = column_energy(mats, Xb, Ub, Wb, xf, active, E0[b])
            else:
                E = np.zeros((n + 1, 0))
            rec = {"X": Xb, "Y": Y, "U": Ub, "Ework": E[:-1]}
            final = lay.pack(xf, np.zeros(0), Ub[-1], E[-1], a0[b])
            out.append(ColumnRun(rec, final, n))
        return out

    def core(self, W3: np.ndarray, x0: np.ndarray, active: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """The modal coordinates ``Q`` (columns × steps + 1 × 2m) and the inputs ``U``
        (columns × steps × n_u) of every column from its compact disturbance ``W3`` and
        initial state ``x0`` (rows: columns): compiled C where a compiler is there, else
        numpy."""
        form, law = self.form, self.law
        c, S = W3.shape[:2]
        na = len(active)
        m = form.lam.size
        Gc = self.forcing_matrix(active)  # (m, 3 na), complex
        g0 = form.Winv @ (self.mats.U1 @ law.u0)
        Kw = np.zeros((law.u0.size, 3 * na))
        Kw[:, :na] = law.Kw[:, active]  # the command reads w at the step's start
        q0 = x0 @ form.Winv.T
        U = np.empty((c, S, law.u0.size))
        lib = _kernel()
        if lib is None:
            Xi = np.empty((c, S + 1, m), complex)
            Xi[:, 0] = q0
            Xi[:, 1:] = W3 @ Gc.T + g0
            tmp = np.empty((c, m), complex)
            for k in range(S):  # ξ_{k+1} = λ ξ_k + f_k
                np.multiply(Xi[:, k], form.lam, out=tmp)
                Xi[:, k + 1] += tmp
            Q = np.concatenate([Xi.real, Xi.imag], axis=2)
            U[...] = Q[:, :S] @ self._KV + W3 @ Kw.T + law.u0
            return Q, U
        Q = np.empty((c, S + 1, 2 * m))
        Q[:, 0, :m], Q[:, 0, m:] = q0.real, q0.imag
        GT = np.vstack([Gc.real, Gc.imag]).T  # (3 na, 2m): per value of w, its row
        g0r = np.concatenate([g0.real, g0.imag])
        # the forcing of few entries (a ground motion) in the loop, of many (wind on every
        # story) beforehand as one product (BLAS)
        given = 3 * na > FORCING_IN_LOOP
        if given:
            np.matmul(W3, GT, out=Q[:, 1:])
            Q[:, 1:] += g0r
        args = [np.ascontiguousarray(a, float) for a in
                (W3, GT, g0r, np.concatenate([form.lam.real, form.lam.imag]), self._KV.T,
                 Kw, law.u0)]
        lib.modal_run(c, S, m, 3 * na, law.u0.size, int(given),
                      *(a.ctypes.data for a in args), Q.ctypes.data, U.ctypes.data)
        return Q, U


_KERNEL = r"""
#include <stddef.h>
/* Per column b and step k: q_{k+1} = lam q_k + G w_k + g0 (q: the real parts of the
   modes, then their imaginary parts; G w_k + g0 in q_{k+1} already where given) and
   u_k = KV q_k + Kw w_k + u0.  Every inner loop
   runs over contiguous modes (vectorised); the dot products keep 8 partial sums. */
void modal_run(int c, int S, int m, int nf, int nu, int given, const double* W3,
               const double* GT,
               const double* g0, const double* lam, const double* KV, const double* Kw,
               const double* u0, double* Q, double* U) {
  const int m2 = 2 * m;
  const double* restrict lr = lam;
  const double* restrict li = lam + m;
  for (int b = 0; b < c; ++b) {
    const double* wb = W3 + (size_t)b * S * nf;
    double* ub = U + (size_t)b * S * nu;
    const double* q = Q + (size_t)b * (S + 1) * m2;
    for (int k = 0; k < S; ++k, q += m2) {
      const double* w = wb + (size_t)k * nf;
      double* restrict qn = (double*)q + m2;
      const double* restrict re = q;
      const double* restrict im = q + m;
      if (!given) for (int j = 0; j < m2; ++j) qn[j] = g0[j];
      if (!given) for (int a = 0; a < nf; ++a) {
        const double wa = w[a];
        const double* restrict g = GT + (size_t)a * m2;
        for (int j = 0; j < m2; ++j) qn[j] += g[j] * wa;
      }
      for (int j = 0; j < m; ++j) {
        qn[j] += lr[j] * re[j] - li[j] * im[j];
        qn[m + j] += lr[j] * im[j] + li[j] * re[j];
      }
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
  }
}
"""


@functools.cache
def _kernel() -> ctypes.CDLL | None:
    """The compiled step kernel of :meth:`ModalLoop.core` (None without a compiler)."""
    if not compiler_available():
        return None
    try:
        lib = ctypes.CDLL(str(compile_shared(_KERNEL, ("-O3", "-march=native"),
                                             name="reatool_modal")))
    except (ComputationError, OSError):  # pragma: no cover - a compiler that fails
        return None
    lib.modal_run.restype = None
    lib.modal_run.argtypes = [ctypes.c_int] * 6 + [ctypes.c_void_p] * 9
    return lib
