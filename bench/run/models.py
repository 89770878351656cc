"""The model cache of a run: a learner trained once is saved beside its records and loaded on a rerun.

``OUT/runs/NAME/models/<train hash>.*`` holds the model and ``<train hash>.json`` its training time and
information, so a resumed run does not train again (a file that does not read back is trained again).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from bench.results.store import is_number, refuse_constant
from planners.atomic import write_text


def try_load(planner: Any, path: Path | None) -> float | None:
    """Load a cached model; return its recorded training time, or None when there is none (or it does not
    read back as one: the model is then trained again)."""
    from envs.maps import FileRefused, read_regular_file

    if path is None:
        return None
    meta = path.with_suffix(".json")
    if not meta.exists():
        return None
    try:
        info = json.loads(read_regular_file(meta, 1 << 24, "model cache record"), parse_constant=refuse_constant)
    except (OSError, FileRefused, ValueError):
        return None
    if not isinstance(info, dict) or not isinstance(info.get("file"), str) or not is_number(info.get("fit_s")):
        return None
    try:
        planner.load(info["file"])
    except (NotImplementedError, OSError, ValueError, KeyError):
        return None
    if isinstance(info.get("info"), dict):
        planner.info.update(info["info"])
    return float(info["fit_s"])


def try_save(planner: Any, path: Path | None, fit_s: float) -> str | None:
    if path is None:
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        saved = planner.save(path)
    except NotImplementedError:
        return None
    saved = Path(saved) if saved else path
    from planners.atomic import dumps

    write_text(path.with_suffix(".json"), dumps({"file": str(saved), "fit_s": fit_s,
                                                 "info": jsonable(dict(planner.info))}))
    return f"saved to {saved}"


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON values (numpy scalars as numbers, anything else as its text)."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
