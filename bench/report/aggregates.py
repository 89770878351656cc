"""The aggregate section: IQM, mean, median and optimality gap over every task at once, the probability of
improvement of every pair and performance profiles, on the two normalised scores (:mod:`bench.stats`)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench import stats as st
from bench.report.context import QUALITY_WORDS, Context
from bench.report.figures import pyplot, save_png
from bench.report.format import Table
from bench.results.aggregate import Row, unique
from bench.results.runs_csv import num
from planners.atomic import atomic_write

#: the normalised scores the aggregates are computed on
SCORES = {"coverage": "Coverage", "quality": "Quality score"}
#: thresholds of the performance profiles
TAUS = np.linspace(0.0, 1.0, 101)
AGG_SEED = 0


def _task(r: Row) -> str:
    return f"{r.test_map} ({r.uavs} UAVs)"


def _alg_key(r: Row) -> tuple[Any, ...]:
    return (r.planner, r.train_map, r.actions, r.reward, r.budget, r.variant)


def _alg_names(rows: list[Row]) -> dict[tuple[Any, ...], str]:
    """One name per planner configuration: its label, plus budget, train map or setting where they vary."""
    keys = unique(_alg_key(r) for r in rows)
    vary = len({(k[2], k[3]) for k in keys}) > 1
    names: dict[tuple[Any, ...], str] = {}
    for r in rows:
        k = _alg_key(r)
        same = [x for x in keys if x[0] == r.planner and x[5] == r.variant]
        name = r.label
        if len({x[4] for x in same}) > 1:
            name += " (default)" if r.budget is None else f" ({r.budget:,} {r.budget_unit})"
        if len({x[1] for x in same}) > 1:
            name += f" (trained on {r.train_map})"
        if vary:
            name += f" [{r.actions} actions, {r.reward}]"
        names[k] = name
    return names


def task_scores(rows: list[Row], score: str) -> dict[str, dict[str, list[float]]]:
    """Planner -> task -> the runs' values of one normalised score."""
    names = _alg_names(rows)
    out: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        vals = r.values.get(score)
        if vals:
            out.setdefault(names[_alg_key(r)], {})[_task(r)] = vals
    return out


@dataclass
class Aggregates:
    """The aggregate section: its table, its figures and their CSVs, and a line naming the leader."""

    table: Table
    figures: list[Path]
    csvs: list[Path]
    lead: list[str]


def _iv_text(iv: st.Interval) -> str:
    return "—" if math.isnan(iv.point) else f"{iv.point:.3f} [{iv.lo:.3f}, {iv.hi:.3f}]"


