"""The tentacle: free sweep, stall, contact consistency with the world model's kinematics."""

import itertools
import math

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.sim.course import load_course
from tacplan.sim.geometry import Scene
from tacplan.sim.tentacle import Tentacle, TentacleParams
from tacplan.types import SweepMode, TentacleCommand

DT = 1.0 / 83.0
KIN = TentacleKinematics(DEFAULT.tentacle)


def _wall_scene(x_wall: float) -> Scene:
    return Scene(np.array([[x_wall, -5.0]]), np.array([[x_wall, 5.0]]))


def test_free_sweep_follows_the_command():
    t = Tentacle(_wall_scene(50.0), DEFAULT.tentacle, TentacleParams())
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(60), 1.0, 0.0)
    joints = [t.step(0.0, 0.0, 0.0, cmd, DT).joint_rad for _ in range(166)]
    assert max(joints) == pytest.approx(math.radians(60), abs=0.01)
    assert min(joints) == pytest.approx(-math.radians(60), abs=0.01)
    r = t.step(0.0, 0.0, 0.0, TentacleCommand(SweepMode.HOLD, centre_rad=0.3), DT)
    assert r.force_n == 0 and r.contact == "none"


def test_tip_contact_stalls_and_loads_the_fsr():
    # A wall along y = 0.25 m, left of the body: the arm (mount (0.22, 0), length 0.35)
    # reaches it with its tip at φ = asin(0.25 / 0.35) ≈ 45.6°.
    sc = Scene(np.array([[-5.0, 0.25]]), np.array([[5.0, 0.25]]))
    t = Tentacle(sc, DEFAULT.tentacle, TentacleParams())
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(60), 1.0, 0.0)
    readings = [t.step(0.0, 0.0, 0.0, cmd, DT) for _ in range(166)]
    loaded = [r for r in readings if r.force_n > 0.5]
    stall = math.asin(0.25 / 0.35)
    # The free arm never passes the stall angle; the right half of the sweep is free.
    assert max(r.joint_rad for r in readings if r.contact == "none") <= stall + 1e-9
    assert min(r.joint_rad for r in readings) == pytest.approx(-math.radians(60), abs=0.01)
    assert loaded
    for r in loaded:
        assert r.contact == "tip"
        _, ty = KIN.tip_robot(r.joint_rad, r.bend_rad)
        assert float(ty) == pytest.approx(0.25, abs=1e-6)
        assert stall - 1e-9 <= r.joint_rad <= stall + math.radians(12) + 1e-9
        assert r.bend_rad <= 0  # the arm lags the (CCW) sweep
    expected_n = 60.0 * (math.radians(60) - stall)
    assert max(r.force_n for r in loaded) == pytest.approx(expected_n, rel=0.05)
    # Force rises with overtravel while the motor target keeps going.
    f = [r.force_n for r in loaded]
    k = int(np.argmax(f))
    assert all(a <= b + 1e-9 for a, b in itertools.pairwise(f[:k + 1]))


def test_arm_pushed_out_of_an_obstacle_that_reaches_it():
    # A wall 0.5 m ahead: the straight-ahead arm (reaching 0.57 m) would be inside it; it is
    # pushed to the edge of the blocked interval |φ| < acos(0.28 / 0.35).
    sc = Scene(np.array([[0.5, -5.0]]), np.array([[0.5, 5.0]]))
    t = Tentacle(sc, DEFAULT.tentacle, TentacleParams())
    r = t.step(0.0, 0.0, 0.0, TentacleCommand(SweepMode.HOLD, centre_rad=0.0), DT)
    assert abs(r.joint_rad) >= math.acos(0.28 / 0.35) - math.radians(12) - 1e-9  # + creep
    assert r.contact == "tip" and r.force_n > 0
    rx, _ = KIN.tip_robot(r.joint_rad, r.bend_rad)
    assert float(rx) == pytest.approx(0.5, abs=1e-6)


