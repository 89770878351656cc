"""The map itself: the plain-text format's symbols, :class:`GridMap`, connectivity (pockets, corner starts)
and the validator's small named checks, each raising :class:`MapError` with the file, the line/column when
there is one, and the reason."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from itertools import islice
from pathlib import Path

import numpy as np

from envs.graph import NEIGH4, NEIGH8, bfs_order, reachable_from

MIN_SIDE, MAX_SIDE = 4, 256
FREE, OBSTACLE, NFZ, START = ".", "#", "N", "S"
ALLOWED = {FREE, OBSTACLE, NFZ, START}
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


def parse_text(text: str, source: str = "<string>", name: str | None = None, pockets: str = "error") -> GridMap:
    """Parse and validate the plain-text format (:mod:`envs.maps`; no BOM, no Moving AI header)."""
    rows = _check_rows(text, source)
    _check_chars(rows, source)
    _check_side(len(rows), len(rows[0]), source)
    grid = np.array([list(r) for r in rows])
    starts = [(int(r), int(c)) for r, c in np.argwhere(grid == START)]
    return _finish(grid == OBSTACLE, grid == NFZ, starts, source, name or Path(source).stem, text, pockets)
