"""`bipednav benchmark`: the sweep of episodes over kernels, terrains and seeds, with a progress bar."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from .options import ConfigFile, Overrides, RescaleElevation, output_path


def benchmark_command(
    *,
    kernel: Annotated[Optional[list[str]], typer.Option("--kernel", help="Kernel: ak, rbf, nn or all (repeatable; default all).")] = None,
    terrain: Annotated[Optional[list[str]], typer.Option("--terrain", help="Terrain name or file, or all (repeatable; default the embedded hills, rolling, ridge).")] = None,
    seeds: Annotated[int, typer.Option("--seeds", help="Seeds 0 .. N-1 per kernel and terrain (and per cadence with --protocol paper).")] = 3,
    protocol: Annotated[str, typer.Option("--protocol", help="fixed: every run once at retrain_every; paper: retrain more often (40, 30, 20, 15, 10, 5 steps) until three runs reach the goal.")] = "fixed",
    executor: Annotated[str, typer.Option("--executor", help="local (a process pool) or ray.")] = "local",
    jobs: Annotated[Optional[int], typer.Option("--jobs", help="Workers (default: the CPU count; 1 runs in this process).")] = None,
    address: Annotated[Optional[str], typer.Option("--address", help="Address of an existing Ray cluster (with --executor ray).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the interrupted sweep in --out, running only its missing runs.")] = False,
    out: Annotated[Path, typer.Option("--out", parser=output_path, help="Sweep folder: sweep.json, runs.csv, cadences.csv, runs/<run>/.")],
    vary: Annotated[Optional[list[str]], typer.Option("--vary", help="A config axis KEY=V1,V2,...: every (kernel, terrain, seed) runs with each value (repeatable: every combination).")] = None,
    rescale_elevation: RescaleElevation = False,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Run episodes over kernels x terrains x seeds; record each run as it ends (see README)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ..errors import ConfigError
    from ..experiment.executors import check_executor, make_executor
    from ..experiment.sweep import Sweep, SweepSpec, parse_vary, sweep_kernels, sweep_terrains
    from ..experiment.sweep_scheduler import PROTOCOLS, RunFinished, Scheduled, run_sweep
    from ..experiment.sweep_store import open_sweep
    from ..records import RUNS_CSV, RunRow
    from ..terrain import units_warning

    if seeds < 1:
        raise ConfigError("--seeds must be at least 1")
    PROTOCOLS.get(protocol)
    check_executor(executor, jobs, address)
    spec = SweepSpec(kernels=sweep_kernels(kernel), terrains=sweep_terrains(terrain), seeds=seeds,
                     protocol=protocol, overrides=tuple(overrides or ()),
                     config_file=str(config) if config is not None else None,
                     rescale_elevation=rescale_elevation, vary=parse_vary(vary))
    sweep = Sweep(spec)
    for terrain_obj in sweep.terrains.values():
        warning = units_warning(terrain_obj)
        if warning is not None:
            typer.echo(warning, err=True)
    done = open_sweep(sweep, out, resume=resume)
    pool = make_executor(executor, jobs, address)
    try:
        to_log = not sys.stderr.isatty()  # a log file (even one rich colours): one line a run, no bar
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), TextColumn("{task.fields[last]}"), console=Console(stderr=True),
                      disable=to_log) as progress:
            task = progress.add_task(f"{protocol} sweep", total=None, last="")
            started, ran_now, total = time.monotonic(), [0], [None]

            def on_event(event) -> None:
                if isinstance(event, Scheduled):
                    total[0] = event.total
                    progress.update(task, total=event.total, completed=event.done)
                elif isinstance(event, RunFinished):
                    run = RunRow.from_csv(event.row)
                    verdict = "goal" if run.reached_goal else (run.reason or "")
                    tag = "resumed " if event.resumed else ""
                    ran_now[0] += 0 if event.resumed else 1
                    left = time_left(time.monotonic() - started, ran_now[0], total[0], event.done)
                    line = f"{left + '; ' if left else ''}{tag}{event.run_id}: {verdict}"
                    progress.update(task, completed=event.done, last=line[:100])
                    if to_log:
                        typer.echo(f"[{event.done}/{total[0] if total[0] is not None else '?'}] {line}", err=True)

            summary = run_sweep(sweep, out, pool, done, on_event=on_event)
    finally:
        pool.close()
    for o in summary.groups:
        what = (f"reached at retrain every {o.retrain_every_steps} steps" if o.reached
                else f"not reached (last cadence {o.retrain_every_steps} steps)")
        at = f" with {o.varied}" if o.varied else ""
        typer.echo(f"{o.kernel} on {o.terrain}{at}: {o.successes}/{o.runs_at_cadence} reached the goal; {what}")
    typer.echo(f"{summary.total} runs ({summary.ran} run now, {summary.resumed} resumed): "
               f"{summary.reached_goal} reached the goal, {summary.errors} raised")
    typer.echo(f"wrote {Path(out) / RUNS_CSV}")


ETA_AFTER_RUNS = 3
"""Runs of this invocation that must end before `benchmark` says how long the rest will take."""


def time_left(elapsed_s: float, ran: int, total: int | None, done: int) -> str:
    """The expected remaining time, "about N min left": (total - done) runs at the pace of the
    `ran` runs this invocation has finished in `elapsed_s` (elapsed_s / ran a run, the workers'
    parallelism included); '' before `ETA_AFTER_RUNS` runs or without a known total."""
    if total is None or ran < ETA_AFTER_RUNS:
        return ""
    left_s = max(0, total - done) * elapsed_s / ran
    return f"about {left_s / 60:.0f} min left" if left_s >= 90 else f"about {left_s:.0f} s left"
