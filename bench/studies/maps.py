"""The generated maps the studies use (``uavbench studies maps``) and ``uavbench genmap``."""

from __future__ import annotations

from pathlib import Path

from bench.studies.definitions import MAPS, MAPS_DIR, StudyError
from planners.atomic import write_text


def generate_map(size: int, seed: int, out: str | Path, width: int | None = None, obstacles: float = 0.2,
                 nfz: float = 0.03, starts: int = 8, kind: str = "random") -> Path:
    """Write :func:`envs.maps.random_map` (``kind="random"``) or :func:`envs.maps.maze_map` (``"maze"``;
    ``obstacles`` is unused) as a map file, atomically; the same arguments give the same file."""
    from envs.maps import MAX_SIDE, MIN_SIDE, maze_map, parse_map, random_map

    width = width or size
    for what, v in (("size", size), ("width", width)):
        if not MIN_SIDE <= v <= MAX_SIDE:
            raise StudyError(f"--{what} {v}: must be in {MIN_SIDE}..{MAX_SIDE}")
    if not (0 <= obstacles < 1 and 0 <= nfz < 1 and obstacles + nfz < 1):
        raise StudyError(f"densities --obstacles {obstacles} --nfz {nfz}: each in [0, 1), sum below 1")
    if starts < 0:
        raise StudyError(f"--starts {starts}: must be >= 0")
    if seed < 0:
        raise StudyError(f"--seed {seed}: must be >= 0")
    if kind == "maze":
        gm = maze_map(size, width, seed, nfz_density=nfz, n_starts=starts)
    else:
        gm = random_map(size, width, seed, obstacle_density=obstacles, nfz_density=nfz, n_starts=starts)
    text = gm.to_text()
    parse_map(text, source=str(out))  # the file must load
    return write_text(out, text)


def write_maps(directory: Path = MAPS_DIR) -> list[Path]:
    return [generate_map(h, seed, directory / name, width=w) for name, h, w, seed in MAPS]
