"""Run logs: the per-tick recorder, its MCAP writer (foxglove-sdk), reader and recovery.

Every run records its streams through a :class:`Recorder`: :class:`McapRecorder` writes an
MCAP file with the foxglove-sdk (JSON messages with JSON schemas, viewable in Foxglove);
:class:`MemoryRecorder` keeps the same payloads in memory (tests, ``--logs none`` runs) and
hands back the same :class:`LogData` that :func:`read_log` reads from a file, so metrics are
computed identically either way. :class:`RunRecorder` is the typed front end the run loop
calls (value types → payloads, ray decimation, grid rate limit). This is the only module
importing ``foxglove`` and ``mcap`` (with :mod:`tacplan.live`, which starts the server).

Topics (payload fields; every payload but ``/memory`` carries ``t_s``, seconds, the same
clock as the MCAP ``log_time`` = ``round(t_s·1e9)`` ns; positions in metres in the
odometry/world frame, angles in radians):

=================== ======================= ==============================================
topic               schema                  fields
=================== ======================= ==============================================
/tactile            tacplan.TactileSample   seq, fsr_n, bend_rad, joint_rad
/contacts           tacplan.Contact         x_m, y_m, rx_m, ry_m, bearing_rad, force_n,
                                            bend_rad, joint_rad
/odom               tacplan.Odometry        x_m, y_m, yaw_rad, v_mps, omega_radps,
                                            joint_rad, body_contact
/true_pose          tacplan.Pose2           x_m, y_m, yaw_rad (simulation only)
/command            tacplan.Command         v_mps, omega_radps, tentacle {mode,
                                            amplitude_rad, rate_hz, centre_rad}
/reference_command  tacplan.ReferenceCommand v_mps, omega_radps (reference follower on
                                            the true map, for command disagreement)
/rays               tacplan.Rays            yaw_rad, rel_headings_rad[], d_free_m[], j_mem[],
                                            tau[], cost[] (rounded to 1e-5), chosen (index
                                            or -1)
/memory             foxglove.Grid           Foxglove's Grid (float32 layers ``memory`` and
                                            optionally ``occupancy``; data base64)
/faults             tacplan.Fault           kind, detail
/events             tacplan.Event           kind, detail
/speed_limit        tacplan.SpeedLimit      v_max_mps, source, reason
/path               tacplan.Path            points [[x_m, y_m], …]
/tick               tacplan.Tick            duration_ns (perf_counter_ns inside the tick),
                                            cpu_s (process_time), wall_s (perf_counter)
/route              tacplan.RouteStatus     progress_m, repetitions, lateral_error_m,
                                            left_course
/tt                 tacplan.TactileTraversability tt_m (latest T_s), tt_lower_m (running
                                            bound); metres, null = unreachable (−inf)
=================== ======================= ==============================================

Beside them, :data:`OPERATOR_TOPICS`: the operator's view of :mod:`tacplan.live`
(``/scene/robot``, ``/pose``, ``/scene/contacts``, ``/global_path``, ``/scene/frontiers``,
``/occupancy``) under Foxglove's well-known schema names, rate-limited
(:attr:`RecordOptions.scene_period_s`), written through :attr:`RunRecorder.operator`. A recorder
given :class:`~tacplan.live.LiveOptions` also serves everything it records over the Foxglove
WebSocket protocol (the server is a second sink of the writer's ``foxglove.Context``).

Metadata: one MCAP *metadata record* named ``tacplan.run`` (string keys: ``seed``,
``tacplan_version``, ``git_revision``, ``config_digest``, ``config_toml``, ``started_utc``
and any extra keys such as ``course``, ``policy``, ``lighting``), written before the first
message so even a killed writer keeps it.

Crash safety: chunks are small (``chunk_size_bytes``, default 64 KiB) and the open chunk is
also closed every ``flush_period_s`` of log time, so a killed writer loses at most the open
chunk. Such a file has no summary or footer: the indexed reader refuses it, but the stream
reader still yields every complete chunk. :func:`read_log` reads it that way (with a
warning); :func:`recover` writes a finished copy holding every message of every complete
chunk, atomically.
"""

from __future__ import annotations

import base64
import datetime as _dt
import json
import logging
import math
import os
import subprocess
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Protocol

import numpy as np

from tacplan import __version__
from tacplan.atomic import atomic_open
from tacplan.errors import InputError
from tacplan.live import SCENE_TOPICS, LiveOptions, OperatorView, Pacer, start_server
from tacplan.types import (
    Command,
    Contact,
    Path,
    Pose2,
    RobotState,
    SpeedLimit,
    TactileSample,
    wrap_angle,
)

log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_dumps = json.JSONEncoder(separators=(",", ":")).encode  # compact; NaN/inf as JS literals
METADATA_NAME = "tacplan.run"
PROFILE = ""

# ----------------------------------------------------------------------------- schemas

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_NUMS = {"type": "array", "items": _NUM}


def _obj(title: str, props: Mapping[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": dict(props),
            "required": list(props)}


_T = {"t_s": _NUM}
_POSE = {"x_m": _NUM, "y_m": _NUM, "yaw_rad": _NUM}

# The JSON schema Foxglove recognises for grids (docs.foxglove.dev, foxglove.Grid).
_VEC3 = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
GRID_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Grid",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": _INT, "nsec": _INT}},
        "frame_id": _STR,
        "pose": {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}},
        "column_count": _INT,
        "cell_size": {"type": "object", "properties": {"x": _NUM, "y": _NUM}},
        "row_stride": _INT,
        "cell_stride": _INT,
        "fields": {"type": "array", "items": {
            "type": "object",
            "properties": {"name": _STR, "offset": _INT, "type": _INT}}},
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
FOXGLOVE_FLOAT32 = 7  # foxglove.NumericType.FLOAT32

