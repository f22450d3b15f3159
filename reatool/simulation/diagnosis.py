r"""What the linear loop of a run says about it: spectral radius, fastest mode, and why a
run diverged.

- :func:`linear_gain`: the gain ``K`` of a designed controller that is a linear state
  feedback :math:`u = -K x` on the measured states (state feedback, LQR, proportional; the
  feedforward's zero feedback; the unconstrained move of an MPC) — what its
  :meth:`~reatool.control.base.Controller.design_summary` reports; None otherwise;
- :func:`loop_spectral_radius`: the spectral radius of the *sampled, delayed* linear
  loop of that gain on the design's linearisation (zero-order hold over the sample
  time, the actuator delay as past inputs: :func:`reatool.control.stability.sampled_loop`).
  Above one the linear loop is unstable: its response grows until a limit, the
  nonlinearity or the end of the run stops it;
- :func:`fastest_mode`: the largest eigenvalue magnitude of a linearisation [rad/s],
  against which an RK4 step ``h`` is stable only while :math:`\omega h` < :data:`RK4_LIMIT`;
- :func:`divergence_hint`: the suggestion of a divergence message, fitting the run —
  the spectral radius for a feedback, the time step against the fastest mode for a run
  that integrates the plant's equations, the excitation for a stable linear run.
"""

from __future__ import annotations

import numpy as np

from reatool.control.estimator import OutputFeedback, SensorFeedback
from reatool.control.stability import sampled_loop, spectral_radius
from reatool.errors import ComputationError, InputError

__all__ = ["linear_gain", "loop_spectral_radius", "fastest_mode", "divergence_hint",
           "RK4_LIMIT"]

RK4_LIMIT = 2.78
"""ω·h beyond which classic RK4 amplifies a mode (its stability region meets the
negative real axis at −2.785 and the imaginary axis at ±2.83)."""


def linear_gain(controller) -> np.ndarray | None:
    """The SI gain ``K`` (:math:`u = -K x`, measured states) of a designed linear feedback.

    Parameters
    ----------
    controller : Controller
        A controller, designed or not.

    Returns
    -------
    numpy.ndarray or None
        ``K`` (n_u × n_measured) for the kinds whose design summary reports a gain;
        None for the others (passive, sliding surfaces, learning controllers) and for an
        undesigned controller.
    """
    if not getattr(controller, "designed", False) or controller.context is None:
        return None
    try:
        if isinstance(controller, OutputFeedback):  # the law's gain: the estimator's own
            # summary is that law's with the loop's margins (a frequency sweep) added
            summary = controller.inner.design_summary(
                sample_time=controller.parts()[0].model.T)
        else:
            summary = controller.design_summary()
    except (InputError, ComputationError, AttributeError, NotImplementedError):
        return None
    gain = summary.get("si", {}).get("gain") if isinstance(summary, dict) else None
    if gain is None or "surface" in summary:
        return None
    K = np.atleast_2d(np.asarray(gain, float))
    return K if np.all(np.isfinite(K)) else None


def loop_spectral_radius(controller, sample_time: float, delay: float = 0.0, *,
                         linear=None, plant=None) -> float | None:
    """Spectral radius of the sampled, delayed linear loop of a designed controller.

    A linear law on an estimate or on a sensor's reading is judged on its whole loop
    (the plant, the sensors' filters and gain errors, the estimator and the gain:
    :meth:`~reatool.control.estimator.OutputFeedback.loop_matrix`,
    :meth:`~reatool.control.estimator.SensorFeedback.loop_matrix`), not on its gain
    applied to the true state; for a delay longer than a sample, which these loops model
    as one sample, none is given.

    Parameters
    ----------
    controller : Controller
        Designed (its context's mechanical linearisation is the loop's plant).
    sample_time : float
        The run's sample time [s] (zero-order hold).
    delay : float
        The run's actuator delay [s].
    linear : LinearPlant, optional
        The loop's plant (mechanical linearisation) where it is not the design's (a
        fixed gain on another building).
    plant : Plant, optional
        The run's plant with ``linear`` (the sensors' rows of a loop on an estimate).

    Returns
    -------
    float or None
        None where the controller is not a linear feedback (:func:`linear_gain`).
    """
    K = linear_gain(controller)
    if K is None:
        return None
    if isinstance(controller, OutputFeedback | SensorFeedback):
        if delay > float(sample_time) * (1 + 1e-9):  # the estimator holds one sample of it
            return None
        try:
            F = (controller.loop_matrix(plant, linear) if isinstance(controller, OutputFeedback)
                 else controller.loop_matrix(plant, linear, delay))
        except (InputError, ComputationError, np.linalg.LinAlgError, ValueError):
            return None
        return None if F is None else spectral_radius(F)
    lin = controller.context.linear if linear is None else linear
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float).reshape(lin.A.shape[0], -1)
    if K.shape != (B.shape[1], A.shape[0]):
        return None
    try:
        return spectral_radius(sampled_loop(A, B, -K, 1.0, float(sample_time), float(delay)))
    except (np.linalg.LinAlgError, ValueError):
        return None


