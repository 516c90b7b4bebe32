"""One TOML configuration file loaded into nested frozen dataclasses.

The defaults live in exactly one place, ``tacplan/default.toml``, shipped in the package; a
user's file overrides any subset of its keys. Loading validates every value and rejects
unknown keys; each error names the file and the ``[section].key``.

Raises :class:`tacplan.errors.ConfigError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, get_type_hints

from tacplan.errors import ConfigError


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _non_negative(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


def _unit_open(v: float) -> str | None:
    return None if 0 < v < 1 else "must be in (0, 1)"


def _unit_closed(v: float) -> str | None:
    return None if 0 <= v <= 1 else "must be in [0, 1]"


def _frac_upper(v: float) -> str | None:
    return None if 0 < v <= 1 else "must be in (0, 1]"


def _choice(*options: str):
    def check(v: str) -> str | None:
        return None if v in options else f"must be one of {', '.join(map(repr, options))}"

    return check


def _f(check=None, doc: str = ""):
    """A config field: no default (defaults live in default.toml), an optional check."""
    return field(metadata={"check": check, "doc": doc})


@dataclass(frozen=True, slots=True)
class GridConfig:
    """Grid geometry defaults."""

    resolution_m: float = _f(_positive)
    margin_m: float = _f(_non_negative)


@dataclass(frozen=True, slots=True)
class OccupancyConfig:
    """Log-odds occupancy increments, clamp and state thresholds."""

    l_hit: float = _f(_positive)
    l_swept: float = _f(lambda v: None if v <= 0 else "must be <= 0")
    l_footprint: float = _f(lambda v: None if v <= 0 else "must be <= 0")
    l_min: float = _f(lambda v: None if v < 0 else "must be < 0")
    l_max: float = _f(_positive)
    p_occupied: float = _f(_unit_open)
    p_free: float = _f(_unit_open)

    def cross_checks(self) -> list[tuple[str, str]]:
        if not self.p_free < 0.5 < self.p_occupied:
            return [("p_free", f"p_free ({self.p_free}) < 0.5 < p_occupied ({self.p_occupied})"
                               " must hold")]
        return []


@dataclass(frozen=True, slots=True)
class MemoryConfig:
    """The decaying tactile memory (paper §4.3)."""

    half_life_s: float = _f(_positive)
    alpha: float = _f(_positive)
    sweep_clear_factor: float = _f(_frac_upper)
    renormalise_below: float = _f(_unit_open)
    contact_arc_m: float = _f(_non_negative, "a contact deposits α on the arm's arc this far "
                              "back from the tip (capped at the arm); 0: the tip cell only")
    arm_contact_bend_deg: float = _f(_non_negative, "|bend| at or above which a sample "
                                     "without tip force is a mid-arm contact (memory only); "
                                     "0: off")


@dataclass(frozen=True, slots=True)
class RaysConfig:
    """Candidate headings and the ray horizon."""

    count: int = _f(lambda v: None if v >= 1 else "must be >= 1")
    arc_deg: float = _f(lambda v: None if 0 < v <= 360 else "must be in (0, 360]")
    horizon_m: float = _f(_positive)
    optimism_m: float = _f(_non_negative)


@dataclass(frozen=True, slots=True)
class TerrainConfig:
    """Terrain proxy weights and windows (paper §4.2)."""

    w_r: float = _f(_unit_closed)
    w_k: float = _f(_unit_closed)
    w_s: float = _f(_unit_closed)
    window_s: float = _f(_positive)
    smoothing_tau_s: float = _f(_positive)
    eps: float = _f(_positive)
    contact_force_n: float = _f(_positive)
    min_dbend_rad: float = _f(_positive)

    def cross_checks(self) -> list[tuple[str, str]]:
        total = self.w_r + self.w_k + self.w_s
        if abs(total - 1.0) > 1e-9:
            return [("w_r", f"w_r + w_k + w_s = {total:g}, must sum to 1")]
        return []


@dataclass(frozen=True, slots=True)
class TentacleConfig:
    """Tentacle geometry and bend model."""

    mount_x_m: float = _f()
    mount_y_m: float = _f()
    arm_length_m: float = _f(_positive)
    bend_model: str = _f(_choice("arc", "rigid"))


@dataclass(frozen=True, slots=True)
class RobotConfig:
    """Body footprint, limits and tick rate."""

    length_m: float = _f(_positive)
    width_m: float = _f(_positive)
    v_max_mps: float = _f(_positive)
    omega_max_radps: float = _f(_positive)
    accel_max_mps2: float = _f(_positive)
    tick_hz: float = _f(_positive)


@dataclass(frozen=True, slots=True)
class PolicyConfig:
    """The reactive costs M1–M3 (paper §4.1–4.3), the route term and command shaping."""

    lambda_tau: float = _f(_non_negative, "weight of the terrain proxy τ̂ (M2, M3)")
    lambda_m: float = _f(_non_negative, "weight of the memory term (M3)")
    lambda_g: float = _f(_non_negative, "route term weight: λ_g·|wrap(θ − θ_ref)|/π")
    mem_norm: str = _f(_choice("saturate", "raw"), "J_mem → J_mem/(J_mem + j_mem_half) or raw")
    j_mem_half: float = _f(_positive, "J_mem (memory·m) at which the saturated term is 1/2")
    mem_strip_width_m: float = _f(_non_negative, "M3 integrates memory over a strip this wide "
                                  "along the ray (body width); 0: the paper's line integral")
    omega_gain_per_s: float = _f(_positive, "ω = gain · heading error, clamped")
    v_zero_heading_deg: float = _f(lambda v: None if 0 < v <= 180 else "must be in (0, 180]",
                                   "heading error at which forward speed reaches 0")
    stop_distance_m: float = _f(_non_negative, "no forward motion into a d_free below this")
    contact_speed_factor: float = _f(_unit_closed, "v multiplier while contact is recent")
    contact_hold_s: float = _f(_non_negative, "how long a contact keeps the speed reduced")


@dataclass(frozen=True, slots=True)
class TvfhConfig:
    """VFH+ (Ulrich & Borenstein 1998) on the tactile occupancy grid."""

    sector_deg: float = _f(lambda v: None if 0 < v <= 90 and abs(360 / v - round(360 / v)) < 1e-9
                           else "must divide 360 and be in (0, 90]")
    window_radius_m: float = _f(_positive)
    robot_radius_m: float = _f(_positive)
    safety_m: float = _f(_non_negative)
    magnitude_a: float = _f(lambda v: None if v >= 1 else "must be >= 1")
    threshold_low: float = _f(_non_negative)
    threshold_high: float = _f(_positive)
    wide_valley_sectors: int = _f(lambda v: None if v >= 2 else "must be >= 2")
    mu1: float = _f(_non_negative)
    mu2: float = _f(_non_negative)
    mu3: float = _f(_non_negative)

    def cross_checks(self) -> list[tuple[str, str]]:
        out = []
        if not self.threshold_low <= self.threshold_high:
            out.append(("threshold_low", f"threshold_low ({self.threshold_low}) <= "
                                         f"threshold_high ({self.threshold_high}) must hold"))
        if not self.mu1 > self.mu2 + self.mu3:
            out.append(("mu1", f"mu1 ({self.mu1}) > mu2 + mu3 ({self.mu2 + self.mu3}) must hold"))
        return out


@dataclass(frozen=True, slots=True)
class CbvConfig:
    """The camera baseline CB-V: its own occupancy grid fed by camera detections."""

    resolution_m: float = _f(_positive)
    l_hit: float = _f(_positive)
    l_free: float = _f(lambda v: None if v <= 0 else "must be <= 0")
    max_range_m: float = _f(_positive)


@dataclass(frozen=True, slots=True)
class MpcConfig:
    """The MPC speed gate (tacplan.local.mpc_gate): arc-length QP in b = v², REFERENCE.md.

    Speed and acceleration limits come from ``[robot]``; node spacing is ``v_max·dt_s``.
    """

    horizon_steps: int = _f(lambda v: None if 3 <= v <= 200 else "must be in [3, 200]")
    dt_s: float = _f(_positive)
    decel_mps2: float = _f(_positive)
    jerk_max_mps3: float = _f(_positive)
    risk_slack_weight: float = _f(_positive)
    tie_slack_weight: float = _f(_positive)
    solver: str = _f(_choice("daqp", "qpoases"))

    def cross_checks(self) -> list[tuple[str, str]]:
        if self.tie_slack_weight <= self.risk_slack_weight:
            return [("tie_slack_weight", f"tie_slack_weight ({self.tie_slack_weight:g}) must "
                     f"exceed risk_slack_weight ({self.risk_slack_weight:g})")]
        return []


@dataclass(frozen=True, slots=True)
class LayeredConfig:
    """The layered stack (tacplan.stack): the global planner above the local policy."""

    planner: str = _f(_choice("dstar", "astar", "rrtstar"))
    replan_period_s: float = _f(_positive)
    goal_ahead_m: float = _f(_positive)
    goal_reach_m: float = _f(_positive)
    near_path_m: float = _f(_non_negative)
    switch_margin: float = _f(lambda v: None if 0 <= v < 1 else "must be in [0, 1)")
    inflation_m: float = _f(_non_negative)
    memory_weight: float = _f(_non_negative)
    memory_ref: float = _f(_positive)
    unknown: str = _f(_choice("optimistic", "pessimistic"))
    path_lookahead_m: float = _f(_positive)
    expansions_per_tick: int = _f(lambda v: None if v >= 1 else "must be >= 1")
    rrt_budget_s: float = _f(_positive)
    risk_memory_half: float = _f(_positive)
    reflex_s: float = _f(_non_negative)
    reflex_v_mps: float = _f(_non_negative)


@dataclass(frozen=True, slots=True)
class MetricsConfig:
    """Online metrics of a trial: tactile traversability (tacplan.experiments.metrics,
    :class:`~tacplan.experiments.metrics.RouteTT`)."""

    tt_rate_hz: float = _f(_positive, "recompute TT at most this often (and only when the "
                           "map changed)")
    tt_goal_m: float = _f(_positive, "TT's goal: the route point this far ahead of the start")
    tt_goal_radius_m: float = _f(_non_negative, "… any confirmed cell within this of it")
    tt_memory_weight_m: float = _f(_non_negative, "margin penalty at saturated memory risk")
    tt_memory_half: float = _f(_positive, "memory at which the risk penalty is half")
    tt_terrain_weight_m: float = _f(_non_negative, "margin penalty per unit of terrain τ̂")


def _open_unit_span(v: float) -> str | None:
    return None if -1 < v < 1 else "must be in (-1, 1)"


@dataclass(frozen=True, slots=True)
class SimOdometryConfig:
    """The built-in simulator's odometry errors (:class:`tacplan.sim.robot.OdometryParams`;
    the robot's own odometry ignores this section)."""

    scale_error: float = _f(_open_unit_span, "distance scale error (fraction)")
    yaw_scale_error: float = _f(_open_unit_span, "heading scale error (fraction)")
    yaw_bias_rad_per_m: float = _f(None, "heading bias per metre travelled (rad/m)")
    distance_noise_frac: float = _f(_non_negative, "distance noise (fraction of |ds|)")
    yaw_noise_rad_per_sqrt_m: float = _f(_non_negative, "heading noise (rad/√m)")


