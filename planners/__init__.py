"""Planners behind one interface (:class:`planners.base.Planner`) and their registry
(:mod:`planners.registry`: adding a planner is one line there)."""

from __future__ import annotations

from planners.base import OfflinePlanner, Planner
from planners.registry import PLANNERS, make_planner

__all__ = ["PLANNERS", "OfflinePlanner", "Planner", "make_planner"]
