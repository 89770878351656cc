"""``uavbench report``: records -> the paper's Tables 3, 4, 5, the table of everything, figures, REPORT.md.

Every number is the mean over seeds (each seed's value is itself the mean over its evaluation episodes)
with the half-width of a 95% Student-t confidence interval over seeds; every table states the budget and
the hardware the records were measured on. The paper's figures stand beside ours.

Outputs under ``OUT`` (default ``results/``)::

    tables/table3.{csv,md}    coverage on the test maps of planners trained on the train map (paper Table 3)
    tables/table4.{csv,md}    RL time per decision and training time (paper Table 4)
    tables/table5.{csv,md}    offline (GA, MOEA/D) planning time with coverage, makespan ratio, energy (Table 5)
    tables/planners.{csv,md}  every planner x map x metric
    figures/*.png             coverage, timings, quality against compute
    REPORT.md                 all of it, linked, with provenance
"""

from __future__ import annotations

import csv
import io
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.atomic import atomic_write, write_bytes, write_text
from bench.runner import load_records, records_path

#: the paper's numbers (../shared/paper/multi-uav-exploration.tex): Table 3 coverage % (trained on E1),
#: Table 4 (PPO, 3 UAVs, E1): execution time per decision and training time, Table 5 planning time
PAPER_TABLE3: dict[str, dict[str, float]] = {"a2c": {"E2": 97.9, "E3": 91.6}, "ppo": {"E2": 98.6, "E3": 95.1},
                                             "pg": {"E2": 91.0, "E3": 89.6}}
PAPER_TABLE4: dict[str, Any] = {"planner": "ppo", "decision_s": 0.001262, "training_min": 1020.0}
PAPER_TABLE5_S: dict[str, float] = {"moead": 367.4, "ga": 4.42}

#: metrics aggregated over seeds, in the order of the table of everything
METRICS = ("coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle", "collisions_uav",
           "nfz_entries", "revisits", "turns", "energy", "episode_return", "decision_ms", "plan_s", "fit_s")

# two-sided 95% Student-t quantiles t_{0.975, df}, df = 1..30 (beyond: normal 1.96)
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042)


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of the 95% t confidence interval (nan with fewer than 2 values)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    m = sum(values) / n
    if n < 2:
        return m, math.nan
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    t = _T975[n - 2] if n - 1 <= len(_T975) else 1.96
    return m, t * sd / math.sqrt(n)


# ---- aggregation --------------------------------------------------------------------------------------
@dataclass
class Row:
    """One planner on one (train ->) test map with one setting, aggregated over seeds."""

    planner: str
    label: str
    learns: bool
    offline: bool
    train_map: str | None
    test_map: str
    uavs: int
    actions: int
    reward: str
    budget: int | None
    budget_unit: str
    seeds: list[int] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)
    variant: str = ""  #: an experiment's second row of one planner (``[planners.NAME] planner = ...``)

    def stat(self, metric: str) -> tuple[float, float]:
        return mean_ci(self.values.get(metric, []))

    @property
    def n(self) -> int:
        return len(self.seeds)

    @property
    def setting(self) -> tuple[Any, ...]:
        return (self.uavs, self.actions, self.reward)

    def budget_text(self) -> str:
        text = "default" if self.budget is None else f"{self.budget:,} {self.budget_unit}"
        trained = self.values.get("trained_steps")
        if trained and (self.budget is None or max(trained) != self.budget):  # rollouts overshoot the budget
            lo, hi = int(min(trained)), int(max(trained))
            text += f" ({lo:,} trained)" if lo == hi else f" ({lo:,}-{hi:,} trained)"
        return text


