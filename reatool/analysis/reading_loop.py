r"""The sampled part of a loop whose controller reads sensors, as matrices.

A controller with ``[[sensor]]`` readings (an estimator — ``kind = "lqg"``, ``"h2"``,
``estimator = "kalman"`` or ``"observer"`` — or a proportional law on one sensor) reads,
at sample ``k``,

.. math::

    y_k = C_y x_k + D_y u_{k-1} + F_y w_k, \qquad
    \varphi_k = C_f s_k + D_f y_k, \qquad s_{k+1} = A_f s_k + B_f y_k,

    r_k = \mathrm{diag}(1 + \mathrm{gain\_error})\, \varphi_k + \mathrm{bias} + v_k,

the plant's measured signals at its state, the input the actuator holds (the previous
command) and the disturbance, through the sensors' digital filters, with white reading
noise :math:`v_k` of variance :math:`\mathrm{noise}^{2}` per sample plus, for a converter,
its rounding :math:`\mathrm{step}^{2}/12`
(:attr:`SensorSpec.noise_variance <reatool.dynamics.sensors.SensorSpec.noise_variance>`).
From the readings its own law (:meth:`reading_law
<reatool.control.estimator.OutputFeedback.reading_law>`, what the hardware computes) gives

.. math::

    u_k = K_r r_k + K_\zeta \zeta_k + K_w w_k, \qquad
    \zeta_{k+1} = A_r r_k + A_\zeta \zeta_k + A_w w_k

on its state :math:`\zeta` (the estimate, the previous command, the inner law's), where
that law is linear: its Jacobian constant, zero at rest and exact at random points of
several magnitudes.  :func:`reading_loop` reads these matrices from the designed
controller and the plant's own measurement expressions (at the loop's parameters), or
refuses in one line what is not linear: a sensor's saturation, a law with a limit or a
switch (sliding, MPC, learning), a measured signal that is not linear in the state.  A
converter is taken by its rounding noise only (its range's clipping is not modelled:
:mod:`reatool.analysis.covariance` refuses a reading whose stationary spread reaches it).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from reatool.control.estimator import reads_sensors
from reatool.errors import InputError
from reatool.numerics import affine_part

__all__ = ["ReadingLoop", "ReadingRows", "reading_loop", "reading_rows", "reads_sensors",
           "NotLinearLoop", "MONTE_CARLO", "affine_map"]

MONTE_CARLO = ("use reatool run with the stochastic excitation (a Monte Carlo over seeds) "
               "for this loop")
"""The pointer of every refusal."""


class NotLinearLoop(InputError):
    """A loop that covariance analysis cannot take (not linear, or not modelled)."""


@dataclass
class ReadingLoop:
    r"""The readings and the controller of a loop with sensors (module docstring), SI.

    Attributes
    ----------
    Cy, Dy, Fy : numpy.ndarray
        The measured signals :math:`y = C_y x + D_y u_{k-1} + F_y w`.
    Af, Bf, Cf, Df : numpy.ndarray
        The sensors' filters.
    gain, bias : numpy.ndarray
        :math:`1 + \mathrm{gain\_error}` and the bias of each reading.
    noise : numpy.ndarray
        Each reading's noise variance per sample (with a converter's rounding).
    Kr, Kz, Kw, Ar, Az, Aw : numpy.ndarray
        The controller's law on the readings.
    sensors : list of str
        The sensors' names, in the order of the readings.
    quantized : list of str
        The sensors with a converter.
    ranges, steps : dict
        ``{index: value}`` of the converters' full scales and steps (SI).
    """

    Cy: np.ndarray
    Dy: np.ndarray
    Fy: np.ndarray
    Af: np.ndarray
    Bf: np.ndarray
    Cf: np.ndarray
    Df: np.ndarray
    gain: np.ndarray
    bias: np.ndarray
    noise: np.ndarray
    Kr: np.ndarray
    Kz: np.ndarray
    Kw: np.ndarray
    Ar: np.ndarray
    Az: np.ndarray
    Aw: np.ndarray
    sensors: list
    quantized: list
    ranges: dict
    steps: dict

    @property
    def n_zeta(self) -> int:
        """States of the controller's law."""
        return self.Az.shape[0]

    @property
    def n_filter(self) -> int:
        """States of the sensors' filters."""
        return self.Af.shape[0]


@dataclass
class ReadingRows:
    r"""One sample of a reading loop as rows on a stacked vector :math:`\chi`
    (:func:`reading_rows`).

    Attributes
    ----------
    y, r, u : numpy.ndarray
        The measured signals :math:`y_k`, the readings :math:`r_k` and the command
        :math:`u_k`.
    z_next, s_next : numpy.ndarray
        The controller's next state :math:`\zeta_{k+1}` and the filters'
        :math:`s_{k+1}`.
    """

    y: np.ndarray
    r: np.ndarray
    u: np.ndarray
    z_next: np.ndarray
    s_next: np.ndarray


