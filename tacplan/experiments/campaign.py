"""The factorial campaign of Mazurick & Ferworn (§4.4): a design, its blocked randomised
schedule, an executor, and a results folder that survives being killed.

**Design** (a TOML file; format in ``docs/campaign.md``): algorithms × lighting tiers ×
courses, ``trials`` per cell with per-cell overrides, a ``base_seed``, repetitions per trial
(``laps``), an optional config file. Shipped: ``paper`` (Table 3's 18 cells, 660 trials) and
``quick`` (a few trials per cell).

**Trial identity**: replicate ``r`` of cell (course, algorithm, lighting) has the stable key
``"<course>/<algorithm>/<lighting>/<r:03d>"`` and the simulator seed ``base_seed + r``: the
replicates are the repeated-measures *subjects* — replicate ``r`` of every algorithm in a tier
meets the same simulator randomness (common random numbers, as in ``tacplan compare``).

**Schedule** (§4.4, "blocked scheduling to balance battery state, time of day, and operator
load"): ``B`` blocks (default: the smallest cell's trial count); replicate ``r`` of a cell
with ``n`` trials falls in block ``⌊r·B/n⌋``, so every block holds every cell (a 60-trial
cell twice) and no cell drifts to the end of the campaign. Within a block the order is a
permutation drawn from ``np.random.default_rng([base_seed, block])``.

**Results folder**: ``campaign.json`` (design name and digest, config digest, version, git
revision, one entry per run), ``design.toml`` (the resolved design), ``config.toml`` (the
resolved config), ``rows.csv`` (one row per finished trial in schedule order, rewritten
atomically as each trial ends: :data:`ROW_COLUMNS`), ``rows.parquet`` when pyarrow is
installed (written when the run ends), ``logs/`` with ``--logs sample|all``. A trial that
raises becomes a row with ``status = "failed"`` and its ``error``; the campaign goes on.
``resume`` runs only the keys without a row, so a killed campaign loses at most the trials in
flight and repeats none.

**Executors** conform to :class:`Executor` and are picked by name from :data:`EXECUTORS`:
``local`` (:class:`LocalExecutor`, a process pool) and ``ray`` (:class:`RayExecutor`, the
optional ``ray`` extra). Both run :func:`run_campaign_job` on the same jobs, so a design gives
the same rows on either (:data:`DETERMINISTIC_COLUMNS`: all but the timing columns).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import multiprocessing
import time
import tomllib
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from tacplan import __version__
from tacplan.atomic import write_bytes, write_text
from tacplan.config import Config, load_config, loads_config
from tacplan.errors import InputError, TacplanError
from tacplan.experiments.compare import METRIC_KEYS, trial_row
from tacplan.experiments.trial import LIGHTING, TrialSpecIn, run_trial
from tacplan.logs import RecordOptions, git_revision
from tacplan.sim.course import load_course
from tacplan.stack import ALGORITHMS

log = logging.getLogger(__name__)

#: Shipped designs (``tacplan/experiments/designs/<name>.toml``).
DESIGNS = ("paper", "quick")
LOG_MODES = ("none", "sample", "all")

#: The columns of ``rows.csv``, in order.
ROW_COLUMNS: tuple[str, ...] = (
    "order", "block", "key", "course", "algorithm", "lighting", "replicate", "seed",
    "config_digest", "status", "error", "end", "lux", "success", *METRIC_KEYS,
    "contact_onsets", "faults", "sim_time_s", "wall_time_s", "log",
)
#: The columns that depend only on the design (not on the machine's speed or load).
DETERMINISTIC_COLUMNS: tuple[str, ...] = tuple(
    c for c in ROW_COLUMNS if c not in ("latency_p50_ms", "latency_p95_ms", "latency_p99_ms",
                                        "cpu_share", "wall_time_s", "log"))
MANIFEST = "campaign.json"
ROWS_CSV = "rows.csv"
ROWS_PARQUET = "rows.parquet"
#: What a trial without a kept log records: only what its metrics read — no rays, memory
#: grids or operator scene (they cost encoding time, and nobody will look at them).
LEAN_RECORD = RecordOptions(rays_every_n=0, memory_period_s=-1.0, scene_period_s=-1.0)

_TOP_KEYS = {"name", "description", "base_seed", "trials", "laps", "algorithms", "lighting",
             "courses", "config", "blocks", "cell"}
_CELL_KEYS = {"algorithm", "lighting", "course", "trials"}


# ----------------------------------------------------------------------------- design


@dataclass(frozen=True, slots=True)
class Cell:
    """One design cell and its number of trials (replicates ``0 … trials−1``)."""

    course: str
    algorithm: str
    lighting: str
    trials: int


@dataclass(frozen=True, slots=True)
class ScheduledTrial:
    """One trial of the schedule: its position (``order``, ``block``), stable ``key``, cell,
    replicate index and simulator seed."""

    order: int
    block: int
    key: str
    course: str
    algorithm: str
    lighting: str
    replicate: int
    seed: int


def course_label(course: str) -> str:
    """A course's name in keys and rows: a shipped name as is, a file by its stem."""
    return Path(course).stem if course.endswith(".toml") or "/" in course else course


