"""The one composition root: a tick of the tactile stack.

One :meth:`Stack.tick` = update the world model from the new tactile samples at the
odometry pose → evaluate the candidate rays → the route reference from the path guide →
the local policy's decision → the speed limits (the policy's own, the gate's when one is
given, the robot's) with the most conservative winning → a finite command. Any exception
from a layer becomes a zero-velocity command and a recorded fault; nothing escapes the tick.

Latency is measured inside the tick with ``perf_counter_ns`` (recording is outside it).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

from tacplan.config import Config
from tacplan.local.guidance import Guidance, PathGuide
from tacplan.local.protocol import CameraDetections, Decision, LocalPolicy, PolicyInput
from tacplan.maps.world import RayEval, UpdateReport, WorldModel
from tacplan.types import Command, RobotState, SpeedLimit, TactileSample

log = logging.getLogger(__name__)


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


def clamp_command(cmd: Command, v_max_mps: float, omega_max_radps: float) -> Command:
    """The command with v in [0, v_max], |ω| ≤ ω_max; any non-finite field gives stop."""
    if not (math.isfinite(cmd.v_mps) and math.isfinite(cmd.omega_radps)):
        return Command.stop()
    v = min(max(cmd.v_mps, 0.0), v_max_mps)
    w = min(max(cmd.omega_radps, -omega_max_radps), omega_max_radps)
    if v == cmd.v_mps and w == cmd.omega_radps:
        return cmd
    return Command(v, w, cmd.tentacle)


class Stack:
    """The tactile stack for one run: world model, local policy and path guide."""

    def __init__(self, config: Config, world: WorldModel, policy: LocalPolicy,
                 guide: PathGuide | None) -> None:
        self.config = config
        self.world = world
        self.policy = policy
        self.guide = guide
        self.faults = 0

    def tick(self, state: RobotState, samples: list[TactileSample],
             camera: tuple[CameraDetections, ...] = ()) -> TickResult:
        """One control tick at robot state ``state`` with the samples that arrived."""
        t0 = time.perf_counter_ns()
        rc = self.config.robot
        update = rays = guidance = decision = limit = None
        fault = None
        try:
            pose = state.odom
            update = self.world.update(pose, samples)
            if not samples:
                self.world.advance(state.t_s)
            rays = self.world.evaluate_rays(pose, state.t_s)
            guidance = self.guide.update(pose) if self.guide is not None else None
            decision = self.policy.decide(PolicyInput(
                t_s=state.t_s, pose=pose, v_mps=state.v_mps,
                theta_ref_rad=guidance.theta_ref_rad if guidance is not None else None,
                in_contact=bool(update.contacts), rays=rays, camera=camera))
            command = clamp_command(decision.command, rc.v_max_mps, rc.omega_max_radps)
            limit = SpeedLimit(command.v_mps, decision.policy,
                               "contact" if decision.contact_slowed else "policy")
        except Exception as exc:  # fail closed: the robot stops, the run goes on
            self.faults += 1
            fault = f"{type(exc).__name__}: {exc}"
            log.warning("tick at t = %.3f s failed closed: %s", state.t_s, fault)
            command = Command.stop()
            limit = SpeedLimit(0.0, "stack", "fault")
        return TickResult(command, update, rays, guidance, decision, limit, fault,
                          time.perf_counter_ns() - t0)