def aggregate(records: list[dict[str, Any]]) -> list[Row]:
    """Group finished records by everything but the seed."""
    rows: dict[tuple[Any, ...], Row] = {}
    for r in records:
        if r.get("status") != "ok":
            continue
        c = r["cell"]
        key = (c["planner"], c.get("variant", ""), c["train_map"], c["test_map"], c["uavs"], c["actions"],
               c["reward"], c["budget"])
        row = rows.get(key)
        if row is None:
            row = rows[key] = Row(c["planner"], c["label"], c["learns"], c["offline"], c["train_map"], c["test_map"],
                                  c["uavs"], c["actions"], c["reward"], c["budget"], c["budget_unit"],
                                  variant=c.get("variant", ""))
        row.seeds.append(c["seed"])
        for m in METRICS:
            if m in r["metrics"]:
                row.values.setdefault(m, []).append(float(r["metrics"][m]))
        trained = r.get("info", {}).get("trained_steps")
        if isinstance(trained, int | float):
            row.values.setdefault("trained_steps", []).append(float(trained))
    return list(rows.values())


def _order(rows: list[Row], planner_order: Sequence[str]) -> list[Row]:
    rank = {p: i for i, p in enumerate(planner_order)}

    def key(r: Row) -> tuple[Any, ...]:
        kind = 0 if r.learns else (1 if r.offline else 2)
        return (kind, rank.get(r.planner, len(rank)), r.planner, r.variant, r.setting, r.budget or 0, r.train_map or "",
                r.test_map)

    return sorted(rows, key=key)


# ---- number formatting --------------------------------------------------------------------------------
def fmt(mean: float, ci: float, digits: int = 3, scale: float = 1.0, fixed: int | None = None) -> str:
    """``mean ± ci``: ``fixed`` decimals, or ``digits`` significant digits for the mean (ci to match)."""
    if math.isnan(mean):
        return "—"
    mean, ci = mean * scale, ci * scale
    if fixed is None:
        mag = math.floor(math.log10(abs(mean))) if mean else 0
        fixed = max(0, digits - 1 - mag)
    m = f"{mean:.{fixed}f}"
    return f"{m} ± n/a" if math.isnan(ci) else f"{m} ± {ci:.{fixed}f}"


def _paper(v: float | None, fixed: int | None = None) -> str:
    if v is None:
        return "—"
    return f"{v:.{fixed}f}" if fixed is not None else f"{v:g}"


def _num(v: float) -> str:
    return "" if math.isnan(v) else f"{v:.6g}"


# ---- the tables ---------------------------------------------------------------------------------------
@dataclass
class Table:
    """One table: markdown cells (``header``, ``rows``), CSV cells (``csv_header``, ``csv_rows``), a caption."""

    name: str
    title: str
    caption: list[str]
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str]
    csv_rows: list[list[Any]]

    def markdown(self) -> str:
        lines = [f"### {self.title}", ""] + [f"{c}  " for c in self.caption] + [""]
        if not self.rows:
            lines.append("_No records for this table yet._")
            return "\n".join(lines) + "\n"
        lines.append("| " + " | ".join(self.header) + " |")
        lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(self.header))) + "|")
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines) + "\n"

    def write(self, tables_dir: Path) -> list[Path]:
        md, cs = tables_dir / f"{self.name}.md", tables_dir / f"{self.name}.csv"
        write_text(md, self.markdown())

        def rows(fh: Any) -> None:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.csv_header)
            w.writerows(self.csv_rows)

        atomic_write(cs, rows)
        return [cs, md]


def _setting_label(r: Row, vary: bool) -> str:
    return f" [{r.uavs} UAVs, {r.actions} actions, {r.reward}]" if vary else ""


