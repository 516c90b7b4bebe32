"""The description of a space after a run (issue 8): what an operator needs to know.

From a recorded run (MCAP log: the map is rebuilt exactly as the robot learned it,
:func:`tacplan.experiments.replay.replay_world`) or from a contact map (``.npz`` / ROS
``.yaml``), :func:`describe` computes, all in the **odometry frame** (the map's frame; in
simulation it starts equal to the course frame at the start pose, and odometry drift is *not*
corrected):

- **Map**: FREE / OCCUPIED / UNKNOWN cells (:mod:`tacplan.maps.occupancy`); the confidence
  of a cell is ``|2p − 1|`` of its occupancy probability, and the memory ``M`` says how
  recently and how often it was touched.
- **Route**: the odometry poses of every tick (``/odom``); its length is the sum of the
  steps between them.
- **Explored area** (m²): ``known`` = FREE + OCCUPIED cells × cell area; ``swept`` = cells
  with negative evidence (log-odds < 0: swept by the tentacle without contact or stood on).
- **Obstacles**: the *fragments* are the connected components of OCCUPIED cells under
  8-connectivity (``scipy.ndimage.label``), those of fewer than ``min_obstacle_cells``
  dropped. A wall the arm touched here and there is many fragments: fragments whose cell
  centres come within ``merge_gap_m`` of each other (the robot's width: it cannot pass
  between them) are one obstacle, and so on transitively (single linkage). Each obstacle
  has its cell count, area (cells × cell area), centroid (mean of its cell centres),
  bounding box (outer cell edges), and its fragments with their bounding boxes.
- **Narrow passages**: ``c(x)`` is the distance from a cell centre to the nearest OCCUPIED
  cell centre (every occupied cell, also those of components below the obstacle minimum: a
  single contact on a post bounds a gap as well as a wall does; ``distance_transform_edt``
  with the feature transform, so each cell also knows *which* occupied cell is nearest). Two
  4-adjacent FREE cells ``x, y`` straddle the medial axis of free space when their nearest
  obstacles lie on opposite sides: the unit vectors towards them have cosine below
  ``opposite_cos`` (−0.5: more than 120° apart). The width there is ``w = c(x) + c(y)``: the
  free gap between the two obstacles' cells (for an axis-aligned corridor whose occupied
  rows are ``k`` cells apart, exactly ``(k−1)·r``). Medial cells (the min ``w`` of their
  pairs) with ``w < narrow_width_m`` are grouped into 8-connected passages; each reports its
  narrowest point (the local minimum of the width along it: location, width) and its length
  (the extent of its medial cells along their principal axis, plus one cell); passages
  shorter than ``min_passage_m`` (0.1 m) are dropped — they are the corners between the
  touched fragments of walls, not passages. ``narrow_width_m`` defaults to 1.2 m, the
  confined-area lateral clearance class of ASTM E2801 (classes 2.4, 1.2, 0.6 m); widths
  below ``tight_width_m`` = 0.6 m are marked *tight*.
- **Shortest path** from the entry (the first odometry pose) to the egress (the course's
  egress region, course frame → odometry frame by the start offset) when the run reached it
  (:func:`egress_reached`), or — when no egress is known, it was not reached, or none of it
  can be reached on the learned map — to the last position: A*
  (:mod:`tacplan.planners.astar`) on the cost field with OCCUPIED cells inflated by
  ``inflation_m`` (the body's half width), UNKNOWN cells first lethal (``pessimistic``: only
  touch-confirmed ground); if that finds no path, UNKNOWN cells traversable
  (``optimistic``). The result says which. The egress goal is its reachable cell nearest by
  path (Dijkstra from the start over the same lattice).
- **Frontiers**: :func:`tacplan.planners.frontiers.find_frontiers` at the last position, on
  the same cost field (unknown traversable at cost, as the explore task plans).
- **Terrain classes met**: per tick of ``/rays``, ``τ̂_ahead`` is the mean τ̂ (paper §4.2)
  of the rays within ``terrain_ahead_rad`` (30°) of straight ahead; classes *smooth*
  (τ̂ < 0.25), *moderate* (0.25 ≤ τ̂ < 0.6), *rough* (τ̂ ≥ 0.6). τ̂ is min–max normalised
  across rays at each tick, so it ranks directions rather than measuring roughness in
  absolute units. Each class reports the odometry distance travelled while it held. In
  simulation the true terrain kind under the true pose is tabulated against it.

**Against the true course** (simulation; :func:`compare_with_course`): the learned map is
aligned to the course frame by the rigid transform taking the first ``/odom`` pose to the
first ``/true_pose`` (identity for the simulator, which starts odometry at the true start
pose); drift is not corrected and the final odometry-vs-true position error is reported. The
true occupancy is the course rasterised with its exact geometry at the map's cells
(:meth:`tacplan.sim.course.Course.rasterise`, plus every cell whose closed square a wall or
edge touches, so a wall lying on a cell boundary occupies both cells beside it). Then:

- a **true obstacle** (each wall segment and each solid obstacle) is *found* when some
  OCCUPIED learned cell centre lies within ``found_tol_m`` (0.10 m) of it; *reached* when the
  true trajectory came within the robot's tactile reach (mount + arm length) + ``found_tol_m``
  of it — the ones touch could have found;
- a **false obstacle** is a learned obstacle none of whose cells lies within
  ``found_tol_m`` of any true geometry (or inside a solid);
- **map accuracy** on the known cells (those the robot touched or swept: FREE or OCCUPIED):
  the confusion table truth × learned, the agreement (diagonal / known cells), and per class
  the recall (truth-occupied cells learned occupied; truth-free cells learned free) and the
  precision. ``occupied_within_tol`` is the share of learned-occupied cells within
  ``found_tol_m`` of true geometry (a diagnostic: a contact located a cell off the wall is a
  disagreement in the cell-wise table).
- **drift-free** (logs with ``/true_pose``): the same measures on the map rebuilt from the
  same tactile samples at the true poses (:func:`replay_at_true_poses`) — what separates
  odometry drift from the occupancy model's own errors.

All functions are pure: they read arrays and return frozen values; nothing here draws.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.logs import MCAP_MAGIC, LogData
from tacplan.maps.contact_map import ContactMap, load_any
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.frontiers import FrontierParams, distance_field, find_frontiers
from tacplan.sim.course import Course, list_courses, load_course
from tacplan.sim.geometry import point_in_polygon, point_segment_distance
from tacplan.types import PlanStatus, wrap_angle

_EIGHT = np.ones((3, 3), dtype=bool)
TERRAIN_CLASSES = ("smooth", "moderate", "rough")


# ----------------------------------------------------------------------------- parameters
@dataclass(frozen=True, slots=True)
class DescribeParams:
    """The documented thresholds of the description (see the module docstring).

    Lengths in metres, angles in radians. Raises InputError naming a bad value."""

    min_obstacle_cells: int = 2
    merge_gap_m: float = 0.28
    narrow_width_m: float = 1.2
    tight_width_m: float = 0.6
    min_passage_m: float = 0.1
    opposite_cos: float = -0.5
    inflation_m: float = 0.14
    found_tol_m: float = 0.10
    reach_m: float = 0.57
    terrain_ahead_rad: float = math.radians(30.0)
    terrain_bounds: tuple[float, float] = (0.25, 0.6)

    def __post_init__(self) -> None:
        checks = (("min_obstacle_cells", self.min_obstacle_cells >= 1),
                  ("merge_gap_m", self.merge_gap_m >= 0),
                  ("narrow_width_m", self.narrow_width_m > 0),
                  ("tight_width_m", 0 < self.tight_width_m <= self.narrow_width_m),
                  ("min_passage_m", self.min_passage_m >= 0),
                  ("opposite_cos", -1.0 <= self.opposite_cos < 1.0),
                  ("inflation_m", self.inflation_m >= 0),
                  ("found_tol_m", self.found_tol_m >= 0), ("reach_m", self.reach_m >= 0),
                  ("terrain_ahead_rad", 0 < self.terrain_ahead_rad <= math.pi),
                  ("terrain_bounds", 0 <= self.terrain_bounds[0] < self.terrain_bounds[1]
                   <= 1))
        for name, ok in checks:
            if not ok:
                raise InputError(f"describe {name} = {getattr(self, name)!r}: out of range")

    @classmethod
    def from_config(cls, config: Config) -> DescribeParams:
        """Defaults with the robot's half width as inflation, its width as the merge gap,
        and its tactile reach."""
        tc = config.tentacle
        return cls(inflation_m=0.5 * config.robot.width_m, merge_gap_m=config.robot.width_m,
                   reach_m=math.hypot(tc.mount_x_m, tc.mount_y_m) + tc.arm_length_m)


# ----------------------------------------------------------------------------- values
@dataclass(frozen=True, slots=True)
class Obstacle:
    """One learned obstacle: its touched fragments (8-connected OCCUPIED cells), closer to
    each other than the merge gap. ``bbox_m`` = (x0, y0, x1, y1) outer cell edges of all
    of them, ``parts_m`` each fragment's; ``centroid_m`` mean cell centre; ``area_m2``
    cells × cell area."""

    id: int
    cells: int
    area_m2: float
    centroid_m: tuple[float, float]
    bbox_m: tuple[float, float, float, float]
    fragments: int = 1
    parts_m: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True, slots=True)
class Passage:
    """One narrow passage: its narrowest point ``(x_m, y_m)`` and width there (m), its
    length along the medial axis (m), and whether it is tight (< ``tight_width_m``)."""

    id: int
    x_m: float
    y_m: float
    width_m: float
    length_m: float
    tight: bool


@dataclass(frozen=True, slots=True)
class ShortestPath:
    """The shortest path on the learned map: ``target`` ``"egress"`` or ``"last position"``,
    ``unknown`` ``"blocked"`` or ``"traversable"`` (which policy found it), the status of the
    final query, its length (m) and points (odometry frame), start and goal (m)."""

    target: str
    unknown: str
    status: str
    length_m: float | None
    start_m: tuple[float, float]
    goal_m: tuple[float, float] | None
    points: tuple[tuple[float, float], ...] = ()
    note: str = ""


@dataclass(frozen=True, slots=True)
class FrontierInfo:
    """An unexplored frontier cluster at the end of the run (see planners/frontiers.py)."""

    x_m: float
    y_m: float
    cells: int
    distance_m: float
    gain_m2: float
    score: float


@dataclass(frozen=True, slots=True)
class TerrainSummary:
    """Terrain classes met: odometry distance (m) and ticks per class; ``true_kinds`` the
    distance per (class, true terrain kind) in simulation, else empty."""

    bounds: tuple[float, float]
    distance_m: dict[str, float]
    ticks: dict[str, int]
    true_kinds: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class TrueObstacle:
    """A true wall or obstacle: name, kind (``wall`` or the obstacle kind), the distance
    (m) from it to the nearest OCCUPIED learned cell centre (inf without any), found within
    tolerance, reached by the robot's touch."""

    name: str
    kind: str
    nearest_m: float
    found: bool
    reached: bool


