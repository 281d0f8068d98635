"""The reduced-order backend's model-error experiment: an exact point mass walks the step pair.

The `pipm` backend perturbs its steps with the model-error GP, so the GP's training data cannot
come from that backend (it would learn itself). This module measures the deviation of an ideal
point mass instead: a linear inverted pendulum that walks the plan's footholds and timing in the
WORLD frame, where the phase-space plan rotates the apex velocity instantaneously with each
heading change (`locomotion.psp`). The difference is the error of the plan's heading-change
approximation, realised through the dynamics.

For one sample x (`step_pair.step_pair_case`) the point mass starts at apex a = SHARED_APEX of the
plan, over footstep a, with

    c(0) = apex_position[a, :2],
    c'(0) = v_a (cos theta_a, sin theta_a) + u_a (-sin theta_a, cos theta_a),

(v_a the sagittal apex velocity, u_a `apex_lateral_velocity_m_s`, theta_a the heading) and
integrates, per axis and in closed form (`locomotion.pipm.flow`),

    c'' = omega^2 (c - f),

with the stance foot f = footsteps[k, :2] from apex k to the switch of step k (t1_k, omega_k,1),
then f = footsteps[k + 1, :2] from that switch to apex k + 1 (t2_k, omega_k,2), for k = a .. M,
M = MEASURED_STEP. The feet switch at the planned times (time-based, not state-based). At the
planned time of apex M + 1, T = sum_k (t1_k + t2_k), the deviation is the lateral part of the
achieved minus the planned apex (`protocol.lateral_deviation_m`, heading theta_{M+1}):

    Delta y = -sin(theta) (c_x(T) - x_{M+1}) + cos(theta) (c_y(T) - y_{M+1}).

On a straight path the world-frame flow is the plan's own flow, so Delta y = 0 to rounding
whatever the step lengths; a heading change makes it non-zero. Height changes do not enter:
the plan's CoM plane keeps the pendulum height at h_apex over every stance foot, so omega and
the horizontal motion do not depend on dz (the full-order backend is where dz matters). A
sample whose plan has no foot switch on these steps (NaN timing) is a fall: Delta y = NaN.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..locomotion import LocomotionConfig, StepPlan
from ..locomotion.pipm import flow
from .protocol import lateral_deviation_m
from .step_pair import SHARED_APEX, StepPairResult, step_pair_case


def point_mass_apex(plan: StepPlan, start_apex: int, end_apex: int) -> np.ndarray:
    """The CoM (x, y) of the world-frame LIP at the planned time of apex `end_apex`, started at
    the planned apex state `start_apex` (see the module docstring); NaN if the timing is not
    finite."""
    theta = float(plan.heading[start_apex])
    forward = np.array([np.cos(theta), np.sin(theta)])
    left = np.array([-np.sin(theta), np.cos(theta)])
    com = np.asarray(plan.apex_position[start_apex, :2], dtype=np.float64)
    vel = plan.apex_velocity_m_s[start_apex] * forward \
        + plan.apex_lateral_velocity_m_s[start_apex] * left
    for k in range(start_apex, end_apex):
        for foot, duration, w in ((plan.footsteps[k, :2], plan.t1_s[k], plan.omega_per_s[k, 0]),
                                  (plan.footsteps[k + 1, :2], plan.t2_s[k], plan.omega_per_s[k, 1])):
            if not (np.isfinite(duration) and np.isfinite(w)):
                return np.full(2, np.nan)
            offset, vel = flow(com - foot, vel, w, duration)
            com = foot + offset
    return com


def point_mass_deviation_m(x: np.ndarray, config: LocomotionConfig | None = None) -> float:
    """Delta y of one sample x = (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n) (module docstring)."""
    case = step_pair_case(x, config)
    end = case.measured_step + 1
    achieved = point_mass_apex(case.plan, SHARED_APEX, end)
    return float(lateral_deviation_m(achieved, case.plan.apex_position[end, :2],
                                     case.plan.heading[end]))


@dataclasses.dataclass(frozen=True)
class PointMassSampler:
    """The pipm backend's step-pair sampler: the exact world-frame point mass of this module.

    Deterministic: `seed` is accepted for the protocol (the full-order backend uses it) and
    does not change the result."""

    name: str = "pipm"
    locomotion: LocomotionConfig = dataclasses.field(default_factory=LocomotionConfig)

    def step_pair_deviations(self, samples: np.ndarray, *, seed: int) -> StepPairResult:
        """Signed Delta y at apex MEASURED_STEP + 1 for each row of `samples` (n, 6)."""
        samples = np.asarray(samples, dtype=np.float64).reshape(-1, 6)
        dy = np.array([point_mass_deviation_m(x, self.locomotion) for x in samples], dtype=np.float64)
        return StepPairResult(deviation_m=dy, fell=~np.isfinite(dy))


__all__ = ["PointMassSampler", "point_mass_apex", "point_mass_deviation_m"]
