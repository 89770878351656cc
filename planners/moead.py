"""``moead``: multi-objective tours with pymoo's MOEA/D (the parallel variant), over the tour encoding of
:mod:`planners.tours`.

Objectives (all minimised, normalised so that 1 is a natural scale):

=====  ====================================  ==========================================================
f1     mission time                          longest tour (steps) / makespan lower bound; coverage is full
                                             unless a tour runs past ``i_max``, so f1 also stands for it
f2     energy                                moves and turns of all tours / (number of targets x move energy)
f3     collisions                            UAV-UAV conflicts of the tours flown without waiting / U
=====  ====================================  ==========================================================

Algorithm: ``ParallelMOEAD`` (pymoo 0.6.2) with Das-Dennis reference directions (``n_partitions``),
Tchebicheff decomposition, neighbourhood mating; operators are the tour operators of :mod:`planners.tours`
(order crossover, tail exchange between two tours, inversion / relocation / swap moves aimed at grid
neighbours) wrapped as pymoo operators that draw from pymoo's seeded generator; the first population comes
from the greedy-flight tours (``greedy_seed``), nearest-neighbour tours and their mutants, each re-ordered
as flown (:meth:`TourModel.normalise`).
**Behaviour change from the classic MOEA/D** (pymoo's ``MOEAD``): instead of
breeding and evaluating one offspring at a time and replacing at once, ``ParallelMOEAD`` breeds one
offspring per subproblem from the population as it is at the start of a generation, evaluates the whole
batch in one vectorised ``Problem._evaluate`` call, then does the neighbourhood replacements in order; so
an offspring cannot use a parent improved earlier in the same generation. pymoo's MOEA/D takes no
constraints, hence collisions are an objective, not a constraint.

The Pareto front kept (``self.front``, summarised in ``info``) is the non-dominated set of *every* genome
evaluated during the run (an external archive), not only of the last population. Its hypervolume is
computed with pymoo's ``HV`` in the normalised space against the reference point ``hv_ref`` (default
(2, 2, 2): twice the lower bound, twice one move per target, two conflicts per UAV).

**Flown plan** (the documented rule): the ``final_check`` front members with the smallest f1 (ties: f3,
then f2), and the greedy flight's tours of the first population (``greedy_seed``), are timed
collision-free by :func:`planners.tours.schedule`; the one that reaches full coverage first is flown
(ties: fewer forced collisions, then less energy, then the front's order). ``fit(budget)`` sets the generations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from pymoo.algorithms.moo.moead import ParallelMOEAD
from pymoo.core.crossover import Crossover
from pymoo.core.mutation import Mutation
from pymoo.core.problem import Problem
from pymoo.core.sampling import Sampling
from pymoo.decomposition.tchebicheff import Tchebicheff
from pymoo.indicators.hv import HV
from pymoo.optimize import minimize
from pymoo.util.ref_dirs import get_reference_directions

from planners.search import Found, SearchPlanner, append_missing
from planners.settings import PlannerSettings, Setting, setting
from planners.tours import TourModel, cx_ordered, mut_tail_exchange, mutate_batch


def non_dominated(F: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of ``F`` (minimisation); of equal rows only the first is kept."""
    F = np.ascontiguousarray(F, np.float64)
    return np.flatnonzero(_non_dominated_mask(F))


@njit(cache=True, nogil=True)
def _non_dominated_mask(F):  # pragma: no cover - compiled
    n, m = F.shape
    keep = np.ones(n, np.bool_)
    for j in range(n):
        for i in range(n):
            if i == j:
                continue
            le, lt, eq = True, False, True
            for o in range(m):
                if F[i, o] > F[j, o]:
                    le = False
                    break
                if F[i, o] < F[j, o]:
                    lt = True
                if F[i, o] != F[j, o]:
                    eq = False
            if le and lt:  # i dominates j
                keep[j] = False
                break
            if le and eq and i < j:  # an earlier equal row
                keep[j] = False
                break
    return keep


def non_dominated_numpy(F: np.ndarray) -> np.ndarray:
    """:func:`non_dominated` in vectorised numpy (the reference it is tested against)."""
    F = np.asarray(F, np.float64)
    le = (F[:, None, :] <= F[None, :, :]).all(2)
    lt = (F[:, None, :] < F[None, :, :]).any(2)
    dominated = (le & lt).any(0)
    n = len(F)
    same = (F[:, None, :] == F[None, :, :]).all(2) & (np.arange(n)[:, None] < np.arange(n)[None, :])
    dup = same.any(0)
    return np.flatnonzero(~dominated & ~dup)


