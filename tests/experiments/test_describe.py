"""The space description (issue 8): obstacles, passages, paths and accuracy against
independent oracles, and the ≥ 90 % agreement on real simulated runs."""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.experiments.describe import (
    DescribeInput,
    DescribeParams,
    compare_with_course,
    describe,
    find_obstacles,
    find_passages,
    load_input,
    passage_widths,
    resolve_course,
    shortest_path,
    start_transform,
    true_occupancy,
)
from tacplan.maps.contact_map import ContactMap
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.sim.course import loads_course

R = 0.05  # cell size of the hand-built maps


def _cmap(state: np.ndarray, res: float = R, ox: float = 0.0, oy: float = 0.0) -> ContactMap:
    """A contact map whose state is exactly ``state`` (log-odds ±3, 0 unknown)."""
    ny, nx = state.shape
    lo = np.where(state == OCCUPIED, 3.0, np.where(state == FREE, -3.0, 0.0))
    return ContactMap(GridGeometry(res, ox, oy, nx, ny), lo, np.zeros(state.shape), 0.0,
                      np.zeros((0, 4)), 10.0, 1.0)


# ----------------------------------------------------------------------------- obstacles
def _bfs_components(mask: np.ndarray) -> list[set[tuple[int, int]]]:
    """8-connected components by breadth-first search (the independent oracle)."""
    seen = np.zeros_like(mask, dtype=bool)
    out = []
    ny, nx = mask.shape
    for y0, x0 in zip(*np.nonzero(mask), strict=True):
        if seen[y0, x0]:
            continue
        comp, q = set(), deque([(int(y0), int(x0))])
        seen[y0, x0] = True
        while q:
            y, x = q.popleft()
            comp.add((y, x))
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    v, u = y + dy, x + dx
                    if 0 <= v < ny and 0 <= u < nx and mask[v, u] and not seen[v, u]:
                        seen[v, u] = True
                        q.append((v, u))
        out.append(comp)
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.05, 0.5), st.integers(1, 4))
def test_obstacles_are_the_8_connected_components(seed, density, min_cells):
    rng = np.random.default_rng(seed)
    state = np.where(rng.random((17, 23)) < density, OCCUPIED, FREE).astype(np.int8)
    g = GridGeometry(R, -1.0, 2.0, 23, 17)
    obs, labels = find_obstacles(state, g, min_cells)
    want = [c for c in _bfs_components(state == OCCUPIED) if len(c) >= min_cells]
    _, k = ndimage.label(state == OCCUPIED, structure=np.ones((3, 3)))
    assert len(_bfs_components(state == OCCUPIED)) == k  # the oracle agrees with scipy
    got = {frozenset(zip(*np.nonzero(labels == o.id), strict=True)) for o in obs}
    assert got == {frozenset(c) for c in want}
    for o in obs:
        cells = np.array(sorted(zip(*np.nonzero(labels == o.id), strict=True)))
        iy, ix = cells[:, 0], cells[:, 1]
        assert o.cells == len(cells)
        assert o.area_m2 == pytest.approx(len(cells) * R * R)
        assert o.centroid_m == pytest.approx((-1.0 + (ix.mean() + 0.5) * R,
                                              2.0 + (iy.mean() + 0.5) * R))
        assert o.bbox_m == pytest.approx((-1.0 + ix.min() * R, 2.0 + iy.min() * R,
                                          -1.0 + (ix.max() + 1) * R, 2.0 + (iy.max() + 1) * R))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.02, 0.2), st.integers(1, 3),
       st.floats(0.0, 0.4))
