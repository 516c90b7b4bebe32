"""What an explore trial costs per tick, and which parts make the slow ticks.

One explore trial on the simulator (default: dogleg-rubble, seed 4, indoor, the explore
defaults of ``ExploreSpecIn``), deterministic plan worker. Measured, per tick:

- ``tick``: ``TickResult.duration_ns`` (measured inside ``Stack.tick``);
- inside it, the time in ``BodyGuard.turn_room`` (room to turn's search) and in
  ``MidArmLocator.add`` (the mid-arm corner triangulation), summed per tick;
- after it, on the same thread: ``Stack.plan_between_ticks`` (goal choice, field refresh,
  planner update and — deferred worker — the plan), and inside that ``FrontierGoals._choose``.

Printed: the distributions (p50, p99, max, ms) of each, the share of ticks over 2 ms (issue 5's
full-tick p99 target) and of those, how many ran a room-to-turn search or a mid-arm sample;
and, side by side on the same maps (every ``--every``-th frontier choice of the trial, each
repeated ``--reps`` times, fastest kept; the robot positions and cost fields of those
choices on the trial's final map), ``FrontierGoals._choose`` as configured against
the same with the near-ahead candidates on (``ahead_rad`` 60°) — the ratio is what that
option would add — and the choice at once (the simulator) against what the control loop's
thread spends when the search runs in the background (``FrontierGoals(background=True)``,
on a robot: the map snapshot and the submit), the same goals asserted; and
``BodyGuard.sweep`` (touched and unconfirmed cells only) against the
dense formulation it replaced (every cell of the window against every pose) on the same
recorded calls (every ``--every-sweep``-th, with the log-odds of its time), both asserted to
give the same check; and ``BodyGuard.turn_room`` (one window for the search) against a full
swept check per shift and turn (``shared=False``, as it was before 2026-12-21) on every call
of the trial, with the log-odds of its time, the same answer asserted.

Run: ``.venv/bin/python bench/bench_explore_tick.py [--course NAME] [--seed N] [--outward K]``
(10–20 s per trial alone on the build machine). Wall-clock figures on a shared machine:
compare ratios.
"""

from __future__ import annotations

import argparse
import math
import time
from contextlib import contextmanager
from dataclasses import replace

import numpy as np

from tacplan.config import DEFAULT
from tacplan.experiments import explore as ex
from tacplan.experiments.frontier_goals import FrontierGoals
from tacplan.local.body_guard import BodyGuard, SweptCheck
from tacplan.maps.mid_arm import MidArmLocator
from tacplan.stack import Stack


class _Timer:
    """Wraps ``cls.name`` to add its wall time to ``self.ns`` (reset by the caller)."""

    def __init__(self, cls, name: str) -> None:
        self.cls, self.name = cls, name
        self.orig = getattr(cls, name)
        self.ns = 0
        self.calls = 0
        orig = self.orig

        def timed(*a, **k):
            t0 = time.perf_counter_ns()
            try:
                return orig(*a, **k)
            finally:
                self.ns += time.perf_counter_ns() - t0
                self.calls += 1

        setattr(cls, name, timed)

    def take(self) -> tuple[int, int]:
        ns, calls = self.ns, self.calls
        self.ns = self.calls = 0
        return ns, calls

    def restore(self) -> None:
        setattr(self.cls, self.name, self.orig)


def _sweep_dense(guard: BodyGuard, pose, px, py, pth) -> SweptCheck:
    """``BodyGuard.sweep`` as it was before 2026-12-21: every cell of the window tested
    against every pose (the same window and counting, no selection of cells)."""
    cx, cy, lo, touched = guard._window(pose, px, py)
    gx, gy = np.meshgrid(cx, cy)  # [row, col], as the log-odds
    return guard._tally(pose, px, py, pth, gx, gy, lo, touched)


def _same(a: SweptCheck, b: SweptCheck) -> bool:
    return (a.occupied, a.unknown, a.blind) == (b.occupied, b.unknown, b.blind) and \
        math.isclose(a.occupied_side_m, b.occupied_side_m, abs_tol=1e-12) and \
        np.array_equal(a.unknown_xy, b.unknown_xy)


@contextmanager
def _map_at(guard: BodyGuard, logodds: np.ndarray):
    """The guard's world with the occupancy log-odds of a recorded call, restored after."""
    occ = guard.world.occupancy
    now = occ.logodds.copy()
    occ.logodds[...] = logodds
    try:
        yield
    finally:
        occ.logodds[...] = now


def _fastest(reps: int, fn, *args, **kwargs) -> int:
    """The least wall time (ns) of ``reps`` calls ``fn(*args, **kwargs)``."""
    best = math.inf
    for _ in range(reps):
        t1 = time.perf_counter_ns()
        fn(*args, **kwargs)
        best = min(best, time.perf_counter_ns() - t1)
    return int(best)


