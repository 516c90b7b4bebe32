"""The layered tick (tacplan/stack.py and tacplan/global_layer.py): fail closed, clamp,
most conservative limit, the body-contact reflex, the off-tick plan worker (deterministic
delay, previous path kept), switch hysteresis, replan triggers, algorithm names, and short
closed-loop trials."""

from __future__ import annotations

import functools
import itertools
import logging
import math
import time

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.experiments.trial import TrialSpecIn, run_trial
from tacplan.global_layer import GlobalLayer, PlanWorker
from tacplan.local.mpc_gate import GateResult
from tacplan.local.protocol import Decision
from tacplan.maps.polyline import Polyline
from tacplan.maps.world import WorldModel
from tacplan.sim.course import load_course
from tacplan.sim.robot import SimParams, SimRobot
from tacplan.sim.route import PurePursuit
from tacplan.stack import ALGORITHMS, Stack, algorithm, clamp_command
from tacplan.types import Command, Path, PlanResult, PlanStatus, Pose2, RobotState, SpeedLimit

COURSE = load_course("figure8")
DT = 1.0 / DEFAULT.robot.tick_hz
V_MAX, W_MAX = DEFAULT.robot.v_max_mps, DEFAULT.robot.omega_max_radps


def make_world(config=DEFAULT) -> WorldModel:
    margin = config.rays.horizon_m + 0.5
    return WorldModel(config, COURSE.grid_geometry(config.grid.resolution_m, margin))


def make_stack(name: str = "layered-dstar", config=DEFAULT, gate: str | None = None,
               worker_mode: str = "deferred") -> Stack:
    world = make_world(config)
    route = COURSE.route
    s = COURSE.start
    return Stack.build(config, world, algorithm(name, gate), route.centre_line, route.closed,
                       (s.x_m, s.y_m), worker_mode=worker_mode)


def state_at(t_s: float, pose: Pose2 | None = None, body_contact: bool = False,
             v_mps: float = 0.0) -> RobotState:
    pose = COURSE.start if pose is None else pose
    return RobotState(t_s, pose, v_mps, 0.0, 0.0, body_contact=body_contact)


def step(stack: Stack, k: int, **kw):
    """Tick ``k`` (t = k·dt) at the start pose with no samples, then the off-tick work."""
    st = state_at(k * DT, **kw)
    res = stack.tick(st, [])
    stack.plan_between_ticks(st)
    return res


def fixed_decision(stack: Stack, v: float, w: float):
    """A ``decide`` replacement: the real decision with its command replaced."""
    real = stack.policy.decide

    def decide(inp):
        d = real(inp)
        return Decision(Command(v, w, d.command.tentacle), d.heading_rad, d.rel_heading_rad,
                        d.index, d.headings_rad, d.costs, d.d_ahead_m, False, d.policy)

    return decide


def fixed_gate(cap: float):
    def limit(inputs):
        z = np.zeros(0)
        return GateResult(SpeedLimit(cap, "gate:test", "fixed"), z, z, 0.0, 0.0, "optimal")

    return limit


def raise_once(real, exc: Exception):
    calls = {"n": 0}

    def f(*a, **kw):
        calls["n"] += 1
        if calls["n"] == 1:
            raise exc
        return real(*a, **kw)

    return f


def scripted(n_ticks: int, seed: int = 0) -> list[tuple[RobotState, list]]:
    """States and samples of the simulator driven open loop by the reference follower: the
    same inputs whatever the stack commands."""
    robot = SimRobot(COURSE, SimParams.from_dict(None), np.random.default_rng(seed), DEFAULT,
                     lighting="dark")
    pp = PurePursuit(COURSE, robot.state().true_pose, v_mps=0.2, omega_max_radps=W_MAX)
    out = []
    for _ in range(n_ticks):
        samples = robot.read_samples()
        st = robot.state()
        out.append((st, samples))
        robot.send(pp.command(st.true_pose))
    robot.close()
    return out


@functools.cache
def script() -> list[tuple[RobotState, list]]:
    return scripted(330)


# -- fail closed ---------------------------------------------------------------------------

@pytest.mark.parametrize("where", ["policy", "gate", "world.update", "world.rays", "guide",
                                   "worker.poll"])