def test_obstacles_are_fragments_grouped_by_single_linkage(seed, density, min_cells, gap):
    rng = np.random.default_rng(seed)
    state = np.where(rng.random((19, 21)) < density, OCCUPIED, FREE).astype(np.int8)
    g = GridGeometry(R, -1.0, 2.0, 21, 19)
    frags = [c for c in _bfs_components(state == OCCUPIED) if len(c) >= min_cells]
    # the oracle: union-find over every pair of fragments, brute force over their cells
    parent = list(range(len(frags)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    pts = [np.array([((x + 0.5) * R, (y + 0.5) * R) for y, x in c]) for c in frags]
    for i in range(len(frags)):
        for j in range(i + 1, len(frags)):
            d = np.hypot(*(pts[i][:, None, :] - pts[j][None, :, :]).transpose(2, 0, 1))
            if d.min() <= gap * (1 + 1e-9):
                parent[root(i)] = root(j)
    want: dict[int, set] = {}
    for i, c in enumerate(frags):
        want.setdefault(root(i), set()).update(c)
    obs, labels = find_obstacles(state, g, min_cells, gap)
    got = {frozenset(zip(*np.nonzero(labels == o.id), strict=True)) for o in obs}
    assert got == {frozenset(c) for c in want.values()}
    assert sorted(o.id for o in obs) == list(range(1, len(obs) + 1))
    assert sum(o.fragments for o in obs) == len(frags)
    for o in obs:
        assert len(o.parts_m) == o.fragments
        boxes = np.array(o.parts_m)  # the obstacle's box is the union of its fragments'
        assert o.bbox_m == pytest.approx((boxes[:, 0].min(), boxes[:, 1].min(),
                                          boxes[:, 2].max(), boxes[:, 3].max()))
        assert o.cells == int(np.count_nonzero(labels == o.id))


def test_a_wall_touched_in_pieces_is_one_obstacle():
    s = np.full((30, 60), FREE, dtype=np.int8)
    for x0 in range(2, 50, 5):  # a wall at row 5 touched 3 cells in every 5 (gaps 0.1 m)
        s[5, x0:x0 + 3] = OCCUPIED
    s[20, 10:40] = OCCUPIED  # another wall 0.75 m away
    s[10, 55:57] = OCCUPIED  # a post 0.3 m beyond the first wall's end: more than the gap
    g = GridGeometry(R, 0.0, 0.0, 60, 30)
    obs, _ = find_obstacles(s, g, 2, 0.28)
    assert sorted(o.fragments for o in obs) == [1, 1, 10]
    wall = next(o for o in obs if o.fragments == 10)
    assert wall.bbox_m == pytest.approx((0.1, 0.25, 2.5, 0.3))
    apart, _ = find_obstacles(s, g, 2, 0.0)  # no merging: each fragment is one
    assert len(apart) == 12 and all(o.fragments == 1 for o in apart)
    with pytest.raises(InputError, match="merge_gap_m"):
        DescribeParams(merge_gap_m=-0.1)


# ----------------------------------------------------------------------------- passages
def _corridor(k: int, n: int = 40, axis: int = 0) -> np.ndarray:
    """Occupied rows 2 and 2 + k, free between them; unknown outside."""
    s = np.full((k + 5, n), UNKNOWN, dtype=np.int8)
    s[2, :] = OCCUPIED
    s[2 + k, :] = OCCUPIED
    s[3:2 + k, :] = FREE
    return s if axis == 0 else s.T.copy()


@pytest.mark.parametrize("k", [3, 4, 9, 12])
@pytest.mark.parametrize("axis", [0, 1])
def test_corridor_width_is_its_free_gap(k, axis):
    s = _corridor(k, axis=axis)
    w = passage_widths(s, R)
    assert np.isfinite(w).any()
    assert np.nanmin(w[np.isfinite(w)]) == pytest.approx((k - 1) * R)
    g = GridGeometry(R, 0.0, 0.0, s.shape[1], s.shape[0])
    params = DescribeParams(narrow_width_m=1.0, tight_width_m=0.3)
    ps, _ = find_passages(s, g, params)
    assert len(ps) == 1
    assert ps[0].width_m == pytest.approx((k - 1) * R)
    assert ps[0].length_m == pytest.approx(40 * R)  # the whole corridor
    assert ps[0].tight == ((k - 1) * R < 0.3)
    mid = (2 + 0.5 * k + 0.5) * R  # centre line of the corridor
    assert (ps[0].y_m if axis == 0 else ps[0].x_m) == pytest.approx(mid, abs=R)


def test_a_pinch_is_the_narrowest_point():
    s = _corridor(10, n=60)
    s[11, 30:34] = OCCUPIED  # a bump from the top wall: the gap there is 7 cells
    s[11, 30:34] = OCCUPIED
    s[10, 30:34] = OCCUPIED
    g = GridGeometry(R, 0.0, 0.0, 60, s.shape[0])
    ps, _ = find_passages(s, g, DescribeParams(narrow_width_m=1.0))
    best = min(ps, key=lambda p: p.width_m)
    assert best.width_m == pytest.approx(7 * R)
    assert 30 * R <= best.x_m <= 34 * R


def test_passages_shorter_than_the_minimum_are_dropped():
    r = 0.01
    s = np.full((60, 40), FREE, dtype=np.int8)
    s[5, 20] = OCCUPIED   # two one-cell stubs facing each other across 45 free cells
    s[51, 20] = OCCUPIED
    g = GridGeometry(r, 0.0, 0.0, 40, 60)
    # the bisector between the stubs widens sideways: below 0.455 m only ±3 cells from it
    p = DescribeParams(narrow_width_m=0.455, tight_width_m=0.3)
    assert find_passages(s, g, p)[0] == ()
    ps, _ = find_passages(s, g, dataclasses.replace(p, min_passage_m=0.0))
    assert len(ps) == 1 and ps[0].width_m == pytest.approx(45 * r)
    assert ps[0].length_m == pytest.approx(0.07)


def test_one_sided_walls_and_wide_rooms_are_not_passages():
    s = np.full((30, 30), FREE, dtype=np.int8)
    s[0, :] = OCCUPIED  # a single wall: nothing opposite
    assert not np.isfinite(passage_widths(s, R)).any()
    s = _corridor(30)  # 29 free cells = 1.45 m: wider than the 1.2 m threshold
    ps, _ = find_passages(s, GridGeometry(R, 0, 0, s.shape[1], s.shape[0]), DescribeParams())
    assert ps == ()


# ----------------------------------------------------------------------------- paths
def _dijkstra_m(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """8-connected shortest path (m) over free cells, no corner cutting (the oracle)."""
    ny, nx = free.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (y, x) = heapq.heappop(heap)
        if (y, x) == goal:
            return d
        if d > dist[(y, x)]:
            continue
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                v, u = y + dy, x + dx
                if (dy or dx) and 0 <= v < ny and 0 <= u < nx and free[v, u]:
                    if dy and dx and not (free[y, u] and free[v, x]):
                        continue
                    nd = d + R * (math.sqrt(2) if dy and dx else 1.0)
                    if nd < dist.get((v, u), math.inf) - 1e-12:
                        dist[(v, u)] = nd
                        heapq.heappush(heap, (nd, (v, u)))
    return math.inf


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_path_length_matches_an_independent_dijkstra(seed):
    rng = np.random.default_rng(seed)
    s = np.where(rng.random((14, 18)) < 0.25, OCCUPIED, FREE).astype(np.int8)
    s[1, 1] = s[12, 16] = FREE
    cm = _cmap(s)
    c = lambda ix, iy: ((ix + 0.5) * R, (iy + 0.5) * R)  # noqa: E731
    sp = shortest_path(cm, c(1, 1), None, c(16, 12), inflation_m=0.0)
    want = _dijkstra_m(s == FREE, (1, 1), (12, 16))
    if math.isinf(want):
        assert sp.length_m is None
    else:
        assert sp.target == "last position" and sp.unknown == "blocked"
        assert sp.length_m == pytest.approx(want, abs=1e-6)


def test_unknown_is_blocked_first_then_traversable():
    s = np.full((10, 20), FREE, dtype=np.int8)
    s[:, 9:11] = UNKNOWN  # the only way across is unknown
    cm = _cmap(s)
    sp = shortest_path(cm, (0.125, 0.225), None, (0.925, 0.225), 0.0)
    assert sp.unknown == "traversable" and sp.status == "ok"
    assert sp.length_m == pytest.approx(16 * R)
    s[:, 9:11] = FREE
    sp = shortest_path(_cmap(s), (0.125, 0.225), None, (0.925, 0.225), 0.0)
    assert sp.unknown == "blocked" and sp.length_m == pytest.approx(16 * R)


def test_egress_goal_is_the_nearest_reachable_egress_cell():
    s = np.full((10, 20), FREE, dtype=np.int8)
    s[0:8, 10] = OCCUPIED  # a wall with a gap at the top
    cm = _cmap(s)
    egress = np.array([[0.8, 0.0], [1.0, 0.0], [1.0, 0.5], [0.8, 0.5]])
    sp = shortest_path(cm, (0.125, 0.125), egress, (0.125, 0.125), 0.0)
    assert sp.target == "egress" and sp.status == "ok"
    gx, gy = (int(sp.goal_m[0] / R), int(sp.goal_m[1] / R))
    want = min(_dijkstra_m(s == FREE, (2, 2), (y, x)) for y in range(10) for x in range(16, 20))
    assert sp.length_m == pytest.approx(want, abs=1e-6)
    assert 16 <= gx < 20 and 0 <= gy < 10


# ----------------------------------------------------------------------------- truth
_BOX = """
name = "box"
description = "a 1 m x 0.5 m box with a post"
lane_m = 1.0
time_limit_s = 10.0
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.5], [0.0, 0.5]]
[start]
x_m = 0.3
y_m = 0.25
yaw_deg = 0.0
[[walls]]
name = "south"
start = [0.0, 0.0]
end = [1.0, 0.0]
[[walls]]
name = "north"
start = [0.0, 0.5]
end = [1.0, 0.5]
[[obstacles]]
kind = "box"
name = "post"
centre = [0.775, 0.275]
size_m = [0.05, 0.05]
yaw_deg = 0.0
[route]
closed = false
start_line = [[0.2, 0.0], [0.2, 0.5]]
finish_line = [[0.9, 0.0], [0.9, 0.5]]
centre_line = [[0.3, 0.25], [0.9, 0.25]]
max_deviation_m = 1.0
"""


def test_accuracy_on_a_hand_built_map():
    course = loads_course(_BOX, "box.toml")
    g = GridGeometry(R, -0.1, -0.1, 24, 14)  # cells [x, x+0.05): walls at y=0, 0.5 on edges
    truth = true_occupancy(course, g)
    # the walls lie on cell boundaries: both rows beside each are occupied
    assert truth[1, 5] and truth[2, 5] and truth[11, 5] and truth[12, 5]
    assert not truth[3, 5] and truth[7, 17]  # free inside, the post's cell
    s = np.full(g.shape, UNKNOWN, dtype=np.int8)
    s[3:11, 2:14] = FREE                    # 8 x 12 swept cells, all truly free
    s[2, 2:8] = OCCUPIED                    # 6 touched on the south wall: right
    s[8, 4:6] = OCCUPIED                    # 2 false contacts in the free space: wrong
    s[11, 2:5] = FREE                       # 3 cells on the north wall learned free: wrong
    s[7, 17] = OCCUPIED                     # the post
    cm = _cmap(s, ox=-0.1, oy=-0.1)
    _, labels = find_obstacles(s, g, 1)
    c = compare_with_course(cm, course, labels, np.zeros((0, 4)), np.zeros((0, 4)),
                            DescribeParams(found_tol_m=0.03))
    assert c.confusion == {"occupied": {"occupied": 7, "free": 3},
                           "free": {"occupied": 2, "free": 8 * 12 - 2}}
    n = 7 + 3 + 2 + 94
    assert c.agreement == pytest.approx((7 + 94) / n)
    assert c.recall["occupied"] == pytest.approx(7 / 10)
    assert c.precision["occupied"] == pytest.approx(7 / 9)
    found = {o.name: o.found for o in c.true_obstacles}
    assert found == {"south": True, "north": False, "post": True}
    assert c.found_fraction == pytest.approx(2 / 3)
    false_ids = {int(labels[8, 4])}
    assert set(c.false_obstacles) == false_ids
    assert c.occupied_within_tol == pytest.approx(7 / 9)


def test_start_transform_maps_the_first_odom_pose_onto_the_true_one():
    odom = np.array([[0.0, 1.0, 2.0, 0.3]])
    true = np.array([[0.0, -0.5, 0.7, 1.1]])
    dx, dy, th = start_transform(odom, true)
    c, s = math.cos(th), math.sin(th)
    assert (c * 1.0 - s * 2.0 + dx, s * 1.0 + c * 2.0 + dy) == pytest.approx((-0.5, 0.7))
    assert th == pytest.approx(0.8)


# ----------------------------------------------------------------------------- inputs
def test_bad_inputs_name_the_file(tmp_path):
    with pytest.raises(InputError, match=r"no-such\.mcap: no such file"):
        load_input(tmp_path / "no-such.mcap")
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"hello world")
    with pytest.raises(InputError, match=r"junk\.bin: neither an MCAP log nor"):
        load_input(junk)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(InputError, match=r"bad\.npz"):
        load_input(bad)
    with pytest.raises(InputError, match="no-such-course"):
        resolve_course(None, "no-such-course")
    assert resolve_course("not-shipped", None)[0] is None


def test_a_log_without_odometry_is_refused(tmp_path):
    from tacplan.logs import McapRecorder, RunMeta

    p = tmp_path / "no-odom.mcap"
    rec = McapRecorder(p, RunMeta.create(DEFAULT, 0))
    rec.record("/events", 0.0, {"t_s": 0.0, "kind": "start", "detail": ""})
    rec.close()
    with pytest.raises(InputError, match=r"no-odom\.mcap.*odom"):
        load_input(p)


def test_a_map_alone_has_no_route_and_says_so():
    s = _corridor(8)
    d = describe(DescribeInput("m.npz", "map", _cmap(s), np.zeros((0, 4)), np.zeros((0, 4))))
    assert d.route_length_m == 0 and d.path.length_m is None and d.frontiers == ()
    assert any("no route" in n for n in d.notes)
    assert d.known_area_m2 == pytest.approx(np.count_nonzero(s != UNKNOWN) * R * R)
    assert d.to_json_dict()["passages"][0]["width_m"] == pytest.approx(7 * R)
    assert d.found() == "2 obstacles, 1 narrow passage, 0 frontiers"  # the two walls


# ----------------------------------------------------------------------------- behaviour
def _explore_log(tmp_path, course: str, seed: int, limit_s: float):
    from tacplan.experiments.explore import ExploreSpecIn, run_explore

    p = tmp_path / f"{course}-{seed}.mcap"
    run_explore(ExploreSpecIn(course=course, seed=seed, log_path=p, time_limit_s=limit_s),
                DEFAULT)
    return p


@pytest.mark.parametrize(("course", "seed"), [("maze-deadend", 1), ("room-clutter", 1)])
def test_description_agrees_with_the_true_course_on_90_percent_of_known_cells(
        tmp_path, course, seed):
    """Issue 8: the description's map agrees with the true course on ≥ 90 % of the cells
    the robot touched or swept (a short run: the first 25 s of the explore task)."""
    inp = load_input(_explore_log(tmp_path, course, seed, 25.0))
    crs, _ = resolve_course(inp.course_name, None)
    assert crs is not None and crs.name == course
    d = describe(inp, crs)
    c = d.comparison
    assert c is not None and c.agreement is not None
    assert sum(c.confusion["free"].values()) > 200  # it did sweep an area (≥ 0.125 m²)
    assert c.agreement >= 0.90
    assert c.final_error_m is not None and c.final_error_m < 0.5
    assert c.transform == pytest.approx((0.0, 0.0, 0.0))



def test_without_drift_the_true_pose_map_is_the_learned_map(tmp_path):
    """A log whose ``/true_pose`` is its ``/odom`` (no drift): the drift-free comparison
    must equal the ordinary one exactly; the real log's differs where odometry drifted."""
    from tacplan.logs import McapRecorder, read_log

    real = _explore_log(tmp_path, "maze-deadend", 1, 6.0)
    log = read_log(real)
    p = tmp_path / "no-drift.mcap"
    rec = McapRecorder(p, log.meta())
    for topic, msgs in log.messages.items():
        if topic == "/true_pose":
            continue
        for m in msgs:
            rec.record(topic, m.get("t_s", 0.0), m)
    for m in log.messages["/odom"]:
        rec.record("/true_pose", m["t_s"], {"t_s": m["t_s"], "x_m": m["x_m"],
                                            "y_m": m["y_m"], "yaw_rad": m["yaw_rad"]})
    rec.close()
    crs, _ = resolve_course("maze-deadend", None)
    c = describe(load_input(p), crs).comparison
    assert c.drift_free is not None
    assert c.drift_free["agreement"] == c.agreement
    assert c.drift_free["recall"] == c.recall and c.drift_free["precision"] == c.precision
    inp = load_input(real)
    assert not np.array_equal(inp.odom[:, 1:3], inp.true_pose[:, 1:3])
    assert inp.true_pose_map is not None
    assert not np.array_equal(inp.true_pose_map.logodds, inp.cmap.logodds)
