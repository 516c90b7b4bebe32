"""Building contact maps: from a contact CSV, and from a live world model.

The CSV has a header row with columns ``t_s, x_m, y_m`` (world frame, seconds and metres)
and optionally ``force_n``; extra columns are ignored. Contacts are applied on the tick
grid of ``tick_hz`` (83 Hz): a contact at ``t`` lands on the first tick ``t_k ≥ t``,
``t_k = t_0 + k/tick_hz`` with ``t_0`` the first contact's time; the memory then decays to
the report time ``at_s`` (default: the last contact). Contacts after ``at_s`` have not
happened yet and are left out; contacts outside the bounds are counted and dropped.
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tacplan import __version__
from tacplan.config import Config
from tacplan.errors import ContactCsvError, InputError
from tacplan.maps.contact_map import ContactMap
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel

REQUIRED = ("t_s", "x_m", "y_m")


@dataclass(frozen=True, slots=True, eq=False)
class ContactTable:
    """Contacts read from a CSV: arrays of equal length, sorted by time."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    force_n: np.ndarray


@dataclass(frozen=True, slots=True)
class BuildReport:
    """What a build did with the contacts it was given."""

    applied: int
    dropped_outside: int
    after_report_time: int
    ticks: int


def read_contacts_csv(path: str | Path) -> ContactTable:
    """Read and validate a contact CSV. Raises ContactCsvError naming file, line and column."""
    path = Path(path)
    if not path.is_file():
        raise ContactCsvError(f"{path}: no such file")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise ContactCsvError(f"{path}: empty file (expected a header row "
                                  f"{','.join(REQUIRED)}[,force_n])") from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise ContactCsvError(f"{path}: line 1: {exc}") from None
        names = [h.strip() for h in header]
        missing = [c for c in REQUIRED if c not in names]
        if missing:
            raise ContactCsvError(f"{path}: missing column(s) {', '.join(missing)} "
                                  f"(header is {','.join(names)!r})")
        cols = {c: names.index(c) for c in (*REQUIRED, "force_n") if c in names}
        rows: list[list[float]] = []
        try:
            for row in reader:
                line = reader.line_num
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) < len(names):
                    raise ContactCsvError(f"{path}: line {line}: {len(row)} fields, header has "
                                          f"{len(names)}")
                vals = []
                for c, k in cols.items():
                    text = row[k].strip()
                    try:
                        v = float(text)
                    except ValueError:
                        raise ContactCsvError(f"{path}: line {line}: column {c} = {text!r} is "
                                              "not a number") from None
                    if not math.isfinite(v):
                        raise ContactCsvError(f"{path}: line {line}: column {c} = {text!r} is "
                                              "not finite")
                    vals.append(v)
                rows.append(vals)
        except (csv.Error, UnicodeDecodeError) as exc:
            raise ContactCsvError(f"{path}: line {reader.line_num}: {exc}") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(cols))
    keys = list(cols)
    t = data[:, keys.index("t_s")]
    order = np.argsort(t, kind="stable")
    force = data[:, keys.index("force_n")] if "force_n" in cols else np.zeros(len(t))
    if np.any(force < 0):
        bad = int(np.flatnonzero(force < 0)[0])
        raise ContactCsvError(f"{path}: data row {bad + 1}: column force_n = {force[bad]} is "
                              "negative")
    return ContactTable(t[order], data[order, keys.index("x_m")],
                        data[order, keys.index("y_m")], force[order])


def contact_map_from_world(world: WorldModel, metadata: dict | None = None) -> ContactMap:
    """Snapshot a world model as a contact map (memory at the model's current time)."""
    cs = world.contacts
    contacts = np.array([[c.t_s, c.x_m, c.y_m, c.force_n] for c in cs],
                        dtype=np.float64).reshape(-1, 4)
    meta = {"created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "tacplan_version": __version__, "config_digest": world.config.digest()}
    meta.update(metadata or {})
    cfg = world.config
    return ContactMap(geometry=world.geometry, logodds=world.occupancy.logodds.copy(),
                      memory=world.memory.values(), time_s=world.memory.t_s,
                      contacts=contacts, half_life_s=cfg.memory.half_life_s,
                      alpha=cfg.memory.alpha, p_occupied=cfg.occupancy.p_occupied,
                      p_free=cfg.occupancy.p_free, metadata=meta)


def build_from_contacts(table: ContactTable, config: Config,
                        bounds: tuple[float, float, float, float] | None = None,
                        at_s: float | None = None, metadata: dict | None = None
                        ) -> tuple[ContactMap, BuildReport]:
    """Apply the contacts on the tick grid and snapshot the map at ``at_s``."""
    if len(table.t_s) == 0 and bounds is None:
        raise InputError("no contacts and no --bounds: cannot size the map")
    res = config.grid.resolution_m
    if bounds is None:
        m = config.grid.margin_m
        bounds = (float(table.x_m.min()) - m, float(table.y_m.min()) - m,
                  float(table.x_m.max()) + m, float(table.y_m.max()) + m)
        # a single contact (or a line) still gets a finite area
        bounds = (bounds[0], bounds[1], max(bounds[2], bounds[0] + res),
                  max(bounds[3], bounds[1] + res))
    geom = GridGeometry.from_bounds(*bounds, resolution_m=res)
    dt = 1.0 / config.robot.tick_hz
    t0 = float(table.t_s[0]) if len(table.t_s) else 0.0
    t_end = float(table.t_s[-1]) if len(table.t_s) else 0.0
    at = t_end if at_s is None else float(at_s)
    if not math.isfinite(at):
        raise InputError(f"--at-s = {at_s!r}: must be finite")
    world = WorldModel(config, geom, t_s=t0)
    keep = table.t_s <= at
    later = int(np.count_nonzero(~keep))
    t, x, y, f = table.t_s[keep], table.x_m[keep], table.y_m[keep], table.force_n[keep]
    ticks = np.ceil((t - t0) / dt - 1e-9).astype(np.int64)
    dropped = 0
    n_ticks = 0
    if len(ticks):
        bounds_idx = np.flatnonzero(np.diff(ticks)) + 1
        starts = np.concatenate(([0], bounds_idx))
        ends = np.concatenate((bounds_idx, [len(ticks)]))
        # Between contact ticks nothing but decay happens; 2^(−k·dt/T½) over k ticks is
        # one multiplication of the memory's scale, identical to k single-tick decays.
        for s, e in zip(starts, ends, strict=True):
            k = int(ticks[s])
            dropped += world.add_contact_points(t0 + k * dt, x[s:e], y[s:e], f[s:e])
            n_ticks = k + 1
    world.advance(at)
    meta = {"source": "contact_csv"}
    meta.update(metadata or {})
    cmap = contact_map_from_world(world, meta)
    cmap.time_s = at
    return cmap, BuildReport(applied=len(t) - dropped, dropped_outside=dropped,
                             after_report_time=later, ticks=n_ticks)
