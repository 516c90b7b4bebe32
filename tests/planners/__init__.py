"""Tests of the global layer; shared map builders and the scipy graph oracle live here."""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from tacplan.maps.grid import GridGeometry
from tacplan.planners.costs import Q_UNIT, CostField, CostParams


def lattice_graph(field: CostField, quantised: bool = True):
    """The 8-connected graph of the cost module's doc, built independently with numpy.

    ``quantised``: edge weights from the field's integer half-costs (bit-exact with the
    planners); otherwise ``step · (c(u) + c(v)) / 2`` in floats from ``field.cost``.
    """
    ny, nx = field.geometry.shape
    r = field.geometry.resolution_m
    lethal = field.lethal
    idx = np.arange(nx * ny).reshape(ny, nx)
    rows, cols, ws = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        y0, y1 = 0, ny - dy
        x0, x1 = max(0, -dx), nx - max(0, dx)
        a = (slice(y0, y1), slice(x0, x1))
        b = (slice(y0 + dy, y1 + dy), slice(x0 + dx, x1 + dx))
        ok = ~lethal[a] & ~lethal[b]
        diag = dx != 0 and dy != 0
        if diag:
            side1 = (slice(y0, y1), slice(x0 + dx, x1 + dx))
            side2 = (slice(y0 + dy, y1 + dy), slice(x0, x1))
            ok &= ~lethal[side1] & ~lethal[side2]
        if quantised:
            h = field.half_diag_q if diag else field.half_axial_q
            w = (h[a] + h[b]).astype(np.float64) * r / Q_UNIT
        else:
            c = np.where(lethal, 0.0, field.cost)
            w = (math.sqrt(2) if diag else 1.0) * r * (c[a] + c[b]) / 2
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        ws.append(w[ok])
    r_, c_, w_ = np.concatenate(rows), np.concatenate(cols), np.concatenate(ws)
    n = nx * ny
    return coo_matrix((np.r_[w_, w_], (np.r_[r_, c_], np.r_[c_, r_])), shape=(n, n)).tocsr()


def oracle_cost(field: CostField, start_flat: int, goal_flat: int,
                quantised: bool = True) -> float:
    """Dijkstra (scipy) cost between two cells; inf when unreachable or blocked."""
    if field.lethal.ravel()[start_flat] or field.lethal.ravel()[goal_flat]:
        return math.inf
    return float(dijkstra(lattice_graph(field, quantised), indices=start_flat)[goal_flat])


def random_field(rng: np.random.Generator, nx: int, ny: int, *, p_occ: float | None = None,
                 memory_weight: float | None = None, inflation_m: float = 0.0,
                 res: float = 0.1) -> CostField:
    """A random small grid: obstacles, unknown cells and memory of random density."""
    geom = GridGeometry(res, -0.3, 0.7, nx, ny)
    p = rng.uniform(0.0, 0.4) if p_occ is None else p_occ
    u = rng.random((ny, nx))
    st = np.where(u < p, 1, np.where(u < p + 0.1, -1, 0)).astype(np.int8)
    mem = rng.random((ny, nx)) * rng.uniform(0, 3) * (rng.random((ny, nx)) < 0.5)
    lam = rng.uniform(0, 5) if memory_weight is None else memory_weight
    pol = ["optimistic", "pessimistic", "cost"][int(rng.integers(3))]
    return CostField(geom, st, mem, CostParams(memory_weight=lam, inflation_m=inflation_m,
                                               unknown_policy=pol,
                                               unknown_cost=float(rng.uniform(0, 2))))


def centre_of_flat(field: CostField, flat: int) -> tuple[float, float]:
    """World centre of an unpadded flat cell index."""
    nx = field.geometry.nx
    x, y = field.cell_centre(flat % nx, flat // nx)
    return float(x), float(y)


def figure8_field(res: float = 0.025, *, inflation_m: float = 0.15, pylon_m: float = 0.2,
                  wall_m: float = 0.05, memory: bool = False,
                  memory_weight: float = 2.0) -> CostField:
    """The DHS figure-8 course: 2.4 m × 4.8 m walls, two square pylons 2.4 m apart on the
    long axis (centres (1.2, 1.2) and (1.2, 3.6)); optional memory blobs near the pylons."""
    geom = GridGeometry.from_bounds(-wall_m, -wall_m, 2.4 + wall_m, 4.8 + wall_m, res)
    xs, ys = geom.cell_centre(np.arange(geom.nx)[None, :], np.arange(geom.ny)[:, None])
    occ = (xs < 0) | (xs > 2.4) | (ys < 0) | (ys > 4.8)
    for cy in (1.2, 3.6):
        occ |= (np.abs(xs - 1.2) <= pylon_m / 2) & (np.abs(ys - cy) <= pylon_m / 2)
    st = np.where(occ, 1, 0).astype(np.int8)
    mem = None
    if memory:
        mem = 1.5 * np.exp(-((xs - 0.75) ** 2 + (ys - 2.0) ** 2) / 0.05) + \
            1.0 * np.exp(-((xs - 1.7) ** 2 + (ys - 3.0) ** 2) / 0.08)
    return CostField(geom, st, mem, CostParams(inflation_m=inflation_m,
                                               memory_weight=memory_weight if memory else 0.0))
