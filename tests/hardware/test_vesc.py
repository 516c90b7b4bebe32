"""VESC UART codec: REFERENCE.md's bytes, encoders, reply and command decoding, the parser."""

from __future__ import annotations

import binascii
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tacplan.errors import FrameError
from tacplan.hardware import vesc
from tacplan.hardware.crc import crc16_xmodem
from tacplan.hardware.vesc import (
    ALL_FIELDS_MASK,
    CommPacketId,
    VescCommand,
    VescFrameParser,
    VescLimits,
    VescRejection,
    VescReplyDecoder,
    VescValues,
    decode_command,
    decode_values,
    encode_values_payload,
    pack_frame,
)

VECTORS = Path(__file__).parent / "vectors" / "vesc.txt"


# ---- REFERENCE.md examples and the shared vectors ---------------------------------------------


def test_reference_examples_exactly():
    assert vesc.encode_set_rpm(3000) == bytes.fromhex("02 05 08 00 00 0b b8 f8 04 03")
    assert vesc.encode_get_values() == bytes.fromhex("02 01 04 40 84 03")
    assert vesc.encode_alive() == bytes.fromhex("02 01 1e f3 ff 03")


def _python_frame(name: str, arg: str) -> bytes:
    if name == "frame":
        return pack_frame(bytes.fromhex(arg))
    a = None if arg == "-" else int(arg, 0)
    return {
        "rpm": lambda: vesc.encode_set_rpm(a),
        "get_values": vesc.encode_get_values,
        "alive": vesc.encode_alive,
        "fw_version": vesc.encode_fw_version_request,
        "duty_e5": lambda: vesc.encode_set_duty(a / 1e5),
        "current_ma": lambda: vesc.encode_set_current(a / 1e3),
        "brake_ma": lambda: vesc.encode_set_current_brake(a / 1e3),
        "pos_udeg": lambda: vesc.encode_set_pos(math.radians(a / 1e6)),
        "handbrake_ma": lambda: vesc.encode_set_handbrake(a / 1e3),
        "selective": lambda: vesc.encode_get_values_selective(a),
        "estop_ms": lambda: vesc.encode_motor_estop(a / 1e3),
    }[name]()


def vector_rows() -> list[tuple[str, str, bytes]]:
    rows = []
    for line in VECTORS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, arg, frame = line.split()
            rows.append((name, arg, bytes.fromhex(frame)))
    return rows


@pytest.mark.parametrize(("name", "arg", "frame"), vector_rows())
def test_shared_vectors(name, arg, frame):
    assert _python_frame(name, arg) == frame
    parser = VescFrameParser()
    (payload,) = parser.feed(frame)
    assert pack_frame(payload) == frame


@pytest.mark.parametrize(
    ("frame", "payload_len"),
    [
        (vesc.encode_set_duty(0.5), 5),
        (vesc.encode_set_current(1.0), 5),
        (vesc.encode_set_current_brake(1.0), 5),
        (vesc.encode_set_rpm(1000), 5),
        (vesc.encode_set_pos(1.0), 5),
        (vesc.encode_set_handbrake(1.0), 5),
        (vesc.encode_alive(), 1),
        (vesc.encode_get_values(), 1),
        (vesc.encode_get_values_selective(1), 5),
        (vesc.encode_motor_estop(1.0), 3),
    ],
)
def test_exact_payload_lengths(frame, payload_len):
    assert frame[0] == 2
    assert frame[1] == payload_len
    assert len(frame) == payload_len + 5
    assert frame[-1] == 3


