"""`bipednav simulate`: one navigation episode (Algorithm 1) from start to goal."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from .options import ConfigFile, OutDir, Overrides, Seed


def simulate_command(
    *,
    terrain: Annotated[str, typer.Option("--terrain", help="Terrain name or file (see `bipednav terrains list`).")] = "hills",
    kernel: Annotated[str, typer.Option("--kernel", help="Terrain GP kernel: ak, rbf or nn.")] = "ak",
    backend: Annotated[Optional[str], typer.Option("--backend", help="Simulator: pipm (reduced order) or mujoco (full order).")] = None,
    retrain_every: Annotated[Optional[int], typer.Option("--retrain-every", help="Steps between GP retrains; 0 = at each local waypoint (default 20).")] = None,
    model_error: Annotated[Optional[str], typer.Option("--model-error", help="Model-error GP: default, zero or a model.json/model.npz path.")] = None,
    start: Annotated[Optional[tuple[float, float, float]], typer.Option("--start", help="Start X Y THETA (m, m, rad); default the terrain's.")] = None,
    goal: Annotated[Optional[tuple[float, float]], typer.Option("--goal", help="Goal X Y (m); default the terrain's.")] = None,
    video: Annotated[Optional[Path], typer.Option("--video", help="With --backend mujoco: write a video of the walk (.mp4 or .gif).", dir_okay=False)] = None,
    seed: Seed = 0,
    out: OutDir,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Walk from start to goal, learning the terrain; write run.json, epochs.csv and run.png.
    Exit 1 if the robot does not reach the goal."""
    from rich.console import Console

    from ..config import merge
    from ..errors import BipednavError, ConfigError
    from ..experiment.episode import EpisodeConfig, run_episode, write_episode
    from ..gp.kernels import KERNELS
    from ..outputs import check_writable
    from ..sim import SIMULATORS
    from ..terrain import load_named

    if kernel not in KERNELS:
        raise ConfigError(f"unknown kernel {kernel!r}; valid: {', '.join(KERNELS.names())}")
    flags = [f"gp.kernel={kernel}"]
    if backend is not None:
        SIMULATORS.get(backend)
        flags.append(f"backend={backend}")
    if retrain_every is not None:
        flags.append(f"retrain_every={retrain_every}")
    if model_error is not None:
        flags.append(f"model_error={model_error}")
    cfg = merge(EpisodeConfig(), config, flags + list(overrides or []))
    if video is not None:
        if cfg.backend != "mujoco":
            raise ConfigError("--video needs --backend mujoco")
        from ..sim.mujoco.video import check_video_path

        check_video_path(video)
    terr = load_named(terrain)
    check_writable(out)
    console = Console(stderr=True)
    with console.status(f"{terr.name} / {kernel}: planning epoch 0") as status:
        def on_epoch(row: dict) -> None:
            status.update(f"{terr.name} / {kernel}: epoch {row['epoch'] + 1}, {row['steps'] + row['steps_walked']} steps, "
                          f"{row['n_train']} samples, env error {row['env_error_sum_m']:.1f} m")

        result = run_episode(terr, cfg, seed, start=start, goal=goal, on_epoch=on_epoch, video=video)
        paths = write_episode(result, out)
    if video is not None:
        paths.append(video)
    for p in paths:
        typer.echo(f"wrote {p}")
    m = result.metrics
    summary = (f"{result.reason}; {int(m['steps'])} steps, {m['total_time_s']:.1f} s; path error "
               f"{m['path_error_mean_abs_m']:.4f} m (mean abs), env error {m['env_error_sum_m']:.1f} m "
               f"(sum over the grid), env std {m['env_std_m']:.4f} m")
    if not result.reached_goal:
        raise BipednavError(summary)
    typer.echo(summary)
