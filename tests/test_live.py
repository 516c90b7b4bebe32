"""The operator's live view (issue 8): a real Foxglove WebSocket client on loopback.

One short live trial (layered-dstar on the figure-8, paced at 4× real time, with an MCAP
log) is watched by a ``websockets`` client speaking the Foxglove WebSocket protocol: it checks the
handshake, serverInfo and the advertised channels, subscribes to the grid, pose, path and
scene channels, and decodes the binary messageData frames while the run goes on. The oracles
are independent of the operator encoders: each frame must equal, byte for byte, the message
the MCAP log holds on that topic at that log time (the live view *is* the recording), and
the operator payloads must agree with the plain tacplan topics of the same tick (``/odom``,
``/memory``'s occupancy layer, ``/path``).
"""

from __future__ import annotations

import base64
import json
import math
import queue
import re
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

import jsonschema
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.experiments.explore import ExploreSpecIn, run_explore
from tacplan.experiments.trial import TrialSpecIn
from tacplan.live import SCENE_TOPICS, LiveOptions, OperatorView, Pacer
from tacplan.logs import (
    OPERATOR_TOPICS,
    TOPICS,
    McapRecorder,
    MemoryRecorder,
    RunMeta,
    RunRecorder,
    read_log,
)
from tacplan.maps.grid import GridGeometry
from tacplan.types import Contact, Path, Pose2, SpeedLimit

# foxglove-sdk 0.30 serves protocol v1 of the Foxglove WebSocket spec (serverInfo, advertise,
# subscribe, binary messageData 0x01) under the subprotocol name "foxglove.sdk.v1" and refuses
# a handshake offering only the older name "foxglove.websocket.v1"; offer both, expect the SDK's.
SUBPROTOCOL = "foxglove.sdk.v1"
OFFER = ["foxglove.websocket.v1", SUBPROTOCOL]
WATCH = ("/occupancy", "/pose", "/tf", "/global_path", "/scene/robot", "/scene/contacts",
         "/scene/frontiers")
NEED = 3  # frames wanted on each watched channel
SUBSCRIBE_DELAY_S = 0.2


class _Stop(Exception):
    """Ends the live trial once the client has seen enough."""


@dataclass
class Watched:
    """What the client saw, and what the run left behind."""

    subprotocol: str | None = None
    server_info: dict = field(default_factory=dict)
    channels: dict[int, dict] = field(default_factory=dict)  # channel id → advertisement
    frames: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic → frames
    seen_while_running: bool = False
    url: str = ""
    run_error: BaseException | None = None
    log_path: object = None


def _watch(url: str, running: threading.Event, out: Watched, deadline_s: float) -> None:
    """Connect, subscribe to WATCH as the channels are advertised, collect NEED frames each.

    A subscription is sent ``SUBSCRIBE_DELAY_S`` after the advertisement: the SDK server
    sends a new channel's advertisement a moment before it accepts subscriptions to it (an
    immediate subscribe is refused as "unknown channel"; a person clicking a topic in
    Foxglove never meets that race)."""
    subs: dict[int, str] = {}  # subscription id → topic
    pending: list[tuple[float, int, str]] = []  # (advertised at, channel id, topic)
    with connect(url, subprotocols=OFFER, open_timeout=10, proxy=None) as ws:
        out.subprotocol = ws.subprotocol
        while time.monotonic() < deadline_s:
            now = time.monotonic()
            ready = [p for p in pending if now - p[0] >= SUBSCRIBE_DELAY_S]
            if ready:
                new = []
                for _, cid, topic in ready:
                    sid = len(subs) + 1
                    subs[sid] = topic
                    new.append({"id": sid, "channelId": cid})
                ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                pending = [p for p in pending if p not in ready]
            try:
                msg = ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            except ConnectionClosed:  # the run ended first; the tests say what is missing
                return
            if isinstance(msg, str):
                op = json.loads(msg)
                if op["op"] == "serverInfo":
                    out.server_info = op
                elif op["op"] == "advertise":
                    for ch in op["channels"]:
                        out.channels[ch["id"]] = ch
                        if ch["topic"] in WATCH:
                            pending.append((time.monotonic(), ch["id"], ch["topic"]))
                continue
            assert msg[0] == 0x01, f"binary opcode {msg[0]:#x}"  # messageData
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            out.frames.setdefault(subs[sid], []).append((log_time, bytes(msg[13:])))
            if running.is_set():
                out.seen_while_running = True
            if all(len(out.frames.get(t, ())) >= NEED for t in WATCH):
                return


