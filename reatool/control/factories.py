"""Controllers from Python, with the study-file contract.

Each function takes the plant first and the controller's keys as a study's
``[[controller]]`` table would give them: **weights and gains in the model file's
units**, weights by state name with a ``default`` (``Q={"floor1.z": 2000, "default":
1}``), quantity strings wherever a file accepts them (``force_limit="37 kip"``).  They
return an undesigned controller; :func:`reatool.simulate.simulate` (or
:func:`reatool.simulate.design`) designs it for its run.

Examples
--------
>>> import reatool as rt
>>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
>>> lq = rt.lqr(plant, Q={"floor1.z": 2000, "default": 1}, R=0.1)
>>> lq.name, lq.kind
('LQ', 'lqr')
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from reatool.control.base import Controller
from reatool.control.registry import make_controller

__all__ = ["controller", "passive", "open_loop", "state_feedback", "lqr", "proportional",
           "feedforward", "sliding", "generation", "mpc", "neural", "fuzzy"]


def _plain(value: Any) -> Any:
    """numpy arrays and numbers as the plain lists/floats a TOML table holds."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def controller(plant, kind: str, *, name: str | None = None, **keys: Any) -> Controller:
    """A controller of any study-file kind, from its table's keys.

    Parameters
    ----------
    plant : Plant
    kind : str
        A controller kind (``reatool.control.registry.known_kinds()``).
    name : str, optional
        Its name (default: the kind's usual name).
    **keys
        The kind's keys, as in a study file (model file units; ``None`` leaves a key
        out).

    Raises
    ------
    InputError
        An unknown kind or key, a value the kind does not accept.
    """
    table = {"kind": kind, **{k: _plain(v) for k, v in keys.items() if v is not None}}
    if name is not None:
        table["name"] = name
    return make_controller(table, plant, key=f"controller.{name or kind}")


def passive(plant, *, name: str = "passive") -> Controller:
    """No command: the dampers (and actuators' reflected inertia and damping) only."""
    return controller(plant, "passive", name=name)


def open_loop(plant, signal: Any, *, name: str = "open-loop",
              force_limit: Any = None) -> Controller:
    """A prescribed signal: ``{"kind": "sine", "amplitude", "frequency", "phase"}`` or
    ``[[t, u], …]`` points (file units)."""
    return controller(plant, "open-loop", name=name, signal=signal, force_limit=force_limit)


def state_feedback(plant, gain: Any, *, name: str = "state-feedback",
                   force_limit: Any = None) -> Controller:
    """``u = −K x`` on the measured states, ``K`` in the model file's units."""
    return controller(plant, "state-feedback", name=name, gain=gain, force_limit=force_limit)


def lqr(plant, Q: Any, R: Any, *, name: str = "LQ", discrete: bool = False,
        force_limit: Any = None) -> Controller:
    """Linear quadratic regulator (seed ch. 5) with weights in the model file's units.

    Parameters
    ----------
    plant : Plant
    Q : number, list, matrix or dict
        State weight on the measured states (``{"floor1.z": 2000, "default": 1}``).
    R : number, list or matrix
        Input weight.
    name : str
    discrete : bool
        Design for the plant sampled at the run's sample time.
    force_limit : number or str, optional
        Saturation (file units, or a quantity string).
    """
    return controller(plant, "lqr", name=name, Q=Q, R=R, discrete=discrete,
                      force_limit=force_limit)


def proportional(plant, output: str, gain: Any, *, name: str = "P",
                 force_limit: Any = None) -> Controller:
    """``u = +K·y`` of a named output (the seed's sign), ``K`` in file units."""
    return controller(plant, "proportional", name=name, output=output, gain=gain,
                      force_limit=force_limit)


def feedforward(plant, gain: Any, *, name: str = "FF", disturbance: str | None = None,
                force_limit: Any = None) -> Controller:
    """``u = K·f`` on the measured wind force (or one named disturbance)."""
    return controller(plant, "feedforward", name=name, gain=gain, disturbance=disturbance,
                      force_limit=force_limit)


def sliding(plant, *, poles: Any = None, Q: Any = None, name: str = "SM",
            gain_margin: float | None = None, boundary_layer: Any = None,
            gains: str | None = None, force_limit: Any = None) -> Controller:
    """Sliding mode (seed ch. 6): a pole-placement surface (``poles`` [1/s]) or a
    quadratic-minimisation surface (``Q``, file units); ``boundary_layer`` a velocity
    (file units or a quantity string), ``gains`` ``"scaled"`` or ``"offset"``."""
    method = "quadratic" if Q is not None else "pole-placement"
    return controller(plant, "sliding", name=name, method=method, poles=poles, Q=Q,
                      gain_margin=gain_margin, boundary_layer=boundary_layer, gains=gains,
                      force_limit=force_limit)


def generation(plant, command: Any, *, name: str = "GEN", band: Any = None,
               safety: Mapping | None = None, force_limit: Any = None) -> Controller:
    """The 2-quadrant generation mode (seed ch. 10), optionally with a safety monitor
    ``{"output", "limit", "controller": {inline table}}``."""
    return controller(plant, "generation", name=name, command=command, band=band,
                      safety=safety, force_limit=force_limit)


def mpc(plant, *, name: str = "MPC", **keys: Any) -> Controller:
    """Model predictive control (keys as in a study: ``horizon``, ``Q``, ``R``,
    ``force_limit``, ``stroke_limit``, ``power_limit``, …)."""
    return controller(plant, "mpc", name=name, **keys)


def neural(plant, inputs: Any, *, name: str = "NN", **keys: Any) -> Controller:
    """The on-line learning neural-network controller (seed ch. 7)."""
    return controller(plant, "neural", name=name, inputs=inputs, **keys)


def fuzzy(plant, inputs: Any, training: Mapping, *, name: str = "fuzzy",
          **keys: Any) -> Controller:
    """The adaptive fuzzy controller (seed ch. 8), its rule base from a training run
    (``training = {"controller": {inline table}, "pairs": 50, "duration": …}``)."""
    return controller(plant, "fuzzy", name=name, inputs=inputs, training=training, **keys)
