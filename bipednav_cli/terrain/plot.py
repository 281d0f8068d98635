"""A picture of one terrain: a heat map in metres with its untraversable nodes, start and goal."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from ..outputs import atomic_file
from .grid import Terrain


def render_png(terrain: Terrain, out_path: Path, *, z_safe: float = 0.15, dpi: int = 120) -> Path:
    """Draw `terrain` to the PNG `out_path`, atomically, and return the path.

    Each node is a pixel centred on it; the region of nodes with elevation_m > z_safe is hatched
    and its z = z_safe contour outlined; the default start (triangle, with a heading arrow) and goal
    (star) are marked; the title gives the untraversable share and the terrain's description. Raises `OutputError` if `out_path` cannot be written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    x, y, z = terrain.x_m, terrain.y_m, terrain.elevation_m
    dx, dy = terrain.cell_size_m
    x_min, x_max, y_min, y_max = terrain.extent_m
    blocked = terrain.untraversable(z_safe)

    fig = Figure(figsize=(6.4, 5.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    image = ax.imshow(
        z,
        origin="lower",
        extent=(x_min - dx / 2, x_max + dx / 2, y_min - dy / 2, y_max + dy / 2),
        cmap="terrain",
        interpolation="nearest",
    )
    fig.colorbar(image, ax=ax, label="elevation (m)")
    if blocked.all():
        ax.add_patch(
            Rectangle((x_min, y_min), x_max - x_min, y_max - y_min, fill=False, hatch="//", lw=0)
        )
    elif blocked.any():
        ax.contourf(x, y, blocked.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
        ax.contour(x, y, z, levels=[z_safe], colors="black", linewidths=1.0)
    sx, sy, heading = terrain.default_start
    gx, gy = terrain.default_goal
    arrow_m = 0.08 * (x_max - x_min)
    ax.plot([sx], [sy], marker="^", markersize=9, color="red", markeredgecolor="white", label="start")
    ax.annotate(
        "",
        xy=(sx + arrow_m * math.cos(heading), sy + arrow_m * math.sin(heading)),
        xytext=(sx, sy),
        arrowprops={"arrowstyle": "->", "color": "red", "lw": 1.5},
    )
    ax.plot([gx], [gy], marker="*", markersize=14, color="gold", markeredgecolor="black", label="goal")
    ax.set_xlim(x_min - dx / 2, x_max + dx / 2)
    ax.set_ylim(y_min - dy / 2, y_max + dy / 2)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8, frameon=False)
    share = terrain.untraversable_fraction(z_safe)
    title = f"{terrain.name}: {share:.1%} above z_safe = {z_safe:g} m (hatched)"
    # a long description wraps rather than running past the colour bar
    lines = [title, *textwrap.wrap(terrain.description, 70)]
    ax.set_title("\n".join(lines), fontsize=9)
    out_path = Path(out_path)
    with atomic_file(out_path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return out_path
