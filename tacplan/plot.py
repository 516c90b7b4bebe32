"""Figures (the only module importing matplotlib). Plots read recorded data, never drive
algorithms; every figure is written atomically as PNG.
"""

from __future__ import annotations

import io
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


def draw_course(ax: plt.Axes, course) -> None:
    """Walls, obstacles and the centre line of a simulator course (``tacplan.sim.Course``)."""
    for w in course.walls:
        ax.plot([w.start[0], w.end[0]], [w.start[1], w.end[1]], "-", color="#333333", lw=2)
    for ob in course.obstacles:
        if ob.kind == "circle":
            ax.add_patch(plt.Circle(ob.centre, ob.radius_m, color="#555555", alpha=0.8))
        else:
            ax.fill(ob.points[:, 0], ob.points[:, 1], color="#555555", alpha=0.8)
    cl = course.route.centre_line
    if course.route.closed:
        cl = np.vstack([cl, cl[:1]])
    ax.plot(cl[:, 0], cl[:, 1], "--", color="#2ca02c", lw=0.8, alpha=0.7, label="centre line")
    ax.set_aspect("equal")


def draw_trial(result, path: str | Path) -> None:
    """A trial (``tacplan.experiments.trial.TrialResult``): the true trajectory (and the
    odometry's) over the course, beside the final memory and occupancy the robot built."""
    cmap = result.final_map
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 7))
    draw_course(a, result.course)
    if len(result.true_xy):
        a.plot(result.true_xy[:, 1], result.true_xy[:, 2], "-", color="#1f77b4", lw=1.2,
               label="true path")
        a.plot(result.odom_xy[:, 1], result.odom_xy[:, 2], ":", color="#ff7f0e", lw=1.0,
               label="odometry")
        a.plot(*result.true_xy[-1, 1:], "o", color="#d62728", ms=5, label=f"end: {result.end}")
    if len(cmap.contacts):
        a.plot(cmap.contacts[:, 1], cmap.contacts[:, 2], "x", ms=3, color="#9467bd",
               label="contacts (odom frame)")
    a.legend(loc="upper right", fontsize=7)
    m = result.metrics
    s = result.spec
    a.set_title(f"{s.policy} · {s.lighting} · seed {s.seed}: {'success' if m.success else 'fail'}"
                f", {m.repetitions} rep, {m.rate_of_advance_mps:.3f} m/s", fontsize=9)
    draw_memory(b, cmap, fig)
    st = cmap.state()
    x0, y0, x1, y1 = cmap.geometry.bounds
    b.contour(np.linspace(x0, x1, st.shape[1]), np.linspace(y0, y1, st.shape[0]),
              (st == 1).astype(float), levels=[0.5], colors="#1f77b4", linewidths=0.6)
    b.set_title("final memory (colour) and occupied cells (blue outline)", fontsize=9)
    save_figure(fig, path)