def test_field_scalings_and_ids():
    def payload(frame: bytes) -> bytes:
        return frame[2:-3]

    assert payload(vesc.encode_set_duty(-0.12345)) == b"\x05" + struct.pack(">i", -12345)
    assert payload(vesc.encode_set_current(-2.5)) == b"\x06" + struct.pack(">i", -2500)
    assert payload(vesc.encode_set_current_brake(4.0)) == b"\x07" + struct.pack(">i", 4000)
    assert payload(vesc.encode_set_rpm(-900.4)) == b"\x08" + struct.pack(">i", -900)
    assert payload(vesc.encode_set_pos(math.pi)) == b"\x09" + struct.pack(">i", 180_000_000)
    assert payload(vesc.encode_set_handbrake(0.75)) == b"\x0a" + struct.pack(">i", 750)
    assert payload(vesc.encode_get_values_selective(0x81)) == b"\x32" + struct.pack(">I", 0x81)
    assert payload(vesc.encode_motor_estop(2.0)) == b"\x9f" + struct.pack(">H", 2000)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: vesc.encode_set_duty(1.01), "duty"),
        (lambda: vesc.encode_set_duty(math.nan), "duty"),
        (lambda: vesc.encode_set_current(math.inf), "current_a"),
        (lambda: vesc.encode_set_current(3e6), "current_a"),
        (lambda: vesc.encode_set_current_brake(-math.inf), "current_a"),
        (lambda: vesc.encode_set_rpm(2**31), "erpm"),
        (lambda: vesc.encode_set_rpm("3000"), "erpm"),
        (lambda: vesc.encode_set_pos(math.radians(2200.0)), "pos_rad"),
        (lambda: vesc.encode_set_handbrake(math.nan), "current_a"),
        (lambda: vesc.encode_get_values_selective(0), "mask"),
        (lambda: vesc.encode_get_values_selective(1 << 22), "mask"),
        (lambda: vesc.encode_motor_estop(0.0), "hold_s"),
        (lambda: vesc.encode_motor_estop(40.0), "hold_s"),
        (lambda: pack_frame(b""), "length"),
        (lambda: pack_frame(bytes(513)), "length"),
    ],
)
def test_encoders_reject_out_of_range_naming_the_field(call, field):
    with pytest.raises(FrameError, match=field):
        call()


def test_long_frames():
    payload = bytes(range(256)) + bytes(44)
    frame = pack_frame(payload)
    assert frame[:3] == bytes((3, 300 >> 8, 300 & 0xFF))
    crc = crc16_xmodem(payload)
    assert frame[-3:] == bytes((crc >> 8, crc & 0xFF, 3))
    assert VescFrameParser().feed(frame) == [payload]
    # The firmware's receiver accepts a 255-byte payload in the long form too.
    p255 = bytes(255)
    c = crc16_xmodem(p255)
    long255 = bytes((3, 0, 255)) + p255 + bytes((c >> 8, c & 0xFF, 3))
    assert VescFrameParser().feed(long255) == [p255]


# ---- GET_VALUES and GET_VALUES_SELECTIVE decoding ---------------------------------------------


def reference_get_values_payload() -> bytes:
    """A full reply built from REFERENCE.md's offsets, independently of vesc.py's table."""
    p = bytearray(74)
    p[0] = 4
    struct.pack_into(">h", p, 1, 456)  # temp_fet 45.6 C
    struct.pack_into(">h", p, 3, -123)  # temp_motor -12.3 C
    struct.pack_into(">i", p, 5, -1234)  # motor current -12.34 A
    struct.pack_into(">i", p, 9, 567)  # input current 5.67 A
    struct.pack_into(">i", p, 13, 10)  # id 0.10 A
    struct.pack_into(">i", p, 17, -20)  # iq -0.20 A
    struct.pack_into(">h", p, 21, -512)  # duty -0.512
    struct.pack_into(">i", p, 23, -4321)  # erpm
    struct.pack_into(">h", p, 27, 118)  # v_in 11.8 V
    struct.pack_into(">i", p, 29, 12345)  # 1.2345 Ah
    struct.pack_into(">i", p, 33, 2)  # 0.0002 Ah charged
    struct.pack_into(">i", p, 37, 150000)  # 15 Wh
    struct.pack_into(">i", p, 41, 0)
    struct.pack_into(">i", p, 45, -777)  # tachometer
    struct.pack_into(">i", p, 49, 99999)  # tachometer_abs
    p[53] = 6  # OVER_TEMP_MOTOR
    struct.pack_into(">i", p, 54, 90_000_000)  # pid_pos 90 deg
    p[58] = 17  # controller id
    struct.pack_into(">hhh", p, 59, 301, 302, 303)
    struct.pack_into(">i", p, 65, -1500)  # vd -1.5 V
    struct.pack_into(">i", p, 69, 2500)  # vq 2.5 V
    p[73] = 0x03  # timeout and kill switch active
    return bytes(p)


