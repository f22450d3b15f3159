"""Controllers from a study's ``[[controller]]`` tables, by ``kind``.

:data:`CONTROLLER_KINDS` maps a kind to a factory ``factory(spec) -> Controller`` that
reads its keys from ``spec.table`` (a :class:`reatool.model.table.Table` located at
``controller.<name>``) and converts weights and gains **from the model file's units to
SI** with the plant's ``state_scale`` / ``input_scale`` / ``output_scale``.  After the
factory returns, every key it did not read is reported as unknown.

A controller family plugs in from its own module::

    from reatool.control.registry import register

    @register("sliding")
    def _sliding(spec):
        ...

Modules of :mod:`reatool.control` are imported on demand: when a study names a kind
that is not registered yet, every module of the package is imported once (so their
``@register`` calls run) before the kind is reported unknown.

Kinds defined here (keys besides ``name``, ``kind``):

- ``passive``: none;
- ``open-loop``: ``signal`` = ``{kind = "sine", amplitude, frequency, phase}``
  (``u = amplitude · sin(frequency · t + phase)``, amplitude a number or one per input,
  frequency an angular frequency, ``"0.5 Hz"`` counts cycles) or a list of points
  ``[[t, u], …]`` (``[t, u_1, u_2, …]`` with several inputs; linear between points,
  constant beyond the first and last), ``force_limit``;
- ``state-feedback``: ``gain`` (``u = −K x``, a list of ``n_x`` numbers for one input or
  ``n_u`` such lists), ``force_limit``;
- ``lqr``: ``Q`` and ``R`` (see :func:`reatool.control.weights.weight_matrix`),
  ``discrete`` (default false), ``force_limit``;
- ``proportional``: ``output`` (an output name) and ``gain`` (``u = +K·y``, input per
  output unit, one or one per input), ``force_limit``;
- ``feedforward``: ``gain`` (``u = K·f`` on the measured wind force, input per force
  unit), optionally ``disturbance`` (one disturbance name instead of the total wind
  force), ``force_limit``;
- ``sliding``: ``method`` (``"pole-placement"`` with ``poles`` [1/s], numbers or
  ``[re, im]`` pairs; or ``"quadratic"`` with ``Q``, file units by state name as for
  ``lqr``), ``gain_margin`` (> 1, default 1.5), ``boundary_layer``, ``force_limit``
  (see :mod:`reatool.control.sliding`);
- ``generation``: ``command`` (force/torque magnitude, one or one per input), ``band``
  (optional stroke velocity), ``safety = {output, limit, controller}`` with
  ``controller`` the name of another (symbolic, 4-quadrant) controller of the same study
  or an inline table, ``force_limit`` (see :mod:`reatool.control.generation`).

Kinds registered by their own modules: ``mpc`` (:mod:`reatool.control.mpc`), ``neural``
(:mod:`reatool.control.learning.neural`) and ``fuzzy`` (:mod:`reatool.control.learning.fuzzy`).

``force_limit`` saturates every input: a force, or a torque where the damper has an
actuator (a bare number in the model's force or torque unit).
"""

from __future__ import annotations

import importlib
import math
import pkgutil
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from reatool.control.base import Controller
from reatool.errors import InputError
from reatool.model.table import Table
from reatool.units import registry as unit_registry
from reatool.units import to_si

__all__ = ["ControllerSpec", "CONTROLLER_KINDS", "register", "known_kinds",
           "make_controller", "input_kinds"]

Factory = Callable[["ControllerSpec"], Controller]

CONTROLLER_KINDS: dict[str, Factory] = {}
"""Registered controller kinds → factories."""

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_+\-]*$")
_discovered = False


def register(kind: str) -> Callable[[Factory], Factory]:
    """Decorator registering ``factory`` for ``kind`` (a later registration wins)."""

    def deco(factory: Factory) -> Factory:
        CONTROLLER_KINDS[kind] = factory
        return factory

    return deco