def test_layer_exception_stops_records_fault_and_next_tick_recovers(monkeypatch, where):
    stack = make_stack()
    for k in range(1, 4):
        assert step(stack, k).fault is None
    targets = {"policy": (stack.policy, "decide"), "gate": (stack.gate, "limit"),
               "world.update": (stack.world, "update"),
               "world.rays": (stack.world, "evaluate_rays"),
               "guide": (stack.guide, "update"),
               "worker.poll": (stack.global_layer.worker, "poll")}
    obj, attr = targets[where]
    monkeypatch.setattr(obj, attr, raise_once(getattr(obj, attr), RuntimeError("boom")))
    res = step(stack, 4, v_mps=0.2)
    assert res.command == Command.stop()
    assert res.fault is not None and "RuntimeError" in res.fault and "boom" in res.fault
    assert res.limit == SpeedLimit(0.0, "stack", "fault")
    assert stack.faults == 1
    again = step(stack, 5)
    assert again.fault is None and again.decision is not None
    assert math.isfinite(again.command.v_mps) and math.isfinite(again.command.omega_radps)
    assert stack.faults == 1


def test_planner_exception_off_tick_is_counted_and_does_not_escape(monkeypatch, caplog):
    stack = make_stack()
    gl = stack.global_layer
    monkeypatch.setattr(gl, "request", raise_once(gl.request, ValueError("planner down")))
    with caplog.at_level(logging.WARNING, "tacplan.stack"):
        step(stack, 1)  # the first request raises inside plan_between_ticks
    assert stack.faults == 1 and "planner down" in caplog.text
    assert gl.path is None
    paths = [step(stack, k).new_path for k in range(2, 10)]
    assert any(p is not None for p in paths)  # the next request works


# -- clamp and the most conservative limit ---------------------------------------------------

@pytest.mark.parametrize("v, w", [(math.nan, 0.1), (0.1, math.nan), (math.inf, 0.0),
                                  (0.1, -math.inf), (-math.inf, 0.0)])
def test_non_finite_policy_output_gives_stop(monkeypatch, v, w):
    stack = make_stack("m3")
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, v, w))
    res = step(stack, 1)
    assert res.command == Command.stop() or (res.command.v_mps == 0.0 and
                                             res.command.omega_radps == 0.0)
    assert res.fault is not None and "non-finite" in res.fault  # recorded, not silent


@pytest.mark.parametrize("name", ["m3", "layered-dstar"])
@pytest.mark.parametrize("v, w", [(5.0, 40.0), (-1.0, -40.0), (1e300, -1e300), (0.1, 0.2)])
def test_commands_are_clamped_to_robot_limits(monkeypatch, name, v, w):
    stack = make_stack(name)
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, v, w))
    if stack.gate is not None:
        monkeypatch.setattr(stack.gate, "limit", fixed_gate(V_MAX))
    for k in range(1, 4):
        c = step(stack, k).command
        assert 0.0 <= c.v_mps <= V_MAX and abs(c.omega_radps) <= W_MAX
        assert c.v_mps == min(max(v, 0.0), V_MAX)
        assert c.omega_radps == min(max(w, -W_MAX), W_MAX)


def test_clamp_command_unit():
    assert clamp_command(Command(math.nan, 0.0), 0.3, 1.0) == Command.stop()
    assert clamp_command(Command(0.5, -3.0), 0.3, 1.0).v_mps == 0.3
    assert clamp_command(Command(0.5, -3.0), 0.3, 1.0).omega_radps == -1.0
    c = Command(0.1, 0.2)
    assert clamp_command(c, 0.3, 1.0) is c


def test_low_gate_cap_lowers_v_high_cap_does_not_raise_it(monkeypatch):
    stack = make_stack("layered-dstar")
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.2, 0.3))
    monkeypatch.setattr(stack.gate, "limit", fixed_gate(0.05))
    low = step(stack, 1)
    assert low.command.v_mps == 0.05 and low.command.omega_radps == 0.3
    assert low.limit.source == "gate:test" and low.limit.v_max_mps == 0.05
    monkeypatch.setattr(stack.gate, "limit", fixed_gate(0.29))
    high = step(stack, 2)
    assert high.command.v_mps == 0.2 and high.limit.source == stack.policy.name
    monkeypatch.setattr(stack.gate, "limit", fixed_gate(0.0))  # a gate fault: fail closed
    zero = step(stack, 3)
    assert zero.command.v_mps == 0.0


@pytest.mark.parametrize("cap", [math.nan, -0.5])
def test_malformed_gate_cap_fails_closed(monkeypatch, cap):
    stack = make_stack("layered-dstar")
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.2, 0.3))
    monkeypatch.setattr(stack.gate, "limit", fixed_gate(cap))
    c = step(stack, 1).command
    assert c.v_mps == 0.0


# -- reflex ------------------------------------------------------------------------------------

