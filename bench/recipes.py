"""Training recipes as files: one TOML per shipped model, one command each (``uavbench train --recipe
NAME``), as rl-baselines3-zoo keeps its hyper-parameters in files per algorithm and env.

A recipe names the planner, the task it trains on, the agent-step budget (and an optional wall-clock cap),
the planner settings and the validation set that picks the checkpoint::

    description = "PPO, masked moves, frontier channel, a new generated map every episode"
    planner = "ppo"
    map = "E1"           # the task map (uavs, actions, reward, mode, seed, threads: optional)
    timesteps = 3_000_000
    max_minutes = 60     # optional
    [settings]           # planner settings, as --set takes them
    mask = true
    [validation]         # optional: OUT/best.zip is the best checkpoint on these maps (never E2/E3)
    maps = ["maze:16:16:9001-9003", "random:16:16:9001-9003"]
    uavs = [3]
    episodes = 2
    every = 250_000

Built-in recipes live in ``bench/recipes/``; ``uavbench recipes`` lists them. A bad recipe is one line
(file, key, reason) and exit code 2.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.validation import ValidationSet

RECIPE_DIR = Path(__file__).resolve().parent / "recipes"
MAX_RECIPE_BYTES = 1 << 20

#: top-level keys and their types
KEYS: dict[str, type | tuple[type, ...]] = {
    "description": str, "planner": str, "map": str, "uavs": int, "actions": int, "reward": str, "mode": str,
    "seed": int, "timesteps": int, "max_minutes": (int, float), "threads": int, "settings": dict,
    "validation": dict, "sensing": (str, int),
}
VALIDATION_KEYS: dict[str, type | tuple[type, ...]] = {"maps": list, "uavs": list, "episodes": int, "every": int,
                                                       "seed": int, "final_episodes": int}


class RecipeError(ValueError):
    """A recipe that cannot be used (one line: file, key, reason)."""


@dataclass(frozen=True)
class Recipe:
    name: str
    path: Path
    planner: str
    timesteps: int
    map: str = "E1"
    uavs: int = 3
    actions: int = 4
    reward: str | None = None
    mode: str = "centralized"
    sensing: str | int | None = None
    seed: int = 0
    max_minutes: float | None = None
    threads: int = 1
    description: str = ""
    settings: dict[str, Any] = field(default_factory=dict)
    validation: ValidationSet | None = None
    text: str = ""


def recipe_path(ref: str | Path) -> Path:
    """A built-in recipe's file by name (``ppo_zoo``), else ``ref`` as a path."""
    ref = str(ref)
    builtin = RECIPE_DIR / f"{ref}.toml"
    if "/" not in ref and not ref.endswith(".toml") and builtin.exists():
        return builtin
    return Path(ref)


def list_recipes() -> list[str]:
    return sorted(p.stem for p in RECIPE_DIR.glob("*.toml"))


def _typed(src: Path, table: dict[str, Any], keys: dict[str, Any], where: str = "") -> None:
    for key, value in table.items():
        if key not in keys:
            raise RecipeError(f"{src}: {where}{key}: unknown key (known: {', '.join(sorted(keys))})")
        want = keys[key]
        if isinstance(value, bool) or not isinstance(value, want):
            names = "/".join(t.__name__ for t in (want if isinstance(want, tuple) else (want,)))
            raise RecipeError(f"{src}: {where}{key}: expected {names}, got {value!r}")


def load_recipe(ref: str | Path) -> Recipe:
    """Read and check a recipe (built-in name or path)."""
    src = recipe_path(ref)
    if not src.exists():
        known = ", ".join(list_recipes()) or "none"
        raise RecipeError(f"{ref}: no such recipe file or built-in recipe (built-in: {known})")
    if not src.is_file():
        raise RecipeError(f"{src}: not a regular file")
    with open(src, "rb") as fh:
        raw = fh.read(MAX_RECIPE_BYTES + 1)
    if len(raw) > MAX_RECIPE_BYTES:
        raise RecipeError(f"{src}: larger than {MAX_RECIPE_BYTES} bytes, not a recipe")
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise RecipeError(f"{src}: not valid TOML ({exc})") from None
    _typed(src, data, KEYS)
    for key in ("planner", "timesteps"):
        if key not in data:
            raise RecipeError(f"{src}: {key}: missing (a recipe names its planner and its agent-step budget)")
    if data["timesteps"] < 0 or (data["timesteps"] == 0 and not dict(data.get("settings", {})).get("demonstrations")):
        raise RecipeError(f"{src}: timesteps: must be >= 1 (0 only with demonstrations), got {data['timesteps']}")
    if "sensing" in data:
        from envs.config import parse_sensing

        try:
            data["sensing"] = parse_sensing(data["sensing"])
        except ValueError as exc:
            raise RecipeError(f"{src}: sensing: {exc}") from None
    mm = data.get("max_minutes")
    if mm is not None and not 0 < mm < 1e6:
        raise RecipeError(f"{src}: max_minutes: must be > 0, got {mm}")
    val = None
    if "validation" in data:
        v = data.pop("validation")
        _typed(src, v, VALIDATION_KEYS, "validation.")
        from planners.rl.train_env import expand_train_maps

        try:
            maps = tuple(expand_train_maps([str(m) for m in v.get("maps", [])]))
            val = ValidationSet(maps=maps, uavs=tuple(int(u) for u in v.get("uavs", [3])),
                                episodes=int(v.get("episodes", 2)), every=int(v.get("every", 250_000)),
                                seed=int(v.get("seed", 0)), final_episodes=int(v.get("final_episodes", 0)))
        except ValueError as exc:
            raise RecipeError(f"{src}: validation: {exc}") from None
    return Recipe(name=src.stem, path=src, validation=val, text=text, **data)


def check_recipe(recipe: Recipe) -> None:
    """Build the recipe's planner once (settings and task checked) without training it."""
    from envs.config import EnvConfig
    from planners.rl.sb3_planners import make_rl_planner

    try:
        cfg = EnvConfig(map=recipe.map, n_uavs=recipe.uavs, actions=recipe.actions)
        if recipe.reward:
            cfg = cfg.replace(reward=recipe.reward)
        make_rl_planner(recipe.planner, cfg, seed=recipe.seed, **{**recipe.settings, "mode": recipe.mode})
    except ValueError as exc:
        raise RecipeError(f"{recipe.path}: {exc}") from None