@pytest.fixture(scope="module")
def watched(tmp_path_factory) -> Watched:
    out = Watched()
    urls: queue.Queue[str] = queue.Queue()
    running, done = threading.Event(), threading.Event()
    log_path = tmp_path_factory.mktemp("live") / "run.mcap"
    out.log_path = log_path
    spec = ExploreSpecIn(course="room-clutter", policy="layered-dstar", seed=1,
                         log_path=log_path, time_limit_s=60.0,
                         live=LiveOptions(port=0, speed=4.0, announce=urls.put))

    def stop_when_seen(t_s: float, limit_s: float) -> None:
        running.set()
        if done.is_set() or t_s > 60.0:
            raise _Stop

    def run() -> None:
        try:
            run_explore(spec, load_config(None), progress=stop_when_seen)
        except _Stop:
            pass
        except BaseException as exc:  # reported by the test, not lost in the thread
            out.run_error = exc
        finally:
            running.clear()
            done.set()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    out.url = urls.get(timeout=60)
    try:
        _watch(out.url, running, out, time.monotonic() + 90)
    finally:
        done.set()
        th.join(timeout=120)
    assert not th.is_alive()
    return out


def test_handshake_and_server_info(watched):
    assert watched.run_error is None, watched.run_error
    assert watched.url.startswith("ws://127.0.0.1:")
    assert watched.subprotocol == SUBPROTOCOL
    info = watched.server_info
    assert info["op"] == "serverInfo" and info["name"] == "tacplan"
    assert isinstance(info["capabilities"], list) and info.get("sessionId")


def test_advertised_channels_carry_the_recorded_schemas(watched):
    by_topic = {ch["topic"]: ch for ch in watched.channels.values()}
    for topic in WATCH:
        ch = by_topic[topic]
        name, schema = OPERATOR_TOPICS[topic]
        assert ch["schemaName"] == name and ch["encoding"] == "json"
        assert ch["schemaEncoding"] == "jsonschema"
        assert json.loads(ch["schema"]) == schema
    assert by_topic["/occupancy"]["schemaName"] == "foxglove.Grid"
    assert by_topic["/pose"]["schemaName"] == "foxglove.PoseInFrame"
    assert by_topic["/global_path"]["schemaName"] == "foxglove.PosesInFrame"
    assert by_topic["/scene/robot"]["schemaName"] == "foxglove.SceneUpdate"
    # the tacplan topics are served too, under their unchanged schemas
    for topic in ("/odom", "/memory", "/speed_limit", "/path"):
        assert by_topic[topic]["schemaName"] == TOPICS[topic][0]


def test_frames_arrive_while_the_run_goes_on_and_match_their_schemas(watched):
    assert watched.seen_while_running
    for topic in WATCH:
        frames = watched.frames[topic]
        assert len(frames) >= NEED, topic
        schema = OPERATOR_TOPICS[topic][1]
        for _, payload in frames:
            jsonschema.validate(json.loads(payload), schema)
    for _, payload in watched.frames["/occupancy"]:
        g = json.loads(payload)
        raw = base64.b64decode(g["data"])
        rows = len(raw) // g["row_stride"]
        assert g["column_count"] * rows * g["cell_stride"] == len(raw) > 0
        assert g["row_stride"] == g["column_count"] * g["cell_stride"]
        assert [f["name"] for f in g["fields"]] == ["occupancy_pct"]


def test_live_frames_are_the_recorded_messages(watched):
    """Replay = live: every frame equals the MCAP message on its topic at its log time."""
    log = read_log(watched.log_path)
    assert log.finished  # the run was stopped by an exception and still closed its log
    for topic in WATCH:
        assert log.schemas[topic] == OPERATOR_TOPICS[topic][0]
        recorded: dict[int, list[bytes]] = {}
        for t_ns, m in zip(log.log_time_ns[topic], log.messages[topic], strict=True):
            recorded.setdefault(int(t_ns), []).append(json.dumps(m, sort_keys=True).encode())
        for t_ns, payload in watched.frames[topic]:
            canon = json.dumps(json.loads(payload), sort_keys=True).encode()
            assert canon in recorded.get(t_ns, []), (topic, t_ns)


