"""Route tracking: progress, the figure-8 repetition rule, finish lines, leaving."""

import numpy as np
import pytest

from tacplan.sim.course import figure8_course, load_course
from tacplan.sim.route import PurePursuit, RouteTracker
from tacplan.types import Pose2


def _walk(course, pts, reverse=False):
    pts = np.asarray(pts)
    if reverse:
        pts = pts[::-1]
    tr = RouteTracker(course, *pts[0])
    for p in pts[1:]:
        tr.update(*p)
    return tr


def _laps(course, n, step=0.02):
    cl = course.route.centre_line
    closed = np.vstack([cl, cl[:1]])
    dense = np.concatenate([np.linspace(closed[i], closed[i + 1],
                                        max(2, int(np.hypot(*(closed[i + 1] - closed[i]))
                                                   / step)), endpoint=False)
                            for i in range(len(closed) - 1)])
    # Start at the course's start pose (before the start line) and go round n times.
    k0 = int(np.argmin(np.hypot(*(dense - [course.start.x_m, course.start.y_m]).T)))
    seq = np.roll(dense, -k0, axis=0)
    return np.vstack([seq] * n + [seq[:20]])


def test_figure8_repetitions_follow_the_dhs_rule():
    c = figure8_course()
    tr = _walk(c, _laps(c, 3))
    assert tr.repetitions == 3
    assert tr.progress_m == pytest.approx(3 * c.route.length_m, rel=0.02)
    assert not tr.left_course


def test_reversed_figure8_never_counts():
    c = figure8_course()
    tr = _walk(c, _laps(c, 2), reverse=True)
    assert tr.repetitions == 0
    assert tr.progress_m < 0


def test_looping_one_pylon_only_never_counts():
    c = figure8_course()
    th = np.linspace(-np.pi / 2 - 0.5, -np.pi / 2 + 3 * 2 * np.pi, 2000)
    pts = np.column_stack([1.2 + 0.7 * np.cos(th), 1.2 + 0.7 * np.sin(th)])
    tr = _walk(c, pts)
    assert tr.repetitions == 0
    assert tr.windings_rad()[0] > 5 * np.pi


def test_open_route_finishes_once():
    c = load_course("dogleg")
    cl = c.route.centre_line
    dense = np.concatenate([np.linspace(cl[i], cl[i + 1], 10, endpoint=False)
                            for i in range(len(cl) - 1)] + [cl[-1:]])
    tr = _walk(c, dense)
    assert tr.finished and tr.repetitions == 1
    assert tr.progress_m == pytest.approx(c.route.length_m, abs=0.05)


def test_leaving_the_course_is_flagged():
    c = figure8_course()
    tr = RouteTracker(c, c.start.x_m, c.start.y_m)
    tr.update(c.start.x_m, -0.5)
    assert tr.left_course


def test_pure_pursuit_heads_along_the_route():
    c = figure8_course()
    pp = PurePursuit(c, c.start)
    cmd = pp.command(c.start)
    assert cmd.v_mps > 0
    assert abs(cmd.omega_radps) < 1.0
    # Facing backwards: it turns in place first.
    back = Pose2(c.start.x_m, c.start.y_m, c.start.yaw_rad + np.pi)
    cmd = PurePursuit(c, back).command(back)
    assert cmd.v_mps == 0 and abs(cmd.omega_radps) > 0
    with pytest.raises(ValueError):
        PurePursuit(c, c.start, v_mps=0)
