"""The compiled search hot paths give the numbers of the vectorised code they replace:
tour evaluation, mutation (same draws, same genomes), the Pareto filter, and MOEA/D's loop on arrays
against pymoo's own (same front, same plan)."""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import EnvConfig
from envs.sim import CoverageSim, Scenario
from planners import PLANNERS
from planners.moead import non_dominated, non_dominated_numpy
from planners.tours import TourModel, mutate_batch

TASKS = [("E1", 3, 4), ("E3", 5, 8), ("E2", 1, 4), ("random:14:14:3", 6, 5)]


def model(mp: str, u: int, a: int) -> TourModel:
    sc = Scenario(EnvConfig(map=mp, n_uavs=u, actions=a))
    return TourModel(sc, np.array([r * sc.W + c for r, c in sc.map.starts[:u]]))


@pytest.mark.parametrize("task", TASKS)
def test_compiled_evaluate_equals_numpy(task):
    tm = model(*task)
    rng = np.random.default_rng(3)
    G = tm.seed_genomes(rng, 4)
    G = np.concatenate([G, mutate_batch(np.repeat(G, 8, 0), rng, 6, nbr=tm.nbr, guided=0.5),
                        np.stack([rng.permutation(tm.L) for _ in range(16)])])
    a, b = tm.evaluate(G), tm.evaluate_numpy(G)
    assert set(a) == set(b)
    for k in b:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert not tm.evaluate(G, conflicts=False)["conflicts"].any()
    assert len(tm.evaluate(G[:0])["makespan"]) == 0


@pytest.mark.parametrize("task", TASKS[:3])
def test_compiled_mutation_draws_as_the_vectorised_one(task):
    tm = model(*task)
    G = np.repeat(tm.seed_genomes(np.random.default_rng(0), 4), 6, 0)
    for n_moves, guided, nbr in ((2, 0.8, tm.nbr), (3, 0.0, None), (4, 1.0, tm.nbr)):
        for seed in range(4):
            r1, r2 = np.random.default_rng(seed), np.random.default_rng(seed)
            a = mutate_batch(G, r1, n_moves, nbr=nbr, guided=guided)
            b = mutate_batch_reference(G, r2, n_moves, nbr=nbr, guided=guided)
            np.testing.assert_array_equal(a, b)
            assert r1.random() == r2.random()  # the generator is left in the same state
            assert (np.sort(a, 1) == np.arange(tm.L)).all()  # still permutations


def test_non_dominated_equals_numpy():
    rng = np.random.default_rng(0)
    for _ in range(100):
        F = rng.integers(0, 4, (int(rng.integers(1, 50)), 3)).astype(np.float64)
        np.testing.assert_array_equal(non_dominated(F), non_dominated_numpy(F))


@pytest.mark.parametrize("mp", ["E1", "E3"])
def test_moead_array_loop_is_pymoos(mp):
    cfg = EnvConfig(map=mp, n_uavs=3)
    out = []
    for engine in ("numpy", "pymoo"):
        p = PLANNERS["moead"](cfg, seed=4, generations=15, engine=engine)
        sim = CoverageSim(p.scenario, 1)
        sim.reset(seed=0)
        out.append((np.asarray(p.reset(sim)[0]), p.front["F"], p.info["hypervolume"], p.info["n_evals"]))
    (a, fa, ha, na), (b, fb, hb, nb) = out
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(fa, fb)
    assert ha == hb and na == nb


@pytest.mark.parametrize("name", ["ga", "moead"])
def test_flown_plan_never_worse_than_the_greedy_tours(name):
    from planners.tours import schedule

    cfg = EnvConfig(map="random:16:16:5", n_uavs=4)
    p = PLANNERS[name](cfg, seed=0, generations=1, final_check=1)
    sim = CoverageSim(p.scenario, 1)
    sim.reset(seed=0)
    p.reset(sim)
    tm = TourModel(p.scenario, sim.starts[0])
    greedy = schedule(tm, tm.decode(tm.normalise(tm.greedy_genome())))
    assert p.info["scheduled_makespan"] <= greedy.full_step


