"""A trained SB3 model (``ppo``, ``a2c``, ``pg``, ``recurrent_ppo``) written as an ONNX policy that the ``onnx``
planner acts with (:mod:`planners.onnx_policy`; the contract: docs/policies.md).

The graph is the actor as the SB3 planner runs it: the CNN, the policy net and the action net, plus what the
masked policies add to the logits (the invalid-move mask, the destination scores, the frontier-step bias), so
the ONNX logits are the SB3 planner's to float32 rounding. A recurrent policy's actor LSTM state is two extra
inputs and outputs (``h``, ``c``: one (N, hidden) row per UAV). A decentralized model (one actor per UAV) is
written in the centralized form: all UAVs of a copy in one call, each row through its own UAV's actor. The task
and the acting settings the model was trained and stored with go into ``metadata_props``
(:data:`planners.onnx_policy.META_PREFIX`), so that the planner checks the task and acts as the SB3 planner did.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
import torch.nn as nn

from planners.onnx_policy import META_PREFIX
from planners.rl.masking import MaskedPolicyMixin
from planners.rl.networks import policy_logits

#: the ONNX opset written (onnxruntime 1.30 runs up to 23; 17 has every operator the actors use)
OPSET = 17


class _Actor(nn.Module):
    """Feed-forward actor: (N, C, h, w) float32 -> (N, A) logits (masked as the policy masks them)."""

    def __init__(self, policy: Any):
        super().__init__()
        self.policy = policy

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return policy_logits(self.policy, obs)


class _RecurrentActor(nn.Module):
    """Recurrent actor: (obs, h, c) -> (logits, h', c'), one step of sb3-contrib's actor LSTM per row."""

    def __init__(self, policy: Any):
        super().__init__()
        self.policy = policy

    def forward(self, obs: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, ...]:
        pol = self.policy
        fe = pol.features_extractor if pol.share_features_extractor else pol.pi_features_extractor
        out, (h2, c2) = pol.lstm_actor(fe(obs).unsqueeze(0), (h.unsqueeze(0), c.unsqueeze(0)))
        logits = pol.action_net(pol.mlp_extractor.forward_actor(out.squeeze(0)))
        if isinstance(pol, MaskedPolicyMixin):
            logits = logits + pol.move_bias(obs)
        return logits, h2.squeeze(0), c2.squeeze(0)


class _CentralizedActor(nn.Module):
    """One actor per UAV: (B, U, C, h, w) -> (B, U, A), row u of each copy through UAV u's actor."""

    def __init__(self, policy: Any, n_uavs: int):
        super().__init__()
        self.agents = nn.ModuleList(policy.policies)
        self.n_uavs = n_uavs

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([policy_logits(cast(Any, a), obs[:, u]) for u, a in enumerate(self.agents)], 1)


def _load(path: str | Path) -> Any:
    """The SB3 planner of the model file, the model loaded, on the task it was trained on."""
    from envs.config import EnvConfig
    from planners import PLANNERS
    from planners.rl import persistence
    from planners.rl.sb3_planners import SB3Planner

    meta = persistence.read_meta(path)
    cls = PLANNERS[meta["planner"]] if meta["planner"] in PLANNERS else None
    if not (isinstance(cls, type) and issubclass(cls, SB3Planner)):
        raise ValueError(f"{path}: planner {meta['planner']!r} is not an SB3 learner (ppo, a2c, pg, recurrent_ppo)")
    cfg = dict(meta["config"])
    cfg["footprint"] = tuple(cfg.get("footprint", (1, 1)))
    planner = cls(EnvConfig(**cfg))
    planner.load(path)
    return planner


def metadata(planner: Any, form: str) -> dict[str, str]:
    """The ``metadata_props`` of an exported planner: the observation it reads, the form, how it acts."""
    s, cfg = planner.settings, planner.config
    props = {"form": form, "actions": cfg.actions, "view": cfg.view, "ego_radius": cfg.ego_radius,
             "frontier": cfg.frontier, "frontier_nfz": cfg.frontier_nfz, "output": "logits",
             "deterministic": s.deterministic, "temperature": s.temperature, "shield": s.shield,
             "source": planner.name, "trained_on": f"{planner.trained_on.get('map')}, "
                                                   f"{planner.trained_on.get('n_uavs')} UAVs",
             "agent_steps": planner.num_timesteps}
    if form == "centralized":
        props["n_uavs"] = cfg.n_uavs
    return {META_PREFIX + k: (str(v).lower() if isinstance(v, bool) else str(v)) for k, v in props.items()}


