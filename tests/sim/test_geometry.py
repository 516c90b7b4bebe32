"""Exact geometry against brute force (hypothesis)."""

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tacplan.sim.geometry import (
    Scene,
    box_polygon,
    point_in_polygon,
    point_segment_distance,
    polygon_area,
    polygon_self_intersects,
    segments_intersect,
)

coord = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord)


def _dense(a, b, n=4001):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(a)[None] + t * (np.asarray(b) - np.asarray(a))[None]


@settings(max_examples=150, deadline=None)
@given(point, point, point, point)
def test_segment_intersection_matches_dense_sampling(p0, p1, a, b):
    hit = bool(segments_intersect(np.array(p0), np.array(p1), np.array(a), np.array(b)))
    pts = _dense(p0, p1)
    dmin = point_segment_distance(pts, [a], [b]).min()
    step = math.hypot(p1[0] - p0[0], p1[1] - p0[1]) / 4000
    if dmin > step + 1e-9:
        assert not hit
    if hit:
        assert dmin <= step + 1e-6


@settings(max_examples=150, deadline=None)
@given(point, point, point)
def test_point_segment_distance_matches_dense_sampling(p, a, b):
    d = point_segment_distance([p], [a], [b])[0, 0]
    brute = np.hypot(*(_dense(a, b, 20001) - np.asarray(p)).T).min()
    assert d <= brute + 1e-12
    assert brute - d <= math.hypot(b[0] - a[0], b[1] - a[1]) / 20000 + 1e-9


def _winding(p, poly):
    v = np.asarray(poly) - np.asarray(p)
    ang = np.arctan2(v[:, 1], v[:, 0])
    d = np.diff(np.concatenate([ang, ang[:1]]))
    d = (d + math.pi) % (2 * math.pi) - math.pi
    return round(float(d.sum()) / (2 * math.pi))


@settings(max_examples=150, deadline=None)
@given(st.lists(point, min_size=3, max_size=8), st.lists(point, min_size=1, max_size=20))
def test_point_in_polygon_matches_winding_number(poly, pts):
    poly = np.asarray(poly)
    if abs(polygon_area(poly)) < 1e-3 or polygon_self_intersects(poly):
        return
    a = poly
    b = np.roll(poly, -1, axis=0)
    for p in pts:
        if point_segment_distance([p], a, b).min() < 1e-6:
            continue  # on the boundary either answer is fine
        assert bool(point_in_polygon([p], poly)[0]) == (_winding(p, poly) != 0)


