"""Two algorithms over the same seeds on the simulator, and the paired statistics.

``tacplan compare`` runs arm A and arm B on seeds ``0 … n−1`` (same course, lighting and
config; the seed fixes the simulator's randomness, so trial *i* of A and of B are a pair) and
summarises every metric of :class:`tacplan.experiments.metrics.TrialMetrics`.

Statistics (α = 0.05 unless told; ``t_{q,ν}`` the Student-t quantile, ``s`` the sample SD with
``n − 1``; non-finite values — a metric a log lacks — are dropped, pairwise for paired tests):

- **mean and CI** (:func:`mean_ci`): ``x̄ ± t_{1−α/2, n−1} · s/√n``.
- **paired difference** (:func:`paired_difference`): ``d_i = a_i − b_i``;
  ``d̄ ± t_{1−α/2, n−1} · s_d/√n``; paired t-test ``t = d̄ / (s_d/√n)``,
  ``p = 2·(1 − F_{t,n−1}(|t|))``. With ``s_d = 0`` the CI is ``[d̄, d̄]`` and ``p`` is 1 when
  ``d̄ = 0``, else 0 (the limit of t → ∞).
- **heading reversals over the seeds both finish** (``heading_reversals_both_finished``,
  a row of the summary, not a row column): the same mean, CI and paired test over only the
  pairs in which both trials succeeded, since a trial that ends early has had no time to
  reverse.
- **success rate with the Wilson score interval** (:func:`wilson_interval`), ``p̂ = k/n``:
  ``(p̂ + z²/2n ± z·√(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)``, ``z = Φ⁻¹(1 − α/2)``.
- **paired success difference, exact McNemar** (:func:`mcnemar_exact`): discordant pairs
  ``b = #(A succeeded, B failed)``, ``c = #(A failed, B succeeded)``;
  ``p = min(1, 2·Σ_{i ≤ min(b,c)} C(b+c, i) / 2^{b+c})`` (1 when ``b + c = 0``);
  difference of rates ``(b − c)/n``.
- **TOST equivalence on rate of advance** (:func:`tost_paired`), after Mazurick & Ferworn's
  Table 5: bounds ``±δ·mean(b)`` with ``δ`` = 5 % Indoor, 8 % Outdoor and Dark (relative to
  arm B, the reference arm); two one-sided paired t-tests
  (``statsmodels.stats.weightstats.ttost_paired``), ``p = max(p_low, p_upp)``; equivalent when
  ``p < α``, i.e. when the ``1 − 2α`` (90 %) CI of ``d̄`` lies inside ``(−δ·b̄, +δ·b̄)``.

Rate of advance is :attr:`TrialMetrics.rate_of_advance_mps` (centre-line metres completed /
elapsed time, defined for failed trials too).

Trials run in a :class:`concurrent.futures.ProcessPoolExecutor` (spawn context) of
``workers`` processes, each job plain data (:class:`TrialJob`); ``workers = 1`` runs them in
this process. Results are the same either way: a trial depends only on its job.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as sps

from tacplan import __version__
from tacplan.atomic import write_text
from tacplan.config import Config, loads_config
from tacplan.errors import InputError, TacplanError
from tacplan.experiments.trial import LIGHTING, TrialResult, TrialSpecIn, run_trial
from tacplan.logs import git_revision
from tacplan.sim.course import load_course
from tacplan.stack import ALGORITHMS, TickResult

log = logging.getLogger(__name__)

ALPHA = 0.05
#: TOST bounds on rate of advance, relative to the reference arm's mean (paper, Table 5).
TOST_BOUNDS: dict[str, float] = {"indoor": 0.05, "outdoor": 0.08, "dark": 0.08}

#: The compared metrics: (key, label, unit); keys are the row columns.
METRICS: tuple[tuple[str, str, str], ...] = (
    ("rate_of_advance_mps", "rate of advance", "m/s"),
    ("rate_of_advance_dhs_mps", "rate of advance (DHS)", "m/s"),
    ("contacts_per_m", "contacts per metre", "1/m"),
    ("heading_reversals", "heading reversals", ""),
    ("command_disagreement", "command disagreement", ""),
    ("latency_p50_ms", "latency p50", "ms"),
    ("latency_p95_ms", "latency p95", "ms"),
    ("latency_p99_ms", "latency p99", "ms"),
    ("cpu_share", "CPU share", ""),
    ("time_s", "time", "s"),
    ("distance_m", "distance", "m"),
    ("progress_m", "progress", "m"),
    ("repetitions", "repetitions", ""),
    ("body_collisions", "body collisions", ""),
    ("tt_early_m", "TT bound, first 25 % of the limit", "m"),
    ("tt_final_m", "TT bound at the end", "m"),
    ("contact_rate_early_hz", "contact rate, first 25 % of the limit", "1/s"),
    ("dwell_early_frac", "dwell fraction, first 25 % of the limit", ""),
    ("commanded_speed_mps", "mean commanded speed", "m/s"),
)
METRIC_KEYS = tuple(k for k, _, _ in METRICS)
ROW_KEYS = ("arm", "policy", "seed", "end", "success", *METRIC_KEYS, "wall_time_s")


def json_ready(x: Any) -> Any:
    """JSON-ready: non-finite floats and numpy scalars become None / Python numbers."""
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


# ----------------------------------------------------------------------------- statistics


@dataclass(frozen=True, slots=True)
class MeanCI:
    """Mean with its two-sided t interval at ``level``; ``n`` finite values, ``sd`` (ddof 1).
    ``lo``/``hi`` are NaN when ``n < 2``, everything NaN when ``n = 0``."""

    mean: float
    lo: float
    hi: float
    sd: float
    n: int
    level: float


def mean_ci(x: Sequence[float] | np.ndarray, level: float = 1 - ALPHA) -> MeanCI:
    """``x̄ ± t_{(1+level)/2, n−1} · s/√n`` over the finite values of ``x``."""
    v = np.asarray(x, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return MeanCI(math.nan, math.nan, math.nan, math.nan, 0, level)
    m = float(v.mean())
    if n < 2:
        return MeanCI(m, math.nan, math.nan, math.nan, 1, level)
    sd = float(v.std(ddof=1))
    half = float(sps.t.ppf((1 + level) / 2, n - 1)) * sd / math.sqrt(n)
    return MeanCI(m, m - half, m + half, sd, n, level)


@dataclass(frozen=True, slots=True)
class PairedDiff:
    """The paired difference ``d = a − b``: its mean and t interval, the paired t statistic
    and two-sided p-value, over ``n`` pairs with both values finite."""

    mean: float
    lo: float
    hi: float
    t: float
    p: float
    n: int
    level: float


def _pairs(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
           ) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in length: {a.size} and {b.size}")
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok]


def paired_difference(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
                      level: float = 1 - ALPHA) -> PairedDiff:
    """Paired difference and t-test (module docstring); pairs with a non-finite value are
    dropped. Raises ValueError when ``a`` and ``b`` differ in length."""
    a, b = _pairs(a, b)
    d = a - b
    ci = mean_ci(d, level)
    n = ci.n
    if n < 2:
        return PairedDiff(ci.mean, math.nan, math.nan, math.nan, math.nan, n, level)
    if ci.sd == 0.0:
        t = 0.0 if ci.mean == 0.0 else math.copysign(math.inf, ci.mean)
        return PairedDiff(ci.mean, ci.mean, ci.mean, t, 1.0 if ci.mean == 0.0 else 0.0, n,
                          level)
    t = ci.mean / (ci.sd / math.sqrt(n))
    p = float(2.0 * sps.t.sf(abs(t), n - 1))
    return PairedDiff(ci.mean, ci.lo, ci.hi, float(t), p, n, level)


@dataclass(frozen=True, slots=True)
class Proportion:
    """``k`` successes of ``n`` trials, ``rate = k/n`` and its Wilson interval at ``level``."""

    k: int
    n: int
    rate: float
    lo: float
    hi: float
    level: float


def wilson_interval(k: int, n: int, level: float = 1 - ALPHA) -> Proportion:
    """The Wilson score interval (module docstring). Raises ValueError unless
    ``0 ≤ k ≤ n`` and ``n ≥ 1``."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval: need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    z = float(sps.norm.ppf((1 + level) / 2))
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return Proportion(k, n, p, max(centre - half, 0.0), min(centre + half, 1.0), level)


