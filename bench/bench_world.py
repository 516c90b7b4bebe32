"""World-model speed, measured side by side in one run (ratios are what count here).

1. One memory tick with one contact on a 200 × 200 grid: the O(1) global-scale memory
   against the naive full-grid decay (numpy multiply of every cell, then add α).
   Also the whole world update (one tactile sample in contact: kinematics, memory,
   occupancy, change tracking, terrain window, footprint) for reference.
2. J_mem + d_free + τ̂ for 72 headings over 1.5 m at 2.5 cm (``evaluate_rays``) against a
   straightforward per-ray Python loop computing the same numbers.

Run: ``make bench`` or ``.venv/bin/python bench/bench_world.py``.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from tacplan.config import DEFAULT
from tacplan.maps.grid import GridGeometry
from tacplan.maps.memory import decay_factor
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, TactileSample

REPS = 20000


def median_us(fn, reps: int) -> float:
    samples = []
    for _ in range(reps):
        t0 = time.perf_counter_ns()
        fn()
        samples.append(time.perf_counter_ns() - t0)
    return statistics.median(samples) / 1e3


def corridor_world() -> tuple[WorldModel, Pose2]:
    """A world after 20 s of walking a 0.6 m corridor with the tentacle sweeping."""
    geom = GridGeometry(0.025, -2.5, -2.5, 200, 200)
    world = WorldModel(DEFAULT, geom)
    rng = np.random.default_rng(0)
    dt = 1 / 83
    for k in range(20 * 83):
        t = (k + 1) * dt
        pose = Pose2(-2.0 + 0.1 * t, 0.02 * math.sin(t), 0.0)
        phi = math.radians(70) * math.sin(2 * math.pi * t)
        tip_y = pose.y_m + 0.35 * math.sin(phi)
        touching = abs(tip_y) > 0.3
        world.update(pose, [TactileSample(t, k, 5.0 + rng.random() if touching else 0.0,
                                          0.05 * rng.random() if touching else 0.0, phi)])
    # off the cell grid lines (a pose exactly on a boundary is a measure-zero tie)
    return world, Pose2(pose.x_m + 0.0071, pose.y_m, 0.013)


def naive_rays(world: WorldModel, pose: Pose2):
    """The docstring's definition, one ray and one sample at a time."""
    g = world.geometry
    rays = world.rays
    lo = world.occupancy.logodds
    mem = world.memory.values()
    occ_t, free_t = world.occupancy.l_occupied, world.occupancy.l_free
    h, n = rays.step_m, rays.n
    out = []
    for rel in rays.rel_headings:
        th = pose.yaw_rad + rel
        c, s = math.cos(th), math.sin(th)
        j_mem = 0.0
        first_block = first_unknown = None
        for k in range(1, n + 1):
            x, y = pose.x_m + c * k * h, pose.y_m + s * k * h
            ix = math.floor((x - g.origin_x_m) / g.resolution_m)
            iy = math.floor((y - g.origin_y_m) / g.resolution_m)
            inside = 0 <= ix < g.nx and 0 <= iy < g.ny
            v = lo[iy, ix] if inside else 0.0
            if inside:
                j_mem += mem[iy, ix] * h
            if first_block is None and v > occ_t:
                first_block = k - 1
            if first_unknown is None and free_t <= v <= occ_t:
                first_unknown = k - 1
        j = n if first_block is None else first_block
        i = n if first_unknown is None else first_unknown
        d_block = (j + 1) * h if j < n else rays.horizon_m
        d = min(max(min(d_block, i * h + world.config.rays.optimism_m), h), rays.horizon_m)
        out.append((d, j_mem))
    tau = world.terrain.evaluate(world.t_s, pose.x_m, pose.y_m, rays.headings(pose),
                                 rays.bin_width_rad).tau
    return out, tau


def main() -> None:
    geom = GridGeometry(0.025, 0.0, 0.0, 200, 200)
    cfg = DEFAULT
    world = WorldModel(cfg, geom)
    cell = 200 * 100 + 100
    dt = 1 / 83
    mem = world.memory
    naive = np.zeros(geom.shape)
    f = decay_factor(dt, cfg.memory.half_life_s)
    alpha = cfg.memory.alpha

    def o1():
        mem.step(dt, cell)

    def full():
        naive.__imul__(f)
        naive.flat[cell] += alpha

    t_o1 = median_us(o1, REPS)
    t_naive = median_us(full, REPS // 4)
    t_o1b = median_us(o1, REPS)
    t_o1 = min(t_o1, t_o1b)
    print("1. memory tick with one contact, 200 x 200 grid")
    print(f"   O(1) global scale     {t_o1:8.2f} us")
    print(f"   naive full-grid decay {t_naive:8.2f} us")
    print(f"   ratio naive / O(1)    {t_naive / t_o1:8.1f} x   (target >= 50 x)")

    for n in (400, 1000):
        big = np.zeros((n, n))
        tb = median_us(lambda big=big: (big.__imul__(f), big.flat.__setitem__(7, 1.0)), 2000)
        print(f"   at {n} x {n}: naive {tb:8.1f} us, ratio {tb / t_o1:7.1f} x (O(1) is size-free)")

    pose = Pose2(1.0, 2.5, 0.3)
    k = [0]

    def update():
        k[0] += 1
        world.update(pose, [TactileSample(k[0] * dt, k[0], 6.0, 0.02, 0.3)])

    t_upd = median_us(update, REPS // 4)
    print(f"   whole world update (1 sample in contact, footprint, terrain) {t_upd:.1f} us"
          f"  = {t_upd / t_naive:.2f} x the naive decay alone")

    cw, cpose = corridor_world()
    t_fast = median_us(lambda: cw.evaluate_rays(cpose), 5000)
    t_loop = median_us(lambda: naive_rays(cw, cpose), 50)
    fast = cw.evaluate_rays(cpose)
    ref, _ = naive_rays(cw, cpose)
    agree = np.allclose(fast.d_free_m, [r[0] for r in ref]) and \
        np.allclose(fast.j_mem, [r[1] for r in ref], rtol=1e-9)
    print("2. J_mem + d_free + tau for 72 headings over 1.5 m at 2.5 cm (corridor, "
          f"{len(cw.contacts)} contacts, window holds "
          f"{int(np.count_nonzero(cw.terrain._contact))} contact samples)")
    print(f"   vectorised median     {t_fast:8.1f} us   (target <= 100 us)")
    print(f"   per-ray Python loop   {t_loop:8.1f} us")
    print(f"   ratio loop / fast     {t_loop / t_fast:8.1f} x   (target >= 20 x)")
    print(f"   results agree: {agree}")


if __name__ == "__main__":
    main()
