"""`bipednav plan`: global waypoints, local footstep plans and their phase-space plans, once.

Stages, each with its own status in the record:
1. the map the planners see: the true terrain, or a GP fitted to prior samples (`--map`);
2. LDA-G-RRT* from the start (x, y, theta) to the goal, and its local waypoints;
3. LDA-L-RRT* (m candidates, the argmax of -alpha error + beta info) to the first local
   waypoint the robot can reach without looping round (`GlobalPlan.reachable_local_waypoint`),
   or on to the goal (`all_targets`), each local plan starting where the last ended;
   with `all_targets` the global plan is made again from where each local plan ends (as the
   paper's Algorithm 1 does after every local plan), so its safety barriers start from the
   robot's heading, and an APPROXIMATE local plan (it made progress but could not turn in time)
   is walked and planned on from, as the robot would. The local planner sees a `FootprintMap`
   (the highest height within the nominal lateral foot offset) so the feet beside its apex
   waypoints stay on traversable ground; a local target without room for the feet moves to the
   nearest point that has it (at most `target_shift_max_m`);
4. the phase-space plan (PIPM) of the apex waypoints: footsteps, apex states, step timings.
A plan succeeds when the global stages are EXACT, the local stages EXACT (or APPROXIMATE on the
way, with `all_targets`), the goal is reached (with `all_targets`) and every step is feasible.

`run_plan` only plans. `execute_plan` then walks the phase-space plan on the TRUE terrain with a
simulator backend (`sim.SIMULATORS`), and `plan_record` / `write_plan` add what it walked:
- a feasible plan is walked to its end; an infeasible one up to (not including) its first
  infeasible step, since the plan itself says that step has no foot switch and the robot would
  fall on it by construction; a plan without a phase-space plan (an earlier stage failed) walks
  nothing;
- the walk itself stops at the first fall or untraversable foothold (`sim.protocol`).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

from ..config import to_dict
from ..gp.config import GPConfig
from ..gp.regressor import TerrainGP
from ..locomotion import LocomotionConfig, SafetyLimits, StepPlan, default_limits, plan_steps
from ..outputs import staged_dir, write_json_atomic
from ..planning import (
    GlobalPlan,
    GlobalPlannerConfig,
    LocalPlan,
    LocalPlannerConfig,
    PlannerStatus,
    ZeroModelError,
    plan_global,
    plan_local,
)
from ..seeding import rng
from ..sim import Execution, make_simulator
from ..terrain import Terrain
from .mapping import SamplingConfig, prior_samples
from .maps import FootprintMap, GridMap
from .provenance import provenance

MAP_KINDS = ("true", "rbf", "nn", "ak")


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Configuration of one plan. `limits` holds the step-safety limits in force; they override
    the d_safe, dtheta_safe and z_safe fields of both planner sections."""

    limits: SafetyLimits = dataclasses.field(default_factory=default_limits)
    locomotion: LocomotionConfig = LocomotionConfig()
    global_planner: GlobalPlannerConfig = GlobalPlannerConfig()
    local_planner: LocalPlannerConfig = LocalPlannerConfig()
    sampling: SamplingConfig = SamplingConfig()
    gp: GPConfig = GPConfig()
    max_epochs: int = 200
    target_shift_max_m: float = 0.5

    def planners(self) -> tuple[GlobalPlannerConfig, LocalPlannerConfig]:
        """The planner configs with the limits in force."""
        return planners_under(self.limits, self.global_planner, self.local_planner)


def planners_under(limits: SafetyLimits, global_planner: GlobalPlannerConfig,
                   local_planner: LocalPlannerConfig) -> tuple[GlobalPlannerConfig, LocalPlannerConfig]:
    """Both planner configs with the step-safety limits in force: dtheta_safe and z_safe for
    LDA-G-RRT*, d_safe, dtheta_safe and z_safe for LDA-L-RRT*."""
    g = dataclasses.replace(global_planner, dtheta_safe=limits.dtheta_safe, z_safe=limits.z_safe)
    loc = dataclasses.replace(local_planner, d_safe=limits.d_safe, dtheta_safe=limits.dtheta_safe,
                              z_safe=limits.z_safe)
    return g, loc


