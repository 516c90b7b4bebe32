"""Control frames between the Raspberry Pi and the ESP32-S3: messages, COBS framing, a decoder.

Pure: no I/O. The same bytes travel over UDP (one frame per datagram) or a serial line.

**Frame** (little-endian; CRC-16/XMODEM over ``version..payload``)::

    u8 version (1) | u8 type | u16 seq | payload | u16 crc16

On the wire a frame is COBS-encoded (Cheshire & Baker 1999) and delimited by zero bytes on
both sides, ``0x00 | COBS(frame) | 0x00``: the leading zero isolates whatever noise came
before, so a frame after noise is always recovered; an empty chunk (two zeros in a row) is
no frame and no error.

**Messages** (payload layouts)::

    type  name          direction   payload
    1     BODY_COMMAND  Pi -> ESP   f32 v_mps | f32 omega_radps | u8 gait            (9 B)
    2     HEARTBEAT     Pi -> ESP   u32 host_time_ms                                  (4 B)
    3     STATUS        ESP -> Pi   u8 flags | f32 battery_v | f32 v_mps |
                                    f32 omega_radps | u16 firmware_version |
                                    u16 heartbeat_seq (the last heartbeat seen)      (17 B)
    4     TELEMETRY     ESP -> Pi   u32 uptime_ms | u16 rx_frames_ok |
                                    u16 rx_frames_bad | i8 rssi_dbm                   (9 B)
    5     ESTOP         both        u8 reason                                         (1 B)

Encoders and decoders share one validation: seq is a u16; floats are finite and within the
protocol's bounds (|v| <= 5 m/s, |omega| <= 10 rad/s, battery 0..30 V); enums and flags hold
known values. An encoder raises :class:`tacplan.errors.FrameError` naming the field; a decoder
rejects the frame and counts it (NaN or out-of-range telemetry never reaches a policy).
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

from tacplan.errors import FrameError
from tacplan.hardware.crc import crc16_xmodem

PROTOCOL_VERSION = 1
"""The control protocol version this codec speaks."""

V_LIMIT_MPS = 5.0
"""Largest |forward speed| a frame may carry (a sanity bound; the driver clamps far lower)."""

OMEGA_LIMIT_RADPS = 10.0
"""Largest |yaw rate| a frame may carry."""

BATTERY_MAX_V = 30.0
"""Largest battery voltage a STATUS frame may carry (the pack is a 3S LiPo, 12.6 V full)."""

MAX_ENCODED_LEN = 64
"""A COBS chunk longer than this is discarded unread (the largest valid one is 24 bytes)."""


class MessageType(enum.IntEnum):
    """The ``type`` byte of a control frame."""

    BODY_COMMAND = 1
    HEARTBEAT = 2
    STATUS = 3
    TELEMETRY = 4
    ESTOP = 5


class Gait(enum.IntEnum):
    """The quadruped gait a body command asks for."""

    STAND = 0
    WALK = 1
    TROT = 2


class EStopReason(enum.IntEnum):
    """Why an e-stop was raised."""

    UNSPECIFIED = 0
    OPERATOR = 1  # a signal or a key on the Pi
    BUTTON = 2  # the ESP32's button
    WATCHDOG = 3  # an input went silent
    LINK_LOST = 4  # no heartbeat within the timeout
    FAULT = 5  # a layer failed


class StatusFlags(enum.IntFlag):
    """State bits in a STATUS frame; the other bits are reserved (zero)."""

    ESTOP_PRESSED = 0x01
    WATCHDOG_TRIPPED = 0x02
    MOTORS_ENABLED = 0x04
    VESC_LINK_OK = 0x08


_STATUS_KNOWN = 0x0F


@dataclass(frozen=True, slots=True)
class BodyCommand:
    """Body velocity command: forward speed (m/s), yaw rate (rad/s), gait."""

    seq: int
    v_mps: float
    omega_radps: float
    gait: Gait = Gait.WALK


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Liveness from the Pi; ``host_time_ms`` is the Pi's clock in ms modulo 2^32."""

    seq: int
    host_time_ms: int


@dataclass(frozen=True, slots=True)
class Status:
    """The ESP32's state: flags, battery (V), measured body speed (m/s) and yaw rate (rad/s),
    firmware version (``major << 8 | minor``) and the seq of the last heartbeat it received.
    """

    seq: int
    flags: StatusFlags
    battery_v: float
    v_mps: float
    omega_radps: float
    firmware_version: int
    heartbeat_seq: int


@dataclass(frozen=True, slots=True)
class Telemetry:
    """Link health from the ESP32: uptime (ms), frames it accepted and rejected (mod 2^16),
    Wi-Fi RSSI (dBm).
    """

    seq: int
    uptime_ms: int
    rx_frames_ok: int
    rx_frames_bad: int
    rssi_dbm: int


