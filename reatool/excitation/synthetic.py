"""Synthetic ground motion: the stationary Kanai–Tajimi process.

The ground acceleration is white noise ``w`` passed through the Kanai–Tajimi soil filter

    x'' + 2 ζ_g ω_g x' + ω_g² x = −w,      a_g = −(2 ζ_g ω_g x' + ω_g² x),

whose two-sided power spectral density (per rad/s) is

    S(ω) = S0 (ω_g⁴ + 4 ζ_g² ω_g² ω²) / ((ω_g² − ω²)² + 4 ζ_g² ω_g² ω²),

``S0`` being the two-sided PSD of ``w`` per rad/s (autocorrelation ``2π S0 δ(τ)``); the
variance is ``π S0 ω_g (1 + 4 ζ_g²) / (2 ζ_g)``.

Discretisation: ``w`` is held constant over each step ``dt``, with independent
``N(0, 2π S0 / dt)`` values (this has the right spectral level ``S0`` at frequencies well
below ``π/dt``: the hold multiplies it by ``sinc²(ω dt / 2)``); the filter is discretised
exactly for that piecewise-constant input (zero-order hold) and ``a_g`` is sampled at the
step times.  The filter starts at rest ``10 / (ζ_g ω_g)`` seconds before ``t = 0`` (this
burn-in is discarded), so the record is stationary from its first sample.  The same seed
gives the same record.

Study tables: ``[[excitation]]`` with ``kind = "synthetic"`` (see
:func:`kanai_tajimi_from_table`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from reatool.errors import InputError
from reatool.excitation.records import GroundRecord
from reatool.excitation.tables import angular_frequency, check_keys, is_number, subkey
from reatool.units import UnitSystem, finite_number, quantity_to, to_si

__all__ = ["kanai_tajimi", "kanai_tajimi_psd", "kanai_tajimi_variance", "Envelope",
           "kanai_tajimi_from_table", "MAX_SAMPLES"]

_SYNTHETIC_KEYS = ("kind", "model", "ground_frequency", "ground_damping", "intensity", "peak",
                   "duration", "record_dt", "seed", "envelope", "start")
_ENVELOPE_KEYS = ("rise", "hold", "decay")
MAX_SAMPLES = 10**8
"""Most samples (record plus burn-in) of a synthetic record: 0.8 GB of noise."""
DEFAULT_RECORD_DT = 0.01
"""Sample step [s] of synthetic records when a study table gives no ``record_dt``."""


def kanai_tajimi_psd(omega: np.ndarray | float, intensity: float, ground_frequency: float,
                     ground_damping: float) -> np.ndarray:
    """Two-sided Kanai–Tajimi PSD per rad/s at angular frequencies ``omega`` [rad/s].

    Parameters
    ----------
    omega : float or numpy.ndarray
        Angular frequencies [rad/s].
    intensity : float
        ``S0``, the two-sided white-noise intensity per rad/s [m²/s³].
    ground_frequency : float
        The soil filter's frequency ``ω_g`` [rad/s].
    ground_damping : float
        Its damping ratio ``ζ_g`` (> 0).

    Returns
    -------
    numpy.ndarray
        The PSD [m²/s³] (acceleration² per rad/s), of the shape of ``omega``.
    """
    w = np.asarray(omega, dtype=float)
    wg2 = ground_frequency**2
    c = 4.0 * ground_damping**2 * wg2 * w**2
    return intensity * (wg2**2 + c) / ((wg2 - w**2) ** 2 + c)


def kanai_tajimi_variance(intensity: float, ground_frequency: float,
                          ground_damping: float) -> float:
    """Variance of the Kanai–Tajimi acceleration, ``π S0 ω_g (1 + 4ζ_g²) / (2ζ_g)``.

    Parameters
    ----------
    intensity : float
        ``S0``, the two-sided white-noise intensity per rad/s [m²/s³].
    ground_frequency : float
        The soil filter's frequency ``ω_g`` [rad/s].
    ground_damping : float
        Its damping ratio ``ζ_g`` (> 0).

    Returns
    -------
    float
        [m²/s⁴].
    """
    return math.pi * intensity * ground_frequency * (1.0 + 4.0 * ground_damping**2) / (
        2.0 * ground_damping)


@dataclass(frozen=True)
class Envelope:
    """Piecewise envelope (Jennings, Housner & Tsai, 1968) for a nonstationary record.

    ``e(t) = (t/rise)²`` for ``t < rise``, 1 for ``rise <= t < rise + hold``, then
    ``exp(−decay (t − rise − hold))``; ``t`` measured from the record's first sample.

    Parameters
    ----------
    rise, hold : float
        Durations [s], >= 0.
    decay : float
        Decay rate [1/s], >= 0.
    """

    rise: float
    hold: float
    decay: float

    def __post_init__(self) -> None:
        for name in ("rise", "hold", "decay"):
            value = getattr(self, name)
            if not is_number(value) or not math.isfinite(value) or value < 0:
                raise InputError(f"must be a non-negative number, got {value!r}", None,
                                 f"envelope.{name}")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        t1, t2 = self.rise, self.rise + self.hold
        rising = (t / t1) ** 2 if t1 > 0 else np.ones_like(t)
        decaying = np.exp(-self.decay * np.maximum(t - t2, 0.0))  # no overflow before t2
        return np.where(t < t1, rising, np.where(t < t2, 1.0, decaying))


def kanai_tajimi(duration: float, dt: float = DEFAULT_RECORD_DT, *, ground_frequency: float,
                 ground_damping: float, intensity: float | None = None,
                 peak: float | None = None, seed: int | np.random.Generator = 0,
                 envelope: Callable[[np.ndarray], np.ndarray] | None = None,
                 start: float = 0.0, name: str = "kanai-tajimi") -> GroundRecord:
    """A realisation of the (stationary) Kanai–Tajimi ground acceleration.

    Parameters
    ----------
    duration : float
        Record length [s]; samples at ``0, dt, …`` up to ``duration``.
    dt : float
        Sample step [s].
    ground_frequency : float
        ``ω_g`` [rad/s] (Kanai's firm soil: about 15.6 rad/s).
    ground_damping : float
        ``ζ_g`` (> 0; firm soil about 0.6).
    intensity : float, optional
        ``S0``, two-sided white-noise PSD per rad/s [m²/s³].  Give this or ``peak``.
    peak : float, optional
        Instead of ``S0``: scale the realisation to this peak absolute value [m/s²].
    seed : int or numpy.random.Generator
        Random seed (the same seed gives the same record) or a generator to draw from.
    envelope : callable, optional
        ``e(t)`` multiplying the stationary record (e.g. :class:`Envelope`); none by default.
    start : float
        Time of the first sample [s].
    name : str
        The record's name.

    Returns
    -------
    GroundRecord

    Examples
    --------
    >>> import reatool as rt
    >>> rec = rt.kanai_tajimi(10.0, ground_frequency=15.6, ground_damping=0.6, peak=3.0)
    >>> rec.n, rec.dt
    (1001, 0.01)
    """
    for label, value in (("duration", duration), ("dt", dt),
                         ("ground_frequency", ground_frequency),
                         ("ground_damping", ground_damping)):
        if not is_number(value) or not math.isfinite(value) or value <= 0:
            raise InputError(f"must be a positive number, got {value!r}", None, label)
    if (intensity is None) == (peak is None):
        raise InputError("give exactly one of intensity (S0) and peak", None, "intensity")
    level = 1.0 if intensity is None else float(intensity)
    if not math.isfinite(level) or level <= 0:
        raise InputError(f"must be positive, got {intensity!r}", None, "intensity")
    if peak is not None and (not math.isfinite(float(peak)) or float(peak) <= 0):
        raise InputError(f"must be positive, got {peak!r}", None, "peak")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    from scipy import signal  # imported here: scipy.signal takes ~0.5 s to import

    wg, zg = float(ground_frequency), float(ground_damping)
    a = np.array([[0.0, 1.0], [-wg * wg, -2.0 * zg * wg]])
    b = np.array([[0.0], [-1.0]])
    c = np.array([[-wg * wg, -2.0 * zg * wg]])
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, np.zeros((1, 1))), dt, method="zoh")
    num, den = signal.ss2tf(ad, bd, cd, dd)

    n_float = math.floor(duration / dt + 1e-9) + 1.0
    burn_float = math.ceil(10.0 / (zg * wg * dt))
    if not n_float + burn_float <= MAX_SAMPLES:
        raise InputError(f"the synthetic record would need {n_float + burn_float:.3g} samples "
                         f"(duration / dt, plus a burn-in of 10 / (zeta_g omega_g dt)); at most "
                         f"{MAX_SAMPLES:.0e} are generated", None, "duration")
    n, n_burn = int(n_float), int(burn_float)
    noise = rng.normal(0.0, math.sqrt(2.0 * math.pi * level / dt), size=n_burn + n)
    acc = signal.lfilter(num[0], den, noise)[n_burn:]
    if envelope is not None:
        acc = acc * np.asarray(envelope(dt * np.arange(n)), dtype=float)
    seed_text = "a generator" if isinstance(seed, np.random.Generator) else str(seed)
    source = (f"Kanai-Tajimi synthetic: omega_g = {wg:g} rad/s, zeta_g = {zg:g}, "
              f"S0 = {level:g} m^2/s^3, seed = {seed_text}")
    record = GroundRecord(dt=float(dt), acc=acc, name=name, start=float(start), source=source)
    return record if peak is None else record.scaled(float(peak))


def _spectral_intensity(value: Any, units: UnitSystem, file: Any, key: str) -> float:
    """S0 in m²/s³ (acceleration² per rad/s); bare numbers in the model's length²/time³."""
    fname = None if file is None else str(file)
    if is_number(value):
        return finite_number(value, file=fname, key=key) * units.scale("acceleration") ** 2 \
            * units.scale("time")
    if not isinstance(value, str):
        raise InputError(f"expected a number or a quantity string, got {value!r}", file, key)
    return quantity_to(value, "m**2/s**3", what="a spectral intensity (acceleration² per "
                       "rad/s, e.g. \"0.01 m^2/s^3\")", file=fname, key=key, gravity_g=True)


def kanai_tajimi_from_table(table: dict, units: UnitSystem, file: Any = None,
                            key: str | None = None, *,
                            duration: float | None = None) -> GroundRecord:
    """Read a study's ``[[excitation]]`` table with ``kind = "synthetic"``.

    Keys: ``model`` (``"kanai-tajimi"``, the default and only one), ``ground_frequency``
    (required; ``"15.6 rad/s"``, ``"2.5 Hz"`` = 2π·2.5 rad/s, or a bare number in rad per
    model time unit), ``ground_damping`` (required, > 0), ``intensity`` (S0, two-sided per
    rad/s, ``"0.01 m^2/s^3"`` or a bare number in length²/time³) **or** ``peak`` (scale
    the realisation to it, as for records), ``duration`` (time; default: the ``duration``
    argument, the study's), ``record_dt`` (sample step, default 0.01 s), ``seed``
    (integer >= 0, default 0), ``envelope`` (``{rise, hold, decay}``: times and a rate
    [1/time]; none by default), ``start`` (time shift).

    Parameters
    ----------
    table : dict
        The ``[[excitation]]`` table, as read from TOML.
    units : UnitSystem
        The model's units (bare numbers).
    file : str or Path, optional
        The study file (named in errors).
    key : str, optional
        The table's key (``excitation[1]``).
    duration : float, optional
        The study's duration [s], the record's length where the table gives none.

    Returns
    -------
    GroundRecord
        The realisation (with its burn-in dropped), in m/s².

    Raises
    ------
    InputError
        Unknown keys, missing or bad values, both or neither of ``intensity`` and
        ``peak``, no duration, too many samples.
    """
    check_keys(table, _SYNTHETIC_KEYS, file, key)
    kind = table.get("kind", "synthetic")
    if kind != "synthetic":
        raise InputError(f"expected kind = \"synthetic\", got {kind!r}", file,
                         subkey(key, "kind"))
    model = table.get("model", "kanai-tajimi")
    if not isinstance(model, str) or model.lower() not in ("kanai-tajimi", "kanai_tajimi"):
        raise InputError(f"unknown synthetic model {model!r} (known: \"kanai-tajimi\")", file,
                         subkey(key, "model"))
    for required in ("ground_frequency", "ground_damping"):
        if required not in table:
            raise InputError("missing required key", file, subkey(key, required))
    wg = angular_frequency(table["ground_frequency"], units, file,
                            subkey(key, "ground_frequency"))
    if not math.isfinite(wg) or wg <= 0:
        raise InputError("must be positive", file, subkey(key, "ground_frequency"))
    zg = finite_number(table["ground_damping"], file=None if file is None else str(file),
                       key=subkey(key, "ground_damping"))
    if zg <= 0:
        raise InputError(f"must be a positive number, got {table['ground_damping']!r}", file,
                         subkey(key, "ground_damping"))
    if ("intensity" in table) == ("peak" in table):
        raise InputError("give exactly one of intensity (S0) and peak", file,
                         subkey(key, "intensity"))
    intensity = peak = None
    if "intensity" in table:
        intensity = _spectral_intensity(table["intensity"], units, file,
                                        subkey(key, "intensity"))
        if not math.isfinite(intensity) or intensity <= 0:
            raise InputError("must be positive", file, subkey(key, "intensity"))
    else:
        peak = to_si(table["peak"], "acceleration", units, key=subkey(key, "peak"), file=file,
                     gravity_g=True)
        if not math.isfinite(peak) or peak <= 0:
            raise InputError("must be positive", file, subkey(key, "peak"))
    if "duration" in table:
        duration = to_si(table["duration"], "time", units, key=subkey(key, "duration"),
                         file=file)
    if duration is None:
        raise InputError("missing required key (no study duration to default to)", file,
                         subkey(key, "duration"))
    if not math.isfinite(duration) or duration <= 0:
        raise InputError("must be positive", file, subkey(key, "duration"))
    dt = DEFAULT_RECORD_DT
    if "record_dt" in table:
        dt = to_si(table["record_dt"], "time", units, key=subkey(key, "record_dt"), file=file)
        if not math.isfinite(dt) or dt <= 0 or dt > duration:
            raise InputError("must be positive and at most the duration", file,
                             subkey(key, "record_dt"))
    seed = table.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise InputError(f"expected an integer >= 0, got {seed!r}", file, subkey(key, "seed"))
    envelope = None
    if "envelope" in table and table["envelope"] not in ("none", None):
        env_key = subkey(key, "envelope")
        env = table["envelope"]
        check_keys(env, _ENVELOPE_KEYS, file, env_key)
        values = {}
        for name, kind_ in (("rise", "time"), ("hold", "time"), ("decay", "frequency")):
            if name not in env:
                raise InputError("missing required key", file, subkey(env_key, name))
            values[name] = to_si(env[name], kind_, units, key=subkey(env_key, name), file=file)
            if not math.isfinite(values[name]) or values[name] < 0:
                raise InputError("must be non-negative", file, subkey(env_key, name))
        envelope = Envelope(**values)
    start = 0.0
    if "start" in table:
        start = to_si(table["start"], "time", units, key=subkey(key, "start"), file=file)
    try:
        return kanai_tajimi(duration, dt, ground_frequency=wg, ground_damping=float(zg),
                            intensity=intensity, peak=peak, seed=seed, envelope=envelope,
                            start=start)
    except InputError as exc:  # located in the study table
        raise InputError(exc.reason, file, subkey(key, exc.key or "duration")) from None
