"""Grid maps: the plain-text format, Moving AI ``.map`` files, the validator, the built-in maps and generators.

Format (one row per line, all rows the same length)::

    .  free cell (to be covered)
    #  obstacle (blocks movement, not covered)
    N  no-fly zone (can be entered, each entry is penalised and counted; not covered)
    S  start cell (free, covered like ``.``)

UAV ``i`` starts on the ``i``-th ``S`` in row-major order. A map with no ``S`` gets seeded random starts
(see :func:`envs.sim.sample_starts`). Sides must lie in ``MIN_SIDE..MAX_SIDE``.

A file whose first line is ``type ...`` is read as a Moving AI map (:func:`movingai_map`): header ``type
octile``, ``height H``, ``width W``, ``map``, then H rows of W symbols; ``.`` ``G`` and ``S`` (swamp, *not* a
start) are passable, ``@ O T W`` blocked. Start cells come from a rule (``corner``, ``random``) or a ``.scen``
file.

Connectivity: a diagonal move needs only its destination passable (the simulator cuts corners), so with 8
actions a cell is reachable when an 8-connected path of passable cells leads to it; with 4 or 5 actions the
path must be 4-connected. :func:`parse_map` validates with the 8-connected rule (the most any action set
allows); :func:`check_starts` (called for every task) refuses a map that needs diagonals when the task has
fewer than 8 actions. ``pockets="obstacle"`` turns the cells a 4-action UAV cannot reach into obstacles
(reported in :attr:`GridMap.dropped`) instead of refusing the map, so the result suits every action set;
a task's ``unreachable = "ignore"`` (experiment files) or ``--unreachable ignore`` (every command that takes
``--map``) does this through the map reference ``reachable:REF`` (:func:`with_unreachable`).

Every check is a small named function that raises :class:`MapError` with the file, the line/column when
there is one, and the reason, so the CLI can print it as one line.
"""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from envs.graph import NEIGH4, NEIGH8, bfs_order, reachable_from

MIN_SIDE, MAX_SIDE = 4, 256
FREE, OBSTACLE, NFZ, START = ".", "#", "N", "S"
ALLOWED = {FREE, OBSTACLE, NFZ, START}
BUILTIN_DIR = Path(__file__).parent / "maps"
POCKET_RULES = ("error", "obstacle")
"""What to do with coverable cells no UAV can reach: refuse the map, or make them obstacles."""

POCKETS_HINT = ("unreachable=ignore, `--unreachable ignore` or `uavbench maps import|show --pockets obstacle`, "
                "makes them obstacles")
UNREACHABLE_RULES = ("error", "ignore")
"""A task's rule for coverable cells no UAV can reach (``unreachable`` in an experiment file, ``--unreachable``
on every command that takes ``--map``): refuse the map, or ignore them (made obstacles: not coverable,
counted in :attr:`GridMap.dropped`, coverage scored over the reachable part)."""
REACHABLE_PREFIX = "reachable:"
"""A map reference ``reachable:REF`` is the reachable part of ``REF`` (``load_map(REF, pockets="obstacle")``):
how ``unreachable = "ignore"`` reaches the simulator and every planner through the one map string a task
holds (``EnvConfig.map``)."""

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



class MapError(ValueError):
    """A map that cannot be used; ``str(err)`` is one line: ``file[:line[:col]]: reason``."""

    def __init__(self, source: str, reason: str, line: int | None = None, col: int | None = None):
        self.source, self.reason, self.line, self.col = source, reason, line, col
        where = source
        if line is not None:
            where += f":{line}"
            if col is not None:
                where += f":{col}"
        super().__init__(f"{where}: {reason}")


