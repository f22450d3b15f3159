r"""Sensors: what a controller measures, with the errors of real instruments.

A sensor measures one signal of the plant — any named output (a level's absolute
acceleration ``floor8.acc``, a drift, a displacement, a damper's stroke or stroke
velocity, the actuator's force or torque …), the ground acceleration (``ground.acc``,
a disturbance entry), or an actuated damper's motor angle and speed (``tmd.angle`` [rad],
``tmd.speed`` [rad/s]: the encoder, :math:`\theta = n \cdot \mathrm{stroke}` through the ball screw)
— sampled at the controller's sample time.  Its reading at sample
``k`` is

:math:`r_k = \mathrm{sat}(\mathrm{quant}((1 + \mathrm{gain\_error})\,\varphi(y_k) + \mathrm{bias} +
v_k))`, :math:`y_k = g(x_k, u_{k-1}, w_k, p)`

with ``g`` the plant's own output expressions at its full state and the run's parameters
(:meth:`SensorArray.measurement_function`: a swept stiffness, a Bouc–Wen story, a lossy
screw are read as they are; absolute accelerations carry the direct terms of the input and
of the loads) — an estimator is designed on their rows ``C, D, F`` linearised at rest on
the nominal model (:func:`reatool.dynamics.linearize`) —, ``u_{k-1}``
the input held at the instant of the sample (the previous command), :math:`\varphi` an optional
low-pass filter (Butterworth or Bessel of a given order and cutoff, the digital filter at
the sample rate obtained by the bilinear transform with pre-warping; its states are
states of the loop), ``v_k`` white Gaussian noise of RMS ``noise`` (band-limited white at
the sample rate, a seeded generator whose state is part of the loop state, so every
engine draws the same numbers), then an optional converter (``quantization``: ``bits``
over :math:`\pm\mathrm{range}`) and an optional saturation (:math:`\pm\mathrm{saturation}`).
``bias`` and
``gain_error`` are the instrument's deviations from its nominal reading: an estimator is
designed on the nominal sensor (without them) and does not know them.

Study-file ``[[sensor]]`` table (bare numbers in the model's unit of the measured
signal; ``cutoff`` in Hz)::

    [[sensor]]
    name = "a8"
    measures = "floor8.acc"
    noise = 0.02                    # RMS, the output's unit (or "0.002 g")
    seed = 1                        # the noise generator's seed (default 0)
    bias = 0.0
    gain_error = 0.0                # relative: 0.01 reads 1 % high
    filter = { kind = "butterworth", order = 2, cutoff = "20 Hz" }
    quantization = { bits = 16, range = "2 g" }
    saturation = "1.5 g"

The noise generator is Park and Miller's minimal standard generator (multiplier 48271,
modulus :math:`2^{31} - 1`), whose products stay below :math:`2^{53}` and so are exact in double
precision on every engine, two draws per sample turned into a Gaussian by the Box–Muller
transform.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reatool.dynamics.plant import Plant
from reatool.errors import InputError, nearest
from reatool.model.table import Table
from reatool.numerics import block_diagonal
from reatool.units import UnitSystem, to_si

__all__ = ["SENSOR_KEYS", "FILTER_KEYS", "QUANTIZATION_KEYS", "FILTER_KINDS", "FilterSpec",
           "Quantization", "SensorSpec", "SensorArray", "measurable_signals", "read_sensor",
           "sensor_from_table", "noise_stream", "box_muller", "generator_sequence",
           "gaussian_draws", "LCG_MULTIPLIER", "LCG_MODULUS"]

SENSOR_KEYS = ("name", "measures", "noise", "seed", "bias", "gain_error", "filter",
               "quantization", "saturation")
"""The keys of a ``[[sensor]]`` table."""
FILTER_KEYS = ("kind", "order", "cutoff")
"""The keys of a sensor's ``filter`` table."""
QUANTIZATION_KEYS = ("bits", "range")
"""The keys of a sensor's ``quantization`` table."""
FILTER_KINDS = ("butterworth", "bessel")
"""The low-pass filters a sensor may have."""

LCG_MULTIPLIER = 48271.0
"""Multiplier of the noise generator (Park–Miller minimal standard, revised)."""
LCG_MODULUS = 2147483647.0
"""Its modulus, ``2³¹ − 1``."""