def table3(rows: list[Row], ctx: Context) -> Table:
    """Coverage (%) on the test maps other than the train map: learners trained there, others per map."""
    train = ctx.train_maps
    maps = [m for m in ctx.test_maps if m not in train] or list(ctx.test_maps)
    keyed: dict[tuple[Any, ...], dict[str, Row]] = {}
    for r in rows:
        if r.test_map in maps and (not r.learns or r.train_map in train[:1]):
            keyed.setdefault((r.planner, r.variant, r.setting, r.budget), {})[r.test_map] = r
    header = ["Planner", "Trained on", "Budget"]
    csv_header = ["planner", "label", "train_map", "uavs", "actions", "reward", "budget", "budget_unit", "n_seeds"]
    for m in maps:
        header += [f"{m} coverage % (ours)", f"{m} (paper)"]
        csv_header += [f"{m}_coverage_pct_mean", f"{m}_coverage_pct_ci95", f"{m}_paper"]
    header.append("Seeds")
    md, cs = [], []
    for (planner, _variant, _setting, _budget), per in keyed.items():
        first = next(iter(per.values()))
        line = [first.label + _setting_label(first, ctx.vary_setting), first.train_map or "— (plans per map)",
                first.budget_text()]
        crow: list[Any] = [planner, first.label, first.train_map or "", first.uavs, first.actions, first.reward,
                           "" if first.budget is None else first.budget, first.budget_unit, first.n]
        for m in maps:
            paper = PAPER_TABLE3.get(planner, {}).get(m)
            if m in per:
                mean, ci = per[m].stat("coverage")
                line += [fmt(mean, ci, scale=100, fixed=1), _paper(paper, 1)]
                crow += [_num(100 * mean), _num(100 * ci), "" if paper is None else paper]
            else:
                line += ["—", _paper(paper, 1)]
                crow += ["", "", "" if paper is None else paper]
        line.append(str(min(r.n for r in per.values())))
        md.append(line)
        cs.append(crow)
    caption = [f"Coverage of the test maps (mean ± 95% CI over seeds; each seed: mean of {ctx.episodes} "
               f"episodes). Learners are trained on {', '.join(train)} and transferred; the others plan or act on "
               f"each map directly. Paper: Table 3 (A3C, PPO, PG trained on E1; its A3C figures stand beside our A2C, "
               "the synchronous form of A3C).",
               ctx.budget_line(), ctx.hardware_line()]
    return Table("table3", "Table 3 — coverage on maps not trained on", caption, header, md, csv_header, cs)


def table4(rows: list[Row], ctx: Context) -> Table:
    """RL decision time and training time, on the train map (the paper: PPO, 3 UAVs, E1)."""
    header = ["Planner", "Budget", "Decision time (s) (ours)", "(paper)", "Training time (min) (ours)", "(paper)",
              "Training agent-steps/s", "Coverage % on train map", "Seeds"]
    csv_header = ["planner", "label", "train_map", "uavs", "actions", "reward", "budget", "n_seeds",
                  "decision_s_mean", "decision_s_ci95", "paper_decision_s", "training_min_mean",
                  "training_min_ci95", "paper_training_min", "train_steps_per_s_mean", "coverage_pct_mean",
                  "coverage_pct_ci95"]
    md, cs = [], []
    for r in rows:
        if not r.learns or r.test_map != r.train_map:
            continue
        dec, dec_ci = r.stat("decision_ms")
        fit, fit_ci = r.stat("fit_s")
        cov, cov_ci = r.stat("coverage")
        done = r.values.get("trained_steps") or [float(r.budget or 0)] * r.n
        sps = [n / f for n, f in zip(done, r.values.get("fit_s", []), strict=False) if n and f > 0]
        sps_m = sum(sps) / len(sps) if sps else math.nan
        is_paper = r.planner == PAPER_TABLE4["planner"]
        p_dec = PAPER_TABLE4["decision_s"] if is_paper else None
        p_fit = PAPER_TABLE4["training_min"] if is_paper else None
        md.append([r.label + _setting_label(r, ctx.vary_setting), r.budget_text(), fmt(dec, dec_ci, scale=1e-3),
                   _paper(p_dec), fmt(fit, fit_ci, scale=1 / 60), _paper(p_fit), _paper_num(sps_m),
                   fmt(cov, cov_ci, scale=100, fixed=1), str(r.n)])
        cs.append([r.planner, r.label, r.train_map, r.uavs, r.actions, r.reward,
                   "" if r.budget is None else r.budget, r.n, _num(dec / 1e3), _num(dec_ci / 1e3),
                   "" if p_dec is None else p_dec, _num(fit / 60), _num(fit_ci / 60), "" if p_fit is None else p_fit,
                   _num(sps_m), _num(100 * cov), _num(100 * cov_ci)])
    caption = ["Decision time: wall time of one joint decision of all UAVs during evaluation on the train map. "
               "Training time: wall time of `fit(budget)`. Mean ± 95% CI over seeds. "
               "Paper: Table 4 (PPO, 3 UAVs, 12x12 E1; its training budget is not stated beyond 1020 min).",
               ctx.budget_line(learners=True), ctx.hardware_line()]
    return Table("table4", "Table 4 — RL time per decision and training time", caption, header, md, csv_header, cs)