def test_reflex_backs_off_for_reflex_s_then_resumes(monkeypatch):
    lc = DEFAULT.layered
    stack = make_stack("m3")
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.2, 0.4))
    assert not step(stack, 1).reflex
    k0 = 10
    hit = step(stack, k0, body_contact=True)
    assert hit.reflex and hit.command.v_mps == -lc.reflex_v_mps and hit.command.omega_radps == 0
    assert hit.limit.source == "reflex"
    t0 = k0 * DT
    k = k0 + 1
    seen_back = seen_resume = 0
    while k * DT < t0 + lc.reflex_s + 0.3:
        res = step(stack, k)
        t = k * DT
        if t < t0 + lc.reflex_s - 1e-9:
            assert res.reflex and res.command.v_mps == -lc.reflex_v_mps
            seen_back += 1
        elif t > t0 + lc.reflex_s + 1e-9:
            assert not res.reflex
            assert res.command.v_mps == 0.2 and res.command.omega_radps == 0.4
            seen_resume += 1
        k += 1
    assert seen_back >= int(lc.reflex_s / DT) - 1 and seen_resume > 0
    # a new contact during the back-off extends it
    k1 = k + 5
    step(stack, k1, body_contact=True)
    step(stack, k1 + 10, body_contact=True)
    assert step(stack, k1 + 10 + int(0.9 * lc.reflex_s / DT)).reflex


# -- the plan worker ---------------------------------------------------------------------------

def _result(expansions: int) -> PlanResult:
    return PlanResult(PlanStatus.OK, Path([[0.0, 0.0], [1.0, 0.0]]), 1.0, 1.0, expansions, 0.0)


@pytest.mark.parametrize("expansions, delay", [(0, 1), (2999, 1), (3000, 2), (7000, 3)])
def test_deferred_worker_releases_after_modelled_delay(expansions, delay):
    w = PlanWorker("deferred", 3000)
    res = _result(expansions)
    w.submit(10, lambda: res, "tag")
    for t in range(10, 10 + delay):
        assert w.busy and w.poll(t) is None
    got = w.poll(10 + delay)
    assert got is not None and got[0] is res and got[1] == "tag"
    assert not w.busy and w.poll(11 + delay) is None


def test_thread_worker_returns_result_when_done():
    w = PlanWorker("thread", 3000)
    try:
        res = _result(10 ** 6)  # the thread worker ignores the latency model

        def slow():
            time.sleep(0.05)
            return res

        w.submit(1, slow, "t")
        assert w.busy and w.poll(2) is None
        deadline = time.monotonic() + 5.0
        got = None
        while got is None and time.monotonic() < deadline:
            got = w.poll(3)
            time.sleep(0.005)
        assert got == (res, "t") and not w.busy
    finally:
        w.close()


def test_thread_worker_stack_adopts_paths_and_keeps_ticking():
    world = make_world()
    route = COURSE.route
    s0 = script()[0][0].odom
    stack = Stack.build(DEFAULT, world, algorithm("layered-dstar"), route.centre_line,
                        route.closed, (s0.x_m, s0.y_m), worker_mode="thread")
    try:
        adopted = 0
        for st, samples in script()[:120]:
            res = stack.tick(st, samples)
            assert res.fault is None
            adopted += res.new_path is not None
            stack.plan_between_ticks(st)
            time.sleep(0.002)  # let the worker thread run, as the 83 Hz period would
        assert adopted >= 1 and stack.faults == 0
    finally:
        stack.close()


def run_script(config=DEFAULT, n: int | None = None, hook=None):
    """Feed the scripted sequence to a fresh layered-dstar stack; per tick: the command, the
    replan result, the new path (or None) and whether a path guide exists."""
    world = make_world(config)
    route = COURSE.route
    s0 = script()[0][0].odom
    stack = Stack.build(config, world, algorithm("layered-dstar"), route.centre_line,
                        route.closed, (s0.x_m, s0.y_m))
    out = []
    for st, samples in script()[:n]:
        res = stack.tick(st, samples)
        if hook is not None:
            hook(stack, res)
        stack.plan_between_ticks(st)
        out.append(res)
    stack.close()
    return stack, out


def test_deferred_worker_is_deterministic():
    _, a = run_script()
    _, b = run_script()

    def key(r):
        c = r.command
        return (c.v_mps, c.omega_radps, c.tentacle, r.fault,
                None if r.new_path is None else r.new_path.points.tobytes(),
                None if r.replan is None else (r.replan.status, r.replan.expansions,
                                               r.replan.cost))

    assert [key(r) for r in a] == [key(r) for r in b]
    assert sum(r.replan is not None for r in a) >= 3
    assert any(r.command.v_mps > 0 for r in a)
    assert all(r.fault is None for r in a)


