"""The maneuver planner: a short search over the body's own motions in a tight spot.

The reactive layer picks a heading for a point (the body centre) and the body guard then
refuses what the box-shaped body cannot do; in a gap barely wider than the body, or at a
bend, that ends in a stall — creeping and backing off, or turning to and fro at a
constraint's edge. :class:`ManeuverPlanner` plans what the body should do instead: a
hybrid-A* search (Dolgov et al. 2008, without the Reeds–Shepp shot) over short motion
primitives from the odometry pose to a goal pose — a point on the global path ahead with
the path's heading — on what the robot has touched and swept:

- **Primitives**: forward and reverse arcs of ``step_m`` that turn the heading by 0 or
  ±``dtheta`` (the heading bin, ``2π / headings``), and turns in place of ±``dtheta``.
  Headings stay ``start + k·dtheta`` exactly; positions are continuous. A search state
  is closed per ``(x, y)`` cell of ``cell_m`` and heading bin.
- **Valid**: no OCCUPIED cell's centre inside the body box grown by ``margin_m`` at any of
  the primitive's sampled poses (its middle and its end, exact in continuous pose); an
  arc in reverse has at most ``reverse_unknown`` UNKNOWN cells under the grown box at its
  middle and its end (the counts of the two heading bins it spans), a turn in place at
  most ``turn_unknown`` — nothing behind the body is sensed, and a turn swings its
  corners over ground the arm may never have reached (room-clutter's entry corners met
  that way with 3 and 6 allowed at the end pose only). Forward arcs may enter unknown
  ground only with the front ``front_m`` of the box (the arm sweeps it first; the guard
  waits for it), at a cost: at most ``forward_unknown`` UNKNOWN cells under the rest of
  the box at its middle and end (an arc swings the rear corners outward). Every such
  limit counts beyond what is unknown under the grown box (or its rest) at the start
  pose — the margin ring beside and behind a body is mostly untouched, and with absolute
  counts most stalls had no first move (1 expansion, no plan, in 17 of 27 searches on
  three trials).
- **Cost**: metres: a forward arc ``step_m`` (+ ``unknown_cost_m`` per UNKNOWN cell under
  the grown box where it ends), a reverse arc ``reverse_factor·step_m``, a turn in place
  ``turn_m_per_rad·dtheta``. Heuristic: the straight-line distance to the goal
  or, when larger, ``turn_m_per_rad`` times the turn still needed beyond the tolerance
  (admissible: no primitive costs less than the distance it covers or its turn's cost).
- **Goal**: within ``goal_tol_m`` of the goal point, the heading within
  ``goal_heading_tol_rad`` of the goal heading.

The UNKNOWN counts under the grown box come from one FFT correlation of the unknown grid
with the box per heading bin (``scipy.signal.fftconvolve``), at the cell nearest the pose.
Search is bounded by ``max_expansions`` and the window of ``window_m`` around the start.

:class:`ManeuverRun` executes a plan by progress: each primitive's command — ``(±v_mps,
±v_mps·κ)`` for an arc, ``(0, ±omega_radps)`` for a turn — until the odometry shows its arc
length or turn done; consecutive equal primitives are merged. It ends when the plan is
done, after ``give_up_s`` without progress, or after ``max_s``.

Frames: the odometry (world) frame; metres, radians, seconds; ``v`` forward, ``ω`` CCW.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import fftconvolve
from scipy.spatial import cKDTree

from tacplan.errors import InputError
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, wrap_angle


@dataclass(frozen=True, slots=True)
class ManeuverParams:
    """Maneuver planner and run parameters (module docstring); InputError when out of
    range."""

    margin_m: float = 0.035
    headings: int = 32
    step_m: float = 0.08
    cell_m: float = 0.04
    window_m: float = 1.0
    reverse_factor: float = 2.0
    turn_m_per_rad: float = 0.1
    unknown_cost_m: float = 0.01
    reverse_unknown: int = 2
    turn_unknown: int = 2
    forward_unknown: int = 2
    front_m: float = 0.15
    goal_tol_m: float = 0.08
    goal_heading_tol_rad: float = math.radians(45.0)
    max_expansions: int = 4000
    lookahead_m: float = 0.6
    v_mps: float = 0.08
    omega_radps: float = 0.5
    give_up_s: float = 2.5
    max_s: float = 20.0

    def __post_init__(self) -> None:
        for name in ("step_m", "cell_m", "window_m", "reverse_factor", "goal_tol_m",
                     "goal_heading_tol_rad", "lookahead_m", "v_mps", "omega_radps",
                     "give_up_s", "max_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"maneuver {name} = {v!r}: must be finite and > 0")
        for name in ("margin_m", "turn_m_per_rad", "unknown_cost_m", "front_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"maneuver {name} = {v!r}: must be finite and >= 0")
        for name, lo in (("headings", 4), ("reverse_unknown", 0), ("turn_unknown", 0),
                         ("forward_unknown", 0), ("max_expansions", 1)):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= lo):
                raise InputError(f"maneuver {name} = {v!r}: must be an integer >= {lo}")


@dataclass(frozen=True, slots=True)
class Primitive:
    """One motion of a plan: ``direction`` +1 forward, -1 reverse, 0 turn in place;
    ``amount`` the arc length (m) or, for a turn, the signed angle (rad); ``curvature``
    (1/m, CCW positive) of an arc; ``end`` the pose it ends at."""

    direction: int
    amount: float
    curvature: float
    end: Pose2


def _arc(x: float, y: float, th: float, direction: int, kappa: float,
         s: float) -> tuple[float, float, float]:
    """The pose after ``s`` metres of arc (curvature ``kappa``) forward or in reverse."""
    d = direction * s
    dth = kappa * d
    if abs(dth) < 1e-12:
        return x + d * math.cos(th), y + d * math.sin(th), th
    r = 1.0 / kappa
    return (x + r * (math.sin(th + dth) - math.sin(th)),
            y - r * (math.cos(th + dth) - math.cos(th)), th + dth)


class ManeuverPlanner:
    """The search of the module docstring on ``world`` for a ``length_m × width_m`` body."""

    def __init__(self, world: WorldModel, length_m: float, width_m: float,
                 params: ManeuverParams | None = None) -> None:
        self.world = world
        self.params = params if params is not None else ManeuverParams()
        p = self.params
        self.hl = 0.5 * length_m + p.margin_m
        self.hw = 0.5 * width_m + p.margin_m
        self.dtheta = 2.0 * math.pi / p.headings
        self.expansions = 0

    def _window(self, pose: Pose2):
        """Cell index ranges and centres of the window, its OCCUPIED centres and its
        UNKNOWN mask."""
        g = self.world.geometry
        p = self.params
        r = p.window_m + math.hypot(self.hl, self.hw)
        ix, iy = g.world_to_cell(np.array([pose.x_m - r, pose.x_m + r]),
                                 np.array([pose.y_m - r, pose.y_m + r]))
        jx = np.arange(int(ix[0]), int(ix[1]) + 1)
        jy = np.arange(int(iy[0]), int(iy[1]) + 1)
        occ = self.world.occupancy
        lo = occ.window(jy, jx)  # off the grid: unknown
        cx, cy = g.cell_centre(jx, jy)
        touched = lo > occ.l_occupied
        unknown = (lo >= occ.l_free) & ~touched
        oy, ox = np.nonzero(touched)
        return jx, jy, cx, cy, np.column_stack([cx[ox], cy[oy]]), unknown

    def _unknown_maps(self, th0: float, unknown: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(headings, ny, nx)`` counts of UNKNOWN cells under the grown box centred on each
        window cell at heading ``th0 + k·dtheta``, and under the box less its front
        ``front_m`` (what the arm sweeps ahead of a forward motion)."""
        res = self.world.geometry.resolution_m
        k = math.ceil(math.hypot(self.hl, self.hw) / res)
        oy, ox = np.mgrid[-k:k + 1, -k:k + 1] * res
        u = unknown.astype(np.float64)
        out = np.empty((self.params.headings, *unknown.shape))
        rear = np.empty_like(out)
        for i in range(self.params.headings):
            th = th0 + i * self.dtheta
            c, s = math.cos(th), math.sin(th)
            along = ox * c + oy * s
            box = (np.abs(along) <= self.hl) & (np.abs(-ox * s + oy * c) <= self.hw)
            out[i] = np.rint(fftconvolve(u, box[::-1, ::-1].astype(np.float64), mode="same"))
            back = box & (along <= self.hl - self.params.front_m)
            rear[i] = np.rint(fftconvolve(u, back[::-1, ::-1].astype(np.float64),
                                          mode="same"))
        return out, rear

    def _clear(self, occ_xy: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """For each pose ``(x, y, θ)``, whether no OCCUPIED centre lies in the grown box."""
        if occ_xy.size == 0:
            return np.ones(len(poses), bool)
        dx = occ_xy[None, :, 0] - poses[:, 0:1]
        dy = occ_xy[None, :, 1] - poses[:, 1:2]
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        inside = (np.abs(dx * c + dy * s) <= self.hl) & (np.abs(-dx * s + dy * c) <= self.hw)
        return ~inside.any(axis=1)

    def plan(self, pose: Pose2, goal_xy: tuple[float, float],
             goal_heading_rad: float) -> list[Primitive] | None:
        """The cheapest primitive sequence from ``pose`` to the goal (module docstring), or
        None when none is found within the budget and window (also when the start itself
        meets a touched cell: nothing then is known to be safe)."""
        p = self.params
        jx, jy, cx, cy, occ_xy, unknown = self._window(pose)
        res = self.world.geometry.resolution_m
        x0c, y0c = float(cx[0]), float(cy[0])
        umaps, rmaps = self._unknown_maps(pose.yaw_rad, unknown)
        gx, gy = goal_xy
        th0 = pose.yaw_rad
        dth = self.dtheta
        kappa = dth / p.step_m
        prims = [(1, 0.0), (1, kappa), (1, -kappa), (-1, 0.0), (-1, kappa), (-1, -kappa),
                 (0, dth), (0, -dth)]
        start = (pose.x_m, pose.y_m, 0)
        if not self._clear(occ_xy, np.array([[pose.x_m, pose.y_m, th0]]))[0]:
            return None
        # the touched cells a primitive from a node can meet: within its reach of the node
        tree = cKDTree(occ_xy) if len(occ_xy) else None
        reach = p.step_m + math.hypot(self.hl, self.hw) + 1e-6

        def key(x: float, y: float, k: int) -> tuple[int, int, int]:
            return (math.floor(x / p.cell_m), math.floor(y / p.cell_m), k % p.headings)

        def unknown_at(x: float, y: float, k: int, maps: np.ndarray = umaps) -> int:
            ix = min(max(round((x - x0c) / res), 0), len(jx) - 1)
            iy = min(max(round((y - y0c) / res), 0), len(jy) - 1)
            return int(maps[k % p.headings, iy, ix])

        def h(x: float, y: float, th: float) -> float:  # neither distance nor turn is free
            turn = max(0.0, abs(wrap_angle(th - goal_heading_rad)) - p.goal_heading_tol_rad)
            return max(math.hypot(gx - x, gy - y), p.turn_m_per_rad * turn)

        # what is unknown under the grown box where the body stands (its margin ring, off
        # the arm's reach) is no reason not to move: the limits count beyond it
        base = unknown_at(pose.x_m, pose.y_m, 0)
        base_rear = unknown_at(pose.x_m, pose.y_m, 0, rmaps)
        best: dict[tuple[int, int, int], float] = {key(*start): 0.0}
        parent: dict[tuple[int, int, int], tuple | None] = {key(*start): None}
        node_of: dict[tuple[int, int, int], tuple[float, float, int]] = {key(*start): start}
        heap = [(h(pose.x_m, pose.y_m, th0), 0.0, key(*start))]
        closed: set[tuple[int, int, int]] = set()
        self.expansions = 0
        while heap and self.expansions < p.max_expansions:
            _, g, kk = heapq.heappop(heap)
            if kk in closed:
                continue
            closed.add(kk)
            self.expansions += 1
            x, y, k = node_of[kk]
            th = th0 + k * dth
            if math.hypot(gx - x, gy - y) <= p.goal_tol_m and \
                    abs(wrap_angle(th - goal_heading_rad)) <= p.goal_heading_tol_rad:
                return self._unwind(kk, parent, node_of, th0)
            succ, samples = [], []
            for direction, amt in prims:
                if direction == 0:
                    k2 = k + (1 if amt > 0 else -1)
                    mid = (x, y, th + 0.5 * amt)
                    end = (x, y, th + amt)
                    cost = p.turn_m_per_rad * dth
                else:
                    k2 = k + round(amt * p.step_m / dth) * direction
                    mid = _arc(x, y, th, direction, amt, 0.5 * p.step_m)
                    end = _arc(x, y, th, direction, amt, p.step_m)
                    cost = p.step_m * (1.0 if direction > 0 else p.reverse_factor)
                if math.hypot(end[0] - pose.x_m, end[1] - pose.y_m) > p.window_m:
                    continue
                succ.append((direction, amt, k2, mid, end, cost))
                samples.extend((mid, end))
            if not succ:
                continue
            near = occ_xy[tree.query_ball_point((x, y), reach)] if tree is not None else occ_xy
            ok = self._clear(near, np.array(samples)).reshape(-1, 2).all(axis=1)
            for (direction, amt, k2, mid, end, step_cost), good in zip(succ, ok,
                                                                         strict=True):
                if not good:
                    continue
                n_unk = unknown_at(end[0], end[1], k2)
                if direction <= 0:  # reversing or turning: over known ground only
                    limit = p.reverse_unknown if direction < 0 else p.turn_unknown
                    n_mid = max(unknown_at(mid[0], mid[1], k), unknown_at(mid[0], mid[1], k2))
                    if max(n_unk, n_mid) > base + limit:
                        continue
                elif max(unknown_at(end[0], end[1], k2, rmaps),
                         unknown_at(mid[0], mid[1], k, rmaps),
                         unknown_at(mid[0], mid[1], k2, rmaps)) > \
                        base_rear + p.forward_unknown:
                    continue  # forward: unknown ground only where the arm sweeps ahead
                extra = p.unknown_cost_m * n_unk if direction > 0 else 0.0
                k3 = key(end[0], end[1], k2)
                if k3 in closed:
                    continue
                g2 = g + step_cost + extra
                if g2 < best.get(k3, math.inf):
                    best[k3] = g2
                    parent[k3] = (kk, direction, amt)
                    node_of[k3] = (end[0], end[1], k2)
                    heapq.heappush(heap, (g2 + h(end[0], end[1], end[2]), g2, k3))
        return None

    def _unwind(self, kk, parent, node_of, th0: float) -> list[Primitive]:
        p = self.params
        out: list[Primitive] = []
        while parent[kk] is not None:
            prev, direction, amt = parent[kk]
            x, y, k = node_of[kk]
            end = Pose2(x, y, wrap_angle(th0 + k * self.dtheta))
            if direction == 0:
                out.append(Primitive(0, amt, 0.0, end))
            else:
                out.append(Primitive(direction, p.step_m, amt, end))
            kk = prev
        out.reverse()
        return merge(out)


def merge(plan: list[Primitive]) -> list[Primitive]:
    """Consecutive primitives of the same kind (direction and curvature) as one."""
    out: list[Primitive] = []
    for q in plan:
        last = out[-1] if out else None
        if last is not None and last.direction == q.direction and \
                last.curvature == q.curvature and \
                (q.direction != 0 or math.copysign(1.0, last.amount) ==
                 math.copysign(1.0, q.amount)):
            out[-1] = Primitive(q.direction, last.amount + q.amount, q.curvature, q.end)
        else:
            out.append(q)
    return out


class ManeuverRun:
    """The execution of one plan by odometry progress (module docstring)."""

    PROGRESS_M = 0.01
    PROGRESS_RAD = 0.1

    def __init__(self, plan: list[Primitive], t_s: float, pose: Pose2,
                 params: ManeuverParams | None = None) -> None:
        if not plan:
            raise InputError("maneuver run: an empty plan")
        self.plan = plan
        self.params = params if params is not None else ManeuverParams()
        self.index = 0
        self.started_s = t_s
        self.done = False
        self.completed = False
        self._begin(pose)
        self._progress = (t_s, pose.x_m, pose.y_m, pose.yaw_rad)

    def _begin(self, pose: Pose2) -> None:
        self._travelled = 0.0
        self._turned = 0.0
        self._last = pose

    def update(self, t_s: float, pose: Pose2) -> tuple[float, float] | None:
        """The ``(v, ω)`` to send at ``t_s``; None once the run has ended (``completed``
        tells whether the whole plan was driven)."""
        if self.done:
            return None
        p = self.params
        last = self._last
        self._travelled += math.hypot(pose.x_m - last.x_m, pose.y_m - last.y_m)
        self._turned += wrap_angle(pose.yaw_rad - last.yaw_rad)
        self._last = pose
        _, px, py, pyaw = self._progress
        if (math.hypot(pose.x_m - px, pose.y_m - py) >= self.PROGRESS_M or
                abs(wrap_angle(pose.yaw_rad - pyaw)) >= self.PROGRESS_RAD):
            self._progress = (t_s, pose.x_m, pose.y_m, pose.yaw_rad)
        if t_s - self._progress[0] >= p.give_up_s or t_s - self.started_s >= p.max_s:
            self.done = True
            return None
        while True:
            q = self.plan[self.index]
            finished = (abs(self._turned) >= abs(q.amount) if q.direction == 0 else
                        self._travelled >= q.amount)
            if not finished:
                break
            self.index += 1
            if self.index >= len(self.plan):
                self.done = self.completed = True
                return None
            self._begin(pose)
        q = self.plan[self.index]
        if q.direction == 0:
            return 0.0, math.copysign(p.omega_radps, q.amount)
        v = q.direction * p.v_mps
        return v, v * q.curvature
