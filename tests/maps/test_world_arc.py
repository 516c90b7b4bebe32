"""Memory on the contact arc (``[memory] contact_arc_m``) and mid-arm contacts
(``[memory] arm_contact_bend_deg``), against an oracle written from the geometry: the bent
arm is a circular arc of length L leaving the mount along the joint direction with total turn
β (radius L/|β|, straight for β = 0), sampled densely here; deposited cells must be exactly
the cells the arc passes through, up to the half-cell sampling of the implementation (every
cell the arc crosses by more than a sliver is in, no cell the arc misses is)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.maps.grid import GridGeometry
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, TactileSample

GEOM = GridGeometry(0.025, -1.0, -1.0, 80, 80)
THR = DEFAULT.terrain.contact_force_n
L = DEFAULT.tentacle.arm_length_m
H = GEOM.resolution_m


def arc_oracle(pose: Pose2, joint: float, bend: float, s: np.ndarray) -> np.ndarray:
    """World points of the arm at arc lengths ``s``: a circle of radius L/β through the
    mount, tangent to the joint direction there (a line for β = 0)."""
    t = DEFAULT.tentacle
    c, sn = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    mx = pose.x_m + c * t.mount_x_m - sn * t.mount_y_m
    my = pose.y_m + sn * t.mount_x_m + c * t.mount_y_m
    head = pose.yaw_rad + joint
    if abs(bend) < 1e-12:
        return np.stack([mx + s * math.cos(head), my + s * math.sin(head)], axis=1)
    r = L / bend  # signed: centre on the left for β > 0
    cx, cy = mx - r * math.sin(head), my + r * math.cos(head)
    ang = head - math.pi / 2 + bend * s / L  # the mount sits at angle head − π/2 about it
    return np.stack([cx + r * np.cos(ang), cy + r * np.sin(ang)], axis=1)


def cells_near(points: np.ndarray, dist: float) -> set[int]:
    """Cells whose square comes within ``dist`` of some point (dist ≥ 0: square grown)."""
    out: set[int] = set()
    for x, y in points:
        for ix in range(math.floor((x - dist - GEOM.origin_x_m) / H),
                        math.floor((x + dist - GEOM.origin_x_m) / H) + 1):
            for iy in range(math.floor((y - dist - GEOM.origin_y_m) / H),
                            math.floor((y + dist - GEOM.origin_y_m) / H) + 1):
                x0, y0 = GEOM.origin_x_m + ix * H, GEOM.origin_y_m + iy * H
                dx = max(x0 - x, 0.0, x - x0 - H)
                dy = max(y0 - y, 0.0, y - y0 - H)
                if math.hypot(dx, dy) <= dist and 0 <= ix < GEOM.nx and 0 <= iy < GEOM.ny:
                    out.add(iy * GEOM.nx + ix)
    return out


def cells_deep(points: np.ndarray, depth: float) -> set[int]:
    """Cells the points enter by more than ``depth`` from every edge."""
    out: set[int] = set()
    for x, y in points:
        fx, fy = (x - GEOM.origin_x_m) / H, (y - GEOM.origin_y_m) / H
        ix, iy = math.floor(fx), math.floor(fy)
        if min(fx - ix, ix + 1 - fx, fy - iy, iy + 1 - fy) * H > depth:
            out.add(iy * GEOM.nx + ix)
    return out


def mem_cells(world: WorldModel) -> set[int]:
    return set(np.flatnonzero(world.memory.values().ravel() > 0).tolist())


@pytest.mark.parametrize("model", ["arc", "rigid"])
@pytest.mark.parametrize(("joint", "bend"), [(0.0, 0.0), (0.5, 0.6), (-0.9, -1.2), (0.2, 3e-7)])
def test_arm_points_follow_the_arc(model, joint, bend):
    cfg = DEFAULT.replace("tentacle", bend_model=model)
    kin = TentacleKinematics(cfg.tentacle)
    s = np.linspace(0.0, L, 9)
    x, y = kin.arm_points_robot(joint, bend, s)
    want = arc_oracle(Pose2(0.0, 0.0, 0.0), joint, bend if model == "arc" else 0.0, s)
    np.testing.assert_allclose(np.stack([x, y], axis=1), want, atol=1e-8)
    assert (x[-1], y[-1]) == pytest.approx(kin.tip_robot_scalar(joint, bend), abs=1e-9)
    assert (x[0], y[0]) == pytest.approx((cfg.tentacle.mount_x_m, cfg.tentacle.mount_y_m))


def test_default_deposits_at_the_tip_cell_only():
    assert DEFAULT.memory.contact_arc_m == 0 and DEFAULT.memory.arm_contact_bend_deg == 0
    world = WorldModel(DEFAULT, GEOM)
    pose = Pose2(0.1, -0.2, 0.7)
    world.update(pose, [TactileSample(0.5, 0, 3.0, 0.4, 0.3),
                        TactileSample(0.51, 1, 0.2, 0.8, -0.3)])  # bent, no force: nothing
    tip = GEOM.cell_of(*TentacleKinematics(DEFAULT.tentacle).tip_world(pose, 0.3, 0.4))
    assert mem_cells(world) == {tip}
    assert world.arm_contacts == 0


@settings(max_examples=40, deadline=None)
@given(x=st.floats(-0.3, 0.3), y=st.floats(-0.3, 0.3), yaw=st.floats(-math.pi, math.pi),
       joint=st.floats(-1.5, 1.5), bend=st.floats(-1.4, 1.4), arc=st.floats(0.03, 0.5))
def test_contact_deposits_alpha_on_the_contact_arc(x, y, yaw, joint, bend, arc):
    cfg = DEFAULT.replace("memory", contact_arc_m=arc)
    world = WorldModel(cfg, GEOM)
    pose = Pose2(x, y, yaw)
    v0 = world.version
    rep = world.update(pose, [TactileSample(0.5, 0, 3.0, bend, joint)])
    s = np.linspace(max(L - arc, 0.0), L, 4000)
    pts = arc_oracle(pose, joint, bend, s)
    got = mem_cells(world)
    assert cells_deep(pts, 0.3 * H) <= got  # every cell the arc really crosses
    assert got <= cells_near(pts, 1e-9)     # no cell the arc misses
    mem = world.memory.values().ravel()
    np.testing.assert_allclose(mem[sorted(got)], cfg.memory.alpha, rtol=1e-12)
    # occupancy and the contact list see the tip only
    tip = GEOM.cell_of(*pts[-1])
    assert len(rep.contacts) == 1
    assert np.count_nonzero(world.occupancy.logodds > 0) == 1
    assert world.occupancy.logodds.ravel()[tip] > 0
    assert got <= set(world.changed_since(v0).tolist())


def test_mid_arm_contact_deposits_memory_only():
    cfg = DEFAULT.replace("memory", contact_arc_m=L, arm_contact_bend_deg=6.0)
    world = WorldModel(cfg, GEOM)
    pose = Pose2(0.0, 0.0, 0.3)
    bend, joint = -0.4, 0.6
    rep = world.update(pose, [TactileSample(0.5, 0, 0.3, bend, joint),   # bent: mid-arm
                              TactileSample(0.6, 1, 0.3, 0.05, joint)])   # 2.9° < 6°
    pts = arc_oracle(pose, joint, bend, np.linspace(0.0, L, 4000))
    got = mem_cells(world)
    assert cells_deep(pts, 0.3 * H) <= got <= cells_near(pts, 1e-9)
    keep = 0.5 ** (0.1 / cfg.memory.half_life_s)  # one deposit, decayed by the second tick
    np.testing.assert_allclose(world.memory.values().ravel()[sorted(got)],
                               cfg.memory.alpha * keep, rtol=1e-12)
    assert rep.contacts == () and world.contacts == [] and world.arm_contacts == 1
    assert not (world.occupancy.logodds > 0).any()  # memory, not occupancy


def test_mid_arm_contact_without_an_arc_deposits_at_the_tip():
    cfg = DEFAULT.replace("memory", arm_contact_bend_deg=6.0)
    world = WorldModel(cfg, GEOM)
    pose = Pose2(0.2, 0.1, -0.4)
    world.update(pose, [TactileSample(0.5, 0, 0.0, 0.5, -0.2)])
    tip = GEOM.cell_of(*TentacleKinematics(cfg.tentacle).tip_world(pose, -0.2, 0.5))
    assert mem_cells(world) == {tip} and world.arm_contacts == 1


def test_rays_through_the_arc_integrate_its_memory_before_any_obstacle():
    """The point of the arc: memory in free space, so a ray crossing a contact arc gets a
    J_mem > 0 that the line-integral of the tip cell alone would not give it (J_mem is
    ``h·Σ M`` over the ray's sample cells, here counted one sample at a time)."""
    pose = Pose2(0.0, 0.0, 0.0)
    smp = TactileSample(0.5, 0, 3.0, 0.0, 0.0)  # straight arm ahead, tip at x = 0.57
    tip_only = WorldModel(DEFAULT, GEOM)
    arc = WorldModel(DEFAULT.replace("memory", contact_arc_m=L), GEOM)
    for w in (tip_only, arc):
        w.update(pose, [smp])
    r_tip, r_arc = tip_only.evaluate_rays(pose), arc.evaluate_rays(pose)
    ahead = int(np.argmin(np.abs(r_arc.rel_headings_rad)))
    assert r_arc.j_mem[ahead] > r_tip.j_mem[ahead] > 0
    mem = arc.memory.values().ravel()
    idx = arc.rays.sample_cells(pose, GEOM)
    for k in range(arc.rays.count):
        want = sum(float(mem[c]) for c in idx[k] if c < GEOM.size) * arc.rays.step_m
        assert r_arc.j_mem[k] == pytest.approx(want, rel=1e-12, abs=1e-15)
    # the arm's cells stay free of occupancy: the ray ahead is blocked at the tip only
    assert r_arc.d_free_m[ahead] == r_tip.d_free_m[ahead]
