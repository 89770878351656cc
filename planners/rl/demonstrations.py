"""Learning from demonstrations: a search planner flies generated maps, the policy is cloned from its flights.

Behaviour cloning (setting ``demonstrations``, the expert's registry name): before the first RL update, the
expert (``ga``, ``moead``, ``darp``, ``greedy``, ...) plans and flies ``demo_maps`` maps: generated ones drawn
from the learner's ``episode_maps`` specs, and the task map for the share of copies that fly it (``1 -
episode_share``), from the learner's training start rule, in the learner's own observation (view, window,
channels). Every UAV's observation and the expert's move at every step are a sample; the actor is trained on
them by cross-entropy (``-log pi(a | o)``) through the policy's own ``evaluate_actions`` (so the masks and
learned biases are part of what is cloned), and the critic on the flights' discounted returns, so that the RL
fine-tuning that may follow starts from a sensible value. A declared hold (``WAIT``) or a finished UAV
(``IDLE``) is no action a policy can take: those samples are left out. The samples are the expert's
agent-steps, not the learner's: the RL budget is what follows them; the expert's flights and the cloning are
timed into the training time like the rest of ``fit``.

DAgger (setting ``dagger_rounds``; Ross, Gordon and Bagnell, AISTATS 2011): a clone errs where the expert never
went, and the expert never shows how to recover. After the cloning, each round the clone flies ``dagger_maps``
maps as it acts (temperature, joint-move rule), the expert's receding-horizon form (``ga_online`` for ``ga``,
...: it replans from wherever the clone's UAVs are) labels every UAV's move at every state the clone reached,
the samples join the set and the clone is trained again on all of them for ``dagger_epochs`` passes.

The maps, the starts and the order of the minibatches come from generators seeded by the planner seed, and the
expert is seeded by it too: same seed, same model.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from envs.config import EnvConfig
from envs.sim import CoverageSim, Scenario
from planners.rl.settings import EXPERTS, ONLINE_EXPERTS

__all__ = ["EXPERTS", "ONLINE_EXPERTS", "Demonstrations", "clone", "clone_planner", "fly_dagger",
           "fly_demonstrations", "fly_searched"]


@dataclass
class Demonstrations:
    """The samples of an expert's flights: observations (N, C, h, w) uint8, actions (N,), returns (N,)."""

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    maps: list[str]
    steps: list[int]  #: the flown steps per map (the expert's; in a DAgger round the clone's)
    wall_s: float

    def joined(self, other: Demonstrations) -> Demonstrations:
        """Both sets of samples in one."""
        return Demonstrations(np.concatenate([self.obs, other.obs]), np.concatenate([self.actions, other.actions]),
                              np.concatenate([self.returns, other.returns]), self.maps + other.maps,
                              self.steps + other.steps, self.wall_s + other.wall_s)


def fly_demonstrations(expert: str, task: EnvConfig, specs: Sequence[tuple[str, int, int]], n_maps: int,
                       seed: int, gamma: float, reward_scale: float, share: float = 1.0) -> Demonstrations:
    """``expert`` flies ``n_maps`` maps from ``task``'s start rule, each drawn from ``specs`` with probability
    ``share`` (as the learner's ``episode_share`` of copies), else ``task``'s own map (always, when ``specs``
    is empty); the samples are in ``task``'s observation."""
    from planners import make_planner

    def expert_for(cfg: EnvConfig, i: int) -> tuple[Any, None]:
        return make_planner(expert, cfg, seed=seed + i), None

    return _fly_maps(expert_for, task, specs, n_maps, np.random.SeedSequence((seed, 0x64656D6F)), gamma,
                     reward_scale, share)