@dataclass(frozen=True, slots=True)
class EStop:
    """An emergency stop request, either direction."""

    seq: int
    reason: EStopReason


Message = BodyCommand | Heartbeat | Status | Telemetry | EStop

_HEADER = struct.Struct("<BBH")
_CRC = struct.Struct("<H")
_PAYLOADS: dict[MessageType, struct.Struct] = {
    MessageType.BODY_COMMAND: struct.Struct("<ffB"),
    MessageType.HEARTBEAT: struct.Struct("<I"),
    MessageType.STATUS: struct.Struct("<BfffHH"),
    MessageType.TELEMETRY: struct.Struct("<IHHb"),
    MessageType.ESTOP: struct.Struct("<B"),
}
_TYPE_OF: dict[type, MessageType] = {
    BodyCommand: MessageType.BODY_COMMAND,
    Heartbeat: MessageType.HEARTBEAT,
    Status: MessageType.STATUS,
    Telemetry: MessageType.TELEMETRY,
    EStop: MessageType.ESTOP,
}


# ---------------------------------------------------------------------------------------------
# COBS


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no delimiter appended); the result has no zero byte.

    Canonical form: a run of 254 non-zero bytes ending the input adds no empty final group.
    """
    out = bytearray()
    blocks = bytes(data).split(b"\x00")
    last = len(blocks) - 1
    for j, whole in enumerate(blocks):
        block = whole
        while len(block) >= 254:
            out.append(0xFF)
            out += block[:254]
            block = block[254:]
            if not block and j == last:
                return bytes(out)
        out.append(len(block) + 1)
        out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """Decode one COBS chunk (without its delimiter); None when it is malformed."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            return None
        end = i + code
        if end > n:
            return None
        block = data[i + 1 : end]
        if 0 in block:
            return None
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# ---------------------------------------------------------------------------------------------
# Validation shared by encoder and decoder


