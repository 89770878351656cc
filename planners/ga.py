"""``ga``: a single-objective genetic algorithm on DEAP over multiple-TSP tours (see :mod:`planners.tours`).

Encoding: one permutation of the ``N`` target cells and ``U - 1`` separators (UAV ``k`` flies the ``k``-th
run, leg by leg along shortest paths), so every genome covers the whole map. Fitness (minimised)::

    w_coverage * uncovered + w_time * makespan + w_balance * rms_length + w_energy * energy
        + w_collision * conflicts

``uncovered``: targets reached after ``i_max``; ``makespan``: the longest tour in steps (mission time);
``rms_length``: the root-mean-square tour length, which falls whenever a cell moves from a long tour to a
shorter one, so it guides the search across the plateaus of the makespan; ``energy``: moves and turns of
all tours; ``conflicts``: UAV-UAV conflicts of the tours flown without waiting. A whole generation is
evaluated in one vectorised call.

Loop: the population starts from the tours of a step-by-step greedy flight (``TourModel.greedy_genome``,
the ``greedy`` reference planner's rule without its collision handling; ``greedy_seed``), earliest-UAV
nearest-neighbour tours (jittered) and their mutants, each re-ordered as flown. Each generation draws
parents by tournament, makes ``offspring`` children by order crossover (probability ``cx_prob``), a tail
exchange between two UAVs' tours (2-opt*, ``tail_prob``) and
1..``mut_moves`` moves of inversion / relocation / swap, most of them aimed at grid neighbours
(``guided``), and keeps the best ``population`` distinct genomes of parents and children ((mu + lambda)
survival). Every ``normalise_every`` generations the 4 best genomes are also re-ordered as they are flown
(:meth:`TourModel.normalise`: a target crossed on the way is taken when crossed), a Lamarckian step that
lets the tour length see what the flight skips.

Flown plan: the ``final_check`` best genomes, and the greedy flight's tours of the first population
(``greedy_seed``; on a map planned on blocks also ``darp``'s partition as tours of blocks, which is seeded
too), are timed collision-free by :func:`planners.tours.schedule`; the one that reaches full
coverage first is flown (ties: fewer forced collisions, then less energy, then the better fitness).

DEAP supplies the toolbox (the operator registry) and the statistics/logbook (``self.logbook``). Its own
operators (``tools.cxOrdered``, ``tools.selTournament``, ``algorithms.eaSimple``) draw from the global
``random`` module (DEAP #624), so the ones registered here take the planner's seeded
``numpy.random.Generator`` instead (one per plan, from the seed and the starts): the same seed gives the
same plan, and no global random state is touched. ``fit(budget)`` sets the number of generations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from deap import base, tools

from planners.search import Found, SearchPlanner, append_missing
from planners.settings import PlannerSettings, setting
from planners.tours import TourModel, cx_ordered, mut_tail_exchange, mutate_batch

#: the most generations a plan may take (``fit(budget)`` included): about a minute per thousand on E1
MAX_GENERATIONS = 100_000


@dataclass(frozen=True)
class GASettings(PlannerSettings):
    """``ga``'s settings. The population is held as (population + offspring) x tour-length integers: the sizes
    are bounded so that it fits memory."""

    population: int = setting(32, "genomes kept per generation", 4, 4096)
    generations: int = setting(60, "generations (fit(budget) overrides)", 0, MAX_GENERATIONS)
    offspring: int = setting(64, "children per generation", 1, 16384)
    cx_prob: float = setting(0.2, "probability that a child comes from order crossover", 0.0, 1.0)
    tail_prob: float = setting(0.1, "probability of a tail exchange between two UAVs' tours (2-opt*) per child",
                               0.0, 1.0)
    mut_moves: int = setting(2, "at most this many inversion/relocation/swap moves per child", 1, 1000)
    guided: float = setting(0.8, "share of mutation moves aimed at grid neighbours (see tours.mutate_batch)", 0.0,
                            1.0)
    tournament: int = setting(3, "tournament size of parent selection (at most the population)", 1, 4096)
    n_seeds: int = setting(6, "nearest-neighbour constructions in the first population (the rest: their mutants)",
                           1, 4096)
    normalise_every: int = setting(5, "every so many generations the 4 best genomes are re-ordered as flown", 1,
                                   MAX_GENERATIONS)
    greedy_seed: bool = setting(True, "add the tours of a step-by-step greedy flight to the first population")
    n_insertion: int = setting(0, "farthest-first insertion constructions added to the first population", 0, 4096)
    final_check: int = setting(8, "best genomes timed collision-free at the end; the best of them is flown", 1,
                               4096)
    w_coverage: float = setting(100.0, "fitness weight per target reached after i_max", 0.0, 1e9)
    w_time: float = setting(1.0, "fitness weight per step of makespan", 0.0, 1e9)
    w_balance: float = setting(0.5, "fitness weight per step of the root-mean-square tour length (guides across "
                               "makespan plateaus)", 0.0, 1e9)
    w_energy: float = setting(0.02, "fitness weight per unit of energy (moves + turns, all UAVs)", 0.0, 1e9)
    w_collision: float = setting(1.0, "fitness weight per UAV-UAV conflict before timing", 0.0, 1e9)

    def validate(self) -> None:
        for key, lo in (("tournament", 1), ("final_check", 1), ("n_insertion", 0), ("n_seeds", 1)):
            if not lo <= getattr(self, key) <= self.population:
                raise ValueError(f"{key} must lie in {lo}..population, got {getattr(self, key)}")


class GAPlanner(SearchPlanner):
    """Genetic algorithm (DEAP) over per-UAV cell tours; weighted single objective."""

    name = "ga"
    label = "GA (DEAP, tours)"
    max_budget = MAX_GENERATIONS
    Settings = GASettings
    settings: GASettings
    trivial_info = {"n_evals": 0, "generations": 0}

    def __init__(self, config: Any, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        self._models: dict[tuple[int, ...], TourModel] = {}
        self.logbook: tools.Logbook | None = None

    def model(self, starts: np.ndarray) -> TourModel:
        key = tuple(int(s) for s in starts)
        if key not in self._models:
            self._models[key] = TourModel(self.scenario, starts)
        return self._models[key]

    def fitness(self, tm: TourModel, G: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        s = self.settings
        ev = tm.evaluate(G, conflicts=s.w_collision > 0)
        rms = np.sqrt((ev["lengths"].astype(np.float64) ** 2).mean(1))
        f = (s.w_coverage * ev["uncovered"] + s.w_time * ev["makespan"] + s.w_balance * rms
             + s.w_energy * ev["energy"] + s.w_collision * ev["conflicts"])
        return f.astype(np.float64), ev

    def toolbox(self, tm: TourModel, rng: np.random.Generator) -> base.Toolbox:
        """DEAP's operator registry, every operator drawing from ``rng`` (the plan's generator)."""
        s = self.settings
        tb = base.Toolbox()
        tb.register("evaluate", self.fitness, tm)
        tb.register("mate", cx_ordered, rng=rng)
        tb.register("exchange", mut_tail_exchange, rng=rng, n_targets=tm.N)
        tb.register("mutate", mutate_batch, rng=rng, n_moves=s.mut_moves, nbr=tm.nbr,
                    guided=float(s.guided))

        def select(fit: np.ndarray, k: int) -> np.ndarray:
            draw = rng.integers(0, len(fit), (k, s.tournament))
            return draw[np.arange(k), np.argmin(fit[draw], 1)]

        tb.register("select", select)
        return tb

    def search(self, tm: TourModel, starts: np.ndarray, anchor: np.ndarray | None) -> Found:
        s = self.settings
        # one generator per plan, derived from the seed and the starts: same seed + starts, same plan
        rng = np.random.default_rng([self.seed, *(int(s) for s in starts)])
        P = s.population
        tb = self.toolbox(tm, rng)
        stats = tools.Statistics()
        stats.register("min", np.min)
        stats.register("median", np.median)
        log = tools.Logbook()
        log.header = ["gen", "evals", "min", "median"]
        G, n_seeds = self.seed_population(tm, rng, P, anchor, tb.mutate, s.n_insertion)
        greedy_g = G[0].copy() if s.greedy_seed else None  # flown at the end too: never worse than it
        fit, _ = tb.evaluate(G)
        log.record(gen=0, evals=len(G), **stats.compile(fit))
        seed_best = float(fit[:n_seeds].min())
        n_evals = len(G)
        G, fit, n_more = self.generations(tm, tb, rng, G, fit, log, stats)
        self.logbook = log
        # the flown plan: the best few, then the greedy flight's tours and the anchor
        cand = G[np.argsort(fit, kind="stable")[: s.final_check]]
        cand, _ = append_missing(cand, greedy_g)
        cand, _ = append_missing(cand, anchor)
        _, ev = tb.evaluate(cand)

        def summary(j: int) -> dict[str, Any]:
            return dict(n_evals=int(n_evals + n_more), generations=s.generations, population=P,
                        fitness_seed=round(seed_best, 3), fitness_best=round(float(fit.min()), 3),
                        tour_makespan=int(ev["makespan"][j]), tour_conflicts=int(ev["conflicts"][j]))

        return Found(cand, ev["energy"], summary)

    def generations(self, tm: TourModel, tb: base.Toolbox, rng: np.random.Generator, G: np.ndarray,
                    fit: np.ndarray, log: tools.Logbook, stats: tools.Statistics) -> tuple[
                        np.ndarray, np.ndarray, int]:
        """The generations: tournament, crossover, tail exchange, mutation, (mu + lambda) survival, and every
        ``normalise_every`` generations the 4 best re-ordered as flown. Returns the last population, its
        fitness and the evaluations made."""
        s = self.settings
        P, n_off, n_evals = s.population, s.offspring, 0
        for gen in range(1, s.generations + 1):
            par = tb.select(fit, 2 * n_off)
            kids = G[par[:n_off]].copy()
            for i in np.flatnonzero(rng.random(n_off) < float(s.cx_prob)):
                kids[i] = tb.mate(kids[i], G[par[n_off + i]])
            for i in np.flatnonzero(rng.random(n_off) < float(s.tail_prob)):
                kids[i] = tb.exchange(kids[i])
            kids = tb.mutate(kids)
            kfit, _ = tb.evaluate(kids)
            n_evals += n_off
            if gen % s.normalise_every == 0:  # Lamarckian step: best genomes in flown order
                top = np.argsort(fit, kind="stable")[:4]
                norm = np.stack([tm.normalise(G[i]) for i in top])
                nfit, _ = tb.evaluate(norm)
                n_evals += len(norm)
                kids, kfit = np.concatenate([kids, norm]), np.concatenate([kfit, nfit])
            G, fit = _survive(np.concatenate([G, kids]), np.concatenate([fit, kfit]), P)
            log.record(gen=gen, evals=n_off, **stats.compile(fit))
        return G, fit, n_evals


def _survive(G: np.ndarray, fit: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` best distinct genomes (stable order: earlier ones win ties)."""
    order = np.argsort(fit, kind="stable")
    seen: set[bytes] = set()
    keep: list[int] = []
    for i in order:
        b = G[i].tobytes()
        if b in seen:
            continue
        seen.add(b)
        keep.append(int(i))
        if len(keep) == k:
            break
    if len(keep) < k:  # fewer distinct genomes than slots: fill with the best duplicates
        keep += [int(i) for i in order if int(i) not in keep][: k - len(keep)]
    idx = np.asarray(keep)
    return G[idx], fit[idx]
