"""The physical tentacle: a yaw joint on the body's front, a flexible arm, and what happens
when the arm meets the course.

Model (noise-free; the sensors add noise, see :mod:`tacplan.sim.sensors`):

1. **Motor.** The joint motor tracks a target ψ: the sweep ``centre + amplitude·sin(phase)``
   (phase advancing at ``2π·rate_hz``), the hold angle, or 0 when stowed; ψ moves at most
   ``joint_rate_max_radps`` and stays within ``±joint_limit_rad``.
2. **Free arm.** The arm is straight (length ``L``, from the mount) while nothing blocks it,
   and the joint angle φ equals ψ. Blocking is exact: for the current mount position the
   set of world angles at which a straight arm of length ``L`` meets geometry is computed as
   angular intervals (each wall/edge clipped to the disc of radius ``L`` about the mount;
   each circle by its tangent or rim-intersection angles). The joint moves from its last
   angle toward ψ and stops at the first interval boundary it meets (the *stall angle*
   φ_c). If the body's own motion pushed an obstacle over the arm, the arm is first pushed
   out to the interval boundary (away from where it was sweeping when it is in contact,
   else the nearest boundary).
3. **Tip contact** (the boundary is where the geometry crosses the rim of the arm's reach):
   the motor's overtravel ``δ = |ψ − φ_c|`` loads the tip: force
   ``F = overtravel_stiffness_n_per_rad·δ`` (the sensor clips at 98 N). The joint creeps on
   by ``η = min(creep_ratio·δ, creep_max_rad)`` past the stall angle (encoder shows it; it
   stalls for good at ``creep_max_rad``) while the arm bends back against the obstacle; the
   bend β is solved (Illinois root finding) so the constant-curvature arm's tip — exactly the
   world model's ``arc`` bend model, tip at ``(L sin β/β, L(1 − cos β)/β)`` in the arm frame —
   lies on the touched wall line or circle: the tip slides along the surface. If no such β
   exists within the touched segment (near its end), the arm reports the stall angle and
   β = 0, which puts the arc tip exactly on the touch point. Either way the reported
   (joint, bend) put :class:`tacplan.maps.kinematics.TentacleKinematics`' tip on the
   surface (to ≈1e-6 m).
4. **Mid-arm contact** (a corner, or a circle's tangent point, inside the reach hits the
   arm before the tip): the joint stalls at φ_c, the arm bends around the corner by
   ``β = min(mid_bend_ratio·δ, bend_max_rad)`` (sign: the arm lags the sweep), and the tip
   FSR feels only ``min(mid_force_ratio·k·δ, mid_force_max_n)`` — little force, below a
   contact threshold by default; the arc tip then is not on geometry, by design.
5. **Stowed** arm: folded along the body; never in contact; φ → 0, β = 0, F = 0.
6. **Joint stop.** The encoder never reads past ``±joint_limit_rad``. When the body's motion
   pushes the arm past the stop (2.'s push out of a blocked interval), or the tip's creep would
   carry the joint past it, the joint holds at the stop and the arm bends on: the geometry
   (where the arm touches, the force) is that of the straight arm at φ_c, and the reading is
   the stop with the bend that puts the arc tip back on the touched wall or circle (tip
   contact, solved as in 3.), else ``β = 2(φ_c − stop)`` added to 4.'s bend (the arc's chord
   along φ_c). The arm stays caught until the geometry lets it go.

Frames: the joint angle φ is relative to body forward (CCW positive); the bend β is CCW
positive in the arm frame; positions are world-frame metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from tacplan.config import TentacleConfig
from tacplan.errors import InputError
from tacplan.sim.geometry import Scene
from tacplan.types import SweepMode, TentacleCommand, wrap_angle

_TWO_PI = 2.0 * math.pi


def params_from_dict(cls: type, data: dict[str, Any] | None, where: str) -> Any:
    """Build a frozen params dataclass from a plain dict, filling defaults.

    Every key must be a field of ``cls``; values must match the default's type (finite
    numbers, integers, bools, strings) and pass the class's ``_checks`` entry (field name →
    function returning an error message or None). Raises
    InputError naming ``where`` and the key.
    """
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise InputError(f"{where}: must be a table, got {data!r}")
    names = {f.name: f for f in fields(cls)}
    for k in data:
        if k not in names:
            raise InputError(f"{where}.{k}: unknown key (value {data[k]!r}; known: "
                             f"{', '.join(sorted(names))})")
    kwargs: dict[str, Any] = {}
    checks = getattr(cls, "_checks", {})
    for name, f in names.items():
        if name not in data:
            continue
        v = data[name]
        default = f.default
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise InputError(f"{where}.{name} = {v!r}: must be true or false")
        elif isinstance(default, str):
            if not isinstance(v, str):
                raise InputError(f"{where}.{name} = {v!r}: must be a string")
        elif isinstance(default, int) and not isinstance(default, float):
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"{where}.{name} = {v!r}: must be an integer")
        elif isinstance(default, float):
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise InputError(f"{where}.{name} = {v!r}: must be a number")
            v = float(v)
            if not math.isfinite(v):
                raise InputError(f"{where}.{name} = {v!r}: must be finite")
        check = checks.get(name)
        if check is not None and (msg := check(v)) is not None:
            raise InputError(f"{where}.{name} = {v!r}: {msg}")
        kwargs[name] = v
    return cls(**kwargs)


def _pos(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


@dataclass(frozen=True, slots=True)
class TentacleParams:
    """Physical parameters of the simulated tentacle (units in the names).

    Defaults: a joint motor fast enough for ±60° at 1 Hz (peak 6.6 rad/s), ±100° travel;
    60 N of tip force per radian of motor overtravel; the joint creeps 30 % of the overtravel
    (at most 12°) while the arm bends; mid-arm contacts bend 0.5 rad per rad of overtravel
    and leak ≤ 0.3 N to the tip FSR.
    """

    joint_rate_max_radps: float = 8.0
    joint_limit_rad: float = math.radians(100.0)
    overtravel_stiffness_n_per_rad: float = 60.0
    creep_ratio: float = 0.3
    creep_max_rad: float = math.radians(12.0)
    bend_max_rad: float = math.radians(90.0)
    mid_bend_ratio: float = 0.5
    mid_force_ratio: float = 0.005
    mid_force_max_n: float = 0.3

    _checks: ClassVar[dict] = {
        "joint_rate_max_radps": _pos, "joint_limit_rad": _pos,
        "overtravel_stiffness_n_per_rad": _pos,
        "creep_ratio": lambda v: None if 0 <= v < 0.5 else "must be in [0, 0.5)",
        "creep_max_rad": _nonneg, "bend_max_rad": _pos, "mid_bend_ratio": _nonneg,
        "mid_force_ratio": _nonneg, "mid_force_max_n": _nonneg,
    }

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "[sim.tentacle]"
                  ) -> TentacleParams:
        """From a plain dict (missing keys take the defaults); raises InputError."""
        return params_from_dict(cls, data, where)


# Interval endpoint descriptors: (relative angle, distance from mount, tip?, kind, index)
# kind 0 = segment, 1 = circle.


@dataclass(frozen=True, slots=True)
class ArmReading:
    """The arm's noise-free state after a tick.

    ``joint_rad`` (φ, body frame), ``bend_rad`` (β), ``force_n`` (tip force, unclipped),
    ``contact`` ("none" | "tip" | "mid"), ``touch_x_m/touch_y_m`` the world point where the
    arm touches (NaN when free), ``motor_target_rad`` (ψ).
    """

    joint_rad: float
    bend_rad: float
    force_n: float
    contact: str
    touch_x_m: float
    touch_y_m: float
    motor_target_rad: float


class Tentacle:
    """The simulated tentacle on one course (see the module docstring for the model).

    ``cfg`` gives the mount and arm length (the same values the world model's kinematics
    uses). Call :meth:`step` once per sensor period with the body's true pose.
    """

    def __init__(self, scene: Scene, cfg: TentacleConfig, params: TentacleParams) -> None:
        self.scene = scene
        self.cfg = cfg
        self.p = params
        self.length_m = cfg.arm_length_m
        self.phase = 0.0
        self.target = 0.0  # ψ, body frame
        self.joint = 0.0  # φ (straight-arm angle, before creep), body frame
        self.direction = 1.0  # sign of the last joint motion
        self.in_contact = False
        self._side = 0.0  # which side of the stall angle the obstacle is on (+1 / -1)

    # --- motor ------------------------------------------------------------------------
    def _advance_target(self, cmd: TentacleCommand, dt: float) -> None:
        if cmd.mode is SweepMode.SWEEP:
            self.phase = (self.phase + _TWO_PI * max(cmd.rate_hz, 0.0) * dt) % _TWO_PI
            want = cmd.centre_rad + cmd.amplitude_rad * math.sin(self.phase)
        elif cmd.mode is SweepMode.HOLD:
            want = cmd.centre_rad
        else:
            want = 0.0
        lim = self.p.joint_limit_rad
        want = min(max(want, -lim), lim)
        step = self.p.joint_rate_max_radps * dt
        self.target += min(max(want - self.target, -step), step)

    # --- blocked intervals ------------------------------------------------------------
    def _intervals(self, mx: float, my: float, ref: float) -> list[tuple]:
        """Blocked angular intervals relative to world angle ``ref``: a list of
        ``(lo, hi, lo_end, hi_end)`` with ends ``(dist, tip, kind, index)``."""
        L = self.length_m
        out: list[tuple] = []
        p, q, on_p, on_q, idx = self.scene.disc_segments(mx, my, L)
        if len(idx):
            ap = np.arctan2(p[:, 1], p[:, 0]) - ref
            aq = np.arctan2(q[:, 1], q[:, 0]) - ref
            ap = (ap + math.pi) % _TWO_PI - math.pi
            aq = (aq + math.pi) % _TWO_PI - math.pi
            dp = np.hypot(p[:, 0], p[:, 1])
            dq = np.hypot(q[:, 0], q[:, 1])
            for k in range(len(idx)):
                a1, a2 = float(ap[k]), float(aq[k])
                if abs(a1 - a2) > math.pi:  # the interval lies behind the arm
                    continue
                e1 = (float(dp[k]), bool(on_p[k]), 0, int(idx[k]))
                e2 = (float(dq[k]), bool(on_q[k]), 0, int(idx[k]))
                out.append((a1, a2, e1, e2) if a1 <= a2 else (a2, a1, e2, e1))
        sc = self.scene
        if sc.n_circles:
            dx = sc.cc[:, 0] - mx
            dy = sc.cc[:, 1] - my
            dist = np.hypot(dx, dy)
            near = dist - sc.cr < L
            for j in np.nonzero(near)[0]:
                d, r = float(dist[j]), float(sc.cr[j])
                if d <= r:
                    continue
                g = wrap_angle(math.atan2(float(dy[j]), float(dx[j])) - ref)
                tangent = math.sqrt(d * d - r * r)
                if tangent <= L:
                    hw, e = math.asin(r / d), (tangent, False, 1, int(j))
                else:
                    c = (d * d + L * L - r * r) / (2 * d * L)
                    hw, e = math.acos(min(max(c, -1.0), 1.0)), (L, True, 1, int(j))
                out.append((g - hw, g + hw, e, e))
        return out

    # --- the tick ---------------------------------------------------------------------
    def step(self, x_m: float, y_m: float, yaw_rad: float, cmd: TentacleCommand,
             dt: float, reach_clear: bool = False) -> ArmReading:
        """Advance the joint by ``dt`` seconds with the body at ``(x_m, y_m, yaw_rad)``.

        ``reach_clear`` may be passed True by a caller that knows no geometry is within the
        arm's reach (skips the geometric queries). Returns the noise-free arm reading.
        """
        self._advance_target(cmd, dt)
        psi = self.target
        nan = math.nan
        if cmd.mode is SweepMode.STOW:
            self.joint = psi
            self.in_contact = False
            return ArmReading(psi, 0.0, 0.0, "none", nan, nan, psi)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        mx = x_m + c * self.cfg.mount_x_m - s * self.cfg.mount_y_m
        my = y_m + s * self.cfg.mount_x_m + c * self.cfg.mount_y_m
        delta = psi - self.joint
        if delta != 0.0:
            self.direction = 1.0 if delta > 0 else -1.0
        if reach_clear:
            self.joint = psi
            self.in_contact = False
            return ArmReading(psi, 0.0, 0.0, "none", nan, nan, psi)
        ref = yaw_rad + self.joint
        ivs = self._intervals(mx, my, ref)
        x = 0.0
        end = None
        side = 0.0
        # 1. Pushed: the previous angle is inside a blocked interval.
        for _ in range(4):
            inside = [iv for iv in ivs if iv[0] < x < iv[1]]
            if not inside:
                break
            lo, hi, e_lo, e_hi = inside[0]
            go_lo = self._side > 0 if self.in_contact else x - lo <= hi - x
            x, end, side = (lo, e_lo, 1.0) if go_lo else (hi, e_hi, -1.0)
        # 2. Move toward the target; stop at the first boundary met.
        want = psi - self.joint
        stop = None
        if want > x:
            best = want
            for lo, _hi, e_lo, _ in ivs:
                if x - 1e-12 <= lo <= best and not (lo < x < _hi):
                    best, stop = lo, (lo, e_lo, 1.0)
            if stop is None:
                x, end, side = want, None, 0.0
        elif want < x:
            best = want
            for _lo, hi, _, e_hi in ivs:
                if best <= hi <= x + 1e-12 and not (_lo < x < hi):
                    best, stop = hi, (hi, e_hi, -1.0)
            if stop is None:
                x, end, side = want, None, 0.0
        if stop is not None:
            x, end, side = stop
        phi_c = self.joint + x
        self.joint = phi_c
        overtravel = max(0.0, side * (psi - phi_c)) if end is not None else 0.0
        if end is None or overtravel <= 0.0:
            self.in_contact = False
            self._side = 0.0
            return ArmReading(phi_c, 0.0, 0.0, "none", nan, nan, psi)
        self.in_contact = True
        self._side = side
        dist, tip, kind, index = end
        theta_c = yaw_rad + phi_c
        k = self.p.overtravel_stiffness_n_per_rad
        lim = self.p.joint_limit_rad
        if not tip:
            bend = -side * min(self.p.mid_bend_ratio * overtravel, self.p.bend_max_rad)
            force = min(self.p.mid_force_ratio * k * overtravel, self.p.mid_force_max_n)
            tx = mx + dist * math.cos(theta_c)
            ty = my + dist * math.sin(theta_c)
            if abs(phi_c) > lim:  # 6.: held at the stop, the arm bent past it
                stop = math.copysign(lim, phi_c)
                bend = self._bent_on(bend, phi_c, stop)
                return ArmReading(stop, bend, force, "mid", tx, ty, psi)
            return ArmReading(phi_c, bend, force, "mid", tx, ty, psi)
        force = k * overtravel
        eta = min(self.p.creep_ratio * overtravel, self.p.creep_max_rad)
        joint = phi_c + side * eta
        if abs(joint) <= lim:
            solved = self._slide(mx, my, theta_c + side * eta, side, eta, kind, index) \
                if eta > 0 else None
            if solved is not None:
                bend, tx, ty = solved
                return ArmReading(joint, bend, force, "tip", tx, ty, psi)
            if abs(phi_c) <= lim:
                tx = mx + self.length_m * math.cos(theta_c)
                ty = my + self.length_m * math.sin(theta_c)
                return ArmReading(phi_c, 0.0, force, "tip", tx, ty, psi)
        # 6.: held at the stop, the arm bends back to the surface
        stop = math.copysign(lim, joint if abs(joint) > lim else phi_c)
        solved = self._slide(mx, my, yaw_rad + stop, side, side * (stop - phi_c), kind, index)
        if solved is None:
            bend = self._bent_on(0.0, phi_c, stop)
            tx = mx + self.length_m * math.cos(theta_c)
            ty = my + self.length_m * math.sin(theta_c)
            return ArmReading(stop, bend, force, "tip", tx, ty, psi)
        bend, tx, ty = solved
        return ArmReading(stop, bend, force, "tip", tx, ty, psi)

    def _bent_on(self, bend: float, phi_c: float, stop: float) -> float:
        """6.'s fallback bend: ``bend`` plus ``2(φ_c − stop)`` (the arc's chord along the
        straight arm at φ_c), within ``±bend_max_rad``."""
        b = self.p.bend_max_rad
        return min(max(bend + 2.0 * (phi_c - stop), -b), b)

    # --- tip sliding ------------------------------------------------------------------
    def _slide(self, mx: float, my: float, th: float, side: float, eta: float,
               kind: int, index: int) -> tuple[float, float, float] | None:
        """Bend β (and tip point) putting the arc tip of an arm whose joint points at world
        angle ``th``, ``eta`` into the touched feature on the ``side`` it came from, back on
        the feature (β = −side·u, 0 ≤ u ≤ 2η); None if it leaves the feature."""
        L = self.length_m
        sc = self.scene

        def tip(u: float) -> tuple[float, float]:
            # β = −side·u; tip at chord(β) along th + β/2.
            ch = L if u < 1e-09 else 2.0 * L * math.sin(u / 2.0) / u
            ang = th - side * u / 2.0
            return mx + ch * math.cos(ang), my + ch * math.sin(ang)

        if kind == 0:
            ax, ay = float(sc.a[index, 0]), float(sc.a[index, 1])
            dx, dy = float(sc.d[index, 0]), float(sc.d[index, 1])
            n = math.hypot(dx, dy)
            nx, ny = -dy / n, dx / n
            free = 1.0 if (mx - ax) * nx + (my - ay) * ny > 0 else -1.0

            def g(u: float) -> float:
                px, py = tip(u)
                return free * ((px - ax) * nx + (py - ay) * ny)
        else:
            cx, cy = float(sc.cc[index, 0]), float(sc.cc[index, 1])
            r = float(sc.cr[index])

            def g(u: float) -> float:
                px, py = tip(u)
                return math.hypot(px - cx, py - cy) - r

        u0, u1 = 0.0, min(2.0 * eta + 1e-3, self.p.bend_max_rad)
        g0, g1 = g(u0), g(u1)
        if not (g0 < 0.0 < g1):
            return None
        side_kept = 0
        u = u0
        for _ in range(40):
            u = (u0 * g1 - u1 * g0) / (g1 - g0)
            gu = g(u)
            if abs(gu) < 1e-9:
                break
            if gu < 0.0:
                u0, g0 = u, gu
                if side_kept == -1:
                    g1 *= 0.5
                side_kept = -1
            else:
                u1, g1 = u, gu
                if side_kept == 1:
                    g0 *= 0.5
                side_kept = 1
        px, py = tip(u)
        if kind == 0:
            t = ((px - ax) * dx + (py - ay) * dy) / (n * n)
            if t < 0.0 or t > 1.0:
                return None
        return -side * u, px, py
