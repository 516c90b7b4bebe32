"""The simulated Eleven: a kinematic quadruped on a course, with tentacle, sensors,
drifting odometry and a camera, behind the :class:`tacplan.types.Robot` protocol.

Clocking: each :meth:`SimRobot.read_samples` advances the simulation by exactly one sensor
period (``1 / sensor_hz``, 83 Hz by default) under the last command sent and returns that
period's one :class:`TactileSample`. :meth:`SimRobot.state` reports the state at the current
simulation time.

Body model, per period ``dt``:

1. The command is clamped to ``±v_max_mps`` / ``±omega_max_radps`` (``[robot]`` config) and
   the body's velocity moves toward it within ``accel_max_mps2`` and
   ``angular_accel_max_radps2``.
2. The terrain under the body (:mod:`tacplan.sim.terrain`) scales the gait by its speed
   factor: the legs move ``ds = v·factor·dt``, ``dθ = ω·factor·dt``. Odometry integrates
   this leg motion with its own errors (below).
3. The true motion loses the slipped fraction ``λ`` (terrain slip) and gets the terrain's
   heading noise: ``ds' = (1 − λ)·ds``, ``dθ' = (1 − λ)·dθ + σ_h·√|ds|·n``.
4. Collision: the box footprint (``length_m × width_m``) is tested exactly against the
   course at the new true pose. A motion that would penetrate is not applied: the step is
   tried whole, then rotation only, then translation only (so the body slides off by
   turning or keeps turning while blocked), else the body stays put. The tick is reported
   with ``body_contact=True``; each new contact episode (first blocked tick after a free one)
   counts one ``body_collisions``. Odometry still integrates the leg motion (the legs
   slip against the wall), as a real legged robot's would.

Odometry (:class:`OdometryParams`): distance ``ds·(1 + scale_error) + distance_noise_frac·
|ds|·n``, yaw ``dθ·(1 + yaw_scale_error) + yaw_bias_rad_per_m·|ds| +
yaw_noise_rad_per_sqrt_m·√|ds|·n``; a stationary robot does not drift. The odometry frame
starts equal to the course frame at the start pose.

Randomness: one injected generator drives the body, terrain and tactile sensors (in a fixed
order per tick, noise taken in blocks); the camera and the lux draw use a separate stream
spawned from it (:meth:`numpy.random.Generator.spawn`), so the lighting tier never changes
a tactile trajectory.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.sim.camera import Camera, CameraFrame, CameraParams, Lighting, draw_lux
from tacplan.sim.course import Course
from tacplan.sim.sensors import SensorParams, TactileSensors
from tacplan.sim.tentacle import ArmReading, Tentacle, TentacleParams, params_from_dict
from tacplan.sim.terrain import TerrainRegion
from tacplan.types import Command, Pose2, RobotState, SweepMode, TactileSample, wrap_angle

log = logging.getLogger(__name__)


def _pos(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


@dataclass(frozen=True, slots=True)
class OdometryParams:
    """Odometry errors (see the module docstring): fractions, rad/m and rad/√m."""

    scale_error: float = 0.02
    yaw_scale_error: float = 0.01
    yaw_bias_rad_per_m: float = 0.01
    distance_noise_frac: float = 0.02
    yaw_noise_rad_per_sqrt_m: float = 0.01

    _checks: ClassVar[dict] = {"distance_noise_frac": _nonneg, "yaw_noise_rad_per_sqrt_m": _nonneg,
               "scale_error": lambda v: None if -1 < v < 1 else "must be in (-1, 1)",
               "yaw_scale_error": lambda v: None if -1 < v < 1 else "must be in (-1, 1)"}

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "[sim.odometry]"
                  ) -> OdometryParams:
        """From a plain dict (missing keys take the defaults); raises InputError."""
        return params_from_dict(cls, data, where)

    @classmethod
    def from_config(cls, config: Config) -> OdometryParams:
        """The ``[sim_odometry]`` section of a resolved config."""
        return cls.from_dict(dataclasses.asdict(config.sim_odometry), "[sim_odometry]")

    @classmethod
    def perfect(cls) -> OdometryParams:
        """Odometry without any error (odom equals the leg motion exactly)."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class _Scalars:
    sensor_hz: float = 83.0
    angular_accel_max_radps2: float = 4.0
    collision_margin_m: float = 0.0

    _checks: ClassVar[dict] = {"sensor_hz": _pos, "angular_accel_max_radps2": _pos,
               "collision_margin_m": _nonneg}


