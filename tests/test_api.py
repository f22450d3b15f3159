"""The public Python API, as the README shows it (the README's Python blocks are run).

Anchors: the seed's Table 5.1 LQ row (peak/RMS displacement 0.9148/0.4801 in,
stroke 20.86/10.03 in) and Ex. 5.1's gain, computed here with scipy's CARE on the
hand-written SDOF + TMD matrices.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import scipy.linalg as sla

matplotlib.use("Agg")

import reatool as rt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
INCH, KIP = 0.0254, 4448.2216152605


def _readme_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.fixture(scope="module")
def readme_namespace():
    blocks = _readme_blocks()
    assert blocks, "the README has a Python example"
    ns: dict = {}
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        for code in blocks:
            exec(compile(code, "README.md", "exec"), ns)  # noqa: S102
    finally:
        os.chdir(cwd)
    return ns


def test_readme_example_reproduces_table_5_1(readme_namespace):
    res = readme_namespace["res"]
    zs = res.output("floor1.disp") / INCH
    s = res.output("tmd.stroke") / INCH
    assert np.abs(zs).max() == pytest.approx(0.9148, rel=1e-3)
    assert np.sqrt(np.mean(zs ** 2)) == pytest.approx(0.4801, rel=1e-3)
    assert np.abs(s).max() == pytest.approx(20.86, rel=1e-3)
    assert np.sqrt(np.mean(s ** 2)) == pytest.approx(10.03, rel=1e-3)
    assert readme_namespace["peak"] == pytest.approx(0.9148, rel=1e-3)


def test_readme_example_returns_a_figure_and_a_dataframe(readme_namespace):
    fig, df = readme_namespace["fig"], readme_namespace["df"]
    assert isinstance(fig, matplotlib.figure.Figure)
    line = fig.axes[0].lines[0]
    res = readme_namespace["res"]
    np.testing.assert_array_equal(line.get_ydata(), res.output("floor1.disp"))
    assert df.index.name == "t" and len(df) == 10000
    np.testing.assert_array_equal(df["floor1.disp"].to_numpy(), res.output("floor1.disp"))
    # inputs and outputs never share a column name
    assert "tmd.force" in df and "tmd.force.applied" in df
    assert df.columns.is_unique


def test_lqr_by_name_in_file_units_is_the_seed_gain():
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    ctrl = rt.design(plant, rt.lqr(plant, Q={"floor1.z": 2000, "default": 1}, R=0.1),
                     rt.RunOptions(duration=1.0, dt=0.01))
    # the same design by hand, kip and inches (the SDOF+TMD B matrix), scipy's CARE
    ms, cs, ks, md, cd, kd = 104.0, 2.08, 104.0, 2.08, 0.137, 1.73
    M = np.array([[ms, 0.0], [md, md]])
    C = np.array([[cs, -cd], [0.0, cd]])
    K = np.array([[ks, -kd], [0.0, kd]])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    B = np.array([[0.0], [0.0], [-1 / ms], [1 / md + 1 / ms]])
    P = sla.solve_continuous_are(A, B, np.diag([2000.0, 1, 1, 1]), np.array([[0.1]]))
    K_file = (B.T @ P / 0.1).ravel()
    np.testing.assert_allclose(K_file, [-128.0780, 1.8746, 37.5252, 5.8866], rtol=1e-4)
    K_si_from_file = K_file / np.array([INCH, INCH, INCH, INCH]) * KIP
    np.testing.assert_allclose(np.asarray(ctrl.K).ravel(), K_si_from_file, rtol=1e-8)


def test_quantity_strings_and_options():
    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"))
    assert plant.hysteretic and not rt.build_plant(plant.model, hysteresis=False).hysteretic
    opt = rt.run_options(plant, duration="2 s", dt="10 ms", sample_time="0.1 s",
                         force_limit="37 kip")
    assert (opt.duration, opt.dt, opt.Ts) == (2.0, 0.01, 0.1)
    assert opt.force_limit == pytest.approx(37 * KIP)
    w = rt.Wind("9.75 kip", "0.5 Hz")
    assert w.amplitude == pytest.approx(9.75 * KIP) and w.frequency == pytest.approx(np.pi)
    with pytest.raises(rt.InputError, match="duration"):
        rt.simulate(plant, rt.passive(plant), w, dt="0.01 s")
    with pytest.raises(rt.InputError, match="unknown run option 'durations'"):
        rt.simulate(plant, rt.passive(plant), w, durations="1 s", dt="0.01 s")


def test_every_controller_kind_has_a_factory():
    from reatool.control.registry import known_kinds

    plant = rt.build_plant(rt.load_model(ROOT / "models/sdof_tmd.toml"), hysteresis=False)
    names = {k.replace("-", "_") for k in known_kinds()}
    assert names <= set(dir(rt)), names - set(dir(rt))
    p = rt.proportional(plant, "floor1.disp", 15, force_limit="20 kip")
    assert p.kind == "proportional" and p.force_limit == pytest.approx(20 * KIP)
    with pytest.raises(rt.InputError, match="controller.P.output: unknown output"):
        rt.proportional(plant, "floor9.disp", 15)


def test_import_reatool_is_lazy():
    import subprocess
    import sys

    code = "import reatool, sys; print('casadi' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.split() == ["False", "False"]


def test_report_plot_functions_return_their_figures(tmp_path):
    from reatool.report.plots import plot_actuator, plot_displacement

    study = rt.load_study(ROOT / "studies" / "quickstart.toml")
    study.options = rt.RunOptions(duration=5.0, dt=0.01, sample_time=0.1)
    runs = rt.run_study(study)
    fig = plot_displacement(runs, study.plant, study.display_units)
    assert isinstance(fig, matplotlib.figure.Figure)
    lq = fig.axes[0].lines[1]
    np.testing.assert_allclose(lq.get_ydata(), runs[1].result.output("floor1.disp") / INCH)
    path = tmp_path / "a.png"
    fig2 = plot_actuator(runs[1], study.plant, study.display_units, path)
    assert isinstance(fig2, matplotlib.figure.Figure) and path.stat().st_size > 0
