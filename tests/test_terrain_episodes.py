"""End to end on the shipped terrains: one episode (`bipednav simulate`'s Algorithm 1, default
settings, pipm backend) per terrain reaches the goal at a seed measured to reach it, and a task
with no safe route is refused before any work. The episodes take 25 s to a minute and a half on
two cores: N24W102's, the shortest, runs in `make test`; the others are marked `slow` and run
with `make test-slow`."""

from __future__ import annotations

import pytest

from bipednav_cli.config import merge
from bipednav_cli.experiment.episode import EpisodeConfig, run_episode
from bipednav_cli.experiment.feasibility import config_route_problem
from bipednav_cli.runtime import enable_float64
from bipednav_cli.terrain import load_named

SLOW = pytest.mark.slow
REACHES = [
    pytest.param("N24W102", "rbf", 0),
    pytest.param("ridge", "rbf", 0, marks=SLOW),
    pytest.param("rolling", "rbf", 0, marks=SLOW),
    pytest.param("N37W112", "rbf", 0, marks=SLOW),
    pytest.param("hills", "rbf", 0, marks=SLOW),
    pytest.param("N17E102", "rbf", 0, marks=SLOW),
]
"""(terrain, kernel, seed) that reached the goal in `bipednav benchmark --kernel all --terrain all
--seeds 3` (see the README's study): 79, 110, 111, 111, 123 and 130 steps."""


@pytest.mark.parametrize(("terrain", "kernel", "seed"), REACHES)
def test_an_episode_reaches_the_goal_on_a_shipped_terrain(terrain, kernel, seed):
    enable_float64()
    cfg = merge(EpisodeConfig(), None, [f"gp.kernel={kernel}"])
    t = load_named(terrain)
    assert config_route_problem(t, t.default_start, t.default_goal, cfg) is None
    result = run_episode(t, cfg, seed)
    assert result.reached_goal, result.reason
    assert result.category == "reached"
    # never a step onto ground above z_safe, never a fall
    assert not any(e["fell"] or e["untraversable"] for e in result.executed)
    assert result.footholds[:, 2].max() <= cfg.safety_limits().z_safe


def test_a_task_with_no_safe_route_is_refused_before_any_work():
    # N24W102's research-code start, cut off from its goal on our grid (terrains/README.md)
    t = load_named("N24W102")
    problem = config_route_problem(t, (-5.0, -9.0, 0.83), t.default_goal, EpisodeConfig())
    assert problem is not None and "no safe route" in problem
    assert config_route_problem(t, t.default_start, t.default_goal, EpisodeConfig()) is None
