"""What each study is, as data: the variants it runs beside its file and the figures it draws."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.experiment import EXPERIMENTS_DIR

MAPS_DIR = EXPERIMENTS_DIR / "maps"
#: generated maps the studies use: (file name, height, width, seed); `uavbench studies maps` rewrites them
MAPS: tuple[tuple[str, int, int, int], ...] = (
    # held out: seeds no training names (per-episode maps draw theirs from 2^31)
    ("random12x12_s1001.txt", 12, 12, 1001), ("random12x12_s1002.txt", 12, 12, 1002),
    ("random12x12_s1003.txt", 12, 12, 1003), ("random16x16_s1004.txt", 16, 16, 1004),
    # time against map size
    ("random8x8_s7.txt", 8, 8, 7), ("random12x12_s7.txt", 12, 12, 7), ("random16x16_s7.txt", 16, 16, 7),
    ("random24x24_s7.txt", 24, 24, 7), ("random32x32_s7.txt", 32, 32, 7),
)

METRIC_LABELS = {
    "coverage": "coverage %", "steps": "steps to full coverage\n(censored at the step limit)",
    "episode_return": "evaluation reward\n(episode return, all UAVs)",
    "collisions": "collisions per episode\n(obstacle + UAV, all UAVs)", "fit_s": "training time (s)",
    "decision_ms": "time per joint decision (ms)", "once_s": "planning + preparation time per plan (s)",
    "full_coverage_rate": "full-coverage episodes %",
    "curve:episode_return": "training reward\n(episode return, all UAVs)",
    "curve:coverage": "training coverage %", "curve:wall_s": "training time (s)",
}
PERCENT = {"coverage", "full_coverage_rate", "curve:coverage"}
#: a ``curve:`` metric is read from the training curve in the record (``info["curve"]``, one entry per rollout
#: in which episodes ended), binned over the training into this many equal spans of agent-steps
CURVE_BINS = 12


class StudyError(ValueError):
    """A study that cannot be run or drawn; one line."""


@dataclass(frozen=True)
class Variant:
    """A planner table of the study file run again with ``settings`` changed (``group`` names the set)."""

    group: str
    planner: str
    settings: dict[str, Any]
    label: str


@dataclass(frozen=True)
class Fig:
    """One figure: ``metric`` against ``x``, one series per ``series``, one panel per ``panels``."""

    stem: str
    paper: str
    title: str
    metric: str
    x: str
    series: str = "label"
    panels: str | None = None
    kind: str = "line"  # line (with a 95% CI band) or bar (with 95% CI error bars)
    groups: tuple[str, ...] = ()  # variant groups drawn beside the base runs
    #: the points drawn: those that match any one of these (point field -> value, all equal); () draws all
    where: tuple[dict[str, Any], ...] = ()
    claim: str = ""  # what the paper says (its figures carry no numbers)
    expect: str | None = None  # rises | falls: the paper's direction along x, for learner series
    logx: bool = False
    logy: bool = False


@dataclass(frozen=True)
class Study:
    name: str
    figures: tuple[Fig, ...]
    variants: tuple[Variant, ...] = ()
    file: str = ""  # the study file, when it is not bench/experiments/NAME.toml

    @property
    def path(self) -> Path:
        return Path(self.file) if self.file else EXPERIMENTS_DIR / f"{self.name}.toml"


def _sweep(setting: str, values: Sequence[Any]) -> tuple[Variant, ...]:
    return tuple(Variant(setting, "ppo", {setting: v}, f"{setting}={v}") for v in values)


SWEEPS: dict[str, tuple[Any, ...]] = {
    "ent_coef": (0.0, 0.003, 0.03, 0.1), "clip_range": (0.1, 0.3, 0.4),
    "learning_rate": (1e-4, 2e-4, 1e-3, 2e-3), "gamma": (0.9, 0.95, 0.999),
    "batch_size": (256, 512, 3072), "n_steps": (16, 32, 128, 256),
}
_SWEEP_FIGS = (("fig14", "ent_coef", "Fig 14", "entropy coefficient"),
               ("fig15", "clip_range", "Fig 15", "clip range"),
               ("fig16", "learning_rate", "Fig 16", "learning rate"),
               ("fig17", "gamma", "Fig 17", "discount factor"),
               ("fig18a", "batch_size", "Fig 18", "minibatch size"),
               ("fig18b", "n_steps", "Fig 18", "horizon (n_steps per copy and rollout)"))
_SWEEP_CLAIM = ("the paper shows the effect of the {what} on PPO's reward during training and states the "
                "trade-off, without numbers or a best value")

STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("study_uavs", (
        Fig("fig05_coverage_vs_uavs", "Fig 5", "Coverage against the number of UAVs (E1)", "coverage", "uavs",
            where=({"test_map": "E1"},),
            claim="efficiency rises towards 100% with more UAVs", expect="rises"),
        Fig("fig11_steps_vs_uavs", "Fig 11", "Steps against the number of UAVs", "steps", "uavs",
            panels="test_map", claim="more UAVs finish the search in fewer steps", expect="falls"),
        Fig("fig12_reward_vs_uavs", "Fig 12", "Evaluation reward against the number of UAVs (PPO)",
            "episode_return", "uavs", panels="test_map", where=({"planner": "ppo"},),
            claim="the mean reward usually rises with more UAVs", expect="rises"),
        Fig("fig13_coverage_vs_uavs_maps", "Fig 13", "Coverage against the number of UAVs on E1, E2, E3",
            "coverage", "uavs", panels="test_map",
            claim="coverage rises with the UAVs and is lower on E2 and E3 than on E1", expect="rises"),
        Fig("fig20_lstm_reward_vs_uavs", "Fig 20", "Evaluation reward of PPO + LSTM against the number of UAVs",
            "episode_return", "uavs", panels="test_map", where=({"planner": "recurrent_ppo"},),
            claim="the LSTM policy's reward against the UAVs (reward rises with more UAVs)", expect="rises"),
    )),
    Study("study_rewards", (
        Fig("fig06_collisions_vs_uavs_rewards", "Fig 6", "Collisions against the number of UAVs per reward (E1)",
            "collisions", "uavs", series="series_reward",
            where=({"learns": True}, {"reward": "T3"}),  # the random planner ignores the reward
            claim="T2 and T3 need fewer corrections (collisions) than T1: they carry a collision penalty"),
    )),
    Study("study_learning", (
        Fig("fig07_learning_curves", "Fig 7", "Learning curves on E1: training reward against agent-steps",
            "curve:episode_return", "train_steps",
            claim="A3C reaches a higher reward than PPO; PPO reaches a large reward very early", expect="rises"),
        Fig("fig07b_learning_coverage", "Fig 7", "Learning curves on E1: training coverage against agent-steps",
            "curve:coverage", "train_steps", claim="(companion of Fig 7: coverage instead of reward)",
            expect="rises"),
        Fig("fig07c_final_evaluation", "Fig 7", "After training: evaluation coverage on E1 (deterministic policy)",
            "coverage", "test_map", kind="bar", claim="(companion of Fig 7: the trained policies, evaluated)"),
    )),
    Study("study_actions", (
        Fig("fig08_actions_reward", "Fig 8", "Evaluation reward per action set (E1, 3 UAVs)", "episode_return",
            "actions", kind="bar", where=({"learns": True},),
            claim="more actions lower the mean reward; hovering (5) is penalised, so 4 actions score best"),
        Fig("fig08b_actions_coverage", "Fig 8", "Coverage per action set (E1, 3 UAVs)", "coverage", "actions",
            kind="bar", claim="(companion of Fig 8: coverage, every planner)"),
    )),
    Study("study_modes", (
        Fig("fig09_modes_reward", "Fig 9", "Centralized vs decentralized training: training reward",
            "curve:episode_return", "train_steps", groups=("mode",),
            claim="centralized training learns slower at first but ends with a good reward", expect="rises"),
        Fig("fig10_modes_time", "Fig 10", "Centralized vs decentralized training: training time",
            "curve:wall_s", "train_steps", groups=("mode",),
            claim="centralized training is slower in the short term (more data per update)"),
        Fig("fig09b_modes_evaluation", "Fig 9", "Centralized vs decentralized: evaluation coverage after training",
            "coverage", "test_map", kind="bar", groups=("mode",),
            claim="(companion of Fig 9: the trained policies, evaluated)"),
    ), variants=(Variant("mode", "ppo", {"mode": "decentralized"}, "decentralized"),)),
    Study("study_ppo_sweeps", tuple(
        Fig(f"{num}_ppo_{setting}", paper, f"PPO: evaluation reward on E1 against the {what}", "episode_return",
            f"setting:{setting}", series="base_label", groups=(setting,),
            where=({"planner": "ppo"},), logx=setting in ("learning_rate", "batch_size", "n_steps"),
            claim=_SWEEP_CLAIM.format(what=what))
        for num, setting, paper, what in _SWEEP_FIGS),
        variants=tuple(v for s, vals in SWEEPS.items() for v in _sweep(s, vals))),
    Study("study_lstm", (
        Fig("fig19_lstm_vs_cnn_steps", "Fig 19", "Coverage time: LSTM vs CNN in the actor", "steps", "test_map",
            kind="bar", claim="the LSTM shortens the coverage time on E1 and E2, not on the complex E3"),
        Fig("fig19b_lstm_vs_cnn_coverage", "Fig 19", "Coverage: LSTM vs CNN in the actor", "coverage",
            "test_map", kind="bar", claim="(companion of Fig 19: coverage)"),
    )),
    Study("study_heldout", (
        Fig("heldout_coverage", "beyond the paper", "Coverage on maps no policy trained on", "coverage",
            "test_map", kind="bar", groups=("augment",),
            claim="(not in the paper: it tests only on E2 and E3 after training on E1)"),
    ), variants=(Variant("augment", "ppo", {"episode_maps": ["random:10-24", "maze:10-24", "rooms:12-24"]},
                         "+ a new generated map every episode"),)),
    Study("study_scaling", (
        Fig("scaling_decision_time", "beyond the paper", "Time per joint decision against map size",
            "decision_ms", "map_cells", panels="uavs", logx=True, logy=True,
            claim="(not in the paper: it times 3 UAVs on the 12x12 E1 only)", expect="rises"),
        Fig("scaling_plan_time", "beyond the paper", "Planning time of the non-learners against map size",
            "once_s", "map_cells", panels="uavs", logx=True, logy=True,
            where=({"learns": False, "plans": True},),
            claim="(not in the paper: Tables 4 and 5 time 3 UAVs on E1 only)", expect="rises"),
    )),
)}
