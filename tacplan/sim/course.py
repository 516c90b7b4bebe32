"""Courses: the data model, the TOML loader and validator, rasterisation, and the
generator of the DHS figure-8 course.

A course is data (``docs/courses.md`` documents every key): zero-thickness walls
(segments), solid obstacles (polygons, circles, boxes), terrain regions, the route (the
centre line, the start line, the repetition rule), the start pose, the lane class, the time
limit, and optional entry/egress regions. The shipped courses live in
``tacplan/sim/courses/*.toml``; a user's file loads the same way through
:func:`load_course`. Errors name the file, the key and the value, e.g.
``"my.toml: [walls][2].start: must be 2 numbers, got [1.0]"`` (array indices are 0-based).

All coordinates are metres in the course (world) frame; angles in files are degrees
(``*_deg``) and radians in the objects.

Raises :class:`tacplan.errors.InputError`.
"""

from __future__ import annotations

import logging
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tacplan.errors import InputError
from tacplan.maps.grid import GridGeometry
from tacplan.sim.geometry import (
    Scene,
    box_polygon,
    point_in_polygon,
    polygon_area,
    polygon_edges,
    polygon_self_intersects,
)
from tacplan.sim.terrain import DEFAULT_EFFECTS, TerrainKind, TerrainMap, TerrainRegion
from tacplan.types import Pose2

log = logging.getLogger(__name__)

_COURSES_PACKAGE = "tacplan.sim"
_COURSES_DIR = "courses"


# --------------------------------------------------------------------------- data model
@dataclass(frozen=True, slots=True)
class Wall:
    """A zero-thickness wall from ``start`` to ``end`` (m, world frame)."""

    start: tuple[float, float]
    end: tuple[float, float]
    name: str = ""


@dataclass(frozen=True, slots=True, eq=False)
class Obstacle:
    """A solid obstacle. ``kind`` is ``polygon``, ``box`` or ``circle``.

    Polygons and boxes carry their outline in ``points`` ((K, 2), counter-clockwise);
    circles carry ``centre`` and ``radius_m`` (``points`` empty). Boxes keep their
    ``centre``, ``size_m`` (length along the box's x, width) and ``yaw_rad`` too.
    """

    kind: str
    name: str
    points: np.ndarray
    centre: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0
    size_m: tuple[float, float] = (0.0, 0.0)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64, copy=True).reshape(-1, 2)
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)

    def contains(self, x_m: float, y_m: float) -> bool:
        """True when the point is inside the obstacle."""
        if self.kind == "circle":
            return math.hypot(x_m - self.centre[0], y_m - self.centre[1]) < self.radius_m
        return bool(point_in_polygon([[x_m, y_m]], self.points)[0])


@dataclass(frozen=True, slots=True)
class Loop:
    """One winding the repetition rule requires: around ``centre`` (m), ``turn`` +1 for
    counter-clockwise, -1 for clockwise."""

    centre: tuple[float, float]
    turn: int
    name: str = ""


@dataclass(frozen=True, slots=True, eq=False)
class Route:
    """The course's route.

    ``centre_line`` (N, 2) waypoints in the direction of travel; ``closed`` routes repeat
    (the last point joins the first). ``start_line`` (2, 2) is the line a repetition ends
    by crossing in the direction of travel; ``finish_line`` (open routes) is the line that
    completes the traverse. ``loops`` lists the windings a repetition needs (the DHS
    figure-8: both pylons, in opposite directions). ``max_deviation_m``: the robot centre
    farther than this from the centre line has left the course.
    """

    centre_line: np.ndarray
    closed: bool
    start_line: np.ndarray
    finish_line: np.ndarray | None
    loops: tuple[Loop, ...]
    max_deviation_m: float

    def __post_init__(self) -> None:
        for name in ("centre_line", "start_line", "finish_line"):
            v = getattr(self, name)
            if v is None:
                continue
            arr = np.array(v, dtype=np.float64, copy=True).reshape(-1, 2)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def length_m(self) -> float:
        """Centre-line length (m), including the closing segment of a closed route."""
        pts = self.centre_line
        if self.closed:
            pts = np.vstack([pts, pts[:1]])
        return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


