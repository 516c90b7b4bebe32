"""Grid geometry: cells, world↔cell conversion, convex-polygon rasterisation, ray sampling.

Arrays are indexed ``[iy, ix]`` with shape ``(ny, nx)``; cell ``(ix, iy)`` covers
``[ox + ix·r, ox + (ix+1)·r) × [oy + iy·r, oy + (iy+1)·r)`` where ``(ox, oy)`` is the world
position of the lower-left corner of cell (0, 0) — the ROS map_server convention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.errors import GeometryError
from tacplan.types import Pose2


@dataclass(frozen=True, slots=True)
class GridGeometry:
    """Resolution (m per cell), origin (m, world frame) and size (cells) of a grid."""

    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    nx: int
    ny: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise GeometryError(f"grid resolution_m = {self.resolution_m!r}: must be > 0")
        if not (math.isfinite(self.origin_x_m) and math.isfinite(self.origin_y_m)):
            raise GeometryError(
                f"grid origin = ({self.origin_x_m!r}, {self.origin_y_m!r}): must be finite")
        if self.nx < 1 or self.ny < 1:
            raise GeometryError(f"grid size {self.nx} x {self.ny}: must be at least 1 x 1")

    @classmethod
    def from_bounds(cls, x_min: float, y_min: float, x_max: float, y_max: float,
                    resolution_m: float) -> GridGeometry:
        """The smallest grid at ``resolution_m`` covering the rectangle (min corner kept)."""
        vals = (x_min, y_min, x_max, y_max)
        if not all(math.isfinite(v) for v in vals) or x_max <= x_min or y_max <= y_min:
            raise GeometryError(f"bounds {vals}: need finite XMIN < XMAX and YMIN < YMAX")
        nx = max(1, math.ceil((x_max - x_min) / resolution_m - 1e-9))
        ny = max(1, math.ceil((y_max - y_min) / resolution_m - 1e-9))
        return cls(resolution_m, x_min, y_min, nx, ny)

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(ny, nx)``."""
        return (self.ny, self.nx)

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.nx * self.ny

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` in metres."""
        r = self.resolution_m
        return (self.origin_x_m, self.origin_y_m,
                self.origin_x_m + self.nx * r, self.origin_y_m + self.ny * r)

    def world_to_cell(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(ix, iy)`` (int64 arrays, possibly outside the grid) of points."""
        ix = np.floor((np.asarray(x_m, dtype=np.float64) - self.origin_x_m) / self.resolution_m)
        iy = np.floor((np.asarray(y_m, dtype=np.float64) - self.origin_y_m) / self.resolution_m)
        return ix.astype(np.int64), iy.astype(np.int64)

    def cell_centre(self, ix, iy) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates of cell centres."""
        r = self.resolution_m
        return (self.origin_x_m + (np.asarray(ix) + 0.5) * r,
                self.origin_y_m + (np.asarray(iy) + 0.5) * r)

    def in_bounds(self, ix, iy) -> np.ndarray:
        """Boolean mask of cells inside the grid."""
        ix, iy = np.asarray(ix), np.asarray(iy)
        return (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)

    def flat(self, ix, iy) -> np.ndarray:
        """Row-major flat indices ``iy·nx + ix`` (caller ensures in-bounds)."""
        return np.asarray(iy, dtype=np.int64) * self.nx + np.asarray(ix, dtype=np.int64)

    def cells_of_points(self, x_m, y_m) -> tuple[np.ndarray, int]:
        """Flat indices of the in-grid points, and how many points fell outside."""
        ix, iy = self.world_to_cell(x_m, y_m)
        ok = self.in_bounds(ix, iy)
        return self.flat(ix[ok], iy[ok]), int(ok.size - np.count_nonzero(ok))

    def cell_of(self, x_m: float, y_m: float) -> int | None:
        """Flat index of the cell holding one point, or None off the grid (scalar path)."""
        ix = math.floor((x_m - self.origin_x_m) / self.resolution_m)
        iy = math.floor((y_m - self.origin_y_m) / self.resolution_m)
        if 0 <= ix < self.nx and 0 <= iy < self.ny:
            return iy * self.nx + ix
        return None

    def cells_in_convex_polygon(self, vertices) -> np.ndarray:
        """Flat indices (unique, row-major order) of the cells whose centres lie inside a
        convex polygon.

        ``vertices`` is a (K, 2) array or a sequence of (x, y), in either winding; K >= 3.
        Boundary points count as inside.
        """
        v = [(float(a), float(b)) for a, b in vertices]
        if len(v) < 3 or not all(math.isfinite(a) and math.isfinite(b) for a, b in v):
            raise GeometryError(f"convex polygon needs >= 3 finite vertices, got {v}")
        r = self.resolution_m
        ox, oy = self.origin_x_m, self.origin_y_m
        xs = [p[0] for p in v]
        ys = [p[1] for p in v]
        ix0 = max(math.floor((min(xs) - ox) / r), 0)
        iy0 = max(math.floor((min(ys) - oy) / r), 0)
        ix1 = min(math.floor((max(xs) - ox) / r), self.nx - 1)
        iy1 = min(math.floor((max(ys) - oy) / r), self.ny - 1)
        if ix1 < ix0 or iy1 < iy0:
            return np.empty(0, dtype=np.int64)
        k = len(v)
        area2 = sum(v[i][0] * v[(i + 1) % k][1] - v[(i + 1) % k][0] * v[i][1] for i in range(k))
        sign = 1.0 if area2 >= 0 else -1.0
        px = ox + (np.arange(ix0, ix1 + 1) + 0.5) * r  # (W,)
        py = (oy + (np.arange(iy0, iy1 + 1) + 0.5) * r)[:, None]  # (H, 1)
        inside = np.ones((iy1 - iy0 + 1, ix1 - ix0 + 1), dtype=bool)
        for i in range(k):
            (x0, y0), (x1, y1) = v[i], v[(i + 1) % k]
            ex, ey = sign * (x1 - x0), sign * (y1 - y0)
            # left of (or on) the edge for CCW: ex·(py − y0) − ey·(px − x0) ≥ 0
            inside &= (ex * (py - y0)) >= (ey * (px - x0)) - 1e-12
        jy, jx = np.nonzero(inside)
        return (jy + iy0) * self.nx + (jx + ix0)


def box_vertices(pose: Pose2, length_m: float, width_m: float,
                 offset_x_m: float = 0.0) -> np.ndarray:
    """Corners (4, 2) of a box centred ``offset_x_m`` ahead of ``pose``, CCW."""
    hl, hw = length_m / 2.0, width_m / 2.0
    local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
    local[:, 0] += offset_x_m
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + [pose.x_m, pose.y_m]


def candidate_headings(count: int, arc_rad: float) -> np.ndarray:
    """Relative candidate headings (rad, body frame) centred on 0.

    A full circle gives ``count`` evenly spaced headings starting at -pi (0 included when
    ``count`` is even); a partial arc spans ``[-arc/2, arc/2]`` inclusive.
    """
    if count < 1:
        raise GeometryError(f"rays count = {count}: must be >= 1")
    if count == 1:
        return np.zeros(1)
    if arc_rad >= 2 * math.pi - 1e-12:
        return -math.pi + np.arange(count) * (2 * math.pi / count)
    return np.linspace(-arc_rad / 2, arc_rad / 2, count)


class RaySet:
    """A fixed fan of rays sampled every ``step_m`` out to ``horizon_m``.

    Samples lie at ``s_k = k·step_m`` for ``k = 1 … n``, ``n = round(horizon_m / step_m)``.
    The relative headings and sample offsets are built once; :meth:`sample` rotates them to a
    pose and returns cell indices for all rays at once.
    """

    def __init__(self, rel_headings_rad: np.ndarray, horizon_m: float, step_m: float) -> None:
        if not (horizon_m > 0 and step_m > 0):
            raise GeometryError(f"ray horizon {horizon_m!r} and step {step_m!r} must be > 0")
        self.rel_headings = np.asarray(rel_headings_rad, dtype=np.float64).copy()
        self.step_m = float(step_m)
        self.n = max(1, round(horizon_m / step_m))
        self.horizon_m = self.n * self.step_m
        self.s = self.step_m * np.arange(1, self.n + 1, dtype=np.float64)
        self.row_index = np.arange(len(self.rel_headings))
        self._s_cells_for = math.nan
        self._s_cells_cache = self.s
        if len(self.rel_headings) > 1:
            d = np.diff(np.sort(self.rel_headings))
            self.bin_width_rad = float(d.min()) if d.size else 2 * math.pi
        else:
            self.bin_width_rad = 2 * math.pi

    def _s_cells(self, resolution_m: float) -> np.ndarray:
        if self._s_cells_for != resolution_m:
            self._s_cells_cache = self.s / resolution_m
            self._s_cells_for = resolution_m
        return self._s_cells_cache

    @property
    def count(self) -> int:
        """Number of rays."""
        return len(self.rel_headings)

    def headings(self, pose: Pose2) -> np.ndarray:
        """World-frame headings of the rays at ``pose``."""
        return pose.yaw_rad + self.rel_headings

    def sample(self, pose: Pose2, geom: GridGeometry) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell indices (R, n) of every sample and a mask of the in-grid ones.

        Out-of-grid samples get index ``geom.size`` (one past the last cell: the sentinel
        of padded storage) and ``False`` in the mask.
        """
        idx = self.sample_cells(pose, geom)
        return idx, idx != geom.size

    def sample_cells(self, pose: Pose2, geom: GridGeometry) -> np.ndarray:
        """Flat cell indices (R, n) of every sample; off-grid samples get ``geom.size``."""
        r = geom.resolution_m
        th = pose.yaw_rad + self.rel_headings
        sc = self._s_cells(r)
        bx = (pose.x_m - geom.origin_x_m) / r
        by = (pose.y_m - geom.origin_y_m) / r
        fx = bx + np.cos(th)[:, None] * sc
        fy = by + np.sin(th)[:, None] * sc
        reach = sc[-1] + 1.0
        if reach <= bx < geom.nx - reach and reach <= by < geom.ny - reach:
            # every sample is inside the grid: no per-sample bounds test
            return fy.astype(np.int64) * geom.nx + fx.astype(np.int64)
        ok = (fx >= 0.0) & (fx < geom.nx) & (fy >= 0.0) & (fy < geom.ny)
        idx = fy.astype(np.int64) * geom.nx + fx.astype(np.int64)
        idx[~ok] = geom.size
        return idx
