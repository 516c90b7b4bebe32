"""Local-layer tick times, measured side by side in one run (the ratio is what counts).

1. The M3 tick: world update with one tactile sample + d_free + τ̂ + J_mem for the 72 rays
   (``evaluate_rays``) + M3's cost, selection and command shaping; p50/p99 over a walk
   down a touched corridor (targets: p50 ≤ 0.3 ms, p99 ≤ 1 ms). Against it, a
   straightforward per-ray Python M3 in the same run (d_free and J_mem one sample at a
   time, the cost and argmin one ray at a time, τ̂ from the terrain proxy — which needs all
   rays for its min–max normalisation), with its heading checked against the fast one.
   Then M3 on all three sensors (``examples/m3-flexure.toml``: mid-arm contacts and J_mem
   over the body's strip) on its own copy of the walk, and its ratio to the default M3.
2. The T-VFH tick (world update + VFH+ + shaping) and the CB-V tick (world update + one
   48-detection camera frame integrated + clearance choice + shaping), p50/p99.

The paper's stack took 21 ms p50 per policy tick on a Raspberry Pi 400.
Run: ``.venv/bin/python bench/bench_local.py`` (about 20 s).
"""

from __future__ import annotations

import gc
import logging
import math
import time
from pathlib import Path

import numpy as np

from tacplan.config import DEFAULT, Config, load_config
from tacplan.local import CameraDetections, PolicyInput, make_policy
from tacplan.local.reactive import select_min
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, TactileSample

log = logging.getLogger("bench_local")
DT = 1 / 83
TICKS = 6000
FLEXURE = Path(__file__).resolve().parents[1] / "examples" / "m3-flexure.toml"  # M3, 3 sensors


def sample(k: int, pose: Pose2, rng: np.random.Generator) -> TactileSample:
    """The tentacle sweeping ±70° at 1 Hz in a 0.6 m-half-width corridor."""
    t = k * DT
    phi = math.radians(70) * math.sin(2 * math.pi * t)
    touching = abs(pose.y_m + 0.57 * math.sin(phi)) > 0.5
    return TactileSample(t, k, 5.0 + rng.random() if touching else 0.0,
                         0.05 * rng.random() if touching else 0.0, phi)


def pose_at(k: int) -> Pose2:
    """Up and down the corridor (x in [-3, 3], at most 0.1 m/s), wobbling in y and yaw."""
    t = k * DT
    return Pose2(3.0 * math.sin(t / 30.0) + 0.0071, 0.02 * math.sin(t),
                 0.05 * math.sin(0.7 * t))


def warm_world(rng: np.random.Generator, config: Config = DEFAULT) -> tuple[WorldModel, int]:
    """20 s of walking the corridor (as bench_world), so memory and terrain are populated."""
    world = WorldModel(config, GridGeometry(0.025, -4.0, -2.0, 320, 160))
    k = 0
    for k in range(1, 20 * 83 + 1):
        p = pose_at(k)
        world.update(p, [sample(k, p, rng)])
    return world, k


def naive_m3(world: WorldModel, pose: Pose2, theta_ref: float) -> tuple[int, float, float]:
    """M3 written one ray and one sample at a time (the reference for the ratio)."""
    g, rays, cfg = world.geometry, world.rays, world.config
    lo, mem = world.occupancy.logodds, world.memory.values()
    occ_t, free_t = world.occupancy.l_occupied, world.occupancy.l_free
    h, n = rays.step_m, rays.n
    tau = world.terrain.evaluate(world.t_s, pose.x_m, pose.y_m, rays.headings(pose),
                                 rays.bin_width_rad).tau
    p = cfg.policy
    best, best_cost, best_rel = -1, math.inf, 0.0
    for r, rel in enumerate(rays.rel_headings):
        th = pose.yaw_rad + rel
        c, s = math.cos(th), math.sin(th)
        j_mem, first_block, first_unknown = 0.0, None, None
        for k in range(1, n + 1):
            ix = math.floor((pose.x_m + c * k * h - g.origin_x_m) / g.resolution_m)
            iy = math.floor((pose.y_m + s * k * h - g.origin_y_m) / g.resolution_m)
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
        d = min(max(min((j + 1) * h, i * h + cfg.rays.optimism_m), h), rays.horizon_m)
        cost = (1.0 / d + p.lambda_tau * tau[r] + p.lambda_m * j_mem / (j_mem + p.j_mem_half)
                + p.lambda_g * abs(math.remainder(th - theta_ref, 2 * math.pi)) / math.pi)
        tol = 1e-9 * max(1.0, abs(best_cost)) if best >= 0 else 0.0
        if best < 0 or cost < best_cost - tol or (abs(cost - best_cost) <= tol and
                                                  abs(rel) < abs(best_rel)):
            best, best_cost, best_rel = r, cost, rel
    return best, best_cost, best_rel


