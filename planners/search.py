"""The shared skeleton of the tour search planners (``ga`` on DEAP, ``moead`` on pymoo): a template method.

:meth:`SearchPlanner._plan` does what every search does, and a subclass implements only :meth:`search`:

1. the tour model of the starts (:class:`planners.tours.TourModel`); with fewer than 2 targets there is
   nothing to search: the one tour is timed and flown (:attr:`trivial_info` says so);
2. on a map planned on blocks, ``darp``'s partition as tours of blocks (the *anchor*: seeded, and flown when
   best); at the end ``darp``'s own walks of that partition (one per part) are flown instead of the search's
   best when they cover sooner, so on blocks a search is never slower than ``darp`` (``info["flown"]``);
3. :meth:`search` (the subclass): the first population from :meth:`seed_population`, the generations, and
   the candidates to fly (:class:`Found`);
4. "time the best few, fly the best" (:meth:`fly_best`): each candidate timed collision-free by
   :func:`planners.tours.schedule` and checked in the simulator (:func:`planners.flight_check.check_schedule`,
   repaired where it collides); the one that reaches full coverage first is flown (ties: fewer forced
   collisions, then less energy, then the candidates' order); off blocks, ``greedy``'s own flight instead
   when it covers sooner, so a search is never slower than greedy.

Settings are checked once, before any work, by the subclass's settings dataclass (ranges and cross-field
rules, :meth:`planners.settings.PlannerSettings.validate`); the tour tables' size by the planner
(:func:`planners.tours.check_size`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from planners.base import OfflinePlanner
from planners.flight_check import check_schedule, greedy_schedule
from planners.tours import Schedule, TourModel, check_size, schedule


@dataclass
class Found:
    """What a search hands back: the genomes to time and fly, a tie-break key each (energy), and what to
    report for the one flown (``summary(j)`` -> ``info`` entries)."""

    candidates: np.ndarray  #: (k, L) genomes, best first
    energy: np.ndarray  #: (k,) the energy of each (the tie-break after makespan and forced collisions)
    summary: Callable[[int], dict[str, Any]] = field(default=lambda j: {})


def append_missing(cand: np.ndarray, g: np.ndarray | None) -> tuple[np.ndarray, bool]:
    """``cand`` with genome ``g`` appended when it is not among them yet (and whether it was)."""
    if g is None or (cand == g).all(1).any():
        return cand, False
    return np.concatenate([cand, g[None]]), True


class SearchPlanner(OfflinePlanner):
    """Base of the tour search planners (module docstring); subclasses implement :meth:`search`."""

    #: ``info`` of a plan with nothing to search (fewer than 2 targets)
    trivial_info: ClassVar[dict[str, Any]] = {}

    #: the subclass's settings (``GASettings``, ``MOEADSettings``): every search has ``generations``,
    #: ``n_seeds`` and ``greedy_seed``
    settings: Any

    def __init__(self, config: Any, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        check_size(self.scenario, self.name)  # refuse a map too large for the tour tables before any work

    def _fit(self, budget: int | None) -> None:
        if budget is not None:
            self.settings = self.settings.updated(generations=int(budget))

    # ---- the template -----------------------------------------------------------------------------
    def model(self, starts: np.ndarray) -> TourModel:
        """The tour model of these starts."""
        return TourModel(self.scenario, starts)

    def _plan(self, starts: np.ndarray) -> np.ndarray:
        tm = self.model(starts)
        if tm.N < 2:  # nothing to optimise
            sch = schedule(tm, tm.decode(np.arange(tm.L)))
            self.info.update(self.trivial_info)
            return sch.actions
        # a map on blocks: darp's partition as tours of blocks, in the first population and flown at the end
        anchor = tm.normalise(tm.blocks.partition_genome(tm)) if tm.blocks is not None else None
        found = self.search(tm, starts, anchor)
        best, j = self.fly_best(tm, found.candidates, found.energy)
        self.info.update(found.summary(j))
        if tm.blocks is not None:  # the anchor flown as darp flies it (a walk per part), when that is sooner
            walked = tm.blocks.partition_schedule(tm)
            if walked is not None:
                walked = check_schedule(self.scenario, starts, walked)
            flown = walked is not None and walked.rank < best.rank
            best = walked if flown else best
            self.info["flown"] = "darp's walks of the anchor" if flown else "the search's best"
        else:  # the greedy planner's own flight, when it covers sooner: never slower than greedy
            greedy = greedy_schedule(self.config, starts)
            flown = greedy is not None and greedy.rank < best.rank
            best = greedy if flown and greedy is not None else best
            self.info["flown"] = "greedy's flight" if flown else "the search's best"
        self.info.update(scheduled_makespan=best.full_step, waits=best.waits, repaired=best.repaired)
        return best.actions

    def search(self, tm: TourModel, starts: np.ndarray, anchor: np.ndarray | None) -> Found:
        """The search proper (the subclass): the genomes to fly, best first."""
        raise NotImplementedError

    def seed_population(self, tm: TourModel, rng: np.random.Generator, size: int, anchor: np.ndarray | None,
                        mutate: Callable[[np.ndarray], np.ndarray], n_insertion: int = 0) -> tuple[np.ndarray, int]:
        """The first population of ``size`` genomes and how many are constructions: the greedy flight's tours
        (``greedy_seed``), ``n_seeds`` nearest-neighbour tours (jittered), ``n_insertion`` farthest-first
        insertions, the anchor, then ``mutate``\\ d copies of them; each re-ordered as flown."""
        seeds = tm.seed_genomes(rng, min(self.settings.n_seeds, size))
        if self.settings.greedy_seed:
            seeds = np.concatenate([tm.greedy_genome()[None], seeds])[:size]
        if n_insertion:
            seeds = np.concatenate([seeds, tm.insertion_genomes(rng, n_insertion, jitter=2.0)])[:size]
        if anchor is not None:
            seeds = np.concatenate([seeds[: size - 1], anchor[None]])
        G = np.concatenate([seeds, mutate(seeds[np.arange(size - len(seeds)) % len(seeds)])])
        return np.stack([tm.normalise(g) for g in G]), len(seeds)

    @staticmethod
    def fly_best(tm: TourModel, cand: np.ndarray, energy: np.ndarray) -> tuple[Schedule, int]:
        """Time every candidate collision-free and pick the one to fly: the earliest full coverage as the
        simulator flies it (:func:`planners.flight_check.check_schedule`), then fewer forced collisions, then
        more cells covered, then less energy, then the first. Returns its schedule and index."""
        best, best_key, best_j = None, None, -1
        for j, g in enumerate(cand):
            sch = check_schedule(tm.sc, tm.starts, schedule(tm, tm.decode(g)))
            key = (*sch.rank, float(energy[j]), j)
            if best_key is None or key < best_key:
                best, best_key, best_j = sch, key, j
        assert best is not None
        return best, best_j
