"""The decaying tactile memory of paper §4.3, with O(1) decay per tick.

The rule is exactly ``M_{t+1}(x) = (1 − ρ) M_t(x) + α·1{contact at x}`` with
``ρ = 1 − 2^(−dt/T½)`` for a tick of ``dt`` seconds and half-life ``T½``: first the decay,
then α once per contacted cell. The field is stored as ``M = s·raw`` with a global scale
``s``: decay multiplies ``s`` only, a contact adds ``α / s`` to ``raw``. When ``s`` drops
below ``renormalise_below`` it is folded into ``raw`` (one O(cells) pass, rare: every
``log2(1/renormalise_below)`` half-lives, ~100 half-lives by default).

Under constant contact a cell approaches ``α/ρ`` from below and never exceeds it.

**Strip field.** With ``strip_radius_cells = r > 0`` the memory also keeps
``B = M ∗ K``, ``K`` the indicator of the disk of radius ``r`` cells (the cells whose centres
lie within ``r·h`` of the centre cell's): ``B(c) = Σ_{|c' − c| ≤ r} M(c')``, clipped to the
grid. ``B`` is linear in ``M``, so it is stored as ``s·raw_B`` with the same scale ``s`` and
decays for free; a contact adding α at ``c`` adds α at every cell of the disk around ``c``
(precomputed offsets: O(disk) per contact). Sweep clearing (:meth:`TactileMemory.scale_cells`)
recomputes ``B`` exactly from ``M`` on the bounding box of the scaled cells grown by ``r``
(O(box·disk), not incremental, so no rounding drift and never a negative value);
:meth:`TactileMemory.set_values` recomputes the whole of it. The ray integral of ``B`` is the
body-wide strip integral used by M3 (:mod:`tacplan.maps.world`).
"""

from __future__ import annotations

import math

import numpy as np

from tacplan.config import MemoryConfig


def decay_factor(dt_s: float, half_life_s: float) -> float:
    """``1 − ρ = 2^(−dt/T½)``: what one tick of ``dt_s`` multiplies the memory by."""
    return 2.0 ** (-dt_s / half_life_s)


def rho(dt_s: float, half_life_s: float) -> float:
    """The per-tick decay ``ρ = 1 − 2^(−dt/T½)`` of the paper's update rule."""
    return -math.expm1(-dt_s * math.log(2.0) / half_life_s)