def box_muller(g, fmod=np.fmod, log=np.log, cos=np.cos, sqrt=np.sqrt):
    r"""One standard normal draw from a noise generator's state: two steps of the
    recurrence :math:`g \leftarrow a g \bmod m` (:data:`LCG_MULTIPLIER`,
    :data:`LCG_MODULUS`) and the Box–Muller transform of the two states,
    :math:`\sqrt{-2 \ln(g_1 / m)} \cos(2 \pi g_2 / m)`.

    Works on numpy values and (with CasADi's ``fmod``, ``log``, ``cos``, ``sqrt``) on
    symbols: the same operations.

    Parameters
    ----------
    g : array-like or casadi.SX
        The generators' states (whole numbers in :math:`[1, m - 1]`).
    fmod, log, cos, sqrt : callable
        The operations (default numpy's).

    Returns
    -------
    radius, cosine :
        The draw's two factors: the draw is ``radius * cosine``.
    g_next :
        The generators' next states (:math:`g_2`).
    """
    g1 = fmod(LCG_MULTIPLIER * g, LCG_MODULUS)
    g2 = fmod(LCG_MULTIPLIER * g1, LCG_MODULUS)
    return sqrt(-2.0 * log(g1 / LCG_MODULUS)), cos(2.0 * math.pi * g2 / LCG_MODULUS), g2


def gaussian_draws(g):
    """The standard normal draws of the generators' states ``g`` (a CasADi column:
    :func:`box_muller`'s product of its two factors, elementwise).

    Parameters
    ----------
    g : casadi.SX, (k, 1)

    Returns
    -------
    casadi.SX, (k, 1)
    """
    radius, cosine, _ = box_muller(g, ca.fmod, ca.log, ca.cos, ca.sqrt)
    return radius * cosine


