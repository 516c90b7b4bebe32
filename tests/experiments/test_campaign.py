"""The campaign: designs (the paper's Table 3 counts), the blocked schedule, bad input, the
results folder, failed trials, and resume after a kill (a subprocess killed mid-campaign)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from tacplan.errors import InputError
from tacplan.experiments import campaign as C

RING = (Path(__file__).resolve().parents[1] / "data" / "ring.toml").read_text()


def tiny_design(tmp_path: Path, trials: int = 2, algorithms=("m1", "m3"),
                lighting=("indoor", "dark"), extra: str = "", name: str = "tiny") -> Path:
    """A design on the ring course (a trial ≈ 1 s CPU)."""
    (tmp_path / "ring.toml").write_text(RING)
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\nbase_seed = 3\ntrials = {trials}\n'
                    f'algorithms = {json.dumps(list(algorithms))}\n'
                    f'lighting = {json.dumps(list(lighting))}\ncourses = ["ring.toml"]\n'
                    + extra)
    return path


def read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- designs


def test_paper_design_has_table_3_cells_and_660_trials():
    d = C.load_design("paper")
    assert d.total_trials == 660 and len(d.cells) == 18
    n = {(c.algorithm, c.lighting): c.trials for c in d.cells}
    for (alg, light), k in n.items():
        want = 60 if alg == "m3" or (alg == "cbv" and light == "dark") else 30
        assert k == want, (alg, light)
    by_alg = Counter()
    by_light = Counter()
    for (alg, light), k in n.items():
        by_alg[alg] += k
        by_light[light] += k
    # Table 4 and Table 5 counts
    assert by_alg == {"m3": 180, "m2": 90, "m1": 90, "tvfh": 90, "cbv": 120, "tdstar": 90}
    assert by_light == {"dark": 240, "outdoor": 210, "indoor": 210}


def test_quick_design_loads_and_is_small():
    d = C.load_design("quick")
    assert 2 <= min(c.trials for c in d.cells) <= 3
    assert d.total_trials <= 30 and {c.lighting for c in d.cells} == {"indoor", "outdoor",
                                                                      "dark"}


def test_schedule_blocks_balance_cells_and_randomise_within():
    d = C.load_design("paper")
    s = d.schedule()
    assert [t.order for t in s] == list(range(660))
    assert len({t.key for t in s}) == 660
    assert s == d.schedule()  # deterministic
    for b in range(d.blocks):
        members = Counter((t.algorithm, t.lighting) for t in s if t.block == b)
        assert len(members) == 18  # every cell in every block
        assert members[("m3", "dark")] == 2 and members[("m1", "dark")] == 1
    blocks = [t.block for t in s]
    assert blocks == sorted(blocks)  # blocks run in order
    for t in s:
        assert t.seed == d.base_seed + t.replicate
        assert t.key == f"figure8/{t.algorithm}/{t.lighting}/{t.replicate:03d}"
    from dataclasses import replace

    other = replace(d, base_seed=1).schedule()
    assert [t.key for t in other[:18]] != [t.key for t in s[:18]]
    assert {t.key for t in other} == {t.key for t in s}


def test_overrides_later_win_and_design_round_trips(tmp_path):
    path = tiny_design(tmp_path, extra='[[cell]]\nalgorithm = "m3"\ntrials = 4\n'
                                       '[[cell]]\nalgorithm = "m3"\nlighting = "dark"\n'
                                       'trials = 3\n')
    d = C.load_design(path)
    n = {(c.algorithm, c.lighting): c.trials for c in d.cells}
    assert n == {("m1", "indoor"): 2, ("m1", "dark"): 2, ("m3", "indoor"): 4,
                 ("m3", "dark"): 3}
    again = tmp_path / "resolved.toml"
    again.write_text(d.to_toml())
    assert C.load_design(again).digest() == d.digest()


@pytest.mark.parametrize("extra, body, match", [
    ("", 'algorithms = ["m9"]\nlighting = ["dark"]\n', "unknown algorithm 'm9'"),
    ("", 'algorithms = ["m1"]\nlighting = ["dusk"]\n', "unknown lighting 'dusk'"),
    ("", 'algorithms = ["m1"]\nlighting = ["dark"]\ncourses = ["nowhere"]\n', "nowhere"),
    ("", 'algorithms = ["m1"]\nlighting = ["dark"]\ntrials = 0\n', "trials = 0"),
    ('[[cell]]\nalgorithm = "m1"\ntrials = 0\n', 'algorithms = ["m1"]\nlighting = ["dark"]\n',
     r"cell\[0\]: trials = 0"),
    ('[[cell]]\nalgorithm = "m3"\ntrials = 5\n', 'algorithms = ["m1"]\nlighting = ["dark"]\n',
     "matches no cell"),
    ("", 'algorithms = ["m1"]\nlighting = ["dark"]\ntrails = 3\n', "unknown key.*trails"),
    ("", 'lighting = ["dark"]\n', "missing key 'algorithms'"),
])
def test_bad_designs_fail_with_the_key(tmp_path, extra, body, match):
    path = tmp_path / "bad.toml"
    path.write_text(body + extra)
    with pytest.raises(InputError, match=match):
        C.load_design(path)


def test_unknown_shipped_design_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such shipped design"):
        C.load_design("papr")
    with pytest.raises(InputError, match="cannot read"):
        C.load_design(str(tmp_path / "none.toml"))


# ----------------------------------------------------------------------------- running


def test_campaign_end_to_end_rows_and_provenance(tmp_path):
    d = C.load_design(tiny_design(tmp_path))
    out = tmp_path / "out"
    seen = []
    res = C.run_campaign(d, out, C.LocalExecutor(1), logs="sample",
                         progress=lambda done, total, failed, el: seen.append((done, total)))
    assert (res.ran, res.failed, res.total) == (8, 0, 8)
    assert seen[-1] == (8, 8) and len(seen) == 8
    rows = read(out / C.ROWS_CSV)
    assert tuple(rows[0]) == C.ROW_COLUMNS
    assert [int(r["order"]) for r in rows] == list(range(8))
    assert {r["key"] for r in rows} == {t.key for t in d.schedule()}
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert {r["config_digest"] for r in rows} == {d.config_digest()}
    for r in rows:
        assert float(r["rate_of_advance_mps"]) > 0 and float(r["lux"]) >= 0
        assert int(r["seed"]) == 3 + int(r["replicate"])
        assert (r["log"] != "") == (r["replicate"] == "0")
        if r["log"]:
            assert Path(r["log"]).exists()
    dark = [float(r["lux"]) for r in rows if r["lighting"] == "dark"]
    assert max(dark) <= 1.0
    man = json.loads((out / C.MANIFEST).read_text())
    assert man["design"] == "tiny" and man["design_digest"] == d.digest()
    assert man["complete"] and man["runs"][0]["ran"] == 8 and man["git_revision"]
    assert "tacplan_version" in man
    assert (out / "config.toml").read_text() == d.config_toml
    assert "[[cell]]" in (out / "design.toml").read_text()
    pytest.importorskip("pyarrow")
    import pandas as pd

    pq = pd.read_parquet(out / C.ROWS_PARQUET)
    assert len(pq) == 8 and list(pq.columns) == list(C.ROW_COLUMNS)


def test_failing_trial_is_a_failed_row_and_the_campaign_goes_on(tmp_path, monkeypatch):
    d = C.load_design(tiny_design(tmp_path, trials=1, lighting=("dark",)))
    real = C.run_trial

    def flaky(spec, cfg):
        if spec.policy == "m1":
            raise RuntimeError("tentacle snapped")
        return real(spec, cfg)

    monkeypatch.setattr(C, "run_trial", flaky)
    res = C.run_campaign(d, tmp_path / "out", C.LocalExecutor(1))
    assert res.failed == 1 and res.ran == 2
    rows = {r["algorithm"]: r for r in read(tmp_path / "out" / C.ROWS_CSV)}
    assert rows["m1"]["status"] == "failed"
    assert rows["m1"]["error"].startswith("RuntimeError: tentacle snapped")
    assert rows["m1"]["rate_of_advance_mps"] == "" and rows["m1"]["success"] == "false"
    assert rows["m3"]["status"] == "ok"
    monkeypatch.setattr(C, "run_trial", real)
    again = C.run_campaign(d, tmp_path / "out", C.LocalExecutor(1), resume=True)
    assert again.ran == 0  # a failed row is a recorded trial
    again = C.run_campaign(d, tmp_path / "out", C.LocalExecutor(1), resume=True,
                           retry_failed=True)
    assert again.ran == 1 and again.failed == 0
    rows = read(tmp_path / "out" / C.ROWS_CSV)
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert rows[0]["order"] == "0" and rows[1]["order"] == "1"


def die_on_m1_dark(job: C.CampaignJob) -> dict:
    """A worker entry point whose process dies (no exception, no row) on one trial."""
    if job.trial.algorithm == "m1" and job.trial.lighting == "dark":
        os._exit(3)
    return C.run_campaign_job(job)


def test_a_trial_that_kills_its_worker_is_a_failed_row_and_the_others_run(tmp_path):
    d = C.load_design(tiny_design(tmp_path, trials=1))
    res = C.run_campaign(d, tmp_path / "out", C.LocalExecutor(2, job_fn=die_on_m1_dark))
    rows = {(r["algorithm"], r["lighting"]): r for r in read(tmp_path / "out" / C.ROWS_CSV)}
    assert len(rows) == 4 and res.ran == 4 and res.failed == 1
    dead = rows["m1", "dark"]
    assert dead["status"] == "failed" and "worker process died" in dead["error"]
    assert all(r["status"] == "ok" for k, r in rows.items() if k != ("m1", "dark"))
    # the others are the rows an in-process run gives (the same trials, the same metrics)
    ref = C.run_campaign(d, tmp_path / "ref", C.LocalExecutor(1))
    assert ref.failed == 0
    for r in read(tmp_path / "ref" / C.ROWS_CSV):
        k = (r["algorithm"], r["lighting"])
        if k != ("m1", "dark"):
            assert rows[k]["rate_of_advance_mps"] == r["rate_of_advance_mps"]


def test_out_folder_of_another_design_or_not_resumed_is_refused_untouched(tmp_path):
    d = C.load_design(tiny_design(tmp_path, trials=1, algorithms=("m1",),
                                  lighting=("dark",)))
    out = tmp_path / "out"
    C.run_campaign(d, out, C.LocalExecutor(1))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    other = C.load_design(tiny_design(tmp_path, trials=1, algorithms=("m3",),
                                      lighting=("dark",), name="other"))
    with pytest.raises(InputError, match="holds results of design 'tiny'"):
        C.run_campaign(other, out, C.LocalExecutor(1))
    with pytest.raises(InputError, match="pass --resume"):
        C.run_campaign(d, out, C.LocalExecutor(1))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="holds no campaign"):
        C.run_campaign(d, junk, C.LocalExecutor(1))
    assert [p.name for p in junk.iterdir()] == ["notes.txt"]
    with pytest.raises(InputError, match="--logs"):
        C.run_campaign(d, tmp_path / "x", C.LocalExecutor(1), logs="some")
    with pytest.raises(InputError, match="--workers"):
        C.LocalExecutor(0)
    with pytest.raises(InputError, match="--executor 'slurm'"):
        C.make_executor("slurm", 2)
    with pytest.raises(InputError, match="--ray-address needs --executor ray"):
        C.make_executor("local", 2, "ray://x:1")
    # resuming a complete campaign runs nothing and keeps the rows
    res = C.run_campaign(d, out, C.LocalExecutor(1), resume=True)
    assert res.ran == 0 and res.skipped == 1
    assert (out / C.ROWS_CSV).read_bytes() == before[C.ROWS_CSV]


_KILL_SCRIPT = """
import sys
from tacplan.experiments import campaign as C

