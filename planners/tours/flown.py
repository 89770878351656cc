"""A flown plan (:class:`Schedule`): what :func:`planners.tours.schedule` and the flights of blocks
(:mod:`planners.blocks`) return, in a module of its own so that both import it without importing each other."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Schedule:
    """A flown plan: actions and what the scheduler saw while timing it."""

    actions: np.ndarray  #: (U, T) int, IDLE only after a UAV has finished
    full_step: int | None  #: the step at which every coverable cell was covered (None: not reached)
    covered: int  #: coverable cells covered
    waits: int  #: steps some UAV could not advance (a hold or a detour)
    bumps: int  #: holds against a wall or the border (``WAIT`` without a hover in the action set)
    forced: int  #: steps some UAV was boxed in and had to collide
    repaired: bool = False  #: re-timed by :func:`planners.flight_check.check_schedule` (it collided as timed)

    @property
    def makespan(self) -> float:
        return float(self.full_step) if self.full_step is not None else float("inf")

    @property
    def rank(self) -> tuple[float, int, int]:
        """Lower is better: the earlier full coverage, then fewer forced collisions, then (when neither covers
        everything by the step limit) more cells covered."""
        return self.makespan, self.forced, -self.covered
