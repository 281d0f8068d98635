"""The dz_safe rule in the planners: LDA-L-RRT* (search and smoothing) and LDA-G-RRT* keep
consecutive footholds, and the height along global edges, within dz_safe."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bipednav_cli.locomotion import SafetyLimits, StepStatus, default_limits, plan_steps
from bipednav_cli.planning import GlobalPlannerConfig, PlannerStatus, plan_global, plan_local, smooth_path
from bipednav_cli.planning.footholds import FootholdRule, edges_walkable
from bipednav_cli.terrain import Terrain

from planning_helpers import LOCAL, VectorisedOnly, with_search

DZ_SAFE = default_limits().dz_safe
LIMITS = SafetyLimits(d_safe=0.2, dtheta_safe=math.radians(8.0), z_safe=0.15, dz_safe=DZ_SAFE)
NO_DZ = dataclasses.replace(LIMITS, dz_safe=math.inf)
TERRACE_M = 0.09
START, GOAL = (-2.5, 0.0, 0.0), (2.5, 0.0)


def terrace_terrain() -> Terrain:
    """A 9 cm terrace edge across the way at x = 0 for |y| < 0.5 (one 5 cm grid cell wide),
    widening into a ramp 3 m long by |y| = 1: both sides are below z_safe."""
    x = np.linspace(-3.5, 3.5, 141)
    xx, yy = np.meshgrid(x, x)
    width = np.interp(np.abs(yy), [0.5, 1.0], [0.0, 3.0])
    ramp = TERRACE_M * np.clip((xx + width / 2) / np.maximum(width, 1e-9), 0.0, 1.0)
    return Terrain("terrace", np.where(width > 0, ramp, np.where(xx >= 0, TERRACE_M, 0.0)),
                   (-3.5, 3.5, -3.5, 3.5))


def foothold_steps(path: np.ndarray, height_map, first: str = "left") -> np.ndarray:
    """|z_{k+1} - z_k| of the nominal footholds of `path`, feet alternating from `first`."""
    side = np.where(np.arange(len(path)) % 2 == 0, 1.0, -1.0) * (1.0 if first == "left" else -1.0)
    normal = np.column_stack([-np.sin(path[:, 2]), np.cos(path[:, 2])])
    z = height_map.height(path[:, :2] + (side * LIMITS.lateral_foot_offset_m)[:, None] * normal)
    return np.abs(np.diff(z))


def tree_edges(result):
    tree = result.tree
    child = np.flatnonzero(tree.parents >= 0)
    return tree.vertices[tree.parents[child]], tree.vertices[child]


@pytest.fixture(scope="module")
def terrace():
    return terrace_terrain()


@pytest.fixture(scope="module")
def plans(terrace):
    cfg = with_search(LOCAL, iterations=3000)
    return {name: plan_local(terrace, START, GOAL, cfg, lim, rng=0, first_foot="left")
            for name, lim in (("rule", LIMITS), ("free", NO_DZ))}


def test_the_local_planner_goes_round_a_terrace_it_could_step_straight_up_without_the_rule(plans, terrace):
    free, ruled = plans["free"], plans["rule"]
    assert free.status is PlannerStatus.EXACT and ruled.status is PlannerStatus.EXACT
    # without dz_safe the plan walks straight up the 9 cm edge
    assert foothold_steps(free.path, terrace).max() > TERRACE_M - 0.01
    assert np.abs(free.path[:, 1]).max() < 0.5
    # with it, every candidate, raw and smoothed, keeps both ways its feet may fall within dz_safe
    for cand in ruled.candidates:
        for path in (cand.result.path, cand.smoothed.path):
            if len(path) > 1:
                for first in ("left", "right"):
                    assert foothold_steps(path, terrace, first).max() <= DZ_SAFE
    assert np.abs(ruled.path[:, 1]).max() > 0.5


def test_every_tree_edge_keeps_the_rule_after_rewiring(plans, terrace):
    rule = FootholdRule(terrace, LIMITS)
    for cand in plans["rule"].candidates:
        a, b = tree_edges(cand.result)
        assert a.shape[0] > 100
        assert rule.edges_ok(a, b).all()


def test_the_phase_space_plan_of_the_chosen_path_keeps_to_dz_safe(plans, terrace):
    heights = lambda x, y: terrace.height(np.stack([x, y], axis=-1))
    lim = dataclasses.replace(default_limits(), d_safe=LIMITS.d_safe, dtheta_safe=LIMITS.dtheta_safe)
    ruled = plan_steps(plans["rule"].path, heights, limits=lim, first_stance="left")
    assert StepStatus.HEIGHT_CHANGE_TOO_LARGE not in ruled.status
    assert np.abs(np.diff(ruled.footsteps[:, 2])).max() <= DZ_SAFE
    free = plan_steps(plans["free"].path, heights, limits=lim, first_stance="left")
    assert StepStatus.HEIGHT_CHANGE_TOO_LARGE in free.status


def test_a_foothold_on_the_lip_of_the_edge_does_not_pass():
    terrace = terrace_terrain()
    rule = FootholdRule(terrace, LIMITS)
    # the grid's nodes are 5 cm apart, the edge's ramp runs from x = -0.05 to 0
    low, lip, high = ((-0.225, 0.0, 0.0), (-0.025, 0.0, 0.0), (0.175, 0.0, 0.0))
    # at the foot itself the lip is halfway up, 4.5 cm from either side ...
    lip_z = float(terrace.height(np.array([-0.025, 0.135])))
    assert abs(lip_z - TERRACE_M / 2) < 1e-9
    # ... but the ground within the foothold radius spans the whole edge
    assert not rule.edge_ok_at(low, lip) and not rule.edge_ok_at(lip, high)
    assert rule.edge_ok_at(low, (-0.425, 0.0, 0.0))
    # the vectorised and one-point paths agree, also without one-point lookups
    a, b = np.array([low, lip, low]), np.array([lip, high, (-0.425, 0.0, 0.0)])
    expected = [False, False, True]
    assert rule.edges_ok(a, b).tolist() == expected
    assert FootholdRule(VectorisedOnly(terrace), LIMITS).edges_ok(a, b).tolist() == expected


def test_smoothing_does_not_cut_across_the_edge():
    terrace = terrace_terrain()
    # a detour the rule allows: round the ramp at y = 1.1, then back
    ys = np.r_[np.linspace(0.0, 1.1, 8), np.full(12, 1.1), np.linspace(1.1, 0.0, 8)]
    xs = np.linspace(-2.5, 2.5, ys.size)
    heading = np.r_[0.0, np.arctan2(np.diff(ys), np.diff(xs))]
    path = np.column_stack([xs, ys, heading])
    lim = dataclasses.replace(LIMITS, d_safe=0.2, dtheta_safe=math.pi / 2)
    smoothed = smooth_path(path, terrace, lim).path
    assert foothold_steps(smoothed, terrace).max() <= DZ_SAFE
    straight = smooth_path(path, terrace, dataclasses.replace(lim, dz_safe=math.inf)).path
    assert foothold_steps(straight, terrace).max() > DZ_SAFE


def test_global_edges_do_not_climb_the_terrace_edge():
    terrace = terrace_terrain()
    a = np.array([[-0.6, 0.0], [-0.3, 0.0], [-1.5, 1.5], [0.1, 0.0], [-0.1, 0.3]])
    b = np.array([[-0.3, 0.0], [0.3, 0.0], [1.5, 1.5], [0.2, 0.0], [-0.1, -0.3]])
    # flat; across the edge; up the ramp; a short edge on the top; along the edge, a foot each side
    expected = [True, False, True, True, False]
    rule = FootholdRule(terrace, LIMITS)
    assert edges_walkable(rule, a, b, LIMITS.d_safe, 0.0125).tolist() == expected
    assert [bool(edges_walkable(rule, p[None], q[None], LIMITS.d_safe, 0.0125)[0]) for p, q in zip(a, b)] == expected
    cfg = with_search(GlobalPlannerConfig(), iterations=1500, time_budget_s=60.0)
    for lim, crosses in ((LIMITS, False), (NO_DZ, True)):
        plan = plan_global(terrace, START, GOAL, cfg, lim, rng=0)
        assert plan.status is PlannerStatus.EXACT
        path = plan.path
        on_edge = (np.minimum(path[:-1, 0], path[1:, 0]) < 0.0) & (np.maximum(path[:-1, 0], path[1:, 0]) > 0.0)
        y_at_edge = path[:-1, 1] + (path[1:, 1] - path[:-1, 1]) * (0.0 - path[:-1, 0]) / (path[1:, 0] - path[:-1, 0])
        assert bool(np.any(np.abs(y_at_edge[on_edge]) < 0.5)) == crosses


class Dilated:
    """A stub footprint map: the highest height of `base` within 0.3 m (probed on a ring)."""

    def __init__(self, base):
        self.base = base
        self.extent_m = base.extent_m

    def height(self, xy):
        xy = np.asarray(xy, float)
        ring = 0.3 * np.stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)], axis=-1)
        return np.maximum(self.base.height(xy), self.base.height(xy[..., None, :] + ring).max(axis=-1))

    def contains(self, xy):
        return self.base.contains(xy)


def test_footholds_are_read_on_the_map_a_footprint_map_dilates():
    terrace = terrace_terrain()
    low, nearer = (-0.5, 0.0, 0.0), (-0.3, 0.0, 0.0)
    # dilated, ground 0.3 m short of the edge already looks like the top of it
    assert float(Dilated(terrace).height(np.array([-0.3, 0.135]))) == pytest.approx(TERRACE_M)
    assert FootholdRule(Dilated(terrace), LIMITS).height_map is terrace
    assert FootholdRule(Dilated(terrace), LIMITS).edge_ok_at(low, nearer)
    # a map that does not say what it dilates is read as it is
    assert not FootholdRule(VectorisedOnly(Dilated(terrace)), LIMITS).edge_ok_at(low, nearer)
