"""The body guard: no motion whose swept footprint leaves touch-confirmed ground.

The reactive policies choose a heading along rays from the body centre; the body is a
``length_m × width_m`` box, and turning swings its corners out to the half diagonal (0.265 m
for the 0.45 × 0.28 m Eleven) — over ground the ±60° forward tentacle may never have
touched. The guard checks a command before it goes out:

**Swept check.** The motion is predicted by :func:`rollout`: from the odometry pose and the
current speeds, track ``(v, ω)`` for ``hold_s``, then brake to a stop (``accel_mps2``,
``alpha_radps2``), poses every 25 ms. The *swept cells* are the
grid cells whose centres lie in the footprint box grown by ``margin_m`` at any predicted pose
but not in the grown box at the current pose (what the motion adds). Of these, the check
counts the OCCUPIED ones and the UNKNOWN ones the arm can reach from here (within
``reach_m`` of the mount and ``joint_limit_rad`` of the body axis: only those can be
confirmed by sweeping; off the grid counts as unknown). A motion is *safe* when no swept
cell is OCCUPIED and at most ``unknown_cells`` are UNKNOWN — any number once the wanted
motion has waited ``sense_wait_s`` for them (what the arm has swept at and still not
confirmed it cannot). With ``blind_cells`` set (None by default), the UNKNOWN swept cells
the arm cannot reach — where a turn in place swings the rear corners — may number at most
that, waiting or not: sensing cannot confirm them, so another motion (an arc, the back-off
along the trail) must be found. With ``grow_m > 0`` (0 by default) the UNKNOWN cells within
``grow_m`` of an OCCUPIED one count as OCCUPIED: contacts are points on extended
obstacles, and the ground beside a touched corner that no sweep has cleared is most likely
more of it. With ``reverse_blind_cells`` set (None by default), a reversing motion — a
back-off, or a command with ``v < 0`` — may sweep at most that many UNKNOWN cells out of the
arm's reach: nothing behind the body is sensed, so it reverses only over ground it has stood
on or swept (:meth:`BodyGuard.reverse_ok`; the stack's pivot back-off uses it too). The
back-off's premise, that the ground behind is the trail, fails after a turn in place.

**Choice.** When the wanted command is safe it goes out unchanged. Otherwise the guard takes
the safe candidate nearest it — ``ω`` in {ω, ω/2, ω/4, 0} × ``v`` in {v, v_creep, v_creep/2,
0} (an arc clears a wall a turn in place would hit), nearness ``|Δω|·w_omega + |Δv|`` — with
``turn_radps`` set (None by default) also ``ω`` in {±turn, ±turn/2}, and a turn toward the
side of the wanted motion's OCCUPIED swept cells costs ``w_omega · turn`` more: a wanted
straight line that grazes a touched corner is otherwise refused with nothing but straight
creeps to offer. With ``turn_hold_s`` set (None by default), a substitute that turns the
other way than the wanted motion (or turns when it goes straight) holds that direction for
``turn_hold_s``: no candidate turning the opposite way is taken meanwhile — else a body
beside a touched cell turns to and fro between the two nearest safe turns, the one made safe
by the other's motion. With ``probe_wait`` (off by default), when the wanted motion meets an
OCCUPIED cell, the nearest candidate blocked only by unconfirmed ground the arm can reach
(the *probe*) is what the tentacle is aimed at (``GuardResult.sense``), and once the same
probe has been wanted for ``sense_wait_s`` it is taken as the wanted motion would be: the
wait for unconfirmed ground applied to the way round, not only to the way that is blocked.
A candidate that does not move the body (ω = 0 and |v| below ``STILL_V_MPS``) is never
one. When no candidate moves the body at all, the guard backs off straight at ``backoff_v_mps``
for ``backoff_s`` (the ground behind is the trail the body came along; checked the same
way), else stops. :class:`GuardResult` tells the stack where the unconfirmed cells were, so
the tentacle can be pointed at them (active sensing).

Frames: world (odometry) frame, metres, radians; ``v`` forward, ``ω`` CCW.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from tacplan.errors import InputError
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2


@dataclass(frozen=True, slots=True)
class GuardParams:
    """Body guard parameters (see the module docstring); raises InputError when out of
    range."""

    margin_m: float = 0.03
    hold_s: float = 0.3
    alpha_radps2: float = 4.0
    unknown_cells: int = 6
    v_creep_mps: float = 0.1
    w_omega: float = 0.3
    backoff_v_mps: float = 0.06
    backoff_s: float = 0.6
    sense_wait_s: float = 1.5
    blind_cells: int | None = None
    grow_m: float = 0.0
    reverse_blind_cells: int | None = None
    turn_radps: float | None = None
    probe_wait: bool = False
    turn_hold_s: float | None = None

    def __post_init__(self) -> None:
        if self.turn_hold_s is not None and not (math.isfinite(self.turn_hold_s) and
                                                 self.turn_hold_s > 0):
            raise InputError(f"body guard turn_hold_s = {self.turn_hold_s!r}: out of range")
        if self.turn_radps is not None and not (math.isfinite(self.turn_radps) and
                                                self.turn_radps > 0):
            raise InputError(f"body guard turn_radps = {self.turn_radps!r}: out of range")
        if not (math.isfinite(self.grow_m) and self.grow_m >= 0):
            raise InputError(f"body guard grow_m = {self.grow_m!r}: out of range")
        for name in ("blind_cells", "reverse_blind_cells"):
            v = getattr(self, name)
            if v is not None and not v >= 0:
                raise InputError(f"body guard {name} = {v!r}: out of range")
        for name, ok in (("margin_m", self.margin_m >= 0), ("hold_s", self.hold_s > 0),
                         ("alpha_radps2", self.alpha_radps2 > 0),
                         ("unknown_cells", self.unknown_cells >= 0),
                         ("v_creep_mps", self.v_creep_mps > 0), ("w_omega", self.w_omega >= 0),
                         ("backoff_v_mps", self.backoff_v_mps > 0),
                         ("backoff_s", self.backoff_s >= 0),
                         ("sense_wait_s", self.sense_wait_s >= 0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                raise InputError(f"body guard {name} = {v!r}: out of range")


@dataclass(frozen=True, slots=True)
class SweptCheck:
    """Swept cells of one predicted motion: how many are OCCUPIED / UNKNOWN, the world
    positions ``(K, 2)`` of the unknown ones' centres, how many unknown ones the arm cannot
    reach, and the mean lateral offset (m, + left of the body axis) of the OCCUPIED ones."""

    occupied: int
    unknown: int
    unknown_xy: np.ndarray
    blind: int = 0
    occupied_side_m: float = 0.0


@dataclass(frozen=True, slots=True)
class GuardResult:
    """The guard's verdict on one tick: the command to send, whether it differs from the
    wanted one, whether it is a back-off, and the wanted motion's check."""

    v_mps: float
    omega_radps: float
    changed: bool
    backoff: bool
    wanted: SweptCheck
    sense: SweptCheck | None = None  # where the tentacle should look (None: ``wanted``)

    @property
    def sensed(self) -> SweptCheck:
        """The check whose unconfirmed cells the tentacle should confirm."""
        return self.wanted if self.sense is None else self.sense