@dataclass(frozen=True, slots=True)
class Config:
    """The whole resolved configuration."""

    grid: GridConfig
    occupancy: OccupancyConfig
    memory: MemoryConfig
    rays: RaysConfig
    terrain: TerrainConfig
    tentacle: TentacleConfig
    robot: RobotConfig
    policy: PolicyConfig
    tvfh: TvfhConfig
    cbv: CbvConfig
    mpc: MpcConfig
    layered: LayeredConfig
    metrics: MetricsConfig
    sim_odometry: SimOdometryConfig

    def to_toml(self) -> str:
        """The resolved configuration as TOML text (loadable by :func:`load_config`)."""
        return _to_toml(self)

    def digest(self) -> str:
        """A short SHA-256 of the resolved TOML: the config hash recorded with results."""
        return hashlib.sha256(self.to_toml().encode()).hexdigest()[:16]

    def replace(self, section: str, **values: Any) -> Config:
        """A copy with some keys of one section replaced (validated like a loaded file)."""
        data = _to_dict(self)
        if section not in data:
            raise ConfigError(f"<override>: unknown section [{section}]")
        data[section].update(values)
        return _build(Config, data, "<override>", ())


def _to_dict(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_dict(getattr(obj, f.name)) for f in fields(obj)}
    return obj


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _to_toml(cfg: Config) -> str:
    out: list[str] = []
    for sec in fields(cfg):
        out.append(f"[{sec.name}]")
        for f in fields(getattr(cfg, sec.name)):
            out.append(f"{f.name} = {_fmt(getattr(getattr(cfg, sec.name), f.name))}")
        out.append("")
    return "\n".join(out)


