"""``uavbench studies list|run|figures|maps`` and ``uavbench genmap`` (``python -m bench.studies`` too)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bench.cli import common as cli
from bench.experiment import ExperimentError
from bench.run.cli import add_run_args
from bench.studies.cost import RATES, RECIPE_SPEEDUP, estimate
from bench.studies.definitions import STUDIES, Study, StudyError
from bench.studies.maps import generate_map, write_maps
from bench.studies.markdown import write_study
from bench.studies.variants import combined, resolve_study


def _studies(names: Sequence[str]) -> list[Study]:
    return [resolve_study(n) for n in names] if names else list(STUDIES.values())


def cmd_studies(args: argparse.Namespace) -> int:
    try:
        return _cmd(args)
    except (StudyError, ExperimentError) as exc:
        raise cli.UsageError(str(exc)) from None


def _cmd(args: argparse.Namespace) -> int:
    if args.action == "maps":
        for p in write_maps():
            print(f"wrote {p}")
        return 0
    studies = _studies(args.studies)
    if args.action == "list":
        total = 0.0
        for s in studies:
            e = estimate(s)
            total += e["worker_s"]
            steps = ", ".join(f"{p} {e['trainings'][p]} x {e['agent_steps'][p] // e['trainings'][p]:,}"
                              for p in e["trainings"]) or "none"
            print(f"{s.name}\t{e['cells']} cells\ttrainings: {steps}\t~{e['worker_s'] / 60:.0f} worker-min of "
                  f"training\tfigures: {', '.join(f.stem for f in s.figures) or '-'}")
        print(f"total ~{total / 60:.0f} worker-min of training (~{total / 120:.0f} min with 2 jobs; evaluation "
              f"and non-learners not counted; rates {RATES} agent-steps/s, x{RECIPE_SPEEDUP} for the recipe's network)")
        return 0
    if args.action == "run":
        from bench.run import run_experiment

        runs = [combined(s) for s in studies]  # check every study before anything runs
        failed = 0
        for run in runs:
            res = run_experiment(run, out=args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                                 threads=args.threads)
            failed += len(res.failed)
        return 1 if failed else 0
    # figures
    explicit = bool(args.studies)
    for s in studies:
        try:
            paths = write_study(s, args.out)
        except StudyError as exc:
            if explicit:
                raise
            print(f"uavbench studies: skipping {s.name}: {exc}", file=sys.stderr)
            continue
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_genmap(args: argparse.Namespace) -> int:
    try:
        p = generate_map(args.size, args.seed, args.out, width=args.width, obstacles=args.obstacles, nfz=args.nfz,
                         starts=args.starts, kind=args.kind)
    except StudyError as exc:
        raise cli.UsageError(str(exc)) from None
    print(f"wrote {p}")
    return 0


def add_studies(s: argparse.ArgumentParser) -> None:
    """``uavbench studies``'s options (``s`` is its parser)."""
    s.add_argument("action", choices=("list", "run", "figures", "maps"))
    s.add_argument("studies", nargs="*", metavar="STUDY", help=f"study names (default all: {', '.join(STUDIES)})")
    add_run_args(s, "records in OUT/runs/STUDY/, figures in OUT/figures/")
    s.set_defaults(func=cmd_studies)


def add_genmap(g: argparse.ArgumentParser) -> None:
    """``uavbench genmap``'s options (``g`` is its parser)."""
    g.add_argument("--size", type=int, required=True, help="height (and width unless --width)")
    g.add_argument("--width", type=int, help="width (default: --size)")
    g.add_argument("--seed", type=int, required=True)
    g.add_argument("--kind", choices=("random", "maze"), default="random",
                   help="random obstacles (default) or a maze of one-cell corridors, like E3")
    g.add_argument("--obstacles", type=float, default=0.2, help="obstacle density (default 0.2; random only)")
    g.add_argument("--nfz", type=float, default=0.03, help="no-fly-zone density (default 0.03)")
    g.add_argument("--starts", type=int, default=8, help="start cells (default 8)")
    g.add_argument("--out", required=True, help="map file to write")
    g.set_defaults(func=cmd_genmap)

