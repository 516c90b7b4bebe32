"""The campaign's statistics (Mazurick & Ferworn §4.4–5), on statsmodels and scipy.

Input: campaign rows (``rows.csv`` of :mod:`tacplan.experiments.campaign`), one per trial,
with ``algorithm``, ``lighting``, ``course``, ``replicate``, ``status`` and the metric
columns. Only ``status == "ok"`` rows with a finite outcome enter a test. α = 0.05.

- **Two-way repeated-measures ANOVA** Algorithm × Lighting (:func:`rm_anova`) on rate of
  advance; the *subject* is the replicate (``course/replicate``: replicate ``r`` of every cell
  shares the simulator seed). Balanced data (every subject in every cell, once) →
  ``statsmodels.stats.anova.AnovaRM``; partial
  ``η²_p = F·df₁ / (F·df₁ + df₂)`` (exactly ``SS_effect / (SS_effect + SS_error)`` of the
  effect's own error stratum); with the Greenhouse–Geisser correction by hand
  (:func:`gg_epsilon`: ``ε = (tr S)² / (df₁ · tr S²)``, ``S`` the covariance over subjects of
  the effect's orthonormal contrasts; ``p_gg`` from ``F(ε·df₁, ε·df₂)``). Unbalanced → a
  linear mixed model ``y ~ C(algorithm, Sum) * C(lighting, Sum) + (1 | subject)``
  (``MixedLM``, REML) with a Wald test per term: ``W = b_Tᵀ V_T⁻¹ b_T``, ``df₁ = |T|``,
  ``p = 1 − F_{χ²,df₁}(W)``, ``F = W/df₁``; ``η²_p`` from the same identity with
  ``df₂ = n − p`` (approximate).
- **TOST equivalence of independent samples** (:func:`tost_ind`, Welch,
  ``statsmodels.stats.weightstats.ttost_ind(usevar="unequal")``): ``a − b`` against
  ``(−δ, +δ)``; ``δ`` relative to ``mean(b)`` or absolute; the ``1 − 2α`` Welch interval
  ``d̄ ± t_{1−α, ν} · √(s_a²/n_a + s_b²/n_b)``, ``ν`` Welch–Satterthwaite; equivalent when
  ``p = max(p_low, p_upp) < α``. The paper's tests (:func:`paper_tost`): M3 ↔ CB-V per tier on
  rate of advance (±5 % Indoor, ±8 % Outdoor and Dark of the CB-V mean), CPU share
  (±2 percentage points, absolute ±0.02), wall time (±5 % of the CB-V mean).
- **Success** per cell with Wilson intervals (:func:`success_table`, reusing
  :func:`tacplan.experiments.compare.wilson_interval`).
- **Pairwise contrasts** (:func:`pairwise_contrasts`): every pair of algorithms within each
  tier, Welch t-test (``scipy.stats.ttest_ind(equal_var=False)``), p-values adjusted by Holm
  within the family of a tier (``statsmodels.stats.multitest.multipletests(method="holm")``):
  sorted ``p₍ᵢ₎`` → ``min(1, max_{j ≤ i} (m − j + 1)·p₍ⱼ₎)``.
- **Predictive validity of Tactile Traversability** (:func:`predictive_validity`): per tier
  and overall, ROC AUC of the early TT and of two baselines (early contact rate, early dwell
  fraction; negated so that larger = more traversable) against success
  (``AUC = U / (n₁ n₀)``, U of Mann–Whitney), and R² of traversal time on each predictor
  over the successful trials.
"""

from __future__ import annotations

import itertools
import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from tacplan.errors import InputError
from tacplan.experiments.compare import ALPHA, TOST_BOUNDS, json_ready, wilson_interval

log = logging.getLogger(__name__)

#: CPU-overhead TOST bound: ±2 percentage points of CPU share (absolute).
CPU_BOUND_PP = 0.02
#: Wall-time TOST bound: ±5 % of the reference mean.
WALL_BOUND_REL = 0.05
NEEDED = ("algorithm", "lighting", "course", "replicate", "status")


def load_rows(path: str | Path) -> pd.DataFrame:
    """A campaign's ``rows.csv`` (or ``.parquet``) as a DataFrame. Raises InputError when
    the file is unreadable or lacks a needed column."""
    path = Path(path)
    try:
        df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(
            path, dtype={"error": str, "faults": str, "log": str, "end": str})
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read results: {exc}") from None
    missing = [c for c in NEEDED if c not in df.columns]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}")
    return df