def _int(name: str, v: object, lo: int, hi: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise FrameError(f"control field {name}={v!r} is outside {lo}..{hi}")


def _float(name: str, v: object, lo: float, hi: float) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise FrameError(f"control field {name}={v!r} is not a number")
    if not math.isfinite(v):
        raise FrameError(f"control field {name}={v!r} is not finite")
    if not lo <= v <= hi:
        raise FrameError(f"control field {name}={v!r} is outside [{lo}, {hi}]")


def _enum(name: str, v: object, cls: type[enum.IntEnum]) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v not in cls._value2member_map_:
        raise FrameError(f"control field {name}={v!r} is not a {cls.__name__}")


def _validate(m: Message) -> tuple[MessageType, tuple[float | int, ...]]:
    """Check every field of ``m``; return its type and payload values. Raises FrameError."""
    mtype = _TYPE_OF.get(type(m))
    if mtype is None:
        raise FrameError(f"control message {m!r} is of no known type")
    _int("seq", m.seq, 0, 0xFFFF)
    if isinstance(m, BodyCommand):
        _float("v_mps", m.v_mps, -V_LIMIT_MPS, V_LIMIT_MPS)
        _float("omega_radps", m.omega_radps, -OMEGA_LIMIT_RADPS, OMEGA_LIMIT_RADPS)
        _enum("gait", m.gait, Gait)
        return mtype, (m.v_mps, m.omega_radps, int(m.gait))
    if isinstance(m, Heartbeat):
        _int("host_time_ms", m.host_time_ms, 0, 0xFFFFFFFF)
        return mtype, (m.host_time_ms,)
    if isinstance(m, Status):
        _int("flags", m.flags, 0, _STATUS_KNOWN)
        _float("battery_v", m.battery_v, 0.0, BATTERY_MAX_V)
        _float("v_mps", m.v_mps, -V_LIMIT_MPS, V_LIMIT_MPS)
        _float("omega_radps", m.omega_radps, -OMEGA_LIMIT_RADPS, OMEGA_LIMIT_RADPS)
        _int("firmware_version", m.firmware_version, 0, 0xFFFF)
        _int("heartbeat_seq", m.heartbeat_seq, 0, 0xFFFF)
        return mtype, (
            int(m.flags),
            m.battery_v,
            m.v_mps,
            m.omega_radps,
            m.firmware_version,
            m.heartbeat_seq,
        )
    if isinstance(m, Telemetry):
        _int("uptime_ms", m.uptime_ms, 0, 0xFFFFFFFF)
        _int("rx_frames_ok", m.rx_frames_ok, 0, 0xFFFF)
        _int("rx_frames_bad", m.rx_frames_bad, 0, 0xFFFF)
        _int("rssi_dbm", m.rssi_dbm, -128, 127)
        return mtype, (m.uptime_ms, m.rx_frames_ok, m.rx_frames_bad, m.rssi_dbm)
    _enum("reason", m.reason, EStopReason)
    return mtype, (int(m.reason),)


def encode_frame_body(m: Message) -> bytes:
    """The frame before COBS: header, payload, CRC. Raises FrameError for a bad field."""
    mtype, values = _validate(m)
    body = _HEADER.pack(PROTOCOL_VERSION, mtype, m.seq) + _PAYLOADS[mtype].pack(*values)
    return body + _CRC.pack(crc16_xmodem(body))


def encode(m: Message) -> bytes:
    """The wire bytes of a message: ``0x00 | COBS(frame) | 0x00``. Raises FrameError."""
    return b"\x00" + cobs_encode(encode_frame_body(m)) + b"\x00"


class FrameFault(enum.Enum):
    """Why a delimited chunk was not a message."""

    COBS = "cobs"
    LENGTH = "length"
    CRC = "crc"
    VERSION = "version"
    TYPE = "type"
    RANGE = "range"


def _build(mtype: MessageType, seq: int, v: tuple) -> Message:
    if mtype == MessageType.BODY_COMMAND:
        return BodyCommand(seq, v[0], v[1], Gait(v[2]))
    if mtype == MessageType.HEARTBEAT:
        return Heartbeat(seq, v[0])
    if mtype == MessageType.STATUS:
        return Status(seq, StatusFlags(v[0]), v[1], v[2], v[3], v[4], v[5])
    if mtype == MessageType.TELEMETRY:
        return Telemetry(seq, v[0], v[1], v[2], v[3])
    return EStop(seq, EStopReason(v[0]))


def decode_frame_body(body: bytes) -> Message | FrameFault:
    """Decode a frame after COBS decoding; never raises."""
    if len(body) < _HEADER.size + _CRC.size:
        return FrameFault.LENGTH
    (crc,) = _CRC.unpack_from(body, len(body) - 2)
    if crc16_xmodem(body[:-2]) != crc:
        return FrameFault.CRC
    version, type_byte, seq = _HEADER.unpack_from(body)
    if version != PROTOCOL_VERSION:
        return FrameFault.VERSION
    if type_byte not in MessageType._value2member_map_:
        return FrameFault.TYPE
    mtype = MessageType(type_byte)
    layout = _PAYLOADS[mtype]
    if len(body) != _HEADER.size + layout.size + _CRC.size:
        return FrameFault.LENGTH
    values = layout.unpack_from(body, _HEADER.size)
    if mtype == MessageType.BODY_COMMAND and values[2] not in Gait._value2member_map_:
        return FrameFault.RANGE
    if mtype == MessageType.STATUS and values[0] & ~_STATUS_KNOWN:
        return FrameFault.RANGE
    if mtype == MessageType.ESTOP and values[0] not in EStopReason._value2member_map_:
        return FrameFault.RANGE
    msg = _build(mtype, seq, values)
    try:
        _validate(msg)
    except FrameError:
        return FrameFault.RANGE
    return msg


def decode_chunk(chunk: bytes) -> Message | FrameFault:
    """Decode one COBS chunk (the bytes between two zero delimiters); never raises."""
    if len(chunk) > MAX_ENCODED_LEN:
        return FrameFault.LENGTH
    body = cobs_decode(chunk)
    if body is None:
        return FrameFault.COBS
    return decode_frame_body(body)


class ControlStreamDecoder:
    """Zero-delimited COBS chunks in, messages out; resynchronises at every 0x00.

    Every non-empty chunk ends as exactly one message or one counted fault (``faults``, by
    :class:`FrameFault`); a chunk growing past :data:`MAX_ENCODED_LEN` is discarded up to the
    next zero and counted once as a length fault. ``frames_ok`` counts messages. Nothing
    raises out of :meth:`feed`.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False
        self.frames_ok = 0
        self.faults: dict[FrameFault, int] = dict.fromkeys(FrameFault, 0)

    @property
    def rejected(self) -> int:
        """Chunks rejected, all reasons together."""
        return sum(self.faults.values())

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the next delimiter."""
        return len(self._buf)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Message]:
        """Add bytes; return the messages whose closing delimiter they contained."""
        data = bytes(chunk)
        out: list[Message] = []
        start = 0
        while True:
            i = data.find(0, start)
            if i < 0:
                self._append(data[start:])
                return out
            self._append(data[start:i])
            if self._overflow:
                self.faults[FrameFault.LENGTH] += 1
            elif self._buf:
                res = decode_chunk(bytes(self._buf))
                if isinstance(res, FrameFault):
                    self.faults[res] += 1
                else:
                    self.frames_ok += 1
                    out.append(res)
            self._buf.clear()
            self._overflow = False
            start = i + 1

    def _append(self, part: bytes) -> None:
        if self._overflow:
            return
        self._buf += part
        if len(self._buf) > MAX_ENCODED_LEN:
            self._buf.clear()
            self._overflow = True
