"""Store energy that closes at the store's limits.

Anchors: the store energies from their closed forms written here (battery
``Q (V_e s + (V_f − V_e) s²/2)``, capacitor ``C v²/2``, source ``−V q``), the resistive
loss ``R i²`` with the current from the state's change (``i = −Q Δs/Δt``,
``−C Δv/Δt``, ``Δq/Δt``), the state range.  In every run the energy that left the store
(``store_out − store_in``) equals the energy served to the link plus the resistive loss,
to 1e-6 of the energy drawn, whether the store empties, fills or sits at a voltage
limit; the link's demand beyond what the store served is ``unmet``.
"""

from __future__ import annotations

import numpy as np
import pytest

from reatool.electrical import AveragedModel, BLDCMachine, TorqueDrive
from reatool.electrical.motion import PrescribedMotion
from reatool.electrical.storage import Battery, Supercapacitor, VoltageSource
from reatool.simulate import simulate
from reatool.simulate.options import RunOptions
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


def _check_store_side(store, states: np.ndarray, dc: float, dt: float) -> float:
    """store_out − store_in = dc + Σ R i² dt, to 1e-6 of the energy that went through
    the store; returns that energy."""
    E, i = _energy_and_current(store, states[:, 1], dt)
    dE = np.diff(E)
    out, back = -dE[dE < 0].sum(), dE[dE > 0].sum()
    loss = store.resistance * np.sum(i ** 2) * dt
    scale = max(out, back)
    assert out - back == pytest.approx(dc + loss, abs=1e-6 * scale)
    return scale


@pytest.fixture(scope="module")
def ex10_1():
    return load_study("studies/ex10_1_rea.toml")


@pytest.mark.parametrize("store", [
    Battery(capacity=0.05 * 3600, voltage_full=500.0, voltage_empty=500.0, resistance=0.05,
            initial_soc=0.5),
    Supercapacitor(capacitance=2.0, voltage_max=520.0, voltage_min=300.0, resistance=0.01,
                   initial_voltage=450.0),
], ids=["battery 0.05 A*h", "supercapacitor 2 F"])
def test_overdrawn_stores_close_in_the_loop(ex10_1, store):
    """30 s of the Ex. 10.1 LQ run drain the store (the issue's case)."""
    res = simulate(ex10_1.plant, ex10_1.controller("LQ"), ex10_1.excitations,
                   RunOptions(duration=30.0, dt=0.01, sample_time=0.01),
                   electrical={"tmd": AveragedModel(TorqueDrive(MC), store)},
                   nonlinear=ex10_1.nonlinear)
    h = res.electrical["tmd"]
    s = h.summary()
    assert s["soc_min"] == pytest.approx(0.0, abs=1e-12)  # emptied
    out = _check_store_side(store, h.states, s["dc"], res.dt)
    assert s["store_out"] - s["store_in"] == pytest.approx(s["dc"] + s["store_loss"],
                                                           abs=1e-6 * out)
    # the link's demand beyond what the empty store served is accounted for
    assert s["unmet"] > 0
    assert abs(s["balance_residual"]) < 1e-9 * out
    assert h.energy.residual() == pytest.approx(0.0, abs=1e-9 * out)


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
    at 50 ms a step overruns it, and the rest of the link's demand is unmet."""
    store, torque, speed = CASES[case]
    r = _standalone(store, torque, speed, dt=dt)
    e = r.energy
    x = r.states[:, 1]
    lo, hi = {Battery: (0.0, 1.0), Supercapacitor: (300.0, 520.0)}.get(type(store),
                                                                     (-np.inf, np.inf))
    assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
    scale = _check_store_side(store, r.states, e.dc, r.dt)
    assert e.store_residual() == pytest.approx(0.0, abs=1e-9 * max(scale, abs(e.dc)))
    # link side: served + unmet = mechanical + losses + magnetic change
    assert e.residual() == pytest.approx(0.0, abs=1e-9 * max(scale, abs(e.mechanical)))
    assert r.outputs["curtailment"].min() < 0.9  # the protection acted
    if case == "empty":
        assert x[-1] == pytest.approx(0.0, abs=1e-12) and e.unmet > 0
    elif case in ("full", "capacitor full") and dt > 0.01:
        assert x[-1] == pytest.approx(hi, abs=1e-9) and e.unmet < 0
    elif case == "source at its power limit":  # the drive curtails to what it can serve
        assert abs(e.unmet) < 1e-9 * e.dc


@pytest.mark.parametrize("case", ["empty", "full"])
def test_switching_model_store_closes_at_empty_and_full(case):
    """The PWM-resolved model too: a battery of 0.2 A·s emptied by motoring (or filled
    by generating) within 6 ms, faster than the drive's protection can curtail; its state
    stays in [0, 1], the store side closes to 1e-9 (store_out − store_in = served +
    R·i², with the battery's energy in closed form), the link's demand beyond what the
    store served (or took back) is ``unmet``, and the link side still closes."""
    from reatool.electrical import PWMControl, SwitchingModel

    soc, torque = (0.05, 40.0) if case == "empty" else (0.95, -40.0)
    Q = 0.2
    store = Battery(capacity=Q, voltage_full=520.0, voltage_empty=480.0, resistance=0.05,
                    initial_soc=soc)
    sm = SwitchingModel(TorqueDrive(MC, PWMControl(25e3)), store)
    r = sm.simulate(0.006, torque, PrescribedMotion.constant_speed(300.0, 0.0))
    e = r.energy
    x = np.concatenate([[soc], r.store_state])
    assert x.min() >= -1e-12 and x.max() <= 1 + 1e-12
    E = Q * (480.0 * x + 0.5 * 40.0 * x ** 2)  # the battery's energy, closed form
    dE = np.diff(E)
    out, back = -dE[dE < 0].sum(), dE[dE > 0].sum()
    scale = max(out, back, abs(e.mechanical))
    # store side: what left the store = what the link was served + the resistive loss
    assert out - back == pytest.approx(e.dc + e.store_loss, abs=1e-9 * scale)
    assert e.store_residual() == pytest.approx(0.0, abs=1e-9 * scale)
    if case == "empty":
        assert x[-1] == pytest.approx(0.0, abs=1e-12) and e.unmet > 0.01 * scale
    else:
        assert x.max() > 0.9999 and e.unmet < -0.01 * scale
    assert e.residual() == pytest.approx(0.0, abs=1e-9 * scale)
