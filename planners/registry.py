"""The planner registry: every planner by name, as a ``"module:Class"`` entry resolved on first use, so that
``import planners`` stays cheap (torch, SB3, pymoo and DEAP are imported only by the planners that use them).

Adding a planner: write one module with a :class:`~planners.base.Planner` subclass, add one line to
:data:`REGISTRY`. The tests parametrize over :data:`PLANNERS`, so it is tested at once. A planner of another
package joins by entry point instead (:mod:`planners.plugins`): :data:`PLANNERS` lists it after the built-ins.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:  # the planner classes import this module (base.py names the online forms it lists)
    from planners.base import Planner
    from planners.plugins import Plugin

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
    """``PLANNERS[name]`` -> planner class, importing its module on first access: the built-in ``entries``,
    then the plug-ins other packages declare by entry point (:mod:`planners.plugins`, read on first need)."""

    def __init__(self, entries: dict[str, str]):
        self._entries = entries
        self._cache: dict[str, type[Planner]] = {}

    def __getitem__(self, name: str) -> type[Planner]:
        if name not in self._cache:
            if name in self._entries:
                module, cls = self._entries[name].split(":")
                self._cache[name] = getattr(importlib.import_module(module), cls)
            else:
                self._cache[name] = self._plugin(name)
        return self._cache[name]

    def _plugin(self, name: str) -> type[Planner]:
        from planners import plugins

        why = plugins.refusal(name, self._entries)
        if why is not None:
            raise plugins.PluginError(why)
        found = plugins.plugins(self._entries).get(name)
        if found is None:
            raise KeyError(f"unknown planner {name!r} (known: {', '.join(self)})")
        # by name, as the built-ins' modules are: the planner modules import this registry
        return cast("type[Planner]", plugins.load(found, importlib.import_module("planners.base").Planner))

    def __contains__(self, name: object) -> bool:
        if name in self._entries:
            return True
        from planners import plugins

        return isinstance(name, str) and (name in plugins.plugins(self._entries)
                                          or plugins.refusal(name, self._entries) is not None)

    def __iter__(self) -> Iterator[str]:
        from planners import plugins

        yield from self._entries
        yield from sorted(plugins.plugins(self._entries))

    def plugins(self) -> dict[str, Plugin]:
        """The plug-in planners by name (:mod:`planners.plugins`), without loading them."""
        from planners import plugins

        return plugins.plugins(self._entries)

    def plugin_problems(self) -> list[str]:
        """One line per declared plug-in left out (a built-in's name) or refused (declared twice)."""
        from planners import plugins

        return plugins.problems(self._entries)

    def __len__(self) -> int:
        return sum(1 for _ in self)


PLANNERS = _Registry(REGISTRY)


def make_planner(name: str, config, seed: int = 0, **params) -> Planner:  # type: ignore[no-untyped-def]
    """Build the planner registered as ``name`` for the task ``config``."""
    return PLANNERS[name](config, seed=seed, **params)