def percentiles(ns: list[int]) -> tuple[float, float]:
    a = np.asarray(ns, dtype=np.float64) / 1e6
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def run_ticks(world: WorldModel, k0: int, tick, ticks: int, rng) -> list[int]:
    out = []
    gc.collect()
    for k in range(k0 + 1, k0 + ticks + 1):
        p = pose_at(k)
        smp = sample(k, p, rng)
        t0 = time.perf_counter_ns()
        tick(world, p, smp, k)
        out.append(time.perf_counter_ns() - t0)
    return out


def wall_frame(pose: Pose2) -> CameraDetections:
    b = np.linspace(-math.radians(35), math.radians(35), 48)
    r = np.minimum(0.6 / np.maximum(np.abs(np.sin(b + pose.yaw_rad)), 1e-6), 3.0)
    return CameraDetections(0.0, b, r, 0.2)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    rng = np.random.default_rng(0)
    world, k0 = warm_world(rng)
    m3 = make_policy("m3", DEFAULT, world)

    def m3_tick(w, p, smp, k):
        rep = w.update(p, [smp])
        m3.decide(PolicyInput(smp.t_s, p, 0.1, 0.0, bool(rep.contacts),
                              rays=w.evaluate_rays(p)))

    def naive_tick(w, p, smp, k):
        w.update(p, [smp])
        naive_m3(w, p, 0.0)

    run_ticks(world, k0, m3_tick, 500, rng)  # warm-up
    fast = run_ticks(world, k0 + 500, m3_tick, TICKS, rng)
    k1 = k0 + 500 + TICKS
    slow = run_ticks(world, k1, naive_tick, 300, rng)
    k1 += 300
    agree = 0
    checks = 50
    for k in range(k1 + 1, k1 + checks + 1):
        p = pose_at(k)
        world.update(p, [sample(k, p, rng)])
        d = m3.decide(PolicyInput(k * DT, p, 0.1, 0.0, rays=world.evaluate_rays(p)))
        agree += naive_m3(world, p, 0.0)[0] == d.index
    k1 += checks
    f50, f99 = percentiles(fast)
    s50, s99 = percentiles(slow)
    log.info("1. M3 tick: world update (1 sample) + d_free + tau + J_mem (72 rays) + choice")
    log.info("   vectorised          p50 %6.3f ms  p99 %6.3f ms   (targets 0.3 / 1.0 ms)",
             f50, f99)
    log.info("   per-ray Python M3   p50 %6.3f ms  p99 %6.3f ms", s50, s99)
    log.info("   ratio per-ray / vectorised (p50)  %5.1f x", s50 / f50)
    log.info("   same heading chosen: %d / %d ticks", agree, checks)
    flex_cfg = load_config(FLEXURE)
    fworld, _ = warm_world(np.random.default_rng(0), flex_cfg)
    m3f = make_policy("m3", flex_cfg, fworld)

    def flex_tick(w, p, smp, k):
        rep = w.update(p, [smp])
        m3f.decide(PolicyInput(smp.t_s, p, 0.1, 0.0, bool(rep.contacts),
                               rays=w.evaluate_rays(p)))

    run_ticks(fworld, k0, flex_tick, 500, np.random.default_rng(1))  # warm-up
    flex = run_ticks(fworld, k0 + 500, flex_tick, TICKS, np.random.default_rng(2))
    g50, g99 = percentiles(flex)
    log.info("   M3, all three sensors p50 %6.3f ms  p99 %6.3f ms   (%s)", g50, g99, FLEXURE.name)
    log.info("   ratio all three sensors / default M3 (p50, the same walk)  %4.2f x", g50 / f50)

    tvfh = make_policy("tvfh", DEFAULT, world)

    def tvfh_tick(w, p, smp, k):
        rep = w.update(p, [smp])
        tvfh.decide(PolicyInput(smp.t_s, p, 0.1, 0.0, bool(rep.contacts)))

    run_ticks(world, k1, tvfh_tick, 300, rng)
    t_tvfh = run_ticks(world, k1 + 300, tvfh_tick, TICKS // 2, rng)
    k1 += 300 + TICKS // 2
    cbv = make_policy("cbv", DEFAULT, world)

    def cbv_tick(w, p, smp, k):
        w.update(p, [smp])
        cbv.decide(PolicyInput(smp.t_s, p, 0.1, 0.0, camera=(wall_frame(p),)))

    run_ticks(world, k1, cbv_tick, 300, rng)
    t_cbv = run_ticks(world, k1 + 300, cbv_tick, TICKS // 2, rng)
    for name, ns in (("T-VFH", t_tvfh), ("CB-V ", t_cbv)):
        a, b = percentiles(ns)
        log.info("2. %s tick (world update + policy)   p50 %6.3f ms  p99 %6.3f ms", name, a, b)
    # the tie-break helper alone, for scale
    costs = np.random.default_rng(1).random(72)
    rel = world.rays.rel_headings
    t0 = time.perf_counter_ns()
    for _ in range(2000):
        select_min(costs, rel)
    log.info("   (selection alone: %.1f us)", (time.perf_counter_ns() - t0) / 2000 / 1e3)


if __name__ == "__main__":
    main()
