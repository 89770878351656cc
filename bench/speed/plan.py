"""``uavbench bench plan``: plan time and plan quality of the offline tour planners.

Two tables, each a product of axes with one record per cell (rendering is a separate step):

1. **main**: planners (``ga``, ``moead``, ``boustrophedon``, and ``greedy`` as the online reference) x
   maps E1-E3 x seeds, 3 UAVs, 4 actions, the maps' start cells. Per record: plan time (the median of
   ``--repeats`` fresh planners, each planning once; the plans are identical by seeding), coverage,
   makespan ratio (full-coverage step / lower bound), UAV and obstacle collisions, energy, fitness
   evaluations, hypervolume (``moead``). Summaries give the mean and a 95% confidence interval (Student t)
   over seeds, plan time as the median over seeds.
2. **scaling**: plan time of each planner on random connected maps of 12x12, 18x18 and 24x24
   (:func:`envs.maps.random_map`, seeded) with 3, 5 and 8 UAVs, median over seeds.
3. **large** (``--large``): 64x64 generated maps (``random``, ``rooms``, ``maze``, seed 1) with 8
   UAVs, one seed: plan time and steps of each planner beside ``greedy``'s (an online planner: its
   episode takes about a minute there).
4. **huge** (``--huge``): 256x256 generated maps (seed 1, ``--huge-uavs`` start cells, 16 by
   default) or Moving AI ``.map`` files (``--huge-maps``); every planner in a fresh process, so each record
   has the peak resident memory of its own process (``resource.getrusage``) beside plan time, process wall
   time, steps and the lower bound; ``--huge-set PLANNER:KEY=VALUE`` sets a planner's settings (e.g. fewer
   generations) and ``--huge-timeout`` stops a cell that runs past it (recorded as stopped).

Every flown plan is executed in the shared simulator by :func:`bench.evaluate.evaluate`, so the metrics are
the ones every planner gets. The machine (CPU count, load average before and after) is printed with the
tables because timings on a shared machine are noisy.

    uavbench bench plan                  # both tables, markdown
    uavbench bench plan --json           # one JSON record per line, then the summaries
    uavbench bench plan --quick          # 2 seeds, 1 repeat, sizes 12/24, UAVs 3/8
    uavbench bench plan --large --skip main --skip scaling   # the 64x64 table only
    uavbench bench plan --huge --skip main --skip scaling    # the 256x256 table only (minutes)
    uavbench bench plan --huge --skip main --skip scaling --huge-uavs 100 --huge-timeout 600

The summaries and the markdown are in :mod:`bench.speed.plan_tables`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.cli.common import UsageError
from bench.evaluate import evaluate
from bench.speed.plan_tables import (
    HUGE_MAPS,
    HUGE_SIDE,
    LARGE_MAPS,
    LARGE_UAVS,
    MAIN_PLANNERS,
    SCALING_PLANNERS,
    render_huge,
    render_large,
    render_main,
    render_scaling,
    summarize_main,
    summarize_scaling,
)
from envs.config import MAX_UAVS, EnvConfig
from envs.maps import random_map
from planners import PLANNERS
from planners.atomic import write_text
from planners.provenance import machine_load

#: the speed and quality targets (plan time in seconds, makespan ratio)
TARGETS = {"ga": {"plan_s": 0.5}, "moead": {"plan_s": 5.0}, "makespan_ratio": 1.15}


def _timed_plan(planner: Any) -> tuple[float, float]:
    """Plan from the map's starts on a fresh planner: (wall seconds as the base class times it, CPU s)."""
    starts = planner.scenario.fixed_starts
    if starts is None:
        raise ValueError(f"map {planner.config.map}: the benchmark needs start cells (S) in the map")
    c0 = time.process_time()
    planner.plan(starts)
    return planner.timings.plan_s, time.process_time() - c0


def run_one(name: str, cfg: EnvConfig, seed: int, repeats: int, params: dict[str, Any] | None = None
            ) -> dict[str, Any]:
    """One record: ``repeats`` fresh planners with the same seed (and settings ``params``) each plan once
    (timed: wall and CPU, the median is kept); the first one's plan is then flown by :func:`evaluate`."""
    cls = PLANNERS[name]
    params = params or {}
    planner = cls(cfg, seed=seed, **params).fit()
    wall, cpu = [], []
    if cls.offline:
        for i in range(repeats):
            w, c = _timed_plan(planner if i == 0 else cls(cfg, seed=seed, **params).fit())
            wall.append(w)
            cpu.append(c)
    res = evaluate(planner, episodes=1, seed=seed)  # flies the plan made above (plans are cached)
    m = res.episodes[0]
    rec: dict[str, Any] = {
        "planner": name, "map": cfg.map if ":" in cfg.map else Path(cfg.map).stem, "n_uavs": cfg.n_uavs,
        "actions": cfg.actions, "seed": seed,
        "plan_s": statistics.median(wall) if wall else 0.0, "plan_cpu_s": statistics.median(cpu) if cpu else 0.0,
        "plan_s_all": [round(t, 4) for t in wall],
        "decision_ms": res.decision_ms, "coverage": m.coverage, "full_coverage": m.full_coverage,
        "steps": m.steps, "lower_bound": m.lower_bound, "makespan_ratio": m.makespan_ratio,
        "collisions_uav": m.collisions_uav, "collisions_obstacle": m.collisions_obstacle, "waits": m.waits,
        "energy": m.energy,
        "n_evals": res.info.get("n_evals", 0),
    }
    for k in ("hypervolume", "front_size", "generations", "population"):
        if k in res.info:
            rec[k] = res.info[k]
    return rec


