"""``tacplan report``: the paper's tables and figures from a campaign's results folder."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``report``."""
    c = sub.add_parser("report", help="Tables 3-5, success, latency, ANOVA, TOST, contrasts, "
                                      "TT validity and Figures 5-10 from campaign results")
    c.add_argument("dir", metavar="DIR",
                   help="a campaign results folder (rows.csv or rows.parquet, campaign.json)")
    c.add_argument("--format", default="md", choices=("md", "html"),
                   help="report.md (default) or a self-contained report.html")
    c.add_argument("--out", metavar="OUTDIR",
                   help="where the report and its PNGs go (default DIR/report)")
    c.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from tacplan.plot.report import write_report

    written = write_report(args.dir, args.format, args.out)
    print(f"report: {written.report}")
    for p in written.figures:
        print(f"figure: {p}")
    return 0
