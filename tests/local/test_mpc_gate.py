"""The MPC speed gate: optimum against an independent reference, constraints, behaviour over
consecutive ticks, the tentacle bound, and fail-closed faults.

The reference solves the same arc-length problem written again here from its definition in
physical units (b = v² in m²/s², accelerations in m/s²) with ``casadi.Opti`` + IPOPT — a
different modelling layer and an interior-point NLP solver, against the gate's scaled
constant-matrix QP and active-set solver. IPOPT's accuracy limits the tolerance (≈1e-5 m²/s²
in b, 1e-4 in the objective): the tie weight makes the problem stiff for an interior-point
method. (scipy's SLSQP was tried as the reference and stalled at feasible non-optimal points.)
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.local.mpc_gate import (
    GATES,
    GateInputs,
    MpcSpeedGate,
    NoSpeedGate,
    SpeedGate,
    make_gate,
)

V_MAX = DEFAULT.robot.v_max_mps
A_MAX = DEFAULT.robot.accel_max_mps2
A_DEC = DEFAULT.mpc.decel_mps2
J_MAX = DEFAULT.mpc.jerk_max_mps3

_GATES: dict[tuple[int, float, str], MpcSpeedGate] = {}


def gate(n: int = 20, dt: float = 0.1, solver: str = "daqp") -> MpcSpeedGate:
    key = (n, dt, solver)
    if key not in _GATES:
        _GATES[key] = MpcSpeedGate.from_config(DEFAULT, horizon_steps=n, dt_s=dt,
                                               solver=solver)
    return _GATES[key]


def segment_risk_dense(g: MpcSpeedGate, risk: np.ndarray, ds: float) -> np.ndarray:
    """Max risk per segment by brute force: interpolate on a fine grid plus every sample."""
    r = np.clip(risk, 0.0, 1.0)
    s_samples = np.arange(r.size) * ds
    out = np.empty(g.horizon_steps)
    for i in range(g.horizon_steps):
        a, b = i * g.h_m, (i + 1) * g.h_m
        pts = np.concatenate([np.linspace(a, b, 201), s_samples[(s_samples >= a) &
                                                                 (s_samples <= b)]])
        out[i] = np.max(np.interp(pts, s_samples, r))
    return out


def reference(g: MpcSpeedGate, inp: GateInputs) -> tuple[np.ndarray, float]:
    """(b (N,) in m²/s², objective) of the gate's problem solved by Opti + IPOPT."""
    n, h, vmax = g.horizon_steps, g.h_m, g.v_max_mps
    bmax = vmax ** 2
    s = np.arange(n) * h
    cap_risk = (vmax * (1.0 - segment_risk_dense(g, inp.risk, inp.risk_ds_m))) ** 2
    cap_tent = 2.0 * g.decel_mps2 * np.maximum(inp.d_confirmed_m - s, 0.0)
    v = max(inp.v_mps, 0.0)
    b0_hi = min(v + g.accel_max_mps2 * g.dt_s, vmax) ** 2
    b0_lo = min(max(v - g.decel_mps2 * g.dt_s, 0.0), vmax) ** 2
    dj = g.jerk_max_mps3 * h / vmax  # m/s² per node
    wr, wt = g.risk_slack_weight, g.tie_slack_weight

    opti = ca.Opti()
    # Opti variables are O(1) (IPOPT needs the scaling); every expression below is physical.
    b = bmax * opti.variable(n)
    sr = bmax * opti.variable(n)     # risk slack, m²/s²
    sv = bmax * opti.variable()      # speed-tie slack, m²/s²
    acc = (b[1:] - b[:-1]) / (2 * h)
    cost = (0.5 * n * (b[0] / bmax - 1) ** 2 + 0.5 * ca.sumsqr(b[1:] / bmax - 1)
            + wr * (ca.sum1(sr) / bmax + 0.5 * ca.sumsqr(sr / bmax))
            + wt * (sv / bmax + 0.5 * (sv / bmax) ** 2))
    opti.minimize(cost)
    opti.subject_to(b >= 0)
    opti.subject_to(b <= np.minimum(bmax, cap_tent))
    opti.subject_to(b <= cap_risk + sr)
    opti.subject_to(sr >= 0)
    opti.subject_to(opti.bounded(-g.decel_mps2, acc, g.accel_max_mps2))
    opti.subject_to(opti.bounded(-dj, acc[1:] - acc[:-1], dj))
    opti.subject_to(b[0] <= b0_hi)
    opti.subject_to(b[0] + sv >= b0_lo)
    opti.subject_to(sv >= 0)
    # A tiny bound relaxation: d_confirmed = 0 leaves the tentacle bound no interior, and the
    # default 1e-8 times the tie weight would move the objective by ~1e-2.
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "tol": 1e-12, "bound_relax_factor": 1e-12,
                 "acceptable_iter": 0, "max_iter": 3000})
    sol = opti.solve()
    return np.asarray(sol.value(b)).reshape(-1), float(sol.value(cost))


