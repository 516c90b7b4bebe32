"""Trail recovery: when the body stalls, rewind the motion that brought it there.

A touch-only robot has no sensing behind it, and a stalled one (the guard refusing every
motion the local policy asks for, a turn in place with no room, two goals pulling opposite
ways) cannot tell by itself which way is clear — except the way it came: every pose on the
odometry trail is one the body has already stood in. :class:`TrailRecovery` keeps that
trail as poses — one whenever the body has moved ``spacing_m`` or turned ``spacing_rad``
since the last, the last ``keep_m`` of travel — with the heading *unwrapped* (a turn of
+100° is kept as +100°, not −260°), and watches progress: when the body has moved less than
``stall_m`` over the last ``stall_s``, it takes over the command and retraces the trail
backwards for ``back_m`` of travel (or what there is of it): the trail poses are targets in
reverse order, each reached within ``reach_m`` and ``reach_rad`` (or drawn level with it,
``|e_x| < reach_m/2``, within ``3·reach_m`` to the side: a unicycle cannot step sideways,
and the lateral term corrects toward the next); toward one, with the
error ``(e_x, e_y)`` in the body frame and ``e_ψ`` the unwrapped heading error,

    v = clamp(gain_v·e_x, ±v_mps),   ω = clamp(gain_w·e_ψ + gain_y·e_y·sign(e_x), ±omega_max),

and a target closer than ``reach_m`` but not yet at its heading is turned to in place —
undoing the turn the body made, in the direction it made it, so the swept area is the one
it swept then (when the body spun a full turn or more there, the whole disk has been
swept and the short way round is taken instead). The recovery then hands the command back
and reports itself so the caller can drop the goal that led there. It ends early after
``max_s``; after one, the stall clock restarts (what is left of the trail stays for the
next).

Frames: the odometry (world) frame of :class:`~tacplan.types.Pose2`; metres, seconds,
radians; ``v`` forward (negative: reversing), ``ω`` counter-clockwise.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from tacplan.errors import InputError
from tacplan.types import Pose2


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class RecoveryParams:
    """Trail recovery parameters (module docstring); raises InputError when out of range."""

    stall_s: float = 3.0
    stall_m: float = 0.05
    back_m: float = 0.3
    v_mps: float = 0.08
    omega_max_radps: float = 1.0
    gain_v: float = 4.0
    gain_w: float = 2.0
    gain_y: float = 4.0
    reach_m: float = 0.02
    reach_rad: float = 0.08
    spacing_m: float = 0.02
    spacing_rad: float = 0.08
    keep_m: float = 3.0
    max_s: float = 12.0

    def __post_init__(self) -> None:
        for name in ("stall_s", "stall_m", "back_m", "v_mps", "omega_max_radps", "gain_v",
                     "gain_w", "gain_y", "reach_m", "reach_rad", "spacing_m", "spacing_rad",
                     "keep_m", "max_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"recovery {name} = {v!r}: must be finite and > 0")
        if self.keep_m < self.back_m:
            raise InputError(f"recovery keep_m = {self.keep_m} < back_m = {self.back_m}")


class TrailRecovery:
    """The trail and the stall watch of one run (module docstring)."""

    def __init__(self, params: RecoveryParams | None = None) -> None:
        self.params = params if params is not None else RecoveryParams()
        p = self.params
        # (x, y, unwrapped yaw); its travel since the first kept in _travel
        self._trail: deque[tuple[float, float, float]] = deque()
        self._travel: deque[float] = deque()  # cumulative travel (m) at each trail pose
        self._odo_m = 0.0
        self._hist: deque[tuple[float, float, float]] = deque()  # t, x, y over stall_s
        self._yaw_u: float | None = None
        self._prev: tuple[float, float, float] | None = None  # x, y, wrapped yaw
        self._active = False
        self._started_s = 0.0
        self._start_travel = 0.0
        self.recoveries = 0
        self._keep_m = p.keep_m
        self._yaw_shift = 0.0  # added to the trail's yaws (a multiple of 2π, see update)

    @property
    def active(self) -> bool:
        """Whether a recovery is under way."""
        return self._active

    def trail(self) -> list[tuple[float, float, float]]:
        """The trail poses kept, oldest first: ``(x, y, unwrapped yaw)``."""
        return list(self._trail)

    def _track(self, pose: Pose2) -> float:
        """Update the unwrapped heading and the travelled distance; the unwrapped yaw."""
        if self._prev is None:
            self._yaw_u = pose.yaw_rad
        else:
            px, py, pyaw = self._prev
            self._yaw_u += _wrap(pose.yaw_rad - pyaw)
            self._odo_m += math.hypot(pose.x_m - px, pose.y_m - py)
        self._prev = (pose.x_m, pose.y_m, pose.yaw_rad)
        assert self._yaw_u is not None
        return self._yaw_u

    def _record(self, t_s: float, x: float, y: float, yaw_u: float) -> None:
        p = self.params
        tr = self._trail
        if not tr or math.hypot(x - tr[-1][0], y - tr[-1][1]) >= p.spacing_m or \
                abs(yaw_u - tr[-1][2]) >= p.spacing_rad:
            tr.append((x, y, yaw_u))
            self._travel.append(self._odo_m)
            while len(tr) > 2 and self._odo_m - self._travel[1] >= self._keep_m:
                tr.popleft()
                self._travel.popleft()
        h = self._hist
        h.append((t_s, x, y))
        # keep one entry at least stall_s old: the window then spans the whole stall_s
        while len(h) > 1 and t_s - h[1][0] >= p.stall_s:
            h.popleft()

    def _stalled(self, t_s: float, x: float, y: float) -> bool:
        h = self._hist
        if not h or t_s - h[0][0] < self.params.stall_s - 1e-9:
            return False  # not watched long enough yet
        return max(math.hypot(px - x, py - y) for _, px, py in h) < self.params.stall_m

    def update(self, t_s: float, pose: Pose2) -> tuple[float, float] | None:
        """The ``(v, ω)`` to send instead of the stack's command at ``t_s`` (None: the
        stack's own). Call once per tick with the odometry pose."""
        p = self.params
        x, y = pose.x_m, pose.y_m
        yaw_u = self._track(pose)
        if not self._active:
            self._record(t_s, x, y, yaw_u)
            if not (self._stalled(t_s, x, y) and len(self._trail) >= 2 and
                    self._odo_m - self._travel[0] >= p.stall_m):
                return None  # (a body that only turned in place has no way back to take)
            self._active = True
            self._started_s = t_s
            self._start_travel = self._odo_m
            self.recoveries += 1
        tr = self._trail
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        lo = hi = yaw_u
        popped = False
        while len(tr) > 1 and math.hypot(tr[-2][0] - x, tr[-2][1] - y) < p.reach_m:
            _, _, ya = tr.pop()  # a turn made here: aim at its start (the unwrapped yaw
            self._travel.pop()   # keeps the way it was made)
            lo, hi = min(lo, ya + self._yaw_shift), max(hi, ya + self._yaw_shift)
            popped = True
        if popped:
            ya = tr[-1][2] + self._yaw_shift
            lo, hi = min(lo, ya), max(hi, ya)
            if hi - lo >= 2.0 * math.pi:  # it spun a full turn here: the whole disk is
                # swept, so the short way round is as safe (not turn after turn back)
                self._yaw_shift += yaw_u + _wrap(ya - yaw_u) - ya
        while tr:
            tx, ty, tyaw = tr[-1]
            tyaw += self._yaw_shift
            ex, ey = c * (tx - x) + s * (ty - y), -s * (tx - x) + c * (ty - y)
            epsi = tyaw - yaw_u
            level = abs(ex) < 0.5 * p.reach_m and abs(ey) < 3.0 * p.reach_m  # alongside
            if (math.hypot(ex, ey) < p.reach_m or level) and abs(epsi) < p.reach_rad \
                    and len(tr) > 1:
                tr.pop()  # reached: the next one back (the last pose stays as the trail end)
                self._travel.pop()
                continue
            break
        done = (self._odo_m - self._start_travel >= p.back_m or t_s - self._started_s >= p.max_s
                or (len(tr) < 2 and math.hypot(ex, ey) < p.reach_m and abs(epsi) < p.reach_rad))
        if done:
            self._active = False
            self._hist.clear()
            self._record(t_s, x, y, yaw_u)
            return None
        if math.hypot(ex, ey) < p.reach_m:  # there, not yet at its heading: undo the turn
            v = 0.0
            w = p.gain_w * epsi
        else:
            v = min(max(p.gain_v * ex, -p.v_mps), p.v_mps)
            w = p.gain_w * epsi + p.gain_y * ey * math.copysign(1.0, ex)
        return (v, min(max(w, -p.omega_max_radps), p.omega_max_radps))
