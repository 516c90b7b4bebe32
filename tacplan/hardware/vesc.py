"""The VESC UART protocol: framing, command encoders, reply decoders and a streaming parser.

Written from the vedderb/bldc firmware (``comm/packet.c``, ``comm/commands.c``), not from the
PyPI ``pyvesc`` (which decodes modern GET_VALUES replies wrongly). Pure: no I/O.

**Framing** (``packet.c``)::

    short:  0x02 | len (u8, 1..255)        | payload | crc_hi | crc_lo | 0x03
    long:   0x03 | len_hi | len_lo (255..512) | payload | crc_hi | crc_lo | 0x03

The CRC is CRC-16/XMODEM over the payload only, big-endian on the wire. Senders use the short
form up to 255 bytes and the long form above; the firmware's receiver accepts a long frame of
255 bytes too, and so does :class:`VescFrameParser`. On any bad frame the receiver drops ONE
byte and tries again from the next one, exactly as ``packet_process_byte`` does.

**Commands** (payload byte 0 is the command id; all fields big-endian)::

    SET_DUTY (5)          i32 duty x 1e5
    SET_CURRENT (6)       i32 current in mA
    SET_CURRENT_BRAKE (7) i32 current in mA
    SET_RPM (8)           i32 electrical RPM (mechanical RPM x pole pairs)
    SET_POS (9)           i32 position in degrees x 1e6
    SET_HANDBRAKE (10)    i32 current in mA (the firmware reads float32 with scale 1e3)
    ALIVE (30)            no field; resets the app timeout like the SET_* commands
    GET_VALUES (4)        no field
    GET_VALUES_SELECTIVE (50)  u32 field mask
    FW_VERSION (0)        no field; the reply is described below
    MOTOR_ESTOP (159)     u16 hold time in ms (firmware >= 6.06; kept <= 32767 so that a
                          signed or an unsigned reading gives the same value) [unverified
                          against the bldc source: three independent re-implementations agree]

**GET_VALUES reply** (74-byte payload, offsets counted from the command id at 0) and the
**GET_VALUES_SELECTIVE** reply (``id | u32 mask | the fields whose bit is set, in bit order``)
share one field table, the firmware's order in ``commands.c`` (verified against vedderb/bldc)::

    bit  field                scaling on the wire            here
    0    temp_fet             i16 / 10                       temp_fet_c
    1    temp_motor           i16 / 10                       temp_motor_c
    2    avg_motor_current    i32 / 100                      current_motor_a
    3    avg_input_current    i32 / 100                      current_in_a
    4    avg_id               i32 / 100                      id_a
    5    avg_iq               i32 / 100                      iq_a
    6    duty_now             i16 / 1000                     duty (fraction)
    7    rpm                  i32                            erpm (electrical RPM)
    8    v_in                 i16 / 10                       v_in_v
    9    amp_hours            i32 / 1e4                      amp_hours_ah
    10   amp_hours_charged    i32 / 1e4                      amp_hours_charged_ah
    11   watt_hours           i32 / 1e4                      watt_hours_wh
    12   watt_hours_charged   i32 / 1e4                      watt_hours_charged_wh
    13   tachometer           i32                            tachometer (counts)
    14   tachometer_abs       i32                            tachometer_abs (counts)
    15   fault                u8                             fault_code
    16   pid_pos              i32 / 1e6 (degrees)            pid_pos_rad (radians)
    17   controller_id        u8                             controller_id
    18   temp_mos1..3         3 x i16 / 10 (ONE bit, 3 values) temp_mos1_c..temp_mos3_c
    19   avg_vd               i32 / 1e3                      vd_v
    20   avg_vq               i32 / 1e3                      vq_v
    21   status               u8 (bit0 app timeout active,   status
                              bit1 kill switch active)

**FW_VERSION reply** (``COMM_FW_VERSION`` in ``comm/commands.c``, verified against
vedderb/bldc; older firmware stops early, so every field after ``hw_name`` is optional, read
in this order while bytes remain, as VESC Tool does)::

    0    u8      id (0)
    1    u8      FW_VERSION_MAJOR
    2    u8      FW_VERSION_MINOR            (printed with two digits: 6.05)
    3    string  HW_NAME, NUL-terminated     (e.g. "60_MK6")
    ..   12 B    UUID (STM32 unique id; +1 on the last byte for a second motor)
    ..   u8      pairing_done
    ..   u8      FW_TEST_VERSION_NUMBER      (0 = release, n = beta n)
    ..   u8      HW_TYPE                     (0 VESC, 1 VESC_BMS, 2 CUSTOM_MODULE)
    ..   u8      custom config count
    ..   u8      has phase filters
    ..   u8      QML HW  (0 none, 1 yes, 2 fullscreen)
    ..   u8      QML app (0 none, 1 yes, 2 fullscreen; or the code flags)
    ..   u8      NRF flags (bit0 name, bit1 pin supported)
    ..   string  FW_NAME, NUL-terminated     (may be empty)

Decoded values outside :class:`VescLimits` are rejected (a :class:`VescRejection`, counted by
:class:`VescReplyDecoder`), never passed on.

Raises :class:`tacplan.errors.FrameError` from the encoders when a field does not fit its
encoding; the decoders and the parser never raise.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

from tacplan.errors import FrameError
from tacplan.hardware.crc import crc16_xmodem

MAX_PAYLOAD_LEN = 512
"""Largest payload the firmware accepts (``PACKET_MAX_PL_LEN``)."""

_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1


class CommPacketId(enum.IntEnum):
    """The VESC command ids tacplan speaks (``COMM_PACKET_ID`` in the firmware)."""

    FW_VERSION = 0
    GET_VALUES = 4
    SET_DUTY = 5
    SET_CURRENT = 6
    SET_CURRENT_BRAKE = 7
    SET_RPM = 8
    SET_POS = 9
    SET_HANDBRAKE = 10
    ALIVE = 30
    GET_VALUES_SELECTIVE = 50
    MOTOR_ESTOP = 159


FAULT_NAMES: tuple[str, ...] = (
    "NONE",
    "OVER_VOLTAGE",
    "UNDER_VOLTAGE",
    "DRV",
    "ABS_OVER_CURRENT",
    "OVER_TEMP_FET",
    "OVER_TEMP_MOTOR",
    "GATE_DRIVER_OVER_VOLTAGE",
    "GATE_DRIVER_UNDER_VOLTAGE",
    "MCU_UNDER_VOLTAGE",
    "BOOTING_FROM_WATCHDOG_RESET",
    "ENCODER_SPI",
    "ENCODER_SINCOS_BELOW_MIN_AMPLITUDE",
    "ENCODER_SINCOS_ABOVE_MAX_AMPLITUDE",
    "FLASH_CORRUPTION",
    "HIGH_OFFSET_CURRENT_SENSOR_1",
    "HIGH_OFFSET_CURRENT_SENSOR_2",
    "HIGH_OFFSET_CURRENT_SENSOR_3",
    "UNBALANCED_CURRENTS",
    "BRK",
    "RESOLVER_LOT",
    "RESOLVER_DOS",
    "RESOLVER_LOS",
)
"""``mc_fault_code`` names by value (0..22, stable across firmware versions)."""


def fault_name(code: int) -> str:
    """The firmware's name of a fault code, or ``FAULT_<n>`` for a code newer than this table."""
    return FAULT_NAMES[code] if 0 <= code < len(FAULT_NAMES) else f"FAULT_{code}"