class PlanResult(NamedTuple):
    """Everything a plan produced."""

    terrain: Terrain
    config: PlanConfig
    seed: int
    map_kind: str
    grid_map: GridMap
    start: np.ndarray
    goal: np.ndarray
    global_plan: GlobalPlan
    local_plans: list[LocalPlan]
    local_targets: np.ndarray
    """The local targets planned to, in order (one per local plan)."""
    replans: list[str]
    """Statuses of the global re-plans after each local plan (with `all_targets`)."""
    step_plan: StepPlan | None
    timings: dict[str, float]
    ok: bool
    message: str
    samples_xy: np.ndarray | None


def build_map(terrain: Terrain, map_kind: str, config: PlanConfig, seed: int) -> tuple[GridMap, np.ndarray | None]:
    """The planners' map: the terrain itself ('true'), or the GP of that kernel fitted to prior
    samples and predicted at the grid nodes."""
    if map_kind == "true":
        return GridMap.true_map(terrain, config.sampling.noise_std_m), None
    X, y = prior_samples(terrain, config.sampling.samples, config.sampling.noise_std_m, seed)
    gp = TerrainGP(dataclasses.replace(config.gp, kernel=map_kind), terrain.extent_m, seed)
    gp.fit(X, y)
    pred = gp.predict(terrain.grid_points())
    return GridMap.from_prediction(terrain, pred.mean, pred.var), X


def _stitch(paths: list[np.ndarray]) -> np.ndarray:
    """Concatenate consecutive local paths, dropping each joint's duplicate waypoint."""
    pieces = [paths[0]] + [p[1:] for p in paths[1:]]
    return np.concatenate(pieces, axis=0)


def run_plan(terrain: Terrain, config: PlanConfig, seed: int, *, start: tuple[float, float, float] | None = None,
             goal: tuple[float, float] | None = None, map_kind: str = "true", all_targets: bool = False) -> PlanResult:
    """Plan once from `start` to `goal` (defaults: the terrain's); see the module docstring."""
    start_a = np.asarray(start if start is not None else terrain.default_start, np.float64)
    goal_a = np.asarray(goal if goal is not None else terrain.default_goal, np.float64)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    grid_map, samples = build_map(terrain, map_kind, config, seed)
    timings["map_s"] = time.perf_counter() - t0
    g_cfg, l_cfg = config.planners()

    t0 = time.perf_counter()
    global_rng = rng(seed, "global_rrt")
    gplan = plan_global(grid_map, start_a, goal_a, g_cfg, rng=global_rng)
    timings["global_plan_s"] = time.perf_counter() - t0
    local_plans: list[LocalPlan] = []
    targets_done: list[np.ndarray] = []
    replans: list[str] = []
    step_plan = None
    timings["local_plan_s"] = 0.0
    timings["psp_s"] = 0.0

    def finish(ok: bool, message: str) -> PlanResult:
        targets = np.array(targets_done).reshape(-1, 2)
        return PlanResult(terrain, config, seed, map_kind, grid_map, start_a, goal_a, gplan, local_plans,
                          targets, replans, step_plan, timings, ok, message, samples)

    if gplan.status is not PlannerStatus.EXACT:
        return finish(False, global_failure_message(gplan.result, start_a, goal_a))
    local_rng = rng(seed, "local_rrt")
    foot_map = FootprintMap(grid_map, config.locomotion.lateral_foot_offset_m)
    current = start_a.copy()
    plan_now = gplan
    for epoch in range(config.max_epochs if all_targets else 1):
        waypoint = plan_now.reachable_local_waypoint(current, l_cfg.d_safe, l_cfg.dtheta_safe)
        if waypoint is None:
            break
        target = foot_map.nearest_clear(waypoint, l_cfg.z_safe, config.target_shift_max_m)
        if target is None:
            targets_done.append(waypoint)
            return finish(False, f"local target ({waypoint[0]:.2f}, {waypoint[1]:.2f}) has no room for the feet")
        t0 = time.perf_counter()
        lplan = plan_local(foot_map, current, target, l_cfg, rng=local_rng, uncertainty=grid_map,
                           model_error=ZeroModelError())
        timings["local_plan_s"] += time.perf_counter() - t0
        local_plans.append(lplan)
        targets_done.append(target)
        progressed = all_targets and lplan.status is PlannerStatus.APPROXIMATE
        if lplan.chosen_index is None or not (lplan.status is PlannerStatus.EXACT or progressed):
            return finish(False, f"local plan {epoch + 1} to ({target[0]:.2f}, {target[1]:.2f}) ended {lplan.status.name}")
        current = lplan.path[-1].copy()
        if np.hypot(*(current[:2] - goal_a)) <= l_cfg.goal_radius_m:
            break
        if all_targets:
            t0 = time.perf_counter()
            plan_now = plan_global(grid_map, current, goal_a, g_cfg, rng=global_rng)
            timings["global_plan_s"] += time.perf_counter() - t0
            replans.append(plan_now.status.name)
            if plan_now.status is not PlannerStatus.EXACT:
                return finish(False, "re-" + global_failure_message(plan_now.result, current, goal_a))
    else:
        if all_targets:
            return finish(False, f"the goal was not reached within {config.max_epochs} local plans")
    waypoints = _stitch([lp.path for lp in local_plans])
    t0 = time.perf_counter()
    step_plan = plan_steps(waypoints, lambda xs, ys: grid_map.height(np.stack([xs, ys], axis=-1)),
                           config.locomotion, limits=config.limits)
    timings["psp_s"] = time.perf_counter() - t0
    if not step_plan.feasible:
        k = step_plan.first_infeasible
        return finish(False, f"phase-space plan: step {k} is infeasible ({step_plan.reason[k]})")
    n = len(step_plan.foot)
    return finish(True, f"planned {len(local_plans)} local target(s), {n} footsteps")


