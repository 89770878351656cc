"""The one planner interface every planner implements (RL, evolutionary, classical, reference).

Template method, as pymoo's ``Problem.evaluate``/``_evaluate``: the public :meth:`Planner.fit`,
:meth:`Planner.reset` and :meth:`Planner.act` do the timing and bookkeeping in one place and call the
subclass's ``_fit`` / ``_reset`` / ``_act``. Offline planners subclass :class:`OfflinePlanner` and
implement only ``_plan`` (a whole action sequence per UAV, computed on the known map, then flown).

Capability flags (``learns``, ``recurrent``, ``offline``, ``sensing_modes``) let the runner and the tests
ask what a planner can do instead of checking its class.
"""

from __future__ import annotations

import numbers
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, is_dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from envs.config import EnvConfig
from envs.sim import IDLE, CoverageSim, Scenario
from planners.settings import PlannerSettings, Setting, check_setting, defaults_of

__all__ = ["OfflinePlanner", "Planner", "Setting", "Timings", "check_setting"]


@dataclass
class Timings:
    """Wall-clock times measured by the base class."""

    fit_s: float = 0.0  #: training (learners) or one-off preparation
    plan_s_total: float = 0.0  #: offline planning, summed over plans
    n_plans: int = 0
    decision_s_total: float = 0.0  #: time inside act, summed
    n_decisions: int = 0  #: joint decisions (one per copy per act call)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def plan_s(self) -> float:
        """Mean planning time of one plan (0 for online planners)."""
        return self.plan_s_total / self.n_plans if self.n_plans else 0.0

    @property
    def decision_ms(self) -> float:
        """Mean wall time of one joint decision (all UAVs of one copy), in ms."""
        return 1e3 * self.decision_s_total / self.n_decisions if self.n_decisions else 0.0


