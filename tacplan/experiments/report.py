"""The campaign report's content: tables in the paper's form, computed from results alone.

Input: a campaign results folder (:mod:`tacplan.experiments.campaign`): ``rows.csv`` (or
``rows.parquet`` when no CSV is there) and the manifest ``campaign.json``. Nothing is re-run.

Tables (values kept raw; :func:`render_markdown` / :func:`render_html` format them):

- **Tables 3, 4, 5 of Traversal by Touch** (:func:`disagreement_table`): command
  disagreement (ℓ2 between the normalised issued and reference commands) by algorithm ×
  lighting, by algorithm, by lighting — Count, Mean, Median, Std (``ddof = 1``), Min, Max over
  the ``status == "ok"`` trials with a finite value, sorted by Mean as in the paper.
  Algorithms are labelled as the paper labels them (:data:`ALG_LABELS`: M1, M2, M3, CBV,
  TVFH, TDSTARLITE; the layered stacks LAYERED-DSTAR, LAYERED-RRTSTAR).
- **Success** (:func:`success_rows`): ``k/n`` with the 95 % Wilson interval per algorithm ×
  lighting and per algorithm (:func:`stats.success_table`); failed (crashed) trials are
  counted apart, not as unsuccessful.
- **Latency** (:func:`latency_table`): per algorithm, the median over trials of each trial's
  p50, p95 and p99 tick latency (ms), and the largest p99.
- **ANOVA** (:func:`stats.rm_anova` through :func:`stats.analyse`), **TOST**
  (:func:`stats.paper_tost`), **pairwise contrasts with Holm** (:func:`stats.pairwise_contrasts`)
  and the **predictive validity of TT** (:func:`stats.predictive_validity`).
- **The paper beside the campaign** (:func:`paper_comparison`): the figures of REFERENCE.md
  (:data:`PAPER`) with the campaign's own and a plain verdict.

:func:`load_results` checks the input before anything is written: a folder without rows, a
rows file lacking a column of :data:`REQUIRED_COLUMNS`, a manifest that does not parse →
InputError naming the file (and the columns).
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from tacplan.errors import InputError
from tacplan.experiments import stats

MANIFEST = "campaign.json"
ROWS_FILES = ("rows.csv", "rows.parquet")

#: Columns every report table needs.
REQUIRED_COLUMNS: tuple[str, ...] = (
    "algorithm", "lighting", "course", "replicate", "status", "success",
    "rate_of_advance_mps", "command_disagreement", "latency_p50_ms", "latency_p95_ms",
    "latency_p99_ms", "cpu_share", "wall_time_s", "time_s", "distance_m",
)
#: The TT columns (optional: their absence is said in the predictive-validity section).
TT_COLUMNS: tuple[str, ...] = ("tt_early_m", "tt_final_m", "contact_rate_early_hz",
                               "dwell_early_frac")
#: The mean commanded forward speed of a trial (m/s), drawn in Figure 6 when present.
COMMANDED_SPEED = "commanded_speed_mps"

ALG_LABELS: dict[str, str] = {
    "m1": "M1", "m2": "M2", "m3": "M3", "cbv": "CBV", "tvfh": "TVFH", "tdstar": "TDSTARLITE",
    "layered-dstar": "LAYERED-DSTAR", "layered-rrtstar": "LAYERED-RRTSTAR",
}
LIGHT_LABELS: dict[str, str] = {"indoor": "Indoor", "outdoor": "Outdoor", "dark": "Dark"}
TIERS = ("indoor", "outdoor", "dark")

#: The paper's numbers (REFERENCE.md "The paper's numbers"; Traversal by Touch §5, Table 4).
PAPER: dict[str, Any] = {
    "trials": 660,
    "success": {("m3", "indoor"): 0.867, ("m3", "outdoor"): 0.833, ("m3", "dark"): 0.800,
                ("cbv", "indoor"): 0.867, ("cbv", "outdoor"): 0.833, ("cbv", "dark"): 0.833},
    # M3 trails CB-V in rate of advance by (low, high) % of CB-V's mean
    "roa_gap_pct": {"indoor": (3.0, 4.0), "outdoor": (13.0, 16.0), "dark": (13.0, 16.0)},
    "latency_p50_ms": 21.0,
    "disagreement_mean": {"m3": 0.203, "m2": 0.203, "m1": 0.212, "tvfh": 0.219, "cbv": 0.219,
                          "tdstar": 0.220},
    "disagreement_range": (0.106, 0.339),
}


def alg_label(name: str) -> str:
    """The paper's label of an algorithm (an unknown name upper-cased)."""
    return ALG_LABELS.get(str(name), str(name).upper())


