"""The body guard (tacplan.local.body_guard): its swept check against a brute-force oracle,
and its choice of command."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.local.body_guard import BodyGuard, GuardParams, rollout
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2

CFG = load_config(None)
RC = CFG.robot
TC = CFG.tentacle


def _guard(params: GuardParams | None = None) -> BodyGuard:
    world = WorldModel(CFG, GridGeometry(0.025, -2.0, -2.0, 160, 160))
    return BodyGuard(world, RC.length_m, RC.width_m, RC.accel_max_mps2,
                     (TC.mount_x_m, TC.mount_y_m), TC.arm_length_m, math.radians(100.0),
                     params)


def _free_all(guard: BodyGuard) -> None:
    guard.world.mark_free(np.arange(guard.world.geometry.size), -3.0)


def _swept(guard: BodyGuard, pose: Pose2, v: float, w: float, cx: np.ndarray,
           cy: np.ndarray) -> np.ndarray:
    """Which of the points ``(cx, cy)`` lie in the grown box at some rollout pose and not
    at the start pose: brute force, pose by pose."""
    px, py, pth = rollout(pose, 0.0, 0.0, v, w, guard.params.hold_s, guard.accel_mps2,
                          guard.params.alpha_radps2)

    def inside(x, y, yaw):
        dx, dy = cx - x, cy - y
        c, s = math.cos(yaw), math.sin(yaw)
        return (np.abs(dx * c + dy * s) <= guard.hl) & (np.abs(-dx * s + dy * c) <= guard.hw)

    hit = np.zeros(len(cx), bool)
    for x, y, yaw in zip(px, py, pth, strict=True):
        hit |= inside(x, y, yaw)
    return hit & ~inside(pose.x_m, pose.y_m, pose.yaw_rad)


def _oracle_occupied(guard: BodyGuard, pose: Pose2, v: float, w: float) -> int:
    """Occupied swept cells (:func:`_swept`), by brute force over every cell of the grid."""
    g = guard.world.geometry
    occ = guard.world.occupancy
    jy, jx = np.nonzero(occ.logodds > occ.l_occupied)
    cx, cy = g.cell_centre(jx, jy)
    return int(np.count_nonzero(_swept(guard, pose, v, w, cx, cy)))


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi),
       st.lists(st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)), min_size=1,
                max_size=12))
def test_swept_check_counts_occupied_cells_like_brute_force(v, w, yaw, points):
    guard = _guard()
    _free_all(guard)
    xs, ys = np.array(points).T
    guard.world.add_contact_points(0.0, xs, ys)
    guard.world.add_contact_points(0.0, xs, ys)  # twice: l_hit above the occupied level
    pose = Pose2(0.0, 0.0, yaw)
    c = guard.check(pose, v, w)
    assert c.occupied == _oracle_occupied(guard, pose, v, w)
    assert c.unknown == 0


def test_a_wall_beside_the_body_blocks_turning_in_place_but_not_driving_along_it():
    guard = _guard()
    _free_all(guard)
    # a wall 0.2 m to the left of the body centre, parallel to the heading
    x = np.linspace(-1.0, 1.0, 81)
    guard.world.add_contact_points(0.0, x, np.full_like(x, 0.2))
    guard.world.add_contact_points(0.0, x, np.full_like(x, 0.2))
    pose = Pose2(0.0, 0.0, 0.0)
    assert guard.safe(guard.check(pose, 0.2, 0.0))
    turn = guard.check(pose, 0.0, 1.2)
    assert turn.occupied > 0 and not guard.safe(turn)
    res = guard.filter(0.0, pose, 0.0, 0.0, 0.0, 1.2)
    assert res.changed  # the wanted turn is not sent
    assert guard.safe(guard.check(pose, res.v_mps, res.omega_radps))


def test_unknown_ground_the_arm_can_reach_blocks_until_sensed_for_a_while():
    guard = _guard(GuardParams(sense_wait_s=1.0))
    pose = Pose2(0.0, 0.0, 0.0)
    guard.world.mark_footprint(pose)  # only the footprint is known
    c = guard.check(pose, 0.3, 0.0)
    assert c.occupied == 0 and c.unknown > guard.params.unknown_cells
    first = guard.filter(0.0, pose, 0.0, 0.0, 0.3, 0.0)
    assert (first.v_mps, first.omega_radps) != (0.3, 0.0)
    later = guard.filter(1.5, pose, 0.0, 0.0, 0.3, 0.0)
    assert (later.v_mps, later.omega_radps) == (0.3, 0.0) and not later.changed


def test_confirmed_free_ground_passes_the_wanted_command_unchanged():
    guard = _guard()
    _free_all(guard)
    res = guard.filter(0.0, Pose2(0.3, -0.2, 1.0), 0.1, 0.0, 0.25, -0.6)
    assert (res.v_mps, res.omega_radps, res.changed, res.backoff) == (0.25, -0.6, False,
                                                                      False)


def test_boxed_in_the_guard_sends_only_what_keeps_clear():
    guard = _guard()
    _free_all(guard)
    # contacts all round just outside the grown box (0.255 x 0.17 m half sizes): no
    # translation keeps clear of them, at most a slight turn
    u = np.linspace(-1.0, 1.0, 60)
    hx, hy = guard.hl + 0.02, guard.hw + 0.02
    xs = np.concatenate([hx * u, hx * u, np.full_like(u, hx), np.full_like(u, -hx)])
    ys = np.concatenate([np.full_like(u, hy), np.full_like(u, -hy), hy * u, hy * u])
    for _ in range(2):
        guard.world.add_contact_points(0.0, xs, ys)
    pose = Pose2(0.0, 0.0, 0.0)
    res = guard.filter(0.0, pose, 0.0, 0.0, 0.3, 0.5)
    assert res.changed and not res.backoff and res.v_mps == 0.0
    assert abs(res.omega_radps) <= 0.25 * 0.5
    assert _oracle_occupied(guard, pose, res.v_mps, res.omega_radps) == 0
    for v, w in ((0.3, 0.5), (0.1, 0.0), (-0.06, 0.0), (0.0, 1.2)):
        assert not guard.safe(guard.check(pose, v, w))


def _every_cell(guard: BodyGuard) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The centres and log-odds of every cell of the guard's grid (flat, row-major)."""
    g = guard.world.geometry
    jy, jx = np.mgrid[:g.ny, :g.nx]
    jy, jx = jy.ravel(), jx.ravel()
    cx, cy = g.cell_centre(jx, jy)
    return cx, cy, guard.world.occupancy.logodds[jy, jx]