@dataclass(frozen=True, slots=True)
class Comparison:
    """The description against the true course (see the module docstring).

    ``confusion[truth][learned]`` counts known cells, keys ``occupied`` / ``free``."""

    course: str
    transform: tuple[float, float, float]
    final_error_m: float | None
    tolerance_m: float
    true_obstacles: tuple[TrueObstacle, ...]
    found_fraction: float | None
    found_of_reached: float | None
    false_obstacles: tuple[int, ...]
    confusion: dict[str, dict[str, int]]
    agreement: float | None
    recall: dict[str, float | None]
    precision: dict[str, float | None]
    occupied_within_tol: float | None
    #: The same measures on the map rebuilt at the true poses (drift-free), when known:
    #: ``agreement``, ``recall``, ``precision``, ``known`` cells.
    drift_free: dict[str, Any] | None = None


@dataclass(frozen=True, slots=True, eq=False)
class Description:
    """Everything :func:`describe` found (odometry frame, metres). ``to_json_dict`` holds
    every number; the arrays (route, terrain track, truth raster) feed the figures."""

    source: str
    course: str | None
    resolution_m: float
    cells: dict[str, int]
    known_area_m2: float
    free_area_m2: float
    swept_area_m2: float
    route: np.ndarray
    route_length_m: float
    obstacles: tuple[Obstacle, ...]
    passages: tuple[Passage, ...]
    path: ShortestPath
    frontiers: tuple[FrontierInfo, ...]
    terrain: TerrainSummary | None
    comparison: Comparison | None
    params: DescribeParams
    egress_reached: bool | None = None
    notes: tuple[str, ...] = ()
    #: ``(K, 3)`` x_m, y_m (odometry frame), τ̂_ahead per ``/rays`` tick (figures only).
    terrain_track: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    #: The true occupancy at the map's cells (simulation; figures only), else None.
    truth: np.ndarray | None = None

    def found(self) -> str:
        """What was found, counted: "3 obstacles, 1 narrow passage, 19 frontiers"."""
        def n(k: int, one: str, many: str) -> str:
            return f"{k} {one if k == 1 else many}"
        return (f"{n(len(self.obstacles), 'obstacle', 'obstacles')}, "
                f"{n(len(self.passages), 'narrow passage', 'narrow passages')}, "
                f"{n(len(self.frontiers), 'frontier', 'frontiers')}")

    def to_json_dict(self) -> dict[str, Any]:
        """Every number, JSON-ready (inf/NaN become None; the route as its endpoints and
        length, the full route stays in the figures)."""
        r = self.route
        d: dict[str, Any] = {
            "source": self.source, "course": self.course, "frame": "odom",
            "resolution_m": self.resolution_m, "cells": self.cells,
            "explored": {"known_area_m2": self.known_area_m2,
                         "free_area_m2": self.free_area_m2,
                         "swept_area_m2": self.swept_area_m2},
            "route": {"poses": len(r), "length_m": self.route_length_m,
                      "start_m": r[0, 1:3].tolist() if len(r) else None,
                      "end_m": r[-1, 1:3].tolist() if len(r) else None,
                      "duration_s": float(r[-1, 0] - r[0, 0]) if len(r) else None},
            "egress_reached": self.egress_reached,
            "obstacles": [asdict(o) for o in self.obstacles],
            "passages": [asdict(p) for p in self.passages],
            "shortest_path": asdict(self.path),
            "frontiers": [asdict(f) for f in self.frontiers],
            "terrain": None if self.terrain is None else asdict(self.terrain),
            "comparison": None if self.comparison is None else asdict(self.comparison),
            "params": asdict(self.params), "notes": list(self.notes)}
        return _clean(d)


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ----------------------------------------------------------------------------- input
@dataclass(frozen=True, slots=True, eq=False)
class DescribeInput:
    """What a description is computed from: the learned map, and from a log the odometry
    and true poses ``(N, 4)`` ``t_s, x_m, y_m, yaw_rad``, the ``/rays`` τ̂ per tick, the
    course named in the metadata, the run's config and whether the egress was reached."""

    source: str
    kind: str
    cmap: ContactMap
    odom: np.ndarray
    true_pose: np.ndarray
    rays: tuple[dict[str, Any], ...] = ()
    course_name: str | None = None
    config: Config | None = None
    egress_reached: bool | None = None
    #: The map the same touches give at the *true* poses (simulation logs), else None.
    true_pose_map: ContactMap | None = None


