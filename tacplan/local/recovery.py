"""Trail recovery: when the body stalls, back out along the ground it came over.

A touch-only robot has no sensing behind it, and a stalled one (the guard refusing every
motion the local policy asks for, a turn in place with no room, two goals pulling opposite
ways) cannot tell by itself which way is clear — except the way it came: the odometry
trail is ground the body has already covered. :class:`TrailRecovery` keeps that trail (a
point every ``spacing_m`` of travel, at most ``keep_m`` of it) and watches progress: when
the body has moved less than ``stall_m`` over the last ``stall_s`` — and, with
``stall_rad`` set, turned less than that on net over the window (a turn in place toward a
new heading is progress; turning to and fro is not) — it takes over the
command and goes back along the trail for ``back_m`` (or what there is of it) at
``v_mps``, steering to the trail point ``lookahead_m`` back (``ω = gain·φ``, φ the bearing
of that point from the end of the body facing it, clamped to ``omega_max_radps``; speed
``v_mps·max(0, cos φ)``): in reverse when the trail lies behind, forward when the body
had turned round to face it (no turn in place to bring the rear round), then hands the
command back and reports the recovery so the caller can drop the goal that led there.
A recovery ends early after ``max_s``, and — with ``give_up_s`` set (None by default) —
when it has made no progress (moved ``PROGRESS_M`` or turned ``PROGRESS_RAD``) for
``give_up_s``: the guards refuse its way back (the stack's ``recovery_guarded``) and the
body should not sit out ``max_s`` waiting. After one, the stall clock restarts; the rest of
the trail stays for the next.

Measured alternatives (``bench/bench_explore.py``, explore defaults otherwise; "this"
is the trail recovery as it was then, overriding the guards — the guarded one with
``give_up_s`` is measured in :func:`tacplan.experiments.explore.build_explore_stack`):

- checking the way back against touched cells and stopping when it meets one: room-clutter
  seeds 0–3 2/4 → 1/4 (the stalls became ``stuck``);
- counting a net turn of ≥ 1 rad over the stall window as progress (``stall_rad``; 7 of 23
  recoveries traced on the dog-leg started during such a turn toward the goal): explore
  defaults otherwise, 7 trials gained and 5 lost of 100 (docs/explore.md), off;
- *rewinding* the trail as poses with unwrapped heading (turns in place undone the way they
  were made, so the swept area is the one swept then): seeds 0–19 maze-deadend 15/20 (this
  16/20), room-clutter 10/20 (9/20), dogleg-rubble 0/8 on seeds 0–2, 10–14 (this 3/8
  there, 5/20 in all): unwinding a long dither in place takes seconds, and the body ends
  ``stuck``.

Frames: the odometry (world) frame of :class:`~tacplan.types.Pose2`; metres, seconds,
radians; ``v`` forward (negative: reversing), ``ω`` counter-clockwise.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from tacplan.errors import InputError
from tacplan.types import Pose2, wrap_angle


@dataclass(frozen=True, slots=True)
class RecoveryParams:
    """Trail recovery parameters (module docstring); raises InputError when out of range."""

    stall_s: float = 4.0
    stall_m: float = 0.05
    back_m: float = 0.3
    v_mps: float = 0.08
    lookahead_m: float = 0.12
    gain: float = 1.5
    omega_max_radps: float = 0.6
    spacing_m: float = 0.02
    keep_m: float = 3.0
    max_s: float = 8.0
    give_up_s: float | None = None
    stall_rad: float | None = None

    def __post_init__(self) -> None:
        for name in ("stall_s", "stall_m", "back_m", "v_mps", "lookahead_m", "gain",
                     "omega_max_radps", "spacing_m", "keep_m", "max_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"recovery {name} = {v!r}: must be finite and > 0")
        if self.give_up_s is not None and not (math.isfinite(self.give_up_s) and
                                               self.give_up_s > 0):
            raise InputError(f"recovery give_up_s = {self.give_up_s!r}: must be finite and > 0")
        if self.stall_rad is not None and not (math.isfinite(self.stall_rad) and
                                               self.stall_rad > 0):
            raise InputError(f"recovery stall_rad = {self.stall_rad!r}: must be finite and > 0")
        if self.keep_m < self.back_m:
            raise InputError(f"recovery keep_m = {self.keep_m} < back_m = {self.back_m}")


class TrailRecovery:
    """The trail and the stall watch of one run (module docstring)."""

    #: Progress of a recovery for ``give_up_s``: moved this far (m) or turned this much (rad).
    PROGRESS_M = 0.01
    PROGRESS_RAD = 0.1

    def __init__(self, params: RecoveryParams | None = None) -> None:
        self.params = params if params is not None else RecoveryParams()
        p = self.params
        self._trail: deque[tuple[float, float]] = deque(
            maxlen=max(2, math.ceil(p.keep_m / p.spacing_m) + 1))
        self._hist: deque[tuple[float, float, float, float]] = deque()  # t x y yaw, unwrapped
        self._active = False
        self._started_s = 0.0
        self._backed_m = 0.0
        self._last: tuple[float, float] | None = None
        self._ahead: bool | None = None  # the trail lies ahead of the body (it turned round)
        self._progress: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # t x y yaw
        self.given_up = 0
        self.recoveries = 0

    @property
    def active(self) -> bool:
        """Whether a recovery is under way."""
        return self._active

    def cancel(self) -> None:
        """End a recovery that has just started (another response took the stall): the
        stall clock restarts, the trail stays."""
        self._active = False
        self._hist.clear()

    def restart_watch(self) -> None:
        """Restart the stall clock (the body was driven by something else meanwhile)."""
        self._hist.clear()

    def _record(self, t_s: float, x: float, y: float, yaw: float) -> None:
        if not self._trail or math.hypot(x - self._trail[-1][0],
                                         y - self._trail[-1][1]) >= self.params.spacing_m:
            self._trail.append((x, y))
        h = self._hist
        if h:  # heading unwrapped along the window: net turn = last - first
            yaw = h[-1][3] + wrap_angle(yaw - h[-1][3])
        h.append((t_s, x, y, yaw))
        # keep one entry at least stall_s old: the window then spans the whole stall_s
        while len(h) > 1 and t_s - h[1][0] >= self.params.stall_s:
            h.popleft()

    def _stalled(self, t_s: float, x: float, y: float) -> bool:
        h = self._hist
        p = self.params
        if not h or t_s - h[0][0] < p.stall_s - 1e-9:
            return False  # not watched long enough yet
        if p.stall_rad is not None and abs(h[-1][3] - h[0][3]) >= p.stall_rad:
            return False  # turning toward a new heading
        # oldest first: a moving body's is the farthest, and ends the scan at once
        return all(math.hypot(px - x, py - y) < p.stall_m for _, px, py, _ in h)

    def update(self, t_s: float, pose: Pose2) -> tuple[float, float] | None:
        """The ``(v, ω)`` to send instead of the stack's command at ``t_s`` (None: the
        stack's own). Call once per tick with the odometry pose."""
        p = self.params
        x, y = pose.x_m, pose.y_m
        if self._active:
            if self._last is not None:
                self._backed_m += math.hypot(x - self._last[0], y - self._last[1])
            self._last = (x, y)
            # the trail points the body has come back past are behind it now: drop them
            while len(self._trail) > 1 and math.hypot(
                    self._trail[-1][0] - x, self._trail[-1][1] - y) < p.lookahead_m:
                self._trail.pop()
            _, px, py, pyaw = self._progress
            if (math.hypot(x - px, y - py) >= self.PROGRESS_M or
                    abs(wrap_angle(pose.yaw_rad - pyaw)) >= self.PROGRESS_RAD):
                self._progress = (t_s, x, y, pose.yaw_rad)
            blocked = p.give_up_s is not None and t_s - self._progress[0] >= p.give_up_s
            self.given_up += blocked
            if (self._backed_m >= p.back_m or t_s - self._started_s >= p.max_s
                    or len(self._trail) < 2 or blocked):
                self._active = False
                self._hist.clear()  # the stall clock restarts; the rest of the trail stays
                return None
            tx, ty = self._trail[-1]
            bearing = math.atan2(ty - y, tx - x)
            if self._ahead is None:  # which end of the body faces the trail: kept throughout
                self._ahead = abs(wrap_angle(bearing - pose.yaw_rad)) < 0.5 * math.pi
            end = pose.yaw_rad if self._ahead else pose.yaw_rad + math.pi
            phi = wrap_angle(bearing - end)
            w = min(max(p.gain * phi, -p.omega_max_radps), p.omega_max_radps)
            speed = p.v_mps * max(0.0, math.cos(phi))  # turn that end onto the trail first
            return (speed if self._ahead else -speed, w)
        self._record(t_s, x, y, pose.yaw_rad)
        if self._stalled(t_s, x, y) and len(self._trail) >= 2:
            self._active = True
            self._started_s = t_s
            self._backed_m = 0.0
            self._last = (x, y)
            self._ahead = None
            self._progress = (t_s, x, y, pose.yaw_rad)
            self.recoveries += 1
            return self.update(t_s, pose)
        return None