# ---- the vectorised mutation the compiled one replaced (planners/tours.py before it was compiled) ----
def mutate_batch_reference(G: np.ndarray, rng: np.random.Generator, n_moves: int = 3, max_inv: int | None = None,
                 max_seg: int = 3, nbr: np.ndarray | None = None, guided: float = 0.0) -> np.ndarray:
    """Vectorised mutation of a whole population (P, L): each row gets 1..``n_moves`` moves, each an
    inversion of a slice of 2..``max_inv`` genes (a 2-opt move), a relocation of a segment of 1..``max_seg``
    genes to another place (or-opt; it moves cells between UAVs too, rebalancing tours), or a swap.
    With ``nbr`` (the model's (N, moves) neighbour-target table), a share ``guided`` of the inversions and
    relocations is aimed: they make a random gene adjacent in its tour to one of its grid neighbours (the
    neighbour-list moves of TSP local search), which is where improving moves are."""
    G = np.asarray(G, np.int64).copy()
    P, L = G.shape
    if L < 3:
        return G
    max_inv = max(2, min(L, max_inv or max(4, L // 4)))
    K = np.arange(L)[None, :]
    rows = np.arange(P)[:, None]
    todo = rng.integers(1, n_moves + 1, size=P)
    guide = nbr is not None and guided > 0
    table: np.ndarray = nbr if nbr is not None else np.full((1, 1), -1, np.int64)
    g_at = np.zeros(P, np.int64)
    use = np.zeros(P, bool)
    q = np.zeros(P, np.int64)
    for m in range(n_moves):
        act = np.asarray(todo > m)
        kind = rng.random(size=P)
        idx = np.broadcast_to(K, (P, L)).copy()
        if guide:  # where each gene sits, and a random grid neighbour's position for a random gene
            where = np.empty_like(G)
            where[rows, G] = K
            g_at = np.asarray(rng.integers(0, L, size=P), np.int64)
            gene = G[np.arange(P), g_at]
            is_t = gene < table.shape[0]
            nb = table[np.where(is_t, gene, 0), rng.integers(0, table.shape[1], size=P)]
            use = np.asarray(is_t & (nb >= 0) & (rng.random(size=P) < guided), bool)
            q = where[np.arange(P), np.where(use, nb, 0)]
        # inversion of [i, j); guided: [min+1, max+1) of a gene and its neighbour's positions (2-opt)
        inv = act & (kind < 0.45)
        ln = rng.integers(2, max_inv + 1, size=P)
        i = rng.integers(0, L - 1, size=P)
        j = np.minimum(L, i + ln)
        if guide:
            gi, gj = np.minimum(g_at, q) + 1, np.maximum(g_at, q) + 1
            i, j = np.where(use, gi, i), np.where(use, gj, j)
        inside = (K >= i[:, None]) & (K < j[:, None])
        idx = np.where(inv[:, None] & inside, (i + j - 1)[:, None] - K, idx)
        # relocation: segment [a, a+k) moved to start at b (in the sequence without it); a rotation
        rel = act & (kind >= 0.45) & (kind < 0.9)
        k = rng.integers(1, max_seg + 1, size=P)
        k = np.minimum(k, L - 1)
        a = (rng.random(size=P) * (L - k + 1)).astype(np.int64)
        b = (rng.random(size=P) * (L - k + 1)).astype(np.int64)
        if guide:  # move the segment starting at the gene next to its grid neighbour
            a_g = np.minimum(g_at, L - k)
            ok = use & ((q < a_g) | (q >= a_g + k))
            q2 = np.where(q < a_g, q, q - k) + rng.integers(0, 2, size=P)  # before or after the neighbour
            a, b = np.where(ok, a_g, a), np.where(ok, np.clip(q2, 0, L - k), b)
        lo, hi = np.minimum(a, b), np.maximum(a, b) + k  # the rotated range
        shift = np.where(b >= a, k, hi - lo - k)  # rotate left by k (move right) or by the rest (left)
        span = np.maximum(hi - lo, 1)
        rot = lo[:, None] + (K - lo[:, None] + shift[:, None]) % span[:, None]
        in_rng = (K >= lo[:, None]) & (K < hi[:, None])
        idx = np.where(rel[:, None] & in_rng, rot, idx)
        # swap of two genes
        sw = act & (kind >= 0.9)
        x = np.asarray(rng.integers(0, L, size=P), np.int64)
        y = np.asarray((x + rng.integers(1, L, size=P)) % L, np.int64)
        idx = np.where(sw[:, None] & (K == x[:, None]), y[:, None], idx)
        idx = np.where(sw[:, None] & (K == y[:, None]), x[:, None], idx)
        G = G[rows, idx]
    return G
