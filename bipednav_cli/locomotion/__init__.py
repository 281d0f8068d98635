"""Locomotion: PIPM dynamics, phase-space planning of footsteps, step-safety limits."""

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
from .psp import (
    HeightSource,
    LateralPlacement,
    SagittalSwitch,
    StepPlan,
    StepStatus,
    apex_velocity_cost,
    half_step_time_s,
    lateral_placement,
    periodic_sway_m,
    plan_steps,
    sagittal_switch,
    two_step_lateral_foot,
)
from .safety import (
    Z_SAFE_M,
    LimitsConfig,
    LocomotionConfig,
    SafetyLimits,
    default_limits,
    derive_limits,
    feasible_step_length_m,
    omega_range_per_s,
    safe_heading_change_rad,
)

__all__ = [
    "GRAVITY_M_S2", "H_APEX_M", "HeightSource", "LateralPlacement", "LimitsConfig", "LocomotionConfig",
    "SafetyLimits", "SagittalSwitch", "StepPlan", "StepStatus", "acceleration",
    "apex_velocity_cost", "default_limits", "derive_limits", "feasible_step_length_m", "flow",
    "half_step_time_s", "lateral_placement", "omega", "omega_range_per_s", "orbital_energy",
    "pendulum_height_m", "periodic_sway_m", "plan_steps", "safe_heading_change_rad",
    "sagittal_switch", "travel_time_s", "two_step_lateral_foot", "Z_SAFE_M",
]
