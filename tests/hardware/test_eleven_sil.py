"""End to end through the hardware path: the Eleven driver against the SIL endpoint over
loopback UDP (127.0.0.1 only) and a pty. Samples at ~83 Hz with no loss, body motion in the
sim, link loss stopping the body within 100 ms, fresh heartbeats to resume, tactile dropout
faults, rejected NaN/out-of-range telemetry, e-stop and close leaving the robot stopped.

The machine running the tests is shared and loaded (scheduling stalls of 70-210 ms were
measured, with the endpoint alone too): the driver's watchdogs are widened here (tactile 30
periods, 361 ms; ESP32 and VESC 0.5 s) so that motion tests are not cut by the host, not by
the link; their logic is tested on a fake clock in test_watchdog.py, and the dropout and cut
tests silence a link for far longer. The stop-latency bound is asserted on the endpoint's
own measurement, with the time its thread waited past its deadline for the CPU taken out
(``StopRecord.late_s``), and on the median of raw latencies over several stops.
"""

from __future__ import annotations

import itertools
import math
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.errors import ConfigError
from tacplan.hardware import control_codec as cc
from tacplan.hardware import vesc
from tacplan.hardware.crc import crc16_xmodem
from tacplan.hardware.eleven import Eleven, _limit
from tacplan.hardware.tactile_codec import TactileCalibration, bend_to_radians, fsr_to_newtons
from tacplan.hardware.transports import TransportError, UdpTransport
from tacplan.hardware.wiring import load_wiring, loads_wiring, wiring_from_dict
from tacplan.sim.course import load_course
from tacplan.sim.endpoint import SilEndpoint, newtons_to_fsr_raw, radians_to_bend_raw
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.types import Command, Robot, SweepMode, TentacleCommand

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "eleven-sil.toml"
SWEEP = TentacleCommand(SweepMode.SWEEP, math.radians(40), 1.0, 0.0)


def _wiring(ep: SilEndpoint, **tactile):
    c, t = ep.control_address, ep.tactile_address
    tac = {"address": f"{t[0]}:{t[1]}", "timeout_periods": 30.0, **tactile}
    return wiring_from_dict({"tactile": tac,
                             "esp32": {"address": f"{c[0]}:{c[1]}", "status_timeout_s": 0.5},
                             "vesc": {"port": ep.vesc_port, "telemetry_timeout_s": 0.5}},
                            "<test>")


@pytest.fixture
def sil():
    robot = SimRobot(load_course("figure8"), SimParams(), np.random.default_rng(0), DEFAULT)
    ep = SilEndpoint(robot)
    drv = Eleven(_wiring(ep))
    yield ep, drv
    drv.close()
    ep.close()


def _drive(drv: Eleven, seconds: float, cmd: Command) -> list:
    got = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        got += drv.read_samples()
        drv.send(cmd)
    return got


def _moving(ep: SilEndpoint, v_min: float = 0.0, window_s: float = 0.3) -> bool:
    """True when the sim was driven forward faster than ``v_min`` within the last window (a
    momentary heartbeat-watchdog stop, from a scheduling stall on this loaded host, does
    not count as standing still)."""
    now = time.monotonic()
    return any(v > v_min for t, v, _ in list(ep.applied) if now - t <= window_s)


