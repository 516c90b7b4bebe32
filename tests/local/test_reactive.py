"""M1, M2, M3 against a direct per-ray computation of Algorithms 1–3 (+ route term), the
tie-break, the contact speed reduction and the command shaping's limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.local import PolicyInput, make_policy
from tacplan.local.reactive import CommandShaper, select_min
from tacplan.maps.grid import GridGeometry
from tacplan.maps.terrain import TerrainEval
from tacplan.maps.world import RayEval, WorldModel
from tacplan.types import Pose2

GEOM = GridGeometry(0.025, -2.0, -2.0, 160, 160)
P = DEFAULT.policy
H = DEFAULT.grid.resolution_m
N = DEFAULT.rays.count
REL = -math.pi + np.arange(N) * (2 * math.pi / N)
V_MAX, W_MAX = DEFAULT.robot.v_max_mps, DEFAULT.robot.omega_max_radps


def ray_eval(d, tau=None, jm=None, yaw=0.0, rel=REL) -> RayEval:
    n = len(rel)
    d = np.asarray(d, dtype=float) * np.ones(n)
    tau = np.zeros(n) if tau is None else np.asarray(tau, dtype=float) * np.ones(n)
    jm = np.zeros(n) if jm is None else np.asarray(jm, dtype=float) * np.ones(n)
    z = np.zeros(n)
    return RayEval(yaw + rel, rel.copy(), d, np.minimum(d, 1.0), jm, TerrainEval(tau, z, z, z))


def oracle_cost(name, rays: RayEval, theta_ref, p=P) -> list[float]:
    """Algorithms 1–3 written out one ray at a time."""
    out = []
    for i in range(len(rays.d_free_m)):
        j = 1.0 / rays.d_free_m[i]
        if name in ("m2", "m3"):
            j += p.lambda_tau * rays.terrain.tau[i]
        if name == "m3":
            jm = rays.j_mem[i]
            j += p.lambda_m * (jm / (jm + p.j_mem_half) if p.mem_norm == "saturate" else jm)
        if p.lambda_g > 0 and theta_ref is not None:
            err = math.remainder(rays.headings_rad[i] - theta_ref, 2 * math.pi)
            j += p.lambda_g * abs(err) / math.pi
        out.append(j)
    return out


def oracle_choice(cost, rel) -> int:
    best = min(cost)
    tied = [i for i, c in enumerate(cost) if c <= best + 1e-9 * max(1.0, abs(best))]
    return min(tied, key=lambda i: (abs(rel[i]), i))


def corridor_world(seed=0) -> WorldModel:
    """A world with free ground, two touched walls, memory and terrain samples."""
    rng = np.random.default_rng(seed)
    world = WorldModel(DEFAULT, GEOM)
    ix, iy = np.meshgrid(np.arange(GEOM.nx), np.arange(GEOM.ny))
    cx, cy = GEOM.cell_centre(ix, iy)
    world.mark_free(np.flatnonzero((cx ** 2 + cy ** 2).ravel() < 1.2 ** 2), -2.0)
    for t in range(30):
        xs = rng.uniform(-1.0, 1.5, 4)
        ys = np.where(rng.random(4) < 0.5, 0.45, -0.5) + rng.normal(0, 0.02, 4)
        world.add_contact_points(t * 0.05, xs, ys, rng.uniform(1, 20, 4))
    return world


@pytest.mark.parametrize("name", ["m1", "m2", "m3"])
@pytest.mark.parametrize("theta_ref", [None, 0.0, 1.3, -2.9])
def test_costs_match_per_ray_oracle_on_a_world(name, theta_ref):
    world = corridor_world()
    pose = Pose2(0.0123, 0.0071, 0.2)
    rays = world.evaluate_rays(pose)
    pol = make_policy(name, DEFAULT, world)
    d = pol.decide(PolicyInput(2.0, pose, 0.1, theta_ref))
    want = oracle_cost(name, rays, theta_ref)
    np.testing.assert_allclose(d.costs, want, rtol=1e-12, atol=1e-12)
    assert d.index == oracle_choice(want, rays.rel_headings_rad)
    assert d.rel_heading_rad == rays.rel_headings_rad[d.index]
    np.testing.assert_array_equal(d.headings_rad, rays.headings_rad)


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(["m1", "m2", "m3"]), seed=st.integers(0, 2 ** 32 - 1),
       theta_ref=st.one_of(st.none(), st.floats(-10, 10)), yaw=st.floats(-4, 4),
       norm=st.sampled_from(["saturate", "raw"]), lam_g=st.sampled_from([0.0, 0.5, 3.0]))
def test_costs_match_oracle_on_random_ray_evals(name, seed, theta_ref, yaw, norm, lam_g):
    rng = np.random.default_rng(seed)
    cfg = DEFAULT.replace("policy", mem_norm=norm, lambda_g=lam_g)
    rays = ray_eval(rng.choice([H, 0.3, 0.775, 1.5], N), rng.random(N),
                    rng.exponential(0.3, N) * (rng.random(N) < 0.5), yaw)
    pol = make_policy(name, cfg, WorldModel(cfg, GEOM))
    d = pol.decide(PolicyInput(0.0, Pose2(0.0, 0.0, yaw), 0.0, theta_ref, rays=rays))
    want = oracle_cost(name, rays, theta_ref, cfg.policy)
    np.testing.assert_allclose(d.costs, want, rtol=1e-12, atol=1e-12)
    assert d.index == oracle_choice(want, REL)


@pytest.mark.parametrize("name", ["m1", "m2", "m3"])
def test_lambda_g_zero_is_the_papers_equation_exactly(name):
    cfg = DEFAULT.replace("policy", lambda_g=0.0)
    world = corridor_world(3)
    pose = Pose2(0.2, -0.05, -0.4)
    rays = world.evaluate_rays(pose)
    paper = 1.0 / rays.d_free_m
    if name != "m1":
        paper = paper + cfg.policy.lambda_tau * rays.terrain.tau
    if name == "m3":
        jm = rays.j_mem
        paper = paper + cfg.policy.lambda_m * (jm / (jm + cfg.policy.j_mem_half))
    pol = make_policy(name, cfg, world)
    costs = [pol.decide(PolicyInput(1.0, pose, 0.0, ref, rays=rays)).costs
             for ref in (None, 0.0, 2.0, -1.0)]
    for c in costs:
        assert np.array_equal(c, paper)  # bit for bit, and θ_ref plays no part


def test_m1_with_raw_memory_and_no_route_is_one_over_d_free():
    cfg = DEFAULT.replace("policy", lambda_g=0.0, mem_norm="raw")
    world = corridor_world(1)
    rays = world.evaluate_rays(Pose2(0.0, 0.0, 0.0))
    d = make_policy("m1", cfg, world).decide(PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), rays=rays))
    assert np.array_equal(d.costs, 1.0 / rays.d_free_m)
    m3 = make_policy("m3", cfg, world).decide(PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), rays=rays))
    assert np.array_equal(m3.costs, 1.0 / rays.d_free_m + cfg.policy.lambda_tau *
                          rays.terrain.tau + cfg.policy.lambda_m * rays.j_mem)


def test_terms_switch_between_m1_m2_m3():
    # ray +30° is clear but rough, ray −30° is clear but remembered: M1 ties them (least
    # turning, then the right-hand one), M2 avoids the rough one, M3 avoids the remembered
    # one when memory outweighs roughness.
    d = np.full(N, 0.3)
    i_left, i_right = int(np.argmin(abs(REL - math.radians(30)))), int(
        np.argmin(abs(REL + math.radians(30))))
    d[[i_left, i_right]] = 1.5
    tau = np.zeros(N)
    tau[i_left] = 0.8
    jm = np.zeros(N)
    jm[i_right] = 5.0
    rays = ray_eval(d, tau, jm)
    cfg = DEFAULT.replace("policy", lambda_g=0.0, lambda_tau=0.5, lambda_m=2.0)
    world = WorldModel(cfg, GEOM)
    pick = {n: make_policy(n, cfg, world).decide(
        PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), rays=rays)).index for n in ("m1", "m2", "m3")}
    assert pick == {"m1": i_right, "m2": i_right, "m3": i_left}


def test_memory_saturates_below_one():
    rays = ray_eval(1.5, 0.0, np.geomspace(1e-3, 1e6, N))
    cfg = DEFAULT.replace("policy", lambda_g=0.0, lambda_tau=0.0, lambda_m=1.0)
    c = make_policy("m3", cfg, WorldModel(cfg, GEOM)).decide(
        PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), rays=rays)).costs - 1 / 1.5
    assert np.all(np.diff(c) > 0) and c.max() < 1.0 and c.min() >= 0.0
    half = cfg.policy.j_mem_half
    rays = ray_eval(1.5, 0.0, half)
    c = make_policy("m3", cfg, WorldModel(cfg, GEOM)).decide(
        PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), rays=rays)).costs
    np.testing.assert_allclose(c, 1 / 1.5 + 0.5)


def test_tie_break_least_turning_then_right():
    rel = REL
    assert select_min(np.ones(N), rel) == int(np.argmin(abs(rel)))  # uniform: straight on
    c = np.full(N, 2.0)
    i5, im5 = int(np.argmin(abs(rel - math.radians(5)))), int(np.argmin(abs(rel +
                                                                            math.radians(5))))
    c[[i5, im5]] = 1.0
    assert select_min(c, rel) == im5  # symmetric pair: the right-hand (lower index) one
    c[i5] = 1.0 - 1e-6
    assert select_min(c, rel) == i5
    c = np.full(N, np.nan)
    c[7] = 3.0
    assert select_min(c, rel) == 7  # NaN never wins
    assert select_min(np.full(N, np.inf), rel) == int(np.argmin(abs(rel)))


def test_route_term_is_scaled_by_pi():
    cfg = DEFAULT.replace("policy", lambda_g=2.0)
    rays = ray_eval(1.5)
    d = make_policy("m1", cfg, WorldModel(cfg, GEOM)).decide(
        PolicyInput(0.0, Pose2(0.0, 0.0, 0.0), theta_ref_rad=0.0, rays=rays))
    np.testing.assert_allclose(d.costs, 1 / 1.5 + 2.0 * np.abs(REL) / math.pi, atol=1e-12)
    assert d.rel_heading_rad == 0.0


@pytest.mark.parametrize("name", ["m1", "m2", "m3"])
def test_speed_reduced_on_contact_and_for_the_hold_time(name):
    world = WorldModel(DEFAULT, GEOM)
    rays = ray_eval(1.5)
    pol = make_policy(name, DEFAULT, world)
    pose = Pose2(0.0, 0.0, 0.0)
    free = pol.decide(PolicyInput(0.0, pose, theta_ref_rad=0.0, rays=rays))
    assert free.command.v_mps == pytest.approx(V_MAX) and not free.contact_slowed
    hit = pol.decide(PolicyInput(1.0, pose, theta_ref_rad=0.0, in_contact=True, rays=rays))
    assert hit.contact_slowed
    assert hit.command.v_mps == pytest.approx(V_MAX * P.contact_speed_factor)
    held = pol.decide(PolicyInput(1.0 + 0.9 * P.contact_hold_s, pose, theta_ref_rad=0.0,
                                  rays=rays))
    assert held.contact_slowed
    after = pol.decide(PolicyInput(1.0 + 1.1 * P.contact_hold_s, pose, theta_ref_rad=0.0,
                                   rays=rays))
    assert not after.contact_slowed and after.command.v_mps == pytest.approx(V_MAX)


def test_shaping_heading_and_distance_limits():
    s = CommandShaper.from_config(DEFAULT)
    a = DEFAULT.robot.accel_max_mps2
    assert s.command(math.radians(90), 1.5, False).v_mps == 0.0  # never forward 90° off
    assert s.command(math.radians(60), 1.5, False).v_mps == 0.0
    assert s.command(math.radians(30), 1.5, False).v_mps == pytest.approx(V_MAX / 2)
    assert s.command(0.0, P.stop_distance_m, False).v_mps == 0.0
    assert s.command(0.0, P.stop_distance_m - 0.1, False).v_mps == 0.0
    room = 0.02
    assert s.command(0.0, P.stop_distance_m + room, False).v_mps == pytest.approx(
        math.sqrt(2 * a * room))
    assert s.command(2.0, 1.5, False).omega_radps == W_MAX
    assert s.command(-2.0, 1.5, False).omega_radps == -W_MAX
    assert s.command(0.1, 1.5, False).omega_radps == pytest.approx(P.omega_gain_per_s * 0.1)


def test_d_ahead_covers_the_turn_sector():
    s = CommandShaper.from_config(DEFAULT)
    d = np.full(N, 1.5)
    i0 = int(np.argmin(abs(REL)))
    d[i0] = 0.25  # blocked straight ahead
    half = math.pi / N + 1e-9
    # turning 20° left still sweeps the blocked forward ray: no forward motion
    assert s.d_ahead(math.radians(20), REL, d, half) == 0.25
    d[i0] = 1.5
    d[i0 - 6] = 0.25  # blocked at −30°: not in the sector from 0 to +20°
    assert s.d_ahead(math.radians(20), REL, d, half) == 1.5
    d[:] = np.nan
    assert s.d_ahead(0.0, REL, d, half) == 0.0


@settings(max_examples=300, deadline=None)
@given(e=st.floats(-10, 10), d=st.one_of(st.floats(-1, 10), st.just(math.nan),
                                         st.just(math.inf)), slowed=st.booleans())
def test_shaping_property_bounds(e, d, slowed):
    c = CommandShaper.from_config(DEFAULT).command(e, d, slowed)
    assert math.isfinite(c.v_mps) and math.isfinite(c.omega_radps)
    assert 0.0 <= c.v_mps <= V_MAX and -W_MAX <= c.omega_radps <= W_MAX


_edge = st.sampled_from(["blocked", "horizon", "random", "nan", "zero", "inf"])


@settings(max_examples=200, deadline=None)
@given(name=st.sampled_from(["m1", "m2", "m3"]), seed=st.integers(0, 2 ** 32 - 1),
       kind=_edge, x=st.floats(-5, 5), y=st.floats(-5, 5), yaw=st.floats(-7, 7),
       v=st.floats(-1, 1), ref=st.one_of(st.none(), st.floats(-20, 20)),
       contact=st.booleans(), t=st.floats(0, 1e5))
def test_property_random_ray_evals(name, seed, kind, x, y, yaw, v, ref, contact, t):
    rng = np.random.default_rng(seed)
    d = {"blocked": np.full(N, H), "horizon": np.full(N, 1.5),
         "random": rng.uniform(H, 1.5, N), "zero": np.zeros(N),
         "nan": np.where(rng.random(N) < 0.3, np.nan, rng.uniform(H, 1.5, N)),
         "inf": np.where(rng.random(N) < 0.3, np.inf, rng.uniform(H, 1.5, N))}[kind]
    tau = rng.random(N)
    jm = rng.exponential(2.0, N)
    if kind in ("nan", "inf"):
        bad = np.nan if kind == "nan" else np.inf
        tau[rng.random(N) < 0.2] = bad
        jm[rng.random(N) < 0.2] = bad
    rays = ray_eval(d, tau, jm, yaw)
    pol = make_policy(name, DEFAULT, WorldModel(DEFAULT, GEOM))
    dec = pol.decide(PolicyInput(t, Pose2(x, y, yaw), v, ref, contact, rays=rays))
    c = dec.command
    assert math.isfinite(c.v_mps) and math.isfinite(c.omega_radps)
    assert 0.0 <= c.v_mps <= V_MAX and -W_MAX <= c.omega_radps <= W_MAX
    assert np.all(np.isfinite(dec.costs))
    if kind in ("blocked", "zero"):
        assert c.v_mps == 0.0


def test_unknown_ground_alone_never_stops_the_body():
    # a cell of unknown ground right ahead gives d_free = optimism (nothing confirmed); with
    # stop_distance ≥ optimism a stopped robot could never re-mark its footprint (deadlock)
    assert P.stop_distance_m < DEFAULT.rays.optimism_m
    s = CommandShaper.from_config(DEFAULT)
    assert s.command(0.0, DEFAULT.rays.optimism_m, False).v_mps > 0
    world = WorldModel(DEFAULT, GEOM)  # all unknown
    d = make_policy("m1", DEFAULT, world).decide(PolicyInput(0.0, Pose2(0.01, 0.01, 0.0),
                                                             theta_ref_rad=0.0))
    assert d.command.v_mps > 0
