"""The parts of the LDA-L-RRT* and LDA-G-RRT* planners: the smoothing pass, the candidate
selection, the local waypoint extraction, the geometry, the NN index and the one-point fast paths."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import (
    ANGLE_TOL,
    LIMITS,
    LOCAL,
    SHIPPED,
    Z_SAFE,
    Discs,
    VectorisedOnly,
    assert_smoothed,
    block_terrain,
    ring_terrain,
    with_search,
)

from bipednav_cli.errors import RegistryError
from bipednav_cli.locomotion import SafetyLimits
from bipednav_cli.planning import (
    ConstantUncertainty,
    HeightLimit,
    LocalPlannerConfig,
    NearestNeighbors,
    PlannerStatus,
    RegionGrid,
    ZeroModelError,
    connected_on_grid,
    extract_local_waypoints,
    heading_changes,
    lateral_offsets,
    plan_lda_l_rrt,
    plan_local,
    segments_cross,
    select_candidate,
    smooth_path,
    step_features,
    step_lengths,
    trajectory_error,
    trajectory_info,
)
from bipednav_cli.planning.geometry import has_point_lookup, segment_samples, segments_traversable, wrap_angle
from bipednav_cli.terrain import Terrain, load_named
from bipednav_cli.terrain.synthetic import feasible_path_exists


# ----- smoothing ------------------------------------------------------------------------------


def _path_from(headings_deg, lengths, origin=(0.0, 0.0)):
    theta = np.radians(np.asarray(headings_deg, float))
    steps = np.column_stack([lengths * np.cos(theta[1:]), lengths * np.sin(theta[1:])])
    xy = np.vstack([origin, origin + np.cumsum(steps, axis=0)])
    return np.column_stack([xy, theta])


def test_smoothing_paper_fig4a_connects_w0_w2_w4():
    # w_0 -> w_4 passes through an obstacle, w_0 -> w_3 is clear but turns too much
    path = _path_from([0, 23, 28, 40, 54], np.array([0.8, 1.1, 1.0, 1.2]))
    w = path[:, :2]
    obstacle = 0.55 * w[4]
    height_map = Discs([[obstacle[0], obstacle[1], 0.15]])
    limits = SafetyLimits(d_safe=1.0, dtheta_safe=math.radians(30.0), z_safe=Z_SAFE)
    assert height_map.height(segment_samples(w[0], w[4], 0.01)).max() > limits.z_safe
    assert height_map.height(segment_samples(w[0], w[3], 0.01)).max() <= limits.z_safe
    smoothed = smooth_path(path, height_map, limits, segment_resolution_m=0.01)
    np.testing.assert_allclose(smoothed.path[smoothed.anchors, :2], w[[0, 2, 4]])
    assert smoothed.replaced.tolist() == [True, True]
    assert heading_changes(smoothed.path).max() <= limits.dtheta_safe + ANGLE_TOL
    assert_smoothed(smoothed, path, limits, height_map)
    # w_0 -> w_2 is 1.87 m: one full step of d_safe, then the 0.87 m remainder
    np.testing.assert_allclose(step_lengths(smoothed.path)[:2], [1.0, np.hypot(*w[2]) - 1.0])


def test_smoothing_straightens_a_path_and_keeps_it_when_blocked():
    zigzag = _path_from([0, 6, 0, -6, 0, 6, 0, -6, 0], np.full(8, 0.2))
    open_map = Discs(np.zeros((0, 3)))
    smoothed = smooth_path(zigzag, open_map, LIMITS, segment_resolution_m=0.01)
    assert smoothed.anchors.tolist() == [0, len(smoothed.path) - 1]
    np.testing.assert_allclose(smoothed.path[:, 1], np.linspace(0, zigzag[-1, 1], len(smoothed.path)), atol=1e-12)
    # a disc across the straight line between the ends, clear of the zigzag's raised stretch
    blocked = Discs([[0.3, -0.03, 0.035]])
    assert blocked.height(zigzag[:, :2]).max() == 0
    smoothed = smooth_path(zigzag, blocked, LIMITS, segment_resolution_m=0.01)
    assert len(smoothed.anchors) > 2
    assert_smoothed(smoothed, zigzag, LIMITS, blocked)
    assert blocked.height(segment_samples(smoothed.path[:-1, :2], smoothed.path[1:, :2], 0.005)).max() == 0


# ----- candidate selection --------------------------------------------------------------------


def test_select_candidate_hand_computed():
    errors, infos = np.array([1.0, 0.5, 2.0]), np.array([0.2, -0.1, 3.0])
    j, scores = select_candidate(errors, infos, alpha=1.0, beta=1.0)
    np.testing.assert_allclose(scores, [-0.8, -0.6, 1.0])
    assert j == 2
    j, scores = select_candidate(errors, infos, alpha=2.0, beta=0.5)
    np.testing.assert_allclose(scores, [-1.9, -1.05, -2.5])
    assert j == 1
    assert select_candidate(errors, infos, 1.0, 1.0, eligible=[True, True, False])[0] == 1
    assert select_candidate(errors, infos, 1.0, 1.0, eligible=[False] * 3)[0] is None


def test_features_error_and_info_hand_computed():
    class Slope:
        def height(self, xy):
            return 0.1 * np.asarray(xy)[..., 0]

        def contains(self, xy):
            return np.ones(np.asarray(xy).shape[:-1], bool)

    path = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.4, 0.1, 0.1]])
    features = step_features(path, Slope())
    d2 = math.hypot(0.2, 0.1)
    np.testing.assert_allclose(
        features, [[0.2, 0.0, 0.02, d2, 0.1, 0.02], [d2, 0.1, 0.02, 0.0, 0.0, 0.0]], atol=1e-12
    )

    class Fixed:
        def predict(self, f):
            return np.full(len(f), -0.03)

    # sum_abs: |T_k| = |Delta y_k| whatever the sign and heading
    assert trajectory_error(path, Slope(), Fixed()) == pytest.approx(0.06)
    # left then right on (almost) the same heading nearly cancel
    offsets = lateral_offsets(path, np.array([0.03, 0.03]))
    np.testing.assert_allclose(offsets[0], [0.0, 0.03], atol=1e-12)
    np.testing.assert_allclose(offsets[1], [0.03 * math.sin(0.1), -0.03 * math.cos(0.1)], atol=1e-12)
    drift = trajectory_error(path, Slope(), Fixed(), measure="net_drift")
    assert drift == pytest.approx(np.hypot(*(offsets.sum(axis=0))))
    assert trajectory_error(path, Slope(), ZeroModelError()) == 0.0
    info = trajectory_info(path, ConstantUncertainty(0.2))
    assert info == pytest.approx(3 * (0.5 * math.log(2 * math.pi * 0.04) + 0.5))
    with pytest.raises(RegistryError, match="sum_abs"):
        trajectory_error(path, Slope(), Fixed(), measure="nope")


def test_plan_local_chooses_the_argmax_of_the_stubbed_score():
    terrain = block_terrain()
    cfg = dataclasses.replace(LOCAL, candidates=3, alpha=2.0, beta=1.0)
    limits = dataclasses.replace(LIMITS, dtheta_safe=math.radians(12.0))

    class TurnPenalty:
        """|Delta y| = 0.01 + |dtheta_c| + |dtheta_n|."""

        def predict(self, f):
            return 0.01 + np.abs(f[:, 1]) + np.abs(f[:, 4])

    class NorthIsUnknown:
        def std(self, xy):
            return 0.05 + 0.02 * (np.asarray(xy)[..., 1] + 5.0)

    start, goal = (-3.0, 0.0, 0.0), (3.0, 0.0)
    plan = plan_local(terrain, start, goal, cfg, limits, rng=11, uncertainty=NorthIsUnknown(), model_error=TurnPenalty())
    assert all(c.result.status is PlannerStatus.EXACT for c in plan.candidates)
    expected = []
    for cand in plan.candidates:
        p = cand.smoothed.path
        turns = [abs(wrap_angle(p[i, 2] - p[i - 1, 2])) for i in range(1, len(p))]
        error = sum(0.01 + turns[k] + (turns[k + 1] if k + 1 < len(turns) else 0.0) for k in range(len(turns)))
        sigma = [0.05 + 0.02 * (y + 5.0) for y in p[:, 1]]
        info = sum(0.5 * math.log(2 * math.pi * math.e * s * s) for s in sigma)
        expected.append(-2.0 * error + 1.0 * info)
    np.testing.assert_allclose(plan.scores, expected, rtol=1e-10)
    assert plan.chosen_index == int(np.argmax(expected))
    assert len(set(np.round(expected, 9))) == len(expected)


# ----- local waypoints ------------------------------------------------------------------------


def test_local_waypoint_extraction_on_a_hand_made_path():
    regions = RegionGrid((0.0, 0.0), 1.0)
    path = np.array([
        [0.2, 0.2], [0.5, 0.5], [0.9, 0.4],   # region (0, 0)
        [1.2, 0.5], [1.8, 0.6],               # region (1, 0)
        [1.9, 1.3],                           # region (1, 1)
        [1.5, 1.5], [1.0, 1.9],               # region (1, 1), [1.0 belongs to the upper region
        [0.5, 1.5],                           # region (0, 1)
        [0.6, 0.6],                           # back in (0, 0): a new run
    ])
    assert extract_local_waypoints(path, regions).tolist() == [2, 4, 7, 8, 9]
    assert regions.bounds((1, 0)) == (1.0, 2.0, 0.0, 1.0)
    assert extract_local_waypoints(path[:1], regions).tolist() == [0]
    assert extract_local_waypoints(np.zeros((0, 2)), regions).tolist() == []


# ----- geometry -------------------------------------------------------------------------------


def test_proper_segment_crossing():
    p, q = np.array([0.0, 0.0]), np.array([2.0, 2.0])
    assert segments_cross(p, q, np.array([0.0, 2.0]), np.array([2.0, 0.0]))
    assert not segments_cross(p, q, np.array([0.0, 2.0]), np.array([0.9, 1.1]))
    assert not segments_cross(p, q, np.array([0.0, 0.0]), np.array([2.0, -1.0]))  # shared end
    assert not segments_cross(p, q, np.array([1.0, 1.0]), np.array([3.0, 3.0]))  # collinear
    assert not segments_cross(p, q, np.array([1.0, 1.0]), np.array([2.0, 0.0]))  # touching


def test_flood_fill_agrees_with_the_terrain_feasibility_test():
    for name in SHIPPED:
        terrain = load_named(name)
        assert connected_on_grid(terrain, terrain.default_start[:2], terrain.default_goal, Z_SAFE)
        assert feasible_path_exists(terrain, terrain.default_start[:2], terrain.default_goal, Z_SAFE)
    ring = ring_terrain()
    assert not connected_on_grid(ring, (-3.0, -3.0), (2.0, 2.0), Z_SAFE)
    assert connected_on_grid(ring, (-3.0, -3.0), (4.0, -4.0), Z_SAFE)


def test_flood_fill_labels_are_cached_per_map_and_z_safe_for_read_only_grids_only():
    from bipednav_cli.planning import geometry

    ring = ring_terrain()
    first = geometry._component_labels(ring, ring.shape, Z_SAFE)
    assert geometry._component_labels(ring, ring.shape, Z_SAFE) is first
    assert not first.flags.writeable
    higher = geometry._component_labels(ring, ring.shape, 10.0)
    assert higher is not first and higher.max() == 1  # everything free: one component
    assert geometry._component_labels(ring, ring.shape, Z_SAFE) is first

    class NoLookup:
        """The ring's heights without a read-only grid: may change, so nothing is cached."""

        extent_m, shape = ring.extent_m, ring.shape

        def height(self, xy):
            return ring.height(xy)

    plain = NoLookup()
    again = geometry._component_labels(plain, ring.shape, Z_SAFE)
    assert again is not geometry._component_labels(plain, ring.shape, Z_SAFE)
    assert np.array_equal(again, first)
    assert not connected_on_grid(plain, (-3.0, -3.0), (2.0, 2.0), Z_SAFE)
    assert connected_on_grid(plain, (-3.0, -3.0), (4.0, -4.0), Z_SAFE)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=1, max_size=300),
    st.lists(st.tuples(st.floats(-12, 12), st.floats(-12, 12)), min_size=1, max_size=5),
    st.floats(0.0, 5.0),
)
def test_nearest_neighbours_equal_brute_force(points, queries, radius):
    nn = NearestNeighbors(capacity=4, min_tree=8)
    pts = np.array(points, dtype=float)
    for k, p in enumerate(pts):
        nn.add(p)
        if k % 37 == 0 or k == len(pts) - 1:
            for q in np.array(queries, dtype=float):
                brute = np.hypot(*(pts[: k + 1] - q).T)
                i, d = nn.nearest(q)
                assert d == pytest.approx(brute.min(), abs=1e-12)
                assert brute[i] == pytest.approx(brute.min(), abs=1e-12)
                expected = np.flatnonzero(brute <= radius)
                got = nn.within(q, radius)
                # points exactly on the radius may fall either way under rounding
                edge = np.abs(brute - radius) <= 1e-9
                assert set(got[~edge[got]]) == set(expected[~edge[expected]])


