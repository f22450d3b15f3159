"""From an actuator's tables to an electrical model of the chosen fidelity.

The model file's ``[damper.actuator]`` may carry three electrical tables:
``[damper.actuator.machine]`` (`BLDCMachine.from_table`), ``[damper.actuator.drive]``
(`TorqueDrive.from_table`, optional: 25 kHz PWM) and ``[damper.actuator.storage]``
(`store_from_table`, optional: a stiff source at the machine's rated voltage).  A study
chooses the fidelity: ``"averaged"`` for whole runs, ``"switching"`` for short windows.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from reatool.electrical.averaged import AveragedModel
from reatool.electrical.drive import TorqueDrive
from reatool.electrical.machine import BLDCMachine
from reatool.electrical.storage import Store, VoltageSource, store_from_table
from reatool.electrical.switching import SwitchingModel
from reatool.errors import InputError
from reatool.units import UnitSystem

__all__ = ["actuator_electrical", "electrical_model", "FIDELITIES"]

FIDELITIES = ("averaged", "switching")


def actuator_electrical(machine: Mapping[str, Any], drive: Mapping[str, Any] | None = None,
                        storage: Mapping[str, Any] | None = None, *,
                        units: UnitSystem | None = None, file: str | Path | None = None,
                        key: str = "damper.actuator") -> tuple[TorqueDrive, Store]:
    """Read the machine, drive and storage tables of one actuator.

    Parameters
    ----------
    machine, drive, storage : mapping
        The parsed tables (``drive`` and ``storage`` optional).
    units : UnitSystem, optional
        The model file's units (for bare numbers of mechanical kinds).
    file : str or Path, optional
        The model file, for messages.
    key : str
        The actuator's key path (``damper[1].actuator``).

    Returns
    -------
    drive : TorqueDrive
        The machine with its drive.
    store : Store
        The table's store, or a stiff source at the machine's rated voltage.

    Raises
    ------
    InputError
        A bad key or value in any of the tables.
    """
    u = units or UnitSystem()
    mc = BLDCMachine.from_table(machine, u, file, f"{key}.machine")
    dr = TorqueDrive.from_table(drive or {}, mc, u, file, f"{key}.drive")
    if storage is None:
        store: Store = VoltageSource(mc.voltage)
    else:
        store = store_from_table(storage, u, file, f"{key}.storage")
    return dr, store


def electrical_model(drive: TorqueDrive, store: Store, fidelity: str = "averaged",
                     **options: Any) -> AveragedModel | SwitchingModel:
    """An `AveragedModel` or a `SwitchingModel` (``options`` go to its constructor).

    Parameters
    ----------
    drive : TorqueDrive
        The machine with its drive.
    store : Store
        The DC-link store.
    fidelity : {"averaged", "switching"}
        Which model.
    **options
        Keywords of that model's constructor.

    Returns
    -------
    AveragedModel or SwitchingModel

    Raises
    ------
    InputError
        An unknown fidelity.
    """
    if fidelity == "averaged":
        return AveragedModel(drive, store, **options)
    if fidelity == "switching":
        return SwitchingModel(drive, store, **options)
    raise InputError(f"fidelity must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