def random_inputs(rng: np.random.Generator, g: MpcSpeedGate) -> GateInputs:
    """Risk with 0–3 bumps (plateaus and ramps) over 1.3 horizons, random state and d_conf."""
    ds = float(rng.choice([0.005, 0.01, 0.025, 0.04]))
    m = max(2, int(1.3 * g.horizon_m / ds) + 2)
    s = np.arange(m) * ds
    risk = np.zeros(m)
    for _ in range(int(rng.integers(0, 4))):
        centre, width = rng.uniform(0, g.horizon_m), rng.uniform(0.01, 0.4 * g.horizon_m)
        peak = rng.uniform(0.1, 1.0)
        shape = np.clip(1.0 - np.abs(s - centre) / width, 0.0, None)
        if rng.random() < 0.5:
            shape = (shape > 0).astype(float)
        risk = np.maximum(risk, peak * shape)
    d_conf = float(rng.choice([rng.uniform(0.0, 0.05), rng.uniform(0.0, 2 * g.horizon_m), 5.0]))
    return GateInputs(v_mps=float(rng.uniform(0, V_MAX)), a_mps2=float(rng.uniform(-0.5, 0.5)),
                      d_confirmed_m=d_conf, risk=risk, risk_ds_m=ds,
                      travelled_m=float(rng.uniform(0, 0.01)))


def check_constraints(g: MpcSpeedGate, inp: GateInputs, prof: np.ndarray,
                      tol: float = 1e-6) -> None:
    """Every hard constraint in physical units; the risk bound up to the reported slack."""
    b = prof ** 2
    h, vmax = g.h_m, g.v_max_mps
    s = np.arange(g.horizon_steps) * h
    assert np.all(prof >= 0) and np.all(prof <= vmax + tol)
    assert np.all(b <= 2 * g.decel_mps2 * np.maximum(inp.d_confirmed_m - s, 0) + tol)
    acc = np.diff(b) / (2 * h)
    assert np.all(acc <= g.accel_max_mps2 + 1e-5) and np.all(acc >= -g.decel_mps2 - 1e-5)
    assert np.all(np.abs(np.diff(acc)) <= g.jerk_max_mps3 * h / vmax + 1e-5)
    v = max(inp.v_mps, 0.0)
    assert prof[0] <= min(v + g.accel_max_mps2 * g.dt_s, vmax) + tol


@pytest.mark.parametrize("seed", range(4))
def test_optimum_matches_opti_ipopt_reference(seed):
    rng = np.random.default_rng(1000 + seed)
    cases = 0
    for n, dt in [(5, 0.2), (10, 0.1), (20, 0.1), (20, 0.05), (40, 0.05)]:
        g = gate(n, dt)
        for _ in range(3):
            inp = random_inputs(rng, g)
            res = g.limit(inp)
            assert res.status == "optimal", res.fault
            b_ref, f_ref = reference(g, inp)
            b = res.profile_mps ** 2
            assert np.max(np.abs(b - b_ref)) <= 1e-5, (n, dt, b - b_ref)
            f_gate = g.objective(g._x) + 0.5 * (2 * n - 1)  # + the constant ½Σw_i
            assert f_gate == pytest.approx(f_ref, abs=1e-4)
            assert f_gate <= f_ref + 1e-5  # never worse beyond IPOPT's bound relaxation
            check_constraints(g, inp, res.profile_mps)
            cases += 1
    assert cases == 15  # 4 seeds × 15 = 60 random cases


@pytest.mark.parametrize("solver", ["qpoases"])
def test_other_solvers_agree_with_daqp(solver):
    rng = np.random.default_rng(7)
    g_ref, g = gate(20, 0.1), gate(20, 0.1, solver)
    for _ in range(20):
        inp = random_inputs(rng, g)
        a, b = g_ref.limit(inp), g.limit(inp)
        assert a.status == b.status == "optimal"
        assert np.max(np.abs(a.profile_mps ** 2 - b.profile_mps ** 2)) < 1e-6


def test_segment_risk_is_the_max_over_each_segment():
    rng = np.random.default_rng(3)
    g = gate(10, 0.1)
    for _ in range(30):
        ds = float(rng.uniform(0.003, 0.05))
        risk = rng.uniform(-0.2, 1.2, int(rng.integers(1, 80)))
        np.testing.assert_allclose(g.segment_risk(risk, ds), segment_risk_dense(g, risk, ds),
                                   atol=1e-12)


