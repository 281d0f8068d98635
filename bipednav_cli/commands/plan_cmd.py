"""`bipednav plan`: global waypoints, local footstep plans and their phase-space plan."""

from __future__ import annotations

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
    seed: Seed = 0,
    out: OutDir,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Plan from start to goal; write plan.json and plan.png. Exit 1 if a stage fails."""
    from rich.console import Console

    from ..config import merge
    from ..errors import BipednavError, ConfigError
    from ..experiment.plan_job import MAP_KINDS, PlanConfig, run_plan, write_plan
    from ..outputs import check_writable
    from ..terrain import load_named

    if map_kind not in MAP_KINDS:
        raise ConfigError(f"unknown map {map_kind!r}; valid: {', '.join(MAP_KINDS)}")
    flags = list(overrides or [])
    if samples is not None:
        flags.append(f"sampling.samples={samples}")
    cfg = merge(PlanConfig(), config, flags)
    terr = load_named(terrain)
    check_writable(out)
    with Console(stderr=True).status(f"planning on {terr.name} ({map_kind} map)"):
        result = run_plan(terr, cfg, seed, start=start, goal=goal, map_kind=map_kind, all_targets=all_targets)
        paths = write_plan(result, out)
    for p in paths:
        typer.echo(f"wrote {p}")
    if not result.ok:
        raise BipednavError(result.message)
    t = result.timings
    typer.echo(f"{result.message}; global {t['global_plan_s']:.2f} s, local {t['local_plan_s']:.2f} s, "
               f"phase-space {t['psp_s']:.3f} s")
