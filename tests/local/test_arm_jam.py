"""The arm-jam watch (tacplan/local/arm_jam.py) against the simulated tentacle, and the
stack's release (Stack._release_arm): which way the body moves, when it ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.local.arm_jam import JamParams, JamWatch
from tacplan.sim.geometry import Scene
from tacplan.sim.tentacle import Tentacle, TentacleParams
from tacplan.types import Pose2, RobotState, SweepMode, TentacleCommand

DT = 1.0 / 83.0
SWEEP = TentacleCommand(SweepMode.SWEEP, math.radians(90.0), 1.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(amp=st.floats(30.0, 100.0), centre=st.floats(-30.0, 30.0), rate=st.floats(0.5, 1.5),
       phase=st.floats(0.0, 2 * math.pi), noise=st.floats(0.0, 1.5),
       seed=st.integers(0, 2**31 - 1))
def test_a_joint_that_follows_its_sweep_is_never_jammed(amp, centre, rate, phase, noise,
                                                       seed):
    rng = np.random.default_rng(seed)
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(amp), rate, math.radians(centre))
    w = JamWatch()
    for k in range(int(5.0 / DT)):
        t = k * DT
        j = cmd.centre_rad + cmd.amplitude_rad * math.sin(2 * math.pi * rate * t + phase)
        assert not w.update(t, j + math.radians(noise) * rng.standard_normal(), cmd)


@settings(max_examples=60, deadline=None)
@given(amp=st.floats(30.0, 100.0), centre=st.floats(-20.0, 20.0),
       off=st.floats(0.6, 1.3), side=st.sampled_from([-1.0, 1.0]),
       noise=st.floats(0.0, 1.5), seed=st.integers(0, 2**31 - 1))
def test_a_joint_held_on_one_side_is_jammed_after_a_window(amp, centre, off, side, noise,
                                                          seed):
    """Held more than half the amplitude off the centre: jammed from ``window_s`` on (not
    before); held at the centre (a sweep narrowed round an obstacle): never."""
    rng = np.random.default_rng(seed)
    cmd = TentacleCommand(SweepMode.SWEEP, math.radians(amp), 1.0, math.radians(centre))
    for k_off, expect in ((off, True), (0.0, False)):
        w = JamWatch()
        held = cmd.centre_rad + side * k_off * cmd.amplitude_rad
        got = [w.update(k * DT, held + math.radians(noise) * rng.standard_normal(), cmd)
               for k in range(int(2.0 / DT))]
        first = int(JamParams().window_s / DT)
        assert not any(got[:first - 1])
        assert all(v == expect for v in got[first + 1:])
        if expect:
            assert w.joint_mean() == pytest.approx(held, abs=math.radians(2.0))


def _held_side(j: float, cmd: TentacleCommand, p: JamParams) -> int:
    """``outside_rad``'s verdict on one reading: the side of the command the joint is held
    on (0: none)."""
    if cmd.mode is SweepMode.STOW:
        return 0
    a = abs(cmd.amplitude_rad) if cmd.mode is SweepMode.SWEEP else 0.0
    d = j - cmd.centre_rad
    beyond = abs(d) > a + p.outside_rad
    off = cmd.mode is SweepMode.SWEEP and a >= p.min_amplitude_rad and abs(d) > p.off_frac * a
    return int(math.copysign(1, d)) if beyond or off else 0


def _naive_jam(readings, p: JamParams, ties: list[bool] | None = None) -> list[bool]:
    """The watch's rule recomputed from scratch at every reading (the oracle): the readings
    since the last non-qualifying command, those within ``window_s`` of the newest; with
    ``outside_rad``, also the run of readings held on the newest one's side, back from
    it. ``ties`` (when given) gets, per reading, whether the window's mean lies within
    1e-9 rad of the off-centre threshold: there the watch's running sum and this recount
    round differently, and either verdict is right."""
    out, since, kept = [], None, []
    for i, (t, j, cmd) in enumerate(readings):
        outside = False
        if p.outside_rad is not None:
            side = _held_side(j, cmd, p)
            k = i
            while side and k > 0 and _held_side(readings[k - 1][1], readings[k - 1][2],
                                                p) == side:
                k -= 1
            outside = bool(side) and t - readings[k][0] >= p.window_s
        amp = abs(cmd.amplitude_rad)
        if not (cmd.mode is SweepMode.SWEEP and amp >= p.min_amplitude_rad):
            out.append(outside)
            if ties is not None:
                ties.append(False)
            since, kept = None, []
            continue
        since = t if since is None else since
        kept = [(tk, jk) for tk, jk in [*kept, (t, j)] if t - tk <= p.window_s]
        js = [jk for _, jk in kept]
        if ties is not None:
            ties.append(not outside and abs(abs(sum(js) / len(js) - cmd.centre_rad) -
                                            p.off_frac * amp) < 1e-9)
        out.append(outside or (t - since >= p.window_s and
                               max(js) - min(js) < p.span_frac * 2 * amp and
                               abs(sum(js) / len(js) - cmd.centre_rad) > p.off_frac * amp))
    return out


@settings(max_examples=60, deadline=None)
@given(segments=st.lists(st.tuples(st.sampled_from(["wide", "left", "narrow", "hold"]),
                                   st.floats(0.1, 2.5), st.floats(-1.9, 1.9),
                                   st.floats(0.0, 0.6)),
                         min_size=1, max_size=6),
       seed=st.integers(0, 2**31 - 1), outside=st.sampled_from([None, 0.25]))
@example(segments=[("wide", 1.5, -1.7, 0.0), ("wide", 2.0, -0.85, 0.0)], seed=0,
         outside=None)  # old min
@example(segments=[("wide", 1.5, 1.7, 0.0), ("wide", 2.0, 0.85, 0.0)], seed=0,
         outside=None)  # old max
@example(segments=[("wide", 1.0, 1.0, 0.0), ("left", 1.0, 0.9, 0.0)], seed=0,
         outside=None)  # the mean exactly on the off-centre threshold (0.9 - 0.5 = 0.4)
def test_the_sliding_window_matches_a_recount(segments, seed, outside):
    """The watch's incremental span and mean give the verdicts of recounting the window at
    every reading: segments of one command each, the joint held near an angle with some
    scatter, readings at jittered tick intervals; with and without ``outside_rad``."""
    rng = np.random.default_rng(seed)
    cmds = {"wide": SWEEP, "left": TentacleCommand(SweepMode.SWEEP, 0.8, 1.0, 0.5),
            "narrow": TentacleCommand(SweepMode.SWEEP, 0.2, 1.0, 0.0),
            "hold": TentacleCommand(SweepMode.HOLD, centre_rad=0.3)}
    t, readings = 0.0, []
    for c, dur, held, scatter in segments:
        end = t + dur
        while t < end:
            t += DT * rng.uniform(0.5, 1.5)
            readings.append((t, held + scatter * rng.standard_normal(), cmds[c]))
    p = JamParams(outside_rad=outside)
    w = JamWatch(p)
    got = [w.update(*r) for r in readings]
    ties: list[bool] = []
    want = _naive_jam(readings, p, ties)
    assert [g for g, tie in zip(got, ties, strict=True) if not tie] == \
        [x for x, tie in zip(want, ties, strict=True) if not tie]


def test_an_arm_held_beyond_every_sweep_is_jammed_with_outside_rad():
    """The traced case (room-clutter seed 29): the joint at −100° (the stop) while the
    active sensing's commands change every 0.1–0.3 s among −64° ± 26° (narrow: it restarts
    the window), 0° ± 100° and 10° ± 90°. Without ``outside_rad`` the watch's verdict comes
    and goes; with 8° it holds from ``window_s`` on. A joint that follows the same
    commands (at their centres, or at the narrow sweep's end) is never jammed."""
    rng = np.random.default_rng(3)
    deg = math.radians
    cmds = [TentacleCommand(SweepMode.SWEEP, deg(26.0), 1.0, deg(-64.0)),
            TentacleCommand(SweepMode.SWEEP, deg(100.0), 1.0, 0.0),
            TentacleCommand(SweepMode.SWEEP, deg(90.0), 1.0, deg(10.0))]
    seq, t = [], 0.0
    while t < 4.0:
        cmd = cmds[int(rng.integers(3))]
        end = t + rng.uniform(0.1, 0.3)
        while t < end:
            seq.append((t, cmd))
            t += DT
    plain, out = JamWatch(), JamWatch(JamParams(outside_rad=deg(8.0)))
    got_plain = [plain.update(tk, deg(-100.0), c) for tk, c in seq]
    got_out = [out.update(tk, deg(-100.0), c) for tk, c in seq]
    first = next(i for i, (tk, _) in enumerate(seq) if tk >= JamParams().window_s)
    assert not any(got_out[:first - 1]) and all(got_out[first + 1:])
    assert not all(got_plain[first + 1:])
    assert out.joint_mean() == pytest.approx(deg(-100.0))
    follow = JamWatch(JamParams(outside_rad=deg(8.0)))
    for tk, c in seq:
        a = abs(c.amplitude_rad)
        j = c.centre_rad - a if a < JamParams().min_amplitude_rad else \
            c.centre_rad + a * math.sin(2 * math.pi * tk)
        assert not follow.update(tk, j, c)


def test_a_hold_or_a_narrow_sweep_resets_the_window():
    w = JamWatch()
    held = math.radians(-85.0)
    n = int(1.2 / DT)
    assert [w.update(k * DT, held, SWEEP) for k in range(n)][-1]
    assert not w.update(n * DT, held, TentacleCommand(SweepMode.HOLD, centre_rad=held))
    assert not w.update((n + 1) * DT, held, SWEEP)  # a whole window again
    narrow = TentacleCommand(SweepMode.SWEEP, math.radians(20.0), 1.0, 0.0)
    assert not any(w.update(k * DT, held, narrow) for k in range(n, 3 * n))


@pytest.mark.parametrize("field,value", [("window_s", 0.0), ("min_amplitude_rad", -1.0),
                                         ("span_frac", 1.0), ("off_frac", math.nan),
                                         ("outside_rad", 0.0), ("outside_rad", math.inf)])
def test_bad_parameters_are_named(field, value):
    with pytest.raises(InputError, match=field):
        JamParams(**{field: value})


def _caught() -> Tentacle:
    """The simulated arm caught behind a rubble post: a 5 cm circle 0.38 m from the mount
    at −70° (its rim at 0.33 m, inside the 0.35 m reach), the joint started at −85°, past
    it; the motor sweeps ±90° about the front."""
    cfg = DEFAULT.tentacle
    a = math.radians(-70.0)
    c = (cfg.mount_x_m + 0.38 * math.cos(a), cfg.mount_y_m + 0.38 * math.sin(a))
    t = Tentacle(Scene(np.zeros((0, 2)), np.zeros((0, 2)), np.array([c]), np.array([0.05])),
                 cfg, TentacleParams())
    t.joint = t.target = math.radians(-85.0)
    return t


@pytest.mark.parametrize("move_m,freed", [(-0.10, True), (0.10, False), (0.0, False)])
def test_the_simulated_arm_caught_behind_a_post_is_jammed_and_backing_frees_it(move_m,
                                                                              freed):
    """The watch tells the caught arm from the encoder alone; moving the body the way the
    release does (in reverse: the arm points ahead of its lateral line) frees it, forward
    or standing does not."""
    t = _caught()
    w = JamWatch()
    x = 0.0
    jammed, joints = [], []
    for k in range(int(6.0 / DT)):
        tk = k * DT
        if tk >= 2.0:  # the release: straight along the axis at 0.06 m/s
            x = math.copysign(min(0.06 * (tk - 2.0), abs(move_m)), move_m)
        r = t.step(x, 0.0, 0.0, SWEEP, DT)
        jammed.append(w.update(tk, r.joint_rad, SWEEP))
        joints.append(r.joint_rad)
    k2 = int(2.0 / DT)
    assert all(jammed[int(1.1 / DT):k2])  # caught: the joint stays behind the post
    assert math.degrees(max(joints[:k2]) - min(joints[:k2])) < 30.0  # of the 180° asked
    caught_at = float(np.mean(joints[k2 - int(1.0 / DT):k2]))
    assert math.cos(caught_at) > 0  # ahead of the lateral line: the release reverses
    late = joints[int(5.0 / DT):]
    if freed:
        assert math.degrees(max(late) - min(late)) > 120.0 and not any(jammed[-40:])
    else:
        assert math.degrees(max(late) - min(late)) < 30.0 and all(jammed[-40:])


def _release_stack(monkeypatch):
    """A layered stack with the body guard (as explore's) and the arm release on an
    unknown map; the policy drives on at 0.2 m/s."""
    from tacplan.local.body_guard import BodyGuard, GuardParams
    from tests.test_stack import fixed_decision, make_stack
    stack = make_stack("layered-dstar")
    stack.gate = None  # (the gate would stop the body on unconfirmed ground first)
    rc, tc = DEFAULT.robot, DEFAULT.tentacle
    stack.guard = BodyGuard(stack.world, rc.length_m, rc.width_m, rc.accel_max_mps2,
                            (tc.mount_x_m, tc.mount_y_m), tc.arm_length_m, math.radians(100),
                            GuardParams(reverse_blind_cells=None, turn_radps=0.6,
                                        sense_wait_s=60.0))
    stack.arm_release = True
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.2, 0.0))
    return stack


