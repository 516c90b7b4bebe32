"""Tentacle kinematics: joint angle, bend and robot pose → the tip and the contact.

The joint sits at ``(mount_x_m, mount_y_m)`` in the robot frame and yaws the arm by the
encoder angle φ (``joint_rad``, 0 = body forward, CCW positive). The arm has length ``L``.
Bend models (the CNT yarn reports the arm's total bend angle β, ``bend_rad``):

- ``rigid``: the arm is straight; the tip is at ``mount + L·(cos φ, sin φ)``.
- ``arc``: constant curvature; in the arm frame the tip is at
  ``(L·sin β / β, L·(1 − cos β) / β)`` (→ ``(L, 0)`` as β → 0), rotated by φ.

The contact point is the tip (the FSR is at the tip); its bearing is measured in the robot
frame from the body centre. :meth:`TentacleKinematics.arm_points_robot` gives points along
the bent arm at arc lengths ``s`` from the mount (the sub-arc of length ``s`` has bend
``β·s/L`` under ``arc``; ``(s, 0)`` in the arm frame under ``rigid``), so ``s = L`` is the
tip: the arm's *contact arc* (paper §4.3, "the CNT flexure localizes contact arcs along the
arm"), used by the world model's memory deposit.
"""

from __future__ import annotations

import math

import numpy as np

from tacplan.config import TentacleConfig
from tacplan.types import Contact, Pose2, TactileSample


def arc_tip(arm_length_m, bend_rad) -> tuple[np.ndarray, np.ndarray]:
    """Tip position in the arm frame for a constant-curvature arm (vectorised)."""
    b = np.asarray(bend_rad, dtype=np.float64)
    small = np.abs(b) < 1e-6
    bs = np.where(small, 1.0, b)
    # Series near 0: sin b / b ≈ 1 − b²/6, (1 − cos b)/b ≈ b/2 − b³/24.
    x = np.where(small, 1.0 - b * b / 6.0, np.sin(bs) / bs)
    y = np.where(small, b / 2.0 - b**3 / 24.0, (1.0 - np.cos(bs)) / bs)
    return arm_length_m * x, arm_length_m * y


class TentacleKinematics:
    """Forward kinematics of the tentacle from config (mount, length, bend model)."""

    def __init__(self, cfg: TentacleConfig) -> None:
        self.cfg = cfg

    def tip_robot(self, joint_rad, bend_rad=0.0) -> tuple[np.ndarray, np.ndarray]:
        """Tip position(s) in the robot frame (m)."""
        if self.cfg.bend_model == "rigid":
            ax = np.full(np.shape(joint_rad), self.cfg.arm_length_m) if np.ndim(joint_rad) \
                else self.cfg.arm_length_m
            ay = np.zeros_like(ax) if np.ndim(joint_rad) else 0.0
        else:
            ax, ay = arc_tip(self.cfg.arm_length_m, bend_rad)
        c, s = np.cos(joint_rad), np.sin(joint_rad)
        return (self.cfg.mount_x_m + c * ax - s * ay, self.cfg.mount_y_m + s * ax + c * ay)

    def arm_points_robot(self, joint_rad: float, bend_rad: float, s_m: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """Points of the arm at arc lengths ``s_m`` (m, from the mount, 0 … L) in the robot
        frame (m), for joint angle φ and total bend β (``s = L`` gives :meth:`tip_robot`)."""
        s = np.asarray(s_m, dtype=np.float64)
        k = bend_rad / self.cfg.arm_length_m  # curvature (1/m)
        if self.cfg.bend_model == "rigid" or k == 0.0:
            ax, ay = s, np.zeros_like(s)
        elif abs(bend_rad) < 1e-6:  # series, as arc_tip: sin(ks)/k ≈ s − k²s³/6 …
            ax, ay = s - k * k * s**3 / 6.0, k * s * s / 2.0 - k**3 * s**4 / 24.0
        else:
            ks = k * s
            ax, ay = np.sin(ks) / k, (1.0 - np.cos(ks)) / k
        c, sn = math.cos(joint_rad), math.sin(joint_rad)
        return (self.cfg.mount_x_m + c * ax - sn * ay, self.cfg.mount_y_m + sn * ax + c * ay)

    def mount_world(self, pose: Pose2) -> tuple[float, float]:
        """The joint's position in the world frame."""
        return pose.to_world(self.cfg.mount_x_m, self.cfg.mount_y_m)

    def tip_robot_scalar(self, joint_rad: float, bend_rad: float = 0.0) -> tuple[float, float]:
        """Tip position in the robot frame for one reading (math only, no numpy)."""
        L = self.cfg.arm_length_m
        if self.cfg.bend_model == "rigid":
            ax, ay = L, 0.0
        elif abs(bend_rad) < 1e-6:
            b = bend_rad
            ax, ay = L * (1.0 - b * b / 6.0), L * (b / 2.0 - b**3 / 24.0)
        else:
            ax = L * math.sin(bend_rad) / bend_rad
            ay = L * (1.0 - math.cos(bend_rad)) / bend_rad
        c, s = math.cos(joint_rad), math.sin(joint_rad)
        return self.cfg.mount_x_m + c * ax - s * ay, self.cfg.mount_y_m + s * ax + c * ay

    def tip_world(self, pose: Pose2, joint_rad: float, bend_rad: float = 0.0
                  ) -> tuple[float, float]:
        """Tip position in the world frame (m)."""
        return pose.to_world(*self.tip_robot_scalar(joint_rad, bend_rad))

    def contact(self, sample: TactileSample, pose: Pose2) -> Contact:
        """The contact a sample in contact describes, at robot pose ``pose`` (world frame)."""
        rx, ry = self.tip_robot_scalar(sample.joint_rad, sample.bend_rad)
        wx, wy = pose.to_world(rx, ry)
        return Contact(t_s=sample.t_s, x_m=wx, y_m=wy, rx_m=rx, ry_m=ry,
                       bearing_rad=math.atan2(ry, rx), force_n=sample.fsr_n,
                       bend_rad=sample.bend_rad, joint_rad=sample.joint_rad)
