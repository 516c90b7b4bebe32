"""The campaign report's figures (Figures 5–10 of Traversal by Touch) and the report files.

Every figure reads the results (rows and the statistics of :mod:`tacplan.experiments.stats`)
and returns PNG bytes; :func:`write_report` draws them all in memory first and only then
writes the PNGs and the report (Markdown or HTML) atomically, so bad input or a failing
figure leaves the output folder as it was.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from tacplan.atomic import write_bytes, write_text
from tacplan.errors import InputError
from tacplan.experiments import report as rep
from tacplan.experiments import stats

FORMATS = ("md", "html")
_LIGHT_COLOURS = {"indoor": "#e6a532", "outdoor": "#3b8bc2", "dark": "#333333"}
_CYCLE = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d",
          "#666666")


def png_bytes(fig: plt.Figure) -> bytes:
    """Render ``fig`` as PNG and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _levels(values: Sequence[str], by: str) -> list[str]:
    present = list(dict.fromkeys(str(v) for v in values))
    order = list(rep.ALG_LABELS) if by == "algorithm" else list(rep.TIERS)
    return [v for v in order if v in present] + sorted(v for v in present if v not in order)


def _label(by: str, v: str) -> str:
    return rep.alg_label(v) if by == "algorithm" else rep.light_label(v)


def _colour(by: str, v: str, i: int) -> str:
    return _LIGHT_COLOURS.get(v, _CYCLE[i % len(_CYCLE)]) if by == "lighting" else \
        _CYCLE[i % len(_CYCLE)]


