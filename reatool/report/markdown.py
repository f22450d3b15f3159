"""Markdown reports of an output directory: a run's (``reatool run``), a sweep's
(``reatool sweep``) or an evaluation's (``reatool evaluate``) tables and figures, written
as ``report.md`` beside them.

- a run directory holds ``metrics.csv``: the report tabulates every controller's
  metrics in display units, with the study's reference values and the difference;
- a sweep directory holds ``sweep.json`` and ``results.csv``: the report states what was
  swept, tabulates the main metrics per point and controller in the study's display
  units (SI if the study file is gone), lists the failed points with their reasons;
- an evaluation directory holds ``evaluation.json`` and ``runs.jsonl``: the report states
  the study, suite, intensities and baseline and tabulates every criterion per controller
  (maximum over the records, median, 84th percentile), the failed runs;
- all embed every PNG of the directory.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from reatool.analysis.metrics import drift_name, metric_kind, top_displacements
from reatool.errors import InputError
from reatool.evaluation import evaluation_json
from reatool.report.sweep_plots import parameter_label
from reatool.study import display_scale, load_study
from reatool.sweep import prepare_sweep
from reatool.sweep.store import read_points

__all__ = ["markdown_table", "records_table", "run_report", "sweep_report",
           "evaluation_report", "write_report"]


def _cell(v) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def markdown_table(headers: list[str], rows: list[list]) -> str:
    """A GitHub-flavoured Markdown table (numbers right-aligned)."""
    def num(x) -> bool:
        try:
            float(x)
            return True
        except (TypeError, ValueError):
            return False

    right = [bool(rows) and all(num(r[i]) or r[i] in ("", "-") for r in rows)
             for i in range(len(headers))]
    lines = ["| " + " | ".join(_cell(h) for h in headers) + " |",
             "|" + "|".join("---:" if r else ":---" for r in right) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def records_table(records: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None,
                  float_format: str = ".4g") -> str:
    """A Markdown table of records (one dict per row), e.g. a list of result rows.

    Parameters
    ----------
    records : sequence of mapping
        One row each; a key missing from a record gives an empty cell.
    columns : sequence of str, optional
        The keys shown, in order (default: the first record's keys).
    float_format : str
        Format of float values (other values are shown with ``str``).
    """
    cols = list(columns if columns is not None else (records[0] if records else []))

    def cell(v: Any) -> str:
        return format(v, float_format) if isinstance(v, float) else str(v)

    return markdown_table(cols, [[cell(r.get(c, "")) for c in cols] for r in records])


def _fmt(text: str) -> str:
    try:
        return f"{float(text):.5g}"
    except (TypeError, ValueError):
        return text or "-"


def _figures(out: Path) -> list[str]:
    lines = []
    for png in sorted(out.glob("*.png")):
        title = png.stem.replace("_", " ")
        lines += [f"### {title}", "", f"![{title}]({png.name})", ""]
    return lines


def run_report(out: Path) -> str:
    """The Markdown report of a ``reatool run`` output directory."""
    with open(out / "metrics.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    by = {(r["controller"], r["metric"]): r for r in rows}
    has_ref = any(r.get("reference_display") for r in rows)
    heads = ["metric", "unit"]
    for c in controllers:
        heads.append(c)
        if has_ref and any(by.get((c, m), {}).get("reference_display") for m in metrics):
            heads += [f"{c} reference", f"{c} diff [%]"]
    table = []
    for m in metrics:
        unit = next((by[(c, m)]["unit_display"] for c in controllers if (c, m) in by), "")
        row = [m, unit]
        for c in controllers:
            r = by.get((c, m), {})
            row.append(_fmt(r.get("value_display", "")))
            if f"{c} reference" in heads:
                row += [_fmt(r.get("reference_display", "")),
                        _fmt(r.get("difference_percent", ""))]
        table.append(row)
    lines = [f"# Run report: {out.name}", "",
             f"Controllers: {', '.join(controllers)}. Values in the study's display units "
             "(`metrics.csv` also holds them in SI).", "", "## Metrics", "",
             markdown_table(heads, table), ""]
    figs = _figures(out)
    if figs:
        lines += ["## Figures", ""] + figs
    return "\n".join(lines)


def sweep_report(out: Path) -> str:
    """The Markdown report of a ``reatool sweep`` output directory."""
    sig = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    records = read_points(out / "points.jsonl")
    paths = sig["paths"]
    study = None
    if sig.get("study") and Path(sig["study"]).is_file():
        study = load_study(sig["study"])
    lines = [f"# Sweep report: {study.name if study else out.name}", ""]
    if study is not None:
        lines += [f"Study: `{sig['study']}`.", ""]
    n = len(sig["points"])
    lines += [f"Swept: {', '.join(f'`{p}`' for p in paths)} — {n} points, "
              f"{len(records)} computed; controllers: {', '.join(sig.get('controllers', []))}. "
              "Parameter values as written in the study (model-file units).", ""]
    if study is not None:
        lines += _axes_table(study, sig)
    shown, units = _shown(study, records)
    heads = ["point", *paths, "controller", *[f"{m} [{u}]" for m, (_, u) in
                                             zip(shown, units, strict=True)]]
    table, failed = [], []
    for pid in sorted(records):
        rec = records[pid]
        by: dict[str, dict] = {}
        for r in rec.get("rows", []):
            by.setdefault(r["controller"], {})[r["metric"]] = r
        for c, ms in by.items():
            if "" in ms:
                failed.append([pid, *[rec["params"][p] for p in paths], c, ms[""]["reason"]])
                continue
            row = [pid, *[rec["params"][p] for p in paths], c]
            for m, (s, _) in zip(shown, units, strict=True):
                v = ms.get(m, {}).get("value")
                row.append("-" if v is None else f"{v / s:.5g}")
            table.append(row)
    lines += ["## Results", "", markdown_table(heads, table), ""]
    if failed:
        lines += ["## Failed points", "",
                  markdown_table(["point", *paths, "controller", "reason"], failed), ""]
    missing = n - len(records)
    if missing:
        lines += [f"{missing} points are not computed yet (`reatool sweep … --resume`).", ""]
    lines += ["The full tidy table (every metric, SI) is `results.csv`; the runs as in "
              "`reatool run --json` are in `points.jsonl`.", ""]
    figs = _figures(out)
    if figs:
        lines += ["## Figures", ""] + figs
    return "\n".join(lines)


def _axes_table(study, sig) -> list[str]:
    """What is swept: path, values (file units) and the unit."""
    try:
        setup = prepare_sweep(study)
    except InputError:
        return []
    rows = []
    for pp in setup.resolved():
        label = parameter_label(pp, study)
        unit = label[len(pp.path):].strip(" []") or "-"
        vals = list(dict.fromkeys(pt[pp.path] for pt in sig["points"]))
        shown = ", ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in vals)
        rows.append([f"`{pp.path}`", unit, shown])
    mode = study.raw.get("sweep_mode", "grid")
    return ["## Sweep", "", f"Mode: {mode}.", "",
            markdown_table(["path", "unit", "values"], rows), ""]


def _shown(study, records) -> tuple[list[str], list[tuple[float, str]]]:
    """Metrics of the results table and their (scale, unit label)."""
    if study is None:
        names = []
        for rec in records.values():
            for r in rec.get("rows", []):
                m = r["metric"]
                if m and (m.endswith(".disp.peak") or m.endswith(".stroke.peak")
                          or m.endswith(".force.peak") or m == "energy.drawn"):
                    names.append(m)
        names = list(dict.fromkeys(names))
        return names, [(1.0, "SI")] * len(names)
    plant = study.plant
    names = [f"{o}.{s}" for o in top_displacements(plant) for s in ("peak", "rms")]
    if len(plant.model.stories) > 1:
        names.insert(0, f"{drift_name(plant, plant.model.stories[0].name)}.peak")
    for d in plant.model.dampers[:1]:
        names += [f"{d.name}.stroke.peak", f"{d.name}.force.peak"]
    names += ["energy.drawn", "energy.recovered"]
    return names, [display_scale(metric_kind(m, plant), study.display_units) for m in names]


def evaluation_report(out: Path) -> str:
    """The Markdown report of a ``reatool evaluate`` output directory: what was run,
    the criteria per controller over the suite (maximum, median, 84th percentile), the
    failed runs, the figures."""
    sig = json.loads((out / "evaluation.json").read_text(encoding="utf-8"))
    records = read_points(out / "runs.jsonl")
    res = evaluation_json(sig, records)
    scales = list(dict.fromkeys(p["scale"] for p in sig["points"]))
    n_rec = len(dict.fromkeys(p["record"] for p in sig["points"]))
    lines = [f"# Evaluation report: {Path(sig['study']).stem}", "",
             f"Study: `{sig['study']}`; suite: `{sig.get('suite') or 'the study'}` "
             f"({n_rec} records, intensity factors {', '.join(f'{s:g}' for s in scales)}); "
             f"baseline: {sig['baseline']}; tail {sig.get('tail', 0):g} s. "
             f"{len(records)} of {len(sig['points'])} points computed.", ""]
    lines += [f"- {n}" for n in res["notes"]] + [""]
    ctrls = list(res["summary"])
    rows = []
    for j, what in res["criteria"].items():
        row = [j, what]
        for c in ctrls:
            st = res["summary"][c][j]
            row.append("-" if st["max"] is None else
                       f"{st['max']:.4g} / {st['median']:.4g} / {st['p84']:.4g}")
        rows.append(row)
    lines += ["## Criteria over the suite", "",
              "Maximum over the records (the benchmark problems' figure) / median / 84th "
              "percentile; normalised criteria divide by the baseline's run on the same "
              "record and intensity.", "",
              markdown_table(["criterion", "definition", *ctrls], rows), ""]
    if res["omitted"]:
        lines += ["Omitted: " + "; ".join(f"{j} ({why})" for j, why in res["omitted"].items())
                  + ".", ""]
    if res["failed"]:
        lines += ["## Failed runs", "", markdown_table(
            ["controller", "record", "scale", "reason"],
            [[f["controller"], f["record"], f"{f['scale']:g}", f["reason"]]
             for f in res["failed"]]), ""]
    lines += ["The tidy table (every criterion of every run) is `evaluation.csv`; every "
              "run's criteria and responses (SI) are in `runs.jsonl`.", ""]
    figs = _figures(out)
    if figs:
        lines += ["## Figures", ""] + figs
    return "\n".join(lines)


def write_report(out_dir: str | Path) -> Path:
    """Write ``report.md`` into a run or sweep output directory.

    Raises
    ------
    InputError
        The directory holds neither a sweep (``sweep.json``) nor a run (``metrics.csv``).
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("not a directory", str(out))
    if (out / "evaluation.json").is_file():
        text = evaluation_report(out)
    elif (out / "sweep.json").is_file():
        text = sweep_report(out)
    elif (out / "metrics.csv").is_file():
        text = run_report(out)
    else:
        raise InputError("holds neither a sweep (sweep.json), an evaluation "
                         "(evaluation.json) nor a run (metrics.csv); give the --out directory "
                         "of reatool run, sweep or evaluate", str(out))
    path = out / "report.md"
    path.write_text(text, encoding="utf-8")
    return path
