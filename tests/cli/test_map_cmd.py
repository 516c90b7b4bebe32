"""``tacplan map …`` and ``tacplan config show`` as a user runs them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tacplan.cli import main

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "corridor_contacts.csv"


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_build_info_query_show_convert(tmp_path, capsys):
    m = tmp_path / "c.npz"
    code, out, _ = run(capsys, "map", "build", str(EXAMPLE), "--out", str(m), "--json")
    assert code == 0
    rep = json.loads(out)
    assert rep["contacts_applied"] > 100 and rep["contacts_outside_dropped"] == 0
    code, out, _ = run(capsys, "map", "info", str(m), "--json")
    info = json.loads(out)
    assert info["contacts"] == rep["contacts_applied"]
    assert info["format_version"] == 1 and info["cells"]["occupied"] > 0
    assert set(info) >= {"shape", "resolution_m", "origin", "time_s", "memory_max",
                         "memory_sum", "cells"}
    # a wall contact at y = 0.3 is occupied and has memory
    code, out, _ = run(capsys, "map", "query", str(m), "1.0,0.31", "--json")
    q = json.loads(out)
    assert set(q) == {"cell", "memory", "occupancy_p", "state"}
    code, out, _ = run(capsys, "map", "query", str(m), "1.0,0.0", "--json")
    assert json.loads(out)["state"] == "unknown"
    png = tmp_path / "c.png"
    assert run(capsys, "map", "show", str(m), "--png", str(png))[0] == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    y = tmp_path / "ros" / "c.yaml"
    assert run(capsys, "map", "convert", str(m), str(y))[0] == 0
    assert (tmp_path / "ros" / "c.pgm").exists()
    back = tmp_path / "back.npz"
    assert run(capsys, "map", "convert", str(y), str(back))[0] == 0
    code, out, _ = run(capsys, "map", "info", str(back), "--json")
    assert json.loads(out)["cells"] == info["cells"]


def test_build_options(tmp_path, capsys):
    m = tmp_path / "c.npz"
    code, out, _ = run(capsys, "map", "build", str(EXAMPLE), "--out", str(m), "--resolution-m",
                       "0.05", "--half-life-s", "2", "--alpha", "0.5", "--at-s", "5",
                       "--bounds", "-1,-1,0.8,1", "--json")
    assert code == 0
    rep = json.loads(out)
    assert rep["contacts_after_report_time"] > 0
    info = json.loads(run(capsys, "map", "info", str(m), "--json")[1])
    assert info["resolution_m"] == 0.05 and info["half_life_s"] == 2.0 and info["alpha"] == 0.5
    assert info["time_s"] == 5.0 and info["shape"] == [40, 36]
    # contacts beyond x = 0.8 are outside these bounds
    assert rep["contacts_outside_dropped"] > 0


@pytest.mark.parametrize("argv, needle", [
    (["map", "build", "NOPE.csv", "--out", "{tmp}/x.npz"], "NOPE.csv: no such file"),
    (["map", "build", str(EXAMPLE), "--out", "{tmp}/x.npz", "--half-life-s", "0"],
     "half_life_s = 0.0: must be > 0"),
    (["map", "build", str(EXAMPLE), "--out", "{tmp}/x.npz", "--half-life-s", "-3"],
     "half_life_s = -3.0: must be > 0"),
    (["map", "build", str(EXAMPLE), "--out", "{tmp}/x.npz", "--bounds", "1,2,3"],
     "--bounds = '1,2,3'"),
    (["map", "build", str(EXAMPLE), "--out", "{tmp}/x.npz", "--bounds", "0,0,-1,1"],
     "need finite XMIN < XMAX"),
    (["map", "build", str(EXAMPLE), "--out", "{tmp}/x.txt"], "unknown map extension"),
    (["map", "info", "{tmp}/missing.npz"], "missing.npz: no such file"),
    (["map", "query", "{tmp}/m.npz", "nan,1"], "X,Y = 'nan,1': values must be finite"),
    (["map", "query", "{tmp}/m.npz", "100,100"], "outside the map bounds"),
])
def test_bad_input_exits_2_with_one_clear_line(tmp_path, capsys, argv, needle):
    assert main(["map", "build", str(EXAMPLE), "--out", str(tmp_path / "m.npz")]) == 0
    capsys.readouterr()
    before = sorted(os.listdir(tmp_path))
    code, _, err = run(capsys, *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    assert code == 2
    assert needle in err and err.startswith("tacplan: error:") and "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == before  # nothing half-written


def test_terrain_weights_must_sum_to_one(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[terrain]\nw_r = 0.5\nw_k = 0.3\nw_s = 0.3\n")
    code, _, err = run(capsys, "map", "build", str(EXAMPLE), "--out", str(tmp_path / "m.npz"),
                       "--config", str(cfg))
    assert code == 2 and "must sum to 1" in err and str(cfg) in err


def test_config_show(tmp_path, capsys):
    code, out, _ = run(capsys, "config", "show")
    assert code == 0 and tomllib.loads(out)["memory"]["half_life_s"] == 10.0
    cfg = tmp_path / "c.toml"
    cfg.write_text("[rays]\ncount = 36\n")
    code, out, _ = run(capsys, "config", "show", "--config", str(cfg))
    assert tomllib.loads(out)["rays"]["count"] == 36


def test_console_script_installed():
    exe = shutil.which("tacplan", path=os.path.dirname(sys.executable))
    assert exe, "the tacplan console script is not installed in the venv"
    res = subprocess.run([exe, "--version"], capture_output=True, text=True, check=True)
    assert res.stdout.startswith("tacplan ")