def _oracle_blind(guard: BodyGuard, pose: Pose2, v: float, w: float) -> int:
    """Unknown swept cells out of the arm's reach, by brute force over the grid."""
    occ = guard.world.occupancy
    cx, cy, lo = _every_cell(guard)
    swept = _swept(guard, pose, v, w, cx, cy)
    unknown = swept & (lo >= occ.l_free) & (lo <= occ.l_occupied)
    return int(np.count_nonzero(unknown & ~_reach(guard, pose, cx, cy)))


def _reach(guard: BodyGuard, pose: Pose2, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """Which of the points ``(cx, cy)`` the arm can reach from ``pose``: within its length
    of the mount and its joint limit of the heading, point by point."""
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    mx = pose.x_m + c * guard.mount_xy_m[0] - s * guard.mount_xy_m[1]
    my = pose.y_m + s * guard.mount_xy_m[0] + c * guard.mount_xy_m[1]
    bearing = np.array([math.remainder(b - pose.yaw_rad, 2 * math.pi)
                        for b in np.arctan2(cy - my, cx - mx)])
    return (np.hypot(cx - mx, cy - my) <= guard.reach_m) & \
        (np.abs(bearing) <= guard.joint_limit_rad)


def _trail(guard: BodyGuard, yaw: float, length_m: float) -> Pose2:
    """The body drove ``length_m`` straight along ``yaw`` to the origin: its footprints
    are known ground, nothing else is."""
    for s in np.arange(-length_m, 1e-9, 0.01):
        guard.world.mark_footprint(Pose2(s * math.cos(yaw), s * math.sin(yaw), yaw))
    return Pose2(0.0, 0.0, yaw)


@settings(max_examples=20, deadline=None)
@given(st.floats(-0.12, 0.12), st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi),
       st.floats(0.0, 0.6))