def ok_rows(df: pd.DataFrame, metric: str | None = None) -> pd.DataFrame:
    """The rows with ``status == "ok"`` (and a finite ``metric``, when given)."""
    out = df[df["status"] == "ok"]
    if metric is not None:
        if metric not in out.columns:
            raise InputError(f"results lack the column {metric!r}")
        out = out[np.isfinite(pd.to_numeric(out[metric], errors="coerce"))]
    return out


# ----------------------------------------------------------------------------- ANOVA


@dataclass(frozen=True, slots=True)
class AnovaTerm:
    """One effect: F (Wald F for the mixed model), its degrees of freedom, p and partial η²;
    for AnovaRM also the Greenhouse–Geisser ``ε`` and the corrected ``p_gg`` (NaN else)."""

    effect: str
    f: float
    df_num: float
    df_den: float
    p: float
    partial_eta_sq: float
    gg_epsilon: float = math.nan
    p_gg: float = math.nan


@dataclass(frozen=True, slots=True)
class Anova:
    """A repeated-measures analysis: ``method`` ``"AnovaRM"`` or ``"MixedLM"``, the
    outcome, factors, subjects and observations used, one term per effect."""

    method: str
    depvar: str
    factors: tuple[str, ...]
    subjects: int
    n: int
    terms: tuple[AnovaTerm, ...]
    note: str = ""


def partial_eta_sq(f: float, df_num: float, df_den: float) -> float:
    """``F·df₁ / (F·df₁ + df₂)`` (NaN when undefined)."""
    num = f * df_num
    den = num + df_den
    return float(num / den) if den > 0 and math.isfinite(num) else math.nan


def _design_frame(df: pd.DataFrame, depvar: str, factors: Sequence[str]) -> pd.DataFrame:
    d = ok_rows(df, depvar).copy()
    d["subject"] = d["course"].astype(str) + "/" + d["replicate"].astype(str)
    d[depvar] = pd.to_numeric(d[depvar])
    return d[["subject", *factors, depvar]]


def is_balanced(d: pd.DataFrame, factors: Sequence[str]) -> bool:
    """Every subject has exactly one observation in every combination of ``factors``."""
    cells = d.groupby(list(factors)).ngroups
    per = d.groupby(["subject", *factors]).size()
    subj = d["subject"].nunique()
    return bool((per == 1).all() and len(per) == subj * cells)


def complete_subjects(d: pd.DataFrame, factors: Sequence[str]) -> pd.DataFrame:
    """The rows of the subjects observed exactly once in every cell of ``factors``."""
    cells = d.groupby(list(factors)).ngroups
    per = d.groupby(["subject", *factors]).size()
    ok = per[per == 1].groupby(level="subject").size()
    keep = set(ok[ok == cells].index)
    return d[d["subject"].isin(keep)]


def rm_anova(df: pd.DataFrame, depvar: str = "rate_of_advance_mps",
             factors: Sequence[str] = ("algorithm", "lighting"),
             method: str = "auto", complete_only: bool = False) -> Anova:
    """Repeated-measures ANOVA of ``depvar`` over ``factors`` (module docstring).
    ``method``: ``"auto"`` (AnovaRM when balanced, else MixedLM), ``"anovarm"`` or
    ``"mixedlm"``. ``complete_only``: keep only the subjects seen once in every cell (the
    balanced core of an unbalanced design, e.g. replicates 0–29 of ``paper``). Factors with
    one level are dropped. Raises ValueError with fewer than two subjects or no factor with
    two levels, or ``"anovarm"`` on unbalanced data."""
    d = _design_frame(df, depvar, factors)
    if complete_only:
        d = complete_subjects(d, [f for f in factors if d[f].nunique() >= 2])
    facs = tuple(f for f in factors if d[f].nunique() >= 2)
    if not facs:
        raise ValueError(f"rm_anova: no factor of {list(factors)} has two levels")
    if d["subject"].nunique() < 2:
        raise ValueError("rm_anova: needs >= 2 subjects (replicates)")
    balanced = is_balanced(d, facs)
    if method == "auto":
        method = "anovarm" if balanced else "mixedlm"
    if method == "anovarm":
        if not balanced:
            raise ValueError("rm_anova: AnovaRM needs balanced data (every replicate in "
                             "every cell); use the mixed model")
        return _anovarm(d, depvar, facs)
    if method == "mixedlm":
        return _mixedlm(d, depvar, facs)
    raise ValueError(f"rm_anova: method {method!r}: must be auto, anovarm or mixedlm")