def aggregates(rows: list[Row], ctx: Context, out: Path) -> Aggregates:
    """IQM, mean, median, optimality gap (table), probability of improvement (heat map) and performance
    profiles (figure) of both normalised scores, with their CSVs."""
    per_score = {s: task_scores(rows, s) for s in SCORES}
    names = list(SCORES)
    header = ["Score", "Planner", "Tasks", "Runs", *st.AGGREGATES]
    csv_header = ["score", "planner", "n_tasks", "n_runs"]
    for a in st.AGGREGATES:
        key = a.lower().replace(" ", "_")
        csv_header += [key, f"{key}_ci95_lo", f"{key}_ci95_hi"]
    csv_header += ["reps", "seed"]
    md, cs = [], []
    results: dict[str, dict[str, dict[str, st.Interval]]] = {}
    for s in names:
        res = results[s] = st.aggregate_intervals(per_score[s], reps=st.REPS_AGGREGATE, seed=AGG_SEED)
        for alg, tasks in per_score[s].items():
            n_runs = sum(len(v) for v in tasks.values())
            md.append([SCORES[s], alg, str(len(tasks)), str(n_runs), *(_iv_text(res[alg][a]) for a in st.AGGREGATES)])
            crow: list[Any] = [s, alg, len(tasks), n_runs]
            for a in st.AGGREGATES:
                iv = res[alg][a]
                crow += [num(iv.point), num(iv.lo), num(iv.hi)]
            cs.append([*crow, st.REPS_AGGREGATE, AGG_SEED])
    task_names = unique(_task(r) for r in rows)
    caption = [f"Over every task ({', '.join(task_names)}) and run at once: point estimate [95% stratified-bootstrap "
               f"percentile interval, {st.REPS_AGGREGATE:,} replicates, the runs of each task resampled within the "
               "task]. IQM: mean of the middle 50% of all runs; mean and median: of the per-task means; "
               "optimality gap: 1 - mean(min(score, 1)), lower is better. Coverage: covered / coverable cells. "
               f"Quality score: {QUALITY_WORDS} Learners are trained on {', '.join(ctx.train_maps)}, which is "
               "one of their tasks here.", ctx.budget_line(), ctx.hardware_line()]
    table = Table("aggregate", "Aggregate scores over all tasks", caption, header, md, csv_header, cs)

    fig_dir = out / "figures"
    poi = {s: st.improvement_matrix(per_score[s], reps=st.REPS_PROFILE, seed=AGG_SEED) for s in names}
    profiles = {s: st.performance_profiles(per_score[s], TAUS, reps=st.REPS_PROFILE, seed=AGG_SEED) for s in names}
    csvs = [_write_poi_csv(poi, per_score, fig_dir / "aggregate_poi.csv"),
            _write_profiles_csv(profiles, fig_dir / "aggregate_profiles.csv")]
    figs = _aggregate_figures(poi, profiles, per_score, ctx, fig_dir)

    lead = []
    for s in names:
        ranked = sorted(results[s], key=lambda a: -results[s][a]["IQM"].point)
        best = results[s][ranked[0]]["IQM"].point if ranked else math.nan
        tied = [a for a in ranked if results[s][a]["IQM"].point == best]
        if len(tied) > 1:
            lead.append(f"- {SCORES[s]}: {len(tied)} planners share the highest IQM, {best:.3f}: {', '.join(tied)}.")
        elif len(ranked) >= 2:
            a, b = ranked[0], ranked[1]
            p = poi[s][a, b]
            clear = "its interval is above 0.5" if p.lo > 0.5 else "its interval includes 0.5: not a clear winner"
            lead.append(f"- {SCORES[s]}: highest IQM {a} ({_iv_text(results[s][a]['IQM'])}), then {b} "
                        f"({_iv_text(results[s][b]['IQM'])}); P({a} > {b}) = {_iv_text(p)}, {clear}.")
    return Aggregates(table, figs, csvs, lead)


def _write_poi_csv(poi: dict[str, dict[tuple[str, str], st.Interval]],
                   per_score: dict[str, dict[str, dict[str, list[float]]]], path: Path) -> Path:
    def write(fh: Any) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["score", "planner_x", "planner_y", "p_x_beats_y", "ci95_lo", "ci95_hi", "n_tasks", "reps",
                    "seed"])
        for s, mat in poi.items():
            for (x, y), iv in mat.items():
                common = len(set(per_score[s][x]) & set(per_score[s][y]))
                w.writerow([s, x, y, num(iv.point), num(iv.lo), num(iv.hi), common, st.REPS_PROFILE, AGG_SEED])

    return atomic_write(path, write)


def _write_profiles_csv(profiles: dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]],
                        path: Path) -> Path:
    def write(fh: Any) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["score", "planner", "tau", "fraction_above", "band_lo", "band_hi", "reps", "seed"])
        for s, per in profiles.items():
            for alg, (point, lo, hi) in per.items():
                for t, p, a, b in zip(TAUS, point, lo, hi, strict=True):
                    w.writerow([s, alg, f"{t:.2f}", num(p), num(a), num(b), st.REPS_PROFILE, AGG_SEED])

    return atomic_write(path, write)


