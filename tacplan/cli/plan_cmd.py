"""``tacplan plan MAP``: plan a path on a recorded contact map (native ``.npz`` or ROS YAML).

Exit codes: 0 when a path was found, 1 for a planning outcome without one (``no_path``,
``start_blocked``, ``goal_blocked``, ``timeout``), 2 for bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from tacplan.cli.map_cmd import parse_floats
from tacplan.maps.contact_map import load_any
from tacplan.planners.costs import CostField, CostParams, check_budget
from tacplan.planners.protocol import PLANNERS, make_planner
from tacplan.planners.rrt_star import ALGORITHMS, SPACES
from tacplan.types import PlanResult, PlanStatus


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``plan`` subcommand."""
    p = sub.add_parser("plan", help="plan a path on a contact map (native .npz or ROS .yaml)")
    p.add_argument("map", metavar="MAP", help="contact map: .npz or ROS map_server .yaml")
    p.add_argument("--planner", choices=sorted(PLANNERS), default="dstar")
    p.add_argument("--start", required=True, metavar="X,Y",
                   help="start position (m)")
    p.add_argument("--goal", required=True, metavar="X,Y", help="goal position (m)")
    p.add_argument("--budget-s", type=float, metavar="S",
                   help="time budget (default: none for dstar/astar, 0.5 s for rrtstar)")
    p.add_argument("--inflation-m", type=float, default=0.0, metavar="R",
                   help="footprint inflation radius (default 0)")
    p.add_argument("--memory-weight", type=float, default=0.0, metavar="L",
                   help="memory weight λ in c = 1 + λ·min(M/m_ref, 1) (default 0)")
    p.add_argument("--memory-ref", type=float, default=1.0, metavar="M",
                   help="memory value m_ref that saturates the penalty (default 1)")
    p.add_argument("--unknown", default="optimistic", metavar="POLICY",
                   help="unknown cells: optimistic (free), pessimistic (lethal) or an extra "
                        "cost per metre (default optimistic)")
    p.add_argument("--lethal-p", type=float, metavar="P",
                   help="lethal above this occupancy probability (default: occupied state)")
    p.add_argument("--rrt-algorithm", choices=ALGORITHMS, default="rrtstar",
                   help="OMPL planner for --planner rrtstar")
    p.add_argument("--space", choices=SPACES, default="r2", help="RRT* state space")
    p.add_argument("--seed", type=int, default=1, help="RRT* seed (>= 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--png", metavar="OUT.png", help="draw the path over occupancy and memory")
    p.set_defaults(func=_plan)


def result_json(result: PlanResult, planner: str) -> dict:
    """The ``--json`` object: status, cost, length_m, time_ms, expansions, path."""
    def num(v: float) -> float | None:
        return v if math.isfinite(v) else None

    path = [] if result.path is None else [[float(x), float(y)]
                                            for x, y in result.path.points]
    return {"status": result.status.value, "planner": planner, "cost": num(result.cost),
            "length_m": num(result.length_m), "time_ms": result.time_ms,
            "expansions": result.expansions, "path": path}


def _plan(args: argparse.Namespace) -> int:
    start = parse_floats(args.start, 2, "--start")
    goal = parse_floats(args.goal, 2, "--goal")
    budget = check_budget(args.budget_s)
    policy, unknown_cost = CostParams.parse_unknown(args.unknown)
    params = CostParams(memory_weight=args.memory_weight, memory_ref=args.memory_ref,
                        inflation_m=args.inflation_m, unknown_policy=policy,
                        unknown_cost=unknown_cost, lethal_probability=args.lethal_p)
    cmap = load_any(args.map)
    field = CostField(cmap.geometry, cmap.state(), cmap.memory, params,
                      probability=cmap.probability())
    options: dict = {}
    if args.planner == "rrtstar":
        options = {"algorithm": args.rrt_algorithm, "space": args.space, "seed": args.seed}
        if budget is not None:
            options["budget_s"] = budget
    else:
        options["budget_s"] = budget
    planner = make_planner(args.planner, field, **options)
    result = planner.plan(start, goal)
    if args.png:
        from tacplan.plot import draw_plan

        draw_plan(cmap, result, args.png, start, goal,
                  title=f"{Path(args.map).name}: {args.planner}")
    if args.json:
        print(json.dumps(result_json(result, args.planner)))
    else:
        if result.status is PlanStatus.OK:
            print(f"{args.planner}: ok, cost {result.cost:.4f}, length {result.length_m:.4f} m,"
                  f" {len(result.path)} points, {result.expansions} expansions, "
                  f"{result.time_ms:.1f} ms")
        else:
            print(f"{args.planner}: {result.status.value} after {result.expansions} "
                  f"expansions, {result.time_ms:.1f} ms")
        if args.png:
            print(f"wrote {args.png}")
    return 0 if result.status is PlanStatus.OK else 1
