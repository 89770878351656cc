"""Best of K sampled flights: a stochastic policy used as the proposal of a search on the known map.

Before its first move, the planner flies ``K`` flights of its own sampled policy from the episode's starts in
a K-copy simulator (the same rules, the joint-move rule included where the policy acts through it), keeps
the best (:func:`flight_key`: full coverage first, then its step, then coverage, collisions, energy) and
then flies that flight's recorded joint actions. The simulator is deterministic given the actions, so what
is flown is exactly the flight chosen. This is the sampling search of neural combinatorial optimisation
(Kool, van Hoof and Welling 2019; POMO): it needs the map, so it is refused on unknown maps.

Each start configuration is planned once per planner (cached, like :class:`planners.base.OfflinePlanner`),
with a generator derived from the planner's seed and the starts, so the flight does not depend on the order
of the episodes or on a warm-up.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from envs.sim import IDLE, CoverageSim, Scenario
from planners.base import planned_actions
from planners.settings import setting

#: (sim, state) -> (actions (B, U), state): the planner's own acting step
ActFn = Callable[[CoverageSim, Any], tuple[np.ndarray, Any]]


def samples_setting() -> Any:
    """The ``samples`` setting of a planner with :class:`SampledActing`."""
    return setting(0, "best of this many sampled flights (0: none; not in the paper; an acting setting): before "
                      "its first move the planner flies its sampled policy this many times on the known map and "
                      "flies the best flight (full coverage, then fewest steps, then energy); timed as planning, "
                      "refused on unknown maps (planners.sampled)", 0, 4096)


class FlightPlans(list):
    """Per copy of the evaluated simulator, the chosen flight's joint actions (U, T): the planner state
    while the flights are replayed."""


def flight_key(sim: CoverageSim, b: int) -> tuple[float, ...]:
    """Sort key of copy ``b``'s finished flight, lower is better: covered fully (then at which step), then
    coverage, UAV and obstacle collisions, energy."""
    full = sim.full_step[b] >= 0
    return (0.0 if full else 1.0, float(sim.full_step[b]) if full else 0.0,
            -float(sim.n_covered[b]), float(sim.c_uav[b].sum() + sim.c_obstacle[b].sum()),
            float(sim.energy[b].sum()))


def sample_flights(scenario: Scenario, starts: np.ndarray, k: int, reset: Callable[[CoverageSim], Any],
                   act: ActFn) -> tuple[np.ndarray, dict[str, Any]]:
    """Fly ``k`` flights of ``act`` from ``starts`` (U,) and return the best one's joint actions (U, T) and a
    summary (the chosen and the mean full-coverage step). ``act`` draws from whatever generator the caller
    gave it."""
    sim = CoverageSim(scenario, k)
    sim.reset(starts=np.asarray(starts, np.int64))
    state = reset(sim)
    taken = np.full((k, scenario.U, scenario.i_max), IDLE, np.int8)  # actions lie in -2..7: 1/8 of int64's memory
    running = sim.full_step < 0  # a start that covers everything is a flight of no step
    ends = np.zeros(k, np.int64)
    while running.any():
        actions, state = act(sim, state)
        actions = np.where(running[:, None], actions, IDLE)  # finished copies stay put
        taken[running, :, int(sim.t[0])] = actions[running]
        res = sim.step(actions)
        ends[running] = sim.t[running]
        running &= ~res.done
    best = min(range(k), key=lambda b: flight_key(sim, b))
    steps = np.where(sim.full_step >= 0, sim.full_step, ends)
    summary = {"samples": k, "chosen_steps": int(steps[best]), "mean_steps": float(steps.mean()),
               "full_share": float(np.mean(sim.full_step >= 0))}
    return taken[best, :, : int(ends[best])].astype(np.int64), summary


class SampledActing:
    """Mixin of a planner with a sampled policy and a ``samples`` setting: it implements ``_reset``/``_act``
    from the policy's own ``_policy_reset``/``_policy_act``, searching first when ``samples`` > 0. Put it
    before :class:`planners.base.Planner` in the bases."""

    settings: Any
    config: Any
    name: ClassVar[str]
    _flights: SampledFlights | None = None
    _flights_key: tuple[Any, ...] | None = None

    def _policy_reset(self, sim: CoverageSim) -> Any:
        """The policy's own state at the start of episodes (None: feed-forward)."""
        return None

    def _policy_act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        raise NotImplementedError

    def _search_reset(self, sim: CoverageSim) -> Any:
        """The policy's state for the search's many copies (default: as for one)."""
        return self._policy_reset(sim)

    def _search_act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        """The policy acting for the search's many copies (default: as for one)."""
        return self._policy_act(sim, state)

    def _policy_version(self) -> Any:
        """Changes whenever the policy may act differently (plans made before are dropped): a learner's model
        object and its agent-steps."""
        return id(getattr(self, "model", None)), getattr(self, "num_timesteps", None)

    def act_with(self, **settings: Any) -> Any:
        """As :meth:`planners.base.Planner.act_with`, then ``samples`` checked against the map knowledge."""
        super().act_with(**settings)  # type: ignore[misc]
        self.check_samples()
        return self

    def check_samples(self) -> None:
        """Refuse ``samples`` on an unknown map (one-line ``ValueError``): the search flies the true map."""
        if self.settings.samples and self.config.sensed:
            raise ValueError(f"planner {self.name!r}: samples (best of sampled flights) needs the map, so it "
                             f"cannot play an unknown map (sensing={self.config.sensing})")

    @property
    def _sampled(self) -> SampledFlights | None:
        k = self.settings.samples
        if not k:
            return None
        key = (k, self._policy_version())
        if self._flights is None or self._flights_key != key:
            self._flights = SampledFlights(self, k, self._search_reset, self._search_act)
            self._flights_key = key
        return self._flights

    def _reset(self, sim: CoverageSim) -> Any:
        sampled = self._sampled
        return sampled.reset(sim) if sampled is not None else self._policy_reset(sim)

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        sampled = self._sampled
        if sampled is None:
            return self._policy_act(sim, state)
        return sampled.act(sim, state if isinstance(state, FlightPlans) else sampled.reset(sim))


