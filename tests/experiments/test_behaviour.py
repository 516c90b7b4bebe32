"""Issue 3, "Behaviour that must hold", on the simulator (closed-loop trials, in memory).

All trials run once, in a module-scoped fixture on a two-process pool; each test reads its
slice. The figures behind the thresholds, and where the M1-vs-M3 reversal claim holds (M3
with memory on the arm's contact arc in the cluttered room) and where not (the default M3
anywhere; figure8-ramps; the rubble dog-leg), are in docs/memory.md.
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
ARC_M = DEFAULT.tentacle.arm_length_m     # "m3-arc": contacts deposit on the whole arm's arc
ARC_COURSES = ("room-clutter", "dogleg-rubble")  # courses with contacts that end in a finish
TIMING_KEYS = ("latency_ms", "cpu_share")

Key = tuple[str, str, str, int, int]  # course, policy, lighting, seed, laps


def _run(key: Key) -> dict[str, Any]:
    """One trial → what the tests compare (picklable)."""
    course, policy, lighting, seed, laps = key
    cfg = DEFAULT
    if policy == "m3-strip":
        policy, cfg = "m3", DEFAULT.replace("policy", mem_strip_width_m=STRIP_M)
    elif policy == "m3-arc":
        policy, cfg = "m3", DEFAULT.replace("memory", contact_arc_m=ARC_M)
    r = run_trial(TrialSpecIn(course, policy, lighting, seed, laps, None), cfg)
    return {"summary": r.metrics.to_json_dict(), "end": r.end, "true_xy": r.true_xy}


def _keys() -> list[Key]:
    keys: list[Key] = [("figure8", "m3", "dark", s, 1) for s in SUCCESS_SEEDS]
    keys += [("figure8", p, light, s, 1) for p in TACTILE for light in LIGHTING
             for s in LIGHTING_SEEDS]
    keys += [("figure8", "cbv", light, s, 1) for light in ("indoor", "dark") for s in CBV_SEEDS]
    keys += [(REVERSAL_COURSE, p, "dark", s, REVERSAL_LAPS)
             for p in ("m1", "m3", "m3-strip", "m3-arc") for s in REVERSAL_SEEDS]
    keys += [(c, p, "dark", s, 1) for c in ARC_COURSES for p in ("m1", "m3-arc")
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
    "not reproducible on this course: every trial of every policy ends in a body collision "
    "after 2.5-3.2 m (unseen heading noise and slip on the ramp tiles put the body 0.3-0.5 m "
    "off its odometry pose and into the east pylon, "
    "which the arm mostly meets mid-arm, FSR < 0.5 N), one reversal per trial. Over seeds "
    "0-9: M1 11, M3 12 (tip-cell memory never changes a decision: the tip cell is OCCUPIED, "
    "so a ray through memory is already cut by d_free), M3 strip 14, M3 on the contact arc "
    "(contact_arc_m = 0.35) 16; figures in docs/memory.md"))
@pytest.mark.parametrize("m3", ["m3", "m3-strip", "m3-arc"])
def test_m1_reverses_more_than_m3(trials, m3):
    rev = {p: sum(trials[REVERSAL_COURSE, p, "dark", s, REVERSAL_LAPS]["summary"]
                  ["heading_reversals"] for s in REVERSAL_SEEDS) for p in ("m1", m3)}
    assert rev["m1"] > rev[m3], rev


def _arc_vs_m1(trials, course: str) -> dict[str, tuple[int, int]]:
    """(reversals, successes) over the reversal seeds, M1 and M3 on the contact arc."""
    out = {}
    for p in ("m1", "m3-arc"):
        runs = [trials[course, p, "dark", s, 1]["summary"] for s in REVERSAL_SEEDS]
        out[p] = (sum(r["heading_reversals"] for r in runs), sum(r["success"] for r in runs))
    return out


def test_contact_arc_m3_reverses_less_than_m1_in_the_cluttered_room(trials):
    """The paper's observation where it holds here: memory on the arm's contact arc lies in
    free space, so rays toward a just-touched obstacle cost more before d_free cuts them and
    M3 commits to one side instead of swinging back (seeds 0-9: M1 38, M3-arc 28, both
    10/10; tip-cell M3 = M1 = 38)."""
    got = _arc_vs_m1(trials, "room-clutter")
    assert got["m1"][0] > got["m3-arc"][0], got
    assert got["m3-arc"][1] >= got["m1"][1], got


@pytest.mark.xfail(strict=True, reason=(
    "the contact arc doubles reversals in the 0.8 m rubble dog-leg (seeds 0-9: M1 15, "
    "M3-arc 32, both 6/10; contacts/m 1.7 vs 3.0): in the narrow lane the whole-arm arc "
    "lays memory across the lane in front of the body and M3 swerves where M1 drives "
    "straight (seed 3: M1 no turn in the first 6 s, M3-arc left-left-right); "
    "contact_arc_m = 0.25 gives 12 there but 38 = M1 in the room (docs/memory.md)"))
def test_contact_arc_m3_reverses_less_than_m1_in_the_rubble_dogleg(trials):
    got = _arc_vs_m1(trials, "dogleg-rubble")
    assert got["m1"][0] > got["m3-arc"][0], got


def test_same_seed_gives_the_same_summary(trials):
    again = _run(("figure8", "m3", "dark", 0, 1))
    first = trials["figure8", "m3", "dark", 0, 1]
    assert _untimed(again["summary"]) == _untimed(first["summary"])
    np.testing.assert_array_equal(again["true_xy"], first["true_xy"])
    assert set(TIMING_KEYS) <= set(first["summary"])
