"""Control frames Pi <-> ESP32: COBS, messages, validation, the streaming decoder."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest

from tacplan.errors import FrameError
from tacplan.hardware import control_codec as cc
from tacplan.hardware.control_codec import (
    BodyCommand,
    ControlStreamDecoder,
    EStop,
    EStopReason,
    FrameFault,
    Gait,
    Heartbeat,
    Status,
    StatusFlags,
    Telemetry,
    cobs_decode,
    cobs_encode,
    decode_chunk,
    decode_frame_body,
    encode,
    encode_frame_body,
)
from tacplan.hardware.crc import crc16_xmodem

HERE = Path(__file__).parent / "vectors"


def cobs_rows() -> list[tuple[bytes, bytes]]:
    rows = []
    for line in (HERE / "cobs.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            a, b = line.split()
            rows.append((b"" if a == "-" else bytes.fromhex(a), bytes.fromhex(b)))
    return rows


def message_from_fields(tok: list[str]) -> cc.Message:
    """A message from a control.txt row's fields (type, seq, payload values)."""
    t, seq, rest = int(tok[0]), int(tok[1]), tok[2:]
    if t == 1:
        return BodyCommand(seq, float(rest[0]), float(rest[1]), Gait(int(rest[2])))
    if t == 2:
        return Heartbeat(seq, int(rest[0]))
    if t == 3:
        return Status(
            seq,
            StatusFlags(int(rest[0])),
            float(rest[1]),
            float(rest[2]),
            float(rest[3]),
            int(rest[4]),
            int(rest[5]),
        )
    if t == 4:
        return Telemetry(seq, int(rest[0]), int(rest[1]), int(rest[2]), int(rest[3]))
    return EStop(seq, EStopReason(int(rest[0])))


def control_rows() -> list[tuple[cc.Message, bytes]]:
    rows = []
    for line in (HERE / "control.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            tok = line.split()
            rows.append((message_from_fields(tok[:-1]), bytes.fromhex(tok[-1])))
    return rows


@pytest.mark.parametrize(("decoded", "encoded"), cobs_rows())
def test_cobs_vectors(decoded, encoded):
    assert cobs_encode(decoded) == encoded
    assert cobs_decode(encoded) == decoded
    assert 0 not in encoded


@pytest.mark.parametrize("bad", [b"\x00", b"\x05\x11\x22", b"\x03\x11\x00", b"\x02\x11\x00\x01"])
def test_cobs_rejects_malformed(bad):
    assert cobs_decode(bad) is None


@pytest.mark.parametrize(("msg", "wire"), control_rows())
def test_shared_vectors(msg, wire):
    assert encode(msg) == wire
    assert ControlStreamDecoder().feed(wire) == [msg]


def test_frame_layout():
    body = encode_frame_body(BodyCommand(0x0201, 0.5, -0.25, Gait.TROT))
    assert body[:4] == bytes((1, 1, 0x01, 0x02))
    assert body[4:13] == struct.pack("<ffB", 0.5, -0.25, 2)
    assert body[13:] == struct.pack("<H", crc16_xmodem(body[:13]))
    wire = encode(BodyCommand(1, 0.0, 0.0))
    assert wire[0] == 0
    assert wire[-1] == 0
    assert 0 not in wire[1:-1]


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        (BodyCommand(0, math.nan, 0.0), "v_mps"),
        (BodyCommand(0, 0.0, math.inf), "omega_radps"),
        (BodyCommand(0, 5.5, 0.0), "v_mps"),
        (BodyCommand(0, 0.0, -10.5), "omega_radps"),
        (BodyCommand(0, 0.0, 0.0, 7), "gait"),
        (BodyCommand(65536, 0.0, 0.0), "seq"),
        (BodyCommand(-1, 0.0, 0.0), "seq"),
        (Heartbeat(0, 2**32), "host_time_ms"),
        (Heartbeat(0, -1), "host_time_ms"),
        (Status(0, StatusFlags(0), math.nan, 0.0, 0.0, 1, 0), "battery_v"),
        (Status(0, StatusFlags(0), -1.0, 0.0, 0.0, 1, 0), "battery_v"),
        (Status(0, 0x10, 12.0, 0.0, 0.0, 1, 0), "flags"),
        (Status(0, StatusFlags(0), 12.0, -math.inf, 0.0, 1, 0), "v_mps"),
        (Status(0, StatusFlags(0), 12.0, 0.0, 0.0, 70000, 0), "firmware_version"),
        (Telemetry(0, 0, 0, 0, -129), "rssi_dbm"),
        (Telemetry(0, 0, 65536, 0, 0), "rx_frames_ok"),
        (EStop(0, 9), "reason"),
    ],
)
def test_encoder_validation_names_the_field(msg, field):
    with pytest.raises(FrameError, match=field):
        encode(msg)


def test_encoder_rejects_non_messages():
    with pytest.raises(FrameError, match="no known type"):
        encode("hello")  # type: ignore[arg-type]