# ---------------------------------------------------------------------------------------------
# Framing


def pack_frame(payload: bytes) -> bytes:
    """Wrap a payload in a VESC frame (short form up to 255 bytes, long form up to 512).

    Raises :class:`FrameError` when the payload is empty or longer than 512 bytes.
    """
    n = len(payload)
    if n < 1 or n > MAX_PAYLOAD_LEN:
        raise FrameError(f"VESC payload length {n} is outside 1..{MAX_PAYLOAD_LEN}")
    crc = crc16_xmodem(payload)
    head = bytes((2, n)) if n <= 255 else bytes((3, n >> 8, n & 0xFF))
    return head + bytes(payload) + bytes((crc >> 8, crc & 0xFF, 3))


def _number(name: str, value: object) -> float:
    """``value`` as a finite float, or FrameError naming the field."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FrameError(f"VESC field {name}={value!r} is not a number")
    if not math.isfinite(value):
        raise FrameError(f"VESC field {name}={value!r} is not finite")
    return float(value)


def _i32(name: str, value: float, scale: float) -> int:
    """``round(value * scale)`` as an int32, or FrameError naming the field."""
    scaled = round(_number(name, value) * scale)
    if not _INT32_MIN <= scaled <= _INT32_MAX:
        raise FrameError(f"VESC field {name}={value!r} does not fit an int32 at scale {scale:g}")
    return scaled


def _command(cid: CommPacketId, fmt: str = "", *values: int) -> bytes:
    return pack_frame(bytes((cid,)) + struct.pack(">" + fmt, *values))


def encode_set_duty(duty: float) -> bytes:
    """SET_DUTY frame; ``duty`` is the fraction in [-1, 1] (sent as int32 x 1e5)."""
    if not -1.0 <= _number("duty", duty) <= 1.0:
        raise FrameError(f"VESC field duty={duty!r} is outside [-1, 1]")
    return _command(CommPacketId.SET_DUTY, "i", _i32("duty", duty, 1e5))


def encode_set_current(current_a: float) -> bytes:
    """SET_CURRENT frame; motor current in amperes (sent as int32 mA)."""
    return _command(CommPacketId.SET_CURRENT, "i", _i32("current_a", current_a, 1e3))


def encode_set_current_brake(current_a: float) -> bytes:
    """SET_CURRENT_BRAKE frame; braking current in amperes (sent as int32 mA)."""
    return _command(CommPacketId.SET_CURRENT_BRAKE, "i", _i32("current_a", current_a, 1e3))


def encode_set_rpm(erpm: float) -> bytes:
    """SET_RPM frame; electrical RPM (mechanical RPM x pole pairs), rounded to an int32."""
    return _command(CommPacketId.SET_RPM, "i", _i32("erpm", erpm, 1.0))


def encode_set_pos(pos_rad: float) -> bytes:
    """SET_POS frame; position in radians (sent as int32 degrees x 1e6, so |pos| <= 2147 deg)."""
    return _command(CommPacketId.SET_POS, "i", _i32("pos_rad", pos_rad, 1e6 * _DEG_PER_RAD))


def encode_set_handbrake(current_a: float) -> bytes:
    """SET_HANDBRAKE frame; holding current in amperes (sent as int32 mA)."""
    return _command(CommPacketId.SET_HANDBRAKE, "i", _i32("current_a", current_a, 1e3))


def encode_alive() -> bytes:
    """COMM_ALIVE frame: resets the VESC app timeout without commanding anything."""
    return _command(CommPacketId.ALIVE)


def encode_get_values() -> bytes:
    """GET_VALUES request frame (the reply is the full 74-byte payload)."""
    return _command(CommPacketId.GET_VALUES)


def encode_get_values_selective(mask: int) -> bytes:
    """GET_VALUES_SELECTIVE request frame for the fields whose bits are set in ``mask``.

    Raises :class:`FrameError` for a mask with no known field or with a bit above 21 (the
    reply to an unknown bit could not be decoded).
    """
    if isinstance(mask, bool) or not isinstance(mask, int):
        raise FrameError(f"VESC field mask={mask!r} is not an int")
    if mask <= 0 or mask & ~ALL_FIELDS_MASK:
        raise FrameError(
            f"VESC field mask=0x{mask:x} must select fields within 0x{ALL_FIELDS_MASK:x}"
        )
    return _command(CommPacketId.GET_VALUES_SELECTIVE, "I", mask)


def encode_motor_estop(hold_s: float = 5.0) -> bytes:
    """MOTOR_ESTOP frame: the VESC releases the motor and ignores input for ``hold_s`` seconds.

    Sent as u16 milliseconds; ``hold_s`` must round to 1..32767 ms.
    """
    if not 1 <= round(_number("hold_s", hold_s) * 1e3) <= 32767:
        raise FrameError(f"VESC field hold_s={hold_s!r} is outside 0.001..32.767 s")
    return _command(CommPacketId.MOTOR_ESTOP, "H", round(hold_s * 1e3))


# ---------------------------------------------------------------------------------------------
# Telemetry values


@dataclass(frozen=True, slots=True)
class _Field:
    bit: int
    names: tuple[str, ...]
    fmt: str  # one struct code per name
    scale: float  # wire = value * scale (0 marks an integer passed through)


_DEG_PER_RAD = 180.0 / math.pi

_FIELDS: tuple[_Field, ...] = (
    _Field(0, ("temp_fet_c",), "h", 10.0),
    _Field(1, ("temp_motor_c",), "h", 10.0),
    _Field(2, ("current_motor_a",), "i", 100.0),
    _Field(3, ("current_in_a",), "i", 100.0),
    _Field(4, ("id_a",), "i", 100.0),
    _Field(5, ("iq_a",), "i", 100.0),
    _Field(6, ("duty",), "h", 1000.0),
    _Field(7, ("erpm",), "i", 1.0),
    _Field(8, ("v_in_v",), "h", 10.0),
    _Field(9, ("amp_hours_ah",), "i", 1e4),
    _Field(10, ("amp_hours_charged_ah",), "i", 1e4),
    _Field(11, ("watt_hours_wh",), "i", 1e4),
    _Field(12, ("watt_hours_charged_wh",), "i", 1e4),
    _Field(13, ("tachometer",), "i", 0.0),
    _Field(14, ("tachometer_abs",), "i", 0.0),
    _Field(15, ("fault_code",), "B", 0.0),
    _Field(16, ("pid_pos_rad",), "i", 1e6 * _DEG_PER_RAD),
    _Field(17, ("controller_id",), "B", 0.0),
    _Field(18, ("temp_mos1_c", "temp_mos2_c", "temp_mos3_c"), "hhh", 10.0),
    _Field(19, ("vd_v",), "i", 1e3),
    _Field(20, ("vq_v",), "i", 1e3),
    _Field(21, ("status",), "B", 0.0),
)

ALL_FIELDS_MASK = (1 << len(_FIELDS)) - 1
"""Mask with every field bit this codec knows (0x3FFFFF: bits 0..21)."""

GET_VALUES_PAYLOAD_LEN = 74
"""Length of the full GET_VALUES reply payload, command id included."""

STATUS_TIMEOUT_ACTIVE = 0x01
"""``status`` bit: the app timeout has expired (no SET_*/ALIVE within the timeout)."""

STATUS_KILL_SWITCH_ACTIVE = 0x02
"""``status`` bit: the kill-switch input is active."""


@dataclass(frozen=True, slots=True)
class VescValues:
    """Telemetry from a GET_VALUES or GET_VALUES_SELECTIVE reply, in SI units.

    Temperatures in degrees Celsius, currents in amperes, voltages in volts, ``duty`` as a
    fraction, ``erpm`` in electrical RPM, charge in ampere-hours, energy in watt-hours,
    tachometer in the firmware's counts (6 per electrical revolution), ``pid_pos_rad`` the
    position controller's angle in radians. A field a selective reply did not carry is None;
    ``mask`` says which were carried (0x3FFFFF for a full reply).
    """

    mask: int
    temp_fet_c: float | None = None
    temp_motor_c: float | None = None
    current_motor_a: float | None = None
    current_in_a: float | None = None
    id_a: float | None = None
    iq_a: float | None = None
    duty: float | None = None
    erpm: float | None = None
    v_in_v: float | None = None
    amp_hours_ah: float | None = None
    amp_hours_charged_ah: float | None = None
    watt_hours_wh: float | None = None
    watt_hours_charged_wh: float | None = None
    tachometer: int | None = None
    tachometer_abs: int | None = None
    fault_code: int | None = None
    pid_pos_rad: float | None = None
    controller_id: int | None = None
    temp_mos1_c: float | None = None
    temp_mos2_c: float | None = None
    temp_mos3_c: float | None = None
    vd_v: float | None = None
    vq_v: float | None = None
    status: int | None = None

    @property
    def fault_name(self) -> str | None:
        """The fault's firmware name (``"NONE"`` when healthy), None when not carried."""
        return None if self.fault_code is None else fault_name(self.fault_code)

    @property
    def timeout_active(self) -> bool | None:
        """True when the VESC's app timeout has expired (status bit 0); None if not carried."""
        return None if self.status is None else bool(self.status & STATUS_TIMEOUT_ACTIVE)

    @property
    def kill_switch_active(self) -> bool | None:
        """True when the kill-switch input is active (status bit 1); None if not carried."""
        return None if self.status is None else bool(self.status & STATUS_KILL_SWITCH_ACTIVE)


