"""`experiment.feasibility`: whether start and goal are joined on the true map with room for the feet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipednav_cli.errors import ConfigError
from bipednav_cli.experiment.feasibility import (
    SNAP_RADIUS_M,
    check_route,
    footprint_grid,
    route_exists,
    route_problem,
)
from bipednav_cli.terrain import EMBEDDED_TERRAINS, Terrain, load_named

LIMITS = {"z_safe": 0.15, "foot_offset_m": 0.135}
START, GOAL = (-5.0, -6.0, math.pi / 4), (6.0, 6.0)
WALL_COLUMN = 25  # x = 0.2 m, between the start (x = -5) and the goal (x = 6)


def walled(gap_rows: range = range(0)) -> Terrain:
    """A flat 50 x 50 map with a 0.5 m north-south wall one node thick, open on `gap_rows`."""
    z = np.zeros((50, 50))
    z[:, WALL_COLUMN] = 0.5
    z[list(gap_rows), WALL_COLUMN] = 0.0
    return Terrain("walled", z)


def test_a_wall_between_start_and_goal_has_no_route():
    check = check_route(walled(), START, GOAL, **LIMITS)
    assert not check and not check.joined
    assert check.reason == "untraversable ground separates them"
    assert not route_exists(walled(), START, GOAL, **LIMITS)


def test_a_gap_in_the_wall_joins_them():
    # three nodes (1.2 m) open: the middle one has free ground 0.135 m to either side
    assert route_exists(walled(range(39, 42)), START, GOAL, **LIMITS)
    assert check_route(walled(range(39, 42)), START, GOAL, **LIMITS).reason is None


def test_a_gap_too_narrow_for_the_feet():
    # a one- or two-node gap: each open node has the wall a node away north or south, and the
    # footprint probe 0.135 m towards it reads 0.5 m * 0.135 / (20 / 49) = 0.165 m > z_safe
    for rows in (range(40, 41), range(40, 42)):
        assert not route_exists(walled(rows), START, GOAL, **LIMITS)
        assert route_exists(walled(rows), START, GOAL, z_safe=0.15, foot_offset_m=0.0)


def test_start_and_goal_snap_to_the_nearest_free_node_within_half_a_metre():
    z = np.zeros((50, 50))
    t = Terrain("t", z)
    ix, iy = int(np.argmin(np.abs(t.x_m - -5.0))), int(np.argmin(np.abs(t.y_m - -6.0)))
    z[iy, ix] = 0.5  # the start's own node is a spike; its neighbours 0.41 m away are free
    check = check_route(Terrain("spike", z), START, GOAL, z_safe=0.15, foot_offset_m=0.0)
    assert check.joined and check.start_node != (t.x_m[ix], t.y_m[iy])
    assert math.dist(check.start_node, START[:2]) <= SNAP_RADIUS_M
    assert check.goal_node == pytest.approx((t.x_m[39], t.y_m[39]))  # (6, 6)'s nearest node
    block = np.zeros((50, 50))
    block[8:20, 8:18] = 0.5  # x in [-6.7, -3.1], y in [-6.7, -2.2] m: the start deep inside
    check = check_route(Terrain("block", block), START, GOAL, **LIMITS)
    assert not check and check.reason == f"the start has no room for the feet within {SNAP_RADIUS_M:g} m"
    assert check.start_node is None
    assert not route_exists(Terrain("block", block), GOAL, START, **LIMITS)


def test_a_point_off_the_terrain_has_no_route():
    flat = Terrain("flat", np.zeros((50, 50)))
    assert check_route(flat, (-10.3, 0.0), GOAL, **LIMITS).reason == "the start lies off the terrain"
    assert check_route(flat, START, (0.0, 11.0), **LIMITS).reason == "the goal lies off the terrain"
    # corners are on it, but a foot beside them would stand off it
    assert check_route(flat, (-10.0, -10.0), (10.0, 10.0), **LIMITS).reason.startswith("the start has no room")
    assert route_exists(flat, (-9.5, -9.5), (9.5, 9.5), **LIMITS)


def test_route_problem_is_one_line_naming_terrain_start_and_goal():
    assert route_problem(walled(range(39, 42)), START, GOAL, **LIMITS) is None
    message = route_problem(walled(), START, GOAL, **LIMITS)
    assert "\n" not in message
    assert message.startswith("no safe route from start (-5, -6) to goal (6, 6) on terrain 'walled'")
    assert "even with the map known" in message and "untraversable ground separates them" in message
    assert "z_safe 0.15 m" in message and "foot offset 0.135 m" in message


def test_footprint_grid_is_the_highest_height_around_each_node():
    z = np.random.default_rng(4).uniform(0, 0.5, size=(20, 30))
    t = Terrain("t", z, (0.0, 29.0, 0.0, 19.0))  # unit node spacing
    foot = footprint_grid(t, 0.5)
    assert foot.shape == t.shape and foot.name == "t:footprint"
    assert np.all(foot.elevation_m >= z - 1e-12)  # bilinear at a node rounds in the last bits
    # the probe 0.5 m east of an interior node is the mean of it and its eastern neighbour
    assert foot.elevation_m[5, 5] >= 0.5 * (z[5, 5] + z[5, 6]) - 1e-15
    border = np.ones(z.shape, bool)
    border[1:-1, 1:-1] = False  # a foot 0.5 m beyond a border node stands off the map
    assert np.all(foot.elevation_m[border] == foot.elevation_m[~border].max() + 1.0)
    np.testing.assert_allclose(footprint_grid(t, 0.0).elevation_m, z, rtol=0, atol=1e-12)


@pytest.mark.parametrize("limits", [
    {"z_safe": math.nan, "foot_offset_m": 0.1},
    {"z_safe": 0.15, "foot_offset_m": -0.1},
    {"z_safe": 0.15, "foot_offset_m": 0.1, "snap_radius_m": -1.0},
])
def test_bad_limits_are_config_errors(limits):
    with pytest.raises(ConfigError) as excinfo:
        check_route(walled(), START, GOAL, **limits)
    assert "\n" not in str(excinfo.value) and "route check" in str(excinfo.value)


@pytest.mark.parametrize("name", [*EMBEDDED_TERRAINS, "N17E102", "N24W102", "N37W112"])
def test_shipped_default_tasks_have_a_route(name):
    t = load_named(name)
    assert route_problem(t, t.default_start, t.default_goal, **LIMITS) is None


def test_n24w102_research_code_task_is_cut_by_a_thin_crest():
    # The research code's task (-5, -9) -> (6, 3) is cut off on our grid at z_safe 0.15 m, with or
    # without the footprint: the start's region touches the goal's only through nodes at 0.1516
    # and 0.1535 m; it joins at z_safe 0.155 m. The manifest keeps its goal, not its start.
    t = load_named("N24W102")
    assert t.default_goal == (6.0, 3.0) and t.default_start[:2] != (-5.0, -9.0)
    start, goal = (-5.0, -9.0, 0.83), t.default_goal
    assert not route_exists(t, start, goal, z_safe=0.15, foot_offset_m=0.0)
    assert route_exists(t, start, goal, z_safe=0.155, foot_offset_m=0.135)


def test_a_run_without_a_safe_route_is_refused_before_any_work(tmp_path, capsys):
    import numpy as np

    from cli_helpers import run_cli

    z = np.zeros((50, 50))
    z[:, 24:26] = 0.4  # a wall across the whole map
    path = tmp_path / "walled.npy"
    np.save(path, z)
    for command in (["simulate", "--kernel", "rbf"],):
        code, _, err = run_cli([*command, "--terrain", str(path), "--start", "-5", "0", "0", "--goal", "5", "0",
                                "--out", str(tmp_path / "o")], capsys)
        assert code == 1 and "no safe route" in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "o").exists()


def test_a_sweep_records_a_run_without_a_route_as_no_route(tmp_path):
    import numpy as np

    from bipednav_cli.experiment.navigation import NavigationConfig  # noqa: F401
    from bipednav_cli.experiment.episode import EpisodeConfig
    from bipednav_cli.experiment.sweep_worker import RunJob, execute_run
    from bipednav_cli.terrain import Terrain

    z = np.zeros((50, 50))
    z[:, 24:26] = 0.4
    terrain = Terrain("walled", z, default_start=(-5.0, 0.0, 0.0), default_goal=(5.0, 0.0))
    out = execute_run(RunJob("rbf__walled__seed0", "rbf", "walled", 0, 20, 0, EpisodeConfig(), terrain))
    assert out.error is None and out.row["outcome"] == "no_route" and out.row["reached_goal"] is False
    assert "no safe route" in out.row["reason"]