def _q(a, ms: bool = True) -> str:
    a = np.asarray(a, dtype=np.float64) / (1e6 if ms else 1.0)
    if a.size == 0:
        return "—"
    return (f"p50 {np.percentile(a, 50):7.3f}  p99 {np.percentile(a, 99):7.3f}  "
            f"max {a.max():7.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--course", default="dogleg-rubble")
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--every", type=int, default=5, help="time every N-th frontier choice")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--outward", type=float, default=None, metavar="PER_M",
                    help="frontier outward_per_m (default: the explore default; the room "
                         "search figures of 2026-12-21 are with 1)")
    ap.add_argument("--every-sweep", type=int, default=50,
                    help="record every N-th swept check for the side-by-side")
    args = ap.parse_args()

    room = _Timer(BodyGuard, "turn_room")
    rooms_seen: list[tuple] = []  # (guard, pose, args, log-odds) of every room search
    timed_room = BodyGuard.turn_room

    def record_room(guard, pose, *a, **k):
        rooms_seen.append((guard, pose, a, k, guard.world.occupancy.logodds.copy()))
        return timed_room(guard, pose, *a, **k)

    BodyGuard.turn_room = record_room  # outside the timer: the copy is not timed
    mid = _Timer(MidArmLocator, "add")
    between = _Timer(Stack, "plan_between_ticks")
    choose = _Timer(FrontierGoals, "_choose")
    ticks, rooms, mids, betw, chooses = [], [], [], [], []
    sweeps: list[tuple] = []  # (guard, pose, px, py, pth, log-odds) of recorded checks
    orig_sweep = BodyGuard.sweep

    n_sweeps = [0]

    def record_sweep(guard, pose, px, py, pth):
        n_sweeps[0] += 1
        if n_sweeps[0] % args.every_sweep == 0:
            sweeps.append((guard, pose, px.copy(), py.copy(), pth.copy(),
                           guard.world.occupancy.logodds.copy()))
        return orig_sweep(guard, pose, px, py, pth)

    BodyGuard.sweep = record_sweep
    samples: list[tuple] = []  # (x, y, t, field, heading) of every --every-th choice
    last: dict = {}
    orig_build = ex.build_explore_stack

    def build(config, world, spec):
        stack, goals = orig_build(config, world, spec)
        last["goals"] = goals
        inner = goals._choose  # the timed wrapper: keep the arguments of some choices

        def keep(x_m, y_m, t_s, field, keep):
            last["n"] = last.get("n", 0) + 1
            if last["n"] % args.every == 0:
                samples.append((x_m, y_m, t_s, field, goals.heading_rad))
            return inner(x_m, y_m, t_s, field, keep)

        goals._choose = keep
        return stack, goals

    ex.build_explore_stack = build

    def on_tick(res) -> None:
        # the previous tick's off-tick work ran just before this tick
        b, _ = between.take()
        c, _ = choose.take()
        if ticks:
            betw.append(b)
            chooses.append(c)
        ticks.append(res.duration_ns)
        rooms.append(room.take())
        mids.append(mid.take())

    frontiers = ex.EXPLORE_FRONTIERS if args.outward is None else replace(
        ex.EXPLORE_FRONTIERS, outward_per_m=args.outward)
    t0 = time.perf_counter()
    try:
        res = ex.run_explore(ex.ExploreSpecIn(course=args.course, seed=args.seed,
                                              frontiers=frontiers), DEFAULT, on_tick=on_tick)
    finally:
        ex.build_explore_stack = orig_build
        for t in (room, mid, between, choose):
            t.restore()
        BodyGuard.sweep = orig_sweep
    wall = time.perf_counter() - t0
    ticks_a = np.array(ticks)
    room_ns = np.array([r[0] for r in rooms])
    room_calls = np.array([r[1] for r in rooms])
    mid_ns = np.array([m[0] for m in mids])
    mid_calls = np.array([m[1] for m in mids])
    print(f"{args.course} seed {args.seed}: {res.end} at {res.metrics.time_to_egress_s} s "
          f"simulated, {len(ticks)} ticks, {wall:.1f} s wall")
    print(f"tick (inside Stack.tick)         {_q(ticks_a)} ms")
    print(f"  with a room-to-turn search     {_q(ticks_a[room_calls > 0])} ms "
          f"({int((room_calls > 0).sum())} ticks)")
    print(f"  with a mid-arm sample          {_q(ticks_a[mid_calls > 0])} ms "
          f"({int((mid_calls > 0).sum())} ticks)")
    rest = (room_calls == 0) & (mid_calls == 0)
    print(f"  with neither                   {_q(ticks_a[rest])} ms")
    print(f"  room-to-turn search itself     {_q(room_ns[room_calls > 0])} ms")
    print(f"  mid-arm triangulation itself   {_q(mid_ns[mid_calls > 0])} ms")
    slow = ticks_a > 2e6
    print(f"ticks over 2 ms: {int(slow.sum())} of {len(ticks)} "
          f"({100 * slow.mean():.2f} %); of them {int((slow & (room_calls > 0)).sum())} "
          f"with a room search, {int((slow & (mid_calls > 0)).sum())} with a mid-arm sample")
    b = np.array(betw)
    c = np.array(chooses)
    print(f"between ticks (same thread)      {_q(b)} ms")
    print(f"  frontier choice (_choose)      {_q(c[c > 0])} ms ({int((c > 0).sum())} choices)")

    if sweeps:
        fast, dense = [], []
        for guard, pose, px, py, pth, lo in sweeps:
            with _map_at(guard, lo):
                a = guard.sweep(pose, px, py, pth)
                b = _sweep_dense(guard, pose, px, py, pth)
                assert _same(a, b), (a, b)
                fast.append(_fastest(args.reps, guard.sweep, pose, px, py, pth))
                dense.append(_fastest(args.reps, _sweep_dense, guard, pose, px, py, pth))
        f, d = np.array(fast), np.array(dense)
        print(f"swept check on {len(f)} recorded calls (fastest of {args.reps}; identical "
              f"results asserted):")
        print(f"  touched and unconfirmed cells  {_q(f)} ms")
        print(f"  every cell (before)            {_q(d)} ms")
        print(f"  ratio dense / sparse           median {np.median(d / f):.2f}")

    if rooms_seen:
        shared, single = [], []
        for guard, pose, a, k, lo in rooms_seen:
            with _map_at(guard, lo):
                assert guard.turn_room(pose, *a, **k) == \
                    guard.turn_room(pose, *a, **k, shared=False)
                shared.append(_fastest(args.reps, guard.turn_room, pose, *a, **k))
                single.append(_fastest(args.reps, guard.turn_room, pose, *a, **k,
                                       shared=False))
        sh, si = np.array(shared), np.array(single)
        print(f"room-to-turn search on its {len(sh)} calls (fastest of {args.reps}; the same "
              f"answer asserted):")
        print(f"  one window, a lane per shift, near cells  {_q(sh)} ms")
        print(f"  a full swept check per candidate (before) {_q(si)} ms")
        print(f"  ratio before / now                        median {np.median(si / sh):.2f}")

    goals = last["goals"]
    plain, ahead = [], []
    for x, y, t, field, heading in samples:  # on the final map: the world is read live
        for rad, out in ((None, plain), (math.radians(60.0), ahead)):
            best = math.inf
            for _ in range(args.reps):
                goals.ahead_rad = rad
                goals.heading_rad = heading
                t1 = time.perf_counter_ns()
                FrontierGoals._choose(goals, x, y, t, field, keep=False)
                best = min(best, time.perf_counter_ns() - t1)
            out.append(best)
    # the same choices with the search in the background (as on a robot): what the loop's
    # thread spends (the map snapshot and the submit) against the choice at once; the goal
    # each decides on asserted equal
    at_once, loop_share = [], []
    twin = FrontierGoals(goals.world, goals.params, ahead_rad=None)
    bg = FrontierGoals(goals.world, goals.params, ahead_rad=None, background=True)
    try:
        for x, y, t, field, heading in samples:
            best_now = best_bg = math.inf
            for _ in range(args.reps):
                for fg in (twin, bg):
                    fg._goal, fg._bans, fg.heading_rad = None, [], heading
                t1 = time.perf_counter_ns()
                FrontierGoals._choose(twin, x, y, t, field, keep=False)
                t2 = time.perf_counter_ns()
                FrontierGoals._choose(bg, x, y, t, field, keep=False)
                t3 = time.perf_counter_ns()
                best_now, best_bg = min(best_now, t2 - t1), min(best_bg, t3 - t2)
                assert bg._job is not None and bg._job_ctx is not None
                job, bg._job = bg._job, None
                bg._decide(*bg._job_ctx, job.result())
                assert bg.current() == twin.current(), (bg.current(), twin.current())
            at_once.append(best_now)
            loop_share.append(best_bg)
    finally:
        bg.close()
    if plain:
        p, a = np.array(plain), np.array(ahead)
        print(f"frontier choice on {len(p)} of the trial's maps (fastest of {args.reps}; the "
              f"final map state, the trial's robot positions):")
        print(f"  as configured                  {_q(p)} ms")
        print(f"  with near-ahead candidates     {_q(a)} ms")
        print(f"  ratio ahead / configured       median {np.median(a / p):.2f}")
        n, b = np.array(at_once), np.array(loop_share)
        print(f"  at once (simulator), ahead off {_q(n)} ms")
        print(f"  background (robot), the loop's share (snapshot + submit) {_q(b)} ms "
              "(same goals asserted)")
        print(f"  ratio at once / loop's share   median {np.median(n / b):.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
