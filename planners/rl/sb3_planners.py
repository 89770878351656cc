"""The RL planners: ``ppo``, ``a2c`` ("A2C (sync. A3C)"), ``recurrent_ppo`` and ``pg`` (REINFORCE).

All four share :class:`SB3Planner`: it builds the training VecEnv (every UAV of every copy one sub-env),
the network (:class:`~planners.rl.networks.CoverageCNN`; the LSTM configurations for ``recurrent_ppo``),
trains, saves/loads a zip that records its config (:mod:`planners.rl.model_files`), and acts with the raw
network (no SB3 ``predict``).

The settings (``--set key=value`` on the CLI; ``uavbench planners NAME`` lists them with their types, defaults,
ranges and docs) are declared once, in :mod:`planners.rl.settings`. Randomness: SB3 is given no
seed (it would seed the global generators); the planner keeps private torch/numpy generator states and
swaps them in around every SB3 call (:func:`planners.rl.rng.private_rng`), so the process' global state is
untouched and the same seed gives the same parameters.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import torch
from stable_baselines3.common.callbacks import CallbackList

from envs.config import EnvConfig
from envs.sim import CoverageSim, Scenario, joint_move_rule
from planners.base import Planner
from planners.rl.curve import LinearDecay, TrainingCurve
from planners.rl.decentralized import DecentralizedPolicy
from planners.rl.masking import MaskedActorCriticPolicy, MaskedRecurrentActorCriticPolicy
from planners.rl.model_files import ModelFiles
from planners.rl.networks import CoverageCNN, policy_logits
from planners.rl.numpy_actor import NumpyActor
from planners.rl.paths import pretrained_path, shipped_model
from planners.rl.persistence import read_meta  # noqa: F401 - re-exported
from planners.rl.rng import private_rng, seed_states
from planners.rl.settings import A2CSettings, PGSettings, PPOSettings, RecurrentPPOSettings, RLSettings
from planners.rl.train_env import MAX_ROLLOUT, shrunk_rollout, training_env
from planners.sampled import SampledActing


class SB3Planner(SampledActing, Planner):
    """Base of the SB3-backed planners (see the module doc for the settings)."""

    learns = True
    #: a policy acts on what it observes: on an unknown map that is the team's belief (unknown cells read 3 in
    #: channel 0), so it plays either; one trained on belief observations (``--sensing R``) knows what 3 means
    sensing_modes: ClassVar[frozenset[str]] = frozenset({"known", "radius"})
    Settings = RLSettings
    settings: RLSettings
    #: algorithm hyper-parameter names passed through to the SB3 constructor
    algo_keys: ClassVar[tuple[str, ...]] = ()
    max_budget: ClassVar[int | None] = 10**10
    #: settings that change only how a loaded model acts: when given, they win over the model's stored ones
    acting_keys: ClassVar[tuple[str, ...]] = ("deterministic", "temperature", "inference", "threads", "shield",
                                              "samples")
    acting_only = ("samples",)  # temperature and the rule also shape the flights demonstrations learn from

    def __init__(self, config: EnvConfig, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        s = self.settings
        rollout = s.n_copies * config.n_uavs * s.n_steps
        if rollout > MAX_ROLLOUT:  # a rule of the settings and the task together
            raise ValueError(f"planner {self.name!r}: n_copies x UAVs x n_steps = {rollout:,} agent-steps per rollout, "
                             f"more than {MAX_ROLLOUT:,} (its observations would not fit in memory)")
        # the observation is part of the policy: act with the view it was trained on
        self.config = self._observation_config(config)
        self.scenario = Scenario(self.config)
        self.model: Any = None
        self.trained_on: dict[str, Any] | None = None
        self._rng_torch, self._rng_np, self._rng_py = seed_states(seed)
        self._env: Any = None
        self.files = ModelFiles(self)  #: saving, loading and moving the trained model
        self._np_key: tuple[int, int] | None = None  #: the model the exported actor was built from
        self.check_samples()

    # ---- settings -----------------------------------------------------------------------------------------
    def _observation_config(self, config: EnvConfig) -> EnvConfig:
        s = self.settings
        return config.replace(view=s.view, ego_radius=s.ego_radius, frontier=s.frontier, frontier_nfz=s.frontier_nfz)

    @property
    def decentralized(self) -> bool:
        return self.settings.mode == "decentralized"

    def train_config(self) -> EnvConfig:
        return self.config.replace(starts=self.settings.train_starts)

    def policy_kwargs(self) -> dict[str, Any]:
        s = self.settings
        cnn = dict(features_dim=s.features_dim, channels=tuple(s.channels), strides=self.strides(),
                   input_scale=self.input_scale(), patch=s.patch)
        kw: dict[str, Any] = {"features_extractor_class": CoverageCNN, "normalize_images": False,
                              "features_extractor_kwargs": cnn, "net_arch": {"pi": list(s.net_arch),
                                                                             "vf": list(s.net_arch)}}
        if self.decentralized:
            kw["n_agents"] = self.config.n_uavs
        if s.mask:  # the masked policy classes (and the decentralized one) take the view
            kw["mask_view"] = s.view
        if s.dest_head or s.frontier_step:
            kw.update(mask_view=s.view, mask=s.mask, dest_layers=s.dest_head, dest_scale=self.input_scale())
        if s.frontier_step:
            kw["frontier_step"] = True
        return kw

    def input_scale(self) -> tuple[float, ...] | None:
        # distances 0-63 in the frontier channel; 1/16 puts a few moves in the range of the 0/1/2 channels
        return (1.0, 1.0, 1.0, 1.0, 1 / 16) if self.settings.frontier else None

    def strides(self) -> tuple[int, int, int]:
        if self.settings.strides:
            return tuple(int(s) for s in self.settings.strides)  # type: ignore[return-value]
        return (2, 2, 2) if self.settings.view == "ego" else (1, 2, 2)

    def policy_class(self) -> Any:
        from stable_baselines3.common.policies import ActorCriticPolicy

        if self.decentralized:
            return DecentralizedPolicy  # masks in its per-UAV policies (policy_kwargs' mask_view)
        return MaskedActorCriticPolicy if self.settings.masked else ActorCriticPolicy

    def algo_class(self) -> Any:
        raise NotImplementedError

    def algo_kwargs(self) -> dict[str, Any]:
        kw = {k: getattr(self.settings, k) for k in self.algo_keys}
        if self.settings.lr_decay and "learning_rate" in kw:
            kw["learning_rate"] = LinearDecay(float(kw["learning_rate"]))
        return kw

    # ---- training -----------------------------------------------------------------------------------------
    def make_env(self, seed: int | None = None) -> Any:
        """The training VecEnv (:func:`planners.rl.train_env.training_env`) of this planner's settings."""
        return training_env(self.name, self.train_config(), self.settings, self.seed if seed is None else seed,
                            self.decentralized)

    def build(self, env: Any = None, tensorboard_log: str | None = None) -> Any:
        """Create the SB3 model (untrained) on ``env`` (default: :meth:`make_env`)."""
        torch.set_num_threads(self.settings.threads)
        self._env = env if env is not None else self.make_env()
        with private_rng(self):
            self.model = self.algo_class()(self.policy_class(), self._env, policy_kwargs=self.policy_kwargs(),
                                           device="cpu", seed=None, verbose=0, tensorboard_log=tensorboard_log,
                                           **self.algo_kwargs())
        self.trained_on = self.train_config().to_dict()
        return self.model

    def learn(self, timesteps: int, callback: Any = None, progress_bar: bool = False,
              tb_log_name: str | None = None) -> None:
        """Train ``timesteps`` more agent-steps, continuing the model's timestep counter."""
        if self.model is None:
            self.build()
        elif self.model.env is None:
            self.model.set_env(self.make_env(seed=self.seed + int(self.model.num_timesteps)))
        torch.set_num_threads(self.settings.threads)
        if self.demonstrations_pending:
            self.info["demonstrations"] = self.clone_demonstrations()
        curve = TrainingCurve(self.info.setdefault("curve", {}), self.settings.curve_every)
        extra = callback if isinstance(callback, list) else [callback] if callback is not None else []
        callback = CallbackList([curve, *extra])
        with private_rng(self):
            self.model.learn(int(timesteps), callback=callback, progress_bar=progress_bar,
                             reset_num_timesteps=False, tb_log_name=tb_log_name or self.name)

    @property
    def demonstrations_pending(self) -> bool:
        """Whether the next :meth:`learn` clones the ``demonstrations`` expert first (a fresh model only)."""
        return bool(self.settings.demonstrations) and "demonstrations" not in self.info and not self.num_timesteps

    def clone_demonstrations(self) -> dict[str, Any]:
        """Behaviour cloning from the ``demonstrations`` expert's flights, before the first RL update
        (:func:`planners.rl.demonstrations.clone_planner`); returns what it did (recorded in ``info``)."""
        from planners.rl.demonstrations import clone_planner

        with private_rng(self):
            done = clone_planner(self)
        self._np_key = None  # the parameters changed: rebuild the exported actor
        return done

    def fit(self, budget: int | None = None) -> SB3Planner:
        """Train; or, with ``pretrained``, load the model and report the training time its learning curve
        recorded as ``timings.fit_s`` (not the load's), so tables show what the model cost to train."""
        super().fit(budget)
        wall = self.info.get("curve", {}).get("wall_s") if self.info.get("pretrained") else None
        if wall:
            self.timings.fit_s = float(wall[-1])
        return self

    def _fit(self, budget: int | None) -> None:
        ref = self.settings.pretrained
        if ref:  # a trained model stands in the table beside the trainings of the run
            self.load(pretrained_path(ref))
            self.info["pretrained"] = ref
            return
        budget = budget if budget is not None else 100_000
        shrunk = shrunk_rollout(self.settings, self.config.n_uavs, budget) if self.model is None else None
        if shrunk is not None:  # a budget smaller than one rollout trains that budget, not a whole rollout
            self.settings = shrunk
            self.info["shrunk_rollout"] = {"n_copies": shrunk.n_copies, "n_steps": shrunk.n_steps}
        self.learn(budget)

    @property
    def num_timesteps(self) -> int:
        return int(self.model.num_timesteps) if self.model is not None else 0

    # ---- model files: held by ``files`` (planners.rl.model_files.ModelFiles) --------------------------------
    def save(self, path: str | Path) -> Path:
        return self.files.save(path)

    def load(self, path: str | Path, env: Any = None) -> Self:
        """Load a saved model (its settings replace this planner's); refuses a model that does not fit."""
        self.files.load(path, env)
        return self

    def default_model_path(self) -> Path:
        """The shipped model of this planner for this task's map knowledge."""
        return shipped_model(self.name, self.config.sensing)

    def load_default(self) -> Self:
        return self.load(self.files.shipped())

    def transfer(self, config: EnvConfig) -> SB3Planner:
        """A planner for ``config`` that runs this planner's trained policy (same network object)."""
        return self.files.transfer(config)

    # ---- acting -------------------------------------------------------------------------------------------
    def _require_model(self) -> None:
        if self.model is None:
            raise ValueError(f"planner {self.name!r} has no trained model: fit() or load() it first")

    def _numpy_actor(self) -> NumpyActor | None:
        """The exported actor, rebuilt whenever the model's parameters may have changed."""
        if self.settings.inference != "numpy" or self.decentralized:
            return None
        key = (id(self.model), self.num_timesteps)
        if self._np_key != key:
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

    def _search_reset(self, sim: CoverageSim) -> Any:
        return None  # the network's own (torch) state: zeros on the first call

    def _search_act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        # many copies at once: one batched torch forward beats the exported actor, made for a single decision
        return self._policy_act(sim, state, batched=True)

    def _policy_act(self, sim: CoverageSim, state: Any, batched: bool = False) -> tuple[np.ndarray, Any]:
        """The policy's joint action: the network's logits, sampled (or argmax), through the rule."""
        self._require_model()
        B, U = sim.B, sim.U
        na = None if batched else self._numpy_actor()
        if na is not None and self.config.view == "ego":
            # the policy's ego windows are read straight from the simulator's canvas (no observation array)
            lg = na.from_canvas(*sim.ego_canvas(self.config.ego_radius, np.float32), state)
        elif na is not None:
            obs = sim.observe()
            lg = na(obs.reshape(B * U, *obs.shape[2:]), state)
        else:
            obs = sim.observe()
            flat = obs.reshape(B * U, *obs.shape[2:])
            with torch.inference_mode():
                logits, state = self.logits(flat, state)
                lg = logits.numpy()
        if not self.settings.deterministic:  # Gumbel-max sampling from the planner's own generator
            temp = float(self.settings.temperature)
            if temp != 1.0:  # softmax(logits / T): below 1 sharper, still never stuck in argmax's loops
                lg = lg / temp
            lg = lg + self.rng.gumbel(size=lg.shape)
        actions = lg.argmax(1).reshape(B, U)
        if self.settings.shield:
            actions = joint_move_rule(sim.sc, sim.pos, actions, preference=lg.reshape(B, U, -1))
        return actions, state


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
    Settings = PPOSettings
    settings: PPOSettings
    algo_keys = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
                 "ent_coef", "vf_coef", "max_grad_norm")

    def algo_class(self) -> Any:
        from stable_baselines3 import PPO

        return PPO