#: topic → (schema name, JSON schema) of every topic tacplan records.
TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "/tactile": ("tacplan.TactileSample", _obj("tacplan.TactileSample", {
        **_T, "seq": _INT, "fsr_n": _NUM, "bend_rad": _NUM, "joint_rad": _NUM})),
    "/contacts": ("tacplan.Contact", _obj("tacplan.Contact", {
        **_T, "x_m": _NUM, "y_m": _NUM, "rx_m": _NUM, "ry_m": _NUM, "bearing_rad": _NUM,
        "force_n": _NUM, "bend_rad": _NUM, "joint_rad": _NUM})),
    "/odom": ("tacplan.Odometry", _obj("tacplan.Odometry", {
        **_T, **_POSE, "v_mps": _NUM, "omega_radps": _NUM, "joint_rad": _NUM,
        "body_contact": _BOOL})),
    "/true_pose": ("tacplan.Pose2", _obj("tacplan.Pose2", {**_T, **_POSE})),
    "/command": ("tacplan.Command", _obj("tacplan.Command", {
        **_T, "v_mps": _NUM, "omega_radps": _NUM,
        "tentacle": _obj("tacplan.TentacleCommand", {
            "mode": _STR, "amplitude_rad": _NUM, "rate_hz": _NUM, "centre_rad": _NUM})})),
    "/reference_command": ("tacplan.ReferenceCommand", _obj("tacplan.ReferenceCommand", {
        **_T, "v_mps": _NUM, "omega_radps": _NUM})),
    "/rays": ("tacplan.Rays", _obj("tacplan.Rays", {
        **_T, "yaw_rad": _NUM, "rel_headings_rad": _NUMS, "d_free_m": _NUMS,
        "j_mem": _NUMS, "tau": _NUMS, "cost": _NUMS, "chosen": _INT})),
    "/memory": ("foxglove.Grid", GRID_SCHEMA),
    "/faults": ("tacplan.Fault", _obj("tacplan.Fault", {**_T, "kind": _STR, "detail": _STR})),
    "/events": ("tacplan.Event", _obj("tacplan.Event", {**_T, "kind": _STR, "detail": _STR})),
    "/speed_limit": ("tacplan.SpeedLimit", _obj("tacplan.SpeedLimit", {
        **_T, "v_max_mps": _NUM, "source": _STR, "reason": _STR})),
    "/path": ("tacplan.Path", _obj("tacplan.Path", {
        **_T, "points": {"type": "array", "items": _NUMS}})),
    "/tick": ("tacplan.Tick", _obj("tacplan.Tick", {
        **_T, "duration_ns": _INT, "cpu_s": _NUM, "wall_s": _NUM})),
    "/route": ("tacplan.RouteStatus", _obj("tacplan.RouteStatus", {
        **_T, "progress_m": _NUM, "repetitions": _INT, "lateral_error_m": _NUM,
        "left_course": _BOOL})),
    "/tt": ("tacplan.TactileTraversability", _obj("tacplan.TactileTraversability", {
        **_T, "tt_m": {"type": ["number", "null"]},
        "tt_lower_m": {"type": ["number", "null"]}})),
}

#: The operator's live-view topics (:mod:`tacplan.live`, Foxglove's well-known schemas),
#: recorded beside :data:`TOPICS` when :attr:`RecordOptions.scene_period_s` ≥ 0.
OPERATOR_TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "/occupancy": ("foxglove.Grid", GRID_SCHEMA), **SCENE_TOPICS}


def topic_schema(topic: str) -> tuple[str, dict[str, Any]]:
    """The (schema name, JSON schema) of ``topic``; an open object schema for other topics."""
    if topic in TOPICS:
        return TOPICS[topic]
    if topic in OPERATOR_TOPICS:
        return OPERATOR_TOPICS[topic]
    name = "tacplan." + (topic.strip("/").replace("/", ".") or "root")
    return name, {"title": name, "type": "object"}


def time_ns(t_s: float) -> int:
    """The MCAP timestamp (ns, ≥ 0) of a time in seconds: ``max(0, round(t_s·1e9))``."""
    return max(0, round(t_s * 1e9))


# ----------------------------------------------------------------------------- metadata


def git_revision(where: str | os.PathLike | None = None) -> str:
    """The git commit of the checkout holding ``where`` (default: this package).

    ``"<sha>-dirty"`` when tracked files differ from it; ``"unknown"`` without git or outside
    a repository (never raises).
    """
    cwd = FsPath(where) if where is not None else FsPath(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        # --no-optional-locks: status must not take .git/index.lock to refresh the index (a
        # status killed by the timeout on a loaded machine left a stale lock behind, and
        # the user's next git command failed)
        dirty = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain",
                                "--untracked-files=no"],
                               cwd=cwd, capture_output=True, text=True, timeout=5,
                               check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{sha}-dirty" if dirty else sha