def test_full_get_values_reply_by_reference_offsets():
    assert len(reference_get_values_payload()) == vesc.GET_VALUES_PAYLOAD_LEN == 74
    v = decode_values(reference_get_values_payload())
    assert isinstance(v, VescValues)
    assert v.mask == ALL_FIELDS_MASK
    assert v.temp_fet_c == pytest.approx(45.6)
    assert v.temp_motor_c == pytest.approx(-12.3)
    assert v.current_motor_a == pytest.approx(-12.34)
    assert v.current_in_a == pytest.approx(5.67)
    assert v.id_a == pytest.approx(0.10)
    assert v.iq_a == pytest.approx(-0.20)
    assert v.duty == pytest.approx(-0.512)
    assert v.erpm == -4321
    assert v.v_in_v == pytest.approx(11.8)
    assert v.amp_hours_ah == pytest.approx(1.2345)
    assert v.amp_hours_charged_ah == pytest.approx(0.0002)
    assert v.watt_hours_wh == pytest.approx(15.0)
    assert v.watt_hours_charged_wh == 0
    assert v.tachometer == -777
    assert v.tachometer_abs == 99999
    assert v.fault_code == 6
    assert v.fault_name == "OVER_TEMP_MOTOR"
    assert v.pid_pos_rad == pytest.approx(math.pi / 2)
    assert v.controller_id == 17
    assert (v.temp_mos1_c, v.temp_mos2_c, v.temp_mos3_c) == pytest.approx((30.1, 30.2, 30.3))
    assert v.vd_v == pytest.approx(-1.5)
    assert v.vq_v == pytest.approx(2.5)
    assert v.timeout_active is True
    assert v.kill_switch_active is True
    assert encode_values_payload(v) == reference_get_values_payload()


def test_selective_reply_order_and_temp_mos_bit():
    full = decode_values(reference_get_values_payload())
    assert isinstance(full, VescValues)
    # bits 1 (temp_motor), 7 (rpm), 15 (fault), 18 (three temp_mos), 21 (status)
    mask = (1 << 1) | (1 << 7) | (1 << 15) | (1 << 18) | (1 << 21)
    payload = (
        bytes((50,))
        + struct.pack(">I", mask)
        + struct.pack(">h", -123)
        + struct.pack(">i", -4321)
        + bytes((6,))
        + struct.pack(">hhh", 301, 302, 303)
        + bytes((0x01,))
    )
    v = decode_values(payload)
    assert isinstance(v, VescValues)
    assert v.mask == mask
    assert v.temp_motor_c == pytest.approx(-12.3)
    assert v.erpm == -4321
    assert v.fault_code == 6
    assert v.temp_mos3_c == pytest.approx(30.3)
    assert v.timeout_active is True
    assert v.kill_switch_active is False
    assert v.temp_fet_c is None
    assert v.v_in_v is None
    assert v.fault_name == "OVER_TEMP_MOTOR"
    assert encode_values_payload(v, selective=True) == payload


@pytest.mark.parametrize("bit", range(22))
def test_every_single_field_selective_round_trip(bit):
    full = decode_values(reference_get_values_payload())
    assert isinstance(full, VescValues)
    kw = {name: getattr(full, name) for name in VescValues.__dataclass_fields__ if name != "mask"}
    one = VescValues(mask=1 << bit, **kw)
    payload = encode_values_payload(one, selective=True)
    back = decode_values(payload)
    assert isinstance(back, VescValues)
    assert back.mask == 1 << bit
    present = [n for n in kw if getattr(back, n) is not None]
    assert present, "every bit carries at least one field"
    for n in present:
        assert getattr(back, n) == pytest.approx(getattr(full, n))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"", "length"),
        (reference_get_values_payload()[:73], "length"),
        (reference_get_values_payload() + b"\x00", "length"),
        (bytes((50, 0, 0, 0)), "length"),
        (bytes((50,)) + struct.pack(">I", 1 << 22), "unknown"),
        (bytes((50,)) + struct.pack(">I", 1) + b"\x00", "length"),
        (bytes((99, 1, 2, 3)), "unknown"),
    ],
)
def test_values_rejections(payload, reason):
    r = decode_values(payload)
    assert isinstance(r, VescRejection)
    assert r.reason == reason


