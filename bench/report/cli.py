"""``uavbench report``: tables, figures and REPORT.md from an experiment's records."""

from __future__ import annotations

import argparse

from bench.cli import common as cli


def cmd_report(args: argparse.Namespace) -> int:
    from bench.report import write_report
    from bench.report.bundle import bundle_maps, open_bundle

    cli.check_out(args.out)
    bundle = open_bundle(args.out) if args.experiment is None and args.records is None else None
    if bundle is not None:  # an unpacked bundle: its experiment file, maps and records, all of them
        with bundle_maps(bundle):
            paths = write_report(bundle.experiment, out=args.out, records=bundle.records, stats=args.stats,
                                 current=False)
    else:
        paths = write_report(args.experiment or "paper", out=args.out, records=args.records, stats=args.stats)
    for p in paths:
        print(f"wrote {p}")
    return 0


def add_report(p: argparse.ArgumentParser) -> None:
    """``uavbench report``'s options (``p`` is its parser)."""
    p.add_argument("experiment", nargs="?", help="experiment name (default paper; an unpacked bundle in --out: "
                   "its own)")
    p.add_argument("--out", default="results", help="folder holding records/ (writes tables/, figures/, REPORT.md); "
                   "an unpacked bundle (uavbench export --format bundle) rebuilds its tables")
    p.add_argument("--records", help="read records from this folder (or a runs.csv) instead of "
                   "OUT/runs/NAME/records/ (without it and without records there: OUT/tables/runs.csv)")
    p.add_argument("--stats", choices=("t", "rliable"), default="t",
                   help="intervals of the per-task tables: Student t (default) or bootstrap percentile")
    p.set_defaults(func=cmd_report)