def main_table(seeds: int, repeats: int, planners: tuple[str, ...], emit: Any) -> list[dict[str, Any]]:
    out = []
    for name in planners:
        for map_name in ("E1", "E2", "E3"):
            for seed in range(seeds):
                rec = run_one(name, EnvConfig(map=map_name, n_uavs=3, actions=4), seed, repeats)
                emit({"table": "main", **rec})
                out.append(rec)
    return out


def scaling_table(seeds: int, sizes: tuple[int, ...], uavs: tuple[int, ...], planners: tuple[str, ...],
                  emit: Any) -> list[dict[str, Any]]:
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for size in sizes:
            p = Path(tmp) / f"random{size}x{size}.txt"
            p.write_text(random_map(size, size, seed=size).text)
            paths[size] = str(p)
        for name in planners:
            for size in sizes:
                for u in uavs:
                    for seed in range(seeds):
                        rec = run_one(name, EnvConfig(map=paths[size], n_uavs=u, actions=4), seed, 1)
                        rec["size"] = size
                        emit({"table": "scaling", **rec})
                        out.append(rec)
    return out


def large_table(planners: tuple[str, ...], emit: Any) -> list[dict[str, Any]]:
    out = []
    for name in planners:
        for map_name in LARGE_MAPS:
            rec = run_one(name, EnvConfig(map=map_name, n_uavs=LARGE_UAVS, actions=4), 0, 1)
            emit({"table": "large", **rec})
            out.append(rec)
    return out


def huge_cell(name: str, ref: str, uavs: int, params: dict[str, Any] | None = None, actions: int = 4
              ) -> dict[str, Any]:
    """One record of the huge table, measured in this process (run it in a fresh one: the peak resident
    memory ``ru_maxrss`` is the process's)."""
    import os
    import resource

    t0, load0 = time.perf_counter(), os.getloadavg()
    rec = run_one(name, EnvConfig(map=ref, n_uavs=uavs, actions=actions), 0, 1, params)
    rec["process_wall_s"] = round(time.perf_counter() - t0, 2)
    rec["load_avg"] = [round(x, 2) for x in (*load0, *os.getloadavg())]  # 1/5/15 min, before then after
    rec["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)  # KB on Linux
    rec["map"] = Path(ref.rpartition(":")[2]).stem
    if params:
        rec["settings"] = params
    return rec


def _huge_maps(maps: tuple[str, ...], uavs: int, tmp: str) -> list[tuple[str, str]]:
    """(label, map file) of each huge map: a generator name is written as a 256x256 text map, a Moving AI
    ``.map`` file as text, each with ``uavs`` start cells on its first free cells."""
    from envs.maps import GENERATORS, movingai_map, read_regular_file

    out = []
    for kind in maps:
        if kind in GENERATORS:
            path = Path(tmp) / f"{kind}{HUGE_SIDE}_s1.txt"
            path.write_text(GENERATORS[kind](HUGE_SIDE, HUGE_SIDE, 1, n_starts=uavs).to_text())
            out.append((path.stem, str(path)))
        else:
            path = Path(tmp) / f"{Path(kind).stem}.txt"
            path.write_text(_first_free_starts(movingai_map(read_regular_file(kind, 1 << 26, "map file"), kind,
                                                            starts="random"), uavs))
            out.append((path.stem, str(path)))
    return out


def _first_free_starts(grid: Any, k: int) -> str:
    """``grid`` as map text with ``k`` start cells on its first free cells in row-major order (as the
    generated maps place theirs)."""
    rows = [list(r) for r in grid.to_text().splitlines()]
    left = k
    for row in rows:
        for c, ch in enumerate(row):
            if left and ch == ".":
                row[c], left = "S", left - 1
    return "\n".join("".join(r) for r in rows) + "\n"


def _huge_run(name: str, ref: str, uavs: int, params: dict[str, Any], timeout: float, actions: int = 4
              ) -> dict[str, Any]:
    """One huge cell in a fresh process, stopped after ``timeout`` seconds (0: never)."""
    import subprocess

    cmd = [sys.executable, "-m", "bench.speed.plan", "--cell", name, ref, str(uavs), f"--actions={actions}"]
    cmd += [f"--set={k}={json.dumps(v)}" for k, v in params.items()]
    label = Path(ref.rpartition(":")[2]).stem
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=timeout or None)
    except subprocess.TimeoutExpired:
        return {"planner": name, "map": label, "n_uavs": uavs, "error": f"stopped after {timeout:.0f} s",
                "timeout_s": timeout}
    if run.returncode != 0:
        why = (run.stderr.strip().splitlines() or ["no output"])[-1]
        return {"planner": name, "map": label, "n_uavs": uavs, "error": why}
    return dict(json.loads(run.stdout.strip().splitlines()[-1]))