def test_blind_cells_of_a_motion_match_brute_force(v, w, yaw, trail_m):
    guard = _guard()
    pose = _trail(guard, yaw, trail_m)
    assert guard.check(pose, v, w).blind == _oracle_blind(guard, pose, v, w)


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi),
       st.sampled_from([0.0, 0.05]), st.floats(0.0, 0.6),
       st.lists(st.tuples(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7)), max_size=10))
def test_every_field_of_the_swept_check_matches_brute_force(v, w, yaw, grow, trail_m,
                                                             points):
    """Known ground (a trail), unknown ground and contacts mixed, with and without grown
    contacts: occupied, unknown, the unknown cells' centres, blind and the occupied side
    of :meth:`BodyGuard.check`, against every cell of the grid pose by pose."""
    guard = _guard(GuardParams(grow_m=grow))
    pose = _trail(guard, yaw, trail_m)
    if points:
        xs, ys = np.array(points).T
        for _ in range(2):
            guard.world.add_contact_points(0.0, xs, ys)
    c = guard.check(pose, v, w)
    occ = guard.world.occupancy
    cx, cy, lo = _every_cell(guard)
    touched = lo > occ.l_occupied
    if grow > 0 and touched.any():  # unconfirmed cells within grow of a contact
        tx, ty = cx[touched], cy[touched]
        d2 = ((cx[:, None] - tx[None]) ** 2 + (cy[:, None] - ty[None]) ** 2).min(axis=1)
        touched |= (d2 <= grow ** 2 + 1e-12) & (lo >= occ.l_free)
    swept = _swept(guard, pose, v, w, cx, cy)
    occupied = swept & touched
    unknown = swept & (lo >= occ.l_free) & ~occupied
    reach = _reach(guard, pose, cx, cy)
    assert c.occupied == int(occupied.sum())
    assert c.unknown == int((unknown & reach).sum())
    assert c.blind == int((unknown & ~reach).sum())
    want = np.column_stack([cx[unknown & reach], cy[unknown & reach]])
    got = np.asarray(c.unknown_xy).reshape(-1, 2)
    assert sorted(map(tuple, np.round(got, 9))) == sorted(map(tuple, np.round(want, 9)))
    if occupied.any():
        c0, s0 = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        lateral = -(cx[occupied] - pose.x_m) * s0 + (cy[occupied] - pose.y_m) * c0
        assert c.occupied_side_m == pytest.approx(float(lateral.mean()), abs=1e-9)
    else:
        assert c.occupied_side_m == 0.0


def test_reversing_goes_only_over_ground_the_body_has_stood_on():
    guard = _guard(GuardParams(reverse_blind_cells=3))
    pose = _trail(guard, 0.0, 0.6)
    back = guard.check(pose, -0.06, 0.0)
    assert back.occupied == 0 and guard.reverse_ok(back) and guard.safe(back, -0.06)
    # turned a quarter round on the spot: behind the body now is ground never stood on
    turned = Pose2(0.0, 0.0, 0.5 * math.pi)
    guard.world.mark_footprint(turned)
    back = guard.check(turned, -0.06, 0.0)
    assert back.occupied == 0 and back.blind > 3
    assert not guard.reverse_ok(back) and not guard.safe(back, -0.06)
    assert guard.safe(back)  # the same cells driving forward: the arm can sense those
    res = guard.filter(0.0, turned, 0.0, 0.0, -0.06, 0.0)
    assert res.changed and res.v_mps >= 0.0
    # without the rule (the default) the blind back-off passes
    assert _guard().reverse_ok(back)


