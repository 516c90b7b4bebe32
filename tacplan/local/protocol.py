"""The local (reactive) layer's protocol, its value types, and the registry of policies.

Every tick the stack hands a :class:`PolicyInput` to a :class:`LocalPolicy` and gets back a
:class:`Decision`: the chosen heading, a body :class:`~tacplan.types.Command` and the
per-candidate costs for the recorder. Policies are built by name from :data:`POLICIES`
(``factory(config, world)``) on the tick's :class:`~tacplan.maps.world.WorldModel`; they read
the world model and never change it (the stack updates it before ``decide``).

The five policies are the paper's (Mazurick & Ferworn, *Traversal by Touch*, Sensors 2025):
M1, M2, M3 (Algorithms 1–3, :mod:`tacplan.local.reactive`), the tactile histogram baseline
T-VFH (VFH+, Ulrich & Borenstein 1998, :mod:`tacplan.local.tvfh`) and the camera baseline
CB-V (:mod:`tacplan.local.cbv`).

Frames: ``world`` is the world model's frame (on a robot the odometry frame); ``body`` is the
robot frame (x forward, y left). Angles in radians, CCW positive.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from tacplan.errors import InputError
from tacplan.types import Command, Pose2

if TYPE_CHECKING:
    from tacplan.config import Config
    from tacplan.maps.world import RayEval, WorldModel


@dataclass(frozen=True, slots=True, eq=False)
class CameraDetections:
    """One camera frame's detections as plain values (what CB-V consumes).

    ``bearings_rad`` (K,) of each detection from the camera's view axis, which is the body
    heading; ``ranges_m`` (K,) from the camera's optical centre, which sits at
    ``(origin_x_m, origin_y_m)`` in the body frame. Only detections are listed: a bearing
    with no detection says nothing (a missed detection is not free space). ``t_s`` is the
    capture time; CB-V places the frame at the pose of the tick it is handed in.
    """

    t_s: float
    bearings_rad: np.ndarray
    ranges_m: np.ndarray
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0

    def __post_init__(self) -> None:
        b = np.asarray(self.bearings_rad, dtype=np.float64).reshape(-1)
        r = np.asarray(self.ranges_m, dtype=np.float64).reshape(-1)
        if b.shape != r.shape:
            raise InputError(f"camera detections: {b.size} bearings but {r.size} ranges")
        object.__setattr__(self, "bearings_rad", b)
        object.__setattr__(self, "ranges_m", r)

    @classmethod
    def from_frame(cls, frame: Any, camera_x_m: float, camera_y_m: float = 0.0
                   ) -> CameraDetections:
        """Adapt a simulator ``tacplan.sim.camera.CameraFrame`` (or anything with ``t_s``,
        ``bearings_rad`` and ``ranges_m`` in the same convention: bearing from the body
        heading, range from the camera) given the camera's mount in the body frame
        (``CameraParams.mount_x_m``). Read by attribute, so ``local`` never imports ``sim``.
        """
        return cls(float(frame.t_s), np.asarray(frame.bearings_rad),
                   np.asarray(frame.ranges_m), float(camera_x_m), float(camera_y_m))

    def __len__(self) -> int:
        return len(self.ranges_m)


@dataclass(frozen=True, slots=True, eq=False)
class PolicyInput:
    """What a policy sees at one tick.

    ``pose`` the odometry pose (world-model frame) at ``t_s`` (s); ``v_mps`` the current
    forward speed (T-VFH's turning-radius mask); ``theta_ref_rad`` the route reference
    heading in the world frame (toward the next course waypoint or along the global path),
    None for no route term; ``in_contact`` True when this tick's tactile samples held a tip
    contact. ``rays`` optionally carries ``world.evaluate_rays(pose)`` already computed by
    the stack this tick (the policy computes it when None). ``camera`` the camera frames
    that arrived since the last tick, oldest first (read by CB-V only).
    """

    t_s: float
    pose: Pose2
    v_mps: float = 0.0
    theta_ref_rad: float | None = None
    in_contact: bool = False
    rays: RayEval | None = None
    camera: tuple[CameraDetections, ...] = ()

    def check(self) -> None:
        """Raise InputError when the time, pose, speed or reference heading is not finite."""
        if not (math.isfinite(self.t_s) and self.pose.is_finite() and
                math.isfinite(self.v_mps)):
            raise InputError(f"policy input: non-finite t_s/pose/v ({self.t_s!r}, "
                             f"{self.pose!r}, {self.v_mps!r})")
        if self.theta_ref_rad is not None and not math.isfinite(self.theta_ref_rad):
            raise InputError(f"policy input: theta_ref_rad = {self.theta_ref_rad!r}: "
                             "must be finite or None")


@dataclass(frozen=True, slots=True, eq=False)
class Decision:
    """A policy's output for one tick.

    ``command`` the body command, always finite with ``0 ≤ v ≤ v_max`` and
    ``|ω| ≤ ω_max``; ``heading_rad`` the chosen heading (world frame) and
    ``rel_heading_rad`` the same relative to the body heading; ``headings_rad`` (C,) the
    candidate headings (world frame: the rays for M1–M3 and CB-V, the sector centres for
    T-VFH) and ``costs`` (C,) their costs (``inf`` marks a candidate that cannot be
    chosen); ``index`` the candidate nearest the chosen heading. ``d_ahead_m`` the free
    distance the forward speed was limited by, ``contact_slowed`` whether the contact speed
    reduction applied, ``policy`` the registry name.
    """

    command: Command
    heading_rad: float
    rel_heading_rad: float
    index: int
    headings_rad: np.ndarray
    costs: np.ndarray
    d_ahead_m: float
    contact_slowed: bool
    policy: str


@runtime_checkable
class LocalPolicy(Protocol):
    """A reactive policy: one decision per tick, deterministic given its inputs."""

    name: str

    def decide(self, inp: PolicyInput) -> Decision:
        """The heading and command for this tick; raises InputError on non-finite input."""
        ...

    def reset(self) -> None:
        """Forget the policy's own state (contact timer, hysteresis, camera grid)."""
        ...


PolicyFactory = Callable[["Config", "WorldModel"], LocalPolicy]


def _m1(config: Config, world: WorldModel) -> LocalPolicy:
    from tacplan.local.reactive import ReactivePolicy
    return ReactivePolicy(config, world, terrain=False, memory=False, name="m1")


def _m2(config: Config, world: WorldModel) -> LocalPolicy:
    from tacplan.local.reactive import ReactivePolicy
    return ReactivePolicy(config, world, terrain=True, memory=False, name="m2")


def _m3(config: Config, world: WorldModel) -> LocalPolicy:
    from tacplan.local.reactive import ReactivePolicy
    return ReactivePolicy(config, world, terrain=True, memory=True, name="m3")


def _tvfh(config: Config, world: WorldModel) -> LocalPolicy:
    from tacplan.local.tvfh import TVFHPolicy
    return TVFHPolicy(config, world)


def _follower(config: Config, world: WorldModel) -> LocalPolicy:
    from tacplan.local.follower import PathFollower
    return PathFollower(config, world)


def _cbv(config: Config, world: WorldModel) -> LocalPolicy:
    from tacplan.local.cbv import CBVPolicy
    return CBVPolicy(config, world)


#: Policies by the name users give (``--policy``): ``factory(config, world)``. The factories
#: import their modules lazily because those modules import the value types above.
POLICIES: dict[str, PolicyFactory] = {
    "m1": _m1,
    "m2": _m2,
    "m3": _m3,
    "tvfh": _tvfh,
    "cbv": _cbv,
    "follower": _follower,
}


def make_policy(name: str, config: Config, world: WorldModel) -> LocalPolicy:
    """Construct the policy registered as ``name``; InputError for an unknown name."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise InputError(f"policy {name!r}: must be one of {', '.join(POLICIES)}") from None
    return factory(config, world)