def parallel_moead(ref_dirs: np.ndarray, n_neighbors: int, prob_neighbor_mating: float, generations: int,
                   rs: np.random.Generator, sample: Any, crossover: Any, mutate: Any, evaluate: Any) -> None:
    """pymoo 0.6.2's ``ParallelMOEAD`` with Tchebicheff decomposition, as ``minimize(..., seed=)`` runs it,
    on plain arrays: the same random draws in the same order (so the same genomes, front and plan), without
    pymoo's per-individual objects, which took most of the time (the replacement step alone read every
    neighbour's objectives through ``Population.get``). Per generation: a random order of the
    subproblems, two parents each from its neighbourhood (``prob_neighbor_mating``, else from the whole
    population), ``crossover`` (``X`` (2, n, L) -> (n, L)) then ``mutate`` of the batch, one ``evaluate``
    call, the ideal point updated, then the neighbourhood replacements in that order (an offspring replaces
    each neighbour whose Tchebicheff value it improves). ``evaluate`` is called for its side effects too
    (the caller's archive)."""
    from scipy.spatial.distance import cdist

    n = len(ref_dirs)
    neighbors = np.argsort(cdist(ref_dirs, ref_dirs), axis=1, kind="quicksort")[:, :n_neighbors]
    X = np.asarray(sample(rs), np.int64)
    F = np.array(evaluate(X), np.float64)
    ideal = F.min(0)
    for _ in range(generations):
        indices = rs.permutation(n)[:n]
        par = np.full((n, 2), -1, np.int64)
        for k in range(n):  # NeighborhoodSelection
            if rs.random() < prob_neighbor_mating:
                par[k] = rs.choice(neighbors[indices[k]], 2, replace=False)
            else:
                par[k] = rs.permutation(n)[:2]
        rs.random(n)  # Crossover.do: whether to cross (prob 1: always)
        Y = np.asarray(crossover(np.stack([X[par[:, 0]], X[par[:, 1]]]), rs), np.int64)
        Y = np.asarray(mutate(Y, rs), np.int64)
        rs.random(size=n)  # Mutation.do: whether to mutate (prob 1: always)
        FY = np.asarray(evaluate(Y), np.float64)
        ideal = np.minimum(ideal, FY.min(0))
        _replace(X, F, Y, FY, neighbors, indices, ref_dirs, ideal)


@njit(cache=True, nogil=True)
def _replace(X, F, Y, FY, neighbors, indices, ref_dirs, ideal):  # pragma: no cover - compiled
    """MOEA/D's neighbourhood replacements in order (later ones see earlier ones): offspring ``k`` replaces
    each neighbour of subproblem ``indices[k]`` whose Tchebicheff value ``max |F - ideal| * w`` it lowers
    (pymoo's ``MOEAD._replace``, the same arithmetic)."""
    n_obj = F.shape[1]
    for k in range(len(indices)):
        nb = neighbors[indices[k]]
        better = np.zeros(len(nb), np.bool_)
        for a in range(len(nb)):  # decide against the population as it is before this offspring
            i = nb[a]
            fv = -np.inf
            off = -np.inf
            for o in range(n_obj):
                w = ref_dirs[i, o]
                fv = max(fv, abs(F[i, o] - ideal[o]) * w)
                off = max(off, abs(FY[k, o] - ideal[o]) * w)
            better[a] = off < fv
        for a in range(len(nb)):
            if better[a]:
                X[nb[a]] = Y[k]
                F[nb[a]] = FY[k]