def table5(rows: list[Row], ctx: Context) -> Table:
    """Offline planners: planning time beside coverage, makespan ratio and energy (speed never alone)."""
    header = ["Planner", "Map", "Budget", "Planning time (s) (ours)", "(paper)", "Coverage %", "Makespan ratio",
              "Energy", "Seeds"]
    csv_header = ["planner", "label", "map", "uavs", "actions", "reward", "budget", "budget_unit", "n_seeds",
                  "plan_s_mean", "plan_s_ci95", "paper_plan_s", "coverage_pct_mean", "coverage_pct_ci95",
                  "makespan_ratio_mean", "makespan_ratio_ci95", "energy_mean", "energy_ci95"]
    md, cs = [], []
    for r in rows:
        if not r.offline:
            continue
        pl, pl_ci = r.stat("plan_s")
        pl_total = [p + f for p, f in zip(r.values.get("plan_s", []), r.values.get("fit_s", []), strict=False)]
        if pl == 0 and pl_total:  # planners that search in fit() and only fly in plan(): count fit as planning
            pl, pl_ci = mean_ci(pl_total)
        cov, cov_ci = r.stat("coverage")
        mk, mk_ci = r.stat("makespan_ratio")
        en, en_ci = r.stat("energy")
        paper = PAPER_TABLE5_S.get(r.planner) if r.test_map == "E1" else None
        md.append([r.label + _setting_label(r, ctx.vary_setting), r.test_map, r.budget_text(), fmt(pl, pl_ci),
                   _paper(paper), fmt(cov, cov_ci, scale=100, fixed=1), fmt(mk, mk_ci, fixed=3),
                   fmt(en, en_ci, fixed=1), str(r.n)])
        cs.append([r.planner, r.label, r.test_map, r.uavs, r.actions, r.reward, "" if r.budget is None else r.budget,
                   r.budget_unit, r.n, _num(pl), _num(pl_ci), "" if paper is None else paper, _num(100 * cov),
                   _num(100 * cov_ci), _num(mk), _num(mk_ci), _num(en), _num(en_ci)])
    caption = ["Planning time: wall time to compute all UAVs' tours for one start configuration (mean ± 95% CI "
               "over seeds), with the quality of the tours flown beside it. Makespan ratio: steps to full "
               "coverage / lower bound (censored at the step limit when coverage is not full). "
               "Paper: Table 5 (3 UAVs, E1).", ctx.budget_line(offline=True), ctx.hardware_line()]
    return Table("table5", "Table 5 — GA and MOEA/D planning time, with quality beside it", caption, header, md,
                 csv_header, cs)


#: (metric, column title, scale, fixed decimals or None for 3 significant digits)
_ALL_COLUMNS = (("coverage", "Coverage %", 100, 1), ("full_coverage_rate", "Full coverage %", 100, 0),
                ("steps", "Steps", 1, 1), ("makespan_ratio", "Makespan ratio", 1, 3),
                ("collisions_obstacle", "Obstacle collisions", 1, 2), ("collisions_uav", "UAV collisions", 1, 2),
                ("nfz_entries", "NFZ entries", 1, 2), ("energy", "Energy", 1, 1),
                ("decision_ms", "Decision (ms)", 1, None), ("plan_s", "Planning (s)", 1, None),
                ("fit_s", "Training/fit (s)", 1, 2))


