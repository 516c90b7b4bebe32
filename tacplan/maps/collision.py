"""Footprint collision with python-fcl (the only module importing fcl).

The robot's footprint is a box (length × width, centred on the body) extruded to a slab;
obstacles are either occupied grid cells (one fcl box per cell, in a dynamic AABB tree
rebuilt only when the cell set changes) or polygons (ear-clipped into triangles, each an
fcl convex prism, so a footprint wholly inside a polygon still collides). Touching
(zero-distance) contact counts as collision.
"""

from __future__ import annotations

import math

import fcl
import numpy as np

from tacplan.errors import GeometryError
from tacplan.maps.grid import GridGeometry
from tacplan.types import Pose2

_SLAB_M = 1.0  # extrusion height: everything lives in the z = 0 plane


def _transform(pose: Pose2) -> fcl.Transform:
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return fcl.Transform(rot, np.array([pose.x_m, pose.y_m, 0.0]))


def triangulate(polygon: np.ndarray) -> list[np.ndarray]:
    """Ear-clip a simple polygon (K, 2) into K − 2 triangles (each (3, 2), CCW)."""
    pts = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise GeometryError(f"polygon needs >= 3 finite vertices, got {pts.tolist()}")
    area2 = float(np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1]))
    if abs(area2) < 1e-15:
        raise GeometryError(f"polygon {pts.tolist()} has zero area")
    if area2 < 0:
        pts = pts[::-1]
    idx = list(range(len(pts)))
    tris: list[np.ndarray] = []

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 10 * len(pts) ** 2:
            raise GeometryError(f"polygon {pts.tolist()} is not simple (cannot triangulate)")
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if cross(a, b, c) <= 1e-15:
                continue  # reflex or degenerate corner
            if any(cross(a, b, pts[j]) >= 0 and cross(b, c, pts[j]) >= 0 and
                   cross(c, a, pts[j]) >= 0 for j in idx if j not in (i0, i1, i2)):
                continue  # another vertex inside: not an ear
            tris.append(np.array([a, b, c]))
            del idx[k]
            break
        else:
            raise GeometryError(f"polygon {pts.tolist()} is not simple (no ear found)")
    tris.append(pts[idx])
    return tris


def _prism(tri: np.ndarray) -> fcl.Convex:
    h = _SLAB_M / 2
    verts = np.array([[*tri[0], -h], [*tri[1], -h], [*tri[2], -h],
                      [*tri[0], h], [*tri[1], h], [*tri[2], h]])
    faces = np.array([3, 0, 2, 1, 3, 3, 4, 5, 4, 0, 1, 4, 3, 4, 1, 2, 5, 4, 4, 2, 0, 3, 5])
    return fcl.Convex(verts, 5, faces)


class FootprintChecker:
    """Collision of a box footprint against grid cells and against polygons."""

    def __init__(self, length_m: float, width_m: float) -> None:
        if not (length_m > 0 and width_m > 0):
            raise GeometryError(f"footprint {length_m} x {width_m} m: sides must be > 0")
        self.length_m = length_m
        self.width_m = width_m
        self._box = fcl.CollisionObject(fcl.Box(length_m, width_m, _SLAB_M), fcl.Transform())
        self._cells_key: tuple | None = None
        self._cells_mgr: fcl.DynamicAABBTreeCollisionManager | None = None
        self._cells_objs: list = []
        self._poly_mgr: fcl.DynamicAABBTreeCollisionManager | None = None
        self._poly_objs: list = []

    # -- grid cells ----------------------------------------------------------------------
    def set_cells(self, geometry: GridGeometry, occupied: np.ndarray, key: object = None
                  ) -> None:
        """Use the True cells of ``occupied`` (ny, nx) as obstacles.

        ``key`` (e.g. the world model's version) skips the rebuild when unchanged.
        """
        k = (geometry, key) if key is not None else None
        if k is not None and k == self._cells_key:
            return
        iy, ix = np.nonzero(np.asarray(occupied, dtype=bool))
        cx, cy = geometry.cell_centre(ix, iy)
        r = geometry.resolution_m
        shape = fcl.Box(r, r, _SLAB_M)
        self._cells_objs = [fcl.CollisionObject(shape, fcl.Transform(np.array([x, y, 0.0])))
                            for x, y in zip(cx.tolist(), cy.tolist(), strict=True)]
        mgr = fcl.DynamicAABBTreeCollisionManager()
        if self._cells_objs:
            mgr.registerObjects(self._cells_objs)
        mgr.setup()
        self._cells_mgr = mgr
        self._cells_key = k

    def hits_cells(self, pose: Pose2) -> bool:
        """True when the footprint at ``pose`` overlaps an obstacle cell."""
        if self._cells_mgr is None:
            raise GeometryError("FootprintChecker.hits_cells: call set_cells first")
        return self._collide(self._cells_mgr, pose)

    # -- polygons ------------------------------------------------------------------------
    def set_polygons(self, polygons: list[np.ndarray]) -> None:
        """Use these simple polygons (each (K, 2), world frame) as obstacles."""
        objs = []
        for poly in polygons:
            for tri in triangulate(poly):
                objs.append(fcl.CollisionObject(_prism(tri), fcl.Transform()))
        mgr = fcl.DynamicAABBTreeCollisionManager()
        if objs:
            mgr.registerObjects(objs)
        mgr.setup()
        self._poly_objs = objs
        self._poly_mgr = mgr

    def hits_polygons(self, pose: Pose2) -> bool:
        """True when the footprint at ``pose`` overlaps a polygon."""
        if self._poly_mgr is None:
            raise GeometryError("FootprintChecker.hits_polygons: call set_polygons first")
        return self._collide(self._poly_mgr, pose)

    def _collide(self, mgr: fcl.DynamicAABBTreeCollisionManager, pose: Pose2) -> bool:
        if not pose.is_finite():
            raise GeometryError(f"pose {pose} is not finite")
        self._box.setTransform(_transform(pose))
        data = fcl.CollisionData()
        mgr.collide(self._box, data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)
