"""The benchmark sweep: episodes over kernels x terrains x seeds, each recorded the moment it ends.

Protocols (registry `PROTOCOLS`):
- "fixed": every (kernel, terrain, seed k), k = 0 .. seeds - 1, once, at the configured
  `retrain_every`.
- "paper": the paper's retraining protocol (Sec. V, Table I). Per (kernel, terrain), run the
  seeds at the cadences of `PAPER_SCHEDULE` = 40, 30, 20, 15, 10, 5 steps between retrains,
  one level after another, each level with every seed, and stop at the first level where at
  least r = min(3, seeds) runs reach the goal: that level's cadence is the one "reached" (the
  paper's "retrain every # steps"). A group that never gets there is recorded as not reached.
  Every attempt is a run with its own record.

Outputs in the sweep folder DIR:
- `sweep.json`: the manifest, written when the sweep starts: its arguments (kernels, terrains
  with a hash of each elevation grid, seeds, protocol, schedule, overrides, the merged base
  config) and the candidate job list; `--resume` refuses a DIR whose arguments differ;
- `runs/<kernel>__<terrain>__seed<k>[__r<cadence>]/`: the run's `run.json`, `epochs.csv` and
  `run.png` (`episode.write_episode`) plus `row.json` (its CSV row). A run's folder is written
  beside it under a hidden name and renamed into place, so it is either complete or absent; a
  run that raises gets a folder too, with `run.json` holding the error and its traceback, and a
  row with reached_goal False and reason "error: <type>: <message>";
- `runs.csv`: every finished run's row (`RUN_COLUMNS`: `run_id`, `protocol`, then
  `episode.SUMMARY_COLUMNS`) in job order, rewritten atomically after each run;
- `cadences.csv`: one row per decided (kernel, terrain) (`CADENCE_COLUMNS`), rewritten
  atomically after each decision.
A run's folder is the truth: `--resume` rebuilds runs.csv from the folders and runs only the
jobs without one, each exactly once. Job order and records do not depend on the executor, the
number of workers or the completion order.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import os
import shutil
import tempfile
import traceback
from pathlib import Path
from typing import Any, Callable, NamedTuple

from ..config import merge, to_dict
from ..errors import ConfigError, OutputError
from ..outputs import atomic_file, check_writable, write_json_atomic
from ..registry import Registry
from ..terrain import Terrain, load_named
from .provenance import provenance

PAPER_SCHEDULE = (40, 30, 20, 15, 10, 5)
"""Steps between retrains tried by the paper protocol, in order (more frequent each level)."""
REQUIRED_SUCCESSES = 3
"""Runs that must reach the goal at one cadence (the paper's "three successful runs")."""
MANIFEST = "sweep.json"
RUNS_CSV = "runs.csv"
CADENCES_CSV = "cadences.csv"
RUNS_DIR = "runs"
ROW_FILE = "row.json"
MANIFEST_VERSION = 1

CADENCE_COLUMNS = ("kernel", "terrain", "protocol", "reached", "retrain_every_steps", "successes",
                   "runs_at_cadence", "required_successes", "levels_tried", "attempts")
"""cadences.csv: `retrain_every_steps` is the cadence reached (paper, when `reached`), the last
one tried (paper, not reached) or the configured one (fixed); `successes` and
`runs_at_cadence` count that level's runs; `attempts` every run of the group."""


@dataclasses.dataclass(frozen=True)
class SweepProtocol:
    """How a (kernel, terrain) group walks its cadence levels."""

    name: str
    description: str
    adaptive: bool
    """True: levels from the schedule until one has enough successes (run ids carry __r<cadence>);
    False: one level at the configured retrain_every."""


PROTOCOLS: Registry[SweepProtocol] = Registry("protocol")
PROTOCOLS.register("fixed", SweepProtocol("fixed", "each (kernel, terrain, seed) once at the configured retrain_every", False))
PROTOCOLS.register("paper", SweepProtocol("paper", "retrain more often, level by level, until three runs reach the goal", True))


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """The arguments of a sweep (what `bipednav benchmark` was asked)."""

    kernels: tuple[str, ...]
    terrains: tuple[str, ...]
    seeds: int = 3
    protocol: str = "fixed"
    schedule: tuple[int, ...] = PAPER_SCHEDULE
    overrides: tuple[str, ...] = ()
    config_file: str | None = None


@dataclasses.dataclass(frozen=True)
class RunJob:
    """One episode to run: everything a worker needs, with no file access (Ray nodes included)."""

    run_id: str
    kernel: str
    terrain_name: str
    seed: int
    retrain_every: int
    level: int
    """Index of the cadence level (0 for the fixed protocol)."""
    config: Any
    """The run's `EpisodeConfig` (kernel and retrain_every set)."""
    terrain: Terrain


class RunOutput(NamedTuple):
    """What a worker sends back: the run's CSV row and its files, to be published by the sweep."""

    run_id: str
    row: dict[str, Any]
    files: dict[str, bytes]
    error: str | None
    """None for a run that ran (whatever its outcome), else the reason of the failure."""


class GroupOutcome(NamedTuple):
    """The decision of one (kernel, terrain) group: one row of cadences.csv."""

    kernel: str
    terrain: str
    protocol: str
    reached: bool
    retrain_every_steps: int
    successes: int
    runs_at_cadence: int
    required_successes: int
    levels_tried: int
    attempts: int


@dataclasses.dataclass(frozen=True)
class Scheduled:
    """Event: the sweep now knows `total` runs, `done` of them finished (resumed ones included)."""

    total: int
    done: int


@dataclasses.dataclass(frozen=True)
class RunFinished:
    """Event: run `run_id` ended and is on disk (`resumed`: found on disk from an earlier sweep)."""

    run_id: str
    row: dict[str, Any]
    done: int
    total: int
    resumed: bool = False


@dataclasses.dataclass(frozen=True)
class GroupDecided:
    """Event: a (kernel, terrain) group is done."""

    outcome: GroupOutcome


class SweepSummary(NamedTuple):
    """What a sweep did."""

    out_dir: Path
    total: int
    ran: int
    """Runs executed by this call (resumed ones excluded)."""
    resumed: int
    reached_goal: int
    errors: int
    groups: list[GroupOutcome]


class Sweep:
    """A validated sweep: the base config, the loaded terrains and the job naming."""

    def __init__(self, spec: SweepSpec) -> None:
        from ..gp.kernels import KERNELS
        from .episode import EpisodeConfig

        if spec.seeds < 1:
            raise ConfigError("--seeds must be at least 1")
        if not spec.kernels:
            raise ConfigError("no kernel to run")
        if not spec.terrains:
            raise ConfigError("no terrain to run")
        for k in spec.kernels:
            KERNELS.get(k)
        self.protocol = PROTOCOLS.get(spec.protocol)
        if self.protocol.adaptive and (not spec.schedule or any(int(c) < 1 for c in spec.schedule)):
            raise ConfigError("the paper protocol's schedule must be cadences of at least 1 step")
        self.spec = spec
        config_file = Path(spec.config_file) if spec.config_file else None
        self.base_config = merge(EpisodeConfig(), config_file, list(spec.overrides))
        self.terrains: dict[str, Terrain] = {name: load_named(name) for name in spec.terrains}
        self.required_successes = min(REQUIRED_SUCCESSES, spec.seeds)
        self.cadences: tuple[int, ...] = (tuple(int(c) for c in spec.schedule) if self.protocol.adaptive
                                          else (self.base_config.retrain_every,))

    def identity(self) -> dict[str, Any]:
        """The arguments that define the sweep's records: resuming needs exactly these."""
        return {
            "kernels": list(self.spec.kernels),
            "terrains": {name: _terrain_hash(t) for name, t in self.terrains.items()},
            "seeds": self.spec.seeds,
            "protocol": self.protocol.name,
            "cadences": list(self.cadences),
            "required_successes": self.required_successes,
            "overrides": list(self.spec.overrides),
            "config": to_dict(self.base_config),
        }

    def job(self, kernel: str, terrain: str, seed: int, level: int) -> RunJob:
        """The job of `kernel` on `terrain` with `seed` at cadence level `level`."""
        cadence = self.cadences[level]
        run_id = f"{kernel}__{terrain}__seed{seed}" + (f"__r{cadence}" if self.protocol.adaptive else "")
        config = dataclasses.replace(self.base_config, gp=dataclasses.replace(self.base_config.gp, kernel=kernel),
                                     retrain_every=cadence)
        return RunJob(run_id, kernel, terrain, seed, cadence, level, config, self.terrains[terrain])

    def candidate_jobs(self) -> list[RunJob]:
        """Every job the sweep may run, in job order (kernel, terrain, level, seed)."""
        return [self.job(k, t, s, lv) for k in self.spec.kernels for t in self.spec.terrains
                for lv in range(len(self.cadences)) for s in range(self.spec.seeds)]


def _terrain_hash(terrain: Terrain) -> str:
    return hashlib.sha256(terrain.elevation_m.tobytes()).hexdigest()[:16]


def run_columns() -> tuple[str, ...]:
    """Columns of runs.csv: `run_id`, `protocol`, then `episode.SUMMARY_COLUMNS`."""
    from .episode import SUMMARY_COLUMNS

    return ("run_id", "protocol", *SUMMARY_COLUMNS)


# ---------------------------------------------------------------------------------------------
# The worker side: one run, its files as bytes (a Ray node may not share DIR's file system).


def execute_run(job: RunJob) -> RunOutput:
    """Run one episode and return its row and files; an exception becomes a failed run's output."""
    from . import episode

    try:
        result = episode.run_episode(job.terrain, job.config, job.seed)
        with tempfile.TemporaryDirectory(prefix="bipednav-run-") as tmp:
            run_dir = Path(tmp) / "run"
            episode.write_episode(result, run_dir)
            files = {p.name: p.read_bytes() for p in sorted(run_dir.iterdir()) if p.is_file()}
        row = episode.summary_row(json.loads(files["run.json"]))
        return RunOutput(job.run_id, row, files, None)
    except Exception as exc:  # a run that raises is data, not the end of the sweep
        return failed_output(job, exc)


def failed_output(job: RunJob, exc: BaseException) -> RunOutput:
    """The output of a run that raised: reason "error: <type>: <first line of the message>"."""
    from .episode import SUMMARY_COLUMNS

    message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    reason = f"error: {type(exc).__name__}" + (f": {message}" if message else "")
    row: dict[str, Any] = {c: None for c in SUMMARY_COLUMNS}
    row.update(kernel=job.kernel, terrain=job.terrain_name, seed=job.seed,
               backend=getattr(job.config, "backend", None), reached_goal=False, reason=reason,
               retrain_every_steps=job.retrain_every)
    record = {
        "outcome": {"reached_goal": False, "reason": reason},
        "kernel": job.kernel, "terrain": {"name": job.terrain_name}, "seed": job.seed,
        "error": {"type": type(exc).__name__, "message": str(exc),
                  "traceback": "".join(traceback.format_exception(exc))},
        "config": to_dict(job.config),
        **provenance(),
    }
    files = {"run.json": (json.dumps(record, indent=2, default=str) + "\n").encode()}
    return RunOutput(job.run_id, row, files, reason)


# ---------------------------------------------------------------------------------------------
# The sweep folder.


def open_sweep(sweep: Sweep, out_dir: Path, *, resume: bool) -> dict[str, dict[str, Any]]:
    """Check `out_dir` for `sweep`; return the rows of the runs already in it, by run id.

    A new or empty folder is fine (nothing is written yet: `run_sweep` writes the manifest). A
    non-empty one needs `resume` and a manifest with the same arguments; its half-published run
    folders (hidden names) are removed.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir} exists and is not a folder")
    manifest_path = out_dir / MANIFEST
    nonempty = out_dir.is_dir() and any(out_dir.iterdir())
    if nonempty and not resume:
        raise OutputError(f"{out_dir} is not empty; add --resume to continue the sweep in it, or choose a new --out")
    if nonempty:
        if not manifest_path.is_file():
            raise OutputError(f"{out_dir} holds no {MANIFEST}: it is not a sweep folder, choose a new --out")
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise OutputError(f"cannot read {manifest_path}: {exc}") from None
        _check_same(manifest.get("arguments", {}), _plain(sweep.identity()), out_dir)
        return _load_rows(out_dir)
    check_writable(out_dir)
    return {}


def write_manifest(sweep: Sweep, out_dir: Path) -> None:
    """Write `out_dir`/sweep.json (arguments and candidate jobs) unless it is there already."""
    path = Path(out_dir) / MANIFEST
    if path.is_file():
        return
    write_json_atomic(path, {
        "version": MANIFEST_VERSION,
        "arguments": sweep.identity(),
        "config_file": sweep.spec.config_file,
        "paper_schedule_note": ("paper protocol: each (kernel, terrain) runs a prefix of its cadence levels; "
                                "jobs lists every candidate") if sweep.protocol.adaptive else None,
        "jobs": [{"run_id": j.run_id, "kernel": j.kernel, "terrain": j.terrain_name, "seed": j.seed,
                  "retrain_every_steps": j.retrain_every} for j in sweep.candidate_jobs()],
        **provenance(),
    })


def _plain(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=str))


def _check_same(theirs: dict[str, Any], ours: dict[str, Any], out_dir: Path) -> None:
    differ = [k for k in ours if theirs.get(k) != ours[k]] + [k for k in theirs if k not in ours]
    if differ:
        first = differ[0]
        detail = ("the config differs" if first == "config" else
                  f"{first}: {theirs.get(first)!r} there, {ours.get(first)!r} now")
        raise ConfigError(f"{out_dir} holds a sweep with other arguments ({', '.join(differ)}; {detail}); "
                          "resume with the same arguments or choose a new --out")


def _load_rows(out_dir: Path) -> dict[str, dict[str, Any]]:
    runs = out_dir / RUNS_DIR
    rows: dict[str, dict[str, Any]] = {}
    if not runs.is_dir():
        return rows
    for entry in sorted(runs.iterdir()):
        if entry.name.startswith("."):
            shutil.rmtree(entry, ignore_errors=True)
            continue
        row_file = entry / ROW_FILE
        if entry.is_dir() and row_file.is_file():
            rows[entry.name] = json.loads(row_file.read_text())
    return rows


def _publish(out_dir: Path, output: RunOutput, row: dict[str, Any]) -> None:
    runs = out_dir / RUNS_DIR
    runs.mkdir(parents=True, exist_ok=True)
    target = runs / output.run_id
    stage = Path(tempfile.mkdtemp(prefix=f".{output.run_id}.partial-", dir=runs))
    try:
        for name, data in output.files.items():
            (stage / name).write_bytes(data)
        (stage / ROW_FILE).write_text(json.dumps(row, indent=2, default=str) + "\n")
        os.chmod(stage, 0o755)
        # A rename of a folder is atomic: the run's folder is complete or absent.
        os.rename(stage, target)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_file(path) as tmp:
        tmp.write_text(buf.getvalue())


# ---------------------------------------------------------------------------------------------
# The driver.


def run_sweep(sweep: Sweep, out_dir: Path, executor, done_rows: dict[str, dict[str, Any]], *,
              on_event: Callable[[Any], None] | None = None,
              job_fn: Callable[[RunJob], RunOutput] = execute_run) -> SweepSummary:
    """Run every missing job of `sweep` on `executor`, recording each as it ends (module docstring).

    `done_rows` are the runs already in `out_dir` (`open_sweep`); they are reported as resumed
    and not run again. `on_event` hears `Scheduled`, `RunFinished` and `GroupDecided`; an
    exception it raises (a KeyboardInterrupt) stops the sweep with every finished run on disk.
    """
    out_dir = Path(out_dir)
    emit = on_event or (lambda event: None)
    spec, protocol = sweep.spec, sweep.protocol
    columns = run_columns()
    rows: dict[str, dict[str, Any]] = {}
    order: dict[str, tuple[int, ...]] = {}
    group_of: dict[str, tuple[str, str]] = {}
    level = {(k, t): 0 for k in spec.kernels for t in spec.terrains}
    waiting: dict[tuple[str, str], set[str]] = {g: set() for g in level}
    attempts = {g: 0 for g in level}
    outcomes: dict[tuple[str, str], GroupOutcome] = {}
    counts = {"total": 0, "done": 0, "ran": 0, "resumed": 0}
    write_manifest(sweep, out_dir)

    def save_tables() -> None:
        ordered = sorted(rows, key=order.__getitem__)
        _write_csv(out_dir / RUNS_CSV, [rows[r] for r in ordered], columns)

    def save_cadences() -> None:
        decided = [outcomes[g] for g in level if g in outcomes]
        _write_csv(out_dir / CADENCES_CSV, [o._asdict() for o in decided], CADENCE_COLUMNS)

    def decide(g: tuple[str, str]) -> bool:
        """Close the group's current level; True if the group is done."""
        k, t = g
        lv = level[g]
        ids = [sweep.job(k, t, s, lv).run_id for s in range(spec.seeds)]
        successes = sum(1 for r in ids if _truthy(rows[r].get("reached_goal")))
        enough = successes >= sweep.required_successes
        if protocol.adaptive and not enough and lv + 1 < len(sweep.cadences):
            level[g] = lv + 1
            return False
        outcomes[g] = GroupOutcome(k, t, protocol.name, enough, sweep.cadences[lv], successes, len(ids),
                                   sweep.required_successes, lv + 1, attempts[g])
        save_cadences()
        emit(GroupDecided(outcomes[g]))
        return True

    def start_level(g: tuple[str, str]) -> None:
        k, t = g
        ki, ti = spec.kernels.index(k), spec.terrains.index(t)
        while True:
            lv = level[g]
            jobs = [sweep.job(k, t, s, lv) for s in range(spec.seeds)]
            resumed = []
            for j in jobs:
                order[j.run_id] = (ki, ti, lv, j.seed)
                group_of[j.run_id] = g
                attempts[g] += 1
                if j.run_id in done_rows:
                    rows[j.run_id] = done_rows[j.run_id]
                    resumed.append(j.run_id)
                else:
                    waiting[g].add(j.run_id)
                    executor.submit(job_fn, j)
            counts["total"] += len(jobs)
            counts["done"] += len(resumed)
            counts["resumed"] += len(resumed)
            if resumed:
                save_tables()
            emit(Scheduled(counts["total"], counts["done"]))
            for r in resumed:
                emit(RunFinished(r, rows[r], counts["done"], counts["total"], resumed=True))
            if waiting[g] or decide(g):
                return

    for g in level:
        start_level(g)
    while executor.pending():
        job, output = executor.next_done()
        row = {"run_id": output.run_id, "protocol": protocol.name, **output.row}
        _publish(out_dir, output, row)
        rows[output.run_id] = row
        save_tables()
        counts["done"] += 1
        counts["ran"] += 1
        emit(RunFinished(output.run_id, row, counts["done"], counts["total"]))
        g = group_of[output.run_id]
        waiting[g].discard(output.run_id)
        if not waiting[g] and not decide(g):
            start_level(g)

    final = list(rows.values())
    return SweepSummary(out_dir, counts["total"], counts["ran"], counts["resumed"],
                        sum(1 for r in final if _truthy(r.get("reached_goal"))),
                        sum(1 for r in final if str(r.get("reason") or "").startswith("error:")),
                        [outcomes[g] for g in level if g in outcomes])


def _truthy(value: Any) -> bool:
    return value is True or (isinstance(value, str) and value.strip().lower() == "true")


def sweep_terrains(names: list[str] | None) -> tuple[str, ...]:
    """The terrain names of `--terrain`: none -> the embedded ones; "all" -> every named terrain."""
    from ..terrain.registry import EMBEDDED_TERRAINS, available

    if not names:
        return tuple(EMBEDDED_TERRAINS)
    if "all" in names:
        return tuple(available())
    return tuple(dict.fromkeys(names))


def sweep_kernels(names: list[str] | None) -> tuple[str, ...]:
    """The kernels of `--kernel`: none or "all" -> every registered kernel, in registry order."""
    from ..gp.kernels import KERNELS

    if not names or "all" in names:
        return tuple(KERNELS.names())
    for name in names:
        KERNELS.get(name)
    return tuple(dict.fromkeys(names))