def test_mid_arm_corner_contact_bends_with_little_force():
    # A short wall whose end (a corner) sits 0.2 m from the mount, left of the arm.
    sc = Scene(np.array([[0.42 + 0.1, 0.15]]), np.array([[0.42 + 0.1, 1.0]]))
    t = Tentacle(sc, DEFAULT.tentacle, TentacleParams())
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(60), 1.0, 0.0)
    readings = [t.step(0.0, 0.0, 0.0, cmd, DT) for _ in range(83)]
    mids = [r for r in readings if r.contact == "mid"]
    assert mids
    assert all(r.force_n <= TentacleParams().mid_force_max_n for r in mids)
    assert max(abs(r.bend_rad) for r in mids) > 0.1


def test_a_mid_arm_corner_lies_on_the_straight_arm_at_the_stall_angle():
    """What the explore stack's mid-arm marks rely on: the joint stalls where the straight
    arm first meets the corner, so the touched point lies on the straight arm at the
    encoder's angle (within 1 mm), inside the reach -- while the bent arc wraps past it.
    Random boxes with a corner inside the reach, swept for 2 s from a body at the origin."""
    from tacplan.sim.geometry import box_polygon, polygon_edges
    rng = np.random.default_rng(11)
    L = DEFAULT.tentacle.arm_length_m
    mx, my = DEFAULT.tentacle.mount_x_m, DEFAULT.tentacle.mount_y_m
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(60), 1.0, 0.0)
    mids = off_arc = 0
    for _ in range(40):
        d, b = rng.uniform(0.12, 0.95 * L), rng.uniform(-1.0, 1.0)
        cx, cy = mx + d * math.cos(b), my + d * math.sin(b)  # the corner
        yaw = b + rng.uniform(-0.6, 0.6)  # the box lies beyond its corner
        poly = box_polygon(0.0, 0.0, 0.3, 0.3, yaw)
        k = int(np.argmin(poly @ np.array([math.cos(b), math.sin(b)])))
        poly = poly - poly[k] + np.array([cx, cy])
        if Scene(*polygon_edges(poly)).distance(mx, my) < 0.1:
            continue
        t = Tentacle(Scene(*polygon_edges(poly)), DEFAULT.tentacle, TentacleParams())
        for _ in range(166):
            r = t.step(0.0, 0.0, 0.0, cmd, DT)
            if r.contact != "mid":
                continue
            mids += 1
            u = np.array([math.cos(r.joint_rad), math.sin(r.joint_rad)])
            rel = np.array([r.touch_x_m - mx, r.touch_y_m - my])
            along = float(rel @ u)
            assert abs(float(rel[0] * u[1] - rel[1] * u[0])) < 1e-3  # on the straight arm
            assert 0.0 < along <= L + 1e-9
            ax, ay = KIN.arm_points_robot(r.joint_rad, r.bend_rad, np.array([along]))
            off_arc += math.hypot(float(ax[0]) - r.touch_x_m, float(ay[0]) - r.touch_y_m) > 0.01
    assert mids > 50
    assert off_arc > mids // 2  # the bent arc at the same length is not where it touched


def test_stowed_arm_never_touches():
    t = Tentacle(_wall_scene(0.3), DEFAULT.tentacle, TentacleParams())
    for _ in range(100):
        r = t.step(0.0, 0.0, 0.0, TentacleCommand(SweepMode.STOW), DT)
        assert r.force_n == 0 and r.bend_rad == 0
    assert r.joint_rad == pytest.approx(0.0)


