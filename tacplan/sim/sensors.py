"""Sensor models of the tentacle, with the paper's specs (Mazurick & Ferworn 2025, §3).

- **FSR** (Walfront 9snmyvxw25): 0–10 kg ≈ 0–98 N, ≈0.1 N resolution, 83 Hz. A reading is
  ``F + σ·n`` with ``σ = fsr_noise_n + fsr_noise_frac·F`` (an unloaded FSR still shows ADC
  noise), clipped to ``[0, fsr_max_n]`` (saturation), then quantised to multiples of
  ``fsr_resolution_n``.
- **CNT bend** (Galvorn yarn): ``β + bend_noise_rad·n``.
- **Encoder** (TLE5012B): ``φ + encoder_noise_rad·n`` quantised to ``2π / 2^15``.

``n`` are standard normal draws taken from the injected generator in blocks (so one draw
costs no Python call); the same generator state gives the same readings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from tacplan.sim.tentacle import ArmReading, params_from_dict
from tacplan.types import TactileSample


def _pos(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Noise, range and resolution of the tentacle sensors (units in the names)."""

    fsr_max_n: float = 98.0
    fsr_resolution_n: float = 0.1
    fsr_noise_n: float = 0.04
    fsr_noise_frac: float = 0.02
    bend_noise_rad: float = 0.01
    encoder_noise_rad: float = 0.001
    encoder_bits: int = 15

    _checks: ClassVar[dict] = {
        "fsr_max_n": _pos, "fsr_resolution_n": _pos, "fsr_noise_n": _nonneg,
        "fsr_noise_frac": _nonneg, "bend_noise_rad": _nonneg, "encoder_noise_rad": _nonneg,
        "encoder_bits": lambda v: None if 1 <= v <= 32 else "must be in [1, 32]",
    }

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "[sim.sensors]"
                  ) -> SensorParams:
        """From a plain dict (missing keys take the defaults); raises InputError."""
        return params_from_dict(cls, data, where)


class TactileSensors:
    """Turns the arm's noise-free state into :class:`TactileSample` readings."""

    _BLOCK = 2048

    def __init__(self, params: SensorParams, rng: np.random.Generator) -> None:
        self.p = params
        self.rng = rng
        self._noise = np.empty((0, 3))
        self._k = 0
        self._enc_q = 2.0 * math.pi / (1 << params.encoder_bits)

    def _draw(self) -> tuple[float, float, float]:
        if self._k >= len(self._noise):
            self._noise = self.rng.standard_normal((self._BLOCK, 3))
            self._k = 0
        n = self._noise[self._k]
        self._k += 1
        return float(n[0]), float(n[1]), float(n[2])

    def quantise_fsr(self, force_n: float) -> float:
        """Clip to ``[0, fsr_max_n]`` and quantise to the FSR resolution (N)."""
        f = min(max(force_n, 0.0), self.p.fsr_max_n)
        q = self.p.fsr_resolution_n
        return round(round(f / q) * q, 10)

    def read(self, t_s: float, seq: int, arm: ArmReading) -> TactileSample:
        """One sample of all three sensors at ``t_s`` (sequence number ``seq``)."""
        n0, n1, n2 = self._draw()
        p = self.p
        f = arm.force_n
        fsr = self.quantise_fsr(f + (p.fsr_noise_n + p.fsr_noise_frac * f) * n0)
        bend = arm.bend_rad + p.bend_noise_rad * n1
        q = self._enc_q
        joint = round((arm.joint_rad + p.encoder_noise_rad * n2) / q) * q
        return TactileSample(t_s=t_s, seq=seq, fsr_n=fsr, bend_rad=bend, joint_rad=joint)
