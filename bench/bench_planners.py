"""Global-planner benchmarks, measured side by side in one run (≈1 min on 2 cores).

1. 200 × 200 grid, 5 cm cells, random rectangular obstacles: the robot has planned corner to
   corner and moved 3 cells along its path; then the 5 path cells 3–7 cells ahead of it turn
   occupied. D* Lite ``update(field, changed)`` + ``plan`` (the repair; ``changed`` from
   ``CostField.updated``, as the layered stack feeds it from the world model's change list)
   against A* from scratch on the new field — the same costs are asserted. Median over maps
   of the per-map speed-up, and the median, p90 and worst repair times.
2. The initial plans on those maps: D* Lite / A* time ratio (median).
3. 400 × 400 initial D* Lite plan (and A*), median over maps.
4. RRT* (OMPL RRTstar, InformedRRTstar, BIT*) cost / 8-connected A* cost within a 0.5 s
   budget on the DHS figure-8 course map (2.4 m × 4.8 m walls, pylons 2.4 m apart, 2.5 cm
   cells, 0.15 m inflation), start below one pylon, goal beyond the other; costs are both
   ``∫ c ds`` along the path.

Run: ``.venv/bin/python bench/bench_planners.py [--quick]``.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import time

import numpy as np
from scipy.ndimage import label

from tacplan.maps.grid import GridGeometry
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.dstar_lite import DStarLitePlanner
from tacplan.planners.rrt_star import RRTStarPlanner


def cluttered(n: int, seed: int) -> CostField:
    """Random rectangles (n/4 of them, 2 to n/10 cells a side), corners kept free, start
    and goal corners connected (re-drawn until they are)."""
    rng = np.random.default_rng(seed)
    while True:
        st = np.zeros((n, n), np.int8)
        for _ in range(n // 4):
            x, y = rng.integers(0, n, 2)
            w, h = rng.integers(2, n // 10, 2)
            st[y:y + h, x:x + w] = 1
        st[:6, :6] = 0
        st[-6:, -6:] = 0
        lab = label(st == 0)[0]
        if lab[2, 2] == lab[n - 3, n - 3]:
            return CostField(GridGeometry(0.05, 0.0, 0.0, n, n), st)


def timed(fn):
    """Run ``fn`` once with the garbage collector off (as ``timeit`` does): a full
    collection walks every element of the planners' 40k-160k-entry lists (1-5 ms), which
    would otherwise land at random inside the sub-millisecond repairs."""
    gc.collect()
    gc.disable()
    try:
        t = time.perf_counter()
        out = fn()
        return out, time.perf_counter() - t
    finally:
        gc.enable()


def bench_grid(n: int, maps: int, repair: bool) -> dict:
    init_d, init_a, rep_d, rep_a, rep_exp = [], [], [], [], []
    for seed in range(maps):
        f = cluttered(n, seed)
        s, g = f.cell_centre(2, 2), f.cell_centre(n - 3, n - 3)
        astar, dstar = AStarPlanner(f), DStarLitePlanner(f)
        ra, ta = timed(lambda: astar.plan(s, g))  # noqa: B023
        rd, td = timed(lambda: dstar.plan(s, g))  # noqa: B023
        assert ra.cost == rd.cost, (ra.cost, rd.cost)
        init_a.append(ta)
        init_d.append(td)
        if not repair:
            continue
        pts = rd.path.points
        robot = tuple(pts[3])
        st = f.state.copy()
        cells = []
        for p in pts[6:11]:
            ix, iy = f.locate(*p)
            st[iy, ix] = 1
            cells.append(iy * n + ix)
        # The world model lists the changed cells; the field reports whose costs changed.
        f2, changed = f.updated(np.array(cells), st)
        assert np.array_equal(changed, f.rebuilt(st).changed_cells(f))

        def repair_once(f2=f2, changed=changed, robot=robot, g=g, dstar=dstar):
            dstar.update(f2, changed)
            return dstar.plan(robot, g)

        rd2, td2 = timed(repair_once)
        astar.update(f2, changed)
        ra2, ta2 = timed(lambda: astar.plan(robot, g))  # noqa: B023
        assert ra2.cost == rd2.cost, (ra2.cost, rd2.cost)
        rep_d.append(td2)
        rep_a.append(ta2)
        rep_exp.append(rd2.expansions)
    med = statistics.median
    out = {"init_d_ms": med(init_d) * 1e3, "init_a_ms": med(init_a) * 1e3,
           "init_ratio": med([d / a for d, a in zip(init_d, init_a, strict=True)])}
    if repair:
        out.update(rep_d_ms=med(rep_d) * 1e3, rep_a_ms=med(rep_a) * 1e3,
                   rep_ratio=med([a / d for d, a in zip(rep_d, rep_a, strict=True)]),
                   rep_ratio_min=min(a / d for d, a in zip(rep_d, rep_a, strict=True)),
                   rep_d_p90_ms=float(np.percentile(rep_d, 90)) * 1e3,
                   rep_d_max_ms=max(rep_d) * 1e3,
                   rep_expansions=med(rep_exp))
    return out


def figure8(memory: bool) -> CostField:
    """The DHS figure-8 course map (see the module doc); memory blobs beside the pylons."""
    geom = GridGeometry.from_bounds(-0.05, -0.05, 2.45, 4.85, 0.025)
    xs, ys = geom.cell_centre(np.arange(geom.nx)[None, :], np.arange(geom.ny)[:, None])
    occ = (xs < 0) | (xs > 2.4) | (ys < 0) | (ys > 4.8)
    for cy in (1.2, 3.6):
        occ |= (np.abs(xs - 1.2) <= 0.1) & (np.abs(ys - cy) <= 0.1)
    mem = None
    if memory:
        mem = 1.5 * np.exp(-((xs - 0.75) ** 2 + (ys - 2.0) ** 2) / 0.05) + \
            1.0 * np.exp(-((xs - 1.7) ** 2 + (ys - 3.0) ** 2) / 0.08)
    return CostField(geom, occ.astype(np.int8), mem,
                     CostParams(inflation_m=0.15, memory_weight=2.0 if memory else 0.0))


def bench_rrt(seeds: int) -> list[tuple[str, bool, float, float]]:
    rows = []
    for memory in (False, True):
        f = figure8(memory)
        s = f.cell_centre(*f.locate(1.2, 0.5))
        g = f.cell_centre(*f.locate(1.2, 4.3))
        ref = AStarPlanner(f).plan(s, g)
        for algo in ("rrtstar", "informed", "bitstar"):
            ratios, times = [], []
            for seed in range(1, seeds + 1):
                r = RRTStarPlanner(f, budget_s=0.5, algorithm=algo, seed=seed).plan(s, g)
                ratios.append(r.cost / ref.cost if r.path is not None else float("inf"))
                times.append(r.time_ms)
            rows.append((algo, memory, max(ratios), statistics.median(ratios), max(times)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer maps and seeds")
    args = ap.parse_args()
    maps200, maps400, seeds = (5, 3, 2) if args.quick else (15, 7, 4)
    t0 = time.perf_counter()
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    b200 = bench_grid(200, maps200, repair=True)
    print(f"200x200, {maps200} maps, 5 cells blocked 3-7 cells ahead of the robot:")
    print(f"  repair: D* Lite {b200['rep_d_ms']:.3f} ms ({b200['rep_expansions']:.0f} "
          f"expansions) vs A* from scratch {b200['rep_a_ms']:.2f} ms -> median "
          f"{b200['rep_ratio']:.0f}x faster (worst map {b200['rep_ratio_min']:.0f}x; "
          "target >= 30x)")
    print(f"  repair times: p90 {b200['rep_d_p90_ms']:.3f} ms, worst {b200['rep_d_max_ms']:.3f} ms")
    print(f"  initial plan: D* Lite {b200['init_d_ms']:.2f} ms vs A* {b200['init_a_ms']:.2f} ms"
          f" -> ratio {b200['init_ratio']:.2f} (target <= 2)")
    b400 = bench_grid(400, maps400, repair=False)
    print(f"400x400, {maps400} maps: initial plan median D* Lite {b400['init_d_ms']:.1f} ms, "
          f"A* {b400['init_a_ms']:.1f} ms (target <= 60 ms)")
    print("RRT* on the figure-8 map, 0.5 s budget, cost / 8-connected A* cost "
          f"over {seeds} seeds (target <= 1.05):")
    for algo, memory, worst, med, tmax in bench_rrt(seeds):
        print(f"  {algo:9s} {'memory ' if memory else 'uniform'}: median {med:.4f}, "
              f"worst {worst:.4f}, slowest {tmax:.0f} ms")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
