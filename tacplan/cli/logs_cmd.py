"""``tacplan logs …``: inspect a run's MCAP log and recover one whose writer was killed."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from tacplan.logs import METADATA_NAME, LogInfo, log_info, recover


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``logs`` subcommands."""
    p = sub.add_parser("logs", help="inspect and recover MCAP run logs")
    lsub = p.add_subparsers(dest="logs_command", metavar="SUBCOMMAND", required=True)

    i = lsub.add_parser("info", help="topics, message counts and rates, duration, metadata")
    i.add_argument("file", metavar="FILE", help="an MCAP log written by tacplan")
    i.add_argument("--json", action="store_true", help="one JSON object on stdout")
    i.set_defaults(func=_info)

    r = lsub.add_parser("recover", help="rebuild a finished log from one whose writer was "
                                        "killed (every complete chunk kept)")
    r.add_argument("file", metavar="FILE", help="the unfinished MCAP log")
    r.add_argument("--out", metavar="FILE",
                   help="output file (default: <name>.recovered.mcap next to FILE)")
    r.add_argument("--json", action="store_true", help="one JSON object on stdout")
    r.set_defaults(func=_recover)


def info_dict(info: LogInfo) -> dict[str, Any]:
    """The JSON object ``tacplan logs info --json`` prints."""
    run = dict(info.metadata.get(METADATA_NAME, {}))
    run.pop("config_toml", None)
    return {
        "file": info.path,
        "finished": info.finished,
        "stop_reason": info.stop_reason,
        "size_bytes": info.size_bytes,
        "messages": info.messages,
        "chunks": info.chunks,
        "duration_s": info.duration_s,
        "topics": {t.topic: {"schema": t.schema, "count": t.count, "rate_hz": t.rate_hz,
                             "first_s": t.first_s, "last_s": t.last_s}
                   for t in info.topics},
        "run": run,
        "metadata_records": sorted(info.metadata),
    }


def _info(args: argparse.Namespace) -> int:
    info = log_info(args.file)
    d = info_dict(info)
    if args.json:
        json.dump(d, sys.stdout)
        sys.stdout.write("\n")
        return 0
    out = sys.stdout
    state = "finished" if info.finished else f"UNFINISHED ({info.stop_reason})"
    out.write(f"{info.path}: {state}, {info.size_bytes} bytes, {info.messages} messages in "
              f"{info.chunks} chunks, {info.duration_s:.3f} s\n")
    run = d["run"]
    for key in ("seed", "tacplan_version", "git_revision", "config_digest", "started_utc"):
        if run.get(key):
            out.write(f"  {key:<16} {run[key]}\n")
    for key in sorted(set(run) - {"seed", "tacplan_version", "git_revision", "config_digest",
                                  "started_utc"}):
        out.write(f"  {key:<16} {run[key]}\n")
    if info.topics:
        w = max(len(t.topic) for t in info.topics)
        out.write(f"  {'topic':<{w}}  {'messages':>9}  {'rate Hz':>8}  schema\n")
        for t in info.topics:
            rate = f"{t.rate_hz:8.2f}" if t.rate_hz is not None else f"{'-':>8}"
            out.write(f"  {t.topic:<{w}}  {t.count:>9}  {rate}  {t.schema}\n")
    if not info.finished:
        out.write(f"  recover it with: tacplan logs recover {info.path}\n")
    return 0


def _recover(args: argparse.Namespace) -> int:
    rep = recover(args.file, args.out)
    if args.json:
        json.dump({"out": rep.out, "messages": rep.messages, "chunks": rep.chunks,
                   "input_finished": rep.input_finished, "stop_reason": rep.stop_reason,
                   "dropped": rep.dropped}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    note = ("the input was already finished" if rep.input_finished
            else f"reading stopped at: {rep.stop_reason}")
    sys.stdout.write(f"kept {rep.messages} messages from {rep.chunks} complete chunks "
                     f"({note}); wrote {rep.out}\n")
    if rep.dropped:
        sys.stdout.write(f"dropped {rep.dropped} messages whose channel record was lost\n")
    return 0