@dataclass(frozen=True)
class MOEADSettings(PlannerSettings):
    """``moead``'s settings. ``n_partitions`` p gives (p + 1)(p + 2) / 2 subproblems (the population); 30: 496,
    every one evaluated per generation, and the archive's non-dominated sort is quadratic in its size, so
    larger is refused."""

    n_partitions: int = setting(8, "Das-Dennis partitions of the 3 objectives (8: 45 subproblems, the population)",
                                1, 30)
    generations: int = setting(250, "generations (fit(budget) overrides)", 0, 100_000)
    n_neighbors: int = setting(10, "neighbourhood size of each subproblem (at most the number of subproblems)", 2,
                               496)
    prob_neighbor_mating: float = setting(0.9, "probability to mate inside the neighbourhood", 0.0, 1.0)
    cx_prob: float = setting(0.2, "probability of order crossover (else the first parent is mutated alone)", 0.0,
                             1.0)
    tail_prob: float = setting(0.1, "probability of a tail exchange between two UAVs' tours (2-opt*) per child",
                               0.0, 1.0)
    mut_moves: int = setting(2, "at most this many mutation moves per child", 1, 1000)
    guided: float = setting(0.8, "share of mutation moves aimed at grid neighbours", 0.0, 1.0)
    greedy_seed: bool = setting(True, "add the tours of a step-by-step greedy flight to the first population")
    n_seeds: int = setting(6, "nearest-neighbour constructions in the first population (at most the number of "
                           "subproblems)", 1, 496)
    final_check: int = setting(8, "front members timed collision-free; the best of them is flown", 1, 4096)
    hv_ref: tuple[float, float, float] = setting(
        (2.0, 2.0, 2.0), "hypervolume reference point in the normalised objectives (twice the lower bound, twice "
        "one move per target, two conflicts per UAV)", items=Setting(0.0, 1e9, lo_open=True, kind=float),
        length=(3, 3))
    engine: str = setting("numpy", "numpy: pymoo's ParallelMOEAD loop on arrays (same draws, same plan); pymoo: "
                          "pymoo's own loop (slower; the reference the numpy one is tested against)",
                          choices=("numpy", "pymoo"))

    @property
    def n_subproblems(self) -> int:
        """The number of subproblems (the population): (p + 1)(p + 2) / 2 for ``n_partitions`` p."""
        return (self.n_partitions + 1) * (self.n_partitions + 2) // 2

    def validate(self) -> None:
        n_dirs = self.n_subproblems
        if not 2 <= self.n_neighbors <= n_dirs:
            raise ValueError(f"n_neighbors must lie in 2..{n_dirs} (the number of subproblems), got "
                             f"{self.n_neighbors}")
        if not 1 <= self.n_seeds <= n_dirs:
            raise ValueError(f"n_seeds must lie in 1..{n_dirs}, got {self.n_seeds}")