@dataclass(frozen=True, slots=True)
class VescLimits:
    """Physically plausible ranges; a decoded value outside them rejects the whole reply.

    The defaults are generous bounds for a mini VESC on an 11.1 V pack [unverified]: they
    catch garbage (a corrupted-but-CRC-valid reply, a firmware bug), not operating limits,
    which the driver enforces itself. ``temp_min_c`` is -273.2 because an absent NTC reads
    as absolute zero on some hardware.
    """

    temp_min_c: float = -273.2
    temp_max_c: float = 250.0
    current_max_a: float = 400.0
    duty_max: float = 1.0
    erpm_max: float = 500_000.0
    v_in_max_v: float = 120.0
    dq_voltage_max_v: float = 120.0
    charge_max_ah: float = 1e5
    energy_max_wh: float = 1e7


def _limit_checks(lim: VescLimits) -> dict[str, tuple[float, float]]:
    t = (lim.temp_min_c, lim.temp_max_c)
    i = (-lim.current_max_a, lim.current_max_a)
    v = (-lim.dq_voltage_max_v, lim.dq_voltage_max_v)
    return {
        "temp_fet_c": t,
        "temp_motor_c": t,
        "temp_mos1_c": t,
        "temp_mos2_c": t,
        "temp_mos3_c": t,
        "current_motor_a": i,
        "current_in_a": i,
        "id_a": i,
        "iq_a": i,
        "duty": (-lim.duty_max, lim.duty_max),
        "erpm": (-lim.erpm_max, lim.erpm_max),
        "v_in_v": (0.0, lim.v_in_max_v),
        "amp_hours_ah": (0.0, lim.charge_max_ah),
        "amp_hours_charged_ah": (0.0, lim.charge_max_ah),
        "watt_hours_wh": (0.0, lim.energy_max_wh),
        "watt_hours_charged_wh": (0.0, lim.energy_max_wh),
        "vd_v": v,
        "vq_v": v,
    }


