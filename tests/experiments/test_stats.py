"""The campaign statistics against statsmodels/scipy references and hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint
from statsmodels.stats.weightstats import ttost_ind

from tacplan.errors import InputError
from tacplan.experiments import stats as S


def frame(ys: dict[tuple[str, str], list[float]], **cols) -> pd.DataFrame:
    """Rows from ``{(algorithm, lighting): [y per replicate]}``."""
    rows = []
    for (alg, light), v in ys.items():
        for r, y in enumerate(v):
            rows.append({"algorithm": alg, "lighting": light, "course": "c", "replicate": r,
                         "status": "ok", "success": True, "rate_of_advance_mps": y,
                         **{k: f(alg, light, r) for k, f in cols.items()}})
    return pd.DataFrame(rows)


def synthetic(rng, subjects=6, algs=("m1", "m3", "cbv"), tiers=("indoor", "dark"),
              effect=0.02) -> pd.DataFrame:
    ys = {}
    subj = rng.normal(0, 0.005, subjects)
    for a in algs:
        for t in tiers:
            ys[(a, t)] = list(0.25 + effect * (a == "cbv") - 0.01 * (t == "dark") + subj
                              + rng.normal(0, 0.01, subjects))
    return frame(ys)


# ----------------------------------------------------------------------------- ANOVA


def _rm_ss_by_hand(y: np.ndarray) -> dict[str, tuple[float, float, float, float]]:
    """Two-way RM ANOVA of y[s, a, b] by the textbook sums of squares: effect →
    (F, df1, df2, SS_effect / (SS_effect + SS_error))."""
    n, p, q = y.shape
    g = y.mean()
    ma, mb, ms = y.mean(axis=(0, 2)), y.mean(axis=(0, 1)), y.mean(axis=(1, 2))
    mab, mas, mbs = y.mean(axis=0), y.mean(axis=2), y.mean(axis=1)
    ss_a = n * q * ((ma - g) ** 2).sum()
    ss_b = n * p * ((mb - g) ** 2).sum()
    ss_ab = n * ((mab - ma[:, None] - mb[None, :] + g) ** 2).sum()
    ss_as = q * ((mas - ms[:, None] - ma[None, :] + g) ** 2).sum()
    ss_bs = p * ((mbs - ms[:, None] - mb[None, :] + g) ** 2).sum()
    resid = (y - mab[None] - mas[:, :, None] - mbs[:, None, :] + ma[None, :, None]
             + mb[None, None, :] + ms[:, None, None] - g)
    ss_abs = (resid ** 2).sum()
    out = {}
    for name, ss, sse, d1, d2 in (("A", ss_a, ss_as, p - 1, (p - 1) * (n - 1)),
                                  ("B", ss_b, ss_bs, q - 1, (q - 1) * (n - 1)),
                                  ("AB", ss_ab, ss_abs, (p - 1) * (q - 1),
                                   (p - 1) * (q - 1) * (n - 1))):
        out[name] = ((ss / d1) / (sse / d2), d1, d2, ss / (ss + sse))
    return out


def test_rm_anova_balanced_matches_sums_of_squares_by_hand():
    rng = np.random.default_rng(4)
    df = synthetic(rng)
    an = S.rm_anova(df)
    assert an.method == "AnovaRM" and an.subjects == 6 and an.n == 36
    algs, tiers = sorted(set(df.algorithm)), sorted(set(df.lighting))
    y = np.zeros((6, 3, 2))
    for r in df.itertuples():
        y[r.replicate, algs.index(r.algorithm), tiers.index(r.lighting)] = \
            r.rate_of_advance_mps
    ref = _rm_ss_by_hand(y)
    terms = {t.effect: t for t in an.terms}
    for name, eff in (("A", "algorithm"), ("B", "lighting"), ("AB", "algorithm:lighting")):
        f, d1, d2, eta = ref[name]
        t = terms[eff]
        assert t.f == pytest.approx(f, rel=1e-9)
        assert (t.df_num, t.df_den) == (d1, d2)
        assert t.p == pytest.approx(sps.f.sf(f, d1, d2), rel=1e-9)
        assert t.partial_eta_sq == pytest.approx(eta, rel=1e-9)
    assert terms["algorithm"].p < 0.01  # the planted CB-V effect


def test_rm_anova_one_factor_two_levels_is_the_paired_t_test_hand_case():
    # y(m1) = 1, 2, 3; y(m3) = 2, 4, 3: d = 1, 2, 0, d̄ = 1, s_d = 1, t = √3, F = t² = 3,
    # p = 2(1 − T₂(√3)) = 1 − √3/√5 = 0.225403, η²_p = 3/(3 + 2) = 0.6
    df = frame({("m1", "dark"): [1.0, 2.0, 3.0], ("m3", "dark"): [2.0, 4.0, 3.0]})
    an = S.rm_anova(df)
    (t,) = an.terms
    assert an.factors == ("algorithm",) and t.effect == "algorithm"
    assert t.f == pytest.approx(3.0) and (t.df_num, t.df_den) == (1, 2)
    assert t.p == pytest.approx(1 - math.sqrt(3 / 5), abs=1e-9)
    assert t.partial_eta_sq == pytest.approx(0.6)
    assert t.p == pytest.approx(sps.ttest_rel([2.0, 4.0, 3.0], [1.0, 2.0, 3.0]).pvalue)


@pytest.mark.filterwarnings("ignore::statsmodels.tools.sm_exceptions.ConvergenceWarning")
def test_rm_anova_unbalanced_uses_the_mixed_model_with_wald_tests():
    import statsmodels.formula.api as smf

    rng = np.random.default_rng(5)
    df = synthetic(rng, subjects=8, effect=0.03)
    df = df.drop(index=[0, 9, 20]).reset_index(drop=True)  # unbalanced
    assert not S.is_balanced(S._design_frame(df, "rate_of_advance_mps",
                                             ("algorithm", "lighting")),
                             ("algorithm", "lighting"))
    an = S.rm_anova(df)
    assert an.method == "MixedLM" and an.n == len(df)
    terms = {t.effect: t for t in an.terms}
    assert set(terms) == {"algorithm", "lighting", "algorithm:lighting"}
    assert terms["algorithm"].df_num == 2 and terms["algorithm:lighting"].df_num == 2
    assert terms["algorithm"].p < 1e-6 and terms["lighting"].p < 0.05
    assert terms["algorithm:lighting"].p > 0.01
    # reference: statsmodels' own Wald test of the same restriction
    d = df.assign(subject=df.course + "/" + df.replicate.astype(str))
    res = smf.mixedlm("rate_of_advance_mps ~ C(algorithm, Sum) * C(lighting, Sum)", d,
                      groups=d["subject"]).fit(reml=True)
    names = list(res.params.index)
    r = np.zeros((2, len(names)))
    for i, n in enumerate(k for k in names if k.startswith("C(algorithm") and ":" not in k):
        r[i, names.index(n)] = 1.0
    w = res.wald_test(r, scalar=True, use_f=False)
    assert terms["algorithm"].f * 2 == pytest.approx(float(w.statistic), rel=1e-6)
    assert terms["algorithm"].p == pytest.approx(float(w.pvalue), rel=1e-6)
    with pytest.raises(ValueError, match="balanced"):
        S.rm_anova(df, method="anovarm")


def test_rm_anova_drops_failed_rows_and_refuses_too_little():
    rng = np.random.default_rng(6)
    df = synthetic(rng, subjects=4)
    df.loc[3, "status"] = "failed"
    assert S.rm_anova(df).method == "MixedLM"
    with pytest.raises(ValueError, match="two levels"):
        S.rm_anova(frame({("m1", "dark"): [1.0, 2.0]}))
    with pytest.raises(ValueError, match="subjects"):
        S.rm_anova(frame({("m1", "dark"): [1.0], ("m3", "dark"): [2.0]}))


# ----------------------------------------------------------------------------- TOST


def test_tost_ind_matches_statsmodels_and_welch_interval():
    rng = np.random.default_rng(7)
    for na, nb in ((5, 5), (30, 60), (12, 7)):
        a = rng.normal(0.24, 0.02, na)
        b = rng.normal(0.25, 0.03, nb)
        t = S.tost_ind(a, b, 0.08)
        delta = 0.08 * b.mean()
        p, (_, p_low, _), (_, p_upp, _) = ttost_ind(a, b, -delta, delta, usevar="unequal")
        assert (t.low, t.upp) == pytest.approx((-delta, delta))
        assert (t.p_low, t.p_upp, t.p) == pytest.approx((p_low, p_upp, p), rel=1e-10)
        lo, hi = sps.ttest_ind(a, b, equal_var=False).confidence_interval(0.90)
        assert (t.ci_lo, t.ci_hi) == pytest.approx((lo, hi), rel=1e-10)
        # equivalent ⇔ the 90 % interval lies inside the bounds
        assert t.equivalent == (t.low < t.ci_lo and t.ci_hi < t.upp)
        assert (t.n_a, t.n_b) == (na, nb)


def test_tost_ind_hand_case():
    # a = 2, 4, 6 (mean 4, s² 4); b = 1, 2, 3 (mean 2, s² 1); d̄ = 2;
    # se = √(4/3 + 1/3) = 1.290994; ν = (5/3)² / ((4/3)²/2 + (1/3)²/2) = 2.941176;
    # absolute bound 3: p_upp = T_ν((2 − 3)/se), p_low = 1 − T_ν((2 + 3)/se)
    t = S.tost_ind([2.0, 4.0, 6.0], [1.0, 2.0, 3.0], 3.0, relative=False)
    se, nu = math.sqrt(5 / 3), (5 / 3) ** 2 / ((4 / 3) ** 2 / 2 + (1 / 3) ** 2 / 2)
    assert nu == pytest.approx(2.941176, abs=1e-6)
    assert t.p_upp == pytest.approx(sps.t.cdf(-1 / se, nu), rel=1e-9)
    assert t.p_low == pytest.approx(sps.t.sf(5 / se, nu), rel=1e-9)
    assert t.diff == 2.0 and not t.equivalent
    half = sps.t.ppf(0.95, nu) * se
    assert (t.ci_lo, t.ci_hi) == pytest.approx((2 - half, 2 + half))
    # relative bound: δ = 1.5 · mean(b) = 3, the same test
    r = S.tost_ind([2.0, 4.0, 6.0], [1.0, 2.0, 3.0], 1.5)
    assert (r.low, r.upp, r.p) == pytest.approx((t.low, t.upp, t.p))


def test_tost_ind_errors_and_degenerate():
    with pytest.raises(ValueError, match=">= 2 values"):
        S.tost_ind([1.0], [1.0, 2.0], 0.05)
    with pytest.raises(ValueError, match="bound"):
        S.tost_ind([1.0, 2.0], [1.0, 2.0], 0.0)
    with pytest.raises(ValueError, match="reference mean"):
        S.tost_ind([1.0, 2.0], [-1.0, -2.0], 0.05)
    same = S.tost_ind([1.0, 1.0], [1.0, 1.0], 0.05)
    assert same.equivalent and same.p == 0.0


def test_paper_tost_uses_the_paper_bounds():
    rng = np.random.default_rng(8)
    ys = {(a, t): list(rng.normal(0.25 if a == "cbv" else 0.24, 0.01, 10))
          for a in ("m3", "cbv") for t in ("indoor", "outdoor", "dark")}
    df = frame(ys, cpu_share=lambda a, t, r: 0.30 + 0.001 * r + (0.005 if a == "m3" else 0),
               wall_time_s=lambda a, t, r: 40.0 + 0.1 * r)
    doc = S.paper_tost(df)
    tests = {t["label"].split(" ", 3)[-1]: t for t in doc["tests"]}
    assert not doc["errors"]
    for tier, rel in (("indoor", 0.05), ("outdoor", 0.08), ("dark", 0.08)):
        t = tests[f"rate_of_advance {tier}"]
        assert t["relative"] and t["bound"] == rel
        assert t["upp"] == pytest.approx(rel * np.mean(ys[("cbv", tier)]))
    c = tests["cpu_share all"]
    assert not c["relative"] and (c["low"], c["upp"]) == (-0.02, 0.02)
    assert c["n_a"] == 30 and c["equivalent"]  # 0.5 pp apart, ±2 pp bounds
    w = tests["wall_time dark"]
    assert w["upp"] == pytest.approx(0.05 * (40.0 + 0.45)) and w["equivalent"]
    few = S.paper_tost(frame({("m3", "dark"): [0.2], ("cbv", "dark"): [0.2, 0.3]}))
    assert few["errors"] and not [t for t in few["tests"] if "rate" in t["label"]]


# ----------------------------------------------------------------------------- success


def test_success_table_wilson_and_failed_rows():
    df = frame({("m3", "dark"): [0.2] * 10, ("cbv", "dark"): [0.2] * 4})
    df["success"] = [True] * 8 + [False] * 2 + ["true", "false", "True", True]
    df.loc[13, "status"] = "failed"
    tab = {(r["algorithm"], r["lighting"]): r for r in S.success_table(df)}
    m3 = tab[("m3", "dark")]
    # hand case 8/10 (test_compare): [0.490162, 0.943318]
    assert (m3["k"], m3["n"], m3["failed"]) == (8, 10, 0)
    assert (m3["lo"], m3["hi"]) == pytest.approx((0.490162, 0.943318), abs=1e-6)
    cbv = tab[("cbv", "dark")]
    assert (cbv["k"], cbv["n"], cbv["failed"]) == (2, 3, 1)
    lo, hi = proportion_confint(2, 3, method="wilson")
    assert (cbv["lo"], cbv["hi"]) == pytest.approx((lo, hi))


# ----------------------------------------------------------------------------- contrasts


def test_holm_hand_case_and_statsmodels():
    # sorted 0.01, 0.03, 0.04 → 3·0.01 = 0.03, 2·0.03 = 0.06, max(0.06, 1·0.04) = 0.06
    assert S.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    p = np.random.default_rng(9).uniform(0, 0.2, 15)
    assert S.holm(p) == pytest.approx(multipletests(p, method="holm")[1])
    got = S.holm([0.02, math.nan, 0.5])
    assert math.isnan(got[1]) and got[0] == pytest.approx(0.04)


def test_pairwise_contrasts_welch_with_holm_per_tier():
    rng = np.random.default_rng(10)
    df = synthetic(rng, subjects=8, effect=0.03)
    out = S.pairwise_contrasts(df)
    assert len(out) == 6  # 3 pairs × 2 tiers
    for tier in ("indoor", "dark"):
        fam = [c for c in out if c["lighting"] == tier]
        refs = []
        for c in fam:
            a = df[(df.lighting == tier) & (df.algorithm == c["a"])].rate_of_advance_mps
            b = df[(df.lighting == tier) & (df.algorithm == c["b"])].rate_of_advance_mps
            r = sps.ttest_ind(a, b, equal_var=False)
            assert c["t"] == pytest.approx(r.statistic) and c["p"] == pytest.approx(r.pvalue)
            refs.append(r.pvalue)
        holm = multipletests(refs, method="holm")[1]
        assert [c["p_holm"] for c in fam] == pytest.approx(list(holm))
        cbv = [c for c in fam if "cbv" in (c["a"], c["b"])]
        assert all(c["reject"] for c in cbv)


def test_analyse_reports_what_it_cannot_compute():
    rng = np.random.default_rng(11)
    doc = S.analyse(synthetic(rng))
    assert doc["anova_rate_of_advance"]["method"] == "AnovaRM"
    assert doc["tost_m3_cbv"]["tests"] and len(doc["success"]) == 6
    text = S.summary_text(doc)
    assert "AnovaRM" in text and "p_GG" in text
    assert "TOST m3 vs cbv rate_of_advance indoor" in text
    tiny = S.analyse(frame({("m1", "dark"): [0.2]}))
    assert "anova_rate_of_advance" in tiny["errors"] and "tost_m3_cbv" in tiny["errors"]


def test_greenhouse_geisser_epsilon_matches_box_formula_and_bounds():
    rng = np.random.default_rng(12)
    k, n = 4, 9
    y = rng.normal(0, 1, (n, k)) @ rng.normal(0, 1, (k, k))  # non-spherical
    s = np.cov(y, rowvar=False)
    # Box (1954) / Greenhouse–Geisser on the covariance of the k levels:
    # ε = k²(mean diag − mean all)² / ((k − 1)(ΣΣ s_ij² − 2k Σ s̄_i.² + k² s̄²))
    sbar, sdiag, srow = s.mean(), np.diag(s).mean(), s.mean(axis=1)
    box = k * k * (sdiag - sbar) ** 2 / ((k - 1) * ((s ** 2).sum() - 2 * k * (srow ** 2).sum()
                                                    + k * k * sbar ** 2))
    eps = S.gg_epsilon(y, S.helmert(k))
    assert eps == pytest.approx(box, rel=1e-10)
    assert 1 / (k - 1) <= eps <= 1
    h = S.helmert(5)
    assert h @ h.T == pytest.approx(np.eye(4)) and np.abs(h.sum(axis=1)).max() < 1e-12


def test_rm_anova_reports_gg_corrected_p():
    rng = np.random.default_rng(13)
    an = S.rm_anova(synthetic(rng, subjects=7, tiers=("indoor", "outdoor", "dark")))
    for t in an.terms:
        assert 0 < t.gg_epsilon <= 1 and t.p_gg >= t.p - 1e-12
        assert t.p_gg == pytest.approx(sps.f.sf(t.f, t.gg_epsilon * t.df_num,
                                                t.gg_epsilon * t.df_den))


@pytest.mark.filterwarnings("ignore::statsmodels.tools.sm_exceptions.ConvergenceWarning")
def test_complete_subjects_give_the_balanced_core_to_anovarm():
    rng = np.random.default_rng(14)
    df = synthetic(rng, subjects=5)
    extra = df[(df.algorithm == "m3")].assign(replicate=lambda x: x.replicate + 5)
    unbalanced = pd.concat([df, extra], ignore_index=True)  # m3 has 10 replicates
    assert S.rm_anova(unbalanced).method == "MixedLM"
    core = S.rm_anova(unbalanced, complete_only=True)
    ref = S.rm_anova(df)
    assert core.method == "AnovaRM" and core.subjects == 5
    assert [t.f for t in core.terms] == pytest.approx([t.f for t in ref.terms])
    doc = S.analyse(unbalanced)
    assert doc["anova_rate_of_advance_complete"]["subjects"] == 5
    assert "complete subjects" in S.summary_text(doc)


# ----------------------------------------------------------------------------- TT validity


def validity_frame(tt, success, time_s=None, lighting="dark", **extra) -> pd.DataFrame:
    n = len(tt)
    return pd.DataFrame({"algorithm": "m3", "lighting": lighting, "course": "c",
                         "replicate": range(n), "status": "ok", "success": success,
                         "time_s": time_s if time_s is not None else np.linspace(10, 20, n),
                         "tt_early_m": tt, **extra})


def _pv(rows, scope, predictor):
    (v,) = [r for r in rows if r.scope == scope and r.predictor == predictor]
    return v


def test_predictive_validity_hand_computed_auc_with_ties_and_unreachable_tt():
    # successes: 0.1, 0.3, -inf; failures: 0.05, -inf, 0.1 → pairs won 2.5 + 3 + 0.5 of 9
    d = validity_frame([0.1, 0.05, -math.inf, 0.1, 0.3, -math.inf],
                       [True, False, False, False, True, True])
    v = _pv(S.predictive_validity(d), "all", "tt_early_m")
    assert v.auc == pytest.approx(6 / 9)
    assert (v.n, v.n_success, v.sign) == (6, 3, 1)


def test_predictive_validity_hand_computed_r2_and_baseline_orientation():
    # successes' (tt, time): (0.1, 10), (0.2, 8), (0.3, 7): r² = 0.09 / (0.02 · 14/3) = 27/28
    d = validity_frame([0.1, 0.2, 0.3, 0.0], [True, True, True, False], [10.0, 8.0, 7.0, 30.0],
                       contact_rate_early_hz=[1.0, 2.0, 3.0, 4.0],
                       dwell_early_frac=[0.4, 0.3, 0.2, 0.1])
    rows = S.predictive_validity(d)
    tt = _pv(rows, "dark", "tt_early_m")
    assert tt.r2 == pytest.approx(27 / 28) and tt.n_time == 3
    # more contacts and more dwell mean harder going: negated, the fewest contacts (the
    # failure has the most) give AUC 1; the failure dwells least, so dwell gives AUC 0
    assert _pv(rows, "dark", "contact_rate_early_hz").auc == 1.0
    assert _pv(rows, "dark", "contact_rate_early_hz").sign == -1
    assert _pv(rows, "dark", "dwell_early_frac").auc == 0.0
    assert [r.scope for r in rows] == ["dark"] * 3 + ["all"] * 3


def test_predictive_validity_against_scipy_per_tier():
    rng = np.random.default_rng(3)
    parts = []
    for tier in ("indoor", "outdoor", "dark"):
        n = 25
        tt = np.round(rng.normal(0.1, 0.05, n), 2)  # rounded: ties
        tt[:2] = -math.inf
        succ = tt + rng.normal(0, 0.05, n) > 0.08
        parts.append(validity_frame(tt, succ, rng.uniform(30, 90, n), tier,
                                    contact_rate_early_hz=rng.uniform(0, 3, n),
                                    dwell_early_frac=rng.uniform(0, 1, n)))
    d = pd.concat(parts, ignore_index=True)
    rows = S.predictive_validity(d)
    for scope in ("indoor", "outdoor", "dark", "all"):
        part = d if scope == "all" else d[d["lighting"] == scope]
        y = part["success"].to_numpy(bool)
        for col, sign, _ in S.PREDICTORS:
            x = sign * part[col].to_numpy(float)
            u = sps.mannwhitneyu(x[y], x[~y]).statistic
            v = _pv(rows, scope, col)
            assert v.auc == pytest.approx(u / (y.sum() * (~y).sum()), abs=1e-12)
            fin = y & np.isfinite(x)
            ref = sps.linregress(x[fin], part["time_s"].to_numpy(float)[fin]).rvalue ** 2
            assert v.r2 == pytest.approx(ref, rel=1e-9) and v.n_time == fin.sum()


def test_predictive_validity_degenerate_cases():
    one_class = validity_frame([0.1, 0.2, 0.3], [True, True, True])
    v = _pv(S.predictive_validity(one_class), "all", "tt_early_m")
    assert math.isnan(v.auc) and "successes and failures" in v.note
    assert v.r2 == pytest.approx(sps.linregress([0.1, 0.2, 0.3],
                                                np.linspace(10, 20, 3)).rvalue ** 2)
    few = validity_frame([0.1, 0.2, 0.3], [True, False, True])
    assert math.isnan(_pv(S.predictive_validity(few), "all", "tt_early_m").r2)
    nan_pred = validity_frame([0.1, math.nan, 0.3, 0.0], [True, False, True, False])
    assert _pv(S.predictive_validity(nan_pred), "all", "tt_early_m").n == 3
    assert S.predictive_validity(one_class.drop(columns="tt_early_m")) == ()
    failed = one_class.assign(status=["ok", "failed", "ok"])
    assert _pv(S.predictive_validity(failed), "all", "tt_early_m").n == 2
    with pytest.raises(InputError, match="time_s"):
        S.predictive_validity(one_class.drop(columns="time_s"))


@given(st.lists(st.tuples(st.sampled_from([-math.inf, 0.0, 0.1, 0.2, 0.5]), st.booleans()),
                min_size=2, max_size=30))
def test_auc_of_negated_scores_is_the_complement_and_roc_area_is_the_auc(pairs):
    x = np.array([p[0] for p in pairs])
    y = np.array([p[1] for p in pairs])
    if y.all() or not y.any():
        return
    d = validity_frame(x, y)
    up = _pv(S.predictive_validity(d), "all", "tt_early_m").auc
    down = _pv(S.predictive_validity(d, (("tt_early_m", -1, ""),)), "all", "tt_early_m").auc
    assert up + down == pytest.approx(1.0)
    fpr, tpr = S.roc_curve(x, y)
    assert fpr[0] == tpr[0] == 0.0 and fpr[-1] == tpr[-1] == 1.0
    assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
    assert np.trapezoid(tpr, fpr) == pytest.approx(up)


def test_roc_curve_needs_both_classes():
    with pytest.raises(ValueError, match="positive and one negative"):
        S.roc_curve([0.1, 0.2], [True, True])
