"""What can be optimised or constrained: quantities of a run as CasADi expressions.

Each quantity has two expressions of the run's outputs (SI): the **exact** value (what
``reatool run`` reports: ``max |y|`` over the samples for a peak) and the **smooth** one
the optimiser differentiates (a peak through :func:`reatool.analysis.smooth.smooth_peak`,
q-mean or log-sum-exp with the stated sharpness and the starting design's exact peak as
its fixed reference; everything else is already smooth and equal to its exact value).

Names:

- ``<output>.rms``, ``<output>.peak`` of one plant output (``floor1.drift.rms``,
  ``tmd.stroke.peak``, ``tmd.power.peak``);
- ``<group>.rms`` (the largest RMS over the group) and ``<group>.peak`` (the peak over
  the group and the samples), a group being every output ending in ``.<group>``:
  ``drift``, ``drift_ratio``, ``disp``, ``vel``, ``acc``, ``stroke``, ``stroke_velocity``,
  ``force``, ``torque``, ``power``, ``shear``;
- ``energy.drawn``: the work the drives put in, ``Σ ∫ F s' dt`` (the convention of
  :mod:`reatool.analysis.sensitivity`);
- the evaluation criteria that are functions of one run (:mod:`reatool.analysis.criteria`)
  by their numerators — ``J1`` (``drift_ratio.peak``, or ``drift.peak`` without story
  heights), ``J2`` (``acc.peak``), ``J3`` (``base.shear.peak``), ``J4``
  (``drift_ratio.rms``), ``J5`` (``acc.rms``), ``J6`` (``base.shear.rms``), ``J12``
  (``stroke.peak``), ``R2`` (``energy.drawn``): the baseline the criteria divide by is a
  run of the same structure, which moves with model variables, so the optimiser uses the
  un-normalised quantity (the same optimum whenever the baseline is fixed).

Criteria that count (J15–J17), the ductilities and hysteretic work of Bouc–Wen stories and
the ``max(p, 0)`` power sums are not offered: they are not differentiable or need the
nonlinear run's energy records.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from reatool.analysis.sensitivity import metric_expression
from reatool.analysis.smooth import smooth_peak
from reatool.errors import InputError

__all__ = ["GROUPS", "CRITERION_QUANTITIES", "resolve_quantity", "check_quantity",
           "quantity_outputs", "quantity_expressions", "si_unit"]

GROUPS = ("drift", "drift_ratio", "disp", "vel", "acc", "stroke", "stroke_velocity", "force",
          "torque", "power", "shear")

CRITERION_QUANTITIES = {"J1": "drift_ratio.peak", "J2": "acc.peak", "J3": "base.shear.peak",
                        "J4": "drift_ratio.rms", "J5": "acc.rms", "J6": "base.shear.rms",
                        "J12": "stroke.peak", "R2": "energy.drawn"}
"""Criterion → the quantity the optimiser uses (its numerator)."""

_SI = {"length": "m", "velocity": "m/s", "acceleration": "m/s^2", "force": "N",
       "power": "W", "torque": "N*m", "dimensionless": "", "energy": "J"}


def resolve_quantity(name: str, plant) -> str:
    """A criterion's quantity (``J1`` → ``drift_ratio.peak``), else the name itself."""
    q = CRITERION_QUANTITIES.get(name, name)
    if q.startswith("drift_ratio.") and not _members("drift_ratio", plant):
        q = "drift." + q.split(".", 1)[1]
    return q


def _members(group: str, plant) -> list[str]:
    return [n for n in plant.output_names if n.rsplit(".", 1)[-1] == group]


def _parse(name: str, plant) -> tuple[str, list[str]]:
    """``(stat, outputs)``: stat in rms/peak/drawn."""
    q = resolve_quantity(name, plant)
    if q == "energy.drawn":
        return "drawn", []
    out, _, stat = q.rpartition(".")
    if stat in ("rms", "peak"):
        if out in plant.output_names:
            return stat, [out]
        if out in GROUPS and _members(out, plant):
            return stat, _members(out, plant)
    raise ValueError(name)


def check_quantity(name: str, plant, file=None, key: str = "quantity") -> None:
    """Raise an InputError (located) unless ``name`` is a differentiable quantity."""
    try:
        _parse(name, plant)
    except ValueError:
        raise InputError(
            f"{name!r} is not a differentiable quantity; use <output>.rms, <output>.peak, "
            f"<group>.rms/.peak ({', '.join(GROUPS)}), energy.drawn or one of the criteria "
            f"{', '.join(CRITERION_QUANTITIES)}", file, key) from None


def si_unit(name: str, plant) -> str:
    """The SI unit of a quantity (``""`` for ratios)."""
    stat, outs = _parse(name, plant)
    if stat == "drawn":
        return "J"
    return _SI.get(plant.output_kinds[plant.output_index(outs[0])], "")


def quantity_outputs(name: str, plant) -> list[int]:
    """The plant outputs (indices) a quantity reads."""
    stat, outs = _parse(name, plant)
    if stat == "drawn":
        return [plant.output_index(f"{d.name}.{k}") for d in plant.model.dampers
                for k in (("torque" if d.actuator is not None else "force"),
                          "stroke_velocity")]
    return [plant.output_index(o) for o in outs]


def quantity_expressions(loop, name: str, A, O, P, outputs: Sequence[int], *,
                         first: int = 0, smooth: str = "pnorm",
                         sharpness: float | None = None, reference: float | None = None
                         ) -> tuple[ca.MX, ca.MX]:
    """The exact and the smooth expression of a quantity.

    Parameters
    ----------
    loop : ClosedLoop
    name : str
    A, O, P : casadi.MX
        The run's states, outputs (of ``differentiable_function(..., outputs=outputs)``)
        and parameters.
    outputs : sequence of int
    first : int
        The first output column (integration step) counted (a steady-state window).
    smooth, sharpness
        The peak's surrogate (:func:`reatool.analysis.smooth.smooth_peak`).
    reference : float, optional
        The surrogate's fixed scale (the starting design's exact value); None: 1.

    Returns
    -------
    exact, smooth : casadi.MX
    """
    pl = loop.plant
    stat, outs = _parse(name, pl)
    if stat == "drawn":
        J, _, _ = metric_expression(loop, "energy.drawn", A, O, P, outputs=outputs)
        J = ca.MX(J) if not isinstance(J, ca.MX) else J
        return J, J
    ys = [loop.output_history(O, pl.output_index(o), outputs)[:, first:] for o in outs]
    ref = 1.0 if not reference else float(reference)
    if stat == "rms":
        r = [ca.sqrt(ca.sum2(y * y) / y.numel()) for y in ys]
        if len(r) == 1:
            return r[0], r[0]
        R = ca.vertcat(*r)
        return ca.mmax(R), smooth_peak(R, smooth, sharpness, ref)
    Y = ca.vertcat(*ys)
    return ca.mmax(ca.fabs(Y)), smooth_peak(Y, smooth, sharpness, ref)