def fastest_mode(A) -> float:
    """The largest eigenvalue magnitude of ``A`` [rad/s] (0 for an empty matrix).

    Parameters
    ----------
    A : array-like, shape (n, n)
        A state matrix (e.g. a linearisation's ``A``) [1/s].

    Returns
    -------
    float
        0 also for a matrix with a non-finite entry.
    """
    A = np.atleast_2d(np.asarray(A, float))
    if A.size == 0 or not np.all(np.isfinite(A)):
        return 0.0
    return float(np.abs(np.linalg.eigvals(A)).max())


def _step_hint(loop) -> str:
    """The time step against the fastest mode of the run's linearisation (RK4 runs)."""
    opt = loop.options
    if loop.linear:
        lam = np.linalg.eigvals(np.asarray(loop.lin.A, float))
        growth = float(lam.real.max()) if lam.size else 0.0
        if growth > 1e-9:
            return (f"the linearised plant itself is unstable (an eigenvalue with real part "
                    f"{growth:.3g} 1/s)")
        return ("the linear run is integrated exactly (no step-size limit) and the "
                "uncontrolled linear plant is stable: a response beyond 1e6 m comes from "
                "the excitation (its amplitude or units?)")
    h = opt.dt / max(int(opt.substeps), 1)
    w = fastest_mode(loop.lin.A)
    f = w / (2 * np.pi)
    if w * h > RK4_LIMIT:
        return (f"the RK4 step h = dt/substeps = {h:.3g} s is too long for the fastest mode "
                f"of the linearised plant ({w:.4g} rad/s, {f:.4g} Hz): ω·h = {w * h:.3g} > "
                f"{RK4_LIMIT} (RK4's stability limit); reduce dt or raise substeps below "
                f"h = {RK4_LIMIT / w:.3g} s")
    return (f"the RK4 step h = {h:.3g} s resolves the fastest mode of the linearisation at "
            f"rest ({w:.4g} rad/s: ω·h = {w * h:.3g} < {RK4_LIMIT}); a yielding Bouc–Wen "
            "story or a stiff actuator model may need a smaller dt or more substeps")


def divergence_hint(loop) -> str:
    """What fits a diverged run of a :class:`~reatool.simulation.closed_loop.ClosedLoop`.

    A linear feedback: the spectral radius of its sampled, delayed loop (above one:
    unstable; else the parts the linear loop leaves out, and the step).  Any other
    controller (passive, open loop, feed-forward, nonlinear laws): the step against the
    fastest mode (RK4 runs) or the plant and excitation (exactly integrated linear runs).

    Parameters
    ----------
    loop : ClosedLoop
        The loop whose run diverged.

    Returns
    -------
    str
        One clause, to follow the message's ``;``.
    """
    c, opt = loop.controller, loop.options
    K = linear_gain(c)
    step = _step_hint(loop)
    if K is not None and np.any(K):
        rho = loop_spectral_radius(c, opt.Ts, opt.delay)
        if rho is not None and rho > 1.0 + 1e-9:
            return (f"the sampled linear loop of this {c.kind} design is unstable "
                    f"(spectral radius {rho:.6g} > 1 at sample time {opt.Ts:g} s, delay "
                    f"{opt.delay:g} s): lower the gain, the sample time or the delay")
        if rho is None:
            return (f"the sampled linear loop of this {c.kind} design has no spectral "
                    f"radius here (a loop on sensors with a delay beyond one sample is not "
                    f"modelled); the step: {step}")
        return (f"the sampled linear loop of this {c.kind} design is stable (spectral radius "
                f"{rho:.6g}); what it leaves out (saturation, hysteresis, the actuator model) "
                f"or the step: {step}")
    if K is None:
        law = ("; an adaptive or switching law may itself be unstable"
               if c.n_state or c.depends_on_model else "")
        return f"no linear feedback to judge (a {c.kind} controller{law}); the step: {step}"
    return f"no feedback acts (a {c.kind} controller); the step: {step}"
