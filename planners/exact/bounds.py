"""What every exact model shares: the targets, the one-move predecessors, the lower bounds and the witness check."""

from __future__ import annotations

import numpy as np

from envs.sim import Scenario


def targets_of(sc: Scenario, starts: np.ndarray) -> np.ndarray:
    """The cells still to cover once the UAVs stand on their starts."""
    covered = np.zeros(sc.HW + 1, bool)
    covered[sc.footprint[starts].ravel()] = True
    return np.flatnonzero(sc.coverable & ~covered[: sc.HW])


def predecessors(nxt: np.ndarray) -> list[np.ndarray]:
    """For each cell ``c``: the cells one move away from it; ``c`` itself when a move from ``c`` is
    blocked (the simulator's wait with 4 or 8 actions) or the move set has a hover."""
    HW = len(nxt)
    src = np.repeat(np.arange(HW), nxt.shape[1])
    dst = nxt.ravel()
    order = np.argsort(dst, kind="stable")
    src, dst = src[order], dst[order]
    bounds = np.searchsorted(dst, np.arange(HW + 1))
    return [np.unique(src[bounds[c]:bounds[c + 1]]) for c in range(HW)]


def parity_bound(sc: Scenario, starts: np.ndarray) -> int:
    """A lower bound on the makespan from the grid's two colours (4 or 5 actions, 1x1 footprint; 1 otherwise):
    a side move changes a cell's colour ((row + col) % 2) and a pause keeps it but covers nothing, so in
    ``T`` steps a UAV lands on new cells of its start's other colour at most ``ceil(T / 2)`` times and of
    its start's colour at most ``floor(T / 2)`` times. The least ``T`` at which both colours' targets fit."""
    if sc.n_actions == 8 or tuple(sc.config.footprint) != (1, 1):
        return 1
    starts = np.asarray(starts, np.int64)
    targets = targets_of(sc, starts)
    colour = (targets // sc.W + targets % sc.W) % 2
    need = np.bincount(colour, minlength=2)
    start_colour = (starts // sc.W + starts % sc.W) % 2
    T = 0
    while True:
        T += 1
        have = np.zeros(2, np.int64)
        for k in start_colour:
            have[1 - k] += (T + 1) // 2
            have[k] += T // 2
        if (have >= need).all():
            return T


def lower_bound(sc: Scenario, starts: np.ndarray) -> int:
    """The best of the simulator's bound (cells per UAV, farthest cell) and :func:`parity_bound`."""
    return max(int(sc.lower_bound(np.asarray(starts, np.int64))), parity_bound(sc, starts))


def check_witness(sc: Scenario, starts: np.ndarray, paths: list[list[int]]) -> int:
    """The step at which a witness (each UAV's cells at steps 0..T) has covered every target, after checking
    that each step is a move of the task's action set, a blocked move or a pause after landing; raises
    ``AssertionError`` otherwise."""
    starts = np.asarray(starts, np.int64)
    targets = set(int(c) for c in targets_of(sc, starts))
    pred = predecessors(sc.next_cell[:, :sc.n_actions])
    done = 0
    for u, path in enumerate(paths):
        assert path[0] == starts[u]
        landed = False
        for t in range(1, len(path)):
            ok = path[t - 1] in pred[path[t]]
            if not ok:
                assert path[t] == path[t - 1], f"UAV {u}: no move from {path[t - 1]} to {path[t]}"
                landed = True
            elif landed and path[t] != path[t - 1]:
                raise AssertionError(f"UAV {u} moves after landing at step {t}")
    seen: set[int] = set()
    for t in range(1, max(len(p) for p in paths)):
        for path in paths:
            if t < len(path):
                seen.update(int(c) for c in sc.footprint[path[t]] if c < sc.HW)
        if targets <= seen:
            done = t
            break
    assert targets <= seen, "the witness leaves targets uncovered"
    return done


