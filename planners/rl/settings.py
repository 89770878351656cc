"""The RL planners' settings (``--set key=value``): one dataclass per learner (:mod:`planners.settings`).

The common settings (:class:`RLSettings`) come first, then each algorithm's hyper-parameters. The ranges are
checked before any work: an absurd size (``n_copies=1e8``) or a zero step would otherwise reach SB3
or numpy as a traceback or a huge allocation. ``search_space`` is what ``uavbench tune`` samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from planners.sampled import samples_setting
from planners.settings import PlannerSettings, Setting, setting

MODES = ("centralized", "decentralized")
#: planners that can demonstrate (setting ``demonstrations``): they plan on the known map and fly without learning;
#: ``policy`` is a trained model of the learner's searched over its sampled flights (``demo_policy``, ``demo_samples``)
EXPERTS = ("", "greedy", "ga", "moead", "darp", "boustrophedon", "policy")
#: the form of each expert that acts from any state (it replans where it must): DAgger's labeller
ONLINE_EXPERTS = {"ga": "ga_online", "moead": "moead_online", "boustrophedon": "boustrophedon_online",
                  "greedy": "greedy"}


def _n_steps(default: int) -> Any:
    return setting(default, "agent-steps per sub-env per rollout", 1, 100_000)


@dataclass(frozen=True)
class RLSettings(PlannerSettings):
    """Settings common to the four learners (``ppo``, ``a2c``, ``recurrent_ppo``, ``pg``)."""

    mode: str = setting("centralized", "centralized: all UAVs share one actor-critic and pool their experience; "
                        "decentralized: one actor-critic per UAV, each learning only from its own samples",
                        choices=MODES)
    view: str = setting("ego", "observation: ego (window centred on the UAV, runs on any map size and UAV count) "
                        "or full (the paper's H x W image; runs only on maps of the trained size)",
                        choices=("ego", "full"))
    ego_radius: int = setting(11, "half side of the ego window (11: a 12x12 map is fully visible from every cell)",
                              1, 64)
    train_starts: str = setting("random", "start rule while training: random (augmentation), map, or mixed (each "
                                "episode one or the other)", choices=("map", "random", "mixed"))
    train_maps: list[str] = setting([], "extra training maps mixed with the task map, one per group of copies: "
                                    "names, paths, random:H:W:SEED (envs.maps.random_map) or maze:H:W:SEED "
                                    "(envs.maps.maze_map), SEED may be a range A-B; augmentation, off by default",
                                    items=Setting(kind=str))
    n_copies: int = setting(32, "simulator copies while training (sub-envs = copies x UAVs)", 1, 4096)
    threads: int = setting(1, "torch threads (set explicitly; results depend on it)", 1, 1024)
    deterministic: bool = setting(False, "act by argmax (true) or by sampling from the planner's own generator "
                                  "(false)")
    temperature: float = setting(1.0, "when sampling, from softmax(logits / temperature) (1: the trained policy; "
                                 "below 1 sharper; an acting setting: at evaluate it overrides a model's)",
                                 0, 100, lo_open=True)
    samples: int = samples_setting()
    features_dim: int = setting(128, "width of the CNN's output features", 1, 4096)
    channels: list[int] = setting([16, 32, 32], "output channels of the CNN's convolutions",
                                  items=Setting(1, 1024, kind=int), length=(1, 8))
    strides: list[int] | None = setting(None, "strides of the CNN's convolutions (null: 2,2,2 for the ego view, "
                                        "1,2,2 for the full view)", items=Setting(1, 8, kind=int), length=(1, 8),
                                        optional=True)
    reward_scale: float = setting(0.1, "the learner sees rewards x this (0.1: returns of ~-100 would otherwise "
                                  "make the value loss swamp the policy gradient)", 0, 1e6, lo_open=True)
    inference: str = setting("numpy", "numpy: centralized actors (feed-forward or LSTM) run as numpy "
                             "arithmetic (exported weights, same logits; torch's per-op overhead dominates a 3-UAV "
                             "decision); torch: SB3's network", choices=("numpy", "torch"))
    frontier: bool = setting(False, "add the observation channel of moves to the nearest uncovered cell (not in "
                             "the paper; EnvConfig.frontier)")
    patch: int = setting(0, "radius of the local patch round the UAV fed to the linear layer beside the CNN "
                         "(0: none; ego view only)", 0, 32)
    curve_every: int = setting(4096, "agent-steps at least between two points of the learning curve (shorter "
                               "rollouts pooled)", 0, 10**12)
    mask: bool = setting(False, "invalid-move masking (not in the paper; off by default): moves off the map or into "
                         "an obstacle get logit MASK_LOGIT while training (sampling, log-prob, entropy) and acting, "
                         "read from the observation's obstacle channel, so a masked policy never collides with an "
                         "obstacle; no-fly zones and hover are never masked. Every learner, both views, both modes "
                         "(planners.rl.masking.MaskedPolicyMixin)")
    shield: bool = setting(False, "act through the joint-move rule (not in the paper; off by default): a move into a "
                           "cell another UAV holds or enters, or a swap, becomes a hold of the UAV of lower priority "
                           "(envs.sim.shield.joint_move_rule), in training and acting alike, so no two UAVs collide")
    demonstrations: str = setting("", "learning from demonstrations (not in the paper; off by default): before the "
                                  "RL updates, the policy is cloned from this planner's flights of demo_maps "
                                  "generated maps (planners.rl.demonstrations)", choices=EXPERTS)
    demo_maps: int = setting(64, "with demonstrations: maps the expert flies (drawn from episode_maps, else the "
                             "task map)", 1, 100_000)
    demo_epochs: int = setting(8, "with demonstrations: passes of behaviour cloning over the samples", 1, 1000)
    demo_lr: float = setting(1e-3, "with demonstrations: the cloning's Adam step size", 0, 1, lo_open=True)
    demo_policy: str = setting("", "with demonstrations='policy': the model file (of this learner, with this "
                               "observation) whose best-of-demo_samples flights are cloned: expert iteration, the "
                               "search's gain distilled into a one-pass policy")
    demo_samples: int = setting(64, "with demonstrations='policy': the sampled flights each map's search keeps the "
                                "best of (planners.sampled)", 1, 4096)
    dagger_rounds: int = setting(0, "with demonstrations: DAgger rounds after the cloning (0: none): the clone "
                                 "flies dagger_maps maps, the expert's online form labels its moves from every "
                                 "state it reached, the clone is trained again on all samples", 0, 100)
    dagger_maps: int = setting(100, "with dagger_rounds: maps the clone flies per round", 1, 100_000)
    dagger_maps_from: list[str] = setting([], "with dagger_rounds: the generated-map specs of its flights (as "
                                          "episode_maps; empty: episode_maps)", items=Setting(kind=str),
                                          length=(0, 16))
    dagger_epochs: int = setting(3, "with dagger_rounds: passes over all samples after each round", 1, 1000)
    dest_head: int = setting(0, "layers of a learned score of each move's destination cell, added to its logit "
                             "(0: none; not in the paper): shared 3x3 convolutions over the crop round the UAV, the "
                             "same weights for every direction (planners.rl.masking.DestinationScore); ego view, "
                             "either mode (one head per UAV when decentralized)", 0, 8)
    frontier_step: bool = setting(False, "with frontier: a learned logit per sign of each move's change of the "
                                  "frontier distance (closer, level, further), added to the move's logit (not in "
                                  "the paper; off by default; planners.rl.masking.frontier_steps)")
    frontier_nfz: bool = setting(False, "with frontier: its distances may pass through no-fly cells (not in the "
                                 "paper; EnvConfig.frontier_nfz)")
    lr_decay: bool = setting(False, "the learning rate falls linearly to zero over each fit/learn call (not in "
                             "the paper; LinearDecay)")
    episode_maps: list[str] | str = setting([], "a new generated map every episode (not in the paper; off by "
                                            "default): specs KIND:MIN-MAX or KIND:SIDE, KIND random, maze or rooms "
                                            "(envs.maps.GENERATORS); each such copy draws a spec, then height and "
                                            "width in its range, then a map seed, from its own generator seeded by "
                                            "the planner seed (same seed, same maps); ego view only "
                                            "(planners.rl.vec_env.EpisodeMapsVecEnv)", kind=object)
    episode_share: float = setting(0.75, "with episode_maps: the fraction of n_copies that fly a new generated "
                                   "map every episode (rounded, at least one)", 0, 1, lo_open=True)
    pretrained: str = setting("", "a model file to load instead of training (fit loads it; its settings replace "
                              "these): a shipped model as one more row of an experiment, beside the ones trained "
                              "in the run", kind=str)
    net_arch: list[int] = setting([64], "hidden layers of the policy and value heads",
                                  items=Setting(1, 4096, kind=int), length=(0, 8))
    learning_rate: float = setting(5e-4, "optimizer step size", 0, 1, lo_open=True)
    gamma: float = setting(0.99, "discount factor", 0, 1)
    ent_coef: float = setting(0.01, "entropy bonus coefficient", 0, 100)
    vf_coef: float = setting(0.5, "value loss coefficient", 0, 100)
    max_grad_norm: float = setting(0.5, "gradient-norm clip", 0, 1e6, lo_open=True)

    # every learner has it, with its own default (declared last here, first in each learner's settings)
    n_steps: int = _n_steps(64)

    def validate(self) -> None:
        from planners.rl.paths import pretrained_path

        if self.pretrained and not pretrained_path(self.pretrained).is_file():
            raise ValueError(f"pretrained model {self.pretrained!r}: no such file")
        if self.dest_head and self.view != "ego":
            raise ValueError("dest_head (a learned score of each move's destination) needs view='ego'")
        if self.frontier_step and (self.view != "ego" or not self.frontier):
            raise ValueError("frontier_step (a learned logit per step of the frontier distance) needs "
                             "frontier=true and view='ego'")
        if self.patch and self.view != "ego":
            raise ValueError("patch (a patch round the UAV) needs view='ego'")
        if self.demonstrations and self.mode != "centralized":
            raise ValueError("demonstrations (behaviour cloning) needs mode='centralized'")
        if (self.demonstrations == "policy") != bool(self.demo_policy):
            raise ValueError("demonstrations='policy' and demo_policy (the model whose searched flights are "
                             "cloned) go together")
        if self.demo_policy and not pretrained_path(self.demo_policy).is_file():
            raise ValueError(f"demo_policy {self.demo_policy!r}: no such file")
        if self.dagger_rounds and self.demonstrations not in ONLINE_EXPERTS:
            raise ValueError(f"dagger_rounds needs demonstrations from an expert that acts from any state "
                             f"({', '.join(ONLINE_EXPERTS)}), got {self.demonstrations or 'none'!r}")

    @property
    def masked(self) -> bool:
        """Whether the policy is one of the masked classes (the mask, a destination head or frontier steps)."""
        return bool(self.mask or self.dest_head or self.frontier_step)


_PPO_SPACE: dict[str, tuple[Any, ...]] = {
    "learning_rate": ("float", 1e-4, 3e-3, True),
    "ent_coef": ("float", 1e-4, 5e-2, True),
    "clip_range": ("float", 0.1, 0.4),
    "gamma": ("float", 0.9, 0.999),
    "n_steps": ("cat", [32, 64, 128]),
    "batch_size": ("cat", [256, 512, 1024, 2048]),
    "n_epochs": ("int", 1, 6),
}
# A2C and PG make one gradient step per rollout: the rollout size (copies x steps) sets how many updates a
# budget buys, so it is searched with the step size
_ONE_STEP = {k: _PPO_SPACE[k] for k in ("learning_rate", "ent_coef", "gamma")}


@dataclass(frozen=True)
class PPOSettings(RLSettings):
    """PPO (clipped surrogate, GAE)."""

    search_space: ClassVar[dict[str, tuple[Any, ...]]] = _PPO_SPACE
    n_steps: int = _n_steps(64)
    batch_size: int = setting(1024, "minibatch size", 2, 10**7)
    n_epochs: int = setting(3, "passes over each rollout", 1, 1000)
    gae_lambda: float = setting(0.95, "GAE lambda", 0, 1)
    clip_range: float = setting(0.2, "PPO's clip range", 0, 10, lo_open=True)


@dataclass(frozen=True)
class A2CSettings(RLSettings):
    """A2C: n-step returns, one update per rollout."""

    search_space: ClassVar[dict[str, tuple[Any, ...]]] = _ONE_STEP | {
        "n_steps": ("cat", [5, 8, 16, 32]), "n_copies": ("cat", [4, 8, 16, 32]),
        "gae_lambda": ("float", 0.9, 1.0), "max_grad_norm": ("float", 0.5, 5.0, True)}
    learning_rate: float = setting(7e-4, "optimizer step size", 0, 1, lo_open=True)
    n_steps: int = _n_steps(16)
    gae_lambda: float = setting(1.0, "GAE lambda (1: n-step returns)", 0, 1)
    rms_prop: bool = setting(False, "RMSprop instead of Adam")


@dataclass(frozen=True)
class PGSettings(RLSettings):
    """REINFORCE (planners.rl.pg)."""

    # n_steps > i_max: only finished episodes are learned from
    search_space: ClassVar[dict[str, tuple[Any, ...]]] = _ONE_STEP | {
        "n_steps": ("cat", [256, 512, 1024]), "n_copies": ("cat", [4, 8, 16, 32]),
        "max_grad_norm": ("float", 0.5, 5.0, True)}
    learning_rate: float = setting(1e-3, "optimizer step size", 0, 1, lo_open=True)
    n_steps: int = _n_steps(512)
    baseline: bool = setting(True, "subtract a learned value baseline from the returns")
    normalize_advantage: bool = setting(True, "normalise the advantages of each batch")
    batch_size: int = setting(4096, "minibatch size", 2, 10**7)
    minibatch_steps: bool = setting(False, "one gradient step per minibatch (false: one per rollout)")


@dataclass(frozen=True)
class RecurrentPPOSettings(PPOSettings):
    """PPO with an LSTM after the CNN (the paper's Fig. 3)."""

    search_space: ClassVar[dict[str, tuple[Any, ...]]] = _PPO_SPACE | {"lstm_hidden_size": ("cat", [32, 64, 128])}
    lstm: str = setting("both", "actor: an LSTM in the actor, feed-forward critic; both: an LSTM in the critic too",
                        choices=("actor", "both"))
    lstm_hidden_size: int = setting(64, "LSTM width", 1, 4096)

    def validate(self) -> None:
        super().validate()
        if self.mode == "decentralized":
            raise ValueError("decentralized mode is not supported for the LSTM policy")
        if self.demonstrations:
            raise ValueError("demonstrations (behaviour cloning) are not supported for the LSTM policy")


__all__ = ["EXPERTS", "MODES", "A2CSettings", "PGSettings", "PPOSettings", "RLSettings", "RecurrentPPOSettings"]
