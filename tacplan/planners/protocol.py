"""The global planner protocol and the registry that picks an implementation by name.

Every global planner is constructed on a :class:`~tacplan.planners.costs.CostField` (ready
when constructed), answers :meth:`GlobalPlanner.plan` with a :class:`~tacplan.types.PlanResult`
and adopts a new version of the field with :meth:`GlobalPlanner.update` — D* Lite repairs
its search there (Koenig & Likhachev 2002); A* and RRT* (Karaman & Frazzoli 2011) just
switch fields. Planning outcomes (no path, blocked ends, budget exhausted) are statuses; bad
arguments (non-finite or off-map coordinates, invalid budgets) raise
:class:`~tacplan.errors.GeometryError` / :class:`~tacplan.errors.InputError`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from tacplan.errors import InputError
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField
from tacplan.planners.dstar_lite import DStarLitePlanner
from tacplan.planners.rrt_star import RRTStarPlanner
from tacplan.types import PlanResult


@runtime_checkable
class GlobalPlanner(Protocol):
    """A planner over one cost field; coordinates are world-frame metres."""

    name: str

    @property
    def field(self) -> CostField:
        """The cost field the next query plans on."""
        ...

    def update(self, field: CostField, changed: np.ndarray | None = None) -> None:
        """Plan on a newer version of the field (same or different geometry).

        ``changed``: flat indices of every cell whose cost may differ from the previous
        field (what :meth:`CostField.updated` reports); ``None`` lets the planner diff.
        """
        ...

    def plan(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> PlanResult:
        """A path from ``start_xy`` to ``goal_xy``, or a status saying why there is none."""
        ...


#: Implementations by the name users give (``--planner``, config): each takes
#: ``(field, *, budget_s=…, **options)``.
PLANNERS: dict[str, type] = {
    "astar": AStarPlanner,
    "dstar": DStarLitePlanner,
    "rrtstar": RRTStarPlanner,
}


def make_planner(name: str, field: CostField, **options) -> GlobalPlanner:
    """Construct the planner registered as ``name``; InputError for an unknown name."""
    try:
        cls = PLANNERS[name]
    except KeyError:
        raise InputError(f"planner {name!r}: must be one of {', '.join(PLANNERS)}") from None
    return cls(field, **options)
