"""`bipednav benchmark`: records, resume, failed runs, executors, killed sweeps and CLI errors.

The real episodes run with a tiny config (few GP iterations, a 20-step budget, planners bound
by iterations, not wall time, so that the records do not depend on machine load)."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cli_helpers import run_cli

from bipednav_cli import records
from bipednav_cli.commands.app import main
from bipednav_cli.experiment import episode, sweep_worker
from bipednav_cli.experiment.executors import InProcessExecutor
from bipednav_cli.experiment.sweep import Sweep, SweepSpec
from bipednav_cli.experiment.sweep_scheduler import RunFinished, run_sweep
from bipednav_cli.experiment.sweep_store import open_sweep
from bipednav_cli.experiment.sweep_worker import RunOutput

TINY = ("gp.iterations_initial=30", "gp.iterations_retrain=5", "max_steps=20", "retrain_every=10",
        "sampling.samples=200", "model_error=zero", "global_planner.search.iterations=600",
        "global_planner.search.time_budget_s=1000", "local_planner.search.iterations=600",
        "local_planner.search.time_budget_s=1000")
SETS = [arg for pair in TINY for arg in ("--set", pair)]
BASE = ["benchmark", "--kernel", "rbf", "--terrain", "hills", "--seeds", "2"]
TIMING_COLUMNS = ["total_time_s", "fit_time_s", "predict_time_s"]
NOT_RECORDS = {"timings", "versions", "git_revision", "host"}


def _invoke(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
        raise SystemExit(0)
    return exc.value.code or 0


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "base"
    assert _invoke(BASE + ["--jobs", "1", "--out", str(out)] + SETS) == 0
    return out


def _rows(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "runs.csv").drop(columns=TIMING_COLUMNS)


def _strip(obj):
    """A record without its timings and provenance, NaN as None (NaN != NaN)."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in NOT_RECORDS and not k.endswith("_s")}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    if isinstance(obj, float) and math.isnan(obj):
        return None
    return obj


def _records(folder: Path) -> dict[str, dict]:
    return {d.name: _strip(json.loads((d / "run.json").read_text())) for d in sorted((folder / "runs").iterdir())}


def test_tiny_sweep_writes_one_row_and_one_record_per_run(baseline):
    rows = pd.read_csv(baseline / "runs.csv")
    assert list(rows["run_id"]) == ["rbf__hills__seed0", "rbf__hills__seed1"]
    assert list(rows.columns) == list(records.RUN_COLUMNS) == ["run_id", "protocol", "varied", *records.SUMMARY_COLUMNS]
    assert set(rows["kernel"]) == {"rbf"} and set(rows["terrain"]) == {"hills"} and list(rows["seed"]) == [0, 1]
    assert set(rows["retrain_every_steps"]) == {10} and (rows["steps"] <= 20).all()
    for run_id in rows["run_id"]:
        folder = baseline / "runs" / run_id
        assert sorted(p.name for p in folder.iterdir()) == ["epochs.csv", "row.json", "run.json", "run.png"]
        record = json.loads((folder / "run.json").read_text())
        assert record["kernel"] == "rbf" and record["config"]["retrain_every"] == 10
        assert records.summary_row(record)["reason"] == rows.set_index("run_id").loc[run_id, "reason"]
    manifest = json.loads((baseline / "sweep.json").read_text())
    assert manifest["arguments"]["kernels"] == ["rbf"] and manifest["arguments"]["seeds"] == 2
    assert [j["run_id"] for j in manifest["jobs"]] == list(rows["run_id"])
    cadences = pd.read_csv(baseline / "cadences.csv")
    assert len(cadences) == 1 and cadences.loc[0, "retrain_every_steps"] == 10
    assert not [p for p in baseline.rglob(".*")], "no half-written file is left"


