"""`bipednav plan`: global waypoints, local footstep plans and their phase-space plan."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from .options import ConfigFile, OutDir, Overrides, Seed


def plan_command(
    *,
    terrain: Annotated[str, typer.Option("--terrain", help="Terrain name or file (see `bipednav terrains list`).")] = "hills",
    map_kind: Annotated[str, typer.Option("--map", help="Map the planners see: true, rbf, nn or ak (a GP fitted to --samples).")] = "true",
    samples: Annotated[Optional[int], typer.Option("--samples", help="Prior samples for a GP map (default 500).")] = None,
    start: Annotated[Optional[tuple[float, float, float]], typer.Option("--start", help="Start X Y THETA (m, m, rad); default the terrain's.")] = None,
    goal: Annotated[Optional[tuple[float, float]], typer.Option("--goal", help="Goal X Y (m); default the terrain's.")] = None,
    all_targets: Annotated[bool, typer.Option("--all", help="Plan locally to every local waypoint, not just the first.")] = False,
    execute: Annotated[Optional[str], typer.Option("--execute", help="Walk the plan on the true terrain with this simulator: pipm (reduced order) or mujoco (full order).")] = None,
    model_error: Annotated[Optional[str], typer.Option("--model-error", help="With --execute pipm: the model-error GP, default, zero or a model.json/model.npz path (default: default).")] = None,
    video: Annotated[Optional[Path], typer.Option("--video", help="With --execute mujoco: write a video of the walk (.gif, or .mp4 with imageio-ffmpeg).", dir_okay=False)] = None,
    seed: Seed = 0,
    out: OutDir,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Plan from start to goal; write plan.json and plan.png. With --execute, walk the plan and
    add the outcome. Exit 1 if a stage fails or the robot falls or steps on untraversable ground."""
    from rich.console import Console

    from ..config import merge
    from ..errors import BipednavError, ConfigError
    from ..experiment.plan_job import (
        MAP_KINDS,
        MODEL_ERROR_BACKENDS,
        VIDEO_BACKEND,
        PlanConfig,
        check_execution,
        execute_plan,
        run_plan,
        write_plan,
    )
    from ..outputs import check_writable
    from ..terrain import load_named

    if map_kind not in MAP_KINDS:
        raise ConfigError(f"unknown map {map_kind!r}; valid: {', '.join(MAP_KINDS)}")
    if execute is not None:
        check_execution(execute)  # an unknown backend first, before the flag combinations
    if model_error is not None and execute not in MODEL_ERROR_BACKENDS:
        raise ConfigError(f"--model-error needs --execute {' or '.join(MODEL_ERROR_BACKENDS)}")
    if video is not None and execute != VIDEO_BACKEND:
        raise ConfigError(f"--video needs --execute {VIDEO_BACKEND}")
    if execute is not None:
        check_execution(execute, model_error, video)
    flags = list(overrides or [])
    if samples is not None:
        flags.append(f"sampling.samples={samples}")
    cfg = merge(PlanConfig(), config, flags)
    terr = load_named(terrain)
    check_writable(out)
    if video is not None:
        check_writable(video.parent)
    walk = None
    with Console(stderr=True).status(f"planning on {terr.name} ({map_kind} map)") as status:
        result = run_plan(terr, cfg, seed, start=start, goal=goal, map_kind=map_kind, all_targets=all_targets)
        if execute is not None:
            status.update(f"walking the plan ({execute})")
            walk = execute_plan(result, execute, seed=seed, model_error=model_error, video=video)
        paths = write_plan(result, out, walk)
    if walk is not None and walk.video is not None:
        paths.append(walk.video)
    for p in paths:
        typer.echo(f"wrote {p}")
    walked = "" if walk is None else "; " + _walk_line(walk)
    if not result.ok or (walk is not None and walk.failed):
        raise BipednavError(result.message + walked)
    t = result.timings
    typer.echo(f"{result.message}; global {t['global_plan_s']:.2f} s, local {t['local_plan_s']:.2f} s, "
               f"phase-space {t['psp_s']:.3f} s{walked}")


def _walk_line(walk) -> str:
    """One line on what the walk did (`walk` an experiment.plan_job.PlanExecution)."""
    from ..experiment.plan_job import execution_summary

    e = execution_summary(walk)
    if e["steps_attempted"] == 0:
        return f"{e['backend']}: nothing walked ({e['reason']})"
    dev = "" if e["mean_abs_lateral_deviation_m"] is None else (
        f", mean |lateral deviation| {e['mean_abs_lateral_deviation_m']:.4f} m (max {e['max_abs_lateral_deviation_m']:.4f} m)")
    line = (f"{e['backend']}: walked {e['steps_walked']} of {e['steps_planned']} steps{dev} in {e['wall_s']:.2f} s "
            f"({e['sim_time_s']:.2f} s simulated)")
    return line if e["completed"] else f"{line}; {e['reason']}"
