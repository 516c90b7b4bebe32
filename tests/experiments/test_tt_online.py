"""Tactile traversability online: the fast widest path and clearance against brute force and
the Dijkstra oracle, the running bound on random touch-built worlds against the true map, the
throttle, and the /tt topic, the row columns and ``tacplan run --json`` of a real trial."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.cli import main
from tacplan.config import DEFAULT
from tacplan.experiments.campaign import ROW_COLUMNS, trial_row_full
from tacplan.experiments.compare import METRIC_KEYS
from tacplan.experiments.metrics import (
    RouteTT,
    clearance_field,
    route_tt_fields,
    tactile_traversability,
    tt_at,
    widest_path_value,
)
from tacplan.experiments.trial import TrialSpecIn, run_trial
from tacplan.logs import read_log
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel

RING = (Path(__file__).resolve().parents[1] / "data" / "ring.toml").read_text()
NEW_COLUMNS = ("tt_early_m", "tt_final_m", "contact_rate_early_hz", "dwell_early_frac")


def _brute_clearance(free: np.ndarray, res: float) -> np.ndarray:
    """Distance to the nearest non-free cell centre, cells off the grid counting as non-free
    (a one-cell ring around it is enough: every off-grid cell is farther than the ring)."""
    ny, nx = free.shape
    blocked = [(i, j) for i in range(-1, ny + 1) for j in range(-1, nx + 1)
               if not (0 <= i < ny and 0 <= j < nx and free[i, j])]
    out = np.zeros(free.shape)
    for i, j in zip(*np.nonzero(free), strict=True):
        out[i, j] = min(math.hypot(i - a, j - b) for a, b in blocked) * res
    return out


def _oracle_to_set(free, phi, start, goal_mask, connectivity=8) -> float:
    """The Dijkstra oracle to a goal set: the best over its cells."""
    cells = list(zip(*np.nonzero(goal_mask), strict=True))
    return max((tactile_traversability(free, phi, 0.0, start, (int(i), int(j)), 0.0,
                                       connectivity).value for i, j in cells),
               default=-math.inf)


grids = st.tuples(st.integers(1, 7), st.integers(1, 7)).flatmap(
    lambda s: st.tuples(
        st.lists(st.booleans(), min_size=s[0] * s[1], max_size=s[0] * s[1]),
        st.lists(st.sampled_from([-0.1, 0.0, 0.05, 0.1, 0.2, 0.3]), min_size=s[0] * s[1],
                 max_size=s[0] * s[1]),
        st.just(s), st.integers(0, s[0] * s[1] - 1), st.integers(0, s[0] * s[1] - 1)))


HINTS = st.one_of(st.none(), st.just(-math.inf), st.just(math.inf),
                 st.sampled_from([-0.1, 0.0, 0.05, 0.1, 0.2, 0.3]), st.floats(-0.3, 0.5))


@settings(max_examples=400, deadline=None)
@given(grids, st.sampled_from([4, 8]), HINTS)
def test_widest_path_value_equals_the_dijkstra_oracle(g, connectivity, hint):
    free_l, phi_l, shape, a, b = g
    free = np.array(free_l).reshape(shape)
    phi = np.array(phi_l).reshape(shape)  # few distinct values: ties everywhere
    start, goal = divmod(a, shape[1]), divmod(b, shape[1])
    want = tactile_traversability(free, phi, 0.0, start, goal, 0.0, connectivity).value
    assert widest_path_value(free, phi, start, goal, connectivity) == want
    assert widest_path_value(free, phi, start, goal, connectivity, hint_m=hint) == want
    # a goal set: the best of its cells
    gm = np.zeros(shape, dtype=bool)
    gm[goal] = True
    gm[divmod((a + b) % (shape[0] * shape[1]), shape[1])] = True
    want = _oracle_to_set(free, phi, start, gm, connectivity)
    assert widest_path_value(free, phi, start, gm, connectivity) == want
    assert widest_path_value(free, phi, start, gm, connectivity, hint_m=hint) == want


def test_widest_path_value_bad_input_and_a_realistic_grid():
    free = np.ones((3, 3), dtype=bool)
    with pytest.raises(ValueError, match="outside"):
        widest_path_value(free, 0.0, (3, 0), (0, 0))
    with pytest.raises(ValueError, match="shape"):
        widest_path_value(free, 0.0, (0, 0), np.ones((2, 3), dtype=bool))
    with pytest.raises(ValueError, match="connectivity"):
        widest_path_value(free, 0.0, (0, 0), (1, 1), 6)
    # 120 x 160 corridors with pinches, real clearance values: equal to the oracle
    rng = np.random.default_rng(3)
    free = np.zeros((120, 160), dtype=bool)
    free[20:100, 10:150] = rng.random((80, 140)) < 0.93
    clr = clearance_field(free, 0.025)
    phi = clr - 0.05
    want = tactile_traversability(free, clr, 0.0, (60, 12), (60, 147), 0.05).value
    assert widest_path_value(free, phi, (60, 12), (60, 147)) == want
    for hint in (want, want - 0.01, want + 0.01, -1.0, 1.0):
        assert widest_path_value(free, phi, (60, 12), (60, 147), hint_m=hint) == want


@settings(max_examples=150, deadline=None)
@given(st.tuples(st.integers(1, 6), st.integers(1, 6)).flatmap(
    lambda s: st.lists(st.booleans(), min_size=s[0] * s[1], max_size=s[0] * s[1]).map(
        lambda v: np.array(v).reshape(s))))
def test_clearance_field_equals_brute_force(free):
    np.testing.assert_allclose(clearance_field(free, 0.05), _brute_clearance(free, 0.05),
                               rtol=0, atol=1e-12)


# -- the online bound on worlds built by touch ---------------------------------------------

RES = 0.05
CFG = DEFAULT.replace("robot", width_m=0.1).replace("metrics", tt_goal_radius_m=0.08)


def _rays(rng: np.random.Generator, n: int = 8) -> SimpleNamespace:
    """A ray evaluation with evenly spaced headings around the circle and random τ̂."""
    h = rng.uniform(-math.pi, math.pi) + np.arange(n) * (2 * math.pi / n)
    return SimpleNamespace(headings_rad=h, terrain=SimpleNamespace(tau=rng.uniform(0, 1, n)))


@settings(max_examples=80, deadline=None)
@given(st.integers(3, 9), st.integers(3, 9), st.integers(0, 2**32 - 1),
       st.integers(1, 40))
def test_online_bound_is_monotone_below_the_true_tt_and_equals_from_scratch(ny, nx, seed,
                                                                           steps):
    rng = np.random.default_rng(seed)
    true_free = rng.random((ny, nx)) < 0.75
    cells = np.flatnonzero(true_free)
    if cells.size == 0:
        return
    geom = GridGeometry(RES, 0.0, 0.0, nx, ny)
    world = WorldModel(CFG, geom)
    start = divmod(int(rng.choice(cells)), nx)
    gy, gx = divmod(int(rng.integers(ny * nx)), nx)
    goal_xy = ((gx + 0.5) * RES, (gy + 0.5) * RES)
    start_xy = ((start[1] + 0.5) * RES, (start[0] + 0.5) * RES)
    tt = RouteTT.for_route(CFG, geom, start_xy, goal_xy)
    half_w = 0.5 * CFG.robot.width_m
    true_tt = _oracle_to_set(true_free, clearance_field(true_free, RES) - half_w, start,
                             tt.goal)
    occupied = np.flatnonzero(~true_free)
    pose = SimpleNamespace(x_m=start_xy[0], y_m=start_xy[1])
    bounds = []
    for k in range(steps):
        t = 0.5 * k
        v0 = world.version
        if occupied.size and rng.random() < 0.3:  # a contact at a truly occupied cell
            c = rng.choice(occupied, size=int(rng.integers(1, 3)))
            world.add_contact_points(t, (c % nx + 0.5) * RES, (c // nx + 0.5) * RES)
        else:  # touch confirms truly free cells (a sweep or a footprint)
            c = np.unique(rng.choice(cells, size=int(rng.integers(1, 4))))
            world.mark_free(c, float(rng.choice([CFG.occupancy.l_swept,
                                                  CFG.occupancy.l_footprint])))
        rays = _rays(rng) if rng.random() < 0.7 else None
        n_before = tt.recomputes
        bound = tt.update(t, world, pose, rays)
        bounds.append(bound)
        # 2 Hz, 0.5 s apart: recomputed exactly when the step changed the map (not when
        # the evidence was already saturated)
        assert tt.recomputes == n_before + (world.version != v0)
        if tt.recomputes > n_before:  # the cropped computation = a whole-grid oracle one
            free, phi = route_tt_fields(world, pose, rays, CFG.metrics)
            assert tt.current == _oracle_to_set(free, phi, start, tt.goal)
        assert bound <= true_tt  # never above the TT of the true free space
    assert all(a <= b for a, b in itertools.pairwise(bounds))
    assert bounds[-1] == max(h[1] for h in tt.online.history)


def test_throttle_recomputes_only_on_change_and_at_the_rate():
    geom = GridGeometry(RES, 0.0, 0.0, 8, 5)
    world = WorldModel(CFG, geom)
    tt = RouteTT.for_route(CFG, geom, (0.125, 0.125), (0.275, 0.125))  # cells (2,2) → (2,5)
    pose = SimpleNamespace(x_m=0.125, y_m=0.125)
    assert tt.update(0.0, world, pose) == -math.inf  # nothing confirmed yet
    world.mark_free(np.arange(40), CFG.occupancy.l_footprint)  # 5 x 8, all free
    assert not tt.due(0.4, world.version)  # changed, but 0.5 s have not passed
    assert tt.update(0.4, world, pose) == -math.inf and tt.recomputes == 1
    # row 2 is 3 cells from the off-grid ring: φ = 0.15 − 0.05 all along it
    assert tt.update(0.5, world, pose) == pytest.approx(0.1) and tt.recomputes == 2
    tt.update(1.5, world, pose)  # no change: no work
    assert tt.recomputes == 2
    world.add_contact_points(1.6, np.array([0.225]), np.array([0.175]))  # cell (3, 4)
    assert tt.update(1.7, world, pose) == pytest.approx(0.1)  # the bound holds …
    assert tt.recomputes == 3 and tt.current < 0.1  # … above the pinched current value
    free, phi = route_tt_fields(world, pose, None, CFG.metrics)
    assert tt.current == _oracle_to_set(free, phi, tt.start, tt.goal)
    assert tt.online.history[-1] == (1.7, tt.current, pytest.approx(0.1))
    with pytest.raises(ValueError, match="off the grid"):
        RouteTT.for_route(CFG, geom, (-1.0, 0.0), (0.2, 0.1))


# -- a real trial ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ring_trial(tmp_path_factory):
    d = tmp_path_factory.mktemp("tt")
    (d / "ring.toml").write_text(RING)
    spec = TrialSpecIn(course=str(d / "ring.toml"), policy="m1", seed=1,
                       log_path=d / "ring.mcap")
    return run_trial(spec, DEFAULT)


def test_trial_logs_tt_every_tick_and_scores_it(ring_trial):
    res = ring_trial
    log = read_log(res.log_path)
    assert log.count("/tt") == log.count("/tick") > 0
    t = log.column("/tt", "t_s")
    lo = log.column("/tt", "tt_lower_m")  # null (unreachable) reads as NaN
    np.testing.assert_array_equal(t, log.column("/tick", "t_s"))
    b = np.where(np.isnan(lo), -np.inf, lo)
    assert np.all(b[1:] >= b[:-1]) and math.isfinite(b[-1])  # monotone; the goal reached
    cur = log.column("/tt", "tt_m")
    assert np.all(np.nan_to_num(cur, nan=-np.inf) <= b)
    m = res.metrics
    t0, t_end = float(t[0]), float(t[0]) + m.time_s
    assert m.tt_final_m == tt_at(t, lo, t_end) and m.tt_final_m == b[t <= t_end][-1]
    assert m.tt_early_m == tt_at(t, lo, t0 + 0.25 * m.time_s) <= m.tt_final_m
    assert m.contact_rate_early_hz >= 0 and 0 <= m.dwell_early_frac <= 1
    j = m.to_json_dict()
    for k in NEW_COLUMNS:
        assert k in j and (j[k] is None or math.isfinite(j[k]))


def test_new_columns_in_campaign_and_compare_rows(ring_trial):
    assert set(NEW_COLUMNS) <= set(METRIC_KEYS) <= set(ROW_COLUMNS)
    row = trial_row_full(ring_trial)
    m = ring_trial.metrics
    for k in NEW_COLUMNS:
        assert row[k] == getattr(m, k)


def test_run_json_keeps_its_keys_and_adds_tt(tmp_path, capsys):
    (tmp_path / "ring.toml").write_text(RING)
    code = main(["run", "--course", str(tmp_path / "ring.toml"), "--policy", "m1",
                 "--seed", "1", "--out", str(tmp_path / "out"), "--json", "--no-progress"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(doc) >= {"success", "repetitions", "time_s", "distance_m", "progress_m",
                        "rate_of_advance_mps", "rate_of_advance_dhs_mps", "latency_ms",
                        "cpu_share", "contacts_per_m", "heading_reversals",
                        "command_disagreement", "body_collisions", "faults", *NEW_COLUMNS}
    assert doc["tt_final_m"] is not None
