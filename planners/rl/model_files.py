"""Model files of the SB3 planners: save, load (pickle-free, checked against the task) and move a trained
policy to another task (:class:`ModelFiles`, mixed into :class:`planners.rl.sb3_planners.SB3Planner`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Self

import torch

from envs.config import EnvConfig
from envs.sim import Scenario
from planners.rl import persistence
from planners.rl.common import MODEL_DIR, package_versions, private_rng
from planners.rl.persistence import META_NAME, ModelFileError, read_meta


class ModelFiles:
    """Saving and loading an :class:`~planners.rl.sb3_planners.SB3Planner`'s model (the zip records the
    planner, its settings, the task it was trained on, the seed, the counter, the versions and the curve)."""

    if TYPE_CHECKING:  # provided by SB3Planner and Planner
        name: ClassVar[str]
        config: EnvConfig
        scenario: Scenario
        seed: int
        params: dict[str, Any]
        given: dict[str, Any]
        info: dict[str, Any]
        model: Any
        trained_on: dict[str, Any] | None
        defaults: ClassVar[dict[str, Any]]
        acting_keys: ClassVar[tuple[str, ...]]

        @property
        def decentralized(self) -> bool: ...
        @property
        def num_timesteps(self) -> int: ...

        def __init__(self, config: EnvConfig, seed: int = 0, **params: Any): ...
        def _require_model(self) -> None: ...
        def train_config(self) -> EnvConfig: ...
        def _observation_config(self, config: EnvConfig) -> EnvConfig: ...
        def algo_class(self) -> Any: ...
        def policy_class(self) -> Any: ...
        def policy_kwargs(self) -> dict[str, Any]: ...
        def algo_kwargs(self) -> dict[str, Any]: ...

    def _meta_config(self) -> dict[str, Any]:
        return self.train_config().to_dict()

    def save(self, path: str | Path) -> Path:
        """Write the model zip atomically, pickle-free (:mod:`planners.rl.persistence`): the weights, SB3's
        plain counters, and a ``uavbench.json`` member recording the planner, its settings, the task it was
        trained on, the seed, the timestep counter, the package versions and the learning curve."""
        self._require_model()
        path = Path(path)
        if path.suffix != ".zip":
            path = path.with_suffix(".zip")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.sb3.zip")
        meta = {"planner": self.name, "params": self.params, "config": self.trained_on or self._meta_config(),
                "seed": self.seed, "num_timesteps": self.num_timesteps, "versions": package_versions(),
                "curve": self.info.get("curve", {})}
        try:
            self.model.save(tmp)
            return persistence.write_model(tmp, meta, path)
        finally:
            tmp.unlink(missing_ok=True)

    def check_compatible(self, meta: dict[str, Any], source: str = "model") -> None:
        """Raise ``ValueError`` (one line) if a model with this record cannot run this planner's task."""
        if meta.get("planner") != self.name:
            raise ValueError(f"{source} was trained by planner {meta.get('planner')!r}, not {self.name!r}")
        cfg = meta["config"]
        if int(cfg["actions"]) != self.config.actions:
            raise ValueError(f"{source} was trained with {cfg['actions']} actions; the task asks for "
                             f"{self.config.actions} (use --actions {cfg['actions']})")
        if list(cfg.get("footprint", [1, 1])) != list(self.config.footprint):
            raise ValueError(f"{source} was trained with footprint {cfg['footprint']}; the task asks for "
                             f"{list(self.config.footprint)}")
        view = meta["params"]["view"]
        if view == "full":
            trained = Scenario(EnvConfig(**{**cfg, "footprint": tuple(cfg["footprint"])}))
            if (trained.H, trained.W) != (self.scenario.H, self.scenario.W):
                raise ValueError(f"{source} uses the full-map view of a {trained.H}x{trained.W} map and cannot "
                                 f"run on the {self.scenario.H}x{self.scenario.W} map {self.config.map!r} "
                                 f"(train with --set view=ego to run on any map size)")
        # a known-map policy has never seen an unknown cell (channel 0 = 3): on a belief it acts on inputs
        # outside everything it trained on, so refuse it rather than report its numbers as RL's
        if self.config.sensing != "known" and cfg.get("sensing", "known") == "known":
            raise ValueError(f"{source} was trained on known maps and cannot play an unknown map (sensing="
                             f"{self.config.sensing}); train on beliefs with --sensing R (e.g. `uavbench train "
                             f"--recipe ppo_uavbench_sensing1`) and pass --model")
        if meta["params"]["mode"] == "decentralized" and int(cfg["n_uavs"]) != self.config.n_uavs:
            raise ValueError(f"{source} is decentralized (one network per UAV) for {cfg['n_uavs']} UAVs and "
                             f"cannot fly {self.config.n_uavs}")

    def load(self, path: str | Path, env: Any = None) -> Self:
        """Load a saved model (its settings replace this planner's); refuses a model that does not fit.

        Nothing in the file is unpickled: the settings come from its JSON record (checked against this
        planner's), the network, spaces and schedules are rebuilt from them, and the weights are read as
        tensors only (:mod:`planners.rl.persistence`)."""
        meta = read_meta(path)
        if meta["planner"] != self.name:
            raise ModelFileError(f"{path} was trained by planner {meta['planner']!r}, not {self.name!r}")
        persistence.check_params(path, self.name, self.defaults, meta["params"])
        try:
            cfg = meta["config"]
            EnvConfig(**{**cfg, "footprint": tuple(cfg.get("footprint", (1, 1)))})
        except (TypeError, ValueError, KeyError, AttributeError) as exc:
            raise ModelFileError(f"{path}: {META_NAME} 'config' is not a task ({exc})") from None
        self.check_compatible(meta, source=str(path))
        weights = persistence.read_weights(path)
        counters = persistence.read_counters(path)
        try:
            probe = type(self)(self.config, seed=self.seed, **meta["params"])  # the stored values, validated
        except ValueError as exc:
            raise ModelFileError(f"{path}: stored settings are refused ({exc})") from None
        self.params = probe.params
        for key in self.acting_keys:  # e.g. --set deterministic=true at evaluate overrides the stored setting
            if key in self.given:
                self.params[key] = self.given[key]
        self.config = self._observation_config(self.config)
        self.scenario = Scenario(self.config)
        self.trained_on = meta["config"]
        torch.set_num_threads(int(self.params["threads"]))
        self.model = self._rebuild_model(path, weights, counters, int(meta["num_timesteps"]))
        if env is not None:
            self.model.set_env(env)
        self.info["model"] = str(path)
        self.info["model_timesteps"] = self.num_timesteps
        self.info["curve"] = meta.get("curve", {})  # continued by --resume
        return self

    def _rebuild_model(self, path: str | Path, weights: dict[str, Any], counters: dict[str, Any],
                       num_timesteps: int) -> Any:
        """An SB3 model built from this planner's settings (as SB3's ``load`` does, without the file's
        pickled objects), with the stored weights put in place."""
        from planners.rl.vec_env import vec_spaces

        cls = self.algo_class()
        with private_rng(self):  # building the network draws initial weights: keep the global state untouched
            model = cls(self.policy_class(), env=None, device="cpu", seed=None, verbose=0,
                        policy_kwargs=self.policy_kwargs(), _init_setup_model=False, **self.algo_kwargs())
            model.observation_space, model.action_space = vec_spaces(self.scenario, self.decentralized)
            n_uavs = int(self.trained_on["n_uavs"]) if self.trained_on else self.config.n_uavs
            model.n_envs = max(1, int(counters.get("n_envs", int(self.params["n_copies"]) * n_uavs)))
            model._setup_model()
        try:
            model.set_parameters(weights, exact_match=True, device="cpu")
        except (RuntimeError, ValueError, KeyError, TypeError, IndexError) as exc:
            first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
            raise ModelFileError(f"{path}: the weights do not fit the network its settings describe "
                                 f"({first})") from None
        for key, value in counters.items():
            if key != "n_envs":
                setattr(model, key, value)
        model.num_timesteps = num_timesteps
        return model

    def default_model_path(self) -> Path:
        """The shipped model: on an unknown map the one trained on beliefs (``NAME_E1_3uav_sensing1.zip``)
        when there is one, else the known-map model."""
        if self.config.sensing != "known":
            belief = MODEL_DIR / f"{self.name}_E1_3uav_sensing1.zip"
            if belief.exists():
                return belief
        return MODEL_DIR / f"{self.name}_E1_3uav.zip"

    def load_default(self) -> Self:
        path = self.default_model_path()
        if not path.exists():
            raise ValueError(f"no shipped model for {self.name!r} at {path}; train one with "
                             f"`uavbench train --planner {self.name}` and pass --model")
        return self.load(path)

    def transfer(self, config: EnvConfig) -> Self:
        """A planner for ``config`` that runs this planner's trained policy (same network object)."""
        other = type(self)(config, seed=self.seed, **self.params)
        if self.model is not None:
            meta: dict[str, Any] = {"planner": self.name, "params": self.params,
                                    "config": self.trained_on or self._meta_config()}
            other.check_compatible(meta, source=f"{self.name} policy trained on {meta['config']['map']}")
            other.model, other.trained_on = self.model, self.trained_on
        return other
