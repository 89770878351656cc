"""The paper's Tables 3, 4, 5 and the table of everything, from the rows of a report."""

from __future__ import annotations

import math
from typing import Any

from bench.report.context import QUALITY_WORDS, Context
from bench.report.format import Table, est_cols, est_csv, fmt_est, paper_num, paper_text
from bench.results.aggregate import Row, estimate
from bench.results.metrics import TABLE_COLUMNS
from bench.results.runs_csv import num

#: the paper's numbers (../shared/paper/multi-uav-exploration.tex): Table 3 coverage % (trained on E1),
#: Table 4 (PPO, 3 UAVs, E1): execution time per decision and training time, Table 5 planning time
PAPER_TABLE3: dict[str, dict[str, float]] = {"a2c": {"E2": 97.9, "E3": 91.6}, "ppo": {"E2": 98.6, "E3": 95.1},
                                             "pg": {"E2": 91.0, "E3": 89.6}}
PAPER_TABLE4: dict[str, Any] = {"planner": "ppo", "decision_s": 0.001262, "training_min": 1020.0}
PAPER_TABLE5_S: dict[str, float] = {"moead": 367.4, "ga": 4.42}


def setting_label(r: Row, vary: bool) -> str:
    """A row's setting in its label when an experiment varies it (`` [8 UAVs, 4 actions, shaped]``)."""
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
    from bench.optimum import best_bounds

    bounds = best_bounds()
    header = ["Planner", "Trained on", "Budget"]
    csv_header = ["planner", "label", "train_map", "uavs", "actions", "reward", "budget", "budget_unit", "n_seeds"]
    for m in maps:
        header += [f"{m} coverage % (ours)", f"{m} (paper)", f"{m} steps / optimum", f"{m} UAV coll."]
        csv_header += [*est_cols(f"{m}_coverage_pct", how), f"{m}_paper", *est_cols(f"{m}_steps_over_optimum", how),
                       *est_cols(f"{m}_collisions_uav", how)]
    header.append("Runs")
    md, cs = [], []
    blank = ["", ""] if how == "t" else ["", "", ""]
    for (planner, _variant, _setting, _budget), per in keyed.items():
        first = next(iter(per.values()))
        line = [first.label + setting_label(first, ctx.vary_setting),
                first.train_map or ("— (policy file)" if _given_policy(first) else "— (plans per map)"),
                first.budget_text()]
        crow: list[Any] = [planner, first.label, first.train_map or "", first.uavs, first.actions, first.reward,
                           "" if first.budget is None else first.budget, first.budget_unit, first.n]
        for m in maps:
            paper = PAPER_TABLE3.get(planner, {}).get(m)
            if m in per:
                e = per[m].est("coverage", how)
                line += [fmt_est(e, scale=100, fixed=1), paper_text(paper, 1)]
                crow += [*est_csv(e, 100), "" if paper is None else paper]
                _, opt, is_opt = optimum_cell(bounds, per[m])
                steps, uav = per[m].est("steps", how), per[m].est("collisions_uav", how)
                line += [fmt_est(steps, scale=1 / opt, fixed=2) if is_opt else "—", fmt_est(uav, fixed=1)]
                crow += [*(est_csv(steps, 1 / opt) if is_opt else blank), *est_csv(uav)]
            else:
                line += ["—", paper_text(paper, 1), "—", "—"]
                crow += [*blank, "" if paper is None else paper, *blank, *blank]
        line.append(str(min(r.n for r in per.values())))
        md.append(line)
        cs.append(crow)
    caption = [f"Coverage of the test maps ({ctx.interval_words}; each run: one seed, the mean of {ctx.episodes} "
               f"episodes). Learners are trained on {', '.join(train)} and transferred; the others plan or act on "
               f"each map directly. Paper: Table 3 (A3C, PPO, PG trained on E1; its A3C figures stand beside our A2C, "
               "the synchronous form of A3C). Steps / optimum: the steps flown (to full coverage, or the step limit) "
               "over the proven minimum makespan of the task (`uavbench optimum`, results/optimum.json; — "
               "where none is proven); UAV coll.: UAV-UAV collisions per episode, summed over UAVs.",
               ctx.budget_line(), ctx.hardware_line()]
    return Table("table3", "Table 3 — coverage on maps not trained on", caption, header, md, csv_header, cs)