@dataclass(frozen=True, slots=True)
class SimParams:
    """All simulator parameters: the ``[sim]`` config section.

    ``sensor_hz`` the tactile sample rate (Hz; one :meth:`SimRobot.read_samples` per period),
    ``angular_accel_max_radps2`` the body's yaw acceleration limit, ``collision_margin_m``
    an inflation of the footprint for collision tests (m), and the sub-tables
    ``tentacle``, ``sensors``, ``odometry``, ``camera``.
    """

    sensor_hz: float = 83.0
    angular_accel_max_radps2: float = 4.0
    collision_margin_m: float = 0.0
    tentacle: TentacleParams = field(default_factory=TentacleParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    odometry: OdometryParams = field(default_factory=OdometryParams)
    camera: CameraParams = field(default_factory=CameraParams)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "[sim]") -> SimParams:
        """From a plain dict shaped like the ``[sim]`` TOML section (sub-tables
        ``tentacle``, ``sensors``, ``odometry``, ``camera``); missing keys take the
        defaults. Raises InputError naming the key."""
        data = {} if data is None else data
        if not isinstance(data, dict):
            raise InputError(f"{where}: must be a table, got {data!r}")
        subs = {"tentacle": TentacleParams, "sensors": SensorParams,
                "odometry": OdometryParams, "camera": CameraParams}
        flat = {k: v for k, v in data.items() if k not in subs}
        sc = params_from_dict(_Scalars, flat, where)
        parts = {k: c.from_dict(data.get(k), f"{where[:-1]}.{k}]") for k, c in subs.items()}
        return cls(sensor_hz=sc.sensor_hz, angular_accel_max_radps2=sc.angular_accel_max_radps2,
                   collision_margin_m=sc.collision_margin_m, **parts)

    @classmethod
    def from_config(cls, config: Config) -> SimParams:
        """The simulator's defaults with the odometry errors of ``[sim_odometry]``."""
        return cls(odometry=OdometryParams.from_config(config))

    def to_dict(self) -> dict[str, Any]:
        """The parameters as the plain nested dict :meth:`from_dict` reads (for recording
        the resolved configuration next to results)."""
        return dataclasses.asdict(self)


