"""``tacplan compare`` (two algorithms over the same seeds, paired statistics) and
``tacplan tune-mpc`` (the MPC gate's (N, dt) sweep and Pareto front)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from tacplan.config import load_config
from tacplan.experiments import compare as cmp_mod
from tacplan.experiments import tune as tune_mod
from tacplan.experiments.trial import LIGHTING, POLICY_NAMES


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``compare`` and ``tune-mpc``."""
    c = sub.add_parser("compare", help="two algorithms over the same seeds: paired "
                                       "statistics, Wilson intervals, TOST")
    c.add_argument("--a", required=True, metavar="ALG", help=f"arm A: {', '.join(POLICY_NAMES)}")
    c.add_argument("--b", required=True, metavar="ALG",
                   help="arm B, the reference arm (TOST bounds are relative to its mean)")
    c.add_argument("--lighting", default="indoor", metavar="|".join(LIGHTING),
                   help="lighting tier (default indoor)")
    c.add_argument("--course", default="figure8", metavar="NAME|FILE")
    c.add_argument("--trials", type=int, default=20, help="seeds 0..N-1 per arm (default 20)")
    c.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    c.add_argument("--config", metavar="FILE", help="TOML config overriding the defaults")
    c.add_argument("--json", action="store_true", help="print exactly one JSON object")
    c.add_argument("--out", metavar="DIR",
                   help="results folder (default out/compare/<a>-vs-<b>-<lighting>)")
    c.set_defaults(func=_compare)
    t = sub.add_parser("tune-mpc", help="sweep the MPC gate's horizon and step: Pareto front "
                                        "of rate of advance vs contacts per metre")
    t.add_argument("--horizons", default="5,10,20,40", help="N values (default 5,10,20,40)")
    t.add_argument("--dts", default="0.05,0.1,0.2", help="dt values in s (default 0.05,0.1,0.2)")
    t.add_argument("--policy", default="layered-dstar", metavar="ALG",
                   help="algorithm, run with the MPC gate (default layered-dstar)")
    t.add_argument("--lighting", default="dark", metavar="|".join(LIGHTING))
    t.add_argument("--course", default="figure8", metavar="NAME|FILE")
    t.add_argument("--trials", type=int, default=5, help="seeds per grid point (default 5)")
    t.add_argument("--workers", type=int, default=2)
    t.add_argument("--config", metavar="FILE", help="TOML config overriding the defaults")
    t.add_argument("--json", action="store_true", help="print exactly one JSON object")
    t.add_argument("--out", metavar="DIR",
                   help="results folder (default out/tune-mpc/<policy>-<lighting>)")
    t.set_defaults(func=_tune)


def _progress(enabled: bool):
    if not enabled:
        return None

    def show(done: int, total: int) -> None:
        sys.stderr.write(f"\r  trials {done}/{total}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _ci(m: float, lo: float, hi: float, digits: int = 3) -> str:
    if not math.isfinite(m):
        return "n/a"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return _f(m, digits)
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _table(rows: list[list[str]]) -> str:
    w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for j, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w[i]) if i == 0 else c.rjust(w[i])
                               for i, c in enumerate(r)).rstrip())
        if j == 0:
            lines.append("  ".join("-" * x for x in w))
    return "\n".join(lines)