def _random_scene(data):
    segs = data.draw(st.lists(st.tuples(point, point), min_size=1, max_size=6))
    circles = data.draw(st.lists(st.tuples(point, st.floats(0.05, 0.8)), max_size=3))
    a = np.array([s[0] for s in segs])
    b = np.array([s[1] for s in segs])
    cc = np.array([c[0] for c in circles]).reshape(-1, 2)
    cr = np.array([c[1] for c in circles])
    return Scene(a, b, cc, cr)


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_ray_cast_matches_marching(data):
    sc = _random_scene(data)
    o = data.draw(point)
    th = data.draw(st.floats(-math.pi, math.pi))
    rng_m, _ = sc.ray_cast(o[0], o[1], [th], 5.0)
    r = float(rng_m[0])
    s = np.linspace(0.0, 5.0, 5001)
    pts = np.column_stack([o[0] + s * math.cos(th), o[1] + s * math.sin(th)])
    d = sc.distances(pts)
    if sc.n_circles:
        inside = np.any(np.hypot(pts[:, 0:1] - sc.cc[:, 0], pts[:, 1:2] - sc.cc[:, 1])
                        < sc.cr, axis=1)
        d = np.where(inside, 0.0, d)
    # A ray starting on the geometry, or running along a segment, is out of scope.
    assume(d[0] > 1e-6)
    ux, uy = math.cos(th), math.sin(th)
    along_seg = np.abs(ux * sc.d[:, 1] - uy * sc.d[:, 0]) < 1e-9
    assume(not np.any(along_seg))
    if math.isfinite(r):
        k = round(r / 0.001)
        assert d[min(k, 5000)] < 2e-3
        assert np.all(d[: max(k - 2, 0)] > 0.0)
    else:
        # Independent check: no segment straddles the ray within range, no circle is met.
        ux, uy = math.cos(th), math.sin(th)
        for a, b in zip(sc.a, sc.b, strict=True):
            sa = ux * (a[1] - o[1]) - uy * (a[0] - o[0])
            sb = ux * (b[1] - o[1]) - uy * (b[0] - o[0])
            if sa * sb < 0:
                w = sa / (sa - sb)
                hx, hy = a + w * (b - a)
                along = (hx - o[0]) * ux + (hy - o[1]) * uy
                assert along < 1e-9 or along > 5.0 - 1e-9
        for c, rad in zip(sc.cc, sc.cr, strict=True):
            along = (c[0] - o[0]) * ux + (c[1] - o[1]) * uy
            perp = abs((c[1] - o[1]) * ux - (c[0] - o[0]) * uy)
            if perp < rad - 1e-9:
                near = along - math.sqrt(rad * rad - perp * perp)
                far = along + math.sqrt(rad * rad - perp * perp)
                assert far < 0 or near > 5.0 - 1e-9


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_box_collides_matches_sampling(data):
    sc = _random_scene(data)
    x, y = data.draw(point)
    yaw = data.draw(st.floats(-math.pi, math.pi))
    hl, hw = data.draw(st.floats(0.05, 0.5)), data.draw(st.floats(0.05, 0.5))
    got = sc.box_collides(x, y, yaw, hl, hw)
    box = box_polygon(x, y, 2 * hl, 2 * hw, yaw)
    # Sample the box (interior and edges) densely; distance to geometry decides.
    u, v = np.meshgrid(np.linspace(-1, 1, 61), np.linspace(-1, 1, 61))
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = u.ravel() * hl, v.ravel() * hw
    pts = np.column_stack([x + c * lx - s * ly, y + s * lx + c * ly])
    d = sc.distances(pts)
    if sc.n_circles:
        inside = np.any(np.hypot(pts[:, 0:1] - sc.cc[:, 0], pts[:, 1:2] - sc.cc[:, 1])
                        < sc.cr, axis=1)
        d = np.where(inside, 0.0, d)
    cell = 2 * max(hl, hw) / 60
    interior = (np.abs(u.ravel()) < 0.98) & (np.abs(v.ravel()) < 0.98)
    if d[interior].min() < 1e-9:  # geometry clearly inside the box, not grazing its edge
        assert got
    if d.min() > cell:
        assert not got
    assert box.shape == (4, 2)


def test_disc_segments_clip():
    sc = Scene(np.array([[-2.0, 0.5], [0.1, 0.1]]), np.array([[2.0, 0.5], [0.2, 0.1]]))
    p, q, on_p, on_q, idx = sc.disc_segments(0.0, 0.0, 1.0)
    assert list(idx) == [0, 1]
    half = math.sqrt(1 - 0.25)
    assert np.allclose(p[0], [-half, 0.5]) and np.allclose(q[0], [half, 0.5])
    assert on_p[0] and on_q[0] and not on_p[1] and not on_q[1]


def test_inside_solid_and_distance():
    sq = box_polygon(0, 0, 1, 1)
    a, b = sq, np.roll(sq, -1, axis=0)
    sc = Scene(a, b, [[3.0, 0.0]], [0.5], (sq,))
    assert list(sc.inside_solid([[0, 0], [2, 0], [3, 0.2]])) == [True, False, True]
    assert math.isclose(sc.distance(2.0, 0.0), 0.5)
    assert math.isclose(sc.distance(1.5, 0.0), 1.0)
    assert sc.segment_hits(-2, 0, 2, 0)
    assert not sc.segment_hits(-2, 2, 2, 2)
    assert sc.segment_hits(2.0, 0.0, 2.6, 0.0)
