"""``tacplan logs info`` and ``tacplan logs recover`` on real files, as a user runs them."""

from __future__ import annotations

import json

import pytest

from tacplan import cli
from tacplan.logs import McapOptions, McapRecorder, RunMeta, RunRecorder, read_log
from tacplan.types import Command, Pose2, RobotState, TactileSample


@pytest.fixture(autouse=True)
def _with_logs_command(monkeypatch):
    mods = list(cli.COMMAND_MODULES)
    if "tacplan.cli.logs_cmd" not in mods:
        mods.append("tacplan.cli.logs_cmd")
    monkeypatch.setattr(cli, "COMMAND_MODULES", mods)


def run(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def make_log(path, ticks=200, chunk=4096):
    meta = RunMeta(seed=5, config_digest="d1g35t", git_revision="cafe",
                   extra={"policy": "m3"})
    rec = RunRecorder(McapRecorder(path, meta, McapOptions(chunk_size_bytes=chunk)))
    for i in range(ticks):
        t = i / 83.0
        rec.tactile([TactileSample(t, i, 0.5, 0.0, 0.1)])
        rec.state(RobotState(t, Pose2(0.01 * i, 0.0, 0.0), 0.3, 0.0, 0.1))
        rec.command(t, Command(0.3, 0.0))
    rec.event(0.0, "start")
    rec.close()


def test_info_json_and_text(tmp_path, capsys):
    f = tmp_path / "run.mcap"
    make_log(f)
    code, out, _ = run(capsys, "logs", "info", str(f), "--json")
    assert code == 0
    d = json.loads(out)
    assert d["finished"] and d["messages"] == 601
    assert d["topics"]["/odom"]["count"] == 200
    assert d["topics"]["/odom"]["rate_hz"] == pytest.approx(83.0)
    assert d["topics"]["/events"]["rate_hz"] is None
    assert d["topics"]["/command"]["schema"] == "tacplan.Command"
    assert d["duration_s"] == pytest.approx(199 / 83.0)
    assert d["run"]["seed"] == "5" and d["run"]["config_digest"] == "d1g35t"
    assert d["run"]["policy"] == "m3" and "config_toml" not in d["run"]
    code, out, _ = run(capsys, "logs", "info", str(f))
    assert code == 0 and "finished" in out and "/tactile" in out and "83.00" in out
    assert "seed" in out and "d1g35t" in out


def test_recover_default_name_and_out(tmp_path, capsys):
    f = tmp_path / "run.mcap"
    make_log(f, ticks=300)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(f.read_bytes()[: int(f.stat().st_size * 0.6)])
    code, out, _ = run(capsys, "logs", "info", str(cut))
    assert code == 0 and "UNFINISHED" in out and "tacplan logs recover" in out
    code, out, _ = run(capsys, "logs", "recover", str(cut))
    assert code == 0 and "kept" in out and "cut.recovered.mcap" in out
    rec = tmp_path / "cut.recovered.mcap"
    d = read_log(rec)
    assert d.finished and 0 < sum(d.count(t) for t in d.topics) < 901
    assert f"kept {sum(d.count(t) for t in d.topics)} messages" in out
    code, out, _ = run(capsys, "logs", "recover", str(cut), "--out",
                       str(tmp_path / "x" / "o.mcap"), "--json")
    assert code == 0 and json.loads(out)["out"].endswith("o.mcap")
    assert read_log(tmp_path / "x" / "o.mcap").finished


def test_garbage_file_exit_2(tmp_path, capsys):
    g = tmp_path / "junk.mcap"
    g.write_bytes(b"\x00" * 100)
    for sub in ("info", "recover"):
        code, out, err = run(capsys, "logs", sub, str(g))
        assert code == 2 and out == ""
        assert "junk.mcap" in err and "not an MCAP" in err
    code, _, err = run(capsys, "logs", "info", str(tmp_path / "none.mcap"))
    assert code == 2 and "no such file" in err
