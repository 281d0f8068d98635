"""The one simulator protocol both backends implement, and the per-step outcome they return.

A simulator walks a phase-space plan (`locomotion.StepPlan`) on the true terrain. The plan's
footstep k is the stance foot under apex k, and step k goes from apex k to apex k + 1. The robot
starts at the plan's apex 0 (its position, heading and velocities) standing on footstep 0, or,
for a backend that `CarriesState`, as the last walk left it;
`execute` walks the steps in order and stops at the first fall or the first foothold on
untraversable ground (true height above z_safe), which is the last outcome it returns.

Deviation. At apex k + 1 the achieved CoM differs from the planned apex by
(dx, dy) = achieved_xy - planned_xy (world frame); in the robot frame of waypoint k + 1
(heading theta) its lateral part is

    Delta y = -sin(theta) dx + cos(theta) dy,

positive to the robot's left. The paper's model-error GP predicts |Delta y| and signs it by the
stance foot (left positive, right negative): `signed_by_foot`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..locomotion import SafetyLimits, StepPlan
from ..terrain import Terrain


@dataclasses.dataclass(frozen=True)
class StepOutcome:
    """What happened on step `index` (apex index -> apex index + 1) of a plan."""

    index: int
    """Step k of the plan: from apex k to apex k + 1."""
    foot: str
    """The foot that lands on this step ('left' or 'right'), footstep k + 1's foot."""
    planned_apex_m: tuple[float, float, float]
    """Apex k + 1 of the plan, world frame."""
    achieved_apex_m: tuple[float, float, float]
    """Where the CoM was at apex k + 1 (its sagittal velocity's minimum over the new stance)."""
    achieved_apex_velocity_m_s: float
    """Sagittal (along the heading) CoM velocity at the achieved apex."""
    foothold_m: tuple[float, float, float]
    """Where the landing foot touched down: x, y and the true terrain height there."""
    planned_foothold_m: tuple[float, float, float]
    """Footstep k + 1 of the plan."""
    lateral_deviation_m: float
    """Delta y: achieved minus planned apex along the robot's left axis at heading k + 1."""
    deviation_world_m: tuple[float, float]
    """(dx, dy): achieved minus planned apex, world frame."""
    terrain_height_m: float
    """True terrain height under the landing foot."""
    untraversable: bool
    """The landing foot is on ground above z_safe."""
    fell: bool
    """The robot fell on this step (or became numerically invalid)."""
    reason: str
    """Why the walk stopped here ('' while it goes on)."""
    duration_s: float
    """Simulated time of the step."""
    achieved_heading_rad: float = math.nan
    """The robot's measured heading (torso yaw) at the achieved apex; NaN where the backend
    does not model one (the robot then keeps the plan's heading)."""

    @property
    def ok(self) -> bool:
        """Neither a fall nor an untraversable foothold."""
        return not (self.fell or self.untraversable)

    def record(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN as None)."""
        out: dict[str, Any] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, tuple) and field.name != "foot":
                value = [_finite_or_none(v) for v in value]
            elif isinstance(value, float):
                value = _finite_or_none(value)
            out[field.name] = value
        return out


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


@dataclasses.dataclass(frozen=True)
class Execution:
    """The outcome of walking a plan: one `StepOutcome` per step walked, in order."""

    backend: str
    steps: tuple[StepOutcome, ...]
    planned_steps: int
    """Number of steps in the plan (len(plan.foot) - 1)."""
    wall_s: float
    """Wall-clock time the backend took."""
    sim_time_s: float
    """Simulated time walked."""
    start_com_m: tuple[float, float, float] | None = None
    """Where the CoM was when this walk began (a backend with a full state; None otherwise):
    the plan's apex 0 for a fresh start, the robot's own state for a carried one."""
    start_com_velocity_m_s: tuple[float, float, float] | None = None
    """The CoM velocity then, world frame."""

    @property
    def completed(self) -> bool:
        """Every planned step walked with no fall and no untraversable foothold."""
        return len(self.steps) == self.planned_steps and all(s.ok for s in self.steps)

    @property
    def fell(self) -> bool:
        """The robot fell on some step."""
        return any(s.fell for s in self.steps)

    @property
    def untraversable(self) -> bool:
        """Some foothold was on ground above z_safe."""
        return any(s.untraversable for s in self.steps)

    @property
    def reason(self) -> str:
        """Why the walk stopped early ('' when it completed)."""
        for s in self.steps:
            if s.reason:
                return s.reason
        return ""

    def lateral_deviations_m(self) -> np.ndarray:
        """Delta y per walked step, shape (len(steps),)."""
        return np.array([s.lateral_deviation_m for s in self.steps], dtype=np.float64)

    def records(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per walked step."""
        return [s.record() for s in self.steps]


@runtime_checkable
class Simulator(Protocol):
    """A backend that walks phase-space plans on a true terrain."""

    name: str

    def execute(self, plan: StepPlan, terrain: Terrain, *, seed: int, limits: SafetyLimits,
                max_steps: int | None = None) -> Execution:
        """Walk the first `max_steps` steps of `plan` (all by default) on `terrain`, from the
        plan's apex 0, deterministically from `seed`; stop after a fall or an untraversable
        foothold (true height above `limits.z_safe`)."""
        ...


@runtime_checkable
class CarriesState(Protocol):
    """A backend whose robot can be one body from plan to plan: after `stand_at(k)` the next
    `execute` starts from the robot's state at apex k of the last executed plan, not at its
    new plan's apex 0 (the navigation loop names the apex each walk ended at, or the one
    before the first step its check refused)."""

    def stand_at(self, apex: int) -> None:
        """The next `execute` starts from the robot's state at apex `apex` of the last plan."""
        ...

    def forget_state(self) -> None:
        """The next `execute` starts afresh at its plan's apex 0."""
        ...

    def turn_about_foothold(self, plan: StepPlan, terrain: Terrain) -> tuple[float, float] | None:
        """Where the next `execute` of `plan` on `terrain` would first put a foot that is not one
        of the plan's: the bounce foot of a turn-about, when the plan sets off the other way
        from the robot carried on (NaN, NaN where it cannot turn about from the robot's state);
        None when there is none."""
        ...

    def planned_turn_about_foothold(self, plan: StepPlan, k: int) -> tuple[float, float] | None:
        """Where the bounce foot of a turn-about at `plan`'s apex k would land were the robot
        there as planned; None for a backend that turns about without one."""
        ...


def lateral_deviation_m(achieved_xy: np.ndarray, planned_xy: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
    """Delta y = -sin(theta) dx + cos(theta) dy with (dx, dy) = achieved - planned; broadcasts."""
    d = np.asarray(achieved_xy, dtype=np.float64) - np.asarray(planned_xy, dtype=np.float64)
    theta = np.asarray(heading_rad, dtype=np.float64)
    return -np.sin(theta) * d[..., 0] + np.cos(theta) * d[..., 1]


def signed_by_foot(magnitude_m: np.ndarray, feet: tuple[str, ...] | list[str]) -> np.ndarray:
    """The paper's sign convention: +|Delta y| when the left foot is the stance foot, -|Delta y|
    for the right."""
    sign = np.array([1.0 if f == "left" else -1.0 for f in feet])
    return sign * np.abs(np.asarray(magnitude_m, dtype=np.float64))
