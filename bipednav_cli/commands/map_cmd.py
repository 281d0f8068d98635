"""`bipednav map`: fit the terrain GP to random noisy samples and score the map."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from .options import ConfigFile, OutDir, Overrides, RescaleElevation, Seed, TerrainName


def map_command(
    *,
    terrain: TerrainName = "hills",
    kernel: Annotated[Optional[str], typer.Option("--kernel", help="GP kernel: rbf, nn or ak (default: ak).")] = None,
    samples: Annotated[Optional[int], typer.Option("--samples", help="Prior samples drawn from the grid (default 500).")] = None,
    seed: Seed = 0,
    sparse: Annotated[Optional[bool], typer.Option("--sparse/--exact", help="SGPR with inducing points instead of the exact GP.")] = None,
    rescale_elevation: RescaleElevation = False,
    out: OutDir,
    config: ConfigFile = None,
    overrides: Overrides = None,
) -> None:
    """Fit the terrain GP to noisy samples of a terrain; write map.json, predictions.npz and map.png.

    A terrain in units other than the paper's metres gets a one-line warning first, on stderr."""
    from rich.console import Console
    from rich.table import Table

    from ..config import merge
    from ..experiment.mapping import MapConfig, run_map, write_map
    from ..gp.kernels import KERNELS
    from ..outputs import check_writable
    from .terrain_notice import load_terrain

    flags: list[str] = list(overrides or [])
    if kernel is not None:
        KERNELS.get(kernel)
        flags.append(f"gp.kernel={kernel}")
    if samples is not None:
        flags.append(f"sampling.samples={samples}")
    if sparse is not None:
        flags.append(f"gp.sparse={'true' if sparse else 'false'}")
    cfg = merge(MapConfig(), config, flags)
    check_writable(out)
    terr = load_terrain(terrain, rescale_elevation)
    console = Console(stderr=True)
    with console.status(f"fitting {cfg.gp.kernel} GP to {cfg.sampling.samples} samples of {terr.name}"):
        result = run_map(terr, cfg, seed)
        paths = write_map(result, out)
    table = Table(title=f"map of {terr.name} with the {cfg.gp.kernel} kernel (seed {seed})", title_justify="left")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in result.metrics.items():
        table.add_row(key, f"{value:.4g}")
    for key in ("fit_s", "predict_s", "compile_s"):
        table.add_row(key, f"{result.timings[key]:.3f}")
    Console().print(table)
    for p in paths:
        typer.echo(f"wrote {p}")
