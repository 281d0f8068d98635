"""The model-error experiment: a steady gait, then two commanded steps (c, n), on one terrain.

A sample x = (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n) is walked as a plan through the apex
waypoints

    w_0 ... w_L     L + 1 lead-in waypoints on flat ground (height 0), heading 0, nominal steps,
    w_{L+1}         = w_L + d_c (cos theta_c, sin theta_c),          theta_c = dtheta_c,
    w_{L+2}         = w_{L+1} + d_n (cos theta_n, sin theta_n),      theta_n = theta_c + dtheta_n,
    w_{L+3}         = w_{L+2} + d_n (cos theta_n, sin theta_n)       (a run-out step),

so step c lands on waypoint L + 1 and step n on L + 2, matching `locomotion.step_features`, whose
row for the step onto waypoint i is (d, dtheta, dz) onto i and (d, dtheta, dz) onto i + 1. The
terrain (`sample_terrain`) is flat at 0 along the lead-in and ramps along the path to dz_c at
w_{L+1} and to dz_c + dz_n at w_{L+2} (and the run-out): a smooth surface like the planners'
bilinear terrain, on which a foot a few centimetres off its foothold never lands on a step's
edge (the Voronoi steps of an earlier design tripped the full-order biped there, 15 % of the
samples). A foot stands at the height of its nearest point on the path, which for a foot beside
a turning path lies a little along the ramp from its own waypoint: over the default input range
the planned feet of steps c and n stand within 1 mm on average (3 mm at the 95th percentile,
6.5 mm at most) of the heights the features give them, against a mean |dz_c| of 4 cm; a turn
far beyond the range (0.5 rad) puts an inside foot 3 cm up a 10 cm ramp.

The measured quantity is Delta y at apex L + 1 (the apex step c reaches), the deviation the
model-error GP predicts for the features of step c; its sign follows `protocol.signed_by_foot`.
Every sample shares the lead-in up to apex L - 1 (`SHARED_APEX`): a backend may walk it once,
keep that state and start every sample from it. The lead-in is long enough (`LEAD_IN_STEPS`)
for that state to be the settled gait, not the transient of the start: on the MuJoCo biped the
start's transient (a sagittal lead of up to 18 cm and a 35 % faster apex) dies out over about
seven steps.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ..locomotion import LocomotionConfig, StepPlan, plan_steps
from ..terrain import Terrain

FEATURES = ("d_c", "dtheta_c", "dz_c", "d_n", "dtheta_n", "dz_n")
"""The model-error GP's inputs, in order: m, rad, m, m, rad, m."""

LEAD_IN_STEPS = 10
"""L: flat, straight nominal steps before step c (the gait settles in about seven)."""

SHARED_APEX = LEAD_IN_STEPS - 1
"""The last apex every sample's plan has in common (its feet and timing do not depend on x)."""

MEASURED_STEP = LEAD_IN_STEPS
"""Index of step c in the plan (apex L -> apex L + 1)."""

EXTENT_M = (-3.4, 2.4, -1.6, 1.6)
"""The sample terrain's rectangle: room for the lead-in (L nominal steps behind the origin),
two steps of up to 0.52 m turning by up to 0.5 rad, the run-out and a margin."""

RESOLUTION_M = 0.02
"""Node spacing of the sample terrain."""


class StepPairCase(NamedTuple):
    """One sample's plan and terrain."""

    plan: StepPlan
    terrain: Terrain
    waypoints: np.ndarray
    """(L + 4, 3) apex waypoints x, y, theta."""
    measured_step: int
    """The plan step whose end apex is measured (`MEASURED_STEP`)."""