class A2CPlanner(SB3Planner):
    """SB3 A2C: the synchronous, deterministic form of A3C (n-step returns, one update per rollout)."""

    name = "a2c"
    label = "A2C (sync. A3C)"
    Settings = A2CSettings
    settings: A2CSettings
    algo_keys = ("learning_rate", "n_steps", "gamma", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm")

    def algo_class(self) -> Any:
        from stable_baselines3 import A2C

        return A2C

    def algo_kwargs(self) -> dict[str, Any]:
        kw = super().algo_kwargs()
        kw["use_rms_prop"] = self.settings.rms_prop
        return kw


class PGPlanner(SB3Planner):
    """REINFORCE: Monte-Carlo returns, optional learned baseline (:mod:`planners.rl.pg`)."""

    name = "pg"
    label = "PG (REINFORCE)"
    Settings = PGSettings
    settings: PGSettings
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
    Settings = RecurrentPPOSettings
    settings: RecurrentPPOSettings
    algo_keys = PPOPlanner.algo_keys

    def algo_class(self) -> Any:
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO

    def policy_class(self) -> Any:
        from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

        return MaskedRecurrentActorCriticPolicy if self.settings.masked else RecurrentActorCriticPolicy

    def policy_kwargs(self) -> dict[str, Any]:
        kw = super().policy_kwargs()
        kw.update(lstm_hidden_size=self.settings.lstm_hidden_size, n_lstm_layers=1, shared_lstm=False,
                  enable_critic_lstm=self.settings.lstm == "both")
        return kw

    def _policy_reset(self, sim: CoverageSim) -> Any:
        self._require_model()
        na = self._numpy_actor()
        if na is not None:  # numpy (h, c), advanced in place by the exported actor
            return na.initial_state(sim.B * sim.U)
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
