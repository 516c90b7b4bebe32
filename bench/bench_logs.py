"""Run-log speed: a realistic 83 Hz trial mix written through the recorders.

Per tick: one tactile sample, /odom, /true_pose, /command, /reference_command, /rays
(72 rays × 5 arrays: headings, d_free quantised to the 2.5 cm step, sparse J_mem, τ̂, cost),
/tick and /route; every 5th tick a contact; a 1 Hz /memory grid (figure-8 extent
3.0 × 5.4 m at 2.5 cm = 120 × 216 cells, float32 memory + occupancy, mostly zero/unknown).
Reported: messages/s written, overhead per tick (median, p99, mean — the mean includes the
grid ticks), file size, and read-back speed; for the MCAP recorder (foxglove-sdk, zstd,
64 KiB chunks, 1 s flush), with /rays decimated ×4, and the in-memory recorder.

Run: ``.venv/bin/python bench/bench_logs.py [SECONDS]`` (default 60 s of simulated trial).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from tacplan.config import DEFAULT
from tacplan.logs import (
    McapOptions,
    McapRecorder,
    MemoryRecorder,
    Recorder,
    RecordOptions,
    RunMeta,
    RunRecorder,
    read_log,
)
from tacplan.maps.grid import GridGeometry
from tacplan.types import Command, Contact, Pose2, RobotState, TactileSample

HZ = 83.0
GEOM = GridGeometry(0.025, -1.5, -2.7, 120, 216)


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


def trial(rec: RunRecorder, seconds: float) -> list[int]:
    """Drive ``rec`` with the trial mix; per-tick recording time in ns."""
    rng = np.random.default_rng(0)
    n_ticks = round(seconds * HZ)
    rel = np.linspace(-np.pi / 2, np.pi / 2, 72)
    # A memory field that is zero but for a few contact blobs, an occupancy probability
    # that is 0.5 (unknown) but for a swept-free lane and walls: what a trial looks like.
    yy, xx = np.mgrid[0:GEOM.ny, 0:GEOM.nx]
    mem = np.zeros(GEOM.shape)
    for cy, cx in rng.integers(0, [GEOM.ny, GEOM.nx], size=(12, 2)):
        mem += np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / 8.0) * (np.abs(yy - cy) < 6)
    occ = np.full(GEOM.shape, 0.5)
    occ[:, 30:90] = 0.12
    occ[:, 28:30] = occ[:, 90:92] = 0.95
    ray_sets, costs = [], []
    for k in range(8):
        d_free = np.minimum(np.round(rng.uniform(0.05, 2.0, 72) / 0.025) * 0.025, 1.5)
        j_mem = np.where(rng.random(72) < 0.2, rng.uniform(0, 2, 72), 0.0)
        tau = np.where(rng.random(72) < 0.5, rng.uniform(0, 1, 72), 0.0)
        ray_sets.append(_Rays(rel + 0.1 * k, rel, d_free, j_mem, _Terrain(tau)))
        costs.append(1.0 / d_free + 0.5 * tau + 0.8 * j_mem + 0.3 * np.abs(rel) / np.pi)
    per_tick = []
    for k in range(n_ticks):
        t = k / HZ
        x, y, yaw = 0.3 * t, 0.1 * np.sin(t), 0.2 * np.cos(t)
        state = RobotState(t, Pose2(x + 0.01, y, yaw), 0.3, 0.05, 0.4 * np.sin(6 * t),
                           False, Pose2(x, y, yaw))
        sample = TactileSample(t, k, 0.1 * (k % 50), 0.01 * (k % 7), 0.4 * np.sin(6 * t))
        cmd = Command(0.3, 0.05)
        t0 = time.perf_counter_ns()
        rec.tactile((sample,))
        rec.state(state)
        rec.command(t, cmd)
        rec.reference_command(t, 0.3, 0.0)
        rec.rays(t, ray_sets[k % 8], costs[k % 8], k % 72)
        if k % 5 == 0:
            rec.contacts((Contact(t, x + 0.4, 0.6, 0.4, 0.6, 0.98, 12.0, 0.2, 0.9),))
        if rec.memory_due(t):
            rec.memory(t, GEOM, mem, occ)
        rec.tick(t, 250_000, 0.001 * k, 0.0012 * k)
        rec.route(t, x, 0, 0.01, False)
        per_tick.append(time.perf_counter_ns() - t0)
    return per_tick


def report(name: str, make: Callable[[], Recorder], seconds: float, opts: RecordOptions) -> None:
    rec_obj: Recorder = make()
    rec = RunRecorder(rec_obj, opts)
    t0 = time.perf_counter()
    per_tick = trial(rec, seconds)
    t_close = time.perf_counter()
    rec.close()
    wall = time.perf_counter() - t0
    close_ms = (time.perf_counter() - t_close) * 1e3
    if isinstance(rec_obj, McapRecorder):
        n = rec_obj.messages
        size = rec_obj.path.stat().st_size
        t1 = time.perf_counter()
        d = read_log(rec_obj.path)
        read_s = time.perf_counter() - t1
        extra = (f"  file {size / 1e6:6.2f} MB ({size / seconds / 1e3:5.1f} kB/s of trial)"
                 f"  read_log {sum(d.count(k) for k in d.topics) / read_s / 1e3:6.1f} k msg/s")
    else:
        d = rec_obj.data()
        n = sum(d.count(k) for k in d.topics)
        extra = ""
    us = sorted(v / 1e3 for v in per_tick)
    p99 = us[min(len(us) - 1, int(0.99 * len(us)))]
    print(f"{name:<28} {n:7d} msgs  {n / wall / 1e3:6.1f} k msg/s  per tick: median "
          f"{statistics.median(us):6.1f} µs, p99 {p99:7.1f} µs, mean "
          f"{statistics.fmean(us):6.1f} µs ({1e6 / HZ:.0f} µs budget at 83 Hz); "
          f"close {close_ms:5.1f} ms{extra}")


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    meta = RunMeta.create(DEFAULT, 0, course="figure8", policy="m3")
    print(f"{seconds:.0f} s trial at {HZ:.0f} Hz = {round(seconds * HZ)} ticks; "
          f"grid {GEOM.nx} × {GEOM.ny} at 1 Hz")
    with tempfile.TemporaryDirectory() as tmp:
        every = RecordOptions(rays_every_n=1, memory_period_s=1.0)
        dec = RecordOptions(rays_every_n=4, memory_period_s=1.0)
        report("mcap, rays every tick", lambda: McapRecorder(FsPath(tmp) / "a.mcap", meta),
               seconds, every)
        report("mcap, rays every 4th tick", lambda: McapRecorder(FsPath(tmp) / "b.mcap", meta),
               seconds, dec)
        report("mcap, no compression", lambda: McapRecorder(
            FsPath(tmp) / "c.mcap", meta, McapOptions(compression="none")), seconds, every)
        report("memory, rays every tick", lambda: MemoryRecorder(meta), seconds, every)


if __name__ == "__main__":
    main()
