"""Model files that cannot run code: how a learner's zip is read and written.

SB3's own ``load`` unpickles the ``data`` entry of its zip (policy class, spaces, schedules, the last
observation), so a crafted file runs code the moment it is loaded. A uavbench model is read here instead,
and nothing in it is ever unpickled:

- ``uavbench.json``: plain JSON (planner, settings, training task, counters, learning curve), checked
  against the planner's settings before use;
- ``policy.pth`` and ``policy.optimizer.pth``: tensors only, read with ``torch.load(weights_only=True)``
  (torch's restricted unpickler, which builds tensors and plain containers and refuses any other object);
- ``data``: only its plain JSON numbers (timestep and update counters) are read; every ``:serialized:``
  (cloudpickle) value in it is ignored, and files written by :func:`write_model` hold none.

The network, spaces and schedules are rebuilt from the settings by the planner, never taken from the file.
A file that is not one of ours gets one ``ModelFileError`` line (a ``ValueError``: the CLI prints it and
exits 2).
"""

from __future__ import annotations

import io
import json
import stat
import zipfile
from pathlib import Path
from typing import Any

import torch

from planners.atomic import atomic_write
from planners.settings import PlannerSettings, defaults_of

META_NAME = "uavbench.json"
WEIGHT_MEMBERS = ("policy.pth", "policy.optimizer.pth")
#: the plain counters of SB3's ``data`` entry a resumed training continues from
COUNTERS: dict[str, type] = {"num_timesteps": int, "_total_timesteps": int, "_num_timesteps_at_start": int,
                             "_episode_num": int, "_n_updates": int, "n_envs": int,
                             "_current_progress_remaining": float}
#: refuse bigger files / members before reading them (the shipped models are ~1.6 MB)
MAX_FILE_BYTES = 512 * 2**20
MAX_MEMBER_BYTES = 256 * 2**20


class ModelFileError(ValueError):
    """A model file that is missing, unreadable or not a uavbench model (one line, names the file)."""


def _open_zip(path: Path) -> zipfile.ZipFile:
    try:
        st = path.stat()
    except OSError as exc:
        raise ModelFileError(f"{path}: no such model file" if isinstance(exc, FileNotFoundError)
                             else f"{path}: cannot read model file ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ModelFileError(f"{path}: not a regular file (a model is a .zip file)")
    if st.st_size > MAX_FILE_BYTES:
        raise ModelFileError(f"{path}: {st.st_size / 2**20:.0f} MiB, larger than any uavbench model "
                             f"({MAX_FILE_BYTES // 2**20} MiB at most)")
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ModelFileError(f"{path}: not a uavbench model (not a readable zip: {exc})") from None


def _read_member(zf: zipfile.ZipFile, path: Path, name: str) -> bytes:
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise ModelFileError(f"{path}: not a uavbench model (no {name!r} inside)") from None
    if info.file_size > MAX_MEMBER_BYTES:
        raise ModelFileError(f"{path}: member {name!r} is {info.file_size / 2**20:.0f} MiB uncompressed, "
                             f"too large for a model")
    try:
        return zf.read(info)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError, NotImplementedError) as exc:
        raise ModelFileError(f"{path}: member {name!r} is damaged ({exc})") from None


