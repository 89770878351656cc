"""Grid maps: the plain-text format, its validator, the built-in maps and a random map generator.

Format (one row per line, all rows the same length)::

    .  free cell (to be covered)
    #  obstacle (blocks movement, not covered)
    N  no-fly zone (can be entered, each entry is penalised and counted; not covered)
    S  start cell (free, covered like ``.``)

UAV ``i`` starts on the ``i``-th ``S`` in row-major order. A map with no ``S`` gets seeded random starts
(see :func:`envs.sim.sample_starts`). Sides must lie in ``MIN_SIDE..MAX_SIDE``.

Every check is a small named function that raises :class:`MapError` with the file, the line/column when
there is one, and the reason, so the CLI can print it as one line.
"""

from __future__ import annotations

import errno
import os
import stat
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

MIN_SIDE, MAX_SIDE = 4, 64
FREE, OBSTACLE, NFZ, START = ".", "#", "N", "S"
ALLOWED = {FREE, OBSTACLE, NFZ, START}
BUILTIN_DIR = Path(__file__).parent / "maps"

#: 4-neighbourhood used for connectivity checks (the smallest action set must be able to cover the map).
_NEIGH4 = ((-1, 0), (0, 1), (1, 0), (0, -1))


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


def _check_side(rows: list[str], source: str) -> None:
    h, w = len(rows), len(rows[0])
    for side, name in ((h, "height"), (w, "width")):
        if not MIN_SIDE <= side <= MAX_SIDE:
            raise MapError(source, f"{name} {side} outside the supported range {MIN_SIDE}..{MAX_SIDE}")


def _check_has_coverable(gm: GridMap, source: str) -> None:
    if gm.n_coverable == 0:
        raise MapError(source, "no coverable cell (every cell is an obstacle or a no-fly zone)")


def _check_starts_not_walled(gm: GridMap, source: str) -> None:
    h, w = gm.shape
    for r, c in gm.starts:
        if not any(0 <= r + dr < h and 0 <= c + dc < w and gm.passable[r + dr, c + dc] for dr, dc in _NEIGH4):
            raise MapError(source, "start cell is walled in (no passable neighbour)", line=r + 1, col=c + 1)


def reachable_from(passable: np.ndarray, sources: list[tuple[int, int]]) -> np.ndarray:
    """(H, W) bool: cells 4-connected to any source through passable cells."""
    h, w = passable.shape
    seen = np.zeros((h, w), bool)
    queue: deque[tuple[int, int]] = deque()
    for s in sources:
        if passable[s] and not seen[s]:
            seen[s] = True
            queue.append(s)
    while queue:
        r, c = queue.popleft()
        for dr, dc in _NEIGH4:
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and passable[nr, nc] and not seen[nr, nc]:
                seen[nr, nc] = True
                queue.append((nr, nc))
    return seen


def _check_reachable(gm: GridMap, source: str) -> None:
    cov = gm.coverable
    if gm.starts:
        sources = list(gm.starts)
    else:  # random starts land anywhere coverable: the coverable cells must form one component
        sources = [tuple(int(v) for v in np.argwhere(cov)[0])]  # type: ignore[list-item]
    seen = reachable_from(gm.passable, sources)  # type: ignore[arg-type]
    lost = np.argwhere(cov & ~seen)
    if len(lost):
        r, c = (int(v) for v in lost[0])
        what = "the start cells" if gm.starts else "the other coverable cells"
        raise MapError(source, f"{len(lost)} coverable cell(s) unreachable from {what}, first here",
                       line=r + 1, col=c + 1)


# --------------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------------