def test_stack_releases_plans_after_modelled_delay_and_keeps_previous_path():
    ept = 40  # slow planner model: a plan of E expansions arrives 1 + E // 40 ticks later
    config = DEFAULT.replace("layered", expansions_per_tick=ept, replan_period_s=0.3)
    submits: list[tuple[int, PlanResult]] = []
    trace = []

    def hook(stack, res):
        gl = stack.global_layer
        if not getattr(gl.worker, "_spied", False):
            real = gl.worker.submit

            def submit(tick, fn, tag):
                def run():
                    r = fn()
                    submits.append((tick, r))
                    return r
                real(tick, run, tag)

            gl.worker.submit = submit
            gl.worker._spied = True
        pg = stack.path_guide
        trace.append((stack._tick, res, None if pg is None else pg.path, gl.path,
                      gl.worker.busy))

    run_script(config, hook=hook)
    arrivals = [tick for tick, res, *_ in trace if res.replan is not None]
    expected = [tick + 1 + r.expansions // ept for tick, r in submits]
    assert len(arrivals) >= 3
    assert arrivals == expected[:len(arrivals)]
    assert any(r.expansions >= 2 * ept for _, r in submits)  # some delays are > 1 tick
    # the previous path stays in use until a new one is adopted
    kept = 0
    for (_, _, guide0, path0, _), (_, res, guide1, path1, busy1) in itertools.pairwise(trace):
        if res.new_path is None:
            assert guide1 is guide0 and path1 is path0
            kept += guide0 is not None and busy1
        else:
            assert path1 is res.new_path
            pts = res.new_path.points
            assert guide1.length_m == pytest.approx(res.new_path.length_m)
            np.testing.assert_allclose(guide1.point_at(0.0), pts[0])
            np.testing.assert_allclose(guide1.point_at(guide1.length_m), pts[-1])
    assert kept > 0  # ticks with a path in use while a replan was pending


# -- hysteresis ---------------------------------------------------------------------------------

def make_layer(config=DEFAULT) -> GlobalLayer:
    world = make_world(config)
    return GlobalLayer(config, world, "dstar", Polyline(COURSE.route.centre_line,
                                                        COURSE.route.closed),
                       PlanWorker("deferred", config.layered.expansions_per_tick))


def ok(points, field) -> PlanResult:
    p = Path(points)
    return PlanResult(PlanStatus.OK, p, field.line_integral(p.points), p.length_m, 10, 0.1)


def test_hysteresis_same_checkpoint_needs_margin_new_checkpoint_always():
    gl = make_layer()
    f = gl.field
    straight = [[0.0, 0.0], [1.0, 0.0]]
    g = (1.0, 0.0)
    first = ok(straight, f)
    assert gl.adopt(first, 1.0, g) is first.path
    old_cost = f.line_integral(first.path.points)
    assert old_cost > 0
    m = DEFAULT.layered.switch_margin
    for frac, adopted in ((1.0, False), (1.0 - 0.5 * m, False), (1.0 - 2 * m, True)):
        gl.path, gl.path_goal = first.path, g
        alt = PlanResult(PlanStatus.OK, Path([[0.0, 0.0], [0.5, 0.05], [1.0, 0.0]]),
                         frac * old_cost, 1.0, 10, 0.1)
        got = gl.adopt(alt, 2.0, g)
        assert (got is alt.path) == adopted, frac
        assert gl.path is (alt.path if adopted else first.path)
    # to a new checkpoint: taken even when dearer
    gl.path, gl.path_goal = first.path, g
    dear = PlanResult(PlanStatus.OK, Path([[0.0, 0.0], [1.0, 0.5]]), 5 * old_cost, 1.2, 10, 0.)
    assert gl.adopt(dear, 3.0, (1.0, 0.5)) is dear.path and gl.path_goal == (1.0, 0.5)
    # a failed plan changes nothing (but is the latest attempt)
    fail = PlanResult(PlanStatus.NO_PATH, None, math.inf, math.inf, 5, 0.1)
    assert gl.adopt(fail, 4.0, (9.0, 9.0)) is None and gl.path is dear.path
    assert gl.path_t_s == 4.0


def test_hysteresis_blocked_old_path_is_replaced():
    gl = make_layer()
    w = gl.world
    g = (1.0, 0.0)
    first = ok([[0.0, 0.0], [1.0, 0.0]], gl.field)
    gl.adopt(first, 1.0, g)
    for _ in range(6):  # confirm an obstacle on the old path
        w.add_contact_points(w.t_s + DT, np.array([0.5]), np.array([0.0]))
    gl.due(w.t_s, 0.0, 0.0, 0.0)  # brings the field up to date
    assert not gl.field.polyline_clear(first.path.points)
    around = PlanResult(PlanStatus.OK, Path([[0.0, 0.0], [0.5, 0.4], [1.0, 0.0]]),
                        10.0, 1.3, 10, 0.1)
    assert gl.adopt(around, 2.0, g) is around.path


def test_same_plan_again_is_not_adopted():
    """Replanning the same query on an unchanged field gives the same cost: no switch
    (the planner's cost and the layer's line integral agree)."""
    gl = make_layer()
    s = COURSE.start
    goal = gl._goal(s.x_m, s.y_m, 0.0)
    a = gl.planner.plan((s.x_m, s.y_m), goal)
    b = gl.planner.plan((s.x_m, s.y_m), goal)
    assert a.status is PlanStatus.OK
    assert a.cost == pytest.approx(gl.field.line_integral(a.path.points), rel=1e-6)
    assert gl.adopt(a, 1.0, goal) is a.path
    assert gl.adopt(b, 2.0, goal) is None


def test_hysteresis_compares_against_the_rest_of_the_old_path():
    gl = make_layer()
    f = gl.field
    g = (2.0, 0.0)
    first = ok([[0.0, 0.0], [2.0, 0.0]], f)
    gl.adopt(first, 1.0, g)
    # the robot is now at (1, 0): the rest of the old path costs ~1; a detour costing ~1.17
    # (17 % more than staying on the old path) must not replace it
    detour = ok([[1.0, 0.0], [1.5, 0.3], [2.0, 0.0]], f)
    rest = f.line_integral(np.array([[1.0, 0.0], [2.0, 0.0]]))
    assert detour.cost > 1.1 * rest
    assert gl.adopt(detour, 2.0, g) is None


# -- replan triggers ---------------------------------------------------------------------------

def test_map_change_far_from_path_does_not_replan_on_path_does():
    config = DEFAULT.replace("layered", replan_period_s=1e6)
    stack = make_stack(config=config)
    gl = stack.global_layer
    requests = []
    real = gl.request

    def spy(*a):
        requests.append(stack._tick)
        return real(*a)

    gl.request = spy
    k = 1
    while gl.path is None or gl.worker.busy:
        step(stack, k)
        k += 1
        assert k < 50
    for _ in range(5):  # stationary, nothing new: no replans
        step(stack, k)
        k += 1
    before = len(requests)
    assert before >= 1
    pts = gl.path.points
    w = stack.world
    # far: the grid cell farthest from the path (well beyond near_path_m + inflation)
    x0, y0, x1, y1 = w.geometry.bounds
    cands = np.array([[x, y] for x in np.linspace(x0 + 0.1, x1 - 0.1, 12)
                      for y in np.linspace(y0 + 0.1, y1 - 0.1, 12)])
    d = np.hypot(cands[:, None, 0] - pts[None, :, 0], cands[:, None, 1] - pts[None, :, 1])
    far = cands[np.argmax(d.min(axis=1))]
    assert d.min(axis=1).max() > 1.0
    version = w.version
    w.add_contact_points(k * DT, np.array([far[0]]), np.array([far[1]]))
    assert w.version > version
    for _ in range(3):
        step(stack, k)
        k += 1
    assert len(requests) == before
    mid = pts[len(pts) // 2]
    w.add_contact_points(k * DT, np.array([mid[0]]), np.array([mid[1]]))
    step(stack, k)
    assert len(requests) == before + 1


def test_periodic_replan_when_path_is_old():
    config = DEFAULT.replace("layered", replan_period_s=0.25)
    stack = make_stack(config=config)
    gl = stack.global_layer
    n = 0
    real = gl.request

    def spy(*a):
        nonlocal n
        n += 1
        return real(*a)

    gl.request = spy
    for k in range(1, int(1.0 / DT)):
        step(stack, k)
    assert 3 <= n <= 5  # ~every 0.25 s over 1 s, stationary and unchanged


# -- names ---------------------------------------------------------------------------------------

def test_algorithm_errors_name_the_bad_value():
    with pytest.raises(InputError, match="'m4'"):
        algorithm("m4")
    with pytest.raises(InputError, match="'fast'"):
        algorithm("m3", "fast")
    with pytest.raises(InputError, match="'process'"):
        PlanWorker("process", 3000)
    assert algorithm("m3", "mpc").gate == "mpc" and algorithm("layered-dstar", "none").gate \
        == "none"
    for name in ("tdstar", "layered-dstar", "layered-rrtstar", "m1", "m2", "m3", "tvfh",
                 "cbv"):
        assert name in ALGORITHMS


# -- closed loop -----------------------------------------------------------------------------------

@pytest.mark.parametrize("policy", ["tdstar", "layered-dstar"])
def test_closed_loop_one_lap_no_fault(policy, caplog):
    with caplog.at_level(logging.WARNING, "tacplan"):
        r = run_trial(TrialSpecIn(course="figure8", policy=policy, lighting="dark", seed=0,
                                  laps=1), DEFAULT)
    assert r.end == "finish"
    assert r.metrics.success and r.metrics.repetitions >= 1
    assert r.metrics.faults == {} or sum(r.metrics.faults.values()) == 0
    assert "failed" not in caplog.text  # no tick failed closed, no replan request failed


def _pivot_stack(monkeypatch, w: float):
    from tacplan.local.body_guard import BodyGuard, GuardParams
    stack = make_stack("layered-dstar")
    rc, tc = DEFAULT.robot, DEFAULT.tentacle
    stack.pivot = BodyGuard(stack.world, rc.length_m, rc.width_m, rc.accel_max_mps2,
                            (tc.mount_x_m, tc.mount_y_m), tc.arm_length_m, math.radians(100),
                            GuardParams(margin_m=0.02, hold_s=0.4))
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.0, w))
    return stack


