"""``tacplan campaign``: a factorial design (``paper``, ``quick`` or a file) on an executor,
into a results folder that ``--resume`` continues after a kill."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from tacplan.errors import TacplanError
from tacplan.experiments import campaign as camp


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``campaign``."""
    c = sub.add_parser("campaign", help="run a factorial campaign (algorithms x lighting x "
                                        "courses x trials): one row per trial, resumable")
    c.add_argument("--design", default="quick", metavar="|".join(camp.DESIGNS) + "|FILE",
                   help="shipped design or a design TOML (default quick; format in "
                        "docs/campaign.md)")
    c.add_argument("--executor", default="local", choices=tuple(camp.EXECUTORS),
                   help="where trials run: local (default, a process pool) or ray (the "
                        "ray extra: a local cluster, or --ray-address)")
    c.add_argument("--workers", type=int, default=2,
                   help="processes, or CPUs of a local Ray cluster (default 2)")
    c.add_argument("--ray-address", metavar="ADDR",
                   help="an existing Ray cluster for --executor ray (e.g. ray://host:10001)")
    c.add_argument("--out", metavar="DIR",
                   help="results folder (default out/campaign/<design name>)")
    c.add_argument("--resume", action="store_true",
                   help="continue the campaign in --out: run only the trials without a row")
    c.add_argument("--retry-failed", action="store_true",
                   help="with --resume: run the failed trials again (their rows are replaced)")
    c.add_argument("--logs", default="none", choices=camp.LOG_MODES,
                   help="MCAP logs: none, sample (replicate 0 of each cell) or all")
    c.add_argument("--config", metavar="FILE",
                   help="TOML config (overrides the design's config key)")
    c.add_argument("--dry-run", action="store_true",
                   help="check the design and folder, print the schedule, run nothing")
    c.add_argument("--no-stats", action="store_true",
                   help="skip the statistics (stats.json) at the end")
    c.set_defaults(func=_campaign)


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "--:--"
    s = round(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class Progress:
    """The progress line on stderr: done/total, failures, elapsed and ETA (from this run's
    rate). On a terminal one line rewritten in place; otherwise a line at most every 5 s."""

    def __init__(self, start_done: int, stream=None) -> None:
        self.start_done = start_done
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.last = -math.inf

    def __call__(self, done: int, total: int, failed: int, elapsed_s: float) -> None:
        ran = done - self.start_done
        eta = elapsed_s / ran * (total - done) if ran > 0 else math.nan
        width = 24
        fill = int(width * done / total) if total else width
        line = (f"campaign [{'#' * fill}{'.' * (width - fill)}] {done}/{total} trials"
                f"{f', {failed} failed' if failed else ''}  elapsed {_hms(elapsed_s)}  "
                f"ETA {_hms(eta)}")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done == total else ""))
        else:
            now = time.monotonic()
            if now - self.last < 5.0 and done != total:
                return
            self.last = now
            self.stream.write(line + "\n")
        self.stream.flush()


def _campaign(args: argparse.Namespace) -> int:
    design = camp.load_design(args.design, args.config)
    executor = camp.make_executor(args.executor, args.workers, args.ray_address)
    out = Path(args.out) if args.out else camp.default_out_dir(design)
    if args.retry_failed and not args.resume:
        raise TacplanError("--retry-failed needs --resume")
    have = camp.check_out_dir(out, design, args.resume)  # before any trial, nothing written
    if args.retry_failed:
        have = [r for r in have if r.get("status") != "failed"]
    n_cells = len(design.cells)
    print(f"campaign {design.name!r} (digest {design.digest()}): {n_cells} cells, "
          f"{design.total_trials} trials in {design.blocks} blocks, base seed "
          f"{design.base_seed}, config {design.config_digest()}; {len(have)} already done; "
          f"{executor.name} executor, {executor.workers} worker(s) → {out}/")
    if args.dry_run:
        done_keys = {r["key"] for r in have}
        for t in design.schedule():
            mark = "done" if t.key in done_keys else ""
            print(f"  {t.order:4d}  block {t.block:3d}  {t.key:40s} seed {t.seed} {mark}")
        return 0
    res = camp.run_campaign(design, out, executor, resume=args.resume, logs=args.logs,
                            progress=Progress(len(have)), retry_failed=args.retry_failed)
    done = res.skipped + res.ran
    per = res.wall_s / res.ran if res.ran else math.nan
    print(f"{done}/{res.total} trials recorded ({res.ran} this run, {res.failed} failed); "
          f"wall {_hms(res.wall_s)} ({per:.2f} s per trial)")
    if not args.no_stats and done == res.total:
        from tacplan.experiments import stats

        doc = stats.analyse_file(out / camp.ROWS_CSV)
        from tacplan.atomic import write_text

        write_text(out / "stats.json", json.dumps(doc, indent=2))
        res.files["stats"] = str(out / "stats.json")
        print(stats.summary_text(doc))
    print(f"results: {out}/ ({', '.join(Path(f).name for f in res.files.values())})")
    if res.failed:
        print(f"warning: {res.failed} trial(s) failed: see the status and error columns",
              file=sys.stderr)
    return 0
