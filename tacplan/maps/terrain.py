"""Terrain difficulty proxies per candidate ray (paper §4.2).

For each ray θ with angular bin ``θ ± Δθ/2`` (Δθ the ray spacing) and the trailing window
of the last ``window_s`` seconds of tactile samples:

- **Roughness** ``R(θ)``: the exponentially smoothed contact occupancy of the bin —
  ``Σ_i w_i·c_i(θ) / Σ_i w_i`` over the samples in the window, with ``w_i =
  exp(−(t − t_i)/τ)`` and ``c_i(θ) = 1`` when sample i was in contact (FSR ≥
  ``contact_force_n``) with its contact's bearing in the bin. With τ → ∞ this is the plain
  contact_time_pct of the bin over the window.
- **Stiffness** ``K(θ)``: the median slope ``ΔF/Δβ`` (N per rad of CNT bend) over pairs of
  consecutive samples of one contact episode (both in contact, ``|Δβ| ≥ min_dbend_rad``) in
  the window whose later sample lies in the bin; 0 when there is none.
- **Smoothness** ``S(θ)``: the population variance of the encoder joint rate ``Δφ/Δt``
  over all consecutive in-contact pairs of the bin in the window (the ``|Δβ|`` condition is
  K's only); 0 with fewer than 2. A pair belongs to the window when its later sample does.

Each raw feature is min–max normalised across the rays: ``(x − min)/(max − min + ε)``, and
``τ̂ = w_r R + w_k K + w_s S ∈ [0, 1]`` with ``w_r + w_k + w_s = 1``.

A contact's bearing for binning is taken from the query position to the contact's world
point, so it stays right while the robot turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tacplan.config import TerrainConfig


@dataclass(frozen=True, slots=True, eq=False)
class TerrainEval:
    """τ̂ and its normalised components, one value per ray."""

    tau: np.ndarray
    roughness: np.ndarray
    stiffness: np.ndarray
    smoothness: np.ndarray


def minmax(x: np.ndarray, eps: float) -> np.ndarray:
    """Min–max normalisation across rays (the last axis) with stabiliser ``eps``."""
    lo = x.min(axis=-1, keepdims=True)
    return (x - lo) / (x.max(axis=-1, keepdims=True) - lo + eps)


# Columns of the sample ring.
_CX, _CY, _PAIR, _SLOPE, _SLOPE_OK, _RATE = range(6)


class TerrainProxy:
    """A ring buffer of recent tactile samples and the per-ray proxies computed from it."""

    def __init__(self, cfg: TerrainConfig, tick_hz: float) -> None:
        self.cfg = cfg
        self._cap = max(16, math.ceil(cfg.window_s * tick_hz * 2.0) + 8)
        self._t = np.full(self._cap, -np.inf)
        self._contact = np.zeros(self._cap, dtype=bool)
        self._rows = np.zeros((self._cap, 6))
        self._n = 0
        self._prev: tuple[float, bool, float, float, float] | None = None
        self._weights = np.array([cfg.w_r, cfg.w_k, cfg.w_s])

    def add(self, t_s: float, in_contact: bool, cx_m: float, cy_m: float, force_n: float,
            bend_rad: float, joint_rad: float) -> None:
        """Append one sample (contact point ``cx, cy`` in the world frame, if in contact)."""
        k = self._n % self._cap
        self._t[k] = t_s
        self._contact[k] = in_contact
        pair = slope_ok = 0.0
        slope = rate = 0.0
        prev = self._prev
        if prev is not None and in_contact and prev[1]:
            pt, _, pf, pb, pj = prev
            dt = t_s - pt
            if dt > 0:
                pair = 1.0
                rate = (joint_rad - pj) / dt
                db = bend_rad - pb
                if abs(db) >= self.cfg.min_dbend_rad:
                    slope_ok = 1.0
                    slope = (force_n - pf) / db
        self._rows[k] = (cx_m, cy_m, pair, slope, slope_ok, rate)
        self._prev = (t_s, in_contact, force_n, bend_rad, joint_rad)
        self._n += 1

    def raw(self, t_now: float, x_m: float, y_m: float, headings_rad: np.ndarray,
            bin_width_rad: float) -> np.ndarray:
        """Un-normalised features, a (3, rays) array of rows R, K, S, at time ``t_now`` seen
        from ``(x_m, y_m)``.

        ``headings_rad`` must be evenly spaced by ``bin_width_rad`` (as a RaySet's are).
        """
        nr = len(headings_rad)
        out = np.zeros((3, nr))
        age = t_now - self._t
        win = (age <= self.cfg.window_s) & (age >= 0.0)
        hi = np.flatnonzero(win & self._contact)
        if hi.size == 0:
            return out
        ew = np.zeros(self._cap)  # weights relative to t_now: robust to any clock jump
        ew[win] = np.exp(age[win] * (-1.0 / self.cfg.smoothing_tau_s))
        rows = self._rows[hi]
        bins = self._bin(rows[:, _CX], rows[:, _CY], x_m, y_m, headings_rad, bin_width_rad)
        okb = bins >= 0
        if not okb.all():
            hi, rows, bins = hi[okb], rows[okb], bins[okb]
        out[0] = np.bincount(bins, weights=ew[hi], minlength=nr) / ew[win].sum()
        sel = rows[:, _PAIR] > 0
        if not sel.any():
            return out
        pb = bins[sel]
        rows = rows[sel]
        # S: population variance of the joint rate per bin (two-pass).
        rates = rows[:, _RATE]
        cnt = np.bincount(pb, minlength=nr)
        n1 = np.maximum(cnt, 1)
        mean = np.bincount(pb, weights=rates, minlength=nr) / n1
        var = np.bincount(pb, weights=(rates - mean[pb]) ** 2, minlength=nr) / n1
        out[2] = np.where(cnt >= 2, var, 0.0)
        # K: median force/bend slope per bin, by one lexsort.
        sok = rows[:, _SLOPE_OK] > 0
        if sok.any():
            kb = pb[sok]
            slopes = rows[sok, _SLOPE]
            order = np.lexsort((slopes, kb))
            kb, slopes = kb[order], slopes[order]
            kcnt = np.bincount(kb, minlength=nr)
            present = np.flatnonzero(kcnt)
            c = kcnt[present]
            starts = np.cumsum(kcnt)[present] - c
            out[1, present] = 0.5 * (slopes[starts + (c - 1) // 2] + slopes[starts + c // 2])
        return out

    def evaluate(self, t_now: float, x_m: float, y_m: float, headings_rad: np.ndarray,
                 bin_width_rad: float) -> TerrainEval:
        """τ̂ per ray with the normalised components (all in [0, 1])."""
        raw = self.raw(t_now, x_m, y_m, headings_rad, bin_width_rad)
        norm = minmax(raw, self.cfg.eps)
        tau = self._weights @ norm
        return TerrainEval(tau, norm[0], norm[1], norm[2])

    @staticmethod
    def _bin(cx, cy, x_m, y_m, headings_rad, bin_width_rad) -> np.ndarray:
        """Index of the ray whose bin ``θ_j ± Δθ/2`` holds each contact's bearing, or −1."""
        nr = len(headings_rad)
        bearing = np.arctan2(cy - y_m, cx - x_m)
        rel = (bearing - headings_rad[0]) % (2 * math.pi)
        full = abs(nr * bin_width_rad - 2 * math.pi) < 1e-9  # the rays tile the circle
        if full:
            return np.rint(rel / bin_width_rad).astype(np.int64) % nr
        rel = np.where(rel > math.pi + 0.5 * (nr - 1) * bin_width_rad, rel - 2 * math.pi, rel)
        j = np.rint(rel / bin_width_rad).astype(np.int64)
        return np.where((j >= 0) & (j < nr), j, -1)
