"""``tacplan tune-mpc``: sweep the MPC speed gate's horizon N and step dt, find the Pareto
front of rate of advance against contacts per metre, and pick a setting.

For each grid point ``(N, dt)`` (``[mpc] horizon_steps``, ``dt_s``) the policy runs with the
MPC gate on seeds ``0 … trials−1`` and the point is scored by (over its trials):

- ``rate_of_advance_mps`` — the mean of :attr:`TrialMetrics.rate_of_advance_mps`;
- ``contacts_per_m`` — the mean of :attr:`TrialMetrics.contacts_per_m`;
- ``success_rate`` — successes / trials;
- ``solve_p50_ms``/``solve_p99_ms`` — quantiles (linear interpolation) of the gate solver's
  wall time ``GateResult.solve_s`` pooled over every tick of every trial on which the solver
  ran; ``gate_faults`` the ticks the gate failed closed.

**Pareto front** (:func:`pareto_front`): point *i* is dominated when some *j* has
``roa_j ≥ roa_i`` and ``cpm_j ≤ cpm_i`` with at least one inequality strict; the front is the
non-dominated points (equal points are both on it). Points with a non-finite score are never
on the front.

**Best setting** (:func:`best_setting`): among the front points with
``success_rate ≥ max_all(success_rate) − 0.10`` (ten percentage points below the best
success rate of the whole grid), the highest rate of advance; ties by fewer contacts per
metre, then the smaller N, then the larger dt. If no front point passes the success filter,
the same choice among all points that pass it.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tacplan import __version__
from tacplan.atomic import write_text
from tacplan.config import Config
from tacplan.errors import InputError, TacplanError
from tacplan.experiments.compare import TrialJob, json_ready, rows_csv, run_jobs
from tacplan.experiments.trial import LIGHTING
from tacplan.local.mpc_gate import make_gate
from tacplan.logs import git_revision
from tacplan.sim.course import load_course
from tacplan.stack import algorithm

log = logging.getLogger(__name__)

HORIZON_RANGE = (3, 200)
SUCCESS_SLACK = 0.10


def parse_horizons(text: str) -> tuple[int, ...]:
    """``"5,10,20"`` → ``(5, 10, 20)``; InputError naming a value that is not an integer in
    ``[3, 200]`` (duplicates are dropped, order kept)."""
    out: list[int] = []
    for tok in _tokens(text, "--horizons"):
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"--horizons {tok!r}: not a number") from None
        if not math.isfinite(v) or v != int(v):
            raise InputError(f"--horizons {tok!r}: must be an integer")
        lo, hi = HORIZON_RANGE
        if not lo <= int(v) <= hi:
            raise InputError(f"--horizons {tok!r}: must be in [{lo}, {hi}]")
        if int(v) not in out:
            out.append(int(v))
    return tuple(out)


def parse_dts(text: str) -> tuple[float, ...]:
    """``"0.05,0.1"`` → ``(0.05, 0.1)`` (s); InputError naming a value that is not a finite
    number > 0 (duplicates dropped, order kept)."""
    out: list[float] = []
    for tok in _tokens(text, "--dts"):
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"--dts {tok!r}: not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"--dts {tok!r}: must be a finite number > 0")
        if v not in out:
            out.append(v)
    return tuple(out)


def _tokens(text: str, name: str) -> list[str]:
    toks = [t.strip() for t in str(text).split(",")]
    if not toks or any(t == "" for t in toks):
        raise InputError(f"{name} {text!r}: a comma-separated list of numbers, no empty "
                         f"items")
    return toks


@dataclass(frozen=True, slots=True)
class TuneSpec:
    """The grid (horizons N, steps dt in s), the policy (always run with the MPC gate),
    lighting, course, trials per point (seeds ``0 … trials−1``) and pool size."""

    horizons: tuple[int, ...]
    dts: tuple[float, ...]
    policy: str = "layered-dstar"
    lighting: str = "dark"
    course: str = "figure8"
    trials: int = 5
    workers: int = 2

    def check(self, config: Config) -> None:
        """Raise InputError / ConfigError naming the bad value before any trial runs; every
        grid point's gate is built once here (e.g. ``risk_slack_weight ≥ 2N``)."""
        algorithm(self.policy, "mpc")
        if self.lighting not in LIGHTING:
            raise InputError(f"--lighting {self.lighting!r}: must be one of "
                             f"{', '.join(LIGHTING)}")
        load_course(self.course)
        if self.trials < 1:
            raise InputError(f"--trials {self.trials}: must be >= 1")
        if self.workers < 1:
            raise InputError(f"--workers {self.workers}: must be >= 1")
        if not self.horizons or not self.dts:
            raise InputError("--horizons and --dts need at least one value each")
        lo, hi = HORIZON_RANGE
        for n in self.horizons:
            if not lo <= n <= hi:
                raise InputError(f"--horizons {n}: must be in [{lo}, {hi}]")
        for dt in self.dts:
            if not (math.isfinite(dt) and dt > 0):
                raise InputError(f"--dts {dt}: must be a finite number > 0")
        for n, dt in self.grid:
            try:
                make_gate("mpc", setting_config(config, n, dt))
            except TacplanError as exc:
                raise InputError(f"(N, dt) = ({n}, {dt:g}): {exc}") from None

    @property
    def grid(self) -> list[tuple[int, float]]:
        """The grid points ``(N, dt)``, horizons outer."""
        return [(n, dt) for n in self.horizons for dt in self.dts]


