"""Issue 3, "Behaviour that must hold", on the simulator (closed-loop trials, in memory).

All trials run once, in a module-scoped fixture on a two-process pool; each test reads its
slice. The figures behind the thresholds, and which readings of M3's memory make the
M1-vs-M3 reversal claim hold where (M3 on all three sensors, ``examples/m3-flexure.toml``,
on both courses with contact; the contact arc in the cluttered room only; the default
tip-cell M3 nowhere, as it drives M2's trajectory), are in docs/memory.md.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tacplan.config import DEFAULT, load_config
from tacplan.experiments.trial import LIGHTING, TrialSpecIn, run_trial

SUCCESS_SEEDS = tuple(range(20))          # M3 in Dark on the default figure-8
LIGHTING_SEEDS = (0, 1)                   # tactile trajectories across the three tiers
TACTILE = ("m1", "m2", "m3", "tvfh")
CBV_SEEDS = tuple(range(6))               # CB-V Indoor vs Dark
# The courses where the arm meets things and trials end in a finish: M1 against M3 there.
REVERSAL_COURSES, REVERSAL_SEEDS = ("room-clutter", "dogleg-rubble"), tuple(range(20))
FLEXURE = DEFAULT.replace("memory", arm_contact_bend_deg=6.0).replace(
    "policy", mem_strip_width_m=0.28)     # "m3-flexure": examples/m3-flexure.toml
ARC_M = DEFAULT.tentacle.arm_length_m     # "m3-arc": contacts deposit on the whole arm's arc
ARC_SEEDS = tuple(range(10))
TIMING_KEYS = ("latency_ms", "cpu_share")

Key = tuple[str, str, str, int, int]  # course, policy, lighting, seed, laps


def _run(key: Key) -> dict[str, Any]:
    """One trial → what the tests compare (picklable)."""
    course, policy, lighting, seed, laps = key
    cfg = DEFAULT
    if policy == "m3-flexure":
        policy, cfg = "m3", FLEXURE
    elif policy == "m3-arc":
        policy, cfg = "m3", DEFAULT.replace("memory", contact_arc_m=ARC_M)
    r = run_trial(TrialSpecIn(course, policy, lighting, seed, laps, None), cfg)
    return {"summary": r.metrics.to_json_dict(), "end": r.end, "true_xy": r.true_xy}


def _keys() -> list[Key]:
    keys: list[Key] = [("figure8", "m3", "dark", s, 1) for s in SUCCESS_SEEDS]
    keys += [("figure8", p, light, s, 1) for p in TACTILE for light in LIGHTING
             for s in LIGHTING_SEEDS]
    keys += [("figure8", "cbv", light, s, 1) for light in ("indoor", "dark") for s in CBV_SEEDS]
    keys += [(c, p, "dark", s, 1) for c in REVERSAL_COURSES for p in ("m1", "m3-flexure")
             for s in REVERSAL_SEEDS]
    keys += [("room-clutter", "m3-arc", "dark", s, 1) for s in ARC_SEEDS]
    return list(dict.fromkeys(keys))


@pytest.fixture(scope="module")
def trials() -> dict[Key, dict[str, Any]]:
    keys = _keys()
    # spawned, as compare and campaign do: a forked worker inherits whatever this pytest
    # worker ran before (Ray's threads after test_campaign). One CI run lost a worker here
    # ("terminated abruptly") as a python process segfaulted in _raylet.so; not reproduced
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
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


def test_flexure_config_is_the_shipped_example():
    """The variant the reversal test runs is the one users get from the example file."""
    path = Path(__file__).resolve().parents[2] / "examples" / "m3-flexure.toml"
    assert load_config(path) == FLEXURE


@pytest.mark.parametrize("course", REVERSAL_COURSES)
def test_m1_reverses_more_than_m3_on_all_three_sensors(trials, course):
    """The paper's observation (§5: M3 "reduced redundant reversals and oscillations around
    obstacles"), on the courses where the arm meets things, M3 on all three sensors
    (mid-arm contacts from the CNT flexure and joint encoder, J_mem over the body's strip).
    Compared over the seeds on which both finish: a trial that ends in a collision after
    9 s has had no time to reverse, and M1 crashes more (seeds 0-19: room 20/20 each, M1 72
    reversals against 64; dog-leg 11/20 against 20/20, on the 11 both finish 32 against 24,
    M1 more on 4 seeds and fewer on none). The default, tip-cell M3 drives M2's trajectory
    (docs/memory.md), so it is not compared here."""
    runs = {p: [trials[course, p, "dark", s, 1]["summary"] for s in REVERSAL_SEEDS]
            for p in ("m1", "m3-flexure")}
    both = [k for k in range(len(REVERSAL_SEEDS))
            if runs["m1"][k]["success"] and runs["m3-flexure"][k]["success"]]
    assert len(both) >= len(REVERSAL_SEEDS) // 2, both
    rev = {p: sum(runs[p][k]["heading_reversals"] for k in both) for p in runs}
    assert rev["m1"] > rev["m3-flexure"], rev
    wins = {p: sum(r["success"] for r in runs[p]) for p in runs}
    assert wins["m3-flexure"] >= wins["m1"], wins


def test_contact_arc_m3_reverses_less_than_m1_in_the_cluttered_room(trials):
    """The contact-arc reading, where it holds: memory on the whole bent arm lies in free
    space, so rays toward a just-touched obstacle cost more before d_free cuts them and M3
    commits to one side instead of swinging back (seeds 0-9: M1 38, M3-arc 28, both 10/10).
    In the rubble dog-leg the same arc doubles the reversals (15 against 32): it lays memory
    across the lane in front of the body (docs/memory.md)."""
    runs = {p: [trials["room-clutter", p, "dark", s, 1]["summary"] for s in ARC_SEEDS]
            for p in ("m1", "m3-arc")}
    rev = {p: sum(r["heading_reversals"] for r in runs[p]) for p in runs}
    wins = {p: sum(r["success"] for r in runs[p]) for p in runs}
    assert rev["m1"] > rev["m3-arc"], rev
    assert wins["m3-arc"] >= wins["m1"], wins


def test_same_seed_gives_the_same_summary(trials):
    again = _run(("figure8", "m3", "dark", 0, 1))
    first = trials["figure8", "m3", "dark", 0, 1]
    assert _untimed(again["summary"]) == _untimed(first["summary"])
    np.testing.assert_array_equal(again["true_xy"], first["true_xy"])
    assert set(TIMING_KEYS) <= set(first["summary"])