def test_free_path_runs_at_full_speed_and_ramps_from_rest():
    g = gate(20, 0.1)
    far = GateInputs(V_MAX, 0.0, 10.0, np.zeros(10), 0.1)
    res = g.limit(far)
    assert res.v_mps == pytest.approx(V_MAX)
    np.testing.assert_allclose(res.profile_mps, V_MAX, atol=1e-9)
    res = g.limit(GateInputs(0.0, 0.0, 10.0, np.zeros(10), 0.1))
    assert res.v_mps == pytest.approx(A_MAX * g.dt_s)  # one step of a_max from rest


def test_risk_bound_holds_without_slack_when_braking_allows_it():
    g = gate(20, 0.1)
    risk = np.zeros(100)
    risk[40:60] = 0.7  # 0.40–0.59 m: cap 0.09 m/s
    res = g.limit(GateInputs(0.05, 0.0, 10.0, risk, 0.01))
    assert res.risk_slack_max < 1e-7
    caps = V_MAX * (1 - g.segment_risk(risk, 0.01))
    assert np.all(res.profile_mps <= caps + 1e-7)


def test_speed_falls_before_a_high_risk_stretch_and_recovers_after():
    """Consecutive ticks at 83 Hz, the robot following the cap with its own accel limits."""
    g = MpcSpeedGate.from_config(DEFAULT)
    tick = 1.0 / DEFAULT.robot.tick_hz
    ds = 0.01
    x_grid = np.arange(0, 4.0, ds)
    r_world = np.where((x_grid >= 1.0) & (x_grid < 1.4), 0.8, 0.0)  # cap 0.06 m/s
    x, v, a = 0.0, 0.0, 0.0
    log = []
    for _ in range(int(20.0 / tick)):
        k = int(x / ds)  # the window starts at or just behind the robot (conservative)
        risk = r_world[k:k + int(g.horizon_m / ds) + 3]
        res = g.limit(GateInputs(v, a, 10.0, risk, ds, travelled_m=v * tick))
        assert res.status == "optimal", res.fault
        v_new = float(np.clip(res.v_mps, v - A_DEC * tick, v + A_MAX * tick))
        a, v = (v_new - v) / tick, v_new
        log.append((x, res.v_mps, v))
        x += v * tick
        if x > 2.0:
            break
    xs, caps, vs = map(np.array, zip(*log, strict=True))
    assert np.max(caps[(xs > 0.3) & (xs < 0.5)]) == pytest.approx(V_MAX, abs=1e-6)
    before = (xs > 0.5) & (xs < 1.0)
    assert np.min(caps[before]) < 0.5 * V_MAX          # slows down before the stretch
    inside = (xs >= 1.0) & (xs < 1.4 - ds)  # the last sample ramps to 0 over one ds
    assert inside.any() and np.all(vs[inside] <= 0.2 * V_MAX + 1e-6)
    after = xs > 1.4 + 0.4
    assert after.any() and np.min(caps[after]) > 0.99 * V_MAX  # and recovers after it


@pytest.mark.parametrize("d_conf", [0.0, 1e-4, 1e-3, 0.01, 0.05])
def test_tentacle_bound_holds(d_conf):
    g = gate(20, 0.1)
    res = g.limit(GateInputs(V_MAX, 0.0, d_conf, np.zeros(5), 0.1))
    assert res.status == "optimal"
    bound = math.sqrt(2 * A_DEC * d_conf)
    assert res.v_mps <= bound + 1e-12
    assert np.all(res.profile_mps ** 2 <= 2 * A_DEC * np.maximum(d_conf - g.s_m, 0) + 1e-7)
    if d_conf == 0.0:
        assert res.v_mps == 0.0


def test_sudden_risk_inside_braking_distance_uses_slack_and_brakes():
    g = gate(20, 0.1)
    risk = np.ones(50)
    res = g.limit(GateInputs(V_MAX, 0.0, 10.0, risk, 0.01))
    assert res.status == "optimal"
    assert res.risk_slack_max > 0
    # the plan keeps braking physics: one step of a_dec below the current speed
    assert res.v_mps == pytest.approx(V_MAX - A_DEC * g.dt_s, abs=1e-6)
    assert res.limit.reason == "risk slack used"


@pytest.mark.parametrize("field,value", [("v_mps", math.nan), ("a_mps2", math.inf),
                                         ("d_confirmed_m", math.nan), ("risk_ds_m", 0.0),
                                         ("travelled_m", math.nan), ("risk", "nan"),
                                         ("risk", "empty")])
def test_bad_inputs_give_zero_and_a_fault(field, value):
    g = gate(10, 0.1)
    kw = dict(v_mps=0.2, a_mps2=0.0, d_confirmed_m=1.0, risk=np.zeros(10), risk_ds_m=0.05)
    if value == "nan":
        kw["risk"] = np.array([0.0, math.nan, 0.1])
    elif value == "empty":
        kw["risk"] = np.zeros(0)
    else:
        kw[field] = value
    res = g.limit(GateInputs(**kw))
    assert res.status == "fault" and res.v_mps == 0.0
    assert res.fault is not None and res.fault.kind == "input"
    assert np.all(res.profile_mps == 0)
    # and the next good tick solves again
    assert g.limit(GateInputs(0.2, 0.0, 1.0, np.zeros(10), 0.05)).status == "optimal"


