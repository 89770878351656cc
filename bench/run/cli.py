"""``uavbench run``: an experiment's unfinished cells, resumably (and the runner options ``studies run`` shares)."""

from __future__ import annotations

import argparse
import os

from bench.cli import common as cli

_jobs = cli.int_in(1, 256)
_threads = cli.int_in(1, 1024)


def cmd_run(args: argparse.Namespace) -> int:
    from bench.experiment import load_experiment
    from bench.run import run_experiment

    exp = load_experiment(args.experiment)
    cli.check_out(args.out)
    big = exp.confirm_needed()
    if big and not args.yes:
        raise cli.UsageError(big)
    summary = run_experiment(exp, out=args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                             threads=args.threads)
    return 0 if summary.ok else 1


def add_run_args(parser: argparse.ArgumentParser, out_help: str) -> None:
    """The runner's options, shared by ``uavbench run`` and ``uavbench studies``."""
    parser.add_argument("--out", default="results", help=out_help)
    parser.add_argument("--jobs", type=_jobs, default=min(2, os.cpu_count() or 1), help="parallel workers")
    parser.add_argument("--threads", type=_threads, help="torch threads per worker (default: cores / jobs)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")


def add_run(r: argparse.ArgumentParser) -> None:
    """``uavbench run``'s options (``r`` is its parser)."""
    r.add_argument("experiment", nargs="?", default="paper",
                   help="experiment file or built-in name (paper, quick; default paper)")
    add_run_args(r, "output folder (records in OUT/runs/NAME/records/)")
    r.add_argument("--yes", action="store_true", help="run an experiment above the size that asks first "
                   "(5,000 cells or 1e9 agent-steps of training)")
    r.set_defaults(func=cmd_run)