class MOEADPlanner(SearchPlanner):
    """MOEA/D (pymoo) over per-UAV cell tours: mission time, energy and collisions."""

    name = "moead"
    label = "MOEA/D (pymoo, tours)"
    max_budget = 100_000
    Settings = MOEADSettings
    settings: MOEADSettings
    trivial_info = {"n_evals": 0, "hypervolume": 0.0, "front_size": 0}

    def __init__(self, config: Any, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        self.front: dict[str, np.ndarray] = {}

    def objectives(self, tm: TourModel, G: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(P, 3) normalised objectives of genomes ``G`` and the raw evaluation."""
        ev = tm.evaluate(G)
        F = np.stack([ev["makespan"] / tm.lower_bound, ev["energy"] / (max(tm.N, 1) * tm.move_energy),
                      ev["conflicts"] / tm.U], 1).astype(np.float64)
        return F, ev

    def search(self, tm: TourModel, starts: np.ndarray, anchor: np.ndarray | None) -> Found:
        s = self.settings
        seed = int(np.random.SeedSequence([self.seed, *(int(s) for s in starts)]).generate_state(1)[0])
        ref_dirs = get_reference_directions("das-dennis", 3, n_partitions=s.n_partitions)
        problem = Tours(self, tm)
        sampling, crossover, mutation = SeedSampling(self, tm, anchor), OX(float(s.cx_prob)), TourMutation(tm, s)
        if s.engine == "pymoo":
            algo = ParallelMOEAD(ref_dirs, n_neighbors=s.n_neighbors, decomposition=Tchebicheff(),
                                 prob_neighbor_mating=float(s.prob_neighbor_mating), sampling=sampling,
                                 crossover=crossover, mutation=mutation)
            # generation 0 only evaluates the first population; pymoo counts it as generation 1
            minimize(problem, algo, ("n_gen", s.generations + 1), seed=seed, verbose=False)
        else:  # the same algorithm and random draws on plain arrays (see parallel_moead)

            def evaluate(X: np.ndarray) -> np.ndarray:
                out: dict[str, Any] = {}
                problem._evaluate(X, out)
                return np.asarray(out["F"])

            parallel_moead(ref_dirs, s.n_neighbors, float(s.prob_neighbor_mating), s.generations,
                           np.random.default_rng(seed), lambda r: sampling._do(problem, len(ref_dirs), random_state=r),
                           lambda X, r: crossover._do(problem, X, random_state=r)[0],
                           lambda X, r: mutation._do(problem, X, random_state=r), evaluate)
        return self.flown_candidates(tm, problem, anchor, len(ref_dirs))

    def flown_candidates(self, tm: TourModel, problem: Tours, anchor: np.ndarray | None, population: int) -> Found:
        """The archive's front members with the smallest f1 (ties: f3, then f2), then the greedy flight's
        tours (the first population's first) and the anchor, each with its objectives (the energy f2 breaks
        ties)."""
        s = self.settings
        X, F = problem.archive_X, problem.archive_F
        order = np.lexsort((F[:, 1], F[:, 2], F[:, 0]))[: s.final_check]
        cand, cand_f = X[order], F[order]
        extra = [tm.normalise(tm.greedy_genome())] if s.greedy_seed else []
        for g in [*extra, anchor]:
            cand, added = append_missing(cand, g)
            if added:
                cand_f = np.concatenate([cand_f, self.objectives(tm, np.asarray(g)[None])[0]])
        self.front = {"X": X.copy(), "F": F.copy()}
        hv = HV(ref_point=np.asarray(s.hv_ref, np.float64))

        def summary(j: int) -> dict[str, Any]:
            return dict(n_evals=int(problem.n_evals), generations=s.generations, population=population,
                        hypervolume=round(float(hv(F)), 4), hv_ref=[float(v) for v in s.hv_ref],
                        front_size=len(F), front_f1_min=round(float(F[:, 0].min()), 4),
                        front_f2_min=round(float(F[:, 1].min()), 4), front_f3_min=round(float(F[:, 2].min()), 4),
                        flown_objectives=[round(float(v), 4) for v in cand_f[j]])

        return Found(cand, cand_f[:, 1], summary)


# ---- the tour problem and operators, as pymoo classes ---------------------------------------------------------
class _Shared:
    """Not copied by ``copy.deepcopy`` (``minimize`` copies the algorithm): they hold the plan's tour model."""

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        return self


class Tours(Problem):
    """The three objectives of tour genomes (:meth:`MOEADPlanner.objectives`); every genome evaluated joins an
    external archive of the non-dominated ones (``archive_X``, ``archive_F``)."""

    def __init__(self, planner: MOEADPlanner, tm: TourModel) -> None:
        super().__init__(n_var=tm.L, n_obj=3, xl=0, xu=tm.L - 1, vtype=int)
        self.planner, self.tm = planner, tm
        self.archive_X = np.zeros((0, tm.L), np.int64)
        self.archive_F = np.zeros((0, 3))
        self.n_evals = 0

    def _evaluate(self, X: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        G = np.asarray(X).astype(np.int64)
        F, _ = self.planner.objectives(self.tm, G)
        out["F"] = F
        self.n_evals += len(G)
        AX, AF = np.concatenate([self.archive_X, G]), np.concatenate([self.archive_F, F])
        keep = non_dominated(AF)
        self.archive_X, self.archive_F = AX[keep], AF[keep]


class SeedSampling(_Shared, Sampling):
    """The first population (:meth:`planners.search.SearchPlanner.seed_population`), from pymoo's generator."""

    def __init__(self, planner: MOEADPlanner, tm: TourModel, anchor: np.ndarray | None) -> None:
        super().__init__()
        self.planner, self.tm, self.anchor = planner, tm, anchor

    def _do(self, problem: Problem, n_samples: int, *args: Any, random_state: Any = None, **kwargs: Any) -> np.ndarray:
        tm = self.tm

        def mutate(rest: np.ndarray) -> np.ndarray:
            return mutate_batch(rest, random_state, 3, nbr=tm.nbr, guided=0.8)

        return self.planner.seed_population(tm, random_state, n_samples, self.anchor, mutate)[0]


class OX(_Shared, Crossover):
    """Order crossover with probability ``cx_prob`` (else the first parent unchanged), one child per pair."""

    def __init__(self, cx_prob: float) -> None:
        super().__init__(n_parents=2, n_offsprings=1, prob=1.0)
        self.cx_prob = cx_prob

    def _do(self, problem: Problem, X: np.ndarray, *args: Any, random_state: Any = None, **kwargs: Any) -> np.ndarray:
        _, n, L = X.shape
        X = np.asarray(X, np.int64)  # read only: no copy
        Y = X[0].copy()
        for i in np.flatnonzero(random_state.random(n) < self.cx_prob):
            Y[i] = cx_ordered(X[0, i], X[1, i], random_state)
        return Y[None]


class TourMutation(_Shared, Mutation):
    """A tail exchange with probability ``tail_prob``, then 1..``mut_moves`` moves aimed at grid neighbours."""

    def __init__(self, tm: TourModel, s: MOEADSettings) -> None:
        super().__init__(prob=1.0)
        self.tm, self.tail_prob = tm, float(s.tail_prob)
        self.mut_moves, self.guided = s.mut_moves, float(s.guided)

    def _do(self, problem: Problem, X: np.ndarray, *args: Any, random_state: Any = None, **kwargs: Any) -> np.ndarray:
        X = X.astype(np.int64)
        for i in np.flatnonzero(random_state.random(len(X)) < self.tail_prob):
            X[i] = mut_tail_exchange(X[i], random_state, self.tm.N)
        return mutate_batch(X, random_state, self.mut_moves, nbr=self.tm.nbr, guided=self.guided)