_DEFAULT_LIMITS = VescLimits()
_LIMITS_CACHE: dict[VescLimits, dict[str, tuple[float, float]]] = {}


@dataclass(frozen=True, slots=True)
class VescRejection:
    """Why a payload was not accepted: ``reason`` is a counter key, ``detail`` for the log."""

    reason: str  # "length" | "range" | "unknown"
    detail: str


@dataclass(frozen=True, slots=True)
class VescCommand:
    """A command decoded from a payload (the simulated VESC's side of the link).

    ``value`` in SI: duty fraction, current in A, erpm, position in rad, mask (int) for
    GET_VALUES_SELECTIVE, hold time in s for MOTOR_ESTOP; None for commands without a field.
    """

    command: CommPacketId
    value: float | int | None = None


class _Layout:
    """The struct and field names of a reply for one mask (built once per mask, cached)."""

    __slots__ = ("names", "scales", "struct")

    def __init__(self, mask: int, header: str) -> None:
        fmt = ">" + header
        names: list[str] = []
        scales: list[float] = []
        for f in _FIELDS:
            if mask & (1 << f.bit):
                fmt += f.fmt
                names.extend(f.names)
                scales.extend([f.scale] * len(f.names))
        self.struct = struct.Struct(fmt)
        self.names = tuple(names)
        self.scales = tuple(scales)


