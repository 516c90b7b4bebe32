"""Tactile frames from the Arduino Nano 33 BLE: wire format, calibration, loss and clock.

Pure: no I/O. The Nano samples the FSR and the CNT yarn at 83 Hz and sends BLE notifications.

**Sample** (12 bytes, little-endian as the nRF52 stores it)::

    offset  type  field
    0       u16   seq       sample counter, wraps at 65536
    2       u32   t_us      device time of the sample in microseconds, wraps (~71.6 min)
    6       u16   fsr_raw   12-bit ADC reading of the FSR divider (0..4095)
    8       i16   bend_raw  CNT-yarn bend reading in ADC counts (signed, bridge difference)
    10      u8    flags     bit0 FSR saturated, bit1 bend sensor fault, bit2 sampled late;
                            bits 3..7 reserved, zero in format version 1
    11      u8    crc8      CRC-8/SMBUS (poly 0x07, init 0, check 0xF4) over bytes 0..10

**Notification**: one header byte, ``(version << 4) | count``, then ``count`` samples, oldest
first. Format version 1; ``count`` 1..15, so a notification is 13..181 bytes: within the
244-byte payload of a large ATT MTU, and one sample per notification at MTU 23 (20-byte
payload). :func:`max_samples_per_notification` gives the count for a payload size.

A notification with a wrong version, no samples, or a length that is not ``1 + 12 count`` is
rejected whole; within a good one, each sample with a bad CRC, reserved flag bits or an
out-of-range FSR reading is rejected alone. Rejections are counted, never raised.

Calibration (:func:`fsr_to_newtons`, :func:`bend_to_radians`), sequence-gap loss counting
(:class:`SequenceTracker`) and the device-to-host clock (:class:`ClockOffsetEstimator`) are
separate pieces; :class:`TactileStream` composes them into :class:`tacplan.types.TactileSample`.

The Nano also holds the calibration constants (:func:`encode_calibration`, a 20-byte
read/write characteristic) and a device-info characteristic (:class:`DeviceInfo`: format
versions and firmware version); over UDP these are request datagrams (``UDP_*``).
"""

from __future__ import annotations

import collections
import enum
import math
import struct
from dataclasses import dataclass

from tacplan.errors import FrameError
from tacplan.hardware.crc import crc8_smbus
from tacplan.types import TactileSample

FORMAT_VERSION = 1
"""The notification format version this codec speaks."""

SAMPLE_LEN = 12
"""Bytes per sample on the wire."""

MAX_SAMPLES = 15
"""Most samples one notification can carry (the header's 4-bit count)."""

ADC_MAX = 4095
"""Full scale of the Nano's 12-bit ADC."""

FLAG_FSR_SATURATED = 0x01
FLAG_BEND_FAULT = 0x02
FLAG_LATE = 0x04
_FLAGS_KNOWN = FLAG_FSR_SATURATED | FLAG_BEND_FAULT | FLAG_LATE

_SAMPLE = struct.Struct("<HIHhBB")
_BODY = struct.Struct("<HIHhB")


@dataclass(frozen=True, slots=True)
class RawTactileSample:
    """One sample as the Nano sent it: counts and device microseconds, before calibration."""

    seq: int
    t_us: int
    fsr_raw: int
    bend_raw: int
    flags: int = 0


