"""Log-odds occupancy: evidence from touch, with a third state for the unknown.

Each cell holds ``l = log(p / (1 - p))``, 0 when nothing is known. Contacts raise it
(``l_hit``), the area the tentacle swept without contact lowers it (``l_swept``), and so does
the ground the robot's body stood on (``l_footprint``); values are clamped to
``[l_min, l_max]``. The state of a cell is OCCUPIED when ``p > p_occupied``, FREE when
``p < p_free`` and UNKNOWN otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from tacplan.config import OccupancyConfig

FREE = np.int8(0)
OCCUPIED = np.int8(1)
UNKNOWN = np.int8(-1)


def logit(p: float) -> float:
    """``log(p / (1 - p))`` for a probability in (0, 1)."""
    return math.log(p / (1.0 - p))


class Occupancy:
    """A log-odds occupancy array of shape ``(ny, nx)`` with clamped updates."""

    def __init__(self, shape: tuple[int, int], cfg: OccupancyConfig,
                 logodds: np.ndarray | None = None) -> None:
        self.cfg = cfg
        self.l_occupied = logit(cfg.p_occupied)
        self.l_free = logit(cfg.p_free)
        # One spare cell past the end (always 0 = unknown) is the sentinel that vectorised
        # ray sampling points off-grid samples at; ``logodds`` is a view of the rest.
        size = shape[0] * shape[1]
        self._store = np.zeros(size + 1, dtype=np.float64)
        self.logodds = self._store[:size].reshape(shape)
        if logodds is not None:
            self.logodds[...] = np.clip(np.asarray(logodds, dtype=np.float64).reshape(shape),
                                        cfg.l_min, cfg.l_max)

    @property
    def padded_flat(self) -> np.ndarray:
        """Flat log-odds with the off-grid sentinel (value 0) at index ``size``."""
        return self._store

    def window(self, jy: np.ndarray, jx: np.ndarray) -> np.ndarray:
        """Log-odds at rows ``jy`` × columns ``jx`` (1-D cell indices, which may leave the
        grid): ``(len(jy), len(jx))``, 0 (unknown) off the grid."""
        ny, nx = self.logodds.shape
        sub = self.logodds[np.ix_(np.clip(jy, 0, ny - 1), np.clip(jx, 0, nx - 1))]
        inside = ((jy >= 0) & (jy < ny))[:, None] & ((jx >= 0) & (jx < nx))[None, :]
        return np.where(inside, sub, 0.0)

    def add(self, flat_cells: np.ndarray, delta: float, unique: bool = False) -> np.ndarray:
        """Add ``delta`` once to each listed cell (duplicates count once), clamped.

        ``unique=True`` promises the cells are already distinct (skips a sort). Returns the
        flat indices whose value actually changed.
        """
        cells = np.asarray(flat_cells, dtype=np.int64)
        if not unique:
            cells = np.unique(cells)
        if cells.size == 0:
            return cells
        flat = self._store
        old = flat[cells]
        new = np.clip(old + delta, self.cfg.l_min, self.cfg.l_max)
        flat[cells] = new
        return cells[new != old]

    def add_one(self, cell: int, delta: float) -> bool:
        """Add ``delta`` to one cell, clamped; True when its value changed."""
        flat = self._store
        old = float(flat[cell])
        new = min(max(old + delta, self.cfg.l_min), self.cfg.l_max)
        flat[cell] = new
        return new != old

    def probability(self) -> np.ndarray:
        """Occupancy probability of every cell."""
        return 1.0 / (1.0 + np.exp(-self.logodds))

    def state(self) -> np.ndarray:
        """int8 array of FREE (0), OCCUPIED (1) and UNKNOWN (-1)."""
        return classify(self.logodds, self.l_occupied, self.l_free)

    def counts(self) -> dict[str, int]:
        """Number of free, occupied and unknown cells."""
        st = self.state()
        return {"free": int(np.count_nonzero(st == FREE)),
                "occupied": int(np.count_nonzero(st == OCCUPIED)),
                "unknown": int(np.count_nonzero(st == UNKNOWN))}


def classify(logodds: np.ndarray, l_occupied: float, l_free: float) -> np.ndarray:
    """Trinary state of log-odds values given the occupied and free log-odds thresholds."""
    st = np.full(np.shape(logodds), UNKNOWN, dtype=np.int8)
    st[logodds > l_occupied] = OCCUPIED
    st[logodds < l_free] = FREE
    return st
