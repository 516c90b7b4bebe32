"""The cost field every global planner plans on, and its 8-connected lattice.

**Cell cost.** For a cell ``x`` that is not lethal::

    c(x) = 1 + λ · clip(M(x) / m_ref, 0, 1) + u(x) + b(x)

with ``M`` the decaying tactile memory (paper §4.3), ``λ`` the memory weight, ``m_ref`` the
memory value that saturates the penalty (under constant contact ``M → α/ρ``, which for slow
decay is huge, so ``M`` is clipped rather than used raw; the default ``m_ref = 1`` is one fresh
contact at α = 1), ``u`` the extra cost of an UNKNOWN cell under the ``"cost"`` policy and
``b`` the clearance band: with ``d`` the distance from the cell's centre to the nearest
lethality source's centre, ``r`` the inflation radius and ``w = clearance_m``,
``b = clearance_cost · (r + w − d) / w`` for ``r < d < r + w`` and 0 beyond (0 when ``w`` or
``clearance_cost`` is 0) — a path through a gap keeps to its middle instead of grazing the
inflated edge, which a body wider than the inflation (or a guard with a margin) cannot
pass. ``c ≥ 1`` always, so a path's cost is at least its length, and with no memory, no
unknown penalty and no band a path's cost *is* its length in metres.

**Lethal cells.** The sources are OCCUPIED cells (or, when a probability grid is given and
``lethal_probability`` is set, cells with ``p > lethal_probability``), plus UNKNOWN cells under
the ``"pessimistic"`` policy. The lethal mask is every cell whose centre lies within
``inflation_m`` of a source cell's centre (``scipy.ndimage.distance_transform_edt``; radius 0
keeps just the sources). Lethal cells have cost ``inf``.

**The graph.** Nodes are cells; 8-connected edges. The cost of the edge between adjacent cells
``u`` and ``v`` is ``step(u, v) · (c(u) + c(v)) / 2`` with ``step = r`` (axial) or ``r√2``
(diagonal) — exactly the line integral of the piecewise-constant cell cost along the straight
segment between the two cell centres. An edge exists only when neither end is lethal, and a
diagonal edge only when neither of the two cells it passes between is lethal (no corner
cutting). Costs are quantised once, here, to integers: each cell holds its half-edge costs
``round(c · 2^29)`` (axial) and ``round(c · √2 · 2^29)`` (diagonal) in units of ``r / 2^30``
metres, so every search sums integers exactly (float keys broke D* Lite on ties, see
REFERENCE.md) and A*, D* Lite and a Dijkstra oracle agree bit for bit. Lengths are exact to
``r · 2^-30`` per diagonal step.

**Incremental versions.** :meth:`CostField.updated` builds the next version from inputs that
changed at listed cells only: it recomputes the lethal mask only within the inflation radius
of the cells whose lethality source changed, the costs only there and at the listed cells,
shares every array that did not change (all arrays are read-only), and reports exactly the
cells whose half-edge costs changed — what D* Lite (Koenig & Likhachev 2002) repairs. The
result equals a full rebuild bit for bit.

Frames and units: world frame, metres; arrays ``[iy, ix]`` of shape ``(ny, nx)`` as in
:mod:`tacplan.maps.grid`.
"""

from __future__ import annotations

import math
import time
from array import array
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from tacplan.errors import GeometryError, InputError
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.types import Path, PlanResult, PlanStatus

#: Half an axial edge of a cost-1 cell, in integer cost units of ``r / 2^30`` metres.
Q_HALF = 1 << 29
#: Integer cost units per cell edge length: ``metres = units · r / Q_UNIT``.
Q_UNIT = 1 << 30
#: A blocked cell's half-edge cost in a :class:`Lattice`: above any finite path cost (D* Lite
#: refuses fields whose path sums could reach 2^59), so an edge into it never improves one.
BLOCKED_Q = 1 << 60
_SQRT2 = math.sqrt(2.0)

UNKNOWN_POLICIES = ("optimistic", "pessimistic", "cost")


