"""Simulator bench: µs per ``read_samples()`` tick and the real-time factor of a scripted
figure-8 drive (the reference pure-pursuit follower on the true pose, as the metrics layer
uses it), per shipped course.

For each course: one trial of ``--laps`` repetitions (or the traverse of an open route) in
the dark with the tentacle sweeping ±60° at 1 Hz. Reported:

- ``sim µs/tick``: the median over blocks of 83 ticks of ``read_samples()`` alone
  (commands are precomputed from a first run, so the follower's cost is excluded);
- ``trial µs/tick`` and ``RTF``: the whole loop (follower + route tracker + sim), simulated
  time / wall time;
- the lap time (s), body collisions, ticks with a loaded FSR (> 0.5 N).

    .venv/bin/python bench/bench_sim.py [--laps N] [--seed S] [--course NAME ...]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from tacplan.config import DEFAULT
from tacplan.sim.course import list_courses, load_course
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.sim.route import PurePursuit, RouteTracker


def trial(name: str, laps: int, seed: int) -> dict:
    """Run one follower trial; returns the figures and the command sequence."""
    course = load_course(name)
    robot = SimRobot(course, SimParams(), np.random.default_rng(seed), DEFAULT,
                     lighting="dark")
    pp = PurePursuit(course, robot.true_pose)
    tr = RouteTracker(course, robot.true_pose.x_m, robot.true_pose.y_m)
    cmds = []
    loaded = 0
    limit = course.time_limit_s * laps
    t0 = time.perf_counter()
    while robot.sim_time_s < limit and tr.repetitions < laps and not tr.finished:
        cmd = pp.command(robot.true_pose)
        cmds.append(cmd)
        robot.send(cmd)
        loaded += robot.read_samples()[0].fsr_n > 0.5
        p = robot.true_pose
        tr.update(p.x_m, p.y_m)
    wall = time.perf_counter() - t0
    # Replay the same commands through a fresh robot, timing the sim alone.
    robot2 = SimRobot(course, SimParams(), np.random.default_rng(seed), DEFAULT,
                      lighting="dark")
    blocks = []
    for k in range(0, len(cmds) - 83, 83):
        b0 = time.perf_counter_ns()
        for cmd in cmds[k:k + 83]:
            robot2.send(cmd)
            robot2.read_samples()
        blocks.append((time.perf_counter_ns() - b0) / 83 / 1000)
    return {
        "course": name, "reps": tr.repetitions, "sim_t": robot.sim_time_s,
        "sim_us": statistics.median(blocks), "sim_p95_us": float(np.percentile(blocks, 95)),
        "trial_us": wall / len(cmds) * 1e6, "rtf": robot.sim_time_s / wall,
        "lap_s": robot.sim_time_s / max(tr.repetitions, 1),
        "collisions": robot.body_collisions, "loaded": loaded,
        "length_m": course.route.length_m,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--course", nargs="*", default=None)
    args = ap.parse_args()
    names = args.course or list_courses()
    print(f"{'course':16s} {'reps':>4s} {'sim µs/tick':>11s} {'p95':>6s} "
          f"{'trial µs/tick':>13s} {'RTF':>6s} {'lap s':>6s} {'len m':>6s} "
          f"{'coll':>4s} {'FSR>0.5':>7s}")
    for n in names:
        r = trial(n, args.laps, args.seed)
        print(f"{r['course']:16s} {r['reps']:4d} {r['sim_us']:11.1f} {r['sim_p95_us']:6.1f} "
              f"{r['trial_us']:13.1f} {r['rtf']:6.1f} {r['lap_s']:6.1f} {r['length_m']:6.2f} "
              f"{r['collisions']:4d} {r['loaded']:7d}")


if __name__ == "__main__":
    main()
