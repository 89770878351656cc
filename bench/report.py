"""``uavbench report``: records -> the paper's Tables 3, 4, 5, the table of everything, the aggregate
statistics over tasks, figures, REPORT.md.

Every per-task number is the mean over runs (seeds; each run's value is itself the mean over its evaluation
episodes) with a 95% confidence interval over runs: Student t (``--stats t``, the default: ``mean ± half``)
or a bootstrap percentile interval (``--stats rliable``: ``mean [lo, hi]``); every table states the budget,
the number of runs and the hardware the records were measured on. The paper's figures stand beside ours.
The aggregate section (:mod:`bench.stats`) gives IQM, mean, median and optimality gap over all tasks with
stratified-bootstrap intervals, the probability of improvement of every pair and performance profiles, on
two normalised scores (coverage and the lower-bound quality score).

Records come from ``OUT/runs/NAME/records/`` (one JSON file per run). Where they are not on disk (they are
not committed), the committed ``OUT/tables/runs.csv`` (one row per run, written by an earlier report) is
read instead: the same per-run means, without the per-episode values and the hardware manifest.

Outputs under ``OUT`` (default ``results/``)::

    tables/table3.{csv,md}    coverage on the test maps of planners trained on the train map (paper Table 3)
    tables/table4.{csv,md}    RL time per decision and training time (paper Table 4)
    tables/table5.{csv,md}    offline (GA, MOEA/D) planning time with coverage, makespan ratio, energy (Table 5)
    tables/planners.{csv,md}  every planner x map x metric
    tables/aggregate.{csv,md} IQM, mean, median, optimality gap over all tasks (stratified bootstrap)
    figures/*.png             coverage, timings, quality against compute
    figures/aggregate_poi.{png,csv}       probability of improvement, every pair of planners
    figures/aggregate_profiles.{png,csv}  performance profiles with bands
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

import numpy as np

from bench import stats as st
from bench.atomic import atomic_write, write_bytes, write_text
from bench.markdown import refresh_section
from bench.runner import load_records, records_path
from bench.unknown_report import UNKNOWN_BEGIN, UNKNOWN_END, report_section

#: the paper's numbers (../shared/paper/multi-uav-exploration.tex): Table 3 coverage % (trained on E1),
#: Table 4 (PPO, 3 UAVs, E1): execution time per decision and training time, Table 5 planning time
PAPER_TABLE3: dict[str, dict[str, float]] = {"a2c": {"E2": 97.9, "E3": 91.6}, "ppo": {"E2": 98.6, "E3": 95.1},
                                             "pg": {"E2": 91.0, "E3": 89.6}}
PAPER_TABLE4: dict[str, Any] = {"planner": "ppo", "decision_s": 0.001262, "training_min": 1020.0}
PAPER_TABLE5_S: dict[str, float] = {"moead": 367.4, "ga": 4.42}

#: metrics aggregated over seeds, in the order of the table of everything
METRICS = ("coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle", "collisions_uav",
           "nfz_entries", "revisits", "turns", "energy", "episode_return", "decision_ms", "plan_s", "fit_s")

#: the per-task intervals ``--stats`` chooses from
STATS = ("t", "rliable")


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of the 95% t confidence interval (nan with fewer than 2 values)."""
    return st.t_interval(values)


@dataclass(frozen=True)
class Estimate:
    """A mean over runs with its 95% interval; ``half`` is the half-width of a symmetric (t) interval."""

    mean: float
    lo: float
    hi: float
    half: float | None = None


def estimate(values: Sequence[float], method: str = "t") -> Estimate:
    """The per-task interval: Student t (``t``) or a bootstrap percentile interval of the mean (``rliable``)."""
    if method == "t":
        m, half = st.t_interval(values)
        return Estimate(m, m - half, m + half, half)
    if method != "rliable":
        raise ValueError(f"--stats must be one of {', '.join(STATS)}, got {method!r}")
    if len(values) < 2:
        m = float(np.mean(values)) if len(values) else math.nan
        return Estimate(m, math.nan, math.nan)
    iv = st.bootstrap_mean(values)
    return Estimate(iv.point, iv.lo, iv.hi)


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

    def est(self, metric: str, method: str) -> Estimate:
        return estimate(self.values.get(metric, []), method)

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
        q = st.record_scores(r)["quality"]
        if not math.isnan(q):
            row.values.setdefault("quality", []).append(q)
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
def _decimals(mean: float, digits: int, fixed: int | None) -> int:
    if fixed is not None:
        return fixed
    mag = math.floor(math.log10(abs(mean))) if mean else 0
    return max(0, digits - 1 - mag)


