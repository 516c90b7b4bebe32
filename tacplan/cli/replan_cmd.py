"""``tacplan replan LOG``: replay a recorded run's contact stream through the global planners.

The world model is rebuilt as the robot learned it — the run's own resolved config (from the
log's metadata), the logged tactile samples applied at the logged odometry poses
(:mod:`tacplan.experiments.replay`). After every tick that changed the cost field (the
world model lists its changed cells, :meth:`CostField.updated` turns them into the cells
whose costs changed) each planner adopts the change and replans from the logged pose to
the goal: T-D* Lite repairing its search (Koenig & Likhachev 2002) and A* from scratch, on
the same stream. Reported per planner: the replan-time distribution (update + plan, ms:
p50/p95/p99/max), outcomes, and path switches.

**Path switch.** A replan switches path when its path and the previous path's remainder
(from the vertex nearest the robot on) are more than ``switch_cells`` cells apart in the
discrete Hausdorff distance over their vertices (cell centres, so exact to half a cell):
the robot would be sent along a route at least that far from the one it followed. Both
paths must exist; gaining or losing a path is counted apart (``lost``).

Exit codes: 0 when every planner replanned at least once, 2 for bad input (a missing,
non-MCAP or unreadable file, a log without ``/tactile`` or ``/odom``), one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.distance import directed_hausdorff

from tacplan.cli.map_cmd import parse_floats
from tacplan.config import Config
from tacplan.errors import InputError
from tacplan.experiments.replay import log_config, ticks
from tacplan.logs import LogData, read_log
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.protocol import make_planner
from tacplan.types import PlanResult

log = logging.getLogger(__name__)

REPLANNERS = ("dstar", "astar")
SWITCH_CELLS = 2.0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``replan`` subcommand."""
    p = sub.add_parser("replan", help="replay a run log's contact stream through D* Lite "
                                      "and A*: replan times and path switches")
    p.add_argument("log", metavar="LOG", help="an MCAP run log written by tacplan")
    p.add_argument("--planner", choices=(*REPLANNERS, "both"), default="both",
                   help="replan with one planner only (default: both, side by side)")
    p.add_argument("--goal", metavar="X,Y",
                   help="goal (m, odometry frame; default: the last logged odometry position)")
    p.add_argument("--switch-cells", type=float, default=SWITCH_CELLS, metavar="K",
                   help=f"path-switch tolerance, Hausdorff distance in cells "
                        f"(default {SWITCH_CELLS:g})")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_replan)


@dataclass(slots=True)
class PlannerStream:
    """One planner's figures over a replayed stream (times in ms)."""

    name: str
    times_ms: list[float] = field(default_factory=list)
    statuses: dict[str, int] = field(default_factory=dict)
    switches: int = 0
    lost: int = 0
    expansions: int = 0
    _last: np.ndarray | None = None

    def add(self, result: PlanResult, wall_ms: float, robot_xy: tuple[float, float],
            tol_m: float) -> None:
        """Record one replan: its time, status and whether its path switched."""
        self.times_ms.append(wall_ms)
        self.statuses[result.status.value] = self.statuses.get(result.status.value, 0) + 1
        self.expansions += result.expansions
        new = result.path.points if result.path is not None else None
        if (new is None) != (self._last is None) and self.times_ms[:-1]:
            self.lost += 1
        elif new is not None and self._last is not None and \
                path_distance_m(self._last, new, robot_xy) > tol_m:
            self.switches += 1
        self._last = new

    def summary(self) -> dict:
        """The JSON figures of this planner."""
        t = np.asarray(self.times_ms)
        pct = (lambda q: float(np.percentile(t, q))) if t.size else (lambda q: None)
        return {"replans": int(t.size), "p50_ms": pct(50), "p95_ms": pct(95),
                "p99_ms": pct(99), "max_ms": float(t.max()) if t.size else None,
                "total_ms": float(t.sum()), "switches": self.switches, "lost": self.lost,
                "expansions": self.expansions, "statuses": dict(sorted(self.statuses.items()))}