def test_report_formats_hold_the_kernel_rows_and_the_paper_column(baseline, tmp_path, capsys):
    code, out, err = run_cli(["report", str(baseline)], capsys)
    assert code == 0, err
    assert "RBF (ours)" in out and "RBF (paper)" in out and "avg error (env), sum over cells [m]" in out
    assert "49.61" in out and "Runs that reached the goal" in out
    assert (baseline / "fig9.png").read_bytes()[:4] == b"\x89PNG"
    code, _, err = run_cli(["report", str(baseline), "--format", "csv", "--out", str(tmp_path / "t.csv")], capsys)
    assert code == 0, err
    table = pd.read_csv(tmp_path / "t.csv")
    env = table[(table["table"] == "kernel_table") & (table["scope"] == "overall") & (table["metric"] == "env_error_sum_m")]
    assert list(env["kernel"]) == ["rbf"] and env["paper"].iloc[0] == pytest.approx(49.61)
    assert (tmp_path / "t_fig9.png").is_file()
    code, _, err = run_cli(["report", str(baseline), "--format", "latex", "--out", str(tmp_path / "t.tex")], capsys)
    tex = (tmp_path / "t.tex").read_text()
    assert code == 0 and r"\begin{tabular}" in tex and "RBF (paper)" in tex and "retrain every" in tex


def test_the_report_of_a_sweep_that_stopped_early_says_how_many_runs_it_lacks(baseline, tmp_path, capsys):
    code, out, err = run_cli(["report", str(baseline)], capsys)
    assert code == 0 and "protocol: fixed; 2 runs;" in out and "not run yet" not in out + err
    out_dir = tmp_path / "stopped"
    shutil.copytree(baseline, out_dir)
    (out_dir / "runs.csv").unlink()
    shutil.rmtree(out_dir / "runs" / "rbf__hills__seed1")
    lacks = "1 of 2 runs, 1 not run yet (the sweep stopped early: the same `bipednav benchmark` command with --resume runs them)"
    code, out, err = run_cli(["report", str(out_dir)], capsys)
    assert code == 0 and f"protocol: fixed; {lacks};" in out
    assert f"note: {out_dir} holds {lacks}" in err
    code, _, err = run_cli(["report", str(out_dir), "--format", "html", "--out", str(tmp_path / "r.html")], capsys)
    assert code == 0 and lacks in (tmp_path / "r.html").read_text()


def test_interrupted_sweep_resumes_each_missing_run_once(baseline, tmp_path, capsys):
    out = tmp_path / "cut"
    spec = SweepSpec(kernels=("rbf",), terrains=("hills",), seeds=2, overrides=TINY)
    sw = Sweep(spec)
    done = open_sweep(sw, out, resume=False)

    def stop_after_first(event):
        if isinstance(event, RunFinished):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, out, InProcessExecutor(), done, on_event=stop_after_first)
    assert list(pd.read_csv(out / "runs.csv")["run_id"]) == ["rbf__hills__seed0"]
    first = (out / "runs" / "rbf__hills__seed0" / "run.json").stat()

    # Resume through the CLI on a process pool: the job count must not change the records.
    code, stdout, err = run_cli(BASE + ["--jobs", "2", "--resume", "--out", str(out)] + SETS, capsys)
    assert code == 0, err
    assert "2 runs (1 run now, 1 resumed)" in stdout
    again = (out / "runs" / "rbf__hills__seed0" / "run.json").stat()
    assert (again.st_ino, again.st_mtime_ns) == (first.st_ino, first.st_mtime_ns)
    pd.testing.assert_frame_equal(_rows(out), _rows(baseline))
    assert _records(out) == _records(baseline)

    code, stdout, _ = run_cli(BASE + ["--jobs", "1", "--resume", "--out", str(out)] + SETS, capsys)
    assert code == 0 and "2 runs (0 run now, 2 resumed)" in stdout


def test_a_resumed_sweep_logs_one_line_a_run_against_the_whole_total_and_no_bar(tmp_path, capsys):
    out = tmp_path / "two-terrains"
    sw = Sweep(SweepSpec(kernels=("rbf",), terrains=("hills", "rolling"), seeds=1, overrides=TINY))

    def stop_after_first(event):
        if isinstance(event, RunFinished):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, out, InProcessExecutor(), open_sweep(sw, out, resume=False), on_event=stop_after_first)
    argv = ["benchmark", "--kernel", "rbf", "--terrain", "hills", "--terrain", "rolling", "--seeds", "1",
            "--jobs", "1", "--resume", "--out", str(out)] + SETS
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0 and "2 runs (1 run now, 1 resumed)" in stdout, err
    lines = err.strip().splitlines()
    assert lines[0] == "[1/2] resumed rbf__hills__seed0: step budget of 20 steps ran out"
    assert lines[1].startswith("[2/2] rbf__rolling__seed0: ") and len(lines) == 2
    assert "━" not in err and "fixed sweep" not in err


