"""The picture of an episode: the paper's Fig. 8 panels with the robot's CoM path and footholds."""

from __future__ import annotations

from pathlib import Path

from .figures import map_figure


def run_figure(result, out_path: Path) -> Path:
    """Draw an `EpisodeResult` (experiment.episode): true map, final GP mean, GP std and
    |error|, the observed locations, the achieved CoM path and the footholds, to PNG."""
    outcome = "reached the goal" if result.reached_goal else "failed"
    title = (f"{result.terrain.name} / {result.config.gp.kernel} / seed {result.seed}: {outcome}, "
             f"{int(result.metrics['steps'])} steps")
    return map_figure(result.terrain, result.samples_xy, result.final_mean, result.final_var, out_path,
                      title=title, path_xy=result.com_path[:, :2], footholds_xy=result.footholds[:, :2],
                      goal_xy=result.goal)
