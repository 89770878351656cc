"""The ``onnx`` planner: a policy from any framework, exported to ONNX, acting in the benchmark.

The observation contract (docs/policies.md) is read from the model itself, its first input and output and its
``metadata_props`` (keys :data:`META_PREFIX` + name), and checked against the task when the planner is built,
before any step: a mismatch is one ``ValueError`` line (exit 2 from the CLI). Two forms:

- ``decentralized``: input ``(N, C, h, w)``, one row per UAV (any N), output ``(N, A)``;
- ``centralized``: input ``(B, U, C, h, w)``, all UAVs of a copy in one call, output ``(B, U, A)``.

The input is the env's observation (channels 0 obstacles/NFZ 2/1, 1 self, 2 other UAVs, 3 covered, 4 the
frontier distance when there are 5), as float32 or uint8, channels first (``layout=NHWC`` in the metadata:
channels last). The output is one score per action in the task's action order (logits: the planner takes
the argmax, or samples, and a UAV that gives way under the joint-move rule takes its best free action by
them). Further inputs are recurrent state, one ``(N, H)`` float32 row per UAV, zeros at an episode's start,
fed back from the outputs after the first, in order. Loading an ONNX file runs no code of its author's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import EnvConfig
from envs.sim import CoverageSim, Scenario, joint_move_rule
from planners.base import Planner
from planners.sampled import SampledActing, samples_setting
from planners.settings import PlannerSettings, setting

#: the prefix of the contract's keys in an ONNX model's ``metadata_props``
META_PREFIX = "uavbench."
#: the default policy: `uavbench models export-onnx results/models/ppo_E1_3uav.zip --out` this file
SHIPPED_ONNX = Path(__file__).resolve().parents[1] / "results" / "models" / "ppo_E1_3uav.onnx"
FORMS = ("decentralized", "centralized")
DTYPES = {"tensor(float)": np.float32, "tensor(uint8)": np.uint8}
#: the acting settings a model's metadata may record; a value given explicitly wins over the model's
ACTING = ("deterministic", "temperature", "shield")


@dataclass(frozen=True)
class ONNXSettings(PlannerSettings):
    model: str = setting("", "the .onnx policy (docs/policies.md's contract); empty: the shipped PPO model's "
                             "export, results/models/ppo_E1_3uav.onnx")
    deterministic: bool = setting(True, "act by argmax (true) or by sampling softmax(scores / temperature) from the "
                                        "planner's own generator; a model's recorded value wins unless given")
    temperature: float = setting(1.0, "when sampling, the temperature (a model's recorded value wins unless "
                                      "given)", 0.0, 100.0, lo_open=True)
    shield: bool = setting(False, "act through the joint-move rule (envs.sim.shield.joint_move_rule; a UAV that "
                                  "gives way takes its best free action by the model's scores); a model's "
                                  "recorded value wins unless given")
    threads: int = setting(1, "onnxruntime intra-op threads (set explicitly; timings depend on it)", 1, 1024)
    samples: int = samples_setting()


@dataclass(frozen=True)
class Contract:
    """What an ONNX policy reads and writes (:func:`read_contract`)."""

    form: str
    dtype: Any
    channels_last: bool
    obs_shape: tuple[int, int, int]  #: (C, h, w)
    actions: int
    view: str
    ego_radius: int
    frontier: bool
    frontier_nfz: bool
    n_uavs: int | None  #: centralized: the UAVs of one call (None: any)
    state: tuple[tuple[str, int], ...]  #: recurrent state inputs: (name, hidden size)
    meta: dict[str, str]


def _meta_value(meta: dict[str, str], key: str, kind: type, where: str) -> Any:
    v = meta.get(META_PREFIX + key)
    if v is None:
        return None
    try:
        if kind is bool:
            if v not in ("true", "false"):
                raise ValueError(v)
            return v == "true"
        return kind(v)
    except ValueError:
        raise ValueError(f"{where}: metadata {META_PREFIX}{key}={v!r} is not a {kind.__name__}") from None


def _static(dims: Any, where: str, what: str) -> list[int]:
    if not all(isinstance(d, int) for d in dims):
        raise ValueError(f"{where}: {what} has a dynamic dimension other than the batch ({list(dims)}); "
                         f"the contract needs fixed sizes")
    return list(dims)


def read_contract(sess: Any, task: Scenario, where: str) -> Contract:
    """The contract of an onnxruntime session, checked against the task's scenario (map size, UAVs,
    actions); a one-line ``ValueError`` naming ``where`` on any mismatch."""
    meta = dict(sess.get_modelmeta().custom_metadata_map)
    ins, outs = sess.get_inputs(), sess.get_outputs()
    obs = ins[0]
    form = meta.get(META_PREFIX + "form") or ("centralized" if len(obs.shape) == 5 else "decentralized")
    rank = 5 if form == "centralized" else 4
    if form not in FORMS:
        raise ValueError(f"{where}: metadata {META_PREFIX}form={form!r}, expected one of {', '.join(FORMS)}")
    if len(obs.shape) != rank:
        raise ValueError(f"{where}: input {obs.name!r} has shape {obs.shape}; the {form} form reads rank {rank} "
                         f"({'(B, U, C, h, w)' if rank == 5 else '(N, C, h, w)'})")
    if obs.type not in DTYPES:
        raise ValueError(f"{where}: input {obs.name!r} is {obs.type}; the contract reads float32 or uint8")
    layout = meta.get(META_PREFIX + "layout", "NCHW")
    if layout not in ("NCHW", "NHWC"):
        raise ValueError(f"{where}: metadata {META_PREFIX}layout={layout!r}, expected NCHW or NHWC")
    dims = _static(obs.shape[-3:], where, f"input {obs.name!r}")
    c, h, w = (dims[2], dims[0], dims[1]) if layout == "NHWC" else tuple(dims)
    n_uavs = obs.shape[1] if rank == 5 and isinstance(obs.shape[1], int) else None
    out_dims = outs[0].shape
    if len(out_dims) != rank - 2:
        raise ValueError(f"{where}: output {outs[0].name!r} has shape {out_dims}; the {form} form writes "
                         f"{'(B, U, A)' if rank == 5 else '(N, A)'}")
    actions = _static(out_dims[-1:], where, f"output {outs[0].name!r}")[0]
    state = tuple((i.name, _static(i.shape[1:], where, f"state input {i.name!r}")[0]) for i in ins[1:])
    if len(outs) != 1 + len(state) or any(len(i.shape) != 2 for i in ins[1:]):
        raise ValueError(f"{where}: {len(ins) - 1} state input(s) need as many (N, H) state outputs after the "
                         f"scores, got {len(outs) - 1}")
    view = meta.get(META_PREFIX + "view") or ("full" if (h, w) == (task.H, task.W) else "ego")
    radius = _meta_value(meta, "ego_radius", int, where)
    frontier = _meta_value(meta, "frontier", bool, where)
    ct = Contract(form, DTYPES[obs.type], layout == "NHWC", (c, h, w), actions, view,
                  radius if radius is not None else (h - 1) // 2, c == 5 if frontier is None else frontier,
                  bool(_meta_value(meta, "frontier_nfz", bool, where)), n_uavs, state, meta)
    check_contract(ct, task, where)
    return ct


def check_contract(ct: Contract, task: Scenario, where: str) -> None:
    """Refuse (one line) a contract that the task cannot feed or act on."""
    cfg = task.config
    c, h, w = ct.obs_shape
    if ct.actions != cfg.actions:
        raise ValueError(f"{where}: the policy scores {ct.actions} actions, the task has {cfg.actions} "
                         f"(--actions {ct.actions if ct.actions in (4, 5, 8) else 'N'})")
    meta_actions = _meta_value(ct.meta, "actions", int, where)
    if meta_actions is not None and meta_actions != ct.actions:
        raise ValueError(f"{where}: metadata says {meta_actions} actions, the output scores {ct.actions}")
    if c != 4 + ct.frontier:
        raise ValueError(f"{where}: the policy reads {c} channels; the contract has 4, or 5 with the frontier "
                         f"channel (metadata {META_PREFIX}frontier={str(ct.frontier).lower()})")
    if ct.view == "full" and (h, w) != (task.H, task.W):
        raise ValueError(f"{where}: the policy reads {h}x{w} full-map images, the task's map is {task.H}x{task.W}")
    if ct.view not in ("ego", "full"):
        raise ValueError(f"{where}: metadata {META_PREFIX}view={ct.view!r}, expected ego or full")
    if ct.view == "ego" and not (h == w == 2 * ct.ego_radius + 1):
        side = 2 * ct.ego_radius + 1
        want = (f"an ego window of radius {ct.ego_radius} ({side}x{side})" if h == w and h % 2
                else "an ego window (a square of odd side)")
        raise ValueError(f"{where}: the policy reads {h}x{w} images: neither the map's {task.H}x{task.W} (full "
                         f"view) nor {want}")
    n_meta = _meta_value(ct.meta, "n_uavs", int, where)
    for n in (ct.n_uavs, n_meta):
        if n is not None and n != cfg.n_uavs:
            raise ValueError(f"{where}: the centralized policy acts for {n} UAVs, the task has {cfg.n_uavs} "
                             f"(--uavs {n})")


class ONNXPlanner(SampledActing, Planner):
    """Acts with an ONNX policy by onnxruntime (see the module doc and docs/policies.md)."""

    name = "onnx"
    label = "ONNX policy"
    policy = True  # trained elsewhere: Table 4 shows its decision time beside the learners'
    #: like the SB3 planners: a policy acts on what it observes (the team's belief on an unknown map)
    sensing_modes = frozenset({"known", "radius"})
    Settings = ONNXSettings
    settings: ONNXSettings

    def __init__(self, config: EnvConfig, seed: int = 0, **params: Any):
        super().__init__(config, seed, **params)
        self.path = policy_path(self.settings.model)
        self._sess: Any = None
        self.contract = read_contract(self.session, Scenario(config), str(self.path))
        ct = self.contract
        # the observation is part of the policy: the task as the policy reads it
        self.config = config.replace(view=ct.view, ego_radius=ct.ego_radius, frontier=ct.frontier,
                                     frontier_nfz=ct.frontier_nfz)
        self.scenario = Scenario(self.config)
        self.check_samples()
        recorded = {k: _meta_value(ct.meta, k, float if k == "temperature" else bool, str(self.path))
                    for k in ACTING}
        self.acting = {k: self.given[k] if k in self.given else
                       recorded[k] if recorded[k] is not None else getattr(self.settings, k) for k in ACTING}
        self.info.update(model=str(self.path), model_form=ct.form, **self.acting)
        for key in ("source", "agent_steps", "trained_on"):
            v = ct.meta.get(META_PREFIX + key)
            if v is not None:
                self.info[f"model_{key}"] = int(v) if v.isdigit() else v

    @property
    def session(self) -> Any:
        """The onnxruntime session (built on first use, again after unpickling)."""
        if self._sess is None:
            self._sess = _session(self.path, self.settings.threads)
        return self._sess

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_sess": None}  # a session does not pickle (the ray backend ships planners)

    def transfer(self, config: EnvConfig) -> ONNXPlanner:
        return type(self)(config, seed=self.seed, **self.given)  # the model's recorded acting settings stay

    def _policy_reset(self, sim: CoverageSim) -> Any:
        n = sim.B * sim.U
        return [np.zeros((n, hid), np.float32) for _, hid in self.contract.state] or None

    def _policy_act(self, sim: CoverageSim, state: Any) -> tuple[np.ndarray, Any]:
        ct = self.contract
        B, U = sim.B, sim.U
        obs = sim.observe()
        x = obs if ct.form == "centralized" else obs.reshape(B * U, *obs.shape[2:])
        if ct.channels_last:
            x = np.moveaxis(x, -3, -1)
        feeds = {self.session.get_inputs()[0].name: np.ascontiguousarray(x, ct.dtype)}
        if ct.state:
            state = state if state is not None else self._policy_reset(sim)
            feeds.update({name: s for (name, _), s in zip(ct.state, state, strict=True)})
        out = self.session.run(None, feeds)
        lg = np.asarray(out[0]).reshape(B * U, -1)
        if ct.state:
            state = list(out[1:])
        if not self.acting["deterministic"]:  # Gumbel-max sampling from the planner's own generator
            temp = float(self.acting["temperature"])
            if temp != 1.0:
                lg = lg / temp
            lg = lg + self.rng.gumbel(size=lg.shape)
        actions = lg.argmax(1).reshape(B, U)
        if self.acting["shield"]:
            actions = joint_move_rule(sim.sc, sim.pos, actions, preference=lg.reshape(B, U, -1))
        return actions, state


def policy_path(model: str) -> Path:
    """The file a ``model`` setting names (empty: :data:`SHIPPED_ONNX`); on a worker, the copy its task carried."""
    from planners.rl.paths import pretrained_path

    return pretrained_path(model) if model else SHIPPED_ONNX


def _session(path: Path, threads: int) -> Any:
    """An onnxruntime CPU session of ``path``; a one-line ``ValueError`` for a missing or unreadable file."""
    import onnxruntime as ort

    if not path.is_file():
        raise ValueError(f"{path}: no such ONNX model" + (" (make it: uavbench models export-onnx "
                                                          "results/models/ppo_E1_3uav.zip --out "
                                                          f"{path})" if path == SHIPPED_ONNX else ""))
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own types (InvalidProtobuf, Fail, ...)
        line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path}: not a readable ONNX model ({line[:200]})") from None
