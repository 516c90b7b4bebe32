"""Progress along a course's route, the repetition rule, and the reference follower.

:class:`RouteTracker` follows a point (the robot's centre, world frame) along the route's
centre line and reports:

- ``progress_m``: signed centre-line metres travelled since the start (the projection on
  the centre line, searched in a window around the last one so the figure-8's crossing is
  not ambiguous; a closed route keeps counting across laps);
- ``repetitions``: for a closed route, the number of times the point crossed the start line
  in the direction of travel after, since the last repetition, winding around every
  required loop centre by at least ``(1 − winding_tolerance)·2π`` in its direction and
  advancing at least ``(1 − winding_tolerance)`` of the centre-line length (the DHS rule:
  both pylons looped in opposite directions, back across the start line); for an open route,
  1 once the finish line is crossed in the direction of travel;
- ``left_course``: the point is outside the course boundary or farther than the route's
  ``max_deviation_m`` from the centre line (measured within the search window: the lane
  the point is in). Once set it stays set.

:class:`PurePursuit` is the reference follower on the true map (Coulter 1992): it steers
toward the centre-line point ``lookahead_m`` ahead of the tracked progress.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.sim.course import Course, Route
from tacplan.sim.geometry import point_in_polygon
from tacplan.types import Command, Pose2, TentacleCommand, wrap_angle


def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def _segments_cross(p0, p1, q0, q1) -> bool:
    """Proper or touching intersection of two segments (pure Python, scalars)."""
    rx, ry = p1[0] - p0[0], p1[1] - p0[1]
    sx, sy = q1[0] - q0[0], q1[1] - q0[1]
    den = _cross(rx, ry, sx, sy)
    if abs(den) < 1e-15:
        return False
    qpx, qpy = q0[0] - p0[0], q0[1] - p0[1]
    t = _cross(qpx, qpy, sx, sy) / den
    u = _cross(qpx, qpy, rx, ry) / den
    return 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0


@dataclass(frozen=True, slots=True)
class RouteStatus:
    """A snapshot of the tracker: progress (m), repetitions, lateral error (m), flags."""

    progress_m: float
    repetitions: int
    lateral_error_m: float
    left_course: bool
    finished: bool


class RouteTracker:
    """Tracks a point along a route (see the module docstring for the rules).

    ``window_m`` is the half-width of the centre-line window searched for the projection.
    Call :meth:`update` with every new position (world frame, m), in order.
    """

    def __init__(self, course: Course, x_m: float, y_m: float, window_m: float = 1.0,
                 winding_tolerance: float = 0.25) -> None:
        route: Route = course.route
        self.route = route
        self.boundary = course.boundary
        pts = route.centre_line
        if route.closed:
            pts = np.vstack([pts, pts[:1]])
        self._a = pts[:-1].copy()
        self._b = pts[1:].copy()
        self._d = self._b - self._a
        self._len = np.hypot(self._d[:, 0], self._d[:, 1])
        self._s0 = np.concatenate([[0.0], np.cumsum(self._len)[:-1]])
        self.length_m = float(self._len.sum())
        self._inv_len2 = 1.0 / np.maximum(self._len ** 2, 1e-18)
        self._mid = self._s0 + self._len / 2
        self._half = self.length_m / 2
        self._reach = window_m + self._len / 2
        b = np.asarray(course.boundary)
        xs, ys = np.unique(np.round(b[:, 0], 12)), np.unique(np.round(b[:, 1], 12))
        self._rect = (float(xs[0]), float(ys[0]), float(xs[-1]), float(ys[-1])) \
            if len(b) == 4 and len(xs) == 2 and len(ys) == 2 else None
        self.window_m = window_m
        self.winding_tolerance = winding_tolerance
        self._s = self._project(x_m, y_m, None)[0]
        self._s_start = self._s
        self._total = 0.0
        self._total_at_rep = 0.0
        self._max_total = 0.0
        self._last = (x_m, y_m)
        self._wind = [0.0] * len(route.loops)
        self._ang = [math.atan2(y_m - lp.centre[1], x_m - lp.centre[0]) for lp in route.loops]
        self.repetitions = 0
        self.finished = False
        self.left_course = False
        self.lateral_error_m = self._project(x_m, y_m, None)[1]
        line = route.start_line if route.closed else route.finish_line
        assert line is not None
        self._line = (tuple(line[0]), tuple(line[1]))
        self._forward = self._forward_sign(line)

    def _forward_sign(self, line: np.ndarray) -> float:
        lx, ly = line[1] - line[0]
        for a, b in zip(self._a, self._b, strict=True):
            if _segments_cross(a, b, line[0], line[1]):
                return 1.0 if _cross(lx, ly, b[0] - a[0], b[1] - a[1]) > 0 else -1.0
        # The centre line does not cross the line: use its direction at the closest point.
        mid = (line[0] + line[1]) / 2
        j = int(np.argmin(np.hypot(*(self._a - mid).T)))
        return 1.0 if _cross(lx, ly, *self._d[j]) > 0 else -1.0

    def _project(self, x: float, y: float, around: float | None) -> tuple[float, float]:
        """Arc length (m) and distance (m) of the nearest centre-line point, searched within
        ``window_m`` of ``around`` (everywhere when None, or when the window is empty)."""
        px = x - self._a[:, 0]
        py = y - self._a[:, 1]
        t = np.clip((px * self._d[:, 0] + py * self._d[:, 1]) * self._inv_len2, 0.0, 1.0)
        ex = px - t * self._d[:, 0]
        ey = py - t * self._d[:, 1]
        d2 = ex * ex + ey * ey
        if around is not None:
            dm = self._mid - around
            if self.route.closed:
                dm = (dm + self._half) % self.length_m - self._half
            d2w = np.where(np.abs(dm) <= self._reach, d2, np.inf)
            j = int(np.argmin(d2w))
            if not math.isfinite(float(d2w[j])):
                j = int(np.argmin(d2))
        else:
            j = int(np.argmin(d2))
        return float(self._s0[j] + t[j] * self._len[j]), math.sqrt(float(d2[j]))

    @property
    def progress_m(self) -> float:
        """Signed centre-line distance travelled since the start (m)."""
        return self._total

    @property
    def max_progress_m(self) -> float:
        """The largest progress reached so far (m)."""
        return self._max_total

    def s_m(self) -> float:
        """The current arc-length position on the centre line (m, in [0, length))."""
        return self._s

    def update(self, x_m: float, y_m: float) -> RouteStatus:
        """Advance the tracker to a new position; returns the new status."""
        s_new, lateral = self._project(x_m, y_m, self._s)
        ds = s_new - self._s
        if self.route.closed:
            ds = (ds + self.length_m / 2) % self.length_m - self.length_m / 2
        self._s = s_new
        self._total += ds
        self._max_total = max(self._max_total, self._total)
        # Distance to the centre line within the window (the lane the robot is in).
        self.lateral_error_m = lateral
        for k, lp in enumerate(self.route.loops):
            a = math.atan2(y_m - lp.centre[1], x_m - lp.centre[0])
            self._wind[k] += wrap_angle(a - self._ang[k])
            self._ang[k] = a
        p0 = self._last
        p1 = (x_m, y_m)
        if _segments_cross(p0, p1, *self._line):
            lx = self._line[1][0] - self._line[0][0]
            ly = self._line[1][1] - self._line[0][1]
            side = _cross(lx, ly, p1[0] - p0[0], p1[1] - p0[1])
            if side * self._forward > 0:
                self._on_forward_crossing()
        self._last = p1
        if self._rect is not None:
            x0, y0, x1, y1 = self._rect
            outside = not (x0 <= x_m <= x1 and y0 <= y_m <= y1)
        else:
            outside = not bool(point_in_polygon([[x_m, y_m]], self.boundary)[0])
        if outside or self.lateral_error_m > self.route.max_deviation_m:
            self.left_course = True
        return self.status()

    def _on_forward_crossing(self) -> None:
        if not self.route.closed:
            if not self.finished:
                self.repetitions = 1
                self.finished = True
            return
        need = (1.0 - self.winding_tolerance) * 2 * math.pi
        wound = all(w * lp.turn >= need for w, lp in zip(self._wind, self.route.loops,
                                                          strict=True))
        advanced = self._total - self._total_at_rep >= \
            (1.0 - self.winding_tolerance) * self.length_m
        if wound and advanced:
            self.repetitions += 1
            self._wind = [0.0] * len(self.route.loops)
            self._total_at_rep = self._total

    def windings_rad(self) -> tuple[float, ...]:
        """Accumulated winding angle (rad, CCW positive) around each loop centre since the
        last repetition."""
        return tuple(self._wind)

    def status(self) -> RouteStatus:
        """The current status."""
        return RouteStatus(self._total, self.repetitions, self.lateral_error_m,
                           self.left_course, self.finished)

    def point_ahead(self, distance_m: float) -> tuple[float, float]:
        """The centre-line point ``distance_m`` ahead of the current position (wrapping on a
        closed route, clamped to the end of an open one)."""
        s = self._s + distance_m
        if self.route.closed:
            s %= self.length_m
        else:
            s = min(max(s, 0.0), self.length_m)
        j = int(np.searchsorted(self._s0, s, side="right") - 1)
        j = min(max(j, 0), len(self._s0) - 1)
        t = 0.0 if self._len[j] <= 0 else (s - self._s0[j]) / self._len[j]
        t = min(max(t, 0.0), 1.0)
        return (float(self._a[j, 0] + t * self._d[j, 0]),
                float(self._a[j, 1] + t * self._d[j, 1]))


class PurePursuit:
    """The reference follower: pure pursuit of the centre line from a pose (world frame).

    Each :meth:`command` updates its own :class:`RouteTracker` with the pose, takes the
    centre-line point ``lookahead_m`` ahead, and commands curvature ``κ = 2·y/ℓ²`` (``y``
    the point's lateral offset in the robot frame, ``ℓ`` its distance) at ``v_mps``,
    scaled down so ``|ω| ≤ omega_max_radps``, and turning in place when the point is more
    than ``turn_in_place_rad`` off the heading. On the true pose and the true map this is
    the "reference planner" of the metrics.
    """

    def __init__(self, course: Course, pose: Pose2, v_mps: float = 0.25,
                 lookahead_m: float = 0.45, omega_max_radps: float = 1.2,
                 turn_in_place_rad: float = math.radians(75.0),
                 tentacle: TentacleCommand | None = None) -> None:
        if not (v_mps > 0 and lookahead_m > 0 and omega_max_radps > 0):
            raise ValueError("PurePursuit: v_mps, lookahead_m and omega_max_radps must be > 0")
        self.tracker = RouteTracker(course, pose.x_m, pose.y_m)
        self.v_mps = v_mps
        self.lookahead_m = lookahead_m
        self.omega_max_radps = omega_max_radps
        self.turn_in_place_rad = turn_in_place_rad
        self.tentacle = tentacle if tentacle is not None else TentacleCommand()

    def command(self, pose: Pose2) -> Command:
        """The follower's command at ``pose`` (also advances its tracker)."""
        self.tracker.update(pose.x_m, pose.y_m)
        if self.tracker.finished:
            return Command(0.0, 0.0, self.tentacle)
        tx, ty = self.tracker.point_ahead(self.lookahead_m)
        lx, ly = pose.to_local(tx, ty)
        ell2 = max(lx * lx + ly * ly, 1e-9)
        bearing = math.atan2(ly, lx)
        if abs(bearing) > self.turn_in_place_rad:
            return Command(0.0, math.copysign(self.omega_max_radps, bearing), self.tentacle)
        kappa = 2.0 * ly / ell2
        v = self.v_mps
        omega = v * kappa
        if abs(omega) > self.omega_max_radps:
            v = self.omega_max_radps / abs(kappa)
            omega = math.copysign(self.omega_max_radps, omega)
        return Command(v, omega, self.tentacle)
