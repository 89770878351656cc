"""Episode metrics: one definition, computed by the simulator, for every planner.

=====================  =====================================================================
coverage               covered coverable cells / coverable cells, at the end of the episode
full_coverage          every coverable cell covered
full_coverage_step     the step at which that happened (None if it did not)
steps                  episode length in steps
lower_bound            makespan lower bound for the episode's starts (:meth:`Scenario.lower_bound`)
makespan_ratio         full_coverage_step / lower_bound; censored at i_max / lower_bound when
                       coverage is not full, so the mean over episodes is always defined
collisions_obstacle    blocked moves (obstacle or map border), summed over UAVs: crashes, never a declared wait
waits                  declared holds (``WAIT``) that held the UAV in place: a planner waiting on purpose
collisions_uav         UAV-UAV conflicts (same cell or swap), counted per UAV involved
nfz_entries            moves from outside into a no-fly zone
revisits               steps that end on an already covered cell (an idle UAV is not counted)
turns                  moves whose heading differs from the previous move's
energy                 total energy (see :class:`envs.config.EnergyConfig`); also per UAV
episode_return         sum of rewards over steps and UAVs; also per UAV
=====================  =====================================================================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

#: metrics averaged over episodes in a summary, in table order
SUMMARY_KEYS = ("coverage", "full_coverage_rate", "steps", "makespan_ratio", "collisions_obstacle",
                "collisions_uav", "waits", "nfz_entries", "revisits", "turns", "energy", "episode_return")


@dataclass
class EpisodeMetrics:
    coverage: float
    full_coverage: bool
    full_coverage_step: int | None
    steps: int
    lower_bound: int
    makespan_ratio: float
    collisions_obstacle: int
    collisions_uav: int
    nfz_entries: int
    revisits: int
    turns: int
    energy: float
    energy_per_uav: list[float] = field(default_factory=list)
    episode_return: float = 0.0
    return_per_uav: list[float] = field(default_factory=list)
    waits: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def summarize(episodes: list[EpisodeMetrics]) -> dict[str, float]:
    """Means over episodes of the :data:`SUMMARY_KEYS` (``full_coverage_rate`` = share of full episodes)."""
    if not episodes:
        raise ValueError("no episodes to summarize")
    out: dict[str, float] = {}
    for key in SUMMARY_KEYS:
        if key == "full_coverage_rate":
            vals = [float(e.full_coverage) for e in episodes]
        else:
            vals = [float(getattr(e, key)) for e in episodes]
        out[key] = float(np.mean(vals))
    return out


#: the episode metrics flattened into every step's infos as ``metric_<name>`` (the scalars of EpisodeMetrics)
METRIC_KEYS = ("coverage", "full_coverage", "full_coverage_step", "steps", "lower_bound", "makespan_ratio",
               "collisions_obstacle", "collisions_uav", "waits", "nfz_entries", "revisits", "turns", "energy",
               "episode_return")
#: their keys in infos
METRIC_NAMES = tuple(f"metric_{k}" for k in METRIC_KEYS)


def flat_metrics(m: EpisodeMetrics | None) -> dict[str, float]:
    """``metric_<name>`` -> float for :data:`METRIC_KEYS` (all 0 for ``None``: an episode still running;
    ``full_coverage_step`` -1 when full coverage was not reached)."""
    if m is None:
        return {f"metric_{k}": 0.0 for k in METRIC_KEYS}
    d = m.to_dict()
    if d["full_coverage_step"] is None:
        d["full_coverage_step"] = -1
    return {f"metric_{k}": float(d[k]) for k in METRIC_KEYS}
