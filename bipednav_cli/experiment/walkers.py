"""The two ways the navigation loop walks an epoch's plan (`navigation.Walker`).

- `SimulatorWalker`: a simulator backend walks it on the TRUE terrain; the robot then stands at
  the achieved apex, x_k + (dx, dy) with (dx, dy) the backend's world-frame deviation, with the
  achieved apex velocity (clipped to the admissible range) and the plan's stance foot there;
  the walk fails at the first fall or untraversable foothold;
- `PlanWalker`: the plan itself, as `plan --all` assumes: the robot ends exactly at waypoint
  n_steps of the plan with the plan's apex velocity and stance foot there; a step the plan
  found infeasible (no foot switch) fails the walk before it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..locomotion import LocomotionConfig, SafetyLimits, StepPlan
from ..seeding import seed_sequence
from ..sim import Simulator, plan_waypoints
from ..terrain import Terrain
from .navigation import RobotState, Walk


def epoch_seed(seed: int, epoch: int) -> int:
    """A per-epoch simulator seed: the run seed's simulator stream, child `epoch`."""
    return int(seed_sequence(seed, "simulator").spawn(epoch + 1)[epoch].generate_state(1)[0])


class SimulatorWalker:
    """Walks each epoch's plan with `simulator` on `terrain` under `limits`, the epoch's seed
    drawn from the run seed's simulator stream (`epoch_seed`)."""

    def __init__(self, simulator: Simulator, terrain: Terrain, limits: SafetyLimits, seed: int,
                 locomotion: LocomotionConfig) -> None:
        self.simulator = simulator
        self.terrain = terrain
        self.limits = limits
        self.seed = int(seed)
        self.locomotion = locomotion

    def walk(self, path: np.ndarray, step_plan: StepPlan, n_steps: int, epoch: int, robot: RobotState) -> Walk:
        """Walk the first `n_steps` steps; see the module docstring."""
        ex = self.simulator.execute(step_plan, self.terrain, seed=epoch_seed(self.seed, epoch), limits=self.limits,
                                    max_steps=n_steps)
        walked = ex.steps
        if not walked:
            return Walk(0, None, "the simulator walked no step", ex, "other")
        last = walked[-1]
        if not last.ok:
            fell = last.fell
            return Walk(len(walked), None, ("fell: " if fell else "untraversable: ") + last.reason, ex,
                        "unsafe_fell" if fell else "unsafe_untraversable")
        wp = plan_waypoints(step_plan)
        k = last.index + 1
        pose = np.array([wp[k, 0] + last.deviation_world_m[0], wp[k, 1] + last.deviation_world_m[1], wp[k, 2]])
        velocity = float(np.clip(last.achieved_apex_velocity_m_s, *self.locomotion.apex_velocity_range_m_s))
        after = RobotState(pose, velocity, step_plan.foot[k], robot.steps + len(walked))
        return Walk(len(walked), after, None, ex)


class PlanWalker:
    """The plan walked as planned (see the module docstring)."""

    def walk(self, path: np.ndarray, step_plan: StepPlan, n_steps: int, epoch: int, robot: RobotState) -> Walk:
        """The robot at waypoint `n_steps` of `path`, or a failure at the plan's first infeasible step."""
        k = step_plan.first_infeasible
        if k is not None and k < n_steps:
            return Walk(k, None, f"phase-space plan: step {k} is infeasible ({step_plan.reason[k]})", None, "other")
        after = dataclasses.replace(robot, pose=np.asarray(path[n_steps], np.float64).copy(),
                                    velocity_m_s=float(step_plan.apex_velocity_m_s[n_steps]),
                                    stance=step_plan.foot[n_steps], steps=robot.steps + n_steps)
        return Walk(n_steps, after, None, None)
