"""`bipednav train-model-error`: simulate step pairs, fit the model-error GP, save both."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from .options import OutDir, Seed


def train_model_error_command(
    *,
    samples: Annotated[int, typer.Option("--samples", help="Step pairs to simulate (at least 10).")] = 2000,
    seed: Seed = 0,
    ranges: Annotated[Optional[Path], typer.Option(
        "--ranges", dir_okay=False,
        help="YAML mapping each feature (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n) to a list of two numbers, low and high; default: built in.")] = None,
    backend: Annotated[str, typer.Option("--backend", help="Simulator of the step pairs: mujoco or pipm.")] = "mujoco",
    jobs: Annotated[Optional[int], typer.Option("--jobs", help="Worker processes (default: the number of cores).")] = None,
    out: OutDir,
) -> None:
    """Simulate step pairs over the input range, fit the model-error GP; write dataset.csv, model.npz, model.json."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.table import Table

    from ..errors import ConfigError
    from ..model_error.dataset import DatasetConfig
    from ..model_error.ranges import FeatureRanges, load_ranges
    from ..model_error.run import TrainConfig, TrainEvent, check_out_dir, train_model_error
    from ..model_error.samplers import SAMPLERS

    SAMPLERS.get(backend)
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    feature_ranges = load_ranges(ranges) if ranges is not None else FeatureRanges()
    cfg = TrainConfig(DatasetConfig(samples=samples, seed=seed, backend=backend, ranges=feature_ranges))
    workers = jobs if jobs is not None else (os.cpu_count() or 1)

    console = Console(stderr=True)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TimeRemainingColumn(), console=console)
    tasks: dict[str, int] = {}

    def on_event(event: TrainEvent) -> None:
        if not tasks:
            progress.start()
        if event.stage not in tasks:
            label = {"simulate": f"simulating ({backend}, {workers} workers)", "fit": "fitting the GP"}[event.stage]
            if event.resumed:
                label += f", {event.resumed} resumed"
            tasks[event.stage] = progress.add_task(label, total=event.total)
        progress.update(tasks[event.stage], completed=event.completed)

    check_out_dir(cfg, out)
    # Started by the first event, so an error before any work prints its one line alone.
    try:
        result = train_model_error(cfg, out, jobs=workers, on_event=on_event)
    finally:
        progress.stop()

    meta = result.model.metadata
    table = Table(title=f"model-error GP ({backend}, {samples} samples, seed {seed})", title_justify="left")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key in ("mean_abs_perturbation_m", "heldout_mae_m", "heldout_rmse_m", "heldout_ratio"):
        table.add_row(key, f"{result.metrics[key]:.4g}")
    for key in ("n_train", "n_heldout", "n_fell"):
        table.add_row(key, str(meta[key]))
    table.add_row("fall_share", f"{result.metrics['fall_share']:.2%}")
    table.add_row("gp", f"sparse, {meta['num_inducing']} inducing" if meta["sparse"] else "exact")
    table.add_row("dataset_s", f"{result.dataset_s:.1f}")
    table.add_row("fit_s", f"{result.fit_s:.1f}")
    Console().print(table)
    for p in result.paths:
        typer.echo(f"wrote {p}")
