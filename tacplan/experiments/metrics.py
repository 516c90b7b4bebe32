"""Trial metrics — every definition once, as pure functions of recorded arrays.

The same functions score simulated and real runs: :func:`metrics_from_log` pulls the arrays
out of a :class:`tacplan.logs.LogData` (a file or an in-memory recording) and applies them.
Times in seconds, distances in metres, angles in radians, latencies in milliseconds.

Definitions (defaults in brackets):

- **success** — ``completion_time ≤ time_limit`` and no *fatal* fault (``stuck``,
  ``body_collision``, ``left_course``) at ``t ≤ completion_time``.
- **repetitions** — repetition events at ``t ≤ time_limit`` and before the first fatal fault.
- **stuck** — at sample i the net displacement over the trailing window
  ``‖p_i − p_j‖ < d_min`` where ``t_j`` is the latest sample with ``t_j ≤ t_i − N``;
  a fault at the first such sample of each run [N = 10 s, d_min = 0.05 m].
- **rate of advance** — ``max(progress, 0) / elapsed``; DHS form
  ``repetitions · L_centre / elapsed``.
- **policy latency** — p50/p95/p99 of the per-tick ``perf_counter_ns`` durations measured
  inside the tick (linear interpolation between order statistics, numpy's default).
- **CPU share** — ``(cpu_end − cpu_start) / (wall_end − wall_start)`` from
  ``time.process_time`` and ``time.perf_counter`` samples (1.0 = one core busy).
- **contacts per metre** — debounced onsets / distance; an event at ``t_i`` is an onset
  when ``i = 0`` or ``t_i − t_{i−1} ≥ g`` (gap to the previous *raw* event, so chatter
  within one touch is one onset) [g = 0.25 s].
- **heading reversals** — see :func:`heading_reversals` [deadband 0.15 rad/s, minimum
  duration 0.25 s, minimum heading change 10°].
- **command disagreement** — mean over ticks of
  ``√(((v − v_ref)/v_max)² + ((ω − ω_ref)/ω_max)²)`` against the reference follower's
  command on the true map.
- **body collisions** — rising edges of the body-contact flag.
- **commanded speed** — the mean issued forward speed ``(1/K) Σ_k v_k`` over the
  ``/command`` messages up to the end of the trial (m/s; the paper's Figure 6).
- **distance** — ``Σ ‖p_{k+1} − p_k‖`` of the true pose.
- **tactile traversability TT** — the bottleneck margin of the best path on touch-confirmed
  free space (:func:`tactile_traversability`), kept online as a monotone lower bound
  (:class:`OnlineTT`), after Mazurick & Ferworn's follow-up (Robotics 2026, 15(3), 65);
  its predictive validity by :func:`auc` and :func:`r_squared` against outcomes. In a
  trial, :class:`RouteTT` (start cell → a goal region on the route, the choice argued
  there) recomputes it on the map at most ``[metrics] tt_rate_hz`` times a second and the
  run logs ``/tt`` every tick.
- **early window** — the first quarter of the trial's time limit ``L``, ``[t_0,
  min(t_0 + ¼L, t_end)]`` (:func:`early_end_s`). ``L`` is fixed before the trial starts,
  so the early predictors are causal: a fraction of the trial's *own* duration would tell
  them how long the trial lasted, i.e. its outcome. A trial ending before ``t_0 + ¼L`` is
  scored over the time it ran. ``tt_early_m`` — the TT bound ``T̲`` at its end
  (:func:`tt_at`; ``-inf`` while the goal is unreached); ``tt_final_m`` — ``T̲`` at the
  end of the trial; ``contact_rate_early_hz`` — debounced contact onsets per second in it
  (:func:`contact_rate`); ``dwell_early_frac`` — the fraction of it with true speed below
  ``TrialSpec.dwell_speed_mps`` [0.02 m/s] (:func:`dwell_fraction`).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import ndimage

if TYPE_CHECKING:
    from tacplan.logs import LogData

FATAL_FAULTS: tuple[str, ...] = ("stuck", "body_collision", "left_course")


def _f64(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).ravel()


# ----------------------------------------------------------------------------- outcome


def first_fatal_time(fault_t_s: Sequence[float], fault_kinds: Sequence[str],
                     fatal: Iterable[str] = FATAL_FAULTS) -> float:
    """The earliest time (s) of a fault whose kind is in ``fatal``; ``inf`` if none.

    Raises ValueError when the two sequences differ in length."""
    if len(fault_t_s) != len(fault_kinds):
        raise ValueError(f"{len(fault_t_s)} fault times but {len(fault_kinds)} fault kinds")
    fatal = set(fatal)
    times = [float(t) for t, k in zip(fault_t_s, fault_kinds, strict=True) if k in fatal]
    return min(times) if times else math.inf


def success(completion_time_s: float | None, time_limit_s: float,
            fault_t_s: Sequence[float] = (), fault_kinds: Sequence[str] = (),
            fatal: Iterable[str] = FATAL_FAULTS) -> bool:
    """Whether the trial succeeded.

    ``success = (t_c is not None) ∧ (t_c ≤ T_limit) ∧ (t_first_fatal > t_c)`` where ``t_c``
    is the completion time (None: never completed) and ``t_first_fatal`` the first fault of
    a kind in ``fatal`` (default stuck, body collision, leaving the course). Faults after
    completion do not count. Raises ValueError as :func:`first_fatal_time`.
    """
    t_f = first_fatal_time(fault_t_s, fault_kinds, fatal)
    if completion_time_s is None or not math.isfinite(completion_time_s):
        return False
    return completion_time_s <= time_limit_s and t_f > completion_time_s


def repetitions(repetition_t_s: Sequence[float], time_limit_s: float,
                fault_t_s: Sequence[float] = (), fault_kinds: Sequence[str] = (),
                fatal: Iterable[str] = FATAL_FAULTS) -> int:
    """Repetitions that count (DHS: any fault ends the attempt).

    ``R = #{t_r : t_r ≤ T_limit ∧ t_r < t_first_fatal}`` over the repetition event times
    ``t_r`` (one per full figure-8 back across the start line)."""
    t_f = first_fatal_time(fault_t_s, fault_kinds, fatal)
    t = _f64(repetition_t_s)
    return int(np.count_nonzero((t <= time_limit_s) & (t < t_f)))


def stuck_onsets(t_s: Sequence[float], positions: Any, window_s: float = 10.0,
                 min_displacement_m: float = 0.05) -> np.ndarray:
    """Times (s) at which the robot is found stuck: "moved less than d_min in N s".

    ``positions`` is ``(n,)`` (e.g. centre-line progress) or ``(n, d)`` (e.g. x, y).
    Sample i is stuck when ``t_i − t_0 ≥ N`` and every position from ``p_j`` to ``p_i`` —
    ``j`` the latest sample with ``t_j ≤ t_i − N`` — lies within ``d_min`` of ``p_j`` along
    every coordinate (``max_k |p_k − p_j| < d_min`` per axis): the robot never got
    ``d_min`` away over the window. (Comparing the end points alone would call a round
    trip out and back within N s stuck.) Returns ``t_i`` of the first sample of each run of
    stuck samples. Raises ValueError on mismatched lengths or non-increasing times.
    """
    t = _f64(t_s)
    p = np.asarray(positions, dtype=np.float64)
    p = p.reshape(len(p), -1) if p.size else p.reshape(0, 1)
    if len(p) != len(t):
        raise ValueError(f"{len(t)} times but {len(p)} positions")
    if len(t) < 2:
        return np.empty(0)
    if np.any(np.diff(t) <= 0):
        raise ValueError("stuck_onsets: times must be strictly increasing")
    j = np.searchsorted(t, t - window_s, side="right") - 1
    ok = j >= 0
    disp = np.full(len(t), np.inf)
    if ok.any():
        i = np.flatnonzero(ok)
        lo, hi = _range_extrema(p, j[ok], i)  # per axis over samples j … i
        disp[ok] = np.maximum(np.abs(hi - p[j[ok]]), np.abs(lo - p[j[ok]])).max(axis=1)
    stuck = disp < min_displacement_m
    rising = stuck & ~np.concatenate(([False], stuck[:-1]))
    return t[rising]


def _range_extrema(p: np.ndarray, a: np.ndarray, b: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis min and max of ``p[a[k]:b[k] + 1]`` for every k (``a ≤ b``), by a sparse
    table: O(n log n) to build, O(1) per query."""
    mins, maxs = [p], [p]
    span = 1
    while 2 * span <= len(p):
        mins.append(np.minimum(mins[-1][:-span], mins[-1][span:]))
        maxs.append(np.maximum(maxs[-1][:-span], maxs[-1][span:]))
        span *= 2
    length = b - a + 1
    level = np.floor(np.log2(length)).astype(np.int64)
    lo = np.empty((len(a), p.shape[1]))
    hi = np.empty((len(a), p.shape[1]))
    for lv in np.unique(level):
        k = level == lv
        w = 1 << int(lv)
        lo[k] = np.minimum(mins[lv][a[k]], mins[lv][b[k] - w + 1])
        hi[k] = np.maximum(maxs[lv][a[k]], maxs[lv][b[k] - w + 1])
    return lo, hi


