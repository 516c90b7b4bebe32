"""``tacplan run`` (one trial on the simulator) and ``tacplan courses``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tacplan.atomic import write_text
from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.experiments.trial import LIGHTING, POLICY_NAMES, TrialSpecIn, run_trial
from tacplan.sim.course import list_courses, load_course


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``courses``."""
    r = sub.add_parser("run", help="run one trial on the simulator (or on Eleven: --robot)")
    r.add_argument("--course", default="figure8", metavar="NAME|FILE",
                   help="a shipped course (see `tacplan courses`) or a course TOML file")
    r.add_argument("--lighting", default="indoor", choices=LIGHTING)
    r.add_argument("--task", default="route", choices=("route", "explore"),
                   help="route: follow the course's route (default); explore: no route, "
                        "frontier goals from the entry to the course's egress")
    r.add_argument("--policy", default=None, choices=POLICY_NAMES,
                   help="a reactive policy, tdstar (D* Lite + follower) or a layered stack "
                        "(default m3; layered-dstar for --task explore)")
    r.add_argument("--gate", choices=("mpc", "none"),
                   help="the speed gate (default: mpc for the layered stacks, else none)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--laps", type=int, default=1, help="repetitions to complete")
    r.add_argument("--out", default="out/run", metavar="DIR",
                   help="folder for the MCAP log, the PNG and the summary (default out/run)")
    r.add_argument("--config", metavar="FILE",
                   help="TOML config overriding the defaults; with --robot eleven: the "
                        "wiring file (docs/formats.md)")
    r.add_argument("--robot", default="sim", choices=("sim", "eleven"),
                   help="sim: the simulator (default); eleven: the robot (or the SIL "
                        "endpoint) named by the --config wiring file, standing at the "
                        "course's start pose (the odometry frame = the course frame); "
                        "default policy layered-dstar")
    r.add_argument("--stack-config", metavar="FILE",
                   help="with --robot eleven: the planner config TOML (default: built-in)")
    r.add_argument("--time-limit", type=float, metavar="S",
                   help="with --robot eleven: end after S s (default laps x the course's)")
    r.add_argument("--json", action="store_true",
                   help="print exactly one JSON object (the summary) on stdout")
    r.add_argument("--png", action="store_true",
                   help="draw the true trajectory over the course and the final memory")
    r.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    r.add_argument("--live", action="store_true",
                   help="serve the run live over the Foxglove WebSocket protocol (open "
                        "Foxglove → Open connection → Foxglove WebSocket → the ws:// URL "
                        "printed on stderr); the simulator then runs at real time")
    r.add_argument("--port", type=int, default=8765,
                   help="--live: the port to serve on (default 8765; 0: any free port)")
    r.add_argument("--live-host", default="127.0.0.1", metavar="HOST",
                   help="--live: the address to bind (default 127.0.0.1; 0.0.0.0 serves "
                        "other machines)")
    r.add_argument("--live-speed", type=float, default=1.0, metavar="X",
                   help="--live: simulated seconds per wall second (default 1 = real time; "
                        "0 = as fast as the simulator goes; a robot is never paced)")
    r.set_defaults(func=_run)
    c = sub.add_parser("courses", help="list the shipped courses")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_courses)


def _progress_bar(enabled: bool):
    if not enabled:
        return None

    def show(t_s: float, limit_s: float) -> None:
        frac = min(t_s / limit_s, 1.0) if limit_s > 0 else 1.0
        n = int(frac * 30)
        sys.stderr.write(f"\r  [{'#' * n}{'.' * (30 - n)}] sim {t_s:6.1f} s / {limit_s:.0f} s")
        sys.stderr.flush()

    return show