def _touch_from_mount(stack, pose, bearing_deg: float, dist_m: float
                      ) -> tuple[float, float]:
    """Mark OCCUPIED the cell ``dist_m`` from the tentacle mount at ``bearing_deg`` off the
    body axis (what holds the arm); returns that cell's centre."""
    tc = DEFAULT.tentacle
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    mx = pose.x_m + c * tc.mount_x_m - s * tc.mount_y_m
    my = pose.y_m + s * tc.mount_x_m + c * tc.mount_y_m
    a = pose.yaw_rad + math.radians(bearing_deg)
    g = stack.world.geometry
    ix, iy = g.world_to_cell(np.array([mx + dist_m * math.cos(a)]),
                             np.array([my + dist_m * math.sin(a)]))
    stack.world.occupancy.add(np.array([int(iy[0]) * g.nx + int(ix[0])]), 4.0)
    cx, cy = g.cell_centre(ix, iy)
    return float(cx[0]), float(cy[0])


@pytest.mark.parametrize("joint_deg", [-85.0, 80.0, -70.0])
def test_the_stack_backs_a_jammed_arm_away_then_hands_back(monkeypatch, joint_deg):
    """The policy drives on at 0.2 m/s; the joint held on one side of the sensing sweep
    for the watch's window, ahead of its lateral line: the stack backs straight (limit
    ``release``); a joint that moves 30° further out is not freed, one that comes 30° back
    toward the centre is, and the stack's own command goes out again. What holds it is
    a touched cell at the rim of the arm's reach, between it and the sweep's centre."""
    from tacplan.stack import Stack
    stack = _release_stack(monkeypatch)
    pose = Pose2(1.0, 1.0, 0.3)
    _touch_from_mount(stack, pose, math.copysign(60.0, joint_deg), 0.345)  # at the rim
    j = math.radians(joint_deg)
    sources = []
    for k in range(int(1.5 / DT)):
        res = stack.tick(RobotState(k * DT, pose, 0.0, 0.0, j), [])
        sources.append(res.limit.source)
    assert "release" not in sources[:int(0.9 / DT)]
    assert sources[-1] == "release" and stack.releases["started"] == 1
    assert res.command.v_mps == pytest.approx(-Stack.RELEASE_V_MPS)
    assert res.command.omega_radps == 0.0
    k = int(1.5 / DT)
    res = stack.tick(RobotState(k * DT, pose, 0.0, 0.0, j + math.copysign(0.6, j)), [])
    assert res.limit.source == "release" and stack.releases["freed"] == 0
    res = stack.tick(RobotState((k + 1) * DT, pose, 0.0, 0.0, j - math.copysign(0.6, j)), [])
    assert res.limit.source != "release" and stack.releases["freed"] == 1
    assert res.command.v_mps != pytest.approx(-Stack.RELEASE_V_MPS)  # the stack's own


