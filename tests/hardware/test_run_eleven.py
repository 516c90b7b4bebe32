"""``tacplan run --robot eleven``: the layered stack on Eleven through the whole hardware path
(the SIL endpoint behind loopback UDP and a pty), with the simulator's summary keys and log
topics; a link cut and a SIGINT end the run with the robot stopped and the log finished.

The endpoint's own view is the oracle for what the robot did: its sim robot's true distance
(the run only knows odometry), the last body command that came over the link, its e-stop
flag and heartbeat-watchdog stops. The driver's watchdogs are widened as in
test_eleven_sil.py (this host stalls processes for 70-380 ms); the endpoint's heartbeat
watchdog keeps its 50 ms.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tacplan.cli import main
from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.experiments.metrics import TrialMetrics
from tacplan.experiments.robot_run import NEEDS_TRUTH, RobotRunSpec, run_robot
from tacplan.hardware.wiring import load_wiring
from tacplan.logs import METADATA_NAME, log_info, read_log
from tacplan.sim.course import load_course
from tacplan.sim.endpoint import SilEndpoint
from tacplan.sim.geometry import point_in_polygon
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.types import Command, RobotState

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "eleven-sil.toml"


def _sim_json_keys() -> set[str]:
    """The keys ``tacplan run --json`` prints for the simulator (TrialMetrics + log, end)."""
    kw = {f.name: 0 for f in dataclasses.fields(TrialMetrics)}
    m = TrialMetrics(**{**kw, "latency": None, "faults": {}})
    return set(m.to_json_dict()) | {"log", "end"}


#: A 1 m corridor with its egress 1.2 m east of the start (the course file says more).
CORRIDOR = ROOT / "tests" / "data" / "sil-corridor.toml"


def _serve(tmp_path, course: str):
    robot = SimRobot(load_course(course), SimParams(), np.random.default_rng(7), DEFAULT)
    ep = SilEndpoint(robot, pty_link=str(tmp_path / "vesc"))
    c, t = ep.control_address, ep.tactile_address
    wiring = tmp_path / "wiring.toml"
    # ~1 s driver watchdogs: a 376 ms stall of the test process tripped 30 periods (361 ms)
    # in CI once; what these tests check is the run's summary, topics and stop paths
    wiring.write_text(f'[tactile]\naddress = "{t[0]}:{t[1]}"\ntimeout_periods = 83.0\n'
                      f'[esp32]\naddress = "{c[0]}:{c[1]}"\nstatus_timeout_s = 1.0\n'
                      f'[vesc]\nport = "{ep.vesc_port}"\ntelemetry_timeout_s = 1.0\n')
    return ep, wiring


@pytest.fixture
def endpoint(tmp_path):
    ep, wiring = _serve(tmp_path, "figure8")
    yield ep, wiring
    ep.close()


@pytest.fixture
def corridor(tmp_path):
    """The SIL endpoint on :data:`CORRIDOR`, and the course file."""
    ep, wiring = _serve(tmp_path, str(CORRIDOR))
    yield ep, wiring, CORRIDOR
    ep.close()


def _rate_hz(data, topic: str) -> float:
    t = np.asarray(data.log_time_ns[topic], dtype=np.float64) * 1e-9
    return (len(t) - 1) / (t[-1] - t[0])


def test_layered_stack_runs_on_eleven_with_the_simulators_summary_and_topics(
        endpoint, tmp_path, capsys):
    ep, wiring = endpoint
    out = tmp_path / "out"
    rc = main(["run", "--robot", "eleven", "--config", str(wiring), "--policy",
               "layered-dstar", "--json", "--time-limit", "12", "--out", str(out),
               "--no-progress", "--png"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0, summary
    assert _sim_json_keys() <= set(summary), _sim_json_keys() - set(summary)
    for key in NEEDS_TRUTH:  # no truth on a robot: null with a note, never a fake value
        assert summary[key] is None and summary["notes"][key]
    assert summary["end"] == "time_limit" and summary["faults"] == {}, summary
    assert summary["time_s"] == pytest.approx(12.0, abs=0.5)
    assert summary["latency_ms"]["p50"] > 0 and summary["loop_latency_ms"]["p99"] > 0
    assert summary["link"]["samples_lost"] == 0 and summary["link"]["tactile_rate_hz"] > 60
    # the robot moved along the route: odometry progress, and the sim's true distance
    assert summary["progress_m"] > 1.0, summary
    assert ep.robot.distance_m > 1.0 and ep.robot.body_collisions == 0
    # it ended stopped: the last body command over the link was zero, and is applied
    assert ep.last_received == (0.0, 0.0) and ep.body_command == (0.0, 0.0)
    data = read_log(summary["log"], allow_unfinished=False)
    assert _rate_hz(data, "/tactile") == pytest.approx(83.0, rel=0.15)
    for topic in ("/odom", "/command", "/rays", "/tick", "/route", "/link"):
        assert 50.0 < _rate_hz(data, topic) < 90.0, topic  # one per tick, at the sensor's rate
    assert data.count("/memory") >= 10 and data.count("/driver") >= 10
    assert data.count("/true_pose") == 0 and data.count("/reference_command") == 0
    assert data.count("/path") >= 1  # the global layer planned
    stem = out / "figure8-layered-dstar-eleven"
    saved = json.loads(stem.with_suffix(".json").read_text())
    assert saved["summary"] == summary and saved["run"]["robot"] == "eleven"
    assert Path(f"{stem}.wiring.toml").read_text() == wiring.read_text()
    assert Path(f"{stem}.config.toml").exists()
    assert Path(summary["png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_link_cut_ends_the_run_with_a_fault_and_the_robot_stopped(endpoint, tmp_path,
                                                                    capsys):
    ep, wiring = endpoint
    cut = threading.Timer(3.0, lambda: setattr(ep, "cut_link", True))
    cut.start()
    t0 = time.monotonic()
    try:
        rc = main(["run", "--robot", "eleven", "--config", str(wiring), "--json",
                   "--time-limit", "20", "--out", str(tmp_path / "out"), "--no-progress"])
    finally:
        cut.cancel()
    wall = time.monotonic() - t0
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["end"] == "esp32_silent", summary
    assert not summary["success"] and summary["faults"]["esp32_silent"] == 1
    assert wall < 10.0  # ended by the fault, not the time limit
    stop = ep.stops[-1]  # the endpoint's heartbeat watchdog stopped the body
    assert stop.v_mps > 0.0 and stop.latency_s - stop.late_s <= 0.100, stop
    assert ep.tripped and ep.body_command == (0.0, 0.0)
    time.sleep(0.2)
    assert ep.body_command == (0.0, 0.0)
    data = read_log(summary["log"], allow_unfinished=False)  # finished and readable
    kinds = [f["kind"] for f in data.messages["/faults"]]
    assert kinds[-1] == "esp32_silent"
    assert data.messages["/events"][-1]["kind"] == "stopped"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_takes_the_estop_path_and_finishes_the_log(endpoint, tmp_path, signum):
    ep, wiring = endpoint
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from tacplan.cli import main; "
         "sys.exit(main(sys.argv[1:]))", "run", "--robot", "eleven", "--config",
         str(wiring), "--json", "--time-limit", "30", "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        t0 = time.monotonic()
        while (time.monotonic() - t0 < 20 and proc.poll() is None
               and not any(v > 0.05 for _, v, _ in list(ep.applied))):
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.5)
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    summary = json.loads(stdout)
    assert summary["end"] == "interrupted" and not summary["success"]
    assert summary["faults"].get("interrupted") == 1 and summary["faults"].get("estop") == 1
    assert data_fault_detail(summary["log"], "interrupted") == signal.Signals(signum).name
    assert ep.estopped and ep.body_command == (0.0, 0.0)  # ESTOP frame, zero body command
    assert ep.last_received == (0.0, 0.0)
    assert ep._vesc_estop_until > time.monotonic() - 1.0  # MOTOR_ESTOP reached the VESC
    assert log_info(summary["log"]).finished
    data = read_log(summary["log"], allow_unfinished=False)
    assert data.count("/tick") > 20 and data.messages["/events"][-1]["kind"] == "stopped"


def test_the_example_wiring_matches_the_endpoints_defaults():
    w = load_wiring(EXAMPLE)
    assert w.esp32.link.address == "127.0.0.1:47010"  # `tacplan sim-endpoint` defaults
    assert w.tactile.link.address == "127.0.0.1:47011"  # PORT + 1
    assert w.vesc.link.port == "/tmp/tacplan-sil-vesc"


def data_fault_detail(path: str, kind: str) -> str:
    return next(f["detail"] for f in read_log(path).messages["/faults"] if f["kind"] == kind)


class _Truthless:
    """A SimRobot with the truth stripped and a driver-like supervision surface: it latches
    a fault at ``fault_at_s`` (sim time)."""

    def __init__(self, fault_at_s: float, course: str = "figure8") -> None:
        self.sim = SimRobot(load_course(course), SimParams(), np.random.default_rng(3),
                            DEFAULT)
        self.fault_at_s = fault_at_s
        self.latched = False
        self.sent: list[Command] = []
        self.closed = 0
        self._events: list = []

    def read_samples(self):
        return self.sim.read_samples()

    def state(self) -> RobotState:
        s = self.sim.state()
        if s.t_s >= self.fault_at_s and not self.latched:
            self.latched = True
            self._events.append(_Ev(s.t_s, "fault", "tactile_dropout", "test"))
        return dataclasses.replace(s, true_pose=None)

    def send(self, command: Command) -> None:
        self.sent.append(command)
        self.sim.send(Command.stop() if self.latched else command)

    def close(self) -> None:
        self.closed += 1
        self.sim.close()

    def drain_events(self):
        out, self._events = self._events, []
        return out

    def request_estop(self) -> None:
        pass


@dataclasses.dataclass(frozen=True)
class _Ev:
    t_s: float
    kind: str
    name: str
    detail: str


def test_a_latched_driver_fault_ends_the_run_stopped_and_scored_on_odometry():
    robot = _Truthless(fault_at_s=4.0)
    res = run_robot(RobotRunSpec(time_limit_s=30.0), DEFAULT, robot, handle_signals=False)
    assert res.end == "tactile_dropout" and res.driver_faults == (("tactile_dropout", "test"),)
    assert res.metrics.faults == {"tactile_dropout": 1} and not res.metrics.success
    assert robot.closed == 1 and robot.sent[-1] == Command.stop()
    assert res.odom_xy[-1, 0] == pytest.approx(4.0, abs=0.05)
    # distance is the odometry's path length (no /true_pose in the log)
    d = float(np.sum(np.hypot(*np.diff(res.odom_xy[:, 1:], axis=0).T)))
    assert res.metrics.distance_m == pytest.approx(d, rel=0.02) and d > 0.3
    assert res.summary()["body_collisions"] is None


def test_live_view_on_a_robot_is_served_and_never_paced():
    from tacplan.live import LiveOptions

    urls = []
    robot = _Truthless(fault_at_s=3.0)
    res = run_robot(RobotRunSpec(time_limit_s=30.0, live=LiveOptions(
        port=0, speed=0.01, announce=urls.append)), DEFAULT, robot, handle_signals=False)
    assert urls and urls[0].startswith("ws://127.0.0.1:")
    assert res.end == "tactile_dropout"
    assert res.wall_time_s < 30.0  # at speed 0.01 the 3 s of robot time would take 300 s


class _Crashing(_Truthless):
    def read_samples(self):
        if self.sim.state().t_s >= 2.0:
            raise RuntimeError("the sensor driver crashed")
        return super().read_samples()


def test_a_crash_propagates_with_the_robot_stopped_and_the_log_finished(tmp_path):
    robot = _Crashing(fault_at_s=math.inf)
    log = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError, match="crashed"):
        run_robot(RobotRunSpec(time_limit_s=30.0, log_path=log), DEFAULT, robot,
                  handle_signals=False)
    assert robot.closed == 1 and robot.sent[-1] == Command.stop()
    assert log_info(log).finished
    data = read_log(log, allow_unfinished=False)
    assert data.count("/tick") > 100 and data.messages["/events"][-1]["kind"] == "stopped"


def test_cli_errors_name_the_option(tmp_path, capsys):
    assert main(["run", "--robot", "eleven", "--out", str(tmp_path)]) == 2
    assert "--config WIRING.toml is required" in capsys.readouterr().err
    assert main(["run", "--time-limit", "5", "--out", str(tmp_path)]) == 2
    assert "--robot eleven" in capsys.readouterr().err
    assert main(["run", "--robot", "eleven", "--config", str(EXAMPLE), "--time-limit", "-1",
                 "--out", str(tmp_path)]) == 2
    assert "--time-limit" in capsys.readouterr().err


def _in_egress(course: str, x_m: float, y_m: float) -> bool:
    return bool(point_in_polygon(np.array([[x_m, y_m]]), load_course(course).egress)[0])


def test_explore_runs_on_eleven_to_the_egress_through_the_hardware_path(corridor, tmp_path,
                                                                         capsys):
    ep, wiring, course = corridor
    out = tmp_path / "out"
    rc = main(["run", "--task", "explore", "--robot", "eleven", "--config", str(wiring),
               "--course", str(course), "--json", "--out", str(out), "--no-progress",
               "--png"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["end"] == "egress" and summary["success"], summary
    assert summary["faults"] == {} and summary["link"]["samples_lost"] == 0
    ex = summary["explore"]
    assert ex["reached_egress"] and ex["goals_chosen"] >= 2, ex
    # nothing between the start (0.45, 0.5) and the egress (x >= 1.6): the straight line
    assert ex["shortest_egress_m"] == pytest.approx(1.15, abs=0.05)
    assert ex["path_ratio"] == pytest.approx(summary["distance_m"] / ex["shortest_egress_m"])
    assert 0.3 < ex["explored_area_m2"] <= 2.4  # touch-confirmed, inside the 2.4 m² corridor
    # the endpoint's truth: the body really is at the egress, it never hit a wall, and the
    # run ended with the robot stopped
    true = ep.robot.state().true_pose
    assert true.x_m > 1.5 and ep.robot.body_collisions == 0, true
    assert ep.last_received == (0.0, 0.0) and ep.body_command == (0.0, 0.0)
    data = read_log(summary["log"], allow_unfinished=False)
    ev = data.messages["/events"]
    assert sum(e["kind"] == "goal" for e in ev) == ex["goals_chosen"]
    assert [e["detail"] for e in ev if e["kind"] == "finish"] == ["egress reached (odometry)"]
    assert data.count("/scene/frontiers") >= 1 and data.count("/path") >= 1
    assert data.count("/route") == 0 and data.count("/true_pose") == 0
    assert data.metadata[METADATA_NAME]["task"] == "explore"
    stem = out / "sil-corridor-explore-layered-dstar-eleven"
    saved = json.loads(stem.with_suffix(".json").read_text())
    assert saved["summary"] == summary and saved["run"]["task"] == "explore"
    assert Path(summary["png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the operator's report of what the robot found, from the robot's log: the course file
    # is the plan to compare with (no true pose: the map is taken as in the course frame)
    assert main(["describe", summary["log"], "--out", str(tmp_path / "desc"), "--course",
                 str(course), "--json"]) == 0
    desc = json.loads(capsys.readouterr().out)
    assert desc["egress_reached"] is True and desc["shortest_path"]["target"] == "egress"
    assert desc["route"]["length_m"] == pytest.approx(summary["distance_m"], rel=0.02)
    cmp = desc["comparison"]
    assert cmp["course"] == "sil-corridor" and cmp["agreement"] >= 0.9, cmp
    assert cmp["drift_free"] is None  # nothing to rebuild it from on a robot
    for name in ("describe.md", "overview.png", "map.yaml"):
        assert (tmp_path / "desc" / name).stat().st_size > 0


def test_explore_metrics_on_a_robot_come_from_the_odometry_and_the_learned_map():
    course = CORRIDOR
    robot = _Truthless(fault_at_s=math.inf, course=str(course))
    res = run_robot(RobotRunSpec(course=str(course), task="explore"), DEFAULT, robot,
                    handle_signals=False)
    ex = res.explore
    assert res.end == "egress" and res.metrics.success and ex is not None, res.end
    assert robot.closed == 1 and robot.sent[-1] == Command.stop()
    od = res.odom_xy[-1]
    assert _in_egress(str(course), od[1], od[2])  # ended as the odometry entered it
    assert not _in_egress(str(course), *res.odom_xy[-2, 1:])
    tp = robot.sim.state().true_pose  # the hidden truth: there too, within the drift
    assert tp.x_m > 1.5 and robot.sim.body_collisions == 0
    assert ex.time_to_egress_s == pytest.approx(od[0] - res.odom_xy[0, 0], abs=0.02)
    g = res.final_map.geometry
    assert ex.explored_area_m2 == pytest.approx(res.final_map.counts()["free"] *
                                                g.resolution_m ** 2)
    d = float(np.sum(np.hypot(*np.diff(res.odom_xy[:, 1:], axis=0).T)))
    assert ex.path_ratio == pytest.approx(d / ex.shortest_egress_m, rel=0.02)
    assert ex.goals_chosen >= 2
    s = res.summary()
    assert s["explore"]["reached_egress"] and s["body_collisions"] is None


def test_explore_on_a_robot_rejects_what_it_cannot_run(tmp_path, capsys):
    base = ["run", "--task", "explore", "--robot", "eleven", "--config", str(EXAMPLE),
            "--out", str(tmp_path / "out")]
    assert main([*base, "--course", "figure8"]) == 2  # no [egress] region
    assert "egress" in capsys.readouterr().err
    assert main([*base, "--course", "room-clutter", "--laps", "2"]) == 2
    assert "--laps 2" in capsys.readouterr().err
    assert main([*base, "--course", "room-clutter", "--policy", "m3"]) == 2
    assert "needs a global layer" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing written, no robot contacted
    with pytest.raises(InputError, match="--task 'swim'"):
        RobotRunSpec(task="swim").check()