def sample_waypoints(x: np.ndarray, config: LocomotionConfig) -> np.ndarray:
    """The apex waypoints (see the module docstring) of one sample x, shape (L + 4, 3)."""
    d_c, dtheta_c, _, d_n, dtheta_n, _ = (float(v) for v in x)
    nominal = _nominal_step_m(config)
    lead = np.column_stack([nominal * (np.arange(LEAD_IN_STEPS + 1) - LEAD_IN_STEPS),
                            np.zeros(LEAD_IN_STEPS + 1), np.zeros(LEAD_IN_STEPS + 1)])
    theta_c = dtheta_c
    theta_n = theta_c + dtheta_n
    w1 = lead[-1, :2] + d_c * np.array([np.cos(theta_c), np.sin(theta_c)])
    w2 = w1 + d_n * np.array([np.cos(theta_n), np.sin(theta_n)])
    w3 = w2 + max(d_n, nominal) * np.array([np.cos(theta_n), np.sin(theta_n)])
    tail = np.array([[*w1, theta_c], [*w2, theta_n], [*w3, theta_n]])
    return np.vstack([lead, tail])


def _nominal_step_m(config: LocomotionConfig) -> float:
    return 0.3 if config.max_step_length_m >= 0.3 else config.max_step_length_m


def sample_terrain(waypoints: np.ndarray, heights_m: np.ndarray) -> Terrain:
    """A ramp along the polyline through `waypoints` (n, >= 2) on the sample rectangle at `RESOLUTION_M`: a node's
    height is the height at its nearest point on the polyline, interpolated linearly between
    the `heights_m` of the segment's end waypoints,

        z(p) = h_i + t* (h_{i+1} - h_i),   (i, t*) = argmin_{i, t in [0, 1]} |p - w_i - t (w_{i+1} - w_i)|.

    A smooth surface, as the planners' bilinear terrain is: a foot that lands a few centimetres
    from its planned foothold stands a few millimetres higher or lower, never on the edge of a
    step."""
    x_min, x_max, y_min, y_max = EXTENT_M
    nx = int(round((x_max - x_min) / RESOLUTION_M)) + 1
    ny = int(round((y_max - y_min) / RESOLUTION_M)) + 1
    gx, gy = np.meshgrid(np.linspace(x_min, x_max, nx), np.linspace(y_min, y_max, ny))
    p = np.stack([gx, gy], axis=-1)[..., None, :]
    a = waypoints[:-1, :2]
    seg = waypoints[1:, :2] - a
    t = np.clip(np.sum((p - a) * seg, axis=-1) / np.maximum(np.sum(seg * seg, axis=-1), 1e-12), 0.0, 1.0)
    d2 = np.sum((p - a - t[..., None] * seg) ** 2, axis=-1)
    i = np.argmin(d2, axis=-1)
    h = np.asarray(heights_m, dtype=np.float64)
    t_best = np.take_along_axis(t, i[..., None], axis=-1)[..., 0]
    z = h[i] + t_best * (h[i + 1] - h[i])
    return Terrain("step-pair", z, extent_m=EXTENT_M, source="model-error sample",
                   default_start=tuple(waypoints[0]), default_goal=tuple(waypoints[-1, :2]))


def step_pair_case(x: np.ndarray, config: LocomotionConfig | None = None) -> StepPairCase:
    """The plan and terrain of sample x = (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n)."""
    cfg = LocomotionConfig() if config is None else config
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.shape != (6,) or not np.all(np.isfinite(x)):
        raise ValueError(f"a sample has six finite features {FEATURES}, got {x}")
    wp = sample_waypoints(x, cfg)
    # The lead-in is one straight flat segment: its inner waypoints add nothing to the ramp.
    vertices = wp[[0, *range(LEAD_IN_STEPS, len(wp))]]
    terrain = sample_terrain(vertices, np.array([0.0, 0.0, x[2], x[2] + x[5], x[2] + x[5]]))
    plan = plan_steps(wp, lambda xs, ys: terrain.height(np.stack([xs, ys], axis=-1)), cfg)
    return StepPairCase(plan, terrain, wp, MEASURED_STEP)


@dataclasses.dataclass(frozen=True)
class StepPairResult:
    """Measured deviations of a batch of samples."""

    deviation_m: np.ndarray
    """(n,) signed Delta y at apex L + 1 (NaN where the robot fell)."""
    fell: np.ndarray
    """(n,) bool: the robot fell before apex L + 1."""