def table_planners(rows: list[Row], ctx: Context) -> Table:
    header = ["Planner", "Trained on", "Map", "Budget"] + [t for _, t, _, _ in _ALL_COLUMNS] + ["Seeds"]
    csv_header = ["planner", "label", "train_map", "map", "uavs", "actions", "reward", "budget", "budget_unit",
                  "n_seeds"]
    for m, _, _, _ in _ALL_COLUMNS:
        csv_header += [f"{m}_mean", f"{m}_ci95"]
    md, cs = [], []
    for r in rows:
        line = [r.label + _setting_label(r, ctx.vary_setting), r.train_map or "—", r.test_map, r.budget_text()]
        crow: list[Any] = [r.planner, r.label, r.train_map or "", r.test_map, r.uavs, r.actions, r.reward,
                           "" if r.budget is None else r.budget, r.budget_unit, r.n]
        for m, _, scale, fixed in _ALL_COLUMNS:
            mean, ci = r.stat(m)
            line.append(fmt(mean, ci, scale=scale, fixed=fixed) if mean or fixed is not None else "0")
            crow += [_num(mean), _num(ci)]
        line.append(str(r.n))
        md.append(line)
        cs.append(crow)
    caption = ["Every planner x map x metric, mean ± 95% CI over seeds (each seed: mean of "
               f"{ctx.episodes} episodes). Collisions, NFZ entries and energy are per episode, summed over UAVs.",
               ctx.budget_line(), ctx.hardware_line()]
    return Table("planners", "All planners x maps x metrics", caption, header, md, csv_header, cs)


def _paper_num(v: float) -> str:
    return "—" if math.isnan(v) else f"{v:,.0f}"


# ---- context: provenance stated in every table --------------------------------------------------------
@dataclass
class Context:
    experiment: str
    records: list[dict[str, Any]]
    rows: list[Row]
    planner_order: list[str]
    declared: list[str]
    stale: int = 0

    @property
    def ok(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r.get("status") == "ok"]

    @property
    def train_maps(self) -> list[str]:
        return _unique(r.train_map for r in self.rows if r.learns and r.train_map) or ["E1"]

    @property
    def test_maps(self) -> list[str]:
        return _unique(r.test_map for r in self.rows)

    @property
    def episodes(self) -> str:
        return "/".join(str(e) for e in _unique(r["cell"]["episodes"] for r in self.ok)) or "?"

    @property
    def vary_setting(self) -> bool:
        return len({r.setting for r in self.rows}) > 1

    def budget_line(self, learners: bool = False, offline: bool = False) -> str:
        parts = []
        for r in self.rows:
            if (learners and not r.learns) or (offline and not r.offline):
                continue
            text = f"{r.label}: {r.budget_text()}"
            if text not in parts:
                parts.append(text)
        return "Budget: " + ("; ".join(parts) if parts else "—") + "."

    def hardware_line(self) -> str:
        machines = _unique(f"{m['cpu']} ({m['cores']} cores)" for m in (r["manifest"]["machine"] for r in self.ok))
        runs = _unique(f"{r['manifest'].get('backend', '?')}, {r['manifest'].get('jobs', '?')} jobs x "
                       f"{r['manifest'].get('threads', '?')} threads" for r in self.ok)
        torch = _unique(str(r["manifest"]["packages"].get("torch")) for r in self.ok)
        return (f"Hardware: {'; '.join(machines) or '?'}; run with {'; '.join(runs) or '?'}; CPU only "
                f"(torch {', '.join(torch)}).")


def _unique(items: Any) -> list[Any]:
    out: list[Any] = []
    for x in items:
        if x not in out:
            out.append(x)
    return out