def rate_of_advance(progress_m: float, elapsed_s: float) -> float:
    """Centre-line metres completed per second: ``max(progress, 0) / elapsed`` (m/s).

    Raises ValueError when ``elapsed_s ≤ 0`` or a value is not finite."""
    if not (math.isfinite(progress_m) and math.isfinite(elapsed_s)) or elapsed_s <= 0:
        raise ValueError(f"rate_of_advance: progress {progress_m!r} m, elapsed "
                         f"{elapsed_s!r} s (need finite, elapsed > 0)")
    return max(progress_m, 0.0) / elapsed_s


def rate_of_advance_dhs(n_repetitions: int, centre_line_length_m: float,
                        elapsed_s: float) -> float:
    """The DHS test-method form: ``repetitions · L_centre / elapsed`` (m/s).

    Raises ValueError when ``elapsed_s ≤ 0`` or ``L_centre < 0``."""
    if elapsed_s <= 0 or centre_line_length_m < 0 or n_repetitions < 0:
        raise ValueError(f"rate_of_advance_dhs: {n_repetitions} repetitions, L = "
                         f"{centre_line_length_m} m, elapsed {elapsed_s} s")
    return n_repetitions * centre_line_length_m / elapsed_s


# ----------------------------------------------------------------------------- compute


@dataclass(frozen=True, slots=True)
class LatencyStats:
    """Tick latency percentiles, mean and max (ms) over ``n`` ticks."""

    p50_ms: float
    p95_ms: float
    p99_ms: float
    mean_ms: float
    max_ms: float
    n: int


def latency_stats(durations_ns: Any) -> LatencyStats:
    """Percentiles of per-tick durations (``perf_counter_ns`` differences measured inside
    the tick): ``p_q = quantile(d, q)`` with linear interpolation between order statistics
    (Hyndman–Fan type 7, numpy's default), in ms. Raises ValueError when empty or negative.
    """
    d = np.asarray(durations_ns, dtype=np.float64).ravel()
    if d.size == 0:
        raise ValueError("latency_stats: no tick durations")
    if np.any(d < 0) or not np.all(np.isfinite(d)):
        raise ValueError("latency_stats: durations must be finite and ≥ 0")
    p50, p95, p99 = np.percentile(d, [50.0, 95.0, 99.0]) * 1e-6
    return LatencyStats(float(p50), float(p95), float(p99), float(d.mean() * 1e-6),
                        float(d.max() * 1e-6), int(d.size))


def cpu_share(cpu_s: Any, wall_s: Any) -> float:
    """Process CPU time over wall time for the run: ``(c_end − c_0) / (w_end − w_0)``.

    ``cpu_s`` are ``time.process_time()`` samples, ``wall_s`` ``time.perf_counter()`` at the
    same instants (≥ 2). 1.0 means one core busy throughout; above 1 needs threads.
    Raises ValueError for fewer than two samples, mismatched lengths or no wall time.
    """
    c, w = _f64(cpu_s), _f64(wall_s)
    if len(c) != len(w) or len(c) < 2:
        raise ValueError(f"cpu_share: need ≥ 2 paired samples, got {len(c)} and {len(w)}")
    span = w[-1] - w[0]
    if not span > 0:
        raise ValueError(f"cpu_share: wall time span {span} s must be > 0")
    return float((c[-1] - c[0]) / span)


# ----------------------------------------------------------------------------- contacts


def debounce_onsets(t_s: Any, min_gap_s: float = 0.25) -> np.ndarray:
    """Debounced onsets of events at times ``t_s`` (sorted first).

    ``t_i`` is an onset when ``i = 0`` or ``t_i − t_{i−1} ≥ g``: the gap to the previous raw
    event, so a run of contact samples closer than ``g`` (one touch, FSR chatter) counts
    once. Works on contact-sample times and on onset times alike."""
    t = np.sort(_f64(t_s))
    if t.size == 0:
        return t
    keep = np.concatenate(([True], np.diff(t) >= min_gap_s))
    return t[keep]