def _kind_of(path: Path) -> str:
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a log or map") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    if head == MCAP_MAGIC:
        return "log"
    if head[:2] == b"PK":
        return "map"
    if path.suffix.lower() in (".yaml", ".yml"):
        return "map"
    what = "an empty file" if not head else "neither an MCAP log nor a .npz contact map"
    raise InputError(f"{path}: {what} (give a run log .mcap or a contact map .npz/.yaml)")


def load_input(path: str | Path) -> DescribeInput:
    """Read a run log (the map replayed from it) or a contact map.

    Raises InputError naming the file: missing, neither MCAP nor npz, a log without
    odometry, an unreadable map."""
    from tacplan.experiments.replay import log_config, replay_world
    from tacplan.maps.build import contact_map_from_world

    p = Path(path)
    kind = _kind_of(p)
    if kind == "map":
        cmap = load_any(p)  # MapFormatError naming the file and the field
        course = cmap.metadata.get("course")
        return DescribeInput(str(p), "map", cmap, np.zeros((0, 4)), np.zeros((0, 4)),
                             course_name=str(course) if course else None)
    world, log = replay_world(p)  # InputError naming the file without /odom
    meta = log.meta()
    extra = dict(meta.extra) if meta is not None else {}
    extra.update({"source_log": str(p), "seed": meta.seed if meta else None})
    cmap = contact_map_from_world(world, extra)
    true_world = replay_at_true_poses(log)
    return DescribeInput(str(p), "log", cmap, log.poses("/odom"), log.poses("/true_pose"),
                         tuple(log.messages.get("/rays", ())), extra.get("course"),
                         log_config(log), _egress_reached(log),
                         None if true_world is None else
                         contact_map_from_world(true_world, extra))