def _at(log, topic: str, t_ns: int) -> dict:
    i = int(np.flatnonzero(log.log_time_ns[topic] == t_ns)[0])
    return log.messages[topic][i]


def test_operator_payloads_agree_with_the_tacplan_topics(watched):
    log = read_log(watched.log_path)
    for t_ns, payload in watched.frames["/pose"]:
        p, odom = json.loads(payload)["pose"], _at(log, "/odom", t_ns)
        assert p["position"]["x"] == pytest.approx(odom["x_m"], abs=1e-4)
        assert p["position"]["y"] == pytest.approx(odom["y_m"], abs=1e-4)
        q = p["orientation"]
        yaw = 2.0 * math.atan2(q["z"], q["w"])
        assert math.remainder(yaw - odom["yaw_rad"], 2 * math.pi) == pytest.approx(0, abs=1e-5)
    for t_ns, payload in watched.frames["/occupancy"]:
        g = json.loads(payload)
        pct = np.frombuffer(base64.b64decode(g["data"]), np.uint8)
        mem = base64.b64decode(_at(log, "/memory", t_ns)["data"])
        prob = np.frombuffer(mem, "<f4").reshape(-1, 2)[:, 1]  # memory, occupancy per cell
        np.testing.assert_array_equal(pct, np.rint(prob.astype(np.float64) * 100))
    paths = log.messages["/path"]
    for t_ns, payload in watched.frames["/global_path"]:
        latest = [m for m in paths if round(m["t_s"] * 1e9) <= t_ns][-1]
        poses = json.loads(payload)["poses"]
        got = [(q["position"]["x"], q["position"]["y"]) for q in poses]
        np.testing.assert_allclose(got, latest["points"], atol=1e-4)


def test_the_server_stops_with_the_run(watched):
    port = int(watched.url.rsplit(":", 1)[1])
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()


# ----------------------------------------------------------------------------- unit level

GEOM = GridGeometry(origin_x_m=-0.5, origin_y_m=-0.25, resolution_m=0.05, nx=12, ny=7)
META = RunMeta(seed=3)


def _drive(rec: RunRecorder) -> None:
    op = rec.operator
    for i in range(26):  # the last robot scene (tick 25) flushes every contact
        t = i / 83.0
        pose = Pose2(0.01 * i, 0.0, 0.02 * i)
        c = Contact(t, 0.3, 0.1, 0.3, 0.1, 0.3, 8.0, 0.1, 0.2)
        rec.contacts([c])
        op.contacts([c])
        op.robot(t, pose, 0.5, 0.3, (0.1, 0.0), (0.4, 0.1))
        if i == 3:
            op.path(t, Path(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])))
        if i % 10 == 0:
            op.grid(t, GEOM, np.full(GEOM.shape, 0.5))
        if i == 20:
            op.frontiers(t, [(1.0, 1.0, 0.2), (2.0, 0.5, 0.05)], (1.0, 1.0))


def test_memory_recorder_alone_serves_live_and_keeps_the_operator_topics():
    """No log file: the context holds the server only; the memory copy has every topic."""
    urls: list[str] = []
    mem = MemoryRecorder(META, live=LiveOptions(port=0, speed=0, announce=urls.append))
    rec = RunRecorder(mem)
    try:
        with connect(urls[0], subprotocols=OFFER, open_timeout=10,
                 proxy=None) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
        _drive(rec)
    finally:
        rec.close()
    data = mem.data()
    assert set(data.topics) == set(OPERATOR_TOPICS) | {"/contacts"}
    for topic, msgs in data.messages.items():
        schema = (TOPICS | OPERATOR_TOPICS)[topic][1]
        for m in msgs:
            jsonschema.validate(m, schema)
    # scene and pose due every 0.1 s of run time: ticks 0, 9, 17, 25 of 1/83 s
    assert data.count("/pose") == data.count("/scene/robot") == data.count("/tf") == 4
    tf = data.messages["/tf"][-1]  # the body frame in odom at the last scene (tick 25)
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("odom", "base_link")
    assert tf["translation"]["x"] == pytest.approx(0.25)
    assert 2 * math.atan2(tf["rotation"]["z"], tf["rotation"]["w"]) == pytest.approx(0.5)
    # every contact drawn once, in the batches flushed with the robot scene
    drawn = sum(len(m["entities"][0]["spheres"]) for m in data.messages["/scene/contacts"])
    assert drawn == data.count("/contacts") == 26
    # the path comes with each later grid again (a late joiner still sees it)
    assert data.count("/global_path") == 1 + 2


