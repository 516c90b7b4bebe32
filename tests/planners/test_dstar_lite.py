"""T-D* Lite specifics: incremental repair, moving start, budgets, resets."""

from __future__ import annotations

import numpy as np
import pytest

from tacplan.maps.grid import GridGeometry
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField, CostParams
from tacplan.planners.dstar_lite import DStarLitePlanner
from tacplan.types import PlanStatus


def open_field(n=60) -> CostField:
    rng = np.random.default_rng(5)
    st = (rng.random((n, n)) < 0.08).astype(np.int8)
    st[:3, :3] = st[-3:, -3:] = 0
    return CostField(GridGeometry(0.05, 0.0, 0.0, n, n), st)


def test_repair_after_blocking_cells_ahead_is_cheap_and_exact():
    f = open_field()
    s, g = f.cell_centre(1, 1), f.cell_centre(58, 58)
    d = DStarLitePlanner(f)
    first = d.plan(s, g)
    assert first.status is PlanStatus.OK
    pts = first.path.points
    st = f.state.copy()
    for p in pts[5:10]:
        ix, iy = f.locate(*p)
        st[iy, ix] = 1
    f2 = f.rebuilt(st)
    d.update(f2)
    moved = pts[2]
    again = d.plan(moved, g)
    scratch = AStarPlanner(f2).plan(moved, g)
    assert again.status is PlanStatus.OK
    assert again.cost == scratch.cost
    assert 0 < d.repaired_cells <= 5 * 9
    assert again.expansions < first.expansions


def test_moving_start_without_changes_reuses_the_search():
    f = open_field()
    g = f.cell_centre(58, 58)
    d = DStarLitePlanner(f)
    first = d.plan(f.cell_centre(1, 1), g)
    nxt = first.path.points[4]
    again = d.plan(nxt, g)
    assert again.expansions <= 2
    assert again.cost == AStarPlanner(f).plan(nxt, g).cost


def test_no_change_update_is_a_no_op():
    f = open_field()
    d = DStarLitePlanner(f)
    d.plan(f.cell_centre(1, 1), f.cell_centre(58, 58))
    d.update(f.rebuilt(f.state))
    assert d.plan(f.cell_centre(1, 1), f.cell_centre(58, 58)).expansions == 0
    assert d.repaired_cells == 0


def test_timeout_is_a_status_and_the_search_resumes():
    f = open_field(120)
    s, g = f.cell_centre(1, 1), f.cell_centre(118, 118)
    d = DStarLitePlanner(f, max_expansions=1500)
    first = d.plan(s, g)
    assert first.status is PlanStatus.TIMEOUT and first.path is None
    total = first.expansions
    for _ in range(50):
        r = d.plan(s, g)
        total += r.expansions
        if r.status is PlanStatus.OK:
            break
    assert r.status is PlanStatus.OK
    assert r.cost == AStarPlanner(f).plan(s, g).cost
    a = AStarPlanner(f, max_expansions=1500).plan(s, g)
    assert a.status is PlanStatus.TIMEOUT


def test_new_goal_and_new_geometry_restart_the_search():
    f = open_field()
    d = DStarLitePlanner(f)
    s = f.cell_centre(1, 1)
    d.plan(s, f.cell_centre(58, 58))
    g2 = f.cell_centre(30, 50)
    assert d.plan(s, g2).cost == AStarPlanner(f).plan(s, g2).cost
    small = CostField(GridGeometry(0.05, 0.0, 0.0, 10, 10), np.zeros((10, 10), np.int8))
    d.update(small)
    r = d.plan((0.025, 0.025), (0.475, 0.475))
    assert r.status is PlanStatus.OK and r.cost == AStarPlanner(small).plan(
        (0.025, 0.025), (0.475, 0.475)).cost


def test_goal_blocked_then_freed_again():
    f = open_field()
    d = DStarLitePlanner(f)
    s, g = f.cell_centre(1, 1), f.cell_centre(58, 58)
    ok = d.plan(s, g)
    st = f.state.copy()
    st[58, 58] = 1
    d.update(f.rebuilt(st))
    assert d.plan(s, g).status is PlanStatus.GOAL_BLOCKED
    d.update(f.rebuilt(f.state))
    assert d.plan(s, g).cost == ok.cost


def test_memory_change_reroutes():
    geom = GridGeometry(0.05, 0.0, 0.0, 30, 12)
    f = CostField(geom, np.zeros((12, 30), np.int8), params=CostParams(memory_weight=10.0))
    d = DStarLitePlanner(f)
    s, g = f.cell_centre(1, 6), f.cell_centre(28, 6)
    straight = d.plan(s, g)
    mem = np.zeros((12, 30))
    mem[2:10, 14] = 1.0
    f2 = f.rebuilt(f.state, mem)
    d.update(f2)
    r = d.plan(s, g)
    assert r.cost == AStarPlanner(f2).plan(s, g).cost
    assert r.cost > straight.cost


def test_explicit_changed_cells_match_the_diff_through_random_changes():
    """update(field, changed) from CostField.updated repairs exactly like the diff path."""
    rng = np.random.default_rng(11)
    f = open_field(50)
    f = CostField(f.geometry, f.state, rng.random(f.geometry.shape),
                  CostParams(memory_weight=2.0, inflation_m=0.05))
    g = f.cell_centre(48, 48)
    by_list, by_diff = DStarLitePlanner(f), DStarLitePlanner(f)
    start = f.cell_centre(1, 1)
    for _ in range(40):
        a = by_list.plan(start, g)
        b = by_diff.plan(start, g)
        assert a.cost == b.cost == AStarPlanner(by_list.field).plan(start, g).cost
        if a.path is not None and len(a.path) > 3:
            start = tuple(a.path.points[2])
        cells = rng.choice(f.geometry.size, int(rng.integers(1, 9)))
        st = f.state.copy()
        mem = f.memory.copy()
        st.ravel()[cells] = rng.choice(np.array([0, 0, 1], np.int8), len(cells))
        mem.ravel()[cells] = rng.random(len(cells)) * 2
        st[1, 1] = st[48, 48] = 0
        f, changed = f.updated(cells, st, mem)
        by_list.update(f, changed)
        by_diff.update(f)
        if f.lethal[f.locate(*start)[::-1]]:
            start = f.cell_centre(1, 1)


def test_reused_path_tail_is_valid_and_optimal():
    """After a repair the returned path (prefix + reused tail) is contiguous, clear and
    costs what A* finds."""
    f = open_field(80)
    s, g = f.cell_centre(1, 1), f.cell_centre(78, 78)
    d = DStarLitePlanner(f)
    pts = d.plan(s, g).path.points
    st = f.state.copy()
    for p in pts[8:11]:
        ix, iy = f.locate(*p)
        st[iy, ix] = 1
    cells = np.flatnonzero(st.ravel() != f.state.ravel())
    f2, changed = f.updated(cells, st)
    d.update(f2, changed)
    r = d.plan(tuple(pts[3]), g)
    assert r.cost == AStarPlanner(f2).plan(tuple(pts[3]), g).cost
    q = r.path.points
    steps = np.abs(np.diff(q, axis=0)) / f.geometry.resolution_m
    assert np.all(np.isclose(steps.max(axis=1), 1.0))
    assert f2.polyline_clear(q)
    assert r.cost == pytest.approx(f2.line_integral(q), rel=1e-9)
