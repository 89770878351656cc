"""``uavbench bench cluster``: an experiment on a Ray cluster of 1, 2, ... nodes of this machine, wall and CPU time.

Each node is a ``ray start`` of its own, in a folder of its own, with ``--cpus`` CPUs
(:class:`bench.run.local_cluster.LocalCluster`); the experiment runs from scratch on each cluster size through
``uavbench run --backend ray --address`` (:func:`bench.run.run_experiment`, ``--threads 1``), and the table
gives the run's wall time, the wall time per cell and the CPU time per cell (the groups' CPU seconds, summed
over groups, over the cells), and whether the records equal those of the first size (apart from timing and
host fields). On one machine the nodes share its cores: more nodes than cores measure the overhead only.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TIMED_METRICS = ("decision_ms", "plan_s", "fit_s")


def add_cluster(ap: argparse.ArgumentParser) -> None:
    """``uavbench bench cluster``'s options."""
    ap.add_argument("experiments", nargs="+", metavar="EXPERIMENT", help="experiment files or built-in names")
    ap.add_argument("--nodes", type=int, nargs="+", default=[1, 2], help="cluster sizes to run (default 1 2)")
    ap.add_argument("--cpus", type=int, default=1, help="CPUs of each node (default 1)")
    ap.add_argument("--out", help="keep the runs here (default: a temporary folder, removed)")
    ap.add_argument("--json", action="store_true", help="one JSON object per run instead of the table")
    ap.set_defaults(func=cmd_cluster)


def cmd_cluster(args: argparse.Namespace) -> int:
    from bench.cli.common import UsageError
    from bench.experiment import load_experiment

    if any(n < 1 or n > 16 for n in args.nodes) or not 1 <= args.cpus <= 64:
        raise UsageError("--nodes must be in 1..16 and --cpus in 1..64")
    exps = [load_experiment(e) for e in args.experiments]
    # a kill of this command still stops the nodes it started (the clusters close on the way out)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with tempfile.TemporaryDirectory(prefix="uavbench-cluster-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        rows = [measure(exp, n, args.cpus, out / f"{exp.name}-{n}nodes") for exp in exps for n in args.nodes]
    for exp in exps:  # the records of every size against the first's
        mine = [r for r in rows if r["experiment"] == exp.name]
        first = mine[0]["_records"]
        for r in mine:
            r["same_records"] = r.pop("_records") == first
    if args.json:
        for r in rows:
            print(json.dumps(r))
        return 0
    print(table(rows))
    return 0 if all(r["same_records"] and r["failed"] == 0 for r in rows) else 1


def measure(exp: Any, nodes: int, cpus: int, out: Path) -> dict[str, Any]:
    """Run ``exp`` from scratch on a fresh cluster of ``nodes`` nodes; its times and records."""
    from bench.results.store import load_records
    from bench.run import run_experiment
    from bench.run.local_cluster import LocalCluster

    with LocalCluster(out / "nodes", cpus=cpus) as cluster:
        cluster.start("head", head=True)
        for i in range(1, nodes):
            cluster.start(f"node{i}")
        with open(os.devnull, "w") as devnull:
            t0, c0 = time.perf_counter(), time.process_time()
            summary = run_experiment(exp, out=out / "run", jobs=nodes * cpus, backend="ray",
                                     address=cluster.address, threads=1, stream=devnull)
            wall, driver_cpu = time.perf_counter() - t0, time.process_time() - c0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None  # what else ran on the cores meanwhile
    recs = load_records(out / "run" / "runs" / exp.name / "records")
    groups: dict[str, float] = {}  # a group's CPU seconds, stated in each of its records
    for r in recs:
        groups[r.train_hash or r.config_hash] = r.manifest.group_cpu_s or 0.0
    cells = max(1, len(recs))
    print(f"{exp.name}: {nodes} node(s): {len(recs)} records in {wall:.1f} s", file=sys.stderr, flush=True)
    return {"experiment": exp.name, "nodes": nodes, "cpus": nodes * cpus, "cells": len(recs),
            "failed": len(summary.failed), "wall_s": round(wall, 2), "wall_s_per_cell": round(wall / cells, 3),
            "cpu_s_per_cell": round(sum(groups.values()) / cells, 3), "driver_cpu_s": round(driver_cpu, 2),
            "nodes_used": len({r.manifest.node for r in recs}), "load_1min": load,
            "_records": sorted(json.dumps(same_part(r.to_json()), sort_keys=True) for r in recs)}


def same_part(rec: dict[str, Any]) -> dict[str, Any]:
    """A record less what the clock, the machine, the backend and the output folder decide."""
    d = {k: v for k, v in rec.items() if k != "timings"}
    d["manifest"] = {k: rec["manifest"].get(k) for k in ("config_hash", "seed", "budget")}
    d["metrics"] = {k: v for k, v in rec.get("metrics", {}).items() if k not in TIMED_METRICS}
    curve = (rec.get("info") or {}).get("curve")
    if isinstance(curve, dict) and "wall_s" in curve:  # a training curve's clock
        d["info"] = {**rec["info"], "curve": {k: v for k, v in curve.items() if k != "wall_s"}}
    return d


def table(rows: list[dict[str, Any]]) -> str:
    """The runs as a Markdown table, with the speed-up of each size over the first of its experiment."""
    lines = ["| Experiment | Nodes | CPUs | Cells | Wall (s) | Speed-up | Wall / cell (s) | CPU / cell (s) | "
             "Driver CPU (s) | Load (1 min) | Same records |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    first: dict[str, float] = {}
    for r in rows:
        base = first.setdefault(r["experiment"], r["wall_s"])
        lines.append(f"| {r['experiment']} | {r['nodes']} | {r['cpus']} | {r['cells']} | {r['wall_s']:.1f} | "
                     f"{base / r['wall_s']:.2f} | {r['wall_s_per_cell']:.3f} | {r['cpu_s_per_cell']:.3f} | "
                     f"{r['driver_cpu_s']:.1f} | {'?' if r['load_1min'] is None else round(r['load_1min'], 1)} | "
                     f"{'yes' if r['same_records'] else 'NO'} |")
    return "\n".join(lines)
