"""The trade-off a user chooses on: every planner's quality score against its decision time and its training or
planning time (``figures/quality_vs_time.{png,csv}``).

One point per planner row of the report (its label, budget and setting): the quality score of every run on
every test map pooled (mean and 95% Student-t interval), the mean time of one joint decision, and the one-off
time: a learner's training (once, on its train map; a loaded model's is the one its learning curve recorded)
or a planner's planning time, summed with its fit, averaged over the test maps.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from bench.report.context import Context
from bench.results.aggregate import Row, mean_ci
from planners.atomic import write_text

#: the CSV's columns
COLUMNS = ["label", "planner", "learns", "budget", "maps", "n_runs", "quality_mean", "quality_ci95",
           "decision_ms", "one_off_s"]


def tradeoff_points(rows: list[Row], vary_setting: bool = False) -> list[dict[str, Any]]:
    """One point per planner row (label, budget, setting): pooled quality, decision ms, one-off seconds; with
    ``vary_setting`` the label names the setting (UAVs, actions, reward), as the tables' rows do."""
    from bench.report.tables import setting_label

    groups: dict[tuple[Any, ...], list[Row]] = {}
    for r in rows:
        groups.setdefault((r.label, r.budget, r.setting), []).append(r)
    out = []
    for (label, budget, _setting), rs in groups.items():
        quality = [q for r in rs for q in r.values.get("quality", [])]
        if not quality:
            continue
        q, q_ci = mean_ci(quality)
        dec = [d for r in rs for d in r.values.get("decision_ms", [])]
        if rs[0].learns:  # trained once: the train map's row holds its training time
            trained = [r for r in rs if r.test_map == r.train_map] or rs
            once = [f for r in trained for f in r.values.get("fit_s", [])]
        else:
            once = [p + f for r in rs for p, f in zip(r.values.get("plan_s", []), r.values.get("fit_s", []),
                                                      strict=False)]
        out.append({"label": label + setting_label(rs[0], vary_setting), "planner": rs[0].planner,
                    "learns": rs[0].learns, "budget": "" if budget is None else budget,
                    "maps": " ".join(r.test_map for r in rs),
                    "n_runs": len(quality), "quality_mean": q, "quality_ci95": 0.0 if math.isnan(q_ci) else q_ci,
                    "decision_ms": sum(dec) / len(dec) if dec else 0.0,
                    "one_off_s": sum(once) / len(once) if once else 0.0})
    return out


def write_tradeoff(rows: list[Row], ctx: Context, fig_dir: Path) -> list[Path]:
    """``quality_vs_time.png`` and its ``quality_vs_time.csv`` under ``fig_dir`` (nothing without points)."""
    from bench.report.figures import pyplot, save_png

    pts = tradeoff_points(rows, ctx.vary_setting)
    if not pts:
        return []
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    for p in pts:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in p.items()})
    csv_path = write_text(fig_dir / "quality_vs_time.csv", buf.getvalue())
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), sharey=True)
    for k, (key, title) in enumerate((("decision_ms", "time per joint decision (ms, log)"),
                                      ("one_off_s", "training or planning time (s, log; 0 at 1e-4)"))):
        ax = axes[k]
        for p in pts:
            ax.errorbar([max(p[key], 1e-4)], [p["quality_mean"]], yerr=p["quality_ci95"], capsize=2,
                        fmt="o" if p["learns"] else "s", label=p["label"])
        ax.set_xscale("log")
        ax.set_xlabel(title)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("quality score (1 = the lower bound; higher is better)")
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=7, ncol=3, loc="lower center")
    fig.suptitle(f"Quality against compute ({ctx.experiment}; every test map pooled, mean ± 95% CI; "
                 "circles learn, squares plan)")
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    return [save_png(fig, fig_dir / "quality_vs_time.png"), csv_path]
