"""Step-safety limits d_safe, dtheta_safe, z_safe and the locomotion stage's config.

The paper takes d_safe and dtheta_safe from two theorems of Shamsah et al. (TRO 2023, Thm IV.1
and IV.2) that it does not restate. This module derives conservative limits from the PIPM
(`pipm`) for the configured apex-velocity range and foot-placement range instead.

z_safe is the paper's limit on terrain elevation: ground above it is untraversable
(0.15 m). The project's elevation maps start at 0 m, so two traversable footholds differ in
height by at most z_safe, and so does a CoM plane that rises with the terrain between them. The
limits therefore allow the pendulum height z_apex anywhere in [h - z_safe, h + z_safe], though
`psp.plan_steps`, whose CoM plane rises along the path with the apex over the stance foot in
that direction, always has z_apex = h:

    omega_min = sqrt(g / (h + z_safe)),   omega_max = sqrt(g / (h - z_safe)).

d_safe, a step length at which every admissible step has a foot switch. In the phase-space
plan (`sagittal.sagittal_switch`) the switch s solves v1^2 + w1^2 (s - f1)^2 = v2^2 + w2^2 (s - f2)^2.
The difference of the two sides increases monotonically on [f1, f2], so a switch strictly
between the feet exists if and only if

    v2^2 - v1^2 < w1^2 d^2   and   v1^2 - v2^2 < w2^2 d^2,   d = f2 - f1.

Over the admissible pairs, v1, v2 in [v_min, v_max] with |v2 - v1| <= dv (dv clipped to the
range's width), |v2^2 - v1^2| = |v2 - v1| (v2 + v1) is largest at the top of the range,
dv (2 v_max - dv). With the smallest omega, every admissible step of length d is feasible once

    d > d_min = sqrt(dv (2 v_max - dv)) / omega_min,

and d_safe = (1 + margin) d_min, which must not exceed the foot-placement range's longest step,
max_step_length_m. d_safe is a lower bound: every step from d_min up to max_step_length_m is
safe, and the margin (10 %) covers a planner that shortens steps a little below d_safe. d_safe
grows with v_max and with dv. With the defaults, d_min = 0.133 m and d_safe = 0.146 m (the
research code used 0.118 m in MuJoCo and clamped its steps to 0.1..0.3 m).

dtheta_safe, a heading change per step that keeps the next foot inside the lateral placement
range. A waypoint w' = w + d (cos theta', sin theta') that turns by dtheta lies d sin(dtheta)
off the straight continuation of the current heading, and the next foot, l to the side of w'
along its heading, sits

    lambda = l cos(dtheta) +- d sin(dtheta)

to the side of the current stance frame's CoM path (+ when turning towards the foot's side).
With l the nominal offset F and the placement range [lo, hi] (lo < F < hi), R = hypot(F, d) and
phi = atan2(d, F), lambda stays in range while

    dtheta <= phi - acos(hi / R)  (outward; no limit when hi >= R),
    dtheta <= acos(lo / R) - phi  (inward).

Both bounds shrink as d grows, so taking d = max_step_length_m makes dtheta_safe safe for every
step the foot-placement range allows, not just for steps of d_safe (`safe_heading_change_rad`
gives the larger limit of a shorter step: 13.4 degrees at 0.2 m). The bound assumes the foot at
its nominal offset; `psp.plan_steps` checks every planned foot. Widening the range never lowers
dtheta_safe and raises it when the binding side widens. With the defaults, dtheta_safe =
0.095 rad (5.4 degrees, inward-bound); the research code used 5 to 10 degrees.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from ..errors import ConfigError
from .pipm import GRAVITY_M_S2, H_APEX_M


@dataclasses.dataclass(frozen=True)
class SafetyLimits:
    """Step-safety limits of the local and global planners (the paper's symbols)."""

    d_safe: float
    """Safe step length, m: every admissible pair of apex velocities has a foot switch."""
    dtheta_safe: float
    """Safe heading change per step, rad."""
    z_safe: float = 0.15
    """Highest traversable terrain elevation, m (the paper's condition mu_z <= z_safe)."""

    def __post_init__(self) -> None:
        for name in ("d_safe", "dtheta_safe", "z_safe"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be positive and finite, got {value!r}")


@dataclasses.dataclass(frozen=True)
class LocomotionConfig:
    """PIPM and phase-space planning parameters (defaults: the Digit numbers)."""

    apex_velocity_range_m_s: tuple[float, float] = (0.10, 0.80)
    """Admissible sagittal apex velocities."""
    nominal_apex_velocity_m_s: float = 0.40
    """Apex velocity the planner prefers (`psp.apex_velocity_cost`)."""
    max_apex_velocity_change_m_s: float = 0.10
    """Largest change of apex velocity from one step to the next."""
    apex_velocity_grid_step_m_s: float = 0.005
    """Spacing of the candidate next apex velocities searched on each step."""
    lateral_foot_offset_m: float = 0.135
    """Nominal lateral distance of each foot from the CoM path."""
    lateral_foot_offset_range_m: tuple[float, float] = (0.085, 0.185)
    """Admissible lateral distance of a foot from the CoM path (the placement range)."""
    lateral_regulation_weight: float = 1.0
    """Weight of the foot-offset term of `psp.apex_velocity_cost`."""
    max_step_length_m: float = 0.52
    """Longest step the foot-placement range allows (the TAMP step primitives)."""
    h_apex_m: float = H_APEX_M
    """Apex CoM height above the stance foot."""
    d_safe_margin_fraction: float = 0.10
    """d_safe = (1 + margin) d_min."""
    first_stance_foot: Literal["left", "right"] = "left"
    """Stance foot at the first waypoint."""

    def __post_init__(self) -> None:
        v_lo, v_hi = self.apex_velocity_range_m_s
        if not 0.0 < v_lo < v_hi:
            raise ConfigError("apex_velocity_range_m_s must satisfy 0 < low < high")
        if not v_lo <= self.nominal_apex_velocity_m_s <= v_hi:
            raise ConfigError("nominal_apex_velocity_m_s must lie in apex_velocity_range_m_s")
        lo, hi = self.lateral_foot_offset_range_m
        if not 0.0 < lo < self.lateral_foot_offset_m < hi:
            raise ConfigError(
                "lateral_foot_offset_range_m must satisfy 0 < low < lateral_foot_offset_m < high")
        for name in ("max_apex_velocity_change_m_s", "apex_velocity_grid_step_m_s",
                     "max_step_length_m", "h_apex_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be positive and finite, got {value!r}")
        for name in ("lateral_regulation_weight", "d_safe_margin_fraction"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"{name} must be non-negative")
        if self.first_stance_foot not in ("left", "right"):
            raise ConfigError("first_stance_foot must be 'left' or 'right'")


Z_SAFE_M = 0.15
"""The paper's z_safe: ground above 0.15 m is untraversable."""


def omega_range_per_s(config: LocomotionConfig, z_safe: float = Z_SAFE_M) -> tuple[float, float]:
    """(sqrt(g / (h + z_safe)), sqrt(g / (h - z_safe))): the admissible PIPM omegas, 1/s."""
    h, dz = config.h_apex_m, z_safe
    if not 0.0 < dz < h:
        raise ConfigError(f"z_safe must lie in (0, h_apex_m = {h} m), got {dz!r}")
    return math.sqrt(GRAVITY_M_S2 / (h + dz)), math.sqrt(GRAVITY_M_S2 / (h - dz))


def feasible_step_length_m(config: LocomotionConfig, z_safe: float = Z_SAFE_M) -> float:
    """d_min = sqrt(dv (2 v_max - dv)) / omega_min: every admissible step longer is feasible."""
    v_lo, v_hi = config.apex_velocity_range_m_s
    dv = min(config.max_apex_velocity_change_m_s, v_hi - v_lo)
    return math.sqrt(dv * (2.0 * v_hi - dv)) / omega_range_per_s(config, z_safe)[0]


def safe_heading_change_rad(step_length_m: float, config: LocomotionConfig) -> float:
    """The largest dtheta with F cos(dtheta) +- d sin(dtheta) inside [lo, hi] for step length d:
    min(phi - acos(hi / R), acos(lo / R) - phi), R = hypot(F, d), phi = atan2(d, F)."""
    nominal = config.lateral_foot_offset_m
    lo, hi = config.lateral_foot_offset_range_m
    radius = math.hypot(nominal, step_length_m)
    phi = math.atan2(step_length_m, nominal)
    inward = math.acos(lo / radius) - phi
    outward = phi - math.acos(hi / radius) if hi < radius else math.pi / 2.0
    return min(inward, outward, math.pi / 2.0)


def derive_limits(config: LocomotionConfig, z_safe: float = Z_SAFE_M) -> SafetyLimits:
    """SafetyLimits(d_safe = (1 + margin) d_min, dtheta_safe at max_step_length_m, z_safe)
    from the PIPM; the derivation is in this module's docstring.

    Raises ConfigError when no step up to max_step_length_m is safe for the velocity range."""
    d_safe = (1.0 + config.d_safe_margin_fraction) * feasible_step_length_m(config, z_safe)
    if d_safe > config.max_step_length_m:
        raise ConfigError(
            f"no safe step length: the apex-velocity range needs steps of {d_safe:.3f} m, "
            f"longer than max_step_length_m = {config.max_step_length_m} m")
    dtheta_safe = safe_heading_change_rad(config.max_step_length_m, config)
    return SafetyLimits(d_safe=d_safe, dtheta_safe=dtheta_safe, z_safe=z_safe)


def default_limits() -> SafetyLimits:
    """derive_limits(LocomotionConfig())."""
    return derive_limits(LocomotionConfig())


@dataclasses.dataclass(frozen=True)
class LimitsConfig:
    """The step-safety limits a run plans and walks under: z_safe as set, d_safe and
    dtheta_safe derived from the locomotion settings (`derive_limits`) unless set outright.
    A run's record holds the resolved values (`resolve`), never a None."""

    z_safe: float = Z_SAFE_M
    """Highest traversable terrain elevation, m (the paper's 0.15)."""
    d_safe: float | None = None
    """Safe step length, m; None: (1 + margin) d_min from the locomotion settings."""
    dtheta_safe: float | None = None
    """Safe heading change per step, rad; None: derived from the foot-placement range."""

    def __post_init__(self) -> None:
        for name in ("z_safe", "d_safe", "dtheta_safe"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"limits.{name} must be positive and finite, got {value!r}")

    def resolve(self, locomotion: LocomotionConfig) -> SafetyLimits:
        """The limits in force: `derive_limits(locomotion, z_safe)` with the fields set here
        taking the place of the derived ones."""
        derived = derive_limits(locomotion, self.z_safe)
        return SafetyLimits(d_safe=derived.d_safe if self.d_safe is None else self.d_safe,
                            dtheta_safe=derived.dtheta_safe if self.dtheta_safe is None else self.dtheta_safe,
                            z_safe=self.z_safe)
