"""The experiment model: an :class:`Experiment` (a product of axes), its :class:`PlannerSpec` tables, and the
:class:`Cell` runs it expands to, each with the config hash that says whether it has run."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

EXPERIMENTS_DIR = Path(__file__).resolve().parents[1] / "experiments"
DEFAULT_EXPERIMENT = "paper"
MAX_FILE_BYTES = 1 << 20
"""The largest experiment file read (the built-in ones are a few kB)."""
MAX_CELLS = 100_000
"""Larger experiments are refused outright: their cells, groups and records would not fit."""
CONFIRM_CELLS = 5_000
CONFIRM_AGENT_STEPS = 10**9
"""``uavbench run`` asks for ``--yes`` above this many cells or learner agent-steps of training (the
built-in experiments stay below: ``paper_full`` has 270 cells and ~3.9e7 agent-steps)."""
NAME_MAX = 100
SEED_MAX = 2**32 - 1
MAX_EPISODES = 100_000


class ExperimentError(ValueError):
    """An experiment file that cannot be run; the message is one line naming the file and the key."""


# ---- schema -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlannerSpec:
    """One ``[planners.NAME]`` table."""

    name: str
    """Registry name (``uavbench planners`` lists them)."""
    budgets: tuple[int | None, ...] = (None,)
    """Budgets to run; ``None`` (no ``budgets`` key) is the planner's own default. Learners: agent-steps."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Planner settings, passed as keyword arguments to the planner's constructor."""
    env: dict[str, Any] = field(default_factory=dict)
    """EnvConfig overrides for this planner only (on top of the experiment's ``[env]``)."""
    budget_unit: str = ""
    """What the budget counts, for the tables (when the planner class does not say it itself)."""
    variant: str = ""
    """The table's own name when it runs a registered planner under another name (``[planners.ppo_paper]``
    with ``planner = "ppo"``): one more row of the same planner with other settings; empty otherwise."""
    label: str = ""
    """The row's label in the tables (default: the planner's label)."""


@dataclass(frozen=True)
class Experiment:
    """A whole experiment file, validated."""

    name: str
    """Names the records folder: ``OUT/records/NAME/``."""
    planners: tuple[PlannerSpec, ...]
    """The planners, in file order (table rows follow it)."""
    test_maps: tuple[str, ...]
    """Maps every planner is evaluated on (built-in names or paths)."""
    train_maps: tuple[str, ...] = ("E1",)
    """Maps learners are trained on (ignored by planners that do not learn)."""
    uavs: tuple[int, ...] = (3,)
    """UAV counts."""
    actions: tuple[int, ...] = (4,)
    """Action sets (4, 5 or 8)."""
    rewards: tuple[str, ...] = ("shaped",)
    """Reward kinds (T1, T2, T3, shaped)."""
    seeds: tuple[int, ...] = (0,)
    """Seeds: each seeds the planner (training included) and its evaluation episodes."""
    episodes: int = 5
    """Evaluation episodes per cell."""
    env: dict[str, Any] = field(default_factory=dict)
    """More EnvConfig fields for every cell (``i_max``, ``footprint``, ``view``, ...)."""
    description: str = ""
    """What the experiment is for (shown in the report)."""
    skip_unregistered: bool = False
    """Warn about and skip planners that are not registered, instead of refusing to run."""
    source: str = ""
    """The file it was read from."""
    skipped: tuple[str, ...] = ()
    """Planners left out because they are not registered (``skip_unregistered``)."""

    def cells(self) -> list[Cell]:
        """Every run of the experiment, in the order the runner starts them (see below)."""
        from planners import PLANNERS

        out: list[Cell] = []
        for spec in self.planners:
            learns = PLANNERS[spec.name].learns
            train_maps: tuple[str | None, ...] = self.train_maps if learns else (None,)
            for budget in spec.budgets:
                for train in train_maps:
                    for u in self.uavs:
                        for a in self.actions:
                            for r in self.rewards:
                                for s in self.seeds:
                                    for test in self.test_maps:
                                        out.append(Cell(spec.name, train, test, u, a, r, s, budget, self.episodes,
                                                        dict(spec.settings), {**self.env, **spec.env},
                                                        spec.budget_unit, spec.variant, spec.label))
        # non-learners first (seconds each), then the learners seed by seed: any prefix of a run, e.g.
        # what finished before a kill, is then a balanced subset (every planner, the first k seeds)
        seed_rank = {s: i for i, s in enumerate(self.seeds)}
        return sorted(out, key=lambda c: (PLANNERS[c.planner].learns,
                                          seed_rank[c.seed] if PLANNERS[c.planner].learns else 0))

    def n_cells(self) -> int:
        """How many cells :meth:`cells` gives, counted without building them."""
        from planners import PLANNERS

        shared = len(self.uavs) * len(self.actions) * len(self.rewards) * len(self.seeds) * len(self.test_maps)
        return sum(len(s.budgets) * (len(self.train_maps) if PLANNERS[s.name].learns else 1) * shared
                   for s in self.planners)

    def size(self) -> dict[str, int]:
        """What a run costs before it starts: cells, trainings and the learners' agent-steps of training (a
        default budget counts as 100,000, the learners' default)."""
        from planners import PLANNERS

        per = len(self.uavs) * len(self.actions) * len(self.rewards) * len(self.seeds)
        trainings = steps = 0
        for s in self.planners:
            if PLANNERS[s.name].learns:
                trainings += len(s.budgets) * len(self.train_maps) * per
                steps += sum(100_000 if b is None else b for b in s.budgets) * len(self.train_maps) * per
        return {"cells": self.n_cells(), "trainings": trainings, "agent_steps": steps}

    def confirm_needed(self) -> str | None:
        """Why this experiment is large enough to need ``--yes`` (None: it is not)."""
        size = self.size()
        if size["cells"] > CONFIRM_CELLS or size["agent_steps"] > CONFIRM_AGENT_STEPS:
            hours = size["agent_steps"] / 700 / 3600  # PPO's measured throughput on one core (README)
            return (f"{self.source or self.name}: {size['cells']:,} cells, {size['trainings']:,} trainings of "
                    f"{size['agent_steps']:,} agent-steps in all (~{hours:,.0f} core-hours at 700 agent-steps/s); "
                    f"above {CONFIRM_CELLS:,} cells or {CONFIRM_AGENT_STEPS:,} agent-steps, pass --yes to run it")
        return None

    def budget_of(self, planner: str) -> tuple[int | None, ...]:
        for spec in self.planners:
            if (spec.variant or spec.name) == planner:
                return spec.budgets
        return ()


#: What identifies a run, in the order of runs.csv's columns, with the JSON types a record's cell may hold them
#: in. A record's cell, runs.csv's columns, a runs.csv row's match to its cell, the tables' rows and the check's
#: cells derive from it (:func:`run_key`); the config hash covers these and the settings, env and map contents
#: of the :class:`Cell` (:meth:`Cell.key`).
RUN_FIELDS: dict[str, tuple[type, ...]] = {
    "planner": (str,), "train_map": (str, type(None)), "test_map": (str,), "uavs": (int,), "actions": (int,),
    "reward": (str,), "budget": (int, type(None)), "seed": (int,), "episodes": (int,), "variant": (str, type(None))}
#: a row of the tables and of ``uavbench check``: a run less its seed and its episode count (aggregated over)
ROW_FIELDS: tuple[str, ...] = tuple(k for k in RUN_FIELDS if k not in ("seed", "episodes"))


def acting_only(planner: str) -> tuple[str, ...]:
    """The ``acting_only`` settings of a registered planner (none for one that is not registered)."""
    from planners import PLANNERS

    try:
        return tuple(PLANNERS[planner].acting_only)
    except (KeyError, AttributeError):
        return ()


def run_key(cell: Any, fields: tuple[str, ...] = tuple(RUN_FIELDS)) -> tuple[Any, ...]:
    """The identity of ``cell`` (a :class:`Cell`, a record's cell, a table row or a dict) over ``fields``: their
    values in :data:`RUN_FIELDS` order, no variant as ``""``."""
    get = cell.get if isinstance(cell, dict) else (lambda k: getattr(cell, k, None))
    return tuple((get(k) or "") if k == "variant" else get(k) for k in fields)


@dataclass(frozen=True)
class Cell:
    """One run: a planner on one test map (trained on ``train_map`` if it learns) with one seed."""

    planner: str
    train_map: str | None
    test_map: str
    uavs: int
    actions: int
    reward: str
    seed: int
    budget: int | None
    episodes: int
    settings: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    budget_unit: str = ""
    variant: str = ""
    label: str = ""

    def key(self) -> dict[str, Any]:
        """What defines the run, the maps' and a pretrained model's content included (read now, so an edited
        file is seen; a :meth:`frozen` copy keeps what was read when it was made)."""
        kept = self.__dict__.get("_frozen_key")
        return dict(kept) if kept is not None else self._read_key()

    def frozen(self) -> Cell:
        """A copy whose key (and so its hashes) is this cell's now: sent to another machine, pickled with it,
        it keeps the digests of files that machine need not have."""
        c = replace(self)
        object.__setattr__(c, "_frozen_key", self.key())
        return c

    def _read_key(self) -> dict[str, Any]:
        k = asdict(self)
        del k["budget_unit"], k["label"]  # documentation only: not part of what defines the run
        if not self.variant:
            del k["variant"]  # the hash of a plain planner's run stays what it was before variants
        # the maps' content, not only their names: an edited map file is another run (and another training)
        k["test_map_sha"] = _map_sha(self.test_map)
        k["train_map_sha"] = _map_sha(self.train_map) if self.train_map else None
        model = self.settings.get("pretrained")
        if isinstance(model, str) and model:  # a replaced model file is another run
            from planners.rl.paths import pretrained_path

            path = pretrained_path(model)
            k["pretrained_sha"] = hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.is_file() else None
        if self.planner == "onnx":  # the policy file's content, as a pretrained model's (a replaced file reruns)
            from planners.onnx_policy import policy_path

            onnx = policy_path(str(self.settings.get("model") or ""))
            k["model_sha"] = hashlib.sha256(onnx.read_bytes()).hexdigest()[:16] if onnx.is_file() else None
        extra = self.settings.get("train_maps")
        if isinstance(extra, list) and extra:
            k["train_maps_sha"] = [_map_sha(m, missing_ok=True) for m in extra]
        return k

    @property
    def config_hash(self) -> str:
        """Hash of everything that defines the run: a finished record with this hash is not rerun."""
        return _hash(self.key())

    @property
    def train_key(self) -> dict[str, Any]:
        """What one training depends on: cells with equal ``train_key`` share one trained model (rows that
        differ only in their name or in settings that change how the model acts, ``Planner.acting_only``)."""
        k = self.key()
        del k["test_map"], k["episodes"], k["test_map_sha"]
        k.pop("variant", None)
        acting = acting_only(self.planner)
        k["settings"] = {n: v for n, v in k["settings"].items() if n not in acting}
        return k

    @property
    def train_hash(self) -> str:
        return _hash(self.train_key)

    @property
    def run_id(self) -> str:
        """A file name a person can read (CleanRL style), ending in the config hash."""
        train = f"{_stem(self.train_map)}-" if self.train_map else ""
        budget = "bdefault" if self.budget is None else f"b{self.budget}"
        return (f"{self.planner}__{train}{_stem(self.test_map)}__u{self.uavs}a{self.actions}__{self.reward}"
                f"__{budget}__s{self.seed}__{self.config_hash[:10]}")

    def env_config(self, map_name: str):  # type: ignore[no-untyped-def]
        from envs.config import EnvConfig

        kw = dict(self.env)
        kw["reward"] = {**kw.get("reward", {}), "kind": self.reward}  # the reward axis sets the kind
        return EnvConfig(map=map_name, n_uavs=self.uavs, actions=self.actions, **kw)

    def describe(self) -> str:
        train = f"{self.train_map}->" if self.train_map else ""
        budget = "default" if self.budget is None else str(self.budget)
        return (f"{self.planner} {train}{self.test_map} uavs={self.uavs} actions={self.actions} "
                f"reward={self.reward} budget={budget} seed={self.seed}")


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


_SHA_CACHE: dict[tuple[Any, ...], str] = {}


def _map_sha(ref: str, missing_ok: bool = False) -> str:
    """The content digest of a map reference (cached per file state, so a run of many cells reads each map
    once, and an edit is seen). ``missing_ok``: a reference that does not load (a generator range of
    ``train_maps``, whose name fixes its content) hashes as its name."""
    from envs.maps import GENERATORS, MapError, map_digest, map_file_of

    if map_file_of(ref).split(":", 1)[0] in GENERATORS:
        return f"ref:{ref}"  # generated from the reference alone: the name is the content
    try:
        st = os.stat(map_file_of(ref))
        key: tuple[Any, ...] = (ref, st.st_mtime_ns, st.st_size, st.st_ino)
    except (OSError, ValueError):
        key = (ref,)  # a built-in name
    if key not in _SHA_CACHE:
        try:
            _SHA_CACHE[key] = map_digest(ref)
        except MapError:
            if not missing_ok:
                raise
            return f"ref:{ref}"
    return _SHA_CACHE[key]


def _stem(map_ref: str | None) -> str:
    # a file name has at most 255 bytes: long map names are cut (the config hash at the end keeps it unique)
    return Path(map_ref).stem[:40] if map_ref else "-"