def reading_rows(rd: ReadingLoop, X: np.ndarray, Z: np.ndarray, S: np.ndarray,
                 U_prev: np.ndarray, W: np.ndarray, V: np.ndarray,
                 one: np.ndarray) -> ReadingRows:
    r"""The module docstring's equations of one sample as linear maps of a vector
    :math:`\chi` that stacks what the caller steps (a loop's state, its inputs, a constant).

    Parameters
    ----------
    rd : ReadingLoop
        The readings and the law.
    X, Z, S, U_prev, W, V : numpy.ndarray
        The rows that give the plant's state :math:`x_k`, the controller's state
        :math:`\zeta_k`, the filters' :math:`s_k`, the held input :math:`u_{k-1}`, the
        disturbance :math:`w_k` and the readings' noise :math:`v_k` from :math:`\chi`
        (each: its entries by the entries of :math:`\chi`).
    one : numpy.ndarray
        The row that gives the constant 1 (zeros: no bias).

    Returns
    -------
    ReadingRows
        The rows of :math:`y_k, r_k, u_k, \zeta_{k+1}, s_{k+1}`.
    """
    Y = rd.Cy @ X + rd.Dy @ U_prev + rd.Fy @ W
    R = rd.gain[:, None] * (rd.Cf @ S + rd.Df @ Y) + V + np.outer(rd.bias, one)
    U = rd.Kr @ R + rd.Kz @ Z + rd.Kw @ W
    return ReadingRows(Y, R, U, rd.Ar @ R + rd.Az @ Z + rd.Aw @ W, rd.Af @ S + rd.Bf @ Y)


def affine_map(outputs, inputs: list) -> np.ndarray | None:
    """The constant Jacobian of symbolic ``outputs`` in ``inputs``, or None where the map
    is not linear (a Jacobian that depends on the inputs, a value at zero that is not zero,
    a value at random points that is not the Jacobian's product).

    Parameters
    ----------
    outputs : casadi.SX
        A column.
    inputs : list of casadi.SX
        Columns; nothing else may be free in ``outputs``.

    Returns
    -------
    numpy.ndarray or None
        Shape: the outputs by the inputs' entries, in order.
    """
    part = affine_part(outputs, ca.vertcat(*inputs))
    if part is None or not np.all(part[1] == 0.0):
        return None
    return part[0]


def reading_loop(loop) -> ReadingLoop:
    """The matrices of a sensor-reading controller's loop (module docstring).

    Parameters
    ----------
    loop : ClosedLoop
        A loop of a designed controller that :func:`reads_sensors`.

    Returns
    -------
    ReadingLoop

    Raises
    ------
    NotLinearLoop
        A saturating sensor, a law on the readings that is not linear, a measured
        signal that is not linear in the plant's state.
    """
    c, plant = loop.controller, loop.plant
    name = f"controller {c.name!r}"
    sa = c.sensor_array
    if c.force_limit is not None or getattr(c.inner, "force_limit", None) is not None:
        raise NotLinearLoop(f"{name} (kind {c.kind}): its force limit is not linear; "
                            f"{MONTE_CARLO}")
    for s in sa.specs:
        if s.saturation is not None:
            raise NotLinearLoop(f"{name}: sensor {s.name!r} saturates (saturation), which "
                                f"is not linear; {MONTE_CARLO}")
    measure = sa.measurement_function(plant)
    x, u, w = (ca.SX.sym(k, n) for k, n in (("x", plant.n_x), ("u", plant.n_u),
                                             ("w", plant.n_w)))
    y = measure(x, u, w, ca.DM(loop.p))
    J = affine_map(y, [x, u, w])
    if J is None:
        raise NotLinearLoop(f"{name}: a signal its sensors measure is not linear in the "
                            f"plant's state; {MONTE_CARLO}")
    nx, nu = plant.n_x, plant.n_u
    Cy, Dy, Fy = J[:, :nx], J[:, nx:nx + nu], J[:, nx + nu:]
    ns, nz = sa.n_sensors, int(c.n_reading_state)
    r, zc = ca.SX.sym("r", ns), ca.SX.sym("zc", nz)
    t = ca.SX.sym("t")
    try:
        u_out, z_out = c.reading_law(r, zc, w, t)
        out = ca.vertcat(ca.vec(ca.SX(u_out)), ca.vec(ca.SX(z_out)))
        law = None if ca.depends_on(out, t) else affine_map(out, [r, zc, w])
    except (RuntimeError, TypeError, ValueError, NotImplementedError):
        law = None  # a law that does not take symbols (MPC, a Python callable)
    if law is None:
        raise NotLinearLoop(f"{name} (kind {c.kind}): its law on the sensors' readings is "
                            f"not linear (a limit, a switch or a solver: sliding, MPC, "
                            f"learning); {MONTE_CARLO}")
    K, Z = law[:nu], law[nu:]
    specs = sa.specs
    gain = np.array([1.0 + s.gain_error for s in specs], float)
    bias = np.array([s.bias for s in specs], float)
    return ReadingLoop(
        Cy, Dy, Fy, np.asarray(sa.Af, float), np.asarray(sa.Bf, float),
        np.asarray(sa.Cf, float), np.asarray(sa.Df, float), gain, bias,
        np.array([s.noise_variance for s in specs], float),
        K[:, :ns], K[:, ns:ns + nz], K[:, ns + nz:], Z[:, :ns], Z[:, ns:ns + nz],
        Z[:, ns + nz:], [s.name for s in specs],
        [s.name for s in specs if s.quantization is not None],
        {i: s.quantization.range for i, s in enumerate(specs) if s.quantization is not None},
        {i: s.quantization.step for i, s in enumerate(specs) if s.quantization is not None})
