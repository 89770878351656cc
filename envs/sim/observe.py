"""The observations of :class:`envs.sim.CoverageSim` (a mixin): one image per UAV, the whole map or an ego
window, and the frontier channel's distances."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.config import FRONTIER_CAP, UNKNOWN
from envs.graph import belief_frontier_distance, frontier_distance

#: the frontier argument of the compiled observations without a frontier channel (never read)
_NO_FRONTIER = np.zeros((1, 1), np.uint8)
_KERNELS: list[Any] = []


#: from this many ego windows on, the kernel compiled for the window's side (envs._kernel.ego_obs_kernel_of)
EGO_SPECIALISED = 16


def _kernels() -> list[Any]:
    """(full_obs_kernel, ego_obs_kernel, ego_obs_kernel_of), imported once (numba loads with its backend only)."""
    if not _KERNELS:
        from envs._kernel import ego_obs_kernel, ego_obs_kernel_of, full_obs_kernel

        _KERNELS.extend((full_obs_kernel, ego_obs_kernel, ego_obs_kernel_of))
    return _KERNELS


class Observations:
    """:meth:`observe` and its parts, reading the simulator's state through ``self``."""

    sc: Any
    B: int
    U: int
    pos: np.ndarray
    covered: np.ndarray
    belief: np.ndarray | None
    backend: str
    _base: np.ndarray
    _bidx: np.ndarray
    _off_self: np.ndarray
    _off_other: np.ndarray
    _pair_u: np.ndarray
    _pair_v: np.ndarray
    _ego_templates: dict[tuple[int, int, np.dtype, bool], np.ndarray]

    @property
    def _cells0(self) -> np.ndarray:
        """Channel 0 of a known map for the compiled observations: (1, HW), shared by every copy."""
        return self._base.reshape(1, -1)

    def observe(self, view: str | None = None, copies: np.ndarray | None = None) -> np.ndarray:
        """A new (B, U, C, h, w) uint8 array, one image per UAV, channels:

        0. obstacles and no-fly zones (2 obstacle or off-map, 1 no-fly zone, 0 free; with ``sensing``, from
           the belief: 3 a cell not revealed yet)
        1. this UAV (1 at its cell)
        2. the other UAVs (1 at their cells)
        3. covered cells (1)
        4. with ``config.frontier`` only: moves to the nearest uncovered cell (:meth:`frontier_distance`)

        ``full`` (default from the config): the whole H x W map. ``ego``: a (2r+1) x (2r+1) window
        centred on the UAV, so one policy runs on maps of any size with any number of UAVs.

        ``copies``: the indices of the copies to observe (default all), e.g. the few just reset; the result is
        then (len(copies), U, C, h, w), equal to those rows of the whole observation.
        """
        view = view or self.sc.config.view
        if self.backend == "numba":
            return self._observe_compiled(view, copies)
        if view == "ego":
            return self._observe_ego(self.sc.config.ego_radius, copies)
        sc, U, C = self.sc, self.U, self.sc.n_channels
        B, pos, covered, belief, _ = self._state(copies)
        obs = np.zeros((B, U, C, sc.HW), np.uint8)
        obs[:, :, 0] = self._base if belief is None else belief[:, None]
        obs[:, :, 3] = covered[:, None, : sc.HW]
        if C > 4:
            obs[:, :, 4] = self.frontier_distance(copies)[:, None]
        flat = obs.reshape(-1)
        if copies is None:
            off_self, off_other = self._off_self, self._off_other
        else:  # the offsets of a (len(copies), U, C, HW) array, as the constructor's for B copies
            rows = np.arange(B)[:, None] * U
            off_self = ((rows + np.arange(U)[None]) * C + 1) * sc.HW
            off_other = ((rows + self._pair_v[None]) * C + 2) * sc.HW
        flat[(off_self + pos).ravel()] = 1
        if U > 1:
            flat[(off_other + pos[:, self._pair_u]).ravel()] = 1
        return obs.reshape(B, U, C, sc.H, sc.W)

    def _observe_compiled(self, view: str, copies: np.ndarray | None) -> np.ndarray:
        # the numpy paths below written by one compiled loop straight into the new array: no canvas, no
        # temporaries, one call
        sc, C = self.sc, self.sc.n_channels
        B, pos, covered, belief, _ = self._state(copies)
        cells0 = self._cells0 if belief is None else belief
        frontier = self.frontier_distance(copies) if C > 4 else _NO_FRONTIER
        if view == "ego":
            r = sc.config.ego_radius
            side = 2 * r + 1
            obs = np.empty((B, self.U, C, side, side), np.uint8)
            if B * self.U >= EGO_SPECIALISED:
                kernel = _kernels()[2](side)
                kernel(obs.reshape(-1, side, side), pos, cells0, covered, frontier, sc.W, FRONTIER_CAP, C)
            else:
                _kernels()[1](obs, pos, cells0, covered, frontier, sc.W, r, FRONTIER_CAP)
            return obs
        obs = np.empty((B, self.U, C, sc.H, sc.W), np.uint8)
        _kernels()[0](obs.reshape(-1, sc.HW), pos, cells0, covered, frontier, C)
        return obs

    def _state(self, copies: np.ndarray | None) -> tuple[int, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """(n, pos, covered, belief, copy index column) of all copies, or of the ``copies`` given."""
        if copies is None:
            return self.B, self.pos, self.covered, self.belief, self._bidx
        idx = np.asarray(copies, np.int64).reshape(-1)
        belief = None if self.belief is None else self.belief[idx]
        return len(idx), self.pos[idx], self.covered[idx], belief, np.arange(len(idx))[:, None]

    def frontier_distance(self, copies: np.ndarray | None = None) -> np.ndarray:
        """(B, HW) uint8: every cell's distance in moves, through coverable cells (and no-fly cells, with
        ``frontier_nfz``), to the nearest uncovered coverable cell of its copy, capped at ``FRONTIER_CAP``
        (also for obstacles, no-fly cells without ``frontier_nfz``, and all cells once everything is
        covered). The ``frontier`` observation channel (``copies``: of those copies only)."""
        sc = self.sc
        _, _, covered, belief, _ = self._state(copies)
        if belief is not None:
            # on the belief: distances through cells not known to be blocked (free or unknown; no-fly too with
            # frontier_nfz) to the nearest cell that may still need covering: unknown cells count as free and
            # to be covered
            return belief_frontier_distance(covered, belief, sc.grid_nbrs, FRONTIER_CAP,
                                            bool(sc.config.frontier_nfz), UNKNOWN, self.backend == "numba")
        return frontier_distance(covered, sc.coverable, sc.frontier_cells, sc.frontier_nbrs, FRONTIER_CAP,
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

    def _canvas(self, r: int, dtype: Any, ones: bool,
                copies: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # the observation channels of the ego canvas (and the ones channel), and the window origins (py, px)
        sc, C = self.sc, self.sc.n_channels
        B, pos, covered, belief, bidx = self._state(copies)
        H, W = sc.H, sc.W
        key = (self.B, r, np.dtype(dtype), ones)  # a few copies' canvas is the first rows of all copies'
        tmpl = self._ego_templates.get(key)
        if tmpl is None:
            tmpl = np.zeros((self.B, C + ones, H + 2 * r, W + 2 * r), dtype)
            tmpl[:, 0] = 2
            tmpl[:, 0, r:r + H, r:r + W] = self._base.reshape(H, W)
            if C > 4:
                tmpl[:, 4] = FRONTIER_CAP
            if ones:
                tmpl[:, C] = 1
            self._ego_templates[key] = tmpl
        canvas = tmpl.copy() if copies is None else tmpl[:B].copy()
        inner = canvas[:, :, r:r + H, r:r + W]
        if belief is not None:
            inner[:, 0] = belief.reshape(B, H, W)
        inner[:, 3] = covered[:, : sc.HW].reshape(B, H, W)
        if C > 4:
            inner[:, 4] = self.frontier_distance(copies).reshape(B, H, W)
        py, px = np.divmod(pos, W)  # window top-left in padded coords equals the UAV cell
        inner[:, 2][bidx, py, px] = 1
        return canvas, py, px

    def _observe_ego(self, r: int, copies: np.ndarray | None = None) -> np.ndarray:
        # every UAV's window is one gather from a sliding-window view of its copy's canvas (or one slice)
        canvas, py, px = self._canvas(r, np.uint8, False, copies)
        side = 2 * r + 1
        B = canvas.shape[0]
        if B * self.U <= 8:
            # few windows (one-copy sims, e.g. a new map every episode): slicing is half the cost of the view
            obs = np.empty((B, self.U, canvas.shape[1], side, side), np.uint8)
            for b in range(B):
                for u in range(self.U):
                    y, x = py[b, u], px[b, u]
                    obs[b, u] = canvas[b, :, y:y + side, x:x + side]
        else:
            win = np.lib.stride_tricks.sliding_window_view(canvas, (side, side), axis=(2, 3))
            obs = win[np.arange(B)[:, None] if copies is not None else self._bidx, :, py, px]  # a copy
        obs[:, :, 2, r, r] = 0
        obs[:, :, 1, r, r] = 1
        return obs

    def observation_shape(self, view: str | None = None) -> tuple[int, int, int]:
        return self.sc.observation_shape(view)