def test_a_run_that_raises_is_recorded_and_the_sweep_goes_on(monkeypatch, tmp_path, capsys):
    calls = []

    def broken(terrain, config, seed, **kwargs):
        calls.append(seed)
        raise RuntimeError(f"boom at seed {seed}\nsecond line")

    monkeypatch.setattr(episode, "run_episode", broken)
    monkeypatch.setenv("FORCE_COLOR", "1")  # rich then takes the log for a terminal; the lines still come
    out = tmp_path / "broken"
    code, stdout, err = run_cli(BASE + ["--jobs", "1", "--out", str(out)] + SETS, capsys)
    assert code == 0, err
    assert calls == [0, 1] and "2 raised" in stdout
    # stderr is no terminal here (a log file): one line a finished run instead of a live bar
    assert "[1/2] rbf__hills__seed0: error: RuntimeError: boom at seed 0" in err
    assert "[2/2] rbf__hills__seed1: error: RuntimeError: boom at seed 1" in err
    rows = pd.read_csv(out / "runs.csv")
    assert list(rows["reason"]) == ["error: RuntimeError: boom at seed 0", "error: RuntimeError: boom at seed 1"]
    assert not rows["reached_goal"].any() and list(rows["retrain_every_steps"]) == [10, 10]
    record = json.loads((out / "runs" / "rbf__hills__seed1" / "run.json").read_text())
    assert record["error"]["type"] == "RuntimeError" and "Traceback" in record["error"]["traceback"]
    code, report, _ = run_cli(["report", str(out)], capsys)
    assert code == 0 and "0/2 (0 % [0, 66], 2 raised)" in report


def _fake_job(job: sweep_worker.RunJob) -> RunOutput:
    """Reaches the goal when retraining at least every 20 steps (ak) or 10 (rbf), seed 2 never."""
    limit = {"ak": 20, "rbf": 10}[job.kernel]
    ok = job.retrain_every <= limit and job.seed != 2
    row = {c: None for c in records.SUMMARY_COLUMNS}
    row.update(kernel=job.kernel, terrain=job.terrain_name, seed=job.seed, backend="pipm", reached_goal=ok,
               reason="reached" if ok else "fell", steps=100 + job.seed, retrain_every_steps=job.retrain_every,
               env_error_sum_m=50.0 + job.seed)
    return RunOutput(job.run_id, row, {"run.json": b"{}\n"}, None)


PAPER_TINY = tuple(o for o in TINY if not o.startswith("retrain_every="))
"""TINY without the cadence, which the paper protocol's schedule sets (and so refuses)."""


def test_paper_protocol_raises_the_retrain_frequency_until_enough_runs_succeed(tmp_path):
    spec = SweepSpec(kernels=("ak", "rbf"), terrains=("hills",), seeds=3, protocol="paper", overrides=PAPER_TINY)
    sw = Sweep(spec)
    assert sw.required_successes == 3
    spec2 = SweepSpec(kernels=("ak", "rbf"), terrains=("hills",), seeds=4, protocol="paper", overrides=PAPER_TINY)
    out = tmp_path / "paper"
    sw2 = Sweep(spec2)
    summary = run_sweep(sw2, out, InProcessExecutor(), open_sweep(sw2, out, resume=False), job_fn=_fake_job)
    cad = pd.read_csv(out / "cadences.csv").set_index("kernel")
    assert cad.loc["ak", "retrain_every_steps"] == 20 and bool(cad.loc["ak", "reached"])
    assert cad.loc["rbf", "retrain_every_steps"] == 10 and cad.loc["rbf", "levels_tried"] == 5
    assert cad.loc["ak", "attempts"] == 3 * 4 and cad.loc["ak", "successes"] == 3
    rows = pd.read_csv(out / "runs.csv")
    ak_ids = list(rows[rows["kernel"] == "ak"]["run_id"])
    assert ak_ids[:4] == [f"ak__hills__seed{s}__r40" for s in range(4)] and ak_ids[-1] == "ak__hills__seed3__r20"
    assert summary.total == len(rows) == 12 + 20

    # Interrupted after five runs and resumed: the same rows, the missing runs once each.
    cut = tmp_path / "cut"
    ran: list[str] = []

    def counting(job):
        ran.append(job.run_id)
        if len(ran) == 6:
            raise KeyboardInterrupt
        return _fake_job(job)

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw2, cut, InProcessExecutor(), open_sweep(sw2, cut, resume=False), job_fn=counting)
    before = list(ran[:5])
    ran.clear()
    run_sweep(sw2, cut, InProcessExecutor(), open_sweep(sw2, cut, resume=True), job_fn=_fake_job_counted(ran))
    assert sorted(ran + before) == sorted(rows["run_id"]) and not set(ran) & set(before)
    pd.testing.assert_frame_equal(pd.read_csv(cut / "runs.csv"), rows)
    pd.testing.assert_frame_equal(pd.read_csv(cut / "cadences.csv"), pd.read_csv(out / "cadences.csv"))


