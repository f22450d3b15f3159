r"""Stationary RMS responses of a linear closed loop under random ground motion and wind.

The loop of a run — the plant linearised at rest, :math:`\dot x = A x + B u + H w`,
:math:`y = C x + D u + D_w w`, and a controller whose sampled command is affine in the state
and the measured disturbance, :math:`u_k = K_x x_k + K_w w_k` (passive, state feedback, LQR,
proportional, feedforward; no limits) held over the sample time
:math:`T_s = n_\mathrm{sub} \cdot \mathrm{d}t` — is
augmented with the shaping filter of each stationary ground excitation
(:class:`~reatool.excitation.stochastic.ShapingFilter`: :math:`\dot z = A_f z + B_f n`,
:math:`a_g = C_f z`, ``n`` white with two-sided intensity ``S0``), which enters ``w`` along
the plant's ground loading ``g``: with :math:`\xi = (x, z)`,

.. math::

    \dot\xi = A_a \xi + B_a u + G_a n, \quad
    A_a = \begin{bmatrix} A & H g C_f \\ 0 & A_f \end{bmatrix}, \quad
    B_a = \begin{bmatrix} B \\ 0 \end{bmatrix}, \quad
    G_a = \begin{bmatrix} 0 \\ B_f \end{bmatrix}, \quad
    u_k = K_a \xi_k, \quad K_a = [K_x,\ K_w g C_f].

White ground acceleration (``kind = "white-noise"``, a filter with no states and
:math:`a_g = n`) enters the plant directly: its column of ``G_a`` is ``[H g; 0]``, so that
:math:`Q(\tau)` below is the exact integral of the white noise over the step.  An output with a
direct feedthrough of it (:math:`D_w g \ne 0`: a relative acceleration) has an infinite variance
and is skipped with that reason (refused as an rms objective); a controller that measures
it (:math:`K_w g \ne 0`) is refused.

A turbulent wind (:class:`~reatool.excitation.turbulence.TurbulentWind`) enters the
same way through the rational low-rank model of its floor forces
(:mod:`reatool.excitation.wind_filter`: :math:`\dot z = A_f z + B_f n`, :math:`F = C_f z`, ``n`` of
unit two-sided intensity) along the plant's wind loading ``L`` (:math:`w = L F`), with
``g C_f`` replaced by ``L C_f``.  The model is fitted at the structure's fundamental
frequency (the lowest natural frequency of ``A``) and its coherence modes are chosen,
and its error measured, on the generalised forces of the three lowest modes of the
plant (``Re`` and ``Im`` of :math:`\psi_j^{\mathsf H} H L` for the left eigenvectors :math:`\psi_j`
of ``A``); the
error is stated in :attr:`StationaryResponse.method` and ``fit_error``.  Its mean part
(``mean = true``) adds the static response :math:`\bar y` of the loop to the mean forces
:math:`\bar w = L \bar F` (:math:`(A + B K_x) \bar x = -(H + B K_w) \bar w`): the mean square of an
output is then
:math:`\bar y^{2} + \sigma^{2}` (and Isserlis' formula for the products takes the means).

Over one step :math:`\tau` with ``u`` held the exact discretisation is
:math:`\xi(t + \tau) = \Phi(\tau)\,\xi(t) + \Gamma(\tau)\,u + e`, :math:`\Phi = e^{A_a \tau}`,
:math:`\Gamma = \int_0^\tau e^{A_a s}\,\mathrm{d}s\, B_a`, and the noise's part ``e``
is Gaussian with covariance

.. math::

    Q(\tau) = \int_0^\tau e^{A_a s} G_a (2\pi S_0) G_a^{\mathsf T}
    e^{A_a^{\mathsf T} s}\,\mathrm{d}s

(Van Loan's block exponential; the factor 2π: :math:`E[n(t)\,n(t + s)] = 2\pi S_0\,\delta(s)` for a
two-sided intensity per rad/s).  The sampled loop :math:`\xi_{k+1} = M \xi_k + e_k`,
:math:`M = \Phi(T_s) + \Gamma(T_s) K_a`, has the stationary covariance
:math:`P = M P M^{\mathsf T} + Q(T_s)` (the
discrete Lyapunov equation) where its spectral radius is below one.  The outputs a run
records at the ``n_sub`` steps of a sample, :math:`y(t_k + j\,\mathrm{d}t) = L_j \xi_k + C_a e_j`,
:math:`L_j = C_a (\Phi(j\,\mathrm{d}t) + \Gamma(j\,\mathrm{d}t) K_a) + D K_a`,
:math:`C_a = [C, D_w g C_f]`, have the
covariances :math:`\Sigma_j = L_j P L_j^{\mathsf T} + C_a Q(j\,\mathrm{d}t) C_a^{\mathsf T}`; the
stationary mean square of an
output over a run is the mean of :math:`\Sigma_j` over ``j`` (what the ergodic RMS of a long run
converges to).  An output that is the product of two linear ones (an actuator's power,
force × stroke velocity) is Gaussian-quadratic: :math:`E[ab] = \Sigma_{ab}` and, by Isserlis'
theorem, :math:`E[(ab)^{2}] = \Sigma_{aa} \Sigma_{bb} + 2 \Sigma_{ab}^{2}`.

An actuator delay of ``D`` steps: step ``j`` of a sample applies the command of
:math:`o_j = -\lfloor (j - D)/n_\mathrm{sub} \rfloor` samples before (:meth:`ClosedLoop.offset
<reatool.simulation.closed_loop.ClosedLoop.offset>`); the sampled state then carries the
last :math:`m = \max_j o_j` commands, :math:`\eta_k = (\xi_k, u_{k-1}, \ldots, u_{k-m})`, each step
is
:math:`\xi \leftarrow \Phi(\mathrm{d}t)\,\xi + \Gamma(\mathrm{d}t)\,u_{k-o_j} + e` and ``M`` the map
of :math:`\eta_k` to :math:`\eta_{k+1}`.

A controller that reads sensors (an estimator: ``kind = "lqg"``, ``"h2"``, ``estimator =
"kalman"`` or ``"observer"``; a proportional law on a sensor) with a linear law on the
readings is part of the sampled loop (:mod:`reatool.analysis.reading_loop`): the sampled
state :math:`\eta_k = (\xi_k, \zeta_k, s_k, u_{k-1}, \ldots, u_{k-m})` adds the
controller's state :math:`\zeta`, the sensors' filters ``s`` and at least the previous
command (the sensors read it), the readings' white noise :math:`v_k` (covariance ``R``:
noise² per sample, plus a converter's step²/12) enters through :math:`M_v`,
:math:`P = M P M^{\mathsf T} + Q_e + M_v R M_v^{\mathsf T}`, and the steps' outputs carry it
through the command.  :attr:`StationaryResponse.rms_without_noise` is the same loop's RMS
with the noise off.  A bias or a mean wind gives the loop a mean,
:math:`\bar\eta = M \bar\eta + b`.

What the analysis refuses (:class:`NotLinearLoop`, one line): force or power limits, a
controller that is not affine or has a state (sliding, MPC, learning) other than a linear
law on sensors' readings, a saturating sensor, a converter whose reading reaches its
range or whose step exceeds the reading's RMS, a plant that is
not linear (Bouc–Wen stories; ``nonlinear = true`` on a nonlinear plant), an actuator
model other than the ideal one, events.  Those loops need a Monte
Carlo of ``reatool run`` with the stochastic excitation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla

from reatool.analysis.reading_loop import (
    MONTE_CARLO,
    NotLinearLoop,
    ReadingLoop,
    reading_loop,
    reading_rows,
    reads_sensors,
)
from reatool.errors import ComputationError, InputError
from reatool.excitation.stochastic import StochasticRecord
from reatool.excitation.turbulence import TurbulentWind
from reatool.simulation.actuator import Actuator
from reatool.simulation.closed_loop import ClosedLoop
from reatool.simulation.design import design
from reatool.simulation.options import RunOptions

__all__ = ["StationaryResponse", "NotLinearLoop", "stationary_response", "loop_model",
           "LoopModel", "stochastic_excitations", "discretise", "linear_law", "MONTE_CARLO",
           "LYAPUNOV_ACCEPT", "LinearLoop", "linear_loop", "fundamental_frequency",
           "modal_force_shapes", "WIND_SHAPES", "REFINE_STEPS", "CONVERTER_SIGMAS", "stein"]

MARGINAL = 1e-10
"""A sampled loop whose spectral radius is within this of one has no stationary response
(an undamped mode or an integrator, such as a Bouc–Wen story linearised at rest, lands
either side of one by round-off)."""

VAN_LOAN_DECAY = 10.0
"""Above this fastest decay rate × step, :func:`discretise` integrates the noise's
covariance over a halved step and doubles it (``e^{10}`` is the growth Van Loan's block
may carry at full precision)."""

LYAPUNOV_ACCEPT = 1e-8
"""The largest residual of the discrete Lyapunov equation accepted, entry by entry
relative to ``sqrt(P_ii P_jj) + |Q_ij|``."""


WIND_SHAPES = 3
"""Modes of the plant whose generalised forces a wind model is fitted on."""

REFINE_STEPS = 3
"""Corrections of a Stein solution whose residual is above :data:`LYAPUNOV_ACCEPT`, each
from its residual in extended precision."""

CONVERTER_SIGMAS = 4.0
"""A converter whose reading's stationary mean plus this many RMS reaches its range
clips too often for the rounding-noise model (a Gaussian beyond 4 RMS: 6e-5 of the
samples)."""


@dataclass
class LoopModel:
    r"""The augmented continuous loop of :mod:`reatool.analysis.covariance` (SI).

    Attributes
    ----------
    A, B, G : numpy.ndarray
        :math:`\dot\xi = A \xi + B u + G n`, :math:`\xi = (x, z)`.
    W : numpy.ndarray
        Covariance intensity of ``n``: :math:`\mathrm{diag}(2\pi S_{0,i})`.
    K : numpy.ndarray
        :math:`u_k = K \xi_k`.
    C, D : numpy.ndarray
        The outputs' linear map: :math:`y = C \xi + D u`.
    n_x : int
        Plant states (the first of :math:`\xi`).
    products : list of (int, int, int)
        ``(r, a, b)``: output ``r`` is ``y_a y_b``.
    nonlinear_rows : list of int
        Outputs neither linear nor products (not computed).
    wind_filters : list of WindFilter
        The rational models of the turbulent winds (their errors).
    mean_w : numpy.ndarray or None
        The mean disturbance :math:`\bar w` of the winds' mean forces (None: zero).
    feedthrough_rows : list of int
        Outputs with a direct feedthrough of white noise (infinite variance).
    reader : ReadingLoop or None
        A controller that reads sensors (:mod:`reatool.analysis.reading_loop`; ``K`` is
        then zero and the law is this).
    GC : numpy.ndarray or None
        The disturbance of the filters' states, :math:`w = G_C z` (with a reader).
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    W: np.ndarray
    K: np.ndarray
    C: np.ndarray
    D: np.ndarray
    n_x: int
    products: list = field(default_factory=list)
    nonlinear_rows: list = field(default_factory=list)
    wind_filters: list = field(default_factory=list)
    mean_w: np.ndarray | None = None
    feedthrough_rows: list = field(default_factory=list)
    reader: ReadingLoop | None = None
    GC: np.ndarray | None = None