class SampledFlights:
    """The planning side of ``samples=K`` for a planner that acts through ``reset``/``act`` hooks: plans
    cached per starts, timed into the planner's ``timings`` as planning."""

    def __init__(self, planner: Any, k: int, reset: Callable[[CoverageSim], Any], act: ActFn):
        self.planner, self.k, self._reset, self._act = planner, int(k), reset, act
        self._plans: dict[tuple[int, ...], np.ndarray] = {}
        self.warmup_s: float | None = None  #: the one-off cost paid before the first plan, kept out of its time

    def warm_up(self, starts: np.ndarray) -> None:
        """One joint decision of K copies, untimed: the network's first call (torch's start, compiled kernels)
        is no part of any plan's time, as :func:`bench.evaluate.warm_up` keeps it out of decision times."""
        t0 = time.perf_counter()
        sim = CoverageSim(self.planner.scenario, self.k)
        sim.reset(starts=np.asarray(starts, np.int64))
        self._act(sim, self._reset(sim))
        self.warmup_s = time.perf_counter() - t0

    def plan(self, starts: np.ndarray) -> np.ndarray:
        key = tuple(int(s) for s in starts)
        if key not in self._plans:
            p = self.planner
            saved = p.rng
            # a generator of the seed and the starts only: the same flight whatever came before
            p.rng = np.random.default_rng([int(p.seed) & 0xFFFFFFFF, *key])
            if self.warmup_s is None:
                self.warm_up(np.asarray(key, np.int64))
                p.rng = np.random.default_rng([int(p.seed) & 0xFFFFFFFF, *key])
            t0 = time.perf_counter()
            try:
                actions, summary = sample_flights(p.scenario, np.asarray(key, np.int64), self.k, self._reset,
                                                  self._act)
            finally:
                p.rng = saved
            p.timings.plan_s_total += time.perf_counter() - t0
            p.timings.n_plans += 1
            p.info.update(summary)
            self._plans[key] = actions
        return self._plans[key]

    def reset(self, sim: CoverageSim) -> FlightPlans:
        return FlightPlans(self.plan(sim.starts[b]) for b in range(sim.B))

    @staticmethod
    def act(sim: CoverageSim, plans: FlightPlans) -> tuple[np.ndarray, FlightPlans]:
        return planned_actions(sim, plans), plans
