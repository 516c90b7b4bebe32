"""Write the report fixture: ``report_rows.csv`` and ``report_campaign.json`` beside this file.

A synthetic campaign in the shape of ``tacplan campaign``'s results (the campaign's columns
plus the TT columns ``tt_early_m``, ``tt_final_m``,
``contact_rate_early_hz``, ``dwell_early_frac``): M1, M3 and CB-V × Indoor, Outdoor, Dark ×
6 replicates = 54 trials, one of them (``figure8/m1/dark/005``) a failed trial with empty
metrics, and two ``tt_early_m = -inf`` (no confirmed path yet at 25 %). Values are drawn from
``numpy.random.default_rng(6)`` and rounded, so the file is small and stable. No simulator
runs. Regenerate with ``.venv/bin/python tests/data/make_report_rows.py``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
#: ``campaign.ROW_COLUMNS`` before the TT columns joined them (kept here so the fixture does
#: not change when the campaign's columns do).
ROW_COLUMNS = (
    "order", "block", "key", "course", "algorithm", "lighting", "replicate", "seed",
    "config_digest", "status", "error", "end", "lux", "success", "rate_of_advance_mps",
    "rate_of_advance_dhs_mps", "contacts_per_m", "heading_reversals", "command_disagreement",
    "latency_p50_ms", "latency_p95_ms", "latency_p99_ms", "cpu_share", "time_s", "distance_m",
    "progress_m", "repetitions", "body_collisions", "contact_onsets", "faults", "sim_time_s",
    "wall_time_s", "log",
)
TT_COLUMNS = ("tt_early_m", "tt_final_m", "contact_rate_early_hz", "dwell_early_frac")
COLUMNS = (*ROW_COLUMNS, *TT_COLUMNS)
ALGS = {"m1": 0.20, "m3": 0.22, "cbv": 0.25}  # base rate of advance (m/s)
TIERS = {"indoor": (350.0, 0.0), "outdoor": (20000.0, -0.01), "dark": (0.5, -0.02)}
REPS = 6


def rows() -> list[dict]:
    rng = np.random.default_rng(6)
    out = []
    order = 0
    for r in range(REPS):
        for alg, base in ALGS.items():
            for tier, (lux, d_tier) in TIERS.items():
                roa = base + d_tier * (alg == "cbv") * 3 + rng.normal(0, 0.01)
                tt = rng.normal(0.08, 0.04)
                success = bool(tt + rng.normal(0, 0.03) > 0.05)
                time_s = 10.0 / roa + rng.normal(0, 2.0) - 40.0 * tt
                row = {k: "" for k in COLUMNS}
                row.update(
                    order=order, block=r // 2, key=f"figure8/{alg}/{tier}/{r:03d}",
                    course="figure8", algorithm=alg, lighting=tier, replicate=r, seed=r,
                    config_digest="0123456789abcdef", status="ok", end="finish" if success
                    else "stuck", lux=round(lux * rng.uniform(0.8, 1.2), 1),
                    success="true" if success else "false",
                    rate_of_advance_mps=round(roa, 4),
                    rate_of_advance_dhs_mps=round(roa * 0.97, 4),
                    contacts_per_m=round(rng.uniform(0, 2), 3),
                    heading_reversals=int(rng.integers(0, 8)),
                    command_disagreement=round(rng.uniform(0.10, 0.34), 4),
                    latency_p50_ms=round(rng.uniform(0.2, 0.4), 4),
                    latency_p95_ms=round(rng.uniform(0.4, 0.8), 4),
                    latency_p99_ms=round(rng.uniform(0.8, 3.0), 4),
                    cpu_share=round(rng.uniform(0.5, 0.9) + 0.02 * (alg == "cbv"), 4),
                    time_s=round(time_s, 3), distance_m=round(roa * time_s * 1.05, 3),
                    progress_m=round(roa * time_s, 3), repetitions=1, body_collisions=0,
                    contact_onsets=int(rng.integers(0, 20)), faults="{}",
                    sim_time_s=round(time_s, 3),
                    wall_time_s=round(rng.uniform(1.5, 2.5) * (1.1 if alg == "cbv" else 1), 3),
                    tt_early_m=round(tt, 4), tt_final_m=round(tt + 0.05, 4),
                    contact_rate_early_hz=round(max(0.0, 1.0 - 5 * tt + rng.normal(0, 0.3)), 4),
                    dwell_early_frac=round(float(np.clip(0.3 - tt + rng.normal(0, 0.1), 0, 1)),
                                           4))
                out.append(row)
                order += 1
    for row in out:  # TT unreachable at 25 % in two failed trials
        if row["key"] in ("figure8/m1/outdoor/002", "figure8/m3/dark/004"):
            row.update(tt_early_m="-inf", success="false", end="stuck")
        if row["key"] == "figure8/m1/dark/005":  # a trial that raised
            for k in (*ROW_COLUMNS[12:], *TT_COLUMNS):
                row[k] = ""
            row.update(status="failed", error="RuntimeError: fixture", success="false", end="",
                       faults="", log="")
    return out


def main() -> None:
    data = rows()
    with (HERE / "report_rows.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS), lineterminator="\n")
        w.writeheader()
        w.writerows(data)
    man = {"design": "fixture", "design_digest": "fedcba9876543210",
           "config_digest": "0123456789abcdef", "base_seed": 0, "trials": len(data),
           "columns": list(COLUMNS),
           "runs": [{"started": "2026-12-12T00:00:00+00:00", "tacplan_version": "0.1.0",
                     "git_revision": "0" * 40, "executor": "local", "workers": 1,
                     "resumed": False, "to_run": len(data), "logs": "none"}],
           "tacplan_version": "0.1.0", "git_revision": "0" * 40, "complete": True}
    (HERE / "report_campaign.json").write_text(json.dumps(man, indent=2) + "\n")


if __name__ == "__main__":
    main()
