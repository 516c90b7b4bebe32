"""The cost field: cell costs, lethal inflation, unknown policy, diffs, integrals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.maps.grid import GridGeometry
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
