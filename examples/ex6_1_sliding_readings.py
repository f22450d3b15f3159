"""Dissertation Ex. 6.1 (Table 6.1): does any reading of the switched gains (eq. 6.70-6.73)
reproduce the table?

    python examples/ex6_1_sliding_readings.py [--out DIR] [--study FILE] [--quick]

The surfaces are the dissertation's (pole placement {-1, -2, -3} and quadratic minimisation with
Q = diag(2000, 1, 1, 1); asserted in tests/test_design_cli.py), so the sliding motion is
the dissertation's; what is open is the switched law that reaches and holds the surface.  This
runs the Ex. 6.1 study (default ``studies/ex6_1_sliding_wind.toml``: linear model,
measurement time 0.1 s, 100 s of the Ex. 4.1 wind) over

- both readings of eq. 6.70-6.73 (``gains = "scaled"``: k_ij = g |psi_ij| sgn(sigma x_j);
  ``"offset"``: k_ij = psi_ij + (g - 1) |psi_ij| sgn(sigma x_j), the equivalent control
  plus a switching term),
- gain margins g from 1.001 to 100,
- no boundary layer and layers of 1e-4 to 10 in/s (sigma is a velocity),
- no force limit and the 15 kip of the dissertation's Figs. 6.2-6.3,

and compares each run's peak and RMS displacement and stroke with Table 6.1 (and the peak
force with the 208 kip (P-P) and 64 kip (Q-M) of the dissertation's Fig. 6.8, without limit).
Writes every run (``ex6_1_readings.csv``) and the best match of each surface, reading and
limit (``ex6_1_readings_best.md``, ``.json``) into DIR (default ``out/ex6_1_readings``)
and prints the best matches as JSON lines.  A run that diverges is recorded as such.
"""

from __future__ import annotations

import csv
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from reatool.cli import ArgumentParser, run_guarded
from reatool.control.registry import make_controller
from reatool.errors import ComputationError
from reatool.report.markdown import records_table
from reatool.simulation import simulate
from reatool.study import load_study

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "ex6_1_sliding_wind.toml"
INCH, KIP = 0.0254, 4448.2216152605
TABLE = {  # dissertation Table 6.1: peak and RMS displacement, peak and RMS stroke [in]
    "pole-placement": (0.9052, 0.3037, 34.1406, 11.9539),
    "quadratic": (0.9246, 0.4291, 33.3344, 13.6624),
}
FORCE = {"pole-placement": 208.0, "quadratic": 64.0}  # Fig. 6.8, no limit [kip]
SURFACES = {"pole-placement": {"poles": [-1, -2, -3]},
            "quadratic": {"Q": [2000, 1, 1, 1]}}


def grid(quick: bool = False) -> dict[str, list]:
    """The swept values (``quick``: a few of each)."""
    if quick:
        return {"gains": ["scaled", "offset"], "gain_margin": [1.01, 1.5, 10.0],
                "boundary_layer": [None, 0.01, 1.0], "force_limit": [None, 15.0]}
    return {"gains": ["scaled", "offset"],
            "gain_margin": [1.001, 1.01, 1.05, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0, 100.0],
            "boundary_layer": [None, 1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0],
            "force_limit": [None, 15.0]}


def one_run(study, method: str, gains: str, g: float, phi: float | None,
            limit: float | None) -> dict[str, Any]:
    """One controller's run and its distance to the table."""
    table = {"name": "SM", "kind": "sliding", "method": method, "gains": gains,
             "gain_margin": g, **SURFACES[method]}
    if phi is not None:
        table["boundary_layer"] = phi  # in/s, the model's velocity unit
    if limit is not None:
        table["force_limit"] = limit  # kip
    row: dict[str, Any] = {"surface": method, "gains": gains, "gain_margin": g,
                           "boundary_layer [in/s]": phi, "force_limit [kip]": limit}
    c = _controller(study, table)
    try:
        res = simulate(study.plant, c, study.excitations, study.options,
                       nonlinear=study.nonlinear)
    except ComputationError:
        return {**row, "status": "diverged"}
    y = res.output("floor1.disp") / INCH
    s = res.output("tmd.stroke") / INCH
    got = (np.abs(y).max(), np.sqrt(np.mean(y ** 2)), np.abs(s).max(), np.sqrt(np.mean(s ** 2)))
    ref = TABLE[method]
    dev = [100 * (a / b - 1) for a, b in zip(got, ref, strict=True)]
    return {**row, "status": "ok", "disp peak [in]": got[0], "disp rms [in]": got[1],
            "stroke peak [in]": got[2], "stroke rms [in]": got[3],
            "force peak [kip]": float(np.abs(res.output("tmd.force")).max() / KIP),
            "dev disp peak [%]": dev[0], "dev disp rms [%]": dev[1],
            "dev stroke peak [%]": dev[2], "dev stroke rms [%]": dev[3],
            "worst dev [%]": max(abs(d) for d in dev)}


def _controller(study, table: dict):
    return make_controller(table, study.plant, options=study.options,
                           units=study.plant.model.units)


def explore(path: str | Path, out: Path, quick: bool = False) -> list[dict[str, Any]]:
    """Every run of the grid (written as CSV); returns the best match per surface,
    reading and limit."""
    st = load_study(path)
    out.mkdir(parents=True, exist_ok=True)
    gr = grid(quick)
    rows = [one_run(st, method, gains, g, phi, lim)
            for method in TABLE
            for gains, g, phi, lim in itertools.product(gr["gains"], gr["gain_margin"],
                                                        gr["boundary_layer"],
                                                        gr["force_limit"])]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "ex6_1_readings.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    best = []
    for method, gains, lim in itertools.product(TABLE, gr["gains"], gr["force_limit"]):
        ok = [r for r in rows if r["surface"] == method and r["gains"] == gains
              and r["force_limit [kip]"] == lim and r["status"] == "ok"]
        n_div = sum(1 for r in rows if r["surface"] == method and r["gains"] == gains
                    and r["force_limit [kip]"] == lim and r["status"] != "ok")
        if ok:
            b = min(ok, key=lambda r: r["worst dev [%]"])
            best.append({**b, "runs": len(ok) + n_div, "diverged": n_div,
                         "seed force [kip]": FORCE[method] if lim is None else lim})
    head = ("# Dissertation Ex. 6.1, Table 6.1: best match of each reading of eq. 6.70-6.73\n\n"
            "Deviations from the dissertation's Table 6.1 (peak and RMS of the displacement and of "
            "the stroke); the dissertation's Fig. 6.8 gives the unlimited peak force.\n\n")
    (out / "ex6_1_readings_best.md").write_text(head + records_table(best) + "\n",
                                                encoding="utf-8")
    (out / "ex6_1_readings_best.json").write_text(json.dumps(best, indent=1),
                                                  encoding="utf-8")
    return best


def main(argv: list[str] | None = None) -> int:
    """Command line of the script; exit status as ``reatool``'s (2 on bad input)."""
    ap = ArgumentParser(prog="ex6_1_sliding_readings.py",
                        description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/ex6_1_readings",
                    help="output directory (default out/ex6_1_readings)")
    ap.add_argument("--study", default=str(STUDY), help="study file (default %(default)s)")
    ap.add_argument("--quick", action="store_true", help="a few values of each parameter")
    args = ap.parse_args(argv)

    def go() -> int:
        for row in explore(args.study, Path(args.out), args.quick):
            print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                              for k, v in row.items()}))
        return 0

    return run_guarded(ap.prog, go)


if __name__ == "__main__":
    sys.exit(main())
