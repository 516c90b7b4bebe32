"""Frontier detection, clustering, the distance field and the score
(tacplan.planners.frontiers) against brute-force loops and the A* oracle."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.frontiers import (
    FrontierParams,
    distance_field,
    find_frontiers,
    frontier_clusters,
    frontier_mask,
    information_gain,
    known_window,
    score,
)
from tacplan.types import PlanStatus


def random_state(rng: np.random.Generator, ny: int, nx: int) -> np.ndarray:
    return rng.choice(np.array([FREE, OCCUPIED, UNKNOWN], dtype=np.int8), size=(ny, nx),
                      p=[0.5, 0.15, 0.35])


def brute_mask(st: np.ndarray) -> np.ndarray:
    ny, nx = st.shape
    out = np.zeros(st.shape, dtype=bool)
    for y in range(ny):
        for x in range(nx):
            if st[y, x] != FREE:
                continue
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    yy, xx = y + dy, x + dx
                    if (dy or dx) and 0 <= yy < ny and 0 <= xx < nx and st[yy, xx] == UNKNOWN:
                        out[y, x] = True
    return out


@pytest.mark.parametrize("seed", range(8))
def test_frontier_mask_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    st = random_state(rng, int(rng.integers(1, 30)), int(rng.integers(1, 30)))
    np.testing.assert_array_equal(frontier_mask(st), brute_mask(st))


def test_frontier_mask_edges():
    st = np.full((4, 5), FREE, dtype=np.int8)
    assert not frontier_mask(st).any()  # off-grid is not unknown
    st[0, 0] = UNKNOWN
    assert frontier_mask(st).sum() == 3


@pytest.mark.parametrize("seed", range(4))
def test_clusters_partition_the_mask_by_component_and_tile(seed):
    rng = np.random.default_rng(seed)
    st = random_state(rng, 40, 50)
    g = GridGeometry(0.1, 0.0, 0.0, 50, 40)
    mask = frontier_mask(st)
    labels, k = frontier_clusters(mask, g, tile_m=0.5)
    np.testing.assert_array_equal(labels > 0, mask)
    assert set(np.unique(labels[labels > 0])) == set(range(1, k + 1))
    from scipy import ndimage
    comp, _ = ndimage.label(mask, structure=np.ones((3, 3)))
    for lab in range(1, k + 1):
        iy, ix = np.nonzero(labels == lab)
        assert len(set(comp[iy, ix])) == 1  # within one component
        assert len(set(zip(iy // 5, ix // 5, strict=True))) == 1  # within one tile


@pytest.mark.parametrize("seed", range(6))
def test_distance_field_equals_astar_costs(seed):
    rng = np.random.default_rng(seed)
    ny, nx = 18, 22
    st = rng.choice(np.array([FREE, OCCUPIED], dtype=np.int8), size=(ny, nx), p=[0.8, 0.2])
    mem = rng.exponential(0.5, size=(ny, nx)) * (rng.random((ny, nx)) < 0.3)
    g = GridGeometry(0.05, 0.0, 0.0, nx, ny)
    st[0, 0] = FREE
    field = CostField(g, st, mem, CostParams(memory_weight=2.0))
    d = distance_field(field, (0.025, 0.025))
    astar = AStarPlanner(field)
    for _ in range(15):
        ix, iy = int(rng.integers(nx)), int(rng.integers(ny))
        res = astar.plan((0.025, 0.025), field.cell_centre(ix, iy))
        if res.status is PlanStatus.OK:
            assert d[iy, ix] == pytest.approx(res.cost, rel=1e-6, abs=1e-9)
        else:
            assert not math.isfinite(d[iy, ix])


def test_distance_field_window_and_lethal_start():
    g = GridGeometry(0.05, 0.0, 0.0, 40, 30)
    st = np.full(g.shape, FREE, dtype=np.int8)
    st[10, 12] = OCCUPIED  # the start lies within the inflation of this cell
    field = CostField(g, st, params=CostParams(inflation_m=0.1))
    start = field.cell_centre(13, 10)
    assert field.lethal[10, 13]
    d = distance_field(field, start)
    assert math.isfinite(d[10, 30])  # the robot can leave a lethal start
    win = (slice(5, 20), slice(8, 35))
    dw = distance_field(field, start, window=win)
    assert np.isinf(dw[0, 0]) and dw[10, 30] >= d[10, 30] - 1e-12
    with pytest.raises(InputError):
        distance_field(field, start, window=(slice(0, 3), slice(0, 3)))


def test_known_window_holds_the_known_cells_and_start():
    g = GridGeometry(0.1, 0.0, 0.0, 30, 20)
    st = np.full(g.shape, UNKNOWN, dtype=np.int8)
    st[5:8, 10:12] = FREE
    rows, cols = known_window(st, g, (0.05, 1.95), 0.2)
    assert rows == slice(3, 20) and cols == slice(0, 14)


@pytest.mark.parametrize("seed", range(3))
def test_information_gain_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    st = random_state(rng, 25, 30)
    g = GridGeometry(0.05, 1.0, -2.0, 30, 25)
    ix = rng.integers(0, 30, 10)
    iy = rng.integers(0, 25, 10)
    got = information_gain(st, g, ix, iy, 0.17)
    for k in range(10):
        n = sum(1 for y in range(25) for x in range(30)
                if st[y, x] == UNKNOWN and (x - ix[k]) ** 2 + (y - iy[k]) ** 2
                <= (0.17 / 0.05) ** 2)
        assert got[k] == pytest.approx(n * 0.05 ** 2)


def test_score_properties():
    d = np.array([0.0, 0.5, 1.0, 2.0, np.inf])
    u = score(d, 1.0, 0.5)
    assert np.all(np.diff(u[:4]) < 0) and u[4] == 0.0  # farther is worse; unreachable 0
    assert score(1.0, 2.0, 0.5) > score(1.0, 1.0, 0.5)  # more gain is better
    assert score(0.0, 1.0, 0.5) == pytest.approx(2.0)  # finite next to the robot
    with pytest.raises(InputError):
        FrontierParams(d0_m=0.0)


def corridor():
    """A 3 x 1 m corridor known up to x = 1 m; walls touched at y = 0 and 1."""
    g = GridGeometry(0.05, 0.0, 0.0, 60, 20)
    st = np.full(g.shape, UNKNOWN, dtype=np.int8)
    st[1:19, 0:20] = FREE
    st[0, 0:20] = OCCUPIED
    st[19, 0:20] = OCCUPIED
    return g, st


def test_find_frontiers_scored_reachable_and_clear():
    g, st = corridor()
    field = CostField(g, st, params=CostParams(inflation_m=0.1, unknown_policy="cost",
                                               unknown_cost=2.0))
    params = FrontierParams(clearance_m=0.2)
    found = find_frontiers(st, field, (0.3, 0.5), params)
    assert found
    assert [f.score for f in found] == sorted((f.score for f in found), reverse=True)
    mask = frontier_mask(st)
    for f in found:
        assert mask[f.iy, f.ix]
        assert params.min_distance_m <= f.distance_m < math.inf
        assert min(f.y_m, 1.0 - f.y_m) >= 0.2  # clear of the touched walls
        assert f.gain_m2 > 0
        assert f.score == pytest.approx(f.gain_m2 / (params.d0_m + f.distance_m))
    best = found[0]
    assert best.x_m == pytest.approx(0.975)  # the open end of the corridor


def test_find_frontiers_none_when_all_known():
    g = GridGeometry(0.05, 0.0, 0.0, 10, 10)
    st = np.full(g.shape, FREE, dtype=np.int8)
    assert find_frontiers(st, CostField(g, st), (0.2, 0.2)) == []


def open_room():
    """A 2 x 2 m room known in a 0.8 m square around its centre: frontier on every side."""
    g = GridGeometry(0.05, 0.0, 0.0, 40, 40)
    st = np.full(g.shape, UNKNOWN, dtype=np.int8)
    st[12:28, 12:28] = FREE
    return g, st


def test_turn_penalty_and_outward_bias_rescore_as_documented():
    g, st = open_room()
    field = CostField(g, st, params=CostParams(inflation_m=0.1))
    here = (1.0, 1.0)
    plain = find_frontiers(st, field, here, FrontierParams())
    # zero weights (the defaults) change nothing, whatever heading and origin are passed
    same = find_frontiers(st, field, here, FrontierParams(), heading_rad=0.3,
                          origin_xy=(0.0, 0.0))
    assert [(f.ix, f.iy, f.score) for f in same] == [(f.ix, f.iy, f.score) for f in plain]
    k = 0.5
    turned = find_frontiers(st, field, here, FrontierParams(turn_m_per_rad=k),
                            heading_rad=0.0)
    for f in turned:
        turn = abs(math.atan2(f.y_m - here[1], f.x_m - here[0]))
        assert f.score == pytest.approx(f.gain_m2 / (0.5 + f.distance_m + k * turn))
    # facing +x: the best frontier lies ahead, not behind
    assert turned[0].x_m > here[0]
    outward = find_frontiers(st, field, here, FrontierParams(outward_per_m=2.0),
                             origin_xy=(0.0, 1.0))
    for f in outward:
        base = f.gain_m2 / (0.5 + f.distance_m)
        assert f.score == pytest.approx(base * (1 + 2.0 * math.hypot(f.x_m, f.y_m - 1.0)))
    assert outward[0].x_m > here[0]  # away from where the robot entered
    with pytest.raises(InputError):
        FrontierParams(turn_m_per_rad=-1.0)


def brute_reachable_gain(st, x0, y0, r_cells, grown):
    """Flood fill from (x0, y0) over 4-neighbours inside the disk, not entering ``grown``."""
    ny, nx = st.shape
    walls = (st == OCCUPIED) | (grown & (st == UNKNOWN))
    if walls[y0, x0]:
        return 0
    seen = {(x0, y0)}
    todo = [(x0, y0)]
    while todo:
        x, y = todo.pop()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            xx, yy = x + dx, y + dy
            if ((xx, yy) in seen or not (0 <= xx < nx and 0 <= yy < ny) or walls[yy, xx]
                    or (xx - x0) ** 2 + (yy - y0) ** 2 > r_cells ** 2):
                continue
            seen.add((xx, yy))
            todo.append((xx, yy))
    return sum(1 for x, y in seen if st[y, x] == UNKNOWN)


@pytest.mark.parametrize("seed", range(4))
def test_reachable_gain_equals_flood_fill(seed):
    from scipy import ndimage

    from tacplan.planners.frontiers import reachable_gain
    rng = np.random.default_rng(seed)
    st = rng.choice(np.array([FREE, OCCUPIED, UNKNOWN], dtype=np.int8), size=(25, 30),
                    p=[0.5, 0.05, 0.45])
    g = GridGeometry(0.05, 0.0, 0.0, 30, 25)
    ix = rng.integers(0, 30, 12)
    iy = rng.integers(0, 25, 12)
    got = reachable_gain(st, g, ix, iy, 0.3, 0.05)
    grown = ndimage.distance_transform_edt(st != OCCUPIED) * 0.05 <= 0.05 + 1e-12
    for k in range(12):
        n = brute_reachable_gain(st, int(ix[k]), int(iy[k]), 0.3 / 0.05, grown)
        assert got[k] == pytest.approx(n * 0.05 ** 2)
    assert np.all(got <= information_gain(st, g, ix, iy, 0.3) + 1e-12)


def walled_corridor():
    """A corridor known up to x = 1 m whose north wall (y = 1) was touched every 0.15 m;
    the ground behind that wall and past the open end is unknown."""
    g = GridGeometry(0.05, 0.0, 0.0, 60, 30)
    st = np.full(g.shape, UNKNOWN, dtype=np.int8)
    st[1:20, 0:20] = FREE
    st[0, 0:20] = OCCUPIED
    st[20, 0:20:3] = OCCUPIED  # separate contacts along the wall, gaps of 0.1 m
    return g, st


def test_a_frontier_behind_a_touched_wall_is_never_chosen():
    g, st = walled_corridor()
    field = CostField(g, st, params=CostParams(inflation_m=0.0, unknown_policy="cost",
                                               unknown_cost=2.0))
    here = (0.5, 0.5)
    # no clearance asked: cells in the gaps between the contacts are candidate targets
    found = find_frontiers(st, field, here, FrontierParams(clearance_m=0.0, wall_close_m=0.1))
    assert found and all(f.x_m > 0.85 for f in found)  # only the open end
    assert found[0].gain_m2 > 0.05
    # the plain gain (wall_close_m = 0) counts the ground behind the wall: the test can fail
    plain = find_frontiers(st, field, here, FrontierParams(clearance_m=0.0, wall_close_m=0.0))
    assert any(f.x_m < 0.85 for f in plain)


def gap_beyond_room():
    """A 1 x 1 m known room, and east of it a corridor 0.35 m wide (walls touched at
    y = 0.325 and 0.725) known to x = 1.5 m: its open end is a frontier in a gap with no
    cell 0.25 m clear of the walls (the most clear, the middle row, is 0.2 m from both)."""
    g = GridGeometry(0.05, 0.0, 0.0, 60, 40)
    st = np.full(g.shape, UNKNOWN, dtype=np.int8)
    st[0:20, 0:20] = FREE
    st[7:14, 20:30] = FREE
    st[6, 20:30] = OCCUPIED
    st[14, 20:30] = OCCUPIED
    return g, st


def test_tight_frontier_is_a_target_at_the_middle_of_its_gap():
    g, st = gap_beyond_room()
    field = CostField(g, st, params=CostParams(inflation_m=0.1, unknown_policy="cost",
                                               unknown_cost=2.0))
    here = (0.5, 0.5)
    plain = find_frontiers(st, field, here, FrontierParams(tile_m=1.0))
    assert plain and all(f.x_m < 1.2 for f in plain)  # the corridor's end is no target
    for s in (1.0, 0.5):
        tight = find_frontiers(st, field, here, FrontierParams(tile_m=1.0, tight_score=s))
        extra = [f for f in tight if f.x_m > 1.2]
        assert len(extra) == 1
        f = extra[0]
        assert (f.ix, f.iy) == (29, 10)  # the open end, the middle row of the gap
        assert f.score == pytest.approx(s * f.gain_m2 / (0.5 + f.distance_m))
        # every clear target is kept as it was
        key = lambda fs: sorted((f.ix, f.iy, f.score) for f in fs)  # noqa: E731
        assert key([f for f in tight if f.x_m <= 1.2]) == key(plain)
    with pytest.raises(InputError, match="tight_score"):
        FrontierParams(tight_score=1.5)


def test_tight_targets_match_brute_force_on_random_maps():
    """Every cluster without a clear cell gets as its target its reachable cell farthest
    from a touched cell (ties: nearest the centroid), checked cell by cell."""
    rng = np.random.default_rng(7)
    c = 0.12
    n_tight = 0
    for _ in range(25):
        g = GridGeometry(0.05, 0.0, 0.0, 24, 18)
        st = random_state(rng, 18, 24)
        here = (0.6, 0.45)
        st[9, 12] = FREE
        field = CostField(g, st, params=CostParams(inflation_m=0.0))
        base = FrontierParams(clearance_m=c, min_cells=1, min_gain_m2=0.0, tile_m=0.3)
        plain = find_frontiers(st, field, here, base)
        tight = find_frontiers(st, field, here, replace(base, tight_score=0.5))
        labels, k = frontier_clusters(frontier_mask(st), g, base.tile_m)
        d = distance_field(field, here, window=known_window(st, g, here, 0.35 + 0.1))
        occ = np.argwhere(st == OCCUPIED)
        by_cluster = {}
        for f in tight:
            by_cluster[labels[f.iy, f.ix]] = f
        got_plain = {(f.ix, f.iy, f.score) for f in plain}
        for lab in range(1, k + 1):
            cells = np.argwhere(labels == lab)  # (iy, ix)
            cy, cx = cells.mean(axis=0)
            ok = [(iy, ix) for iy, ix in cells
                  if math.isfinite(d[iy, ix]) and d[iy, ix] >= base.min_distance_m]
            if not ok:
                assert lab not in by_cluster
                continue
            clear = {(iy, ix): (min(math.hypot(iy - oy, ix - ox) for oy, ox in occ) * 0.05
                                if len(occ) else math.inf) for iy, ix in ok}
            f = by_cluster[lab]
            if max(clear.values()) >= c:
                assert (f.ix, f.iy, f.score) in got_plain
                continue
            n_tight += 1
            best = max(clear.values())
            cand = [(iy, ix) for (iy, ix), v in clear.items() if v == pytest.approx(best)]
            assert (f.iy, f.ix) in cand
            off = [(iy - cy) ** 2 + (ix - cx) ** 2 for iy, ix in cand]
            assert (f.iy - cy) ** 2 + (f.ix - cx) ** 2 == pytest.approx(min(off))
            assert f.score == pytest.approx(0.5 * f.gain_m2 / (0.5 + f.distance_m))
    assert n_tight >= 100  # the maps have tight clusters to check
