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

import collections
import inspect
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

from tacplan.hardware import control_codec as cc
from tacplan.hardware import eleven, vesc
from tacplan.hardware import tactile_codec as tc
from tacplan.sim import endpoint as sil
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
