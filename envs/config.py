"""Configuration of the coverage task: actions, rewards, energy model, observation view.

Every constant of the paper's reward terms (section 3.7) is a field here. The reward *kinds*:

================ ============================================================================
``T1``           R_Energy1 + R1 + R_cov + R_mov + R_NFZ + R_cla (paper eq. 9)
``T2``           R_Energy1 + R2 + R_cov + R_mov + R_NFZ + R_cla (paper eq. 10)
``T3``           R_Energy2 + R1 + R_cov + R_mov + R_NFZ + R_cla (paper eq. 11)
``shaped``       T3 plus ``new_cell`` for every cell a UAV newly covers (the default)
================ ============================================================================

The paper's terms alone are almost all penalties: nothing in them rewards covering a *new* cell before
the terminal bonus, so a policy gets next to no signal about coverage until an episode ends (and with
T1/T2 the +3/+5 straight-line bonus dominates, which teaches flying straight into walls). ``shaped`` adds
the one missing dense term; it is what the RL planners train on unless told otherwise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

REWARD_KINDS = ("T1", "T2", "T3", "shaped")
ACTION_SETS = (4, 5, 8)
VIEWS = ("full", "ego")
START_RULES = ("map", "random", "mixed")
FRONTIER_CAP = 63
"""The largest value of the ``frontier`` channel (distances at or beyond it, and unreachable cells)."""


@dataclass(frozen=True)
class RewardConfig:
    """Constants of the reward terms (per UAV, per step unless stated)."""

    kind: str = "shaped"
    """One of ``T1``, ``T2``, ``T3``, ``shaped`` (which terms are summed, see module doc)."""
    move: float = -0.1
    """R_mov: every step a UAV moves or tries to move."""
    hover: float = -0.3
    """R_mov for the hover action (5-action set): staying put is penalised more than moving."""
    obstacle: float = -2.0
    """R_cla: per collision with an obstacle or the map border (paper: -2)."""
    uav: float = -5.0
    """R_cla: per collision with another UAV (paper: -5)."""
    revisit: float = -0.5
    """R_cov: per step that ends on a cell already covered."""
    nfz: float = -3.0
    """R_NFZ: per entry into a no-fly zone."""
    straight2: float = 3.0
    """R_Energy1: second consecutive move in one direction (paper: +3)."""
    straight3: float = 5.0
    """R_Energy1: third and later consecutive move in one direction (paper: +5)."""
    reversal: float = -5.0
    """R_Energy2: a move opposite to the previous one (paper: -5)."""
    terminal: float = 10.0
    """F in R1 = F*(C_cov*i_max)/(C_total*i_mission) and R2 = F, paid to every UAV at episode end."""
    new_cell: float = 1.0
    """Shaped term: per cell a UAV newly covers (used by ``shaped`` only)."""

    def __post_init__(self) -> None:
        if self.kind not in REWARD_KINDS:
            raise ValueError(f"reward kind {self.kind!r} not one of {', '.join(REWARD_KINDS)}")

    @property
    def uses_energy1(self) -> bool:
        return self.kind in ("T1", "T2")

    @property
    def uses_energy2(self) -> bool:
        return self.kind in ("T3", "shaped")

    @property
    def terminal_r2(self) -> bool:
        return self.kind == "T2"

    @property
    def new_cell_weight(self) -> float:
        return self.new_cell if self.kind == "shaped" else 0.0


@dataclass(frozen=True)
class EnergyConfig:
    """Energy per step (arbitrary units). A turn is charged on the move that makes it; turns are in
    45-degree steps, so with 4 actions only 0, 90 and 180 degrees occur."""

    move: float = 1.0
    """A straight move to a side neighbour."""
    diagonal: float = math.sqrt(2.0)
    """A straight move to a diagonal neighbour (8-action set)."""
    turn90: float = 0.5
    """Extra for a 90-degree turn (45 degrees costs half of it)."""
    reversal: float = 1.0
    """Extra for a 180-degree reversal (135 degrees costs the mean of ``turn90`` and this)."""
    hover: float = 0.2
    """A step without moving: hover, a blocked move, a UAV collision or an idle (finished) UAV."""

    def turn_costs(self) -> tuple[float, float, float, float, float]:
        """Extra energy for a turn of 0, 45, 90, 135, 180 degrees."""
        return (0.0, self.turn90 / 2, self.turn90, (self.turn90 + self.reversal) / 2, self.reversal)


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines one coverage task. Literal values only, so it round-trips through TOML."""

    map: str = "E1"
    """Built-in map name (``E1``) or path to a map file."""
    n_uavs: int = 3
    """Number of UAVs (the paper: 3 to 8)."""
    actions: int = 4
    """Action set: 4 (N/E/S/W), 5 (+hover) or 8 (+diagonals)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    footprint: tuple[int, int] = (1, 1)
    """Camera footprint (rows, cols) centred on the UAV (even sides extend towards the top-left)."""
    i_max: int | None = None
    """Step limit of an episode; None: ``max(3*ceil(n_coverable/n_uavs), 2*(H+W))``."""
    view: str = "full"
    """Observation: ``full`` (the paper's 4 x H x W image) or ``ego`` (a window centred on the UAV)."""
    ego_radius: int = 7
    """Half side of the ``ego`` window: (2r+1) x (2r+1) cells, off-map cells shown as obstacles."""
    frontier: bool = False
    """Observation: add a fifth channel, each cell's distance in moves (through coverable cells, with this
    action set) to the nearest uncovered coverable cell, capped at ``FRONTIER_CAP`` (obstacles, no-fly and
    off-map cells read the cap). Not in the paper: it is a function of channels 0 and 3, a geodesic distance
    that a small CNN does not learn to compute on maze-like maps (docs/rl.md)."""
    starts: str = "map"
    """``map``: the map's S cells (seeded random cells when it has none); ``random``: seeded random
    distinct coverable cells every episode (augmentation for training); ``mixed``: each episode one or the
    other, with even odds (training that also sees the UAVs packed on the map's start cells)."""

    def __post_init__(self) -> None:
        if self.actions not in ACTION_SETS:
            raise ValueError(f"actions must be one of 4, 5, 8, got {self.actions}")
        if not 1 <= self.n_uavs <= 64:
            raise ValueError(f"n_uavs must be in 1..64, got {self.n_uavs}")
        if self.view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {self.view!r}")
        if self.starts not in START_RULES:
            raise ValueError(f"starts must be one of {', '.join(START_RULES)}, got {self.starts!r}")
        fh, fw = self.footprint
        if fh < 1 or fw < 1:
            raise ValueError(f"footprint sides must be >= 1, got {self.footprint}")
        if self.i_max is not None and self.i_max < 1:
            raise ValueError(f"i_max must be >= 1, got {self.i_max}")
        if self.ego_radius < 1:
            raise ValueError(f"ego_radius must be >= 1, got {self.ego_radius}")
        if isinstance(self.reward, dict):  # allow EnvConfig(reward={"kind": "T1"}) from TOML
            object.__setattr__(self, "reward", RewardConfig(**self.reward))
        if isinstance(self.energy, dict):
            object.__setattr__(self, "energy", EnergyConfig(**self.energy))
        object.__setattr__(self, "footprint", (int(fh), int(fw)))

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (``reward="T1"`` is shorthand for the reward kind)."""
        if isinstance(changes.get("reward"), str):
            changes["reward"] = replace(self.reward, kind=changes["reward"])
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["footprint"] = list(self.footprint)
        return d