def _live(args: argparse.Namespace):
    """``--live``: the live view's options (the URL printed on stderr once it listens).
    A robot runs in real time already: it is never paced (``speed`` 0)."""
    if not args.live:
        return None
    from tacplan.live import LiveOptions

    def announce(url: str) -> None:
        print(f"live view: {url} (Foxglove → Open connection → Foxglove WebSocket)",
              file=sys.stderr, flush=True)

    speed = args.live_speed if getattr(args, "robot", "sim") == "sim" else 0.0
    return LiveOptions(args.live_host, args.port, speed, announce)


def _fresh_outputs(out: Path, stem: str) -> None:
    """Create ``out``; a rerun of the same trial replaces its outputs (the log writer never
    overwrites a file)."""
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob(f"{stem}.*"):
        old.unlink()


def _latency(lat) -> str:
    return "n/a" if lat is None else \
        f"p50 {lat.p50_ms:.3f} ms, p95 {lat.p95_ms:.3f} ms, p99 {lat.p99_ms:.3f} ms"


def _report(args: argparse.Namespace, cfg, out: Path, stem: str, res, meta: dict,
            rows: list[tuple[str, str]]) -> int:
    """Write the figure, the summary JSON and the resolved config; print the summary (one
    JSON object with ``--json``, else the table ``rows`` plus the output files)."""
    summary = res.metrics.to_json_dict()
    summary["log"] = str(res.log_path)
    summary["end"] = res.end
    if args.png:
        from tacplan.plot import draw_trial

        png = out / f"{stem}.png"
        draw_trial(res, png)
        summary["png"] = str(png)
    meta = {**meta, "lux": res.lux, "seed": args.seed, "config_digest": cfg.digest(),
            "wall_time_s": res.wall_time_s}
    write_text(out / f"{stem}.json", json.dumps({"summary": summary, "run": meta}, indent=2))
    write_text(out / f"{stem}.config.toml", cfg.to_toml())
    if args.json:
        print(json.dumps(summary))
        return 0
    rows = [*rows, ("log", str(res.log_path))]
    if "png" in summary:
        rows.append(("figure", summary["png"]))
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    return 0


def _run(args: argparse.Namespace) -> int:
    if args.robot != "sim":
        from tacplan.cli.robot_cmd import run_on_robot

        return run_on_robot(args)
    if args.stack_config is not None or args.time_limit is not None:
        raise InputError("--stack-config and --time-limit need --robot eleven (the "
                         "simulator's config is --config)")
    if args.task == "explore":
        return _explore(args)
    if args.policy is None:
        args.policy = "m3"
    cfg = load_config(args.config)
    out = Path(args.out)
    name = Path(args.course).stem if args.course.endswith(".toml") else args.course
    stem = f"{name}-{args.policy}-{args.lighting}-s{args.seed}"
    spec = TrialSpecIn(course=args.course, policy=args.policy, lighting=args.lighting,
                       seed=args.seed, laps=args.laps, log_path=out / f"{stem}.mcap",
                       gate=args.gate, live=_live(args))
    spec.check()
    load_course(args.course)  # a bad course fails before any output is created
    _fresh_outputs(out, stem)
    bar = _progress_bar(not args.no_progress and sys.stderr.isatty())
    res = run_trial(spec, cfg, progress=bar)
    if bar is not None:
        sys.stderr.write("\n")
    m = res.metrics
    rows = [
        ("course / policy / lighting", f"{res.course.name} / {args.policy} / {args.lighting}"
                                       f" ({res.lux:.1f} lx), seed {args.seed}"),
        ("result", f"{'SUCCESS' if m.success else 'FAIL'} ({res.end}), "
                   f"{m.repetitions} of {args.laps} repetitions"),
        ("time / distance", f"{m.time_s:.1f} s, {m.distance_m:.2f} m travelled, "
                            f"{m.progress_m:.2f} m of centre line"),
        ("rate of advance", f"{m.rate_of_advance_mps:.3f} m/s"),
        ("policy latency", _latency(m.latency)),
        ("contacts per metre", f"{m.contacts_per_m:.2f} ({m.contact_onsets} onsets)"),
        ("heading reversals", f"{m.heading_reversals}"),
        ("command disagreement", "n/a" if m.command_disagreement is None else
         f"{m.command_disagreement:.3f}"),
        ("body collisions / faults", f"{m.body_collisions} / {dict(m.faults) or 'none'}"),
        ("simulated", f"{res.sim_time_s:.1f} s in {res.wall_time_s:.1f} s "
                      f"({res.sim_time_s / max(res.wall_time_s, 1e-9):.0f}x real time)"),
    ]
    meta = {"course": res.course.name, "policy": args.policy, "lighting": args.lighting,
            "laps": args.laps}
    return _report(args, cfg, out, stem, res, meta, rows)


