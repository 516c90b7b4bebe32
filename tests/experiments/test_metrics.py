"""Trial metrics on hand-built traces with hand-computed answers; TT against brute force."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from tacplan.experiments.metrics import (
    OnlineTT,
    ReversalParams,
    TrialSpec,
    auc,
    body_collisions,
    command_disagreement,
    contact_rate,
    contacts_per_metre,
    cpu_share,
    debounce_onsets,
    distance_travelled,
    dwell_fraction,
    early_end_s,
    heading_reversals,
    latency_stats,
    margin_field,
    metrics_from_log,
    r_squared,
    rate_of_advance,
    rate_of_advance_dhs,
    repetitions,
    stuck_onsets,
    success,
    tactile_traversability,
    tt_at,
    yaw_rate,
)
from tacplan.logs import McapRecorder, MemoryRecorder, RunMeta, RunRecorder, read_log
from tacplan.types import Command, Contact, Pose2, RobotState

# -- outcome ------------------------------------------------------------------------------


def test_success():
    assert success(100.0, 120.0)
    assert success(120.0, 120.0)  # on the limit counts
    assert not success(130.0, 120.0)
    assert not success(None, 120.0)
    assert not success(100.0, 120.0, [50.0], ["stuck"])
    assert not success(100.0, 120.0, [100.0], ["left_course"])  # at completion: fails
    assert success(100.0, 120.0, [101.0], ["body_collision"])  # after completion
    assert success(100.0, 120.0, [50.0], ["exception"])  # not a fatal kind
    assert not success(100.0, 120.0, [50.0], ["exception"], fatal=["exception"])
    with pytest.raises(ValueError, match="fault"):
        success(100.0, 120.0, [1.0, 2.0], ["stuck"])


def test_repetitions():
    reps = [40.0, 80.0, 120.0, 160.0]
    assert repetitions(reps, 150.0) == 3
    assert repetitions(reps, 150.0, [100.0], ["body_collision"]) == 2
    assert repetitions(reps, 150.0, [80.0], ["stuck"]) == 1  # the fault wins a tie
    assert repetitions(reps, 150.0, [10.0], ["exception"]) == 3
    assert repetitions([], 150.0) == 0


def test_stuck_onsets():
    t = np.arange(31.0)
    x = np.concatenate([0.1 * t[:11], np.full(15, 1.0), 1.0 + 0.1 * (t[26:] - 25)])
    assert x[10] == pytest.approx(1.0) and x[25] == 1.0 and x[26] == pytest.approx(1.1)
    # |x_i − x_{i−5}| < 0.05 for i = 15 … 25: one stuck episode found at t = 15
    assert stuck_onsets(t, x, window_s=5.0, min_displacement_m=0.05).tolist() == [15.0]
    xy = np.stack([x, np.zeros_like(x)], axis=1)
    assert stuck_onsets(t, xy, 5.0, 0.05).tolist() == [15.0]
    # two episodes
    x2 = np.concatenate([np.zeros(8), 0.5 + np.zeros(8)])
    assert stuck_onsets(np.arange(16.0), x2, 3.0, 0.05).tolist() == [3.0, 11.0]
    assert stuck_onsets(t, np.zeros(31), 40.0).size == 0  # run shorter than the window
    assert stuck_onsets([0.0], [0.0]).size == 0
    with pytest.raises(ValueError):
        stuck_onsets([0.0, 0.0], [0.0, 1.0])


def test_rate_of_advance():
    assert rate_of_advance(12.0, 60.0) == pytest.approx(0.2)
    assert rate_of_advance(-1.0, 60.0) == 0.0
    assert rate_of_advance(0.0, 60.0) == 0.0
    with pytest.raises(ValueError):
        rate_of_advance(1.0, 0.0)
    assert rate_of_advance_dhs(2, 14.4, 96.0) == pytest.approx(0.3)
    assert rate_of_advance_dhs(0, 14.4, 96.0) == 0.0
    with pytest.raises(ValueError):
        rate_of_advance_dhs(1, 14.4, 0.0)


# -- compute ------------------------------------------------------------------------------


def test_latency_stats():
    d = np.arange(1, 101) * 1_000_000  # 1 … 100 ms
    s = latency_stats(d[::-1])
    # type-7 quantiles: p50 = x(50) + .5, p95 = x(95) + .05, p99 = x(99) + .01 (1-based)
    assert (s.p50_ms, s.p95_ms, s.p99_ms) == pytest.approx((50.5, 95.05, 99.01))
    assert s.mean_ms == pytest.approx(50.5) and s.max_ms == 100.0 and s.n == 100
    one = latency_stats([2_500_000])
    assert one.p50_ms == one.p99_ms == 2.5
    with pytest.raises(ValueError):
        latency_stats([])
    with pytest.raises(ValueError):
        latency_stats([-1])


def test_cpu_share():
    assert cpu_share([0.0, 0.3, 0.6], [10.0, 11.0, 12.0]) == pytest.approx(0.3)
    assert cpu_share([1.0, 1.0], [0.0, 5.0]) == 0.0
    with pytest.raises(ValueError):
        cpu_share([0.0], [0.0])
    with pytest.raises(ValueError):
        cpu_share([0.0, 1.0], [3.0, 3.0])


# -- contacts, distance, collisions ------------------------------------------------------


def test_debounce_and_contacts_per_metre():
    t = [0.0, 0.012, 0.024, 1.0, 1.1, 1.3, 2.0]
    # 1.0, 1.1, 1.3 chain with gaps < 0.25: one touch
    assert debounce_onsets(t, 0.25).tolist() == [0.0, 1.0, 2.0]
    assert debounce_onsets([0.75, 0.5], 0.25).tolist() == [0.5, 0.75]  # exactly g: kept
    assert debounce_onsets(t, 0.0).tolist() == sorted(t)
    assert contacts_per_metre(t, 1.5, 0.25) == pytest.approx(2.0)
    assert contacts_per_metre([], 3.0) == 0.0  # no contacts
    assert contacts_per_metre([], 0.0) == 0.0  # zero distance, no contacts
    assert contacts_per_metre([1.0], 0.0) == math.inf  # zero distance with a contact
    with pytest.raises(ValueError):
        contacts_per_metre([], -1.0)


def test_distance_and_collisions():
    square = [(0, 0), (1, 0), (1, 1), (0, 1), (0, 0)]
    assert distance_travelled(square) == pytest.approx(4.0)
    assert distance_travelled([(3.0, 4.0)]) == 0.0
    assert distance_travelled(np.zeros((10, 2))) == 0.0
    assert distance_travelled([(0, 0), (3, 4)]) == 5.0
    assert body_collisions([False, True, True, False, True, False, False, True]) == 3
    assert body_collisions([True, True, False]) == 1
    assert body_collisions([]) == 0
    assert body_collisions(np.zeros(5, dtype=bool)) == 0


# -- heading reversals, disagreement -----------------------------------------------------


def _rates(*parts: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """100 Hz yaw-rate trace of (ω rad/s, duration s) parts."""
    w = np.concatenate([np.full(round(d * 100), r) for r, d in parts])
    return np.arange(len(w)) * 0.01, w


@pytest.mark.parametrize(("parts", "expected"), [
    (((0.5, 1.0), (-0.5, 1.0), (0.5, 1.0)), 2),       # left, right, left
    (((0.5, 1.0), (-0.5, 0.1), (0.5, 1.0)), 0),       # 0.1 s right: too short
    (((0.5, 1.0), (-0.2, 0.5), (0.5, 1.0)), 0),       # 0.1 rad = 5.7° right: too small
    (((0.5, 0.5), (0.0, 1.0), (0.5, 0.5), (-0.5, 1.0)), 1),  # a pause does not split
    (((0.5, 1.0), (-0.5, 0.1), (0.5, 1.0), (-0.5, 1.0)), 1),  # blips are skipped
    (((0.1, 0.5), (-0.1, 0.5)) * 6, 0),               # all inside the 0.15 rad/s deadband
    (((0.3, 0.5), (-0.3, 0.5), (0.3, 0.5)), 0),       # 0.15 rad = 8.6° turns < 10°
    (((0.3, 0.6), (-0.3, 0.6), (0.3, 0.6)), 2),       # 0.18 rad = 10.3° turns
    (((0.0, 2.0),), 0),
])
def test_heading_reversals(parts, expected):
    t, w = _rates(*parts)
    assert heading_reversals(t, w) == expected


def test_heading_reversals_params_and_yaw_rate():
    t, w = _rates((0.5, 1.0), (-0.5, 0.1), (0.5, 1.0))
    assert heading_reversals(t, w, ReversalParams(0.15, 0.05, 0.01)) == 2
    assert heading_reversals([0.0], [1.0]) == 0
    with pytest.raises(ValueError):
        heading_reversals([0.0, 1.0], [1.0])
    tt = np.arange(200) * 0.01
    yaw = np.array([((0.5 * x + math.pi) % (2 * math.pi)) - math.pi for x in tt + 6.0])
    assert np.allclose(yaw_rate(tt, yaw), 0.5)  # across the ±π wrap


def test_command_disagreement():
    # tick 1: (0.3/0.6, 0) → 0.5; tick 2: 3-4-5 triangle (0.18/0.6, 0.8/2) → 0.5
    d = command_disagreement([0.3, 0.18], [0.0, 0.8], [0.0, 0.0], [0.0, 0.0], 0.6, 2.0)
    assert d == pytest.approx(0.5)
    assert command_disagreement([0.2], [0.1], [0.2], [0.1], 0.6, 2.0) == 0.0
    # a tick without a reference is skipped
    d = command_disagreement([0.3, 0.0], [0.0, 0.0], [0.0, np.nan], [0.0, 0.0], 0.6, 2.0)
    assert d == pytest.approx(0.5)
    with pytest.raises(ValueError):
        command_disagreement([np.nan], [0.0], [0.0], [0.0], 0.6, 2.0)
    with pytest.raises(ValueError):
        command_disagreement([0.0, 1.0], [0.0], [0.0], [0.0], 0.6, 2.0)
    with pytest.raises(ValueError):
        command_disagreement([0.0], [0.0], [0.0], [0.0], 0.0, 2.0)


# -- tactile traversability --------------------------------------------------------------


def _brute_tt(free, phi, start, goal, connectivity):
    ny, nx = free.shape
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if connectivity == 8:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    best = -math.inf
    if not (free[start] and free[goal]):
        return best
    seen = {start}

    def dfs(c, b):
        nonlocal best
        if c == goal:
            best = max(best, b)
            return
        for dy, dx in steps:
            n = (c[0] + dy, c[1] + dx)
            if 0 <= n[0] < ny and 0 <= n[1] < nx and free[n] and n not in seen:
                seen.add(n)
                dfs(n, min(b, phi[n]))
                seen.remove(n)

    dfs(start, phi[start])
    return best


def _check_path(res, free, phi, start, goal, connectivity):
    p = [tuple(c) for c in res.path]
    assert p[0] == start and p[-1] == goal
    for a, b in itertools.pairwise(p):
        dy, dx = abs(a[0] - b[0]), abs(a[1] - b[1])
        assert max(dy, dx) == 1 and (connectivity == 8 or dy + dx == 1)
    assert all(free[c] for c in p)
    assert min(phi[c] for c in p) == res.value


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("shape", [(3, 3), (3, 4), (2, 5), (4, 3)])
def test_tt_matches_brute_force(shape, connectivity):
    rng = np.random.default_rng(hash((shape, connectivity)) % 2**32)
    for _ in range(60):
        free = rng.random(shape) < 0.75
        phi = np.round(rng.uniform(-0.1, 0.5, shape), 2)  # rounded: ties happen
        cells = [(i, j) for i in range(shape[0]) for j in range(shape[1])]
        start, goal = (cells[k] for k in rng.choice(len(cells), 2, replace=False))
        res = tactile_traversability(free, phi, 0.0, start, goal, 0.0, connectivity)
        want = _brute_tt(free, phi, start, goal, connectivity)
        assert res.value == want
        if res.reachable:
            _check_path(res, free, phi, start, goal, connectivity)
        else:
            assert res.path.shape == (0, 2)


def test_tt_hand_case_and_margin():
    # two routes from the left column to the right: the top is wider except one pinch
    clearance = np.array([[0.5, 0.5, 0.5, 0.5, 0.5],
                          [0.5, 0.0, 0.0, 0.0, 0.5],
                          [0.4, 0.4, 0.4, 0.4, 0.4]])
    clearance[0, 2] = 0.25
    free = clearance > 0
    penalty = np.zeros_like(clearance)
    res = tactile_traversability(free, clearance, penalty, (1, 0), (1, 4), half_width_m=0.2,
                                 connectivity=4)
    assert res.value == pytest.approx(0.2)  # bottom row: 0.4 − 0.2
    assert [tuple(c) for c in res.path] == [(1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (2, 4),
                                            (1, 4)]
    # memory penalty on the bottom row makes the pinched top row the best (0.25 − 0.2)
    penalty[2, 2] = 0.3
    res = tactile_traversability(free, clearance, penalty, (1, 0), (1, 4), 0.2, 4)
    assert res.value == pytest.approx(0.05) and (0, 2) in [tuple(c) for c in res.path]
    assert margin_field(clearance, 0.2, penalty)[2, 2] == pytest.approx(-0.1)
    # ends: same cell, blocked, unreachable, outside
    assert tactile_traversability(free, clearance, 0.0, (0, 0), (0, 0)).value == 0.5
    assert tactile_traversability(free, clearance, 0.0, (1, 1), (0, 0)).value == -math.inf
    walled = free.copy()
    walled[:, 2] = False
    r = tactile_traversability(walled, clearance, 0.0, (0, 0), (0, 4))
    assert not r.reachable and r.path.shape == (0, 2)
    with pytest.raises(ValueError, match="outside"):
        tactile_traversability(free, clearance, 0.0, (0, 0), (3, 0))
    with pytest.raises(ValueError, match="shape"):
        tactile_traversability(free, clearance[:2], 0.0, (0, 0), (1, 0))


def test_online_tt_is_monotone():
    clearance = np.full((3, 6), 0.3)
    tt = OnlineTT()
    free = np.zeros((3, 6), dtype=bool)
    free[1, 0] = True
    values = []
    for k in range(6):  # touch confirms one more cell of the corridor per update
        free[1, k] = True
        values.append(tt.update(float(k), free, clearance, 0.0, (1, 0), (1, 5)))
    assert values[:5] == [-math.inf] * 5 and values[5] == pytest.approx(0.3)
    # a later, worse estimate (memory risk) does not lower the bound
    assert tt.update(6.0, free, clearance, 0.2, (1, 0), (1, 5)) == pytest.approx(0.3)
    assert tt.history[-1] == (6.0, pytest.approx(0.1), pytest.approx(0.3))
    bounds = [h[2] for h in tt.history]
    assert all(a <= b for a, b in itertools.pairwise(bounds))


def test_auc_and_r_squared():
    assert auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == 0.75
    assert auc([0.5, 0.5], [1, 0]) == 0.5
    assert auc([1.0, 0.0], [True, False]) == 1.0
    with pytest.raises(ValueError):
        auc([0.1, 0.2], [1, 1])
    inf = math.inf  # an unreached TT bound: two of them tie, and it ranks below any value
    assert auc([-inf, 0.1, -inf], [1, 1, 0]) == 0.75
    assert auc([-inf, inf], [0, 1]) == 1.0
    with pytest.raises(ValueError, match="NaN"):
        auc([math.nan, 0.1], [1, 0])
    assert r_squared([0, 1, 2, 3], [1, 3, 5, 7]) == pytest.approx(1.0)
    assert r_squared([0, 1, 2, 3], [0, 1, 0, 1]) == pytest.approx(0.2)
    with pytest.raises(ValueError):
        r_squared([1, 1, 1], [0, 1, 2])


# -- from a recorded trial ----------------------------------------------------------------


def _trial(rec: RunRecorder, stuck_at: float | None = None) -> None:
    for k in range(100):
        t = 0.1 * k
        x = 0.3 * t
        rec.state(RobotState(t, Pose2(x, 0.0, 0.0), 0.3, 0.0, 0.0,
                             body_contact=k in (20, 21, 22, 70), true_pose=Pose2(x, 0, 0)))
        rec.command(t, Command(0.3, 0.0))
        rec.reference_command(t, 0.3, 0.4 if k == 50 else 0.0)
        rec.tick(t, 2_000_000, 0.05 * t, 100.0 + t)
        rec.route(t, x, 1 if t >= 9.0 else 0, 0.0, False)
        if t in (1.0, 5.0):
            rec.contacts([Contact(t, x, 0.5, 0.2, 0.5, 1.2, 10.0, 0.1, 0.8)])
        if k == 10:
            rec.contacts([Contact(1.012, x, 0.5, 0.2, 0.5, 1.2, 10.0, 0.1, 0.8)])
        if k == 90:
            rec.event(t, "repetition", "1")
        if k == 95:
            rec.event(t, "finish", "")
        if stuck_at is not None and abs(t - stuck_at) < 1e-9:
            rec.fault(t, "stuck", "test")
    rec.close()


SPEC = TrialSpec(time_limit_s=60.0, centre_line_length_m=2.85, v_max_mps=0.6,
                 omega_max_radps=0.8)


def test_metrics_from_log_hand_trace(tmp_path):
    mem = MemoryRecorder()
    _trial(RunRecorder(mem))
    m = metrics_from_log(mem.data(), SPEC)
    assert m.success and m.repetitions == 1 and m.time_s == pytest.approx(9.5)
    assert m.distance_m == pytest.approx(2.85)  # true pose up to the finish
    assert m.progress_m == pytest.approx(0.3 * 9.9)
    assert m.rate_of_advance_mps == pytest.approx(0.3 * 9.9 / 9.5)
    assert m.rate_of_advance_dhs_mps == pytest.approx(2.85 / 9.5)
    assert m.commanded_speed_mps == pytest.approx(0.3)
    assert m.latency.p50_ms == m.latency.p99_ms == 2.0
    assert m.cpu_share == pytest.approx(0.05)
    assert m.contact_onsets == 2 and m.contacts_per_m == pytest.approx(2 / 2.85)
    assert m.heading_reversals == 0
    assert m.command_disagreement == pytest.approx(0.5 / 100)
    assert m.body_collisions == 2 and m.faults == {}
    j = m.to_json_dict()
    assert set(j) >= {"success", "repetitions", "time_s", "distance_m", "rate_of_advance_mps",
                      "latency_ms", "contacts_per_m", "heading_reversals",
                      "command_disagreement", "body_collisions", "faults"}
    assert j["latency_ms"] == {"p50": 2.0, "p95": 2.0, "p99": 2.0}
    # the same run through an MCAP file scores identically
    f = tmp_path / "t.mcap"
    _trial(RunRecorder(McapRecorder(f, RunMeta(seed=1))))
    assert metrics_from_log(read_log(f), SPEC) == m


def test_metrics_from_log_fault():
    mem = MemoryRecorder()
    _trial(RunRecorder(mem), stuck_at=5.0)
    m = metrics_from_log(mem.data(), SPEC)
    assert not m.success and m.repetitions == 0 and m.faults == {"stuck": 1}
    with pytest.raises(ValueError, match="no /tick"):
        metrics_from_log(MemoryRecorder().data(), SPEC)


# -- TT in the log and the early-window baselines --------------------------------------------


def test_early_window_helpers_by_hand():
    # a quarter of the time limit, never past the trial's end
    assert early_end_s(2.0, 100.0, 8.0) == 4.0 and early_end_s(0.0, 80.0, 8.0, 0.5) == 4.0
    assert early_end_s(2.0, 3.0, 8.0) == 3.0
    t, v = [0.0, 1.0, 2.0], [math.nan, 0.1, 0.2]
    assert tt_at(t, v, -1.0) == -math.inf  # before the first sample
    assert tt_at(t, v, 0.5) == -math.inf  # null: unreachable
    assert tt_at(t, v, 1.0) == 0.1 and tt_at(t, v, 1.5) == 0.1 and tt_at(t, v, 5.0) == 0.2
    with pytest.raises(ValueError, match="values"):
        tt_at(t, v[:2], 1.0)
    # onsets 0.1 (0.15 and 0.2 are its chatter), 1.0 and 3.0
    c = [0.1, 0.15, 0.2, 1.0, 3.0]
    assert contact_rate(c, 0.0, 2.0) == pytest.approx(1.0)
    assert contact_rate(c, 0.15, 2.0) == pytest.approx(1 / 1.85)  # chatter is no onset
    assert contact_rate([], 0.0, 2.0) == 0.0
    with pytest.raises(ValueError, match="empty"):
        contact_rate(c, 1.0, 1.0)
    # speeds per interval 0, 0.5, 0, 0.5 m/s
    tp = [0.0, 1.0, 2.0, 3.0, 4.0]
    xy = [[0, 0], [0, 0], [0.5, 0], [0.5, 0], [1.0, 0]]
    assert dwell_fraction(tp, xy, 0.5, 3.5, 0.02) == pytest.approx(1.5 / 3)
    assert dwell_fraction(tp, xy, 0.0, 4.0, 1.0) == pytest.approx(1.0)  # all below 1 m/s
    assert dwell_fraction(tp, xy, 3.0, 6.0, 0.02) == 0.0  # after the last pose: not dwell
    assert dwell_fraction(tp[:1], xy[:1], 0.0, 1.0, 0.02) == 0.0
    with pytest.raises(ValueError, match="empty"):
        dwell_fraction(tp, xy, 2.0, 1.0, 0.02)


def test_metrics_from_log_reads_tt_and_the_early_window(tmp_path):
    def run(rec: RunRecorder) -> None:
        for k in range(100):  # TT: unreachable before 2 s, then 0.05, then 0.08 from 3 s
            t = 0.1 * k
            lo = -math.inf if t < 2.0 - 1e-9 else (0.05 if t < 3.0 - 1e-9 else 0.08)
            rec.tt(t, lo - 0.01 if math.isfinite(lo) else lo, lo)
        _trial(rec)

    mem = MemoryRecorder()
    run(RunRecorder(mem))
    spec = dataclasses.replace(SPEC, time_limit_s=9.5)
    m = metrics_from_log(mem.data(), spec)
    # time limit 9.5 s: the early window is [0, 2.375] s
    assert m.tt_early_m == 0.05 and m.tt_final_m == 0.08
    assert m.contact_rate_early_hz == pytest.approx(1 / 2.375)  # the onset at 1.0 s
    assert m.dwell_early_frac == 0.0  # 0.3 m/s throughout
    j = m.to_json_dict()
    assert (j["tt_early_m"], j["tt_final_m"]) == (0.05, 0.08)
    f = tmp_path / "tt.mcap"
    run(RunRecorder(McapRecorder(f, RunMeta(seed=1))))
    assert metrics_from_log(read_log(f), spec) == m  # null survives the file as -inf
    # a 60 s limit: the window would end at 15 s, past the finish (9.5 s): scored to 9.5 s
    m60 = metrics_from_log(mem.data(), SPEC)
    assert m60.tt_early_m == 0.08
    assert m60.contact_rate_early_hz == pytest.approx(2 / 9.5)  # both onsets in [0, 9.5]
    # no /tt (a log from before TT, a real robot): None, and JSON null
    mem2 = MemoryRecorder()
    _trial(RunRecorder(mem2))
    m2 = metrics_from_log(mem2.data(), SPEC)
    assert m2.tt_early_m is None and m2.tt_final_m is None
    assert m2.to_json_dict()["tt_early_m"] is None and m2.dwell_early_frac == 0.0


def test_tt_early_is_minus_inf_while_the_goal_is_unreached():
    mem = MemoryRecorder()
    rec = RunRecorder(mem)
    for k in range(100):
        rec.tt(0.1 * k, -math.inf, -math.inf if k < 60 else 0.02)
    _trial(rec)
    m = metrics_from_log(mem.data(), dataclasses.replace(SPEC, time_limit_s=20.0))
    assert m.tt_early_m == -math.inf and m.tt_final_m == 0.02  # early window [0, 5] s
    assert m.to_json_dict()["tt_early_m"] is None
    assert mem.data().messages["/tt"][0] == {"t_s": 0.0, "tt_m": None, "tt_lower_m": None}
