"""Display units of power and energy: read from a study's ``display_units``, used in the
printed table and the figures, refused with one line when of the wrong dimension; the
histories file's time unit; ``check``'s derived quantities with their units."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from reatool.cli import main
from reatool.report.plots import plot_actuator
from reatool.study import load_study, run_study

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "sdof_tmd_rea.toml"  # in, kip, s; J = 0.1 kg m², 3.3 mm lead

STUDY = """\
name = "display units"
model = "{model}"
hysteresis = false
nonlinear = false
duration = 5.0
dt = 0.01
{display}

[[excitation]]
kind = "wind"
amplitude = 9.75
frequency = "1 rad/s"

[[controller]]
name = "P"
kind = "proportional"
output = "floor1.disp"
gain = 15
"""


def _study(tmp_path: Path, display: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(STUDY.format(model=MODEL.as_posix(), display=display))
    return p


def _table(out: str) -> dict[str, tuple[str, float]]:
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[0] == "P":
            try:
                rows[parts[1]] = (parts[2], float(parts[3]))
            except ValueError:
                pass
    return rows


def test_run_prints_power_in_kw_and_energy_in_kj(tmp_path, capsys):
    study = _study(tmp_path, 'display_units = { power = "kW", energy = "kJ" }')
    assert main(["run", str(study), "--out", str(tmp_path / "j"), "--json"]) == 0
    si = json.loads(capsys.readouterr().out)["runs"][0]
    assert main(["run", str(study), "--out", str(tmp_path / "t")]) == 0
    rows = _table(capsys.readouterr().out)
    unit, value = rows["tmd.power.peak"]
    assert unit == "kW"
    assert value == pytest.approx(si["metrics"]["tmd.power"]["peak"] / 1e3, rel=1e-4)
    unit, value = rows["energy.recovered"]
    assert unit == "kJ"
    assert value == pytest.approx(si["energy"]["recovered"] / 1e3, rel=1e-4)
    assert rows["tmd.force.peak"][0] == "kip"  # the model's force unit is kept

    # the histories file: time in seconds, its numbers SI
    with np.load(tmp_path / "t" / "P.npz") as npz:
        assert str(npz["t_unit"]) == "s"


def test_default_power_and_energy_units_follow_the_force_unit(tmp_path):
    kip = load_study(_study(tmp_path, "")).display_units
    assert (kip.label("power"), kip.label("energy")) == ("kW", "kJ")
    assert kip.scale("power") == pytest.approx(1e3) and kip.scale("energy") == pytest.approx(1e3)
    si = load_study(_study(tmp_path, 'display_units = { force = "N", length = "m" }')
                    ).display_units
    assert (si.label("power"), si.label("energy")) == ("W", "J")
    kwh = load_study(_study(tmp_path, 'display_units = { energy = "kWh" }')).display_units
    assert kwh.scale("energy") == pytest.approx(3.6e6)
    assert kwh.label("torque") == "kip*in"  # a torque is no energy


def test_plot_axes_carry_quantity_and_display_unit(tmp_path):
    import matplotlib.pyplot as plt

    study = load_study(_study(tmp_path, 'display_units = { power = "MW", energy = "MJ" }'))
    run = run_study(study)[0]
    fig = plot_actuator(run, study.plant, study.display_units)
    labels = [ax.get_ylabel() for ax in fig.axes]
    plt.close(fig)
    assert "power [MW]" in labels and "energy [MJ]" in labels
    fig = run.result.plot("floor1.disp", "tmd.stroke")  # SI histories: their SI unit
    assert fig.axes[0].get_ylabel() == "length [m]"
    plt.close(fig)
    fig = run.result.plot("tmd.power", scale=1e3, unit="kW")
    assert fig.axes[0].get_ylabel() == "power [kW]"
    plt.close(fig)


@pytest.mark.parametrize("key, unit", [("power", "kg"), ("energy", "kW"), ("power", "2 kW")])
def test_a_unit_of_the_wrong_dimension_is_one_line_exit_2(tmp_path, capsys, key, unit):
    study = _study(tmp_path, f'display_units = {{ {key} = "{unit}" }}')
    assert main(["run", str(study), "--out", str(tmp_path / "o")]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "display_units" in lines[0] and key in lines[0] and f"not a unit of {key}" in lines[0]


def test_check_prints_the_reflected_inertia_with_its_unit(capsys):
    assert main(["check", str(MODEL)]) == 0
    out = capsys.readouterr().out
    m = re.search(r"J·n² = ([0-9.eE+-]+) (\S+),", out)
    assert m is not None and m.group(2) == "kip*s^2/in"
    n = 2 * math.pi / 0.0033  # rad/m of a 3.3 mm lead
    kip_s2_per_in = 4448.2216152605 / 0.0254  # kg
    assert float(m.group(1)) == pytest.approx(0.1 * n ** 2 / kip_s2_per_in, rel=1e-3)
    assert re.search(r"B·n² = [0-9.eE+-]+ kip\*s/in", out)
