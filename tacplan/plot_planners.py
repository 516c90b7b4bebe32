"""Figures of global plans: the path over occupancy and memory (matplotlib; to be folded into
:mod:`tacplan.plot`, the one plotting module). Reads results, never drives a planner.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from tacplan.maps.contact_map import ContactMap
from tacplan.plot import draw_memory, draw_state, save_figure
from tacplan.types import PlanResult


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