def fmt(mean: float, ci: float, digits: int = 3, scale: float = 1.0, fixed: int | None = None) -> str:
    """``mean ± ci``: ``fixed`` decimals, or ``digits`` significant digits for the mean (ci to match)."""
    if math.isnan(mean):
        return "—"
    mean, ci = mean * scale, ci * scale
    fixed = _decimals(mean, digits, fixed)
    m = f"{mean:.{fixed}f}"
    return f"{m} ± n/a" if math.isnan(ci) else f"{m} ± {ci:.{fixed}f}"


def fmt_est(e: Estimate, digits: int = 3, scale: float = 1.0, fixed: int | None = None) -> str:
    """``mean ± half`` for a t interval, ``mean [lo, hi]`` for a bootstrap one (same decimals)."""
    if e.half is not None:
        return fmt(e.mean, e.half, digits, scale, fixed)
    if math.isnan(e.mean):
        return "—"
    mean, lo, hi = e.mean * scale, e.lo * scale, e.hi * scale
    fixed = _decimals(mean, digits, fixed)
    m = f"{mean:.{fixed}f}"
    return f"{m} [n/a]" if math.isnan(lo) else f"{m} [{lo:.{fixed}f}, {hi:.{fixed}f}]"


def est_cols(prefix: str, method: str) -> list[str]:
    """CSV columns of one estimate: ``_mean, _ci95`` (t half-width) or ``_mean, _ci95_lo, _ci95_hi``."""
    if method == "t":
        return [f"{prefix}_mean", f"{prefix}_ci95"]
    return [f"{prefix}_mean", f"{prefix}_ci95_lo", f"{prefix}_ci95_hi"]


def est_csv(e: Estimate, scale: float = 1.0) -> list[str]:
    if e.half is not None:
        return [_num(scale * e.mean), _num(scale * e.half)]
    return [_num(scale * e.mean), _num(scale * e.lo), _num(scale * e.hi)]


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
    how = ctx.stats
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
        csv_header += [*est_cols(f"{m}_coverage_pct", how), f"{m}_paper"]
    header.append("Runs")
    md, cs = [], []
    blank = ["", ""] if how == "t" else ["", "", ""]
    for (planner, _variant, _setting, _budget), per in keyed.items():
        first = next(iter(per.values()))
        line = [first.label + _setting_label(first, ctx.vary_setting), first.train_map or "— (plans per map)",
                first.budget_text()]
        crow: list[Any] = [planner, first.label, first.train_map or "", first.uavs, first.actions, first.reward,
                           "" if first.budget is None else first.budget, first.budget_unit, first.n]
        for m in maps:
            paper = PAPER_TABLE3.get(planner, {}).get(m)
            if m in per:
                e = per[m].est("coverage", how)
                line += [fmt_est(e, scale=100, fixed=1), _paper(paper, 1)]
                crow += [*est_csv(e, 100), "" if paper is None else paper]
            else:
                line += ["—", _paper(paper, 1)]
                crow += [*blank, "" if paper is None else paper]
        line.append(str(min(r.n for r in per.values())))
        md.append(line)
        cs.append(crow)
    caption = [f"Coverage of the test maps ({ctx.interval_words}; each run: one seed, the mean of {ctx.episodes} "
               f"episodes). Learners are trained on {', '.join(train)} and transferred; the others plan or act on "
               f"each map directly. Paper: Table 3 (A3C, PPO, PG trained on E1; its A3C figures stand beside our A2C, "
               "the synchronous form of A3C).",
               ctx.budget_line(), ctx.hardware_line()]
    return Table("table3", "Table 3 — coverage on maps not trained on", caption, header, md, csv_header, cs)


