"""Tentacle forward kinematics against closed-form geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.maps.kinematics import TentacleKinematics, arc_tip
from tacplan.types import Pose2, TactileSample

L = 0.35
MX, MY = 0.22, 0.0


def _kin(model: str = "arc", **tentacle) -> TentacleKinematics:
    base = {"mount_x_m": MX, "mount_y_m": MY, "arm_length_m": L, "bend_model": model}
    base.update(tentacle)
    return TentacleKinematics(DEFAULT.replace("tentacle", **base).tentacle)


@pytest.mark.parametrize("model", ["arc", "rigid"])
@pytest.mark.parametrize(("joint", "tip"), [
    (0.0, (MX + L, 0.0)),
    (math.pi / 2, (MX, L)),
    (-math.pi / 2, (MX, -L)),
    (math.pi, (MX - L, 0.0)),
    (math.pi / 4, (MX + L / math.sqrt(2), L / math.sqrt(2))),
])
def test_straight_arm(model, joint, tip):
    x, y = _kin(model).tip_robot(joint, 0.0)
    assert float(x) == pytest.approx(tip[0], abs=1e-12)
    assert float(y) == pytest.approx(tip[1], abs=1e-12)


@pytest.mark.parametrize(("bend", "arm_tip"), [
    (math.pi / 2, (L * 2 / math.pi, L * 2 / math.pi)),
    (-math.pi / 2, (L * 2 / math.pi, -L * 2 / math.pi)),
    (math.pi, (0.0, L * 2 / math.pi)),   # a half circle of diameter 2L/pi
    (2 * math.pi, (0.0, 0.0)),           # a full circle: back at the joint
    (math.pi / 3, (L * (math.sqrt(3) / 2) / (math.pi / 3), L * 0.5 / (math.pi / 3))),
])
def test_arc_tip_known_bends(bend, arm_tip):
    x, y = arc_tip(L, bend)
    assert float(x) == pytest.approx(arm_tip[0], abs=1e-12)
    assert float(y) == pytest.approx(arm_tip[1], abs=1e-12)
    # the chord of a constant-curvature arc of length L and angle b is 2 (L/b) sin(b/2)
    assert math.hypot(float(x), float(y)) == pytest.approx(
        abs(2 * L / bend * math.sin(bend / 2)), abs=1e-12)


@pytest.mark.parametrize("bend", [0.0, 1e-9, -3e-7, 9.9e-7, 1.01e-6, 1e-4, -2e-3])
def test_arc_tip_small_bends_are_continuous(bend):
    x, y = arc_tip(L, bend)
    # exact formulas in extended form: sin b / b and (1 − cos b)/b = 2 sin²(b/2)/b
    ex = L if bend == 0 else L * math.sin(bend) / bend
    ey = 0.0 if bend == 0 else L * 2 * math.sin(bend / 2) ** 2 / bend
    assert float(x) == pytest.approx(ex, abs=1e-15)
    # (1 − cos b)/b loses digits to cancellation just above the series cut-off (b ~ 1e-6):
    # ~5e-12 m absolute, irrelevant at any grid resolution; 1e-10 m (0.1 nm) is the bound.
    assert float(y) == pytest.approx(ey, abs=1e-10)


def test_arc_tip_vectorised():
    bends = np.array([0.0, 0.5, -1.0, math.pi / 2, 1e-8])
    x, y = arc_tip(L, bends)
    for b, xi, yi in zip(bends, x, y, strict=True):
        xs, ys = arc_tip(L, float(b))
        assert xi == pytest.approx(float(xs), abs=1e-15)
        assert yi == pytest.approx(float(ys), abs=1e-15)


def test_arc_bend_rotated_by_joint():
    kin = _kin("arc", mount_x_m=0.1, mount_y_m=-0.05)
    a = 2 * L / math.pi
    # joint pi/2 rotates the arm-frame tip (a, a) to (-a, a)
    x, y = kin.tip_robot(math.pi / 2, math.pi / 2)
    assert (float(x), float(y)) == pytest.approx((0.1 - a, -0.05 + a), abs=1e-12)
    # joint -pi/4 rotates (a, a) onto the +x axis at distance a·sqrt(2)
    x, y = kin.tip_robot(-math.pi / 4, math.pi / 2)
    assert (float(x), float(y)) == pytest.approx((0.1 + a * math.sqrt(2), -0.05), abs=1e-12)


def test_rigid_ignores_bend():
    rigid, arc = _kin("rigid"), _kin("arc")
    for joint, bend in [(0.3, 0.8), (-1.2, -0.4), (2.0, math.pi / 2)]:
        x, y = rigid.tip_robot(joint, bend)
        assert (float(x), float(y)) == pytest.approx(
            (MX + L * math.cos(joint), L * math.sin(joint)), abs=1e-12)
        xa, ya = arc.tip_robot(joint, bend)
        assert math.hypot(float(xa) - MX, float(ya)) < L - 1e-3  # a bent arm is shorter
    x, y = rigid.tip_robot(np.array([0.0, math.pi / 2]), 1.0)
    np.testing.assert_allclose(x, [MX + L, MX], atol=1e-12)
    np.testing.assert_allclose(y, [0.0, L], atol=1e-12)


@pytest.mark.parametrize("model", ["arc", "rigid"])
def test_world_frame_and_contact(model):
    kin = _kin(model, mount_x_m=0.2, mount_y_m=0.03)
    pose = Pose2(1.5, -2.0, math.radians(120.0))
    joint, bend = 0.4, 0.9
    if model == "arc":
        ax, ay = L * math.sin(bend) / bend, L * (1 - math.cos(bend)) / bend
    else:
        ax, ay = L, 0.0
    rx = 0.2 + math.cos(joint) * ax - math.sin(joint) * ay
    ry = 0.03 + math.sin(joint) * ax + math.cos(joint) * ay
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    wx, wy = 1.5 + c * rx - s * ry, -2.0 + s * rx + c * ry
    got = kin.tip_robot(joint, bend)
    assert (float(got[0]), float(got[1])) == pytest.approx((rx, ry), abs=1e-12)
    assert kin.tip_world(pose, joint, bend) == pytest.approx((wx, wy), abs=1e-12)
    assert kin.mount_world(pose) == pytest.approx(
        (1.5 + c * 0.2 - s * 0.03, -2.0 + s * 0.2 + c * 0.03), abs=1e-12)
    smp = TactileSample(t_s=3.25, seq=7, fsr_n=4.5, bend_rad=bend, joint_rad=joint)
    con = kin.contact(smp, pose)
    assert (con.x_m, con.y_m) == pytest.approx((wx, wy), abs=1e-12)
    assert (con.rx_m, con.ry_m) == pytest.approx((rx, ry), abs=1e-12)
    # bearing in the robot frame from the body centre (not from the joint)
    assert con.bearing_rad == pytest.approx(math.atan2(ry, rx), abs=1e-12)
    assert (con.t_s, con.force_n, con.bend_rad, con.joint_rad) == (3.25, 4.5, bend, joint)
    # the bearing is the same whatever the body pose
    con2 = kin.contact(smp, Pose2(-7.0, 3.0, -2.0))
    assert con2.bearing_rad == pytest.approx(con.bearing_rad, abs=1e-12)


def test_contact_bearing_known_cases():
    kin = _kin("rigid")
    pose = Pose2(0.0, 0.0, 0.0)
    # arm straight ahead: bearing 0; arm at +90 deg: tip (0.22, 0.35) -> atan2(0.35, 0.22)
    for joint, bearing in [(0.0, 0.0), (math.pi / 2, math.atan2(L, MX)),
                           (-math.pi / 2, -math.atan2(L, MX)), (math.pi, math.pi)]:
        con = kin.contact(TactileSample(0.0, 0, 5.0, 0.0, joint), pose)
        assert math.cos(con.bearing_rad - bearing) == pytest.approx(1.0, abs=1e-12)
