"""What the navigation loop knows of the robot between epochs (`RobotState`) and how a walker
walks an epoch's phase-space plan (`Walker`, `Walk`, `StepCheck`, `Look`); the walkers themselves are in
`walkers`."""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple, Protocol

import numpy as np

from ..locomotion import LocomotionConfig, StepPlan
from ..sim import Execution


@dataclasses.dataclass
class RobotState:
    """The robot as the loop knows it between epochs."""

    pose: np.ndarray
    """(x, y, theta) of its apex waypoint, m and rad."""
    velocity_m_s: float
    """Sagittal apex velocity."""
    stance: str
    """The stance foot at that apex, 'left' or 'right'."""
    steps: int = 0
    """Steps walked so far."""
    trail: np.ndarray | None = None
    """(m, 3) the apex poses walked through, oldest first, `pose` last: ground the robot has
    stood on (`recoveries.retrace_target`), each with the heading its plan had there (a body's
    yaw sways from step to step about it), the last with the robot's own. None: `pose` alone."""
    footholds: np.ndarray | None = None
    """(f, 3) where its feet landed, (x, y) and the height each measured (`world.measured_heights`)."""
    foot_offset_m: float | None = None
    """Where its stance foot is, as a distance from `pose` towards the stance side, when a
    walker that carries the robot from plan to plan measured it (the next phase-space plan
    starts from that foot); None: the plan's nominal offset."""

    def __post_init__(self) -> None:
        self.pose = np.asarray(self.pose, np.float64)
        if self.trail is None:
            self.trail = self.pose[None, :].copy()
        self.footholds = np.zeros((0, 3)) if self.footholds is None else np.asarray(self.footholds, np.float64)

    def walked_to(self, poses: np.ndarray, velocity_m_s: float, stance: str,
                  footholds: np.ndarray | None = None, foot_offset_m: float | None = None,
                  planned_headings_rad: np.ndarray | None = None) -> "RobotState":
        """The robot after walking one step to each of `poses` ((n, 3), n >= 1), the last its new
        pose, its feet landing at `footholds` ((n, 3) x, y, measured height; None: not known),
        its stance foot `foot_offset_m` from the new pose (None: not measured); the trail takes
        `planned_headings_rad` (n,) as the headings of all but the last (None: the poses')."""
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        trail = poses.copy()
        if planned_headings_rad is not None:
            trail[:-1, 2] = np.asarray(planned_headings_rad, np.float64)[:-1]
        feet = self.footholds if footholds is None else np.vstack([self.footholds, np.reshape(footholds, (-1, 3))])
        return RobotState(poses[-1].copy(), velocity_m_s, stance, self.steps + len(poses),
                          np.vstack([self.trail, trail]), feet, foot_offset_m)

    @classmethod
    def at_start(cls, start: np.ndarray, locomotion: LocomotionConfig) -> "RobotState":
        """Standing at `start` with the nominal apex velocity on the first stance foot."""
        return cls(np.asarray(start, np.float64).copy(), locomotion.nominal_apex_velocity_m_s,
                   locomotion.first_stance_foot)


class Walk(NamedTuple):
    """What a walker did with an epoch's step plan."""

    walked: int
    """Steps walked."""
    robot: RobotState | None
    """The robot after the walk; None when it failed."""
    failure: str | None
    """Why the walk failed (a fall, an untraversable foothold, no step at all), or None."""
    execution: Execution | None
    """The simulator's record of the walk; None for a walk that is the plan itself."""
    category: str | None = None
    """The failure's category (a key of `records.OUTCOMES`), or None."""
    stopped: bool = False
    """The walk stopped before a planned foothold that its own footholds or the sensor's look
    showed to be too high or off its planned height (`MapInForce.walkable_steps`), or that the
    phase-space plan could not confirm below z_safe
    (FOOTHOLD_TOO_HIGH): the map is wrong or unsure there, and a retrain is due."""


class Look(NamedTuple):
    """The sensor's look at planned footholds (`RangeSensor.look`): `samples(points (n, 2))` ->
    ((n, k, 2), (n, k)), and the std of a look's height estimate."""

    samples: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    std_m: float


StepCheck = Callable[[np.ndarray, np.ndarray], int]
"""check(planned_feet (n, 3) x, y and planned height, measured_feet (n, 3)) -> how many leading
steps may be walked, the footholds of steps before k known when step k is decided
(`MapInForce.walkable_steps`)."""


class Walker(Protocol):
    """Walks the first `n_steps` steps of an epoch's phase-space plan."""

    walks_backward: bool
    """Whether it can walk the retrace recovery's backward walk (`recoveries.backward_path`)."""

    def walk(self, path: np.ndarray, step_plan: StepPlan, n_steps: int, epoch: int, robot: RobotState,
             check: StepCheck | None = None) -> Walk:
        """Walk steps 0 .. n_steps - 1 of `step_plan`, made through the apex waypoints `path`,
        stopping before the first step `check` refuses."""
        ...

    def turn_about_foothold(self, step_plan: StepPlan) -> np.ndarray | None:
        """Where the walk of `step_plan` would put a foot before its footstep 1 (a turn-about's
        bounce foot, x and y; NaN where it cannot turn about from the robot's state), or None:
        the navigation loop checks it as it checks a step."""
        ...

    def planned_turn_about_foothold(self, step_plan: StepPlan, k: int) -> np.ndarray | None:
        """Where a turn-about at the plan's apex k would put its bounce foot, or None (no bounce
        foot: the navigation loop then keeps no room for one when it cuts a walk)."""
        ...
