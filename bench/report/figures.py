"""The report's figures: coverage per map, speed beside quality, makespan ratio and energy per map."""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

from bench.report.context import Context
from bench.report.tables import PAPER_TABLE3
from bench.results.aggregate import Row, mean_ci, unique
from planners.atomic import write_bytes


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figures(rows: list[Row], ctx: Context, fig_dir: Path) -> list[Path]:
    """coverage.png, time_vs_coverage.png and makespan_energy.png under ``fig_dir``."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    if not rows:
        return []
    labels = unique(r.label for r in rows)
    return [_coverage(rows, ctx, labels, fig_dir), _speed(rows, ctx, fig_dir), _makespan(rows, ctx, labels, fig_dir)]


def _bars(ax: Any, rows: list[Row], labels: list[str], maps: list[str], metric: str, scale: float) -> None:
    """One bar per planner label per map: the mean of ``metric`` x ``scale`` with its 95% CI."""
    width = 0.8 / max(1, len(labels))
    for i, lab in enumerate(labels):
        xs, ys, es = [], [], []
        for j, m in enumerate(maps):
            rs = [r for r in rows if r.label == lab and r.test_map == m]
            if rs:
                mean, ci = rs[0].stat(metric)
                xs.append(j + (i - (len(labels) - 1) / 2) * width)
                ys.append(scale * mean)
                es.append(0 if math.isnan(ci) else scale * ci)
        ax.bar(xs, ys, width, yerr=es, capsize=2, label=lab)


def _coverage(rows: list[Row], ctx: Context, labels: list[str], fig_dir: Path) -> Path:
    plt = pyplot()
    maps = ctx.test_maps
    # coverage per map, one bar per planner, 95% CI error bars
    fig, ax = plt.subplots(figsize=(min(12, max(6, 0.5 * len(maps) * max(1, len(labels)))), 5))
    _bars(ax, rows, labels, maps, "coverage", 100)
    for j, m in enumerate(maps):  # the paper's Table 3 values as markers
        for per in PAPER_TABLE3.values():
            if m in per:
                ax.plot([j - 0.4, j + 0.4], [per[m]] * 2, ls=":", lw=0.8, color="k")
    ax.set_xticks(range(len(maps)), maps)
    ax.set_ylabel("coverage % (mean ± 95% CI over seeds)")
    ax.set_ylim(0, 105)
    ax.set_title(f"Coverage per test map ({ctx.experiment}; dotted: paper Table 3 values)")
    ax.legend(fontsize=7, ncol=min(5, len(labels)), loc="upper center", bbox_to_anchor=(0.5, -0.08))
    fig.tight_layout()
    return save_png(fig, fig_dir / "coverage.png")


def _speed(rows: list[Row], ctx: Context, fig_dir: Path) -> Path:
    plt = pyplot()
    maps = ctx.test_maps
    # compute time against quality: decision time and one-off time (training or planning), log scale
    train_rows = [r for r in rows if r.test_map == (r.train_map or r.test_map) and (r.learns or "E1" in maps
                                                                                        and r.test_map == "E1")]
    train_rows = train_rows or rows
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    pts: dict[int, list[float]] = {0: [], 1: []}
    for r in train_rows:
        cov, cov_ci = r.stat("coverage")
        dec, dec_ci = r.stat("decision_ms")
        once = [p + f for p, f in zip(r.values.get("plan_s", []), r.values.get("fit_s", []), strict=False)]
        one, one_ci = mean_ci(once)
        tag = r.label + ("" if r.learns else f" ({r.test_map})")
        for k, (x, x_ci) in enumerate(((dec, dec_ci), (one, one_ci))):
            x = max(x, 1e-4)  # zero (nothing to train or plan) is drawn at 1e-4
            lo = 0 if math.isnan(x_ci) else min(x_ci, 0.9 * x)  # keep the error bar on the log axis
            hi = 0 if math.isnan(x_ci) else x_ci
            axes[k].errorbar([x], [100 * cov], yerr=0 if math.isnan(cov_ci) else 100 * cov_ci,
                             xerr=[[lo], [hi]], fmt="o", capsize=2, label=tag)
            pts[k].append(x)
    for k, label in enumerate(("time per joint decision (ms, log)", "training or planning time (s, log; 0 at 1e-4)")):
        axes[k].set_xscale("log")
        axes[k].set_xlim(min(pts[k]) / 5, max(pts[k]) * 5)
        axes[k].set_xlabel(label)
    for ax in axes:
        ax.set_ylabel("coverage %")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("Speed beside quality (on the train map; mean ± 95% CI over seeds)")
    fig.tight_layout()
    return save_png(fig, fig_dir / "time_vs_coverage.png")


def _makespan(rows: list[Row], ctx: Context, labels: list[str], fig_dir: Path) -> Path:
    plt = pyplot()
    maps = ctx.test_maps
    # makespan ratio and energy per map
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, metric, title in ((axes[0], "makespan_ratio", "makespan ratio (lower is better)"),
                              (axes[1], "energy", "energy per episode (lower is better)")):
        _bars(ax, rows, labels, maps, metric, 1)
        ax.set_xticks(range(len(maps)), maps)
        ax.set_title(title)
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=7, ncol=min(5, len(labels)), loc="lower center")
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return save_png(fig, fig_dir / "makespan_energy.png")


def save_png(fig: Any, path: Path) -> Path:
    """Write a matplotlib figure as a PNG (110 dpi), atomically, and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return write_bytes(path, buf.getvalue())


