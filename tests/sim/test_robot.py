"""SimRobot: clocking, limits, collisions, odometry drift, determinism, lighting
invariance, and the reference follower completing the figure-8."""

import math

import numpy as np
import pytest

from tacplan.config import DEFAULT, loads_config
from tacplan.errors import ConfigError, InputError
from tacplan.sim.course import figure8_course, load_course
from tacplan.sim.robot import OdometryParams, SimParams, SimRobot
from tacplan.sim.route import PurePursuit, RouteTracker
from tacplan.types import Command, Pose2, Robot, SweepMode, TentacleCommand


def _robot(course="figure8", seed=0, params=None, **kw):
    c = load_course(course) if isinstance(course, str) else course
    return SimRobot(c, params or SimParams(), np.random.default_rng(seed), DEFAULT, **kw)


def test_conforms_to_the_protocol_and_clocks_one_period_per_read():
    r = _robot()
    assert isinstance(r, SimRobot)
    robot: Robot = r
    for k in range(1, 84):
        samples = robot.read_samples()
        assert len(samples) == 1 and samples[0].seq == k
        assert samples[0].t_s == pytest.approx(k / 83.0)
    assert robot.state().t_s == pytest.approx(1.0)
    assert r.sim_time_s == pytest.approx(1.0)
    robot.close()
    robot.close()


def test_limits_and_acceleration():
    r = _robot(start=Pose2(2.4, 1.2, math.radians(36)))
    r.send(Command(5.0, 0.0, TentacleCommand(SweepMode.STOW)))
    r.read_samples()
    assert r.state().v_mps <= DEFAULT.robot.accel_max_mps2 / 83 * 1.1
    for _ in range(60):
        r.read_samples()
    assert r.state().v_mps <= DEFAULT.robot.v_max_mps * 1.05
    r.send(Command(float("nan"), 1.0))
    r.read_samples()
    assert r.state().v_mps < DEFAULT.robot.v_max_mps  # decelerating toward the stop
    r.send(Command(0.1, 0.0, TentacleCommand(SweepMode.SWEEP, float("inf"), 1.0)))
    for _ in range(10):
        s = r.read_samples()[0]
    assert math.isfinite(s.joint_rad) and math.isfinite(r.state().joint_rad)


def test_driving_into_a_wall_never_penetrates_and_counts_one_collision():
    c = figure8_course()
    r = _robot(c, start=Pose2(0.6, 0.6, math.pi))  # facing the west wall, 0.6 m away
    r.send(Command(0.3, 0.0, TentacleCommand(SweepMode.HOLD)))
    contacts = 0
    for _ in range(83 * 8):
        r.read_samples()
        p = r.true_pose
        assert not c.scene.box_collides(p.x_m, p.y_m, p.yaw_rad, 0.225, 0.14)
        assert p.x_m - 0.225 >= -1e-9
        contacts += r.state().body_contact
    assert r.body_collisions == 1
    assert contacts > 83 * 4
    assert r.true_pose.x_m == pytest.approx(0.225, abs=0.01)
    # Odometry believes the legs: it ran on into the wall.
    assert r.odom_pose.x_m < -0.5
    # Back off and drive in again: a second collision episode.
    r.send(Command(-0.3, 0.0))
    for _ in range(83):
        r.read_samples()
    assert not r.state().body_contact
    r.send(Command(0.3, 0.0))
    for _ in range(83 * 3):
        r.read_samples()
    assert r.body_collisions == 2


def test_blocked_body_can_still_turn_away():
    c = figure8_course()
    r = _robot(c, start=Pose2(0.6, 0.6, math.pi))
    r.send(Command(0.3, 0.6))
    for _ in range(83 * 10):
        r.read_samples()
        p = r.true_pose
        assert not c.scene.box_collides(p.x_m, p.y_m, p.yaw_rad, 0.225, 0.14)
    assert r.body_collisions >= 1


def test_perfect_odometry_on_flat_ground_equals_truth():
    params = SimParams(odometry=OdometryParams.perfect())
    r = _robot(params=params)
    pp = PurePursuit(r.course, r.true_pose)
    for _ in range(83 * 20):
        r.send(pp.command(r.true_pose))
        r.read_samples()
    s = r.state()
    assert math.hypot(s.odom.x_m - s.true_pose.x_m, s.odom.y_m - s.true_pose.y_m) < 1e-9
    assert s.odom.yaw_rad == pytest.approx(s.true_pose.yaw_rad, abs=1e-9)


def test_odometry_errors_come_from_the_config_section():
    assert SimParams.from_config(DEFAULT) == SimParams()  # default.toml = the defaults
    zero = DEFAULT.replace("sim_odometry", scale_error=0.0, yaw_scale_error=0.0,
                           yaw_bias_rad_per_m=0.0, distance_noise_frac=0.0,
                           yaw_noise_rad_per_sqrt_m=0.0)
    assert SimParams.from_config(zero).odometry == OdometryParams.perfect()
    with pytest.raises(ConfigError, match=r"\[sim_odometry\]\.scale_error"):
        loads_config("[sim_odometry]\nscale_error = 1.5\n", "drift.toml")


