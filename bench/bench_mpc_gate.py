"""MPC speed gate speed, against Opti + IPOPT on the same problems in one run.

Problems: a robot drives a random risk world (0–1 risk bumps every metre or so, random
touch-confirmed distance) at 83 Hz, following the gate's own cap with its accel limits; the
ticks' :class:`GateInputs` are recorded, then replayed in order (so warm starts are the real
tick-to-tick ones) through

1. the gate (``MpcSpeedGate.limit``: the solve alone, and the whole call with risk sampling),
2. the same arc-length problem written in ``casadi.Opti`` (physical units, IPOPT, warm-started
   from its previous solution),

reporting p50/p99, the ratio, agreement (max |Δb| over the profile, max |Δv_0|) and build
times for every (N, dt) that ``tune-mpc`` sweeps. Targets: gate p99 ≤ 0.3 ms at N = 20, gate
≥ 30× faster than Opti. Wall-clock figures on a shared 2-core machine include preemption;
the thread-CPU p99 of the whole ``limit()`` call (``cpu99``) is printed next to them.

Run: ``.venv/bin/python bench/bench_mpc_gate.py`` (< 2 minutes).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from tacplan.config import DEFAULT
from tacplan.local.mpc_gate import GateInputs, MpcSpeedGate

TICKS = 400
TICK_S = 1.0 / DEFAULT.robot.tick_hz
DS_M = 0.01


def record_ticks(n: int, dt: float, seed: int) -> list[GateInputs]:
    """Closed-loop ticks of a robot driving a random risk world with the gate."""
    rng = np.random.default_rng(seed)
    g = MpcSpeedGate.from_config(DEFAULT, horizon_steps=n, dt_s=dt)
    world = np.zeros(int(40.0 / DS_M))
    x_grid = np.arange(world.size) * DS_M
    for centre in np.arange(0.3, 40.0, 0.6):
        c = centre + rng.uniform(-0.2, 0.2)
        w = rng.uniform(0.02, 0.3)
        world = np.maximum(world, rng.uniform(0.0, 1.0) *
                           np.clip(1 - np.abs(x_grid - c) / w, 0, None) ** 0.5)
    x, v, a = 0.0, 0.0, 0.0
    next_obstacle = rng.uniform(0.2, 2.0)
    out = []
    for _ in range(TICKS):
        if x > next_obstacle - 0.02:
            next_obstacle = x + rng.uniform(0.1, 2.0)
        k = int(x / DS_M)
        risk = world[k:k + int(g.horizon_m / DS_M) + 3].copy()
        d_conf = max(next_obstacle - x, 0.0) * float(rng.uniform(0.9, 1.0))
        inp = GateInputs(v, a, d_conf, risk, DS_M, travelled_m=v * TICK_S)
        out.append(inp)
        res = g.limit(inp)
        v_new = float(np.clip(res.v_mps, v - DEFAULT.mpc.decel_mps2 * TICK_S,
                              v + DEFAULT.robot.accel_max_mps2 * TICK_S))
        a, v = (v_new - v) / TICK_S, v_new
        x += v * TICK_S
    return out


class OptiGate:
    """The gate's problem in ``casadi.Opti`` with IPOPT (physical units), built once with
    parameters, warm-started from the previous solution."""

    def __init__(self, g: MpcSpeedGate) -> None:
        self.g = g
        n, h, vmax = g.horizon_steps, g.h_m, g.v_max_mps
        bmax = vmax ** 2
        opti = ca.Opti()
        self.y = opti.variable(2 * n + 1)
        b = bmax * self.y[:n]
        sr = bmax * self.y[n:2 * n]
        sv = bmax * self.y[2 * n]
        self.cap_b = opti.parameter(n)      # min(v_max², tentacle), m²/s²
        self.cap_r = opti.parameter(n)      # risk cap, m²/s²
        self.b0_hi = opti.parameter()
        self.b0_lo = opti.parameter()
        acc = (b[1:] - b[:-1]) / (2 * h)
        dj = g.jerk_max_mps3 * h / vmax
        wr, wt = g.risk_slack_weight, g.tie_slack_weight
        cost = (0.5 * n * (b[0] / bmax - 1) ** 2 + 0.5 * ca.sumsqr(b[1:] / bmax - 1)
                + wr * (ca.sum1(sr) / bmax + 0.5 * ca.sumsqr(sr / bmax))
                + wt * (sv / bmax + 0.5 * (sv / bmax) ** 2))
        opti.minimize(cost)
        opti.subject_to(opti.bounded(0, b, self.cap_b))
        opti.subject_to(b <= self.cap_r + sr)
        opti.subject_to(sr >= 0)
        opti.subject_to(opti.bounded(-g.decel_mps2, acc, g.accel_max_mps2))
        opti.subject_to(opti.bounded(-dj, acc[1:] - acc[:-1], dj))
        opti.subject_to(b[0] <= self.b0_hi)
        opti.subject_to(b[0] + sv >= self.b0_lo)
        opti.subject_to(sv >= 0)
        opti.solver("ipopt", {"print_time": False},
                    {"print_level": 0, "sb": "yes", "tol": 1e-10, "bound_relax_factor": 1e-12,
                     "max_iter": 3000})
        self.opti = opti
        self.bmax = bmax
        self._y0 = np.zeros(2 * n + 1)

    def solve(self, inp: GateInputs) -> tuple[np.ndarray, float]:
        """(b (N,) m²/s², wall seconds of opti.solve)."""
        g, n = self.g, self.g.horizon_steps
        p = g.parameters(inp)  # the same bounds, scaled: p = [cap_b, ρ, β0_lo] / v_max²
        self.opti.set_value(self.cap_b, self.bmax * p[:n])
        self.opti.set_value(self.cap_r, self.bmax * p[n:2 * n])
        self.opti.set_value(self.b0_hi, self.bmax * p[0])
        self.opti.set_value(self.b0_lo, self.bmax * p[2 * n])
        self.opti.set_initial(self.y, self._y0)
        t0 = time.perf_counter()
        try:
            sol = self.opti.solve()
            y = np.asarray(sol.value(self.y)).reshape(-1)
        except RuntimeError:
            y = np.asarray(self.opti.debug.value(self.y)).reshape(-1)
        dt = time.perf_counter() - t0
        self._y0 = y
        return self.bmax * y[:n], dt


def pct(a, q) -> float:
    return float(np.percentile(np.asarray(a) * 1e3, q))


def main() -> None:
    print("MPC speed gate vs Opti + IPOPT on the same recorded ticks "
          f"({TICKS} per N, dt = 0.1 s, solver {DEFAULT.mpc.solver})")
    hdr = (f"{'N':>3} | {'gate solve p50/p99 ms':>22} | {'cpu99':>7} | "
           f"{'limit() p50/p99 ms':>19} | {'Opti p50/p99 ms':>16} | {'p50 x':>6} | "
           f"{'p99 x':>6} | {'max|db|':>8} | {'max|dv0|':>8}")
    print(hdr)
    print("-" * len(hdr))
    for n in (10, 20, 40):
        ticks = record_ticks(n, 0.1, seed=n)
        g = MpcSpeedGate.from_config(DEFAULT, horizon_steps=n, dt_s=0.1)
        solve, call, cpu, profiles = [], [], [], []
        for inp in ticks:
            c0 = time.thread_time()
            t0 = time.perf_counter()
            res = g.limit(inp)
            call.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
            solve.append(res.solve_s)
            profiles.append(res.profile_mps ** 2)
        ref = OptiGate(g)
        opti_t, db, dv0 = [], 0.0, 0.0
        for inp, b in zip(ticks, profiles, strict=True):
            b_ref, t = ref.solve(inp)
            opti_t.append(t)
            db = max(db, float(np.max(np.abs(b - b_ref))))
            dv0 = max(dv0, abs(float(np.sqrt(max(b[0], 0))) - float(np.sqrt(max(b_ref[0], 0)))))
        print(f"{n:>3} | {pct(solve, 50):9.3f} / {pct(solve, 99):9.3f} | {pct(cpu, 99):7.3f} | "
              f"{pct(call, 50):8.3f} / {pct(call, 99):8.3f} | "
              f"{pct(opti_t, 50):7.2f} / {pct(opti_t, 99):6.2f} | "
              f"{pct(opti_t, 50) / pct(solve, 50):6.0f} | "
              f"{pct(opti_t, 99) / pct(solve, 99):6.0f} | "
              f"{db:8.1e} | {dv0:8.1e}")
    print("targets: gate solve p99 <= 0.3 ms at N = 20; Opti / gate >= 30 x")

    print("\nsolvers at N = 20 on the same ticks (solve p50 / p99 ms, max |db| vs daqp)")
    ticks = record_ticks(20, 0.1, seed=20)
    base = None
    for solver in ("daqp", "qpoases"):
        g = MpcSpeedGate.from_config(DEFAULT, horizon_steps=20, dt_s=0.1, solver=solver)
        ts, bs = [], []
        for inp in ticks:
            res = g.limit(inp)
            ts.append(res.solve_s)
            bs.append(res.profile_mps ** 2)
        bs = np.array(bs)
        base = bs if base is None else base
        print(f"   {solver:8s} {pct(ts, 50):7.3f} / {pct(ts, 99):7.3f}   "
              f"{float(np.max(np.abs(bs - base))):.1e}")

    print("\nbuild time (ms) per (N, dt)")
    print("   N \\ dt " + "".join(f"{dt:>8}" for dt in (0.05, 0.1, 0.2)))
    for n in (5, 10, 20, 40):
        row = []
        for dt in (0.05, 0.1, 0.2):
            row.append(1e3 * MpcSpeedGate.from_config(DEFAULT, horizon_steps=n,
                                                      dt_s=dt).build_s)
        print(f"   {n:>6} " + "".join(f"{t:8.1f}" for t in row))


if __name__ == "__main__":
    main()