def _corner_ahead_right(guard: BodyGuard) -> Pose2:
    """A touched block whose corner the body's right front would graze driving straight
    on (free ground everywhere else): the body at the origin facing +x."""
    _free_all(guard)
    x, y = np.meshgrid(np.linspace(0.27, 0.6, 14), np.linspace(-0.45, -0.12, 14))
    for _ in range(2):
        guard.world.add_contact_points(0.0, x.ravel(), y.ravel())
    return Pose2(0.0, 0.0, 0.0)


def test_occupied_side_is_the_mean_lateral_offset_of_the_occupied_cells():
    guard = _guard()
    pose = _corner_ahead_right(guard)
    c = guard.check(pose, 0.3, 0.0)
    assert c.occupied > 0 and c.occupied_side_m < -0.1  # on the right
    mirrored = guard.check(Pose2(0.0, -0.57, 0.0), 0.3, 0.0)  # below it: on the left
    assert mirrored.occupied > 0 and mirrored.occupied_side_m > 0.0


def test_a_refused_straight_line_is_offered_turns_away_from_what_blocks_it_first():
    plain = _guard()
    assert all(w == 0.0 for _, w in plain.candidates(0.3, 0.0, -0.1))
    guard = _guard(GuardParams(turn_radps=0.6))
    for side in (-0.1, 0.1):
        cands = guard.candidates(0.3, 0.0, side)
        turns = [w for _, w in cands if w != 0.0]
        assert set(turns) == {0.6, -0.6, 0.3, -0.3}
        assert math.copysign(1.0, turns[0]) == -math.copysign(1.0, side)
        for v, w in cands:  # at each speed and rate, the turn away comes first
            if w * side < 0:
                assert cands.index((v, w)) < cands.index((v, -w))
    with pytest.raises(InputError, match="turn_radps"):
        GuardParams(turn_radps=0.0)


def test_a_corner_in_front_the_plain_guard_backs_off_the_turning_one_turns_clear():
    plain = _guard()
    pose = _corner_ahead_right(plain)
    res = plain.filter(0.0, pose, 0.0, 0.0, 0.3, 0.0)
    assert res.changed and res.omega_radps == 0.0
    turning = _guard(GuardParams(turn_radps=0.6))
    _corner_ahead_right(turning)
    res = turning.filter(0.0, pose, 0.0, 0.0, 0.3, 0.0)
    assert res.changed and res.omega_radps != 0.0 and not res.backoff
    assert _oracle_occupied(turning, pose, res.v_mps, res.omega_radps) == 0


def test_the_probe_is_sensed_then_taken_after_the_wait():
    """The wanted straight line meets the touched corner; every way round is only
    unconfirmed (the body knows its footprint and the corner): with ``probe_wait`` the
    sensing is aimed at the nearest of them, and after ``sense_wait_s`` of wanting it the
    guard takes it."""
    guard = _guard(GuardParams(turn_radps=0.6, probe_wait=True, sense_wait_s=1.0))
    pose = Pose2(0.0, 0.0, 0.0)
    guard.world.mark_footprint(pose)
    x, y = np.meshgrid(np.linspace(0.27, 0.6, 14), np.linspace(-0.45, -0.12, 14))
    for _ in range(2):
        guard.world.add_contact_points(0.0, x.ravel(), y.ravel())
    first = guard.filter(0.0, pose, 0.0, 0.0, 0.3, 0.0)
    probe = first.sense
    assert probe is not None and first.sensed is probe
    assert probe.occupied == 0 and probe.unknown > guard.params.unknown_cells
    sent = guard.check(pose, first.v_mps, first.omega_radps)  # meanwhile: a safe one
    assert sent.occupied == 0 and sent.unknown <= guard.params.unknown_cells
    later = guard.filter(1.2, pose, 0.0, 0.0, 0.3, 0.0)
    assert later.changed and not later.backoff and later.sense is not None
    assert (later.v_mps, later.omega_radps) != (first.v_mps, first.omega_radps)
    took = guard.check(pose, later.v_mps, later.omega_radps)
    assert took.occupied == 0 and took.unknown == probe.unknown  # the probe, unconfirmed
    plain = _guard(GuardParams(turn_radps=0.6, sense_wait_s=1.0))  # without probe_wait
    plain.world.mark_footprint(pose)
    for _ in range(2):
        plain.world.add_contact_points(0.0, x.ravel(), y.ravel())
    for t in (0.0, 1.2, 2.4):
        res = plain.filter(t, pose, 0.0, 0.0, 0.3, 0.0)
        assert res.sense is None and (res.v_mps, res.omega_radps) == (first.v_mps,
                                                                      first.omega_radps)


