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

The size limits are :mod:`planners.tours.limits`' attributes, read when used (so a test or a caller may lower
them).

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
higher-priority one wants to pass steps aside first. So the schedule has no UAV collisions unless a UAV
is boxed in on every side (then it holds, which the simulator would count as a collision, and
:mod:`planners.flight_check` re-times the plan before it is flown). A UAV whose tour is done lands (``IDLE``
for the rest of the episode, never before), and others route around it.
"""


from __future__ import annotations

from planners.tours import limits
from planners.tours.construct import join_orders
from planners.tours.flown import Schedule
from planners.tours.limits import BIG, node_bytes, table_dtype
from planners.tours.model import TourModel, check_size, table_bytes
from planners.tours.operators import (
    cx_ordered,
    mut_inversion,
    mut_relocate,
    mut_swap,
    mut_tail_exchange,
    mutate,
    mutate_batch,
)
from planners.tours.schedule import first_idle_ok, schedule

__all__ = ["BIG", "Schedule", "TourModel", "check_size", "cx_ordered",
           "first_idle_ok", "join_orders", "limits", "mut_inversion", "mut_relocate", "mut_swap", "mut_tail_exchange",
           "mutate", "mutate_batch", "node_bytes", "schedule", "table_bytes", "table_dtype"]
