"""Figures: the paper's Fig. 8 panels (true map, GP mean, GP std, absolute error)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..terrain import Terrain


def map_figure(terrain: Terrain, X_train: np.ndarray, mean: np.ndarray, var: np.ndarray,
               out_path: Path, *, title: str = "", path_xy: np.ndarray | None = None,
               footholds_xy: np.ndarray | None = None, goal_xy: np.ndarray | None = None) -> Path:
    """Four panels over the grid: ground truth, GP mean, GP std and |mean - truth|, the observed
    locations marked (and a robot path, its footholds and the goal, if given), written as a PNG
    to `out_path`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    shape = terrain.shape
    z = terrain.elevation_m
    mu = np.asarray(mean).reshape(shape)
    sd = np.sqrt(np.asarray(var)).reshape(shape)
    err = np.abs(mu - z)
    x0, x1, y0, y1 = terrain.extent_m
    dx, dy = terrain.cell_size_m
    extent = (x0 - dx / 2, x1 + dx / 2, y0 - dy / 2, y1 + dy / 2)
    vmin, vmax = float(z.min()), float(z.max())

    fig = Figure(figsize=(16, 4.4))
    FigureCanvasAgg(fig)
    panels = [("ground truth (m)", z, "terrain", (vmin, vmax)), ("GP mean (m)", mu, "terrain", (vmin, vmax)),
              ("GP std (m)", sd, "viridis", (None, None)), ("|error| (m)", err, "magma", (0.0, None))]
    for i, (label, data, cmap, (lo, hi)) in enumerate(panels):
        ax = fig.add_subplot(1, 4, i + 1)
        im = ax.imshow(data, origin="lower", extent=extent, cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        ax.scatter(X_train[:, 0], X_train[:, 1], s=3, c="white", edgecolors="black", linewidths=0.2)
        if path_xy is not None:
            ax.plot(path_xy[:, 0], path_xy[:, 1], color="red", lw=1.2)
        if footholds_xy is not None and len(footholds_xy):
            ax.scatter(footholds_xy[:, 0], footholds_xy[:, 1], s=2, c="black")
        if goal_xy is not None:
            ax.plot(goal_xy[0], goal_xy[1], marker="*", color="gold", markersize=12, markeredgecolor="black")
        ax.set_title(label)
        ax.set_xlabel("x (m)")
        if i == 0:
            ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out_path = Path(out_path)
    fig.savefig(out_path, format="png", dpi=100)
    return out_path