def _fake_job_counted(ran: list[str]):
    def fn(job):
        ran.append(job.run_id)
        return _fake_job(job)

    return fn


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # Ray's start-up fork+exec, not a fork of JAX
def test_ray_executor_gives_the_records_of_the_local_one(baseline, tmp_path, capsys):
    # one run is enough to compare (a Ray worker starts, imports and compiles afresh)
    out = tmp_path / "ray"
    one_seed = BASE[:BASE.index("--seeds")] + ["--seeds", "1"]
    code, stdout, err = run_cli(one_seed + ["--executor", "ray", "--jobs", "1", "--out", str(out)] + SETS, capsys)
    assert code == 0, err
    assert "1 runs (1 run now, 0 resumed)" in stdout
    pd.testing.assert_frame_equal(_rows(out), _rows(baseline).iloc[:1])
    assert _records(out) == {"rbf__hills__seed0": _records(baseline)["rbf__hills__seed0"]}


# ---------------------------------------------------------------------------------------------
# A sweep killed outright (SIGKILL) must leave no worker computing.

# `bipednav` as a terminal starts it, with Ctrl-C raising KeyboardInterrupt, even where the suite
# itself runs with SIGINT ignored (a background job of a non-interactive shell: its children
# inherit the ignored signal, and Python then installs no handler).
_MAIN = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
         "from bipednav_cli.commands.app import main; sys.exit(main(sys.argv[1:]))")
_LINUX_PROC = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads the process table in /proc")