@dataclass(frozen=True, slots=True)
class McNemar:
    """Exact McNemar test of paired successes: discordant counts ``b`` (A only) and ``c``
    (B only) over ``n`` pairs, the rate difference ``(b − c)/n`` and the two-sided p."""

    b: int
    c: int
    n: int
    diff: float
    p: float


def mcnemar_exact(a_success: Sequence[bool], b_success: Sequence[bool]) -> McNemar:
    """The exact (binomial) McNemar test (module docstring). Raises ValueError when the
    sequences differ in length or are empty."""
    a = np.asarray(a_success, dtype=bool).ravel()
    bb = np.asarray(b_success, dtype=bool).ravel()
    if a.size != bb.size or a.size == 0:
        raise ValueError(f"mcnemar_exact: need equal non-empty samples, got {a.size}, "
                         f"{bb.size}")
    b = int(np.sum(a & ~bb))
    c = int(np.sum(~a & bb))
    p = 1.0 if b + c == 0 else min(1.0, 2.0 * float(sps.binom.cdf(min(b, c), b + c, 0.5)))
    return McNemar(b, c, int(a.size), (b - c) / a.size, p)


@dataclass(frozen=True, slots=True)
class Tost:
    """TOST of the paired difference ``a − b`` against ``(low, upp) = (−δ·b̄, +δ·b̄)``.

    ``bound_rel`` δ; ``ref_mean`` b̄; ``diff`` d̄ with its ``1 − 2α`` interval
    ``ci_lo``/``ci_hi``; ``p_low``/``p_upp`` the one-sided p-values, ``p`` their maximum;
    ``equivalent`` ``p < alpha``; ``n`` pairs."""

    bound_rel: float
    ref_mean: float
    low: float
    upp: float
    diff: float
    ci_lo: float
    ci_hi: float
    p_low: float
    p_upp: float
    p: float
    equivalent: bool
    alpha: float
    n: int


