"""The stuck rule: offline (``stuck_onsets``) and online (``StuckDetector``) against a
brute-force reading of the definition, and the round trip that end points alone misjudge."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tacplan.experiments.metrics import stuck_onsets
from tacplan.experiments.trial import StuckDetector


def _brute(t: np.ndarray, p: np.ndarray, window: float, d: float) -> np.ndarray:
    stuck = np.zeros(len(t), dtype=bool)
    for i in range(len(t)):
        js = np.flatnonzero(t <= t[i] - window)
        if js.size == 0:
            continue
        j = js[-1]
        stuck[i] = bool((np.abs(p[j:i + 1] - p[j]) < d).all())
    return stuck


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(st.floats(-0.03, 0.03), st.floats(-0.03, 0.03),
                                st.floats(0.05, 0.5)), min_size=2, max_size=120),
       window=st.floats(0.5, 5.0), d=st.floats(0.01, 0.2))
# found by hypothesis: 2.0 - 0.5000000000000001 rounds to 1.5, while 2.0 - 1.5 < window
@example(steps=[(0.0, 0.0, 0.5)] * 4, window=0.5000000000000001, d=0.125)
def test_online_and_offline_agree_with_brute_force(steps, window, d):
    a = np.array(steps)
    t = np.cumsum(a[:, 2])
    p = np.cumsum(a[:, :2], axis=0)
    truth = _brute(t, p, window, d)
    det = StuckDetector(window, d)
    online = np.array([det.update(float(ti), float(x), float(y))
                       for ti, (x, y) in zip(t, p, strict=True)])
    assert online.tolist() == truth.tolist()
    rising = truth & ~np.concatenate(([False], truth[:-1]))
    assert stuck_onsets(t, p, window, d).tolist() == t[rising].tolist()


def test_a_round_trip_within_the_window_is_not_stuck():
    t = np.arange(0.0, 20.0, 0.1)
    x = np.where(t < 5.0, 0.0, np.where(t < 10.0, 0.2 * (t - 5.0),
                                        np.maximum(1.0 - 0.2 * (t - 10.0), 0.0)))
    # back at x = 0 at t = 15 after 1 m out: the end points 10 s apart coincide
    assert stuck_onsets(t, x, 10.0, 0.05).tolist() == []
    det = StuckDetector(10.0, 0.05)
    assert not any(det.update(float(ti), float(xi), 0.0) for ti, xi in zip(t, x, strict=True))
    # standing still for the full window is
    det = StuckDetector(10.0, 0.05)
    flags = [det.update(float(ti), 0.3, 0.1) for ti in t]
    assert flags.index(True) == int(np.searchsorted(t, 10.0 - 1e-9))
