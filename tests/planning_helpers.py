"""Shared maps, configs and invariant checks of the planner tests (`test_planning*.py`)."""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import math

import numpy as np
import pytest

from bipednav_cli.locomotion import SafetyLimits
from bipednav_cli.planning import GlobalPlannerConfig, LocalPlannerConfig, crosses_barriers, step_lengths
from bipednav_cli.planning.geometry import in_triangle, segment_samples, wrap_angle
from bipednav_cli.terrain import Terrain

SHIPPED = ("hills", "rolling", "ridge")
Z_SAFE = 0.15
ANGLE_TOL = 1e-9

LIMITS = SafetyLimits(d_safe=0.2, dtheta_safe=math.radians(8.0), z_safe=Z_SAFE)
"""The step-safety limits of most tests (the planner configs' defaults before the limits became
an argument, so the tests plan what they always planned)."""


def with_search(config, **budgets):
    """`config` with the given fields of its nested `search: SearchConfig` replaced."""
    return dataclasses.replace(config, search=dataclasses.replace(config.search, **budgets))


def numpy_follows_libm() -> bool:
    """Whether NumPy's float64 array arctan2, hypot, cos and sin give libm's results (those of
    the compiled searches, which numba takes from libm) on this CPU. On CPUs with AVX-512 NumPy
    may take its own SIMD arctan2, which differs in the last bit, and the NumPy search's trees
    with it."""
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    for name in ("atan2", "hypot", "cos", "sin"):
        getattr(libm, name).restype = ctypes.c_double
        getattr(libm, name).argtypes = [ctypes.c_double] * (2 if name in ("atan2", "hypot") else 1)
    x = np.random.default_rng(0).uniform(-10.0, 10.0, 20_000)
    y = np.roll(x, 1)
    ours = np.array([(libm.atan2(p, q), libm.hypot(p, q), libm.cos(p), libm.sin(p))
                     for p, q in zip(x.tolist(), y.tolist())])
    return np.array_equal(ours, np.column_stack([np.arctan2(x, y), np.hypot(x, y), np.cos(x), np.sin(x)]))


needs_libm_numpy = pytest.mark.skipif(
    not numpy_follows_libm(),
    reason="NumPy's SIMD arctan2/hypot/cos/sin differ from libm's in the last bit on this CPU, so the NumPy "
           "search grows other trees than the compiled one (which follows libm)")
"""For the tests that hold a compiled search equal to the NumPy one."""

FOOTHOLDS = dataclasses.replace(LIMITS, dz_safe=0.05)
"""`LIMITS` with the foothold rule on."""
LONG_STEPS = dataclasses.replace(LIMITS, dz_safe=0.1, d_safe=0.3)
"""Longer steps under a looser foothold rule (LDA-L stacks many vertices on one position)."""


def assert_same_search(a, b):
    """Two `PlannerResult`s agree bit for bit, timings apart."""
    assert a.status is b.status
    assert (a.iterations, a.collision_checks, a.terminated_by) == (b.iterations, b.collision_checks, b.terminated_by)
    assert a.best_cost == b.best_cost
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.tree.vertices, b.tree.vertices)
    np.testing.assert_array_equal(a.tree.parents, b.tree.parents)
    np.testing.assert_array_equal(a.tree.costs, b.tree.costs)


# small budgets keep the tests fast; generous seconds keep them deterministic
GLOBAL = with_search(GlobalPlannerConfig(), iterations=1200, time_budget_s=60.0)
LOCAL = with_search(LocalPlannerConfig(), iterations=3000, time_budget_s=60.0)


# ----- maps ------------------------------------------------------------------------------------


class FlatWithoutGrid:
    """Level ground over [-5, 5] x [-5, 5] m that hands no grid over (the planners' NumPy path)."""

    extent_m = (-5.0, 5.0, -5.0, 5.0)

    def height(self, xy):
        return np.zeros(np.asarray(xy).shape[:-1])

    def contains(self, xy):
        xy = np.asarray(xy)
        return (np.abs(xy[..., 0]) <= 5) & (np.abs(xy[..., 1]) <= 5)


def grid_terrain(name: str, height_fn, extent=(-5.0, 5.0, -5.0, 5.0), n: int = 41) -> Terrain:
    x = np.linspace(extent[0], extent[1], n)
    y = np.linspace(extent[2], extent[3], n)
    xx, yy = np.meshgrid(x, y)
    return Terrain(name, height_fn(xx, yy), extent)


def block_terrain() -> Terrain:
    """Flat, with a 1 m x 1.5 m block of 0.4 m across the straight line from (-3, 0) to (3, 0)."""
    return grid_terrain("block", lambda x, y: np.where((np.abs(x) <= 0.5) & (np.abs(y) <= 0.75), 0.4, 0.0))


def ring_terrain() -> Terrain:
    """Flat, with a closed ring of 0.5 m high ground (radius 1 to 1.6 m) around (2, 2)."""
    return grid_terrain(
        "ring", lambda x, y: np.where(np.abs(np.hypot(x - 2.0, y - 2.0) - 1.3) <= 0.3, 0.5, 0.0)
    )