def path_distance_m(old: np.ndarray, new: np.ndarray, robot_xy: tuple[float, float]) -> float:
    """Discrete Hausdorff distance (m) between ``new`` and the part of ``old`` from its
    vertex nearest the robot on (the part the robot has not yet walked)."""
    d = np.hypot(old[:, 0] - robot_xy[0], old[:, 1] - robot_xy[1])
    rest = old[int(np.argmin(d)):]
    return max(directed_hausdorff(rest, new)[0], directed_hausdorff(new, rest)[0])


def replay_geometry(data: LogData, config: Config) -> GridGeometry:
    """The run's grid: that of its first ``/memory`` snapshot, else the extent of the
    odometry poses and contacts plus the ray horizon and the config's grid margin."""
    grids = data.grids()
    if grids:
        g = grids[0]
        ny, nx = next(iter(g.layers.values())).shape
        return GridGeometry(g.resolution_m, g.origin_x_m, g.origin_y_m, nx, ny)
    pts = data.poses("/odom")[:, 1:3]
    contacts = data.contacts()
    if contacts:
        pts = np.vstack([pts, [(c.x_m, c.y_m) for c in contacts]])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        raise InputError(f"{data.path}: no /odom poses or contacts to size the map")
    m = config.rays.horizon_m + config.grid.margin_m
    return GridGeometry.from_bounds(pts[:, 0].min() - m, pts[:, 1].min() - m,
                                    pts[:, 0].max() + m, pts[:, 1].max() + m,
                                    config.grid.resolution_m)


def cost_params(config: Config) -> CostParams:
    """The layered stack's cost-field parameters (``[layered]``)."""
    lc = config.layered
    return CostParams(memory_weight=lc.memory_weight, memory_ref=lc.memory_ref,
                      inflation_m=lc.inflation_m, unknown_policy=lc.unknown)