def distance_travelled(xy: Any) -> float:
    """Path length ``Σ_k ‖p_{k+1} − p_k‖`` (m) of an ``(n, 2)`` trace (0 below 2 points)."""
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def contacts_per_metre(contact_t_s: Any, distance_m: float, min_gap_s: float = 0.25) -> float:
    """``n_onsets / distance`` with onsets from :func:`debounce_onsets` (1/m).

    Zero distance: 0.0 without contacts, ``inf`` with some. Raises ValueError for a
    negative or non-finite distance."""
    if not math.isfinite(distance_m) or distance_m < 0:
        raise ValueError(f"contacts_per_metre: distance {distance_m!r} m must be ≥ 0")
    n = len(debounce_onsets(contact_t_s, min_gap_s))
    if distance_m == 0:
        return 0.0 if n == 0 else math.inf
    return n / distance_m


def body_collisions(body_contact: Any) -> int:
    """Number of collision episodes: rising edges of the body-contact flag
    (``#{k : b_k ∧ ¬b_{k−1}}``, with ``b_{−1} = False``)."""
    b = np.asarray(body_contact, dtype=bool).ravel()
    if b.size == 0:
        return 0
    return int(np.count_nonzero(b & ~np.concatenate(([False], b[:-1]))))


# ----------------------------------------------------------------------------- behaviour


@dataclass(frozen=True, slots=True)
class ReversalParams:
    """Heading-reversal parameters: yaw-rate deadband (rad/s), minimum turn duration (s) and
    minimum heading change of a turn (rad)."""

    deadband_radps: float = 0.15
    min_duration_s: float = 0.25
    min_heading_change_rad: float = math.radians(10.0)


def yaw_rate(t_s: Any, yaw_rad: Any) -> np.ndarray:
    """Yaw rate (rad/s) of a heading trace: ``np.gradient(unwrap(ψ), t)`` (one per sample;
    zeros below two samples)."""
    t, psi = _f64(t_s), _f64(yaw_rad)
    if len(t) < 2:
        return np.zeros(len(t))
    return np.gradient(np.unwrap(psi), t)


def heading_reversals(t_s: Any, omega_radps: Any, params: ReversalParams = ReversalParams()
                      ) -> int:
    """Heading reversals: sign flips between consecutive significant turns.

    With per-sample durations ``Δt_k = t_{k+1} − t_k`` (the last sample gets the median):

    1. each sample has a turn sign ``s_k = sign(ω_k)`` if ``|ω_k| > deadband``, else 0;
    2. the samples with ``s_k ≠ 0`` are split into *turns*, maximal runs of equal sign
       (deadband samples between two samples of one sign do not split a turn);
    3. a turn is significant when its duration ``Σ Δt_k ≥ min_duration`` and its heading
       change ``|Σ ω_k Δt_k| ≥ min_heading_change`` (sums over the turn's samples);
    4. reversals = the number of sign changes in the sequence of significant turns.

    So left–(small right)–left is 0 reversals and left–right–left is 2. Raises ValueError on
    mismatched lengths.
    """
    t, w = _f64(t_s), _f64(omega_radps)
    if len(t) != len(w):
        raise ValueError(f"heading_reversals: {len(t)} times but {len(w)} yaw rates")
    if len(t) < 2:
        return 0
    d = np.diff(t)
    dt = np.concatenate((d, [np.median(d)]))
    s = np.where(np.abs(w) > params.deadband_radps, np.sign(w), 0.0)
    idx = np.flatnonzero(s)
    if idx.size == 0:
        return 0
    sg = s[idx]
    starts = np.concatenate(([0], np.flatnonzero(np.diff(sg)) + 1))
    dur = np.add.reduceat(dt[idx], starts)
    dpsi = np.add.reduceat(w[idx] * dt[idx], starts)
    sig = (dur >= params.min_duration_s) & (np.abs(dpsi) >= params.min_heading_change_rad)
    signs = sg[starts][sig]
    return int(np.count_nonzero(np.diff(signs)))


def command_disagreement(v_mps: Any, omega_radps: Any, v_ref_mps: Any, omega_ref_radps: Any,
                         v_max_mps: float, omega_max_radps: float) -> float:
    """Mean normalised ℓ2 distance between issued and reference commands (dimensionless).

    ``D = (1/K) Σ_k √(((v_k − v*_k)/v_max)² + ((ω_k − ω*_k)/ω_max)²)`` over the K ticks
    where all four values are finite; ``v*, ω*`` the reference planner's command on the
    true map at the same tick. Raises ValueError for mismatched lengths, non-positive
    limits or no finite tick.
    """
    a = [_f64(x) for x in (v_mps, omega_radps, v_ref_mps, omega_ref_radps)]
    if len({len(x) for x in a}) != 1:
        raise ValueError(f"command_disagreement: lengths {[len(x) for x in a]} differ")
    if not (v_max_mps > 0 and omega_max_radps > 0):
        raise ValueError(f"command_disagreement: v_max {v_max_mps}, ω_max "
                         f"{omega_max_radps} must be > 0")
    v, w, vr, wr = a
    ok = np.isfinite(v) & np.isfinite(w) & np.isfinite(vr) & np.isfinite(wr)
    if not ok.any():
        raise ValueError("command_disagreement: no tick with finite commands")
    e = np.hypot((v[ok] - vr[ok]) / v_max_mps, (w[ok] - wr[ok]) / omega_max_radps)
    return float(e.mean())


# ----------------------------------------------------------------------------- TT


@dataclass(frozen=True, slots=True, eq=False)
class TTResult:
    """Tactile traversability: the bottleneck margin ``value`` (m; ``-inf`` if the goal is
    unreachable on free cells) and one widest path, ``(k, 2)`` int cells ``[iy, ix]``."""

    value: float
    path: np.ndarray

    @property
    def reachable(self) -> bool:
        """Whether some free path joins start and goal."""
        return self.value != -math.inf


def margin_field(clearance_m: Any, half_width_m: float, penalty_m: Any = 0.0) -> np.ndarray:
    """The per-cell margin ``φ = c − w/2 − p`` (m): clearance minus half the body width,
    less a penalty ``p ≥ 0`` in metres (e.g. ``λ_m·M + λ_τ·τ̂``)."""
    return np.asarray(clearance_m, dtype=np.float64) - half_width_m - np.asarray(
        penalty_m, dtype=np.float64)


_N4 = ((-1, 0), (1, 0), (0, -1), (0, 1))
_N8 = (*_N4, (-1, -1), (-1, 1), (1, -1), (1, 1))