def disk_offsets(radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Row and column offsets ``(dy, dx)`` of the cells with ``dx² + dy² ≤ r²`` (r in cells),
    the centre included; empty for ``r < 0``."""
    if radius_cells < 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    k = math.floor(radius_cells + 1e-9)
    dy, dx = np.mgrid[-k:k + 1, -k:k + 1]
    keep = (dx * dx + dy * dy) <= radius_cells * radius_cells * (1 + 1e-12) + 1e-9
    return dy[keep].astype(np.int64), dx[keep].astype(np.int64)


class TactileMemory:
    """``M_t(x)`` on a grid of ``shape``; ``t_s`` is the time the field refers to.

    ``strip_radius_cells > 0`` also keeps the strip field ``B = M ∗ disk`` (module
    docstring); 0 keeps none (:attr:`has_strip` False).
    """

    def __init__(self, shape: tuple[int, int], cfg: MemoryConfig, t_s: float = 0.0,
                 strip_radius_cells: float = 0.0) -> None:
        self.cfg = cfg
        # Storage has one spare sentinel cell past the end (always 0) for off-grid samples.
        size = shape[0] * shape[1]
        self._store = np.zeros(size + 1, dtype=np.float64)
        self._flat = self._store[:size]
        self._raw = self._flat.reshape(shape)
        self.strip_radius_cells = float(strip_radius_cells) if strip_radius_cells > 0 else 0.0
        self._bstore: np.ndarray | None = None
        if self.strip_radius_cells > 0:
            self._bstore = np.zeros(size + 1, dtype=np.float64)
            self._bflat = self._bstore[:size]
            self._braw = self._bflat.reshape(shape)
            self._dy, self._dx = disk_offsets(self.strip_radius_cells)
            self._k = int(max(np.abs(self._dy).max(), np.abs(self._dx).max()))
            self._dflat = self._dy * shape[1] + self._dx
        self._scale = 1.0
        self.t_s = float(t_s)
        self.renormalisations = 0
        self._last_dt = math.nan
        self._last_factor = 1.0

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(ny, nx)``."""
        return self._raw.shape

    def step(self, dt_s: float, contact_cells: np.ndarray | int | None = None) -> None:
        """Advance one tick of ``dt_s``: decay everything, then add α at each contacted cell.

        ``contact_cells`` is one flat index or an array of them; a cell contacted several
        times in one tick still receives α once (the indicator of the paper's rule).
        """
        if dt_s != self._last_dt:
            if dt_s < 0 or not math.isfinite(dt_s):
                raise ValueError(f"memory step dt_s = {dt_s!r}: must be finite and >= 0")
            self._last_dt = dt_s
            self._last_factor = decay_factor(dt_s, self.cfg.half_life_s)
        self._scale *= self._last_factor
        self.t_s += dt_s
        if self._scale < self.cfg.renormalise_below:
            self._raw *= self._scale
            if self._bstore is not None:
                self._braw *= self._scale
            self._scale = 1.0
            self.renormalisations += 1
        if contact_cells is None:
            return
        if isinstance(contact_cells, int | np.integer):
            a = self.cfg.alpha / self._scale
            self._flat[contact_cells] += a
            if self._bstore is not None:
                self._strip_add(int(contact_cells), a)
        elif len(contact_cells):
            cells = np.unique(np.asarray(contact_cells, dtype=np.int64))
            a = self.cfg.alpha / self._scale
            self._flat[cells] += a
            if self._bstore is not None:
                if len(cells) == 1:
                    self._strip_add(int(cells[0]), a)
                else:
                    np.add.at(self._bflat, self._disk_cells(cells), a)

    def _disk_cells(self, cells: np.ndarray) -> np.ndarray:
        """Flat indices of every in-grid cell of the disks around ``cells`` (with repeats
        where disks overlap)."""
        ny, nx = self._raw.shape
        rr = (cells // nx)[:, None] + self._dy
        cc = (cells % nx)[:, None] + self._dx
        ok = (rr >= 0) & (rr < ny) & (cc >= 0) & (cc < nx)
        return (rr * nx + cc)[ok]

    def _strip_add(self, cell: int, a: float) -> None:
        """Add ``a`` to raw B over the disk around one cell (no repeats within one disk)."""
        ny, nx = self._raw.shape
        r, c = divmod(cell, nx)
        k = self._k
        if k <= r < ny - k and k <= c < nx - k:
            self._bflat[cell + self._dflat] += a
        else:
            self._bflat[self._disk_cells(np.array([cell], dtype=np.int64))] += a

    def _strip_recompute(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Recompute raw B exactly from raw M on rows ``r0:r1``, columns ``c0:c1``."""
        ny, nx = self._raw.shape
        k = self._k
        src = np.zeros((r1 - r0 + 2 * k, c1 - c0 + 2 * k))
        sr0, sr1, sc0, sc1 = max(r0 - k, 0), min(r1 + k, ny), max(c0 - k, 0), min(c1 + k, nx)
        src[sr0 - (r0 - k):sr1 - (r0 - k), sc0 - (c0 - k):sc1 - (c0 - k)] = \
            self._raw[sr0:sr1, sc0:sc1]
        h, w = r1 - r0, c1 - c0
        out = np.zeros((h, w))
        for dy, dx in zip(self._dy.tolist(), self._dx.tolist(), strict=True):
            out += src[k + dy:k + dy + h, k + dx:k + dx + w]
        self._braw[r0:r1, c0:c1] = out

    def scale_cells(self, flat_cells: np.ndarray, factor: float) -> None:
        """Multiply the listed cells by ``factor`` (sweep clearing: cells touched free).

        With the strip field on, B is then recomputed exactly from M on the cells' bounding
        box grown by the disk radius (every cell whose disk holds a scaled cell).
        """
        if len(flat_cells):
            cells = np.unique(np.asarray(flat_cells, dtype=np.int64))
            self._flat[cells] *= factor
            if self._bstore is not None:
                ny, nx = self._raw.shape
                rows, cols = cells // nx, cells % nx
                k = self._k
                self._strip_recompute(max(int(rows.min()) - k, 0),
                                      min(int(rows.max()) + k + 1, ny),
                                      max(int(cols.min()) - k, 0),
                                      min(int(cols.max()) + k + 1, nx))

    def at(self, flat_cells: np.ndarray) -> np.ndarray:
        """``M`` at the listed flat cells."""
        return self._flat[flat_cells] * self._scale

    @property
    def raw_flat(self) -> np.ndarray:
        """The stored field (flat view) — multiply by :attr:`scale` for ``M``."""
        return self._flat

    @property
    def padded_flat(self) -> np.ndarray:
        """The stored field with the off-grid sentinel (value 0) at index ``size``."""
        return self._store

    @property
    def has_strip(self) -> bool:
        """Whether the strip field B is kept (``strip_radius_cells > 0``)."""
        return self._bstore is not None

    @property
    def strip_padded_flat(self) -> np.ndarray:
        """Stored B (× :attr:`scale` for B) with the off-grid sentinel 0 at index ``size``;
        raises ValueError when B is not kept."""
        if self._bstore is None:
            raise ValueError("the strip field is off (strip_radius_cells = 0)")
        return self._bstore

    def strip_values(self) -> np.ndarray:
        """A copy of the whole strip field ``B = M ∗ disk`` (O(cells); raises ValueError when
        B is not kept)."""
        if self._bstore is None:
            raise ValueError("the strip field is off (strip_radius_cells = 0)")
        return self._braw * self._scale

    @property
    def scale(self) -> float:
        """The global scale factor ``s`` with ``M = s·raw``."""
        return self._scale

    def values(self) -> np.ndarray:
        """A copy of the whole field ``M`` (O(cells): for snapshots, not for the tick)."""
        return self._raw * self._scale

    def set_values(self, values: np.ndarray, t_s: float) -> None:
        """Replace the field (a loaded map); values must be finite and >= 0."""
        v = np.asarray(values, dtype=np.float64).reshape(self._raw.shape)
        self._raw[...] = v
        self._scale = 1.0
        self.t_s = float(t_s)
        if self._bstore is not None:
            self._strip_recompute(0, self._raw.shape[0], 0, self._raw.shape[1])

    def max(self) -> float:
        """Largest value of ``M``."""
        return float(self._raw.max()) * self._scale

    def sum(self) -> float:
        """Sum of ``M`` over all cells (per cell, not per square metre)."""
        return float(self._raw.sum()) * self._scale
