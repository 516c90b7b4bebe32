"""Figures of the space description (``tacplan describe``): they read a
:class:`tacplan.experiments.describe.Description` and its map, and compute nothing.

Every figure is cropped to what is known (the known cells, the route and, in simulation,
the course) and drawn in the odometry frame (the map's frame), written atomically as PNG.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Rectangle

from tacplan.experiments.describe import (
    TERRAIN_CLASSES,
    Description,
    invert_points,
    terrain_class,
)
from tacplan.maps.contact_map import ContactMap
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.plot import _extent, save_figure

_TERRAIN_COLOURS = ("#2ca02c", "#ff7f0e", "#d62728")


def _crop(ax: plt.Axes, cmap: ContactMap, desc: Description, course=None) -> None:
    g = cmap.geometry
    st = cmap.state()
    iy, ix = np.nonzero(st != UNKNOWN)
    xs, ys = [], []
    if len(ix):
        cx, cy = g.cell_centre(ix, iy)
        xs += [cx.min(), cx.max()]
        ys += [cy.min(), cy.max()]
    if len(desc.route):
        xs += [desc.route[:, 1].min(), desc.route[:, 1].max()]
        ys += [desc.route[:, 2].min(), desc.route[:, 2].max()]
    if course is not None and desc.comparison is not None:
        x0, y0, x1, y1 = course.bounds
        pts = invert_points(desc.comparison.transform,
                            np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]))
        xs += [pts[:, 0].min(), pts[:, 0].max()]
        ys += [pts[:, 1].min(), pts[:, 1].max()]
    if not xs:
        return
    m = 0.3
    ax.set_xlim(min(xs) - m, max(xs) + m)
    ax.set_ylim(min(ys) - m, max(ys) + m)


def _state_rgb(cmap: ContactMap) -> np.ndarray:
    """RGB per cell: free white, occupied black, unknown mid grey, each faded toward the
    grey by its confidence ``|2p − 1|``."""
    st = cmap.state()
    conf = np.abs(2.0 * cmap.probability() - 1.0)
    grey = 0.62
    base = np.full(st.shape, grey)
    base[st == FREE] = grey + (1.0 - grey) * np.clip(0.35 + 0.65 * conf[st == FREE], 0, 1)
    base[st == OCCUPIED] = grey * (1.0 - np.clip(0.35 + 0.65 * conf[st == OCCUPIED], 0, 1))
    return np.repeat(base[..., None], 3, axis=2)


def _course_lines(ax: plt.Axes, course, desc: Description, **kw) -> None:
    if course is None or desc.comparison is None:
        return
    tf = desc.comparison.transform
    for w in course.walls:
        p = invert_points(tf, np.array([w.start, w.end], dtype=np.float64))
        ax.plot(p[:, 0], p[:, 1], "-", **kw)
    for ob in course.obstacles:
        if ob.kind == "circle":
            th = np.linspace(0, 2 * np.pi, 40)
            pts = np.column_stack([ob.centre[0] + ob.radius_m * np.cos(th),
                                   ob.centre[1] + ob.radius_m * np.sin(th)])
        else:
            pts = np.vstack([ob.points, ob.points[:1]])
        p = invert_points(tf, pts)
        ax.plot(p[:, 0], p[:, 1], "-", **kw)
    for poly, colour in ((course.entry, "#2ca02c"), (course.egress, "#d62728")):
        if poly is not None:
            p = invert_points(tf, np.vstack([poly, poly[:1]]))
            ax.plot(p[:, 0], p[:, 1], "--", color=colour, lw=1.0)


def draw_learned_map(cmap: ContactMap, desc: Description, path: str | Path,
                     course=None) -> None:
    """The learned map (state shaded by confidence, route on top) beside the memory."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 6))
    a.imshow(_state_rgb(cmap), origin="lower", extent=_extent(cmap), interpolation="nearest")
    if len(desc.route):
        a.plot(desc.route[:, 1], desc.route[:, 2], "-", color="#1f77b4", lw=1.0,
               label=f"route (odometry) {desc.route_length_m:.2f} m")
        a.plot(*desc.route[0, 1:3], "o", color="#2ca02c", ms=6, label="start")
        a.plot(*desc.route[-1, 1:3], "s", color="#d62728", ms=6, label="end")
        a.legend(loc="lower left", fontsize=7, framealpha=0.8)
    c = desc.cells
    a.set_title(f"learned map: {c['free']} free, {c['occupied']} occupied cells "
                f"(shade = confidence |2p−1|)", fontsize=9)
    m = np.ma.masked_less_equal(cmap.memory, 1e-9)
    b.set_facecolor("#f4f4f4")
    im = b.imshow(m, origin="lower", extent=_extent(cmap), cmap="inferno_r",
                  interpolation="nearest")
    fig.colorbar(im, ax=b, shrink=0.7, label="memory M")
    b.set_title(f"memory at t = {cmap.time_s:.1f} s (T½ {cmap.half_life_s:g} s): recent, "
                "repeated touch", fontsize=9)
    for ax in (a, b):
        _crop(ax, cmap, desc, course)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m] (odom)")
    a.set_ylabel("y [m] (odom)")
    save_figure(fig, path)


