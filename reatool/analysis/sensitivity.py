r"""Derivatives of run metrics with respect to model and controller parameters (AD).

The whole closed-loop run is one CasADi Function of the plant parameters ``p`` and of a
vector :math:`\theta` of controller numbers (:meth:`ClosedLoop.differentiable_function
<reatool.simulation.ClosedLoop.differentiable_function>`); a metric ``J`` is an
MX expression of its outputs, and ``dJ/dP`` comes from algorithmic differentiation of
that graph, in forward mode (one directional derivative per parameter) or reverse
(adjoint) mode (one sweep back through the ``mapaccum`` for all parameters), chosen by
the number of parameters (:data:`FORWARD_MAX`).

What is differentiated is the discretised run that is reported: a linear run's exact
step (matrix exponential) is rebuilt as a function of ``p``
(:func:`reatool.numerics.expm_mx`, equal to scipy's ``expm`` to
round-off), so that its value equals ``reatool run``'s.

Metrics (SI):

- ``<output>.rms``: :math:`\sqrt{\mathrm{mean}_i\, y_i^{2}}` over the integration steps;
- ``<output>.peak``: ``max_i |y_i|``; its derivative is that of ``|y|`` at the argmax
  sample (defined where the argmax is unique; ``None`` on a tie);
- ``<output>.smooth_peak``: :func:`reatool.analysis.smooth.smooth_peak` (q-mean or
  log-sum-exp, the sharpness stated, the log-sum-exp scale the nominal peak);
- ``energy.drawn``: :math:`\sum_d \sum_i F_{d,i} (\dot s_{d,i} + \dot s_{d,i+1})\,\mathrm{d}t / 2`
  (the drive's force
  held over each step — the input of a force damper, :math:`n T_e` of an actuator —,
  trapezoidal in the stroke velocity: the convention of
  :func:`reatool.analysis.energy.power_samples`).

Parameters (the sweeps' parameter paths, SI values):

- model: ``story.<i or name>.<key>``, ``story.<i>.hysteresis.<key>``, ``base.<key>``,
  ``damper.<name>.<key>``, ``damper.<name>.actuator.<key>``;
- controllers: ``controller.<name>.force_limit``; ``state-feedback``:
  ``controller.<name>.gain.<state>`` (``.gain.<input>.<state>`` with several inputs);
  ``proportional`` and ``feedforward``: ``controller.<name>.gain`` (or
  ``.gain.<input>``); continuous ``lqr``: ``controller.<name>.Q.<state>`` (a diagonal
  entry of the SI weight), ``controller.<name>.R`` (``.R.<input>``) — through the
  implicit derivative of the Riccati equation: with :math:`A_\mathrm{cl} = A - B K`,
  :math:`A_\mathrm{cl}^{\mathsf T} \mathrm{d}P + \mathrm{d}P A_\mathrm{cl} + \mathrm{d}A^{\mathsf T}
  P + P \mathrm{d}A - P \mathrm{d}B K - K^{\mathsf T} \mathrm{d}B^{\mathsf T} P + \mathrm{d}Q +
  K^{\mathsf T} \mathrm{d}R K = 0` and
  :math:`\mathrm{d}K = R^{-1}(\mathrm{d}B^{\mathsf T} P + B^{\mathsf T} \mathrm{d}P - \mathrm{d}R
  K)`;
- sensors and estimators (a controller on an estimate): ``sensor.<name>.noise``,
  ``.bias``, ``.gain_error``, ``.filter.cutoff`` and the Kalman filter's
  ``controller.<name>.process_noise`` (``.process_noise.<disturbance>``) and
  ``controller.<name>.noise_scale`` — the readings and the filter redesigned through its
  Riccati derivative (:mod:`reatool.control.estimator_tunables`).

A model parameter moves the plant *and* the designs that follow it: a continuous LQR
is redesigned (its ``dK/dp`` from the same Riccati derivative with ``dA, dB``), an
estimator too (its sampled model, a Kalman filter's gains through their Riccati
derivative, an observer's placed gain on one reading; the readings are the plant's
outputs at the run's parameters), so the
derivative is the slope of a sweep of that parameter.  Gains given in the study (state
feedback, proportional, feedforward) do not depend on the model.  Other symbolic
controllers (sliding mode with a boundary layer, neural, fuzzy, discrete LQR) are
differentiated with their design held fixed, and the run says so in ``notes``.

Where a derivative does not exist or cannot be formed the controller is not skipped: its
entries have ``validity = "unavailable"``, no value and no gradient, and the reason in
``notes`` — a controller solved on line (MPC: sweep the parameter instead), one that acts
through an actuator model that is not differentiated (a continuous drive rule: the
generation mode), and a law that switches discontinuously (sliding mode without a
boundary layer: its run jumps as a parameter moves, e.g. the drift RMS by 0.8 % between
``k`` and :math:`k (1 + 10^{-6})`, so AD would give the derivative of the run with its switching
sequence held fixed, which is not the slope of the metric).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from reatool.analysis.smooth import DEFAULT_SHARPNESS, SMOOTH_KINDS, smooth_peak
from reatool.control.base import Controller, DesignContext
from reatool.control.tunables import Tunables
from reatool.dynamics.paths import is_model_value
from reatool.errors import InputError, nearest
from reatool.numerics import compile_function
from reatool.simulation import ClosedLoop, design_context

__all__ = ["SensitivityRun", "sensitivities", "metric_expression", "metric_outputs",
           "FORWARD_MAX", "SENSITIVITY_METRICS", "refusal"]

FORWARD_MAX = 1
"""Forward mode up to this many parameters, reverse (adjoint) mode above (one metric:
a reverse sweep costs about as much as two forward directions, see
benchmarks/results/sensitivity.txt)."""

SENSITIVITY_METRICS = ("<output>.rms", "<output>.peak", "<output>.smooth_peak",
                       "energy.drawn")
"""The metric forms that can be differentiated."""

RUN_OPTION_KEYS = ("delay", "sample_time", "dt", "duration")

MAPACCUM_BASE = 20
"""``mapaccum`` nesting base of the differentiated run (CasADi's default is 10; 20 made
the reverse sweep ~10 % cheaper in benchmarks/bench_sensitivity.py, while a flat map,
base ≥ N, took seconds to build for a further ~10 %)."""


# --- results ------------------------------------------------------------------------------

@dataclass
class SensitivityRun:
    r"""One controller × metric: the value and its derivatives (SI).

    Attributes
    ----------
    controller, metric : str
    value : float or None
        ``J`` at the nominal parameters (None where unavailable).
    gradient : dict
        ``{path: g}``, :math:`g = \mathrm{d}J/\mathrm{d}P` (None where undefined: a peak whose
        argmax is not unique).
    elasticity : dict
        ``{path: e}``, :math:`e = (P/J)\,\mathrm{d}J/\mathrm{d}P` (None where :math:`J = 0` or the
        gradient is undefined).
    parameters : dict
        ``{path: P}``, the nominal values.
    mode : str
        ``"forward"`` or ``"reverse"`` (``"none"`` where unavailable).
    notes : list of str
    validity : str
        ``"derivative"``, or ``"unavailable"`` (no derivative: the reason in ``notes``).
    """

    controller: str
    metric: str
    value: float
    gradient: dict[str, float | None]
    elasticity: dict[str, float | None]
    parameters: dict[str, float]
    mode: str
    notes: list[str] = field(default_factory=list)
    validity: str = "derivative"

    def as_json(self) -> dict:
        """The run's entry of ``reatool sensitivity --json`` (``validity`` where not a
        derivative)."""
        out = {"controller": self.controller, "metric": self.metric, "value": self.value,
               "gradient": dict(self.gradient), "elasticity": dict(self.elasticity),
               "parameters": dict(self.parameters), "mode": self.mode}
        if self.notes:
            out["notes"] = list(self.notes)
        if self.validity != "derivative":
            out["validity"] = self.validity
        return out

    def ranked(self) -> list[tuple[str, float, float | None, float | None]]:
        """``(path, P, dJ/dP, elasticity)`` by decreasing |elasticity| (undefined last).

    Returns
    -------
    list of tuple
        ``(path, value, derivative, elasticity)`` rows.
    """
        rows = [(k, self.parameters[k], self.gradient[k], self.elasticity[k])
                for k in self.gradient]
        return sorted(rows, key=lambda r: -1.0 if r[3] is None else -abs(r[3]))


# --- model parameters ----------------------------------------------------------------------

# --- controller parameters -------------------------------------------------------------------

# --- metrics ------------------------------------------------------------------------------------

def metric_outputs(metric: str, plant) -> list[int]:
    """The plant outputs (indices) a metric reads.

    Parameters
    ----------
    metric : str
        A metric name (:data:`SENSITIVITY_METRICS`).
    plant : Plant
        The run's plant.

    Returns
    -------
    list of int
    """
    what, out = _parse_metric(metric, plant)
    if what == "drawn":
        return [plant.output_index(f"{d.name}.{k}") for d in plant.model.dampers
                for k in (("torque" if d.actuator is not None else "force"),
                          "stroke_velocity")]
    return [plant.output_index(out)]


def _parse_metric(metric: str, plant) -> tuple[str, str | None]:
    if metric == "energy.drawn":
        return "drawn", None
    out, _, stat = metric.rpartition(".")
    if stat in ("rms", "peak", "smooth_peak") and out in plant.output_names:
        return stat, out
    raise InputError(f"cannot differentiate metric {metric!r}; use one of "
                     f"{', '.join(SENSITIVITY_METRICS)} with an output of "
                     f"{', '.join(plant.output_names)}", key="--metric")


def metric_expression(loop: ClosedLoop, metric: str, A, O, P, nominal: tuple | None = None,
                      smooth: str = "pnorm", sharpness: float | None = None,
                      outputs: Sequence[int] | None = None
                      ) -> tuple[ca.MX, float | None, list[str]]:
    """A metric as an MX expression of a run's outputs.

    Parameters
    ----------
    loop : ClosedLoop
    metric : str
    A, O : casadi.MX
        The run's accumulated states and outputs
        (:meth:`ClosedLoop.differentiable_function`).
    P : casadi.MX
        The plant parameters (the stroke velocity at the final state).
    nominal : (A0, O0), optional
        Numeric values of ``A, O`` at the nominal point: the peak's argmax and the
        log-sum-exp reference need them.
    smooth, sharpness
        See :func:`reatool.analysis.smooth.smooth_peak`.
    outputs : sequence of int, optional
        The outputs ``O`` holds (``differentiable_function(..., outputs=...)``); default
        the full layout of :meth:`ClosedLoop.function`.

    Returns
    -------
    J : casadi.MX
    reference : float or None
        The peak used as the smooth peak's scale.
    notes : list of str
        A tie at the peak (the derivative is then undefined).
    """
    pl = loop.plant
    what, out = _parse_metric(metric, pl)
    notes: list[str] = []
    if what == "drawn":
        names = [d.name for d in pl.model.dampers]
        if not names:
            return ca.MX(0), None, notes
        x_final = loop.layout.split(A)["x"][:, -1]
        # the stroke velocity is a state (independent of the input and the disturbance)
        y_end = pl.h(x_final, ca.DM.zeros(pl.n_u), ca.DM.zeros(pl.n_w), P)
        dt = loop.options.dt
        J = 0
        for dam in pl.model.dampers:
            d = dam.name
            iV = pl.output_index(f"{d}.stroke_velocity")
            if dam.actuator is None:
                F = loop.output_history(O, pl.output_index(f"{d}.force"), outputs)
            else:  # the drive's force n·Te (the screw's loss is drawn too)
                F = loop.output_history(O, pl.output_index(f"{d}.torque"), outputs) \
                    * pl.screw_ratio(d, P)
            V = loop.output_history(O, iV, outputs)
            Vn = ca.horzcat(V[:, 1:], y_end[iV])
            J = J + ca.sum2(F * (V + Vn)) * (dt / 2)
        return J, None, notes
    y = loop.output_history(O, pl.output_index(out), outputs)
    if what == "rms":
        return ca.sqrt(ca.sum2(y * y) / y.numel()), None, notes
    if nominal is None:
        raise ValueError("the peak metrics need the nominal run")
    y0 = np.asarray(loop.output_history(np.asarray(nominal[1]), pl.output_index(out),
                                        outputs)).ravel()
    a = np.abs(y0)
    i = int(np.argmax(a))
    peak0 = float(a[i])
    if what == "smooth_peak":
        ref = peak0 if peak0 > 0 else 1.0
        return smooth_peak(y, smooth, sharpness, ref), ref, notes
    others = np.delete(a, i)
    if peak0 == 0 or (others.size and others.max() >= peak0 * (1 - 1e-12)):
        notes.append(f"{metric}: the peak is attained at more than one sample; its "
                     "derivative is not defined")
    return float(np.sign(y0[i])) * y[i], None, notes


# --- the computation ----------------------------------------------------------------------

def _resolve(study, paths: Sequence[str], loops: dict) -> None:
    """Check that every path names a parameter (InputError listing the valid ones)."""
    model = study.plant.parameter_paths()
    valid = dict.fromkeys(model)
    for _loop, tun in loops.values():
        valid.update(dict.fromkeys(tun.paths))
    names = {c.name for c in study.controllers}
    for p in paths:
        if p in valid:
            continue
        if p in RUN_OPTION_KEYS:
            raise InputError(f"{p} is a whole number of steps, not differentiable; sweep it "
                             "instead (reatool sweep)", study.path, "--wrt")
        head = p.split(".")
        if head[0] == "controller" and len(head) > 1 and head[1] not in names:
            raise InputError(f"unknown parameter {p!r}: no controller {head[1]!r} (the study "
                             f"has {', '.join(sorted(names))})", study.path, "--wrt")
        if is_model_value(p, study.plant):  # a story's height: not a parameter
            raise InputError(f"{p} is a model value, not a parameter of the plant: it can be "
                             "swept (reatool sweep), not differentiated", study.path, "--wrt")
        near = nearest(p, valid)
        hint = "" if near is None else f" (did you mean {near}?)"
        raise InputError(f"unknown parameter {p!r}; valid: {', '.join(valid)}{hint}",
                         study.path, "--wrt")


def sensitivities(study, wrt: Sequence[str], metrics: Sequence[str], *,
                  controllers: Sequence[str] | None = None, smooth: str = "pnorm",
                  sharpness: float | None = None, mode: str = "auto",
                  compile: bool = False) -> list[SensitivityRun]:
    """Metrics of a study's runs and their derivatives with respect to parameters.

    Parameters
    ----------
    study : Study
    wrt : sequence of str
        Parameter paths (see the module docstring).
    metrics : sequence of str
        Metric names (:data:`SENSITIVITY_METRICS`).
    controllers : sequence of str, optional
        Controllers to differentiate (default: every one of the study; those that cannot
        be differentiated get entries with ``validity = "unavailable"``).
    smooth : {"pnorm", "lse"}
        The smooth peak's form.
    sharpness : float, optional
        Its sharpness (default :data:`reatool.analysis.smooth.DEFAULT_SHARPNESS`).
    mode : {"auto", "forward", "reverse"}
        ``auto``: forward up to :data:`FORWARD_MAX` parameters, reverse above.
    compile : bool
        JIT-compile the derivative Functions (C compiler).

    Returns
    -------
    list of SensitivityRun
        Controller-major, in the order of the study and of ``metrics``.

    Raises
    ------
    InputError
        An unknown parameter path or metric, no controller that can be differentiated.
    ComputationError
        A diverging run.

    Examples
    --------
    >>> import reatool as rt
    >>> study = rt.load_study("studies/sensitivity_sdof.toml")
    >>> runs = rt.sensitivities(study, ["damper.tmd.stiffness"], ["floor1.disp.rms"])
    >>> runs[0].metric, sorted(runs[0].gradient)
    ('floor1.disp.rms', ['damper.tmd.stiffness'])
    """
    wrt = list(dict.fromkeys(wrt))
    if not wrt:
        raise InputError("give at least one parameter", study.path, "--wrt")
    if not metrics:
        raise InputError("give at least one metric", study.path, "--metric")
    if smooth not in SMOOTH_KINDS:
        raise InputError(f"unknown smooth peak {smooth!r}; known: {', '.join(SMOOTH_KINDS)}",
                         study.path, "--smooth")
    if sharpness is not None and not sharpness > 0:
        raise InputError(f"must be positive, got {sharpness}", study.path, "--sharpness")
    if mode not in ("auto", "forward", "reverse"):
        raise InputError(f"must be auto, forward or reverse, got {mode!r}", study.path,
                         "--mode")
    for m in metrics:
        _parse_metric(m, study.plant)
    chosen = (study.controllers if controllers is None
              else [study.controller(n) for n in controllers])
    # loops of the chosen controllers and of the symbolic ones named by a path
    named = {p.split(".")[1] for p in wrt if p.startswith("controller.") and "." in p[11:]}
    loops, refused = {}, {}
    for c in chosen + [c for c in study.controllers if c.name in named and c not in chosen]:
        reason = refusal(c)
        if reason is None:
            loop, ctx = _make_loop(study, c)
            if not loop.actuator.differentiable:
                reason = ("it acts through an actuator model that is not differentiated (a "
                          "continuous drive rule, as the generation mode's)")
            else:
                loops[c.name] = (loop, c.tunables(ctx))
        if reason is not None and c in chosen:
            refused[c.name] = reason
    if not loops or not any(c.name in loops for c in chosen):
        why = "; ".join(f"{n}: {r}" for n, r in refused.items())
        raise InputError(f"no controller to differentiate ({why})", study.path, "controller")
    for path in wrt:
        head = path.split(".")
        if head[0] == "controller" and len(head) > 1 and head[1] in refused:
            raise InputError(f"{path}: controller {head[1]!r} has no derivative: "
                             f"{refused[head[1]]}", study.path, "--wrt")
    _resolve(study, wrt, loops)
    model_idx = study.plant.parameter_paths()
    out = []
    for c in chosen:
        if c.name in refused:
            out.extend(_unavailable(study, c.name, refused[c.name], wrt, metrics, model_idx,
                                    loops))
            continue
        loop, tun = loops[c.name]
        out.extend(_controller_sensitivities(study, loop, tun, wrt, metrics, model_idx,
                                             smooth, sharpness, mode, compile, loops))
    return out


def refusal(c: Controller) -> str | None:
    """Why a controller's runs have no derivative (None: they have): a controller solved
    on line (MPC) or a law that switches discontinuously.

    Parameters
    ----------
    c : Controller
        A controller.

    Returns
    -------
    str or None
        The reason, or None when the runs are differentiable.
    """
    if not c.symbolic:
        return (f"a {c.kind} controller solves a problem at every sample outside the "
                "differentiable run (MPC); sweep the parameter instead (reatool sweep)")
    if not c.continuous_law:
        return (f"the {c.kind} law switches discontinuously (no boundary layer): its run "
                "jumps as a parameter moves, so the metric has no derivative (AD would hold "
                "the switching sequence fixed); give the controller a boundary_layer, or "
                "sweep the parameter")
    return None


def _unavailable(study, name: str, reason: str, wrt, metrics, model_idx, loops
                 ) -> list[SensitivityRun]:
    """The entries of a controller whose runs have no derivative (no value, no gradient)."""
    values = {}
    for path in wrt:
        if path in model_idx:
            values[path] = float(study.plant.p0[model_idx[path]])
        else:
            values[path] = _other_value(path, loops)
    none = dict.fromkeys(wrt)
    return [SensitivityRun(name, metric, None, dict(none), dict(none), dict(values), "none",
                           [f"controller {name!r}: no derivative: {reason}"], "unavailable")
            for metric in metrics]


def _make_loop(study, c: Controller) -> tuple[ClosedLoop, DesignContext]:
    # the metrics read outputs and states only: no energy flows (the run is the same)
    options = dataclasses.replace(study.options, energy=False)
    try:
        ctx = design_context(study.plant, options, study.excitations,
                             nonlinear=study.nonlinear)
        c.design(ctx)
        loop = ClosedLoop(study.plant, c, options, nonlinear=study.nonlinear)
    except InputError as exc:
        raise exc.located(study.path) from None
    return loop, ctx


def _controller_sensitivities(study, loop: ClosedLoop, tun: Tunables, wrt, metrics,
                              model_idx, smooth, sharpness, mode, compile, loops
                              ) -> list[SensitivityRun]:
    pl, c = study.plant, loop.controller
    n_p, n_t = pl.n_p, tun.theta0.size
    W = loop.data(study.excitations)
    outs = sorted({i for m in metrics for i in metric_outputs(m, pl)})
    F = loop.differentiable_function(W, tun.law, n_t, outputs=outs, base=_base(loop.N))
    # the nominal run (divergence check, argmax of peaks)
    A0, O0 = (np.array(m) for m in F(loop.p, tun.theta0))
    loop.check_states(A0, O0)
    # directions: column k = d(p, θ)/dP_k
    S = np.zeros((n_p + n_t, len(wrt)))
    values = {}
    notes = [tun.note] if tun.note else []
    for k, path in enumerate(wrt):
        if path in model_idx:
            i = model_idx[path]
            S[i, k] = 1.0
            values[path] = float(loop.p[i])
            if tun.model_dtheta is not None:
                S[n_p:, k] = tun.model_dtheta(i)
        elif path in tun.paths:
            values[path], S[n_p:, k] = tun.paths[path]
        else:  # another controller's parameter: this run does not depend on it
            values[path] = _other_value(path, loops)
    V = ca.MX.sym("v", n_p + n_t)
    P, TH = V[:n_p], V[n_p:]
    A, O = F(P, TH)
    v0 = np.concatenate([loop.p, tun.theta0])
    runs = []
    for metric in metrics:
        J, _, mnotes = metric_expression(loop, metric, A, O, P, (A0, O0), smooth, sharpness,
                                         outs)
        use = mode
        if use == "auto":
            use = "forward" if len(wrt) <= FORWARD_MAX else "reverse"
        if use == "forward":
            d = ca.jtimes(J, V, ca.DM(S))
            fun = ca.Function("dJ", [V], [J, d])
            fun = compile_function(fun) if compile else fun
            Jv, dv = fun(v0)
            grad = np.array(dv).ravel()
        else:
            g = ca.gradient(J, V)
            fun = ca.Function("dJ", [V], [J, g])
            fun = compile_function(fun) if compile else fun
            Jv, gv = fun(v0)
            grad = S.T @ np.array(gv).ravel()
        Jv = float(Jv)
        undefined = bool(mnotes)
        gradient, elasticity = {}, {}
        for k, path in enumerate(wrt):
            gk = None if undefined else float(grad[k])
            gradient[path] = gk
            elasticity[path] = (None if gk is None or Jv == 0
                                else values[path] / Jv * gk)
        label = metric
        if metric.endswith(".smooth_peak"):
            s = DEFAULT_SHARPNESS[smooth] if sharpness is None else sharpness
            mnotes = mnotes + [f"{metric}: {smooth} with sharpness {s:g}"]
        runs.append(SensitivityRun(c.name, label, Jv, gradient, elasticity, values, use,
                                   notes + mnotes))
    return runs


def _other_value(path: str, loops: dict) -> float:
    """Nominal value of another controller's parameter (this run's derivative is 0)."""
    for _loop, tun in loops.values():  # a sensor's path: any controller that reads it
        if path in tun.paths:
            return float(tun.paths[path][0])
    raise KeyError(path)  # pragma: no cover - _resolve checked the path


def _base(N: int) -> int:
    """mapaccum's nesting base for a run of N samples."""
    return min(N, MAPACCUM_BASE)
