"""Stores at their limits: the drive cuts its torque so that no energy goes unpaid.

Anchors: the store energies from their closed forms written here (battery
``Q (V_e s + (V_f − V_e) s²/2)``, capacitor ``C v²/2``, source ``−V q``), the resistive
loss ``R i²`` with the current from the state's change (``i = −Q Δs/Δt``,
``−C Δv/Δt``, ``Δq/Δt``), the state range, and — in the closed loop — the work the
structure's actuator received, ``Te · n · Δstroke`` from the run's own torque and stroke
histories with ``n = 2π/pitch`` from the model file.  In every run the energy that left
the store equals that work plus the windings' and converter's losses, the magnetic
change and the store's resistive loss, step by step: the ``unmet`` energy (work no
store paid for) is round-off, whether the store empties, fills or sits at a limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reatool.electrical import (
    AveragedModel,
    BLDCMachine,
    PWMControl,
    SwitchingModel,
    TorqueDrive,
)
from reatool.electrical.motion import PrescribedMotion
from reatool.electrical.storage import Battery, Supercapacitor, VoltageSource
from reatool.simulation import simulate
from reatool.simulation.options import RunOptions
from reatool.study import load_study

MC = BLDCMachine(Rs=0.11, Ls=50e-6, Kb=0.24588, poles=2, rated_power=50e3, voltage=500.0)


def _energy_and_current(store, x: np.ndarray, dt: float):
    """Closed-form store energy at each state and the step currents from its changes."""
    if isinstance(store, Battery):
        q, ve, vf = store.capacity, store.voltage_empty, store.voltage_full
        return q * (ve * x + 0.5 * (vf - ve) * x ** 2), -q * np.diff(x) / dt
    if isinstance(store, Supercapacitor):
        return 0.5 * store.capacitance * x ** 2, -store.capacitance * np.diff(x) / dt
    return -store.voltage * x, np.diff(x) / dt


def _bounds(store) -> tuple[float, float]:
    if isinstance(store, Battery):
        return 0.0, 1.0
    if isinstance(store, Supercapacitor):
        return store.voltage_min, store.voltage_max
    return -math.inf, math.inf


def _check_store_side(store, states: np.ndarray, dc: float, dt: float) -> float:
    """store_out − store_in = dc + Σ R i² dt, to 1e-9 of the energy that went through
    the store; returns that energy."""
    E, i = _energy_and_current(store, states[:, 1], dt)
    dE = np.diff(E)
    out, back = -dE[dE < 0].sum(), dE[dE > 0].sum()
    loss = store.resistance * np.sum(i ** 2) * dt
    scale = max(out, back)
    assert out - back == pytest.approx(dc + loss, abs=1e-9 * scale)
    return scale


@pytest.fixture(scope="module")
def ex10_1():
    return load_study("studies/ex10_1_rea.toml")


def _loop_run(study, store, duration: float = 30.0):
    res = simulate(study.plant, study.controller("LQ"), study.excitations,
                   RunOptions(duration=duration, dt=0.01, sample_time=0.01),
                   electrical={"tmd": AveragedModel(TorqueDrive(MC), store)},
                   nonlinear=study.nonlinear)
    return res, res.electrical["tmd"]


OVERDRAWN = [
    Battery(capacity=0.05 * 3600, voltage_full=500.0, voltage_empty=500.0, resistance=0.05,
            initial_soc=0.5),
    Supercapacitor(capacitance=2.0, voltage_max=520.0, voltage_min=300.0, resistance=0.01,
                   initial_voltage=450.0),
]


@pytest.mark.parametrize("store", OVERDRAWN, ids=["battery 0.05 A*h", "supercapacitor 2 F"])
def test_overdrawn_stores_pay_for_every_joule_in_the_loop(ex10_1, store):
    """30 s of the Ex. 10.1 LQ run drain the store.  The previous model booked 79.7 J
    (battery, 1.6e-3 of the flow) and 33.7 J (capacitor) of work no store paid for; now
    the drive cuts its torque within the step: unmet is round-off, the store stays in
    its range and reaches its limit, and in every step the energy that left the store
    is the work the structure's actuator received (its own torque and stroke) plus the
    losses."""
    res, h = _loop_run(ex10_1, store)
    s = h.summary()
    x = h.states[:, 1]
    lo, hi = _bounds(store)
    assert np.all(x >= lo) and np.all(x <= hi)  # never beyond its limits
    assert x.min() == pytest.approx(lo, abs=1e-12)  # emptied
    flow = s["store_out"] + s["store_in"]
    assert abs(s["unmet"]) < 1e-12 * flow
    assert abs(np.diff(h.states[:, 8])).max() < 1e-12 * flow  # no step books any
    assert s["curtailed_steps"] > 1000  # the store at its limit most of the run
    # the balance, independently from the run's time histories (steps 0 … N-2, whose
    # end strokes are in the run's outputs)
    act = ex10_1.model.dampers[0].actuator
    n = 2.0 * math.pi / act.screw_pitch
    assert act.screw_efficiency == 1.0
    stroke = res.output("tmd.stroke")
    m = len(stroke) - 1
    work = h.torque_applied[:m] * n * np.diff(stroke)  # what the structure received
    E, i = _energy_and_current(store, x[:m + 1], res.dt)
    drawn = -np.diff(E) - store.resistance * i ** 2 * res.dt  # left the store, less R i²
    kt = MC.torque_constant
    st = h.states[:m + 1]
    losses = (np.diff(st[:, 4]) + np.diff(st[:, 5])
              + MC.Ls * np.diff(st[:, 0] ** 2) / kt ** 2)
    step_flow = np.abs(np.diff(E)).max()
    assert np.abs(drawn - work - losses).max() < 1e-9 * step_flow
    total = np.abs(np.diff(E)).sum()
    assert abs(np.sum(drawn - work - losses)) < 1e-12 * total
    # and the plant's own integral of its actuator power (RK-free: Simpson on the exact
    # step) agrees with the kinematic work
    assert res.work[m, 2] == pytest.approx(work.sum(), rel=1e-6)
    # the structure saw the force it did not get: at an empty store the applied torque
    # does no net motoring work in any step
    empty = (x[:m] == lo) & (x[1:m + 1] == lo)
    assert empty.sum() > 1000
    assert np.all(work[empty] + losses[empty] <= 1e-9 * step_flow)


# the previous model (without the cut) on a 5 A·h battery that never reaches its limits
UNCHANGED = {"mechanical": 28428.03325922543, "copper": 694783.0209796521,
             "dc": 723211.0908886812, "store_loss": 43796.50735489878,
             "store_out": 1184426.2066384424, "soc_min": 0.4085165208128206}


def test_store_never_at_its_limits_gives_the_numbers_of_before(ex10_1):
    """A store that never reaches its limits is never cut: the run is the previous
    model's to 1e-9 (its numbers written here), and its balance closes."""
    store = Battery(capacity=5 * 3600, voltage_full=520.0, voltage_empty=480.0,
                    resistance=0.05, initial_soc=0.5)
    res, h = _loop_run(ex10_1, store)
    s = h.summary()
    for k, v in UNCHANGED.items():
        assert s[k] == pytest.approx(v, rel=1e-9), k
    assert float(np.abs(res.output("floor1.disp")).max()) == pytest.approx(
        0.023773177424884998, rel=1e-9)
    assert float(np.abs(res.output("tmd.stroke")).max()) == pytest.approx(
        0.5441450160801107, rel=1e-9)
    assert h.states[-1, 1] == pytest.approx(0.4144844169305822, rel=1e-9)
    assert abs(s["unmet"]) < 1e-12 * s["store_out"]


