"""The worker side of a sweep: one run in, its CSV row and its files (as bytes) out.

A job carries everything the run needs and touches no file of the sweep folder, so it can run
in this process, in a spawned worker or on a Ray node that does not share the folder's file
system; the sweep's store (`sweep_store`) publishes what comes back. A run that raises is a
result too: a row with reached_goal False and reason "error: <type>: <message>", and a run.json
holding the error and its traceback.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import traceback
from pathlib import Path
from typing import Any, NamedTuple

from ..config import to_dict
from ..records import ERROR_PREFIX, RUN_JSON, SUMMARY_COLUMNS, summary_row
from ..terrain import Terrain
from ..provenance import provenance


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
    """The run's `EpisodeConfig` (kernel, retrain_every and the varied values set)."""
    terrain: Terrain
    varied: str = ""
    """The run's values of the sweep's `--vary` keys (`sweep.variant_label`)."""


class RunOutput(NamedTuple):
    """What a worker sends back: the run's CSV row and its files, to be published by the sweep."""

    run_id: str
    row: dict[str, Any]
    files: dict[str, bytes]
    error: str | None
    """None for a run that ran (whatever its outcome), else the reason of the failure."""


def execute_run(job: RunJob) -> RunOutput:
    """Run one episode and return its row and files; an exception becomes a failed run's output."""
    from . import episode
    from .feasibility import config_route_problem

    problem = config_route_problem(job.terrain, job.terrain.default_start, job.terrain.default_goal, job.config)
    if problem is not None:
        return unplayable_output(job, problem)
    try:
        result = episode.run_episode(job.terrain, job.config, job.seed)
        with tempfile.TemporaryDirectory(prefix="bipednav-run-") as tmp:
            run_dir = Path(tmp) / "run"
            episode.write_episode(result, run_dir)
            files = {p.name: p.read_bytes() for p in sorted(run_dir.iterdir()) if p.is_file()}
        row = summary_row(json.loads(files[RUN_JSON]))
        return RunOutput(job.run_id, row, files, None)
    except Exception as exc:  # a run that raises is data, not the end of the sweep
        return failed_output(job, exc)


def unplayable_output(job: RunJob, problem: str) -> RunOutput:
    """The output of a run refused before any work: no safe route joins its start and goal on
    the true map (`feasibility.route_problem`), outcome "no_route"."""
    row: dict[str, Any] = {c: None for c in SUMMARY_COLUMNS}
    row.update(kernel=job.kernel, terrain=job.terrain.name, seed=job.seed, backend=getattr(job.config, "backend", None),
               reached_goal=False, outcome="no_route", reason=problem, retrain_every_steps=job.retrain_every, steps=0)
    record = {"outcome": {"reached_goal": False, "category": "no_route", "reason": problem},
              "kernel": job.kernel, "terrain": {"name": job.terrain.name}, "seed": job.seed,
              "config": to_dict(job.config.resolved()), **provenance()}
    files = {RUN_JSON: (json.dumps(record, indent=2, default=str) + "\n").encode()}
    return RunOutput(job.run_id, row, files, None)


def failed_output(job: RunJob, exc: BaseException) -> RunOutput:
    """The output of a run that raised: reason "error: <type>: <first line of the message>"."""
    message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    reason = f"{ERROR_PREFIX} {type(exc).__name__}" + (f": {message}" if message else "")
    row: dict[str, Any] = {c: None for c in SUMMARY_COLUMNS}
    row.update(kernel=job.kernel, terrain=job.terrain.name, seed=job.seed,
               backend=getattr(job.config, "backend", None), reached_goal=False, outcome="error", reason=reason,
               retrain_every_steps=job.retrain_every)
    record = {
        "outcome": {"reached_goal": False, "category": "error", "reason": reason},
        "kernel": job.kernel, "terrain": {"name": job.terrain.name}, "seed": job.seed,
        "error": {"type": type(exc).__name__, "message": str(exc),
                  "traceback": "".join(traceback.format_exception(exc))},
        "config": to_dict(job.config.resolved()),
        **provenance(),
    }
    files = {RUN_JSON: (json.dumps(record, indent=2, default=str) + "\n").encode()}
    return RunOutput(job.run_id, row, files, reason)
