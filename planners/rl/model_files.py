"""Model files of the SB3 planners: save, load (pickle-free, checked against the task) and move a trained
policy to another task (:class:`ModelFiles`, the object an :class:`planners.rl.sb3_planners.SB3Planner`
holds as ``files``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from envs.config import EnvConfig
from envs.sim import Scenario
from planners.provenance import package_versions
from planners.rl import persistence
from planners.rl.persistence import META_NAME, ModelFileError, read_meta
from planners.rl.rng import private_rng

if TYPE_CHECKING:
    from planners.rl.sb3_planners import SB3Planner


class ModelFiles:
    """Saving and loading one SB3 planner's model (the zip records the planner, its settings, the task it was
    trained on, the seed, the counter, the versions and the curve)."""

    def __init__(self, planner: SB3Planner) -> None:
        self.planner = planner

    def record(self, full: bool = True) -> dict[str, Any]:
        """What a model file records of the planner (``full``: the counters, versions and curve too)."""
        p = self.planner
        meta: dict[str, Any] = {"planner": p.name, "params": p.settings.to_dict(),
                                "config": p.trained_on or p.train_config().to_dict()}
        if full:
            meta.update(seed=p.seed, num_timesteps=p.num_timesteps, versions=package_versions(),
                        curve=p.info.get("curve", {}))
        return meta

    def save(self, path: str | Path) -> Path:
        """Write the model zip atomically, pickle-free (:mod:`planners.rl.persistence`): the weights, SB3's
        plain counters, and a ``uavbench.json`` member with :meth:`record`."""
        p = self.planner
        p._require_model()
        path = Path(path)
        if path.suffix != ".zip":
            path = path.with_suffix(".zip")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.sb3.zip")
        meta = self.record()
        try:
            p.model.save(tmp)
            return persistence.write_model(tmp, meta, path)
        finally:
            tmp.unlink(missing_ok=True)

    def check_compatible(self, meta: dict[str, Any], source: str = "model") -> None:
        """Raise ``ValueError`` (one line) if a model with this record cannot run the planner's task."""
        p = self.planner
        if meta.get("planner") != p.name:
            raise ValueError(f"{source} was trained by planner {meta.get('planner')!r}, not {p.name!r}")
        cfg = meta["config"]
        if int(cfg["actions"]) != p.config.actions:
            raise ValueError(f"{source} was trained with {cfg['actions']} actions; the task asks for "
                             f"{p.config.actions} (use --actions {cfg['actions']})")
        if list(cfg.get("footprint", [1, 1])) != list(p.config.footprint):
            raise ValueError(f"{source} was trained with footprint {cfg['footprint']}; the task asks for "
                             f"{list(p.config.footprint)}")
        if meta["params"]["view"] == "full":
            trained = Scenario(EnvConfig(**{**cfg, "footprint": tuple(cfg["footprint"])}))
            if (trained.H, trained.W) != (p.scenario.H, p.scenario.W):
                raise ValueError(f"{source} uses the full-map view of a {trained.H}x{trained.W} map and cannot "
                                 f"run on the {p.scenario.H}x{p.scenario.W} map {p.config.map!r} "
                                 f"(train with --set view=ego to run on any map size)")
        # a known-map policy has never seen an unknown cell (channel 0 = 3): on a belief it acts on inputs
        # outside everything it trained on, so refuse it rather than report its numbers as RL's
        if p.config.sensing != "known" and cfg.get("sensing", "known") == "known":
            raise ValueError(f"{source} was trained on known maps and cannot play an unknown map (sensing="
                             f"{p.config.sensing}); train on beliefs with --sensing R (e.g. `uavbench train "
                             f"--recipe ppo_uavbench_sensing1`) and pass --model")
        if meta["params"]["mode"] == "decentralized" and int(cfg["n_uavs"]) != p.config.n_uavs:
            raise ValueError(f"{source} is decentralized (one network per UAV) for {cfg['n_uavs']} UAVs and "
                             f"cannot fly {p.config.n_uavs}")

    def load(self, path: str | Path, env: Any = None) -> None:
        """Load a saved model into the planner (its settings replace the planner's, but for the acting
        settings given explicitly); refuses a model that does not fit.

        Nothing in the file is unpickled: the settings come from its JSON record (built into the planner's
        settings dataclass, so checked as ``--set`` is), the network, spaces and schedules are rebuilt from
        them, and the weights are read as tensors only (:mod:`planners.rl.persistence`)."""
        p = self.planner
        meta = read_meta(path)
        if meta["planner"] != p.name:
            raise ModelFileError(f"{path} was trained by planner {meta['planner']!r}, not {p.name!r}")
        persistence.check_params(path, p.name, p.Settings, meta["params"])
        try:
            cfg = meta["config"]
            EnvConfig(**{**cfg, "footprint": tuple(cfg.get("footprint", (1, 1)))})
        except (TypeError, ValueError, KeyError, AttributeError) as exc:
            raise ModelFileError(f"{path}: {META_NAME} 'config' is not a task ({exc})") from None
        self.check_compatible(meta, source=str(path))
        weights = persistence.read_weights(path)
        counters = persistence.read_counters(path)
        try:
            probe = type(p)(p.config, seed=p.seed, **meta["params"])  # the stored values, validated
        except ValueError as exc:
            raise ModelFileError(f"{path}: stored settings are refused ({exc})") from None
        # e.g. --set deterministic=true at evaluate overrides the stored setting
        p.settings = probe.settings.updated(**{k: p.given[k] for k in p.acting_keys if k in p.given})
        p.config = p._observation_config(p.config)
        p.scenario = Scenario(p.config)
        p.trained_on = meta["config"]
        torch.set_num_threads(p.settings.threads)
        p.model = self._rebuild_model(path, weights, counters, int(meta["num_timesteps"]))
        if env is not None:
            p.model.set_env(env)
        p.info["model"] = str(path)
        p.info["model_timesteps"] = p.num_timesteps
        p.info["curve"] = meta.get("curve", {})  # continued by --resume

    def _rebuild_model(self, path: str | Path, weights: dict[str, Any], counters: dict[str, Any],
                       num_timesteps: int) -> Any:
        """An SB3 model built from the planner's settings (as SB3's ``load`` does, without the file's pickled
        objects), with the stored weights put in place."""
        from planners.rl.vec_env import vec_spaces

        p = self.planner
        cls = p.algo_class()
        with private_rng(p):  # building the network draws initial weights: keep the global state untouched
            model = cls(p.policy_class(), env=None, device="cpu", seed=None, verbose=0,
                        policy_kwargs=p.policy_kwargs(), _init_setup_model=False, **p.algo_kwargs())
            model.observation_space, model.action_space = vec_spaces(p.scenario, p.decentralized)
            n_uavs = int(p.trained_on["n_uavs"]) if p.trained_on else p.config.n_uavs
            model.n_envs = max(1, int(counters.get("n_envs", p.settings.n_copies * n_uavs)))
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

    def shipped(self) -> Path:
        """The planner's shipped model (``ValueError`` when there is none)."""
        p = self.planner
        path = p.default_model_path()
        if not path.exists():
            raise ValueError(f"no shipped model for {p.name!r} at {path}; train one with "
                             f"`uavbench train --planner {p.name}` and pass --model")
        return path

    def transfer(self, config: EnvConfig) -> SB3Planner:
        """A planner for ``config`` that runs the planner's trained policy (same network object)."""
        p = self.planner
        other = type(p)(config, seed=p.seed, **p.settings.to_dict())
        if p.model is not None:
            meta = self.record(full=False)
            other.files.check_compatible(meta, source=f"{p.name} policy trained on {meta['config']['map']}")
            other.model, other.trained_on = p.model, p.trained_on
        return other
