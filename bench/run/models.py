"""The model cache of a run: a learner trained once is saved beside its records and loaded on a rerun.

``OUT/runs/NAME/models/<train hash>.*`` holds the model and ``<train hash>.json`` its training time and
information, so a resumed run does not train again (a file that does not read back is trained again).

Only the driver touches that folder: it sends a cached model to the worker as bytes (:func:`read_cache`), the
worker loads and saves in a temporary folder of its own (:func:`unpack`, :func:`pack`) and returns a new
model as bytes, which the driver writes (:func:`write_cache`): a worker may be another machine.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.results.store import is_number, refuse_constant
from planners.atomic import dumps, write_bytes, write_text

MAX_MODEL_BYTES = 1 << 31
"""The largest cached model sent to a worker (a larger file is not read: the worker trains again)."""


@dataclass
class CarriedModel:
    """A trained model as bytes, between the driver's model cache and a worker on any machine."""

    name: str  #: the model file's name (``<train hash>.zip``)
    data: bytes
    fit_s: float
    info: dict[str, Any] = field(default_factory=dict)


def _read_meta(meta: Path) -> dict[str, Any] | None:
    """A cache record (``<train hash>.json``): its ``file`` and ``fit_s`` checked; None when it does not read."""
    from envs.maps import FileRefused, read_regular_file

    if not meta.exists():
        return None
    try:
        info = json.loads(read_regular_file(meta, 1 << 24, "model cache record"), parse_constant=refuse_constant)
    except (OSError, FileRefused, ValueError):
        return None
    if not isinstance(info, dict) or not isinstance(info.get("file"), str) or not is_number(info.get("fit_s")):
        return None
    return info


def read_cache(path: Path) -> CarriedModel | None:
    """The driver: the model cached at ``path`` (``models/<train hash>``) as bytes; None when there is none
    or it does not read (the worker then trains)."""
    from envs.maps import FileRefused, read_regular_file

    info = _read_meta(path.with_suffix(".json"))
    if info is None:
        return None
    file = Path(info["file"])
    if not file.is_file():  # the output folder was moved or named by another relative path: the file beside
        file = path.parent / file.name
    try:
        data = read_regular_file(file, MAX_MODEL_BYTES, "cached model")
    except (OSError, FileRefused):
        return None
    extra = info.get("info")
    return CarriedModel(file.name, data, float(info["fit_s"]), extra if isinstance(extra, dict) else {})


def unpack(model: CarriedModel, path: Path) -> None:
    """The worker: write a carried model where :func:`try_load` finds it (``path``: a temporary
    ``<folder>/<train hash>``)."""
    target = path.parent / Path(model.name).name
    write_bytes(target, model.data)
    write_text(path.with_suffix(".json"), dumps({"file": str(target), "fit_s": model.fit_s, "info": model.info}))


def pack(path: Path) -> CarriedModel | None:
    """The worker: the model :func:`try_save` wrote at ``path`` as bytes (None: nothing was saved)."""
    info = _read_meta(path.with_suffix(".json"))
    if info is None:
        return None
    file = Path(info["file"])
    extra = info.get("info")
    return CarriedModel(file.name, file.read_bytes(), float(info["fit_s"]), extra if isinstance(extra, dict) else {})


def write_cache(path: Path, model: CarriedModel) -> Path:
    """The driver: write a model a worker trained into the cache at ``path``, the model file first and its
    record last, each atomically (a kill in between leaves no record, so the rerun trains again)."""
    target = path.parent / Path(model.name).name
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(target, model.data)
    write_text(path.with_suffix(".json"), dumps({"file": str(target), "fit_s": model.fit_s, "info": model.info}))
    return target


def try_load(planner: Any, path: Path | None) -> float | None:
    """Load a cached model; return its recorded training time, or None when there is none (or it does not
    read back as one: the model is then trained again)."""
    info = _read_meta(path.with_suffix(".json")) if path is not None else None
    if info is None:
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
    write_text(path.with_suffix(".json"), dumps({"file": str(saved), "fit_s": fit_s,
                                                 "info": jsonable(dict(planner.info))}))
    return f"saved to {saved}"


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON values (numpy scalars as numbers, anything else as its text)."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