@dataclass(frozen=True, slots=True)
class RunMeta:
    """What identifies a run: seed, resolved config (TOML and digest), version, revision.

    ``extra`` holds further string pairs (course, policy, lighting, …).
    """

    seed: int | None
    config_toml: str = ""
    config_digest: str = ""
    tacplan_version: str = __version__
    git_revision: str = "unknown"
    started_utc: str = ""
    extra: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def create(cls, config: Any | None, seed: int | None, **extra: str) -> RunMeta:
        """The metadata of a run starting now; ``config`` is a :class:`tacplan.config.Config`."""
        toml = config.to_toml() if config is not None else ""
        digest = config.digest() if config is not None else ""
        now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        return cls(seed, toml, digest, __version__, git_revision(), now,
                   {k: str(v) for k, v in extra.items()})

    def to_strings(self) -> dict[str, str]:
        """The MCAP metadata record's key/value strings."""
        out = {"seed": "" if self.seed is None else str(self.seed),
               "config_toml": self.config_toml, "config_digest": self.config_digest,
               "tacplan_version": self.tacplan_version, "git_revision": self.git_revision,
               "started_utc": self.started_utc}
        for k, v in self.extra.items():
            if k in out:
                raise ValueError(f"RunMeta.extra key {k!r} clashes with a standard key")
            out[k] = str(v)
        return out

    @classmethod
    def from_strings(cls, d: Mapping[str, str]) -> RunMeta:
        """Inverse of :meth:`to_strings` (missing keys get defaults)."""
        std = ("seed", "config_toml", "config_digest", "tacplan_version", "git_revision",
               "started_utc")
        seed_text = d.get("seed", "")
        try:
            seed = int(seed_text) if seed_text else None
        except ValueError:
            seed = None
        return cls(seed, d.get("config_toml", ""), d.get("config_digest", ""),
                   d.get("tacplan_version", ""), d.get("git_revision", "unknown"),
                   d.get("started_utc", ""), {k: v for k, v in d.items() if k not in std})


# ----------------------------------------------------------------------------- recorders


class Recorder(Protocol):
    """Where per-tick data goes. ``payload`` is a JSON-able dict (not copied: don't mutate).

    Implementations: :class:`McapRecorder`, :class:`MemoryRecorder`.
    """

    def record(self, topic: str, t_s: float, payload: dict[str, Any]) -> None:
        """Record one message on ``topic`` at time ``t_s`` (s)."""
        ...

    def close(self) -> None:
        """Finish the recording; safe to call twice; ``record`` after it raises."""
        ...


@dataclass(frozen=True, slots=True)
class McapOptions:
    """MCAP writer options: chunk target size (bytes, uncompressed), compression
    (``"zstd"``, ``"lz4"``, ``"none"``), and the log-time period (s) after which the open
    chunk is closed anyway (``0`` = only by size)."""

    chunk_size_bytes: int = 64 * 1024
    compression: str = "zstd"
    flush_period_s: float = 1.0