def trial_key(course: str, algorithm: str, lighting: str, replicate: int) -> str:
    """The stable identity of a trial: ``"<course label>/<algorithm>/<lighting>/<r:03d>"``
    (:func:`course_label`: independent of where a course file lives)."""
    return f"{course_label(course)}/{algorithm}/{lighting}/{replicate:03d}"


@dataclass(frozen=True, slots=True)
class Design:
    """A resolved design: every cell with its trial count, the seed, laps, block count and
    the resolved config (TOML text, so it pickles and digests)."""

    name: str
    description: str
    base_seed: int
    laps: int
    blocks: int
    cells: tuple[Cell, ...]
    config_toml: str
    config_source: str | None = None

    @property
    def total_trials(self) -> int:
        """Trials over all cells."""
        return sum(c.trials for c in self.cells)

    @property
    def config(self) -> Config:
        """The resolved config."""
        return loads_config(self.config_toml, f"<design {self.name} config>")

    def config_digest(self) -> str:
        """:meth:`Config.digest` of the resolved config."""
        return self.config.digest()

    def digest(self) -> str:
        """A short SHA-256 of everything that decides the rows: name, seed, laps, blocks,
        cells and the config digest (a results folder belongs to exactly one digest)."""
        doc = {"name": self.name, "base_seed": self.base_seed, "laps": self.laps,
               "blocks": self.blocks, "cells": [[c.course, c.algorithm, c.lighting, c.trials]
                                                for c in self.cells],
               "config": self.config_digest()}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]

    def schedule(self) -> list[ScheduledTrial]:
        """The blocked randomised schedule (module docstring), in run order."""
        blocks: list[list[tuple[str, Cell, int]]] = [[] for _ in range(self.blocks)]
        for c in self.cells:
            for r in range(c.trials):
                b = (r * self.blocks) // c.trials
                blocks[b].append((trial_key(c.course, c.algorithm, c.lighting, r), c, r))
        out: list[ScheduledTrial] = []
        for b, members in enumerate(blocks):
            members.sort(key=lambda m: m[0])
            perm = np.random.default_rng([self.base_seed, b]).permutation(len(members))
            for i in perm:
                key, c, r = members[int(i)]
                out.append(ScheduledTrial(len(out), b, key, c.course, c.algorithm,
                                          c.lighting, r, self.base_seed + r))
        return out

    def to_toml(self) -> str:
        """The resolved design as TOML (one ``[[cell]]`` per cell; loadable again)."""
        lines = [f"name = {_q(self.name)}", f"description = {_q(self.description)}",
                 f"base_seed = {self.base_seed}", f"laps = {self.laps}",
                 f"blocks = {self.blocks}",
                 f"algorithms = {_ql(_unique(c.algorithm for c in self.cells))}",
                 f"lighting = {_ql(_unique(c.lighting for c in self.cells))}",
                 f"courses = {_ql(_unique(c.course for c in self.cells))}",
                 f"# config: {self.config_source or 'defaults'} (resolved in config.toml, "
                 f"digest {self.config_digest()})", ""]
        for c in self.cells:
            lines += ["[[cell]]", f"course = {_q(c.course)}", f"algorithm = {_q(c.algorithm)}",
                      f"lighting = {_q(c.lighting)}", f"trials = {c.trials}", ""]
        return "\n".join(lines)


def _q(s: str) -> str:
    return json.dumps(s, ensure_ascii=False)


def _ql(xs: Sequence[str]) -> str:
    return "[" + ", ".join(_q(x) for x in xs) + "]"


def _unique(xs: Any) -> list[str]:
    return list(dict.fromkeys(xs))