def replay_at_true_poses(log: LogData):
    """The world model rebuilt from the log's tactile samples placed at ``/true_pose``
    instead of ``/odom`` (same ticks, same config and grid): what the robot would have
    learned without odometry drift, in the course frame. None unless every ``/odom``
    tick has its ``/true_pose`` at the same time (simulation logs)."""
    from tacplan.experiments.replay import log_config, log_geometry, ticks
    from tacplan.maps.world import WorldModel
    from tacplan.types import Pose2

    truth = log.messages.get("/true_pose", [])
    if not truth or len(truth) != log.count("/odom"):
        return None
    config = log_config(log)
    world = WorldModel(config, log_geometry(log, config))
    for m, (_, t, batch) in zip(truth, ticks(log), strict=True):
        if abs(m["t_s"] - t) > 1e-9:
            return None
        world.update(Pose2(m["x_m"], m["y_m"], m["yaw_rad"]), batch)
        if not batch:
            world.advance(t)
    return world


def _egress_reached(log: LogData) -> bool | None:
    meta = log.meta()
    if meta is None or meta.extra.get("task") != "explore":
        return None
    return any(e.get("kind") == "finish" and "egress" in e.get("detail", "")
               for e in log.messages.get("/events", ()))


def resolve_course(name: str | None, given: str | None) -> tuple[Course | None, str]:
    """The course to compare with: ``given`` (a shipped name or a file; InputError when
    unknown), else the metadata's name when it is a shipped course, else None. Returns the
    course and a note saying where it came from."""
    if given is not None:
        return load_course(given), f"course {given} (--course)"
    if name and name in list_courses():
        return load_course(name), f"course {name} (from the run's metadata)"
    if name:
        return None, f"course {name!r} of the metadata is not a shipped course: no comparison"
    return None, "no course known: no comparison with the truth"


# ----------------------------------------------------------------------------- analyses
def route_length_m(poses: np.ndarray) -> float:
    """Sum of the steps between consecutive poses (m)."""
    if len(poses) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(poses[:, 1:3], axis=0).T)))


def group_fragments(labels: np.ndarray, geometry: GridGeometry, gap_m: float
                    ) -> np.ndarray:
    """Group ids for the fragment labels ``1..K`` of ``labels`` (index 0 unused: 0): two
    fragments are in one group when some cell centre of one lies within ``gap_m`` of some
    cell centre of the other, and groups are closed under that (single linkage). Ids are
    ``1..G`` in order of each group's lowest fragment label."""
    k = int(labels.max(initial=0))
    if k == 0:
        return np.zeros(1, dtype=np.int64)
    iy, ix = np.nonzero(labels)
    lab = labels[iy, ix]
    cx, cy = geometry.cell_centre(ix, iy)
    if gap_m > 0 and k > 1:
        pairs = cKDTree(np.column_stack([cx, cy])).query_pairs(
            gap_m * (1 + 1e-9), output_type="ndarray")
        a, b = lab[pairs[:, 0]], lab[pairs[:, 1]]
        cross = a != b
        graph = coo_matrix((np.ones(int(cross.sum())), (a[cross], b[cross])),
                           shape=(k + 1, k + 1))
    else:
        graph = coo_matrix((k + 1, k + 1))
    _, comp = connected_components(graph, directed=False)
    order = {}
    group = np.zeros(k + 1, dtype=np.int64)
    for f in range(1, k + 1):  # renumber by lowest fragment label
        group[f] = order.setdefault(int(comp[f]), len(order) + 1)
    return group


def find_obstacles(state: np.ndarray, geometry: GridGeometry, min_cells: int = 1,
                   merge_gap_m: float = 0.0
                   ) -> tuple[tuple[Obstacle, ...], np.ndarray]:
    """The obstacles of a map and their label array (0 = none). Fragments are the
    8-connected components of OCCUPIED cells with at least ``min_cells`` cells (scipy's
    order); with ``merge_gap_m`` > 0 fragments closer than that are one obstacle
    (:func:`group_fragments`), else each fragment is one. Labels ``1..N`` are the
    obstacles' ids."""
    frag, k = ndimage.label(np.asarray(state) == OCCUPIED, structure=_EIGHT)
    if k == 0:
        return (), frag
    sizes = np.bincount(frag.ravel(), minlength=k + 1)
    keep = np.flatnonzero(sizes >= min_cells)
    keep = keep[keep > 0]
    remap = np.zeros(k + 1, dtype=np.int64)
    remap[keep] = np.arange(1, len(keep) + 1)
    frag = remap[frag]
    group = group_fragments(frag, geometry, merge_gap_m)
    labels = group[frag]
    r = geometry.resolution_m

    def box(ix: np.ndarray, iy: np.ndarray) -> tuple[float, float, float, float]:
        return (float(geometry.origin_x_m + ix.min() * r),
                float(geometry.origin_y_m + iy.min() * r),
                float(geometry.origin_x_m + (ix.max() + 1) * r),
                float(geometry.origin_y_m + (iy.max() + 1) * r))

    out = []
    slices = ndimage.find_objects(labels)
    for i, sl in enumerate(slices, start=1):
        if sl is None:
            continue
        iy, ix = np.nonzero(labels[sl] == i)
        iy = iy + sl[0].start
        ix = ix + sl[1].start
        cx, cy = geometry.cell_centre(ix, iy)
        fl = frag[iy, ix]
        parts = tuple(box(ix[fl == f], iy[fl == f]) for f in np.unique(fl))
        out.append(Obstacle(i, len(ix), float(len(ix) * r * r),
                            (float(cx.mean()), float(cy.mean())), box(ix, iy),
                            len(parts), parts))
    return tuple(out), labels