@dataclass(frozen=True, eq=False)
class GridMap:
    """A validated map. Arrays are read-only; ``starts`` lists the ``S`` cells in row-major order."""

    name: str
    obstacle: np.ndarray  #: (H, W) bool, blocks movement
    nfz: np.ndarray  #: (H, W) bool, no-fly zone
    starts: tuple[tuple[int, int], ...]  #: S cells, (row, col), row-major order
    source: str = ""  #: file path or ``builtin:NAME``
    text: str = field(default="", repr=False)
    dropped: int = 0
    """Coverable cells made obstacles because no UAV could reach them (``pockets="obstacle"``)."""
    origin: tuple[int, int] = (0, 0)
    """(line, column) in the file of cell (0, 0), minus one each: errors name the file's place (a Moving AI
    header, a crop)."""

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacle.shape  # type: ignore[return-value]

    @property
    def coverable(self) -> np.ndarray:
        """(H, W) bool: the cells to be covered (free and start cells)."""
        return ~self.obstacle & ~self.nfz

    @property
    def passable(self) -> np.ndarray:
        """(H, W) bool: cells a UAV may occupy (everything but obstacles)."""
        return ~self.obstacle

    @property
    def n_coverable(self) -> int:
        return int(self.coverable.sum())

    def place(self, r: int, c: int) -> dict[str, int]:
        """``line=``, ``col=`` of cell (r, c) in the file, for :class:`MapError`."""
        return {"line": r + 1 + self.origin[0], "col": c + 1 + self.origin[1]}

    def unreachable(self, diagonal: bool) -> np.ndarray:
        """(H, W) bool: coverable cells no UAV reaches from the start cells (no start cells: from the first
        coverable cell, since random starts land anywhere), with diagonal moves or side moves only."""
        key = "_lost8" if diagonal else "_lost4"
        if key not in self.__dict__:  # cached: the frozen dataclass's __dict__ takes it
            cov = self.coverable
            sources = list(self.starts) or [_first(cov)]
            self.__dict__[key] = cov & ~reachable_from(self.passable, sources, diagonal=diagonal)
        return self.__dict__[key]  # type: ignore[no-any-return]

    def to_text(self) -> str:
        rows = []
        starts = set(self.starts)
        for r in range(self.shape[0]):
            row = []
            for c in range(self.shape[1]):
                if self.obstacle[r, c]:
                    row.append(OBSTACLE)
                elif self.nfz[r, c]:
                    row.append(NFZ)
                elif (r, c) in starts:
                    row.append(START)
                else:
                    row.append(FREE)
            rows.append("".join(row))
        return "\n".join(rows) + "\n"


def _first(mask: np.ndarray) -> tuple[int, int]:
    r, c = np.argwhere(mask)[0]
    return int(r), int(c)


# --------------------------------------------------------------------------------------------------
# Connectivity
# --------------------------------------------------------------------------------------------------


def main_region(passable: np.ndarray, coverable: np.ndarray, diagonal: bool = False) -> np.ndarray:
    """(H, W) bool: the connected region of passable cells holding the most coverable cells (ties: the one
    whose first cell comes first in row-major order)."""
    best, best_n = np.zeros_like(passable), 0
    todo = coverable.copy()
    for r, c in np.argwhere(coverable):
        if not todo[r, c]:
            continue
        comp = reachable_from(passable, [(int(r), int(c))], diagonal=diagonal)
        n = int((comp & coverable).sum())
        todo &= ~comp
        if n > best_n:
            best, best_n = comp, n
    return best


def drop_pockets(obstacle: np.ndarray, nfz: np.ndarray, starts: list[tuple[int, int]]) -> tuple[
        np.ndarray, np.ndarray, int]:
    """Obstacles and no-fly cells with every passable cell a 4-action UAV cannot reach made an obstacle: the
    region kept is the one reached from ``starts`` (no starts: :func:`main_region`). Returns the new arrays
    and how many coverable cells were dropped."""
    passable = ~obstacle
    cov = passable & ~nfz
    keep = reachable_from(passable, starts) if starts else main_region(passable, cov)
    lost = passable & ~keep
    return obstacle | lost, nfz & keep, int((lost & cov).sum())


