"""Terrain proxies R, K, S and τ̂ (paper §4.2) against numbers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.maps.grid import RaySet, candidate_headings
from tacplan.maps.terrain import TerrainProxy, minmax

E = math.exp
NAN = math.nan
EPS = DEFAULT.terrain.eps

# Four rays from the origin, body yaw 0: headings -pi (W), -pi/2 (S), 0 (E), pi/2 (N),
# bins +-45 deg around each.
HEADINGS = np.array([-math.pi, -math.pi / 2, 0.0, math.pi / 2])
W, S, EAST, N = range(4)
BIN = math.pi / 2

# The scripted episode: (t_s, in_contact, cx, cy, force_n, bend_rad, joint_rad).
# Evaluated at t_now = 2.0 with window 2 s and smoothing tau 0.5 s: weight exp(-2·age).
EPISODE = [
    (-0.5, True, 0.0, 1.0, 3.0, 0.2, 1.5),    # age 2.5 > window: ignored entirely
    (0.5, False, NAN, NAN, 0.1, 0.0, 0.0),    # age 1.5, w = e^-3
    (0.6, True, -1.0, 0.0, 1.0, 0.0, 0.0),    # W, age 1.4, w = e^-2.8 (no pair: prev free)
    (0.7, True, -1.0, 0.05, 2.0, 0.1, 0.1),   # W, w = e^-2.6; pair: slope 1/0.1 = 10, rate 1
    (0.8, True, -1.0, -0.1, 2.0, 0.2, 0.1),   # W, w = e^-2.4; pair: slope 0/0.1 = 0, rate 0
    (0.9, False, NAN, NAN, 0.2, 0.2, 0.1),    # free, w = e^-2.2
    (1.0, True, 2.0, 0.0, 2.0, 0.10, 0.20),   # E, w = e^-2 (no pair: prev free)
    (1.25, True, 2.0, 0.2, 3.0, 0.15, 0.30),  # E, w = e^-1.5; slope 1/0.05 = 20, rate 0.4
    (1.5, True, 2.0, -0.1, 5.0, 0.20, 0.50),  # E, w = e^-1; slope 2/0.05 = 40, rate 0.8
    (1.75, True, 2.0, 0.0, 5.5, 0.30, 0.45),  # E, w = e^-0.5; slope 0.5/0.1 = 5, rate -0.2
    (1.875, True, 0.0, -1.0, 4.0, 0.30, -1.5),  # S, w = e^-0.25; pair: rate -15.6, no slope
    (2.0, False, NAN, NAN, 0.2, 0.3, -1.5),   # free, w = 1
]


def _proxy(**terrain) -> TerrainProxy:
    cfg = DEFAULT.replace("terrain", window_s=2.0, smoothing_tau_s=0.5, **terrain)
    tp = TerrainProxy(cfg.terrain, 83.0)
    for row in EPISODE:
        tp.add(*row)
    return tp


def _pvar(xs):
    m = sum(xs) / len(xs)
    return sum((x - m) ** 2 for x in xs) / len(xs)


def test_raw_proxies_by_hand():
    tp = _proxy()
    R, K, S_ = tp.raw(2.0, 0.0, 0.0, HEADINGS, BIN)
    wsum = (E(-3) + E(-2.8) + E(-2.6) + E(-2.4) + E(-2.2) + E(-2) + E(-1.5) + E(-1)
            + E(-0.5) + E(-0.25) + 1.0)
    expect_r = [(E(-2.8) + E(-2.6) + E(-2.4)) / wsum,
                E(-0.25) / wsum,
                (E(-2) + E(-1.5) + E(-1) + E(-0.5)) / wsum,
                0.0]  # the only N contact is older than the window
    np.testing.assert_allclose(R, expect_r, rtol=1e-12, atol=1e-15)
    # K: median slope per bin. W: median(10, 0) = 5; E: median(20, 40, 5) = 20;
    # S: its one pair has dbend = 0 (< min_dbend): no slope -> 0; N: none -> 0.
    np.testing.assert_allclose(K, [5.0, 0.0, 20.0, 0.0], rtol=1e-9, atol=1e-12)
    # S: population variance of the joint rates. W: var(1, 0) = 0.25;
    # E: var(0.4, 0.8, -0.2); S: one pair only -> 0.
    np.testing.assert_allclose(S_, [0.25, 0.0, _pvar([0.4, 0.8, -0.2]), 0.0],
                               rtol=1e-9, atol=1e-12)
    assert _pvar([0.4, 0.8, -0.2]) == pytest.approx(0.506666666666 / 3, rel=1e-9)


def test_normalised_tau_by_hand():
    tp = _proxy(w_r=0.5, w_k=0.2, w_s=0.3)
    ev = tp.evaluate(2.0, 0.0, 0.0, HEADINGS, BIN)
    wsum = (E(-3) + E(-2.8) + E(-2.6) + E(-2.4) + E(-2.2) + E(-2) + E(-1.5) + E(-1)
            + E(-0.5) + E(-0.25) + 1.0)
    r = [(E(-2.8) + E(-2.6) + E(-2.4)) / wsum, E(-0.25) / wsum,
         (E(-2) + E(-1.5) + E(-1) + E(-0.5)) / wsum, 0.0]
    r_max = r[EAST]
    rn = [x / (r_max + EPS) for x in r]           # min is 0 (the N bin)
    kn = [x / (20.0 + EPS) for x in [5.0, 0.0, 20.0, 0.0]]
    s_e = _pvar([0.4, 0.8, -0.2])
    sn = [x / (0.25 + EPS) for x in [0.25, 0.0, s_e, 0.0]]
    tau = [0.5 * a + 0.2 * b + 0.3 * c for a, b, c in zip(rn, kn, sn, strict=True)]
    np.testing.assert_allclose(ev.roughness, rn, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev.stiffness, kn, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev.smoothness, sn, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev.tau, tau, rtol=1e-9, atol=1e-12)
    assert np.all((ev.tau >= 0) & (ev.tau <= 1))


def test_minmax_with_eps():
    x = np.array([2.0, 5.0, 3.0])
    np.testing.assert_allclose(minmax(x, 0.5), [0.0, 3 / 3.5, 1 / 3.5], rtol=1e-15)
    np.testing.assert_array_equal(minmax(np.full(4, 7.0), 1e-6), np.zeros(4))


def test_later_window_drops_old_samples():
    """At t = 3.4 only samples with t >= 1.4 remain (age <= 2)."""
    tp = _proxy()
    R, K, S_ = tp.raw(3.4, 0.0, 0.0, HEADINGS, BIN)
    # in the window: t = 1.5, 1.75 (E), 1.875 (S), 2.0 (free); weights exp(-2·age)
    w = {1.5: E(-3.8), 1.75: E(-3.3), 1.875: E(-3.05), 2.0: E(-2.8)}
    wsum = sum(w.values())
    np.testing.assert_allclose(R, [0.0, w[1.875] / wsum, (w[1.5] + w[1.75]) / wsum, 0.0],
                               rtol=1e-12)
    # E pairs ending in the window: t = 1.5 (slope 40, rate 0.8) and 1.75 (slope 5, rate -0.2)
    # (a pair belongs to the window, like to a bin, by its later sample: the t = 1.5 pair
    # starts at t = 1.25, outside)
    np.testing.assert_allclose(K, [0.0, 0.0, (40 + 5) / 2, 0.0], rtol=1e-9)
    np.testing.assert_allclose(S_, [0.0, 0.0, _pvar([0.8, -0.2]), 0.0], rtol=1e-9)
    # nothing at all in the window: all zero
    for arr in tp.raw(10.0, 0.0, 0.0, HEADINGS, BIN):
        np.testing.assert_array_equal(arr, np.zeros(4))
    # samples in the future of t_now (negative age) are not in the window either
    # (at t_now = 0.55 the window holds t = -0.5 (N contact) and 0.5 (free) only)
    R, K, _ = tp.raw(0.55, 0.0, 0.0, HEADINGS, BIN)
    w_n, w_free = E(-2 * 1.05), E(-2 * 0.05)
    np.testing.assert_allclose(R, [0.0, 0.0, 0.0, w_n / (w_n + w_free)], rtol=1e-12)
    np.testing.assert_array_equal(K, np.zeros(4))


def _contacts_at(bearings_deg, query=(0.0, 0.0), radius=1.0, tau_s=1e9):
    """One in-contact sample per bearing (separated by free samples: no pairs)."""
    cfg = DEFAULT.replace("terrain", smoothing_tau_s=tau_s, window_s=100.0)
    tp = TerrainProxy(cfg.terrain, 83.0)
    t = 0.0
    for b in bearings_deg:
        a = math.radians(b)
        tp.add(t, True, query[0] + radius * math.cos(a), query[1] + radius * math.sin(a),
               1.0, 0.0, 0.0)
        tp.add(t + 0.01, False, NAN, NAN, 0.0, 0.0, 0.0)
        t += 0.02
    return tp, 2 * len(bearings_deg), t


def test_bins_partial_arc():
    # 3 rays over a 90 deg arc at body yaw 30 deg: world headings -15, 30, 75 deg; bins
    # 45 deg wide, so the arc's bins cover [-37.5, 97.5] deg.
    heads_rel = candidate_headings(3, math.radians(90.0))
    rays = RaySet(heads_rel, 1.0, 0.05)
    assert rays.bin_width_rad == pytest.approx(math.radians(45.0))
    heads = math.radians(30.0) + heads_rel
    bearings = [-30.0, -10.0, 5.0, 10.0, 50.0, 60.0, 95.0, 100.0, 180.0, -40.0, -150.0, 250.0]
    # bin:       0      0      0     1     1     2     2     -      -      -       -      -
    tp, n_samples, t_end = _contacts_at(bearings, query=(0.7, -0.3))
    R, _, _ = tp.raw(t_end, 0.7, -0.3, heads, rays.bin_width_rad)
    np.testing.assert_allclose(R, np.array([3, 2, 2]) / n_samples, rtol=1e-6)


def test_bins_full_circle():
    # 8 rays, full circle at body yaw 0: headings -180, -135, ..., 135 deg, bins 45 deg.
    heads = candidate_headings(8, 2 * math.pi)
    rays = RaySet(heads, 1.0, 0.05)
    assert rays.bin_width_rad == pytest.approx(math.radians(45.0))
    bearings = [170.0, -170.0, 160.0, 150.0, 100.0, 5.0, -20.0, -30.0, -60.0, -120.0]
    # bins:     0      0       0      7      6      4    4      3      3      1
    tp, n_samples, t_end = _contacts_at(bearings, query=(-2.0, 1.0), radius=0.4)
    R, _, _ = tp.raw(t_end, -2.0, 1.0, heads, rays.bin_width_rad)
    np.testing.assert_allclose(R, np.array([3, 1, 0, 2, 2, 0, 1, 1]) / n_samples,
                               rtol=1e-6)
    # Seen from another point the same world contacts fall in other bins: the bearing is
    # taken from the query position. From (-2, 1.4 + 1) the contacts all lie to the south.
    R, _, _ = tp.raw(t_end, -2.0, 2.4, heads, rays.bin_width_rad)
    assert R[2] == pytest.approx(len(bearings) / n_samples, rel=1e-6)  # -90 deg bin


def test_bins_follow_the_rays_when_rotated():
    heads = candidate_headings(4, 2 * math.pi)  # -180, -90, 0, 90
    tp, n_samples, t_end = _contacts_at([0.0, 10.0, 95.0])
    R0, _, _ = tp.raw(t_end, 0.0, 0.0, heads, math.pi / 2)
    np.testing.assert_allclose(R0, np.array([0, 0, 2, 1]) / n_samples, rtol=1e-6)
    # rotate the body by +90 deg: ray k now looks where ray k+1 looked
    R1, _, _ = tp.raw(t_end, 0.0, 0.0, heads + math.pi / 2, math.pi / 2)
    np.testing.assert_allclose(R1, np.array([0, 2, 1, 0]) / n_samples, rtol=1e-6)


def _pulse_train(tp: TerrainProxy, k0: int, k1: int) -> None:
    """Samples at 83 Hz, every third one a contact due east at (1, 0)."""
    for k in range(k0, k1):
        touch = k % 3 == 0
        tp.add(k / 83, touch, 1.0 if touch else NAN, 0.0 if touch else NAN, 2.0, 0.0, 0.0)


def test_one_future_dated_sample_does_not_poison_roughness():
    tp = TerrainProxy(DEFAULT.terrain, 83.0)
    _pulse_train(tp, 0, 100)
    tp.add(1000.0, False, NAN, NAN, 0.0, 0.0, 0.0)  # one sample with a bad timestamp
    _pulse_train(tp, 100, 200)
    t_now = 199 / 83
    R, _, _ = tp.raw(t_now, 0.0, 0.0, HEADINGS, BIN)
    # the docstring's R over the window [t_now − 2, t_now] (the t = 1000 sample has age < 0)
    ks = [k for k in range(200) if 0 <= t_now - k / 83 <= 2.0]
    w = {k: E(-(t_now - k / 83) / 0.5) for k in ks}
    r_east = sum(w[k] for k in ks if k % 3 == 0) / sum(w.values())
    np.testing.assert_allclose(R, [0.0, 0.0, r_east, 0.0], rtol=1e-9)


def test_bins_partial_arc_wider_than_the_circle():
    heads = candidate_headings(4, math.radians(300.0))  # -150, -50, 50, 150 deg
    rays = RaySet(heads, 1.0, 0.05)
    assert rays.bin_width_rad == pytest.approx(math.radians(100.0))
    tp, n_samples, t_end = _contacts_at([-170.0])
    R, _, _ = tp.raw(t_end, 0.0, 0.0, heads, rays.bin_width_rad)
    assert R[0] == pytest.approx(1 / n_samples, rel=1e-6)