def _reframe(body: bytes) -> bytes:
    """COBS-wrap a hand-made body, with a valid CRC."""
    return b"\x00" + cobs_encode(body + struct.pack("<H", crc16_xmodem(body))) + b"\x00"


@pytest.mark.parametrize(
    ("body", "fault"),
    [
        (bytes((2, 1, 0, 0)) + struct.pack("<ffB", 0, 0, 1), FrameFault.VERSION),
        (bytes((1, 9, 0, 0)) + b"\x00", FrameFault.TYPE),
        (bytes((1, 1, 0, 0)) + struct.pack("<ff", 0, 0), FrameFault.LENGTH),
        (bytes((1, 2, 0, 0)) + struct.pack("<IB", 0, 0), FrameFault.LENGTH),
        (bytes((1, 1, 0, 0)) + struct.pack("<ffB", math.nan, 0, 1), FrameFault.RANGE),
        (bytes((1, 1, 0, 0)) + struct.pack("<ffB", 0, math.inf, 1), FrameFault.RANGE),
        (bytes((1, 1, 0, 0)) + struct.pack("<ffB", 6.0, 0, 1), FrameFault.RANGE),
        (bytes((1, 1, 0, 0)) + struct.pack("<ffB", 0, 0, 3), FrameFault.RANGE),
        (bytes((1, 3, 0, 0)) + struct.pack("<BfffHH", 0x20, 12, 0, 0, 1, 0), FrameFault.RANGE),
        (bytes((1, 3, 0, 0)) + struct.pack("<BfffHH", 0, math.nan, 0, 0, 1, 0), FrameFault.RANGE),
        (bytes((1, 3, 0, 0)) + struct.pack("<BfffHH", 0, 40.0, 0, 0, 1, 0), FrameFault.RANGE),
        (bytes((1, 5, 0, 0)) + b"\x06", FrameFault.RANGE),
    ],
)
def test_decoder_rejects_and_counts(body, fault):
    dec = ControlStreamDecoder()
    assert dec.feed(_reframe(body)) == []
    assert dec.faults[fault] == 1
    assert dec.rejected == 1
    assert dec.frames_ok == 0


def test_crc_cobs_and_short_faults():
    wire = bytearray(encode(Heartbeat(3, 99)))
    wire[5] ^= 0x01
    assert decode_chunk(bytes(wire[1:-1])) is FrameFault.CRC
    assert decode_chunk(b"\x05\x01") is FrameFault.COBS
    assert decode_frame_body(b"\x01\x02\x03") is FrameFault.LENGTH
    assert decode_chunk(b"\x01" * 65) is FrameFault.LENGTH


def test_overlong_chunk_discarded_until_next_zero_and_counted_once():
    dec = ControlStreamDecoder()
    msg = Heartbeat(1, 2)
    out = dec.feed(b"\x07" * 500 + encode(msg))
    assert out == [msg]
    assert dec.faults[FrameFault.LENGTH] == 1
    assert dec.rejected == 1


def test_stream_resyncs_after_noise_and_split_feeds():
    msgs = [
        BodyCommand(i, 0.01 * i, -0.02 * i, Gait.WALK) if i % 3 else Heartbeat(i, 1000 * i)
        for i in range(50)
    ]
    stream = b"".join(b"\x13\x37\x42" + encode(m) for m in msgs)
    dec = ControlStreamDecoder()
    got: list[cc.Message] = []
    for i in range(0, len(stream), 7):
        got += dec.feed(stream[i : i + 7])
    assert len(got) == len(msgs)
    for g, m in zip(got, msgs, strict=True):
        assert type(g) is type(m)
        assert g.seq == m.seq
    assert dec.frames_ok == 50
    assert dec.rejected == 50  # each noise chunk
    assert dec.pending == 0


def test_float32_rounding_round_trip():
    m = BodyCommand(5, 0.1, 0.3, Gait.WALK)
    (back,) = ControlStreamDecoder().feed(encode(m))
    assert back.v_mps == struct.unpack("<f", struct.pack("<f", 0.1))[0]
    assert back.omega_radps == pytest.approx(0.3, rel=1e-7)


def test_every_type_round_trips():
    msgs = [
        BodyCommand(1, -0.5, 1.25, Gait.STAND),
        Heartbeat(2, 123456),
        Status(
            3,
            StatusFlags.MOTORS_ENABLED | StatusFlags.WATCHDOG_TRIPPED,
            12.25,
            0.5,
            -0.75,
            0x0203,
            2,
        ),
        Telemetry(4, 99999, 10, 2, -55),
        EStop(5, EStopReason.LINK_LOST),
    ]
    dec = ControlStreamDecoder()
    assert dec.feed(b"".join(encode(m) for m in msgs)) == msgs
    assert isinstance(dec.feed(encode(msgs[2]))[0].flags, StatusFlags)
