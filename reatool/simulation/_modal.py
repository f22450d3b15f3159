r"""Linear closed loops in modal coordinates: the ``modal`` engine.

A loop whose plant steps exactly (:math:`x^{+} = P_1 x + U_1 u + W_1 w_3`,
:class:`~reatool.simulation._matrices.LoopMatrices`) under a command that is affine in the
state and the disturbance (:math:`u = K_x x + K_w w + u_0`: state feedback, LQR, proportional
feedback and feedforward without limits), with no controller state, no delay and one
integration step per sample, is the linear recurrence

.. math::

    x^{+} = A x + G w_3 + g_0, \qquad A = P_1 + U_1 K_x.

In the eigenvectors of :math:`A = V \Lambda V^{-1}` every mode steps alone,
:math:`\xi^{+} = \lambda \xi + V^{-1}(G w_3 + g_0)`: O(n) per column and step instead of the O(n²)
of the product with ``A``.  The
run keeps the states in real modal coordinates ``q`` (real and imaginary parts of the
real modes and of one mode of each complex pair) and gives them as :math:`x = V_q q` when read
(:class:`~reatool.simulation.result.DeferredOutputs`); the inputs :math:`U = (K_x V_q)\, q + \ldots`
and the outputs :math:`Y = (C V_q)\, q + D U + D_w w` are products with ``q`` directly.  A
record suite read by its peaks never forms the states.

A controller with a state (an estimator: its estimate, the held input, the sensors'
filters and noise generators) is admitted where its state splits into a part :math:`z_l` that
steps linearly with the plant and a part :math:`z_e` that steps on its own (the noise
generators, :class:`StateLaw`): the command and :math:`z_l^{+}` are affine in :math:`(x, z_l, w)`
with a term :math:`h(z_e, t)` (the noise) that is computed beforehand for every sample, an
additional input sequence.  The plant and :math:`z_l` are then one linear sampled system,
stepped in the modes of :math:`\begin{bmatrix} P_1 + U_1 K_x & U_1 K_z \\ Z_x & Z_z \end{bmatrix}`.
An estimator's update with its state matrix (the largest part of its law) is not
differentiated through: the law is taken without that product and the product's matrix
folded in (:func:`state_law`'s ``estimate``); the noise terms are read from the rows of the
estimate, the cheapest to evaluate, every column's generators stepped in one call per sample.

The eigenvector basis must be well conditioned (:data:`MAX_CONDITION`); the results
equal the other engines' to round-off times its condition number.  Where it is not
because eigenvalues repeat or nearly do (the same anti-aliasing filter behind several
sensors, its poles in the loop's filter states and again in the estimate's: a nearly
defective matrix), the loop takes a real block-diagonal form instead,
:math:`A = X \operatorname{diag}(\Lambda, B_1, \ldots) X^{-1}` (:func:`modal_form`):
each cluster of close eigenvalues is one small dense block :math:`B_c` on an orthonormal
basis of its invariant subspace, stepped as :math:`q_c^{+} = B_c q_c + \ldots` (a product
of its size), while the other modes keep their eigenvalues; states, inputs and outputs
are read through :math:`V_q` as above.  A column whose
bound on ``|x|`` (:meth:`ModalForm.bound`) exceeds
:data:`~reatool.simulation.layout.BLOWUP` has its states formed, so that divergence is
found and reported as on the other engines.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sl

from reatool.dynamics.sensors import LCG_MODULUS, gaussian_draws, generator_sequence
from reatool.numerics import (
    affine_part,
    block_diagonal,
    c_source,
    distinct_rows,
    evaluate_into_arrays,
    load_compiled,
)
from reatool.simulation._cloop import FLAGS, FORCING_IN_LOOP
from reatool.simulation._matrices import LoopMatrices, OutputMap, agrees
from reatool.simulation._matrix_loop import ColumnRun, column_outputs, column_run
from reatool.simulation.layout import BLOWUP, RunLayout
from reatool.simulation.result import DeferredOutputs

__all__ = ["AffineLaw", "CLUSTER_TOLERANCES", "MAX_BLOCK", "MAX_CONDITION", "ModalForm",
           "ModalLoop", "StateLaw", "affine_law", "modal_form", "state_law"]

MAX_CONDITION = 1e5
"""The largest 1-norm condition number of the eigenvector basis the modal engine takes
(its results differ from a direct product's by round-off times this)."""


@dataclass(frozen=True)
class AffineLaw:
    """A command :math:`u = K_x x + K_w w + u_0` (numbers in SI)."""

    Kx: np.ndarray
    Kw: np.ndarray
    u0: np.ndarray


def affine_law(control: ca.Function, p: np.ndarray) -> AffineLaw | None:
    r"""The command of a loop's control Function as an affine law, or None.

    Parameters
    ----------
    control : casadi.Function
        ``(x, w, z, t, p) -> (u, z_next)``
        (:attr:`ClosedLoop.control_at_own_command`).
    p : numpy.ndarray
        The parameter values.

    Returns
    -------
    AffineLaw or None
        None where the controller has a state, the command depends on time, its
        Jacobian with respect to ``(x, w)`` is not constant (a limit), or the command
        is not :math:`J \cdot (x, w) + u(0)` at random points (a switching law: ``sign`` and
        branches with constant values have a zero Jacobian).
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
    if ca.depends_on(u, t):
        return None
    part = affine_part(u, ca.vertcat(x, w))
    if part is None:
        return None
    Jv, u0 = part
    n = x.numel()
    return AffineLaw(Jv[:, :n], Jv[:, n:], u0)


SEQUENCE_CHUNK = 500
"""Samples of a :class:`StateLaw`'s free part stepped per call."""


@dataclass(eq=False)
class StateLaw:
    r"""A controller with a state whose command and next state are affine in the plant
    state, the disturbance and the entries ``lin`` of its state, the other entries
    ``exo`` stepping on their own (numbers in SI)::

        [u; zₗ⁺; zₒ⁺] = K [x; zₗ] + Kw w + h(zₑ, t),   zₑ⁺ = g(zₑ, t)

    with :math:`z_o` (``out``) the entries that are affine too but read by nothing (the
    register of the held input where no sensor reads it directly): they are not stepped
    (a mode of their own at zero would be a defective basis), only formed at the end.
    The terms are :math:`h = c + P e` with ``e`` the outputs of :attr:`residual`: where the
    free entries are the sensors' noise generators and ``h`` is affine in their draws,
    ``e`` is the draws (``noise``: the sequence computed at once,
    :func:`~reatool.dynamics.sensors.generator_sequence`); else, where each free entry
    moves ``h`` along a direction of its own, ``e`` is ``h`` at as many rows as there
    are free entries, whose graph is a small part of the law's (:func:`state_law`);
    else ``h`` itself.

    Attributes
    ----------
    K : numpy.ndarray, shape (n_u + n_l + n_o, n_x + n_l)
    Kw : numpy.ndarray, shape (n_u + n_l + n_o, n_w)
    lin, out, exo : numpy.ndarray of int
        The entries of ``z`` that step with the plant, that are formed from it, and
        that step on their own.
    residual : casadi.Function
        :math:`(z_e, t) \mapsto (z_e^{+}, e)`.
    P : numpy.ndarray, shape (n_u + n_l + n_o, n_e')
    c : numpy.ndarray, shape (n_u + n_l + n_o,)
    noise : bool
        Whether :math:`z_e` are noise generators and ``e`` their draws.
    """

    K: np.ndarray
    Kw: np.ndarray
    lin: np.ndarray
    out: np.ndarray
    exo: np.ndarray
    residual: ca.Function
    P: np.ndarray
    c: np.ndarray
    noise: bool = False
    _runs: dict = field(default_factory=dict, repr=False)

    def sequence(self, ze0: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The free part's states and the inputs ``e`` (:math:`h = c + P e`) of every sample
        from ``ze0``.

        Parameters
        ----------
        ze0 : numpy.ndarray, shape (n_e,)
        times : numpy.ndarray, shape (N,)
            The sample instants.

        Returns
        -------
        ZE : numpy.ndarray, shape (N + 1, n_e)
            :math:`z_e` at each sample's start and after the last.
        E : numpy.ndarray, shape (N, n_e')
        """
        ZE, E = self.sequences(np.asarray(ze0, float)[None, :], times)
        return ZE[0], E[0]

    def sequences(self, ze0: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sequence` of several columns at once (the columns of one call stepped
        together: one evaluation of the free part per sample for all of them; columns
        with the same initial state once).

        Parameters
        ----------
        ze0 : numpy.ndarray, shape (columns, n_e)
        times : numpy.ndarray, shape (N,)

        Returns
        -------
        ZE : numpy.ndarray, shape (columns, N + 1, n_e)
        E : numpy.ndarray, shape (columns, N, n_e')
        """
        ze0 = np.asarray(ze0, float)
        c, ne = ze0.shape
        N = int(np.size(times))
        times = np.asarray(times, float).ravel()
        nh = self.residual.size1_out(1)
        if not ne:
            if N not in self._runs:
                self._runs[N] = self.residual.map(N)
            H = self._runs[N](ca.DM.zeros(0, N), ca.DM(times[None, :]))[1]
            H = H.full().reshape(-1, N).T
            return np.zeros((c, N + 1, 0)), np.repeat(H[None], c, axis=0)
        # columns that start from the same free state (the same seeds) step through the
        # same states: stepped once (the same bits: -0.0 is not 0.0 here)
        first, inverse = distinct_rows(ze0)
        if 0 < first.size < c:
            ZE1, E1 = self.sequences(ze0[first], times)
            return ZE1[inverse], E1[inverse]
        if self.noise and _generator_states(ze0):  # every sample at once
            return generator_sequence(ze0, N)
        # accumulated in zₑ, in chunks of samples (a mapaccum of many samples costs more
        # to build than to run), every column in one call per sample; the same
        # evaluations as one column at a time
        ZE, E = np.empty((N + 1, c, ne)), np.empty((N, c, nh))  # sample-major: the
        # layout of a mapaccum's outputs (column-major ne x columns per sample)
        ZE[0] = ze0
        T = np.ascontiguousarray(np.repeat(times, c))
        for k0 in range(0, N, SEQUENCE_CHUNK):
            n = min(N, k0 + SEQUENCE_CHUNK) - k0
            if (c, n) not in self._runs:  # evaluated in place (no conversions), its
                # buffer kept (making one allocates the chunk's work space)
                fn = self._columns(c).mapaccum("sequence", n)
                self._runs[(c, n)] = (fn, *fn.buffer())
            _, buf, run = self._runs[(c, n)]
            buf.set_arg(0, ZE[k0].data)
            buf.set_arg(1, T[k0 * c:(k0 + n) * c].data)
            buf.set_res(0, ZE[k0 + 1:k0 + n + 1].data)
            buf.set_res(1, E[k0:k0 + n].data)
            run()
        ZE, E = ZE.transpose(1, 0, 2), E.transpose(1, 0, 2)
        return ZE, E

    def _columns(self, c: int) -> ca.Function:
        """:attr:`residual` of ``c`` columns side by side as one SX Function (a mapped
        Function's mapaccum costs ten times as much to build)."""
        if c == 1:
            return self.residual
        r = self.residual
        Z, T = ca.SX.sym("z", r.size1_in(0), c), ca.SX.sym("t", 1, c)
        outs = [r(Z[:, b], T[b]) for b in range(c)]
        return ca.Function("residual", [Z, T], [ca.hcat([o[0] for o in outs]),
                                                 ca.hcat([o[1] for o in outs])])


def state_law(control: ca.Function, p: np.ndarray, z0: np.ndarray,
              estimate: np.ndarray | None = None, noise: np.ndarray | None = None
              ) -> StateLaw | None:
    """The command and next state of a controller with a state as a :class:`StateLaw`,
    or None.

    Parameters
    ----------
    control : casadi.Function
        ``(x, w, z, t, p) -> (u, z_next)``
        (:attr:`ClosedLoop.control_at_own_command`); with ``estimate``, ``(u, z_next,
        v)`` where the next state's first entries lack the product ``estimate @ v``
        (the compiled loop's form of an estimator, :meth:`ClosedLoop.law_function`).
    p : numpy.ndarray
        The parameter values.
    z0 : numpy.ndarray
        A state the controller starts from (the free entries at which the law is
        checked to be affine in the others).
    estimate : numpy.ndarray, optional
        The matrix of that product (an estimator's state matrix): the Jacobians and
        terms are those of ``[u; z_next; v]``, a small graph, folded with it.
    noise : numpy.ndarray of int, optional
        The entries of ``z`` that are sensors' noise generators
        (:func:`~reatool.dynamics.sensors.box_muller`): where they are the free entries,
        step as those generators and the terms are affine in their draws, the terms'
        inputs are the draws (checked at a few samples).

    Returns
    -------
    StateLaw or None
        None where the Jacobian of :math:`[u; z_l^{+}]` with respect to :math:`(x, z_l, w)` is not
        constant (a limit, a converter) or the law is not that Jacobian times :math:`(x, z_l,
        w)` plus its value at zero at random points (a switching law).
    """
    nx, nw, nz = (control.size1_in(i) for i in range(3))
    x, w, z = ca.SX.sym("x", nx), ca.SX.sym("w", nw), ca.SX.sym("z", nz)
    t = ca.SX.sym("t")
    try:
        u, zn, *rest = control(x, w, z, t, ca.DM(p))
    except RuntimeError:  # pragma: no cover - a control that does not take SX
        return None
    A = np.zeros((0, 0)) if estimate is None else np.asarray(estimate, float)
    ev: ca.SX = rest[0] if estimate is not None else ca.SX(0, 1)
    ne = A.shape[0]
    xwz = ca.vertcat(x, w, z)
    reads = _pattern(ca.jacobian_sparsity(zn, xwz))
    if ne:  # the product's rows read what v reads
        rv = _pattern(ca.jacobian_sparsity(ev, xwz)).astype(float)
        reads[:ne] |= ((A != 0).astype(float) @ rv) != 0
    # the free entries: read neither the plant, the disturbance nor a stepped entry
    free = ~reads[:, :nx + nw].any(axis=1)
    while True:
        bound = free & reads[:, nx + nw:][:, ~free].any(axis=1)
        if not bound.any():
            break
        free &= ~bound
    lin, exo = np.flatnonzero(~free), np.flatnonzero(free)
    zl, ze = z[lin.tolist()], z[exo.tolist()]
    y = ca.vertcat(u, zn[lin.tolist()], ev)
    nu = u.numel()
    ny = nu + lin.size
    # y of the law = S y here: the rows of the estimate gain A times v's rows
    S = None
    if ne:
        S = np.hstack([np.eye(ny), np.zeros((ny, ne))])
        est = np.flatnonzero(lin < ne)
        S[nu + est, ny:] = A[lin[est]]
    v = ca.vertcat(x, zl, w)
    f = ca.Function("law", [v, ze, t], [y])
    ze0 = np.asarray(z0, float).ravel()[exo]
    # the Jacobian by forward derivatives, one direction per column that may be non-zero
    # (exact as a symbolic one, without building its graph); where their graph reads the
    # point it is taken at a second point too (a limit's differs); below the law at
    # points of many magnitudes (a switching law's Jacobian is zero)
    rng = np.random.default_rng(0)
    const = _constant_jacobian(y, v, ze, t, ze0)
    if const is not None:
        Jv = other = const
    else:
        Jv, other = _jacobians(f, 0, np.column_stack([np.zeros(v.numel()),
                                                      rng.normal(size=v.numel()) * 1e3]), ze0)
    h = ca.substitute(y, v, ca.DM.zeros(v.numel()))
    if not np.all(np.isfinite(Jv)):
        return None
    if not np.all(agrees(other, Jv, np.abs(Jv))):
        return None
    k = 24
    pts = rng.normal(size=(v.numel(), k)) * 10.0 ** rng.uniform(-6, 6, size=k)
    tk = rng.uniform(0, 10, size=(1, k))
    # the law at the points and at v = 0 (its terms h) in one call
    both = f.map(2 * k)(np.hstack([pts, np.zeros_like(pts)]),
                        np.repeat(ze0[:, None], 2 * k, axis=1), np.hstack([tk, tk]))
    both = both.full().reshape(-1, 2 * k)
    got, h0 = both[:, :k], both[:, k:]
    if not (np.all(np.isfinite(got)) and np.all(np.isfinite(h0))):
        return None
    if not np.all(agrees(got, Jv @ pts + h0, np.abs(Jv) @ np.abs(pts) + np.abs(h0)
                         + np.abs(got))):
        return None
    if S is not None:  # the law's Jacobian (a zero column stays exactly zero)
        Jv = S @ Jv
    # the entries nothing reads (their columns zero): formed, not stepped
    col = np.abs(Jv[:, nx:nx + lin.size]).sum(axis=0) != 0
    unread = ~col
    while True:  # an entry read only by unread ones is unread too
        rows = nu + np.flatnonzero(~unread)
        more = ~unread & (np.abs(Jv[np.r_[np.arange(nu), rows]][:, nx:nx + lin.size])
                          .sum(axis=0) == 0)
        if not more.any():
            break
        unread |= more
    keep = np.flatnonzero(~unread)
    order = np.r_[np.arange(nu), nu + keep, nu + np.flatnonzero(unread)]
    cols = np.r_[np.arange(nx), nx + keep]
    Jo = Jv[order]
    n = nx + lin.size
    if S is None:
        h = h[order.tolist()]
        fold = np.eye(h.numel())
    else:  # h of the law = S h here, in the order of its rows
        fold = S[order]
    drawn = None
    if noise is not None and np.array_equal(exo, np.sort(np.asarray(noise, int))):
        drawn = _noise_terms(ze, t, h, zn[exo.tolist()], ze0)
    if drawn is not None:
        Pd, cd, residual = drawn
        return StateLaw(Jo[:, cols], Jo[:, n:], lin[keep], lin[unread], exo, residual,
                        fold @ Pd, fold @ cd, noise=True)
    residual = ca.Function("residual", [ze, t], [zn[exo.tolist()], h])
    P, c = fold, np.zeros(fold.shape[0])
    # the estimate's rows (the product's vector) first: the cheapest to evaluate
    cut = _directions(residual, ze, t, h, zn[exo.tolist()], ze0,
                      None if S is None else np.arange(ny, ny + ne))
    if cut is not None:
        rows, P, c = cut
        P, c = (P, c) if S is None else (fold @ P, fold @ c)
        residual = ca.Function("residual", [ze, t], [zn[exo.tolist()], h[rows.tolist()]])
    return StateLaw(Jo[:, cols], Jo[:, n:], lin[keep], lin[unread], exo, residual, P, c)


def _pattern(sp: ca.Sparsity) -> np.ndarray:
    """A sparsity pattern as a dense boolean array."""
    out = np.zeros(sp.shape, bool)
    rows, cols = sp.get_triplet()
    out[rows, cols] = True
    return out


def _constant_jacobian(y: ca.SX, v: ca.SX, ze: ca.SX, t: ca.SX, ze0: np.ndarray
                       ) -> np.ndarray | None:
    r""":math:`\partial y / \partial v` of :math:`y(v, z_e, t)` at :math:`(z_e^0, 0)` where
    its forward derivative's graph does not read ``v`` (a constant Jacobian), else None.

    The directional derivative is one small graph of the seed alone (no point, no
    nominal output as inputs), evaluated along every unit direction: the same tangents,
    in the same order, as :func:`_jacobians` at any point."""
    n, ny = v.numel(), y.numel()
    seed = ca.SX.sym("s", n)
    d = ca.jtimes(y, v, seed)
    if ca.depends_on(d, v):
        return None
    if not (n and ny):
        return np.zeros((ny, n))
    g = ca.Function("tangent", [seed, ze, t], [ca.densify(d)]).map(n)
    return evaluate_into_arrays(g, [np.eye(n), np.repeat(np.asarray(ze0, float)[:, None], n,
                                                            axis=1), np.zeros((1, n))])[0]


def _jacobians(f: ca.Function, i: int, V: np.ndarray, ze: np.ndarray) -> list[np.ndarray]:
    r""":math:`\partial f / \partial (\text{input } i)` of :math:`f(v, z_e, t)` at
    :math:`(v, z_e, 0)` for each column ``v`` of ``V``, by forward derivatives (one per
    column of the Jacobian) evaluated numerically,
    every direction at every point in one mapped call.  Not reverse ones: a term and its
    exact cancellation (a reading's direct term of the held input and the estimator's
    model of it) give a zero tangent, but adjoints summed in another order leave
    round-off where the column is zero (the register nothing reads)."""
    n = f.size1_in(i)
    ny = f.size1_out(0)
    npt = V.shape[1]
    if n == 0 or ny == 0:
        return [np.zeros((ny, n)) for _ in range(npt)]
    k = n

    def free(m: int):  # the free state, every column (as the input's shape: no entries
        # make a 1 x 0 input that a numpy array does not fit)
        return (np.repeat(ze[:, None], m, axis=1) if f.nnz_in(1)
                else ca.DM.zeros(f.size1_in(1), f.size2_in(1) * m))

    y0 = f.map(npt)(V, free(npt), np.zeros((1, npt)))
    y0 = y0.full().reshape(ny, npt)
    args = [np.repeat(V, k, axis=1), free(k * npt), np.zeros((1, k * npt)),
            np.repeat(y0, k, axis=1)]
    seeds: list = [ca.DM.zeros(f.size1_in(j), f.size2_in(j) * k * npt) for j in range(3)]
    seeds[i] = np.tile(np.eye(n), npt)
    out = f.forward(1).map(k * npt)(*args, *seeds).full().reshape(ny, npt, n)
    return [out[:, j] for j in range(npt)]


NOISE_POINTS = 6
"""The samples beyond the draws' number at which :func:`_noise_terms` checks its terms."""


def _generator_states(g: np.ndarray) -> bool:
    """Whether every entry is a noise generator's state: a whole number in
    :math:`[1, m - 1]` (else the free part is stepped through its graph)."""
    g = np.asarray(g, float)
    return bool(np.all((g >= 1) & (g < LCG_MODULUS) & (g == np.floor(g))))


def _noise_terms(ze, t, h, ze_next, ze0: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, ca.Function] | None:
    r"""``(P, c, residual)`` with :math:`h(z_e) = c + P\,d(z_e)`, ``d`` the standard
    normal draws of noise generators in the states :math:`z_e`
    (:func:`~reatool.dynamics.sensors.box_muller`) and ``residual`` :math:`(z_e, t)
    \mapsto (z_e^{+}, d)`; or None where :math:`z_e` do not step as those generators from
    ``ze0`` or ``h`` is not affine in their draws (at the samples they step through)
    or reads the time."""
    ne = ze.numel()
    g0 = np.asarray(ze0, float)
    if not ne or ca.depends_on(h, t) or ca.depends_on(ze_next, t) or not _generator_states(g0):
        return None
    k = ne + 1 + NOISE_POINTS
    G, D = generator_sequence(g0[None, :], k)
    G, D = G[0], D[0]
    step = ca.Function("g", [ze], [ze_next, h]).map(k)
    zn_, hv = (v.full().T for v in step(G[:k].T))
    if not np.array_equal(zn_, G[1:]) or not np.all(np.isfinite(hv)):
        return None
    X = np.linalg.lstsq(np.hstack([np.ones((k, 1)), D]), hv, rcond=None)[0]
    c, P = X[0], X[1:].T
    got = c + D @ P.T
    if not np.all(agrees(got, hv, np.abs(c) + np.abs(D) @ np.abs(P.T) + np.abs(hv))):
        return None
    return P, c, ca.Function("residual", [ze, t], [ze_next, gaussian_draws(ze)])


def _directions(residual: ca.Function, ze, t, h, ze_next, ze0: np.ndarray,
                prefer: np.ndarray | None = None):
    r"""``(rows, P, c)`` with
    :math:`h(z_e) = c + P\,(h(z_e)_{\mathrm{rows}} - c_{\mathrm{rows}})` where each free entry
    moves ``h``
    along a direction of its own (checked at the states the free part
    steps through from ``ze0``), or None (``h`` reads the time, a direction that turns,
    fewer rows than free entries that tell them apart)."""
    ne = ze.numel()
    if ne == 0 or ne >= h.numel() or ca.depends_on(h, t):
        return None
    step = ca.Function("g", [ze], [ze_next, h])
    points, hs = [np.asarray(ze0, float)], []
    for _ in range(6):  # states the generators pass through
        zn_, hv = step(points[-1])
        hs.append(hv.full().ravel())
        points.append(zn_.full().ravel())
    # the Jacobian at the first point by forward derivatives along each free entry
    seed = ca.SX.sym("s", ne)
    tangent = ca.Function("tangent", [seed, ze], [ca.jtimes(h, ze, seed)])
    D = tangent.map(ne)(np.eye(ne), points[0]).full()
    if not np.all(np.isfinite(D)) or np.any(np.abs(D).sum(axis=0) == 0):
        return None
    D = D / np.abs(D).max(axis=0)
    rows = _cheap_rows(D, ne, np.zeros(0, int) if prefer is None else prefer)
    DR = D[rows]
    if np.linalg.cond(DR) > 1e6:
        return None
    P = D @ np.linalg.inv(DR)
    P[rows] = np.eye(ne)
    c = hs[0]
    for hv in hs[1:]:  # the directions hold along the generators' states
        e = hv[rows] - c[rows]
        got = c + P @ e
        if not np.all(agrees(got, hv, np.abs(c) + np.abs(P) @ np.abs(e) + np.abs(hv))):
            return None
    return rows, P, c - P @ c[rows]


CHEAP_CONDITION = 1e3
"""The condition of the rows :func:`_cheap_rows` takes among the cheapest ones."""


def _cheap_rows(D: np.ndarray, ne: int, prefer: np.ndarray) -> np.ndarray:
    """``ne`` rows of ``D`` (the directions, one column per free entry) that tell the
    free entries apart: among the rows ``prefer`` where some of them are conditioned
    within :data:`CHEAP_CONDITION` (an estimate's rows: the noise through a few gains,
    where a command reads it through the whole law — the rows are evaluated at every
    sample), else the best of all (pivoted QR)."""
    cand = prefer[np.abs(D[prefer]).sum(axis=1) > 0]
    if cand.size >= ne:
        _, _, piv = sl.qr(D[cand].T, pivoting=True)
        rows = np.sort(cand[piv[:ne]])
        if np.linalg.cond(D[rows]) <= CHEAP_CONDITION:
            return rows
    _, _, piv = sl.qr(D.T, pivoting=True)
    return np.sort(piv[:ne])


@dataclass(frozen=True)
class ModalForm:
    r""":math:`A = V \Lambda V^{-1}` with one mode of each complex pair, or the real
    block-diagonal form :math:`A = X \operatorname{diag}(\Lambda, B_1, \ldots) X^{-1}` where
    clusters of close or repeated eigenvalues are kept together as small dense blocks
    :math:`B_c` (:func:`modal_form`).

    Attributes
    ----------
    lam : numpy.ndarray, complex, shape (m,)
        The eigenvalues kept as modes: the real ones and one of each conjugate pair.
    Vq : numpy.ndarray, shape (n, 2 m + n_b)
        :math:`x = V_q q` for the real modal coordinates ``q`` (the real parts of the kept
        modes, then their imaginary parts, then the blocks' coordinates).
    Winv : numpy.ndarray, complex, shape (m, n)
        The rows of ``V⁻¹`` of the kept modes: :math:`\xi = W^{-1} x`.
    condition : float
        The 1-norm condition number of ``V`` (block form: of ``X`` in the balanced
        coordinates of :func:`modal_form`, which differ by exact powers of two).
    blocks : tuple of numpy.ndarray
        The dense blocks :math:`B_c` (square, real), in the order of their coordinates.
    Wb : numpy.ndarray, shape (n_b, n)
        The rows of :math:`X^{-1}` of the blocks' coordinates (real).
    """

    lam: np.ndarray
    Vq: np.ndarray
    Winv: np.ndarray
    condition: float
    blocks: tuple[np.ndarray, ...] = ()
    Wb: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def n_block(self) -> int:
        """The blocks' coordinates: the sum of their sizes."""
        return sum(b.shape[0] for b in self.blocks)

    @property
    def size(self) -> int:
        """The real modal coordinates: ``2 m + n_b``."""
        return 2 * self.lam.size + self.n_block

    def bound(self, q_max: float) -> float:
        """An upper bound on ``|x|`` for modal coordinates of magnitude at most
        ``q_max``."""
        return float(np.abs(self.Vq).sum(axis=1).max()) * q_max

    def columns(self, M: np.ndarray) -> np.ndarray:
        """The real modal coordinates of the columns (or the vector) ``M`` (rows: the
        states): shape (``size``,) + ``M.shape[1:]``."""
        xi = self.Winv @ M
        parts = [xi.real, xi.imag]
        if self.blocks:
            parts.append(self.Wb @ M)
        return np.concatenate(parts)

    def rows(self, X: np.ndarray) -> np.ndarray:
        """The real modal coordinates of the rows of ``X`` (columns: the states): shape
        (rows, ``size``)."""
        xi = X @ self.Winv.T
        parts = [xi.real, xi.imag]
        if self.blocks:
            parts.append(X @ self.Wb.T)
        return np.hstack(parts)

    def block_matrix(self) -> np.ndarray:
        """The blocks as one block-diagonal matrix (``n_b`` × ``n_b``)."""
        return block_diagonal(*self.blocks)


CLUSTER_TOLERANCES = (1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 0.1)
"""The distances between eigenvalues (relative to the spectral radius) within which the
block form keeps them in one cluster, tried in turn until its transform is conditioned
within the bound (:func:`modal_form`)."""

MAX_BLOCK = 24
"""The largest cluster (real dimension) the block form takes: a larger dense block
costs the product with the whole matrix that the other engines make."""


def modal_form(A: np.ndarray, max_condition: float = MAX_CONDITION,
               kind: str = "auto") -> ModalForm | None:
    r"""The :class:`ModalForm` of a real matrix, or None where neither form's transform
    is conditioned within ``max_condition``.

    The diagonal form takes the eigenvectors (the 1-norm condition of ``V``).  Where
    they are worse conditioned (repeated or close eigenvalues of a nearly defective
    matrix: the same filter in the loop and in its estimate), the block form keeps
    clusters of eigenvalues together: on the balanced matrix :math:`D^{-1} A D` (``D``
    powers of two: an exact scaling of the states), eigenvalues closer than a distance
    (:data:`CLUSTER_TOLERANCES`, the least that gives a conditioned transform) form a
    cluster whose invariant subspace's orthonormal basis (the ordered real Schur form)
    and its block :math:`B_c` (that Schur form's leading block) replace the
    eigenvectors; single real eigenvalues and single conjugate pairs stay modes of
    their own.  A cluster of more than :data:`MAX_BLOCK` is refused, and so is a form
    without a cluster (the eigenvectors the diagonal form refused).  The columns of
    the transform are scaled to a unit 1-norm in the balanced coordinates, where its
    condition is taken: rounding in :math:`x = D (X_b q)` is that of :math:`X_b q`,
    the scaling being exact (the 8-story LQG behind filtered accelerometers: 5e4
    there, its eigenvectors' 5.7e10).

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
    max_condition : float
        The largest condition taken.
    kind : {"auto", "diagonal", "block"}
        ``auto``: the diagonal form where it is conditioned within the bound, else the
        block form; or only the one named.

    Returns
    -------
    ModalForm or None
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    if n == 0 or not np.all(np.isfinite(A)):
        return None
    if kind not in ("auto", "diagonal", "block"):
        raise ValueError(f"kind must be auto, diagonal or block, got {kind!r}")
    lam, V = sl.eig(A)
    if (lam.imag > 0).sum() != (lam.imag < 0).sum():  # pragma: no cover - LAPACK
        return None  # returns conjugate pairs
    if kind != "block":
        form = _diagonal_form(lam, V, max_condition)
        if form is not None or kind == "diagonal":
            return form
    return _block_form(A, lam, V, max_condition)


def _conditioned_inverse(X: np.ndarray, max_condition: float
                         ) -> tuple[np.ndarray, float] | None:
    """The inverse of a transform and its 1-norm condition number, or None where it is
    singular or worse conditioned than ``max_condition``."""
    try:
        Xinv = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return None
    cond = float(np.linalg.norm(X, 1) * np.linalg.norm(Xinv, 1))
    if not np.isfinite(cond) or cond > max_condition:
        return None
    return Xinv, cond


def _diagonal_form(lam: np.ndarray, V: np.ndarray, max_condition: float
                   ) -> ModalForm | None:
    """The eigenvector form of :func:`modal_form` from the eigenvalues and eigenvectors
    (None: worse conditioned, defective)."""
    n = V.shape[0]
    pos, neg = lam.imag > 0, lam.imag < 0
    inverse = _conditioned_inverse(V, max_condition)
    if inverse is None:
        return None
    Vinv, cond = inverse
    keep = ~neg
    Vk = V[:, keep]
    scale = np.where(pos[keep], 2.0, 1.0)  # a pair's two modes: twice the real part
    m = int(keep.sum())
    Vq = np.empty((n, 2 * m))
    Vq[:, :m] = Vk.real * scale
    Vq[:, m:] = -Vk.imag * scale
    return ModalForm(lam[keep], Vq, Vinv[keep], cond)


def _block_form(A: np.ndarray, lam: np.ndarray, V: np.ndarray, max_condition: float
                ) -> ModalForm | None:
    """The block form of :func:`modal_form` from ``A``'s eigenvalues and eigenvectors
    (None: no cluster tolerance gives a conditioned transform)."""
    B, (d, _) = sl.matrix_balance(A, permute=False, separate=True)
    V = V / d[:, None]  # the balanced matrix's eigenvectors (an exact scaling)
    # the members: a real eigenvalue, or a conjugate pair (LAPACK: the one with the
    # positive imaginary part first, its conjugate next)
    members = [[i, i + 1] if lam[i].imag > 0 else [i] for i in range(lam.size)
               if lam[i].imag >= 0]
    rho = max(float(np.abs(lam).max()), np.finfo(float).tiny)
    T, Z = sl.schur(B, output="real")
    rows = np.diag(T).astype(complex)  # the eigenvalue of each row of T
    pair = np.flatnonzero(np.diag(T, -1) != 0)
    im = np.sqrt(np.abs(T[pair, pair + 1] * T[pair + 1, pair]))
    rows[pair] += 1j * im
    rows[pair + 1] -= 1j * im
    tried: set = set()
    for tol in CLUSTER_TOLERANCES:
        groups = _clusters(lam, members, tol * rho)
        key = tuple(tuple(i for m in g for i in m) for g in groups)
        if max(len(k) for k in key) > MAX_BLOCK:  # and at every larger distance
            return None
        if key in tried:
            continue
        tried.add(key)
        form = _assembled(B, d, lam, V, (T, Z, rows), groups, tol * rho, max_condition)
        if form is not None and form.blocks:  # without a cluster: the eigenvectors,
            return form  # which the diagonal form refused
    return None


def _clusters(lam: np.ndarray, members: list[list[int]], tol: float) -> list[list[list[int]]]:
    """The members (lists of eigenvalue indices) grouped by single linkage: two in one
    group where their eigenvalues (of a pair the one of positive imaginary part) are
    within ``tol``."""
    reps = np.array([lam[m[0]] for m in members])
    parent = np.arange(reps.size)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = int(parent[i])
        return i

    close = np.abs(reps[:, None] - reps[None, :]) <= tol
    for i, j in zip(*np.nonzero(np.triu(close, 1)), strict=True):
        parent[root(int(i))] = root(int(j))
    roots = np.array([root(i) for i in range(reps.size)])
    return [[members[k] for k in np.flatnonzero(roots == r)] for r in np.unique(roots)]


def _assembled(B: np.ndarray, d: np.ndarray, lam: np.ndarray, V: np.ndarray,
               schur: tuple[np.ndarray, np.ndarray, np.ndarray],
               groups: list[list[list[int]]], tol: float, max_condition: float
               ) -> ModalForm | None:
    """The block form of the balanced matrix ``B`` (:math:`A = D B D^{-1}`, ``d`` the
    diagonal of ``D``) for the clusters ``groups`` of its eigenvalues ``lam``
    (eigenvectors ``V``; ``schur``: its real Schur form ``T``, ``Z`` and the eigenvalue
    of each row of ``T``), or None (a cluster's Schur form not separable, the transform
    worse conditioned than ``max_condition``)."""
    n = B.shape[0]
    T, Z, rows = schur
    nearest = np.abs(rows[:, None] - lam[None, :]).argmin(axis=1)  # per row of T
    modes: list[int] = []  # the eigenvalues kept as modes (a pair's first)
    single: list[int] = []  # their columns, a pair's both
    bases, blocks = [], []
    for g in groups:
        idx = [i for m in g for i in m]
        if len(g) == 1 and not (len(idx) == 2 and 2 * abs(lam[idx[0]].imag) <= tol):
            modes.append(idx[0])
            single.extend(idx)
            continue
        # the cluster's rows of T (their eigenvalue nearest one of it) moved to the top
        select = np.isin(nearest, idx).astype(np.int32)
        k = len(idx)
        Tk, Zk, *_, m, _, _, info = sl.lapack.dtrsen(select, T, Z, job="N")
        if info != 0 or m != k:
            return None
        s = 1.0 / np.abs(Zk[:, :k]).sum(axis=0)  # unit 1-norm columns
        bases.append(Zk[:, :k] * s)
        blocks.append(Tk[:k, :k] * (s[None, :] / s[:, None]))
    Vs = V[:, single]
    Vs = Vs / np.abs(Vs).sum(axis=0)
    X = np.hstack([Vs, *bases]) if bases else Vs
    inverse = _conditioned_inverse(X, max_condition)
    if inverse is None:
        return None
    Xinv, cond = inverse
    XA, XinvA = X * d[:, None], Xinv / d[None, :]  # back to A's states (exact)
    pos = {j: c for c, j in enumerate(single)}
    kept = [pos[j] for j in modes]
    Vk = XA[:, kept]
    scale = np.where(lam[modes].imag > 0, 2.0, 1.0)
    m, nb = len(modes), n - len(single)
    Vq = np.empty((n, 2 * m + nb))
    Vq[:, :m] = Vk.real * scale
    Vq[:, m:2 * m] = -Vk.imag * scale
    Vq[:, 2 * m:] = XA[:, len(single):].real
    return ModalForm(lam[modes], Vq, XinvA[kept].astype(complex), cond, tuple(blocks),
                     np.ascontiguousarray(XinvA[len(single):].real))


class ModalLoop:
    """The samples of an exact-step loop under an affine command, in modal coordinates.

    Parameters
    ----------
    mats : LoopMatrices
        An exact step (``kind == "exact"``).
    layout : RunLayout
        One step per sample, a delay line of one command.
    law : AffineLaw
        The command; with a controller state, on the stepped state :math:`[x; z_l]` (its
        ``u0`` zero: the constant is the state law's ``h``).
    form : ModalForm
        Of ``mats.P1 + mats.U1 law.Kx``, or with a controller state of
        :meth:`state_matrix`.
    state : StateLaw, optional
        The controller state's law (None: no controller state).
    """

    def __init__(self, mats: LoopMatrices, layout: RunLayout, law: AffineLaw,
                 form: ModalForm, state: StateLaw | None = None):
        self.mats, self.layout, self.law, self.form = mats, layout, law, form
        self.state = state
        self.Vx = form.Vq[:mats.n_x]  # the plant's states of the modal coordinates
        self.Vz = form.Vq[mats.n_x:]  # the controller's stepped states
        om = mats.outputs
        # the outputs' linear rows straight from q (the rows that need the plant's own
        # expressions take the states)
        self.outputs_q = None if om.rows else OutputMap(
            om.C @ self.Vx, om.D, om.Dw, om.products, [], None)
        self._KV = np.ascontiguousarray((law.Kx @ form.Vq).T)
        self._bound = float(np.abs(self.Vx).sum(axis=1).max()) if self.Vx.size else 0.0

    @staticmethod
    def admits(mats: LoopMatrices | None, layout: RunLayout) -> bool:
        """Whether a loop's structure admits the modal engine: an exact step, one step
        per sample, a delay line of one command (whether the command is affine, the
        controller state splits as :class:`StateLaw` and the modes are well conditioned
        is :meth:`build`'s to find)."""
        return (mats is not None and mats.kind == "exact" and layout.n_sub == 1
                and layout.n_buf == mats.n_u)

    @classmethod
    def build(cls, mats: LoopMatrices | None, layout: RunLayout, control: ca.Function,
              z0: np.ndarray | None = None, estimate: np.ndarray | None = None,
              noise: np.ndarray | None = None) -> ModalLoop | None:
        """The modal loop of a closed loop's pieces, or None where it has none (see the
        module notes).

        Parameters
        ----------
        mats : LoopMatrices or None
        layout : RunLayout
        control : casadi.Function
            ``(x, w, z, t, p) -> (u, z_next)``.
        z0 : numpy.ndarray, optional
            The controller's initial state (default zero; see :func:`state_law`).
        estimate : numpy.ndarray, optional
            An estimator's state matrix whose product ``control`` leaves out (see
            :func:`state_law`).
        noise : numpy.ndarray of int, optional
            The controller state's noise generators (see :func:`state_law`).

        Returns
        -------
        ModalLoop or None
        """
        if mats is None or not cls.admits(mats, layout):
            return None
        if layout.n_z == 0:
            law = affine_law(control, mats.p)
            if law is None:
                return None
            form = modal_form(mats.P1 + mats.U1 @ law.Kx)
            return None if form is None else cls(mats, layout, law, form)
        state = state_law(control, mats.p, np.zeros(layout.n_z) if z0 is None else z0,
                          estimate, noise)
        if state is None:
            return None
        nu = mats.n_u
        law = AffineLaw(state.K[:nu], state.Kw[:nu], state.c[:nu])
        form = modal_form(cls.state_matrix(mats, state))
        return None if form is None else cls(mats, layout, law, form, state)

    @staticmethod
    def state_matrix(mats: LoopMatrices, state: StateLaw) -> np.ndarray:
        r""":math:`\begin{bmatrix} P_1 + U_1 K_x & U_1 K_z \\ Z_x & Z_z \end{bmatrix}`: one
        sample of the plant and the controller's stepped state :math:`[x; z_l]`."""
        nx, nu = mats.n_x, mats.n_u
        n = state.K.shape[1]
        A = np.zeros((n, n))
        A[:nx, :nx] = mats.P1
        A[:nx] += mats.U1 @ state.K[:nu]
        A[nx:] = state.K[nu:nu + n - nx]
        return A

    def _stacked(self, M: np.ndarray) -> np.ndarray:
        """Rows on the plant's states, with the controller's stepped states' rows (zero)
        below them."""
        extra = self.form.Vq.shape[0] - M.shape[0]
        return np.concatenate([M, np.zeros((extra,) + M.shape[1:])]) if extra else M

    def forcing_matrix(self, active: np.ndarray) -> np.ndarray:
        """``G`` of the module notes in real modal coordinates
        (:meth:`ModalForm.columns`) for the disturbance entries ``active`` (rows of
        ``3 n_a`` values: start, middle, end): shape (2m + n_b, 3 n_a)."""
        mats, law = self.mats, self.law
        G = self._stacked(mats.forcing_matrix(active).copy())
        na = len(active)
        G[:mats.n_x, :na] += mats.U1 @ law.Kw[:, active]  # the command reads w at the start
        if self.state is not None:  # and so does the controller's next state
            nl = G.shape[0] - mats.n_x
            G[mats.n_x:, :na] += self.state.Kw[mats.n_u:mats.n_u + nl][:, active]
        return self.form.columns(G)

    def sequence_matrix(self, P: np.ndarray) -> np.ndarray:
        """The inputs ``e`` of a :class:`StateLaw`'s terms ``h`` (:math:`h = c + P e`) in
        real modal coordinates: ``(Winv [[U1, 0], [0, I]]) P`` (and ``Wb``'s rows), shape
        (2m + n_b, n_e')."""
        mats, form = self.mats, self.form
        nl = form.Vq.shape[0] - mats.n_x
        M = np.zeros((mats.n_x + nl, mats.n_u + nl))
        M[:mats.n_x, :mats.n_u] = mats.U1
        M[mats.n_x:, mats.n_u:] = np.eye(nl)
        xi = (form.Winv @ M) @ P
        parts = [xi.real, xi.imag]
        if form.blocks:
            parts.append((form.Wb @ M) @ P)
        return np.concatenate(parts)

    def run(self, W3: np.ndarray, init: np.ndarray, n_samples, active: np.ndarray,
            times: np.ndarray | None = None) -> list[ColumnRun]:
        """Run every column (arguments as :meth:`~reatool.simulation._matrix_loop.MatrixLoop.run`:
        ``W3`` compact, holding the entries ``active``; one step per sample; ``times``
        the sample instants, for a :class:`StateLaw`'s terms ``h``, default from 0 at
        the exact step's ``dt``).

        The call steps every column for its inputs, its final state and the bound on its
        states; a column's modal coordinates are kept where the forcing was computed
        beforehand (wind on every story), else stepped again, with the same arithmetic,
        when its states or outputs are first read (a ground motion: the stepping costs
        less than keeping them)."""
        mats, lay, form, law = self.mats, self.layout, self.form, self.law
        active = np.asarray(active, int)
        c = init.shape[0]
        S = int(max(n_samples))
        W3 = np.ascontiguousarray(W3[:, :S], float)
        blocks = lay.split(init.T)
        x0, E0, a0 = blocks["x"].T, blocks["E"].T, blocks["a"].T
        steps = [int(n) for n in n_samples]
        st, H, ZE = self.state, None, None
        if st is not None:  # the free part of the controller state and its terms h
            z0 = blocks["z"].T
            if times is None:
                times = np.arange(S) * mats.dt
            ZE, H = st.sequences(z0[:, st.exo], np.asarray(times[:S], float))
            H = np.ascontiguousarray(H)
            x0 = np.hstack([x0, z0[:, st.lin]])
        Q, U, q_last, q_max = self.core(W3, x0, active, steps, store=False, H=H)

        @functools.cache
        def buffer() -> np.ndarray:  # one allocation for the columns stepped again (its
            # pages are touched column by column, as they are read)
            return np.empty((c, S + 1, form.size))

        out = []
        Vx = self.Vx
        for b in range(c):
            n = steps[b]
            Ub, Wb = U[b, :n], W3[b, :n]
            xf = Vx @ q_last[b]
            qf = q_last[b]
            bound = self._bound * q_max[b] if np.isfinite(q_max[b]) else float("nan")
            if Q is not None:
                qs = Q[b, :n]

                def coords(qs=qs):
                    return qs
            else:
                coords = self._restepped(W3[b:b + 1], x0[b:b + 1], active, n,
                                         lambda b=b: buffer()[b:b + 1])
            # the states formed where a divergence is possible, the energy flows or an
            # output needs them; else deferred, and the outputs products with q
            if bound <= BLOWUP and not lay.n_e and self.outputs_q is not None:
                Xb = DeferredOutputs(lambda q=coords: q() @ Vx.T,
                                     lambda i, q=coords: q() @ Vx[i], bound)
                Y = column_outputs(self.outputs_q, coords, Ub, Wb, active, mats.p)
            else:
                with np.errstate(over="ignore", invalid="ignore"):
                    Xb = coords() @ Vx.T
                bad = np.flatnonzero(~(np.abs(Xb) <= BLOWUP).all(axis=1))
                if bad.size and bad[0] > 0:  # diverged: the column ends where the other
                    n = int(bad[0])  # engines end it (the bad state its final state)
                    xf, Xb, Ub, Wb = Xb[n], Xb[:n], Ub[:n], Wb[:n]
                    qf = coords()[n]
                Y = column_outputs(mats.outputs, Xb, Ub, Wb, active, mats.p)
            zf = np.zeros(0)
            if st is not None:  # the controller state after the column's last sample
                assert ZE is not None and H is not None
                zf = np.empty(lay.n_z)
                zf[st.lin] = self.Vz @ qf
                zf[st.exo] = ZE[b][n]
                if st.out.size:  # formed from the last sample's stepped state
                    r = np.arange(law.u0.size + st.lin.size, st.K.shape[0])
                    q1 = coords()[n - 1]
                    zf[st.out] = (st.K[r] @ (form.Vq @ q1) + st.Kw[r][:, active]
                                  @ Wb[n - 1, :active.size] + st.c[r]
                                  + st.P[r] @ H[b, n - 1])
            out.append(column_run(mats, lay, Xb, Y, Ub, Wb, active,
                                  (xf, zf, Ub[-1]), E0[b], a0[b], n))
        return out

    def _restepped(self, W3b: np.ndarray, x0b: np.ndarray, active: np.ndarray, n: int,
                   slot: Callable[[], np.ndarray]):
        """``coords() -> q`` (n × 2m + n_b) of one column, stepped again into ``slot()``
        (1 × steps + 1 × 2m + n_b) when first called."""

        @functools.cache
        def coords() -> np.ndarray:
            return self.core(W3b, x0b, active, [n], store=True, out=slot())[0][0, :n]

        return coords

    def core(self, W3: np.ndarray, x0: np.ndarray, active: np.ndarray,
             n_steps: Sequence[int], store: bool = True, out: np.ndarray | None = None,
             H: np.ndarray | None = None
             ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
        """Step every column from its compact disturbance ``W3`` and initial state ``x0``
        (rows: columns; with a :class:`StateLaw` :math:`[x; z_l]`) for its ``n_steps``:
        compiled C where a compiler is there, else numpy.  ``out``: where to keep ``Q``
        (columns × steps + 1 × 2m + n_b, C-contiguous).  ``H``: a :class:`StateLaw`'s
        terms (columns × steps × (n_u + n_l)), further inputs of the steps (the forcing then
        computed beforehand).

        Returns
        -------
        Q : numpy.ndarray (columns × steps + 1 × 2m + n_b) or None
            The modal coordinates at every step (compiled: None unless ``store`` or the
            forcing was computed beforehand; numpy: always).
        U : numpy.ndarray (columns × steps × n_u)
            The inputs (rows past a column's steps undefined).
        q_last : numpy.ndarray (columns × 2m + n_b)
            The coordinates after each column's last step.
        q_max : numpy.ndarray (columns,)
            The largest magnitude of a coordinate over each column's steps (before the
            last; not finite where one is not).
        """
        form, law = self.form, self.law
        c, S = W3.shape[:2]
        na = len(active)
        m, mt = form.lam.size, form.size
        Gr = self.forcing_matrix(active)  # (2m + n_b, 3 na)
        g = self._stacked(self.mats.U1 @ law.u0)
        Kw = np.zeros((law.u0.size, 3 * na))
        Kw[:, :na] = law.Kw[:, active]  # the command reads w at the step's start
        if H is not None:  # the terms h = c + P e, e further inputs: u reads its rows of
            st, nu, nx = self.state, law.u0.size, self.mats.n_x  # them, zₗ⁺ the others
            assert st is not None
            nh = form.Vq.shape[0] - nx + nu
            W3 = np.concatenate([W3, H[:, :S]], axis=2)
            Gr = np.hstack([Gr, self.sequence_matrix(st.P[:nh])])
            Kw = np.hstack([Kw, st.P[:nu]])
            g[nx:] += st.c[nu:nh]
        g0r = form.columns(g)
        q0 = form.rows(x0)
        U = np.empty((c, S, law.u0.size))
        steps = np.ascontiguousarray(n_steps, np.int32)
        lib = _kernel()
        if lib is None:
            Xi = np.empty((c, S + 1, m), complex)
            Xi[:, 0] = q0[:, :m] + 1j * q0[:, m:2 * m]
            Gc = Gr[:m] + 1j * Gr[m:2 * m]
            Xi[:, 1:] = W3 @ Gc.T + (g0r[:m] + 1j * g0r[m:2 * m])
            tmp = np.empty((c, m), complex)
            for k in range(S):  # ξ_{k+1} = λ ξ_k + f_k
                np.multiply(Xi[:, k], form.lam, out=tmp)
                Xi[:, k + 1] += tmp
            parts = [Xi.real, Xi.imag]
            if form.blocks:  # the blocks' coordinates: q_{k+1} = B q_k + f_k
                Qb = np.empty((c, S + 1, mt - 2 * m))
                Qb[:, 0] = q0[:, 2 * m:]
                Qb[:, 1:] = W3 @ Gr[2 * m:].T + g0r[2 * m:]
                BT = form.block_matrix().T
                for k in range(S):
                    Qb[:, k + 1] += Qb[:, k] @ BT
                parts.append(Qb)
            Q = np.concatenate(parts, axis=2)
            U[...] = Q[:, :S] @ self._KV + W3 @ Kw.T + law.u0
            q_last = np.array([Q[b, n] for b, n in enumerate(steps)])
            q_max = np.array([np.abs(Q[b, :n]).max() if n else 0.0
                              for b, n in enumerate(steps)])
            q_max[~np.isfinite(q_last).all(axis=1)] = np.nan
            return Q, U, q_last, q_max
        GT = Gr.T  # (3 na + n_e', 2m + n_b): per value of w (and term input), its row
        # the forcing of few entries (a ground motion) in the loop, of many (wind on every
        # story) beforehand as one product (BLAS), kept in Q; with the terms' inputs Q is
        # kept (stepping a column again would need them)
        given = W3.shape[2] > FORCING_IN_LOOP
        Q = None
        if store or given or H is not None:
            Q = np.empty((c, S + 1, mt)) if out is None else out
        if given:
            np.matmul(W3, GT, out=Q[:, 1:])
            Q[:, 1:] += g0r
        q_last, q_max = np.empty((c, mt)), np.empty(c)
        sizes = np.array([b.shape[0] for b in form.blocks], np.int32)
        packed = np.concatenate([np.zeros(0)] + [b.ravel() for b in form.blocks])
        args = [np.ascontiguousarray(a, float) for a in
                (W3, GT, g0r, np.concatenate([form.lam.real, form.lam.imag]), packed,
                 self._KV.T, Kw, law.u0, q0)]
        lib.modal_run(c, S, m, sizes.size, W3.shape[2], law.u0.size, int(given),
                      steps.ctypes.data, sizes.ctypes.data, *(a.ctypes.data for a in args),
                      None if Q is None else Q.ctypes.data, q_last.ctypes.data,
                      q_max.ctypes.data, U.ctypes.data)
        return Q, U, q_last, q_max


@functools.cache
def _kernel() -> ctypes.CDLL | None:
    """The compiled step kernel of :meth:`ModalLoop.core` (None without a compiler)."""
    return load_compiled(c_source("modal.c"), FLAGS, "reatool_modal", "modal_run",
                         [ctypes.c_int] * 7 + [ctypes.c_void_p] * 15)