def _touch(stack: Stack, body_xy: tuple[float, float]) -> None:
    """Mark the cell at body-frame ``body_xy`` (of the start pose) OCCUPIED."""
    s = COURSE.start
    c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
    x = s.x_m + c * body_xy[0] - sn * body_xy[1]
    y = s.y_m + sn * body_xy[0] + c * body_xy[1]
    g = stack.world.geometry
    ix, iy = g.world_to_cell(np.array([x]), np.array([y]))
    stack.world.occupancy.add(np.array([int(iy[0]) * g.nx + int(ix[0])]), 4.0)


def test_pivot_guard_turns_the_clear_way_or_backs_off(monkeypatch):
    stack = _pivot_stack(monkeypatch, W_MAX)
    assert step(stack, 1).command.omega_radps == W_MAX  # nothing touched: as wanted
    stack = _pivot_stack(monkeypatch, W_MAX)
    _touch(stack, (0.2, 0.175))  # left of the front-left corner: a left turn swings into it
    res = step(stack, 1)
    assert res.command.omega_radps == -W_MAX and res.command.v_mps == 0.0
    _touch(stack, (-0.19, 0.175))  # left of the rear-left corner: a right turn swings into it
    res = step(stack, 2)
    assert res.command.v_mps < 0 and res.command.omega_radps == 0.0  # room first
    assert step(stack, 3).command.v_mps < 0  # the back-off lasts PIVOT_BACK_S