def helmert(k: int) -> np.ndarray:
    """``(k−1) × k`` orthonormal contrasts (rows orthonormal and orthogonal to the ones)."""
    h = np.zeros((k - 1, k))
    for i in range(1, k):
        h[i - 1, :i] = 1.0
        h[i - 1, i] = -float(i)
        h[i - 1] /= math.sqrt(i * (i + 1))
    return h


def gg_epsilon(y: np.ndarray, contrasts: np.ndarray) -> float:
    """Greenhouse–Geisser ``ε = (tr S)² / (m · tr S²)`` with ``S`` the sample covariance of
    ``y @ contrastsᵀ`` (``y``: subjects × cells; ``contrasts``: m × cells, orthonormal rows).
    1 for a one-contrast effect; in ``[1/m, 1]``."""
    z = y @ contrasts.T
    m = contrasts.shape[0]
    if m == 1:
        return 1.0
    cov = np.cov(z, rowvar=False, ddof=1)
    tr2 = float(np.trace(cov @ cov))
    return float(np.trace(cov) ** 2 / (m * tr2)) if tr2 > 0 else 1.0


def _term_contrasts(levels: list[int], term: list[int]) -> np.ndarray:
    """The orthonormal contrasts of a term (factor indices) over the factorial cells."""
    out = np.ones((1, 1))
    for f, k in enumerate(levels):
        c = helmert(k) if f in term else np.ones((1, k)) / math.sqrt(k)
        out = np.kron(out, c)
    return out


def _anovarm(d: pd.DataFrame, depvar: str, facs: tuple[str, ...]) -> Anova:
    from statsmodels.stats.anova import AnovaRM

    tab = AnovaRM(d, depvar, "subject", within=list(facs)).fit().anova_table
    wide = d.pivot_table(index="subject", columns=list(facs), values=depvar).sort_index(
        axis=1)
    y = wide.to_numpy(dtype=np.float64)
    levels = [d[f].nunique() for f in facs]
    terms = []
    for name, r in tab.iterrows():
        f, d1, d2 = float(r["F Value"]), float(r["Num DF"]), float(r["Den DF"])
        idx = [facs.index(x) for x in str(name).split(":")]
        eps = gg_epsilon(y, _term_contrasts(levels, idx))
        p_gg = float(sps.f.sf(f, eps * d1, eps * d2)) if math.isfinite(f) else math.nan
        terms.append(AnovaTerm(str(name), f, d1, d2, float(r["Pr > F"]),
                               partial_eta_sq(f, d1, d2), eps, p_gg))
    return Anova("AnovaRM", depvar, facs, int(d["subject"].nunique()), len(d), tuple(terms),
                 "p uncorrected; p_gg Greenhouse–Geisser corrected")