# ----- one-point fast paths ----------------------------------------------------------------------


def test_point_lookups_equal_the_vectorised_ones():
    from bipednav_cli.experiment.maps import FootprintMap, GridMap

    z = np.random.default_rng(3).uniform(0.0, 0.3, size=(12, 10))
    terrain = Terrain("t", z, (-3.0, 3.0, -2.0, 4.0))
    grid = GridMap.true_map(terrain, 0.05)
    maps = [terrain, grid, FootprintMap(grid, 0.4)]
    assert all(has_point_lookup(m) for m in maps) and not has_point_lookup(VectorisedOnly(terrain))
    rng = np.random.default_rng(4)
    pts = rng.uniform(-3.5, 4.5, size=(500, 2))
    for m in maps:
        heights, inside = m.height(pts), m.contains(pts)
        fast, slow = HeightLimit(m, 0.15), HeightLimit(VectorisedOnly(m), 0.15)
        for (x, y), h, c in zip(pts.tolist(), heights, inside):
            assert m.height_at(x, y) == h and m.contains_at(x, y) == c
            assert fast.valid_xy(x, y) == slow.valid_xy(x, y) == bool(slow.valid(np.array([[x, y]]))[0])
        a, b = pts[:250], pts[250:]
        for res in (0.05, 0.3):
            one_by_one = [segments_traversable(m, a[i], b[i], 0.15, res)[0] for i in range(len(a))]
            alone = [segments_traversable(VectorisedOnly(m), a[i], b[i], 0.15, res)[0] for i in range(len(a))]
            assert one_by_one == alone


