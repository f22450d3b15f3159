"""The runner of the OpenSeesPy scripts that :mod:`reatool.export.opensees` writes.

Everything below the ``# --- runner ---`` line is copied into each script, below its own
``MODEL`` and ``UNITS`` tables; it imports nothing from reatool.
"""

import argparse
import csv
import re
import sys

MODEL: dict = {"name": "", "levels": [], "dampers": []}  # the script's own table
UNITS: dict = {}
# --- runner ---


def import_opensees():
    """openseespy.opensees; if the Linux wheel cannot find its bundled BLAS/LAPACK
    (libblas.so.3 not found), load them from the wheel's own lib/ folder and retry."""
    try:
        import openseespy.opensees as ops
        return ops
    except (ImportError, RuntimeError):
        pass
    import ctypes
    import importlib.util
    import os

    spec = importlib.util.find_spec("openseespylinux")
    if spec is None or spec.origin is None:
        sys.exit("model.py: openseespy is not installed (pip install openseespy)")
    lib = os.path.join(os.path.dirname(spec.origin), "lib")
    for name in ("libgfortran.so.4", "libquadmath.so.0", "libblas.so.3", "liblapack.so.3"):
        path = os.path.join(lib, name)
        if os.path.exists(path):
            ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    try:
        import openseespy.opensees as ops
    except (ImportError, RuntimeError) as exc:
        sys.exit(f"model.py: cannot import openseespy: {exc}")
    return ops


