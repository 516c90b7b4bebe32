"""Path guidance: where the route term points (DESIGN.md, Costs).

Every policy adds a route term ``λ_g·|wrap(θ − θ_ref)|/π``; θ_ref points from the robot
to the point ``lookahead_m`` ahead of its projection on the route — the course's centre
line when a policy runs standalone, the global path in the layered stack. Everything is in
the world-model (odometry) frame. Progress is tracked monotonically within a window, so a
self-crossing route (the figure-8) is not mistaken for its other branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.maps.polyline import Polyline
from tacplan.types import Pose2


@dataclass(frozen=True, slots=True)
class Guidance:
    """The guide's output for one pose: arc length along the path (m, cumulative over laps
    of a closed path), distance from it (m), the lookahead target and the reference heading
    (rad, world frame)."""

    s_m: float
    offset_m: float
    target_x_m: float
    target_y_m: float
    theta_ref_rad: float


class PathGuide:
    """Follows a polyline from a start position; :meth:`update` once per tick."""

    def __init__(self, points: np.ndarray, closed: bool, x_m: float, y_m: float,
                 lookahead_m: float = 0.5, window_m: float = 1.0) -> None:
        self.lookahead_m = lookahead_m
        self.window_m = window_m
        self.set_path(points, closed, x_m, y_m)

    def set_path(self, points: np.ndarray, closed: bool, x_m: float, y_m: float) -> None:
        """Follow a new path from the robot's position (no window: nearest point)."""
        self.path = Polyline(points, closed)
        self._s, _ = self.path.project(x_m, y_m)
        self._total = 0.0

    def update(self, pose: Pose2) -> Guidance:
        """Advance along the path to ``pose`` and give the reference heading."""
        s, off = self.path.project(pose.x_m, pose.y_m, self._s, self.window_m)
        ds = s - self._s
        if self.path.closed:  # unwrap across the closing point
            half = self.path.length_m / 2
            if ds > half:
                ds -= self.path.length_m
            elif ds < -half:
                ds += self.path.length_m
        self._total += ds
        self._s = s
        ahead = s + self.lookahead_m
        tx, ty = self.path.point_at(ahead)
        if not self.path.closed and ahead > self.path.length_m:
            # past the end of an open path: keep going the way its last segment points
            # (odometry may say the end is passed before the robot is really there)
            h = self.path.heading_at(self.path.length_m)
            over = ahead - self.path.length_m
            tx, ty = tx + over * math.cos(h), ty + over * math.sin(h)
        if math.hypot(tx - pose.x_m, ty - pose.y_m) < 1e-6:
            theta = self.path.heading_at(s)
        else:
            theta = math.atan2(ty - pose.y_m, tx - pose.x_m)
        return Guidance(self._total, off, tx, ty, theta)