@pytest.mark.parametrize("course", ["cluttered-room", "figure8-ramps"])
def test_contacts_lie_on_the_true_geometry(course):
    """Across random poses near walls, a loaded FSR means the world model's arc-model tip
    (from the noise-free joint and bend) is on the true geometry within 3 mm."""
    c = load_course(course)
    sc = c.scene
    rng = np.random.default_rng(5)
    x0, y0, x1, y1 = c.bounds
    loaded = 0
    for _ in range(60):
        while True:
            x, y = rng.uniform(x0 + 0.2, x1 - 0.2), rng.uniform(y0 + 0.2, y1 - 0.2)
            yaw = rng.uniform(-math.pi, math.pi)
            if sc.distance(x, y) < 0.6 and not sc.inside_solid([[x, y]])[0] and \
                    not sc.box_collides(x, y, yaw, 0.225, 0.14):
                break
        t = Tentacle(sc, DEFAULT.tentacle, TentacleParams())
        cmd = TentacleCommand(SweepMode.SWEEP, math.radians(rng.uniform(30, 90)),
                              rng.uniform(0.5, 2.0), rng.uniform(-0.5, 0.5))
        w = rng.uniform(-0.4, 0.4)
        for k in range(100):
            # The body creeps forward and turns, pushing geometry into the arm's reach.
            px, py = x + 0.002 * k * math.cos(yaw), y + 0.002 * k * math.sin(yaw)
            if sc.box_collides(px, py, yaw + w * k * DT, 0.225, 0.14):
                break
            r = t.step(px, py, yaw + w * k * DT, cmd, DT)
            assert abs(r.joint_rad) <= TentacleParams().joint_limit_rad + 1e-12
            if r.force_n > 0.5:
                loaded += 1
                c_, s_ = math.cos(yaw + w * k * DT), math.sin(yaw + w * k * DT)
                rx, ry = KIN.tip_robot(r.joint_rad, r.bend_rad)
                wx = px + c_ * float(rx) - s_ * float(ry)
                wy = py + s_ * float(rx) + c_ * float(ry)
                assert sc.distance(wx, wy) < 3e-3
                assert math.hypot(wx - r.touch_x_m, wy - r.touch_y_m) < 3e-3
    assert loaded > 50


def test_params_from_dict_validates():
    p = TentacleParams.from_dict({"creep_ratio": 0.2, "joint_rate_max_radps": 10})
    assert p.creep_ratio == 0.2 and p.joint_rate_max_radps == 10.0
    with pytest.raises(InputError, match=r"\[sim.tentacle\].creep: unknown key"):
        TentacleParams.from_dict({"creep": 1})
    with pytest.raises(InputError, match=r"\[sim.tentacle\].creep_ratio = 0.9: must be in"):
        TentacleParams.from_dict({"creep_ratio": 0.9})
    with pytest.raises(InputError, match="must be finite"):
        TentacleParams.from_dict({"creep_ratio": float("nan")})
    with pytest.raises(InputError, match="must be a number"):
        TentacleParams.from_dict({"creep_ratio": "x"})


@pytest.mark.parametrize("r_post", [0.02, 0.05, 0.12])
def test_the_joint_never_reads_past_its_stop_and_a_held_tip_stays_on_the_surface(r_post):
    """A post beside the front, the arm caught behind it (between the post and the -100°
    stop) while the body drives on: the post pushes the straight arm past the stop. The
    encoder holds at the stop, the bend takes the rest, and every loaded tip reading's arc
    tip (the world model's kinematics) lies on the post within 3 mm; driving on far enough,
    the arm comes free."""
    cfg, p = DEFAULT.tentacle, TentacleParams()
    a = math.radians(-80.0)
    d = 0.33 + r_post  # the rim 2 cm inside the 0.35 m reach
    c = (cfg.mount_x_m + d * math.cos(a), cfg.mount_y_m + d * math.sin(a))
    t = Tentacle(Scene(np.zeros((0, 2)), np.zeros((0, 2)), np.array([c]),
                       np.array([r_post])), cfg, p)
    t.joint = t.target = math.radians(-99.0)
    sweep = TentacleCommand(SweepMode.SWEEP, math.radians(90), 1.0, 0.0)
    past = held = loaded = 0
    for k in range(int(6.0 / DT)):
        x = 0.05 * k * DT  # forward: the post moves back, toward and past the stop
        r = t.step(x, 0.0, 0.0, sweep, DT)
        assert abs(r.joint_rad) <= p.joint_limit_rad + 1e-12
        assert abs(r.bend_rad) <= p.bend_max_rad + 1e-12
        past += t.joint < -p.joint_limit_rad - 1e-9  # the straight arm is past the stop
        if r.contact != "none" and r.joint_rad == -p.joint_limit_rad:
            held += 1
            assert r.bend_rad < 0  # bent on, backward
        if r.force_n > 0.5:
            loaded += 1
            rx, ry = KIN.tip_robot(r.joint_rad, r.bend_rad)
            dist = math.hypot(x + float(rx) - c[0], float(ry) - c[1]) - r_post
            assert abs(dist) < 3e-3
            assert math.hypot(x + float(rx) - r.touch_x_m, float(ry) - r.touch_y_m) < 3e-3
    assert past > 10 and held > 10 and loaded > 10
    assert r.contact == "none"  # the post has left the reach
