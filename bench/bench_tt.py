"""Tactile traversability bench: what online TT costs a trial, its traces, and whether its
early value separates successes from failures.

- ``overhead``: the same trial (course, policy, seed) run alternately with TT on and with
  it off (``RouteTT.update`` and ``RunRecorder.tt`` replaced by no-ops), ``--reps`` times
  each, side by side; prints the median wall time of each and their ratio, and the time
  spent inside ``RouteTT.update`` (recomputes, ms per recompute, share of the trial).
- ``traces``: ``T_s`` and the bound ``T̲_t`` every ``--every`` seconds of a few seeds.
- ``predict``: ``--seeds`` trials per course; per trial the outcome, ``tt_early_m``,
  ``tt_final_m``, ``contact_rate_early_hz``, ``dwell_early_frac``; then the ROC AUC of each
  predictor against success (baselines negated: fewer contacts / less dwell = more
  traversable; ``-inf`` ranks lowest), when both outcomes occur.

    .venv/bin/python bench/bench_tt.py overhead [--course figure8] [--policy m3] [--reps 3]
    .venv/bin/python bench/bench_tt.py traces [--course figure8 dogleg] [--seeds 3]
    .venv/bin/python bench/bench_tt.py predict [--course dogleg cluttered-room] [--seeds 10]
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from tacplan.config import DEFAULT
from tacplan.experiments import metrics as M
from tacplan.experiments.trial import TrialSpecIn, run_trial
from tacplan.logs import RunRecorder, read_log


@contextmanager
def tt_off():
    """Run trials without TT: no recomputation and no /tt messages."""
    upd, rec = M.RouteTT.update, RunRecorder.tt
    M.RouteTT.update = lambda self, t_s, world, pose, rays=None: -math.inf
    RunRecorder.tt = lambda self, t_s, tt_m, tt_lower_m: None
    try:
        yield
    finally:
        M.RouteTT.update, RunRecorder.tt = upd, rec


@contextmanager
def timed_update(acc: list[tuple[float, float]]):
    """Accumulate the (wall, CPU) time spent inside RouteTT.update (recomputes only)."""
    upd = M.RouteTT.update

    def wrapped(self, t_s, world, pose, rays=None):
        if not self.due(t_s, world.version):
            return self.online.value
        t0, c0 = time.perf_counter(), time.process_time()
        v = upd(self, t_s, world, pose, rays)
        acc.append((time.perf_counter() - t0, time.process_time() - c0))
        return v

    M.RouteTT.update = wrapped
    try:
        yield
    finally:
        M.RouteTT.update = upd


def _run(spec: TrialSpecIn):
    c0 = time.process_time()
    r = run_trial(spec, DEFAULT)
    return r, time.process_time() - c0


def overhead(args) -> None:
    spec = TrialSpecIn(course=args.course[0], policy=args.policy, seed=args.seed)
    on, off, cpu_on, cpu_off, inside, cpu_in, recs = [], [], [], [], [], [], []
    run_trial(spec, DEFAULT)  # warm up (imports, caches)
    for k in range(args.reps):
        acc: list[tuple[float, float]] = []
        if k % 2:  # alternate which goes first
            with timed_update(acc):
                r2, c2 = _run(spec)
        with tt_off():
            r, c = _run(spec)
        off.append(r.wall_time_s)
        cpu_off.append(c)
        if not k % 2:
            with timed_update(acc):
                r2, c2 = _run(spec)
        on.append(r2.wall_time_s)
        cpu_on.append(c2)
        inside.append(sum(a[0] for a in acc))
        cpu_in.append(sum(a[1] for a in acc))
        recs.append(len(acc))
        assert r.end == r2.end and r.sim_time_s == r2.sim_time_s  # TT does not steer
    med = statistics.median
    print(f"{spec.course} {spec.policy} seed {spec.seed}: {r2.sim_time_s:.1f} s simulated, "
          f"end {r2.end}, {args.reps} runs each, interleaved")
    for name, a, b in (("wall", off, on), ("CPU", cpu_off, cpu_on)):
        print(f"  {name:4s} without TT median {med(a):.3f} s ({', '.join(f'{x:.2f}' for x in a)})"
              f";  with TT median {med(b):.3f} s ({', '.join(f'{x:.2f}' for x in b)})"
              f";  ratio {med(b) / med(a):.3f}")
    m_in, c_in, n_rec = med(inside), med(cpu_in), med(recs)
    print(f"  inside RouteTT.update: {n_rec:.0f} recomputes, {1e3 * m_in / max(n_rec, 1):.2f} ms"
          f" wall ({1e3 * c_in / max(n_rec, 1):.2f} ms CPU) each; {m_in:.3f} s wall ="
          f" {100 * m_in / med(on):.1f} % of the trial's wall time, {c_in:.3f} s CPU ="
          f" {100 * c_in / med(cpu_on):.1f} % of its CPU")
    ratios = [c / (c - ci) for c, ci in zip(cpu_on, cpu_in, strict=True)]
    print(f"  within-run CPU ratio with / (with − TT): median {med(ratios):.3f}")


def _trace(course: str, policy: str, seed: int, d: Path):
    f = d / f"{course}-{policy}-{seed}.mcap"
    res = run_trial(TrialSpecIn(course=course, policy=policy, seed=seed, log_path=f),
                    DEFAULT)
    log = read_log(f, topics=["/tt"])
    t = log.column("/tt", "t_s")
    cur = np.nan_to_num(log.column("/tt", "tt_m"), nan=-np.inf)
    lo = np.nan_to_num(log.column("/tt", "tt_lower_m"), nan=-np.inf)
    return res, t, cur, lo


def traces(args) -> None:
    with tempfile.TemporaryDirectory() as d:
        for course in args.course:
            for seed in range(args.seeds):
                res, t, cur, lo = _trace(course, args.policy, seed, Path(d))
                m = res.metrics
                print(f"{course} {args.policy} seed {seed}: {res.end} at {res.sim_time_s:.1f} s"
                      f", tt_early {m.tt_early_m:.3f} m, tt_final {m.tt_final_m:.3f} m")
                qs = np.arange(0.0, t[-1] + 1e-9, args.every)
                idx = np.clip(np.searchsorted(t, qs, side="right") - 1, 0, len(t) - 1)
                print("   t_s   " + " ".join(f"{t[i]:6.1f}" for i in idx))
                print("   T_s   " + " ".join(f"{cur[i]:6.3f}" for i in idx))
                print("   bound " + " ".join(f"{lo[i]:6.3f}" for i in idx))


def predict(args) -> None:
    for course in args.course:
        rows = []
        for seed in range(args.seeds):
            res = run_trial(TrialSpecIn(course=course, policy=args.policy, seed=seed),
                            DEFAULT)
            m = res.metrics
            rows.append((seed, m.success, res.end, m.time_s, m.tt_early_m, m.tt_final_m,
                         m.contact_rate_early_hz, m.dwell_early_frac))
        print(f"{course} {args.policy}: {args.seeds} seeds")
        print("  seed success end            time_s  tt_early  tt_final  contact_hz  dwell")
        for s, ok, end, ts, te, tf, cr, dw in rows:
            print(f"  {s:4d} {ok!s:7s} {end:14s} {ts:6.1f}  {te:8.3f}  {tf:8.3f}  "
                  f"{cr:10.3f}  {dw:5.3f}")
        y = np.array([r[1] for r in rows])
        if y.all() or not y.any():
            print(f"  AUC: n/a (all trials {'succeeded' if y.all() else 'failed'})")
            continue
        for name, k, sign in (("tt_early_m", 4, 1), ("contact_rate_early_hz", 6, -1),
                              ("dwell_early_frac", 7, -1)):
            x = sign * np.array([r[k] for r in rows], dtype=np.float64)
            print(f"  AUC {name:22s} {M.auc(x, y):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("overhead", "traces", "predict"))
    ap.add_argument("--course", nargs="*", default=None)
    ap.add_argument("--policy", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--every", type=float, default=4.0)
    args = ap.parse_args()
    defaults = {"overhead": (["figure8"], "m3", 1), "traces": (["figure8", "dogleg"], "m3", 3),
                "predict": (["dogleg", "cluttered-room"], "m1", 10)}[args.mode]
    args.course = args.course or defaults[0]
    args.policy = args.policy or defaults[1]
    args.seeds = args.seeds or defaults[2]
    {"overhead": overhead, "traces": traces, "predict": predict}[args.mode](args)


if __name__ == "__main__":
    main()
