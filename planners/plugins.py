"""Planners from other packages, by entry point (as Gymnasium finds environments and pytest its plug-ins).

A package declares its planners in its ``pyproject.toml``::

    [project.entry-points."uavbench.planners"]
    nearest = "uavbench_nearest:NearestPlanner"

and, once installed, ``nearest`` is a planner like the built-in ones (:data:`planners.PLANNERS`). The entry
points are read on the first lookup of a name that is not built in, or the first listing of every name
(never by ``import planners``); a plug-in's module is imported when that planner is first used.

A broken plug-in never hides the built-ins: one that cannot be imported, is not a
:class:`~planners.base.Planner` subclass, names itself otherwise, or is declared by two distributions raises
:class:`PluginError` (one line naming its distribution) when it is used; one whose name is a built-in
planner's is ignored (the built-in keeps its name) and reported by :func:`problems`.

Workers of a run (spawned processes, Ray tasks) receive the :class:`Plugin` with their group and
:func:`adopt` it, so a plug-in found on this process's path resolves there too.
"""

from __future__ import annotations

import functools
import importlib
import sys
from collections.abc import Collection
from dataclasses import dataclass
from importlib import metadata

GROUP = "uavbench.planners"


class PluginError(ValueError):
    """A plug-in planner that cannot be used: one line naming its distribution (exit code 2 in the CLI)."""


@dataclass(frozen=True)
class Plugin:
    """One ``uavbench.planners`` entry point: the planner's name, its ``module:Class``, the distribution that
    declares it and the path entry that holds that distribution (what a worker puts on its ``sys.path``)."""

    name: str
    value: str
    dist: str
    version: str
    path: str | None = None

    def where(self) -> str:
        """``plug-in 'nearest' (distribution uavbench-nearest 0.1.0, uavbench_nearest:NearestPlanner)``."""
        return f"plug-in planner {self.name!r} (distribution {self.dist} {self.version}, {self.value})"


#: plug-ins handed to this process by a driver (:func:`adopt`), beside those its own path declares
_adopted: dict[str, Plugin] = {}


def _scan() -> list[Plugin]:
    out = []
    for ep in metadata.entry_points(group=GROUP):
        dist = ep.dist
        name = dist.name if dist is not None else "?"
        version = dist.version if dist is not None else "?"
        path = None
        if dist is not None:
            try:
                path = str(dist.locate_file(""))
            except (NotImplementedError, TypeError):  # a distribution not on a file system
                path = None
        out.append(Plugin(ep.name, ep.value, name, version, path))
    return out


def _declared(builtins: Collection[str]) -> tuple[dict[str, Plugin], dict[str, str]]:
    return _declared_among(frozenset(builtins))


@functools.cache
def _declared_among(builtins: frozenset[str]) -> tuple[dict[str, Plugin], dict[str, str]]:
    """The usable plug-ins by name, and name -> why a declared one is left out or refused."""
    found: dict[str, list[Plugin]] = {}
    for p in _scan():
        found.setdefault(p.name, []).append(p)
    usable: dict[str, Plugin] = {}
    refused: dict[str, str] = {}
    for name, ps in found.items():
        if name in builtins:
            refused[name] = "; ".join(f"{p.where()}: the name is a built-in planner's; ignored" for p in ps)
        elif len({p.dist for p in ps}) > 1:
            refused[name] = (f"plug-in planner {name!r} is declared by {len(ps)} distributions "
                             f"({', '.join(sorted(f'{p.dist} {p.version}' for p in ps))}); uninstall all but one")
        else:
            usable[name] = ps[0]
    return usable, refused


def plugins(builtins: Collection[str]) -> dict[str, Plugin]:
    """The plug-in planners by name (those adopted from a driver first), the ``builtins``' names left out."""
    usable, refused = _declared(builtins)
    return {**{n: p for n, p in _adopted.items() if n not in refused}, **usable}


def problems(builtins: Collection[str]) -> list[str]:
    """One line per declared plug-in that is left out (a built-in's name) or cannot be used (two
    distributions); loading errors come from :func:`load`."""
    return list(_declared(builtins)[1].values())


def refusal(name: str, builtins: Collection[str]) -> str | None:
    """Why the plug-in ``name`` is refused before loading (declared twice), or None."""
    why = _declared(builtins)[1].get(name)
    return why if why is not None and name not in builtins else None


@functools.cache
def load(plugin: Plugin, base: type) -> type:
    """The plug-in's class, imported and checked to be a subclass of ``base`` (:class:`planners.Planner`)
    named as its entry point; :class:`PluginError` (one line) if it is broken."""
    module, _, attr = plugin.value.partition(":")
    try:
        obj: object = importlib.import_module(module.strip())
        for part in attr.strip().split(".") if attr.strip() else []:
            obj = getattr(obj, part)
    except Exception as exc:  # noqa: BLE001 - any error of a third-party import is this plug-in's
        raise PluginError(f"{plugin.where()}: cannot load it: {type(exc).__name__}: {_first_line(exc)}") from None
    if not (isinstance(obj, type) and issubclass(obj, base)):
        raise PluginError(f"{plugin.where()}: {plugin.value} is not a subclass of planners.Planner")
    if getattr(obj, "name", None) != plugin.name:
        raise PluginError(f"{plugin.where()}: its class's name is {getattr(obj, 'name', None)!r}; "
                          f"set name = {plugin.name!r}")
    return obj


def adopt(plugin: Plugin) -> None:
    """Make ``plugin`` resolvable in this process (a worker): its distribution's path on ``sys.path``, its
    entry point known even where this process's path does not declare it."""
    if plugin.path and plugin.path not in sys.path:
        sys.path.append(plugin.path)
    _adopted.setdefault(plugin.name, plugin)


def rescan() -> None:
    """Read the entry points again (after installing a package in this process)."""
    _declared_among.cache_clear()
    load.cache_clear()


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else ""
