"""The ball screw's efficiency as a loss: the torque it transmits, motoring or back-driven.

A ball screw of lead ``pitch`` turns the stroke ``s`` into the rotor angle
``θ = n s`` with ``n = 2π/pitch`` whatever its efficiency (kinematics).  The
efficiency acts on the force the screw transmits from the machine's electromagnetic
torque ``Te`` (the rotor's inertia and viscous reactions ``J θ''`` and ``B θ'`` pass
losslessly, so the passive dynamics do not depend on the efficiency):

- while the machine drives the screw (motoring, ``Te θ' > 0``): ``F = η n Te``;
- while the screw back-drives the machine (generating, ``Te θ' < 0``): ``F = n Te / η_b``.

Either way the screw dissipates ``P_loss = (n Te − F) s' ≥ 0``.

The switch is at zero power, where the stroke velocity ``s'`` (or ``Te``) changes sign.
So that Jacobians exist it is smoothed in ``s'``: with ``ξ = s'/w`` (``w`` the
smoothing width, a stroke velocity) and ``h(ξ) = tanh(max(ξ, 0))²``,

``F = n [Te + (η − 1)(Te₊ h(ξ) − Te₋ h(−ξ)) + (1/η_b − 1)(Te₊ h(−ξ) − Te₋ h(ξ))]``

(``Te₊ = max(Te, 0)``, ``Te₋ = max(−Te, 0)``).  This is exact for ``|s'| ≥ 3 w`` to
within 1 % of the loss (``h(3) = 0.990``), continuously differentiable in ``s'``, equal
to ``n Te`` at ``s' = 0`` (so the linearisation at rest is the lossless screw's) and it
keeps ``P_loss ≥ 0`` everywhere.  A smaller width is closer to the discontinuous loss
but makes the equations stiffer near velocity reversals: the force factor changes by
``(1/η_b − η) n |Te|`` over about ``w``.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

__all__ = ["screw_torque", "screw_factor"]


def screw_factor(xi: Any) -> Any:
    """``h(ξ) = tanh(max(ξ, 0))²``: 0 for ``ξ <= 0``, rising smoothly to 1.

    Parameters
    ----------
    xi : float or casadi expression
        The argument ``ξ``.

    Returns
    -------
    float or casadi expression
        ``h(ξ)``, in [0, 1).
    """
    return ca.tanh(ca.fmax(xi, 0)) ** 2


def screw_torque(te: Any, stroke_velocity: Any, efficiency: Any, backdrive: Any,
                 width: float) -> Any:
    """The torque the screw transmits (``F = n · screw_torque``), see the module notes.

    Parameters
    ----------
    te : casadi.SX or float
        Electromagnetic torque of the machine [N·m].
    stroke_velocity : casadi.SX or float
        ``s'`` [m/s].
    efficiency, backdrive : casadi.SX or float
        ``η`` (motoring) and ``η_b`` (back-driven), in (0, 1].
    width : float
        Smoothing width [m/s].

    Returns
    -------
    casadi.SX
        ``Te`` scaled by the efficiency of the direction the power flows.
    """
    xi = stroke_velocity / width
    hp, hm = screw_factor(xi), screw_factor(-xi)
    tp, tm = ca.fmax(te, 0), ca.fmax(-te, 0)
    return (te + (efficiency - 1) * (tp * hp - tm * hm)
            + (1 / backdrive - 1) * (tp * hm - tm * hp))
