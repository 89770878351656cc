"""A CleanRL-style PPO on the PettingZoo env, exported to ONNX for ``uavbench evaluate --planner onnx``.

One file, plain torch, no SB3: the UAVs share one small actor-critic (parameter sharing), each reads its own ego
window (radius 7, the frontier channel), blocked moves are masked inside the network, and the actor is written
as an ONNX policy with the contract's metadata (docs/policies.md)::

    .venv/bin/python examples/cleanrl_ppo_onnx.py --timesteps 300000 --out runs/cleanrl/policy.onnx
    .venv/bin/uavbench evaluate --planner onnx --set model=runs/cleanrl/policy.onnx --map E2
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from envs import parallel_env

RADIUS, N_ACTIONS = 7, 4
#: N, E, S, W as (drow, dcol): the 4-action set's order
MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))
ENV_KW = {"view": "ego", "ego_radius": RADIUS, "frontier": True, "frontier_nfz": True, "obs_dtype": "float32"}


class Agent(nn.Module):
    """MLP actor-critic on a (5, 15, 15) ego window; logits of blocked moves (channel 0 == 2) are -1e8."""

    def __init__(self, hidden: int = 64):
        super().__init__()
        side = 2 * RADIUS + 1
        self.register_buffer("scale", torch.tensor([1.0, 1.0, 1.0, 1.0, 1 / 16]).view(1, -1, 1, 1))
        self.register_buffer("rows", torch.tensor([RADIUS + dy for dy, _ in MOVES]))
        self.register_buffer("cols", torch.tensor([RADIUS + dx for _, dx in MOVES]))
        n_in = 5 * side * side + N_ACTIONS  # the window, and how each move changes the frontier distance
        self.body = nn.Sequential(nn.Linear(n_in, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh())
        self.pi = nn.Linear(hidden, N_ACTIONS)
        self.v = nn.Linear(hidden, 1)
        #: a learned logit per sign of a move's frontier-distance change (closer / level / further)
        self.step_bias = nn.Parameter(torch.zeros(3))

    def features(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        step = (obs[:, 4, self.rows, self.cols] - obs[:, 4, RADIUS, RADIUS].unsqueeze(1)).clamp(-1, 1)
        x = torch.cat([(obs * self.scale).flatten(1), step], 1)
        return self.body(x), step, obs[:, 0, self.rows, self.cols] == 2

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        h, step, blocked = self.features(obs)
        return (self.pi(h) + self.step_bias[(step + 1).long()]).masked_fill(blocked, -1e8)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.v(self.features(obs)[0]).squeeze(1)


class Actor(nn.Module):
    """What is exported: observations -> logits."""

    def __init__(self, agent: Agent):
        super().__init__()
        self.agent = agent

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.agent.logits(obs)


def collect(envs, obs, agent, steps, gen):
    """``steps`` joint steps of every env: (obs, actions, log-probs, rewards, dones, values), agent rows."""
    buf = {k: [] for k in ("obs", "act", "logp", "rew", "done", "val")}
    for _ in range(steps):
        x = torch.from_numpy(obs)
        with torch.no_grad():
            dist = torch.distributions.Categorical(logits=agent.logits(x))
            act = torch.multinomial(dist.probs, 1, generator=gen).squeeze(1)
            val = agent.value(x)
        a = act.numpy().reshape(len(envs), -1)
        rew, done, nxt = [], [], []
        for i, env in enumerate(envs):
            o, r, term, trunc, _ = env.step({ag: int(a[i, u]) for u, ag in enumerate(env.possible_agents)})
            d = any(term.values()) or any(trunc.values())
            if d:
                o, _ = env.reset()
            nxt.append(np.stack([o[ag] for ag in env.possible_agents]))
            rew += [r[ag] for ag in env.possible_agents]
            done += [float(d)] * len(env.possible_agents)
        for k, v in zip(buf, (x, act, dist.log_prob(act), torch.tensor(rew), torch.tensor(done), val), strict=True):
            buf[k].append(v)
        obs = np.concatenate(nxt)
    with torch.no_grad():
        last = agent.value(torch.from_numpy(obs))
    return {k: torch.stack(v) for k, v in buf.items()}, last, obs


def advantages(b, last, gamma=0.99, lam=0.95):
    """GAE per agent row."""
    adv = torch.zeros_like(b["rew"])
    gae = torch.zeros_like(last)
    for t in reversed(range(len(adv))):
        nxt = last if t == len(adv) - 1 else b["val"][t + 1]
        nonterm = 1.0 - b["done"][t]
        delta = b["rew"][t] + gamma * nxt * nonterm - b["val"][t]
        gae = delta + gamma * lam * nonterm * gae
        adv[t] = gae
    return adv


def update(agent, opt, b, adv, gen, epochs=4, minibatches=4, clip=0.2, ent=0.01):
    ret = (adv + b["val"]).flatten()
    obs, act, logp, adv = b["obs"].flatten(0, 1), b["act"].flatten(), b["logp"].flatten(), adv.flatten()
    n = len(act)
    for _ in range(epochs):
        for idx in torch.randperm(n, generator=gen).chunk(minibatches):
            dist = torch.distributions.Categorical(logits=agent.logits(obs[idx]))
            ratio = (dist.log_prob(act[idx]) - logp[idx]).exp()
            a = (adv[idx] - adv[idx].mean()) / (adv[idx].std() + 1e-8)
            pg = -torch.min(ratio * a, ratio.clamp(1 - clip, 1 + clip) * a).mean()
            vf = (agent.value(obs[idx]) - ret[idx]).pow(2).mean()
            loss = pg + 0.5 * vf - ent * dist.entropy().mean()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
            opt.step()


def export(agent: Agent, out: Path, steps: int) -> None:
    """The actor as ONNX with the contract's metadata (docs/policies.md)."""
    import onnx

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    torch.onnx.export(Actor(agent).eval(), torch.zeros(3, 5, 2 * RADIUS + 1, 2 * RADIUS + 1), str(tmp),
                      input_names=["obs"], output_names=["logits"],
                      dynamic_axes={"obs": {0: "n"}, "logits": {0: "n"}}, opset_version=17, dynamo=False)
    model = onnx.load(str(tmp))
    meta = {"form": "decentralized", "actions": N_ACTIONS, "view": "ego", "ego_radius": RADIUS,
            "frontier": "true", "frontier_nfz": "true", "deterministic": "true",
            "source": "examples/cleanrl_ppo_onnx.py", "trained_on": "E1, 3 UAVs", "agent_steps": steps}
    for k, v in meta.items():
        model.metadata_props.add(key=f"uavbench.{k}", value=str(v))
    onnx.save(model, str(tmp))
    tmp.replace(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=300_000, help="agent-steps (UAV decisions) to train")
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=64, help="joint steps per env per update")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/cleanrl/policy.onnx"))
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)  # a script of its own: its process' generators are its own
    gen = torch.Generator().manual_seed(args.seed)
    envs = [parallel_env(map="E1", n_uavs=3, starts="random", **ENV_KW) for _ in range(args.envs)]
    obs = np.concatenate([np.stack(list(e.reset(seed=args.seed + i)[0].values())) for i, e in enumerate(envs)])
    agent = Agent()
    opt = torch.optim.Adam(agent.parameters(), lr=args.lr)
    per_update = args.envs * 3 * args.steps
    t0, done = time.perf_counter(), 0
    while done < args.timesteps:
        b, last, obs = collect(envs, obs, agent, args.steps, gen)
        update(agent, opt, b, advantages(b, last), gen)
        done += per_update
        if done // per_update % 10 == 0:
            print(f"{done:>9,} agent-steps  {time.perf_counter() - t0:6.1f} s  reward/step {b['rew'].mean():+.3f}")
    export(agent, args.out, done)
    print(f"wrote {args.out} ({done:,} agent-steps, {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