@pytest.mark.parametrize("check_edges", [False, True])
def test_lda_l_fast_paths_plan_what_the_vectorised_lookups_plan(check_edges):
    terrain = load_named("hills")
    cfg = with_search(LocalPlannerConfig(check_edges=check_edges), iterations=400, stop_on_goal=False,
                      time_budget_s=3600.0)  # iterations, not seconds, end both runs, on a loaded machine too
    start, goal = (-5.0, -6.0, math.pi / 4), (-3.0, -3.8)
    for seed in (1, 2):
        fast = plan_lda_l_rrt(terrain, start, goal, cfg, LIMITS, rng=seed)
        slow = plan_lda_l_rrt(VectorisedOnly(terrain), start, goal, cfg, LIMITS, rng=seed)
        assert fast.status is slow.status
        assert fast.collision_checks == slow.collision_checks
        np.testing.assert_array_equal(fast.path, slow.path)
        np.testing.assert_array_equal(fast.tree.vertices, slow.tree.vertices)
        np.testing.assert_array_equal(fast.tree.parents, slow.tree.parents)


def test_the_flood_fill_proof_runs_on_the_interpolated_map_below_a_footprint_map(monkeypatch):
    from bipednav_cli.experiment.maps import FootprintMap, GridMap
    from bipednav_cli.planning import validity

    base = GridMap.true_map(ring_terrain(), 0.015)
    seen = []
    monkeypatch.setattr(validity, "connected_on_grid", lambda m, a, b, z: seen.append(m) or True)
    reach = validity.grid_reachability(FootprintMap(base, 0.135), Z_SAFE)
    assert reach is not None and reach((-3.0, -3.0), (2.0, 2.0))
    # a footprint height is the highest around a point, not interpolated between its nodes: the
    # proof holds on its base only
    assert seen == [base]
