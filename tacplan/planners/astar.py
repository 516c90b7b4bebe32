"""A* (Hart, Nilsson & Raphael 1968) on the cost field's 8-connected lattice.

The same graph as :mod:`tacplan.planners.dstar_lite` (see :mod:`tacplan.planners.costs` for the
edge cost ``step · (c(u) + c(v)) / 2`` and the no-corner-cutting rule), searched from scratch
on every query: the oracle of the tests and the baseline of the benches. Integer costs, a
consistent octile heuristic shrunk by 2^-16 (f-ties go toward the goal), heapq with lazy
deletion, a closed list. The path runs between cell centres, from the start's cell to the
goal's cell; its cost is exact in the lattice's integer units.
"""

from __future__ import annotations

import logging
import time
from heapq import heappop, heappush

import numpy as np

from tacplan.planners.costs import CostField, Lattice, check_budget, failed
from tacplan.types import PlanResult, PlanStatus

log = logging.getLogger(__name__)

_CHECK_EVERY = 1024  # expansions between budget checks


class AStarPlanner:
    """A* from scratch on a :class:`CostField`.

    ``budget_s`` (s, > 0, or None for unlimited) bounds each query's wall time and
    ``max_expansions`` its expanded cells; exceeding either gives ``PlanStatus.TIMEOUT``.
    Raises InputError on an invalid budget.
    """

    name = "astar"

    def __init__(self, field: CostField, *, budget_s: float | None = None,
                 max_expansions: int | None = None) -> None:
        self.budget_s = check_budget(budget_s)
        self.max_expansions = max_expansions
        self._field = field
        self._lat = Lattice(field)

    @property
    def field(self) -> CostField:
        """The cost field queries run on."""
        return self._field

    def update(self, field: CostField, changed: np.ndarray | None = None) -> None:
        """Plan on ``field`` from now on (A* keeps no search state to repair).

        ``changed``: flat indices of the cells whose cost may differ from the previous field
        (as :meth:`CostField.updated` reports them); ``None`` diffs the two fields.
        """
        if field.geometry == self._field.geometry:
            if changed is None:
                changed = field.changed_cells(self._field)
            self._lat.apply(field, changed)
        else:
            self._lat = Lattice(field)
        self._field = field

    def plan(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> PlanResult:
        """The cheapest 8-connected path from the start's cell to the goal's cell.

        Raises GeometryError / InputError for non-finite or off-map coordinates; blocked
        ends, unreachable goals and an exhausted budget are statuses.
        """
        t0 = time.perf_counter()
        f, lat = self._field, self._lat
        s, goal, refused = lat.ends(f, start_xy, goal_xy, t0)
        if refused is not None:
            return refused
        blocked = lat.blocked
        if s == goal:
            return lat.result(f, [s], 0, 0, t0)
        deadline = None if self.budget_s is None else t0 + self.budget_s
        max_exp = self.max_expansions
        n = lat.n
        inf = 1 << 62
        g = [inf] * n
        parent = [-1] * n
        closed = bytearray(n)
        ha, hd, xs, ys = lat.ha, lat.hd, lat.xs, lat.ys
        hax, hdg = lat.h_axial, lat.h_diag
        axial, diagonal = lat.axial, lat.diagonal
        gxp, gyp = xs[goal], ys[goal]
        sb = n.bit_length()
        mask = (1 << sb) - 1
        g[s] = 0
        heap = [s]
        expansions = 0
        found = False
        while heap:
            u = heappop(heap) & mask
            if closed[u]:
                continue
            closed[u] = 1
            if u == goal:
                found = True
                break
            expansions += 1
            if expansions % _CHECK_EVERY == 0:
                if deadline is not None and time.perf_counter() > deadline:
                    return failed(PlanStatus.TIMEOUT, expansions, t0)
                if max_exp is not None and expansions > max_exp:
                    return failed(PlanStatus.TIMEOUT, expansions, t0)
            gu = g[u]
            hau = ha[u]
            for off in axial:
                v = u + off
                if blocked[v] or closed[v]:
                    continue
                nv = gu + hau + ha[v]
                if nv < g[v]:
                    g[v] = nv
                    parent[v] = u
                    dx = xs[v] - gxp
                    if dx < 0:
                        dx = -dx
                    dy = ys[v] - gyp
                    if dy < 0:
                        dy = -dy
                    h = hax * (dx - dy) + hdg * dy if dx > dy else hax * (dy - dx) + hdg * dx
                    heappush(heap, ((nv + h) << sb) | v)
            hdu = hd[u]
            for off, sa, sb2 in diagonal:
                v = u + off
                if blocked[v] or closed[v] or blocked[u + sa] or blocked[u + sb2]:
                    continue
                nv = gu + hdu + hd[v]
                if nv < g[v]:
                    g[v] = nv
                    parent[v] = u
                    dx = xs[v] - gxp
                    if dx < 0:
                        dx = -dx
                    dy = ys[v] - gyp
                    if dy < 0:
                        dy = -dy
                    h = hax * (dx - dy) + hdg * dy if dx > dy else hax * (dy - dx) + hdg * dx
                    heappush(heap, ((nv + h) << sb) | v)
        if not found:
            return failed(PlanStatus.NO_PATH, expansions, t0)
        cells = [goal]
        while cells[-1] != s:
            cells.append(parent[cells[-1]])
        cells.reverse()
        return lat.result(f, cells, g[goal], expansions, t0)