def _aggregate_figures(poi: dict[str, dict[tuple[str, str], st.Interval]],
                       profiles: dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]],
                       per_score: dict[str, dict[str, dict[str, list[float]]]], ctx: Context,
                       fig_dir: Path) -> list[Path]:
    plt = pyplot()
    out = []
    n = max(len(per_score[s]) for s in per_score)
    side = max(4.5, 0.8 * n + 2.5)
    fig, axes = plt.subplots(1, len(poi), figsize=(side * len(poi) + 1, side), layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, (s, mat) in zip(axes, poi.items(), strict=True):
        algs = list(per_score[s])
        grid = np.array([[mat[x, y].point for y in algs] for x in algs])
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="RdBu")
        for i, x in enumerate(algs):
            for j, y in enumerate(algs):
                iv = mat[x, y]
                if i != j and not math.isnan(iv.point):
                    sure = iv.lo > 0.5 or iv.hi < 0.5
                    ax.text(j, i, f"{iv.point:.2f}\n[{iv.lo:.2f}, {iv.hi:.2f}]", ha="center", va="center",
                            fontsize=5.5, fontweight="bold" if sure else "normal",
                            color="white" if abs(iv.point - 0.5) > 0.35 else "black")
        ax.set_xticks(range(len(algs)), algs, rotation=45, ha="right", fontsize=7)
        ax.set_yticks(range(len(algs)), algs, fontsize=7)
        ax.set_xlabel("Y")
        ax.set_ylabel("X")
        ax.set_title(f"{SCORES[s]}: P(X > Y)", fontsize=9)
    fig.colorbar(im, ax=list(axes), shrink=0.6, label="probability of improvement")
    fig.suptitle(f"Probability that X beats Y on a task, averaged over tasks ({ctx.experiment}; "
                 f"[95% stratified bootstrap], bold: interval excludes 0.5)", fontsize=9)
    out.append(save_png(fig, fig_dir / "aggregate_poi.png"))

    fig, axes = plt.subplots(1, len(profiles), figsize=(6 * len(profiles), 5.4), sharey=True, layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, (s, per) in zip(axes, profiles.items(), strict=True):
        for alg, (point, lo, hi) in per.items():
            (line,) = ax.plot(TAUS, point, lw=1.3, label=alg)
            ax.fill_between(TAUS, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        ax.set_xlabel(f"{SCORES[s].lower()} threshold τ")
        ax.set_title(f"{SCORES[s]}: fraction of runs with score > τ", fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("fraction of runs (all tasks)")
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=7, ncol=min(5, n), loc="outside lower center")
    fig.suptitle(f"Performance profiles ({ctx.experiment}; bands: 95% stratified bootstrap)", fontsize=9)
    out.append(save_png(fig, fig_dir / "aggregate_profiles.png"))
    return out


def aggregate_markdown(agg: Aggregates, out: Path) -> list[str]:
    """REPORT.md's aggregate section: the table, the leader line, the two figures with their CSVs."""
    poi, prof = (f.relative_to(out).as_posix() for f in agg.figures)
    poi_csv, prof_csv = (f.relative_to(out).as_posix() for f in agg.csvs)
    return ["## Aggregate: every task at once", "",
            "Scores normalised per task (a test map with a UAV count) so that tasks can be pooled, and "
            "statistics recommended for few runs (Agarwal et al., NeurIPS 2021, *Deep RL at the Edge of the "
            "Statistical Precipice*; the definitions of its `rliable` library, reimplemented in `bench/stats.py` "
            "and tested against it), for learners and planners alike:", "",
            "- **coverage**: covered coverable cells / coverable cells, in [0, 1];",
            f"- **quality score**: {QUALITY_WORDS}",
            "- **IQM** (interquartile mean), **mean**, **median**, **optimality gap**, each with a 95% "
            "stratified-bootstrap interval (the runs of every task resampled within that task);",
            "- **probability of improvement** P(X > Y): the chance that a run of X beats a run of Y on a task "
            "(ties count half), averaged over tasks, with its interval (runs of X and Y resampled independently);",
            "- **performance profiles**: the fraction of all runs whose score is above each threshold, with "
            "bootstrap bands.", "",
            *agg.lead, "",
            agg.table.markdown(),
            f"Files: [{agg.table.name}.csv](tables/{agg.table.name}.csv), "
            f"[{agg.table.name}.md](tables/{agg.table.name}.md)", "",
            f"![aggregate_poi]({poi})", "",
            f"Probability of improvement of every pair, P(row > column); bold where the interval excludes 0.5. "
            f"Data: [{Path(poi_csv).name}]({poi_csv}).", "",
            f"![aggregate_profiles]({prof})", "",
            f"Performance profiles with 95% bands. Data: [{Path(prof_csv).name}]({prof_csv}).", ""]