def _module_and_inputs(planner: Any) -> tuple[nn.Module, tuple[torch.Tensor, ...], list[str], list[str], str]:
    """The module to trace, example inputs, input and output names, and the form."""
    pol = planner.model.policy
    c, h, w = planner.scenario.observation_shape()
    n = planner.config.n_uavs
    obs = torch.zeros(n, c, h, w)
    if planner.decentralized:
        return _CentralizedActor(pol, n), (obs[None],), ["obs"], ["logits"], "centralized"
    if planner.recurrent:
        hid = pol.lstm_actor.hidden_size
        z = torch.zeros(n, hid)
        return _RecurrentActor(pol), (obs, z, z.clone()), ["obs", "h", "c"], ["logits", "h_out", "c_out"], \
            "decentralized"
    return _Actor(pol), (obs,), ["obs"], ["logits"], "decentralized"


def export_onnx(model_path: str | Path, out: str | Path) -> dict[str, Any]:
    """Write the model file ``model_path`` as an ONNX policy at ``out`` (atomically); checked against the
    torch actor on observations of the training task before it is written. Returns what was written."""
    import onnx

    from planners.atomic import atomic_write

    planner = _load(model_path)
    module, inputs, in_names, out_names, form = _module_and_inputs(planner)
    module.eval()
    axes = {k: {0: "batch"} for k in (*in_names, *out_names)}
    buf = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's notes on constants (the mask's fixed move offsets)
        torch.onnx.export(module, inputs, cast(Any, buf), input_names=in_names, output_names=out_names,
                          dynamic_axes=axes, opset_version=OPSET, dynamo=False)
    proto = onnx.load_from_string(buf.getvalue())
    for k, v in metadata(planner, form).items():
        proto.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(proto)
    data = proto.SerializeToString()
    err = _check_against_torch(planner, module, data, in_names, form)
    atomic_write(out, lambda fh: fh.write(data), binary=True)
    return {"out": str(out), "planner": planner.name, "form": form, "inputs": in_names, "outputs": out_names,
            "max_logit_diff": err, "bytes": len(data)}


def _check_against_torch(planner: Any, module: nn.Module, data: bytes, in_names: list[str], form: str) -> float:
    """The largest |ONNX - torch| logit over a few observed steps of the training task (a blocked move's
    -1e8 excluded); a ``ValueError`` when the two disagree on any action's order beyond rounding."""
    import onnxruntime as ort

    from envs.sim import CoverageSim

    sess = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    sim = CoverageSim(planner.scenario, 2, seed=0)
    sim.reset(seed=0)
    rng = np.random.default_rng(0)
    state = None
    worst = 0.0
    for _ in range(8):
        obs = sim.observe().astype(np.float32)
        B, U = obs.shape[:2]
        x = obs if form == "centralized" else obs.reshape(B * U, *obs.shape[2:])
        feeds = {in_names[0]: x}
        if len(in_names) == 3:
            if state is None:
                hid = int(sess.get_inputs()[1].shape[1])
                state = (np.zeros((B * U, hid), np.float32), np.zeros((B * U, hid), np.float32))
            feeds.update({in_names[1]: state[0], in_names[2]: state[1]})
        got = sess.run(None, feeds)
        with torch.no_grad():
            want = module(*(torch.from_numpy(v) for v in feeds.values()))
        want = [want] if isinstance(want, torch.Tensor) else list(want)
        for g, t in zip(got, want, strict=True):
            tv = t.numpy()
            ok = np.abs(tv) < 1e7
            worst = max(worst, float(np.abs(g - tv)[ok].max(initial=0.0)))
        if len(got) == 3:
            state = (got[1], got[2])
        sim.step(rng.integers(0, planner.config.actions, (B, U)))
    if worst > 1e-3:
        raise ValueError(f"ONNX export of {planner.name!r}: logits differ from the torch actor's by {worst:.3g}")
    return worst
