"""The software-in-the-loop endpoint: a :class:`~tacplan.sim.robot.SimRobot` behind Eleven's
real wire protocols, so that the hardware driver is tested end to end without a robot.

What it emulates, each on its own link:

- the **Nano 33 BLE**: tactile notifications (:mod:`tacplan.hardware.tactile_codec`) over a
  UDP socket, streamed to whoever subscribed last (the one-byte datagram
  :data:`tacplan.hardware.eleven.TACTILE_SUBSCRIBE`, within the last 3 s); the sim's newtons and
  radians go back to raw counts through the inverse of the calibration curves; the device
  time is the endpoint's wall clock at the tick (µs since start), as the Nano's timer is real
  time (sim time falls behind the wall clock whenever the host stalls the tick thread);
- the **ESP32-S3**: control frames (:mod:`tacplan.hardware.control_codec`) over a second UDP
  socket; STATUS every ``status_every`` ticks and TELEMETRY twice a second, to the address
  the last frame came from; its **heartbeat watchdog**: a body command applies only while
  the last heartbeat (and the last body command) is younger than ``heartbeat_timeout_s``;
  when either is older the body command becomes zero at once and stays zero until a *fresh
  heartbeat* arrives (the trip is latched); an ESTOP frame stops it for good;
- the **mini VESC** (:mod:`tacplan.hardware.vesc`) on a pty whose slave is the serial port
  the driver opens: SET_POS drives the tentacle joint (a HOLD at that angle in the sim),
  SET_CURRENT releases it, GET_VALUES_SELECTIVE is answered with the encoder angle in
  ``pid_pos``, the app timeout (``app_timeout_s``) releases the joint when no SET_*/ALIVE
  came in time, MOTOR_ESTOP releases it and ignores SET_* for its hold time.

A tick thread advances the sim one sensor period per tick at wall-clock rate (83 Hz); after
a host stall it runs the missed ticks back to back (up to ``max_catch_up_s`` of them, the
rest is dropped and counted in ``late_ticks``), so sim time keeps up with the wall clock
that the driver integrates the STATUS velocities over (time dropped there reads as motion
that never happened: +4.6 % odometry path length over 10 s at load 6 with a 60 ms limit). The
endpoint is running when constructed and stops on :meth:`SilEndpoint.close`. Fault
injection for tests: ``cut_link`` (the control link drops everything both ways),
``tactile_paused`` (the Nano stops notifying). Measured: ``stops`` lists each watchdog stop
with its latency from the last heartbeat (s); ``last_received`` is the last body command
(v, ω) that came over the link, applied or not.

*Sessions*: a host run is one stream of control frames. When no control frame has arrived
for ``new_session_after_s`` (a client closed; None: never), the next heartbeat starts a new
session: a fresh sim robot on the same course at its start pose (its noise streams spawned
from the last one's), the heartbeat watchdog, e-stop and joint state cleared — the robot is
placed back at the start, as an operator would before the next run (``sessions`` counts
them). The first session drives the robot given to the constructor.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass

from tacplan.hardware import control_codec as cc
from tacplan.hardware import tactile_codec as tcodec
from tacplan.hardware import vesc
from tacplan.hardware.eleven import TACTILE_SUBSCRIBE
from tacplan.hardware.tactile_codec import (
    RawTactileSample,
    TactileCalibration,
    encode_notification,
)
from tacplan.hardware.transports import PtyTransport, UdpTransport
from tacplan.sim.robot import SimRobot
from tacplan.types import Command, SweepMode, TentacleCommand

log = logging.getLogger(__name__)

FIRMWARE_VERSION = 0x0100
"""The firmware version the simulated ESP32 reports (1.0)."""

VESC_FIRMWARE = vesc.VescFirmware(6, 6, "SIL_VESC", bytes.fromhex("5ac0ffee0000000000000001"),
                                  False, 0, vesc.HwType.VESC, 0, False, 0, 0, 0, "tacplan-sil")
"""What the simulated VESC answers to COMM_FW_VERSION."""


def newtons_to_fsr_raw(force_n: float, cal: TactileCalibration) -> int:
    """The 12-bit reading that calibrates back to ``force_n`` (inverse of the FSR curve).

    ``G = F / k``, ``raw = adc_max · G R / (1 + G R)``; ``force_max_n`` and above read full
    scale, a non-finite force reads 0.
    """
    if not math.isfinite(force_n) or force_n <= 0.0:
        return 0
    if force_n >= cal.force_max_n:
        return cal.adc_max
    gr = force_n / cal.k_n_per_s * cal.r_fixed_ohm
    return min(cal.adc_max - 1, max(0, round(cal.adc_max * gr / (1.0 + gr))))


def radians_to_bend_raw(bend_rad: float, cal: TactileCalibration) -> int:
    """The signed count that calibrates back to ``bend_rad`` (clipped to int16)."""
    if not math.isfinite(bend_rad):
        return 0
    raw = round(bend_rad / cal.bend_gain_rad_per_count + cal.bend_offset_counts)
    return min(0x7FFF, max(-0x8000, raw))


@dataclass(frozen=True, slots=True)
class StopRecord:
    """A heartbeat-watchdog stop: wall time (monotonic s); ``latency_s`` from the last
    heartbeat (or body command, if older) to the zero command; ``late_s`` how much of it the
    thread spent waiting for the CPU past the wake-up time it asked for (host scheduling, not
    the watchdog's logic); the body command it replaced."""

    t_s: float
    latency_s: float
    late_s: float
    v_mps: float
    omega_radps: float


class SilEndpoint:
    """The simulated Eleven behind UDP (tactile, control) and a pty (VESC).

    ``control`` and ``tactile`` are the local UDP addresses to bind (port 0: any free one;
    loopback by default). ``pty_link``, when given, is a symlink created to the pty's slave
    (removed on close), for a wiring file to name. Raises TransportError when a link cannot
    be opened.
    """

    def __init__(self, robot: SimRobot, control: tuple[str, int] = ("127.0.0.1", 0),
                 tactile: tuple[str, int] = ("127.0.0.1", 0), pty_link: str | None = None,
                 heartbeat_timeout_s: float = 0.05, app_timeout_s: float = 0.25,
                 calibration: TactileCalibration | None = None, status_every: int = 2,
                 tick_hz: float | None = None, new_session_after_s: float | None = 2.0,
                 max_catch_up_s: float = 0.5) -> None:
        self.robot = robot
        self.new_session_after_s = new_session_after_s
        self.max_catch_up_s = max_catch_up_s
        self.sessions = 1
        self._last_rx: float | None = None
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.app_timeout_s = app_timeout_s
        self.cal = calibration if calibration is not None else TactileCalibration()
        self.nano_calibration = tcodec.encode_calibration(self.cal)  # the Nano's stored copy
        self.status_every = max(1, status_every)
        self.dt = 1.0 / (tick_hz if tick_hz is not None else robot.params.sensor_hz)
        self._ctl = UdpTransport(control)
        self._tac = UdpTransport(tactile)
        self._pty = PtyTransport()
        self.pty_link = pty_link
        if pty_link:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(pty_link)
            os.symlink(self._pty.slave_path, pty_link)
        self.cut_link = False
        self.tactile_paused = False
        self.stops: list[StopRecord] = []
        self.applied: deque[tuple[float, float, float]] = deque(maxlen=20000)
        self.ticks = 0
        self.late_ticks = 0
        self.heartbeats = 0
        self.body_commands = 0
        self.last_received: tuple[float, float] | None = None
        self.estopped = False
        self._control = cc.ControlStreamDecoder()
        self._vparser = vesc.VescFrameParser()
        self._t_start = time.monotonic()
        self._last_hb: float | None = None
        self._last_body: float | None = None
        self._hb_seq = 0
        self._tripped = False
        self._body = (0.0, 0.0)
        self._sub_t = -math.inf
        self._seq = 0
        self._rx_ok = 0
        self._rx_bad = 0
        self._joint_target: float | None = None
        self._last_vesc_cmd = -math.inf
        self._vesc_estop_until = -math.inf
        self._wake_asked = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sil-endpoint", daemon=True)
        self._thread.start()

    # --- addresses ------------------------------------------------------------------------
    @property
    def control_address(self) -> tuple[str, int]:
        """The bound control (ESP32) UDP address."""
        return self._ctl.local_address

    @property
    def tactile_address(self) -> tuple[str, int]:
        """The bound tactile (Nano) UDP address."""
        return self._tac.local_address

    @property
    def vesc_port(self) -> str:
        """The serial device (pty slave, or its symlink) the driver opens for the VESC."""
        return self.pty_link or self._pty.slave_path

    @property
    def body_command(self) -> tuple[float, float]:
        """The body command (v m/s, ω rad/s) currently applied to the sim."""
        with self._lock:
            return self._body

    @property
    def tripped(self) -> bool:
        """True while the heartbeat watchdog holds the body stopped."""
        return self._tripped

    # --- the tick -------------------------------------------------------------------------
    def _run(self) -> None:
        """Tick every ``dt``; between ticks, wake at the heartbeat deadline too, so a stop
        does not wait for the next tick (latency = timeout + wake-up jitter)."""
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self._tick(time.monotonic())
            except Exception:  # the endpoint must never die silently mid-test
                log.exception("SIL endpoint tick failed")
            next_t += self.dt
            now = time.monotonic()
            if now - next_t > max(self.max_catch_up_s, 5 * self.dt):
                self.late_ticks += 1
                next_t = now
            while not self._stop.is_set():
                now = time.monotonic()
                wake = next_t
                if not self._tripped and self._last_hb is not None:
                    last = min(self._last_hb, self._last_body or self._last_hb)
                    wake = min(wake, last + self.heartbeat_timeout_s + 1e-4)
                if wake >= next_t:
                    self._wake_asked = next_t
                    self._stop.wait(max(0.0, next_t - now))
                    break
                self._wake_asked = wake
                self._stop.wait(max(0.0, wake - now))
                now = time.monotonic()
                self._drain_control(now)
                self._watch(now)

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        return self._seq

    def _tick(self, now: float) -> None:
        self._drain_control(now)
        self._watch(now)
        self._drain_vesc(now)
        v, w = self.body_command
        released = (now - self._last_vesc_cmd > self.app_timeout_s
                    or now < self._vesc_estop_until or self._joint_target is None)
        joint = self.robot.state().joint_rad
        centre = joint if released else self._joint_target
        self.robot.send(Command(v, w, TentacleCommand(SweepMode.HOLD, 0.0, 0.0, centre)))
        sample = self.robot.read_samples()[0]
        self.applied.append((now, v, w))
        self.ticks += 1
        if not self.tactile_paused and self._tac.peer is not None and now - self._sub_t < 3.0:
            raw = RawTactileSample(
                seq=sample.seq & 0xFFFF,
                t_us=round((now - self._t_start) * 1e6) & 0xFFFFFFFF,  # the Nano's clock
                fsr_raw=newtons_to_fsr_raw(sample.fsr_n, self.cal),
                bend_raw=radians_to_bend_raw(sample.bend_rad, self.cal),
                flags=1 if sample.fsr_n >= self.cal.force_max_n else 0)
            self._tac.send(encode_notification([raw]))
        while (d := self._tac.recv(0.0)):
            if d == TACTILE_SUBSCRIBE:
                self._sub_t = now
            else:
                self._on_tactile_request(d)
        if self.ticks % self.status_every == 0:
            self._send_status(now, released)
        if self.ticks % max(1, round(0.5 / self.dt)) == 0 and not self.cut_link:
            self._ctl.send(cc.encode(cc.Telemetry(
                self._next_seq(), round((now - self._t_start) * 1e3) & 0xFFFFFFFF,
                self._rx_ok & 0xFFFF, self._rx_bad & 0xFFFF, -40)))

    def _drain_control(self, now: float) -> None:
        while (data := self._ctl.recv(0.0)):
            if self.cut_link:
                continue  # the radio is dead: nothing arrives
            for msg in self._control.feed(data):
                gap = self.new_session_after_s
                if (isinstance(msg, cc.Heartbeat) and gap is not None
                        and self._last_rx is not None and now - self._last_rx > gap):
                    self._new_session()
                self._last_rx = now
                if isinstance(msg, cc.Heartbeat):
                    self.heartbeats += 1
                    self._last_hb = now
                    self._hb_seq = msg.seq
                    if self._tripped and not self.estopped:
                        self._tripped = False
                        log.info("SIL endpoint: fresh heartbeat, watchdog re-armed")
                elif isinstance(msg, cc.BodyCommand):
                    self.body_commands += 1
                    self._last_body = now
                    self.last_received = (msg.v_mps, msg.omega_radps)
                    if not self._tripped and not self.estopped and self._last_hb is not None:
                        with self._lock:
                            self._body = (msg.v_mps, msg.omega_radps)
                elif isinstance(msg, cc.EStop):
                    self.estopped = True
                    with self._lock:
                        self._body = (0.0, 0.0)
        self._rx_ok = self._control.frames_ok
        self._rx_bad = self._control.rejected

    def _new_session(self) -> None:
        """A fresh sim robot at the course's start pose and cleared link state (tick
        thread only)."""
        old = self.robot
        fresh = SimRobot(old.course, old.params, old.rng.spawn(1)[0], old.config,
                         lighting=old.lighting, lux=old.lux)
        with self._lock:
            self.robot = fresh
            self._body = (0.0, 0.0)
        old.close()
        self._last_hb = self._last_body = None
        self._tripped = False
        self.estopped = False
        self._joint_target = None
        self._vesc_estop_until = -math.inf
        self.sessions += 1
        log.info("SIL endpoint: session %d, the robot is back at the start pose",
                 self.sessions)

    def _watch(self, now: float) -> None:
        """The ESP32's heartbeat watchdog."""
        if self._tripped or self._last_hb is None:
            return
        silent = now - self._last_hb
        cmd_silent = now - self._last_body if self._last_body is not None else silent
        worst = max(silent, cmd_silent)
        if worst > self.heartbeat_timeout_s:
            self._tripped = True
            with self._lock:
                v, w = self._body
                self._body = (0.0, 0.0)
            late = max(0.0, time.monotonic() - self._wake_asked)
            self.stops.append(StopRecord(now, worst, late, v, w))
            log.info("SIL endpoint: no heartbeat for %.0f ms, body stopped", silent * 1e3)

    def _send_status(self, now: float, released: bool) -> None:
        if self.cut_link:
            return
        flags = cc.StatusFlags(0)
        if self.estopped:
            flags |= cc.StatusFlags.ESTOP_PRESSED
        if self._tripped:
            flags |= cc.StatusFlags.WATCHDOG_TRIPPED
        elif self._last_hb is not None and not self.estopped:
            flags |= cc.StatusFlags.MOTORS_ENABLED
        if not released:
            flags |= cc.StatusFlags.VESC_LINK_OK
        st = self.robot.state()
        v = min(max(st.v_mps, -cc.V_LIMIT_MPS), cc.V_LIMIT_MPS)
        w = min(max(st.omega_radps, -cc.OMEGA_LIMIT_RADPS), cc.OMEGA_LIMIT_RADPS)
        self._ctl.send(cc.encode(cc.Status(self._next_seq(), flags, 11.1, v, w,
                                           FIRMWARE_VERSION, self._hb_seq)))

    def _drain_vesc(self, now: float) -> None:
        while (data := self._pty.recv(0.0)):
            for payload in self._vparser.feed(data):
                cmd = vesc.decode_command(payload)
                if isinstance(cmd, vesc.VescRejection):
                    continue
                self._on_vesc(cmd, now)

    def _on_tactile_request(self, d: bytes) -> None:
        """The Nano's calibration and device-info characteristics over UDP (the requests of
        :mod:`tacplan.hardware.tactile_codec`, ``UDP_*``): a write the codec refuses leaves
        the stored constants as they were, and every request is answered with what is
        stored. Stored only: the sim's raw counts keep using ``self.cal``, as a real sensor's
        readings do not change when its constants are rewritten."""
        if d[:1] == bytes((tcodec.UDP_CAL_WRITE,)):
            if isinstance(tcodec.decode_calibration(d[1:]), TactileCalibration):
                self.nano_calibration = bytes(d[1:])
        elif d != bytes((tcodec.UDP_CAL_READ,)):
            if d == bytes((tcodec.UDP_INFO_READ,)):
                self._tac.send(bytes((tcodec.UDP_INFO_REPLY,)) + tcodec.encode_device_info(
                    tcodec.DeviceInfo(tcodec.FORMAT_VERSION, tcodec.CALIBRATION_VERSION,
                                      FIRMWARE_VERSION)))
            return
        self._tac.send(bytes((tcodec.UDP_CAL_REPLY,)) + self.nano_calibration)

    def _on_vesc(self, cmd: vesc.VescCommand, now: float) -> None:
        c = vesc.CommPacketId
        if cmd.command == c.FW_VERSION:
            self._pty.send(vesc.pack_frame(vesc.encode_fw_version_payload(VESC_FIRMWARE)))
            return
        if cmd.command == c.GET_VALUES_SELECTIVE:
            self._pty.send(vesc.pack_frame(vesc.encode_values_payload(
                self._values(int(cmd.value or 0), now), selective=True)))
            return
        if cmd.command == c.GET_VALUES:
            self._pty.send(vesc.pack_frame(vesc.encode_values_payload(
                self._values(vesc.ALL_FIELDS_MASK, now))))
            return
        if cmd.command == c.MOTOR_ESTOP:
            self._vesc_estop_until = now + float(cmd.value or 0.0)
            self._joint_target = None
            return
        if now < self._vesc_estop_until:
            return
        if cmd.command in (c.SET_POS, c.SET_CURRENT, c.SET_CURRENT_BRAKE, c.SET_RPM,
                           c.SET_DUTY, c.SET_HANDBRAKE, c.ALIVE):
            if cmd.command == c.SET_POS:
                self._joint_target = float(cmd.value or 0.0)
                self._last_vesc_cmd = now
            elif cmd.command == c.ALIVE:
                self._last_vesc_cmd = now
            else:
                self._joint_target = None  # any current/speed command: the sim joint coasts

    def _values(self, mask: int, now: float) -> vesc.VescValues:
        released = now - self._last_vesc_cmd > self.app_timeout_s
        joint = self.robot.state().joint_rad
        return vesc.VescValues(
            mask=mask, temp_fet_c=30.0, temp_motor_c=30.0, current_motor_a=0.0,
            current_in_a=0.0, id_a=0.0, iq_a=0.0, duty=0.0, erpm=0.0, v_in_v=11.1,
            amp_hours_ah=0.0, amp_hours_charged_ah=0.0, watt_hours_wh=0.0,
            watt_hours_charged_wh=0.0, tachometer=0, tachometer_abs=0, fault_code=0,
            pid_pos_rad=joint, controller_id=0, temp_mos1_c=30.0, temp_mos2_c=30.0,
            temp_mos3_c=30.0, vd_v=0.0, vq_v=0.0,
            status=vesc.STATUS_TIMEOUT_ACTIVE if released else 0)

    # --- lifecycle ------------------------------------------------------------------------
    def inject_control(self, data: bytes) -> None:
        """Send raw bytes to the control peer (fault tests: corrupt or NaN frames)."""
        self._ctl.send(data)

    def inject_vesc(self, data: bytes) -> None:
        """Write raw bytes on the VESC line (fault tests)."""
        self._pty.send(data)

    def close(self) -> None:
        """Stop the tick thread, stop the sim body, close the links; safe to call twice."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self.robot.close()
        for t in (self._ctl, self._tac, self._pty):
            t.close()
        if self.pty_link:
            with contextlib.suppress(OSError):
                if os.path.islink(self.pty_link):
                    os.unlink(self.pty_link)

    def __enter__(self) -> SilEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