class SimRobot:
    """The simulated Eleven on ``course`` (conforms to :class:`tacplan.types.Robot`).

    ``config`` supplies ``[robot]`` (footprint, limits) and ``[tentacle]`` (mount, arm
    length). ``lighting`` (tier name or :class:`Lighting`) and optionally ``lux`` set the
    camera's light; ``lux`` defaults to a draw from the tier on the camera's stream.
    ``start`` overrides the course's start pose. Raises InputError when the start footprint
    collides with the course.
    """

    def __init__(self, course: Course, params: SimParams, rng: np.random.Generator,
                 config: Config, lighting: str | Lighting = Lighting.INDOOR,
                 lux: float | None = None, start: Pose2 | None = None) -> None:
        self.course = course
        self.params = params
        self.rng = rng
        self.config = config
        self.dt = 1.0 / params.sensor_hz
        rc = config.robot
        self._hl = rc.length_m / 2 + params.collision_margin_m
        self._hw = rc.width_m / 2 + params.collision_margin_m
        self._r_body = math.hypot(self._hl, self._hw)
        tc = config.tentacle
        self.scene = course.scene
        pose = course.start if start is None else start
        if not pose.is_finite():
            raise InputError(f"{course.source}: [start]: pose {pose} must be finite")
        if self.scene.box_collides(pose.x_m, pose.y_m, pose.yaw_rad, self._hl, self._hw):
            raise InputError(f"{course.source}: [start]: a {rc.length_m} x {rc.width_m} m "
                             f"body at ({pose.x_m}, {pose.y_m}, "
                             f"{math.degrees(pose.yaw_rad):.1f} deg) collides with the course")
        self._x, self._y, self._yaw = pose.x_m, pose.y_m, pose.yaw_rad
        self._ox, self._oy, self._oyaw = pose.x_m, pose.y_m, pose.yaw_rad
        self._v = 0.0
        self._w = 0.0
        self._v_odom = 0.0
        self._w_odom = 0.0
        self._cmd = Command.stop()
        self._t = 0.0
        self._seq = 0
        self._closed = False
        self.body_collisions = 0
        self.body_contact_ticks = 0
        self._body_contact = False
        self.distance_m = 0.0
        self.tentacle = Tentacle(self.scene, tc, params.tentacle)
        self.sensors = TactileSensors(params.sensors, rng)
        self.last_arm: ArmReading | None = None
        self._last_joint = 0.0
        self._terrain: TerrainRegion = course.terrain_map.at(self._x, self._y)
        self._noise = np.empty((0, 4))
        self._k = 0
        # Broad phase: distance to the nearest geometry at (_cx, _cy), minus motion since.
        self._clear = self.scene.distance(self._x, self._y)
        self._cx, self._cy = self._x, self._y
        self._mclear, self._mcx, self._mcy, self._mskip = -1.0, self._x, self._y, 0
        # The camera's own stream: spawning does not consume the parent's draws.
        self.lighting = Lighting.parse(lighting)
        cam_rng = rng.spawn(1)[0]
        self.lux = draw_lux(self.lighting, cam_rng) if lux is None else float(lux)
        self.camera_model = Camera(self.scene, params.camera, self.lux, cam_rng)
        self._frame: CameraFrame | None = None
        log.debug("SimRobot on %s, %s at %.1f lx", course.name, self.lighting.value, self.lux)

    # --- accessors for metrics and experiments ----------------------------------------
    @property
    def true_pose(self) -> Pose2:
        """The ground-truth pose (course frame)."""
        return Pose2(self._x, self._y, self._yaw)

    @property
    def odom_pose(self) -> Pose2:
        """The drifting odometry pose (the world model's frame)."""
        return Pose2(self._ox, self._oy, self._oyaw)

    @property
    def sim_time_s(self) -> float:
        """Simulated time since the start (s)."""
        return self._t

    @property
    def terrain(self) -> TerrainRegion:
        """The terrain region under the body centre."""
        return self._terrain

    def camera(self) -> CameraFrame:
        """The camera frame at the current simulation time (captured once per period)."""
        if self._frame is None or self._frame.t_s != self._t:
            self._frame = self.camera_model.observe(self.true_pose, self._t)
        return self._frame

    # --- Robot protocol ---------------------------------------------------------------
    def send(self, command: Command) -> None:
        """Set the command applied from the next period on (clamped to the limits; a
        non-finite body command becomes a stop, a non-finite tentacle command a hold at 0)."""
        if not (math.isfinite(command.v_mps) and math.isfinite(command.omega_radps)):
            command = Command.stop()
        tent = command.tentacle
        if not all(math.isfinite(v) for v in (tent.amplitude_rad, tent.rate_hz,
                                              tent.centre_rad)):
            tent = Command.stop().tentacle
        rc = self.config.robot
        v = min(max(command.v_mps, -rc.v_max_mps), rc.v_max_mps)
        w = min(max(command.omega_radps, -rc.omega_max_radps), rc.omega_max_radps)
        self._cmd = Command(v, w, tent)

    def state(self) -> RobotState:
        """The state at the current simulation time: odometry pose and velocities (as the
        legs measure them), the last encoder reading, the body-contact flag of the last
        period, and the true pose."""
        return RobotState(t_s=self._t, odom=Pose2(self._ox, self._oy, self._oyaw),
                          v_mps=self._v_odom, omega_radps=self._w_odom,
                          joint_rad=self._last_joint,
                          body_contact=self._body_contact,
                          true_pose=Pose2(self._x, self._y, self._yaw))

    def close(self) -> None:
        """Stop: zero velocity and the tentacle held. Safe to call twice."""
        self._cmd = Command.stop()
        self._v = self._w = 0.0
        self._closed = True

    def read_samples(self) -> list[TactileSample]:
        """Advance one sensor period and return its sample."""
        return [self.step()]

    # --- simulation -------------------------------------------------------------------
    def _draw(self) -> np.ndarray:
        if self._k >= len(self._noise):
            self._noise = self.rng.standard_normal((2048, 4))
            self._k = 0
        n = self._noise[self._k]
        self._k += 1
        return n

    def step(self) -> TactileSample:
        """Advance the simulation by one sensor period; return the tactile sample."""
        dt = self.dt
        rc = self.config.robot
        cmd = self._cmd
        if self._closed:
            cmd = Command.stop()
        dv = rc.accel_max_mps2 * dt
        dw = self.params.angular_accel_max_radps2 * dt
        self._v += min(max(cmd.v_mps - self._v, -dv), dv)
        self._w += min(max(cmd.omega_radps - self._w, -dw), dw)
        n = self._draw()
        n0, n1, n2, n3 = float(n[0]), float(n[1]), float(n[2]), float(n[3])
        ter = self._terrain
        ds_leg = self._v * ter.speed_factor * dt
        dth_leg = self._w * ter.speed_factor * dt
        # True motion: slip and heading noise.
        lam = min(max(ter.slip * abs(1.0 + 0.5 * n0), 0.0), 1.0) if ter.slip > 0 else 0.0
        ds = (1.0 - lam) * ds_leg
        dth = (1.0 - lam) * dth_leg
        if ter.heading_noise_rad_per_sqrt_m > 0 and ds_leg != 0.0:
            dth += ter.heading_noise_rad_per_sqrt_m * math.sqrt(abs(ds_leg)) * n1
        contact = False
        if ds != 0.0 or dth != 0.0:
            contact = self._move(ds, dth)
        if contact:
            self.body_contact_ticks += 1
            if not self._body_contact:
                self.body_collisions += 1
                log.debug("body collision at t=%.2f s", self._t)
        self._body_contact = contact
        # Odometry integrates the leg motion.
        od = self.params.odometry
        if ds_leg != 0.0 or dth_leg != 0.0:
            a = abs(ds_leg)
            ds_o = ds_leg * (1.0 + od.scale_error) + od.distance_noise_frac * a * n2
            dth_o = dth_leg * (1.0 + od.yaw_scale_error) + od.yaw_bias_rad_per_m * a + \
                od.yaw_noise_rad_per_sqrt_m * math.sqrt(a) * n3
            mid = self._oyaw + dth_o / 2.0
            self._ox += ds_o * math.cos(mid)
            self._oy += ds_o * math.sin(mid)
            self._oyaw = wrap_angle(self._oyaw + dth_o)
            self._v_odom = ds_o / dt
            self._w_odom = dth_o / dt
        else:
            self._v_odom = self._w_odom = 0.0
        self._t = (self._seq + 1) * dt
        self._seq += 1
        # Tentacle.
        tcmd = cmd.tentacle
        if self._closed:
            tcmd = Command.stop().tentacle
        arm = self.tentacle.step(self._x, self._y, self._yaw, tcmd, dt,
                                 reach_clear=tcmd.mode is SweepMode.STOW or self._arm_clear())
        self.last_arm = arm
        sample = self.sensors.read(self._t, self._seq, arm)
        self._last_joint = sample.joint_rad
        return sample

    def _bound(self) -> float:
        """A lower bound (m) on the body centre's distance to the nearest geometry."""
        return self._clear - math.hypot(self._x - self._cx, self._y - self._cy)

    def _refresh_clearance(self) -> None:
        self._clear = self.scene.distance(self._x, self._y)
        self._cx, self._cy = self._x, self._y

    def _arm_clear(self) -> bool:
        """True when no geometry is within the arm's length of the mount (broad phase).

        The mount's clearance is measured, then bounded by the triangle inequality as the
        mount moves; within reach it is re-measured every 8th period only (skipping the
        broad phase is always safe: the tentacle's own test is exact)."""
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        tc = self.config.tentacle
        mx = self._x + c * tc.mount_x_m - s * tc.mount_y_m
        my = self._y + s * tc.mount_x_m + c * tc.mount_y_m
        reach = tc.arm_length_m + 1e-3
        bound = self._mclear - math.hypot(mx - self._mcx, my - self._mcy)
        if bound > reach:
            return True
        self._mskip -= 1
        if self._mskip > 0:
            return False
        self._mskip = 8
        self._mclear = self.scene.distance(mx, my)
        self._mcx, self._mcy = mx, my
        return self._mclear > reach

    def _move(self, ds: float, dth: float) -> bool:
        """Apply a true motion, resolving collisions; True when the body was blocked."""
        x, y, yaw = self._x, self._y, self._yaw
        mid = yaw + dth / 2.0
        nx, ny = x + ds * math.cos(mid), y + ds * math.sin(mid)
        step = abs(ds)
        if self._bound() - step > self._r_body:
            self._commit(nx, ny, yaw + dth, step)
            return False
        self._refresh_clearance()
        if self._clear - step > self._r_body:
            self._commit(nx, ny, yaw + dth, step)
            return False
        sc = self.scene
        hl, hw = self._hl, self._hw
        if not sc.box_collides(nx, ny, yaw + dth, hl, hw):
            self._commit(nx, ny, yaw + dth, step)
            return False
        if dth != 0.0 and not sc.box_collides(x, y, yaw + dth, hl, hw):
            self._commit(x, y, yaw + dth, 0.0)
            return True
        tx, ty = x + ds * math.cos(yaw), y + ds * math.sin(yaw)
        if ds != 0.0 and not sc.box_collides(tx, ty, yaw, hl, hw):
            self._commit(tx, ty, yaw, step)
            return True
        return True

    def _commit(self, x: float, y: float, yaw: float, step: float) -> None:
        moved = math.hypot(x - self._x, y - self._y)
        self._x, self._y, self._yaw = x, y, wrap_angle(yaw)
        self.distance_m += moved
        if step > 0:
            self._terrain = self.course.terrain_map.at(x, y)
