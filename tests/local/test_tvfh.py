"""T-VFH (VFH+, Ulrich & Borenstein 1998): the histogram against a brute-force per-cell loop,
hysteresis, the turning-radius mask against VFH+'s iterative procedure, valleys and
candidate selection on hand-made histograms, and the policy end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.errors import ConfigError
from tacplan.local import PolicyInput, make_policy
from tacplan.local.tvfh import (
    VfhParams,
    active_cells,
    binary_histogram,
    candidate_directions,
    circ_dist,
    primary_histogram,
    select_direction,
    turning_limits,
    valleys,
)
from tacplan.maps.grid import GridGeometry
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2

GEOM = GridGeometry(0.025, -1.5, -1.5, 120, 120)
P = VfhParams.from_config(DEFAULT)
N = P.n_sectors


def brute_histogram(logodds, l_occ, geom, pose, p: VfhParams):
    """VFH+'s primary histogram, one grid cell and one sector at a time, and the sectors
    where some cell sits on its enlargement boundary (|c_k − β| = γ within 1e-9: a float
    tie either rounding may decide)."""
    h = [0.0] * p.n_sectors
    tie = [False] * p.n_sectors
    for iy in range(geom.ny):
        for ix in range(geom.nx):
            lo = logodds[iy, ix]
            if lo <= l_occ:
                continue
            cx = geom.origin_x_m + (ix + 0.5) * geom.resolution_m
            cy = geom.origin_y_m + (iy + 0.5) * geom.resolution_m
            d = math.hypot(cx - pose.x_m, cy - pose.y_m)
            if d > p.window_radius_m or d == 0:
                continue
            prob = 1 / (1 + math.exp(-lo))
            c = 2 * prob - 1
            m = c * c * (p.a - p.b * d * d)
            beta = math.atan2(cy - pose.y_m, cx - pose.x_m)
            gamma = math.asin(min(1.0, p.enlarge_m / d))
            for k in range(p.n_sectors):
                ck = -math.pi + k * p.sector_rad
                off = abs(math.remainder(ck - beta, 2 * math.pi))
                if off <= gamma:
                    h[k] += m
                tie[k] |= abs(off - gamma) < 1e-9
    return np.array(h), np.array(tie)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), x=st.floats(-1.6, 1.6), y=st.floats(-1.6, 1.6),
       density=st.sampled_from([0.001, 0.01, 0.05]))
def test_histogram_matches_brute_force(seed, x, y, density):
    rng = np.random.default_rng(seed)
    lo = np.where(rng.random(GEOM.shape) < density, rng.uniform(0.0, 4.0, GEOM.shape),
                  rng.uniform(-4.0, 0.5, GEOM.shape))
    pose = Pose2(x, y, 0.0)
    l_occ = math.log(DEFAULT.occupancy.p_occupied / (1 - DEFAULT.occupancy.p_occupied))
    dx, dy, lv = active_cells(lo, l_occ, GEOM, pose, P.window_radius_m)
    got = primary_histogram(dx, dy, lv, P)
    want, tie = brute_histogram(lo, l_occ, GEOM, pose, P)
    assert tie.sum() <= 4
    np.testing.assert_allclose(got[~tie], want[~tie], rtol=1e-9, atol=1e-9)


def test_enlargement_and_magnitude_of_one_cell():
    # one certain cell 0.5 m straight ahead (world +x): γ = asin(0.26/0.5) ≈ 31.3°
    h = primary_histogram(np.array([0.5]), np.array([0.0]), np.array([4.0]), P)
    c2 = math.tanh(2.0) ** 2
    gamma = math.asin(P.enlarge_m / 0.5)
    centres = P.centres_rad
    inside = np.abs(centres) <= gamma
    np.testing.assert_allclose(h[inside], c2 * (P.a - P.b * 0.25))
    assert np.all(h[~inside] == 0)
    assert inside.sum() == 2 * math.floor(math.degrees(gamma) / 5) + 1
    # at the window edge the magnitude is c², inside the enlargement radius γ = 90°
    edge = primary_histogram(np.array([P.window_radius_m]), np.array([0.0]),
                             np.array([4.0]), P)
    assert edge.max() == pytest.approx(c2)
    near = primary_histogram(np.array([0.1]), np.array([0.0]), np.array([4.0]), P)
    assert np.count_nonzero(near) == N // 2 + 1


def test_binary_hysteresis():
    prev = np.array([False, True, False, True, False])
    h = np.array([0.1, 0.1, 0.45, 0.45, 0.9])
    got = binary_histogram(h, prev, 0.3, 0.6)
    assert got.tolist() == [False, False, False, True, True]


def iterative_limits(dx, dy, yaw, r, enlarge):
    """VFH+'s procedure: walk the cells, tightening φ_r / φ_l (relative to the heading)."""
    phi_r, phi_l = -math.pi, math.pi
    xr, yr = r * math.sin(yaw), -r * math.cos(yaw)
    xl, yl = -r * math.sin(yaw), r * math.cos(yaw)
    for x, y in zip(dx, dy, strict=True):
        rel = math.remainder(math.atan2(y, x) - yaw, 2 * math.pi)
        if rel == math.pi:
            rel = -math.pi
        if phi_r <= rel <= 0 and (x - xr) ** 2 + (y - yr) ** 2 < (r + enlarge) ** 2:
            phi_r = rel
        if 0 <= rel <= phi_l and (x - xl) ** 2 + (y - yl) ** 2 < (r + enlarge) ** 2:
            phi_l = rel
    return phi_r, phi_l


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), yaw=st.floats(-4, 4), r=st.floats(0, 0.6),
       k=st.integers(0, 40))
