"""Loading maps by name, generator reference or path, and the map references tasks hold (``reachable:REF``,
``starts:N:REF``)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from envs.config import MAX_UAVS
from envs.maps.files import FileRefused, overlaid, read_regular_file
from envs.maps.generators import GENERATORS, generated_map
from envs.maps.grid import (
    MAX_SIDE,
    REACHABLE_PREFIX,
    UNREACHABLE_RULES,
    GridMap,
    MapError,
    _check_decodes,
    _check_pockets_rule,
    check_actions,
    parse_text,
)
from envs.maps.movingai import MOVINGAI_MAX_SIDE, is_movingai, movingai_map

STARTS_PREFIX = "starts:"
"""``starts:N:REF``: the map ``REF`` with ``N`` start cells, for the maps whose start cells come from a rule (a
Moving AI ``.map`` file: ``N`` corner starts; a generated map: ``N`` cells on the first free cells)."""

BUILTIN_DIR = Path(__file__).parent
"""The built-in maps (E1-E3): the ``.txt`` files of this package."""

_PROVIDED: dict[str, bytes] = {}
"""Map files given by content (:func:`provided_maps`), by the reference a task names them with."""


@contextmanager
def provided_maps(files: Mapping[str, bytes]) -> Iterator[None]:
    """Within the block, the map files named in ``files`` (by the reference a task uses, as
    :func:`map_file_of` gives it) are read from these bytes, not from disk: a task run on another machine
    carries its maps' content, since the paths it names need not exist there (:func:`map_file_bytes`)."""
    with overlaid(_PROVIDED, files):
        yield


def map_file_bytes(map_ref: str) -> tuple[str, bytes] | None:
    """The file a map reference reads and its bytes, what a task carries for :func:`provided_maps`; None
    for a built-in map or a generator reference (every machine has those)."""
    ref = map_file_of(map_ref)
    if not ref or ref.split(":", 1)[0] in GENERATORS or _builtin(ref) is not None:
        return None
    data = _PROVIDED.get(ref)
    return ref, read_map_file(ref) if data is None else data


def _builtin(ref: str) -> Path | None:
    """The file of the built-in map ``ref`` (None: ``ref`` is not a built-in name)."""
    builtin = BUILTIN_DIR / f"{ref}.txt"
    if "/" not in ref and "\\" not in ref and not ref.endswith(".txt") and _exists(builtin):
        return builtin
    return None


def parse_map(data: bytes | str, source: str = "<string>", name: str | None = None,
              pockets: str = "error", n_starts: int | None = None) -> GridMap:
    """Parse and validate map text (or a Moving AI map, :func:`movingai_map` with its defaults, ``n_starts``
    corner starts when given); raise :class:`MapError` on the first problem found. ``pockets="obstacle"``: see
    :func:`drop_pockets`."""
    _check_pockets_rule(pockets)
    text = _check_decodes(data, source) if isinstance(data, bytes) else data
    if text.startswith("\ufeff"):  # a BOM from some editors
        text = text[1:]
    if is_movingai(text):
        if n_starts is None:
            return movingai_map(text, source, name, pockets=pockets)
        return movingai_map(text, source, name, n_starts=n_starts, pockets=pockets)
    if n_starts is not None:
        raise MapError(source, f"{STARTS_PREFIX}N applies to Moving AI maps and generated maps; the start cells "
                               "of a text map are its S cells")
    return parse_text(text, source, name, pockets)


def _starts_prefix(ref: str) -> tuple[str, int | None]:
    """``ref`` without a ``starts:N:`` prefix, and ``N`` (None: no prefix)."""
    if not ref.startswith(STARTS_PREFIX):
        return ref, None
    n, _, rest = ref[len(STARTS_PREFIX):].partition(":")
    if not (n.isdigit() and 1 <= int(n) <= MAX_UAVS) or not rest:
        raise MapError(ref, f"expected {STARTS_PREFIX}N:MAP with N in 1..{MAX_UAVS}")
    return rest, int(n)


def builtin_maps() -> list[str]:
    """Names of the maps shipped with uavbench (usable wherever a map is taken)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.txt"))


def max_map_bytes() -> int:
    """The most bytes a map file may hold: the largest Moving AI map read (whose crop must fit MAX_SIDE),
    with CRLF line ends, a BOM and room for its header, trailing blank lines and spaces. Anything longer is
    refused unread (``/dev/zero`` would otherwise fill memory)."""
    return 4 * max(MAX_SIDE, MOVINGAI_MAX_SIDE) * (max(MAX_SIDE, MOVINGAI_MAX_SIDE) + 2) + 4096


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
    ref, n_starts = _starts_prefix(ref)
    if not ref or "\x00" in ref:
        raise MapError(repr(ref), "not a map name or path")
    if ref.split(":", 1)[0] in GENERATORS:
        return generated_map(ref) if n_starts is None else generated_map(ref, n_starts)
    builtin = _builtin(ref)
    if builtin is not None:
        return parse_map(read_map_file(builtin), source=f"builtin:{ref}", name=ref, n_starts=n_starts)
    data = _PROVIDED.get(ref)
    data = read_map_file(ref) if data is None else data
    return parse_map(data, source=ref, name=Path(ref).stem, pockets=pockets, n_starts=n_starts)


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
    :data:`REACHABLE_PREFIX` and :data:`STARTS_PREFIX`."""
    ref = str(map_ref)
    ref = ref[len(REACHABLE_PREFIX):] if ref.startswith(REACHABLE_PREFIX) else ref
    return _starts_prefix(ref)[0]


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
