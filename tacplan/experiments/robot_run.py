"""One run of a tactile stack on a robot that is not the simulator: Eleven (or Eleven behind
the SIL endpoint), or any other :class:`tacplan.types.Robot`.

**Frames.** There is no truth on a robot: the world model, the route and every logged
position live in the odometry frame. The *course frame is the odometry frame at start*:
the robot is placed at the course's start pose and its odometry starts there
(``Eleven(wiring, start=course.start)``), so the course's route, expressed in its own
frame, is the route in the odometry frame. Route progress comes from the odometry (it
drifts with it); ``left_course`` is recorded on ``/route`` but ends nothing (an odometry
drift is not the robot leaving the lane).

**The loop**, clocked by the sensor: ``robot.read_samples()`` waits for the next tactile
sample(s) (≤ one watchdog timeout) → ``robot.state()`` → ``stack.tick`` → ``robot.send`` →
off-tick planning (the planner runs in a worker thread, as on the robot) → recording
outside the timed tick with the same :class:`~tacplan.logs.RunRecorder` topics as the
simulator (:func:`~tacplan.experiments.trial.record_tick`; no ``/true_pose`` and no
``/reference_command``), plus two hardware topics:

- ``/link`` every tick: ``samples`` (arrived since the last tick), ``wait_ms`` (blocked in
  ``read_samples``), ``loop_ms`` (from ``read_samples`` returning to ``send`` returning:
  state, the stack's tick and the command on the wire), ``sample_age_ms`` (robot time at
  the tick minus the newest sample's time; NaN without samples);
- ``/driver`` once per second and at the end: the driver's counters (``stats()``: rates,
  loss, heartbeat RTT, rejected frames), when the robot has them.

Driver events (``drain_events()``) go to ``/faults`` (kind = the driver's fault name:
``tactile_dropout``, ``esp32_silent``, ``vesc_silent``, ``vesc_fault``, ``estop``,
``nonfinite_command``) and ``/events`` at the driver's time.

**The explore task** (``RobotRunSpec.task = "explore"``) runs the simulator's explore stack
(:func:`~tacplan.experiments.explore.build_explore_stack`, the same defaults) with its
planner in the worker thread: no route, frontier goals of the tactile map, the frontiers
and goals on the operator's view and ``/events`` as in the simulator. The course file gives
the start pose and the ``egress`` region in the course frame (= odometry frame); its walls
and obstacles are not told to the robot (the figure and ``shortest_egress_m`` use them). It
ends at ``egress`` when the *odometry* pose enters the region (the ``finish`` event, scored a
success), or as a route run does otherwise; the explore metrics (:class:`ExploreMetrics`:
time to egress, path ratio on odometry distance, explored area, goals, arm jam time) come
with the summary's ``explore`` key.

**A run ends** at ``finish`` (the laps done), ``egress`` (explore), ``time_limit``
(``time_limit_s``, default ``laps ×`` the course's), ``stuck`` (the odometry moved less than
``stuck_distance_m`` in ``stuck_window_s``), a *latched driver fault* (the robot reports
``latched``: it is held stopped until someone resets it; ``end`` is the fault's name),
``transport_error`` (a link raised), or ``interrupted`` (SIGINT / SIGTERM while
:func:`run_robot` runs in the main thread: the handler only asks the driver for an e-stop,
the loop then records the fault, sends a stop — the driver's e-stop path: zero body command,
ESTOP frame, MOTOR_ESTOP — and ends). With ``live`` the run is also served over the Foxglove
WebSocket protocol (:mod:`tacplan.live`, the operator topics of ``docs/formats.md``), never
paced: a robot runs in real time. On every exit, an exception included, a stop command is
sent, the robot is closed (left stopped), the planner thread stopped and the log closed, so
the MCAP file is finished and readable; a process killed outright leaves a file
:func:`tacplan.logs.read_log` still reads up to its last chunk.

**Metrics** are :func:`~tacplan.experiments.metrics.metrics_from_log` on the log, as for the
simulator (distance from ``/odom``). Those that need truth are reported as None with a note
(:data:`NEEDS_TRUTH`): command disagreement (the reference follower runs on the true map)
and body collisions (the robot has no body-contact sensor; the simulator's flag is truth).
The driver faults in :data:`DRIVER_FAULTS` count as fatal for success.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tacplan.config import Config
from tacplan.errors import InputError, TransportError
from tacplan.experiments.explore import (
    ExploreMetrics,
    ExploreSpecIn,
    GoalRecorder,
    build_explore_stack,
    explore_metrics,
    shortest_egress_m,
)
from tacplan.experiments.frontier_goals import FrontierGoals
from tacplan.experiments.metrics import FATAL_FAULTS, TrialMetrics, metrics_from_log
from tacplan.experiments.trial import (
    StuckDetector,
    course_world,
    course_world_and_stack,
    read_back,
    record_tick,
    trial_spec,
)
from tacplan.live import LiveOptions
from tacplan.logs import McapRecorder, MemoryRecorder, RecordOptions, RunMeta, RunRecorder
from tacplan.maps.build import contact_map_from_world
from tacplan.maps.contact_map import ContactMap
from tacplan.sim.course import Course, load_course
from tacplan.sim.geometry import point_in_polygon
from tacplan.sim.route import RouteTracker
from tacplan.stack import TickResult, algorithm
from tacplan.types import Command, Robot, RobotState

log = logging.getLogger(__name__)

DRIVER_FAULTS: tuple[str, ...] = ("tactile_dropout", "esp32_silent", "vesc_silent",
                                  "vesc_fault", "estop", "interrupted", "transport_error")
"""Faults that end a robot run and count as fatal for success (with the simulator's)."""

NEEDS_TRUTH: dict[str, str] = {
    "command_disagreement": "needs the reference follower on the true map; a robot has no "
                            "truth",
    "body_collisions": "needs the true map (the simulator's body-contact flag); the robot "
                       "has no body-contact sensor",
}
"""The ``--json`` keys that are None on a robot, and why."""

START_TOLERANCE_M = 0.05
"""How far the odometry may start from the course's start pose before a warning."""


@dataclass(frozen=True, slots=True)
class RobotRunSpec:
    """What to run on the robot: the task (``route``: the course's route, ``laps`` times;
    ``explore``: no route, frontiers of the tactile map until the odometry pose enters the
    course's egress — the stack of :func:`~tacplan.experiments.explore.build_explore_stack`
    with the explore defaults), course (shipped name or file; the robot stands at its start
    pose), policy, gate, repetitions, time limit (s; None: ``laps ×`` the course's), the
    stuck detector, the log file (None: in memory only) and the robot's name (for the log's
    metadata)."""

    course: str = "figure8"
    task: str = "route"
    policy: str = "layered-dstar"
    gate: str | None = None
    laps: int = 1
    time_limit_s: float | None = None
    log_path: Path | None = None
    robot: str = "eleven"
    stuck_window_s: float = 10.0
    stuck_distance_m: float = 0.05
    record: RecordOptions = field(default_factory=RecordOptions)
    live: LiveOptions | None = None  # serve the run over Foxglove WebSocket (never paced)

    def check(self) -> None:
        """Raise InputError naming the field when a value is unusable."""
        algorithm(self.policy, self.gate)
        if self.live is not None:
            self.live.check()
        if self.task not in ("route", "explore"):
            raise InputError(f"--task {self.task!r}: must be route or explore")
        if self.task == "explore":
            self.explore_spec().check()
            if self.laps != 1:
                raise InputError(f"--laps {self.laps}: the explore task has no repetitions "
                                 "(it ends at the egress)")
        if self.laps < 1:
            raise InputError(f"--laps {self.laps}: must be >= 1")
        if self.time_limit_s is not None and not (math.isfinite(self.time_limit_s)
                                                  and self.time_limit_s > 0):
            raise InputError(f"--time-limit {self.time_limit_s}: must be a number of seconds "
                             "> 0")
        if not (self.stuck_window_s > 0 and self.stuck_distance_m >= 0):
            raise InputError(f"stuck detector {self.stuck_window_s} s / "
                             f"{self.stuck_distance_m} m: window > 0, distance >= 0")

    def explore_spec(self) -> ExploreSpecIn:
        """The explore stack's spec for this run (the explore defaults but for the course,
        policy, gate, stuck detector and time limit)."""
        return ExploreSpecIn(course=self.course, policy=self.policy, gate=self.gate,
                             stuck_window_s=self.stuck_window_s,
                             stuck_distance_m=self.stuck_distance_m,
                             time_limit_s=self.time_limit_s, record=self.record)


@dataclass(frozen=True, slots=True)
class LoopLatency:
    """The hardware loop's timing (ms) over ``n`` ticks: ``loop`` = from ``read_samples``
    returning to ``send`` returning (state + stack tick + command out), percentiles p50,
    p99 and max; ``sample_age_p50_ms`` the newest sample's age at the tick; the mean number
    of samples per tick."""

    loop_p50_ms: float
    loop_p99_ms: float
    loop_max_ms: float
    sample_age_p50_ms: float
    samples_per_tick: float
    n: int


@dataclass(frozen=True, slots=True, eq=False)
class RobotRunResult:
    """A finished robot run: metrics, how it ended, the course, the odometry trajectory
    ((T, 3) of t, x, y; odometry frame = course frame), the learned map, the log file, the
    time limit and wall time (s), the loop timing, the driver's last counters (empty when
    the robot has none), every driver fault (name, detail) and, for the explore task, its
    metrics (on odometry: distance, the egress reached by the odometry pose)."""

    spec: RobotRunSpec
    metrics: TrialMetrics
    end: str
    course: Course
    odom_xy: np.ndarray
    final_map: ContactMap
    log_path: Path | None
    time_limit_s: float
    wall_time_s: float
    loop: LoopLatency | None
    link: dict[str, Any]
    driver_faults: tuple[tuple[str, str], ...]
    explore: ExploreMetrics | None = None

    def summary(self) -> dict[str, Any]:
        """The ``tacplan run --json`` keys (the simulator's; with ``explore`` for the
        explore task), truth-needing metrics None (why: ``notes``), plus ``robot``,
        ``loop_latency_ms`` and ``link``."""
        s = (self.metrics.to_json_dict() if self.explore is None
             else self.explore.to_json_dict())
        for key in NEEDS_TRUTH:
            s[key] = None
        s["notes"] = dict(NEEDS_TRUTH)
        s["robot"] = self.spec.robot
        lp = self.loop
        s["loop_latency_ms"] = None if lp is None else {
            "p50": lp.loop_p50_ms, "p99": lp.loop_p99_ms, "max": lp.loop_max_ms,
            "sample_age_p50": lp.sample_age_p50_ms, "samples_per_tick": lp.samples_per_tick}
        s["link"] = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                     for k, v in self.link.items()}
        return s


