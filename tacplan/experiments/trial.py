"""One trial on the simulator: a policy drives the simulated Eleven around a course.

The loop, per 83 Hz sensor period: the simulator advances one period and yields its tactile
sample → the stack ticks on the odometry state (world update, rays, route reference,
policy) → the command goes to the simulator. Around it, not timed as policy latency: the
route tracker on the true pose (progress, repetitions, leaving the course), the reference
follower on the true pose and true map (for command disagreement), the recorder.

A trial ends when the required repetitions are done (``finish``), at the time limit
(``laps × course.time_limit_s``), or at the first fatal fault: ``body_collision`` (the body
touched the course), ``left_course``, or ``stuck`` (moved less than ``stuck_distance_m``
over ``stuck_window_s``). Everything random comes from ``np.random.default_rng(seed)``.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.experiments.metrics import RouteTT, TrialMetrics, TrialSpec, metrics_from_log
from tacplan.live import LiveOptions
from tacplan.local.protocol import CameraDetections
from tacplan.logs import (
    LogData,
    McapRecorder,
    MemoryRecorder,
    RecordOptions,
    RunMeta,
    RunRecorder,
    read_log,
)
from tacplan.maps.build import contact_map_from_world
from tacplan.maps.contact_map import ContactMap
from tacplan.maps.world import WorldModel
from tacplan.sim.camera import Lighting
from tacplan.sim.course import Course, load_course
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.sim.route import PurePursuit, RouteTracker
from tacplan.stack import ALGORITHMS, Algorithm, Stack, TickResult, algorithm
from tacplan.types import RobotState, TactileSample

log = logging.getLogger(__name__)

LIGHTING = tuple(x.value for x in Lighting)
POLICY_NAMES = tuple(ALGORITHMS)


@dataclass(frozen=True, slots=True)
class TrialSpecIn:
    """What to run: course (shipped name or file), policy, lighting tier, seed, repetitions,
    and the log file (None: keep the log in memory only)."""

    course: str = "figure8"
    policy: str = "m3"
    lighting: str = "indoor"
    seed: int = 0
    laps: int = 1
    log_path: Path | None = None
    gate: str | None = None
    stuck_window_s: float = 10.0
    stuck_distance_m: float = 0.05
    record: RecordOptions = field(default_factory=RecordOptions)
    live: LiveOptions | None = None  # serve the run over Foxglove WebSocket, paced

    def check(self) -> None:
        """Raise InputError naming the field when a value is unusable."""
        algorithm(self.policy, self.gate)  # raises InputError naming a bad policy or gate
        if self.live is not None:
            self.live.check()
        if self.lighting not in LIGHTING:
            raise InputError(f"--lighting {self.lighting!r}: must be one of "
                             f"{', '.join(LIGHTING)}")
        if self.laps < 1:
            raise InputError(f"--laps {self.laps}: must be >= 1")
        if self.seed < 0:
            raise InputError(f"--seed {self.seed}: must be >= 0")


@dataclass(frozen=True, slots=True, eq=False)
class TrialResult:
    """A finished trial: its metrics, how it ended, the trajectories (true and odometry,
    (T, 3) arrays of t, x, y), the final map, and the log file (if one was written)."""

    spec: TrialSpecIn
    metrics: TrialMetrics
    end: str
    course: Course
    true_xy: np.ndarray
    odom_xy: np.ndarray
    final_map: ContactMap
    log_path: Path | None
    lux: float
    sim_time_s: float
    wall_time_s: float


def trial_spec(course: Course, config: Config, laps: int,
               time_limit_s: float | None = None) -> TrialSpec:
    """The scoring parameters of a trial on ``course`` (time limit ``laps ×`` the course's,
    unless given)."""
    limit = course.time_limit_s * laps if time_limit_s is None else time_limit_s
    return TrialSpec(time_limit_s=limit,
                     centre_line_length_m=course.route.length_m,
                     v_max_mps=config.robot.v_max_mps,
                     omega_max_radps=config.robot.omega_max_radps)


class StuckDetector:
    """``stuck``: over the last ``window_s`` seconds the true position never got
    ``distance_m`` away from where it was at the window's start, along either axis (the
    rule of :func:`~tacplan.experiments.metrics.stuck_onsets`; needs a full window of
    history). Sliding per-axis minima and maxima: O(1) per sample, amortised."""

    def __init__(self, window_s: float, distance_m: float) -> None:
        self.window_s = window_s
        self.distance_m = distance_m
        self._history: deque[tuple[int, float, float, float]] = deque()
        # monotone deques of (index, value): x min, x max, y min, y max over the window
        self._ext: tuple[deque[tuple[int, float]], ...] = tuple(deque() for _ in range(4))
        self._n = 0

    def update(self, t_s: float, x_m: float, y_m: float) -> bool:
        """Add a position; True when the robot is stuck at ``t_s``."""
        n = self._n
        self._n += 1
        h = self._history
        h.append((n, t_s, x_m, y_m))
        for q, v, sign in zip(self._ext, (x_m, x_m, y_m, y_m), (1.0, -1.0, 1.0, -1.0),
                              strict=True):
            while q and sign * q[-1][1] >= sign * v:
                q.pop()
            q.append((n, v))
        while len(h) >= 2 and h[1][1] <= t_s - self.window_s:
            h.popleft()
        i0, t_old, x_old, y_old = h[0]
        for q in self._ext:
            while q[0][0] < i0:
                q.popleft()
        if t_old > t_s - self.window_s:  # the window's start, compared as stuck_onsets does
            return False  # (not t_s - t_old < window: the two differ by a rounding)
        (_, xmin), (_, xmax), (_, ymin), (_, ymax) = (q[0] for q in self._ext)
        return max(xmax - x_old, x_old - xmin, ymax - y_old, y_old - ymin) < self.distance_m


def course_world(config: Config, course: Course) -> WorldModel:
    """An empty world model on ``course``'s grid, with a ray horizon's margin (+ 0.5 m) so
    that rays from anywhere on the course stay on the grid."""
    margin = config.rays.horizon_m + 0.5
    return WorldModel(config, course.grid_geometry(config.grid.resolution_m, margin))


def course_world_and_stack(config: Config, course: Course, alg: Algorithm,
                           start_xy: tuple[float, float], worker_mode: str = "deferred"
                           ) -> tuple[WorldModel, Stack]:
    """The world model on ``course``'s grid (with a ray horizon's margin) and the stack of
    ``alg`` following the course's route from ``start_xy`` (world frame); the planner
    ``worker_mode`` is ``deferred`` in the simulator, ``thread`` on a robot."""
    world = course_world(config, course)
    route = course.route
    stack = Stack.build(config, world, alg, route.centre_line, route.closed, start_xy,
                        worker_mode=worker_mode)
    return world, stack


def record_tick(rec: RunRecorder, world: WorldModel, state: RobotState,
                samples: list[TactileSample], res: TickResult) -> None:
    """Record what every task logs for one tick: samples, contacts, odometry and truth,
    the command, the rays and their costs, the speed limit, replans and new paths, arm
    jams as events (:meth:`tacplan.stack.Stack._watch_jam`), the memory grid when due,
    the tick timing and any fault; and the operator's view of them (:mod:`tacplan.live`:
    robot scene and pose, contacts, path, occupancy grid)."""
    t = state.t_s
    rec.tactile(samples)
    if res.update is not None:
        rec.contacts(res.update.contacts)
        rec.operator.contacts(res.update.contacts)
    rec.state(state)
    rec.command(t, res.command)
    if rec.operator.due(t):  # the operator's robot scene and pose (tacplan.live)
        k, body, pose = world.kinematics, world.config.robot, state.odom
        bend = samples[-1].bend_rad if samples else 0.0
        rec.operator.robot(t, pose, body.length_m, body.width_m, k.mount_world(pose),
                           k.tip_world(pose, state.joint_rad, bend), bool(state.body_contact),
                           res.limit)
    if res.rays is not None and res.decision is not None:
        rec.rays(t, res.rays, res.decision.costs, res.decision.index, state.odom.yaw_rad)
    if res.limit is not None:
        rec.speed_limit(t, res.limit)
    if res.replan is not None:
        rec.event(t, "replan", f"{res.replan.status.value} {res.replan.expansions} "
                               f"expansions {res.replan.time_ms:.2f} ms")
    if res.jam_event is not None:  # the tentacle caught: the ground ahead goes unsensed
        rec.event(t, *res.jam_event)
    if res.new_path is not None:
        rec.path(t, res.new_path)
        rec.operator.path(t, res.new_path)
    if rec.memory_due(t):
        occupancy = world.occupancy.probability()
        rec.memory(t, world.geometry, world.memory.values(), occupancy)
        rec.operator.grid(t, world.geometry, occupancy)
    rec.tick(t, res.duration_ns, time.process_time(), time.perf_counter())
    if res.fault is not None:
        rec.fault(t, "exception", res.fault)


def read_back(log_path: Path | None, sink: McapRecorder | MemoryRecorder) -> LogData:
    """The finished run's log: read from the MCAP file, or the in-memory recorder's."""
    if log_path is not None:
        return read_log(log_path)
    assert isinstance(sink, MemoryRecorder)
    return sink.data()


def run_trial(spec: TrialSpecIn, config: Config,
              progress: Callable[[float, float], None] | None = None,
              on_tick: Callable[[TickResult], None] | None = None) -> TrialResult:
    """Run one trial; ``progress(sim_time_s, time_limit_s)`` is called about once per
    simulated second; ``on_tick(result)`` once per tick with the stack's
    :class:`~tacplan.stack.TickResult`, after the command is sent and outside the timed tick
    (e.g. to collect ``result.gate.solve_s``). Raises InputError for a bad spec or course."""
    spec.check()
    course = load_course(spec.course)
    rng = np.random.default_rng(spec.seed)
    sim_params = SimParams.from_config(config)
    robot = SimRobot(course, sim_params, rng, config, lighting=spec.lighting)
    start = robot.state()
    alg = algorithm(spec.policy, spec.gate)
    world, stack = course_world_and_stack(config, course, alg, (start.odom.x_m, start.odom.y_m))
    tracker = RouteTracker(course, start.true_pose.x_m, start.true_pose.y_m)
    tt = RouteTT.for_route(config, world.geometry, (start.odom.x_m, start.odom.y_m),
                           tracker.point_ahead(config.metrics.tt_goal_m))
    reference = PurePursuit(course, start.true_pose, v_mps=config.robot.v_max_mps * 0.85,
                            omega_max_radps=config.robot.omega_max_radps)
    meta = RunMeta.create(config, spec.seed, course=course.name, policy=spec.policy,
                          gate=alg.gate, planner=str(alg.planner),
                          lighting=spec.lighting, lux=f"{robot.lux:.3f}", laps=str(spec.laps))
    sink = McapRecorder(spec.log_path, meta, live=spec.live) if spec.log_path is not None \
        else MemoryRecorder(meta, live=spec.live)
    rec = RunRecorder(sink, spec.record)
    limit_s = course.time_limit_s * spec.laps
    cam_x = sim_params.camera.mount_x_m
    wants_camera = spec.policy == "cbv"
    stuck = StuckDetector(spec.stuck_window_s, spec.stuck_distance_m)
    true_xy: list[tuple[float, float, float]] = []
    odom_xy: list[tuple[float, float, float]] = []
    end = "time_limit"
    wall0 = time.perf_counter()
    next_progress = 0.0
    body_was = False
    reps_seen = 0
    try:
        rec.event(0.0, "start", f"{course.name} {spec.policy} {spec.lighting} seed "
                                f"{spec.seed}")
        while True:
            samples = robot.read_samples()
            state = robot.state()
            t = state.t_s
            camera = (CameraDetections.from_frame(robot.camera(), cam_x),) if wants_camera \
                else ()
            res = stack.tick(state, samples, camera)
            robot.send(res.command)
            if on_tick is not None:
                on_tick(res)
            stack.plan_between_ticks(state)
            # -- bookkeeping outside the timed tick --------------------------------------
            tp = state.true_pose
            ref = reference.command(tp)
            status = tracker.update(tp.x_m, tp.y_m)
            record_tick(rec, world, state, samples, res)
            rec.reference_command(t, ref.v_mps, ref.omega_radps)
            rec.route(t, status.progress_m, status.repetitions, status.lateral_error_m,
                      status.left_course)
            bound = tt.update(t, world, state.odom, res.rays)  # TT (metrics.RouteTT)
            rec.tt(t, tt.current, bound)
            true_xy.append((t, tp.x_m, tp.y_m))
            odom_xy.append((t, state.odom.x_m, state.odom.y_m))
            if status.repetitions > reps_seen:
                reps_seen = status.repetitions
                rec.event(t, "repetition", str(reps_seen))
            if status.repetitions >= spec.laps or status.finished:
                rec.event(t, "finish", f"{status.repetitions} repetitions")
                end = "finish"
                break
            if state.body_contact and not body_was:
                rec.fault(t, "body_collision", f"at ({tp.x_m:.3f}, {tp.y_m:.3f})")
                end = "body_collision"
                break
            body_was = state.body_contact
            if status.left_course:
                rec.fault(t, "left_course", f"lateral error {status.lateral_error_m:.2f} m")
                end = "left_course"
                break
            if stuck.update(t, tp.x_m, tp.y_m):
                rec.fault(t, "stuck", f"moved < {spec.stuck_distance_m} m in "
                                      f"{spec.stuck_window_s} s")
                end = "stuck"
                break
            if t >= limit_s:
                rec.event(t, "timeout", f"{limit_s:.0f} s")
                break
            if progress is not None and t >= next_progress:
                progress(t, limit_s)
                next_progress = t + 1.0
    finally:
        robot.close()
        stack.close()
        rec.close()
    wall = time.perf_counter() - wall0
    data = read_back(spec.log_path, sink)
    metrics = metrics_from_log(data, trial_spec(course, config, spec.laps))
    final = contact_map_from_world(world, {"course": course.name, "policy": spec.policy,
                                           "seed": spec.seed, "lighting": spec.lighting})
    return TrialResult(spec, metrics, end, course, np.array(true_xy), np.array(odom_xy),
                       final, spec.log_path, robot.lux, robot.sim_time_s, wall)

