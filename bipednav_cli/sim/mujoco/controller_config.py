"""The walking controller's settings: servo gains per leg phase, foot-placement poles, swing shape."""

from __future__ import annotations

import dataclasses

from ...locomotion.pipm import H_APEX_M


@dataclasses.dataclass(frozen=True)
class ServoGains:
    """k_p (N m / rad or N / m) and k_d (N m s / rad or N s / m) of one leg's four servos, in
    `constants.LEG_JOINTS` order."""

    kp: tuple[float, float, float, float]
    kd: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Gains and shapes of the walking controller."""

    h_apex_m: float = H_APEX_M
    """CoM height above the stance foot at apex (the plan's)."""
    stance_gains: ServoGains = ServoGains(kp=(150.0, 900.0, 900.0, 15000.0), kd=(15.0, 90.0, 90.0, 1600.0))
    swing_gains: ServoGains = ServoGains(kp=(40.0, 300.0, 300.0, 2500.0), kd=(3.0, 20.0, 20.0, 80.0))
    sagittal_poles: tuple[float, float] = (0.5, 0.0)
    """Eigenvalues of the step-to-step error map along the heading (`placement_gains`): the
    speed error dies in one step, the position along the path (the plan's schedule) by half a step."""
    lateral_poles: tuple[float, float] = (0.5, 0.0)
    """Eigenvalues of the error map across the heading."""
    clearance_m: float = 0.06
    """Swing foot height above the highest ground between lift-off and target."""
    late_descent_m_s: float = 0.3
    """Speed at which the foot keeps descending after the planned switch until it lands."""
    model_error_rate: float = 0.3
    """Weight of each new step in the running model-error estimate (0 switches it off)."""
    freeze_target_phase: float = 0.85
    """Swing phase after which the foot target stops following the CoM prediction."""
    touchdown_force_n: float = 5.0
    """Normal force at which the swing foot counts as landed."""
    min_touchdown_phase: float = 0.5
    """Swing phase before which contact is ignored (a scuff, not a landing)."""
    step_forward_range_m: tuple[float, float] = (-0.25, 0.65)
    """Reach of the swing foot along the heading from the stance foot."""
    step_lateral_range_m: tuple[float, float] = (0.08, 0.45)
    """Reach of the swing foot across the heading, towards its own side, from the stance foot."""
