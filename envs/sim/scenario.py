"""A task resolved against its map (:class:`Scenario`): the move, footprint, frontier and sensing tables the
simulator and the planners share, the start rules and the makespan lower bound; the action sets."""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from envs.config import FRONTIER_CAP, UNKNOWN, EnvConfig
from envs.graph import MoveGraph
from envs.maps import GridMap, check_starts, load_map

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