def test_without_substitutes_the_wanted_command_goes_out_or_the_body_stops():
    """A planned maneuver's command: no creep, turn or back-off instead of it."""
    guard = _guard(GuardParams(turn_radps=0.6, sense_wait_s=1.0))
    pose = _corner_ahead_right(guard)
    blocked = guard.filter(0.0, pose, 0.0, 0.0, 0.3, 0.0, substitute=False)
    assert (blocked.v_mps, blocked.omega_radps, blocked.backoff) == (0.0, 0.0, False)
    assert blocked.changed and blocked.wanted.occupied > 0
    clear = guard.filter(0.1, pose, 0.0, 0.0, -0.06, 0.0, substitute=False)
    assert (clear.v_mps, clear.omega_radps, clear.changed) == (-0.06, 0.0, False)
    unknown = _guard(GuardParams(sense_wait_s=1.0))
    here = Pose2(0.0, 0.0, 0.0)
    unknown.world.mark_footprint(here)
    first = unknown.filter(0.0, here, 0.0, 0.0, 0.3, 0.0, substitute=False)
    assert (first.v_mps, first.omega_radps) == (0.0, 0.0)  # waits for the arm
    later = unknown.filter(1.5, here, 0.0, 0.0, 0.3, 0.0, substitute=False)
    assert (later.v_mps, later.omega_radps, later.changed) == (0.3, 0.0, False)


def _oracle_turn_clear(guard: BodyGuard, pose: Pose2, d: float, turn: float,
                       overshoot: float = 0.25) -> bool:
    """Brute force, cell by cell and pose by pose: no OCCUPIED cell centre lies in the grown
    box at a pose of the shift by ``d`` (1 cm apart) or of the turn through ``turn`` (and
    ``overshoot`` beyond it, 5° apart) at its end, and not in the box at ``pose``."""
    g = guard.world.geometry
    occ = guard.world.occupancy
    jy, jx = np.nonzero(occ.logodds > occ.l_occupied)
    cx, cy = g.cell_centre(jx, jy)
    c0, s0 = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)

    def inside(x, y, yaw):
        dx, dy = cx - x, cy - y
        c, s = math.cos(yaw), math.sin(yaw)
        return (np.abs(dx * c + dy * s) <= guard.hl) & (np.abs(-dx * s + dy * c) <= guard.hw)

    poses = []
    m = max(1, math.ceil(abs(d) / 0.01 - 1e-9))
    for i in range(1, m + 1):
        poses.append((pose.x_m + d * i / m * c0, pose.y_m + d * i / m * s0, pose.yaw_rad))
    ex, ey = (poses[-1][0], poses[-1][1]) if poses else (pose.x_m, pose.y_m)
    a = turn + math.copysign(overshoot, turn)
    k = max(2, math.ceil(abs(a) / math.radians(5.0)) + 1)
    for i in range(k):
        poses.append((ex, ey, pose.yaw_rad + a * i / (k - 1)))
    hit = np.zeros(len(cx), bool)
    for x, y, yaw in poses:
        hit |= inside(x, y, yaw)
    return not (hit & ~inside(pose.x_m, pose.y_m, pose.yaw_rad)).any()