class Discs:
    """An analytic (non-gridded) map: 0.5 m inside the given discs, 0 elsewhere."""

    def __init__(self, discs, extent=(-5.0, 10.0, -5.0, 10.0)):
        self.discs = np.asarray(discs, dtype=float).reshape(-1, 3)
        self.extent_m = extent

    def height(self, xy):
        xy = np.asarray(xy, dtype=float)
        z = np.zeros(xy.shape[:-1])
        for cx, cy, r in self.discs:
            z = np.where(np.hypot(xy[..., 0] - cx, xy[..., 1] - cy) <= r, 0.5, z)
        return z

    def contains(self, xy):
        xy = np.asarray(xy, dtype=float)
        x0, x1, y0, y1 = self.extent_m
        return (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)


class Annulus(Discs):
    """An analytic map: 0.5 m where r_in <= ||p - c|| <= r_out."""

    def __init__(self, centre, r_in, r_out, extent=(-5.0, 5.0, -5.0, 5.0)):
        super().__init__(np.zeros((0, 3)), extent)
        self.centre, self.r_in, self.r_out = np.asarray(centre, float), r_in, r_out

    def height(self, xy):
        r = np.hypot(*(np.asarray(xy, float) - self.centre).T).T
        return np.where((r >= self.r_in) & (r <= self.r_out), 0.5, 0.0)

class VectorisedOnly:
    """A map with only the vectorised lookups (and the base's extent and grid shape, if it has
    them), so the planners skip their one-point fast paths."""

    def __init__(self, base):
        self._base = base
        self.extent_m = base.extent_m
        if hasattr(base, "shape"):
            self.shape = base.shape

    def height(self, xy):
        return self._base.height(xy)

    def contains(self, xy):
        return self._base.contains(xy)


# ----- invariant checks -----------------------------------------------------------------------


def assert_local_path(path, start, goal, cfg, limits, height_map, *, raw: bool):
    start = np.asarray(start, float)
    assert path.shape[1] == 3 and len(path) >= 1
    np.testing.assert_allclose(path[0, :2], start[:2], atol=0)
    assert np.hypot(*(path[-1, :2] - goal)) <= cfg.search.goal_radius_m
    assert np.all(height_map.contains(path[:, :2]))
    assert np.all(height_map.height(path[:, :2]) <= limits.z_safe)
    if len(path) < 2:
        return
    changes = np.abs(wrap_angle(np.diff(np.r_[wrap_angle(start[2]), path[1:, 2]])))
    assert changes.max() <= limits.dtheta_safe + ANGLE_TOL
    # a waypoint's heading is the direction of the step onto it
    delta = np.diff(path[:, :2], axis=0)
    np.testing.assert_allclose(
        wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - path[1:, 2]), 0.0, atol=1e-9
    )
    lengths = step_lengths(path)
    assert np.all(lengths <= limits.d_safe * (1 + 1e-12))
    if raw:
        assert np.all(lengths >= limits.d_safe * (1 - cfg.step_length_tol))


def assert_smoothed(smoothed, raw_path, limits, height_map):
    path = smoothed.path
    np.testing.assert_array_equal(path[0], raw_path[0])
    np.testing.assert_array_equal(path[-1, :2], raw_path[-1, :2])
    lengths = step_lengths(path)
    anchors = smoothed.anchors
    for seg, (a, b) in enumerate(zip(anchors[:-1], anchors[1:])):
        if smoothed.replaced[seg]:
            # every step of a re-stepped segment is d_safe except possibly its last
            np.testing.assert_allclose(lengths[a : b - 1], limits.d_safe, rtol=1e-9)
            assert 0 < lengths[b - 1] <= limits.d_safe + 1e-9
            samples = segment_samples(path[a, :2], path[b, :2], 0.05)
            assert np.all(height_map.height(samples) <= limits.z_safe)


def assert_global_plan(plan, start, goal, cfg, limits, height_map):
    path, tree = plan.path, plan.result.tree
    np.testing.assert_array_equal(path[0], np.asarray(start, float)[:2])
    assert np.hypot(*(path[-1] - goal)) <= cfg.search.goal_radius_m
    assert np.all(height_map.height(path) <= limits.z_safe)
    samples = segment_samples(path[:-1], path[1:], 0.05)
    assert np.all(height_map.height(samples) <= limits.z_safe)
    # every edge of the tree (not just the path) respects the barriers
    child = np.flatnonzero(tree.parents >= 0)
    a, b = tree.vertices[tree.parents[child]], tree.vertices[child]
    assert not crosses_barriers(a, b, plan.barriers).any()
    assert not crosses_barriers(path[:-1], path[1:], plan.barriers).any()
    from_start = child[tree.parents[child] == 0]
    assert from_start.size >= 1
    assert np.all(in_triangle(tree.vertices[from_start], plan.hull, tol=1e-12))
    assert in_triangle(path[1], plan.hull, tol=1e-12)
    # costs are path lengths through the (rewired) parents
    np.testing.assert_allclose(
        tree.costs[child], tree.costs[tree.parents[child]] + np.hypot(*(b - a).T), atol=1e-9
    )
    assert plan.local_waypoint_indices[-1] == len(path) - 1
