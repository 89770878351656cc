"""The metrics of a run: the one list the runner, the records, runs.csv, the tables, ``check`` and the export
read.

Adding a metric: compute it per episode in ``envs/metrics.py`` (a field of ``EpisodeMetrics`` and a key of
``SUMMARY_KEYS``: the record's ``metrics`` then hold its mean over the episodes), then add one
:class:`Metric` line to :data:`METRICS` below. Its place in the tuple is its column in runs.csv and the
table of everything; ``title`` puts it in that table, ``episode`` keeps its per-episode values in the
record (and the marl-eval export), ``floor`` makes ``uavbench check`` compare it with the baseline.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    """One metric of a run: its key in a record's ``metrics`` and where it is shown."""

    name: str
    #: column title in the table of everything (``tables/planners.*``); None: not in that table
    title: str | None = None
    #: factor from the record's unit to the table's (100: a fraction shown in %)
    scale: float = 1.0
    #: decimals shown in the table (None: 3 significant digits)
    fixed: int | None = None
    #: the per-episode key in a record's ``episodes`` (None: the record keeps only the run's mean)
    episode: str | None = None
    #: the smallest difference of means ``uavbench check`` may fail (None: not checked; timings never are)
    floor: float | None = None
    #: the name in the marl-eval export (None: not exported)
    marl_eval: str | None = None
    #: False: not a column of runs.csv nor a per-seed value of the tables (derived, or kept per episode only)
    aggregated: bool = True
    #: True: computed by the report from the record (the quality score), not read from its ``metrics``
    derived: bool = False


METRICS: tuple[Metric, ...] = (
    Metric("coverage", "Coverage %", 100, 1, episode="coverage", floor=0.01, marl_eval="coverage"),
    Metric("quality", "Quality score", 1, 3, aggregated=False, derived=True),
    Metric("full_coverage_rate", "Full coverage %", 100, 0, episode="full_coverage", floor=0.05,
           marl_eval="full_coverage"),
    Metric("steps", "Steps", 1, 1, episode="steps", floor=1.0, marl_eval="steps"),
    Metric("makespan_ratio", "Makespan ratio", 1, 3, episode="makespan_ratio", floor=0.02,
           marl_eval="makespan_ratio"),
    Metric("collisions_obstacle", "Obstacle collisions", 1, 2, episode="collisions_obstacle", floor=0.5,
           marl_eval="collisions_obstacle"),
    Metric("collisions_uav", "UAV collisions", 1, 2, episode="collisions_uav", floor=0.5,
           marl_eval="collisions_uav"),
    Metric("nfz_entries", "NFZ entries", 1, 2, episode="nfz_entries", floor=0.5, marl_eval="nfz_entries"),
    Metric("revisits"),
    Metric("turns"),
    Metric("energy", "Energy", 1, 1, episode="energy", floor=2.0, marl_eval="energy"),
    Metric("episode_return", episode="episode_return", marl_eval="return"),
    Metric("decision_ms", "Decision (ms)", 1, None),
    Metric("plan_s", "Planning (s)", 1, None),
    Metric("fit_s", "Training/fit (s)", 1, 2),
    Metric("waits", episode="waits", aggregated=False),
)

#: what a table of runs aggregates over seeds, in the order of runs.csv's columns
AGGREGATED: tuple[str, ...] = tuple(m.name for m in METRICS if m.aggregated)
#: the per-episode values a record keeps (``episodes``)
EPISODE_KEYS: tuple[str, ...] = tuple(m.episode for m in METRICS if m.episode)
#: the table of everything's columns: (metric, title, scale, fixed decimals)
TABLE_COLUMNS: tuple[tuple[str, str, float, int | None], ...] = tuple(
    (m.name, m.title, m.scale, m.fixed) for m in METRICS if m.title)
#: ``uavbench check``'s metrics and floors
FLOORS: dict[str, float] = {m.name: m.floor for m in METRICS if m.floor is not None}
#: marl-eval name -> the per-episode key
MARL_EVAL_EPISODE: dict[str, str] = {m.marl_eval: m.episode for m in METRICS if m.marl_eval and m.episode}
#: marl-eval name -> the run's mean (a record read back from runs.csv has no episodes)
MARL_EVAL_MEAN: dict[str, str] = {m.marl_eval: m.name for m in METRICS if m.marl_eval}
