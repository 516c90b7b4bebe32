"""CB-V: the monocular camera baseline — the clearance policy on a grid built from camera
detections instead of touch.

The paper's camera baseline (Mazurick & Ferworn, *Traversal by Touch*, Sensors 2025, §4.4):
the same reactive choice as M1, ``J(θ) = 1/d_free(θ) + λ_g·|wrap(θ − θ_ref)|/π`` (λ_g from
``[policy]``; 0 gives M1's cost exactly), over the same ray fan ``[rays]``, with ``d_free``
read from CB-V's own log-odds occupancy grid (:class:`~tacplan.maps.occupancy.Occupancy`,
clamp and state thresholds from ``[occupancy]``, cell size ``[cbv].resolution_m``, covering
the world model's bounds). CB-V never reads touch: no contact slow-down, no memory, no τ̂.

Grid updates per tick, for each :class:`~tacplan.local.protocol.CameraDetections` frame handed
in (placed at the tick's pose; detections beyond ``max_range_m`` ignored): the cells along
each camera ray from the camera's optical centre to one cell short of the detected point are
lowered by ``l_free`` (each cell once per frame), then each detected point's cell is raised
by ``l_hit``. Bearings without a detection carry no evidence (in the dark nearly nothing is
detected, so nearly nothing becomes known — the lighting dependence of CB-V). The body's
footprint is marked free (``[occupancy].l_footprint``) when the body moved half a cell or
turned 2° since the last marking, as in the world model.

``d_free`` is computed exactly as :meth:`tacplan.maps.world.WorldModel.evaluate_rays` does
(first OCCUPIED sample, first UNKNOWN sample plus ``[rays].optimism_m``, clipped to one step
… horizon). Selection and command shaping are M1's (:mod:`tacplan.local.reactive`).
"""

from __future__ import annotations

import math

import numpy as np

from tacplan.config import Config
from tacplan.local.protocol import CameraDetections, Decision, PolicyInput
from tacplan.local.reactive import CommandShaper, half_bin, route_term, select_min
from tacplan.maps.grid import GridGeometry, RaySet, box_vertices, candidate_headings
from tacplan.maps.occupancy import Occupancy
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, wrap_angle

_FOOTPRINT_TURN_RAD = math.radians(2.0)


def ray_free_distance(occ: Occupancy, rays: RaySet, geom: GridGeometry, pose: Pose2,
                      optimism_m: float) -> np.ndarray:
    """``d_free`` (m) per ray of ``rays`` at ``pose`` on ``occ`` (the world model's rule)."""
    idx = rays.sample_cells(pose, geom)
    n, h = rays.n, rays.step_m
    lo = np.take(occ.padded_flat, idx)
    blocked = lo > occ.l_occupied
    j = blocked.argmax(axis=1)
    j[~blocked[rays.row_index, j]] = n
    unknown = (lo >= occ.l_free) & ~blocked
    i = unknown.argmax(axis=1)
    i[~unknown[rays.row_index, i]] = n
    return np.clip(np.minimum((j + 1) * h, i * h + optimism_m), h, rays.horizon_m)


