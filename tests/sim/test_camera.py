"""The CB-V camera model: field of view, range, and detection against lux."""

import math

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.sim.camera import Camera, CameraParams, Lighting, draw_lux
from tacplan.sim.course import load_course
from tacplan.types import Pose2


def _rate(lux, n=200, seed=0):
    c = load_course("figure8")
    cam = Camera(c.scene, CameraParams(), lux, np.random.default_rng(seed))
    pose = Pose2(0.8, 0.6, 0.0)  # facing the pylon and the east walls
    hits = np.isfinite(c.scene.ray_cast(0.8 + 0.2, 0.6, cam.bearings, 3.0)[0]).sum()
    det = sum(len(cam.observe(pose, k / 83)) for k in range(n))
    return det / (n * hits)


def test_detection_falls_in_the_dark():
    indoor = _rate(300.0)
    dark = _rate(0.5)
    assert indoor > 0.9
    assert dark < 0.05
    assert _rate(5.0) < indoor


def test_detections_are_within_fov_and_range():
    c = load_course("figure8")
    p = CameraParams()
    cam = Camera(c.scene, p, 300.0, np.random.default_rng(3))
    f = cam.observe(Pose2(2.4, 1.2, 0.5), 0.0)
    assert len(f) > 0
    assert np.all(np.abs(f.bearings_rad) <= math.radians(p.fov_deg) / 2 + 1e-12)
    assert np.all(f.ranges_m <= p.range_m * 1.2)
    # Points lie near the true geometry (range noise is a few cm indoors).
    c_, s_ = math.cos(0.5), math.sin(0.5)
    wx = 2.4 + c_ * f.points_robot[:, 0] - s_ * f.points_robot[:, 1]
    wy = 1.2 + s_ * f.points_robot[:, 0] + c_ * f.points_robot[:, 1]
    assert np.median(c.scene.distances(np.column_stack([wx, wy]))) < 0.05


def test_outdoor_glare_drops_frames_facing_the_sun():
    c = load_course("figure8")
    cam = Camera(c.scene, CameraParams(), 50000.0, np.random.default_rng(4))
    facing = Pose2(2.4, 1.2, cam.sun_azimuth_rad)
    away = Pose2(2.4, 1.2, cam.sun_azimuth_rad + math.pi)
    drop_facing = np.mean([cam.observe(facing, 0).dropped for _ in range(200)])
    drop_away = np.mean([cam.observe(away, 0).dropped for _ in range(200)])
    assert drop_facing > 0.5 and drop_away == 0.0


def test_lux_ranges_per_tier():
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert 200 <= draw_lux(Lighting.INDOOR, rng) <= 500
        assert draw_lux(Lighting.OUTDOOR, rng) >= 1000
        assert 0 <= draw_lux(Lighting.DARK, rng) <= 1
    assert Lighting.parse("Dark") is Lighting.DARK
    with pytest.raises(InputError, match="lighting 'dusk'"):
        Lighting.parse("dusk")
    with pytest.raises(InputError, match=r"\[sim.camera\].fov_deg"):
        CameraParams.from_dict({"fov_deg": 400})
