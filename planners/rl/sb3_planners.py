"""The RL planners: ``ppo``, ``a2c`` ("A2C (sync. A3C)"), ``recurrent_ppo`` and ``pg`` (REINFORCE).

All four share :class:`SB3Planner`: it builds the training VecEnv (every UAV of every copy one sub-env),
the network (:class:`~planners.rl.networks.CoverageCNN`; the LSTM configurations for ``recurrent_ppo``),
trains, saves/loads a zip that records its config, and acts with the raw network (no SB3 ``predict``).

The settings (``--set key=value`` on the CLI; ``uavbench planners NAME`` lists them with their types, defaults,
ranges and docs) are declared once, in :mod:`planners.rl.settings`. Randomness: SB3 is given no
seed (it would seed the global generators); the planner keeps private torch/numpy generator states and
swaps them in around every SB3 call (:func:`private_rng`), so the process' global state is untouched and
the same seed gives the same parameters.
"""

from __future__ import annotations

import contextlib
import os
import platform
import random
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from envs.config import EnvConfig
from envs.sim import CoverageSim, Scenario
from planners.base import Planner, Setting
from planners.rl import persistence
from planners.rl.networks import (
    CoverageCNN,
    DecentralizedPolicy,
    MaskedActorCriticPolicy,
    MaskedRecurrentActorCriticPolicy,
    NumpyActor,
    policy_logits,
)
from planners.rl.persistence import META_NAME, ModelFileError, read_meta  # noqa: F401 - re-exported
from planners.rl.settings import (
    MODES,
    A2CSettings,
    PGSettings,
    PPOSettings,
    RecurrentPPOSettings,
    RLSettings,
)
from planners.settings import defaults_of, ranges_of

MODEL_DIR = Path(__file__).resolve().parents[2] / "results" / "models"


def package_versions() -> dict[str, str]:
    import gymnasium
    import sb3_contrib
    import stable_baselines3

    try:
        from importlib.metadata import version

        ub = version("uavbench")
    except Exception:  # pragma: no cover - not installed
        ub = "unknown"
    return {"uavbench": ub, "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
            "sb3_contrib": sb3_contrib.__version__, "gymnasium": gymnasium.__version__}


@contextlib.contextmanager
def private_rng(owner: Any) -> Iterator[None]:
    """Swap the owner's private torch/numpy/random states into the global generators for the duration
    (SB3 samples actions and shuffles minibatches from them), then restore the caller's states."""
    saved = (torch.get_rng_state(), np.random.get_state(), random.getstate())  # noqa: NPY002
    torch.set_rng_state(owner._rng_torch)
    np.random.set_state(owner._rng_np)  # noqa: NPY002
    random.setstate(owner._rng_py)
    try:
        yield
    finally:
        owner._rng_torch, owner._rng_py = torch.get_rng_state(), random.getstate()
        owner._rng_np = np.random.get_state()  # noqa: NPY002
        torch.set_rng_state(saved[0])
        np.random.set_state(saved[1])  # noqa: NPY002
        random.setstate(saved[2])


def _seed_states(seed: int) -> tuple[torch.Tensor, Any, Any]:
    g = torch.Generator().manual_seed(seed)
    rs = np.random.RandomState(seed)
    r = random.Random(seed)
    return g.get_state(), rs.get_state(), r.getstate()