def passage_widths(state: np.ndarray, resolution_m: float, opposite_cos: float = -0.5
                   ) -> np.ndarray:
    """Width (m) at the medial cells of FREE space (``inf`` elsewhere): the min over the
    4-adjacent FREE pairs straddling the medial axis of ``c(x) + c(y)`` (module docstring).
    """
    st = np.asarray(state)
    occ = st == OCCUPIED
    width = np.full(st.shape, np.inf)
    if not occ.any() or occ.all():
        return width
    dist, (fy, fx) = ndimage.distance_transform_edt(~occ, return_indices=True)
    ny, nx = st.shape
    gy, gx = np.mgrid[:ny, :nx]
    vy, vx = fy - gy, fx - gx
    norm = np.hypot(vx, vy)
    norm[norm == 0] = 1.0
    ux, uy = vx / norm, vy / norm
    free = st == FREE
    for axis in (0, 1):
        a = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
        b = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
        cos = ux[a] * ux[b] + uy[a] * uy[b]
        pair = free[a] & free[b] & (cos < opposite_cos)
        w = np.where(pair, (dist[a] + dist[b]) * resolution_m, np.inf)
        width[a] = np.minimum(width[a], w)
        width[b] = np.minimum(width[b], w)
    return width


def _axis_length_m(ix: np.ndarray, iy: np.ndarray, resolution_m: float) -> float:
    """Extent (m) of a set of cells along its principal axis, plus one cell."""
    if len(ix) < 2:
        return resolution_m
    xy = np.column_stack([ix, iy]).astype(np.float64)
    xy -= xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    proj = xy @ vt[0]
    return float((proj.max() - proj.min() + 1.0) * resolution_m)


def find_passages(state: np.ndarray, geometry: GridGeometry, params: DescribeParams
                  ) -> tuple[tuple[Passage, ...], np.ndarray]:
    """The narrow passages (module docstring) and the medial width field (m, inf off it)."""
    width = passage_widths(state, geometry.resolution_m, params.opposite_cos)
    narrow = width < params.narrow_width_m
    labels, k = ndimage.label(narrow, structure=_EIGHT)
    out = []
    for i in range(1, k + 1):
        iy, ix = np.nonzero(labels == i)
        w = width[iy, ix]
        j = int(np.argmin(w))
        x, y = geometry.cell_centre(ix[j], iy[j])
        length = _axis_length_m(ix, iy, geometry.resolution_m)
        if length < params.min_passage_m - 1e-9:
            continue
        out.append(Passage(len(out) + 1, float(x), float(y), float(w[j]), float(length),
                           bool(w[j] < params.tight_width_m)))
    return tuple(sorted(out, key=lambda p: p.width_m)), width


def _cost_field(cmap: ContactMap, policy: str, inflation_m: float,
                unknown_cost: float = 0.0) -> CostField:
    return CostField(cmap.geometry, cmap.state(),
                     params=CostParams(inflation_m=inflation_m, unknown_policy=policy,
                                       unknown_cost=unknown_cost))


def _in_map(g: GridGeometry, xy: tuple[float, float]) -> bool:
    return g.cell_of(xy[0], xy[1]) is not None


def shortest_path(cmap: ContactMap, start_xy: tuple[float, float],
                  egress: np.ndarray | None, last_xy: tuple[float, float] | None,
                  inflation_m: float) -> ShortestPath:
    """The shortest path from ``start_xy`` to the egress polygon (odometry frame) or to
    ``last_xy`` on the learned map (module docstring: unknown blocked, then traversable)."""
    g = cmap.geometry
    notes = []
    if not _in_map(g, start_xy):
        return ShortestPath("none", "blocked", "start_off_map", None, start_xy, None,
                            note="the start lies off the map")
    targets: list[tuple[str, np.ndarray | None]] = []
    if egress is not None:
        targets.append(("egress", egress))
    if last_xy is not None and _in_map(g, last_xy):
        targets.append(("last position", None))
    if not targets:
        return ShortestPath("none", "blocked", "no_target", None, start_xy, None,
                            note="no egress known and no last position")
    jy, jx = np.mgrid[:g.ny, :g.nx]
    cx, cy = g.cell_centre(jx.ravel(), jy.ravel())
    last_status = "no_path"
    for target, poly in targets:
        for policy, word in (("pessimistic", "blocked"), ("optimistic", "traversable")):
            field = _cost_field(cmap, policy, inflation_m)
            if poly is not None:
                inside = point_in_polygon(np.column_stack([cx, cy]), poly)
                if not inside.any():
                    notes.append("the egress lies outside the learned map")
                    break
                d = distance_field(field, start_xy).reshape(-1)
                dd = np.where(inside, d, np.inf)
                if not np.isfinite(dd).any():
                    last_status = "no_path"
                    continue
                k = int(np.argmin(dd))
                goal = (float(cx[k]), float(cy[k]))
            else:
                goal = (float(last_xy[0]), float(last_xy[1]))
            res = AStarPlanner(field).plan(start_xy, goal)
            last_status = res.status.value
            if res.status is PlanStatus.OK and res.path is not None:
                pts = tuple((float(x), float(y)) for x, y in res.path.points)
                return ShortestPath(target, word, "ok", float(res.length_m), start_xy, goal,
                                    pts, "; ".join(notes))
        if poly is not None:
            notes.append("no path to the egress on the learned map")
    return ShortestPath(targets[-1][0], "traversable", last_status, None, start_xy, None,
                        note="; ".join(notes))


