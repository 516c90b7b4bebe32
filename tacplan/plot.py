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