def _names(v: Any, where: str, key: str, known: Sequence[str] | None) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise InputError(f"{where}: {key} must be a name or a non-empty list of names, "
                         f"got {v!r}")
    if known is not None:
        for x in v:
            if x not in known:
                raise InputError(f"{where}: {key}: unknown {key.rstrip('s')} {x!r} (known: "
                                 f"{', '.join(known)})")
    if len(set(v)) != len(v):
        raise InputError(f"{where}: {key} lists a name twice: {v!r}")
    return v


def _count(v: Any, where: str, key: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"{where}: {key} must be an integer, got {v!r}")
    if v < 1:
        raise InputError(f"{where}: {key} = {v}: must be >= 1 (a cell needs trials)")
    return v


def design_path(name_or_path: str | Path) -> tuple[str, Path | None]:
    """The TOML text of a shipped design name or a design file, and the file (None when
    shipped). Raises InputError for an unknown name or an unreadable file."""
    s = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in s and not s.endswith(".toml"):
        if s not in DESIGNS:
            raise InputError(f"--design {s!r}: no such shipped design (known: "
                             f"{', '.join(DESIGNS)}, or a .toml file)")
        return resources.files("tacplan.experiments").joinpath(
            "designs", f"{s}.toml").read_text(), None
    p = Path(s)
    try:
        return p.read_text(), p
    except OSError as exc:
        raise InputError(f"--design {s}: cannot read: {exc.strerror or exc}") from None


def load_design(name_or_path: str | Path, config_path: str | Path | None = None) -> Design:
    """Load and validate a design (a shipped name or a file). ``config_path`` overrides the
    design's ``config`` key. Raises InputError naming the file and key for an unknown key,
    algorithm, course or lighting tier, a trial count < 1, an override matching no cell."""
    text, path = design_path(name_or_path)
    where = str(path) if path is not None else f"design {name_or_path}"
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML: {exc}") from None
    extra = set(d) - _TOP_KEYS
    if extra:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(extra))} (known: "
                         f"{', '.join(sorted(_TOP_KEYS))})")
    for k in ("algorithms", "lighting"):
        if k not in d:
            raise InputError(f"{where}: missing key {k!r}")
    name = d.get("name", path.stem if path is not None else str(name_or_path))
    if not isinstance(name, str) or not name or "/" in name:
        raise InputError(f"{where}: name must be a non-empty string without '/', got {name!r}")
    algs = _names(d["algorithms"], where, "algorithms", tuple(ALGORITHMS))
    tiers = _names(d["lighting"], where, "lighting", LIGHTING)
    courses = _names(d.get("courses", ["figure8"]), where, "courses", None)
    if path is not None:  # course files are relative to the design file
        courses = [str(path.parent / c) if (c.endswith(".toml") or "/" in c) and
                   not Path(c).is_absolute() else c for c in courses]
    for c in courses:
        try:
            load_course(c)
        except InputError as exc:
            raise InputError(f"{where}: courses: {exc}") from None
    labels = [course_label(c) for c in courses]
    if len(set(labels)) != len(labels):
        raise InputError(f"{where}: courses: two courses share a name {labels!r}")
    default_n = _count(d.get("trials", 30), where, "trials")
    base_seed = d.get("base_seed", 0)
    if isinstance(base_seed, bool) or not isinstance(base_seed, int) or base_seed < 0:
        raise InputError(f"{where}: base_seed must be an integer >= 0, got {base_seed!r}")
    laps = _count(d.get("laps", 1), where, "laps")
    counts = {(c, a, t): default_n for c in courses for a in algs for t in tiers}
    cells_over = d.get("cell", [])
    if not isinstance(cells_over, list):
        raise InputError(f"{where}: cell must be an array of tables ([[cell]])")
    for i, o in enumerate(cells_over):
        w = f"{where}: cell[{i}]"
        if not isinstance(o, dict):
            raise InputError(f"{w}: must be a table")
        bad = set(o) - _CELL_KEYS
        if bad:
            raise InputError(f"{w}: unknown key(s) {', '.join(sorted(bad))} (known: "
                             f"{', '.join(sorted(_CELL_KEYS))})")
        if "trials" not in o:
            raise InputError(f"{w}: missing key 'trials'")
        n = _count(o["trials"], w, "trials")
        sel_a = _names(o.get("algorithm", algs), w, "algorithm", tuple(ALGORITHMS))
        sel_t = _names(o.get("lighting", tiers), w, "lighting", LIGHTING)
        sel_c = _names(o.get("course", courses), w, "course", None)
        hit = [k for k in counts if k[1] in sel_a and k[2] in sel_t and
               (k[0] in sel_c or course_label(k[0]) in sel_c or Path(k[0]).name in sel_c)]
        if not hit:
            raise InputError(f"{w}: matches no cell of the design (algorithms {algs}, "
                             f"lighting {tiers}, courses {courses})")
        for k in hit:
            counts[k] = n
    cells = tuple(Cell(c, a, t, n) for (c, a, t), n in counts.items())
    blocks = d.get("blocks", min(c.trials for c in cells))
    blocks = _count(blocks, where, "blocks")
    if blocks > min(c.trials for c in cells):
        raise InputError(f"{where}: blocks = {blocks} exceeds the smallest cell's "
                         f"{min(c.trials for c in cells)} trials (a block would miss a cell)")
    cfg_src = config_path if config_path is not None else d.get("config")
    if cfg_src is not None and config_path is None:
        if not isinstance(cfg_src, str):
            raise InputError(f"{where}: config must be a file path, got {cfg_src!r}")
        if path is not None and not Path(cfg_src).is_absolute():
            cfg_src = str(path.parent / cfg_src)
    cfg = load_config(cfg_src)
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise InputError(f"{where}: description must be a string")
    return Design(name, desc, base_seed, laps, blocks, cells, cfg.to_toml(),
                  None if cfg_src is None else str(cfg_src))


