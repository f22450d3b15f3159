"""``reatool report OUTPUT_DIR [--json]``: a Markdown report of a run or sweep directory."""

from __future__ import annotations

import argparse
import json

from reatool.report.markdown import write_report

__all__ = ["configure", "run"]


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool report``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("output_dir", help="output directory of reatool run or reatool sweep")
    p.add_argument("--json", action="store_true", help='print {"report": PATH}')


def run(args: argparse.Namespace) -> int:
    """Write OUTPUT_DIR/report.md: the tables (display units) and figures of the run
    (metrics.csv) or sweep (sweep.json, results.csv) in OUTPUT_DIR.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the options of :func:`configure`).

    Returns
    -------
    int
        The exit status (0; bad input raises InputError, which the command line reports
        with status 2).
    """
    path = write_report(args.output_dir)
    if args.json:
        print(json.dumps({"report": str(path)}))
    else:
        print(f"wrote {path}")
    return 0
