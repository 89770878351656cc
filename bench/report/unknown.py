"""The unknown-map report: each planner against the sensor radius, from an experiment's runs.

``uavbench report EXPERIMENT --out OUT``, for an experiment whose planner entries compare sensor radii (an
entry's ``env.sensing``; none: the known map), writes beside its other tables, from its records:

- ``OUT/tables/sensing.md`` / ``.csv``: per planner and radius, over every map and seed, coverage,
  full-coverage rate, steps / lower bound (the makespan ratio, censored at ``i_max`` when coverage is not
  full), UAV and obstacle collisions, decision time (every replan included), mean ± the 95% Student-t
  half-width over runs (one run: one seed on one map, the mean of its episodes);
- ``OUT/figures/sensing.png``: the same against the radius, one line per planner.

The report of the folder above (``results/REPORT.md`` for ``results/unknown``) reads these two files into its
unknown-maps section (:func:`report_section`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from pathlib import Path
from typing import Any

from bench.results.inputs import read_inputs
from bench.results.record import Record
from bench.stats import t_interval
from planners.atomic import atomic_write, write_text

#: (metric, its column in the markdown, the factor of that column): sensing.csv holds the metrics' own units
#: (coverage and full-coverage rate as fractions, as every other table), the markdown shows percentages
METRICS = (("coverage", "Coverage %", 100.0), ("full_coverage_rate", "Full coverage %", 100.0),
           ("makespan_ratio", "Steps / LB", 1.0), ("collisions_uav", "UAV collisions", 1.0),
           ("collisions_obstacle", "Obstacle collisions", 1.0), ("decision_ms", "Decision + replan (ms)", 1.0))
RADII = ("1", "2", "3", "known")


def _sensing_of(experiment: str) -> dict[str, tuple[str, str]]:
    """variant -> (planner, radius) from the experiment file."""
    from bench.experiment import load_experiment

    exp = load_experiment(experiment)
    out = {}
    for spec in exp.planners:
        env = {**exp.env, **spec.env}
        out[spec.variant or spec.name] = (spec.name, str(env.get("sensing", "known")))
    return out


def _family(planner: str, radius: str) -> str:
    # the offline planners are the reference rows: they only ever play the known map
    from planners import PLANNERS

    try:
        offline = PLANNERS[planner].offline
    except (KeyError, ValueError):  # a plug-in not installed (or broken) where the report is built
        offline = False
    return f"{planner} (offline)" if offline else planner


def summarise(records: list[Record], experiment: str) -> list[dict[str, Any]]:
    """One row per (planner, radius) with the mean and half-width of every metric over the finished runs (the
    radius: the experiment entry's ``env.sensing``, else the record's)."""
    sensing = _sensing_of(experiment)
    groups: dict[tuple[str, str], list[Record]] = {}
    for r in records:
        if not r.ok:
            continue
        own = str((r.cell.env or {}).get("sensing", "known"))
        planner, radius = sensing.get(r.cell.name, (r.cell.planner, own))
        groups.setdefault((_family(planner, radius), radius), []).append(r)
    rows = []
    for (fam, radius), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], RADII.index(kv[0][1])
                                                                    if kv[0][1] in RADII else 99)):
        out: dict[str, Any] = {"planner": fam, "sensing": radius, "runs": len(rs),
                               "maps": len({r.cell.test_map for r in rs})}
        for key, _, _ in METRICS:
            vals = [float(r.metrics[key]) for r in rs if r.metrics and key in r.metrics]
            m, h = t_interval([v for v in vals if not math.isnan(v)])
            out[key], out[key + "_hw"] = m, h
        rows.append(out)
    return rows


def _fmt(m: float, h: float, digits: int) -> str:
    if math.isnan(m):
        return "—"
    return f"{m:.{digits}f}" if math.isnan(h) else f"{m:.{digits}f} ± {h:.{digits}f}"


def to_markdown(rows: list[dict[str, Any]]) -> str:
    head = "| Planner | Sensing | " + " | ".join(label for _, label, _ in METRICS) + " | Runs |"
    lines = [head, "|---|---:|" + "---:|" * len(METRICS) + "---:|"]
    digits = {"coverage": 1, "full_coverage_rate": 0, "makespan_ratio": 2, "collisions_uav": 2,
              "collisions_obstacle": 2, "decision_ms": 2}
    for r in rows:
        cells = [_fmt(r[k] * scale, r[k + "_hw"] * scale, digits[k]) for k, _, scale in METRICS]
        radius = "known map" if r["sensing"] == "known" else f"r = {r['sensing']}"
        lines.append(f"| {r['planner']} | {radius} | " + " | ".join(cells) + f" | {r['runs']} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict[str, Any]], path: Path) -> Path:
    from bench.report.figures import pyplot, save_png

    plt = pyplot()
    shown = [("coverage", "Coverage %"), ("makespan_ratio", "Steps / lower bound"),
             ("collisions_uav", "UAV collisions / episode"), ("decision_ms", "Decision + replan (ms)")]
    scale = {key: s for key, _, s in METRICS}
    fig, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 3.6))
    fams = sorted({r["planner"] for r in rows})
    present = [rad for rad in RADII if any(r["sensing"] == rad for r in rows)]
    xs = {rad: i for i, rad in enumerate(present)}
    for ax, (key, label) in zip(axes, shown, strict=True):
        for fam in fams:
            pts = sorted((xs[r["sensing"]], r[key] * scale[key], r[key + "_hw"] * scale[key]) for r in rows
                         if r["planner"] == fam and r["sensing"] in xs)
            if not pts:
                continue
            x, y, e = zip(*pts, strict=True)
            ax.errorbar(x, y, yerr=[0 if math.isnan(v) else v for v in e], marker="o", capsize=3, label=fam)
        ax.set_xticks(range(len(present)), [f"r={r}" if r != "known" else "known" for r in present])
        ax.set_title(label)
        if key == "decision_ms":
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Unknown maps: each planner against the sensor radius (mean, 95% t interval over runs)")
    fig.tight_layout()
    return save_png(fig, path)


def compares_radii(experiment: str) -> bool:
    """Whether some planner entry of the experiment plays an unknown map (then its report has these tables);
    False when the experiment file does not load (a report of records alone)."""
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            sensing = _sensing_of(experiment)
    except ValueError:
        return False
    return any(radius != "known" for _, radius in sensing.values())


def write(experiment: str = "unknown", out: str | Path = "results/unknown",
          records: list[Record] | None = None) -> list[Path]:
    """``OUT/tables/sensing.{md,csv}`` and ``OUT/figures/sensing.png`` from the experiment's records (read as
    ``uavbench report`` reads them, :func:`bench.results.inputs.read_inputs`, unless given)."""
    out = Path(out)
    if records is None:
        records = read_inputs(experiment, out).records
    rows = summarise(records, experiment)
    md = out / "tables" / "sensing.md"
    write_text(md, "### Unknown maps: planners against the sensor radius\n\n"
                  f"Experiment `{experiment}`; every planner over all its maps and seeds (one run: one seed on one "
                  "map, the mean of its episodes); mean ± half-width of the 95% Student-t interval over runs. "
                  "Steps / LB: the makespan ratio (censored at i_max when coverage is not full). Decision time "
                  "holds every replan of the online planners.\n\n" + to_markdown(rows))
    cs = out / "tables" / "sensing.csv"

    def rows_csv(fh: Any) -> None:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    atomic_write(cs, rows_csv)
    return [md, cs, figure(rows, out / "figures" / "sensing.png")]


def _lead(rows: list[dict[str, str]]) -> str:
    """One computed line: the learner against the frontier baseline at each radius both played."""
    by = {(r["planner"], r["sensing"]): r for r in rows}
    parts = []
    for rad in RADII[:-1]:
        ppo, fr = by.get(("ppo", rad)), by.get(("frontier", rad))
        if ppo and fr:
            parts.append(f"r = {rad}: PPO {100 * float(ppo['full_coverage_rate']):.0f}% of runs fully covered "
                         f"in {float(ppo['makespan_ratio']):.2f} x LB, frontier "
                         f"{100 * float(fr['full_coverage_rate']):.0f}% in {float(fr['makespan_ratio']):.2f} x LB")
    if not parts:
        return ""
    return "Learner against the classical online baseline (mean over runs): " + "; ".join(parts) + "."


def report_section(report_dir: str | Path, sub: str = "unknown") -> str:
    """results/REPORT.md's section on unknown maps, from ``REPORT_DIR/SUB/tables/sensing.{md,csv}`` (written by
    :func:`write`); empty when that experiment has not been reported there."""
    base = Path(report_dir) / sub
    md, cs = base / "tables" / "sensing.md", base / "tables" / "sensing.csv"
    if not (md.exists() and cs.exists()):
        return ""
    with open(cs, newline="") as f:
        rows = list(csv.DictReader(f))
    body = "\n".join(line for line in md.read_text().splitlines() if not line.startswith("### ")).strip()
    lines = ["## Unknown maps: planners against the sensor radius", "",
             f"From [{sub}/REPORT.md]({sub}/REPORT.md) (`uavbench run {sub} --out {base.as_posix()}`, "
             f"then `uavbench report {sub} --out {base.as_posix()}`; docs/unknown.md). The offline rows plan with the "
             "whole map in hand.", "",
             body, ""]
    lead = _lead(rows)
    if lead:
        lines += [lead, ""]
    if (base / "figures" / "sensing.png").exists():
        lines += [f"![sensing]({sub}/figures/sensing.png)", "",
                  f"Files: [sensing.csv]({sub}/tables/sensing.csv), [sensing.md]({sub}/tables/sensing.md)", ""]
    return "\n".join(lines)
