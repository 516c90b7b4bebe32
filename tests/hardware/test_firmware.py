"""The sketches' logic on the host, against the Python behaviour it must reproduce.

``tacplan_control_logic.h`` (compiled into ``c_driver.c``) holds what the two sketches decide:
the ESP32's heartbeat watchdog is run side by side with the SIL endpoint's own watchdog code
(``SilEndpoint._drain_control`` and ``_watch``, fed the same frames at the same times) on
random and hypothesis-generated heartbeat schedules, with the MCU's millisecond counter
crossing its 2^32 wrap; the Nano's ring buffer against a bounded deque; the sampler's flags
and the batching rule against their specification; the VESC forwarding rule against the
frames the Pi really sends. Then each ``.ino`` is compiled with ``g++ -fsyntax-only`` against
the fake Arduino API in ``arduino_stub/``, and its UUIDs and constants are checked against
the Python side. None of this runs on a board: see firmware/README.md.
"""

from __future__ import annotations

import argparse
import collections
import inspect
import json
import math
import re
import shutil
import struct
import subprocess
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.cli import eleven_cmd
from tacplan.config import DEFAULT
from tacplan.errors import TransportError
from tacplan.hardware import control_codec as cc
from tacplan.hardware import eleven, vesc
from tacplan.hardware import tactile_codec as tc
from tacplan.hardware.tactile_codec import TactileCalibration
from tacplan.hardware.transports import BleTransport, UdpTransport
from tacplan.hardware.wiring import LinkSpec, wiring_from_dict
from tacplan.sim import endpoint as sil
from tacplan.sim.course import load_course
from tacplan.sim.robot import SimParams, SimRobot
from tests.hardware.test_c_header import C_FLAGS, HEADER_DIR, HERE, Driver