def _given_policy(r: Row) -> bool:
    """A row of a planner that acts with a policy file trained elsewhere (``onnx``): no training time here."""
    from planners import PLANNERS

    try:
        return bool(PLANNERS[r.planner].policy)
    except (KeyError, ValueError, ImportError):  # a plug-in not installed where the report is built
        return False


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
        if not (r.learns and r.test_map == r.train_map or _given_policy(r) and r.test_map == ctx.train_maps[0]):
            continue
        dec, fit, cov = r.est("decision_ms", how), r.est("fit_s", how), r.est("coverage", how)
        done = r.values.get("trained_steps") or [float(r.budget or 0)] * r.n
        sps = [n / f for n, f in zip(done, r.values.get("fit_s", []), strict=False) if n and f > 0]
        sps_m = sum(sps) / len(sps) if sps else math.nan
        is_paper = r.planner == PAPER_TABLE4["planner"]
        p_dec = PAPER_TABLE4["decision_s"] if is_paper else None
        p_fit = PAPER_TABLE4["training_min"] if is_paper else None
        trained_here = r.learns
        fit_cells = est_csv(fit, 1 / 60) if trained_here else [""] * len(est_cols("t", how))
        md.append([r.label + setting_label(r, ctx.vary_setting), r.budget_text(), fmt_est(dec, scale=1e-3),
                   paper_text(p_dec), fmt_est(fit, scale=1 / 60) if trained_here else "—", paper_text(p_fit),
                   paper_num(sps_m) if trained_here else "—",
                   fmt_est(cov, scale=100, fixed=1), str(r.n)])
        cs.append([r.planner, r.label, r.train_map, r.uavs, r.actions, r.reward,
                   "" if r.budget is None else r.budget, r.n, *est_csv(dec, 1e-3),
                   "" if p_dec is None else p_dec, *fit_cells,
                   "" if p_fit is None else p_fit, num(sps_m), *est_csv(cov, 100)])
    caption = ["Decision time: wall time of one joint decision of all UAVs during evaluation on the train map. "
               "Training time: wall time of `fit(budget)` (a policy file trained elsewhere, the `onnx` planner: "
               f"none here). {ctx.interval_words[:1].upper()}{ctx.interval_words[1:]}. "
               "Paper: Table 4 (PPO, 3 UAVs, 12x12 E1; its training budget is not stated beyond 1020 min).",
               ctx.budget_line(learners=True), ctx.hardware_line()]
    if any(r.learns and r.est("plan_s", how).mean > 0 for r in rows):
        caption.insert(1, "The best-of-sampled-flights rows (`samples`) search before their first move and then "
                       "replay the chosen flight: their planning time per start is in the all-planner table.")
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
        md.append([r.label + setting_label(r, ctx.vary_setting), r.test_map, r.budget_text(), fmt_est(pl),
                   paper_text(paper), fmt_est(cov, scale=100, fixed=1), fmt_est(mk, fixed=3),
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


def optimum_cell(bounds: dict[tuple[str, int], dict[str, Any]], r: Row) -> tuple[str, Any, Any]:
    """The cached exact result for a row's task (``results/optimum.json``, ``uavbench optimum``):
    markdown text, the steps (optimum or best proven bound) and whether they are the optimum; "—" when the
    task was not solved (other map, UAVs or action set)."""
    b = bounds.get((r.test_map, r.uavs))
    if b is None or r.actions != b.get("actions", 4):
        return "—", "", ""
    if b.get("optimal"):
        return f"{b['upper']} (optimum)", b["upper"], True
    return f"≥ {b['lower']} (bound)", b["lower"], False


def table_planners(rows: list[Row], ctx: Context) -> Table:
    from bench.optimum import best_bounds

    how = ctx.stats
    bounds = best_bounds()
    titles = [t for _, t, _, _ in TABLE_COLUMNS]
    at = titles.index("Steps") + 1  # the optimum (or best proven bound) beside each planner's steps
    header = ["Planner", "Trained on", "Map", "Budget"] + titles[:at] + ["Optimum or bound"] + titles[at:] + ["Runs"]
    csv_header = ["planner", "label", "train_map", "map", "uavs", "actions", "reward", "budget", "budget_unit",
                  "n_seeds"]
    for m, _, _, _ in TABLE_COLUMNS:
        csv_header += est_cols(m, how)
    csv_header += ["optimum_or_bound_steps", "is_optimum"]
    md, cs = [], []
    for r in rows:
        line = [r.label + setting_label(r, ctx.vary_setting), r.train_map or "—", r.test_map, r.budget_text()]
        crow: list[Any] = [r.planner, r.label, r.train_map or "", r.test_map, r.uavs, r.actions, r.reward,
                           "" if r.budget is None else r.budget, r.budget_unit, r.n]
        for m, _, scale, fixed in TABLE_COLUMNS:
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
               "(collisions ignored) from the exact solver (`uavbench optimum`, results/optimum.json), or "
               "the best bound it proved where it found no optimum; — where the task was not solved.",
               ctx.budget_line(), ctx.hardware_line()]
    return Table("planners", "All planners x maps x metrics", caption, header, md, csv_header, cs)
