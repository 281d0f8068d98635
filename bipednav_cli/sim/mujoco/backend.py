"""The `mujoco` backend: the prismatic biped (`model`) walks a phase-space plan under the
tracking controller (`controller`) on a height field of the true terrain.

One robot from plan to plan (`carry_state`, the default). An `execute` puts the robot at its
plan's apex 0 (`robot.Robot.place`), unless `stand_at(k)` was called since the last one on the
same terrain: it then goes on from the full MuJoCo state (joints, velocities, contacts, the
gait's clock and swing) the robot had at apex k of the last walk. (An apex known only once the
next foot had landed, the CoM never passing over its stance foot, has no such state: the walk
after it starts afresh.) The new plan's footstep 0 is then the foot the robot stands on, and the
swing already under way is retargeted to the new plan's footstep 1: the navigation loop calls
`stand_at` after every walk, so a MuJoCo episode is one walk, not a string of fresh starts. A
walk that ends in a fall or on untraversable ground can be carried on only from an apex before
that step (the navigation loop cuts a walk before a step its check refuses).

The robot, its start and its measurement of each step are `robot`'s.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import numpy as np

from ...locomotion import SafetyLimits, StepPlan
from ...seeding import rng
from ...terrain import Terrain
from ..protocol import Execution, StepOutcome
from ..step_pair import EXTENT_M, MEASURED_STEP, RESOLUTION_M, SHARED_APEX, StepPairResult, step_pair_case
from .model import HfieldSpec, compile_model, hfield_data, hfield_spec, set_hfield, terrain_hfield_spec
from .reversal import bounce_foothold
from .robot import MujocoConfig, Robot

__all__ = ["MujocoConfig", "MujocoSimulator", "STEP_PAIR_LEAD_IN_SAMPLE"]

STEP_PAIR_HEIGHT_RANGE_M = (-0.6, 0.6)
"""Elevations the step-pair height field can hold (every sample shares one compiled model)."""

STEP_PAIR_LEAD_IN_SAMPLE = np.array([0.3, 0.0, 0.0, 0.3, 0.0, 0.0])
"""The sample whose plan walks the shared lead-in (a straight nominal gait on flat ground)."""


class MujocoSimulator:
    """The `mujoco` backend (module docstring): `execute` walks a plan (carrying the robot from
    plan to plan, `protocol.CarriesState`), `step_pair_deviations` measures the model-error
    experiment. `video` (a .gif, or .mp4 with imageio-ffmpeg) records every `execute` from the
    tracking camera into one file, published by `close_video`."""

    name = "mujoco"

    def __init__(self, config: MujocoConfig | None = None, *, video: str | Path | None = None) -> None:
        self.config = config if config is not None else MujocoConfig()
        self.video = None if video is None else Path(video)
        self._writer = None
        if self.video is not None:
            from .video import VideoWriter

            self._writer = VideoWriter(self.video, fps=self.config.video_fps, size=self.config.video_size)
        self._step_pair_robot: Robot | None = None
        self._carried: Robot | None = None
        """The robot of the last walk that left a state to go on from (its `terrain` that walk's)."""
        self._apexes: list = []
        """Snapshots at the apexes the last walk reached (apex 0 first)."""
        self._resume_at: int | None = None
        """The apex `stand_at` named since the last `execute` (None: start afresh)."""

    def close_video(self) -> Path | None:
        """Publish the video of every walk so far (one file, in order); None without one."""
        return None if self._writer is None else self._writer.close()

    def _robot(self, spec: HfieldSpec, data: np.ndarray) -> Robot:
        os.environ.setdefault("MUJOCO_GL", "egl")
        model = compile_model(spec, data, timestep_s=self.config.timestep_s, render_size=self.config.video_size)
        return Robot(model, spec, self.config)

    def _perturbation(self, seed: int) -> tuple[float, float]:
        std = self.config.initial_velocity_std_m_s
        if std <= 0.0:
            return 0.0, 0.0
        draw = rng(seed, "simulator").standard_normal(2) * std
        return float(draw[0]), float(draw[1])

    def execute(self, plan: StepPlan, terrain: Terrain, *, seed: int, limits: SafetyLimits,
                max_steps: int | None = None) -> Execution:
        """Walk the first `max_steps` steps of `plan` (all by default) on `terrain`, from apex 0 or,
        after `stand_at(k)`, from the robot's state at apex k of the last walk on `terrain`; one
        `StepOutcome` per step walked, stopping after a fall or an untraversable foothold."""
        t0 = time.perf_counter()
        n_planned = len(plan.foot) - 1
        m = n_planned if max_steps is None else max(0, min(int(max_steps), n_planned))
        carried = self._carried if self._resume_at is not None and self._carried.terrain is terrain \
            and self._apexes[self._resume_at] is not None else None
        if m == 0:
            if carried is not None:
                self._apexes = [self._apexes[self._resume_at]]
            else:
                self.forget_state()
            self._resume_at = None
            return Execution(self.name, (), n_planned, time.perf_counter() - t0, 0.0)
        if carried is not None:
            robot = carried
            snapshot = self._apexes[self._resume_at]
            robot.rewind(snapshot)
            start_time_s = float(robot.data.time)
        else:
            spec = terrain_hfield_spec(terrain, self.config.hfield_resolution_m)
            robot = self._robot(spec, hfield_data(terrain, spec))
            robot.place(plan, terrain, self._perturbation(seed))
            start_time_s = float(robot.data.time)
        outcomes: list[StepOutcome] = []
        with self._recording(robot) as frame:
            if carried is not None:
                failure = robot.carry_on(snapshot, plan, terrain, limits, frame=frame)
                if failure is not None:
                    self.forget_state()
                    return Execution(self.name, (failure,), n_planned, time.perf_counter() - t0,
                                     float(robot.data.time) - start_time_s)
            sensors, lay = robot.data.sensordata, robot.layout
            start_com = tuple(float(v) for v in sensors[lay.com: lay.com + 3])
            start_velocity = tuple(float(v) for v in sensors[lay.com_velocity: lay.com_velocity + 3])
            robot.apex_snapshots = [robot.snapshot()] if self.config.carry_state else None
            robot.walk(m, limits, outcomes, frame=frame)
        first_bad = next((i for i, o in enumerate(outcomes) if not o.ok), None)
        if first_bad is not None:
            outcomes = outcomes[: first_bad + 1]
        sim_time = float(robot.data.time) - start_time_s
        # The apexes before a failed step stay: the navigation loop may cut the walk there.
        reached = len(outcomes) if first_bad is None else first_bad
        if self.config.carry_state and len(robot.apex_snapshots) == reached + 1:
            self._carried, self._apexes = robot, robot.apex_snapshots
        else:
            self.forget_state()
        self._resume_at = None
        robot.apex_snapshots = None
        return Execution(self.name, tuple(outcomes), n_planned, time.perf_counter() - t0, sim_time,
                         start_com, start_velocity)

    @contextlib.contextmanager
    def _recording(self, robot: Robot):
        """The frame callback of a `VideoRecorder` on `robot` while the block runs (None without
        a video)."""
        if self.video is None:
            yield None
            return
        from .video import VideoRecorder

        with VideoRecorder(robot.model, robot.data, self._writer) as recorder:
            yield recorder.maybe_capture

    def stand_at(self, apex: int) -> None:
        """The next `execute` on the same terrain goes on from the robot's state at apex `apex`
        (0 to the steps the last walk took) of the last executed plan; without a call, or when
        the last walk left no state to go on from (it failed, or its state was not kept), it
        starts afresh at its plan's apex 0."""
        if self._carried is None:
            return
        if not 0 <= int(apex) < len(self._apexes):
            raise ValueError(f"the last walk reached apexes 0 to {len(self._apexes) - 1}, not {apex}")
        self._resume_at = int(apex)

    def turn_about_foothold(self, plan: StepPlan, terrain: Terrain) -> tuple[float, float] | None:
        """Where the next `execute` of `plan` on `terrain` puts the bounce foot of a turn-about
        (`robot.Robot.turn_about_foothold`, NaN where it cannot set off from the robot's state):
        None when it goes on the way the robot faces, or starts afresh."""
        if self._resume_at is None or self._carried.terrain is not terrain or self._apexes[self._resume_at] is None:
            return None
        return self._carried.turn_about_foothold(self._apexes[self._resume_at], plan)

    def planned_turn_about_foothold(self, plan: StepPlan, k: int) -> tuple[float, float] | None:
        """Where the bounce foot of a turn-about at `plan`'s apex k would land were the robot
        there as planned (`reversal.bounce_foothold` from the plan's apex state; NaN where that
        state is outside `reversal.in_range`); None without `carry_state` (every plan then
        starts afresh, facing its own way: no turn-about)."""
        if not self.config.carry_state:
            return None
        theta = float(plan.heading[k])
        hx, hy = np.cos(theta), np.sin(theta)
        v, u = float(plan.apex_velocity_m_s[k]), float(np.nan_to_num(plan.apex_lateral_velocity_m_s[k]))
        return bounce_foothold(plan.foot[k], (float(plan.footsteps[k, 0]), float(plan.footsteps[k, 1])),
                               (float(plan.apex_position[k, 0]), float(plan.apex_position[k, 1])),
                               (v * hx - u * hy, v * hy + u * hx), theta, self.config.controller.h_apex_m)

    def forget_state(self) -> None:
        """Drop the carried state: the next `execute` starts afresh at its plan's apex 0."""
        self._carried, self._apexes, self._resume_at = None, [], None

    def step_pair_deviations(self, samples: np.ndarray, *, seed: int) -> StepPairResult:
        """Signed Delta y (robot-left positive) at apex MEASURED_STEP + 1 of each sample's
        `step_pair_case`, every sample started from the same steady gait at apex SHARED_APEX
        (walked once, on the straight nominal lead-in); NaN and fell where the robot fell.

        One model is compiled for every call (the samples share EXTENT_M and RESOLUTION_M);
        each sample only rewrites its height field."""
        samples = np.asarray(samples, dtype=np.float64).reshape(-1, 6)
        n = len(samples)
        dy = np.full(n, np.nan)
        fell = np.ones(n, dtype=bool)
        robot = self._step_pair_model()
        lead = step_pair_case(STEP_PAIR_LEAD_IN_SAMPLE)
        spec = robot.spec
        set_hfield(robot.model, hfield_data(lead.terrain, spec))
        robot.place(lead.plan, lead.terrain, self._perturbation(seed))
        outcomes: list[StepOutcome] = []
        if not robot.walk(SHARED_APEX, None, outcomes):
            return StepPairResult(deviation_m=dy, fell=fell)
        saved = robot.snapshot()
        end = MEASURED_STEP + 1
        for i, x in enumerate(samples):
            case = step_pair_case(x)
            set_hfield(robot.model, hfield_data(case.terrain, spec))
            robot.restore(saved, case.plan, case.terrain)
            outcomes = []
            ok = robot.walk(end, None, outcomes)
            last = outcomes[-1] if outcomes else None
            if ok and last is not None and last.index == end - 1 and not last.fell:
                dy[i] = last.lateral_deviation_m
                fell[i] = False
        return StepPairResult(deviation_m=dy, fell=fell)

    def _step_pair_model(self) -> Robot:
        if self._step_pair_robot is None:
            lo, hi = STEP_PAIR_HEIGHT_RANGE_M
            spec = hfield_spec(EXTENT_M, RESOLUTION_M, lo, hi)
            self._step_pair_robot = self._robot(spec, None)
        return self._step_pair_robot
