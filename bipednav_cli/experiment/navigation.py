"""The navigation loop that `plan --all` and `simulate` share: the paper's Algorithm 1.

Each planning epoch, from the robot's state (`RobotState`) and the map in force (`MapInForce`):
1. the goal as the map allows the feet (`recoveries.goal_with_foot_room`), or, where the map
   leaves it no room and the robot is still far from it, a point near it that has room
   (`recoveries.goal_to_plan_to`, `goal_approach_m`);
2. LDA-G-RRT* from the robot to it, with its recoveries (a bigger budget, wider barriers), or
   the last epoch's route, joined to the robot, where it keeps the planner's rules on the map in
   force (`keep_route`);
3. the first local waypoint the robot can reach without looping round that has room for the
   feet nearby (`GlobalPlan.reachable_local_waypoints`, `recoveries.local_target`), moved to the
   nearest such point; a robot already standing there ends the run (`recoveries.at_local_target`);
4. LDA-L-RRT* (m candidates, j* = argmax -alpha error + beta info) on the footprint map, or on
   the centre-line map when the robot's own footprint is marked untraversable;
5. the phase-space plan (PIPM) from the robot's apex velocity and stance foot;
6. the walk, by a `Walker` (a simulator on the true terrain, or the plan itself): at most the
   epoch's step budget, never onto a step the phase-space plan found infeasible (a plan whose
   first step is infeasible walks nothing and the next epoch plans again, at most
   `max_idle_epochs` times in a row; but a first step whose new foot fails on its height alone,
   `first_foot_unconfirmed`, is walked when the look confirms that foot, and the walk stops
   there), no further than the last pose from which the next
   global plan can leave (`recoveries.steps_to_leave`), and never onto a planned foothold that
   the walk's own footholds, or the sensor's look at it (`Look`), show to be too high
   (`MapInForce.walkable_steps`: the walk stops there, and the learner retrains on the look's
   samples of that foot); a robot that walks nothing looks at the foot it was to take first.
An epoch that finds the robot cornered (no way ahead within its heading limits on the map in
force) walks it back over its own trail instead, when the walker can walk backward and
`max_retraces` allows (`Navigator.retrace`, `recoveries.retrace_target`).
A `Learner` (the episode's sensing and retraining) sets the step budget, hears each walk and may
replace the map in force; without one (`plan --all`) the prior map serves every epoch.

The loop ends when the robot is within `goal_radius_m` of the goal (as the map allows the feet),
stands at the goal's foot-room point, a stage fails, the robot falls or steps on untraversable
ground, or a step or epoch budget runs out (`verdicts.verdict`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, NamedTuple, Protocol

import numpy as np

from ..errors import ConfigError
from ..gp.config import GPConfig
from ..locomotion import LimitsConfig, LocomotionConfig, SafetyLimits, StepPlan, StepStatus, plan_steps
from ..locomotion.features import ModelErrorPredictor
from ..planning import (GlobalPlan, GlobalPlannerConfig, LocalPlan, LocalPlannerConfig, PlannerStatus, follow_route,
                        plan_global, plan_local)
from . import recoveries, turn_about
from .epoch_plan import EpochPlan, epoch_fields
from .mapping import SamplingConfig
from .verdicts import status_category, verdict
from .walk import Look, RobotState, Walk, Walker
from .world import MapInForce, TraversabilityConfig, measured_heights, stood_or_looked


SAFETY_NET_S = 120.0
"""The planners' wall-clock budgets: a safety net only, so that their iteration budgets bind and
a run is the same on a loaded machine as on an idle one."""

INITIAL_ITERATIONS = 150
LR_HYPER = 0.03
"""The first fit of a navigation map: 150 Adam steps at a learning rate of 0.03 reach the maps of
the research code's 450 at 0.01 (`bipednav map` on hills: rmse 0.0302 / 0.0304 m for RBF,
0.0320 / 0.0318 for NN, 0.0302 / 0.0304 for AK; on N37W112 AK 0.0272 / 0.0277) in a third of the
time."""

FIT_POINTS = 600
"""Hyperparameters are refitted on at most this many observations (`GPConfig.max_fit_points`)."""

BUCKETS_PER_OCTAVE = 2
"""Training-set size buckets per doubling (`GPConfig.buckets_per_octave`): the data grow through
every size from 500 to a few thousand, and each bucket compiles the posterior and the prediction
again (about a second each), while padding by up to 50 % costs far less at these sizes."""


def _global_defaults() -> GlobalPlannerConfig:
    base = GlobalPlannerConfig()
    return dataclasses.replace(base, search=dataclasses.replace(base.search, time_budget_s=SAFETY_NET_S))


def _local_defaults() -> LocalPlannerConfig:
    base = LocalPlannerConfig()
    return dataclasses.replace(base, search=dataclasses.replace(base.search, time_budget_s=SAFETY_NET_S))


@dataclasses.dataclass(frozen=True)
class NavigationConfig:
    """What the navigation loop plans with: the limits, the locomotion model, both planners, the
    prior samples and the terrain GP, and the loop's own budgets. `plan` runs on exactly this;
    the episode adds sensing, retraining and the walk (`episode.EpisodeConfig`)."""

    limits: LimitsConfig = LimitsConfig()
    traversability: TraversabilityConfig = TraversabilityConfig()
    locomotion: LocomotionConfig = LocomotionConfig()
    global_planner: GlobalPlannerConfig = dataclasses.field(default_factory=_global_defaults)
    local_planner: LocalPlannerConfig = dataclasses.field(default_factory=_local_defaults)
    sampling: SamplingConfig = SamplingConfig()
    gp: GPConfig = GPConfig(iterations_initial=INITIAL_ITERATIONS, lr_hyper=LR_HYPER,
                            max_fit_points=FIT_POINTS, buckets_per_octave=BUCKETS_PER_OCTAVE)
    max_epochs: int = 1000
    """Planning-epoch budget."""
    target_shift_max_m: float = 0.5
    """How far a local target (or the goal) without room for the feet may move to a point that has it."""
    goal_radius_m: float = 0.3
    """The goal is reached when the robot's waypoint is this near it (the global planner's goal
    radius: nearer than that, LDA-G-RRT* has no waypoint left to give)."""
    max_idle_epochs: int = 2
    """Epochs in a row whose local plan's first step the phase-space plan rejects (or the look
    refuses) before the robot is cornered: each retry draws a new local plan from the same pose,
    on a map that has learned from the look at the refused foot. In the 10-seed study at 5, a
    robot refused twice walked on at the third to fifth try in 5 of 86 such stands; 75 stood
    five times and walked back."""
    max_retraces: int = 5
    """How many times a cornered robot may walk back over its trail in one run
    (`recoveries.retrace_target`); 0 ends the run cornered, as the paper's loop does."""
    goal_approach_m: float = 2.0
    """A goal the map in force leaves no room for the feet is approached, not judged, while the
    robot is farther than this from it: the planners plan to the nearest point with room within
    half of it (`recoveries.goal_to_plan_to`), where the sensor sees the goal; 0: judged at once."""
    keep_route: bool = True
    """Keep the last epoch's global path while it keeps LDA-G-RRT*'s rules on the map in force
    (`global_rrt.follow_route`); False: plan afresh every epoch, as the paper's loop does."""

    def __post_init__(self) -> None:
        if not self.goal_radius_m > 0:
            raise ConfigError("goal_radius_m must be positive")
        if self.max_epochs < 1:
            raise ConfigError("max_epochs must be at least 1")
        if self.max_retraces < 0:
            raise ConfigError("max_retraces must be non-negative")
        if self.max_idle_epochs < 1:
            raise ConfigError("max_idle_epochs must be at least 1")
        if self.target_shift_max_m < 0:
            raise ConfigError("target_shift_max_m must be non-negative")
        if not self.goal_approach_m >= 0:
            raise ConfigError("goal_approach_m must be non-negative")
        self.safety_limits()  # limits that cannot be derived are refused now, not mid-run

    def safety_limits(self) -> SafetyLimits:
        """The limits in force: `limits` resolved against `locomotion` (`LimitsConfig.resolve`)."""
        return self.limits.resolve(self.locomotion)

    def resolved(self) -> "NavigationConfig":
        """This config with the limits in force written out (what a record shows)."""
        lim = self.safety_limits()
        return dataclasses.replace(self, limits=LimitsConfig(z_safe=lim.z_safe, d_safe=lim.d_safe,
                                                             dtheta_safe=lim.dtheta_safe, dz_safe=lim.dz_safe))


