"""Replaying a recorded run: the world model rebuilt exactly as the robot learned it.

The log holds every tactile sample and the odometry pose of every tick; feeding them to a
:class:`~tacplan.maps.world.WorldModel` built from the run's own resolved config (recorded
in the log's metadata) gives the same map, tick by tick, as the robot had. The grid is the
one of the run's ``/memory`` snapshots (else the poses' extent plus the ray horizon).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from tacplan.config import DEFAULT, Config, loads_config
from tacplan.errors import InputError
from tacplan.logs import LogData, read_log
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, TactileSample


def log_config(log: LogData) -> Config:
    """The resolved config recorded with the run (the defaults if it holds none)."""
    meta = log.meta()
    if meta is None or not meta.config_toml:
        return DEFAULT
    return loads_config(meta.config_toml, f"{log.path}: recorded config")


def log_geometry(log: LogData, config: Config) -> GridGeometry:
    """The run's grid: that of its first ``/memory`` snapshot, else the odometry poses'
    extent plus the ray horizon and half a metre."""
    grids = log.grids()
    if grids:
        g = grids[0]
        ny, nx = next(iter(g.layers.values())).shape
        return GridGeometry(g.resolution_m, g.origin_x_m, g.origin_y_m, nx, ny)
    poses = log.poses("/odom")
    if len(poses) == 0:
        raise InputError(f"{log.path}: no /odom poses and no /memory grid to size the map")
    m = config.rays.horizon_m + 0.5
    return GridGeometry.from_bounds(poses[:, 1].min() - m, poses[:, 2].min() - m,
                                    poses[:, 1].max() + m, poses[:, 2].max() + m,
                                    config.grid.resolution_m)


def ticks(log: LogData) -> Iterator[tuple[Pose2, float, list[TactileSample]]]:
    """(odometry pose, its time, the samples since the previous pose) for every tick."""
    odom = log.messages.get("/odom", [])
    samples = log.tactile_samples()
    if not odom:
        raise InputError(f"{log.path}: the log has no /odom topic to replay")
    k = 0
    for m in odom:
        t = m["t_s"]
        batch = []
        while k < len(samples) and samples[k].t_s <= t + 1e-9:
            batch.append(samples[k])
            k += 1
        yield Pose2(m["x_m"], m["y_m"], m["yaw_rad"]), t, batch


def replay_world(path: str | Path, until_s: float = math.inf) -> tuple[WorldModel, LogData]:
    """The world model at the end of a recorded run (or at ``until_s``)."""
    log = read_log(path)
    config = log_config(log)
    world = WorldModel(config, log_geometry(log, config))
    for pose, t, batch in ticks(log):
        if t > until_s:
            break
        world.update(pose, batch)
        if not batch:
            world.advance(t)
    return world, log


def final_grid_matches(world: WorldModel, log: LogData, atol: float = 1e-4) -> bool:
    """Whether the replayed memory equals the run's last ``/memory`` snapshot taken at the
    world's time (float32 in the log)."""
    grids = [g for g in log.grids() if abs(g.t_s - world.t_s) < 1e-9]
    if not grids:
        return False
    return bool(np.allclose(grids[-1].layers["memory"], world.memory.values(), atol=atol))
