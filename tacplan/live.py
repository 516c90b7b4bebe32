"""The operator's live view: Foxglove WebSocket server, pacing, and the operator topics.

A live run serves its recording over the Foxglove WebSocket protocol (v1 messages; the
foxglove-sdk 0.30 negotiates it as subprotocol ``foxglove.sdk.v1``): the server is a second
sink on the same ``foxglove.Context`` as the run's MCAP writer
(:class:`tacplan.logs.McapRecorder`), so every message goes to the file and to connected
clients alike and a recorded run replays in Foxglove as it looked live. Without a log file
the context holds the server only.

This module holds what the logs layer needs for that and imports nothing of tacplan above
``types``/``errors``: :class:`LiveOptions` (host, port, pacing), :func:`start_server`
(port taken → :class:`~tacplan.errors.InputError` naming it), :class:`Pacer` (holds the run
loop to ``speed`` × real time), and the operator topics — JSON payloads under Foxglove's
well-known schema names, so Foxglove's 3D panel draws them — with :class:`OperatorView`,
their rate-limited encoder (owned by :class:`tacplan.logs.RunRecorder`).

Operator topics (frame ``odom``; positions in metres; beside the ``tacplan.*`` topics,
which are unchanged):

================== ===================== ================================================
topic              schema                what, when
================== ===================== ================================================
/scene/robot       foxglove.SceneUpdate  entity ``robot``: the body footprint (cube,
                                         red while the body touches), the tentacle arm
                                         (line mount → tip, tip sphere) and a text with
                                         the gate's speed limit; every ``period_s``
/pose              foxglove.PoseInFrame  the believed (odometry) body pose; every
                                         ``period_s``
/scene/contacts    foxglove.SceneUpdate  one entity ``contacts/<k>`` per batch of new
                                         contacts (spheres, kept: lifetime 0); every
                                         ``period_s`` when there are new ones
/global_path       foxglove.PosesInFrame the global path (heading along each segment); at
                                         each new path and again with every grid, so a
                                         client that joins late sees it
/scene/frontiers   foxglove.SceneUpdate  entity ``frontiers``: the explore frontiers
                                         (spheres, size ∝ √gain) and the chosen goal
                                         (green cube); each time they are searched
/occupancy         foxglove.Grid         occupancy probability as one UINT8 field
                                         ``occupancy_pct`` (0–100); with ``/memory``
================== ===================== ================================================
"""

from __future__ import annotations

import base64
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tacplan.errors import InputError
from tacplan.types import Contact, Path, Pose2, SpeedLimit

FRAME_ID = "odom"
#: The robot's body frame, published in ``odom`` on ``/tf``.
BODY_FRAME_ID = "base_link"
FOXGLOVE_UINT8 = 1  # foxglove.NumericType.UINT8

# ----------------------------------------------------------------------------- options


@dataclass(frozen=True, slots=True)
class LiveOptions:
    """Serve a run live: bind ``host:port`` (``port = 0``: any free port) and pace the run
    at ``speed`` simulated seconds per wall second (1 = real time; 0 = unpaced, as fast as
    the simulator goes). ``announce(url)`` is called with the ``ws://`` URL once the server
    listens (the CLI prints it)."""

    host: str = "127.0.0.1"
    port: int = 8765
    speed: float = 1.0
    announce: Callable[[str], None] | None = field(default=None, compare=False)

    def check(self) -> None:
        """Raise InputError naming the option when a value is unusable."""
        if not 0 <= self.port <= 65535:
            raise InputError(f"--port {self.port}: must be in 0..65535 (0: any free port)")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise InputError(f"--live-speed {self.speed}: must be a finite number >= 0 "
                             "(1 = real time, 0 = unpaced)")
        if not self.host:
            raise InputError("--live-host: must not be empty")


def start_server(context: Any, options: LiveOptions) -> Any:
    """Start the foxglove-sdk WebSocket server on ``context`` (a ``foxglove.Context``) and
    announce its URL; returns the ``foxglove.WebSocketServer`` (``.port``, ``.stop()``).

    Raises :class:`InputError` naming host and port when it cannot bind."""
    import foxglove

    options.check()
    try:
        server = foxglove.start_server(name="tacplan", host=options.host, port=options.port,
                                       context=context)
    except RuntimeError as exc:  # FoxgloveError: Failed to bind port: Address already in use
        raise InputError(f"--port {options.port}: cannot serve the live view on "
                         f"{options.host}:{options.port} ({exc}); choose another --port "
                         "(0: any free port)") from None
    if options.announce is not None:
        options.announce(url(options.host, server.port))
    return server