def _proc_stat(pid: int) -> list[str] | None:
    """Fields 3 onwards of /proc/<pid>/stat (state, ppid, ...), None for a process that is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()


def _descendants(pid: int) -> dict[int, str]:
    """Every process below `pid`, as {pid: start time}."""
    parents: dict[int, list[int]] = {}
    births: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _proc_stat(int(entry.name))):
            parents.setdefault(int(stat[1]), []).append(int(entry.name))
            births[int(entry.name)] = stat[19]
    found, todo = {}, [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            found[child] = births[child]
            todo.append(child)
    return found


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _running(pid: int, birth: str) -> bool:
    """True while the process `pid` that started at `birth` exists and is not a zombie."""
    stat = _proc_stat(pid)
    return stat is not None and stat[0] not in ("Z", "X") and stat[19] == birth


def _start_and_wait(argv: list[str], log: Path, ready, timeout_s: float = 180.0,
                    compiling: bool = False) -> subprocess.Popen:
    """Start `argv`; return once `ready(descendant pids)` holds (the process still running).

    `compiling`: with the compilation caches off (`BIPEDNAV_JAX_CACHE=off`), so that each worker
    compiles the GP afresh and its first run lasts seconds, however fast the executables an
    earlier test left in the session's cache would load: a sweep meant to be stopped mid-run
    must not end before the signal (the records are the same either way)."""
    env = None
    if compiling:  # `main` run in this process (run_cli) has set JAX's own variable: drop it too
        env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"} | {"BIPEDNAV_JAX_CACHE": "off"}
    with open(log, "w") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True, env=env)
    deadline = time.monotonic() + timeout_s
    while not ready(_descendants(proc.pid)):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            proc.wait()
            pytest.fail(f"the workers never showed (exit {proc.returncode}): {log.read_text()[-2000:]}")
        time.sleep(0.1)
    return proc


def _kill_and_wait(proc: subprocess.Popen, keep=lambda pid: True, within_s: float = 5.0) -> dict[int, str]:
    """SIGKILL `proc` alone; return those of its descendants that `keep` selects and that still
    run `within_s` later. Every descendant left is then killed, not to burden the next test."""
    below = _descendants(proc.pid)
    workers = {pid: birth for pid, birth in below.items() if keep(pid)}
    assert workers
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline and any(_running(p, b) for p, b in workers.items()):
        time.sleep(0.05)
    left = {p: b for p, b in workers.items() if _running(p, b)}
    for pid, birth in below.items():
        if _running(pid, birth):
            os.kill(pid, signal.SIGKILL)
    return left


def _spawn_workers(pids) -> list[int]:
    return [p for p in pids if "spawn_main" in _cmdline(p)]


@_LINUX_PROC
def test_a_killed_sweep_leaves_no_worker_and_resumes(baseline, tmp_path, capsys):
    out = tmp_path / "killed"
    argv = [sys.executable, "-c", _MAIN] + BASE + ["--jobs", "2", "--out", str(out)] + SETS
    proc = _start_and_wait(argv, tmp_path / "stderr.txt", lambda pids: len(_spawn_workers(pids)) == 2, compiling=True)
    time.sleep(1.0)  # into the runs: past the workers' start-up
    left = _kill_and_wait(proc)
    assert not left, f"still running after the sweep was killed: {[_cmdline(p) for p in left]}"
    assert (out / records.MANIFEST).is_file()

    # resumed in this process (the interrupted-sweep test resumes on a pool)
    code, stdout, err = run_cli(BASE + ["--jobs", "1", "--resume", "--out", str(out)] + SETS, capsys)
    assert code == 0, err
    assert "2 runs (" in stdout
    pd.testing.assert_frame_equal(_rows(out), _rows(baseline))
    assert _records(out) == _records(baseline)
    assert not [p for p in out.rglob(".*")], "no half-written file is left"


@_LINUX_PROC
def test_ctrl_c_stops_a_sweep_at_once_with_exit_130_and_it_resumes(baseline, tmp_path, capsys):
    """A terminal's Ctrl-C (SIGINT to the whole process group, workers included): the sweep ends
    within seconds, not after its running episodes, says so on one line, exits 130 and leaves
    no worker; --resume then completes the same records."""
    out = tmp_path / "interrupted"
    argv = [sys.executable, "-c", _MAIN] + BASE + ["--jobs", "2", "--out", str(out)] + SETS
    log = tmp_path / "stderr.txt"
    proc = _start_and_wait(argv, log, lambda pids: len(_spawn_workers(pids)) == 2, compiling=True)
    time.sleep(1.0)  # into the runs: past the workers' start-up
    below = _descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        code = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert code == 130, log.read_text()[-3000:]
    lines = [line for line in log.read_text().splitlines() if line.strip()]
    assert lines[-1] == "error: interrupted" and "Traceback" not in log.read_text()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_running(p, b) for p, b in below.items()):
        time.sleep(0.05)
    assert not [p for p, b in below.items() if _running(p, b)], "a worker outlived the interrupted sweep"

    code, stdout, err = run_cli(BASE + ["--jobs", "1", "--resume", "--out", str(out)] + SETS, capsys)
    assert code == 0, err
    pd.testing.assert_frame_equal(_rows(out), _rows(baseline))
    assert _records(out) == _records(baseline)


_THREAD_POOL = """
import sys, threading, time
from bipednav_cli.experiment.executors import ProcessPoolExecutor

def work():
    # A pool made off the main thread gets no parent-death signal: only the watchdog ends it.
    pool = ProcessPoolExecutor(2)
    for _ in range(2):
        pool.submit(time.sleep, 600)
    time.sleep(600)

