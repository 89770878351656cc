"""Variation operators on tour genomes (one genome at a time, or a whole population), each taking an explicit
numpy Generator: inversion, relocation, swap, tail exchange between two tours, order crossover."""

from __future__ import annotations

import numpy as np

from planners.tours.kernels import mutate_kernel


def mut_inversion(g: np.ndarray, rng: np.random.Generator, max_len: int | None = None) -> np.ndarray:
    """Reverse a random slice (a 2-opt move; across a separator it exchanges tour ends between UAVs)."""
    L = len(g)
    m = max(2, min(L, max_len or L))
    i = int(rng.integers(0, L - 1))
    j = min(L, i + int(rng.integers(2, m + 1)))
    out = g.copy()
    out[i:j] = out[i:j][::-1]
    return out


def mut_relocate(g: np.ndarray, rng: np.random.Generator, max_seg: int = 3) -> np.ndarray:
    """Move a random segment of 1..``max_seg`` genes to a random position (or-opt; it may move cells to
    another UAV, which rebalances tour lengths)."""
    L = len(g)
    k = int(rng.integers(1, min(max_seg, L - 1) + 1))
    i = int(rng.integers(0, L - k + 1))
    seg = g[i:i + k]
    rest = np.concatenate([g[:i], g[i + k:]])
    j = int(rng.integers(0, len(rest) + 1))
    if rng.random() < 0.5:
        seg = seg[::-1]
    return np.concatenate([rest[:j], seg, rest[j:]])


def mut_swap(g: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Exchange two random genes."""
    i, j = rng.choice(len(g), 2, replace=False)
    out = g.copy()
    out[i], out[j] = out[j], out[i]
    return out


def mutate(g: np.ndarray, rng: np.random.Generator, n_moves: int = 2) -> np.ndarray:
    """1..``n_moves`` random moves drawn from inversion (short slices), relocation and swap."""
    out = g
    for _ in range(int(rng.integers(1, n_moves + 1))):
        r = rng.random()
        if r < 0.45:
            out = mut_inversion(out, rng, max_len=max(4, len(g) // 4))
        elif r < 0.9:
            out = mut_relocate(out, rng)
        else:
            out = mut_swap(out, rng)
    return out


def mutate_batch(G: np.ndarray, rng: np.random.Generator, n_moves: int = 3, max_inv: int | None = None,
                 max_seg: int = 3, nbr: np.ndarray | None = None, guided: float = 0.0) -> np.ndarray:
    """Vectorised mutation of a whole population (P, L): each row gets 1..``n_moves`` moves, each an
    inversion of a slice of 2..``max_inv`` genes (a 2-opt move), a relocation of a segment of 1..``max_seg``
    genes to another place (or-opt; it moves cells between UAVs too, rebalancing tours), or a swap.
    With ``nbr`` (the model's (N, moves) neighbour-target table), a share ``guided`` of the inversions and
    relocations is aimed: they make a random gene adjacent in its tour to one of its grid neighbours (the
    neighbour-list moves of TSP local search), which is where improving moves are."""
    G = np.array(G, np.int64)  # a contiguous copy, moved in place by the compiled kernel
    P, L = G.shape
    if L < 3:
        return G
    max_inv = max(2, min(L, max_inv or max(4, L // 4)))
    todo = rng.integers(1, n_moves + 1, size=P)
    guide = nbr is not None and guided > 0
    table = np.ascontiguousarray(nbr if nbr is not None else np.full((1, 1), -1, np.int64), np.int64)
    zeros = np.zeros(P, np.int64)
    for m in range(n_moves):
        # the draws of the vectorised version, in its order (so a seed gives the same genomes)
        kind = rng.random(size=P)
        if guide:
            g_at = np.asarray(rng.integers(0, L, size=P), np.int64)
            col = np.asarray(rng.integers(0, table.shape[1], size=P), np.int64)
            u_use = np.asarray(rng.random(size=P), np.float64)
        else:
            g_at, col, u_use = zeros, zeros, np.ones(P)
        ln = np.asarray(rng.integers(2, max_inv + 1, size=P), np.int64)
        i = np.asarray(rng.integers(0, L - 1, size=P), np.int64)
        k = np.asarray(rng.integers(1, max_seg + 1, size=P), np.int64)
        ua = rng.random(size=P)
        ub = rng.random(size=P)
        side = np.asarray(rng.integers(0, 2, size=P), np.int64) if guide else zeros
        x = np.asarray(rng.integers(0, L, size=P), np.int64)
        y_off = np.asarray(rng.integers(1, L, size=P), np.int64)
        mutate_kernel(G, todo > m, kind, guide, float(guided), table, g_at, col, u_use, ln, i, k, ua, ub, side,
                       x, y_off)
    return G


def mut_tail_exchange(g: np.ndarray, rng: np.random.Generator, n_targets: int) -> np.ndarray:
    """Exchange the tails of two UAVs' tours at random cut points (the 2-opt* move of vehicle routing):
    a whole region changes hands in one move, which inversions and relocations cannot do."""
    sep = np.flatnonzero(g >= n_targets)
    bounds = np.concatenate([[-1], sep, [len(g)]])  # tour u occupies (bounds[u], bounds[u+1])
    U = len(bounds) - 1
    if U < 2:
        return g.copy()
    u, v = sorted(int(x) for x in rng.choice(U, 2, replace=False))
    tours = [g[bounds[k] + 1:bounds[k + 1]] for k in range(U)]
    a, b = tours[u], tours[v]
    i, j = int(rng.integers(0, len(a) + 1)), int(rng.integers(0, len(b) + 1))
    tours[u], tours[v] = np.concatenate([a[:i], b[j:]]), np.concatenate([b[:j], a[i:]])
    out: list[np.ndarray] = []
    for k in range(U):
        if k:
            out.append(g[sep[k - 1]:sep[k - 1] + 1])
        out.append(tours[k])
    return np.concatenate(out).astype(np.int64)


def cx_ordered(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Order crossover (OX1): a slice of ``a`` kept in place, the other genes in ``b``'s order."""
    L = len(a)
    i, j = sorted(int(v) for v in rng.choice(L + 1, 2, replace=False))
    child = np.empty(L, np.int64)
    keep = a[i:j]
    mask = np.ones(L, bool)
    mask[keep] = False
    rest = b[mask[b]]
    child[i:j] = keep
    child[:i] = rest[:i]
    child[j:] = rest[i:]
    return child