def fly_searched(planner: Any, specs: Sequence[tuple[str, int, int]], n_maps: int,
                 share: float = 1.0) -> Demonstrations:
    """Expert iteration: ``planner``'s ``demo_policy`` model, searched over ``demo_samples`` of its sampled flights
    per map (:mod:`planners.sampled`), flies the maps :func:`fly_demonstrations` would draw for the same seed."""
    from planners.rl.paths import pretrained_path

    s = planner.settings
    base = type(planner)(planner.train_config(), seed=planner.seed, samples=s.demo_samples)
    base.load(pretrained_path(s.demo_policy))

    def expert_for(cfg: EnvConfig, i: int) -> tuple[Any, None]:
        expert = base.transfer(cfg)
        expert.seed = planner.seed + i  # each map's search draws from a generator of this seed and the starts
        return expert, None

    ss = np.random.SeedSequence((planner.seed, 0x64656D6F))  # the maps and starts fly_demonstrations draws
    return _fly_maps(expert_for, planner.train_config(), specs, n_maps, ss, s.gamma, s.reward_scale, share)


def fly_dagger(planner: Any, expert: str, specs: Sequence[tuple[str, int, int]], n_maps: int, round_: int,
               share: float = 1.0) -> Demonstrations:
    """One DAgger round: ``planner``'s policy flies ``n_maps`` maps (drawn as in :func:`fly_demonstrations`), the
    online form of ``expert`` labels every UAV's move at every state it reaches."""
    from planners import make_planner

    s = planner.settings
    seed = planner.seed

    def learner_and_labeller(cfg: EnvConfig, i: int) -> tuple[Any, Any]:
        learner = planner.transfer(cfg)
        learner.rng = np.random.default_rng((seed, 0x64616767, round_, i))  # its own sampling per flight
        return learner, make_planner(ONLINE_EXPERTS[expert], cfg, seed=seed + 7919 * (round_ + 1) + i)

    return _fly_maps(learner_and_labeller, planner.train_config(), specs, n_maps,
                     np.random.SeedSequence((seed, 0x64616767, round_)), s.gamma, s.reward_scale, share)


def _fly_maps(make: Any, task: EnvConfig, specs: Sequence[tuple[str, int, int]], n_maps: int,
              ss: np.random.SeedSequence, gamma: float, reward_scale: float, share: float) -> Demonstrations:
    """``make(cfg, i)`` -> (the planner that flies map ``i``, the one that labels its moves or None: its own)."""
    from planners.rl.vec_env import EpisodeMapSampler

    t0 = time.perf_counter()
    sampler = EpisodeMapSampler(specs, max(8, task.n_uavs), np.random.default_rng(ss)) if specs else None
    starts, which = (np.random.default_rng(s) for s in ss.spawn(2))
    obs, acts, rets, maps, steps = [], [], [], [], []
    for i in range(n_maps):
        if sampler is not None and which.random() < share:
            grid, _ = sampler.draw()
            scenario, cfg = Scenario(task, grid=grid), task.replace(map=grid.name)
        else:
            scenario, cfg = Scenario(task), task
        sim = CoverageSim(scenario, 1, seed=int(starts.integers(2**63)))
        sim.reset()
        flier, labeller = make(cfg, i)
        o, a, r = _fly(flier, sim, labeller)
        keep = (a >= 0) & (a < task.actions)
        obs.append(o[keep])
        acts.append(a[keep])
        rets.append(_discounted(r, gamma)[keep] * reward_scale)
        maps.append(scenario.map.name)
        steps.append(int(sim.t[0]))
    return Demonstrations(np.concatenate(obs), np.concatenate(acts), np.concatenate(rets).astype(np.float32),
                          maps, steps, time.perf_counter() - t0)


