"""Arc-length polylines: projection with a search window, and points ahead.

A route (open or closed) or a global path is a polyline; a robot following it needs its
arc-length position ``s`` and a point some distance ahead. On a self-crossing route (the
figure-8) the nearest point is ambiguous at the crossing, so :meth:`Polyline.project`
searches only the segments within ``window_m`` of a previous ``s``.
"""

from __future__ import annotations

import math

import numpy as np

from tacplan.errors import GeometryError


class Polyline:
    """A polyline through ``points`` (N, 2); ``closed`` joins the last point to the first."""

    def __init__(self, points: np.ndarray, closed: bool = False) -> None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(pts) < 1 or not np.all(np.isfinite(pts)):
            raise GeometryError(f"polyline needs >= 1 finite point, got {pts.tolist()}")
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        if closed:
            pts = np.vstack([pts, pts[:1]])
        self.closed = closed
        self._a = pts[:-1].copy()
        self._d = pts[1:] - pts[:-1]
        self._len = np.hypot(self._d[:, 0], self._d[:, 1])
        self._s0 = np.concatenate([[0.0], np.cumsum(self._len)[:-1]])
        self.length_m = float(self._len.sum())
        self._inv = 1.0 / np.maximum(self._len ** 2, 1e-18)
        self._mid = self._s0 + self._len / 2

    def project(self, x_m: float, y_m: float, near_s: float | None = None,
                window_m: float = 1.0) -> tuple[float, float]:
        """Arc length ``s`` of the nearest point and the distance to it (m).

        With ``near_s``, only segments whose midpoint lies within ``window_m`` plus half
        their length of ``near_s`` (cyclically on a closed polyline) are searched.
        """
        t = ((x_m - self._a[:, 0]) * self._d[:, 0] + (y_m - self._a[:, 1]) * self._d[:, 1]) \
            * self._inv
        t = np.clip(t, 0.0, 1.0)
        px = self._a[:, 0] + t * self._d[:, 0]
        py = self._a[:, 1] + t * self._d[:, 1]
        dist = np.hypot(px - x_m, py - y_m)
        if near_s is not None and self.length_m > 0:
            gap = np.abs(self._mid - near_s)
            if self.closed:
                gap = np.minimum(gap, self.length_m - gap)
            far = gap > window_m + self._len / 2
            if not far.all():
                dist = np.where(far, np.inf, dist)
        k = int(np.argmin(dist))
        return float(self._s0[k] + t[k] * self._len[k]), float(dist[k])

    def point_at(self, s_m: float) -> tuple[float, float]:
        """The point at arc length ``s_m`` (wrapped on a closed polyline, clamped on an open
        one)."""
        if self.length_m <= 0:
            return float(self._a[0, 0]), float(self._a[0, 1])
        s = s_m % self.length_m if self.closed else min(max(s_m, 0.0), self.length_m)
        k = int(np.searchsorted(self._s0, s, side="right") - 1)
        k = min(max(k, 0), len(self._len) - 1)
        f = (s - self._s0[k]) / self._len[k] if self._len[k] > 0 else 0.0
        return (float(self._a[k, 0] + f * self._d[k, 0]),
                float(self._a[k, 1] + f * self._d[k, 1]))

    def points_at(self, s_m: np.ndarray) -> np.ndarray:
        """The points (K, 2) at arc lengths ``s_m`` (K,): :meth:`point_at`, vectorised."""
        s = np.asarray(s_m, dtype=np.float64)
        if self.length_m <= 0:
            return np.repeat(self._a[:1], len(s), axis=0)
        s = s % self.length_m if self.closed else np.clip(s, 0.0, self.length_m)
        k = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._len) - 1)
        seg = self._len[k]
        f = np.where(seg > 0, (s - self._s0[k]) / np.where(seg > 0, seg, 1.0), 0.0)
        return self._a[k] + f[:, None] * self._d[k]

    def heading_at(self, s_m: float) -> float:
        """Direction of travel (rad) at arc length ``s_m``."""
        if self.length_m <= 0:
            return 0.0
        s = s_m % self.length_m if self.closed else min(max(s_m, 0.0), self.length_m - 1e-12)
        k = int(np.searchsorted(self._s0, s, side="right") - 1)
        k = min(max(k, 0), len(self._len) - 1)
        return math.atan2(self._d[k, 1], self._d[k, 0])

    def tail(self, s_m: float) -> np.ndarray:
        """The polyline from arc length ``s_m`` to its end, as (K, 2) points (open
        polylines; ``s_m`` clamped)."""
        s = min(max(s_m, 0.0), self.length_m)
        start = np.array([self.point_at(s)])
        ends = self._s0 + self._len  # arc length at each segment's end vertex
        later = self._a[1:][ends[:-1] > s + 1e-12] if len(self._a) > 1 else self._a[:0]
        last = (self._a[-1] + self._d[-1])[None, :]
        return np.vstack([start, later, last])