def grouped_box_strip(d: pd.DataFrame, value: str, outer: str, inner: str, ylabel: str,
                      title: str, seed: int = 0) -> bytes:
    """Boxes of ``value`` per ``outer`` level, one box per ``inner`` level side by side, every
    trial as a jittered point over its box (jitter from ``default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    outs, ins = _levels(d[outer], outer), _levels(d[inner], inner)
    fig, ax = plt.subplots(figsize=(min(14.0, max(6.0, 0.8 * len(outs) * max(1, len(ins)))),
                                    4.2))
    width = 0.8 / max(1, len(ins))
    for j, lv in enumerate(ins):
        col = _colour(inner, lv, j)
        data, pos = [], []
        for i, ov in enumerate(outs):
            v = d.loc[(d[outer].astype(str) == ov) & (d[inner].astype(str) == lv),
                      value].to_numpy(np.float64)
            if v.size == 0:
                continue
            x = i - 0.4 + width * (j + 0.5)
            data.append(v)
            pos.append(x)
            ax.scatter(x + rng.uniform(-0.25, 0.25, v.size) * width, v, s=12, color=col,
                       alpha=0.75, zorder=3, edgecolor="none")
        if data:
            bp = ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True,
                            showfliers=False, manage_ticks=False)
            for b in bp["boxes"]:
                b.set(facecolor=col, alpha=0.25, edgecolor=col)
            for part in ("whiskers", "caps", "medians"):
                for line in bp[part]:
                    line.set(color=col)
        ax.plot([], [], "s", color=col, label=_label(inner, lv))
    ax.set_xticks(range(len(outs)), [_label(outer, v) for v in outs])
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(title=inner.capitalize(), fontsize=8, ncols=min(len(ins), 8),
              loc="upper center", bbox_to_anchor=(0.5, -0.1))
    return png_bytes(fig)


def rate_of_advance_figure(df: pd.DataFrame) -> bytes:
    """Figure 5: rate of advance by algorithm, box + strip per lighting tier."""
    d = df[df["status"] == "ok"].copy()
    d["rate_of_advance_mps"] = pd.to_numeric(d["rate_of_advance_mps"], errors="coerce")
    d = d[np.isfinite(d["rate_of_advance_mps"])]
    return grouped_box_strip(d, "rate_of_advance_mps", "algorithm", "lighting",
                             "rate of advance (m/s)",
                             "Figure 5. Rate of advance by algorithm")


def speed_figure(df: pd.DataFrame) -> bytes:
    """Figure 6: speed by lighting tier (:func:`report.speed_column`: the mean commanded
    speed, or the labelled ground-speed stand-in), box + strip per algorithm."""
    _, ylabel, _ = rep.speed_column(df)
    d = rep.speed_values(df)
    title = "Figure 6. " + ("Commanded speed by lighting" if rep.COMMANDED_SPEED in df.columns
                            else "Ground speed (stand-in for commanded speed) by lighting")
    return grouped_box_strip(d, "speed_mps", "lighting", "algorithm", ylabel, title)


def tost_figure(tests: Sequence[dict[str, Any]], metric: str, title: str, unit: str,
                scale_pct: bool) -> bytes:
    """Figures 7, 8: each TOST of ``metric`` (labels ``"<metric> <tier>"``) as its 90 %
    interval of M3 − CBV with the point difference, the equivalence region shaded. In
    percentage points (``× 100``) for an absolute bound, in % of the CBV mean when
    ``scale_pct``."""
    rows = [t for t in tests if t["label"].split()[-2:-1] == [metric]]
    fig, ax = plt.subplots(figsize=(6.4, 0.6 + 0.55 * max(1, len(rows))))
    for i, t in enumerate(rows):
        k = 100.0 / t["ref_mean"] if scale_pct else 100.0
        lo, hi = t["low"] * k, t["upp"] * k
        ax.fill_betweenx([i - 0.35, i + 0.35], lo, hi, color="#9bd39b", alpha=0.5,
                         label="equivalence region" if i == 0 else None)
        col = "#1a7f1a" if t["equivalent"] else "#b22222"
        ax.plot([t["ci_lo"] * k, t["ci_hi"] * k], [i, i], color=col, lw=2.5)
        ax.plot([t["diff"] * k], [i], "o", color=col)
        ax.annotate(f"p = {t['p']:.3g}", (1.01, i), xycoords=("axes fraction", "data"),
                    fontsize=8, va="center")
    ax.axvline(0, color="#555", lw=0.8)
    ax.set_yticks(range(len(rows)), [rep.light_label(t["label"].split()[-1]) for t in rows])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.invert_yaxis()
    ax.set_xlabel(f"M3 − CBV ({unit}): point difference and 90 % CI")
    ax.set_title(title)
    if rows:
        ax.plot([], [], color="#b22222", lw=2.5, label="not shown equivalent")
        ax.plot([], [], color="#1a7f1a", lw=2.5, label="equivalent (p < α)")
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncols=3)
    else:
        ax.text(0.5, 0.5, "no TOST could be computed", transform=ax.transAxes, ha="center")
    return png_bytes(fig)


def disagreement_figure(df: pd.DataFrame) -> bytes:
    """Figure 9: mean command disagreement by lighting tier, one bar per algorithm with its
    95 % t interval."""
    d = df[df["status"] == "ok"].copy()
    d["command_disagreement"] = pd.to_numeric(d["command_disagreement"], errors="coerce")
    d = d[np.isfinite(d["command_disagreement"])]
    tiers, algs = _levels(d["lighting"], "lighting"), _levels(d["algorithm"], "algorithm")
    fig, ax = plt.subplots(figsize=(min(14.0, max(6.0, 0.6 * len(tiers) * len(algs))), 4.0))
    width = 0.8 / max(1, len(algs))
    for j, a in enumerate(algs):
        xs, ms, errs = [], [], []
        for i, t in enumerate(tiers):
            v = d.loc[(d["algorithm"] == a) & (d["lighting"] == t),
                      "command_disagreement"].to_numpy(np.float64)
            if v.size == 0:
                continue
            m, _, hi = rep.mean_ci(v)
            xs.append(i - 0.4 + width * (j + 0.5))
            ms.append(m)
            errs.append(0.0 if not np.isfinite(hi) else hi - m)
        ax.bar(xs, ms, width * 0.9, yerr=errs, capsize=3, color=_CYCLE[j % len(_CYCLE)],
               label=rep.alg_label(a))
    ax.set_xticks(range(len(tiers)), [rep.light_label(t) for t in tiers])
    ax.set_ylabel("mean command disagreement (ℓ2)")
    ax.set_title("Figure 9. Mean command disagreement by lighting (95 % CI)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncols=min(len(algs), 8), loc="upper center",
              bbox_to_anchor=(0.5, -0.1))
    return png_bytes(fig)


def validity_figure(pv: Sequence[stats.PredictiveValidity], df: pd.DataFrame) -> bytes:
    """Figure 10: the ROC curves over all tiers of each early predictor (oriented so that
    larger = more traversable, :data:`stats.PREDICTORS`), then ROC AUC (against success)
    and R² (against traversal time of the successes) per lighting tier and overall."""
    scopes = list(dict.fromkeys(v.scope for v in pv))
    preds = list(dict.fromkeys(v.predictor for v in pv))
    sign = {c: sg for c, sg, _ in stats.PREDICTORS}
    short = {"tt_early_m": "TT (25 %)", "contact_rate_early_hz": "−contact rate (25 %)",
             "dwell_early_frac": "−dwell fraction (25 %)"}
    by = {(v.scope, v.predictor): v for v in pv}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), width_ratios=(1, 1.3, 1.3))
    ok = df[df["status"] == "ok"]
    succ = ok["success"].map(lambda v: str(v).strip().lower() in ("true", "1", "1.0"))
    ax = axes[0]
    for j, p in enumerate(preds):
        x = sign.get(p, 1) * pd.to_numeric(ok[p], errors="coerce").to_numpy(np.float64)
        try:
            fpr, tpr = stats.roc_curve(x, succ.to_numpy(bool))
        except ValueError:
            continue
        a = by[("all", p)].auc if ("all", p) in by else np.nan
        ax.plot(fpr, tpr, color=_CYCLE[j], lw=1.8, label=f"{short.get(p, p)}: AUC {a:.2f}")
    ax.plot([0, 1], [0, 1], color="#555", ls="--", lw=0.8)
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("true-positive rate (success)")
    ax.set_title("ROC, all tiers", fontsize=10)
    ax.set_aspect("equal")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower right")
    else:
        ax.text(0.5, 0.6, "no ROC: every trial\nsucceeded or every one failed",
                ha="center", fontsize=8, transform=ax.transAxes)
    width = 0.8 / max(1, len(preds))
    for ax, attr, ylabel in ((axes[1], "auc", "ROC AUC vs success"),
                             (axes[2], "r2", "R² vs traversal time (successes)")):
        for j, p in enumerate(preds):
            xs = [i - 0.4 + width * (j + 0.5) for i in range(len(scopes))]
            ys = [getattr(by[(s, p)], attr) if (s, p) in by else np.nan for s in scopes]
            ax.bar(xs, np.nan_to_num(ys, nan=0.0), width * 0.9, color=_CYCLE[j],
                   label=short.get(p, p))
            for x, y in zip(xs, ys, strict=True):
                if not np.isfinite(y):
                    ax.text(x, 0.02, "n/a", rotation=90, fontsize=7, ha="center")
        ax.set_xticks(range(len(scopes)),
                      [rep.light_label(s) if s != "all" else "All" for s in scopes])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[1].axhline(0.5, color="#555", ls="--", lw=0.8)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncols=len(preds), fontsize=8,
               bbox_to_anchor=(0.62, -0.06))
    fig.suptitle("Figure 10. Predictive validity of Tactile Traversability (early = first "
                 "25 % of the time limit; dashed: chance)")
    return png_bytes(fig)


def draw_figures(res: rep.Results, report: rep.Report) -> dict[str, bytes]:
    """Every figure the results allow, by key of :data:`report.FIGURES` (Figure 10 only when
    some predictor column exists)."""
    df = res.rows
    tests = (report.analysis.get("tost_m3_cbv") or {}).get("tests", [])
    out = {
        "fig5": rate_of_advance_figure(df),
        "fig6": speed_figure(df),
        "fig7": tost_figure(tests, "cpu_share", "Figure 7. TOST: CPU overhead (±2 pp)",
                            "percentage points of CPU share", False),
        "fig8": tost_figure(tests, "wall_time", "Figure 8. TOST: wall-time overhead (±5 %)",
                            "% of the CBV mean wall time", True),
        "fig9": disagreement_figure(df),
    }
    pv = stats.predictive_validity(df)
    if pv:
        out["fig10"] = validity_figure(pv, df)
    return out


@dataclass(frozen=True, slots=True)
class Written:
    """The files a report run wrote: the report and the figures."""

    report: Path
    figures: tuple[Path, ...]


def write_report(folder: str | Path, fmt: str = "md", out: str | Path | None = None
                 ) -> Written:
    """Write the report of the campaign in ``folder`` into ``out`` (default
    ``folder/report``): ``report.md`` or ``report.html`` and the figure PNGs beside it.
    Everything is computed and drawn before the first file is written; each file is
    written atomically, the report last; a figure file of an earlier report that this one
    does not draw (Figure 10 without TT columns) is then removed. Raises InputError for a
    bad ``fmt`` or bad results (:func:`report.load_results`), before anything is written."""
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt!r}: must be one of {', '.join(FORMATS)}")
    res = rep.load_results(folder)
    out_dir = Path(out) if out is not None else Path(folder) / "report"
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a folder")
    report = rep.build_report(res)
    pngs = draw_figures(res, report)
    report = rep.with_figures(report, tuple(pngs))
    text = rep.render_markdown(report) if fmt == "md" else rep.render_html(report)
    paths = []
    for key, data in pngs.items():
        p = out_dir / rep.FIGURES[key][0]
        write_bytes(p, data)
        paths.append(p)
    target = out_dir / f"report.{fmt}"
    write_text(target, text)
    for key, (name, _) in rep.FIGURES.items():  # a figure of an earlier report, not drawn now
        if key not in pngs:
            (out_dir / name).unlink(missing_ok=True)
    return Written(target, tuple(paths))