if __name__ == "__main__":
    d = C.load_design(sys.argv[1])
    C.run_campaign(d, sys.argv[2], C.LocalExecutor(int(sys.argv[3])))
"""


def test_resume_after_kill_runs_every_key_exactly_once(tmp_path):
    d = C.load_design(tiny_design(tmp_path, trials=3))  # 12 trials
    out = tmp_path / "out"
    script = tmp_path / "run.py"
    script.write_text(_KILL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "tiny.toml"),
                             str(out), "2"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 45
        n = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / C.ROWS_CSV).exists():
                n = len(read(out / C.ROWS_CSV))
                if n >= 3:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
        os.killpg(proc.pid, signal.SIGKILL)  # the campaign and its pool workers
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.stderr.close()
    before = read(out / C.ROWS_CSV)
    assert 3 <= len(before) < 12
    res = C.run_campaign(d, out, C.LocalExecutor(1), resume=True)
    assert res.skipped == len(before) and res.ran == 12 - len(before)
    rows = read(out / C.ROWS_CSV)
    keys = Counter(r["key"] for r in rows)
    assert set(keys) == {t.key for t in d.schedule()} and set(keys.values()) == {1}
    assert all(r["status"] == "ok" for r in rows)
    kept = {r["key"]: r for r in rows}
    for r in before:  # rows from before the kill are kept as they were
        assert kept[r["key"]] == r
    man = json.loads((out / C.MANIFEST).read_text())
    assert len(man["runs"]) == 2 and man["runs"][1]["resumed"] and man["complete"]


def _deterministic(rows):
    return [{k: r[k] for k in C.DETERMINISTIC_COLUMNS} for r in rows]


def test_same_rows_in_process_on_a_pool_and_on_ray(tmp_path):
    """The same design gives the same rows (all but the timing columns) on every executor."""
    d = C.load_design(tiny_design(tmp_path, trials=1, lighting=("dark",)))
    one = C.run_campaign(d, tmp_path / "one", C.LocalExecutor(1))
    pool = C.run_campaign(d, tmp_path / "pool", C.LocalExecutor(2))
    assert one.ran == pool.ran == 2
    ref = _deterministic(read(tmp_path / "one" / C.ROWS_CSV))
    assert _deterministic(read(tmp_path / "pool" / C.ROWS_CSV)) == ref
    pytest.importorskip("ray")
    ray = C.run_campaign(d, tmp_path / "ray", C.make_executor("ray", 2))
    assert ray.ran == 2 and ray.failed == 0
    assert _deterministic(read(tmp_path / "ray" / C.ROWS_CSV)) == ref
    man = json.loads((tmp_path / "ray" / C.MANIFEST).read_text())
    assert man["runs"][0]["executor"] == "ray"
