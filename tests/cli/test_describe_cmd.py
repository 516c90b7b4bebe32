"""``tacplan describe``: the files it writes, the formats, and clear errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tacplan.cli import main
from tacplan.config import DEFAULT
from tacplan.maps.contact_map import load_map
from tacplan.maps.ros_map import load_ros_map


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """A short real explore run on the maze (the first 6 s)."""
    from tacplan.experiments.explore import ExploreSpecIn, run_explore

    p = tmp_path_factory.mktemp("describe") / "maze.mcap"
    run_explore(ExploreSpecIn(course="maze-deadend", seed=1, log_path=p, time_limit_s=6.0),
                DEFAULT)
    return p


def test_markdown_description_of_a_log(log, tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["describe", str(log), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "vs maze-deadend" in said and "agreement" in said
    for name in ("describe.md", "describe.json", "map.png", "overview.png", "terrain.png",
                 "comparison.png", "map.npz", "map.yaml", "map.pgm", "map_memory.pgm"):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / "describe.json").read_text())
    assert data["course"] == "maze-deadend" and data["frame"] == "odom"
    assert data["route"]["poses"] > 100 and data["route"]["length_m"] > 0
    c = data["comparison"]
    known = sum(v for row in c["confusion"].values() for v in row.values())
    assert known == data["cells"]["free"] + data["cells"]["occupied"]
    assert 0 <= c["agreement"] <= 1
    assert data["shortest_path"]["target"] in ("egress", "last position")
    page = (out / "describe.md").read_text()
    for fig in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page):
        assert (out / fig).exists(), fig
    assert "drift is not" in page.replace("**", "").replace("\n", " ")
    # the ROS export and the contact map agree with each other
    ros, native = load_ros_map(out / "map.yaml"), load_map(out / "map.npz")
    assert np.array_equal(ros.state(), native.state())


def test_html_is_self_contained(log, tmp_path):
    out = tmp_path / "h"
    assert main(["describe", str(log), "--out", str(out), "--format", "html"]) == 0
    html = (out / "describe.html").read_text()
    srcs = re.findall(r'src="([^"]*)"', html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<table>" in html and not (out / "describe.md").exists()


def test_a_map_file_with_and_without_a_course(log, tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["describe", str(log), "--out", str(out), "--json"]) == 0
    from_log = json.loads(capsys.readouterr().out)
    # the map keeps the run's metadata (course name): compared by default
    assert main(["describe", str(out / "map.npz"), "--out", str(tmp_path / "m"),
                 "--json"]) == 0
    from_map = json.loads(capsys.readouterr().out)
    assert from_map["route"]["poses"] == 0 and from_map["terrain"] is None
    assert from_map["comparison"]["confusion"] == from_log["comparison"]["confusion"]
    assert from_map["obstacles"] == from_log["obstacles"]
    # a ROS map carries no metadata: no comparison unless --course
    assert main(["describe", str(out / "map.yaml"), "--out", str(tmp_path / "r"),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["comparison"] is None
    assert main(["describe", str(out / "map.yaml"), "--out", str(tmp_path / "r2"),
                 "--course", "maze-deadend", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["comparison"]["course"] == "maze-deadend"


@pytest.mark.parametrize(("make", "needle"), [
    (lambda p: None, "missing.mcap: no such file"),
    (lambda p: p.write_text("not a log"), "missing.mcap: neither an MCAP log nor"),
    (lambda p: p.write_bytes(b""), "missing.mcap: an empty file"),
])
def test_bad_input_exits_2_naming_the_file(tmp_path, capsys, make, needle):
    p = tmp_path / "missing.mcap"
    make(p)
    assert main(["describe", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "o").exists()


def test_unknown_course_exits_2(log, tmp_path, capsys):
    assert main(["describe", str(log), "--out", str(tmp_path / "o"), "--course",
                 "no-such-course"]) == 2
    err = capsys.readouterr().err
    assert "no-such-course" in err and not (tmp_path / "o").exists()