def setting_config(config: Config, horizon_steps: int, dt_s: float) -> Config:
    """``config`` with ``[mpc] horizon_steps`` and ``dt_s`` replaced (validated)."""
    return config.replace("mpc", horizon_steps=int(horizon_steps), dt_s=float(dt_s))


@dataclass(frozen=True, slots=True)
class SettingResult:
    """One grid point's scores (module docstring); ``on_front`` set by :func:`run_tune`."""

    horizon_steps: int
    dt_s: float
    trials: int
    rate_of_advance_mps: float
    contacts_per_m: float
    success_rate: float
    solve_p50_ms: float
    solve_p99_ms: float
    solves: int
    gate_faults: int
    on_front: bool = False

    @property
    def label(self) -> str:
        """``"(N, dt)"`` for tables and plots."""
        return f"({self.horizon_steps}, {self.dt_s:g})"


def score_setting(n: int, dt: float, rows: Sequence[dict[str, Any]]) -> SettingResult:
    """One grid point's scores from its trial rows (with ``gate_solve_ms``)."""
    if not rows:
        raise ValueError(f"({n}, {dt}): no trials")

    def mean(key: str) -> float:
        v = np.array([r[key] for r in rows], dtype=np.float64)
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else math.nan

    solves = np.concatenate([np.asarray(r.get("gate_solve_ms", ()), dtype=np.float64)
                             for r in rows])
    p50, p99 = (np.percentile(solves, [50, 99]) if solves.size else (math.nan, math.nan))
    return SettingResult(n, dt, len(rows), mean("rate_of_advance_mps"), mean("contacts_per_m"),
                         sum(bool(r["success"]) for r in rows) / len(rows), float(p50),
                         float(p99), int(solves.size),
                         int(sum(int(r.get("gate_faults", 0)) for r in rows)))


def pareto_front(rate_of_advance: Sequence[float] | np.ndarray,
                 contacts_per_m: Sequence[float] | np.ndarray) -> np.ndarray:
    """Boolean mask of the non-dominated points, maximising rate of advance and minimising
    contacts per metre (module docstring). O(n log n): sort by rate descending (contacts
    ascending within a rate), sweep keeping the lowest contacts seen at strictly higher rates.
    Raises ValueError when the sequences differ in length."""
    r = np.asarray(rate_of_advance, dtype=np.float64).ravel()
    c = np.asarray(contacts_per_m, dtype=np.float64).ravel()
    if r.shape != c.shape:
        raise ValueError(f"pareto_front: {r.size} rates but {c.size} contact rates")
    front = np.zeros(r.size, dtype=bool)
    ok = np.flatnonzero(np.isfinite(r) & np.isfinite(c))
    if ok.size == 0:
        return front
    order = ok[np.lexsort((c[ok], -r[ok]))]
    best_higher = math.inf  # lowest contacts among points with strictly higher rate
    i = 0
    while i < order.size:
        j = i
        while j < order.size and r[order[j]] == r[order[i]]:
            j += 1
        group = order[i:j]  # one rate, contacts ascending
        cmin = c[group[0]]
        for k in group:  # within a rate only the lowest contacts survive (ties all do)
            front[k] = c[k] == cmin and c[k] < best_higher
        best_higher = min(best_higher, cmin)
        i = j
    return front


def best_setting(results: Sequence[SettingResult]) -> SettingResult:
    """The chosen setting by the rule in the module docstring. Raises ValueError when no
    point has a finite rate of advance."""
    scored = [s for s in results if math.isfinite(s.rate_of_advance_mps)]
    if not scored:
        raise ValueError("no grid point has a finite rate of advance")
    floor = max(s.success_rate for s in scored) - SUCCESS_SLACK - 1e-12
    ok = [s for s in scored if s.success_rate >= floor]
    pool = [s for s in ok if s.on_front] or ok

    def key(s: SettingResult) -> tuple[float, float, int, float]:
        cpm = s.contacts_per_m if math.isfinite(s.contacts_per_m) else math.inf
        return (-s.rate_of_advance_mps, cpm, s.horizon_steps, -s.dt_s)

    return min(pool, key=key)


