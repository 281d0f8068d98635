"""The two ways the navigation loop walks an epoch's plan (`walk.Walker`).

- `SimulatorWalker`: a simulator backend walks it on the TRUE terrain; the robot then stands at
  the achieved apex, x_k + (dx, dy) with (dx, dy) the backend's world-frame deviation, with the
  achieved apex velocity (clipped to the admissible range), the measured heading where the
  backend has one (the plan's otherwise; the trail keeps the plan's headings at the apexes
  before, `RobotState.trail`) and the plan's stance foot there; a backend that
  carries its robot from plan to plan (`sim.CarriesState`) is told the apex the walk ended at
  (`stand_at`), so the next plan's walk goes on from there;
  the walk fails at the first fall or untraversable foothold, and stops short (`Walk.stopped`)
  before the first planned foothold the navigator's check refuses (`MapInForce.walkable_steps`);
- `PlanWalker`: the plan itself, as `plan --all` assumes: the robot ends exactly at waypoint
  n_steps of the plan with the plan's apex velocity and stance foot there; a step the plan
  found infeasible (no foot switch) fails the walk before it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..locomotion import LocomotionConfig, SafetyLimits, StepPlan
from ..locomotion.features import wrap_angle
from ..seeding import seed_sequence
from ..sim import CarriesState, Simulator, plan_waypoints
from ..terrain import Terrain
from .walk import RobotState, StepCheck, Walk


def epoch_seed(seed: int, epoch: int) -> int:
    """A per-epoch simulator seed: the run seed's simulator stream, child `epoch`."""
    return int(seed_sequence(seed, "simulator").spawn(epoch + 1)[epoch].generate_state(1)[0])


def stance_foot_offset_m(pose: np.ndarray, foothold: np.ndarray, stance: str, locomotion: LocomotionConfig) -> float:
    """How far the stance foot at `foothold` lies from the apex `pose` towards the stance side,

        f = s (-sin(theta) (x_f - x) + cos(theta) (y_f - y)),   s = +1 left, -1 right,

    clipped to the lateral placement range (`lateral_foot_offset_range_m`): the first foot of the
    next phase-space plan, kept where a plan may put a foot."""
    theta = float(pose[2])
    sign = 1.0 if stance == "left" else -1.0
    f = sign * (-math.sin(theta) * (foothold[0] - pose[0]) + math.cos(theta) * (foothold[1] - pose[1]))
    lo, hi = locomotion.lateral_foot_offset_range_m
    return float(min(max(f, lo), hi)) if math.isfinite(f) else locomotion.lateral_foot_offset_m


