"""CB-V: its camera grid (carving and hits), d_free against the world model's rule, the
adapter from the simulator's camera frame, and that only the camera — never touch — moves it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.local import CameraDetections, PolicyInput, make_policy
from tacplan.local.cbv import CBVPolicy
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2

GEOM = GridGeometry(0.025, -2.0, -2.0, 160, 160)
CAM_X = 0.2


def cbv(world=None) -> CBVPolicy:
    pol = make_policy("cbv", DEFAULT, world or WorldModel(DEFAULT, GEOM))
    assert isinstance(pol, CBVPolicy)
    return pol


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), x=st.floats(-2.5, 2.5), y=st.floats(-2.5, 2.5),
       yaw=st.floats(-4, 4))
def test_d_free_is_the_world_models_rule(seed, x, y, yaw):
    rng = np.random.default_rng(seed)
    world = WorldModel(DEFAULT, GEOM)
    world.occupancy.logodds[...] = rng.choice([-4.0, -0.3, 0.0, 0.3, 3.0], GEOM.shape,
                                              p=[0.6, 0.1, 0.2, 0.05, 0.05])
    pol = cbv(world)
    pol.occupancy.logodds[...] = world.occupancy.logodds
    pose = Pose2(x, y, yaw)
    np.testing.assert_array_equal(pol.d_free(pose), world.evaluate_rays(pose).d_free_m)


def test_integrate_carves_free_and_marks_the_hit():
    pol = cbv()
    pose = Pose2(0.0071, 0.0033, 0.0)
    frame = CameraDetections(0.0, np.array([0.0]), np.array([1.0]), CAM_X)
    for _ in range(2):  # two frames: l = −0.8 < logit(0.35) on the way
        pol.integrate(pose, frame)
    st_ = pol.occupancy.state()
    g = pol.geometry

    def state_at(x, y):
        return st_.flat[g.cell_of(x, y)]

    for x in np.arange(CAM_X + 0.03, CAM_X + 0.95, 0.05):
        assert state_at(x, pose.y_m) == FREE
    assert state_at(CAM_X + 1.0 + pose.x_m, pose.y_m) == OCCUPIED
    assert state_at(CAM_X + 1.2, pose.y_m) == UNKNOWN
    assert state_at(0.5, 0.3) == UNKNOWN  # off the camera ray: no evidence


def test_detections_beyond_max_range_are_ignored():
    pol = cbv()
    far = DEFAULT.cbv.max_range_m + 0.1
    pol.integrate(Pose2(-1.9, 0.0, 0.0), CameraDetections(0.0, [0.0, 0.1, math.nan],
                                                          [far, math.inf, 1.0], CAM_X))
    assert np.all(pol.occupancy.logodds == 0.0)


def test_adapter_from_the_simulators_camera_frame():
    camera = pytest.importorskip("tacplan.sim.camera")
    frame = camera.CameraFrame(1.25, 300.0, np.array([-0.2, 0.3]), np.array([1.0, 2.0]),
                               np.array([[0.2 + math.cos(-0.2), math.sin(-0.2)],
                                         [0.2 + 2 * math.cos(0.3), 2 * math.sin(0.3)]]))
    det = CameraDetections.from_frame(frame, camera.CameraParams().mount_x_m)
    assert det.t_s == 1.25 and len(det) == 2
    np.testing.assert_array_equal(det.bearings_rad, frame.bearings_rad)
    np.testing.assert_array_equal(det.ranges_m, frame.ranges_m)
    # the robot-frame points the frame reports are where CB-V puts the detections
    pts = np.column_stack([det.origin_x_m + det.ranges_m * np.cos(det.bearings_rad),
                           det.origin_y_m + det.ranges_m * np.sin(det.bearings_rad)])
    np.testing.assert_allclose(pts, frame.points_robot)


def test_mismatched_detections_are_rejected():
    with pytest.raises(InputError, match="bearings"):
        CameraDetections(0.0, np.zeros(3), np.zeros(2))


def wall_frame(pose, x_wall, y_lo, y_hi, fov_deg=70.0, rays=48):
    b = np.linspace(-math.radians(fov_deg / 2), math.radians(fov_deg / 2), rays)
    ox = pose.x_m + CAM_X
    r = (x_wall - ox) / np.cos(b)
    y = pose.y_m + r * np.sin(b)
    ok = (y >= y_lo) & (y <= y_hi)
    return CameraDetections(0.0, b[ok], r[ok], CAM_X)


def test_light_and_dark():
    # a wall 0.9 m ahead across the whole field of view, the route straight through it
    pose = Pose2(0.0071, 0.0033, 0.0)
    lit = wall_frame(pose, 0.9, -2.0, 2.0)
    dark = CameraDetections(0.0, np.empty(0), np.empty(0), CAM_X)
    pol_lit, pol_dark = cbv(), cbv()
    for k in range(5):
        d_lit = pol_lit.decide(PolicyInput(k / 83, pose, 0.0, 0.0, camera=(lit,)))
        d_dark = pol_dark.decide(PolicyInput(k / 83, pose, 0.0, 0.0, camera=(dark,)))
    i0 = int(np.argmin(abs(pol_lit.rays.rel_headings)))
    # lit: free floor up to the wall, then the wall; dark: only the footprint is known
    assert pol_lit.d_free(pose)[i0] == pytest.approx(0.9, abs=0.05)
    fp = DEFAULT.robot.length_m / 2 + DEFAULT.rays.optimism_m
    assert pol_dark.d_free(pose)[i0] == pytest.approx(fp, abs=0.05)
    assert d_lit.costs[i0] == pytest.approx(1 / pol_lit.d_free(pose)[i0])
    assert d_dark.d_ahead_m < d_lit.d_ahead_m


def test_cbv_never_reads_touch():
    # walls touched all around in the world model: CB-V with no camera evidence ignores them
    world = WorldModel(DEFAULT, GEOM)
    a = np.linspace(-math.pi, math.pi, 300)
    world.add_contact_points(0.0, 0.4 * np.cos(a), 0.4 * np.sin(a))
    pose = Pose2(0.0071, 0.0033, 0.0)
    touched = cbv(world).decide(PolicyInput(0.0, pose, 0.0, 0.3, in_contact=True))
    clean = cbv().decide(PolicyInput(0.0, pose, 0.0, 0.3))
    assert touched.command == clean.command and not touched.contact_slowed
    np.testing.assert_array_equal(touched.costs, clean.costs)


def test_footprint_marked_free_and_reset():
    pol = cbv()
    pose = Pose2(0.0071, 0.0033, 0.0)
    pol.decide(PolicyInput(0.0, pose))
    assert pol.occupancy.state().flat[pol.geometry.cell_of(0.1, 0.05)] == FREE
    pol.reset()
    assert np.all(pol.occupancy.logodds == 0.0)