@dataclass
class StationaryResponse:
    """The stationary response of one controller's loop.

    Attributes
    ----------
    controller : str
    outputs : list of str
        Every output of the plant.
    rms : dict
        ``{output: RMS}`` (SI) of the outputs computed (linear ones and products).
    mean : dict
        ``{output: mean}`` of the product outputs (the others have zero mean).
    skipped : dict
        ``{output: reason}`` of the outputs not computed.
    covariance : numpy.ndarray
        Output covariance averaged over the sample's steps (linear outputs; product
        and skipped rows hold what their linear maps give).
    state_covariance : numpy.ndarray
        ``P``: the augmented state ``(x, z)`` at the sample instants.
    spectral_radius : float
        Of the sampled loop ``M``.
    method : str
    fit_error : float or None
        The largest relative error of a turbulent wind's rational model (None: no
        wind; :mod:`reatool.excitation.wind_filter`).
    rms_without_noise : dict or None
        ``{output: RMS}`` of the same loop with the sensors' noise off (the same
        controller): the loss from noisy measurement is ``rms`` against it (None: a
        controller without sensors).
    """

    controller: str
    outputs: list[str]
    rms: dict[str, float]
    mean: dict[str, float]
    skipped: dict[str, str]
    covariance: np.ndarray
    state_covariance: np.ndarray
    spectral_radius: float
    method: str
    fit_error: float | None = None
    rms_without_noise: dict[str, float] | None = None

    def as_json(self) -> dict:
        """``{"controller", "rms", "method"}`` (SI), plus ``"mean"`` (the products', and
        every output's under a mean wind), ``"skipped"`` where not empty and
        ``"fit_error"`` under turbulent wind and ``"rms_without_noise"`` for a controller
        that reads sensors.

    Returns
    -------
    dict
        JSON-safe, SI.
    """
        out: dict = {"controller": self.controller, "rms": dict(self.rms),
                     "method": self.method}
        if self.mean:
            out["mean"] = dict(self.mean)
        if self.skipped:
            out["skipped"] = dict(self.skipped)
        if self.fit_error is not None:
            out["fit_error"] = self.fit_error
        if self.rms_without_noise is not None:
            out["rms_without_noise"] = dict(self.rms_without_noise)
        return out


