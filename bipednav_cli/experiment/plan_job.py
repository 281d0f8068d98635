"""`bipednav plan`: the navigation loop without sensing or retraining, and the walk of its plan.

`run_plan` runs the loop of `navigation` on one map — the true terrain, or a GP fitted to the
prior samples (`--map`) — with the plan itself as the walker (`walkers.PlanWalker`): each local
plan starts where the last one ended, as the robot would if it walked as planned. Without
`all_targets` it plans one epoch (the global plan, the first reachable local target, its local
plan); with it, epochs run until the goal is reached or a stage fails, and the global plan is
made again from where each local plan ends, so its safety barriers start from the robot's
heading. The phase-space plan (PIPM) of the waypoints walked is made at the end, from the start.
A plan succeeds when the loop reached the goal (`all_targets`) or its one local plan is EXACT,
and every step of the phase-space plan is feasible.

`execute_plan` then walks the phase-space plan on the TRUE terrain with a simulator backend
(`sim.SIMULATORS`), and `plan_record` / `write_plan` add what it walked:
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
from typing import Any, NamedTuple

import numpy as np

from ..config import to_dict
from ..gp.regressor import TerrainGP
from ..locomotion import StepPlan, plan_steps
from ..locomotion.features import ZeroModelError
from ..outputs import staged_dir, write_json_atomic
from ..planning import GlobalPlan, LocalPlan, PlannerStatus
from ..provenance import provenance
from ..seeding import rng
from ..sim import Execution, check_backend_options, make_simulator
from ..terrain import Terrain
from .mapping import prior_samples
from .navigation import NavigationConfig, Navigator, RobotState, navigate
from .world import MapInForce
from .walkers import PlanWalker

MAP_KINDS = ("true",)
"""Maps that are not a GP kernel; a kernel's name (`gp.kernels.KERNELS`) gives its GP map."""

PlanConfig = NavigationConfig
"""A plan is configured by the navigation loop's config alone."""


class PlanResult(NamedTuple):
    """Everything a plan produced."""

    terrain: Terrain
    config: PlanConfig
    seed: int
    map_kind: str
    grid_map: Any
    """The planners' map (`maps.GridMap`)."""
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


def map_kinds() -> list[str]:
    """The names `--map` accepts: 'true' and the kernel registry's."""
    from ..gp.kernels import KERNELS

    return [*MAP_KINDS, *KERNELS.names()]


def build_map(terrain: Terrain, map_kind: str, config: PlanConfig, seed: int) -> tuple[MapInForce, np.ndarray | None]:
    """The planners' map: the terrain itself ('true'), or the GP of that kernel fitted to prior
    samples and predicted at the grid nodes."""
    offset = config.locomotion.lateral_foot_offset_m
    if map_kind == "true":
        return MapInForce.true_map(terrain, config.sampling.noise_std_m, offset, config.traversability), None
    from ..gp.kernels import KERNELS

    KERNELS.get(map_kind)
    X, y = prior_samples(terrain, config.sampling, seed)
    gp = TerrainGP(dataclasses.replace(config.gp, kernel=map_kind), terrain.extent_m, seed)
    gp.fit(X, y)
    pred = gp.predict(terrain.grid_points())
    return MapInForce.from_prediction(terrain, pred.mean, pred.var, offset, config.traversability), X


def _stitch(paths: list[np.ndarray]) -> np.ndarray:
    """Concatenate consecutive paths, dropping each joint's duplicate waypoint."""
    pieces = [paths[0]] + [p[1:] for p in paths[1:]]
    return np.concatenate(pieces, axis=0)