def rollout(pose: Pose2, v0_mps: float, w0_radps: float, v_mps: float, omega_radps: float,
            hold_s: float, accel_mps2: float, alpha_radps2: float, dt_s: float = 0.025,
            max_s: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses ``(x, y, yaw)`` every ``dt_s`` of a unicycle that starts at ``pose`` moving at
    ``(v0, ω0)``, tracks ``(v, ω)`` for ``hold_s`` and then brakes to a stop, its speeds
    changing at most ``accel_mps2`` / ``alpha_radps2`` (midpoint integration; at most
    ``max_s``)."""
    x, y, th = pose.x_m, pose.y_m, pose.yaw_rad
    v, w = v0_mps, w0_radps
    dv, dw = accel_mps2 * dt_s, alpha_radps2 * dt_s
    xs, ys, ts = [], [], []
    t = 0.0
    while t < max_s:
        tv, tw = (v_mps, omega_radps) if t < hold_s else (0.0, 0.0)
        v += min(max(tv - v, -dv), dv)
        w += min(max(tw - w, -dw), dw)
        mid = th + 0.5 * w * dt_s
        x += v * dt_s * math.cos(mid)
        y += v * dt_s * math.sin(mid)
        th += w * dt_s
        t += dt_s
        xs.append(x)
        ys.append(y)
        ts.append(th)
        if t >= hold_s and v == 0.0 and w == 0.0:
            break
    return np.array(xs), np.array(ys), np.array(ts)


class BodyGuard:
    """The body guard on a world model (module docstring)."""

    def __init__(self, world: WorldModel, length_m: float, width_m: float,
                 accel_mps2: float, mount_xy_m: tuple[float, float], reach_m: float,
                 joint_limit_rad: float, params: GuardParams | None = None) -> None:
        self.world = world
        self.accel_mps2 = accel_mps2
        self.mount_xy_m = mount_xy_m
        self.reach_m = reach_m
        self.joint_limit_rad = joint_limit_rad
        self.params = params if params is not None else GuardParams()
        m = self.params.margin_m
        self.hl = 0.5 * length_m + m
        self.hw = 0.5 * width_m + m
        self.radius_m = math.hypot(self.hl, self.hw)
        self._backoff_until = -math.inf
        self._unknown_since: float | None = None
        self._tolerate_unknown = False
        self._probe_key: tuple[float, float] | None = None
        self._probe_since = -math.inf
        self._held_sign = 0.0  # turn_hold_s: the direction of a substitute turned away
        self._held_until = -math.inf
        self.checks = 0
        #: set by the stack while its jam watch finds the arm caught (``jam_blind``): the
        #: arm confirms nothing then, so a motion may sweep no UNKNOWN cell at all
        self.arm_jammed = False
        #: set by the stack while its jam watch finds the arm caught (``held_wait``): the
        #: wait for unconfirmed ground (``sense_wait_s``) then starts again — a held arm
        #: is not sensing what it is aimed at
        self.arm_held = False

    def check(self, pose: Pose2, v_mps: float, omega_radps: float, v0_mps: float = 0.0,
              w0_radps: float = 0.0) -> SweptCheck:
        """The swept check of ``(v, ω)`` from ``pose`` moving at ``(v0, ω0)``."""
        p = self.params
        px, py, pth = rollout(pose, v0_mps, w0_radps, v_mps, omega_radps, p.hold_s,
                              self.accel_mps2, p.alpha_radps2)
        return self.sweep(pose, px, py, pth)

    def sweep(self, pose: Pose2, px: np.ndarray, py: np.ndarray,
              pth: np.ndarray) -> SweptCheck:
        """The swept check of the body moving from ``pose`` through the poses
        ``(px, py, pth)`` (arrays of one length, world frame): what :meth:`check` counts for
        a rollout, for any sequence of poses."""
        self.checks += 1
        cx, cy, lo, touched = self._window(pose, px, py)
        # only touched and unconfirmed cells can count: confirmed-free ones (most of a
        # window on explored ground) are left out of the pose-by-cell test
        rows, cols = np.nonzero(touched | (lo >= self.world.occupancy.l_free))
        if rows.size == 0:
            return SweptCheck(0, 0, np.empty((0, 2)))
        return self._tally(pose, px, py, pth, cx[cols], cy[rows], lo[rows, cols],
                           touched[rows, cols])

    def _window(self, pose: Pose2, px: np.ndarray, py: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The cells a motion through ``(px, py)`` from ``pose`` can sweep or be blocked
        by: their column centres ``cx``, row centres ``cy``, log-odds ``[row, col]`` (off the
        grid: 0, unknown) and which count as touched (grown by ``grow_m`` over unconfirmed
        ground)."""
        g = self.world.geometry
        p = self.params
        reach = self.radius_m + g.resolution_m + p.grow_m  # contacts just outside count
        x0, x1 = min(px.min(), pose.x_m) - reach, max(px.max(), pose.x_m) + reach
        y0, y1 = min(py.min(), pose.y_m) - reach, max(py.max(), pose.y_m) + reach
        ix0, iy0 = g.world_to_cell(np.array([x0]), np.array([y0]))
        ix1, iy1 = g.world_to_cell(np.array([x1]), np.array([y1]))
        jx = np.arange(int(ix0[0]), int(ix1[0]) + 1)
        jy = np.arange(int(iy0[0]), int(iy1[0]) + 1)
        cx, cy = g.cell_centre(jx, jy)
        occ = self.world.occupancy
        lo = occ.window(jy, jx)
        touched = lo > occ.l_occupied
        if p.grow_m > 0 and touched.any():  # unknown ground next to a contact: the obstacle
            r = p.grow_m / g.resolution_m
            k = math.floor(r)
            ky, kx = np.mgrid[-k:k + 1, -k:k + 1]
            near = ndimage.binary_dilation(touched, structure=kx ** 2 + ky ** 2 <= r * r)
            touched = touched | (near & (lo >= occ.l_free))
        return cx, cy, lo, touched

    def _tally(self, pose: Pose2, px: np.ndarray, py: np.ndarray, pth: np.ndarray,
               gx: np.ndarray, gy: np.ndarray, lo: np.ndarray, touched: np.ndarray
               ) -> SweptCheck:
        """The check counted over the cells at ``(gx, gy)`` (arrays of one shape, with
        their log-odds and touched flags; the unknown cells' centres in their row-major
        order) swept by the poses ``(px, py, pth)`` and not inside the box at ``pose``."""
        occ = self.world.occupancy
        c0, s0 = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        dx, dy = gx - pose.x_m, gy - pose.y_m
        here = (np.abs(dx * c0 + dy * s0) <= self.hl) & (np.abs(-dx * s0 + dy * c0) <= self.hw)
        axes = (-1,) + (1,) * gx.ndim  # poses first, then the cells' shape
        cs, sn = np.cos(pth).reshape(axes), np.sin(pth).reshape(axes)
        ddx, ddy = gx[None] - px.reshape(axes), gy[None] - py.reshape(axes)
        inside = ((np.abs(ddx * cs + ddy * sn) <= self.hl) &
                  (np.abs(-ddx * sn + ddy * cs) <= self.hw)).any(axis=0)
        swept = inside & ~here
        occupied = swept & touched
        side = 0.0
        n_occ = int(np.count_nonzero(occupied))
        if n_occ:
            side = float(np.mean(-dx[occupied] * s0 + dy[occupied] * c0))
        unknown = swept & (lo >= occ.l_free) & ~occupied
        blind = 0
        if unknown.any():  # only what the arm can reach from here can be confirmed
            mx = pose.x_m + c0 * self.mount_xy_m[0] - s0 * self.mount_xy_m[1]
            my = pose.y_m + s0 * self.mount_xy_m[0] + c0 * self.mount_xy_m[1]
            ex, ey = gx - mx, gy - my
            b = (np.arctan2(ey, ex) - pose.yaw_rad + math.pi) % (2 * math.pi) - math.pi
            reach = (np.hypot(ex, ey) <= self.reach_m) & (np.abs(b) <= self.joint_limit_rad)
            blind = int(np.count_nonzero(unknown & ~reach))
            unknown &= reach
        return SweptCheck(n_occ, int(np.count_nonzero(unknown)),
                          np.column_stack([gx[unknown], gy[unknown]]), blind, side)

    #: :meth:`turn_room`'s pose spacing along the shift (m) and the turn (rad).
    TURN_ROOM_STEP_M = 0.01
    TURN_ROOM_STEP_RAD = math.radians(5.0)

    def turn_room(self, pose: Pose2, turn_rad: float, max_m: float = 0.3,
                  step_m: float = 0.03, overshoot_rad: float = 0.25, shared: bool = True
                  ) -> tuple[float, float] | None:
        """Where along its axis the body has room to turn in place by ``turn_rad``: the
        shift ``d`` (m, + forward) of least ``|d|`` ≤ ``max_m`` (multiples of ``step_m``,
        backward first at equal ``|d|``) and the turn direction (±1) such that driving
        straight by ``d`` and then turning through ``turn_rad`` (either way round: the short
        way first, ``overshoot_rad`` beyond it) sweeps no OCCUPIED cell, a backward shift
        passes :meth:`reverse_ok` and a forward one sweeps no UNKNOWN cell (the shift
        ignores the rays' free distance: it goes only over ground known to be free); None
        when there is none. ``d = 0`` (no shift) is tried first. Poses every 1 cm and 5°
        (``TURN_ROOM_STEP_*``); as in :meth:`check`, cells inside the grown box where the
        body stands now do not count. The search takes one window for all its poses and
        tallies a shift over the cells of its lane only (within the box's half width of the
        axis, outside the box now) and a turn over the touched cells within the box's half
        diagonal of its centre; ``shared=False`` gives each shift and turn a full
        :meth:`sweep` of its own instead (the same answer, slower: the reference for tests
        and ``bench/bench_explore_tick.py``)."""
        short = math.remainder(turn_rad, 2 * math.pi) + 0.0  # no -0.0
        turns = [short, short - math.copysign(2 * math.pi, short)] if short else [0.0]
        c0, s0 = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        n = math.floor(max_m / step_m + 1e-9)
        # one window for the whole search (every pose lies within n·step of the body), its
        # cells that can count picked once: each candidate then costs only its tally
        cells = hits = ()
        if shared:
            ends = np.array([-n * step_m, n * step_m])
            cx, cy, lo, touched = self._window(pose, pose.x_m + ends * c0,
                                               pose.y_m + ends * s0)
            rows, cols = np.nonzero(touched | (lo >= self.world.occupancy.l_free))
            cells = cx[cols], cy[rows], lo[rows, cols], touched[rows, cols]
            # their body-frame coordinates now: a shift along the axis moves the box along
            # u only, so it can cover only the cells of its lane (and never counts those
            # inside the box now)
            dx, dy = cells[0] - pose.x_m, cells[1] - pose.y_m
            u, w = dx * c0 + dy * s0, -dx * s0 + dy * c0
            lane = (np.abs(w) <= self.hw + 1e-9) & \
                ~((np.abs(u) <= self.hl) & (np.abs(w) <= self.hw))
            trows, tcols = np.nonzero(touched)  # a turn's verdict needs only touched cells
            hits = cx[tcols], cy[trows], lo[trows, tcols], np.ones(trows.size, dtype=bool)

        def swept(px: np.ndarray, py: np.ndarray, pth: np.ndarray, cs) -> SweptCheck:
            if not shared:
                return self.sweep(pose, px, py, pth)
            self.checks += 1
            if cs[0].size == 0:
                return SweptCheck(0, 0, np.empty((0, 2)))
            return self._tally(pose, px, py, pth, *cs)

        def lane_of(d: float):
            """The cells that can count for a straight shift by ``d`` along the axis."""
            if not shared:
                return ()
            keep = lane & (u >= min(d, 0.0) - self.hl - 1e-9) & \
                (u <= max(d, 0.0) + self.hl + 1e-9)
            return tuple(col[keep] for col in cells)

        def near(x: float, y: float):
            """The touched cells a box centred at ``(x, y)`` can cover, whatever its yaw."""
            if not shared:
                return ()
            keep = np.hypot(hits[0] - x, hits[1] - y) <= self.radius_m + 1e-9
            return tuple(col[keep] for col in hits)

        for k in range(n + 1):
            for d in ((0.0,) if k == 0 else (-k * step_m, k * step_m)):
                m = max(1, math.ceil(abs(d) / self.TURN_ROOM_STEP_M))
                f = np.linspace(0.0, d, m + 1)[1:] if d else np.zeros(1)
                sx, sy = pose.x_m + f * c0, pose.y_m + f * s0
                if d:
                    shift = swept(sx, sy, np.full_like(f, pose.yaw_rad), lane_of(d))
                    if shift.occupied or (d < 0 and not self.reverse_ok(shift)) or (
                            d > 0 and (shift.unknown or shift.blind)):
                        continue
                for turn in turns:
                    a = turn + math.copysign(overshoot_rad, turn)
                    th = pose.yaw_rad + np.linspace(0.0, a, max(2, math.ceil(
                        abs(a) / self.TURN_ROOM_STEP_RAD) + 1))
                    # the shift itself sweeps no touched cell: the turn's poses decide
                    c = swept(np.full_like(th, sx[-1]), np.full_like(th, sy[-1]), th,
                              near(sx[-1], sy[-1]))
                    if c.occupied == 0:
                        return d, math.copysign(1.0, turn)
        return None

    def safe(self, c: SweptCheck, v_mps: float = 0.0) -> bool:
        """No OCCUPIED swept cell and at most ``unknown_cells`` UNKNOWN ones (any number
        once the tentacle has been aimed at them for ``sense_wait_s``); with
        ``blind_cells`` set, also at most that many UNKNOWN cells the arm cannot reach;
        reversing (``v_mps < 0``), also :meth:`reverse_ok`. While ``arm_jammed``, no
        UNKNOWN cell at all: a caught arm confirms nothing, however long it is aimed."""
        if self.arm_jammed:
            return self._passable(c, v_mps) and c.unknown == 0
        return self._passable(c, v_mps) and (self._tolerate_unknown or
                                             c.unknown <= self.params.unknown_cells)

    def _passable(self, c: SweptCheck, v_mps: float) -> bool:
        """:meth:`safe` but for the UNKNOWN cells the arm can still confirm."""
        p = self.params
        return c.occupied == 0 and (p.blind_cells is None or c.blind <= p.blind_cells) and \
            (v_mps >= 0.0 or self.reverse_ok(c))

    def reverse_ok(self, c: SweptCheck) -> bool:
        """A reversing motion's check passes ``reverse_blind_cells``: it sweeps at most that
        many UNKNOWN cells the arm cannot reach (always true when that is None). Behind the
        body nothing can be sensed; only ground it has stood on or swept is known."""
        r = self.params.reverse_blind_cells
        return r is None or c.blind <= r

    def candidates(self, v_mps: float, omega_radps: float,
                   side_m: float = 0.0) -> list[tuple[float, float]]:
        """The commands tried in place of a refused ``(v, ω)``, nearest first (module
        docstring); ``side_m`` is the lateral side (+ left) of what blocks it."""
        p = self.params
        vs = sorted({v_mps, min(v_mps, p.v_creep_mps), min(v_mps, 0.5 * p.v_creep_mps),
                     p.v_creep_mps, 0.0}, reverse=True)
        ws = [omega_radps, 0.5 * omega_radps, 0.25 * omega_radps, 0.0] if omega_radps else [0.0]
        if p.turn_radps is not None:
            tr = p.turn_radps
            ws = list(dict.fromkeys([*ws, tr, -tr, 0.5 * tr, -0.5 * tr]))

        def cost(v: float, w: float) -> float:
            toward = p.turn_radps is not None and side_m * w > 0  # into what blocks it
            return abs(w - omega_radps) * p.w_omega + abs(v - v_mps) + \
                (p.w_omega * p.turn_radps if toward else 0.0)

        return [(v, w) for _, v, w in sorted(
            (cost(v, w), v, w) for v in vs for w in ws
            if (v, w) != (v_mps, omega_radps) and not self._still(v, w))]

    #: A command slower than this (m/s) and not turning is standing still: never a substitute.
    STILL_V_MPS = 1e-9

    @classmethod
    def _still(cls, v_mps: float, omega_radps: float) -> bool:
        """Whether ``(v, ω)`` does not move the body. A policy's turn in place can carry a
        forward speed of a few 1e-17 m/s (``1 − |e|/e₀`` rounded at ``|e| = e₀``); its
        ``(v, 0)`` candidate is then a stop that passed for a motion, and the body stood
        still with safe turns on offer (room-clutter seed 89: 10 s, ``stuck``)."""
        return omega_radps == 0.0 and abs(v_mps) < cls.STILL_V_MPS

    def filter(self, t_s: float, pose: Pose2, v0_mps: float, w0_radps: float,
               v_mps: float, omega_radps: float, substitute: bool = True) -> GuardResult:
        """The command to send for the wanted ``(v, ω)`` at ``t_s`` with the body at ``pose``
        moving at ``(v0, ω0)`` (module docstring). With ``substitute`` False (a planned
        maneuver) the wanted command goes out or the body stops — no other candidate, no
        back-off — while the wait for unconfirmed ground runs as usual."""
        p = self.params
        cur = (v0_mps, w0_radps)
        self._tolerate_unknown = False
        wanted = self.check(pose, v_mps, omega_radps, *cur)
        if wanted.occupied == 0 and wanted.unknown > p.unknown_cells:
            if self._unknown_since is None or self.arm_held:
                self._unknown_since = t_s
            # sensed for long enough: what is still unknown the arm cannot confirm
            self._tolerate_unknown = t_s - self._unknown_since >= p.sense_wait_s
        else:
            self._unknown_since = None
        if not substitute:
            self._backoff_until = -math.inf
            self._probe_key = None
            if self.safe(wanted, v_mps):
                return GuardResult(v_mps, omega_radps, False, False, wanted)
            return GuardResult(0.0, 0.0, True, False, wanted)
        if t_s < self._backoff_until:
            back = self.check(pose, -p.backoff_v_mps, 0.0, *cur)
            if self.safe(back, -p.backoff_v_mps):
                return GuardResult(-p.backoff_v_mps, 0.0, True, True, wanted)
            self._backoff_until = -math.inf
        if self.safe(wanted, v_mps):
            self._probe_key = None
            return GuardResult(v_mps, omega_radps, False, False, wanted)
        probe: tuple[float, float, SweptCheck] | None = None
        side = wanted.occupied_side_m if wanted.occupied else 0.0
        held = self._held_sign if t_s < self._held_until else 0.0
        for v, w in self.candidates(v_mps, omega_radps, side):
            if held * w < 0.0:  # the other way than the turn held (turn_hold_s)
                continue
            c = self.check(pose, v, w, *cur)
            if self.safe(c, v):
                if probe is None:
                    self._probe_key = None
                if p.turn_hold_s is not None and w * omega_radps <= 0.0 and w != 0.0:
                    self._held_sign, self._held_until = math.copysign(1.0, w), \
                        t_s + p.turn_hold_s
                return GuardResult(v, w, True, False, wanted,
                                   None if probe is None else probe[2])
            if p.probe_wait and probe is None and wanted.occupied and self._passable(c, v):
                probe = (v, w, c)
                if self._probe_key != (v, w):
                    self._probe_key, self._probe_since = (v, w), t_s
                elif t_s - self._probe_since >= p.sense_wait_s:  # sensed: what is left
                    return GuardResult(v, w, True, False, wanted, c)  # cannot be confirmed
        if probe is None:
            self._probe_key = None
        sense = None if probe is None else probe[2]
        back = self.check(pose, -p.backoff_v_mps, 0.0, *cur)
        if self.safe(back, -p.backoff_v_mps):
            self._backoff_until = t_s + p.backoff_s
            return GuardResult(-p.backoff_v_mps, 0.0, True, True, wanted, sense)
        return GuardResult(0.0, 0.0, True, False, wanted, sense)