@settings(max_examples=20, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi),
       st.lists(st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)), min_size=1,
                max_size=10))
def test_turn_room_is_the_least_shift_with_a_clear_turn_by_brute_force(yaw, turn, points):
    guard = _guard()
    _free_all(guard)
    xs, ys = np.array(points).T
    for _ in range(2):
        guard.world.add_contact_points(0.0, xs, ys)
    pose = Pose2(0.0, 0.0, yaw)
    got = guard.turn_room(pose, turn, max_m=0.3, step_m=0.03)
    short = math.remainder(turn, 2 * math.pi) + 0.0
    ways = [short, short - math.copysign(2 * math.pi, short)] if short else [0.0]
    lattice = [0.0] + [s * 0.03 * k for k in range(1, 11) for s in (-1, 1)]
    want = next(((d, math.copysign(1.0, w)) for d in lattice for w in ways
                 if _oracle_turn_clear(guard, pose, d, w)), None)
    if want is None:
        assert got is None
    else:
        assert got is not None and got[0] == pytest.approx(want[0]) and got[1] == want[1]


@settings(max_examples=40, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi),
       st.integers(0, 2 ** 32 - 1), st.sampled_from([None, 3]), st.sampled_from([0.0, 0.05]))
def test_turn_room_on_one_window_matches_a_sweep_per_candidate(yaw, turn, seed, rev, grow):
    """The search's shared window, its shift tallies over the lane's cells and its turn
    tallies over the touched cells near the turn give what a full :meth:`BodyGuard.sweep`
    per shift and per turn gives, on random maps with unknown ground, free ground and
    contacts around the body (and the grid's edge nearby)."""
    rng = np.random.default_rng(seed)
    guard = _guard(GuardParams(reverse_blind_cells=rev, grow_m=grow))
    g = guard.world.geometry
    x0, y0 = rng.uniform(-1.6, 1.6, 2)
    jy, jx = np.mgrid[0:g.ny, 0:g.nx]
    cx, cy = g.cell_centre(jx.ravel(), jy.ravel())
    blob = np.zeros(g.size, dtype=bool)
    for cxy, r in zip(rng.uniform(-0.6, 0.6, (6, 2)), rng.uniform(0.05, 0.4, 6), strict=True):
        blob |= np.hypot(cx - x0 - cxy[0], cy - y0 - cxy[1]) <= r
    guard.world.mark_free(np.flatnonzero(blob), -3.0)
    pts = np.array([x0, y0]) + rng.uniform(-0.55, 0.55, (int(rng.integers(0, 25)), 2))
    if len(pts):
        for _ in range(2):
            guard.world.add_contact_points(0.0, pts[:, 0], pts[:, 1])
    pose = Pose2(float(x0), float(y0), yaw)
    want = guard.turn_room(pose, turn, max_m=0.3, step_m=0.03, shared=False)
    got = guard.turn_room(pose, turn, max_m=0.3, step_m=0.03)
    assert got == want


