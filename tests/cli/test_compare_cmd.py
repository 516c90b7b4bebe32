"""``tacplan compare`` and ``tacplan tune-mpc`` end to end (tiny N, spawned workers)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tacplan.cli import Parser, main
from tacplan.cli.compare_cmd import register
from tacplan.config import load_config
from tacplan.errors import TacplanError

RING = (Path(__file__).resolve().parents[1] / "data" / "ring.toml").read_text()


@pytest.fixture
def ring(tmp_path):
    """A short closed course (a trial is ~25 s simulated, ~1 s CPU for M3)."""
    path = tmp_path / "ring.toml"
    path.write_text(RING)
    return str(path)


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


def test_compare_end_to_end_json(tmp_path, capsys, ring):
    out = tmp_path / "cmp"
    code, text, _ = run(capsys, "compare", "--a", "m3", "--b", "m1", "--lighting", "dark",
                        "--course", ring, "--trials", "2", "--workers", "2", "--json",
                        "--out", str(out))
    assert code == 0
    doc = json.loads(text)  # exactly one JSON object
    assert doc["spec"]["seeds"] == [0, 1]
    for arm, pol in (("a", "m3"), ("b", "m1")):
        a = doc["arms"][arm]
        assert a["policy"] == pol and [r["seed"] for r in a["trials"]] == [0, 1]
        assert a["summary"]["rate_of_advance_mps"]["n"] == 2
        assert 0 <= a["success"]["lo"] <= a["success"]["rate"] <= a["success"]["hi"] <= 1
    tost = doc["tests"]["tost_rate_of_advance"]
    assert tost["bound_rel"] == 0.08 and tost["n"] == 2
    assert doc["tests"]["paired_difference"]["contacts_per_m"]["n"] == 2
    with open(out / "rows.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["arm"], r["seed"]) for r in rows] == [("a", "0"), ("a", "1"), ("b", "0"),
                                                     ("b", "1")]
    assert json.loads((out / "summary.json").read_text())["files"]["png"].endswith(".png")
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert load_config(out / "config.toml") is not None
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries
    assert all(r["end"] == "finish" for r in doc["arms"]["a"]["trials"])


def test_compare_text_table_inline(tmp_path, capsys, ring):
    code, text, _ = run(capsys, "compare", "--a", "m3", "--b", "m3", "--course", ring,
                        "--trials", "2", "--workers", "1", "--out", str(tmp_path / "c"))
    assert code == 0
    assert "success (Wilson)" in text and "rate of advance [m/s]" in text
    # an arm against itself on the same seeds: identical trials, zero paired difference
    assert "EQUIVALENT" in text and "rate of advance A vs B: +0.0%" in text


@pytest.mark.parametrize(("argv", "msg"), [
    (["--a", "m3", "--b", "nope"], "--b 'nope'"),
    (["--a", "m3", "--b", "m1", "--trials", "1"], "--trials 1"),
    (["--a", "m3", "--b", "m1", "--workers", "0"], "--workers 0"),
    (["--a", "m3", "--b", "m1", "--lighting", "dusk"], "--lighting 'dusk'"),
    (["--a", "m3", "--b", "m1", "--course", "nowhere"], "nowhere"),
])
def test_compare_bad_input_fails_before_any_trial(tmp_path, capsys, argv, msg):
    out = tmp_path / "never"
    code, text, _ = run(capsys, "compare", *argv, "--out", str(out))
    assert code == 2 and msg in text and not out.exists()


def test_tune_mpc_end_to_end(tmp_path, capsys, ring):
    out = tmp_path / "tune"
    code, text, _ = run(capsys, "tune-mpc", "--horizons", "5,10", "--dts", "0.1", "--course",
                        ring, "--trials", "1", "--workers", "2", "--out", str(out))
    assert code == 0
    assert "(5, 0.1)" in text and "(10, 0.1)" in text and "best" in text
    doc = json.loads((out / "summary.json").read_text())
    assert [(s["horizon_steps"], s["dt_s"]) for s in doc["settings"]] == [(5, 0.1), (10, 0.1)]
    for s in doc["settings"]:
        assert s["solves"] > 100 and 0 < s["solve_p50_ms"] <= s["solve_p99_ms"]
    assert any(s["on_front"] for s in doc["settings"]) and doc["best"]["on_front"]
    cfg = load_config(out / "best-mpc.toml")
    assert (cfg.mpc.horizon_steps, cfg.mpc.dt_s) == (doc["best"]["horizon_steps"], 0.1)
    assert (out / "pareto.png").read_bytes()[:4] == b"\x89PNG"
    # the snippet is what `tacplan config show --config` loads
    assert main(["config", "show", "--config", str(out / "best-mpc.toml")]) == 0
    shown = capsys.readouterr().out
    assert f"horizon_steps = {doc['best']['horizon_steps']}" in shown


@pytest.mark.parametrize(("argv", "msg"), [
    (["--horizons", "5,2"], "--horizons '2'"),
    (["--horizons", "5,ten"], "--horizons 'ten'"),
    (["--dts", "0.1,-0.2"], "--dts '-0.2'"),
    (["--dts", "0"], "--dts '0'"),
    (["--horizons", "80", "--dts", "0.1"], "(N, dt) = (80, 0.1)"),
])
def test_tune_bad_input_names_the_value(tmp_path, capsys, argv, msg):
    out = tmp_path / "never"
    code, text, _ = run(capsys, "tune-mpc", *argv, "--out", str(out))
    assert code == 2 and msg in text and not out.exists()
