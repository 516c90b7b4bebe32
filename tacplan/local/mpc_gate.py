"""The MPC speed gate: a forward-speed cap from predicted contact risk along the path.

Every tick the gate plans a speed profile over the next ``N`` steps of ``dt`` along the current
path and returns the first node's speed as a :class:`~tacplan.types.SpeedLimit` (DESIGN.md,
"MPC speed gate"; the short-horizon MPC asked for by Mazurick & Ferworn, *Traversal by Touch*,
Sensors 2025, Discussion / Future work). This is the only module that imports CasADi.

**Formulation** (REFERENCE.md, "CasADi MPC speed gate": the constant-matrix QP). The
independent variable is arc length ``s`` along the path, from the robot (``s = 0``) forward.
Nodes ``s_i = i·h``, ``i = 0 … N−1``, ``h = v_max·dt`` (so the horizon ``N·h`` is the distance
covered in ``N·dt`` at full speed, and node ``i`` is step ``k = i`` of the time-domain model
``s_{k+1} = s_k + v_k·dt`` at full speed). Decision variables, scaled to be O(1):

- ``β_i = v_i² / v_max²`` (N), the squared speed at node i (``b_i = v_i²`` of REFERENCE.md);
- ``σ_i ≥ 0`` (N), the risk slack of node i;
- ``σ_v ≥ 0``, the slack of the tie to the measured speed.

With ``c = v_max² / (2h)`` the acceleration of segment i is ``a_i = c·(β_{i+1} − β_i)``
(exact for constant acceleration over a segment: ``d(v²)/ds = 2a``). The QP::

    minimise   ½ Σ_i w_i (β_i − 1)²,  w_0 = N, w_i = 1 (i ≥ 1)      progress (see below)
             + Σ_i w_r (σ_i + ½ σ_i²)                            risk slack
             + w_t (σ_v + ½ σ_v²)                                 speed-tie slack
    s.t.  0 ≤ β_i ≤ min(1, τ_i),   τ_i = 2·a_dec·max(d_conf − s_i, 0) / v_max²   (tentacle, hard)
          β_i − σ_i ≤ ρ_i,         ρ_i = (1 − max_{s ∈ [s_i, s_i+h]} r(s))²       (risk, soft)
          −a_dec ≤ c (β_{i+1} − β_i) ≤ a_max                      i = 0 … N−2    (accel, hard)
          |c (β_{i+2} − 2β_{i+1} + β_i)| ≤ j_max·h / v_max         i = 0 … N−3    (jerk, hard)
          β_0 ≤ (min(v + a_max·dt, v_max) / v_max)²                              (speed tie, hard)
          β_0 + σ_v ≥ (max(v − a_dec·dt, 0) / v_max)²                            (speed tie, soft)
          σ ≥ 0

where ``v`` is the measured speed. The measured acceleration is validated but not tied to the
first segment: a soft tie ``|a_0 − a| ≤ j_max·h/v_max + σ_a`` was tried and made the cap
oscillate (0.30 / 0.26 m/s on alternate ticks at full speed): a cap re-planned every tick feeds
back into the measured acceleration, and the tie then lowers ``β_0`` to make room for it.

The risk bound is exact: ``v_i ≤ v_max(1 − r)`` for every ``r`` on segment i. The jerk bound is
conservative: consecutive nodes are at least ``h / v_max`` seconds apart, so ``|Δa| ≤
j_max·h/v_max`` implies ``|da/dt| ≤ j_max``. The tentacle bound is "never outrun the tentacle",
``v(s) ≤ sqrt(2·a_dec·max(d_conf − s, 0))``, at every node; at node 0 (where the command
applies, re-planned every tick) it is exact. Only the bounds depend on the tick's data; ``H``
and ``A`` are constant, so the solver is built once, for all ticks.

**Why this objective maximises progress.** Without the jerk rows, the feasible set (upper
bounds plus difference constraints ``β_{i+1} − β_i ∈ [lo, hi]``) is a lattice: the
componentwise maximum of two feasible profiles is feasible, so a greatest feasible profile β*
exists. β* minimises every term ``w_i (β_i − 1)²`` at once, for any positive weights (all ``β_i
≤ 1``), so it is the unique optimum of the QP — and it also maximises every monotone progress
measure at once (distance in a given time, ``Σ v_i``, or minus the travel time ``Σ h / v_i``).
With the jerk rows the lattice property can fail; the objective, a strictly convex and
decreasing penalty on the shortfall from full speed like the travel time ``Σ h/v_i`` it stands
in for, is then a surrogate that still has a unique optimum. A linear ``max Σ b_i`` would be an
LP with non-unique optima and no warm-start value. Where the surrogate goes wrong is a *dip*:
with the jerk rows binding, one node dropped to 0 lets the nodes after it ramp up earlier, and
a node at ``v = 0`` is a point the robot never passes (measured: the robot stopped for good at
the end of a risk stretch once the dip reached node 0). The node-0 weight ``w_0 = N`` (the
command; invisible in the lattice case) makes a dip at node 0 cost more than it can gain, so
the dip stays ahead of the robot and the robot drives through.

**Penalty ordering.** The objective's gradient is at most ``w_i`` per node, so a relaxation of
one risk row gains at most ``Σ w_i = 2N − 1`` (through the coupling rows); with ``w_r ≥ 2N``
(checked at construction) the risk slack is zero whenever a plan that respects the risk bound
exists (exact penalty). It is used only when the risk bound conflicts with the speed tie — risk
that appears inside the braking distance — and then the plan brakes at ``a_dec`` instead of
demanding an impossible deceleration. The speed tie's weight ``w_t > 2N·w_r`` puts physics
above risk; the tentacle bound is hard and wins over both (the command then drops faster than
``a_dec`` allows: the robot brakes as hard as it can). ``β ≡ 0`` with ``σ_v`` large is always
feasible, so the QP is feasible for every finite input.

**Solver.** CasADi's ``conic`` with a constant sparsity, wrapped in one ``casadi.Function`` of one
parameter vector and the warm start, called through :meth:`casadi.Function.buffer` on
preallocated numpy arrays (a ``DM`` call costs ≈ 20 µs, REFERENCE.md). DAQP (a dual active-set
solver) was the fastest correct solver measured here (``bench/bench_mpc_gate.py``); qpOASES
agrees with it to ≤ 1e-15 (slower p99, and it prints its banner); HiGHS agreed but its CasADi
interface reported ``success = False`` with status "Optimal" on some ticks, so it is not
offered; IPQP and PIQP at their default tolerances differ by ~1e-4 and are
slower; CasADi's ``qrqp`` gives wrong answers (REFERENCE.md) and is not offered.

Failure is a value: on a solver status other than success, an exception inside the solver, a
non-finite or infeasible solution, or non-finite inputs, :meth:`MpcSpeedGate.limit` returns a
zero speed limit and a :class:`GateFault`; it never raises.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from tacplan.errors import InputError
from tacplan.types import SpeedLimit

if TYPE_CHECKING:
    from tacplan.config import Config

log = logging.getLogger(__name__)

#: QP solvers the gate may use: CasADi conic plugins measured correct here, with the options
#: that keep them silent. (qpOASES still prints its licence banner once per solver instance at
#: construction in casadi 3.8.2 even with printLevel "none".)
SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {},
    "qpoases": {"printLevel": "none"},
}

#: Accepted constraint violation of a returned solution (scaled units: β ∈ [0, 1]). DAQP's
#: optimal answers were seen to violate the rows by 1.7–2.1e-6 (2 ticks in ~300 explore
#: trials; its feasibility tolerance, not a wrong active set), which at 1e-6 here failed the
#: gate closed for a tick and cold-started it. 1e-5 of β is at most v_max·√1e-5 ≈ 1 mm/s of
#: planned speed (from standstill; the command's node-0 bound is applied exactly anyway),
#: and still rejects the wrong answers this check is for (tests/local/test_mpc_gate.py: a
#: violation of 1e-3 fails closed).
_FEAS_TOL = 1e-5
_SLACK_TOL = 1e-6  # a risk slack above this is reported as used
_W0 = 1.0  # progress weight of node 0, per horizon step (node 0 weighs as much as the rest)


@dataclass(frozen=True, slots=True, eq=False)
class GateInputs:
    """What the speed gate sees at one tick.

    ``v_mps`` the measured forward speed, ``a_mps2`` the measured forward acceleration
    (validated and kept for the recorder; the QP does not use it, see the module docstring);
    ``d_confirmed_m`` the touch-confirmed free distance ahead along the path (m, from the
    robot); ``risk`` (M,) the contact risk ``r(s) ∈ [0, 1]`` sampled along the path at
    ``s = k·risk_ds_m``, ``k = 0 … M−1`` (``s = 0`` at the robot; values outside [0, 1] are
    clipped, linear interpolation between samples, the last sample held beyond the end —
    sample at least :attr:`MpcSpeedGate.horizon_m`); ``travelled_m`` the arc length travelled
    since the previous tick (shifts the warm start; 0 when unknown).
    """

    v_mps: float
    a_mps2: float
    d_confirmed_m: float
    risk: np.ndarray
    risk_ds_m: float
    travelled_m: float = 0.0


@dataclass(frozen=True, slots=True)
class GateFault:
    """Why a gate tick failed closed: ``kind`` (``"input"``, ``"status"``, ``"exception"``,
    ``"nan"``, ``"infeasible"``) and a human-readable ``detail``."""

    kind: str
    detail: str


@dataclass(frozen=True, slots=True, eq=False)
class GateResult:
    """One gate tick.

    ``limit`` the speed cap for this tick (``limit.v_max_mps``, m/s; 0 on a fault);
    ``profile_mps`` (N,) the planned speeds at the nodes ``s_m`` (N,) (m, along the path from
    the robot); ``risk_slack_max`` the largest risk slack used (in units of ``(v/v_max)²``);
    ``solve_s`` the solver's wall time; ``status`` ``"optimal"``, ``"fault"`` or ``"off"``;
    ``fault`` the fault record when ``status == "fault"``.
    """

    limit: SpeedLimit
    profile_mps: np.ndarray
    s_m: np.ndarray
    risk_slack_max: float
    solve_s: float
    status: str
    fault: GateFault | None = None

    @property
    def v_mps(self) -> float:
        """The commanded speed cap for this tick (m/s)."""
        return self.limit.v_max_mps


@runtime_checkable
class SpeedGate(Protocol):
    """A speed gate: one speed cap per tick, never raising on the tick."""

    name: str

    @property
    def horizon_m(self) -> float:
        """How far ahead along the path (m) the gate reads ``risk``."""
        ...

    def limit(self, inputs: GateInputs) -> GateResult:
        """The speed cap for this tick (a fault is a zero cap and a record, not an exception)."""
        ...


class NoSpeedGate:
    """The no-op gate (``--gate none``): always ``v_max``."""

    name = "none"

    def __init__(self, *, v_max_mps: float) -> None:
        if not (math.isfinite(v_max_mps) and v_max_mps > 0):
            raise InputError(f"v_max_mps = {v_max_mps!r}: must be finite and > 0")
        self._limit = SpeedLimit(float(v_max_mps), "gate:none", "no speed gate")
        self._empty = np.zeros(0)
        self._empty.setflags(write=False)

    @classmethod
    def from_config(cls, config: Config) -> NoSpeedGate:
        """The no-op gate at ``[robot].v_max_mps``."""
        return cls(v_max_mps=config.robot.v_max_mps)

    @property
    def horizon_m(self) -> float:
        """Zero: the no-op gate reads no risk."""
        return 0.0

    def limit(self, inputs: GateInputs) -> GateResult:
        """``v_max`` whatever the inputs."""
        return GateResult(self._limit, self._empty, self._empty, 0.0, 0.0, "off")


class MpcSpeedGate:
    """The arc-length QP speed gate (module docstring), solver built once in ``__init__``.

    Speeds in m/s, accelerations in m/s², jerk in m/s³, distances in m along the path.
    ``solver`` a key of :data:`SOLVER_OPTIONS`; ``solver_options`` extra CasADi conic options
    (merged over the defaults, e.g. ``{"daqp": {"iter_limit": 100}}``); ``clock`` a
    ``() -> seconds`` used to time the solve. Raises InputError for invalid parameters.
    Not thread-safe: one gate per tick loop (it keeps the warm start).
    """

    name = "mpc"

    def __init__(self, *, v_max_mps: float, accel_max_mps2: float, decel_mps2: float,
                 jerk_max_mps3: float, horizon_steps: int, dt_s: float,
                 risk_slack_weight: float, tie_slack_weight: float, solver: str = "daqp",
                 solver_options: dict[str, Any] | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        for key, val in (("v_max_mps", v_max_mps), ("accel_max_mps2", accel_max_mps2),
                         ("decel_mps2", decel_mps2), ("jerk_max_mps3", jerk_max_mps3),
                         ("dt_s", dt_s), ("risk_slack_weight", risk_slack_weight),
                         ("tie_slack_weight", tie_slack_weight)):
            if not (math.isfinite(val) and val > 0):
                raise InputError(f"mpc gate: {key} = {val!r}: must be finite and > 0")
        if int(horizon_steps) != horizon_steps or horizon_steps < 3:
            raise InputError(f"mpc gate: horizon_steps = {horizon_steps!r}: must be an int >= 3")
        if risk_slack_weight < 2 * horizon_steps:
            raise InputError(f"mpc gate: risk_slack_weight = {risk_slack_weight!r}: must be >= "
                             f"2·horizon_steps = {2 * horizon_steps} (exact risk penalty)")
        if solver not in SOLVER_OPTIONS:
            raise InputError(f"mpc gate: solver {solver!r}: must be one of "
                             f"{', '.join(SOLVER_OPTIONS)}")
        n_nodes = int(horizon_steps)
        self.v_max_mps = float(v_max_mps)
        self.accel_max_mps2 = float(accel_max_mps2)
        self.decel_mps2 = float(decel_mps2)
        self.jerk_max_mps3 = float(jerk_max_mps3)
        self.horizon_steps = n_nodes
        self.dt_s = float(dt_s)
        self.risk_slack_weight = float(risk_slack_weight)
        self.tie_slack_weight = float(tie_slack_weight)
        self.solver = solver
        self._clock = clock

        self.h_m = self.v_max_mps * self.dt_s
        self._c = self.v_max_mps ** 2 / (2.0 * self.h_m)  # a = c·Δβ (m/s²)
        self.s_m = np.arange(n_nodes) * self.h_m
        self.s_m.setflags(write=False)
        self._edges_m = np.arange(n_nodes + 1) * self.h_m

        t0 = time.perf_counter()
        self.H, self.g, self.A = self._matrices()
        self._build(solver_options)
        self.build_s = time.perf_counter() - t0
        self._in_fault = False
        log.debug("mpc gate: N=%d dt=%.3f s h=%.4f m solver=%s built in %.1f ms", n_nodes,
                  self.dt_s, self.h_m, solver, 1e3 * self.build_s)

    @classmethod
    def from_config(cls, config: Config, **overrides: Any) -> MpcSpeedGate:
        """The gate from ``[mpc]`` and ``[robot]`` (``overrides`` replace keyword arguments)."""
        m, r = config.mpc, config.robot
        kwargs: dict[str, Any] = dict(
            v_max_mps=r.v_max_mps, accel_max_mps2=r.accel_max_mps2, decel_mps2=m.decel_mps2,
            jerk_max_mps3=m.jerk_max_mps3, horizon_steps=m.horizon_steps, dt_s=m.dt_s,
            risk_slack_weight=m.risk_slack_weight, tie_slack_weight=m.tie_slack_weight,
            solver=m.solver)
        kwargs.update(overrides)
        return cls(**kwargs)

    @property
    def horizon_m(self) -> float:
        """Arc length covered by the nodes' segments, ``N·h`` (m)."""
        return float(self._edges_m[-1])

    # ---- construction -------------------------------------------------------------------

    def _matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The constant H, g, A of the scaled QP (module docstring); variable order
        ``[β (N), σ (N), σ_v]``, row order risk (N), accel (N−1), jerk (N−2), speed tie."""
        n = self.horizon_steps
        nx = 2 * n + 1
        ib, isg, iv = np.arange(n), n + np.arange(n), 2 * n
        hess = np.zeros(nx)
        grad = np.zeros(nx)
        hess[ib], grad[ib] = 1.0, -1.0
        hess[0], grad[0] = _W0 * n, -_W0 * n  # node 0 (the command) weighs more: see docstring
        hess[isg] = grad[isg] = self.risk_slack_weight
        hess[iv] = grad[iv] = self.tie_slack_weight
        rows = []
        for i in range(n):
            r = np.zeros(nx)
            r[ib[i]], r[isg[i]] = 1.0, -1.0
            rows.append(r)
        for i in range(n - 1):
            r = np.zeros(nx)
            r[ib[i + 1]], r[ib[i]] = 1.0, -1.0
            rows.append(r)
        for i in range(n - 2):
            r = np.zeros(nx)
            r[ib[i + 2]], r[ib[i + 1]], r[ib[i]] = 1.0, -2.0, 1.0
            rows.append(r)
        r = np.zeros(nx)
        r[ib[0]], r[iv] = 1.0, 1.0
        rows.append(r)
        return np.diag(hess), grad, np.array(rows)

    def _build(self, solver_options: dict[str, Any] | None) -> None:
        """Build the conic solver and the one-vector Function ``F(p, x0, lam_x0, lam_a0)``."""
        n = self.horizon_steps
        nx, na = self.A.shape[1], self.A.shape[0]
        self._nx, self._na = nx, na
        h_dm, a_dm = ca.sparsify(ca.DM(self.H)), ca.sparsify(ca.DM(self.A))
        opts: dict[str, Any] = {"error_on_fail": False}
        opts.update(SOLVER_OPTIONS[self.solver])
        opts.update(solver_options or {})
        qp = ca.conic("mpc_gate_qp", self.solver,
                      {"h": h_dm.sparsity(), "a": a_dm.sparsity()}, opts)
        inf = np.inf
        jerk = self.jerk_max_mps3 * self.h_m / self.v_max_mps / self._c  # in Δ²β units
        # The parameter vector p = [β upper bounds (N), risk caps ρ (N), β_0 lower tie];
        # everything else is constant.
        p = ca.MX.sym("p", 2 * n + 1)
        x0, lam_x0, lam_a0 = ca.MX.sym("x0", nx), ca.MX.sym("lam_x0", nx), ca.MX.sym("lam_a0", na)
        lbx = ca.DM.zeros(nx)
        ubx = ca.vertcat(p[0:n], ca.DM.inf(n + 1))
        acc_lo = -self.decel_mps2 / self._c
        acc_hi = self.accel_max_mps2 / self._c
        self._lba = np.concatenate([np.full(n, -inf), np.full(n - 1, acc_lo),
                                    np.full(n - 2, -jerk), [0.0]])
        self._uba = np.concatenate([np.zeros(n), np.full(n - 1, acc_hi), np.full(n - 2, jerk),
                                    [inf]])
        lba = ca.vertcat(ca.DM(self._lba[:3 * n - 3]), p[2 * n])
        uba = ca.vertcat(p[n:2 * n], ca.DM(self._uba[n:]))
        sol = qp(h=h_dm, g=ca.DM(self.g), a=a_dm, lbx=lbx, ubx=ubx, lba=lba, uba=uba,
                 x0=x0, lam_x0=lam_x0, lam_a0=lam_a0)
        self._qp = qp
        self._fn = ca.Function("mpc_gate", [p, x0, lam_x0, lam_a0],
                               [sol["x"], sol["lam_x"], sol["lam_a"]])
        # Preallocated buffers, bound once to the Function's buffer.
        self._p = np.zeros(2 * n + 1)
        self._x0 = np.zeros(nx)
        self._lx0 = np.zeros(nx)
        self._la0 = np.zeros(na)
        self._x = np.zeros(nx)
        self._lx = np.zeros(nx)
        self._la = np.zeros(na)
        self._buf, self._trigger = self._fn.buffer()
        for i, arr in enumerate((self._p, self._x0, self._lx0, self._la0)):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate((self._x, self._lx, self._la)):
            self._buf.set_res(i, memoryview(arr))
        self._lo = np.zeros(nx)
        self._hi = np.full(nx, inf)
        self._alo = self._lba.copy()
        self._ahi = self._uba.copy()
        self._have_warm = False

    # ---- per tick -----------------------------------------------------------------------

    def segment_risk(self, risk: np.ndarray, risk_ds_m: float) -> np.ndarray:
        """(N,) the maximum of the linearly interpolated ``risk`` over each segment
        ``[s_i, s_i + h]`` (samples at ``k·risk_ds_m``, clipped to [0, 1], last held)."""
        r = np.clip(np.asarray(risk, dtype=np.float64).reshape(-1), 0.0, 1.0)
        s_samples = np.arange(r.size) * risk_ds_m
        at_edges = np.interp(self._edges_m, s_samples, r)
        seg = np.maximum(at_edges[:-1], at_edges[1:])
        inside = s_samples < self._edges_m[-1]
        if np.any(inside):
            idx = np.minimum((s_samples[inside] / self.h_m).astype(np.intp),
                             self.horizon_steps - 1)
            np.maximum.at(seg, idx, r[inside])
        return seg

    def parameters(self, inputs: GateInputs) -> np.ndarray:
        """The parameter vector ``p`` for ``inputs`` (scaled units; see ``_build``)."""
        n = self.horizon_steps
        vmax2 = self.v_max_mps ** 2
        p = np.empty(2 * n + 1)
        tau = 2.0 * self.decel_mps2 * np.maximum(inputs.d_confirmed_m - self.s_m, 0.0) / vmax2
        v = max(float(inputs.v_mps), 0.0)
        p[:n] = np.minimum(tau, 1.0)
        p[0] = min(p[0], (min(v + self.accel_max_mps2 * self.dt_s, self.v_max_mps)) ** 2 / vmax2)
        p[n:2 * n] = (1.0 - self.segment_risk(inputs.risk, inputs.risk_ds_m)) ** 2
        p[2 * n] = min(max(v - self.decel_mps2 * self.dt_s, 0.0) ** 2 / vmax2, 1.0)
        return p

    def limit(self, inputs: GateInputs) -> GateResult:
        """Plan and return this tick's speed cap; never raises (module docstring)."""
        try:
            bad = _check_inputs(inputs)
            if bad is not None:
                return self._fault(GateFault("input", bad), 0.0)
            self._p[:] = self.parameters(inputs)
            self._warm_start(float(inputs.travelled_m))
            t0 = self._clock()
            self._trigger()
            solve_s = self._clock() - t0
            stats = self._buf.stats()
        except Exception as exc:  # the tick must not raise (fail closed)
            return self._fault(GateFault("exception", f"{type(exc).__name__}: {exc}"), 0.0)
        return self._finish(stats, solve_s)

    def _warm_start(self, travelled_m: float) -> None:
        """Previous solution shifted by the arc length travelled (primal interpolated, duals
        shifted by whole nodes); cold (zeros) after a fault or on the first tick."""
        if not self._have_warm:
            self._x0[:] = 0.0
            self._lx0[:] = 0.0
            self._la0[:] = 0.0
            return
        n = self.horizon_steps
        shift = max(travelled_m, 0.0)
        if shift == 0.0:
            self._x0[:] = self._x
            self._lx0[:] = self._lx
            self._la0[:] = self._la
            return
        q = self.s_m + shift
        self._x0[:n] = np.interp(q, self.s_m, self._x[:n])
        self._x0[n:2 * n] = np.interp(q, self.s_m, self._x[n:2 * n])
        self._x0[2 * n:] = self._x[2 * n:]
        k = min(round(shift / self.h_m), n)
        self._lx0[:] = self._lx
        self._la0[:] = self._la
        if k:
            for arr in (self._lx0, self._la0):
                seg = arr[:n].copy()
                arr[:n - k] = seg[k:]
                arr[n - k:n] = seg[-1]

    def _finish(self, stats: dict, solve_s: float) -> GateResult:
        n = self.horizon_steps
        if not stats.get("success", False):
            return self._fault(GateFault("status", f"{self.solver}: return_status "
                                                   f"{stats.get('return_status')!r}"), solve_s)
        x = self._x
        if not np.all(np.isfinite(x)):
            return self._fault(GateFault("nan", f"{self.solver}: non-finite solution"), solve_s)
        viol = self.violation(x, self._p)
        if viol > _FEAS_TOL:
            return self._fault(GateFault("infeasible", f"{self.solver}: solution violates a "
                                                       f"constraint by {viol:.3g}"), solve_s)
        beta = np.clip(x[:n], 0.0, 1.0)
        profile = self.v_max_mps * np.sqrt(beta)
        profile.setflags(write=False)
        # The hard bound at node 0 (tentacle, speed tie) is applied exactly, not up to tolerance.
        v0 = min(float(profile[0]), self.v_max_mps * math.sqrt(max(self._p[0], 0.0)))
        slack = float(np.max(x[n:2 * n]))
        self._have_warm = True
        if self._in_fault:
            log.info("mpc gate: solving again after a fault")
            self._in_fault = False
        reason = "risk slack used" if slack > _SLACK_TOL else ""
        return GateResult(SpeedLimit(v0, "gate:mpc", reason), profile, self.s_m, slack,
                          solve_s, "optimal")

    def violation(self, x: np.ndarray, p: np.ndarray) -> float:
        """Largest violation of the QP's bounds and rows by ``x`` under parameters ``p``
        (scaled units; 0 when feasible)."""
        n = self.horizon_steps
        self._hi[:n] = p[:n]
        self._alo[3 * n - 3] = p[2 * n]
        self._ahi[:n] = p[n:2 * n]
        ax = self.A @ x
        return float(max(np.max(self._lo - x), np.max(x - self._hi),
                         np.max(self._alo - ax), np.max(ax - self._ahi), 0.0))

    def objective(self, x: np.ndarray) -> float:
        """The QP objective at ``x`` (scaled units, without the constant ½N)."""
        return float(0.5 * x @ (self.H @ x) + self.g @ x)

    def _fault(self, fault: GateFault, solve_s: float) -> GateResult:
        self._have_warm = False
        if not self._in_fault:
            log.warning("mpc gate: fail closed (%s: %s)", fault.kind, fault.detail)
            self._in_fault = True
        zeros = np.zeros(self.horizon_steps)
        zeros.setflags(write=False)
        return GateResult(SpeedLimit(0.0, "gate:mpc", f"fault: {fault.kind}"), zeros,
                          self.s_m, 0.0, solve_s, "fault", fault)