_LAYOUTS: dict[tuple[int, bool], _Layout] = {}


def _layout(mask: int, selective: bool) -> _Layout:
    key = (mask, selective)
    lay = _LAYOUTS.get(key)
    if lay is None:
        lay = _Layout(mask, "BI" if selective else "B")
        _LAYOUTS[key] = lay
    return lay


def decode_values(payload: bytes, limits: VescLimits | None = None) -> VescValues | VescRejection:
    """Decode a GET_VALUES or GET_VALUES_SELECTIVE reply payload (command id included).

    Returns :class:`VescValues`, or a :class:`VescRejection` for an unknown command id, a
    length that does not match the (mask's) layout, a mask with unknown bits, or a value
    outside ``limits``. Never raises.
    """
    lim = limits if limits is not None else _DEFAULT_LIMITS
    n = len(payload)
    if n == 0:
        return VescRejection("length", "empty payload")
    cid = payload[0]
    if cid == CommPacketId.GET_VALUES:
        mask, lay = ALL_FIELDS_MASK, _layout(ALL_FIELDS_MASK, False)
    elif cid == CommPacketId.GET_VALUES_SELECTIVE:
        if n < 5:
            return VescRejection("length", f"selective reply of {n} bytes has no mask")
        mask = int.from_bytes(payload[1:5], "big")
        if mask & ~ALL_FIELDS_MASK:
            return VescRejection("unknown", f"selective mask 0x{mask:08x} has unknown bits")
        lay = _layout(mask, True)
    else:
        return VescRejection("unknown", f"command id {cid} is not a values reply")
    if n != lay.struct.size:
        return VescRejection(
            "length", f"reply of {n} bytes, mask 0x{mask:x} needs {lay.struct.size}"
        )
    raw = lay.struct.unpack(payload)[2 if cid == CommPacketId.GET_VALUES_SELECTIVE else 1 :]
    kw: dict[str, float | int] = {}
    for name, scale, r in zip(lay.names, lay.scales, raw, strict=True):
        kw[name] = r / scale if scale else r
    checks = _LIMITS_CACHE.get(lim)
    if checks is None:
        checks = _limit_checks(lim)
        _LIMITS_CACHE[lim] = checks
    for name, v in kw.items():
        rng = checks.get(name)
        if rng is not None and not rng[0] <= v <= rng[1]:
            return VescRejection("range", f"{name}={v!r} is outside [{rng[0]}, {rng[1]}]")
    return VescValues(mask=mask, **kw)


