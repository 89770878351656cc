"""The planner benchmark's tables (``uavbench bench plan``, :mod:`bench.speed.plan`): the summaries over seeds and
their markdown. Intervals are the one Student t interval of every table (:func:`bench.stats.t_interval`)."""

from __future__ import annotations

import statistics
from typing import Any

from bench.optimum import best_bounds
from bench.stats import t_interval

MAIN_PLANNERS = ("ga", "moead", "boustrophedon", "darp", "greedy")
SCALING_PLANNERS = ("ga", "moead", "boustrophedon", "darp")
HUGE_MAPS = ("random", "rooms", "maze")
HUGE_SIDE = 256
LARGE_MAPS = ("random:64:64:1", "rooms:64:64:1", "maze:64:64:1")
LARGE_UAVS = 8


def render_large(recs: list[dict[str, Any]]) -> str:
    lines = ["| planner | " + " | ".join(f"{m}, {LARGE_UAVS} UAVs" for m in LARGE_MAPS) + " |",
             "|" + "---|" * (len(LARGE_MAPS) + 1)]
    greedy = {r["map"]: r["steps"] for r in recs if r["planner"] == "greedy"}
    for name in dict.fromkeys(r["planner"] for r in recs):
        cells = []
        for m in LARGE_MAPS:
            r = next((x for x in recs if x["planner"] == name and x["map"] == m), None)
            if r is None:
                cells.append("-")
                continue
            plan = (f"online, {r['decision_ms']:.0f} ms/step" if name == "greedy"
                    else f"{r['plan_s']:.2f} s ({r['plan_cpu_s']:.2f} CPU)")
            vs = f", greedy {greedy[m]}" if m in greedy and name != "greedy" else ""
            cells.append(f"{plan}; {r['steps']} steps{vs}; {r['makespan_ratio']:.2f} LB; cov {r['coverage']:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_huge(recs: list[dict[str, Any]]) -> str:
    """The huge table: one row per record, steps beside the lower bound and beside the best of ``greedy``
    and ``boustrophedon`` on the same map (its coverage when short of full; ``-`` where neither flew)."""
    best: dict[str, dict[str, Any]] = {}
    for r in recs:  # full coverage first, then fewer steps, then more covered
        key = (not r.get("full_coverage"), r.get("steps"), -r.get("coverage", 0))
        if "error" not in r and r["planner"] in ("greedy", "boustrophedon") and (
                r["map"] not in best or key < best[r["map"]]["key"]):
            best[r["map"]] = {"key": key, "text": f"{r['steps']}" + ("" if r["full_coverage"] else
                                                                      f" ({r['coverage']:.2%} covered)")}
    refs = {m: b["text"] for m, b in best.items()}
    lines = ["| planner | map | UAVs | plan s, wall (CPU) | load avg 1 min, before / after | process wall s | "
             "peak memory MB | steps | lower bound | makespan / LB | best of greedy, boustrophedon | coverage | "
             "UAV coll. | obstacle coll. | waits |", "|" + "---|" * 15]
    for r in recs:
        if "error" in r:
            lines.append(f"| {r['planner']} | {r['map']} | {r['n_uavs']} | {r['error']} |" + " |" * 11)
            continue
        plan = (f"online, {r['decision_ms']:.1f} ms/step" if r["plan_s"] == 0
                else f"{r['plan_s']:.1f} ({r['plan_cpu_s']:.1f})")
        ref = refs.get(r["map"])
        la = r.get("load_avg")
        load = "-" if not la else f"{la[0]:.1f} / {la[3]:.1f}"
        lines.append(f"| {r['planner']} | {r['map']} | {r['n_uavs']} | {plan} | {load} | {r['process_wall_s']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {r['steps']} | {r['lower_bound']} | {r['makespan_ratio']:.2f} | "
                     f"{'-' if ref is None else ref} | {r['coverage']:.4f} | "
                     f"{r['collisions_uav']} | {r['collisions_obstacle']} | {r['waits']} |")
    return "\n".join(lines)


def summarize_main(recs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    bounds = best_bounds()
    keys = sorted({(r["planner"], r["map"]) for r in recs}, key=lambda k: (MAIN_PLANNERS.index(k[0])
                                                                            if k[0] in MAIN_PLANNERS else 99, k[1]))
    for name, map_name in keys:
        rs = [r for r in recs if r["planner"] == name and r["map"] == map_name]
        mr, mr_ci = t_interval([r["makespan_ratio"] for r in rs])
        cov, cov_ci = t_interval([r["coverage"] for r in rs])
        row = {"planner": name, "map": map_name, "seeds": len(rs),
               "plan_s_median": statistics.median(r["plan_s"] for r in rs),
               "plan_s_max": max(r["plan_s"] for r in rs),
               "plan_cpu_s_median": statistics.median(r["plan_cpu_s"] for r in rs),
               "coverage_mean": cov, "coverage_min": min(r["coverage"] for r in rs),
               "makespan_ratio_mean": mr, "makespan_ratio_ci95": mr_ci,
               "makespan_ratio_min": min(r["makespan_ratio"] for r in rs),
               "makespan_ratio_max": max(r["makespan_ratio"] for r in rs),
               "steps": [r["steps"] for r in rs], "lower_bound": rs[0]["lower_bound"],
               "collisions_uav_max": max(r["collisions_uav"] for r in rs),
               "collisions_obstacle_mean": statistics.fmean(r["collisions_obstacle"] for r in rs),
               "n_evals_median": statistics.median(r["n_evals"] for r in rs),
               "decision_ms_median": statistics.median(r["decision_ms"] for r in rs)}
        exact = bounds.get((map_name, int(rs[0]["n_uavs"])))
        if exact is not None:  # the gap to the optimum where it is proven, to the best bound otherwise
            row["best_bound"], row["bound_is_optimum"] = int(exact["lower"]), bool(exact["optimal"])
            row["steps_over_bound_mean"] = statistics.fmean(r["steps"] / exact["lower"] for r in rs)
        if "hypervolume" in rs[0]:
            row["hypervolume_mean"], row["hypervolume_ci95"] = t_interval([r["hypervolume"] for r in rs])
            row["front_size_median"] = statistics.median(r["front_size"] for r in rs)
        rows.append(row)
    return rows


def summarize_scaling(recs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for name in dict.fromkeys(r["planner"] for r in recs):
        for size in sorted({r["size"] for r in recs}):
            for u in sorted({r["n_uavs"] for r in recs}):
                rs = [r for r in recs if r["planner"] == name and r["size"] == size and r["n_uavs"] == u]
                if rs:
                    rows.append({"planner": name, "size": size, "n_uavs": u, "seeds": len(rs),
                                 "plan_s_median": statistics.median(r["plan_s"] for r in rs),
                                 "plan_cpu_s_median": statistics.median(r["plan_cpu_s"] for r in rs),
                                 "coverage_min": min(r["coverage"] for r in rs),
                                 "makespan_ratio_mean": statistics.fmean(r["makespan_ratio"] for r in rs),
                                 "collisions_uav_max": max(r["collisions_uav"] for r in rs),
                                 "n_evals_median": statistics.median(r["n_evals"] for r in rs)})
    return rows


def render_main(rows: list[dict[str, Any]]) -> str:
    head = ("| planner | map | plan s, wall (CPU) | coverage (min) | makespan / LB, mean ± 95% CI [min, max] "
            "| steps (LB) | steps / best bound (mean) | UAV coll. (max) | obstacle coll. (mean) | fitness evals "
            "| hypervolume |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        hv = (f"{r['hypervolume_mean']:.3f} ± {r['hypervolume_ci95']:.3f}" if "hypervolume_mean" in r else "-")
        plan = (f"{r['plan_s_median']:.3f} ({r['plan_cpu_s_median']:.3f})" if r["planner"] != "greedy"
                else f"online, {r['decision_ms_median']:.1f} ms/step")
        lines.append(f"| {r['planner']} | {r['map']} | {plan} | {r['coverage_min']:.3f} | "
                     f"{r['makespan_ratio_mean']:.3f} ± {r['makespan_ratio_ci95']:.3f} "
                     f"[{r['makespan_ratio_min']:.3f}, {r['makespan_ratio_max']:.3f}] | "
                     f"{','.join(str(s) for s in r['steps'])} ({r['lower_bound']}) | {_vs_bound(r)} | "
                     f"{r['collisions_uav_max']} | "
                     f"{r['collisions_obstacle_mean']:.1f} | {int(r['n_evals_median'])} | {hv} |")
    return "\n".join(lines)


def _vs_bound(r: dict[str, Any]) -> str:
    if "best_bound" not in r:
        return "-"
    what = "optimum" if r["bound_is_optimum"] else "bound"
    return f"{r['steps_over_bound_mean']:.3f} ({what} {r['best_bound']})"


def render_scaling(rows: list[dict[str, Any]]) -> str:
    sizes = sorted({r["size"] for r in rows})
    uavs = sorted({r["n_uavs"] for r in rows})
    cols = [(s, u) for s in sizes for u in uavs]
    lines = ["| planner | " + " | ".join(f"{s}x{s}, {u} UAVs" for s, u in cols) + " |",
             "|" + "---|" * (len(cols) + 1)]
    for name in dict.fromkeys(r["planner"] for r in rows):
        cells = []
        for s, u in cols:
            r = next((x for x in rows if x["planner"] == name and x["size"] == s and x["n_uavs"] == u), None)
            cells.append("-" if r is None else f"{r['plan_s_median']:.2f} s ({r['plan_cpu_s_median']:.2f} CPU; "
                         f"{r['makespan_ratio_mean']:.2f} LB, cov {r['coverage_min']:.2f})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
