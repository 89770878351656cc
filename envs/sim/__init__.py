"""The batched coverage simulator: ``B`` copies of one task advanced by one numpy ``step``.

Mechanics (paper section 3), per step and per copy:

1. Each UAV takes an action: a move to one of 4 (N/E/S/W) or 8 (+diagonals) neighbours, or hover
   (5-action set). ``IDLE`` (-1) is accepted too: it is what a finished offline plan does (stay, no
   penalty, hover energy); no policy can choose it. ``WAIT`` (-2), a planner's declared hold, is accepted
   too: the UAV stays where a stay is possible (a hover in the 5-action set, else a cell next to an
   obstacle or the border, where a blocked move holds it), counted in ``waits`` and rewarded as a hover;
   where no stay is possible it is a blocked move like any other (an obstacle collision).
2. A move off the map or into an obstacle is blocked: the UAV stays; an obstacle collision is counted.
3. Two UAVs that would end in the same cell, or swap cells, collide: both stay, both are counted. This is
   repeated until no conflict is left (a UAV that stays can block another one).
4. Each UAV's footprint (default its own cell) is covered; coverage is shared by the team. A step that
   ends on a cell that was covered before it is a revisit; entering a no-fly zone from outside is counted.
5. Energy: a move costs ``energy.move`` (``diagonal`` on a diagonal), plus a turn cost by the angle to the
   previous move; any step without a move costs ``energy.hover``.
6. The episode ends (``terminated``) when every coverable cell is covered, or (``truncated``) at ``i_max``.
7. With ``sensing`` = a radius ``r`` (an unknown map): after the reset and after every step, the
   (2r+1) x (2r+1) cells round every UAV are revealed to the copy's shared belief (:attr:`CoverageSim.belief`:
   free 0, no-fly 1, obstacle 2, unknown 3, the codes of observation channel 0), and every observation is
   computed from it. The move rules are the true map's: a move into an obstacle not yet revealed is blocked
   and counted as a collision like any other, and reveals it; since ``r >= 1`` the window holds every cell
   one move away, so a UAV always knows its neighbours before it moves.

Everything is vectorised over copies and UAVs: moves are one gather in a precomputed
(cell, action) -> cell table, conflicts are resolved with (B, U, U) comparisons.

=============  ============================================================================================
``scenario``   :class:`Scenario`: a task resolved against its map, the tables everyone shares, the bound
``simulator``  :class:`CoverageSim`: the state of ``B`` copies, ``reset``, ``step`` (numpy or compiled)
``observe``    the observations (whole map or ego window, the frontier channel)
``shield``     :func:`joint_move_rule`: a joint action rewritten so that no two UAVs collide (opt-in)
=============  ============================================================================================
"""


from envs.sim.scenario import (
    ACTION_HEADINGS,
    ACTION_NAMES,
    HEADING_NAMES,
    HEADINGS,
    IDLE,
    WAIT,
    Scenario,
    default_i_max,
)
from envs.sim.shield import joint_move_rule
from envs.sim.simulator import CoverageSim, StepResult, resolve_backend

__all__ = ["ACTION_HEADINGS", "ACTION_NAMES", "HEADINGS", "HEADING_NAMES", "IDLE", "WAIT", "CoverageSim", "Scenario",
           "StepResult", "default_i_max", "joint_move_rule", "resolve_backend"]