def encode_values_payload(values: VescValues, selective: bool = False) -> bytes:
    """Encode telemetry as the firmware would reply (the simulated VESC's side).

    A full GET_VALUES reply (``selective=False``) needs every field; a selective reply carries
    ``values.mask`` and the fields it selects. Raises :class:`FrameError` when a needed field
    is None, out of its encoding's range, or the mask has unknown bits.
    """
    mask = values.mask if selective else ALL_FIELDS_MASK
    if mask <= 0 or mask & ~ALL_FIELDS_MASK:
        raise FrameError(f"VESC field mask=0x{mask:x} must select fields within 0x3fffff")
    lay = _layout(mask, selective)
    out: list[int] = []
    codes = lay.struct.format[(3 if selective else 2) :]
    for name, scale, code in zip(lay.names, lay.scales, codes, strict=True):
        v = getattr(values, name)
        if v is None:
            raise FrameError(f"VESC field {name} is needed by mask 0x{mask:x} but is None")
        w = _i32(name, v, scale) if scale else v
        lo, hi = {"h": (-(2**15), 2**15 - 1), "B": (0, 255)}.get(code, (_INT32_MIN, _INT32_MAX))
        if not isinstance(w, int) or isinstance(w, bool) or not lo <= w <= hi:
            raise FrameError(f"VESC field {name}={v!r} does not fit its encoding '{code}'")
        out.append(w)
    head = (CommPacketId.GET_VALUES_SELECTIVE, mask) if selective else (CommPacketId.GET_VALUES,)
    return lay.struct.pack(*head, *out)


class VescReplyDecoder:
    """Decodes reply payloads and counts what it accepted and why it rejected the rest.

    Counters (read-only): ``ok``, ``rejected_length``, ``rejected_range``, ``rejected_unknown``.
    """

    def __init__(self, limits: VescLimits | None = None) -> None:
        self.limits = limits if limits is not None else _DEFAULT_LIMITS
        self.ok = 0
        self.rejected_length = 0
        self.rejected_range = 0
        self.rejected_unknown = 0

    def decode(self, payload: bytes) -> VescValues | VescRejection:
        """:func:`decode_values` with counting; never raises."""
        res = decode_values(payload, self.limits)
        if isinstance(res, VescValues):
            self.ok += 1
        elif res.reason == "length":
            self.rejected_length += 1
        elif res.reason == "range":
            self.rejected_range += 1
        else:
            self.rejected_unknown += 1
        return res

    @property
    def rejected(self) -> int:
        """All rejections together."""
        return self.rejected_length + self.rejected_range + self.rejected_unknown


_CMD_SCALED: dict[int, tuple[str, float]] = {
    CommPacketId.SET_DUTY: ("i", 1e5),
    CommPacketId.SET_CURRENT: ("i", 1e3),
    CommPacketId.SET_CURRENT_BRAKE: ("i", 1e3),
    CommPacketId.SET_RPM: ("i", 1.0),
    CommPacketId.SET_POS: ("i", 1e6 * _DEG_PER_RAD),
    CommPacketId.SET_HANDBRAKE: ("i", 1e3),
    CommPacketId.GET_VALUES_SELECTIVE: ("I", 0.0),
    CommPacketId.MOTOR_ESTOP: ("H", 1e3),
}


def decode_command(payload: bytes) -> VescCommand | VescRejection:
    """Decode a command payload (as the VESC would); never raises.

    Rejects unknown ids, wrong lengths, and SET_DUTY beyond [-1, 1].
    """
    if not payload:
        return VescRejection("length", "empty payload")
    cid = payload[0]
    try:
        command = CommPacketId(cid)
    except ValueError:
        return VescRejection("unknown", f"command id {cid} is not one this codec speaks")
    spec = _CMD_SCALED.get(command)
    if spec is None:
        if len(payload) != 1:
            return VescRejection("length", f"{command.name} has {len(payload) - 1} extra bytes")
        return VescCommand(command)
    fmt, scale = spec
    need = 1 + struct.calcsize(">" + fmt)
    if len(payload) != need:
        return VescRejection("length", f"{command.name} payload {len(payload)} bytes != {need}")
    (raw,) = struct.unpack_from(">" + fmt, payload, 1)
    value: float | int = raw / scale if scale else raw
    if command == CommPacketId.SET_DUTY and not -1.0 <= value <= 1.0:
        return VescRejection("range", f"duty={value!r} is outside [-1, 1]")
    return VescCommand(command, value)


# ---------------------------------------------------------------------------------------------
# Firmware version


class HwType(enum.IntEnum):
    """``HW_TYPE`` in a FW_VERSION reply."""

    VESC = 0
    VESC_BMS = 1
    CUSTOM_MODULE = 2


UUID_LEN = 12
"""Bytes of the controller's unique id in a FW_VERSION reply."""


