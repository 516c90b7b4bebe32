"""``tacplan run --robot eleven --config WIRING.toml``: the stack on the Eleven robot (or on
the SIL endpoint behind the same wire protocols), with the simulator's outputs: the MCAP
log, ``STEM.json`` (``{"summary", "run"}``), ``STEM.config.toml`` (the resolved planner
config), ``STEM.wiring.toml`` (a copy of the wiring file) and, with ``--png``, the figure.

``--config`` is the wiring file here; the planner config comes from ``--stack-config FILE``
(default: the built-in defaults). The robot must stand at the course's start pose: the
odometry starts there, so the course frame is the odometry frame at start. ``--task
explore`` needs a course with an ``egress`` region (in that frame); the run ends when the
odometry pose enters it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from tacplan.atomic import write_text
from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.experiments.explore import shortest_egress_m
from tacplan.experiments.robot_run import RobotRunSpec, run_robot
from tacplan.hardware.eleven import Eleven
from tacplan.hardware.wiring import load_wiring
from tacplan.sim.course import load_course


def _ms(x: float | None, nd: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x * 1e3:.{nd}f} ms"


def run_on_robot(args: argparse.Namespace) -> int:
    """The ``tacplan run`` handler for ``--robot eleven``; 130 when interrupted, else 0."""
    from tacplan.cli.run_cmd import _fresh_outputs, _latency, _live, _progress_bar

    if args.config is None:
        raise InputError(f"--robot {args.robot}: --config WIRING.toml is required (the "
                         "wiring file; the planner config goes in --stack-config)")
    policy = args.policy or "layered-dstar"
    wiring = load_wiring(args.config)
    cfg = load_config(args.stack_config)
    course = load_course(args.course)  # a bad course fails before any output is created
    out = Path(args.out)
    name = Path(args.course).stem if args.course.endswith(".toml") else args.course
    explore = args.task == "explore"
    stem = f"{name}-{'explore-' if explore else ''}{policy}-{args.robot}"
    spec = RobotRunSpec(course=args.course, task=args.task, policy=policy, gate=args.gate,
                        laps=args.laps, time_limit_s=args.time_limit,
                        log_path=out / f"{stem}.mcap", robot=args.robot, live=_live(args))
    spec.check()
    if explore:
        shortest_egress_m(course, cfg)  # no egress region: fail before any output
    _fresh_outputs(out, stem)
    bar = _progress_bar(not args.no_progress and sys.stderr.isatty())
    robot = Eleven(wiring, start=course.start)  # raises TransportError, leaving it stopped
    res = run_robot(spec, cfg, robot, progress=bar)
    if bar is not None:
        sys.stderr.write("\n")
    summary = res.summary()
    summary["log"] = str(res.log_path)
    summary["end"] = res.end
    if args.png:
        from tacplan.plot.robot_run import draw_robot_run

        png = out / f"{stem}.png"
        draw_robot_run(res, png)
        summary["png"] = str(png)
    meta = {"robot": args.robot, "task": args.task, "course": res.course.name, "policy": policy,
            "laps": args.laps, "time_limit_s": res.time_limit_s, "wiring": args.config,
            "config_digest": cfg.digest(), "wall_time_s": res.wall_time_s,
            "frame": "odometry = course frame at the start pose"}
    write_text(out / f"{stem}.json", json.dumps({"summary": summary, "run": meta}, indent=2))
    write_text(out / f"{stem}.config.toml", cfg.to_toml())
    write_text(out / f"{stem}.wiring.toml", Path(args.config).read_text(encoding="utf-8"))
    rc = 130 if res.end == "interrupted" else 0
    if args.json:
        print(json.dumps(summary))
        return rc
    m, lk, lp = res.metrics, res.link, res.loop
    expected = lk.get("samples", 0) + lk.get("samples_lost", 0)
    loss = 100.0 * lk.get("samples_lost", 0) / expected if expected else math.nan
    ex = res.explore
    if ex is None:
        task_rows = [
            ("result", f"{'SUCCESS' if m.success else 'FAIL'} ({res.end}), "
                       f"{m.repetitions} of {args.laps} repetitions"),
            ("time / distance", f"{m.time_s:.1f} s, {m.distance_m:.2f} m travelled, "
                                f"{m.progress_m:.2f} m of centre line (odometry)"),
            ("rate of advance", f"{m.rate_of_advance_mps:.3f} m/s")]
    else:
        ratio = "n/a" if ex.path_ratio is None else f"{ex.path_ratio:.2f}"
        task_rows = [
            ("result", f"{'SUCCESS' if m.success else 'FAIL'} ({res.end}; the egress by "
                       "odometry)"),
            ("time to egress", "n/a" if ex.time_to_egress_s is None else
             f"{ex.time_to_egress_s:.1f} s"),
            ("path", f"{m.distance_m:.2f} m travelled (odometry), shortest egress path "
                     f"{ex.shortest_egress_m:.2f} m on the course file, ratio {ratio}"),
            ("explored area", f"{ex.explored_area_m2:.2f} m² touch-confirmed free, "
                              f"{ex.goals_chosen} frontier goals"),
            ("arm jammed", f"{ex.arm_jammed_s:.1f} s (joint not following its sweep)")]
    rows = [
        ("robot / task / course / policy", f"{args.robot} ({args.config}) / {args.task} / "
                                           f"{res.course.name} / {policy}"),
        *task_rows,
        ("policy latency", _latency(m.latency)),
        ("loop latency", "n/a" if lp is None else
         f"p50 {lp.loop_p50_ms:.3f} ms, p99 {lp.loop_p99_ms:.3f} ms, max "
         f"{lp.loop_max_ms:.3f} ms (samples in -> command out); sample age p50 "
         f"{lp.sample_age_p50_ms:.1f} ms, {lp.samples_per_tick:.2f} samples/tick"),
        ("tactile link", f"{lk.get('tactile_rate_hz', math.nan):.1f} Hz, "
                         f"{lk.get('samples', 0)} samples, {lk.get('samples_lost', 0)} lost "
                         f"({loss:.2f} %), {lk.get('tactile_rejected', 0)} rejected"),
        ("control link", f"status {lk.get('status_rate_hz', math.nan):.1f} Hz, heartbeat "
                         f"RTT p50 {_ms(lk.get('heartbeat_rtt_p50_s'))} p95 "
                         f"{_ms(lk.get('heartbeat_rtt_p95_s'))}, firmware "
                         f"{lk.get('esp32_firmware', '?')}"),
        ("contacts per metre", f"{m.contacts_per_m:.2f} ({m.contact_onsets} onsets)"),
        ("heading reversals", f"{m.heading_reversals}"),
        ("command disagreement", "n/a (needs the true map)"),
        ("body collisions", "n/a (no body-contact sensor, no truth)"),
        ("faults", f"{dict(m.faults) or 'none'}"),
        ("log", str(res.log_path)),
    ]
    if "png" in summary:
        rows.append(("figure", summary["png"]))
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    return rc