def test_solver_status_failure_fails_closed():
    g = MpcSpeedGate.from_config(DEFAULT, horizon_steps=10,
                                 solver_options={"daqp": {"iter_limit": 1}})
    risk = np.zeros(20)
    risk[5:9] = 0.9
    res = g.limit(GateInputs(0.2, 0.0, 1.0, risk, 0.02))
    assert res.status == "fault" and res.v_mps == 0.0 and res.fault.kind == "status"


def test_solver_exception_and_nan_solution_fail_closed(monkeypatch):
    g = MpcSpeedGate.from_config(DEFAULT, horizon_steps=10)
    inp = GateInputs(0.2, 0.0, 1.0, np.zeros(20), 0.02)

    def boom():
        raise RuntimeError("injected")

    monkeypatch.setattr(g, "_trigger", boom)
    res = g.limit(inp)
    assert res.status == "fault" and res.v_mps == 0.0 and res.fault.kind == "exception"

    def nan_solution():
        g._x[:] = math.nan

    monkeypatch.setattr(g, "_trigger", nan_solution)
    monkeypatch.setattr(g._buf, "stats", lambda: {"success": True})
    res = g.limit(inp)
    assert res.status == "fault" and res.v_mps == 0.0 and res.fault.kind == "nan"

    def wrong_solution():
        g._x[:] = 0.0
        g._x[:10] = 1.0  # full speed with d_confirmed = 0: violates the tentacle bound

    monkeypatch.setattr(g, "_trigger", wrong_solution)
    res = g.limit(GateInputs(0.2, 0.0, 0.0, np.zeros(20), 0.02))
    assert res.status == "fault" and res.fault.kind == "infeasible" and res.v_mps == 0.0


@pytest.mark.parametrize("eps,ok", [(2.1e-6, True), (1e-3, False)])
def test_a_solution_within_the_solver_tolerance_is_accepted(monkeypatch, eps, ok):
    """The tentacle bound at node 0 is active with nothing confirmed ahead (β₀ ≤ 0): a
    solution above it by 2.1e-6 — as DAQP returned on 2 ticks of ~300 explore trials — is
    accepted (the command still obeys the bound exactly); by 1e-3 it fails closed."""
    g = gate(20, 0.1)
    real = g._trigger

    def perturbed():
        real()
        g._x[0] += eps

    monkeypatch.setattr(g, "_trigger", perturbed)
    inp = GateInputs(0.2, 0.0, 0.0, np.zeros(20), 0.02)
    res = g.limit(inp)
    assert g.violation(g._x, g._p) == pytest.approx(eps, rel=1e-3)
    if ok:
        assert res.status == "optimal" and res.v_mps == 0.0
    else:
        assert res.status == "fault" and res.fault.kind == "infeasible" and res.v_mps == 0.0


def test_warm_start_does_not_change_the_optimum():
    rng = np.random.default_rng(11)
    warm = gate(20, 0.1)
    for _ in range(15):
        inp = random_inputs(rng, warm)
        cold = MpcSpeedGate.from_config(DEFAULT, horizon_steps=20, dt_s=0.1)
        a, b = warm.limit(inp), cold.limit(inp)
        np.testing.assert_allclose(a.profile_mps ** 2, b.profile_mps ** 2, atol=1e-7)


def test_protocol_registry_and_no_gate():
    for name in GATES:
        g = make_gate(name, DEFAULT)
        assert isinstance(g, SpeedGate) and g.name == name
    with pytest.raises(InputError):
        make_gate("nope", DEFAULT)
    none = make_gate("none", DEFAULT)
    assert isinstance(none, NoSpeedGate)
    res = none.limit(GateInputs(math.nan, 0.0, 0.0, np.ones(3), 0.1))
    assert res.v_mps == V_MAX and res.status == "off" and res.fault is None


def test_invalid_construction_raises():
    with pytest.raises(InputError):
        MpcSpeedGate.from_config(DEFAULT, horizon_steps=2)
    with pytest.raises(InputError):
        MpcSpeedGate.from_config(DEFAULT, dt_s=0.0)
    with pytest.raises(InputError):
        MpcSpeedGate.from_config(DEFAULT, solver="qrqp")


@pytest.mark.parametrize("n", [5, 10, 20, 40])
def test_build_is_cheap_for_every_horizon(n):
    g = MpcSpeedGate.from_config(DEFAULT, horizon_steps=n, dt_s=0.2)
    assert g.build_s < 2.0
    assert g.horizon_m == pytest.approx(n * V_MAX * 0.2)