def _discover() -> None:
    """Import every module of :mod:`reatool.control` once (their ``@register`` calls)."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    import reatool.control as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name.startswith("_") or mod.name == "registry":
            continue
        try:
            importlib.import_module(f"reatool.control.{mod.name}")
        except Exception:  # an optional dependency missing: its kinds stay unavailable
            continue


def known_kinds() -> list[str]:
    """Every registered kind (after importing the controller modules)."""
    _discover()
    return sorted(CONTROLLER_KINDS)


def input_kinds(plant) -> list[str]:
    """``"force"`` or ``"torque"`` for each input of the plant."""
    return ["torque" if n.endswith(".torque") else "force" for n in plant.input_names]


@dataclass
class ControllerSpec:
    """What a factory gets: the controller's table and the plant.

    Attributes
    ----------
    name, kind : str
    table : Table
        The ``[[controller]]`` table, located at ``controller.<name>``; bare numbers in
        the model's units.
    plant : Plant
    options : RunOptions or None
        The study's run options (sample time, dt, delay), where known.
    base_dir : Path or None
        The study file's directory (relative paths).
    """

    name: str
    kind: str
    table: Table
    plant: Any
    options: Any = None
    base_dir: Path | None = None
    extra: dict = field(default_factory=dict)

    @property
    def file(self) -> str | None:
        """The study file."""
        return self.table.file

    @property
    def units(self):
        """The model's unit system."""
        return self.table.units

    def key(self, member: str) -> str:
        """Key path of a member (``controller.LQ.Q``)."""
        return self.table.key(member)

    def error(self, member: str | None, reason: str) -> InputError:
        """An InputError located at a member of the controller's table."""
        return self.table.error(member, reason)

    def input_value(self, value: Any, member: str, index: int) -> float:
        """A force/torque value of input ``index`` in SI (bare numbers in file units)."""
        kind = input_kinds(self.plant)[index]
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise self.error(member, f"expected a {kind} (a number or a quantity string)")
        if isinstance(value, str):
            si = to_si(value, kind, self.units, key=self.key(member), file=self.file)
        else:
            si = float(value) * float(self.plant.input_scale[index])
        if not math.isfinite(si):
            raise self.error(member, f"must be finite, got {value!r}")
        return si

    def force_limit(self) -> float | None:
        """The optional ``force_limit`` (SI force, or torque with an actuator)."""
        value = self.table.raw("force_limit", None)
        if value is None:
            return None
        kinds = set(input_kinds(self.plant))
        if len(kinds) > 1:
            raise self.error("force_limit", "one limit cannot apply to both force and torque "
                             "inputs of this model")
        scales = set(np.round(self.plant.input_scale, 12))
        if len(scales) > 1 and not isinstance(value, str):
            raise self.error("force_limit", "give the limit with its unit")
        si = self.input_value(value, "force_limit", 0)
        if not si > 0:
            raise self.error("force_limit", f"must be positive, got {value!r}")
        return si

    def number_list(self, member: str, value: Any, n: int | None = None) -> np.ndarray:
        """A number or a list of numbers as a float array (length ``n`` if given)."""
        vals = value if isinstance(value, list) else [value]
        if not vals or not all(isinstance(v, int | float) and not isinstance(v, bool)
                               for v in vals):
            raise self.error(member, "expected a number or a list of numbers")
        arr = np.asarray(vals, float)
        if not np.all(np.isfinite(arr)):
            raise self.error(member, "must be finite")
        if n is not None and arr.size not in (1, n):
            raise self.error(member, f"expected 1 or {n} numbers, got {arr.size}")
        return arr


def make_controller(table: dict, plant, *, file: str | Path | None = None,
                    key: str = "controller", options: Any = None,
                    base_dir: str | Path | None = None, units: Any = None,
                    default_name: str | None = None) -> Controller:
    """Build a controller from one ``[[controller]]`` table.

    Parameters
    ----------
    table : dict
        The TOML table (``name``, ``kind`` and the kind's keys).
    plant : Plant
    file : str or Path, optional
        The study file (messages).
    key : str
        The table's key path before its name is known (``controller[2]``).
    options : RunOptions, optional
    base_dir : str or Path, optional
    units : UnitSystem, optional
        Unit system of bare numbers (default the model's).
    default_name : str, optional
        Name when the table has none (default: the kind).

    Returns
    -------
    Controller

    Raises
    ------
    InputError
        Unknown kind (listing the known ones), bad or unknown keys.
    """
    t = Table(table, file, key, units if units is not None else plant.model.units)
    kind = t.string("kind")
    if kind not in CONTROLLER_KINDS:
        _discover()
    if kind not in CONTROLLER_KINDS:
        raise t.error("kind", f"unknown controller kind {kind!r} (known: "
                      f"{', '.join(known_kinds())})")
    name = t.string("name", default_name or kind)
    if not _NAME.match(name):
        raise t.error("name", f"{name!r} is not a valid controller name (letters, digits, "
                      "_, + and -)")
    t.path = f"controller.{name}"
    spec = ControllerSpec(name=name, kind=kind, table=t, plant=plant, options=options,
                          base_dir=None if base_dir is None else Path(base_dir))
    controller = CONTROLLER_KINDS[kind](spec)
    t.finish()
    controller.name = name
    return controller


