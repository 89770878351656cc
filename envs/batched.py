"""B copies of the task stepped for all UAVs at once, arrays in and arrays out: :class:`BatchedCoverageEnv`.

The shape of TorchRL's batched envs, EnvPool and Gymnasium's vector envs, over the batched simulator:

=================  ====================================================================================
``reset(seed)``    ``(obs, infos)``; ``seed``: an int ``s`` (copy ``i`` gets ``s + i``, Gymnasium's rule), a
                   list of B seeds, or None (every copy's generator goes on: its next episode)
``step(actions)``  ``actions`` (B, U) ints in ``0..n_actions-1``; returns ``(obs, rewards, terminations,
                   truncations, infos)``
observations       (B, U, C, h, w) uint8, the simulator's images (``view``, ``frontier``, ``sensing``)
rewards            (B, U) float32
terminations       (B,) bool: every coverable cell covered (all UAVs of a copy end together)
truncations        (B,) bool: ``i_max`` reached first
infos              a dict of arrays, the same keys every step from ``reset`` on: ``coverage`` (B,) float64,
                   ``collisions`` and ``nfz_entries`` (B, U) int64 (this episode's counts, per UAV),
                   ``metric_<name>`` (B,) float64 for every scalar of the episode metrics (0 until the copy's
                   episode ends, its figures at the step it ends; ``metric_full_coverage_step`` -1 when not
                   reached), ``final_obs`` (B, U, C, h, w) and ``_final_obs`` (B,) bool; with
                   ``action_mask=True`` also ``action_mask`` (B, U, n_actions) bool (False: the move is off
                   the map or into an obstacle; for the observation returned)
=================  ====================================================================================

**Auto-reset** (Gymnasium's ``SAME_STEP`` mode, SB3's convention): a copy whose episode ends in a step is reset
in that same step. Its row of ``obs`` is then the new episode's first observation, its row of
``infos["final_obs"]`` the observation the episode ended in (``_final_obs`` marks those rows; the other rows
equal ``obs``, and the array may be ``obs`` itself when no copy ended), and its ``coverage``,
``collisions``, ``nfz_entries`` and ``metric_*`` entries are the ended episode's. The next action of that
copy is the new episode's first.

``autoreset=False``: an ended copy stays as it ended (``final_obs`` is ``obs``) and :meth:`step` refuses to run
until :meth:`reset` starts every copy again (what a one-copy view such as the PettingZoo env needs).

**Seeding per copy**: every copy draws its start cells (and, with ``episode_maps``, its maps) from its own
generator, so copy ``i`` reset with seed ``s`` flies exactly what a one-copy env (or the PettingZoo env) reset
with seed ``s`` flies, whatever the other copies do.

**A new generated map every episode** (``episode_maps``: ``KIND:MIN-MAX`` specs, :mod:`envs.episode_maps`):
every copy is then its own one-copy simulator, rebuilt on a fresh map when its episode ends (a simulator's
tables belong to one map); the ego view keeps the observation shape the same on every map.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np

from envs.config import EnvConfig
from envs.episode_maps import EpisodeMapSampler, parse_episode_maps
from envs.metrics import METRIC_KEYS, flat_metrics
from envs.sim import CoverageSim, Scenario, joint_move_rule

_MAX = np.maximum.reduce  # the ufunc's reduce: a third of ndarray.max()'s cost at B = 1


def per_copy_seeds(seed: int | Sequence[int] | None, n: int) -> list[int | None]:
    """The seed of each of ``n`` copies: ``s + i`` for an int ``s``, the list as given, or None for each."""
    if seed is None:
        return [None] * n
    if isinstance(seed, bool):
        raise ValueError(f"reset: seed must be an integer or a list of {n}, got {seed!r}")
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds = [int(s) for s in seed]
    if len(seeds) != n:
        raise ValueError(f"reset: {len(seeds)} seeds for {n} copies")
    return list(seeds)


class BatchedCoverageEnv:
    """``n_copies`` copies x ``n_uavs`` UAVs of one task, stepped together (see the module docstring).

    :param config: the task (an :class:`EnvConfig` or a resolved :class:`Scenario`)
    :param n_copies: B
    :param episode_maps: ``KIND:MIN-MAX`` specs: every copy flies a new generated map every episode (ego view)
    :param action_mask: add ``infos["action_mask"]``
    :param shield: actions pass through :func:`envs.sim.joint_move_rule` (no UAV-UAV collision)
    :param autoreset: reset an ended copy in the step it ends (default), or leave it ended until :meth:`reset`
    :param backend: the simulator's (``numba`` or ``numpy``; default as :class:`CoverageSim`)
    """

    def __init__(self, config: EnvConfig | Scenario, n_copies: int = 1, *,
                 episode_maps: Sequence[str] | None = None, action_mask: bool = False, shield: bool = False,
                 autoreset: bool = True, backend: str | None = None):
        if not isinstance(n_copies, (int, np.integer)) or isinstance(n_copies, bool) or n_copies < 1:
            raise ValueError(f"n_copies must be an integer >= 1, got {n_copies!r}")
        self.scenario = config if isinstance(config, Scenario) else Scenario(config)
        self.config = self.scenario.config
        self.B, self.U = int(n_copies), self.scenario.U
        self.n_actions = self.scenario.n_actions
        self.action_mask, self.shield, self.autoreset, self.backend = action_mask, shield, autoreset, backend
        self._specs = parse_episode_maps(list(episode_maps)) if episode_maps else None
        if self._specs and self.config.view != "ego":
            raise ValueError("a new map every episode needs the ego view (the full view's shape is the map's)")
        self._samplers: list[EpisodeMapSampler] = []
        self._rngs: list[np.random.Generator] = []
        #: one simulator of B copies, or (episode_maps) B one-copy simulators
        self.sims: list[CoverageSim] = [] if self._specs else [CoverageSim(self.scenario, self.B, backend=backend)]
        shape = self.scenario.observation_shape()
        self.single_observation_space = gymnasium.spaces.Box(0, self.scenario.observation_high, shape, np.uint8)
        self.single_action_space = gymnasium.spaces.Discrete(self.n_actions)
        self.observation_space = gymnasium.spaces.Box(0, self.scenario.observation_high, (self.B, self.U, *shape),
                                                      np.uint8)
        self.action_space = gymnasium.spaces.MultiDiscrete(np.full((self.B, self.U), self.n_actions))
        z = np.zeros(self.B)
        z.flags.writeable = False
        self._no_metrics = {f"metric_{k}": z for k in METRIC_KEYS}  # shared, read-only: no copy ended
        #: the one simulator of B copies (None with episode maps)
        self._one: CoverageSim | None = None if self._specs else self.sims[0]
        self._ready = False

    # ---- episodes -------------------------------------------------------------------------------------
    def reset(self, seed: int | Sequence[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start a new episode in every copy; returns ``(obs, infos)`` (``options`` is accepted and unused)."""
        seeds = per_copy_seeds(seed, self.B)
        if self._specs is not None:
            n_starts = max(8, self.U)
            if seed is not None or not self._samplers:
                self._samplers = [EpisodeMapSampler(self._specs, n_starts, np.random.default_rng(s)) for s in seeds]
            self.sims = [self._fresh_sim(i) for i in range(self.B)]
        else:
            if seed is not None or not self._rngs:
                self._rngs = [np.random.default_rng(s) for s in seeds]
            self._reset_copies(np.arange(self.B))
        self._ready = True
        obs = self._observe()
        return obs, self._infos(np.zeros(self.B, bool), obs, None)

    def _fresh_sim(self, i: int) -> CoverageSim:
        grid, sim_seed = self._samplers[i].draw()
        return CoverageSim(Scenario(self.config, grid=grid), 1, seed=sim_seed, backend=self.backend)

    def _reset_copies(self, idx: np.ndarray) -> None:
        """New episodes in copies ``idx`` of the one simulator, each copy's starts from its own generator."""
        sc = self.scenario
        fixed = sc.fixed_starts
        if fixed is not None:  # the map's starts: no copy's generator is drawn from
            starts = np.broadcast_to(fixed, (len(idx), self.U))
        else:
            starts = np.concatenate([sc.sample_starts(self._rngs[i], 1) for i in idx])
        mask = np.zeros(self.B, bool)
        mask[idx] = True
        self.sims[0].reset(mask=mask, starts=starts)

    def _observe(self) -> np.ndarray:
        if len(self.sims) == 1:
            return self.sims[0].observe()
        return np.concatenate([s.observe() for s in self.sims])

    # ---- the step -------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every copy by one step with ``actions`` (B, U); see the module docstring."""
        if not self._ready:
            raise RuntimeError("step() before reset(), or after an episode ended without autoreset: call reset()")
        a = np.asarray(actions)
        if a.shape != (self.B, self.U) or a.dtype.kind not in "iu":
            raise ValueError(f"actions must be ({self.B}, {self.U}) integers, got {a.shape} {a.dtype}")
        if a.dtype != np.int64:
            a = a.astype(np.int64)
        if _MAX(a.view(np.uint64), None) >= self.n_actions:  # one reduction: a negative action reads as huge
            raise ValueError(f"actions must lie in 0..{self.n_actions - 1}")
        return self._step(a)

    def _step(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        # the step of actions already checked (a view that checked them its own way calls this)
        obs, reward, term, trunc = self._advance(a)
        done = term | trunc
        if not np.count_nonzero(done):
            return obs, reward, term, trunc, self._infos(done, obs, None)
        return self._ended(obs, reward, term, trunc, done)

    def _advance(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The step itself and the observation after it: ``(obs, rewards, terminations, truncations)``, no
        infos, no reset (a view that builds its own infos from the simulator's counters calls this, then
        :meth:`_ended` when a copy ended)."""
        sim = self._one
        if sim is not None:
            res = sim.step(joint_move_rule(self.scenario, sim.pos, a) if self.shield else a)
            return sim.observe(), res.reward, res.terminated, res.truncated
        reward, term, trunc = self._step_each(a)
        return self._observe(), reward, term, trunc

    def _ended(self, obs: np.ndarray, reward: np.ndarray, term: np.ndarray, trunc: np.ndarray,
               done: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The rest of a step in which the copies ``done`` ended: their metrics, the infos, the auto-reset."""
        final = self._final_metrics(done)
        infos = self._infos(done, obs, final)
        if not self.autoreset:
            self._ready = False
            if self.action_mask:
                infos["action_mask"] = self.action_masks()
            return obs, reward, term, trunc, infos
        idx = np.flatnonzero(done)
        if self._specs is not None:
            obs = obs.copy()
            for i in idx:
                self.sims[i] = self._fresh_sim(int(i))
                obs[i] = self.sims[i].observe()[0]
        elif len(idx) == self.B:  # every copy ended (they start together and share i_max): a new array
            self._reset_copies(idx)
            obs = self.sims[0].observe()
        else:
            self._reset_copies(idx)
            obs = obs.copy()
            obs[idx] = self.sims[0].observe(copies=idx)
        if self.action_mask:
            infos["action_mask"] = self.action_masks()
        return obs, reward, term, trunc, infos

    def _step_each(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # one-copy simulators, one map each: stepped in turn
        parts = []
        for i, sim in enumerate(self.sims):
            ai = a[i:i + 1]
            parts.append(sim.step(joint_move_rule(sim.sc, sim.pos, ai) if self.shield else ai))
        return (np.concatenate([p.reward for p in parts]), np.concatenate([p.terminated for p in parts]),
                np.concatenate([p.truncated for p in parts]))

    # ---- infos ----------------------------------------------------------------------------------------
    def _counters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(coverage (B,), collisions (B, U), nfz entries (B, U)) of the episodes as they stand."""
        s = self._one
        if s is not None:
            return s.n_covered / s.sc.n_coverable, s.c_obstacle + s.c_uav, s.c_nfz.copy()
        cov = np.array([s.n_covered[0] / s.sc.n_coverable for s in self.sims])
        col = np.concatenate([s.c_obstacle + s.c_uav for s in self.sims])
        return cov, col, np.concatenate([s.c_nfz for s in self.sims])

    def _infos(self, done: np.ndarray, obs: np.ndarray, final: dict[str, np.ndarray] | None) -> dict[str, Any]:
        cov, col, nfz = self._counters()
        infos: dict[str, Any] = dict(self._no_metrics) if final is None else final
        infos["coverage"], infos["collisions"], infos["nfz_entries"] = cov, col, nfz
        infos["final_obs"], infos["_final_obs"] = obs, done
        if self.action_mask and final is None:
            infos["action_mask"] = self.action_masks()
        return infos

    def _final_metrics(self, done: np.ndarray) -> dict[str, np.ndarray]:
        """``metric_<name>`` (B,) float64: the metrics of the copies whose episode ended, 0 elsewhere."""
        idx = np.flatnonzero(done)
        if len(self.sims) == 1:
            part = metric_arrays(self.sims[0], idx)
        else:
            rows = [flat_metrics(self.sims[b].episode_metrics(0)) for b in idx]
            part = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        if len(idx) == self.B:
            return part
        out = {}
        for k, v in part.items():
            out[k] = np.zeros(self.B)
            out[k][idx] = v
        return out

    def action_masks(self) -> np.ndarray:
        """(B, U, n_actions) bool: the actions that are not a blocked move (off the map, into an obstacle)
        from every UAV's cell now. Hover is never blocked."""
        A = self.n_actions
        if len(self.sims) == 1:
            s = self.sims[0]
            return ~s.sc.blocked[s.pos, :A]
        return np.concatenate([~s.sc.blocked[s.pos, :A] for s in self.sims])

    # ---- views ----------------------------------------------------------------------------------------
    def maps(self) -> list[str]:
        """The reference of the map every copy flies now."""
        if len(self.sims) == 1:
            return [self.scenario.map.name] * self.B
        return [s.sc.map.name for s in self.sims]

    def close(self) -> None:
        """Nothing to release (the copies live in this process)."""


def metric_arrays(sim: CoverageSim, idx: np.ndarray) -> dict[str, np.ndarray]:
    """``metric_<name>`` -> (len(idx),) float64 of copies ``idx``'s episodes so far: what
    :func:`envs.metrics.flat_metrics` of :meth:`CoverageSim.episode_metrics` gives for each, in one pass."""
    sc = sim.sc
    sel: Any = slice(None) if len(idx) == sim.B else idx  # every copy: the state's arrays, not a gathered copy
    starts = sim.starts[sel]
    if len(idx) and (starts == starts[0]).all():  # the map's starts: one bound for all
        lb = np.full(len(idx), sc.lower_bound(starts[0]), np.int64)
    else:
        bounds = sc.__dict__.setdefault("_lb_by_bytes", {})  # lower_bound's own key is a tuple built per call
        lb = np.empty(len(idx), np.int64)
        for j, row in enumerate(starts):
            key = row.tobytes()
            if key not in bounds:
                bounds[key] = sc.lower_bound(row)
            lb[j] = bounds[key]
    full_step, steps = sim.full_step[sel], sim.t[sel]
    full = full_step >= 0
    def total(a: np.ndarray) -> np.ndarray:  # over the UAVs: .sum(1) (einsum: a quarter of its time on ints)
        return np.einsum("bu->b", a) if a.dtype.kind == "i" else np.add.reduce(a, 1)

    m = {"coverage": sim.n_covered[sel] / sc.n_coverable, "full_coverage": full,
         "full_coverage_step": np.where(full, full_step, -1), "steps": steps, "lower_bound": lb,
         "makespan_ratio": np.where(full, full_step, np.maximum(steps, sc.i_max)) / lb,
         "collisions_obstacle": total(sim.c_obstacle[sel]), "collisions_uav": total(sim.c_uav[sel]),
         "waits": total(sim.c_wait[sel]), "nfz_entries": total(sim.c_nfz[sel]), "revisits": total(sim.c_revisit[sel]),
         "turns": total(sim.c_turns[sel]), "energy": total(sim.energy[sel]), "episode_return": total(sim.ret[sel])}
    return {f"metric_{k}": np.array(m[k], np.float64) for k in METRIC_KEYS}
