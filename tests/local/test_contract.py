"""The LocalPolicy contract, run against every registered policy (m1, m2, m3, tvfh, cbv).

Each scene is built twice from the same geometry: as touch evidence in the world model's
occupancy grid (what M1–M3 and T-VFH read) and as camera detections ray-cast from the camera
mount (what CB-V reads), so every policy sees the same world through its own sensor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.local import (
    POLICIES,
    CameraDetections,
    Decision,
    LocalPolicy,
    PolicyInput,
    make_policy,
)
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2

GEOM = GridGeometry(0.025, -2.0, -2.0, 160, 160)
CAM_X = 0.2
NAMES = sorted(POLICIES)
V_MAX, W_MAX = DEFAULT.robot.v_max_mps, DEFAULT.robot.omega_max_radps
POSE = Pose2(0.0071, 0.0033, 0.0)


def wall_points(x0, y0, x1, y1, step=0.0125):
    n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / step) + 1)
    t = np.linspace(0.0, 1.0, n)
    return x0 + t * (x1 - x0), y0 + t * (y1 - y0)


def ray_cast(ox, oy, th, walls, max_r=3.0):
    """Distance from (ox, oy) along th to the nearest wall segment (inf if none)."""
    best = math.inf
    dx, dy = math.cos(th), math.sin(th)
    for (x0, y0, x1, y1) in walls:
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        if abs(den) < 1e-12:
            continue
        t = ((x0 - ox) * ey - (y0 - oy) * ex) / den
        u = ((x0 - ox) * dy - (y0 - oy) * dx) / den
        if 0 <= u <= 1 and 0 < t <= max_r:
            best = min(best, t)
    return best


def build(walls, pose=POSE, free_radius=1.8, config=DEFAULT, fov_deg=180.0):
    """A world with a touch-confirmed free disk and occupied wall cells, and a camera frame
    of the same walls seen from ``pose`` (``fov_deg`` wide, 97 rays; a far ring 2.5 m around
    the camera behind them). The field of view is wide so that CB-V knows the free space the
    touch grid knows: the robot-centred rays leave a 70° cone mounted 0.2 m ahead within
    ~0.5 m, and what the camera never saw is unknown to CB-V."""
    world = WorldModel(config, GEOM)
    ix, iy = np.meshgrid(np.arange(GEOM.nx), np.arange(GEOM.ny))
    cx, cy = GEOM.cell_centre(ix, iy)
    disk = np.flatnonzero(((cx - pose.x_m) ** 2 + (cy - pose.y_m) ** 2).ravel()
                          <= free_radius ** 2)
    world.mark_free(disk, -4.0)
    for w in walls:
        cells, _ = GEOM.cells_of_points(*wall_points(*w))
        world.occupancy.add(cells, 3.0 - world.occupancy.padded_flat[np.unique(cells)].min())
    ox, oy = pose.to_world(CAM_X, 0.0)
    step = 2 * math.pi / 64
    ring = [(ox + 2.5 * math.cos(a), oy + 2.5 * math.sin(a), ox + 2.5 * math.cos(a + step),
             oy + 2.5 * math.sin(a + step)) for a in step * np.arange(64)]
    bearings = np.linspace(-math.radians(fov_deg / 2), math.radians(fov_deg / 2), 97)
    r = np.array([ray_cast(ox, oy, pose.yaw_rad + b, list(walls) + ring) for b in bearings])
    ok = np.isfinite(r)
    frame = CameraDetections(0.0, bearings[ok], r[ok], CAM_X)
    return world, frame


def decide(name, world, frame, *, theta_ref=0.0, pose=POSE, v=0.0, in_contact=False,
           ticks=3, config=DEFAULT):
    """A few ticks at a standstill (CB-V integrates the frame each tick); the last decision."""
    pol = make_policy(name, config, world)
    d = None
    for k in range(ticks):
        d = pol.decide(PolicyInput(k / 83, pose, v, theta_ref, in_contact, camera=(frame,)))
    return d


def assert_valid(d: Decision, name: str):
    c = d.command
    assert math.isfinite(c.v_mps) and math.isfinite(c.omega_radps)
    assert 0.0 <= c.v_mps <= V_MAX
    assert -W_MAX <= c.omega_radps <= W_MAX
    assert math.isfinite(d.heading_rad) and -math.pi <= d.rel_heading_rad <= math.pi
    assert d.costs.shape == d.headings_rad.shape
    assert 0 <= d.index < len(d.costs)
    assert not np.isnan(d.costs).any()
    assert d.policy == name


@pytest.mark.parametrize("name", NAMES)
def test_conforms_and_is_registered(name):
    world = WorldModel(DEFAULT, GEOM)
    pol = make_policy(name, DEFAULT, world)
    assert isinstance(pol, LocalPolicy)
    assert pol.name == name


def test_unknown_name():
    with pytest.raises(InputError, match="must be one of"):
        make_policy("m4", DEFAULT, WorldModel(DEFAULT, GEOM))


@pytest.mark.parametrize("name", NAMES)
def test_valid_commands_in_scenes(name):
    scenes = [[], [(0.5, -1.0, 0.5, 0.3)], [(0.4, -1, 0.4, 1), (-0.4, -1, -0.4, 1),
                                           (-1, 0.4, 1, 0.4), (-1, -0.4, 1, -0.4)]]
    for walls in scenes:
        world, frame = build(walls)
        for ref in (None, 0.0, 2.0, -3.0):
            for v in (0.0, 0.3):
                assert_valid(decide(name, world, frame, theta_ref=ref, v=v), name)


@pytest.mark.parametrize("name", NAMES)
def test_deterministic(name):
    world, frame = build([(0.5, -1.0, 0.5, 0.3)])
    a = decide(name, world, frame, theta_ref=0.3, ticks=5)
    b = decide(name, world, frame, theta_ref=0.3, ticks=5)
    assert a.command == b.command
    assert a.heading_rad == b.heading_rad and a.index == b.index
    assert np.array_equal(a.costs, b.costs)


@pytest.mark.parametrize("name", NAMES)
def test_reset_forgets(name):
    world, frame = build([(0.5, -1.0, 0.5, 0.3)])
    pol = make_policy(name, DEFAULT, world)
    first = pol.decide(PolicyInput(0.0, POSE, 0.0, 0.3, False, camera=(frame,)))
    for k in range(1, 5):
        pol.decide(PolicyInput(k / 83, POSE, 0.3, -1.0, True, camera=(frame,)))
    pol.reset()
    again = pol.decide(PolicyInput(0.0, POSE, 0.0, 0.3, False, camera=(frame,)))
    assert again.command == first.command and np.array_equal(again.costs, first.costs)


AVOIDERS = [n for n in NAMES if n != "follower"]


def test_follower_stops_short_of_a_wall_it_is_routed_through():
    """T-D* Lite's follower leaves avoidance to the replanner, but never drives on into
    less free distance than it can stop in."""
    world, frame = build([(0.22, -1.0, 0.22, 1.0)])  # closer than the stop distance
    d = decide("follower", world, frame, theta_ref=0.0)
    assert d.rel_heading_rad == pytest.approx(0.0, abs=math.radians(5))
    assert d.command.v_mps == 0.0
    world, frame = build([(0.6, -1.0, 0.6, 1.0)])  # room to stop: it may go on
    assert decide("follower", world, frame, theta_ref=0.0).command.v_mps > 0.0


@pytest.mark.parametrize("name", AVOIDERS)
def test_turns_away_from_a_wall_ahead(name):
    # the wall blocks straight ahead and the right; the route points straight through it.
    # Its end (at 22° from the camera) lies inside the camera's ±35° field of view.
    world, frame = build([(0.7, -1.0, 0.7, 0.2)])
    d = decide(name, world, frame, theta_ref=0.0)
    assert d.rel_heading_rad >= math.radians(15), d.rel_heading_rad
    assert d.command.omega_radps > 0
    # mirrored: turns right
    world, frame = build([(0.7, -0.2, 0.7, 1.0)])
    d = decide(name, world, frame, theta_ref=0.0)
    assert d.rel_heading_rad <= -math.radians(15), d.rel_heading_rad
    assert d.command.omega_radps < 0


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("ref_deg", [25.0, -25.0, 0.0])
def test_follows_theta_ref_in_free_space(name, ref_deg):
    world, frame = build([])
    d = decide(name, world, frame, theta_ref=math.radians(ref_deg))
    assert abs(d.rel_heading_rad - math.radians(ref_deg)) <= math.radians(5.01)
    assert d.command.v_mps > 0
    if ref_deg:
        assert math.copysign(1.0, d.command.omega_radps) == math.copysign(1.0, ref_deg)


@pytest.mark.parametrize("name", NAMES)
def test_follows_theta_ref_when_rotated(name):
    pose = Pose2(0.3, -0.2, 2.0)
    world, frame = build([], pose=pose)
    d = decide(name, world, frame, theta_ref=2.3, pose=pose)
    assert abs(d.heading_rad - 2.3) <= math.radians(5.01)
    assert d.command.omega_radps > 0


@pytest.mark.parametrize("name", NAMES)
def test_all_unknown_world(name):
    world = WorldModel(DEFAULT, GEOM)
    pol = make_policy(name, DEFAULT, world)
    for k, ref in enumerate((None, 0.0, 1.0, -2.5)):
        d = pol.decide(PolicyInput(k / 83, POSE, 0.1, ref))
        assert_valid(d, name)


@pytest.mark.parametrize("name", NAMES)
def test_rejects_non_finite_input(name):
    pol = make_policy(name, DEFAULT, WorldModel(DEFAULT, GEOM))
    with pytest.raises(InputError):
        pol.decide(PolicyInput(0.0, Pose2(math.nan, 0.0, 0.0)))
    with pytest.raises(InputError):
        pol.decide(PolicyInput(0.0, POSE, theta_ref_rad=math.inf))


# one random occupancy grid per example, shared by all policies
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 32 - 1),
       x=st.floats(-2.5, 2.5), y=st.floats(-2.5, 2.5), yaw=st.floats(-4.0, 4.0),
       v=st.floats(-0.5, 0.5), ref=st.one_of(st.none(), st.floats(-7.0, 7.0)),
       contact=st.booleans(), fill=st.sampled_from([0.0, 0.05, 0.5, 1.0]))
def test_property_random_worlds(seed, x, y, yaw, v, ref, contact, fill):
    rng = np.random.default_rng(seed)
    geom = GridGeometry(0.025, -1.5, -1.5, 120, 120)
    world = WorldModel(DEFAULT, geom)
    lo = rng.uniform(-4.0, 4.0, geom.shape)
    lo[rng.random(geom.shape) >= fill] = rng.choice([-4.0, 0.0])
    world.occupancy.logodds[...] = lo
    if fill and rng.random() < 0.5:
        world.add_contact_points(0.0, rng.uniform(-1.5, 1.5, 50), rng.uniform(-1.5, 1.5, 50))
    pose = Pose2(x, y, yaw)
    k = int(rng.integers(0, 40))
    frame = CameraDetections(0.0, rng.uniform(-0.6, 0.6, k), rng.uniform(0.0, 4.0, k), CAM_X)
    for name in NAMES:
        pol = make_policy(name, DEFAULT, world)
        for t in range(2):
            d = pol.decide(PolicyInput(t / 83, pose, v, ref, contact, camera=(frame,)))
            assert_valid(d, name)
