"""``tacplan sim-endpoint`` (the simulated Eleven behind the real wire protocols),
``tacplan eleven check CONFIG`` (connect to each device, report rates, loss, latency and
firmware versions, with the robot standing still) and ``tacplan eleven calibrate CONFIG
[--write]`` (read the Nano's calibration characteristic, compare it with the wiring file's
``[tactile.calibration]``, and with ``--write`` store the wiring's constants on the Nano).

The Nano's characteristics are reached over the wiring's ``[tactile]`` link: GATT reads and
writes over BLE, the request datagrams of :mod:`tacplan.hardware.tactile_codec` (``UDP_*``)
over UDP (the SIL endpoint answers them); a serial tactile link has no such requests."""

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
from tacplan.errors import InputError, TransportError
from tacplan.hardware import tactile_codec as tc
from tacplan.hardware.eleven import CALIBRATION_UUID, DEVICE_INFO_UUID, Eleven, open_link
from tacplan.hardware.tactile_codec import FORMAT_VERSION
from tacplan.hardware.transports import BleTransport, parse_address
from tacplan.hardware.wiring import LinkSpec, load_wiring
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
    k = esub.add_parser("calibrate", help="read the Nano's calibration constants and compare "
                                          "them with the wiring file's [tactile.calibration]; "
                                          "--write stores the wiring's constants on the Nano")
    k.add_argument("wiring", metavar="CONFIG", help="the wiring TOML file")
    k.add_argument("--write", action="store_true",
                   help="write the wiring's constants, then read them back")
    k.add_argument("--timeout-s", type=float, default=1.0,
                   help="per request over UDP (repeated every 0.2 s), per GATT operation "
                        "over BLE (default 1 s)")
    k.add_argument("--json", action="store_true", help="one JSON object on stdout")
    k.set_defaults(func=_calibrate)