def _compare(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    spec = cmp_mod.CompareSpec(a=args.a, b=args.b, lighting=args.lighting, course=args.course,
                               trials=args.trials, workers=args.workers)
    spec.check()
    out = Path(args.out) if args.out else cmp_mod.default_out_dir(spec)
    res = cmp_mod.run_compare(spec, cfg, _progress(not args.json and sys.stderr.isatty()))
    from tacplan.plot import draw_compare

    png = out / "compare.png"
    tost = None if res.tost is None else cmp_mod.json_ready(
        {k: getattr(res.tost, k) for k in ("diff", "ci_lo", "ci_hi", "low", "upp", "p",
                                           "equivalent")})
    draw_compare(spec.seeds, res.column("a", "rate_of_advance_mps"),
                 res.column("b", "rate_of_advance_mps"), spec.a, spec.b, tost, png,
                 f"{spec.a} vs {spec.b}, {spec.lighting}, {load_course_name(spec.course)}")
    files = cmp_mod.write_results(res, out, cfg, {"png": str(png)})
    if args.json:
        doc = res.to_json_dict()
        doc["files"] = files
        print(json.dumps(doc))
        return 0
    print(f"{spec.a} (A) vs {spec.b} (B) — {spec.lighting}, {spec.course}, seeds "
          f"0..{spec.trials - 1} ({spec.trials} paired trials); 95 % t intervals, paired "
          f"t-test on A − B")
    rows = [["metric", f"A {spec.a}", f"B {spec.b}", "A − B", "p"]]
    sa, sb, mc = res.success_a, res.success_b, res.mcnemar
    rows.append(["success (Wilson)", f"{sa.k}/{sa.n} {sa.rate:.0%} [{sa.lo:.0%}, {sa.hi:.0%}]",
                 f"{sb.k}/{sb.n} {sb.rate:.0%} [{sb.lo:.0%}, {sb.hi:.0%}]",
                 f"{mc.diff:+.0%} ({mc.b} vs {mc.c} discordant)", f"{mc.p:.3g} McNemar"])
    for m in res.metrics:
        name = f"{m.label} [{m.unit}]" if m.unit else m.label
        rows.append([name, _ci(m.a.mean, m.a.lo, m.a.hi), _ci(m.b.mean, m.b.lo, m.b.hi),
                     _ci(m.diff.mean, m.diff.lo, m.diff.hi),
                     "n/a" if not math.isfinite(m.diff.p) else f"{m.diff.p:.3g}"])
    print(_table(rows))
    t = res.tost
    if t is None:
        print(f"TOST: not computed ({res.tost_error})")
    else:
        print(f"TOST on rate of advance (bounds ±{t.bound_rel:.0%} of B's mean "
              f"{t.ref_mean:.4f} m/s = [{t.low:+.4f}, {t.upp:+.4f}] m/s): A − B = "
              f"{t.diff:+.4f} m/s, 90 % CI [{t.ci_lo:+.4f}, {t.ci_hi:+.4f}], p = {t.p:.3g} → "
              f"{'EQUIVALENT' if t.equivalent else 'not shown equivalent'} at α = {t.alpha:g}")
    rel = res.metrics[0].diff.mean / res.metrics[0].b.mean if res.metrics[0].b.mean else math.nan
    print(f"rate of advance A vs B: {rel:+.1%}")
    print(f"results: {out}/ (rows.csv, summary.json, compare.png, config.toml)")
    return 0


def load_course_name(course: str) -> str:
    """A course argument's display name (a file's stem, or the shipped name)."""
    return Path(course).stem if course.endswith(".toml") else course


def _tune(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    spec = tune_mod.TuneSpec(horizons=tune_mod.parse_horizons(args.horizons),
                             dts=tune_mod.parse_dts(args.dts), policy=args.policy,
                             lighting=args.lighting, course=args.course, trials=args.trials,
                             workers=args.workers)
    spec.check(cfg)
    out = Path(args.out) if args.out else tune_mod.default_out_dir(spec)
    res = tune_mod.run_tune(spec, cfg, _progress(not args.json and sys.stderr.isatty()))
    from tacplan.plot import draw_pareto

    png = out / "pareto.png"
    s = res.settings
    draw_pareto([x.label for x in s], [x.rate_of_advance_mps for x in s],
                [x.contacts_per_m for x in s], [x.on_front for x in s], s.index(res.best), png,
                f"{spec.policy}, {spec.lighting}, {load_course_name(spec.course)}, "
                f"{spec.trials} trial(s) per point")
    files = tune_mod.write_results(res, out, cfg, {"png": str(png)})
    if args.json:
        doc = res.to_json_dict()
        doc["files"] = files
        print(json.dumps(doc))
        return 0
    print(f"tune-mpc: {spec.policy} with the MPC gate, {spec.lighting}, {spec.course}, "
          f"{spec.trials} trial(s) per (N, dt)")
    rows = [["(N, dt)", "rate [m/s]", "contacts/m", "success", "solve p50 ms",
             "solve p99 ms", "faults", "front"]]
    for x in s:
        rows.append([x.label, _f(x.rate_of_advance_mps, 4), _f(x.contacts_per_m),
                     f"{x.success_rate:.0%}", _f(x.solve_p50_ms), _f(x.solve_p99_ms),
                     str(x.gate_faults), ("*" if x.on_front else "") +
                     (" best" if x is res.best else "")])
    print(_table(rows))
    print(f"best (on the front, success >= best - {tune_mod.SUCCESS_SLACK:.0%}, highest rate): "
          f"{res.best.label} → {files['best']}")
    print(f"results: {out}/ (best-mpc.toml, settings.csv, rows.csv, summary.json, "
          f"pareto.png, config.toml)")
    return 0