# --- the basic kinds ----------------------------------------------------------------------

@register("passive")
def _passive(spec: ControllerSpec) -> Controller:
    from reatool.control.basic import Passive

    return Passive(spec.name)


def _angular_frequency(spec: ControllerSpec, sig: Table, member: str) -> float:
    value = sig.raw(member)
    omega = to_si(value, "frequency", spec.units, key=sig.key(member), file=spec.file)
    if isinstance(value, str):
        try:
            if "hertz" in str(unit_registry().Quantity(value.strip()).units):
                omega *= 2.0 * math.pi
        except Exception:
            pass
    if not (math.isfinite(omega) and omega > 0):
        raise sig.error(member, f"must be positive, got {value!r}")
    return omega


def _sine_signal(spec: ControllerSpec, sig: Table) -> Callable:
    n_u = spec.plant.n_u
    kind = sig.string("kind", choices=("sine",))
    del kind
    amp = sig.raw("amplitude")
    amps = amp if isinstance(amp, list) else [amp] * n_u
    if len(amps) != n_u:
        raise sig.error("amplitude", f"expected one amplitude or {n_u} (one per input)")
    a = np.array([spec.input_value(v, "signal.amplitude", i) for i, v in enumerate(amps)])
    omega = _angular_frequency(spec, sig, "frequency")
    phase = sig.number("phase", 0.0)
    sig.finish()

    def signal(t):
        if isinstance(t, ca.SX | ca.MX):
            return ca.DM(a) * ca.sin(omega * t + phase)
        return a * np.sin(omega * float(t) + phase)

    return signal


def _points_signal(spec: ControllerSpec, points: list) -> Callable:
    n_u = spec.plant.n_u
    rows = []
    for i, row in enumerate(points):
        if not isinstance(row, list) or len(row) != n_u + 1:
            shape = "[t, u]" if n_u == 1 else "[t, " + ", ".join(
                f"u{j + 1}" for j in range(n_u)) + "]"
            raise spec.error("signal", f"point {i + 1}: expected {shape}")
        t_si = to_si(row[0], "time", spec.units, key=spec.key("signal"), file=spec.file)
        rows.append([t_si] + [spec.input_value(v, "signal", j) for j, v in enumerate(row[1:])])
    if len(rows) < 2:
        raise spec.error("signal", "expected at least 2 points [t, u]")
    data = np.array(rows)
    tp, up = data[:, 0], data[:, 1:]
    if np.any(np.diff(tp) <= 0):
        raise spec.error("signal", "the times of the points must increase")

    def signal(t):
        if isinstance(t, ca.SX | ca.MX):
            out = []
            for j in range(n_u):
                v = ca.MX(up[0, j]) if isinstance(t, ca.MX) else ca.SX(up[0, j])
                for k in range(len(tp) - 1):
                    slope = (up[k + 1, j] - up[k, j]) / (tp[k + 1] - tp[k])
                    seg = up[k, j] + slope * (t - tp[k])
                    v = ca.if_else(t >= tp[k], seg, v)
                v = ca.if_else(t >= tp[-1], up[-1, j], v)
                out.append(v)
            return ca.vertcat(*out)
        return np.array([np.interp(float(t), tp, up[:, j]) for j in range(n_u)])

    return signal


@register("open-loop")
def _open_loop(spec: ControllerSpec) -> Controller:
    from reatool.control.basic import OpenLoop

    value = spec.table.raw("signal")
    if isinstance(value, dict):
        signal = _sine_signal(spec, spec.table.sub("signal"))
    elif isinstance(value, list):
        signal = _points_signal(spec, value)
    else:
        raise spec.error("signal", "expected {kind = \"sine\", amplitude, frequency} or a "
                         "list of [t, u] points")
    return OpenLoop(signal, spec.name, spec.force_limit())


