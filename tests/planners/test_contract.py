"""The GlobalPlanner contract, run against every registered planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.errors import GeometryError, InputError
from tacplan.maps.grid import GridGeometry
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.protocol import PLANNERS, GlobalPlanner, make_planner
from tacplan.types import PlanResult, PlanStatus

NAMES = sorted(PLANNERS)
FAST = {"rrtstar": {"budget_s": 0.2}, "astar": {}, "dstar": {}}


def room(nx=40, ny=30, res=0.05) -> CostField:
    """A walled room with a wall across the middle that has a gap near the top."""
    geom = GridGeometry(res, 0.0, 0.0, nx, ny)
    st = np.zeros((ny, nx), np.int8)
    st[0, :] = st[-1, :] = st[:, 0] = st[:, -1] = 1
    st[: ny - 6, nx // 2] = 1
    return CostField(geom, st)


def make(name, field, **kw):
    return make_planner(name, field, **{**FAST[name], **kw})


@pytest.mark.parametrize("name", NAMES)
def test_conforms_and_finds_a_valid_path(name):
    f = room()
    p = make(name, f)
    assert isinstance(p, GlobalPlanner)
    assert p.field is f and p.name == name
    s, g = (0.3, 0.3), (1.7, 0.3)
    r = p.plan(s, g)
    assert isinstance(r, PlanResult)
    assert r.status is PlanStatus.OK
    pts = r.path.points
    assert f.locate(*pts[0]) == f.locate(*s) and f.locate(*pts[-1]) == f.locate(*g)
    assert f.polyline_clear(pts, step_m=f.geometry.resolution_m / 16)
    assert r.length_m == pytest.approx(r.path.length_m)
    assert r.cost >= r.length_m * (1 - 1e-9)
    assert r.cost == pytest.approx(f.line_integral(pts), rel=1e-6)
    assert r.time_ms >= 0 and r.expansions >= 0
    assert np.max(pts[:, 1]) > 1.0  # it went through the gap near the top


@pytest.mark.parametrize("name", NAMES)
def test_blocked_ends_and_unreachable_goals_are_statuses(name):
    f = room()
    p = make(name, f)
    assert p.plan((0.0 + 0.01, 0.3), (1.7, 0.3)).status is PlanStatus.START_BLOCKED
    assert p.plan((0.3, 0.3), (1.0 + 0.01, 0.3)).status is PlanStatus.GOAL_BLOCKED
    st = f.state.copy()
    st[:, f.geometry.nx // 2] = 1  # close the gap
    p.update(f.rebuilt(st))
    r = p.plan((0.3, 0.3), (1.7, 0.3))
    assert r.status is PlanStatus.NO_PATH
    assert r.path is None and math.isinf(r.cost)


@pytest.mark.parametrize("name", NAMES)
def test_bad_coordinates_raise_errors_naming_the_value(name):
    p = make(name, room())
    with pytest.raises(GeometryError, match="start"):
        p.plan((math.nan, 0.3), (1.7, 0.3))
    with pytest.raises(GeometryError, match="goal"):
        p.plan((0.3, 0.3), (1.7, math.inf))
    with pytest.raises(InputError, match=r"goal \(7, 0.3\) is outside"):
        p.plan((0.3, 0.3), (7.0, 0.3))
    with pytest.raises(InputError, match="start"):
        p.plan((-0.1, 0.3), (1.7, 0.3))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("budget", [0.0, -1.0, math.nan, math.inf])
def test_bad_budgets_raise(name, budget):
    with pytest.raises(InputError, match="budget_s"):
        make_planner(name, room(), budget_s=budget)


def test_unknown_planner_name():
    with pytest.raises(InputError, match="'prm'"):
        make_planner("prm", room())


@pytest.mark.parametrize("name", NAMES)
def test_degenerate_maps(name):
    one = CostField(GridGeometry(0.1, 0.0, 0.0, 1, 1), np.zeros((1, 1), np.int8))
    r = make(name, one).plan((0.02, 0.03), (0.07, 0.08))
    assert r.status is PlanStatus.OK and r.cost < 0.1
    geom = GridGeometry(0.1, 0.0, 0.0, 12, 9)
    unknown = np.full((9, 12), -1, np.int8)
    opt = CostField(geom, unknown)
    assert make(name, opt).plan((0.05, 0.05), (1.15, 0.85)).status is PlanStatus.OK
    pes = CostField(geom, unknown, params=CostParams(unknown_policy="pessimistic"))
    assert make(name, pes).plan((0.05, 0.05), (1.15, 0.85)).status is PlanStatus.START_BLOCKED
    full = CostField(geom, np.ones((9, 12), np.int8))
    assert make(name, full).plan((0.05, 0.05), (1.15, 0.85)).status is PlanStatus.START_BLOCKED


@pytest.mark.parametrize("name", NAMES)
def test_update_makes_the_planner_avoid_a_new_obstacle(name):
    geom = GridGeometry(0.05, 0.0, 0.0, 40, 20)
    f = CostField(geom, np.zeros((20, 40), np.int8))
    p = make(name, f)
    s, g = (0.125, 0.525), (1.875, 0.525)
    first = p.plan(s, g)
    assert first.status is PlanStatus.OK
    st = f.state.copy()
    st[4:16, 20] = 1
    f2 = f.rebuilt(st)
    p.update(f2)
    assert p.field is f2
    second = p.plan(s, g)
    assert second.status is PlanStatus.OK
    assert f2.polyline_clear(second.path.points, step_m=0.05 / 16)
    assert second.cost > first.cost


@pytest.mark.parametrize("name", NAMES)
def test_memory_raises_the_cost_and_bends_the_path(name):
    geom = GridGeometry(0.05, 0.0, 0.0, 40, 20)
    mem = np.zeros((20, 40))
    mem[5:15, 15:25] = 5.0
    plain = CostField(geom, np.zeros((20, 40), np.int8), mem)
    weighted = CostField(geom, np.zeros((20, 40), np.int8), mem,
                         CostParams(memory_weight=4.0))
    s, g = (0.125, 0.525), (1.875, 0.525)
    a = make(name, plain).plan(s, g)
    b = make(name, weighted).plan(s, g)
    assert a.status is b.status is PlanStatus.OK
    assert b.length_m > a.length_m  # detours around the remembered contacts
    assert b.cost < a.length_m * 5.0  # far cheaper than going through (cost 5 per m)
