"""``tacplan campaign`` end to end on a tiny design (in-process trials), its bad input and
its dry run."""

from __future__ import annotations

import csv
import json

import pytest

from tacplan.cli import Parser
from tacplan.cli.campaign_cmd import Progress, register
from tacplan.errors import TacplanError
from tacplan.experiments import campaign as C
from tests.experiments.test_campaign import tiny_design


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


def test_campaign_end_to_end_writes_rows_stats_and_progress(tmp_path, capsys):
    design = tiny_design(tmp_path, trials=2, algorithms=("m3", "cbv"), lighting=("dark",))
    out = tmp_path / "out"
    code, text, err = run(capsys, "campaign", "--design", str(design), "--workers", "1",
                          "--out", str(out))
    assert code == 0, text + err
    assert "4/4 trials recorded" in text and "0 failed" in text
    assert "ETA" in err and "4/4 trials" in err
    with (out / C.ROWS_CSV).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["algorithm"] for r in rows} == {"m3", "cbv"}
    doc = json.loads((out / "stats.json").read_text())
    assert doc["trials"] == 4 and doc["success"]
    assert "tost_m3_cbv" in doc
    # again without --resume: refused, nothing changed; with --resume: nothing to run
    before = (out / C.ROWS_CSV).read_bytes()
    code, text, _ = run(capsys, "campaign", "--design", str(design), "--out", str(out))
    assert code == 2 and "--resume" in text
    code, text, _ = run(capsys, "campaign", "--design", str(design), "--out", str(out),
                        "--resume", "--no-stats", "--workers", "1")
    assert code == 0 and "(0 this run" in text
    assert (out / C.ROWS_CSV).read_bytes() == before


def test_dry_run_prints_the_paper_schedule_and_runs_nothing(tmp_path, capsys):
    out = tmp_path / "paper"
    code, text, _ = run(capsys, "campaign", "--design", "paper", "--out", str(out),
                        "--dry-run")
    assert code == 0
    assert "18 cells, 660 trials in 30 blocks" in text
    assert text.count(" seed ") == 660 + 1  # the header names the base seed too
    assert not out.exists()


@pytest.mark.parametrize("argv, match", [
    (["--design", "nope"], "no such shipped design"),
    (["--workers", "0"], "--workers 0"),
])
def test_bad_input_fails_before_any_trial(tmp_path, capsys, argv, match):
    code, text, _ = run(capsys, "campaign", *argv, "--out", str(tmp_path / "o"))
    assert code == 2 and match in text
    assert not (tmp_path / "o").exists()


def test_bad_design_file_and_foreign_folder(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('algorithms = ["m1", "zz"]\nlighting = ["dark"]\n')
    code, text, _ = run(capsys, "campaign", "--design", str(bad))
    assert code == 2 and "unknown algorithm 'zz'" in text
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "thesis.tex").write_text("x")
    code, text, _ = run(capsys, "campaign", "--out", str(tmp_path / "full"))
    assert code == 2 and "holds no campaign" in text


def test_executor_choices_are_only_the_implemented_ones(capsys):
    with pytest.raises(SystemExit):
        run(capsys, "campaign", "--executor", "slurm")
    assert "invalid choice: 'slurm'" in capsys.readouterr().err


def test_progress_line_eta_from_this_runs_rate():
    class Sink:
        def __init__(self):
            self.text = ""

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    s = Sink()
    p = Progress(start_done=10, stream=s)
    p(12, 20, 1, 30.0)  # 2 trials in 30 s → 8 left ≈ 120 s
    assert "12/20 trials, 1 failed" in s.text and "elapsed 0:30" in s.text
    assert "ETA 2:00" in s.text
