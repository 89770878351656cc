"""Generated maps: random, maze and rooms maps by seed, and the map references ``KIND:H:W:SEED``
(:func:`generated_map`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.graph import reachable_from
from envs.maps.grid import FREE, NFZ, OBSTACLE, START, GridMap, MapError, parse_text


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
    return parse_text(text, source=f"generated:{label}", name=label)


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
    return parse_text(text, source=f"generated:{label}", name=label)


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


def generated_map(ref: str, n_starts: int = 8) -> GridMap:
    """The map a reference ``KIND:H:W:SEED`` names (``KIND`` one of :data:`GENERATORS`), ``n_starts`` start
    cells on the first free cells (8 unless the reference says ``starts:N:KIND:H:W:SEED``)."""
    kind, _, rest = ref.partition(":")
    try:
        h, w, seed = (int(v) for v in rest.split(":"))
    except ValueError:
        raise MapError(ref, f"expected {kind}:H:W:SEED with integers") from None
    if not (4 <= h <= MAX_GENERATED_SIDE and 4 <= w <= MAX_GENERATED_SIDE) or seed < 0:
        raise MapError(ref, f"sides must be in 4..{MAX_GENERATED_SIDE} and the seed >= 0")
    return GENERATORS[kind](h, w, seed, n_starts=n_starts, name=f"{kind}{h}x{w}_s{seed}")