# ---- figures ------------------------------------------------------------------------------------------
def figures(rows: list[Row], ctx: Context, fig_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    labels = _unique(r.label for r in rows)
    maps = ctx.test_maps
    if not rows:
        return out

    # coverage per map, one bar per planner, 95% CI error bars
    fig, ax = plt.subplots(figsize=(min(12, max(6, 0.5 * len(maps) * max(1, len(labels)))), 5))
    width = 0.8 / max(1, len(labels))
    for i, lab in enumerate(labels):
        xs, ys, es = [], [], []
        for j, m in enumerate(maps):
            rs = [r for r in rows if r.label == lab and r.test_map == m]
            if rs:
                mean, ci = rs[0].stat("coverage")
                xs.append(j + (i - (len(labels) - 1) / 2) * width)
                ys.append(100 * mean)
                es.append(0 if math.isnan(ci) else 100 * ci)
        ax.bar(xs, ys, width, yerr=es, capsize=2, label=lab)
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
    out.append(_save(fig, fig_dir / "coverage.png"))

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
    out.append(_save(fig, fig_dir / "time_vs_coverage.png"))

    # makespan ratio and energy per map
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, metric, title in ((axes[0], "makespan_ratio", "makespan ratio (lower is better)"),
                              (axes[1], "energy", "energy per episode (lower is better)")):
        for i, lab in enumerate(labels):
            xs, ys, es = [], [], []
            for j, m in enumerate(maps):
                rs = [r for r in rows if r.label == lab and r.test_map == m]
                if rs:
                    mean, ci = rs[0].stat(metric)
                    xs.append(j + (i - (len(labels) - 1) / 2) * width)
                    ys.append(mean)
                    es.append(0 if math.isnan(ci) else ci)
            ax.bar(xs, ys, width, yerr=es, capsize=2, label=lab)
        ax.set_xticks(range(len(maps)), maps)
        ax.set_title(title)
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=7, ncol=min(5, len(labels)), loc="lower center")
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    out.append(_save(fig, fig_dir / "makespan_energy.png"))
    return out


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return write_bytes(path, buf.getvalue())


# ---- REPORT.md ----------------------------------------------------------------------------------------
def _declared_planners(experiment: str) -> list[str]:
    """Planner names in the experiment file, in file order (without validating it)."""
    from bench.experiment import ExperimentError, resolve

    try:
        return list(tomllib.loads(resolve(experiment).read_text()).get("planners", {}))
    except (ExperimentError, OSError, tomllib.TOMLDecodeError):
        return []


def _current_hashes(experiment: str) -> set[str] | None:
    """Config hashes of the experiment file as it is now (None if it does not load): records of cells the
    file no longer has (an old budget, say) stay on disk for resuming but are left out of the report."""
    import contextlib
    import io

    from bench.experiment import load_experiment

    try:
        with contextlib.redirect_stderr(io.StringIO()):
            return {c.config_hash for c in load_experiment(experiment).cells()}
    except ValueError:
        return None


def _span(starts: list[str], ends: list[str]) -> str:
    """``, 11.9 min``: from the first record's start to the last one's end (a resumed run counts its pauses)."""
    from datetime import datetime

    try:
        fmt_ = "%Y-%m-%dT%H:%M:%SZ"
        minutes = (datetime.strptime(ends[-1], fmt_) - datetime.strptime(starts[0], fmt_)).total_seconds() / 60
    except (IndexError, ValueError):
        return ""
    return f", {minutes:.1f} min"


