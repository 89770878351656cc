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
import numbers
import re
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

REWARD_KINDS = ("T1", "T2", "T3", "shaped")
ACTION_SETS = (4, 5, 8)
VIEWS = ("full", "ego")
START_RULES = ("map", "random", "mixed")
FRONTIER_CAP = 63
"""The largest value of the ``frontier`` channel (distances at or beyond it, and unreachable cells)."""
I_MAX_LIMIT = 100_000
"""The largest step limit of an episode (a 64x64 map with one UAV needs about 12,000 steps)."""
MAX_UAVS = 128
"""The largest team (``n_uavs``, ``--uavs``, ``starts:N:MAP``, a Moving AI map's ``n_starts``)."""
SENSING_MAX = 64
"""The largest sensor radius (``sensing``): a (2r+1) x (2r+1) window round each UAV."""
UNKNOWN = 3
"""Channel 0's value for a cell the team has not seen yet (``sensing`` = a radius)."""


def parse_sensing(value: Any) -> str | int:
    """``known`` or a sensor radius ``1..SENSING_MAX`` (an int, or its digits as a string, as the CLI gives
    it); ``ValueError`` with one line otherwise (``0``, ``-1``, ``far``, ``2.5``, ``true``)."""
    if value == "known" and isinstance(value, str):
        return "known"
    r = value
    if isinstance(value, str) and re.fullmatch(r"[+-]?\d{1,6}", value.strip()):
        r = int(value)
    if _is_int(r) and 1 <= r <= SENSING_MAX:
        return int(r)
    raise ValueError(f"sensing must be 'known' or a sensor radius 1..{SENSING_MAX}, got {value!r}")


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _check_finite(obj: Any, what: str) -> None:
    """Every field of a constants dataclass must be a finite real number (NaN would poison every return)."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if f.name == "kind":
            continue
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ValueError(f"{what}.{f.name} must be a number, got {type(v).__name__} {v!r}")
        if not math.isfinite(v):
            raise ValueError(f"{what}.{f.name} must be a finite number, got {v!r}")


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
        _check_finite(self, "reward")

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

    def __post_init__(self) -> None:
        _check_finite(self, "energy")
        for f in fields(self):
            if getattr(self, f.name) < 0:
                raise ValueError(f"energy.{f.name} must be >= 0, got {getattr(self, f.name)!r}")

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
    frontier_nfz: bool = False
    """With ``frontier``: the distances may pass through no-fly cells, which a UAV can fly at a penalty
    (without it, a region reached only across a no-fly cell reads the cap everywhere, and a policy that
    follows the channel never goes there)."""
    starts: str = "map"
    """``map``: the map's S cells (seeded random cells when it has none); ``random``: seeded random
    distinct coverable cells every episode (augmentation for training); ``mixed``: each episode one or the
    other, with even odds (training that also sees the UAVs packed on the map's start cells)."""
    sensing: str | int = "known"
    """``known``: every planner and observation sees the whole map (the paper's task). A radius ``r`` (1 to
    ``SENSING_MAX``): the map is unknown at the start; each step the (2r+1) x (2r+1) cells round every UAV
    (Chebyshev) are revealed to the team's shared belief, and observations show the belief (channel 0:
    ``UNKNOWN`` = 3 for a cell not seen yet). Obstacles and no-fly cells are learned only when revealed; the
    camera footprint, the metrics and the lower bound stay those of the true map."""

    def __post_init__(self) -> None:
        # types first: a TOML file or a model record can hold anything (2.5, "3", nan, true)
        if not isinstance(self.map, str) or not self.map:
            raise ValueError(f"map must be a map name or path, got {self.map!r}")
        if not _is_int(self.actions) or self.actions not in ACTION_SETS:
            raise ValueError(f"actions must be one of 4, 5, 8, got {self.actions!r}")
        if not _is_int(self.n_uavs) or not 1 <= self.n_uavs <= MAX_UAVS:
            raise ValueError(f"n_uavs must be an integer in 1..{MAX_UAVS}, got {self.n_uavs!r}")
        if self.view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {self.view!r}")
        if self.starts not in START_RULES:
            raise ValueError(f"starts must be one of {', '.join(START_RULES)}, got {self.starts!r}")
        if not isinstance(self.footprint, tuple | list) or len(self.footprint) != 2 \
                or not all(_is_int(v) for v in self.footprint):
            raise ValueError(f"footprint must be two integers (rows, cols), got {self.footprint!r}")
        fh, fw = self.footprint
        if not (1 <= fh <= 64 and 1 <= fw <= 64):
            raise ValueError(f"footprint sides must be in 1..64, got {tuple(self.footprint)}")
        if self.i_max is not None and (not _is_int(self.i_max) or not 1 <= self.i_max <= I_MAX_LIMIT):
            raise ValueError(f"i_max must be an integer in 1..{I_MAX_LIMIT:,}, got {self.i_max!r}")
        if not _is_int(self.ego_radius) or not 1 <= self.ego_radius <= 64:
            raise ValueError(f"ego_radius must be an integer in 1..64, got {self.ego_radius!r}")
        if not isinstance(self.frontier, bool):
            raise ValueError(f"frontier must be true or false, got {self.frontier!r}")
        if not isinstance(self.frontier_nfz, bool):
            raise ValueError(f"frontier_nfz must be true or false, got {self.frontier_nfz!r}")
        object.__setattr__(self, "sensing", parse_sensing(self.sensing))
        for name, cls in (("reward", RewardConfig), ("energy", EnergyConfig)):
            v = getattr(self, name)
            if isinstance(v, dict):  # allow EnvConfig(reward={"kind": "T1"}) from TOML
                try:
                    v = cls(**v)
                except TypeError as exc:
                    known = ", ".join(f.name for f in fields(cls))
                    why = re.sub(r"^\S*__init__\(\) ", "", str(exc))
                    raise ValueError(f"{name}: {why} (known: {known})") from None
                object.__setattr__(self, name, v)
            elif not isinstance(v, cls):
                raise ValueError(f"{name} must be a table of {cls.__name__} fields, got {type(v).__name__} {v!r}")
        object.__setattr__(self, "footprint", (int(fh), int(fw)))

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (``reward="T1"`` is shorthand for the reward kind)."""
        if isinstance(changes.get("reward"), str):
            changes["reward"] = replace(self.reward, kind=changes["reward"])
        return replace(self, **changes)

    @property
    def sensed(self) -> bool:
        """True when the map is unknown (``sensing`` is a radius)."""
        return self.sensing != "known"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["footprint"] = list(self.footprint)
        if not self.sensed:  # records and model files of known-map tasks stay what they were
            del d["sensing"]
        return d