# ----------------------------------------------------------------------------- jobs


@dataclass(frozen=True, slots=True)
class CampaignJob:
    """One scheduled trial as plain data (picklable for a spawned or remote worker)."""

    trial: ScheduledTrial
    laps: int
    config_toml: str
    config_digest: str
    log_path: str | None = None


def _blank_row(job: CampaignJob) -> dict[str, Any]:
    t = job.trial
    row: dict[str, Any] = {k: math.nan for k in ROW_COLUMNS}
    row.update(order=t.order, block=t.block, key=t.key, course=course_label(t.course),
               algorithm=t.algorithm, lighting=t.lighting, replicate=t.replicate, seed=t.seed,
               config_digest=job.config_digest, status="failed", error="", end="",
               success=False, faults="", log=job.log_path or "")
    return row


def run_campaign_job(job: CampaignJob) -> dict[str, Any]:
    """Run one trial and return its row (:data:`ROW_COLUMNS`). Never raises: an exception
    in the trial becomes ``status = "failed"`` with ``error`` = type, message and the
    innermost frame."""
    row = _blank_row(job)
    t = job.trial
    wall0 = time.perf_counter()
    try:
        cfg = loads_config(job.config_toml, "<campaign job>")
        record = RecordOptions() if job.log_path is not None else LEAN_RECORD
        spec = TrialSpecIn(course=t.course, policy=t.algorithm, lighting=t.lighting,
                           seed=t.seed, laps=job.laps,
                           log_path=None if job.log_path is None else Path(job.log_path),
                           record=record)
        if job.log_path is not None:
            Path(job.log_path).parent.mkdir(parents=True, exist_ok=True)
        res = trial_row_full(run_trial(spec, cfg))
        row.update(res)
        row.update(status="ok", error="")
    except Exception as exc:
        tb = traceback.extract_tb(exc.__traceback__)
        at = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}{at}",
                   wall_time_s=time.perf_counter() - wall0)
        log.warning("trial %s failed: %s", t.key, row["error"])
    return row


def trial_row_full(res: Any) -> dict[str, Any]:
    """The metric columns of a finished trial: :func:`compare.trial_row` plus lux, contact
    onsets, the fault counts (JSON) and the simulated time."""
    r = trial_row(res)
    for k in ("arm", "policy", "seed"):
        r.pop(k)
    m = res.metrics
    r.update(lux=float(res.lux), contact_onsets=int(m.contact_onsets),
             faults=json.dumps(dict(m.faults), sort_keys=True),
             sim_time_s=float(res.sim_time_s))
    return r


# ----------------------------------------------------------------------------- executors


class Executor(Protocol):
    """Runs campaign jobs, yielding each job's row as it finishes (any order). Rows of a
    trial that raised are failed rows (:func:`run_campaign_job`), and so are the rows of a
    trial whose worker died (:func:`died_row`)."""

    name: str
    workers: int

    def run(self, jobs: Sequence[CampaignJob]) -> Iterator[dict[str, Any]]:
        """Yield one row per job as each finishes."""
        ...


