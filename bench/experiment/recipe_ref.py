"""A planner table that names a training recipe (``recipe = "ppo_uavbench"``, ``uavbench recipes`` lists them):
the recipe's ``[settings]`` (its episode maps included) and its sensing, under the table's own keys::

    [planners.ppo]
    recipe   = "ppo_uavbench"
    settings = { n_copies = 16, lr_decay = false }   # overrides: the entry's keys win

The cells hash the resolved settings, so an edited recipe reruns (and retrains) every cell that names it. A
recipe key the table sets back to the planner's default is left out of the resolved settings: the planner
runs its default, exactly as a table that never set the key (and it hashes the same). An unknown recipe, or
one that trains another planner, is one line (file:line: reason), exit code 2.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from bench.experiment.model import ExperimentError


def resolve_recipe(table: dict[str, Any], pname: str, defaults: dict[str, Any], where: str,
                   source: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The table's settings and env with its recipe (if it names one) underneath."""
    from bench.recipes import RecipeError, load_recipe

    settings, env = dict(table.get("settings", {})), dict(table.get("env", {}))
    ref = table.get("recipe")
    if ref is None:
        return settings, env
    place = _place(source, where, ref)
    try:
        recipe = load_recipe(ref)
    except RecipeError as exc:
        raise ExperimentError(f"{place}: {where} recipe: {exc}") from None
    if recipe.planner != pname:
        raise ExperimentError(f"{place}: {where} recipe {ref!r} trains {recipe.planner!r}, not {pname!r}")
    out = {**recipe.settings, **settings}
    for key, value in settings.items():
        if key in recipe.settings and key in defaults and _same(value, defaults[key]):
            del out[key]
    if recipe.sensing is not None:
        env.setdefault("sensing", recipe.sensing)
    return out, env


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return list(a) == list(b)
    return bool(a == b) and isinstance(a, bool) == isinstance(b, bool)


def _place(source: str, where: str, ref: str) -> str:
    """``file:line`` of the table's ``recipe`` key when the file can be read, else the file."""
    try:
        lines = Path(source).read_text().splitlines()
    except (OSError, ValueError, UnicodeDecodeError):
        return source
    table = where.strip("[]")
    inside = False
    for i, line in enumerate(lines, 1):
        head = re.match(r"\s*\[\s*([^\]]+?)\s*\]", line)
        if head:
            inside = head.group(1).replace('"', "") == table
        elif inside and re.match(r"\s*recipe\s*=", line):
            return f"{source}:{i}"
    for i, line in enumerate(lines, 1):  # an inline table: the line that names the recipe
        if re.search(r"recipe\s*=\s*[\"']" + re.escape(ref), line):
            return f"{source}:{i}"
    return source