class McapRecorder:
    """A :class:`Recorder` writing an MCAP file with the foxglove-sdk.

    Each recorder has its own ``foxglove.Context`` (recorders never see each other's
    channels); channels are created on a topic's first message with the schema of
    :data:`TOPICS`. The metadata record is written at once. Raises :class:`InputError` if
    ``path`` exists and ``overwrite`` is false, ``ValueError`` for a bad option.

    With ``live`` (:class:`~tacplan.live.LiveOptions`) a Foxglove WebSocket server is a
    second sink of the same context (started before the file is created, so a port in use
    raises InputError naming it and leaves no file), and each ``/tick`` message is held
    until wall time catches up with ``live.speed`` × the run's time (the run loop is paced).
    ``path=None`` with ``live``: the context has the server only. :meth:`close` stops the
    server; the run loops call it in ``finally``.
    """

    def __init__(self, path: str | os.PathLike | None, meta: RunMeta,
                 options: McapOptions = McapOptions(), overwrite: bool = False,
                 live: LiveOptions | None = None) -> None:
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        comp = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}
        if options.compression not in comp:
            raise ValueError(f"McapOptions.compression = {options.compression!r}: "
                             f"expected one of {sorted(comp)}")
        if options.chunk_size_bytes < 1 or not options.flush_period_s >= 0:
            raise ValueError(f"McapOptions {options}: chunk size ≥ 1, flush period ≥ 0")
        if path is None and live is None:
            raise ValueError("McapRecorder: no path and no live server: nothing to write to")
        self.path = FsPath(path) if path is not None else None
        if self.path is not None and self.path.exists() and not overwrite:
            raise InputError(f"{self.path}: log file exists (choose another --out)")
        self._foxglove = foxglove
        self._ctx = foxglove.Context()
        self.server = start_server(self._ctx, live) if live is not None else None
        self._pacer = Pacer(live.speed) if live is not None else None
        self._writer = None
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._writer = foxglove.open_mcap(
                    self.path, allow_overwrite=overwrite, context=self._ctx,
                    writer_options=MCAPWriteOptions(
                        compression=comp[options.compression],
                        chunk_size=options.chunk_size_bytes, compression_threads=0))
                self._writer.write_metadata(METADATA_NAME, meta.to_strings())
                self._writer.flush()
            except BaseException:
                if self.server is not None:
                    self.server.stop()
                raise
        self._channels: dict[str, Any] = {}
        self._flush_period_s = options.flush_period_s
        self._last_flush_s = -math.inf
        self._closed = False
        self.messages = 0

    def _channel(self, topic: str) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            name, schema = topic_schema(topic)
            ch = self._foxglove.Channel(
                topic, schema=self._foxglove.Schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()),
                message_encoding="json", context=self._ctx)
            self._channels[topic] = ch
        return ch

    def record(self, topic: str, t_s: float, payload: dict[str, Any]) -> None:
        """Log ``payload`` as JSON on ``topic`` at ``t_s``; raises RuntimeError once closed."""
        if self._closed:
            raise RuntimeError(f"{self.path or 'live view'}: record() after close()")
        self._channel(topic).log(_dumps(payload).encode(), log_time=time_ns(t_s))
        self.messages += 1
        if self._pacer is not None and topic == "/tick":
            self._pacer.wait(t_s)
        if self._writer is None:
            return
        if self._flush_period_s and t_s - self._last_flush_s >= self._flush_period_s:
            if self._last_flush_s != -math.inf:
                self._writer.flush()
            self._last_flush_s = t_s

    def close(self) -> None:
        """Write the summary and footer (the file is then finished) and stop the live
        server; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            for ch in self._channels.values():
                ch.close()
            if self._writer is not None:
                self._writer.close()
                log.info("%s: wrote %d messages", self.path, self.messages)
        finally:
            if self.server is not None:
                self.server.stop()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MemoryRecorder:
    """A :class:`Recorder` keeping payloads in memory; :meth:`data` gives the same
    :class:`LogData` :func:`read_log` would give for the same run. With ``live`` it also
    serves every message live (a server-only :class:`McapRecorder`, closed with it)."""

    def __init__(self, meta: RunMeta | None = None, live: LiveOptions | None = None) -> None:
        self.meta = meta if meta is not None else RunMeta(seed=None)
        self._messages: dict[str, list[dict[str, Any]]] = {}
        self._times: dict[str, list[int]] = {}
        self._closed = False
        self.live = McapRecorder(None, self.meta, live=live) if live is not None else None

    def record(self, topic: str, t_s: float, payload: dict[str, Any]) -> None:
        """Append ``payload`` to ``topic``; raises RuntimeError once closed."""
        if self._closed:
            raise RuntimeError("MemoryRecorder: record() after close()")
        self._messages.setdefault(topic, []).append(payload)
        self._times.setdefault(topic, []).append(time_ns(t_s))
        if self.live is not None:
            self.live.record(topic, t_s, payload)

    def close(self) -> None:
        """Mark the recording finished (and stop the live server); idempotent."""
        self._closed = True
        if self.live is not None:
            self.live.close()

    def data(self) -> LogData:
        """The recording so far as :class:`LogData` (lists are shared, not copied)."""
        return LogData(
            path=None, messages=dict(self._messages),
            log_time_ns={k: np.asarray(v, dtype=np.int64) for k, v in self._times.items()},
            schemas={k: topic_schema(k)[0] for k in self._messages},
            metadata={METADATA_NAME: self.meta.to_strings()},
            finished=self._closed, stop_reason="")


# ----------------------------------------------------------------------------- encoders


def encode_tactile(s: TactileSample) -> dict[str, Any]:
    """``/tactile`` payload of a sample."""
    return {"t_s": s.t_s, "seq": s.seq, "fsr_n": s.fsr_n, "bend_rad": s.bend_rad,
            "joint_rad": s.joint_rad}


def encode_contact(c: Contact) -> dict[str, Any]:
    """``/contacts`` payload of a contact."""
    return {"t_s": c.t_s, "x_m": c.x_m, "y_m": c.y_m, "rx_m": c.rx_m, "ry_m": c.ry_m,
            "bearing_rad": c.bearing_rad, "force_n": c.force_n, "bend_rad": c.bend_rad,
            "joint_rad": c.joint_rad}


def encode_odom(s: RobotState) -> dict[str, Any]:
    """``/odom`` payload of a robot state (the believed pose and velocities)."""
    return {"t_s": s.t_s, "x_m": s.odom.x_m, "y_m": s.odom.y_m, "yaw_rad": s.odom.yaw_rad,
            "v_mps": s.v_mps, "omega_radps": s.omega_radps, "joint_rad": s.joint_rad,
            "body_contact": bool(s.body_contact)}


def encode_pose(t_s: float, p: Pose2) -> dict[str, Any]:
    """``/true_pose`` payload."""
    return {"t_s": t_s, "x_m": p.x_m, "y_m": p.y_m, "yaw_rad": p.yaw_rad}


def encode_command(t_s: float, c: Command) -> dict[str, Any]:
    """``/command`` payload."""
    tc = c.tentacle
    return {"t_s": t_s, "v_mps": c.v_mps, "omega_radps": c.omega_radps,
            "tentacle": {"mode": tc.mode.value, "amplitude_rad": tc.amplitude_rad,
                         "rate_hz": tc.rate_hz, "centre_rad": tc.centre_rad}}


RAY_DECIMALS = 5


def _rounded(a: Any) -> list[float]:
    return np.round(np.asarray(a, dtype=np.float64).ravel(), RAY_DECIMALS).tolist()


def encode_rays(t_s: float, ray_eval: Any, cost: Any, chosen: int | None,
                yaw_rad: float | None = None) -> dict[str, Any]:
    """``/rays`` payload from a :class:`tacplan.maps.world.RayEval`, the per-ray cost, the
    chosen ray index (None → -1) and the body yaw the rays were cast from (default
    ``wrap(headings_rad[0] − rel_headings_rad[0])``; world heading = ``yaw_rad +
    rel_headings_rad``). Arrays are rounded to ``RAY_DECIMALS`` (1e-5 m, rad, cost
    units): JSON float text is the recorder's main cost, and rounding halves it."""
    if yaw_rad is None:
        h, r = np.ravel(ray_eval.headings_rad), np.ravel(ray_eval.rel_headings_rad)
        yaw_rad = wrap_angle(float(h[0] - r[0])) if len(h) and len(r) else 0.0
    return {"t_s": t_s, "yaw_rad": yaw_rad,
            "rel_headings_rad": _rounded(ray_eval.rel_headings_rad),
            "d_free_m": _rounded(ray_eval.d_free_m), "j_mem": _rounded(ray_eval.j_mem),
            "tau": _rounded(ray_eval.terrain.tau), "cost": _rounded(cost),
            "chosen": -1 if chosen is None else int(chosen)}