def tactile_traversability(free: Any, clearance_m: Any, penalty_m: Any, start: tuple[int, int],
                           goal: tuple[int, int], half_width_m: float = 0.0,
                           connectivity: int = 8) -> TTResult:
    """TT = the bottleneck margin of the best path on touch-confirmed free space.

    ``T = max_{P: start→goal, P ⊆ F} min_{x ∈ P} φ(x)``, ``φ = c − w/2 − p``
    (:func:`margin_field`), over paths of 4- or 8-connected cells (diagonal steps between
    free cells allowed; the clearance already accounts for the body) in the free mask F.
    Computed by a max–min (widest-path) Dijkstra: pop the cell with the largest bottleneck
    ``b``, relax neighbours to ``min(b, φ(n))``. ``start``/``goal`` are ``(iy, ix)``.
    Returns ``-inf`` and an empty path when either end is not free or no path exists.
    Raises ValueError for mismatched shapes, ends outside the grid or bad connectivity.
    """
    fm = np.asarray(free, dtype=bool)
    phi = margin_field(clearance_m, half_width_m, penalty_m)
    phi = np.broadcast_to(phi, fm.shape) if phi.ndim == 0 else phi
    if phi.shape != fm.shape or fm.ndim != 2:
        raise ValueError(f"tactile_traversability: free {fm.shape} and margin {phi.shape} "
                         "must be the same 2-D shape")
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity = {connectivity}: expected 4 or 8")
    ny, nx = fm.shape
    for name, (iy, ix) in (("start", start), ("goal", goal)):
        if not (0 <= iy < ny and 0 <= ix < nx):
            raise ValueError(f"{name} cell {(iy, ix)} outside the {ny} x {nx} grid")
    none = TTResult(-math.inf, np.empty((0, 2), dtype=np.int64))
    if not (fm[start] and fm[goal]):
        return none
    # Padded flat arrays: a ring of blocked cells removes bounds checks.
    w = nx + 2
    fp = np.zeros((ny + 2, w), dtype=bool)
    fp[1:-1, 1:-1] = fm
    pp = np.full((ny + 2, w), -math.inf)
    pp[1:-1, 1:-1] = phi
    freef = fp.ravel().tolist()
    phif = pp.ravel().tolist()
    offs = [dy * w + dx for dy, dx in (_N8 if connectivity == 8 else _N4)]
    s = (start[0] + 1) * w + start[1] + 1
    g = (goal[0] + 1) * w + goal[1] + 1
    best = [-math.inf] * len(freef)
    parent = [-1] * len(freef)
    done = [False] * len(freef)
    best[s] = phif[s]
    heap = [(-best[s], s)]
    while heap:
        nb, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == g:
            break
        b = -nb
        for o in offs:
            v = u + o
            if freef[v] and not done[v]:
                c = phif[v] if phif[v] < b else b
                if c > best[v]:
                    best[v] = c
                    parent[v] = u
                    heapq.heappush(heap, (-c, v))
    if not done[g]:
        return none
    cells = []
    v = g
    while v != -1:
        cells.append((v // w - 1, v % w - 1))
        v = parent[v]
    return TTResult(float(best[g]), np.asarray(cells[::-1], dtype=np.int64))


@dataclass(slots=True)
class OnlineTT:
    """TT kept online as a monotone lower bound: ``T̲_t = max_{s ≤ t} T_s``.

    Each :meth:`update` computes TT on the current touch-confirmed free space. Touch only
    confirms cells, and a clearance computed with unknown cells as obstacles never
    overestimates the true one, so every ``T_s`` bounds the true bottleneck from below (for
    the penalties of its time); their running maximum is the tightest such bound so far and
    never decreases. ``history`` keeps ``(t_s, T_s, T̲_t)``.
    """

    value: float = -math.inf
    history: list[tuple[float, float, float]] = field(default_factory=list)

    def update(self, t_s: float, free: Any, clearance_m: Any, penalty_m: Any,
               start: tuple[int, int], goal: tuple[int, int], half_width_m: float = 0.0,
               connectivity: int = 8) -> float:
        """Recompute TT at ``t_s`` and return the running lower bound ``T̲_t``."""
        return self.add(t_s, tactile_traversability(free, clearance_m, penalty_m, start, goal,
                                                    half_width_m, connectivity).value)

    def add(self, t_s: float, tt_m: float) -> float:
        """Take a TT value ``T_s`` computed elsewhere; return the running bound."""
        self.value = max(self.value, tt_m)
        self.history.append((t_s, tt_m, self.value))
        return self.value


def clearance_field(free: Any, resolution_m: float) -> np.ndarray:
    """Clearance ``c(x)`` (m) of every cell: the Euclidean distance between the centres of
    ``x`` and of the nearest cell that is *not* free (cells outside the grid count as not
    free), ``scipy.ndimage.distance_transform_edt`` × resolution; 0 on non-free cells.

    Computed on the bounding box of the free cells grown by one cell (every cell outside it
    is not free, so the nearest non-free cell of a free cell is never farther than that
    ring): the values are exactly those of the whole grid."""
    fm = np.asarray(free, dtype=bool)
    out = np.zeros(fm.shape, dtype=np.float64)
    rows, cols = np.flatnonzero(fm.any(axis=1)), np.flatnonzero(fm.any(axis=0))
    if rows.size == 0:
        return out
    sl = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    padded = np.zeros((rows[-1] - rows[0] + 3, cols[-1] - cols[0] + 3), dtype=bool)
    padded[1:-1, 1:-1] = fm[sl]
    d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    out[sl] = d * resolution_m
    return out


_STRUCT = {4: ndimage.generate_binary_structure(2, 1), 8: np.ones((3, 3), dtype=bool)}


def widest_path_value(free: Any, phi: Any, start: tuple[int, int], goal: Any,
                      connectivity: int = 8, hint_m: float | None = None) -> float:
    """The value of :func:`tactile_traversability` (same paths, same ``-inf``), to a goal
    cell ``(iy, ix)`` or a goal *set* (a bool mask: the best of its free cells), without a
    Python loop over cells.

    A path of bottleneck ``≥ θ`` exists iff start and goal share a connected component of
    ``F ∩ {φ ≥ θ}``, so ``T`` is the largest margin value ``θ`` of the start's component for
    which they do; found by bisection over the sorted distinct ``φ`` of that component,
    ``≤ min(φ(start), max φ(goal))``, one ``scipy.ndimage.label`` per step (≈ log₂ of the
    component's cell count) on the component's bounding box. ``φ`` is the margin field
    itself (half width and penalty already subtracted, :func:`margin_field`).

    ``hint_m`` (e.g. the previous value on a slowly changing map) only saves work: the
    largest ``φ ≤ hint`` and the next value above it are tested first, and when the first
    is feasible and the second is not it is the answer (two labels, no sort); otherwise the
    bisection runs on the side of the hint that holds ``T``. The result never depends on
    it."""
    fm = np.asarray(free, dtype=bool)
    ph = np.asarray(phi, dtype=np.float64)
    if ph.shape != fm.shape:
        ph = np.broadcast_to(ph, fm.shape)
    if isinstance(goal, tuple):
        gm = np.zeros(fm.shape, dtype=bool)
        gm[goal] = True
    else:
        gm = np.asarray(goal, dtype=bool)
    if gm.shape != fm.shape or fm.ndim != 2:
        raise ValueError(f"widest_path_value: free {fm.shape}, margin {ph.shape} and goal "
                         f"{gm.shape} must be the same 2-D shape")
    if connectivity not in _STRUCT:
        raise ValueError(f"connectivity = {connectivity}: expected 4 or 8")
    if not (0 <= start[0] < fm.shape[0] and 0 <= start[1] < fm.shape[1]):
        raise ValueError(f"start cell {start} outside the {fm.shape[0]} x {fm.shape[1]} grid")
    if not fm[start]:
        return -math.inf
    st = _STRUCT[connectivity]
    lab, _ = ndimage.label(fm, st)
    comp = lab == lab[start]
    g = gm & comp
    if not g.any():
        return -math.inf
    sl = ndimage.find_objects(comp.astype(np.int8))[0]
    comp, ph, g = comp[sl], ph[sl], g[sl]
    s = (start[0] - sl[0].start, start[1] - sl[1].start)
    top = min(ph[s], ph[g].max())

    def feasible(theta: float) -> bool:
        lab2, _ = ndimage.label(comp & (ph >= theta), st)
        return bool(np.any(lab2[g] == lab2[s]))

    floor, ceil = -math.inf, top  # T lies in [floor, ceil]
    if hint_m is not None and not math.isnan(hint_m):
        below = ph[comp & (ph <= min(hint_m, top))]
        if below.size:
            theta = float(below.max())
            if feasible(theta):
                above = ph[comp & (ph > theta) & (ph <= top)]
                if above.size == 0:
                    return theta
                nxt = float(above.min())
                if not feasible(nxt):
                    return theta
                floor = nxt
            else:
                ceil = float(np.max(ph[comp & (ph < theta)], initial=-math.inf))
    cand = ph[comp]
    vals = np.unique(cand[(cand >= floor) & (cand <= ceil)])
    # vals[0] is feasible: the component's minimum, or a value shown feasible above
    lo, hi = 0, len(vals) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if feasible(vals[mid]):
            lo = mid
        else:
            hi = mid - 1
    return float(vals[lo])


def _cell_centres(geometry: Any, sl: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray]:
    iy = np.arange(sl[0].start, sl[0].stop)
    ix = np.arange(sl[1].start, sl[1].stop)
    res = geometry.resolution_m
    return (geometry.origin_x_m + (ix[None, :] + 0.5) * res,
            geometry.origin_y_m + (iy[:, None] + 0.5) * res)


def tt_penalty(memory_near: Any, tau: Any, memory_weight_m: float, memory_half: float,
               terrain_weight_m: float) -> np.ndarray:
    """The margin penalty (m): ``p = w_m·M′/(M′ + M_½) + w_τ·τ̂`` with ``M′`` the memory
    near the cell and ``τ̂ ∈ [0, 1]`` its terrain proxy (``[metrics] tt_memory_weight_m``,
    ``tt_memory_half``, ``tt_terrain_weight_m``); ``0 ≤ p ≤ w_m + w_τ``."""
    m = np.maximum(np.asarray(memory_near, dtype=np.float64), 0.0)
    return memory_weight_m * m / (m + memory_half) + terrain_weight_m * np.asarray(
        tau, dtype=np.float64)


def route_tt_fields(world: Any, pose: Any, rays: Any | None, params: Any,
                    window: tuple[slice, slice] | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The touch-confirmed free mask F and the margin field φ of ``world`` (a
    :class:`~tacplan.maps.world.WorldModel`) on ``window`` (row, column slices; None: the
    whole grid), with the robot at ``pose`` (odometry frame) and its latest ray evaluation
    ``rays`` (:class:`~tacplan.maps.world.RayEval`, for τ̂; None: no terrain penalty).
    A window must hold every free cell (then the values equal the whole grid's there).

    - ``F``: cells whose occupancy is FREE (``p < p_free``): swept by the tentacle or under
      the body; unknown and occupied cells are blocked (the pessimistic free space).
    - ``c``: :func:`clearance_field` of F on the whole grid (m).
    - ``M′(x)``: the largest memory ``M_t`` over the square of half-side ``⌊w/(2h)⌉`` cells
      around ``x`` (``w`` the body width, ``h`` the resolution): the memory risk of placing
      the body's centre there.
    - ``τ̂(x)``: the terrain proxy of the candidate ray whose angular bin holds the bearing
      from the robot to ``x``, for cells within the ray horizon; 0 elsewhere or without rays.
    - ``φ = c − w/2 − p`` (:func:`margin_field`, :func:`tt_penalty`); ``φ`` is only
      meaningful on F.
    """
    occ = world.occupancy
    full = np.asarray(occ.logodds) < occ.l_free
    ny, nx = full.shape
    sl = window if window is not None else (slice(0, ny), slice(0, nx))
    if window is not None and np.count_nonzero(full[sl]) != np.count_nonzero(full):
        raise ValueError("route_tt_fields: the window must hold every free cell")
    return _tt_fields(world, pose, rays, params, full, sl)


def _tt_fields(world: Any, pose: Any, rays: Any | None, params: Any, full: np.ndarray,
               sl: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray]:
    geom = world.geometry
    ny, nx = full.shape
    free = full[sl]
    clearance = clearance_field(free, geom.resolution_m)  # off-window cells: not free
    half_w = 0.5 * world.config.robot.width_m
    pen = np.zeros(free.shape)
    if params.tt_memory_weight_m > 0:
        k = max(0, round(half_w / geom.resolution_m))
        r0, r1 = max(sl[0].start - k, 0), min(sl[0].stop + k, ny)
        c0, c1 = max(sl[1].start - k, 0), min(sl[1].stop + k, nx)
        mem = np.asarray(world.memory.values())[r0:r1, c0:c1]
        if mem.size and mem.max() > 0:
            near = ndimage.maximum_filter(mem, size=2 * k + 1, mode="constant", cval=0.0)
            near = near[sl[0].start - r0:sl[0].stop - r0, sl[1].start - c0:sl[1].stop - c0]
            pen += tt_penalty(near, 0.0, params.tt_memory_weight_m, params.tt_memory_half,
                              0.0)
    if rays is not None and params.tt_terrain_weight_m > 0 and len(rays.headings_rad) >= 2:
        # only cells within the horizon get a τ̂: work on their bounding box in the window
        res, hz = geom.resolution_m, world.rays.horizon_m
        y0 = max(sl[0].start, math.floor((pose.y_m - hz - geom.origin_y_m) / res))
        y1 = min(sl[0].stop, math.ceil((pose.y_m + hz - geom.origin_y_m) / res) + 1)
        x0 = max(sl[1].start, math.floor((pose.x_m - hz - geom.origin_x_m) / res))
        x1 = min(sl[1].stop, math.ceil((pose.x_m + hz - geom.origin_x_m) / res) + 1)
        if y1 > y0 and x1 > x0:
            box = (slice(y0, y1), slice(x0, x1))
            hd = np.asarray(rays.headings_rad, dtype=np.float64)
            n = len(hd)
            step = (hd[1] - hd[0]) % (2 * math.pi)
            cx, cy = _cell_centres(geom, box)
            dx, dy = cx - pose.x_m, cy - pose.y_m
            near_robot = np.hypot(dx, dy) <= hz
            rel = (np.arctan2(dy, dx) - hd[0]) % (2 * math.pi)
            if abs(n * step - 2 * math.pi) < 1e-9:  # the rays tile the circle
                j = np.rint(rel / step).astype(np.int64) % n
                ok = near_robot
            else:
                rel = np.where(rel > math.pi + 0.5 * (n - 1) * step, rel - 2 * math.pi, rel)
                j = np.rint(rel / step).astype(np.int64)
                ok = near_robot & (j >= 0) & (j < n)
            tau = np.zeros((y1 - y0, x1 - x0))
            tau[ok] = np.asarray(rays.terrain.tau, dtype=np.float64)[j[ok]]
            sub = pen[y0 - sl[0].start:y1 - sl[0].start, x0 - sl[1].start:x1 - sl[1].start]
            sub += tt_penalty(0.0, tau, 0.0, params.tt_memory_half,
                              params.tt_terrain_weight_m)
    return free, margin_field(clearance, half_w, pen)


@dataclass(slots=True, eq=False)
class RouteTT:
    """Tactile traversability of a route task, computed online in every trial.

    **Start and goal.** ``start`` is the cell of the robot's (odometry) position at the
    start of the trial; the goal is the *set* of cells within ``[metrics] tt_goal_radius_m``
    of the route point ``[metrics] tt_goal_m`` ahead of the start along the centre line
    (clamped to an open route's end; keep it shorter than a closed route's lap), and a path
    reaches it at its best confirmed cell. ``T_s`` = :func:`widest_path_value` from start to
    goal on the map at ``s`` (:func:`route_tt_fields`); the recorded bound is the running
    maximum ``T̲_t = max_{s ≤ t} T_s`` (:class:`OnlineTT`).

    Why fixed ends: with fixed ends every ``T_s`` bounds one quantity from below — the TT
    between the same ends on the true free space (touch only confirms truly free cells, a
    clearance with unknown as blocked never exceeds the true one, the penalty is ≥ 0, and a
    confirmed path is a true path) — so the running maximum is a valid bound, monotone by
    construction, and ``tt_final_m`` is the tightest one a trial found. A moving end (the
    robot's cell, the farthest confirmed cell) bounds a different quantity at every ``s``:
    every path starts at the start cell, so ``T_s ≤ φ_s(start)``, and the running maximum
    of such values is set in the first seconds by the open space around the start and then
    stops moving — useless as a predictor. The goal sits on the route near the start so the
    bound is finite early: a trial that advances at a usual pace has confirmed a connected
    corridor to it well within its first quarter, and how wide that corridor is measures
    both the space and how well the robot has probed it; a trial that has not (blocked,
    stuck, or slow) has ``T̲ = −inf`` at 25 %, the lowest score. (The farthest confirmed
    cell is a poor end for another reason: it lies on the edge of the confirmed region, so
    its own clearance is about one cell and ``T_s ≈ h − w/2`` whatever the space.)

    The lower-bound argument holds as far as the map is right: odometry drift and the
    swept triangle (a chord between two contact-free tip positions, which can cut a corner
    the tip never touched) can mark a truly occupied cell free. The tests build worlds whose
    touches are exact and check ``T̲_t ≤`` the true-map TT there.

    **Cost.** :meth:`update` recomputes only when the world's :attr:`version` changed since
    the last computation and at most ``[metrics] tt_rate_hz`` times per second of sim time
    (deterministic: no wall clock), on the bounding box of the free cells; between
    recomputations the last values stand.
    """

    geometry: Any
    start: tuple[int, int]
    goal: np.ndarray  # bool mask of the goal cells, the grid's shape
    params: Any       # MetricsConfig
    online: OnlineTT = field(default_factory=OnlineTT)
    current: float = -math.inf
    recomputes: int = 0
    _version: int = -1
    _next_t_s: float = -math.inf

    @classmethod
    def for_route(cls, config: Any, geometry: Any, start_xy: tuple[float, float],
                  goal_xy: tuple[float, float]) -> RouteTT:
        """The tracker for a trial starting at ``start_xy`` with the goal point ``goal_xy``
        (world = odometry frame at the start, m). Raises ValueError when the start is off
        the grid."""
        cell = geometry.cell_of(*start_xy)
        if cell is None:
            raise ValueError(f"RouteTT: start {start_xy} is off the grid")
        full = (slice(0, geometry.ny), slice(0, geometry.nx))
        cx, cy = _cell_centres(geometry, full)
        r = config.metrics.tt_goal_radius_m
        goal = np.hypot(cx - goal_xy[0], cy - goal_xy[1]) <= max(
            r, 0.5 * geometry.resolution_m)
        return cls(geometry, divmod(int(cell), geometry.nx), goal, config.metrics)

    @property
    def value(self) -> float:
        """The running lower bound ``T̲_t`` (m; ``-inf`` before the goal is reached)."""
        return self.online.value

    def due(self, t_s: float, version: int) -> bool:
        """Whether :meth:`update` at ``t_s`` with the world at ``version`` recomputes."""
        return version != self._version and t_s >= self._next_t_s

    def compute(self, world: Any, pose: Any, rays: Any | None = None) -> float:
        """``T_s`` on the world's current map (no throttling, no state change)."""
        occ = world.occupancy
        fm = np.asarray(occ.logodds) < occ.l_free
        rows, cols = np.flatnonzero(fm.any(axis=1)), np.flatnonzero(fm.any(axis=0))
        if rows.size == 0 or not fm[self.start]:
            return -math.inf
        sl = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        free, phi = _tt_fields(world, pose, rays, self.params, fm, sl)
        s = (self.start[0] - rows[0], self.start[1] - cols[0])
        return widest_path_value(free, phi, s, self.goal[sl], hint_m=self.current)

    def update(self, t_s: float, world: Any, pose: Any, rays: Any | None = None) -> float:
        """Recompute ``T_s`` when :meth:`due`; return the running bound ``T̲_t``."""
        if not self.due(t_s, world.version):
            return self.online.value
        self._version = world.version
        self._next_t_s = t_s + 1.0 / self.params.tt_rate_hz
        self.current = self.compute(world, pose, rays)
        self.recomputes += 1
        return self.online.add(t_s, self.current)


def auc(scores: Any, outcomes: Any) -> float:
    """Area under the ROC curve of ``scores`` predicting binary ``outcomes``.

    ``AUC = (1/(n₊ n₋)) Σ_{i∈+} Σ_{j∈−} [1{s_i > s_j} + ½·1{s_i = s_j}]`` (Mann–Whitney).
    Scores may be ``±inf`` (a TT bound that never reached its goal is ``-inf``; two of them
    tie). Raises ValueError without both classes, on mismatched lengths or a NaN score."""
    s = _f64(scores)
    y = np.asarray(outcomes, dtype=bool).ravel()
    if len(s) != len(y):
        raise ValueError(f"auc: {len(s)} scores but {len(y)} outcomes")
    if np.isnan(s).any():
        raise ValueError("auc: a score is NaN")
    pos, neg = s[y], s[~y]
    if pos.size == 0 or neg.size == 0:
        raise ValueError("auc: needs at least one positive and one negative outcome")
    a, b = pos[:, None], neg[None, :]  # compared, not subtracted: -inf ties -inf
    return float((np.count_nonzero(a > b) + 0.5 * np.count_nonzero(a == b))
                 / (pos.size * neg.size))


def r_squared(x: Any, y: Any) -> float:
    """Coefficient of determination of the least-squares line ``y ≈ a + b x``:
    ``R² = 1 − SS_res / SS_tot`` (= Pearson r²). Raises ValueError below 3 points or for a
    constant ``x`` or ``y``."""
    a, b = _f64(x), _f64(y)
    if len(a) != len(b) or len(a) < 3:
        raise ValueError(f"r_squared: need ≥ 3 paired values, got {len(a)} and {len(b)}")
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        raise ValueError("r_squared: x and y must not be constant")
    slope, icpt = np.polyfit(a, b, 1)
    res = b - (icpt + slope * a)
    return float(1.0 - np.sum(res**2) / np.sum((b - b.mean()) ** 2))


# ----------------------------------------------------------------------------- early window

#: The early window of a trial: the first quarter of its time limit (``tt_early_m`` and
#: the baselines).
EARLY_FRACTION = 0.25


def early_end_s(t0_s: float, t_end_s: float, time_limit_s: float,
                fraction: float = EARLY_FRACTION) -> float:
    """End of the early window: ``t_e = min(t_0 + f·L, t_end)`` (s) [f = 0.25, ``L`` the
    time limit] — causal, unlike a fraction of the trial's own duration."""
    return min(t0_s + fraction * time_limit_s, t_end_s)


def tt_at(t_s: Any, tt_lower_m: Any, t_query_s: float) -> float:
    """The recorded TT bound at ``t_query_s``: the last ``/tt`` ``tt_lower_m`` with
    ``t ≤ t_query``; ``-inf`` before the first sample and where the value is null/NaN
    (unreachable). Times must be sorted."""
    t = _f64(t_s)
    v = _f64(tt_lower_m)
    if len(t) != len(v):
        raise ValueError(f"tt_at: {len(t)} times but {len(v)} values")
    i = int(np.searchsorted(t, t_query_s, side="right")) - 1
    if i < 0 or not np.isfinite(v[i]):
        return -math.inf
    return float(v[i])


def contact_rate(contact_t_s: Any, t0_s: float, t1_s: float, min_gap_s: float = 0.25) -> float:
    """Debounced contact onsets per second over ``[t_0, t_1]`` (Hz):
    ``#{onsets o : t_0 ≤ o ≤ t_1} / (t_1 − t_0)``, onsets from :func:`debounce_onsets` of
    the whole trial (so the window counts the same onsets as ``contact_onsets``). Raises
    ValueError unless ``t_1 > t_0``."""
    if not t1_s > t0_s:
        raise ValueError(f"contact_rate: window [{t0_s}, {t1_s}] s is empty")
    o = debounce_onsets(contact_t_s, min_gap_s)
    return int(np.count_nonzero((o >= t0_s) & (o <= t1_s))) / (t1_s - t0_s)


def dwell_fraction(t_s: Any, xy: Any, t0_s: float, t1_s: float, speed_mps: float) -> float:
    """Fraction of ``[t_0, t_1]`` spent nearly stationary: with the speed of each pose
    interval ``v_k = ‖p_{k+1} − p_k‖ / (t_{k+1} − t_k)``,
    ``Σ_k |[t_k, t_{k+1}] ∩ [t_0, t_1]|·1{v_k < v_dwell} / (t_1 − t_0)``; time before the
    first or after the last pose is not counted as dwell. Raises ValueError unless
    ``t_1 > t_0``."""
    if not t1_s > t0_s:
        raise ValueError(f"dwell_fraction: window [{t0_s}, {t1_s}] s is empty")
    t = _f64(t_s)
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(t) < 2:
        return 0.0
    dt = np.diff(t)
    ok = dt > 0
    v = np.full(len(dt), np.inf)
    v[ok] = np.hypot(*np.diff(p, axis=0)[ok].T) / dt[ok]
    overlap = np.clip(np.minimum(t[1:], t1_s) - np.maximum(t[:-1], t0_s), 0.0, None)
    return float(np.sum(overlap[v < speed_mps]) / (t1_s - t0_s))


# ----------------------------------------------------------------------------- from a log


@dataclass(frozen=True, slots=True)
class TrialSpec:
    """What scoring needs beyond the log: the course's time limit (s) and centre-line
    length (m), the robot's speed limits (for disagreement), and the metric parameters."""

    time_limit_s: float
    centre_line_length_m: float
    v_max_mps: float
    omega_max_radps: float
    contact_gap_s: float = 0.25
    reversals: ReversalParams = ReversalParams()
    fatal_faults: tuple[str, ...] = FATAL_FAULTS
    dwell_speed_mps: float = 0.02  # below this true speed the robot dwells (dwell_early_frac)


@dataclass(frozen=True, slots=True)
class TrialMetrics:
    """The metrics of one trial (units in the names; None where the log lacks the data)."""

    success: bool
    repetitions: int
    time_s: float
    distance_m: float
    progress_m: float
    rate_of_advance_mps: float
    rate_of_advance_dhs_mps: float
    latency: LatencyStats | None
    cpu_share: float | None
    contacts_per_m: float
    contact_onsets: int
    heading_reversals: int
    command_disagreement: float | None
    body_collisions: int
    faults: dict[str, int]
    # TT and its early-trial baselines (None when the log has no /tt, or no poses)
    tt_early_m: float | None = None
    tt_final_m: float | None = None
    contact_rate_early_hz: float | None = None
    dwell_early_frac: float | None = None
    commanded_speed_mps: float | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (non-finite numbers become None) with the ``tacplan run --json``
        keys."""
        def num(x: float | None) -> float | None:
            return x if x is not None and math.isfinite(x) else None

        lat = self.latency
        return {
            "success": self.success, "repetitions": self.repetitions, "time_s": self.time_s,
            "distance_m": self.distance_m, "progress_m": self.progress_m,
            "rate_of_advance_mps": num(self.rate_of_advance_mps),
            "rate_of_advance_dhs_mps": num(self.rate_of_advance_dhs_mps),
            "latency_ms": None if lat is None else {"p50": lat.p50_ms, "p95": lat.p95_ms,
                                                     "p99": lat.p99_ms},
            "cpu_share": num(self.cpu_share), "contacts_per_m": num(self.contacts_per_m),
            "heading_reversals": self.heading_reversals,
            "command_disagreement": num(self.command_disagreement),
            "body_collisions": self.body_collisions, "faults": dict(self.faults),
            "tt_early_m": num(self.tt_early_m), "tt_final_m": num(self.tt_final_m),
            "contact_rate_early_hz": num(self.contact_rate_early_hz),
            "dwell_early_frac": num(self.dwell_early_frac),
            "commanded_speed_mps": num(self.commanded_speed_mps),
        }


def metrics_from_log(log: LogData, spec: TrialSpec) -> TrialMetrics:
    """Score a recorded trial with the definitions above.

    Reads: ``/tick`` (latency, CPU share, start and end of the run), ``/events`` kinds
    ``repetition`` and ``finish`` (completion time), ``/faults``, ``/route`` (last
    ``progress_m``), ``/true_pose`` (distance; ``/odom`` when absent), ``/contacts``,
    ``/command`` (ω for heading reversals; v, ω for disagreement), ``/reference_command``
    (matched to ``/command`` by log time), ``/odom`` ``body_contact``, ``/tt``
    (``tt_lower_m``: ``tt_early_m`` at the early end ``t_e``, ``tt_final_m`` at the end).
    Elapsed time = (completion time, or the last tick) − first tick; the early window is
    ``[t_0, t_e]``, :func:`early_end_s`. Raises ValueError when the log has no ticks or
    commands to time the run by.
    """
    tick_t = log.column("/tick", "t_s")
    cmd_t = log.column("/command", "t_s")
    clock = tick_t if tick_t.size else cmd_t
    if clock.size == 0:
        raise ValueError(f"{log.path or '<memory>'}: no /tick or /command messages")
    ev = log.messages.get("/events", [])
    reps_t = [e["t_s"] for e in ev if e["kind"] == "repetition"]
    finish = [e["t_s"] for e in ev if e["kind"] == "finish"]
    completion = min(finish) if finish else None
    flt = log.messages.get("/faults", [])
    f_t, f_k = [f["t_s"] for f in flt], [f["kind"] for f in flt]
    ok = success(completion, spec.time_limit_s, f_t, f_k, spec.fatal_faults)
    n_rep = repetitions(reps_t, spec.time_limit_s, f_t, f_k, spec.fatal_faults)
    t0 = float(clock[0])
    t_end = completion if completion is not None else float(clock[-1])
    elapsed = t_end - t0
    pose_topic = "/true_pose" if log.count("/true_pose") else "/odom"
    poses = log.poses(pose_topic)
    dist = distance_travelled(poses[poses[:, 0] <= t_end, 1:3])
    prog = log.column("/route", "progress_m")
    progress = float(prog[-1]) if prog.size else 0.0
    contact_t = log.column("/contacts", "t_s")
    onsets = len(debounce_onsets(contact_t, spec.contact_gap_s))
    lat = latency_stats(log.column("/tick", "duration_ns")) if tick_t.size else None
    cpu = (cpu_share(log.column("/tick", "cpu_s"), log.column("/tick", "wall_s"))
           if tick_t.size >= 2 else None)
    omega = log.column("/command", "omega_radps")
    v_cmd = log.column("/command", "v_mps")[cmd_t <= t_end] if cmd_t.size else cmd_t
    rev = heading_reversals(cmd_t, omega, spec.reversals) if cmd_t.size else 0
    disagreement = None
    if log.count("/reference_command") and cmd_t.size:
        ct, rt = log.log_time_ns["/command"], log.log_time_ns["/reference_command"]
        _, ci, ri = np.intersect1d(ct, rt, assume_unique=False, return_indices=True)
        if ci.size:
            disagreement = command_disagreement(
                log.column("/command", "v_mps")[ci], omega[ci],
                log.column("/reference_command", "v_mps")[ri],
                log.column("/reference_command", "omega_radps")[ri],
                spec.v_max_mps, spec.omega_max_radps)
    faults: dict[str, int] = {}
    for k in f_k:
        faults[k] = faults.get(k, 0) + 1
    t_early = early_end_s(t0, t_end, spec.time_limit_s)
    tt_early = tt_final = rate_early = dwell_early = None
    if log.count("/tt"):
        tt_t, tt_lo = log.column("/tt", "t_s"), log.column("/tt", "tt_lower_m")
        tt_early, tt_final = tt_at(tt_t, tt_lo, t_early), tt_at(tt_t, tt_lo, t_end)
    if t_early > t0:
        rate_early = contact_rate(contact_t, t0, t_early, spec.contact_gap_s)
        if len(poses) >= 2:
            dwell_early = dwell_fraction(poses[:, 0], poses[:, 1:3], t0, t_early,
                                         spec.dwell_speed_mps)
    return TrialMetrics(
        success=ok, repetitions=n_rep, time_s=elapsed, distance_m=dist, progress_m=progress,
        rate_of_advance_mps=rate_of_advance(progress, elapsed) if elapsed > 0 else 0.0,
        rate_of_advance_dhs_mps=(rate_of_advance_dhs(n_rep, spec.centre_line_length_m,
                                                     elapsed) if elapsed > 0 else 0.0),
        latency=lat, cpu_share=cpu,
        contacts_per_m=contacts_per_metre(contact_t, dist, spec.contact_gap_s),
        contact_onsets=onsets, heading_reversals=rev, command_disagreement=disagreement,
        body_collisions=body_collisions(log.column("/odom", "body_contact", dtype=bool)),
        faults=faults, tt_early_m=tt_early, tt_final_m=tt_final,
        contact_rate_early_hz=rate_early, dwell_early_frac=dwell_early,
        commanded_speed_mps=float(np.mean(v_cmd)) if v_cmd.size else None)