def _sim_endpoint(args: argparse.Namespace) -> int:
    host, port = parse_address(args.udp, "--udp")
    config = load_config(args.config)
    robot = SimRobot(load_course(args.course), SimParams.from_config(config),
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
        cs = robot.course.start
        print(f"sim-endpoint: control udp {c[0]}:{c[1]}, tactile udp {t[0]}:{t[1]}, "
              f"vesc {ep.vesc_port}; course {robot.course.name} (the robot at its start "
              f"({cs.x_m:.2f}, {cs.y_m:.2f}); run with the same --course), seed {args.seed}",
              flush=True)
        done.wait(args.duration_s)
        print(f"sim-endpoint: {ep.ticks} ticks, {len(ep.stops)} watchdog stops, "
              f"{ep.heartbeats} heartbeats", flush=True)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        ep.close()
    return 0


class NanoLink:
    """The Nano's calibration and device-info characteristics over a ``[tactile]`` link.

    BLE: GATT reads and acknowledged writes. UDP: the request datagrams of
    :mod:`~tacplan.hardware.tactile_codec`, repeated every 0.2 s until the reply (other
    datagrams, such as notifications, are skipped). Raises :class:`TransportError` for a
    serial link, when the link cannot be opened, or when the Nano does not answer within
    ``timeout_s``.
    """

    RESEND_S = 0.2

    def __init__(self, spec: LinkSpec, where: str, timeout_s: float = 1.0) -> None:
        if spec.kind not in ("udp", "ble"):
            raise TransportError(f"{where}: the Nano's calibration needs a udp or ble link, "
                                 f"not {spec.kind!r}")
        self.where = where
        self.timeout_s = timeout_s
        self.link = open_link(spec, where)

    def close(self) -> None:
        """Close the link; safe to call twice."""
        self.link.close()

    def __enter__(self) -> NanoLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _request(self, data: bytes, kind: int, what: str) -> bytes:
        t_end = time.monotonic() + self.timeout_s
        next_send = 0.0
        while (now := time.monotonic()) < t_end:
            if now >= next_send:
                self.link.send(data)
                next_send = now + self.RESEND_S
            got = self.link.recv(min(t_end, next_send) - now)
            reply = tc.decode_udp_reply(got) if got else None
            if reply is not None and reply[0] == kind:
                return reply[1]
        raise TransportError(f"{self.where}: the Nano did not answer {what} within "
                             f"{self.timeout_s:g} s")

    def read_calibration(self) -> bytes:
        """The stored calibration payload (20 bytes when the Nano is healthy)."""
        if isinstance(self.link, BleTransport):
            return self.link.read_char(CALIBRATION_UUID, self.timeout_s)
        return self._request(bytes((tc.UDP_CAL_READ,)), tc.UDP_CAL_REPLY, "a calibration read")

    def write_calibration(self, payload: bytes) -> bytes:
        """Write ``payload``; returns what the Nano stores afterwards (the old constants when
        it refused the write)."""
        if isinstance(self.link, BleTransport):
            self.link.write_char(CALIBRATION_UUID, payload, self.timeout_s)
            return self.read_calibration()
        return self._request(bytes((tc.UDP_CAL_WRITE,)) + payload, tc.UDP_CAL_REPLY,
                             "a calibration write")

    def read_info(self) -> tc.DeviceInfo | None:
        """The device-info characteristic (None when its payload is malformed)."""
        if isinstance(self.link, BleTransport):
            data = self.link.read_char(DEVICE_INFO_UUID, self.timeout_s)
        else:
            data = self._request(bytes((tc.UDP_INFO_READ,)), tc.UDP_INFO_REPLY,
                                 "a device-info read")
        return tc.decode_device_info(data)


_CAL_FIELDS = ("r_fixed_ohm", "k_n_per_s", "force_max_n", "force_step_n", "adc_max",
               "bend_gain_rad_per_count", "bend_offset_counts")


def _cal_dict(cal: tc.TactileCalibration | None) -> dict[str, float] | None:
    if cal is None:
        return None
    f32 = ("r_fixed_ohm", "k_n_per_s", "bend_gain_rad_per_count", "bend_offset_counts")
    return {f: float(np.float32(getattr(cal, f))) if f in f32 else getattr(cal, f)
            for f in _CAL_FIELDS}


def _calibrate(args: argparse.Namespace) -> int:
    wiring = load_wiring(args.wiring)
    wanted = wiring.tactile.calibration
    payload = tc.encode_calibration(wanted)  # the wiring must be encodable even to compare
    with NanoLink(wiring.tactile.link, f"{wiring.source}: [tactile]", args.timeout_s) as nano:
        info = nano.read_info()
        before = nano.read_calibration()
        after = nano.write_calibration(payload) if args.write else None
    dev = tc.decode_calibration(before)
    dev_cal = dev if isinstance(dev, tc.TactileCalibration) else None
    diffs = tc.calibration_differences(dev_cal, wanted) if dev_cal is not None else None
    stored = after if after is not None else before
    matches = stored == payload
    report = {
        "wiring": args.wiring,
        "nano": None if info is None else {
            "firmware": info.firmware, "format_version": info.format_version,
            "calibration_version": info.calibration_version},
        "device": _cal_dict(dev_cal),
        "device_payload": before.hex(),
        "device_fault": None if dev_cal is not None else dev.name.lower(),  # type: ignore[union-attr]
        "wiring_calibration": _cal_dict(wanted),
        "differences": None if diffs is None else [
            {"field": f, "device": a, "wiring": b} for f, a, b in diffs],
        "written": bool(args.write),
        "write_refused": bool(args.write) and not matches,
        "matches": matches,
    }
    if args.json:
        json.dump(report, sys.stdout)
        print()
        return 0 if matches else 1
    nano_line = "no device info" if info is None else (
        f"firmware {info.firmware}, notification format v{info.format_version}, "
        f"calibration format v{info.calibration_version}")
    print(f"nano     {nano_line}")
    if dev_cal is None:
        print(f"device   unreadable calibration ({report['device_fault']}): {before.hex()}")
    else:
        print("device   " + " ".join(f"{k}={v:g}" for k, v in report["device"].items()))
    print("wiring   " + " ".join(f"{k}={v:g}" for k, v in report["wiring_calibration"].items()))
    if diffs == []:
        print("the Nano holds the wiring file's constants")
    elif diffs is not None:
        for f, a, b in diffs:
            print(f"differs  {f}: device {a:g}, wiring {b:g}")
    if args.write:
        print("written; read back " + ("matches" if matches else
                                       "DIFFERS: the Nano refused the write"))
    elif not matches:
        print("run with --write to store the wiring file's constants on the Nano")
    return 0 if matches else 1


def _nano_info(wiring_spec: LinkSpec, where: str) -> str:
    """The Nano's firmware line for ``eleven check`` (before the driver takes the link)."""
    if wiring_spec.kind not in ("udp", "ble"):
        return "not available over a serial link"
    try:
        with NanoLink(wiring_spec, where, 0.6) as nano:
            info = nano.read_info()
    except TransportError as exc:
        return f"no answer ({exc})"
    return "malformed device info" if info is None else (
        f"{info.firmware} (notification format v{info.format_version}, calibration format "
        f"v{info.calibration_version})")


def _check(args: argparse.Namespace) -> int:
    wiring = load_wiring(args.wiring)
    nano_fw = _nano_info(wiring.tactile.link, f"{wiring.source}: [tactile]")
    with Eleven(wiring) as robot:
        vesc_fw = robot.query_vesc_firmware()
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
                    "rejected": s.tactile_rejected, "format_version": FORMAT_VERSION,
                    "firmware": nano_fw},
        "esp32": {"status_rate_hz": round(s.status_rate_hz, 2), "status_frames": s.status_frames,
                  "rejected": s.control_rejected, "firmware": s.esp32_firmware,
                  "heartbeat_rtt_p50_ms": _ms(s.heartbeat_rtt_p50_s),
                  "heartbeat_rtt_p95_ms": _ms(s.heartbeat_rtt_p95_s)},
        "vesc": {"replies": s.vesc_replies, "rejected": s.vesc_rejected,
                 "parser_errors": s.vesc_parser_errors,
                 "fault": vals.fault_name if vals is not None else None,
                 "v_in_v": vals.v_in_v if vals is not None else None,
                 "firmware": vesc_fw.describe() if vesc_fw is not None else "no reply to "
                             "COMM_FW_VERSION",
                 "firmware_detail": None if vesc_fw is None else {
                     "major": vesc_fw.major, "minor": vesc_fw.minor,
                     "hw_name": vesc_fw.hw_name, "fw_name": vesc_fw.fw_name,
                     "uuid": vesc_fw.uuid.hex() if vesc_fw.uuid is not None else None,
                     "hw_type": vesc_fw.hw_type_name, "test_version": vesc_fw.test_version,
                     "has_motor_estop": vesc_fw.has_motor_estop}},
        "faults": s.faults, "events": events,
    }
    if vesc_fw is not None and wiring.vesc.has_motor_estop and not vesc_fw.has_motor_estop:
        events.append(f"warning: [vesc].has_motor_estop = true but firmware {vesc_fw.version} "
                      "has no COMM_MOTOR_ESTOP (6.06 and later)")
    if args.json:
        json.dump(report, sys.stdout)
        print()
        return 0 if s.faults == 0 else 1
    t, e, v = report["tactile"], report["esp32"], report["vesc"]
    print(f"tactile  {t['rate_hz']:7.2f} Hz  {t['samples']} samples, {t['lost']} lost "
          f"({t['loss_pct']} %), {t['rejected']} rejected, format v{t['format_version']}, "
          f"firmware {t['firmware']}")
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