@dataclass(frozen=True, slots=True, eq=False)
class Course:
    """A course: geometry, terrain, route, start, lane class, time limit.

    ``time_limit_s`` is per repetition (a trial of N repetitions gets N times it).
    ``boundary`` (K, 2) is the area the robot must stay in. ``entry``/``egress`` are
    optional polygons. ``source`` is the file it came from (or ``<generated>``).
    """

    name: str
    description: str
    lane_m: float
    time_limit_s: float
    start: Pose2
    walls: tuple[Wall, ...]
    obstacles: tuple[Obstacle, ...]
    terrain: tuple[TerrainRegion, ...]
    route: Route
    boundary: np.ndarray
    entry: np.ndarray | None = None
    egress: np.ndarray | None = None
    source: str = "<generated>"
    #: The static geometry as a :class:`Scene` (built once, exact queries).
    scene: Scene = field(init=False, repr=False, compare=False)
    #: The terrain lookup (built once).
    terrain_map: TerrainMap = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("boundary", "entry", "egress"):
            v = getattr(self, name)
            if v is None:
                continue
            arr = np.array(v, dtype=np.float64, copy=True).reshape(-1, 2)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        seg_a: list[Any] = []
        seg_b: list[Any] = []
        for w in self.walls:
            seg_a.append(w.start)
            seg_b.append(w.end)
        solids = []
        cc, cr = [], []
        for ob in self.obstacles:
            if ob.kind == "circle":
                cc.append(ob.centre)
                cr.append(ob.radius_m)
            else:
                a, b = polygon_edges(ob.points)
                seg_a.extend(a.tolist())
                seg_b.extend(b.tolist())
                solids.append(ob.points)
        scene = Scene(np.asarray(seg_a, dtype=np.float64).reshape(-1, 2),
                      np.asarray(seg_b, dtype=np.float64).reshape(-1, 2),
                      np.asarray(cc, dtype=np.float64).reshape(-1, 2),
                      np.asarray(cr, dtype=np.float64), tuple(solids))
        object.__setattr__(self, "scene", scene)
        object.__setattr__(self, "terrain_map", TerrainMap(self.terrain))


    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` covering the boundary and all geometry (m)."""
        x0, y0, x1, y1 = self.scene.bounds if (self.scene.n_segments or self.scene.n_circles) \
            else (math.inf, math.inf, -math.inf, -math.inf)
        b = self.boundary
        return (min(x0, float(b[:, 0].min())), min(y0, float(b[:, 1].min())),
                max(x1, float(b[:, 0].max())), max(y1, float(b[:, 1].max())))

    def grid_geometry(self, resolution_m: float, margin_m: float = 0.25) -> GridGeometry:
        """A grid covering :attr:`bounds` plus ``margin_m`` on every side."""
        x0, y0, x1, y1 = self.bounds
        return GridGeometry.from_bounds(x0 - margin_m, y0 - margin_m, x1 + margin_m,
                                        y1 + margin_m, resolution_m)

    def rasterise(self, geom: GridGeometry) -> np.ndarray:
        """The true occupancy map: a bool array ``[iy, ix]`` of ``geom.shape``.

        A cell is occupied when a wall or obstacle edge passes through it (edges sampled
        every quarter cell, so every cell a segment crosses by more than a sliver is
        marked) or when its centre lies inside a solid obstacle.
        """
        occ = np.zeros(geom.shape, dtype=bool)
        flat = occ.reshape(-1)
        scene = self.scene
        step = geom.resolution_m / 4.0
        for a, b in zip(scene.a, scene.b, strict=True):
            n = max(2, math.ceil(float(np.hypot(*(b - a))) / step) + 1)
            t = np.linspace(0.0, 1.0, n)
            pts = a[None] + t[:, None] * (b - a)[None]
            idx, _ = geom.cells_of_points(pts[:, 0], pts[:, 1])
            flat[idx] = True
        for c, r in zip(scene.cc, scene.cr, strict=True):
            n = max(8, math.ceil(2 * math.pi * r / step))
            th = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
            idx, _ = geom.cells_of_points(c[0] + r * np.cos(th), c[1] + r * np.sin(th))
            flat[idx] = True
        for ob in self.obstacles:
            if ob.kind == "circle":
                lo = (ob.centre[0] - ob.radius_m, ob.centre[1] - ob.radius_m)
                hi = (ob.centre[0] + ob.radius_m, ob.centre[1] + ob.radius_m)
            else:
                lo = (float(ob.points[:, 0].min()), float(ob.points[:, 1].min()))
                hi = (float(ob.points[:, 0].max()), float(ob.points[:, 1].max()))
            (ix0, ix1), (iy0, iy1) = (geom.world_to_cell(np.array([lo[0], hi[0]]),
                                                          np.array([lo[1], hi[1]])))
            ix0, iy0 = max(int(ix0), 0), max(int(iy0), 0)
            ix1, iy1 = min(int(ix1), geom.nx - 1), min(int(iy1), geom.ny - 1)
            if ix1 < ix0 or iy1 < iy0:
                continue
            jx, jy = np.meshgrid(np.arange(ix0, ix1 + 1), np.arange(iy0, iy1 + 1))
            cx, cy = geom.cell_centre(jx.ravel(), jy.ravel())
            if ob.kind == "circle":
                inside = np.hypot(cx - ob.centre[0], cy - ob.centre[1]) <= ob.radius_m
            else:
                inside = point_in_polygon(np.column_stack([cx, cy]), ob.points)
            flat[geom.flat(jx.ravel()[inside], jy.ravel()[inside])] = True
        return occ

    def to_toml(self) -> str:
        """The course as TOML text that :func:`load_course` reads back to an equal course."""
        return _CourseWriter(self).text()


# --------------------------------------------------------------------------- validation
class _Table:
    """A TOML table being validated: every read is checked and recorded; leftovers are
    unknown keys."""

    def __init__(self, data: Any, where: str, path: str) -> None:
        self.where = where
        self.path = path
        if not isinstance(data, dict):
            raise InputError(f"{where}: {path or 'top level'}: must be a table, got {data!r}")
        self.data = data
        self.seen: set[str] = set()

    def key(self, k: str) -> str:
        if not self.path:
            return k
        return f"{self.path}.{k}"

    def fail(self, k: str, msg: str) -> InputError:
        return InputError(f"{self.where}: {self.key(k)}: {msg}")

    def has(self, k: str) -> bool:
        return k in self.data

    def raw(self, k: str, required: bool = True) -> Any:
        self.seen.add(k)
        if k not in self.data:
            if required:
                raise self.fail(k, "missing key")
            return None
        return self.data[k]

    def number(self, k: str, default: float | None = None, check=None) -> float:
        v = self.raw(k, required=default is None)
        if v is None:
            return float(default)  # type: ignore[arg-type]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(k, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(k, f"must be finite, got {v!r}")
        if check is not None and (msg := check(v)) is not None:
            raise self.fail(k, f"{msg}, got {v!r}")
        return v

    def string(self, k: str, default: str | None = None, choices: tuple[str, ...] = ()
               ) -> str:
        v = self.raw(k, required=default is None)
        if v is None:
            return default  # type: ignore[return-value]
        if not isinstance(v, str):
            raise self.fail(k, f"must be a string, got {v!r}")
        if choices and v not in choices:
            raise self.fail(k, f"must be one of {', '.join(map(repr, choices))}, got {v!r}")
        return v

    def boolean(self, k: str, default: bool | None = None) -> bool:
        v = self.raw(k, required=default is None)
        if v is None:
            return bool(default)
        if not isinstance(v, bool):
            raise self.fail(k, f"must be true or false, got {v!r}")
        return v

    def point(self, k: str, required: bool = True) -> tuple[float, float] | None:
        v = self.raw(k, required=required)
        if v is None:
            return None
        return _point(v, lambda msg: self.fail(k, msg))

    def points(self, k: str, min_n: int, required: bool = True) -> np.ndarray | None:
        v = self.raw(k, required=required)
        if v is None:
            return None
        if not isinstance(v, list):
            raise self.fail(k, f"must be an array of [x, y] points, got {v!r}")
        if len(v) < min_n:
            raise self.fail(k, f"needs at least {min_n} points, got {len(v)}")
        out = []
        for i, p in enumerate(v):
            out.append(_point(p, lambda msg, i=i: InputError(
                f"{self.where}: {self.key(k)}[{i}]: {msg}")))
        return np.asarray(out, dtype=np.float64)

    def tables(self, k: str) -> list[_Table]:
        v = self.raw(k, required=False)
        if v is None:
            return []
        if not isinstance(v, list):
            raise self.fail(k, f"must be an array of tables ([[{k}]]), got {v!r}")
        base = f"{self.path.strip('[]')}.{k}" if self.path else k
        return [_Table(item, self.where, f"[{base}][{i}]") for i, item in enumerate(v)]

    def table(self, k: str, required: bool = True) -> _Table | None:
        v = self.raw(k, required=required)
        if v is None:
            return None
        return _Table(v, self.where, f"[{k}]" if not self.path else f"{self.path}.{k}")

    def done(self) -> None:
        extra = sorted(set(self.data) - self.seen)
        if extra:
            raise self.fail(extra[0], f"unknown key (value {self.data[extra[0]]!r})")


def _point(v: Any, fail) -> tuple[float, float]:
    ok = isinstance(v, list) and len(v) == 2 and all(
        isinstance(c, int | float) and not isinstance(c, bool) for c in v)
    if not ok:
        raise fail(f"must be 2 numbers, got {v!r}")
    if not all(math.isfinite(float(c)) for c in v):
        raise fail(f"must be finite, got {v!r}")
    return float(v[0]), float(v[1])


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _non_negative(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


def _check_polygon(t: _Table, k: str, pts: np.ndarray) -> np.ndarray:
    if polygon_self_intersects(pts):
        raise t.fail(k, f"polygon edges cross each other: {pts.tolist()}")
    if abs(polygon_area(pts)) < 1e-12:
        raise t.fail(k, f"polygon has zero area: {pts.tolist()}")
    if polygon_area(pts) < 0:
        pts = pts[::-1].copy()
    return pts


def _parse_obstacle(t: _Table) -> Obstacle:
    kind = t.string("kind", choices=("polygon", "box", "circle"))
    name = t.string("name", default="")
    if kind == "polygon":
        pts = _check_polygon(t, "points", t.points("points", 3))  # type: ignore[arg-type]
        ob = Obstacle("polygon", name, pts)
    elif kind == "box":
        c = t.point("centre")
        size = t.point("size_m")
        assert c is not None and size is not None
        if size[0] <= 0 or size[1] <= 0:
            raise t.fail("size_m", f"both sizes must be > 0, got {list(size)}")
        yaw = math.radians(t.number("yaw_deg", default=0.0))
        ob = Obstacle("box", name, box_polygon(c[0], c[1], size[0], size[1], yaw),
                      centre=c, size_m=size, yaw_rad=yaw)
    else:
        c = t.point("centre")
        assert c is not None
        r = t.number("radius_m", check=_positive)
        ob = Obstacle("circle", name, np.zeros((0, 2)), centre=c, radius_m=r)
    t.done()
    return ob


def _parse_terrain(t: _Table) -> TerrainRegion:
    kinds = tuple(k.value for k in TerrainKind)
    kind = TerrainKind(t.string("kind", choices=kinds))
    name = t.string("name", default=kind.value)
    pts = _check_polygon(t, "points", t.points("points", 3))  # type: ignore[arg-type]
    eff = DEFAULT_EFFECTS[kind]
    sf = t.number("speed_factor", default=eff.speed_factor,
                  check=lambda v: None if 0 < v <= 1 else "must be in (0, 1]")
    slip = t.number("slip", default=eff.slip,
                    check=lambda v: None if 0 <= v < 1 else "must be in [0, 1)")
    hn = t.number("heading_noise_rad_per_sqrt_m", default=eff.heading_noise_rad_per_sqrt_m,
                  check=_non_negative)
    t.done()
    return TerrainRegion(name, kind, pts, sf, slip, hn)


def _parse_line(t: _Table, k: str, required: bool = True) -> np.ndarray | None:
    pts = t.points(k, 2, required=required)
    if pts is None:
        return None
    if len(pts) != 2:
        raise t.fail(k, f"must be exactly 2 points, got {len(pts)}")
    if float(np.hypot(*(pts[1] - pts[0]))) < 1e-9:
        raise t.fail(k, f"the two points coincide: {pts.tolist()}")
    return pts


def _parse_route(t: _Table, lane_m: float) -> Route:
    closed = t.boolean("closed")
    cl = t.points("centre_line", 2)
    assert cl is not None
    seg = np.hypot(*np.diff(cl, axis=0).T)
    if np.any(seg < 1e-9):
        i = int(np.argmax(seg < 1e-9))
        raise t.fail(f"centre_line[{i + 1}]", f"repeats the previous point {cl[i].tolist()}")
    start_line = _parse_line(t, "start_line")
    finish_line = _parse_line(t, "finish_line", required=False)
    if not closed and finish_line is None:
        raise t.fail("finish_line", "missing key (required when closed = false)")
    if closed and finish_line is not None:
        raise t.fail("finish_line", "only allowed when closed = false")
    loops = []
    for lt in t.tables("loops"):
        c = lt.point("centre")
        assert c is not None
        turn = lt.string("turn", choices=("ccw", "cw"))
        name = lt.string("name", default="")
        lt.done()
        loops.append(Loop(c, 1 if turn == "ccw" else -1, name))
    if loops and not closed:
        raise t.fail("loops", "only allowed when closed = true")
    dev = t.number("max_deviation_m", default=lane_m, check=_positive)
    t.done()
    return Route(cl, closed, start_line, finish_line, tuple(loops), dev)


def parse_course(data: dict, where: str) -> Course:
    """Validate a parsed TOML document and build the :class:`Course`.

    ``where`` names the file in error messages. Raises InputError naming the key.
    """
    top = _Table(data, where, "")
    name = top.string("name")
    description = top.string("description", default="")
    lane_m = top.number("lane_m", check=_positive)
    time_limit_s = top.number("time_limit_s", check=_positive)
    st = top.table("start")
    assert st is not None
    start = Pose2(st.number("x_m"), st.number("y_m"), math.radians(st.number("yaw_deg")))
    st.done()
    walls = []
    for wt in top.tables("walls"):
        a = wt.point("start")
        b = wt.point("end")
        assert a is not None and b is not None
        if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-9:
            raise wt.fail("end", f"equals start {list(a)}: a wall needs length")
        walls.append(Wall(a, b, wt.string("name", default="")))
        wt.done()
    obstacles = tuple(_parse_obstacle(ot) for ot in top.tables("obstacles"))
    terrain = tuple(_parse_terrain(tt) for tt in top.tables("terrain"))
    rt = top.table("route")
    assert rt is not None
    route = _parse_route(rt, lane_m)
    boundary = top.points("boundary", 3, required=False)
    if boundary is not None:
        boundary = _check_polygon(top, "boundary", boundary)
    region = {}
    for k in ("entry", "egress"):
        rg = top.table(k, required=False)
        if rg is None:
            region[k] = None
            continue
        pts = rg.points("points", 3)
        region[k] = _check_polygon(rg, "points", pts)  # type: ignore[arg-type]
        rg.done()
    top.done()
    if not walls and not obstacles:
        raise InputError(f"{where}: walls: a course needs at least one wall or obstacle")
    if boundary is None:
        boundary = _default_boundary(walls, obstacles)
    course = Course(name=name, description=description, lane_m=lane_m,
                    time_limit_s=time_limit_s, start=start, walls=tuple(walls),
                    obstacles=obstacles, terrain=terrain, route=route, boundary=boundary,
                    entry=region["entry"], egress=region["egress"], source=where)
    for i, ob in enumerate(obstacles):
        if ob.contains(start.x_m, start.y_m):
            raise InputError(f"{where}: [start]: the start position ({start.x_m}, "
                             f"{start.y_m}) is inside [obstacles][{i}] ({ob.kind} "
                             f"{ob.name!r})")
    if not point_in_polygon([[start.x_m, start.y_m]], boundary)[0]:
        raise InputError(f"{where}: [start]: the start position ({start.x_m}, {start.y_m}) "
                         "is outside the course boundary")
    return course


def _default_boundary(walls: list[Wall], obstacles: tuple[Obstacle, ...]) -> np.ndarray:
    xs: list[float] = []
    ys: list[float] = []
    for w in walls:
        xs += [w.start[0], w.end[0]]
        ys += [w.start[1], w.end[1]]
    for ob in obstacles:
        if ob.kind == "circle":
            xs += [ob.centre[0] - ob.radius_m, ob.centre[0] + ob.radius_m]
            ys += [ob.centre[1] - ob.radius_m, ob.centre[1] + ob.radius_m]
        else:
            xs += ob.points[:, 0].tolist()
            ys += ob.points[:, 1].tolist()
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


# --------------------------------------------------------------------------- loading
def list_courses() -> list[str]:
    """Names of the shipped courses (the stems of ``tacplan/sim/courses/*.toml``)."""
    root = resources.files(_COURSES_PACKAGE).joinpath(_COURSES_DIR)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_course(name_or_path: str | Path) -> Course:
    """Load a shipped course by name (see :func:`list_courses`) or a course file by path.

    A string without a path separator or ``.toml`` suffix is taken as a shipped name.
    Raises InputError for an unknown name, an unreadable file, invalid TOML or any
    invalid key (the message names the file and the key).
    """
    s = str(name_or_path)
    is_name = isinstance(name_or_path, str) and "/" not in s and not s.endswith(".toml")
    if is_name:
        names = list_courses()
        if s not in names:
            raise InputError(f"course {s!r}: no such shipped course (known: "
                             f"{', '.join(names)}); give a path to load your own file")
        res = resources.files(_COURSES_PACKAGE).joinpath(_COURSES_DIR, f"{s}.toml")
        text = res.read_text(encoding="utf-8")
        where = f"{s}.toml"
    else:
        path = Path(name_or_path)
        where = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise InputError(f"{where}: no such course file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{where}: cannot read: {exc}") from None
    return loads_course(text, where)


def loads_course(text: str, where: str = "<string>") -> Course:
    """Parse and validate course TOML text. Raises InputError naming ``where`` and the key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML: {exc}") from None
    course = parse_course(data, where)
    log.debug("loaded course %s from %s", course.name, where)
    return course


# --------------------------------------------------------------------------- writing
def _f(v: float) -> str:
    r = round(float(v), 6)
    if r == 0:
        r = 0.0
    return repr(r)


def _pt(p) -> str:
    return f"[{_f(p[0])}, {_f(p[1])}]"


def _pts(ps, per_line: int = 4) -> str:
    items = [_pt(p) for p in ps]
    if len(items) <= per_line:
        return "[" + ", ".join(items) + "]"
    lines = ["  " + ", ".join(items[i:i + per_line]) + ","
             for i in range(0, len(items), per_line)]
    return "[\n" + "\n".join(lines) + "\n]"


def _s(v: str) -> str:
    return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'


class _CourseWriter:
    def __init__(self, course: Course) -> None:
        self.c = course

    def text(self) -> str:
        c = self.c
        out = [f"name = {_s(c.name)}", f"description = {_s(c.description)}",
               f"lane_m = {_f(c.lane_m)}", f"time_limit_s = {_f(c.time_limit_s)}",
               f"boundary = {_pts(c.boundary)}", "",
               "[start]", f"x_m = {_f(c.start.x_m)}", f"y_m = {_f(c.start.y_m)}",
               f"yaw_deg = {_f(math.degrees(c.start.yaw_rad))}", ""]
        for k in ("entry", "egress"):
            v = getattr(c, k)
            if v is not None:
                out += [f"[{k}]", f"points = {_pts(v)}", ""]
        for w in c.walls:
            out += ["[[walls]]"]
            if w.name:
                out.append(f"name = {_s(w.name)}")
            out += [f"start = {_pt(w.start)}", f"end = {_pt(w.end)}", ""]
        for ob in c.obstacles:
            out += ["[[obstacles]]", f"kind = {_s(ob.kind)}"]
            if ob.name:
                out.append(f"name = {_s(ob.name)}")
            if ob.kind == "polygon":
                out.append(f"points = {_pts(ob.points)}")
            elif ob.kind == "box":
                out += [f"centre = {_pt(ob.centre)}", f"size_m = {_pt(ob.size_m)}",
                        f"yaw_deg = {_f(math.degrees(ob.yaw_rad))}"]
            else:
                out += [f"centre = {_pt(ob.centre)}", f"radius_m = {_f(ob.radius_m)}"]
            out.append("")
        for t in c.terrain:
            out += ["[[terrain]]", f"kind = {_s(t.kind.value)}", f"name = {_s(t.name)}",
                    f"points = {_pts(t.points)}", f"speed_factor = {_f(t.speed_factor)}",
                    f"slip = {_f(t.slip)}",
                    f"heading_noise_rad_per_sqrt_m = {_f(t.heading_noise_rad_per_sqrt_m)}", ""]
        r = c.route
        out += ["[route]", f"closed = {'true' if r.closed else 'false'}",
                f"max_deviation_m = {_f(r.max_deviation_m)}",
                f"start_line = {_pts(r.start_line)}"]
        if r.finish_line is not None:
            out.append(f"finish_line = {_pts(r.finish_line)}")
        out += [f"centre_line = {_pts(r.centre_line)}", ""]
        for lp in r.loops:
            out += ["[[route.loops]]"]
            if lp.name:
                out.append(f"name = {_s(lp.name)}")
            out += [f"centre = {_pt(lp.centre)}", f"turn = {_s('ccw' if lp.turn > 0 else 'cw')}",
                    ""]
        return "\n".join(out)


# --------------------------------------------------------------------------- figure-8
#: Standard clay brick (m): length, width; the paper's "three-brick" obstacle is three.
BRICK_M = (0.20, 0.10)


def figure8_course(lane_m: float = 1.2, pylon_spacing_m: float = 2.4,
                   pylon_size_m: float = 0.3, pylon_thickness_m: float | None = None,
                   ramps: bool = False, three_brick: bool = False,
                   waypoint_step_m: float = 0.1) -> Course:
    """The DHS figure-8 course (REFERENCE.md; the layout is [unverified] there).

    A walled rectangle ``(pylon_spacing_m + 2·lane_m) × 2·lane_m`` (4.8 m × 2.4 m by
    default, on the 1.2 m module grid) with two pylons on the long axis ``pylon_spacing_m``
    apart, each ``lane_m`` from its end wall. A pylon is a box ``pylon_size_m`` long (along
    the long axis) and ``pylon_thickness_m`` wide (default: square; a small thickness makes
    the "short centre wall" variant). The centre line loops the west pylon
    counter-clockwise and the east pylon clockwise on circles midway between the pylon's
    corners and the walls, joined by the two internal tangents crossing at the centre.
    The start line crosses the lane south of the west pylon; the robot starts 0.35 m of arc
    before it, on the centre line, heading along it.

    ``ramps`` covers the floor with 15° ramp tiles, 1.2 m square: continuous ramps in the
    end modules, crossing ramps in the middle. ``three_brick`` puts the paper's three-brick
    obstacle (three 0.2 × 0.1 m bricks) in the east lane, beside the centre line.
    Raises InputError when the pylons leave no lane for the loops.
    """
    thick = pylon_size_m if pylon_thickness_m is None else pylon_thickness_m
    if min(lane_m, pylon_spacing_m, pylon_size_m, thick, waypoint_step_m) <= 0:
        raise InputError("figure8_course: every dimension must be > 0")
    length = pylon_spacing_m + 2 * lane_m
    width = 2 * lane_m
    yc = lane_m
    xa, xb = lane_m, lane_m + pylon_spacing_m
    corner = math.hypot(pylon_size_m / 2, thick / 2)
    r = (corner + lane_m) / 2
    half = pylon_spacing_m / 2
    if corner >= lane_m or r >= half:
        raise InputError(f"figure8_course: pylon {pylon_size_m} x {thick} m leaves no "
                         f"lane in a {lane_m} m class with spacing {pylon_spacing_m} m")
    beta = math.acos(r / half)
    # Walls: the rectangle.
    c = [(0.0, 0.0), (length, 0.0), (length, width), (0.0, width)]
    names = ("south", "east", "north", "west")
    walls = tuple(Wall(c[i], c[(i + 1) % 4], names[i]) for i in range(4))
    pylons = (
        Obstacle("box", "pylon-west", box_polygon(xa, yc, pylon_size_m, thick),
                 centre=(xa, yc), size_m=(pylon_size_m, thick)),
        Obstacle("box", "pylon-east", box_polygon(xb, yc, pylon_size_m, thick),
                 centre=(xb, yc), size_m=(pylon_size_m, thick)),
    )
    obstacles = list(pylons)
    if three_brick:
        bx = length - 0.06 - BRICK_M[0] / 2
        for k, dy in enumerate((-0.12, 0.0, 0.12)):
            obstacles.append(Obstacle("box", f"three-brick-{k + 1}",
                                      box_polygon(bx, yc + dy, BRICK_M[0], BRICK_M[1]),
                                      centre=(bx, yc + dy), size_m=BRICK_M))
    # Centre line: CCW around west from -pi/2, tangent, CW around east, tangent, back.
    def arc(cx: float, th0: float, th1: float) -> list[tuple[float, float]]:
        n = max(2, math.ceil(abs(th1 - th0) * r / waypoint_step_m))
        return [(cx + r * math.cos(th0 + (th1 - th0) * k / n),
                 yc + r * math.sin(th0 + (th1 - th0) * k / n)) for k in range(n)]

    def line(p: tuple[float, float], q: tuple[float, float]) -> list[tuple[float, float]]:
        n = max(1, math.ceil(math.hypot(q[0] - p[0], q[1] - p[1]) / waypoint_step_m))
        return [(p[0] + (q[0] - p[0]) * k / n, p[1] + (q[1] - p[1]) * k / n) for k in range(n)]

    def on(cx: float, th: float) -> tuple[float, float]:
        return (cx + r * math.cos(th), yc + r * math.sin(th))

    pts: list[tuple[float, float]] = []
    pts += arc(xa, -math.pi / 2, -beta)
    pts += line(on(xa, -beta), on(xb, math.pi - beta))
    pts += arc(xb, math.pi - beta, -math.pi + beta)
    pts += line(on(xb, -math.pi + beta), on(xa, beta))
    pts += arc(xa, beta, 1.5 * math.pi)
    centre_line = np.asarray(pts)
    start_line = np.array([[xa, 0.0], [xa, yc - thick / 2]])
    th_s = -math.pi / 2 - 0.35 / r
    sx, sy = on(xa, th_s)
    start = Pose2(sx, sy, th_s + math.pi / 2)
    terrain: list[TerrainRegion] = []
    if ramps:
        mod = 1.2
        nx = round(length / mod)
        ny = round(width / mod)
        for i in range(nx):
            for j in range(ny):
                x0, y0 = i * mod, j * mod
                x1, y1 = min(x0 + mod, length), min(y0 + mod, width)
                middle = xa - 1e-9 <= x0 and x1 <= xb + 1e-9
                kind = TerrainKind.CROSSING_RAMPS if middle else TerrainKind.RAMP
                eff = DEFAULT_EFFECTS[kind]
                terrain.append(TerrainRegion(
                    f"{kind.value}-{i}-{j}", kind,
                    np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]),
                    eff.speed_factor, eff.slip, eff.heading_noise_rad_per_sqrt_m))
    variant = " with 15 deg ramp tiles and the three-brick obstacle" if (
        ramps and three_brick) else (" with ramp tiles" if ramps else (
            " with the three-brick obstacle" if three_brick else ""))
    name = "figure8" + ("-ramps" if ramps else "") + ("-bricks" if three_brick and not ramps
                                                      else "")
    boundary = np.array(c)
    return Course(
        name=name,
        description=(f"DHS figure-8: {length:g} x {width:g} m walled rectangle, {lane_m:g} m "
                     f"lane class, pylons {pylon_size_m:g} x {thick:g} m "
                     f"{pylon_spacing_m:g} m apart{variant}"),
        lane_m=lane_m, time_limit_s=180.0, start=start, walls=walls,
        obstacles=tuple(obstacles), terrain=tuple(terrain),
        route=Route(centre_line, True, start_line, None,
                    (Loop((xa, yc), 1, "pylon-west"), Loop((xb, yc), -1, "pylon-east")),
                    lane_m),
        boundary=boundary, entry=None, egress=None)


def figure8_header(call: str) -> str:
    """The comment heading a generated figure-8 course file."""
    return (f"# Generated by tacplan.sim.course.{call}; do not edit by hand:\n"
            "# regenerate it (see docs/courses.md). Every key is documented there.\n\n")