def url(host: str, port: int) -> str:
    """The ``ws://`` URL Foxglove opens (IPv6 hosts bracketed)."""
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


class Pacer:
    """Holds a loop to ``speed`` × real time: :meth:`wait` sleeps until the wall clock has
    caught up with the simulated time since the first call. A loop that falls more than
    ``max_lag_s`` behind (a slow tick, a pause) is re-anchored rather than replayed in a
    burst. ``speed <= 0``: never waits."""

    def __init__(self, speed: float, max_lag_s: float = 0.5,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.speed = speed
        self.max_lag_s = max_lag_s
        self._clock = clock
        self._sleep = sleep
        self._anchor: tuple[float, float] | None = None  # (sim t_s, wall s)

    def wait(self, t_s: float) -> None:
        """Sleep until wall time reaches the anchor + ``(t_s − t_anchor) / speed``."""
        if self.speed <= 0:
            return
        now = self._clock()
        if self._anchor is None:
            self._anchor = (t_s, now)
            return
        due = self._anchor[1] + (t_s - self._anchor[0]) / self.speed
        if due > now:
            self._sleep(due - now)
        elif now - due > self.max_lag_s:
            self._anchor = (t_s, now)


# ----------------------------------------------------------------------------- schemas
# JSON schemas under Foxglove's well-known names (docs.foxglove.dev/docs/sdk/schemas): the
# fields tacplan writes. Foxglove picks its renderer by the schema name.

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}


def _o(title: str, **props: Any) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props, "required": list(props)}