# Which foxglove-sdk message class a JSON field holds, by field name (not by our schemas).
_FIELD_CLASS = {"timestamp": "Timestamp", "lifetime": "Duration", "pose": "Pose",
                "translation": "Vector3", "rotation": "Quaternion",
                "poses": "Pose", "position": "Vector3", "orientation": "Quaternion",
                "size": "Vector3", "points": "Point3", "color": "Color", "colors": "Color",
                "cell_size": "Vector2", "fields": "PackedElementField",
                "entities": "SceneEntity", "deletions": "SceneEntityDeletion",
                "cubes": "CubePrimitive", "spheres": "SpherePrimitive",
                "lines": "LinePrimitive", "texts": "TextPrimitive", "metadata": "KeyValuePair",
                "arrows": "ArrowPrimitive", "cylinders": "CylinderPrimitive",
                "triangles": "TriangleListPrimitive", "models": "ModelPrimitive"}
_ENUMS = {("LinePrimitive", "type"): ("LinePrimitiveLineType",
                                      ["LineStrip", "LineLoop", "LineList"]),
          ("PackedElementField", "type"): ("PackedElementFieldNumericType",
                                           ["Unknown", "Uint8", "Int8", "Uint16", "Int16",
                                            "Uint32", "Int32", "Float32", "Float64"])}


def _as_sdk(cls_name: str, d: dict):
    """Build the foxglove-sdk's own typed message from one of our JSON payloads: a field
    name the SDK does not know raises TypeError, a wrong value type raises too."""
    import foxglove.messages as fm

    if cls_name in ("Timestamp", "Duration"):
        return getattr(fm, cls_name)(d["sec"], d["nsec"])
    kw = {}
    for k, v in d.items():
        if (cls_name, k) in _ENUMS:
            enum, names = _ENUMS[cls_name, k]
            kw[k] = getattr(getattr(fm, enum), names[v])
        elif k == "data" and cls_name == "Grid":
            kw[k] = base64.b64decode(v)
        elif isinstance(v, list) and k in _FIELD_CLASS:
            kw[k] = [_as_sdk(_FIELD_CLASS[k], x) for x in v]
        elif isinstance(v, dict):
            kw[k] = _as_sdk(_FIELD_CLASS[k], v)
        else:
            kw[k] = v
    return getattr(fm, cls_name)(**kw)


def test_operator_payloads_are_the_sdk_messages_of_their_schema_name():
    """Independent of our JSON schemas: each payload builds the foxglove-sdk's typed message
    named by its schema (field names, nesting, enum values), which encodes."""
    mem = MemoryRecorder(META)
    rec = RunRecorder(mem)
    _drive(rec)
    rec.operator.robot(1.0, Pose2(0.0, 0.0, 0.0), 0.5, 0.3, (0.1, 0.0), (0.4, 0.1), True,
                       SpeedLimit(0.1, "mpc", "risk"))
    data = mem.data()
    for topic in OPERATOR_TOPICS:
        name = OPERATOR_TOPICS[topic][0]
        for m in data.messages[topic]:
            assert _as_sdk(name.removeprefix("foxglove."), m).encode()
    text = data.messages["/scene/robot"][-1]["entities"][0]["texts"][0]["text"]
    assert text == "v_max 0.10 m/s mpc (risk)"


@given(tick_hz=st.floats(25.0, 200.0), period_s=st.floats(0.05, 0.09),
       seconds=st.floats(0.5, 5.0))
def test_the_scene_keeps_its_rate_on_any_tick(tick_hz, period_s, seconds):
    """Published at the first tick at or after each multiple of the period (ticks closer
    than the period): ⌊t_last/period⌋ + 1 scenes, each within one tick of its due time."""
    got: list[float] = []
    op = OperatorView(lambda topic, t, m: got.append(t) if topic == "/pose" else None,
                      period_s)
    n = int(seconds * tick_hz)
    for i in range(n + 1):
        op.robot(i / tick_hz, Pose2(0.0, 0.0, 0.0), 0.5, 0.3, (0.1, 0.0), (0.4, 0.0))
    t_last = n / tick_hz
    assert abs(len(got) - (math.floor(t_last / period_s) + 1)) <= 1  # float ties at k·period
    for k, t in enumerate(got):
        assert k * period_s - 1e-9 <= t < k * period_s + 1.0 / tick_hz + 1e-9