class SimulatorWalker:
    """Walks each epoch's plan with `simulator` on `terrain` under `limits`, the epoch's seed
    drawn from the run seed's simulator stream (`epoch_seed`); `walks_backward` is the backend's
    capability (`sim.SimulatorSpec.walks_backward`)."""

    def __init__(self, simulator: Simulator, terrain: Terrain, limits: SafetyLimits, seed: int,
                 locomotion: LocomotionConfig, *, walks_backward: bool = False) -> None:
        self.simulator = simulator
        self.walks_backward = walks_backward
        self.carries_state = isinstance(simulator, CarriesState)
        """The backend keeps its robot from walk to walk (`sim.CarriesState`)."""
        self.terrain = terrain
        self.limits = limits
        self.seed = int(seed)
        self.locomotion = locomotion

    def walk(self, path: np.ndarray, step_plan: StepPlan, n_steps: int, epoch: int, robot: RobotState,
             check: StepCheck | None = None) -> Walk:
        """Walk the first `n_steps` steps, stopping before the first that `check` refuses; see the
        module docstring. A first step the check refuses is refused before the backend walks:
        its verdict needs no foothold of the walk, and a robot carried on stays as it stands."""
        if check is not None and n_steps and check(step_plan.footsteps[1:2], np.zeros((0, 3))) == 0:
            return Walk(0, robot, None, None, None, True)
        ex = self.simulator.execute(step_plan, self.terrain, seed=epoch_seed(self.seed, epoch), limits=self.limits,
                                    max_steps=n_steps)
        walked = ex.steps
        stopped = False
        if check is not None and walked:
            # A step's outcome depends on the steps before it alone, so the walk cut at the first
            # refused step is the walk that stopped there.
            k = check(step_plan.footsteps[1:len(walked) + 1], np.array([s.foothold_m for s in walked]))
            if k < len(walked):
                walked, stopped = walked[:k], True
                ex = dataclasses.replace(ex, steps=walked, sim_time_s=float(sum(s.duration_s for s in walked)))
        if self.carries_state and (not walked or walked[-1].ok):
            self.simulator.stand_at(len(walked))
        if not walked:
            if stopped:
                return Walk(0, robot, None, ex, None, True)
            return Walk(0, None, "the simulator walked no step", ex, "other")
        last = walked[-1]
        if not last.ok:
            fell = last.fell
            kind = "fell: " if fell else "untraversable: "
            reason = last.reason if last.reason.startswith(kind) else kind + last.reason  # MuJoCo's say it
            return Walk(len(walked), None, reason, ex, "unsafe_fell" if fell else "unsafe_untraversable")
        wp = plan_waypoints(step_plan)
        k = np.array([s.index + 1 for s in walked])
        measured = np.array([s.achieved_heading_rad for s in walked])
        # The measured yaw, unwrapped to within pi of the plan's heading.
        heading = wp[k, 2] + np.nan_to_num(wrap_angle(measured - wp[k, 2]))
        poses = np.column_stack([wp[k, :2] + np.array([s.deviation_world_m for s in walked]), heading])
        velocity = float(np.clip(last.achieved_apex_velocity_m_s, *self.locomotion.apex_velocity_range_m_s))
        feet = np.array([s.foothold_m for s in walked])
        stance = step_plan.foot[k[-1]]
        offset = stance_foot_offset_m(poses[-1], feet[-1], stance, self.locomotion) \
            if self.carries_state else None
        return Walk(len(walked), robot.walked_to(poses, velocity, stance, feet, offset, wp[k, 2]), None, ex, None,
                    stopped)


    def turn_about_foothold(self, step_plan: StepPlan) -> np.ndarray | None:
        """The backend's bounce foot before `step_plan` (`sim.CarriesState.turn_about_foothold`:
        the robot carried on turns about first), or None."""
        return _xy(self.simulator.turn_about_foothold(step_plan, self.terrain)) if self.carries_state else None

    def planned_turn_about_foothold(self, step_plan: StepPlan, k: int) -> np.ndarray | None:
        """Where a turn-about at the plan's apex k would put its bounce foot
        (`sim.CarriesState.planned_turn_about_foothold`), or None."""
        return _xy(self.simulator.planned_turn_about_foothold(step_plan, k)) if self.carries_state else None


def _xy(point: tuple[float, float] | None) -> np.ndarray | None:
    return None if point is None else np.asarray(point, np.float64)


class PlanWalker:
    """The plan walked as planned (see the module docstring)."""

    walks_backward = False
    """`plan --all` answers with one forward plan from start to goal, so a cornered plan ends
    there: the retrace recovery is the episode's."""

    def walk(self, path: np.ndarray, step_plan: StepPlan, n_steps: int, epoch: int, robot: RobotState,
             check: StepCheck | None = None) -> Walk:
        """The robot at waypoint `n_steps` of `path`, or a failure at the plan's first infeasible
        step. `check` has nothing to refuse: the feet land on the map's own heights."""
        k = step_plan.first_infeasible
        if k is not None and k < n_steps:
            return Walk(k, None, f"phase-space plan: step {k} is infeasible ({step_plan.reason[k]})", None, "other")
        after = robot.walked_to(path[1:n_steps + 1], float(step_plan.apex_velocity_m_s[n_steps]),
                                step_plan.foot[n_steps], step_plan.footsteps[1:n_steps + 1])
        return Walk(n_steps, after, None, None)

    def turn_about_foothold(self, step_plan: StepPlan) -> np.ndarray | None:
        """None: the plan is walked as planned, with no foot off it."""
        return None

    def planned_turn_about_foothold(self, step_plan: StepPlan, k: int) -> np.ndarray | None:
        """None: it never turns about."""
        return None