STUB = HERE / "arduino_stub"
SKETCHES = {
    "nano33ble_tactile": ["", "-DTACPLAN_CAL_FLASH=1", "-DSAMPLES_PER_NOTIFY=4"],
    "esp32s3_control": ["", "-DTACPLAN_DISPLAY=0"],
}


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Driver:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the firmware logic cannot be compiled on this host")
    exe = tmp_path_factory.mktemp("logic") / "c_driver"
    cmd = [gcc, *C_FLAGS, "-I", str(HEADER_DIR), str(HERE / "c_driver.c"), "-o", str(exe)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    return Driver(exe)


# ---- the heartbeat watchdog vs the SIL endpoint's ---------------------------------------------


class _FakeLink:
    """Stands in for the endpoint's control UdpTransport: hands out queued datagrams."""

    def __init__(self) -> None:
        self.queue: collections.deque[bytes] = collections.deque()

    def recv(self, _timeout: float) -> bytes:
        return self.queue.popleft() if self.queue else b""


def _endpoint_watchdog(timeout_ms: int) -> sil.SilEndpoint:
    """A SilEndpoint with only the state its control-link and watchdog methods use, and no
    thread or socket: its own ``_drain_control`` and ``_watch`` are the oracle. Times are
    integer milliseconds, so the endpoint's ``>`` compares exactly as the C code does. (When
    the endpoint gains state these methods read, add it here.)"""
    ep = object.__new__(sil.SilEndpoint)
    ep.heartbeat_timeout_s = timeout_ms
    ep._ctl = _FakeLink()
    ep._control = cc.ControlStreamDecoder()
    ep.cut_link = False
    ep.stops = []
    ep.heartbeats = ep.body_commands = 0
    ep.estopped = False
    ep._last_hb = ep._last_body = None
    ep._hb_seq = 0
    ep._tripped = False
    ep._body = (0.0, 0.0)
    ep._rx_ok = ep._rx_bad = 0
    ep._wake_asked = 0.0
    ep._lock = threading.Lock()
    ep.new_session_after_s = None  # SIL sessions (a fresh robot per host run) are no ESP32 rule
    ep._last_rx = None
    ep.last_received = None
    return ep


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _bits(x: float) -> str:
    return struct.pack(">f", x).hex()


def _run_both(driver: Driver, schedules: list[tuple[int, int, list[tuple]]]) -> None:
    """Each schedule: (timeout_ms, C clock offset, events (t_ms, kind, args)); the C state
    after every event must equal the endpoint's."""
    lines, expected = [], []
    for timeout_ms, offset, events in schedules:
        ep = _endpoint_watchdog(timeout_ms)
        toks, states = [], []
        seq = 0
        for t, kind, args in events:
            ct = (t + offset) & 0xFFFFFFFF
            seq = (seq + 1) & 0xFFFF
            if kind == "h":
                ep._ctl.queue.append(cc.encode(cc.Heartbeat(seq, t & 0xFFFFFFFF)))
                ep._drain_control(t)
                toks.append(f"h{ct}:{seq}")
            elif kind == "b":
                v, w, gait = args
                ep._ctl.queue.append(cc.encode(cc.BodyCommand(seq, v, w, cc.Gait(gait))))
                ep._drain_control(t)
                toks.append(f"b{ct}:{_bits(v)}:{_bits(w)}:{gait}")
            elif kind == "e":
                ep._ctl.queue.append(cc.encode(cc.EStop(seq, cc.EStopReason.OPERATOR)))
                ep._drain_control(t)
                toks.append(f"e{ct}")
            else:
                ep._watch(t)
                toks.append(f"c{ct}")
            v, w = ep._body
            flags = 0
            if ep.estopped:
                flags |= cc.StatusFlags.ESTOP_PRESSED
            if ep._tripped:
                flags |= cc.StatusFlags.WATCHDOG_TRIPPED
            elif ep._last_hb is not None and not ep.estopped:
                flags |= cc.StatusFlags.MOTORS_ENABLED
            states.append((int(ep._tripped), int(ep.estopped), _bits(v), _bits(w), ep._hb_seq,
                           int(flags)))
        lines.append(f"wd {timeout_ms} {' '.join(toks)}")
        expected.append(states)
    out = driver.run(lines)
    for line, want, got in zip(lines, expected, out, strict=True):
        got_states = [s.split() for s in got.split(";")]
        assert len(got_states) == len(want), line
        for i, (g, w) in enumerate(zip(got_states, want, strict=True)):
            tripped, estopped, vb, wb, _gait, hb_seq, flags = g
            assert (int(tripped), int(estopped), vb, wb, int(hb_seq), int(flags)) == w, (
                f"event {i} of {line}")


def _random_schedule(rng: np.random.Generator) -> tuple[int, int, list[tuple]]:
    timeout = int(rng.integers(5, 120))
    offset = int(rng.choice([0, 2**32 - int(rng.integers(1, 2000)), int(rng.integers(0, 2**32))]))
    t = 0
    events = []
    for _ in range(int(rng.integers(1, 120))):
        # mostly steady heartbeats and commands, with pauses around the timeout
        gap = int(rng.choice([0, 1, timeout - 1, timeout, timeout + 1,
                              rng.integers(0, 3 * timeout)]))
        t += max(0, gap)
        r = rng.random()
        if r < 0.35:
            events.append((t, "h", ()))
        elif r < 0.7:
            events.append((t, "b", (_f32(rng.uniform(-5, 5)), _f32(rng.uniform(-10, 10)),
                                    int(rng.integers(0, 3)))))
        elif r < 0.72:
            events.append((t, "e", ()))
        else:
            events.append((t, "c", ()))
    return timeout, offset, events


def test_watchdog_matches_the_endpoint_on_random_schedules(driver):
    rng = np.random.default_rng(11)
    _run_both(driver, [_random_schedule(rng) for _ in range(400)])


_event = st.one_of(
    st.tuples(st.integers(0, 200), st.just("h"), st.just(())),
    st.tuples(st.integers(0, 200), st.just("c"), st.just(())),
    st.tuples(st.integers(0, 200), st.just("e"), st.just(())),
    st.tuples(st.integers(0, 200), st.just("b"),
              st.tuples(st.floats(-5, 5, width=32), st.floats(-10, 10, width=32),
                        st.integers(0, 2))),
)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 150), st.integers(0, 2**32 - 1), st.lists(_event, min_size=1, max_size=60))
def test_watchdog_matches_the_endpoint_hypothesis(driver, timeout, offset, steps):
    t, events = 0, []
    for dt, kind, args in steps:
        t += dt
        events.append((t, kind, args))
    _run_both(driver, [(timeout, offset, events)])


