"""Explore to egress (issue 8): success rate and egress figures over seeds per course.

For each unknown-space course (room-clutter, maze-deadend, dogleg-rubble) run the explore
trial (``layered-dstar``, indoor lighting, the course's time limit) for seeds 0 … N−1 and
tabulate the end reasons (egress / body_collision / stuck / time_limit / left_course) and,
per course: successes/N with its Wilson 95 % interval, median time to egress, median ratio
of the path taken to the shortest egress path on the true map, median explored area
(touch-confirmed free) and median contacts per metre. The issue's target is ≥ 80 % of 20
seeds on each course.

Run: ``.venv/bin/python bench/bench_explore.py [--seeds 20] [--course NAME ...]
[--[no-]guard] [--[no-]pivot] [--[no-]recovery] [--[no-]commit] [--[no-]lean]
[--[no-]touch-guard] [--blind N|off] [--grow M] [--reverse-blind N|off] [--[no-]guard-recovery]
[--give-up S|off] [--stall-rad RAD|off] [--[no-]hold-near] [--ahead DEG|off]
[--[no-]arm-release] [--[no-]jam-blind]
[--release-unknown M|off] [--sense-amp DEG|off]
[--config FILE]
[--mid-arm BEND_RAD FRAC | --no-mid-arm]
[--inflation M] [--turn M_PER_RAD] [--outward PER_M] [--clearance M] [--tight S]
[--min-distance M] [--wall-close M] [--switch R] [--ban S] [--[no-]ban-reached]
[--[no-]triangulate]
[--png DIR] [--json FILE] [--workers N] [--against ROWS.json]`` (the options of
:class:`ExploreSpecIn` and :class:`FrontierParams` of those names; unset: the explore
defaults; measurements in ``build_explore_stack``'s doc).
≈ 10–40 s of wall time per trial; ``--workers 2`` runs two at a time (the rows are the
same: every trial is seeded). ``--png`` draws every trial's trajectory
(``tacplan.plot.draw_trial``). ``--against`` pairs this run with another's ``--json`` rows
by course and seed: per course the successes of each, the seeds only one got out on, the
exact McNemar p of the paired successes (:func:`tacplan.experiments.compare.mcnemar_exact`)
and the medians over the seeds both got out on — an option that moves 2 of 20 seeds is
within what the seeds swing unless p says otherwise.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import Counter, deque
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from itertools import repeat
from pathlib import Path

from scipy.stats import binomtest

from tacplan.atomic import atomic_open
from tacplan.config import Config, load_config
from tacplan.experiments.compare import mcnemar_exact
from tacplan.experiments.explore import EXPLORE_FRONTIERS, ExploreSpecIn, run_explore

COURSES = ("room-clutter", "maze-deadend", "dogleg-rubble")


def _med(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def _fmt(x: float | None, f: str = ".2f") -> str:
    return "n/a" if x is None else format(x, f)


class _Off:
    """An option set to ``off`` (None in the spec), apart from one left unset."""


OFF = _Off()


def _or_off(kind):
    def parse(text: str):
        return OFF if text == "off" else kind(text)
    return parse


def _spec(args: argparse.Namespace, course: str, seed: int) -> ExploreSpecIn:
    """The explore spec of one trial: the defaults with the options given."""
    fp = EXPLORE_FRONTIERS
    for key, val in (("turn_m_per_rad", args.turn), ("outward_per_m", args.outward),
                     ("clearance_m", args.clearance),
                     ("tight_score", args.tight),
                     ("min_distance_m", args.min_distance),
                     ("wall_close_m", args.wall_close)):
        if val is not None:
            fp = replace(fp, **{key: val})
    opts = {k: v for k, v in (("body_guard", args.guard), ("pivot_guard", args.pivot),
                              ("commit", args.commit), ("sense_lean", args.lean),
                              ("lift_bans", args.lift_bans),
                              ("maneuver", args.maneuver),
                              ("turn_room", args.turn_room),
                              ("pivot_strict", args.pivot_strict),
                              ("guard_turn_hold", args.guard_turn_hold),
                              ("guard_turn", args.guard_turn),
                              ("probe_wait", args.probe_wait),
                              ("touch_guard", args.touch_guard),
                              ("recovery", args.recovery),
                              ("blind_cells", args.blind),
                              ("grow_m", args.grow),
                              ("reverse_blind", args.reverse_blind),
                              ("guard_recovery", args.guard_recovery),
                              ("recovery_give_up_s", args.give_up),
                              ("recovery_stall_rad", args.stall_rad),
                              ("hold_near", args.hold_near),
                              ("ahead_deg", args.ahead),
                              ("arm_release", args.arm_release),
                              ("jam_blind", args.jam_blind),
                              ("held_wait", args.held_wait),
                              ("jam_outside_deg", args.jam_outside),
                              ("release_unknown_m", args.release_unknown),
                              ("sense_amp_deg", args.sense_amp),
                              ("inflation_m", args.inflation),
                              ("path_clearance_m", args.path_clearance),
                              ("path_clearance_cost", args.path_clearance_cost),
                              ("switch_ratio", args.switch),
                              ("ban_s", args.ban),
                              ("ban_reached", args.ban_reached),
                              ("mid_arm_triangulate", args.triangulate)) if v is not None}
    opts = {k: None if v is OFF else v for k, v in opts.items()}
    if args.mid_arm is not None:
        opts["mid_arm"] = tuple(args.mid_arm)
    if args.no_mid_arm:
        opts["mid_arm"] = None
    return ExploreSpecIn(course=course, policy=args.policy, seed=seed, frontiers=fp, **opts)


def _trial(spec: ExploreSpecIn, cfg: Config, png: Path | None) -> dict:
    """Run one trial (in this process or a pool's) and return its row; with a PNG
    directory, draw it there."""
    t0 = time.perf_counter()
    last: deque[str] = deque(maxlen=42)  # the binding limits of the last 0.5 s

    def on_tick(r) -> None:
        if r.limit is not None:
            last.append(f"{r.limit.source}" + ("-rev" if r.command.v_mps < 0 else ""))

    res = run_explore(spec, cfg, on_tick=on_tick)
    m = res.metrics
    if png is not None:
        from tacplan.plot import draw_trial
        png.mkdir(parents=True, exist_ok=True)
        draw_trial(res, png / f"{spec.course}-s{spec.seed}.png")
    return {"course": spec.course, "seed": spec.seed, "end": res.end, "success": m.success,
            "time_to_egress_s": m.time_to_egress_s, "path_ratio": m.path_ratio,
            "explored_area_m2": m.explored_area_m2,
            "contacts_per_m": m.base.contacts_per_m, "distance_m": m.base.distance_m,
            "arm_jammed_s": m.arm_jammed_s,
            "sim_s": res.sim_time_s, "end_xy": [float(v) for v in res.true_xy[-1, 1:]],
            "wall_s": time.perf_counter() - t0,
            "last_limit": Counter(last).most_common(1)[0][0] if last else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--course", nargs="*", default=list(COURSES))
    ap.add_argument("--policy", default="layered-dstar")
    on_off = argparse.BooleanOptionalAction  # --x / --no-x; unset: ExploreSpecIn's default
    ap.add_argument("--guard", action=on_off, default=None,
                    help="body guard + active sensing (ExploreSpecIn.body_guard)")
    ap.add_argument("--inflation", type=float, default=None, help="lethal inflation (m)")
    ap.add_argument("--turn", type=float, default=None, help="frontier turn_m_per_rad")
    ap.add_argument("--outward", type=float, default=None, help="frontier outward_per_m")
    ap.add_argument("--wall-close", type=float, default=None,
                    help="frontier wall_close_m (0: plain gain; default FrontierParams')")
    ap.add_argument("--clearance", type=float, default=None, help="frontier clearance_m")
    ap.add_argument("--min-distance", type=float, default=None, metavar="M",
                    help="frontier min_distance_m (nearer targets are skipped)")
    ap.add_argument("--tight", type=float, default=None, metavar="S",
                    help="frontier tight_score (gap frontiers without clearance, score x S)")
    ap.add_argument("--path-clearance", type=float, default=None, metavar="M",
                    help="cost field clearance band (ExploreSpecIn.path_clearance_m)")
    ap.add_argument("--path-clearance-cost", type=float, default=None, metavar="C",
                    help="its extra cost at the lethal edge (path_clearance_cost)")
    ap.add_argument("--switch", type=float, default=None,
                    help="goal switch_ratio (inf: keep a goal until reached or gone)")
    ap.add_argument("--pivot", action=on_off, default=None, help="ExploreSpecIn.pivot_guard")
    ap.add_argument("--commit", action=on_off, default=None, help="ExploreSpecIn.commit")
    ap.add_argument("--guard-turn", type=_or_off(float), default=None, metavar="W|off",
                    help="body guard turn_radps (ExploreSpecIn.guard_turn)")
    ap.add_argument("--probe-wait", action=on_off, default=None,
                    help="ExploreSpecIn.probe_wait")
    ap.add_argument("--maneuver", action=on_off, default=None,
                    help="ExploreSpecIn.maneuver")
    ap.add_argument("--turn-room", action=on_off, default=None,
                    help="ExploreSpecIn.turn_room")
    ap.add_argument("--pivot-strict", action=on_off, default=None,
                    help="ExploreSpecIn.pivot_strict")
    ap.add_argument("--guard-turn-hold", type=_or_off(float), default=None, metavar="S|off",
                    help="body guard turn_hold_s (ExploreSpecIn.guard_turn_hold)")
    ap.add_argument("--lift-bans", action=on_off, default=None,
                    help="ExploreSpecIn.lift_bans")
    ap.add_argument("--touch-guard", action=on_off, default=None,
                    help="ExploreSpecIn.touch_guard (with --no-guard)")
    ap.add_argument("--blind", type=_or_off(int), default=None, metavar="N|off",
                    help="body guard blind_cells (ExploreSpecIn.blind_cells)")
    ap.add_argument("--grow", type=float, default=None,
                    help="guards' grow_m (ExploreSpecIn.grow_m)")
    ap.add_argument("--reverse-blind", type=_or_off(int), default=None, metavar="N|off",
                    help="guards' reverse_blind_cells (ExploreSpecIn.reverse_blind)")
    ap.add_argument("--guard-recovery", action=on_off, default=None,
                    help="ExploreSpecIn.guard_recovery")
    ap.add_argument("--give-up", type=_or_off(float), default=None, metavar="S|off",
                    help="ExploreSpecIn.recovery_give_up_s")
    ap.add_argument("--stall-rad", type=_or_off(float), default=None, metavar="RAD|off",
                    help="ExploreSpecIn.recovery_stall_rad (a net turn that is progress)")
    ap.add_argument("--hold-near", action=on_off, default=None,
                    help="ExploreSpecIn.hold_near (a goal nearer than min_distance is kept)")
    ap.add_argument("--ahead", type=_or_off(float), default=None, metavar="DEG|off",
                    help="ExploreSpecIn.ahead_deg (near frontiers ahead, pushed out)")
    ap.add_argument("--arm-release", action=on_off, default=None,
                    help="ExploreSpecIn.arm_release (a jammed arm freed by a body shift)")
    ap.add_argument("--release-unknown", type=_or_off(float), default=None, metavar="M|off",
                    help="ExploreSpecIn.release_unknown_m (arm release when nothing known "
                         "holds the arm)")
    ap.add_argument("--sense-amp", type=_or_off(float), default=None, metavar="DEG|off",
                    help="ExploreSpecIn.sense_amp_deg (the sensing sweep's reach to each side)")
    ap.add_argument("--jam-blind", action=on_off, default=None,
                    help="ExploreSpecIn.jam_blind (a jammed arm confirms nothing)")
    ap.add_argument("--held-wait", action=on_off, default=None,
                    help="ExploreSpecIn.held_wait (no sensing wait while the arm is held)")
    ap.add_argument("--jam-outside", type=_or_off(float), default=None, metavar="DEG|off",
                    help="ExploreSpecIn.jam_outside_deg (jammed: held beyond the sweep)")
    ap.add_argument("--recovery", action=on_off, default=None, help="ExploreSpecIn.recovery")
    ap.add_argument("--lean", action=on_off, default=None, help="ExploreSpecIn.sense_lean")
    ap.add_argument("--mid-arm", type=float, nargs=2, default=None,
                    metavar=("BEND_RAD", "FRAC"), help="ExploreSpecIn.mid_arm")
    ap.add_argument("--no-mid-arm", action="store_true", help="ExploreSpecIn.mid_arm = None")
    ap.add_argument("--png", type=Path, default=None, help="draw each trial into this dir")
    ap.add_argument("--json", type=Path, default=None, help="write the rows to this file")
    ap.add_argument("--ban", type=float, default=None, metavar="S",
                    help="how long a failed or stalled-on goal is out (ExploreSpecIn.ban_s)")
    ap.add_argument("--triangulate", action=on_off, default=None,
                    help="mid-arm corners from intersected stall lines (mid_arm_triangulate)")
    ap.add_argument("--ban-reached", action=on_off, default=None,
                    help="a goal reached while still a frontier is banned (ban_reached)")
    ap.add_argument("--workers", type=int, default=1,
                    help="trials in parallel on a process pool (1: in this process)")
    ap.add_argument("--against", type=Path, default=None, metavar="ROWS.json",
                    help="another run's --json rows: paired by course and seed, exact McNemar")
    ap.add_argument("--config", type=Path, default=None,
                    help="a config file over the defaults (e.g. [sim.odometry] to change drift)")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    specs = [_spec(args, course, seed) for course in args.course
             for seed in range(args.first_seed, args.first_seed + args.seeds)]
    rows: list[dict] = []
    pool = ProcessPoolExecutor(args.workers) if args.workers > 1 else None
    try:
        results = (pool.map if pool is not None else map)(_trial, specs, repeat(cfg),
                                                          repeat(args.png))
        for row in results:  # in seed order, as each finishes
            rows.append(row)
            print(f"{row['course']:<14} seed {row['seed']:>2}: {row['end']:<15} "
                  f"t {row['sim_s']:6.1f} s  ratio {_fmt(row['path_ratio'])}  at "
                  f"({row['end_xy'][0]:.2f}, {row['end_xy'][1]:.2f})  jammed "
                  f"{row['arm_jammed_s']:5.1f} s  wall {row['wall_s']:.0f} s  last "
                  f"{row['last_limit']}", flush=True)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    print()
    print(f"{'course':<14} {'success':>8} {'95% CI':>8} {'ends':<44} {'t_egress':>8} "
          f"{'ratio':>6} {'area m2':>7} {'cont/m':>6}")
    for course in args.course:
        rs = [r for r in rows if r["course"] == course]
        ok = [r for r in rs if r["success"]]
        ends = Counter(r["end"] for r in rs)
        ends_s = " ".join(f"{k}={v}" for k, v in sorted(ends.items()))
        ci = binomtest(len(ok), len(rs)).proportion_ci(0.95, method="wilson") if rs else None
        ci_s = f"{100 * ci.low:.0f}-{100 * ci.high:.0f}%" if ci is not None else "n/a"
        print(f"{course:<14} {len(ok):>3}/{len(rs):<4} {ci_s:>8} {ends_s:<44} "
              f"{_fmt(_med([r['time_to_egress_s'] for r in ok]), '.1f'):>8} "
              f"{_fmt(_med([r['path_ratio'] for r in ok])):>6} "
              f"{_fmt(_med([r['explored_area_m2'] for r in rs])):>7} "
              f"{_fmt(_med([r['contacts_per_m'] for r in rs])):>6}")
    if args.json is not None:
        with atomic_open(args.json, "w") as fh:
            fh.write(json.dumps(rows, indent=1))
    if args.against is not None:
        print()
        print(paired_table(_load_rows(args.against), rows))
    return 0


def _load_rows(path: Path) -> list[dict]:
    """The rows of a previous ``--json`` (a clear error naming the file when they are not)."""
    try:
        rows = json.loads(path.read_text())
        if not (isinstance(rows, list) and all({"course", "seed", "success"} <= set(r)
                                               for r in rows)):
            raise ValueError("not a list of rows with course, seed and success")
    except (OSError, ValueError) as exc:
        raise SystemExit(f"--against {path}: {exc}") from None
    return rows


def paired_table(a_rows: list[dict], b_rows: list[dict]) -> str:
    """Per course, the trials of B (this run) against A (``--against``) on the seeds both
    ran: successes, the seeds only one got out on, the exact McNemar p of the paired
    successes, and the median time to egress and path ratio over the seeds both got out on
    (A then B)."""
    a = {(r["course"], r["seed"]): r for r in a_rows}
    out = [f"{'course':<14} {'pairs':>5} {'A':>3} {'B':>3} {'McNemar p':>9}  "
           f"{'t_egress A/B':>13} {'ratio A/B':>11}  seeds only A | only B"]
    for course in dict.fromkeys(r["course"] for r in b_rows):
        pairs = [(a[course, r["seed"]], r) for r in b_rows
                 if r["course"] == course and (course, r["seed"]) in a]
        if not pairs:
            out.append(f"{course:<14} no seed in common")
            continue
        mc = mcnemar_exact([x["success"] for x, _ in pairs], [y["success"] for _, y in pairs])
        both = [(x, y) for x, y in pairs if x["success"] and y["success"]]

        def med(key: str, i: int, f: str, both=both) -> str:
            return _fmt(_med([p[i][key] for p in both]), f)

        only = " ".join(str(x["seed"]) for x, y in pairs if x["success"] and not y["success"])
        gained = " ".join(str(y["seed"]) for x, y in pairs if y["success"] and not x["success"])
        out.append(f"{course:<14} {len(pairs):>5} {sum(x['success'] for x, _ in pairs):>3} "
                   f"{sum(y['success'] for _, y in pairs):>3} {mc.p:>9.3f}  "
                   f"{med('time_to_egress_s', 0, '.1f'):>6}/"
                   f"{med('time_to_egress_s', 1, '.1f'):<6} "
                   f"{med('path_ratio', 0, '.2f'):>5}/{med('path_ratio', 1, '.2f'):<5}  "
                   f"{only or '-'} | "
                   f"{gained or '-'}")
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
