"""A monocular camera model for the CB-V baseline: what a camera on the body would detect
of the course geometry at a given light level.

The camera looks along the body's heading from ``mount_x_m`` ahead of the body centre.
Each frame casts ``rays`` rays evenly across the field of view ``fov_deg`` against the exact
course geometry (out to ``range_m``); each hit is *detected* with probability

    p(lux) = p_max / (1 + exp(−(log10 lux − log10 lux50) / width_decades))

(≈0.97 at Indoor 200–500 lx, ≈0.02 at Dark ≤ 1 lx with the defaults), and its range gets
Gaussian noise ``σ = (range_noise_m + range_noise_frac·r)·(1 + dark_noise_gain·lux_ref /
(lux + lux_ref))``, growing as light fails. Outdoors (lux ≥ ``glare_lux``) a sun azimuth is
drawn per trial; frames whose view axis is within ``glare_half_angle_deg`` of it are lost
whole with probability ``glare_frame_dropout`` (glare), and every ray also drops with
probability ``glare_ray_dropout``.

Lighting tiers (REFERENCE.md): Indoor 200–500 lx (uniform), Outdoor 1 000–100 000 lx
(log-uniform), Dark 0–1 lx (uniform); :func:`draw_lux` picks a trial's lux.

Lighting changes nothing but the camera: the camera owns its generator (the simulator
spawns it as a separate stream), so camera draws never perturb the tactile streams.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tacplan.errors import InputError
from tacplan.sim.geometry import Scene
from tacplan.sim.tentacle import params_from_dict
from tacplan.types import Pose2


class Lighting(enum.Enum):
    """The paper's lighting tiers."""

    INDOOR = "indoor"
    OUTDOOR = "outdoor"
    DARK = "dark"

    @classmethod
    def parse(cls, value: str | Lighting) -> Lighting:
        """A tier from its name (case-insensitive); raises InputError for others."""
        if isinstance(value, Lighting):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            raise InputError(f"lighting {value!r}: must be one of indoor, outdoor, dark") \
                from None


#: Lux range per tier (lo, hi) and whether it is drawn log-uniformly.
LUX_RANGES: dict[Lighting, tuple[float, float, bool]] = {
    Lighting.INDOOR: (200.0, 500.0, False),
    Lighting.OUTDOOR: (1000.0, 100000.0, True),
    Lighting.DARK: (0.0, 1.0, False),
}


def draw_lux(tier: Lighting, rng: np.random.Generator) -> float:
    """A trial's light level (lx) drawn from the tier's range."""
    lo, hi, log_uniform = LUX_RANGES[tier]
    if log_uniform:
        return float(10.0 ** rng.uniform(math.log10(lo), math.log10(hi)))
    return float(rng.uniform(lo, hi))


def _pos(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


def _prob(v: float) -> str | None:
    return None if 0 <= v <= 1 else "must be in [0, 1]"


@dataclass(frozen=True, slots=True)
class CameraParams:
    """Camera geometry and its lux-dependent detection model (see the module docstring)."""

    fov_deg: float = 70.0
    range_m: float = 3.0
    rays: int = 48
    mount_x_m: float = 0.2
    p_max: float = 0.97
    lux50: float = 10.0
    width_decades: float = 0.25
    range_noise_m: float = 0.01
    range_noise_frac: float = 0.02
    dark_noise_gain: float = 4.0
    lux_ref: float = 50.0
    glare_lux: float = 1000.0
    glare_half_angle_deg: float = 25.0
    glare_frame_dropout: float = 0.7
    glare_ray_dropout: float = 0.08

    _checks: ClassVar[dict] = {
        "fov_deg": lambda v: None if 0 < v < 360 else "must be in (0, 360)",
        "range_m": _pos, "rays": lambda v: None if v >= 1 else "must be >= 1",
        "p_max": _prob, "lux50": _pos, "width_decades": _pos, "range_noise_m": _nonneg,
        "range_noise_frac": _nonneg, "dark_noise_gain": _nonneg, "lux_ref": _pos,
        "glare_lux": _pos, "glare_half_angle_deg": _nonneg, "glare_frame_dropout": _prob,
        "glare_ray_dropout": _prob,
    }

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "[sim.camera]"
                  ) -> CameraParams:
        """From a plain dict (missing keys take the defaults); raises InputError."""
        return params_from_dict(cls, data, where)


@dataclass(frozen=True, slots=True, eq=False)
class CameraFrame:
    """One frame's detections, in the robot frame at capture time.

    ``bearings_rad`` (K,) from the camera's view axis (= body heading), ``ranges_m`` (K,)
    from the camera, ``points_robot`` (K, 2) the detected points in the robot frame (m);
    ``lux`` the light level; ``dropped`` True when glare blanked the whole frame.
    """

    t_s: float
    lux: float
    bearings_rad: np.ndarray
    ranges_m: np.ndarray
    points_robot: np.ndarray
    dropped: bool = False

    def __len__(self) -> int:
        return len(self.ranges_m)


class Camera:
    """The camera on one course in one light level; draws only from its own ``rng``."""

    def __init__(self, scene: Scene, params: CameraParams, lux: float,
                 rng: np.random.Generator) -> None:
        if not (math.isfinite(lux) and lux >= 0):
            raise InputError(f"camera lux = {lux!r}: must be finite and >= 0")
        self.scene = scene
        self.p = params
        self.lux = float(lux)
        self.rng = rng
        half = math.radians(params.fov_deg) / 2
        self.bearings = np.linspace(-half, half, params.rays) if params.rays > 1 \
            else np.zeros(1)
        lg = math.log10(max(lux, 1e-6))
        self.p_detect = params.p_max / (1.0 + math.exp(-(lg - math.log10(params.lux50))
                                                       / params.width_decades))
        self.noise_gain = 1.0 + params.dark_noise_gain * params.lux_ref / (lux + params.lux_ref)
        self.glare = lux >= params.glare_lux
        self.sun_azimuth_rad = float(rng.uniform(-math.pi, math.pi)) if self.glare else 0.0

    def observe(self, pose: Pose2, t_s: float) -> CameraFrame:
        """Detections from the camera on a body at ``pose`` (true world pose) at ``t_s``."""
        p = self.p
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        ox, oy = pose.x_m + c * p.mount_x_m, pose.y_m + s * p.mount_x_m
        rng_hit, _ = self.scene.ray_cast(ox, oy, pose.yaw_rad + self.bearings, p.range_m)
        u = self.rng.random((2, len(self.bearings)))
        noise = self.rng.standard_normal(len(self.bearings))
        dropped = False
        keep = np.isfinite(rng_hit) & (u[0] < self.p_detect)
        if self.glare:
            off = abs(math.remainder(pose.yaw_rad - self.sun_azimuth_rad, 2 * math.pi))
            if off <= math.radians(p.glare_half_angle_deg) and \
                    self.rng.random() < p.glare_frame_dropout:
                dropped = True
                keep[:] = False
            keep &= u[1] >= p.glare_ray_dropout
        r = rng_hit[keep]
        sigma = (p.range_noise_m + p.range_noise_frac * r) * self.noise_gain
        r = np.maximum(r + sigma * noise[keep], 0.0)
        b = self.bearings[keep]
        pts = np.column_stack([p.mount_x_m + r * np.cos(b), r * np.sin(b)])
        return CameraFrame(t_s, self.lux, b.copy(), r, pts, dropped)
