"""The decaying tactile memory of paper §4.3, with O(1) decay per tick.

The rule is exactly ``M_{t+1}(x) = (1 − ρ) M_t(x) + α·1{contact at x}`` with
``ρ = 1 − 2^(−dt/T½)`` for a tick of ``dt`` seconds and half-life ``T½``: first the decay,
then α once per contacted cell. The field is stored as ``M = s·raw`` with a global scale
``s``: decay multiplies ``s`` only, a contact adds ``α / s`` to ``raw``. When ``s`` drops
below ``renormalise_below`` it is folded into ``raw`` (one O(cells) pass, rare: every
``log2(1/renormalise_below)`` half-lives, ~100 half-lives by default).

Under constant contact a cell approaches ``α/ρ`` from below and never exceeds it.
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


class TactileMemory:
    """``M_t(x)`` on a grid of ``shape``; ``t_s`` is the time the field refers to."""

    def __init__(self, shape: tuple[int, int], cfg: MemoryConfig, t_s: float = 0.0) -> None:
        self.cfg = cfg
        # Storage has one spare sentinel cell past the end (always 0) for off-grid samples.
        size = shape[0] * shape[1]
        self._store = np.zeros(size + 1, dtype=np.float64)
        self._flat = self._store[:size]
        self._raw = self._flat.reshape(shape)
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
            self._scale = 1.0
            self.renormalisations += 1
        if contact_cells is None:
            return
        if isinstance(contact_cells, int | np.integer):
            self._flat[contact_cells] += self.cfg.alpha / self._scale
        elif len(contact_cells):
            cells = np.unique(np.asarray(contact_cells, dtype=np.int64))
            self._flat[cells] += self.cfg.alpha / self._scale

    def scale_cells(self, flat_cells: np.ndarray, factor: float) -> None:
        """Multiply the listed cells by ``factor`` (sweep clearing: cells touched free)."""
        if len(flat_cells):
            self._flat[np.unique(np.asarray(flat_cells, dtype=np.int64))] *= factor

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

    def max(self) -> float:
        """Largest value of ``M``."""
        return float(self._raw.max()) * self._scale

    def sum(self) -> float:
        """Sum of ``M`` over all cells (per cell, not per square metre)."""
        return float(self._raw.sum()) * self._scale
