"""Figures of ``tacplan compare`` and ``tacplan tune-mpc`` (to be folded into
:mod:`tacplan.plot`, the one matplotlib module). They draw recorded results, passed as plain
arrays, and write PNGs atomically through :func:`tacplan.plot.save_figure`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tacplan.plot import plt, save_figure


def draw_compare(seeds: Sequence[int], roa_a: Sequence[float], roa_b: Sequence[float],
                 label_a: str, label_b: str, tost: dict | None, path: str | Path,
                 title: str = "") -> None:
    """Left: per-seed rate of advance (m/s) of both arms, each seed's pair joined by a line.
    Right: the TOST picture — the paired mean difference A − B with its 90 % CI against the
    equivalence bounds ``(low, upp)`` (``tost`` a dict with ``diff``, ``ci_lo``, ``ci_hi``,
    ``low``, ``upp``, ``p``, ``equivalent``; None: no TOST panel content)."""
    a = np.asarray(roa_a, dtype=np.float64)
    b = np.asarray(roa_b, dtype=np.float64)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2),
                                 gridspec_kw={"width_ratios": [1.4, 1]})
    for xa, xb in zip(a, b, strict=True):
        ax.plot([0, 1], [xa, xb], color="#9e9e9e", lw=0.8, zorder=1)
    ax.scatter(np.zeros(a.size), a, color="#1f77b4", zorder=2, label=label_a)
    ax.scatter(np.ones(b.size), b, color="#d62728", zorder=2, label=label_b)
    for x, v, c in ((0, a, "#1f77b4"), (1, b, "#d62728")):
        if np.isfinite(v).any():
            ax.hlines(np.nanmean(v), x - 0.15, x + 0.15, color=c, lw=2.5, zorder=3)
    ax.set_xticks([0, 1], [label_a, label_b])
    ax.set_xlim(-0.5, 1.5)
    ax.set_ylabel("rate of advance [m/s]")
    ax.set_title(f"per seed ({len(seeds)} paired trials)")
    if tost is not None:
        lo, hi = tost["low"], tost["upp"]
        bx.axvspan(lo, hi, color="#2ca02c", alpha=0.15, label="equivalence bounds")
        bx.axvline(0.0, color="k", lw=0.6)
        bx.errorbar([tost["diff"]], [0], xerr=[[tost["diff"] - tost["ci_lo"]],
                                              [tost["ci_hi"] - tost["diff"]]],
                    fmt="o", color="k", capsize=6, label="mean diff, 90 % CI")
        span = max(abs(lo), abs(hi), abs(tost["ci_lo"]), abs(tost["ci_hi"])) * 1.3
        bx.set_xlim(-span, span)
        verdict = "equivalent" if tost["equivalent"] else "not shown equivalent"
        bx.set_title(f"TOST p = {tost['p']:.3g}: {verdict}")
        bx.legend(loc="upper left", fontsize=8)
    else:
        bx.text(0.5, 0.5, "no TOST", ha="center", va="center", transform=bx.transAxes)
    bx.set_yticks([])
    bx.locator_params(axis="x", nbins=5)
    bx.set_xlabel(f"rate of advance {label_a} − {label_b} [m/s]")
    if title:
        fig.suptitle(title)
    save_figure(fig, path)


def draw_pareto(labels: Sequence[str], roa_mps: Sequence[float],
                contacts_per_m: Sequence[float], on_front: Sequence[bool],
                best: int | None, path: str | Path, title: str = "") -> None:
    """Scatter of rate of advance (m/s) against contacts per metre for each (N, dt), the
    Pareto front highlighted and joined, each point labelled (coincident points in one
    label), the chosen one circled."""
    r = np.asarray(roa_mps, dtype=np.float64)
    c = np.asarray(contacts_per_m, dtype=np.float64)
    f = np.asarray(on_front, dtype=bool)
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    ax.scatter(c[~f], r[~f], color="#9e9e9e", label="dominated", zorder=2)
    ax.scatter(c[f], r[f], color="#d62728", label="Pareto front", zorder=3)
    if f.any():
        order = np.argsort(c[f])
        ax.plot(c[f][order], r[f][order], color="#d62728", lw=1, zorder=2)
    ok = np.isfinite(c) & np.isfinite(r)
    # points within 1/200 of the axis span share one label (stacked lines)
    qx = max(float(np.ptp(c[ok])) if ok.any() else 0.0, 1e-9) / 200
    qy = max(float(np.ptp(r[ok])) if ok.any() else 0.0, 1e-9) / 200
    groups: dict[tuple[int, int], tuple[float, float, list[str]]] = {}
    for lab, x, y, good in zip(labels, c, r, ok, strict=True):
        if good:
            groups.setdefault((round(x / qx), round(y / qy)), (x, y, []))[2].append(lab)
    for x, y, labs in groups.values():
        ax.annotate("\n".join(labs), (x, y), textcoords="offset points", xytext=(5, 4),
                    fontsize=7, va="bottom")
    if best is not None:
        ax.scatter([c[best]], [r[best]], s=220, facecolors="none", edgecolors="k", lw=1.5,
                   label=f"chosen {labels[best]}", zorder=4)
    ax.set_xlabel("contacts per metre [1/m]  (lower is better)")
    ax.set_ylabel("rate of advance [m/s]  (higher is better)")
    ax.legend(fontsize=8)
    ax.set_title(title or "MPC gate (N, dt)")
    save_figure(fig, path)
