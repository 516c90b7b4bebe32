"""Exact planar geometry of a course: segments, polygons, circles and the queries the
simulator asks of them.

Everything is in metres in the course (world) frame. Arrays of points are ``(N, 2)``.
The functions are vectorised over the geometry (and over rays or points where it matters);
:class:`Scene` bundles a course's static geometry into the flat arrays the queries need,
so one query costs a handful of numpy operations whatever the number of walls.

Solid obstacles are polygons (their edges become segments, their interiors count for
point-inside tests) and circles. Walls are zero-thickness segments.
"""

from __future__ import annotations

import math

import numpy as np

from tacplan.errors import GeometryError

_EPS = 1e-12
_TINY = 1e-300  # guards divisions by squared lengths without biasing short segments


def _as_points(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise GeometryError(f"{name}: expected (N, 2) points, got shape {np.shape(a)}")
    return arr


def segment_intersection(p0, p1, a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intersection of segments ``p0→p1`` with segments ``a→b`` (broadcast over rows).

    Returns ``(t, u, hit)``: the parameters along ``p0→p1`` and ``a→b`` (0..1) of the
    crossing point and a boolean mask of the pairs that intersect. Collinear overlapping
    pairs are reported as touching at the first overlap point along ``p0→p1``.
    """
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    r = p1 - p0
    s = b - a
    qp = a - p0
    denom = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    tn = qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]
    un = qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = tn / denom
        u = un / denom
    par = np.abs(denom) < _EPS
    hit = ~par & (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    # Collinear pairs (a on the line of p0→p1): overlap of [0, 1] and [ta, tb] along r.
    rr_raw = np.sum(r * r, axis=-1)
    col = par & (np.abs(un) < 1e-9 * np.sqrt(np.maximum(rr_raw, _EPS))) & (rr_raw > _EPS)
    if np.any(col):
        rr = np.maximum(rr_raw, _EPS)
        ta = np.sum(qp * r, axis=-1) / rr
        tb = np.sum((b - p0) * r, axis=-1) / rr
        lo = np.minimum(ta, tb)
        hi = np.maximum(ta, tb)
        ov = col & (hi >= 0.0) & (lo <= 1.0)
        t0 = np.clip(lo, 0.0, 1.0)
        t = np.where(ov, t0, t)
        ss = np.maximum(np.sum(s * s, axis=-1), _TINY)
        pt = p0 + t0[..., None] * r
        u = np.where(ov, np.sum((pt - a) * s, axis=-1) / ss, u)
        hit = hit | ov
    # A degenerate p0→p1 is a point: it hits when it lies on a→b.
    pt_p = rr_raw <= _EPS
    if np.any(pt_p):
        ss = np.maximum(np.sum(s * s, axis=-1), _TINY)
        uu = np.clip(np.sum((p0 - a) * s, axis=-1) / ss, 0.0, 1.0)
        e = p0 - (a + uu[..., None] * s)
        on = pt_p & (np.sum(e * e, axis=-1) <= 1e-18)
        t = np.where(pt_p, 0.0, t)
        u = np.where(pt_p, uu, u)
        hit = np.where(pt_p, on, hit)
    return t, u, hit


def segments_intersect(p0, p1, a, b) -> np.ndarray:
    """Boolean mask: does segment ``p0→p1`` meet segment ``a→b`` (touching counts)."""
    return segment_intersection(p0, p1, a, b)[2]


def point_segment_distance(points, a, b) -> np.ndarray:
    """Distances ``(P, N)`` from each of ``P`` points to each of ``N`` segments ``a→b``."""
    p = _as_points(points, "points")[:, None, :]
    a = _as_points(a, "a")[None]
    d = _as_points(b, "b")[None] - a
    dd = np.maximum(np.sum(d * d, axis=-1), _TINY)
    t = np.clip(np.sum((p - a) * d, axis=-1) / dd, 0.0, 1.0)
    q = a + t[..., None] * d
    return np.hypot(p[..., 0] - q[..., 0], p[..., 1] - q[..., 1])


def point_in_polygon(points, polygon) -> np.ndarray:
    """Even-odd test of ``P`` points against one simple polygon ``(V, 2)``, V >= 3.

    Points exactly on an edge may fall either way. Raises GeometryError for < 3 vertices.
    """
    v = _as_points(polygon, "polygon")
    if len(v) < 3:
        raise GeometryError(f"polygon needs >= 3 vertices, got {len(v)}")
    p = _as_points(points, "points")
    x, y = p[:, 0:1], p[:, 1:2]
    x0, y0 = v[:, 0][None], v[:, 1][None]
    w = np.roll(v, -1, axis=0)
    x1, y1 = w[:, 0][None], w[:, 1][None]
    straddle = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    cross = straddle & (x < xc)
    return (np.count_nonzero(cross, axis=1) % 2) == 1


def polygon_edges(polygon) -> tuple[np.ndarray, np.ndarray]:
    """Edge start and end points ``(V, 2)`` each of a closed polygon."""
    v = _as_points(polygon, "polygon")
    return v.copy(), np.roll(v, -1, axis=0)


def polygon_area(polygon) -> float:
    """Signed area (m², positive counter-clockwise) of a polygon."""
    v = _as_points(polygon, "polygon")
    w = np.roll(v, -1, axis=0)
    return 0.5 * float(np.sum(v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]))


def polygon_self_intersects(polygon) -> bool:
    """True when two non-adjacent edges of the polygon meet (it is not simple)."""
    a, b = polygon_edges(polygon)
    n = len(a)
    if n < 4:
        return False
    _, _, hit = segment_intersection(a[:, None], b[:, None], a[None], b[None])
    i, j = np.nonzero(np.triu(hit, k=1))
    adjacent = (j - i == 1) | ((i == 0) & (j == n - 1))
    return bool(np.any(~adjacent))


def box_polygon(cx: float, cy: float, length_m: float, width_m: float,
                yaw_rad: float = 0.0) -> np.ndarray:
    """Corners ``(4, 2)`` (counter-clockwise) of a box centred at ``(cx, cy)``."""
    hl, hw = length_m / 2.0, width_m / 2.0
    local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return local @ np.array([[c, s], [-s, c]]) + [cx, cy]


def circle_polygon(cx: float, cy: float, radius_m: float, n: int = 32) -> np.ndarray:
    """An ``n``-gon inscribed in a circle (for drawing)."""
    th = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([cx + radius_m * np.cos(th), cy + radius_m * np.sin(th)])


class Scene:
    """A course's static geometry as flat arrays, with exact queries.

    ``segments`` are all walls and polygon edges; ``circles`` are circular solids;
    ``solids`` are the polygons whose interiors are solid (for inside tests). Build it
    once per course; the queries never allocate Python objects per element.
    """

    def __init__(self, seg_a, seg_b, circle_c=None, circle_r=None,
                 solids: tuple[np.ndarray, ...] = ()) -> None:
        self.a = _as_points(seg_a, "seg_a") if len(seg_a) else np.zeros((0, 2))
        self.b = _as_points(seg_b, "seg_b") if len(seg_b) else np.zeros((0, 2))
        if self.a.shape != self.b.shape:
            raise GeometryError("segment start and end arrays differ in shape")
        cc = np.zeros((0, 2)) if circle_c is None or len(circle_c) == 0 else \
            _as_points(circle_c, "circle_c")
        cr = np.zeros(0) if circle_r is None else np.asarray(circle_r, dtype=np.float64)
        if len(cc) != len(cr):
            raise GeometryError("circle centre and radius arrays differ in length")
        self.cc = cc
        self.cr = cr
        self.solids = tuple(_as_points(s, "solid") for s in solids)
        self.d = self.b - self.a
        self.dd = np.maximum(np.sum(self.d * self.d, axis=1), _TINY)
        for arr in (self.a, self.b, self.d, self.dd, self.cc, self.cr):
            arr.setflags(write=False)
        self.n_segments = len(self.a)
        self.n_circles = len(self.cc)

    # --- bounds -----------------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of all geometry (m)."""
        xs = [self.a[:, 0], self.b[:, 0], self.cc[:, 0] - self.cr, self.cc[:, 0] + self.cr]
        ys = [self.a[:, 1], self.b[:, 1], self.cc[:, 1] - self.cr, self.cc[:, 1] + self.cr]
        x = np.concatenate(xs)
        y = np.concatenate(ys)
        if x.size == 0:
            raise GeometryError("empty scene has no bounds")
        return float(x.min()), float(y.min()), float(x.max()), float(y.max())

    # --- point queries ----------------------------------------------------------------
    def inside_solid(self, points) -> np.ndarray:
        """Mask of points strictly inside a solid polygon or circle."""
        p = _as_points(points, "points")
        out = np.zeros(len(p), dtype=bool)
        for poly in self.solids:
            out |= point_in_polygon(p, poly)
        if self.n_circles:
            dx = p[:, 0:1] - self.cc[None, :, 0]
            dy = p[:, 1:2] - self.cc[None, :, 1]
            out |= np.any(dx * dx + dy * dy < self.cr[None] ** 2, axis=1)
        return out

    def distance(self, x_m: float, y_m: float) -> float:
        """Distance (m) from a point to the nearest wall, edge or circle boundary.

        Points inside a solid are not detected here (use :meth:`inside_solid`).
        """
        best = math.inf
        if self.n_segments:
            px = x_m - self.a[:, 0]
            py = y_m - self.a[:, 1]
            t = np.clip((px * self.d[:, 0] + py * self.d[:, 1]) / self.dd, 0.0, 1.0)
            ex = px - t * self.d[:, 0]
            ey = py - t * self.d[:, 1]
            best = math.sqrt(float(np.min(ex * ex + ey * ey)))
        if self.n_circles:
            dc = np.hypot(x_m - self.cc[:, 0], y_m - self.cc[:, 1]) - self.cr
            best = min(best, float(np.min(np.abs(dc))))
        return best

    def distances(self, points) -> np.ndarray:
        """Distances ``(P,)`` from points to the nearest geometry boundary (vectorised)."""
        p = _as_points(points, "points")
        best = np.full(len(p), np.inf)
        if self.n_segments:
            best = point_segment_distance(p, self.a, self.b).min(axis=1)
        if self.n_circles:
            dc = np.hypot(p[:, 0:1] - self.cc[None, :, 0], p[:, 1:2] - self.cc[None, :, 1])
            best = np.minimum(best, np.abs(dc - self.cr[None]).min(axis=1))
        return best

    # --- rays -------------------------------------------------------------------------
    def ray_cast(self, ox: float, oy: float, angles_rad, max_range_m: float
                 ) -> tuple[np.ndarray, np.ndarray]:
        """First hit of each ray from ``(ox, oy)`` along ``angles_rad`` (world frame).

        Returns ``(range_m, kind)``: the distance to the first hit (``inf`` when nothing is
        hit within ``max_range_m``) and what was hit (index into the segments, or
        ``n_segments + j`` for circle ``j``; ``-1`` for no hit).
        """
        th = np.asarray(angles_rad, dtype=np.float64).reshape(-1)
        dx = np.cos(th)[:, None]
        dy = np.sin(th)[:, None]
        best = np.full(th.shape, np.inf)
        kind = np.full(th.shape, -1, dtype=np.int64)
        if self.n_segments:
            qx = (self.a[:, 0] - ox)[None]
            qy = (self.a[:, 1] - oy)[None]
            sx = self.d[:, 0][None]
            sy = self.d[:, 1][None]
            den = dx * sy - dy * sx
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                t = (qx * sy - qy * sx) / den
                u = (qx * dy - qy * dx) / den
            ok = (np.abs(den) > _EPS) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
            t = np.where(ok, t, np.inf)
            j = np.argmin(t, axis=1)
            best = t[np.arange(len(th)), j]
            kind = np.where(np.isfinite(best), j, -1)
        if self.n_circles:
            fx = (ox - self.cc[:, 0])[None]
            fy = (oy - self.cc[:, 1])[None]
            bq = fx * dx + fy * dy
            cq = (fx * fx + fy * fy - self.cr[None] ** 2)
            disc = bq * bq - cq
            sq = np.sqrt(np.maximum(disc, 0.0))
            t1 = -bq - sq
            t2 = -bq + sq
            tc = np.where(t1 >= 0.0, t1, np.where(t2 >= 0.0, 0.0, np.inf))
            tc = np.where(disc >= 0.0, tc, np.inf)
            jc = np.argmin(tc, axis=1)
            bc = tc[np.arange(len(th)), jc]
            closer = bc < best
            best = np.where(closer, bc, best)
            kind = np.where(closer, self.n_segments + jc, kind)
        far = best > max_range_m
        best = np.where(far, np.inf, best)
        kind = np.where(far, -1, kind)
        return best, kind

    # --- segment and footprint tests --------------------------------------------------
    def segment_hits(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """True when the segment ``(x0, y0)→(x1, y1)`` meets any geometry."""
        if self.n_segments:
            rx, ry = x1 - x0, y1 - y0
            qx = self.a[:, 0] - x0
            qy = self.a[:, 1] - y0
            sx, sy = self.d[:, 0], self.d[:, 1]
            den = rx * sy - ry * sx
            tn = qx * sy - qy * sx
            un = qx * ry - qy * rx
            # Sign-safe interval test without division: 0 <= tn/den <= 1 etc.
            sgn = np.where(den < 0.0, -1.0, 1.0)
            den_a = den * sgn
            tn = tn * sgn
            un = un * sgn
            hit = (den_a > _EPS) & (tn >= 0.0) & (tn <= den_a) & (un >= 0.0) & (un <= den_a)
            if np.any(hit):
                return True
        if self.n_circles:
            rx, ry = x1 - x0, y1 - y0
            rr = max(rx * rx + ry * ry, _TINY)
            t = np.clip(((self.cc[:, 0] - x0) * rx + (self.cc[:, 1] - y0) * ry) / rr, 0.0, 1.0)
            ex = x0 + t * rx - self.cc[:, 0]
            ey = y0 + t * ry - self.cc[:, 1]
            if np.any(ex * ex + ey * ey <= self.cr * self.cr):
                return True
        return False

    def box_collides(self, x_m: float, y_m: float, yaw_rad: float,
                     half_length_m: float, half_width_m: float) -> bool:
        """True when a box centred at ``(x_m, y_m)`` with heading ``yaw_rad`` overlaps any
        geometry (exact separating-axis test for segments, clamp test for circles).

        A box entirely inside a solid polygon without touching its edges is not reported;
        the simulator never lets the body get there (it starts outside and cannot cross).
        """
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        hl, hw = half_length_m, half_width_m
        if self.n_segments:
            ax0 = self.a[:, 0] - x_m
            ay0 = self.a[:, 1] - y_m
            bx0 = self.b[:, 0] - x_m
            by0 = self.b[:, 1] - y_m
            ax = c * ax0 + s * ay0
            ay = -s * ax0 + c * ay0
            bx = c * bx0 + s * by0
            by = -s * bx0 + c * by0
            ov = (np.maximum(ax, bx) >= -hl) & (np.minimum(ax, bx) <= hl) & \
                (np.maximum(ay, by) >= -hw) & (np.minimum(ay, by) <= hw)
            if np.any(ov):
                nx = ay - by
                ny = bx - ax
                c0 = nx * ax + ny * ay  # n · a (the box centre is the origin)
                sep = np.abs(c0) > np.abs(nx) * hl + np.abs(ny) * hw
                if np.any(ov & ~sep):
                    return True
        if self.n_circles:
            cx0 = self.cc[:, 0] - x_m
            cy0 = self.cc[:, 1] - y_m
            lx = c * cx0 + s * cy0
            ly = -s * cx0 + c * cy0
            ex = lx - np.clip(lx, -hl, hl)
            ey = ly - np.clip(ly, -hw, hw)
            if np.any(ex * ex + ey * ey <= self.cr * self.cr):
                return True
        return False

    # --- arm sweep primitive ----------------------------------------------------------
    def disc_segments(self, cx: float, cy: float, radius_m: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The parts of all segments inside the disc of ``radius_m`` about ``(cx, cy)``.

        Returns ``(p, q, on_p, on_q, index)``: clipped end points ``(K, 2)`` relative to the
        centre, flags telling whether each clipped end lies on the disc's rim (True) or is a
        true segment end inside the disc (False), and the segment indices kept.
        """
        if not self.n_segments:
            z = np.zeros((0, 2))
            return z, z, np.zeros(0, bool), np.zeros(0, bool), np.zeros(0, np.int64)
        fx = self.a[:, 0] - cx
        fy = self.a[:, 1] - cy
        dx, dy = self.d[:, 0], self.d[:, 1]
        aq = self.dd
        bq = fx * dx + fy * dy
        cq = fx * fx + fy * fy - radius_m * radius_m
        disc = bq * bq - aq * cq
        keep = disc > 0.0
        if not np.any(keep):
            z = np.zeros((0, 2))
            return z, z, np.zeros(0, bool), np.zeros(0, bool), np.zeros(0, np.int64)
        idx = np.nonzero(keep)[0]
        sq = np.sqrt(disc[idx])
        t0 = (-bq[idx] - sq) / aq[idx]
        t1 = (-bq[idx] + sq) / aq[idx]
        inside = (t1 >= 0.0) & (t0 <= 1.0)
        idx = idx[inside]
        t0 = t0[inside]
        t1 = t1[inside]
        on_p = t0 > 0.0
        on_q = t1 < 1.0
        t0 = np.maximum(t0, 0.0)
        t1 = np.minimum(t1, 1.0)
        fxi, fyi, dxi, dyi = fx[idx], fy[idx], dx[idx], dy[idx]
        p = np.column_stack([fxi + t0 * dxi, fyi + t0 * dyi])
        q = np.column_stack([fxi + t1 * dxi, fyi + t1 * dyi])
        return p, q, on_p, on_q, idx