class _Interrupt:
    """Set from a signal handler: which signal, and the robot's e-stop request."""

    def __init__(self, robot: Robot) -> None:
        self.signal: int | None = None
        self._request = getattr(robot, "request_estop", None)

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal = signum
        if self._request is not None:
            self._request()  # only sets a flag: safe in a handler


@contextlib.contextmanager
def _signals(handler: _Interrupt, enabled: bool) -> Iterator[None]:
    """SIGINT and SIGTERM → ``handler`` while inside (main thread only), restored after."""
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _driver_stats(robot: Robot) -> dict[str, Any]:
    stats = getattr(robot, "stats", None)
    if stats is None:
        return {}
    return dataclasses.asdict(stats())


def _loop_latency(loop_ms: list[float], age_ms: list[float], n_samples: list[int]
                  ) -> LoopLatency | None:
    if not loop_ms:
        return None
    lp = np.asarray(loop_ms)
    ages = np.asarray([a for a in age_ms if math.isfinite(a)])
    return LoopLatency(float(np.percentile(lp, 50)), float(np.percentile(lp, 99)),
                       float(lp.max()), float(np.median(ages)) if ages.size else math.nan,
                       float(np.mean(n_samples)), len(loop_ms))


class _RouteTask:
    """The route task's per-tick bookkeeping: route progress on the odometry (``/route``),
    repetitions, the finish after ``laps``."""

    def __init__(self, course: Course, start: RobotState, laps: int) -> None:
        self.tracker = RouteTracker(course, start.odom.x_m, start.odom.y_m)
        self.laps = laps
        self.reps_seen = 0

    def before_plan(self, state: RobotState) -> None:
        """Nothing: the route's goals need no pose outside the stack."""

    def after_tick(self, rec: RunRecorder, state: RobotState) -> bool:
        """Record the route status; True when the run is finished."""
        t, od = state.t_s, state.odom
        status = self.tracker.update(od.x_m, od.y_m)
        rec.route(t, status.progress_m, status.repetitions, status.lateral_error_m,
                  status.left_course)
        if status.repetitions > self.reps_seen:
            self.reps_seen = status.repetitions
            rec.event(t, "repetition", str(self.reps_seen))
        if status.repetitions >= self.laps or status.finished:
            rec.event(t, "finish", f"{status.repetitions} repetitions")
            return True
        return False