def table4(rows: list[Row], ctx: Context) -> Table:
    """RL decision time and training time, on the train map (the paper: PPO, 3 UAVs, E1)."""
    how = ctx.stats
    header = ["Planner", "Budget", "Decision time (s) (ours)", "(paper)", "Training time (min) (ours)", "(paper)",
              "Training agent-steps/s", "Coverage % on train map", "Runs"]
    csv_header = ["planner", "label", "train_map", "uavs", "actions", "reward", "budget", "n_seeds",
                  *est_cols("decision_s", how), "paper_decision_s", *est_cols("training_min", how),
                  "paper_training_min", "train_steps_per_s_mean", *est_cols("coverage_pct", how)]
    md, cs = [], []
    for r in rows:
        if not r.learns or r.test_map != r.train_map:
            continue
        dec, fit, cov = r.est("decision_ms", how), r.est("fit_s", how), r.est("coverage", how)
        done = r.values.get("trained_steps") or [float(r.budget or 0)] * r.n
        sps = [n / f for n, f in zip(done, r.values.get("fit_s", []), strict=False) if n and f > 0]
        sps_m = sum(sps) / len(sps) if sps else math.nan
        is_paper = r.planner == PAPER_TABLE4["planner"]
        p_dec = PAPER_TABLE4["decision_s"] if is_paper else None
        p_fit = PAPER_TABLE4["training_min"] if is_paper else None
        md.append([r.label + _setting_label(r, ctx.vary_setting), r.budget_text(), fmt_est(dec, scale=1e-3),
                   _paper(p_dec), fmt_est(fit, scale=1 / 60), _paper(p_fit), _paper_num(sps_m),
                   fmt_est(cov, scale=100, fixed=1), str(r.n)])
        cs.append([r.planner, r.label, r.train_map, r.uavs, r.actions, r.reward,
                   "" if r.budget is None else r.budget, r.n, *est_csv(dec, 1e-3),
                   "" if p_dec is None else p_dec, *est_csv(fit, 1 / 60), "" if p_fit is None else p_fit,
                   _num(sps_m), *est_csv(cov, 100)])
    caption = ["Decision time: wall time of one joint decision of all UAVs during evaluation on the train map. "
               f"Training time: wall time of `fit(budget)`. {ctx.interval_words[:1].upper()}{ctx.interval_words[1:]}. "
               "Paper: Table 4 (PPO, 3 UAVs, 12x12 E1; its training budget is not stated beyond 1020 min).",
               ctx.budget_line(learners=True), ctx.hardware_line()]
    return Table("table4", "Table 4 — RL time per decision and training time", caption, header, md, csv_header, cs)


def table5(rows: list[Row], ctx: Context) -> Table:
    """Offline planners: planning time beside coverage, makespan ratio and energy (speed never alone)."""
    how = ctx.stats
    header = ["Planner", "Map", "Budget", "Planning time (s) (ours)", "(paper)", "Coverage %", "Makespan ratio",
              "Energy", "Runs"]
    csv_header = ["planner", "label", "map", "uavs", "actions", "reward", "budget", "budget_unit", "n_seeds",
                  *est_cols("plan_s", how), "paper_plan_s", *est_cols("coverage_pct", how),
                  *est_cols("makespan_ratio", how), *est_cols("energy", how)]
    md, cs = [], []
    for r in rows:
        if not r.offline:
            continue
        pl = r.est("plan_s", how)
        pl_total = [p + f for p, f in zip(r.values.get("plan_s", []), r.values.get("fit_s", []), strict=False)]
        if pl.mean == 0 and pl_total:  # planners that search in fit() and only fly in plan(): count fit as planning
            pl = estimate(pl_total, how)
        cov, mk, en = r.est("coverage", how), r.est("makespan_ratio", how), r.est("energy", how)
        paper = PAPER_TABLE5_S.get(r.planner) if r.test_map == "E1" else None
        md.append([r.label + _setting_label(r, ctx.vary_setting), r.test_map, r.budget_text(), fmt_est(pl),
                   _paper(paper), fmt_est(cov, scale=100, fixed=1), fmt_est(mk, fixed=3),
                   fmt_est(en, fixed=1), str(r.n)])
        cs.append([r.planner, r.label, r.test_map, r.uavs, r.actions, r.reward, "" if r.budget is None else r.budget,
                   r.budget_unit, r.n, *est_csv(pl), "" if paper is None else paper, *est_csv(cov, 100),
                   *est_csv(mk), *est_csv(en)])
    caption = [f"Planning time: wall time to compute all UAVs' tours for one start configuration ({ctx.interval_words}"
               "), with the quality of the tours flown beside it. Makespan ratio: steps to full "
               "coverage / lower bound (censored at the step limit when coverage is not full). "
               "Paper: Table 5 (3 UAVs, E1).", ctx.budget_line(offline=True), ctx.hardware_line()]
    return Table("table5", "Table 5 — GA and MOEA/D planning time, with quality beside it", caption, header, md,
                 csv_header, cs)


