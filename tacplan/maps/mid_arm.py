"""Where a corner met mid-arm is: triangulated from the stalled arm's lines.

A corner inside the tentacle's reach meets the arm before its tip: the joint stalls where
the *straight* arm first touches the corner, the arm bends around it, and the tip force
stays near zero (:mod:`tacplan.sim.tentacle`, point 4). The encoder's stall angle therefore
gives a line from the mount through the corner, but not how far along it the corner is;
the bent arc wraps past the corner into free space, so none of its points is the corner.

While the body moves (driving, or turning: the mount is ahead of the body centre), the
next stalls on the same corner give other lines through it. :class:`MidArmLocator` keeps
the lines of the last ``window_s`` and, for each new line, intersects it with every kept
line of the same bend sign (the arm lags its sweep, so the sign says from which side it
met the corner) that comes from a mount at least ``min_baseline_m`` away and differs by
at least ``min_angle_rad``. An intersection counts when it lies on both arms (``s_min_m``
to ``L + tol``) and is supported by at least ``min_support`` kept lines passing within
``tol_m`` of it, counted once per mount position and only if ``min_angle_rad`` off the
new line (the new line included): lines from two different corners meet somewhere, but
the lines of one stall episode, seen from a moving mount, agree. The best-supported
intersection (ties: the widest angle), refined to the point nearest its supporting lines
(least squares), is the corner. A line is kept only when its mount has moved 5 mm from the
last kept line's (a standing mount adds no view). Without an intersection — the body
standing still, or the first samples of an episode — :meth:`MidArmLocator.add` returns the
point of the straight arm at ``fallback_frac`` of its length (on the simulator the corner
lies on that line at 0.21–0.35 m of the 0.35 m arm, 10th–90th percentile; ``None``
disables the fallback).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from tacplan.errors import InputError
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.types import Pose2


@dataclass(frozen=True, slots=True)
class MidArmParams:
    """Triangulation of mid-arm contacts (see the module doc)."""

    window_s: float = 1.5
    min_baseline_m: float = 0.01
    min_angle_rad: float = math.radians(3.0)
    tol_m: float = 0.01
    min_support: int = 3
    s_min_m: float = 0.03
    fallback_frac: float | None = 0.9

    def __post_init__(self) -> None:
        for name in ("window_s", "min_baseline_m", "min_angle_rad", "tol_m", "s_min_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"mid-arm {name}: {v!r} must be a finite number >= 0")
        if self.min_support < 2:
            raise InputError(f"mid-arm min_support: {self.min_support!r} must be >= 2 "
                             "(two lines make an intersection)")
        f = self.fallback_frac
        if f is not None and not (math.isfinite(f) and 0 < f <= 1):
            raise InputError(f"mid-arm fallback_frac: {f!r} must be in (0, 1] or None")


class MidArmLocator:
    """Corners met mid-arm, from the stall lines of a moving mount (module doc)."""

    def __init__(self, kinematics: TentacleKinematics, params: MidArmParams | None = None,
                 ) -> None:
        self.kin = kinematics
        self.p = params if params is not None else MidArmParams()
        self.arm_m = kinematics.cfg.arm_length_m
        self._lines: deque[tuple[float, float, float, float, float, float]] = deque()
        self.triangulated = 0  # points returned from an intersection
        self.fallbacks = 0  # points returned on the straight arm at fallback_frac

    def line(self, pose: Pose2, joint_rad: float) -> tuple[float, float, float, float]:
        """The straight arm's line: mount ``(x, y)`` and unit direction (world frame)."""
        mx, my = self.kin.mount_world(pose)
        th = pose.yaw_rad + joint_rad
        return mx, my, math.cos(th), math.sin(th)

    def add(self, t_s: float, pose: Pose2, joint_rad: float, bend_rad: float
            ) -> tuple[float, float] | None:
        """One mid-arm sample → where the corner is (world frame), or None (no
        intersection yet and no fallback)."""
        p = self.p
        while self._lines and self._lines[0][0] < t_s - p.window_s:
            self._lines.popleft()
        mx, my, ux, uy = self.line(pose, joint_rad)
        sign = 1.0 if bend_rad >= 0 else -1.0
        best = self._intersect(mx, my, ux, uy, sign)
        if not self._repeats(mx, my, sign):
            self._lines.append((t_s, mx, my, ux, uy, sign))
        if best is not None:
            self.triangulated += 1
            return best
        if p.fallback_frac is None:
            return None
        self.fallbacks += 1
        s = p.fallback_frac * self.arm_m
        return mx + s * ux, my + s * uy

    #: A line whose mount is this close to the last kept one's is not kept (m).
    SAME_MOUNT_M = 0.005
    #: Intersections tried per sample: the kept lines at the widest angles to the new one.
    CANDIDATES = 16

    def _repeats(self, mx: float, my: float, sign: float) -> bool:
        """Whether the new line's mount is within ``SAME_MOUNT_M`` of the last kept line of
        its sign (a standing or creeping mount: hardly another view, and every kept line
        makes the support count slower). The line is still intersected."""
        for _, bx, by, _, _, sg in reversed(self._lines):
            if sg == sign:
                return math.hypot(bx - mx, by - my) < self.SAME_MOUNT_M
        return False

    def _intersect(self, mx: float, my: float, ux: float, uy: float, sign: float
                   ) -> tuple[float, float] | None:
        p = self.p
        if len(self._lines) < p.min_support - 1:
            return None
        a = np.array(self._lines)
        a = a[a[:, 5] == sign]
        if len(a) < p.min_support - 1:
            return None
        bx, by, vx, vy = a[:, 1], a[:, 2], a[:, 3], a[:, 4]
        cross = ux * vy - uy * vx  # sin of the angle between the lines
        base = np.hypot(bx - mx, by - my)
        ok = (np.abs(cross) >= math.sin(p.min_angle_rad)) & (base >= p.min_baseline_m)
        if not ok.any():
            return None
        idx = np.flatnonzero(ok)
        if len(idx) > self.CANDIDATES:
            idx = idx[np.argsort(-np.abs(cross[idx]))[:self.CANDIDATES]]
        bx, by, vx, vy, cross = bx[idx], by[idx], vx[idx], vy[idx], cross[idx]
        # m + s·u = b + r·v  →  s = ((b − m) × v) / (u × v),  r = ((b − m) × u) / (u × v)
        dx, dy = bx - mx, by - my
        s = (dx * vy - dy * vx) / cross
        r = (dx * uy - dy * ux) / cross
        top = self.arm_m + p.tol_m
        on = (s >= p.s_min_m) & (s <= top) & (r >= p.s_min_m) & (r <= top)
        if not on.any():
            return None
        px, py, cross = mx + s[on] * ux, my + s[on] * uy, cross[on]
        # Support: kept lines of this sign passing within tol of the point, on their arm,
        # that are other views than the new line (min_angle off it), counted once per mount
        # position (min_baseline grid): repeats of one line from a standing mount pass
        # through every point of it and would support any intersection.
        qx = px[:, None] - a[None, :, 1]
        qy = py[:, None] - a[None, :, 2]
        along = qx * a[None, :, 3] + qy * a[None, :, 4]
        perp = np.abs(qx * a[None, :, 4] - qy * a[None, :, 3])
        other = np.abs(ux * a[:, 4] - uy * a[:, 3]) >= math.sin(p.min_angle_rad)
        through = (perp <= p.tol_m) & (along >= p.s_min_m) & (along <= top) & other[None, :]
        step = max(p.min_baseline_m, 1e-3)
        keys = np.round(a[:, 1:3] / step).astype(np.int64)
        _, mount_id = np.unique(keys[:, 0] * (1 << 32) + keys[:, 1], return_inverse=True)
        onehot = np.zeros((len(a), int(mount_id.max()) + 1), dtype=np.int64)
        onehot[np.arange(len(a)), mount_id] = 1
        sup = np.count_nonzero(through.astype(np.int64) @ onehot, axis=1) + 1  # + the new
        k = np.lexsort((-np.abs(cross), -sup))[0]
        if sup[k] < p.min_support:
            return None
        # Refined: the point nearest (least squares) to the new line and its supporters.
        bx, by = np.append(a[through[k], 1], mx), np.append(a[through[k], 2], my)
        vx, vy = np.append(a[through[k], 3], ux), np.append(a[through[k], 4], uy)
        m = np.array([[np.sum(1 - vx * vx), -np.sum(vx * vy)],
                      [-np.sum(vx * vy), np.sum(1 - vy * vy)]])
        rhs = np.array([np.sum((1 - vx * vx) * bx - vx * vy * by),
                        np.sum(-vx * vy * bx + (1 - vy * vy) * by)])
        if abs(np.linalg.det(m)) < 1e-12:
            return float(px[k]), float(py[k])
        qx, qy = np.linalg.solve(m, rhs)
        return float(qx), float(qy)
