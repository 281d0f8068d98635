"""`bipednav simulate`: one navigation episode (Algorithm 1) from start to goal."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from .options import Backend, ConfigFile, Goal, Kernel, ModelError, OutDir, Overrides, RescaleElevation, Seed, Start, TerrainName, Video


def simulate_command(
    *,
    terrain: TerrainName = "hills",
    rescale_elevation: RescaleElevation = False,
    kernel: Kernel = None,
    backend: Backend = None,
    retrain_every: Annotated[Optional[int], typer.Option("--retrain-every", help="Steps between GP retrains; 0 = at each local waypoint (default 20).")] = None,
    model_error: ModelError = None,
    start: Start = None,
    goal: Goal = None,
    video: Video = None,
    seed: Seed = 0,
    out: OutDir,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Walk from start to goal, learning the terrain; write run.json, epochs.csv and run.png.
    Exit 1 if the robot does not reach the goal."""
    from rich.console import Console

    from ..config import given_keys, merge, refuse_ineffective
    from ..errors import BipednavError
    from ..experiment.episode import EpisodeConfig, ineffective_rules, run_episode, write_episode
    from ..experiment.feasibility import config_route_problem
    from ..gp.kernels import KERNELS
    from ..outputs import check_writable
    from ..sim import check_backend_options
    from .terrain_notice import load_terrain

    flags = []
    if kernel is not None:
        KERNELS.get(kernel)
        flags.append(f"gp.kernel={kernel}")
    if backend is not None:
        flags.append(f"backend={backend}")
    if retrain_every is not None:
        flags.append(f"retrain_every={retrain_every}")
    if model_error is not None:
        flags.append(f"model_error={model_error}")
    flags += list(overrides or [])
    cfg = merge(EpisodeConfig(), config, flags)
    refuse_ineffective(given_keys(config, flags), ineffective_rules(cfg))
    check_backend_options(cfg.backend, video=video)
    terr = load_terrain(terrain, rescale_elevation)
    problem = config_route_problem(terr, start or terr.default_start, goal or terr.default_goal, cfg)
    if problem is not None:
        raise BipednavError(problem)
    check_writable(out)
    console = Console(stderr=True)
    label = f"{terr.name} / {cfg.gp.kernel}"
    with console.status(f"{label}: planning epoch 0") as status:
        def on_epoch(row: dict) -> None:
            status.update(f"{label}: epoch {row['epoch'] + 1}, {row['steps'] + row['steps_walked']} steps, "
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
    typer.echo(time_split(result.timings))
    if not result.reached_goal:
        raise BipednavError(summary)
    typer.echo(summary)


TIME_PARTS = (("fit_s", "GP fit"), ("predict_s", "prediction"), ("compile_s", "JAX compilation"),
              ("global_plan_s", "global planning"), ("local_plan_s", "local planning"),
              ("psp_s", "phase-space planning"), ("sim_s", "simulation"), ("sense_s", "sensing"))


def time_split(timings: dict[str, float]) -> str:
    """Where an episode's time went, in one line: each part of `TIME_PARTS`, and the rest of
    total_s (loading, maps, records) as `other`."""
    parts = [(label, float(timings.get(key, 0.0))) for key, label in TIME_PARTS]
    other = float(timings["total_s"]) - sum(t for _, t in parts)
    shown = ", ".join(f"{label} {t:.2f} s" for label, t in [*parts, ("other", max(other, 0.0))])
    return f"time: {timings['total_s']:.1f} s = {shown}"
