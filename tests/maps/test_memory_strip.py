"""The body-strip memory field ``B = M ∗ disk(w/2)`` and M3's strip integral, against
brute-force oracles: the convolution summed over every pair of cells, and the strip integral
written one ray, one sample and one cell at a time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.local import PolicyInput, make_policy
from tacplan.local.reactive import reactive_costs
from tacplan.maps.grid import GridGeometry
from tacplan.maps.memory import TactileMemory, disk_offsets
from tacplan.maps.world import WorldModel
from tacplan.types import Pose2, TactileSample

TICK_S = 1.0 / 83.0
GEOM = GridGeometry(0.025, -1.0, -1.0, 80, 80)
STRIP = DEFAULT.replace("policy", mem_strip_width_m=0.28)  # the body width


def brute_conv(m: np.ndarray, radius_cells: float) -> np.ndarray:
    """``B(c) = Σ_{c' in grid, |c' − c| ≤ r} M(c')`` over every pair of cells."""
    ny, nx = m.shape
    iy, ix = np.divmod(np.arange(ny * nx), nx)
    d2 = (iy[:, None] - iy[None, :]) ** 2 + (ix[:, None] - ix[None, :]) ** 2
    k = d2 <= radius_cells ** 2 + 1e-9
    return (k * m.ravel()[None, :]).sum(axis=1).reshape(ny, nx)


def _close(got: np.ndarray, want: np.ndarray, rtol: float = 1e-9) -> None:
    err = np.abs(got - want)
    bad = err > rtol * np.abs(want) + 1e-300
    assert not bad.any(), (f"{bad.sum()} cells differ; worst rel err "
                           f"{float(np.max(err / np.maximum(np.abs(want), 1e-300))):.3e}")


def test_disk_offsets_are_the_cells_within_the_radius():
    for r in (0.4, 1.0, 2.5, 5.6, 7.0):
        dy, dx = disk_offsets(r)
        k = math.ceil(r) + 1
        want = {(y, x) for y in range(-k, k + 1) for x in range(-k, k + 1)
                if y * y + x * x <= r * r + 1e-9}
        assert set(zip(dy.tolist(), dx.tolist(), strict=True)) == want
        assert len(dy) == len(want)
    assert len(disk_offsets(5.6)[0]) == 97  # the default 0.28 m disk at 2.5 cm


@pytest.mark.parametrize(("seed", "half_life_s", "renorm_below", "radius", "expect_renorm"), [
    (1, 10.0, 1e-30, 5.6, False),   # the defaults
    (2, 0.2, 1e-3, 3.3, True),      # renormalises many times
    (3, 3.7, 0.9, 2.0, True),       # every few ticks
    (4, 0.05, 1e-30, 4.0, True),    # default floor, ~600 half-lives
    (5, 1.0, 0.5, 0.7, True),       # a disk of one cell: B = M
])
def test_strip_field_is_the_convolution_of_memory_with_the_disk(
        seed, half_life_s, renorm_below, radius, expect_renorm):
    rng = np.random.default_rng(seed)
    shape = (13, 18)
    size = shape[0] * shape[1]
    cfg = DEFAULT.replace("memory", half_life_s=half_life_s,
                          renormalise_below=renorm_below).memory
    mem = TactileMemory(shape, cfg, strip_radius_cells=radius)
    assert mem.has_strip
    for tick in range(2500):
        kind = rng.random()
        if kind < 0.4:
            cells = None
        elif kind < 0.7:
            cells = int(rng.integers(size))  # one contact, often near an edge on this grid
        else:
            cells = rng.integers(size, size=rng.integers(0, 6))  # repeats included
        mem.step(TICK_S * rng.uniform(0.5, 2.0), cells)
        if tick % 250 == 0 or tick == 2499:
            m = mem.values()
            _close(mem.strip_values(), brute_conv(m, radius))
    assert (mem.renormalisations > 0) == expect_renorm
    assert mem.strip_padded_flat[size] == 0.0  # the off-grid sentinel


def test_sweep_clearing_and_set_values_keep_the_strip_field_exact():
    rng = np.random.default_rng(7)
    shape = (16, 21)
    size = shape[0] * shape[1]
    mem = TactileMemory(shape, DEFAULT.replace("memory", renormalise_below=0.3).memory,
                        strip_radius_cells=3.2)
    for _ in range(600):
        mem.step(TICK_S, rng.integers(size, size=rng.integers(0, 3)))
        if rng.random() < 0.3:  # cells swept free decay faster
            mem.scale_cells(rng.integers(size, size=rng.integers(1, 12)), rng.uniform(0, 1))
    _close(mem.strip_values(), brute_conv(mem.values(), 3.2))
    assert mem.strip_values().min() >= 0.0
    loaded = rng.exponential(1.0, shape) * (rng.random(shape) < 0.2)
    mem.set_values(loaded, 3.0)
    _close(mem.strip_values(), brute_conv(loaded, 3.2))


def test_no_strip_field_when_the_width_is_zero():
    mem = TactileMemory((5, 6), DEFAULT.memory)
    assert not mem.has_strip
    with pytest.raises(ValueError):
        mem.strip_values()
    world = WorldModel(DEFAULT.replace("policy", mem_strip_width_m=0.0), GEOM)
    assert not world.memory.has_strip
    assert world.evaluate_rays(Pose2(0.0, 0.0, 0.0)).j_mem_strip is None


def touched_world(cfg, seed: int) -> WorldModel:
    """Free ground, two touched walls (memory on occupied cells) and scattered contacts."""
    rng = np.random.default_rng(seed)
    world = WorldModel(cfg, GEOM)
    ix, iy = np.meshgrid(np.arange(GEOM.nx), np.arange(GEOM.ny))
    cx, cy = GEOM.cell_centre(ix, iy)
    world.mark_free(np.flatnonzero((cx ** 2 + cy ** 2).ravel() < 0.9 ** 2), -2.0)
    for t in range(40):
        xs = rng.uniform(-1.1, 1.1, 3)  # some off the grid
        ys = np.where(rng.random(3) < 0.5, 0.3, -0.35) + rng.normal(0, 0.03, 3)
        world.add_contact_points(t * 0.05, xs, ys)
    return world


def brute_strip_integral(world: WorldModel, pose: Pose2, width_m: float) -> np.ndarray:
    """``h·Σ_k Σ_{cells c: |centre(c) − centre(cell(s_k))| ≤ w/2} M(c)`` per ray, one ray,
    one sample and one cell at a time (an off-grid sample adds nothing, as in J_mem)."""
    g, rays = world.geometry, world.rays
    m = world.memory.values()
    h = rays.step_m
    r2 = (0.5 * width_m / g.resolution_m) ** 2 + 1e-9
    hot = list(zip(*np.nonzero(m), strict=True))
    out = []
    for rel in rays.rel_headings:
        th = pose.yaw_rad + rel
        total = 0.0
        for k in range(1, rays.n + 1):
            sx = (pose.x_m - g.origin_x_m) / g.resolution_m + math.cos(th) * k * h / g.resolution_m
            sy = (pose.y_m - g.origin_y_m) / g.resolution_m + math.sin(th) * k * h / g.resolution_m
            if not (0.0 <= sx < g.nx and 0.0 <= sy < g.ny):
                continue
            ix, iy = int(sx), int(sy)
            total += sum(m[cy, cx] for cy, cx in hot if (cy - iy) ** 2 + (cx - ix) ** 2 <= r2)
        out.append(h * total)
    return np.asarray(out)


@pytest.mark.parametrize("width_m", [0.28, 0.1, 0.5])
@pytest.mark.parametrize("pose", [Pose2(0.0123, 0.0071, 0.2), Pose2(-0.6, 0.31, 2.5),
                                  Pose2(0.71, -0.2, -1.0)])
def test_j_mem_strip_is_the_brute_force_strip_integral(width_m, pose):
    cfg = DEFAULT.replace("policy", mem_strip_width_m=width_m)
    world = touched_world(cfg, 11)
    rays = world.evaluate_rays(pose)
    want = brute_strip_integral(world, pose, width_m)
    assert want.max() > 0
    np.testing.assert_allclose(rays.j_mem_strip, want, rtol=1e-9, atol=1e-12)
    assert np.all(rays.j_mem_strip >= rays.j_mem - 1e-12)  # the disk holds its centre


def test_world_updates_with_sweep_clearing_keep_the_strip_field_exact():
    cfg = STRIP.replace("memory", sweep_clear_factor=0.6)
    world = WorldModel(cfg, GEOM)
    rng = np.random.default_rng(3)
    pose = Pose2(0.0, 0.0, 0.3)
    r = 0.5 * cfg.policy.mem_strip_width_m / GEOM.resolution_m
    for k in range(400):
        phi = math.radians(60) * math.sin(2 * math.pi * k * TICK_S)
        touching = rng.random() < 0.3
        world.update(pose, [TactileSample(k * TICK_S, k, 3.0 if touching else 0.0,
                                          0.05 if touching else 0.0, phi)])
    assert world.memory.sum() > 0
    _close(world.memory.strip_values(), brute_conv(world.memory.values(), r))


@pytest.mark.parametrize("norm", ["saturate", "raw"])
def test_m3_takes_the_strip_integral_and_zero_width_is_the_papers_cost(norm):
    p0 = DEFAULT.replace("policy", lambda_g=0.0, mem_norm=norm)
    pose = Pose2(0.05, -0.02, 0.4)
    for width in (0.0, 0.28):
        cfg = p0.replace("policy", mem_strip_width_m=width)
        world = touched_world(cfg, 5)
        rays = world.evaluate_rays(pose)
        p = cfg.policy
        jm = rays.j_mem if width == 0 else rays.j_mem_strip
        term = jm / (jm + p.j_mem_half) if norm == "saturate" else jm
        want = 1.0 / rays.d_free_m + p.lambda_tau * rays.terrain.tau + p.lambda_m * term
        got = make_policy("m3", cfg, world).decide(PolicyInput(1.0, pose, 0.0, None,
                                                               rays=rays)).costs
        assert np.array_equal(got, want)  # bit for bit
        for name, paper in (("m1", 1.0 / rays.d_free_m),
                            ("m2", 1.0 / rays.d_free_m + p.lambda_tau * rays.terrain.tau)):
            m = make_policy(name, cfg, world).decide(PolicyInput(1.0, pose, 0.0, None,
                                                                 rays=rays)).costs
            assert np.array_equal(m, paper)  # M1, M2 never read memory


def test_the_strip_sees_memory_beside_the_ray_that_the_line_misses():
    # contacts 0.1 m left of the straight-ahead ray, off it: the line integral of that ray
    # is 0, the body would brush them, so M3-strip steers off where M3-line goes straight
    cfg = STRIP.replace("policy", lambda_g=0.0, lambda_tau=0.0)
    world = WorldModel(cfg, GridGeometry(0.025, -2.0, -2.0, 160, 160))
    world.mark_free(np.arange(160 * 160), -3.0)  # all free: every other ray ties on d_free
    xs = np.linspace(0.3, 0.6, 8)
    for t in range(5):
        world.add_contact_points(0.01 * t, xs, np.full_like(xs, 0.1))
    pose = Pose2(0.0, 0.0, 0.0)
    rays = world.evaluate_rays(pose)
    ahead = int(np.argmin(np.abs(rays.rel_headings_rad)))
    assert rays.j_mem[ahead] == 0.0 and rays.j_mem_strip[ahead] > 0.0
    line = make_policy("m3", cfg.replace("policy", mem_strip_width_m=0.0), world)
    strip = make_policy("m3", cfg, world)
    assert line.decide(PolicyInput(1.0, pose, 0.0, None, rays=rays)).index == ahead
    k = strip.decide(PolicyInput(1.0, pose, 0.0, None, rays=rays)).index
    assert k != ahead and rays.rel_headings_rad[k] < 0  # away from the remembered side


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), mem_strip=st.booleans(),
       norm=st.sampled_from(["saturate", "raw"]))
def test_costs_are_finite_with_bad_strip_values(seed, mem_strip, norm):
    rng = np.random.default_rng(seed)
    world = touched_world(STRIP, int(rng.integers(100)))
    rays = world.evaluate_rays(Pose2(0.0, 0.0, float(rng.uniform(-3, 3))))
    bad = rays.j_mem_strip.copy()
    bad[rng.random(len(bad)) < 0.3] = rng.choice([np.nan, np.inf, -1.0])
    rays = type(rays)(rays.headings_rad, rays.rel_headings_rad, rays.d_free_m,
                      rays.confirmed_free_m, rays.j_mem, rays.terrain, bad)
    c = reactive_costs(rays, 0.3, lambda_tau=0.5, lambda_m=1.0, lambda_g=2.0, mem_norm=norm,
                       j_mem_half=0.25, d_min_m=0.025, mem_strip=mem_strip)
    assert np.all(np.isfinite(c))