def light_label(name: str) -> str:
    """``Indoor`` / ``Outdoor`` / ``Dark`` (another tier capitalised)."""
    return LIGHT_LABELS.get(str(name), str(name).capitalize())


# ----------------------------------------------------------------------------- input


@dataclass(frozen=True, slots=True, eq=False)
class Results:
    """A campaign's results as read: the folder, the rows file and its frame, the manifest
    file and its content."""

    folder: Path
    rows_path: Path
    rows: pd.DataFrame
    manifest_path: Path
    manifest: dict[str, Any]

    @property
    def has_tt(self) -> bool:
        """Whether the rows carry every TT column."""
        return all(c in self.rows.columns for c in TT_COLUMNS)

    @property
    def missing_tt(self) -> tuple[str, ...]:
        """The TT columns the rows lack."""
        return tuple(c for c in TT_COLUMNS if c not in self.rows.columns)


def load_results(folder: str | Path) -> Results:
    """Read and check a results folder. Raises InputError (naming the file) when the folder
    or its rows file is missing, the rows are empty or lack :data:`REQUIRED_COLUMNS`, no
    trial has ``status == "ok"``, or the manifest is missing or does not parse as a JSON
    object."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a results folder")
    rows_path = next((folder / f for f in ROWS_FILES if (folder / f).is_file()), None)
    if rows_path is None:
        raise InputError(f"{folder}: no rows ({' or '.join(ROWS_FILES)}); run tacplan "
                         f"campaign --out {folder} first")
    man_path = folder / MANIFEST
    try:
        manifest = json.loads(man_path.read_text())
    except FileNotFoundError:
        raise InputError(f"{man_path}: no campaign manifest") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{man_path}: manifest does not parse ({exc})") from None
    if not isinstance(manifest, dict):
        raise InputError(f"{man_path}: manifest is not a JSON object")
    try:
        df = pd.read_parquet(rows_path) if rows_path.suffix == ".parquet" else pd.read_csv(
            rows_path, dtype={"error": str, "faults": str, "log": str, "end": str})
    except (OSError, ValueError) as exc:  # EmptyDataError and ParserError are ValueErrors
        raise InputError(f"{rows_path}: cannot read the rows ({exc})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"{rows_path}: missing column(s) {', '.join(missing)}")
    if df.empty:
        raise InputError(f"{rows_path}: no rows (no trial has finished)")
    if not (df["status"] == "ok").any():
        raise InputError(f"{rows_path}: none of the {len(df)} trials has status ok; nothing "
                         f"to report (see the error column)")
    return Results(folder, rows_path, df, man_path, manifest)


# ----------------------------------------------------------------------------- tables


@dataclass(frozen=True, slots=True)
class Table:
    """A table: ``columns``, raw ``rows`` (str, int, float, bool or None), a format spec per
    column (``""`` for text), and a ``note`` printed under it."""

    key: str
    title: str
    columns: tuple[str, ...]
    formats: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    note: str = ""


def _ok(df: pd.DataFrame, col: str) -> pd.DataFrame:
    d = df[df["status"] == "ok"].copy()
    d[col] = pd.to_numeric(d[col], errors="coerce")
    return d[np.isfinite(d[col])]


def _order_key(by: str, v: str) -> tuple[int, str]:
    order = list(ALG_LABELS) if by == "algorithm" else list(TIERS)
    return (order.index(v), v) if v in order else (len(order), v)


def disagreement_table(df: pd.DataFrame, by: Sequence[str], key: str, title: str) -> Table:
    """Command disagreement by ``by`` (``("algorithm", "lighting")``, ``("algorithm",)`` or
    ``("lighting",)``): Count, Mean, Median, Std, Min, Max, sorted by Mean (ties: algorithms
    and tiers in their usual order)."""
    d = _ok(df, "command_disagreement")
    keyed = []
    for gkey, g in d.groupby(list(by), sort=True):
        keys = gkey if isinstance(gkey, tuple) else (gkey,)
        v = g["command_disagreement"].to_numpy(np.float64)
        labels = tuple(alg_label(k) if b == "algorithm" else light_label(k)
                       for b, k in zip(by, keys, strict=True))
        order = tuple(_order_key(b, k) for b, k in zip(by, keys, strict=True))
        keyed.append(((float(v.mean()), order),
                      (*labels, int(v.size), float(v.mean()), float(np.median(v)),
                       float(v.std(ddof=1)) if v.size > 1 else math.nan, float(v.min()),
                       float(v.max()))))
    rows = [r for _, r in sorted(keyed, key=lambda kr: kr[0])]
    heads = tuple({"algorithm": "Alg", "lighting": "Light"}[b] for b in by)
    return Table(key, title, (*heads, "Count", "Mean", "Median", "Std", "Min", "Max"),
                 (*([""] * len(by)), "d", ".3f", ".3f", ".3f", ".3f", ".3f"), tuple(rows),
                 "status-ok trials with a finite disagreement; Std with n − 1; sorted by Mean "
                 "as in the paper")


def success_rows(df: pd.DataFrame) -> Table:
    """Success k/n, rate and 95 % Wilson interval per algorithm × lighting, then per
    algorithm over all tiers (Light = ``all``); failed = trials that raised."""
    rows = []
    for by in (("algorithm", "lighting"), ("algorithm",)):
        for r in stats.success_table(df, by):
            rows.append((r["algorithm"], r.get("lighting", "all"), r["k"], r["n"], r["rate"],
                         r["lo"], r["hi"], r["failed"]))
    rows.sort(key=lambda r: (_order_key("algorithm", r[0]),
                             _order_key("lighting", r[1]) if r[1] != "all" else (99, "")))
    rows = [(alg_label(r[0]), light_label(r[1]) if r[1] != "all" else "all", *r[2:])
            for r in rows]
    return Table("success", "Success rate (95 % Wilson interval)",
                 ("Alg", "Light", "k", "n", "Rate", "Wilson lo", "Wilson hi", "Failed"),
                 ("", "", "d", "d", ".3f", ".3f", ".3f", "d"), tuple(rows),
                 "k successes of n status-ok trials; Failed: trials that raised (not in n)")


def latency_table(df: pd.DataFrame) -> Table:
    """Per algorithm and over all: the median over status-ok trials of each trial's p50,
    p95, p99 policy latency (ms), and the largest p99."""
    d = df[df["status"] == "ok"]
    groups = [(alg_label(a), g) for a, g in sorted(d.groupby("algorithm"),
                                                    key=lambda x: _order_key("algorithm", x[0]))]
    groups.append(("all", d))
    rows = []
    for label, g in groups:
        cols = [pd.to_numeric(g[f"latency_{q}_ms"], errors="coerce").dropna()
                for q in ("p50", "p95", "p99")]
        rows.append((label, int(cols[0].size), *(float(c.median()) if c.size else math.nan
                                                  for c in cols),
                     float(cols[2].max()) if cols[2].size else math.nan))
    return Table("latency", "Policy latency (ms)",
                 ("Alg", "Trials", "p50", "p95", "p99", "max p99"),
                 ("", "d", ".3f", ".3f", ".3f", ".3f"), tuple(rows),
                 "median over trials of each trial's tick-latency percentile, measured inside "
                 "the tick on the machine that ran the campaign")


def anova_table(doc: dict[str, Any]) -> Table:
    """The ANOVA terms of :func:`stats.analyse` (and its balanced-core AnovaRM when the
    design is unbalanced): F, df, p, Greenhouse–Geisser ε and p, partial η²."""
    rows = []
    notes = []
    for key, what in (("anova_rate_of_advance", "all subjects"),
                      ("anova_rate_of_advance_complete", "complete subjects")):
        an = doc.get(key)
        if not an:
            if key in doc.get("errors", {}):
                notes.append(f"{what}: not computed ({doc['errors'][key]})")
            continue
        notes.append(f"{an['method']} on {what}: {an['subjects']} subjects, {an['n']} "
                     f"trials ({an['note']})")
        for t in an["terms"]:
            rows.append((f"{an['method']} ({what})", t["effect"], t["f"], t["df_num"],
                         t["df_den"], t["p"], t["gg_epsilon"], t["p_gg"], t["partial_eta_sq"]))
    return Table("anova", "Repeated-measures ANOVA, rate of advance (Algorithm × Lighting)",
                 ("Analysis", "Effect", "F", "df1", "df2", "p", "GG ε", "p (GG)", "partial η²"),
                 ("", "", ".4g", "g", "g", ".3g", ".3f", ".3g", ".3f"), tuple(rows),
                 "; ".join(notes))


def tost_table(doc: dict[str, Any]) -> Table:
    """The paper's TOSTs (:func:`stats.paper_tost`): bounds, difference and its 90 %
    interval, p = max of the one-sided p-values, verdict."""
    t = doc.get("tost_m3_cbv") or {}
    rows = [(r["label"].split(" vs cbv ", 1)[-1] if "vs" in r["label"] else r["label"],
             r["low"], r["upp"], r["diff"], r["ci_lo"], r["ci_hi"], r["p"],
             "equivalent" if r["equivalent"] else "not shown equivalent", r["n_a"], r["n_b"])
            for r in t.get("tests", [])]
    errs = [f"{e['label']}: {e['error']}" for e in t.get("errors", [])]
    if "tost_m3_cbv" in doc.get("errors", {}):
        errs.append(doc["errors"]["tost_m3_cbv"])
    return Table("tost", "TOST equivalence, M3 − CBV (Welch, 90 % interval)",
                 ("Test", "low", "upp", "diff", "CI lo", "CI hi", "p", "Verdict", "n M3",
                  "n CBV"),
                 ("", ".4g", ".4g", ".4g", ".4g", ".4g", ".3g", "", "d", "d"), tuple(rows),
                 "bounds: rate of advance ±5 % Indoor, ±8 % Outdoor/Dark of the CB-V mean; "
                 "cpu_share ±0.02 (2 percentage points); wall time ±5 % of the CB-V mean"
                 + (". Not computed: " + "; ".join(errs) if errs else ""))


def contrasts_table(doc: dict[str, Any]) -> Table:
    """Pairwise Welch contrasts of rate of advance within each tier, Holm-adjusted."""
    rows = [(light_label(c["lighting"]), alg_label(c["a"]), alg_label(c["b"]), c["n_a"],
             c["n_b"], c["diff"], c["t"], c["p"], c["p_holm"], c["reject"])
            for c in sorted(doc.get("contrasts_rate_of_advance", []),
                            key=lambda c: (_order_key("lighting", c["lighting"]),
                                           _order_key("algorithm", c["a"]),
                                           _order_key("algorithm", c["b"])))]
    return Table("contrasts", "Pairwise contrasts of rate of advance (Holm within a tier)",
                 ("Light", "A", "B", "n A", "n B", "diff (m/s)", "t", "p", "p (Holm)",
                  "reject"),
                 ("", "", "", "d", "d", ".4f", ".3f", ".3g", ".3g", ""), tuple(rows),
                 "Welch t-test of A − B; Holm over the pairs of one tier; reject at α = 0.05")


def validity_table(res: Results) -> Table | None:
    """:func:`stats.predictive_validity` as a table (None when no predictor column exists)."""
    pv = stats.predictive_validity(res.rows)
    if not pv:
        return None
    labels = {c: lab for c, _, lab in stats.PREDICTORS}
    rows = tuple((light_label(v.scope) if v.scope != "all" else "all", labels[v.predictor],
                  v.n, v.n_success, v.auc, v.n_time, v.r2, v.note) for v in pv)
    return Table("validity", "Predictive validity of the early predictors",
                 ("Scope", "Predictor", "n", "successes", "ROC AUC", "n (time)",
                  "R² time", "Note"),
                 ("", "", "d", "d", ".3f", "d", ".3f", ""), rows,
                 "AUC of the predictor (oriented so larger = more traversable) against "
                 "success, ½ = chance; R² of traversal time on the predictor over the "
                 "successful trials. The early window is the first 25 % of the trial's time "
                 "limit (fixed before the trial, so the predictors are causal); a trial that "
                 "ends sooner is scored over the time it ran, so an early failure still "
                 "shortens its own window")


def mean_ci(v: np.ndarray) -> tuple[float, float, float]:
    """``(x̄, lo, hi)``: the mean and its 95 % t interval (NaN bounds below 2 values)."""
    m = float(v.mean())
    if v.size < 2:
        return m, math.nan, math.nan
    half = float(sps.t.ppf(0.975, v.size - 1)) * float(v.std(ddof=1)) / math.sqrt(v.size)
    return m, m - half, m + half


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.1f} %"


def paper_comparison(res: Results, doc: dict[str, Any]) -> Table:
    """The paper's figures beside the campaign's, with a verdict per line: a rate or mean is
    *consistent* when the paper's value lies in the campaign's 95 % interval, the RoA gap
    when the paper's range meets the campaign gap's interval; otherwise *differs*."""
    df = res.rows
    rows: list[tuple[str, str, str, str]] = []
    ok = df[df["status"] == "ok"]
    rows.append(("trials", f"{PAPER['trials']}", f"{len(df)} ({len(ok)} status ok)",
                 "differs in size" if len(df) != PAPER["trials"] else "same"))
    succ = {(r["algorithm"], r["lighting"]): r for r in doc.get("success", [])}
    for (alg, tier), p in PAPER["success"].items():
        name = f"success {alg_label(alg)} {light_label(tier)}"
        r = succ.get((alg, tier))
        if r is None or not r["n"]:
            rows.append((name, _pct(p), "not in this campaign", "—"))
            continue
        verdict = ("consistent (paper inside the Wilson interval)" if r["lo"] <= p <= r["hi"]
                   else f"differs: paper {_pct(p)} outside [{_pct(r['lo'])}, {_pct(r['hi'])}]")
        rows.append((name, _pct(p), f"{_pct(r['rate'])} ({r['k']}/{r['n']}; 95 % "
                     f"{_pct(r['lo'])}–{_pct(r['hi'])})", verdict))
    d = _ok(df, "rate_of_advance_mps")
    for tier, (lo_p, hi_p) in PAPER["roa_gap_pct"].items():
        name = f"RoA gap M3 behind CBV, {light_label(tier)}"
        a = d.loc[(d["algorithm"] == "m3") & (d["lighting"] == tier),
                  "rate_of_advance_mps"].to_numpy(np.float64)
        b = d.loc[(d["algorithm"] == "cbv") & (d["lighting"] == tier),
                  "rate_of_advance_mps"].to_numpy(np.float64)
        paper = f"{lo_p:g}–{hi_p:g} %"
        if a.size < 2 or b.size < 2 or not b.mean() > 0:
            rows.append((name, paper, "not in this campaign (needs ≥ 2 M3 and CBV trials)",
                         "—"))
            continue
        _, ci_lo, ci_hi = stats.welch_ci(b, a, 0.95)
        gap = 100 * (b.mean() - a.mean()) / b.mean()
        glo, ghi = 100 * ci_lo / b.mean(), 100 * ci_hi / b.mean()
        if lo_p <= gap <= hi_p:
            verdict = "matches (gap inside the paper's range)"
        elif glo <= hi_p and ghi >= lo_p:
            verdict = "consistent (interval meets the paper's range)"
        else:
            verdict = ("differs: interval outside the paper's range" if gap > 0 else
                       "differs: M3 is ahead of CBV here")
        rows.append((name, paper, f"{gap:.1f} % (95 % {glo:.1f} to {ghi:.1f} %)", verdict))
    lat = pd.to_numeric(ok["latency_p50_ms"], errors="coerce").dropna()
    if lat.size:
        med = float(lat.median())
        rows.append(("policy latency p50", f"≈ {PAPER['latency_p50_ms']:g} ms (Raspberry Pi "
                     "400, hardware)", f"{med:.3g} ms (median of trial p50s, simulation on "
                     "the campaign machine)", f"differs: {PAPER['latency_p50_ms'] / med:.3g}× "
                     "lower here; not comparable hardware or sensing"))
    dis = _ok(df, "command_disagreement")
    for alg, p in PAPER["disagreement_mean"].items():
        name = f"Table 4 mean disagreement {alg_label(alg)}"
        v = dis.loc[dis["algorithm"] == alg, "command_disagreement"].to_numpy(np.float64)
        if v.size == 0:
            rows.append((name, f"{p:.3f}", "not in this campaign", "—"))
            continue
        m, lo, hi = mean_ci(v)
        verdict = ("consistent (paper inside the 95 % interval)" if lo <= p <= hi else
                   f"differs: {m - p:+.3f} from the paper")
        rows.append((name, f"{p:.3f}", f"{m:.3f} (n {v.size}; 95 % {lo:.3f}–{hi:.3f})",
                     verdict))
    if dis.size:
        lo_p, hi_p = PAPER["disagreement_range"]
        mn, mx = float(dis["command_disagreement"].min()), float(
            dis["command_disagreement"].max())
        rows.append(("disagreement range (all)", f"{lo_p:.3f}–{hi_p:.3f}", f"{mn:.3f}–{mx:.3f}",
                     "consistent" if abs(mn - lo_p) <= 0.02 and abs(mx - hi_p) <= 0.02
                     else "differs"))
    return Table("paper", "The campaign beside the paper", ("Quantity", "Paper", "Campaign",
                                                           "Verdict"),
                 ("", "", "", ""), tuple(rows),
                 "paper: Traversal by Touch (Sensors 2025) §5 and Table 4, as in REFERENCE.md "
                 "\"The paper's numbers\"; the range verdict allows 0.02 either end")


# ----------------------------------------------------------------------------- content


@dataclass(frozen=True, slots=True)
class Figure:
    """A figure of the report: its PNG file name (relative to the report) and caption."""

    file: str
    caption: str


#: The figures, in order: key → (file name, caption).
FIGURES: dict[str, tuple[str, str]] = {
    "fig5": ("fig5_rate_of_advance.png", "Figure 5. Rate of advance by algorithm and "
             "lighting."),
    "fig6": ("fig6_speed_by_lighting.png", "Figure 6. Commanded speed by lighting."),
    "fig7": ("fig7_tost_cpu.png", "Figure 7. TOST: CPU overhead, M3 − CBV (±2 pp bounds)."),
    "fig8": ("fig8_tost_wall.png", "Figure 8. TOST: wall-time overhead, M3 − CBV (±5 % "
             "bounds)."),
    "fig9": ("fig9_disagreement_by_lighting.png", "Figure 9. Mean command disagreement by "
             "lighting."),
    "fig10": ("fig10_tt_validity.png", "Figure 10. Predictive validity of Tactile "
              "Traversability."),
}


def speed_column(df: pd.DataFrame) -> tuple[str, str, str]:
    """The speed drawn in Figure 6: ``(column or "derived", axis label, note)``. The mean
    commanded speed (:data:`COMMANDED_SPEED`) when the rows have it; else ``distance_m /
    time_s``, the mean ground speed — said so in the label and the note."""
    if COMMANDED_SPEED in df.columns:
        return COMMANDED_SPEED, "mean commanded speed (m/s)", ""
    return ("derived", "mean ground speed = distance_m / time_s (m/s)",
            f"The rows have no mean commanded speed column ({COMMANDED_SPEED!r}, the mean "
            "issued forward speed v over the trial, m/s), so Figure 6 shows the mean ground "
            "speed distance_m / time_s instead: what the robot achieved, not what it was "
            "commanded.")


def speed_values(df: pd.DataFrame) -> pd.DataFrame:
    """Status-ok rows with a finite ``speed_mps`` column (:func:`speed_column`)."""
    col, _, _ = speed_column(df)
    d = df[df["status"] == "ok"].copy()
    if col == "derived":
        dist = pd.to_numeric(d["distance_m"], errors="coerce")
        t = pd.to_numeric(d["time_s"], errors="coerce")
        d["speed_mps"] = dist / t.where(t > 0)
    else:
        d["speed_mps"] = pd.to_numeric(d[col], errors="coerce")
    return d[np.isfinite(d["speed_mps"])]


@dataclass(frozen=True, slots=True, eq=False)
class Report:
    """Everything the report prints: a header, the tables by key, the analysis document of
    :func:`stats.analyse` (the figures read it) and notes."""

    title: str
    header: tuple[tuple[str, str], ...]
    tables: dict[str, Table]
    analysis: dict[str, Any]
    speed_note: str
    validity_note: str
    figures: tuple[str, ...] = field(default=())


def build_report(res: Results) -> Report:
    """Compute every table of the report from ``res`` (no files written)."""
    df = res.rows
    doc = stats.analyse(df)
    man = res.manifest
    runs = man.get("runs") or [{}]
    header = (("design", f"{man.get('design', '?')} (digest {man.get('design_digest', '?')})"),
              ("config digest", str(man.get("config_digest", "?"))),
              ("tacplan", f"{man.get('tacplan_version', '?')}, git "
                          f"{str(man.get('git_revision') or '?')[:12]}"),
              ("runs", f"{len(man.get('runs') or [])}, first started "
                       f"{runs[0].get('started', '?')}"),
              ("trials", f"{len(df)} rows of {man.get('trials', '?')} planned; "
                         f"{doc['ok']} ok, {doc['failed']} failed"),
              ("results", str(res.rows_path)))
    tables = {
        "table3": disagreement_table(df, ("algorithm", "lighting"), "table3",
                                     "Table 3. Command disagreement by algorithm × lighting"),
        "table4": disagreement_table(df, ("algorithm",), "table4",
                                     "Table 4. Command disagreement by algorithm"),
        "table5": disagreement_table(df, ("lighting",), "table5",
                                     "Table 5. Command disagreement by lighting"),
        "success": success_rows(df),
        "latency": latency_table(df),
        "anova": anova_table(doc),
        "tost": tost_table(doc),
        "contrasts": contrasts_table(doc),
    }
    vt = validity_table(res)
    if vt is not None:
        tables["validity"] = vt
    tables["paper"] = paper_comparison(res, doc)
    if res.has_tt:
        vnote = ""
    elif vt is None:
        vnote = (f"Not computed: {res.rows_path.name} has no TT columns "
                 f"({', '.join(res.missing_tt)}). Run the campaign with a tacplan that "
                 "records them to get the predictive validity of TT; every other section "
                 "is complete.")
    else:
        vnote = (f"Partial: {res.rows_path.name} lacks {', '.join(res.missing_tt)}; the "
                 "table shows the predictors it has.")
    _, _, snote = speed_column(df)
    return Report(f"Campaign report: {man.get('design', res.folder.name)}", header, tables,
                  doc, snote, vnote)


# ----------------------------------------------------------------------------- rendering


def fmt(v: Any, spec: str) -> str:
    """A cell as text: None/NaN → ``—``, ±inf → ``±inf``, bool → yes/no, else ``spec``."""
    if v is None:
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
        x = float(v)
        if math.isnan(x):
            return "—"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if spec == "d":
            return f"{round(x)}"
        return format(x, spec) if spec else f"{x:g}"
    return str(v)


def _cells(t: Table) -> list[list[str]]:
    return [[fmt(v, f) for v, f in zip(r, t.formats, strict=True)] for r in t.rows]


def _esc(s: str) -> str:
    return s.replace("|", "\\|")


def _md_table(t: Table) -> str:
    num = [f not in ("",) for f in t.formats]
    lines = ["| " + " | ".join(_esc(c) for c in t.columns) + " |",
             "|" + "|".join("---:" if n else ":---" for n in num) + "|"]
    lines += ["| " + " | ".join(_esc(c) for c in r) + " |" for r in _cells(t)]
    if not t.rows:
        lines.append("| " + " | ".join(["—"] * len(t.columns)) + " |")
    return "\n".join(lines)


def _sections(rep: Report) -> list[tuple[str, list[tuple[str, Any]]]]:
    """The document as sections of blocks: ("p", text), ("table", Table), ("fig", Figure)."""
    t = rep.tables
    figs = set(rep.figures)

    def fig(key: str) -> list[tuple[str, Any]]:
        return [("fig", Figure(*FIGURES[key]))] if key in figs else []

    val: list[tuple[str, Any]] = []
    if rep.validity_note:
        val.append(("p", rep.validity_note))
    if "validity" in t:
        val.append(("table", t["validity"]))
    val += fig("fig10")
    return [
        ("Command disagreement (Tables 3–5)",
         [("table", t["table3"]), ("table", t["table4"]), ("table", t["table5"]),
          *fig("fig9")]),
        ("Success", [("table", t["success"])]),
        ("Rate of advance", [*fig("fig5"), ("table", t["anova"]), ("table", t["contrasts"])]),
        ("Commanded speed", [*([("p", rep.speed_note)] if rep.speed_note else []),
                             *fig("fig6")]),
        ("Latency", [("table", t["latency"])]),
        ("TOST equivalence", [("table", t["tost"]), *fig("fig7"), *fig("fig8")]),
        ("Predictive validity of Tactile Traversability", val),
        ("The campaign beside the paper", [("table", t["paper"])]),
    ]


def render_markdown(rep: Report) -> str:
    """The report as Markdown (figures as relative image links)."""
    out = [f"# {rep.title}", ""]
    out += [f"- **{k}**: {v}" for k, v in rep.header]
    for title, blocks in _sections(rep):
        out += ["", f"## {title}"]
        for kind, b in blocks:
            out.append("")
            if kind == "p":
                out.append(b)
            elif kind == "table":
                out += [f"**{b.title}**", "", _md_table(b)]
                if b.note:
                    out += ["", f"*{b.note}*"]
            else:
                out += [f"![{b.caption}]({b.file})", "", f"*{b.caption}*"]
    return "\n".join(out) + "\n"


_CSS = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;"
        "padding:.2em .5em}td.n{text-align:right}th{background:#eee}caption{font-weight:bold;"
        "text-align:left;padding:.3em 0}p.note{font-style:italic;color:#444}"
        "img{max-width:100%}")


def _html_table(t: Table) -> str:
    e = html.escape
    head = "".join(f"<th>{e(c)}</th>" for c in t.columns)
    body = []
    for r in _cells(t):
        tds = "".join(f'<td class="n">{e(c)}</td>' if f else f"<td>{e(c)}</td>"
                      for c, f in zip(r, t.formats, strict=True))
        body.append(f"<tr>{tds}</tr>")
    note = f'<p class="note">{e(t.note)}</p>' if t.note else ""
    return (f"<table><caption>{e(t.title)}</caption><thead><tr>{head}</tr></thead><tbody>"
            + "".join(body) + f"</tbody></table>{note}")


def render_html(rep: Report) -> str:
    """The report as one self-contained HTML page (inline style; figures referenced by
    relative file name)."""
    e = html.escape
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{e(rep.title)}</title><style>{_CSS}</style></head><body>",
           f"<h1>{e(rep.title)}</h1>", "<ul>"]
    out += [f"<li><b>{e(k)}</b>: {e(v)}</li>" for k, v in rep.header]
    out.append("</ul>")
    for title, blocks in _sections(rep):
        out.append(f"<h2>{e(title)}</h2>")
        for kind, b in blocks:
            if kind == "p":
                out.append(f"<p>{e(b)}</p>")
            elif kind == "table":
                out.append(_html_table(b))
            else:
                out.append(f'<figure><img src="{e(b.file)}" alt="{e(b.caption)}">'
                           f"<figcaption>{e(b.caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def with_figures(rep: Report, figures: Sequence[str]) -> Report:
    """``rep`` with the keys of the figures that were drawn (:data:`FIGURES`)."""
    return Report(rep.title, rep.header, rep.tables, rep.analysis, rep.speed_note,
                  rep.validity_note, tuple(figures))

