"""Locomotion: PIPM dynamics, phase-space planning of footsteps, step-safety limits.

- `pipm`: the pendulum's closed-form flow;
- `sagittal`, `lateral`: the two halves of one phase-space step (switch and timing, next foot);
- `psp`: `plan_steps`, the plan through a sequence of apex waypoints;
- `step_plan`: the plan's record `StepPlan`, shared by the planners and the simulators;
- `safety`: d_safe, dtheta_safe, z_safe, dz_safe and the locomotion config;
- `features`: the model-error GP's step features and predictor protocol.
"""

from .lateral import LateralPlacement, lateral_placement, periodic_sway_m, two_step_lateral_foot
from .pipm import (
    GRAVITY_M_S2,
    H_APEX_M,
    acceleration,
    flow,
    omega,
    orbital_energy,
    pendulum_height_m,
    travel_time_s,
)
from .psp import HeightSource, apex_velocity_cost, plan_steps
from .safety import (
    Z_SAFE_M,
    LimitsConfig,
    LocomotionConfig,
    SafetyLimits,
    default_limits,
    derive_limits,
    feasible_step_length_m,
    omega_range_per_s,
    reachable_height_change_m,
    safe_heading_change_rad,
)
from .sagittal import SagittalSwitch, half_step_time_s, sagittal_switch
from .step_plan import StepPlan, StepStatus, plan_waypoints

__all__ = [
    "GRAVITY_M_S2", "H_APEX_M", "HeightSource", "LateralPlacement", "LimitsConfig", "LocomotionConfig",
    "SafetyLimits", "SagittalSwitch", "StepPlan", "StepStatus", "acceleration",
    "apex_velocity_cost", "default_limits", "derive_limits", "feasible_step_length_m", "flow",
    "half_step_time_s", "lateral_placement", "omega", "omega_range_per_s", "orbital_energy",
    "pendulum_height_m", "periodic_sway_m", "plan_steps", "plan_waypoints", "reachable_height_change_m",
    "safe_heading_change_rad",
    "sagittal_switch", "travel_time_s", "two_step_lateral_foot", "Z_SAFE_M",
]
