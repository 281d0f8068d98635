"""The compiled look-ups (`planning.grid_kernels`) give the maps' and the NumPy formulas' answers bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipednav_cli.experiment.maps import FootprintMap, GridMap
from bipednav_cli.locomotion import default_limits
from bipednav_cli.planning import grid_kernels
from bipednav_cli.planning.footholds import FootholdRule, edges_walkable
from bipednav_cli.planning.geometry import segments_traversable
from bipednav_cli.planning.validity import HeightLimit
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


class PointsOnly(VectorisedOnly):
    """A map with the one-point look-ups of its base but no `grid_lookup`, so the planners take
    their Python one-point paths (as before the compiled kernels)."""

    def height_at(self, x, y):
        return self._base.height_at(x, y)

    def contains_at(self, x, y):
        return self._base.contains_at(x, y)

    @property
    def point_height(self):
        return self._base.point_height


def random_edges(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n edges of lengths 0 to 1 m in every direction, some starting or ending off the map."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-10.5, 10.5, (n, 2))
    angle = rng.uniform(-math.pi, math.pi, n)
    length = rng.choice([0.0, 0.05, LIMITS.d_safe, 0.3, 0.6, 1.0], n) * rng.uniform(0.9, 1.1, n)
    return a, a + length[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


def test_bilinear_at_is_terrain_height_bit_for_bit():
    terrain = rough_terrain()
    z, x_min, x_max, y_min, y_max, _ = terrain.grid_lookup
    rng = np.random.default_rng(0)
    points = np.vstack([rng.uniform(-11.0, 11.0, (5000, 2)), terrain.grid_points()[::7],
                        [[np.inf, 0.0], [-np.inf, 3.0]]])
    ours = [grid_kernels.bilinear_at(z, x_min, x_max, y_min, y_max, x, y) for x, y in points]
    assert np.array_equal(np.array(ours), terrain.height(points))
    assert math.isnan(grid_kernels.bilinear_at(z, x_min, x_max, y_min, y_max, math.nan, 0.0))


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
    expected = FootholdRule(VectorisedOnly(terrain), LIMITS).ground(states)
    assert rule.grid is not None
    got = np.array([grid_kernels.ground(*rule.grid, x, y, np.cos(theta), np.sin(theta), rule.offset_m, rule.radius_m)
                    for x, y, theta in states])
    # the rule itself, in a batch and one waypoint at a time
    assert np.array_equal(rule.ground(states), got, equal_nan=True)
    # one waypoint at a time takes its heading's cos and sin from math, as the Python path did
    python = FootholdRule(PointsOnly(terrain), LIMITS)
    assert python.grid is None
    # (where a probe is NaN the Python path also blanked the foot's own height; every test of a
    # step fails on the NaN relief either way)
    one = np.array([rule._ground_at(tuple(row)) for row in states.tolist()])
    before = np.array([python._ground_at(tuple(row)) for row in states.tolist()])
    assert np.array_equal(np.isnan(one[:, 1::2]), np.isnan(before[:, 1::2]))
    known = ~np.isnan(before).any(axis=1)
    assert known.sum() > 3000 and np.array_equal(one[known], before[known])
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


def footprint_maps(terrain: Terrain) -> list:
    """A plain map, a footprint of it, and a footprint that probes another map of the same grid."""
    grid = GridMap.true_map(terrain, 0.01)
    raised = GridMap.from_prediction(terrain, terrain.grid_heights() + 0.02, np.zeros(terrain.grid_heights().shape))
    return [grid, FootprintMap(grid, 0.135), FootprintMap(grid, 0.3, tested=raised)]


@pytest.mark.parametrize("index", [0, 1, 2], ids=["grid", "footprint", "footprint-tested"])
def test_lookup_heights_are_the_maps_bit_for_bit(index):
    terrain = rough_terrain()
    height_map = footprint_maps(terrain)[index]
    lookup = height_map.grid_lookup
    assert lookup is not None and lookup.ring.shape == ((0, 2) if index == 0 else (8, 2))
    rng = np.random.default_rng(4)
    points = np.vstack([rng.uniform(-10.4, 10.4, (4000, 2)), [[-10.0, 0.0], [10.0, 10.0]]])
    ours = np.array([grid_kernels.height_at(*lookup, x, y) for x, y in points])
    assert np.array_equal(ours, [height_map.height_at(x, y) for x, y in points])
    assert np.array_equal(ours, height_map.height(points))
    assert np.isfinite(ours).any()
    assert np.isinf(ours).any() == (index > 0)  # a probe off the map counts as +inf


@pytest.mark.parametrize("index", [0, 1, 2], ids=["grid", "footprint", "footprint-tested"])
def test_compiled_segments_and_points_agree_with_numpy(index):
    terrain = rough_terrain()
    height_map = footprint_maps(terrain)[index]
    numpy_only = VectorisedOnly(height_map)
    a, b = random_edges(3000, seed=5)
    z_safe = 0.1
    expected = segments_traversable(numpy_only, a, b, z_safe, RESOLUTION_M)
    assert 0.2 < expected.mean() < 0.95
    one_by_one = [bool(segments_traversable(height_map, p[None], q[None], z_safe, RESOLUTION_M)[0])
                  for p, q in zip(a, b)]
    per_segment = [bool(segments_traversable(numpy_only, p[None], q[None], z_safe, RESOLUTION_M)[0])
                   for p, q in zip(a, b)]
    assert one_by_one == per_segment
    assert segments_traversable(height_map, a, b, z_safe, RESOLUTION_M).tolist() == expected.tolist()
    limit = HeightLimit(height_map, z_safe)
    assert limit._grid is not None
    points = np.vstack([a, b])
    expected_points = HeightLimit(numpy_only, z_safe).valid(points).tolist()
    assert [limit.valid_xy(x, y) for x, y in points] == expected_points
    assert limit.valid(np.column_stack([points, np.zeros(len(points))])).tolist() == expected_points


def test_a_footprint_of_another_extent_has_no_lookup():
    terrain = rough_terrain()
    grid = GridMap.true_map(terrain, 0.01)
    other = Terrain("other", terrain.elevation_m, (-10.0, 10.0, -10.0, 10.5))
    assert FootprintMap(grid, 0.135, tested=GridMap.true_map(other, 0.01)).grid_lookup is None
    assert FootprintMap(FootprintMap(grid, 0.1), 0.135).grid_lookup is None
    assert HeightLimit(VectorisedOnly(grid), 0.1)._grid is None


def test_first_ok_is_the_first_edge_that_edges_ok_passes():
    terrain = rough_terrain()
    compiled = FootholdRule(GridMap.true_map(terrain, 0.01), LIMITS)
    numpy_only = FootholdRule(VectorisedOnly(terrain), LIMITS)
    rng = np.random.default_rng(6)
    found = set()
    for n in (1, 2, 3, 8, 40):
        for _ in range(60):
            a = np.column_stack([rng.uniform(-10.0, 10.0, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
            step = rng.uniform(0.1, 0.4, n)
            b = a + np.column_stack([step * np.cos(a[:, 2]), step * np.sin(a[:, 2]), rng.uniform(-0.1, 0.1, n)])
            ok = np.flatnonzero(numpy_only.edges_ok(a, b))
            expected = int(ok[0]) if ok.size else None
            assert compiled.first_ok(a, b) == expected
            found.add(expected is None)
    assert found == {True, False}  # some batches have no such edge


def test_single_edges_walk_as_the_python_walk_did():
    terrain = rough_terrain()
    compiled = FootholdRule(terrain, LIMITS)
    python = FootholdRule(PointsOnly(terrain), LIMITS)
    assert python.grid is None and python._point_lookup
    a, b = random_edges(3000, seed=7)
    expected = [bool(edges_walkable(python, p[None], q[None], LIMITS.d_safe, RESOLUTION_M)[0]) for p, q in zip(a, b)]
    assert 0.2 < np.mean(expected) < 0.95
    assert [bool(edges_walkable(compiled, p[None], q[None], LIMITS.d_safe, RESOLUTION_M)[0])
            for p, q in zip(a, b)] == expected


@pytest.mark.parametrize("index", [0, 1], ids=["grid", "footprint"])
def test_a_height_exactly_at_z_safe_is_clear_on_both_paths(index):
    height_map = footprint_maps(rough_terrain())[index]
    rng = np.random.default_rng(8)
    points = rng.uniform(-9.5, 9.5, (200, 2))
    heights = height_map.height(points)
    compiled, python = HeightLimit(height_map, 0.0), HeightLimit(PointsOnly(height_map), 0.0)
    for z_safe in heights[:50]:
        compiled.z_safe = python.z_safe = float(z_safe)
        assert [compiled.valid_xy(x, y) for x, y in points] == [python.valid_xy(x, y) for x, y in points]
        # the segment from a point to itself samples it k + 1 times
        assert segments_traversable(height_map, points, points, float(z_safe), RESOLUTION_M).tolist() == \
            (heights <= z_safe).tolist()


def test_a_pickled_map_answers_the_same():
    import pickle

    grid = footprint_maps(rough_terrain())[1]
    before = grid.grid_lookup
    again = pickle.loads(pickle.dumps(grid))
    after = again.grid_lookup
    assert not after.z.flags.writeable and np.array_equal(after.z, before.z)
    points = np.random.default_rng(9).uniform(-10.0, 10.0, (500, 2))
    assert np.array_equal([grid_kernels.height_at(*after, x, y) for x, y in points],
                          [grid.height_at(x, y) for x, y in points])


WARM_UP_CHECK = """
import math, numpy as np
from bipednav_cli.planning import grid_kernels, plan_global, plan_local, GlobalPlannerConfig, LocalPlannerConfig
from bipednav_cli.locomotion import default_limits
from bipednav_cli.terrain import Terrain
from bipednav_cli.experiment.maps import FootprintMap, GridMap

def signatures():
    return {name: len(getattr(grid_kernels, name).signatures) for name in dir(grid_kernels)
            if hasattr(getattr(grid_kernels, name), "signatures")}

grid_kernels.warm_up()
before = signatures()
x = np.linspace(-5.0, 5.0, 26)
terrain = Terrain("t", 0.03 * np.sin(np.add.outer(x, x)), (-5.0, 5.0, -5.0, 5.0))
grid = GridMap.true_map(terrain, 0.01)
limits = default_limits()
plan_global(FootprintMap(grid, 0.135), (-3.0, -3.0, 0.7), (3.0, 3.0), GlobalPlannerConfig(), limits, rng=0)
plan_local(FootprintMap(grid, 0.135), (-3.0, -3.0, 0.7), (-1.5, -1.5), LocalPlannerConfig(), limits, rng=0)
assert math.isfinite(limits.dz_safe)
after = signatures()
assert before == after and max(before.values()) == 1, (before, after)
print("ok")
"""


def test_warm_up_compiles_every_kernel_the_planners_call():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", WARM_UP_CHECK], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "ok"
