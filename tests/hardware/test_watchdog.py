"""Input watchdogs on a fake clock: trip after the timeout, once, latched; re-arm only
when healthy; the set reports each trip once."""

from __future__ import annotations

import pytest

from tacplan.hardware.watchdog import InputWatchdog, WatchdogSet


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_trips_only_after_the_timeout_and_once():
    clk = FakeClock()
    w = InputWatchdog("tactile", 3 / 83, clk)
    clk.t += 0.036
    assert w.check() is None and w.healthy()
    clk.t += 0.001  # 37 ms > 36.1 ms
    trip = w.check()
    assert trip is not None and trip.name == "tactile"
    assert trip.silent_s == pytest.approx(0.037) and trip.timeout_s == pytest.approx(3 / 83)
    assert w.tripped and w.trips == 1
    clk.t += 1.0
    assert w.check() is None and w.trips == 1  # reported once


def test_feeding_keeps_it_healthy_and_the_trip_is_latched_until_rearmed():
    clk = FakeClock()
    w = InputWatchdog("esp32", 0.25, clk)
    for _ in range(100):
        clk.t += 0.2
        w.feed()
        assert w.check() is None
    clk.t += 0.3
    assert w.check() is not None
    assert not w.rearm()  # still silent
    w.feed()
    assert w.healthy() and w.tripped  # healthy input, latch held
    assert w.rearm() and not w.tripped


def test_never_fed_counts_from_construction():
    clk = FakeClock()
    w = InputWatchdog("vesc", 0.1, clk)
    assert not w.fed
    clk.t += 0.11
    assert w.check() is not None


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_rejects_a_bad_timeout(bad):
    with pytest.raises(ValueError, match="timeout_s"):
        InputWatchdog("x", bad, FakeClock())


def test_set_reports_each_trip_once_and_rearms_together():
    clk = FakeClock()
    ws = WatchdogSet([InputWatchdog("a", 0.1, clk), InputWatchdog("b", 0.5, clk)])
    clk.t += 0.2
    ws.feed("b")
    trips = ws.check()
    assert [t.name for t in trips] == ["a"] and ws.tripped == ["a"]
    assert ws.check() == [] and not ws.healthy()
    clk.t += 0.6
    assert [t.name for t in ws.check()] == ["b"]
    ws.feed("a")
    assert not ws.rearm() and ws.tripped == ["b"]
    ws.feed("b")
    assert ws.rearm() and ws.healthy()