def test_uncut_step_is_the_closed_form():
    """Standalone, far from the limits: a flat 500 V battery behind 0.05 Ω, the torque
    at once (infinite bandwidth, no ripple loss), constant speed: every step after the
    first draws P = Te ω + 2 Rs (Te/Kt)², served by the current
    i = (V − √(V² − 4 R P))/(2R); the state of charge falls by i dt/Q."""
    Q, V, R = 2000.0, 500.0, 0.05
    te, w, dt, n = 60.0, 150.0, 1e-3, 500
    store = Battery(capacity=Q, voltage_full=V, voltage_empty=V, resistance=R)
    model = AveragedModel(TorqueDrive(MC), store, bandwidth=math.inf, ripple_loss=False)
    r = model.simulate(n * dt, te, PrescribedMotion.constant_speed(w), dt=dt)
    kt = MC.torque_constant
    p = te * w + 2 * MC.Rs * (te / kt) ** 2
    p0 = p + MC.Ls * (te / kt) ** 2 / dt  # the first step also builds the current
    i_of = lambda p: (V - math.sqrt(V * V - 4 * R * p)) / (2 * R)  # noqa: E731
    soc = 0.5 - (i_of(p0) + (n - 1) * i_of(p)) * dt / Q
    assert r.states[-1, 1] == pytest.approx(soc, rel=1e-12)
    assert np.all(r.outputs["curtailment"] == 1.0)
    assert r.energy.mechanical == pytest.approx(te * w * n * dt, rel=1e-12)


def _standalone(store, torque: float, speed: float, duration: float = 4.0, dt: float = 1e-3):
    model = AveragedModel(TorqueDrive(MC), store)
    return model.simulate(duration, torque, PrescribedMotion.constant_speed(speed), dt=dt)