def _mixedlm(d: pd.DataFrame, depvar: str, facs: tuple[str, ...]) -> Anova:
    import statsmodels.formula.api as smf
    from statsmodels.tools.sm_exceptions import ConvergenceWarning

    rhs = " * ".join(f"C({f}, Sum)" for f in facs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        res = smf.mixedlm(f"{depvar} ~ {rhs}", d, groups=d["subject"]).fit(reml=True)
    notes = sorted({str(w.message) for w in caught
                    if issubclass(w.category, ConvergenceWarning)})
    names = list(res.fe_params.index)
    cov = np.asarray(res.cov_params().loc[names, names], dtype=np.float64)
    b = np.asarray(res.fe_params, dtype=np.float64)
    df_den = float(len(d) - len(names))
    groups: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        if n == "Intercept":
            continue
        term = ":".join(part.split("[")[0].removeprefix("C(").split(",")[0]
                        for part in n.split(":"))
        groups.setdefault(term, []).append(i)
    terms = []
    for term, idx in groups.items():
        bt = b[idx]
        vt = cov[np.ix_(idx, idx)]
        w = float(bt @ np.linalg.solve(vt, bt))
        k = len(idx)
        f = w / k
        terms.append(AnovaTerm(term, f, float(k), df_den, float(sps.chi2.sf(w, k)),
                               partial_eta_sq(f, k, df_den)))
    return Anova("MixedLM", depvar, facs, int(d["subject"].nunique()), len(d), tuple(terms),
                 "; ".join(["Wald chi2 tests, Sum coding, REML", *notes]))


# ----------------------------------------------------------------------------- TOST


@dataclass(frozen=True, slots=True)
class TostInd:
    """TOST of ``a − b`` (independent samples, Welch) against ``(low, upp)``.

    ``bound`` δ as given (``relative``: a fraction of ``ref_mean`` = mean(b)); ``diff`` d̄
    with its ``1 − 2α`` interval; one-sided p-values and ``p`` their maximum."""

    label: str
    bound: float
    relative: bool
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
    n_a: int
    n_b: int


def _finite(x: Sequence[float] | np.ndarray) -> np.ndarray:
    v = np.asarray(x, dtype=np.float64).ravel()
    return v[np.isfinite(v)]


def welch_ci(a: np.ndarray, b: np.ndarray, level: float) -> tuple[float, float, float]:
    """``(d̄, lo, hi)``: the Welch interval of ``mean(a) − mean(b)`` at ``level``."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    d = float(a.mean() - b.mean())
    if se == 0.0:
        return d, d, d
    nu = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    half = float(sps.t.ppf((1 + level) / 2, nu)) * se
    return d, d - half, d + half


def tost_ind(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, bound: float,
             relative: bool = True, alpha: float = ALPHA, label: str = "") -> TostInd:
    """Welch TOST of ``a − b`` within ``±bound`` (``× mean(b)`` when ``relative``).
    Non-finite values are dropped. Raises ValueError with fewer than two values in either
    sample, ``bound ≤ 0``, or a non-positive ``mean(b)`` for a relative bound."""
    from statsmodels.stats.weightstats import ttost_ind

    a, b = _finite(a), _finite(b)
    if a.size < 2 or b.size < 2:
        raise ValueError(f"TOST {label}: needs >= 2 values per arm, got {a.size} and {b.size}")
    if not bound > 0:
        raise ValueError(f"TOST {label}: bound {bound!r} must be > 0")
    ref = float(b.mean())
    if relative and not ref > 0:
        raise ValueError(f"TOST {label}: reference mean {ref!r} must be > 0 for a relative "
                         f"bound")
    delta = bound * ref if relative else bound
    low, upp = -delta, delta
    d, lo, hi = welch_ci(a, b, 1 - 2 * alpha)
    if a.var(ddof=1) + b.var(ddof=1) == 0.0:  # no spread: the tests are degenerate
        p_low = 0.0 if d > low else 1.0
        p_upp = 0.0 if d < upp else 1.0
    else:
        _, (_, p_low, _), (_, p_upp, _) = ttost_ind(a, b, low, upp, usevar="unequal")
        p_low, p_upp = float(p_low), float(p_upp)
    p = max(p_low, p_upp)
    return TostInd(label, bound, relative, ref, low, upp, d, lo, hi, p_low, p_upp, p,
                   bool(p < alpha), alpha, int(a.size), int(b.size))


def paper_tost(df: pd.DataFrame, a: str = "m3", b: str = "cbv",
               alpha: float = ALPHA) -> dict[str, Any]:
    """The paper's pre-registered TOSTs of ``a`` against the reference ``b``: rate of
    advance per tier (bounds of :data:`compare.TOST_BOUNDS`), CPU share (±2 pp) and wall time
    (±5 %) per tier and over all tiers. Returns ``{"tests": [...], "errors": [...]}``; a test
    that cannot run (too few trials) is an error entry, not an exception."""
    d = ok_rows(df)
    tiers = [t for t in ("indoor", "outdoor", "dark") if t in set(d["lighting"])]
    plan: list[tuple[str, str, list[str], float, bool]] = []
    for t in tiers:
        plan.append((f"rate_of_advance {t}", "rate_of_advance_mps", [t], TOST_BOUNDS[t], True))
    for t in [*tiers, "all"]:
        sel = tiers if t == "all" else [t]
        plan.append((f"cpu_share {t}", "cpu_share", sel, CPU_BOUND_PP, False))
        plan.append((f"wall_time {t}", "wall_time_s", sel, WALL_BOUND_REL, True))
    tests, errors = [], []
    for label, col, sel, bound, rel in plan:
        if col not in d.columns:
            errors.append({"label": label, "error": f"no column {col!r}"})
            continue
        part = d[d["lighting"].isin(sel)]
        xa = pd.to_numeric(part.loc[part["algorithm"] == a, col], errors="coerce")
        xb = pd.to_numeric(part.loc[part["algorithm"] == b, col], errors="coerce")
        try:
            tests.append(asdict(tost_ind(xa, xb, bound, rel, alpha, f"{a} vs {b} {label}")))
        except ValueError as exc:
            errors.append({"label": label, "error": str(exc)})
    return {"a": a, "b": b, "tests": tests, "errors": errors}


# ----------------------------------------------------------------------------- success


def success_table(df: pd.DataFrame, by: Sequence[str] = ("algorithm", "lighting"),
                  level: float = 1 - ALPHA) -> list[dict[str, Any]]:
    """Success ``k/n`` with its Wilson interval per group of ``by`` (``status == "ok"``
    rows; a failed trial is excluded here and counted as ``failed``)."""
    out = []
    for gkey, g in df.groupby(list(by), sort=True):
        key = gkey if isinstance(gkey, tuple) else (gkey,)
        ok = g[g["status"] == "ok"]
        succ = ok["success"].map(lambda v: str(v).lower() in ("true", "1"))
        row: dict[str, Any] = dict(zip(by, key, strict=True))
        row["failed"] = int(len(g) - len(ok))
        if len(ok):
            w = wilson_interval(int(succ.sum()), len(ok), level)
            row.update(k=w.k, n=w.n, rate=w.rate, lo=w.lo, hi=w.hi)
        else:
            row.update(k=0, n=0, rate=math.nan, lo=math.nan, hi=math.nan)
        out.append(row)
    return out


# ----------------------------------------------------------------------------- contrasts


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm-adjusted p-values (``multipletests(method="holm")``), NaN kept in place."""
    from statsmodels.stats.multitest import multipletests

    p = np.asarray(p, dtype=np.float64)
    out = np.full_like(p, math.nan)
    ok = np.isfinite(p)
    if ok.any():
        out[ok] = multipletests(p[ok], method="holm")[1]
    return out


def pairwise_contrasts(df: pd.DataFrame, metric: str = "rate_of_advance_mps",
                       within: str = "lighting", between: str = "algorithm",
                       alpha: float = ALPHA) -> list[dict[str, Any]]:
    """Every pair of ``between`` levels within each ``within`` level: mean difference,
    Welch t and p, the Holm-adjusted p (family: one ``within`` level), ``reject`` at
    ``alpha``. Pairs with fewer than two values in an arm get NaN."""
    d = ok_rows(df, metric)
    out = []
    for w, g in d.groupby(within, sort=True):
        levels = sorted(set(g[between]))
        fam = []
        for x, y in itertools.combinations(levels, 2):
            a = pd.to_numeric(g.loc[g[between] == x, metric]).to_numpy()
            b = pd.to_numeric(g.loc[g[between] == y, metric]).to_numpy()
            t = p = math.nan
            if a.size >= 2 and b.size >= 2 and (a.var() + b.var()) > 0:
                r = sps.ttest_ind(a, b, equal_var=False)
                t, p = float(r.statistic), float(r.pvalue)
            fam.append({within: w, "a": x, "b": y, "n_a": int(a.size), "n_b": int(b.size),
                        "diff": float(a.mean() - b.mean()) if a.size and b.size else math.nan,
                        "t": t, "p": p})
        adj = holm([f["p"] for f in fam])
        for f, pa in zip(fam, adj, strict=True):
            f["p_holm"] = float(pa)
            f["reject"] = bool(math.isfinite(pa) and pa < alpha)
        out.extend(fam)
    return out


# ----------------------------------------------------------------------------- TT validity

#: The predictors of :func:`predictive_validity`: (column, sign, label). The sign orients a
#: predictor so that larger = more traversable: TT as is (a wider confirmed bottleneck), the
#: early contact rate and the early dwell fraction negated (more contacts per second, more
#: time standing still = harder going).
PREDICTORS: tuple[tuple[str, int, str], ...] = (
    ("tt_early_m", 1, "TT at 25 % (m)"),
    ("contact_rate_early_hz", -1, "contact rate, first 25 % (1/s), negated"),
    ("dwell_early_frac", -1, "dwell fraction, first 25 %, negated"),
)


@dataclass(frozen=True, slots=True)
class PredictiveValidity:
    """How well one early predictor foretells the outcome in one ``scope`` (a lighting tier
    or ``"all"``): ROC ``auc`` against success over ``n`` trials (``n_success`` of them
    successful) and ``r2`` of the least-squares line of traversal time (``time_s``) on the
    predictor over ``n_time`` successful trials. NaN with a ``note`` where it cannot be
    computed (one class only; fewer than 3 points or a constant for R²)."""

    scope: str
    predictor: str
    sign: int
    n: int
    n_success: int
    auc: float
    n_time: int
    r2: float
    note: str = ""


def _success_bool(s: pd.Series) -> np.ndarray:
    return s.map(lambda v: str(v).strip().lower() in ("true", "1", "1.0")).to_numpy(bool)


def predictive_validity(df: pd.DataFrame,
                        predictors: Sequence[tuple[str, int, str]] = PREDICTORS
                        ) -> tuple[PredictiveValidity, ...]:
    """ROC AUC and R² of each early predictor (:data:`PREDICTORS` whose column ``df`` has),
    per lighting tier and over all tiers (``status == "ok"`` rows).

    - ``AUC`` of ``sign · x`` against ``success``: :func:`metrics.auc` (Mann–Whitney,
      ties ½) on the ranks of ``sign · x`` — a monotone map, so the AUC is unchanged, and
      ``-inf`` (TT unreachable so far) ranks lowest, tied with the other ``-inf``; NaN
      predictor values are dropped. AUC > ½: larger predictor, more successes.
    - ``R²`` of ``time_s ≈ a + b·x`` over successful trials with finite ``x`` and
      ``time_s`` (:func:`metrics.r_squared`; the sign does not change it).

    Returns one :class:`PredictiveValidity` per (scope, predictor), scopes in the order
    indoor, outdoor, dark (those present, then any other), ``all``. Raises InputError when
    ``df`` lacks ``success``, ``time_s`` or ``lighting``."""
    from tacplan.experiments.metrics import auc, r_squared

    for c in ("success", "time_s", "lighting"):
        if c not in df.columns:
            raise InputError(f"predictive validity: results lack the column {c!r}")
    d = ok_rows(df)
    present = list(dict.fromkeys(d["lighting"].astype(str)))
    tiers = [t for t in ("indoor", "outdoor", "dark") if t in present]
    tiers += sorted(t for t in present if t not in tiers)
    out = []
    for scope in [*tiers, "all"]:
        part = d if scope == "all" else d[d["lighting"].astype(str) == scope]
        succ_all = _success_bool(part["success"])
        time_all = pd.to_numeric(part["time_s"], errors="coerce").to_numpy(np.float64)
        for col, sign, _label in predictors:
            if col not in part.columns:
                continue
            x = sign * pd.to_numeric(part[col], errors="coerce").to_numpy(np.float64)
            keep = ~np.isnan(x)
            xs, ys = x[keep], succ_all[keep]
            notes = []
            try:
                a = auc(sps.rankdata(xs), ys)
            except ValueError:
                a = math.nan
                notes.append("AUC needs successes and failures")
            sel = ys & np.isfinite(xs) & np.isfinite(time_all[keep])
            try:
                r2 = r_squared(xs[sel], time_all[keep][sel])
            except ValueError:
                r2 = math.nan
                notes.append("R² needs >= 3 successful trials with varying values")
            out.append(PredictiveValidity(scope, col, sign, int(xs.size), int(ys.sum()), a,
                                          int(sel.sum()), r2, "; ".join(notes)))
    return tuple(out)


def roc_curve(scores: Sequence[float] | np.ndarray, outcomes: Sequence[bool] | np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """The ROC curve of ``scores`` (larger = positive; ``±inf`` allowed, NaN dropped)
    against binary ``outcomes``: ``(fpr, tpr)`` from ``(0, 0)`` to ``(1, 1)``, one step per
    distinct score, thresholds descending. Its trapezoid area is the AUC of
    :func:`metrics.auc` (ties give a diagonal segment, i.e. ½). Raises ValueError without
    both classes."""
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(outcomes, dtype=bool).ravel()
    keep = ~np.isnan(s)
    s, y = s[keep], y[keep]
    npos, nneg = int(y.sum()), int((~y).sum())
    if npos == 0 or nneg == 0:
        raise ValueError("roc_curve: needs at least one positive and one negative outcome")
    thr = np.unique(s)[::-1]
    tp = np.array([np.count_nonzero(y & (s >= t)) for t in thr], dtype=np.float64)
    fp = np.array([np.count_nonzero(~y & (s >= t)) for t in thr], dtype=np.float64)
    return np.concatenate([[0.0], fp / nneg]), np.concatenate([[0.0], tp / npos])


# ----------------------------------------------------------------------------- all


def analyse(df: pd.DataFrame, alpha: float = ALPHA) -> dict[str, Any]:
    """Every statistic of a campaign as one JSON-ready dict; a statistic that cannot run on
    these rows is reported under ``errors`` (never raises for too little data)."""
    doc: dict[str, Any] = {"trials": len(df),
                           "ok": int((df["status"] == "ok").sum()),
                           "failed": int((df["status"] != "ok").sum()), "alpha": alpha,
                           "errors": {}}
    try:
        doc["anova_rate_of_advance"] = asdict(rm_anova(df))
    except (ValueError, np.linalg.LinAlgError) as exc:
        doc["errors"]["anova_rate_of_advance"] = str(exc)
    if doc.get("anova_rate_of_advance", {}).get("method") == "MixedLM":
        try:  # the balanced core as well: AnovaRM with sphericity correction
            doc["anova_rate_of_advance_complete"] = asdict(rm_anova(df, complete_only=True))
        except (ValueError, np.linalg.LinAlgError) as exc:
            doc["errors"]["anova_rate_of_advance_complete"] = str(exc)
    algs = set(df["algorithm"])
    if {"m3", "cbv"} <= algs:
        doc["tost_m3_cbv"] = paper_tost(df, alpha=alpha)
    else:
        doc["errors"]["tost_m3_cbv"] = "the design lacks m3 or cbv"
    doc["success"] = success_table(df)
    doc["success_by_algorithm"] = success_table(df, ("algorithm",))
    doc["contrasts_rate_of_advance"] = pairwise_contrasts(df, alpha=alpha)
    return json_ready(doc)


def analyse_file(path: str | Path) -> dict[str, Any]:
    """:func:`analyse` of a results file (``rows.csv`` or ``rows.parquet``)."""
    return analyse(load_rows(path))


def summary_text(doc: dict[str, Any]) -> str:
    """A few lines for the terminal: ANOVA terms, the rate-of-advance TOSTs, success."""
    lines = []
    for key in ("anova_rate_of_advance", "anova_rate_of_advance_complete"):
        an = doc.get(key)
        if not an:
            continue
        lines.append(f"rate of advance, {an['method']} ({an['subjects']} subjects, "
                     f"{an['n']} trials{', complete subjects' if 'complete' in key else ''}):")
        for t in an["terms"]:
            gg = "" if t.get("p_gg") is None else f"  p_GG = {_g(t['p_gg'])}"
            lines.append(f"  {t['effect']:22s} F({t['df_num']:g}, {t['df_den']:g}) = "
                         f"{_g(t['f'])}  p = {_g(t['p'])}{gg}  partial eta² = "
                         f"{_g(t['partial_eta_sq'])}")
    for t in (doc.get("tost_m3_cbv") or {}).get("tests", []):
        if "rate_of_advance" in t["label"]:
            lines.append(f"  TOST {t['label']}: diff {_g(t['diff'])} in [{_g(t['low'])}, "
                         f"{_g(t['upp'])}]? p = {_g(t['p'])} → "
                         f"{'equivalent' if t['equivalent'] else 'not shown equivalent'}")
    for e, msg in doc.get("errors", {}).items():
        lines.append(f"  {e}: not computed ({msg})")
    succ = ", ".join(f"{s['algorithm']} {s['k']}/{s['n']}"
                     for s in doc.get("success_by_algorithm", []))
    if succ:
        lines.append(f"  success: {succ}")
    return "\n".join(lines)


def _g(x: Any) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        f"{x:.4g}"