def tost_paired(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
                bound_rel: float, alpha: float = ALPHA) -> Tost:
    """Paired TOST with bounds relative to ``mean(b)`` (module docstring), through
    ``statsmodels.stats.weightstats.ttost_paired``. Raises ValueError with fewer than two
    finite pairs, a non-positive reference mean or ``bound_rel ≤ 0``."""
    from statsmodels.stats.weightstats import ttost_paired

    a, b = _pairs(a, b)
    if a.size < 2:
        raise ValueError(f"TOST needs >= 2 finite pairs, got {a.size}")
    if not bound_rel > 0:
        raise ValueError(f"TOST bound {bound_rel!r}: must be > 0")
    ref = float(b.mean())
    if not ref > 0:
        raise ValueError(f"TOST: reference mean {ref!r} must be > 0 for relative bounds")
    low, upp = -bound_rel * ref, bound_rel * ref
    ci = paired_difference(a, b, level=1 - 2 * alpha)
    if (a - b).std(ddof=1) == 0.0:  # constant difference: the tests are degenerate
        p_low = 0.0 if ci.mean > low else 1.0
        p_upp = 0.0 if ci.mean < upp else 1.0
    else:
        _, (_, p_low, _), (_, p_upp, _) = ttost_paired(a, b, low, upp)
        p_low, p_upp = float(p_low), float(p_upp)
    p = max(p_low, p_upp)
    return Tost(bound_rel, ref, low, upp, ci.mean, ci.lo, ci.hi, p_low, p_upp, p,
                bool(p < alpha), alpha, int(a.size))


# ----------------------------------------------------------------------------- trials


@dataclass(frozen=True, slots=True)
class TrialJob:
    """One trial as plain data (picklable for a spawned worker): policy, course, lighting,
    seed, the resolved config as TOML text, the gate override, and whether to collect the
    gate's per-tick solve times."""

    policy: str
    course: str
    lighting: str
    seed: int
    config_toml: str
    gate: str | None = None
    arm: str = ""
    collect_gate: bool = False


