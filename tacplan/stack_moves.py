"""The body's own moves around the policy's command: the stack's turn and arm handling.

:class:`BodyMoves` is the part of :class:`tacplan.stack.Stack` (a mixin of it) that moves
the body when the policy's command alone would not do, each documented at its method:

- the **pivot guard**'s turn in place (:meth:`BodyMoves._pivot_turn`): one direction held,
  never swinging into a touched cell, a short back-off when both ways are blocked;
- **room to turn** (:meth:`BodyMoves._turn_room`): a turn the guards keep refusing first
  drives the least straight shift from which it is clear;
- the **arm release** (:meth:`BodyMoves._release_arm`): an arm caught ahead of its lateral
  line (:mod:`tacplan.local.arm_jam`, fed every tick by :meth:`BodyMoves._watch_jam`) is
  freed by backing the body as far as the map says.

Their state is set up by ``Stack.__init__``; the constants (speeds, distances, times) are
class attributes, so a test or an experiment can read them on ``Stack``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tacplan.local.body_guard import GuardResult
from tacplan.local.protocol import Decision
from tacplan.types import Command, RobotState


class Shift(NamedTuple):
    """A shift of :meth:`Stack._turn_room` under way: from ``(x0, y0, yaw0)`` by ``d_m``
    along the body axis, at most until ``until_s``, then the turn in direction ``sign``."""

    x0: float
    y0: float
    yaw0: float
    d_m: float
    until_s: float
    sign: float

    def done_m(self, pose) -> float:
        """How far along the body axis of the start the body at ``pose`` has come (m)."""
        return (pose.x_m - self.x0) * math.cos(self.yaw0) + \
            (pose.y_m - self.y0) * math.sin(self.yaw0)


class BodyMoves:
    """The pivot guard, room to turn and the arm release of :class:`tacplan.stack.Stack`
    (see the module docstring); a mixin: the attributes it uses are set up by
    ``Stack.__init__``."""

    #: A command slower than this (m/s) that turns is a turn in place for :meth:`_pivot_turn`.
    PIVOT_V_MPS = 0.02
    #: A turn in place keeps its direction while the pivots follow each other this closely (s).
    PIVOT_HOLD_S = 0.5
    #: Back-off of a turn in place that would swing the body into a touched cell (m/s, s).
    PIVOT_BACK_V_MPS = 0.06
    PIVOT_BACK_S = 0.5

    def _pivot_turn(self, state: RobotState, command: Command) -> Command:
        """Turns in place (explore): keep one direction, and never swing into a touched cell.

        A command with ``v < PIVOT_V_MPS`` and ``ω ≠ 0`` keeps the direction of the turn in
        place before it while they follow within ``PIVOT_HOLD_S`` (the reactive choice may
        flip between two headings half a turn apart: the body then stands still). Its swept
        body (``self.pivot``'s check, OCCUPIED cells only) must not meet a touched cell; else
        the other direction is taken when that one is clear, and once both were blocked in one
        turn the body backs off straight at ``PIVOT_BACK_V_MPS`` for ``PIVOT_BACK_S`` when
        that is clear (room to turn; no see-saw between two blocked directions). With
        ``pivot_strict`` a direction is blocked, too, where the body guard's check of it
        meets a touched cell (its margin and horizon differ from the pivot guard's)."""
        t = state.t_s
        pivot = self.pivot
        assert pivot is not None
        if t < self._pivot_back_until:
            back = pivot.check(state.odom, -self.PIVOT_BACK_V_MPS, 0.0, state.v_mps,
                               state.omega_radps)
            if back.occupied == 0 and pivot.reverse_ok(back):
                return Command(-self.PIVOT_BACK_V_MPS, 0.0, command.tentacle)
            self._pivot_back_until = -math.inf
        if not self._turns_in_place(command):
            self._pivot_sign = 0.0
            self._pivot_blocked = set()
            return command
        w = abs(command.omega_radps)
        sign = math.copysign(1.0, command.omega_radps)
        if self._pivot_sign and t - self._pivot_t_s <= self.PIVOT_HOLD_S:
            sign = self._pivot_sign
        else:
            self._pivot_blocked = set()
        self._pivot_t_s = t
        for sg in (sign, -sign):
            if sg in self._pivot_blocked:
                continue
            if self._pivot_clear(state, command.v_mps, sg * w):
                self._pivot_sign = sg
                return Command(command.v_mps, sg * w, command.tentacle)
            self._pivot_blocked.add(sg)
        self._turn_blocked_radps = w  # both ways blocked: Stack._turn_room may find room
        back = pivot.check(state.odom, -self.PIVOT_BACK_V_MPS, 0.0, state.v_mps,
                           state.omega_radps)
        self._pivot_blocked = set()
        if back.occupied == 0 and pivot.reverse_ok(back):
            self._pivot_back_until = t + self.PIVOT_BACK_S
            self._pivot_sign = 0.0
            return Command(-self.PIVOT_BACK_V_MPS, 0.0, command.tentacle)
        self._pivot_sign = sign
        return Command(command.v_mps, sign * w, command.tentacle)

    #: :meth:`_turn_room`: a turn in place the body guard refuses this long asks for room (s);
    SHIFT_REFUSED_S = 0.5
    #: the shift's speed (m/s), its longest (m) and step (m), its time allowance beyond
    #: ``|d| / v`` (s), and the least time between two searches (s).
    SHIFT_V_MPS = 0.06
    SHIFT_MAX_M = 0.3
    SHIFT_STEP_M = 0.03
    SHIFT_SLACK_S = 2.0
    SHIFT_GAP_S = 1.0

    def _turn_room(self, state: RobotState, command: Command, decision: Decision
                   ) -> tuple[Command, bool]:
        """Room to turn (explore, ``turn_room``): a turn in place that both directions of
        the pivot guard refused (it would back off 3 cm and try again), or that the body
        guard has refused for ``SHIFT_REFUSED_S``, is replaced by a straight *shift* along
        the body axis to the nearest place from which the turn to the policy's heading is
        clear (:meth:`BodyGuard.turn_room` of the body guard, else the pivot guard; at most
        ``SHIFT_MAX_M``), driven at ``SHIFT_V_MPS`` by odometry; when it ends the pivot
        guard turns the way found clear. A shift ends at its distance, after ``|d|/v +
        SHIFT_SLACK_S``, or when the body guard stops it on a touched cell; searches are
        ``SHIFT_GAP_S`` apart. Returns the command and whether it is a shift."""
        t = state.t_s
        pose = state.odom
        sh = self._shift
        if sh is not None:
            if abs(sh.done_m(pose)) < abs(sh.d_m) - 0.005 and t < sh.until_s:
                return self._shift_command(sh.d_m, command), True
            self._end_shift(t, "done" if t < sh.until_s else "cancelled")
            self._pivot_sign, self._pivot_t_s = sh.sign, t  # turn the way found clear
            return command, False
        refused = self._refused_since is not None and t - self._refused_since >= \
            self.SHIFT_REFUSED_S
        w = self._turn_blocked_radps or (abs(command.omega_radps) if refused and
                             self._turns_in_place(command) else 0.0)
        if not (w and t >= self._shift_after and math.isfinite(decision.rel_heading_rad)):
            return command, False
        guard = self.guard if self.guard is not None else self.pivot
        assert guard is not None
        self._shift_after = t + self.SHIFT_GAP_S
        self._refused_since = None
        room = guard.turn_room(pose, decision.rel_heading_rad, self.SHIFT_MAX_M,
                               self.SHIFT_STEP_M)
        if room is None:
            self.shifts["none"] += 1
            return command, False
        d, sign = room
        self._pivot_sign, self._pivot_t_s = sign, t
        self._pivot_back_until = -math.inf
        if d == 0.0:
            self.shifts["in_place"] += 1
            return Command(0.0, sign * w, command.tentacle), False
        self.shifts["started"] += 1
        self._shift = Shift(pose.x_m, pose.y_m, pose.yaw_rad, d,
                             t + abs(d) / self.SHIFT_V_MPS + self.SHIFT_SLACK_S, sign)
        return self._shift_command(d, command), True

    #: :meth:`_release_arm`: the longest backing to free a jammed arm and its step (m),
    #: how far beyond the caught joint angle a touched cell holds the arm (rad), how fast
    #: (m/s), the time allowance beyond ``d/v`` (s), the least time between two releases
    #: (s) and how far the joint must come back from where it was caught to be freed (rad).
    RELEASE_MAX_M = 0.2
    RELEASE_STEP_M = 0.025
    RELEASE_PAD_RAD = math.radians(20.0)
    RELEASE_V_MPS = 0.06
    RELEASE_SLACK_S = 1.5
    RELEASE_GAP_S = 2.0
    RELEASE_FREED_RAD = math.radians(30.0)

    #: :meth:`_watch_jam`: a jam ends (as an event) after this long not jammed (s).
    JAM_END_S = 1.0

    def _watch_jam(self, state: RobotState) -> tuple[bool, tuple[str, str] | None]:
        """Feed the jam watch this tick's encoder angle under the sweep last commanded;
        the time since the last tick counts to ``jammed_s`` when it finds the arm jammed.
        Returns whether it is, and the event when that changed: ``arm_jammed`` (where the
        joint is held, against the sweep asked) or, once it has not been jammed for
        ``JAM_END_S`` (the sensing sweep changes every tick, and the watch's verdict with
        it: a dog-leg run had 143 events without this), ``arm_jam_end`` (how long it
        was)."""
        t = state.t_s
        tc = self._last_tentacle
        jammed = tc is not None and self.jam_watch.update(t, state.joint_rad, tc)
        if jammed and self._jam_t is not None:
            self.jammed_s += max(t - self._jam_t, 0.0)
        self._jam_t = t
        event = None
        if jammed:
            if self._jam_since is None:
                self._jam_since = t
                assert tc is not None
                event = ("arm_jammed",
                         f"joint held at {math.degrees(self.jam_watch.joint_mean()):.0f} deg "
                         f"against a sweep of {math.degrees(tc.centre_rad):.0f} +- "
                         f"{math.degrees(abs(tc.amplitude_rad)):.0f} deg")
            self._jam_last = t
        elif self._jam_since is not None and t - self._jam_last >= self.JAM_END_S:
            event = ("arm_jam_end", f"after {self._jam_last - self._jam_since:.1f} s")
            self._jam_since = None
        return jammed, event

    def _release_arm(self, state: RobotState, command: Command, recovering: bool,
                     jammed: bool) -> tuple[Command, bool]:
        """Arm release (``arm_release``: explore, and the gated route stacks). When
        :class:`JamWatch` finds the joint caught on one side of its sweep
        (:mod:`tacplan.local.arm_jam`), the release starts if the arm points ahead of its
        lateral line (``cos φ > 0``: caught behind something ahead of the mount) and the
        map says how far backing frees it
        (:meth:`_release_distance`: the touched cells that hold it leave the arm's reach
        within ``RELEASE_MAX_M``). The body then backs that far straight along its axis at
        ``RELEASE_V_MPS`` by odometry, through the guards like a shift (no substitutes:
        refused, the release ends). It ends at its distance, after ``d/v +
        RELEASE_SLACK_S``, or when the joint has come ``RELEASE_FREED_RAD`` back toward the
        sweep's centre; releases are ``RELEASE_GAP_S`` apart, and none starts while the
        trail recovery or a room-to-turn shift drives. Measured first as a fixed 10 cm
        after any jam: room-clutter 30/40 against 36/40 (the arm stopped by the face of the
        crate ahead, backed off again and again, freed none) — hence the map's verdict;
        forward releases of arms caught behind the lateral line (dragged along a side wall
        by a turn) freed none — moving along the axis does not take the mount away from
        the wall, and turning away swings the rear into it. Only while the body guard
        holds the body for unconfirmed ground (the arm needed): dog-leg 30/40 against
        35/40, room no better (docs/explore.md). Returns the command and whether it is a
        release."""
        watch = self.jam_watch
        t, pose = state.t_s, state.odom
        sh = self._release
        if sh is not None:
            if recovering:
                self._end_release(t, "ended")
                return command, False
            back = math.copysign(1.0, self._release_centre - self._release_joint)
            if back * (state.joint_rad - self._release_joint) >= self.RELEASE_FREED_RAD:
                outcome = "freed"
            elif abs(sh.done_m(pose)) < abs(sh.d_m) - 0.005 and t < sh.until_s:
                return self._shift_command(sh.d_m, command, self.RELEASE_V_MPS), True
            else:
                outcome = "ended"
            self._end_release(t, outcome)
            return command, False
        if not jammed or recovering or self._shift is not None or t < self._release_after:
            return command, False
        phi = watch.joint_mean()
        assert self._last_tentacle is not None
        centre = self._last_tentacle.centre_rad
        back = self._release_distance(pose, phi, centre) if math.cos(phi) > 0.0 else None
        if back is None:
            return command, False
        d = -back
        self._release_joint = phi
        self._release_centre = centre
        self._release = Shift(pose.x_m, pose.y_m, pose.yaw_rad, d,
                               t + abs(d) / self.RELEASE_V_MPS + self.RELEASE_SLACK_S, 0.0)
        self.releases["started"] += 1
        return self._shift_command(d, command, self.RELEASE_V_MPS), True

    def _release_distance(self, pose, phi_rad: float, centre_rad: float) -> float | None:
        """How far the body must back to free the arm, by the map: the touched cells
        within the arm's reach of the mount whose bearing lies from ``RELEASE_PAD_RAD``
        beyond the caught joint angle ``phi_rad`` (the encoder reads the stall plus the
        joint's creep past it, so what holds the arm lies a little further out) to the
        sweep's centre are what holds it; the least multiple of ``RELEASE_STEP_M`` up to
        ``RELEASE_MAX_M`` that takes every one of their centres beyond the arm's length
        of the backed mount. None when none of those distances will do (a face the arm
        rests on), and when no touched cell is there (nothing known holds the arm) —
        ``release_unknown_m`` then, when set (the wall or post the caught arm cannot
        touch with its tip is often not on the map yet)."""
        g = self.world.geometry
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        mx, my = self._kin.mount_world(pose)
        L = self.config.tentacle.arm_length_m
        reach = L + g.resolution_m
        ix, iy = g.world_to_cell(np.array([mx - reach, mx + reach]),
                                 np.array([my - reach, my + reach]))
        jx = np.arange(int(ix[0]), int(ix[1]) + 1)
        jy = np.arange(int(iy[0]), int(iy[1]) + 1)
        cx, cy = g.cell_centre(jx, jy)
        occ = self.world.occupancy
        rows, cols = np.nonzero(occ.window(jy, jx) > occ.l_occupied)
        dx, dy = cx[cols] - mx, cy[rows] - my
        b = (np.arctan2(dy, dx) - pose.yaw_rad + math.pi) % (2 * math.pi) - math.pi
        out = math.copysign(1.0, phi_rad - centre_rad)  # which side the arm is caught on
        lo, hi = sorted((phi_rad + out * self.RELEASE_PAD_RAD, centre_rad))
        hold = (np.hypot(dx, dy) <= reach) & (b >= lo) & (b <= hi)
        if not hold.any():
            return self.release_unknown_m
        ax, ay = dx[hold], dy[hold]  # from the mount, world frame
        n = math.floor(self.RELEASE_MAX_M / self.RELEASE_STEP_M + 1e-9)
        for k in range(1, n + 1):
            d = k * self.RELEASE_STEP_M
            if np.all(np.hypot(ax + d * c, ay + d * s) > L):
                return d
        return None

    def _end_release(self, t_s: float, outcome: str) -> None:
        """The release under way ends at ``t_s`` (``outcome`` counted: "freed" or
        "ended"); the watch starts a new window and the next release waits
        ``RELEASE_GAP_S``."""
        self._release = None
        self._release_after = t_s + self.RELEASE_GAP_S
        self.releases[outcome] += 1
        self.jam_watch.reset()

    def _shift_command(self, d_m: float, command: Command, v_mps: float | None = None
                       ) -> Command:
        """Straight along the body axis toward a shift of ``d_m`` (the tentacle as in
        ``command``)."""
        v = self.SHIFT_V_MPS if v_mps is None else v_mps
        return Command(math.copysign(v, d_m), 0.0, command.tentacle)

    def _end_shift(self, t_s: float, outcome: str) -> None:
        """The shift under way ends at ``t_s`` (``outcome``: "done" or "cancelled",
        counted); the next search waits ``SHIFT_GAP_S``."""
        self._shift = None
        self.shifts[outcome] += 1
        self._shift_after = t_s + self.SHIFT_GAP_S

    def _watch_refusal(self, t_s: float, command: Command, res: GuardResult,
                       shifting: bool) -> None:
        """Track how long the body guard has refused a turn in place on touched cells (for
        :meth:`_turn_room`); a shift it stops on a touched cell is cancelled."""
        if shifting:
            if res.changed and res.wanted.occupied and self._shift is not None:
                self._end_shift(t_s, "cancelled")
            return
        if self._turns_in_place(command) and res.changed and res.wanted.occupied:
            if self._refused_since is None:
                self._refused_since = t_s
        else:
            self._refused_since = None

    def _pivot_clear(self, state: RobotState, v_mps: float, omega_radps: float) -> bool:
        """The pivot guard's check of a turn meets no touched cell (with ``pivot_strict``,
        nor does the body guard's)."""
        guards = [self.pivot]
        if self.pivot_strict and self.guard is not None:
            guards.append(self.guard)
        return all(g.check(state.odom, v_mps, omega_radps, state.v_mps,
                           state.omega_radps).occupied == 0 for g in guards if g is not None)

    @classmethod
    def _turns_in_place(cls, command: Command) -> bool:
        """A command slower than ``PIVOT_V_MPS`` that turns."""
        return command.v_mps < cls.PIVOT_V_MPS and command.omega_radps != 0.0

    def _pivot_check(self, state: RobotState, command: Command) -> Command:
        """A turn in place of the trail recovery (a servo onto its trail: no held
        direction) that would swing the body into a touched cell is not made: the body
        stands (and the recovery gives up when it makes no progress)."""
        assert self.pivot is not None
        if not self._turns_in_place(command):
            return command
        c = self.pivot.check(state.odom, command.v_mps, command.omega_radps, state.v_mps,
                             state.omega_radps)
        return command if c.occupied == 0 else Command(0.0, 0.0, command.tentacle)
