"""``tacplan plan MAP`` on native and ROS YAML maps (parser built from ``register``)."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from tacplan.cli import plan_cmd
from tacplan.errors import TacplanError
from tacplan.maps.contact_map import ContactMap, save_any
from tacplan.maps.grid import GridGeometry


def run(argv: list[str]) -> int:
    """Parse and dispatch like ``tacplan.cli.main`` (errors -> exit 2)."""
    parser = argparse.ArgumentParser(prog="tacplan")
    plan_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except TacplanError as exc:
        print(f"tacplan: error: {exc}")
        return 2


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    d = tmp_path_factory.mktemp("maps")
    nx, ny = 60, 30
    lo = np.full((ny, nx), -4.0)
    lo[0, :] = lo[-1, :] = lo[:, 0] = lo[:, -1] = 4.0
    lo[: ny - 8, 30] = 4.0
    lo[20:, 45:50] = 0.0  # unknown patch
    mem = np.zeros((ny, nx))
    mem[5:15, 10:20] = 2.0
    cmap = ContactMap(GridGeometry(0.05, -0.5, 0.0, nx, ny), lo, mem, 12.0,
                      np.zeros((0, 4)), 10.0, 1.0)
    save_any(cmap, d / "room.npz")
    save_any(cmap, d / "room.yaml")
    return d


@pytest.mark.parametrize("ext", ["npz", "yaml"])
@pytest.mark.parametrize("planner", ["dstar", "astar", "rrtstar"])
def test_json_output_is_one_object(maps, capsys, ext, planner):
    rc = run(["plan", str(maps / f"room.{ext}"), "--planner", planner, "--start", "0,0.3",
              "--goal", "2.0,0.3", "--budget-s", "0.3", "--memory-weight", "2",
              "--inflation-m", "0.05", "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(out) == 1
    doc = json.loads(out[0])
    assert set(doc) >= {"status", "cost", "length_m", "time_ms", "expansions", "path"}
    assert doc["status"] == "ok" and doc["cost"] >= doc["length_m"] > 2.0
    assert max(y for _, y in doc["path"]) > 1.0


def test_png_and_text(maps, capsys, tmp_path):
    out = tmp_path / "plan.png"
    rc = run(["plan", str(maps / "room.npz"), "--start", "0,0.3", "--goal", "2.0,0.3",
              "--png", str(out)])
    assert rc == 0 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "dstar: ok" in capsys.readouterr().out


@pytest.mark.parametrize("argv,status", [
    (["--start=-0.5,0.0", "--goal", "2.0,0.3"], "start_blocked"),
    (["--start", "0,0.3", "--goal", "1.0,0.3"], "goal_blocked"),
    (["--start", "0,0.3", "--goal", "1.85,1.2", "--unknown", "pessimistic"], "goal_blocked"),
    (["--start", "0,0.3", "--goal", "1.85,1.2", "--unknown", "3"], "ok"),
])
def test_statuses(maps, capsys, argv, status):
    rc = run(["plan", str(maps / "room.npz"), *argv, "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == status and rc == (0 if status == "ok" else 1)
    if status != "ok":
        assert doc["path"] == [] and doc["cost"] is None


@pytest.mark.parametrize("argv,match", [
    (["--start", "nan,0.3", "--goal", "2.0,0.3"], "--start"),
    (["--start", "0,0.3", "--goal", "9,0.3"], "outside the map"),
    (["--start", "0,0.3", "--goal", "2.0,0.3", "--budget-s", "0"], "budget_s"),
    (["--start", "0,0.3", "--goal", "2.0,0.3", "--budget-s", "-1"], "budget_s"),
    (["--start", "0,0.3", "--goal", "2.0,0.3", "--unknown", "meh"], "unknown-cell"),
    (["--start", "0,0.3", "--goal", "2.0,0.3", "--inflation-m", "-1"], "inflation_m"),
    (["--start", "0,0.3", "--goal", "2,0.3", "--planner", "rrtstar", "--seed", "0"], "seed"),
])
def test_bad_input_is_one_line_naming_the_value(maps, capsys, argv, match):
    rc = run(["plan", str(maps / "room.npz"), *argv])
    out = capsys.readouterr().out
    assert rc == 2 and match in out and "Traceback" not in out


def test_missing_map_file(tmp_path, capsys):
    assert run(["plan", str(tmp_path / "none.npz"), "--start", "0,0", "--goal", "1,1"]) == 2