@pytest.mark.parametrize("joint_deg,held_m", [(120.0, 0.345), (-130.0, 0.345),
                                              (95.0, 0.345), (-85.0, None), (-85.0, 0.15)])
def test_an_arm_that_backing_would_not_free_is_left(monkeypatch, joint_deg, held_m):
    """No release when the arm is jammed behind the joint's lateral line (dragged along a
    side wall), with nothing touched that holds it, or held by a touched cell 0.15 m out
    (a face the longest backing leaves in reach)."""
    stack = _release_stack(monkeypatch)
    pose = Pose2(1.0, 1.0, 0.3)
    if held_m is not None:
        _touch_from_mount(stack, pose, math.copysign(60.0, joint_deg), held_m)
    j = math.radians(joint_deg)
    events = []
    for k in range(int(3.0 / DT)):
        res = stack.tick(RobotState(k * DT, pose, 0.0, 0.0, j), [])
        assert res.limit.source != "release"
        if res.jam_event is not None:
            events.append((k * DT, *res.jam_event))
    assert stack.releases["started"] == 0
    # the watch still times the jam: from the end of its first window on
    assert stack.jammed_s == pytest.approx(3.0 - JamParams().window_s, abs=3 * DT)
    # ... and reports it once, where the joint is held; free again, its end and length
    assert len(events) == 1 and events[0][1] == "arm_jammed"
    assert events[0][0] == pytest.approx(JamParams().window_s, abs=3 * DT)
    assert f"held at {joint_deg:.0f} deg" in events[0][2]
    ends = []
    from tacplan.stack import Stack
    k0 = int(3.0 / DT)
    for k in range(k0, k0 + int((Stack.JAM_END_S + 1.0) / DT)):  # the sweep followed again
        a = math.sin(2 * math.pi * k * DT) * math.radians(90.0)
        res = stack.tick(RobotState(k * DT, pose, 0.0, 0.0, a), [])
        if res.jam_event is not None:
            ends.append(res.jam_event)
    assert len(ends) == 1 and ends[0][0] == "arm_jam_end"  # once, after JAM_END_S
    lasted = float(ends[0][1].removeprefix("after ").removesuffix(" s"))
    assert 3.0 - JamParams().window_s <= lasted <= 3.0 - JamParams().window_s + 40 * DT


