"""The compiled fast path of :meth:`envs.sim.CoverageSim.step` (numba), one fused loop over copies and UAVs.

It implements exactly the rules of the numpy step in ``envs/sim.py`` (which stays the readable
reference, and the fallback when numba is missing); ``tests/test_sim.py`` checks that both give the same
trajectories, rewards and counters. Why a kernel: the numpy step is ~45 array operations on (B, U)
arrays, each a few microseconds of dispatch, so at 64 copies x 3 UAVs it is bound by call overhead.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
from numba import njit, uint64


# One function of 123 lines on purpose (the exception to the 80-line limit): the whole step is one fused
# loop over copies and UAVs, and the step's phases split into compiled calls would pass their (B, U) state
# through arguments on every step of every copy; the numpy step in envs/sim/simulator.py is the readable form.
@njit(cache=True, nogil=True)
def step_kernel(a, pos, heading, run, covered, n_covered, t, full_step, c_obstacle, c_uav, c_nfz, c_revisit,
                c_turns, c_wait, energy, ret, next_cell, blocked_tbl, action_heading, action_moves, action_idle,
                action_wait, footprint, coverable, nfz, turn_tbl, energy_tbl, r_action, rp, hover_energy, use_e1,
                use_e2, use_r2, n_coverable, i_max, HW):  # pragma: no cover - compiled
    B, U = a.shape
    A = next_cell.shape[1]
    F = footprint.shape[1]
    r_obstacle, r_revisit, r_nfz, r_uav, r_reversal, r_new, r_s2, r_s3, r_terminal = (
        rp[0], rp[1], rp[2], rp[3], rp[4], rp[5], rp[6], rp[7], rp[8])
    reward = np.empty((B, U), np.float32)
    terminated = np.zeros(B, np.bool_)
    truncated = np.zeros(B, np.bool_)
    tgt = np.empty(U, np.int64)
    act = np.empty(U, np.int64)
    coll = np.zeros(U, np.bool_)
    conf = np.zeros(U, np.bool_)
    newly = np.zeros(U, np.int64)
    revisit = np.zeros(U, np.bool_)
    any_coll_batch = False
    for b in range(B):
        for u in range(U):
            aa = a[b, u]
            if aa < 0:
                aa += A
            act[u] = aa
            tgt[u] = next_cell[pos[b, u], aa]
            coll[u] = False
        for _ in range(U):  # resolve UAV-UAV conflicts until none is left
            found = False
            for i in range(U):
                conf[i] = False
            for i in range(U):
                for j in range(i + 1, U):
                    if tgt[i] == tgt[j] or (tgt[i] == pos[b, j] and tgt[j] == pos[b, i]):
                        conf[i] = True
                        conf[j] = True
                        found = True
            if not found:
                break
            for i in range(U):
                if conf[i]:
                    coll[i] = True
                    tgt[i] = pos[b, i]
                    any_coll_batch = True
        # coverage, seen from the state before this step
        for u in range(U):
            cnt = 0
            for f in range(F):
                if not covered[b, footprint[tgt[u], f]]:
                    cnt += 1
            newly[u] = cnt
            revisit[u] = covered[b, tgt[u]] and coverable[tgt[u]] and not action_idle[act[u]]
        for u in range(U):
            for f in range(F):
                c = footprint[tgt[u], f]
                if not covered[b, c]:
                    covered[b, c] = True
                    n_covered[b] += 1
        for u in range(U):
            aa = act[u]
            cur = pos[b, u]
            nt = tgt[u]
            moved = nt != cur
            blk = blocked_tbl[cur, aa]
            entered = nfz[nt] and not nfz[cur]
            ha = action_heading[aa]
            if moved:
                hidx = heading[b, u] * 9 + ha + 10
                turn = turn_tbl[hidx]
                e = energy_tbl[hidx]
                run[b, u] = run[b, u] + 1 if turn == 0 else 1
                heading[b, u] = ha
            else:
                turn = 0
                e = hover_energy
                run[b, u] = 0
            r = r_action[aa]
            if blk:
                r = np.float32(r + r_obstacle)
            if revisit[u]:
                r = np.float32(r + r_revisit)
            if entered:
                r = np.float32(r + r_nfz)
            if coll[u]:
                r = np.float32(r + r_uav)
            if use_e1:
                rn = run[b, u]
                if rn == 2:
                    r = np.float32(r + r_s2)
                elif rn >= 3:
                    r = np.float32(r + r_s3)
            if use_e2 and turn == 4:
                r = np.float32(r + r_reversal)
            if r_new != 0:
                r = np.float32(r + np.float32(r_new * newly[u]))
            if action_idle[aa]:
                r = np.float32(0.0)
            reward[b, u] = r
            pos[b, u] = nt
            c_obstacle[b, u] += blk
            c_uav[b, u] += coll[u]
            c_nfz[b, u] += entered
            c_revisit[b, u] += revisit[u]
            c_turns[b, u] += turn > 0
            c_wait[b, u] += action_wait[aa] and not blk
            energy[b, u] += e
        t[b] += 1
        term = n_covered[b] == n_coverable
        if term and full_step[b] < 0:
            full_step[b] = t[b]
        trunc = (t[b] >= i_max) and not term
        terminated[b] = term
        truncated[b] = trunc
        if term or trunc:
            if use_r2:
                bonus = np.float32(r_terminal)
            else:
                bonus = np.float32(r_terminal * (n_covered[b] * i_max) / (n_coverable * t[b]))
            for u in range(U):
                reward[b, u] = np.float32(reward[b, u] + bonus)
        for u in range(U):
            ret[b, u] += reward[b, u]
    return reward, terminated, truncated, any_coll_batch


@njit(cache=True, nogil=True)
def step_reveal_kernel(a, pos, heading, run, covered, n_covered, t, full_step, c_obstacle, c_uav, c_nfz, c_revisit,
                       c_turns, c_wait, energy, ret, next_cell, blocked_tbl, action_heading, action_moves, action_idle,
                       action_wait, footprint, coverable, nfz, turn_tbl, energy_tbl, r_action, rp, hover_energy, use_e1,
                       use_e2, use_r2, n_coverable, i_max, HW, belief, truth, H, W, r):  # pragma: no cover - compiled
    """:func:`step_kernel`, then the reveal of every UAV's sensor window, in one call (an unknown map).

    The window before the step was revealed after the previous step (or the reset), so only the cells that
    a move brings into it are copied: the leading row and/or column of the new window (the same belief as
    :func:`reveal_kernel` over the whole window, with ``2r + 1`` writes per move instead of ``(2r + 1)^2``);
    a UAV that did not move reveals nothing new."""
    B, U = pos.shape
    old = pos.copy()
    out = step_kernel(a, pos, heading, run, covered, n_covered, t, full_step, c_obstacle, c_uav, c_nfz, c_revisit,
                      c_turns, c_wait, energy, ret, next_cell, blocked_tbl, action_heading, action_moves, action_idle,
                      action_wait, footprint, coverable, nfz, turn_tbl, energy_tbl, r_action, rp, hover_energy, use_e1,
                      use_e2, use_r2, n_coverable, i_max, HW)
    for b in range(B):
        for u in range(U):
            p = pos[b, u]
            q = old[b, u]
            if p == q:
                continue
            py = p // W
            px = p - py * W
            dy = py - q // W
            dx = px - (q - (q // W) * W)
            y0 = max(py - r, 0)
            y1 = min(py + r, H - 1)
            x0 = max(px - r, 0)
            x1 = min(px + r, W - 1)
            if dy != 0:  # the leading row
                y = py + dy * r
                if 0 <= y < H:
                    row = y * W
                    for x in range(x0, x1 + 1):
                        belief[b, row + x] = truth[row + x]
            if dx != 0:  # the leading column
                x = px + dx * r
                if 0 <= x < W:
                    for y in range(y0, y1 + 1):
                        belief[b, y * W + x] = truth[y * W + x]
    return out


@njit(cache=True, nogil=True)
def reveal_kernel(pos, belief, truth, H, W, r, mask):  # pragma: no cover - compiled
    """``belief[b, c] = truth[c]`` for every cell ``c`` within Chebyshev distance ``r`` of a UAV of copy ``b``
    (copies with ``mask[b]`` only)."""
    B, U = pos.shape
    for b in range(B):
        if not mask[b]:
            continue
        for u in range(U):
            p = pos[b, u]
            py = p // W
            px = p - py * W
            y0 = max(py - r, 0)
            y1 = min(py + r, H - 1)
            x0 = max(px - r, 0)
            x1 = min(px + r, W - 1)
            for y in range(y0, y1 + 1):
                row = y * W
                for x in range(x0, x1 + 1):
                    belief[b, row + x] = truth[row + x]


@njit(cache=True, nogil=True)
def full_obs_kernel(rows, pos, cells0, covered, frontier, C):  # pragma: no cover - compiled
    """The whole-map observation written into ``rows``, the (B, U, C, HW) uint8 output seen as (B * U * C, HW)
    (every element is written): channel 0 ``cells0`` (1, HW) shared by all copies or (B, HW) per copy (the
    belief), 1 this UAV, 2 the other UAVs, 3 ``covered`` (B, >= HW) bool, and with C > 4 channel 4
    ``frontier`` (B, HW). One row a loop, indexed from 0: what LLVM vectorises (offsets into a longer row,
    or 4-d indexing, kept these loops scalar, 3-5x slower)."""
    B, U = pos.shape
    HW = rows.shape[1]
    per_copy = cells0.shape[0] > 1
    for b in range(B):
        c0 = cells0[b] if per_copy else cells0[0]
        cov = covered[b]
        for u in range(U):
            r0 = (b * U + u) * C
            d = rows[r0]
            for k in range(HW):
                d[k] = c0[k]
            d = rows[r0 + 1]
            for k in range(HW):
                d[k] = 0
            d = rows[r0 + 2]
            for k in range(HW):
                d[k] = 0
            d = rows[r0 + 3]
            for k in range(HW):
                d[k] = cov[k]
            if C > 4:
                d = rows[r0 + 4]
                fr = frontier[b]
                for k in range(HW):
                    d[k] = fr[k]
            rows[r0 + 1, pos[b, u]] = 1
            for v in range(U):
                if v != u:
                    rows[r0 + 2, pos[b, v]] = 1


@njit(cache=True, nogil=True)
def ego_obs_kernel(out, pos, cells0, covered, frontier, W, r, cap):  # pragma: no cover - compiled
    """Every UAV's ego window written into ``out`` (B, U, C, 2r + 1, 2r + 1) uint8 (every element is written),
    the inputs as :func:`full_obs_kernel`'s: off the map channel 0 is 2 (an obstacle) and channel 4 ``cap``;
    channel 1 is 1 at the centre, channel 2 marks the other UAVs in the window (never the centre). Each row of
    the window is a padding run, a run copied from the map's row and a padding run (what the numpy path reads
    from a padded canvas)."""
    B, U = pos.shape
    C, S = out.shape[2], out.shape[3]
    H = cells0.shape[1] // W
    per_copy = cells0.shape[0] > 1
    for b in range(B):
        c0 = cells0[b] if per_copy else cells0[0]
        cov = covered[b]
        for u in range(U):
            o = out[b, u]
            p = pos[b, u]
            py = p // W
            px = p - py * W
            j0 = max(0, r - px)  # the window's columns on the map: j0 <= j < j1
            j1 = min(S, W + r - px)
            for i in range(S):
                y = py - r + i
                for j in range(S):
                    o[1, i, j] = 0
                    o[2, i, j] = 0
                if y < 0 or y >= H:
                    for j in range(S):
                        o[0, i, j] = 2
                        o[3, i, j] = 0
                    if C > 4:
                        for j in range(S):
                            o[4, i, j] = cap
                    continue
                src = y * W + px - r
                for j in range(j0):
                    o[0, i, j] = 2
                    o[3, i, j] = 0
                for j in range(j0, j1):
                    o[0, i, j] = c0[src + j]
                    o[3, i, j] = cov[src + j]
                for j in range(j1, S):
                    o[0, i, j] = 2
                    o[3, i, j] = 0
                if C > 4:
                    fr = frontier[b]
                    for j in range(S):
                        o[4, i, j] = fr[src + j] if j0 <= j < j1 else cap
            o[1, r, r] = 1
            for v in range(U):
                q = pos[b, v]
                dy = q // W - py
                dx = q - (q // W) * W - px
                if v != u and -r <= dy <= r and -r <= dx <= r and (dy != 0 or dx != 0):
                    o[2, dy + r, dx + r] = 1


@cache
def ego_obs_kernel_of(side: int) -> Any:
    """:func:`ego_obs_kernel` for windows of one ``side`` (2r + 1), the side a compile-time constant: LLVM then
    unrolls the row copies (3x faster than :func:`ego_obs_kernel` at 8 UAVs x 1024 copies). Compiled on the first use of
    a side (about 1.5 s, then cached on disk per side), so the observations use it from 16 windows on.

    ``kernel(planes, pos, cells0, covered, frontier, W, cap, C)``, ``planes`` the (B, U, C, side, side) output
    seen as (B * U * C, side, side); each copy's channels 0, 3 (and 4) are first laid on a padded canvas, so
    every window row is one copy of ``side`` cells."""
    S = side

    @njit(cache=True, nogil=True)
    def kernel(planes, pos, cells0, covered, frontier, W, cap, C):  # pragma: no cover - compiled
        r = (S - 1) // 2
        B, U = pos.shape
        H = cells0.shape[1] // W
        per_copy = cells0.shape[0] > 1
        nc = 3 if C > 4 else 2  # canvas planes: channel 0, covered (, frontier)
        Wp = W + 2 * r
        plane = (H + 2 * r) * Wp
        canvas = np.empty(nc * plane, np.uint8)
        for k in range(plane):
            canvas[k] = 2
            canvas[plane + k] = 0
            if nc > 2:
                canvas[2 * plane + k] = cap
        flat = planes.reshape(planes.size)
        SS = S * S
        for b in range(B):
            c0 = cells0[b] if per_copy else cells0[0]
            cov = covered[b]
            fr = frontier[b] if nc > 2 else frontier[0]
            for y in range(H):
                for x in range(W):
                    if b == 0 or per_copy:  # a known map's channel 0 is every copy's
                        canvas[(y + r) * Wp + x + r] = c0[y * W + x]
                    canvas[plane + (y + r) * Wp + x + r] = cov[y * W + x]
                    if nc > 2:
                        canvas[2 * plane + (y + r) * Wp + x + r] = fr[y * W + x]
            for u in range(U):
                p = pos[b, u]
                py = p // W
                px = p - py * W
                # unsigned offsets: numba then drops the negative-index check, and the copies unroll
                o = uint64((b * U + u) * C * SS)
                for k in range(2 * SS):
                    flat[o + uint64(SS + k)] = 0
                for kk in range(nc):
                    dst = o + uint64((0 if kk == 0 else kk + 2) * SS)
                    src = uint64(kk * plane + py * Wp + px)
                    for i in range(S):
                        for j in range(S):
                            flat[dst + uint64(i * S + j)] = canvas[src + uint64(i * Wp + j)]
                row = (b * U + u) * C
                planes[row + 1, r, r] = 1
                for v in range(U):
                    q = pos[b, v]
                    dy = q // W - py
                    dx = q - (q // W) * W - px
                    if v != u and -r <= dy <= r and -r <= dx <= r and (dy != 0 or dx != 0):
                        planes[row + 2, dy + r, dx + r] = 1

    return kernel