def test_turning_limits_match_iterative_procedure(seed, yaw, r, k):
    rng = np.random.default_rng(seed)
    dx, dy = rng.uniform(-1, 1, k), rng.uniform(-1, 1, k)
    got = turning_limits(dx, dy, yaw, r, P.enlarge_m)
    assert got == pytest.approx(iterative_limits(dx, dy, yaw, r, P.enlarge_m), abs=1e-12)


def test_turning_limits_block_a_side_at_speed():
    # an obstacle 0.35 m to the left-front: at standstill nothing is masked; at full speed
    # (r = 0.25 m) the left circle reaches it and the left limit closes at its direction.
    dx, dy = np.array([0.25]), np.array([0.3])
    assert turning_limits(dx, dy, 0.0, 0.0, P.enlarge_m) == (-math.pi, math.pi)
    phi_r, phi_l = turning_limits(dx, dy, 0.0, 0.25, P.enlarge_m)
    assert phi_r == -math.pi and phi_l == pytest.approx(math.atan2(0.3, 0.25))


def mask(blocked_ranges, n=N):
    b = np.zeros(n, dtype=bool)
    for lo, hi in blocked_ranges:
        b[np.arange(lo, hi + 1) % n] = True
    return b


def test_valleys_hand_made():
    assert valleys(np.zeros(N, dtype=bool)) == [(0, N)]
    assert valleys(np.ones(N, dtype=bool)) == []
    assert valleys(mask([(10, 20), (40, 50)])) == [(21, 19), (51, 31)]  # 51..81 wraps
    assert valleys(mask([(0, 0), (71, 71)])) == [(1, 70)]
    assert valleys(mask([(5, 5)])) == [(6, 71)]
    one = np.ones(N, dtype=bool)
    one[30] = False
    assert valleys(one) == [(30, 1)]


def test_candidates_narrow_wide_and_target():
    s = P.s_max  # 16
    # narrow valley 21..30 (10 sectors): its centre
    np.testing.assert_allclose(candidate_directions([(21, 10)], 0.0, s, N), [25.5])
    # wide valley 21..50 (30 sectors): both borders + s_max/2, and the target inside
    np.testing.assert_allclose(candidate_directions([(21, 30)], 40.0, s, N), [29, 40, 42])
    # target too close to a border is not a candidate
    np.testing.assert_allclose(candidate_directions([(21, 30)], 23.0, s, N), [29, 42])
    # wrap-around wide valley 60..(60+29) mod 72
    got = candidate_directions([(60, 30)], 5.0, s, N)
    np.testing.assert_allclose(got, sorted([(60 + 8) % N, (60 + 29 - 8) % N, 5.0]))
    # no blocked sector: the target only
    np.testing.assert_allclose(candidate_directions([(0, N)], 17.25, s, N), [17.25])