#: (metric, column title, scale, fixed decimals or None for 3 significant digits)
_ALL_COLUMNS = (("coverage", "Coverage %", 100, 1), ("quality", "Quality score", 1, 3),
                ("full_coverage_rate", "Full coverage %", 100, 0),
                ("steps", "Steps", 1, 1), ("makespan_ratio", "Makespan ratio", 1, 3),
                ("collisions_obstacle", "Obstacle collisions", 1, 2), ("collisions_uav", "UAV collisions", 1, 2),
                ("nfz_entries", "NFZ entries", 1, 2), ("energy", "Energy", 1, 1),
                ("decision_ms", "Decision (ms)", 1, None), ("plan_s", "Planning (s)", 1, None),
                ("fit_s", "Training/fit (s)", 1, 2))


def optimum_cell(bounds: dict[tuple[str, int], dict[str, Any]], r: Row) -> tuple[str, Any, Any]:
    """The cached exact result for a row's task (``results/optimum.json``, ``python -m planners.exact``):
    markdown text, the steps (optimum or best proven bound) and whether they are the optimum; "—" when the
    task was not solved (other map, UAVs or action set)."""
    b = bounds.get((r.test_map, r.uavs))
    if b is None or r.actions != b.get("actions", 4):
        return "—", "", ""
    if b.get("optimal"):
        return f"{b['upper']} (optimum)", b["upper"], True
    return f"≥ {b['lower']} (bound)", b["lower"], False


def table_planners(rows: list[Row], ctx: Context) -> Table:
    from bench.planbench import best_bounds

    how = ctx.stats
    bounds = best_bounds()
    titles = [t for _, t, _, _ in _ALL_COLUMNS]
    at = titles.index("Steps") + 1  # the optimum (or best proven bound) beside each planner's steps
    header = ["Planner", "Trained on", "Map", "Budget"] + titles[:at] + ["Optimum or bound"] + titles[at:] + ["Runs"]
    csv_header = ["planner", "label", "train_map", "map", "uavs", "actions", "reward", "budget", "budget_unit",
                  "n_seeds"]
    for m, _, _, _ in _ALL_COLUMNS:
        csv_header += est_cols(m, how)
    csv_header += ["optimum_or_bound_steps", "is_optimum"]
    md, cs = [], []
    for r in rows:
        line = [r.label + _setting_label(r, ctx.vary_setting), r.train_map or "—", r.test_map, r.budget_text()]
        crow: list[Any] = [r.planner, r.label, r.train_map or "", r.test_map, r.uavs, r.actions, r.reward,
                           "" if r.budget is None else r.budget, r.budget_unit, r.n]
        for m, _, scale, fixed in _ALL_COLUMNS:
            e = r.est(m, how)
            line.append(fmt_est(e, scale=scale, fixed=fixed) if e.mean or fixed is not None else "0")
            crow += est_csv(e)
        text, steps, is_opt = optimum_cell(bounds, r)
        line.insert(4 + at, text)
        crow += [steps, is_opt]
        line.append(str(r.n))
        md.append(line)
        cs.append(crow)
    caption = [f"Every planner x map x metric, {ctx.interval_words} (each run: one seed, the mean of "
               f"{ctx.episodes} episodes). Collisions, NFZ entries and energy are per episode, summed over UAVs. "
               f"Quality score: {QUALITY_WORDS} Optimum or bound: the fewest steps to full coverage of the task "
               "(collisions ignored) from the exact solver (`python -m planners.exact`, results/optimum.json), or "
               "the best bound it proved where it found no optimum; — where the task was not solved.",
               ctx.budget_line(), ctx.hardware_line()]
    return Table("planners", "All planners x maps x metrics", caption, header, md, csv_header, cs)


