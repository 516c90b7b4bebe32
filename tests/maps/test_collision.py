"""fcl footprint checks against a brute-force polygon overlap test.

Oracle: two simple polygons overlap iff an edge of one intersects an edge of the other, or
one contains a vertex of the other (segment intersection + even-odd point-in-polygon).
Poses within 1e-6 of touching are skipped: when the oracle says "apart" the boundary
distance must exceed 1e-6, when it says "overlap" the footprint shrunk by 1e-6 on every
side must still overlap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.errors import GeometryError
from tacplan.maps.collision import FootprintChecker, triangulate
from tacplan.maps.grid import GridGeometry
from tacplan.types import Pose2

TOUCH_M = 1e-6


# -- the oracle ---------------------------------------------------------------------------
def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(a, b, p) -> bool:
    return (min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and
            min(a[1], b[1]) <= p[1] <= max(a[1], b[1]))


def segments_intersect(p1, p2, q1, q2) -> bool:
    d1, d2 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    d3, d4 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return ((d1 == 0 and _on_segment(q1, q2, p1)) or (d2 == 0 and _on_segment(q1, q2, p2)) or
            (d3 == 0 and _on_segment(p1, p2, q1)) or (d4 == 0 and _on_segment(p1, p2, q2)))


def point_in_polygon(p, poly) -> bool:
    inside = False
    n = len(poly)
    for k in range(n):
        a, b = poly[k], poly[(k + 1) % n]
        if (a[1] > p[1]) != (b[1] > p[1]):
            x_cross = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if p[0] < x_cross:
                inside = not inside
    return inside


def _edges(poly):
    return [(poly[k], poly[(k + 1) % len(poly)]) for k in range(len(poly))]


def polygons_overlap(a, b) -> bool:
    if any(segments_intersect(p1, p2, q1, q2) for p1, p2 in _edges(a) for q1, q2 in _edges(b)):
        return True
    return point_in_polygon(a[0], b) or point_in_polygon(b[0], a)


def _point_segment_distance(p, a, b) -> float:
    ab = (b[0] - a[0], b[1] - a[1])
    t = ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / (ab[0] ** 2 + ab[1] ** 2)
    t = min(1.0, max(0.0, t))
    return math.hypot(p[0] - a[0] - t * ab[0], p[1] - a[1] - t * ab[1])


def boundary_distance(a, b) -> float:
    """Distance between the boundaries of two polygons whose edges do not intersect."""
    best = math.inf
    for p1, p2 in _edges(a):
        for q1, q2 in _edges(b):
            best = min(best, _point_segment_distance(p1, q1, q2),
                       _point_segment_distance(p2, q1, q2),
                       _point_segment_distance(q1, p1, p2),
                       _point_segment_distance(q2, p1, p2))
    return best


def box_corners(pose: Pose2, length: float, width: float) -> list[tuple[float, float]]:
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    out = []
    for lx, ly in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        x, y = lx * length / 2, ly * width / 2
        out.append((pose.x_m + c * x - s * y, pose.y_m + s * x + c * y))
    return out


def robust_overlap(pose, length, width, poly) -> bool | None:
    """The oracle's verdict, or None within TOUCH_M of touching."""
    box = box_corners(pose, length, width)
    if polygons_overlap(box, poly):
        shrunk = box_corners(pose, length - 2 * TOUCH_M, width - 2 * TOUCH_M)
        return True if polygons_overlap(shrunk, poly) else None
    return False if boundary_distance(box, poly) > TOUCH_M else None


def any_overlap(pose, length, width, polys) -> bool | None:
    verdicts = [robust_overlap(pose, length, width, p) for p in polys]
    if any(v is True for v in verdicts):
        return True
    if all(v is False for v in verdicts):
        return False
    return None


