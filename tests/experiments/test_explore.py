"""The explore task (tacplan.experiments.explore): frontier goals, the egress metrics, the
unknown-space courses, and one short explore trial per course."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.experiments.explore import (
    EXPLORE_POLICIES,
    ExploreSpecIn,
    build_explore_stack,
    run_explore,
    shortest_egress_m,
)
from tacplan.experiments.frontier_goals import FrontierGoals
from tacplan.local.guidance import PathGuide
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED
from tacplan.maps.world import WorldModel
from tacplan.planners.costs import CostField, CostParams
from tacplan.sim.course import load_course
from tacplan.sim.geometry import point_in_polygon
from tacplan.types import Command, PlanStatus, Pose2, RobotState, SpeedLimit

CFG = load_config(None)
COURSES = ("room-clutter", "maze-deadend", "dogleg-rubble")


@pytest.mark.parametrize("name", COURSES)
def test_courses_have_entry_egress_and_a_way_out(name):
    c = load_course(name)
    assert c.entry is not None and c.egress is not None
    assert point_in_polygon([[c.start.x_m, c.start.y_m]], c.entry)[0]
    assert not point_in_polygon([[c.start.x_m, c.start.y_m]], c.egress)[0]
    d = shortest_egress_m(c, CFG)
    straight = min(math.hypot(x - c.start.x_m, y - c.start.y_m) for x, y in c.egress)
    assert math.isfinite(d) and d >= 0.5 * straight


def test_shortest_egress_needs_an_egress():
    with pytest.raises(InputError, match="egress"):
        shortest_egress_m(load_course("figure8"), CFG)


def test_spec_check():
    assert "layered-dstar" in EXPLORE_POLICIES and "m3" not in EXPLORE_POLICIES
    with pytest.raises(InputError, match="global"):
        ExploreSpecIn(policy="m3").check()
    with pytest.raises(InputError, match="seed"):
        ExploreSpecIn(seed=-1).check()
    with pytest.raises(InputError, match="touch_guard"):
        ExploreSpecIn(touch_guard=True).check()  # the body guard is on by default
    ExploreSpecIn(touch_guard=True, body_guard=False).check()
    with pytest.raises(InputError, match="reverse_blind"):
        ExploreSpecIn(reverse_blind=-1).check()
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(InputError, match="guard_turn_hold"):
            ExploreSpecIn(guard_turn_hold=bad).check()
    with pytest.raises(InputError, match="turn_room"):
        ExploreSpecIn(turn_room=True, body_guard=False, pivot_guard=False).check()
    ExploreSpecIn(turn_room=True, pivot_strict=True, guard_turn_hold=1.0).check()
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(InputError, match="ban_s"):
            ExploreSpecIn(ban_s=bad).check()
    ExploreSpecIn(ban_s=0.0).check()
    for bad in (0.0, -0.1, 0.5, math.inf, math.nan):  # backing farther than RELEASE_MAX_M
        with pytest.raises(InputError, match="release_unknown_m"):
            ExploreSpecIn(arm_release=True, release_unknown_m=bad).check()
    ExploreSpecIn(arm_release=True, release_unknown_m=0.1).check()
    for bad in (0.0, 19.0, 101.0, math.inf, math.nan):  # past the joint's stop, or too narrow
        with pytest.raises(InputError, match="sense_amp_deg"):
            ExploreSpecIn(sense_amp_deg=bad).check()
    ExploreSpecIn(sense_amp_deg=75.0).check()
    for bad in (0.0, -8.0, 91.0, math.inf, math.nan):
        with pytest.raises(InputError, match="jam_outside_deg"):
            ExploreSpecIn(jam_outside_deg=bad).check()
    ExploreSpecIn(jam_outside_deg=8.0, held_wait=True).check()
    for bad in (0.0, -1.0, 181.0, math.nan):
        with pytest.raises(InputError, match="ahead_deg"):
            ExploreSpecIn(ahead_deg=bad).check()
    for bad in (0.0, math.inf):
        with pytest.raises(InputError, match="recovery_stall_rad"):
            ExploreSpecIn(recovery_stall_rad=bad).check()
    ExploreSpecIn(ahead_deg=180.0, recovery_stall_rad=1.0, hold_near=True).check()
    with pytest.raises(InputError, match="egress"):
        run_explore(ExploreSpecIn(course="figure8"), CFG)


@pytest.mark.parametrize("wall_y", [0.19, 0.6])
def test_guarded_recovery_turns_in_place_only_clear_of_touched_cells(wall_y):
    """With ``guard_recovery`` the recovery's turn in place goes through the pivot guard's
    swept check without its held direction: beside a wall 0.19 m from the body centre
    (0.05 m off its side) any turn swings a front corner into it within the check's
    0.4 s and is not made; 0.6 m off, the turn goes out as asked."""
    world = WorldModel(CFG, GridGeometry(0.025, -2.0, -2.0, 160, 160))
    world.mark_free(np.arange(world.geometry.size), -3.0)
    x = np.linspace(-1.0, 1.0, 81)
    for _ in range(2):
        world.add_contact_points(0.0, x, np.full_like(x, wall_y))
    stack, _ = build_explore_stack(CFG, world, ExploreSpecIn(guard_recovery=True,
                                                             reverse_blind=3))
    assert stack.recovery_guarded and stack.guard.params.reverse_blind_cells == 3
    state = RobotState(10.0, Pose2(0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    for w in (0.6, -0.6):
        out = stack._pivot_check(state, Command(0.0, w))
        assert (out.v_mps, out.omega_radps) == ((0.0, 0.0) if wall_y < 0.3 else (0.0, w))
    drive = Command(0.08, 0.2)  # not a turn in place: left to the body guard
    assert stack._pivot_check(state, drive) == drive


def test_frontier_goals_choose_keep_and_ban():
    course = load_course("maze-deadend")
    world = WorldModel(CFG, course.grid_geometry(CFG.grid.resolution_m, 0.5))
    s = course.start
    world.mark_footprint(Pose2(s.x_m, s.y_m, s.yaw_rad))
    g = world.geometry
    jy, jx = np.mgrid[:g.ny, :g.nx]
    cx, cy = g.cell_centre(jx.ravel(), jy.ravel())
    patch = (cx > 0.2) & (cx < 1.6) & (cy > 0.2) & (cy < 0.8)  # swept free, walls untouched
    world.mark_free(np.flatnonzero(patch), -3.0)
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    goals = FrontierGoals(world)
    g = goals.goal(s.x_m, s.y_m, 0.0, 0.0, field)
    assert g is not None and goals.current() == g and len(goals.history) == 1
    assert goals.goal(s.x_m, s.y_m, 0.0, 0.1, field) == g  # stands between re-choices
    goals.failed(PlanStatus.NO_PATH, g)
    assert goals.current() is None
    g2 = goals.goal(s.x_m, s.y_m, 0.0, 1.0, field)
    assert g2 is not None and math.hypot(g2[0] - g[0], g2[1] - g[1]) > goals.keep_m


@pytest.mark.parametrize("lift", [False, True])
def test_frontier_goals_lift_the_bans_when_every_frontier_is_banned(lift):
    course = load_course("maze-deadend")
    world = WorldModel(CFG, course.grid_geometry(CFG.grid.resolution_m, 0.5))
    s = course.start
    g = world.geometry
    jy, jx = np.mgrid[:g.ny, :g.nx]
    cx, cy = g.cell_centre(jx.ravel(), jy.ravel())
    world.mark_free(np.flatnonzero((cx > 0.2) & (cx < 0.9) & (cy > 0.2) & (cy < 0.7)), -3.0)
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    goals = FrontierGoals(world, lift_bans=lift)
    banned = []
    t = 0.0
    while (goal := goals.goal(s.x_m, s.y_m, 0.0, t, field)) is not None and len(banned) < 50:
        banned.append(goal)
        goals.failed(PlanStatus.NO_PATH, goal)
        t += 1.0
        if lift and goals.bans_lifted:
            break
    assert len(banned) >= 2
    if lift:  # every frontier was banned once: the bans went, and a goal is chosen again
        assert goals.bans_lifted == 1 and goal is not None
    else:
        assert goal is None and goals.bans_lifted == 0


def _trial(name: str, seed: int, limit_s: float):
    res = run_explore(ExploreSpecIn(course=name, seed=seed, time_limit_s=limit_s), CFG)
    m = res.metrics
    d = m.to_json_dict()
    assert set(d["explore"]) >= {"reached_egress", "time_to_egress_s", "shortest_egress_m",
                                 "path_ratio", "explored_area_m2", "contacts_per_m",
                                 "arm_jammed_s"}
    assert m.explored_area_m2 > 0 and len(res.goals) > 0
    assert 0.0 <= m.arm_jammed_s <= res.sim_time_s
    return res


@pytest.mark.parametrize("name,seed,limit_s", [("maze-deadend", 4, 60.0),
                                               ("room-clutter", 25, 45.0),
                                               ("dogleg-rubble", 25, 70.0)])
def test_explore_reaches_the_egress(name, seed, limit_s):
    res = _trial(name, seed, limit_s)
    m = res.metrics
    assert res.end == "egress" and m.success and m.reached_egress
    assert point_in_polygon(res.true_xy[-1:, 1:], res.course.egress)[0]
    assert 0 < m.time_to_egress_s <= limit_s
    assert m.path_ratio is not None and m.path_ratio >= 0.95
    assert np.isfinite(m.base.contacts_per_m)
    assert res.metrics.base.body_collisions == 0


def _patch_world():
    course = load_course("maze-deadend")
    world = WorldModel(CFG, course.grid_geometry(CFG.grid.resolution_m, 0.5))
    s = course.start
    world.mark_footprint(Pose2(s.x_m, s.y_m, s.yaw_rad))
    g = world.geometry
    jy, jx = np.mgrid[:g.ny, :g.nx]
    cx, cy = g.cell_centre(jx.ravel(), jy.ravel())
    world.mark_free(np.flatnonzero((cx > 0.2) & (cx < 1.6) & (cy > 0.2) & (cy < 0.8)), -3.0)
    return world, cx, cy


def test_committed_goal_is_kept_until_no_longer_a_frontier():
    world, cx, cy = _patch_world()
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    committed = FrontierGoals(world, commit=True, switch_ratio=1.0)
    eager = FrontierGoals(world, commit=False, switch_ratio=1.0)  # any better one wins
    here, there = (0.45, 0.5), (1.4, 0.5)
    g = committed.goal(*here, 0.0, 0.0, field)
    assert g is not None and eager.goal(*here, 0.0, 0.0, field) == g
    # the robot moved elsewhere: a re-choice (period_s later) prefers another frontier ...
    g_eager = eager.goal(*there, 0.0, 2.5, field)
    assert g_eager is not None and g_eager != g  # (so the scenario can tell them apart)
    # ... but the committed goal is still a frontier: kept
    assert committed.goal(*there, 0.0, 2.5, field) == g
    # the ground around it becomes known: no longer a frontier, another goal is chosen
    near = np.hypot(cx - g[0], cy - g[1]) <= committed.keep_m + 0.15
    world.mark_free(np.flatnonzero(near), -3.0)
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    g2 = committed.goal(*there, 0.0, 5.0, field)
    assert g2 is not None and math.hypot(g2[0] - g[0], g2[1] - g[1]) > committed.keep_m


@pytest.mark.parametrize("hold", [False, True])
def test_a_goal_nearer_than_min_distance_is_held_with_hold_near(hold):
    """Between ``reach_m`` (reached) and ``min_distance_m`` (candidates start) the current
    goal is no candidate: a periodic re-choice there drops it unless ``hold_near``, which
    keeps it while it is a frontier — and lets it go once its ground is known."""
    world, cx, cy = _patch_world()
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    goals = FrontierGoals(world, hold_near=hold, switch_ratio=1.0)
    assert goals.reach_m < 0.3 < goals.params.min_distance_m
    g = goals.goal(0.45, 0.5, 0.0, 0.0, field)
    assert g is not None
    ang = math.atan2(0.5 - g[1], 0.45 - g[0])
    at = (g[0] + 0.3 * math.cos(ang), g[1] + 0.3 * math.sin(ang))  # 0.3 m short of it
    g2 = goals.goal(*at, 0.0, 2.5, field)  # a periodic re-choice (period_s = 2)
    assert g2 is not None and (g2 == g) == hold
    world.mark_free(np.flatnonzero(np.hypot(cx - g[0], cy - g[1]) <= goals.keep_m + 0.15),
                    -3.0)
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    g3 = goals.goal(*at, 0.0, 5.0, field)
    assert g3 is not None and math.hypot(g3[0] - g[0], g3[1] - g[1]) > goals.keep_m


@pytest.mark.parametrize("heading", [0.0, math.pi])
def test_near_frontiers_ahead_are_pushed_out_to_min_distance_with_ahead_rad(heading):
    """0.1 m from the east edge of the known patch: the east frontier is nearer than
    ``min_distance_m``, so no candidate without ``ahead_rad``; with it, facing east, the goal
    is the point ``min_distance_m`` out along the bearing to it (beyond the frontier, in the
    unknown); facing west the same frontier is behind and not taken."""
    world, _, _ = _patch_world()
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    here = (1.5, 0.5)
    plain = FrontierGoals(world)
    ahead = FrontierGoals(world, ahead_rad=math.radians(80.0))  # its targets lie at +-65 deg
    d_min = ahead.params.min_distance_m
    for goals in (plain, ahead):
        goals.heading_rad = heading
    g_plain = plain.goal(*here, 0.0, 0.0, field)
    g = ahead.goal(*here, 0.0, 0.0, field)
    assert g_plain is not None and g is not None
    state = world.occupancy.state()
    geo = world.geometry

    def unknown(p):
        ix, iy = geo.world_to_cell(np.array([p[0]]), np.array([p[1]]))
        return state[int(iy[0]), int(ix[0])] not in (FREE, OCCUPIED)

    assert not unknown(g_plain)  # a frontier cell, min_distance_m or more (path) away
    if heading == 0.0:
        assert math.hypot(g[0] - here[0], g[1] - here[1]) == pytest.approx(d_min)
        assert abs(math.atan2(g[1] - here[1], g[0] - here[0])) <= math.radians(80.0)
        assert g[0] > 1.6 and unknown(g)  # past the patch's east edge
    else:
        assert g == g_plain


@pytest.mark.parametrize("blocked", [False, True])
def test_a_stall_plans_a_maneuver_along_the_path_else_the_trail_recovery(blocked):
    """``maneuver``: a body stalled for the recovery's ``stall_s`` on a path gets a planned
    maneuver toward the path ahead (the recovery's trail is not used and the goal stays);
    when the way along the path is touched shut, the trail recovery runs as before."""
    world = WorldModel(CFG, GridGeometry(0.025, -2.0, -2.0, 160, 160))
    world.mark_free(np.arange(world.geometry.size), -3.0)
    if blocked:  # a touched wall across the way 0.35 m ahead
        y = np.linspace(-1.5, 1.5, 121)
        for _ in range(2):
            world.add_contact_points(0.0, np.full_like(y, 0.45), y)
    stack, _ = build_explore_stack(CFG, world, ExploreSpecIn(maneuver=True))
    assert stack.maneuver is not None
    with pytest.raises(InputError, match="guard_recovery"):
        ExploreSpecIn(maneuver=True, guard_recovery=False).check()
    with pytest.raises(InputError, match="guarded trail recovery"):
        build_explore_stack(CFG, world, ExploreSpecIn(maneuver=True, guard_recovery=False))
    stack.path_guide = PathGuide(np.array([[-0.5, 0.0], [0.5, 0.0], [0.5, 1.5]]), False,
                                 0.0, 0.0)
    limit = SpeedLimit(0.2, "m3", "policy")
    trail = [Pose2(-0.02 * i, 0.0, 0.0) for i in range(15, 0, -1)]  # came from the west
    t = 0.0
    for p in trail:
        stack._recover(t, p, Command(0.2, 0.0), limit)
        t += 0.1
    here = Pose2(0.0, 0.0, 0.0)
    sources = set()
    while t < 12.0:
        cmd, lim = stack._recover(t, here, Command(0.2, 0.0), limit)
        sources.add(lim.source)
        if lim.source != "m3":
            break
        t += 0.05
    if blocked:
        assert sources == {"m3", "recovery"} and stack.maneuvers["no_plan"] == 1
        assert cmd.v_mps <= 0.0  # back along the trail (it lies behind the body)
    else:
        assert sources == {"m3", "maneuver"} and stack.maneuvers["planned"] == 1
        assert not stack.recovery.active and stack._maneuver_run is not None
        assert cmd.v_mps > 0.0 or cmd.omega_radps != 0.0
    # stall_s (4 s) after the last pose more than stall_m (5 cm) away (t = 1.2 s)
    assert 5.2 <= t <= 5.5


def test_ban_s_hold_near_and_stall_rad_reach_the_stack():
    course = load_course("maze-deadend")
    world = WorldModel(CFG, course.grid_geometry(CFG.grid.resolution_m, 0.5))
    for ban in (30.0, 10.0):
        stack, goals = build_explore_stack(CFG, world, ExploreSpecIn(ban_s=ban))
        try:
            assert goals.ban_s == ban
        finally:
            stack.close()
    for hold, stall_rad in ((False, None), (True, 1.0)):
        spec = ExploreSpecIn(hold_near=hold, recovery_stall_rad=stall_rad)
        stack, goals = build_explore_stack(CFG, world, spec)
        try:
            assert goals.hold_near is hold
            assert stack.recovery is not None
            assert stack.recovery.params.stall_rad == stall_rad
        finally:
            stack.close()


@pytest.mark.parametrize("triangulate", [False, True])
def test_mid_arm_triangulation_reaches_the_stack(triangulate):
    """The option builds the stack's locator (or none: the straight arm's point), and a
    standing mount's one stall line gives that point either way."""
    from tacplan.maps.mid_arm import MidArmLocator
    from tacplan.types import TactileSample
    course = load_course("maze-deadend")
    world = WorldModel(CFG, course.grid_geometry(CFG.grid.resolution_m, 0.5))
    stack, _ = build_explore_stack(CFG, world, ExploreSpecIn(mid_arm_triangulate=triangulate))
    try:
        assert isinstance(stack._mid_locator, MidArmLocator) == triangulate
        s = course.start
        pose = Pose2(s.x_m, s.y_m, s.yaw_rad)
        n = len(world.contacts)
        stack._mark_mid_arm(0.1, pose, [TactileSample(0.1, 1, 0.0, 0.5, 0.2)])
        c = world.contacts[n]
        th = s.yaw_rad + 0.2
        mx, my = stack._kin.mount_world(pose)
        d = 0.9 * CFG.tentacle.arm_length_m
        assert (c.x_m, c.y_m) == pytest.approx((mx + d * math.cos(th), my + d * math.sin(th)))
    finally:
        stack.close()


