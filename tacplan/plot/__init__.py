"""Figures (the only module importing matplotlib). Plots read recorded data, never drive
algorithms; every figure is written atomically as PNG.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from tacplan.atomic import write_bytes
from tacplan.maps.contact_map import ContactMap
from tacplan.types import PlanResult

# unknown (-1) grey, free (0) white, occupied (1) black
_STATE_CMAP = ListedColormap(["#9e9e9e", "#ffffff", "#111111"])


def save_figure(fig: plt.Figure, path: str | Path) -> None:
    """Render ``fig`` to PNG bytes and write them atomically; closes the figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    write_bytes(path, buf.getvalue())


def _extent(cmap: ContactMap) -> list[float]:
    x0, y0, x1, y1 = cmap.geometry.bounds
    return [x0, x1, y0, y1]


def draw_state(ax: plt.Axes, cmap: ContactMap) -> None:
    """Occupancy state (free / occupied / unknown) in world coordinates."""
    ax.imshow(cmap.state() + 1, origin="lower", extent=_extent(cmap), cmap=_STATE_CMAP,
              vmin=0, vmax=2, interpolation="nearest")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")


def draw_memory(ax: plt.Axes, cmap: ContactMap, fig: plt.Figure) -> None:
    """The memory field M with a colour bar."""
    m = np.ma.masked_less_equal(cmap.memory, 0.0)
    ax.set_facecolor("#f4f4f4")
    im = ax.imshow(m, origin="lower", extent=_extent(cmap), cmap="inferno_r",
                   interpolation="nearest")
    fig.colorbar(im, ax=ax, shrink=0.8, label="M (memory units)")
    ax.set_xlabel("x [m]")
    ax.set_aspect("equal")


def draw_contact_map(cmap: ContactMap, path: str | Path, title: str = "") -> None:
    """Occupancy and memory side by side, contacts marked, written to ``path``."""
    g = cmap.geometry
    aspect = g.ny / max(g.nx, 1)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, max(3.0, min(9.0, 5.0 * aspect))))
    draw_state(a, cmap)
    c = cmap.counts()
    a.set_title(f"occupancy: {c['occupied']} occupied, {c['free']} free, "
                f"{c['unknown']} unknown", fontsize=9)
    draw_memory(b, cmap, fig)
    if len(cmap.contacts):
        b.plot(cmap.contacts[:, 1], cmap.contacts[:, 2], ".", ms=2, color="#1f77b4",
               alpha=0.4, label="contacts")
        b.legend(loc="upper right", fontsize=8)
    b.set_title(f"memory at t = {cmap.time_s:.2f} s (T½ = {cmap.half_life_s:g} s)",
                fontsize=9)
    if title:
        fig.suptitle(title)
    save_figure(fig, path)


def draw_plan(cmap: ContactMap, result: PlanResult, out_path: str | Path,
              start_xy: tuple[float, float] | None = None,
              goal_xy: tuple[float, float] | None = None, title: str = "") -> None:
    """Occupancy (left) and memory (right) with the planned path, start and goal marked,
    written atomically as PNG to ``out_path``. A result without a path shows its status."""
    g = cmap.geometry
    aspect = g.ny / max(g.nx, 1)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, max(3.0, min(9.0, 5.0 * aspect))))
    draw_state(a, cmap)
    draw_memory(b, cmap, fig)
    for ax in (a, b):
        if result.path is not None and len(result.path):
            p = result.path.points
            ax.plot(p[:, 0], p[:, 1], "-", lw=1.6, color="#1f77b4", label="path")
        if start_xy is not None:
            ax.plot(*start_xy, "o", ms=6, color="#2ca02c", label="start")
        if goal_xy is not None:
            ax.plot(*goal_xy, "*", ms=9, color="#d62728", label="goal")
    a.legend(loc="upper right", fontsize=8)
    if result.path is not None:
        a.set_title(f"{result.status.value}: cost {result.cost:.3f}, "
                    f"length {result.length_m:.3f} m", fontsize=9)
    else:
        a.set_title(f"{result.status.value}: no path", fontsize=9)
    b.set_title(f"memory at t = {cmap.time_s:.2f} s", fontsize=9)
    if title:
        fig.suptitle(title)
    save_figure(fig, out_path)


