"""``uavbench export --format marl-eval``: an experiment's raw results in marl-eval's JSON layout.

marl-eval (Gorsane et al., NeurIPS 2022) reads one JSON object::

    {env_name: {task_name: {algorithm_name: {run_name: {
        "step_1": {"step_count": int, metric: [one value per evaluation episode], ...},
        "absolute_metrics": {metric: [one value per episode of the 10x evaluation], ...}}}}}}

Here ``env_name`` is ``uavbench``, a task is a test map with a UAV count (``e2_3uav``; with the action set
and reward appended where they vary), an algorithm is a registry name (``ppo``; a variant such as
``[planners.ppo_paper]`` by its own name; with the budget or train map appended where one has several), a
run is a seed (``run_0``). Every name is lower case, because marl-eval lower-cases the names it is asked for.
A record holds one evaluation, so every run has one step: ``step_count`` is the agent-steps trained
(learners) or 0. Metrics: ``coverage``, ``quality`` (the lower-bound score of :mod:`bench.stats`),
``full_coverage``, ``steps``, ``makespan_ratio``, ``energy``, ``collisions_obstacle``, ``collisions_uav``,
``nfz_entries`` and ``return``.

``absolute_metrics`` (marl-eval takes a run's last entry as its absolute metric, so every run has one) holds
the runner's re-evaluation of a learner's final policy with 10x the episodes where the record has it
(``UAVBENCH_ABSOLUTE=10 uavbench run ...``); otherwise the run's own evaluation, which the list lengths
tell apart (the cell's episodes, not 10x). Read from ``runs.csv`` (records not on disk) each list holds
one value: the run's mean over its episodes.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from bench.results import metrics
from bench.results.record import Record
from bench.stats import quality_score, record_scores
from planners.atomic import write_text

FORMATS = ("marl-eval",)
#: the order of the metrics in an export (as earlier exports had them); a new metric of
#: :data:`bench.results.metrics.METRICS` with a ``marl_eval`` name comes after these
_ORDER = ("coverage", "full_coverage", "steps", "makespan_ratio", "energy", "collisions_obstacle", "collisions_uav",
          "nfz_entries", "return")


def _ordered(names: dict[str, str]) -> dict[str, str]:
    rank = {m: i for i, m in enumerate(_ORDER)}
    return dict(sorted(names.items(), key=lambda kv: rank.get(kv[0], len(rank))))


#: marl-eval metric -> the episode's key in a record (``full_coverage`` is a bool there)
_EPISODE_METRICS = _ordered(metrics.MARL_EVAL_EPISODE)
#: the same, from a run's means (a record read back from runs.csv has no episodes)
_MEAN_METRICS = _ordered(metrics.MARL_EVAL_MEAN)
ENV_NAME = "uavbench"


def _finite(v: Any) -> float | None:
    f = float(v)
    return f if math.isfinite(f) else None  # strict JSON: no bare NaN


def episode_lists(episodes: list[dict[str, Any]]) -> dict[str, list[float | None]]:
    """Metric -> one value per episode."""
    out: dict[str, list[float | None]] = {m: [_finite(e[k]) for e in episodes] for m, k in _EPISODE_METRICS.items()
                                          if all(k in e for e in episodes)}
    out["quality"] = [_finite(quality_score(e["coverage"], e["makespan_ratio"])) for e in episodes]
    return out


def _mean_lists(rec: Record) -> dict[str, list[float | None]]:
    m = rec.metrics or {}
    out: dict[str, list[float | None]] = {name: [_finite(m[k])] for name, k in _MEAN_METRICS.items() if k in m}
    out["quality"] = [_finite(record_scores(rec)["quality"])]
    return out


def _names(records: list[Record]) -> tuple[dict[str, str], dict[str, str]]:
    """Record id -> algorithm name, record id -> task name (suffixes only where they tell runs apart)."""
    ok = [r for r in records if r.ok]
    per_planner: dict[str, set[tuple[Any, ...]]] = {}
    for r in ok:  # a variant by its own name (``[planners.ppo_paper]``), else the planner's
        per_planner.setdefault(r.cell.name, set()).add((r.cell.name, r.cell.train_map, r.cell.budget))
    vary = len({(r.cell.actions, r.cell.reward) for r in ok}) > 1
    stems = _map_names(sorted({r.cell.test_map for r in ok}))
    algs, tasks = {}, {}
    for r in ok:
        c = r.cell
        name = c.name
        same = per_planner[name]
        if len({x[2] for x in same}) > 1:
            name += f"_b{c.budget if c.budget is not None else 'default'}"
        if len({x[1] for x in same}) > 1:
            name += f"_on_{c.train_map}"
        task = f"{stems[c.test_map]}_{c.uavs}uav"
        if vary:
            task += f"_a{c.actions}_{c.reward}"
        algs[r.id], tasks[r.id] = name.lower().replace(",", "_"), task.lower()  # marl-eval refuses commas
    return algs, tasks


def _map_names(refs: list[str]) -> dict[str, str]:
    """Map reference -> its name in a task: the file's stem (``e2``), the whole reference where two maps share
    a stem (``a/m.txt``, ``b/m.txt``), so their runs never land in one task."""
    stems = {ref: Path(ref).stem for ref in refs}
    shared = {s for s in stems.values() if list(stems.values()).count(s) > 1}
    return {ref: ref.replace("/", "_").replace("\\", "_") if s in shared else s for ref, s in stems.items()}


def marl_eval(records: list[Record], env_name: str = ENV_NAME) -> dict[str, Any]:
    """The marl-eval object for the finished records (skipped ones are left out)."""
    algs, tasks = _names(records)
    env: dict[str, Any] = {}
    for r in sorted((r for r in records if r.ok), key=lambda r: r.cell.seed):
        eps = r.episodes or []
        metrics = episode_lists(eps) if eps else _mean_lists(r)
        trained = r.trained_steps
        step = {"step_count": int(trained) if r.cell.learns and isinstance(trained, int | float) else 0, **metrics}
        absolute = r.absolute or {}
        abs_metrics = episode_lists(absolute["episodes"]) if absolute.get("episodes") else metrics
        run = {"step_1": step, "absolute_metrics": abs_metrics}
        env.setdefault(tasks[r.id], {}).setdefault(algs[r.id], {})[f"run_{r.cell.seed}"] = run
    return {env_name.lower(): env}


def layout_problems(data: dict[str, Any]) -> list[str]:
    """What marl-eval's readers would trip on: algorithms of one task (or tasks) with other runs (none once
    :func:`rectangular` made it whole)."""
    problems = []
    for env, env_tasks in data.items():
        all_algs = {a for t in env_tasks.values() for a in t}
        for task, algs in env_tasks.items():
            missing = sorted(all_algs - set(algs))
            if missing:
                problems.append(f"{env}/{task}: no runs of {', '.join(missing)}")
            runs = {a: sorted(v) for a, v in algs.items()}
            first = next(iter(runs.values()))
            for a, rs in runs.items():
                if rs != first:
                    problems.append(f"{env}/{task}/{a}: runs {rs} differ from {first}")
    return problems


def rectangular(data: dict[str, Any]) -> list[str]:
    """Make ``data`` (in place) what marl-eval's ``DiagnoseData`` and ``create_matrices_for_rliable`` take: every
    algorithm on every task, the same runs everywhere, the same metrics in every entry and no empty (non-finite)
    value; one note per thing left out (a planner refused on a map, a failed seed, a metric without a value)."""
    notes = []
    for env, tasks in data.items():
        if not tasks:
            continue
        for alg in sorted({a for t in tasks.values() for a in t}):
            missing = [t for t, algs in tasks.items() if alg not in algs]
            if missing:
                notes.append(f"{env}: left out {alg}: no runs on {', '.join(missing)}")
                for algs in tasks.values():
                    algs.pop(alg, None)
        cells = [(t, a, runs) for t, algs in tasks.items() for a, runs in algs.items()]
        for run in sorted({r for *_, runs in cells for r in runs}, key=_run_order):
            lacking = [f"{a} on {t}" for t, a, runs in cells if run not in runs]
            if lacking:
                notes.append(f"{env}: left out {run} of every algorithm: {'; '.join(lacking[:3])} has no such run"
                             + (f" (and {len(lacking) - 3} more)" if len(lacking) > 3 else ""))
                for *_, runs in cells:
                    runs.pop(run, None)
        entries = [e for *_, runs in cells for steps in runs.values() for e in steps.values()]
        names = {m for e in entries for m in e if m != "step_count"}
        for m in sorted(names):
            if any(m not in e or any(v is None for v in e[m]) for e in entries):
                notes.append(f"{env}: left out metric {m}: not a number in every run")
                for e in entries:
                    e.pop(m, None)
    return notes


def _run_order(run: str) -> tuple[int, str]:
    tail = run.rpartition("_")[2]
    return (int(tail), run) if tail.isdigit() else (-1, run)


def export(experiment: str, out: str | Path, results: str | Path = "results", records: str | Path | None = None,
           fmt: str = "marl-eval", env_name: str = ENV_NAME) -> tuple[Path, dict[str, Any], list[str]]:
    """Write the export; return its path, the object written and notes (layout problems, absolute metrics)."""
    from bench.results.inputs import read_inputs

    if fmt not in FORMATS:
        raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    inp = read_inputs(experiment, results, records)
    data = marl_eval(inp.records, env_name)
    ok = [r for r in inp.records if r.ok]
    with_abs = sum(1 for r in ok if (r.absolute or {}).get("episodes"))
    notes = rectangular(data)
    notes.append(f"absolute_metrics: {with_abs} of {len(ok)} runs re-evaluated with more episodes; the others "
                 "repeat their own evaluation" + (" (per-run means from runs.csv)" if inp.from_csv else ""))
    path = write_text(Path(out), json.dumps(data, indent=1, allow_nan=False) + "\n")
    return path, data, notes


# ---- the command --------------------------------------------------------------------------------------
def cmd_export(args: argparse.Namespace) -> int:
    out = args.out or str(Path(args.results) / "export" / f"{Path(args.experiment).stem}.{args.format}.json")
    path, data, notes = export(args.experiment, out, args.results, args.records, args.format, args.env_name)
    for n in notes:
        print(f"note: {n}")
    n_runs = sum(len(runs) for tasks in data.values() for algs in tasks.values() for runs in algs.values())
    print(f"wrote {path} ({n_runs} runs)")
    return 0


def add_export(e: argparse.ArgumentParser, formats: tuple[str, ...] = FORMATS) -> None:
    """``uavbench export``'s options (``e`` is its parser; ``formats``: those the command writes)."""
    e.add_argument("experiment", nargs="?", default="paper", help="experiment name (default paper)")
    e.add_argument("--format", choices=formats, default="marl-eval",
                   help="marl-eval (JSON) or bundle (one archive: experiment, maps, records, tables, figures, "
                        "versions; uavbench report rebuilds the tables from it)")
    e.add_argument("--results", default="results", help="folder holding runs/ or tables/runs.csv (default results)")
    e.add_argument("--records", help="a folder of records or a runs.csv, instead of RESULTS/runs/NAME/records/")
    e.add_argument("--out", help="the file written (default RESULTS/export/NAME.FORMAT.json; a bundle: "
                   "RESULTS/export/NAME.tar.gz, or a .zip)")
    e.add_argument("--env-name", default=ENV_NAME, help=f"marl-eval environment name (default {ENV_NAME})")
    e.set_defaults(func=cmd_export)
