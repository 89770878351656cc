"""The compiled loops of the tour planners (numba): objectives of a population, the flown order of a genome,
a step of the nearest-neighbour construction and a step of the batched mutation. ``evaluate_kernel`` stays one
function (95 lines): it is the hot loop of every search, and split into calls it would run slower."""

from __future__ import annotations

import numpy as np
from numba import njit


# One function of 95 lines on purpose (the hot loop of every search, allowed past 80 lines): leg lengths, turns and
# the time expansion of the conflicts share the per-genome sequence; split, each part would walk it again.
@njit(cache=True, nogil=True)
def evaluate_kernel(G, N, node_cell, F, sentinel, big, i_max, starts, node_of, step_flat, H_flat, M1, HW,
                     do_conflicts, lengths, uncovered, turns, confl):  # pragma: no cover - compiled
    """:meth:`~planners.tours.model.TourModel.evaluate` genome by genome: leg lengths from the node tables,
    per-UAV lengths, targets reached after ``i_max``, turns, and (``do_conflicts``) the conflicts of the tours flown
    without waiting, over ``T`` = the population's longest tour + 1 steps as the vectorised version."""
    P, L = G.shape
    U = lengths.shape[1]
    legs = np.empty((P, L), np.int64)
    into = np.empty((P, L), np.bool_)
    seq = np.empty((P, L + 1), np.int64)
    T = 1
    for p in range(P):
        seq[p, 0] = N
        k = 0
        for i in range(L):
            g = G[p, i]
            if g >= N:
                k += 1
                seq[p, i + 1] = N + k
            else:
                seq[p, i + 1] = g
        u = 0
        t = 0
        n_turn = 0
        prev_one = False
        prev_step = 0
        for i in range(L):
            a, b = seq[p, i], seq[p, i + 1]
            if b >= N:  # into the next UAV's start: a zero leg, the clock restarts
                legs[p, i] = 0
                into[p, i] = True
                u += 1
                t = 0
                prev_one = False
                continue
            d = np.int64(F[b, node_cell[a]])
            if d == sentinel:
                d = big
            legs[p, i] = d
            into[p, i] = False
            lengths[p, u] += d
            t += d
            if t > i_max:
                uncovered[p] += 1
            step = node_cell[b] - node_cell[a]
            if d == 1:
                if prev_one and step != prev_step:
                    n_turn += 1
                prev_one = True
                prev_step = step
            else:
                prev_one = False
                if d > 1:
                    n_turn += 1
        turns[p] = n_turn
        for v in range(U):
            if lengths[p, v] + 1 > T:
                T = lengths[p, v] + 1
    if not do_conflicts:
        return
    pos = np.empty((U, T), np.int64)
    for p in range(P):
        # each UAV's cells over time: its start, the legs walked by next hops, then its last cell
        u = 0
        pos[0, 0] = starts[0]
        t = 0
        last = starts[0]
        for i in range(L + 1):
            if i == L or into[p, i]:  # UAV u ends here: it stays on its last cell
                for s in range(t + 1, T):
                    pos[u, s] = last
                if i == L:
                    break
                u += 1
                pos[u, 0] = starts[u]
                t = 0
                last = starts[u]
                continue
            d = legs[p, i]
            if d == 0:
                continue
            cur = node_cell[seq[p, i]]
            jd = node_of[node_cell[seq[p, i + 1]]]
            for s in range(d):
                cur = step_flat[cur * M1 + H_flat[jd * HW + cur]]
                pos[u, t + 1 + s] = cur
            t += d
            last = cur
        c = 0
        for v in range(U):
            for w in range(v + 1, U):
                for s in range(1, T):
                    if pos[v, s] == pos[w, s] or (pos[v, s] == pos[w, s - 1] and pos[w, s] == pos[v, s - 1]):
                        c += 1
        confl[p] = c


