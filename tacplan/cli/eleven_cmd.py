"""``tacplan sim-endpoint`` (the simulated Eleven behind the real wire protocols) and
``tacplan eleven check CONFIG`` (connect to each device, report rates, loss, latency and
firmware versions, with the robot standing still)."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time

import numpy as np

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.hardware.eleven import Eleven
from tacplan.hardware.tactile_codec import FORMAT_VERSION
from tacplan.hardware.transports import parse_address
from tacplan.hardware.wiring import load_wiring
from tacplan.sim.course import load_course
from tacplan.sim.endpoint import SilEndpoint
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.types import Command

DEFAULT_PTY_LINK = "/tmp/tacplan-sil-vesc"


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``sim-endpoint`` and ``eleven check``."""
    s = sub.add_parser("sim-endpoint",
                       help="run the simulated Eleven behind the real wire protocols")
    s.add_argument("--udp", default="127.0.0.1:47010", metavar="HOST:PORT",
                   help="control link (ESP32) on PORT, tactile link (Nano) on PORT+1 "
                        "(default 127.0.0.1:47010)")
    s.add_argument("--pty", nargs="?", const=DEFAULT_PTY_LINK, default=DEFAULT_PTY_LINK,
                   metavar="LINK", help=f"symlink to the VESC pty (default {DEFAULT_PTY_LINK})")
    s.add_argument("--course", default="figure8", metavar="NAME|FILE")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--config", metavar="FILE", help="TOML config overriding the defaults")
    s.add_argument("--heartbeat-timeout-s", type=float, default=0.05,
                   help="the ESP32's heartbeat watchdog (default 0.05 s)")
    s.add_argument("--duration-s", type=float, help="stop after this many seconds")
    s.set_defaults(func=_sim_endpoint)

    e = sub.add_parser("eleven", help="the Eleven robot's hardware links")
    esub = e.add_subparsers(dest="eleven_command", metavar="SUBCOMMAND", required=True)
    c = esub.add_parser("check", help="connect to each device; print rates, loss, latency "
                                      "and firmware versions (the robot stands still)")
    c.add_argument("wiring", metavar="CONFIG", help="the wiring TOML file")
    c.add_argument("--duration-s", type=float, default=3.0)
    c.add_argument("--json", action="store_true", help="one JSON object on stdout")
    c.set_defaults(func=_check)


def _sim_endpoint(args: argparse.Namespace) -> int:
    host, port = parse_address(args.udp, "--udp")
    config = load_config(args.config)
    robot = SimRobot(load_course(args.course), SimParams.from_dict(None),
                     np.random.default_rng(args.seed), config)
    if not 0 < port < 65535:
        raise InputError(f"--udp {args.udp}: PORT must be in 1..65534 (PORT+1 is the tactile "
                         "link)")
    ep = SilEndpoint(robot, control=(host, port), tactile=(host, port + 1), pty_link=args.pty,
                     heartbeat_timeout_s=args.heartbeat_timeout_s)
    done = threading.Event()
    old = {s: signal.signal(s, lambda *_: done.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        c, t = ep.control_address, ep.tactile_address
        print(f"sim-endpoint: control udp {c[0]}:{c[1]}, tactile udp {t[0]}:{t[1]}, "
              f"vesc {ep.vesc_port}", flush=True)
        done.wait(args.duration_s)
        print(f"sim-endpoint: {ep.ticks} ticks, {len(ep.stops)} watchdog stops, "
              f"{ep.heartbeats} heartbeats", flush=True)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        ep.close()
    return 0


def _check(args: argparse.Namespace) -> int:
    wiring = load_wiring(args.wiring)
    with Eleven(wiring) as robot:
        t_end = time.monotonic() + args.duration_s
        while time.monotonic() < t_end:
            robot.read_samples()
            robot.send(Command.stop())
        s = robot.stats()
        vals = robot.vesc_values
        events = [f"{e.kind} {e.name}: {e.detail}" for e in robot.events]
    expected = s.samples + s.samples_lost
    report = {
        "wiring": args.wiring,
        "duration_s": round(s.uptime_s, 3),
        "tactile": {"rate_hz": round(s.tactile_rate_hz, 2), "samples": s.samples,
                    "lost": s.samples_lost,
                    "loss_pct": round(100.0 * s.samples_lost / expected, 3) if expected else 0,
                    "rejected": s.tactile_rejected, "format_version": FORMAT_VERSION},
        "esp32": {"status_rate_hz": round(s.status_rate_hz, 2), "status_frames": s.status_frames,
                  "rejected": s.control_rejected, "firmware": s.esp32_firmware,
                  "heartbeat_rtt_p50_ms": _ms(s.heartbeat_rtt_p50_s),
                  "heartbeat_rtt_p95_ms": _ms(s.heartbeat_rtt_p95_s)},
        "vesc": {"replies": s.vesc_replies, "rejected": s.vesc_rejected,
                 "parser_errors": s.vesc_parser_errors,
                 "fault": vals.fault_name if vals is not None else None,
                 "v_in_v": vals.v_in_v if vals is not None else None,
                 "firmware": "not queried (COMM_FW_VERSION is not in the codec yet)"},
        "faults": s.faults, "events": events,
    }
    if args.json:
        json.dump(report, sys.stdout)
        print()
        return 0 if s.faults == 0 else 1
    t, e, v = report["tactile"], report["esp32"], report["vesc"]
    print(f"tactile  {t['rate_hz']:7.2f} Hz  {t['samples']} samples, {t['lost']} lost "
          f"({t['loss_pct']} %), {t['rejected']} rejected, format v{t['format_version']}")
    print(f"esp32    {e['status_rate_hz']:7.2f} Hz  status, heartbeat RTT p50 "
          f"{e['heartbeat_rtt_p50_ms']} ms p95 {e['heartbeat_rtt_p95_ms']} ms, "
          f"{e['rejected']} rejected, firmware {e['firmware']}")
    print(f"vesc     {v['replies']} replies, {v['rejected']} rejected, fault {v['fault']}, "
          f"v_in {v['v_in_v']} V, firmware {v['firmware']}")
    for line in events:
        print(f"  {line}")
    return 0 if s.faults == 0 else 1


def _ms(x: float) -> float | None:
    return None if not math.isfinite(x) else round(x * 1e3, 2)


def _cli_main(argv: list[str]) -> int:
    """Run only these subcommands (before they are in ``tacplan.cli.COMMAND_MODULES``)."""
    from tacplan.cli import Parser

    parser = Parser(prog="tacplan")
    register(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)