thread = threading.Thread(target=work)
thread.start()
thread.join()
"""


@_LINUX_PROC
def test_pool_workers_without_the_death_signal_end_by_their_watchdog(tmp_path):
    proc = _start_and_wait([sys.executable, "-c", _THREAD_POOL], tmp_path / "stderr.txt",
                           lambda pids: len(_spawn_workers(pids)) == 2, timeout_s=60)
    time.sleep(1.0)
    left = _kill_and_wait(proc, within_s=3.0)
    assert not left, f"still running after their parent was killed: {[_cmdline(p) for p in left]}"


def test_a_pool_with_the_death_signal_refuses_submits_from_other_threads():
    import threading

    from bipednav_cli.experiment.executors import ProcessPoolExecutor

    pool = ProcessPoolExecutor(1)
    errors = []

    def submit():
        try:
            pool.submit(abs, -1)
        except RuntimeError as exc:
            errors.append(str(exc))

    thread = threading.Thread(target=submit)
    thread.start()
    thread.join()
    pool.close()
    assert errors and "thread that created it" in errors[0] and pool.pending() == 0


_RAY_AGENTS = ("ray::DashboardAgent", "ray::RuntimeEnvAgent")
"""Ray's idle per-node agents: they outlive a killed driver by about a minute (see executors)."""


@_LINUX_PROC
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_a_killed_ray_sweep_leaves_no_task_computing(tmp_path):
    out = tmp_path / "killed_ray"
    argv = [sys.executable, "-c", _MAIN] + BASE + ["--executor", "ray", "--jobs", "2", "--out", str(out)] + SETS
    tasks = lambda pids: [p for p in pids if _cmdline(p).startswith("ray::_ray_call")]
    proc = _start_and_wait(argv, tmp_path / "stderr.txt", lambda pids: len(tasks(pids)) == 2, compiling=True)
    time.sleep(1.0)
    left = _kill_and_wait(proc, keep=lambda pid: not _cmdline(pid).startswith(_RAY_AGENTS), within_s=8.0)
    assert not left, f"still running after the sweep was killed: {[_cmdline(p) for p in left]}"


def test_ray_missing_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)
    code, _, err = run_cli(BASE + ["--executor", "ray", "--out", str(tmp_path / "r")] + SETS, capsys)
    assert code == 1 and err.strip() == "error: the ray executor needs Ray: pip install 'bipednav[ray]'"


def test_existing_folders_need_resume_and_the_same_arguments(baseline, tmp_path, capsys):
    code, _, err = run_cli(BASE + ["--jobs", "1", "--out", str(baseline)] + SETS, capsys)
    assert code == 1 and "is not empty; add --resume" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["benchmark", "--kernel", "rbf", "--terrain", "hills", "--seeds", "1", "--resume",
                            "--out", str(baseline)] + SETS, capsys)
    assert code == 1 and "other arguments (seeds" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["benchmark", "--kernel", "rbf", "--kernel", "ak", "--terrain", "hills", "--seeds", "3",
                            "--resume", "--out", str(baseline)] + SETS, capsys)
    assert code == 1 and "other arguments (kernels, seeds" in err
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("x")
    code, _, err = run_cli(BASE + ["--resume", "--out", str(stranger)] + SETS, capsys)
    assert code == 1 and "not a sweep folder" in err


def test_a_run_folder_whose_row_is_not_its_own_stops_the_resume_with_one_line(baseline, tmp_path, capsys):
    out = tmp_path / "foreign"
    shutil.copytree(baseline, out)
    row_file = out / "runs" / "rbf__hills__seed0" / "row.json"
    row = json.loads(row_file.read_text())
    before = (out / "runs.csv").read_text()
    for content, why in (("[]", "a JSON list, not an object"),
                         (json.dumps({"a": 1}), "its run_id is None"),
                         (json.dumps({**row, "run_id": "rbf__hills__seed1"}), "its run_id is 'rbf__hills__seed1'"),
                         (json.dumps({k: v for k, v in row.items() if k != "terrain"}), "no terrain column"),
                         (json.dumps({**row, "steps": "many"}), "column steps: 'many' is not an integer")):
        row_file.write_text(content)
        code, _, err = run_cli(BASE + ["--jobs", "1", "--resume", "--out", str(out)] + SETS, capsys)
        assert code == 1 and len(err.strip().splitlines()) == 1, err
        assert f"{row_file} is not this run's row ({why}); remove its run folder" in err
        assert (out / "runs.csv").read_text() == before