def frontiers_at(cmap: ContactMap, xy: tuple[float, float] | None, inflation_m: float
                 ) -> tuple[FrontierInfo, ...]:
    """The scored frontiers at ``xy`` (unknown at cost 2, as the explore task plans); none
    without a position on the map."""
    if xy is None or not _in_map(cmap.geometry, xy):
        return ()
    field = _cost_field(cmap, "cost", inflation_m, unknown_cost=2.0)
    fr = find_frontiers(cmap.state(), field, xy, FrontierParams())
    return tuple(FrontierInfo(f.x_m, f.y_m, f.cells, f.distance_m, f.gain_m2, f.score)
                 for f in fr)


def terrain_class(tau: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Class index 0 smooth / 1 moderate / 2 rough of τ̂ values."""
    t = np.asarray(tau, dtype=np.float64)
    return np.where(t < bounds[0], 0, np.where(t < bounds[1], 1, 2))


def tau_ahead(rays: tuple[dict[str, Any], ...], half_width_rad: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, τ̂_ahead)`` per ``/rays`` message: mean τ̂ of the rays within
    ``half_width_rad`` of straight ahead (the nearest ray if none is that close)."""
    ts, vals = [], []
    for m in rays:
        rel = np.abs(np.asarray(m.get("rel_headings_rad", ()), dtype=np.float64))
        tau = np.asarray(m.get("tau", ()), dtype=np.float64)
        if rel.size == 0 or rel.size != tau.size:
            continue
        sel = rel <= half_width_rad
        if not sel.any():
            sel = rel == rel.min()
        ts.append(float(m["t_s"]))
        vals.append(float(np.nanmean(tau[sel])))
    return np.asarray(ts), np.asarray(vals)


def terrain_track(rays: tuple[dict[str, Any], ...], odom: np.ndarray,
                  params: DescribeParams) -> np.ndarray:
    """``(K, 3)``: the odometry position at each ``/rays`` tick and its τ̂_ahead."""
    t, tau = tau_ahead(rays, params.terrain_ahead_rad)
    if len(t) == 0 or len(odom) == 0:
        return np.zeros((0, 3))
    k = np.clip(np.searchsorted(odom[:, 0], t, side="left"), 0, len(odom) - 1)
    return np.column_stack([odom[k, 1], odom[k, 2], tau])


def terrain_summary(rays: tuple[dict[str, Any], ...], odom: np.ndarray,
                    true_pose: np.ndarray, course: Course | None, params: DescribeParams
                    ) -> TerrainSummary | None:
    """Terrain classes met along the route (None without ``/rays`` τ̂)."""
    t, tau = tau_ahead(rays, params.terrain_ahead_rad)
    if len(t) == 0 or len(odom) < 2:
        return None
    step = np.r_[0.0, np.hypot(*np.diff(odom[:, 1:3], axis=0).T)]
    k = np.clip(np.searchsorted(odom[:, 0], t, side="left"), 0, len(odom) - 1)
    # distance of each /rays tick: the odometry steps up to the next /rays tick
    csum = np.cumsum(step)
    nxt = np.r_[k[1:], len(odom) - 1]
    seg = np.maximum(csum[nxt] - csum[k], 0.0)
    cls = terrain_class(tau, params.terrain_bounds)
    dist = {n: float(seg[cls == i].sum()) for i, n in enumerate(TERRAIN_CLASSES)}
    ticks = {n: int(np.count_nonzero(cls == i)) for i, n in enumerate(TERRAIN_CLASSES)}
    true_kinds: dict[str, dict[str, float]] = {}
    if course is not None and len(true_pose) == len(odom):
        for j, i in enumerate(k):
            kind = course.terrain_map.at(float(true_pose[i, 1]), float(true_pose[i, 2])).kind
            row = true_kinds.setdefault(TERRAIN_CLASSES[cls[j]], {})
            row[kind.value] = row.get(kind.value, 0.0) + float(seg[j])
    return TerrainSummary(params.terrain_bounds, dist, ticks, true_kinds)


# ----------------------------------------------------------------------------- truth
def start_transform(odom: np.ndarray, true_pose: np.ndarray) -> tuple[float, float, float]:
    """``(dx, dy, dθ)``: the rigid transform odometry frame → course frame that takes the
    first odometry pose onto the first true pose (identity without poses)."""
    if len(odom) == 0 or len(true_pose) == 0:
        return (0.0, 0.0, 0.0)
    th = wrap_angle(float(true_pose[0, 3] - odom[0, 3]))
    c, s = math.cos(th), math.sin(th)
    ox, oy = float(odom[0, 1]), float(odom[0, 2])
    dx = float(true_pose[0, 1]) - (c * ox - s * oy)
    dy = float(true_pose[0, 2]) - (s * ox + c * oy)
    return (dx, dy, th)


def apply_transform(tf: tuple[float, float, float], x: np.ndarray, y: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Points odometry frame → course frame."""
    dx, dy, th = tf
    c, s = math.cos(th), math.sin(th)
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return c * x - s * y + dx, s * x + c * y + dy


def invert_points(tf: tuple[float, float, float], pts: np.ndarray) -> np.ndarray:
    """Points course frame → odometry frame."""
    dx, dy, th = tf
    c, s = math.cos(th), math.sin(th)
    px, py = pts[:, 0] - dx, pts[:, 1] - dy
    return np.column_stack([c * px + s * py, -s * px + c * py])


def _is_identity(tf: tuple[float, float, float]) -> bool:
    return abs(tf[0]) < 1e-9 and abs(tf[1]) < 1e-9 and abs(tf[2]) < 1e-12


def _closed_raster(course: Course, geometry: GridGeometry) -> np.ndarray:
    """Bool ``[iy, ix]``: :meth:`Course.rasterise`, plus every cell whose *closed* square a
    wall, obstacle edge or circle touches. A zero-thickness wall lying on a cell boundary
    thus occupies the cells on both sides of it (``rasterise`` alone marks only the one on
    its positive side, and touch locates a contact on whichever side the robot was)."""
    occ = course.rasterise(geometry)
    flat = occ.reshape(-1)
    scene = course.scene
    step = geometry.resolution_m / 4.0
    pts = []
    for a, b in zip(scene.a, scene.b, strict=True):
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / step) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts.append(a[None] + t * (b - a)[None])
    for c, r in zip(scene.cc, scene.cr, strict=True):
        n = max(8, math.ceil(2 * math.pi * r / step))
        th = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        pts.append(np.column_stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)]))
    if pts:
        p = np.vstack(pts)
        eps = 1e-7 * geometry.resolution_m
        for ox in (-eps, eps):
            for oy in (-eps, eps):
                idx, _ = geometry.cells_of_points(p[:, 0] + ox, p[:, 1] + oy)
                flat[idx] = True
    return occ


def true_occupancy(course: Course, geometry: GridGeometry,
                   tf: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The true occupancy at the map's cells (bool ``[iy, ix]``, :func:`_closed_raster`):
    rasterised on the map's own grid when the frames coincide, else looked up at each cell
    centre mapped into the course frame on a course raster of the same resolution."""
    if _is_identity(tf):
        return _closed_raster(course, geometry)
    cg = course.grid_geometry(geometry.resolution_m, 0.25)
    truth = _closed_raster(course, cg)
    jy, jx = np.mgrid[:geometry.ny, :geometry.nx]
    cx, cy = geometry.cell_centre(jx.ravel(), jy.ravel())
    tx, ty = apply_transform(tf, cx, cy)
    ix, iy = cg.world_to_cell(tx, ty)
    ok = cg.in_bounds(ix, iy)
    out = np.zeros(geometry.size, dtype=bool)
    out[ok] = truth.reshape(-1)[cg.flat(ix[ok], iy[ok])]
    return out.reshape(geometry.shape)


def _object_distances(course: Course, pts: np.ndarray) -> list[tuple[str, str, np.ndarray]]:
    """Per true object (walls, obstacles): name, kind, distance of every point (m; 0
    inside a solid)."""
    out = []
    for i, w in enumerate(course.walls):
        d = point_segment_distance(pts, np.array([w.start]), np.array([w.end]))[:, 0] \
            if len(pts) else np.zeros(0)
        out.append((w.name or f"wall-{i}", "wall", d))
    for i, ob in enumerate(course.obstacles):
        if not len(pts):
            d = np.zeros(0)
        elif ob.kind == "circle":
            d = np.maximum(np.hypot(pts[:, 0] - ob.centre[0], pts[:, 1] - ob.centre[1])
                           - ob.radius_m, 0.0)
        else:
            a = ob.points
            b = np.roll(a, -1, axis=0)
            d = point_segment_distance(pts, a, b).min(axis=1)
            d[point_in_polygon(pts, a)] = 0.0
        out.append((ob.name or f"obstacle-{i}", ob.kind, d))
    return out


def compare_with_course(cmap: ContactMap, course: Course, labels: np.ndarray,
                        odom: np.ndarray, true_pose: np.ndarray,
                        params: DescribeParams, truth: np.ndarray | None = None
                        ) -> Comparison:
    """The description against the true course (module docstring). ``truth`` may pass
    :func:`true_occupancy` already computed for the same transform."""
    g = cmap.geometry
    tf = start_transform(odom, true_pose)
    st = cmap.state()
    if truth is None:
        truth = true_occupancy(course, g, tf)
    known = st != UNKNOWN
    lo, lf = st == OCCUPIED, st == FREE
    conf = {"occupied": {"occupied": int(np.count_nonzero(truth & lo)),
                         "free": int(np.count_nonzero(truth & lf))},
            "free": {"occupied": int(np.count_nonzero(~truth & lo)),
                     "free": int(np.count_nonzero(~truth & lf))}}
    n_known = int(np.count_nonzero(known))
    agree = conf["occupied"]["occupied"] + conf["free"]["free"]

    def ratio(a: int, b: int) -> float | None:
        return a / b if b else None

    recall = {"occupied": ratio(conf["occupied"]["occupied"], sum(conf["occupied"].values())),
              "free": ratio(conf["free"]["free"], sum(conf["free"].values()))}
    precision = {"occupied": ratio(conf["occupied"]["occupied"],
                                   conf["occupied"]["occupied"] + conf["free"]["occupied"]),
                 "free": ratio(conf["free"]["free"],
                               conf["free"]["free"] + conf["occupied"]["free"])}
    # occupied learned cells in the course frame
    oy, ox = np.nonzero(lo)
    cx, cy = g.cell_centre(ox, oy)
    px, py = apply_transform(tf, cx, cy)
    occ_pts = np.column_stack([px, py])
    tol = params.found_tol_m
    traj = true_pose[:, 1:3] if len(true_pose) else np.zeros((0, 2))
    if len(traj) > 2000:  # the trajectory's reach is the same at a coarser sampling
        traj = traj[:: math.ceil(len(traj) / 2000)]
    per_obj = _object_distances(course, occ_pts)
    reach = _object_distances(course, traj) if len(traj) else None
    true_obs = []
    for j, (name, kind, d) in enumerate(per_obj):
        nearest = float(d.min()) if d.size else math.inf
        reached = bool(reach is not None and reach[j][2].size
                       and reach[j][2].min() <= params.reach_m + tol)
        true_obs.append(TrueObstacle(name, kind, nearest, nearest <= tol, reached))
    n = len(true_obs)
    found = sum(o.found for o in true_obs)
    reached_objs = [o for o in true_obs if o.reached]
    # false obstacles: components with no cell near true geometry
    near_any = np.zeros(len(occ_pts), dtype=bool)
    for _, _, d in per_obj:
        near_any |= d <= tol
    lab = labels[oy, ox]
    false_ids = tuple(int(i) for i in np.unique(lab[lab > 0])
                      if not near_any[lab == i].any())
    err = None
    if len(odom) and len(true_pose):
        fx, fy = apply_transform(tf, odom[-1, 1], odom[-1, 2])
        err = float(math.hypot(float(fx) - true_pose[-1, 1], float(fy) - true_pose[-1, 2]))
    return Comparison(course.name, tf, err, tol, tuple(true_obs), ratio(found, n),
                      ratio(sum(o.found for o in reached_objs), len(reached_objs)),
                      false_ids, conf, ratio(agree, n_known), recall, precision,
                      ratio(int(np.count_nonzero(near_any)), len(occ_pts)))


# ----------------------------------------------------------------------------- describe
def egress_reached(inp: DescribeInput, cmap: ContactMap, egress: np.ndarray) -> bool:
    """Whether the run reached the egress: the log's ``finish`` event of an explore run;
    otherwise (a route run, a map) whether the last odometry position or some FREE cell of
    the map lies inside the egress polygon (odometry frame)."""
    if inp.egress_reached is not None:
        return inp.egress_reached
    if len(inp.odom) and point_in_polygon(inp.odom[-1:, 1:3], egress)[0]:
        return True
    g = cmap.geometry
    iy, ix = np.nonzero(cmap.state() == FREE)
    if not len(ix):
        return False
    cx, cy = g.cell_centre(ix, iy)
    return bool(point_in_polygon(np.column_stack([cx, cy]), egress).any())


def describe(inp: DescribeInput, course: Course | None = None,
             params: DescribeParams | None = None, notes: tuple[str, ...] = ()
             ) -> Description:
    """The description of the space of ``inp`` (and its comparison with ``course``)."""
    if params is None:
        params = DescribeParams.from_config(inp.config) if inp.config is not None \
            else DescribeParams()
    cmap = inp.cmap
    g = cmap.geometry
    st = cmap.state()
    cell_a = g.resolution_m ** 2
    counts = cmap.counts()
    obstacles, labels = find_obstacles(st, g, params.min_obstacle_cells,
                                       params.merge_gap_m)
    passages, _ = find_passages(st, g, params)
    odom = inp.odom
    notes = list(notes)
    if len(odom):
        start = (float(odom[0, 1]), float(odom[0, 2]))
        last = (float(odom[-1, 1]), float(odom[-1, 2]))
    else:
        start = last = None
        notes.append("a map has no route: the shortest path and the frontiers need a "
                     "position and are left out")
    tf = start_transform(odom, inp.true_pose)
    egress = None
    if course is not None and course.egress is not None:
        egress = invert_points(tf, np.asarray(course.egress))
        if not egress_reached(inp, cmap, egress):
            notes.append("the egress was not reached: the shortest path goes to the last "
                         "position")
            egress = None
    if start is not None:
        path = shortest_path(cmap, start, egress, last, params.inflation_m)
    else:
        path = ShortestPath("none", "blocked", "no_route", None, (math.nan, math.nan), None,
                            note="no route in a map file")
    comparison = None
    truth = None
    if course is not None:
        truth = true_occupancy(course, g, tf)
        comparison = compare_with_course(cmap, course, labels, odom, inp.true_pose, params,
                                         truth)
        tm = inp.true_pose_map
        if tm is not None and tm.geometry == g:
            # drift-free: the true-pose map lives in the course frame already
            _, tl = find_obstacles(tm.state(), g, params.min_obstacle_cells,
                                  params.merge_gap_m)
            ct = compare_with_course(tm, course, tl, np.zeros((0, 4)), np.zeros((0, 4)),
                                     params, truth if _is_identity(tf) else None)
            comparison = dataclasses.replace(comparison, drift_free={
                "agreement": ct.agreement, "recall": ct.recall, "precision": ct.precision,
                "known": sum(v for row in ct.confusion.values() for v in row.values()),
                "found_fraction": ct.found_fraction})
    return Description(
        source=inp.source, course=None if course is None else course.name,
        resolution_m=g.resolution_m, cells=counts,
        known_area_m2=(counts["free"] + counts["occupied"]) * cell_a,
        free_area_m2=counts["free"] * cell_a,
        swept_area_m2=float(np.count_nonzero(cmap.logodds < 0) * cell_a),
        route=odom, route_length_m=route_length_m(odom), obstacles=obstacles,
        passages=passages, path=path, frontiers=frontiers_at(cmap, last, params.inflation_m),
        terrain=terrain_summary(inp.rays, odom, inp.true_pose, course, params),
        comparison=comparison, params=params, egress_reached=inp.egress_reached,
        notes=tuple(notes), terrain_track=terrain_track(inp.rays, odom, params),
        truth=truth)
