"""The compiled foothold walk (`planning.grid_walk`) gives the NumPy formulas' answers bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipednav_cli.experiment.maps import FootprintMap, GridMap
from bipednav_cli.locomotion import default_limits
from bipednav_cli.planning import grid_walk
from bipednav_cli.planning.footholds import FootholdRule, edges_walkable
from bipednav_cli.terrain import Terrain

from planning_helpers import VectorisedOnly

LIMITS = default_limits()
RESOLUTION_M = 0.1


def rough_terrain(seed: int = 3) -> Terrain:
    """Hills with noise on a 50 x 50 grid over 20 m: some edges pass dz_safe, some do not."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-10.0, 10.0, 50)
    xx, yy = np.meshgrid(x, x)
    z = 0.1 * np.sin(1.3 * xx) * np.cos(0.7 * yy) + 0.04 * rng.standard_normal(xx.shape)
    return Terrain("rough", z, (-10.0, 10.0, -10.0, 10.0))


def random_edges(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n edges of lengths 0 to 1 m in every direction, some starting or ending off the map."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-10.5, 10.5, (n, 2))
    angle = rng.uniform(-math.pi, math.pi, n)
    length = rng.choice([0.0, 0.05, LIMITS.d_safe, 0.3, 0.6, 1.0], n) * rng.uniform(0.9, 1.1, n)
    return a, a + length[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


def test_bilinear_at_is_terrain_height_bit_for_bit():
    terrain = rough_terrain()
    z, (x_min, x_max, y_min, y_max) = terrain.bilinear_grid
    rng = np.random.default_rng(0)
    points = np.vstack([rng.uniform(-11.0, 11.0, (5000, 2)), terrain.grid_points()[::7],
                        [[np.inf, 0.0], [-np.inf, 3.0]]])
    ours = [grid_walk.bilinear_at(z, x_min, y_min, x_max - x_min, y_max - y_min, x, y) for x, y in points]
    assert np.array_equal(np.array(ours), terrain.height(points))
    assert math.isnan(grid_walk.bilinear_at(z, x_min, y_min, x_max - x_min, y_max - y_min, math.nan, 0.0))


def test_ground_is_the_rules_ground_bit_for_bit():
    terrain = rough_terrain()
    elevation = terrain.elevation_m.copy()
    elevation[20, 20] = np.nan
    # an unknown node, which a Terrain refuses but the rule answers for: probes near it are NaN
    object.__setattr__(terrain, "elevation_m", elevation)
    rule = FootholdRule(terrain, LIMITS)
    rng = np.random.default_rng(1)
    states = np.column_stack([rng.uniform(-10.5, 10.5, (4000, 2)), rng.uniform(-math.pi, math.pi, 4000)])
    states[:50, :2] = terrain.grid_points()[20 * 50 + 20] + rng.uniform(-0.5, 0.5, (50, 2))
    expected = rule.ground(states)
    out = np.empty(4)
    got = []
    for x, y, theta in states:
        grid_walk._ground(*rule.grid, x, y, np.cos(theta), np.sin(theta), rule.offset_m, rule.radius_m, out)
        got.append(out.copy())
    got = np.array(got)
    assert np.isnan(expected).any()
    assert np.array_equal(np.isnan(got), np.isnan(expected))
    assert np.array_equal(got[~np.isnan(got)], expected[~np.isnan(expected)])


@pytest.mark.parametrize("make_map", [lambda t: t, lambda t: GridMap.true_map(t, 0.01)], ids=["terrain", "gridmap"])
def test_compiled_walk_agrees_with_numpy(make_map):
    terrain = rough_terrain()
    height_map = make_map(terrain)
    compiled = FootholdRule(height_map, LIMITS)
    numpy_only = FootholdRule(VectorisedOnly(terrain), LIMITS)
    assert compiled.grid is not None and numpy_only.grid is None
    a, b = random_edges(3000, seed=2)

    def walk(rule, size):
        # a batch's stations follow its longest edge, so both rules see the same batches
        return [bool(v) for i in range(0, len(a), size)
                for v in edges_walkable(rule, a[i:i + size], b[i:i + size], LIMITS.d_safe, RESOLUTION_M)]

    for size in (1, 7, 3000):
        expected = walk(numpy_only, size)
        assert 0.2 < np.mean(expected) < 0.95  # both answers are common
        assert walk(compiled, size) == expected


def test_only_bilinear_maps_take_the_compiled_walk():
    terrain = rough_terrain()
    grid = GridMap.true_map(terrain, 0.01)
    assert FootholdRule(terrain, LIMITS).grid is not None
    assert FootholdRule(grid, LIMITS).grid is not None
    # footholds on a footprint map are read on the map it dilates, which is bilinear
    assert FootholdRule(FootprintMap(grid, 0.135), LIMITS).grid is not None
    assert FootholdRule(VectorisedOnly(terrain), LIMITS).grid is None
