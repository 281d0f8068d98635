"""The picture of a plan: the map, untraversable cells, the global tree and path, the local
candidates with the chosen one, and the footsteps; with an execution, the walked CoM apex path
and footholds over the planned ones, and a panel of the lateral deviation per step."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plan_figure(res, out_path: Path, execution=None) -> Path:
    """Draw a `PlanResult` (experiment.plan_job) to the PNG `out_path`; with `execution` (a
    `sim.Execution` of its step plan) also the walk: the executed CoM apex path and footholds
    over the planned ones, a cross where it stopped on a fall or an untraversable foothold, and
    below the map the lateral deviation Delta y of each step."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    gm = res.grid_map
    z = gm.mean.elevation_m
    x0, x1, y0, y1 = gm.extent_m
    dx, dy = gm.mean.cell_size_m
    z_safe = res.config.limits.z_safe
    walked = execution is not None and res.step_plan is not None and len(execution.steps) > 0
    fig = Figure(figsize=(9, 11.5) if walked else (9, 8))
    FigureCanvasAgg(fig)
    image_extent = (x0 - dx / 2, x1 + dx / 2, y0 - dy / 2, y1 + dy / 2)
    if walked:
        grid = fig.add_gridspec(2, 2, height_ratios=[4, 1.7])
        ax = fig.add_subplot(grid[0, :])
        ax_zoom, ax_dev = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
        ax_zoom.imshow(z, origin="lower", extent=image_extent, cmap="terrain", interpolation="nearest",
                       vmin=float(z.min()), vmax=float(z.max()))
    else:
        ax = fig.add_subplot()
    im = ax.imshow(z, origin="lower", extent=image_extent, cmap="terrain", interpolation="nearest")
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
    if walked:
        _draw_walk(ax, sp, execution, labels=True)
        _draw_walk(ax_zoom, sp, execution, labels=False)
        _zoom_on_walk(ax_zoom, sp, execution)
        _draw_deviation(ax_dev, execution)
    ax.plot([], [], color="magenta", lw=0.7, label="local candidates")
    ax.plot([], [], color="red", lw=1.6, label="chosen local plan")
    ax.plot([res.start[0]], [res.start[1]], "^", color="red", ms=10, mec="white", label="start")
    ax.plot([res.goal[0]], [res.goal[1]], "*", color="gold", ms=14, mec="black", label="goal")
    ax.set_xlim(x0 - dx / 2, x1 + dx / 2)
    ax.set_ylim(y0 - dy / 2, y1 + dy / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    title = f"{res.terrain.name}, {res.map_kind} map, seed {res.seed}: {res.message}"
    if execution is not None:
        title += "\n" + _walk_caption(execution)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4, fontsize=7, frameon=False)
    fig.tight_layout()
    out_path = Path(out_path)
    fig.savefig(out_path, format="png", dpi=110)
    return out_path


def _walk_caption(execution) -> str:
    n, m = len(execution.steps), execution.planned_steps
    if execution.completed:
        return f"{execution.backend}: walked all {m} steps"
    return f"{execution.backend}: walked {n} of {m} steps" + (f", {execution.reason}" if execution.reason else "")


def _walk_points(sp, execution) -> tuple[np.ndarray, np.ndarray]:
    """(executed apexes, executed footholds) from apex / footstep 0 on, xy; NaN rows where a
    step has none (a fall before the apex or before the touchdown)."""
    steps = execution.steps
    apexes = np.array([sp.apex_position[0, :2]] + [s.achieved_apex_m[:2] for s in steps], dtype=np.float64)
    holds = np.array([sp.footsteps[0, :2]] + [s.foothold_m[:2] for s in steps], dtype=np.float64)
    return apexes, holds


def _draw_walk(ax, sp, execution, *, labels: bool) -> None:
    """The planned and executed CoM apex paths, the planned footsteps (in the zoom) and the
    executed footholds, and a cross where the walk stopped on a fall or untraversable ground."""
    steps = execution.steps
    n = len(steps)

    def label(text: str) -> str | None:
        return text if labels else None

    planned = sp.apex_position[: n + 1, :2]
    ax.plot(planned[:, 0], planned[:, 1], "--", color="black", lw=0.9, label=label("planned CoM apexes"))
    if not labels:
        left = np.array([f == "left" for f in sp.foot])
        ax.plot(sp.footsteps[left, 0], sp.footsteps[left, 1], "^", color="blue", ms=4)
        ax.plot(sp.footsteps[~left, 0], sp.footsteps[~left, 1], "v", color="cyan", ms=4)
    apexes, holds = _walk_points(sp, execution)
    ok = np.all(np.isfinite(apexes), axis=1)
    ax.plot(apexes[ok, 0], apexes[ok, 1], "-", color="lime", lw=1.2,
            label=label(f"executed CoM apexes ({execution.backend})"))
    ok_h = np.all(np.isfinite(holds), axis=1)
    ax.plot(holds[ok_h, 0], holds[ok_h, 1], "o", mfc="none", mec="orangered", ms=5, mew=0.9,
            label=label("executed footholds"))
    if steps and not steps[-1].ok:
        # Where it stopped: its foothold if the foot landed, else its last apex.
        where = holds[-1] if ok_h[-1] else apexes[ok][-1]
        ax.plot([where[0]], [where[1]], "X", color="red", ms=11, mec="white",
                label=label("fell" if steps[-1].fell else "untraversable foothold"))


def _zoom_on_walk(ax, sp, execution) -> None:
    """Frame the walked part of the plan with a margin, equal aspect."""
    n = len(execution.steps)
    apexes, holds = _walk_points(sp, execution)
    pts = np.concatenate([sp.apex_position[: n + 1, :2], sp.footsteps[: n + 1, :2], apexes, holds])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 + 0.2, 0.4)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("the walk, planned and executed", fontsize=8)


def _draw_deviation(ax, execution) -> None:
    """Delta y per step walked; a dotted red line at a step that fell or landed badly."""
    from matplotlib.ticker import MaxNLocator

    steps = execution.steps
    k = np.array([s.index for s in steps], dtype=np.int64)
    dy = np.array([s.lateral_deviation_m for s in steps], dtype=np.float64)
    ax.axhline(0.0, color="0.6", lw=0.6)
    if len(steps):
        ax.plot(k, dy, "o-", color="green", ms=3, lw=0.8)
    for s in steps:
        if not s.ok:
            ax.axvline(s.index, color="red", lw=0.8, ls=":")
    ax.set_xlim(-0.5, max(execution.planned_steps, 1) - 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("step k (apex k to k + 1)")
    ax.set_ylabel("lateral deviation (m)")
    ax.set_title("achieved minus planned apex, robot's left axis", fontsize=8)