def _paper_num(v: float) -> str:
    return "—" if math.isnan(v) else f"{v:,.0f}"


QUALITY_WORDS = ("LB / steps when coverage is full, else coverage x LB / i_max (LB: the makespan lower bound "
                 "of the starts, i_max: the step limit), per episode, in [0, 1]; 1 is full coverage in LB steps.")


# ---- context: provenance stated in every table --------------------------------------------------------
@dataclass
class Context:
    experiment: str
    records: list[dict[str, Any]]
    rows: list[Row]
    planner_order: list[str]
    declared: list[str]
    stale: int = 0
    stats: str = "t"
    source: str = "records"  # or "runs.csv": the committed table of runs, where the records are not on disk
    matched: int = 0  # runs.csv rows matched to their cells by fields: their hashes follow an older definition

    @property
    def interval_words(self) -> str:
        if self.stats == "t":
            return "mean ± half-width of the 95% Student-t interval over runs"
        return "mean [95% bootstrap percentile interval] over runs"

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
        unknown = "not in runs.csv" if self.source == "runs.csv" else "?"
        machines = _unique(f"{m['cpu']} ({m.get('cores', '?')} cores)" for m in
                           (r["manifest"].get("machine", {}) for r in self.ok) if m.get("cpu"))
        runs = _unique(f"{r['manifest'].get('backend', '?')}, {r['manifest'].get('jobs', '?')} jobs x "
                       f"{r['manifest'].get('threads', '?')} threads" for r in self.ok)
        torch = _unique(str(v) for v in (r["manifest"].get("packages", {}).get("torch") for r in self.ok) if v)
        return (f"Hardware: {'; '.join(machines) or unknown}; run with {'; '.join(runs) or '?'}; CPU only "
                f"(torch {', '.join(torch) or unknown}).")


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


# ---- aggregate statistics over tasks ------------------------------------------------------------------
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
    keys = _unique(_alg_key(r) for r in rows)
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
                crow += [_num(iv.point), _num(iv.lo), _num(iv.hi)]
            cs.append([*crow, st.REPS_AGGREGATE, AGG_SEED])
    task_names = _unique(_task(r) for r in rows)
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
                w.writerow([s, x, y, _num(iv.point), _num(iv.lo), _num(iv.hi), common, st.REPS_PROFILE, AGG_SEED])

    return atomic_write(path, write)


def _write_profiles_csv(profiles: dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]],
                        path: Path) -> Path:
    def write(fh: Any) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["score", "planner", "tau", "fraction_above", "band_lo", "band_hi", "reps", "seed"])
        for s, per in profiles.items():
            for alg, (point, lo, hi) in per.items():
                for t, p, a, b in zip(TAUS, point, lo, hi, strict=True):
                    w.writerow([s, alg, f"{t:.2f}", _num(p), _num(a), _num(b), st.REPS_PROFILE, AGG_SEED])

    return atomic_write(path, write)


def _aggregate_figures(poi: dict[str, dict[tuple[str, str], st.Interval]],
                       profiles: dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]],
                       per_score: dict[str, dict[str, dict[str, list[float]]]], ctx: Context,
                       fig_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    out.append(_save(fig, fig_dir / "aggregate_poi.png"))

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
    out.append(_save(fig, fig_dir / "aggregate_profiles.png"))
    return out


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