class Planner(ABC):
    """Base class. Subclasses set the flags and implement ``_act`` (and ``_fit``/``_reset`` if needed).

    :param config: the task the planner is built for (map, UAVs, actions, reward, view)
    :param seed: seeds every random choice the planner makes
    :param params: planner settings by name (``--set``, an experiment file, a stored model); they build
        :attr:`settings`, the value the planner reads; unknown names and refused values raise ``ValueError``
    """

    #: registry name and the label used in tables
    name: ClassVar[str] = ""
    label: ClassVar[str] = ""
    #: capability flags
    learns: ClassVar[bool] = False
    recurrent: ClassVar[bool] = False
    offline: ClassVar[bool] = False
    #: acts with a learned policy it is given (a file trained elsewhere), not one it trains or a plan
    policy: ClassVar[bool] = False
    #: the map knowledge it can play with (``EnvConfig.sensing``): ``known`` (the whole map) and/or
    #: ``radius`` (an unknown map revealed by the UAVs' sensors). A planner that reads the true map (offline
    #: tours, greedy on the truth) must not claim ``radius``; it is refused there with one line
    sensing_modes: ClassVar[frozenset[str]] = frozenset({"known"})
    #: the planner to name instead when one is refused an unknown map ("use ga_online")
    online_form: ClassVar[str] = ""
    #: the settings' type (:mod:`planners.settings`): one frozen dataclass, a type, default, range and doc per
    #: field; a subclass with settings sets its own (and annotates ``settings`` with it)
    Settings: ClassVar[type[PlannerSettings]] = PlannerSettings
    #: the largest ``fit`` budget (None: no limit); a larger one is refused before any work
    max_budget: ClassVar[int | None] = None
    #: settings that change how a trained learner acts and never what it learns: an experiment's rows that
    #: differ only in them share one training (``bench.experiment.model.Cell.train_key``)
    acting_only: ClassVar[tuple[str, ...]] = ()

    settings: PlannerSettings  #: the settings the planner reads, an instance of :attr:`Settings`

    def __init_subclass__(cls, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        legacy = [k for k in ("defaults", "ranges", "settings") if k in cls.__dict__]
        if legacy:
            raise TypeError(f"planner {cls.__name__}: declare Settings (a PlannerSettings dataclass), not "
                            f"{', '.join(legacy)}")
        if not (isinstance(cls.Settings, type) and issubclass(cls.Settings, PlannerSettings)
                and is_dataclass(cls.Settings)):
            raise TypeError(f"planner {cls.__name__}: Settings must be a PlannerSettings dataclass")

    def __init__(self, config: EnvConfig, seed: int = 0, **params: Any):
        self.settings = self.check_settings(params)
        self.check_sensing(config)
        self.config = config
        self.seed = seed
        self.given: dict[str, Any] = dict(params)  #: the settings given explicitly (not defaults)
        self.scenario = Scenario(config)
        self.rng = np.random.default_rng(seed)
        self.timings = Timings()
        self.info: dict[str, Any] = {}

    @classmethod
    def check_settings(cls, params: dict[str, Any]) -> PlannerSettings:
        """The settings ``params`` give (:attr:`Settings` with them, the rest defaults); unknown settings,
        values of the wrong type or outside their range and broken cross-field rules raise ``ValueError``
        (one line): the same check for ``--set``, experiment files and stored models."""
        defaults = defaults_of(cls.Settings)
        unknown = sorted(set(params) - set(defaults))
        if unknown:
            known = ", ".join(sorted(defaults)) or "none"
            raise ValueError(f"planner {cls.name!r}: unknown setting(s) {', '.join(unknown)} (known: {known})")
        # a switch given as a word ("maybe", "yes") would otherwise be read as True by bool()
        wrong = sorted(k for k, v in params.items() if isinstance(defaults[k], bool) and not isinstance(v, bool))
        if wrong:
            raise ValueError(f"planner {cls.name!r}: setting(s) {', '.join(wrong)} must be true or false, got "
                             + ", ".join(repr(params[k]) for k in wrong))
        try:
            return cls.Settings(**params)
        except ValueError as exc:
            raise ValueError(f"planner {cls.name!r}: {exc}") from None

    @classmethod
    def supports_sensing(cls, sensing: str | int) -> bool:
        """Whether the planner can play a task with this ``sensing`` (``known`` or a radius)."""
        return ("known" if sensing == "known" else "radius") in cls.sensing_modes

    @classmethod
    def check_sensing(cls, config: EnvConfig) -> None:
        """Refuse (``ValueError``, one line) a task whose map knowledge the planner cannot play with: the
        runner skips such a cell with this reason, the CLI exits 2 with it."""
        if cls.supports_sensing(config.sensing):
            return
        if config.sensing == "known":
            raise ValueError(f"planner {cls.name!r} plays unknown maps only, not sensing='known'")
        from planners.registry import REGISTRY

        what = ("plans offline on the true map" if cls.offline else
                "does not declare unknown maps among its sensing modes" if cls.learns else "reads the true map")
        online = cls.online_form or (f"{cls.name}_online" if f"{cls.name}_online" in REGISTRY else "")
        instead = f": use {online}" if online else " (`uavbench planners` marks those that can: unknown-maps)"
        raise ValueError(f"planner {cls.name!r} {what} and cannot play an unknown map (sensing={config.sensing})"
                         f"{instead}")

    @classmethod
    def check_budget(cls, budget: Any) -> None:
        """Refuse a budget that is not a non-negative integer or is above :attr:`max_budget`."""
        if budget is None:
            return
        if isinstance(budget, bool) or not isinstance(budget, numbers.Integral):
            raise ValueError(f"planner {cls.name!r}: budget must be an integer, got {budget!r}")
        budget = int(budget)
        if budget < 0:
            raise ValueError(f"budget must be >= 0, got {budget}")
        if cls.max_budget is not None and budget > cls.max_budget:
            unit = getattr(cls, "budget_unit", None) or ("agent-steps" if cls.learns else "planner units")
            raise ValueError(f"planner {cls.name!r}: budget {budget:,} is above the largest it takes "
                             f"({cls.max_budget:,} {unit})")

    # ---- public template methods ----------------------------------------------------------------
    def fit(self, budget: int | None = None) -> Planner:
        """Train (learners) or prepare; ``budget`` is in agent-steps for learners, the planner's own
        unit otherwise. Timed into ``timings.fit_s``."""
        self.check_budget(budget)
        t0 = time.perf_counter()
        self._fit(budget)
        self.timings.fit_s += time.perf_counter() - t0
        return self

    def reset(self, sim: CoverageSim) -> Any:
        """Called after ``sim.reset()`` at the start of episodes; returns the initial planner state."""
        return self._reset(sim)

    def act(self, sim: CoverageSim, state: Any = None) -> tuple[np.ndarray, Any]:
        """The joint action (B, U) for the current state of every copy of ``sim``, and the new planner
        state (recurrent state, plan cursor; None for stateless planners). Timed per joint decision."""
        t0 = time.perf_counter()
        actions, state = self._act(sim, state)
        self.timings.decision_s_total += time.perf_counter() - t0
        self.timings.n_decisions += sim.B
        return actions, state

    # ---- hooks ----------------------------------------------------------------------------------
    def _fit(self, budget: int | None) -> None:  # noqa: B027 - optional hook
        """Nothing to fit by default."""

    def _reset(self, sim: CoverageSim) -> Any:
        return None

    @abstractmethod
    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        ...

    def act_with(self, **settings: Any) -> Planner:
        """Change acting-only settings (:attr:`acting_only`) of a trained planner in place, checked as
        ``--set`` is (one-line ``ValueError``)."""
        wrong = sorted(set(settings) - set(self.acting_only))
        if wrong:
            raise ValueError(f"planner {self.name!r}: {', '.join(wrong)} would change what it learns, not only "
                             "how it acts")
        self.settings = self.check_settings({**self.settings.to_dict(), **settings})
        return self

    def transfer(self, config: EnvConfig) -> Planner:
        """A planner for another task (map, UAV count) that keeps what this one learned. The default
        builds a fresh planner with the same settings and seed (non-learners plan per task); learners
        override it to share their trained policy, and raise ``ValueError`` when it cannot run there."""
        return type(self)(config, seed=self.seed, **self.settings.to_dict())

    # ---- persistence (learners override) --------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        raise NotImplementedError(f"planner {self.name!r} has nothing to save")

    def load(self, path: str | Path) -> Planner:
        raise NotImplementedError(f"planner {self.name!r} has nothing to load")


class OfflinePlanner(Planner):
    """A planner that computes every UAV's whole action sequence on the known map, then flies it.

    Subclasses implement :meth:`_plan`; planning is timed into ``timings.plan_s`` and plans are cached
    per start configuration (so repeated episodes from the same starts plan once).
    """

    offline = True

    def __init__(self, config: EnvConfig, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        self._plans: dict[tuple[int, ...], np.ndarray] = {}

    @abstractmethod
    def _plan(self, starts: np.ndarray) -> np.ndarray:
        """Return an (U, T) int action array for UAVs starting on flat cells ``starts`` (U,).
        ``IDLE`` (-1) entries, or the end of a row, mean the UAV has finished."""

    def plan(self, starts: np.ndarray) -> np.ndarray:
        """The (cached) plan for these starts; the first call for them is timed."""
        key = tuple(int(s) for s in starts)
        if key not in self._plans:
            t0 = time.perf_counter()
            self.info.pop("repaired", None)  # a planner that re-timed its plan while choosing it says so
            plan = np.asarray(self._plan(np.asarray(starts, np.int64)), np.int64)
            # what is scheduled is what is flown: repaired where it would collide, refused if it cannot be
            from planners.flight_check import valid_flight

            flown = valid_flight(self.scenario, np.asarray(starts, np.int64), plan, f"planner {self.name!r}")
            plan = flown.actions
            self.info.update(scheduled_makespan=flown.full_step, waits=flown.waits,
                             repaired=flown.repaired or bool(self.info.get("repaired")))
            self.timings.plan_s_total += time.perf_counter() - t0
            self.timings.n_plans += 1
            self._plans[key] = plan
        return self._plans[key]

    def _reset(self, sim: CoverageSim) -> Any:
        return [self.plan(sim.starts[b]) for b in range(sim.B)]

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        if state is None:
            state = self._reset(sim)
        return planned_actions(sim, state), state


def planned_actions(sim: CoverageSim, plans: list[np.ndarray]) -> np.ndarray:
    """The joint action (B, U) of per-copy plans (U, T) at each copy's step: ``IDLE`` once a plan has ended."""
    out = np.full((sim.B, sim.U), IDLE, np.int64)
    for b, plan in enumerate(plans):
        t = int(sim.t[b])
        if t < plan.shape[1]:
            out[b] = plan[:, t]
    return out
