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
    figures/quality_vs_time.* every planner's quality score against its decision and training/planning time
    figures/aggregate_poi.{png,csv}       probability of improvement, every pair of planners
    figures/aggregate_profiles.{png,csv}  performance profiles with bands
    tables/sensing.{csv,md}, figures/sensing.png   each planner against the sensor radius (an experiment whose
                              planners play unknown maps: :mod:`~bench.report.unknown`)
    REPORT.md                 all of it, linked, with provenance

The package, in the order of the flow: :mod:`bench.results` reads the records (or runs.csv) and aggregates
them into rows; :mod:`~bench.report.tables` (Tables 3, 4, 5 and the table of everything, with
:mod:`~bench.report.format` for their numbers and :mod:`~bench.report.context` for what each states),
:mod:`~bench.report.aggregates` (over tasks), :mod:`~bench.report.figures` and
:mod:`~bench.report.markdown` (REPORT.md) write them.
"""

from __future__ import annotations

from pathlib import Path

from bench.report import unknown
from bench.report.aggregates import aggregates
from bench.report.context import Context, order
from bench.report.figures import figures
from bench.report.markdown import declared_planners, report_markdown
from bench.report.tables import table3, table4, table5, table_planners
from bench.report.tradeoff import write_tradeoff
from bench.report.unknown import compares_radii
from bench.results.aggregate import STATS, aggregate
from bench.results.inputs import read_inputs
from bench.results.runs_csv import write_runs_csv
from planners.atomic import write_text


def write_report(experiment: str = "paper", out: str | Path = "results", records: str | Path | None = None,
                 stats: str = "t", current: bool = True) -> list[Path]:
    """Read the records (:func:`read_inputs`; ``current``: only those of the experiment file's cells) and
    write the tables, the aggregates, the figures and REPORT.md."""
    if stats not in STATS:
        raise ValueError(f"--stats must be one of {', '.join(STATS)}, got {stats!r}")
    out = Path(out)
    inp = read_inputs(experiment, out, records, current)
    recs = inp.records
    declared = declared_planners(experiment)
    rows = order(aggregate(recs), declared)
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
    trade = write_tradeoff(rows, ctx, out / "figures")
    figs += [p for p in trade if p.suffix == ".png"]
    written += figs + [p for p in trade if p.suffix != ".png"]
    if compares_radii(experiment):
        written += unknown.write(experiment, out, recs)
    rep = out / "REPORT.md"
    write_text(rep, report_markdown(ctx, tables, figs, out, agg))
    written.append(rep)
    return written