def corner_starts(passable: np.ndarray, coverable: np.ndarray, k: int) -> list[tuple[int, int]]:
    """The ``corner`` start rule: the first ``k`` cells a breadth-first search (N, E, S, W) through coverable
    cells reaches from the coverable cell nearest the top-left corner (least row + column, then row) of
    :func:`main_region` (so starts never land in a pocket). Fewer when the region is smaller."""
    region = main_region(passable, coverable) & coverable
    rr, cc = np.nonzero(region)
    i = int(np.lexsort((rr, rr + cc))[0])
    h, w = coverable.shape
    first = (int(rr[i]), int(cc[i]))

    def neighbours(cell: tuple[int, int]) -> Iterator[tuple[int, int]]:
        r, c = cell
        for dr, dc in NEIGH4:
            n = (r + dr, c + dc)
            if 0 <= n[0] < h and 0 <= n[1] < w and coverable[n]:
                yield n

    out = list(islice(bfs_order([first], neighbours), k))
    return sorted(out)  # UAV i starts on the i-th start cell in row-major order, as for S cells


# --------------------------------------------------------------------------------------------------
# Small named checks
# --------------------------------------------------------------------------------------------------


def _check_decodes(data: bytes, source: str) -> str:
    if b"\x00" in data:
        raise MapError(source, "binary content (NUL byte), expected a text map")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(source, f"not UTF-8 text (bad byte at offset {exc.start})") from None


def _check_rows(text: str, source: str) -> list[str]:
    rows = [line.rstrip("\r") for line in text.split("\n")]
    while rows and not rows[-1].strip():
        rows.pop()
    if not rows or not any(r.strip() for r in rows):
        raise MapError(source, "empty map")
    width = len(rows[0])
    for i, row in enumerate(rows, start=1):
        if len(row) == 0:
            raise MapError(source, "blank line inside the map", line=i)
        if len(row) != width:
            raise MapError(source, f"ragged rows: row has {len(row)} cells, row 1 has {width}", line=i)
    return rows


def _check_chars(rows: list[str], source: str) -> None:
    for i, row in enumerate(rows, start=1):
        for j, ch in enumerate(row, start=1):
            if ch not in ALLOWED:
                raise MapError(source, f"unknown character {ch!r} (allowed: . # N S)", line=i, col=j)


def _check_side(h: int, w: int, source: str, hint: str = "") -> None:
    for side, name in ((h, "height"), (w, "width")):
        if not MIN_SIDE <= side <= MAX_SIDE:
            raise MapError(source, f"{name} {side} outside the supported range {MIN_SIDE}..{MAX_SIDE}{hint}")


def _check_pockets_rule(pockets: str) -> None:
    if pockets not in POCKET_RULES:
        raise ValueError(f"pockets must be one of {', '.join(POCKET_RULES)}, got {pockets!r}")


def _check_has_coverable(gm: GridMap, source: str) -> None:
    if gm.n_coverable == 0:
        raise MapError(source, "no coverable cell (every cell is an obstacle or a no-fly zone)")


def _check_starts_not_walled(gm: GridMap, source: str) -> None:
    h, w = gm.shape
    for r, c in gm.starts:
        if not any(0 <= r + dr < h and 0 <= c + dc < w and gm.passable[r + dr, c + dc] for dr, dc in NEIGH8):
            raise MapError(source, "start cell is walled in (no passable neighbour)", **gm.place(r, c))


def _check_reachable(gm: GridMap, source: str) -> None:
    lost = np.argwhere(gm.unreachable(diagonal=True))
    if len(lost):
        r, c = (int(v) for v in lost[0])
        what = "the start cells" if gm.starts else "the other coverable cells"
        raise MapError(source, f"{len(lost)} coverable cell(s) unreachable from {what}, first here "
                               f"({POCKETS_HINT})", **gm.place(r, c))


def check_actions(gm: GridMap, actions: int) -> None:
    """Raise :class:`MapError` when a coverable cell is reachable only by diagonal moves and the task has
    fewer than 8 actions (:func:`parse_map` validated the map with diagonal moves)."""
    if actions >= 8:
        return
    lost = np.argwhere(gm.unreachable(diagonal=False))
    if len(lost):
        r, c = (int(v) for v in lost[0])
        raise MapError(gm.source or gm.name,
                       f"{len(lost)} coverable cell(s) reachable only by diagonal moves, and the task has {actions} "
                       f"actions, first here (use 8 actions, or {POCKETS_HINT})",
                       **gm.place(r, c))


