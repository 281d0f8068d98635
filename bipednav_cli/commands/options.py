"""Options shared by several subcommands."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

ConfigFile = Annotated[
    Optional[Path],
    typer.Option("--config", help="YAML file of config sections (see README).", dir_okay=False),
]
Overrides = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Dotted override, e.g. --set gp.iterations_initial=100 (repeatable)."),
]
Seed = Annotated[int, typer.Option("--seed", min=0, help="Run seed; every random stream derives from it.")]
OutDir = Annotated[Path, typer.Option("--out", help="Output folder (created; files appear all at once).")]