def draw_overview(cmap: ContactMap, desc: Description, path: str | Path,
                  course=None) -> None:
    """Obstacles (their fragments' boxes, dashed: the obstacle they make up; ids), narrow
    passages (widths), frontiers, the shortest path."""
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(cmap.state() + 1, origin="lower", extent=_extent(cmap),
              cmap=ListedColormap(["#bdbdbd", "#ffffff", "#111111"]), vmin=0, vmax=2,
              interpolation="nearest")
    _course_lines(ax, course, desc, color="#1f77b4", lw=0.6, alpha=0.4)
    for o in desc.obstacles:
        false = desc.comparison is not None and o.id in desc.comparison.false_obstacles
        for x0, y0, x1, y1 in o.parts_m or (o.bbox_m,):  # each touched fragment's extent
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False,
                                   ec="#d62728" if false else "#9467bd",
                                   lw=1.4 if false else 0.8))
        x0, y0, x1, y1 = o.bbox_m
        if o.fragments > 1:  # the obstacle they make up
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="#9467bd",
                                   lw=0.6, ls="--", alpha=0.7))
        ax.text(x1, y1, str(o.id), fontsize=6, color="#9467bd")
    for p in desc.passages:
        ax.plot(p.x_m, p.y_m, "D", ms=5, color="#d62728" if p.tight else "#ff7f0e")
        ax.text(p.x_m, p.y_m, f" {p.width_m:.2f} m", fontsize=6, color="#a0400e")
    if desc.frontiers:
        f = np.array([(q.x_m, q.y_m) for q in desc.frontiers])
        ax.plot(f[:, 0], f[:, 1], "^", ms=5, color="#17becf", label="frontiers")
    sp = desc.path
    if sp.points:
        pts = np.asarray(sp.points)
        ax.plot(pts[:, 0], pts[:, 1], "-", color="#2ca02c", lw=1.8,
                label=f"shortest path to {sp.target} ({sp.length_m:.2f} m, unknown "
                      f"{sp.unknown})")
    if len(desc.route):
        ax.plot(desc.route[:, 1], desc.route[:, 2], ":", color="#1f77b4", lw=0.8,
                label="route")
    ax.plot([], [], "D", color="#ff7f0e", label="narrow passage (narrowest point)")
    ax.plot([], [], "s", mfc="none", color="#9467bd", label="touched fragment")
    ax.plot([], [], "--", color="#9467bd", lw=0.6, label="obstacle (its fragments)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    ax.set_title(desc.found(), fontsize=9)
    _crop(ax, cmap, desc, course)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m] (odom)")
    save_figure(fig, path)


def draw_terrain(cmap: ContactMap, desc: Description, path: str | Path,
                 course=None) -> None:
    """The route coloured by the terrain class of τ̂ ahead."""
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(cmap.state() + 1, origin="lower", extent=_extent(cmap),
              cmap=ListedColormap(["#e0e0e0", "#ffffff", "#555555"]), vmin=0, vmax=2,
              interpolation="nearest")
    tr = desc.terrain_track
    if len(tr) and desc.terrain is not None:
        cls = terrain_class(tr[:, 2], desc.terrain.bounds)
        for i, name in enumerate(TERRAIN_CLASSES):
            sel = cls == i
            ax.plot(tr[sel, 0], tr[sel, 1], ".", ms=2.5, color=_TERRAIN_COLOURS[i],
                    label=f"{name}: {desc.terrain.distance_m[name]:.2f} m")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    _course_lines(ax, course, desc, color="#1f77b4", lw=0.6, alpha=0.4)
    ax.set_title("terrain classes met (τ̂ ahead)", fontsize=9)
    _crop(ax, cmap, desc, course)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m] (odom)")
    save_figure(fig, path)


def draw_comparison(cmap: ContactMap, desc: Description, path: str | Path,
                    course=None) -> None:
    """Known cells coloured by agreement with the true course; true geometry on top."""
    if desc.truth is None or desc.comparison is None:
        raise ValueError("draw_comparison needs a description with a true course")
    st = cmap.state()
    t = desc.truth
    code = np.zeros(st.shape, dtype=np.int8)  # 0 unknown
    code[(st == FREE) & ~t] = 1
    code[(st == OCCUPIED) & t] = 2
    code[(st == OCCUPIED) & ~t] = 3
    code[(st == FREE) & t] = 4
    colours = ListedColormap(["#f0f0f0", "#c7e9c0", "#006d2c", "#d62728", "#ff7f0e"])
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(code, origin="lower", extent=_extent(cmap), cmap=colours, vmin=0, vmax=4,
              interpolation="nearest")
    _course_lines(ax, course, desc, color="#1f77b4", lw=0.8, alpha=0.8)
    for i, lab in enumerate(("unknown", "free, truly free", "occupied, truly occupied",
                             "occupied, truly free", "free, truly occupied")):
        ax.plot([], [], "s", color=colours(i), label=lab)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    c = desc.comparison
    ax.set_title(f"against {c.course}: agreement {100 * (c.agreement or 0):.1f} % of known "
                 f"cells; final odometry error {c.final_error_m or 0:.3f} m (not corrected)",
                 fontsize=9)
    _crop(ax, cmap, desc, course)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m] (odom)")
    save_figure(fig, path)