@pytest.mark.parametrize(
    ("offset", "fmt", "raw", "field"),
    [
        (1, ">h", 2600, "temp_fet_c"),  # 260 C
        (5, ">i", 50_000, "current_motor_a"),  # 500 A
        (21, ">h", 1001, "duty"),  # 1.001
        (23, ">i", 2_000_000, "erpm"),
        (27, ">h", -5, "v_in_v"),  # -0.5 V
        (29, ">i", -1, "amp_hours_ah"),
        (65, ">i", 200_000, "vd_v"),  # 200 V
    ],
)
def test_implausible_values_rejected_and_counted(offset, fmt, raw, field):
    p = bytearray(reference_get_values_payload())
    struct.pack_into(fmt, p, offset, raw)
    dec = VescReplyDecoder()
    r = dec.decode(bytes(p))
    assert isinstance(r, VescRejection)
    assert r.reason == "range"
    assert field in r.detail
    assert (dec.ok, dec.rejected_range, dec.rejected) == (0, 1, 1)
    assert isinstance(dec.decode(reference_get_values_payload()), VescValues)
    assert dec.ok == 1


def test_limits_are_configurable():
    p = bytearray(reference_get_values_payload())
    struct.pack_into(">h", p, 27, 500)  # 50 V
    assert isinstance(decode_values(bytes(p)), VescValues)
    assert isinstance(decode_values(bytes(p), VescLimits(v_in_max_v=30.0)), VescRejection)


def test_encode_values_payload_rejects_missing_or_unencodable():
    with pytest.raises(FrameError, match="temp_fet_c"):
        encode_values_payload(VescValues(mask=1), selective=True)
    full = decode_values(reference_get_values_payload())
    assert isinstance(full, VescValues)
    with pytest.raises(FrameError, match="fault_code"):
        encode_values_payload(VescValues(**{**_as_kw(full), "fault_code": 300}))
    with pytest.raises(FrameError, match="temp_fet_c"):
        encode_values_payload(VescValues(**{**_as_kw(full), "temp_fet_c": 5000.0}))
    with pytest.raises(FrameError, match="mask"):
        encode_values_payload(VescValues(mask=0), selective=True)


def _as_kw(v: VescValues) -> dict:
    return {n: getattr(v, n) for n in VescValues.__dataclass_fields__}


def test_fault_names():
    assert vesc.fault_name(0) == "NONE"
    assert vesc.fault_name(22) == "RESOLVER_LOS"
    assert vesc.fault_name(200) == "FAULT_200"


# ---- command decoding (the simulated VESC's side) --------------------------------------------


@pytest.mark.parametrize(
    ("frame", "expected"),
    [
        (vesc.encode_set_duty(-0.25), VescCommand(CommPacketId.SET_DUTY, -0.25)),
        (vesc.encode_set_current(1.5), VescCommand(CommPacketId.SET_CURRENT, 1.5)),
        (vesc.encode_set_current_brake(2.0), VescCommand(CommPacketId.SET_CURRENT_BRAKE, 2.0)),
        (vesc.encode_set_rpm(3000), VescCommand(CommPacketId.SET_RPM, 3000.0)),
        (vesc.encode_set_handbrake(0.5), VescCommand(CommPacketId.SET_HANDBRAKE, 0.5)),
        (vesc.encode_alive(), VescCommand(CommPacketId.ALIVE)),
        (vesc.encode_get_values(), VescCommand(CommPacketId.GET_VALUES)),
        (
            vesc.encode_get_values_selective(0x1234),
            VescCommand(CommPacketId.GET_VALUES_SELECTIVE, 0x1234),
        ),
        (vesc.encode_motor_estop(5.0), VescCommand(CommPacketId.MOTOR_ESTOP, 5.0)),
    ],
)
def test_command_round_trip(frame, expected):
    (payload,) = VescFrameParser().feed(frame)
    assert decode_command(payload) == expected


def test_set_pos_round_trip_in_radians():
    (payload,) = VescFrameParser().feed(vesc.encode_set_pos(1.2345))
    cmd = decode_command(payload)
    assert isinstance(cmd, VescCommand)
    assert cmd.value == pytest.approx(1.2345, abs=1e-7)