def test_odometry_drifts_from_truth_and_grows_with_distance():
    r = _robot()
    pp = PurePursuit(r.course, r.true_pose)
    errs = []
    for k in range(83 * 60):
        r.send(pp.command(r.true_pose))
        r.read_samples()
        if k % 830 == 829:
            s = r.state()
            errs.append(math.hypot(s.odom.x_m - s.true_pose.x_m,
                                   s.odom.y_m - s.true_pose.y_m))
    assert errs[0] > 1e-3
    assert errs[-1] > errs[0]
    assert errs[-1] < 0.1 * r.distance_m  # drift, not divergence


def _scripted(lighting, seed=11, lux=None, course="cluttered-room", ticks=83 * 15):
    r = _robot(course, seed=seed, lighting=lighting, lux=lux)
    rng = np.random.default_rng(99)
    cmds = [Command(float(rng.uniform(0.0, 0.3)), float(rng.uniform(-1.0, 1.0)))
            for _ in range(ticks // 40 + 1)]
    out = []
    for k in range(ticks):
        r.send(cmds[k // 40])
        s = r.read_samples()[0]
        if lighting != "dark":
            r.camera()  # using the camera must not perturb anything tactile
        st = r.state()
        out.append((s.fsr_n, s.bend_rad, s.joint_rad, st.odom, st.true_pose))
    return out, r


def test_same_seed_same_trajectory():
    a, ra = _scripted("indoor")
    b, rb = _scripted("indoor")
    assert a == b
    assert ra.body_collisions == rb.body_collisions
    c, _ = _scripted("indoor", seed=12)
    assert a != c


def test_tactile_streams_identical_across_lighting_tiers():
    indoor, ri = _scripted("indoor")
    outdoor, ro = _scripted("outdoor")
    dark, rd = _scripted("dark")
    assert indoor == outdoor == dark
    assert any(x[0] > 0.5 for x in indoor)  # the script did touch things
    assert ri.lux != ro.lux != rd.lux
    # ... while the camera does see the difference.
    assert len(ri.camera()) > len(rd.camera()) or len(rd.camera()) == 0


def test_start_pose_colliding_is_an_input_error():
    with pytest.raises(InputError, match=r"\[start\].*collides"):
        _robot(start=Pose2(0.1, 0.6, 0.0))


def test_sim_params_from_dict():
    p = SimParams.from_dict({"sensor_hz": 100, "tentacle": {"creep_ratio": 0.1},
                             "odometry": {"scale_error": 0.0}, "camera": {"rays": 10}})
    assert p.sensor_hz == 100.0 and p.tentacle.creep_ratio == 0.1
    assert p.odometry.scale_error == 0.0 and p.camera.rays == 10
    assert SimParams.from_dict({}) == SimParams()
    assert SimParams.from_dict(p.to_dict()) == p
    with pytest.raises(InputError, match=r"\[sim\].tick: unknown key"):
        SimParams.from_dict({"tick": 1})
    with pytest.raises(InputError, match=r"\[sim.odometry\].scale_error = 2.0"):
        SimParams.from_dict({"odometry": {"scale_error": 2}})
    with pytest.raises(InputError, match=r"\[sim\].sensor_hz = 0.0: must be > 0"):
        SimParams.from_dict({"sensor_hz": 0})


def test_terrain_slows_the_robot():
    flat = _robot(figure8_course(), start=Pose2(2.4, 1.2, 0.0), seed=1)
    ramps = _robot(figure8_course(ramps=True), start=Pose2(2.4, 1.2, 0.0), seed=1)
    for r in (flat, ramps):
        r.send(Command(0.2, 0.0, TentacleCommand(SweepMode.STOW)))
        for _ in range(83 * 3):
            r.read_samples()
    assert ramps.terrain.kind.value == "crossing_ramps"
    assert ramps.true_pose.x_m - 2.4 < 0.8 * (flat.true_pose.x_m - 2.4)


@pytest.mark.parametrize("course, reps", [("figure8", 2), ("figure8-ramps", 1),
                                          ("dogleg", 1), ("cluttered-room", 1)])
def test_reference_follower_completes_the_course(course, reps):
    r = _robot(course, seed=3, lighting="dark")
    pp = PurePursuit(r.course, r.true_pose)
    tr = RouteTracker(r.course, r.true_pose.x_m, r.true_pose.y_m)
    limit = r.course.time_limit_s * reps
    while r.sim_time_s < limit and tr.repetitions < reps:
        r.send(pp.command(r.true_pose))
        r.read_samples()
        p = r.true_pose
        tr.update(p.x_m, p.y_m)
    assert tr.repetitions == reps
    assert r.body_collisions == 0
    assert not tr.left_course
    assert tr.progress_m == pytest.approx(reps * r.course.route.length_m, rel=0.1) or \
        not r.course.route.closed
