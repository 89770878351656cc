"""``uavbench check``: run a small experiment (``quick.toml``) and compare it with a stored baseline.

For every planner x (train ->) test map of the baseline, each quality metric's 95% interval over the
seeds of this run must overlap the baseline's (intervals, not points):

    mean ± max(floor / 2, t_{0.975, n-1} * sd / sqrt(n))

for the baseline (its mean, seed-to-seed ``sd`` and ``n`` seeds) and for the run alike (Student t,
:func:`bench.stats.t_interval`). A rerun that draws other random numbers overlaps; a planner that got
worse (or better: the baseline is then out of date) lies wholly below or above. ``floor`` keeps
deterministic planners (``sd = 0``) from failing on float noise: two such intervals overlap while the
means differ by at most ``floor``. Timings are not checked (they depend on the machine).

A failure names the metric, the planner and the map with both intervals, and the exit code is 1.
``--write-baseline`` runs the experiment and writes the baseline instead.

``--speed F --speed-baseline B`` checks speed instead: the ratios of ``uavbench bench env|rl --out F`` against
``B`` (a warning line for a ratio that fell by more than the tolerance; :mod:`bench.speed.guard`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bench.experiment import load_experiment
from bench.experiment.model import ROW_FIELDS, run_key
from bench.results.aggregate import Row, aggregate
from bench.results.metrics import FLOORS  # the checked metrics: their smallest difference of means that fails
from bench.results.store import load_records, records_path
from bench.run import run_experiment
from bench.stats import t_half_width, t_interval
from planners.atomic import write_text
from planners.provenance import git_commit, machine, package_versions

RULE = "intervals overlap: mean ± max(floor / 2, t_{0.975, n-1} * sd / sqrt(n)), baseline and run alike"


def _row_key(r: Row | dict[str, Any]) -> tuple[Any, ...]:
    return run_key(r, ROW_FIELDS)  # a baseline cell written before variants were stated has none


def interval(mean: float, sd: float, n: int, floor: float) -> tuple[float, float]:
    """The check's 95% interval of a mean over ``n`` seeds: Student t, at least ``floor / 2`` wide each side."""
    half = floor / 2
    if n > 1:
        half = max(half, t_half_width(sd, n))
    return mean - half, mean + half


def band(values: list[float], floor: float) -> tuple[float, float, float, float]:
    """(mean, sd, lo, hi) for one metric from its per-seed values: ``lo``, ``hi`` bound its interval."""
    n = len(values)
    m, _ = t_interval(values)
    sd = float(np.std(values, ddof=1)) if n > 1 else 0.0
    lo, hi = interval(m, sd, n, floor)
    return m, sd, lo, hi


def make_baseline(rows: list[Row], experiment: str, source: str) -> dict[str, Any]:
    cells = []
    for r in rows:
        metrics = {}
        for m, floor in FLOORS.items():
            if r.values.get(m):
                mean, sd, lo, hi = band(r.values[m], floor)
                metrics[m] = {"mean": mean, "sd": sd, "lo": lo, "hi": hi}
        cells.append({"planner": r.planner, "label": r.label, "train_map": r.train_map, "test_map": r.test_map,
                      "uavs": r.uavs, "actions": r.actions, "reward": r.reward, "budget": r.budget,
                      "variant": r.variant, "seeds": sorted(r.seeds), "metrics": metrics})
    return {"experiment": experiment, "source": source, "rule": RULE,
            "floors": FLOORS, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "git": git_commit(), "machine": machine(), "packages": package_versions(), "cells": cells}


