"""Sub-commands of ``reatool`` beyond ``check`` (registered with :func:`reatool.cli.command`).

``reatool run STUDY.toml [--out DIR] [--json] [--format npz|csv] [--no-plots]``
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from reatool.cli import command

__all__ = ["cmd_run"]


def _run_configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="study file (TOML)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output directory (default out/<study stem>)")
    p.add_argument("--json", action="store_true",
                   help="print the metrics of every run as one JSON object (SI)")
    p.add_argument("--format", choices=("npz", "csv"), default="npz",
                   help="time-history file format (default npz)")
    p.add_argument("--no-plots", action="store_true", help="do not draw the figures")


def _clean(value):
    """JSON-safe numbers: non-finite floats become null."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@command("run", "run every controller of a study and report its metrics")
def cmd_run(args: argparse.Namespace) -> int:
    """Run every controller of a study under its excitations.

    Writes into DIR (default out/<study stem>) one time-history file per controller
    (<name>.npz or .csv, SI), metrics.csv and the figures (PNG, display units), and prints
    a metrics table in the model's display units beside the study's reference values, or
    with --json {"runs": [{"controller", "metrics", "energy",
    "energy_balance_residual"}]} in SI.
    """
    from reatool.report.tables import metrics_table, write_metrics_csv, write_time_history
    from reatool.study import load_study, run_study

    study = load_study(args.study)
    runs = run_study(study)
    out = Path(args.out) if args.out else Path("out") / study.stem
    out.mkdir(parents=True, exist_ok=True)
    files = [write_time_history(out / r.name, r.result, study.plant, args.format)
             for r in runs]
    files.append(write_metrics_csv(out / "metrics.csv", study, runs))
    if not args.no_plots:
        from reatool.report.plots import plot_study

        files += plot_study(study, runs, out)
    if args.json:
        print(json.dumps(_clean({"runs": [r.metrics.as_json() for r in runs]})))
        return 0
    print(metrics_table(study, runs))
    print(f"\nwrote {len(files)} files into {out}/")
    return 0


cmd_run.configure = _run_configure
