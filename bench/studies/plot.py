"""A figure of a study as a PNG (one panel per panel value, a line with a 95% CI band or bars) and its CSV."""

from __future__ import annotations

import csv
import math
import textwrap
from pathlib import Path
from typing import Any

from bench.report.figures import pyplot, save_png
from bench.results.runs_csv import num
from bench.studies.definitions import METRIC_LABELS, PERCENT, Fig
from bench.studies.points import Series, sortable
from planners.atomic import atomic_write


def write_csv(fig: Fig, rows: list[Series], path: Path) -> Path:
    """The figure's data: one row per point (mean, 95% CI half-width, seeds, budgets)."""
    def w(fh: Any) -> None:
        out = csv.writer(fh, lineterminator="\n")
        out.writerow(["figure", "paper", "panel", "series", "x", "metric", "mean", "ci95", "n_seeds", "seeds",
                      "budget"])
        for s in rows:
            for x, (mean, ci, seeds) in zip(s.xs, s.stats, strict=True):
                out.writerow([fig.stem, fig.paper, s.panel, s.name, x, fig.metric, num(mean), num(ci),
                              len(seeds), " ".join(map(str, seeds)), "; ".join(sorted(s.budgets))])

    return atomic_write(path, w)


def draw(fig: Fig, rows: list[Series], path: Path, provenance: str) -> Path:
    """The figure as a PNG, with ``provenance`` in small print at the foot."""
    plt = pyplot()
    panels = list(dict.fromkeys(s.panel for s in rows)) or [""]
    f, axes = plt.subplots(1, len(panels), figsize=(max(8.0, 4.8 * len(panels) + 1), 4.2), squeeze=False)
    names = list(dict.fromkeys(s.name for s in rows))
    colours = {n: f"C{i % 10}" for i, n in enumerate(names)}
    for ax, panel in zip(axes[0], panels, strict=True):
        here = [s for s in rows if s.panel == panel]
        if fig.kind == "bar":
            cats = list(dict.fromkeys(x for s in here for x in s.xs))
            cats.sort(key=sortable)
            width = 0.8 / max(1, len(here))
            for i, s in enumerate(here):
                xs = [cats.index(x) + (i - (len(here) - 1) / 2) * width for x in s.xs]
                ax.bar(xs, [m for m, _, _ in s.stats], width, color=colours[s.name], label=s.name,
                       yerr=[0 if math.isnan(c) else c for _, c, _ in s.stats], capsize=2)
            ax.set_xticks(range(len(cats)), [str(c) for c in cats])
        else:
            for s in here:
                xs = [float(x) for x in s.xs]
                ms = [m for m, _, _ in s.stats]
                cs = [0.0 if math.isnan(c) else c for _, c, _ in s.stats]
                ax.plot(xs, ms, "o-" if s.learns else "s--", color=colours[s.name], label=s.name, ms=4)
                lo = [max(m - c, m / 10) if fig.logy else m - c for m, c in zip(ms, cs, strict=True)]
                ax.fill_between(xs, lo,
                                [m + c for m, c in zip(ms, cs, strict=True)], color=colours[s.name], alpha=0.15)
            if fig.logx:
                ax.set_xscale("log")
            ticks = sorted({float(x) for s in here for x in s.xs})
            if len(ticks) <= 10:
                ax.set_xticks(ticks, [_tick(t) for t in ticks])
                ax.minorticks_off()
        if fig.metric in PERCENT:
            ax.set_ylim(0, 105)
        if fig.logy:
            ax.set_yscale("log")
        ax.set_xlabel(x_label(fig))
        ax.set_ylabel(METRIC_LABELS.get(fig.metric, fig.metric))
        if fig.panels:
            ax.set_title(f"{fig.panels.replace('_', ' ')} = {panel}", fontsize=9)
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    ncol = min(4, max(1, len(labels)))
    nrow = -(-len(labels) // ncol)
    bottom = 0.04 + 0.045 * nrow
    f.set_figheight(4.2 + 0.25 * nrow)
    f.legend(handles, labels, fontsize=7, loc="lower center", ncol=ncol, bbox_to_anchor=(0.5, 0.03))
    f.suptitle(textwrap.fill(f"{fig.paper}: {fig.title} (mean ± 95% CI over seeds)", 100), fontsize=10)
    f.text(0.01, 0.005, provenance, fontsize=6, va="bottom")
    f.tight_layout(rect=(0, bottom, 1, 0.95))
    return save_png(f, path)


def _tick(v: float) -> str:
    return f"{int(v):,}" if v == int(v) and abs(v) >= 1 else f"{v:g}"


def x_label(fig: Fig) -> str:
    """The x axis's words."""
    if fig.x.startswith("setting:"):
        return fig.x.split(":", 1)[1]
    return {"uavs": "UAVs", "budget": "training agent-steps", "train_steps": "training agent-steps",
            "actions": "action set", "test_map": "map",
            "map_cells": "map cells (H x W)"}.get(fig.x, fig.x)