def test_a_jam_is_logged_as_an_event():
    """record_tick (every task's logging: simulator trials, explore, Eleven) writes the
    tick's jam event on ``/events``."""
    from unittest.mock import MagicMock

    from tacplan.experiments.trial import record_tick
    from tacplan.stack import TickResult
    from tacplan.types import Command
    from tests.test_stack import make_world
    rec = MagicMock()
    rec.operator.due.return_value = False
    rec.memory_due.return_value = False
    res = TickResult(Command(0.0, 0.0), None, None, None, None, None, None, 1000,
                     jam_event=("arm_jammed", "joint held at -85 deg"))
    record_tick(rec, make_world(), RobotState(2.0, Pose2(0.0, 0.0, 0.0), 0.0, 0.0, 0.0), [],
                res)
    rec.event.assert_called_once_with(2.0, "arm_jammed", "joint held at -85 deg")


@pytest.mark.parametrize("bearing_deg,dist_m", [(-60.0, 0.345), (-80.0, 0.31),
                                                 (-70.0, 0.27)])
def test_a_release_backs_as_far_as_the_map_says_then_waits(monkeypatch, bearing_deg, dist_m):
    """Still jammed after the backing: the release ends ("ended") when the cell that held
    the arm is out of reach — backed by the least multiple of ``RELEASE_STEP_M`` that
    takes the cell's centre beyond the arm's length of the mount (brute force here);
    back where it was caught (the policy drove it there again), the next one waits
    ``RELEASE_GAP_S``."""
    from tacplan.stack import Stack
    stack = _release_stack(monkeypatch)
    tc = DEFAULT.tentacle
    hx, hy = _touch_from_mount(stack, Pose2(1.0, 1.0, 0.0), bearing_deg, dist_m)
    want = next(k * Stack.RELEASE_STEP_M for k in range(1, 100)
                if math.hypot(hx - (1.0 + tc.mount_x_m - k * Stack.RELEASE_STEP_M),
                              hy - 1.0) > tc.arm_length_m)
    assert want <= Stack.RELEASE_MAX_M
    j = math.radians(-85.0)
    x = 1.0
    for k in range(int(8.0 / DT)):
        res = stack.tick(RobotState(k * DT, Pose2(x, 1.0, 0.0), 0.0, 0.0, j), [])
        if res.limit.source == "release":
            x += res.command.v_mps * DT
        if stack.releases["ended"]:
            break
    assert stack.releases == {"started": 1, "freed": 0, "ended": 1}
    assert 1.0 - x == pytest.approx(want, abs=0.006)
    k0 = k
    nxt = None
    for k in range(k0 + 1, k0 + int(6.0 / DT)):
        res = stack.tick(RobotState(k * DT, Pose2(1.0, 1.0, 0.0), 0.0, 0.0, j), [])
        if res.limit.source == "release":
            nxt = k * DT
            break
    assert nxt is not None and nxt - k0 * DT >= Stack.RELEASE_GAP_S - DT