def huge_table(planners: tuple[str, ...], maps: tuple[str, ...], uavs: int, emit: Any,
               settings: dict[str, dict[str, Any]] | None = None, timeout: float = 0, actions: int = 4
               ) -> list[dict[str, Any]]:
    """Each planner x 256x256 map in a fresh ``python -m bench.speed.plan --cell`` process (``settings``:
    planner -> its settings; ``timeout``: seconds a cell may take, 0 for no limit)."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for _label, ref in _huge_maps(maps, uavs, tmp):
            for name in planners:
                rec = _huge_run(name, ref, uavs, (settings or {}).get(name, {}), timeout, actions)
                emit({"table": "huge", **rec})
                out.append(rec)
    return out


def add_plan(ap: argparse.ArgumentParser) -> None:
    """The options of ``uavbench bench plan``."""
    ap.add_argument("--json", action="store_true", help="print one JSON record per line and the summaries")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per cell of the main table (default 5)")
    ap.add_argument("--repeats", type=int, default=3, help="timed plans per record, median (default 3)")
    ap.add_argument("--scaling-seeds", type=int, default=3, help="seeds per cell of the scaling table")
    ap.add_argument("--planners", default=",".join(MAIN_PLANNERS), help="comma-separated planner names")
    ap.add_argument("--skip", choices=("main", "scaling"), action="append", default=[], help="skip a table")
    ap.add_argument("--large", action="store_true", help="also the 64x64 table with 8 UAVs (greedy: minutes)")
    ap.add_argument("--huge", action="store_true",
                    help="also the 256x256 table (every planner in its own process, peak memory; minutes)")
    ap.add_argument("--huge-uavs", type=int, default=16,
                    help=f"UAVs of the huge table (default 16, at most {MAX_UAVS})")
    ap.add_argument("--huge-maps", default=",".join(HUGE_MAPS),
                    help="generators (256x256, seed 1) or Moving AI .map files of the huge table, comma-separated")
    ap.add_argument("--huge-set", action="append", default=[], metavar="PLANNER:KEY=VALUE",
                    help="a planner setting of the huge table (repeatable), e.g. ga:generations=10")
    ap.add_argument("--huge-actions", type=int, choices=(4, 5, 8), default=4,
                    help="action set of the huge table (default 4; 5 adds a hover)")
    ap.add_argument("--huge-timeout", type=float, default=0.0,
                    help="seconds each huge cell may take before it is stopped and recorded so (default 0: no limit)")
    ap.add_argument("--quick", action="store_true", help="2 seeds, 1 repeat, sizes 12/24 and UAVs 3/8")
    ap.add_argument("--out", help="also write all records and summaries to this JSON file")
    ap.set_defaults(func=cmd_plan)


def cmd_plan(a: argparse.Namespace) -> int:
    """Run the tables asked for; print them (markdown, or JSON lines with ``--json``)."""
    planners, huge_maps = _checked(a)
    seeds, repeats, sseeds = (2, 1, 2) if a.quick else (a.seeds, a.repeats, a.scaling_seeds)
    sizes, uavs = ((12, 24), (3, 8)) if a.quick else ((12, 18, 24), (3, 5, 8))

    def emit(rec: dict[str, Any]) -> None:
        if a.json:
            print(json.dumps(rec, sort_keys=True), flush=True)

    before = machine_load()
    t0 = time.perf_counter()
    main_recs = [] if "main" in a.skip else main_table(seeds, repeats, planners, emit)
    scal_recs = ([] if "scaling" in a.skip else
                 scaling_table(sseeds, sizes, uavs, tuple(p for p in planners if p in SCALING_PLANNERS), emit))
    large_recs = large_table(planners, emit) if a.large else []
    huge_recs = (huge_table(planners, huge_maps, a.huge_uavs, emit, _huge_settings(a.huge_set), a.huge_timeout,
                            a.huge_actions) if a.huge else [])
    after = machine_load()
    summary = {"machine_before": before, "load_avg_after": after["load_avg"],
               "wall_s": round(time.perf_counter() - t0, 1),
               "main": summarize_main(main_recs) if main_recs else [],
               "scaling": summarize_scaling(scal_recs) if scal_recs else [], "large": large_recs,
               "huge": huge_recs}
    if a.json:
        print(json.dumps({"table": "summary", **summary}, sort_keys=True))
    else:
        _print_tables(a, summary, after, (seeds, repeats, sseeds))
    if a.out:
        records = main_recs + scal_recs + large_recs + huge_recs
        write_text(a.out, json.dumps({"records": records, **summary}, indent=1, sort_keys=True) + "\n")
    return 0


def _checked(a: argparse.Namespace) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The planners and huge-table generators asked for; a one-line refusal of bad options."""
    from envs.maps import GENERATORS

    huge_maps = tuple(m for m in a.huge_maps.split(",") if m)
    if not 1 <= a.huge_uavs <= MAX_UAVS or any(m not in GENERATORS and not m.endswith(".map") for m in huge_maps):
        raise UsageError(f"--huge-uavs must be 1..{MAX_UAVS} and --huge-maps among {', '.join(GENERATORS)} or "
                         "Moving AI .map files")
    for m in huge_maps:
        if m not in GENERATORS and not Path(m).is_file():
            raise UsageError(f"--huge-maps: {m}: no such file")
    if a.huge_timeout < 0:
        raise UsageError("--huge-timeout must be >= 0")
    _huge_settings(a.huge_set)
    planners = tuple(p for p in a.planners.split(",") if p)
    for p in planners:
        if p not in PLANNERS:
            raise UsageError(f"unknown planner {p!r} (known: {', '.join(PLANNERS)})")
    if a.seeds < 1 or a.repeats < 1 or a.scaling_seeds < 1:
        raise UsageError("--seeds, --repeats and --scaling-seeds must be >= 1")
    return planners, huge_maps