@dataclass(frozen=True, slots=True)
class CostParams:
    """How occupancy, memory and the footprint turn into cell costs (see the module doc).

    ``memory_weight`` λ ≥ 0 (dimensionless); ``memory_ref`` m_ref > 0 (memory units);
    ``inflation_m`` ≥ 0, the footprint radius; ``unknown_policy`` one of
    ``"optimistic"`` (unknown = free), ``"pessimistic"`` (unknown = lethal) or ``"cost"``
    (unknown costs ``1 + unknown_cost`` per metre, plus memory); ``lethal_probability`` in
    (0, 1) or None (then OCCUPIED is lethal); ``clearance_m`` ≥ 0 and ``clearance_cost`` ≥
    0, the clearance band beyond the inflation (module doc). Raises InputError on an invalid
    value.
    """

    memory_weight: float = 0.0
    memory_ref: float = 1.0
    inflation_m: float = 0.0
    unknown_policy: str = "optimistic"
    unknown_cost: float = 0.0
    lethal_probability: float | None = None
    clearance_m: float = 0.0
    clearance_cost: float = 0.0

    def __post_init__(self) -> None:
        def bad(name: str, value: object, need: str) -> InputError:
            return InputError(f"cost field {name} = {value!r}: {need}")

        if not (math.isfinite(self.memory_weight) and self.memory_weight >= 0):
            raise bad("memory_weight", self.memory_weight, "must be finite and >= 0")
        if not (math.isfinite(self.memory_ref) and self.memory_ref > 0):
            raise bad("memory_ref", self.memory_ref, "must be finite and > 0")
        if not (math.isfinite(self.inflation_m) and self.inflation_m >= 0):
            raise bad("inflation_m", self.inflation_m, "must be finite and >= 0")
        if self.unknown_policy not in UNKNOWN_POLICIES:
            raise bad("unknown_policy", self.unknown_policy,
                      f"must be one of {', '.join(UNKNOWN_POLICIES)}")
        if not (math.isfinite(self.unknown_cost) and self.unknown_cost >= 0):
            raise bad("unknown_cost", self.unknown_cost, "must be finite and >= 0")
        for name in ("clearance_m", "clearance_cost"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise bad(name, v, "must be finite and >= 0")
        lp = self.lethal_probability
        if lp is not None and not (0.0 < lp < 1.0):
            raise bad("lethal_probability", lp, "must be in (0, 1) or None")

    @property
    def banded(self) -> bool:
        """Whether the clearance band adds any cost."""
        return self.clearance_m > 0 and self.clearance_cost > 0

    @staticmethod
    def parse_unknown(text: str) -> tuple[str, float]:
        """``"optimistic"``, ``"pessimistic"`` or a number ≥ 0 → (policy, unknown_cost).

        Raises InputError naming the text.
        """
        t = text.strip().lower()
        if t in ("optimistic", "pessimistic"):
            return t, 0.0
        try:
            v = float(t)
        except ValueError:
            raise InputError(f"unknown-cell policy {text!r}: give optimistic, pessimistic "
                             "or a cost >= 0") from None
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"unknown-cell cost {text!r}: must be finite and >= 0")
        return "cost", v


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def with_values_at(base: np.ndarray, flat: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """``base`` itself when it already holds ``vals`` at ``flat``, else :func:`with_cells`."""
    if np.array_equal(base.reshape(-1)[flat], vals):
        return base
    return with_cells(base, flat, vals)


def with_cells(base: np.ndarray, flat: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """A read-only copy of ``base`` with the flat cells ``flat`` set to ``vals``."""
    out = base.copy()
    out.reshape(-1)[flat] = vals
    return _readonly(out)


class CostField:
    """One version of the cost field over a grid; ready when constructed, then immutable.

    ``state`` is the int8 FREE/OCCUPIED/UNKNOWN grid, ``memory`` the field M (or None),
    ``probability`` the occupancy probability (only read when ``params.lethal_probability``
    is set). ``version`` is the caller's grid version (for the incremental planners' logs).
    Raises InputError on shapes or values that do not fit the geometry.
    """

    __slots__ = ("_n_costly", "_unit_m", "band", "cost", "geometry", "half_axial_q",
                 "half_diag_q", "lethal", "memory", "params", "probability", "source", "state",
                 "version")

    def __init__(self, geometry: GridGeometry, state: np.ndarray,
                 memory: np.ndarray | None = None, params: CostParams | None = None, *,
                 probability: np.ndarray | None = None, version: int = 0) -> None:
        self.geometry = geometry
        self.params = params if params is not None else CostParams()
        self.version = int(version)
        shape = geometry.shape
        st = np.asarray(state)
        if st.shape != shape:
            raise InputError(f"cost field state shape {st.shape} != grid shape {shape}")
        st = st.astype(np.int8, copy=True)
        if not np.all(np.isin(st, (FREE, OCCUPIED, UNKNOWN))):
            raise InputError("cost field state holds values other than FREE/OCCUPIED/UNKNOWN")
        self.state = _readonly(st)
        if memory is None:
            mem = np.zeros(shape)
        else:
            mem = np.array(memory, dtype=np.float64, copy=True)
            if mem.shape != shape:
                raise InputError(f"cost field memory shape {mem.shape} != grid shape {shape}")
            if not np.all(np.isfinite(mem)) or np.any(mem < 0):
                raise InputError("cost field memory must be finite and >= 0 everywhere")
        self.memory = _readonly(mem)
        p = self.params
        src = st == OCCUPIED
        if p.lethal_probability is not None and probability is not None:
            prob = np.asarray(probability, dtype=np.float64)
            if prob.shape != shape:
                raise InputError(f"probability shape {prob.shape} != grid shape {shape}")
            src = prob > p.lethal_probability
        self.probability = None if probability is None else _readonly(
            np.array(probability, dtype=np.float64, copy=True))
        unknown = st == UNKNOWN
        if p.unknown_policy == "pessimistic":
            src = src | unknown
        self.source = _readonly(src)
        self.lethal = _readonly(self._inflate(src))
        self.band = _readonly(self._band(src))
        c = 1.0 + p.memory_weight * np.clip(mem / p.memory_ref, 0.0, 1.0)
        if p.unknown_policy == "cost":
            c = c + np.where(unknown, p.unknown_cost, 0.0)
        c = c + self.band
        ha = np.rint(c * Q_HALF).astype(np.int64)
        hd = np.rint(c * (_SQRT2 * Q_HALF)).astype(np.int64)
        ha[self.lethal] = 0
        hd[self.lethal] = 0
        self.half_axial_q = _readonly(ha)
        self.half_diag_q = _readonly(hd)
        c[self.lethal] = np.inf
        self.cost = _readonly(c)
        # Free cells hold ha >= Q_HALF and lethal ones 0: "costly" = free and above 1.
        self._n_costly = int(np.count_nonzero(ha > Q_HALF))
        self._unit_m = geometry.resolution_m / Q_UNIT

    @property
    def uniform(self) -> bool:
        """True when every free cell costs exactly 1 (quantised): cost = length."""
        return self._n_costly == 0

    def _inflate(self, src: np.ndarray) -> np.ndarray:
        r = self.params.inflation_m
        if r <= 0 or not src.any():
            return src.copy()
        if src.all():
            return src.copy()
        dist = distance_transform_edt(~src) * self.geometry.resolution_m
        return dist <= r + 1e-9 * self.geometry.resolution_m

    def _band_of(self, d_m: np.ndarray) -> np.ndarray:
        """The clearance band's extra cost at distances ``d_m`` (m) from the nearest source
        (module doc; 0 inside the inflation radius, where the cell is lethal)."""
        p = self.params
        r, w = p.inflation_m, p.clearance_m
        b = p.clearance_cost * (r + w - d_m) / w
        inside = (d_m > r + 1e-9 * self.geometry.resolution_m) & (d_m < r + w)
        return np.where(inside, b, 0.0)

    def _band(self, src: np.ndarray) -> np.ndarray:
        if not self.params.banded or not src.any():
            return np.zeros(src.shape)
        if src.all():
            return np.zeros(src.shape)
        res = self.geometry.resolution_m
        return self._band_of(distance_transform_edt(~src) * res)

    def _offsets(self, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets ``(dy, dx)`` of the cells whose centres lie within ``radius_m`` of a
        cell's centre and their distances (m), as the distance transform computes them."""
        res = self.geometry.resolution_m
        k = math.floor(radius_m / res) + 1
        dy, dx = np.mgrid[-k:k + 1, -k:k + 1]
        d = np.sqrt((dx * dx + dy * dy).astype(np.float64)) * res
        inside = d <= radius_m + 1e-9 * res
        return dy[inside].ravel(), dx[inside].ravel(), d[inside].ravel()

    def rebuilt(self, state: np.ndarray, memory: np.ndarray | None = None, *,
                probability: np.ndarray | None = None) -> CostField:
        """The next version: same geometry and parameters, new grids, ``version + 1``."""
        return CostField(self.geometry, state, memory, self.params,
                         probability=probability, version=self.version + 1)

    def _around(self, flat: np.ndarray, dy: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """Unique in-grid flat indices of ``flat`` shifted by every offset ``(dy, dx)``."""
        nx, ny = self.geometry.nx, self.geometry.ny
        yy = (flat // nx)[:, None] + dy[None, :]
        xx = (flat % nx)[:, None] + dx[None, :]
        ok = (yy >= 0) & (yy < ny) & (xx >= 0) & (xx < nx)
        return np.unique(yy[ok] * nx + xx[ok])

    def _hits(self, source: np.ndarray, region: np.ndarray, dy: np.ndarray,
              dx: np.ndarray) -> np.ndarray:
        """``(len(region), len(dy))``: whether each flat cell of ``region`` shifted by each
        offset ``(dy, dx)`` is an in-grid ``source`` cell."""
        nx, ny = self.geometry.nx, self.geometry.ny
        yy = (region // nx)[:, None] + dy[None, :]
        xx = (region % nx)[:, None] + dx[None, :]
        ok = (yy >= 0) & (yy < ny) & (xx >= 0) & (xx < nx)
        return source[np.where(ok, yy, 0), np.where(ok, xx, 0)] & ok

    def updated(self, cells: np.ndarray, state: np.ndarray, memory: np.ndarray | None = None,
                *, probability: np.ndarray | None = None,
                version: int | None = None) -> tuple[CostField, np.ndarray]:
        """The next version when the inputs changed at ``cells`` only, and the flat indices
        (sorted, unpadded) whose cost or lethality changed from this version.

        ``cells`` are flat row-major indices (the world model's
        ``WorldModel.changed_since``). ``state``, ``memory`` and ``probability`` are each
        the full ``(ny, nx)`` grid (read at ``cells`` only) or a 1-D array of one value per
        listed cell (then the cells must be distinct); ``None`` keeps this version's
        ``memory`` / ``probability``. Every cell not listed keeps this version's inputs —
        so the result equals ``CostField(geometry, new inputs, params)`` exactly when the
        new inputs differ from this version's only at ``cells``. (Memory decay alone is not
        a change: the world model does not list it, and the field keeps the decayed-from
        values there until those cells are listed or the field is rebuilt.)

        The lethal mask is recomputed only within ``inflation_m`` of the cells whose
        lethality source changed, the costs only at those cells and the listed ones; a
        change too large for that to pay falls back to a full rebuild (same result).
        ``version`` defaults to ``self.version + 1``. Raises InputError for an index off
        the grid, values of the wrong shape, or invalid values.
        """
        g = self.geometry
        n = g.size
        raw = np.asarray(cells, dtype=np.int64).ravel()
        cells = np.unique(raw)
        if cells.size and (cells[0] < 0 or cells[-1] >= n):
            raise InputError(f"changed cells must be flat indices in [0, {n}), got "
                             f"{int(cells[0])}..{int(cells[-1])}")
        ver = self.version + 1 if version is None else int(version)

        def values(a: np.ndarray, name: str, dtype) -> np.ndarray:
            arr = np.asarray(a)
            if arr.shape == g.shape:
                return arr.reshape(-1)[cells].astype(dtype)
            if arr.ndim == 1 and arr.shape[0] == raw.size:
                if raw.size != cells.size:
                    raise InputError(f"per-cell {name} values need distinct cells")
                return arr[np.argsort(raw, kind="stable")].astype(dtype)
            raise InputError(f"{name} of shape {arr.shape}: give the {g.shape} grid or one "
                             f"value per changed cell ({raw.size})")

        def with_values(base: np.ndarray, vals: np.ndarray) -> np.ndarray:
            out = base.copy()
            out.reshape(-1)[cells] = vals
            return _readonly(out)

        sv = values(state, "state", np.int8)
        if not np.all(np.isin(sv, (FREE, OCCUPIED, UNKNOWN))):
            raise InputError("cost field state holds values other than FREE/OCCUPIED/UNKNOWN")
        st = with_values(self.state, sv)
        mem = self.memory
        if memory is not None:
            mv = values(memory, "memory", np.float64)
            if not np.all(np.isfinite(mv)) or np.any(mv < 0):
                raise InputError("cost field memory must be finite and >= 0 everywhere")
            mem = with_values(self.memory, mv)
        p = self.params
        prob = self.probability
        if probability is not None:
            if prob is None:  # the lethality source switches grid-wide: rebuild
                pr = np.asarray(probability, dtype=np.float64)
                if pr.shape != g.shape:
                    raise InputError(f"probability shape {pr.shape} != grid shape {g.shape} "
                                     "(this field holds none to update per cell)")
                full = CostField(g, st, mem, p, probability=pr, version=ver)
                return full, full.changed_cells(self)
            prob = with_values(self.probability, values(probability, "probability",
                                                        np.float64))
        flat_st = st.reshape(-1)
        if p.lethal_probability is not None and prob is not None:
            src_c = prob.reshape(-1)[cells] > p.lethal_probability
        else:
            src_c = flat_st[cells] == OCCUPIED
        if p.unknown_policy == "pessimistic":
            src_c = src_c | (flat_st[cells] == UNKNOWN)
        src_changed = cells[src_c != self.source.reshape(-1)[cells]]
        source, lethal, band = self.source, self.lethal, self.band
        todo = cells
        if src_changed.size:
            source = with_values(self.source, src_c)
        if src_changed.size and p.banded:  # distances to the nearest source change near them
            by, bx, bd = self._offsets(p.inflation_m + p.clearance_m)
            bregion = self._around(src_changed, by, bx)
            if bregion.size * by.size > 4 * n:  # the local pass would not pay
                full = CostField(g, st, mem, p, probability=prob, version=ver)
                return full, full.changed_cells(self)
            hit = self._hits(source, bregion, by, bx)
            dmin = np.where(hit, bd[None, :], np.inf).min(axis=1)  # inf: no source near
            band = with_values_at(self.band, bregion, self._band_of(dmin))
            todo = np.union1d(todo, bregion)
        if src_changed.size:
            dy, dx, _ = self._offsets(p.inflation_m)  # _inflate's distance test
            region = self._around(src_changed, dy, dx)  # cells whose lethality may change
            if region.size * dy.size > 4 * n:  # the local pass would not pay
                full = CostField(g, st, mem, p, probability=prob, version=ver)
                return full, full.changed_cells(self)
            hit = self._hits(source, region, dy, dx)
            lethal = self.lethal.copy()
            lethal.reshape(-1)[region] = hit.any(axis=1)
            lethal = _readonly(lethal)
            todo = np.union1d(todo, region)
        c = 1.0 + p.memory_weight * np.clip(mem.reshape(-1)[todo] / p.memory_ref, 0.0, 1.0)
        if p.unknown_policy == "cost":
            c = c + np.where(flat_st[todo] == UNKNOWN, p.unknown_cost, 0.0)
        c = c + band.reshape(-1)[todo]
        ha = np.rint(c * Q_HALF).astype(np.int64)
        hd = np.rint(c * (_SQRT2 * Q_HALF)).astype(np.int64)
        leth = lethal.reshape(-1)[todo]
        ha[leth] = 0
        hd[leth] = 0
        c[leth] = np.inf
        old_ha = self.half_axial_q.reshape(-1)[todo]
        diff = (ha != old_ha) | (hd != self.half_diag_q.reshape(-1)[todo])
        changed = todo[diff]
        out = object.__new__(CostField)
        out.geometry, out.params, out.version = g, p, ver
        out.state, out.memory, out.probability = st, mem, prob
        out.source, out.lethal, out.band = source, lethal, band
        out._unit_m = self._unit_m
        if changed.size:
            sel = todo[diff]
            out.half_axial_q = with_cells(self.half_axial_q, sel, ha[diff])
            out.half_diag_q = with_cells(self.half_diag_q, sel, hd[diff])
            out._n_costly = (self._n_costly - int(np.count_nonzero(old_ha[diff] > Q_HALF)) +
                             int(np.count_nonzero(ha[diff] > Q_HALF)))
        else:
            out.half_axial_q, out.half_diag_q = self.half_axial_q, self.half_diag_q
            out._n_costly = self._n_costly
        cdiff = c != self.cost.reshape(-1)[todo]
        out.cost = with_cells(self.cost, todo[cdiff], c[cdiff]) if cdiff.any() else self.cost
        return out, changed

    # -- queries --------------------------------------------------------------------------

    def units_to_m(self, units: int) -> float:
        """Integer graph cost units → metres (cost-weighted)."""
        return units * self._unit_m

    def changed_cells(self, other: CostField) -> np.ndarray:
        """Flat indices (row-major, unpadded) whose lethality or cost differ from ``other``.

        Raises InputError when the geometries differ (then nothing is comparable).
        """
        if other.geometry != self.geometry:
            raise InputError(f"cannot diff cost fields over {self.geometry} and "
                             f"{other.geometry}")
        # Lethal cells hold half-cost 0 and free ones >= 2^29: lethality shows in the costs.
        d = self.half_axial_q != other.half_axial_q
        d |= self.half_diag_q != other.half_diag_q
        return np.flatnonzero(d)

    def locate(self, x_m: float, y_m: float, what: str = "point") -> tuple[int, int]:
        """Cell ``(ix, iy)`` holding a world point.

        Raises GeometryError for a non-finite coordinate and InputError for a point outside
        the grid, both naming ``what`` and the value.
        """
        try:
            x, y = float(x_m), float(y_m)
        except (TypeError, ValueError):
            raise GeometryError(f"{what} ({x_m!r}, {y_m!r}): not a pair of numbers") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise GeometryError(f"{what} ({x!r}, {y!r}): coordinates must be finite")
        g = self.geometry
        ix = math.floor((x - g.origin_x_m) / g.resolution_m)
        iy = math.floor((y - g.origin_y_m) / g.resolution_m)
        if not (0 <= ix < g.nx and 0 <= iy < g.ny):
            x0, y0, x1, y1 = g.bounds
            raise InputError(f"{what} ({x:g}, {y:g}) is outside the map "
                             f"[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] m")
        return ix, iy

    def cell_centre(self, ix: int, iy: int) -> tuple[float, float]:
        """World coordinates (m) of a cell's centre."""
        g = self.geometry
        return (g.origin_x_m + (ix + 0.5) * g.resolution_m,
                g.origin_y_m + (iy + 0.5) * g.resolution_m)

    def _sample(self, points: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Midpoints of sub-segments no longer than ``step_m`` and their lengths."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(pts) < 2:
            return np.empty((0, 2)), np.empty(0)
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        n = np.maximum(1, np.ceil(seg_len / step_m - 1e-9)).astype(np.int64)
        rep = np.repeat(np.arange(len(seg)), n)
        first = np.repeat(np.cumsum(n) - n, n)
        k = np.arange(int(n.sum())) - first
        t = (k + 0.5) / n[rep]
        mid = pts[:-1][rep] + seg[rep] * t[:, None]
        return mid, (seg_len / n)[rep]

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g = self.geometry
        ix = np.floor((xy[:, 0] - g.origin_x_m) / g.resolution_m).astype(np.int64)
        iy = np.floor((xy[:, 1] - g.origin_y_m) / g.resolution_m).astype(np.int64)
        ok = (ix >= 0) & (ix < g.nx) & (iy >= 0) & (iy < g.ny)
        return np.where(ok, iy * g.nx + ix, 0), ok

    def line_integral(self, points: np.ndarray, step_m: float | None = None) -> float:
        """``∫ c(x) ds`` (m) along a polyline (N, 2), midpoint rule every ``step_m``.

        ``step_m`` defaults to an eighth of a cell, which is exact for the centre-to-centre
        segments of the grid planners. ``inf`` when the polyline meets a lethal cell or
        leaves the grid; 0 for fewer than two points.
        """
        step = self.geometry.resolution_m / 8 if step_m is None else float(step_m)
        mid, ds = self._sample(points, step)
        if len(mid) == 0:
            return 0.0
        idx, ok = self._cells(mid)
        if not ok.all():
            return math.inf
        return float(np.sum(self.cost.reshape(-1)[idx] * ds))

    def polyline_clear(self, points: np.ndarray, step_m: float | None = None) -> bool:
        """True when every vertex and every point sampled every ``step_m`` (default r/8)
        along the polyline lies in a non-lethal cell inside the grid."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(pts)):
            return False
        step = self.geometry.resolution_m / 8 if step_m is None else float(step_m)
        mid, _ = self._sample(pts, step)
        samples = np.vstack([pts, mid]) if len(mid) else pts
        idx, ok = self._cells(samples)
        return bool(ok.all() and not self.lethal.reshape(-1)[idx].any())


class Lattice:
    """The 8-connected graph of a :class:`CostField` in flat arrays, for fast search.

    The grid is padded with a one-cell lethal border so neighbour loops need no bounds test;
    a padded index is ``p = (iy + 1)·W + (ix + 1)`` with ``W = nx + 2``. ``blocked[p]`` (a
    bytearray) is the lethal flag, ``ha[p]`` / ``hd[p]`` (``array('q')``) the quantised
    half-edge costs (see the module doc): axial edge ``u–v`` costs ``ha[u] + ha[v]``, a
    diagonal ``hd[u] + hd[v]`` when the two cells it passes between are not blocked.
    A blocked cell's half-costs are ``BLOCKED_Q`` (not the field's 0), so searches may skip
    the blocked test of an edge's far end. ``xs``/``ys`` give each padded cell's column and
    row (padded). Flat typed arrays, not
    lists: no per-cell Python objects for the garbage collector to walk. Heuristic
    constants ``h_axial`` and ``h_diag`` are admissible lower bounds of an axial / diagonal
    step shrunk by 2^-16 so that A* and D* Lite break f-ties toward the goal; the octile
    distance with them is consistent.
    """

    __slots__ = ("W", "axial", "blocked", "diagonal", "geometry", "h_axial", "h_diag", "ha",
                 "hd", "n", "xs", "ys")

    def __init__(self, field: CostField) -> None:
        g = field.geometry
        self.geometry = g
        self.W = w = g.nx + 2
        self.n = w * (g.ny + 2)
        blocked = np.ones((g.ny + 2, w), dtype=np.uint8)
        blocked[1:-1, 1:-1] = field.lethal
        ha = np.full((g.ny + 2, w), BLOCKED_Q, dtype=np.int64)
        hd = np.full((g.ny + 2, w), BLOCKED_Q, dtype=np.int64)
        ha[1:-1, 1:-1] = np.where(field.lethal, BLOCKED_Q, field.half_axial_q)
        hd[1:-1, 1:-1] = np.where(field.lethal, BLOCKED_Q, field.half_diag_q)
        self.blocked = bytearray(blocked.tobytes())
        self.ha = _int_array(ha)
        self.hd = _int_array(hd)
        cols, rows = np.meshgrid(np.arange(w), np.arange(g.ny + 2))
        self.xs = _int_array(cols)
        self.ys = _int_array(rows)
        self.axial = (1, -1, w, -w)
        # (offset, side a, side b): the two cells a diagonal passes between.
        self.diagonal = ((w + 1, 1, w), (w - 1, -1, w), (-w + 1, 1, -w), (-w - 1, -1, -w))
        ax = 2 * Q_HALF
        dg = 2 * round(_SQRT2 * Q_HALF)
        self.h_axial = ax - (ax >> 16)
        self.h_diag = dg - (dg >> 16)

    def heuristic_table(self) -> tuple[array, array, int]:
        """``(vc, table, offset)`` with ``heuristic(a, b) == table[vc[b] - vc[a] + offset]``
        for every pair of padded cells: one subtraction and two look-ups per heuristic.

        ``vc[p] = row·2W + column`` is a "virtual" index whose differences determine
        ``(dy, dx)`` uniquely (``|dx| < W``); the table holds the octile bound for every
        difference — about 4 entries (32 bytes) per padded cell.
        """
        w, h = self.W, self.geometry.ny + 2
        stride = 2 * w
        offset = (h - 1) * stride + (w - 1)
        d = np.arange(2 * offset + 1, dtype=np.int64) - offset
        dy = (d + (w - 1)) // stride
        dx = np.abs(d - dy * stride)
        dy = np.abs(dy)
        lo, hi = np.minimum(dx, dy), np.maximum(dx, dy)
        table = self.h_axial * (hi - lo) + self.h_diag * lo
        vc = (np.asarray(self.ys) * stride + np.asarray(self.xs)).astype(np.int64)
        return _int_array(vc), _int_array(table), offset

    def pad(self, ix: int, iy: int) -> int:
        """Padded index of cell (ix, iy)."""
        return (iy + 1) * self.W + ix + 1

    def ends(self, field: CostField, start_xy: tuple[float, float],
             goal_xy: tuple[float, float], t0_s: float
             ) -> tuple[int, int, PlanResult | None]:
        """The padded start and goal cells of a query, and the failed result when either
        is blocked (None otherwise). Raises GeometryError / InputError for non-finite or
        off-map coordinates."""
        sx, sy = field.locate(*start_xy, what="start")
        gx, gy = field.locate(*goal_xy, what="goal")
        start, goal = self.pad(sx, sy), self.pad(gx, gy)
        if self.blocked[start]:
            return start, goal, failed(PlanStatus.START_BLOCKED, 0, t0_s)
        if self.blocked[goal]:
            return start, goal, failed(PlanStatus.GOAL_BLOCKED, 0, t0_s)
        return start, goal, None

    def padded_of_flat(self, flat: np.ndarray) -> np.ndarray:
        """Padded indices of unpadded row-major flat indices."""
        nx = self.geometry.nx
        flat = np.asarray(flat, dtype=np.int64)
        return (flat // nx + 1) * self.W + flat % nx + 1

    def apply(self, field: CostField, flat: np.ndarray) -> None:
        """Copy the cells ``flat`` (unpadded indices) of ``field`` into the lattice."""
        flat = np.asarray(flat, dtype=np.int64).ravel()
        leth = field.lethal.reshape(-1)[flat]
        lethal = leth.tolist()
        ha = np.where(leth, BLOCKED_Q, field.half_axial_q.reshape(-1)[flat]).tolist()
        hd = np.where(leth, BLOCKED_Q, field.half_diag_q.reshape(-1)[flat]).tolist()
        blocked, sha, shd = self.blocked, self.ha, self.hd
        for p, b, a, d in zip(self.padded_of_flat(flat).tolist(), lethal, ha, hd,
                              strict=True):
            blocked[p] = b
            sha[p] = a
            shd[p] = d

    def centres(self, padded: list[int]) -> np.ndarray:
        """World coordinates (K, 2) of the centres of padded cells."""
        g = self.geometry
        p = np.asarray(padded, dtype=np.int64)
        ix = p % self.W - 1
        iy = p // self.W - 1
        return np.column_stack([g.origin_x_m + (ix + 0.5) * g.resolution_m,
                                g.origin_y_m + (iy + 0.5) * g.resolution_m])

    def heuristic(self, a: int, b: int) -> int:
        """The octile lower bound (integer units) between padded cells ``a`` and ``b``."""
        dx = abs(self.xs[a] - self.xs[b])
        dy = abs(self.ys[a] - self.ys[b])
        if dx < dy:
            dx, dy = dy, dx
        return self.h_axial * (dx - dy) + self.h_diag * dy

    def edge(self, u: int, v: int) -> int | None:
        """Integer cost of the edge u → v (adjacent padded cells), None when absent."""
        b = self.blocked
        if b[u] or b[v]:
            return None
        d = v - u
        if d in self.axial:
            return self.ha[u] + self.ha[v]
        for off, sa, sb in self.diagonal:
            if d == off:
                if b[u + sa] or b[u + sb]:
                    return None
                return self.hd[u] + self.hd[v]
        raise GeometryError(f"cells {u} and {v} are not 8-neighbours")

    def result(self, field: CostField, cells: list[int], units: int, expansions: int,
               t0_s: float) -> PlanResult:
        """An OK :class:`PlanResult` for a path of padded cells costing ``units``."""
        path = Path(self.centres(cells))
        return PlanResult(PlanStatus.OK, path, field.units_to_m(units), path.length_m,
                          expansions, (time.perf_counter() - t0_s) * 1e3)


def _int_array(a: np.ndarray) -> array:
    """A flat ``array('q')`` copy of an integer numpy array."""
    out = array("q")
    out.frombytes(np.ascontiguousarray(a, dtype=np.int64).tobytes())
    return out


def failed(status: PlanStatus, expansions: int, t0_s: float) -> PlanResult:
    """A PlanResult without a path: infinite cost and length."""
    return PlanResult(status, None, math.inf, math.inf, expansions,
                      (time.perf_counter() - t0_s) * 1e3)


def check_budget(budget_s: float | None, *, required: bool = False) -> float | None:
    """Validate a planning time budget in seconds (None = unlimited unless ``required``).

    Raises InputError for a zero, negative, non-finite or missing-but-required budget.
    """
    if budget_s is None:
        if required:
            raise InputError("planning budget_s is required (a time in seconds > 0)")
        return None
    try:
        b = float(budget_s)
    except (TypeError, ValueError):
        raise InputError(f"planning budget_s = {budget_s!r}: not a number") from None
    if not (math.isfinite(b) and b > 0):
        raise InputError(f"planning budget_s = {budget_s!r}: must be finite and > 0")
    return b
