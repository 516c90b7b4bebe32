"""``tacplan report`` on the fixture campaign: every table and figure rendered, Markdown and
HTML, the printed paths, and bad input that writes nothing."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image as mpimg
import pytest

from tacplan.cli import Parser, build_parser
from tacplan.cli.report_cmd import register
from tacplan.errors import TacplanError
from tacplan.experiments import report as R
from tests.experiments.test_report import fixture_rows, results_dir

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    """Parse with a parser built from :func:`register` and run like ``tacplan.cli.main``."""
    parser = Parser(prog="tacplan")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(list(argv))
    try:
        code = int(args.func(args) or 0)
    except TacplanError as exc:
        print(f"tacplan: error: {exc}")
        code = 2
    out = capsys.readouterr()
    return code, out.out, out.err


def check_pngs(folder: Path, keys) -> None:
    for key in keys:
        p = folder / R.FIGURES[key][0]
        assert p.read_bytes()[:8] == PNG_MAGIC
        h, w = mpimg.imread(p).shape[:2]
        assert h > 200 and w > 300


def test_report_markdown_renders_every_table_and_figure(tmp_path, capsys):
    d = results_dir(tmp_path)
    code, out, err = run(capsys, "report", str(d))
    assert code == 0, out + err
    folder = d / "report"
    md = (folder / "report.md").read_text()
    assert out.splitlines()[0] == f"report: {folder / 'report.md'}"
    printed = [line.removeprefix("figure: ") for line in out.splitlines()[1:]]
    assert printed == [str(folder / f) for f, _ in R.FIGURES.values()]
    check_pngs(folder, R.FIGURES)
    for title in ("Table 3. Command disagreement by algorithm × lighting",
                  "Table 4. Command disagreement by algorithm",
                  "Table 5. Command disagreement by lighting", "Success rate",
                  "Policy latency", "Repeated-measures ANOVA", "TOST equivalence",
                  "Pairwise contrasts", "Predictive validity of the early predictors",
                  "The campaign beside the paper"):
        assert f"**{title}" in md, title
    for file, caption in R.FIGURES.values():
        assert f"![{caption}]({file})" in md
    assert "Figure 6 shows the mean ground speed distance_m / time_s" in md
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]  # no temp files


def test_report_html_is_self_contained_with_html_tables(tmp_path, capsys):
    d = results_dir(tmp_path)
    out_dir = tmp_path / "html"
    code, out, _ = run(capsys, "report", str(d), "--format", "html", "--out", str(out_dir))
    assert code == 0
    page = (out_dir / "report.html").read_text()
    assert f"report: {out_dir / 'report.html'}" in out

    class Collect(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tags: list[str] = []
            self.src: list[str] = []

        def handle_starttag(self, tag, attrs):
            self.tags.append(tag)
            if tag in ("img", "link", "script"):
                self.src.append(dict(attrs).get("src") or dict(attrs).get("href"))

    c = Collect()
    c.feed(page)
    assert c.tags.count("table") == 10
    assert sorted(c.src) == sorted(f for f, _ in R.FIGURES.values())  # relative, no other
    check_pngs(out_dir, R.FIGURES)
    assert not (d / "report").exists()


def test_report_without_tt_columns_renders_the_rest(tmp_path, capsys):
    d = results_dir(tmp_path, fixture_rows().drop(columns=list(R.TT_COLUMNS)))
    code, out, _ = run(capsys, "report", str(d))
    assert code == 0
    md = (d / "report" / "report.md").read_text()
    assert "Not computed: rows.csv has no TT columns" in md
    assert not (d / "report" / R.FIGURES["fig10"][0]).exists()
    check_pngs(d / "report", [k for k in R.FIGURES if k != "fig10"])
    assert md.count("![") == 5 and "fig10" not in out


def test_a_figure_the_new_report_does_not_draw_is_removed(tmp_path, capsys):
    d = results_dir(tmp_path)
    assert run(capsys, "report", str(d))[0] == 0
    fig10 = d / "report" / R.FIGURES["fig10"][0]
    assert fig10.exists()
    fixture_rows().drop(columns=list(R.TT_COLUMNS)).to_csv(d / "rows.csv", index=False)
    assert run(capsys, "report", str(d))[0] == 0
    assert not fig10.exists() and (d / "report" / R.FIGURES["fig9"][0]).exists()


def test_report_is_registered_in_the_tacplan_command():
    args = build_parser().parse_args(["report", "some/dir", "--format", "html"])
    assert args.func.__module__ == "tacplan.cli.report_cmd" and args.format == "html"


@pytest.mark.parametrize("case", ["no_rows", "empty_rows", "missing_columns", "bad_manifest"])
def test_bad_input_is_an_error_and_writes_nothing(tmp_path, capsys, case):
    d = results_dir(tmp_path)
    out_dir = tmp_path / "out"
    # an earlier report is left exactly as it was
    code, _, _ = run(capsys, "report", str(d), "--out", str(out_dir))
    assert code == 0
    before = {p.name: p.read_bytes() for p in out_dir.iterdir()}
    fresh = tmp_path / "fresh"
    if case == "no_rows":
        (d / "rows.csv").unlink()
        want = r"no rows \(rows.csv or rows.parquet\)"
    elif case == "empty_rows":
        fixture_rows().iloc[:0].to_csv(d / "rows.csv", index=False)
        want = "rows.csv: no rows"
    elif case == "missing_columns":
        fixture_rows().drop(columns=["success", "latency_p99_ms"]).to_csv(d / "rows.csv",
                                                                          index=False)
        want = re.escape(f"{d / 'rows.csv'}: missing column(s) success, latency_p99_ms")
    else:
        (d / "campaign.json").write_text('{"design": ')
        want = "campaign.json: manifest does not parse"
    for target in (out_dir, fresh):
        code, out, _ = run(capsys, "report", str(d), "--out", str(target))
        assert code == 2 and re.search(want, out), out
    assert {p.name: p.read_bytes() for p in out_dir.iterdir()} == before
    assert not fresh.exists()


def test_bad_format_and_out_that_is_a_file(tmp_path, capsys):
    from tacplan.plot.report import write_report

    d = results_dir(tmp_path)
    with pytest.raises(TacplanError, match="--format 'pdf'"):
        write_report(d, "pdf")
    f = tmp_path / "file"
    f.write_text("x")
    code, out, _ = run(capsys, "report", str(d), "--out", str(f))
    assert code == 2 and "exists and is not a folder" in out
    assert f.read_text() == "x"


def test_all_successful_trials_still_draw_figure_10_and_say_why_no_auc(tmp_path, capsys):
    import warnings

    d = results_dir(tmp_path, fixture_rows().assign(success=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. matplotlib's empty-legend warning
        code, _, _ = run(capsys, "report", str(d))
    assert code == 0
    check_pngs(d / "report", ["fig10"])
    assert "AUC needs successes and failures" in (d / "report" / "report.md").read_text()
