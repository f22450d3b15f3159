"""Damping by modal ratios or Rayleigh coefficients, undamped frequencies in ``check``,
TMD tuning rules and the detuning warning.

Anchors: the hand-assembled shear building (scipy's eigenvalues), Rayleigh's
``ζ(ω) = α/(2ω) + βω/2``, Den Hartog's fixed points (the two frequencies where the
primary's response does not depend on the absorber's damping have equal heights at the
optimum frequency ratio) and the closed forms of the rules.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from reatool.cli import main
from reatool.control.tmd import optimal_tuning, tune_tmd
from reatool.dynamics import build_plant, linearize, modal_analysis
from reatool.errors import InputError
from reatool.model import load_model

ROOT = Path(__file__).resolve().parents[1]
KIP, INCH = 4448.2216152605, 0.0254

THREE = """
name = "three stories"
units = {{ length = "m", force = "kN", time = "s" }}
{damping}
[[story]]
mass = 300.0
stiffness = 4.0e5
[[story]]
mass = 250.0
stiffness = 3.0e5
[[story]]
mass = 200.0
stiffness = 2.0e5
"""
M3 = np.diag([300.0, 250.0, 200.0]) * 1e3
K3 = np.array([[7.0, -3.0, 0.0], [-3.0, 5.0, -2.0], [0.0, -2.0, 2.0]]) * 1e8


def _w3() -> np.ndarray:
    return np.sqrt(np.sort(sla.eigvalsh(K3, M3)))


def _check_json(tmp_path, text: str, capsys) -> dict:
    p = tmp_path / "m.toml"
    p.write_text(text)
    assert main(["check", str(p), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_modal_ratios_at_the_asked_modes(tmp_path, capsys):
    data = _check_json(tmp_path, THREE.format(damping="damping = { ratio = 0.02, modes = "
                                              "[1, 3] }"), capsys)
    w = _w3()
    # Rayleigh through modes 1 and 3, written here
    A = np.array([[1 / (2 * w[0]), w[0] / 2], [1 / (2 * w[2]), w[2] / 2]])
    alpha, beta = np.linalg.solve(A, [0.02, 0.02])
    zeta = alpha / (2 * w) + beta * w / 2
    np.testing.assert_allclose(data["damping_ratios"], zeta, rtol=1e-9)
    assert data["damping_ratios"][0] == pytest.approx(0.02, rel=1e-9)
    assert data["damping_ratios"][2] == pytest.approx(0.02, rel=1e-9)
    assert data["rayleigh"]["alpha"] == pytest.approx(alpha, rel=1e-12)
    # the undamped frequencies are the shear building's; |λ| of a classically damped
    # mode is its undamped frequency
    np.testing.assert_allclose(data["undamped_frequencies_hz"], w / (2 * np.pi), rtol=1e-10)
    np.testing.assert_allclose(data["frequencies_hz"], w / (2 * np.pi), rtol=1e-9)


def test_ratios_per_mode_and_rayleigh_coefficients(tmp_path, capsys):
    data = _check_json(tmp_path, THREE.format(damping="damping = { ratio = [0.02, 0.03] }"),
                       capsys)
    np.testing.assert_allclose(data["damping_ratios"][:2], [0.02, 0.03], rtol=1e-9)
    data = _check_json(tmp_path, THREE.format(damping='rayleigh = { alpha = "0.3 /s", '
                                              'beta = 0.002 }'), capsys)
    w = _w3()
    np.testing.assert_allclose(data["damping_ratios"], 0.3 / (2 * w) + 0.002 * w / 2,
                               rtol=1e-9)


def test_rayleigh_damping_is_a_viscous_term_of_the_energy_balance(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(THREE.format(damping="rayleigh = { alpha = 0.3, beta = 0.002 }"))
    plant = build_plant(load_model(p))
    rng = np.random.default_rng(1)
    x = rng.normal(size=plant.n_x) * 0.01
    v = x[3:] @ np.triu(np.ones((3, 3)))  # ground-relative velocities from the drifts
    C = 0.3 * M3 + 0.002 * K3
    Pv = float(plant.energy(x, np.zeros(0), np.zeros(plant.n_w), plant.p0)[5])
    assert Pv == pytest.approx(v @ C @ v, rel=1e-12)


@pytest.mark.parametrize("damping, key, words", [
    ("damping = { ratio = 0.02, modes = [1, 4] }", "damping.modes", "between 1 and 3"),
    ("damping = { ratio = 0.02, modes = [2, 2] }", "damping.modes", "distinct"),
    ("damping = { ratio = [0.02], modes = [1, 2] }", "damping.ratio", "one per mode"),
    ("damping = { ratio = 0.2, modes = [1, 2] }\nrayleigh = { alpha = 1 }", "damping",
     "not both"),
    ("damping = { ratio = [0.001, 0.2], modes = [1, 2] }", "damping.ratio", "negative"),
    ("rayleigh = { alpha = -1 }", "rayleigh.alpha", "negative"),
])
def test_bad_damping_tables(tmp_path, damping, key, words):
    p = tmp_path / "m.toml"
    p.write_text(THREE.format(damping=damping))
    with pytest.raises(InputError) as exc:
        load_model(p)
    assert exc.value.key == key and words in str(exc.value), str(exc.value)


def test_story_dashpots_and_model_damping_exclude_each_other(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(THREE.format(damping="damping = { ratio = 0.02 }").replace(
        "mass = 250.0", "mass = 250.0\ndamping = 3.0"))
    with pytest.raises(InputError, match=r"remove story\[2\]\.damping"):
        load_model(p)


def test_check_prints_undamped_frequencies_of_the_fixed8_model(capsys):
    """Every dashpot removed: the hand-assembled 8-story + TMD without C."""
    m = np.array([345.6] * 8 + [172.8]) * 1e3
    k = np.array([3.40, 3.26, 2.85, 2.69, 2.43, 2.07, 1.69, 1.37, 0.0084397]) * 1e8
    K = np.zeros((9, 9))
    for j, par in enumerate([-1, 0, 1, 2, 3, 4, 5, 6, 7]):
        K[j, j] += k[j]
        if par >= 0:
            K[par, par] += k[j]
            K[j, par] -= k[j]
            K[par, j] -= k[j]
    ref = np.sqrt(np.sort(sla.eigvalsh(K, np.diag(m)))) / (2 * np.pi)
    assert main(["check", str(ROOT / "models" / "fixed8_tmd.toml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(data["undamped_frequencies_hz"], ref, rtol=1e-9)
    assert data["warnings"] == []


# --- tuning -------------------------------------------------------------------------
def _primary_response(mu: float, f: float, zeta: float, g: np.ndarray) -> np.ndarray:
    """|x_s| k_s / F of an undamped SDOF with an absorber (Den Hartog's dimensionless
    form): g = ω/ω_s, f = ω_d/ω_s, mass ratio μ, absorber damping ratio ζ."""
    num = (2 * zeta * g) ** 2 + (g ** 2 - f ** 2) ** 2
    den = ((2 * zeta * g) ** 2 * (g ** 2 - 1 + mu * g ** 2) ** 2
           + (mu * f ** 2 * g ** 2 - (g ** 2 - 1) * (g ** 2 - f ** 2)) ** 2)
    return np.sqrt(num / den)


def test_den_hartog_on_an_sdof_host_is_the_closed_form_optimum():
    model = load_model(ROOT / "models" / "sdof_tmd.toml")
    t = tune_tmd(model, "tmd", "den-hartog")
    ms, ks, md = 104.0 * KIP / INCH, 104.0 * KIP / INCH, 2.08 * KIP / INCH
    mu = md / ms
    ws = math.sqrt(ks / ms)
    f = 1 / (1 + mu)
    zeta = math.sqrt(3 * mu / (8 * (1 + mu) ** 3))
    assert (t.mass_ratio, t.host_frequency) == (pytest.approx(mu, rel=1e-12),
                                                pytest.approx(ws, rel=1e-12))
    assert t.stiffness == pytest.approx(md * (f * ws) ** 2, rel=1e-12)
    assert t.damping == pytest.approx(2 * zeta * md * f * ws, rel=1e-12)
    # the fixed points P, Q (where the response does not depend on ζ) of equal height
    g = np.linspace(0.8, 1.2, 400001)
    diff = _primary_response(mu, f, 0.0, g) - _primary_response(mu, f, 10.0, g)
    cross = g[:-1][np.sign(diff[:-1]) != np.sign(diff[1:])]
    cross = cross[np.abs(_primary_response(mu, f, 0.0, cross)) < 1e6]  # not the poles
    heights = _primary_response(mu, f, 0.1, cross)
    assert len(heights) == 2 and heights[0] == pytest.approx(heights[1], rel=1e-4)
    # and the peak at ζ_opt is lower than with a damping 30 % off either way
    peak = [_primary_response(mu, f, z, g).max() for z in (zeta, 0.7 * zeta, 1.3 * zeta)]
    assert peak[0] < min(peak[1:])


def test_warburton_closed_form_and_the_reflected_inertia():
    mu = 0.03
    f, z = optimal_tuning(mu, "warburton")
    assert f == pytest.approx(math.sqrt(1 - mu / 2) / (1 + mu), rel=1e-14)
    assert z == pytest.approx(math.sqrt(mu * (1 - mu / 4) / (4 * (1 + mu) * (1 - mu / 2))),
                              rel=1e-14)
    model = load_model(ROOT / "models" / "sdof_tmd_rea.toml")
    jn2 = 0.1 * (2 * math.pi / 3.3e-3) ** 2
    t = tune_tmd(model, "tmd", "warburton", mass_ratio=mu)
    ms = 104.0 * KIP / INCH
    assert t.effective_mass == pytest.approx(mu * ms, rel=1e-12)
    assert t.mass == pytest.approx(mu * ms - jn2, rel=1e-12)
    ws = math.sqrt(104.0 * KIP / INCH / ms)
    assert t.stiffness == pytest.approx(mu * ms * (f * ws) ** 2, rel=1e-12)
    # the rotor's B n² is part of the damping
    assert t.damping == pytest.approx(2 * z * mu * ms * f * ws
                                      - 5.34e-4 * (2 * math.pi / 3.3e-3) ** 2, rel=1e-12)
    with pytest.raises(InputError, match="reflected inertia"):
        tune_tmd(model, "tmd", mass_ratio=0.001)


def test_design_tmd_cli_json(capsys):
    path = ROOT / "models" / "fixed8_tmd.toml"
    assert main(["design", str(path), "--tmd", "tmd", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    lin = linearize(build_plant(load_model(path)))
    del lin
    assert rep["host"] == "floor8" and rep["rule"] == "den-hartog"
    assert rep["file_units"]["stiffness"] == pytest.approx(rep["stiffness"] / 1e3, rel=1e-12)
    f, z = optimal_tuning(rep["mass_ratio"], "den-hartog")
    assert rep["frequency_ratio"] == f and rep["damping_ratio"] == z


def test_check_warns_when_the_reflected_inertia_detunes(capsys):
    assert main(["check", str(ROOT / "models" / "sdof_tmd_rea.toml")]) == 0
    err = capsys.readouterr().err
    md, kd = 2.08 * KIP / INCH, 1.73 * KIP / INCH
    jn2 = 0.1 * (2 * math.pi / 3.3e-3) ** 2
    f0, f1 = (math.sqrt(kd / m) / (2 * math.pi) for m in (md, md + jn2))
    assert "warning: damper 'tmd'" in err and f"{f0:.4g} Hz" in err and f"{f1:.4g} Hz" in err


def test_modal_analysis_of_a_plant_without_dampers(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(THREE.format(damping=""))
    modes = modal_analysis(linearize(build_plant(load_model(p))))
    np.testing.assert_allclose(modes.frequencies_hz, _w3() / (2 * np.pi), rtol=1e-10)