def trial_row(res: TrialResult, arm: str = "") -> dict[str, Any]:
    """One trial's row: the :data:`ROW_KEYS` (missing metrics as NaN; a TT bound that never
    reached its goal stays ``-inf``)."""
    m = res.metrics

    def num(x: float | int | None) -> float:
        return math.nan if x is None else float(x)

    lat = m.latency
    return {
        "arm": arm, "policy": res.spec.policy, "seed": res.spec.seed, "end": res.end,
        "success": bool(m.success),
        "rate_of_advance_mps": num(m.rate_of_advance_mps),
        "rate_of_advance_dhs_mps": num(m.rate_of_advance_dhs_mps),
        "contacts_per_m": num(m.contacts_per_m),
        "heading_reversals": num(m.heading_reversals),
        "command_disagreement": num(m.command_disagreement),
        "latency_p50_ms": math.nan if lat is None else float(lat.p50_ms),
        "latency_p95_ms": math.nan if lat is None else float(lat.p95_ms),
        "latency_p99_ms": math.nan if lat is None else float(lat.p99_ms),
        "cpu_share": num(m.cpu_share), "time_s": num(m.time_s),
        "distance_m": num(m.distance_m), "progress_m": num(m.progress_m),
        "repetitions": num(m.repetitions), "body_collisions": num(m.body_collisions),
        "tt_early_m": num(m.tt_early_m), "tt_final_m": num(m.tt_final_m),
        "contact_rate_early_hz": num(m.contact_rate_early_hz),
        "dwell_early_frac": num(m.dwell_early_frac),
        "commanded_speed_mps": num(m.commanded_speed_mps),
        "wall_time_s": float(res.wall_time_s),
    }


def run_job(job: TrialJob) -> dict[str, Any]:
    """Run one job (a top-level function: the pool's worker entry). With ``collect_gate``
    the row gains ``gate_solve_ms`` (every solver call's wall time, ms, from
    ``GateResult.solve_s`` of ticks whose gate ran the solver) and ``gate_faults``."""
    cfg = loads_config(job.config_toml, "<compare job>")
    solves: list[float] = []
    faults = [0]

    def on_tick(res: TickResult) -> None:
        g = res.gate
        if g is None or g.status == "off":
            return
        if g.status == "fault":
            faults[0] += 1
            if g.fault is not None and g.fault.kind in ("input", "exception"):
                return  # the solver did not run
        solves.append(g.solve_s * 1e3)

    spec = TrialSpecIn(course=job.course, policy=job.policy, lighting=job.lighting,
                       seed=job.seed, gate=job.gate)
    res = run_trial(spec, cfg, on_tick=on_tick if job.collect_gate else None)
    row = trial_row(res, job.arm)
    if job.collect_gate:
        row["gate_solve_ms"] = solves
        row["gate_faults"] = faults[0]
    return row


