"""Polylines: projection, points ahead (scalar and vectorised), tails — against brute force."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.maps.polyline import Polyline

pts_strategy = st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=2, max_size=8)


def dense(line_pts: np.ndarray, closed: bool, step: float = 1e-3):
    """Brute force: (s, x, y) sampled every ``step`` along the polyline."""
    p = np.vstack([line_pts, line_pts[:1]]) if closed else line_pts
    out, s0 = [], 0.0
    for a, b in itertools.pairwise(p):
        seg = float(np.hypot(*(b - a)))
        n = max(int(seg / step), 1)
        for t in np.linspace(0, 1, n, endpoint=False):
            out.append((s0 + t * seg, *(a + t * (b - a))))
        s0 += seg
    out.append((s0, *p[-1]))
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(pts_strategy, st.booleans(), st.lists(st.floats(-20, 20), min_size=1, max_size=6))
def test_points_at_equals_point_at(pts, closed, ss):
    line = Polyline(np.array(pts), closed)
    got = line.points_at(np.array(ss))
    want = np.array([line.point_at(s) for s in ss])
    np.testing.assert_allclose(got, want, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(pts_strategy, st.booleans(), st.floats(-6, 6), st.floats(-6, 6))
def test_project_is_the_nearest_point(pts, closed, x, y):
    p = np.array(pts)
    line = Polyline(p, closed)
    s, d = line.project(x, y)
    samples = dense(p, closed)
    dd = np.hypot(samples[:, 1] - x, samples[:, 2] - y)
    assert d <= dd.min() + 1e-9
    px, py = line.point_at(s) if line.length_m > 0 else p[0]
    assert math.hypot(px - x, py - y) == pytest.approx(d, abs=1e-9)


def test_window_disambiguates_a_crossing():
    # an X: the two branches cross at (1, 1)
    line = Polyline(np.array([[0, 0], [2, 2], [2, 0], [0, 2]]), closed=False)
    s_first, _ = line.project(1.0, 1.0, near_s=1.0, window_m=0.5)
    s_second, _ = line.project(1.0, 1.0, near_s=line.length_m - 1.0, window_m=0.5)
    assert s_first == pytest.approx(math.sqrt(2))
    assert s_second == pytest.approx(line.length_m - math.sqrt(2))


def test_tail_is_the_rest_of_the_line():
    line = Polyline(np.array([[0, 0], [1, 0], [1, 1], [0, 1]]), closed=False)
    t = line.tail(1.5)
    np.testing.assert_allclose(t, [[1, 0.5], [1, 1], [0, 1]])
    assert Polyline(t).length_m == pytest.approx(line.length_m - 1.5)
    np.testing.assert_allclose(line.tail(10.0), [[0, 1], [0, 1]])