def test_a_nose_in_a_gap_backs_out_to_turn_and_only_over_known_ground():
    """Touched cells beside both front corners (the nose in a gap) block a turn in place
    either way; the room to turn is found by backing out — 0.15 m for cells 0.12 m ahead of
    the centre — and the turn is clear from there (brute force); with nothing behind the
    body ever stood on, there is no backward shift to take."""
    pts = np.array([[0.12, 0.185], [0.12, -0.185]])
    pose = Pose2(0.0, 0.0, 0.0)
    guard = _guard(GuardParams(reverse_blind_cells=3))
    _free_all(guard)
    for _ in range(2):
        guard.world.add_contact_points(0.0, pts[:, 0], pts[:, 1])
    for w in (1.2, -1.2):
        assert guard.check(pose, 0.0, w).occupied > 0
    for turn in (math.pi / 2, -math.pi / 2, math.pi):
        d, sign = guard.turn_room(pose, turn)
        assert d == pytest.approx(-0.15)
        assert _oracle_turn_clear(guard, pose, d, turn if sign * turn > 0 else
                                  turn - math.copysign(2 * math.pi, turn))
        assert not _oracle_turn_clear(guard, pose, -0.12, turn)
    assert guard.turn_room(pose, math.pi / 2, max_m=0.1) is None
    fresh = _guard(GuardParams(reverse_blind_cells=3))
    fresh.world.mark_footprint(pose)
    for _ in range(2):
        fresh.world.add_contact_points(0.0, pts[:, 0], pts[:, 1])
    assert fresh.turn_room(pose, math.pi / 2) is None


@pytest.mark.parametrize("hold", [None, 1.0])
def test_a_held_substitute_turn_does_not_swing_back_toward_the_touched_cell(hold):
    """A touched cell beside the front-left corner refuses the wanted left turn; the guard
    turns right instead. A little further right a left turn is safe again: without
    ``turn_hold_s`` the guard offers it (and the body swings back: to and fro), with it the
    right turn goes on until the wanted turn itself is safe."""
    guard = _guard(GuardParams(turn_radps=0.6, turn_hold_s=hold))
    _free_all(guard)
    for _ in range(2):
        guard.world.add_contact_points(0.0, np.array([0.2]), np.array([0.19]))
    ws = []
    for i, yaw_deg in enumerate((0.0, -5.0, -10.0, -15.0, -20.0)):
        pose = Pose2(0.0, 0.0, math.radians(yaw_deg))
        res = guard.filter(0.1 * i, pose, 0.0, 0.0, 0.0, 1.2)
        assert _oracle_occupied(guard, pose, res.v_mps, res.omega_radps) == 0
        ws.append(res.omega_radps)
    assert ws[0] < 0 and ws[1] < 0 and ws[-1] == 1.2  # right first; at -20° the wanted one
    assert _oracle_occupied(guard, Pose2(0.0, 0.0, math.radians(-10.0)), 0.0, 0.6) == 0
    if hold is None:
        assert ws[2] > 0  # a left turn again before the wanted one is safe
    else:
        assert ws[2] < 0 and ws[3] < 0
    with pytest.raises(InputError, match="turn_hold_s"):
        GuardParams(turn_hold_s=0.0)


def test_a_jammed_arm_confirms_nothing_so_the_body_keeps_to_known_ground():
    """``arm_jammed`` (the stack's jam watch, ``jam_blind``): a turn in place that swings
    the front corners over unconfirmed ground goes out with a free arm (after the sensing
    wait) but never while the arm is caught, whose substitutes sweep no unconfirmed cell;
    confirmed ground ahead passes unchanged either way."""
    pose = _trail(_guard(), 0.0, 0.6)

    def guard() -> BodyGuard:
        gd = _guard(GuardParams(sense_wait_s=1.0))
        _trail(gd, 0.0, 0.6)
        g = gd.world.geometry
        xs, ys = np.meshgrid(np.linspace(0.0, 0.8, 33), np.linspace(-0.16, 0.16, 14))
        ix, iy = g.world_to_cell(xs.ravel(), ys.ravel())
        gd.world.mark_free(np.unique(g.flat(ix, iy)), -3.0)  # the lane ahead: confirmed
        return gd

    free, jam = guard(), guard()
    jam.arm_jammed = True
    for gd in (free, jam):
        c = gd.check(pose, 0.2, 0.0)
        assert c.occupied == 0 and c.unknown == 0
        assert not gd.filter(0.0, pose, 0.0, 0.0, 0.2, 0.0).changed
    turn = free.check(pose, 0.0, 1.0)
    assert turn.occupied == 0 and turn.unknown > 0  # (and blind rear cells: allowed)
    got = [free.filter(t, pose, 0.0, 0.0, 0.0, 1.0) for t in (0.1, 1.0, 1.5)]
    assert not got[-1].changed  # sensed for the wait: it goes
    for t in (0.1, 1.0, 1.5, 3.0):
        res = jam.filter(t, pose, 0.0, 0.0, 0.0, 1.0)
        assert res.changed
        assert jam.check(pose, res.v_mps, res.omega_radps).unknown == 0


