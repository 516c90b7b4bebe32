"""Tactile frames: wire format, notification rules, calibration, loss counting, clock offset."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tacplan.errors import FrameError
from tacplan.hardware import tactile_codec as tc
from tacplan.hardware.crc import crc8_smbus
from tacplan.hardware.tactile_codec import (
    ClockOffsetEstimator,
    DecodedNotification,
    NotificationError,
    RawTactileSample,
    SampleError,
    SeqEvent,
    SequenceTracker,
    TactileCalibration,
    TactileStream,
    bend_to_radians,
    decode_notification,
    decode_sample,
    encode_notification,
    encode_sample,
    fsr_to_newtons,
)
from tacplan.types import TactileSample

VECTORS = Path(__file__).parent / "vectors" / "tactile.txt"


def vector_rows() -> list[tuple[str, list[RawTactileSample], bytes]]:
    rows = []
    for line in VECTORS.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        tok = line.split()
        kind, wire = tok[0], bytes.fromhex(tok[-1])
        nums = [int(t) for t in tok[1:-1]]
        if kind == "notif":
            nums = nums[1:]
        samples = [RawTactileSample(*nums[i : i + 5]) for i in range(0, len(nums), 5)]
        rows.append((kind, samples, wire))
    return rows


@pytest.mark.parametrize(("kind", "samples", "wire"), vector_rows())
def test_shared_vectors(kind, samples, wire):
    if kind == "sample":
        assert encode_sample(samples[0]) == wire
        assert decode_sample(wire) == samples[0]
    else:
        assert encode_notification(samples) == wire
        assert decode_notification(wire) == DecodedNotification(tuple(samples))


def test_layout_is_little_endian_with_crc8_over_eleven_bytes():
    s = RawTactileSample(seq=0x0102, t_us=0x03040506, fsr_raw=0x0708, bend_raw=-2, flags=5)
    b = encode_sample(s)
    assert len(b) == tc.SAMPLE_LEN == 12
    assert b[:11] == bytes.fromhex("0201 06050403 0807 feff 05".replace(" ", ""))
    assert b[11] == crc8_smbus(b[:11])


@pytest.mark.parametrize(
    ("sample", "field"),
    [
        (RawTactileSample(-1, 0, 0, 0), "seq"),
        (RawTactileSample(65536, 0, 0, 0), "seq"),
        (RawTactileSample(0, 2**32, 0, 0), "t_us"),
        (RawTactileSample(0, 0, 4096, 0), "fsr_raw"),
        (RawTactileSample(0, 0, 0, 40000), "bend_raw"),
        (RawTactileSample(0, 0, 0, 0, 0x08), "flags"),
        (RawTactileSample(0, 0, 1.5, 0), "fsr_raw"),
    ],
)
def test_encoder_rejects_out_of_range_naming_the_field(sample, field):
    with pytest.raises(FrameError, match=field):
        encode_sample(sample)


def test_notification_sizes_and_mtu():
    assert tc.max_samples_per_notification(20) == 1  # MTU 23
    assert tc.max_samples_per_notification(244) == 15
    assert tc.max_samples_per_notification(12) == 0
    one = encode_notification([RawTactileSample(1, 2, 3, 4)])
    assert len(one) == 13  # fits the 20-byte payload of MTU 23
    full = encode_notification([RawTactileSample(i, i, i, i) for i in range(15)])
    assert len(full) == 181  # fits the 244-byte payload of the largest MTU
    with pytest.raises(FrameError, match="count"):
        encode_notification([])
    with pytest.raises(FrameError, match="count"):
        encode_notification([RawTactileSample(i, i, i, i) for i in range(16)])


def _notif(n: int = 3) -> bytes:
    return encode_notification([RawTactileSample(i, 1000 * i, 100 * i, -i) for i in range(n)])


def test_whole_notification_rejections():
    good = _notif()
    assert decode_notification(b"") is NotificationError.EMPTY
    assert decode_notification(bytes((0x10,))) is NotificationError.EMPTY
    assert decode_notification(bytes((0x23,)) + good[1:]) is NotificationError.VERSION
    assert decode_notification(good[:-1]) is NotificationError.LENGTH
    assert decode_notification(good + b"\x00") is NotificationError.LENGTH
    assert decode_notification(bytes((0x14,)) + good[1:]) is NotificationError.LENGTH


def test_corrupt_samples_rejected_alone():
    raw = bytearray(_notif(3))
    raw[1 + 12 + 3] ^= 0x40  # second sample: payload bit flip -> CRC
    res = decode_notification(bytes(raw))
    assert isinstance(res, DecodedNotification)
    assert [s.seq for s in res.samples] == [0, 2]
    assert res.sample_errors == (SampleError.CRC,)


def test_reserved_flags_and_fsr_range_rejected_even_with_good_crc():
    def forged(flags: int, fsr: int) -> bytes:
        body = (7).to_bytes(2, "little") + bytes(4) + fsr.to_bytes(2, "little") + bytes(2)
        body += bytes((flags,))
        return body + bytes((crc8_smbus(body),))

    assert decode_sample(forged(0x80, 0)) is SampleError.RESERVED_FLAGS
    assert decode_sample(forged(0, 4096)) is SampleError.FSR_RANGE
    assert decode_sample(forged(0x07, 4095)) == RawTactileSample(7, 0, 4095, 0, 7)


# ---- calibration ----------------------------------------------------------------------------


def test_fsr_curve_follows_divider_conductance():
    cal = TactileCalibration()
    assert fsr_to_newtons(0, cal) == 0.0
    assert fsr_to_newtons(4095, cal) == 98.0
    # raw 2048: G = 2048 / (10 kOhm * 2047) = 100.05 uS; F = 29400 * G = 2.94 N -> 2.9 N
    assert fsr_to_newtons(2048, cal) == 2.9
    # raw 3975: G = 3975 / (10 kOhm * 120) = 3.3125 mS; F = 29400 * G = 97.39 N -> 97.4 N
    assert fsr_to_newtons(3975, cal) == 97.4
    assert fsr_to_newtons(3990, cal) == 98.0  # clipped


def test_fsr_curve_is_monotone_quantised_and_bounded():
    cal = TactileCalibration()
    f = np.array([fsr_to_newtons(r, cal) for r in range(4096)])
    assert np.all(np.diff(f) >= 0)
    assert f.min() == 0.0
    assert f.max() == 98.0
    assert np.allclose(np.round(f * 10), f * 10, atol=1e-9)


def test_fsr_curve_parameters():
    cal = TactileCalibration(r_fixed_ohm=4700.0, k_n_per_s=10_000.0, force_step_n=0.5)
    g = 1000 / (4700.0 * (4095 - 1000))
    assert fsr_to_newtons(1000, cal) == round(10_000.0 * g / 0.5) * 0.5


def test_bend_is_linear_gain_and_offset():
    cal = TactileCalibration(bend_gain_rad_per_count=2e-3, bend_offset_counts=100.0)
    assert bend_to_radians(100, cal) == 0.0
    assert bend_to_radians(600, cal) == pytest.approx(1.0)
    assert bend_to_radians(-400, cal) == pytest.approx(-1.0)


# ---- sequence tracking ---------------------------------------------------------------------


def test_loss_from_gaps_with_u16_wraparound():
    t = SequenceTracker()
    assert t.update(65533) == (SeqEvent.FIRST, 0)
    assert t.update(65534) == (SeqEvent.NEXT, 0)
    assert t.update(1) == (SeqEvent.NEXT, 2)  # 65535 and 0 lost
    assert t.update(2) == (SeqEvent.NEXT, 0)
    assert t.lost == 2


def test_duplicates_and_reorders_counted_apart():
    t = SequenceTracker()
    for s in (10, 11, 11, 13, 12, 14):
        t.update(s)
    assert t.duplicates == 1
    assert t.reordered == 1  # 12 arrived after 13 (already counted lost)
    assert t.lost == 1
    assert t.last == 14


def test_sender_restart_resyncs():
    t = SequenceTracker(resync_after=3)
    for s in range(10000, 10010):
        t.update(s)
    events = [t.update(s)[0] for s in range(3)]
    assert events == [SeqEvent.REORDERED, SeqEvent.REORDERED, SeqEvent.RESYNC]
    assert t.update(3) == (SeqEvent.NEXT, 0)
    assert t.resyncs == 1


# ---- clock offset ---------------------------------------------------------------------------


def test_min_offset_filter_recovers_true_offset():
    rng = np.random.default_rng(7)
    offset = 1234.5678
    clock = ClockOffsetEstimator(window_s=10.0)
    t_dev = 5_000_000
    for _ in range(2000):
        t_dev += 12_048
        delay = 0.002 + rng.exponential(0.01)  # never negative
        clock.observe(t_dev, t_dev * 1e-6 + offset + delay)
    assert clock.offset_s is not None
    assert offset + 0.002 <= clock.offset_s < offset + 0.0025
    assert clock.to_host_s(t_dev) == pytest.approx(t_dev * 1e-6 + offset, abs=0.0025)


def test_clock_handles_u32_wraparound():
    clock = ClockOffsetEstimator()
    t0 = 2**32 - 50_000  # 50 ms before the wrap
    host0 = 100.0
    mapped = []
    for k in range(10):
        t = (t0 + 12_000 * k) & 0xFFFFFFFF
        mapped.append(clock.observe(t, host0 + 0.012 * k + 0.001))
    assert np.allclose(np.diff(mapped), 0.012, atol=1e-9)
    assert clock.resets == 0
    assert clock.to_host_s(20_000) == pytest.approx(mapped[0] + 0.070, abs=1e-9)


def test_clock_window_forgets_old_minimum():
    clock = ClockOffsetEstimator(window_s=1.0)
    clock.observe(0, 10.0)  # offset 10.0
    for k in range(1, 300):
        clock.observe(k * 10_000, 10.0 + k * 0.01 + 0.005)  # offset 10.005
    assert clock.offset_s == pytest.approx(10.005)


def test_clock_reboot_detected():
    clock = ClockOffsetEstimator(reset_jump_s=2.0)
    clock.observe(600_000_000, 1000.0)
    assert clock.is_reboot(1_000)
    assert not clock.is_reboot(599_000_000)
    assert clock.observe(1_000, 1000.5) == pytest.approx(1000.5)
    assert clock.resets == 1
    assert ClockOffsetEstimator().to_host_s(5) is None


# ---- the composed stream --------------------------------------------------------------------


def test_stream_produces_tactile_samples():
    cal = TactileCalibration()
    stream = TactileStream(cal)
    samples = [RawTactileSample(i, 1_000_000 + 12_048 * i, 2048, 100, 0) for i in range(4)]
    out = stream.feed(encode_notification(samples), host_rx_s=50.0, joint_rad=0.3)
    assert all(isinstance(s, TactileSample) for s in out)
    assert [s.seq for s in out] == [0, 1, 2, 3]
    assert out[0].fsr_n == 2.9
    assert out[0].bend_rad == pytest.approx(0.1)
    assert out[0].joint_rad == 0.3
    assert out[-1].t_s == pytest.approx(50.0)  # the last of a burst has the smallest delay
    assert np.allclose(np.diff([s.t_s for s in out]), 0.012048)


def test_stream_counts_everything():
    stream = TactileStream()
    mk = lambda seqs: encode_notification(  # noqa: E731
        [RawTactileSample(s, 10_000 * s, 0, 0) for s in seqs]
    )
    stream.feed(mk([0, 1]), 1.0)
    stream.feed(mk([1, 4]), 1.1)  # duplicate 1, lost 2 and 3
    bad = bytearray(mk([5, 6]))
    bad[3] ^= 1
    stream.feed(bytes(bad), 1.2)  # sample 5 corrupt
    stream.feed(b"\x31" + bytes(12), 1.3)  # version 3
    stream.feed(b"", 1.4)
    assert stream.notifications_ok == 3
    assert stream.notification_errors[NotificationError.VERSION] == 1
    assert stream.notification_errors[NotificationError.EMPTY] == 1
    assert stream.notifications_rejected == 2
    assert stream.sample_errors[SampleError.CRC] == 1
    assert stream.samples_rejected == 1
    assert stream.seq.duplicates == 1
    assert stream.seq.lost == 3  # 2, 3 and the corrupt 5
    assert stream.samples_ok == 5


def test_stream_device_reboot_is_not_loss():
    stream = TactileStream()
    mk = lambda s, t: encode_notification([RawTactileSample(s, t, 0, 0)])  # noqa: E731
    for k in range(5):
        stream.feed(mk(30000 + k, 900_000_000 + 12_000 * k), 100.0 + 0.012 * k)
    out = stream.feed(mk(0, 5_000), 101.0)  # rebooted: seq and clock restart
    assert len(out) == 1
    assert stream.seq.lost == 0
    assert stream.seq.resyncs == 1
    assert stream.clock.resets == 1
    assert math.isclose(out[0].t_s, 101.0)


# ---- the calibration and device-info characteristics ------------------------------------------

# The default calibration, byte by byte: version 1; 10000.0 = 0x461c4000, 29400.0 = 0x46e5b000,
# 0.001 ~ 0x3a83126f, 0.0 (IEEE-754 binary32, little-endian); 98 N = 980 dN = 0x03d4; 0.1 N =
# 10 cN.
CAL_DEFAULT_BYTES = bytes.fromhex("01 00401c46 00b0e546 6f12833a 00000000 d403 0a")


def test_calibration_known_bytes():
    assert tc.encode_calibration(TactileCalibration()) == CAL_DEFAULT_BYTES
    assert len(CAL_DEFAULT_BYTES) == tc.CALIBRATION_LEN == 20
    back = tc.decode_calibration(CAL_DEFAULT_BYTES)
    assert isinstance(back, TactileCalibration)
    assert back.r_fixed_ohm == 10000.0 and back.k_n_per_s == 29400.0
    assert back.force_max_n == 98.0 and back.force_step_n == 0.1 and back.adc_max == 4095
    assert back.bend_gain_rad_per_count == pytest.approx(1e-3, rel=1e-7)
    assert tc.calibration_differences(back, TactileCalibration()) == []


_f32 = st.floats(min_value=0.5, max_value=1e9, allow_nan=False, width=32)


@given(_f32, _f32, st.floats(-1024.0, 1024.0, width=32).filter(lambda x: x != 0),
       st.floats(-32768.0, 32768.0, width=32), st.integers(1, 0xFFFF), st.integers(1, 0xFF))
def test_calibration_round_trip(r, k, gain, offset, fmax_dn, step_cn):
    cal = TactileCalibration(r_fixed_ohm=r, k_n_per_s=k, force_max_n=fmax_dn / 10,
                             force_step_n=step_cn / 100, bend_gain_rad_per_count=gain,
                             bend_offset_counts=offset)
    data = tc.encode_calibration(cal)
    assert tc.decode_calibration(data) == cal  # float32 values come back exactly
    assert tc.calibration_differences(tc.decode_calibration(data), cal) == []


def test_calibration_differences_name_the_fields():
    dev = TactileCalibration()
    want = TactileCalibration(k_n_per_s=31000.0, bend_offset_counts=12.0)
    names = [d[0] for d in tc.calibration_differences(dev, want)]
    assert names == ["k_n_per_s", "bend_offset_counts"]
    # a float64 value that rounds to the same float32 is not a difference
    assert tc.calibration_differences(
        TactileCalibration(bend_gain_rad_per_count=float(np.float32(1e-3))),
        TactileCalibration()) == []


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"r_fixed_ohm": 0.0}, "r_fixed_ohm"),
        ({"k_n_per_s": math.inf}, "k_n_per_s"),
        ({"bend_gain_rad_per_count": 0.0}, "bend_gain_rad_per_count"),
        ({"bend_offset_counts": math.nan}, "bend_offset_counts"),
        ({"force_max_n": 98.05}, "force_max_n"),
        ({"force_step_n": 0.0}, "force_step_n"),
        ({"force_step_n": 3.0}, "force_step_n"),
        ({"adc_max": 1023}, "adc_max"),
    ],
)
def test_calibration_encoder_rejects_naming_the_field(kw, field):
    with pytest.raises(FrameError, match=field):
        tc.encode_calibration(TactileCalibration(**kw))


def _patched(offset: int, fmt: str, value) -> bytes:
    b = bytearray(CAL_DEFAULT_BYTES)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


@pytest.mark.parametrize(
    ("data", "fault"),
    [
        (CAL_DEFAULT_BYTES[:-1], tc.CalibrationFault.LENGTH),
        (CAL_DEFAULT_BYTES + b"\x00", tc.CalibrationFault.LENGTH),
        (b"\x02" + CAL_DEFAULT_BYTES[1:], tc.CalibrationFault.VERSION),
        (_patched(1, "<f", -1.0), tc.CalibrationFault.RANGE),
        (_patched(5, "<f", math.nan), tc.CalibrationFault.RANGE),
        (_patched(9, "<f", 0.0), tc.CalibrationFault.RANGE),
        (_patched(13, "<f", math.inf), tc.CalibrationFault.RANGE),
        (_patched(17, "<H", 0), tc.CalibrationFault.RANGE),
        (_patched(19, "<B", 0), tc.CalibrationFault.RANGE),
    ],
)
def test_calibration_decoder_refuses(data, fault):
    assert tc.decode_calibration(data) is fault


@given(st.binary(min_size=20, max_size=20))
def test_calibration_decoder_never_raises_and_accepts_only_encodable(data):
    res = tc.decode_calibration(data)
    if isinstance(res, TactileCalibration):
        assert tc.encode_calibration(res) == data


def test_device_info_and_udp_replies():
    info = tc.DeviceInfo(1, 1, 0x0102)
    data = tc.encode_device_info(info)
    assert data == bytes.fromhex("01 01 02 01") and tc.decode_device_info(data) == info
    assert info.firmware == "1.2" and tc.decode_device_info(data[:3]) is None
    with pytest.raises(FrameError, match="firmware_version"):
        tc.encode_device_info(tc.DeviceInfo(1, 1, 0x10000))
    assert tc.encode_cal_write_request(TactileCalibration()) == b"\x03" + CAL_DEFAULT_BYTES
    assert tc.decode_udp_reply(b"\x82" + CAL_DEFAULT_BYTES) == (0x82, CAL_DEFAULT_BYTES)
    assert tc.decode_udp_reply(b"\x84" + data) == (0x84, data)
    notif = encode_notification([RawTactileSample(1, 2, 3, 4)])
    for other in (notif, b"\x82", b"\x84" + data + b"\x00", b"", b"\x02"):
        assert tc.decode_udp_reply(other) is None
