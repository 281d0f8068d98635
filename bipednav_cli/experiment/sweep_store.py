"""The sweep folder: what a sweep has recorded, published atomically, and what `--resume` finds.

Files in the sweep folder DIR (names in `bipednav_cli.records`):
- `sweep.json`: the manifest, written when the sweep starts: its arguments (kernels, terrains
  with a hash of each elevation grid, seeds, protocol, schedule, overrides, the merged base
  config) and the candidate job list; `--resume` refuses a DIR whose arguments differ;
- `runs/<kernel>__<terrain>__seed<k>[__r<cadence>]/`: the run's `run.json`, `epochs.csv` and
  `run.png` (`episode.write_episode`) plus `row.json` (its CSV row). A run's folder is written
  beside it under a hidden name and renamed into place, so it is either complete or absent; a
  run that raised has a folder too (`sweep_worker.failed_output`);
- `runs.csv`: every finished run's row (`records.RUN_COLUMNS`) in job order, rewritten
  atomically after each run;
- `cadences.csv`: one row per decided (kernel, terrain) (`records.CADENCE_COLUMNS`), rewritten
  atomically after each decision.
A run's folder is the truth: `open_sweep` rebuilds the finished rows from the folders (and drops
half-published ones), so a resumed sweep runs only the jobs without a folder.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, OutputError
from ..outputs import atomic_file, check_writable, write_json_atomic
from ..records import (CADENCE_COLUMNS, CADENCES_CSV, MANIFEST, ROW_JSON, RUN_COLUMNS, RUNS_CSV, RUNS_DIR,
                       RecordError, RunRow)
from ..provenance import provenance

if TYPE_CHECKING:
    from .sweep import Sweep
    from .sweep_worker import RunOutput

MANIFEST_VERSION = 1


def open_sweep(sweep: Sweep, out_dir: Path, *, resume: bool) -> dict[str, dict[str, Any]]:
    """Check `out_dir` for `sweep`; return the rows of the runs already in it, by run id.

    A new or empty folder is fine (nothing is written yet: the scheduler writes the manifest). A
    non-empty one needs `resume` and a manifest with the same arguments, or, under the fixed
    protocol, the same but for more seeds (the sweep is extended: its runs are kept and the
    manifest rewritten); its half-published run folders (hidden names) are removed.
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
    """Write `out_dir`/sweep.json (arguments and candidate jobs) unless it is there already with
    the same arguments (`open_sweep` lets only a sweep extended by more seeds differ: its first
    arguments and provenance are kept under `extended_from`)."""
    path = Path(out_dir) / MANIFEST
    earlier = None
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise OutputError(f"cannot read {path}: {exc}") from None
        if old.get("arguments") == _plain(sweep.identity()):
            return
        # Extended: the kept runs came from the sweep as it was first written.
        earlier = old.get("extended_from") or {k: old.get(k) for k in ("arguments", "versions", "git_revision", "host")}
    write_json_atomic(path, {
        "version": MANIFEST_VERSION,
        "arguments": sweep.identity(),
        "config_file": sweep.spec.config_file,
        "paper_schedule_note": ("paper protocol: each (kernel, terrain) runs a prefix of its cadence levels; "
                                "jobs lists every candidate") if sweep.protocol.adaptive else None,
        "jobs": [{"run_id": j.run_id, "kernel": j.kernel, "terrain": j.terrain_name, "seed": j.seed,
                  "retrain_every_steps": j.retrain_every} for j in sweep.candidate_jobs()],
        **provenance(),
        **({"extended_from": earlier} if earlier is not None else {}),
    })


def publish_run(out_dir: Path, output: RunOutput, row: dict[str, Any]) -> None:
    """Write runs/<run_id>/ with the run's files and its `row` (row.json), complete or not at all."""
    runs = Path(out_dir) / RUNS_DIR
    runs.mkdir(parents=True, exist_ok=True)
    target = runs / output.run_id
    stage = Path(tempfile.mkdtemp(prefix=f".{output.run_id}.partial-", dir=runs))
    try:
        for name, data in output.files.items():
            (stage / name).write_bytes(data)
        (stage / ROW_JSON).write_text(json.dumps(row, indent=2, default=str) + "\n")
        os.chmod(stage, 0o755)
        # A rename of a folder is atomic: the run's folder is complete or absent.
        os.rename(stage, target)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_runs(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """Rewrite runs.csv (`RUN_COLUMNS`) with `rows`, in the order given (the job order)."""
    _write_csv(Path(out_dir) / RUNS_CSV, rows, RUN_COLUMNS)


def write_cadences(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """Rewrite cadences.csv (`CADENCE_COLUMNS`) with one row per decided (kernel, terrain)."""
    _write_csv(Path(out_dir) / CADENCES_CSV, rows, CADENCE_COLUMNS)


def _plain(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=str))


def _check_same(theirs: dict[str, Any], ours: dict[str, Any], out_dir: Path) -> None:
    differ = [k for k in ours if theirs.get(k) != ours[k]] + [k for k in theirs if k not in ours]
    # More seeds extend a fixed sweep: every run in it is one the new sweep has too (the fixed
    # protocol reads no required successes).
    if "seeds" in differ and set(differ) <= {"seeds", "required_successes"} and ours.get("protocol") == "fixed" \
            and isinstance(theirs.get("seeds"), int) and ours["seeds"] > theirs["seeds"]:
        return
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
        row_file = entry / ROW_JSON
        if entry.is_dir() and row_file.is_file():
            try:
                row = json.loads(row_file.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise OutputError(f"cannot read {row_file}: {exc}; remove its run folder to run it again") from None
            problem = _row_problem(row, entry.name)
            if problem is not None:
                raise OutputError(f"{row_file} is not this run's row ({problem}); remove its run folder to run it again")
            rows[entry.name] = row
    return rows


def _row_problem(row: Any, run_id: str) -> str | None:
    """Why `row` (a row.json's content) is not the row of the run `run_id`, or None if it is."""
    if not isinstance(row, dict):
        return f"a JSON {type(row).__name__}, not an object"
    if row.get("run_id") != run_id:
        return f"its run_id is {row.get('run_id')!r}"
    try:
        RunRow.from_csv(row)
    except RecordError as exc:
        return str(exc)
    return None


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_file(path) as tmp:
        tmp.write_text(buf.getvalue())
