"""Value types shared by every layer, and the ``Robot`` protocol.

All values are frozen, slotted dataclasses in SI units and radians. Frames: ``world`` is
the frame the world model lives in (on a robot: the odometry frame); ``robot`` is the body
frame (x forward, y left, origin at the body centre).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


def wrap_angle(a: float) -> float:
    """Wrap an angle in radians to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class Pose2:
    """A planar pose: position in metres, heading ``yaw_rad`` (CCW from +x)."""

    x_m: float
    y_m: float
    yaw_rad: float

    def to_world(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Map a point given in this pose's frame to the parent frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return self.x_m + c * x_m - s * y_m, self.y_m + s * x_m + c * y_m

    def to_local(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Map a point given in the parent frame into this pose's frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        dx, dy = x_m - self.x_m, y_m - self.y_m
        return c * dx + s * dy, -s * dx + c * dy

    def compose(self, other: Pose2) -> Pose2:
        """This pose followed by ``other`` expressed in this pose's frame."""
        x, y = self.to_world(other.x_m, other.y_m)
        return Pose2(x, y, wrap_angle(self.yaw_rad + other.yaw_rad))

    def is_finite(self) -> bool:
        """True when all three components are finite numbers."""
        return all(math.isfinite(v) for v in (self.x_m, self.y_m, self.yaw_rad))


@dataclass(frozen=True, slots=True)
class TactileSample:
    """One tentacle reading (83 Hz on Eleven).

    ``fsr_n`` tip force in newtons (0-98 N), ``bend_rad`` the CNT yarn's total bend angle of
    the arm, ``joint_rad`` the encoder's joint yaw relative to body forward.
    """

    t_s: float
    seq: int
    fsr_n: float
    bend_rad: float
    joint_rad: float


@dataclass(frozen=True, slots=True)
class Contact:
    """A tentacle contact: where and how hard the tip touched.

    ``x_m, y_m`` in the world frame; ``rx_m, ry_m`` in the robot frame at ``t_s``;
    ``bearing_rad`` the contact's bearing in the robot frame (from the body centre).
    """

    t_s: float
    x_m: float
    y_m: float
    rx_m: float
    ry_m: float
    bearing_rad: float
    force_n: float
    bend_rad: float
    joint_rad: float


class SweepMode(enum.Enum):
    """What the tentacle joint does."""

    SWEEP = "sweep"  # oscillate about centre_rad with amplitude_rad at rate_hz
    HOLD = "hold"  # hold centre_rad
    STOW = "stow"  # fold along the body (joint at 0, no contact expected)


@dataclass(frozen=True, slots=True)
class TentacleCommand:
    """A tentacle sweep command: pattern, amplitude (rad), rate (Hz), centre (rad)."""

    mode: SweepMode = SweepMode.SWEEP
    amplitude_rad: float = math.radians(60.0)
    rate_hz: float = 1.0
    centre_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class Command:
    """A body command: forward speed (m/s), yaw rate (rad/s) and the tentacle's sweep."""

    v_mps: float
    omega_radps: float
    tentacle: TentacleCommand = field(default_factory=TentacleCommand)

    @staticmethod
    def stop() -> Command:
        """The fail-closed command: zero body velocity, tentacle held at centre."""
        return Command(0.0, 0.0, TentacleCommand(mode=SweepMode.HOLD))


@dataclass(frozen=True, slots=True)
class SpeedLimit:
    """An upper bound on forward speed (m/s) and which layer set it, for the recorder."""

    v_max_mps: float
    source: str
    reason: str = ""


@dataclass(frozen=True, slots=True, eq=False)
class Path:
    """A planar path: ``points`` is a read-only (N, 2) float array in metres, world frame."""

    points: np.ndarray

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64, copy=True).reshape(-1, 2)
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)

    @property
    def length_m(self) -> float:
        """Sum of segment lengths in metres."""
        if len(self.points) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.points, axis=0).T)))

    def __len__(self) -> int:
        return len(self.points)


class PlanStatus(enum.Enum):
    """The outcome of a planning query: outcomes are values, not exceptions."""

    OK = "ok"
    NO_PATH = "no_path"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    TIMEOUT = "timeout"


@dataclass(frozen=True, slots=True, eq=False)
class PlanResult:
    """What a global planner returns: status, path (None unless OK), cost, length, effort."""

    status: PlanStatus
    path: Path | None
    cost: float
    length_m: float
    expansions: int
    time_ms: float


@dataclass(frozen=True, slots=True)
class RobotState:
    """The robot's proprioceptive state at ``t_s``.

    ``odom`` is the pose the robot believes (the world model's frame); ``true_pose`` is known
    only in simulation (None on hardware). ``body_contact`` is an unexpected body contact.
    """

    t_s: float
    odom: Pose2
    v_mps: float
    omega_radps: float
    joint_rad: float
    body_contact: bool = False
    true_pose: Pose2 | None = None


class Robot(Protocol):
    """A robot tacplan can drive: the simulator and the Eleven driver both conform."""

    def read_samples(self) -> list[TactileSample]:
        """Tactile samples that arrived since the last call, oldest first."""
        ...

    def state(self) -> RobotState:
        """The latest proprioceptive state."""
        ...

    def send(self, command: Command) -> None:
        """Issue a body and tentacle command (clamped by the robot to its limits)."""
        ...

    def close(self) -> None:
        """Stop the robot and release its resources; safe to call twice."""
        ...