def compare(rows: list[Row], baseline: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Failures (one line each: metric, planner, map, both intervals) and notes (cells not in the baseline).

    The baseline's interval is rebuilt from its mean, sd and seeds, so baselines written under the older
    band rule (``mean ± max(floor, 4 sd sqrt(2/n))``) are read the same way."""
    floors = {**FLOORS, **baseline.get("floors", {})}
    by_key = {_row_key(r): r for r in rows}
    failures, notes = [], []
    seen = set()
    for cell in baseline["cells"]:
        key = _row_key(cell)
        seen.add(key)
        where = f"{cell['planner']} on {cell['test_map']}" + (
            f" (trained on {cell['train_map']})" if cell.get("train_map") else "")
        row = by_key.get(key)
        if row is None:
            failures.append(f"{where}: no result (the planner or the cell is missing from this run)")
            continue
        n_base = len(cell.get("seeds", [])) or 1
        for metric, b in cell["metrics"].items():
            floor = floors.get(metric, 0.0)
            values = row.values.get(metric, [])
            if not values:
                failures.append(f"{metric} of {where}: not measured")
                continue
            mean, sd, lo, hi = band(values, floor)
            b_lo, b_hi = interval(b["mean"], b["sd"], n_base, floor)
            if hi < b_lo or lo > b_hi:
                side = "below" if hi < b_lo else "above"
                failures.append(f"{metric} of {where}: {mean:.4g} [{lo:.4g}, {hi:.4g}] over {len(values)} seeds "
                                f"lies {side} the baseline's {b['mean']:.4g} [{b_lo:.4g}, {b_hi:.4g}] "
                                f"over {n_base} (95% t intervals, seed sd {sd:.3g} and {b['sd']:.3g})")
    for key, row in by_key.items():
        if key not in seen:
            notes.append(f"{row.planner} on {row.test_map}: not in the baseline (new planner or cell); "
                         "refresh it with --write-baseline")
    return failures, notes


def run_check(baseline: str | Path, experiment: str = "quick", out: str | Path | None = None, jobs: int = 1,
              write_baseline: bool = False, stream: TextIO | None = None) -> int:
    """Run ``experiment`` and compare it with ``baseline`` (or write it); return the exit code."""
    stream = stream or sys.stdout
    baseline = Path(baseline)
    if not write_baseline and not baseline.exists():
        raise ValueError(f"{baseline}: no such baseline (create it with `uavbench check --baseline {baseline} "
                         "--write-baseline`)")
    exp = load_experiment(experiment)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="uavbench-check-") as tmp:
        where = Path(out) if out else Path(tmp)
        summary = run_experiment(exp, out=where, jobs=jobs)
        records = load_records(records_path(where, exp.name))
    if not summary.ok:
        print(f"uavbench check: {len(summary.failed)} group(s) of {exp.name} failed to run", file=stream)
        return 1
    rows = aggregate(records)
    wall = time.perf_counter() - t0
    if write_baseline:
        baseline.parent.mkdir(parents=True, exist_ok=True)
        write_text(baseline, json.dumps(make_baseline(rows, exp.name, exp.source), indent=1, sort_keys=True) + "\n")
        print(f"uavbench check: wrote {baseline} from {len(records)} records of {exp.name} ({wall:.0f}s)",
              file=stream)
        return 0
    base = json.loads(baseline.read_text())
    failures, notes = compare(rows, base)
    for n in notes:
        print(f"note: {n}", file=stream)
    for f in failures:
        print(f"FAIL: {f}", file=stream)
    n_metrics = sum(len(c["metrics"]) for c in base["cells"])
    verdict = "FAILED" if failures else "passed"
    print(f"uavbench check {verdict}: {len(failures)} of {n_metrics} metric intervals apart, {len(base['cells'])} "
          f"cells of {exp.name} against {baseline} ({wall:.0f}s)", file=stream)
    return 1 if failures else 0


def cmd_check(args: argparse.Namespace) -> int:
    from bench.cli.common import UsageError

    if args.speed:
        from bench.speed.guard import run_speed_check

        if not args.speed_baseline:
            raise UsageError("uavbench check --speed needs --speed-baseline (results/baseline/speed.json)")
        if args.write_baseline:
            from bench.cli.common import check_out

            check_out(args.speed_baseline, "file", "--speed-baseline")
        try:
            return run_speed_check(args.speed, args.speed_baseline, args.speed_tolerance, args.strict,
                                   args.write_baseline)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if not args.baseline:
        raise UsageError("uavbench check needs --baseline (results/baseline/quick.json) or --speed")
    return run_check(baseline=args.baseline, experiment=args.experiment, out=args.out, jobs=args.jobs,
                     write_baseline=args.write_baseline)


def add_check(c: argparse.ArgumentParser) -> None:
    """``uavbench check``'s options (``c`` is its parser)."""
    from bench.cli.common import float_in, int_in

    c.add_argument("--baseline", help="baseline JSON (results/baseline/quick.json)")
    c.add_argument("--experiment", default="quick", help="experiment to run (default quick)")
    c.add_argument("--out", help="where the check's records go (default: a temporary folder)")
    c.add_argument("--jobs", type=int_in(1, 256), default=min(2, os.cpu_count() or 1))
    c.add_argument("--write-baseline", action="store_true",
                   help="write the baseline from this run (or, with --speed, from F) instead of checking against it")
    c.add_argument("--speed", metavar="F", help="check the speed ratios of F (`uavbench bench env|rl --out F`) instead")
    c.add_argument("--speed-baseline", metavar="B", help="the speed baseline (results/baseline/speed.json)")
    c.add_argument("--speed-tolerance", type=float_in(0, 1), default=None,
                   help="warn when a ratio fell by more than this fraction (default: the baseline's, 0.3)")
    c.add_argument("--strict", action="store_true", help="with --speed: exit 1 on a warning")
    c.set_defaults(func=cmd_check)
