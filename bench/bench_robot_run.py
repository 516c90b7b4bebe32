"""The layered stack over the hardware path (Eleven driver ↔ SIL endpoint) beside the same
stack on the simulator, on the same course (issue 7, ``tacplan run --robot eleven``).

(a) **simulator**: ``run_trial`` of ``--policy`` on ``--course`` (seed 0): the stack's tick
    latency p50/p99 (measured inside the tick), rate of advance.
(b) **hardware path**: ``tacplan sim-endpoint`` in a subprocess (loopback UDP + a pty, as a
    user runs it) and :func:`run_robot` with the Eleven driver here, for ``--seconds`` of
    robot time (default: to the finish of one lap): the same tick latency, the loop latency
    (``read_samples`` returning → ``send`` returning), tactile sample loss, heartbeat RTT,
    the endpoint's momentary heartbeat-watchdog stops (host stalls), rate of advance.
(c) **link cut**: an in-process endpoint, the run cut ``--cut-at`` s in: the endpoint's stop
    latency (last heartbeat → zero body command, and cut → zero), the driver's detection
    (cut → ``esp32_silent``, its STATUS timeout) and the run's end.

The wiring is ``examples/eleven-sil.toml``'s watchdogs (widened for this shared host: see
the file). Wall-clock figures on a shared machine include other processes' load; the load
average is printed with the results.

Run: ``.venv/bin/python bench/bench_robot_run.py [--seconds 45] [--cut-at 4]`` (≈ 1.5 min).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from tacplan.config import DEFAULT
from tacplan.experiments.robot_run import RobotRunSpec, run_robot
from tacplan.experiments.trial import TrialSpecIn, run_trial
from tacplan.hardware.eleven import Eleven
from tacplan.hardware.transports import UdpTransport
from tacplan.hardware.wiring import load_wiring, wiring_from_dict
from tacplan.logs import read_log
from tacplan.sim.course import load_course
from tacplan.sim.endpoint import SilEndpoint
from tacplan.sim.robot import SimParams, SimRobot

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = load_wiring(ROOT / "examples" / "eleven-sil.toml")


def _wiring(control: tuple[str, int], tactile: tuple[str, int], vesc_port: str):
    return wiring_from_dict({
        "tactile": {"address": f"{tactile[0]}:{tactile[1]}",
                    "timeout_periods": EXAMPLE.tactile.timeout_periods},
        "esp32": {"address": f"{control[0]}:{control[1]}",
                  "status_timeout_s": EXAMPLE.esp32.status_timeout_s},
        "vesc": {"port": vesc_port, "telemetry_timeout_s": EXAMPLE.vesc.telemetry_timeout_s},
    }, "<bench>")


def _free_port() -> int:
    while True:
        a = UdpTransport(("127.0.0.1", 0))
        port = a.local_address[1]
        a.close()
        try:
            b = UdpTransport(("127.0.0.1", port + 1))
        except Exception:
            continue
        b.close()
        return port


def sim(course: str, policy: str) -> dict:
    res = run_trial(TrialSpecIn(course=course, policy=policy), DEFAULT)
    m = res.metrics
    return {"p50": m.latency.p50_ms, "p99": m.latency.p99_ms, "roa": m.rate_of_advance_mps,
            "end": res.end, "time_s": m.time_s}


def hardware(course: str, policy: str, seconds: float | None, tmp: Path) -> dict:
    port = _free_port()
    link = tmp / "vesc"
    ep = subprocess.Popen(
        [sys.executable, "-c", "import sys; from tacplan.cli import main; "
         "sys.exit(main(sys.argv[1:]))", "sim-endpoint", "--udp", f"127.0.0.1:{port}",
         "--pty", str(link), "--course", course],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ep.stdout.readline()  # the endpoint is serving
        w = _wiring(("127.0.0.1", port), ("127.0.0.1", port + 1), str(link))
        robot = Eleven(w, start=load_course(course).start)
        log = tmp / "hw.mcap"
        res = run_robot(RobotRunSpec(course=course, policy=policy, time_limit_s=seconds,
                                     log_path=log), DEFAULT, robot, handle_signals=False)
    finally:
        ep.terminate()
        out, _ = ep.communicate(timeout=10)
    data = read_log(log)
    m, lk, lp = res.metrics, res.link, res.loop
    hb_stops = sum(1 for e in data.messages.get("/events", []) if e["kind"] == "esp32_watchdog")
    n = lk["samples"] + lk["samples_lost"]
    return {"p50": m.latency.p50_ms, "p99": m.latency.p99_ms, "roa": m.rate_of_advance_mps,
            "end": res.end, "time_s": m.time_s, "loop_p50": lp.loop_p50_ms,
            "loop_p99": lp.loop_p99_ms, "loop_max": lp.loop_max_ms,
            "loss_pct": 100.0 * lk["samples_lost"] / n if n else float("nan"),
            "samples": lk["samples"], "rate_hz": lk["tactile_rate_hz"],
            "rtt_p50": lk["heartbeat_rtt_p50_s"] * 1e3, "rtt_p95": lk["heartbeat_rtt_p95_s"] * 1e3,
            "hb_stops": hb_stops, "endpoint": out.strip().splitlines()[-1] if out else ""}


def link_cut(course: str, policy: str, cut_at_s: float) -> dict:
    robot = SimRobot(load_course(course), SimParams(), np.random.default_rng(0), DEFAULT)
    with SilEndpoint(robot) as ep:
        drv = Eleven(_wiring(ep.control_address, ep.tactile_address, ep.vesc_port),
                     start=load_course(course).start)
        t0 = drv._t0  # the driver's clock: time.monotonic() - t0
        cut = {}

        def do_cut() -> None:
            cut["t"] = time.monotonic()
            ep.cut_link = True

        timer = threading.Timer(cut_at_s, do_cut)
        timer.start()
        res = run_robot(RobotRunSpec(course=course, policy=policy, time_limit_s=cut_at_s + 10),
                        DEFAULT, drv, handle_signals=False)
        timer.cancel()
        t_end = time.monotonic()
        stops = [s for s in ep.stops if s.t_s >= cut["t"]]
        fault_t = next(e.t_s for e in drv.events if e.name == "esp32_silent") + t0
    s = stops[0]
    return {"end": res.end, "stop_from_hb_ms": s.latency_s * 1e3, "late_ms": s.late_s * 1e3,
            "stop_from_cut_ms": (s.t_s - cut["t"]) * 1e3, "v_before": s.v_mps,
            "detect_ms": (fault_t - cut["t"]) * 1e3, "run_end_ms": (t_end - cut["t"]) * 1e3,
            "status_timeout_ms": EXAMPLE.esp32.status_timeout_s * 1e3}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--course", default="figure8")
    ap.add_argument("--policy", default="layered-dstar")
    ap.add_argument("--seconds", type=float, default=None,
                    help="hardware-path run length (default: to the finish)")
    ap.add_argument("--cut-at", type=float, default=4.0)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    a = sim(args.course, args.policy)
    with tempfile.TemporaryDirectory() as d:
        b = hardware(args.course, args.policy, args.seconds, Path(d))
    c = link_cut(args.course, args.policy, args.cut_at)
    print(f"{args.course} / {args.policy}")
    print(f"{'':24s} {'simulator':>10s} {'hw path':>10s} {'hw/sim':>7s}")
    for k, label in (("p50", "tick p50 [ms]"), ("p99", "tick p99 [ms]"),
                     ("roa", "rate of advance [m/s]"), ("time_s", "time [s]")):
        print(f"{label:24s} {a[k]:10.3f} {b[k]:10.3f} {b[k] / a[k]:7.2f}")
    print(f"{'end':24s} {a['end']:>10s} {b['end']:>10s}")
    print(f"hw loop (samples in -> command out): p50 {b['loop_p50']:.3f} ms, p99 "
          f"{b['loop_p99']:.3f} ms, max {b['loop_max']:.1f} ms")
    print(f"tactile: {b['samples']} samples at {b['rate_hz']:.1f} Hz, loss {b['loss_pct']:.3f} %;"
          f" heartbeat RTT p50 {b['rtt_p50']:.2f} ms, p95 {b['rtt_p95']:.2f} ms; "
          f"{b['hb_stops']} momentary endpoint watchdog stops (host stalls > 50 ms)")
    print(f"endpoint: {b['endpoint']}")
    print(f"link cut at {args.cut_at:g} s (moving at {c['v_before']:.2f} m/s): body zero "
          f"{c['stop_from_cut_ms']:.0f} ms after the cut ({c['stop_from_hb_ms']:.0f} ms after "
          f"the last heartbeat, {c['late_ms']:.0f} ms of it host lateness); driver fault "
          f"esp32_silent {c['detect_ms']:.0f} ms after the cut (STATUS timeout "
          f"{c['status_timeout_ms']:.0f} ms); run ended ({c['end']}) {c['run_end_ms']:.0f} ms "
          "after the cut")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