@pytest.mark.parametrize("held_m,backs", [(None, True), (0.15, False)])
def test_with_release_unknown_an_arm_held_by_nothing_known_backs_that_far(monkeypatch,
                                                                          held_m, backs):
    """``release_unknown_m``: a jam ahead of the lateral line with no touched cell holding
    the arm (a wall its tip cannot reach) backs the body that far, by odometry; a face the
    longest backing leaves in reach is still left alone."""
    from tacplan.stack import Stack
    stack = _release_stack(monkeypatch)
    stack.release_unknown_m = 0.1
    pose = Pose2(1.0, 1.0, 0.3)
    if held_m is not None:
        _touch_from_mount(stack, pose, -60.0, held_m)
    assert (stack._release_distance(pose, math.radians(-85.0), 0.0) == 0.1) is backs
    j = math.radians(-85.0)
    x, started, first = pose.x_m, None, None
    for k in range(int(3.0 / DT)):
        p = Pose2(x, pose.y_m + (x - pose.x_m) * math.tan(0.3), 0.3)
        res = stack.tick(RobotState(k * DT, p, 0.0, 0.0, j), [])
        if res.limit.source == "release":
            assert res.command.v_mps == pytest.approx(-Stack.RELEASE_V_MPS)
            started = k * DT if started is None else started
            x += res.command.v_mps * DT * math.cos(0.3)  # backs along its axis
        elif started is not None and first is None:
            first = (pose.x_m - x) / math.cos(0.3)  # the first release is over
    assert (stack.releases["started"] >= 1) is backs
    if backs:
        assert started == pytest.approx(JamParams().window_s, abs=3 * DT)
        assert 0.1 - 0.005 <= first <= 0.1 + 0.001  # ends within 5 mm of its distance


