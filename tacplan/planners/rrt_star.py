"""RRT* (Karaman & Frazzoli, IJRR 2011) through OMPL, on the shared cost field.

The only module of tacplan that imports ``ompl``. Planners: ``"rrtstar"`` (RRTstar with radius
rewiring, ``setKNearest(False)``: the best cost at every budget tried here), ``"informed"``
(InformedRRTstar, Gammell et al. 2014) and ``"bitstar"`` (BIT*, Gammell et al. 2015). State
space ``"r2"`` (x, y) or ``"se2"`` (x, y, yaw; the yaw is free and dropped from the returned
path — the footprint is already in the inflated lethal mask).

**Objective.** The cost of a path is ``∫ c(x) ds``, the line integral of the cell cost —
its length plus the integral of the extra cost ``c − 1`` (memory, unknown cells): the same
quantity the grid planners minimise, so costs compare directly. On a uniform field (every
free cell costs 1) that is OMPL's C++ path length objective. Otherwise a
``PathLengthOptimizationObjective`` subclass overrides ``motionCost`` (midpoint samples every
``cost_step_m``, two cells by default, to stay at a few µs per call) and
``motionCostHeuristic`` (the straight-line distance, a lower bound since ``c ≥ 1``) — a
Python ``stateCost`` override is ignored by OMPL (REFERENCE.md). The reported cost is
recomputed exactly as the grid planners' (:meth:`CostField.line_integral`).

**Validity.** A state is valid when the four corners of the square of half-width r/4 around
it lie in non-lethal cells of the inflated mask; motions are checked every r/4. Any point of
a checked motion is then within r/8 of a checked state, so no accepted motion enters a lethal
cell (a cell overlapping such a square contains one of its corners). A start or goal closer
than r/4 to a lethal cell is replaced by its cell centre in the OMPL problem and joined to it
by a straight segment inside its own (free, convex) cell. The returned path is re-checked by
point samples every r/8 (:meth:`CostField.polyline_clear`).

**Budget.** ``budget_s`` (> 0, required) is split: 90 % for ``solve``, the rest for path
simplification (shortcutting), whose result is kept only if it stays valid and is no more
expensive. ``max_iterations`` optionally
stops earlier. On a uniform field a valid straight segment from start to goal is returned at
once (it is optimal). No exact solution within the budget is ``TIMEOUT``; a goal outside the start's
4-connected free component is ``NO_PATH`` without sampling.

**Seeding.** OMPL seeds every new random generator from one process-wide generator;
``ompl.util.RNG.setSeed(seed)`` is called before each query builds its planner (OMPL logs an
error for a re-seed, muted here), so a query with ``max_iterations`` is reproducible within
and across processes. With a time budget the iteration count, hence the result, depends on
the machine's speed.

No OMPL object outlives a query (nanobind reports objects left in module globals at exit).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou
from scipy.ndimage import label

from tacplan.errors import InputError
from tacplan.planners.costs import CostField, check_budget, failed
from tacplan.types import Path, PlanResult, PlanStatus

log = logging.getLogger(__name__)

ALGORITHMS = ("rrtstar", "informed", "bitstar")
SPACES = ("r2", "se2")
_LETHAL_COST = 1e9  # per metre, for motion-cost samples in lethal cells (never accepted)
_SOLVE_SHARE = 0.9


class _CellCostObjective(ob.PathLengthOptimizationObjective):
    """``∫ c ds`` by midpoint samples; heuristic = straight-line distance (a lower bound)."""

    def __init__(self, si, field: CostField, step_m: float, se2: bool) -> None:
        super().__init__(si)
        g = field.geometry
        self._c = np.where(field.lethal, _LETHAL_COST, field.cost).ravel().tolist()
        self._nx, self._ny = g.nx, g.ny
        self._ox, self._oy = g.origin_x_m, g.origin_y_m
        self._inv = 1.0 / g.resolution_m
        self._inv_step = 1.0 / step_m
        self._se2 = se2

    def _xy(self, s) -> tuple[float, float]:
        return (s.getX(), s.getY()) if self._se2 else (s[0], s[1])

    def motionCost(self, s1, s2):  # OMPL override
        x1, y1 = self._xy(s1)
        x2, y2 = self._xy(s2)
        dx, dy = x2 - x1, y2 - y1
        length = math.hypot(dx, dy)
        n = int(length * self._inv_step) + 1
        c, nx, ny, inv = self._c, self._nx, self._ny, self._inv
        fx, fy = (x1 - self._ox) * inv, (y1 - self._oy) * inv
        ddx, ddy = dx * inv / n, dy * inv / n
        acc = 0.0
        for k in range(n):
            t = k + 0.5
            ix = int(fx + ddx * t)
            iy = int(fy + ddy * t)
            ix = 0 if ix < 0 else (nx - 1 if ix >= nx else ix)
            iy = 0 if iy < 0 else (ny - 1 if iy >= ny else iy)
            acc += c[iy * nx + ix]
        return ob.Cost(acc * length / n)

    def motionCostHeuristic(self, s1, s2):  # OMPL override
        x1, y1 = self._xy(s1)
        x2, y2 = self._xy(s2)
        return ob.Cost(math.hypot(x2 - x1, y2 - y1))


def _validity(field: CostField, se2: bool):
    """The conservative point test of the module doc, as a callable returning a bool."""
    g = field.geometry
    lethal = field.lethal.ravel().tolist()
    nx, ny = g.nx, g.ny
    ox, oy, inv = g.origin_x_m, g.origin_y_m, 1.0 / g.resolution_m
    q = 0.25 * (1.0 - 1e-9)

    def valid_xy(x: float, y: float) -> bool:
        fx, fy = (x - ox) * inv, (y - oy) * inv
        if not (fx - q >= 0.0 and fy - q >= 0.0 and fx + q < nx and fy + q < ny):
            return False
        ix0, ix1 = int(fx - q), int(fx + q)
        r0, r1 = int(fy - q) * nx, int(fy + q) * nx
        return not (lethal[r0 + ix0] or lethal[r0 + ix1] or lethal[r1 + ix0]
                    or lethal[r1 + ix1])

    if se2:
        return valid_xy, lambda s: valid_xy(s.getX(), s.getY())
    return valid_xy, lambda s: valid_xy(s[0], s[1])


def _segment_valid(valid_xy, a: tuple[float, float], b: tuple[float, float],
                   step_m: float) -> bool:
    """The conservative test at both ends and every ``step_m`` between (as OMPL checks)."""
    n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step_m))
    return all(valid_xy(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
               for k in range(n + 1))


class RRTStarPlanner:
    """Sampling-based optimal planning with OMPL on a :class:`CostField` (see module doc).

    ``algorithm`` in :data:`ALGORITHMS`; ``space`` in :data:`SPACES`; ``budget_s`` > 0 (s);
    ``seed`` ≥ 1 for OMPL's generator; ``max_iterations`` (or None); ``range_m`` the
    steering range (None: OMPL's default, 20 % of the space extent); ``simplify`` whether to
    shortcut the solution; ``cost_step_m`` the motion-cost sampling step (None: 2 cells).
    Raises InputError on an invalid option.
    """

    name = "rrtstar"

    def __init__(self, field: CostField, *, budget_s: float | None = 0.5,
                 algorithm: str = "rrtstar", space: str = "r2", seed: int = 1,
                 max_iterations: int | None = None, range_m: float | None = None,
                 simplify: bool = True, cost_step_m: float | None = None) -> None:
        self.budget_s = check_budget(budget_s, required=True)
        if algorithm not in ALGORITHMS:
            raise InputError(f"RRT* algorithm {algorithm!r}: must be one of "
                             f"{', '.join(ALGORITHMS)}")
        if space not in SPACES:
            raise InputError(f"RRT* space {space!r}: must be one of {', '.join(SPACES)}")
        if not (isinstance(seed, int) and seed >= 1):
            raise InputError(f"RRT* seed {seed!r}: must be an integer >= 1")
        if max_iterations is not None and max_iterations < 1:
            raise InputError(f"RRT* max_iterations {max_iterations!r}: must be >= 1")
        if range_m is not None and not (math.isfinite(range_m) and range_m > 0):
            raise InputError(f"RRT* range_m {range_m!r}: must be finite and > 0")
        if cost_step_m is not None and not (math.isfinite(cost_step_m) and cost_step_m > 0):
            raise InputError(f"RRT* cost_step_m {cost_step_m!r}: must be finite and > 0")
        self.algorithm = algorithm
        self.space = space
        self.seed = seed
        self.max_iterations = max_iterations
        self.range_m = range_m
        self.simplify = simplify
        self.cost_step_m = cost_step_m
        self._field = field
        self._components = label(~field.lethal)[0]

    @property
    def field(self) -> CostField:
        """The cost field queries run on."""
        return self._field

    def update(self, field: CostField, changed: np.ndarray | None = None) -> None:
        """Plan on ``field`` from now on (each query builds its tree from scratch, so the
        ``changed`` cells are not needed)."""
        self._field = field
        self._components = label(~field.lethal)[0]

    def plan(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> PlanResult:
        """An any-angle path from ``start_xy`` to ``goal_xy`` (world frame, m).

        Raises GeometryError / InputError for non-finite or off-map coordinates; blocked
        ends, disconnected goals and an exhausted budget are statuses.
        """
        t0 = time.perf_counter()
        f = self._field
        sx, sy = f.locate(*start_xy, what="start")
        gx, gy = f.locate(*goal_xy, what="goal")
        start = (float(start_xy[0]), float(start_xy[1]))
        goal = (float(goal_xy[0]), float(goal_xy[1]))
        if f.lethal[sy, sx]:
            return failed(PlanStatus.START_BLOCKED, 0, t0)
        if f.lethal[gy, gx]:
            return failed(PlanStatus.GOAL_BLOCKED, 0, t0)
        if self._components[sy, sx] != self._components[gy, gx]:
            return failed(PlanStatus.NO_PATH, 0, t0)
        if (sx, sy) == (gx, gy):
            return self._result([start, goal], 0, t0)
        valid_xy, _ = _validity(f, self.space == "se2")
        ompl_start = start if valid_xy(*start) else f.cell_centre(sx, sy)
        ompl_goal = goal if valid_xy(*goal) else f.cell_centre(gx, gy)
        if f.uniform and _segment_valid(valid_xy, start, goal, f.geometry.resolution_m / 4):
            return self._result([start, goal], 0, t0)  # the straight line is optimal
        pts, iterations, solved = self._solve(ompl_start, ompl_goal, t0)
        if not solved:
            return failed(PlanStatus.TIMEOUT, iterations, t0)
        if ompl_start != start:
            pts = [start, *pts]
        if ompl_goal != goal:
            pts = [*pts, goal]
        return self._result(pts, iterations, t0)

    def _result(self, pts: list[tuple[float, float]], iterations: int,
                t0: float) -> PlanResult:
        path = Path(np.asarray(pts, dtype=np.float64))
        return PlanResult(PlanStatus.OK, path, self._field.line_integral(path.points),
                          path.length_m, iterations, (time.perf_counter() - t0) * 1e3)

    def _solve(self, start: tuple[float, float], goal: tuple[float, float],
               t0: float) -> tuple[list[tuple[float, float]], int, bool]:
        """Build the OMPL problem, solve, simplify; every OMPL object dies with this call."""
        f = self._field
        g = f.geometry
        se2 = self.space == "se2"
        level = ou.getLogLevel()
        x0, y0, x1, y1 = g.bounds
        if se2:
            space = ob.SE2StateSpace()
            bounds = ob.RealVectorBounds(2)
        else:
            space = ob.RealVectorStateSpace(2)
            bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, x0)
        bounds.setHigh(0, x1)
        bounds.setLow(1, y0)
        bounds.setHigh(1, y1)
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        _, valid_state = _validity(f, se2)
        si.setStateValidityChecker(valid_state)
        si.setStateValidityCheckingResolution(g.resolution_m / 4 / space.getMaximumExtent())
        si.setup()
        s_state, g_state = space.allocState(), space.allocState()
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        for st, (x, y) in ((s_state, start), (g_state, goal)):
            if se2:
                st.setXY(x, y)
                st.setYaw(yaw)
            else:
                st[0], st[1] = x, y
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(s_state, g_state)
        if f.uniform and not se2:
            obj = ob.PathLengthOptimizationObjective(si)
        else:
            step = self.cost_step_m if self.cost_step_m is not None else 2 * g.resolution_m
            obj = _CellCostObjective(si, f, step, se2)
        pdef.setOptimizationObjective(obj)
        # Re-seed OMPL's seed generator before the planner creates its generators.
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(self.seed)
        ou.setLogLevel(ou.LOG_WARN)
        if self.algorithm == "bitstar":
            planner = og.BITstar(si)
        else:
            planner = (og.RRTstar if self.algorithm == "rrtstar" else og.InformedRRTstar)(si)
            planner.setKNearest(False)
            if self.range_m is not None:
                planner.setRange(self.range_m)
        planner.setProblemDefinition(pdef)
        planner.setup()
        remaining = self.budget_s - (time.perf_counter() - t0)
        solve_end = time.perf_counter() + max(remaining, 0.0) * _SOLVE_SHARE
        count = [0]
        max_it = self.max_iterations

        def stop() -> bool:
            count[0] += 1
            return (max_it is not None and count[0] > max_it) or \
                time.perf_counter() >= solve_end

        planner.solve(ob.PlannerTerminationCondition(stop))
        iterations = count[0]
        if not pdef.hasExactSolution():
            ou.setLogLevel(level)
            return [], iterations, False
        path = pdef.getSolutionPath()
        raw = self._points(path, se2)
        pts = raw
        if self.simplify and len(raw) > 2:
            left = max(self.budget_s - (time.perf_counter() - t0), 1e-3)
            ps = og.PathSimplifier(si, pdef.getGoal(), obj)
            ps.simplify(path, ob.timedPlannerTerminationCondition(left), False)
            simp = self._points(path, se2)
            if (simp[0] == raw[0] and simp[-1] == raw[-1] and f.polyline_clear(simp)
                    and f.line_integral(simp) <= f.line_integral(raw)):
                pts = simp
            else:
                log.info("RRT*: simplified path rejected (invalid or costlier)")
        ou.setLogLevel(level)
        if not f.polyline_clear(pts):
            log.error("RRT*: OMPL returned a path through a lethal cell; dropping it")
            return [], iterations, False
        return pts, iterations, True

    @staticmethod
    def _points(path, se2: bool) -> list[tuple[float, float]]:
        out = []
        for i in range(path.getStateCount()):
            s = path.getState(i)
            out.append((s.getX(), s.getY()) if se2 else (s[0], s[1]))
        return out