class LinearDecay:
    """A learning rate falling linearly to zero over each ``learn`` call (SB3 passes the progress remaining,
    1 -> 0), as rl-baselines3-zoo's ``lin_`` schedules; rebuilt from the settings when a model is loaded."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * max(0.0, float(progress_remaining))


def pretrained_path(ref: str) -> Path:
    """A ``pretrained`` model: the path as given, else relative to the repository (``results/models/...``)."""
    path = Path(ref)
    if not path.is_absolute() and not path.exists() and (MODEL_DIR.parents[1] / path).exists():
        return MODEL_DIR.parents[1] / path
    return path


def expand_train_maps(refs: list[str]) -> list[str]:
    """``random:H:W:A-B`` and ``maze:H:W:A-B`` stand for the maps of seeds A to B (many generated maps, for
    training that generalises, without a list of hundreds); other references are kept as they are."""
    out: list[str] = []
    for ref in refs:
        head, _, seeds = ref.rpartition(":")
        if head.split(":", 1)[0] in ("random", "maze") and "-" in seeds:
            try:
                a, b = (int(v) for v in seeds.split("-"))
            except ValueError:
                raise ValueError(f"train map {ref!r}: expected {head}:FIRST-LAST seeds") from None
            if b < a:
                raise ValueError(f"train map {ref!r}: the last seed is below the first")
            out += [f"{head}:{k}" for k in range(a, b + 1)]
        else:
            out.append(ref)
    return out


def task_for_map(cfg: EnvConfig, ref: str) -> Scenario | EnvConfig:
    """``cfg`` on another map: a name or path, ``random:H:W:SEED`` (:func:`envs.maps.random_map`) or
    ``maze:H:W:SEED`` (:func:`envs.maps.maze_map`)."""
    kind = ref.split(":", 1)[0]
    if kind in ("random", "maze"):
        from envs.maps import maze_map, random_map

        try:
            h, w, s = (int(v) for v in ref.split(":")[1:])
        except ValueError:
            raise ValueError(f"train map {ref!r}: expected {kind}:H:W:SEED") from None
        make = random_map if kind == "random" else maze_map
        return Scenario(cfg, grid=make(h, w, s, n_starts=max(8, cfg.n_uavs)))
    return cfg.replace(map=ref)


#: the settings common to the four learners (their defaults), and the range of every setting of any of them
COMMON: dict[str, Any] = defaults_of(RLSettings)
RANGES: dict[str, Setting] = {**ranges_of(RecurrentPPOSettings), **ranges_of(PGSettings)}
#: the most agent-steps one rollout may hold (n_copies x UAVs x n_steps): SB3 keeps every observation of a
#: rollout as float32, ~10 kB each for the 5-channel ego window, so this is ~2.8 GB at most
MAX_ROLLOUT = 2**18


class TrainingCurve(BaseCallback):
    """The learning curve of a training, appended to ``curve`` after every rollout: the agent-step counter
    (``timesteps``), the training's wall-clock seconds so far (``wall_s``), and the number, mean team return
    and mean coverage of the episodes that ended in the rollout (``episodes``, ``episode_return``,
    ``coverage``; None when none ended). Stochastic policy, on the training maps and starts. The runner stores
    it in the record (``info["curve"]``); Figs 7, 9 and 10 draw it.

    :param every: agent-steps at least between two points: rollouts shorter than that are pooled into one
        point (A2C's rollouts of a few hundred agent-steps would otherwise make a long training's curve,
        saved in the model zip, megabytes long)
    """

    def __init__(self, curve: dict[str, list[Any]], every: int = 0):
        super().__init__(verbose=0)
        self.curve = curve
        self.every = int(every)
        self._returns: list[float] = []
        self._coverage: list[float] = []
        self._t0 = 0.0
        self._wall0 = 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        wall = self.curve.get("wall_s") or [0.0]
        self._wall0 = float(wall[-1])  # a resumed training continues the clock

    def _on_step(self) -> bool:
        seen: set[int] = set()
        for info in self.locals.get("infos", ()):
            m = info.get("metrics")
            if m is not None and id(m) not in seen:  # one dict per copy, shared by its UAVs' sub-envs
                seen.add(id(m))
                self._returns.append(float(m["episode_return"]))
                self._coverage.append(float(m["coverage"]))
        return True

    def _on_rollout_end(self) -> None:
        c, n = self.curve, len(self._returns)
        last = c["timesteps"][-1] if c.get("timesteps") else 0
        if self.num_timesteps - last < self.every:
            return
        c.setdefault("timesteps", []).append(int(self.num_timesteps))
        c.setdefault("wall_s", []).append(round(self._wall0 + time.perf_counter() - self._t0, 4))
        c.setdefault("episodes", []).append(n)
        c.setdefault("episode_return", []).append(round(float(np.mean(self._returns)), 4) if n else None)
        c.setdefault("coverage", []).append(round(float(np.mean(self._coverage)), 5) if n else None)
        self._returns, self._coverage = [], []


class SB3Planner(Planner):
    """Base of the SB3-backed planners (see the module doc for the settings)."""

    learns = True
    #: a policy acts on what it observes: on an unknown map that is the team's belief (unknown cells read 3 in
    #: channel 0), so it plays either; one trained on belief observations (``--sensing R``) knows what 3 means
    sensing_modes: ClassVar[frozenset[str]] = frozenset({"known", "radius"})
    settings = RLSettings
    #: algorithm hyper-parameter names passed through to the SB3 constructor
    algo_keys: ClassVar[tuple[str, ...]] = ()
    max_budget: ClassVar[int | None] = 10**10
    #: settings that change only how a loaded model acts: when given, they win over the model's stored ones
    acting_keys: ClassVar[tuple[str, ...]] = ("deterministic", "temperature", "inference", "threads")

    def __init__(self, config: EnvConfig, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        p = self.params
        rollout = int(p["n_copies"]) * config.n_uavs * int(p["n_steps"])
        if rollout > MAX_ROLLOUT:
            raise ValueError(f"planner {self.name!r}: n_copies x UAVs x n_steps = {rollout:,} agent-steps per rollout, "
                             f"more than {MAX_ROLLOUT:,} (its observations would not fit in memory)")
        if p["mode"] not in MODES:
            raise ValueError(f"planner {self.name!r}: mode must be one of {', '.join(MODES)}, got {p['mode']!r}")
        if p["pretrained"] and not pretrained_path(p["pretrained"]).is_file():
            raise ValueError(f"planner {self.name!r}: pretrained model {p['pretrained']!r}: no such file")
        if int(p["dest_head"]) and (p["view"] != "ego" or p["mode"] == "decentralized"):
            raise ValueError(f"planner {self.name!r}: dest_head (a learned score of each move's destination) "
                             f"needs view='ego' and mode='centralized'")
        if p["frontier_step"] and (p["view"] != "ego" or p["mode"] == "decentralized" or not p["frontier"]):
            raise ValueError(f"planner {self.name!r}: frontier_step (a learned logit per step of the frontier "
                             f"distance) needs frontier=true, view='ego' and mode='centralized'")
        if int(p["patch"]) and p["view"] != "ego":
            raise ValueError(f"planner {self.name!r}: patch (a patch round the UAV) needs view='ego'")
        if p["mode"] == "decentralized" and self.recurrent:
            raise ValueError(f"planner {self.name!r}: decentralized mode is not supported for the LSTM policy")
        # the observation is part of the policy: act with the view it was trained on
        self.config = self._observation_config(config)
        self.scenario = Scenario(self.config)
        self.model: Any = None
        self.trained_on: dict[str, Any] | None = None
        self._rng_torch, self._rng_np, self._rng_py = _seed_states(seed)
        self._env: Any = None

    # ---- settings -----------------------------------------------------------------------------------------
    def _observation_config(self, config: EnvConfig) -> EnvConfig:
        p = self.params
        return config.replace(view=p["view"], ego_radius=int(p["ego_radius"]), frontier=bool(p["frontier"]),
                              frontier_nfz=bool(p["frontier_nfz"]))

    @property
    def decentralized(self) -> bool:
        return self.params["mode"] == "decentralized"

    def train_config(self) -> EnvConfig:
        return self.config.replace(starts=self.params["train_starts"])

    def policy_kwargs(self) -> dict[str, Any]:
        p = self.params
        kw: dict[str, Any] = {"features_extractor_class": CoverageCNN, "normalize_images": False,
                              "features_extractor_kwargs": {"features_dim": int(p["features_dim"]),
                                                            "channels": tuple(p["channels"]),
                                                            "strides": self.strides(),
                                                            "input_scale": self.input_scale(),
                                                            "patch": int(p["patch"])},
                              "net_arch": dict(pi=list(p["net_arch"]), vf=list(p["net_arch"]))}
        if self.decentralized:
            kw["n_agents"] = self.config.n_uavs
        if self.params["mask"]:  # the masked policy classes (and the decentralized one) take the view
            kw["mask_view"] = self.params["view"]
        if int(self.params["dest_head"]) or self.params["frontier_step"]:
            kw.update(mask_view=self.params["view"], mask=bool(self.params["mask"]),
                      dest_layers=int(self.params["dest_head"]), dest_scale=self.input_scale())
        if self.params["frontier_step"]:
            kw["frontier_step"] = True
        return kw

    def input_scale(self) -> tuple[float, ...] | None:
        # distances 0-63 in the frontier channel; 1/16 puts a few moves in the range of the 0/1/2 channels
        return (1.0, 1.0, 1.0, 1.0, 1 / 16) if self.params["frontier"] else None

    def strides(self) -> tuple[int, int, int]:
        if self.params["strides"]:
            return tuple(int(s) for s in self.params["strides"])  # type: ignore[return-value]
        return (2, 2, 2) if self.params["view"] == "ego" else (1, 2, 2)

    def policy_class(self) -> Any:
        from stable_baselines3.common.policies import ActorCriticPolicy

        if self.decentralized:
            return DecentralizedPolicy  # masks in its per-UAV policies (policy_kwargs' mask_view)
        masked = self.params["mask"] or int(self.params["dest_head"]) or self.params["frontier_step"]
        return MaskedActorCriticPolicy if masked else ActorCriticPolicy

    def algo_class(self) -> Any:
        raise NotImplementedError

    def algo_kwargs(self) -> dict[str, Any]:
        kw = {k: self.params[k] for k in self.algo_keys}
        if self.params["lr_decay"] and "learning_rate" in kw:
            kw["learning_rate"] = LinearDecay(float(kw["learning_rate"]))
        return kw

    # ---- training -----------------------------------------------------------------------------------------
    def make_env(self, seed: int | None = None) -> Any:
        """The training VecEnv: the task map (and ``train_maps``) with the training start rule, beside the
        copies that fly a new generated map every episode (``episode_maps``, ``episode_share``)."""
        from planners.rl.vec_env import (
            ConcatVecEnv,
            CoverageVecEnv,
            EpisodeMapsVecEnv,
            MultiMapVecEnv,
            parse_episode_maps,
        )

        seed = self.seed if seed is None else seed
        cfg = self.train_config()
        kw: dict[str, Any] = {"tag_agents": self.decentralized, "bootstrap_truncation": self.name != "pg",
              "reward_scale": float(self.params["reward_scale"])}
        n = int(self.params["n_copies"])
        em = self.params["episode_maps"]
        specs = parse_episode_maps([em] if isinstance(em, str) else list(em))
        share = self.params["episode_share"]
        if isinstance(share, bool) or not isinstance(share, int | float) or not 0 < share <= 1:
            raise ValueError(f"planner {self.name!r}: episode_share must be a number in (0, 1], got {share!r}")
        n_gen = min(n, max(1, round(float(share) * n))) if specs else 0
        if specs and share < 1 and n > 1:
            n_gen = min(n_gen, n - 1)  # a share below 1 keeps the task map in training
        maps = expand_train_maps(list(self.params["train_maps"]))
        envs: list[Any] = []
        if n - n_gen > 0:
            envs.append(MultiMapVecEnv([cfg] + [task_for_map(cfg, m) for m in maps], n - n_gen, seed=seed, **kw)
                        if maps else CoverageVecEnv(cfg, n - n_gen, seed=seed, **kw))
        if n_gen:
            # its own stream, so the fixed maps' starts are those of the same seed without episode maps
            gen_seed = int(np.random.SeedSequence((seed, 0x6D617073)).generate_state(1)[0])
            envs.append(EpisodeMapsVecEnv(cfg, specs, n_gen, seed=gen_seed, **kw))
        return envs[0] if len(envs) == 1 else ConcatVecEnv(envs)

    def build(self, env: Any = None, tensorboard_log: str | None = None) -> Any:
        """Create the SB3 model (untrained) on ``env`` (default: :meth:`make_env`)."""
        torch.set_num_threads(int(self.params["threads"]))
        self._env = env if env is not None else self.make_env()
        with private_rng(self):
            self.model = self.algo_class()(self.policy_class(), self._env, policy_kwargs=self.policy_kwargs(),
                                           device="cpu", seed=None, verbose=0, tensorboard_log=tensorboard_log,
                                           **self.algo_kwargs())
        self.trained_on = self._meta_config()
        return self.model

    def learn(self, timesteps: int, callback: Any = None, progress_bar: bool = False,
              tb_log_name: str | None = None) -> None:
        """Train ``timesteps`` more agent-steps, continuing the model's timestep counter."""
        if self.model is None:
            self.build()
        elif self.model.env is None:
            self.model.set_env(self.make_env(seed=self.seed + int(self.model.num_timesteps)))
        torch.set_num_threads(int(self.params["threads"]))
        curve = TrainingCurve(self.info.setdefault("curve", {}), int(self.params["curve_every"]))
        extra = callback if isinstance(callback, list) else [callback] if callback is not None else []
        callback = CallbackList([curve, *extra])
        with private_rng(self):
            self.model.learn(int(timesteps), callback=callback, progress_bar=progress_bar,
                             reset_num_timesteps=False, tb_log_name=tb_log_name or self.name)

    def fit(self, budget: int | None = None) -> SB3Planner:
        """Train; or, with ``pretrained``, load the model and report the training time its learning curve
        recorded as ``timings.fit_s`` (not the load's), so tables show what the model cost to train."""
        super().fit(budget)
        wall = self.info.get("curve", {}).get("wall_s") if self.info.get("pretrained") else None
        if wall:
            self.timings.fit_s = float(wall[-1])
        return self

    def _fit(self, budget: int | None) -> None:
        ref = self.params["pretrained"]
        if ref:  # a trained model stands in the table beside the trainings of the run
            self.load(pretrained_path(ref))
            self.info["pretrained"] = ref
            return
        budget = budget if budget is not None else 100_000
        if self.model is None:
            self._shrink_for_budget(budget)
        self.learn(budget)

    def _shrink_for_budget(self, budget: int) -> None:
        """A budget smaller than one rollout (``n_copies x UAVs x n_steps``) would still train a whole
        rollout: shrink the rollout to the budget instead (smoke tests, tiny fits); noted in ``info``."""
        p, U = self.params, self.config.n_uavs
        if budget >= int(p["n_copies"]) * U * int(p["n_steps"]):
            return
        copies = max(1, min(int(p["n_copies"]), budget // (U * 8)))
        steps = max(8, -(-budget // (copies * U)))
        p.update(n_copies=copies, n_steps=steps)
        if "batch_size" in p:
            p["batch_size"] = min(int(p["batch_size"]), copies * U * steps)
        self.info["shrunk_rollout"] = {"n_copies": copies, "n_steps": steps}

    @property
    def num_timesteps(self) -> int:
        return int(self.model.num_timesteps) if self.model is not None else 0

    # ---- acting -------------------------------------------------------------------------------------------
    def _require_model(self) -> None:
        if self.model is None:
            raise ValueError(f"planner {self.name!r} has no trained model: fit() or load() it first")

    def _numpy_actor(self) -> NumpyActor | None:
        """The exported actor, rebuilt whenever the model's parameters may have changed."""
        if self.params["inference"] != "numpy" or self.decentralized or self.recurrent:
            return None
        key = (id(self.model), self.num_timesteps)
        if getattr(self, "_np_key", None) != key:
            self._np_actor = NumpyActor(self.model.policy, self.scenario_obs_shape())
            self._np_key = key
        return self._np_actor

    def scenario_obs_shape(self) -> tuple[int, int, int]:
        return self.scenario.observation_shape()

    def logits(self, obs: np.ndarray, state: Any = None) -> tuple[torch.Tensor, Any]:
        """Raw network: action logits of a (N, C, h, w) uint8 batch (UAV-major within each copy)."""
        x = torch.from_numpy(obs).float()
        pol = self.model.policy
        if self.decentralized:
            ids = torch.arange(x.shape[0]) % self.config.n_uavs
            return pol.action_logits(x, ids), state
        return policy_logits(pol, x), state

    def _act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        self._require_model()
        B, U = sim.B, sim.U
        na = self._numpy_actor()
        if na is not None and self.config.view == "ego":
            # the policy's ego windows are read straight from the simulator's canvas (no observation array)
            lg = na.from_canvas(*sim.ego_canvas(self.config.ego_radius, np.float32))
        elif na is not None:
            obs = sim.observe()
            lg = na(obs.reshape(B * U, *obs.shape[2:]))
        else:
            obs = sim.observe()
            flat = obs.reshape(B * U, *obs.shape[2:])
            with torch.inference_mode():
                logits, state = self.logits(flat, state)
                lg = logits.numpy()
        if not self.params["deterministic"]:  # Gumbel-max sampling from the planner's own generator
            temp = float(self.params["temperature"])
            if temp != 1.0:  # softmax(logits / T): below 1 sharper, still never stuck in argmax's loops
                lg = lg / temp
            lg = lg + self.rng.gumbel(size=lg.shape)
        return lg.argmax(1).reshape(B, U), state

    # ---- persistence --------------------------------------------------------------------------------------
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

    def load(self, path: str | Path, env: Any = None) -> SB3Planner:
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

    def load_default(self) -> SB3Planner:
        path = self.default_model_path()
        if not path.exists():
            raise ValueError(f"no shipped model for {self.name!r} at {path}; train one with "
                             f"`uavbench train --planner {self.name}` and pass --model")
        return self.load(path)

    def transfer(self, config: EnvConfig) -> SB3Planner:
        """A planner for ``config`` that runs this planner's trained policy (same network object)."""
        other = type(self)(config, seed=self.seed, **self.params)
        if self.model is not None:
            meta: dict[str, Any] = {"planner": self.name, "params": self.params,
                                    "config": self.trained_on or self._meta_config()}
            other.check_compatible(meta, source=f"{self.name} policy trained on {meta['config']['map']}")
            other.model, other.trained_on = self.model, self.trained_on
        return other


def make_rl_planner(name: str, config: EnvConfig, seed: int = 0, **params: Any) -> SB3Planner:
    """:func:`planners.make_planner` for the SB3-backed learners (training, latency, model loading);
    a one-line ``ValueError`` for any other planner."""
    from planners import PLANNERS

    cls = PLANNERS[name]
    if not (isinstance(cls, type) and issubclass(cls, SB3Planner)):
        rl = ", ".join(n for n in PLANNERS if PLANNERS[n].learns)
        raise ValueError(f"planner {name!r} is not one of the RL planners ({rl})")
    return cls(config, seed=seed, **params)


# ---- the four planners ------------------------------------------------------------------------------------
class PPOPlanner(SB3Planner):
    """SB3 PPO with the small CNN (clipped surrogate, GAE)."""

    name = "ppo"
    label = "PPO"
    settings = PPOSettings
    algo_keys = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
                 "ent_coef", "vf_coef", "max_grad_norm")

    def algo_class(self) -> Any:
        from stable_baselines3 import PPO

        return PPO


class A2CPlanner(SB3Planner):
    """SB3 A2C: the synchronous, deterministic form of A3C (n-step returns, one update per rollout)."""

    name = "a2c"
    label = "A2C (sync. A3C)"
    settings = A2CSettings
    algo_keys = ("learning_rate", "n_steps", "gamma", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm")

    def algo_class(self) -> Any:
        from stable_baselines3 import A2C

        return A2C

    def algo_kwargs(self) -> dict[str, Any]:
        kw = super().algo_kwargs()
        kw["use_rms_prop"] = bool(self.params["rms_prop"])
        return kw


class PGPlanner(SB3Planner):
    """REINFORCE: Monte-Carlo returns, optional learned baseline (:mod:`planners.rl.pg`)."""

    name = "pg"
    label = "PG (REINFORCE)"
    settings = PGSettings
    algo_keys = ("learning_rate", "n_steps", "gamma", "ent_coef", "vf_coef", "max_grad_norm", "baseline",
                 "normalize_advantage", "batch_size", "minibatch_steps")

    def algo_class(self) -> Any:
        from planners.rl.pg import REINFORCE

        return REINFORCE


class RecurrentPPOPlanner(SB3Planner):
    """sb3-contrib RecurrentPPO: the CNN, then an LSTM (the paper's Fig. 3). ``lstm="actor"``: LSTM feature
    extractor in the actor, feed-forward critic; ``lstm="both"``: an LSTM in the critic too."""

    name = "recurrent_ppo"
    label = "PPO + LSTM"
    recurrent = True
    settings = RecurrentPPOSettings
    algo_keys = PPOPlanner.algo_keys

    def __init__(self, config: EnvConfig, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        if self.params["lstm"] not in ("actor", "both"):
            raise ValueError(f"planner {self.name!r}: lstm must be 'actor' or 'both', got {self.params['lstm']!r}")

    def algo_class(self) -> Any:
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO

    def policy_class(self) -> Any:
        from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

        masked = self.params["mask"] or int(self.params["dest_head"]) or self.params["frontier_step"]
        return MaskedRecurrentActorCriticPolicy if masked else RecurrentActorCriticPolicy

    def policy_kwargs(self) -> dict[str, Any]:
        kw = super().policy_kwargs()
        kw.update(lstm_hidden_size=int(self.params["lstm_hidden_size"]), n_lstm_layers=1, shared_lstm=False,
                  enable_critic_lstm=self.params["lstm"] == "both")
        return kw

    def _reset(self, sim: CoverageSim) -> Any:
        self._require_model()
        n = self.model.policy.lstm_actor.hidden_size
        z = torch.zeros(1, sim.B * sim.U, n)
        return (z, z.clone())

    def logits(self, obs: np.ndarray, state: Any = None) -> tuple[torch.Tensor, Any]:
        pol = self.model.policy
        x = torch.from_numpy(obs).float()
        if state is None:
            n = pol.lstm_actor.hidden_size
            state = (torch.zeros(1, x.shape[0], n), torch.zeros(1, x.shape[0], n))
        feats = pol.pi_features_extractor(x) if not pol.share_features_extractor else pol.features_extractor(x)
        out, state = pol.lstm_actor(feats.unsqueeze(0), state)
        logits = pol.action_net(pol.mlp_extractor.forward_actor(out.squeeze(0)))
        if isinstance(pol, MaskedRecurrentActorCriticPolicy):
            logits = logits + pol.move_bias(x)
        return logits, state