def test_a_jam_holds_the_guards_sensing_wait_until_it_ends(monkeypatch):
    """``held_wait``: not held while the joint follows the sweep; held at 100° for the
    watch's window, the body guard's ``arm_held`` is set; once the joint follows again it
    stays for ``JAM_END_S`` (the jam's end) and is then cleared. Without ``held_wait``
    never."""
    from tacplan.stack import Stack
    for on in (True, False):
        stack = _release_stack(monkeypatch)
        stack.arm_release = False
        stack.held_wait = on
        pose = Pose2(1.0, 1.0, 0.3)
        j = math.radians(100.0)
        held = []
        for k in range(int(2.0 / DT)):
            stack.tick(RobotState(k * DT, pose, 0.0, 0.0, j), [])
            held.append(stack.guard.arm_held)
        if not on:
            assert not any(held)
            continue
        assert not held[0] and held[-1]
        first = held.index(True)
        assert first * DT == pytest.approx(JamParams().window_s, abs=3 * DT)
        k0 = int(2.0 / DT)
        after = []
        for k in range(k0, k0 + int((Stack.JAM_END_S + 1.0) / DT)):  # following again
            a = math.sin(2 * math.pi * k * DT) * math.radians(90.0)
            stack.tick(RobotState(k * DT, pose, 0.0, 0.0, a), [])
            after.append(stack.guard.arm_held)
        assert after[0] and not after[-1]
        cleared = after.index(False)
        assert Stack.JAM_END_S - 0.2 <= cleared * DT <= Stack.JAM_END_S + 1.0
