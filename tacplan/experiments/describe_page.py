"""The description's page (issue 8): what :func:`tacplan.experiments.describe.describe`
found, as blocks of text, tables and figures, rendered as Markdown or self-contained HTML.

Pure: it reads a :class:`~tacplan.experiments.describe.Description` and the names of the
figures drawn for it, and returns text; nothing here computes a measure or draws.
"""

from __future__ import annotations

import math
from pathlib import Path

from tacplan.experiments.describe import TERRAIN_CLASSES, Description


def _f(x: float | None, fmt: str = ".2f", unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{format(x, fmt)}{unit}"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def page_blocks(desc: Description, figures: dict[str, str]) -> list[tuple]:
    """The page as blocks ``("h", level, text)``, ``("p", text)``, ``("table", header,
    rows)``, ``("img", caption, figure key)``; ``figures`` maps figure keys to files."""
    b: list[tuple] = [("h", 1, f"Description of the space — {Path(desc.source).name}")]
    intro = (f"Source `{desc.source}`; all positions in metres in the odometry frame (the "
             f"map's frame), cells of {desc.resolution_m:g} m.")
    if desc.course:
        intro += f" Compared with the true course **{desc.course}**."
    b.append(("p", intro))
    for n in desc.notes:
        b.append(("p", f"Note: {n}."))
    b.append(("h", 2, "The learned map and the route"))
    if "map" in figures:
        b.append(("img", "Learned map (free white, occupied black, unknown grey; shade = "
                         "confidence |2p−1|) with the route, and the tactile memory M.",
                  "map"))
    r = desc.route
    rows = [["route length (odometry)", _f(desc.route_length_m, ".2f", " m")],
            ["known area (free + occupied)", _f(desc.known_area_m2, ".2f", " m²")],
            ["touch-confirmed free area", _f(desc.free_area_m2, ".2f", " m²")],
            ["swept area (any negative evidence)", _f(desc.swept_area_m2, ".2f", " m²")],
            ["cells free / occupied / unknown",
             f"{desc.cells['free']} / {desc.cells['occupied']} / {desc.cells['unknown']}"]]
    if len(r):
        rows.insert(1, ["duration", _f(float(r[-1, 0] - r[0, 0]), ".1f", " s")])
        rows.insert(2, ["start → end", f"({r[0, 1]:.2f}, {r[0, 2]:.2f}) → "
                                        f"({r[-1, 1]:.2f}, {r[-1, 2]:.2f})"])
    if desc.egress_reached is not None:
        rows.append(["egress reached", "yes" if desc.egress_reached else "no"])
    b.append(("table", ["quantity", "value"], rows))
    p = desc.params
    b.append(("h", 2, "Obstacles found"))
    n_frag = sum(o.fragments for o in desc.obstacles)
    what = (f"{n_frag} touched fragments (8-connected components of occupied cells with at "
            f"least {p.min_obstacle_cells} cells); fragments closer than {p.merge_gap_m:g} m "
            f"to each other are one obstacle (the robot cannot pass between them)"
            if p.merge_gap_m > 0 else
            f"8-connected components of occupied cells with at least "
            f"{p.min_obstacle_cells} cells")
    b.append(("p", f"{len(desc.obstacles)} obstacles: {what}."))
    if "overview" in figures:
        b.append(("img", "Obstacles (their fragments' extent boxes, dashed: the obstacle "
                         "they make up; red = no true geometry near), narrow "
                         "passages (narrowest points), frontiers and the shortest path.",
                  "overview"))
    if desc.obstacles:
        b.append(("table", ["id", "fragments", "cells", "area m²", "centroid (x, y)",
                            "bbox x0, y0, x1, y1"],
                  [[str(o.id), str(o.fragments), str(o.cells), f"{o.area_m2:.4f}",
                    f"({o.centroid_m[0]:.2f}, {o.centroid_m[1]:.2f})",
                    ", ".join(f"{v:.2f}" for v in o.bbox_m)] for o in desc.obstacles]))
    b.append(("h", 2, "Narrow passages"))
    b.append(("p", f"Free gaps between obstacles on opposite sides narrower than "
                   f"{p.narrow_width_m:g} m (tight: below {p.tight_width_m:g} m) and at least "
                   f"{p.min_passage_m:g} m long, at their narrowest point; measured only "
                   "where both sides were touched."))
    if desc.passages:
        b.append(("table", ["id", "x, y", "width m", "length m", "tight"],
                  [[str(q.id), f"{q.x_m:.2f}, {q.y_m:.2f}", f"{q.width_m:.3f}",
                    f"{q.length_m:.3f}", "yes" if q.tight else ""] for q in desc.passages]))
    else:
        b.append(("p", "None found."))
    sp = desc.path
    b.append(("h", 2, "Shortest path on the learned map"))
    if sp.length_m is not None:
        b.append(("p", f"From the entry ({sp.start_m[0]:.2f}, {sp.start_m[1]:.2f}) to the "
                       f"{sp.target} ({sp.goal_m[0]:.2f}, {sp.goal_m[1]:.2f}): "
                       f"**{sp.length_m:.2f} m** (A*, obstacles inflated by "
                       f"{p.inflation_m:g} m, unknown cells {sp.unknown})."
                       + (f" {sp.note}." if sp.note else "")))
    else:
        b.append(("p", f"No path ({sp.status}). {sp.note}"))
    b.append(("h", 2, "Unexplored frontiers"))
    if desc.frontiers:
        b.append(("table", ["x, y", "cells", "path m", "gain m²", "score"],
                  [[f"{q.x_m:.2f}, {q.y_m:.2f}", str(q.cells), _f(q.distance_m),
                    f"{q.gain_m2:.3f}", f"{q.score:.3f}"] for q in desc.frontiers[:20]]))
        if len(desc.frontiers) > 20:
            b.append(("p", f"… and {len(desc.frontiers) - 20} more (describe.json)."))
    else:
        b.append(("p", "None reachable from the last position."))
    b.append(("h", 2, "Terrain classes met"))
    t = desc.terrain
    if t is None:
        b.append(("p", "No τ̂ in the input (a map file, or a log without /rays)."))
    else:
        b.append(("p", f"τ̂ ahead (mean over ±{math.degrees(p.terrain_ahead_rad):.0f}°): "
                       f"smooth < {t.bounds[0]:g} ≤ moderate < {t.bounds[1]:g} ≤ rough. "
                       "τ̂ is normalised across the rays of each tick: it ranks directions."))
        if "terrain" in figures:
            b.append(("img", "The route coloured by terrain class.", "terrain"))
        kinds = sorted({k for row in t.true_kinds.values() for k in row})
        header = ["class", "distance m", "ticks"] + [f"true {k} m" for k in kinds]
        b.append(("table", header,
                  [[n, f"{t.distance_m[n]:.2f}", str(t.ticks[n])]
                   + [f"{t.true_kinds.get(n, {}).get(k, 0.0):.2f}" for k in kinds]
                   for n in TERRAIN_CLASSES]))
    c = desc.comparison
    if c is not None:
        b.append(("h", 2, f"Against the true course {c.course}"))
        b.append(("p", "The learned map is aligned to the course frame by the start offset "
                       f"(dx, dy, dθ) = ({c.transform[0]:.3f} m, {c.transform[1]:.3f} m, "
                       f"{math.degrees(c.transform[2]):.2f}°). **Odometry drift is not "
                       f"corrected**: the final odometry-vs-true position error is "
                       f"{_f(c.final_error_m, '.3f', ' m')}."))
        if "comparison" in figures:
            b.append(("img", "Known cells by agreement with the truth.", "comparison"))
        co = c.confusion
        b.append(("p", f"Map accuracy on the {sum(map(sum, (v.values() for v in co.values())))}"
                       f" known cells (touched or swept): agreement **{_pct(c.agreement)}**."))
        b.append(("table", ["truth \\ learned", "occupied", "free", "recall"],
                  [["occupied", str(co["occupied"]["occupied"]), str(co["occupied"]["free"]),
                    _pct(c.recall["occupied"])],
                   ["free", str(co["free"]["occupied"]), str(co["free"]["free"]),
                    _pct(c.recall["free"])],
                   ["precision", _pct(c.precision["occupied"]), _pct(c.precision["free"]),
                    ""]]))
        b.append(("p", f"Learned occupied cells within {c.tolerance_m:g} m of true geometry: "
                       f"{_pct(c.occupied_within_tol)}."))
        if c.drift_free is not None:
            df = c.drift_free
            b.append(("p", "Without odometry drift (the same touches placed at the true "
                           f"poses, {df['known']} known cells): agreement "
                           f"{_pct(df['agreement'])}, occupied recall "
                           f"{_pct(df['recall']['occupied'])} and precision "
                           f"{_pct(df['precision']['occupied'])} — the difference from the "
                           "table above is what drift costs."))
        n_found = sum(o.found for o in c.true_obstacles)
        b.append(("p", f"True obstacles found (an occupied cell within {c.tolerance_m:g} m): "
                       f"{n_found} of {len(c.true_obstacles)} ({_pct(c.found_fraction)}); of "
                       f"those within touch of the true trajectory: "
                       f"{_pct(c.found_of_reached)}. False obstacles (no true geometry "
                       f"within {c.tolerance_m:g} m): {len(c.false_obstacles)}"
                       + (f" (ids {', '.join(map(str, c.false_obstacles))})."
                          if c.false_obstacles else ".")))
        b.append(("table", ["true obstacle", "kind", "nearest occupied cell m", "found",
                            "within reach"],
                  [[o.name, o.kind, _f(o.nearest_m, ".3f"), "yes" if o.found else "no",
                    "yes" if o.reached else "no"] for o in c.true_obstacles]))
    b.append(("h", 2, "Files"))
    b.append(("p", "describe.json (every number), map.npz (the contact map), map.yaml + "
                   "map.pgm (+ map_memory.pgm): the ROS map_server export."))
    return b


def render_markdown(blocks: list[tuple], figures: dict[str, str]) -> str:
    """The page as Markdown; images link the figure files."""
    out = []
    for blk in blocks:
        if blk[0] == "h":
            out.append("#" * blk[1] + " " + blk[2])
        elif blk[0] == "p":
            out.append(blk[1])
        elif blk[0] == "img":
            out.append(f"![{blk[1]}]({figures[blk[2]]})\n\n*{blk[1]}*")
        else:
            _, header, rows = blk
            lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            out.append("\n".join(lines))
    return "\n\n".join(out) + "\n"


def render_html(blocks: list[tuple], images: dict[str, bytes]) -> str:
    """The page as one self-contained HTML file (figures embedded as base64 PNG)."""
    import base64
    import html
    import re

    def inline(text: str) -> str:
        t = html.escape(text)
        t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", t)

    body = []
    for blk in blocks:
        if blk[0] == "h":
            body.append(f"<h{blk[1]}>{inline(blk[2])}</h{blk[1]}>")
        elif blk[0] == "p":
            body.append(f"<p>{inline(blk[1])}</p>")
        elif blk[0] == "img":
            data = base64.b64encode(images[blk[2]]).decode()
            body.append(f'<figure><img alt="{html.escape(blk[1])}" '
                        f'src="data:image/png;base64,{data}"><figcaption>{inline(blk[1])}'
                        "</figcaption></figure>")
        else:
            _, header, rows = blk
            th = "".join(f"<th>{inline(h)}</th>" for h in header)
            trs = "".join("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>"
                          for r in rows)
            body.append(f"<table><tr>{th}</tr>{trs}</table>")
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
             "padding:2px 6px;font-size:90%}img{max-width:100%}figcaption{font-size:85%;"
             "color:#555}")
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>Description of "
            "the space</title><style>" + style + "</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