class CBVPolicy:
    """The camera baseline (module docstring); its grid is :attr:`occupancy` on
    :attr:`geometry`."""

    name = "cbv"

    def __init__(self, config: Config, world: WorldModel) -> None:
        self.config = config
        c = config.cbv
        x0, y0, x1, y1 = world.geometry.bounds
        self.geometry = GridGeometry.from_bounds(x0, y0, x1, y1, c.resolution_m)
        self.occupancy = Occupancy(self.geometry.shape, config.occupancy)
        self.rays = RaySet(candidate_headings(config.rays.count,
                                              math.radians(config.rays.arc_deg)),
                           config.rays.horizon_m, c.resolution_m)
        self.shaper = CommandShaper.from_config(config)
        self._half_bin = half_bin(self.rays.rel_headings)
        self._lambda_g = config.policy.lambda_g
        self._footprint_pose: Pose2 | None = None
        self.frames_seen = 0
        self._slot = np.zeros(self.geometry.size, dtype=np.int64)  # dedup scratch

    def _distinct(self, cells: np.ndarray) -> np.ndarray:
        """The distinct cells of ``cells`` (one per value, order kept), without a sort: each
        cell's scratch slot remembers the last position that wrote it."""
        pos = np.arange(cells.size)
        self._slot[cells] = pos
        return cells[self._slot[cells] == pos]

    # -- the camera grid ----------------------------------------------------------------
    def integrate(self, pose: Pose2, frame: CameraDetections) -> None:
        """Carve free space along each detection's camera ray and mark its point occupied."""
        c = self.config.cbv
        ok = np.isfinite(frame.bearings_rad) & np.isfinite(frame.ranges_m) & \
            (frame.ranges_m >= 0) & (frame.ranges_m <= c.max_range_m)
        self.frames_seen += 1
        if not ok.any():
            return
        b, r = frame.bearings_rad[ok], frame.ranges_m[ok]
        ox, oy = pose.to_world(frame.origin_x_m, frame.origin_y_m)
        th = pose.yaw_rad + b
        ct, st = np.cos(th), np.sin(th)
        res = self.geometry.resolution_m
        step = 0.5 * res
        s = step * np.arange(1, math.ceil(float(r.max()) / step) + 1)
        along = s[None, :] < (r - res)[:, None]
        if along.any():
            xs = ox + ct[:, None] * s[None, :]
            ys = oy + st[:, None] * s[None, :]
            cells, _ = self.geometry.cells_of_points(xs[along], ys[along])
            self.occupancy.add(self._distinct(cells), c.l_free, unique=True)
        hits, _ = self.geometry.cells_of_points(ox + ct * r, oy + st * r)
        self.occupancy.add(hits, c.l_hit)

    def _footprint(self, pose: Pose2) -> None:
        fp = self._footprint_pose
        if (fp is not None and math.hypot(pose.x_m - fp.x_m, pose.y_m - fp.y_m) <
                0.5 * self.geometry.resolution_m and
                abs(wrap_angle(pose.yaw_rad - fp.yaw_rad)) < _FOOTPRINT_TURN_RAD):
            return
        rc = self.config.robot
        cells = self.geometry.cells_in_convex_polygon(box_vertices(pose, rc.length_m,
                                                                   rc.width_m))
        self.occupancy.add(cells, self.config.occupancy.l_footprint, unique=True)
        self._footprint_pose = pose

    def d_free(self, pose: Pose2) -> np.ndarray:
        """Free distance (m) per ray on the camera grid."""
        return ray_free_distance(self.occupancy, self.rays, self.geometry, pose,
                                 self.config.rays.optimism_m)

    # -- the policy ---------------------------------------------------------------------
    def decide(self, inp: PolicyInput) -> Decision:
        """Integrate the new frames, then M1's choice on the camera grid (raises InputError)."""
        inp.check()
        pose = inp.pose
        for frame in inp.camera:
            self.integrate(pose, frame)
        self._footprint(pose)
        d = self.d_free(pose)
        headings = self.rays.headings(pose)
        cost = 1.0 / d
        if self._lambda_g > 0 and inp.theta_ref_rad is not None:
            cost = cost + self._lambda_g * route_term(headings, inp.theta_ref_rad)
        rel_all = self.rays.rel_headings
        k = select_min(cost, rel_all)
        rel = float(rel_all[k])
        d_ahead = self.shaper.d_ahead(rel, rel_all, d, self._half_bin)
        cmd = self.shaper.command(rel, d_ahead, False)
        return Decision(cmd, wrap_angle(pose.yaw_rad + rel), rel, k, headings, cost,
                        d_ahead, False, self.name)

    def reset(self) -> None:
        """Forget the camera grid."""
        self.occupancy = Occupancy(self.geometry.shape, self.config.occupancy)
        self._footprint_pose = None
        self.frames_seen = 0