def died_row(job: CampaignJob, detail: str) -> dict[str, Any]:
    """The failed row of a trial whose worker process died under it (killed, crashed in
    native code, out of memory): no metrics, ``error`` says so."""
    row = _blank_row(job)
    row.update(error=f"worker process died running this trial: {detail}")
    return row


@dataclass(slots=True)
class LocalExecutor:
    """A local process pool (spawn context) of ``workers`` processes; ``workers = 1`` runs
    the trials in this process. At most ``2 × workers`` jobs are queued at a time, so a
    killed campaign loses only the trials in flight.

    A worker that dies (a trial crashing in native code, the OOM killer) breaks the pool and
    every trial in flight with it; the executor cannot tell which one did it, so it reruns
    each of those trials alone in a fresh one-worker pool: the guilty one dies again and
    becomes a failed row (:func:`died_row`), the others give their normal rows, and the
    campaign goes on with a new pool. ``job_fn`` is the worker's entry point (a module-level
    function; tests substitute one)."""

    workers: int = 2
    job_fn: Callable[[CampaignJob], dict[str, Any]] = run_campaign_job
    name: str = field(default="local", init=False)

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise InputError(f"--workers {self.workers}: must be >= 1")

    def run(self, jobs: Sequence[CampaignJob]) -> Iterator[dict[str, Any]]:
        """Yield one row per job as each finishes."""
        if self.workers == 1 or len(jobs) <= 1:
            for job in jobs:
                yield self.job_fn(job)
            return
        ctx = multiprocessing.get_context("spawn")
        todo = list(jobs)[::-1]
        while todo:
            suspects: list[CampaignJob] = []
            with ProcessPoolExecutor(max_workers=min(self.workers, len(todo)),
                                     mp_context=ctx) as pool:
                running: dict[Any, CampaignJob] = {}
                broken = False
                while (todo and not broken) or running:
                    while todo and not broken and len(running) < 2 * self.workers:
                        job = todo.pop()
                        try:
                            running[pool.submit(self.job_fn, job)] = job
                        except BrokenProcessPool:
                            todo.append(job)
                            broken = True
                    if not running:
                        break
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in done:
                        job = running.pop(fut)
                        try:
                            row = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            suspects.append(job)
                            continue
                        except Exception as exc:
                            row = died_row(job, f"{type(exc).__name__}: {exc}")
                        yield row
            if suspects:
                log.warning("a worker died; rerunning its %d trial(s) one by one",
                            len(suspects))
            for job in sorted(suspects, key=lambda j: j.trial.order):
                yield self._alone(job, ctx)

    def _alone(self, job: CampaignJob, ctx: Any) -> dict[str, Any]:
        """Run one job in a fresh one-worker pool; a worker death is this job's failed row."""
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
            try:
                return pool.submit(self.job_fn, job).result()
            except BrokenProcessPool as exc:
                return died_row(job, f"BrokenProcessPool ({exc})")
            except Exception as exc:
                return died_row(job, f"{type(exc).__name__}: {exc}")


@dataclass(slots=True)
class RayExecutor:
    """Trials as Ray tasks (one CPU each) — ``ray.init(address=address)`` on an existing
    cluster, or a local cluster of ``workers`` CPUs when ``address`` is None (shut down again
    at the end). At most ``2 × workers`` tasks are in flight. The rows are those of the local
    executor: the same :func:`run_campaign_job` runs on the same plain-data jobs. Raises
    InputError when ray is not installed (the ``ray`` extra)."""

    workers: int = 2
    address: str | None = None
    name: str = field(default="ray", init=False)

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise InputError(f"--workers {self.workers}: must be >= 1")
        try:
            import ray  # noqa: F401
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'tacplan[ray]'") from None

    def run(self, jobs: Sequence[CampaignJob]) -> Iterator[dict[str, Any]]:
        """Yield one row per job as each finishes."""
        import ray

        started = not ray.is_initialized()
        if started:
            if self.address is None:
                ray.init(num_cpus=self.workers, include_dashboard=False,
                         log_to_driver=False, configure_logging=False)
            else:
                ray.init(address=self.address, log_to_driver=False,
                         configure_logging=False)
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(run_campaign_job)
            todo = list(jobs)[::-1]
            running: dict[Any, CampaignJob] = {}
            while todo or running:
                while todo and len(running) < 2 * self.workers:
                    job = todo.pop()
                    running[task.remote(job)] = job
                done, _ = ray.wait(list(running), num_returns=1)
                for ref in done:
                    job = running.pop(ref)
                    try:
                        row = ray.get(ref)
                    except Exception as exc:
                        raise TacplanError(f"ray task died running {job.trial.key}: "
                                           f"{type(exc).__name__}: {exc}") from exc
                    yield row
        finally:
            if started:
                ray.shutdown()


