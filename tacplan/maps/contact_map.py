"""Contact maps — what users plan on — and their versioned file format.

A contact map is a snapshot of the world model: grid geometry, occupancy log-odds, the
memory field ``M`` at ``time_s``, the contact list and metadata (robot, course, date,
config). On disk it is a NumPy ``.npz`` archive (see ``docs/formats.md``):

- ``header``: UTF-8 JSON as a uint8 array — ``format`` = ``"tacplan.contact_map"``,
  ``version``, ``resolution_m``, ``origin`` [x, y], ``shape`` [ny, nx], ``time_s``,
  ``half_life_s``, ``alpha``, ``p_occupied``, ``p_free``, ``metadata`` {…};
- ``logodds``: float64 ``(ny, nx)``; ``memory``: float64 ``(ny, nx)``, finite, ≥ 0;
- ``contacts``: float64 ``(N, 4)`` columns ``t_s, x_m, y_m, force_n``.

Files are read with ``allow_pickle=False`` and every field is validated; errors name the
file and the field. Writes are atomic (temporary file, then rename).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tacplan.atomic import atomic_open
from tacplan.errors import GeometryError, MapFormatError
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import classify, logit

FORMAT_NAME = "tacplan.contact_map"
FORMAT_VERSION = 1
CONTACT_COLUMNS = ("t_s", "x_m", "y_m", "force_n")


@dataclass(eq=False)
class ContactMap:
    """A contact map in memory. Arrays are ``(ny, nx)``; contacts ``(N, 4)``."""

    geometry: GridGeometry
    logodds: np.ndarray
    memory: np.ndarray
    time_s: float
    contacts: np.ndarray
    half_life_s: float
    alpha: float
    p_occupied: float = 0.65
    p_free: float = 0.35
    metadata: dict[str, Any] = field(default_factory=dict)

    def probability(self) -> np.ndarray:
        """Occupancy probability per cell."""
        return 1.0 / (1.0 + np.exp(-self.logodds))

    def state(self) -> np.ndarray:
        """int8 FREE (0) / OCCUPIED (1) / UNKNOWN (-1) per cell."""
        return classify(self.logodds, logit(self.p_occupied), logit(self.p_free))

    def counts(self) -> dict[str, int]:
        """Number of free, occupied and unknown cells."""
        st = self.state()
        return {"free": int(np.count_nonzero(st == 0)),
                "occupied": int(np.count_nonzero(st == 1)),
                "unknown": int(np.count_nonzero(st == -1))}

    def header(self) -> dict[str, Any]:
        """The JSON header written to the file."""
        g = self.geometry
        return {"format": FORMAT_NAME, "version": FORMAT_VERSION,
                "resolution_m": g.resolution_m, "origin": [g.origin_x_m, g.origin_y_m],
                "shape": [g.ny, g.nx], "time_s": self.time_s,
                "half_life_s": self.half_life_s, "alpha": self.alpha,
                "p_occupied": self.p_occupied, "p_free": self.p_free,
                "contact_columns": list(CONTACT_COLUMNS), "metadata": self.metadata}

    def info(self) -> dict[str, Any]:
        """Summary for ``tacplan map info``."""
        g = self.geometry
        return {"shape": [g.ny, g.nx], "resolution_m": g.resolution_m,
                "origin": [g.origin_x_m, g.origin_y_m], "bounds": list(g.bounds),
                "time_s": self.time_s, "contacts": len(self.contacts),
                "memory_max": float(self.memory.max()) if self.memory.size else 0.0,
                "memory_sum": float(self.memory.sum()),
                "half_life_s": self.half_life_s, "alpha": self.alpha,
                "cells": self.counts(), "format_version": FORMAT_VERSION,
                "metadata": self.metadata}

    def query(self, x_m: float, y_m: float) -> dict[str, Any]:
        """The cell containing ``(x_m, y_m)``: memory, occupancy probability, state.

        Raises GeometryError when the point is outside the map.
        """
        ix, iy = self.geometry.world_to_cell(x_m, y_m)
        if not self.geometry.in_bounds(ix, iy):
            raise GeometryError(f"point ({x_m}, {y_m}) is outside the map bounds "
                                f"{tuple(round(b, 6) for b in self.geometry.bounds)}")
        ix, iy = int(ix), int(iy)
        st = int(self.state()[iy, ix])
        return {"cell": [ix, iy], "memory": float(self.memory[iy, ix]),
                "occupancy_p": float(self.probability()[iy, ix]),
                "state": {0: "free", 1: "occupied", -1: "unknown"}[st]}


def save_map(cmap: ContactMap, path: str | Path) -> None:
    """Write ``cmap`` to ``path`` (.npz) atomically."""
    header = np.frombuffer(json.dumps(cmap.header(), sort_keys=True).encode(), dtype=np.uint8)
    with atomic_open(path, "wb") as fh:
        np.savez_compressed(fh, header=header,
                            logodds=np.asarray(cmap.logodds, dtype=np.float64),
                            memory=np.asarray(cmap.memory, dtype=np.float64),
                            contacts=np.asarray(cmap.contacts, dtype=np.float64).reshape(-1, 4))


def _need(h: dict, key: str, path: Path, kind: type | tuple[type, ...]) -> Any:
    if key not in h:
        raise MapFormatError(f"{path}: header field '{key}' is missing")
    v = h[key]
    if isinstance(v, bool) or not isinstance(v, kind):
        raise MapFormatError(f"{path}: header field '{key}' = {v!r} has the wrong type")
    return v


def _finite_number(h: dict, key: str, path: Path, positive: bool = False) -> float:
    v = float(_need(h, key, path, (int, float)))
    if not np.isfinite(v) or (positive and v <= 0):
        raise MapFormatError(f"{path}: header field '{key}' = {v!r} must be finite"
                             + (" and > 0" if positive else ""))
    return v


def load_map(path: str | Path) -> ContactMap:
    """Read and validate a native contact map. Raises MapFormatError naming file and field."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise MapFormatError(f"{path}: no such file") from None
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise MapFormatError(f"{path}: not a readable contact map (.npz): {exc}") from None
    for key in ("header", "logodds", "memory", "contacts"):
        if key not in arrays:
            raise MapFormatError(f"{path}: array '{key}' is missing")
    try:
        h = json.loads(arrays["header"].astype(np.uint8).tobytes().decode())
    except (ValueError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{path}: header is not valid JSON: {exc}") from None
    if not isinstance(h, dict):
        raise MapFormatError(f"{path}: header must be a JSON object")
    if h.get("format") != FORMAT_NAME:
        raise MapFormatError(f"{path}: header field 'format' = {h.get('format')!r}, "
                             f"expected {FORMAT_NAME!r}")
    version = _need(h, "version", path, int)
    if version != FORMAT_VERSION:
        raise MapFormatError(f"{path}: format version {version} is not supported "
                             f"(this tacplan reads version {FORMAT_VERSION})")
    res = _finite_number(h, "resolution_m", path, positive=True)
    origin = _need(h, "origin", path, list)
    shape = _need(h, "shape", path, list)
    if len(origin) != 2 or not all(isinstance(v, int | float) and np.isfinite(v)
                                   for v in origin):
        raise MapFormatError(f"{path}: header field 'origin' = {origin!r} must be 2 numbers")
    if len(shape) != 2 or not all(isinstance(v, int) and v >= 1 for v in shape):
        raise MapFormatError(f"{path}: header field 'shape' = {shape!r} must be 2 integers "
                             ">= 1")
    ny, nx = shape
    for key in ("logodds", "memory"):
        a = arrays[key]
        if a.shape != (ny, nx):
            raise MapFormatError(f"{path}: array '{key}' has shape {a.shape}, header says "
                                 f"{(ny, nx)}")
        if a.dtype.kind != "f":
            raise MapFormatError(f"{path}: array '{key}' has dtype {a.dtype}, expected float")
        if not np.all(np.isfinite(a)):
            raise MapFormatError(f"{path}: array '{key}' holds NaN or inf")
    if np.any(arrays["memory"] < 0):
        raise MapFormatError(f"{path}: array 'memory' holds negative values")
    contacts = arrays["contacts"]
    if contacts.ndim != 2 or contacts.shape[1] != 4 or contacts.dtype.kind != "f":
        raise MapFormatError(f"{path}: array 'contacts' has shape {contacts.shape}, "
                             "expected (N, 4) float")
    p_occ = _finite_number(h, "p_occupied", path)
    p_free = _finite_number(h, "p_free", path)
    if not 0 < p_free < 0.5 < p_occ < 1:
        raise MapFormatError(f"{path}: header fields 'p_free' = {p_free}, 'p_occupied' = "
                             f"{p_occ}: need 0 < p_free < 0.5 < p_occupied < 1")
    metadata = h.get("metadata", {})
    if not isinstance(metadata, dict):
        raise MapFormatError(f"{path}: header field 'metadata' must be an object")
    geom = GridGeometry(res, float(origin[0]), float(origin[1]), nx, ny)
    return ContactMap(geometry=geom, logodds=arrays["logodds"].astype(np.float64),
                      memory=arrays["memory"].astype(np.float64),
                      time_s=_finite_number(h, "time_s", path), contacts=contacts,
                      half_life_s=_finite_number(h, "half_life_s", path, positive=True),
                      alpha=_finite_number(h, "alpha", path, positive=True),
                      p_occupied=p_occ, p_free=p_free, metadata=metadata)


def load_any(path: str | Path) -> ContactMap:
    """Load a native ``.npz`` contact map or a ROS map_server ``.yaml`` map by extension."""
    path = Path(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        from tacplan.maps.ros_map import load_ros_map

        return load_ros_map(path)
    return load_map(path)


def save_any(cmap: ContactMap, path: str | Path) -> None:
    """Write a native ``.npz`` or a ROS ``.yaml`` (+ ``.pgm``) map by extension."""
    path = Path(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        from tacplan.maps.ros_map import save_ros_map

        save_ros_map(cmap, path)
    elif path.suffix.lower() == ".npz":
        save_map(cmap, path)
    else:
        raise MapFormatError(f"{path}: unknown map extension {path.suffix!r} "
                             "(use .npz or .yaml)")