def _wait(pred, timeout_s: float = 1.0) -> float | None:
    """Seconds until ``pred()`` held (polled every ms), None if it never did."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if pred():
            return time.monotonic() - t0
        time.sleep(0.001)
    return None


def test_drives_the_sim_with_samples_at_83_hz_and_no_loss(sil):
    ep, drv = sil
    robot: Robot = drv
    x0 = ep.robot.true_pose
    t0 = time.monotonic()
    samples = _drive(drv, 3.0, Command(0.2, 0.15, SWEEP))
    dt = time.monotonic() - t0
    seqs = [s.seq for s in samples]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # consecutive: no loss, no dup
    assert drv.stream.seq.lost == 0 and drv.stream.samples_rejected == 0
    rate = len(samples) / dt
    assert 70.0 <= rate <= 90.0, rate
    ts = [s.t_s for s in samples]
    assert all(b > a for a, b in itertools.pairwise(ts))
    assert np.median(np.diff(ts)) == pytest.approx(1 / 83, rel=0.05)  # device clock mapped
    moved = math.hypot(ep.robot.true_pose.x_m - x0.x_m, ep.robot.true_pose.y_m - x0.y_m)
    assert moved > 0.2 and ep.robot.distance_m > 0.2
    st = robot.state()
    assert math.hypot(st.odom.x_m, st.odom.y_m) > 0.2  # odometry from the ESP32's STATUS
    assert st.true_pose is None
    joints = [s.joint_rad for s in samples]
    assert max(joints) - min(joints) > math.radians(40)  # the sweep went over SET_POS
    assert max(abs(j) for j in joints) <= math.radians(40) + 0.05
    assert drv.stats().heartbeat_rtt_p50_s < 0.05
    assert not [e for e in drv.events if e.kind == "fault"], drv.events


def test_commands_are_clamped_and_rate_limited(sil):
    ep, drv = sil
    _drive(drv, 0.15, Command(5.0, -9.0, SWEEP))
    v, _w = ep.body_command
    assert 0.0 < v <= 0.6 * 0.2 + 1e-6  # accel 0.6 m/s^2: after <= 0.2 s at most 0.12 m/s
    _drive(drv, 1.0, Command(5.0, -9.0, SWEEP))
    vs = [a[1] for a in ep.applied]
    ws = [a[2] for a in ep.applied]
    assert max(vs) == pytest.approx(0.3, abs=1e-6) and min(ws) == pytest.approx(-1.2, abs=1e-6)
    assert max(vs) <= 0.3 + 1e-6 and min(ws) >= -1.2 - 1e-6
    _drive(drv, 0.05, Command.stop())  # slowing down is immediate
    assert ep.body_command == (0.0, 0.0)
    drv.send(Command(math.nan, 0.0))
    assert any(e.name == "nonfinite_command" for e in drv.events)
    assert _limit(0.2, -0.2, 0.01) == pytest.approx(0.01 * -1)  # through zero, then limited
    assert _limit(0.2, 0.1, 0.01) == 0.1


def test_link_cut_stops_the_body_within_100_ms_and_needs_a_reset(sil):
    ep, drv = sil
    _drive(drv, 1.0, Command(0.2, 0.0, SWEEP))
    assert _moving(ep, 0.1)
    ep.cut_link = True
    t_cut = time.monotonic()
    seen = []
    while time.monotonic() - t_cut < 0.9:
        drv.read_samples()
        drv.send(Command(0.2, 0.0, SWEEP))
        if not seen and ep.body_command == (0.0, 0.0):
            seen.append(time.monotonic() - t_cut)
    assert ep.stops, "the endpoint's heartbeat watchdog never fired"
    stop = ep.stops[-1]
    assert stop.v_mps > 0.1 and stop.latency_s - stop.late_s <= 0.100, stop
    assert seen and seen[0] <= 0.150, seen  # seen from this thread, scheduling included
    assert any(e.name == "esp32_silent" for e in drv.events)  # the driver's own watchdog
    assert not drv.healthy
    ep.cut_link = False
    _drive(drv, 0.3, Command(0.2, 0.0, SWEEP))
    assert not ep.tripped  # fresh heartbeats re-armed the endpoint...
    assert ep.body_command == (0.0, 0.0)  # ...but the driver's latch keeps sending zeros
    assert drv.reset_faults()
    _drive(drv, 0.5, Command(0.2, 0.0, SWEEP))
    assert _moving(ep)


def test_stack_hang_stops_body_within_100_ms_and_releases_joint(sil):
    ep, drv = sil
    seen = []
    for _ in range(4):
        _drive(drv, 0.5, Command(0.2, 0.0, SWEEP))
        n = len(ep.stops)
        # the 'stack' stops ticking: no send, no heartbeat
        dt = _wait(lambda n=n: ep.body_command == (0.0, 0.0) and len(ep.stops) > n, 0.5)
        assert dt is not None, (ep.stops, drv.events)
        seen.append(dt)
    hang_stops = ep.stops[-4:]
    assert all(s.latency_s - s.late_s <= 0.100 for s in hang_stops), hang_stops
    assert float(np.median([s.latency_s for s in hang_stops])) <= 0.100, hang_stops
    assert float(np.median(seen)) <= 0.100, seen  # seen from this thread
    t_last = time.monotonic()
    time.sleep(0.35)  # past the VESC app timeout (0.25 s): SET_POS stopped with the stack
    assert time.monotonic() - ep._last_vesc_cmd > ep.app_timeout_s
    assert t_last - ep._last_vesc_cmd < 0.6


def test_fresh_heartbeat_is_needed_before_motion_resumes():
    robot = SimRobot(load_course("figure8"), SimParams(), np.random.default_rng(1), DEFAULT)
    with SilEndpoint(robot) as ep:
        link = UdpTransport(("127.0.0.1", 0), remote=ep.control_address)
        seq = iter(range(1, 10000))

        def hb():
            link.send(cc.encode(cc.Heartbeat(next(seq), 0)))

        def body(v):
            link.send(cc.encode(cc.BodyCommand(next(seq), v, 0.0)))

        body(0.2)  # no heartbeat yet: ignored
        time.sleep(0.05)
        assert ep.body_command == (0.0, 0.0)
        for _ in range(10):
            hb()
            body(0.2)
            time.sleep(0.012)
        assert ep.body_command == (0.2, 0.0) or ep.body_command[0] == pytest.approx(0.2)
        t0 = time.monotonic()
        assert _wait(lambda: ep.tripped, 0.5) is not None
        assert time.monotonic() - t0 <= 0.1 and ep.body_command == (0.0, 0.0)
        for _ in range(10):  # body commands alone do not resume
            body(0.2)
            time.sleep(0.012)
        assert ep.body_command == (0.0, 0.0) and ep.tripped
        for _ in range(10):  # a fresh heartbeat, then the body command applies
            hb()
            body(0.2)
            time.sleep(0.012)
        assert ep.body_command[0] == pytest.approx(0.2) or not ep.tripped
        link.close()


def test_tactile_dropout_stops_the_robot_with_a_fault_event(sil):
    ep, drv = sil
    _drive(drv, 0.8, Command(0.2, 0.0, SWEEP))
    assert _moving(ep)
    ep.tactile_paused = True
    got = _drive(drv, 0.8, Command(0.2, 0.0, SWEEP))
    assert len(got) <= 3
    faults = [e for e in drv.events if e.name == "tactile_dropout"]
    assert len(faults) == 1 and faults[0].kind == "fault"
    assert ep.body_command == (0.0, 0.0) and not drv.healthy
    ep.tactile_paused = False
    _drive(drv, 0.3, Command(0.2, 0.0, SWEEP))
    assert ep.body_command == (0.0, 0.0)  # latched: the sensor's return does not resume
    assert drv.reset_faults()
    _drive(drv, 0.4, Command(0.2, 0.0, SWEEP))
    assert _moving(ep)


def _raw_status(v: float) -> bytes:
    body = struct.pack("<BBH", 1, int(cc.MessageType.STATUS), 9) + struct.pack(
        "<BfffHH", 0, 11.1, v, 0.0, 0x0100, 0)
    body += struct.pack("<H", crc16_xmodem(body))
    return b"\x00" + cc.cobs_encode(body) + b"\x00"


def test_nan_and_out_of_range_telemetry_is_rejected_never_passed_on(sil):
    ep, drv = sil
    _drive(drv, 0.3, Command.stop())
    before = drv.control.faults[cc.FrameFault.RANGE]
    for bad in (math.nan, math.inf, 7.0):
        ep.inject_control(_raw_status(bad))
    bad_vals = vesc.VescValues(mask=(1 << 8) | (1 << 16), v_in_v=500.0, pid_pos_rad=0.0)
    ep.inject_vesc(vesc.pack_frame(vesc.encode_values_payload(bad_vals, selective=True)))
    wild = vesc.VescValues(mask=1 << 16, pid_pos_rad=3.0)  # beyond the joint's travel
    ep.inject_vesc(vesc.pack_frame(vesc.encode_values_payload(wild, selective=True)))
    samples = []
    for _ in range(30):
        samples += drv.read_samples()
        drv.send(Command.stop())
        st = drv.state()
        assert all(math.isfinite(x) for x in (st.v_mps, st.omega_radps, st.odom.x_m,
                                              st.odom.y_m, st.joint_rad))
        assert abs(st.v_mps) <= 0.5 and abs(st.joint_rad) < 3.0
    assert drv.control.faults[cc.FrameFault.RANGE] - before == 3
    assert drv.vesc_decoder.rejected_range >= 1 and drv.joint_rejected >= 1
    assert all(abs(s.joint_rad) < 3.0 and math.isfinite(s.fsr_n) for s in samples)


def test_estop_zeroes_everything_and_latches(sil):
    ep, drv = sil
    _drive(drv, 0.8, Command(0.2, 0.3, SWEEP))
    drv.estop()
    assert _wait(lambda: ep.estopped and ep.body_command == (0.0, 0.0), 0.5) is not None
    assert _wait(lambda: ep._vesc_estop_until > time.monotonic(), 0.5) is not None
    _drive(drv, 0.3, Command(0.2, 0.3, SWEEP))
    assert ep.body_command == (0.0, 0.0) and drv.estopped and not drv.reset_faults()
    assert any(e.name == "estop" for e in drv.events)


def test_close_leaves_the_robot_stopped(sil):
    ep, drv = sil
    _drive(drv, 0.8, Command(0.2, 0.0, SWEEP))
    drv.close()
    drv.close()
    assert _wait(lambda: ep.body_command == (0.0, 0.0), 0.1) is not None
    assert drv.read_samples() == []
    drv.send(Command(0.2, 0.0))  # ignored after close


def test_connect_fails_cleanly_when_a_device_is_silent():
    robot = SimRobot(load_course("figure8"), SimParams(), np.random.default_rng(2), DEFAULT)
    with SilEndpoint(robot) as ep:
        dead = UdpTransport(("127.0.0.1", 0))
        port = dead.local_address[1]
        c = ep.control_address
        w = wiring_from_dict({"tactile": {"address": f"127.0.0.1:{port}"},
                              "esp32": {"address": f"{c[0]}:{c[1]}"},
                              "vesc": {"port": ep.vesc_port},
                              "limits": {"connect_timeout_s": 0.3}}, "<test>")
        with pytest.raises(TransportError, match="tactile"):
            Eleven(w)
        dead.close()


def test_calibration_round_trips_through_the_endpoint():
    cal = TactileCalibration()
    for f in (0.0, 0.5, 5.0, 20.0, 60.0, 98.0):
        assert fsr_to_newtons(newtons_to_fsr_raw(f, cal), cal) == pytest.approx(f, abs=0.3)
    for b in (-0.5, 0.0, 0.3):
        assert bend_to_radians(radians_to_bend_raw(b, cal), cal) == pytest.approx(b, abs=1e-3)


def test_wiring_file_loads_and_errors_name_the_key(tmp_path):
    w = load_wiring(EXAMPLE)
    assert w.tactile.link.kind == "udp" and w.vesc.link.baud == 115200
    assert w.tactile.timeout_s == pytest.approx(30 / 83)  # SIL on a loaded host: see the file
    base = ('[tactile]\naddress = "127.0.0.1:1"\n[esp32]\naddress = "127.0.0.1:2"\n'
            '[vesc]\nport = "/dev/null"\n')
    cases = {
        "[vesc].baud": base + "baud = 0\n",
        "[vesc].app_timeout_s": base + "app_timeout_s = 1.0\n",
        "[vesc].colour": base + "colour = 1\n",
        "[limits].v_max_mps": base + "[limits]\nv_max_mps = -1\n",
        "[tactile.calibration].k_n_per_s": base + "[tactile.calibration]\nk_n_per_s = 'x'\n",
        "[esp32].address": base.replace('address = "127.0.0.1:2"', 'address = "nowhere"'),
        "[esp32].transport": base.replace('[esp32]\n', '[esp32]\ntransport = "can"\n'),
        "[gpio]": base + "[gpio]\n",
    }
    for key, text in cases.items():
        with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
            loads_wiring(text, "w.toml")
    with pytest.raises(ConfigError, match="cannot read"):
        load_wiring(tmp_path / "missing.toml")


def test_the_layered_stack_drives_the_sim_through_the_hardware_path():
    from tacplan.maps.world import WorldModel
    from tacplan.sim.route import RouteTracker
    from tacplan.stack import Stack, algorithm

    course = load_course("figure8")
    robot = SimRobot(course, SimParams(), np.random.default_rng(3), DEFAULT)
    start = robot.true_pose
    with SilEndpoint(robot) as ep, Eleven(_wiring(ep), start=start) as drv:
        world = WorldModel(DEFAULT, course.grid_geometry(DEFAULT.grid.resolution_m,
                                                         DEFAULT.rays.horizon_m + 0.5))
        stack = Stack.build(DEFAULT, world, algorithm("layered-dstar"),
                            course.route.centre_line, course.route.closed,
                            (start.x_m, start.y_m))
        tracker = RouteTracker(course, start.x_m, start.y_m)
        ticks = faults = 0
        t_end = time.monotonic() + 6.0
        while time.monotonic() < t_end:
            samples = drv.read_samples()
            state = drv.state()
            res = stack.tick(state, samples)
            drv.send(res.command)
            stack.plan_between_ticks(state)
            ticks += 1
            faults += res.fault is not None
            tp = ep.robot.true_pose
            status = tracker.update(tp.x_m, tp.y_m)
        assert faults == 0 and ticks > 200
        assert status.progress_m > 0.3, status
        assert ep.robot.body_collisions == 0
        assert drv.stream.seq.lost == 0
        assert not [e for e in drv.events if e.kind == "fault"], drv.events


def test_the_esp32_button_and_a_vesc_fault_stop_the_robot(sil):
    ep, drv = sil
    _drive(drv, 0.5, Command(0.2, 0.0, SWEEP))
    faulty = vesc.VescValues(mask=(1 << 15) | (1 << 16), fault_code=4, pid_pos_rad=0.0)
    ep.inject_vesc(vesc.pack_frame(vesc.encode_values_payload(faulty, selective=True)))
    _drive(drv, 0.2, Command(0.2, 0.0, SWEEP))
    ev = [e for e in drv.events if e.name == "vesc_fault"]
    assert len(ev) == 1 and "ABS_OVER_CURRENT" in ev[0].detail
    assert ep.body_command == (0.0, 0.0) and not drv.healthy
    assert drv.reset_faults()
    _drive(drv, 0.5, Command(0.2, 0.0, SWEEP))
    assert _moving(ep)
    ep.estopped = True  # the ESP32's button: STATUS carries ESTOP_PRESSED
    _drive(drv, 0.3, Command(0.2, 0.0, SWEEP))
    assert drv.estopped and any(e.name == "estop" and e.detail == "BUTTON"
                                for e in drv.events)
    assert ep.body_command == (0.0, 0.0)


def _cli(argv):
    import argparse

    from tacplan.cli import eleven_cmd

    parser = argparse.ArgumentParser(prog="tacplan")
    eleven_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_eleven_check_reports_rates_loss_latency_and_firmware(tmp_path, capsys):
    import json

    robot = SimRobot(load_course("figure8"), SimParams(), np.random.default_rng(4), DEFAULT)
    with SilEndpoint(robot) as ep:
        c, t = ep.control_address, ep.tactile_address
        path = tmp_path / "wiring.toml"
        path.write_text(f'[tactile]\naddress = "{t[0]}:{t[1]}"\ntimeout_periods = 30.0\n'
                        f'[esp32]\naddress = "{c[0]}:{c[1]}"\nstatus_timeout_s = 0.5\n'
                        f'[vesc]\nport = "{ep.vesc_port}"\ntelemetry_timeout_s = 0.5\n')
        rc = _cli(["eleven", "check", str(path), "--duration-s", "1.0", "--json"])
        report = json.loads(capsys.readouterr().out)
        x0 = ep.robot.true_pose
    assert rc == 0, report
    assert 60.0 < report["tactile"]["rate_hz"] < 90.0 and report["tactile"]["lost"] == 0
    assert report["esp32"]["firmware"] == "1.0" and report["esp32"]["heartbeat_rtt_p50_ms"] > 0
    assert report["vesc"]["replies"] > 10 and report["vesc"]["fault"] == "NONE"
    assert robot.distance_m == 0.0 and x0 == robot.true_pose  # the check stands still


def test_sim_endpoint_command_serves_the_links(tmp_path):
    import subprocess
    import sys

    probe = UdpTransport(("127.0.0.1", 0))
    port = probe.local_address[1]
    probe.close()
    link = tmp_path / "vesc"
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from tacplan.cli.eleven_cmd import _cli_main; "
         "sys.exit(_cli_main(sys.argv[1:]))", "sim-endpoint", "--udp", f"127.0.0.1:{port}",
         "--pty", str(link), "--duration-s", "2.5"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert f"127.0.0.1:{port}" in first and str(link) in first, first
        w = wiring_from_dict({"tactile": {"address": f"127.0.0.1:{port + 1}",
                                          "timeout_periods": 30.0},
                              "esp32": {"address": f"127.0.0.1:{port}",
                                        "status_timeout_s": 0.5},
                              "vesc": {"port": str(link), "telemetry_timeout_s": 0.5}})
        with Eleven(w) as drv:
            got = _drive(drv, 0.5, Command(0.1, 0.0, SWEEP))
            assert len(got) > 25 and drv.stream.seq.lost == 0
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
        assert "watchdog stops" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not link.exists()  # the symlink is removed on exit


@pytest.fixture(params=["sim", "eleven"])
def any_robot(request):
    """Every implementation of the Robot protocol: the simulator, and Eleven over SIL."""
    sim = SimRobot(load_course("figure8"), SimParams(), np.random.default_rng(5), DEFAULT)
    if request.param == "sim":
        yield sim
        sim.close()
        return
    ep = SilEndpoint(sim)
    drv = Eleven(_wiring(ep), start=sim.true_pose)
    yield drv
    drv.close()
    ep.close()


def test_robot_contract(any_robot):
    from tacplan.types import RobotState, TactileSample

    robot: Robot = any_robot
    samples = []
    for _ in range(60):
        samples += robot.read_samples()
        robot.send(Command(0.1, 0.1, SWEEP))
    assert samples and all(isinstance(s, TactileSample) for s in samples)
    assert [s.seq for s in samples] == sorted(s.seq for s in samples)  # oldest first
    assert all(math.isfinite(x) for s in samples for x in (s.t_s, s.fsr_n, s.bend_rad,
                                                            s.joint_rad))
    st = robot.state()
    assert isinstance(st, RobotState) and st.odom.is_finite()
    assert st.t_s >= samples[-1].t_s - 0.05
    robot.send(Command(math.nan, math.inf))  # never raises; becomes a stop
    robot.close()
    robot.close()