def _finish(obstacle: np.ndarray, nfz: np.ndarray, starts: list[tuple[int, int]], source: str, name: str,
            text: str | None, pockets: str, origin: tuple[int, int] = (0, 0), corner: int = 0) -> GridMap:
    """The validated :class:`GridMap` of these cells: pockets dropped (``pockets="obstacle"``), ``corner``
    start cells placed when asked, then every check. ``text`` None: the map's own text (``to_text``)."""
    gm = GridMap(name, obstacle, nfz, tuple(starts), source, text or "", origin=origin)
    _check_has_coverable(gm, source)
    dropped = 0
    if pockets == "obstacle":
        obstacle, nfz, dropped = drop_pockets(obstacle, nfz, list(starts))
    if corner:
        starts = corner_starts(~obstacle, ~obstacle & ~nfz, corner)
    obstacle.setflags(write=False)
    nfz.setflags(write=False)
    gm = GridMap(name, obstacle, nfz, tuple(starts), source, text or "", dropped, origin)
    if text is None or dropped:
        gm = replace(gm, text=gm.to_text())
    _check_starts_not_walled(gm, source)
    _check_reachable(gm, source)
    return gm


# --------------------------------------------------------------------------------------------------
# Moving AI maps and scenarios
# --------------------------------------------------------------------------------------------------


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
    if not 1 <= n_starts <= 64:
        raise ValueError(f"n_starts must be in 1..64, got {n_starts}")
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


# --------------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------------


def parse_map(data: bytes | str, source: str = "<string>", name: str | None = None,
              pockets: str = "error") -> GridMap:
    """Parse and validate map text (or a Moving AI map, :func:`movingai_map` with its defaults); raise
    :class:`MapError` on the first problem found. ``pockets="obstacle"``: see :func:`drop_pockets`."""
    _check_pockets_rule(pockets)
    text = _check_decodes(data, source) if isinstance(data, bytes) else data
    if text.startswith("\ufeff"):  # a BOM from some editors
        text = text[1:]
    if is_movingai(text):
        return movingai_map(text, source, name, pockets=pockets)
    rows = _check_rows(text, source)
    _check_chars(rows, source)
    _check_side(len(rows), len(rows[0]), source)
    grid = np.array([list(r) for r in rows])
    starts = [(int(r), int(c)) for r, c in np.argwhere(grid == START)]
    return _finish(grid == OBSTACLE, grid == NFZ, starts, source, name or Path(source).stem, text, pockets)


