"""``reatool export`` of plan models:
the linear model written as npz, mat and json, and the python-control and scipy scripts,
against an independent assembly of the plan kinematics (the frequency responses from the
damper forces and both ground components to the roof's x, y displacement and rotation
and to the strokes); the LQR of a plan study as standalone C, compiled and called through
ctypes, against the Python law (the OpenSees export of plan models is in
tests/test_export_opensees.py)."""

from __future__ import annotations

import ctypes
import json
import shutil

import numpy as np
import pytest
import scipy.io

from reatool.cli import main
from reatool.export import compile_shared, write_c
from reatool.simulation import design
from reatool.study import study_from_dict

M = [3.0e5, 2.8e5, 2.5e5]
KX = [4.0e7, 3.5e7, 3.0e7]
KY = [3.0e7, 2.6e7, 2.2e7]
COM = (2.0, -1.0)
RG = 7.0
ELEMENTS = [("xs", (1.0, 0.0), (0.0, -8.0), "KX"), ("xn", (1.0, 0.0), (3.0, 8.0), "KX"),
            ("yw", (0.0, 1.0), (-12.0, 1.0), "KY"), ("ye", (0.0, 1.0), (12.0, -2.0), "KY")]
DAMPERS = [("tx", (1.0, 0.0), (12.0, 8.0), 1.2e4, 9.0e5, 1.5e4),
           ("ty", (0.0, 1.0), (12.0, 8.0), 1.0e4, 6.0e5, 1.1e4)]  # name, dir, pos, m, k, c
OMEGA = [0.7, 3.1, 8.0, 21.0]  # rad/s


def row(direction, position):
    (c, s), (px, py) = direction, position
    return np.array([c, s, s * px - c * py])


def write_model(path):
    lines = ["plan = true"]
    for i in range(3):
        lines += ["[[story]]", f'name = "floor{i + 1}"', f"mass = {M[i]}",
                  f"rotational_inertia = {M[i] * RG ** 2}",
                  f"center_of_mass = [{COM[0]}, {COM[1]}]"]
        for name, d, p, k in ELEMENTS:
            kk = (KX if k == "KX" else KY)[i] / 2
            lines += ["[[story.element]]", f'name = "{name}"', f"direction = [{d[0]}, {d[1]}]",
                      f"position = [{p[0]}, {p[1]}]", f"stiffness = {kk}",
                      f"damping = {kk * 2e-3}"]
    for name, d, p, m, k, c in DAMPERS:
        lines += ["[[damper]]", f'name = "{name}"', 'host = "floor3"',
                  f"position = [{p[0]}, {p[1]}]", f"direction = [{d[0]}, {d[1]}]",
                  f"mass = {m}", f"stiffness = {k}", f"damping = {c}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def assembly():
    """M, C, K of q = (floor1 ux, uy, θ, …, floor3, tx, ty) — the dampers' absolute
    displacements along their lines — from the documented formulas; the force vectors
    of the damper forces (+ on the damper, −a on the host) and of the ground
    accelerations along x and y (−M r)."""
    n = 9 + len(DAMPERS)
    Mm, K, C = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for i in range(3):
        m, J = M[i], M[i] * RG ** 2
        ex, ey = COM
        Mm[3 * i:3 * i + 3, 3 * i:3 * i + 3] = [[m, 0, -m * ey], [0, m, m * ex],
                                                [-m * ey, m * ex, J + m * (ex ** 2 + ey ** 2)]]
        for _, d, p, k in ELEMENTS:
            kk = (KX if k == "KX" else KY)[i] / 2
            a = np.zeros(n)
            a[3 * i:3 * i + 3] = row(d, p)
            if i:
                a[3 * i - 3:3 * i] = -row(d, p)
            K += kk * np.outer(a, a)
            C += kk * 2e-3 * np.outer(a, a)
    forces = []
    r = {"x": np.zeros(n), "y": np.zeros(n)}
    for i in range(3):
        r["x"][3 * i], r["y"][3 * i + 1] = 1.0, 1.0
    for j, (_, d, p, m, k, c) in enumerate(DAMPERS):
        a = np.zeros(n)
        a[9 + j] = 1.0
        a[6:9] = -row(d, p)
        Mm[9 + j, 9 + j] = m
        K += k * np.outer(a, a)
        C += c * np.outer(a, a)
        forces.append(a)
        r["x"][9 + j], r["y"][9 + j] = d
    return Mm, C, K, forces + [-Mm @ r["x"], -Mm @ r["y"]]


def reference_response(w):
    """Rows floor3 ux, uy, θ, tx stroke, ty stroke; columns tx.force, ty.force,
    ground x, ground y: the complex amplitudes at ω."""
    Mm, C, K, forces = assembly()
    H = np.linalg.solve(K - w ** 2 * Mm + 1j * w * C, np.array(forces).T)
    out = [H[6], H[7], H[8]]
    for j, (_, d, p, *_rest) in enumerate(DAMPERS):
        out.append(H[9 + j] - row(d, p) @ H[6:9])
    return np.array(out)


OUTPUTS = ["floor3.disp_x", "floor3.disp_y", "floor3.rot", "tx.stroke", "ty.stroke"]


def check_response(A, B, E, C, D, F, outputs, inputs, disturbances):
    rows = [outputs.index(o) for o in OUTPUTS]
    cols_w = [disturbances.index("ground.acc_x"), disturbances.index("ground.acc_y")]
    assert inputs == ["tx.force", "ty.force"]
    Bw = np.hstack([B, E[:, cols_w]])
    Dw = np.hstack([D, F[:, cols_w]])[rows]
    for w in OMEGA:
        G = C[rows] @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, Bw) + Dw
        ref = reference_response(w)
        assert np.max(np.abs(G - ref)) <= 1e-9 * np.max(np.abs(ref))


