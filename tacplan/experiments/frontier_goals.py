"""The explore task's goals: frontier targets of the robot's own tactile map.

:class:`FrontierGoals` is the global layer's :class:`tacplan.global_layer.GoalSource` when
there is no route (``tacplan run --task explore``): it chooses among the scored frontiers
of :mod:`tacplan.planners.frontiers`, keeps a goal until it is reached, fails, times out or
is clearly beaten, bans the goals that failed, and — on a robot — searches in a thread of
its own so the control loop never waits for it. The trial that uses it:
:mod:`tacplan.experiments.explore`.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from tacplan.maps.occupancy import OCCUPIED
from tacplan.maps.world import WorldModel
from tacplan.planners.costs import CostField
from tacplan.planners.frontiers import (
    Frontier,
    FrontierParams,
    distance_field,
    find_frontiers,
    frontier_mask,
    known_window,
    reachable_gain,
)
from tacplan.types import PlanStatus, wrap_angle


class FrontierGoals:
    """A :class:`tacplan.global_layer.GoalSource` of frontier targets on the world's tactile map.

    The goal is (re)chosen when there is none, when the robot is within ``reach_m`` of it,
    every ``period_s``, after a failed plan, and when it has been held ``timeout_s`` without
    being reached. A periodic re-choice keeps the current goal while it is still a frontier
    (a target within ``keep_m`` of it) unless the best scores ``switch_ratio`` times more
    (no flip-flopping). Goals whose plans failed, or that timed out, are excluded within
    ``keep_m`` for ``ban_s``. When no frontier keeps ``params.clearance_m``, the others are
    taken (a tight spot). With ``lift_bans``, when every frontier left is banned the bans
    are lifted (``bans_lifted`` counts it): a goal that failed once is a better target than
    none, with which the robot drives on a stale path or stands. With ``ban_reached``, a goal
    reached while still a frontier (the arm could not clear it from there) is banned too,
    so the next choice does not bring the robot back to it. With ``hold_near``, a goal the
    robot has come within ``params.min_distance_m`` of (straight line; no candidate then
    because it is that near, not yet ``reach_m``-reached) is kept while still a frontier:
    without it, the periodic re-choice between the two distances drops the goal ahead for
    the best of the farther ones, often behind the body. With ``ahead_rad`` (and the body's
    ``heading_rad``), frontiers nearer than ``min_distance_m`` whose bearing lies within
    ``ahead_rad`` of the heading are candidates too, each as the point ``min_distance_m``
    out along its bearing if that point keeps ``params.clearance_m`` from every OCCUPIED
    cell (into the unknown beyond it, where the arm sweeping ahead of the
    body will confirm the ground first): without it, a robot that has just reached its goal
    at the edge of what it knows gets only farther frontiers, the nearest ones behind it,
    and turns round in a lane instead of going on. Frontiers are searched at
    most every ``min_interval_s``. ``history`` keeps ``(t_s, x_m, y_m, score)`` of every
    choice.

    With ``background`` (on a robot) the search for frontiers runs in a thread of its own on
    a snapshot of the map (the occupancy state then, the cost field passed in: immutable),
    so the control loop never waits for it; the goal is decided from its result at the
    first call after it is done (until then the current goal stands). Without it (the
    simulator) the search runs at once, deterministically. Either way the choice is the same
    for the same map, pose and bans. :meth:`close` stops the thread.
    """

    def __init__(self, world: WorldModel, params: FrontierParams | None = None, *,
                 reach_m: float = 0.25, period_s: float = 2.0, timeout_s: float = 25.0,
                 keep_m: float = 0.3, switch_ratio: float = 1.3, ban_s: float = 10.0,
                 min_interval_s: float = 0.5, commit: bool = False,
                 lift_bans: bool = False, ban_reached: bool = False,
                 hold_near: bool = False, ahead_rad: float | None = None,
                 background: bool = False) -> None:
        self.world = world
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="frontiers") \
            if background else None
        self._job: Future | None = None
        self._job_ctx: tuple[float, float, float, bool, np.ndarray] | None = None
        self.hold_near = hold_near
        self.ahead_rad = ahead_rad
        self.ban_reached = ban_reached
        self.commit = commit
        self.lift_bans = lift_bans
        self.bans_lifted = 0
        self.params = params if params is not None else FrontierParams()
        self.reach_m = reach_m
        self.period_s = period_s
        self.timeout_s = timeout_s
        self.keep_m = keep_m
        self.switch_ratio = switch_ratio
        self.ban_s = ban_s
        self.min_interval_s = min_interval_s
        self._goal: tuple[float, float] | None = None
        self._chosen_s = -math.inf
        self._checked_s = -math.inf
        self._t_s = 0.0
        self._bans: list[tuple[float, float, float]] = []  # x, y, until_s
        self.history: list[tuple[float, float, float, float]] = []
        self.last_frontiers: list[Frontier] = []
        self.heading_rad: float | None = None  # the body's heading, set by the trial loop
        self.origin_xy: tuple[float, float] | None = None  # where the robot entered

    def current(self) -> tuple[float, float] | None:
        """The goal last chosen."""
        return self._goal

    @property
    def searching(self) -> bool:
        """A background search is under way (its result not yet decided on)."""
        return self._job is not None

    def close(self) -> None:
        """Stop the background search thread (if any)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def failed(self, status: PlanStatus, goal: tuple[float, float]) -> None:
        """Ban the goal a plan failed to reach and choose again at the next call."""
        self._ban(goal)
        if goal == self._goal:
            self._goal = None

    def _still_frontier(self, state: np.ndarray, goal: tuple[float, float]) -> bool:
        """Whether a frontier cell with reachable gain lies within ``keep_m`` of ``goal``."""
        g = self.world.geometry
        r = math.ceil(self.keep_m / g.resolution_m)
        ix, iy = g.world_to_cell(np.array([goal[0]]), np.array([goal[1]]))
        ix, iy = int(ix[0]), int(iy[0])
        y0, x0 = max(iy - r - 1, 0), max(ix - r - 1, 0)
        sub = state[y0:iy + r + 2, x0:ix + r + 2]
        jy, jx = np.nonzero(frontier_mask(sub))
        jy, jx = jy + y0, jx + x0
        ok = (jx - ix) ** 2 + (jy - iy) ** 2 <= (self.keep_m / g.resolution_m) ** 2
        if not ok.any():
            return False
        p = self.params
        if p.wall_close_m <= 0:
            return True
        gain = reachable_gain(state, g, jx[ok], jy[ok], p.reach_m, p.wall_close_m)
        return bool((gain >= p.min_gain_m2).any())

    def _ban(self, goal: tuple[float, float]) -> None:
        self._bans.append((goal[0], goal[1], self._t_s + self.ban_s))

    def goal(self, x_m: float, y_m: float, s_route_m: float, t_s: float,
             field: CostField) -> tuple[float, float] | None:
        """The frontier goal for a robot at ``(x, y)`` at ``t_s`` (see the class doc)."""
        self._t_s = t_s
        if self.origin_xy is None:
            self.origin_xy = (x_m, y_m)
        if self._job is not None and self._job.done():
            job, self._job = self._job, None
            assert self._job_ctx is not None
            self._decide(*self._job_ctx, job.result())
        g = self._goal
        if g is not None and t_s - self._chosen_s >= self.timeout_s:
            self._ban(g)
            g = self._goal = None
        reached = g is not None and math.hypot(g[0] - x_m, g[1] - y_m) < self.reach_m
        if reached and self.ban_reached and \
                self._still_frontier(self.world.occupancy.state(), g):
            self._ban(g)  # reached and still not cleared: the arm cannot, do not come back
        due = g is None or reached or t_s - self._checked_s >= self.period_s
        if due and t_s - self._checked_s >= self.min_interval_s and self._job is None:
            self._choose(x_m, y_m, t_s, field, keep=not reached)
        return self._goal

    def _choose(self, x_m: float, y_m: float, t_s: float, field: CostField,
                keep: bool) -> None:
        """Search the frontiers on the map now (at once, or in the background thread) and
        decide on the goal from what it finds."""
        self._checked_s = t_s
        self._bans = [b for b in self._bans if b[2] > t_s]
        state = self.world.occupancy.state()  # a new array: the snapshot
        args = (state, field, x_m, y_m, list(self._bans), self.heading_rad)
        if self._pool is None:
            self._decide(x_m, y_m, t_s, keep, state, self._search(*args))
            return
        self._job_ctx = (x_m, y_m, t_s, keep, state)
        self._job = self._pool.submit(self._search, *args)

    def _search(self, state: np.ndarray, field: CostField, x_m: float, y_m: float,
                bans: list[tuple[float, float, float]], heading_rad: float | None
                ) -> tuple[list[Frontier], Frontier | None, bool]:
        """The frontiers not banned (best first), the near one ahead (``ahead_rad``) and
        whether every frontier was banned and the bans lifted — from the arguments alone
        (and the immutable parameters), so that it may run in a thread."""
        found: list[Frontier] = []
        lifted = False
        geo = field.geometry  # the path distances, searched once for every call below
        win = known_window(state, geo, (x_m, y_m), self.params.reach_m + 2 * geo.resolution_m)
        dist = distance_field(field, (x_m, y_m), window=win)
        for params in (self.params, replace(self.params, clearance_m=0.0)):
            every = find_frontiers(state, field, (x_m, y_m), params, distance=dist,
                                   heading_rad=heading_rad, origin_xy=self.origin_xy)
            found = [f for f in every if not self._banned(f.x_m, f.y_m, bans)]
            if not found and every and self.lift_bans:
                bans = []  # all banned: take them back rather than have no goal
                lifted = True
                found = every
            if found or params.clearance_m == 0.0:
                break  # none with clearance: a tight spot; try the others before giving up
        ahead = self._near_ahead(state, field, x_m, y_m, dist, bans, heading_rad)
        return found, ahead, lifted

    def _decide(self, x_m: float, y_m: float, t_s: float, keep: bool, state: np.ndarray,
                result: tuple[list[Frontier], Frontier | None, bool]) -> None:
        """Take, keep or drop the goal on a search's result (the class doc's rules)."""
        found, ahead, lifted = result
        if lifted:
            self._bans = []
            self.bans_lifted += 1
        elif self._pool is not None:  # goals banned while the search ran stay out
            found = [f for f in found if not self._banned(f.x_m, f.y_m)]
            if ahead is not None and self._banned(ahead.x_m, ahead.y_m):
                ahead = None
        self.last_frontiers = found
        tops = found[:1] + ([ahead] if ahead is not None else [])
        if not tops:
            self._goal = None
            return
        best = max(tops, key=lambda f: f.score)  # a tie: the farther one
        g = self._goal
        if keep and g is not None:
            if self.commit and self._still_frontier(state, g):
                return  # committed: kept until reached, gone, failed or timed out
            if self.hold_near and math.hypot(g[0] - x_m, g[1] - y_m) < \
                    self.params.min_distance_m and self._still_frontier(state, g):
                return  # out of the candidates only because the robot is nearly there
            near = [f for f in found if math.hypot(f.x_m - g[0], f.y_m - g[1]) <= self.keep_m]
            if near and best.score < self.switch_ratio * max(f.score for f in near):
                return  # the current goal is still a frontier and about as good
        self._goal = (best.x_m, best.y_m)
        self._chosen_s = t_s
        self.history.append((t_s, best.x_m, best.y_m, best.score))

    def _banned(self, x_m: float, y_m: float,
                bans: list[tuple[float, float, float]] | None = None) -> bool:
        """Whether ``(x, y)`` lies within ``keep_m`` of a banned goal (of ``bans``, default
        the current ones)."""
        bans = self._bans if bans is None else bans
        return any(math.hypot(x_m - bx, y_m - by) <= self.keep_m for bx, by, _ in bans)

    def _near_ahead(self, state: np.ndarray, field: CostField, x_m: float, y_m: float,
                    dist: np.ndarray, bans: list[tuple[float, float, float]],
                    heading_rad: float | None) -> Frontier | None:
        """The best frontier nearer than ``min_distance_m`` within ``ahead_rad`` of the
        heading, moved out to ``min_distance_m`` along its bearing (class doc); None when
        off, without a heading, or when there is none (banned, or off the grid)."""
        if self.ahead_rad is None or heading_rad is None:
            return None
        d_min = self.params.min_distance_m
        g = self.world.geometry
        every = find_frontiers(state, field, (x_m, y_m), replace(self.params, min_distance_m=0.0),
                               distance=dist, heading_rad=heading_rad,
                               origin_xy=self.origin_xy)
        for f in every:  # best first
            if f.distance_m >= d_min:
                continue
            bearing = math.atan2(f.y_m - y_m, f.x_m - x_m)
            if abs(wrap_angle(bearing - heading_rad)) > self.ahead_rad:
                continue
            gx, gy = x_m + d_min * math.cos(bearing), y_m + d_min * math.sin(bearing)
            if g.cell_of(gx, gy) is None or self._banned(f.x_m, f.y_m, bans) or \
                    self._banned(gx, gy, bans) or not self._clear(state, gx, gy):
                continue
            return replace(f, x_m=gx, y_m=gy)
        return None

    def _clear(self, state: np.ndarray, x_m: float, y_m: float) -> bool:
        """Whether no OCCUPIED cell lies within ``params.clearance_m`` of ``(x, y)``
        (centre to centre, as for frontier targets)."""
        g = self.world.geometry
        ix, iy = g.world_to_cell(np.array([x_m]), np.array([y_m]))
        ix, iy = int(ix[0]), int(iy[0])
        r = self.params.clearance_m / g.resolution_m
        k = math.ceil(r)
        y0, x0 = max(iy - k, 0), max(ix - k, 0)
        jy, jx = np.nonzero(state[y0:iy + k + 1, x0:ix + k + 1] == OCCUPIED)
        return not bool((((jx + x0 - ix) ** 2 + (jy + y0 - iy) ** 2) <= r * r).any())
