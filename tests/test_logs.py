"""Run logs: SDK write → mcap read round trip, the recorder contract, killed writers."""

from __future__ import annotations

import json
import logging
import math
import signal
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np
import pytest
from mcap.reader import make_reader

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.logs import (
    METADATA_NAME,
    TOPICS,
    McapOptions,
    McapRecorder,
    MemoryRecorder,
    RecordOptions,
    RunMeta,
    RunRecorder,
    decode_grid,
    encode_grid,
    encode_rays,
    log_info,
    read_log,
    recover,
    recovered_name,
)
from tacplan.maps.grid import GridGeometry
from tacplan.types import (
    Command,
    Contact,
    Path,
    Pose2,
    RobotState,
    SpeedLimit,
    SweepMode,
    TactileSample,
    TentacleCommand,
)

META = RunMeta(seed=42, config_toml=DEFAULT.to_toml(), config_digest=DEFAULT.digest(),
               git_revision="abc123", started_utc="2026-01-01T00:00:00+00:00",
               extra={"course": "figure8", "policy": "m3"})
GEOM = GridGeometry(0.05, -1.0, -2.0, 7, 5)


@dataclass(frozen=True)
class _Terrain:
    tau: np.ndarray


@dataclass(frozen=True)
class _Rays:
    headings_rad: np.ndarray
    rel_headings_rad: np.ndarray
    d_free_m: np.ndarray
    j_mem: np.ndarray
    terrain: _Terrain