def test_watchdog_named_cases(driver):
    """The rule in words, independently of the endpoint (timeout 50 ms)."""
    v = _f32(0.25)
    b = f"{_bits(v)}:00000000:1"
    out = driver.run([f"wd 50 b0:{b} h0:1 b1:{b} c50 c51 h60:2 c61 h70:3 b71:{b} c72 e73 h74:4"])
    got = [tuple(x.split()) for x in out[0].split(";")]
    z = "00000000"
    # (tripped, estopped, v bits, omega bits, gait, heartbeat seq, STATUS flags)
    assert got == [
        ("0", "0", z, z, "0", "0", "0"),  # no heartbeat yet: the command is ignored
        ("0", "0", z, z, "0", "1", "4"),  # armed, motors enabled, nothing commanded yet
        ("0", "0", _bits(v), z, "1", "1", "4"),  # applied
        ("0", "0", _bits(v), z, "1", "1", "4"),  # 50 ms old is not older than 50 ms
        ("1", "0", z, z, "0", "1", "2"),  # 51 ms: tripped, zero at once
        ("0", "0", z, z, "0", "2", "4"),  # a fresh heartbeat re-arms, the command stays zero
        ("1", "0", z, z, "0", "2", "2"),  # but the last body command is 60 ms old: trips
        ("0", "0", z, z, "0", "3", "4"),  # re-armed again
        ("0", "0", _bits(v), z, "1", "3", "4"),  # the next command applies
        ("0", "0", _bits(v), z, "1", "3", "4"),
        ("0", "1", z, z, "0", "3", "1"),  # e-stop: zero, latched
        ("0", "1", z, z, "0", "4", "1"),  # a heartbeat does not clear it
    ]


# ---- the Nano's ring buffer, sampler and batching ---------------------------------------------


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1),
       st.lists(st.one_of(st.tuples(st.just("p"), st.integers(0, 65535)),
                          st.tuples(st.just("o"), st.integers(0, 20))), max_size=300))
def test_ring_matches_a_bounded_queue(driver, start, ops):
    cap = 64
    q: collections.deque[int] = collections.deque()
    overruns = 0
    want = []
    toks = []
    for op, arg in ops:
        toks.append(f"{op}{arg}")
        if op == "p":
            if len(q) >= cap:
                overruns += 1
                want.append("0")
            else:
                q.append(arg)
                want.append("1")
        else:
            got = [q.popleft() for _ in range(min(arg, len(q)))]
            want.append("[" + ",".join(map(str, got)) + "]")
    out = driver.run([f"ring {start} {' '.join(toks)}"])[0]
    body, counts = out.split("|")
    assert (body.split(";") if ops else [""]) == (want if ops else [""])
    assert counts == f"{len(q)} {overruns}"


def _sampler_model(period: int, takes: list[tuple[int, int, int]]) -> list[str]:
    out, due, seq = [], None, 0
    for t, fsr, bend in takes:
        f = min(max(fsr, 0), 4095)
        b = min(max(bend, 0), 4095)
        flags = (tc.FLAG_FSR_SATURATED if f >= 4095 else 0) | (
            tc.FLAG_BEND_FAULT if b <= 8 or b >= 4087 else 0)
        if due is None:
            due = t
        late = (t - due) & 0xFFFFFFFF
        if late < 2**31 and late > period // 2:
            flags |= tc.FLAG_LATE
            due = t
        due = (due + period) & 0xFFFFFFFF
        out.append(f"{seq},{t},{f},{b},{flags}")
        seq = (seq + 1) & 0xFFFF
    return out


