"""``uavbench check``: run a small experiment (``quick.toml``) and compare it with a stored baseline.

For every planner x (train ->) test map of the baseline, each quality metric must stay inside its band:

    mean_baseline ± max(floor, 4 * sd_seeds * sqrt(2 / n))

``sd_seeds`` is the seed-to-seed standard deviation of the baseline run and ``n`` its number of seeds, so
the band is four standard deviations of the difference between two means of ``n`` seeds: a rerun that
draws other random numbers stays inside, a planner that got worse does not. ``floor`` keeps deterministic
planners (``sd = 0``) from failing on float noise. Timings are not checked (they depend on the machine).

A failure names the metric, the planner and the map, and the exit code is 1. ``--write-baseline`` runs the
experiment and writes the baseline instead.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

from bench.experiment import load_experiment
from bench.report import Row, aggregate
from bench.runner import git_commit, load_records, machine, package_versions, records_path, run_experiment

#: checked metrics and the smallest half-width of their band (absolute, in the metric's unit)
FLOORS: dict[str, float] = {"coverage": 0.01, "full_coverage_rate": 0.05, "steps": 1.0, "makespan_ratio": 0.02,
                            "collisions_obstacle": 0.5, "collisions_uav": 0.5, "nfz_entries": 0.5, "energy": 2.0}
Z = 4.0


def _row_key(r: Row | dict[str, Any]) -> tuple[Any, ...]:
    get = (lambda k: getattr(r, k)) if isinstance(r, Row) else r.get
    return (get("planner"), get("train_map"), get("test_map"), get("uavs"), get("actions"), get("reward"),
            get("budget"))


def band(values: list[float], floor: float) -> tuple[float, float, float, float]:
    """(mean, sd, lo, hi) of the band for one metric from its per-seed values."""
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    half = max(floor, Z * sd * math.sqrt(2 / n))
    return mean, sd, mean - half, mean + half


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
                      "seeds": sorted(r.seeds), "metrics": metrics})
    return {"experiment": experiment, "source": source, "rule": f"mean ± max(floor, {Z:g} * sd * sqrt(2/n))",
            "floors": FLOORS, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "git": git_commit(), "machine": machine(), "packages": package_versions(), "cells": cells}


def compare(rows: list[Row], baseline: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Failures (one line each: metric, planner, map, value, band) and notes (cells not in the baseline)."""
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
        for metric, b in cell["metrics"].items():
            mean, _ = _mean(row.values.get(metric, []))
            if math.isnan(mean):
                failures.append(f"{metric} of {where}: not measured")
            elif not b["lo"] <= mean <= b["hi"]:
                side = "below" if mean < b["lo"] else "above"
                failures.append(f"{metric} of {where}: {mean:.4g} is {side} its band [{b['lo']:.4g}, {b['hi']:.4g}] "
                                f"(baseline {b['mean']:.4g}, seed sd {b['sd']:.3g})")
    for key, row in by_key.items():
        if key not in seen:
            notes.append(f"{row.planner} on {row.test_map}: not in the baseline (new planner or cell); "
                         "refresh it with --write-baseline")
    return failures, notes


def _mean(values: list[float]) -> tuple[float, int]:
    return (sum(values) / len(values), len(values)) if values else (math.nan, 0)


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
        baseline.write_text(json.dumps(make_baseline(rows, exp.name, exp.source), indent=1, sort_keys=True) + "\n")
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
    print(f"uavbench check {verdict}: {len(failures)} of {n_metrics} metric bands left, {len(base['cells'])} "
          f"cells of {exp.name} against {baseline} ({wall:.0f}s)", file=stream)
    return 1 if failures else 0
