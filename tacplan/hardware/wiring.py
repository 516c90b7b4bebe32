"""The Eleven wiring file: which transport and address for each device, baud rates,
calibration and safety limits. TOML, loaded into frozen dataclasses, validated on load.

Sections (every key optional unless marked; units in the names)::

    [tactile]                       # the Nano 33 BLE
    transport = "udp"               # "udp" | "serial" | "ble" (bleak, the [ble] extra)
    address = "127.0.0.1:47011"     # udp: HOST:PORT; ble: the device address (required)
    port = "/dev/ttyACM0"           # serial: device path (required for serial)
    baud = 115200
    sample_hz = 83.0
    timeout_periods = 3.0           # the watchdog: silence longer than this many periods
    [tactile.calibration]           # tacplan.hardware.tactile_codec.TactileCalibration
    r_fixed_ohm = 10000.0 ...

    [esp32]                         # the ESP32-S3 control link
    transport = "udp"; address = "..."; port = "..."; baud = 115200
    status_timeout_s = 0.25         # no STATUS within this → stop

    [vesc]                          # the mini VESC on the tentacle joint
    transport = "serial"; port = "/dev/ttyACM1"; address = "..."; baud = 115200
    app_timeout_s = 0.25            # must equal the VESC's configured app timeout (0.2-0.3)
    telemetry_hz = 50.0             # GET_VALUES_SELECTIVE poll rate
    telemetry_timeout_s = 0.25      # no telemetry within this → stop
    has_motor_estop = true          # firmware >= 6.06
    joint_offset_rad = 0.0          # encoder zero: joint = pid_pos - offset

    [limits]
    v_max_mps = 0.3; omega_max_radps = 1.2
    accel_mps2 = 0.6; omega_accel_radps2 = 4.0     # command rate limits
    joint_max_rad = 1.75; sweep_rate_max_hz = 2.0
    connect_timeout_s = 2.0         # every device must answer within this on construction
    auto_resume = false             # a tripped watchdog clears by itself once healthy

Raises :class:`tacplan.errors.ConfigError` naming the file and ``[section].key``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from tacplan.errors import ConfigError
from tacplan.hardware.tactile_codec import TactileCalibration

TRANSPORTS = ("udp", "serial", "ble")


@dataclass(frozen=True, slots=True)
class LinkSpec:
    """How to reach one device: ``kind`` udp|serial|ble, ``address`` HOST:PORT (udp) or a
    BLE address, ``port`` a serial device path, ``baud``."""

    kind: str
    address: str = ""
    port: str = ""
    baud: int = 115200


@dataclass(frozen=True, slots=True)
class TactileWiring:
    """The Nano 33 BLE: link, rate, watchdog periods, calibration."""

    link: LinkSpec
    sample_hz: float = 83.0
    timeout_periods: float = 3.0
    calibration: TactileCalibration = field(default_factory=TactileCalibration)

    @property
    def timeout_s(self) -> float:
        """Watchdog timeout in seconds (``timeout_periods / sample_hz``)."""
        return self.timeout_periods / self.sample_hz


@dataclass(frozen=True, slots=True)
class Esp32Wiring:
    """The ESP32-S3: link and the STATUS watchdog timeout (s)."""

    link: LinkSpec
    status_timeout_s: float = 0.25


@dataclass(frozen=True, slots=True)
class VescWiring:
    """The mini VESC: link, app timeout (s), telemetry poll rate and watchdog, e-stop, zero."""

    link: LinkSpec
    app_timeout_s: float = 0.25
    telemetry_hz: float = 50.0
    telemetry_timeout_s: float = 0.25
    has_motor_estop: bool = True
    joint_offset_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class Limits:
    """Command clamps and rate limits, connect timeout, and whether trips clear by themselves."""

    v_max_mps: float = 0.3
    omega_max_radps: float = 1.2
    accel_mps2: float = 0.6
    omega_accel_radps2: float = 4.0
    joint_max_rad: float = 1.75
    sweep_rate_max_hz: float = 2.0
    connect_timeout_s: float = 2.0
    auto_resume: bool = False


@dataclass(frozen=True, slots=True)
class Wiring:
    """The whole wiring file; ``source`` names it in errors."""

    tactile: TactileWiring
    esp32: Esp32Wiring
    vesc: VescWiring
    limits: Limits = field(default_factory=Limits)
    source: str = "<wiring>"


# ---------------------------------------------------------------------------------------------


def _pos(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


_CHECKS: dict[str, Any] = {
    "sample_hz": _pos, "timeout_periods": lambda v: None if v >= 1 else "must be >= 1",
    "status_timeout_s": _pos, "telemetry_hz": _pos, "telemetry_timeout_s": _pos,
    "app_timeout_s": lambda v: None if 0.2 <= v <= 0.3 else "must be in [0.2, 0.3] s",
    "v_max_mps": _pos, "omega_max_radps": _pos, "accel_mps2": _pos,
    "omega_accel_radps2": _pos, "joint_max_rad": lambda v: None if 0 < v <= math.pi
    else "must be in (0, pi]", "sweep_rate_max_hz": _pos, "connect_timeout_s": _pos,
    "baud": lambda v: None if v > 0 else "must be > 0",
    "r_fixed_ohm": _pos, "k_n_per_s": _pos, "force_max_n": _pos, "force_step_n": _pos,
    "adc_max": _pos, "bend_gain_rad_per_count": lambda v: None if v != 0 else "must be != 0",
}


def _value(src: str, sec: str, key: str, v: Any, want: type) -> Any:
    name = f"{src}: [{sec}].{key}"
    if want is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{name} = {v!r}: expected true or false")
        return v
    if want is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{name} = {v!r}: expected an integer")
    elif want is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{name} = {v!r}: expected a number")
        if not math.isfinite(v):
            raise ConfigError(f"{name} = {v!r}: must be finite")
        v = float(v)
    elif want is str and not isinstance(v, str):
        raise ConfigError(f"{name} = {v!r}: expected a string")
    check = _CHECKS.get(key)
    msg = check(v) if check is not None else None
    if msg:
        raise ConfigError(f"{name} = {v!r}: {msg}")
    return v


def _fill(cls: type, data: dict[str, Any], src: str, sec: str, skip: tuple[str, ...] = ()
          ) -> dict[str, Any]:
    """Keyword arguments for ``cls`` from ``data``; unknown keys are errors."""
    types = {f.name: f.type for f in fields(cls)}
    simple = {"float": float, "int": int, "bool": bool, "str": str}
    out: dict[str, Any] = {}
    for key, v in data.items():
        if key in skip:
            continue
        if key not in types or types[key] not in simple:
            raise ConfigError(f"{src}: [{sec}].{key}: unknown key")
        out[key] = _value(src, sec, key, v, simple[types[key]])
    return out


_LINK_KEYS = ("transport", "address", "port", "baud")


def _link(data: dict[str, Any], src: str, sec: str, default_kind: str) -> LinkSpec:
    kind = _value(src, sec, "transport", data.get("transport", default_kind), str)
    if kind not in TRANSPORTS:
        raise ConfigError(f"{src}: [{sec}].transport = {kind!r}: must be one of "
                          f"{', '.join(map(repr, TRANSPORTS))}")
    address = _value(src, sec, "address", data.get("address", ""), str)
    port = _value(src, sec, "port", data.get("port", ""), str)
    baud = _value(src, sec, "baud", data.get("baud", 115200), int)
    if kind in ("udp", "ble") and not address:
        raise ConfigError(f"{src}: [{sec}].address: required for transport {kind!r}")
    if kind == "udp":
        host, _, p = address.rpartition(":")
        if not host or not p.isdigit() or not 0 < int(p) < 65536:
            raise ConfigError(f"{src}: [{sec}].address = {address!r}: expected HOST:PORT")
    if kind == "serial" and not port:
        raise ConfigError(f"{src}: [{sec}].port: required for transport 'serial'")
    return LinkSpec(kind, address, port, baud)


def _table(data: dict[str, Any], key: str, src: str, required: bool = True) -> dict[str, Any]:
    t = data.get(key)
    if t is None:
        if required:
            raise ConfigError(f"{src}: [{key}]: missing section")
        return {}
    if not isinstance(t, dict):
        raise ConfigError(f"{src}: [{key}]: must be a table")
    return t


def wiring_from_dict(data: dict[str, Any], source: str = "<wiring>") -> Wiring:
    """Build and validate a :class:`Wiring` from parsed TOML; raises ConfigError."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: must be a table")
    for key in data:
        if key not in ("tactile", "esp32", "vesc", "limits"):
            raise ConfigError(f"{source}: [{key}]: unknown section")
    tac = _table(data, "tactile", source)
    cal_data = tac.get("calibration", {})
    if not isinstance(cal_data, dict):
        raise ConfigError(f"{source}: [tactile.calibration]: must be a table")
    cal_kw = {}
    cal_types = {f.name: f.type for f in fields(TactileCalibration)}
    for k, v in cal_data.items():
        if k not in cal_types:
            raise ConfigError(f"{source}: [tactile.calibration].{k}: unknown key")
        want = int if cal_types[k] == "int" else float
        cal_kw[k] = _value(source, "tactile.calibration", k, v, want)
    tactile = TactileWiring(
        link=_link(tac, source, "tactile", "udp"),
        calibration=TactileCalibration(**cal_kw),
        **_fill(TactileWiring, tac, source, "tactile", (*_LINK_KEYS, "calibration")))
    esp = _table(data, "esp32", source)
    esp32 = Esp32Wiring(link=_link(esp, source, "esp32", "udp"),
                        **_fill(Esp32Wiring, esp, source, "esp32", _LINK_KEYS))
    ves = _table(data, "vesc", source)
    vesc = VescWiring(link=_link(ves, source, "vesc", "serial"),
                      **_fill(VescWiring, ves, source, "vesc", _LINK_KEYS))
    limits = Limits(**_fill(Limits, _table(data, "limits", source, False), source, "limits"))
    return Wiring(tactile, esp32, vesc, limits, source)


def loads_wiring(text: str, source: str = "<string>") -> Wiring:
    """Parse wiring TOML text; raises ConfigError."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    return wiring_from_dict(data, source)


def load_wiring(path: str | Path) -> Wiring:
    """Read and validate a wiring file; raises ConfigError (also for an unreadable file)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the wiring file: {exc}") from exc
    return loads_wiring(text, str(p))