@njit(cache=True, nogil=True)
def normalise_kernel(genome, N, starts, targets, target_of, node_of, step_flat, H_flat, M1, HW,
                      out):  # pragma: no cover - compiled
    """:meth:`~planners.tours.model.TourModel.normalise` into ``out``; returns the genome's length."""
    taken = np.zeros(N, np.bool_)
    u = 0
    n = 0
    cur = starts[0]
    for i in range(len(genome)):
        g = genome[i]
        if g >= N:
            u += 1
            out[n] = N + u - 1
            n += 1
            cur = starts[u]
            continue
        if taken[g]:
            continue
        end = targets[g]
        jd = node_of[end]
        while cur != end:
            cur = step_flat[cur * M1 + H_flat[jd * HW + cur]]
            k = target_of[cur]
            if k >= 0 and not taken[k]:
                taken[k] = True
                out[n] = k
                n += 1
    return n


@njit(cache=True, nogil=True)
def nn_step(F, cur, targets, free, noise, jitter, use_noise, sentinel, big, c, node_of, step_flat, H_flat, M1, HW,
             target_of, taken):  # pragma: no cover - compiled
    """One step of the nearest-neighbour construction: the free target nearest node ``cur`` (distance +
    ``jitter`` x ``noise``, first of equals), the leg's length, and the walk from cell ``c`` to it, the free
    targets passed marked taken in ``taken`` (their count returned)."""
    N = len(targets)
    best = np.inf
    j = 0
    for t in range(N):
        if free[t]:
            d = np.float64(F[cur, targets[t]])
            if d == sentinel:
                d = np.float64(big)
            if use_noise:
                d = d + jitter * noise[t]
        else:
            d = np.float64(big)
        if d < best:
            best = d
            j = t
    end = targets[j]
    leg = np.int64(F[j, c])
    if leg == sentinel:
        leg = big
    jd = node_of[end]
    n = 0
    while c != end:
        c = step_flat[c * M1 + H_flat[jd * HW + c]]
        k = target_of[c]
        if k >= 0 and free[k]:
            free[k] = False
            taken[n] = k
            n += 1
    return j, leg, n


@njit(cache=True, nogil=True)
def mutate_kernel(G, act, kind, guide, guided, table, g_at, col, u_use, ln, i0, k0, ua, ub, side, x,
                   y_off):  # pragma: no cover - compiled
    """One move of :func:`~planners.tours.operators.mutate_batch` on every row of ``G`` (in place) from the
    drawn numbers: an inversion (kind < 0.45), a relocation (< 0.9) or a swap, aimed at a grid neighbour
    when ``guide``."""
    P, L = G.shape
    NT = table.shape[0]
    where = np.empty(L, np.int64)
    row = np.empty(L, np.int64)
    for p in range(P):
        if not act[p]:
            continue
        use = False
        q = 0
        ga = g_at[p]
        if guide:
            for K in range(L):
                where[G[p, K]] = K
            gene = G[p, ga]
            if gene < NT:
                nb = table[gene, col[p]]
                use = nb >= 0 and u_use[p] < guided
                q = where[nb] if use else where[0]
            else:
                q = where[0]
        for K in range(L):
            row[K] = G[p, K]
        kd = kind[p]
        if kd < 0.45:  # inversion of [i, j)
            i = i0[p]
            j = min(L, i + ln[p])
            if guide and use:
                i, j = min(ga, q) + 1, max(ga, q) + 1
            for K in range(i, j):
                G[p, K] = row[i + j - 1 - K]
        elif kd < 0.9:  # relocation: segment [a, a+k) moved to start at b; a rotation of [lo, hi)
            k = min(k0[p], L - 1)
            a = np.int64(ua[p] * (L - k + 1))
            b = np.int64(ub[p] * (L - k + 1))
            if guide:
                a_g = min(ga, L - k)
                if use and (q < a_g or q >= a_g + k):
                    q2 = (q if q < a_g else q - k) + side[p]
                    a, b = a_g, min(max(q2, 0), L - k)
            lo, hi = min(a, b), max(a, b) + k
            shift = k if b >= a else hi - lo - k
            span = max(hi - lo, 1)
            for K in range(lo, hi):
                G[p, K] = row[lo + (K - lo + shift) % span]
        else:  # swap
            xx = x[p]
            yy = (xx + y_off[p]) % L
            G[p, xx], G[p, yy] = row[yy], row[xx]