def _huge_settings(items: list[str]) -> dict[str, dict[str, Any]]:
    """``--huge-set PLANNER:KEY=VALUE`` items as planner -> settings; a one-line refusal of a bad item."""
    from bench.cli.common import parse_settings

    out: dict[str, list[str]] = {}
    for item in items:
        name, sep, pair = item.partition(":")
        if not sep or name not in PLANNERS:
            raise UsageError(f"--huge-set {item!r}: expected PLANNER:KEY=VALUE with a known planner")
        out.setdefault(name, []).append(pair)
    return {name: parse_settings(pairs) for name, pairs in out.items()}


def _print_tables(a: argparse.Namespace, summary: dict[str, Any], after: dict[str, Any],
                  counts: tuple[int, int, int]) -> None:
    seeds, repeats, sseeds = counts
    before = summary["machine_before"]
    print(f"machine: {before['platform']}, {before['cores']} CPUs, python {before['python']}; load average "
          f"(1/5/15 min) before {before['load_avg']}, after {after['load_avg']}; "
          f"wall {summary['wall_s']} s")
    if summary["main"]:
        print(f"\nE1-E3, 3 UAVs, 4 actions, map starts; {seeds} seeds; plan time: median over seeds of the "
              f"median of {repeats} plans, wall (process CPU)\n")
        print(render_main(summary["main"]))
    if summary["scaling"]:
        print(f"\nScaling: plan time wall, median over {sseeds} seeds (CPU time; mean makespan/LB; "
              "min coverage), random maps (random_map(n, n, seed=n)), 4 actions\n")
        print(render_scaling(summary["scaling"]))
    if summary["large"]:
        print(f"\nLarge: 64x64 generated maps, {LARGE_UAVS} UAVs, 4 actions, seed 0; plan time wall (CPU)\n")
        print(render_large(summary["large"]))
    if summary["huge"]:
        print(f"\nHuge: {HUGE_SIDE}x{HUGE_SIDE} generated maps (seed 1), {a.huge_uavs} UAVs on the first free "
              f"cells, {a.huge_actions} actions, seed 0; each planner in a fresh process\n")
        print(render_huge(summary["huge"]))


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.speed.plan --cell PLANNER MAP UAVS``: one huge-table record, measured in this (fresh)
    process for :func:`run_huge` (the benchmark itself is ``uavbench bench plan``)."""
    ap = argparse.ArgumentParser(prog="python -m bench.speed.plan")
    ap.add_argument("--cell", nargs=3, metavar=("PLANNER", "MAP", "UAVS"), required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a planner setting")
    ap.add_argument("--actions", type=int, choices=(4, 5, 8), default=4)
    a = ap.parse_args(argv)
    try:
        from bench.cli.common import parse_settings

        params = parse_settings(a.set)
        print(json.dumps(huge_cell(a.cell[0], a.cell[1], int(a.cell[2]), params, a.actions), sort_keys=True))
    except (ValueError, UsageError) as e:
        print(f"planbench: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