def _arr(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


_TIME = _o("time", sec=_INT, nsec=_INT)
_VEC3 = _o("foxglove.Vector3", x=_NUM, y=_NUM, z=_NUM)
_POINT3 = _o("foxglove.Point3", x=_NUM, y=_NUM, z=_NUM)
_QUAT = _o("foxglove.Quaternion", x=_NUM, y=_NUM, z=_NUM, w=_NUM)
_COLOR = _o("foxglove.Color", r=_NUM, g=_NUM, b=_NUM, a=_NUM)
_POSE = _o("foxglove.Pose", position=_VEC3, orientation=_QUAT)
_CUBE = _o("foxglove.CubePrimitive", pose=_POSE, size=_VEC3, color=_COLOR)
_SPHERE = _o("foxglove.SpherePrimitive", pose=_POSE, size=_VEC3, color=_COLOR)
_LINE = _o("foxglove.LinePrimitive", type=_INT, pose=_POSE, thickness=_NUM,
           scale_invariant=_BOOL, points=_arr(_POINT3), color=_COLOR, colors=_arr(_COLOR),
           indices=_arr(_INT))
_TEXT = _o("foxglove.TextPrimitive", pose=_POSE, billboard=_BOOL, font_size=_NUM,
           scale_invariant=_BOOL, color=_COLOR, text=_STR)
_ANY = {"type": "object"}  # primitives tacplan does not draw (always empty lists)
_ENTITY = _o("foxglove.SceneEntity", timestamp=_TIME, frame_id=_STR, id=_STR,
             lifetime=_o("duration", sec=_INT, nsec=_INT), frame_locked=_BOOL,
             metadata=_arr(_o("foxglove.KeyValuePair", key=_STR, value=_STR)),
             arrows=_arr(_ANY), cubes=_arr(_CUBE), spheres=_arr(_SPHERE),
             cylinders=_arr(_ANY), lines=_arr(_LINE), triangles=_arr(_ANY),
             texts=_arr(_TEXT), models=_arr(_ANY))
SCENE_UPDATE_SCHEMA = _o(
    "foxglove.SceneUpdate",
    deletions=_arr(_o("foxglove.SceneEntityDeletion", timestamp=_TIME, type=_INT, id=_STR)),
    entities=_arr(_ENTITY))
POSE_IN_FRAME_SCHEMA = _o("foxglove.PoseInFrame", timestamp=_TIME, frame_id=_STR, pose=_POSE)
FRAME_TRANSFORM_SCHEMA = _o("foxglove.FrameTransform", timestamp=_TIME,
                            parent_frame_id=_STR, child_frame_id=_STR, translation=_VEC3,
                            rotation=_QUAT)
POSES_IN_FRAME_SCHEMA = _o("foxglove.PosesInFrame", timestamp=_TIME, frame_id=_STR,
                           poses=_arr(_POSE))

#: The operator topics but ``/occupancy`` (a ``foxglove.Grid``, listed in
#: :data:`tacplan.logs.OPERATOR_TOPICS` with the grid schema): topic → (schema name, JSON
#: schema).
SCENE_TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "/scene/robot": ("foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA),
    "/scene/contacts": ("foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA),
    "/scene/frontiers": ("foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA),
    "/pose": ("foxglove.PoseInFrame", POSE_IN_FRAME_SCHEMA),
    "/tf": ("foxglove.FrameTransform", FRAME_TRANSFORM_SCHEMA),
    "/global_path": ("foxglove.PosesInFrame", POSES_IN_FRAME_SCHEMA),
}

# ----------------------------------------------------------------------------- encoders

_DIGITS = 4  # 0.1 mm: plenty for a view, and JSON float text is the payload's bulk


def stamp(t_s: float) -> dict[str, int]:
    """A Foxglove ``time`` of ``t_s`` seconds (ns rounded, ≥ 0)."""
    ns = max(0, round(t_s * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {"x": round(x, _DIGITS), "y": round(y, _DIGITS), "z": round(z, _DIGITS)}


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0) -> dict[str, Any]:
    return {"position": _vec(x, y, z),
            "orientation": {"x": 0.0, "y": 0.0, "z": round(math.sin(0.5 * yaw), 6),
                            "w": round(math.cos(0.5 * yaw), 6)}}


def _rgba(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(t_s: float, eid: str, *, cubes: Sequence[dict] = (), spheres: Sequence[dict] = (),
            lines: Sequence[dict] = (), texts: Sequence[dict] = ()) -> dict[str, Any]:
    """A complete ``foxglove.SceneEntity`` (every primitive list present), lifetime 0
    (kept until replaced by the same id)."""
    return {"timestamp": stamp(t_s), "frame_id": FRAME_ID, "id": eid,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "arrows": [], "cubes": list(cubes), "spheres": list(spheres), "cylinders": [],
            "lines": list(lines), "triangles": [], "texts": list(texts), "models": []}


def _sphere(x: float, y: float, d: float, color: dict[str, float]) -> dict[str, Any]:
    return {"pose": _pose(x, y, 0.0, 0.5 * d), "size": _vec(d, d, d), "color": color}


BODY_HEIGHT_M = 0.1  # drawing only: the footprint cube's height


def robot_scene(t_s: float, pose: Pose2, length_m: float, width_m: float,
                mount_xy: tuple[float, float], tip_xy: tuple[float, float],
                body_contact: bool = False, limit: SpeedLimit | None = None) -> dict[str, Any]:
    """``/scene/robot``: entity ``robot`` — the footprint at ``pose`` (cube, red while
    ``body_contact``), the tentacle from mount to tip (line, tip sphere) and the speed
    limit as text above the body."""
    body = {"pose": _pose(pose.x_m, pose.y_m, pose.yaw_rad, 0.5 * BODY_HEIGHT_M),
            "size": _vec(length_m, width_m, BODY_HEIGHT_M),
            "color": _rgba(0.9, 0.1, 0.1, 0.8) if body_contact else _rgba(0.2, 0.4, 0.9, 0.6)}
    z = BODY_HEIGHT_M
    arm = {"type": 0, "pose": _pose(0.0, 0.0), "thickness": 0.015, "scale_invariant": False,
           "points": [_vec(*mount_xy, z), _vec(*tip_xy, z)], "color": _rgba(1.0, 0.6, 0.0),
           "colors": [], "indices": []}
    texts = []
    if limit is not None:
        why = f" ({limit.reason})" if limit.reason else ""
        texts.append({"pose": _pose(pose.x_m, pose.y_m, 0.0, 2.5 * BODY_HEIGHT_M),
                      "billboard": True, "font_size": 14.0, "scale_invariant": True,
                      "color": _rgba(1.0, 1.0, 1.0),
                      "text": f"v_max {limit.v_max_mps:.2f} m/s {limit.source}{why}"})
    tip = _sphere(tip_xy[0], tip_xy[1], 0.03, _rgba(1.0, 0.6, 0.0))
    tip["pose"]["position"]["z"] = z
    return {"deletions": [], "entities": [_entity(t_s, "robot", cubes=[body], spheres=[tip],
                                                  lines=[arm], texts=texts)]}


def pose_in_frame(t_s: float, pose: Pose2) -> dict[str, Any]:
    """``/pose``: a ``foxglove.PoseInFrame``."""
    return {"timestamp": stamp(t_s), "frame_id": FRAME_ID,
            "pose": _pose(pose.x_m, pose.y_m, pose.yaw_rad)}


def frame_transform(t_s: float, pose: Pose2) -> dict[str, Any]:
    """``/tf``: the body frame :data:`BODY_FRAME_ID` in the ``odom`` frame, a
    ``foxglove.FrameTransform`` (so the 3D panel can follow the robot)."""
    p = _pose(pose.x_m, pose.y_m, pose.yaw_rad)
    return {"timestamp": stamp(t_s), "parent_frame_id": FRAME_ID,
            "child_frame_id": BODY_FRAME_ID, "translation": p["position"],
            "rotation": p["orientation"]}


def poses_in_frame(t_s: float, points: np.ndarray) -> dict[str, Any]:
    """``/global_path``: the ``(N, 2)`` path as a ``foxglove.PosesInFrame``, each pose
    heading along its outgoing segment (the last along the incoming one)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) >= 2:
        d = np.diff(pts, axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0])
        yaw = np.append(yaw, yaw[-1])
    else:
        yaw = np.zeros(len(pts))
    return {"timestamp": stamp(t_s), "frame_id": FRAME_ID,
            "poses": [_pose(float(x), float(y), float(a))
                      for (x, y), a in zip(pts, yaw, strict=True)]}


def contacts_scene(t_s: float, batch: int, contacts: Sequence[Contact]) -> dict[str, Any]:
    """``/scene/contacts``: entity ``contacts/<batch>`` holding a sphere per contact
    (diameter 2–6 cm growing with force up to 20 N)."""
    spheres = [_sphere(c.x_m, c.y_m, 0.02 + 0.04 * min(max(c.force_n, 0.0) / 20.0, 1.0),
                       _rgba(0.95, 0.2, 0.6, 0.9)) for c in contacts]
    return {"deletions": [], "entities": [_entity(t_s, f"contacts/{batch}",
                                                  spheres=spheres)]}


def frontiers_scene(t_s: float, frontiers: Iterable[tuple[float, float, float]],
                    goal: tuple[float, float] | None) -> dict[str, Any]:
    """``/scene/frontiers``: entity ``frontiers`` — a sphere per frontier ``(x_m, y_m,
    gain_m2)`` (diameter 4 cm + √gain/4, capped at 0.3 m) and the goal as a green cube."""
    spheres = [_sphere(x, y, min(0.04 + 0.25 * math.sqrt(max(g, 0.0)), 0.3),
                       _rgba(0.1, 0.8, 0.9, 0.7)) for x, y, g in frontiers]
    cubes = []
    if goal is not None:
        cubes.append({"pose": _pose(goal[0], goal[1], 0.0, 0.05), "size": _vec(0.1, 0.1, 0.1),
                      "color": _rgba(0.1, 0.9, 0.2, 0.9)})
    return {"deletions": [], "entities": [_entity(t_s, "frontiers", spheres=spheres,
                                                  cubes=cubes)]}


def occupancy_grid(t_s: float, geometry: Any, probability: np.ndarray) -> dict[str, Any]:
    """``/occupancy``: a ``foxglove.Grid`` with one UINT8 field ``occupancy_pct`` =
    ``round(100·p)`` per cell. ``geometry`` is a :class:`tacplan.maps.grid.GridGeometry`;
    ``probability`` is ``(ny, nx)`` indexed ``[iy, ix]`` from the lower-left corner at the
    geometry's origin. Raises ValueError on a shape mismatch."""
    p = np.asarray(probability, dtype=np.float64)
    if p.shape != (geometry.ny, geometry.nx):
        raise ValueError(f"occupancy_grid: shape {p.shape}, expected "
                         f"{(geometry.ny, geometry.nx)}")
    pct = np.rint(np.clip(np.nan_to_num(p, nan=0.5), 0.0, 1.0) * 100.0).astype(np.uint8)
    return {
        "timestamp": stamp(t_s), "frame_id": FRAME_ID,
        "pose": {"position": {"x": geometry.origin_x_m, "y": geometry.origin_y_m, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "column_count": geometry.nx,
        "cell_size": {"x": geometry.resolution_m, "y": geometry.resolution_m},
        "row_stride": geometry.nx, "cell_stride": 1,
        "fields": [{"name": "occupancy_pct", "offset": 0, "type": FOXGLOVE_UINT8}],
        "data": base64.b64encode(pct.tobytes()).decode("ascii"),
    }


# ----------------------------------------------------------------------------- the view


class OperatorView:
    """Writes the operator topics through ``record(topic, t_s, payload)`` (a
    :class:`tacplan.logs.Recorder`'s), rate-limited: the robot scene and pose on a fixed
    schedule every ``period_s`` (:meth:`due`; the first tick at or after each due time),
    contacts buffered and flushed with them, a new path at
    once and again with each grid. ``period_s < 0`` disables every operator topic (each
    method is then a no-op)."""

    def __init__(self, record: Callable[[str, float, dict[str, Any]], None],
                 period_s: float = 0.1) -> None:
        self._record = record
        self.period_s = period_s
        self.enabled = period_s >= 0
        self._next_s = -math.inf  # the robot scene's next due time (s)
        self._pending: list[Contact] = []
        self._batches = 0
        self._path: np.ndarray | None = None

    def due(self, t_s: float) -> bool:
        """Whether :meth:`robot` would publish at ``t_s``."""
        return self.enabled and t_s >= self._next_s

    def contacts(self, contacts: Iterable[Contact]) -> None:
        """Buffer new contacts for the next :meth:`robot`."""
        if self.enabled:
            self._pending.extend(contacts)

    def robot(self, t_s: float, pose: Pose2, length_m: float, width_m: float,
              mount_xy: tuple[float, float], tip_xy: tuple[float, float],
              body_contact: bool = False, limit: SpeedLimit | None = None) -> bool:
        """Publish ``/scene/robot``, ``/pose``, ``/tf`` and the buffered contacts if :meth:`due`;
        returns whether it did."""
        if not self.due(t_s):
            return False
        # a fixed schedule (10 Hz stays 10 Hz on an 83 Hz tick), re-based after a gap
        self._next_s = self._next_s + self.period_s if t_s - self._next_s < self.period_s \
            else t_s + self.period_s
        self._record("/scene/robot", t_s, robot_scene(t_s, pose, length_m, width_m,
                                                      mount_xy, tip_xy, body_contact, limit))
        self._record("/pose", t_s, pose_in_frame(t_s, pose))
        self._record("/tf", t_s, frame_transform(t_s, pose))
        if self._pending:
            self._record("/scene/contacts", t_s,
                         contacts_scene(t_s, self._batches, self._pending))
            self._batches += 1
            self._pending = []
        return True

    def path(self, t_s: float, path: Path) -> None:
        """Publish a new global path on ``/global_path`` (and keep it for :meth:`grid`)."""
        if self.enabled:
            self._path = path.points
            self._record("/global_path", t_s, poses_in_frame(t_s, path.points))

    def grid(self, t_s: float, geometry: Any, occupancy_probability: np.ndarray) -> None:
        """Publish ``/occupancy`` and republish the latest path (late joiners see both)."""
        if not self.enabled:
            return
        self._record("/occupancy", t_s, occupancy_grid(t_s, geometry, occupancy_probability))
        if self._path is not None:
            self._record("/global_path", t_s, poses_in_frame(t_s, self._path))

    def frontiers(self, t_s: float, frontiers: Iterable[tuple[float, float, float]],
                  goal: tuple[float, float] | None) -> None:
        """Publish the frontiers ``(x_m, y_m, gain_m2)`` and the goal on
        ``/scene/frontiers``."""
        if self.enabled:
            self._record("/scene/frontiers", t_s, frontiers_scene(t_s, frontiers, goal))
