r"""A designed controller's sample law as standalone C (CasADi code generation).

:func:`write_c` writes ``DIR/NAME.c`` and ``DIR/NAME.h`` for one controller whose law
is written in CasADi (proportional, feedforward, state feedback, LQR, sliding mode with
its boundary layer and saturation, generation mode, neural and fuzzy with their
learning state).  The code needs nothing but the C standard library and libm
(``gcc -O2 -c NAME.c``, link with ``-lm``).  Its entry points::

    int NAME_init(double *z);
    int NAME_step(const double *x, const double *d, double *z, double *u);

- ``x``: the measured states in the model's state order (displacements, then
  velocities), SI (m, m/s) — ``NAME_NX`` of them, named in ``NAME_x_names``;
- ``d``: the measured disturbance (floor forces [N], then the ground acceleration
  [m/s²]) — ``NAME_ND``; may be NULL when the law reads none (``NAME_USES_D`` is 0);
- ``z``: the controller's internal state (learning weights, previous samples) —
  ``NAME_NZ`` entries, updated in place; may be NULL when ``NAME_NZ`` is 0;
  ``NAME_init(z)`` sets it to the controller's initial state;
- ``u``: the actuator commands in SI — a force [N] or, with an actuator, a motor torque
  [N·m] per damper (``NAME_NU``, named in ``NAME_u_names``), after the controller's
  saturation and the run's force and power limits.

Both return 0 on success and a negative number when a required pointer is NULL.  One
call is one controller sample (``NAME_SAMPLE_TIME`` seconds apart).  A generation-mode
controller also gets ``int NAME_drive(const double *u, const double *x, double
*u_applied)``: the two-quadrant drive rule that gives the held command its sign from the
stroke velocity of the moment (call it at the drive's own rate).

The law is :meth:`ClosedLoop.law_function <reatool.simulation.ClosedLoop.law_function>`
with the run's limits (:attr:`ClosedLoop.limit`) — the same expression graph the
Python closed loop evaluates, so the C commands agree with it to round-off.

A controller that reads sensors (``kind = "lqg"``, ``"h2"``, any law with ``estimator``
and ``sensors``, a proportional law on one sensor's reading) is written to run on
hardware, from what its sensors read::

    int NAME_init(double *z);
    int NAME_step(const double *y, double *z, double *u);

- ``y``: the sensors' readings, SI, in the order of ``NAME_SENSORS`` (``NAME_NY`` of
  them; index macros ``NAME_Y_<sensor>``) — what the converters give, after the
  instruments' anti-aliasing filters (which the estimator models; they are hardware,
  not in this code);
- ``z``: the estimate :math:`\hat x` (the mechanical states, the excitation's shaping filter's,
  the sensors' filters'), the previous command ``u_{k-1}``, then the inner law's state
  — ``NAME_NZ`` entries named in ``NAME_z_names``;
- ``u`` as above.

Its law is the controller's :meth:`reading_law
<reatool.control.estimator.OutputFeedback.reading_law>` with the run's force limit (a
power limit reads the true stroke velocity, which such a controller does not have: it is
refused), so fed the readings of a Python run it gives that run's commands.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from reatool.control.base import plant_and_controller
from reatool.control.estimator import reads_sensors
from reatool.errors import ComputationError, InputError
from reatool.export.names import disturbance_units, input_units, output_units, state_units
from reatool.files import staged
from reatool.numerics import c_compiler, c_literal
from reatool.simulation import ClosedLoop, RunOptions

__all__ = ["CExport", "c_identifier", "write_c", "law_functions", "reading_law_function",
           "reads_sensors", "compile_shared",
           "c_literal", "header_lines", "check_identifiers", "c_comment", "c_string",
           "header_guard", "check_not_other", "index_macros", "sensor_units", "estimate_names"]


@dataclass
class CExport:
    """What :func:`write_c` wrote.

    Attributes
    ----------
    name : str
        The C prefix (``NAME_step``).
    c_path, h_path : Path
    sizes : dict
        ``{"NX", "ND", "NZ", "NU"}``.
    uses_d : bool
    extra_sources : list of Path
        Further C files to compile with it (MPC: the OSQP solver and its workspaces).
    include_dirs : list of Path
        Include directories those need.
    """

    name: str
    c_path: Path
    h_path: Path
    sizes: dict
    uses_d: bool
    extra_sources: list[Path] = field(default_factory=list)
    include_dirs: list[Path] = field(default_factory=list)

    def sources(self) -> list[Path]:
        """Every C file to compile.

        Returns
        -------
        list of Path
            ``NAME.c`` and the extra sources.
        """
        return [self.c_path, *self.extra_sources]

    def as_json(self) -> dict:
        """The ``reatool export --json`` summary."""
        return {"format": "c", "name": self.name,
                "files": [str(p) for p in [self.c_path, self.h_path, *self.extra_sources]],
                "sizes": self.sizes, "uses_d": self.uses_d,
                "include_dirs": [str(p) for p in self.include_dirs]}


def c_identifier(name: str) -> str:
    """A controller name as a C prefix: every run of characters other than letters and
    digits becomes one ``_``, leading and trailing ones are dropped, and a name that
    then starts with a digit (or is empty) gets ``c_`` before it (``NN-model`` →
    ``NN_model``, ``LQ+-1`` → ``LQ_1``, ``1st`` → ``c_1st``) — a name CasADi's code
    generator takes (a letter first, no ``__``) for ``NAME_law``.  Two names with one
    prefix are refused where both could be exported (:func:`check_identifiers`).

    Parameters
    ----------
    name : str
        The controller's name.

    Returns
    -------
    str
        The C prefix.
    """
    out = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")
    return f"c_{out}".rstrip("_") if not out or out[0].isdigit() else out


def check_identifiers(names, what: str = "controller", key: str | None = None) -> None:
    """Refuse names that share a C prefix (:func:`c_identifier`, also compared without
    regard to case: ``LQ.c`` and ``lq.c`` are one file where case is not significant).

    Parameters
    ----------
    names : iterable of str
        The names.
    what : str
        What they name (in the message: ``"controller"``).
    key : str, optional
        The key named in the message.

    Raises
    ------
    InputError
        One line naming both names and their common prefix.
    """
    seen: dict[str, str] = {}
    for n in names:
        ident = c_identifier(n)
        other = seen.setdefault(ident.casefold(), n)
        if other != n:
            both = sorted({c_identifier(other), ident})
            raise InputError(f"{what}s {other!r} and {n!r} are both written as C "
                             f"{' / '.join(both)} ({both[0]}.c, {both[0]}.h; file names "
                             "compared without case); rename one", key=key)


def c_comment(text: str) -> str:
    """``text`` (a model's free-text name) as it may stand inside a C ``/* */`` comment:
    ``repr`` (no newline, no control character) with every ``*/`` broken up.

    Parameters
    ----------
    text : str
        Any text.

    Returns
    -------
    str
    """
    return repr(str(text)).replace("*/", "* /").replace("/*", "/ *")


def c_string(text: str) -> str:
    """``text`` as a C string literal (quotes, backslashes and non-ASCII escaped).

    Non-ASCII characters are written as octal escapes of their UTF-8 bytes, and ``?`` too
    (no trigraphs).

    Parameters
    ----------
    text : str
        Any text.

    Returns
    -------
    str
        The literal, with its double quotes.
    """
    out = []
    for ch in str(text):
        if ch in '"\\':
            out.append("\\" + ch)
        elif " " <= ch <= "~" and ch != "?":  # ? escaped: no trigraphs
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode("utf-8"))
    return '"' + "".join(out) + '"'


def header_guard(name: str) -> str:
    """The include guard of ``NAME.h`` (keeps the prefix's case).

    Parameters
    ----------
    name : str
        The C prefix.

    Returns
    -------
    str
        ``REATOOL_NAME_H``.
    """
    return f"REATOOL_{name}_H"


def default_options(controller) -> RunOptions:
    """Run options of one sample at the controller's design sample time (no limits)."""
    ctx = controller.context
    ts = float(ctx.sample_time or ctx.dt or 1.0)
    return RunOptions(duration=ts, dt=float(ctx.dt or ts), sample_time=ts)


def law_functions(controller, plant, options: RunOptions | None = None, *, p=None,
                  nonlinear: bool = True) -> tuple[ca.Function, bool, ca.Function | None]:
    """The sample law on the measured states with the run's limits, as CasADi Functions.

    Parameters
    ----------
    controller : Controller
        A designed controller.
    plant : Plant
        The plant it was designed for.
    options : RunOptions, optional
        The run's options (limits, sample time; default :func:`default_options`).
    p : array-like, optional
        Parameter values (default ``plant.p0``).
    nonlinear : bool
        False: the closed loop the law is taken from runs the linearisation at rest
        instead of the plant.

    Returns
    -------
    law : casadi.Function
        ``(x[NX], d[ND], z[NZ]) -> (u[NU], z_next[NZ])``, dense.
    uses_d : bool
        Whether ``u`` or ``z_next`` depend on ``d``.
    drive : casadi.Function or None
        ``(u[NU], x[NX]) -> (u_applied[NU])``: a generation mode's drive rule.

    Raises
    ------
    InputError
        The controller is not written in CasADi (MPC: see :mod:`reatool.export.mpc_c`),
        or its law depends on time (an open-loop signal).
    """
    c = controller
    key = f"controller.{c.name}"
    if not c.symbolic:
        raise InputError(f"controller {c.name!r} ({c.kind}) solves a problem on line; only "
                         "laws written in CasADi (and MPC) can be exported as C", key=key)
    c.require_design()
    loop = ClosedLoop(plant, c, options or default_options(c), nonlinear=nonlinear, p=p)
    law_full = loop.law_function()
    n, nx, nw, nz = plant.n_measured, plant.n_x, plant.n_w, c.n_state
    x = ca.SX.sym("x", n)
    d = ca.SX.sym("d", nw)
    z = ca.SX.sym("z", nz)
    t = ca.SX.sym("t")
    x_full = ca.vertcat(x, ca.SX.zeros(nx - n))
    u, zn = law_full(x_full, d, z, t, ca.SX.zeros(0))
    nlx = loop.limit.size1_in(1)
    u = loop.limit(u, ca.vertcat(x, ca.SX.zeros(nlx - n)), ca.DM(loop.p))
    u, zn = ca.densify(ca.vec(u)), ca.densify(ca.vec(zn))
    out = ca.vertcat(u, zn)
    if ca.depends_on(out, t):
        raise InputError(f"controller {c.name!r} ({c.kind}) depends on time (an open-loop "
                         "signal); NAME_step takes no time", key=key)
    uses_d = bool(nw) and bool(ca.depends_on(out, d))
    law = ca.Function("law", [x, d, z], [u, zn], ["x", "d", "z"], ["u", "z_next"])
    drive = None
    if callable(getattr(c, "actuation", None)):
        ua = ca.SX.sym("u", plant.n_u)
        drive = ca.Function("drive", [ua, x], [ca.densify(ca.vec(c.actuation(ua, x)))],
                            ["u", "x"], ["u_applied"])
    return law, uses_d, drive



def reading_law_function(controller, plant, options: RunOptions | None = None, *, p=None,
                         nonlinear: bool = True) -> tuple[ca.Function, ca.Function | None]:
    """The sample law of a controller that reads sensors, from the readings, with the
    run's limits, as a CasADi Function.

    Parameters
    ----------
    controller : Controller
        A designed controller with sensors (:func:`reads_sensors`).
    plant : Plant
        The plant it was designed for.
    options : RunOptions, optional
        The run's options (limits; default :func:`default_options`).
    p : array-like, optional
        Parameter values (default ``plant.p0``).
    nonlinear : bool
        As :func:`law_functions` (the loop the limits are taken from).

    Returns
    -------
    law : casadi.Function
        ``(y[NY], z[NZ]) -> (u[NU], z_next[NZ])``, dense; ``z`` the state of the
        controller's ``reading_law``.
    drive : casadi.Function or None
        ``(u[NU], x[NX]) -> (u_applied[NU])``: a generation mode's drive rule.

    Raises
    ------
    InputError
        An inner law not written in CasADi (MPC), one that reads the disturbance or the
        time, or a power limit (it reads the true stroke velocity).
    """
    c = controller
    key = f"controller.{c.name}"
    if not c.symbolic:
        raise InputError(f"controller {c.name!r} ({c.kind}) solves a problem on line; its "
                         "C on an estimate is not written", key=key)
    c.require_design()
    loop = ClosedLoop(plant, c, options or default_options(c), nonlinear=nonlinear, p=p)
    ny, nz = len(c.sensors), int(c.n_reading_state)
    y = ca.SX.sym("y", ny)
    z = ca.SX.sym("z", nz)
    w = ca.SX.sym("w", plant.n_w)
    t = ca.SX.sym("t")
    u, zn = c.reading_law(y, z, w, t)
    u, zn = ca.vec(ca.SX(u)), ca.vec(ca.SX(zn))
    if ca.depends_on(ca.vertcat(u, zn), ca.vertcat(w, t)):
        raise InputError(f"controller {c.name!r} ({c.kind}) reads the disturbance or the "
                         "time besides its sensors; NAME_step takes only the readings",
                         key=key)
    x = ca.SX.sym("x", loop.limit.size1_in(1))
    ul = loop.limit(u, x, ca.DM(loop.p))
    if ca.depends_on(ul, x):
        raise InputError(f"controller {c.name!r} reads sensors, not the state: the run's "
                         "power limit (from the stroke velocity) cannot be in its C; "
                         "leave power_limit out to export it", key=key)
    law = ca.Function("law", [y, z], [ca.densify(ul), ca.densify(zn)], ["y", "z"],
                      ["u", "z_next"])
    drive = None
    if callable(getattr(c, "actuation", None)):
        ua = ca.SX.sym("u", plant.n_u)
        xm = ca.SX.sym("x", plant.n_measured)
        drive = ca.Function("drive", [ua, xm], [ca.densify(ca.vec(c.actuation(ua, xm)))],
                            ["u", "x"], ["u_applied"])
    return law, drive


def _sensor_units(plant, sensors) -> list[str]:
    """SI units of the readings."""
    dist = dict(zip(plant.disturbance_names, disturbance_units(plant.disturbances),
                    strict=True))
    out = []
    for s in sensors:
        if s.measures in plant.output_names:
            out.append(output_units(plant, [s.measures])[0])
        elif s.measures in dist:
            out.append(dist[s.measures])
        else:  # a motor's encoder
            out.append("rad" if s.measures.endswith(".angle") else "rad/s")
    return out


def _estimate_names(controller) -> list[str]:
    """Names of the entries of ``z`` of a controller that reads sensors."""
    nu = controller.n_input
    names: list[str] = []
    design = getattr(controller, "design_", None)
    if design is not None:
        names += [f"estimate.{n}" for n in design.model.state_names]
    names += [f"u_previous.{n}" for n in controller.context.plant.input_names][:nu]
    names += [f"law{i + 1}" for i in range(int(controller.n_reading_state) - len(names))]
    return names


def _write_reading_c(plant, controller, out: Path, name: str, options, p, nonlinear
                     ) -> CExport:
    law, drive = reading_law_function(controller, plant, options, p=p, nonlinear=nonlinear)
    law = ca.Function(f"{name}_law", law.sx_in(), law.call(law.sx_in()), ["y", "z"],
                      ["u", "z_next"])
    fns = [law]
    if drive is not None:
        drive = ca.Function(f"{name}_drive_law", drive.sx_in(), drive.call(drive.sx_in()),
                            ["u", "x"], ["u_applied"])
        fns.append(drive)
    sensors = list(controller.sensors)
    ys = [s.name for s in sensors]
    zs = _estimate_names(controller)
    us = list(plant.input_names)
    sizes = {"NY": len(ys), "NZ": int(controller.n_reading_state), "NU": plant.n_u}
    ts = float(controller.context.sample_time or controller.context.dt)
    guard = header_guard(name)
    h = [f"/* {name}.h: controller {c_comment(controller.name)} ({controller.kind}) of "
         "the model", f"   {c_comment(plant.model.name)}, generated by reatool; all "
         "values SI.",
         "   y: the sensors' readings in the order of NAME_SENSORS (after their filters),",
         "   z: the controller's state (the estimate, the previous command, the law's),",
         "   u: actuator commands (N, or N*m with an actuator). */",
         f"#ifndef {guard}", f"#define {guard}", "", "#ifdef __cplusplus", 'extern "C" {',
         "#endif", ""]
    for k in ("NY", "NZ", "NU"):
        h.append(f"#define {name}_{k} {sizes[k]}")
    h += [f"#define {name}_SAMPLE_TIME {c_literal(ts)}  /* s */", ""]
    units = _sensor_units(plant, sensors)
    for i, (s, un, m) in enumerate(zip(sensors, units, _index_macros(f"{name}_Y", ys),
                                       strict=True)):
        h.append(f"#define {name}_Y_{m} {i}  /* {c_comment(s.name)}: "
                 f"{c_comment(s.measures)} [{un}] */")
    for i, (nm, m) in enumerate(zip(us, _index_macros(f"{name}_U", us), strict=True)):
        h.append(f"#define {name}_U_{m} {i}  /* {c_comment(nm)} */")
    h += ["", f"extern const char *const {name}_SENSORS[{max(1, len(ys))}];",
          f"extern const char *const {name}_z_names[{max(1, len(zs))}];",
          f"extern const char *const {name}_u_names[{max(1, len(us))}];", "",
          f"int {name}_init(double *z);",
          f"int {name}_step(const double *y, double *z, double *u);"]
    if drive is not None:
        h.append(f"int {name}_drive(const double *u, const double *x, double *u_applied);")
    h += ["", "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]

    def names_c(arr: str, names: list[str]) -> str:
        items = ", ".join(c_string(n) for n in names) or '""'
        return f"const char *const {name}_{arr}[{max(1, len(names))}] = {{{items}}};"

    z0 = np.asarray(controller.reading_state(), float).ravel()
    nz = sizes["NZ"]
    body = [_casadi_code(fns, f"{name}.c"), "", f'#include "{name}.h"', "",
            names_c("SENSORS", ys), names_c("z_names", zs), names_c("u_names", us), "",
            _array("const double", f"{name}_z0", z0), "",
            f"int {name}_init(double *z) {{",
            f"  int i;\n  if ({nz} > 0 && !z) return -1;",
            f"  for (i = 0; i < {nz}; ++i) z[i] = {name}_z0[i];", "  return 0;", "}", "",
            f"int {name}_step(const double *y, double *z, double *u) {{",
            *_work_decl(law, "l"),
            f"  double z_next[{max(1, nz)}];", "  int i, flag;",
            f"  if (!y || !u || ({nz} > 0 && !z)) return -1;",
            "  arg_l[0] = y; arg_l[1] = z;",
            "  res_l[0] = u; res_l[1] = z_next;",
            f"  flag = {name}_law(arg_l, res_l, iw_l, w_l, 0);",
            "  if (flag) return flag;",
            f"  for (i = 0; i < {nz}; ++i) z[i] = z_next[i];",
            "  return 0;", "}", ""]
    if drive is not None:
        body += [f"int {name}_drive(const double *u, const double *x, double *u_applied) {{",
                 *_work_decl(drive, "d"),
                 "  if (!u || !x || !u_applied) return -1;",
                 "  arg_d[0] = u; arg_d[1] = x; res_d[0] = u_applied;",
                 f"  return {name}_drive_law(arg_d, res_d, iw_d, w_d, 0);", "}", ""]
    c_path, h_path = out / f"{name}.c", out / f"{name}.h"
    check_not_other(h_path, controller.name)
    with staged(out) as stage:
        (stage / h_path.name).write_text("\n".join(h), encoding="utf-8")
        (stage / c_path.name).write_text("\n".join(body), encoding="utf-8")
    return CExport(name, c_path, h_path, sizes, False)


def _macro(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", name).upper()


def _index_macros(prefix: str, names) -> list[str]:
    """``_macro`` of every name, refusing two names with one macro (``a-b`` and ``a_b``,
    ``Floor`` and ``floor``): the second would silently redefine the first."""
    seen: dict[str, str] = {}
    out = []
    for nm in names:
        m = _macro(nm)
        if m in seen:
            raise InputError(f"signals {seen[m]!r} and {nm!r} get one C index macro "
                             f"{prefix}_{m}; rename a story or damper in the model file so "
                             "that names differ in more than case and '-'/'_'", key="name")
        seen[m] = nm
        out.append(m)
    return out


def header_lines(name: str, controller, plant, sizes: dict, uses_d: bool,
                 sample_time: float, note: str = "") -> list[str]:
    """The common part of ``NAME.h``: sizes, index macros and name arrays.

    Parameters
    ----------
    name : str
        The C prefix.
    controller : Controller
        The exported controller.
    plant : Plant
        Its plant (state, disturbance and input names).
    sizes : dict
        ``{"NX", "ND", "NZ", "NU"}``.
    uses_d : bool
        Whether the law reads the measured disturbance.
    sample_time : float
        The law's sample time [s].
    note : str
        A further comment line.

    Returns
    -------
    list of str
        The header's lines, up to the function declarations.
    """
    guard = header_guard(name)
    xs, ds, us = plant.measured_state_names, plant.disturbance_names, plant.input_names
    lines = [f"/* {name}.h: controller {c_comment(controller.name)} ({controller.kind}) of "
             "the model", f"   {c_comment(plant.model.name)}, generated by reatool; all "
             "values SI.", note,
             "   x: measured states (m, m/s), d: measured disturbance (N per floor, then",
             "   the ground acceleration in m/s^2), z: the controller's state, u: actuator",
             "   commands (N, or N*m with an actuator). */",
             f"#ifndef {guard}", f"#define {guard}", "", "#ifdef __cplusplus", 'extern "C" {',
             "#endif", ""]
    for k in ("NX", "ND", "NZ", "NU"):
        lines.append(f"#define {name}_{k} {sizes[k]}")
    lines += [f"#define {name}_USES_D {int(uses_d)}",
              f"#define {name}_SAMPLE_TIME {c_literal(sample_time)}  /* s */", ""]
    for pre, names, units in (("X", xs, state_units(plant.states[:plant.n_measured])),
                              ("D", ds, disturbance_units(plant.disturbances)),
                              ("U", us, input_units(plant.inputs))):
        macros = _index_macros(f"{name}_{pre}", names)
        for i, (nm, un, m) in enumerate(zip(names, units, macros, strict=True)):
            lines.append(f"#define {name}_{pre}_{m} {i}  /* {c_comment(nm)} [{un}] */")
    lines.append("")
    for arr, names in (("x", xs), ("d", ds), ("u", us)):
        if names:
            lines.append(f"extern const char *const {name}_{arr}_names[{len(names)}];")
    lines += ["", f"int {name}_init(double *z);",
              f"int {name}_step(const double *x, const double *d, double *z, double *u);"]
    return lines


def _names_c(name: str, plant) -> list[str]:
    out = []
    for arr, names in (("x", plant.measured_state_names), ("d", plant.disturbance_names),
                       ("u", plant.input_names)):
        if names:
            out.append(f"const char *const {name}_{arr}_names[{len(names)}] = {{"
                       + ", ".join(c_string(n) for n in names) + "};")
    return out


def _array(ctype: str, var: str, values) -> str:
    values = list(values)
    if not values:
        return f"static {ctype} {var}[1] = {{0}};"
    return f"static {ctype} {var}[{len(values)}] = {{" + ", ".join(
        c_literal(v) for v in values) + "};"


def _casadi_code(functions: list[ca.Function], file_name: str) -> str:
    cg = ca.CodeGenerator(file_name, {"with_header": False})
    for f in functions:
        cg.add(f)
    return cg.dump()


def _work_decl(f: ca.Function, tag: str) -> list[str]:
    return [f"  const casadi_real *arg_{tag}[{max(1, f.sz_arg())}];",
            f"  casadi_real *res_{tag}[{max(1, f.sz_res())}];",
            f"  casadi_int iw_{tag}[{max(1, f.sz_iw())}];",
            f"  casadi_real w_{tag}[{max(1, f.sz_w())}];"]


def write_c(plant, controller, out_dir: str | Path, *, options: RunOptions | None = None,
            name: str | None = None, p=None, nonlinear: bool = True) -> CExport:
    """Write a designed controller's sample law as ``out_dir/NAME.c`` and ``NAME.h``.

    Parameters
    ----------
    plant : Plant
        The plant the controller was designed on.
    controller : Controller
        Designed (:func:`reatool.simulation.design.design`), written in CasADi.
    out_dir : str or Path
        An existing directory.
    options : RunOptions, optional
        The run whose limits (force, power) apply (default: none but the
        controller's own).
    name : str, optional
        The C prefix (default :func:`c_identifier` of the controller's name).
    p : array-like, optional
        Parameter values the power limit is evaluated at (default ``plant.p0``).
    nonlinear : bool
        False: the law's closed loop is built on the linearisation at rest instead of
        the plant (as the design's run, :func:`law_functions`).

    Returns
    -------
    CExport

    Raises
    ------
    InputError
        ``out_dir`` does not exist, or the law cannot be exported (see
        :func:`law_functions`).

    Examples
    --------
    >>> import tempfile
    >>> import reatool as rt
    >>> plant = rt.build_plant(rt.load_model("models/sdof_tmd.toml"), hysteresis=False)
    >>> opts = rt.RunOptions(duration=10.0, dt=0.01, sample_time=0.1)
    >>> lq = rt.design(plant, rt.lqr(plant, Q=[2000, 1, 1, 1], R=0.1), opts, nonlinear=False)
    >>> out = rt.write_c(plant, lq, tempfile.mkdtemp(), options=opts, nonlinear=False)
    >>> out.c_path.name, out.h_path.name, out.sizes
    ('LQ.c', 'LQ.h', {'NX': 4, 'ND': 2, 'NZ': 0, 'NU': 1})
    """
    plant, controller = plant_and_controller(plant, controller, "write_c")
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("the output directory does not exist", str(out), "--out")
    name = c_identifier(name or controller.name)
    if reads_sensors(controller):
        return _write_reading_c(plant, controller, out, name, options, p, nonlinear)
    law, uses_d, drive = law_functions(controller, plant, options, p=p, nonlinear=nonlinear)
    law = ca.Function(f"{name}_law", law.sx_in(), law.call(law.sx_in()),
                      ["x", "d", "z"], ["u", "z_next"])
    fns = [law]
    if drive is not None:
        drive = ca.Function(f"{name}_drive_law", drive.sx_in(), drive.call(drive.sx_in()),
                            ["u", "x"], ["u_applied"])
        fns.append(drive)
    sizes = {"NX": plant.n_measured, "ND": plant.n_w, "NZ": controller.n_state,
             "NU": plant.n_u}
    ts = float(controller.context.sample_time or controller.context.dt)
    h = header_lines(name, controller, plant, sizes, uses_d, ts)
    if drive is not None:
        h.append(f"int {name}_drive(const double *u, const double *x, double *u_applied);")
    h += ["", "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {header_guard(name)} */", ""]
    z0 = np.asarray(controller.initial_state(), float).ravel()
    nz = sizes["NZ"]
    body = [_casadi_code(fns, f"{name}.c"), "", f'#include "{name}.h"', "",
            *_names_c(name, plant), "", _array("const double", f"{name}_z0", z0), "",
            f"int {name}_init(double *z) {{",
            f"  int i;\n  if ({nz} > 0 && !z) return -1;",
            f"  for (i = 0; i < {nz}; ++i) z[i] = {name}_z0[i];", "  return 0;", "}", "",
            f"int {name}_step(const double *x, const double *d, double *z, double *u) {{",
            *_work_decl(law, "l"),
            f"  double z_next[{max(1, nz)}];", "  int i, flag;",
            f"  if (!x || !u || ({nz} > 0 && !z) || ({int(uses_d)} && !d)) return -1;",
            "  arg_l[0] = x; arg_l[1] = d; arg_l[2] = z;",
            "  res_l[0] = u; res_l[1] = z_next;",
            f"  flag = {name}_law(arg_l, res_l, iw_l, w_l, 0);",
            "  if (flag) return flag;",
            f"  for (i = 0; i < {nz}; ++i) z[i] = z_next[i];",
            "  return 0;", "}", ""]
    if drive is not None:
        body += [f"int {name}_drive(const double *u, const double *x, double *u_applied) {{",
                 *_work_decl(drive, "d"),
                 "  if (!u || !x || !u_applied) return -1;",
                 "  arg_d[0] = u; arg_d[1] = x; res_d[0] = u_applied;",
                 f"  return {name}_drive_law(arg_d, res_d, iw_d, w_d, 0);", "}", ""]
    c_path, h_path = out / f"{name}.c", out / f"{name}.h"
    check_not_other(h_path, controller.name)
    with staged(out) as stage:  # both whole files or both old ones (a full disk)
        (stage / h_path.name).write_text("\n".join(h), encoding="utf-8")
        (stage / c_path.name).write_text("\n".join(body), encoding="utf-8")
    return CExport(name, c_path, h_path, sizes, uses_d)


def check_not_other(h_path: Path, controller_name: str) -> None:
    """Refuse to overwrite ``NAME.h`` (and ``NAME.c``) written for another controller
    whose name gives the same prefix (``LQ-1`` after ``LQ_1``).

    Parameters
    ----------
    h_path : Path
        The header about to be written.
    controller_name : str
        The controller being exported.

    Raises
    ------
    InputError
        Naming the file and both controllers.
    """
    try:
        first = h_path.read_text(encoding="utf-8", errors="replace").split("\n", 1)[0]
    except OSError:
        return
    m = re.match(r"/\* \S+\.h: (?:MPC )?controller (.*) \(", first)
    mine = c_comment(controller_name)
    if m and m.group(1) != mine:
        raise InputError(f"holds the code of controller {m.group(1)}, not of {mine} (both "
                         f"are written as {h_path.stem}); give another --out or rename "
                         "one", str(h_path), "--out")


def compile_shared(exports, lib_path: str | Path, *, flags=("-O2",),
                   compiler: str | None = None) -> Path:
    """Compile exported controllers into one shared library (for ctypes, tests).

    Parameters
    ----------
    exports : CExport or sequence of CExport
        What :func:`write_c` (or the MPC export) wrote.
    lib_path : str or Path
        The ``.so`` to write.
    flags : sequence of str
        Compiler flags (default ``-O2``).
    compiler : str, optional
        The C compiler (default :func:`reatool.numerics.c_compiler`: ``$CC``, else gcc).

    Returns
    -------
    Path
        ``lib_path``.

    Raises
    ------
    ComputationError
        No compiler, or the compiler failed (its messages in the reason).
    """
    if compiler is None:
        compiler = c_compiler()
        if compiler is None:
            raise ComputationError("no C compiler to compile with (install gcc or set CC)")
    exports = [exports] if isinstance(exports, CExport) else list(exports)
    srcs: list[str] = []
    incs: list[str] = []
    for e in exports:
        srcs += [str(s) for s in e.sources()]
        incs += [f"-I{d}" for d in [e.c_path.parent, *e.include_dirs]]
    cmd = [compiler, *flags, "-fPIC", "-shared", *dict.fromkeys(incs), *dict.fromkeys(srcs),
           "-o", str(lib_path), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise ComputationError(f"{compiler} failed: {res.stderr.strip()[:2000]}")
    return Path(lib_path)


def index_macros(prefix: str, names) -> list[str]:
    """The index-macro suffixes of signal names (upper case, other characters ``_``),
    refusing two names with one macro.

    Parameters
    ----------
    prefix : str
        The macros' prefix (``NAME_Y``), for the message.
    names : sequence of str

    Returns
    -------
    list of str
    """
    return _index_macros(prefix, names)


def sensor_units(plant, sensors) -> list[str]:
    """The SI units of sensors' readings.

    Parameters
    ----------
    plant : Plant
    sensors : sequence of SensorSpec

    Returns
    -------
    list of str
    """
    return _sensor_units(plant, sensors)


def estimate_names(controller) -> list[str]:
    """The names of the state ``z`` of a controller that reads sensors: the estimate's
    entries, the previous command's, then the inner law's.

    Parameters
    ----------
    controller : Controller
        Designed, reading sensors (:func:`reads_sensors`).

    Returns
    -------
    list of str
    """
    return _estimate_names(controller)
