"""Step-safety limits d_safe, dtheta_safe, z_safe, dz_safe and the locomotion stage's config.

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

dz_safe, the largest height difference between consecutive footholds (our addition: the paper
limits each foothold's height, not the change). The PIPM leg runs from the foot on the ground
to the CoM. Over step k the CoM rides the plane z = z_k + h + a s, a = dz / d, s its distance
past foot k along the path; foot k + 1 lies dz higher, d ahead, and a foot lies at most hi
(the placement range's outer edge) to the side of the CoM path. At the switch, s_1 past foot k
and s_2 = d - s_1 short of foot k + 1, the two legs are

    L_k = sqrt(s_1^2 + hi^2 + (h + a s_1)^2),   L_k+1 = sqrt(s_2^2 + hi^2 + (h - a s_2)^2).

The d_safe condition puts the switch strictly between the feet, 0 < s_1 < d, but not where: a
tracking controller holds the CoM on the plane wherever the CoM actually is, and the next foot
lands when its swing ends, with the CoM ahead of or behind the planned switch (the MuJoCo
controller holds z_foot + h + a s at the measured s; in the fall described below it commanded
a stance leg about 0.2 m shorter than at the apex). So every switch in [0, d] must be within
the leg's reach. Stepping up (dz > 0) the stance leg is longest at s_1 = d,
sqrt(d^2 + hi^2 + (h + dz)^2), and the next leg is never shorter than its vertical part
h - dz; stepping down, the two legs swap. Both stay in the usable range [l_min, l_max]
(`LocomotionConfig.leg_length_range_m`) while

    |dz| <= sqrt(l_max^2 - d^2 - hi^2) - h   and   |dz| <= h - l_min.

The first bound shrinks as d grows, so taking d = max_step_length_m makes it hold for every
step the foot-placement range allows (as for dtheta_safe); the second binds only for a leg
that cannot shorten much. dz_max is the smaller, and dz_safe = dz_max / (1 + margin), the
margin (10 %) for feet that land off the planned foothold. A longer leg, a shorter
max_step_length_m or a narrower placement range raise dz_safe.

The default usable range, 0.65 to 1.20 m, is the MuJoCo biped's. Its slide joint runs from 0.55
to 1.10 m hip to foot centre, and the controller clips both legs' slide targets to exactly that
travel, so it can use all of it; the PIPM leg is about 0.10 m longer: the foot radius (0.02 m)
plus the CoM's height above the hip line (0.08 m: at the apex the stance leg measures 0.91 m
with the CoM h = 1.01 m above the ground). The offset is exact for an upright leg; in the
binding case (d = max_step_length_m, dz = dz_max), with the hip 0.10 m nearer the foot's side
than the CoM, the hip-to-foot leg is 1.100 m, the end of the travel. With the defaults
dz_max = 0.0555 m and dz_safe = 0.0505 m, below the 6 to 10 cm height changes on which the
biped fell (a ridge's flank, footholds 0.139,
0.033, 0.094 m): in straight walks at 0.146 m and 0.3 m steps over a terrace, up, down or both,
and across a side slope, it walked every change of up to 5 cm and fell on some of 6 cm.

The planners check dz_safe on footholds they place themselves, the lateral foot offset
(`SafetyLimits.lateral_foot_offset_m`) beside the apex waypoints, and on the ground within
`SafetyLimits.foothold_radius_m` of each (`planning.footholds`); `psp.plan_steps` checks the
footholds it plans.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from ..errors import ConfigError
from .pipm import GRAVITY_M_S2, H_APEX_M


LATERAL_FOOT_OFFSET_M = 0.135
"""Nominal lateral distance of each foot from the CoM path (the Digit number)."""

FOOTHOLD_RADIUS_M = 0.05
"""max(F - lo, hi - F) of the default lateral placement range (0.085, 0.185) about F = 0.135."""


@dataclasses.dataclass(frozen=True)
class SafetyLimits:
    """Step-safety limits of the local and global planners (the paper's symbols, and dz_safe)."""

    d_safe: float
    """Safe step length, m: every admissible pair of apex velocities has a foot switch."""
    dtheta_safe: float
    """Safe heading change per step, rad."""
    z_safe: float = 0.15
    """Highest traversable terrain elevation, m (the paper's condition mu_z <= z_safe)."""
    dz_safe: float = math.inf
    """Largest height difference between consecutive footholds, m; `derive_limits` derives it
    from the leg, and inf (the default, for limits built by hand) sets no limit."""
    lateral_foot_offset_m: float = LATERAL_FOOT_OFFSET_M
    """Distance of each foot from its apex waypoint, m: where the planners, which see waypoints
    only, put the footholds they check dz_safe on (`LocomotionConfig.lateral_foot_offset_m`)."""
    foothold_radius_m: float = FOOTHOLD_RADIUS_M
    """How far from that nominal foothold the foot may land, m: the wider side of the lateral
    placement range, max(F - lo, hi - F); the planners also require the ground that near a
    foothold to vary by at most dz_safe (`planning.footholds`)."""

    def __post_init__(self) -> None:
        for name in ("d_safe", "dtheta_safe", "z_safe", "lateral_foot_offset_m", "foothold_radius_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be positive and finite, got {value!r}")
        if not self.dz_safe > 0.0:
            raise ConfigError(f"dz_safe must be positive (inf: no limit), got {self.dz_safe!r}")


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
    lateral_foot_offset_m: float = LATERAL_FOOT_OFFSET_M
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
    leg_length_range_m: tuple[float, float] = (0.65, 1.20)
    """Usable length of the PIPM leg, foot on the ground to CoM (the MuJoCo biped's slide travel
    plus 0.10 m; see the module docstring): it bounds dz_safe."""
    dz_safe_margin_fraction: float = 0.10
    """dz_safe = dz_max / (1 + margin)."""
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
        leg_lo, leg_hi = self.leg_length_range_m
        if not (0.0 < leg_lo < self.h_apex_m < leg_hi and math.isfinite(leg_hi)):
            raise ConfigError("leg_length_range_m must satisfy 0 < low < h_apex_m < high")
        for name in ("lateral_regulation_weight", "d_safe_margin_fraction", "dz_safe_margin_fraction"):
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


def reachable_height_change_m(step_length_m: float, config: LocomotionConfig) -> float:
    """dz_max = min(sqrt(l_max^2 - d^2 - hi^2) - h, h - l_min): the largest height difference
    between consecutive footholds d apart that keeps both PIPM legs in leg_length_range_m for
    every switch between the feet (module docstring); negative where the leg cannot reach."""
    leg_lo, leg_hi = config.leg_length_range_m
    outer = config.lateral_foot_offset_range_m[1]
    level = leg_hi ** 2 - step_length_m ** 2 - outer ** 2
    reach = math.sqrt(level) - config.h_apex_m if level > 0.0 else -math.inf
    return min(reach, config.h_apex_m - leg_lo)


def derive_limits(config: LocomotionConfig, z_safe: float = Z_SAFE_M) -> SafetyLimits:
    """SafetyLimits(d_safe = (1 + margin) d_min, dtheta_safe at max_step_length_m, z_safe,
    dz_safe = dz_max(max_step_length_m) / (1 + margin)) from the PIPM and the leg; the
    derivation is in this module's docstring.

    Raises ConfigError when no step up to max_step_length_m is safe for the velocity range, or
    when the leg cannot keep to its range on the longest step even on level ground."""
    d_safe = (1.0 + config.d_safe_margin_fraction) * feasible_step_length_m(config, z_safe)
    if d_safe > config.max_step_length_m:
        raise ConfigError(
            f"no safe step length: the apex-velocity range needs steps of {d_safe:.3f} m, "
            f"longer than max_step_length_m = {config.max_step_length_m} m")
    dtheta_safe = safe_heading_change_rad(config.max_step_length_m, config)
    dz_max = reachable_height_change_m(config.max_step_length_m, config)
    if not dz_max > 0.0:
        raise ConfigError(
            f"no safe height change: a leg of at most {config.leg_length_range_m[1]} m cannot "
            f"reach a level foothold max_step_length_m = {config.max_step_length_m} m ahead "
            f"with the CoM {config.h_apex_m} m up")
    dz_safe = dz_max / (1.0 + config.dz_safe_margin_fraction)
    lo, hi = config.lateral_foot_offset_range_m
    nominal = config.lateral_foot_offset_m
    return SafetyLimits(d_safe=d_safe, dtheta_safe=dtheta_safe, z_safe=z_safe, dz_safe=dz_safe,
                        lateral_foot_offset_m=nominal,
                        foothold_radius_m=max(nominal - lo, hi - nominal))


def default_limits() -> SafetyLimits:
    """derive_limits(LocomotionConfig())."""
    return derive_limits(LocomotionConfig())


@dataclasses.dataclass(frozen=True)
class LimitsConfig:
    """The step-safety limits a run plans and walks under: z_safe as set, d_safe, dtheta_safe
    and dz_safe derived from the locomotion settings (`derive_limits`) unless set outright.
    A run's record holds the resolved values (`resolve`), never a None."""

    z_safe: float = Z_SAFE_M
    """Highest traversable terrain elevation, m (the paper's 0.15)."""
    d_safe: float | None = None
    """Safe step length, m; None: (1 + margin) d_min from the locomotion settings."""
    dtheta_safe: float | None = None
    """Safe heading change per step, rad; None: derived from the foot-placement range."""
    dz_safe: float | None = None
    """Largest height difference between consecutive footholds, m; None: derived from the leg
    length range; inf: no limit."""

    def __post_init__(self) -> None:
        for name in ("z_safe", "d_safe", "dtheta_safe"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"limits.{name} must be positive and finite, got {value!r}")
        if self.dz_safe is not None and not self.dz_safe > 0.0:
            raise ConfigError(f"limits.dz_safe must be positive (inf: no limit), got {self.dz_safe!r}")

    def resolve(self, locomotion: LocomotionConfig) -> SafetyLimits:
        """The limits in force: `derive_limits(locomotion, z_safe)` with the fields set here
        taking the place of the derived ones."""
        derived = derive_limits(locomotion, self.z_safe)
        return dataclasses.replace(
            derived,
            d_safe=derived.d_safe if self.d_safe is None else self.d_safe,
            dtheta_safe=derived.dtheta_safe if self.dtheta_safe is None else self.dtheta_safe,
            dz_safe=derived.dz_safe if self.dz_safe is None else self.dz_safe)