def global_failure_message(result, start: np.ndarray, goal: np.ndarray) -> str:
    """A one-line reason for a global plan that is not EXACT, naming the start or goal at fault."""
    status = result.status
    if status is PlannerStatus.INFEASIBLE and result.terminated_by == "stall":
        return (f"global plan INFEASIBLE: the tree stopped growing from ({start[0]:.2f}, {start[1]:.2f}); "
                "no traversable first step lies inside the safety barriers' heading cone")
    where = {
        PlannerStatus.INVALID_START: f"the start ({start[0]:.2f}, {start[1]:.2f}) is off the map or on untraversable ground",
        PlannerStatus.INVALID_GOAL: f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) is off the map or on untraversable ground",
        PlannerStatus.INFEASIBLE: "the goal cannot be reached from the start over traversable ground",
        PlannerStatus.TIMEOUT: "the global planner ran out of budget before it left the start",
        PlannerStatus.APPROXIMATE: "the global planner ran out of budget before it reached the goal",
    }
    return f"global plan {status.name}: {where.get(status, status.name)}"


VIDEO_BACKEND = "mujoco"
"""The backend that can record a video of its walk."""

MODEL_ERROR_BACKENDS = ("pipm",)
"""Backends whose walk the model-error GP perturbs (mujoco's deviations come from its physics)."""


class PlanExecution(NamedTuple):
    """A plan walked by a simulator backend (`execute_plan`)."""

    execution: Execution
    """The backend's outcome: one `StepOutcome` per step walked, `planned_steps` the plan's."""
    backend: str
    """The backend's name in `sim.SIMULATORS`."""
    model_error: str | None
    """The model-error GP that perturbed the walk ('default', 'zero' or a path); None for a
    backend that does not use one."""
    seed: int
    """The seed the backend walked with."""
    steps_attempted: int
    """Steps asked of the backend: all of a feasible plan, those before the first infeasible
    step of an infeasible one, none without a phase-space plan."""
    stop_reason: str
    """Why fewer steps than planned were asked for ('' when all were)."""
    video: Path | None
    """The video published, or None."""

    @property
    def completed(self) -> bool:
        """Every planned step asked for and walked with no fall and no untraversable foothold."""
        return not self.stop_reason and self.execution.completed

    @property
    def failed(self) -> bool:
        """The robot fell or stepped on untraversable ground (or off the map)."""
        return self.execution.fell or self.execution.untraversable

    @property
    def reason(self) -> str:
        """Why the walk ended early: the backend's reason, else why it was cut short; '' when it
        completed."""
        return self.execution.reason or self.stop_reason


