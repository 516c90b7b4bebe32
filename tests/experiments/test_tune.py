"""``tacplan tune-mpc``: grid parsing, the Pareto front, the best-setting rule, the snippet."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tacplan.config import load_config
from tacplan.errors import InputError
from tacplan.experiments import tune as T


def test_parse_lists():
    assert T.parse_horizons("5,10, 20,40,10") == (5, 10, 20, 40)
    assert T.parse_horizons("3,200") == (3, 200)
    assert T.parse_dts("0.05,0.1,0.2") == (0.05, 0.1, 0.2)


@pytest.mark.parametrize(("fn", "text", "msg"), [
    (T.parse_horizons, "5,2", "--horizons '2': must be in \\[3, 200\\]"),
    (T.parse_horizons, "201", "'201'"),
    (T.parse_horizons, "5,abc", "--horizons 'abc': not a number"),
    (T.parse_horizons, "5.5", "'5.5': must be an integer"),
    (T.parse_horizons, "5,,10", "no empty items"),
    (T.parse_dts, "0.1,0", "--dts '0': must be a finite number > 0"),
    (T.parse_dts, "-0.1", "'-0.1'"),
    (T.parse_dts, "0.1,x", "--dts 'x': not a number"),
    (T.parse_dts, "nan", "'nan'"),
])
def test_parse_errors_name_the_value(fn, text, msg):
    with pytest.raises(InputError, match=msg):
        fn(text)


def _brute_front(r, c):
    n = len(r)
    out = np.zeros(n, dtype=bool)
    for i in range(n):
        if not (math.isfinite(r[i]) and math.isfinite(c[i])):
            continue
        out[i] = not any(
            math.isfinite(r[j]) and math.isfinite(c[j]) and r[j] >= r[i] and c[j] <= c[i]
            and (r[j] > r[i] or c[j] < c[i]) for j in range(n) if j != i)
    return out


# small integer grids make ties (equal rates, equal contacts, duplicate points) common
_val = st.one_of(st.integers(0, 4).map(float), st.just(math.nan))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_val, _val), min_size=0, max_size=25))
def test_pareto_front_matches_brute_force(points):
    r = [p[0] for p in points]
    c = [p[1] for p in points]
    assert T.pareto_front(r, c).tolist() == _brute_front(r, c).tolist()


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 5)), min_size=1, max_size=40))
def test_pareto_front_random_floats(points):
    r = [p[0] for p in points]
    c = [p[1] for p in points]
    front = T.pareto_front(r, c)
    assert front.tolist() == _brute_front(r, c).tolist() and front.any()


def _s(n, dt, roa, cpm, succ, front):
    return T.SettingResult(n, dt, 5, roa, cpm, succ, 0.1, 0.2, 100, 0, front)


def test_best_setting_rule():
    grid = [_s(5, 0.1, 0.30, 2.0, 0.6, True),   # fastest, but success 40 pp below the best
            _s(10, 0.1, 0.27, 1.0, 0.9, True),  # chosen: on front, success ≥ 1.0 − 0.1
            _s(20, 0.1, 0.25, 0.5, 1.0, True),
            _s(40, 0.1, 0.28, 3.0, 1.0, False)]  # dominated (by 5): not chosen despite speed
    assert T.best_setting(grid).horizon_steps == 10
    # nothing on the front passes the success filter: the fastest that does
    grid2 = [_s(5, 0.1, 0.30, 0.1, 0.2, True), _s(10, 0.1, 0.20, 1.0, 0.9, False),
             _s(20, 0.2, 0.22, 1.0, 0.95, False)]
    assert T.best_setting(grid2).horizon_steps == 20
    # ties: fewer contacts, then smaller N, then larger dt
    tie = [_s(20, 0.1, 0.25, 1.0, 1.0, True), _s(10, 0.1, 0.25, 1.0, 1.0, True),
           _s(10, 0.2, 0.25, 1.0, 1.0, True)]
    assert (T.best_setting(tie).horizon_steps, T.best_setting(tie).dt_s) == (10, 0.2)
    with pytest.raises(ValueError):
        T.best_setting([_s(5, 0.1, math.nan, 1.0, 0.0, False)])


def test_snippet_round_trips_through_load_config(tmp_path):
    best = _s(17, 0.075, 0.26, 0.4, 0.9, True)
    path = tmp_path / "best-mpc.toml"
    path.write_text(T.snippet(best))
    cfg = load_config(path)
    assert (cfg.mpc.horizon_steps, cfg.mpc.dt_s) == (17, 0.075)
    assert cfg.mpc.decel_mps2 == load_config().mpc.decel_mps2  # the rest stays default


def test_score_setting_pools_solve_times():
    rows = [{"rate_of_advance_mps": 0.2, "contacts_per_m": 1.0, "success": True,
             "gate_solve_ms": [0.1, 0.2, 0.3], "gate_faults": 1},
            {"rate_of_advance_mps": 0.3, "contacts_per_m": math.nan, "success": False,
             "gate_solve_ms": [0.4], "gate_faults": 0}]
    s = T.score_setting(10, 0.1, rows)
    assert s.rate_of_advance_mps == pytest.approx(0.25) and s.contacts_per_m == 1.0
    assert s.success_rate == 0.5 and s.solves == 4 and s.gate_faults == 1
    assert s.solve_p50_ms == pytest.approx(0.25)
    assert s.solve_p99_ms == pytest.approx(np.percentile([0.1, 0.2, 0.3, 0.4], 99))


def test_spec_check_builds_every_gate_before_any_trial(monkeypatch):
    monkeypatch.setattr(T, "run_jobs", lambda *a, **k: pytest.fail("a trial ran"))
    cfg = load_config()
    # N = 60 needs risk_slack_weight >= 120 (default 100): named with its grid point
    with pytest.raises(InputError, match=r"\(N, dt\) = \(60, 0.1\)"):
        T.run_tune(T.TuneSpec(horizons=(10, 60), dts=(0.1,), trials=1), cfg)
    for kw, msg in (({"policy": "zz"}, "'zz'"), ({"lighting": "dusk"}, "dusk"),
                    ({"trials": 0}, "--trials 0"), ({"workers": 0}, "--workers 0"),
                    ({"horizons": (2,)}, "--horizons 2"), ({"dts": (0.0,)}, "--dts 0.0")):
        spec = T.TuneSpec(**{"horizons": (10,), "dts": (0.1,), **kw})
        with pytest.raises(InputError, match=msg):
            T.run_tune(spec, cfg)