def draw_course(ax: plt.Axes, course, route: bool = True) -> None:
    """Walls, obstacles, the entry and egress regions (when the course has them) and, with
    ``route``, the centre line of a simulator course (``tacplan.sim.Course``)."""
    for w in course.walls:
        ax.plot([w.start[0], w.end[0]], [w.start[1], w.end[1]], "-", color="#333333", lw=2)
    for ob in course.obstacles:
        if ob.kind == "circle":
            ax.add_patch(plt.Circle(ob.centre, ob.radius_m, color="#555555", alpha=0.8))
        else:
            ax.fill(ob.points[:, 0], ob.points[:, 1], color="#555555", alpha=0.8)
    for poly, colour, name in ((course.entry, "#2ca02c", "entry"),
                               (course.egress, "#d62728", "egress")):
        if poly is not None:
            p = np.vstack([poly, poly[:1]])
            ax.plot(p[:, 0], p[:, 1], "--", color=colour, lw=1.0, label=name)
    if route:
        cl = course.route.centre_line
        if course.route.closed:
            cl = np.vstack([cl, cl[:1]])
        ax.plot(cl[:, 0], cl[:, 1], "--", color="#2ca02c", lw=0.8, alpha=0.7,
                label="centre line")
    ax.set_aspect("equal")


def draw_trial(result, path: str | Path) -> None:
    """A trial (``tacplan.experiments.trial.TrialResult``): the true trajectory (and the
    odometry's) over the course, beside the final memory and occupancy the robot built."""
    cmap = result.final_map
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 7))
    explore = hasattr(result.metrics, "time_to_egress_s")  # no centre line to follow
    draw_course(a, result.course, route=not explore)
    if len(result.true_xy):
        a.plot(result.true_xy[:, 1], result.true_xy[:, 2], "-", color="#1f77b4", lw=1.2,
               label="true path")
        a.plot(result.odom_xy[:, 1], result.odom_xy[:, 2], ":", color="#ff7f0e", lw=1.0,
               label="odometry")
        a.plot(*result.true_xy[-1, 1:], "o", color="#d62728", ms=5, label=f"end: {result.end}")
    if len(cmap.contacts):
        a.plot(cmap.contacts[:, 1], cmap.contacts[:, 2], "x", ms=3, color="#9467bd",
               label="contacts (odom frame)")
    a.legend(loc="best", fontsize=7)
    m = result.metrics
    s = result.spec
    egress_s = getattr(m, "time_to_egress_s", None)
    if explore:
        how = "no egress" if egress_s is None else f"egress in {egress_s:.1f} s"
    else:
        how = f"{m.repetitions} rep, {m.rate_of_advance_mps:.3f} m/s"
    a.set_title(f"{s.policy} · {s.lighting} · seed {s.seed}: "
                f"{'success' if m.success else 'fail'}, {how}", fontsize=9)
    # what the robot learned (odometry frame), cropped to the course: touch-confirmed
    # free (white), unknown (grey), occupied (black), memory on top; walls for reference
    draw_state(b, cmap)
    m = np.ma.masked_less_equal(cmap.memory, 1e-6)
    if m.count():
        im = b.imshow(m, origin="lower", extent=_extent(cmap), cmap="inferno_r",
                      interpolation="nearest", alpha=0.9)
        fig.colorbar(im, ax=b, shrink=0.6, label="memory M")
    for w in result.course.walls:
        b.plot([w.start[0], w.end[0]], [w.start[1], w.end[1]], "-", color="#1f77b4", lw=0.6,
               alpha=0.5)
    x0, y0, x1, y1 = result.course.bounds
    b.set_xlim(x0 - 0.3, x1 + 0.3)
    b.set_ylim(y0 - 0.3, y1 + 0.3)
    c = cmap.counts()
    b.set_title(f"learned map: {c['free']} free, {c['occupied']} occupied cells\n"
                f"{len(cmap.contacts)} contact samples", fontsize=9)
    save_figure(fig, path)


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
