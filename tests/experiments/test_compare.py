"""The paired statistics of ``tacplan compare`` against scipy/statsmodels and by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as sps
from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.proportion import proportion_confint
from statsmodels.stats.weightstats import ttost_paired

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.experiments import compare as C


def test_mean_ci_matches_scipy_t_interval():
    rng = np.random.default_rng(1)
    for n in (2, 3, 7, 30):
        x = rng.normal(0.25, 0.03, n)
        ci = C.mean_ci(x)
        lo, hi = sps.t.interval(0.95, n - 1, loc=x.mean(), scale=sps.sem(x))
        assert ci.n == n and ci.mean == pytest.approx(x.mean(), abs=1e-15)
        assert (ci.lo, ci.hi) == pytest.approx((lo, hi), rel=1e-12)
        assert ci.sd == pytest.approx(x.std(ddof=1))


def test_mean_ci_hand_case_and_degenerate():
    # x = 1, 2, 3: mean 2, s = 1, t_{0.975, 2} = 4.302653, half = 4.302653/sqrt(3) = 2.484138
    ci = C.mean_ci([1.0, 2.0, 3.0])
    assert (ci.lo, ci.hi) == pytest.approx((2 - 2.484138, 2 + 2.484138), abs=1e-6)
    one = C.mean_ci([5.0, math.nan])
    assert one.n == 1 and one.mean == 5.0 and math.isnan(one.lo) and math.isnan(one.hi)
    assert C.mean_ci([]).n == 0 and math.isnan(C.mean_ci([]).mean)


def test_paired_difference_matches_ttest_rel():
    rng = np.random.default_rng(2)
    for n in (2, 5, 20):
        a = rng.normal(0.25, 0.03, n)
        b = a - rng.normal(0.01, 0.02, n)
        d = C.paired_difference(a, b)
        ref = sps.ttest_rel(a, b)
        lo, hi = ref.confidence_interval(0.95)
        assert d.t == pytest.approx(ref.statistic, rel=1e-10)
        assert d.p == pytest.approx(ref.pvalue, rel=1e-10)
        assert (d.lo, d.hi) == pytest.approx((lo, hi), rel=1e-10)
        assert d.mean == pytest.approx((a - b).mean())


def test_paired_difference_drops_incomplete_pairs_and_zero_variance():
    a = [1.0, 2.0, math.nan, 4.0, 5.0]
    b = [0.5, 1.0, 3.0, math.nan, 4.0]
    d = C.paired_difference(a, b)
    ref = sps.ttest_rel([1.0, 2.0, 5.0], [0.5, 1.0, 4.0])
    assert d.n == 3 and d.p == pytest.approx(ref.pvalue)
    same = C.paired_difference([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same.mean == 0 and same.p == 1.0 and same.lo == same.hi == 0
    shift = C.paired_difference([2.0, 3.0, 4.0], [1.0, 2.0, 3.0])
    assert shift.p == 0.0 and shift.lo == shift.hi == 1.0 and math.isinf(shift.t)
    with pytest.raises(ValueError, match="length"):
        C.paired_difference([1.0, 2.0], [1.0])


def test_wilson_hand_case_8_of_10():
    # z = 1.959964, z² = 3.841459: centre (8 + 1.920729)/13.841459 = 0.716766,
    # half 1.959964/13.841459 · sqrt(8·2/10 + 3.841459/4) = 0.226579
    w = C.wilson_interval(8, 10)
    assert w.rate == 0.8
    assert (w.lo, w.hi) == pytest.approx((0.490162, 0.943318), abs=1e-6)


def test_wilson_matches_statsmodels():
    for n in (1, 2, 3, 10, 20, 60):
        for k in range(n + 1):
            w = C.wilson_interval(k, n)
            lo, hi = proportion_confint(k, n, alpha=0.05, method="wilson")
            assert (w.lo, w.hi) == pytest.approx((lo, hi), abs=1e-12)
    assert C.wilson_interval(0, 5).lo == 0.0 and C.wilson_interval(5, 5).hi == 1.0
    for k, n in ((-1, 5), (6, 5), (0, 0)):
        with pytest.raises(ValueError):
            C.wilson_interval(k, n)


def test_mcnemar_exact_matches_statsmodels_and_hand_case():
    # A only: 4, B only: 1 → p = 2·(C(5,0) + C(5,1))/2⁵ = 12/32 = 0.375
    a = [True] * 4 + [False] + [True] * 3 + [False] * 2
    b = [False] * 4 + [True] + [True] * 3 + [False] * 2
    m = C.mcnemar_exact(a, b)
    assert (m.b, m.c, m.n) == (4, 1, 10) and m.p == pytest.approx(0.375)
    assert m.diff == pytest.approx(0.3)
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(2, 40))
        xa, xb = rng.random(n) < 0.7, rng.random(n) < 0.6
        table = [[np.sum(xa & xb), np.sum(xa & ~xb)], [np.sum(~xa & xb), np.sum(~xa & ~xb)]]
        ref = mcnemar(table, exact=True).pvalue
        assert C.mcnemar_exact(xa, xb).p == pytest.approx(ref, abs=1e-12)
    assert C.mcnemar_exact([True, False], [True, False]).p == 1.0
    with pytest.raises(ValueError):
        C.mcnemar_exact([True], [True, False])


def test_tost_matches_statsmodels_and_one_sided_tests():
    rng = np.random.default_rng(4)
    for n in (3, 10, 20):
        b = rng.normal(0.25, 0.02, n)
        a = b + rng.normal(0.003, 0.01, n)
        t = C.tost_paired(a, b, 0.08)
        low, upp = -0.08 * b.mean(), 0.08 * b.mean()
        ref_p, (_, p1, _), (_, p2, _) = ttost_paired(a, b, low, upp)
        assert (t.low, t.upp) == pytest.approx((low, upp))
        assert t.p == pytest.approx(ref_p) and t.p_low == pytest.approx(p1)
        assert t.p_upp == pytest.approx(p2)
        d = a - b  # by hand: two one-sided one-sample t-tests on d
        assert t.p_low == pytest.approx(sps.ttest_1samp(d, low, alternative="greater").pvalue)
        assert t.p_upp == pytest.approx(sps.ttest_1samp(d, upp, alternative="less").pvalue)
        lo90, hi90 = sps.t.interval(0.90, n - 1, loc=d.mean(), scale=sps.sem(d))
        assert (t.ci_lo, t.ci_hi) == pytest.approx((lo90, hi90))
        # p < α exactly when the 90 % CI lies inside the bounds
        assert t.equivalent == (low < lo90 and hi90 < upp)


def test_tost_verdicts_and_errors():
    b = np.array([0.25, 0.26, 0.24, 0.25, 0.255, 0.245])
    assert C.tost_paired(b + np.array([1, -1, 1, -1, 1, -1]) * 1e-3, b, 0.05).equivalent
    assert not C.tost_paired(b * 0.85, b, 0.08).equivalent  # 15 % slower: not equivalent
    with pytest.raises(ValueError, match="pairs"):
        C.tost_paired([1.0], [1.0], 0.05)
    with pytest.raises(ValueError, match="reference mean"):
        C.tost_paired([1.0, 2.0], [0.0, 0.0], 0.05)
    assert C.TOST_BOUNDS == {"indoor": 0.05, "outdoor": 0.08, "dark": 0.08}


def _row(arm, seed, roa, success=True, lat=None):
    r = {k: float(seed) for k in C.METRIC_KEYS}
    r.update(arm=arm, policy=arm, seed=seed, end="finish" if success else "stuck",
             success=success, rate_of_advance_mps=roa, wall_time_s=1.0,
             latency_p50_ms=math.nan if lat is None else lat)
    return r


def test_summarise_is_json_ready_and_uses_bounds_of_the_lighting():
    spec = C.CompareSpec(a="layered-dstar", b="m3", lighting="dark", trials=4)
    ra = [_row("a", i, 0.27 + 0.01 * i, success=i != 2) for i in range(4)]
    rb = [_row("b", i, 0.25 + 0.01 * i) for i in range(4)]
    cmp = C.summarise(spec, ra, rb)
    assert cmp.tost is not None and cmp.tost.bound_rel == 0.08
    assert cmp.success_a.k == 3 and cmp.success_b.k == 4 and cmp.mcnemar.c == 1
    roa = cmp.metrics[0]
    assert roa.key == "rate_of_advance_mps" and roa.diff.mean == pytest.approx(0.02)
    doc = json.loads(json.dumps(cmp.to_json_dict(), allow_nan=False))
    assert doc["arms"]["a"]["policy"] == "layered-dstar" and len(doc["arms"]["b"]["trials"]) == 4
    assert doc["arms"]["a"]["summary"]["latency_p50_ms"]["mean"] is None  # all NaN → null
    assert set(doc["tests"]) >= {"paired_difference", "success_mcnemar_exact",
                                 "tost_rate_of_advance"}
    csv_text = C.rows_csv([*ra, *rb])
    assert csv_text.count("\n") == 9 and ",," in csv_text  # NaN latency → empty cell


@pytest.mark.parametrize(("kw", "msg"), [
    ({"a": "nope"}, "--a 'nope'"), ({"b": "m9"}, "--b 'm9'"),
    ({"lighting": "dusk"}, "--lighting 'dusk'"), ({"course": "nowhere"}, "nowhere"),
    ({"trials": 1}, "--trials 1"), ({"workers": 0}, "--workers 0"),
])
def test_bad_spec_fails_before_any_trial(kw, msg, monkeypatch):
    monkeypatch.setattr(C, "run_jobs", lambda *a, **k: pytest.fail("a trial ran"))
    spec = C.CompareSpec(**{"a": "m3", "b": "m1", "trials": 3, **kw})
    with pytest.raises(InputError, match=msg.replace("(", r"\(")):
        C.run_compare(spec, load_config())


def test_reversals_are_also_paired_over_the_seeds_both_finish():
    """The extra row against scipy over a hand-picked subset: seeds where either arm failed
    are left out of both means and of the paired test."""
    spec = C.CompareSpec(a="m1", b="m3", lighting="dark", trials=8)
    rng = np.random.default_rng(3)
    rev_a, rev_b = rng.integers(0, 6, 8), rng.integers(0, 6, 8)
    ok_a = [True, False, True, True, False, True, True, True]
    ok_b = [True, True, True, False, True, True, True, True]
    ra = [{**_row("a", i, 0.2, ok_a[i]), "heading_reversals": float(rev_a[i])} for i in range(8)]
    rb = [{**_row("b", i, 0.2, ok_b[i]), "heading_reversals": float(rev_b[i])} for i in range(8)]
    cmp = C.summarise(spec, ra, rb)
    keys = [m.key for m in cmp.metrics]
    assert keys[keys.index("heading_reversals") + 1] == "heading_reversals_both_finished"
    m = cmp.metrics[keys.index("heading_reversals_both_finished")]
    both = [i for i in range(8) if ok_a[i] and ok_b[i]]
    a, b = rev_a[both].astype(float), rev_b[both].astype(float)
    assert m.a.n == m.b.n == m.diff.n == len(both) == 5
    assert (m.a.mean, m.b.mean) == pytest.approx((a.mean(), b.mean()))
    assert m.diff.p == pytest.approx(sps.ttest_rel(a, b).pvalue, rel=1e-9)
    allrows = cmp.metrics[keys.index("heading_reversals")]
    assert allrows.a.n == 8 and allrows.a.mean == pytest.approx(rev_a.mean())