def report_markdown(ctx: Context, tables: list[Table], figs: list[Path], out: Path,
                    agg: Aggregates | None = None) -> str:
    ok = ctx.ok
    commits = _unique((r["manifest"]["git"].get("commit") or "?")[:10] + (" (dirty)" if r["manifest"]["git"].get(
        "dirty") else "") for r in ok)
    starts = sorted(r["manifest"].get("started", "") for r in ok)
    ends = sorted(r["manifest"].get("finished", "") for r in ok)
    seeds = sorted({r["cell"]["seed"] for r in ok})
    in_records = _unique(r["cell"].get("variant") or r["cell"]["planner"] for r in ctx.records)  # variants by key
    missing = [p for p in ctx.declared if p not in in_records]
    skipped = [r for r in ctx.records if r.get("status") == "skipped"]
    if ctx.source == "runs.csv":
        source = ("Generated by `uavbench report` from [runs.csv](tables/runs.csv), the committed table of every run "
                  f"(one row per planner x map x seed, written from the run records in `runs/{ctx.experiment}/"
                  "records/` by an earlier report; the records themselves are not committed and were not on disk, "
                  "so per-episode values and the hardware manifest are not available here). ")
    else:
        source = ("Generated by `uavbench report` from the run records in "
                  f"`runs/{ctx.experiment}/records/` (one JSON file per planner x map x seed, each with its manifest; "
                  "not committed, but every run is one row of [runs.csv](tables/runs.csv)). ")
    lines = [f"# uavbench report: `{ctx.experiment}`", "",
             source + "Nothing here is typed in: rerun `make bench` to regenerate it.", "",
             f"- Records: {len(ok)} finished runs ({len(skipped)} skipped), seeds {seeds}, "
             f"{ctx.episodes} evaluation episodes per seed.",
             f"- Measured between {starts[0] if starts else '?'} and {ends[-1] if ends else '?'} (UTC"
             f"{_span(starts, ends)}), git commit {', '.join(commits) or '?'}.",
             f"- {ctx.hardware_line()}",
             f"- {ctx.budget_line()}",
             f"- Per-task numbers: {ctx.interval_words} (`uavbench report --stats {ctx.stats}`; a run is one "
             f"seed, the mean of its {ctx.episodes} episodes). Aggregates over tasks: "
             "[stratified bootstrap](#aggregate-every-task-at-once).", ""]
    if ctx.stale:
        lines += [f"- {ctx.stale} older record(s) of cells no longer in the experiment file were left out.", ""]
    if ctx.matched:
        lines += [f"- {ctx.matched} run(s) of runs.csv carry a config hash of an older definition (before it "
                  "covered map contents, say): they were matched to the experiment's cells by planner, maps, UAVs, "
                  "actions, reward, budget, seed and episodes; a `uavbench run` would run those cells again.", ""]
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
    if agg is not None:
        lines += aggregate_markdown(agg, out)
    if figs:
        lines += ["## Figures", ""]
        for f in figs:
            rel = f.relative_to(out)
            lines += [f"![{f.stem}]({rel.as_posix()})", ""]
    lines += [STUDIES_BEGIN, studies_markdown(out), STUDIES_END, ""]
    unknown = report_section(out)
    if unknown:
        lines += [UNKNOWN_BEGIN, unknown, UNKNOWN_END, ""]
    lines += ["## Differences from the paper", "",
              "- The paper trains for 1020 minutes (Table 4); here every learner trains for the budget stated "
              "above so that the whole benchmark runs on a 2-core machine in under 45 minutes. Whether a row "
              "reaches the paper's coverage at that budget is what Table 3 measures: it depends on the setting "
              "(a row's label says which; docs/rl.md has the recipe and its ablation), not on the budget alone.",
              "- The paper's Table 5 does not state the GA/MOEA-D population, generations or hardware; "
              "ours are in the budget line, measured on the hardware above.",
              "- The paper reports single numbers; we report a mean and a 95% CI over seeds, and aggregates "
              "over tasks with stratified-bootstrap intervals.", ""]
    return "\n".join(lines)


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
    return refresh_section(Path(out) / "REPORT.md", STUDIES_BEGIN, STUDIES_END, studies_markdown(Path(out)))


