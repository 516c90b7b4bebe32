"""``tacplan replan LOG`` on run logs written with the recorder: a scripted corridor walk."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tacplan import cli
from tacplan.cli.replan_cmd import path_distance_m, replan_log
from tacplan.config import DEFAULT
from tacplan.logs import McapOptions, McapRecorder, RunMeta, RunRecorder
from tacplan.maps.kinematics import TentacleKinematics
from tacplan.types import Pose2, RobotState, TactileSample


@pytest.fixture(autouse=True)
def _with_replan_command(monkeypatch):
    mods = list(cli.COMMAND_MODULES)
    if "tacplan.cli.replan_cmd" not in mods:
        mods.append("tacplan.cli.replan_cmd")
    monkeypatch.setattr(cli, "COMMAND_MODULES", mods)


def run(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def solid(x: float, y: float) -> bool:
    """Corridor walls at |y| >= 0.3 m and a box across its lower half at x 1.3-1.5 m."""
    return abs(y) >= 0.3 or (1.3 <= x <= 1.5 and -0.3 <= y <= 0.05)


def corridor_log(path, length_m=2.2, tactile=True, odom=True):
    """The robot walks +x along y = 0 (veering up past the box) sweeping its tentacle;
    the FSR reads 2 N whenever the tip is inside a wall or the box."""
    kin = TentacleKinematics(DEFAULT.tentacle)
    rec = RunRecorder(McapRecorder(path, RunMeta.create(DEFAULT, 3, course="corridor"),
                                   McapOptions(chunk_size_bytes=4096)))
    hz = DEFAULT.robot.tick_hz
    x, seq, i = 0.0, 0, 0
    while x < length_m:
        t = i / hz
        y = 0.15 if 1.0 <= x <= 1.7 else 0.0
        pose = Pose2(x, y, 0.0)
        joint = 1.2 * math.sin(2 * math.pi * 1.0 * t)
        tx, ty = kin.tip_world(pose, joint, 0.0)
        if tactile:
            rec.tactile([TactileSample(t, seq, 2.0 if solid(tx, ty) else 0.0, 0.0, joint)])
        if odom:
            rec.state(RobotState(t, pose, 0.3, 0.0, joint))
        seq += 1
        i += 1
        x += 0.3 / hz
    rec.close()
    return path


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    return corridor_log(tmp_path_factory.mktemp("replan") / "walk.mcap")


def test_json_is_one_object_with_both_planners_side_by_side(capsys, walk):
    code, out, err = run(capsys, "replan", str(walk), "--json")
    assert code == 0, err
    rep = json.loads(out)  # exactly one JSON document
    assert out.count("\n") == 1
    assert set(rep["planners"]) == {"dstar", "astar"}
    d, a = rep["planners"]["dstar"], rep["planners"]["astar"]
    assert d["replans"] == a["replans"] >= 5
    assert rep["cost_mismatches"] == 0
    for s in (d, a):
        assert 0 < s["p50_ms"] <= s["p95_ms"] <= s["p99_ms"] <= s["max_ms"]
        assert s["statuses"].get("ok", 0) >= 1
    assert rep["map_changes"] >= 5 and rep["ticks"] > 100
    assert rep["goal"] == pytest.approx([2.2, 0.0], abs=0.01)
    assert "Hausdorff" in rep["switch_definition"]
    assert rep["dstar_speedup_median"] > 0


def test_text_table_and_single_planner(capsys, walk):
    code, out, err = run(capsys, "replan", str(walk))
    assert code == 0, err
    assert "dstar" in out and "astar" in out and "p95 ms" in out and "switch:" in out
    code, out, _ = run(capsys, "replan", str(walk), "--planner", "astar", "--json",
                       "--goal", "1.0,0.1")
    rep = json.loads(out)
    assert code == 0 and set(rep["planners"]) == {"astar"} and rep["goal"] == [1.0, 0.1]


def test_the_box_reroutes_the_path():
    """Discovering the box (and the walls) switches the path at least once; both planners
    agree on every cost."""
    rep = None
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        rep = replan_log(str(corridor_log(Path(d) / "w.mcap")), goal_xy=(2.1, -0.1))
    assert rep["cost_mismatches"] == 0
    assert rep["planners"]["dstar"]["switches"] + rep["planners"]["astar"]["switches"] >= 1


def test_path_distance_is_a_hausdorff_distance_from_the_robot_on():
    old = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    assert path_distance_m(old, old[3:], (0.3, 0.0)) == pytest.approx(0.0)
    bent = old[3:].copy()
    bent[3, 1] = 0.25
    assert path_distance_m(old, bent, (0.3, 0.0)) == pytest.approx(0.25)


@pytest.mark.parametrize("case", ["missing", "text", "empty", "truncated", "no_tactile",
                                  "no_odom"])
def test_bad_input_names_the_file_and_exits_2(capsys, tmp_path, walk, case):
    p = tmp_path / f"{case}.mcap"
    if case == "text":
        p.write_text("not a log\n")
    elif case == "empty":
        p.write_bytes(b"")
    elif case == "truncated":
        p.write_bytes(walk.read_bytes()[:200])
    elif case == "no_tactile":
        corridor_log(p, length_m=0.3, tactile=False)
    elif case == "no_odom":
        corridor_log(p, length_m=0.3, odom=False)
    code, out, err = run(capsys, "replan", str(p), "--json")
    assert code == 2 and out == ""
    assert str(p) in err and err.count("\n") == 1


def test_bad_goal_and_tolerance(capsys, walk):
    code, _, err = run(capsys, "replan", str(walk), "--goal", "50,50")
    assert code == 2 and "outside the replayed map" in err
    code, _, err = run(capsys, "replan", str(walk), "--switch-cells", "-1")
    assert code == 2 and "switch-cells" in err
