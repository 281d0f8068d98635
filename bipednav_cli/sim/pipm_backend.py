"""The reduced-order backend: the PIPM walks the plan on the true terrain, perturbed by the
model-error GP.

Step k of a plan lands foot k + 1 and ends at apex k + 1. The backend draws the step's lateral
deviation from the model-error GP at the step's features x_k = (d_c, dtheta_c, dz_c, d_n,
dtheta_n, dz_n) (`locomotion.step_features` on the plan's waypoints and the TRUE terrain heights):

    |Delta y_k| = | mu(x_k) + sigma(x_k) eps_k |,   eps_k ~ N(0, 1) from the seed's simulator stream,
    Delta y_k   = s_k |Delta y_k|,                  s_k = +1 (left stance at apex k + 1) or -1,

and shifts apex k + 1 and the landing foot by Delta y_k along the robot's left axis at heading
theta_{k+1}: the foot is placed relative to the CoM, so it moves with it. The deviation does not
carry over to step k + 1: the foot placement of the next step corrects it, as the H-LIP
controller of the full-order backend does, and the model-error GP is trained on exactly that
quantity (the deviation of one step started from the steady gait). The true terrain height under
the shifted foot sets the achieved apex height z_foot + h_apex.

The walk stops at the first step that
- is not walkable in the plan (no foot switch: the pendulum falls; or a foothold more than
  dz_safe above or below the last: the leg cannot reach it, a fall too),
- lands where the true terrain differs from the planned foothold height by more than
  `PipmConfig.height_tolerance_m` (the leg cannot absorb it: a fall), or
- lands on untraversable ground (true height above z_safe) or off the map.
With a zero model-error predictor the executed apexes and footholds are the plan's, exactly.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..locomotion import SafetyLimits, StepPlan, StepStatus, plan_waypoints
from ..locomotion.pipm import H_APEX_M
from ..locomotion.features import ZeroModelError, step_features
from ..seeding import rng
from ..terrain import Terrain
from .point_mass import PointMassSampler
from .protocol import Execution, StepOutcome


_WALKABLE = (StepStatus.FEASIBLE, StepStatus.FOOTHOLD_TOO_HIGH, StepStatus.STEP_TOO_LONG,
             StepStatus.LATERAL_RANGE)
"""Plan steps walked as planned (the others have no foot switch, or a height change beyond
dz_safe: the robot falls); a foothold above z_safe is judged on the true terrain, and a long
step or a foot outside the placement range is walked as planned."""


@dataclasses.dataclass(frozen=True)
class PipmConfig:
    """The reduced-order backend's settings."""

    height_tolerance_m: float = 0.10
    """The most the true foothold height may differ from the planned one before the step fails
    (about half the telescoping leg's stroke around its nominal length)."""
    h_apex_m: float = H_APEX_M
    """CoM height above the stance foot at apex."""
    stochastic: bool = True
    """Draw the deviation from N(mu, sigma^2) (True) or take the GP mean |mu| (False)."""


