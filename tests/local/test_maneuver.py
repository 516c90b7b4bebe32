"""The maneuver planner (tacplan.local.maneuver): plans checked pose by pose against a
brute-force box test, tight spots it must and must not get through, the reversing rule,
and the run that drives a plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.local.maneuver import ManeuverParams, ManeuverPlanner, ManeuverRun, Primitive
from tacplan.local.maneuver import _arc as arc
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2

CFG = load_config(None)
RC = CFG.robot


def _world() -> WorldModel:
    return WorldModel(CFG, GridGeometry(0.025, -1.5, -1.5, 120, 120))


def _cells(world: WorldModel, mask_fn) -> np.ndarray:
    g = world.geometry
    jy, jx = np.mgrid[:g.ny, :g.nx]
    cx, cy = g.cell_centre(jx.ravel(), jy.ravel())
    return np.flatnonzero(mask_fn(cx, cy)), cx, cy


def _touch(world: WorldModel, mask_fn) -> None:
    idx, cx, cy = _cells(world, mask_fn)
    for _ in range(2):
        world.add_contact_points(0.0, cx[idx], cy[idx])


def _free(world: WorldModel, mask_fn=None) -> None:
    idx, _, _ = _cells(world, mask_fn or (lambda x, y: np.ones_like(x, bool)))
    world.mark_free(idx, -3.0)


def _poses(pose: Pose2, plan: list[Primitive]) -> np.ndarray:
    """Dense poses along a plan (every 5 mm of arc, every 0.5° of turn)."""
    out = [(pose.x_m, pose.y_m, pose.yaw_rad)]
    x, y, th = pose.x_m, pose.y_m, pose.yaw_rad
    for q in plan:
        if q.direction == 0:
            n = max(1, math.ceil(abs(q.amount) / math.radians(0.5)))
            for i in range(1, n + 1):
                out.append((x, y, th + q.amount * i / n))
            th += q.amount
        else:
            n = max(1, math.ceil(q.amount / 0.005))
            for i in range(1, n + 1):
                out.append(arc(x, y, th, q.direction, q.curvature, q.amount * i / n))
            x, y, th = out[-1]
        assert math.hypot(x - q.end.x_m, y - q.end.y_m) < 1e-6
    return np.array(out)


def _occupied_in_box(world: WorldModel, poses: np.ndarray, hl: float, hw: float) -> int:
    """Brute force: OCCUPIED cell centres inside the box at any of the poses."""
    g = world.geometry
    occ = world.occupancy
    jy, jx = np.nonzero(occ.logodds > occ.l_occupied)
    cx, cy = g.cell_centre(jx, jy)
    n = 0
    for x, y, th in poses:
        dx, dy = cx - x, cy - y
        c, s = math.cos(th), math.sin(th)
        n += int(np.count_nonzero((np.abs(dx * c + dy * s) <= hl) &
                                  (np.abs(-dx * s + dy * c) <= hw)))
    return n


def _planner(world: WorldModel, **kw) -> ManeuverPlanner:
    return ManeuverPlanner(world, RC.length_m, RC.width_m, ManeuverParams(**kw))


def test_open_ground_straight_ahead_is_one_forward_arc():
    world = _world()
    _free(world)
    plan = _planner(world).plan(Pose2(0.0, 0.0, 0.3), (0.5 * math.cos(0.3),
                                                         0.5 * math.sin(0.3)), 0.3)
    assert plan is not None and len(plan) == 1
    q = plan[0]
    assert q.direction == 1 and q.curvature == 0.0
    assert q.amount == pytest.approx(0.48, abs=0.09)


@pytest.mark.parametrize("seed", range(6))
def test_plans_keep_the_grown_body_off_touched_cells_pose_by_pose(seed):
    """Random boulders: every pose along the plan (dense) keeps the body box, grown by the
    margin less what the planner's two samples per primitive can miss, off every touched
    cell; the plan ends at the goal."""
    rng = np.random.default_rng(seed)
    world = _world()
    _free(world)
    blobs = rng.uniform(-0.9, 0.9, (6, 2))
    blobs = blobs[np.hypot(blobs[:, 0], blobs[:, 1]) > 0.45]
    blobs = blobs[np.hypot(blobs[:, 0] - 0.6, blobs[:, 1]) > 0.35]
    for bx, by in blobs:
        _touch(world, lambda x, y, bx=bx, by=by: np.hypot(x - bx, y - by) < 0.08)
    pl = _planner(world)
    start = Pose2(0.0, 0.0, float(rng.uniform(-math.pi, math.pi)))
    plan = pl.plan(start, (0.6, 0.0), 0.0)
    assert plan is not None, f"seed {seed}: no plan ({pl.expansions} expansions)"
    end = plan[-1].end
    assert math.hypot(end.x_m - 0.6, end.y_m) <= pl.params.goal_tol_m
    assert abs(end.yaw_rad) <= pl.params.goal_heading_tol_rad + 1e-9
    poses = _poses(start, plan)
    slack = 0.02  # two samples per primitive: a corner moves <= 3 cm between them
    assert _occupied_in_box(world, poses, pl.hl - slack, pl.hw - slack) == 0


def _bend(world: WorldModel, width_m: float) -> None:
    """An L corridor of ``width_m``: east from x = -1 along y = 0, north up x = 0.6."""
    half = 0.5 * width_m

    def lane(x, y):
        east = (x < 0.6 + half) & (np.abs(y) <= half)
        north = (np.abs(x - 0.6) <= half) & (y > -half)
        return east | north

    _free(world, lane)
    _touch(world, lambda x, y: ~lane(x, y) & (x > -1.4) & (x < 1.4) & (y > -1.4) & (y < 1.4)
           & (np.hypot(x - 0.6, y - 0.0) < 1.2) | ~lane(x, y) & (np.abs(y) < half + 0.06)
           & (x < 0.6))


def _bend_plan() -> tuple[WorldModel, ManeuverPlanner, Pose2, list[Primitive] | None]:
    world = _world()
    _bend(world, 0.62)
    pl = _planner(world, max_expansions=8000)
    start = Pose2(0.1, 0.0, 0.0)
    return world, pl, start, pl.plan(start, (0.6, 0.45), 0.5 * math.pi)


def test_a_bend_wider_than_the_turning_body_is_planned_with_turns():
    world, pl, start, plan = _bend_plan()
    assert plan is not None
    turned = sum(q.amount for q in plan if q.direction == 0) + \
        sum(q.direction * q.amount * q.curvature for q in plan if q.direction != 0)
    assert turned == pytest.approx(0.5 * math.pi, abs=pl.params.goal_heading_tol_rad)
    assert _occupied_in_box(world, _poses(start, plan), pl.hl - 0.02, pl.hw - 0.02) == 0


def test_a_gap_narrower_than_the_grown_body_has_no_plan():
    world = _world()
    _free(world)
    # touched cell centres at |y| = 0.1625 m: 0.325 m apart (the grown body is 0.35 m wide)
    _touch(world, lambda x, y: (x > 0.3) & (x < 0.6) & (np.abs(y) >= 0.15) &
           (np.abs(y) < 0.3))
    pl = _planner(world)
    assert pl.plan(Pose2(-0.1, 0.0, 0.0), (0.9, 0.0), 0.0) is None
    wider = _world()
    _free(wider)
    _touch(wider, lambda x, y: (x > 0.3) & (x < 0.6) & (np.abs(y) >= 0.2) & (np.abs(y) < 0.3))
    assert _planner(wider).plan(Pose2(-0.1, 0.0, 0.0), (0.9, 0.0), 0.0) is not None


def test_reversing_only_over_known_ground():
    """A dead end ahead, the goal behind facing back: with the ground behind stood on the
    plan reverses out and turns; with it unknown it cannot reverse there."""
    def dead_end(world, known_behind: bool):
        _free(world, (lambda x, y: np.abs(y) < 0.3) if known_behind else
              (lambda x, y: (np.abs(y) < 0.3) & (x > -0.3)))
        _touch(world, lambda x, y: (np.abs(y) >= 0.3) & (np.abs(y) < 0.4) | (x > 0.4) &
               (x < 0.5))

    world = _world()
    dead_end(world, True)
    pl = _planner(world, max_expansions=8000)
    plan = pl.plan(Pose2(0.0, 0.0, 0.0), (-0.7, 0.0), math.pi)
    assert plan is not None
    assert any(q.direction == 0 for q in plan) or any(q.curvature for q in plan)
    blind = _world()
    dead_end(blind, False)
    plan = _planner(blind, max_expansions=8000).plan(Pose2(0.0, 0.0, 0.0), (-0.7, 0.0),
                                                      math.pi)
    assert plan is None or all(q.direction >= 0 for q in plan[:1])


def test_start_in_contact_has_no_plan_and_bad_params_name_the_field():
    world = _world()
    _free(world)
    _touch(world, lambda x, y: np.hypot(x, y) < 0.05)
    assert _planner(world).plan(Pose2(0.0, 0.0, 0.0), (0.5, 0.0), 0.0) is None
    with pytest.raises(InputError, match="step_m"):
        ManeuverParams(step_m=0.0)
    with pytest.raises(InputError, match="headings"):
        ManeuverParams(headings=2)
    with pytest.raises(InputError, match="empty"):
        ManeuverRun([], 0.0, Pose2(0.0, 0.0, 0.0))


def test_the_run_drives_a_plan_to_its_end_on_a_unicycle():
    _, pl, start, plan = _bend_plan()
    assert plan is not None
    run = ManeuverRun(plan, 0.0, start, pl.params)
    x, y, th, t, dt = start.x_m, start.y_m, start.yaw_rad, 0.0, 1.0 / 83
    while (cmd := run.update(t, Pose2(x, y, th))) is not None:
        v, w = cmd
        x += v * dt * math.cos(th + 0.5 * w * dt)
        y += v * dt * math.sin(th + 0.5 * w * dt)
        th += w * dt
        t += dt
        assert t < 60.0
    assert run.completed
    end = plan[-1].end
    assert math.hypot(x - end.x_m, y - end.y_m) < 0.05
    assert abs(math.remainder(th - end.yaw_rad, 2 * math.pi)) < 0.1


def test_the_run_gives_up_without_progress():
    plan = [Primitive(1, 0.5, 0.0, Pose2(0.5, 0.0, 0.0))]
    params = ManeuverParams(give_up_s=1.0)
    run = ManeuverRun(plan, 0.0, Pose2(0.0, 0.0, 0.0), params)
    t = 0.0
    while run.update(t, Pose2(0.0, 0.0, 0.0)) is not None:  # held in place
        t += 0.012
    assert not run.completed and t == pytest.approx(1.0, abs=0.02)