def report_markdown(ctx: Context, tables: list[Table], figs: list[Path], out: Path) -> str:
    ok = ctx.ok
    commits = _unique((r["manifest"]["git"].get("commit") or "?")[:10] + (" (dirty)" if r["manifest"]["git"].get(
        "dirty") else "") for r in ok)
    starts = sorted(r["manifest"].get("started", "") for r in ok)
    ends = sorted(r["manifest"].get("finished", "") for r in ok)
    seeds = sorted({r["cell"]["seed"] for r in ok})
    in_records = _unique(r["cell"]["planner"] for r in ctx.records)
    missing = [p for p in ctx.declared if p not in in_records]
    skipped = [r for r in ctx.records if r.get("status") == "skipped"]
    lines = [f"# uavbench report: `{ctx.experiment}`", "",
             "Generated by `uavbench report` from the run records in "
             f"`runs/{ctx.experiment}/records/` (one JSON file per planner x map x seed, each with its manifest; "
             "not committed, but every run is one row of [runs.csv](tables/runs.csv)). "
             "Nothing here is typed in: rerun `make bench` to regenerate it.", "",
             f"- Records: {len(ok)} finished runs ({len(skipped)} skipped), seeds {seeds}, "
             f"{ctx.episodes} evaluation episodes per seed.",
             f"- Measured between {starts[0] if starts else '?'} and {ends[-1] if ends else '?'} (UTC"
             f"{_span(starts, ends)}), git commit {', '.join(commits) or '?'}.",
             f"- {ctx.hardware_line()}",
             f"- {ctx.budget_line()}",
             "- Every number: mean ± half-width of the 95% Student-t confidence interval over seeds.", ""]
    if ctx.stale:
        lines += [f"- {ctx.stale} older record(s) of cells no longer in the experiment file were left out.", ""]
    if missing:
        lines += [f"- **Not in these records**: {', '.join(missing)} (declared in the experiment but not registered "
                  "when it ran, so skipped; rerun `make bench` once they are).", ""]
    for r in skipped:
        lines.append(f"- Skipped `{r['id']}`: {r.get('reason', '')}")
    if skipped:
        lines.append("")
    lines += ["## Tables", ""]
    for t in tables:
        lines += [t.markdown(), f"Files: [{t.name}.csv](tables/{t.name}.csv), [{t.name}.md](tables/{t.name}.md)",
                  ""]
    if figs:
        lines += ["## Figures", ""]
        for f in figs:
            rel = f.relative_to(out)
            lines += [f"![{f.stem}]({rel.as_posix()})", ""]
    lines += [STUDIES_BEGIN, studies_markdown(out), STUDIES_END, ""]
    lines += ["## Differences from the paper", "",
              "- The paper trains for 1020 minutes (Table 4); here every learner trains for the budget stated "
              "above so that the whole benchmark runs on a 2-core machine in under 45 minutes, so its coverage "
              "is not expected to reach the paper's.",
              "- The paper's Table 5 does not state the GA/MOEA-D population, generations or hardware; "
              "ours are in the budget line, measured on the hardware above.",
              "- The paper reports single numbers; we report a mean and a 95% CI over seeds.", ""]
    return "\n".join(lines)


STUDIES_BEGIN, STUDIES_END = "<!-- studies -->", "<!-- /studies -->"


def studies_markdown(out: Path) -> str:
    """REPORT.md's section on the studies: every figure line of ``OUT/STUDIES.md`` (written by
    ``uavbench studies figures``) under its picture, study by study."""
    path = out / "STUDIES.md"
    lines = ["## Studies (paper Figs 5-20, and beyond)", ""]
    if not path.exists():
        return "\n".join(lines + ["_No study has been run yet: `make figures` runs them "
                                   "(`uavbench studies run`, then `uavbench studies figures`)._", ""])
    lines += ["Each figure of the studies with its one line, as in [STUDIES.md](STUDIES.md) (written by "
              "`uavbench studies figures` from the study records; `make figures` reruns them). Mean ± 95% CI "
              "half-width over seeds; the budgets are in each line.", ""]
    for line in path.read_text().splitlines():
        if line.startswith("## "):
            lines += [f"### {line[3:]}", ""]
        elif line.startswith("From `"):
            lines += [line, ""]
        elif line.startswith("- **") and "[png](" in line:
            png = line.rsplit("[png](", 1)[1].split(")", 1)[0]
            lines += [f"![{Path(png).stem}]({png})", "", line[2:], ""]
        elif line.startswith("- "):
            lines += [line, ""]
    return "\n".join(lines)


