"""The full layered tick on the simulator, and how much an off-tick replan delays ticks.

Course: the DHS figure-8, Dark, seed 0; ``layered-dstar`` (T-D* Lite + M3 + MPC gate on).

(a) **deferred worker** (the simulator's deterministic plan worker), closed loop, one lap as
    fast as the machine goes: the distribution of ``TickResult.duration_ns`` (measured
    inside the tick), its thread-CPU counterpart, and the off-tick work
    (``plan_between_ticks``: field refresh, planner update and — deferred — the plan itself).

(b) **thread worker**, closed loop in real time on an 83 Hz schedule (sleep until the
    scheduled instant, tick, send, off-tick work, step the simulator). Every planner run in
    the worker thread is timed (start/end); a tick counts as *during a replan* when a plan
    ran at any point between its scheduled instant and its end. Per class (during a replan
    / not): the tick's own duration and its lateness (actual start − scheduled start).
    Two loads:

    - ``natural``: only the stack's own replans (incremental D* Lite, typically < 1 ms);
    - ``stress``: plus a second planner thread doing from-scratch D* Lite plans (new
      lattice + search, ≈ 20–40 ms of mostly GIL-holding Python) over the true figure-8
      map every ~40 ms, so most ticks overlap a long replan — the worst case of a full
      replan running in a worker thread.

    Each with ``sys.setswitchinterval`` at the default (5 ms) and at 1e-4 s.

Per tick in (b): ``wake`` = actual start − max(scheduled instant, end of the loop's previous
iteration) — the sleep wake-up and GIL reacquisition, the part a planner thread can delay;
the tick's own duration (a planner thread holding the GIL stretches it); and lateness
against the fixed schedule (includes the loop falling behind when the previous iteration's
control-thread work — the tick, ``plan_between_ticks`` with its cost-field refresh and, on a
replan, the field rebuild and planner repair, which run on the control thread even with the
thread worker — overran the period). "Δ" compares wake + duration of busy ticks with idle
ones (p99 and max).

(a) also replays the recorded inputs into fresh stacks (the deferred stack is
deterministic; the replay asserts identical commands) and keeps each tick's fastest run:
the tick's intrinsic cost with most preemption by other processes removed.

Targets (issue 5): full layered tick p99 ≤ 2 ms; no tick delayed > 1 ms by a replan.

Run: ``.venv/bin/python bench/bench_stack.py`` (< 90 s). Wall-clock figures on a shared
machine include preemption by other processes; ``uptime`` is printed with the results.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time

import numpy as np

from tacplan.config import DEFAULT
from tacplan.maps.occupancy import FREE, OCCUPIED
from tacplan.maps.polyline import Polyline
from tacplan.maps.world import WorldModel
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.dstar_lite import DStarLitePlanner
from tacplan.sim.course import load_course
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.sim.route import RouteTracker
from tacplan.stack import Stack, algorithm

PERIOD_S = 1.0 / DEFAULT.robot.tick_hz
COURSE = "figure8"


def setup(worker_mode: str, seed: int = 0):
    course = load_course(COURSE)
    robot = SimRobot(course, SimParams.from_dict(None), np.random.default_rng(seed), DEFAULT,
                     lighting="dark")
    margin = DEFAULT.rays.horizon_m + 0.5
    world = WorldModel(DEFAULT, course.grid_geometry(DEFAULT.grid.resolution_m, margin))
    st = robot.state()
    stack = Stack.build(DEFAULT, world, algorithm("layered-dstar", "mpc"),
                        course.route.centre_line, course.route.closed,
                        (st.odom.x_m, st.odom.y_m), worker_mode=worker_mode)
    return course, robot, stack


def pct(a, q) -> float:
    return float(np.percentile(np.asarray(a, dtype=float), q)) if len(a) else float("nan")


# -- (a) deferred --------------------------------------------------------------------------

def timed_layer(stack: Stack, into: dict[str, list[float]]) -> None:
    """Time the global layer's off-tick parts (``due``: cost-field refresh every tick;
    ``request``: periodic full-field rebuild + planner repair + submit) in ms."""
    gl = stack.global_layer
    for name in ("due", "request"):
        real = getattr(gl, name)

        def f(*a, _real=real, _name=name):
            t0 = time.perf_counter()
            try:
                return _real(*a)
            finally:
                into.setdefault(_name, []).append((time.perf_counter() - t0) * 1e3)
        setattr(gl, name, f)


def bench_deferred(max_sim_s: float, replays: int) -> dict:
    course, robot, stack = setup("deferred")
    tick_ns, cpu_ns, off_ns, replan_tick, inputs, commands = [], [], [], [], [], []
    parts: dict[str, list[float]] = {}
    timed_layer(stack, parts)
    s0 = robot.state().true_pose
    tracker = RouteTracker(course, s0.x_m, s0.y_m)
    faults = 0
    try:
        while True:
            samples = robot.read_samples()
            state = robot.state()
            inputs.append((state, samples))
            c0 = time.thread_time_ns()
            res = stack.tick(state, samples)
            c1 = time.thread_time_ns()
            robot.send(res.command)
            o0 = time.perf_counter_ns()
            stack.plan_between_ticks(state)
            off_ns.append(time.perf_counter_ns() - o0)
            tick_ns.append(res.duration_ns)
            cpu_ns.append(c1 - c0)
            commands.append(res.command)
            replan_tick.append(res.replan is not None)
            faults += res.fault is not None
            tp = state.true_pose
            status = tracker.update(tp.x_m, tp.y_m)
            if state.t_s >= max_sim_s or state.body_contact or status.repetitions >= 1 or \
                    status.finished:
                break
    finally:
        stack.close()
        robot.close()
    # replay the same inputs into fresh stacks (deterministic: same commands), keep each
    # tick's fastest run — the tick's own cost with most preemption by other processes removed
    best = np.array(tick_ns, dtype=float)
    for _ in range(replays):
        _, r2, st2 = setup("deferred")
        r2.close()
        for k, (state, samples) in enumerate(inputs):
            res = st2.tick(state, samples)
            st2.plan_between_ticks(state)
            assert res.command == commands[k], "replay diverged: the stack is not deterministic"
            best[k] = min(best[k], res.duration_ns)
        st2.close()
    t = np.array(tick_ns) / 1e6
    b = best / 1e6
    c = np.array(cpu_ns) / 1e6
    o = np.array(off_ns) / 1e6
    rp = np.array(replan_tick)
    return {"ticks": len(t), "sim_s": state.t_s, "faults": faults + stack.faults,
            "replays": replays,
            "wall": (pct(t, 50), pct(t, 99), float(t.max())),
            "best": (pct(b, 50), pct(b, 99), float(b.max())),
            "cpu": (pct(c, 50), pct(c, 99), float(c.max())),
            "adopt": (pct(b[rp], 50), pct(b[rp], 99), float(b[rp].max()) if rp.any() else 0.0),
            "n_adopt": int(rp.sum()),
            "off": (pct(o, 50), pct(o, 99), float(o.max())),
            "cycle": (pct(b + o, 50), pct(b + o, 99), float((b + o).max())),
            "due": tuple(f(parts.get("due", [0.0])) for f in (lambda a: pct(a, 50),
                                                             lambda a: pct(a, 99), max)),
            "request": tuple(f(parts.get("request", [0.0])) for f in (lambda a: pct(a, 50),
                                                                     lambda a: pct(a, 99),
                                                                     max)),
            "n_request": len(parts.get("request", []))}


# -- (b) thread worker in real time ---------------------------------------------------------

class StressPlanner(threading.Thread):
    """From-scratch D* Lite plans across the true figure-8 map, one every ~``gap_s``."""

    def __init__(self, course, gap_s: float = 0.04) -> None:
        super().__init__(name="stress-planner", daemon=True)
        g = course.grid_geometry(DEFAULT.grid.resolution_m, DEFAULT.rays.horizon_m + 0.5)
        state = np.where(course.rasterise(g), OCCUPIED, FREE).astype(np.int8)
        self.field = CostField(g, state, None,
                               CostParams(inflation_m=DEFAULT.layered.inflation_m))
        line = Polyline(course.route.centre_line, course.route.closed)
        self.goals = [line.point_at(f * line.length_m) for f in (0.25, 0.5, 0.75)]
        self.start_xy = (course.start.x_m, course.start.y_m)
        self.gap_s = gap_s
        self.stop = threading.Event()
        self.intervals: list[tuple[float, float]] = []

    def run(self) -> None:
        k = 0
        while not self.stop.is_set():
            t0 = time.perf_counter()
            DStarLitePlanner(self.field).plan(self.start_xy, self.goals[k % 3])
            self.intervals.append((t0, time.perf_counter()))
            k += 1
            self.stop.wait(self.gap_s)


def bench_realtime(duration_s: float, switch_s: float | None, stress: bool) -> dict:
    old_switch = sys.getswitchinterval()
    if switch_s is not None:
        sys.setswitchinterval(switch_s)
    course, robot, stack = setup("thread")
    worker = stack.global_layer.worker
    plans: list[tuple[float, float]] = []
    submitted = [0]
    real_submit = worker.submit

    def submit(tick, fn, tag):  # time every plan the worker thread runs
        submitted[0] += 1

        def timed():
            t0 = time.perf_counter()
            try:
                return fn()
            finally:
                plans.append((t0, time.perf_counter()))
        real_submit(tick, timed, tag)

    worker.submit = submit
    side = StressPlanner(course) if stress else None
    n = int(duration_s / PERIOD_S)
    sched, start, end, ready, dur, off, cpu = (np.zeros(n) for _ in range(7))
    requested = np.zeros(n, dtype=bool)  # the previous iteration submitted a replan
    faults = 0
    samples = robot.read_samples()
    state = robot.state()
    k = -1
    try:
        if side is not None:
            side.start()
            time.sleep(0.1)
        t_next = time.perf_counter() + PERIOD_S
        done = time.perf_counter()
        for k in range(n):
            ready[k] = max(t_next, done)
            while True:
                rem = t_next - time.perf_counter()
                if rem <= 0:
                    break
                time.sleep(rem)
            t_start = time.perf_counter()
            c0 = time.thread_time_ns()
            res = stack.tick(state, samples)
            cpu[k] = (time.thread_time_ns() - c0) / 1e6
            end[k] = time.perf_counter()
            sched[k], start[k], dur[k] = t_next, t_start, res.duration_ns / 1e6
            faults += res.fault is not None
            robot.send(res.command)
            o0 = time.perf_counter()
            n0 = submitted[0]
            stack.plan_between_ticks(state)
            off[k] = (time.perf_counter() - o0) * 1e3
            if k + 1 < n:
                requested[k + 1] = submitted[0] > n0
            samples = robot.read_samples()
            state = robot.state()
            done = time.perf_counter()
            t_next += PERIOD_S
            if state.body_contact:
                break
    finally:
        if side is not None:
            side.stop.set()
            side.join()
        stack.close()
        robot.close()
        sys.setswitchinterval(old_switch)
    m = k + 1
    sched, start, end, ready, dur, off, cpu, requested = (
        a[:m] for a in (sched, start, end, ready, dur, off, cpu, requested))
    busy = list(plans) + (side.intervals if side is not None else [])
    during = np.zeros(m, dtype=bool)
    if busy:
        iv = np.array(busy)
        # a plan ran in the worker thread at some point in [scheduled instant, tick end]
        during = ((iv[None, :, 0] <= end[:, None]) & (iv[None, :, 1] >= sched[:, None])).any(1)
    late = (start - sched) * 1e3  # against the fixed 83 Hz schedule
    backlog = (ready - sched) * 1e3  # the loop's own work ran past the scheduled instant
    wake = (start - ready) * 1e3  # sleep wake-up + GIL reacquisition
    own = wake + dur  # what a running replan can add to a tick: GIL wait + slower tick
    out = {"ticks": m, "faults": faults + stack.faults, "n_plans": len(plans),
           "plan_ms_max": max((b - a for a, b in plans), default=0.0) * 1e3,
           "n_during": int(during.sum()),
           "off": (pct(off, 50), pct(off, 99), float(off.max())),
           "late_all": (pct(late, 50), pct(late, 99), float(late.max())),
           "n_late_1ms": int((late > 1.0).sum()),
           "n_backlog_req": int(((backlog > 1.0) & requested).sum()),
           "n_backlog": int((backlog > 1.0).sum()),
           "stress_plans": 0 if side is None else len(side.intervals),
           "stress_ms_p50": 0.0 if side is None else
           pct([(b - a) * 1e3 for a, b in side.intervals], 50)}
    for name, sel in (("busy", during), ("idle", ~during)):
        for key, a in (("dur", dur), ("wake", wake), ("late", late), ("own", own),
                       ("wait", np.maximum(dur - cpu, 0.0))):
            out[f"{name}_{key}"] = (pct(a[sel], 50), pct(a[sel], 99),
                                    float(a[sel].max()) if sel.any() else float("nan"))
    # what a replan adds: busy against idle ticks, at the p99 and at the max
    out["delay_p99"] = out["busy_own"][1] - out["idle_own"][1] if during.any() else 0.0
    out["delay_max"] = out["busy_own"][2] - out["idle_own"][2] if during.any() else 0.0
    return out


def _f3(t: tuple[float, float, float], w: int = 7, p: int = 3) -> str:
    return " ".join(f"{v:{w}.{p}f}" for v in t)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--natural-s", type=float, default=9.0, help="real-time seconds per run")
    ap.add_argument("--stress-s", type=float, default=7.0, help="real-time seconds per run")
    ap.add_argument("--lap-s", type=float, default=60.0, help="simulated time cap of (a)")
    ap.add_argument("--replays", type=int, default=2, help="replays of (a) for the min")
    args = ap.parse_args(argv)
    t_all = time.perf_counter()
    up0 = subprocess.run(["uptime"], check=False, capture_output=True, text=True).stdout
    print(f"bench_stack: figure-8, Dark, seed 0, layered-dstar + mpc gate; cpus "
          f"{os.cpu_count()}; {up0.strip()}")

    d = bench_deferred(args.lap_s, args.replays)
    print(f"\n(a) deferred worker, closed loop as fast as possible: {d['ticks']} ticks, "
          f"{d['sim_s']:.1f} s simulated, faults {d['faults']}; ms")
    print(f"  {'':44s} {'p50':>7s} {'p99':>7s} {'max':>7s}")
    rows = [("tick wall (duration_ns, closed loop)", d["wall"]),
            (f"tick wall, fastest of {d['replays'] + 1} identical runs", d["best"]),
            ("tick thread CPU (closed loop)", d["cpu"]),
            (f"  ticks adopting a plan ({d['n_adopt']}), fastest", d["adopt"]),
            ("off-tick plan_between_ticks (closed loop)", d["off"]),
            ("  of which due(): field refresh, every tick", d["due"]),
            (f"  of which request() ({d['n_request']}): rebuild+repair", d["request"]),
            ("tick + off-tick (control-thread cycle)", d["cycle"])]
    for label, v in rows:
        print(f"  {label:44s} {_f3(v)}")
    verdict = "PASS" if d["best"][1] <= 2.0 else "FAIL"
    print(f"  target full layered tick p99 <= 2 ms: {verdict} (fastest-run p99 "
          f"{d['best'][1]:.3f} ms; closed-loop wall p99 {d['wall'][1]:.3f} ms on this load)")

    res = []
    for stress, secs in ((False, args.natural_s), (True, args.stress_s)):
        for sw in (None, 1e-4):
            r = bench_realtime(secs, sw, stress)
            r["load"] = "stress" if stress else "natural"
            r["switch"] = f"{(sys.getswitchinterval() if sw is None else sw) * 1e3:.1f}ms"
            res.append(r)
    print("\n(b) thread worker, closed loop in real time at 83 Hz; ms p50/p99/max; busy = a "
          "replan ran in a worker thread between the tick's scheduled instant and its end")
    print(f"  {'load':7s} {'switch':>6s} {'ticks':>5s} {'busy':>4s} | "
          f"{'tick duration idle':>20s} | {'tick duration busy':>20s} | "
          f"{'wake+GIL idle':>20s} | {'wake+GIL busy':>20s} | {'Δp99':>6s} {'Δmax':>6s}")
    for r in res:
        print(f"  {r['load']:7s} {r['switch']:>6s} {r['ticks']:5d} {r['n_during']:4d} | "
              f"{_f3(r['idle_dur'], 6, 2)} | {_f3(r['busy_dur'], 6, 2)} | "
              f"{_f3(r['idle_wake'], 6, 2)} | {_f3(r['busy_wake'], 6, 2)} | "
              f"{r['delay_p99']:6.2f} {r['delay_max']:6.2f} "
              f"{'PASS' if r['delay_max'] <= 1.0 else 'FAIL'}")
    print("  Δ = (wake + duration) of busy ticks − the same of idle ticks, at p99 and at max "
          "(target: a replan delays no tick > 1 ms, i.e. Δmax <= 1 ms)")
    print("\n  inside the tick: wall − thread CPU (waiting for the GIL or a CPU), p50/p99/max:")
    for r in res:
        print(f"  {r['load']:7s} {r['switch']:>6s} | idle {_f3(r['idle_wait'], 6, 2)} | busy "
              f"{_f3(r['busy_wait'], 6, 2)}")
    print("\n  lateness against the fixed 83 Hz schedule (start − scheduled), all ticks:")
    print(f"  {'load':7s} {'switch':>6s} | {'late p50/p99/max':>20s} | {'>1ms':>5s} | "
          f"{'loop behind >1ms':>16s} | {'..after request()':>17s} | "
          f"{'off-tick p50/p99/max':>20s} | plans in the thread")
    for r in res:
        extra = (f"; stress plans {r['stress_plans']} (p50 {r['stress_ms_p50']:.0f} ms)"
                 if r["stress_plans"] else "")
        print(f"  {r['load']:7s} {r['switch']:>6s} | {_f3(r['late_all'], 6, 2)} | "
              f"{r['n_late_1ms']:5d} | {r['n_backlog']:16d} | {r['n_backlog_req']:17d} | "
              f"{_f3(r['off'], 6, 2)} | stack {r['n_plans']} (longest "
              f"{r['plan_ms_max']:.1f} ms){extra}; faults {r['faults']}")
    up1 = subprocess.run(["uptime"], check=False, capture_output=True, text=True).stdout
    print(f"\n{up1.strip()}; bench wall {time.perf_counter() - t_all:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
