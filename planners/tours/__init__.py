"""Tours: the encoding, decoding, objectives and collision-free timing shared by ``ga``, ``moead`` and ``darp``.

A plan is an ordered list of *target cells* per UAV (every coverable cell not seen from the starts is the
target of exactly one UAV), flown leg by leg along shortest paths. The evolutionary planners encode it as
one permutation of ``N + U - 1`` integers: ``0..N-1`` are targets, ``N..N+U-2`` are separators, and the
``k``-th run between separators is UAV ``k``'s tour (the classic multiple-TSP encoding). Every genome
covers every cell, so coverage can only be lost to the step limit ``i_max``.

=============  ===============================================================================================
``model``      :class:`TourModel`: the targets, distances and next hops towards them (avoiding no-fly zones
               where possible), ``decode`` / ``encode`` (genome <-> per-UAV target orders), ``evaluate``
               (objectives of a whole population at once, one compiled loop)
``construct``  constructive tours to start a population from (nearest-neighbour, greedy flight, insertion)
``operators``  inversion, relocation, swap, tail exchange, order crossover; each takes an explicit Generator
``schedule``   :func:`schedule`: per-UAV orders -> an (U, T) action array, collision-free under the
               simulator's rules, as named steps over a small state
``kernels``    the compiled loops (numba)
=============  ===============================================================================================

The size limits below are this package's attributes, read when used (so a test or a caller may lower them).

Objectives per genome (all minimised; legs are shortest-path lengths, so they ignore waits for other UAVs):

* ``uncovered``: targets reached after ``i_max`` (lost coverage), 0 for any plan that fits;
* ``makespan``: the longest UAV tour, in steps (mission time);
* ``energy``: moves x move energy + turns x turn energy (a turn counted on every heading change between
  one-step legs and once per longer leg), summed over UAVs;
* ``conflicts``: UAV-UAV conflicts (same cell or swap at one step) when the tours are flown as planned,
  with a finished UAV staying on its last cell; this is what :func:`schedule` must then resolve by waits.

:func:`schedule` flies the orders step by step with the simulator's rules: each UAV heads for the next
target of its tour not covered yet (targets seen on the way are skipped), preferring shortest-path moves
that keep its heading. Moves are committed in rounds by a fixed priority (the longest tour first): a move
is taken only into a cell no committed UAV will occupy, that no undecided UAV stands on, and never as a
swap. A UAV that cannot move waits: a declared hold (``WAIT``: a hover with 5 actions), else a sideways
step, else a hold against a wall or the border (``WAIT``: the simulator counts a wait, not a collision),
else a step back; a UAV that a
higher-priority one wants to pass steps aside first. So the flown plan has no UAV collisions unless a UAV
is boxed in on every side (then one is counted). A UAV whose tour is done lands (``IDLE`` for the rest of
the episode, never before), and others route around it.
"""


from __future__ import annotations

BIG = 10**6  #: distance of an unreachable pair
#: the most bytes the distance and next-hop tables of one :class:`TourModel` may take (3 bytes per
#: node x cell, after grouping targets into blocks): beyond it the tour planners refuse the task with one
#: line (no map of up to 256 x 256 needs that)
MAX_TABLE_BYTES = 2 * 2**30
#: past this many bytes of per-cell node tables the targets are grouped into blocks (planners/blocks.py):
#: maps up to about 128 x 128 keep one target per cell, larger ones plan on blocks of k x k cells
BLOCK_TABLE_BYTES = 768 * 2**20

# the submodules read the constants above from the package, so they come first
from planners.tours.construct import join_orders  # noqa: E402
from planners.tours.model import TourModel, check_size, node_bytes, table_bytes, table_dtype  # noqa: E402
from planners.tours.operators import (  # noqa: E402
    cx_ordered,
    mut_inversion,
    mut_relocate,
    mut_swap,
    mut_tail_exchange,
    mutate,
    mutate_batch,
)
from planners.tours.schedule import Schedule, first_idle_ok, schedule  # noqa: E402

__all__ = ["BIG", "BLOCK_TABLE_BYTES", "MAX_TABLE_BYTES", "Schedule", "TourModel", "check_size", "cx_ordered",
           "first_idle_ok", "join_orders", "mut_inversion", "mut_relocate", "mut_swap", "mut_tail_exchange",
           "mutate", "mutate_batch", "node_bytes", "schedule", "table_bytes", "table_dtype"]
