"""The world model: occupancy + decaying tactile memory + terrain proxies, built from touch.

One :class:`WorldModel` lives in the odometry frame. Each tactile sample is one tick of the
memory (paper §4.3); a sample whose FSR reading reaches ``terrain.contact_force_n`` is a
contact at the tentacle tip (:mod:`tacplan.maps.kinematics`). Per sample:

1. the memory decays by ``2^(−dt/T½)`` and gains α at the contact cell (and, with
   ``[policy] mem_strip_width_m > 0``, at every cell of the strip field within half that
   width of it: :mod:`tacplan.maps.memory`). With ``[memory] contact_arc_m = a > 0`` the
   "x" of the paper's ``α·1{contact at x}`` is every cell of the *contact arc* instead — the
   bent arm (joint φ, bend β, :meth:`~tacplan.maps.kinematics.TentacleKinematics.
   arm_points_robot`) at arc lengths ``s ∈ [max(L − a, 0), L]``, sampled every half cell,
   each distinct cell α once (§4.3: "the CNT flexure localizes contact arcs along the
   arm"). The arm lies in free space, so this memory sits where rays pass before ``d_free``
   cuts them, unlike the tip cell (which is also OCCUPIED). With ``[memory]
   arm_contact_bend_deg = b > 0`` a sample without tip force (FSR below the contact
   threshold) but ``|β| ≥ b`` is a *mid-arm contact* (something bent the arm inside its
   reach, as a corner does, leaving the FSR at ≈ 0): it deposits α on the same contact arc
   (on the tip cell when ``a = 0``) but is not a :class:`~tacplan.types.Contact` and raises
   no occupancy (where along the arm it touched is not known); :attr:`arm_contacts` counts
   them. Both 0 (the defaults) is the tip cell only;
2. the contact cell's occupancy rises by ``l_hit``;
3. while the tip touches nothing, once the joint has turned by one cell at the tip
   (``resolution / arm_length`` rad) since the last contact-free sample swept from, the
   triangle between them (mount, that tip, this tip — the tips pulled back one cell) is
   lowered by ``l_swept`` (negative evidence; sweep clearing of the memory when configured);
   a contact restarts the sweep;
4. the sample enters the terrain proxies' trailing window.

Per :meth:`WorldModel.update` call, when the body has moved half a cell or turned 2° since
the footprint was last marked, the cells under it are lowered by ``l_footprint`` (one
observation per new placement, not one per tick of standing still). Every change of
occupancy, of memory by contact or by sweep clearing bumps :attr:`version`;
:meth:`changed_since` lists the cells changed after a version (what incremental planners
repair). Memory decay alone is not a change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.config import Config
from tacplan.maps.grid import GridGeometry, RaySet, box_vertices, candidate_headings
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.maps.memory import TactileMemory
from tacplan.maps.occupancy import Occupancy
from tacplan.maps.terrain import TerrainEval, TerrainProxy
from tacplan.types import Contact, Pose2, TactileSample, wrap_angle

# The footprint is re-marked after the body moved half a cell or turned this much.
_FOOTPRINT_TURN_RAD = math.radians(2.0)


@dataclass(frozen=True, slots=True, eq=False)
class RayEval:
    """Per-ray quantities for one pose, all arrays of the ray count.

    ``headings_rad`` world frame; ``rel_headings_rad`` body frame; ``d_free_m`` the free
    distance (≥ one step, ≤ horizon); ``confirmed_free_m`` the touch-confirmed free distance
    (no optimism); ``j_mem`` the ray integral of M (memory units × m); ``terrain`` τ̂;
    ``j_mem_strip`` the ray integral of the strip field ``B = M ∗ disk`` (the memory over the
    body-wide strip along the ray, same units and sampling as ``j_mem``), None when
    ``[policy] mem_strip_width_m = 0``.
    """

    headings_rad: np.ndarray
    rel_headings_rad: np.ndarray
    d_free_m: np.ndarray
    confirmed_free_m: np.ndarray
    j_mem: np.ndarray
    terrain: TerrainEval
    j_mem_strip: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class UpdateReport:
    """What one world update did: contacts applied and contacts dropped off the grid."""

    contacts: tuple[Contact, ...]
    dropped: int


class WorldModel:
    """The tactile world model on a fixed grid (odometry frame)."""

    def __init__(self, config: Config, geometry: GridGeometry, t_s: float = 0.0) -> None:
        self.config = config
        self.geometry = geometry
        self.occupancy = Occupancy(geometry.shape, config.occupancy)
        self.memory = TactileMemory(
            geometry.shape, config.memory, t_s=t_s,
            strip_radius_cells=0.5 * config.policy.mem_strip_width_m / geometry.resolution_m)
        self.terrain = TerrainProxy(config.terrain, config.robot.tick_hz)
        self.kinematics = TentacleKinematics(config.tentacle)
        self.rays = RaySet(candidate_headings(config.rays.count,
                                              math.radians(config.rays.arc_deg)),
                           config.rays.horizon_m, geometry.resolution_m)
        self.version = 0
        self._changed_at = np.zeros(geometry.size, dtype=np.int64)
        self._anchor: TactileSample | None = None  # last contact-free sample swept from
        self._sweep_step = geometry.resolution_m / config.tentacle.arm_length_m
        self._footprint_pose: Pose2 | None = None
        self._last_t_s = float(t_s)
        mc, arm_m = config.memory, config.tentacle.arm_length_m
        self._arc_s: np.ndarray | None = None  # arc lengths of the contact arc's samples
        if mc.contact_arc_m > 0:
            s0 = max(arm_m - mc.contact_arc_m, 0.0)
            n = max(2, math.ceil((arm_m - s0) / (0.5 * geometry.resolution_m)) + 1)
            self._arc_s = np.linspace(s0, arm_m, n)
        self._arm_bend_rad = (math.radians(mc.arm_contact_bend_deg)
                              if mc.arm_contact_bend_deg > 0 else math.inf)
        self.arm_contacts = 0
        self.contacts: list[Contact] = []
        self.dropped_contacts = 0

    # -- change tracking ------------------------------------------------------------------
    def _touch(self, cells: np.ndarray) -> None:
        if len(cells):
            self.version += 1
            self._changed_at[cells] = self.version

    def changed_since(self, version: int) -> np.ndarray:
        """Flat indices of the cells whose occupancy or memory (by contact) changed after
        ``version``."""
        return np.flatnonzero(self._changed_at > version)

    # -- updates --------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Time of the latest tick applied (s)."""
        return self._last_t_s

    def advance(self, t_s: float) -> None:
        """Decay the memory up to ``t_s`` with no contact (a tick without samples)."""
        dt = t_s - self._last_t_s
        if dt > 0:
            self.memory.step(dt)
            self._last_t_s = t_s

    def update(self, pose: Pose2, samples: list[TactileSample]) -> UpdateReport:
        """Apply tactile samples taken at odometry pose ``pose`` (oldest first)."""
        contacts: list[Contact] = []
        dropped = 0
        threshold = self.config.terrain.contact_force_n
        l_hit = self.config.occupancy.l_hit
        for smp in samples:
            in_contact = smp.fsr_n >= threshold
            cell: int | None = None
            cx = cy = math.nan
            if in_contact:
                c = self.kinematics.contact(smp, pose)
                cx, cy = c.x_m, c.y_m
                cell = self.geometry.cell_of(cx, cy)
                if cell is None:
                    dropped += 1
                else:
                    contacts.append(c)
            arm_contact = not in_contact and abs(smp.bend_rad) >= self._arm_bend_rad
            mem_cells: np.ndarray | int | None = cell
            if arm_contact:
                self.arm_contacts += 1
                mem_cells = None
                if self._arc_s is None:
                    tx, ty = self.kinematics.tip_world(pose, smp.joint_rad, smp.bend_rad)
                    mem_cells = self.geometry.cell_of(tx, ty)
            if (cell is not None or arm_contact) and self._arc_s is not None:
                mem_cells = self._arc_cells(pose, smp)
            dt = smp.t_s - self._last_t_s
            self.memory.step(dt if dt > 0 else 0.0, mem_cells)
            self._last_t_s = max(self._last_t_s, smp.t_s)
            if cell is not None:
                self.occupancy.add_one(cell, l_hit)
                self.version += 1  # memory changed even where occupancy is saturated
                self._changed_at[cell] = self.version
            if isinstance(mem_cells, np.ndarray):
                self._touch(mem_cells)
            elif mem_cells is not None and cell is None:
                self._touch(np.array([mem_cells]))
            if in_contact:
                self._anchor = None
            elif self._anchor is None:
                self._anchor = smp
            elif abs(wrap_angle(smp.joint_rad - self._anchor.joint_rad)) >= self._sweep_step:
                self._sweep(pose, self._anchor, smp)
                self._anchor = smp
            self.terrain.add(smp.t_s, in_contact, cx, cy, smp.fsr_n, smp.bend_rad,
                             smp.joint_rad)
        fp = self._footprint_pose
        if (fp is None or math.hypot(pose.x_m - fp.x_m, pose.y_m - fp.y_m) >=
                0.5 * self.geometry.resolution_m or
                abs(wrap_angle(pose.yaw_rad - fp.yaw_rad)) >= _FOOTPRINT_TURN_RAD):
            self.mark_footprint(pose)
        self.contacts.extend(contacts)
        self.dropped_contacts += dropped
        return UpdateReport(tuple(contacts), dropped)

    def _arc_cells(self, pose: Pose2, smp: TactileSample) -> np.ndarray:
        """Cells of the contact arc (repeats possible; the memory step adds α once per
        distinct cell): the bent arm's points at the arc lengths ``[L − contact_arc_m, L]``
        (every half cell, the tip included), off-grid ones left out."""
        assert self._arc_s is not None
        ax, ay = self.kinematics.arm_points_robot(smp.joint_rad, smp.bend_rad, self._arc_s)
        wx, wy = pose.to_world(ax, ay)
        return self.geometry.cells_of_points(wx, wy)[0]

    def _sweep(self, pose: Pose2, a: TactileSample, b: TactileSample) -> None:
        """Mark free the triangle the arm swept from sample ``a`` to ``b`` (no contact)."""
        kin = self.kinematics
        mx, my = kin.mount_world(pose)
        pull = self.geometry.resolution_m
        pts = [(mx, my)]
        for smp in (a, b):
            tx, ty = kin.tip_world(pose, smp.joint_rad, smp.bend_rad)
            d = math.hypot(tx - mx, ty - my)
            f = max(d - pull, 0.0) / d if d > 0 else 0.0
            pts.append((mx + (tx - mx) * f, my + (ty - my) * f))
        (x0, y0), (x1, y1), (x2, y2) = pts
        if abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)) < 1e-12:
            far = max(pts[1:], key=lambda p: math.hypot(p[0] - x0, p[1] - y0))
            cells = self._line_cells(pts[0], far)  # degenerate: the arm's own line
        else:
            cells = self.geometry.cells_in_convex_polygon(pts)
        self.mark_free(cells, self.config.occupancy.l_swept)
        factor = self.config.memory.sweep_clear_factor
        if factor < 1.0 and len(cells):
            self.memory.scale_cells(cells, factor)
            self._touch(cells)  # the memory-weighted cost of these cells changed

    def _line_cells(self, p0, p1) -> np.ndarray:
        n = max(2, math.ceil(math.hypot(p1[0] - p0[0], p1[1] - p0[1]) /
                             (0.5 * self.geometry.resolution_m)) + 1)
        t = np.linspace(0.0, 1.0, n)
        cells, _ = self.geometry.cells_of_points(p0[0] + t * (p1[0] - p0[0]),
                                                 p0[1] + t * (p1[1] - p0[1]))
        return cells

    def mark_free(self, flat_cells: np.ndarray, delta: float) -> None:
        """Lower the occupancy of the listed (distinct) cells by evidence ``delta`` (≤ 0)."""
        self._touch(self.occupancy.add(flat_cells, delta, unique=True))

    def mark_footprint(self, pose: Pose2) -> None:
        """The body stands at ``pose``: its footprint cells are free."""
        rc = self.config.robot
        cells = self.geometry.cells_in_convex_polygon(box_vertices(pose, rc.length_m,
                                                                   rc.width_m))
        self.mark_free(cells, self.config.occupancy.l_footprint)
        self._footprint_pose = pose

    def add_contact_points(self, t_s: float, x_m: np.ndarray, y_m: np.ndarray,
                           force_n: np.ndarray | None = None) -> int:
        """One tick at ``t_s`` whose contacts are the given world points (no tentacle pose).

        Decays the memory to ``t_s``, then adds α once per contacted cell and ``l_hit`` to
        its occupancy. Returns the number of points dropped for lying outside the grid.
        """
        cells, dropped = self.geometry.cells_of_points(x_m, y_m)
        dt = t_s - self._last_t_s
        self.memory.step(max(dt, 0.0), cells)
        self._last_t_s = max(self._last_t_s, t_s)
        if cells.size:
            self.occupancy.add(cells, self.config.occupancy.l_hit)
            self._touch(np.unique(cells))
        forces = np.zeros(len(np.atleast_1d(x_m))) if force_n is None else np.atleast_1d(force_n)
        ok_x, ok_y = np.atleast_1d(x_m), np.atleast_1d(y_m)
        ix, iy = self.geometry.world_to_cell(ok_x, ok_y)
        inside = self.geometry.in_bounds(ix, iy)
        for x, y, f in zip(ok_x[inside], ok_y[inside], forces[inside], strict=True):
            self.contacts.append(Contact(t_s, float(x), float(y), math.nan, math.nan, math.nan,
                                         float(f), math.nan, math.nan))
        self.dropped_contacts += dropped
        return dropped

    # -- queries --------------------------------------------------------------------------
    def evaluate_rays(self, pose: Pose2, t_s: float | None = None) -> RayEval:
        """d_free, the touch-confirmed free distance, J_mem and τ̂ for every candidate ray.

        Samples lie every grid resolution ``h`` at ``s_k = k·h`` (k = 1 … n). A sample is
        blocked when its cell is OCCUPIED, unknown when UNKNOWN or off the grid. With ``j``
        the first blocked and ``i`` the first unknown sample index (0-based; n if none):
        ``confirmed = min(i, j)·h``, ``d_free = clip(min((j+1)·h, i·h + optimism), h,
        horizon)`` and ``J_mem = h·Σ_k M(s_k)`` (paper §4.3, the rectangle rule at the grid
        resolution). With the strip field on, ``J_mem_strip = h·Σ_k B(s_k)``, ``B(c)`` the sum
        of M over the cells within ``mem_strip_width_m / 2`` of ``c``: every remembered cell
        the body's disk covers as it slides along the ray, weighted by how many samples it
        covers it for (≈ its chord across the strip: up to ``mem_strip_width_m`` per cell).
        """
        rays = self.rays
        idx = rays.sample_cells(pose, self.geometry)  # off-grid samples hit the sentinel
        n, h = rays.n, rays.step_m
        lo = np.take(self.occupancy.padded_flat, idx)  # off-grid: sentinel 0 = unknown
        rows = rays.row_index
        blocked = lo > self.occupancy.l_occupied
        j = blocked.argmax(axis=1)
        j[~blocked[rows, j]] = n  # no blocked sample on the ray
        unknown = (lo >= self.occupancy.l_free) & ~blocked
        i = unknown.argmax(axis=1)
        i[~unknown[rows, i]] = n
        # j = n (nothing blocked) gives (n+1)·h > horizon, which the clip caps
        d_free = np.clip(np.minimum((j + 1) * h, i * h + self.config.rays.optimism_m), h,
                         rays.horizon_m)
        confirmed = np.minimum(i, j) * h
        mem = self.memory
        j_mem = np.take(mem.padded_flat, idx).sum(axis=1) * (h * mem.scale)
        j_strip = (np.take(mem.strip_padded_flat, idx).sum(axis=1) * (h * mem.scale)
                   if mem.has_strip else None)
        headings = rays.headings(pose)
        terrain = self.terrain.evaluate(self._last_t_s if t_s is None else t_s, pose.x_m,
                                        pose.y_m, headings, rays.bin_width_rad)
        return RayEval(headings, rays.rel_headings, d_free, confirmed, j_mem, terrain, j_strip)