def test_mcap_of_a_live_run_has_the_operator_topics_and_schema_names(tmp_path):
    f = tmp_path / "live.mcap"
    rec = RunRecorder(McapRecorder(f, META, live=LiveOptions(port=0, speed=0)))
    try:
        _drive(rec)
    finally:
        rec.close()
    log = read_log(f)
    for topic in OPERATOR_TOPICS:
        assert log.schemas[topic] == OPERATOR_TOPICS[topic][0]
    assert {log.schemas[t] for t in SCENE_TOPICS if t.startswith("/scene/")} == \
        {"foxglove.SceneUpdate"}


def test_port_in_use_is_an_input_error_naming_it_and_writes_no_file(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(InputError, match=f"--port {port}"):
            McapRecorder(tmp_path / "x.mcap", META, live=LiveOptions(port=port))
    assert not (tmp_path / "x.mcap").exists()


def test_the_cli_names_a_port_in_use(tmp_path, capsys):
    from tacplan.cli import main

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc = main(["run", "--live", "--port", str(port), "--live-speed", "0",
                   "--out", str(tmp_path), "--no-progress"])
    assert rc == 2
    assert f"--port {port}" in capsys.readouterr().err


def test_cli_route_run_live_prints_the_url_and_records_the_operator_topics(tmp_path, capsys):
    """The route task through the CLI: --live --port 0 prints the ws:// URL on stderr; the
    log holds the operator topics a route run has, under their schema names."""
    from tacplan.cli import main

    rc = main(["run", "--live", "--port", "0", "--live-speed", "0", "--out", str(tmp_path),
               "--no-progress", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert re.search(r"live view: ws://127\.0\.0\.1:\d+ ", cap.err)
    log = read_log(json.loads(cap.out)["log"])
    for topic in ("/scene/robot", "/pose", "/occupancy"):
        assert log.schemas[topic] == OPERATOR_TOPICS[topic][0], topic
    assert ("/scene/contacts" in log.schemas) == (log.count("/contacts") > 0)
    assert "/scene/frontiers" not in log.schemas  # frontiers are the explore task's
    assert log.count("/occupancy") == log.count("/memory")


@pytest.mark.parametrize("bad", [LiveOptions(port=70000), LiveOptions(speed=-1.0),
                                 LiveOptions(speed=math.nan), LiveOptions(host="")])
def test_bad_live_options_are_named(bad):
    with pytest.raises(InputError, match=r"--(port|live-speed|live-host)"):
        TrialSpecIn(live=bad).check()


class _FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        assert dt > 0
        self.slept.append(dt)
        self.now += dt


@given(speed=st.floats(0.25, 20.0),
       steps=st.lists(st.tuples(st.floats(0.0, 0.2), st.floats(0.0, 0.05)), max_size=40))
def test_pacer_holds_wall_time_to_sim_time_over_speed(speed, steps):
    """Without lag, after each wait the wall clock since the first call is exactly the sim
    time since it over ``speed``; work that takes longer is never slept on."""
    fc = _FakeClock()
    p = Pacer(speed, max_lag_s=1e9, clock=fc.clock, sleep=fc.sleep)
    t, wall0 = 0.0, fc.now
    p.wait(t)
    for dt_sim, work_s in steps:
        t += dt_sim
        fc.now += work_s  # the tick's own work
        before = fc.now
        p.wait(t)
        assert fc.now == pytest.approx(max(before, wall0 + t / speed), abs=1e-9)


def test_pacer_reanchors_after_a_stall_and_speed_zero_never_sleeps():
    fc = _FakeClock()
    p = Pacer(1.0, max_lag_s=0.5, clock=fc.clock, sleep=fc.sleep)
    p.wait(0.0)
    fc.now += 5.0  # a 5 s stall at sim time 0
    p.wait(0.1)  # 4.9 s behind: re-anchored, no burst
    p.wait(0.2)
    assert fc.slept == [pytest.approx(0.1)]
    fc2 = _FakeClock()
    p0 = Pacer(0.0, clock=fc2.clock, sleep=fc2.sleep)
    for k in range(5):
        p0.wait(float(k))
    assert fc2.slept == []