@pytest.mark.parametrize(
    "payload",
    [b"", b"\x08\x00", b"\x1e\x00", b"\x05" + struct.pack(">i", 200_000), b"\x63"],
)
def test_command_rejections(payload):
    assert isinstance(decode_command(payload), VescRejection)


# ---- streaming parser ----------------------------------------------------------------------


def _conserved(p: VescFrameParser, fed: int) -> bool:
    return p.bytes_ok + p.bytes_dropped + p.pending == fed


def test_parser_byte_by_byte_and_in_one_chunk():
    frames = [vesc.encode_set_rpm(i * 100) for i in range(20)] + [pack_frame(bytes(400))]
    stream = b"".join(frames)
    expected = [f[2:-3] if f[0] == 2 else f[3:-3] for f in frames]
    p1 = VescFrameParser()
    got = []
    for b in stream:
        got += p1.feed(bytes((b,)))
    assert got == expected
    assert VescFrameParser().feed(stream) == expected
    assert p1.frames_ok == len(frames)
    assert p1.errors == 0
    assert p1.bytes_dropped == 0
    assert _conserved(p1, len(stream))


def test_parser_drops_one_byte_per_bad_frame_and_resyncs():
    good = vesc.encode_set_rpm(3000)
    bad_crc = bytearray(good)
    bad_crc[4] ^= 0x01
    bad_stop = bytearray(good)
    bad_stop[-1] = 0x04
    zero_len = b"\x02\x00"
    noise = b"\x55\xaa\x10"
    stream = noise + bytes(bad_crc) + bytes(bad_stop) + zero_len + good
    p = VescFrameParser()
    assert p.feed(stream) == [good[2:-3]]
    assert p.crc_errors == 1
    assert p.stop_errors == 1
    assert p.length_errors >= 1
    assert p.frames_ok == 1
    assert p.pending == 0
    assert _conserved(p, len(stream))


def test_parser_waits_for_a_long_candidate_then_recovers_the_frames_inside():
    """A noise 0x02 with a large length stalls the parser until that many bytes arrive."""
    good = [vesc.encode_set_current(float(i)) for i in range(30)]
    stream = b"\x02\xf0" + b"".join(good)
    p = VescFrameParser()
    got = p.feed(stream)
    assert got == [f[2:-3] for f in good]
    assert _conserved(p, len(stream))


def test_parser_oversize_length_rejected():
    p = VescFrameParser()
    assert p.feed(b"\x03\x02\x01" + bytes(10)) == []
    assert p.length_errors == 1
    p.reset()
    assert p.pending == 0


def test_framing_property_stop_byte_borrowed_from_a_long_frame():
    """Documented VESC behaviour (firmware alike): 0x03 ends a frame and starts a long one."""
    short = vesc.encode_set_rpm(1)
    long_payload = bytes(300)
    stream = short[:-1] + pack_frame(long_payload)  # the short frame lost its stop byte
    assert VescFrameParser().feed(stream) == [short[2:-3]]
    assert VescFrameParser().feed(short + pack_frame(long_payload)) == [
        short[2:-3],
        long_payload,
    ]


# ---- COMM_FW_VERSION --------------------------------------------------------------------------

# A reply as firmware 6.05 on a "60_MK6" sends it (comm/commands.c, COMM_FW_VERSION), written
# out byte by byte: id, major, minor, HW_NAME + NUL, 12-byte UUID, pairing_done, test build,
# HW_TYPE, custom config count, phase filters, QML HW, QML app, NRF flags, FW_NAME + NUL.
FW_REPLY = bytes.fromhex(
    "00 06 05"
    " 36 30 5f 4d 4b 36 00"  # "60_MK6"
    " 1f 00 2a 00 0d 51 33 35 39 38 32 36"  # UUID
    " 01 00 00 02 01 00 00 03"
    " 74 61 63 00"  # "tac"
)


def test_fw_version_request_bytes():
    # CRC-16/XMODEM of the single byte 00 is 0000 (binascii.crc_hqx(b"\0", 0) == 0).
    assert vesc.encode_fw_version_request() == bytes.fromhex("02 01 00 00 00 03")
    assert decode_command(b"\x00") == VescCommand(CommPacketId.FW_VERSION)


