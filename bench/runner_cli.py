"""``uavbench run``, ``uavbench report`` and ``uavbench check`` (registered into :mod:`bench.cli`)."""

from __future__ import annotations

import argparse
import os
from typing import Any

from bench import cli


def cmd_run(args: argparse.Namespace) -> int:
    from bench.experiment import load_experiment
    from bench.runner import run_experiment

    exp = load_experiment(args.experiment)
    cli.check_out(args.out)
    big = exp.confirm_needed()
    if big and not args.yes:
        raise cli.UsageError(big)
    summary = run_experiment(exp, out=args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                             threads=args.threads)
    return 0 if summary.ok else 1


def cmd_report(args: argparse.Namespace) -> int:
    from bench.report import write_report

    cli.check_out(args.out)
    paths = write_report(args.experiment or "paper", out=args.out, records=args.records, stats=args.stats)
    for p in paths:
        print(f"wrote {p}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from bench.check import run_check

    return run_check(baseline=args.baseline, experiment=args.experiment, out=args.out, jobs=args.jobs,
                     write_baseline=args.write_baseline)


_jobs = cli.int_in(1, 256)
_threads = cli.int_in(1, 1024)


def add_run_args(parser: argparse.ArgumentParser, out_help: str) -> None:
    """The runner's options, shared by ``uavbench run`` and ``uavbench studies``."""
    parser.add_argument("--out", default="results", help=out_help)
    parser.add_argument("--jobs", type=_jobs, default=min(2, os.cpu_count() or 1), help="parallel workers")
    parser.add_argument("--threads", type=_threads, help="torch threads per worker (default: cores / jobs)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")


def register(sub: Any) -> None:
    r = sub.add_parser("run", help="run an experiment (resumable: finished cells are skipped)")
    r.add_argument("experiment", nargs="?", default="paper",
                   help="experiment file or built-in name (paper, quick; default paper)")
    add_run_args(r, "output folder (records in OUT/runs/NAME/records/)")
    r.add_argument("--yes", action="store_true", help="run an experiment above the size that asks first "
                   "(5,000 cells or 1e9 agent-steps of training)")
    r.set_defaults(func=cmd_run)

    p = sub.add_parser("report", help="tables, figures and REPORT.md from an experiment's records")
    p.add_argument("experiment", nargs="?", default="paper", help="experiment name (default paper)")
    p.add_argument("--out", default="results", help="folder holding records/ (writes tables/, figures/, REPORT.md)")
    p.add_argument("--records", help="read records from this folder (or a runs.csv) instead of "
                   "OUT/runs/NAME/records/ (without it and without records there: OUT/tables/runs.csv)")
    p.add_argument("--stats", choices=("t", "rliable"), default="t",
                   help="intervals of the per-task tables: Student t (default) or bootstrap percentile")
    p.set_defaults(func=cmd_report)

    c = sub.add_parser("check", help="run quick.toml and compare with a baseline (non-zero exit on regression)")
    c.add_argument("--baseline", required=True, help="baseline JSON (results/baseline/quick.json)")
    c.add_argument("--experiment", default="quick", help="experiment to run (default quick)")
    c.add_argument("--out", help="where the check's records go (default: a temporary folder)")
    c.add_argument("--jobs", type=_jobs, default=min(2, os.cpu_count() or 1))
    c.add_argument("--write-baseline", action="store_true",
                   help="write the baseline from this run instead of checking against it")
    c.set_defaults(func=cmd_check)


cli.EXTRA_COMMANDS.append(register)

import bench.export  # noqa: E402,F401 - registers ``uavbench export`` after the commands above