def encode_grid(t_s: float, geometry: Any, layers: Mapping[str, np.ndarray],
                frame_id: str = "odom") -> dict[str, Any]:
    """A ``foxglove.Grid`` JSON payload: float32 little-endian layers, interleaved per cell.

    ``geometry`` is a :class:`tacplan.maps.grid.GridGeometry`; each layer is ``(ny, nx)``
    indexed ``[iy, ix]`` — Foxglove's row-major order from the grid's lower-left corner,
    which sits at the geometry's origin. Raises ValueError on a shape mismatch.
    """
    names = list(layers)
    if not names:
        raise ValueError("encode_grid: no layers")
    stack = np.empty((geometry.ny, geometry.nx, len(names)), dtype="<f4")
    for k, name in enumerate(names):
        a = np.asarray(layers[name])
        if a.shape != (geometry.ny, geometry.nx):
            raise ValueError(f"encode_grid: layer {name!r} has shape {a.shape}, "
                             f"expected {(geometry.ny, geometry.nx)}")
        stack[:, :, k] = a
    ns = time_ns(t_s)
    cell = 4 * len(names)
    return {
        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
        "frame_id": frame_id,
        "pose": {"position": {"x": geometry.origin_x_m, "y": geometry.origin_y_m, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "column_count": geometry.nx,
        "cell_size": {"x": geometry.resolution_m, "y": geometry.resolution_m},
        "row_stride": cell * geometry.nx,
        "cell_stride": cell,
        "fields": [{"name": n, "offset": 4 * k, "type": FOXGLOVE_FLOAT32}
                   for k, n in enumerate(names)],
        "data": base64.b64encode(stack.tobytes()).decode("ascii"),
    }


@dataclass(frozen=True, slots=True, eq=False)
class GridSnapshot:
    """A decoded ``foxglove.Grid``: time (s), lower-left corner (m), cell size (m), layers
    ``(ny, nx)`` float32 by field name."""

    t_s: float
    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    layers: dict[str, np.ndarray]


def decode_grid(msg: Mapping[str, Any]) -> GridSnapshot:
    """Decode a ``foxglove.Grid`` payload written by :func:`encode_grid` (float32 fields).

    Raises ValueError for other field types or inconsistent strides.
    """
    raw = base64.b64decode(msg["data"])
    nx, cell, row = int(msg["column_count"]), int(msg["cell_stride"]), int(msg["row_stride"])
    if nx < 1 or row != nx * cell or len(raw) % row:
        raise ValueError(f"foxglove.Grid: inconsistent strides (nx={nx}, cell={cell}, "
                         f"row={row}, {len(raw)} bytes)")
    ny = len(raw) // row
    u8 = np.frombuffer(raw, dtype=np.uint8).reshape(ny, nx, cell)
    layers = {}
    for f in msg["fields"]:
        if int(f["type"]) != FOXGLOVE_FLOAT32:
            raise ValueError(f"foxglove.Grid field {f['name']!r}: type {f['type']} is not "
                             "FLOAT32")
        off = int(f["offset"])
        layers[f["name"]] = np.ascontiguousarray(u8[:, :, off:off + 4]).view("<f4")[:, :, 0]
    ts = msg["timestamp"]
    pos = msg["pose"]["position"]
    return GridSnapshot(ts["sec"] + ts["nsec"] * 1e-9, float(pos["x"]), float(pos["y"]),
                        float(msg["cell_size"]["x"]), layers)


@dataclass(frozen=True, slots=True)
class RecordOptions:
    """What :class:`RunRecorder` records: ``/rays`` every ``rays_every_n`` calls (0 = never),
    ``/memory`` at most once per ``memory_period_s`` (0 = every call; negative = never),
    the operator's robot scene and pose (:mod:`tacplan.live`) at most once per
    ``scene_period_s`` and ``/occupancy`` with each ``/memory`` (negative: no operator
    topics at all)."""

    rays_every_n: int = 1
    memory_period_s: float = 1.0
    scene_period_s: float = 0.1


class RunRecorder:
    """The typed front end of a :class:`Recorder` used by the run loop, one method per topic.

    It converts value types to payloads (``encode_*``), decimates ``/rays`` and rate-limits
    ``/memory``. It adds no state of its own beyond those counters. ``operator`` writes
    the operator topics (:class:`~tacplan.live.OperatorView`, rate-limited by
    ``options.scene_period_s``).
    """

    def __init__(self, recorder: Recorder, options: RecordOptions = RecordOptions()) -> None:
        self.recorder = recorder
        self.options = options
        self._ray_calls = 0
        self._last_grid_s = -math.inf
        self.operator = OperatorView(recorder.record, options.scene_period_s)

    def tactile(self, samples: Iterable[TactileSample]) -> None:
        """Record each sample on ``/tactile`` at its own time."""
        rec = self.recorder.record
        for s in samples:
            rec("/tactile", s.t_s, encode_tactile(s))

    def contacts(self, contacts: Iterable[Contact]) -> None:
        """Record each contact on ``/contacts``."""
        rec = self.recorder.record
        for c in contacts:
            rec("/contacts", c.t_s, encode_contact(c))

    def state(self, s: RobotState) -> None:
        """Record ``/odom`` and, when known, ``/true_pose``."""
        self.recorder.record("/odom", s.t_s, encode_odom(s))
        if s.true_pose is not None:
            self.recorder.record("/true_pose", s.t_s, encode_pose(s.t_s, s.true_pose))

    def command(self, t_s: float, c: Command) -> None:
        """Record the issued command on ``/command``."""
        self.recorder.record("/command", t_s, encode_command(t_s, c))

    def reference_command(self, t_s: float, v_mps: float, omega_radps: float) -> None:
        """Record the reference follower's command on ``/reference_command``."""
        self.recorder.record("/reference_command", t_s,
                             {"t_s": t_s, "v_mps": v_mps, "omega_radps": omega_radps})

    def rays(self, t_s: float, ray_eval: Any, cost: Any, chosen: int | None,
             yaw_rad: float | None = None) -> None:
        """Record ``/rays`` on every ``rays_every_n``-th call (the first call included);
        ``yaw_rad`` is the body yaw the rays were cast from."""
        n = self.options.rays_every_n
        k = self._ray_calls
        self._ray_calls += 1
        if n > 0 and k % n == 0:
            self.recorder.record("/rays", t_s,
                                 encode_rays(t_s, ray_eval, cost, chosen, yaw_rad))

    def memory(self, t_s: float, geometry: Any, memory: np.ndarray,
               occupancy: np.ndarray | None = None, force: bool = False) -> bool:
        """Record a ``/memory`` grid (layers ``memory`` and optionally ``occupancy``
        probability) if ``memory_period_s`` has passed since the last one, or ``force``.
        Returns whether it was recorded (so callers skip building grids otherwise)."""
        period = self.options.memory_period_s
        if not force and (period < 0 or t_s - self._last_grid_s < period):
            return False
        layers = {"memory": memory}
        if occupancy is not None:
            layers["occupancy"] = occupancy
        self.recorder.record("/memory", t_s, encode_grid(t_s, geometry, layers))
        self._last_grid_s = t_s
        return True

    def memory_due(self, t_s: float) -> bool:
        """Whether :meth:`memory` would record at ``t_s``."""
        period = self.options.memory_period_s
        return period >= 0 and t_s - self._last_grid_s >= period

    def fault(self, t_s: float, kind: str, detail: str = "") -> None:
        """Record a fault (``stuck``, ``body_collision``, ``left_course``, ``exception``…)."""
        self.recorder.record("/faults", t_s, {"t_s": t_s, "kind": kind, "detail": detail})

    def event(self, t_s: float, kind: str, detail: str = "") -> None:
        """Record an event (``start``, ``repetition``, ``finish``, ``replan``…)."""
        self.recorder.record("/events", t_s, {"t_s": t_s, "kind": kind, "detail": detail})

    def speed_limit(self, t_s: float, s: SpeedLimit) -> None:
        """Record the binding speed limit on ``/speed_limit``."""
        self.recorder.record("/speed_limit", t_s, {"t_s": t_s, "v_max_mps": s.v_max_mps,
                                                   "source": s.source, "reason": s.reason})

    def path(self, t_s: float, p: Path) -> None:
        """Record a global path on ``/path``."""
        self.recorder.record("/path", t_s, {"t_s": t_s, "points": p.points.tolist()})

    def tick(self, t_s: float, duration_ns: int, cpu_s: float, wall_s: float) -> None:
        """Record the tick's timing: ``perf_counter_ns`` duration measured inside the tick,
        ``time.process_time()`` and ``time.perf_counter()`` at its end."""
        self.recorder.record("/tick", t_s, {"t_s": t_s, "duration_ns": int(duration_ns),
                                            "cpu_s": cpu_s, "wall_s": wall_s})

    def route(self, t_s: float, progress_m: float, repetitions: int, lateral_error_m: float,
              left_course: bool) -> None:
        """Record the route tracker's status on ``/route``."""
        self.recorder.record("/route", t_s, {
            "t_s": t_s, "progress_m": progress_m, "repetitions": int(repetitions),
            "lateral_error_m": lateral_error_m, "left_course": bool(left_course)})

    def tt(self, t_s: float, tt_m: float, tt_lower_m: float) -> None:
        """Record tactile traversability on ``/tt``: the latest ``T_s`` and the running bound
        (m, :class:`tacplan.experiments.metrics.RouteTT`); ``-inf`` (unreachable) and any
        non-finite value are written as JSON ``null`` (read back as NaN)."""
        self.recorder.record("/tt", t_s, {
            "t_s": t_s, "tt_m": float(tt_m) if math.isfinite(tt_m) else None,
            "tt_lower_m": float(tt_lower_m) if math.isfinite(tt_lower_m) else None})

    def close(self) -> None:
        """Close the underlying recorder."""
        self.recorder.close()


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True, slots=True, eq=False)
class LogData:
    """A run's recording: JSON payloads by topic (in recording order), their log times
    (int64 ns), schema names, metadata records by name, and whether the file was finished
    (``stop_reason`` says why reading stopped early for an unfinished one)."""

    path: str | None
    messages: dict[str, list[dict[str, Any]]]
    log_time_ns: dict[str, np.ndarray]
    schemas: dict[str, str]
    metadata: dict[str, dict[str, str]]
    finished: bool
    stop_reason: str = ""

    @property
    def topics(self) -> list[str]:
        """Topics with at least one message, sorted."""
        return sorted(k for k, v in self.messages.items() if v)

    def count(self, topic: str) -> int:
        """Number of messages on ``topic`` (0 if absent)."""
        return len(self.messages.get(topic, ()))

    def column(self, topic: str, key: str, dtype: Any = np.float64) -> np.ndarray:
        """One payload field of every message on ``topic`` as an array (empty if absent).

        Raises KeyError naming the topic if a message lacks ``key``."""
        msgs = self.messages.get(topic, [])
        try:
            return np.asarray([m[key] for m in msgs], dtype=dtype)
        except KeyError:
            raise KeyError(f"{self.path or '<memory>'}: a {topic} message lacks {key!r}") \
                from None

    def meta(self) -> RunMeta | None:
        """The run metadata, if the log has the ``tacplan.run`` record."""
        d = self.metadata.get(METADATA_NAME)
        return RunMeta.from_strings(d) if d is not None else None

    def duration_s(self) -> float:
        """Last minus first log time over all topics (s); 0 when empty."""
        ts = [a for a in self.log_time_ns.values() if len(a)]
        if not ts:
            return 0.0
        return (max(int(a.max()) for a in ts) - min(int(a.min()) for a in ts)) * 1e-9

    def tactile_samples(self) -> list[TactileSample]:
        """``/tactile`` as value types."""
        return [TactileSample(m["t_s"], m["seq"], m["fsr_n"], m["bend_rad"], m["joint_rad"])
                for m in self.messages.get("/tactile", [])]

    def contacts(self) -> list[Contact]:
        """``/contacts`` as value types."""
        return [Contact(m["t_s"], m["x_m"], m["y_m"], m["rx_m"], m["ry_m"], m["bearing_rad"],
                        m["force_n"], m["bend_rad"], m["joint_rad"])
                for m in self.messages.get("/contacts", [])]

    def poses(self, topic: str = "/true_pose") -> np.ndarray:
        """``(N, 4)`` array ``t_s, x_m, y_m, yaw_rad`` of ``/true_pose`` or ``/odom``."""
        msgs = self.messages.get(topic, [])
        return np.asarray([(m["t_s"], m["x_m"], m["y_m"], m["yaw_rad"]) for m in msgs],
                          dtype=np.float64).reshape(-1, 4)

    def grids(self, topic: str = "/memory") -> list[GridSnapshot]:
        """The decoded grid snapshots of ``topic``."""
        return [decode_grid(m) for m in self.messages.get(topic, [])]


@dataclass(frozen=True, slots=True)
class _Scan:
    finished: bool
    stop_reason: str
    messages: int
    chunks: int


def _check_mcap(path: FsPath) -> None:
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not an MCAP log") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    if head != MCAP_MAGIC:
        what = "empty file" if not head else "no MCAP magic at the start"
        raise InputError(f"{path}: not an MCAP log ({what})")


def _scan(path: FsPath, on_schema: Callable[[Any], None], on_channel: Callable[[Any], None],
          on_message: Callable[[Any], None], on_metadata: Callable[[Any], None]) -> _Scan:
    """Read ``path`` record by record (the stream reader), calling back per record.

    Chunks are validated by CRC and yielded only when complete, so an unfinished file gives
    every complete chunk and stops at the first unreadable record.
    """
    from mcap import records as r
    from mcap.stream_reader import StreamReader, breakup_chunk

    _check_mcap(path)
    n_msg = n_chunk = 0
    finished = False
    reason = ""
    with open(path, "rb") as f:
        it = iter(StreamReader(f, emit_chunks=True, record_size_limit=1 << 31).records)
        while True:
            try:
                rec = next(it)
                inner = (breakup_chunk(rec, validate_crc=True) if isinstance(rec, r.Chunk)
                         else [rec])
            except StopIteration:
                break
            except Exception as exc:  # an unreadable record ends the data
                reason = f"{type(exc).__name__}: {exc}"
                break
            if isinstance(rec, r.Chunk):
                n_chunk += 1
            for x in inner:
                if isinstance(x, r.Message):
                    n_msg += 1
                    on_message(x)
                elif isinstance(x, r.Channel):
                    on_channel(x)
                elif isinstance(x, r.Schema):
                    on_schema(x)
                elif isinstance(x, r.Metadata):
                    on_metadata(x)
                elif isinstance(x, r.Footer):
                    finished = True
    if not finished and not reason:
        reason = "no footer"
    return _Scan(finished, reason, n_msg, n_chunk)


def read_log(path: str | os.PathLike, topics: Sequence[str] | None = None,
             allow_unfinished: bool = True) -> LogData:
    """Read a tacplan MCAP log: every JSON message (optionally only ``topics``), metadata.

    An unfinished file (writer killed) is read up to its last complete chunk with a warning
    when ``allow_unfinished``; otherwise it raises InputError saying how to recover it.
    Raises :class:`InputError` naming the file for a missing, non-MCAP or undecodable file.
    """
    p = FsPath(path)
    chan_topic: dict[int, str] = {}
    chan_schema: dict[int, int] = {}
    schema_names: dict[int, str] = {}
    messages: dict[str, list[dict[str, Any]]] = {}
    times: dict[str, list[int]] = {}
    schemas: dict[str, str] = {}
    metadata: dict[str, dict[str, str]] = {}
    want = None if topics is None else set(topics)
    loads = json.loads

    def on_schema(s: Any) -> None:
        schema_names[s.id] = s.name

    def on_channel(c: Any) -> None:
        chan_topic[c.id] = c.topic
        chan_schema[c.id] = c.schema_id
        if c.message_encoding != "json":
            raise InputError(f"{p}: topic {c.topic} has message encoding "
                             f"{c.message_encoding!r}, not json (not a tacplan log?)")

    def on_message(m: Any) -> None:
        topic = chan_topic.get(m.channel_id)
        if topic is None or (want is not None and topic not in want):
            return
        try:
            payload = loads(m.data)
        except ValueError as exc:
            raise InputError(f"{p}: a {topic} message is not JSON ({exc})") from None
        lst = messages.get(topic)
        if lst is None:
            lst = messages[topic] = []
            times[topic] = []
            schemas[topic] = schema_names.get(chan_schema.get(m.channel_id, 0), "")
        lst.append(payload)
        times[topic].append(m.log_time)

    def on_metadata(md: Any) -> None:
        metadata[md.name] = dict(md.metadata)

    scan = _scan(p, on_schema, on_channel, on_message, on_metadata)
    if not scan.finished:
        if not allow_unfinished:
            raise InputError(f"{p}: the log is unfinished (its writer was killed?; "
                             f"{scan.stop_reason}); run `tacplan logs recover {p}`")
        log.warning("%s: unfinished log (%s); read the %d messages of its %d complete "
                    "chunks — `tacplan logs recover %s` writes a finished copy", p,
                    scan.stop_reason, scan.messages, scan.chunks, p)
    return LogData(str(p), messages,
                   {k: np.asarray(v, dtype=np.int64) for k, v in times.items()},
                   schemas, metadata, scan.finished, scan.stop_reason)


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic of a log: schema name, message count, first/last log time (s), rate (Hz,
    ``(n − 1)/(last − first)``, None below two messages or zero span)."""

    topic: str
    schema: str
    count: int
    first_s: float
    last_s: float
    rate_hz: float | None


@dataclass(frozen=True, slots=True)
class LogInfo:
    """What ``tacplan logs info`` shows: topics, total messages, duration (s), metadata,
    whether the file was finished and why reading stopped if not, file size (bytes)."""

    path: str
    topics: tuple[TopicInfo, ...]
    messages: int
    chunks: int
    duration_s: float
    metadata: dict[str, dict[str, str]]
    finished: bool
    stop_reason: str
    size_bytes: int


def log_info(path: str | os.PathLike) -> LogInfo:
    """Summarise a log without decoding payloads (unfinished files included).

    Raises :class:`InputError` naming the file for a missing or non-MCAP file."""
    p = FsPath(path)
    chan: dict[int, tuple[str, int]] = {}
    names: dict[int, str] = {}
    stats: dict[int, list[int]] = {}
    metadata: dict[str, dict[str, str]] = {}

    def on_message(m: Any) -> None:
        s = stats.get(m.channel_id)
        if s is None:
            stats[m.channel_id] = [1, m.log_time, m.log_time]
        else:
            s[0] += 1
            s[1] = min(s[1], m.log_time)
            s[2] = max(s[2], m.log_time)

    scan = _scan(p, lambda s: names.__setitem__(s.id, s.name),
                 lambda c: chan.__setitem__(c.id, (c.topic, c.schema_id)), on_message,
                 lambda md: metadata.__setitem__(md.name, dict(md.metadata)))
    infos = []
    for cid, (n, t0, t1) in stats.items():
        topic, sid = chan.get(cid, (f"<channel {cid}>", 0))
        span = (t1 - t0) * 1e-9
        infos.append(TopicInfo(topic, names.get(sid, ""), n, t0 * 1e-9, t1 * 1e-9,
                               (n - 1) / span if n > 1 and span > 0 else None))
    infos.sort(key=lambda t: t.topic)
    duration = (max(t.last_s for t in infos) - min(t.first_s for t in infos)) if infos else 0.0
    return LogInfo(str(p), tuple(infos), scan.messages, scan.chunks, duration, metadata,
                   scan.finished, scan.stop_reason, p.stat().st_size)


@dataclass(frozen=True, slots=True)
class RecoveryReport:
    """What :func:`recover` did: output path, messages kept, complete chunks read, whether
    the input was already finished, why reading stopped, messages dropped (no channel)."""

    out: str
    messages: int
    chunks: int
    input_finished: bool
    stop_reason: str
    dropped: int


def recovered_name(path: str | os.PathLike) -> FsPath:
    """The default output of :func:`recover`: ``run.mcap`` → ``run.recovered.mcap``."""
    p = FsPath(path)
    stem = p.name[:-5] if p.name.endswith(".mcap") else p.name
    return p.with_name(f"{stem}.recovered.mcap")


def recover(path: str | os.PathLike, out: str | os.PathLike | None = None,
            chunk_size_bytes: int = 1 << 20) -> RecoveryReport:
    """Rebuild a finished, indexed MCAP from a log whose writer was killed.

    Reads the input with the stream reader (every complete, CRC-valid chunk; the open chunk
    of a killed writer is lost), copies schemas, channels, messages (log/publish time,
    sequence, data) and metadata records into a new file written with PyPI ``mcap``
    (zstd chunks, summary, indexes), atomically (temporary sibling, then rename). ``out``
    defaults to :func:`recovered_name`. Raises :class:`InputError` for a missing or
    non-MCAP input, or ``out`` equal to the input.
    """
    from mcap.writer import CompressionType, Writer

    src = FsPath(path)
    dst = FsPath(out) if out is not None else recovered_name(src)
    _check_mcap(src)
    if dst.resolve() == src.resolve():
        raise InputError(f"{src}: --out must differ from the input")
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    sid_map: dict[int, int] = {}
    cid_map: dict[int, int] = {}
    dropped = 0
    with atomic_open(dst, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size_bytes, compression=CompressionType.ZSTD)
        w.start(profile=PROFILE, library=f"tacplan {__version__} recover")

        def on_channel(c: Any) -> None:
            channels[c.id] = c

        def out_channel(cid: int) -> int | None:
            if cid in cid_map:
                return cid_map[cid]
            c = channels.get(cid)
            if c is None:
                return None
            sid = 0
            if c.schema_id:
                if c.schema_id not in sid_map:
                    s = schemas.get(c.schema_id)
                    if s is None:
                        return None
                    sid_map[c.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                sid = sid_map[c.schema_id]
            cid_map[cid] = w.register_channel(c.topic, c.message_encoding, sid,
                                              dict(c.metadata))
            return cid_map[cid]

        def on_message(m: Any) -> None:
            nonlocal dropped
            cid = out_channel(m.channel_id)
            if cid is None:
                dropped += 1
                return
            w.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)

        scan = _scan(src, lambda s: schemas.__setitem__(s.id, s), on_channel, on_message,
                     lambda md: w.add_metadata(md.name, dict(md.metadata)))
        w.finish()
    kept = scan.messages - dropped
    log.info("%s: recovered %d messages from %d chunks into %s", src, kept, scan.chunks, dst)
    return RecoveryReport(str(dst), kept, scan.chunks, scan.finished, scan.stop_reason,
                          dropped)