def read_record(path, record_dt=None):
    """(dt, values) of a PEER AT2 file (NPTS/DT on header line 4, values in g) or a text
    file: one column (give --record-dt) or two columns t, a (constant step)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError as exc:
        sys.exit(f"model.py: {path}: {exc.strerror}")
    if path.lower().endswith(".at2"):
        head = lines[3] if len(lines) > 4 else ""
        m_n = re.search(r"NPTS\s*=\s*(\d+)", head, re.I)
        m_dt = re.search(r"DT\s*=\s*([0-9.eE+-]+)", head, re.I)
        if not (m_n and m_dt):
            nums = re.findall(r"[0-9.eE+-]+", head)
            if len(nums) < 2:
                sys.exit(f"model.py: {path}: AT2 header line 4 gives no NPTS and DT")
            n, dt = int(float(nums[0])), float(nums[1])
        else:
            n, dt = int(m_n.group(1)), float(m_dt.group(1))
        vals = [float(v) for line in lines[4:] for v in line.split()]
        return dt, vals[:n]
    rows = []
    for line in lines:
        parts = line.replace(",", " ").split()
        if not parts or parts[0].startswith("#"):
            continue
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            continue  # a header line
    if not rows:
        sys.exit(f"model.py: {path}: no numbers")
    if len(rows[0]) == 1:
        if record_dt is None:
            sys.exit(f"model.py: {path}: one column; give --record-dt")
        return float(record_dt), [r[0] for r in rows]
    t = [r[0] for r in rows]
    return (t[-1] - t[0]) / (len(t) - 1), [r[1] for r in rows]


def build(ops):
    """The building: nodes (1 the ground), masses, shear springs and dashpots, dampers."""
    ops.wipe()
    ops.model("basic", "-ndm", 1, "-ndf", 1)
    ops.node(1, 0.0)
    ops.fix(1, 1)
    tag = {"ground": 1}
    mat = ele = 0
    for item in MODEL["levels"] + MODEL["dampers"]:
        tag[item["name"]] = node = len(tag) + 1
        ops.node(node, 0.0)
        ops.mass(node, item["mass"])
    below = "ground"
    for lv in MODEL["levels"]:
        i, j = tag[below], tag[lv["name"]]
        hy = lv["hysteresis"]
        mat += 1
        if hy is None:
            ops.uniaxialMaterial("Elastic", mat, lv["stiffness"])
        else:  # OpenSees: z = Dy nu, gamma_OS = gamma / Dy^n, beta_OS = beta / Dy^n
            dyn = hy["yield_displacement"] ** hy["n"]
            ops.uniaxialMaterial("BoucWen", mat, hy["alpha"], lv["stiffness"], hy["n"],
                                 hy["gamma"] / dyn, hy["beta"] / dyn, hy["A"], 0.0, 0.0, 0.0)
        ele += 1
        ops.element("zeroLength", ele, i, j, "-mat", mat, "-dir", 1)
        if lv["damping"] > 0:
            mat += 1
            ops.uniaxialMaterial("Viscous", mat, lv["damping"], 1.0)
            ele += 1
            ops.element("zeroLength", ele, i, j, "-mat", mat, "-dir", 1)
        below = lv["name"]
    for d in MODEL["dampers"]:
        i, j = tag[d["host"]], tag[d["name"]]
        mat += 1
        ops.uniaxialMaterial("Elastic", mat, d["stiffness"])
        ele += 1
        ops.element("zeroLength", ele, i, j, "-mat", mat, "-dir", 1)
        c = d["damping"] + d["rotor_damping"]
        if c > 0:
            mat += 1
            ops.uniaxialMaterial("Viscous", mat, c, 1.0)
            ele += 1
            ops.element("zeroLength", ele, i, j, "-mat", mat, "-dir", 1)
        if d["inertance"] > 0:  # the rotor's reflected inertia J n^2 on the stroke
            ele += 1
            ops.element("inerter", ele, i, j, "-dir", 1, "-inertance", d["inertance"])
    return tag


def analyse(ops, tag, dt_rec, acc, dt, duration):
    """Uniform-excitation transient analysis; rows [t, floor displacements...]."""
    ops.timeSeries("Path", 1, "-dt", dt_rec, "-values", *acc)
    ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
    ops.constraints("Plain")
    ops.numberer("Plain")
    ops.system("FullGeneral")
    ops.test("NormDispIncr", 1e-12, 50)
    ops.algorithm("Newton")
    ops.integrator("Newmark", 0.5, 0.25)
    ops.analysis("Transient")
    floors = [tag[lv["name"]] for lv in MODEL["levels"]]
    rows = [[0.0] + [0.0] * len(floors)]
    n = int(round(duration / dt))
    for k in range(1, n + 1):
        if ops.analyze(1, dt) != 0:
            ops.algorithm("KrylovNewton")
            ok = ops.analyze(1, dt)
            ops.algorithm("Newton")
            if ok != 0:
                sys.exit(f"model.py: the analysis failed at t = {k * dt:g} s")
        rows.append([k * dt] + [ops.nodeDisp(f, 1) for f in floors])
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--record", required=True, help="ground-acceleration record (AT2 or text)")
    p.add_argument("--unit", help="unit of the record's values (g, m/s^2, cm/s^2, mm/s^2, "
                   "in/s^2, ft/s^2; AT2 files: g)")
    p.add_argument("--peak", type=float, help="scale the record to this peak (its unit)")
    p.add_argument("--dt", type=float, help="analysis time step [s] (default the record's)")
    p.add_argument("--record-dt", type=float, help="step of a one-column text record [s]")
    p.add_argument("--duration", type=float, help="analysed time [s] (default the record's)")
    p.add_argument("--out", required=True, help="CSV file to write")
    args = p.parse_args(argv)
    unit = args.unit or ("g" if args.record.lower().endswith(".at2") else None)
    if unit not in UNITS:
        sys.exit(f"model.py: --unit must be one of {', '.join(UNITS)} (got {unit!r})")
    dt_rec, vals = read_record(args.record, args.record_dt)
    scale = UNITS[unit]
    if args.peak is not None:
        top = max(abs(v) for v in vals)
        if top == 0:
            sys.exit("model.py: cannot scale an all-zero record")
        scale *= args.peak / top
    acc = [v * scale for v in vals]
    dt = args.dt or dt_rec
    duration = args.duration or dt_rec * (len(acc) - 1)
    ops = import_opensees()
    tag = build(ops)
    rows = analyse(ops, tag, dt_rec, acc, dt, duration)
    with open(args.out, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["t [s]"] + [f"{lv['name']}.disp [m]" for lv in MODEL["levels"]])
        for r in rows:
            w.writerow([f"{v:.12g}" for v in r])
    ops.wipe()
    return 0


if __name__ == "__main__":
    sys.exit(main())