def snippet(best: SettingResult) -> str:
    """The ``[mpc]`` config snippet of a setting (loadable with ``--config``)."""
    return (f"# tacplan tune-mpc: best (N, dt) = {best.label}, rate of advance "
            f"{best.rate_of_advance_mps:.4f} m/s, {best.contacts_per_m:.3f} contacts/m, "
            f"success {best.success_rate:.0%}\n"
            f"[mpc]\nhorizon_steps = {best.horizon_steps}\ndt_s = {best.dt_s!r}\n")


@dataclass(frozen=True, slots=True)
class TuneResult:
    """The sweep: per-point results (grid order, front marked), the chosen setting, and every
    trial row (with ``horizon_steps``/``dt_s``; solve-time lists removed)."""

    spec: TuneSpec
    settings: tuple[SettingResult, ...]
    best: SettingResult
    rows: tuple[dict[str, Any], ...]
    config_digest: str

    def to_json_dict(self) -> dict[str, Any]:
        """One JSON-ready object."""
        return json_ready({
            "spec": {**asdict(self.spec), "config_digest": self.config_digest,
                     "tacplan_version": __version__, "git_revision": git_revision(),
                     "best_rule": f"on the Pareto front, success rate >= best - "
                                  f"{SUCCESS_SLACK:.0%}, highest rate of advance"},
            "settings": [asdict(s) for s in self.settings],
            "best": asdict(self.best),
            "trials": list(self.rows),
        })


def run_tune(spec: TuneSpec, config: Config,
             progress: Callable[[int, int], None] | None = None) -> TuneResult:
    """Check ``spec``, run the grid and score it. Raises InputError/ConfigError before any
    trial for a bad spec."""
    spec.check(config)
    jobs = [TrialJob(spec.policy, spec.course, spec.lighting, s,
                     setting_config(config, n, dt).to_toml(), gate="mpc",
                     arm=f"{n},{dt!r}", collect_gate=True)
            for n, dt in spec.grid for s in range(spec.trials)]
    rows = run_jobs(jobs, spec.workers, progress)
    settings: list[SettingResult] = []
    kept: list[dict[str, Any]] = []
    for n, dt in spec.grid:
        arm = f"{n},{dt!r}"
        mine = [r for r in rows if r["arm"] == arm]
        settings.append(score_setting(n, dt, mine))
        for r in mine:
            kept.append({**{k: v for k, v in r.items() if k != "gate_solve_ms"},
                         "horizon_steps": n, "dt_s": dt,
                         "gate_solves": len(r.get("gate_solve_ms", ()))})
    mask = pareto_front([s.rate_of_advance_mps for s in settings],
                        [s.contacts_per_m for s in settings])
    settings = [SettingResult(**{**asdict(s), "on_front": bool(f)})
                for s, f in zip(settings, mask, strict=True)]
    return TuneResult(spec, tuple(settings), best_setting(settings), tuple(kept),
                      config.digest())


def default_out_dir(spec: TuneSpec) -> Path:
    """``out/tune-mpc/<policy>-<lighting>``."""
    return Path("out") / "tune-mpc" / f"{spec.policy}-{spec.lighting}"


SETTING_KEYS = ("horizon_steps", "dt_s", "trials", "rate_of_advance_mps", "contacts_per_m",
                "success_rate", "solve_p50_ms", "solve_p99_ms", "solves", "gate_faults",
                "on_front")


def write_results(res: TuneResult, out: Path, config: Config,
                  extra: dict[str, str] | None = None) -> dict[str, str]:
    """Write ``best-mpc.toml``, ``settings.csv``, ``rows.csv``, ``summary.json`` and
    ``config.toml`` under ``out`` atomically; returns the files written."""
    out = Path(out)
    files = {"best": str(out / "best-mpc.toml"), "settings": str(out / "settings.csv"),
             "rows": str(out / "rows.csv"), "summary": str(out / "summary.json"),
             "config": str(out / "config.toml"), **(extra or {})}
    write_text(out / "best-mpc.toml", snippet(res.best))
    write_text(out / "settings.csv", rows_csv([asdict(s) for s in res.settings],
                                              SETTING_KEYS))
    if res.rows:
        keys = list(res.rows[0])
        write_text(out / "rows.csv", rows_csv(res.rows, keys))
    write_text(out / "config.toml", config.to_toml())
    doc = res.to_json_dict()
    doc["files"] = files
    write_text(out / "summary.json", json.dumps(doc, indent=2))
    return files
