"""``uavbench report``: tables, figures and REPORT.md from an experiment's records."""

from __future__ import annotations

import argparse

from bench.cli import common as cli


def cmd_report(args: argparse.Namespace) -> int:
    from bench.report import write_report

    cli.check_out(args.out)
    paths = write_report(args.experiment or "paper", out=args.out, records=args.records, stats=args.stats)
    for p in paths:
        print(f"wrote {p}")
    return 0


def add_report(p: argparse.ArgumentParser) -> None:
    """``uavbench report``'s options (``p`` is its parser)."""
    p.add_argument("experiment", nargs="?", default="paper", help="experiment name (default paper)")
    p.add_argument("--out", default="results", help="folder holding records/ (writes tables/, figures/, REPORT.md)")
    p.add_argument("--records", help="read records from this folder (or a runs.csv) instead of "
                   "OUT/runs/NAME/records/ (without it and without records there: OUT/tables/runs.csv)")
    p.add_argument("--stats", choices=("t", "rliable"), default="t",
                   help="intervals of the per-task tables: Student t (default) or bootstrap percentile")
    p.set_defaults(func=cmd_report)
