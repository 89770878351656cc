"""The joint-move rule: a joint action rewritten so that no two UAVs collide, for any planner that wants it.

The simulator resolves a UAV-UAV conflict (two UAVs ending in one cell, or swapping cells) by keeping both
where they are and counting a collision on each. A planner that acts through :func:`joint_move_rule` never
sends such a conflict: the moves of a joint action are resolved in UAV order (a lower index has the right of
way), so a move into a cell another UAV holds or enters, or a swap, is turned into a hold of the UAV with the
lower priority, repeated until no conflict is left (a UAV that holds can block another one).

A UAV that gives way then takes, given the UAVs' preferences over their actions (a policy's logits), its most
preferred free action (a hover, or a move into a cell no other UAV holds or enters, not a swap), so that two
deterministic UAVs facing each other do not hold for ever. Without preferences it holds with ``WAIT`` where it
can stay (a hover in the 5-action set, else a cell next to an obstacle or the border); where it cannot (4 or
8 actions in the open) it takes the first free move instead, and only when there is none a ``WAIT`` that the
simulator counts as a blocked move. The simulator still counts every collision: a planner that does not use
the rule shows its own.

Moves blocked by an obstacle and the UAV's own hover are left as chosen: the rule only touches conflicts
between UAVs. It is one compiled loop over copies, a few microseconds a joint decision. Decentralized
execution can follow it too when each UAV hears the intended moves of the UAVs before it in the order (one
round of messages a step); it reads nothing but positions and intended moves.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from envs.sim.scenario import WAIT, Scenario

__all__ = ["joint_move_rule"]


def joint_move_rule(sc: Scenario, pos: np.ndarray, actions: np.ndarray,
                    preference: np.ndarray | None = None) -> np.ndarray:
    """The joint actions ``actions`` (B, U) of UAVs on flat cells ``pos`` (B, U), rewritten so that the
    simulator finds no UAV-UAV conflict in them (a new array; the input is not changed).

    ``preference`` (B, U, n_actions), e.g. a policy's logits: a UAV that must give way takes its most preferred
    action that is free (a hover, or a move into a cell no other UAV holds or enters, not a swap) instead of
    holding, so that two deterministic UAVs facing each other do not hold for ever; without it, it holds."""
    a = np.array(actions, np.int64).reshape(pos.shape)
    if pos.shape[1] < 2:
        return a
    n_moves = sc.next_cell.shape[1] - 2  # the last two columns are WAIT and IDLE
    pref = (np.empty((0, 0, 0)) if preference is None
            else np.ascontiguousarray(preference, np.float64).reshape(*pos.shape, n_moves))
    _rule_kernel(a, np.ascontiguousarray(pos, np.int64), sc.next_cell, sc.blocked, sc.action_hover, pref,
                 n_moves, WAIT)
    return a


@njit(cache=True, nogil=True)
def _rule_kernel(a, pos, next_cell, blocked, hover, pref, n_moves, wait):  # pragma: no cover - compiled
    B, U = a.shape
    tgt = np.empty(U, np.int64)
    held = np.zeros(U, np.bool_)
    for b in range(B):
        for u in range(U):
            tgt[u] = next_cell[pos[b, u], a[b, u]]
            held[u] = False
        changed = True
        while changed:  # every pass holds at least one more UAV, so at most U passes
            changed = False
            for i in range(U):
                for j in range(i + 1, U):
                    same = tgt[i] == tgt[j]
                    swap = tgt[i] == pos[b, j] and tgt[j] == pos[b, i] and tgt[i] != pos[b, i]
                    if not (same or swap):
                        continue
                    # the one that still moves gives way to one that stays; else the higher index gives way
                    k = i if (tgt[j] == pos[b, j] and tgt[i] != pos[b, i]) else j
                    if tgt[k] == pos[b, k]:
                        continue  # both stay: two UAVs on one cell already, nothing to resolve
                    tgt[k] = pos[b, k]
                    held[k] = True
                    changed = True
        ranked = pref.shape[0] > 0
        for u in range(U):
            if not held[u]:
                continue
            cur = pos[b, u]
            a[b, u] = wait
            if not ranked and not blocked[cur, next_cell.shape[1] - 2]:
                continue  # a hold is possible here
            # ranked: the most preferred free action (sorted only for a UAV that gives way); else (no stay
            # possible) the first move into a free cell
            order = np.argsort(-pref[b, u], kind="mergesort") if ranked else np.arange(n_moves)
            for k in range(n_moves):
                m = order[k]
                c = next_cell[cur, m]
                if c == cur:
                    if hover[m]:
                        a[b, u] = m
                        break
                    continue  # a blocked move is no way out
                free = True
                for v in range(U):
                    if v != u and (tgt[v] == c or (c == pos[b, v] and tgt[v] == cur)):
                        free = False
                        break
                if free:
                    a[b, u] = m
                    tgt[u] = c
                    break
    return a
