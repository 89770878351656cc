"""The planner registry: every planner by name, as a ``"module:Class"`` entry resolved on first use, so that
``import planners`` stays cheap (torch, SB3, pymoo and DEAP are imported only by the planners that use them).

Adding a planner: write one module with a :class:`~planners.base.Planner` subclass, add one line to
:data:`REGISTRY`. The tests parametrize over :data:`PLANNERS`, so it is tested at once.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the planner classes import this module (base.py names the online forms it lists)
    from planners.base import Planner

REGISTRY: dict[str, str] = {
    "random": "planners.reference:RandomPlanner",
    "greedy": "planners.frontier:BeliefGreedyPlanner",
    "frontier": "planners.frontier:FrontierPlanner",
    "ga_online": "planners.online:GAOnlinePlanner",
    "moead_online": "planners.online:MOEADOnlinePlanner",
    "boustrophedon_online": "planners.online:BoustrophedonOnlinePlanner",
    "ga": "planners.ga:GAPlanner",
    "moead": "planners.moead:MOEADPlanner",
    "boustrophedon": "planners.classical:BoustrophedonPlanner",
    "darp": "planners.darp:DARPPlanner",
    "ppo": "planners.rl.sb3_planners:PPOPlanner",
    "a2c": "planners.rl.sb3_planners:A2CPlanner",
    "recurrent_ppo": "planners.rl.sb3_planners:RecurrentPPOPlanner",
    "pg": "planners.rl.sb3_planners:PGPlanner",
    "onnx": "planners.onnx_policy:ONNXPlanner",
}


class _Registry(Mapping[str, "type[Planner]"]):
    """``PLANNERS[name]`` -> planner class, importing its module on first access."""

    def __init__(self, entries: dict[str, str]):
        self._entries = entries
        self._cache: dict[str, type[Planner]] = {}

    def __getitem__(self, name: str) -> type[Planner]:
        if name not in self._entries:
            raise KeyError(f"unknown planner {name!r} (known: {', '.join(self._entries)})")
        if name not in self._cache:
            module, cls = self._entries[name].split(":")
            self._cache[name] = getattr(importlib.import_module(module), cls)
        return self._cache[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)


PLANNERS: Mapping[str, type[Planner]] = _Registry(REGISTRY)


def make_planner(name: str, config, seed: int = 0, **params) -> Planner:  # type: ignore[no-untyped-def]
    """Build the planner registered as ``name`` for the task ``config``."""
    return PLANNERS[name](config, seed=seed, **params)
