"""OMPL RRT* on the cost field: validity re-checked with fcl, cost against A*, seeding."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.maps.collision import FootprintChecker
from tacplan.maps.grid import GridGeometry
from tacplan.planners.astar import AStarPlanner
from tacplan.planners.costs import CostField
from tacplan.planners.rrt_star import RRTStarPlanner
from tacplan.types import PlanStatus, Pose2
from tests.planners import figure8_field


def dense_valid(field: CostField, pts: np.ndarray) -> bool:
    """Point checks every r/16 against the lethal mask, and an fcl box footprint.

    A point in a non-lethal cell is farther than ``R − r√2`` from every occupied cell
    (R = inflation radius), so a square of side ``√2·R − 2r`` around it must not collide.
    """
    r = field.geometry.resolution_m
    if not field.polyline_clear(pts, step_m=r / 16):
        return False
    side = math.sqrt(2) * field.params.inflation_m - 2 * r - 1e-3
    if side <= 0:
        return True
    fp = FootprintChecker(side, side)
    fp.set_cells(field.geometry, field.source)
    for a, b in itertools.pairwise(pts):
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        n = max(1, math.ceil(np.hypot(*(b - a)) / (r / 4)))
        for t in np.linspace(0.0, 1.0, n + 1):
            x, y = a + (b - a) * t
            if fp.hits_cells(Pose2(float(x), float(y), yaw)):
                return False
    return True


def fig8_ends(field):
    s = field.cell_centre(*field.locate(1.2, 0.5))
    g = field.cell_centre(*field.locate(1.2, 4.3))
    return s, g


@pytest.mark.parametrize("algorithm,memory", [("rrtstar", False), ("informed", False),
                                              ("bitstar", False), ("rrtstar", True)])
def test_figure8_cost_within_5_percent_of_astar_and_valid(algorithm, memory):
    field = figure8_field(memory=memory)
    s, g = fig8_ends(field)
    ref = AStarPlanner(field).plan(s, g)
    assert ref.status is PlanStatus.OK
    r = RRTStarPlanner(field, budget_s=0.5, algorithm=algorithm, seed=3).plan(s, g)
    assert r.status is PlanStatus.OK
    assert r.time_ms < 600
    assert r.cost <= 1.05 * ref.cost, (r.cost, ref.cost)
    assert r.cost == pytest.approx(field.line_integral(r.path.points))
    assert np.allclose(r.path.points[0], s) and np.allclose(r.path.points[-1], g)
    assert dense_valid(field, r.path.points)


def test_se2_space_gives_valid_paths():
    field = figure8_field()
    s, g = fig8_ends(field)
    r = RRTStarPlanner(field, budget_s=0.3, space="se2").plan(s, g)
    assert r.status is PlanStatus.OK
    assert dense_valid(field, r.path.points)


def test_start_next_to_an_obstacle_is_joined_inside_its_cell():
    field = figure8_field(inflation_m=0.0)
    # 1 mm from the wall cells' edge: the conservative OMPL check would refuse it.
    start = (0.001, 2.4)
    r = RRTStarPlanner(field, budget_s=0.2).plan(start, (2.0, 2.4))
    assert r.status is PlanStatus.OK
    assert tuple(r.path.points[0]) == start
    assert field.polyline_clear(r.path.points, step_m=0.025 / 16)


def test_seeded_iteration_limited_runs_are_reproducible():
    field = figure8_field()
    s, g = fig8_ends(field)
    kw = dict(budget_s=20.0, max_iterations=800, seed=11)
    a = RRTStarPlanner(field, **kw).plan(s, g)
    b = RRTStarPlanner(field, **kw).plan(s, g)
    assert a.status is PlanStatus.OK
    assert np.array_equal(a.path.points, b.path.points)
    code = (
        "import json; from tests.planners import figure8_field;"
        "from tacplan.planners.rrt_star import RRTStarPlanner;"
        "f = figure8_field(); s = f.cell_centre(*f.locate(1.2, 0.5));"
        "g = f.cell_centre(*f.locate(1.2, 4.3));"
        "r = RRTStarPlanner(f, budget_s=20.0, max_iterations=800, seed=11).plan(s, g);"
        "print(json.dumps(r.path.points.tolist()))")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=root, check=False)
    assert out.returncode == 0, out.stderr
    assert np.array_equal(np.array(json.loads(out.stdout)), a.path.points)
    assert "leaked" not in out.stderr


def test_straight_line_on_a_uniform_field_is_immediate():
    f = CostField(GridGeometry(0.05, 0.0, 0.0, 40, 40), np.zeros((40, 40), np.int8))
    r = RRTStarPlanner(f, budget_s=0.5).plan((0.1, 0.1), (1.9, 1.3))
    assert r.status is PlanStatus.OK and len(r.path) == 2 and r.expansions == 0
    assert r.cost == pytest.approx(math.hypot(1.8, 1.2))


def test_disconnected_goal_is_no_path_without_sampling():
    st = np.zeros((20, 40), np.int8)
    st[:, 20] = 1
    f = CostField(GridGeometry(0.05, 0.0, 0.0, 40, 20), st)
    r = RRTStarPlanner(f, budget_s=5.0).plan((0.2, 0.5), (1.8, 0.5))
    assert r.status is PlanStatus.NO_PATH and r.time_ms < 100


def test_tiny_budget_can_time_out():
    field = figure8_field()
    s, g = fig8_ends(field)
    r = RRTStarPlanner(field, budget_s=1e-4).plan(s, g)
    assert r.status in (PlanStatus.TIMEOUT, PlanStatus.OK)
    if r.status is PlanStatus.TIMEOUT:
        assert r.path is None


@pytest.mark.parametrize("kw,match", [(dict(algorithm="prm"), "algorithm"),
                                      (dict(space="se3"), "space"),
                                      (dict(seed=0), "seed"),
                                      (dict(budget_s=None), "required"),
                                      (dict(max_iterations=0), "max_iterations"),
                                      (dict(range_m=-1.0), "range_m")])
def test_invalid_options(kw, match):
    with pytest.raises(InputError, match=match):
        RRTStarPlanner(figure8_field(), **kw)
