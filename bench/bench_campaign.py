"""How long the ``paper`` campaign (660 trials) takes on this machine with the local executor.

(a) **per-trial cost**: one trial of each of the paper's 18 cells (seed 0, in this process):
    CPU seconds (``time.process_time``) and wall seconds. Weighted by Table 3's counts this
    gives the campaign's CPU total and the ideal wall time on ``W`` workers, ``CPU / W``.
(b) **the quick design** end to end through :func:`run_campaign` on a 2-process pool: wall
    time, the workers' CPU (``RUSAGE_CHILDREN``) and seconds per trial.
(c) **a slice of the paper design**: its first ``--blocks`` blocks (every block holds every
    cell, a 60-trial cell twice: 22 trials a block) through the same pool; wall time
    measured and extrapolated × 30 / blocks to the whole campaign.

(d) with ``--ray``: the same slice on the Ray executor (a local cluster) with 1 and with 2
    workers, and the speed-up (cluster start-up included, as a user would see it).

Targets (issue 6): ``paper`` ≤ 15 min on this 2-core machine; Ray with 2 workers ≥ 1.7×
faster than with 1. Wall-clock figures on a shared
machine include other processes' load; the load average is printed with the results.

Run: ``.venv/bin/python bench/bench_campaign.py [--blocks 1] [--workers 2]`` (≈ 2–4 min).
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

from tacplan.experiments import campaign as C
from tacplan.experiments.trial import TrialSpecIn, run_trial


def per_trial_costs(design: C.Design) -> dict[tuple[str, str], tuple[float, float]]:
    """(algorithm, lighting) → (CPU s, wall s) of one trial, seed 0."""
    cfg = design.config
    out = {}
    for c in design.cells:
        c0, w0 = time.process_time(), time.perf_counter()
        run_trial(TrialSpecIn(course=c.course, policy=c.algorithm, lighting=c.lighting,
                              seed=design.base_seed, record=C.LEAN_RECORD), cfg)
        out[(c.algorithm, c.lighting)] = (time.process_time() - c0, time.perf_counter() - w0)
    return out


def children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--blocks", type=int, default=1, help="paper blocks in (c) (0 = skip)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-quick", action="store_true")
    ap.add_argument("--skip-cells", action="store_true", help="skip (a)")
    ap.add_argument("--ray", action="store_true", help="(d): Ray with 1 and 2 workers")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}  cores: {os.cpu_count()}")
    paper = C.load_design("paper")
    n = {(c.algorithm, c.lighting): c.trials for c in paper.cells}

    if not args.skip_cells:
        costs = per_trial_costs(paper)
        print("(a) one trial per cell, seed 0 (CPU s / wall s):")
        for (a, t), (cpu, wall) in costs.items():
            print(f"    {a:7s} {t:8s} {cpu:5.2f} / {wall:5.2f}   × {n[(a, t)]}")
        cpu_total = sum(costs[k][0] * n[k] for k in n)
        print(f"    paper CPU total ≈ {cpu_total:.0f} s → ideal wall on {args.workers} "
              f"workers {cpu_total / args.workers / 60:.1f} min (mean {cpu_total / 660:.2f} s "
              f"per trial)")

    if not args.skip_quick:
        quick = C.load_design("quick")
        with tempfile.TemporaryDirectory() as tmp:
            c0 = children_cpu_s()
            res = C.run_campaign(quick, f"{tmp}/quick", C.LocalExecutor(args.workers))
            cpu = children_cpu_s() - c0
        print(f"(b) quick: {res.ran} trials in {res.wall_s:.1f} s wall on {args.workers} "
              f"workers ({res.wall_s / res.ran:.2f} s per trial; workers' CPU {cpu:.1f} s, "
              f"{cpu / res.ran:.2f} s per trial incl. process start)")

    if args.blocks > 0:
        sched = [t for t in paper.schedule() if t.block < args.blocks]
        jobs = [C.CampaignJob(t, paper.laps, paper.config_toml, paper.config_digest())
                for t in sched]
        c0, w0 = children_cpu_s(), time.perf_counter()
        rows = list(C.LocalExecutor(args.workers).run(jobs))
        wall, cpu = time.perf_counter() - w0, children_cpu_s() - c0
        failed = sum(r["status"] != "ok" for r in rows)
        print(f"(c) paper blocks 0..{args.blocks - 1}: {len(rows)} trials ({failed} failed) "
              f"in {wall:.1f} s wall ({cpu:.1f} s workers' CPU) → 660 trials ≈ "
              f"{wall * paper.blocks / args.blocks / 60:.1f} min on {args.workers} workers")
    if args.ray:
        sched = [t for t in paper.schedule() if t.block < max(args.blocks, 1)]
        jobs = [C.CampaignJob(t, paper.laps, paper.config_toml, paper.config_digest())
                for t in sched]
        walls = {}
        for w in (1, 2):
            w0 = time.perf_counter()
            rows = list(C.make_executor("ray", w).run(jobs))
            walls[w] = time.perf_counter() - w0
            print(f"(d) ray, {w} worker(s): {len(rows)} trials in {walls[w]:.1f} s")
        print(f"    speed-up 2 vs 1 workers: {walls[1] / walls[2]:.2f}×")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
