"""benchmarks/bench_revisions.py compares records with the timings, and only the timings, left out."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_revisions  # noqa: E402


def write_run(folder: Path, *, seconds: float, steps: int, revision: str) -> Path:
    folder.mkdir()
    run = {"outcome": {"reached_goal": True}, "steps": steps, "total_time_s": seconds, "git_revision": revision,
           "timings": {"fit_s": seconds}, "terrain": {"name": "t", "source": str(folder / "t.npy")},
           "metrics": {"path_error_m2": 1e-4, "total_time_s": seconds},
           "epochs": [{"epoch": 0, "fit_time_s": seconds, "n_train": 510}]}
    (folder / "run.json").write_text(json.dumps(run))
    (folder / "epochs.csv").write_text(f"epoch,n_train,fit_time_s,global_plan_s\n0,510,{seconds},{seconds / 2}\n")
    return folder


def test_records_agree_apart_from_timings_paths_and_revision(tmp_path):
    base = write_run(tmp_path / "base", seconds=3.0, steps=118, revision="abc")
    head = write_run(tmp_path / "head", seconds=2.0, steps=118, revision="def")
    other = write_run(tmp_path / "other", seconds=3.0, steps=119, revision="abc")
    assert bench_revisions.record(base) == bench_revisions.record(head)
    assert bench_revisions.record(base) != bench_revisions.record(other)
    run, epochs = bench_revisions.record(base)
    assert epochs == [{"epoch": "0", "n_train": "510"}]
    assert run["epochs"] == [{"epoch": 0, "n_train": 510}] and "total_time_s" not in run["metrics"]


def test_an_unknown_base_revision_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        bench_revisions.main(["--base", "no-such-revision-xyz"])
    assert exc.value.code == 2
    assert "unknown revision 'no-such-revision-xyz'" in capsys.readouterr().err