def parse_map(data: bytes | str, source: str = "<string>", name: str | None = None) -> GridMap:
    """Parse and validate map text; raise :class:`MapError` on the first problem found."""
    text = _check_decodes(data, source) if isinstance(data, bytes) else data
    if text.startswith("\ufeff"):  # a BOM from some editors
        text = text[1:]
    rows = _check_rows(text, source)
    _check_chars(rows, source)
    _check_side(rows, source)
    grid = np.array([list(r) for r in rows])
    starts = tuple((int(r), int(c)) for r, c in np.argwhere(grid == START))
    obstacle, nfz = grid == OBSTACLE, grid == NFZ
    obstacle.setflags(write=False)
    nfz.setflags(write=False)
    gm = GridMap(name or Path(source).stem, obstacle, nfz, starts, source, text)
    _check_has_coverable(gm, source)
    _check_starts_not_walled(gm, source)
    _check_reachable(gm, source)
    return gm


def builtin_maps() -> list[str]:
    """Names of the maps shipped with uavbench (usable wherever a map is taken)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.txt"))


def max_map_bytes() -> int:
    """The most bytes a map file may hold: the largest map with CRLF line ends, a BOM and room for trailing
    blank lines and spaces. Anything longer is refused unread (``/dev/zero`` would otherwise fill memory)."""
    return 4 * MAX_SIDE * (MAX_SIDE + 2) + 4096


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


def load_map(map_ref: str | Path | GridMap) -> GridMap:
    """Load a map by built-in name (``"E1"``), by generator reference (``"maze:24:24:7"``, see
    :func:`generated_map`) or by path; a :class:`GridMap` is returned as is. A path must be a regular file of
    at most :func:`max_map_bytes` (a folder, FIFO or device is refused without reading it)."""
    if isinstance(map_ref, GridMap):
        return map_ref
    ref = str(map_ref)
    if not ref or "\x00" in ref:
        raise MapError(repr(ref), "not a map name or path")
    if ref.split(":", 1)[0] in GENERATORS:
        return generated_map(ref)
    builtin = BUILTIN_DIR / f"{ref}.txt"
    if "/" not in ref and "\\" not in ref and not ref.endswith(".txt") and _exists(builtin):
        return parse_map(read_regular_file(builtin, max_map_bytes(), "map file"), source=f"builtin:{ref}", name=ref)
    path = Path(ref)
    try:
        data = read_regular_file(path, max_map_bytes(), "map file")
    except FileNotFoundError:
        known = ", ".join(builtin_maps())
        raise MapError(ref, f"no such map file or built-in map (built-in: {known})") from None
    except FileRefused as exc:
        raise MapError(ref, str(exc)) from None
    return parse_map(data, source=ref, name=path.stem)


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


def check_starts(gm: GridMap, n_uavs: int) -> None:
    """Raise :class:`MapError` when the map has start cells but fewer than ``n_uavs`` of them."""
    if gm.starts and len(gm.starts) < n_uavs:
        raise MapError(gm.source or gm.name,
                       f"{len(gm.starts)} start cell(s) but {n_uavs} UAVs requested")
    if n_uavs > gm.n_coverable:
        raise MapError(gm.source or gm.name, f"{n_uavs} UAVs but only {gm.n_coverable} coverable cells")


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
    cov = free & ~nfz
    first = tuple(int(v) for v in np.argwhere(cov)[0])
    reach = reachable_from(free, [first])  # type: ignore[list-item]
    grid = np.full((height, width), OBSTACLE)
    grid[free & reach] = FREE
    grid[nfz & reach] = NFZ
    for r, c in np.argwhere(grid == FREE)[:n_starts]:
        grid[r, c] = START
    text = "\n".join("".join(row) for row in grid) + "\n"
    label = name or f"maze{height}x{width}_s{seed}"
    return parse_map(text, source=f"generated:{label}", name=label)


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
    cov = free & ~nfz
    first = tuple(int(v) for v in np.argwhere(cov)[0])
    reach = reachable_from(free, [first])  # type: ignore[list-item]
    grid = np.full((height, width), OBSTACLE)
    grid[free & reach] = FREE
    grid[nfz & reach] = NFZ
    for r, c in np.argwhere(grid == FREE)[:n_starts]:
        grid[r, c] = START
    text = "\n".join("".join(row) for row in grid) + "\n"
    label = name or f"rooms{height}x{width}_s{seed}"
    return parse_map(text, source=f"generated:{label}", name=label)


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