def test_sampler_flags_and_framing(driver):
    rng = np.random.default_rng(12)
    lines, want = [], []
    for _ in range(100):
        period = 12048
        t = int(rng.integers(0, 2**32))
        takes = []
        for _ in range(int(rng.integers(1, 60))):
            t = (t + int(rng.choice([period, period + 100, period - 300, 3 * period,
                                     period // 2 + 1]))) & 0xFFFFFFFF
            takes.append((t, int(rng.integers(-20, 4200)), int(rng.integers(-20, 4200))))
        lines.append(f"samp {period} " + " ".join(f"{a} {b} {c}" for a, b, c in takes))
        want.append(";".join(_sampler_model(period, takes)))
    assert driver.run(lines) == want
    # every sample the sampler builds is one the Python decoder accepts as it was built
    for line in driver.run(lines[:10]):
        for s in line.split(";"):
            seq, t_us, fsr, bend, flags = map(int, s.split(","))
            raw = tc.RawTactileSample(seq, t_us, fsr, bend, flags)
            assert tc.decode_sample(tc.encode_sample(raw)) == raw


@pytest.mark.parametrize(
    ("waiting", "oldest", "now", "per", "max_wait", "n"),
    [
        (0, 0, 10**6, 4, 30000, 0),
        (3, 0, 29999, 4, 30000, 0),  # not enough, not old enough
        (3, 0, 30000, 4, 30000, 3),  # old enough: a partial batch
        (4, 0, 1, 4, 30000, 4),
        (40, 0, 1, 4, 30000, 4),
        (40, 0, 1, 99, 30000, 15),  # never more than one notification holds
        (1, 2**32 - 100, 29900, 4, 30000, 1),  # the microsecond counter wrapped
        (1, 0, 5, 0, 30000, 1),  # per_notify 0 means 1
    ],
)
def test_batch_rule(driver, waiting, oldest, now, per, max_wait, n):
    assert driver.run([f"batch {waiting} {oldest} {now} {per} {max_wait}"]) == [str(n)]


# ---- the VESC forwarding rule -----------------------------------------------------------------


def _payload(frame: bytes) -> bytes:
    (p,) = vesc.VescFrameParser().feed(frame)
    return p


def test_vesc_forwarding_feeds_the_app_timeout_only_while_healthy(driver):
    always = [vesc.encode_fw_version_request(), vesc.encode_get_values(),
              vesc.encode_get_values_selective(eleven.VESC_TELEMETRY_MASK),
              vesc.encode_motor_estop(5.0), vesc.encode_set_current(0.0),
              vesc.encode_set_current_brake(2.0)]
    healthy_only = [vesc.encode_set_pos(0.5), vesc.encode_alive(), vesc.encode_set_rpm(3000),
                    vesc.encode_set_duty(0.1), vesc.encode_set_current(1.5),
                    vesc.encode_set_handbrake(1.0)]
    states = {"healthy": (1, 0, 0), "no heartbeat": (0, 0, 0), "tripped": (1, 1, 0),
              "estopped": (1, 0, 1)}
    lines, want = [], []
    for name, (hb, tr, es) in states.items():
        for frame in always + healthy_only:
            lines.append(f"fwd {hb} {tr} {es} {_payload(frame).hex()}")
            want.append("1" if frame in always or name == "healthy" else "0")
    lines.append("fwd 1 0 0 -")
    want.append("0")
    assert driver.run(lines) == want


# ---- the sketches: syntax against the fake API, and agreement with Python ------------------


@pytest.mark.parametrize(("sketch", "define"),
                         [(s, d) for s, ds in SKETCHES.items() for d in ds])
def test_sketch_compiles_against_the_arduino_stub(sketch, define):
    gxx = shutil.which("g++")
    if gxx is None:
        pytest.skip("g++ is not installed")
    ino = HEADER_DIR / sketch / f"{sketch}.ino"
    cmd = [gxx, "-std=gnu++17", "-fsyntax-only", "-Wall", "-Wextra", "-Werror", "-x", "c++",
           "-I", str(STUB), "-I", str(HEADER_DIR), *([define] if define else []), str(ino)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr


def test_the_stub_catches_a_typo(tmp_path):
    gxx = shutil.which("g++")
    if gxx is None:
        pytest.skip("g++ is not installed")
    src = (HEADER_DIR / "esp32s3_control" / "esp32s3_control.ino").read_text()
    bad = tmp_path / "esp32s3_control.ino"
    bad.write_text(src.replace("tp_wd_check(&wd, now)", "tp_wd_chek(&wd, now)"))
    shutil.copy(HEADER_DIR / "esp32s3_control" / "status_display.h", tmp_path)
    cmd = [gxx, "-std=gnu++17", "-fsyntax-only", "-x", "c++", "-I", str(STUB), "-I",
           str(HEADER_DIR), str(bad)]
    assert subprocess.run(cmd, capture_output=True, check=False).returncode != 0


def _defines(sketch: str) -> dict[str, str]:
    text = (HEADER_DIR / sketch / f"{sketch}.ino").read_text()
    return dict(re.findall(r"^#define (\w+) (\S+)", text, flags=re.M))


def test_nano_sketch_agrees_with_python():
    d = _defines("nano33ble_tactile")
    assert d["TACTILE_SERVICE_UUID"].strip('"') == eleven.TACTILE_SERVICE_UUID
    assert d["TACTILE_NOTIFY_UUID"].strip('"') == eleven.TACTILE_NOTIFY_UUID
    assert d["CALIBRATION_UUID"].strip('"') == eleven.CALIBRATION_UUID
    assert d["DEVICE_INFO_UUID"].strip('"') == eleven.DEVICE_INFO_UUID
    assert len({eleven.TACTILE_SERVICE_UUID, eleven.TACTILE_NOTIFY_UUID,
                eleven.CALIBRATION_UUID, eleven.DEVICE_INFO_UUID}) == 4
    assert 1e6 / int(d["SAMPLE_PERIOD_US"]) == pytest.approx(83.0, abs=0.01)
    period_s = int(d["SAMPLE_PERIOD_US"]) * 1e-6
    assert int(d["MAX_WAIT_US"]) * 1e-6 < 3 * period_s  # a partial batch beats the watchdog
    assert tc.max_samples_per_notification(20) >= int(d["SAMPLES_PER_NOTIFY"])
    fw = int(d["FIRMWARE_VERSION"], 0)
    assert 0 < fw <= 0xFFFF


def test_esp32_sketch_agrees_with_python():
    d = _defines("esp32s3_control")
    assert int(d["HEARTBEAT_TIMEOUT_MS"]) * 1e-3 == pytest.approx(
        inspect.signature(sil.SilEndpoint).parameters["heartbeat_timeout_s"].default)
    assert int(d["STATUS_PERIOD_MS"]) * 1e-3 < 0.25  # well inside the Pi's status timeout
    hold_s = int(d["MOTOR_ESTOP_HOLD_MS"]) * 1e-3
    assert hold_s == eleven.MOTOR_ESTOP_HOLD_S and hold_s <= 32.767
    example = (HERE.parents[1] / "examples" / "eleven-sil.toml").read_text()
    assert f'address = "127.0.0.1:{d["CONTROL_PORT"]}"' in example
    assert int(d["FIRMWARE_VERSION"], 0) >> 8 >= 1
    assert not math.isnan(float(d["BATTERY_DIVIDER"].rstrip("f")))


# ---- calibration writes and firmware versions over the SIL endpoint -------------------------


@pytest.fixture
def endpoint():
    robot = SimRobot(load_course("figure8"), SimParams(), np.random.default_rng(5), DEFAULT)
    with sil.SilEndpoint(robot) as ep:
        yield ep


def _wiring_file(tmp_path, ep: sil.SilEndpoint, calibration: str = "") -> str:
    c, t = ep.control_address, ep.tactile_address
    path = tmp_path / "wiring.toml"
    path.write_text(f'[tactile]\naddress = "{t[0]}:{t[1]}"\ntimeout_periods = 30.0\n'
                    f"{calibration}"
                    f'[esp32]\naddress = "{c[0]}:{c[1]}"\nstatus_timeout_s = 0.5\n'
                    f'[vesc]\nport = "{ep.vesc_port}"\ntelemetry_timeout_s = 0.5\n')
    return str(path)


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="tacplan")
    eleven_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_calibrate_compares_then_writes_over_sil(endpoint, tmp_path, capsys):
    ep = endpoint
    same = _wiring_file(tmp_path, ep)
    assert _cli(["eleven", "calibrate", same, "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["matches"] and rep["differences"] == [] and not rep["written"]
    assert rep["nano"] == {"firmware": "1.0", "format_version": 1, "calibration_version": 1}

    custom = TactileCalibration(k_n_per_s=31000.0, bend_offset_counts=12.5)
    other = _wiring_file(tmp_path, ep, "[tactile.calibration]\nk_n_per_s = 31000.0\n"
                                       "bend_offset_counts = 12.5\n")
    assert _cli(["eleven", "calibrate", other, "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert [d["field"] for d in rep["differences"]] == ["k_n_per_s", "bend_offset_counts"]
    assert rep["differences"][0] == {"field": "k_n_per_s", "device": 29400.0, "wiring": 31000.0}
    assert ep.nano_calibration == tc.encode_calibration(TactileCalibration())  # not written

    assert _cli(["eleven", "calibrate", other, "--write"]) == 0
    out = capsys.readouterr().out
    assert "differs  k_n_per_s: device 29400, wiring 31000" in out
    assert "written; read back matches" in out
    assert ep.nano_calibration == tc.encode_calibration(custom)
    assert ep.cal == TactileCalibration()  # the sim's raw counts are unchanged
    assert _cli(["eleven", "calibrate", other, "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["matches"] and rep["device"]["k_n_per_s"] == 31000.0


def test_a_refused_write_reads_back_the_old_constants(endpoint):
    ep = endpoint
    t = ep.tactile_address
    spec = LinkSpec("udp", f"{t[0]}:{t[1]}")
    good = tc.encode_calibration(TactileCalibration(r_fixed_ohm=4700.0))
    bad = bytearray(good)
    struct.pack_into("<f", bad, 5, math.nan)
    with eleven_cmd.NanoLink(spec, "<test>") as nano:
        assert nano.write_calibration(good) == good
        assert nano.write_calibration(bytes(bad)) == good  # refused: the old one stays
        assert nano.write_calibration(good[:-1]) == good
        assert nano.read_calibration() == good
    assert ep.nano_calibration == good


def test_calibrate_needs_a_link_that_can_carry_requests(endpoint, tmp_path):
    path = tmp_path / "serial.toml"
    path.write_text('[tactile]\ntransport = "serial"\nport = "/dev/null"\n'
                    '[esp32]\naddress = "127.0.0.1:9"\n[vesc]\nport = "/dev/null"\n')
    with pytest.raises(TransportError, match="udp or ble"):
        _cli(["eleven", "calibrate", str(path)])


def test_calibrate_times_out_naming_the_link(tmp_path):
    probe = UdpTransport(("127.0.0.1", 0))  # bound, never answers
    a = probe.local_address
    with pytest.raises(TransportError, match=r"\[tactile\].*did not answer"):
        eleven_cmd.NanoLink(LinkSpec("udp", f"{a[0]}:{a[1]}"), "w.toml: [tactile]",
                            0.3).read_info()
    probe.close()


class _FakeBle(BleTransport):
    """The GATT side of a BleTransport, without bleak: a Nano that refuses bad payloads."""

    def __init__(self) -> None:  # no connection machinery
        self.chars = {eleven.CALIBRATION_UUID: tc.encode_calibration(TactileCalibration()),
                      eleven.DEVICE_INFO_UUID: tc.encode_device_info(tc.DeviceInfo(1, 1, 0x0102))}
        self.ops: list[str] = []

    def read_char(self, uuid: str, timeout_s: float = 5.0) -> bytes:
        self.ops.append(f"read {uuid[9:13]}")
        return self.chars[uuid]

    def write_char(self, uuid: str, data: bytes, timeout_s: float = 5.0) -> None:
        self.ops.append(f"write {uuid[9:13]}")
        if isinstance(tc.decode_calibration(data), TactileCalibration):
            self.chars[uuid] = bytes(data)

    def close(self) -> None:
        pass


def test_nano_link_over_ble_uses_gatt_reads_and_acknowledged_writes():
    nano = object.__new__(eleven_cmd.NanoLink)
    nano.where, nano.timeout_s, nano.link = "<ble>", 1.0, _FakeBle()
    assert nano.read_info() == tc.DeviceInfo(1, 1, 0x0102)
    want = tc.encode_calibration(TactileCalibration(force_max_n=49.0))
    assert nano.write_calibration(want) == want
    assert nano.write_calibration(b"\x02" + want[1:]) == want
    assert nano.link.ops == ["read 0004", "write 0003", "read 0003", "write 0003", "read 0003"]


def test_check_reports_the_vesc_and_nano_firmware(endpoint, tmp_path, capsys):
    ep = endpoint
    assert _cli(["eleven", "check", _wiring_file(tmp_path, ep), "--duration-s", "0.3",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    fw = rep["vesc"]["firmware_detail"]
    assert fw == {"major": 6, "minor": 6, "hw_name": "SIL_VESC", "fw_name": "tacplan-sil",
                  "uuid": "5ac0ffee0000000000000001", "hw_type": "VESC", "test_version": 0,
                  "has_motor_estop": True}
    assert rep["vesc"]["firmware"] == sil.VESC_FIRMWARE.describe()
    assert rep["tactile"]["firmware"].startswith("1.0 (notification format v1")


def test_driver_queries_the_vesc_firmware(endpoint):
    ep = endpoint
    c, t = ep.control_address, ep.tactile_address
    w = wiring_from_dict({"tactile": {"address": f"{t[0]}:{t[1]}", "timeout_periods": 30.0},
                          "esp32": {"address": f"{c[0]}:{c[1]}", "status_timeout_s": 0.5},
                          "vesc": {"port": ep.vesc_port, "telemetry_timeout_s": 0.5}}, "<t>")
    with eleven.Eleven(w) as drv:
        assert drv.query_vesc_firmware() == sil.VESC_FIRMWARE
        assert drv.vesc_decoder.rejected == 0  # the reply is not counted as bad telemetry