def check_execution(backend: str, model_error: str | None = None, video: Path | None = None) -> None:
    """Raise `BipednavError` now, before any planning, for arguments `execute_plan` would
    refuse: an unknown backend, a model-error GP for a backend that does not use one or that
    cannot be loaded, a video from a backend that cannot record one or in an unknown format."""
    from ..errors import ConfigError
    from ..sim import SIMULATORS

    SIMULATORS.get(backend)
    if model_error is not None:
        if backend not in MODEL_ERROR_BACKENDS:
            raise ConfigError(f"the {backend} backend uses no model-error GP (only {', '.join(MODEL_ERROR_BACKENDS)})")
        from .episode import load_model_error

        load_model_error(model_error)
    if video is not None:
        if backend != VIDEO_BACKEND:
            raise ConfigError(f"only the {VIDEO_BACKEND} backend records a video, not {backend}")
        from ..sim.mujoco.video import check_video_path

        check_video_path(Path(video))


def steps_to_walk(step_plan: StepPlan | None) -> tuple[int, str]:
    """(number of steps to walk, why fewer than planned): every step of a feasible plan; an
    infeasible plan up to its first infeasible step, which has no foot switch to walk; none
    without a plan."""
    if step_plan is None:
        return 0, "no phase-space plan to walk"
    k = step_plan.first_infeasible
    if k is None:
        return len(step_plan.foot) - 1, ""
    return k, f"stopped before step {k}, which the plan found infeasible"


def execute_plan(result: PlanResult, backend: str, *, seed: int, model_error: str | None = None,
                 video: Path | None = None) -> PlanExecution:
    """Walk `result.step_plan` on the true terrain `result.terrain` with the backend `backend`
    (`sim.SIMULATORS`) under `result.config.limits`, deterministically from `seed`: as many steps
    as `steps_to_walk` allows, stopping at the first fall or untraversable foothold.

    `model_error` ('default', 'zero' or a model path; default 'default') is the model-error GP
    that perturbs a backend in `MODEL_ERROR_BACKENDS`. `video` (mujoco only, .gif or .mp4) records
    the walk from the camera that follows the robot and is published when the walk ends; a
    walk of no steps writes none."""
    from ..errors import ConfigError
    from .episode import load_model_error

    check_execution(backend, None, video)
    uses_model_error = backend in MODEL_ERROR_BACKENDS
    if model_error is not None and not uses_model_error:
        raise ConfigError(f"the {backend} backend uses no model-error GP (only {', '.join(MODEL_ERROR_BACKENDS)})")
    spec = (model_error or "default") if uses_model_error else None
    predictor = load_model_error(spec) if uses_model_error else None
    options = {} if video is None else {"video": Path(video)}
    simulator = make_simulator(backend, predictor, **options)
    sp = result.step_plan
    m, stop_reason = steps_to_walk(sp)
    if sp is None:
        execution = Execution(backend, (), 0, 0.0, 0.0)
    else:
        execution = simulator.execute(sp, result.terrain, seed=seed, limits=result.config.limits, max_steps=m)
    published = simulator.close_video() if video is not None else None
    return PlanExecution(execution, backend, spec, int(seed), m, stop_reason, published)


