"""Frontiers of the tactile map: where touch-confirmed free space meets the unknown.

A **frontier cell** is a FREE cell with at least one UNKNOWN cell among its 8 neighbours
(cells off the grid do not count) — Yamauchi's frontier (1997) on the trinary occupancy
state of :mod:`tacplan.maps.occupancy`, where FREE means swept or stood on without contact.

**Clusters.** Frontier cells are grouped into 8-connected components
(``scipy.ndimage.label``); a tactile map's frontier is often one long ring around the trail,
so each component is further split by square tiles of ``tile_m`` (a cluster is a component ∩
a tile). Clusters of fewer than ``min_cells`` cells are noise and dropped.

**Target.** Of a cluster's cells that the robot can reach and that keep ``clearance_m``
from every OCCUPIED cell (centre to centre: room for the body to turn there), the one
nearest the cluster's centroid (the middle of the frontier segment, not its near end).
A cluster with no such cell is no target — unless ``tight_score > 0``: its target is then
its reachable cell farthest from every OCCUPIED cell (the middle of the gap it lies in;
ties: nearest the centroid), and its score is multiplied by ``tight_score``. Without it a
frontier in a gap narrower than ``2·clearance_m`` (the way on, past rubble) loses to any
roomy frontier, however far back.

**Distance.** ``d(x)`` is the cost-weighted shortest path length (m) from the robot's cell to
``x`` on the cost field's 8-connected lattice (:mod:`tacplan.planners.costs`: edge
``step·(c(u) + c(v))/2``, no edge into a lethal cell, no corner cutting), computed for all
cells at once by Dijkstra (``scipy.sparse.csgraph.dijkstra``); ``inf`` where unreachable.
When the start's cell is lethal (the robot stands within the inflation of a contact), the
cells within the inflation radius of it are traversable (the robot can leave).

**Information gain.** ``G`` (m²) is the area of UNKNOWN cells whose centres lie within
``reach_m`` (the tentacle's reach) of the target — what a visit could confirm — and, with
``wall_close_m > 0`` (off by default, see :class:`FrontierParams`), only those the arm
could get to from the target: cells 4-connected to the target's cell inside that disk
without crossing a *wall cell*: an OCCUPIED cell, or an UNKNOWN one within
``wall_close_m`` of an OCCUPIED cell (centre to centre), which closes the gaps between the
separate contacts along a touched wall. The unknown ground behind a touched wall is then
no gain, and a frontier cell whose gain is below ``min_gain_m2`` is no target (it only
borders a wall).

**Score** (larger is better)::

    U = G / (d0 + d)

gain per metre of travel, with ``d0 > 0`` so frontiers next to the robot do not win by a
vanishing denominator. Two optional terms (off at their default 0): with the robot's heading
given, ``turn_m_per_rad·|wrap(bearing to the target − heading)|`` is added to ``d`` (turning
round costs a touch-only body time and risk); with the entry point given, ``U`` is
multiplied by ``1 + outward_per_m·|target − entry|`` (prefer ground away from the entry).
Targets closer than ``min_distance_m`` (path) are skipped (the robot
is already there). Everything here is a pure function of arrays; frames and units are those
of :mod:`tacplan.maps.grid` (world frame, metres, arrays ``[iy, ix]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from tacplan.errors import InputError
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.planners.costs import CostField

_SQRT2 = math.sqrt(2.0)
_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True, slots=True)
class FrontierParams:
    """Frontier detection and scoring parameters (see the module docstring).

    ``reach_m`` > 0 the gain radius; ``tile_m`` > 0 the cluster split size; ``min_cells`` ≥ 1;
    ``min_distance_m`` ≥ 0; ``d0_m`` > 0; ``clearance_m`` ≥ 0 (the body's half diagonal is
    0.265 m); ``tight_score`` in [0, 1]. Raises InputError naming a bad value."""

    reach_m: float = 0.35
    tile_m: float = 0.5
    min_cells: int = 3
    min_distance_m: float = 0.35
    d0_m: float = 0.5
    clearance_m: float = 0.25
    turn_m_per_rad: float = 0.0
    outward_per_m: float = 0.0
    # 0.1 keeps frontiers behind touched walls out, but measured (bench/bench_explore.py,
    # seeds 0-4) it moved room-clutter 0/5 -> 1/5, dogleg-rubble 1/5 -> 0/5 and
    # maze-deadend 4/5 -> 0/5 (the maze's wall ends are then met at speed): off by default
    wall_close_m: float = 0.0
    min_gain_m2: float = 0.005
    tight_score: float = 0.0

    def __post_init__(self) -> None:
        for name, ok in (("reach_m", self.reach_m > 0), ("tile_m", self.tile_m > 0),
                         ("min_cells", self.min_cells >= 1),
                         ("min_distance_m", self.min_distance_m >= 0),
                         ("d0_m", self.d0_m > 0), ("clearance_m", self.clearance_m >= 0),
                         ("turn_m_per_rad", self.turn_m_per_rad >= 0),
                         ("outward_per_m", self.outward_per_m >= 0),
                         ("wall_close_m", self.wall_close_m >= 0),
                         ("min_gain_m2", self.min_gain_m2 >= 0),
                         ("tight_score", 0 <= self.tight_score <= 1)):
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                raise InputError(f"frontier {name} = {v!r}: out of range")


@dataclass(frozen=True, slots=True)
class Frontier:
    """One scored frontier cluster: its size (cells), target cell ``(ix, iy)`` and centre
    ``(x_m, y_m)``, path distance (m), information gain (m²) and score (m² per m)."""

    cells: int
    ix: int
    iy: int
    x_m: float
    y_m: float
    distance_m: float
    gain_m2: float
    score: float


def frontier_mask(state: np.ndarray) -> np.ndarray:
    """Bool ``[iy, ix]``: FREE cells with an UNKNOWN 8-neighbour (off-grid does not count)."""
    st = np.asarray(state)
    unknown = st == UNKNOWN
    near_unknown = ndimage.binary_dilation(unknown, structure=_EIGHT, border_value=0)
    return (st == FREE) & near_unknown


def frontier_clusters(mask: np.ndarray, geometry: GridGeometry, tile_m: float
                      ) -> tuple[np.ndarray, int]:
    """Labels ``[iy, ix]`` (0: not a frontier; 1..K) of the 8-connected components of
    ``mask`` split by square tiles of ``tile_m`` from the grid origin, and K."""
    comp, n = ndimage.label(mask, structure=_EIGHT)
    if n == 0:
        return comp, 0
    per = max(1, round(tile_m / geometry.resolution_m))
    iy, ix = np.nonzero(comp)
    tiles_x = geometry.nx // per + 1
    key = (comp[iy, ix].astype(np.int64) * ((geometry.ny // per + 1) * tiles_x)
           + (iy // per) * tiles_x + ix // per)
    _, inv = np.unique(key, return_inverse=True)
    out = np.zeros(mask.shape, dtype=np.int64)
    out[iy, ix] = inv + 1
    return out, int(inv.max()) + 1


def distance_field(field: CostField, start_xy: tuple[float, float],
                   limit_m: float = math.inf,
                   window: tuple[slice, slice] | None = None) -> np.ndarray:
    """Cost-weighted path length (m) from the cell of ``start_xy`` to every cell on the
    cost field's lattice (see the module docstring); ``inf`` where unreachable or beyond
    ``limit_m``. ``window`` ``(rows, cols)`` restricts the search to that part of the grid
    (``inf`` outside; it must hold the start). Raises InputError for a start outside the
    grid or the window."""
    ix0, iy0 = field.locate(*start_xy, what="start")
    g = field.geometry
    rows, cols = window if window is not None else (slice(0, g.ny), slice(0, g.nx))
    r0, c0 = rows.start or 0, cols.start or 0
    lethal = np.asarray(field.lethal)[rows, cols]
    ny, nx = lethal.shape
    ix0, iy0 = ix0 - c0, iy0 - r0
    if not (0 <= ix0 < nx and 0 <= iy0 < ny):
        raise InputError(f"start {start_xy} lies outside the search window")
    ok = ~lethal
    r_cells = field.params.inflation_m / g.resolution_m + 1.0
    if lethal[iy0, ix0]:  # the robot stands in an inflated zone: it may leave it
        jy, jx = np.ogrid[:ny, :nx]
        ok = ok | ((jx - ix0) ** 2 + (jy - iy0) ** 2 <= r_cells ** 2)
    fc = np.asarray(field.cost)[rows, cols]
    cost = np.where(ok, np.where(np.isfinite(fc), fc, 1.0), np.inf)
    idx = np.arange(ny * nx).reshape(ny, nx)
    e_from, e_to, wts = [], [], []
    h = g.resolution_m
    for dy, dx, step in ((0, 1, h), (1, 0, h), (1, 1, h * _SQRT2), (1, -1, h * _SQRT2)):
        ys = slice(0, ny - dy)
        yd = slice(dy, ny)
        xs = slice(max(0, -dx), nx - max(0, dx))
        xd = slice(max(0, dx), nx + min(0, dx))
        both = ok[ys, xs] & ok[yd, xd]
        if dy and dx:  # no corner cutting: both cells passed between must be open
            both &= ok[ys, xd] & ok[yd, xs]
        a, b = idx[ys, xs][both], idx[yd, xd][both]
        w = step * 0.5 * (cost[ys, xs][both] + cost[yd, xd][both])
        e_from += [a, b]
        e_to += [b, a]
        wts += [w, w]
    n = ny * nx
    graph = csr_matrix((np.concatenate(wts), (np.concatenate(e_from), np.concatenate(e_to))),
                       shape=(n, n))
    d = dijkstra(graph, directed=True, indices=int(iy0 * nx + ix0),
                 limit=limit_m if math.isfinite(limit_m) else np.inf)
    if window is None:
        return np.asarray(d, dtype=np.float64).reshape(ny, nx)
    out = np.full(g.shape, np.inf)
    out[rows, cols] = np.asarray(d, dtype=np.float64).reshape(ny, nx)
    return out


def known_window(state: np.ndarray, geometry: GridGeometry, start_xy: tuple[float, float],
                 margin_m: float) -> tuple[slice, slice]:
    """``(rows, cols)``: the bounding box of the non-UNKNOWN cells and the start's cell,
    grown by ``margin_m`` and clipped to the grid (where every frontier lies)."""
    iy, ix = np.nonzero(np.asarray(state) != UNKNOWN)
    sx, sy = geometry.world_to_cell(np.array([start_xy[0]]), np.array([start_xy[1]]))
    iy = np.append(iy, sy)
    ix = np.append(ix, sx)
    m = math.ceil(margin_m / geometry.resolution_m)
    return (slice(max(int(iy.min()) - m, 0), min(int(iy.max()) + m + 1, geometry.ny)),
            slice(max(int(ix.min()) - m, 0), min(int(ix.max()) + m + 1, geometry.nx)))


def information_gain(state: np.ndarray, geometry: GridGeometry, ix: np.ndarray,
                     iy: np.ndarray, reach_m: float) -> np.ndarray:
    """Area (m²) of UNKNOWN cells whose centres lie within ``reach_m`` of each cell
    ``(ix[k], iy[k])`` (the disk clipped to the grid)."""
    unknown = np.asarray(state) == UNKNOWN
    r = math.floor(reach_m / geometry.resolution_m)
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    disk = dx ** 2 + dy ** 2 <= (reach_m / geometry.resolution_m) ** 2
    pad = np.pad(unknown, r, constant_values=False)
    out = np.empty(len(ix))
    for k, (x, y) in enumerate(zip(np.asarray(ix), np.asarray(iy), strict=True)):
        out[k] = np.count_nonzero(pad[y:y + 2 * r + 1, x:x + 2 * r + 1] & disk)
    return out * geometry.resolution_m ** 2


def reachable_gain(state: np.ndarray, geometry: GridGeometry, ix: np.ndarray,
                   iy: np.ndarray, reach_m: float, wall_close_m: float) -> np.ndarray:
    """Area (m²) of the UNKNOWN cells within ``reach_m`` of each cell ``(ix[k], iy[k])``
    that are 4-connected to it inside that disk without crossing a wall cell (OCCUPIED, or
    UNKNOWN within ``wall_close_m`` of an OCCUPIED cell; see the module docstring); 0 for
    a cell that is itself a wall cell."""
    st = np.asarray(state)
    occupied = st == OCCUPIED
    unknown = st == UNKNOWN
    res = geometry.resolution_m
    walls = occupied
    if wall_close_m > 0 and occupied.any():
        near = ndimage.distance_transform_edt(~occupied) * res <= wall_close_m + 1e-9 * res
        walls = occupied | (near & unknown)
    r = math.floor(reach_m / res)
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    disk = dx ** 2 + dy ** 2 <= (reach_m / res) ** 2
    pad_unknown = np.pad(unknown, r, constant_values=False)
    pad_walls = np.pad(walls, r, constant_values=True)
    out = np.zeros(len(ix))
    for k, (x, y) in enumerate(zip(np.asarray(ix), np.asarray(iy), strict=True)):
        win = (slice(y, y + 2 * r + 1), slice(x, x + 2 * r + 1))
        if pad_walls[y + r, x + r]:
            continue
        lab, _ = ndimage.label(disk & ~pad_walls[win])
        out[k] = np.count_nonzero((lab == lab[r, r]) & pad_unknown[win])
    return out * res ** 2


def _first_per_cluster(lab: np.ndarray, key: np.ndarray,
                       tie: np.ndarray | None = None) -> np.ndarray:
    """Per cluster label, the index of the cell with the least finite ``key`` (ties: least
    ``tie``, then first); clusters whose keys are all inf have none."""
    order = np.lexsort((key, lab)) if tie is None else np.lexsort((tie, key, lab))
    first = np.ones(len(order), dtype=bool)
    first[1:] = lab[order][1:] != lab[order][:-1]
    pick = order[first]
    return pick[np.isfinite(key[pick])]


def score(distance_m: np.ndarray | float, gain_m2: np.ndarray | float, d0_m: float):
    """The frontier utility ``U = G / (d0 + d)`` (m² per m; 0 where unreachable)."""
    d = np.asarray(distance_m, dtype=np.float64)
    u = np.asarray(gain_m2, dtype=np.float64) / (d0_m + d)
    return np.where(np.isfinite(d), u, 0.0)


def find_frontiers(state: np.ndarray, field: CostField, start_xy: tuple[float, float],
                   params: FrontierParams = FrontierParams(),
                   distance: np.ndarray | None = None,
                   heading_rad: float | None = None,
                   origin_xy: tuple[float, float] | None = None) -> list[Frontier]:
    """The scored, reachable frontier clusters of ``state`` for a robot at ``start_xy``,
    best first (ties: nearer first). ``distance`` may pass a precomputed
    :func:`distance_field`; by default it is searched within :func:`known_window` (paths
    through the unknown beyond it are not considered)."""
    g = field.geometry
    labels, k = frontier_clusters(frontier_mask(state), g, params.tile_m)
    if k == 0:
        return []
    if distance is None:
        win = known_window(state, g, start_xy, params.reach_m + 2 * g.resolution_m)
        d = distance_field(field, start_xy, window=win)
    else:
        d = distance
    iy, ix = np.nonzero(labels)
    lab = labels[iy, ix] - 1
    dist = d[iy, ix]
    sizes = np.bincount(lab, minlength=k)
    cx = np.bincount(lab, weights=ix, minlength=k) / np.maximum(sizes, 1)
    cy = np.bincount(lab, weights=iy, minlength=k) / np.maximum(sizes, 1)
    usable = np.isfinite(dist) & (dist >= params.min_distance_m)
    reachable = usable
    occupied = np.asarray(state) == OCCUPIED
    clear = None
    if params.clearance_m > 0 and occupied.any():
        clear = ndimage.distance_transform_edt(~occupied)[iy, ix] * g.resolution_m
        usable = usable & (clear >= params.clearance_m)
    # per cluster: the usable cell nearest the centroid
    off = (ix - cx[lab]) ** 2 + (iy - cy[lab]) ** 2
    pick = _first_per_cluster(lab, np.where(usable, off, np.inf))
    factor = np.ones(k)
    if params.tight_score > 0 and clear is not None:
        # clusters with no clear cell: their most-clear reachable cell, the score scaled
        got = np.zeros(k, dtype=bool)
        got[lab[pick]] = True
        alt = _first_per_cluster(lab, np.where(reachable & ~got[lab], -clear, np.inf), off)
        pick = np.concatenate([pick, alt])
        factor[lab[alt]] = params.tight_score
    pick = pick[sizes[lab[pick]] >= params.min_cells]
    if pick.size == 0:
        return []
    tx, ty = ix[pick], iy[pick]
    if params.wall_close_m > 0:
        gain = reachable_gain(state, g, tx, ty, params.reach_m, params.wall_close_m)
    else:
        gain = information_gain(state, g, tx, ty, params.reach_m)
    keep = gain >= params.min_gain_m2
    if not keep.all():
        pick, tx, ty, gain = pick[keep], tx[keep], ty[keep], gain[keep]
        if pick.size == 0:
            return []
    wx, wy = g.cell_centre(tx, ty)
    d_turn = dist[pick]
    if heading_rad is not None and params.turn_m_per_rad > 0:
        turn = np.abs((np.arctan2(wy - start_xy[1], wx - start_xy[0]) - heading_rad + math.pi)
                      % (2 * math.pi) - math.pi)
        d_turn = d_turn + params.turn_m_per_rad * turn
    u = score(d_turn, gain, params.d0_m) * factor[lab[pick]]
    if origin_xy is not None and params.outward_per_m > 0:
        u = u * (1.0 + params.outward_per_m * np.hypot(wx - origin_xy[0], wy - origin_xy[1]))
    out = [Frontier(int(sizes[lab[p]]), int(x), int(y), float(px), float(py), float(dd),
                    float(gg), float(uu))
           for p, x, y, px, py, dd, gg, uu in zip(pick, tx, ty, wx, wy, dist[pick], gain, u,
                                                  strict=True)]
    out.sort(key=lambda f: (-f.score, f.distance_m))
    return out