def run_plan(terrain: Terrain, config: PlanConfig, seed: int, *, start: tuple[float, float, float] | None = None,
             goal: tuple[float, float] | None = None, map_kind: str = "true", all_targets: bool = False) -> PlanResult:
    """Plan from `start` to `goal` (defaults: the terrain's); see the module docstring."""
    start_a = np.asarray(start if start is not None else terrain.default_start, np.float64)
    goal_a = np.asarray(goal if goal is not None else terrain.default_goal, np.float64)
    t0 = time.perf_counter()
    world, samples = build_map(terrain, map_kind, config, seed)
    timings = {"map_s": time.perf_counter() - t0}
    loop_cfg = config if all_targets else dataclasses.replace(config, max_epochs=1)
    navigator = Navigator(loop_cfg, goal_a, PlanWalker(), global_rng=rng(seed, "global_rrt"),
                          local_rng=rng(seed, "local_rrt"), model_error=ZeroModelError())
    nav = navigate(navigator, RobotState.at_start(start_a, config.locomotion), world)
    for key in ("global_plan_s", "local_plan_s"):
        timings[key] = float(sum(ep.timings[key] for ep in nav.epochs))
    timings["psp_s"] = 0.0
    planned = [ep for ep in nav.epochs if ep.local_plan is not None]
    walked = [ep.local_plan.path[:ep.walk.walked + 1] for ep in planned if ep.walk is not None and ep.walk.walked]
    step_plan = None

    def finish(ok: bool, message: str) -> PlanResult:
        targets = np.array([ep.target for ep in planned]).reshape(-1, 2)
        return PlanResult(terrain, config, seed, map_kind, world.belief, start_a, goal_a, nav.epochs[0].global_plan,
                          [ep.local_plan for ep in planned], targets,
                          [ep.global_plan.status.name for ep in nav.epochs[1:]], step_plan, timings, ok, message,
                          samples)

    first = nav.epochs[0]
    if all_targets and not nav.reached_goal:
        return finish(False, nav.reason)
    if not all_targets and (first.failure is not None or first.local_plan.status is not PlannerStatus.EXACT):
        failure = first.failure or (f"local plan to ({first.target[0]:.2f}, {first.target[1]:.2f}) ended "
                                    f"{first.local_plan.status.name}")
        return finish(False, failure)
    if not walked:
        return finish(True, "the robot stands at the goal")
    t0 = time.perf_counter()
    step_plan = plan_steps(_stitch(walked), world.mean_height, config.locomotion, limits=config.safety_limits(),
                           safety_heights=world.foot_height)
    timings["psp_s"] = time.perf_counter() - t0
    if not step_plan.feasible:
        k = step_plan.first_infeasible
        return finish(False, f"phase-space plan: step {k} is infeasible ({step_plan.reason[k]})")
    return finish(True, f"planned {len(planned)} local target(s), {len(step_plan.foot)} footsteps")


class PlanExecution(NamedTuple):
    """A plan walked by a simulator backend (`execute_plan`)."""

    execution: Execution
    """The backend's outcome: one `StepOutcome` per step walked, `planned_steps` the plan's."""
    backend: str
    """The backend's name in `sim.SIMULATORS`."""
    model_error: str | None
    """The model-error GP that perturbed the walk ('default', 'pipm', 'zero' or a path); None for a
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
    from ..model_error import load_predictor

    check_backend_options(backend, video=video, model_error=model_error)
    if model_error is not None:
        load_predictor(model_error)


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
    (`sim.SIMULATORS`) under the plan's limits, deterministically from `seed`: as many steps as
    `steps_to_walk` allows, stopping at the first fall or untraversable foothold.

    `model_error` ('default', 'pipm', 'zero' or a model path; default 'default') is the model-error GP
    that perturbs a backend that uses one. `video` (a backend that records one, .gif or .mp4)
    records the walk from the camera that follows the robot and is published when the walk
    ends; a walk of no steps writes none."""
    from ..model_error import load_predictor
    from ..sim import SIMULATORS

    check_backend_options(backend, video=video, model_error=model_error)
    spec = (model_error or "default") if SIMULATORS.get(backend).uses_model_error else None
    predictor = None if spec is None else load_predictor(spec)
    options = {} if video is None else {"video": Path(video)}
    simulator = make_simulator(backend, predictor, **options)
    sp = result.step_plan
    m, stop_reason = steps_to_walk(sp)
    if sp is None:
        execution = Execution(backend, (), 0, 0.0, 0.0)
    else:
        execution = simulator.execute(sp, result.terrain, seed=seed, limits=result.config.safety_limits(),
                                      max_steps=m)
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
        "config": to_dict(res.config.resolved()),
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