class _ExploreTask:
    """The explore task's per-tick bookkeeping, as the simulator's explore trial
    (:func:`~tacplan.experiments.explore.run_explore`) but on the odometry pose: the body's
    heading for the frontier choice, the frontiers and goals for the operator and
    ``/events``, the finish when the odometry pose enters the course's egress (a robot has
    no truth: the operator confirms where it stopped)."""

    def __init__(self, course: Course, goals: FrontierGoals) -> None:
        assert course.egress is not None  # shortest_egress_m checked it
        self.egress = course.egress
        self.goals = goals
        self.shown = GoalRecorder(goals)
        self.egress_t: float | None = None

    def before_plan(self, state: RobotState) -> None:
        """The frontier choice (between ticks) weighs turns from the body's heading."""
        self.goals.heading_rad = state.odom.yaw_rad

    def after_tick(self, rec: RunRecorder, state: RobotState) -> bool:
        """Record new frontiers and goals; True once the odometry pose is in the egress."""
        t = state.t_s
        self.shown.record(rec, t)
        if point_in_polygon(np.array([[state.odom.x_m, state.odom.y_m]]), self.egress)[0]:
            rec.event(t, "finish", "egress reached (odometry)")
            self.egress_t = t
            return True
        return False


def run_robot(spec: RobotRunSpec, config: Config, robot: Robot,
              progress: Callable[[float, float], None] | None = None,
              on_tick: Callable[[TickResult], None] | None = None,
              handle_signals: bool = True) -> RobotRunResult:
    """Drive ``robot`` (odometry starting at the course's start pose, see the module
    docstring) around ``spec.course`` with the stack of ``spec.policy``; closes the robot.

    ``progress(elapsed_s, time_limit_s)`` about once a second; ``on_tick`` once per tick
    after the command is sent. ``handle_signals``: catch SIGINT/SIGTERM as an e-stop (main
    thread only). Raises InputError for a bad spec or course; any other exception from the
    robot or the stack propagates after the robot is stopped and closed and the log
    finished.
    """
    stack = None
    try:  # set-up: any failure leaves the robot stopped and closed
        spec.check()
        course = load_course(spec.course)
        alg = algorithm(spec.policy, spec.gate)
        start = robot.state()
        cs = course.start
        off = math.hypot(start.odom.x_m - cs.x_m, start.odom.y_m - cs.y_m)
        if off > START_TOLERANCE_M:
            log.warning("the odometry starts %.2f m from %s's start pose: the route will be "
                        "offset by as much", off, course.name)
        task: _RouteTask | _ExploreTask
        if spec.task == "explore":
            shortest = shortest_egress_m(course, config)  # InputError without an egress
            world = course_world(config, course)
            stack, goals = build_explore_stack(config, world, spec.explore_spec(), "thread")
            task = _ExploreTask(course, goals)
        else:
            world, stack = course_world_and_stack(config, course, alg,
                                                  (start.odom.x_m, start.odom.y_m), "thread")
            task = _RouteTask(course, start, spec.laps)
        limit_s = (course.time_limit_s * spec.laps if spec.time_limit_s is None
                   else spec.time_limit_s)
        meta = RunMeta.create(config, None, course=course.name, policy=spec.policy,
                              gate=alg.gate, planner=str(alg.planner), robot=spec.robot,
                              task=spec.task, laps=str(spec.laps),
                              time_limit_s=f"{limit_s:g}",
                              frame="odometry (= course frame at the start pose)")
        live = None if spec.live is None else dataclasses.replace(spec.live, speed=0.0)
        sink = McapRecorder(spec.log_path, meta, live=live) if spec.log_path is not None \
            else MemoryRecorder(meta, live=live)
    except BaseException:
        with contextlib.suppress(Exception):
            robot.send(Command.stop())
        robot.close()
        if stack is not None:
            stack.close()
        raise
    rec = RunRecorder(sink, spec.record)
    supervised = hasattr(robot, "drain_events")
    stuck = StuckDetector(spec.stuck_window_s, spec.stuck_distance_m)
    interrupt = _Interrupt(robot)
    odom_xy: list[tuple[float, float, float]] = []
    loop_ms: list[float] = []
    age_ms: list[float] = []
    n_samples: list[int] = []
    faults: list[tuple[str, str]] = []
    end = "time_limit"
    wall0 = time.perf_counter()
    t_first: float | None = None
    next_stats = next_progress = 0.0

    def drain(t_now: float) -> str | None:
        """Record the driver's new events; the first fault's name, if any."""
        first = None
        if not supervised:
            return None
        for e in robot.drain_events():  # type: ignore[attr-defined]
            if e.kind == "fault":
                rec.fault(e.t_s, e.name, e.detail)
                faults.append((e.name, e.detail))
                first = first or e.name
            else:
                rec.event(e.t_s, e.name, e.detail)
        return first

    t = start.t_s
    with _signals(interrupt, handle_signals):  # also over the clean-up: a second ^C waits
        try:
            rec.event(start.t_s, "start", f"{course.name} {spec.policy} on {spec.robot}")
            drain(start.t_s)
            try:
                while True:
                    t_wait = time.perf_counter()
                    samples = robot.read_samples()
                    t_got = time.perf_counter()
                    state = robot.state()
                    t = state.t_s
                    res = stack.tick(state, samples)
                    robot.send(res.command)
                    t_sent = time.perf_counter()
                    if on_tick is not None:
                        on_tick(res)
                    task.before_plan(state)
                    stack.plan_between_ticks(state)
                    # -- bookkeeping outside the timed tick ---------------------------------
                    if t_first is None:
                        t_first = t
                    od = state.odom
                    record_tick(rec, world, state, samples, res)
                    finished = task.after_tick(rec, state)
                    age = (t - samples[-1].t_s) * 1e3 if samples else math.nan
                    loop = (t_sent - t_got) * 1e3
                    rec.recorder.record("/link", t, {
                        "t_s": t, "samples": len(samples), "wait_ms": (t_got - t_wait) * 1e3,
                        "loop_ms": loop, "sample_age_ms": age})
                    loop_ms.append(loop)
                    age_ms.append(age)
                    n_samples.append(len(samples))
                    odom_xy.append((t, od.x_m, od.y_m))
                    if t >= next_stats and supervised:
                        rec.recorder.record("/driver", t, {"t_s": t, **_driver_stats(robot)})
                        next_stats = t + 1.0
                    fault = drain(t)
                    elapsed = t - t_first
                    if interrupt.signal is not None:
                        name = signal.Signals(interrupt.signal).name
                        rec.fault(t, "interrupted", name)
                        faults.append(("interrupted", name))
                        robot.send(Command.stop())  # the driver's e-stop path
                        drain(t)
                        end = "interrupted"
                        break
                    if supervised and robot.latched:  # type: ignore[attr-defined]
                        end = fault or next((f for f, _ in reversed(faults)), "driver_fault")
                        break
                    if finished:
                        end = "finish" if spec.task == "route" else "egress"
                        break
                    if stuck.update(t, od.x_m, od.y_m):
                        rec.fault(t, "stuck", f"odometry moved < {spec.stuck_distance_m} m "
                                              f"in {spec.stuck_window_s} s")
                        end = "stuck"
                        break
                    if elapsed >= limit_s:
                        rec.event(t, "timeout", f"{limit_s:g} s")
                        break
                    if progress is not None and elapsed >= next_progress:
                        progress(elapsed, limit_s)
                        next_progress = elapsed + 1.0
            except TransportError as exc:
                rec.fault(t, "transport_error", str(exc))
                faults.append(("transport_error", str(exc)))
                end = "transport_error"
        finally:
            link: dict[str, Any] = {}
            try:
                with contextlib.suppress(Exception):
                    robot.send(Command.stop())
                with contextlib.suppress(Exception):
                    t = robot.state().t_s
                    drain(t)
                    link = _driver_stats(robot)
                    if supervised:
                        rec.recorder.record("/driver", t, {"t_s": t, **link})
                robot.close()
                rec.event(t, "stopped", end)
            finally:
                stack.close()
                rec.close()
    wall = time.perf_counter() - wall0
    if t_first is None:
        raise TransportError(f"the run on {spec.robot} ended before its first tick ({end}: "
                             f"{faults[-1][1] if faults else 'no detail'})")
    data = read_back(spec.log_path, sink)
    tspec = dataclasses.replace(trial_spec(course, config, spec.laps, limit_s),
                                fatal_faults=FATAL_FAULTS + DRIVER_FAULTS)
    metrics = metrics_from_log(data, tspec)
    final = contact_map_from_world(world, {"course": course.name, "policy": spec.policy,
                                           "robot": spec.robot, "frame": "odometry",
                                           "task": spec.task})
    explore = None
    if isinstance(task, _ExploreTask):
        explore = explore_metrics(metrics, task.egress_t, t_first, shortest, world,
                                  task.goals, stack.jammed_s)
    return RobotRunResult(spec, metrics, end, course, np.array(odom_xy).reshape(-1, 3),
                          final, spec.log_path, limit_s, wall,
                          _loop_latency(loop_ms, age_ms, n_samples), link, tuple(faults),
                          explore)