#: Executors by name (the CLI's ``--executor`` choices): ``factory(workers, address)``.
EXECUTORS: dict[str, Callable[[int, str | None], Executor]] = {
    "local": lambda workers, address: LocalExecutor(workers),
    "ray": RayExecutor,
}


def make_executor(name: str, workers: int, address: str | None = None) -> Executor:
    """The executor called ``name`` (``address``: a Ray cluster, ray only). Raises
    InputError for an unknown name, workers < 1, an address for the local executor, or ray
    not installed."""
    if name not in EXECUTORS:
        raise InputError(f"--executor {name!r}: must be one of {', '.join(EXECUTORS)}")
    if address is not None and name != "ray":
        raise InputError(f"--ray-address needs --executor ray (got --executor {name})")
    return EXECUTORS[name](workers, address)


# ----------------------------------------------------------------------------- results


def _cell_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)  # ±inf as inf/-inf (a TT never reached)
    return str(v)


def rows_csv_text(rows: Sequence[dict[str, Any]]) -> str:
    """Rows as CSV (header :data:`ROW_COLUMNS`, NaN as an empty cell, ±inf as ``inf`` /
    ``-inf`` (e.g. ``tt_early_m`` of a trial that had not reached TT's goal), booleans as
    ``true``/``false``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ROW_COLUMNS)
    for r in rows:
        w.writerow([_cell_text(r.get(k, "")) for k in ROW_COLUMNS])
    return buf.getvalue()


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a ``rows.csv`` as strings. Raises InputError when its header is not
    :data:`ROW_COLUMNS` or a key repeats."""
    path = Path(path)
    with path.open(newline="") as fh:
        rd = csv.DictReader(fh)
        if tuple(rd.fieldnames or ()) != ROW_COLUMNS:
            raise InputError(f"{path}: not a campaign rows file (columns differ from "
                             f"{', '.join(ROW_COLUMNS[:6])}, …)")
        rows = list(rd)
    keys = [r["key"] for r in rows]
    if len(set(keys)) != len(keys):
        raise InputError(f"{path}: a trial key appears twice")
    return rows


@dataclass(frozen=True, slots=True)
class CampaignResult:
    """The end of a campaign run: the folder, the trial counts and the files."""

    out: Path
    design: Design
    total: int
    ran: int
    skipped: int
    failed: int
    wall_s: float
    files: dict[str, str]


