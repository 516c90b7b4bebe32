"""The figure of a run on a robot (``tacplan run --robot eleven --png``): the odometry
trajectory over the map the robot learned, in the odometry frame (= the course frame at the
start pose), the course drawn where it would be if the robot was placed at its start pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tacplan.plot import _extent, draw_course, draw_state, plt, save_figure


def draw_robot_run(result, path: str | Path) -> None:
    """A robot run (``tacplan.experiments.robot_run.RobotRunResult``) written to ``path``:
    the odometry trajectory and the contacts on the learned occupancy (free white, unknown
    grey, occupied black) and memory, the course faintly for reference."""
    cmap = result.final_map
    fig, ax = plt.subplots(1, 1, figsize=(8, 7))
    draw_state(ax, cmap)
    mem = np.ma.masked_less_equal(cmap.memory, 1e-6)
    if mem.count():
        im = ax.imshow(mem, origin="lower", extent=_extent(cmap), cmap="inferno_r",
                       interpolation="nearest", alpha=0.9)
        fig.colorbar(im, ax=ax, shrink=0.6, label="memory M")
    ex = result.explore  # the explore task: no centre line, the egress instead
    draw_course(ax, result.course, route=ex is None)
    for line in ax.lines:  # the course is a reference here, not what the robot saw
        line.set_alpha(0.35)
    xy = result.odom_xy
    if len(xy):
        ax.plot(xy[:, 1], xy[:, 2], "-", color="#ff7f0e", lw=1.4, label="odometry")
        ax.plot(*xy[-1, 1:], "o", color="#d62728", ms=5, label=f"end: {result.end}")
    if len(cmap.contacts):
        ax.plot(cmap.contacts[:, 1], cmap.contacts[:, 2], "x", ms=3, color="#9467bd",
                label="contacts")
    x0, y0, x1, y1 = result.course.bounds
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.legend(loc="best", fontsize=7)
    m = result.metrics
    c = cmap.counts()
    if ex is None:
        how = f"{m.progress_m:.2f} m, {m.rate_of_advance_mps:.3f} m/s"
    else:
        how = (f"{m.distance_m:.2f} m, " + ("no egress" if ex.time_to_egress_s is None
                                             else f"egress in {ex.time_to_egress_s:.1f} s"))
    ax.set_title(f"{result.spec.task} · {result.spec.policy} on {result.spec.robot} "
                 f"(odometry frame): {'success' if m.success else 'fail'} ({result.end}), "
                 f"{how}\n"
                 f"learned map: {c['free']} free, {c['occupied']} occupied cells; "
                 f"{len(cmap.contacts)} contacts", fontsize=9)
    save_figure(fig, path)