CASES = {
    # motoring from a nearly empty battery: it empties
    "empty": (Battery(capacity=20.0, voltage_full=520.0, voltage_empty=480.0,
                      resistance=0.05, initial_soc=0.02), 60.0, 150.0),
    # generating into a nearly full battery: it fills
    "full": (Battery(capacity=20.0, voltage_full=520.0, voltage_empty=480.0,
                     resistance=0.05, initial_soc=0.98), -60.0, 150.0),
    # generating into a capacitor just below its window's top
    "capacitor full": (Supercapacitor(capacitance=0.05, voltage_max=520.0, voltage_min=300.0,
                                      resistance=0.01, initial_voltage=518.0), -60.0, 150.0),
    # a terminal-voltage window tighter than the open-circuit voltage's travel
    "voltage limits": (Battery(capacity=200.0, voltage_full=520.0, voltage_empty=480.0,
                               resistance=0.5, initial_soc=0.5, voltage_min=497.0,
                               voltage_max=503.0), 60.0, 150.0),
    # a weak source: the demand exceeds its maximum power transfer V²/(4R)
    "source at its power limit": (VoltageSource(500.0, resistance=10.0), 60.0, 150.0),
}


@pytest.mark.parametrize("dt", [1e-3, 0.05], ids=["dt 1 ms", "dt 50 ms"])
@pytest.mark.parametrize("case", list(CASES))
def test_store_balances_close_at_empty_full_and_voltage_limits(case, dt):
    """At 1 ms the drive's protection curtails the torque as the store nears a limit;
    at 50 ms a step would overrun it (the previous model booked 434 J unmet emptying
    the battery, −79 J filling it, −130 J filling the capacitor): the step's cut takes
    the store exactly to its limit and no further, and nothing is unmet."""
    store, torque, speed = CASES[case]
    r = _standalone(store, torque, speed, dt=dt)
    e = r.energy
    x = r.states[:, 1]
    lo, hi = _bounds(store)
    assert np.all(x >= lo) and np.all(x <= hi)
    scale = _check_store_side(store, r.states, e.dc, r.dt)
    assert e.store_residual() == pytest.approx(0.0, abs=1e-9 * max(scale, abs(e.dc)))
    # link side: served = mechanical + losses + magnetic change, nothing unmet
    assert e.residual() == pytest.approx(0.0, abs=1e-9 * max(scale, abs(e.mechanical)))
    assert abs(e.unmet) < 1e-12 * max(scale, abs(e.dc))
    assert r.outputs["curtailment"].min() < 0.9  # the protection acted
    if case == "empty":
        assert x.min() == 0.0 and x[-1] == pytest.approx(0.0, abs=1e-12)
    elif case in ("full", "capacitor full") and dt > 0.01:
        assert x.max() == hi


@pytest.mark.parametrize("case", ["empty", "full"])
def test_switching_model_store_pays_for_every_joule_at_empty_and_full(case):
    """The PWM-resolved model too: a battery of 0.2 A·s emptied by motoring (or filled
    by generating) within 6 ms, faster than the drive's protection can curtail.  The
    inverter shortens its legs' on-times within the sub-step (the zero vector for the
    rest) so that the store is never asked for more than it holds (or can take): its
    state stays in [0, 1] and reaches the limit, the store side closes to 1e-9
    (store_out − store_in = served + R·i², with the battery's energy in closed form),
    unmet is round-off (the previous model: 0.20 J and −0.23 J), and the link side
    closes."""
    soc, torque = (0.05, 40.0) if case == "empty" else (0.95, -40.0)
    Q = 0.2
    store = Battery(capacity=Q, voltage_full=520.0, voltage_empty=480.0, resistance=0.05,
                    initial_soc=soc)
    sm = SwitchingModel(TorqueDrive(MC, PWMControl(25e3)), store)
    r = sm.simulate(0.006, torque, PrescribedMotion.constant_speed(300.0, 0.0))
    e = r.energy
    x = np.concatenate([[soc], r.store_state])
    assert x.min() >= 0.0 and x.max() <= 1.0
    E = Q * (480.0 * x + 0.5 * 40.0 * x ** 2)  # the battery's energy, closed form
    dE = np.diff(E)
    out, back = -dE[dE < 0].sum(), dE[dE > 0].sum()
    scale = max(out, back, abs(e.mechanical))
    # store side: what left the store = what the link was served + the resistive loss
    assert out - back == pytest.approx(e.dc + e.store_loss, abs=1e-9 * scale)
    assert e.store_residual() == pytest.approx(0.0, abs=1e-9 * scale)
    assert abs(e.unmet) < 1e-12 * scale
    if case == "empty":
        assert x.min() == pytest.approx(0.0, abs=1e-12)
    else:
        assert x.max() == pytest.approx(1.0, abs=1e-12)
    assert e.residual() == pytest.approx(0.0, abs=1e-9 * scale)