def refresh_studies_section(out: str | Path) -> Path | None:
    """Rewrite the studies section of ``OUT/REPORT.md`` (if there is a report) from ``OUT/STUDIES.md``."""
    rep = Path(out) / "REPORT.md"
    if not rep.exists():
        return None
    text = rep.read_text()
    block = f"{STUDIES_BEGIN}\n{studies_markdown(Path(out))}\n{STUDIES_END}"
    if STUDIES_BEGIN in text and STUDIES_END in text:
        head, rest = text.split(STUDIES_BEGIN, 1)
        text = head + block + rest.split(STUDIES_END, 1)[1]
    elif "## Differences from the paper" in text:
        head, rest = text.split("## Differences from the paper", 1)
        text = f"{head}{block}\n\n## Differences from the paper{rest}"
    else:
        text = f"{text.rstrip()}\n\n{block}\n"
    return write_text(rep, text)


def write_runs_csv(records: list[dict[str, Any]], path: Path) -> Path:
    """One row per record (every seed of every cell, skipped ones included): what the tables aggregate."""
    cols = ["id", "status", "planner", "train_map", "test_map", "uavs", "actions", "reward", "budget", "seed",
            "episodes", *METRICS, "trained_steps", "group_wall_s", "group_cpu_s", "threads", "jobs", "backend",
            "git_commit", "git_dirty", "started", "finished", "config_hash", "reason"]

    def write(fh: Any) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for r in sorted(records, key=lambda r: r["id"]):
            c, m, man = r["cell"], r.get("metrics", {}), r["manifest"]
            row: list[Any] = [r["id"], r["status"], c["planner"], c["train_map"] or "", c["test_map"], c["uavs"],
                              c["actions"], c["reward"], "" if c["budget"] is None else c["budget"], c["seed"],
                              c["episodes"]]
            row += [_num(float(m[k])) if k in m else "" for k in METRICS]
            row += [r.get("info", {}).get("trained_steps", ""), _num(man.get("group_wall_s", math.nan)),
                    _num(man.get("group_cpu_s", math.nan)), man.get("threads", ""), man.get("jobs", ""),
                    man.get("backend", ""), man["git"].get("commit") or "", man["git"].get("dirty"),
                    man.get("started", ""), man.get("finished", ""), r["config_hash"], r.get("reason", "")]
            w.writerow(row)

    return atomic_write(path, write)


def write_report(experiment: str = "paper", out: str | Path = "results",
                 records: str | Path | None = None) -> list[Path]:
    """Read ``OUT/runs/EXPERIMENT/records`` (or ``records``) and write the tables, figures and REPORT.md."""
    out = Path(out)
    rec_dir = Path(records) if records else records_path(out, experiment)
    if not rec_dir.is_dir():
        raise ValueError(f"{rec_dir}: no records (run `uavbench run {experiment} --out {out}` first)")
    recs = load_records(rec_dir)
    current = _current_hashes(experiment)
    stale = [r for r in recs if current is not None and r["config_hash"] not in current]
    recs = [r for r in recs if r not in stale]
    if not any(r.get("status") == "ok" for r in recs):
        raise ValueError(f"{rec_dir}: no finished records")
    declared = _declared_planners(experiment)
    rows = _order(aggregate(recs), declared)
    ctx = Context(experiment, recs, rows, declared, declared, len(stale))
    tables = [table3(rows, ctx), table4(rows, ctx), table5(rows, ctx), table_planners(rows, ctx)]
    written: list[Path] = []
    for t in tables:
        written += t.write(out / "tables")
    written.append(write_runs_csv(recs, out / "tables" / "runs.csv"))
    figs = figures(rows, ctx, out / "figures")
    written += figs
    rep = out / "REPORT.md"
    write_text(rep, report_markdown(ctx, tables, figs, out))
    written.append(rep)
    return written
