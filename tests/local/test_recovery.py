"""Trail recovery: a stalled body backs out along the trail it came over.

Oracle: the trail itself. A unicycle integrated from the commands drives a known curve,
stalls, and the recovery's reversal must stay on that curve (distance to the driven
polyline) and stop after ``back_m``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.errors import InputError
from tacplan.local.recovery import RecoveryParams, TrailRecovery
from tacplan.types import Pose2

DT = 1.0 / 83.0


def _step(p: Pose2, v: float, w: float, dt: float = DT) -> Pose2:
    mid = p.yaw_rad + 0.5 * w * dt
    return Pose2(p.x_m + v * dt * math.cos(mid), p.y_m + v * dt * math.sin(mid),
                 p.yaw_rad + w * dt)


def _dist_to_polyline(pts: np.ndarray, x: float, y: float) -> float:
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) /
                np.maximum((ab ** 2).sum(axis=1), 1e-12), 0.0, 1.0)
    q = a + t[:, None] * ab
    return float(np.hypot(q[:, 0] - x, q[:, 1] - y).min())


def _drive(rec: TrailRecovery, v: float, w: float, seconds: float, t: float,
           p: Pose2) -> tuple[float, Pose2, list[tuple[float, float]]]:
    driven = []
    for _ in range(round(seconds / DT)):
        assert rec.update(t, p) is None
        p = _step(p, v, w)
        t += DT
        driven.append((p.x_m, p.y_m))
    return t, p, driven


@settings(max_examples=25, deadline=None)
@given(w=st.floats(-0.6, 0.6), yaw=st.floats(-math.pi, math.pi),
       back=st.floats(0.15, 0.5))
def test_reversal_follows_the_trail_and_stops_after_back_m(w, yaw, back):
    rec = TrailRecovery(RecoveryParams(back_m=back))
    p = Pose2(1.0, -0.5, yaw)
    t, p, driven = _drive(rec, 0.2, w, 5.0, 0.0, p)  # 1 m of an arc
    trail = np.array([(1.0, -0.5), *driven])
    # stalled: no command of its own until stall_s has passed
    t0 = t
    cmd = None
    while cmd is None:
        cmd = rec.update(t, p)
        t += DT
        assert t - t0 <= rec.params.stall_s + 0.3  # + stall_m at the speed it had
    assert rec.active and rec.recoveries == 1
    assert cmd[0] <= 0.0
    start = (p.x_m, p.y_m)
    moved, worst = 0.0, 0.0
    last = start
    while cmd is not None:
        p = _step(p, *cmd)
        moved += math.hypot(p.x_m - last[0], p.y_m - last[1])
        last = (p.x_m, p.y_m)
        worst = max(worst, _dist_to_polyline(trail, p.x_m, p.y_m))
        t += DT
        cmd = rec.update(t, p)
        assert cmd is None or cmd[0] <= 0.0  # the trail lies behind: in reverse
    assert not rec.active
    assert worst < 0.02  # on the ground the body covered
    assert back - 0.01 <= moved <= back + 0.03


def test_no_recovery_while_moving_or_before_a_trail():
    rec = TrailRecovery()
    p = Pose2(0.0, 0.0, 0.0)
    for k in range(round(10.0 / DT)):  # a turn in place with no trail: nothing to back on
        assert rec.update(k * DT, Pose2(0.0, 0.0, 0.5 * k * DT)) is None
    assert rec.recoveries == 0
    slow = TrailRecovery()
    _drive(slow, 0.1, 0.0, 20.0, 0.0, p)  # slow but moving: never taken over
    assert slow.recoveries == 0


def test_stall_after_a_recovery_waits_for_a_new_stall_window():
    rec = TrailRecovery(RecoveryParams(back_m=0.1))
    t, p, _ = _drive(rec, 0.2, 0.0, 3.0, 0.0, Pose2(0.0, 0.0, 0.0))  # 0.6 m of trail
    while (cmd := rec.update(t, p)) is None:
        t += DT
    while cmd is not None:
        p = _step(p, *cmd)
        t += DT
        cmd = rec.update(t, p)
    t_end = t
    while rec.update(t, p) is None:  # stalled again at once
        t += DT
        assert t - t_end < rec.params.stall_s + 4 * DT
    assert t - t_end >= rec.params.stall_s - 2 * DT
    assert rec.recoveries == 2


@settings(max_examples=20, deadline=None)
@given(turn=st.floats(2.4, 3.0), sign=st.sampled_from([-1.0, 1.0]),
       yaw=st.floats(-math.pi, math.pi))
def test_with_stall_rad_a_turn_toward_a_new_heading_is_progress(turn, sign, yaw):
    # Drive 0.4 m, then turn in place at 0.6 rad/s for 4-5 s (through +-pi, either way):
    # from 3.75 s into the turn the body has moved < stall_m over the 4 s window, a stall
    # by position; the net turn over that window is >= 2.25 rad (oracle: rate x time), so
    # with stall_rad = 1 it is progress. Turning to and fro (net ~0) stays a stall.
    rate = 0.6
    p0 = Pose2(0.0, 0.0, yaw)
    for stall_rad in (1.0, None):
        rec = TrailRecovery(RecoveryParams(stall_rad=stall_rad))
        t, p, _ = _drive(rec, 0.2, 0.0, 2.0, 0.0, p0)
        started = False
        for _ in range(round(turn / rate / DT)):
            started |= rec.update(t, p) is not None
            p = _step(p, 0.0, sign * rate)
            t += DT
        assert started == (stall_rad is None), (turn, stall_rad)
    dither = TrailRecovery(RecoveryParams(stall_rad=1.0))
    t, p, _ = _drive(dither, 0.2, 0.0, 2.0, 0.0, p0)
    started_at = None
    for k in range(round(8.0 / DT)):  # +-0.6 rad/s, reversing every second
        if dither.update(t, p) is not None:
            started_at = t
            break
        p = _step(p, 0.0, 0.6 if (k * DT) % 2.0 < 1.0 else -0.6)
        t += DT
    assert started_at is not None and started_at <= 2.0 + 4.0 + 0.3


@pytest.mark.parametrize("field,value", [("stall_s", 0.0), ("back_m", -1.0),
                                         ("v_mps", math.nan), ("keep_m", 0.1),
                                         ("stall_rad", 0.0), ("stall_rad", math.inf)])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(InputError, match=field):
        RecoveryParams(**{field: value})


def test_a_body_turned_round_goes_back_along_the_trail_forward():
    rec = TrailRecovery(RecoveryParams(back_m=0.3))
    t, p, driven = _drive(rec, 0.2, 0.0, 4.0, 0.0, Pose2(0.0, 0.0, 0.0))
    for _ in range(round(3.0 / DT)):  # turn in place to face where it came from
        assert rec.update(t, p) is None
        p = _step(p, 0.0, math.pi / 3.0)
        t += DT
    while (cmd := rec.update(t, p)) is None:
        t += DT
    trail = np.array([(0.0, 0.0), *driven])
    x0 = p.x_m
    while cmd is not None:
        assert cmd[0] >= 0.0  # the trail is ahead: forward, the tentacle leading
        p = _step(p, *cmd)
        t += DT
        cmd = rec.update(t, p)
        assert _dist_to_polyline(trail, p.x_m, p.y_m) < 0.02
    assert x0 - p.x_m == pytest.approx(0.3, abs=0.03)


@pytest.mark.parametrize("give_up", [None, 1.5])
def test_a_recovery_held_in_place_gives_up_after_give_up_s(give_up):
    """The guards refuse every motion the recovery asks for (the body does not move): with
    ``give_up_s`` it hands back after that long without progress, else it runs to
    ``max_s``; a recovery that does move is never given up."""
    rec = TrailRecovery(RecoveryParams(give_up_s=give_up))
    t, p, _ = _drive(rec, 0.2, 0.0, 3.0, 0.0, Pose2(0.0, 0.0, 0.0))
    while rec.update(t, p) is None:
        t += DT
    t0 = t
    while rec.update(t, p) is not None:  # held: the pose never changes
        t += DT
    held = t - t0
    if give_up is None:
        assert held == pytest.approx(rec.params.max_s, abs=2 * DT)
        assert rec.given_up == 0
    else:
        assert held == pytest.approx(give_up, abs=2 * DT)
        assert rec.given_up == 1
    # a free recovery under give_up_s runs to back_m as before
    free = TrailRecovery(RecoveryParams(give_up_s=1.5, back_m=0.3))
    t, p, _ = _drive(free, 0.2, 0.0, 3.0, 0.0, Pose2(0.0, 0.0, 0.0))
    while (cmd := free.update(t, p)) is None:
        t += DT
    x0 = p.x_m
    while cmd is not None:
        p = _step(p, *cmd)
        t += DT
        cmd = free.update(t, p)
    assert x0 - p.x_m == pytest.approx(0.3, abs=0.03) and free.given_up == 0