def _cli(capsys, *argv):
    rc = main(["export", *argv])
    return rc, capsys.readouterr()


@pytest.mark.parametrize("fmt", ["npz", "mat", "json"])
def test_plan_linear_model_files_are_the_plan_kinematics(tmp_path, capsys, fmt):
    model = write_model(tmp_path / "plan3.toml")
    out = tmp_path / f"m.{fmt}"
    rc, cap = _cli(capsys, str(model), "--format", fmt, "--out", str(out))
    assert rc == 0, cap.err
    if fmt == "npz":
        d = np.load(out)
        mats = {k: d[k] for k in "ABCDEF"}
        names = {k: list(d[k]) for k in ("outputs", "inputs", "disturbances")}
    elif fmt == "mat":
        d = scipy.io.loadmat(out)
        mats = {k: np.atleast_2d(d[k]) for k in "ABCDEF"}
        names = {k: [str(np.ravel(v)[0]) for v in np.ravel(d[k])]
                 for k in ("outputs", "inputs", "disturbances")}
    else:
        d = json.loads(out.read_text())
        mats = {k: np.array(d[k], float) for k in "ABCDEF"}
        names = {k: d[k] for k in ("outputs", "inputs", "disturbances")}
    check_response(*(mats[k] for k in "ABECDF"), names["outputs"], names["inputs"],
                   names["disturbances"])


@pytest.mark.parametrize("fmt", ["python-control", "scipy"])
def test_plan_system_scripts_are_the_plan_kinematics(tmp_path, capsys, fmt):
    if fmt == "python-control":
        pytest.importorskip("control")
    model = write_model(tmp_path / "plan3.toml")
    rc, cap = _cli(capsys, str(model), "--format", fmt, "--out", str(tmp_path / "sys.py"))
    assert rc == 0, cap.err
    ns: dict = {}
    exec((tmp_path / "sys.py").read_text(), ns)
    sys_ = ns["sys"]
    n_u = len(ns["INPUTS"])
    names = [n.replace("__", ".") for n in ns["OUTPUTS"]]
    dist = [n.replace("__", ".") for n in ns["DISTURBANCES"]]
    B, Dm = np.asarray(sys_.B), np.asarray(sys_.D)
    check_response(np.asarray(sys_.A), B[:, :n_u], B[:, n_u:], np.asarray(sys_.C),
                   Dm[:, :n_u], Dm[:, n_u:], names,
                   [n.replace("__", ".") for n in ns["INPUTS"]], dist)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_plan_lqr_as_c_gives_the_python_commands(tmp_path):
    model = write_model(tmp_path / "plan3.toml")
    Q = {"default": 0.0, **{f"floor{i}.{q}": 5.0 for i in (1, 2, 3) for q in ("ux", "uy")},
         **{f"floor{i}.th": 500.0 for i in (1, 2, 3)}}
    study = study_from_dict({
        "model": str(model), "nonlinear": False, "duration": 2.0, "dt": 0.01,
        "sample_time": 0.02,
        "excitation": [{"kind": "ground", "record": "elcentro", "direction": "x"},
                       {"kind": "ground", "record": "elcentro", "direction": "y",
                        "peak": "0.2 g"}],
        "controller": [{"name": "LQ", "kind": "lqr", "Q": Q, "R": 1e-4,
                        "force_limit": {"tx": 2e-3, "ty": 1e-3}}]},  # [N]: binding at x ~ 1e-2
        path=tmp_path / "study.toml")
    c = study.controller("LQ")
    design(study.plant, c, study.options, study.excitations, nonlinear=False)
    export = write_c(study.plant, c, tmp_path, options=study.options, nonlinear=False)
    lib = ctypes.CDLL(str(compile_shared([export], tmp_path / "lq.so")))
    step = getattr(lib, f"{export.name}_step")
    D = ctypes.POINTER(ctypes.c_double)
    z = np.zeros(max(1, export.sizes["NZ"]))
    assert getattr(lib, f"{export.name}_init")(z.ctypes.data_as(D)) == 0
    rng = np.random.default_rng(17)
    pl = study.plant
    saturated = 0
    for scale in (1e-4, 1e-3, 1e-2, 1e-1):
        for _ in range(5):
            x = np.ascontiguousarray(rng.normal(scale=scale, size=pl.n_measured))
            w = np.ascontiguousarray(rng.normal(size=pl.n_w))
            u_py, _ = c.law(x, w, np.zeros(c.n_state), 0.0)
            u_py = np.asarray(u_py, float).ravel()
            u_c = np.zeros(export.sizes["NU"])
            assert step(x.ctypes.data_as(D), w.ctypes.data_as(D), z.ctypes.data_as(D),
                        u_c.ctypes.data_as(D)) == 0
            np.testing.assert_allclose(u_c, u_py, rtol=1e-12, atol=1e-18)
            saturated += int(np.any(np.isclose(np.abs(u_py), [2e-3, 1e-3], rtol=1e-12)))
    assert 0 < saturated < 20  # the limits per damper were exercised, and not always
