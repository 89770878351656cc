"""Moving AI maps (``.map``, movingai.com/benchmarks/formats.html) and their scenarios (``.scen``): see
:func:`movingai_map`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from envs.config import MAX_UAVS
from envs.maps.files import FileRefused, read_regular_file
from envs.maps.grid import GridMap, MapError, _check_decodes, _check_pockets_rule, _check_side, _finish

#: Moving AI symbols (movingai.com/benchmarks/formats.html). Their ``S`` is swamp: passable, not a start.
MOVINGAI_PASSABLE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")
MOVINGAI_MAX_SIDE = 2048
"""The largest raw ``.map`` side read (a crop of it must still fit ``MAX_SIDE``)."""
START_RULES = ("corner", "random")
"""Start rules of an imported map (or a ``.scen`` path): see :func:`movingai_map`."""
N_STARTS = 8
"""Start cells an imported map gets (like E1-E3: every UAV count of the paper runs on it)."""
MAX_SCEN_BYTES = 16 * 2**20


def is_movingai(text: str) -> bool:
    """True when ``text`` starts like a Moving AI map: a header word (``type``, ``height``, ``width``,
    ``map``) first, which no row of a text map can be."""
    words = text.lstrip("\ufeff").split(None, 1)
    return bool(words) and words[0] in ("type", "height", "width", "map")


def _movingai_grid(text: str, source: str) -> tuple[np.ndarray, int]:
    """(H, W) bool blocked cells of a Moving AI map, and the file line of its first row (1-based)."""
    lines = [line.rstrip("\r") for line in text.lstrip("\ufeff").split("\n")]
    header: dict[str, int] = {}
    i = 0
    while True:
        if i >= len(lines):
            raise MapError(source, "Moving AI header has no 'map' line (expected type octile, height H, width W, map)")
        raw, i = lines[i].strip(), i + 1
        if not raw:
            continue
        if raw == "map":
            break
        key, _, val = raw.partition(" ")
        val = val.strip()
        if key not in ("type", "height", "width"):
            raise MapError(source, f"unknown header line {raw[:40]!r} (expected type octile, height H, width W, map)",
                           line=i)
        if key in header:
            raise MapError(source, f"header line {key!r} given twice", line=i)
        if key == "type":
            if val != "octile":
                raise MapError(source, f"map type {val[:40]!r}, only 'octile' is read", line=i)
            header[key] = 0
            continue
        if not val.isdigit() or not 1 <= int(val) <= MOVINGAI_MAX_SIDE:
            raise MapError(source, f"{key} must be an integer in 1..{MOVINGAI_MAX_SIDE}, got {val[:40]!r}", line=i)
        header[key] = int(val)
    for key in ("type", "height", "width"):
        if key not in header:
            raise MapError(source, f"Moving AI header has no {key!r} line before 'map'", line=i)
    h, w, first = header["height"], header["width"], i + 1
    rows = lines[i:i + h]
    if len(rows) < h or not rows[-1]:
        n = sum(1 for r in rows if r)
        raise MapError(source, f"{n} map rows, the header says height {h}", line=i + n)
    if any(x.strip() for x in lines[i + h:]):
        extra = next(k for k, x in enumerate(lines[i + h:]) if x.strip())
        raise MapError(source, f"more map rows than the header's height {h}", line=i + h + extra + 1)
    symbols = MOVINGAI_PASSABLE | MOVINGAI_BLOCKED
    for k, row in enumerate(rows):
        if len(row) != w:
            raise MapError(source, f"row has {len(row)} cells, the header says width {w}", line=first + k)
        if not set(row) <= symbols:  # set test per row is fast; find the place only on failure
            j = next(j for j, ch in enumerate(row) if ch not in symbols)
            raise MapError(source, f"unknown Moving AI symbol {row[j]!r} (passable: . G S, blocked: @ O T W)",
                           line=first + k, col=j + 1)
    grid = np.frombuffer("".join(rows).encode("ascii"), np.uint8).reshape(h, w)
    blocked = np.isin(grid, np.frombuffer("".join(sorted(MOVINGAI_BLOCKED)).encode(), np.uint8))
    return blocked, first


def _crop(blocked: np.ndarray, crop: tuple[int, int, int, int] | None, source: str) -> tuple[np.ndarray, int, int]:
    if crop is None:
        return blocked, 0, 0
    r0, c0, h, w = (int(v) for v in crop)
    H, W = blocked.shape
    if r0 < 0 or c0 < 0 or h < 1 or w < 1 or r0 + h > H or c0 + w > W:
        raise MapError(source, f"crop R0={r0} C0={c0} H={h} W={w} does not fit the {H}x{W} map")
    return blocked[r0:r0 + h, c0:c0 + w].copy(), r0, c0


def scen_starts(path: str | Path, full_shape: tuple[int, int], r0: int, c0: int, blocked: np.ndarray,
                k: int) -> list[tuple[int, int]]:
    """Start cells from a Moving AI ``.scen`` file: the start (x = column, y = row) of each line in order,
    moved into the crop at (r0, c0), those outside it skipped, repeats skipped, the first ``k`` kept."""
    src = str(path)
    try:
        data = read_regular_file(path, MAX_SCEN_BYTES, "scenario file")
    except FileNotFoundError:
        raise MapError(src, "no such scenario file (--starts takes corner, random or a .scen file)") from None
    except FileRefused as exc:
        raise MapError(src, str(exc)) from None
    text = _check_decodes(data, src)
    H, W = full_shape
    h, w = blocked.shape
    out: list[tuple[int, int]] = []
    for n, line in enumerate(text.split("\n"), start=1):
        line = line.rstrip("\r")
        if not line.strip() or (n == 1 and line.startswith("version")):
            continue
        parts = line.split("\t") if "\t" in line else line.split()
        if len(parts) < 8:
            raise MapError(src, f"{len(parts)} fields, expected bucket, map, width, height, start x, start y, "
                                "goal x, goal y, length (tab-separated)", line=n)
        try:
            mw, mh, sx, sy = (int(v) for v in parts[2:6])
        except ValueError:
            raise MapError(src, "width, height, start x and start y must be integers", line=n) from None
        if (mh, mw) != (H, W):
            raise MapError(src, f"scenario for a {mh}x{mw} map (height x width), the map is {H}x{W}", line=n)
        if not (0 <= sx < W and 0 <= sy < H):
            raise MapError(src, f"start x={sx} y={sy} outside the {H}x{W} map", line=n)
        r, c = sy - r0, sx - c0
        if not (0 <= r < h and 0 <= c < w) or (r, c) in out:
            continue
        if blocked[r, c]:
            raise MapError(src, f"start x={sx} y={sy} is a blocked cell of the map", line=n)
        out.append((r, c))
        if len(out) == k:
            break
    if not out:
        raise MapError(src, "no start of the scenario lies inside the map" + (" (crop)" if (r0, c0) != (0, 0) or
                                                                              (h, w) != (H, W) else ""))
    return sorted(out)  # row-major, as S cells are read


def movingai_map(data: bytes | str, source: str = "<string>", name: str | None = None,
                 crop: tuple[int, int, int, int] | None = None, starts: str | Path = "corner",
                 n_starts: int = N_STARTS, pockets: str = "error") -> GridMap:
    """A Moving AI map as a :class:`GridMap` (no no-fly zones: the format has none).

    :param crop: (R0, C0, H, W): the window of rows R0..R0+H-1 and columns C0..C0+W-1 (0-based)
    :param starts: ``corner`` (:func:`corner_starts`, ``n_starts`` cells), ``random`` (no start cells: the
        simulator draws seeded random starts) or the path of a ``.scen`` file (:func:`scen_starts`)
    :param pockets: ``error`` refuses cells no UAV reaches, ``obstacle`` makes them obstacles
    """
    _check_pockets_rule(pockets)
    if not 1 <= n_starts <= MAX_UAVS:
        raise ValueError(f"n_starts must be in 1..{MAX_UAVS}, got {n_starts}")
    text = _check_decodes(data, source) if isinstance(data, bytes) else data
    blocked, first = _movingai_grid(text, source)
    full = (int(blocked.shape[0]), int(blocked.shape[1]))
    blocked, r0, c0 = _crop(blocked, crop, source)
    _check_side(blocked.shape[0], blocked.shape[1], source,
                hint=" (import a part: uavbench maps import FILE --crop R0 C0 H W)")
    rule = str(starts)
    cells = [] if rule in START_RULES else scen_starts(rule, full, r0, c0, blocked, n_starts)
    nfz = np.zeros_like(blocked)
    return _finish(blocked, nfz, cells, source, name or Path(source).stem, None, pockets,
                   origin=(first - 1 + r0, c0), corner=n_starts if rule == "corner" else 0)
