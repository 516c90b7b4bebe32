"""Mid-arm corners from the stall lines (tacplan.maps.mid_arm), against the simulator's own
touch points and against constructed lines through a known corner."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.maps.mid_arm import MidArmLocator, MidArmParams
from tacplan.sim.geometry import Scene
from tacplan.sim.tentacle import Tentacle, TentacleParams
from tacplan.types import Pose2, SweepMode, TentacleCommand

DT = 1.0 / 83.0
KIN = TentacleKinematics(DEFAULT.tentacle)
L = DEFAULT.tentacle.arm_length_m


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("yaw_deg", [0.0, 30.0])
def test_a_corner_passed_while_driving_is_found_where_the_arm_touched(side, yaw_deg):
    """The body drives at 0.1 m/s past a wall end that comes inside the reach (two sweeps
    meet it, 1 s apart); every triangulated point is within 1 cm of the simulator's touch
    point."""
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    def world(fx: float, fy: float) -> np.ndarray:  # body frame at the start → world
        return np.array([fx * c - side * fy * s, fx * s + side * fy * c])

    # A thin wall whose end, the corner, is the first thing the sweep meets: it runs from
    # the corner away from the mount and out of the path.
    corner, far = world(0.5, 0.15), world(0.5 + 0.3, 0.15 + 0.4)
    scene = Scene(corner[None, :], far[None, :])
    arm = Tentacle(scene, DEFAULT.tentacle, TentacleParams())
    loc = MidArmLocator(KIN)
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(60), 1.0, 0.0)
    found = []
    for k in range(200):  # 2.4 s, 0.24 m
        x, y = 0.1 * k * DT * c, 0.1 * k * DT * s
        r = arm.step(x, y, yaw, cmd, DT)
        if r.contact != "mid":
            continue
        n = loc.triangulated
        pt = loc.add(k * DT, Pose2(x, y, yaw), r.joint_rad, r.bend_rad)
        if loc.triangulated > n:
            found.append(math.hypot(pt[0] - r.touch_x_m, pt[1] - r.touch_y_m))
    assert len(found) >= 2, found
    assert max(found) < 0.01, max(found)
    assert loc.fallbacks > 0  # the first samples of the first sweep: one view only


def _joint_through(pose: Pose2, corner: tuple[float, float]) -> float:
    mx, my = KIN.mount_world(pose)
    return math.atan2(corner[1] - my, corner[0] - mx) - pose.yaw_rad


@settings(max_examples=60, deadline=None)
@given(st.floats(0.15, 0.33), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi),
       st.floats(0.03, 0.15), st.floats(-0.8, 0.8), st.integers(0, 2**31 - 1))
def test_lines_through_one_corner_meet_there(d, bearing, yaw, speed, omega, seed):
    """Stall lines of a mount driving or turning near one corner: every triangulated point
    is the corner (within a grid cell with 1 mrad encoder noise: depth is least
    certain for a corner straight ahead of a mount driving at it), and points off it only
    come from the fallback, on the newest line."""
    rng = np.random.default_rng(seed)
    x = y = 0.0
    m0 = KIN.mount_world(Pose2(x, y, yaw))
    corner = (m0[0] + d * math.cos(yaw + bearing), m0[1] + d * math.sin(yaw + bearing))
    loc = MidArmLocator(KIN)
    for k in range(60):
        pose = Pose2(x, y, yaw)
        mx, my = KIN.mount_world(pose)
        if math.hypot(corner[0] - mx, corner[1] - my) > L:
            break
        joint = _joint_through(pose, corner) + 1e-3 * rng.standard_normal()
        n = loc.triangulated
        px, py = loc.add(k * DT, pose, joint, 0.4)
        if loc.triangulated > n:
            assert math.hypot(px - corner[0], py - corner[1]) < 0.025  # one grid cell
        else:
            s = 0.9 * L
            th = yaw + joint
            assert (px, py) == pytest.approx((mx + s * math.cos(th), my + s * math.sin(th)))
        x += speed * DT * math.cos(yaw)
        y += speed * DT * math.sin(yaw)
        yaw += omega * DT


def test_two_corners_seen_from_standing_mounts_are_not_intersected():
    """Repeats of one line pass through every point of it: two standing stalls on two
    corners meet, but the meeting point has no support from a third view."""
    loc = MidArmLocator(KIN, MidArmParams(fallback_frac=None))
    a, b = Pose2(0.0, 0.0, 0.0), Pose2(0.05, 0.0, 0.3)
    for k in range(40):
        pose, corner = (a, (0.45, 0.2)) if k < 20 else (b, (0.45, -0.1))
        assert loc.add(k * DT, pose, _joint_through(pose, corner), 0.4) is None
    assert loc.triangulated == 0


def test_lines_leave_the_window_and_bend_signs_do_not_mix():
    p = MidArmParams(fallback_frac=None, window_s=0.2)  # three views make a corner
    corner = (0.45, 0.2)
    poses = [Pose2(0.02 * k, 0.0, 0.0) for k in range(4)]
    loc = MidArmLocator(KIN, p)  # alternate bends: other sides of the arm, two views each
    for k, pose in enumerate(poses):
        assert loc.add(k * DT, pose, _joint_through(pose, corner), 0.4 * (-1) ** k) is None
    loc = MidArmLocator(KIN, p)  # 1 s apart: the older lines are gone
    for k, pose in enumerate(poses):
        assert loc.add(k * 1.0, pose, _joint_through(pose, corner), 0.4) is None
    loc = MidArmLocator(KIN, p)  # the same lines close in time and of one sign: found
    got = [loc.add(k * DT, pose, _joint_through(pose, corner), 0.4)
           for k, pose in enumerate(poses)]
    assert got[-1] == pytest.approx(corner, abs=1e-6)


@pytest.mark.parametrize("field, value", [("window_s", -1.0), ("tol_m", math.nan),
                                          ("min_support", 1), ("fallback_frac", 0.0),
                                          ("fallback_frac", 1.5)])
def test_bad_params_are_named(field, value):
    with pytest.raises(InputError, match=field):
        MidArmParams(**{field: value})
