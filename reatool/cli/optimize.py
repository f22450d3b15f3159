"""``reatool optimize STUDY [--out DIR] [--json]``.

Solve the study's ``[optimize]`` problem (see :mod:`reatool.optimization`): IPOPT with exact
gradients through the closed-loop runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from reatool.errors import InputError
from reatool.jsonsafe import json_safe
from reatool.optimization import optimize
from reatool.report.optimize_plots import history_csv, optimize_table, plot_convergence
from reatool.study import load_study

__all__ = ["configure", "run"]


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``reatool optimize``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """
    p.add_argument("study", help="study file (TOML) with an [optimize] table")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write optimize.json, history.csv and convergence.png into DIR")
    p.add_argument("--max-iterations", type=int, default=None, metavar="N",
                   help="IPOPT's iteration limit (overrides the table's max_iterations)")
    p.add_argument("--no-check", action="store_true",
                   help="skip the local sweep around the optimum")
    p.add_argument("--json", action="store_true",
                   help='print {"status", "start", "optimum", "constraints", "history", '
                   '"check", ...} (SI quantities, file-unit variables)')


def run(args: argparse.Namespace) -> int:
    """Design by optimisation: the study's [optimize] variables chosen by IPOPT.

    Exact gradients by AD through the whole closed-loop runs; peaks through smooth
    surrogates while optimising, limits on peaks on every sample, the exact values
    reported.  Prints the optimum beside the start, the constraints with their prices
    (dJ*/dlimit), the iteration count and a local check; exit 1 (one line) when the
    constraints cannot be met, or when the optimum's exact values do not meet them (after
    the outputs: the violation named).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the options of :func:`configure`).

    Returns
    -------
    int
        The exit status: 0, or 1 when the optimum does not meet the limits (bad input
        raises InputError, which the command line reports with status 2).
    """
    if args.max_iterations is not None and args.max_iterations < 1:
        raise InputError(f"expected a positive whole number, got {args.max_iterations}",
                         None, "--max-iterations")
    if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError("exists and is not a directory", args.out, "--out")
    study = load_study(args.study)
    res = optimize(study, max_iterations=args.max_iterations, check=not args.no_check)
    data = json_safe(res.as_json())
    status = 0
    if res.violations:
        more = f" (and {len(res.violations) - 1} more)" if len(res.violations) > 1 else ""
        print(f"reatool optimize: not feasible: {res.violations[0]}{more}", file=sys.stderr)
        status = 1
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "optimize.json").write_text(json.dumps(data, indent=1) + "\n")
        (out / "history.csv").write_text(history_csv(data))
        plot_convergence(data, out / "convergence.png")
    if args.json:
        print(json.dumps(data))
        return status
    print(optimize_table(data), end="")
    if args.out:
        print(f"\nwrote optimize.json, history.csv, convergence.png into {args.out}/")
    return status