RUNS_COLUMNS = ["id", "status", "planner", "train_map", "test_map", "uavs", "actions", "reward", "budget", "seed",
                "episodes", *METRICS, "trained_steps", "group_wall_s", "group_cpu_s", "threads", "jobs", "backend",
                "git_commit", "git_dirty", "started", "finished", "config_hash", "reason", "quality", "label",
                "variant", "budget_unit", "cpu", "cores", "torch"]


def write_runs_csv(records: list[dict[str, Any]], path: Path) -> Path:
    """One row per record (every seed of every cell, skipped ones included): what the tables aggregate."""

    def write(fh: Any) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(RUNS_COLUMNS)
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
            quality = st.record_scores(r)["quality"] if r["status"] == "ok" else math.nan
            machine = man.get("machine", {})
            row += [_num(quality), c.get("label", ""), c.get("variant", ""), c.get("budget_unit", ""),
                    machine.get("cpu") or "",
                    machine.get("cores") or "", man.get("packages", {}).get("torch") or ""]
            w.writerow(row)

    return atomic_write(path, write)


def _fields(cell: dict[str, Any]) -> tuple[Any, ...]:
    """What a runs.csv row says of its cell."""
    return (*(cell.get(k) for k in ("planner", "train_map", "test_map", "uavs", "actions", "reward", "budget",
                                    "seed", "episodes")), cell.get("variant") or "")


def _opt_int(v: str | None) -> int | None:
    return None if v in ("", None) else int(float(v))  # type: ignore[arg-type]


def load_runs_csv(path: str | Path, experiment: str | None = None) -> list[dict[str, Any]]:
    """Records rebuilt from a ``runs.csv``: cell, per-run metrics, trained steps and the manifest as far as
    the table holds them (no episodes); capabilities (and labels, budget units where older tables lack
    those columns) from the planner registry and the experiment file's cell of the same config hash."""
    import contextlib

    from bench.experiment import load_experiment
    from bench.runner import budget_unit
    from planners import PLANNERS

    cells: dict[str, Any] = {}
    by_fields: dict[tuple[Any, ...], Any] = {}
    if experiment is not None:
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                exp_cells = load_experiment(experiment).cells()
        except ValueError:
            exp_cells = []
        cells = {c.config_hash: c for c in exp_cells}
        by_fields = {_fields(c.key()): c for c in exp_cells}
    recs = []
    with Path(path).open(newline="") as fh:
        for row in csv.DictReader(fh):
            cls = PLANNERS[row["planner"]] if row["planner"] in PLANNERS else None
            cell: dict[str, Any] = {"planner": row["planner"], "train_map": row["train_map"] or None,
                                    "test_map": row["test_map"], "uavs": int(row["uavs"]),
                                    "actions": int(row["actions"]), "reward": row["reward"], "seed": int(row["seed"]),
                                    "budget": _opt_int(row["budget"]), "episodes": int(row["episodes"])}
            if row.get("variant"):
                cell["variant"] = row["variant"]
            known = cells.get(row["config_hash"])
            # a hash written under an older definition of it (before map contents were hashed, say): the cell
            # of the same planner, maps, UAVs, actions, reward, budget, seed and episodes
            matched = known is None and _fields(cell) in by_fields
            known = known or by_fields.get(_fields(cell))
            if known is not None:
                cell.update({k: v for k, v in known.key().items() if k in ("settings", "env")})
            learns = bool(cls.learns) if cls is not None else cell["train_map"] is not None
            unit = row.get("budget_unit") or (budget_unit(cls, known) if cls is not None and known is not None
                                              else ("agent-steps" if learns else "planner units"))
            cell.update(label=row.get("label") or (cls.label if cls is not None else "") or row["planner"],
                        learns=learns, offline=bool(cls.offline) if cls is not None else False,
                        recurrent=bool(cls.recurrent) if cls is not None else False, budget_unit=unit)
            metrics = {k: float(row[k]) for k in (*METRICS, "quality") if row.get(k) not in ("", None)}
            info = {"trained_steps": _opt_int(row["trained_steps"])} if row.get("trained_steps") else {}
            manifest = {"git": {"commit": row["git_commit"] or None, "dirty": row["git_dirty"] == "True"},
                        "started": row["started"], "finished": row["finished"], "backend": row["backend"],
                        "jobs": _opt_int(row["jobs"]), "threads": _opt_int(row["threads"]),
                        "group_wall_s": float(row["group_wall_s"] or "nan"),
                        "group_cpu_s": float(row["group_cpu_s"] or "nan"),
                        "machine": {"cpu": row.get("cpu") or None, "cores": _opt_int(row.get("cores"))},
                        "packages": {"torch": row.get("torch") or None}}
            rec = {"id": row["id"], "status": row["status"], "config_hash": row["config_hash"], "cell": cell,
                   "metrics": metrics, "info": info, "manifest": manifest, "source": "runs.csv"}
            if matched:
                rec["matched_by_fields"] = True
            if row.get("reason"):
                rec["reason"] = row["reason"]
            recs.append(rec)
    return recs


