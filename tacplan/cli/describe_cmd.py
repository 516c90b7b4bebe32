"""``tacplan describe LOG|MAP``: the description of the space for the operator (issue 8).

Writes into ``--out DIR`` (each file atomically): ``map.png``, ``overview.png``,
``terrain.png`` (with τ̂), ``comparison.png`` (with a true course), ``describe.json`` (every
number), ``describe.md`` or a self-contained ``describe.html``, the contact map
``map.npz`` and the ROS map_server export ``map.yaml`` + ``map.pgm`` (+ ``map_memory.pgm``).
The analysis is :mod:`tacplan.experiments.describe`; the figures :mod:`tacplan.plot.describe`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tacplan.atomic import write_text
from tacplan.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``describe``."""
    d = sub.add_parser("describe", help="describe the space a run learned (map, obstacles, "
                                        "passages, egress path, frontiers, terrain)")
    d.add_argument("input", metavar="LOG|MAP",
                   help="a run log (.mcap) or a contact map (.npz, ROS .yaml)")
    d.add_argument("--out", required=True, metavar="DIR", help="folder for the description")
    d.add_argument("--format", default="md", choices=("md", "html"),
                   help="the page: Markdown (default) or one self-contained HTML file")
    d.add_argument("--course", metavar="NAME|FILE",
                   help="the true course to compare with (default: the course named in the "
                        "log's/map's metadata when it is a shipped course)")
    d.add_argument("--json", action="store_true",
                   help="print describe.json's content on stdout")
    d.set_defaults(func=_describe)


def _describe(args: argparse.Namespace) -> int:
    from tacplan.experiments.describe import describe, load_input, resolve_course
    from tacplan.experiments.describe_page import page_blocks, render_html, render_markdown
    from tacplan.maps.contact_map import save_map
    from tacplan.maps.ros_map import save_ros_map
    from tacplan.plot import describe as figs

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    inp = load_input(args.input)
    course, note = resolve_course(inp.course_name, args.course)
    desc = describe(inp, course, notes=(note,))
    out.mkdir(parents=True, exist_ok=True)
    save_map(inp.cmap, out / "map.npz")
    save_ros_map(inp.cmap, out / "map.yaml")
    figures = {"map": "map.png", "overview": "overview.png"}
    figs.draw_learned_map(inp.cmap, desc, out / "map.png", course)
    figs.draw_overview(inp.cmap, desc, out / "overview.png", course)
    if desc.terrain is not None:
        figs.draw_terrain(inp.cmap, desc, out / "terrain.png", course)
        figures["terrain"] = "terrain.png"
    if desc.comparison is not None:
        figs.draw_comparison(inp.cmap, desc, out / "comparison.png", course)
        figures["comparison"] = "comparison.png"
    data = desc.to_json_dict()
    data["files"] = {**figures, "json": "describe.json", "map": "map.npz",
                     "ros_map": "map.yaml", "page": f"describe.{args.format}"}
    text = json.dumps(data, indent=2, allow_nan=False)
    write_text(out / "describe.json", text)
    blocks = page_blocks(desc, figures)
    if args.format == "html":
        images = {k: (out / v).read_bytes() for k, v in figures.items()}
        write_text(out / "describe.html", render_html(blocks, images))
    else:
        write_text(out / "describe.md", render_markdown(blocks, figures))
    if args.json:
        print(text)
        return 0
    c = desc.comparison
    sp = desc.path
    rows = [("source", desc.source),
            ("explored", f"{desc.known_area_m2:.2f} m² known, {desc.swept_area_m2:.2f} m² "
                         f"swept; route {desc.route_length_m:.2f} m"),
            ("found", desc.found()),
            ("shortest path", "none" if sp.length_m is None else
             f"{sp.length_m:.2f} m to the {sp.target} (unknown {sp.unknown})")]
    if c is not None:
        found = "n/a" if c.found_fraction is None else f"{100 * c.found_fraction:.1f} %"
        err = "n/a" if c.final_error_m is None else f"{c.final_error_m:.3f} m"
        agree = "n/a" if c.agreement is None else f"{100 * c.agreement:.1f} %"
        rows.append((f"vs {c.course}", f"agreement {agree} of known cells, obstacles found "
                                       f"{found}, {len(c.false_obstacles)} false; final "
                                       f"odometry error {err} (not corrected)"))
        if c.drift_free is not None and c.drift_free["agreement"] is not None:
            rows.append(("without drift", f"agreement {100 * c.drift_free['agreement']:.1f} % "
                                          "(the same touches at the true poses)"))
    else:
        rows.append(("truth", note))
    rows.append(("wrote", f"{out}/describe.{args.format} (+ describe.json, figures, map.npz, "
                          "map.yaml)"))
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    return 0
