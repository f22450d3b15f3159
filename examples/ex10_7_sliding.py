"""Dissertation Ex. 10.7 (Figs. 10.38-10.39) in the closed loop: sliding mode with the averaged
electrical model, beside the dissertation's assumptions.

    python examples/ex10_7_sliding.py [--out DIR] [--study FILE] [--duration T]

Runs every controller of the study (default ``studies/ex10_7_sliding.toml``, a regular
study file: ``reatool run`` runs it too) with the study's electrical model, and each once
more with the dissertation's assumptions (lossless machine, torque = command, no link-voltage
limit; the same 0.1 Ω source); writes the line current and terminal voltage
(Figs. 10.38-10.39) and a table (``ex10_7_sliding_table.md``, ``.json``) into DIR (default
``out/ex10_7_sliding``) and prints the table's rows as JSON lines.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from reatool.cli import ArgumentParser, run_guarded
from reatool.electrical import AveragedModel
from reatool.errors import InputError
from reatool.model.table import read_toml
from reatool.report.figure import new_figure, save_figure
from reatool.report.markdown import records_table
from reatool.simulation import simulate
from reatool.study import Study, load_study, run_study, study_from_dict

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "ex10_7_sliding.toml"
INCH = 0.0254


def load(path: str | Path, duration: float | None = None) -> Study:
    """The study, with its duration replaced by ``duration`` [s] if given."""
    if duration is None:
        return load_study(path)
    data = read_toml(path)
    data["duration"] = float(duration)
    return study_from_dict(data, path)


def run(path: str | Path, out: Path, duration: float | None = None) -> list[dict[str, Any]]:
    """Run the study coupled and with the dissertation's assumptions; write figures and tables
    into ``out``; return the rows."""
    st = load(path, duration)
    if not st.electrical.coupled:
        raise InputError("the study needs fidelity = \"averaged\" and a machine",
                         st.path, "electrical.fidelity")
    out.mkdir(parents=True, exist_ok=True)
    curves = {}
    runs = run_study(st)
    for r in runs:
        curves[(r.name, "coupled")] = (r.result, r.electrical_histories)
        seed_models = {}
        for name, m in st.electrical.models().items():
            mc = m.drive.machine
            lossless = dataclasses.replace(m.drive, machine=dataclasses.replace(mc, Rs=1e-9))
            seed_models[name] = AveragedModel(lossless, m.store, bandwidth=math.inf,
                                              voltage_limit=False, ripple_loss=False)
        st2 = load(path, duration)
        seed = simulate(st2.plant, st2.controller(r.name), st2.excitations, st2.options,
                        electrical=seed_models, nonlinear=st2.nonlinear)
        curves[(r.name, "the dissertation's assumptions")] = (seed, seed.electrical)
    rows = []
    for (cname, label), (res, hists) in curves.items():
        for dname, h in hists.items():
            s = h.summary()
            rows.append({"controller": cname, "electrical model": label,
                         "floor1.disp peak [in]": float(np.abs(res.output(
                             f"{st.model.stories[0].name}.disp")).max() / INCH),
                         "stroke peak [in]": float(np.abs(res.output(
                             f"{dname}.stroke")).max() / INCH),
                         "Te* peak [N·m]": float(np.abs(h.torque_command).max()),
                         "Te peak [N·m]": float(np.abs(h.torque_applied).max()),
                         "i_dc min [A]": s["i_dc_min"], "i_dc max [A]": s["i_dc_max"],
                         "V_t min [V]": s["v_dc_min"], "V_t max [V]": s["v_dc_max"],
                         "ripple p-p [%]": 100 * s["ripple_pp"],
                         "W_mech [kJ]": s["mechanical"] / 1e3,
                         "E_cu [kJ]": s["copper"] / 1e3,
                         "out/in of source [kJ]": f"{s['store_out'] / 1e3:.4g} / "
                                                  f"{s['store_in'] / 1e3:.4g}"})
    plot(curves, runs[0].name, out)
    head = (f"# {st.name}\n\nThe seed reports about 15 % peak-to-peak terminal-voltage "
            "ripple (Fig. 10.39) with its sliding-mode controller.\n\n")
    (out / "ex10_7_sliding_table.md").write_text(head + records_table(rows) + "\n",
                                                 encoding="utf-8")
    (out / "ex10_7_sliding_table.json").write_text(json.dumps(rows, indent=1),
                                                   encoding="utf-8")
    return rows


def plot(curves: dict, first: str, out: Path) -> None:
    """Figs. 10.38-10.39 for the first controller, coupled and with the dissertation's
    assumptions."""
    for fig_name, key, ylabel, title in (
            ("fig10_38_line_current_sm.png", "i_dc", "line current [A]",
             "Fig. 10.38: line current, sliding mode in the loop"),
            ("fig10_39_terminal_voltage_sm.png", "v_dc", "terminal voltage [V]",
             "Fig. 10.39: terminal voltage, 0.1 Ω source, sliding mode in the loop")):
        fig = new_figure((7, 3.8))
        ax = fig.add_subplot()
        for (cname, label), (res, hists) in curves.items():
            if cname != first:
                continue
            for h in hists.values():
                ax.plot(res.t, h.outputs[key], lw=0.5, label=f"{cname}, {label}")
        ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        save_figure(fig, out / fig_name)


def main(argv: list[str] | None = None) -> int:
    """Command line of the script; exit status as ``reatool``'s (2 on bad input)."""
    ap = ArgumentParser(prog="ex10_7_sliding.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/ex10_7_sliding",
                    help="output directory (default out/ex10_7_sliding)")
    ap.add_argument("--study", default=str(STUDY), help="study file (default %(default)s)")
    ap.add_argument("--duration", type=float, help="override the study's duration [s]")
    args = ap.parse_args(argv)

    def go() -> int:
        for row in run(args.study, Path(args.out), args.duration):
            print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                              for k, v in row.items()}))
        return 0

    return run_guarded(ap.prog, go)


if __name__ == "__main__":
    sys.exit(main())
