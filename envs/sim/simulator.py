"""The batched simulator: :class:`CoverageSim`, ``B`` copies of one :class:`~envs.sim.scenario.Scenario`
advanced by one ``step`` (numpy, or the compiled kernel of ``envs/_kernel.py``)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.config import UNKNOWN, EnvConfig
from envs.metrics import EpisodeMetrics
from envs.sim.observe import Observations
from envs.sim.scenario import Scenario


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


@dataclass
class StepResult:
    reward: np.ndarray  #: (B, U) float32
    terminated: np.ndarray  #: (B,) bool: every coverable cell covered
    truncated: np.ndarray  #: (B,) bool: i_max reached first

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class CoverageSim(Observations):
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

        A copy whose episode has ended must be :meth:`reset` before it is stepped again. The numpy step below
        is the readable reference: moves, conflicts, coverage, energy, rewards, the episode's end, counters.
        """
        if self.backend == "numba":
            return self._step_numba(actions)
        sc, B, U = self.sc, self.B, self.U
        a = np.asarray(actions).reshape(B, U)  # IDLE (-1) and WAIT (-2) index the last two columns of every table
        cur = self.pos
        blocked = sc.blocked[cur, a]
        tgt, collided = self._resolve_conflicts(cur, sc.next_cell[cur, a])
        moved = tgt != cur
        newly, revisit = self._cover(tgt)
        idle = sc.action_idle[a]
        revisit &= ~idle
        entered = sc.nfz[tgt] & ~sc.nfz[cur]
        turn, energy = self._turn_energy(moved, sc.action_heading[a])
        r = self._rewards(a, blocked, revisit, entered, collided, turn, newly)
        terminated, truncated = self._advance(tgt, r, idle)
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

    def _resolve_conflicts(self, cur: np.ndarray, tgt: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """UAV-UAV conflicts over pairs (i, j): same target cell, or a swap; both stay, until none is left.
        Returns the targets and who collided (None: nobody could, one UAV)."""
        collided = None
        if self.U > 1:
            pi, pj = self._pair_i, self._pair_j
            ci, cj = cur[:, pi], cur[:, pj]
            for _ in range(self.U):
                ti, tj = tgt[:, pi], tgt[:, pj]
                pc = (ti == tj) | ((ti == cj) & (tj == ci))
                if not pc.any():
                    break
                conflict = (pc.view(np.uint8) @ self._pair_incidence) > 0
                collided = conflict if collided is None else collided | conflict
                tgt = np.where(conflict, cur, tgt)
        return tgt, collided

    def _cover(self, tgt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cover every UAV's footprint at ``tgt``: the new cells (a flag, or a count with a wider footprint)
        and the revisits (the sentinel column HW is always True, so non-coverable cells are never new)."""
        sc, B, U = self.sc, self.B, self.U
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
        return newly, revisit

    def _turn_energy(self, moved: np.ndarray, heading_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Energy, turns, straight runs: one lookup in (previous heading, heading) tables; headings updated."""
        hidx = self.heading * 9 + heading_a + 10
        turn = self._turn_tbl[hidx] * moved
        energy = np.where(moved, self._energy_tbl[hidx], self._hover_energy)
        self.run = (self.run * (turn == 0) + 1) * moved
        self.heading = np.where(moved, heading_a, self.heading)
        return turn, energy

    def _rewards(self, a: np.ndarray, blocked: np.ndarray, revisit: np.ndarray, entered: np.ndarray,
                 collided: np.ndarray | None, turn: np.ndarray, newly: np.ndarray) -> np.ndarray:
        """The rewards of the step, per UAV (before the episode's end)."""
        rc = self.sc.config.reward
        r = self._r_action[a] + self._r_obstacle * blocked + self._r_revisit * revisit + self._r_nfz * entered
        if collided is not None:
            r += self._r_uav * collided
        if rc.uses_energy1:
            r += self._r_straight[np.minimum(self.run, 3)]
        if rc.uses_energy2:
            r += self._r_reversal * (turn == 4)
        if rc.new_cell_weight:
            r += self._r_new * newly
        return r

    def _advance(self, tgt: np.ndarray, r: np.ndarray, idle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move to ``tgt``, tick the clock, end the episodes that are over (``r``: idle UAVs get nothing, the
        terminal reward is added in place); returns ``terminated`` and ``truncated``."""
        sc, rc = self.sc, self.sc.config.reward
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
                bonus = np.full(self.B, rc.terminal)
            else:  # R1 = F * (C_cov * i_max) / (C_total * i_mission)
                bonus = rc.terminal * (self.n_covered * sc.i_max) / (sc.n_coverable * self.t)
            r += np.where(done, bonus, 0.0).astype(np.float32)[:, None]
        return terminated, truncated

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
