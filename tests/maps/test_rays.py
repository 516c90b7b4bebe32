"""``WorldModel.evaluate_rays`` against a brute-force per-ray loop of its docstring.

Oracle: samples at ``s_k = k·h`` (k = 1 … n, h the grid resolution, n = round(horizon/h));
cell ``floor((x − ox)/r)``; off the grid = unknown with memory 0; blocked = l > logit(p_occ),
unknown = logit(p_free) ≤ l ≤ logit(p_occ). ``j`` the first blocked, ``i`` the first unknown
sample (0-based, n if none): confirmed = min(i, j)·h, d_free = clip(min((j+1)·h, i·h +
optimism), h, horizon), J_mem = h·Σ_k M(s_k).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2


def oracle_headings(count: int, arc_deg: float) -> list[float]:
    if count == 1:
        return [0.0]
    if arc_deg == 360.0:
        return [-math.pi + k * 2 * math.pi / count for k in range(count)]
    arc = math.radians(arc_deg)
    return [-arc / 2 + k * arc / (count - 1) for k in range(count)]


def oracle_rays(pose, rel_headings, geom, logodds, memory, horizon_m, optimism_m,
                l_occ, l_free):
    h = geom.resolution_m
    n = max(1, round(horizon_m / h))
    horizon = n * h
    d_free, confirmed, j_mem = [], [], []
    for rel in rel_headings:
        th = pose.yaw_rad + rel
        first_blocked = first_unknown = n
        total = 0.0
        for k in range(1, n + 1):
            x = pose.x_m + k * h * math.cos(th)
            y = pose.y_m + k * h * math.sin(th)
            ix = math.floor((x - geom.origin_x_m) / geom.resolution_m)
            iy = math.floor((y - geom.origin_y_m) / geom.resolution_m)
            if 0 <= ix < geom.nx and 0 <= iy < geom.ny:
                lo = float(logodds[iy, ix])
                total += float(memory[iy, ix])
                blocked = lo > l_occ
                unknown = l_free <= lo <= l_occ
            else:
                blocked, unknown = False, True
            if blocked and first_blocked == n:
                first_blocked = k - 1
            if unknown and first_unknown == n:
                first_unknown = k - 1
        i, j = first_unknown, first_blocked
        confirmed.append(min(i, j) * h)
        d = min((j + 1) * h, i * h + optimism_m)
        d_free.append(min(max(d, h), horizon))
        j_mem.append(h * total)
    return np.array(d_free), np.array(confirmed), np.array(j_mem)


def _random_case(rng: np.random.Generator, big: bool = False):
    count = int(rng.integers(1, 90))
    arc_deg = 360.0 if rng.random() < 0.4 else float(rng.uniform(5.0, 359.0))
    res = float(rng.uniform(0.02, 0.1))
    horizon = float(rng.uniform(0.1, 1.6)) if not big else float(rng.uniform(0.05, 0.5))
    if abs(horizon / res - round(horizon / res)) > 0.49:  # keep round() off its .5 tie
        horizon += 0.1 * res
    optimism = 0.0 if rng.random() < 0.2 else float(rng.uniform(0.0, 0.6))
    cfg = DEFAULT.replace("rays", count=count, arc_deg=arc_deg, horizon_m=horizon,
                          optimism_m=optimism)
    size = (10, 160) if big else (3, 45)  # big: many poses with every sample on the grid
    geom = GridGeometry(res, float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)),
                        int(rng.integers(*size)), int(rng.integers(*size)))
    world = WorldModel(cfg, geom)
    # Occupancy: a random mixture of free, unknown and occupied cells.
    p_free, p_unk = rng.dirichlet([3.0, 1.5, 1.0])[:2]
    u = rng.random(geom.shape)
    lo = np.where(u < p_free, rng.uniform(-4.0, -0.7, geom.shape),
                  np.where(u < p_free + p_unk, rng.uniform(-0.6, 0.6, geom.shape),
                           rng.uniform(0.7, 4.0, geom.shape)))
    world.occupancy.logodds[...] = lo
    mem = np.where(rng.random(geom.shape) < 0.5, 0.0, rng.exponential(2.0, geom.shape))
    world.memory.set_values(mem, 0.0)
    if rng.random() < 0.5:  # leave the memory with a global scale != 1
        for _ in range(int(rng.integers(1, 30))):
            world.memory.step(1 / 83, int(rng.integers(geom.size)))
    x0, y0, x1, y1 = geom.bounds
    m = horizon + 0.2
    pose = Pose2(float(rng.uniform(x0 - m, x1 + m)), float(rng.uniform(y0 - m, y1 + m)),
                 float(rng.uniform(-4.0, 4.0)))
    return cfg, geom, world, pose


@pytest.mark.parametrize("big", [False, True])
@pytest.mark.parametrize("seed", range(5))
def test_evaluate_rays_matches_brute_force(seed, big):
    rng = np.random.default_rng(1000 + seed + 100 * big)
    for _ in range(40):
        cfg, geom, world, pose = _random_case(rng, big)
        rel = oracle_headings(cfg.rays.count, cfg.rays.arc_deg)
        ev = world.evaluate_rays(pose)
        np.testing.assert_allclose(ev.rel_headings_rad, rel, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ev.headings_rad, pose.yaw_rad + np.array(rel),
                                   rtol=0, atol=1e-12)
        d, c, jm = oracle_rays(pose, rel, geom, world.occupancy.logodds,
                               world.memory.values(), cfg.rays.horizon_m,
                               cfg.rays.optimism_m, world.occupancy.l_occupied,
                               world.occupancy.l_free)
        np.testing.assert_allclose(ev.d_free_m, d, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ev.confirmed_free_m, c, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ev.j_mem, jm, rtol=1e-9, atol=1e-300)
        assert ev.terrain.tau.shape == (cfg.rays.count,)


def test_rays_hand_example():
    """One ray along +x over a 1-D corridor of cells, values by hand."""
    cfg = DEFAULT.replace("rays", count=1, horizon_m=0.5, optimism_m=0.15)
    geom = GridGeometry(0.1, 0.0, 0.0, 10, 1)
    world = WorldModel(cfg, geom)
    # cells 0..9 along x; robot at x = 0.05 (cell 0): samples at 0.15, 0.25, ..., 0.55
    # (cells 1..5).
    world.occupancy.logodds[0, :] = [-3, -3, -3, 0.0, -3, 3, -3, -3, -3, -3]
    world.memory.set_values(np.array([[0, 1, 2, 0, 0, 4, 0, 0, 0, 9]], float), 0.0)
    ev = world.evaluate_rays(Pose2(0.05, 0.05, 0.0))
    # first unknown sample: k = 3 (cell 3) -> i = 2; first blocked: k = 5 (cell 5) -> j = 4.
    assert ev.confirmed_free_m[0] == pytest.approx(0.2, abs=1e-12)
    assert ev.d_free_m[0] == pytest.approx(min(0.5, 0.2 + 0.15), abs=1e-12)
    assert ev.j_mem[0] == pytest.approx(0.1 * (1 + 2 + 0 + 0 + 4), rel=1e-12)
    # with no unknown cell the obstacle bounds d_free at its own sample distance 0.5
    world.occupancy.logodds[0, 3] = -3.0
    ev = world.evaluate_rays(Pose2(0.05, 0.05, 0.0))
    assert ev.confirmed_free_m[0] == pytest.approx(0.4, abs=1e-12)
    assert ev.d_free_m[0] == pytest.approx(0.5, abs=1e-12)
    # looking backwards everything is off the grid: unknown, d_free = max(h, optimism)
    ev = world.evaluate_rays(Pose2(0.05, 0.05, math.pi))
    assert ev.confirmed_free_m[0] == 0.0
    assert ev.d_free_m[0] == pytest.approx(0.15, abs=1e-12)
    assert ev.j_mem[0] == 0.0
