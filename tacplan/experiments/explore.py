"""The explore trial: from the entry of an unknown space to its egress, by touch alone.

The paper's problem statement (§1): an unknown confined space entered at one point, with
obstacles and at least one path to egress, and a robot with touch-sensitive skin only. The
robot is given no route and no map: the global layer's goals are frontiers of its own tactile
map (:mod:`tacplan.planners.frontiers`), chosen by
:class:`~tacplan.experiments.frontier_goals.FrontierGoals`, planned to with T-D* Lite on the
memory-weighted cost field; M3 with the MPC gate executes. The course's
route is ignored; its ``egress`` polygon is not known to the robot — the run succeeds when
the *true* pose enters it (an operator's marker, a door sill).

The loop is :func:`tacplan.experiments.trial.run_trial`'s, per 83 Hz sensor period: the
simulator advances and yields its sample → the stack ticks on the odometry state → the
command goes out → the global layer's off-tick work. The trial ends at ``egress`` (recorded
as the ``finish`` event, so :func:`~tacplan.experiments.metrics.metrics_from_log` scores it a
success), at ``course.time_limit_s`` (``time_limit``), or at the first fatal fault:
``body_collision``, ``left_course`` (the true pose left the course boundary) or ``stuck``
(moved less than ``stuck_distance_m`` over ``stuck_window_s``).

Explore metrics (beside the usual ones, :class:`ExploreMetrics`):

- ``time_to_egress_s``: first tick → egress (None without it);
- ``shortest_egress_m``: the shortest path on the *true* map from the start to any cell of
  the egress — Dijkstra on the cost-field lattice (A*'s graph, all goals at once) of
  ``Course.rasterise`` with lethal cells inflated by half the body width;
- ``path_ratio``: true distance travelled to egress / ``shortest_egress_m`` (≥ 1 up to
  discretisation; None without egress);
- ``explored_area_m2``: touch-confirmed FREE cells of the final map × cell area;
- ``contacts_per_m``: debounced contact onsets per metre travelled (as in every trial);
- ``arm_jammed_s``: the time the tentacle's joint did not follow its sweep (caught behind
  an obstacle: :mod:`tacplan.local.arm_jam`, ``Stack.jammed_s``) — the ground ahead is
  not sensed meanwhile.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.experiments.frontier_goals import FrontierGoals
from tacplan.experiments.metrics import TrialMetrics, metrics_from_log
from tacplan.experiments.trial import (
    LIGHTING,
    StuckDetector,
    course_world,
    read_back,
    record_tick,
    trial_spec,
)
from tacplan.global_layer import GlobalLayer, PlanWorker
from tacplan.live import LiveOptions
from tacplan.local.body_guard import BodyGuard, GuardParams
from tacplan.local.maneuver import ManeuverPlanner
from tacplan.local.mpc_gate import make_gate
from tacplan.local.protocol import make_policy
from tacplan.local.recovery import RecoveryParams, TrailRecovery
from tacplan.logs import McapRecorder, MemoryRecorder, RecordOptions, RunMeta, RunRecorder
from tacplan.maps.build import contact_map_from_world
from tacplan.maps.contact_map import ContactMap
from tacplan.maps.occupancy import FREE, OCCUPIED
from tacplan.maps.world import WorldModel
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.frontiers import (
    Frontier,
    FrontierParams,
    distance_field,
)
from tacplan.sim.course import Course, load_course
from tacplan.sim.geometry import point_in_polygon
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.stack import ALGORITHMS, Stack, TickResult, algorithm

log = logging.getLogger(__name__)

#: The compositions an explore trial can run: those with a global layer to take frontiers.
EXPLORE_POLICIES = tuple(k for k, a in ALGORITHMS.items() if a.planner is not None)


#: The explore task's frontier scoring: FrontierParams' defaults with the turn cost
#: (0.3 m per radian of turn to face the target) and the outward factor (2 per metre from
#: the entry; 1 until 2026-12-21: docs/explore.md, "The outward factor") on (measurements:
#: :func:`build_explore_stack`).
EXPLORE_FRONTIERS = FrontierParams(turn_m_per_rad=0.3, outward_per_m=2.0)


@dataclass(frozen=True, slots=True)
class ExploreSpecIn:
    """What to explore: course (shipped name or file, with an ``egress``), composition (a
    layered one, :data:`EXPLORE_POLICIES`), lighting, seed, the log file (None: memory)."""

    course: str = "room-clutter"
    policy: str = "layered-dstar"
    lighting: str = "indoor"
    seed: int = 0
    log_path: Path | None = None
    gate: str | None = None
    stuck_window_s: float = 10.0
    stuck_distance_m: float = 0.05
    time_limit_s: float | None = None  # None: the course's
    frontiers: FrontierParams = field(default_factory=lambda: EXPLORE_FRONTIERS)
    body_guard: bool = True  # the body guard and active sensing (see build_explore_stack)
    switch_ratio: float = 1.3  # FrontierGoals: a kept goal yields to one scoring this x more
    ban_s: float = 10.0  # FrontierGoals: a failed, timed-out or stalled-on goal is out this long
    ban_reached: bool = False  # FrontierGoals: a goal reached while still a frontier is banned
    pivot_guard: bool = True  # turns in place keep a direction, never swing into a contact
    commit: bool = False  # keep a goal while frontier ground with gain is within keep_m of it
    sense_lean: bool = False  # the sweep leans toward the turn (Stack.lean_sweep)
    mid_arm: tuple[float, float] | None = (0.15, 0.9)  # (bend_min_rad, frac): _mark_mid_arm
    mid_arm_triangulate: bool = True  # mid-arm corners from intersected stall lines
    touch_guard: bool = False  # instead of body_guard: keep off touched cells, no sensing
    recovery: bool = True  # a stalled body goes back along its trail, the goal dropped
    blind_cells: int | None = 6  # body guard: swept unknown cells out of the arm's reach
    grow_m: float = 0.0  # body and pivot guards: unknown cells this near a contact block
    reverse_blind: int | None = 3  # guards: a reversing motion sweeps at most this many
    #                                unknown cells out of the arm's reach (None: any)
    guard_recovery: bool = True  # the recovery's commands go through the pivot/body guards
    recovery_give_up_s: float | None = 1.5  # a recovery making no progress this long ends
    recovery_stall_rad: float | None = None  # stall watch: a net turn this large is progress
    hold_near: bool = False  # FrontierGoals: a goal nearer than min_distance_m is kept
    ahead_deg: float | None = None  # FrontierGoals.ahead_rad: near frontiers ahead, pushed out
    arm_release: bool = True  # a jammed arm (joint not following the sweep) is freed
    jam_blind: bool = False  # while the arm is jammed the body guard allows no unknown cell
    held_wait: bool = False  # the guard's sensing wait restarts while the arm is jammed
    jam_outside_deg: float | None = None  # jam watch: held beyond the sweep's range (JamParams)
    release_unknown_m: float | None = 0.1  # arm_release: backing when no touched cell holds it
    sense_amp_deg: float | None = None  # the sensing sweep's reach to each side (None: 100°)
    inflation_m: float | None = None  # None: [layered] inflation_m
    guard_turn: float | None = 0.6  # body guard turn_radps: turns offered when refused
    probe_wait: bool = True  # body guard: the way round is sensed and waited for
    maneuver: bool = False  # a stall first plans a body maneuver along the path
    lift_bans: bool = True  # FrontierGoals: all frontiers banned -> the bans are lifted
    turn_room: bool = True  # a refused turn in place first shifts to where it is clear
    pivot_strict: bool = False  # the pivot guard's turns also pass the body guard's check
    guard_turn_hold: float | None = None  # body guard turn_hold_s (a substitute's direction)
    path_clearance_m: float = 0.0  # cost field: the clearance band beyond the inflation (m)
    path_clearance_cost: float = 0.0  # ... and its extra cost per metre at the lethal edge
    record: RecordOptions = field(default_factory=RecordOptions)
    live: LiveOptions | None = None  # serve the run over Foxglove WebSocket, paced

    def check(self) -> None:
        """Raise InputError naming the field when a value is unusable."""
        algorithm(self.policy, self.gate)
        if self.live is not None:
            self.live.check()
        if self.policy not in EXPLORE_POLICIES:
            raise InputError(f"--policy {self.policy!r}: the explore task needs a global "
                             f"layer, one of {', '.join(EXPLORE_POLICIES)}")
        if self.lighting not in LIGHTING:
            raise InputError(f"--lighting {self.lighting!r}: must be one of "
                             f"{', '.join(LIGHTING)}")
        if self.seed < 0:
            raise InputError(f"--seed {self.seed}: must be >= 0")
        if self.inflation_m is not None and not (math.isfinite(self.inflation_m) and
                                                 self.inflation_m >= 0):
            raise InputError(f"inflation_m {self.inflation_m}: must be >= 0")
        a = self.sense_amp_deg
        if a is not None and not (math.isfinite(a) and 20.0 <= a <= 100.0):
            raise InputError(f"sense_amp_deg {a}: must be in [20, 100] (the joint's stop)")
        o = self.jam_outside_deg
        if o is not None and not (math.isfinite(o) and 0.0 < o <= 90.0):
            raise InputError(f"jam_outside_deg {o}: must be in (0, 90]")
        u = self.release_unknown_m
        if u is not None and not (math.isfinite(u) and 0 < u <= Stack.RELEASE_MAX_M):
            raise InputError(f"release_unknown_m {u}: must be in (0, {Stack.RELEASE_MAX_M}]")
        for name in ("path_clearance_m", "path_clearance_cost", "ban_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{name} {v}: must be >= 0")
        if not self.switch_ratio >= 1.0:  # inf: keep a goal until reached or gone
            raise InputError(f"switch_ratio {self.switch_ratio}: must be >= 1")
        if self.body_guard and self.touch_guard:
            raise InputError("body_guard and touch_guard: one guard at a time (touch_guard "
                             "is the body guard on touched cells only, without sensing)")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise InputError(f"time_limit_s {self.time_limit_s}: must be > 0")
        if self.recovery_stall_rad is not None and not (
                math.isfinite(self.recovery_stall_rad) and self.recovery_stall_rad > 0):
            raise InputError(f"recovery_stall_rad {self.recovery_stall_rad}: must be > 0 (rad)")
        if self.ahead_deg is not None and not (math.isfinite(self.ahead_deg) and
                                               0 < self.ahead_deg <= 180):
            raise InputError(f"ahead_deg {self.ahead_deg}: must be in (0, 180]")
        if self.guard_turn_hold is not None and not (math.isfinite(self.guard_turn_hold) and
                                                     self.guard_turn_hold > 0):
            raise InputError(f"guard_turn_hold {self.guard_turn_hold}: must be > 0 (s)")
        if self.turn_room and not (self.body_guard or self.touch_guard or self.pivot_guard):
            raise InputError("turn_room: needs body_guard, touch_guard or pivot_guard (their "
                             "swept check finds the room to turn)")
        if self.maneuver and not (self.recovery and self.guard_recovery):
            raise InputError("maneuver: needs recovery and guard_recovery (the stall watch "
                             "starts it, the guards check its commands)")
        if self.reverse_blind is not None and not self.reverse_blind >= 0:
            raise InputError(f"reverse_blind {self.reverse_blind}: must be >= 0")


@dataclass(frozen=True, slots=True)
class ExploreMetrics:
    """An explore trial's metrics: the usual ones (``base``) and the explore ones (see the
    module docstring; m, s, m²; None where undefined)."""

    base: TrialMetrics
    reached_egress: bool
    time_to_egress_s: float | None
    shortest_egress_m: float
    path_ratio: float | None
    explored_area_m2: float
    goals_chosen: int
    arm_jammed_s: float = 0.0

    @property
    def success(self) -> bool:
        """Egress reached within the time limit with no fatal fault."""
        return self.base.success

    def to_json_dict(self) -> dict[str, Any]:
        """The ``tacplan run --json`` keys plus ``explore`` (non-finite numbers → None)."""
        def num(x: float | None) -> float | None:
            return x if x is not None and math.isfinite(x) else None

        d = self.base.to_json_dict()
        d["explore"] = {"reached_egress": self.reached_egress,
                        "time_to_egress_s": num(self.time_to_egress_s),
                        "shortest_egress_m": num(self.shortest_egress_m),
                        "path_ratio": num(self.path_ratio),
                        "explored_area_m2": self.explored_area_m2,
                        "contacts_per_m": num(self.base.contacts_per_m),
                        "goals_chosen": self.goals_chosen,
                        "arm_jammed_s": self.arm_jammed_s}
        return d


@dataclass(frozen=True, slots=True, eq=False)
class ExploreResult:
    """A finished explore trial, shaped like :class:`~tacplan.experiments.trial.TrialResult`
    (so the trial figure draws it) with :class:`ExploreMetrics` and the goals chosen
    ``(t_s, x_m, y_m, score)``."""

    spec: ExploreSpecIn
    metrics: ExploreMetrics
    end: str
    course: Course
    true_xy: np.ndarray
    odom_xy: np.ndarray
    final_map: ContactMap
    log_path: Path | None
    lux: float
    sim_time_s: float
    wall_time_s: float
    goals: np.ndarray


def shortest_egress_m(course: Course, config: Config) -> float:
    """The shortest path (m) on the true map from the start to the egress (see the module
    docstring); inf when the egress cannot be reached. Raises InputError without egress."""
    if course.egress is None:
        raise InputError(f"{course.source}: the explore task needs an [egress] region")
    geom = course.grid_geometry(config.grid.resolution_m, 0.25)
    occ = course.rasterise(geom)
    state = np.where(occ, OCCUPIED, FREE).astype(np.int8)
    field = CostField(geom, state, params=CostParams(inflation_m=0.5 * config.robot.width_m))
    d = distance_field(field, (course.start.x_m, course.start.y_m))
    jy, jx = np.mgrid[:geom.ny, :geom.nx]
    cx, cy = geom.cell_centre(jx.ravel(), jy.ravel())
    inside = point_in_polygon(np.column_stack([cx, cy]), course.egress)
    vals = d.reshape(-1)[inside]
    return float(vals.min()) if vals.size else math.inf


#: Extra cost per metre of an UNKNOWN cell on the explore stack's cost field: paths keep to
#: touch-confirmed ground and enter the unknown only where they must (at the frontier).
UNKNOWN_COST = 2.0


def build_explore_stack(config: Config, world: WorldModel, spec: ExploreSpecIn,
                        worker_mode: str = "deferred") -> tuple[Stack, FrontierGoals]:
    """The layered stack of ``spec.policy`` with frontier goals, no route, and unknown cells
    costing :data:`UNKNOWN_COST` extra per metre; lethal cells inflated by
    ``spec.inflation_m`` (None: ``[layered] inflation_m``); the planner ``worker_mode`` is
    ``deferred`` in the simulator, ``thread`` on a robot (:class:`~tacplan.global_layer.PlanWorker`;
    the frontier search then runs in a thread of its own too: ``FrontierGoals(background)``);
    the options of ``spec``:

    - ``body_guard`` (on): :class:`~tacplan.local.body_guard.BodyGuard` after the gate (no
      command whose swept footprint meets a touched cell or unconfirmed ground the arm can
      reach) and the stack's active sensing (the sweep aimed where the body goes, ±100°);
      ``blind_cells`` (6) also bounds the unconfirmed swept cells out of the arm's reach;
    - ``pivot_guard`` (on): :meth:`Stack._pivot_turn` (turns in place keep one direction and
      never swing the body into a touched cell);
    - ``mid_arm`` (``(0.15, 0.9)``): :meth:`Stack._mark_mid_arm` (corners met mid-arm become
      touched cells); ``mid_arm_triangulate`` (on): where the stall lines of the moving
      mount meet (:class:`~tacplan.maps.mid_arm.MidArmLocator`), else on the straight arm
      at 0.9 of its length (off: always there; before 2026-12-20 the bent arc's point at
      0.7, 4-10 cm into free space);
    - ``recovery`` (on): :class:`~tacplan.local.recovery.TrailRecovery` (a body that stalls
      4 s goes back 0.3 m along its own trail, and the goal that led there is dropped);
      ``guard_recovery`` (on): its commands go through the pivot guard's swept check (no
      held direction: :meth:`Stack._pivot_check`) and the body guard instead of overriding
      them, and it gives up after ``recovery_give_up_s`` (1.5 s) without progress;
    - ``reverse_blind`` (3): the guards reverse only over known ground (at most 3 swept
      unknown cells out of the arm's reach; :meth:`BodyGuard.reverse_ok`);
    - ``guard_turn`` (0.6 rad/s): the body guard offers turns of ±0.6 and ±0.3 rad/s for a
      refused motion, away from what blocks it first (before, a refused straight line got
      straight creeps only); ``probe_wait`` (on): the nearest way round that waits only on
      unconfirmed ground is sensed and taken after the guard's ``sense_wait_s``;
    - ``lift_bans`` (on): when every frontier is banned the bans are lifted (no goal left
      the robot on a stale path);
    - ``ban_s`` (10 s; was 30 s): how long a goal that failed, timed out or led to a stall
      is out — after a stall beside a frontier it can come back before the robot has
      travelled to the far pockets and back;
    - ``frontiers`` (:data:`EXPLORE_FRONTIERS`: turn cost 0.3 m/rad, outward factor 2/m,
      was 1/m: room 35/40 against 30/40, half the time to egress);
    - ``turn_room`` (on): a turn in place the guards keep refusing first shifts straight
      to where it is clear (:meth:`Stack._turn_room`);
    - ``arm_release`` (on): a jammed arm freed by backing the body
      (:meth:`Stack._release_arm`), as far as the map says frees it, or
      ``release_unknown_m`` (0.1 m) when no touched cell explains the jam; with
      ``blind_cells`` (the three since 2026-12-21): dog-leg 34/40 against 26/40, room
      31/40 against 35/40, maze 18/20 against 20/20 (the per-course figures:
      ``docs/explore.md``);
    - off: ``commit`` (keep a goal while frontier ground with gain lies within ``keep_m``),
      ``sense_lean`` (:meth:`Stack.lean_sweep`), ``touch_guard`` (a guard on touched cells
      only, no active sensing), ``frontiers.wall_close_m`` (the reachable gain),
      ``path_clearance_m`` / ``path_clearance_cost`` (the cost field's clearance band),
      ``maneuver`` (a stall first plans a body maneuver to the path ahead,
      :mod:`tacplan.local.maneuver`, before the trail recovery), ``pivot_strict`` (the
      pivot guard's turns also pass the body guard's check), ``guard_turn_hold`` (the body
      guard's ``turn_hold_s``), ``sense_amp_deg`` (the sensing sweep's reach to each side
      over confirmed ground, :meth:`Stack._sense`), ``jam_blind`` (while the jam watch
      finds the arm caught, the body guard lets the body sweep no unconfirmed cell:
      :attr:`~tacplan.local.body_guard.BodyGuard.arm_jammed`; dog-leg 22/40 alone, 26/40
      with ``arm_release``, against 26/40, but no body collision against 5: off),
      ``held_wait`` with ``jam_outside_deg`` (the guard's wait for unconfirmed ground
      starts again while the arm is held, and the watch finds an arm held beyond every
      command: :attr:`~tacplan.local.body_guard.BodyGuard.arm_held`,
      :class:`~tacplan.local.arm_jam.JamParams`; both at 8°: room 33/40 against 31/40,
      dog-leg 32/40 against 34/40, no fewer body collisions: off).

    Measured (``bench/bench_explore.py``, successes room-clutter / maze-deadend /
    dogleg-rubble): before the trail recovery, and while ``stuck`` still compared the end
    points of its window (a round trip out and back in 10 s was "stuck"), the plain stack
    reached 1/20, 9/20, 2/20 on seeds 0–19, and the best option set then (turn, outward,
    pivot guard, mid-arm) 8/20, 6/20, 2/20 — the body guard alone dithered into ``stuck``.
    With the stuck rule fixed, seeds 0–5: that set plus the recovery 2/6, 2/5, —; plus the
    touch guard 4/6, 3/6, 2/6; plus the body guard instead (the defaults) **4/6, 4/6, 3/6**;
    plus ``blind_cells = 6`` 2/5 on the maze (seeds 0–12: 8/13 against 11/13; room seeds
    0–9 4/10 against 5/10); ``grow_m = 0.06``: room seeds 0–9 5/10 (the same; but until
    2026-12-21 a swept grown contact raised in the guard, so that tick failed closed — not a
    measurement of the rule). Those
    defaults on seeds 0–19: 9/20, 16/20, 5/20 with 9, 4, 10 body collisions; of the 8
    collisions on room and dog-leg seeds 0–9, 4 came in the (then unguarded) trail
    recovery and 2 in pivot back-offs reversing over never-touched ground. Guarding those
    (``reverse_blind``, ``guard_recovery``, ``recovery_give_up_s``: the defaults now):
    **12/20, 15/20, 6/20** with 3, 3, 2 body collisions — the failures became ``stuck``
    (4, 2, 10). ``reverse_blind`` alone (recovery unguarded): room seeds 0–9 4/10.
    Then ``guard_turn``, ``probe_wait`` and ``lift_bans`` (the defaults now): **12/20,
    18/20, 7/20** with 3, 1, 2 body collisions; with ``maneuver`` too 13/20, 18/20, 6/20
    (not taken); a clearance band on the cost field (0.15 m, 2/m) instead: room and dog-leg
    seeds 0–9 5/10 and 1/10 against 6/10 and 3/10; ``turn_room``: 14/20, 16/20, 9/20 (39
    of 60 against 37, within the seed-block noise), with ``pivot_strict`` or
    ``guard_turn_hold`` worse on the dog-leg. ``ban_s`` 10 s instead of 30 s: **14/20, 19/20,
    9/20** (and dog-leg seeds 20–39 12/20 against 7/20): of 80 paired trials 14 got out
    only with it and 4 only without, exact McNemar p = 0.03 — the first option with a
    paired effect, hence the default. With mid-arm corners triangulated (default since):
    14 → 17/20 room, 19/20 maze, 21 → 26/40 dog-leg; then ``turn_room`` on that map gains
    everywhere (maze 20/20, room 36/40 over seeds 0–39 against 28/40, dog-leg 28/40
    against 26/40; 16 : 5 paired, p ≈ 0.03), hence the default too (``docs/explore.md``
    has the tables and what the failures are)."""
    alg = algorithm(spec.policy, spec.gate)
    assert alg.planner is not None
    lc = config.layered
    goals = FrontierGoals(world, spec.frontiers, reach_m=lc.goal_reach_m,
                          switch_ratio=spec.switch_ratio, ban_s=spec.ban_s,
                          ban_reached=spec.ban_reached, commit=spec.commit,
                          hold_near=spec.hold_near,
                          ahead_rad=None if spec.ahead_deg is None else
                          math.radians(spec.ahead_deg),
                          lift_bans=spec.lift_bans, background=worker_mode == "thread")
    worker = PlanWorker(worker_mode, lc.expansions_per_tick)
    cost = CostParams(memory_weight=lc.memory_weight, memory_ref=lc.memory_ref,
                      inflation_m=lc.inflation_m if spec.inflation_m is None
                      else spec.inflation_m,
                      unknown_policy="cost",
                      unknown_cost=UNKNOWN_COST,
                      clearance_m=spec.path_clearance_m,
                      clearance_cost=spec.path_clearance_cost)
    layer = GlobalLayer(config, world, alg.planner, None, worker, goals=goals, params=cost)
    gate_obj = make_gate(alg.gate, config) if alg.gate != "none" else None
    rc, tc = config.robot, config.tentacle

    def body_guard(params: GuardParams) -> BodyGuard:
        return BodyGuard(world, rc.length_m, rc.width_m, rc.accel_max_mps2,
                         (tc.mount_x_m, tc.mount_y_m), tc.arm_length_m,
                         math.radians(100.0), params)

    guard = None
    if spec.body_guard:
        guard = body_guard(GuardParams(blind_cells=spec.blind_cells, grow_m=spec.grow_m,
                                       reverse_blind_cells=spec.reverse_blind,
                                       turn_radps=spec.guard_turn,
                                       probe_wait=spec.probe_wait,
                                       turn_hold_s=spec.guard_turn_hold))
    elif spec.touch_guard:  # touched cells only: any number of unconfirmed ones, no sensing
        guard = body_guard(GuardParams(margin_m=0.02, unknown_cells=1 << 30,
                                       reverse_blind_cells=spec.reverse_blind))
    pivot = body_guard(GuardParams(margin_m=0.02, hold_s=0.4, grow_m=spec.grow_m,
                                   reverse_blind_cells=spec.reverse_blind)) \
        if spec.pivot_guard else None
    return Stack(config, world, make_policy(alg.local, config, world), None, layer,
                 gate_obj, guard, pivot, spec.sense_lean, spec.mid_arm,
                 TrailRecovery(RecoveryParams(give_up_s=spec.recovery_give_up_s,
                                              stall_rad=spec.recovery_stall_rad))
                 if spec.recovery else None,
                 guard_senses=spec.body_guard,
                 recovery_guarded=spec.guard_recovery,
                 maneuver=ManeuverPlanner(world, rc.length_m, rc.width_m)
                 if spec.maneuver else None, turn_room=spec.turn_room,
                 pivot_strict=spec.pivot_strict,
                 mid_arm_triangulate=spec.mid_arm_triangulate,
                 arm_release=spec.arm_release, jam_blind=spec.jam_blind,
                 held_wait=spec.held_wait,
                 jam_outside_rad=None if spec.jam_outside_deg is None else
                 math.radians(spec.jam_outside_deg),
                 release_unknown_m=spec.release_unknown_m,
                 sense_amp_rad=None if spec.sense_amp_deg is None else
                 math.radians(spec.sense_amp_deg)), goals


class GoalRecorder:
    """Records what an explore run's frontier goals did, for the operator (``/scene/
    frontiers``, each new search's frontiers and the goal) and ``/events`` (a ``goal`` event
    per choice); the simulator's trial and the robot's run alike."""

    def __init__(self, goals: FrontierGoals) -> None:
        self.goals = goals
        self._shown: list[Frontier] | None = None
        self._n_goals = 0

    def record(self, rec: RunRecorder, t_s: float) -> None:
        """Record what is new since the last call."""
        g = self.goals
        if g.last_frontiers is not self._shown:  # searched again: show them
            self._shown = g.last_frontiers
            rec.operator.frontiers(t_s, [(f.x_m, f.y_m, f.gain_m2) for f in self._shown],
                                   g.current())
        while self._n_goals < len(g.history):
            _, gx, gy, gs = g.history[self._n_goals]
            rec.event(t_s, "goal", f"frontier ({gx:.3f}, {gy:.3f}) score {gs:.4f}")
            self._n_goals += 1


def explore_metrics(base: TrialMetrics, egress_t: float | None, t0: float | None,
                    shortest_m: float, world: WorldModel, goals: FrontierGoals,
                    jammed_s: float) -> ExploreMetrics:
    """An explore run's metrics (module docstring) from the log's ``base`` metrics, the time
    the egress was reached (None: not) and of the first tick, the shortest egress path, the
    final world model (explored area: its FREE cells × the cell area) and the goals chosen;
    the simulator's trial and the robot's run alike (their distance: true / odometry)."""
    reached = egress_t is not None
    g = world.geometry
    explored = float(np.count_nonzero(world.occupancy.state() == FREE)) * g.resolution_m ** 2
    ratio = (base.distance_m / shortest_m if reached and math.isfinite(shortest_m) and
             shortest_m > 0 else None)
    return ExploreMetrics(base, reached,
                          None if egress_t is None or t0 is None else egress_t - t0,
                          shortest_m, ratio, explored, len(goals.history), jammed_s)


def run_explore(spec: ExploreSpecIn, config: Config,
                progress: Callable[[float, float], None] | None = None,
                on_tick: Callable[[TickResult], None] | None = None) -> ExploreResult:
    """Run one explore trial (callbacks as in :func:`~tacplan.experiments.trial.run_trial`).
    Raises InputError for a bad spec or a course without egress."""
    spec.check()
    course = load_course(spec.course)
    shortest = shortest_egress_m(course, config)
    rng = np.random.default_rng(spec.seed)
    sim_params = SimParams.from_config(config)
    robot = SimRobot(course, sim_params, rng, config, lighting=spec.lighting)
    world = course_world(config, course)
    stack, goals = build_explore_stack(config, world, spec)
    alg = algorithm(spec.policy, spec.gate)
    meta = RunMeta.create(config, spec.seed, course=course.name, policy=spec.policy,
                          gate=alg.gate, planner=str(alg.planner), task="explore",
                          lighting=spec.lighting, lux=f"{robot.lux:.3f}", laps="1")
    sink = McapRecorder(spec.log_path, meta, live=spec.live) if spec.log_path is not None \
        else MemoryRecorder(meta, live=spec.live)
    rec = RunRecorder(sink, spec.record)
    shown = GoalRecorder(goals)
    limit_s = spec.time_limit_s if spec.time_limit_s is not None else course.time_limit_s
    egress, boundary = course.egress, course.boundary
    stuck = StuckDetector(spec.stuck_window_s, spec.stuck_distance_m)
    true_xy: list[tuple[float, float, float]] = []
    odom_xy: list[tuple[float, float, float]] = []
    end = "time_limit"
    egress_t: float | None = None
    t0: float | None = None
    wall0 = time.perf_counter()
    next_progress = 0.0
    try:
        rec.event(0.0, "start", f"explore {course.name} {spec.policy} {spec.lighting} seed "
                                f"{spec.seed}")
        while True:
            samples = robot.read_samples()
            state = robot.state()
            t = state.t_s
            t0 = t if t0 is None else t0
            res = stack.tick(state, samples)
            robot.send(res.command)
            if on_tick is not None:
                on_tick(res)
            goals.heading_rad = state.odom.yaw_rad
            stack.plan_between_ticks(state)
            # -- bookkeeping outside the timed tick --------------------------------------
            tp = state.true_pose
            record_tick(rec, world, state, samples, res)
            shown.record(rec, t)
            true_xy.append((t, tp.x_m, tp.y_m))
            odom_xy.append((t, state.odom.x_m, state.odom.y_m))
            here = np.array([[tp.x_m, tp.y_m]])
            if point_in_polygon(here, egress)[0]:
                rec.event(t, "finish", "egress reached")
                end, egress_t = "egress", t
                break
            if state.body_contact:
                rec.fault(t, "body_collision", f"at ({tp.x_m:.3f}, {tp.y_m:.3f})")
                end = "body_collision"
                break
            if not point_in_polygon(here, boundary)[0]:
                rec.fault(t, "left_course", f"at ({tp.x_m:.3f}, {tp.y_m:.3f})")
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
    base = metrics_from_log(data, trial_spec(course, config, 1, time_limit_s=limit_s))
    metrics = explore_metrics(base, egress_t, t0, shortest, world, goals, stack.jammed_s)
    final = contact_map_from_world(world, {"course": course.name, "policy": spec.policy,
                                           "seed": spec.seed, "lighting": spec.lighting,
                                           "task": "explore"})
    return ExploreResult(spec, metrics, end, course, np.array(true_xy), np.array(odom_xy),
                         final, spec.log_path, robot.lux, robot.sim_time_s, wall,
                         np.array(goals.history).reshape(-1, 4))
