"""The Eleven driver: the real robot behind :class:`tacplan.types.Robot`.

Three links (see :mod:`tacplan.hardware.wiring`): tactile notifications from the Nano 33
BLE, control frames to and from the ESP32-S3, and the VESC UART of the tentacle joint.
Single-threaded: every call drains the links without blocking (``read_samples`` waits for
the next tactile sample, at most one watchdog timeout), so the stack's tick is clocked by the
sensor as on the simulator. Time is the injected ``clock`` minus its value at construction.

**Safety, failing toward stop at every layer**

1. *Watchdogs* (:mod:`tacplan.hardware.watchdog`): no tactile sample for ``timeout_periods``
   periods, no ESP32 STATUS within ``status_timeout_s``, no VESC telemetry within
   ``telemetry_timeout_s``: the driver latches a fault event, sends zero body commands and
   releases the joint (SET_CURRENT 0). The latch clears only through :meth:`Eleven.reset_faults`
   (or, with ``[limits].auto_resume``, once every input is healthy again).
2. *Commands* are clamped to ``[limits]`` and rate-limited: speeding up (away from zero) is
   limited to ``accel_mps2`` / ``omega_accel_radps2``; slowing down toward zero is immediate.
   A non-finite command becomes a stop and a fault event. The tentacle's target is clamped
   to ``±joint_max_rad`` and its sweep rate to ``sweep_rate_max_hz``.
3. *Liveness is tied to the stack*: heartbeats go out only from :meth:`Eleven.send`, and the
   VESC app timeout (200-300 ms, set in the VESC) is reset only by the SET_POS that ``send``
   issues while healthy. A stack that stops ticking stops the body (the ESP32's heartbeat
   watchdog) and releases the joint (the VESC's timeout) without any help from this process.
4. *E-stop*: :meth:`Eleven.estop` (from a signal, a key) or the ESP32's button (an ESTOP frame
   or the STATUS e-stop flag) sends a zero body command, an ESTOP frame and MOTOR_ESTOP (or
   SET_CURRENT 0 without that firmware), latched for the driver's lifetime.
5. *Exit*: :meth:`Eleven.close` (also via ``with``, and at interpreter exit) sends a zero body
   command and releases the joint before closing the links.

Telemetry that is NaN or out of range is rejected by the codecs (and the joint angle beyond
its travel by this driver), counted in :meth:`Eleven.stats`, and never passed on.

Over UDP the tactile link is a stand-in for BLE (the SIL endpoint, or a BLE-to-UDP bridge):
the host subscribes by sending the one-byte datagram :data:`TACTILE_SUBSCRIBE`, repeated every
second, like BLE's notification-enable write.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from tacplan.hardware import control_codec as cc
from tacplan.hardware import vesc
from tacplan.hardware.tactile_codec import TactileStream
from tacplan.hardware.transports import (
    BleTransport,
    SerialTransport,
    Transport,
    TransportError,
    UdpTransport,
    parse_address,
)
from tacplan.hardware.watchdog import InputWatchdog, WatchdogSet, WatchdogTrip
from tacplan.hardware.wiring import LinkSpec, Wiring
from tacplan.types import Command, Pose2, RobotState, SweepMode, TactileSample, wrap_angle

log = logging.getLogger(__name__)

TACTILE_SUBSCRIBE = b"\x01"
"""The datagram that subscribes to tactile notifications over UDP."""

VESC_TELEMETRY_MASK = (1 << 2) | (1 << 7) | (1 << 8) | (1 << 15) | (1 << 16) | (1 << 21)
"""GET_VALUES_SELECTIVE fields polled: motor current, erpm, v_in, fault, pid_pos, status."""

MOTOR_ESTOP_HOLD_S = 5.0
"""How long one MOTOR_ESTOP keeps the VESC released; re-sent at half this while e-stopped."""


STATUS_PERIOD_WINDOW = 256
"""STATUS frames over which the ESP32's sending period is estimated (≈ 6 s at 40 Hz). The
odometry integrates each STATUS velocity over that period, not over the host's arrival gap:
the ESP32 sends at a fixed rate (``STATUS_PERIOD_MS`` in its sketch), so every frame stands
for one period, while arrival gaps carry the host's and the link's jitter (a burst after a
stall gave one frame the whole gap and the rest none: a 0.3 m drift in 45 s in SIL at load
7, against 0.04 m for the simulator's own odometry). Lost frames lengthen the estimate, so
the total time stays covered."""

STATUS_PERIOD_MIN_FRAMES = 16
"""Below this many STATUS frames the arrival gap is used."""


TACTILE_SERVICE_UUID = "7ac7a100-0001-4c3e-9b1d-7ac7e1e7e000"
"""The Nano's tactile GATT service (the sketch must use the same UUIDs)."""

TACTILE_NOTIFY_UUID = "7ac7a100-0002-4c3e-9b1d-7ac7e1e7e000"
"""The characteristic notifying tactile frames (format: tactile_codec)."""

CALIBRATION_UUID = "7ac7a100-0003-4c3e-9b1d-7ac7e1e7e000"
"""The writable calibration characteristic (payload: tactile_codec.encode_calibration)."""

DEVICE_INFO_UUID = "7ac7a100-0004-4c3e-9b1d-7ac7e1e7e000"
"""The read-only device-info characteristic (format and firmware versions:
tactile_codec.DeviceInfo)."""


def open_link(spec: LinkSpec, where: str) -> Transport:
    """Open the transport a wiring entry names; raises TransportError."""
    if spec.kind == "udp":
        return UdpTransport(("0.0.0.0", 0) if not spec.address.startswith("127.")
                            else ("127.0.0.1", 0), parse_address(spec.address, where))
    if spec.kind == "serial":
        return SerialTransport(spec.port, spec.baud)
    if spec.kind == "ble":
        return BleTransport(spec.address, TACTILE_NOTIFY_UUID, CALIBRATION_UUID)
    raise TransportError(f"{where}: transport {spec.kind!r} is not known")


@dataclass(frozen=True, slots=True)
class DriverEvent:
    """A fault or notable event: driver time (s), ``kind`` "fault" | "event", name, detail."""

    t_s: float
    kind: str
    name: str
    detail: str = ""


@dataclass(frozen=True, slots=True)
class DriverStats:
    """Counters for ``eleven check`` and the run summary (rates in Hz, latencies in s)."""

    uptime_s: float
    samples: int
    samples_lost: int
    tactile_rejected: int
    tactile_rate_hz: float
    status_frames: int
    control_rejected: int
    status_rate_hz: float
    heartbeat_rtt_p50_s: float
    heartbeat_rtt_p95_s: float
    vesc_replies: int
    vesc_rejected: int
    vesc_parser_errors: int
    joint_rejected: int
    esp32_firmware: str
    faults: int


def _percentile(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


class Eleven:
    """The Eleven robot (conforms to :class:`tacplan.types.Robot`).

    ``wiring`` names the links; ``links`` may supply the three transports (tactile, esp32,
    vesc) instead, for tests. ``start`` is the pose the odometry starts from (where the
    robot was placed, in the world model's frame; the origin by default). Ready when
    constructed: every device has answered. Raises
    :class:`TransportError` when a link cannot be opened or a device stays silent for
    ``[limits].connect_timeout_s`` (the robot is left stopped and every link closed).
    """

    def __init__(self, wiring: Wiring, clock: Callable[[], float] = time.monotonic,
                 links: tuple[Transport, Transport, Transport] | None = None,
                 start: Pose2 | None = None) -> None:
        self.wiring = wiring
        self.limits = wiring.limits
        self._clock = clock
        self._t0 = clock()
        self._closed = False
        self._links: list[Transport] = []
        if links is not None:
            self._tactile, self._esp, self._vesc = links
            self._links = list(links)
        else:
            try:
                for spec, name in ((wiring.tactile.link, "[tactile]"),
                                   (wiring.esp32.link, "[esp32]"), (wiring.vesc.link, "[vesc]")):
                    self._links.append(open_link(spec, f"{wiring.source}: {name}"))
            except TransportError:
                self._close_links()
                raise
            self._tactile, self._esp, self._vesc = self._links
        self._tactile_udp = isinstance(self._tactile, UdpTransport)
        self.stream = TactileStream(wiring.tactile.calibration)
        self.control = cc.ControlStreamDecoder()
        self.vesc_parser = vesc.VescFrameParser()
        self.vesc_decoder = vesc.VescReplyDecoder()
        self.watchdogs = WatchdogSet([
            InputWatchdog("tactile", wiring.tactile.timeout_s, self._now),
            InputWatchdog("esp32", wiring.esp32.status_timeout_s, self._now),
            InputWatchdog("vesc", wiring.vesc.telemetry_timeout_s, self._now),
        ])
        self.events: list[DriverEvent] = []
        self._event_cursor = 0
        self._samples: list[TactileSample] = []
        self._seq = 0
        self._hb_sent: dict[int, float] = {}
        self._rtts: deque[float] = deque(maxlen=2000)
        self.status: cc.Status | None = None
        self.telemetry: cc.Telemetry | None = None
        self.vesc_values: vesc.VescValues | None = None
        self.vesc_firmware: vesc.VescFirmware | None = None
        self.joint_rejected = 0
        self._fault_latched = False
        self._esp_tripped = False
        self.estopped = False
        self._estop_requested = False
        self._estop_sent_s = -math.inf
        self._joint_rad = 0.0
        self._odom = start if start is not None and start.is_finite() else Pose2(0, 0, 0)
        self._v_meas = 0.0
        self._w_meas = 0.0
        self._status_t: float | None = None
        self._status_arrivals: deque[float] = deque(maxlen=STATUS_PERIOD_WINDOW)
        self._status_count = 0
        self._v_cmd = 0.0
        self._w_cmd = 0.0
        self._cmd_t: float | None = None
        self._phase = 0.0
        self._released = False
        self._last_poll = -math.inf
        self._last_sub = -math.inf
        self.last_sent: Command = Command.stop()
        try:
            self._connect()
        except TransportError:
            self.close()
            raise
        atexit.register(self.close)

    # --- time and events ------------------------------------------------------------------
    def _now(self) -> float:
        return self._clock() - self._t0

    def _event(self, kind: str, name: str, detail: str = "") -> None:
        ev = DriverEvent(self._now(), kind, name, detail)
        self.events.append(ev)
        (log.warning if kind == "fault" else log.info)("%s %s: %s", kind, name, detail)

    def drain_events(self) -> list[DriverEvent]:
        """Events since the last call, oldest first (all of them stay in ``events``)."""
        out = self.events[self._event_cursor:]
        self._event_cursor = len(self.events)
        return out

    # --- connection -----------------------------------------------------------------------
    def _connect(self) -> None:
        deadline = self._now() + self.limits.connect_timeout_s
        while self._now() < deadline:
            self._send_body(0.0, 0.0)
            self._pump(0.01)
            wd = self.watchdogs.watchdogs
            if all(w.fed for w in wd.values()):
                for w in wd.values():
                    w.feed()  # arm from now: the connection phase is not silence
                self._event("event", "connected", self.stats_line())
                return
        silent = [n for n, w in self.watchdogs.watchdogs.items() if not w.fed]
        raise TransportError(f"{self.wiring.source}: no answer from {', '.join(silent)} "
                             f"within {self.limits.connect_timeout_s:g} s")

    # --- receiving ------------------------------------------------------------------------
    def _pump(self, wait_s: float = 0.0) -> None:
        """Drain every link; wait up to ``wait_s`` for the first tactile datagram."""
        now = self._now()
        if self._tactile_udp and now - self._last_sub >= 1.0:
            self._tactile.send(TACTILE_SUBSCRIBE)
            self._last_sub = now
        if now - self._last_poll >= 1.0 / self.wiring.vesc.telemetry_hz:
            self._vesc.send(vesc.encode_get_values_selective(VESC_TELEMETRY_MASK))
            self._last_poll = now
        first = True
        while True:
            data = self._tactile.recv(wait_s if first else 0.0)
            first = False
            if not data:
                break
            got = self.stream.feed(data, self._now(), self._joint_rad)
            if got:
                self._samples.extend(got)
                self.watchdogs.feed("tactile")
        for _ in range(256):
            data = self._esp.recv(0.0)
            if not data:
                break
            for msg in self.control.feed(data):
                self._on_control(msg)
        for _ in range(256):
            data = self._vesc.recv(0.0)
            if not data:
                break
            for payload in self.vesc_parser.feed(data):
                self._on_vesc(payload)

    def _on_control(self, msg: cc.Message) -> None:
        now = self._now()
        if isinstance(msg, cc.Status):
            if not all(math.isfinite(v) for v in (msg.v_mps, msg.omega_radps, msg.battery_v)):
                return  # the codec already rejects these: a second fence
            arr = self._status_arrivals
            arr.append(now)
            if self._status_t is not None:
                dt = now - self._status_t
                if len(arr) >= STATUS_PERIOD_MIN_FRAMES:
                    dt = (arr[-1] - arr[0]) / (len(arr) - 1)  # see STATUS_PERIOD_WINDOW
                dt = min(dt, self.wiring.esp32.status_timeout_s)
                mid = self._odom.yaw_rad + msg.omega_radps * dt / 2.0
                self._odom = Pose2(self._odom.x_m + msg.v_mps * dt * math.cos(mid),
                                   self._odom.y_m + msg.v_mps * dt * math.sin(mid),
                                   wrap_angle(self._odom.yaw_rad + msg.omega_radps * dt))
            self._status_t = now
            self._status_count += 1
            self._v_meas, self._w_meas = msg.v_mps, msg.omega_radps
            self.status = msg
            sent = self._hb_sent.pop(msg.heartbeat_seq, None)
            if sent is not None:
                self._rtts.append(now - sent)
            self.watchdogs.feed("esp32")
            esp_tripped = bool(msg.flags & cc.StatusFlags.WATCHDOG_TRIPPED)
            if esp_tripped and not self._esp_tripped:
                self._event("event", "esp32_watchdog", "the ESP32 stopped the body: no "
                            "heartbeat within its timeout")
            self._esp_tripped = esp_tripped
            if msg.flags & cc.StatusFlags.ESTOP_PRESSED and not self.estopped:
                self.estop(cc.EStopReason.BUTTON)
        elif isinstance(msg, cc.Telemetry):
            self.telemetry = msg
        elif isinstance(msg, cc.EStop) and not self.estopped:
            self.estop(msg.reason)

    def _on_vesc(self, payload: bytes) -> None:
        if payload[:1] == bytes((vesc.CommPacketId.FW_VERSION,)):
            fw = vesc.decode_fw_version(payload)
            if isinstance(fw, vesc.VescFirmware):
                self.vesc_firmware = fw
            return
        res = self.vesc_decoder.decode(payload)
        if isinstance(res, vesc.VescRejection):
            log.debug("VESC reply rejected: %s", res.detail)
            return
        if res.pid_pos_rad is not None:
            joint = wrap_angle(res.pid_pos_rad - self.wiring.vesc.joint_offset_rad)
            if abs(joint) > self.limits.joint_max_rad + 0.2:
                self.joint_rejected += 1
                return
            self._joint_rad = joint
        self.vesc_values = res
        self.watchdogs.feed("vesc")
        if res.fault_code:
            self._trip_fault("vesc_fault", f"VESC reports {res.fault_name}")

    # --- supervision ----------------------------------------------------------------------
    def _trip_fault(self, name: str, detail: str) -> None:
        first = not self._fault_latched
        self._fault_latched = True
        if first:
            self._event("fault", name, detail)
            if self._links and not self._closed:
                self._stop_outputs()

    @property
    def healthy(self) -> bool:
        """True when no watchdog, fault or e-stop holds the robot stopped."""
        return not (self.estopped or self._fault_latched or self.watchdogs.tripped)

    @property
    def latched(self) -> bool:
        """True when the robot is held stopped until :meth:`reset_faults` (for good after an
        e-stop): an e-stop, a latched fault, or a tripped watchdog without
        ``[limits].auto_resume`` (with it, a trip clears by itself once inputs are healthy)."""
        return (self.estopped or self._fault_latched
                or (self.watchdogs.tripped and not self.limits.auto_resume))

    def _supervise(self) -> None:
        if self._estop_requested and not self.estopped:
            self.estop(cc.EStopReason.OPERATOR)
        trips: list[WatchdogTrip] = self.watchdogs.check()
        for t in trips:
            kind = {"tactile": "tactile_dropout", "esp32": "esp32_silent",
                    "vesc": "vesc_silent"}[t.name]
            self._event("fault", kind, f"no {t.name} input for {t.silent_s * 1e3:.0f} ms "
                        f"(timeout {t.timeout_s * 1e3:.0f} ms)")
        if trips:
            self._stop_outputs()
        if self.limits.auto_resume and not self.estopped and self.watchdogs.tripped \
                and self.watchdogs.rearm():
            self._event("event", "resumed", "every input healthy again")

    def reset_faults(self) -> bool:
        """Clear latched faults whose inputs are healthy again (never an e-stop); True when
        the robot may move again."""
        self._pump()
        if not self.watchdogs.rearm():
            return False
        if self._fault_latched:
            self._fault_latched = False
        if self.healthy:
            self._event("event", "faults_reset")
        return self.healthy

    def query_vesc_firmware(self, timeout_s: float = 0.5) -> vesc.VescFirmware | None:
        """Ask the VESC for COMM_FW_VERSION (it does not feed the app timeout); the decoded
        reply, or None when none came within ``timeout_s``."""
        if self._closed:
            return None
        self._vesc.send(vesc.encode_fw_version_request())
        deadline = self._now() + timeout_s
        while self.vesc_firmware is None and self._now() < deadline:
            self._pump(0.005)
        return self.vesc_firmware

    def request_estop(self) -> None:
        """Ask for an e-stop at the next call (safe from a signal handler)."""
        self._estop_requested = True

    def estop(self, reason: cc.EStopReason = cc.EStopReason.OPERATOR) -> None:
        """Stop now and for good: zero body command, ESTOP frame, MOTOR_ESTOP (latched)."""
        first = not self.estopped
        self.estopped = True
        if first:
            self._event("fault", "estop", reason.name)
        if self._closed:
            return
        self._send_body(0.0, 0.0)
        self._esp.send(cc.encode(cc.EStop(self._next_seq(), reason)))
        self._send_motor_estop()

    def _send_motor_estop(self) -> None:
        if self.wiring.vesc.has_motor_estop:
            self._vesc.send(vesc.encode_motor_estop(MOTOR_ESTOP_HOLD_S))
        else:
            self._vesc.send(vesc.encode_set_current(0.0))
        self._estop_sent_s = self._now()
        self._released = True

    def _stop_outputs(self) -> None:
        """Zero body command now and release the joint (its keepalive stops too)."""
        self._v_cmd = self._w_cmd = 0.0
        self._send_body(0.0, 0.0)
        self._vesc.send(vesc.encode_set_current(0.0))
        self._released = True

    # --- sending --------------------------------------------------------------------------
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        return self._seq

    def _send_body(self, v: float, w: float) -> None:
        """A heartbeat, then the body command (so a re-armed ESP32 applies it at once)."""
        hb = self._next_seq()
        self._hb_sent[hb] = self._now()
        if len(self._hb_sent) > 512:
            for k in list(self._hb_sent)[:256]:
                del self._hb_sent[k]
        ms = int(self._clock() * 1e3) & 0xFFFFFFFF
        self._esp.send(cc.encode(cc.Heartbeat(hb, ms)))
        gait = cc.Gait.STAND if v == 0.0 and w == 0.0 else cc.Gait.WALK
        self._esp.send(cc.encode(cc.BodyCommand(self._next_seq(), v, w, gait)))

    def _shape(self, command: Command, now: float) -> tuple[float, float]:
        """Clamp and rate-limit the body command (see the module docstring)."""
        lim = self.limits
        v = min(max(command.v_mps, -lim.v_max_mps), lim.v_max_mps)
        w = min(max(command.omega_radps, -lim.omega_max_radps), lim.omega_max_radps)
        dt = 0.0 if self._cmd_t is None else min(max(now - self._cmd_t, 0.0), 0.1)
        if self._cmd_t is not None and now - self._cmd_t > self.wiring.esp32.status_timeout_s:
            self._v_cmd = self._w_cmd = 0.0  # a long gap: the ESP32 has stopped the body
        self._cmd_t = now
        self._v_cmd = _limit(self._v_cmd, v, lim.accel_mps2 * dt)
        self._w_cmd = _limit(self._w_cmd, w, lim.omega_accel_radps2 * dt)
        return self._v_cmd, self._w_cmd

    def _joint_target(self, command: Command, dt: float) -> float:
        t = command.tentacle
        jm = self.limits.joint_max_rad
        if t.mode is SweepMode.STOW:
            return 0.0
        centre = min(max(t.centre_rad, -jm), jm)
        if t.mode is SweepMode.HOLD:
            return centre
        rate = min(max(t.rate_hz, 0.0), self.limits.sweep_rate_max_hz)
        self._phase = (self._phase + 2.0 * math.pi * rate * dt) % (2.0 * math.pi)
        amp = min(abs(t.amplitude_rad), jm)
        return min(max(centre + amp * math.sin(self._phase), -jm), jm)

    def send(self, command: Command) -> None:
        """Issue a body and tentacle command, clamped and rate-limited; a stop while any
        input is silent, a fault is latched or the robot is e-stopped."""
        if self._closed:
            return
        self._pump()
        self._supervise()
        now = self._now()
        dt = 0.0 if self._cmd_t is None else min(max(now - self._cmd_t, 0.0), 0.1)
        finite = all(math.isfinite(x) for x in (
            command.v_mps, command.omega_radps, command.tentacle.amplitude_rad,
            command.tentacle.rate_hz, command.tentacle.centre_rad))
        if not finite:
            self._event("fault", "nonfinite_command", repr(command))
            command = Command.stop()
        if self.estopped:
            self._v_cmd = self._w_cmd = 0.0
            self._cmd_t = now
            self._send_body(0.0, 0.0)
            if now - self._estop_sent_s > MOTOR_ESTOP_HOLD_S / 2:
                self._send_motor_estop()
            self.last_sent = Command.stop()
            return
        if not self.healthy:
            self._v_cmd = self._w_cmd = 0.0
            self._cmd_t = now
            self._send_body(0.0, 0.0)  # explicit zeros; the joint stays released
            self.last_sent = Command.stop()
            return
        v, w = self._shape(command, now)
        self._send_body(v, w)
        target = self._joint_target(command, dt)
        self._vesc.send(vesc.encode_set_pos(target + self.wiring.vesc.joint_offset_rad))
        self._released = False
        self.last_sent = Command(v, w, command.tentacle)

    # --- Robot protocol -------------------------------------------------------------------
    def read_samples(self) -> list[TactileSample]:
        """Tactile samples since the last call, waiting up to one watchdog timeout for the
        first; each carries the latest encoder angle as ``joint_rad``."""
        if self._closed:
            return []
        if not self._samples:
            deadline = self._now() + self.wiring.tactile.timeout_s
            while not self._samples and self._now() < deadline:
                self._pump(max(0.0, min(0.005, deadline - self._now())))
        self._pump()
        self._supervise()
        out, self._samples = self._samples, []
        return out

    def state(self) -> RobotState:
        """Odometry integrated from the ESP32's measured body velocity, the encoder angle."""
        if not self._closed:
            self._pump()
        return RobotState(t_s=self._now(), odom=self._odom, v_mps=self._v_meas,
                          omega_radps=self._w_meas, joint_rad=self._joint_rad)

    def close(self) -> None:
        """Leave the robot stopped (zero body command, joint released) and close the links;
        safe to call twice."""
        if self._closed:
            return
        with contextlib.suppress(Exception):
            if getattr(self, "_esp", None) is not None:
                self._send_body(0.0, 0.0)
                self._send_body(0.0, 0.0)
            if getattr(self, "_vesc", None) is not None:
                self._vesc.send(vesc.encode_set_current(0.0))
        self._closed = True
        self._close_links()
        with contextlib.suppress(Exception):
            atexit.unregister(self.close)

    def _close_links(self) -> None:
        for t in self._links:
            with contextlib.suppress(Exception):
                t.close()

    def __enter__(self) -> Eleven:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- reporting ------------------------------------------------------------------------
    def stats(self) -> DriverStats:
        """Counters since construction."""
        up = max(self._now(), 1e-9)
        rtts = list(self._rtts)
        fw = "unknown"
        if self.status is not None:
            fw = f"{self.status.firmware_version >> 8}.{self.status.firmware_version & 0xFF}"
        return DriverStats(
            uptime_s=up, samples=self.stream.seq.received, samples_lost=self.stream.seq.lost,
            tactile_rejected=self.stream.samples_rejected + self.stream.notifications_rejected,
            tactile_rate_hz=self.stream.seq.received / up,
            status_frames=self._status_count, control_rejected=self.control.rejected,
            status_rate_hz=self._status_count / up,
            heartbeat_rtt_p50_s=_percentile(rtts, 0.5),
            heartbeat_rtt_p95_s=_percentile(rtts, 0.95),
            vesc_replies=self.vesc_decoder.ok, vesc_rejected=self.vesc_decoder.rejected,
            vesc_parser_errors=self.vesc_parser.errors, joint_rejected=self.joint_rejected,
            esp32_firmware=fw, faults=sum(1 for e in self.events if e.kind == "fault"))

    def stats_line(self) -> str:
        """A one-line summary of the links."""
        s = self.stats()
        return (f"tactile {s.samples} samples ({s.samples_lost} lost), status "
                f"{s.status_frames}, vesc {s.vesc_replies}, esp32 fw {s.esp32_firmware}")


def _limit(prev: float, target: float, step: float) -> float:
    """Move ``prev`` toward ``target``: at most ``step`` away from zero, freely toward it."""
    if target == 0.0 or (prev * target >= 0.0 and abs(target) <= abs(prev)):
        return target
    if prev * target < 0.0:
        prev = 0.0  # a sign change passes through zero at once
    return prev + min(max(target - prev, -step), step)