def generator_sequence(g0: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Noise generators stepped over ``n`` samples from the states ``g0``, every sample
    at once: the states (the recurrence of :func:`box_muller`, two steps a sample, in
    integers: :math:`g_k = a^{2k} g_0 \bmod m`, the powers by doubling) and the draws
    (:func:`box_muller` of each sample's state, numpy's functions).

    The states are those a run steps through, exactly (the recurrence's products stay
    below :math:`2^{53}`, so the floating-point ``fmod`` is exact too); a draw may differ
    from the generated code's in its last bit (numpy's vectorised logarithm).

    Parameters
    ----------
    g0 : numpy.ndarray, shape (columns, k)
        Whole numbers in :math:`[1, m - 1]`.
    n : int

    Returns
    -------
    G : numpy.ndarray, shape (columns, n + 1, k)
        The states at each sample's start and after the last.
    D : numpy.ndarray, shape (columns, n, k)
        Each sample's draws.
    """
    m, a = int(LCG_MODULUS), int(LCG_MULTIPLIER)
    g0 = np.asarray(g0, float)
    a2 = a * a % m
    powers = np.empty(n + 1, np.int64)  # a^(2k) mod m, filled by doubling
    powers[0] = 1
    filled = 1
    while filled < n + 1:
        more = min(filled, n + 1 - filled)
        powers[filled:filled + more] = powers[:more] * pow(a2, filled, m) % m
        filled += more
    G = powers[None, :, None] * g0.astype(np.int64)[:, None, :] % m
    g1 = (G[:, :-1] * a % m).astype(float)
    g2 = G[:, 1:].astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.sqrt(-2.0 * np.log(g1 / LCG_MODULUS))
    return G.astype(float), radius * np.cos(2.0 * math.pi * g2 / LCG_MODULUS)


@dataclass(frozen=True)
class FilterSpec:
    """A sensor's low-pass filter.

    Attributes
    ----------
    kind : str
        ``"butterworth"`` or ``"bessel"``.
    order : int
    cutoff : float
        Cutoff frequency [Hz] (Bessel: of the same -3 dB point).
    """

    kind: str
    order: int
    cutoff: float


@dataclass(frozen=True)
class Quantization:
    r"""A sensor's converter.

    Attributes
    ----------
    bits : int
    range : float
        Full scale :math:`\pm\mathrm{range}` (SI, the measured signal's unit).
    """

    bits: int
    range: float

    @property
    def step(self) -> float:
        r"""One least significant bit, :math:`2\,\mathrm{range} / 2^{\mathrm{bits}}` (SI)."""
        return 2.0 * self.range / 2.0 ** self.bits


@dataclass(frozen=True)
class SensorSpec:
    """One sensor as read from its table (SI numbers).

    Attributes
    ----------
    name, measures : str
        The sensor's name and the signal it measures.
    kind : str
        The measured signal's kind (``"acceleration"`` …).
    noise : float
        RMS of the white noise per sample (SI); 0 for none.
    seed : int
    bias, gain_error : float
    filter : FilterSpec or None
    quantization : Quantization or None
    saturation : float or None
    key : str
        Its key path (messages).
    file : str or None
    """

    name: str
    measures: str
    kind: str
    noise: float = 0.0
    seed: int = 0
    bias: float = 0.0
    gain_error: float = 0.0
    filter: FilterSpec | None = None
    quantization: Quantization | None = None
    saturation: float | None = None
    key: str = "sensor"
    file: str | None = None

    @property
    def noise_variance(self) -> float:
        r"""The reading's noise variance the estimator designs with: :math:`\mathrm{noise}^{2}` plus
        the converter's rounding :math:`\mathrm{step}^{2}/12` (SI²)."""
        q = 0.0 if self.quantization is None else self.quantization.step ** 2 / 12.0
        return self.noise ** 2 + q


def measurable_signals(plant: Plant) -> dict[str, str]:
    """Every signal a sensor may measure, with its kind: the plant's outputs and the
    ground-acceleration entries of the disturbance.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    dict
        ``{name: kind}``.
    """
    out = {s.name: s.kind for s in plant.outputs}
    for s in plant.disturbances:
        if s.quantity.startswith("acc"):
            out[s.name] = s.kind
    for name in _motor_signals(plant):
        out[name] = "dimensionless" if name.endswith(".angle") else "frequency"
    return out


def _motor_signals(plant: Plant) -> dict[str, tuple[str, float]]:
    r"""``{<damper>.angle | <damper>.speed: (stroke output, n)}`` of the actuated dampers:
    the motor's encoder angle [rad] and speed [rad/s], :math:`\theta = n \cdot \mathrm{stroke}`
    (``n`` the ball screw's ratio at the nominal parameters)."""
    out = {}
    for d in plant.model.dampers:
        if d.actuator is None:
            continue
        n = float(plant.screw_ratio(d.name, plant.p0))
        out[f"{d.name}.angle"] = (f"{d.name}.stroke", n)
        out[f"{d.name}.speed"] = (f"{d.name}.stroke_velocity", n)
    return out


def read_sensor(t: Table, plant: Plant) -> SensorSpec:
    """One ``[[sensor]]`` table (the keys in the module docstring).

    Parameters
    ----------
    t : Table
        The table, located (``sensor[2]``), with the model's units.
    plant : Plant

    Returns
    -------
    SensorSpec

    Raises
    ------
    InputError
        A missing or unknown key (with the nearest accepted one), a signal the plant does
        not have (with the nearest one), a negative noise, a filter or converter that is
        not one.
    """
    name = t.string("name")
    if not name or any(c.isspace() for c in name):
        raise t.error("name", f"{name!r} is not a sensor name (no spaces)")
    measures = t.string("measures")
    signals = measurable_signals(plant)
    if measures not in signals:
        near = nearest(measures, list(signals))
        hint = (f"did you mean {near}?" if near else
                "e.g. " + ", ".join(list(signals)[:4]))
        raise t.error("measures", f"the plant has no output {measures!r} ({hint})")
    kind = signals[measures]

    def value(key: str, default: Any) -> float | None:
        v = t.raw(key, default)
        if v is None:
            return None
        si = to_si(v, kind, t.units, key=t.key(key), file=t.file)
        if not math.isfinite(si):
            raise t.error(key, f"must be finite, got {v!r}")
        return si

    noise = float(value("noise", 0.0) or 0.0)
    if noise < 0:
        raise t.error("noise", f"must not be negative, got {t.raw('noise')!r}")
    seed = t.raw("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise t.error("seed", f"expected a non-negative integer, got {seed!r}")
    bias = float(value("bias", 0.0) or 0.0)
    gain_error = t.number("gain_error", 0.0)
    if gain_error <= -1.0:
        raise t.error("gain_error", f"must be above -1 (a reading of the signal's sign), "
                      f"got {gain_error!r}")
    saturation = value("saturation", None)
    if saturation is not None and not saturation > 0:
        raise t.error("saturation", "must be positive")
    filt = None
    ft = t.sub("filter", None)
    if ft is not None:
        fkind = ft.string("kind", "butterworth", FILTER_KINDS)
        order = ft.raw("order", 2)
        if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 8:
            raise ft.error("order", f"expected an integer from 1 to 8, got {order!r}")
        cutoff = float(ft.quantity("cutoff", "frequency", positive=True) or 0.0)
        ft.finish()
        filt = FilterSpec(fkind, order, cutoff)
    quant = None
    qt = t.sub("quantization", None)
    if qt is not None:
        bits = qt.raw("bits")
        if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 32:
            raise qt.error("bits", f"expected an integer from 1 to 32, got {bits!r}")
        rv = qt.raw("range")
        rng = to_si(rv, kind, t.units, key=qt.key("range"), file=t.file)
        if not (math.isfinite(rng) and rng > 0):
            raise qt.error("range", f"must be positive, got {rv!r}")
        qt.finish()
        quant = Quantization(bits, rng)
    t.finish()
    return SensorSpec(name=name, measures=measures, kind=kind, noise=noise, seed=seed,
                      bias=bias, gain_error=gain_error, filter=filt, quantization=quant,
                      saturation=saturation, key=t.path, file=t.file)


def sensor_from_table(table: Any, plant: Plant, *, file: str | None = None,
                      key: str = "sensor", units: UnitSystem | None = None) -> SensorSpec:
    """A sensor from a table given as a dict (an inline table of a controller, Python).

    Parameters
    ----------
    table : dict
    plant : Plant
    file : str, optional
    key : str
        Its key path.
    units : UnitSystem, optional
        Units of bare numbers (default the model's).

    Returns
    -------
    SensorSpec
    """
    t = Table(table, file, key, plant.model.units if units is None else units)
    return read_sensor(t, plant)


def noise_stream(label: str) -> int:
    r"""The noise stream of a record in an evaluation: every sensor's generator is seeded
    from its ``seed``, its place and this number, so that each record has its own noise,
    the same whatever the order, batch or worker of the runs.

    Parameters
    ----------
    label : str
        The record's name.

    Returns
    -------
    int
        :math:`1 + \mathrm{crc32}(\mathrm{label}) \bmod (2^{31} - 1)` (UTF-8), never 0 (a plain
        run's stream).
    """
    return 1 + zlib.crc32(str(label).encode("utf-8")) % (2 ** 31 - 1)


def _filter_ss(f: FilterSpec, T: float, spec: SensorSpec
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The digital filter ``(A, B, C, D)`` at the sample time ``T``."""
    nyquist = 0.5 / T
    if not f.cutoff < nyquist:
        raise InputError(f"filter cutoff {f.cutoff:g} Hz is not below the Nyquist frequency "
                         f"{nyquist:g} Hz of the sample time {T:g} s", spec.file,
                         f"{spec.key}.filter.cutoff")
    A, B, C, D = _digital_filter(f.kind, f.order, f.cutoff, T)
    return A.copy(), B.copy(), C.copy(), D.copy()


@functools.lru_cache(maxsize=256)
def _digital_filter(kind: str, order: int, cutoff: float, T: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The digital filter of a kind, order and cutoff [Hz] at ``T`` (designed once: the
    same filter behind several sensors, a sweep's repeated designs)."""
    import scipy.signal as ss  # on first use: importing it costs a run's set-up

    if kind == "butterworth":
        zpk = ss.butter(order, cutoff, fs=1.0 / T, output="zpk")
    else:
        zpk = ss.bessel(order, cutoff, fs=1.0 / T, output="zpk", norm="mag")
    A, B, C, D = ss.zpk2ss(*zpk)
    return (np.atleast_2d(A), np.asarray(B).reshape(-1, 1), np.asarray(C).reshape(1, -1),
            np.asarray(D).reshape(1, 1))


def _is_symbolic(*values: Any) -> bool:
    return any(isinstance(v, ca.SX | ca.MX | ca.DM) for v in values)


class SensorArray:
    r"""The sensors of a controller, at its sample time: the measurement equations, the
    filters, the noise generators.

    Parameters
    ----------
    specs : sequence of SensorSpec
    plant : Plant
    linear : LinearPlant
        The mechanical linearisation at rest (the rows of the output equations).
    sample_time : float
        [s].

    Attributes
    ----------
    C, D, F : ndarray
        :math:`y = C x + D u + F w` (SI; ``n_s`` rows).
    Af, Bf, Cf, Df : ndarray
        The filters, block-diagonal: :math:`\xi_{k+1} = A_f \xi_k + B_f y_k`,
        :math:`\varphi = C_f \xi_k + D_f y_k`
        (a sensor without a filter: a row of ``Df`` equal to 1).
    n_filter, n_noise : int
        Filter states; sensors with noise (one generator state each).
    """

    def __init__(self, specs, plant: Plant, linear, sample_time: float):
        self.specs = tuple(specs)
        self._initial_states: dict[int, np.ndarray] = {}
        self.T = float(sample_time)
        n_m = np.asarray(linear.A).shape[0]
        names = list(linear.output_names)
        rows_C, rows_D, rows_F = [], [], []
        dist = list(linear.disturbance_names)
        motor = _motor_signals(plant)
        for s in self.specs:
            if s.measures in motor:
                base, n = motor[s.measures]
                i = names.index(base)
                rows_C.append(n * np.asarray(linear.C, float)[i])
                rows_D.append(n * np.asarray(linear.D, float)[i])
                rows_F.append(n * np.asarray(linear.Dw, float)[i])
            elif s.measures in names:
                i = names.index(s.measures)
                rows_C.append(np.asarray(linear.C, float)[i])
                rows_D.append(np.asarray(linear.D, float)[i])
                rows_F.append(np.asarray(linear.Dw, float)[i])
            else:  # a disturbance entry (the ground acceleration)
                rows_C.append(np.zeros(n_m))
                rows_D.append(np.zeros(plant.n_u))
                rows_F.append(np.eye(plant.n_w)[dist.index(s.measures)])
        ns = len(self.specs)
        self.C = np.array(rows_C, float).reshape(ns, n_m)
        self.D = np.array(rows_D, float).reshape(ns, plant.n_u)
        self.F = np.array(rows_F, float).reshape(ns, plant.n_w)
        blocks = []
        for s in self.specs:
            if s.filter is None:
                blocks.append((np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                               np.ones((1, 1))))
            else:
                blocks.append(_filter_ss(s.filter, self.T, s))
        self.Af, self.Bf, self.Cf, self.Df = (block_diagonal(*[b[k] for b in blocks])
                                              for k in range(4))
        nf = sum(b[0].shape[0] for b in blocks)
        self.Af = self.Af.reshape(nf, nf)
        self.Bf = self.Bf.reshape(nf, ns)
        self.Cf = self.Cf.reshape(ns, nf)
        self.Df = self.Df.reshape(ns, ns)
        self.n_filter = nf
        self.noisy = [i for i, s in enumerate(self.specs) if s.noise > 0]
        self.n_noise = len(self.noisy)

    @property
    def n_sensors(self) -> int:
        """Number of sensors."""
        return len(self.specs)

    @property
    def n_state(self) -> int:
        """The sensors' states in the loop: the filters', then one per noise generator."""
        return self.n_filter + self.n_noise

    @property
    def names(self) -> list[str]:
        """The sensors' names, in the order of the readings."""
        return [s.name for s in self.specs]

    @property
    def noise_entries(self) -> np.ndarray:
        """The entries of the sensors' state that are noise generators (one per noisy
        sensor, after the filters' states)."""
        return self.n_filter + np.arange(self.n_noise)

    @property
    def noise_variances(self) -> np.ndarray:
        """Each reading's noise variance for an estimator (:attr:`SensorSpec.noise_variance`)."""
        return np.array([s.noise_variance for s in self.specs], float)

    def initial_state(self, stream: int = 0) -> np.ndarray:
        """Filters at rest, each generator at its seed's first state.

        Parameters
        ----------
        stream : int
            0: the sensors' own seeds (a run); another number draws an independent
            stream from each seed (an evaluation's record, :func:`noise_stream`).

        Returns
        -------
        ndarray, (n_state,)
        """
        cache = self._initial_states
        if stream not in cache:  # the seeds' states, drawn once per stream
            seeds = []
            for i in self.noisy:
                s = self.specs[i]
                entropy = [int(s.seed), i] + ([int(stream)] if stream else [])
                word = np.random.SeedSequence(entropy).generate_state(1, np.uint64)[0]
                seeds.append(float(1 + int(word) % (int(LCG_MODULUS) - 1)))
            cache[stream] = np.concatenate([np.zeros(self.n_filter), np.array(seeds, float)])
        return cache[stream].copy()

    def measurement_function(self, plant: Plant) -> ca.Function:
        """The measured signals as the plant's own output expressions:
        ``y = g(x, u, w, p)`` (:attr:`Plant.h <reatool.dynamics.plant.Plant.h>`), exact at
        any state and parameters — a swept stiffness, a Bouc–Wen story, a lossy screw —
        unlike the design rows :attr:`C`, :attr:`D`, :attr:`F` of the nominal linearisation
        at rest (an estimator's model).

        Parameters
        ----------
        plant : Plant
            The plant the sensors are on (its symbols ``x, u, w, p``).

        Returns
        -------
        casadi.Function
            ``measure(x, u, w, p) -> y`` (``n_sensors`` rows, SI; ``u`` the held input).
        """
        cache = self.__dict__.setdefault("_measure", {})
        if id(plant) in cache and cache[id(plant)][0] is plant:
            return cache[id(plant)][1]
        x, u, w, p = plant.x, plant.u, plant.w, plant.p
        h = plant.h(x, u, w, p)
        names = list(plant.output_names)
        dist = list(plant.disturbance_names)
        motor = {}
        for d in plant.model.dampers:
            if d.actuator is not None:
                motor[f"{d.name}.angle"] = (f"{d.name}.stroke", d.name)
                motor[f"{d.name}.speed"] = (f"{d.name}.stroke_velocity", d.name)
        rows = []
        for spec in self.specs:
            if spec.measures in motor:
                base, damper = motor[spec.measures]
                rows.append(plant.screw_ratio(damper, p) * h[names.index(base)])
            elif spec.measures in names:
                rows.append(h[names.index(spec.measures)])
            else:  # a disturbance entry (the ground acceleration)
                rows.append(w[dist.index(spec.measures)])
        y = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        f = ca.Function("measure", [x, u, w, p], [y], ["x", "u", "w", "p"], ["y"])
        cache[id(plant)] = (plant, f)
        return f

    def read(self, x, u_prev, w, s, y=None, *, noise=None, bias=None, gain_error=None,
             filters=None):
        r"""The readings of one sample and the sensors' next state.

        Works on numpy values and on CasADi symbols (the same operations).  ``noise``,
        ``bias``, ``gain_error`` and ``filters`` replace the specs' numbers (a
        differentiated run's parameters); a sensor without noise in its spec stays
        without.

        Parameters
        ----------
        x : array-like or casadi.SX, (n_m,)
            The mechanical state (SI).
        u_prev : array-like or casadi.SX, (n_u,)
            The input held at the sample (the previous command).
        w : array-like or casadi.SX, (n_w,)
            The disturbance at the sample.
        s : array-like or casadi.SX, (n_state,)
            The sensors' state.
        y : array-like or casadi.SX, (n_sensors,), optional
            The true measured signals (:meth:`measurement_function` at the plant's state,
            ``u_prev``, ``w`` and parameters: what a run passes); default the design rows
            :math:`C x + D u_\mathrm{prev} + F w` of the nominal linearisation.
        noise : sequence, optional
            The noise RMS of each noisy sensor (in the order of :attr:`noisy`).
        bias, gain_error : sequence, optional
            Each sensor's (``n_sensors`` entries).
        filters : tuple, optional
            ``(Af, Bf, Cf, Df)`` in place of :attr:`Af` … (the same shapes).

        Returns
        -------
        r : (n_sensors,)
            The readings (SI).
        s_next : (n_state,)
        """
        sym = _is_symbolic(x, u_prev, w, s, y)
        ns, nf = self.n_sensors, self.n_filter
        if sym:
            def mv(M, v):
                if not M.shape[0] * M.shape[1]:
                    return ca.DM.zeros(M.shape[0], 1)
                return ca.mtimes(M if isinstance(M, ca.SX | ca.MX) else ca.DM(M), v)
            vec = ca.vertcat
            fmod, log, cos, sqrt = ca.fmod, ca.log, ca.cos, ca.sqrt
            floor, fmin, fmax = ca.floor, ca.fmin, ca.fmax
            x, u_prev, w, s = (ca.vec(v) if isinstance(v, ca.SX | ca.MX) else ca.DM(v)
                               for v in (x, u_prev, w, s))
        else:
            def mv(M, v):
                return M @ np.asarray(v, float).ravel()

            def vec(*parts):
                return np.concatenate([np.ravel(p) for p in parts]) if parts else np.zeros(0)
            fmod, log, cos, sqrt = np.fmod, np.log, np.cos, np.sqrt
            floor, fmin, fmax = np.floor, np.fmin, np.fmax
            s = np.asarray(s, float).ravel()
        if y is None:
            y = mv(self.C, x) + mv(self.D, u_prev) + mv(self.F, w)
        elif sym:
            y = ca.vec(y) if isinstance(y, ca.SX | ca.MX) else ca.DM(y)
        else:
            y = np.asarray(y, float).ravel()
        Af, Bf, Cf, Df = (self.Af, self.Bf, self.Cf, self.Df) if filters is None else filters
        xi = s[:nf]
        phi = (mv(Cf, xi) + mv(Df, y)) if nf else mv(Df, y)
        xi_next = mv(Af, xi) + mv(Bf, y) if nf else xi
        # every sensor at once (one operation a step: a symbolic one costs the same for a
        # column as for a number), elementwise the same operations as one at a time
        def column(values):  # numbers or symbols, a list or a column
            if isinstance(values, ca.SX | ca.MX):
                return ca.vec(values)
            return ca.vertcat(*values) if sym else np.asarray(values, float).ravel()

        ge = column([sp.gain_error for sp in self.specs] if gain_error is None else gain_error)
        bs = column([sp.bias for sp in self.specs] if bias is None else bias)
        r = (1.0 + ge) * phi + bs if ns else (ca.DM.zeros(0, 1) if sym else np.zeros(0))
        seeds = None
        if self.noisy:
            radius, cosine, seeds = box_muller(s[nf:], fmod, log, cos, sqrt)
            rms = column([self.specs[i].noise for i in self.noisy] if noise is None else noise)
            r[self.noisy] = r[self.noisy] + rms * radius * cosine
        if any(sp.quantization is not None or sp.saturation is not None for sp in self.specs):
            rows = [r[i] for i in range(ns)]
            for i, spec in enumerate(self.specs):
                q = spec.quantization
                if q is not None:  # the nearest of 2^bits codes, -range to range - step
                    half = 2.0 ** (q.bits - 1)
                    rows[i] = q.step * fmin(fmax(floor(rows[i] / q.step + 0.5), -half),
                                            half - 1.0)
                if spec.saturation is not None:
                    rows[i] = fmin(fmax(rows[i], -spec.saturation), spec.saturation)
            r = vec(*rows)
        # no filter, no xi part (a 1-by-1 CasADi state sliced [:0] is 1-by-0, not 0-by-1)
        parts = ([xi_next] if nf else []) + ([] if seeds is None else [seeds])
        return r, (vec(*parts) if parts else s)

    def noise_model(self) -> dict:
        """What the readings' noise is, for reports.

        Returns
        -------
        dict
            ``{sensor: {"measures", "noise_rms", "variance", "seed", ...}}`` (SI).
        """
        out = {}
        for s in self.specs:
            d = {"measures": s.measures, "noise_rms": s.noise, "variance": s.noise_variance,
                 "seed": s.seed, "white": f"Gaussian, one draw per sample (T = {self.T:g} s)"}
            if s.filter is not None:
                d["filter"] = {"kind": s.filter.kind, "order": s.filter.order,
                               "cutoff_hz": s.filter.cutoff}
            if s.quantization is not None:
                d["quantization"] = {"bits": s.quantization.bits,
                                     "range": s.quantization.range}
            out[s.name] = d
        return out
