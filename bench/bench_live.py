"""What the operator topics (tacplan.live) cost a figure-8 trial: log size and wall time.

Runs the same trial (course, policy, seed) side by side, interleaved (the order rotated
each repeat), with the operator topics off (``RecordOptions(scene_period_s=-1)``), on (the
default, 10 Hz scene), and on with the live server running unpaced (``LiveOptions(port=0,
speed=0)``, no client), and prints each run's MCAP size, wall and CPU time
(``process_time``, all threads: the machine may be shared), and the ratios to the "off" run
of the same repeat. The CPU spent inside the operator view's calls (``thread_time``,
encoding and recording their messages) is timed directly too, as a share of the trial's CPU:
less noisy than the difference of two runs.

    .venv/bin/python bench/bench_live.py [--policy m3] [--seed 0] [--repeats 2]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from tacplan import live
from tacplan.config import load_config
from tacplan.experiments.trial import TrialSpecIn, run_trial
from tacplan.live import LiveOptions
from tacplan.logs import RecordOptions, log_info

MODES = {
    "off": (RecordOptions(scene_period_s=-1.0), None),
    "operator": (RecordOptions(), None),
    "operator+server": (RecordOptions(), LiveOptions(port=0, speed=0.0)),
}


_OPERATOR_CPU = [0.0]  # thread CPU seconds spent in OperatorView calls (recording included)


def _timed(fn):
    def wrapper(*a, **k):
        t0 = time.thread_time()
        try:
            return fn(*a, **k)
        finally:
            _OPERATOR_CPU[0] += time.thread_time() - t0
    return wrapper


for _name in ("contacts", "robot", "path", "grid", "frontiers"):
    setattr(live.OperatorView, _name, _timed(getattr(live.OperatorView, _name)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--course", default="figure8")
    ap.add_argument("--policy", default="m3")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    cfg = load_config(None)
    rows: dict[str, list[tuple[int, float, float]]] = {m: [] for m in MODES}  # size, wall, cpu
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            names = list(MODES)
            for mode in names[r % len(names):] + names[:r % len(names)]:  # rotate the order
                record, live = MODES[mode]
                path = Path(tmp) / f"{mode}-{r}.mcap"
                cpu0, _OPERATOR_CPU[0] = time.process_time(), 0.0
                res = run_trial(TrialSpecIn(course=args.course, policy=args.policy,
                                            seed=args.seed, log_path=path, record=record,
                                            live=live), cfg)
                cpu = time.process_time() - cpu0
                size = path.stat().st_size
                rows[mode].append((size, res.wall_time_s, cpu))
                info = log_info(path)
                print(f"repeat {r} {mode:<16} {res.end:<14} sim {res.sim_time_s:6.1f} s  "
                      f"wall {res.wall_time_s:6.2f} s  cpu {cpu:6.2f} s  log {size / 1e6:7.3f} MB  "
                      f"{info.messages} messages, operator calls {_OPERATOR_CPU[0]:.3f} s CPU "
                      f"({_OPERATOR_CPU[0] / cpu:.1%})", flush=True)
    print(f"\n{args.course} / {args.policy} / seed {args.seed}, {args.repeats} repeats "
          "(median; ratio = mode / off of the same repeat)")
    for mode, vals in rows.items():
        size_r = [v[0] / o[0] for v, o in zip(vals, rows["off"], strict=True)]
        wall_r = [v[1] / o[1] for v, o in zip(vals, rows["off"], strict=True)]
        cpu_r = [v[2] / o[2] for v, o in zip(vals, rows["off"], strict=True)]
        print(f"{mode:<16} log {statistics.median(v[0] for v in vals) / 1e6:7.3f} MB "
              f"(x{statistics.median(size_r):.3f})  wall "
              f"{statistics.median(v[1] for v in vals):6.2f} s "
              f"(x{statistics.median(wall_r):.3f})  cpu "
              f"{statistics.median(v[2] for v in vals):6.2f} s "
              f"(x{statistics.median(cpu_r):.3f})")


if __name__ == "__main__":
    main()