@dataclass
class Inputs:
    """What a report or an export reads: the current records, how many stale ones were left out, from where."""

    records: list[dict[str, Any]]
    stale: int
    source: Path
    from_csv: bool

    @property
    def matched_by_fields(self) -> int:
        return sum(1 for r in self.records if r.get("matched_by_fields"))


def read_inputs(experiment: str, out: str | Path = "results", records: str | Path | None = None) -> Inputs:
    """``OUT/runs/EXPERIMENT/records`` (or ``records``: a folder of records or a ``runs.csv``; without either,
    ``OUT/tables/runs.csv``), less the records of cells the experiment file no longer has."""
    out = Path(out)
    src = Path(records) if records else records_path(out, experiment)
    from_csv = src.is_file() and src.suffix == ".csv"
    if not records and not src.is_dir() and (out / "tables" / "runs.csv").is_file():
        src, from_csv = out / "tables" / "runs.csv", True  # the records are not committed; their table is
    if from_csv:
        recs = load_runs_csv(src, experiment)
    elif src.is_dir():
        recs = load_records(src)
    else:
        raise ValueError(f"{src}: no records (run `uavbench run {experiment} --out {out}` first)")
    current = _current_hashes(experiment)
    stale = [r for r in recs if current is not None and r["config_hash"] not in current
             and not r.get("matched_by_fields")]
    recs = [r for r in recs if r not in stale]
    if not any(r.get("status") == "ok" for r in recs):
        raise ValueError(f"{src}: no finished records")
    return Inputs(recs, len(stale), src, from_csv)


def write_report(experiment: str = "paper", out: str | Path = "results", records: str | Path | None = None,
                 stats: str = "t") -> list[Path]:
    """Read the records (:func:`read_inputs`) and write the tables, the aggregates, the figures and REPORT.md."""
    if stats not in STATS:
        raise ValueError(f"--stats must be one of {', '.join(STATS)}, got {stats!r}")
    out = Path(out)
    inp = read_inputs(experiment, out, records)
    recs = inp.records
    declared = _declared_planners(experiment)
    rows = _order(aggregate(recs), declared)
    ctx = Context(experiment, recs, rows, declared, declared, inp.stale, stats=stats,
                  source="runs.csv" if inp.from_csv else "records", matched=inp.matched_by_fields)
    tables = [table3(rows, ctx), table4(rows, ctx), table5(rows, ctx), table_planners(rows, ctx)]
    written: list[Path] = []
    for t in tables:
        written += t.write(out / "tables")
    runs_csv = out / "tables" / "runs.csv"
    if not (inp.from_csv and runs_csv.exists() and inp.source.resolve() == runs_csv.resolve()):  # not the source
        written.append(write_runs_csv(recs, runs_csv))
    agg = aggregates(rows, ctx, out)
    written += agg.table.write(out / "tables") + agg.csvs + agg.figures
    figs = figures(rows, ctx, out / "figures")
    written += figs
    rep = out / "REPORT.md"
    write_text(rep, report_markdown(ctx, tables, figs, out, agg))
    written.append(rep)
    return written
