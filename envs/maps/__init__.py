"""Grid maps: the plain-text format, Moving AI ``.map`` files, the validator, the built-in maps and generators.

Format (one row per line, all rows the same length)::

    .  free cell (to be covered)
    #  obstacle (blocks movement, not covered)
    N  no-fly zone (can be entered, each entry is penalised and counted; not covered)
    S  start cell (free, covered like ``.``)

UAV ``i`` starts on the ``i``-th ``S`` in row-major order. A map with no ``S`` gets seeded random starts
(see :meth:`envs.sim.Scenario.sample_starts`). Sides must lie in ``MIN_SIDE..MAX_SIDE``.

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

==============  ===========================================================================================
``grid``        the symbols, :class:`GridMap`, connectivity (pockets, corner starts) and the small checks
``load``        :func:`load_map` by name, generator reference or path; :func:`parse_map`; map references
``movingai``    Moving AI ``.map`` files and ``.scen`` start cells
``generators``  random, maze and rooms maps by seed (``KIND:H:W:SEED``)
``files``       reading a small regular file without blocking
``*.txt``       the built-in maps E1-E3
==============  ===========================================================================================
"""


from envs.maps.files import FileRefused, read_regular_file
from envs.maps.generators import GENERATORS, MAX_GENERATED_SIDE, generated_map, maze_map, random_map, rooms_map
from envs.maps.grid import (
    ALLOWED,
    FREE,
    MAX_SIDE,
    MIN_SIDE,
    NFZ,
    OBSTACLE,
    POCKET_RULES,
    POCKETS_HINT,
    REACHABLE_PREFIX,
    START,
    UNREACHABLE_RULES,
    GridMap,
    MapError,
    check_actions,
    corner_starts,
    drop_pockets,
    main_region,
    parse_text,
)
from envs.maps.load import (
    BUILTIN_DIR,
    STARTS_PREFIX,
    builtin_maps,
    check_starts,
    load_map,
    map_digest,
    map_file_bytes,
    map_file_of,
    max_map_bytes,
    parse_map,
    provided_maps,
    read_map_file,
    with_unreachable,
)
from envs.maps.movingai import (
    MAX_SCEN_BYTES,
    MOVINGAI_BLOCKED,
    MOVINGAI_MAX_SIDE,
    MOVINGAI_PASSABLE,
    N_STARTS,
    START_RULES,
    is_movingai,
    movingai_map,
    scen_starts,
)

__all__ = ["ALLOWED", "BUILTIN_DIR", "FREE", "GENERATORS", "MAX_GENERATED_SIDE", "MAX_SCEN_BYTES", "MAX_SIDE",
           "MIN_SIDE", "MOVINGAI_BLOCKED", "MOVINGAI_MAX_SIDE", "MOVINGAI_PASSABLE", "NFZ", "N_STARTS", "OBSTACLE",
           "POCKETS_HINT", "POCKET_RULES", "REACHABLE_PREFIX", "START", "STARTS_PREFIX", "START_RULES",
           "UNREACHABLE_RULES",
           "FileRefused", "GridMap", "MapError", "builtin_maps", "check_actions", "check_starts", "corner_starts",
           "drop_pockets", "generated_map", "is_movingai", "load_map", "main_region", "map_digest", "map_file_bytes",
           "map_file_of", "max_map_bytes", "maze_map", "movingai_map", "parse_map", "parse_text", "provided_maps",
           "random_map", "read_map_file",
           "read_regular_file", "rooms_map", "scen_starts", "with_unreachable"]