def check_out_dir(out: Path, design: Design, resume: bool) -> list[dict[str, str]]:
    """Check the results folder before any trial runs and return the rows already there
    (``resume``). Raises InputError when the folder holds another design's results (or
    something that is not a campaign), or holds this design's results without ``resume``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    manifest = out / MANIFEST
    if not manifest.exists():
        if out.exists() and any(out.iterdir()):
            raise InputError(f"--out {out}: not empty and holds no campaign ({MANIFEST}); "
                             f"choose another folder (nothing overwritten)")
        return []
    try:
        man = json.loads(manifest.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{manifest}: unreadable ({exc}); nothing overwritten") from None
    if man.get("design_digest") != design.digest():
        raise InputError(f"--out {out}: holds results of design {man.get('design')!r} "
                         f"(digest {man.get('design_digest')}), not of {design.name!r} "
                         f"(digest {design.digest()}); choose another folder (nothing "
                         f"overwritten)")
    rows = read_rows(out / ROWS_CSV) if (out / ROWS_CSV).exists() else []
    if not resume:
        raise InputError(f"--out {out}: already holds this design's campaign ({len(rows)} of "
                         f"{design.total_trials} trials); pass --resume to continue it")
    known = {t.key for t in design.schedule()}
    stray = [r["key"] for r in rows if r["key"] not in known]
    if stray:
        raise InputError(f"{out / ROWS_CSV}: rows with keys not in the design: {stray[:3]}")
    return rows


def _write_parquet(csv_path: Path, out: Path) -> str | None:
    try:
        import pandas as pd
        import pyarrow  # noqa: F401
    except ImportError:
        return None
    df = pd.read_csv(csv_path, keep_default_na=True, dtype={"error": str, "faults": str,
                                                          "log": str, "end": str})
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    write_bytes(out / ROWS_PARQUET, buf.getvalue())
    return str(out / ROWS_PARQUET)


def run_campaign(design: Design, out: str | Path, executor: Executor, resume: bool = False,
                 logs: str = "none",
                 progress: Callable[[int, int, int, float], None] | None = None,
                 retry_failed: bool = False) -> CampaignResult:
    """Run (or with ``resume`` continue) ``design`` into ``out``.

    Checks the folder first (:func:`check_out_dir`), writes ``campaign.json``,
    ``design.toml`` and ``config.toml``, then runs the keys that have no row yet in schedule
    order; each finished trial's row lands in ``rows.csv`` atomically. With
    ``retry_failed`` (and ``resume``) the failed rows are run again and replaced.
    ``progress(done, total, failed, elapsed_s)`` after each trial (``done`` counts rows
    already there). Raises InputError for a bad folder or ``logs`` mode before any trial.
    """
    out = Path(out)
    if logs not in LOG_MODES:
        raise InputError(f"--logs {logs!r}: must be one of {', '.join(LOG_MODES)}")
    have = check_out_dir(out, design, resume)
    if retry_failed:
        have = [r for r in have if r.get("status") != "failed"]
    schedule = design.schedule()
    rows: dict[str, dict[str, Any]] = {r["key"]: dict(r) for r in have}
    order_of = {t.key: t.order for t in schedule}
    todo = [t for t in schedule if t.key not in rows]
    digest = design.config_digest()
    out.mkdir(parents=True, exist_ok=True)
    man_path = out / MANIFEST
    man = json.loads(man_path.read_text()) if man_path.exists() else {
        "design": design.name, "design_digest": design.digest(), "config_digest": digest,
        "base_seed": design.base_seed, "trials": design.total_trials,
        "columns": list(ROW_COLUMNS), "runs": []}
    man["runs"].append({"started": datetime.now(UTC).isoformat(timespec="seconds"),
                        "tacplan_version": __version__, "git_revision": git_revision(),
                        "executor": executor.name, "workers": executor.workers,
                        "resumed": bool(have), "to_run": len(todo), "logs": logs})
    man["tacplan_version"] = __version__
    man["git_revision"] = man["runs"][-1]["git_revision"]
    write_text(out / "design.toml", design.to_toml())
    write_text(out / "config.toml", design.config_toml)
    write_text(man_path, json.dumps(man, indent=2))

    def log_path(t: ScheduledTrial) -> str | None:
        if logs == "all" or (logs == "sample" and t.replicate == 0):
            return str(out / "logs" / (t.key.replace("/", "__") + ".mcap"))
        return None

    jobs = [CampaignJob(t, design.laps, design.config_toml, digest, log_path(t)) for t in todo]
    t0 = time.perf_counter()
    failed = sum(1 for r in rows.values() if r.get("status") == "failed")
    ran = 0

    def flush() -> None:
        ordered = sorted(rows.values(), key=lambda r: order_of[r["key"]])
        write_text(out / ROWS_CSV, rows_csv_text(ordered))

    if not (out / ROWS_CSV).exists():
        flush()
    for row in executor.run(jobs):
        rows[row["key"]] = row
        ran += 1
        failed += row["status"] == "failed"
        flush()
        if progress is not None:
            progress(len(rows), len(schedule), failed, time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    files = {"manifest": str(man_path), "design": str(out / "design.toml"),
             "config": str(out / "config.toml"), "rows": str(out / ROWS_CSV)}
    pq = _write_parquet(out / ROWS_CSV, out)
    if pq is not None:
        files["parquet"] = pq
    man["runs"][-1].update(finished=datetime.now(UTC).isoformat(timespec="seconds"),
                           ran=ran, wall_s=round(wall, 3))
    man["complete"] = len(rows) == len(schedule)
    write_text(man_path, json.dumps(man, indent=2))
    return CampaignResult(out, design, len(schedule), ran, len(have), failed, wall, files)


def default_out_dir(design: Design) -> Path:
    """``out/campaign/<design name>``."""
    return Path("out") / "campaign" / design.name