def _deviation_model(model_error, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = np.asarray(model_error.predict(features), dtype=np.float64).reshape(-1)
    predict_var = getattr(model_error, "predict_var", None)
    var = np.zeros_like(mean) if predict_var is None else np.asarray(
        predict_var(features), dtype=np.float64).reshape(-1)
    return mean, np.maximum(var, 0.0)


class PipmSimulator:
    """The `pipm` backend (see the module docstring); `model_error` has `predict(features)`
    and, optionally, `predict_var(features)` (default: `ZeroModelError`)."""

    name = "pipm"

    def __init__(self, model_error=None, config: PipmConfig | None = None) -> None:
        self.model_error = model_error if model_error is not None else ZeroModelError()
        self.config = config if config is not None else PipmConfig()

    def execute(self, plan: StepPlan, terrain: Terrain, *, seed: int, limits: SafetyLimits,
                max_steps: int | None = None) -> Execution:
        """Walk the plan; see the module docstring. Vectorised over the steps."""
        t0 = time.perf_counter()
        n_planned = len(plan.foot) - 1
        m = n_planned if max_steps is None else max(0, min(int(max_steps), n_planned))
        if m == 0:
            return Execution(self.name, (), n_planned, time.perf_counter() - t0, 0.0)
        waypoints = plan_waypoints(plan)
        # Features of the whole plan, then the walked steps: a walk cut short still knows the
        # step that follows its last one (the last row of a path has no next step).
        features = step_features(waypoints, terrain)[:m]
        mean, var = _deviation_model(self.model_error, features)
        eps = rng(seed, "simulator").standard_normal(m) if self.config.stochastic else np.zeros(m)
        magnitude = np.abs(mean + np.sqrt(var) * eps)
        sign = np.array([1.0 if f == "left" else -1.0 for f in plan.foot[1: m + 1]])
        dy = sign * magnitude
        theta = plan.heading[1: m + 1]
        lat = np.column_stack([-np.sin(theta), np.cos(theta)])
        shift = dy[:, None] * lat
        apex_xy = plan.apex_position[1: m + 1, :2] + shift
        foot_xy = plan.footsteps[1: m + 1, :2] + shift
        on_map = terrain.contains(foot_xy)
        z_true = np.where(on_map, terrain.height(np.where(on_map[:, None], foot_xy, 0.0)), np.nan)
        duration = plan.t1_s[:m] + plan.t2_s[:m]

        outcomes = []
        for k in range(m):
            fell, untraversable, reason = False, False, ""
            status = plan.status[k]
            if status not in _WALKABLE or not np.isfinite(duration[k]):
                fell, reason = True, f"step {k} cannot be walked as planned ({status.name.lower()}: {plan.reason[k]})"
            elif not on_map[k]:
                untraversable, reason = True, f"step {k} lands off the map"
            elif z_true[k] > limits.z_safe:
                untraversable = True
                reason = f"step {k} lands on untraversable ground ({z_true[k]:.3f} m > z_safe = {limits.z_safe} m)"
            elif abs(z_true[k] - plan.footsteps[k + 1, 2]) > self.config.height_tolerance_m:
                fell = True
                reason = (f"step {k} lands {z_true[k] - plan.footsteps[k + 1, 2]:+.3f} m from the planned "
                          f"foothold height (tolerance {self.config.height_tolerance_m} m)")
            outcomes.append(StepOutcome(
                index=k, foot=plan.foot[k + 1],
                planned_apex_m=tuple(float(v) for v in plan.apex_position[k + 1]),
                achieved_apex_m=(float(apex_xy[k, 0]), float(apex_xy[k, 1]),
                                 float(z_true[k] + self.config.h_apex_m)),
                achieved_apex_velocity_m_s=float(plan.apex_velocity_m_s[k + 1]),
                foothold_m=(float(foot_xy[k, 0]), float(foot_xy[k, 1]), float(z_true[k])),
                planned_foothold_m=tuple(float(v) for v in plan.footsteps[k + 1]),
                lateral_deviation_m=float(dy[k]),
                deviation_world_m=(float(shift[k, 0]), float(shift[k, 1])),
                terrain_height_m=float(z_true[k]),
                untraversable=untraversable, fell=fell, reason=reason,
                duration_s=float(duration[k]) if np.isfinite(duration[k]) else 0.0,
            ))
            if reason:
                break
        sim_time = float(sum(o.duration_s for o in outcomes))
        return Execution(self.name, tuple(outcomes), n_planned, time.perf_counter() - t0, sim_time)

    def step_pair_deviations(self, samples: np.ndarray, *, seed: int):
        """The model-error experiment on the exact point mass (`sim.point_mass`), not on this
        backend's GP-perturbed steps (which would learn the model from itself)."""
        return PointMassSampler().step_pair_deviations(samples, seed=seed)
