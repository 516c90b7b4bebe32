"""Replaying a run log rebuilds exactly the map the robot had (and `tacplan map from-log`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tacplan.cli import main
from tacplan.config import DEFAULT
from tacplan.errors import InputError
from tacplan.experiments.replay import final_grid_matches, replay_world
from tacplan.experiments.trial import TrialSpecIn, run_trial
from tacplan.maps.contact_map import load_map


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    spec = TrialSpecIn(course="figure8-ramps", policy="m3", lighting="dark", seed=3,
                       log_path=out / "run.mcap")
    return run_trial(spec, DEFAULT), out


def test_replay_equals_the_live_map(trial):
    res, _ = trial
    world, _ = replay_world(res.log_path)
    assert world.geometry == res.final_map.geometry
    np.testing.assert_array_equal(world.occupancy.logodds, res.final_map.logodds)
    np.testing.assert_allclose(world.memory.values(), res.final_map.memory, rtol=1e-12,
                               atol=0)
    assert len(world.contacts) == len(res.final_map.contacts)
    assert world.t_s == pytest.approx(res.final_map.time_s)


def test_replay_until(trial):
    res, _ = trial
    world, _ = replay_world(res.log_path, until_s=2.0)
    assert world.t_s <= 2.0 + 1e-9
    assert len(world.contacts) <= len(res.final_map.contacts)


def test_map_from_log_cli(trial, capsys):
    res, out = trial
    m = out / "m.npz"
    assert main(["map", "from-log", str(res.log_path), "--out", str(m)]) == 0
    cmap = load_map(m)
    np.testing.assert_array_equal(cmap.logodds, res.final_map.logodds)
    assert cmap.metadata["policy"] == "m3" and cmap.metadata["course"] == "figure8-ramps"
    capsys.readouterr()
    assert main(["map", "info", str(m), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["contacts"] == len(res.final_map.contacts)


def test_bad_logs(tmp_path, capsys):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"not an mcap file at all")
    assert main(["map", "from-log", str(p), "--out", str(tmp_path / "m.npz")]) == 2
    assert "x.mcap" in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()


def test_grid_snapshot_check(trial):
    res, _ = trial
    _, log = replay_world(res.log_path)
    # the last 1 Hz snapshot generally predates the end: check one at its own time
    g = log.grids()[-1]
    w2, _ = replay_world(res.log_path, until_s=g.t_s)
    assert final_grid_matches(w2, log)
    with pytest.raises(InputError):
        from tacplan.experiments.replay import ticks

        class Empty:
            path = "empty"

            def __init__(self):
                self.messages = {}

            def tactile_samples(self):
                return []

        next(ticks(Empty()))