def test_pivot_guard_keeps_the_turn_direction(monkeypatch):
    stack = _pivot_stack(monkeypatch, W_MAX)
    ws = [step(stack, 1).command.omega_radps]
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.0, -W_MAX))
    ws.append(step(stack, 2).command.omega_radps)  # the choice flips: the turn goes on
    assert ws == [W_MAX, W_MAX]
    k = 3 + math.ceil(Stack.PIVOT_HOLD_S / DT)
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.2, 0.0))
    step(stack, k)  # driving on ends the turn in place
    monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.0, -W_MAX))
    assert step(stack, k + 1).command.omega_radps == -W_MAX


@pytest.mark.parametrize("strict", [False, True])
def test_pivot_strict_turns_the_way_the_body_guard_also_passes(monkeypatch, strict):
    """A touched cell the body guard's turn check meets (its box is 1 cm larger) and the
    pivot guard's does not: the pivot guard holds the left turn and the body guard replaces
    it (here by an arc); with ``pivot_strict`` the pivot guard turns right, which the body
    guard passes."""
    from tacplan.local.body_guard import BodyGuard, GuardParams
    stack = _pivot_stack(monkeypatch, W_MAX)
    rc, tc = DEFAULT.robot, DEFAULT.tentacle
    stack.guard = BodyGuard(stack.world, rc.length_m, rc.width_m, rc.accel_max_mps2,
                            (tc.mount_x_m, tc.mount_y_m), tc.arm_length_m, math.radians(100),
                            GuardParams(turn_radps=0.6))
    stack.pivot_strict = strict
    stack.world.mark_free(np.arange(stack.world.geometry.size), -1.0)
    a = math.radians(55.0)
    _touch(stack, (0.3 * math.cos(a), 0.3 * math.sin(a)))
    s = COURSE.start
    assert stack.pivot.check(s, 0.0, W_MAX).occupied == 0
    assert stack.guard.check(s, 0.0, W_MAX).occupied > 0
    assert stack.guard.check(s, 0.0, -W_MAX).occupied == 0
    res = step(stack, 1)
    if strict:
        assert res.command.omega_radps == -W_MAX and not res.guard.changed
    else:
        assert res.guard.changed and (res.command.v_mps, res.command.omega_radps) != (
            0.0, W_MAX)


def _turn_to(stack: Stack, target_rad: float):
    """A ``decide`` replacement: turn in place at full rate toward the world heading
    ``target_rad`` (stop within 3°), with the chosen heading reported."""
    real = stack.policy.decide

    def decide(inp):
        d = real(inp)
        rel = math.remainder(target_rad - inp.pose.yaw_rad, 2 * math.pi)
        w = 0.0 if abs(rel) < math.radians(3.0) else math.copysign(W_MAX, rel)
        return Decision(Command(0.0, w, d.command.tentacle), target_rad, rel, d.index,
                        d.headings_rad, d.costs, d.d_ahead_m, False, d.policy)

    return decide


