"""The batched coverage simulator: ``B`` copies of one task advanced by one numpy ``step``.

Mechanics (paper section 3), per step and per copy:

1. Each UAV takes an action: a move to one of 4 (N/E/S/W) or 8 (+diagonals) neighbours, or hover
   (5-action set). ``IDLE`` (-1) is accepted too: it is what a finished offline plan does (stay, no
   penalty, hover energy); no policy can choose it. ``WAIT`` (-2), a planner's declared hold, is accepted
   too: the UAV stays where a stay is possible (a hover in the 5-action set, else a cell next to an
   obstacle or the border, where a blocked move holds it), counted in ``waits`` and rewarded as a hover;
   where no stay is possible it is a blocked move like any other (an obstacle collision).
2. A move off the map or into an obstacle is blocked: the UAV stays; an obstacle collision is counted.
3. Two UAVs that would end in the same cell, or swap cells, collide: both stay, both are counted. This is
   repeated until no conflict is left (a UAV that stays can block another one).
4. Each UAV's footprint (default its own cell) is covered; coverage is shared by the team. A step that
   ends on a cell that was covered before it is a revisit; entering a no-fly zone from outside is counted.
5. Energy: a move costs ``energy.move`` (``diagonal`` on a diagonal), plus a turn cost by the angle to the
   previous move; any step without a move costs ``energy.hover``.
6. The episode ends (``terminated``) when every coverable cell is covered, or (``truncated``) at ``i_max``.
7. With ``sensing`` = a radius ``r`` (an unknown map): after the reset and after every step, the
   (2r+1) x (2r+1) cells round every UAV are revealed to the copy's shared belief (:attr:`CoverageSim.belief`:
   free 0, no-fly 1, obstacle 2, unknown 3, the codes of observation channel 0), and every observation is
   computed from it. The move rules are the true map's: a move into an obstacle not yet revealed is blocked
   and counted as a collision like any other, and reveals it; since ``r >= 1`` the window holds every cell
   one move away, so a UAV always knows its neighbours before it moves.

Everything is vectorised over copies and UAVs: moves are one gather in a precomputed
(cell, action) -> cell table, conflicts are resolved with (B, U, U) comparisons.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from envs.config import FRONTIER_CAP, UNKNOWN, EnvConfig
from envs.graph import MoveGraph, belief_frontier_distance, frontier_distance
from envs.maps import GridMap, check_starts, load_map
from envs.metrics import EpisodeMetrics

IDLE = -1
#: a declared hold (see the module docstring): a wait, not a collision, wherever the UAV can stay
WAIT = -2

# 8 headings clockwise from north; index = heading id
HEADINGS = np.array([(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)])
HEADING_NAMES = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
#: action index -> heading id (-1: no move). The first four are the same in every set.
ACTION_HEADINGS = {4: (0, 2, 4, 6), 5: (0, 2, 4, 6, -1), 8: (0, 2, 4, 6, 1, 3, 5, 7)}
ACTION_NAMES = {n: tuple("HOVER" if h < 0 else HEADING_NAMES[h] for h in hs) for n, hs in ACTION_HEADINGS.items()}


def default_i_max(n_coverable: int, n_uavs: int, shape: tuple[int, int]) -> int:
    """The default step limit: ``max(3 * ceil(n_coverable / n_uavs), 2 * (H + W))``."""
    return max(3 * math.ceil(n_coverable / n_uavs), 2 * (shape[0] + shape[1]))


def resolve_backend(backend: str | None) -> str:
    """``numba`` when available (or asked for), else ``numpy``."""
    choice = backend or os.environ.get("UAVBENCH_SIM_BACKEND") or "auto"
    if choice not in ("auto", "numba", "numpy"):
        raise ValueError(f"simulator backend must be numba or numpy, got {choice!r}")
    if choice == "numpy":
        return "numpy"
    try:
        import numba  # noqa: F401
    except ImportError:
        if choice == "numba":
            raise ValueError("simulator backend numba asked for, but numba is not installed") from None
        return "numpy"
    return "numba"


class Scenario:
    """An :class:`EnvConfig` resolved against its map: the tables the simulator and planners share."""

    def __init__(self, config: EnvConfig, grid: GridMap | None = None):
        self.config = config
        self.map = grid if grid is not None else load_map(config.map)
        check_starts(self.map, config.n_uavs, config.actions)
        self.H, self.W = self.map.shape
        self.HW = self.H * self.W
        self.U = config.n_uavs
        self.n_actions = config.actions
        self.obstacle = self.map.obstacle.reshape(-1)
        self.nfz = self.map.nfz.reshape(-1)
        self.coverable = self.map.coverable.reshape(-1)
        self.n_coverable = int(self.coverable.sum())
        self.i_max = config.i_max or default_i_max(self.n_coverable, self.U, self.map.shape)
        self._build_move_tables()
        self._build_footprint()
        self._build_frontier_table()
        self._build_sensing_tables()

    # ---- tables ---------------------------------------------------------------------------------
    def _build_move_tables(self) -> None:
        """NEXT[cell, a] / BLOCKED[cell, a] for a in actions + WAIT + IDLE (the last two columns)."""
        heads = ACTION_HEADINGS[self.n_actions]
        A = len(heads) + 2
        self.action_heading = np.array(list(heads) + [-1, -1], np.int64)
        self.action_moves = self.action_heading >= 0
        self.action_hover = np.zeros(A, bool)
        self.action_hover[: len(heads)] = self.action_heading[: len(heads)] < 0
        self.action_idle = np.zeros(A, bool)
        self.action_idle[IDLE] = True
        self.action_wait = np.zeros(A, bool)
        self.action_wait[WAIT] = True
        rr, cc = np.divmod(np.arange(self.HW), self.W)
        nxt = np.repeat(np.arange(self.HW)[:, None], A, 1)
        blocked = np.zeros((self.HW, A), bool)
        for a, h in enumerate(heads):
            if h < 0:
                continue
            dr, dc = HEADINGS[h]
            r2, c2 = rr + dr, cc + dc
            inb = (r2 >= 0) & (r2 < self.H) & (c2 >= 0) & (c2 < self.W)
            cell = np.where(inb, r2 * self.W + c2, 0)
            ok = inb & ~self.obstacle[cell]
            nxt[:, a] = np.where(ok, cell, np.arange(self.HW))
            blocked[:, a] = ~ok
        # WAIT stays put; it is a blocked move (a collision) only where the UAV cannot hold: no hover in the
        # set and no obstacle or border next to it
        blocked[:, WAIT] = not self.action_hover.any() and ~blocked[:, : len(heads)].any(1)
        self.next_cell, self.blocked = nxt, blocked
        # turn class (0..4 in 45-degree steps) indexed [previous heading + 1, heading + 1]
        turn = np.zeros((9, 9), np.int64)
        for p in range(8):
            for h in range(8):
                d = abs(p - h) % 8
                turn[p + 1, h + 1] = min(d, 8 - d)
        self.turn_class = turn
        self.diagonal_heading = np.array([False, True] * 4)

    def _build_footprint(self) -> None:
        """FP[cell] = the coverable cells the camera sees from ``cell`` (padded with the sentinel HW)."""
        fh, fw = self.config.footprint
        r0, c0 = -((fh - 1) // 2) - ((fh - 1) % 2), -((fw - 1) // 2) - ((fw - 1) % 2)
        offs = [(r0 + i, c0 + j) for i in range(fh) for j in range(fw)]
        rr, cc = np.divmod(np.arange(self.HW), self.W)
        fp = np.full((self.HW, len(offs)), self.HW, np.int64)
        for k, (dr, dc) in enumerate(offs):
            r2, c2 = rr + dr, cc + dc
            inb = (r2 >= 0) & (r2 < self.H) & (c2 >= 0) & (c2 < self.W)
            cell = np.where(inb, r2 * self.W + c2, 0)
            fp[:, k] = np.where(inb & self.coverable[cell], cell, self.HW)
        self.footprint = fp
        self.footprint_area = len(offs)

    def _build_frontier_table(self) -> None:
        """NBRS[cell] = the coverable cells (with ``frontier_nfz``, the passable cells) one move away from such
        a ``cell`` (-1 padded): the graph of the ``frontier`` channel's distances."""
        moves = [a for a in range(self.n_actions) if self.action_moves[a]]
        nb = self.next_cell[:, moves]
        #: the cells the frontier distances run through (and are given for; the others read the cap)
        self.frontier_cells = self.coverable | (self.map.nfz.reshape(-1) if self.config.frontier_nfz else False)
        ok = ~self.blocked[:, moves] & self.frontier_cells[nb] & self.frontier_cells[:, None]
        self.frontier_nbrs = np.where(ok, nb, -1).astype(np.int64)

    def _build_sensing_tables(self) -> None:
        """With ``sensing`` = r: the window offsets, and GRID_NBRS[cell] = the in-map cell each move leads to
        from ``cell`` whatever it holds (-1 off the map): the graph the belief's frontier distances run on."""
        self.sensing = 0 if self.config.sensing == "known" else int(self.config.sensing)
        moves = [a for a in range(self.n_actions) if self.action_moves[a]]
        rr, cc = np.divmod(np.arange(self.HW), self.W)
        nb = np.full((self.HW, len(moves)), -1, np.int64)
        for k, a in enumerate(moves):
            dr, dc = HEADINGS[self.action_heading[a]]
            r2, c2 = rr + dr, cc + dc
            inb = (r2 >= 0) & (r2 < self.H) & (c2 >= 0) & (c2 < self.W)
            nb[:, k] = np.where(inb, r2 * self.W + c2, -1)
        self.grid_nbrs = nb
        #: the truth in channel-0 codes (0 free, 1 no-fly, 2 obstacle): what a revealed cell shows
        self.truth_codes = np.where(self.obstacle, 2, np.where(self.nfz, 1, 0)).astype(np.uint8)

    @property
    def sensed(self) -> bool:
        """True when the map is unknown to the planners (``sensing`` is a radius)."""
        return self.sensing > 0

    @property
    def n_channels(self) -> int:
        """Observation channels: 4, or 5 with the ``frontier`` channel."""
        return 5 if self.config.frontier else 4

    def observation_shape(self, view: str | None = None) -> tuple[int, int, int]:
        """(C, h, w) of one UAV's observation in ``view`` (default: the config's)."""
        if (view or self.config.view) == "ego":
            s = 2 * self.config.ego_radius + 1
            return (self.n_channels, s, s)
        return (self.n_channels, self.H, self.W)

    @property
    def observation_high(self) -> int:
        """The largest value an observation holds (for ``Box`` spaces)."""
        if self.config.frontier:
            return FRONTIER_CAP
        return UNKNOWN if self.sensed else 2

    # ---- starts and bounds ----------------------------------------------------------------------
    @cached_property
    def coverable_cells(self) -> np.ndarray:
        return np.flatnonzero(self.coverable)

    @property
    def fixed_starts(self) -> np.ndarray | None:
        """(U,) flat start cells from the map's S cells, or None when starts are drawn at random."""
        if self.config.starts == "map":
            return self.map_starts
        return None

    @property
    def map_starts(self) -> np.ndarray | None:
        """(U,) flat cells of the map's first U S cells, or None when the map has none."""
        if self.map.starts:
            return np.array([r * self.W + c for r, c in self.map.starts[: self.U]], np.int64)
        return None

    def sample_starts(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """(k, U) start cells: the map's S cells, or U distinct coverable cells drawn uniformly per copy
        (``mixed``: a fair coin per copy picks one or the other)."""
        fixed = self.fixed_starts
        if fixed is not None:
            return np.repeat(fixed[None], k, 0)
        keys = rng.random((k, len(self.coverable_cells)))
        out = self.coverable_cells[np.argsort(keys, 1)[:, : self.U]]
        if self.config.starts == "mixed" and self.map_starts is not None:
            out[rng.random(k) < 0.5] = self.map_starts
        return out

    @cached_property
    def graph(self) -> MoveGraph:
        """The move graph of this task and its searches (:class:`envs.graph.MoveGraph`)."""
        return MoveGraph(self)

    def distances_from(self, sources: np.ndarray) -> np.ndarray:
        """(HW,) steps from the nearest source through passable cells with this action set's moves."""
        return self.graph.distances(sources)

    def lower_bound(self, starts: np.ndarray) -> int:
        key = tuple(int(s) for s in np.asarray(starts).ravel())
        cache = self.__dict__.setdefault("_lb_cache", {})
        if key not in cache:
            cache[key] = self._lower_bound(np.asarray(key, np.int64))
        return cache[key]

    def _lower_bound(self, starts: np.ndarray) -> int:
        """Makespan lower bound for these starts: ``max(ceil(U0 / (U * k)), D)`` where ``U0`` is the
        number of coverable cells not covered at the start, ``k`` the most new cells one UAV can add in
        one step (1 for a 1x1 footprint), and ``D`` the largest, over those cells, of the fewest steps
        any UAV needs to bring the cell into its footprint. At least 1."""
        starts = np.asarray(starts, np.int64)
        covered = np.zeros(self.HW + 1, bool)
        covered[self.footprint[starts].ravel()] = True
        todo = self.coverable & ~covered[: self.HW]
        u0 = int(todo.sum())
        if u0 == 0:
            return 1
        fh, fw = self.config.footprint
        if fh * fw == 1:
            k = 1
        else:
            k = fh + fw - 1 if self.n_actions == 8 else max(fh, fw)
        dist = self.distances_from(starts)
        reach = np.full(self.HW + 1, np.iinfo(np.int64).max)
        ok = dist >= 0
        for j in range(self.footprint_area):  # time to see cell c = min over cells p whose footprint has c
            np.minimum.at(reach, self.footprint[ok, j], dist[ok])
        d = int(reach[: self.HW][todo].max())
        return max(math.ceil(u0 / (self.U * k)), d, 1)


@dataclass
class StepResult:
    reward: np.ndarray  #: (B, U) float32
    terminated: np.ndarray  #: (B,) bool: every coverable cell covered
    truncated: np.ndarray  #: (B,) bool: i_max reached first

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class CoverageSim:
    """``n_copies`` independent copies of one :class:`Scenario`, stepped together.

    :param scenario: the task, or an :class:`EnvConfig` to resolve
    :param n_copies: number of copies ``B``
    :param seed: seeds the generator used for random starts (the only randomness)
    :param backend: ``numba`` (the compiled fused step, default when numba imports) or ``numpy`` (the
        readable reference); both follow the same rules and give the same results. The environment
        variable ``UAVBENCH_SIM_BACKEND`` overrides the default.
    """

    def __init__(self, scenario: Scenario | EnvConfig, n_copies: int = 1, seed: int | None = None,
                 backend: str | None = None):
        self.sc = scenario if isinstance(scenario, Scenario) else Scenario(scenario)
        self.backend = resolve_backend(backend)
        sc = self.sc
        self.B, self.U = n_copies, sc.U
        self.rng = np.random.default_rng(seed)
        B, U = self.B, self.U
        self._bidx = np.arange(B)[:, None]
        self._cov_off = (np.arange(B) * (sc.HW + 1))[:, None]
        eye = np.eye(U, dtype=bool)
        pu, pv = np.nonzero(~eye)
        self._pair_i, self._pair_j = np.triu_indices(U, 1)
        inc = np.zeros((len(self._pair_i), U), np.uint8)  # pair -> the two UAVs in it
        inc[np.arange(len(self._pair_i)), self._pair_i] = 1
        inc[np.arange(len(self._pair_i)), self._pair_j] = 1
        self._pair_incidence = inc
        self._pair_u, self._pair_v = pu, pv
        # flat offsets into a (B, U, C, HW) observation for the self and others channels
        C = sc.n_channels
        self._off_self = ((np.arange(B)[:, None] * U + np.arange(U)[None]) * C + 1) * sc.HW
        self._off_other = ((np.arange(B)[:, None] * U + pv[None]) * C + 2) * sc.HW
        base = sc.truth_codes
        self._base = base
        self._build_step_tables()
        # state
        self.pos = np.zeros((B, U), np.int64)
        self.covered = np.zeros((B, sc.HW + 1), bool)  # last column: sentinel, always True
        self.n_covered = np.zeros(B, np.int64)
        self.heading = np.full((B, U), -1, np.int64)
        self.run = np.zeros((B, U), np.int64)
        self.t = np.zeros(B, np.int64)
        self.full_step = np.full(B, -1, np.int64)
        self.starts = np.zeros((B, U), np.int64)
        self.c_obstacle = np.zeros((B, U), np.int64)
        self.c_uav = np.zeros((B, U), np.int64)
        self.c_nfz = np.zeros((B, U), np.int64)
        self.c_revisit = np.zeros((B, U), np.int64)
        self.c_turns = np.zeros((B, U), np.int64)
        self.c_wait = np.zeros((B, U), np.int64)
        self.energy = np.zeros((B, U), np.float64)
        self.ret = np.zeros((B, U), np.float64)
        #: the team's shared map per copy in channel-0 codes (free 0, no-fly 1, obstacle 2, unknown 3), only
        #: with ``sensing`` = a radius (None when the map is known: the truth is every copy's belief). The
        #: compiled step copies only the cells a move brings into a window, so positions must change only
        #: through :meth:`step` and :meth:`reset` (which reveals whole windows)
        self.belief: np.ndarray | None = np.full((B, sc.HW), UNKNOWN, np.uint8) if sc.sensed else None
        if sc.sensed:
            r = sc.sensing
            dy, dx = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
            self._sense_dy, self._sense_dx = dy.ravel(), dx.ravel()
            self._belief_off = (np.arange(B) * sc.HW)[:, None, None]
        self._ego_templates: dict[tuple[int, int, np.dtype, bool], np.ndarray] = {}
        self.reset()

    def _build_step_tables(self) -> None:
        sc = self.sc
        rc, e = sc.config.reward, sc.config.energy
        f32 = np.float32
        self._r_straight = np.array([0.0, 0.0, rc.straight2, rc.straight3], f32)
        self._r_action = (rc.move * sc.action_moves + rc.hover * (sc.action_hover | sc.action_wait)).astype(f32)
        self._r_obstacle, self._r_revisit, self._r_nfz = f32(rc.obstacle), f32(rc.revisit), f32(rc.nfz)
        self._r_uav, self._r_reversal, self._r_new = f32(rc.uav), f32(rc.reversal), f32(rc.new_cell_weight)
        # [(previous heading + 1) * 9 + (heading + 1)]: turn class and energy of a move (-1: none yet)
        turn = np.zeros((9, 9), np.int64)
        energy = np.zeros((9, 9))
        costs = e.turn_costs()
        for p in range(-1, 8):
            for h in range(8):
                tc = 0 if p < 0 else int(sc.turn_class[p + 1, h + 1])
                turn[p + 1, h + 1] = tc
                energy[p + 1, h + 1] = (e.diagonal if sc.diagonal_heading[h] else e.move) + costs[tc]
        self._turn_tbl, self._energy_tbl = turn.ravel(), energy.ravel()
        self._hover_energy = e.hover
        self._r_params = np.array([rc.obstacle, rc.revisit, rc.nfz, rc.uav, rc.reversal, rc.new_cell_weight,
                                   rc.straight2, rc.straight3, rc.terminal], f32)

    # ---- episode control ------------------------------------------------------------------------
    def reset(self, mask: np.ndarray | None = None, seed: int | None = None,
              starts: np.ndarray | None = None) -> None:
        """Start new episodes in the copies selected by ``mask`` (all when None).

        :param seed: reseeds the generator first (for reproducible resets)
        :param starts: (k, U) or (U,) explicit start cells (flat indices) instead of the start rule
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        idx = np.arange(self.B) if mask is None else np.flatnonzero(mask)
        if len(idx) == 0:
            return
        sc = self.sc
        if starts is None:
            st = sc.sample_starts(self.rng, len(idx))
        else:
            st = np.broadcast_to(np.asarray(starts, np.int64), (len(idx), self.U))
        self.starts[idx] = st
        self.pos[idx] = st
        self.covered[idx] = False
        rows = np.repeat(idx[:, None], self.U * sc.footprint_area, 1)
        self.covered[rows, sc.footprint[st].reshape(len(idx), -1)] = True
        self.covered[idx, sc.HW] = True  # sentinel: non-coverable cells are never "new"
        self.n_covered[idx] = self.covered[idx, : sc.HW].sum(1)
        self.heading[idx] = -1
        self.run[idx] = 0
        self.t[idx] = 0
        self.full_step[idx] = np.where(self.n_covered[idx] == sc.n_coverable, 0, -1)
        for arr in (self.c_obstacle, self.c_uav, self.c_nfz, self.c_revisit, self.c_turns, self.c_wait, self.energy,
                    self.ret):
            arr[idx] = 0
        if self.belief is not None:
            self.belief[idx] = UNKNOWN
            reveal = np.zeros(self.B, bool)
            reveal[idx] = True
            self._reveal(reveal)

    def _reveal(self, mask: np.ndarray | None = None) -> None:
        """Copy the truth into the belief over the sensor window of every UAV (of the copies in ``mask``)."""
        sc, bel = self.sc, self.belief
        assert bel is not None
        if self.backend == "numba":
            from envs._kernel import reveal_kernel

            m = np.ones(self.B, np.bool_) if mask is None else np.ascontiguousarray(mask, np.bool_)
            reveal_kernel(self.pos, bel, sc.truth_codes, sc.H, sc.W, sc.sensing, m)
            return
        pos = self.pos if mask is None else np.where(mask[:, None], self.pos, -1)
        py, px = np.divmod(pos, sc.W)
        y = py[:, :, None] + self._sense_dy
        x = px[:, :, None] + self._sense_dx
        ok = (y >= 0) & (y < sc.H) & (x >= 0) & (x < sc.W) & (pos[:, :, None] >= 0)
        cell = y * sc.W + x
        bel.reshape(-1)[(self._belief_off + cell)[ok]] = sc.truth_codes[cell[ok]]

    # ---- the step -------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every copy by one step. ``actions``: (B, U) ints in ``0..n_actions-1``, ``IDLE`` or ``WAIT``.

        A copy whose episode has ended must be :meth:`reset` before it is stepped again.
        """
        if self.backend == "numba":
            return self._step_numba(actions)
        sc, B, U = self.sc, self.B, self.U
        a = np.asarray(actions).reshape(B, U)  # IDLE (-1) and WAIT (-2) index the last two columns of every table
        cur = self.pos
        tgt = sc.next_cell[cur, a]
        blocked = sc.blocked[cur, a]

        # UAV-UAV conflicts over pairs (i, j): same target cell, or a swap; both stay, until none is left
        collided = None
        if U > 1:
            pi, pj = self._pair_i, self._pair_j
            ci, cj = cur[:, pi], cur[:, pj]
            for _ in range(U):
                ti, tj = tgt[:, pi], tgt[:, pj]
                pc = (ti == tj) | ((ti == cj) & (tj == ci))
                if not pc.any():
                    break
                conflict = (pc.view(np.uint8) @ self._pair_incidence) > 0
                collided = conflict if collided is None else collided | conflict
                tgt = np.where(conflict, cur, tgt)
        moved = tgt != cur
        heading_a = sc.action_heading[a]

        # coverage (the sentinel column HW is always True, so non-coverable cells are never new)
        cov_flat = self.covered.reshape(-1)
        if sc.footprint_area == 1:
            flat = self._cov_off + sc.footprint[tgt, 0]
            before = cov_flat[flat]
            newly = ~before
            revisit = before & sc.coverable[tgt]
            cov_flat[flat] = True
            self.n_covered += np.count_nonzero(newly, axis=1)
        else:
            revisit = cov_flat[self._cov_off + tgt] & sc.coverable[tgt]
            flat = (self._cov_off[:, :, None] + sc.footprint[tgt]).reshape(B, -1)
            before = cov_flat[flat]
            newly = np.count_nonzero(~before.reshape(B, U, -1), axis=2)
            cov_flat[flat] = True
            self.n_covered = np.count_nonzero(self.covered[:, : sc.HW], axis=1)
        idle = sc.action_idle[a]
        revisit &= ~idle
        entered = sc.nfz[tgt] & ~sc.nfz[cur]

        # energy, turns, straight runs: one lookup in (previous heading, heading) tables
        hidx = self.heading * 9 + heading_a + 10
        turn = self._turn_tbl[hidx] * moved
        energy = np.where(moved, self._energy_tbl[hidx], self._hover_energy)
        self.run = (self.run * (turn == 0) + 1) * moved
        self.heading = np.where(moved, heading_a, self.heading)

        # rewards (per UAV)
        rc = sc.config.reward
        r = self._r_action[a] + self._r_obstacle * blocked + self._r_revisit * revisit + self._r_nfz * entered
        if collided is not None:
            r += self._r_uav * collided
        if rc.uses_energy1:
            r += self._r_straight[np.minimum(self.run, 3)]
        if rc.uses_energy2:
            r += self._r_reversal * (turn == 4)
        if rc.new_cell_weight:
            r += self._r_new * newly

        # bookkeeping
        self.pos = tgt
        self.t += 1
        terminated = self.n_covered == sc.n_coverable
        truncated = self.t >= sc.i_max
        if terminated.any():
            self.full_step = np.where(terminated & (self.full_step < 0), self.t, self.full_step)
            truncated &= ~terminated
        done = terminated | truncated
        if idle.any():
            r *= ~idle
        if done.any():
            if rc.terminal_r2:
                bonus = np.full(B, rc.terminal)
            else:  # R1 = F * (C_cov * i_max) / (C_total * i_mission)
                bonus = rc.terminal * (self.n_covered * sc.i_max) / (sc.n_coverable * self.t)
            r += np.where(done, bonus, 0.0).astype(np.float32)[:, None]
        self.c_obstacle += blocked
        if collided is not None:
            self.c_uav += collided
        self.c_nfz += entered
        self.c_revisit += revisit
        self.c_turns += turn > 0
        self.c_wait += sc.action_wait[a] & ~blocked
        self.energy += energy
        self.ret += r
        if self.belief is not None:
            self._reveal()
        return StepResult(r, terminated, truncated)

    def _step_numba(self, actions: np.ndarray) -> StepResult:
        from envs._kernel import step_kernel

        sc, rc = self.sc, self.sc.config.reward
        a = np.ascontiguousarray(actions, dtype=np.int64).reshape(self.B, self.U)
        if self.belief is not None:
            return self._step_numba_sensed(a)
        reward, terminated, truncated, _ = step_kernel(
            a, self.pos, self.heading, self.run, self.covered, self.n_covered, self.t, self.full_step,
            self.c_obstacle, self.c_uav, self.c_nfz, self.c_revisit, self.c_turns, self.c_wait, self.energy, self.ret,
            sc.next_cell, sc.blocked, sc.action_heading, sc.action_moves, sc.action_idle, sc.action_wait, sc.footprint,
            sc.coverable, sc.nfz, self._turn_tbl, self._energy_tbl, self._r_action, self._r_params,
            float(self._hover_energy), rc.uses_energy1, rc.uses_energy2, rc.terminal_r2, sc.n_coverable,
            sc.i_max, sc.HW)
        return StepResult(reward, terminated, truncated)

    def _step_numba_sensed(self, a: np.ndarray) -> StepResult:
        # the same step and the reveal of every UAV's window, in one compiled call
        from envs._kernel import step_reveal_kernel

        sc, rc = self.sc, self.sc.config.reward
        reward, terminated, truncated, _ = step_reveal_kernel(
            a, self.pos, self.heading, self.run, self.covered, self.n_covered, self.t, self.full_step,
            self.c_obstacle, self.c_uav, self.c_nfz, self.c_revisit, self.c_turns, self.c_wait, self.energy, self.ret,
            sc.next_cell, sc.blocked, sc.action_heading, sc.action_moves, sc.action_idle, sc.action_wait, sc.footprint,
            sc.coverable, sc.nfz, self._turn_tbl, self._energy_tbl, self._r_action, self._r_params,
            float(self._hover_energy), rc.uses_energy1, rc.uses_energy2, rc.terminal_r2, sc.n_coverable,
            sc.i_max, sc.HW, self.belief, sc.truth_codes, sc.H, sc.W, sc.sensing)
        return StepResult(reward, terminated, truncated)

    # ---- observations ---------------------------------------------------------------------------
    def observe(self, view: str | None = None) -> np.ndarray:
        """A new (B, U, C, h, w) uint8 array, one image per UAV, channels:

        0. obstacles and no-fly zones (2 obstacle or off-map, 1 no-fly zone, 0 free; with ``sensing``, from
           the belief: 3 a cell not revealed yet)
        1. this UAV (1 at its cell)
        2. the other UAVs (1 at their cells)
        3. covered cells (1)
        4. with ``config.frontier`` only: moves to the nearest uncovered cell (:meth:`frontier_distance`)

        ``full`` (default from the config): the whole H x W map. ``ego``: a (2r+1) x (2r+1) window
        centred on the UAV, so one policy runs on maps of any size with any number of UAVs.
        """
        view = view or self.sc.config.view
        if view == "ego":
            return self._observe_ego(self.sc.config.ego_radius)
        sc, B, U, C = self.sc, self.B, self.U, self.sc.n_channels
        obs = np.zeros((B, U, C, sc.HW), np.uint8)
        obs[:, :, 0] = self._base if self.belief is None else self.belief[:, None]
        obs[:, :, 3] = self.covered[:, None, : sc.HW]
        if C > 4:
            obs[:, :, 4] = self.frontier_distance()[:, None]
        flat = obs.reshape(-1)
        flat[(self._off_self + self.pos).ravel()] = 1
        if U > 1:
            flat[(self._off_other + self.pos[:, self._pair_u]).ravel()] = 1
        return obs.reshape(B, U, C, sc.H, sc.W)

    def frontier_distance(self) -> np.ndarray:
        """(B, HW) uint8: every cell's distance in moves, through coverable cells (and no-fly cells, with
        ``frontier_nfz``), to the nearest uncovered coverable cell of its copy, capped at ``FRONTIER_CAP``
        (also for obstacles, no-fly cells without ``frontier_nfz``, and all cells once everything is
        covered). The ``frontier`` observation channel."""
        sc = self.sc
        if self.belief is not None:
            # on the belief: distances through cells not known to be blocked (free or unknown; no-fly too with
            # frontier_nfz) to the nearest cell that may still need covering: unknown cells count as free and
            # to be covered
            return belief_frontier_distance(self.covered, self.belief, sc.grid_nbrs, FRONTIER_CAP,
                                            bool(sc.config.frontier_nfz), UNKNOWN, self.backend == "numba")
        return frontier_distance(self.covered, sc.coverable, sc.frontier_cells, sc.frontier_nbrs, FRONTIER_CAP,
                                 self.backend == "numba")

    def belief_codes(self) -> np.ndarray:
        """(B, HW) uint8: what the team knows of the map, in channel-0 codes (free 0, no-fly 1, obstacle 2,
        unknown 3); the truth for every copy when the map is known. What a planner that plays fair reads."""
        if self.belief is None:
            return np.broadcast_to(self._base, (self.B, self.sc.HW))
        return self.belief

    def ego_canvas(self, r: int, dtype: Any = np.uint8) -> tuple[np.ndarray, np.ndarray]:
        """The source of every UAV's ego window: one padded canvas per copy, (B, C + 1, H + 2r, W + 2r), with
        channels 0 obstacles and no-fly zones (2 off the map), 1 zeros, 2 all UAVs, 3 covered, (4 frontier,)
        then a ones channel; and each UAV's window origin, (B, U) flat indices into the canvas array. UAV
        ``u``'s window is ``canvas[b, :C, py:py + 2r + 1, px:px + 2r + 1]`` with its centre set to 1 in
        channel 1 (itself) and to 0 in channel 2 (the others): :meth:`observe` ``("ego")``. The zeros and
        ones channels let a consumer read the windows straight from the canvas by index
        (``NumpyActor.from_canvas``)."""
        canvas, py, px = self._canvas(r, dtype, True)
        ch, Hp, Wp = canvas.shape[1:]
        return canvas, self._bidx * (ch * Hp * Wp) + py * Wp + px

    def _canvas(self, r: int, dtype: Any, ones: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # the observation channels of the ego canvas (and the ones channel), and the window origins (py, px)
        sc, B, C = self.sc, self.B, self.sc.n_channels
        H, W = sc.H, sc.W
        key = (B, r, np.dtype(dtype), ones)
        tmpl = self._ego_templates.get(key)
        if tmpl is None:
            tmpl = np.zeros((B, C + ones, H + 2 * r, W + 2 * r), dtype)
            tmpl[:, 0] = 2
            tmpl[:, 0, r:r + H, r:r + W] = self._base.reshape(H, W)
            if C > 4:
                tmpl[:, 4] = FRONTIER_CAP
            if ones:
                tmpl[:, C] = 1
            self._ego_templates[key] = tmpl
        canvas = tmpl.copy()
        inner = canvas[:, :, r:r + H, r:r + W]
        if self.belief is not None:
            inner[:, 0] = self.belief.reshape(B, H, W)
        inner[:, 3] = self.covered[:, : sc.HW].reshape(B, H, W)
        if C > 4:
            inner[:, 4] = self.frontier_distance().reshape(B, H, W)
        py, px = np.divmod(self.pos, W)  # window top-left in padded coords equals the UAV cell
        inner[:, 2][self._bidx, py, px] = 1
        return canvas, py, px

    def _observe_ego(self, r: int) -> np.ndarray:
        # every UAV's window is one gather from a sliding-window view of its copy's canvas (or one slice)
        canvas, py, px = self._canvas(r, np.uint8, False)
        side = 2 * r + 1
        if self.B * self.U <= 8:
            # few windows (one-copy sims, e.g. a new map every episode): slicing is half the cost of the view
            obs = np.empty((self.B, self.U, canvas.shape[1], side, side), np.uint8)
            for b in range(self.B):
                for u in range(self.U):
                    y, x = py[b, u], px[b, u]
                    obs[b, u] = canvas[b, :, y:y + side, x:x + side]
        else:
            win = np.lib.stride_tricks.sliding_window_view(canvas, (side, side), axis=(2, 3))
            obs = win[self._bidx, :, py, px]  # (B, U, C, side, side), a copy
        obs[:, :, 2, r, r] = 0
        obs[:, :, 1, r, r] = 1
        return obs

    def observation_shape(self, view: str | None = None) -> tuple[int, int, int]:
        return self.sc.observation_shape(view)

    # ---- metrics --------------------------------------------------------------------------------
    def episode_metrics(self, b: int = 0) -> EpisodeMetrics:
        """The metrics of copy ``b``'s episode so far (call before resetting it)."""
        sc = self.sc
        lb = sc.lower_bound(self.starts[b])
        full = bool(self.full_step[b] >= 0)
        steps = int(self.t[b])
        return EpisodeMetrics(
            coverage=float(self.n_covered[b] / sc.n_coverable),
            full_coverage=full,
            full_coverage_step=int(self.full_step[b]) if full else None,
            steps=steps,
            lower_bound=lb,
            makespan_ratio=(int(self.full_step[b]) if full else max(steps, sc.i_max)) / lb,
            collisions_obstacle=int(self.c_obstacle[b].sum()),
            collisions_uav=int(self.c_uav[b].sum()),
            nfz_entries=int(self.c_nfz[b].sum()),
            revisits=int(self.c_revisit[b].sum()),
            turns=int(self.c_turns[b].sum()),
            waits=int(self.c_wait[b].sum()),
            energy=float(self.energy[b].sum()),
            energy_per_uav=[float(v) for v in self.energy[b]],
            episode_return=float(self.ret[b].sum()),
            return_per_uav=[float(v) for v in self.ret[b]],
        )

    # ---- views for planners ---------------------------------------------------------------------
    def positions_rc(self) -> np.ndarray:
        """(B, U, 2) positions as (row, col)."""
        return np.stack(np.divmod(self.pos, self.sc.W), -1)

    def covered_grid(self) -> np.ndarray:
        """(B, H, W) bool: covered coverable cells."""
        return self.covered[:, : self.sc.HW].reshape(self.B, self.sc.H, self.sc.W)

    def state_dict(self) -> dict[str, Any]:
        return {"pos": self.pos.copy(), "covered": self.covered.copy(), "t": self.t.copy()}