def test_more_seeds_extend_a_fixed_sweep_and_keep_its_runs(baseline, tmp_path, capsys):
    out = tmp_path / "extended"
    shutil.copytree(baseline, out)
    code, stdout, err = run_cli(["benchmark", "--kernel", "rbf", "--terrain", "hills", "--seeds", "3", "--jobs", "1",
                                 "--resume", "--out", str(out)] + SETS, capsys)
    assert code == 0, err
    assert "3 runs (1 run now, 2 resumed)" in stdout
    pd.testing.assert_frame_equal(_rows(out).iloc[:2], _rows(baseline))
    assert list(_rows(out)["seed"]) == [0, 1, 2]
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["arguments"]["seeds"] == 3 and manifest["extended_from"]["arguments"]["seeds"] == 2
    # the extended sweep resumes as itself
    code, stdout, _ = run_cli(["benchmark", "--kernel", "rbf", "--terrain", "hills", "--seeds", "3", "--jobs", "1",
                               "--resume", "--out", str(out)] + SETS, capsys)
    assert code == 0 and "3 runs (0 run now, 3 resumed)" in stdout


@pytest.mark.parametrize("argv, message", [
    (["benchmark", "--kernel", "matern"], "unknown kernel 'matern'"),
    (["benchmark", "--terrain", "atlantis"], "unknown terrain 'atlantis'"),
    (["benchmark", "--executor", "dask"], "unknown executor 'dask'"),
    (["benchmark", "--protocol", "lucky"], "unknown protocol 'lucky'"),
    (["benchmark", "--seeds", "0"], "--seeds must be at least 1"),
    (["benchmark", "--seeds", "1000000000000"], "runs, over the 100,000 one sweep may hold"),
    (["benchmark", "--seeds", "3", "--vary", "traversability.kappa=" + ",".join(map(str, range(400))),
      "--vary", "traversability.margin_m=" + ",".join(f"0.{i:03d}" for i in range(400))],
     "3 kernels x 3 terrains x 160000 config values x 3 seeds = 4,320,000 runs"),
    (["benchmark", "--jobs", "0"], "--jobs must be at least 1"),
    (["benchmark", "--address", "1.2.3.4:6379"], "--address is for --executor ray only"),
    (["benchmark", "--set", "gp.kernal=ak"], "unknown config key 'gp.kernal'"),
    (["benchmark", "--set", "local_planner.candidates=1000000"],
     "candidates must be at least 1 and at most 1000 (each is a whole LDA-L-RRT* run, kept until the selection); got 1000000"),
    (["benchmark", "--set", "gp.kernel=rbf"], "'gp.kernel' has no effect in a benchmark: its kernels are the --kernel axis"),
    (["benchmark", "--protocol", "paper", "--set", "retrain_every=10"],
     "'retrain_every' has no effect under --protocol paper: its schedule sets the cadence"),
    (["report", "{tmp}/missing"], "no such folder"),
    (["report", "{tmp}"], "holds no run records"),
    (["report", "{tmp}", "--format", "docx"], "unknown format 'docx'"),
])
def test_bad_input_is_one_line_error(argv, message, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if argv[0] == "benchmark":
        argv += ["--out", str(tmp_path / "out")]
    code, _, err = run_cli(argv, capsys)
    assert code != 0
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_the_expected_remaining_time_comes_after_a_few_runs():
    from bipednav_cli.commands.benchmark_cmd import ETA_AFTER_RUNS, time_left

    assert time_left(100.0, ETA_AFTER_RUNS - 1, 50, 10) == ""
    assert time_left(100.0, 5, None, 5) == ""
    # 5 runs of this invocation in 100 s, 40 of 50 left (5 more resumed): 40 x 20 s
    assert time_left(100.0, 5, 50, 10) == "about 13 min left"
    assert time_left(30.0, 3, 6, 3) == "about 30 s left"
    assert time_left(30.0, 3, 3, 3) == "about 0 s left"


def test_a_terrain_file_runs_under_its_stem(tmp_path, capsys):
    from bipednav_cli.terrain import synthetic

    folder = tmp_path / "ground"
    folder.mkdir()
    np.save(folder / "knolls.npy", synthetic.make("hills", 11))
    out = tmp_path / "sweep"
    code, _, err = run_cli(["benchmark", "--kernel", "rbf", "--terrain", str(folder / "knolls.npy"), "--seeds", "1",
                            "--jobs", "1", "--out", str(out)] + SETS, capsys)
    assert code in (0, 1), err
    rows = pd.read_csv(out / "runs.csv")
    assert list(rows["run_id"]) == ["rbf__knolls__seed0"] and rows.loc[0, "outcome"] != "error"
    assert (out / "runs" / "rbf__knolls__seed0" / "run.json").is_file()
    # two files of one stem would share their runs' folders: refused before anything runs
    other = tmp_path / "elsewhere"
    other.mkdir()
    np.save(other / "knolls.npy", synthetic.make("hills", 12))
    code, _, err = run_cli(["benchmark", "--kernel", "rbf", "--terrain", str(folder / "knolls.npy"), "--terrain",
                            str(other / "knolls.npy"), "--seeds", "1", "--out", str(tmp_path / "twice")] + SETS, capsys)
    assert code == 1 and "knolls" in err and len(err.strip().splitlines()) == 1 and not (tmp_path / "twice").exists()


def test_run_labels_are_names_or_file_stems():
    from bipednav_cli.experiment.sweep import run_label

    assert run_label("N37W112") == "N37W112" and run_label("knolls.npy") == "knolls"
    assert run_label("/data/tiles/knolls.npy") == "knolls" and run_label("tiles/N24W102.tif") == "N24W102"


def test_report_on_damaged_records_is_one_line_or_falls_back(baseline, tmp_path, capsys):
    """A cut runs.csv is refused with the way out; an empty one falls back to the run folders'
    rows; a damaged epochs.csv or run.png leaves its run out of the figure, not a traceback."""
    cut = tmp_path / "cut"
    shutil.copytree(baseline, cut)
    text = (cut / "runs.csv").read_text()
    (cut / "runs.csv").write_text(text[: text.index("\n") + 40])
    code, _, err = run_cli(["report", str(cut)], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "fields where the header has" in err
    assert "Traceback" not in err

    (cut / "runs.csv").write_text("")
    code, out, err = run_cli(["report", str(cut)], capsys)
    assert code == 0, err
    full_code, full, _ = run_cli(["report", str(baseline)], capsys)
    assert full_code == 0 and out.replace(str(cut), str(baseline)) == full

    damaged = tmp_path / "damaged"
    shutil.copytree(baseline, damaged)
    first = sorted((damaged / "runs").iterdir())[0]
    (first / "epochs.csv").write_bytes(bytes(range(128, 256)) * 4)
    (first / "run.png").write_bytes(b"not a png")
    code, _, err = run_cli(["report", str(damaged), "--format", "html", "--out", str(tmp_path / "r.html")], capsys)
    assert code == 0 and "Traceback" not in err
    page = (tmp_path / "r.html").read_text()
    assert page.count("data:image/jpeg") == 1


def test_a_terrain_file_goes_by_its_stem_in_every_record(tmp_path):
    from bipednav_cli.terrain.synthetic import make_terrain

    path = tmp_path / "my ground.npy"
    np.save(path, make_terrain("rolling", seed=3).elevation_m)
    sw = Sweep(SweepSpec(kernels=("rbf",), terrains=(str(path),), seeds=1, overrides=TINY))
    out = tmp_path / "file"
    summary = run_sweep(sw, out, InProcessExecutor(), open_sweep(sw, out, resume=False),
                        job_fn=lambda job: sweep_worker.failed_output(job, RuntimeError("boom")))
    assert [o.terrain for o in summary.groups] == ["my ground"]
    assert list(pd.read_csv(out / "runs.csv")["terrain"]) == ["my ground"]
    assert list(pd.read_csv(out / "cadences.csv")["terrain"]) == ["my ground"]
    record = json.loads((out / "runs" / "rbf__my ground__seed0" / "run.json").read_text())
    assert record["terrain"]["name"] == "my ground"
