"""Independent-oracle tests of the O(1) decaying tactile memory (paper §4.3).

The oracle is the paper's rule written naively: every tick multiply the whole grid by
``1 − ρ = 2^(−dt/T½)``, then add α once to every contacted cell.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import DEFAULT
from tacplan.maps.memory import TactileMemory, decay_factor, rho

TICK_S = 1.0 / 83.0


class NaiveMemory:
    """``M_{t+1} = (1 − ρ) M_t + α·1{contact}`` over the whole grid, in pure Python."""

    def __init__(self, size: int, half_life_s: float, alpha: float) -> None:
        self.m = [0.0] * size
        self.half_life_s = half_life_s
        self.alpha = alpha

    def step(self, dt_s: float, cells) -> None:
        keep = 0.5 ** (dt_s / self.half_life_s)
        self.m = [v * keep for v in self.m]
        for c in set(cells):
            self.m[c] += self.alpha


def _cfg(**memory):
    return DEFAULT.replace("memory", **memory).memory


def _assert_close(got: np.ndarray, want: list[float], rtol: float = 1e-9) -> None:
    want_a = np.asarray(want)
    err = np.abs(got - want_a)
    bad = err > rtol * np.abs(want_a) + 1e-300
    assert not bad.any(), (
        f"{bad.sum()} cells differ; worst rel err "
        f"{float(np.max(err / np.maximum(np.abs(want_a), 1e-300))):.3e}")


@pytest.mark.parametrize(("seed", "half_life_s", "renorm_below", "alpha", "expect_renorm"), [
    (1, 10.0, 1e-30, 1.0, False),   # the defaults
    (2, 1.0, 1e-3, 0.7, True),      # renormalises every ~10 half-lives
    (3, 0.2, 1e-3, 2.5, True),      # ... many times
    (4, 0.5, 0.5, 1.0, True),       # renormalises every half-life
    (5, 3.7, 0.9, 0.3, True),       # renormalises every few ticks
    (6, 0.05, 1e-30, 1.0, True),    # default floor, but ~600 half-lives
])
def test_memory_matches_naive_rule(seed, half_life_s, renorm_below, alpha, expect_renorm):
    rng = np.random.default_rng(seed)
    shape = (12, 17)
    size = shape[0] * shape[1]
    mem = TactileMemory(shape, _cfg(half_life_s=half_life_s, alpha=alpha,
                                    renormalise_below=renorm_below))
    naive = NaiveMemory(size, half_life_s, alpha)
    t = 0.0
    for tick in range(3000):
        dt = TICK_S * rng.uniform(0.5, 1.5) if rng.random() > 0.02 else 0.0
        kind = rng.random()
        if kind < 0.4:
            cells: list[int] = []
            arg = None if rng.random() < 0.5 else np.empty(0, dtype=np.int64)
        elif kind < 0.6:
            cells = [int(rng.integers(size))]
            arg = cells[0]  # one int
        else:  # several, with duplicates (the indicator: α once per cell per tick)
            cells = [int(c) for c in rng.integers(0, size, size=rng.integers(1, 8))]
            cells += cells[: len(cells) // 2]
            arg = np.array(cells) if rng.random() < 0.5 else cells
        mem.step(dt, arg)
        naive.step(dt, cells)
        t += dt
        if tick % 97 == 0:
            _assert_close(mem.values().ravel(), naive.m)
    _assert_close(mem.values().ravel(), naive.m)
    probe = rng.integers(0, size, size=20)
    _assert_close(mem.at(probe), [naive.m[c] for c in probe])
    assert mem.t_s == pytest.approx(t, rel=1e-12)
    assert mem.sum() == pytest.approx(sum(naive.m), rel=1e-9, abs=1e-300)
    assert mem.max() == pytest.approx(max(naive.m), rel=1e-9, abs=1e-300)
    if expect_renorm:
        assert mem.renormalisations > 0
    else:
        assert mem.renormalisations == 0


@pytest.mark.parametrize("renorm_below", [1e-30, 0.9])
@pytest.mark.parametrize("half_life_s", [0.3, 1.0, 10.0])
def test_half_life_halves_a_cell(half_life_s, renorm_below):
    rng = np.random.default_rng(11)
    mem = TactileMemory((3, 4), _cfg(half_life_s=half_life_s, renormalise_below=renorm_below))
    mem.step(TICK_S, 5)
    assert mem.at(np.array([5]))[0] == pytest.approx(DEFAULT.memory.alpha, rel=1e-12)
    expected = DEFAULT.memory.alpha
    for _ in range(3):  # three half-lives, each as several uneven ticks summing to T½
        parts = rng.uniform(0.5, 1.5, size=int(rng.integers(3, 40)))
        dts = parts / parts.sum() * half_life_s
        for dt in dts:
            mem.step(float(dt))
        expected /= 2.0
        got = mem.at(np.array([5]))[0]
        assert abs(got - expected) <= 1e-9 * expected
    assert mem.values().sum() == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(("half_life_s", "ref", "tol"), [
    (1.0, 8.3e-3, 0.05e-3),
    (5.0, 1.67e-3, 0.005e-3),
    (10.0, 8.35e-4, 0.005e-4),
])
def test_rho_reference_values(half_life_s, ref, tol):
    r = rho(1.0 / 83.0, half_life_s)
    assert abs(r - ref) <= tol
    assert r == pytest.approx(1.0 - 0.5 ** ((1.0 / 83.0) / half_life_s), rel=1e-12)
    assert decay_factor(1.0 / 83.0, half_life_s) == pytest.approx(1.0 - r, rel=1e-15)


def test_step_rejects_bad_dt():
    mem = TactileMemory((2, 2), DEFAULT.memory)
    for bad in (-1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt_s"):
            mem.step(bad)


# -- property tests ---------------------------------------------------------------------

SIZE = 12  # a 3 x 4 grid
_tick = st.tuples(st.just("tick"), st.lists(st.integers(0, SIZE - 1), max_size=5))
_sweep = st.tuples(st.just("sweep"),
                   st.lists(st.integers(0, SIZE - 1), min_size=1, max_size=6),
                   st.one_of(st.just(0.0), st.floats(1e-6, 1.0)))
_ops = st.lists(st.one_of(_tick, _tick, _tick, _sweep), min_size=1, max_size=150)


@settings(max_examples=150, deadline=None)
@given(half_life_s=st.floats(0.01, 50.0), dt_s=st.floats(1e-3, 0.2),
       renorm_below=st.sampled_from([1e-30, 1e-3, 0.5, 0.99]),
       alpha=st.floats(0.01, 10.0), ops=_ops)
def test_memory_properties(half_life_s, dt_s, renorm_below, alpha, ops):
    mem = TactileMemory((3, 4), _cfg(half_life_s=half_life_s, alpha=alpha,
                                     renormalise_below=renorm_below))
    bound = alpha / rho(dt_s, half_life_s)
    prev = mem.values()
    for op in ops:
        if op[0] == "tick":
            mem.step(dt_s, np.array(op[1], dtype=np.int64))
            now = mem.values()
            if not op[1]:  # no contact: no cell may grow
                assert np.all(now <= prev)
        else:
            _, cells, factor = op
            mem.scale_cells(np.array(cells, dtype=np.int64), factor)
            now = mem.values()
            listed = np.zeros(SIZE, dtype=bool)
            listed[cells] = True
            flat_prev, flat_now = prev.ravel(), now.ravel()
            assert np.array_equal(flat_now[~listed], flat_prev[~listed])
            np.testing.assert_allclose(flat_now[listed], flat_prev[listed] * factor,
                                       rtol=1e-12, atol=0.0)
        assert np.all(now >= 0.0)
        assert np.all(now <= bound * (1.0 + 1e-12))
        prev = now


@settings(max_examples=60, deadline=None)
@given(half_life_s=st.floats(0.01, 5.0), dt_s=st.floats(1e-3, 0.1),
       renorm_below=st.sampled_from([1e-30, 1e-3, 0.5]), n=st.integers(1, 600))
def test_constant_contact_approaches_alpha_over_rho_from_below(half_life_s, dt_s,
                                                              renorm_below, n):
    mem = TactileMemory((2, 2), _cfg(half_life_s=half_life_s, renormalise_below=renorm_below))
    bound = DEFAULT.memory.alpha / rho(dt_s, half_life_s)
    keep = 0.5 ** (dt_s / half_life_s)
    for _ in range(n):
        mem.step(dt_s, 3)
    # the geometric series α·Σ_{k<n} (1 − ρ)^k = α (1 − (1 − ρ)^n) / ρ
    expected = DEFAULT.memory.alpha * sum(keep ** k for k in range(n))
    got = mem.at(np.array([3]))[0]
    assert got == pytest.approx(expected, rel=1e-9)
    assert got <= bound * (1.0 + 1e-12)
    assert mem.at(np.array([0, 1, 2])).tolist() == [0.0, 0.0, 0.0]