# -- random shapes -----------------------------------------------------------------------
def star_polygon(rng, centre, r_max, k, convex: bool) -> list[tuple[float, float]]:
    # jittered even angles: consecutive gaps < pi keep the centre in the kernel (simple)
    angles = (np.arange(k) + rng.uniform(0.0, 0.45, k)) * (2 * math.pi / k)
    radii = np.full(k, r_max) if convex else rng.uniform(0.25, 1.0, k) * r_max
    pts = [(centre[0] + r * math.cos(a), centre[1] + r * math.sin(a))
           for a, r in zip(angles, radii, strict=True)]
    return pts[::-1] if rng.random() < 0.5 else pts  # either winding


def shoelace(poly) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in _edges(poly))


# -- tests -------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_box_vs_polygons_agrees_with_brute_force(seed):
    rng = np.random.default_rng(seed)
    checked = hits = 0
    for _ in range(25):
        polys = [star_polygon(rng, rng.uniform(-1.5, 1.5, 2), rng.uniform(0.1, 0.8),
                              int(rng.integers(3, 13)), convex=rng.random() < 0.35)
                 for _ in range(int(rng.integers(1, 4)))]
        length, width = float(rng.uniform(0.05, 0.9)), float(rng.uniform(0.03, 0.5))
        fc = FootprintChecker(length, width)
        fc.set_polygons([np.array(p) for p in polys])
        reach = math.hypot(length, width) / 2
        for _ in range(40):
            pa = np.array(polys[int(rng.integers(len(polys)))])  # near one of the polygons
            lo, hi = pa.min(axis=0) - reach, pa.max(axis=0) + reach
            pose = Pose2(float(rng.uniform(lo[0], hi[0])), float(rng.uniform(lo[1], hi[1])),
                         float(rng.uniform(-math.pi, math.pi)))
            want = any_overlap(pose, length, width, polys)
            if want is None:
                continue
            checked += 1
            hits += want
            assert fc.hits_polygons(pose) == want, (pose, length, width, polys)
    assert checked > 900 and 0.2 * checked < hits < 0.8 * checked


def test_footprint_inside_polygon_and_polygon_inside_footprint():
    fc = FootprintChecker(0.4, 0.2)
    big = np.array([[-2, -2], [2, -2], [2, 2], [0.0, 0.5], [-2, 2]])  # concave
    fc.set_polygons([big])
    assert fc.hits_polygons(Pose2(0.0, -1.0, 0.3))       # wholly inside
    assert not fc.hits_polygons(Pose2(0.0, 1.6, 0.0))    # in the notch, clear of it
    fc.set_polygons([np.array([[0.0, 0.0], [0.05, 0.0], [0.0, 0.05]])])
    assert fc.hits_polygons(Pose2(0.01, 0.01, 1.0))      # polygon wholly inside the box
    fc.set_polygons([])
    assert not fc.hits_polygons(Pose2(0.0, 0.0, 0.0))


@pytest.mark.parametrize("seed", range(3))
def test_box_vs_grid_cells_agrees_with_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    checked = hits = 0
    for _ in range(8):
        r = float(rng.uniform(0.04, 0.2))
        geom = GridGeometry(r, float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)),
                            int(rng.integers(5, 20)), int(rng.integers(5, 20)))
        occ = rng.random(geom.shape) < rng.uniform(0.03, 0.25)
        iy, ix = np.nonzero(occ)
        squares = [[(geom.origin_x_m + a * r, geom.origin_y_m + b * r),
                    (geom.origin_x_m + (a + 1) * r, geom.origin_y_m + b * r),
                    (geom.origin_x_m + (a + 1) * r, geom.origin_y_m + (b + 1) * r),
                    (geom.origin_x_m + a * r, geom.origin_y_m + (b + 1) * r)]
                   for a, b in zip(ix.tolist(), iy.tolist(), strict=True)]
        length, width = float(rng.uniform(0.05, 0.6)), float(rng.uniform(0.03, 0.4))
        fc = FootprintChecker(length, width)
        fc.set_cells(geom, occ)
        x0, y0, x1, y1 = geom.bounds
        reach = math.hypot(length, width) / 2
        for _ in range(100):
            pose = Pose2(float(rng.uniform(x0 - 0.3, x1 + 0.3)),
                         float(rng.uniform(y0 - 0.3, y1 + 0.3)),
                         float(rng.uniform(-math.pi, math.pi)))
            near = [sq for sq in squares  # exact pre-filter: squares beyond the reach circle
                    if sq[0][0] - reach - 1e-3 <= pose.x_m <= sq[1][0] + reach + 1e-3 and
                    sq[0][1] - reach - 1e-3 <= pose.y_m <= sq[2][1] + reach + 1e-3]
            want = any_overlap(pose, length, width, near)
            if want is None:
                continue
            checked += 1
            hits += want
            assert fc.hits_cells(pose) == want, (pose, length, width, r)
    assert checked > 700 and 0.1 * checked < hits < 0.9 * checked