def execution_summary(pe: PlanExecution) -> dict[str, Any]:
    """The `execution` block of plan.json: outcome, deviation statistics (m) and timings (s).

    `real_time_factor` is simulated over wall-clock time (above 1: faster than real time);
    deviation statistics are over the steps with a finite achieved apex (None without one)."""
    ex = pe.execution
    dy = ex.lateral_deviations_m()
    dy = dy[np.isfinite(dy)]
    world = np.array([s.deviation_world_m for s in ex.steps], dtype=np.float64).reshape(-1, 2)
    norm = np.hypot(world[:, 0], world[:, 1])
    norm = norm[np.isfinite(norm)]
    return {
        "backend": pe.backend, "model_error": pe.model_error, "seed": pe.seed,
        "completed": pe.completed, "fell": ex.fell, "untraversable": ex.untraversable, "reason": pe.reason,
        "steps_planned": ex.planned_steps, "steps_attempted": pe.steps_attempted, "steps_walked": len(ex.steps),
        "mean_abs_lateral_deviation_m": float(np.mean(np.abs(dy))) if dy.size else None,
        "max_abs_lateral_deviation_m": float(np.max(np.abs(dy))) if dy.size else None,
        "max_deviation_m": float(np.max(norm)) if norm.size else None,
        "wall_s": float(ex.wall_s), "sim_time_s": float(ex.sim_time_s),
        "real_time_factor": float(ex.sim_time_s / ex.wall_s) if ex.wall_s > 0 and ex.sim_time_s > 0 else None,
        "video": None if pe.video is None else str(pe.video),
    }


def _result_record(result) -> dict[str, Any]:
    return {"status": result.status.name, "iterations": int(result.iterations),
            "collision_checks": int(result.collision_checks),
            "time_to_first_solution_s": result.time_to_first_solution_s,
            "best_cost": None if result.best_cost is None or not np.isfinite(result.best_cost) else float(result.best_cost),
            "wall_s": float(result.wall_s)}


def plan_record(res: PlanResult, execution: PlanExecution | None = None) -> dict[str, Any]:
    """The JSON record of a plan (plan.json); with `execution`, also `executed` (one
    `StepOutcome.record()` per step walked) and the `execution` summary (`execution_summary`),
    both None without one."""
    t = res.terrain
    g = res.global_plan
    local = []
    for target, lp in zip(res.local_targets, res.local_plans):
        local.append({
            "target": target.tolist(), "status": lp.status.name, "chosen": lp.chosen_index,
            "waypoints": lp.path.tolist(),
            "candidates": [{**_result_record(c.result), "error": c.error, "info": c.info, "score": c.score,
                            "eligible": bool(e), "waypoints": c.smoothed.path.tolist()}
                           for c, e in zip(lp.candidates, lp.eligible)],
            "wall_s": lp.wall_s,
        })
    sp = res.step_plan
    footsteps = []
    steps = []
    if sp is not None:
        for k in range(len(sp.foot)):
            x, y, z = (float(v) for v in sp.footsteps[k])
            footsteps.append({"x": x, "y": y, "z": z, "heading": float(sp.heading[k]), "foot": sp.foot[k]})
        steps = sp.records()
    status = {
        "global": g.status.name,
        "replans": res.replans,
        "local": [lp.status.name for lp in res.local_plans],
        "psp": None if sp is None else ("FEASIBLE" if sp.feasible else "INFEASIBLE"),
    }
    return {
        "ok": res.ok, "message": res.message, "status": status,
        "terrain": {"name": t.name, "source": t.source, "grid": list(t.shape), "extent_m": list(t.extent_m)},
        "map": res.map_kind, "seed": res.seed,
        "start": res.start.tolist(), "goal": res.goal.tolist(),
        "global": {**_result_record(g.result), "waypoints": g.path.tolist(),
                   "local_waypoints": g.local_waypoints.tolist() if g.path.size else [],
                   "replans": res.replans},
        "local": local,
        "footsteps": footsteps,
        "steps": steps,
        "executed": None if execution is None else execution.execution.records(),
        "execution": None if execution is None else execution_summary(execution),
        "timings": res.timings,
        "config": to_dict(res.config),
        **provenance(),
    }


def write_plan(res: PlanResult, out_dir: Path, execution: PlanExecution | None = None) -> list[Path]:
    """Write plan.json and plan.png (with the walk, given `execution`) into `out_dir`, all or
    nothing."""
    from ..report.plan_figure import plan_figure

    with staged_dir(out_dir) as stage:
        write_json_atomic(stage / "plan.json", plan_record(res, execution))
        plan_figure(res, stage / "plan.png", execution=None if execution is None else execution.execution)
    return [Path(out_dir) / "plan.json", Path(out_dir) / "plan.png"]
