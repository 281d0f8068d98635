"""The picture of a plan: the map, untraversable cells, the global tree and path, the local
candidates with the chosen one, and the footsteps."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plan_figure(res, out_path: Path) -> Path:
    """Draw a `PlanResult` (experiment.plan_job) to the PNG `out_path`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    gm = res.grid_map
    z = gm.mean.elevation_m
    x0, x1, y0, y1 = gm.extent_m
    dx, dy = gm.mean.cell_size_m
    z_safe = res.config.limits.z_safe
    fig = Figure(figsize=(9, 8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    im = ax.imshow(z, origin="lower", extent=(x0 - dx / 2, x1 + dx / 2, y0 - dy / 2, y1 + dy / 2),
                   cmap="terrain", interpolation="nearest")
    fig.colorbar(im, ax=ax, label=("true" if res.map_kind == "true" else f"{res.map_kind} GP mean") + " height (m)")
    blocked = z > z_safe
    if blocked.any() and not blocked.all():
        ax.contourf(gm.mean.x_m, gm.mean.y_m, blocked.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
        ax.contour(gm.mean.x_m, gm.mean.y_m, z, levels=[z_safe], colors="black", linewidths=0.8)
    tree = res.global_plan.result.tree
    if tree is not None and len(tree.vertices) > 1:
        child = np.flatnonzero(tree.parents >= 0)
        segs = np.stack([tree.vertices[tree.parents[child], :2], tree.vertices[child, :2]], axis=1)
        ax.add_collection(LineCollection(segs, colors="0.35", linewidths=0.3, alpha=0.5, label="global tree"))
    path = res.global_plan.path
    if path.size:
        ax.plot(path[:, 0], path[:, 1], color="white", lw=1.6, label="global path")
    if len(res.local_targets):
        ax.plot(res.local_targets[:, 0], res.local_targets[:, 1], "o", color="orange", ms=5, label="local waypoints")
    for lp in res.local_plans:
        for j, cand in enumerate(lp.candidates):
            p = cand.smoothed.path
            if p.size and j != lp.chosen_index:
                ax.plot(p[:, 0], p[:, 1], color="magenta", lw=0.7, alpha=0.7)
        if lp.chosen_index is not None:
            ax.plot(lp.path[:, 0], lp.path[:, 1], color="red", lw=1.6)
    sp = res.step_plan
    if sp is not None:
        left = np.array([f == "left" for f in sp.foot])
        ax.plot(sp.footsteps[left, 0], sp.footsteps[left, 1], "^", color="blue", ms=3, label="left foot")
        ax.plot(sp.footsteps[~left, 0], sp.footsteps[~left, 1], "v", color="cyan", ms=3, label="right foot")
    ax.plot([], [], color="magenta", lw=0.7, label="local candidates")
    ax.plot([], [], color="red", lw=1.6, label="chosen local plan")
    ax.plot([res.start[0]], [res.start[1]], "^", color="red", ms=10, mec="white", label="start")
    ax.plot([res.goal[0]], [res.goal[1]], "*", color="gold", ms=14, mec="black", label="goal")
    ax.set_xlim(x0 - dx / 2, x1 + dx / 2)
    ax.set_ylim(y0 - dy / 2, y1 + dy / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{res.terrain.name}, {res.map_kind} map, seed {res.seed}: {res.message}", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4, fontsize=7, frameon=False)
    fig.tight_layout()
    out_path = Path(out_path)
    fig.savefig(out_path, format="png", dpi=110)
    return out_path
