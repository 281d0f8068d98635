"""Options shared by several subcommands, defined once.

Names the registries hold are checked against the registry when a command runs, so an unknown
one is refused with the registry's list. The simulator registry also writes its names into the
help; the kernel registry does not (importing it loads JAX, seconds for every `--help`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..sim import SIMULATORS


def _finite(value):
    """Refuse NaN and infinities in a tuple of numbers: a usage error, not a plan."""
    if value is not None and not all(math.isfinite(v) for v in value):
        raise typer.BadParameter(f"{' '.join(str(v) for v in value)} is not a finite position")
    return value


def output_path(value: str) -> Path:
    """`--out`'s text as a path; an empty one (an unset shell variable, say) is refused rather
    than taken as the current folder."""
    if not str(value).strip():
        raise typer.BadParameter("needs a path; got an empty string")
    return Path(value)


def output_file_path(value: str) -> Path:
    """`output_path` for an option that names a file: a folder is refused too, and anything else
    that is not a regular file (a device, a pipe), before any output is written."""
    path = output_path(value)
    if path.is_dir():
        raise typer.BadParameter(f"{path} is a folder; give a file name")
    if path.exists() and not path.is_file():
        raise typer.BadParameter(f"{path} is not a regular file (a device or a pipe); give a file name")
    return path


def png_file_path(value: str) -> Path:
    """`output_file_path` for a PNG figure: the name must end in .png."""
    path = output_file_path(value)
    if path.suffix.lower() != ".png":
        raise typer.BadParameter(f"{path} does not end in .png; the figure is written as PNG")
    return path


ConfigFile = Annotated[
    Optional[Path],
    typer.Option("--config", help="YAML file of config sections (see README).", dir_okay=False),
]
Overrides = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Dotted override, e.g. --set gp.iterations_initial=100 (repeatable)."),
]
Seed = Annotated[int, typer.Option("--seed", min=0, help="Run seed; every random stream derives from it.")]
OutDir = Annotated[Path, typer.Option("--out", parser=output_path, help="Output folder (created; files appear all at once).")]
TerrainName = Annotated[str, typer.Option("--terrain", help="Terrain name or file (see `bipednav terrains list`).")]
Start = Annotated[
    Optional[tuple[float, float, float]],
    typer.Option("--start", callback=_finite, help="Start X Y THETA (m, m, rad); default the terrain's."),
]
Goal = Annotated[
    Optional[tuple[float, float]],
    typer.Option("--goal", callback=_finite, help="Goal X Y (m); default the terrain's."),
]
Backend = Annotated[
    Optional[str],
    typer.Option("--backend", help=f"Simulator backend: {', '.join(SIMULATORS.names())}."),
]
ModelError = Annotated[
    Optional[str],
    typer.Option("--model-error", help="Model-error GP: default (learnt from the MuJoCo biped), pipm (from the "
                                       "point mass), zero, or a model.json/model.npz path (for a backend the "
                                       "model-error GP perturbs)."),
]
Kernel = Annotated[Optional[str], typer.Option("--kernel", help="Terrain GP kernel (default: the config's gp.kernel, ak; an unknown name lists the registry's).")]
Video = Annotated[
    Optional[Path],
    typer.Option("--video", help="Write a video of the walk (.gif, or .mp4 with imageio-ffmpeg), "
                                 "for a backend that records one (mujoco).", dir_okay=False),
]
RescaleElevation = Annotated[
    bool,
    typer.Option(
        "--rescale-elevation",
        help="Min-max each .npy/.csv terrain onto the paper's 0 to 0.5 m instead of reading its "
        "numbers as metres (images and SRTM tiles are always scaled so).",
    ),
]