def test_set_cells_key_skips_rebuild_and_errors():
    geom = GridGeometry(0.1, 0.0, 0.0, 10, 10)
    occ = np.zeros(geom.shape, dtype=bool)
    occ[5, 5] = True  # the cell [0.5, 0.6]²
    fc = FootprintChecker(0.2, 0.2)
    with pytest.raises(GeometryError):
        fc.hits_cells(Pose2(0, 0, 0))
    with pytest.raises(GeometryError):
        fc.hits_polygons(Pose2(0, 0, 0))
    fc.set_cells(geom, occ, key=1)
    assert fc.hits_cells(Pose2(0.55, 0.55, 0.0))
    assert not fc.hits_cells(Pose2(0.25, 0.25, 0.0))
    fc.set_cells(geom, np.zeros(geom.shape, dtype=bool), key=1)  # same key: kept
    assert fc.hits_cells(Pose2(0.55, 0.55, 0.0))
    fc.set_cells(geom, np.zeros(geom.shape, dtype=bool), key=2)  # new key: rebuilt
    assert not fc.hits_cells(Pose2(0.55, 0.55, 0.0))
    with pytest.raises(GeometryError):
        fc.hits_cells(Pose2(math.nan, 0.0, 0.0))
    with pytest.raises(GeometryError):
        FootprintChecker(0.0, 0.3)


def _tri_contains(tri, p) -> int:
    d = [_orient(tri[k], tri[(k + 1) % 3], p) for k in range(3)]
    return 1 if all(x > 0 for x in d) or all(x < 0 for x in d) else 0


@pytest.mark.parametrize("seed", range(3))
def test_triangulate_partitions_the_polygon(seed):
    rng = np.random.default_rng(200 + seed)
    for _ in range(40):
        k = int(rng.integers(3, 16))
        poly = star_polygon(rng, rng.uniform(-1, 1, 2), rng.uniform(0.2, 2.0), k,
                            convex=rng.random() < 0.3)
        tris = triangulate(np.array(poly))
        assert len(tris) == k - 2
        verts = {tuple(v) for v in poly}
        areas = []
        for t in tris:
            assert t.shape == (3, 2)
            assert all(tuple(v) in verts for v in t)
            a = 0.5 * _orient(t[0], t[1], t[2])
            assert a > 0  # CCW
            areas.append(a)
        assert sum(areas) == pytest.approx(abs(shoelace(poly)), rel=1e-12)
        # every point of the polygon lies in exactly one triangle, others in none
        for p in rng.uniform(-3, 3, size=(150, 2)):
            if min(_point_segment_distance(p, a, b) for a, b in _edges(poly)) < 1e-9:
                continue
            inside = point_in_polygon(p, poly)
            count = sum(_tri_contains(t, p) for t in tris)
            assert count == (1 if inside else 0) or (inside and count == 0 and any(
                min(_point_segment_distance(p, t[m], t[(m + 1) % 3]) for m in range(3)) < 1e-9
                for t in tris))


def test_triangulate_rejects_bad_polygons():
    with pytest.raises(GeometryError):
        triangulate(np.array([[0.0, 0.0], [1.0, 0.0]]))
    with pytest.raises(GeometryError):
        triangulate(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))  # zero area
    with pytest.raises(GeometryError):
        triangulate(np.array([[0.0, 0.0], [1.0, math.nan], [0.0, 1.0]]))