def test_selection_weights():
    assert P.mu1 > P.mu2 + P.mu3
    cands = np.array([10.0, 30.0])
    # target at 30, heading and previous at 10: μ1 dominates → 30
    best, g = select_direction(cands, 30.0, 10.0, 10.0, P)
    assert cands[best] == 30.0
    np.testing.assert_allclose(g, [5 * 20, 2 * 20 + 2 * 20])
    # circular distance
    assert circ_dist(1.0, 71.0, N) == 2.0 and circ_dist(36.0, 0.0, N) == 36.0
    # tie in g → smaller distance to the heading wins
    best, _ = select_direction(np.array([20.0, 40.0]), 30.0, 33.0, 27.0, P)
    assert best == 1


def world_with_cells(xs, ys, lo=3.0):
    world = WorldModel(DEFAULT, GEOM)
    cells, _ = GEOM.cells_of_points(np.asarray(xs), np.asarray(ys))
    world.occupancy.add(cells, lo)
    return world


def test_policy_goes_straight_to_target_in_a_wide_valley():
    world = world_with_cells([-0.6], [0.0])  # one cell behind
    pol = make_policy("tvfh", DEFAULT, world)
    d = pol.decide(PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), 0.0, 0.4))
    assert d.heading_rad == pytest.approx(0.4)
    assert d.costs[P.n_sectors // 2 + 0] < np.inf  # ahead is free
    assert np.isinf(d.costs[0])  # behind is blocked


def test_policy_hysteresis_across_ticks():
    pose = Pose2(0.0, 0.0, 0.0)
    world = world_with_cells([0.5], [0.0], lo=4.0)  # H ahead ≈ 0.93 · 1.75 > τ_high
    pol = make_policy("tvfh", DEFAULT, world)
    pol.decide(PolicyInput(0.0, pose, 0.0, 0.0))
    ahead = N // 2
    assert pol.last_masked[ahead]
    # weaken the cell so H falls between τ_low and τ_high: still blocked (hysteresis)
    cell = GEOM.cell_of(0.5, 0.0)
    world.occupancy.padded_flat[cell] = 2 * math.atanh(math.sqrt(0.45 / 1.75))
    pol.decide(PolicyInput(0.01, pose, 0.0, 0.0))
    assert 0.3 < pol.last_histogram[ahead] < 0.6 and pol.last_masked[ahead]
    fresh = make_policy("tvfh", DEFAULT, world)
    fresh.decide(PolicyInput(0.01, pose, 0.0, 0.0))
    assert not fresh.last_masked[ahead]  # without the history it is free


def test_policy_stops_when_everything_is_blocked():
    a = np.linspace(-math.pi, math.pi, 200, endpoint=False)
    world = world_with_cells(0.3 * np.cos(a), 0.3 * np.sin(a))
    d = make_policy("tvfh", DEFAULT, world).decide(PolicyInput(0.0, Pose2(0.0, 0.0, 0.0),
                                                               0.2, 1.0))
    assert d.command.v_mps == 0.0 and d.command.omega_radps == 0.0
    assert np.all(np.isinf(d.costs))


def test_policy_narrow_corridor_goes_down_the_middle():
    xs = np.arange(-1.0, 1.0, 0.0125)
    world = world_with_cells(np.concatenate([xs, xs]),
                             np.concatenate([np.full(xs.size, 0.6), np.full(xs.size, -0.6)]))
    d = make_policy("tvfh", DEFAULT, world).decide(
        PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), 0.3, 0.5))  # route pulls 29° left
    assert abs(d.rel_heading_rad) <= math.radians(10)


def test_config_cross_checks():
    with pytest.raises(ConfigError, match="mu1"):
        DEFAULT.replace("tvfh", mu1=4.0)
    with pytest.raises(ConfigError, match="threshold_low"):
        DEFAULT.replace("tvfh", threshold_low=0.9)
    with pytest.raises(ConfigError, match="sector_deg"):
        DEFAULT.replace("tvfh", sector_deg=7.0)
