"""The global layer of the stack: plans off the tick, to goals from a goal source.

:class:`GlobalLayer` keeps the planner (D* Lite or RRT*) on the world model's cost field and
decides when a replan is due: the map changed on or near the path, or the path is older
than its period. Its goals come from a :class:`GoalSource` — checkpoints ahead on the
course route (:class:`RouteGoals`) or, exploring, the frontiers of the tactile map
(:class:`tacplan.experiments.frontier_goals.FrontierGoals`). A still-valid path is replaced only
by one cheaper by ``switch_margin`` (no flip-flopping between equal-cost paths).

Global planning never runs on the tick: requests go to a :class:`PlanWorker`. In the
simulator it is deterministic — the plan is computed between ticks and handed over after
``1 + expansions // expansions_per_tick`` ticks, the latency a planner thread of that
speed would have — and on a robot it is a worker thread. Until a new plan is adopted the
previous path stays in use. The composition root that drives it is
:class:`tacplan.stack.Stack`.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Protocol

import numpy as np

from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.maps.occupancy import classify
from tacplan.maps.polyline import Polyline
from tacplan.maps.world import WorldModel
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.protocol import GlobalPlanner, make_planner
from tacplan.types import Path, PlanResult, PlanStatus


class PlanWorker:
    """Runs global plans off the tick (see the module docstring).

    ``mode="deferred"``: :meth:`submit` computes at once (between ticks) and the result is
    released by :meth:`poll` ``1 + expansions // expansions_per_tick`` ticks later —
    deterministic, for the simulator. ``mode="thread"``: a worker thread; :meth:`poll`
    returns the result once it is done.
    """

    def __init__(self, mode: str, expansions_per_tick: int) -> None:
        if mode not in ("deferred", "thread"):
            raise InputError(f"plan worker mode {mode!r}: must be deferred or thread")
        self.mode = mode
        self.expansions_per_tick = expansions_per_tick
        self._pending: tuple[int, PlanResult, object] | None = None
        self._future: Future | None = None
        self._tag: object = None
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="planner") \
            if mode == "thread" else None
        self.last_compute_s = 0.0

    @property
    def busy(self) -> bool:
        """A plan is being computed or waiting to be handed over."""
        return self._pending is not None or self._future is not None

    def submit(self, tick: int, fn, tag: object) -> None:
        """Start ``fn() -> PlanResult``; ``tag`` comes back with the result."""
        if self._pool is not None:
            self._tag = tag
            self._future = self._pool.submit(fn)
            return
        t0 = time.perf_counter()
        res = fn()
        self.last_compute_s = time.perf_counter() - t0
        self._pending = (tick + 1 + res.expansions // self.expansions_per_tick, res, tag)

    def poll(self, tick: int) -> tuple[PlanResult, object] | None:
        """A finished plan (and its tag) if one is ready at ``tick``."""
        if self._future is not None:
            if not self._future.done():
                return None
            fut, self._future = self._future, None
            return fut.result(), self._tag
        if self._pending is not None and tick >= self._pending[0]:
            _, res, tag = self._pending
            self._pending = None
            return res, tag
        return None

    def close(self) -> None:
        """Stop the worker thread (if any)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


class GoalSource(Protocol):
    """Where the global layer's goals come from (world frame, m): the route's checkpoints
    (:class:`RouteGoals`) or, with no route, frontiers of the tactile map
    (:class:`tacplan.experiments.frontier_goals.FrontierGoals`)."""

    def goal(self, x_m: float, y_m: float, s_route_m: float, t_s: float,
             field: CostField) -> tuple[float, float] | None:
        """The goal for a robot at ``(x, y)`` (route progress ``s_route_m``, time ``t_s``) on
        the layer's current cost field; None when there is nothing to plan to. Called
        whenever a replan could be due, so it must be cheap when the goal stands."""
        ...

    def current(self) -> tuple[float, float] | None:
        """The goal last returned by :meth:`goal` (what a request plans to)."""
        ...

    def failed(self, status: PlanStatus, goal: tuple[float, float]) -> None:
        """A plan to ``goal`` ended with ``status`` (not OK)."""
        ...


class RouteGoals:
    """Checkpoints every ``[layered] goal_ahead_m`` of arc length along a route."""

    def __init__(self, config: Config, route: Polyline) -> None:
        self.config = config
        self.route = route
        self._checkpoint = 0

    def goal(self, x_m: float, y_m: float, s_route_m: float, t_s: float = 0.0,
             field: CostField | None = None) -> tuple[float, float]:
        """The current checkpoint on the route: every ``goal_ahead_m`` of arc length, the
        next one once the robot is within ``goal_reach_m`` of it or the route progress has
        passed it."""
        lc = self.config.layered
        step = lc.goal_ahead_m
        k = max(self._checkpoint, math.floor(s_route_m / step) + 1)
        # an open route ends: its last checkpoint is the end (never loop past it)
        k_last = math.inf if self.route.closed else math.ceil(self.route.length_m / step)
        k = min(k, k_last)
        while k < k_last and math.hypot(*np.subtract(self.route.point_at(k * step),
                                                     (x_m, y_m))) < lc.goal_reach_m:
            k += 1
        self._checkpoint = k
        return self.route.point_at(k * step)

    def current(self) -> tuple[float, float]:
        """The current checkpoint."""
        return self.route.point_at(self._checkpoint * self.config.layered.goal_ahead_m)

    def failed(self, status: PlanStatus, goal: tuple[float, float]) -> None:
        """A checkpoint inside an obstacle: take the next."""
        if status is PlanStatus.GOAL_BLOCKED:
            self._checkpoint += 1