def replan_log(path: str, planners: tuple[str, ...] = REPLANNERS,
               goal_xy: tuple[float, float] | None = None,
               switch_cells: float = SWITCH_CELLS) -> dict:
    """Replay the run log at ``path`` (see the module doc); returns the report as a dict.

    Raises InputError naming the file for a log that cannot be replayed.
    """
    if not (math.isfinite(switch_cells) and switch_cells >= 0):
        raise InputError(f"--switch-cells {switch_cells!r}: must be finite and >= 0")
    data = read_log(path)
    if not data.count("/tactile"):
        raise InputError(f"{path}: no /tactile messages (not a tacplan run log, or "
                         "truncated before its first complete chunk)")
    if not data.count("/odom"):
        raise InputError(f"{path}: no /odom messages to replay the tactile samples at")
    config = log_config(data)
    geom = replay_geometry(data, config)
    odom = data.messages["/odom"]
    goal = goal_xy if goal_xy is not None else (float(odom[-1]["x_m"]),
                                                float(odom[-1]["y_m"]))
    if not (geom.in_bounds(*geom.world_to_cell(goal[0], goal[1]))):
        x0, y0, x1, y1 = geom.bounds
        raise InputError(f"goal ({goal[0]:g}, {goal[1]:g}) is outside the replayed map "
                         f"[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] m")
    world = WorldModel(config, geom, t_s=float(odom[0]["t_s"]))
    field_ = CostField(geom, world.occupancy.state(), world.memory.values(),
                       cost_params(config), version=world.version)
    seen = world.version
    runs = {name: make_planner(name, field_) for name in planners}
    streams = {name: PlannerStream(name) for name in planners}
    tol_m = switch_cells * geom.resolution_m
    n_ticks = n_changes = mismatches = 0
    field_ms = 0.0
    first = True
    for pose, t, batch in ticks(data):
        n_ticks += 1
        world.update(pose, batch)
        if not batch:
            world.advance(t)
        changed = np.empty(0, np.int64)
        if world.version != seen:
            t0 = time.perf_counter()
            cells = world.changed_since(seen)
            seen = world.version
            field_, changed = field_.updated(cells, world.occupancy.state(),
                                             world.memory.values(), version=seen)
            field_ms += (time.perf_counter() - t0) * 1e3
        if changed.size == 0 and not first:
            continue  # the cost field did not change: nothing to replan
        n_changes += 0 if first else 1
        first = False
        robot = (pose.x_m, pose.y_m)
        if not (geom.in_bounds(*geom.world_to_cell(robot[0], robot[1]))):
            continue
        costs = []
        for name, planner in runs.items():
            t0 = time.perf_counter()
            planner.update(field_, changed)
            res = planner.plan(robot, goal)
            streams[name].add(res, (time.perf_counter() - t0) * 1e3, robot, tol_m)
            costs.append(res.cost)
        if len(costs) == 2 and costs[0] != costs[1]:
            mismatches += 1
            log.warning("%s: t = %.3f s: D* Lite cost %r != A* cost %r", path, t, *costs)
    if not any(s.times_ms for s in streams.values()):
        raise InputError(f"{path}: the robot never stood on the replayed map; nothing to plan")
    out = {"file": str(path), "finished": data.finished, "goal": [goal[0], goal[1]],
           "grid": {"resolution_m": geom.resolution_m, "origin": [geom.origin_x_m,
                                                                  geom.origin_y_m],
                    "nx": geom.nx, "ny": geom.ny},
           "ticks": n_ticks, "map_changes": n_changes, "field_update_ms": field_ms,
           "switch_definition": f"Hausdorff distance > {switch_cells:g} cells "
                                f"({tol_m:g} m) between the new path and the old one's "
                                "remainder from the robot",
           "cost_mismatches": mismatches,
           "planners": {name: s.summary() for name, s in streams.items()}}
    if len(streams) == 2:
        d, a = streams["dstar"].times_ms, streams["astar"].times_ms
        ratio = [x / y for x, y in zip(a, d, strict=True) if y > 0]
        out["dstar_speedup_median"] = float(np.median(ratio)) if ratio else None
        out["dstar_speedup_total"] = (sum(a) / sum(d)) if sum(d) > 0 else None
    return out


def _replan(args: argparse.Namespace) -> int:
    goal = parse_floats(args.goal, 2, "--goal") if args.goal else None
    planners = REPLANNERS if args.planner == "both" else (args.planner,)
    rep = replan_log(args.log, planners, goal, args.switch_cells)
    if args.json:
        print(json.dumps(rep))
        return 0
    g = rep["grid"]
    print(f"{rep['file']}: {rep['ticks']} ticks, {rep['map_changes']} cost-field changes, "
          f"grid {g['nx']} x {g['ny']} at {g['resolution_m']:g} m, goal "
          f"({rep['goal'][0]:.3f}, {rep['goal'][1]:.3f})"
          + ("" if rep["finished"] else " [unfinished log]"))
    print(f"{'planner':8s} {'replans':>7s} {'p50 ms':>8s} {'p95 ms':>8s} {'p99 ms':>8s} "
          f"{'max ms':>8s} {'switches':>8s} {'lost':>5s}  outcomes")
    for name, s in rep["planners"].items():
        outcomes = ", ".join(f"{k} {v}" for k, v in s["statuses"].items())
        print(f"{name:8s} {s['replans']:7d} {s['p50_ms']:8.3f} {s['p95_ms']:8.3f} "
              f"{s['p99_ms']:8.3f} {s['max_ms']:8.3f} {s['switches']:8d} {s['lost']:5d}  "
              f"{outcomes}")
    if "dstar_speedup_median" in rep and rep["dstar_speedup_median"] is not None:
        print(f"D* Lite vs A* from scratch: median {rep['dstar_speedup_median']:.1f}x per "
              f"replan, {rep['dstar_speedup_total']:.1f}x in total; cost mismatches "
              f"{rep['cost_mismatches']}")
    print(f"switch: {rep['switch_definition']}")
    return 0