def test_a_held_arm_restarts_the_wait_for_unconfirmed_ground():
    """``arm_held`` (the stack's jam watch, ``held_wait``): a turn in place over more
    unconfirmed cells than ``unknown_cells`` goes out once it has been wanted for
    ``sense_wait_s`` with a free arm; while the arm is held it never does, and once freed
    the wait starts again from the last tick it was held."""
    gd = _guard(GuardParams(sense_wait_s=1.0))
    pose = _trail(gd, 0.0, 0.6)
    turn = gd.check(pose, 0.0, 1.0)
    assert turn.occupied == 0 and turn.unknown > gd.params.unknown_cells
    free = [gd.filter(t, pose, 0.0, 0.0, 0.0, 1.0).changed for t in (0.0, 0.5, 1.0)]
    assert free == [True, True, False]
    gd = _guard(GuardParams(sense_wait_s=1.0))
    _trail(gd, 0.0, 0.6)
    gd.arm_held = True
    assert all(gd.filter(t, pose, 0.0, 0.0, 0.0, 1.0).changed for t in (0.0, 0.5, 1.0, 3.0))
    gd.arm_held = False
    got = [gd.filter(t, pose, 0.0, 0.0, 0.0, 1.0).changed for t in (3.1, 3.6, 3.9, 4.1)]
    assert got == [True, True, True, False]


@pytest.mark.parametrize("w", [1.2, -1.2])
def test_a_turn_in_place_with_a_rounding_speed_is_never_stopped_by_a_still_substitute(w):
    """A policy's turn in place can carry v = 6.7e-17 m/s (1 - |e|/e0 rounded); its (v, 0)
    candidate was a stop that passed for a motion, and the guard took it with safe motions
    on offer (room-clutter seed 89 stood 10 s). Here the wanted turn swings a rear corner
    over unknown ground the arm cannot reach (the blind-cell bound refuses it) and driving
    ahead is clear: the guard moves the body."""
    v = 6.661338147750939e-17
    # one blind cell allowed: every turn to the wanted side is refused, and so is the
    # slow turn the other way (its rear corner, 2 cells), not the creep straight ahead
    guard = _guard(GuardParams(blind_cells=1, reverse_blind_cells=3, turn_radps=0.6,
                               probe_wait=True))
    assert not any(cw == 0.0 and abs(cv) < BodyGuard.STILL_V_MPS
                   for cv, cw in guard.candidates(v, w))
    _free_all(guard)
    g = guard.world.geometry
    ix, iy = np.meshgrid(np.arange(g.nx), np.arange(g.ny))
    cx, cy = g.cell_centre(ix, iy)
    # behind the body on the side the wanted turn swings its rear corner to
    guard.world.occupancy.logodds[(cx < 0.0) & (np.sign(w) * cy < -0.1)] = 0.0
    pose = Pose2(0.0, 0.0, 0.0)
    assert not guard.safe(guard.check(pose, v, w), v)  # the wanted turn is refused
    assert guard.safe(guard.check(pose, 0.1, 0.0), 0.1)  # creeping ahead is clear
    res = guard.filter(0.0, pose, 0.0, 0.0, v, w)
    assert res.changed and not res.backoff
    assert res.omega_radps != 0.0 or res.v_mps >= BodyGuard.STILL_V_MPS, res