class GlobalLayer:
    """The global planner over the world model's cost field, its goals from ``goals``
    (default: checkpoints ahead on ``route``), its cell costs from ``params`` (default: the
    ``[layered]`` config)."""

    def __init__(self, config: Config, world: WorldModel, planner: str,
                 route: Polyline | None, worker: PlanWorker,
                 goals: GoalSource | None = None, params: CostParams | None = None) -> None:
        lc = config.layered
        self.config = config
        self.world = world
        self.route = route
        self.worker = worker
        if goals is None:
            if route is None:
                raise InputError("the global layer needs a route or a goal source")
            goals = RouteGoals(config, route)
        self.goals: GoalSource = goals
        self.params = params if params is not None else CostParams(
            memory_weight=lc.memory_weight, memory_ref=lc.memory_ref,
            inflation_m=lc.inflation_m, unknown_policy=lc.unknown)
        self.field = self._full_field()
        options = {"budget_s": lc.rrt_budget_s, "seed": 1} if planner == "rrtstar" else {}
        self.planner: GlobalPlanner = make_planner(planner, self.field, **options)
        self.path: Path | None = None
        self.path_cost = math.inf
        self.path_t_s = -math.inf
        self.goal: tuple[float, float] | None = None
        self.path_goal: tuple[float, float] | None = None
        self._changed: list[np.ndarray] = []
        self._version = world.version
        self._dirty = True

    def _full_field(self) -> CostField:
        w = self.world
        return CostField(w.geometry, w.occupancy.state(), w.memory.values(), self.params,
                         version=w.version)

    def _near_path(self, cells: np.ndarray) -> bool:
        """Whether any of the flat cells lies within ``near_path_m`` (+ inflation) of the
        current path (any cell counts when there is no path yet)."""
        if cells.size == 0:
            return False
        if self.path is None:
            return True
        g = self.world.geometry
        cx, cy = g.cell_centre(cells % g.nx, cells // g.nx)
        pts = self.path.points
        reach = self.config.layered.near_path_m + self.params.inflation_m
        for k in range(0, len(cx), 512):  # bounded memory for big change sets
            d = np.hypot(cx[k:k + 512, None] - pts[None, :, 0],
                         cy[k:k + 512, None] - pts[None, :, 1])
            if (d.min(axis=1) <= reach).any():
                return True
        return False

    def _goal(self, x_m: float, y_m: float, s_route_m: float,
              t_s: float = 0.0) -> tuple[float, float] | None:
        """The goal source's current goal (see :class:`GoalSource`)."""
        return self.goals.goal(x_m, y_m, s_route_m, t_s, self.field)

    def due(self, t_s: float, x_m: float, y_m: float, s_route_m: float) -> bool:
        """Whether to replan now: the checkpoint moved, the map changed the cost on or near
        the path, or the path is older than ``replan_period_s``. Brings the cost field up to
        date with the world model's changes (incrementally)."""
        if self.worker.busy:
            return False
        w = self.world
        if w.version != self._version:
            cells = w.changed_since(self._version)  # sorted, distinct
            # read the world at the changed cells only (not a whole-grid copy per change)
            occ = w.occupancy
            state = classify(occ.logodds.reshape(-1)[cells], occ.l_occupied, occ.l_free)
            new, changed = self.field.updated(cells, state, w.memory.at(cells),
                                              version=w.version)
            self.field = new
            self._version = w.version
            if changed.size:
                self._changed.append(changed)
                if self._near_path(changed):
                    self._dirty = True
        goal = self._goal(x_m, y_m, s_route_m, t_s)
        if goal is None:
            return False  # nothing to plan to (the path in use, if any, stays)
        if goal != self.goal:
            self._dirty = True
        return self._dirty or t_s - self.path_t_s >= self.config.layered.replan_period_s

    def request(self, tick: int, t_s: float, x_m: float, y_m: float) -> None:
        """Start a plan from ``(x, y)`` to the goal source's current goal on the cost
        field; a periodic replan first rebuilds the field (the memory has decayed since)."""
        goal = self.goals.current()
        if goal is None:
            return
        if not self._dirty:
            new = self._full_field()
            self._changed.append(new.changed_cells(self.field))
            self.field = new
        changed = np.unique(np.concatenate(self._changed)) if self._changed else \
            np.empty(0, dtype=np.int64)
        self._changed = []
        self._dirty = False
        if self.planner.name == "dstar":
            self.planner.update(self.field, changed)
        else:
            self.planner.update(self.field)
        self.goal = goal
        planner = self.planner
        self.worker.submit(tick, lambda: planner.plan((x_m, y_m), goal), (t_s, goal))

    def adopt(self, res: PlanResult, t_s: float, goal: tuple[float, float]) -> Path | None:
        """Take a finished plan if it is worth switching to; returns the new path or None.

        A plan to a new checkpoint is always taken; one to the same checkpoint replaces a
        still-valid path only when cheaper by ``switch_margin``."""
        self.path_t_s = t_s
        if res.status is not PlanStatus.OK or res.path is None:
            self.goals.failed(res.status, goal)  # e.g. a checkpoint inside an obstacle
            return None
        if self.path is not None and goal == self.path_goal:
            # compare with what is left of the old path from where the new one starts
            old = Polyline(self.path.points)
            start = res.path.points[0]
            rest = old.tail(old.project(float(start[0]), float(start[1]))[0])
            if self.field.polyline_clear(rest):
                old_cost = self.field.line_integral(rest)
                if not res.cost < (1.0 - self.config.layered.switch_margin) * old_cost:
                    return None
        self.path = res.path
        self.path_cost = res.cost
        self.path_goal = goal
        return res.path