def encode_fw_version_request() -> bytes:
    """COMM_FW_VERSION request frame (``02 01 00 00 00 03``: the CRC of ``00`` is 0)."""
    return _command(CommPacketId.FW_VERSION)


@dataclass(frozen=True, slots=True)
class VescFirmware:
    """A decoded FW_VERSION reply (see the module docstring for the layout).

    ``uuid`` is the 12-byte unique id; the fields after ``hw_name`` are None when the
    firmware's reply stopped before them (older firmware sends fewer).
    """

    major: int
    minor: int
    hw_name: str
    uuid: bytes | None = None
    pairing_done: bool | None = None
    test_version: int | None = None
    hw_type: int | None = None
    custom_config_count: int | None = None
    has_phase_filters: bool | None = None
    qml_hw: int | None = None
    qml_app: int | None = None
    nrf_flags: int | None = None
    fw_name: str | None = None

    @property
    def version(self) -> str:
        """``major.minor`` as VESC Tool prints it (two-digit minor), ``-betaN`` for a test
        build: ``"6.05"``, ``"6.06-beta3"``."""
        beta = f"-beta{self.test_version}" if self.test_version else ""
        return f"{self.major}.{self.minor:02d}{beta}"

    @property
    def hw_type_name(self) -> str | None:
        """``HW_TYPE`` by name (``"VESC"``), ``HW_TYPE_<n>`` for an unknown value."""
        if self.hw_type is None:
            return None
        return HwType(self.hw_type).name if self.hw_type in HwType._value2member_map_ \
            else f"HW_TYPE_{self.hw_type}"

    @property
    def has_motor_estop(self) -> bool:
        """True when the firmware has COMM_MOTOR_ESTOP (6.06 and later)."""
        return (self.major, self.minor) >= (6, 6)

    def describe(self) -> str:
        """One line: version, hardware, firmware name, UUID in hex."""
        parts = [self.version, self.hw_name or "?"]
        if self.fw_name:
            parts.append(self.fw_name)
        if self.uuid is not None:
            parts.append(f"uuid {self.uuid.hex()}")
        return " ".join(parts)


_FW_TAIL: tuple[tuple[str, type], ...] = (
    ("pairing_done", bool),
    ("test_version", int),
    ("hw_type", int),
    ("custom_config_count", int),
    ("has_phase_filters", bool),
    ("qml_hw", int),
    ("qml_app", int),
    ("nrf_flags", int),
)


def _cstring(data: bytes, at: int) -> tuple[str, int] | None:
    """The NUL-terminated ASCII string at ``at`` and the index after its NUL; None when the
    NUL is missing or the bytes are not printable ASCII."""
    end = data.find(0, at)
    if end < 0:
        return None
    raw = data[at:end]
    if any(b < 0x20 or b > 0x7E for b in raw):
        return None
    return raw.decode("ascii"), end + 1


def decode_fw_version(payload: bytes) -> VescFirmware | VescRejection:
    """Decode a FW_VERSION reply payload (command id included); never raises.

    Rejects another command id, a reply shorter than id + major + minor, a hardware or
    firmware name without its NUL or with non-printable bytes, and a UUID cut short.
    """
    data = bytes(payload)
    if len(data) < 3:
        return VescRejection("length", f"FW_VERSION reply of {len(data)} bytes")
    if data[0] != CommPacketId.FW_VERSION:
        return VescRejection("unknown", f"command id {data[0]} is not a FW_VERSION reply")
    hw = _cstring(data, 3)
    if hw is None:
        return VescRejection("length", "FW_VERSION hardware name has no NUL or is not ASCII")
    hw_name, i = hw
    kw: dict[str, object] = {}
    rest = len(data) - i
    if rest:
        if rest < UUID_LEN:
            return VescRejection("length", f"FW_VERSION UUID cut short at {rest} bytes")
        kw["uuid"] = data[i : i + UUID_LEN]
        i += UUID_LEN
    for name, kind in _FW_TAIL:
        if i >= len(data):
            break
        kw[name] = bool(data[i]) if kind is bool else data[i]
        i += 1
    if i < len(data):
        fw = _cstring(data, i)
        if fw is None:
            return VescRejection("length", "FW_VERSION firmware name has no NUL or is not ASCII")
        kw["fw_name"] = fw[0]
    return VescFirmware(data[1], data[2], hw_name, **kw)  # type: ignore[arg-type]


