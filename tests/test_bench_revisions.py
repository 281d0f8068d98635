"""benchmarks/bench_revisions.py compares records with the timings, and only the timings, left out."""

from __future__ import annotations

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_revisions.py"
_SPEC = importlib.util.spec_from_file_location("bench_revisions", _SCRIPT)
bench_revisions = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench_revisions)


def write_run(folder: Path, *, seconds: float, steps: int, revision: str, step_s: float = 0.4) -> Path:
    folder.mkdir()
    run = {"outcome": {"reached_goal": True}, "steps": steps, "total_time_s": seconds, "git_revision": revision,
           "timings": {"fit_s": seconds}, "terrain": {"name": "t", "source": str(folder / "t.npy")},
           "metrics": {"path_error_m2": 1e-4, "total_time_s": seconds},
           "executed": [{"index": 0, "duration_s": step_s, "achieved_apex_velocity_m_s": [0.3, 0.0]}],
           "epochs": [{"epoch": 0, "fit_time_s": seconds, "n_train": 510}]}
    (folder / "run.json").write_text(json.dumps(run))
    (folder / "epochs.csv").write_text(f"epoch,n_train,fit_time_s,global_plan_s\n0,510,{seconds},{seconds / 2}\n")
    return folder


def test_records_agree_apart_from_timings_paths_and_revision(tmp_path):
    base = write_run(tmp_path / "base", seconds=3.0, steps=118, revision="abc")
    head = write_run(tmp_path / "head", seconds=2.0, steps=118, revision="def")
    other = write_run(tmp_path / "other", seconds=3.0, steps=119, revision="abc")
    slower_step = write_run(tmp_path / "slower-step", seconds=3.0, steps=118, revision="abc", step_s=0.41)
    assert bench_revisions.record(base) == bench_revisions.record(head)
    assert bench_revisions.record(base) != bench_revisions.record(other)
    # a simulated duration is part of the record, not a timing
    assert bench_revisions.record(base) != bench_revisions.record(slower_step)
    run, epochs = bench_revisions.record(base)
    assert epochs == [{"epoch": "0", "n_train": "510"}]
    assert run["epochs"] == [{"epoch": 0, "n_train": 510}] and "total_time_s" not in run["metrics"]


@pytest.mark.skipif(subprocess.run(["git", "-C", str(_SCRIPT.parent), "rev-parse", "HEAD"],
                                    capture_output=True).returncode != 0, reason="not a git checkout")
def test_an_unknown_base_revision_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        bench_revisions.main(["--base", "no-such-revision-xyz"])
    assert exc.value.code == 2
    assert "unknown revision 'no-such-revision-xyz'" in capsys.readouterr().err