def ineffective_rules(config: NavigationConfig) -> dict[str, str]:
    """Keys that would change nothing under `config` (for `config.refuse_ineffective`): what only
    derives d_safe or dz_safe once that limit is set outright, and how a residual is taken when
    no residual raises the map."""
    rules: dict[str, str] = {}
    if config.limits.d_safe is not None:
        rules["locomotion.d_safe_margin_fraction"] = "when limits.d_safe is set (the margin only derives d_safe)"
    if config.limits.dz_safe is not None:
        rules["locomotion.dz_safe_margin_fraction"] = "when limits.dz_safe is set (the margin only derives dz_safe)"
        rules["locomotion.leg_length_range_m"] = "when limits.dz_safe is set (the leg only derives dz_safe)"
    if config.traversability.residual_reach_m == 0:
        rules["traversability.residual_from_landing"] = ("when traversability.residual_reach_m is 0 (no residual "
                                                         "raises the map)")
    return rules


class Navigator:
    """One run's planners, limits, random streams and walker; `epoch` plans and walks once."""

    def __init__(self, config: NavigationConfig, goal: np.ndarray, walker: Walker, *,
                 global_rng: np.random.Generator, local_rng: np.random.Generator,
                 model_error: ModelErrorPredictor, max_steps: int | None = None, look: Look | None = None) -> None:
        self.config = config
        self.limits = config.safety_limits()
        self.goal = np.asarray(goal, np.float64)
        self.walker = walker
        self.global_rng, self.local_rng = global_rng, local_rng
        self.model_error = model_error
        self.max_steps = max_steps
        self.look = look
        self.retraces = 0
        self.route: np.ndarray | None = None  # the last EXACT global path, for `keep_route`
        self.idle = 0  # epochs in a row that walked no step (the first step rejected or refused)

    def epoch(self, index: int, robot: RobotState, world: MapInForce, budget: int | None = None) -> EpochPlan:
        """Plan and walk one epoch (see the module docstring); `budget` caps the steps walked."""
        cfg, lim = self.config, self.limits
        timings = {"global_plan_s": 0.0, "local_plan_s": 0.0, "psp_s": 0.0, "sim_s": 0.0}
        t0 = time.perf_counter()
        pose = robot.pose
        goal_seen, approach = recoveries.goal_to_plan_to(world.foot, self.goal, pose, lim.z_safe,
                                                         cfg.target_shift_max_m, cfg.goal_approach_m, world.plain_foot)

        def global_plan_on(height_map) -> tuple[GlobalPlan, float]:
            def plan(g_cfg: GlobalPlannerConfig, limits: SafetyLimits) -> GlobalPlan:
                return plan_global(height_map, pose, goal_seen, g_cfg, limits, rng=self.global_rng)

            return recoveries.plan_global_with_recoveries(plan, cfg.global_planner, lim)

        kept = None
        if cfg.keep_route and self.route is not None:
            kept = follow_route(world.grid, pose, goal_seen, self.route, cfg.global_planner, lim)
        gplan, factor = (kept, 1.0) if kept is not None else global_plan_on(world.grid)
        gplan, factor, global_map = recoveries.global_on_mean_map(gplan, factor, world.grid, world.mean_grid,
                                                                 global_plan_on)
        self.route = gplan.path if gplan.status is PlannerStatus.EXACT and factor == 1.0 else None
        timings["global_plan_s"] = time.perf_counter() - t0

        def ended(failure: str, category: str, waypoint=None, target=None, lplan=None, local_map=None,
                  looked=None) -> EpochPlan:
            cornered = EpochPlan(index, goal_seen, gplan, factor, waypoint, target, lplan, local_map, None, None,
                                 failure, timings, category, global_map, looked=looked, goal_approach=approach,
                                 blocked_by=failure if category == "cornered" else None)
            if category != "cornered":
                return cornered
            return self.retrace(cornered, robot, world) or cornered

        if gplan.status is not PlannerStatus.EXACT:
            return ended(gplan.failure_message(), status_category(gplan.status, first=index == 0))
        waypoints = gplan.reachable_local_waypoints(pose, lim.d_safe, lim.dtheta_safe)
        if not len(waypoints):
            return ended("the global plan has no local waypoint beyond the robot", "cornered")
        waypoint, target, room = recoveries.local_target(waypoints, lim.z_safe, cfg.target_shift_max_m, world.foot,
                                                         world.plain_foot)
        if room is None:
            return ended(f"local target ({waypoint[0]:.2f}, {waypoint[1]:.2f}) has no room for the feet", "cornered",
                         waypoint)
        there = recoveries.at_local_target(pose, waypoint, target, goal_seen, cfg.local_planner.search.goal_radius_m,
                                           cfg.goal_radius_m)
        if there == recoveries.AT_GOAL and approach:
            there = (f"the robot stands at ({target[0]:.2f}, {target[1]:.2f}) near the goal, which the map leaves "
                     f"no room for the feet")
        if there is not None:
            return ended(there, None if there == recoveries.AT_GOAL else "cornered", waypoint, target)
        t0 = time.perf_counter()

        def local_plan(height_map) -> LocalPlan:
            return plan_local(height_map, pose, target, cfg.local_planner, lim, rng=self.local_rng,
                              uncertainty=world.belief, model_error=self.model_error, first_foot=robot.stance)

        # A target with room only without the feet's caution is planned to without it.
        lplan, local_map = recoveries.plan_on_centre_line(local_plan, world.foot if room is world.foot else None,
                                                          world.grid, world.plain_foot)
        timings["local_plan_s"] = time.perf_counter() - t0
        if lplan.chosen_index is None or lplan.status not in (PlannerStatus.EXACT, PlannerStatus.APPROXIMATE) \
                or len(lplan.path) < 2:
            return ended(f"local plan to ({target[0]:.2f}, {target[1]:.2f}) ended {lplan.status.name}",
                         status_category(lplan.status, first=False, local=True), waypoint, target, lplan, local_map)
        t0 = time.perf_counter()
        sp = plan_steps(lplan.path, world.mean_height, cfg.locomotion, limits=lim,
                        initial_apex_velocity_m_s=robot.velocity_m_s, first_stance=robot.stance,
                        initial_foot_offset_m=robot.foot_offset_m, safety_heights=world.foot_height)
        timings["psp_s"] = time.perf_counter() - t0
        n_walk = len(lplan.path) - 1
        infeasible = sp.first_infeasible
        looks_first = infeasible == 0 and self.look is not None and \
            first_foot_unconfirmed(sp, lim, stance_measured=robot.foot_offset_m is not None)
        if looks_first:
            n_walk = 1  # the look at the first foot decides (`walkable_steps`); the walk stops there
        elif infeasible is not None:
            # The plan itself says that step has no safe foot switch: walk up to it, never onto it.
            if infeasible == 0:
                self.idle += 1
                self.route = None  # the next try searches for another route as well
                if self.idle >= cfg.max_idle_epochs:
                    return ended(f"no walkable plan in {self.idle} epochs in a row: the first step of each local "
                                 f"plan was infeasible, the last {sp.status[0].name.lower()} ({sp.reason[0]})",
                                 "cornered", waypoint, target, lplan, local_map)
                # It stands, and looks at where its first foot was to go (the map learns from it).
                seen = None
                if self.look is not None and np.isfinite(sp.footsteps[1, :2]).all():
                    X, z = self.look.samples(sp.footsteps[1:2, :2])
                    seen = (X[0], z[0])
                return EpochPlan(index, goal_seen, gplan, factor, waypoint, target, lplan, local_map, sp, None,
                                 None, timings, None, global_map, looked=seen, goal_approach=approach,
                                 blocked_by=f"first step {sp.status[0].name.lower()}: {sp.reason[0]}")
            n_walk = infeasible
        if budget is not None:
            n_walk = min(n_walk, budget)
        if self.max_steps is not None:
            n_walk = min(n_walk, self.max_steps - robot.steps)
        n_walk = recoveries.steps_to_leave(world.grid, lplan.path, max(1, n_walk), cfg.global_planner.d_step, lim,
                                           turn_about.room(self.walker, sp, world, lim, cfg.locomotion, self.look))
        # A walk up to a foot the map cannot confirm stops there: the map is to learn from what
        # the walk there sensed before the next plan.
        unconfirmed = looks_first or (infeasible is not None and n_walk == infeasible
                                      and sp.status[infeasible] is StepStatus.FOOTHOLD_TOO_HIGH)
        walk, seen = self._walk_looking(lplan.path, sp, n_walk, index, robot, world, unconfirmed, looks_first)
        if walk.execution is not None:
            timings["sim_s"] = walk.execution.wall_s
        self.idle = 0 if walk.walked > 0 or walk.robot is None else self.idle + 1
        if self.idle >= cfg.max_idle_epochs:
            return ended(f"no walkable plan in {self.idle} epochs in a row: the last one's first foothold was "
                         f"refused", "cornered", waypoint, target, lplan, local_map, seen)
        blocked = None
        if looks_first and walk.walked == 0 and walk.robot is not None:
            self.route = None  # the next try searches for another route as well
            blocked = f"first step {sp.status[0].name.lower()}, and the look refused the foot: {sp.reason[0]}"
        return EpochPlan(index, goal_seen, gplan, factor, waypoint, target, lplan, local_map, sp, walk,
                         walk.failure, timings, walk.category, global_map, looked=seen, goal_approach=approach,
                         blocked_by=blocked)

    def _walk_looking(self, path: np.ndarray, sp: StepPlan, n_walk: int, index: int, robot: RobotState,
                      world: MapInForce, unconfirmed_next: bool = False,
                      look_decides_first: bool = False) -> tuple[Walk, tuple | None]:
        """The walker's walk of `n_walk` steps of `sp`, looking at each foot before it lands
        (`Look`) and stopping before the first one `MapInForce.walkable_steps` refuses (or, with
        `unconfirmed_next`, before the foot after the last), and the look's samples of the foot
        it stopped before (None: it did not stop, or there is no look). With
        `look_decides_first`, a first foot the look gives no height for is refused: only the
        look can confirm it."""
        lim, loc = self.limits, self.config.locomotion
        bounce = self.walker.turn_about_foothold(sp)
        if bounce is not None:
            refused, seen = turn_about.bounce_refused(bounce, robot.footholds, world, lim, loc, self.look)
            if refused:
                return Walk(0, robot, None, None, None, True), seen
        ahead = sp.footsteps[1:n_walk + 2]  # the feet it may walk onto and the one after them
        looked = None if self.look is None else self.look.samples(ahead[:, :2])
        z_look = None if looked is None else world.looked_heights(ahead[:, :2], *looked)
        std = 0.0 if self.look is None else self.look.std_m
        if z_look is not None:
            z_look, std = stood_or_looked(z_look, std, robot.footholds, ahead[:, :2], lim.foothold_radius_m,
                                          world.belief)
            if look_decides_first and not np.isfinite(z_look[0]):
                z_look[0] = np.inf
        walk = self.walker.walk(path, sp, n_walk, index, robot,
                                lambda planned, measured: world.walkable_steps(planned, measured, lim.z_safe,
                                                                               z_look, std, lim.dz_safe))
        if walk.robot is not None and unconfirmed_next and walk.walked == n_walk:
            walk = walk._replace(stopped=True)
        seen = None
        if walk.stopped and looked is not None and walk.walked < len(ahead):
            seen = (looked[0][walk.walked], looked[1][walk.walked])
        return walk, seen

    def retrace(self, cornered: EpochPlan, robot: RobotState, world: MapInForce) -> EpochPlan | None:
        """The cornered epoch turned into a walk back over the robot's trail, or None (no retrace
        left, a walker that cannot walk backward, no pose to leave from, or a backward plan whose
        first step is infeasible or refused by the look). The pose walked back to is
        `recoveries.retrace_target`'s: one from which LDA-G-RRT* finds a route (EXACT, stopping at
        its first) with a reachable local waypoint, and LDA-L-RRT*, on 1 /
        `recoveries.RETRACE_CHECK_DIVISOR` of its iterations, an EXACT plan to it (a global path may
        turn round where the feet cannot). The robot turns about (the backend's way: the point
        mass where it stands, the MuJoCo biped with a bounce step whose foot `turn_about` tests),
        walks `recoveries.backward_path` (set off at the nominal apex velocity, its stance foot's
        name swapped, height changes up to `recoveries.walked_height_change`'s) and, back there,
        faces the way it faced then and sets off again at the nominal velocity."""
        cfg, lim, loc = self.config, self.limits, self.config.locomotion
        if self.retraces >= cfg.max_retraces or not self.walker.walks_backward or len(robot.trail) < 2:
            return None
        t0 = time.perf_counter()

        last = len(robot.trail) - 1
        route = dataclasses.replace(cfg.global_planner, search=dataclasses.replace(cfg.global_planner.search,
                                                                                  stop_on_goal=True))
        check = dataclasses.replace(cfg.local_planner, search=dataclasses.replace(
            cfg.local_planner.search, iterations=max(1, cfg.local_planner.search.iterations
                                                     // recoveries.RETRACE_CHECK_DIVISOR)))

        def leave_from(k: int) -> GlobalPlan | None:
            pose = robot.trail[k]
            if not recoveries.can_leave(world.grid, pose, cfg.global_planner.d_step, lim):
                return None
            gplan = plan_global(world.grid, pose, cornered.goal_seen, route, lim, rng=self.global_rng)
            waypoint = None if gplan.status is not PlannerStatus.EXACT else \
                gplan.reachable_local_waypoint(pose, lim.d_safe, lim.dtheta_safe)
            target = None if waypoint is None else world.plain_foot.nearest_clear(waypoint, lim.z_safe,
                                                                                  cfg.target_shift_max_m)
            if target is None:
                return None
            stance = robot.stance if (last - k) % 2 == 0 else recoveries.other_foot(robot.stance)
            lplan = plan_local(world.plain_foot, pose, target, check, lim, rng=self.local_rng,
                               uncertainty=world.belief, model_error=self.model_error, first_foot=stance)
            return gplan if lplan.status is PlannerStatus.EXACT and lplan.chosen_index is not None else None

        found = recoveries.retrace_target(robot.trail, leave_from)
        timings = {**cornered.timings, "global_plan_s": cornered.timings["global_plan_s"] + time.perf_counter() - t0}
        if found is None:
            return None
        k, _ = found
        path = recoveries.backward_path(robot.trail, k)
        t0 = time.perf_counter()
        walked_dz = recoveries.walked_height_change(robot.footholds, last - k)
        sp = plan_steps(path, measured_heights(world.belief, robot.footholds, lim.foothold_radius_m), loc,
                        limits=dataclasses.replace(lim, dz_safe=max(lim.dz_safe, walked_dz)),
                        initial_apex_velocity_m_s=loc.nominal_apex_velocity_m_s,
                        first_stance=recoveries.other_foot(robot.stance))
        timings["psp_s"] += time.perf_counter() - t0
        n_walk = len(path) - 1 if sp.first_infeasible is None else sp.first_infeasible
        if self.max_steps is not None:
            n_walk = min(n_walk, self.max_steps - robot.steps)
        if n_walk < 1:
            return None
        self.retraces += 1
        self.route = None
        self.idle = 0
        behind = RobotState(path[0], loc.nominal_apex_velocity_m_s, recoveries.other_foot(robot.stance), robot.steps,
                            footholds=robot.footholds)
        walk, seen = self._walk_looking(path, sp, n_walk, cornered.index, behind, world)
        if walk.walked == 0 and walk.failure is None:
            return None  # the look refused the first foot back
        if walk.execution is not None:
            timings["sim_s"] += walk.execution.wall_s
        if walk.robot is not None:
            back = walk.robot
            pose = recoveries.turned(back.pose)
            trail = np.vstack([robot.trail[:len(robot.trail) - 1 - walk.walked], pose])
            walk = walk._replace(robot=RobotState(pose, loc.nominal_apex_velocity_m_s,
                                                  recoveries.other_foot(back.stance), back.steps, trail,
                                                  back.footholds))
        return cornered._replace(target=robot.trail[k, :2], step_plan=sp, walk=walk, failure=walk.failure,
                                 timings=timings, category=walk.category, recovery="retrace", looked=seen)


def first_foot_unconfirmed(sp: StepPlan, limits: SafetyLimits, stance_measured: bool = False) -> bool:
    """Whether the plan's first step fails on its new foot's height alone: step 0 is
    FOOTHOLD_TOO_HIGH (no dynamic problem) on a finite height (not off the map), the stance foot
    passed its own test (`StepPlan.foothold_test_m`, z_0 <= z_safe) or was measured where the
    robot stands (`stance_measured`: `plan_steps` does not test such a foot), and the planned
    heights keep |z_1 - z_0| <= dz_safe. Such a foot is one the map cannot confirm, not one it
    knows to be too high: the look at it may."""
    if not len(sp.status) or sp.status[0] is not StepStatus.FOOTHOLD_TOO_HIGH or sp.foothold_test_m is None:
        return False
    feet = sp.footsteps[:2]
    if not (np.isfinite(feet).all() and np.isfinite(sp.foothold_test_m[:2]).all()):
        return False  # a foot off the map, or of no known height, is not for a look to decide
    stance_ok = stance_measured or bool(sp.foothold_test_m[0] <= limits.z_safe)
    return stance_ok and abs(feet[1, 2] - feet[0, 2]) <= limits.dz_safe


class Learner(Protocol):
    """What the episode adds to the loop: the step budget to the next retrain, the record of
    each walk (sensing, path error) and the map after it."""

    def budget(self) -> int | None:
        """Steps the next epoch may walk before a retrain is due; None: unlimited."""
        ...

    def begin(self, epoch: int) -> dict[str, Any]:
        """The epoch's record fields known before it plans (the map it plans on)."""
        ...

    def observe(self, epoch: EpochPlan, row: dict[str, Any]) -> None:
        """Hear the epoch's walk (sense around it, score its footholds) and add to its record."""
        ...

    def finish(self, row: dict[str, Any], ending: bool) -> MapInForce | None:
        """Close the epoch's record; a new map when a retrain is due and the run goes on."""
        ...


class NavigationResult(NamedTuple):
    """The loop's outcome."""

    robot: RobotState
    epochs: list[EpochPlan]
    reached_goal: bool
    reason: str
    world: MapInForce
    """The map in force at the end."""
    category: str
    """The run's outcome, a key of `records.OUTCOMES`."""


def navigate(navigator: Navigator, robot: RobotState, world: MapInForce, *, learner: Learner | None = None,
             on_epoch: Callable[[EpochPlan, dict[str, Any]], None] | None = None) -> NavigationResult:
    """Run epochs until `verdict` ends the run or `max_epochs` is spent (see the module docstring).

    `on_epoch(epoch, row)` hears each epoch with its record (the learner's fields and the
    loop's: statuses, timings, steps walked)."""
    cfg = navigator.config
    epochs: list[EpochPlan] = []
    reached, reason, category = False, "", None
    for index in range(cfg.max_epochs):
        row: dict[str, Any] = {"epoch": index, "steps": robot.steps}
        if learner is not None:
            row.update(learner.begin(index))
        ep = navigator.epoch(index, robot, world, None if learner is None else learner.budget())
        epochs.append(ep)
        walk = ep.walk
        if walk is not None:
            robot = walk.robot if walk.robot is not None else dataclasses.replace(
                robot, steps=robot.steps + walk.walked)
        row.update(epoch_fields(ep))
        if learner is not None:
            learner.observe(ep, row)
        reached, reason, category = verdict(ep, robot, cfg.goal_radius_m, navigator.max_steps)
        if learner is not None:
            replaced = learner.finish(row, bool(reason))
            world = replaced if replaced is not None else world
        if on_epoch is not None:
            on_epoch(ep, row)
        if reason:
            break
    else:
        reason, category = f"epoch budget of {cfg.max_epochs} planning epochs ran out", "budget_spent"
    return NavigationResult(robot, epochs, reached, reason, world, category)