def _check_inputs(inputs: GateInputs) -> str | None:
    """A description of what is wrong with ``inputs``, or None when usable."""
    scalars = (("v_mps", inputs.v_mps), ("a_mps2", inputs.a_mps2),
               ("d_confirmed_m", inputs.d_confirmed_m), ("risk_ds_m", inputs.risk_ds_m),
               ("travelled_m", inputs.travelled_m))
    for key, val in scalars:
        if not isinstance(val, int | float | np.floating | np.integer) or not math.isfinite(val):
            return f"{key} = {val!r}: must be a finite number"
    if not inputs.risk_ds_m > 0:
        return f"risk_ds_m = {inputs.risk_ds_m!r}: must be > 0"
    risk = np.asarray(inputs.risk, dtype=np.float64)
    if risk.size == 0:
        return "risk: no samples"
    if not np.all(np.isfinite(risk)):
        return "risk: non-finite samples"
    return None


#: Gates by the name users give (``--gate``): each class has ``from_config(config)``.
GATES: dict[str, type] = {
    "mpc": MpcSpeedGate,
    "none": NoSpeedGate,
}


def make_gate(name: str, config: Config) -> SpeedGate:
    """Construct the gate registered as ``name`` from ``config``; InputError for an unknown
    name."""
    try:
        cls = GATES[name]
    except KeyError:
        raise InputError(f"gate {name!r}: must be one of {', '.join(GATES)}") from None
    return cls.from_config(config)