def test_fw_version_known_reply_decodes_every_field():
    fw = vesc.decode_fw_version(FW_REPLY)
    assert fw == vesc.VescFirmware(
        major=6, minor=5, hw_name="60_MK6", uuid=bytes.fromhex("1f002a000d51333539383236"),
        pairing_done=True, test_version=0, hw_type=0, custom_config_count=2,
        has_phase_filters=True, qml_hw=0, qml_app=0, nrf_flags=3, fw_name="tac")
    assert fw.version == "6.05" and fw.hw_type_name == "VESC" and not fw.has_motor_estop
    assert fw.describe() == "6.05 60_MK6 tac uuid 1f002a000d51333539383236"
    assert vesc.encode_fw_version_payload(fw) == FW_REPLY
    frame = pack_frame(FW_REPLY)
    crc = binascii.crc_hqx(FW_REPLY, 0)
    assert frame == bytes((2, len(FW_REPLY))) + FW_REPLY + crc.to_bytes(2, "big") + b"\x03"
    assert VescFrameParser().feed(frame) == [FW_REPLY]


def test_fw_version_older_firmware_stops_early():
    # 3.x firmware: id, major, minor, HW_NAME only; 5.x before the QML fields.
    old = bytes.fromhex("00 03 28") + b"410\x00"
    fw = vesc.decode_fw_version(old)
    assert fw == vesc.VescFirmware(3, 40, "410")
    assert fw.uuid is None and fw.fw_name is None and fw.version == "3.40"
    mid = FW_REPLY[: 3 + 7 + 12 + 3]
    fw = vesc.decode_fw_version(mid)
    assert isinstance(fw, vesc.VescFirmware)
    assert (fw.pairing_done, fw.test_version, fw.hw_type, fw.custom_config_count) == (
        True, 0, 0, None)
    assert vesc.encode_fw_version_payload(fw) == mid
    beta = vesc.VescFirmware(6, 6, "STORMCORE", bytes(12), False, 3)
    assert beta.version == "6.06-beta3" and beta.has_motor_estop


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"", "length"),
        (b"\x00\x06", "length"),
        (b"\x04\x06\x05x\x00", "unknown"),
        (b"\x00\x06\x0560_MK6", "length"),  # no NUL
        (b"\x00\x06\x05\x0160\x00", "length"),  # not printable
        (b"\x00\x06\x05A\x00" + bytes(5), "length"),  # UUID cut short
        (FW_REPLY[:-1], "length"),  # FW_NAME without its NUL
    ],
)
def test_fw_version_rejections(payload, reason):
    res = vesc.decode_fw_version(payload)
    assert isinstance(res, VescRejection) and res.reason == reason


def test_fw_version_encoder_rejects_unencodable():
    with pytest.raises(FrameError, match="hw_name"):
        vesc.encode_fw_version_payload(vesc.VescFirmware(6, 5, "bad\x00name"))
    with pytest.raises(FrameError, match="major"):
        vesc.encode_fw_version_payload(vesc.VescFirmware(256, 5, "x"))
    with pytest.raises(FrameError, match="uuid"):
        vesc.encode_fw_version_payload(vesc.VescFirmware(6, 5, "x", b"\x01"))


@given(st.binary(max_size=80))
def test_fw_version_decoder_never_raises(data):
    res = vesc.decode_fw_version(b"\x00" + data)
    if isinstance(res, vesc.VescFirmware):
        # whatever it accepted, re-encoding gives a prefix-consistent payload
        assert vesc.decode_fw_version(vesc.encode_fw_version_payload(res)) == res


@given(
    st.integers(0, 255), st.integers(0, 255),
    st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=20),
    st.binary(min_size=12, max_size=12), st.lists(st.integers(0, 255), min_size=8, max_size=8),
    st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=20),
)
def test_fw_version_round_trip(major, minor, hw, uuid, tail, name):
    fw = vesc.VescFirmware(major, minor, hw, uuid, bool(tail[0]), tail[1], tail[2], tail[3],
                           bool(tail[4]), tail[5], tail[6], tail[7], name)
    assert vesc.decode_fw_version(vesc.encode_fw_version_payload(fw)) == fw