@register("state-feedback")
def _state_feedback(spec: ControllerSpec) -> Controller:
    from reatool.control.basic import StateFeedback
    from reatool.control.weights import gain_to_si

    pl = spec.plant
    value = spec.table.raw("gain")
    try:
        K = np.array(value, dtype=float)
    except (TypeError, ValueError):
        K = None
    if K is None or _has_bool(value) or K.ndim not in (1, 2):
        raise spec.error("gain", "expected a list of numbers (one input) or a list of lists")
    K = np.atleast_2d(K)
    n_x = pl.n_measured
    if K.shape != (pl.n_u, n_x):
        raise spec.error("gain", f"expected {pl.n_u}x{n_x} entries (inputs "
                         f"{', '.join(pl.input_names)}; states "
                         f"{', '.join(pl.measured_state_names)}), "
                         f"got {K.shape[0]}x{K.shape[1]}")
    if not np.all(np.isfinite(K)):
        raise spec.error("gain", "must be finite")
    return StateFeedback(gain_to_si(K, pl.input_scale, pl.measured_state_scale), spec.name,
                         spec.force_limit())


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, list):
        return any(_has_bool(v) for v in value)
    return False


@register("lqr")
def _lqr(spec: ControllerSpec) -> Controller:
    from reatool.control.lqr import LQRController
    from reatool.control.weights import weight_matrix

    pl, t = spec.plant, spec.table
    Q = weight_matrix(t.raw("Q"), pl.measured_state_names, pl.measured_state_scale,
                      file=spec.file,
                      key=spec.key("Q"), require="psd")
    R = weight_matrix(t.raw("R"), pl.input_names, pl.input_scale, file=spec.file,
                      key=spec.key("R"), require="pd")
    return LQRController(spec.name, Q, R, discrete=t.boolean("discrete", False),
                         force_limit=spec.force_limit())


@register("proportional")
def _proportional(spec: ControllerSpec) -> Controller:
    from reatool.control.proportional import Proportional

    pl, t = spec.plant, spec.table
    output = t.string("output")
    if output not in pl.output_names:
        raise spec.error("output", f"unknown output {output!r}; known: "
                         f"{', '.join(pl.output_names)}")
    iy = pl.output_index(output)
    if pl.output_kinds[iy] in ("force", "torque", "power", "acceleration"):
        raise spec.error("output", f"output {output!r} depends on the input; feed back a "
                         "displacement, drift, velocity or stroke")
    K = spec.number_list("gain", t.raw("gain"), pl.n_u)
    K = np.broadcast_to(K, (pl.n_u,)) * pl.input_scale / pl.output_scale[iy]
    return Proportional(output, K, spec.name, spec.force_limit())


@register("feedforward")
def _feedforward(spec: ControllerSpec) -> Controller:
    from reatool.control.proportional import Feedforward

    pl, t = spec.plant, spec.table
    dist = t.string("disturbance", None)
    if dist is not None and dist not in pl.disturbance_names:
        raise spec.error("disturbance", f"unknown disturbance {dist!r}; known: "
                         f"{', '.join(pl.disturbance_names)}")
    iw = pl.disturbance_names.index(dist) if dist is not None else 0
    K = spec.number_list("gain", t.raw("gain"), pl.n_u)
    K = np.broadcast_to(K, (pl.n_u,)) * pl.input_scale / pl.disturbance_scale[iw]
    return Feedforward(K, dist, spec.name, spec.force_limit())


def _poles(spec: ControllerSpec, value: Any) -> np.ndarray:
    """Poles as numbers (real) or ``[re, im]`` pairs (a complex pole; give its conjugate
    too)."""
    if not isinstance(value, list) or not value:
        raise spec.error("poles", "expected a list of poles [1/s]: numbers, or [re, im] "
                         "pairs for complex poles")
    out = []
    for v in value:
        if isinstance(v, int | float) and not isinstance(v, bool):
            out.append(complex(float(v), 0.0))
        elif (isinstance(v, list) and len(v) == 2 and not _has_bool(v)
              and all(isinstance(e, int | float) for e in v)):
            out.append(complex(float(v[0]), float(v[1])))
        else:
            raise spec.error("poles", f"expected a number or an [re, im] pair, got {v!r}")
    p = np.array(out)
    if not np.all(np.isfinite(p)):
        raise spec.error("poles", "must be finite")
    return p.real if np.all(p.imag == 0) else p


