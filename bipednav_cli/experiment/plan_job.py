"""`bipednav plan`: global waypoints, local footstep plans and their phase-space plans, once.

Stages, each with its own status in the record:
1. the map the planners see: the true terrain, or a GP fitted to prior samples (`--map`);
2. LDA-G-RRT* from the start (x, y, theta) to the goal, and its local waypoints;
3. LDA-L-RRT* (m candidates, the argmax of -alpha error + beta info) to the first local
   waypoint, or on to the goal (`all_targets`), each local plan starting where the last ended;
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
        lim = self.limits
        g = dataclasses.replace(self.global_planner, dtheta_safe=lim.dtheta_safe, z_safe=lim.z_safe)
        loc = dataclasses.replace(self.local_planner, d_safe=lim.d_safe, dtheta_safe=lim.dtheta_safe,
                                  z_safe=lim.z_safe)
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
        return finish(False, _global_message(gplan.result, start_a, goal_a))
    local_rng = rng(seed, "local_rrt")
    foot_map = FootprintMap(grid_map, config.locomotion.lateral_foot_offset_m)
    current = start_a.copy()
    plan_now = gplan
    for epoch in range(config.max_epochs if all_targets else 1):
        waypoint = plan_now.next_local_waypoint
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
                return finish(False, "re-" + _global_message(plan_now.result, current, goal_a))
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


def _global_message(result, start: np.ndarray, goal: np.ndarray) -> str:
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


def _result_record(result) -> dict[str, Any]:
    return {"status": result.status.name, "iterations": int(result.iterations),
            "collision_checks": int(result.collision_checks),
            "time_to_first_solution_s": result.time_to_first_solution_s,
            "best_cost": None if result.best_cost is None or not np.isfinite(result.best_cost) else float(result.best_cost),
            "wall_s": float(result.wall_s)}


def plan_record(res: PlanResult) -> dict[str, Any]:
    """The JSON record of a plan (plan.json)."""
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
        "timings": res.timings,
        "config": to_dict(res.config),
        **provenance(),
    }


def write_plan(res: PlanResult, out_dir: Path) -> list[Path]:
    """Write plan.json and plan.png into `out_dir`, all or nothing."""
    from ..report.plan_figure import plan_figure

    with staged_dir(out_dir) as stage:
        write_json_atomic(stage / "plan.json", plan_record(res))
        plan_figure(res, stage / "plan.png")
    return [Path(out_dir) / "plan.json", Path(out_dir) / "plan.png"]
