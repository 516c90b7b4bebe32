"""``tacplan map …``: build, inspect, query, draw and convert contact maps."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.maps.build import build_from_contacts, read_contacts_csv
from tacplan.maps.contact_map import load_any, save_any


def parse_floats(text: str, n: int, what: str) -> tuple[float, ...]:
    """Parse ``"a,b,…"`` into ``n`` finite floats; InputError naming ``what`` otherwise."""
    parts = text.split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{what} = {text!r}: expected {n} comma-separated numbers") from None
    if len(vals) != n:
        raise InputError(f"{what} = {text!r}: expected {n} comma-separated numbers")
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"{what} = {text!r}: values must be finite")
    return vals


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``map`` subcommands."""
    p = sub.add_parser("map", help="build, inspect, query, draw and convert contact maps")
    msub = p.add_subparsers(dest="map_command", metavar="SUBCOMMAND", required=True)

    b = msub.add_parser("build", help="build a contact map from a contact CSV")
    b.add_argument("csv", metavar="CONTACTS.csv", help="columns t_s,x_m,y_m[,force_n]")
    b.add_argument("--out", required=True, metavar="MAP.npz", help=".npz or ROS .yaml")
    b.add_argument("--resolution-m", type=float, help="cell size (default from config)")
    b.add_argument("--half-life-s", type=float, help="memory half-life T½ (default config)")
    b.add_argument("--alpha", type=float, help="memory increment per contact")
    b.add_argument("--at-s", type=float, help="report the memory at this time")
    b.add_argument("--bounds", metavar="XMIN,YMIN,XMAX,YMAX",
                   help="map extent (default: the contacts' extent plus a margin)")
    b.add_argument("--config", metavar="FILE", help="TOML config overriding the defaults")
    b.add_argument("--json", action="store_true", help="print the build report as JSON")
    b.set_defaults(func=_build)

    i = msub.add_parser("info", help="summarise a contact map")
    i.add_argument("map", metavar="MAP")
    i.add_argument("--json", action="store_true", help="one JSON object on stdout")
    i.set_defaults(func=_info)

    q = msub.add_parser("query", help="the cell containing X,Y")
    q.add_argument("map", metavar="MAP")
    q.add_argument("xy", metavar="X,Y")
    q.add_argument("--json", action="store_true", help="one JSON object on stdout")
    q.set_defaults(func=_query)

    s = msub.add_parser("show", help="draw occupancy and memory side by side")
    s.add_argument("map", metavar="MAP")
    s.add_argument("--png", required=True, metavar="OUT.png")
    s.set_defaults(func=_show)

    fl = msub.add_parser("from-log", help="the contact map a recorded run built")
    fl.add_argument("log", metavar="LOG.mcap")
    fl.add_argument("--out", required=True, metavar="MAP.npz", help=".npz or ROS .yaml")
    fl.add_argument("--at-s", type=float, help="the map at this time of the run")
    fl.set_defaults(func=_from_log)

    c = msub.add_parser("convert", help="native .npz <-> ROS map_server .yaml/.pgm")
    c.add_argument("src", metavar="IN")
    c.add_argument("dst", metavar="OUT")
    c.set_defaults(func=_convert)


def _build(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    if args.resolution_m is not None:
        cfg = cfg.replace("grid", resolution_m=args.resolution_m)
    if args.half_life_s is not None:
        cfg = cfg.replace("memory", half_life_s=args.half_life_s)
    if args.alpha is not None:
        cfg = cfg.replace("memory", alpha=args.alpha)
    bounds = parse_floats(args.bounds, 4, "--bounds") if args.bounds else None
    table = read_contacts_csv(args.csv)
    cmap, rep = build_from_contacts(table, cfg, bounds=bounds, at_s=args.at_s,
                                    metadata={"source_csv": str(args.csv)})
    save_any(cmap, args.out)
    report = {"out": str(args.out), "shape": list(cmap.geometry.shape),
              "contacts_applied": rep.applied, "contacts_outside_dropped": rep.dropped_outside,
              "contacts_after_report_time": rep.after_report_time, "time_s": cmap.time_s}
    if args.json:
        print(json.dumps(report))
    else:
        print(f"wrote {args.out}: {cmap.geometry.nx} x {cmap.geometry.ny} cells at "
              f"{cmap.geometry.resolution_m:g} m, {rep.applied} contacts applied, memory at "
              f"t = {cmap.time_s:.3f} s")
        if rep.dropped_outside:
            print(f"  {rep.dropped_outside} contacts outside the bounds were dropped")
        if rep.after_report_time:
            print(f"  {rep.after_report_time} contacts after --at-s were left out")
    return 0


def _info(args: argparse.Namespace) -> int:
    info = load_any(args.map).info()
    if args.json:
        print(json.dumps(info))
        return 0
    c = info["cells"]
    print(f"{args.map}: {info['shape'][1]} x {info['shape'][0]} cells at "
          f"{info['resolution_m']:g} m, origin ({info['origin'][0]:g}, {info['origin'][1]:g})")
    print(f"  time {info['time_s']:.3f} s, {info['contacts']} contacts, memory max "
          f"{info['memory_max']:.4g}, sum {info['memory_sum']:.4g} (T½ {info['half_life_s']:g} s)")
    print(f"  cells: {c['occupied']} occupied, {c['free']} free, {c['unknown']} unknown;"
          f" format version {info['format_version']}")
    return 0


def _query(args: argparse.Namespace) -> int:
    x, y = parse_floats(args.xy, 2, "X,Y")
    q = load_any(args.map).query(x, y)
    if args.json:
        print(json.dumps(q))
    else:
        print(f"cell {q['cell']}: {q['state']}, occupancy p = {q['occupancy_p']:.3f}, "
              f"memory = {q['memory']:.6g}")
    return 0


def _show(args: argparse.Namespace) -> int:
    from tacplan.plot import draw_contact_map

    cmap = load_any(args.map)
    draw_contact_map(cmap, args.png, title=Path(args.map).name)
    print(f"wrote {args.png}", file=sys.stdout)
    return 0


def _from_log(args: argparse.Namespace) -> int:
    from tacplan.experiments.replay import replay_world
    from tacplan.maps.build import contact_map_from_world

    until = math.inf if args.at_s is None else args.at_s
    world, log = replay_world(args.log, until)
    meta = log.meta()
    extra = dict(meta.extra) if meta is not None else {}
    extra.update({"source_log": str(args.log), "seed": meta.seed if meta else None})
    cmap = contact_map_from_world(world, extra)
    save_any(cmap, args.out)
    c = cmap.counts()
    print(f"wrote {args.out}: replayed {len(log.messages.get('/odom', []))} ticks to "
          f"t = {cmap.time_s:.2f} s, {len(cmap.contacts)} contacts, {c['occupied']} occupied,"
          f" {c['free']} free cells")
    return 0


def _convert(args: argparse.Namespace) -> int:
    src, dst = Path(args.src), Path(args.dst)
    if src.resolve() == dst.resolve():
        raise InputError(f"{dst}: output is the input")
    save_any(load_any(src), dst)
    print(f"wrote {dst}")
    return 0
