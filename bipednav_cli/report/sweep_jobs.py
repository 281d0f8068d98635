"""What a sweep set out to run (its sweep.json) against the runs that have records: an
interrupted sweep's report says how many runs it still lacks."""

from __future__ import annotations

import json
from pathlib import Path

from ..records import MANIFEST


def manifest_of(folder: Path) -> dict:
    """The sweep's sweep.json, or {} when it is missing or unreadable."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def planned_runs(folder: Path, protocol: str) -> list[str] | None:
    """The run ids a fixed-protocol sweep's sweep.json lists, None where it lists none or the
    protocol is the paper's (whose jobs are candidates: each (kernel, terrain) stops at the first
    cadence it reaches, so most are never meant to run)."""
    if protocol != "fixed":
        return None
    jobs = manifest_of(folder).get("jobs")
    if not isinstance(jobs, list):
        return None
    ids = [job.get("run_id") for job in jobs if isinstance(job, dict)]
    return [i for i in ids if isinstance(i, str)] or None


def run_count(n_runs: int, missing: int) -> str:
    """"N runs", or "N of M runs, K not run yet (...)" for a sweep that stopped early."""
    if not missing:
        return f"{n_runs} runs"
    return (f"{n_runs} of {n_runs + missing} runs, {missing} not run yet (the sweep stopped early: "
            "the same `bipednav benchmark` command with --resume runs them)")