def _strict_json(raw: bytes, path: Path, name: str) -> Any:
    def no_constant(c: str) -> Any:
        raise ValueError(f"non-finite number {c}")

    try:
        return json.loads(raw.decode("utf-8"), parse_constant=no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ModelFileError(f"{path}: {name} is not valid JSON ({exc})") from None


def read_meta(path: str | Path) -> dict[str, Any]:
    """The record stored in a model zip (plain JSON, shape checked; the settings are checked against the
    planner by :func:`check_params`)."""
    path = Path(path)
    with _open_zip(path) as zf:
        meta = _strict_json(_read_member(zf, path, META_NAME), path, META_NAME)
    if not isinstance(meta, dict):
        raise ModelFileError(f"{path}: {META_NAME} must hold a JSON object, not {type(meta).__name__}")
    shape = {"planner": str, "params": dict, "config": dict, "num_timesteps": int}
    for key, kind in shape.items():
        if key not in meta:
            raise ModelFileError(f"{path}: {META_NAME} has no {key!r}")
        if not isinstance(meta[key], kind) or isinstance(meta[key], bool):
            raise ModelFileError(f"{path}: {META_NAME} {key!r} must be {kind.__name__}, "
                                 f"not {type(meta[key]).__name__}")
    if meta["num_timesteps"] < 0:
        raise ModelFileError(f"{path}: {META_NAME} 'num_timesteps' is negative")
    if "curve" in meta and not isinstance(meta["curve"], dict):
        raise ModelFileError(f"{path}: {META_NAME} 'curve' must be an object")
    return meta


def _same_kind(default: Any, value: Any) -> bool:
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(default, bool) and isinstance(value, bool)
    if isinstance(default, int | float):
        return isinstance(value, int | float)
    if isinstance(default, list | tuple):
        return isinstance(value, list)
    if default is None:  # optional settings (strides=None): None, a number, a string or a list of them
        return value is None or isinstance(value, int | float | str | list)
    return isinstance(value, type(default))


def check_params(path: str | Path, planner: str, settings: type[PlannerSettings], params: dict[str, Any]) -> None:
    """Refuse stored settings the planner's settings dataclass does not know or of another type than its
    defaults (their ranges and rules are checked when the planner builds its settings from them)."""
    defaults = defaults_of(settings)
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ModelFileError(f"{path}: setting(s) {', '.join(unknown)} are not settings of planner {planner!r}")
    for key, value in params.items():
        if not _same_kind(defaults[key], value):
            raise ModelFileError(f"{path}: setting {key}={value!r} has the wrong type for planner {planner!r} "
                                 f"(default {defaults[key]!r})")


def read_counters(path: str | Path) -> dict[str, Any]:
    """The plain training counters of SB3's ``data`` entry (no ``:serialized:`` value is touched)."""
    path = Path(path)
    with _open_zip(path) as zf:
        if "data" not in zf.namelist():
            return {}
        data = _strict_json(_read_member(zf, path, "data"), path, "data")
    if not isinstance(data, dict):
        raise ModelFileError(f"{path}: data must hold a JSON object")
    out: dict[str, Any] = {}
    for key, kind in COUNTERS.items():
        v = data.get(key)
        if isinstance(v, int | float) and not isinstance(v, bool):
            out[key] = kind(v)
    return out


def read_weights(path: str | Path) -> dict[str, dict[str, Any]]:
    """The policy and optimizer state dicts, as tensors and plain containers only."""
    path = Path(path)
    out: dict[str, dict[str, Any]] = {}
    with _open_zip(path) as zf:
        for name in WEIGHT_MEMBERS:
            raw = _read_member(zf, path, name)
            try:
                obj = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
            except Exception as exc:  # the restricted unpickler refuses anything but tensors, with many types
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise ModelFileError(f"{path}: {name} holds no plain weights ({first[:200]})") from None
            if not isinstance(obj, dict):
                raise ModelFileError(f"{path}: {name} must hold a state dict, not {type(obj).__name__}")
            out[name[: -len(".pth")]] = obj
    return out


def strip_pickles(data: dict[str, Any]) -> dict[str, Any]:
    """SB3's ``data`` entry without its cloudpickled values (keeps their ``:type:`` line as a note)."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            out[key] = {":type:": str(value.get(":type:", ""))[:200], ":dropped:": "not stored (no pickles)"}
        else:
            out[key] = value
    return out


def write_model(sb3_zip: Path, meta: dict[str, Any], path: Path) -> Path:
    """Rewrite the zip SB3 saved at ``sb3_zip`` as a pickle-free uavbench model at ``path``, atomically
    (temporary file in the same folder, then rename): ``data`` loses its pickled values, ``uavbench.json``
    is added, the weights are copied."""
    def write(fh: Any) -> None:
        with zipfile.ZipFile(sb3_zip) as src, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as dst:
            for info in src.infolist():
                if info.filename in (META_NAME, "pytorch_variables.pth"):
                    continue  # pytorch_variables is empty for these algorithms (no entropy coefficient)
                raw = src.read(info)
                if info.filename == "data":
                    raw = json.dumps(strip_pickles(json.loads(raw)), indent=1).encode()
                dst.writestr(info.filename, raw)
            dst.writestr(META_NAME, json.dumps(meta, indent=1, sort_keys=True, allow_nan=False))

    return atomic_write(path, write, binary=True)


def holds_pickles(path: str | Path) -> bool:
    """Whether a model zip still carries cloudpickled values (a file saved before the pickle-free format;
    harmless to uavbench, which ignores them; ``uavbench models convert`` removes them)."""
    path = Path(path)
    with _open_zip(path) as zf:
        if "data" not in zf.namelist():
            return False
        data = _strict_json(_read_member(zf, path, "data"), path, "data")
    return isinstance(data, dict) and any(isinstance(v, dict) and ":serialized:" in v for v in data.values())


def convert(path: str | Path, out: str | Path | None = None) -> Path:
    """Rewrite a model zip in the pickle-free format (in place unless ``out``), after checking that its
    record and weights read safely. Nothing in the file is unpickled."""
    path = Path(path)
    meta = read_meta(path)
    read_weights(path)
    target = Path(out) if out is not None else path
    target.parent.mkdir(parents=True, exist_ok=True)
    return write_model(path, meta, target)