def max_samples_per_notification(att_payload_bytes: int) -> int:
    """How many samples fit a notification payload of this size (20 at MTU 23, 244 max)."""
    return max(0, min(MAX_SAMPLES, (att_payload_bytes - 1) // SAMPLE_LEN))


def _check_int(name: str, v: object, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise FrameError(f"tactile field {name}={v!r} is outside {lo}..{hi}")
    return v


def encode_sample(s: RawTactileSample) -> bytes:
    """The 12 wire bytes of a sample (CRC appended).

    Raises :class:`FrameError` naming the field when one is outside its range (seq u16,
    t_us u32, fsr_raw 0..4095, bend_raw i16, flags with no reserved bit).
    """
    _check_int("seq", s.seq, 0, 0xFFFF)
    _check_int("t_us", s.t_us, 0, 0xFFFFFFFF)
    _check_int("fsr_raw", s.fsr_raw, 0, ADC_MAX)
    _check_int("bend_raw", s.bend_raw, -0x8000, 0x7FFF)
    _check_int("flags", s.flags, 0, 0xFF)
    if s.flags & ~_FLAGS_KNOWN:
        raise FrameError(f"tactile field flags=0x{s.flags:02x} sets reserved bits")
    body = _BODY.pack(s.seq, s.t_us, s.fsr_raw, s.bend_raw, s.flags)
    return body + bytes((crc8_smbus(body),))


def encode_notification(samples: list[RawTactileSample] | tuple[RawTactileSample, ...]) -> bytes:
    """A notification carrying 1..15 samples, oldest first.

    Raises :class:`FrameError` for an empty or oversize batch or a bad sample field.
    """
    n = len(samples)
    if not 1 <= n <= MAX_SAMPLES:
        raise FrameError(f"tactile notification sample count {n} is outside 1..{MAX_SAMPLES}")
    return bytes(((FORMAT_VERSION << 4) | n,)) + b"".join(encode_sample(s) for s in samples)


class SampleError(enum.Enum):
    """Why one sample inside a notification was rejected."""

    CRC = "crc"
    RESERVED_FLAGS = "reserved_flags"
    FSR_RANGE = "fsr_range"


def decode_sample(data: bytes | memoryview) -> RawTactileSample | SampleError:
    """Decode 12 bytes into a raw sample, or say why not. Never raises for 12 bytes."""
    seq, t_us, fsr, bend, flags, crc = _SAMPLE.unpack(data)
    if crc8_smbus(data[:11]) != crc:
        return SampleError.CRC
    if flags & ~_FLAGS_KNOWN:
        return SampleError.RESERVED_FLAGS
    if fsr > ADC_MAX:
        return SampleError.FSR_RANGE
    return RawTactileSample(seq, t_us, fsr, bend, flags)


class NotificationError(enum.Enum):
    """Why a whole notification was rejected."""

    EMPTY = "empty"
    VERSION = "version"
    LENGTH = "length"


@dataclass(frozen=True, slots=True)
class DecodedNotification:
    """The good samples of a notification, and the errors of those that were not."""

    samples: tuple[RawTactileSample, ...]
    sample_errors: tuple[SampleError, ...] = ()


def decode_notification(data: bytes) -> DecodedNotification | NotificationError:
    """Split a notification into samples; never raises.

    Returns :class:`NotificationError` when the notification as a whole is unusable, otherwise
    the decoded samples and, separately, why any of them was rejected.
    """
    if len(data) < 1:
        return NotificationError.EMPTY
    head = data[0]
    if head >> 4 != FORMAT_VERSION:
        return NotificationError.VERSION
    n = head & 0x0F
    if n == 0:
        return NotificationError.EMPTY
    if len(data) != 1 + SAMPLE_LEN * n:
        return NotificationError.LENGTH
    good: list[RawTactileSample] = []
    bad: list[SampleError] = []
    view = memoryview(bytes(data))
    for i in range(n):
        r = decode_sample(view[1 + SAMPLE_LEN * i : 1 + SAMPLE_LEN * (i + 1)])
        if isinstance(r, RawTactileSample):
            good.append(r)
        else:
            bad.append(r)
    return DecodedNotification(tuple(good), tuple(bad))


# ---------------------------------------------------------------------------------------------
# Calibration


@dataclass(frozen=True, slots=True)
class TactileCalibration:
    """Parameters of the FSR and bend calibration curves (see the functions' docstrings).

    Defaults [unverified, calibrate per sensor]: a 10 kOhm divider resistor and
    ``k = 29 400 N/S`` (an Interlink-402-class FSR reads ~3 kOhm at 1 kg and ~300 Ohm at
    10 kg, both giving F/G ~ 2.9e4 N/S), and a bend gain of 1 mrad per count.
    """

    r_fixed_ohm: float = 10_000.0
    k_n_per_s: float = 29_400.0
    force_max_n: float = 98.0
    force_step_n: float = 0.1
    adc_max: int = ADC_MAX
    bend_gain_rad_per_count: float = 1e-3
    bend_offset_counts: float = 0.0


def fsr_to_newtons(fsr_raw: int, cal: TactileCalibration) -> float:
    """Tip force in newtons from the 12-bit FSR reading.

    The FSR sits between the supply and the ADC node, ``r_fixed_ohm`` from the node to ground,
    so ``raw / adc_max = R_fixed / (R_fixed + R_fsr)`` (ratiometric: the supply cancels) and the
    FSR's conductance is::

        G = 1 / R_fsr = raw / (R_fixed (adc_max - raw))        [siemens]

    An FSR's conductance is roughly linear in force, so ``F = k_n_per_s * G``, clipped to
    ``[0, force_max_n]`` (98 N = 10 kg, the sensor's range; a full-scale reading is the
    clip) and quantised to ``force_step_n`` (0.1 N, the sensor's resolution).
    """
    if fsr_raw <= 0:
        return 0.0
    if fsr_raw >= cal.adc_max:
        force = cal.force_max_n
    else:
        g_s = fsr_raw / (cal.r_fixed_ohm * (cal.adc_max - fsr_raw))
        force = min(cal.force_max_n, max(0.0, cal.k_n_per_s * g_s))
    return round(round(force / cal.force_step_n) * cal.force_step_n, 6)


def bend_to_radians(bend_raw: int, cal: TactileCalibration) -> float:
    """Total bend of the arm in radians: ``gain (raw - offset)``, linear in the yarn's reading."""
    return cal.bend_gain_rad_per_count * (bend_raw - cal.bend_offset_counts)


# ---------------------------------------------------------------------------------------------
# The Nano's calibration and device-info characteristics (and their UDP stand-in)

CALIBRATION_VERSION = 1
"""The calibration payload format this codec speaks."""

CALIBRATION_LEN = 20
"""Bytes of a calibration payload: one ATT write even at the default MTU 23."""

DEVICE_INFO_LEN = 4
"""Bytes of the device-info (format version) characteristic."""

_CAL = struct.Struct("<BffffHB")
_INFO = struct.Struct("<BBH")
_F32_MAX = 3.4028234663852886e38


class CalibrationFault(enum.Enum):
    """Why a calibration payload was refused."""

    LENGTH = "length"
    VERSION = "version"
    RANGE = "range"


def _quantum(name: str, v: float, per_unit: int, hi: int) -> int:
    q = round(v * per_unit)
    if not math.isfinite(v) or abs(v * per_unit - q) > 1e-6 or not 1 <= q <= hi:
        raise FrameError(f"calibration field {name}={v!r} is not a multiple of "
                         f"{1 / per_unit:g} in (0, {hi / per_unit:g}]")
    return q


def encode_calibration(cal: TactileCalibration) -> bytes:
    """The 20-byte payload of the Nano's calibration characteristic (little-endian)::

        offset  type  field
        0       u8    version (1)
        1       f32   r_fixed_ohm
        5       f32   k_n_per_s
        9       f32   bend_gain_rad_per_count
        13      f32   bend_offset_counts
        17      u16   force_max_n in 0.1 N      (98 N -> 980)
        19      u8    force_step_n in 0.01 N    (0.1 N -> 10)

    ``adc_max`` is not sent: format 1 means the Nano's 12-bit ADC (4095). Floats are binary32,
    so a value reads back rounded to float32. Raises :class:`FrameError` naming the field
    when a value is not finite, out of its range (the checks of the wiring file), or does
    not fit its fixed-point encoding, or when ``adc_max`` is not 4095.
    """
    if cal.adc_max != ADC_MAX:
        raise FrameError(f"calibration field adc_max={cal.adc_max!r}: format "
                         f"{CALIBRATION_VERSION} is for a 12-bit ADC ({ADC_MAX})")
    for name in ("r_fixed_ohm", "k_n_per_s", "bend_gain_rad_per_count", "bend_offset_counts"):
        v = getattr(cal, name)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or abs(v) > _F32_MAX:
            raise FrameError(f"calibration field {name}={v!r} is not a finite float32")
    for name in ("r_fixed_ohm", "k_n_per_s"):
        if getattr(cal, name) <= 0:
            raise FrameError(f"calibration field {name}={getattr(cal, name)!r} must be > 0")
    if cal.bend_gain_rad_per_count == 0:
        raise FrameError("calibration field bend_gain_rad_per_count=0 must be != 0")
    fmax = _quantum("force_max_n", cal.force_max_n, 10, 0xFFFF)
    step = _quantum("force_step_n", cal.force_step_n, 100, 0xFF)
    return _CAL.pack(CALIBRATION_VERSION, cal.r_fixed_ohm, cal.k_n_per_s,
                     cal.bend_gain_rad_per_count, cal.bend_offset_counts, fmax, step)


def decode_calibration(data: bytes) -> TactileCalibration | CalibrationFault:
    """A calibration payload back into :class:`TactileCalibration`, or why not; never raises.

    Refused as the Nano refuses a write: a length other than 20, another version, a float
    that is not finite, ``r_fixed_ohm`` or ``k_n_per_s`` not > 0, a zero bend gain, a zero
    force limit or step.
    """
    if len(data) != CALIBRATION_LEN:
        return CalibrationFault.LENGTH
    version, r, k, gain, offset, fmax, step = _CAL.unpack(bytes(data))
    if version != CALIBRATION_VERSION:
        return CalibrationFault.VERSION
    if not all(math.isfinite(x) for x in (r, k, gain, offset)):
        return CalibrationFault.RANGE
    if r <= 0 or k <= 0 or gain == 0 or fmax == 0 or step == 0:
        return CalibrationFault.RANGE
    return TactileCalibration(r_fixed_ohm=r, k_n_per_s=k, force_max_n=fmax / 10,
                              force_step_n=step / 100, adc_max=ADC_MAX,
                              bend_gain_rad_per_count=gain, bend_offset_counts=offset)


def calibration_differences(device: TactileCalibration, wanted: TactileCalibration
                            ) -> list[tuple[str, float, float]]:
    """Fields where the device's constants differ from ``wanted`` once both are put through
    the wire encoding (so float32 rounding is not a difference): (name, device, wanted)."""
    out = []
    for name in ("r_fixed_ohm", "k_n_per_s", "force_max_n", "force_step_n", "adc_max",
                 "bend_gain_rad_per_count", "bend_offset_counts"):
        a, b = getattr(device, name), getattr(wanted, name)
        if name in ("r_fixed_ohm", "k_n_per_s", "bend_gain_rad_per_count", "bend_offset_counts"):
            same = struct.pack("<f", a) == struct.pack("<f", b)
        else:
            same = abs(a - b) <= 1e-9
        if not same:
            out.append((name, a, b))
    return out


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """The Nano's device-info characteristic (4 bytes, little-endian)::

        u8 notification format version | u8 calibration format version |
        u16 firmware version (major << 8 | minor)
    """

    format_version: int
    calibration_version: int
    firmware_version: int

    @property
    def firmware(self) -> str:
        """``major.minor``."""
        return f"{self.firmware_version >> 8}.{self.firmware_version & 0xFF}"


def encode_device_info(info: DeviceInfo) -> bytes:
    """The device-info payload; raises :class:`FrameError` for a field that does not fit."""
    for name, hi in (("format_version", 0xFF), ("calibration_version", 0xFF),
                     ("firmware_version", 0xFFFF)):
        _check_int(name, getattr(info, name), 0, hi)
    return _INFO.pack(info.format_version, info.calibration_version, info.firmware_version)


def decode_device_info(data: bytes) -> DeviceInfo | None:
    """The device-info payload back; None for a wrong length. Never raises."""
    if len(data) != DEVICE_INFO_LEN:
        return None
    return DeviceInfo(*_INFO.unpack(bytes(data)))


# Over UDP (the SIL endpoint, or a BLE-to-UDP bridge) the GATT reads and writes become
# request datagrams to the Nano's UDP port, each answered by one reply datagram to its sender.
# A reply's first byte has bit 7 set, so it is never a notification (whose header is 0x1n).
UDP_SUBSCRIBE = 0x01
"""Subscribe to notifications (``tacplan.hardware.eleven.TACTILE_SUBSCRIBE``); no reply."""
UDP_CAL_READ = 0x02
"""Read the calibration: ``02`` -> ``82 | payload``."""
UDP_CAL_WRITE = 0x03
"""Write the calibration: ``03 | payload`` -> ``82 | the payload now stored`` (the old one
when the write was refused)."""
UDP_INFO_READ = 0x04
"""Read the device info: ``04`` -> ``84 | info``."""
UDP_CAL_REPLY = 0x82
UDP_INFO_REPLY = 0x84


def encode_cal_write_request(cal: TactileCalibration) -> bytes:
    """The UDP datagram writing ``cal``; raises :class:`FrameError` like encode_calibration."""
    return bytes((UDP_CAL_WRITE,)) + encode_calibration(cal)


def decode_udp_reply(data: bytes) -> tuple[int, bytes] | None:
    """``(reply kind, payload)`` of a calibration or info reply, None for anything else
    (a notification, a short or unknown datagram). Never raises."""
    if len(data) == 1 + CALIBRATION_LEN and data[0] == UDP_CAL_REPLY:
        return UDP_CAL_REPLY, bytes(data[1:])
    if len(data) == 1 + DEVICE_INFO_LEN and data[0] == UDP_INFO_REPLY:
        return UDP_INFO_REPLY, bytes(data[1:])
    return None


# ---------------------------------------------------------------------------------------------
# Sequence gaps


class SeqEvent(enum.Enum):
    """How a sequence number relates to the ones before it."""

    FIRST = "first"
    NEXT = "next"  # newer than the last (possibly after a gap: see the return of update)
    DUPLICATE = "duplicate"
    REORDERED = "reordered"  # older than the last: late, already counted as lost
    RESYNC = "resync"  # a run of 'old' numbers: the sender restarted; counting starts over


class SequenceTracker:
    """Counts lost, duplicated and reordered samples from u16 sequence numbers.

    For a newer number, ``lost += ((seq - last) & 0xFFFF) - 1`` (u16 wraparound). A difference
    of 0 is a duplicate; one of 0x8000 or more means the number is behind the last one: a
    reordered (late) sample, counted separately (and not subtracted from the loss it was
    already counted in). ``resync_after`` 'behind' numbers in a row mean the sender restarted
    its counter: tracking restarts from the newest one (counted in ``resyncs``).
    """

    def __init__(self, resync_after: int = 8) -> None:
        self.resync_after = resync_after
        self.last: int | None = None
        self.received = 0
        self.lost = 0
        self.duplicates = 0
        self.reordered = 0
        self.resyncs = 0
        self._behind_run = 0

    def restart(self) -> None:
        """Forget the last number (the sender is known to have restarted); counted in resyncs."""
        if self.last is not None:
            self.resyncs += 1
        self.last = None
        self._behind_run = 0

    def update(self, seq: int) -> tuple[SeqEvent, int]:
        """Classify ``seq``; returns the event and how many samples were lost before it."""
        seq &= 0xFFFF
        self.received += 1
        if self.last is None:
            self.last = seq
            return SeqEvent.FIRST, 0
        gap = (seq - self.last) & 0xFFFF
        if gap == 0:
            self.duplicates += 1
            return SeqEvent.DUPLICATE, 0
        if gap >= 0x8000:
            self._behind_run += 1
            if self._behind_run >= self.resync_after:
                self.resyncs += 1
                self._behind_run = 0
                self.last = seq
                return SeqEvent.RESYNC, 0
            self.reordered += 1
            return SeqEvent.REORDERED, 0
        self._behind_run = 0
        self.last = seq
        self.lost += gap - 1
        return SeqEvent.NEXT, gap - 1


# ---------------------------------------------------------------------------------------------
# Device clock -> host clock


class ClockOffsetEstimator:
    """Maps the Nano's u32 microsecond clock onto the host's clock (seconds).

    Each received sample gives ``host_rx_s - device_s``, which is the true offset plus a
    receive delay that is never negative (BLE connection interval, radio, stack), so the
    smallest difference over a trailing window of ``window_s`` host seconds is the best
    estimate of the offset (the minimum-offset filter, kept with a monotonic deque: O(1)
    amortised per sample). The window bounds the error from the two crystals' drift
    (50 ppm over 10 s = 0.5 ms).

    The device counter wraps every 2^32 us (~71.6 min); it is unwrapped into a 64-bit count:
    a step of less than 2^31 us forward is progress, any other step is backwards (a late
    sample). A backwards step of more than ``reset_jump_s`` means the device rebooted: the
    window is cleared and the unwrapping restarts (counted in ``resets``).
    """

    def __init__(self, window_s: float = 10.0, reset_jump_s: float = 2.0) -> None:
        self.window_s = window_s
        self.reset_jump_us = int(reset_jump_s * 1e6)
        self._last_raw: int | None = None
        self._ext_us = 0
        self._mins: collections.deque[tuple[float, float]] = collections.deque()
        self.resets = 0

    def _unwrap(self, t_us: int) -> int | None:
        """The extended (64-bit) device time of ``t_us``; None when it means a reboot."""
        if self._last_raw is None:
            return t_us
        fwd = (t_us - self._last_raw) & 0xFFFFFFFF
        if fwd < 0x80000000:
            return self._ext_us + fwd
        back = 0x100000000 - fwd
        if back > self.reset_jump_us:
            return None
        return self._ext_us - back

    def is_reboot(self, t_us: int) -> bool:
        """True when ``t_us`` is so far behind the latest time that the device rebooted."""
        return self._unwrap(t_us & 0xFFFFFFFF) is None

    def observe(self, t_us: int, host_rx_s: float) -> float:
        """Add one (device time, host receive time) pair; return the sample's host time (s)."""
        t_us &= 0xFFFFFFFF
        ext = self._unwrap(t_us)
        if ext is None:
            self.resets += 1
            self._last_raw = None
            self._mins.clear()
            ext = t_us
        if self._last_raw is None or ext > self._ext_us:
            self._last_raw, self._ext_us = t_us, ext
        diff = host_rx_s - ext * 1e-6
        mins = self._mins
        while mins and mins[-1][1] >= diff:
            mins.pop()
        mins.append((host_rx_s, diff))
        while mins[0][0] < host_rx_s - self.window_s and len(mins) > 1:
            mins.popleft()
        return ext * 1e-6 + mins[0][1]

    @property
    def offset_s(self) -> float | None:
        """The current estimate of ``host - device`` in seconds; None before any sample."""
        return self._mins[0][1] if self._mins else None

    def to_host_s(self, t_us: int) -> float | None:
        """Host time (s) of a device timestamp near the latest one; None before any sample."""
        off = self.offset_s
        if off is None:
            return None
        ext = self._unwrap(t_us & 0xFFFFFFFF)
        return None if ext is None else ext * 1e-6 + off


# ---------------------------------------------------------------------------------------------
# The composed stream


def to_tactile_sample(
    raw: RawTactileSample, t_s: float, cal: TactileCalibration, joint_rad: float = 0.0
) -> TactileSample:
    """Calibrate a raw sample at host time ``t_s``; ``joint_rad`` comes from the encoder."""
    return TactileSample(
        t_s=t_s,
        seq=raw.seq,
        fsr_n=fsr_to_newtons(raw.fsr_raw, cal),
        bend_rad=bend_to_radians(raw.bend_raw, cal),
        joint_rad=joint_rad,
    )


class TactileStream:
    """Notifications in, calibrated :class:`TactileSample` values out, with every count kept.

    Per notification: decode (rejections counted), drop duplicate and late samples (counted by
    the :class:`SequenceTracker` ``seq``), place each sample on the host clock with the
    :class:`ClockOffsetEstimator` ``clock``, calibrate. Counters (read-only):
    ``notifications_ok``, ``notifications_rejected`` (by :class:`NotificationError`, in
    ``notification_errors``), ``samples_ok``, ``sample_errors`` (by :class:`SampleError`).
    Never raises for any bytes.
    """

    def __init__(
        self,
        calibration: TactileCalibration | None = None,
        clock: ClockOffsetEstimator | None = None,
        seq: SequenceTracker | None = None,
    ) -> None:
        self.calibration = calibration if calibration is not None else TactileCalibration()
        self.clock = clock if clock is not None else ClockOffsetEstimator()
        self.seq = seq if seq is not None else SequenceTracker()
        self.notifications_ok = 0
        self.notification_errors: dict[NotificationError, int] = dict.fromkeys(NotificationError, 0)
        self.samples_ok = 0
        self.sample_errors: dict[SampleError, int] = dict.fromkeys(SampleError, 0)

    @property
    def notifications_rejected(self) -> int:
        """Whole notifications rejected, all reasons together."""
        return sum(self.notification_errors.values())

    @property
    def samples_rejected(self) -> int:
        """Single samples rejected, all reasons together."""
        return sum(self.sample_errors.values())

    def feed(
        self, notification: bytes, host_rx_s: float, joint_rad: float = 0.0
    ) -> list[TactileSample]:
        """Decode one notification received at ``host_rx_s`` (host seconds).

        A device timestamp far behind the latest one means the Nano rebooted: the sequence
        tracker restarts too, so the reboot is not counted as loss.
        """
        res = decode_notification(notification)
        if isinstance(res, NotificationError):
            self.notification_errors[res] += 1
            return []
        self.notifications_ok += 1
        for err in res.sample_errors:
            self.sample_errors[err] += 1
        fresh: list[RawTactileSample] = []
        for raw in res.samples:
            self.samples_ok += 1
            if self.clock.is_reboot(raw.t_us):
                self.seq.restart()
            event, _lost = self.seq.update(raw.seq)
            if event in (SeqEvent.DUPLICATE, SeqEvent.REORDERED):
                continue
            self.clock.observe(raw.t_us, host_rx_s)
            fresh.append(raw)
        # Map after observing the whole burst: its last sample has the smallest delay.
        out: list[TactileSample] = []
        for raw in fresh:
            t_s = self.clock.to_host_s(raw.t_us)
            if t_s is not None and math.isfinite(t_s):
                out.append(to_tactile_sample(raw, t_s, self.calibration, joint_rad))
        return out
