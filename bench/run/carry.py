"""What a group takes to a worker and brings back, so that a worker may be another machine.

A :class:`Task` carries the group, the content of every map file its cells name (a path of the user's
machine need not exist on a cluster node), the bytes of a ``pretrained`` model file it names and, for a
rerun, its cached model's bytes; the worker runs it in
a temporary folder of its own (:func:`run_task`) and returns an :class:`Outcome`: the records and the model
it trained, as bytes. The driver writes both (:func:`settle`). Every backend, in-process ones included, goes
this way, so the records are the same whichever ran them.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from bench.results.record import Record
from bench.run.groups import Group, run_group
from bench.run.models import MAX_MODEL_BYTES, CarriedModel, pack, read_cache, unpack, write_cache
from planners.atomic import write_bytes


@dataclass
class Task:
    """A group with what it needs from the driver's disk."""

    group: Group
    maps: dict[str, bytes] = field(default_factory=dict)  #: map file reference -> its bytes
    model: CarriedModel | None = None  #: the cached model of a learner's training, for a rerun
    #: a ``pretrained`` reference -> (the file it names on the driver, its bytes)
    pretrained: dict[str, tuple[str, bytes]] = field(default_factory=dict)


@dataclass
class Outcome:
    """What a worker returns: the group's records and the model it trained (None: none, or loaded)."""

    records: list[Record]
    model: CarriedModel | None = None
    train_hash: str | None = None  #: the training the model is of (a learner's group)
    folder: str = ""  #: the worker's temporary model cache, which records name when they loaded from it
    renames: dict[str, str] = field(default_factory=dict)  #: a pretrained model's copy -> its driver's path


def make_task(group: Group, models_dir: str | None) -> Task:
    """The driver: ``group`` with its maps' bytes and its cached model (read as it is submitted, so no more
    than the running groups' models are held at once)."""
    from envs.maps import MapError, map_file_bytes

    maps: dict[str, bytes] = {}
    for c in group.cells:
        extra = c.settings.get("train_maps")
        refs = [c.test_map, c.train_map, *(extra if isinstance(extra, list) else [])]
        for ref in refs:
            if not isinstance(ref, str) or ref in maps:
                continue
            try:
                found = map_file_bytes(ref)
            except MapError:  # unreadable here too: the worker's load says why, in the group's failure
                continue
            if found is not None:
                maps[found[0]] = found[1]
    model = None
    if group.learns and models_dir:
        model = read_cache(Path(models_dir) / group.head.train_hash)
    # the cells' keys read here, where the files are: the worker's records keep the driver's hashes
    sent = dataclasses.replace(group, cells=[c.frozen() for c in group.cells])
    return Task(sent, maps, model, _pretrained(group))


#: the settings that name a model file a worker must read: the learners' ``pretrained``, the onnx planner's ``model``
MODEL_SETTINGS = ("pretrained", "model")


def _pretrained(group: Group) -> dict[str, tuple[str, bytes]]:
    """The model files the group's ``pretrained`` settings name, with their bytes (one the driver cannot read
    is left to the worker's own check, which says why)."""
    from envs.maps import FileRefused, read_regular_file
    from planners.rl.paths import pretrained_path

    out: dict[str, tuple[str, bytes]] = {}
    for c in group.cells:
        for key in MODEL_SETTINGS:
            ref = c.settings.get(key)
            if not isinstance(ref, str) or not ref or ref in out:
                continue
            path = pretrained_path(ref)
            try:
                out[ref] = (str(path), read_regular_file(path, MAX_MODEL_BYTES, "pretrained model"))
            except (OSError, FileRefused):
                continue
    return out


def run_task(task: Task, threads: int = 1) -> Outcome:
    """The worker: run the task's group with its maps read from the task and its model cache in a temporary
    folder (nothing under the driver's ``--out`` or a user's map path is opened)."""
    from envs.maps import provided_maps

    with tempfile.TemporaryDirectory(prefix="uavbench-") as tmp, provided_maps(task.maps):
        copies = {ref: Path(tmp) / "pretrained" / str(i) / Path(orig).name
                  for i, (ref, (orig, _)) in enumerate(task.pretrained.items())}
        for ref, (_, data) in task.pretrained.items():
            write_bytes(copies[ref], data)
        train_hash = task.group.head.train_hash
        cache = Path(tmp) / train_hash
        meta = cache.with_suffix(".json")
        if task.model is not None:
            unpack(task.model, cache)
        before = meta.read_bytes() if meta.exists() else None
        records = _run_with(task, copies, tmp, threads)
        # trained here (none was carried, or the carried one did not load): the driver caches it
        trained = pack(cache) if meta.exists() and meta.read_bytes() != before else None
    node = _ray_node()
    for r in records:
        r.manifest.node = node
    renames = {str(copies[ref]): orig for ref, (orig, _) in task.pretrained.items()}
    return Outcome(records, trained, train_hash if task.group.learns else None, tmp, renames)


def _run_with(task: Task, copies: dict[str, Path], tmp: str, threads: int) -> list[Record]:
    """Run the group with its ``pretrained`` references naming the copies (no planners.rl import without)."""
    if not copies:
        return run_group(task.group, tmp, threads)
    from planners.rl.paths import provided_models

    with provided_models(copies):
        return run_group(task.group, tmp, threads)


def settle(outcome: Outcome, models_dir: str | None) -> list[Record]:
    """The driver: write a newly trained model into the cache and say where in its records."""
    saved = None
    if outcome.model is not None and outcome.train_hash and models_dir:
        saved = write_cache(Path(models_dir) / outcome.train_hash, outcome.model)
    for r in outcome.records:  # the worker's temporary folder, named where the model is now
        if (r.manifest.model or "").startswith("saved to "):
            r.manifest.model = f"saved to {saved}" if saved else None
        loaded = (r.info or {}).get("model")
        if r.info and isinstance(loaded, str) and loaded in outcome.renames:  # a pretrained model's copy
            r.info["model"] = outcome.renames[loaded]
        elif r.info and outcome.folder and isinstance(loaded, str) and loaded.startswith(outcome.folder):
            r.info["model"] = str(Path(models_dir or "") / Path(loaded).name)
    return outcome.records


def _ray_node() -> str | None:
    """The Ray node this process works for (None outside a Ray worker)."""
    ray = sys.modules.get("ray")
    if ray is None or not ray.is_initialized():
        return None
    try:
        return str(ray.get_runtime_context().get_node_id())
    except Exception:  # noqa: BLE001 - a record without its node is better than a lost group
        return None
