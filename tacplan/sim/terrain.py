"""Terrain regions of a course: what the ground under the robot does to its motion.

The simulator is planar, so terrain acts only on the body's motion (ASTM E2826 continuous
ramps, E2827 crossing ramps, E2828 stepfields, in the DHS-NIST-ASTM response-robot test
methods):

- ``speed_factor`` (0, 1]: the gait achieves this fraction of the commanded v and ω, and
  the legs (hence odometry) know it;
- ``slip`` [0, 1): mean fraction of the leg motion lost to slipping, which odometry does not
  see (each tick the lost fraction is ``slip·|1 + 0.5·n|``, n ~ N(0, 1), clipped to [0, 1]);
- ``heading_noise_rad_per_sqrt_m``: standard deviation of the random yaw disturbance per
  √metre travelled (a tick moving ``ds`` metres gets ``σ·√ds·n``), also unseen by odometry.

Regions are polygons; where they overlap the one listed last wins; outside every region the
ground is flat (factor 1, no slip, no heading noise).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from tacplan.sim.geometry import point_in_polygon


class TerrainKind(enum.Enum):
    """The terrain element a region is built of."""

    FLAT = "flat"
    RAMP = "ramp"  # continuous pitch/roll ramps (ASTM E2826)
    CROSSING_RAMPS = "crossing_ramps"  # crossing pitch/roll ramps (ASTM E2827)
    STEPFIELD = "stepfield"  # symmetric stepfield (ASTM E2828)


@dataclass(frozen=True, slots=True)
class TerrainEffect:
    """What a terrain kind does by default: speed factor, slip, heading noise (rad/√m)."""

    speed_factor: float
    slip: float
    heading_noise_rad_per_sqrt_m: float


#: Default effects per kind, used when a course file leaves a key out.
DEFAULT_EFFECTS: dict[TerrainKind, TerrainEffect] = {
    TerrainKind.FLAT: TerrainEffect(1.0, 0.0, 0.0),
    TerrainKind.RAMP: TerrainEffect(0.8, 0.05, 0.03),
    TerrainKind.CROSSING_RAMPS: TerrainEffect(0.7, 0.08, 0.06),
    TerrainKind.STEPFIELD: TerrainEffect(0.5, 0.15, 0.12),
}

FLAT_NAME = "flat"


@dataclass(frozen=True, slots=True, eq=False)
class TerrainRegion:
    """A polygonal terrain region (world frame, m) and its effect on motion."""

    name: str
    kind: TerrainKind
    points: np.ndarray
    speed_factor: float
    slip: float
    heading_noise_rad_per_sqrt_m: float

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64, copy=True).reshape(-1, 2)
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)

    def contains(self, x_m: float, y_m: float) -> bool:
        """True when the point lies inside the region."""
        return bool(point_in_polygon([[x_m, y_m]], self.points)[0])


FLAT = TerrainRegion(FLAT_NAME, TerrainKind.FLAT, np.zeros((3, 2)), 1.0, 0.0, 0.0)


class TerrainMap:
    """Looks up the terrain region under a point; cheap for the few regions of a course.

    Each region's bounding box is checked first (pure Python), the polygon test only when
    the box contains the point.
    """

    def __init__(self, regions: tuple[TerrainRegion, ...]) -> None:
        self.regions = tuple(regions)
        self._boxes = [(float(r.points[:, 0].min()), float(r.points[:, 1].min()),
                        float(r.points[:, 0].max()), float(r.points[:, 1].max()))
                       for r in self.regions]
        self._rect = [self._is_axis_rect(r.points) for r in self.regions]

    @staticmethod
    def _is_axis_rect(p: np.ndarray) -> bool:
        if len(p) != 4:
            return False
        xs = np.unique(np.round(p[:, 0], 12))
        ys = np.unique(np.round(p[:, 1], 12))
        return len(xs) == 2 and len(ys) == 2

    def at(self, x_m: float, y_m: float) -> TerrainRegion:
        """The region under ``(x_m, y_m)`` (the last listed wins), else :data:`FLAT`."""
        for k in range(len(self.regions) - 1, -1, -1):
            x0, y0, x1, y1 = self._boxes[k]
            inside_box = x0 <= x_m <= x1 and y0 <= y_m <= y1
            if inside_box and (self._rect[k] or self.regions[k].contains(x_m, y_m)):
                return self.regions[k]
        return FLAT