def drive(rec: RunRecorder, ticks: int = 120, seed: int = 0) -> None:
    """A synthetic run touching every topic with awkward floats."""
    rng = np.random.default_rng(seed)
    for i in range(ticks):
        t = i / 83.0
        rec.tactile([TactileSample(t, i, float(rng.uniform(0, 98)), float(rng.normal()),
                                   float(rng.uniform(-1, 1)))])
        truth = Pose2(float(rng.normal()), float(rng.normal()), float(rng.uniform(-3, 3)))
        rec.state(RobotState(t, Pose2(truth.x_m + 1e-3, truth.y_m, truth.yaw_rad),
                             float(rng.uniform(0, 0.5)), float(rng.normal()), 0.3,
                             bool(i % 17 == 0), truth))
        rec.command(t, Command(float(rng.uniform(0, 0.5)), float(rng.normal()),
                               TentacleCommand(SweepMode.HOLD if i % 2 else SweepMode.SWEEP,
                                               0.7, 1.5, -0.1)))
        rec.reference_command(t, 0.3, float(rng.normal()))
        n = 9
        rays = _Rays(rng.uniform(-3, 3, n), np.linspace(-1, 1, n), rng.uniform(0.05, 2, n),
                     rng.uniform(0, 5, n), _Terrain(rng.uniform(0, 1, n)))
        rec.rays(t, rays, rng.uniform(0, 10, n), int(rng.integers(n)) if i % 5 else None)
        rec.tick(t, int(rng.integers(10_000, 500_000)), 0.001 * i, 0.0012 * i)
        rec.route(t, 0.01 * i, i // 50, float(rng.normal()), False)
        rec.tt(t, -math.inf if i < 5 else 0.02 * i - 1.0, -math.inf if i < 5 else 0.02 * i)
        if i % 10 == 0:
            rec.contacts([Contact(t, 1.0, 2.0, 0.3, -0.1, -0.32, 12.5, 0.2, 0.4)])
        rec.memory(t, GEOM, rng.uniform(0, 1, GEOM.shape),
                   occupancy=rng.uniform(0, 1, GEOM.shape))
        if i == 30:
            rec.fault(t, "stuck", "no progress for 5 s")
            rec.event(t, "repetition", "1")
            rec.speed_limit(t, SpeedLimit(0.12, "mpc", "risk"))
            rec.path(t, Path(np.array([[0.0, 0.0], [1.0, 0.5], [2.0, math.pi]])))


def write_log(path: FsPath, ticks: int = 120, **opts) -> MemoryRecorder:
    """Write the synthetic run to ``path`` and the same run to a MemoryRecorder."""
    mem = MemoryRecorder(META)
    r_mem = RunRecorder(mem, RecordOptions(rays_every_n=2, memory_period_s=0.5))
    r_file = RunRecorder(McapRecorder(path, META, McapOptions(**opts)),
                         RecordOptions(rays_every_n=2, memory_period_s=0.5))
    drive(r_mem, ticks)
    drive(r_file, ticks)
    r_mem.close()
    r_file.close()
    return mem


def test_round_trip_every_field(tmp_path):
    f = tmp_path / "run.mcap"
    mem = write_log(f).data()
    got = read_log(f)
    assert got.finished and got.stop_reason == ""
    assert got.topics == mem.topics
    assert set(got.topics) == set(TOPICS) - set()  # every topic of the table was recorded
    for topic in mem.topics:
        assert got.messages[topic] == mem.messages[topic], topic  # floats exactly equal
        np.testing.assert_array_equal(got.log_time_ns[topic], mem.log_time_ns[topic])
        assert got.schemas[topic] == TOPICS[topic][0]
    assert got.meta() == META
    assert got.count("/rays") == 60 and got.count("/memory") == 3  # decimated, rate-limited
    # the same bytes through the plain indexed mcap reader
    with open(f, "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary() is not None
        by_topic: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            assert json.loads(schema.data)["title"] == schema.name
            by_topic.setdefault(channel.topic, []).append(json.loads(message.data))
        md = {m.name: m.metadata for m in reader.iter_metadata()}
    assert by_topic == mem.messages
    assert md[METADATA_NAME]["seed"] == "42" and md[METADATA_NAME]["course"] == "figure8"
    assert md[METADATA_NAME]["config_toml"] == DEFAULT.to_toml()


def test_typed_accessors(tmp_path):
    f = tmp_path / "run.mcap"
    write_log(f, ticks=40)
    d = read_log(f)
    samples = d.tactile_samples()
    assert len(samples) == 40 and samples[3].seq == 3 and samples[3].t_s == 3 / 83.0
    assert d.contacts()[0] == Contact(0.0, 1.0, 2.0, 0.3, -0.1, -0.32, 12.5, 0.2, 0.4)
    poses = d.poses()
    assert poses.shape == (40, 4)
    np.testing.assert_array_equal(poses[:, 0], d.column("/true_pose", "t_s"))
    odom = d.poses("/odom")
    np.testing.assert_allclose(odom[:, 1] - poses[:, 1], 1e-3, atol=1e-12)
    assert d.column("/command", "v_mps").shape == (40,)
    assert d.column("/nothing", "v_mps").shape == (0,)
    with pytest.raises(KeyError, match="/command"):
        d.column("/command", "nope")
    assert d.messages["/command"][1]["tentacle"]["mode"] == "hold"
    assert d.messages["/rays"][0]["chosen"] == -1
    r = d.messages["/rays"][1]
    assert set(r) == {"t_s", "yaw_rad", "rel_headings_rad", "d_free_m", "j_mem", "tau",
                      "cost", "chosen"}
    assert all(round(v, 5) == v for v in r["d_free_m"] + r["cost"])  # rounded to 1e-5
    assert abs(d.duration_s() - 39 / 83.0) < 1e-9


def test_encode_rays_yaw():
    h = np.array([0.5, 1.0, 1.5])
    rays = _Rays(h + 3.0, h, np.array([0.123456789, 1, 2]), np.zeros(3), _Terrain(np.zeros(3)))
    p = encode_rays(1.0, rays, np.array([1e-7, 2.0, 3.0]), 2)
    assert p["yaw_rad"] == pytest.approx(3.0) and p["d_free_m"][0] == 0.12346
    assert p["cost"][0] == 0.0 and p["chosen"] == 2
    assert encode_rays(1.0, rays, np.zeros(3), None, yaw_rad=0.25)["yaw_rad"] == 0.25


def test_grid_is_foxglove_grid(tmp_path):
    rng = np.random.default_rng(1)
    mem, occ = rng.uniform(0, 3, GEOM.shape), rng.uniform(0, 1, GEOM.shape)
    msg = encode_grid(2.5, GEOM, {"memory": mem, "occupancy": occ})
    assert msg["column_count"] == 7 and msg["cell_stride"] == 8 and msg["row_stride"] == 56
    assert msg["cell_size"] == {"x": 0.05, "y": 0.05}
    assert msg["pose"]["position"] == {"x": -1.0, "y": -2.0, "z": 0.0}
    assert msg["timestamp"] == {"sec": 2, "nsec": 500_000_000}
    assert msg["fields"] == [{"name": "memory", "offset": 0, "type": 7},
                             {"name": "occupancy", "offset": 4, "type": 7}]
    g = decode_grid(json.loads(json.dumps(msg)))
    np.testing.assert_array_equal(g.layers["memory"], mem.astype(np.float32))
    np.testing.assert_array_equal(g.layers["occupancy"], occ.astype(np.float32))
    assert (g.t_s, g.origin_x_m, g.origin_y_m, g.resolution_m) == (2.5, -1.0, -2.0, 0.05)
    # row 0 of the data is the bottom row (iy = 0), x fastest: Foxglove's order
    raw = np.frombuffer(__import__("base64").b64decode(msg["data"]), "<f4").reshape(5, 7, 2)
    assert raw[0, 1, 0] == np.float32(mem[0, 1]) and raw[4, 0, 1] == np.float32(occ[4, 0])
    with pytest.raises(ValueError, match="shape"):
        encode_grid(0.0, GEOM, {"memory": np.zeros((7, 5))})
    f = tmp_path / "g.mcap"
    write_log(f, ticks=10)
    with open(f, "rb") as fh:
        names = {s.name for s in make_reader(fh).get_summary().schemas.values()}
    assert "foxglove.Grid" in names


# -- the Recorder contract, for every implementation --------------------------------------

def _mcap(tmp_path):
    return McapRecorder(tmp_path / "c.mcap", META), lambda: read_log(tmp_path / "c.mcap")


def _memory(tmp_path):
    r = MemoryRecorder(META)
    return r, r.data


@pytest.mark.parametrize("make", [_mcap, _memory], ids=["mcap", "memory"])
def test_recorder_contract(tmp_path, make):
    rec, data = make(tmp_path)
    rec.record("/events", 0.5, {"t_s": 0.5, "kind": "start", "detail": ""})
    rec.record("/custom/thing", 0.75, {"t_s": 0.75, "x": [1, 2]})
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(RuntimeError):
        rec.record("/events", 1.0, {"t_s": 1.0, "kind": "late", "detail": ""})
    d = data()
    assert d.finished
    assert d.messages == {"/events": [{"t_s": 0.5, "kind": "start", "detail": ""}],
                          "/custom/thing": [{"t_s": 0.75, "x": [1, 2]}]}
    assert d.log_time_ns["/custom/thing"].tolist() == [750_000_000]
    assert d.schemas["/custom/thing"] == "tacplan.custom.thing"
    assert d.meta() == META


def test_mcap_recorder_refuses_existing_file_and_bad_options(tmp_path):
    f = tmp_path / "x.mcap"
    f.write_bytes(b"keep")
    with pytest.raises(InputError, match=r"x\.mcap"):
        McapRecorder(f, META)
    assert f.read_bytes() == b"keep"
    with pytest.raises(ValueError, match="compression"):
        McapRecorder(tmp_path / "y.mcap", META, McapOptions(compression="bz2"))


def test_run_recorder_decimation():
    mem = MemoryRecorder()
    rr = RunRecorder(mem, RecordOptions(rays_every_n=3, memory_period_s=1.0))
    rays = _Rays(*(np.zeros(2) for _ in range(4)), _Terrain(np.zeros(2)))
    recorded = []
    for i in range(10):
        rr.rays(i * 0.3, rays, np.zeros(2), 0)
        recorded.append(rr.memory(i * 0.3, GEOM, np.zeros(GEOM.shape)))
    d = mem.data()
    assert d.column("/rays", "t_s").tolist() == pytest.approx([0.0, 0.9, 1.8, 2.7])
    assert recorded == [True, False, False, False, True, False, False, False, True, False]
    never = RunRecorder(MemoryRecorder(), RecordOptions(rays_every_n=0, memory_period_s=-1))
    never.rays(0.0, rays, np.zeros(2), 0)
    assert not never.memory(0.0, GEOM, np.zeros(GEOM.shape))
    assert never.recorder.data().topics == []


# -- bad and unfinished files -------------------------------------------------------------

def test_garbage_and_missing_files(tmp_path):
    g = tmp_path / "garbage.mcap"
    g.write_bytes(b"this is not an mcap file at all" * 10)
    for fn in (read_log, log_info, recover):
        with pytest.raises(InputError, match=r"garbage\.mcap.*not an MCAP"):
            fn(g)
    e = tmp_path / "empty.mcap"
    e.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty.mcap: not an MCAP log \(empty file\)"):
        read_log(e)
    with pytest.raises(InputError, match=r"missing\.mcap: no such file"):
        read_log(tmp_path / "missing.mcap")
    with pytest.raises(InputError, match="is a directory"):
        read_log(tmp_path)


def test_truncated_file_reads_with_warning(tmp_path, caplog):
    f = tmp_path / "run.mcap"
    write_log(f, ticks=400, chunk_size_bytes=8 * 1024)
    full = read_log(f)
    t = tmp_path / "cut.mcap"
    t.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with caplog.at_level(logging.WARNING, logger="tacplan.logs"):
        part = read_log(t)
    assert not part.finished and "recover" in caplog.text and "cut.mcap" in caplog.text
    total = sum(part.count(k) for k in part.topics)
    assert 0 < total < sum(full.count(k) for k in full.topics)
    for topic in part.topics:  # a prefix of every topic, unchanged
        assert part.messages[topic] == full.messages[topic][: part.count(topic)]
    assert part.meta() == META
    with pytest.raises(InputError, match=r"cut.mcap: the log is unfinished.*logs recover"):
        read_log(t, allow_unfinished=False)
    with open(t, "rb") as fh, pytest.raises(Exception):  # noqa: B017 — mcap's own error
        list(make_reader(fh).iter_messages())
    rep = recover(t)
    assert rep.out == str(tmp_path / "cut.recovered.mcap") and rep.messages == total
    assert not rep.input_finished and rep.dropped == 0
    again = read_log(rep.out)
    assert again.finished and again.messages == part.messages and again.meta() == META


def test_recovered_name_and_same_output(tmp_path):
    assert recovered_name("a/run.mcap") == FsPath("a/run.recovered.mcap")
    assert recovered_name("run.bin") == FsPath("run.bin.recovered.mcap")
    f = tmp_path / "run.mcap"
    write_log(f, ticks=5)
    with pytest.raises(InputError, match="differ"):
        recover(f, f)


# -- a writer killed mid-run --------------------------------------------------------------

CHILD = textwrap.dedent("""
    import sys, time
    from tacplan.logs import McapOptions, McapRecorder, RunMeta
    path, n, chunk, period = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
    rec = McapRecorder(path, RunMeta(seed=9), McapOptions(chunk_size_bytes=chunk,
                                                          flush_period_s=period))
    for i in range(n):
        rec.record("/tactile", i / 100.0, {"t_s": i / 100.0, "seq": i, "fsr_n": 0.1 * i,
                                           "bend_rad": 0.0, "joint_rad": 0.5})
    print("written", flush=True)
    time.sleep(60)
""")


def _killed_run(tmp_path, n: int, chunk: int, period: float) -> FsPath:
    f = tmp_path / f"killed-{chunk}-{period}.mcap"
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(f), str(n), str(chunk),
                          str(period)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "written"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    assert p.returncode == -signal.SIGKILL
    return f


@pytest.mark.parametrize(("chunk", "period", "max_lost"), [
    (4096, 0.0, 4096 // 90 + 1),  # by size: one ~90-byte message short of a chunk at most
    (1 << 20, 0.5, 51),           # by time: 0.5 s at 100 Hz, plus the message opening it
])
def test_killed_writer_recovers_complete_chunks(tmp_path, chunk, period, max_lost):
    n = 3000
    f = _killed_run(tmp_path, n, chunk, period)
    with open(f, "rb") as fh, pytest.raises(Exception):  # noqa: B017 — indexed reader refuses
        list(make_reader(fh).iter_messages())
    info = log_info(f)
    assert not info.finished
    rep = recover(f)
    kept = rep.messages
    assert n - max_lost <= kept < n and rep.chunks >= 1
    with open(rep.out, "rb") as fh:  # the recovered file reads with the indexed reader
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == kept
        seqs = [json.loads(m.data)["seq"] for _, _, m in reader.iter_messages()]
        md = {m.name: m.metadata for m in reader.iter_metadata()}
    assert seqs == list(range(kept))  # every message up to the last complete chunk
    assert md[METADATA_NAME]["seed"] == "9"
    assert log_info(rep.out).finished


def test_git_revision_in_a_repository_takes_no_index_lock(tmp_path):
    """A real repository: the revision and the dirty flag come out, and no ``index.lock``
    is left even when the status call is cut short (``--no-optional-locks``)."""
    import subprocess

    from tacplan.logs import git_revision

    def git(*a):
        subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "f.txt").write_text("a\n")
    git("add", "f.txt")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert git_revision(tmp_path) == sha
    (tmp_path / "f.txt").write_text("b\n")
    calls = []
    real = subprocess.run

    def spy(args, **kw):
        calls.append(list(args))
        return real(args, **kw)

    import tacplan.logs as logs_mod
    old = logs_mod.subprocess.run
    logs_mod.subprocess.run = spy
    try:
        assert git_revision(tmp_path) == f"{sha}-dirty"
    finally:
        logs_mod.subprocess.run = old
    status = [c for c in calls if "status" in c]
    assert status and all("--no-optional-locks" in c for c in status)
    assert not (tmp_path / ".git" / "index.lock").exists()
