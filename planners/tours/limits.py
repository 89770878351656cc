"""The tour planners' size limits and the sizes they bound. The limits are this module's attributes, read when
used (``planners.tours.limits.BLOCK_TABLE_BYTES``), so a test or a caller may lower them."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.sim import Scenario

BIG = 10**6  #: distance of an unreachable pair
#: the most bytes the distance and next-hop tables of one :class:`~planners.tours.TourModel` may take (3 bytes
#: per node x cell, after grouping targets into blocks): beyond it the tour planners refuse the task with one
#: line (no map of up to 256 x 256 needs that)
MAX_TABLE_BYTES = 2 * 2**30
#: past this many bytes of per-cell node tables the targets are grouped into blocks (planners/blocks.py):
#: maps up to about 128 x 128 keep one target per cell, larger ones plan on blocks of k x k cells
BLOCK_TABLE_BYTES = 768 * 2**20


def table_dtype(sc: Scenario) -> Any:
    """The distance type of the node tables: uint16 while no shortest path can reach its sentinel (65535)."""
    return np.uint16 if int(np.count_nonzero(~sc.obstacle)) < np.iinfo(np.uint16).max else np.uint32


def node_bytes(sc: Scenario, n_targets: int) -> int:
    """Bytes of the distance and next-hop tables of ``n_targets`` targets and the starts."""
    return (n_targets + sc.U) * sc.HW * (np.dtype(table_dtype(sc)).itemsize + 1)
