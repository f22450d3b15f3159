r"""Frequency responses of a study's linear loops from one input to one output.

The loop is read as :func:`reatool.analysis.covariance.linear_loop` reads it: the plant
linearised at rest, :math:`\dot x = A x + B u + H w`, :math:`y = C x + D u + D_w w`, and the law
:math:`u = K_x x + K_w w`.  The input is a disturbance channel :math:`w = e s` (``ground``: the
ground loading ``g`` of a ground acceleration; ``wind``: a unit force on every loaded
level at once; or one disturbance by name, ``floor8.wind``) or an actuator input added to
the command, :math:`u = K_x x + K_w w + e s` (``tmd.force``).

``form = "continuous"``: the law acts continuously (a continuous design: passive, state
feedback, continuous LQR, proportional, feedforward; the run's sample-and-hold is not
part of it), :math:`G(s) = C_c (sI - A_c)^{-1} B_c + D_c` with :math:`A_c = A + B K_x`.
``form = "sampled"``: the controller is designed in discrete time (``discrete = true``),
and the loop is the exact zero-order-hold discretisation at its sample time ``Ts``
(input held too), ``G(z)`` at :math:`z = e^{j\omega T_s}`,
:math:`x_{k+1} = (\Phi + \Gamma_u K_x) x_k + \ldots`. The actuator delay is not part of either form.

A controller that reads sensors (LQG, H2, any law on an estimate, a proportional law on
a reading) is always sampled: its law on the readings is read as
:func:`reatool.analysis.reading_loop.reading_loop` reads it, and the loop steps
:math:`\eta = (x, \zeta, s_f, u_{k-1})` (the plant, the controller's state, the sensors'
digital filters, the input the actuator holds, which the sensors read) with the
readings' gain errors and without their noise and bias (neither is part of a transfer
function).  The input ``s`` is held over the sample as above; an actuator input is
added to the command and held with it.  Such a loop with an actuator delay is refused:
its estimator's model holds the delay, so the loop without it would not be the run's.

H2 norm: :math:`\sqrt{\mathrm{tr}(C_c P C_c^{\mathsf T})}` with
:math:`A_c P + P A_c^{\mathsf T} + B_c B_c^{\mathsf T} = 0` (infinite where
:math:`D_c \ne 0`; discrete: :math:`P = A P A^{\mathsf T} + B B^{\mathsf T}` and
:math:`+ D D^{\mathsf T}`); H∞ norm: the largest
``|G|`` over a dense grid holding the poles' frequencies, refined by a bounded search
(continuous: all frequencies; sampled: up to Nyquist).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from matplotlib.figure import Figure

from reatool.analysis.covariance import MONTE_CARLO, LinearLoop, NotLinearLoop, linear_loop
from reatool.analysis.reading_loop import ReadingLoop, reading_loop, reading_rows, reads_sensors
from reatool.dynamics import linearize
from reatool.errors import InputError
from reatool.simulation.closed_loop import ClosedLoop
from reatool.simulation.design import design
from reatool.simulation.options import RunOptions

__all__ = ["FrequencyResponse", "frequency_response", "default_grid", "bode_figure"]


@dataclass
class FrequencyResponse:
    r"""One loop's response of one output to one input (SI).

    Attributes
    ----------
    controller, output, input : str
    frequency_hz, magnitude, phase_deg : numpy.ndarray
        ``|G|`` (output unit per input unit) and ``angle(G)`` in (−180, 180] degrees.
    h2, hinf : float
        A sampled loop's H2 norm is the discrete one (its impulse response's samples:
        about :math:`\sqrt{T_s}` times a continuous loop's); :attr:`h2_continuous` is on a
        continuous loop's scale.
    form : str
        ``"continuous"`` or ``"sampled"``.
    sample_time : float or None
        ``Ts`` [s] of the sampled form.
    """

    controller: str
    output: str
    input: str
    frequency_hz: np.ndarray
    magnitude: np.ndarray
    phase_deg: np.ndarray
    h2: float
    hinf: float
    form: str
    sample_time: float | None = None

    @property
    def h2_continuous(self) -> float:
        r"""The H2 norm on a continuous loop's scale: :attr:`h2` of a continuous loop,
        :math:`\|G\|_2 / \sqrt{T_s}` of a sampled one (the RMS response to a white input
        of unit intensity held over the samples, whose variance is :math:`1/T_s`; it
        tends to the continuous loop's norm as :math:`T_s \to 0`).

        Returns
        -------
        float
        """
        if self.form != "sampled" or not self.sample_time:
            return self.h2
        return self.h2 / float(np.sqrt(self.sample_time))

    def as_json(self) -> dict:
        """The run as JSON (SI).

        Returns
        -------
        dict
            ``{"controller", "frequency_hz", "magnitude", "phase_deg", "h2",
            "h2_continuous", "hinf", "form"}``.
        """
        return {"controller": self.controller, "frequency_hz": self.frequency_hz.tolist(),
                "magnitude": self.magnitude.tolist(), "phase_deg": self.phase_deg.tolist(),
                "h2": self.h2, "h2_continuous": self.h2_continuous, "hinf": self.hinf,
                "form": self.form}


def default_grid(plant, p=None, points: int = 500, fmin: float | None = None,
                 fmax: float | None = None, nyquist: float | None = None) -> np.ndarray:
    """A log-spaced grid [Hz] from a tenth of the lowest mode to ten times the highest.

    Parameters
    ----------
    plant : Plant
    p : array-like, optional
        Parameter values (default ``plant.p0``).
    points : int
    fmin, fmax : float, optional
        [Hz]; override the ends.
    nyquist : float, optional
        [Hz]; the default upper end is kept below it.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    InputError
        No points, or ends not ``0 < fmin < fmax``.
    """
    if points < 1:
        raise InputError(f"--points {points}: the frequency grid has no points",
                         key="points")
    if fmin is None or fmax is None:
        lam = np.linalg.eigvals(np.asarray(linearize(plant, p=p).A, float))
        f = np.abs(lam[np.abs(lam.imag) > 0]) / (2 * np.pi)
        if f.size == 0:
            f = np.abs(lam[lam != 0]) / (2 * np.pi)
        lo, hi = (f.min(), f.max()) if f.size else (0.1, 10.0)
        fmin = lo / 10.0 if fmin is None else fmin
        if fmax is None:
            fmax = hi * 10.0
            if nyquist is not None:
                fmax = min(fmax, 0.999 * nyquist)
    if not (np.isfinite(fmin) and np.isfinite(fmax) and 0 < fmin < fmax) and points > 1:
        raise InputError(f"--fmin {fmin:g} Hz, --fmax {fmax:g} Hz: the frequency grid has "
                         "no points (need 0 < fmin < fmax)", key="fmin")
    if points == 1:
        return np.array([float(fmin)])
    return np.logspace(np.log10(fmin), np.log10(fmax), points)


def frequency_response(plant, controller, options: RunOptions, output: str, input: str,
                       frequency_hz: Sequence[float] | np.ndarray | None = None, *,
                       nonlinear: bool = False, p=None, excitations: Sequence = ()
                       ) -> FrequencyResponse:
    """The response of ``output`` to ``input`` of one controller's linear loop.

    Parameters
    ----------
    plant : Plant
    controller : Controller
        Designed here (with ``excitations`` for a feedforward's design).
    options : RunOptions
    output : str
        An output of the plant (``floor8.acc``).
    input : str
        ``ground``, ``wind``, a disturbance name or an actuator input (``tmd.force``).
    frequency_hz : sequence of float, optional
        Default :func:`default_grid`.
    nonlinear : bool
    p : array-like, optional
    excitations : sequence
        The study's excitations (for the design).

    Returns
    -------
    FrequencyResponse

    Raises
    ------
    InputError
        An unknown output or input, an empty grid.
    NotLinearLoop
        A loop that is not linear.
    """
    if output not in plant.output_names:
        raise InputError(f"output {output!r} does not exist (outputs: "
                         f"{', '.join(plant.output_names)})", key="output")
    design(plant, controller, options, list(excitations), nonlinear=nonlinear, p=p)
    loop = ClosedLoop(plant, controller, options, nonlinear=nonlinear, p=p)
    reads = reads_sensors(controller)
    if reads and float(options.delay) > 0:
        raise NotLinearLoop(f"controller {controller.name!r} (kind {controller.kind}) reads "
                            f"sensors with an actuator delay of {float(options.delay):g} s: "
                            "its estimator's model holds the delay, which the transfer "
                            "function leaves out, so the loop without it is not the run's "
                            "(simulate it with reatool run)")
    try:
        ll = linear_loop(loop, law=not reads)
        rd = reading_loop(loop) if reads else None
    except NotLinearLoop as exc:
        raise NotLinearLoop(exc.reason.replace(f"; {MONTE_CARLO}", "") + ": it has no "
                            "transfer function (simulate it with reatool run)") from None
    row = list(plant.output_names).index(output)
    if row in ll.nonlinear_rows or row in {r for r, _, _ in ll.products}:
        raise NotLinearLoop(f"output {output!r} is not linear in the state")
    nx, nw = ll.A.shape[0], ll.H.shape[1]
    e_w, e_u = np.zeros(nw), np.zeros(ll.B.shape[1])
    if input == "ground":
        e_w = np.asarray(plant.ground_loading(), float)
    elif input == "wind":
        e_w = np.asarray(plant.wind_loading(), float) @ np.ones(len(plant.loaded_levels))
    elif input in plant.disturbance_names:
        e_w[list(plant.disturbance_names).index(input)] = 1.0
    elif input in plant.input_names:
        e_u[list(plant.input_names).index(input)] = 1.0
    else:
        raise InputError(f"input {input!r} does not exist (ground, wind, "
                         f"{', '.join(list(plant.disturbance_names) + list(plant.input_names))})",
                         key="input")
    Ac = ll.A + ll.B @ ll.Kx
    Bc = (ll.H @ e_w + ll.B @ (ll.Kw @ e_w + e_u)).reshape(nx, 1)
    Cc = (ll.C[row] + ll.D[row] @ ll.Kx).reshape(1, nx)
    Dc = float(ll.Dw[row] @ e_w + ll.D[row] @ (ll.Kw @ e_w + e_u))
    sampled = bool(getattr(controller, "discrete", False)) or rd is not None
    Ts = float(options.Ts) if sampled else None
    if rd is not None:
        Ac, Bc, Cc, Dc = _reading_sampled(ll, rd, row, e_w, e_u, float(options.Ts))
    elif sampled:
        Phi, Gu, Gs = _held_step(ll, ll.H @ e_w + ll.B @ e_u, Ts)
        Ac = Phi + Gu @ ll.Kx
        Bc = Gs.reshape(nx, 1) + Gu @ (ll.Kw @ e_w).reshape(-1, 1)
    f = (default_grid(plant, p, nyquist=None if Ts is None else 0.5 / Ts)
         if frequency_hz is None else np.asarray(frequency_hz, float).ravel())
    if f.size == 0:
        raise InputError("the frequency grid has no points", key="points")
    res = _Resolvent(Ac, Bc, Cc, Dc, Ts)
    G = res(f)
    h2, hinf = _norms(Ac, Bc, Cc, Dc, Ts, f, np.abs(G), res)
    return FrequencyResponse(controller.name, output, input, f, np.abs(G),
                             np.degrees(np.angle(G)), h2, hinf,
                             "sampled" if sampled else "continuous", Ts)


def _held_step(ll: LinearLoop, g: np.ndarray, Ts: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The exact zero-order-hold step over ``Ts`` of the plant with its inputs and the
    channel ``g`` (a column of forcing) held: :math:`(\Phi, \Gamma_u, \Gamma_g)`."""
    nx, nu = ll.A.shape[0], ll.B.shape[1]
    Bd = np.hstack([ll.B, np.asarray(g, float).reshape(nx, 1)])
    E = sla.expm(np.block([[ll.A, Bd], [np.zeros((nu + 1, nx + nu + 1))]]) * Ts)
    return E[:nx, :nx], E[:nx, nx:nx + nu], E[:nx, nx + nu]


def _reading_sampled(ll: LinearLoop, rd: ReadingLoop, row: int, e_w: np.ndarray,
                     e_u: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                           float]:
    r"""The sampled loop of a controller that reads sensors, from the input ``s`` to one
    output: state :math:`\eta = (x, \zeta, s_f, u_{k-1})` (the plant, the controller's
    state, the sensors' filters, the input the actuator holds), ``(A, B, C, D)``."""
    nx, nu = ll.A.shape[0], ll.B.shape[1]
    nq, nf, ns = rd.n_zeta, rd.n_filter, rd.Kr.shape[1]
    n = nx + nq + nf + nu
    eye = np.eye(n + 1)  # on chi = (eta, s)
    X, Z, S, Up, In = (eye[:nx], eye[nx:nx + nq], eye[nx + nq:nx + nq + nf],
                       eye[nx + nq + nf:n], eye[n])
    rows = reading_rows(rd, X, Z, S, Up, np.outer(e_w, In), np.zeros((ns, n + 1)),
                        np.zeros((1, n + 1)))
    applied = rows.u + np.outer(e_u, In)  # the command, and the input added to it
    Phi, Gu, Gw = _held_step(ll, ll.H @ e_w, Ts)
    M = np.vstack([Phi @ X + Gu @ applied + np.outer(Gw, In), rows.z_next, rows.s_next,
                   applied])
    L = ll.C[row] @ X + ll.D[row] @ applied + (ll.Dw[row] @ e_w) * In
    return M[:, :n], M[:, n:], L[:n].reshape(1, n), float(L[n])


#: The largest eigenvector condition number for which the modal form is used; above it (a
#: nearly defective loop) the response is a batched solve of the Hessenberg form.
_COND_MAX = 1e6


class _Resolvent:
    r""":math:`G(s) = C (sI - A)^{-1} B + D` of a single-input single-output loop, factored once.

    The modal form :math:`G(s) = \sum_i \tilde c_i \tilde b_i / (s - \lambda_i) + D`
    (:math:`A = V \Lambda V^{-1}`, :math:`\tilde b = V^{-1} B`,
    :math:`\tilde c = C V`) costs ``O(n)`` per frequency after one :math:`O(n^{3})`
    eigen-decomposition; its
    rounding error grows with ``cond(V)``, so a loop whose eigenvectors are worse
    conditioned than ``_COND_MAX`` is evaluated by a batched solve of its Hessenberg form.
    Either is taken of the balanced loop (:func:`scipy.linalg.matrix_balance`).
    """

    def __init__(self, A, B, C, D, Ts) -> None:
        self.Ts, self.D = Ts, float(D)
        # balanced first (a diagonal similarity of powers of two, exact): a loop whose
        # entries span many magnitudes (an estimator's large gains in SI) keeps its digits
        A, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
        B, C = B / scale[:, None], C * scale[None, :]
        self.A, self.B, self.C = A, B, C
        lam, V = np.linalg.eig(A)
        self.lam = lam
        self.modal = bool(np.all(np.isfinite(V))) and np.linalg.cond(V) < _COND_MAX
        if self.modal:
            self.b = np.linalg.solve(V, B[:, 0].astype(complex))
            self.c = C[0] @ V
        else:
            H, Q = sla.hessenberg(A, calc_q=True)
            self.H, self.b, self.c = H, Q.T @ B[:, 0], C[0] @ Q

    def __call__(self, f) -> np.ndarray:
        """The response at the frequencies ``f`` [Hz]."""
        w = 2 * np.pi * np.asarray(f, float).ravel()
        s = np.exp(1j * w * self.Ts) if self.Ts is not None else 1j * w
        if self.modal:
            out = np.empty(s.size, complex)
            for i in range(0, s.size, 4096):  # bounded memory: 4096 × n at a time
                sk = s[i:i + 4096, None]
                out[i:i + 4096] = (self.c * self.b / (sk - self.lam)).sum(axis=1)
            return out + self.D
        n = self.H.shape[0]
        out = np.empty(s.size, complex)
        for i in range(0, s.size, 64):
            sk = s[i:i + 64]
            M = sk[:, None, None] * np.eye(n) - self.H
            out[i:i + 64] = np.linalg.solve(M, np.broadcast_to(self.b, (sk.size, n))
                                            [..., None])[..., 0] @ self.c
        return out + self.D


def _evaluate(A, B, C, D, f, Ts) -> np.ndarray:
    r""":math:`C (sI - A)^{-1} B + D` at :math:`s = j\omega` (or :math:`z = e^{j\omega T_s}`)."""
    return _Resolvent(A, B, C, D, Ts)(f)


def _norms(A, B, C, D, Ts, f, mag, G: _Resolvent | None = None) -> tuple[float, float]:
    """H2 and H∞ norms of a stable loop (``inf`` where unstable)."""
    G = _Resolvent(A, B, C, D, Ts) if G is None else G
    A, B, C, lam = G.A, G.B, G.C, G.lam  # balanced: the Lyapunov solutions keep their digits
    stable = np.all(np.abs(lam) < 1.0) if Ts is not None else np.all(lam.real < 0)
    if not stable:
        return float("inf"), float("inf")
    if Ts is None:
        P = sla.solve_continuous_lyapunov(A, -B @ B.T)
        h2 = float("inf") if D != 0 else float(np.sqrt(max((C @ P @ C.T)[0, 0], 0.0)))
        wp = np.abs(lam.imag)
        top = max(10 * np.abs(lam).max(), 1.0)
    else:
        P = sla.solve_discrete_lyapunov(A, B @ B.T)
        h2 = float(np.sqrt(max((C @ P @ C.T)[0, 0] + D * D, 0.0)))
        wp = np.abs(np.angle(lam)) / Ts
        top = np.pi / Ts
    grid = np.unique(np.concatenate([np.logspace(-6, 0, 2000) * top, wp[wp <= top], [0.0]]))
    m = np.abs(G(grid / (2 * np.pi)))
    k = int(np.argmax(m))
    best = max(float(m[k]), float(np.max(mag, initial=0.0)))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if hi > lo:
        from scipy.optimize import minimize_scalar  # lazy: slow to import

        r = minimize_scalar(lambda w: -abs(G(np.array([w / (2 * np.pi)]))[0]),
                            bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * hi})
        best = max(best, -float(r.fun))
    if Ts is None and D != 0:
        best = max(best, abs(D))
    return h2, best


def bode_figure(responses: Sequence[FrequencyResponse], title: str = "") -> Figure:
    """A Bode plot (magnitude, unwrapped phase) of several loops' responses.

    Parameters
    ----------
    responses : sequence of FrequencyResponse
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(7, 6))
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for r in responses:
        label = f"{r.controller} ({r.form})"
        ax_m.loglog(r.frequency_hz, r.magnitude, label=label)
        ax_p.semilogx(r.frequency_hz, np.degrees(np.unwrap(np.radians(r.phase_deg))),
                      label=label)
    if responses:
        ax_m.set_title(title or f"{responses[0].output} / {responses[0].input}", fontsize=9)
    ax_m.set_ylabel("magnitude (SI)")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend()
    return fig
