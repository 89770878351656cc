"""JSON and atomic file writes, the one module of both: readers see the old file or the new one, never half of
one, and no JSON file holds a bare ``NaN``.

Every file uavbench writes (model files, records, tables, figures, reports, defaults) goes through
:func:`atomic_write`: the content is written to a temporary file beside the target, flushed and fsynced, then
renamed over it. On an error the old file stays and the temporary file is removed. :func:`dumps` is the
strict JSON of every output (non-finite floats become ``null``). It lives in ``planners/``, the lowest layer
that writes files (model files), so that ``bench`` reuses it.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any


def atomic_write(path: str | Path, write: Callable[[Any], None], binary: bool = False) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, fsync, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb" if binary else "w", newline=None if binary else "") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return atomic_write(path, lambda fh: fh.write(text))


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda fh: fh.write(data), binary=True)


def dumps(obj: Any, **kw: Any) -> str:
    """JSON for output (``--json``, records, train.json): strict, so a non-finite number is never written as
    a bare ``NaN``; non-finite floats become ``null``."""
    return json.dumps(finite(obj), allow_nan=False, **kw)


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (strict JSON parsers reject NaN / Infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):  # numpy scalars and arrays
        return finite(obj.tolist())
    return obj
