"""`bipednav plan`: global waypoints, local footstep plans and their phase-space plan."""

from __future__ import annotations

import dataclasses
from typing import Annotated, Optional

import typer

from .options import ConfigFile, Goal, ModelError, OutDir, Overrides, RescaleElevation, Seed, Start, TerrainName, Video


def plan_command(
    *,
    terrain: TerrainName = "hills",
    rescale_elevation: RescaleElevation = False,
    map_kind: Annotated[str, typer.Option("--map", help="Map the planners see: true, or a kernel's name for a GP fitted to --samples.")] = "true",
    samples: Annotated[Optional[int], typer.Option("--samples", help="Prior samples for a GP map (default 500).")] = None,
    start: Start = None,
    goal: Goal = None,
    all_targets: Annotated[bool, typer.Option("--all", help="Plan locally to every local waypoint, not just the first.")] = False,
    execute: Annotated[Optional[str], typer.Option("--execute", help="Walk the plan on the true terrain with this simulator backend.")] = None,
    model_error: ModelError = None,
    video: Video = None,
    seed: Seed = 0,
    out: OutDir,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Plan from start to goal; write plan.json and plan.png. With --execute, walk the plan and
    add the outcome. Exit 1 if a stage fails or the robot falls or steps on untraversable ground."""
    from rich.console import Console

    from ..config import given_keys, merge, refuse_ineffective
    from ..errors import BipednavError, ConfigError
    from ..experiment.feasibility import at_goal_problem
    from ..experiment.navigation import ineffective_rules
    from ..experiment.plan_job import PlanConfig, check_execution, execute_plan, map_kinds, run_plan, write_plan
    from ..outputs import check_writable
    from ..sim import capable_backends
    from .terrain_notice import load_terrain

    if map_kind not in map_kinds():
        raise ConfigError(f"unknown map {map_kind!r}; valid: {', '.join(map_kinds())}")
    if execute is None and model_error is not None:
        raise ConfigError(f"--model-error needs --execute {' or '.join(capable_backends('uses_model_error'))}")
    if execute is None and video is not None:
        raise ConfigError(f"--video needs --execute {' or '.join(capable_backends('records_video'))}")
    if execute is not None:
        check_execution(execute, model_error, video)
    flags = list(overrides or [])
    if samples is not None:
        flags.append(f"sampling.samples={samples}")
    _refuse_episode_keys(given_keys(config, flags))
    cfg = merge(PlanConfig(), config, flags)
    rules = ineffective_rules(cfg)
    if map_kind == "true":
        rules.update({"gp.": "with --map true (no GP is fitted)", "sampling.samples": "with --map true (no prior samples)",
                      "sampling.box_m": "with --map true (no prior samples)"})
    if not all_targets:
        rules["max_epochs"] = "without --all (one epoch is planned)"
    rules["max_retraces"] = "for plan (its answer is one forward plan; retracing is the episode's recovery)"
    rules["gp.kernel"] = "for plan (the GP's kernel is --map's)"  # after "gp." of --map true
    refuse_ineffective(given_keys(config, flags), rules)
    if map_kind != "true":
        cfg = dataclasses.replace(cfg, gp=dataclasses.replace(cfg.gp, kernel=map_kind))
    terr = load_terrain(terrain, rescale_elevation)
    at_goal = at_goal_problem(start or terr.default_start, goal or terr.default_goal, cfg.goal_radius_m)
    if at_goal is not None:
        raise ConfigError(at_goal)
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


def _refuse_episode_keys(given: set[str]) -> None:
    """A key of an episode's config that a plan has not (`sensor.*`, `backend`, `max_steps`, ...)
    is refused as belonging to `simulate` and `benchmark`, not as unknown."""
    import dataclasses

    from ..errors import ConfigError
    from ..experiment.episode import EpisodeConfig
    from ..experiment.plan_job import PlanConfig

    plan_fields = {f.name for f in dataclasses.fields(PlanConfig)}
    episode_only = {f.name for f in dataclasses.fields(EpisodeConfig)} - plan_fields
    for key in sorted(given):
        if key.split(".")[0] in episode_only:
            raise ConfigError(f"config key {key!r} is for an episode (simulate and benchmark), not plan; "
                              f"plan's keys: {', '.join(sorted(plan_fields))}")