def test_turn_room_backs_a_jammed_nose_out_then_turns(monkeypatch):
    """The nose between two touched cells (beside both front corners): turning in place is
    blocked both ways. With ``turn_room`` the body backs straight out (limit ``shift``) by
    the shift :meth:`BodyGuard.turn_room` finds, then turns the way it found clear to the
    heading. (Perfect odometry, the commands integrated.)"""
    from tacplan.local.body_guard import BodyGuard, GuardParams
    stack = make_stack("layered-dstar")
    rc, tc = DEFAULT.robot, DEFAULT.tentacle

    def guard(params):
        return BodyGuard(stack.world, rc.length_m, rc.width_m, rc.accel_max_mps2,
                         (tc.mount_x_m, tc.mount_y_m), tc.arm_length_m, math.radians(100),
                         params)

    stack.pivot = guard(GuardParams(margin_m=0.02, hold_s=0.4, reverse_blind_cells=3))
    stack.guard = guard(GuardParams(reverse_blind_cells=3, turn_radps=0.6, probe_wait=True))
    stack.turn_room = True
    stack.world.mark_free(np.arange(stack.world.geometry.size), -1.0)
    _touch(stack, (0.12, 0.185))
    _touch(stack, (0.12, -0.185))
    s = COURSE.start
    target = s.yaw_rad + math.pi / 2
    d, sign = stack.guard.turn_room(s, math.pi / 2)
    assert d < -0.06 and sign == 1.0  # more than two of the pivot guard's back-offs
    monkeypatch.setattr(stack.policy, "decide", _turn_to(stack, target))
    x, y, yaw = s.x_m, s.y_m, s.yaw_rad
    sources, ws = [], []
    for k in range(int(5.0 / DT)):
        res = stack.tick(RobotState(k * DT, Pose2(x, y, yaw), 0.0, 0.0, 0.0), [])
        c = res.command
        sources.append(res.limit.source)
        ws.append(c.omega_radps)
        yaw += c.omega_radps * DT
        x += c.v_mps * DT * math.cos(yaw)
        y += c.v_mps * DT * math.sin(yaw)
    n = sources.count("shift")
    assert sources[0] == "shift" and sources[:n] == ["shift"] * n
    assert all(w == 0.0 for w in ws[:n]) and all(w >= 0.0 for w in ws)
    assert stack.shifts["started"] == stack.shifts["done"] == 1
    back = (x - s.x_m) * math.cos(s.yaw_rad) + (y - s.y_m) * math.sin(s.yaw_rad)
    assert back == pytest.approx(d, abs=0.01)
    assert abs(math.remainder(target - yaw, 2 * math.pi)) < math.radians(5.0)


@pytest.mark.parametrize("rel_deg", [-180.0, -90.0, -20.0, 0.0, 10.0, 75.0, 179.0])
def test_lean_sweep_leans_toward_the_turn_within_the_joint(rel_deg):
    tc = Stack.lean_sweep(math.radians(rel_deg))
    assert math.copysign(1.0, tc.centre_rad) == math.copysign(1.0, rel_deg) or rel_deg == 0
    assert abs(tc.centre_rad) == pytest.approx(min(0.6 * abs(math.radians(rel_deg)),
                                                   math.radians(45.0)))
    assert abs(tc.centre_rad) + tc.amplitude_rad <= math.radians(100.0) + 1e-12
    assert tc.amplitude_rad == pytest.approx(min(math.radians(60.0),
                                                 math.radians(100.0) - abs(tc.centre_rad)))


def test_mid_arm_contacts_become_touched_cells():
    from tacplan.maps.kinematics import TentacleKinematics
    from tacplan.maps.occupancy import OCCUPIED
    from tacplan.types import TactileSample
    stack = make_stack("layered-dstar")
    stack.mid_arm = (0.15, 0.9)
    s = COURSE.start
    f = DEFAULT.terrain.contact_force_n
    free_bend = TactileSample(DT, 1, 0.0, 0.05, 0.3)  # barely bent: nothing met
    tip = TactileSample(2 * DT, 2, 2.0 * f, 0.3, 0.3)  # the tip's own contact: not mid-arm
    mid = TactileSample(3 * DT, 3, 0.0, 0.6, 0.3)  # bent, no tip force: mid-arm
    kin = TentacleKinematics(DEFAULT.tentacle)
    at = np.array([0.9 * DEFAULT.tentacle.arm_length_m])
    g = stack.world.geometry

    def cell(bend: float) -> tuple[int, int]:
        rx, ry = kin.arm_points_robot(0.3, bend, at)
        wx, wy = s.to_world(float(rx[0]), float(ry[0]))
        ix, iy = g.world_to_cell(np.array([wx]), np.array([wy]))
        return int(iy[0]), int(ix[0])

    def occupied(bend: float = 0.0) -> bool:  # 0: on the straight arm at the stall angle
        return bool(stack.world.occupancy.state()[cell(bend)] == OCCUPIED)

    stack.tick(state_at(DT), [free_bend])
    assert not occupied()
    n_before = len(stack.world.contacts)
    stack._mark_mid_arm(2 * DT, s, [tip])
    assert len(stack.world.contacts) == n_before  # tip contacts are the world's own
    stack.tick(state_at(3 * DT), [mid])
    assert occupied()
    assert not occupied(0.6)  # not on the bent arc, which wraps past the corner


