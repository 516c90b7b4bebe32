"""The cost field: cell costs, lethal inflation, unknown policy, diffs, integrals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.maps.grid import GridGeometry
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import Q_HALF, CostField, CostParams, Lattice, check_budget

GEOM = GridGeometry(0.1, -1.0, 2.0, 21, 11)


def blank(**params) -> tuple[np.ndarray, CostField]:
    st = np.zeros(GEOM.shape, np.int8)
    st[5, 10] = 1
    return st, CostField(GEOM, st, params=CostParams(**params))


def test_no_memory_no_inflation_costs_one_per_metre():
    _, f = blank()
    assert f.uniform
    assert np.all(f.cost[~f.lethal] == 1.0)
    assert f.lethal.sum() == 1 and np.isinf(f.cost[5, 10])
    pts = np.array([f.cell_centre(0, 0), f.cell_centre(7, 0), f.cell_centre(9, 2)])
    assert f.line_integral(pts) == pytest.approx(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


@pytest.mark.parametrize("radius_cells", [0, 1, 1.5, 3])
def test_inflation_marks_cells_within_the_radius(radius_cells):
    _, f = blank(inflation_m=radius_cells * 0.1)
    iy, ix = np.nonzero(f.lethal)
    d = np.hypot(ix - 10, iy - 5)
    assert np.all(d <= radius_cells + 1e-9)
    yy, xx = np.mgrid[0:11, 0:21]
    assert f.lethal.sum() == np.count_nonzero(np.hypot(xx - 10, yy - 5) <= radius_cells + 1e-9)


def test_memory_weight_and_clip():
    mem = np.zeros(GEOM.shape)
    mem[1, 1], mem[1, 2] = 0.5, 40.0  # 40 is far above m_ref: clipped
    f = CostField(GEOM, np.zeros(GEOM.shape, np.int8), mem,
                  CostParams(memory_weight=2.0, memory_ref=1.0))
    assert f.cost[1, 1] == pytest.approx(2.0) and f.cost[1, 2] == pytest.approx(3.0)
    assert not f.uniform
    assert f.half_axial_q[1, 2] == 3 * Q_HALF


def test_unknown_policies():
    st = np.zeros(GEOM.shape, np.int8)
    st[2, 3] = -1
    assert not CostField(GEOM, st).lethal[2, 3]
    assert CostField(GEOM, st, params=CostParams(unknown_policy="pessimistic")).lethal[2, 3]
    c = CostField(GEOM, st, params=CostParams(unknown_policy="cost", unknown_cost=0.7))
    assert c.cost[2, 3] == pytest.approx(1.7) and c.cost[2, 4] == 1.0
    assert CostParams.parse_unknown("Pessimistic") == ("pessimistic", 0.0)
    assert CostParams.parse_unknown("2.5") == ("cost", 2.5)
    for bad in ("maybe", "-1", "nan"):
        with pytest.raises(InputError, match="unknown-cell"):
            CostParams.parse_unknown(bad)


def test_probability_threshold():
    prob = np.full(GEOM.shape, 0.2)
    prob[4, 4] = 0.6
    st = np.zeros(GEOM.shape, np.int8)
    f = CostField(GEOM, st, params=CostParams(lethal_probability=0.5), probability=prob)
    assert f.lethal.sum() == 1 and f.lethal[4, 4]


@pytest.mark.parametrize("kw", [dict(memory_weight=-1), dict(memory_ref=0),
                                dict(inflation_m=math.nan), dict(unknown_policy="hope"),
                                dict(unknown_cost=-0.1), dict(lethal_probability=1.0)])
def test_invalid_parameters_name_the_field(kw):
    with pytest.raises(InputError, match=next(iter(kw))):
        CostParams(**kw)


def test_invalid_arrays():
    with pytest.raises(InputError, match="shape"):
        CostField(GEOM, np.zeros((3, 3), np.int8))
    with pytest.raises(InputError, match="memory"):
        CostField(GEOM, np.zeros(GEOM.shape, np.int8), np.full(GEOM.shape, -1.0))
    with pytest.raises(InputError, match="FREE/OCCUPIED/UNKNOWN"):
        CostField(GEOM, np.full(GEOM.shape, 5, np.int8))


def test_changed_cells_include_inflation_spread():
    st, f = blank(inflation_m=0.1)
    st2 = st.copy()
    st2[1, 1] = 1
    f2 = f.rebuilt(st2)
    assert f2.version == f.version + 1
    changed = set(f2.changed_cells(f).tolist())
    assert changed == {iy * 21 + ix for ix, iy in [(1, 1), (0, 1), (2, 1), (1, 0), (1, 2)]}
    assert f.changed_cells(f).size == 0
    other = CostField(GridGeometry(0.1, 0.0, 0.0, 3, 3), np.zeros((3, 3), np.int8))
    with pytest.raises(InputError, match="cannot diff"):
        f.changed_cells(other)


def test_arrays_are_read_only():
    _, f = blank()
    with pytest.raises(ValueError):
        f.cost[0, 0] = 5.0


def test_polyline_checks():
    _, f = blank()
    a, b = f.cell_centre(8, 5), f.cell_centre(12, 5)
    assert not f.polyline_clear(np.array([a, b]))
    assert f.polyline_clear(np.array([f.cell_centre(8, 4), f.cell_centre(12, 4)]))
    assert math.isinf(f.line_integral(np.array([a, b])))
    assert not f.polyline_clear(np.array([[-5.0, 2.5], [0.0, 2.5]]))


def test_lattice_heuristic_is_consistent_with_every_edge():
    rng = np.random.default_rng(0)
    mem = rng.random(GEOM.shape) * 2
    f = CostField(GEOM, np.zeros(GEOM.shape, np.int8), mem, CostParams(memory_weight=1.0))
    lat = Lattice(f)
    goal = lat.pad(3, 7)
    for ix in range(1, 20):
        for iy in range(1, 10):
            u = lat.pad(ix, iy)
            for off in (1, -1, lat.W, -lat.W, lat.W + 1, lat.W - 1, -lat.W + 1, -lat.W - 1):
                c = lat.edge(u, u + off)
                assert c is not None
                assert lat.heuristic(u, goal) <= c + lat.heuristic(u + off, goal)


@pytest.mark.parametrize("bad", [0, -2.0, math.nan, math.inf, "soon"])
def test_check_budget(bad):
    with pytest.raises(InputError, match="budget_s"):
        check_budget(bad)
    assert check_budget(None) is None and check_budget(0.25) == 0.25
    with pytest.raises(InputError, match="required"):
        check_budget(None, required=True)


@pytest.mark.parametrize("inflation_cells", [0, 1.5])
def test_clearance_band_against_brute_force(inflation_cells):
    """The band's extra cost at every cell from its definition: the distance to the
    nearest source by brute force over all source cells."""
    rng = np.random.default_rng(3)
    st = rng.choice(np.array([0, 0, 0, 0, 0, 0, 1], np.int8), GEOM.shape)
    params = CostParams(inflation_m=inflation_cells * 0.1, clearance_m=0.25,
                        clearance_cost=2.0)
    f = CostField(GEOM, st, params=params)
    sy, sx = np.nonzero(st == 1)
    yy, xx = np.mgrid[0:GEOM.ny, 0:GEOM.nx]
    d = np.min(np.hypot(xx[..., None] - sx, yy[..., None] - sy), axis=-1) * 0.1
    r = inflation_cells * 0.1
    want = np.where((d > r + 1e-9) & (d < r + 0.25), 2.0 * (r + 0.25 - d) / 0.25, 0.0)
    free = ~f.lethal
    assert np.allclose(f.cost[free], 1.0 + want[free], atol=1e-12)
    assert np.array_equal(f.lethal, d <= r + 1e-9)
    assert not f.uniform
    # a path along a wall pays the band, one clear of it does not
    assert CostParams(clearance_m=0.2).banded is False
    assert CostField(GEOM, st, params=CostParams(inflation_m=r)).uniform


def test_clearance_band_centres_a_path_in_a_gap():
    """A corridor with a block on its south wall, start and goal low beside it: without
    the band the shortest path grazes the inflated block; with it the path keeps off."""
    geom = GridGeometry(0.05, 0.0, 0.0, 40, 15)
    st = np.zeros(geom.shape, np.int8)
    st[0, :] = st[14, :] = 1
    st[1:4, 18:22] = 1  # the block: rows 1-3, lethal to row 5 with the inflation
    goals = ((0.125, 0.175), (1.875, 0.175))
    near = []
    for band in (0.0, 0.15):
        f = CostField(geom, st, params=CostParams(inflation_m=0.1, clearance_m=band,
                                                  clearance_cost=3.0 if band else 0.0))
        res = AStarPlanner(f).plan(*goals)
        pts = res.path.points
        over = pts[(pts[:, 0] > 0.9) & (pts[:, 0] < 1.1)]
        near.append(float(over[:, 1].min()))
    assert near[0] == pytest.approx(0.325)  # grazing the inflated block (top 0.2 + 0.1)
    assert near[1] > near[0] + 0.04


def test_invalid_clearance_names_the_field():
    with pytest.raises(InputError, match="clearance_cost"):
        CostParams(clearance_cost=-1.0)
    with pytest.raises(InputError, match="clearance_m"):
        CostParams(clearance_m=math.inf)


def _same_field(a: CostField, b: CostField) -> None:
    for name in ("state", "memory", "source", "lethal", "band", "half_axial_q", "half_diag_q",
                 "cost"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.uniform == b.uniform and a.version == b.version


@pytest.mark.parametrize("policy", ["optimistic", "pessimistic", "cost"])
@pytest.mark.parametrize("inflation_cells", [0, 1, 2.5])
@pytest.mark.parametrize("band_cells", [0, 2.5])
def test_incremental_update_equals_a_full_rebuild(policy, inflation_cells, band_cells):
    """Random change sequences: ``updated`` is bit-identical to a rebuild, and the cells it
    reports are exactly those whose half-edge costs changed."""
    rng = np.random.default_rng(int(inflation_cells * 10) + len(policy) + int(band_cells))
    geom = GridGeometry(0.1, -0.5, 0.3, 23, 17)
    params = CostParams(memory_weight=1.5, inflation_m=inflation_cells * 0.1,
                        unknown_policy=policy, unknown_cost=0.8,
                        clearance_m=band_cells * 0.1, clearance_cost=1.7)
    st = rng.choice(np.array([-1, 0, 0, 0, 1], np.int8), geom.shape)
    mem = rng.random(geom.shape) * (rng.random(geom.shape) < 0.3)
    f = CostField(geom, st, mem, params)
    for step in range(60):
        k = int(rng.integers(0, 12)) if step % 10 else int(rng.integers(100, 300))
        cells = rng.choice(geom.size, k)
        st2, mem2 = f.state.copy(), f.memory.copy()
        st2.ravel()[cells] = rng.choice(np.array([-1, 0, 1], np.int8), k)
        mem2.ravel()[cells] = rng.random(k) * 2
        per_cell = step % 3 == 0 and len(np.unique(cells)) == k
        if per_cell:
            g2, changed = f.updated(cells, st2.ravel()[cells], mem2.ravel()[cells])
        else:
            g2, changed = f.updated(cells, st2, mem2)
        full = CostField(geom, st2, mem2, params, version=f.version + 1)
        _same_field(g2, full)
        assert np.array_equal(changed, full.changed_cells(f))
        f = g2


def test_incremental_update_with_probability_and_errors():
    geom = GridGeometry(0.1, 0.0, 0.0, 12, 9)
    rng = np.random.default_rng(4)
    prob = rng.random(geom.shape)
    params = CostParams(lethal_probability=0.7, inflation_m=0.15)
    st = np.zeros(geom.shape, np.int8)
    f = CostField(geom, st, params=params, probability=prob)
    for _ in range(20):
        cells = rng.choice(geom.size, 4, replace=False)
        p2 = f.probability.copy()
        p2.ravel()[cells] = rng.random(4)
        g2, changed = f.updated(cells, f.state, probability=p2)
        full = CostField(geom, f.state, params=params, probability=p2, version=f.version + 1)
        _same_field(g2, full)
        assert np.array_equal(changed, full.changed_cells(f))
        f = g2
    with pytest.raises(InputError, match="flat indices"):
        f.updated([geom.size], f.state)
    with pytest.raises(InputError, match="shape"):
        f.updated([1, 2], np.zeros(5, np.int8))
    with pytest.raises(InputError, match="distinct"):
        f.updated([1, 1], np.zeros(2, np.int8))
    with pytest.raises(InputError, match="FREE/OCCUPIED/UNKNOWN"):
        f.updated([1], np.array([7], np.int8))
    same, changed = f.updated([], f.state)
    assert changed.size == 0 and same.version == f.version + 1


def test_updated_shares_unchanged_arrays():
    st, f = blank(inflation_m=0.1)
    g2, changed = f.updated([0], st)
    assert changed.size == 0
    assert g2.lethal is f.lethal and g2.half_axial_q is f.half_axial_q