def builtin_maps() -> list[str]:
    """Names of the maps shipped with uavbench (usable wherever a map is taken)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.txt"))


def max_map_bytes() -> int:
    """The most bytes a map file may hold: the largest Moving AI map read (whose crop must fit MAX_SIDE),
    with CRLF line ends, a BOM and room for its header, trailing blank lines and spaces. Anything longer is
    refused unread (``/dev/zero`` would otherwise fill memory)."""
    return 4 * max(MAX_SIDE, MOVINGAI_MAX_SIDE) * (max(MAX_SIDE, MOVINGAI_MAX_SIDE) + 2) + 4096


class FileRefused(ValueError):
    """A path that is not a small regular file; ``str(err)`` is the reason (without the path)."""


def read_regular_file(path: str | Path, limit: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes. A folder, FIFO, device or socket is refused
    without blocking (opened non-blocking, checked with ``fstat``), and at most ``limit + 1`` bytes are read,
    so a file that grows while read is refused too. Raises :class:`FileRefused` (or ``FileNotFoundError``)."""
    a = f"an {what}" if what[:1] in "aeiou" else f"a {what}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise FileRefused(f"is a directory, expected {a}") from None
        raise FileRefused(f"cannot read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise FileRefused(f"is a directory, expected {a}")
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(f"not a regular file (a device, FIFO or socket), expected {a}")
        if st.st_size > limit:
            raise FileRefused(f"{st.st_size:,} bytes, larger than any {what} ({limit:,} bytes at most)")
        chunks, n = [], 0
        while n <= limit:
            try:
                b = os.read(fd, min(1 << 16, limit + 1 - n))
            except OSError as exc:
                raise FileRefused(f"cannot read: {exc.strerror or exc}") from None
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > limit:
            raise FileRefused(f"more than {limit:,} bytes, larger than any {what}")
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_map_file(path: str | Path) -> bytes:
    """The bytes of a map file (:func:`read_regular_file` with :func:`max_map_bytes`); :class:`MapError`
    when it is missing, not a regular file or too large."""
    try:
        return read_regular_file(path, max_map_bytes(), "map file")
    except FileNotFoundError:
        known = ", ".join(builtin_maps())
        raise MapError(str(path), f"no such map file or built-in map (built-in: {known})") from None
    except FileRefused as exc:
        raise MapError(str(path), str(exc)) from None


def load_map(map_ref: str | Path | GridMap, pockets: str = "error") -> GridMap:
    """Load a map by built-in name (``"E1"``), by generator reference (``"maze:24:24:7"``, see
    :func:`generated_map`) or by path (text or Moving AI ``.map``); a :class:`GridMap` is returned as is. A
    path must be a regular file of at most :func:`max_map_bytes` (a folder, FIFO or device is refused
    without reading it). ``pockets``: see :func:`parse_map`; ``reachable:REF`` loads ``REF`` with
    ``pockets="obstacle"`` (:func:`with_unreachable`)."""
    if isinstance(map_ref, GridMap):
        return map_ref
    _check_pockets_rule(pockets)
    ref = str(map_ref)
    if ref.startswith(REACHABLE_PREFIX):  # the reachable part of the map named after the prefix
        ref, pockets = ref[len(REACHABLE_PREFIX):], "obstacle"
    if not ref or "\x00" in ref:
        raise MapError(repr(ref), "not a map name or path")
    if ref.split(":", 1)[0] in GENERATORS:
        return generated_map(ref)
    builtin = BUILTIN_DIR / f"{ref}.txt"
    if "/" not in ref and "\\" not in ref and not ref.endswith(".txt") and _exists(builtin):
        return parse_map(read_map_file(builtin), source=f"builtin:{ref}", name=ref)
    return parse_map(read_map_file(ref), source=ref, name=Path(ref).stem, pockets=pockets)


def with_unreachable(map_ref: str, rule: str) -> str:
    """The map reference a task with this ``unreachable`` rule holds: ``map_ref`` for ``error``,
    ``reachable:map_ref`` for ``ignore`` (:data:`REACHABLE_PREFIX`; given twice it stays one prefix)."""
    if rule not in UNREACHABLE_RULES:
        raise ValueError(f"unreachable must be one of {', '.join(UNREACHABLE_RULES)}, got {rule!r}")
    ref = str(map_ref)
    if rule == "error" or ref.startswith(REACHABLE_PREFIX):
        return ref
    return REACHABLE_PREFIX + ref


def map_file_of(map_ref: str) -> str:
    """The file (or built-in name, or generator reference) a map reference reads: ``map_ref`` without
    :data:`REACHABLE_PREFIX`."""
    ref = str(map_ref)
    return ref[len(REACHABLE_PREFIX):] if ref.startswith(REACHABLE_PREFIX) else ref


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # a name too long for the filesystem, say: not a built-in map
        return False


def map_digest(map_ref: str | Path | GridMap) -> str:
    """A short hash of a map's content (its validated grid, not its path or file name): records and model
    caches key on it, so editing a map file reruns what used it."""
    import hashlib

    gm = load_map(map_ref)
    return hashlib.sha256(gm.to_text().encode()).hexdigest()[:16]


def check_starts(gm: GridMap, n_uavs: int, actions: int = 4) -> None:
    """Raise :class:`MapError` when the map has start cells but fewer than ``n_uavs`` of them, fewer
    coverable cells than UAVs, or cells only diagonal moves reach and the task has fewer than 8 actions."""
    if gm.starts and len(gm.starts) < n_uavs:
        raise MapError(gm.source or gm.name,
                       f"{len(gm.starts)} start cell(s) but {n_uavs} UAVs requested")
    if n_uavs > gm.n_coverable:
        raise MapError(gm.source or gm.name, f"{n_uavs} UAVs but only {gm.n_coverable} coverable cells")
    check_actions(gm, actions)


def _finish_generated(free: np.ndarray, nfz: np.ndarray, n_starts: int, label: str) -> GridMap:
    """A generated map from its free and no-fly cells: cells cut off from the first coverable cell become
    obstacles (connected by construction), and ``n_starts`` start cells go on the first free cells."""
    cov = free & ~nfz
    first = tuple(int(v) for v in np.argwhere(cov)[0])
    reach = reachable_from(free, [first])  # type: ignore[list-item]
    grid = np.full(free.shape, OBSTACLE)
    grid[free & reach] = FREE
    grid[nfz & reach] = NFZ
    for r, c in np.argwhere(grid == FREE)[:n_starts]:
        grid[r, c] = START
    text = "\n".join("".join(row) for row in grid) + "\n"
    return parse_map(text, source=f"generated:{label}", name=label)


def maze_map(height: int, width: int, seed: int, braid: float = 0.3, nfz_density: float = 0.02,
             n_starts: int = 8, name: str | None = None) -> GridMap:
    """A random maze like E3: corridors one cell wide carved by a depth-first search between the cells of even
    row and column, then a fraction ``braid`` of the walls left between two corridors knocked through (loops,
    fewer dead ends); the top row is a free start row, a few no-fly cells are dropped on corridors, and
    ``n_starts`` start cells go on the first coverable cells. Connected by construction (cells cut off by
    no-fly zones become obstacles, as in :func:`random_map`); the same seed gives the same map."""
    rng = np.random.default_rng(seed)
    free = np.zeros((height, width), bool)
    nodes = [(r, c) for r in range(0, height, 2) for c in range(0, width, 2)]
    seen = {nodes[0]}
    stack = [nodes[0]]
    free[nodes[0]] = True
    while stack:  # iterative depth-first carving
        r, c = stack[-1]
        nxt = [(r + dr, c + dc) for dr, dc in ((2, 0), (-2, 0), (0, 2), (0, -2))
               if 0 <= r + dr < height and 0 <= c + dc < width and (r + dr, c + dc) not in seen]
        if not nxt:
            stack.pop()
            continue
        nr, nc = nxt[int(rng.integers(len(nxt)))]
        free[(r + nr) // 2, (c + nc) // 2] = free[nr, nc] = True
        seen.add((nr, nc))
        stack.append((nr, nc))
    for r in range(height):  # braid: open walls that separate two corridor cells
        for c in range(width):
            if free[r, c]:
                continue
            between = (0 < r < height - 1 and free[r - 1, c] and free[r + 1, c]) or \
                      (0 < c < width - 1 and free[r, c - 1] and free[r, c + 1])
            if between and rng.random() < braid:
                free[r, c] = True
    free[0] = True  # the start row
    nfz = free & (rng.random((height, width)) < nfz_density)
    nfz[0] = False
    return _finish_generated(free, nfz, n_starts, name or f"maze{height}x{width}_s{seed}")


def random_map(height: int, width: int, seed: int, obstacle_density: float = 0.2,
               nfz_density: float = 0.03, n_starts: int = 8, name: str | None = None) -> GridMap:
    """A random connected map: obstacles and NFZ cells dropped at random, then cells cut off from the
    largest component are made obstacles, and ``n_starts`` start cells placed in row-major order on the
    first coverable cells. The same seed gives the same map."""
    rng = np.random.default_rng(seed)
    u = rng.random((height, width))
    obstacle = u < obstacle_density
    nfz = (u >= obstacle_density) & (u < obstacle_density + nfz_density)
    passable = ~obstacle
    # keep the largest 4-connected component of coverable cells
    cov = passable & ~nfz
    best = np.zeros_like(cov)
    todo = cov.copy()
    while todo.any():
        r, c = (int(v) for v in np.argwhere(todo)[0])
        comp = reachable_from(passable, [(r, c)]) & cov
        todo &= ~comp
        if comp.sum() > best.sum():
            best = comp
    reach = reachable_from(passable, [tuple(int(v) for v in np.argwhere(best)[0])])  # type: ignore[list-item]
    obstacle = obstacle | ~reach
    nfz = nfz & reach
    grid = np.full((height, width), FREE)
    grid[obstacle] = OBSTACLE
    grid[nfz] = NFZ
    free = np.argwhere(grid == FREE)
    for r, c in free[:n_starts]:
        grid[r, c] = START
    text = "\n".join("".join(row) for row in grid) + "\n"
    label = name or f"random{height}x{width}_s{seed}"
    return parse_map(text, source=f"generated:{label}", name=label)


def rooms_map(height: int, width: int, seed: int, min_room: int = 3, max_room: int = 8, nfz_density: float = 0.02,
              n_starts: int = 8, name: str | None = None) -> GridMap:
    """Rooms and doors (like the MAPF benchmark's room maps), by recursive division: a chamber wider or
    taller than ``max_room`` (or, at random, one of at least ``2 * min_room + 1``) is split by a wall one
    cell thick with one door (two in a long wall, for loops); a wall is never put where it would close a
    door of its chamber's walls, so the map is connected by construction. A few no-fly cells are dropped
    (cells they cut off become obstacles, as in :func:`random_map`) and ``n_starts`` start cells go on the
    first coverable cells. The same seed gives the same map."""
    rng = np.random.default_rng(seed)
    free = np.ones((height, width), bool)
    doors: set[tuple[int, int]] = set()
    stack = [(0, 0, height - 1, width - 1)]  # chambers, inclusive free bounds
    while stack:
        r0, c0, r1, c1 = stack.pop()
        h, w = r1 - r0 + 1, c1 - c0 + 1
        can_h, can_w = h >= 2 * min_room + 1, w >= 2 * min_room + 1
        if not (can_h or can_w) or (max(h, w) <= max_room and rng.random() < 0.5):
            continue
        horizontal = can_h and (not can_w or h > w or (h == w and rng.random() < 0.5))
        lo, hi, a0, a1 = (r0, r1, c0, c1) if horizontal else (c0, c1, r0, r1)
        # a wall at k runs from a0 to a1; it must not end against a door of the chamber's walls
        ks = [k for k in range(lo + min_room, hi - min_room + 1)
              if not ({(k, a0 - 1), (k, a1 + 1)} if horizontal else {(a0 - 1, k), (a1 + 1, k)}) & doors]
        if not ks:
            continue
        k = ks[int(rng.integers(len(ks)))]
        n_doors = 2 if a1 - a0 + 1 >= 3 * max_room else 1
        at = rng.choice(np.arange(a0, a1 + 1), size=n_doors, replace=False)
        if horizontal:
            free[k, a0:a1 + 1] = False
            cells = [(k, int(c)) for c in at]
            stack += [(r0, c0, k - 1, c1), (k + 1, c0, r1, c1)]
        else:
            free[a0:a1 + 1, k] = False
            cells = [(int(r), k) for r in at]
            stack += [(r0, c0, r1, k - 1), (r0, k + 1, r1, c1)]
        for d in cells:
            free[d] = True
            doors.add(d)
    nfz = free & (rng.random((height, width)) < nfz_density)
    for d in doors:  # a no-fly door would cut a room off
        nfz[d] = False
    return _finish_generated(free, nfz, n_starts, name or f"rooms{height}x{width}_s{seed}")


#: generated maps by reference ``KIND:H:W:SEED`` (usable wherever a map is taken: ``--map maze:24:24:7``)
GENERATORS: dict[str, Any] = {"random": random_map, "maze": maze_map, "rooms": rooms_map}
MAX_GENERATED_SIDE = 256


def generated_map(ref: str) -> GridMap:
    """The map a reference ``KIND:H:W:SEED`` names (``KIND`` one of :data:`GENERATORS`), 8 start cells."""
    kind, _, rest = ref.partition(":")
    try:
        h, w, seed = (int(v) for v in rest.split(":"))
    except ValueError:
        raise MapError(ref, f"expected {kind}:H:W:SEED with integers") from None
    if not (4 <= h <= MAX_GENERATED_SIDE and 4 <= w <= MAX_GENERATED_SIDE) or seed < 0:
        raise MapError(ref, f"sides must be in 4..{MAX_GENERATED_SIDE} and the seed >= 0")
    return GENERATORS[kind](h, w, seed, name=f"{kind}{h}x{w}_s{seed}")