@pytest.mark.parametrize("ban_reached", [False, True])
def test_a_goal_reached_while_still_a_frontier_is_banned_with_ban_reached(ban_reached):
    """The robot stands within reach of its goal and the goal's ground is still unknown
    (the arm could not clear it): with ``ban_reached`` it is banned, and back where it
    chose it the robot gets another goal; without, it gets the same goal again there."""
    world, _, _ = _patch_world()
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    goals = FrontierGoals(world, ban_reached=ban_reached, switch_ratio=1.0)
    g = goals.goal(0.45, 0.5, 0.0, 0.0, field)
    assert g is not None
    # drive to within reach of it: the same map, so it is still a frontier
    ang = math.atan2(0.5 - g[1], 0.45 - g[0])
    at = (g[0] + 0.2 * math.cos(ang), g[1] + 0.2 * math.sin(ang))
    g2 = goals.goal(*at, 0.0, 1.0, field)
    banned = [b[:2] for b in goals._bans]
    assert banned == ([g] if ban_reached else [])
    assert g2 is not None and math.hypot(g2[0] - g[0], g2[1] - g[1]) > goals.keep_m
    g3 = goals.goal(0.45, 0.5, 0.0, 4.0, field)  # back at the start, a re-choice later
    assert g3 is not None
    assert (math.hypot(g3[0] - g[0], g3[1] - g[1]) > goals.keep_m) == ban_reached