@register("sliding")
def _sliding(spec: ControllerSpec) -> Controller:
    """Keys: method ("pole-placement" | "quadratic"), poles (1/s) or Q (file units, like
    lqr), gain_margin (> 1, default 1.5), boundary_layer (width of sigma, SI with the
    surface normalised as in :mod:`reatool.control.sliding`), force_limit."""
    from reatool.control.sliding import SlidingController
    from reatool.control.weights import weight_matrix

    pl, t = spec.plant, spec.table
    method = t.string("method", "pole-placement", choices=("pole-placement", "quadratic"))
    poles = Q = None
    if method == "pole-placement":
        if t.has("Q"):
            raise spec.error("Q", "Q is for method = \"quadratic\"; pole placement uses poles")
        poles = _poles(spec, t.raw("poles"))
    else:
        if t.has("poles"):
            raise spec.error("poles", "poles are for method = \"pole-placement\"")
        Q = weight_matrix(t.raw("Q"), pl.measured_state_names, pl.measured_state_scale,
                          file=spec.file, key=spec.key("Q"), require="psd")
    gm = t.number("gain_margin", 1.5)
    bl = t.raw("boundary_layer", None)
    if bl is not None:
        bl = spec.number_list("boundary_layer", bl, pl.n_u)
    try:
        return SlidingController(spec.name, method, poles, Q, gain_margin=gm,
                                 boundary_layer=bl, force_limit=spec.force_limit())
    except InputError as exc:
        raise exc.located(spec.file) from None


def _other_controller_table(spec: ControllerSpec, name: str) -> dict:
    """The ``[[controller]]`` table named ``name`` of the same study."""
    tables = spec.extra.get("controller_tables")
    if tables is None and spec.file is not None and Path(spec.file).is_file():
        from reatool.model.table import read_toml

        data = read_toml(Path(spec.file)).get("controller", [])
        tables = data if isinstance(data, list) else []
    for tab in tables or []:
        if isinstance(tab, dict) and tab.get("name", tab.get("kind")) == name:
            return tab
    raise spec.error("safety.controller", f"no controller named {name!r} in the study")


@register("generation")
def _generation(spec: ControllerSpec) -> Controller:
    """Keys: command (force/torque magnitude, one or one per input), band (optional
    stroke velocity), safety = {output, limit, controller} (controller: the name of
    another controller of the study, or an inline table), force_limit."""
    from reatool.control.generation import Generation, SafetyMonitor

    pl, t = spec.plant, spec.table
    raw = t.raw("command")
    vals = raw if isinstance(raw, list) else [raw] * pl.n_u
    if len(vals) != pl.n_u:
        raise spec.error("command", f"expected one command or {pl.n_u} (one per input)")
    command = np.array([spec.input_value(v, "command", i) for i, v in enumerate(vals)])
    if np.any(command < 0):
        raise spec.error("command", "must be a magnitude (not negative)")
    band = None
    if t.has("band"):
        braw = t.raw("band")
        bvals = braw if isinstance(braw, list) else [braw]
        band = np.array([to_si(v, "velocity", spec.units, key=spec.key("band"),
                               file=spec.file) for v in bvals])
        if not np.all(np.isfinite(band) & (band > 0)):
            raise spec.error("band", "must be positive")
    safety = None
    st = t.sub("safety", None)
    if st is not None:
        output = st.string("output")
        if output not in pl.output_names:
            raise st.error("output", f"unknown output {output!r}; known: "
                           f"{', '.join(pl.output_names)}")
        kind = pl.output_kinds[pl.output_index(output)]
        if kind not in ("length", "velocity"):
            raise st.error("output", f"output {output!r} is a {kind}; monitor a "
                           "displacement, drift, stroke or velocity")
        limit = st.quantity("limit", kind, positive=True)
        ref = st.raw("controller")
        if isinstance(ref, str):
            if ref == spec.name:
                raise st.error("controller", "must name another controller of the study")
            table, key = _other_controller_table(spec, ref), f"controller.{ref}"
        elif isinstance(ref, dict):
            table, key = ref, st.key("controller")
        else:
            raise st.error("controller", "expected the name of another controller of the "
                           "study (or an inline controller table)")
        if table.get("kind") == "generation":
            raise st.error("controller", "must be a 4-quadrant controller, not another "
                           "generation mode")
        other = make_controller(table, pl, file=spec.file, key=key, options=spec.options,
                                base_dir=spec.base_dir, units=spec.units,
                                default_name=ref if isinstance(ref, str) else "safety")
        if not other.symbolic:
            raise st.error("controller", f"controller {other.name!r} ({other.kind}) is not "
                           "symbolic; the safety monitor needs a controller written in "
                           "CasADi (proportional, lqr, sliding, state-feedback …)")
        st.finish()
        safety = SafetyMonitor(output, limit, other)
    try:
        return Generation(spec.name, command, band=band, safety=safety,
                          force_limit=spec.force_limit())
    except InputError as exc:
        raise exc.located(spec.file) from None