def stochastic_excitations(excitations: Sequence) -> list[StochasticRecord | TurbulentWind]:
    """The excitations as stationary random ground motions and turbulent winds, or
    InputError.

    Parameters
    ----------
    excitations : sequence

    Returns
    -------
    list of StochasticRecord or TurbulentWind
    """
    excitations = list(excitations)
    if not excitations:
        raise InputError("no excitation: covariance analysis needs a stochastic ground "
                         "motion (kind = \"kanai-tajimi\", \"clough-penzien\" or "
                         "\"white-noise\") or a turbulent wind", key="excitation")
    for i, ex in enumerate(excitations):
        if isinstance(ex, TurbulentWind):
            continue
        if not isinstance(ex, StochasticRecord) or ex.process is None:
            what = getattr(ex, "name", "") or type(ex).__name__
            raise InputError(f"{what} is not a stochastic excitation: the stationary RMS "
                             "needs every load as a shaping filter (kind = \"kanai-tajimi\", "
                             "\"clough-penzien\", \"white-noise\" or \"turbulent-wind\")",
                             key=f"excitation[{i + 1}].kind")
    return excitations


_EIG: dict = {}
"""The last eigen-decomposition of :func:`_eig` (a wind's fit asks for it twice)."""


def _eig(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and left eigenvectors of ``A``, the last one remembered."""
    key = (A.shape, A.tobytes())
    if _EIG.get("key") != key:
        lam, left = sla.eig(A, left=True, right=False)
        _EIG.clear()
        _EIG.update(key=key, value=(lam, left))
    return _EIG["value"]


def fundamental_frequency(A: np.ndarray) -> float:
    r"""The lowest natural frequency [Hz] of :math:`\dot x = A x`: :math:`\min |\lambda| / 2\pi`
    over the oscillatory eigenvalues (over all where none is).

    Parameters
    ----------
    A : numpy.ndarray

    Returns
    -------
    float
    """
    lam = _eig(A)[0]
    osc = lam[np.abs(lam.imag) > 1e-9 * np.maximum(np.abs(lam), 1e-300)]
    pick = osc if osc.size else lam[np.abs(lam) > 0]
    if not pick.size:
        raise InputError("the plant has no natural frequency to fit the wind model at")
    return float(np.min(np.abs(pick)) / (2 * np.pi))


def modal_force_shapes(A: np.ndarray, EL: np.ndarray, count: int = WIND_SHAPES
                       ) -> np.ndarray:
    r"""How floor forces excite the ``count`` lowest oscillatory modes of :math:`\dot x = A x`.

    Parameters
    ----------
    A : numpy.ndarray
        ``(n, n)``.
    EL : numpy.ndarray
        ``(n, n_levels)``: the forces' input matrix.
    count : int
        Modes (complex pairs).

    Returns
    -------
    numpy.ndarray, shape (n_levels, 2 count)
        ``Re`` and ``Im`` of :math:`\psi_j^{\mathsf H} E L` (:math:`\psi_j` the left eigenvectors),
        each mode's pair scaled to unit norm.
    """
    lam, left = _eig(A)
    osc = np.flatnonzero(lam.imag > 1e-9 * np.maximum(np.abs(lam), 1e-300))
    osc = osc[np.argsort(np.abs(lam[osc]))][:count]
    if not osc.size:
        osc = np.argsort(np.abs(lam))[:count]
    cols = []
    for j in osc:
        g = left[:, j].conj() @ EL
        g = g / max(np.linalg.norm(g), 1e-300)
        cols += [g.real, g.imag]
    return np.array(cols).T


def loop_model(loop: ClosedLoop, excitations: Sequence[StochasticRecord | TurbulentWind]
               ) -> LoopModel:
    """The augmented continuous loop of a linear closed loop and its excitations' filters.

    Parameters
    ----------
    loop : ClosedLoop
        A loop of a designed controller.
    excitations : sequence of StochasticRecord or TurbulentWind

    Returns
    -------
    LoopModel

    Raises
    ------
    NotLinearLoop
        The loop is not linear or has parts the analysis does not model.
    """
    plant = loop.plant
    reads = reads_sensors(loop.controller)
    ll = linear_loop(loop, law=False) if reads else linear_loop(loop)
    reader = reading_loop(loop) if reads else None
    A, B, H, Kx, Kw, nx = ll.A, ll.B, ll.H, ll.Kx, ll.Kw, ll.A.shape[0]
    if reader is not None and reader.Cy.shape[1] != nx:
        raise NotLinearLoop(f"controller {loop.controller.name!r}: its sensors read a plant "
                            f"state of another size than the loop's; {MONTE_CARLO}")
    blocks = []  # per excitation (A_f, B_f, w-map of its states, noise intensity)
    winds = []
    mean_w = np.zeros(plant.n_w)
    for ex in excitations:
        if isinstance(ex, TurbulentWind):
            L = np.asarray(plant.wind_loading(ex.direction, ex.position), float)
            EL = H @ L
            wf = ex.shaping_filter(fundamental_frequency(A),
                                   shapes=modal_force_shapes(A, EL))
            winds.append(wf)
            blocks.append((wf.A, wf.B, L @ wf.C, 2.0 * np.pi * np.eye(wf.rank),
                           np.zeros((plant.n_w, wf.rank))))
            mean_w += L @ ex.mean_forces
            continue
        f = ex.process
        if f is None:
            raise InputError("an excitation without its shaping filter", key="excitation")
        g = np.asarray(plant.ground_loading(getattr(ex, "direction", None)), float)
        blocks.append((f.A, f.B, np.outer(g, f.C[0]), np.array([[2.0 * np.pi * f.intensity]]),
                       np.outer(g, f.D[0])))
    nz = sum(b[0].shape[0] for b in blocks)
    nn = sum(b[1].shape[1] for b in blocks)
    Af = np.zeros((nz, nz))
    Bf = np.zeros((nz, nn))
    GC = np.zeros((plant.n_w, nz))  # w = GC z + GD n
    GD = np.zeros((plant.n_w, nn))
    W = np.zeros((nn, nn))
    i = k = 0
    for a_f, b_f, gc, w, gd in blocks:
        m, r = a_f.shape[0], b_f.shape[1]
        Af[i:i + m, i:i + m] = a_f
        Bf[i:i + m, k:k + r] = b_f
        GC[:, i:i + m] = gc
        W[k:k + r, k:k + r] = w
        GD[:, k:k + r] = gd
        i, k = i + m, k + r
    feed = []
    if np.any(GD) and reader is not None:
        scale = 1e-12 * np.abs(GD).max() * max(np.abs(reader.Fy).max(initial=0.0),
                                                 np.abs(reader.Kw).max(initial=0.0), 1e-300)
        if (np.abs(reader.Fy @ GD).max(initial=0.0) > scale
                or np.abs(reader.Kw @ GD).max(initial=0.0) > scale):
            raise NotLinearLoop(f"controller {loop.controller.name!r}: its sensors read the "
                                "white-noise ground acceleration directly: the reading has "
                                "an infinite variance (use a shaping filter, kind = "
                                "\"kanai-tajimi\")")
    if np.any(GD):
        if np.any(Kw @ GD):
            raise NotLinearLoop(f"controller {loop.controller.name!r} measures the white-noise "
                                "ground acceleration: its sampled value has an infinite "
                                "variance (use a shaping filter, kind = \"kanai-tajimi\")")
        direct = np.abs(ll.Dw @ GD).max(axis=1)
        feed = [int(r) for r in np.flatnonzero(direct > 1e-12 * max(direct.max(), 1e-300))]
    Aa = np.block([[A, H @ GC], [np.zeros((nz, nx)), Af]])
    Ba = np.vstack([B, np.zeros((nz, B.shape[1]))])
    Ga = np.vstack([H @ GD, Bf])
    Ka = np.hstack([Kx, Kw @ GC])
    Ca = np.hstack([ll.C, ll.Dw @ GC])
    return LoopModel(Aa, Ba, Ga, W, Ka, Ca, ll.D, nx, ll.products, ll.nonlinear_rows,
                     winds, mean_w if np.any(mean_w) else None, feed, reader, GC)


def _static(loop: ClosedLoop, mean_w: np.ndarray) -> np.ndarray:
    """The outputs at the loop's equilibrium under the constant disturbance ``mean_w``."""
    ll = linear_loop(loop)
    M = ll.A + ll.B @ ll.Kx
    try:
        x = np.linalg.solve(M, -(ll.H + ll.B @ ll.Kw) @ mean_w)
    except np.linalg.LinAlgError:
        raise NotLinearLoop(f"controller {loop.controller.name!r}: the loop has no static "
                            "equilibrium under the mean wind; use mean = false") from None
    u = ll.Kx @ x + ll.Kw @ mean_w
    return ll.C @ x + ll.D @ u + ll.Dw @ mean_w


@dataclass
class LinearLoop:
    r"""A linear closed loop's continuous plant and sampled law (SI).

    Attributes
    ----------
    A, B, H : numpy.ndarray
        :math:`\dot x = A x + B u + H w` (the linearisation at rest).
    C, D, Dw : numpy.ndarray
        :math:`y = C x + D u + D_w w` (the loop's output rows).
    Kx, Kw : numpy.ndarray
        :math:`u_k = K_x x_k + K_w w_k`.
    products : list of (int, int, int)
        ``(r, a, b)``: output ``r`` is ``y_a y_b``.
    nonlinear_rows : list of int
        Outputs neither linear nor products.
    """

    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Dw: np.ndarray
    Kx: np.ndarray
    Kw: np.ndarray
    products: list = field(default_factory=list)
    nonlinear_rows: list = field(default_factory=list)


def linear_loop(loop: ClosedLoop, *, law: bool = True) -> LinearLoop:
    """The matrices of a linear closed loop, or :class:`NotLinearLoop`.

    Parameters
    ----------
    loop : ClosedLoop
        A loop of a designed controller.
    law : bool
        False: only the plant's part (``Kx``, ``Kw`` zero), for a controller whose law
        :func:`~reatool.analysis.reading_loop.reading_loop` reads.

    Returns
    -------
    LinearLoop

    Raises
    ------
    NotLinearLoop
        The loop is not linear or has parts the analysis does not model.
    """
    c, opt = loop.controller, loop.options
    name = f"controller {c.name!r}"
    if not loop.linear:
        raise NotLinearLoop(f"{name}: the plant is not linear (hysteresis, or nonlinear = "
                            f"true on a nonlinear plant); {MONTE_CARLO}")
    if type(loop.actuator) is not Actuator:
        raise NotLinearLoop(f"{name}: its actuator model is not the ideal one; "
                            f"{MONTE_CARLO}")
    if opt.force_limit is not None or opt.power_limit is not None:
        raise NotLinearLoop(f"{name}: force and power limits are not linear; {MONTE_CARLO}")
    mats = loop.matrices
    if mats is None or mats.kind != "exact":
        raise NotLinearLoop(f"{name}: the loop has no exact linear step; {MONTE_CARLO}")
    if not law:
        return _plant_matrices(loop, np.zeros((loop.plant.n_u, loop.lin.A.shape[0])),
                               np.zeros((loop.plant.n_u, loop.plant.n_w)))
    if not c.symbolic:
        raise NotLinearLoop(f"{name} (kind {c.kind}) is not a linear law; "
                            f"{MONTE_CARLO}")
    if loop.control.size1_in(2) != 0:
        raise NotLinearLoop(f"{name} (kind {c.kind}) has a state of its own (an estimator, "
                            f"a filter or a memory), not a static law of the state; "
                            f"{MONTE_CARLO}")
    gains = linear_law(loop.control, loop.p)
    if gains is None:
        raise NotLinearLoop(f"{name} (kind {c.kind}, with its limits) is not a "
                            f"linear law of the state; {MONTE_CARLO}")
    return _plant_matrices(loop, *gains)


def _plant_matrices(loop: ClosedLoop, Kx: np.ndarray, Kw: np.ndarray) -> LinearLoop:
    """The plant's matrices of a loop checked linear, with the law ``(Kx, Kw)``."""
    mats = loop.matrices
    assert mats is not None  # checked by linear_loop
    lin, om = loop.lin, mats.outputs
    A = np.asarray(lin.A, float)
    nx = A.shape[0]
    B = np.asarray(lin.B, float).reshape(nx, -1)
    H = np.asarray(lin.H, float).reshape(nx, -1)
    return LinearLoop(A, B, H, np.asarray(om.C, float), np.asarray(om.D, float),
                      np.asarray(om.Dw, float), np.asarray(Kx, float), np.asarray(Kw, float),
                      list(om.products), list(om.rows))


def linear_law(control: ca.Function, p: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """A loop's sampled command as :math:`u = K_x x + K_w w`, or None.

    Parameters
    ----------
    control : casadi.Function
        ``(x, w, z, t, p) -> (u, z_next)``, the limited command of one sample
        (:attr:`ClosedLoop.control <reatool.simulation.closed_loop.ClosedLoop.control>`).
    p : numpy.ndarray
        The parameter values.

    Returns
    -------
    (Kx, Kw) or None
        None where the controller has a state, the command depends on time, its Jacobian
        with respect to ``(x, w)`` is not constant (a limit, a switch), it is not zero at
        rest, or it is not :math:`K_x x + K_w w` at random points of several magnitudes.
    """
    if control.size1_in(2) != 0:
        return None
    x = ca.SX.sym("x", control.size1_in(0))
    w = ca.SX.sym("w", control.size1_in(1))
    t = ca.SX.sym("t")
    try:
        u = control(x, w, ca.SX(0, 1), t, ca.DM(p))[0]
    except RuntimeError:  # a control that does not take SX
        return None
    xw = ca.vertcat(x, w)
    J = ca.jacobian(u, xw)
    if ca.depends_on(u, t) or ca.depends_on(J, ca.vertcat(xw, t)):
        return None
    f = ca.Function("linear_law", [xw], [J, u])
    Jv, u0 = (np.array(v, float) for v in f(np.zeros(xw.numel())))
    if not (np.all(np.isfinite(Jv)) and np.all(u0 == 0.0)):
        return None
    rng = np.random.default_rng(0)
    for scale in (1e-3, 1.0, 1e3):
        pt = rng.normal(size=xw.numel()) * scale
        got = np.array(f(pt)[1], float).ravel()
        if not np.allclose(got, Jv @ pt, rtol=1e-9, atol=1e-12 * (np.abs(Jv) @ np.abs(pt))
                           .max(initial=0.0)):
            return None
    n = x.numel()
    return Jv[:, :n], Jv[:, n:]


def discretise(A: np.ndarray, B: np.ndarray, G: np.ndarray, W: np.ndarray, tau: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Exact step of :math:`\dot\xi = A \xi + B u + G n` over ``tau`` with ``u`` held and ``n``
    white of covariance intensity ``W`` (:math:`E[n(t)\,n(s)^{\mathsf T}] = W \delta(t - s)`).

    Parameters
    ----------
    A, B, G, W : numpy.ndarray
    tau : float
        [s].

    Returns
    -------
    Phi, Gamma, Q : numpy.ndarray
        :math:`e^{A\tau}`, :math:`\int_0^\tau e^{As}\,\mathrm{d}s\,B` and
        :math:`\int_0^\tau e^{As} G W G^{\mathsf T} e^{A^{\mathsf T}s}\,\mathrm{d}s`.
    """
    n, m = A.shape[0], B.shape[1]
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * tau)
    Phi, Gamma = E[:n, :n], E[:n, n:]
    # Van Loan's block holds e^{-Aτ}, which overflows where a mode decays much faster than
    # the step (a stiff model's high modes): then Q over τ/2^k, doubled k times
    # (Q(2t) = Φ(t) Q(t) Φ(t)ᵀ + Q(t))
    fastest = float(np.max(-np.linalg.eigvals(A).real, initial=0.0)) * tau if n else 0.0
    k = int(np.ceil(np.log2(fastest))) if fastest > VAN_LOAN_DECAY else 0
    h = tau / 2.0**k
    V = sla.expm(np.block([[-A, G @ W @ G.T], [np.zeros((n, n)), A.T]]) * h)
    Ph = Phi if k == 0 else sla.expm(A * h)
    Q = Ph @ V[:n, n:]  # Van Loan (1978): F22ᵀ F12
    for _ in range(k):
        Q = Ph @ Q @ Ph.T + Q
        Ph = Ph @ Ph
    return Phi, Gamma, 0.5 * (Q + Q.T)


def _covariances(model: LoopModel, dt: float, offsets: Sequence[int]
                 ) -> tuple[list[np.ndarray], np.ndarray, float]:
    r"""The output covariances at the steps of a sample, ``P`` and :math:`\rho` of the sampled loop.

    ``offsets[j]``: which command acts in step ``j`` (0: this sample's, 1: the previous
    one's …; the actuator delay line, :meth:`ClosedLoop.offset`).  The sampled state is
    :math:`\eta_k = (\xi_k, u_{k-1}, \ldots, u_{k-m})`, ``m = max(offsets)``.
    """
    P1, G1, Q1 = discretise(model.A, model.B, model.G, model.W, dt)
    n, nu = model.A.shape[0], model.B.shape[1]
    m = max(offsets)
    ne = n + m * nu
    U = []  # the command of each delay-line entry as rows of η
    for o in range(m + 1):
        r = np.zeros((nu, ne))
        if o == 0:
            r[:, :n] = model.K
        else:
            r[:, n + (o - 1) * nu:n + o * nu] = np.eye(nu)
        U.append(r)
    Xi = np.hstack([np.eye(n), np.zeros((n, m * nu))])
    Q = np.zeros((n, n))
    steps = []
    for o in offsets:
        steps.append((Xi, Q, o))
        Xi, Q = P1 @ Xi + G1 @ U[o], P1 @ Q @ P1.T + Q1
    M = np.zeros((ne, ne))
    M[:n] = Xi
    if m:
        M[n:n + nu] = U[0]
        M[n + nu:, n:n + (m - 1) * nu] = np.eye((m - 1) * nu)
    Qe = np.zeros((ne, ne))
    Qe[:n, :n] = 0.5 * (Q + Q.T)
    rho = float(np.max(np.abs(np.linalg.eigvals(M)))) if ne else 0.0
    if not rho < 1.0 - MARGINAL:
        return [], np.full((ne, ne), np.nan), rho
    P = stein(M, Qe)
    out = []
    for Xj, Qj, o in steps:
        L = model.C @ Xj + model.D @ U[o]
        S = L @ P @ L.T + model.C @ Qj @ model.C.T
        out.append(0.5 * (S + S.T))
    return out, P, rho


def _stein_residual(M: np.ndarray, P: np.ndarray, Q: np.ndarray, dtype
                    ) -> tuple[float, np.ndarray]:
    """The largest residual of :math:`P = M P M^T + Q` relative to the scale of each
    entry, and the residual (computed in ``dtype``)."""
    Ml, Pl, Ql = (np.asarray(a, dtype) for a in (M, P, Q))
    R = np.asarray(Ml @ Pl @ Ml.T + Ql - Pl, float)
    d = np.sqrt(np.abs(np.diag(P)))
    scale = np.outer(d, d) + np.abs(Q)
    Ra = np.abs(R)
    return float(np.max(np.where(scale > 0, Ra / np.where(scale > 0, scale, 1.0), Ra))), R


def stein(M: np.ndarray, Q: np.ndarray) -> np.ndarray:
    r""":math:`P = M P M^{\mathsf T} + Q` for a stable ``M``, solved on the balanced
    :math:`T^{-1} M T` (states
    of very different scales: metres beside newtons of a delay line), refined from its
    residual in extended precision where that is above :data:`LYAPUNOV_ACCEPT`
    (at most :data:`REFINE_STEPS` times) and checked.

    Parameters
    ----------
    M : numpy.ndarray
        A matrix with spectral radius below one.
    Q : numpy.ndarray
        A symmetric matrix of the same size.

    Returns
    -------
    numpy.ndarray
        ``P`` (symmetric).

    Raises
    ------
    ComputationError
        A solution whose residual exceeds :data:`LYAPUNOV_ACCEPT` of the scale of ``P``.
    """
    Mb, (t, _) = sla.matrix_balance(M, permute=False, separate=True)
    Qb = Q / np.outer(t, t)
    Pb = sla.solve_discrete_lyapunov(Mb, 0.5 * (Qb + Qb.T))
    P = np.outer(t, t) * 0.5 * (Pb + Pb.T)
    worst, R = _stein_residual(M, P, Q, np.float64)
    if not worst <= LYAPUNOV_ACCEPT:
        # a loop of states of very different variances (an estimate beside the state it
        # tracks, wind forces beside drifts): the residual in extended precision, and the
        # corrections it asks for
        worst, R = _stein_residual(M, P, Q, np.longdouble)
    for _ in range(REFINE_STEPS):
        if worst <= LYAPUNOV_ACCEPT:
            break
        Rb = R / np.outer(t, t)
        D = sla.solve_discrete_lyapunov(Mb, 0.5 * (Rb + Rb.T))
        P = P + np.outer(t, t) * 0.5 * (D + D.T)
        worst, R = _stein_residual(M, P, Q, np.longdouble)
    if not worst <= LYAPUNOV_ACCEPT:
        raise ComputationError(f"the stationary covariance has a residual of {worst:.3g} "
                               "of its scale: the sampled loop is too close to instability "
                               "(or too badly scaled) for an accurate solution")
    return P


@dataclass
class _ReadingMoments:
    """What :func:`_reading_covariances` gives (module notes of the reading loop)."""

    total: list          # output covariance of each step of a sample
    quiet: list          # the same without the sensors' noise
    ybar: np.ndarray     # the outputs' mean (bias, mean wind)
    P: np.ndarray        # the sampled loop state's covariance
    rho: float
    reading_mean: np.ndarray
    reading_var: np.ndarray


def _reading_covariances(model: LoopModel, ll: LinearLoop, dt: float, offsets: Sequence[int],
                         mean_w: np.ndarray | None) -> _ReadingMoments | float:
    r"""The output covariances of a loop whose controller reads sensors.

    The sampled state is :math:`\eta_k = (\xi_k, \zeta_k, s_k, u_{k-1}, \ldots, u_{k-m})`
    (plant and excitation filters, the controller's state, the sensors' filters, the
    delay line with at least the previous command, which the sensors read), driven by the
    excitation's noise over the sample and the readings' noise :math:`v_k`; every map is
    written on :math:`\chi = (\eta, v, 1)`, the last entry carrying the constants (the
    readings' bias, the mean wind), whose stationary mean solves
    :math:`\bar\eta = M \bar\eta + b`.  Returns the spectral radius alone where the
    sampled loop is not stable.
    """
    rd = model.reader
    assert rd is not None and model.GC is not None
    n, nu, nx = model.A.shape[0], model.B.shape[1], model.n_x
    ns, nq, nf = rd.Kr.shape[1], rd.n_zeta, rd.n_filter
    m = max(max(offsets), 1)
    ne = n + nq + nf + m * nu
    nc = ne + ns + 1
    wbar = np.zeros(ll.H.shape[1]) if mean_w is None else np.asarray(mean_w, float)
    hw = np.concatenate([ll.H @ wbar, np.zeros(n - nx)])
    P1, G1, Q1 = discretise(model.A, np.column_stack([model.B, hw]), model.G, model.W, dt)

    def sel(start: int, size: int) -> np.ndarray:
        r = np.zeros((size, nc))
        r[:, start:start + size] = np.eye(size)
        return r

    Sxi, Sz, Ss = sel(0, n), sel(n, nq), sel(n + nq, nf)
    Sd = [None] + [sel(n + nq + nf + (o - 1) * nu, nu) for o in range(1, m + 1)]
    Sv, S1 = sel(ne, ns), sel(nc - 1, 1)
    Wr = np.zeros((ll.H.shape[1], nc))
    Wr[:, nx:n] = model.GC
    Wr[:, -1] = wbar
    rows = reading_rows(rd, Sxi[:nx], Sz, Ss, Sd[1], Wr, Sv, S1)
    Rr, U0 = rows.r, rows.u
    U = [U0] + Sd[1:]
    Xi, Q = Sxi.copy(), np.zeros((n, n))
    steps = []
    for o in offsets:
        steps.append((Xi, Q, o))
        Xi = P1 @ Xi + G1[:, :nu] @ U[o] + np.outer(G1[:, nu], S1)
        Q = P1 @ Q @ P1.T + Q1
    Mf = np.vstack([Xi, rows.z_next, rows.s_next, U0] + Sd[1:m])
    M, Mv, b = Mf[:, :ne], Mf[:, ne:ne + ns], Mf[:, -1]
    rho = float(np.max(np.abs(np.linalg.eigvals(M))))
    if not rho < 1.0 - MARGINAL:
        return rho
    R = np.diag(rd.noise)
    Qe = np.zeros((ne, ne))
    Qe[:n, :n] = 0.5 * (Q + Q.T)
    Pe = stein(M, Qe)
    Qn = Mv @ R @ Mv.T
    Pn = stein(M, 0.5 * (Qn + Qn.T)) if np.any(Qn) else np.zeros((ne, ne))
    eta = np.linalg.solve(np.eye(ne) - M, b) if np.any(b) else np.zeros(ne)
    dwb = ll.Dw @ wbar
    total, quiet, ybar = [], [], []
    for Xj, Qj, o in steps:
        L = model.C @ Xj + model.D @ U[o] + np.outer(dwb, S1)
        Le, Lv = L[:, :ne], L[:, ne:ne + ns]
        Se = Le @ Pe @ Le.T + model.C @ Qj @ model.C.T
        Sn = Le @ Pn @ Le.T + Lv @ R @ Lv.T
        quiet.append(0.5 * (Se + Se.T))
        total.append(0.5 * (Se + Se.T + Sn + Sn.T))
        ybar.append(Le @ eta + L[:, -1])
    Re = Rr[:, :ne]
    rvar = np.einsum("ij,jk,ik->i", Re, Pe + Pn, Re) + rd.noise
    return _ReadingMoments(total, quiet, np.mean(ybar, axis=0), Pe + Pn, rho,
                           Re @ eta + Rr[:, -1], rvar)


def stationary_response(plant, controller, options: RunOptions, excitations: Sequence, *,
                        nonlinear: bool = False, p=None) -> StationaryResponse:
    """The stationary RMS of every output of a linear closed loop under random ground motion.

    Parameters
    ----------
    plant : Plant
    controller : Controller
        Designed here for the run (as :func:`reatool.simulation.run.simulate` does).
    options : RunOptions
        The run's step, sample time and actuator delay (no limits).
    excitations : sequence of StochasticRecord or TurbulentWind
        Stationary ground motions and turbulent winds (independent of each other).
    nonlinear : bool
        The run's model (a linear plant is linear either way).
    p : array-like, optional
        Parameter values (default ``plant.p0``).

    Returns
    -------
    StationaryResponse

    Raises
    ------
    InputError
        An excitation that is not stochastic.
    NotLinearLoop
        A loop the analysis cannot take (module notes).
    ComputationError
        From the controller's design.
    """
    excitations = stochastic_excitations(excitations)
    design(plant, controller, options, excitations, nonlinear=nonlinear, p=p)
    loop = ClosedLoop(plant, controller, options, nonlinear=nonlinear, p=p)
    model = loop_model(loop, excitations)
    offsets = [loop.offset(j) for j in range(options.n_sub)]
    rd, got, quiet = model.reader, None, None
    if rd is None:
        sigmas, P, rho = _covariances(model, options.dt, offsets)
    else:
        res = _reading_covariances(model, linear_loop(loop, law=False), options.dt, offsets,
                                   model.mean_w)
        if isinstance(res, float):
            sigmas, P, rho = [], np.zeros((0, 0)), res
        else:
            got = res
            sigmas, P, rho = got.total, got.P, got.rho
    if not sigmas:
        raise NotLinearLoop(f"controller {controller.name!r}: the sampled linear loop is "
                            f"not stable (spectral radius {rho:.12g}, not below 1 - "
                            f"{MARGINAL:g}): no stationary response")
    S = np.mean(sigmas, axis=0)
    names = list(plant.output_names)
    feed = set(model.feedthrough_rows)
    feed |= {r for r, a, b in model.products if a in feed or b in feed}
    special = {r for r, _, _ in model.products} | set(model.nonlinear_rows) | feed
    if rd is None or got is None:
        ybar = np.zeros(len(names)) if model.mean_w is None else _static(loop, model.mean_w)
        with_mean = model.mean_w is not None
    else:
        ybar, with_mean = got.ybar.copy(), model.mean_w is not None or bool(np.any(rd.bias))
        _check_converters(controller.name, rd, got)
    ybar[np.abs(ybar) <= 1e-12 * np.sqrt(np.abs(np.diag(S)))] = 0.0  # rounding of zero
    rms, mean = _moments(names, sigmas, ybar, special, feed, model.products, with_mean)
    if got is not None:
        quiet = _moments(names, got.quiet, ybar, special, feed, model.products,
                         with_mean)[0]
    skipped = {names[r]: "not linear in the state, nor a product of two linear outputs"
               for r in model.nonlinear_rows}
    skipped.update({names[r]: "a direct feedthrough of white noise: infinite variance"
                    for r in sorted(feed)})
    kinds = ", ".join(ex.process.name for ex in excitations
                      if isinstance(ex, StochasticRecord) and ex.process is not None)
    kinds = ", ".join(filter(None, [kinds] + [wf.describe() for wf in model.wind_filters]))
    method = (f"discrete Lyapunov equation of the sampled loop (zero-order hold, sample "
              f"time {options.Ts:g} s, step {options.dt:g} s) with the excitations' "
              f"shaping filters ({kinds})")
    if model.mean_w is not None:
        method += "; plus the static response to the mean wind"
    if any(getattr(ex, "enveloped", False) for ex in excitations):
        method += "; stationary: the records' envelopes are not part of it"
    if rd is not None:
        method += _reading_method(rd)
    err = max((wf.error for wf in model.wind_filters), default=None)
    return StationaryResponse(controller.name, names, rms, mean, skipped, S, P, rho, method,
                              err, quiet)


def _moments(names: list, sigmas: list, ybar: np.ndarray, special: set, feed: set,
             products: list, with_mean: bool) -> tuple[dict, dict]:
    """The RMS and means of the outputs from the steps' covariances and the mean."""
    S = np.mean(sigmas, axis=0)
    rms = {nm: float(np.sqrt(max(S[i, i], 0.0) + ybar[i] ** 2)) for i, nm in enumerate(names)
           if i not in special}
    mean = {}
    if with_mean:
        mean = {nm: float(ybar[i]) for i, nm in enumerate(names) if i not in special}
    for r, a, b in products:
        if r in feed:
            continue
        ma, mb = ybar[a], ybar[b]
        mean[names[r]] = float(np.mean([s[a, b] for s in sigmas]) + ma * mb)
        ms = np.mean([s[a, a] * s[b, b] + 2.0 * s[a, b] ** 2 + ma**2 * s[b, b]
                      + mb**2 * s[a, a] + 4.0 * ma * mb * s[a, b] for s in sigmas])
        rms[names[r]] = float(np.sqrt(ms + (ma * mb) ** 2))
    rms = {nm: rms[nm] for nm in names if nm in rms}  # the plant's order
    mean = {nm: mean[nm] for nm in names if nm in mean}
    return rms, mean


def _check_converters(controller: str, rd: ReadingLoop, got: _ReadingMoments) -> None:
    """Refuse a converter whose rounding is not white noise or whose range clips."""
    for i, full in rd.ranges.items():
        sd = float(np.sqrt(max(got.reading_var[i], 0.0)))
        step = rd.steps[i]
        name = f"controller {controller!r}: sensor {rd.sensors[i]!r}"
        if abs(got.reading_mean[i]) + CONVERTER_SIGMAS * sd > full:
            raise NotLinearLoop(f"{name}: its reading's stationary mean ± {CONVERTER_SIGMAS:g} "
                                f"RMS ({abs(got.reading_mean[i]):.4g} ± "
                                f"{CONVERTER_SIGMAS:g} × {sd:.4g}) reaches the converter's "
                                f"range {full:.4g}: the clipping is not linear; "
                                f"{MONTE_CARLO}")
        if sd < step:
            raise NotLinearLoop(f"{name}: its reading's stationary RMS {sd:.4g} is below "
                                f"one converter step {step:.4g}: the rounding is not white "
                                f"noise; {MONTE_CARLO}")


def _reading_method(rd: ReadingLoop) -> str:
    """What the method says of the sensors."""
    text = (f"; the controller's linear law on the readings of {', '.join(rd.sensors)} "
            "with their white noise (noise² per sample")
    if rd.quantized:
        text += (f", plus the rounding step²/12 of the converters of "
                 f"{', '.join(rd.quantized)}")
    return text + ")"
