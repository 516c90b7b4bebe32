"""D* Lite and A* against a scipy Dijkstra oracle on the same 8-connected graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.maps.grid import GridGeometry
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField
from tacplan.planners.dstar_lite import DStarLitePlanner
from tacplan.types import PlanStatus
from tests.planners import centre_of_flat, oracle_cost, random_field


def same(a: float, b: float) -> bool:
    return (math.isinf(a) and math.isinf(b)) or abs(a - b) <= 1e-9


def check_path(field: CostField, res) -> None:
    """Consecutive cells 8-adjacent, none lethal, no corner cut, cost = integral."""
    if res.status is not PlanStatus.OK:
        return
    g = field.geometry
    pts = res.path.points
    ix, iy = g.world_to_cell(pts[:, 0], pts[:, 1])
    assert not field.lethal[iy, ix].any()
    d = np.abs(np.diff(ix)), np.abs(np.diff(iy))
    assert np.all(np.maximum(*d) == 1)
    for k in np.flatnonzero((d[0] == 1) & (d[1] == 1)):
        assert not field.lethal[iy[k], ix[k + 1]] and not field.lethal[iy[k + 1], ix[k]]
    assert res.cost == pytest.approx(field.line_integral(pts), rel=1e-9, abs=1e-12)
    assert res.length_m == pytest.approx(res.path.length_m, rel=1e-12, abs=1e-12)


def endpoints(rng, field):
    free = np.flatnonzero(~field.lethal.ravel())
    if len(free) == 0:
        return None
    a, b = rng.choice(free, 2)
    return int(a), int(b)


def test_random_grids_match_dijkstra():
    """>= 500 random grids (2-30 cells a side, obstacles, unknowns, memory, inflation)."""
    rng = np.random.default_rng(20240501)
    checked = 0
    for _ in range(520):
        nx, ny = (int(v) for v in rng.integers(2, 31, 2))
        field = random_field(rng, nx, ny, inflation_m=float(rng.choice([0.0, 0.0, 0.1, 0.15])))
        ends = endpoints(rng, field)
        if ends is None:
            continue
        a, b = ends
        s, g = centre_of_flat(field, a), centre_of_flat(field, b)
        want = oracle_cost(field, a, b)
        ra = AStarPlanner(field).plan(s, g)
        rd = DStarLitePlanner(field).plan(s, g)
        assert same(ra.cost, want), (ra.status, ra.cost, want)
        assert same(rd.cost, want), (rd.status, rd.cost, want)
        assert (ra.status is PlanStatus.OK) == math.isfinite(want)
        check_path(field, ra)
        check_path(field, rd)
        checked += 1
    assert checked >= 500


def test_random_replans_with_moving_start():
    """D* Lite stays equal to A* and Dijkstra through random cell changes and start moves."""
    rng = np.random.default_rng(7)
    replans = 0
    for _ in range(60):
        nx, ny = (int(v) for v in rng.integers(8, 26, 2))
        field = random_field(rng, nx, ny, inflation_m=float(rng.choice([0.0, 0.1])))
        ends = endpoints(rng, field)
        if ends is None:
            continue
        s_flat, goal_flat = ends
        goal = centre_of_flat(field, goal_flat)
        dstar = DStarLitePlanner(field)
        res = dstar.plan(centre_of_flat(field, s_flat), goal)
        for _ in range(12):
            state = field.state.copy().ravel()
            mem = field.memory.copy().ravel()
            cells = rng.choice(nx * ny, int(rng.integers(1, 8)))
            state[cells] = rng.choice([-1, 0, 0, 1], len(cells))
            mem[cells] = rng.random(len(cells)) * 2
            field = field.rebuilt(state.reshape(ny, nx), mem.reshape(ny, nx))
            dstar.update(field)
            if res.status is PlanStatus.OK and len(res.path) > 1:  # the robot moves on
                p = res.path.points[min(len(res.path) - 1, int(rng.integers(1, 4)))]
                ix, iy = field.locate(*p)
                s_flat = iy * nx + ix
            if field.lethal.ravel()[s_flat]:
                free = np.flatnonzero(~field.lethal.ravel())
                if len(free) == 0:
                    break
                s_flat = int(rng.choice(free))
            start = centre_of_flat(field, s_flat)
            res = dstar.plan(start, goal)
            want = oracle_cost(field, s_flat, goal_flat)
            ra = AStarPlanner(field).plan(start, goal)
            assert same(res.cost, want), (res.status, res.cost, want)
            assert same(ra.cost, want)
            check_path(field, res)
            replans += 1
    assert replans >= 500


def test_no_memory_no_inflation_gives_the_optimal_8_connected_length():
    """Cost = length = float Dijkstra over octile steps (independent of the quantisation)."""
    rng = np.random.default_rng(3)
    for _ in range(80):
        nx, ny = (int(v) for v in rng.integers(5, 30, 2))
        geom = GridGeometry(0.05, 0.0, 0.0, nx, ny)
        state = (rng.random((ny, nx)) < rng.uniform(0, 0.35)).astype(np.int8)
        field = CostField(geom, state)
        ends = endpoints(rng, field)
        if ends is None:
            continue
        a, b = ends
        want = oracle_cost(field, a, b, quantised=False)
        for planner in (AStarPlanner(field), DStarLitePlanner(field)):
            r = planner.plan(centre_of_flat(field, a), centre_of_flat(field, b))
            if math.isinf(want):
                assert r.status is PlanStatus.NO_PATH
                continue
            assert r.cost == pytest.approx(want, rel=1e-9)
            assert r.length_m == pytest.approx(want, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nx=st.integers(1, 16), ny=st.integers(1, 16))
def test_cost_is_symmetric_and_bounded_below_by_the_octile_distance(seed, nx, ny):
    """c >= 1, so cost >= octile length; the graph is undirected, so s->g costs g->s."""
    rng = np.random.default_rng(seed)
    field = random_field(rng, nx, ny)
    ends = endpoints(rng, field)
    if ends is None:
        return
    a, b = ends
    s, g = centre_of_flat(field, a), centre_of_flat(field, b)
    fwd, back = AStarPlanner(field).plan(s, g), DStarLitePlanner(field).plan(g, s)
    assert same(fwd.cost, back.cost)
    if fwd.status is PlanStatus.OK:
        dx, dy = abs(a % nx - b % nx), abs(a // nx - b // nx)
        octile = field.geometry.resolution_m * (max(dx, dy) + (math.sqrt(2) - 1) * min(dx, dy))
        assert fwd.cost >= octile * (1 - 1e-9)
        assert fwd.cost >= fwd.length_m * (1 - 1e-9)
