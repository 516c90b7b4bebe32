"""The one composition root: a tick of the tactile stack.

One :meth:`Stack.tick` = update the world model from the new tactile samples at the
odometry pose → evaluate the candidate rays → (layered) adopt a finished global plan, and
request a replan when the map changed on or near the path or the path is older than its
period → the route reference θ_ref from the path guide (the global path, else the course
route) → the local policy's decision → the speed gate's cap along the path → the most
conservative limit wins → a finite command. An unexpected body contact triggers a reflex
(back off, then resume). Any exception from a layer becomes a zero-velocity command and a
recorded fault; nothing escapes the tick.

Global planning never runs on the tick: the global layer and its plan worker
(:mod:`tacplan.global_layer`) compute plans between ticks (the simulator, deterministic) or
in a worker thread (a robot); until a new plan is adopted the previous path stays in use.

Latency is measured inside the tick with ``perf_counter_ns`` (recording is outside it).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.global_layer import GlobalLayer, PlanWorker
from tacplan.local.arm_jam import JamParams, JamWatch
from tacplan.local.body_guard import BodyGuard, GuardResult
from tacplan.local.guidance import Guidance, PathGuide
from tacplan.local.maneuver import ManeuverPlanner, ManeuverRun, Primitive
from tacplan.local.mpc_gate import GateInputs, GateResult, SpeedGate, make_gate
from tacplan.local.protocol import (
    POLICIES,
    CameraDetections,
    Decision,
    LocalPolicy,
    PolicyInput,
    make_policy,
)
from tacplan.local.recovery import TrailRecovery
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.maps.mid_arm import MidArmLocator, MidArmParams
from tacplan.maps.polyline import Polyline
from tacplan.maps.world import RayEval, UpdateReport, WorldModel
from tacplan.stack_moves import BodyMoves, Shift
from tacplan.types import (
    Command,
    Path,
    PlanResult,
    PlanStatus,
    RobotState,
    SpeedLimit,
    SweepMode,
    TactileSample,
    TentacleCommand,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Algorithm:
    """A named composition for ``tacplan run --policy``: the local policy, the global
    planner (None: the course route guides the policy directly) and the default gate."""

    local: str
    planner: str | None
    gate: str


#: Every algorithm users can name: the paper's reactive policies and baselines standalone,
#: T-D* Lite (D* Lite + a path follower), and the layered stacks (planner + M3 + MPC gate).
ALGORITHMS: dict[str, Algorithm] = {
    **{name: Algorithm(name, None, "none") for name in ("m1", "m2", "m3", "tvfh", "cbv")},
    "tdstar": Algorithm("follower", "dstar", "none"),
    "layered-dstar": Algorithm("m3", "dstar", "mpc"),
    "layered-rrtstar": Algorithm("m3", "rrtstar", "mpc"),
}


def algorithm(name: str, gate: str | None = None) -> Algorithm:
    """The composition called ``name``, with the gate overridden when ``gate`` is given.

    Raises InputError naming an unknown algorithm or gate."""
    try:
        alg = ALGORITHMS[name]
    except KeyError:
        raise InputError(f"--policy {name!r}: must be one of {', '.join(ALGORITHMS)}") from None
    if gate is not None:
        if gate not in ("mpc", "none"):
            raise InputError(f"--gate {gate!r}: must be mpc or none")
        alg = Algorithm(alg.local, alg.planner, gate)
    assert alg.local in POLICIES
    return alg


@dataclass(frozen=True, slots=True, eq=False)
class TickResult:
    """What one tick produced: the command sent, and what the layers computed (None for a
    layer that failed or did not run), the binding speed limit and any fault."""

    command: Command
    update: UpdateReport | None
    rays: RayEval | None
    guidance: Guidance | None
    decision: Decision | None
    limit: SpeedLimit | None
    fault: str | None
    duration_ns: int
    gate: GateResult | None = None
    new_path: Path | None = None
    replan: PlanResult | None = None
    reflex: bool = False
    guard: GuardResult | None = None
    jam_event: tuple[str, str] | None = None  # ("arm_jammed" | "arm_jam_end", detail)


def clamp_command(cmd: Command, v_max_mps: float, omega_max_radps: float) -> Command:
    """The command with v in [0, v_max], |ω| ≤ ω_max; any non-finite field gives stop."""
    if not (math.isfinite(cmd.v_mps) and math.isfinite(cmd.omega_radps)):
        return Command.stop()
    v = min(max(cmd.v_mps, 0.0), v_max_mps)
    w = min(max(cmd.omega_radps, -omega_max_radps), omega_max_radps)
    if v == cmd.v_mps and w == cmd.omega_radps:
        return cmd
    return Command(v, w, cmd.tentacle)


def sample_risk(world: WorldModel, points: np.ndarray, ds_m: float, length_m: float,
                memory_half: float) -> np.ndarray:
    """Contact risk r(s) ∈ [0, 1] every ``ds_m`` along a polyline from its start: 1 on an
    occupied cell, else ``M/(M + memory_half)`` from the memory; off the grid 0."""
    line = Polyline(points)
    n = max(2, math.ceil(length_m / ds_m) + 1)
    s = np.arange(n) * ds_m
    xy = line.points_at(s)
    g = world.geometry
    ix, iy = g.world_to_cell(xy[:, 0], xy[:, 1])
    ok = g.in_bounds(ix, iy)
    flat = np.where(ok, iy * g.nx + ix, g.size)
    mem = np.take(world.memory.padded_flat, flat) * world.memory.scale
    risk = mem / (mem + memory_half)
    occ = np.take(world.occupancy.padded_flat, flat) > world.occupancy.l_occupied
    risk[occ] = 1.0
    return risk


class Stack(BodyMoves):
    """The tactile stack for one run: world model, local policy, path guide, and — when
    layered — the global layer and the speed gate."""

    def __init__(self, config: Config, world: WorldModel, policy: LocalPolicy,
                 guide: PathGuide | None, global_layer: GlobalLayer | None = None,
                 gate: SpeedGate | None = None, guard: BodyGuard | None = None,
                 pivot: BodyGuard | None = None, sense_lean: bool = False,
                 mid_arm: tuple[float, float] | None = None,
                 recovery: TrailRecovery | None = None, guard_senses: bool = True,
                 recovery_guarded: bool = False,
                 maneuver: ManeuverPlanner | None = None, turn_room: bool = False,
                 pivot_strict: bool = False, mid_arm_triangulate: bool = False,
                 arm_release: bool = False, jam_blind: bool = False,
                 release_unknown_m: float | None = None,
                 sense_amp_rad: float | None = None, held_wait: bool = False,
                 jam_outside_rad: float | None = None) -> None:
        self.config = config
        # an arm caught behind an obstacle (its joint not following the sweep): always
        # watched and timed (``jammed_s``); with ``arm_release`` freed by backing the body
        # (:meth:`_release_arm`)
        self.arm_release = arm_release
        # with ``jam_blind`` the body guard takes a jammed arm for a blind one: while the
        # watch finds it caught, the body moves over confirmed ground only
        # (:attr:`BodyGuard.arm_jammed`)
        self.jam_blind = jam_blind
        # with ``held_wait`` the body guard's wait for unconfirmed ground restarts while a
        # jam lasts (:attr:`BodyGuard.arm_held`)
        self.held_wait = held_wait
        self.release_unknown_m = release_unknown_m  # :meth:`_release_distance`
        self.jam_watch = JamWatch(JamParams(outside_rad=jam_outside_rad))
        self.jammed_s = 0.0  # time the watch found the arm jammed (s)
        self._jam_t: float | None = None  # the last tick's time
        self._jam_since: float | None = None  # when the current jam was found
        self._jam_last = -math.inf  # the last tick it was jammed
        self._release: Shift | None = None
        self._release_after = -math.inf
        self._release_joint = math.nan  # where the arm was caught (rad)
        self._release_centre = 0.0  # the sweep's centre then (rad)
        self._last_tentacle: TentacleCommand | None = None
        self.releases = {"started": 0, "freed": 0, "ended": 0}
        # a turn in place the guards keep refusing: first drive straight to where it is clear
        if turn_room and guard is None and pivot is None:
            raise InputError("turn_room needs the body guard or the pivot guard: their swept "
                             "check finds the room to turn")
        self.turn_room = turn_room
        # the pivot guard's turn is also blocked where the body guard's check meets a
        # touched cell (else it holds a turn the body guard then refuses: to-and-fro)
        self.pivot_strict = pivot_strict
        self._shift: Shift | None = None
        self._shift_after = -math.inf
        self._turn_blocked_radps = 0.0  # the pivot guard found this turn rate blocked both ways
        self._refused_since: float | None = None
        self.shifts = {"started": 0, "done": 0, "cancelled": 0, "in_place": 0, "none": 0}
        self.recovery = recovery
        # a stall first asks the maneuver planner for a way on along the path (guarded
        # recovery only); the trail recovery runs when it finds none
        if maneuver is not None and not (recovery is not None and recovery_guarded):
            raise InputError("a maneuver planner needs the guarded trail recovery: its "
                             "stall watch starts it and the guards check its commands")
        self.maneuver = maneuver
        self._maneuver_run: ManeuverRun | None = None
        self.maneuvers = {"planned": 0, "completed": 0, "no_plan": 0}
        # the recovery's command goes through the pivot and body guards (else it overrides)
        self.recovery_guarded = recovery_guarded
        self.guard_senses = guard_senses  # the guard aims the tentacle (Stack._sense)
        # the sensing sweep's reach to each side when nothing unconfirmed is in the way
        # (None: the joint's ±100°)
        self.sense_amp_rad = sense_amp_rad
        self.mid_arm = mid_arm
        self._kin = TentacleKinematics(config.tentacle)
        self._mid_locator = MidArmLocator(self._kin, MidArmParams(fallback_frac=mid_arm[1])) \
            if mid_arm is not None and mid_arm_triangulate else None
        self.sense_lean = sense_lean
        self.guard = guard
        self.pivot = pivot
        self._pivot_sign = 0.0
        self._pivot_t_s = -math.inf
        self._pivot_back_until = -math.inf
        self._pivot_blocked: set[float] = set()
        self.world = world
        self.policy = policy
        self.guide = guide
        self.global_layer = global_layer
        self.gate = gate
        self.path_guide: PathGuide | None = None
        self.faults = 0
        self._tick = 0
        self._reflex_until = -math.inf
        self._last_s_m = 0.0
        self._gate_s_m: float | None = None

    @classmethod
    def build(cls, config: Config, world: WorldModel, alg: Algorithm,
              route_points: np.ndarray, route_closed: bool, start_xy: tuple[float, float],
              worker_mode: str = "deferred", arm_release: bool | None = None) -> Stack:
        """Compose the stack of algorithm ``alg`` following a route (world frame).

        ``arm_release`` (default: on when ``alg`` has a speed gate) frees a jammed arm by
        backing the body (:meth:`BodyMoves._release_arm`). A gated stack needs it: the
        MPC gate never outruns the tentacle (``v ≤ √(2·a_dec·d_conf)``), so an arm caught
        beside the path leaves the ground ahead unconfirmed and the gate holds the body
        at ``v = 0`` with the arm still caught — until the trial ends ``stuck``
        (layered-dstar, seeds 0–19: room-clutter 8/20 without, 14/20 with; dogleg-rubble
        7/20 and 11/20; docs/memory.md). Ungated policies drive on ``d_free`` and do not
        wait on the arm."""
        policy = make_policy(alg.local, config, world)
        guide = PathGuide(route_points, route_closed, *start_xy)
        layer = None
        if alg.planner is not None:
            worker = PlanWorker(worker_mode, config.layered.expansions_per_tick)
            layer = GlobalLayer(config, world, alg.planner, Polyline(route_points,
                                                                     route_closed), worker)
        gate = make_gate(alg.gate, config) if alg.gate != "none" else None
        release = gate is not None if arm_release is None else arm_release
        return cls(config, world, policy, guide, layer, gate, arm_release=release)

    def close(self) -> None:
        """Release the planner worker (and the goal source's thread, if it has one)."""
        if self.global_layer is not None:
            self.global_layer.worker.close()
            close = getattr(self.global_layer.goals, "close", None)
            if close is not None:
                close()

    def plan_between_ticks(self, state: RobotState) -> PlanResult | None:
        """The global layer's off-tick work (call after :meth:`tick`): request a replan
        when due. Returns nothing; the result arrives in a later tick."""
        gl = self.global_layer
        if gl is None:
            return None
        try:
            x, y = state.odom.x_m, state.odom.y_m
            if gl.due(state.t_s, x, y, self._last_s_m):
                gl.request(self._tick, state.t_s, x, y)
        except Exception as exc:  # a planner failure never stops the robot by itself
            self.faults += 1
            log.warning("replan request at t = %.3f s failed: %s", state.t_s, exc)
        return None

    def tick(self, state: RobotState, samples: list[TactileSample],
             camera: tuple[CameraDetections, ...] = ()) -> TickResult:
        """One control tick at robot state ``state`` with the samples that arrived."""
        t0 = time.perf_counter_ns()
        self._tick += 1
        rc = self.config.robot
        update = rays = guidance = decision = limit = gate_res = None
        new_path = replan = guard_res = jam_event = None
        fault = None
        reflex = False
        try:
            pose = state.odom
            update = self.world.update(pose, samples)
            if self.mid_arm is not None and samples:
                self._mark_mid_arm(state.t_s, pose, samples)
            if not samples:
                self.world.advance(state.t_s)
            rays = self.world.evaluate_rays(pose, state.t_s)
            if self.guide is not None:
                guidance = self.guide.update(pose)
                self._last_s_m = guidance.s_m
            gl = self.global_layer
            if gl is not None:
                got = gl.worker.poll(self._tick)
                if got is not None:
                    replan, (_, goal) = got
                    new_path = gl.adopt(replan, state.t_s, goal)
                    if new_path is not None:
                        if self.path_guide is None:
                            self.path_guide = PathGuide(
                                new_path.points, False, pose.x_m, pose.y_m,
                                lookahead_m=self.config.layered.path_lookahead_m)
                        else:
                            self.path_guide.set_path(new_path.points, False, pose.x_m,
                                                     pose.y_m)
                        self._gate_s_m = None
            ref = guidance
            if self.path_guide is not None:
                ref = self.path_guide.update(pose)
            decision = self.policy.decide(PolicyInput(
                t_s=state.t_s, pose=pose, v_mps=state.v_mps,
                theta_ref_rad=ref.theta_ref_rad if ref is not None else None,
                in_contact=bool(update.contacts), rays=rays, camera=camera))
            command = clamp_command(decision.command, rc.v_max_mps, rc.omega_max_radps)
            limit = SpeedLimit(command.v_mps, decision.policy,
                               "contact" if decision.contact_slowed else "policy")
            if decision.command != command and not (
                    math.isfinite(decision.command.v_mps) and
                    math.isfinite(decision.command.omega_radps)):
                fault = f"policy {decision.policy}: non-finite command {decision.command}"
            if self.gate is not None:
                gate_res = self._gate(state, rays, decision, ref)
                cap = gate_res.v_mps
                if not (math.isfinite(cap) and cap >= 0.0):  # a malformed cap: fail closed
                    fault = f"gate: malformed speed cap {cap!r}"
                    cap = 0.0
                elif gate_res.fault is not None:
                    fault = f"gate {gate_res.fault.kind}: {gate_res.fault.detail}"
                if cap < limit.v_max_mps:
                    limit = SpeedLimit(cap, gate_res.limit.source, gate_res.limit.reason)
                    command = Command(min(command.v_mps, cap), command.omega_radps,
                                      command.tentacle)
            recovering = False
            if self.recovery is not None and self.recovery_guarded:
                command, limit = self._recover(state.t_s, pose, command, limit)
                recovering = self.recovery.active or self._maneuver_run is not None
            if self.pivot is not None:
                command = (self._pivot_check(state, command) if recovering else
                           self._pivot_turn(state, command))
            shifting = releasing = False
            jammed, jam_event = self._watch_jam(state)
            if self.arm_release:
                command, releasing = self._release_arm(state, command, recovering, jammed)
                if releasing:
                    limit = SpeedLimit(abs(command.v_mps), "release", "arm jammed")
            if self.turn_room and not releasing:
                if recovering:
                    self._refused_since = None
                    if self._shift is not None:  # the recovery drives; search again after
                        self._end_shift(-math.inf, "cancelled")
                else:
                    command, shifting = self._turn_room(state, command, decision)
                    if shifting:
                        limit = SpeedLimit(abs(command.v_mps), "shift", "room to turn")
            self._turn_blocked_radps = 0.0
            sensing = self.guard is not None and self.guard_senses
            if self.sense_lean and not sensing:
                command = Command(command.v_mps, command.omega_radps,
                                  self.lean_sweep(decision.rel_heading_rad))
            if self.guard is not None:
                self.guard.arm_jammed = self.jam_blind and jammed
                self.guard.arm_held = self.held_wait and self._jam_since is not None
                guard_res = self.guard.filter(state.t_s, pose, state.v_mps, state.omega_radps,
                                              command.v_mps, command.omega_radps,
                                              substitute=self._maneuver_run is None and
                                              not (shifting or releasing))
                if releasing and guard_res.changed:  # refused: the release ends
                    self._end_release(state.t_s, "ended")
                if self.turn_room and not releasing:
                    self._watch_refusal(state.t_s, command, guard_res, shifting)
                command = Command(guard_res.v_mps, guard_res.omega_radps,
                                  self._sense(pose, decision, guard_res) if sensing
                                  else command.tentacle)
                if guard_res.changed and guard_res.v_mps < limit.v_max_mps:
                    limit = SpeedLimit(max(guard_res.v_mps, 0.0), "guard",
                                       "back off" if guard_res.backoff else
                                       "unconfirmed" if sensing else "touched")
            if self.recovery is not None and not self.recovery_guarded:
                command, limit = self._recover(state.t_s, pose, command, limit)
            if state.body_contact:
                self._reflex_until = state.t_s + self.config.layered.reflex_s
            if state.t_s < self._reflex_until:
                reflex = True
                command = Command(-self.config.layered.reflex_v_mps, 0.0, command.tentacle)
                limit = SpeedLimit(0.0, "reflex", "body contact")
            self._last_tentacle = command.tentacle
        except Exception as exc:  # fail closed: the robot stops, the run goes on
            self.faults += 1
            fault = f"{type(exc).__name__}: {exc}"
            log.warning("tick at t = %.3f s failed closed: %s", state.t_s, fault)
            command = Command.stop()
            limit = SpeedLimit(0.0, "stack", "fault")
        return TickResult(command, update, rays, guidance, decision, limit, fault,
                          time.perf_counter_ns() - t0, gate_res, new_path, replan, reflex,
                          guard_res, jam_event)

    def _recover(self, t_s: float, pose, command: Command, limit: SpeedLimit
                 ) -> tuple[Command, SpeedLimit]:
        """The trail recovery's command in place of ``command`` while it runs (the goal that
        led to the stall is dropped when it starts)."""
        assert self.recovery is not None
        run = self._maneuver_run
        if run is not None:
            cmd = run.update(t_s, pose)
            if cmd is not None:
                return (Command(cmd[0], cmd[1], command.tentacle),
                        SpeedLimit(0.0, "maneuver", "tight spot: planned body motion"))
            self._maneuver_run = None
            self.maneuvers["completed"] += run.completed
            self.recovery.restart_watch()  # the stall clock starts again from here
        was = self.recovery.active
        back = self.recovery.update(t_s, pose)
        if back is None:
            return command, limit
        if not was and self.maneuver is not None:
            plan = self._plan_maneuver(pose)
            if plan is not None:
                self.recovery.cancel()
                self.maneuvers["planned"] += 1
                self._maneuver_run = ManeuverRun(plan, t_s, pose, self.maneuver.params)
                return self._recover(t_s, pose, command, limit)
            self.maneuvers["no_plan"] += 1
        gl = self.global_layer
        if not was and gl is not None:  # the goal that led here is dropped
            goal = gl.goals.current()
            if goal is not None:
                gl.goals.failed(PlanStatus.NO_PATH, goal)
        return (Command(back[0], back[1], command.tentacle),
                SpeedLimit(0.0, "recovery", "stalled: back along the trail"))

    def _plan_maneuver(self, pose) -> list[Primitive] | None:
        """A maneuver from ``pose`` to the global path ``lookahead_m`` ahead of the body's
        projection on it, facing along it (None without a path or a plan)."""
        assert self.maneuver is not None
        guide = self.path_guide
        if guide is None:
            return None
        line = guide.path
        s, _ = line.project(pose.x_m, pose.y_m)
        s_goal = min(s + self.maneuver.params.lookahead_m, line.length_m)
        if s_goal - s < 0.5 * self.maneuver.params.lookahead_m:
            return None  # the path ends here: nothing to get through to
        goal = line.point_at(s_goal)
        return self.maneuver.plan(pose, (float(goal[0]), float(goal[1])),
                                  line.heading_at(s_goal))

    def _mark_mid_arm(self, t_s: float, pose, samples: list[TactileSample]) -> None:
        """Mid-arm contacts as touched cells (explore, ``mid_arm = (bend_min_rad, frac)``):
        a sample bent by at least ``bend_min_rad`` with the tip force below the contact
        threshold met something along the arm (a corner inside its reach). The joint stalled
        where the *straight* arm first met that corner, and the arm then bent around it: the
        corner lies on the straight arm at the encoder's angle, not on the bent arc (which
        wraps past it into free space). The point of the straight arm at ``frac`` of its
        length is added as a contact (occupancy and memory). Measured on the simulator
        (dog-leg seeds 4 and 5, room 10, maze 1; 150-420 samples each): the corner lies on
        that line at 0.21-0.35 m (10th-90th percentile; the arm is 0.35 m), so the straight
        point at 0.9 L is 2-3 cm from where the arm touched (median; p90 14 cm where corners
        come close to the mount), the bent arc's point at 0.7 L, as before, 6-9 cm (4-10 cm
        from any true geometry: in free space). With ``mid_arm_triangulate`` the point is
        :class:`~tacplan.maps.mid_arm.MidArmLocator`'s instead: the stall lines of a moving
        mount intersected (the straight point at ``frac`` until they meet)."""
        assert self.mid_arm is not None
        bend_min, frac = self.mid_arm
        f_min = self.config.terrain.contact_force_n
        s = np.array([frac * self.config.tentacle.arm_length_m])
        xs, ys = [], []
        for smp in samples:
            if abs(smp.bend_rad) >= bend_min and smp.fsr_n < f_min:
                if self._mid_locator is not None:
                    pt = self._mid_locator.add(smp.t_s, pose, smp.joint_rad, smp.bend_rad)
                    if pt is None:
                        continue
                    wx, wy = pt
                else:
                    rx, ry = self._kin.arm_points_robot(smp.joint_rad, 0.0, s)
                    wx, wy = pose.to_world(float(rx[0]), float(ry[0]))
                xs.append(wx)
                ys.append(wy)
        if xs:
            self.world.add_contact_points(t_s, np.array(xs), np.array(ys))

    #: :meth:`lean_sweep`: the sweep centre leans this share of the turn, at most LEAN_MAX.
    LEAN_GAIN = 0.6
    LEAN_MAX_RAD = math.radians(45.0)

    @classmethod
    def lean_sweep(cls, rel_heading_rad: float) -> TentacleCommand:
        """The sweep leaned toward the turn (explore): the centre at ``LEAN_GAIN`` of the
        chosen heading relative to the body (at most ``LEAN_MAX_RAD``), so the arm probes
        where the front corner is about to swing; the amplitude is the usual 60°, less what
        would pass the joint's ±100°."""
        rel = rel_heading_rad if math.isfinite(rel_heading_rad) else 0.0
        centre = min(max(cls.LEAN_GAIN * rel, -cls.LEAN_MAX_RAD), cls.LEAN_MAX_RAD)
        amp = min(math.radians(60.0), math.radians(100.0) - abs(centre))
        return TentacleCommand(SweepMode.SWEEP, amp, 1.0, centre)

    def _sense(self, pose, decision: Decision, guard: GuardResult) -> TentacleCommand:
        """Active sensing with the body guard on: the tentacle's sweep aimed where the body
        is about to go. When unconfirmed cells the arm can reach (within its length of the
        mount, ±100° of the body axis) block the wanted motion, the sweep spans their
        bearings from the mount (plus 15° each side); otherwise it leans a quarter of the
        way to the chosen heading (at most ±10°) and reaches the joint's ±100° to each side
        (``sense_amp_rad`` when set).
        Wide sweeps slow to 0.7 Hz (the joint's rate limit)."""
        lim = math.radians(100.0)
        w = guard.sensed
        tc = self.config.tentacle
        bear = np.empty(0)
        if w.unknown > self.guard.params.unknown_cells:
            c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
            mx = pose.x_m + c * tc.mount_x_m - s * tc.mount_y_m
            my = pose.y_m + s * tc.mount_x_m + c * tc.mount_y_m
            dx, dy = w.unknown_xy[:, 0] - mx, w.unknown_xy[:, 1] - my
            b = (np.arctan2(dy, dx) - pose.yaw_rad + math.pi) % (2 * math.pi) - math.pi
            bear = b[(np.hypot(dx, dy) <= tc.arm_length_m) & (np.abs(b) <= lim)]
        if bear.size:
            lo, hi = float(bear.min()) - math.radians(15.0), float(bear.max()) + \
                math.radians(15.0)
            lo, hi = max(lo, -lim), min(hi, lim)
            centre, amp = 0.5 * (lo + hi), max(0.5 * (hi - lo), math.radians(20.0))
        else:
            rel = decision.rel_heading_rad
            centre = min(max(0.25 * rel, -math.radians(10.0)), math.radians(10.0))
            reach = lim if self.sense_amp_rad is None else min(self.sense_amp_rad, lim)
            amp = reach - abs(centre)
        rate = 1.0
        return TentacleCommand(SweepMode.SWEEP, amp, rate, centre)

    def _gate(self, state: RobotState, rays: RayEval, decision: Decision,
              ref: Guidance | None) -> GateResult:
        """The gate's cap: risk sampled along the global path ahead (else along the chosen
        ray), touch-confirmed distance along the chosen ray."""
        gate = self.gate
        assert gate is not None
        pose = state.odom
        ds = max(gate.horizon_m / 40.0, self.world.geometry.resolution_m)
        if self.path_guide is not None and ref is not None:
            line = self.path_guide.path
            s0 = self.path_guide._s
            n = max(2, math.ceil(gate.horizon_m / ds) + 1)
            pts = np.vstack([[pose.x_m, pose.y_m],
                             line.points_at(s0 + ds * np.arange(1, n))])
        else:
            h = decision.heading_rad
            pts = np.array([(pose.x_m, pose.y_m),
                            (pose.x_m + gate.horizon_m * math.cos(h),
                             pose.y_m + gate.horizon_m * math.sin(h))])
        risk = sample_risk(self.world, pts, ds, gate.horizon_m,
                           self.config.layered.risk_memory_half)
        d_conf = float(rays.confirmed_free_m[decision.index])
        # the footprint's own cells are confirmed free; the body front is ~half a length on
        d_conf = max(d_conf - 0.5 * self.config.robot.length_m, 0.0)
        return gate.limit(GateInputs(v_mps=max(state.v_mps, 0.0), a_mps2=0.0,
                                     d_confirmed_m=d_conf, risk=risk, risk_ds_m=ds,
                                     travelled_m=0.0))