def test_the_sensing_sweep_reaches_sense_amp_to_each_side_over_confirmed_ground(
        monkeypatch):
    """With the body guard aiming the tentacle and nothing unconfirmed in the way (the
    ground around the body confirmed free), the sweep reaches the joint's ±100° to each
    side, or ``sense_amp_rad`` when set, about a centre within ±10° of the axis; with
    unconfirmed ground ahead it is aimed at that ground, the same whatever
    ``sense_amp_rad`` says."""
    from tacplan.local.body_guard import BodyGuard, GuardParams
    rc, tc = DEFAULT.robot, DEFAULT.tentacle
    pose = Pose2(1.0, 1.0, 0.3)

    def sweep(amp_deg: float | None, confirmed: bool):
        stack = make_stack("layered-dstar")
        stack.gate = None
        stack.guard = BodyGuard(stack.world, rc.length_m, rc.width_m, rc.accel_max_mps2,
                                (tc.mount_x_m, tc.mount_y_m), tc.arm_length_m,
                                math.radians(100), GuardParams())
        stack.sense_amp_rad = None if amp_deg is None else math.radians(amp_deg)
        monkeypatch.setattr(stack.policy, "decide", fixed_decision(stack, 0.2, 0.0))
        if confirmed:
            g = stack.world.geometry
            xs, ys = np.meshgrid(np.linspace(0.0, 2.0, 321), np.linspace(0.0, 2.0, 321))
            ix, iy = g.world_to_cell(xs.ravel(), ys.ravel())
            stack.world.mark_free(np.unique(g.flat(ix, iy)), -3.0)
        return stack.tick(RobotState(0.0, pose, 0.0, 0.0, 0.0), []).command.tentacle

    ahead = [sweep(a, False) for a in (None, 75.0, 40.0)]
    for amp_deg in (None, 75.0, 40.0):
        free = sweep(amp_deg, True)
        reach = 100.0 if amp_deg is None else amp_deg
        assert abs(free.centre_rad) <= math.radians(10.0) + 1e-12
        assert abs(free.centre_rad) + free.amplitude_rad == pytest.approx(math.radians(reach))
    assert ahead[0] == ahead[1] == ahead[2]
    assert ahead[0].amplitude_rad >= math.radians(20.0)
    assert abs(ahead[0].centre_rad) + ahead[0].amplitude_rad < math.radians(99.0)


def test_gated_stacks_release_a_jammed_arm_and_ungated_ones_do_not():
    world = WorldModel(DEFAULT, load_course("room-clutter").grid_geometry(0.025, 2.0))
    route = load_course("room-clutter").route
    for name, want in (("layered-dstar", True), ("layered-rrtstar", True), ("m3", False),
                       ("tdstar", False)):
        stack = Stack.build(DEFAULT, world, algorithm(name), route.centre_line, route.closed,
                            (0.4, 1.2))
        assert stack.arm_release is want, name
        stack.close()


def test_gate_does_not_wait_for_good_on_a_jammed_arm(monkeypatch):
    """room-clutter seed 1, layered-dstar: at 7.6 s the arm jams at -51 deg on the circular
    obstacle right of the path. The gate never outruns the tentacle, the caught arm confirms
    nothing ahead, so without the release the gate holds v = 0 with the arm caught until
    the trial ends stuck; with it the body backs, the arm comes free and the lap finishes."""
    spec = TrialSpecIn("room-clutter", "layered-dstar", "dark", 1, 1, None)
    freed = run_trial(spec, DEFAULT)
    assert freed.end == "finish", freed.end

    build = Stack.build.__func__

    def no_release(cls, *args, **kwargs):
        return build(cls, *args, **{**kwargs, "arm_release": False})

    monkeypatch.setattr(Stack, "build", classmethod(no_release))
    held = run_trial(spec, DEFAULT)
    assert held.end == "stuck", held.end