def _explore(args: argparse.Namespace) -> int:
    """``tacplan run --task explore``: the explore trial, with run's output conventions."""
    from tacplan.experiments.explore import ExploreSpecIn, run_explore, shortest_egress_m

    if args.policy is None:
        args.policy = "layered-dstar"
    cfg = load_config(args.config)
    out = Path(args.out)
    name = Path(args.course).stem if args.course.endswith(".toml") else args.course
    stem = f"{name}-explore-{args.policy}-{args.lighting}-s{args.seed}"
    spec = ExploreSpecIn(course=args.course, policy=args.policy, lighting=args.lighting,
                         seed=args.seed, log_path=out / f"{stem}.mcap", gate=args.gate,
                         live=_live(args))
    spec.check()
    shortest_egress_m(load_course(args.course), cfg)  # no egress: fail before any output
    _fresh_outputs(out, stem)
    bar = _progress_bar(not args.no_progress and sys.stderr.isatty())
    res = run_explore(spec, cfg, progress=bar)
    if bar is not None:
        sys.stderr.write("\n")
    m, b = res.metrics, res.metrics.base

    def opt(x: float | None, fmt: str) -> str:
        return "n/a" if x is None else format(x, fmt)

    rows = [
        ("task / course / policy", f"explore / {res.course.name} / {args.policy} / "
                                   f"{args.lighting} ({res.lux:.1f} lx), seed {args.seed}"),
        ("result", f"{'SUCCESS' if m.success else 'FAIL'} ({res.end})"),
        ("time to egress", f"{opt(m.time_to_egress_s, '.1f')} s"),
        ("path", f"{b.distance_m:.2f} m travelled, shortest egress path "
                 f"{m.shortest_egress_m:.2f} m, ratio {opt(m.path_ratio, '.2f')}"),
        ("explored area", f"{m.explored_area_m2:.2f} m² touch-confirmed free, "
                          f"{m.goals_chosen} frontier goals"),
        ("arm jammed", f"{m.arm_jammed_s:.1f} s (joint not following its sweep)"),
        ("contacts per metre", f"{b.contacts_per_m:.2f} ({b.contact_onsets} onsets)"),
        ("policy latency", _latency(b.latency)),
        ("body collisions / faults", f"{b.body_collisions} / {dict(b.faults) or 'none'}"),
        ("simulated", f"{res.sim_time_s:.1f} s in {res.wall_time_s:.1f} s"),
    ]
    meta = {"task": "explore", "course": res.course.name, "policy": args.policy,
            "lighting": args.lighting}
    return _report(args, cfg, out, stem, res, meta, rows)


def _courses(args: argparse.Namespace) -> int:
    rows = []
    for name in list_courses():
        c = load_course(name)
        rows.append({"name": name, "description": c.description, "lane_m": c.lane_m,
                     "centre_line_m": round(c.route.length_m, 3),
                     "time_limit_s": c.time_limit_s})
    if args.json:
        print(json.dumps(rows))
        return 0
    w = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{w}}  lane {r['lane_m']:.1f} m, centre line "
              f"{r['centre_line_m']:.1f} m, limit {r['time_limit_s']:.0f} s  {r['description']}")
    return 0