def _decided(goals: FrontierGoals, here, t_s: float, field) -> tuple[float, float] | None:
    """Call ``goals`` until its background search has been decided on (≤ 10 s)."""
    t_end = time.monotonic() + 10.0
    while True:
        g = goals.goal(*here, 0.0, t_s, field)
        if not goals.searching:
            return g
        assert time.monotonic() < t_end, "the background search never finished"
        time.sleep(0.005)


@pytest.mark.parametrize("ahead_deg", [None, 80.0])
def test_a_background_search_chooses_as_the_search_at_once_on_the_map_it_was_given(
        ahead_deg):
    """On a robot the frontier search runs in a thread on a snapshot of the map: held until
    the map has changed under it, it still decides exactly as the search at once did on the
    map of the call (goal, frontiers, history), and later choices and bans agree too."""
    world, cx, cy = _patch_world()
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    ahead = None if ahead_deg is None else math.radians(ahead_deg)
    now = FrontierGoals(world, ahead_rad=ahead)
    bg = FrontierGoals(world, ahead_rad=ahead, background=True)
    release = threading.Event()
    search = bg._search

    def held(*args):
        assert release.wait(10.0)
        return search(*args)

    bg._search = held
    here = (1.5, 0.5)
    try:
        for g in (now, bg):
            g.heading_rad = 0.0
        want = now.goal(*here, 0.0, 0.0, field)
        assert want is not None
        assert bg.goal(*here, 0.0, 0.0, field) is None and bg.searching  # not decided yet
        assert bg.goal(*here, 0.0, 0.01, field) is None and bg.searching  # one at a time
        # the corridor east of the patch becomes known while the search waits
        world.mark_free(np.flatnonzero((cx >= 1.6) & (cx < 3.0) & (cy > 0.2) & (cy < 0.8)),
                        -3.0)
        release.set()
        assert _decided(bg, here, 0.02, field) == want
        assert bg.history == now.history and bg.last_frontiers == now.last_frontiers
        # the next choice on the changed map, after a failed plan: the same again
        field2 = CostField(world.geometry, world.occupancy.state(),
                           params=CostParams(inflation_m=0.16))
        for g in (now, bg):
            g.failed(PlanStatus.NO_PATH, want)
        want2 = now.goal(*here, 0.0, 1.0, field2)
        assert _decided(bg, here, 1.0, field2) == want2 and want2 != want
        assert [h[1:] for h in bg.history] == [h[1:] for h in now.history]
    finally:
        release.set()
        bg.close()


def test_a_goal_banned_while_the_background_search_runs_is_not_chosen_from_it():
    """A plan to a goal fails (banned) while a background search, started before, runs:
    its result must not bring the goal back; the choice is the one the search at once makes
    with the ban in place."""
    world, _, _ = _patch_world()
    field = CostField(world.geometry, world.occupancy.state(),
                      params=CostParams(inflation_m=0.16))
    here = (0.45, 0.5)
    first = FrontierGoals(world).goal(*here, 0.0, 0.0, field)  # what any search picks first
    assert first is not None
    now = FrontierGoals(world)
    now.failed(PlanStatus.NO_PATH, first)
    want = now.goal(*here, 0.0, 0.0, field)
    assert want is not None and math.hypot(want[0] - first[0], want[1] - first[1]) > now.keep_m
    bg = FrontierGoals(world, background=True)
    release = threading.Event()
    search = bg._search
    bg._search = lambda *a: (release.wait(10.0), search(*a))[1]
    try:
        assert bg.goal(*here, 0.0, 0.0, field) is None and bg.searching
        bg.failed(PlanStatus.NO_PATH, first)  # while it runs, on bans without it
        release.set()
        assert _decided(bg, here, 0.01, field) == want
    finally:
        release.set()
        bg.close()