def encode_fw_version_payload(fw: VescFirmware) -> bytes:
    """The FW_VERSION reply payload the firmware would send (the simulated VESC's side).

    Fields are written in order up to the first one that is None, like an older firmware
    that stops early. Raises :class:`FrameError` for a version byte, flag or name that does
    not fit (names: printable ASCII, no NUL).
    """
    for name in ("major", "minor"):
        v = getattr(fw, name)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255:
            raise FrameError(f"VESC field {name}={v!r} is outside 0..255")
    out = bytearray((CommPacketId.FW_VERSION, fw.major, fw.minor))
    out += _encode_cstring("hw_name", fw.hw_name)
    if fw.uuid is None:
        return bytes(out)
    if len(fw.uuid) != UUID_LEN:
        raise FrameError(f"VESC field uuid={fw.uuid!r} is not {UUID_LEN} bytes")
    out += fw.uuid
    for name, _kind in _FW_TAIL:
        v = getattr(fw, name)
        if v is None:
            return bytes(out)
        if not isinstance(v, int) or not 0 <= int(v) <= 255:
            raise FrameError(f"VESC field {name}={v!r} is outside 0..255")
        out.append(int(v))
    if fw.fw_name is not None:
        out += _encode_cstring("fw_name", fw.fw_name)
    return bytes(out)


def _encode_cstring(name: str, s: str) -> bytes:
    if not isinstance(s, str) or any(not 0x20 <= ord(c) <= 0x7E for c in s):
        raise FrameError(f"VESC field {name}={s!r} is not printable ASCII")
    return s.encode("ascii") + b"\x00"


# ---------------------------------------------------------------------------------------------
# Streaming parser


class VescFrameParser:
    """Reassembles VESC frames from arbitrary byte chunks, resynchronising like the firmware.

    ``feed(chunk)`` returns the payloads of the complete, valid frames in order. A candidate
    frame that fails (zero or oversize length, long form shorter than 255, wrong stop byte,
    CRC mismatch) costs exactly one byte, and parsing resumes at the next byte. Bytes that
    cannot start a frame are dropped too. Invariant, checked by the tests::

        bytes fed == bytes in accepted frames + bytes_dropped + pending

    Counters (read-only): ``frames_ok``, ``crc_errors``, ``length_errors``, ``stop_errors``,
    ``bytes_dropped``, ``bytes_ok``. Nothing raises out of :meth:`feed`.

    A property of the VESC framing (the firmware's parser shares it): the stop byte 0x03 is
    also the long-form start byte, so a frame that lost only its stop byte, followed directly
    by a long frame, is accepted with that frame's start byte as its stop byte, and the long
    frame is lost. The fuzz bench meets this a few times in 100 000 mutated frames.
    """

    def __init__(self, max_payload_len: int = MAX_PAYLOAD_LEN) -> None:
        self.max_payload_len = max_payload_len
        self._buf = bytearray()
        self.frames_ok = 0
        self.crc_errors = 0
        self.length_errors = 0
        self.stop_errors = 0
        self.bytes_dropped = 0
        self.bytes_ok = 0

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a candidate frame."""
        return len(self._buf)

    @property
    def errors(self) -> int:
        """Candidate frames rejected (CRC, length and stop-byte errors together)."""
        return self.crc_errors + self.length_errors + self.stop_errors

    def reset(self) -> None:
        """Forget any partial frame (its bytes count as dropped); counters are kept."""
        self.bytes_dropped += len(self._buf)
        self._buf.clear()

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[bytes]:
        """Add bytes; return the payloads of the frames they completed. Never raises."""
        self._buf += chunk
        return self._drain()

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.bytes_dropped += n

    def _drain(self) -> list[bytes]:
        out: list[bytes] = []
        buf = self._buf
        while buf:
            b0 = buf[0]
            if b0 not in (2, 3):
                i2, i3 = buf.find(2), buf.find(3)
                cands = [i for i in (i2, i3) if i >= 0]
                self._drop(min(cands) if cands else len(buf))
                continue
            start = 2 if b0 == 2 else 3
            if len(buf) < start:
                break
            if b0 == 2:
                n = buf[1]
                bad_len = n < 1
            else:
                n = (buf[1] << 8) | buf[2]
                bad_len = n < 255
            if bad_len or n > self.max_payload_len:
                self.length_errors += 1
                self._drop(1)
                continue
            total = start + n + 3
            if len(buf) < total:
                break
            if buf[total - 1] != 3:
                self.stop_errors += 1
                self._drop(1)
                continue
            payload = bytes(buf[start : start + n])
            if crc16_xmodem(payload) != (buf[start + n] << 8) | buf[start + n + 1]:
                self.crc_errors += 1
                self._drop(1)
                continue
            del buf[:total]
            self.frames_ok += 1
            self.bytes_ok += total
            out.append(payload)
        return out
