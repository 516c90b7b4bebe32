"""The report's tables against pandas/scipy/statsmodels recomputations of the fixture
(``tests/data/report_rows.csv``, written by ``tests/data/make_report_rows.py``), its bad
input, and the files it writes."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint
from statsmodels.stats.weightstats import ttost_ind

from tacplan.errors import InputError
from tacplan.experiments import report as R
from tacplan.experiments import stats as S

DATA = Path(__file__).resolve().parent.parent / "data"
ROWS = DATA / "report_rows.csv"
MANIFEST = DATA / "report_campaign.json"


def results_dir(tmp_path: Path, rows: pd.DataFrame | None = None, name: str = "camp") -> Path:
    """A results folder holding the fixture (or ``rows``) and its manifest."""
    d = tmp_path / name
    d.mkdir()
    if rows is None:
        shutil.copy(ROWS, d / "rows.csv")
    else:
        rows.to_csv(d / "rows.csv", index=False)
    shutil.copy(MANIFEST, d / "campaign.json")
    return d


def fixture_rows() -> pd.DataFrame:
    return pd.read_csv(ROWS)


def ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = results_dir(tmp_path_factory.mktemp("r"))
    res = R.load_results(d)
    return res, R.build_report(res)


def test_fixture_is_the_documented_shape():
    df = fixture_rows()
    assert len(df) == 54 and (df["status"] == "failed").sum() == 1
    assert df.groupby(["algorithm", "lighting"]).size().eq(6).all()
    assert np.isneginf(df["tt_early_m"]).sum() == 2


# ----------------------------------------------------------------------------- Tables 3-5


@pytest.mark.parametrize("key,by", [("table3", ["algorithm", "lighting"]),
                                    ("table4", ["algorithm"]), ("table5", ["lighting"])])
def test_disagreement_tables_match_pandas(built, key, by):
    _, rep = built
    t = rep.tables[key]
    ref = ok(fixture_rows()).groupby(by)["command_disagreement"].agg(
        ["count", "mean", "median", "std", "min", "max"])
    assert t.columns[len(by):] == ("Count", "Mean", "Median", "Std", "Min", "Max")
    assert len(t.rows) == len(ref)
    labels = {**{v: k for k, v in R.ALG_LABELS.items()}, **{v: k for k, v in
                                                           R.LIGHT_LABELS.items()}}
    for row in t.rows:
        k = tuple(labels[x] for x in row[:len(by)])
        want = ref.loc[k if len(by) > 1 else k[0]]
        assert row[len(by)] == want["count"]
        assert row[len(by) + 1:] == pytest.approx(tuple(want.iloc[1:]), rel=1e-12)
    means = [r[len(by) + 1] for r in t.rows]
    assert means == sorted(means)  # the paper's order


def test_disagreement_labels_are_the_papers(built):
    _, rep = built
    assert {r[0] for r in rep.tables["table4"].rows} == {"M1", "M3", "CBV"}
    assert {r[0] for r in rep.tables["table5"].rows} == {"Indoor", "Outdoor", "Dark"}
    assert R.alg_label("tdstar") == "TDSTARLITE" and R.alg_label("tvfh") == "TVFH"
    assert R.alg_label("layered-dstar") == "LAYERED-DSTAR"
    assert R.alg_label("layered-rrtstar") == "LAYERED-RRTSTAR"
    assert R.alg_label("new-thing") == "NEW-THING"


def test_failed_trials_stay_out_of_the_tables(built):
    _, rep = built
    (m1dark,) = [r for r in rep.tables["table3"].rows if r[:2] == ("M1", "Dark")]
    assert m1dark[2] == 5


# ----------------------------------------------------------------------------- success, latency


def test_success_table_matches_counts_and_wilson(built):
    _, rep = built
    df = fixture_rows()
    t = rep.tables["success"]
    for alg, light, k, n, rate, lo, hi, failed in t.rows:
        a = {v: k_ for k_, v in R.ALG_LABELS.items()}[alg]
        g = df[df["algorithm"] == a]
        if light != "all":
            g = g[g["lighting"] == {v: k_ for k_, v in R.LIGHT_LABELS.items()}[light]]
        g_ok = ok(g)
        assert (k, n, failed) == (g_ok["success"].sum(), len(g_ok), len(g) - len(g_ok))
        assert rate == pytest.approx(k / n)
        assert (lo, hi) == pytest.approx(proportion_confint(k, n, 0.05, method="wilson"))
    assert len(t.rows) == 9 + 3


def test_latency_table_matches_pandas_medians(built):
    _, rep = built
    d = ok(fixture_rows())
    rows = {r[0]: r for r in rep.tables["latency"].rows}
    for label, g in [*((R.alg_label(a), g) for a, g in d.groupby("algorithm")), ("all", d)]:
        r = rows[label]
        assert r[1] == len(g)
        assert r[2:] == pytest.approx((g["latency_p50_ms"].median(),
                                       g["latency_p95_ms"].median(),
                                       g["latency_p99_ms"].median(),
                                       g["latency_p99_ms"].max()))


# ----------------------------------------------------------------------------- statistics


def test_anova_table_is_the_stats_analysis(built):
    _, rep = built
    df = fixture_rows()
    mixed, core = S.rm_anova(df), S.rm_anova(df, complete_only=True)
    assert mixed.method == "MixedLM" and core.method == "AnovaRM"  # one failed trial
    rows = rep.tables["anova"].rows
    assert len(rows) == len(mixed.terms) + len(core.terms)
    for row, term in zip(rows, (*mixed.terms, *core.terms), strict=True):
        assert row[1] == term.effect
        assert row[2:6] == pytest.approx((term.f, term.df_num, term.df_den, term.p))
        assert row[8] == pytest.approx(term.partial_eta_sq)
    # partial eta² of AnovaRM is F·df1 / (F·df1 + df2)
    for row in rows[len(mixed.terms):]:
        assert row[8] == pytest.approx(row[2] * row[3] / (row[2] * row[3] + row[4]))


def test_tost_table_matches_statsmodels(built):
    _, rep = built
    d = ok(fixture_rows())
    rows = {r[0]: r for r in rep.tables["tost"].rows}
    assert len(rows) == 3 + 4 + 4
    for tier, rel in (("indoor", 0.05), ("outdoor", 0.08), ("dark", 0.08)):
        part = d[d["lighting"] == tier]
        a = part.loc[part["algorithm"] == "m3", "rate_of_advance_mps"].to_numpy()
        b = part.loc[part["algorithm"] == "cbv", "rate_of_advance_mps"].to_numpy()
        delta = rel * b.mean()
        p, _, _ = ttost_ind(a, b, -delta, delta, usevar="unequal")
        r = rows[f"rate_of_advance {tier}"]
        assert r[1:4] == pytest.approx((-delta, delta, a.mean() - b.mean()))
        assert r[6] == pytest.approx(p)
        assert r[7] == ("equivalent" if p < 0.05 else "not shown equivalent")
    cpu = rows["cpu_share all"]
    a = d.loc[d["algorithm"] == "m3", "cpu_share"].to_numpy()
    b = d.loc[d["algorithm"] == "cbv", "cpu_share"].to_numpy()
    assert cpu[1:4] == pytest.approx((-0.02, 0.02, a.mean() - b.mean()))
    assert cpu[6] == pytest.approx(ttost_ind(a, b, -0.02, 0.02, usevar="unequal")[0])
    wall = rows["wall_time dark"]
    part = d[d["lighting"] == "dark"]
    b = part.loc[part["algorithm"] == "cbv", "wall_time_s"].to_numpy()
    assert wall[2] == pytest.approx(0.05 * b.mean())


def test_contrasts_table_matches_scipy_and_holm(built):
    _, rep = built
    d = ok(fixture_rows())
    rows = rep.tables["contrasts"].rows
    assert len(rows) == 9
    assert [r[0] for r in rows] == ["Indoor"] * 3 + ["Outdoor"] * 3 + ["Dark"] * 3
    inv = {v: k for k, v in R.ALG_LABELS.items()}
    for light in ("Indoor", "Outdoor", "Dark"):
        fam = [r for r in rows if r[0] == light]
        part = d[d["lighting"] == light.lower()]
        ps = []
        for r in fam:
            a = part.loc[part["algorithm"] == inv[r[1]], "rate_of_advance_mps"]
            b = part.loc[part["algorithm"] == inv[r[2]], "rate_of_advance_mps"]
            tt = sps.ttest_ind(a, b, equal_var=False)
            assert r[5:8] == pytest.approx((a.mean() - b.mean(), tt.statistic, tt.pvalue))
            ps.append(tt.pvalue)
        holm = multipletests(ps, method="holm")[1]
        assert [r[8] for r in fam] == pytest.approx(list(holm))
        assert [r[9] for r in fam] == [bool(h < 0.05) for h in holm]


def test_validity_table_matches_mann_whitney(built):
    _, rep = built
    d = ok(fixture_rows())
    t = rep.tables["validity"]
    assert len(t.rows) == 4 * 3
    label = {lab: (c, s) for c, s, lab in S.PREDICTORS}
    for scope, pred, n, n_succ, auc, n_time, r2, _note in t.rows:
        part = d if scope == "all" else d[d["lighting"] == scope.lower()]
        col, sign = label[pred]
        x, y = sign * part[col].to_numpy(float), part["success"].to_numpy(bool)
        keep = ~np.isnan(x)
        x, y = x[keep], y[keep]
        u = sps.mannwhitneyu(x[y], x[~y]).statistic
        assert (n, n_succ) == (x.size, y.sum())
        assert auc == pytest.approx(u / (y.sum() * (~y).sum()))
        fin = y & np.isfinite(x)
        tm = part["time_s"].to_numpy(float)[keep]
        assert n_time == fin.sum()
        assert r2 == pytest.approx(sps.linregress(x[fin], tm[fin]).rvalue ** 2)


# ----------------------------------------------------------------------------- the paper


def test_paper_comparison_values_and_verdicts(built):
    _, rep = built
    d = ok(fixture_rows())
    rows = {r[0]: r for r in rep.tables["paper"].rows}
    # CB-V Indoor 3/6: Wilson [0.188, 0.812] excludes the paper's 86.7 %
    assert rows["success CBV Indoor"][2].startswith("50.0 % (3/6")
    assert rows["success CBV Indoor"][3].startswith("differs")
    assert rows["success M3 Outdoor"][3].startswith("consistent")
    for tier in ("indoor", "outdoor", "dark"):
        part = d[d["lighting"] == tier]
        a = part.loc[part["algorithm"] == "m3", "rate_of_advance_mps"].mean()
        b = part.loc[part["algorithm"] == "cbv", "rate_of_advance_mps"].mean()
        r = rows[f"RoA gap M3 behind CBV, {R.light_label(tier)}"]
        assert r[2].startswith(f"{100 * (b - a) / b:.1f} %")
    assert rows["RoA gap M3 behind CBV, Dark"][3] == "differs: M3 is ahead of CBV here"
    m3 = d.loc[d["algorithm"] == "m3", "command_disagreement"]
    assert rows["Table 4 mean disagreement M3"][2].startswith(f"{m3.mean():.3f} (n 18")
    assert rows["Table 4 mean disagreement M2"][2] == "not in this campaign"
    assert rows["policy latency p50"][2].startswith(f"{d['latency_p50_ms'].median():.3g} ms")
    assert rows["policy latency p50"][3].startswith("differs")
    assert rows["trials"][1:3] == ("660", "54 (53 status ok)")


# ----------------------------------------------------------------------------- TT, speed


def test_without_tt_columns_the_section_says_so_and_the_rest_is_there(tmp_path):
    df = fixture_rows().drop(columns=list(R.TT_COLUMNS))
    res = R.load_results(results_dir(tmp_path, df))
    rep = R.build_report(res)
    assert "validity" not in rep.tables
    assert rep.validity_note.startswith("Not computed: rows.csv has no TT columns")
    assert {"table3", "table4", "table5", "success", "latency", "anova", "tost",
            "contrasts", "paper"} <= set(rep.tables)
    text = R.render_markdown(rep)
    assert "Not computed: rows.csv has no TT columns (tt_early_m" in text


def test_partial_tt_columns_are_said(tmp_path):
    df = fixture_rows().drop(columns=["dwell_early_frac"])
    rep = R.build_report(R.load_results(results_dir(tmp_path, df)))
    assert rep.validity_note.startswith("Partial: rows.csv lacks dwell_early_frac")
    assert len(rep.tables["validity"].rows) == 4 * 2


def test_speed_is_the_commanded_column_when_present_else_labelled_ground_speed():
    df = fixture_rows()
    col, label, note = R.speed_column(df)
    assert col == "derived" and "distance_m / time_s" in label and R.COMMANDED_SPEED in note
    d = R.speed_values(df)
    assert len(d) == 53
    assert d["speed_mps"].to_numpy() == pytest.approx(
        (ok(df)["distance_m"] / ok(df)["time_s"]).to_numpy())
    df2 = df.assign(commanded_speed_mps=0.3)
    assert R.speed_column(df2) == ("commanded_speed_mps", "mean commanded speed (m/s)", "")
    assert (R.speed_values(df2)["speed_mps"] == 0.3).all()


# ----------------------------------------------------------------------------- rendering


def test_markdown_and_html_hold_every_table(built):
    _, rep = built
    rep = R.with_figures(rep, tuple(R.FIGURES))
    md, page = R.render_markdown(rep), R.render_html(rep)
    for t in rep.tables.values():
        assert f"**{t.title}**" in md
        assert f"<caption>{t.title.replace('&', '&amp;')}</caption>" in page
    for file, _ in R.FIGURES.values():
        assert f"]({file})" in md and f'src="{file}"' in page
    assert page.count("<table>") == len(rep.tables)
    assert "| CBV | Indoor | 6 |" in md  # Table 3's first row
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "http" not in page.split("<body>")[0]  # self-contained: no external style


def test_cells_format_missing_and_infinite_values():
    assert R.fmt(None, ".3f") == "—" and R.fmt(math.nan, ".3f") == "—"
    assert R.fmt(-math.inf, ".3f") == "-inf" and R.fmt(True, "") == "yes"
    assert R.fmt(0.12345, ".3f") == "0.123" and R.fmt(5.0, "d") == "5"
    assert R.fmt("a|b", "") == "a|b"


# ----------------------------------------------------------------------------- bad input


def test_folder_without_rows(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    with pytest.raises(InputError, match=r"empty: no rows \(rows.csv or rows.parquet\)"):
        R.load_results(d)
    with pytest.raises(InputError, match="not a results folder"):
        R.load_results(tmp_path / "nope")


def test_rows_file_with_a_header_only(tmp_path):
    d = results_dir(tmp_path, fixture_rows().iloc[:0])
    with pytest.raises(InputError, match=r"rows.csv: no rows"):
        R.load_results(d)
    (d / "rows.csv").write_text("")
    with pytest.raises(InputError, match=r"rows.csv: cannot read"):
        R.load_results(d)


def test_missing_columns_are_named_with_the_file(tmp_path):
    d = results_dir(tmp_path, fixture_rows().drop(columns=["command_disagreement", "status"]))
    with pytest.raises(InputError) as exc:
        R.load_results(d)
    msg = str(exc.value)
    assert str(d / "rows.csv") in msg and "status" in msg and "command_disagreement" in msg


def test_manifest_that_does_not_parse_or_is_missing(tmp_path):
    d = results_dir(tmp_path)
    (d / "campaign.json").write_text("{not json")
    with pytest.raises(InputError, match=r"campaign.json: manifest does not parse"):
        R.load_results(d)
    (d / "campaign.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="not a JSON object"):
        R.load_results(d)
    (d / "campaign.json").unlink()
    with pytest.raises(InputError, match="no campaign manifest"):
        R.load_results(d)


def test_no_trial_ok(tmp_path):
    d = results_dir(tmp_path, fixture_rows().assign(status="failed"))
    with pytest.raises(InputError, match="none of the 54 trials has status ok"):
        R.load_results(d)


def test_parquet_rows_when_no_csv(tmp_path):
    pytest.importorskip("pyarrow")
    d = results_dir(tmp_path)
    df = pd.read_csv(d / "rows.csv")
    (d / "rows.csv").unlink()
    df.to_parquet(d / "rows.parquet", index=False)
    rep = R.build_report(R.load_results(d))
    assert rep.tables["table4"].rows == R.build_report(
        R.load_results(results_dir(tmp_path, name="b"))).tables["table4"].rows
    assert json.loads((d / "campaign.json").read_text())["design"] == "fixture"


def test_equal_means_keep_the_usual_order():
    df = pd.DataFrame({"algorithm": ["m3", "m1"] * 3, "status": "ok",
                       "lighting": ["dark", "dark", "indoor", "indoor", "outdoor", "outdoor"],
                       "command_disagreement": 0.25})
    t = R.disagreement_table(df, ("algorithm", "lighting"), "t3", "")
    assert [r[:2] for r in t.rows] == [("M1", "Indoor"), ("M1", "Outdoor"), ("M1", "Dark"),
                                       ("M3", "Indoor"), ("M3", "Outdoor"), ("M3", "Dark")]