def run_jobs(jobs: Sequence[TrialJob], workers: int,
             progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` on ``workers`` processes; rows in job order. ``progress(done, total)``
    after each finished trial. Raises TacplanError naming the job of a failed trial."""
    if workers < 1:
        raise InputError(f"--workers {workers}: must be >= 1")
    total = len(jobs)
    rows: list[dict[str, Any] | None] = [None] * total

    def failed(job: TrialJob, exc: BaseException) -> TacplanError:
        return TacplanError(f"trial {job.policy} seed {job.seed} ({job.course}, "
                            f"{job.lighting}) failed: {type(exc).__name__}: {exc}")

    if workers == 1 or total <= 1:
        for i, job in enumerate(jobs):
            try:
                rows[i] = run_job(job)
            except TacplanError:
                raise
            except Exception as exc:
                raise failed(job, exc) from exc
            if progress is not None:
                progress(i + 1, total)
        return [r for r in rows if r is not None]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, total), mp_context=ctx) as pool:
        futs = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
        for done, fut in enumerate(as_completed(futs), start=1):
            i = futs[fut]
            try:
                rows[i] = fut.result()
            except TacplanError:
                raise
            except Exception as exc:
                raise failed(jobs[i], exc) from exc
            log.info("trial %d/%d done: %s seed %d", done, total, jobs[i].policy,
                     jobs[i].seed)
            if progress is not None:
                progress(done, total)
    return [r for r in rows if r is not None]


# ----------------------------------------------------------------------------- compare


@dataclass(frozen=True, slots=True)
class CompareSpec:
    """Arms ``a`` and ``b`` (algorithm names), lighting, course, ``trials`` seeds
    ``0 … trials−1`` and the pool size."""

    a: str
    b: str
    lighting: str = "indoor"
    course: str = "figure8"
    trials: int = 20
    workers: int = 2

    def check(self) -> None:
        """Raise InputError naming the bad value (before any trial runs)."""
        for flag, name in (("--a", self.a), ("--b", self.b)):
            if name not in ALGORITHMS:
                raise InputError(f"{flag} {name!r}: must be one of {', '.join(ALGORITHMS)}")
        if self.lighting not in LIGHTING:
            raise InputError(f"--lighting {self.lighting!r}: must be one of "
                             f"{', '.join(LIGHTING)}")
        load_course(self.course)
        if self.trials < 2:
            raise InputError(f"--trials {self.trials}: must be >= 2 (paired statistics)")
        if self.workers < 1:
            raise InputError(f"--workers {self.workers}: must be >= 1")

    @property
    def seeds(self) -> list[int]:
        """The shared seeds ``0 … trials−1``."""
        return list(range(self.trials))


@dataclass(frozen=True, slots=True)
class MetricComparison:
    """One metric: each arm's mean and CI, and the paired difference A − B."""

    key: str
    label: str
    unit: str
    a: MeanCI
    b: MeanCI
    diff: PairedDiff


@dataclass(frozen=True, slots=True)
class Comparison:
    """Both arms' rows (seed order), the per-metric comparison, success and TOST."""

    spec: CompareSpec
    rows_a: tuple[dict[str, Any], ...]
    rows_b: tuple[dict[str, Any], ...]
    metrics: tuple[MetricComparison, ...]
    success_a: Proportion
    success_b: Proportion
    mcnemar: McNemar
    tost: Tost | None
    tost_error: str | None
    config_digest: str

    def column(self, arm: str, key: str) -> np.ndarray:
        """One metric of one arm (``"a"`` or ``"b"``) over the seeds."""
        rows = self.rows_a if arm == "a" else self.rows_b
        return np.array([r[key] for r in rows], dtype=np.float64)

    def to_json_dict(self) -> dict[str, Any]:
        """One JSON-ready object: spec, both arms (trials and summaries), the tests."""
        def arm(name: str, rows: tuple[dict[str, Any], ...], succ: Proportion) -> dict:
            return {"policy": getattr(self.spec, name), "trials": list(rows),
                    "summary": {m.key: asdict(getattr(m, name)) for m in self.metrics},
                    "success": asdict(succ)}

        return json_ready({
            "spec": {**asdict(self.spec), "seeds": self.spec.seeds,
                     "config_digest": self.config_digest, "tacplan_version": __version__,
                     "git_revision": git_revision()},
            "arms": {"a": arm("a", self.rows_a, self.success_a),
                     "b": arm("b", self.rows_b, self.success_b)},
            "tests": {
                "paired_difference": {m.key: asdict(m.diff) for m in self.metrics},
                "success_mcnemar_exact": asdict(self.mcnemar),
                "tost_rate_of_advance": None if self.tost is None else asdict(self.tost),
                "tost_error": self.tost_error,
            },
        })


def _on_both_finished(rows_a: Sequence[dict[str, Any]], rows_b: Sequence[dict[str, Any]],
                      sa: Sequence[bool], sb: Sequence[bool], key: str, label: str
                      ) -> MetricComparison:
    """``key`` over only the seeds on which both arms finish (``<key>_both_finished``): a
    trial that ends early (a collision after 9 s) has had no time to reverse, so the
    all-trials row rewards the arm that crashes. Both means are over the same seeds."""
    both = np.array(sa, dtype=bool) & np.array(sb, dtype=bool)
    xa = np.where(both, np.array([r[key] for r in rows_a], dtype=np.float64), np.nan)
    xb = np.where(both, np.array([r[key] for r in rows_b], dtype=np.float64), np.nan)
    return MetricComparison(f"{key}_both_finished", label, "", mean_ci(xa), mean_ci(xb),
                            paired_difference(xa, xb))


def summarise(spec: CompareSpec, rows_a: Sequence[dict[str, Any]],
              rows_b: Sequence[dict[str, Any]], config_digest: str = "") -> Comparison:
    """The statistics of two arms' rows, paired by position (the same seeds)."""
    if len(rows_a) != len(rows_b) or not rows_a:
        raise ValueError(f"arms differ in trials: {len(rows_a)} and {len(rows_b)}")
    mets = []
    for key, label, unit in METRICS:
        xa = np.array([r[key] for r in rows_a], dtype=np.float64)
        xb = np.array([r[key] for r in rows_b], dtype=np.float64)
        mets.append(MetricComparison(key, label, unit, mean_ci(xa), mean_ci(xb),
                                     paired_difference(xa, xb)))
    sa = [bool(r["success"]) for r in rows_a]
    sb = [bool(r["success"]) for r in rows_b]
    mets.insert([m.key for m in mets].index("heading_reversals") + 1,
                _on_both_finished(rows_a, rows_b, sa, sb, "heading_reversals",
                                  "heading reversals, seeds both finish"))
    tost = err = None
    try:
        tost = tost_paired([r["rate_of_advance_mps"] for r in rows_a],
                           [r["rate_of_advance_mps"] for r in rows_b],
                           TOST_BOUNDS[spec.lighting])
    except ValueError as exc:
        err = str(exc)
        log.warning("no TOST: %s", err)
    return Comparison(spec, tuple(rows_a), tuple(rows_b), tuple(mets),
                      wilson_interval(sum(sa), len(sa)), wilson_interval(sum(sb), len(sb)),
                      mcnemar_exact(sa, sb), tost, err, config_digest)


def run_compare(spec: CompareSpec, config: Config,
                progress: Callable[[int, int], None] | None = None) -> Comparison:
    """Check ``spec``, run both arms over its seeds (A and B interleaved per seed) and
    summarise. Raises InputError for a bad spec before any trial runs."""
    spec.check()
    toml = config.to_toml()
    jobs = [TrialJob(pol, spec.course, spec.lighting, s, toml, arm=arm)
            for s in spec.seeds for arm, pol in (("a", spec.a), ("b", spec.b))]
    rows = run_jobs(jobs, spec.workers, progress)
    return summarise(spec, [r for r in rows if r["arm"] == "a"],
                     [r for r in rows if r["arm"] == "b"], config.digest())


def default_out_dir(spec: CompareSpec) -> Path:
    """``out/compare/<a>-vs-<b>-<lighting>``."""
    return Path("out") / "compare" / f"{spec.a}-vs-{spec.b}-{spec.lighting}"


def rows_csv(rows: Sequence[dict[str, Any]], keys: Sequence[str] = ROW_KEYS) -> str:
    """Rows as CSV text (header ``keys``; NaN as an empty cell)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if isinstance(r[k], float) and not math.isfinite(r[k]) else r[k]
                    for k in keys])
    return buf.getvalue()


def write_results(cmp: Comparison, out: Path, config: Config,
                  extra: dict[str, str] | None = None) -> dict[str, str]:
    """Write ``rows.csv``, ``summary.json`` (:meth:`Comparison.to_json_dict` plus ``files``)
    and ``config.toml`` under ``out``, each atomically; returns the files written."""
    out = Path(out)
    files = {"rows": str(out / "rows.csv"), "summary": str(out / "summary.json"),
             "config": str(out / "config.toml"), **(extra or {})}
    write_text(out / "rows.csv", rows_csv([*cmp.rows_a, *cmp.rows_b]))
    write_text(out / "config.toml", config.to_toml())
    doc = cmp.to_json_dict()
    doc["files"] = files
    write_text(out / "summary.json", json.dumps(doc, indent=2))
    return files
