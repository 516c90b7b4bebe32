"""Issue 3, "Behaviour that must hold", on the simulator (closed-loop trials, in memory).

All trials run once, in a module-scoped fixture on a two-process pool; each test reads its
slice. The figures behind the thresholds (and why the M1-vs-M3 reversal claim is an
expected failure) are in the session report of the behaviour study.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.experiments.trial import LIGHTING, TrialSpecIn, run_trial

SUCCESS_SEEDS = tuple(range(20))          # M3 in Dark on the default figure-8
LIGHTING_SEEDS = (0, 1)                   # tactile trajectories across the three tiers
TACTILE = ("m1", "m2", "m3", "tvfh")
CBV_SEEDS = tuple(range(6))               # CB-V Indoor vs Dark
REVERSAL_COURSE, REVERSAL_LAPS, REVERSAL_SEEDS = "figure8-ramps", 1, tuple(range(10))
STRIP_M = 0.28                            # "m3-strip": M3 with J_mem over the body's strip
TIMING_KEYS = ("latency_ms", "cpu_share")

Key = tuple[str, str, str, int, int]  # course, policy, lighting, seed, laps


def _run(key: Key) -> dict[str, Any]:
    """One trial → what the tests compare (picklable)."""
    course, policy, lighting, seed, laps = key
    cfg = DEFAULT
    if policy == "m3-strip":
        policy, cfg = "m3", DEFAULT.replace("policy", mem_strip_width_m=STRIP_M)
    r = run_trial(TrialSpecIn(course, policy, lighting, seed, laps, None), cfg)
    return {"summary": r.metrics.to_json_dict(), "end": r.end, "true_xy": r.true_xy}


def _keys() -> list[Key]:
    keys: list[Key] = [("figure8", "m3", "dark", s, 1) for s in SUCCESS_SEEDS]
    keys += [("figure8", p, light, s, 1) for p in TACTILE for light in LIGHTING
             for s in LIGHTING_SEEDS]
    keys += [("figure8", "cbv", light, s, 1) for light in ("indoor", "dark") for s in CBV_SEEDS]
    keys += [(REVERSAL_COURSE, p, "dark", s, REVERSAL_LAPS) for p in ("m1", "m3", "m3-strip")
             for s in REVERSAL_SEEDS]
    return list(dict.fromkeys(keys))


@pytest.fixture(scope="module")
def trials() -> dict[Key, dict[str, Any]]:
    keys = _keys()
    with ProcessPoolExecutor(2) as ex:
        return dict(zip(keys, ex.map(_run, keys), strict=True))


def _untimed(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


def test_m3_dark_completes_the_figure8_in_80_percent_of_20_seeds(trials):
    ok = [trials["figure8", "m3", "dark", s, 1]["summary"]["success"] for s in SUCCESS_SEEDS]
    assert sum(ok) >= 0.8 * len(SUCCESS_SEEDS), ok


@pytest.mark.parametrize("policy", TACTILE)
@pytest.mark.parametrize("seed", LIGHTING_SEEDS)
def test_tactile_trajectory_is_identical_across_lighting(trials, policy, seed):
    runs = [trials["figure8", policy, light, seed, 1] for light in LIGHTING]
    for other in runs[1:]:
        np.testing.assert_array_equal(other["true_xy"], runs[0]["true_xy"])
        assert _untimed(other["summary"]) == _untimed(runs[0]["summary"])
        assert other["end"] == runs[0]["end"]


def test_cbv_drops_in_dark(trials):
    def tier(light: str) -> tuple[float, float]:
        s = [trials["figure8", "cbv", light, seed, 1]["summary"] for seed in CBV_SEEDS]
        return (float(np.mean([x["success"] for x in s])),
                float(np.mean([x["rate_of_advance_mps"] or 0.0 for x in s])))

    (succ_in, roa_in), (succ_dark, roa_dark) = tier("indoor"), tier("dark")
    assert succ_dark < succ_in or roa_dark < roa_in, (succ_in, roa_in, succ_dark, roa_dark)


@pytest.mark.xfail(strict=True, reason=(
    "not reproducible here: M3's memory never changes a decision, since memory sits only on "
    "touch-occupied cells, so a ray that integrates memory is already cut short by d_free "
    "there and is never M2's argmin; M3 drives M2's trajectory for any lambda_m, j_mem_half "
    "and half-life, and the persistent occupancy grid already gives M1 the memory the "
    "paper's M1 lacked (figures in the behaviour study report). M3 over the body's strip "
    "(mem_strip_width_m = 0.28) does change decisions (dogleg 10/10 vs 7/10 successes) "
    "but not reversals: 14 vs M1's 11 over these seeds, every trial ending in a body "
    "collision at ~2.5 m (figures in the strip-memory report)"))
@pytest.mark.parametrize("m3", ["m3", "m3-strip"])
def test_m1_reverses_more_than_m3(trials, m3):
    rev = {p: sum(trials[REVERSAL_COURSE, p, "dark", s, REVERSAL_LAPS]["summary"]
                  ["heading_reversals"] for s in REVERSAL_SEEDS) for p in ("m1", m3)}
    assert rev["m1"] > rev[m3], rev


def test_same_seed_gives_the_same_summary(trials):
    again = _run(("figure8", "m3", "dark", 0, 1))
    first = trials["figure8", "m3", "dark", 0, 1]
    assert _untimed(again["summary"]) == _untimed(first["summary"])
    np.testing.assert_array_equal(again["true_xy"], first["true_xy"])
    assert set(TIMING_KEYS) <= set(first["summary"])