def _fly(planner: Any, sim: CoverageSim, labeller: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode of ``planner`` on ``sim`` (one copy): (T, U, C, h, w) observations, (T, U) actions
    (``labeller``'s at each state, where one is given) and rewards."""
    obs, acts, rews = [], [], []
    state = planner.reset(sim)
    label_state = labeller.reset(sim) if labeller is not None else None
    while True:
        obs.append(sim.observe()[0])
        if labeller is not None:
            label, label_state = labeller.act(sim, label_state)
        a, state = planner.act(sim, state)
        res = sim.step(a)
        acts.append(np.asarray(a if labeller is None else label)[0])
        rews.append(res.reward[0])
        if res.done[0]:
            break
    return np.stack(obs), np.stack(acts), np.stack(rews)


def _discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """(T, U) returns of (T, U) rewards of one episode that ended at its last step."""
    out = np.empty_like(rewards, dtype=np.float64)
    acc = np.zeros(rewards.shape[1])
    for t in range(rewards.shape[0] - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def clone(policy: Any, demos: Demonstrations, epochs: int, lr: float, batch_size: int, vf_coef: float,
          seed: int) -> dict[str, Any]:
    """Train ``policy`` (an SB3 actor-critic) on ``demos``: cross-entropy on the actions, squared error on the
    returns; returns what it did (samples, epochs, the last epoch's loss and action accuracy)."""
    t0 = time.perf_counter()
    gen = torch.Generator().manual_seed(int(seed))
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    obs = torch.from_numpy(demos.obs)
    acts = torch.from_numpy(demos.actions.astype(np.int64))
    rets = torch.from_numpy(demos.returns)
    n = len(acts)
    policy.set_training_mode(True)
    loss_sum = 0.0
    for _ in range(epochs):
        loss_sum = 0.0
        for idx in torch.randperm(n, generator=gen).split(batch_size):
            values, log_prob, _ = policy.evaluate_actions(obs[idx].float(), acts[idx])
            loss = -log_prob.mean() + vf_coef * F.mse_loss(values.flatten(), rets[idx])
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            opt.step()
            loss_sum += float(loss.detach()) * len(idx)
    policy.set_training_mode(False)
    acc_sum = 0.0
    with torch.no_grad():  # how often the clone's most likely move is the expert's
        for idx in torch.arange(n).split(4096):
            probs = policy.get_distribution(obs[idx].float()).distribution.probs
            acc_sum += float((probs.argmax(1) == acts[idx]).sum())
    return {"samples": n, "epochs": epochs, "loss": loss_sum / max(n, 1), "accuracy": acc_sum / max(n, 1),
            "clone_s": time.perf_counter() - t0}


def clone_planner(planner: Any) -> dict[str, Any]:
    """Clone an SB3 planner's fresh policy from its ``demonstrations`` expert's flights (its settings: the maps,
    their share, the passes, the step size): the expert flies, the policy learns, the learning curve's first
    point records what that cost; returns what it did."""
    from planners.rl.vec_env import parse_episode_maps

    s = planner.settings
    specs = parse_episode_maps([s.episode_maps] if isinstance(s.episode_maps, str) else list(s.episode_maps))
    if s.demonstrations == "policy":
        demos = fly_searched(planner, specs, s.demo_maps, s.episode_share)
    else:
        demos = fly_demonstrations(s.demonstrations, planner.train_config(), specs, s.demo_maps, planner.seed,
                                   s.gamma, s.reward_scale, s.episode_share)
    done = clone(planner.model.policy, demos, s.demo_epochs, s.demo_lr, 256, s.vf_coef, planner.seed)
    rounds = []
    dspecs = parse_episode_maps(list(s.dagger_maps_from)) if s.dagger_maps_from else specs
    for r in range(s.dagger_rounds):
        planner._np_key = None  # the parameters changed: the next flight rebuilds the exported actor
        more = fly_dagger(planner, s.demonstrations, dspecs, s.dagger_maps, r, s.episode_share)
        demos = demos.joined(more)
        done = clone(planner.model.policy, demos, s.dagger_epochs, s.demo_lr, 256, s.vf_coef, planner.seed + r + 1)
        rounds.append({"maps": len(more.maps), "samples": len(more.actions), "clone_steps": int(sum(more.steps)),
                       "fly_s": round(more.wall_s, 2), "accuracy": done["accuracy"], "clone_s": done["clone_s"]})
    # the curve's first point, before any RL step: a model cloned and never trained further states its cost too
    curve = planner.info.setdefault("curve", {})
    clone_s = done["clone_s"] + sum(r["clone_s"] for r in rounds[:-1])
    for key, value in (("timesteps", 0), ("wall_s", round(demos.wall_s + clone_s, 4)),
                       ("episodes", len(demos.maps)), ("episode_return", None), ("coverage", None)):
        curve.setdefault(key, []).append(value)
    out = {"expert": s.demonstrations, "maps": len(demos.maps), "expert_steps": int(sum(demos.steps)),
           "fly_s": demos.wall_s, **done}
    if rounds:
        out["dagger"] = rounds
    return out