def _merge(base: dict, over: dict, where: str, path: tuple[str, ...]) -> dict:
    merged = dict(base)
    for k, v in over.items():
        if k not in base:
            what = f"key {_keyname(path, k)}" if path else f"section [{k}]"
            raise ConfigError(f"{where}: unknown {what} (known: {', '.join(sorted(base))})")
        if isinstance(base[k], dict):
            if not isinstance(v, dict):
                raise ConfigError(f"{where}: [{k}] must be a table, got {v!r}")
            merged[k] = _merge(base[k], v, where, (*path, k))
        else:
            merged[k] = v
    return merged


def _keyname(path: tuple[str, ...], key: str) -> str:
    return f"[{'.'.join(path)}].{key}" if path else key


def _coerce(value: Any, typ: Any, where: str, key: str) -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: {key} = {value!r}: must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {key} = {value!r}: must be finite")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: {key} = {value!r}: must be an integer")
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {key} = {value!r}: must be true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: {key} = {value!r}: must be a string")
        return value
    raise TypeError(f"unsupported config type {typ!r} for {key}")


def _build(cls: type, data: dict, where: str, path: tuple[str, ...]) -> Any:
    hints = get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        typ = hints[f.name]
        key = _keyname(path, f.name)
        if f.name not in data:
            raise ConfigError(f"{where}: missing key {key}")
        if dataclasses.is_dataclass(typ):
            kwargs[f.name] = _build(typ, data[f.name], where, (*path, f.name))
            continue
        value = _coerce(data[f.name], typ, where, key)
        check = f.metadata.get("check")
        if check is not None and (msg := check(value)) is not None:
            raise ConfigError(f"{where}: {key} = {value!r}: {msg}")
        kwargs[f.name] = value
    obj = cls(**kwargs)
    cross = getattr(obj, "cross_checks", None)
    if cross is not None:
        for k, msg in cross():
            raise ConfigError(f"{where}: {_keyname(path, k)}: {msg}")
    return obj


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None


def default_toml_text() -> str:
    """The shipped default configuration file, verbatim."""
    return resources.files("tacplan").joinpath("default.toml").read_text()


def load_config(path: str | Path | None = None) -> Config:
    """Load the defaults, overlay ``path`` (if given) and validate.

    Raises ConfigError naming the file and the ``[section].key`` at fault.
    """
    base = tomllib.loads(default_toml_text())
    if path is None:
        return _build(Config, base, "default.toml", ())
    path = Path(path)
    return _build(Config, _merge(base, _read_toml(path), str(path), ()), str(path), ())


def loads_config(text: str, where: str = "<string>") -> Config:
    """Load a config from TOML text (e.g. the resolved config recorded in a run log)."""
    try:
        over = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}") from None
    base = tomllib.loads(default_toml_text())
    return _build(Config, _merge(base, over, where, ()), where, ())


DEFAULT = load_config()
