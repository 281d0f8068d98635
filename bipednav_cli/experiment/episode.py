"""`bipednav simulate`: the paper's Algorithm 1, from start to goal on an unknown terrain.

One episode:
1. the terrain GP is fitted to the prior (`sampling.samples` random grid nodes) and predicted at
   the grid nodes: the map the planners see (`GridMap`; the local planner sees its
   `FootprintMap`, so the feet beside the apex waypoints stay on traversable ground);
2. each planning epoch: LDA-G-RRT* from the robot to the goal; its next local waypoint is the
   target of LDA-L-RRT* (m candidates, j* = argmax -alpha error + beta info, the error from the
   model-error GP); the phase-space plan of the chosen trajectory; the backend walks it on the
   true terrain, at most up to the next retrain (`retrain_every` steps; 0: the whole local plan,
   retraining at each local waypoint as the paper does);
3. after every step the range sensor takes its samples around the robot; at each retrain the GP
   conditions on the new samples, refits its hyperparameters (warm-started) and predicts the
   grid again;
until the robot is within `goal_radius_m` of the goal (success; a goal without room for the feet
on the current map is replaced by the nearest point that has it, at most `target_shift_max_m`
away), steps on
untraversable ground or falls (failure, recorded), a planner fails (recorded), or the step
budget runs out.

Metrics (`episode_metrics`), per run:
- path error: at every foothold the robot stepped on, the GP prediction in force when it
  stepped (before that step's samples could reach the map) against the true height,
  path_error_m2 = mean_k (mu_k - z_k)^2 (the paper's "error (path)", most likely squared) and
  path_error_mean_abs_m = mean_k |mu_k - z_k|; path_std_m = mean_k sigma_k;
- env error: over the n grid cells, on the final map, env_error_sum_m = sum_i |mu_i - z_i| (the
  paper's "error (env)"), env_error_mean_m = env_error_sum_m / n, env_std_m = mean_i sigma_i
  (the paper's "std (env)"); the per-epoch records carry the same for the map of each epoch.
  Predictions are never replaced by observations before they are measured;
- steps, total wall time and its split, the retrain cadence, the mean |Delta y| per step.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np

from ..config import to_dict
from ..errors import ConfigError
from ..gp.config import GPConfig
from ..gp.regressor import TerrainGP
from ..locomotion import LocomotionConfig, SafetyLimits, default_limits, plan_steps
from ..outputs import atomic_file, staged_dir, write_json_atomic
from ..planning import (
    GlobalPlannerConfig,
    LocalPlannerConfig,
    PlannerStatus,
    ZeroModelError,
    plan_global,
    plan_local,
)
from ..seeding import rng, seed_sequence
from ..sensing import RangeSensor, SensorConfig
from ..sim import Execution, make_simulator, plan_waypoints
from ..terrain import Terrain
from .mapping import SamplingConfig, prior_samples
from .maps import FootprintMap, GridMap
from .plan_job import global_failure_message, planners_under
from .provenance import provenance


_SAFETY_NET_S = 120.0
"""The planners' wall-clock budgets in an episode: a safety net only, so that their iteration
budgets bind and a run is the same on a loaded machine as on an idle one."""

_GLOBAL_RETRY_FACTOR = 4
"""A global plan that did not reach the goal is made again with this many times the iterations."""

_LEAVE_RAYS = 5
"""Headings tried by `can_leave` across the safety barriers' cone."""

_LEAVE_STEP_M = 0.05
"""Sampling step along `can_leave`'s rays."""

_AT_GOAL = "at the goal"
"""The epoch's answer when the robot already stands at the goal's local target."""

_INITIAL_ITERATIONS = 150
_LR_HYPER = 0.03
"""The first fit in an episode: 150 Adam steps at a learning rate of 0.03 reach the maps of the
research code's 450 at 0.01 (`bipednav map` on hills: rmse 0.0302 / 0.0304 m for RBF, 0.0824 /
0.0822 for NN, 0.0302 / 0.0304 for AK; on N37W112 AK 0.0272 / 0.0277) in a third of the time."""

_CONE_WIDENING = (2.0, 4.0)
"""Factors by which a stalled global plan widens its safety barriers, in turn (`_plan_global`)."""

_MAX_CONE_RAD = 0.5
"""The widest half-angle a widened barrier may reach."""

_FIT_POINTS = 600
"""Hyperparameters are refitted on at most this many observations (`GPConfig.max_fit_points`)."""

_BUCKETS_PER_OCTAVE = 2
"""Training-set size buckets per doubling in an episode (`GPConfig.buckets_per_octave`): the data
grow through every size from 500 to a few thousand, and each bucket compiles the posterior and
the prediction again (about a second each), while padding by up to 41 % costs far less at these
sizes."""


@dataclasses.dataclass(frozen=True)
class EpisodeConfig:
    """The whole configuration of one episode. `limits` overrides the planners' d_safe,
    dtheta_safe and z_safe."""

    limits: SafetyLimits = dataclasses.field(default_factory=default_limits)
    locomotion: LocomotionConfig = LocomotionConfig()
    global_planner: GlobalPlannerConfig = GlobalPlannerConfig(time_budget_s=_SAFETY_NET_S)
    local_planner: LocalPlannerConfig = LocalPlannerConfig(time_budget_s=_SAFETY_NET_S)
    sampling: SamplingConfig = SamplingConfig()
    sensor: SensorConfig = SensorConfig()
    gp: GPConfig = GPConfig(iterations_initial=_INITIAL_ITERATIONS, lr_hyper=_LR_HYPER,
                            max_fit_points=_FIT_POINTS, buckets_per_octave=_BUCKETS_PER_OCTAVE)
    backend: str = "pipm"
    """Simulator backend: a name in `sim.SIMULATORS`."""
    model_error: str = "default"
    """The model-error GP: "default" (the shipped model), "zero" (no deviation), or a path."""
    retrain_every: int = 20
    """Steps between retrains of the terrain GP; 0 retrains at each local waypoint."""
    max_steps: int = 2000
    """Step budget of the episode."""
    max_epochs: int = 1000
    """Planning-epoch budget of the episode."""
    target_shift_max_m: float = 0.5
    """How far a local target without room for the feet may move to a point that has it."""
    goal_radius_m: float = 0.3
    """The goal is reached when the robot's waypoint is this near it (the global planner's goal
    radius: nearer than that, LDA-G-RRT* has no waypoint left to give)."""

    def __post_init__(self) -> None:
        if self.retrain_every < 0:
            raise ConfigError("retrain_every must be non-negative")
        if not self.goal_radius_m > 0:
            raise ConfigError("goal_radius_m must be positive")
        if self.max_steps < 1 or self.max_epochs < 1:
            raise ConfigError("max_steps and max_epochs must be at least 1")

    def planners(self) -> tuple[GlobalPlannerConfig, LocalPlannerConfig]:
        """The planner configs with the limits in force."""
        return planners_under(self.limits, self.global_planner, self.local_planner)


EPOCH_COLUMNS = (
    "epoch", "steps", "n_train", "retrained", "fit_time_s", "predict_time_s", "global_plan_s",
    "local_plan_s", "psp_s", "sim_s", "env_error_sum_m", "env_error_mean_m", "env_std_m",
    "path_error_m2", "path_error_mean_abs_m", "path_std_m", "steps_walked", "global_status",
    "global_cone_factor", "local_status", "local_map",
)
"""Columns of epochs.csv, one row per planning epoch. The map of the epoch is the one measured;
`retrained` says it was fitted for this epoch (the first fit for epoch 0), and `fit_time_s` /
`predict_time_s` are what that fit and its grid prediction cost, plus the epoch's own foothold
predictions."""


class EpisodeResult(NamedTuple):
    """Everything an episode produced."""

    terrain: Terrain
    config: EpisodeConfig
    seed: int
    start: np.ndarray
    goal: np.ndarray
    reached_goal: bool
    reason: str
    epochs: list[dict[str, Any]]
    executed: list[dict[str, Any]]
    """One record per walked step (`sim.StepOutcome.record`) plus the GP prediction at its foothold."""
    com_path: np.ndarray
    """(s + 1, 3) achieved apex positions, the start first."""
    footholds: np.ndarray
    """(s, 3) achieved footholds x, y, true z."""
    samples_xy: np.ndarray
    """(n, 2) every observed location (prior and sensor)."""
    final_mean: np.ndarray
    """(cells,) the final map's mean at the grid nodes."""
    final_var: np.ndarray
    """(cells,) its latent variance."""
    metrics: dict[str, float]
    timings: dict[str, float]


def load_model_error(spec: str):
    """The model-error predictor named by `EpisodeConfig.model_error`."""
    if spec == "zero":
        return ZeroModelError()
    from ..model_error import default_model, load_model

    return default_model() if spec == "default" else load_model(Path(spec))


def _env_metrics(terrain: Terrain, mean: np.ndarray, var: np.ndarray) -> dict[str, float]:
    err = np.abs(mean - terrain.grid_heights())
    return {"env_error_sum_m": float(err.sum()), "env_error_mean_m": float(err.mean()),
            "env_std_m": float(np.mean(np.sqrt(np.maximum(var, 0.0))))}


def _path_metrics(z_true: np.ndarray, mean: np.ndarray, std: np.ndarray) -> dict[str, float]:
    if len(z_true) == 0:
        return {"path_error_m2": float("nan"), "path_error_mean_abs_m": float("nan"), "path_std_m": float("nan")}
    err = mean - z_true
    return {"path_error_m2": float(np.mean(err ** 2)), "path_error_mean_abs_m": float(np.mean(np.abs(err))),
            "path_std_m": float(np.mean(std))}


def _epoch_seed(seed: int, epoch: int) -> int:
    """A per-epoch simulator seed: the run seed's simulator stream, child `epoch`."""
    return int(seed_sequence(seed, "simulator").spawn(epoch + 1)[epoch].generate_state(1)[0])


class _Map:
    """The map in force: the GP's grid prediction as the planners' maps."""

    def __init__(self, terrain: Terrain, gp: TerrainGP, foot_offset_m: float) -> None:
        pred = gp.predict(terrain.grid_points())
        self.mean, self.var = np.asarray(pred.mean), np.asarray(pred.var)
        self.grid = GridMap.from_prediction(terrain, self.mean, self.var)
        self.foot = FootprintMap(self.grid, foot_offset_m)


def run_episode(terrain: Terrain, config: EpisodeConfig, seed: int, *,
                start: tuple[float, float, float] | None = None, goal: tuple[float, float] | None = None,
                model_error=None, on_epoch: Callable[[dict[str, Any]], None] | None = None,
                video: Path | None = None) -> EpisodeResult:
    """Run Algorithm 1 (see the module docstring). `model_error` overrides `config.model_error`;
    `on_epoch` hears each epoch's record as it ends (for progress bars); `video` (mujoco backend
    only) records the whole walk into one file, written when the episode ends."""
    t_start = time.perf_counter()
    start_a = np.asarray(start if start is not None else terrain.default_start, np.float64)
    goal_a = np.asarray(goal if goal is not None else terrain.default_goal, np.float64)
    predictor = model_error if model_error is not None else load_model_error(config.model_error)
    if video is not None and config.backend != "mujoco":
        raise ConfigError("a video needs the mujoco backend")
    simulator = make_simulator(config.backend, predictor, **({"video": video} if video is not None else {}))
    g_cfg, l_cfg = config.planners()
    loc = config.locomotion
    sensor = RangeSensor(terrain, config.sensor, rng(seed, "sensor"))
    global_rng, local_rng = rng(seed, "global_rrt"), rng(seed, "local_rrt")
    timings = {k: 0.0 for k in ("fit_s", "predict_s", "global_plan_s", "local_plan_s", "psp_s", "sim_s", "sense_s")}

    X0, y0 = prior_samples(terrain, config.sampling.samples, config.sampling.noise_std_m, seed)
    gp = TerrainGP(config.gp, terrain.extent_m, seed)
    gp.fit(X0, y0)
    current_map = _Map(terrain, gp, loc.lateral_foot_offset_m)
    samples = [X0]
    pending_X: list[np.ndarray] = []
    pending_y: list[np.ndarray] = []

    current = start_a.copy()
    velocity = loc.nominal_apex_velocity_m_s
    stance = loc.first_stance_foot
    steps, since_retrain = 0, 0
    epochs: list[dict[str, Any]] = []
    executed: list[dict[str, Any]] = []
    com_path = [np.array([*current[:2], np.nan])]
    footholds: list[np.ndarray] = []
    path_true: list[float] = []
    path_mean: list[float] = []
    path_std: list[float] = []
    reached, reason = False, ""
    retrained, refits = True, 0
    # The cost of the map each epoch plans on: the first fit for epoch 0, then each refit.
    map_fit_s, map_predict_s = gp.timings.fit_s, gp.timings.predict_s

    for epoch in range(config.max_epochs):
        row: dict[str, Any] = {"epoch": epoch, "steps": steps, "n_train": gp.n_train, "retrained": retrained,
                               **_env_metrics(terrain, current_map.mean, current_map.var)}
        gp_t = gp.timings
        t0 = time.perf_counter()
        goal_seen = current_map.foot.nearest_clear(goal_a, l_cfg.z_safe, config.target_shift_max_m)
        goal_seen = goal_a if goal_seen is None else goal_seen
        gplan, row["global_cone_factor"] = _plan_global(current_map.grid, current, goal_seen, g_cfg, global_rng)
        row["global_plan_s"] = time.perf_counter() - t0
        row["global_status"] = gplan.status.name
        outcome = _epoch_body(row, gplan, current, goal_seen, current_map, g_cfg, l_cfg, local_rng, predictor, config,
                              velocity, stance, steps, since_retrain, simulator, terrain, seed, epoch)
        ex, sp, failure = outcome
        if ex is not None:
            walked = ex.steps
            wp = plan_waypoints(sp)
            fx = np.array([s.foothold_m for s in walked]).reshape(-1, 3)
            if len(fx):
                pred = gp.predict(fx[:, :2])
                fmean, fstd = np.asarray(pred.mean), np.sqrt(np.maximum(np.asarray(pred.var), 0.0))
                for s, m_k, s_k in zip(walked, fmean, fstd):
                    executed.append({**s.record(), "epoch": epoch, "predicted_height_m": float(m_k),
                                     "predicted_std_m": float(s_k)})
                on_map = np.isfinite(fx[:, 2])  # a foot off the map has no true height to score
                path_true.extend(fx[on_map, 2].tolist())
                path_mean.extend(fmean[on_map].tolist())
                path_std.extend(fstd[on_map].tolist())
                footholds.extend(fx)
                com_path.extend(np.array([s.achieved_apex_m for s in walked]))
                t0 = time.perf_counter()
                Xs, ys = sensor.sense(np.array([s.achieved_apex_m[:2] for s in walked]))
                timings["sense_s"] += time.perf_counter() - t0
                pending_X.append(Xs)
                pending_y.append(ys)
                samples.append(Xs)
            steps += len(walked)
            since_retrain += len(walked)
            if failure is None and walked:
                last = walked[-1]
                k = last.index + 1
                current = np.array([wp[k, 0] + last.deviation_world_m[0], wp[k, 1] + last.deviation_world_m[1],
                                    wp[k, 2]])
                velocity = float(np.clip(last.achieved_apex_velocity_m_s, *loc.apex_velocity_range_m_s))
                stance = sp.foot[k]
            row["steps_walked"] = len(walked)
            row["sim_s"] = ex.wall_s
        row.update(_path_metrics(np.array(path_true), np.array(path_mean), np.array(path_std)))
        row["fit_time_s"] = map_fit_s if retrained else 0.0
        row["predict_time_s"] = (map_predict_s if retrained else 0.0) + gp.timings.predict_s - gp_t.predict_s
        for key in ("global_plan_s", "local_plan_s", "psp_s", "sim_s"):
            row.setdefault(key, 0.0)
            timings[key] += row[key]
        row.setdefault("steps_walked", 0)
        row.setdefault("local_status", None)
        row.setdefault("local_map", None)
        if failure == _AT_GOAL:
            reached, reason = True, f"reached the goal's nearest point with room for the feet in {steps} steps"
        elif failure is not None:
            reason = failure
        elif np.hypot(*(current[:2] - goal_seen)) <= config.goal_radius_m:
            reached, reason = True, f"reached the goal in {steps} steps"
        elif steps >= config.max_steps:
            reason = f"step budget of {config.max_steps} steps ran out"
        retrained = False
        if not reason and (config.retrain_every == 0 or since_retrain >= config.retrain_every):
            t_fit = gp.timings
            gp.add_and_retrain(np.vstack(pending_X) if pending_X else np.empty((0, 2)),
                               np.concatenate(pending_y) if pending_y else np.empty(0))
            pending_X, pending_y = [], []
            current_map = _Map(terrain, gp, loc.lateral_foot_offset_m)
            since_retrain, retrained, refits = 0, True, refits + 1
            map_fit_s = gp.timings.fit_s - t_fit.fit_s
            map_predict_s = gp.timings.predict_s - t_fit.predict_s
        epochs.append({c: row.get(c) for c in EPOCH_COLUMNS})
        if on_epoch is not None:
            on_epoch(epochs[-1])
        if reason:
            break
    else:
        reason = f"epoch budget of {config.max_epochs} planning epochs ran out"

    if video is not None:
        simulator.close_video()
    timings["fit_s"] = gp.timings.fit_s
    timings["predict_s"] = gp.timings.predict_s
    timings["compile_s"] = gp.timings.compile_s
    timings["total_s"] = time.perf_counter() - t_start
    metrics = {**_path_metrics(np.array(path_true), np.array(path_mean), np.array(path_std)),
               **_env_metrics(terrain, current_map.mean, current_map.var),
               "steps": steps, "epochs": len(epochs),
               # retrain_every = 0 retrains at each local waypoint: report the cadence that gave
               "retrain_every_steps": config.retrain_every if config.retrain_every > 0
               else (steps / refits if refits else float("nan")),
               "retrains": refits,
               "mean_abs_deviation_m": float(np.mean([abs(e["lateral_deviation_m"]) for e in executed]))
               if executed else float("nan"),
               "total_time_s": timings["total_s"]}
    return EpisodeResult(terrain, config, seed, start_a, goal_a, reached, reason, epochs, executed,
                         np.array(com_path), np.array(footholds).reshape(-1, 3), np.vstack(samples),
                         current_map.mean, current_map.var, metrics, timings)


def can_leave(grid: GridMap, pose: np.ndarray, config: GlobalPlannerConfig, rays: int = _LEAVE_RAYS) -> bool:
    """Whether LDA-G-RRT* can place a first vertex from `pose` (x, y, theta): some ray of length
    d_step at a heading within +-dtheta_safe of theta (`rays` of them, evenly spread) lies on the
    map at or below z_safe all along (sampled every `_LEAVE_STEP_M`)."""
    angles = pose[2] + np.linspace(-config.dtheta_safe, config.dtheta_safe, rays)
    r = np.arange(1, int(np.ceil(config.d_step / _LEAVE_STEP_M)) + 1) * (config.d_step / np.ceil(config.d_step / _LEAVE_STEP_M))
    pts = pose[:2] + r[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)[:, None, :]
    inside = grid.contains(pts)
    ok = inside & (grid.height(np.where(inside[..., None], pts, pose[:2])) <= config.z_safe)
    return bool(np.any(np.all(ok, axis=1)))


def _last_pose_to_leave(grid: GridMap, path: np.ndarray, n_walk: int, config: GlobalPlannerConfig) -> int:
    """The most steps, at most n_walk, after which the robot can still leave its pose
    (`can_leave`): a walk that ends facing an obstacle nearer than d_step leaves the next global
    plan no first vertex inside its safety barriers. n_walk when no pose qualifies."""
    for k in range(n_walk, 0, -1):
        if can_leave(grid, path[k], config):
            return k
    return n_walk


def _plan_global(grid: GridMap, current: np.ndarray, goal: np.ndarray, config: GlobalPlannerConfig,
                 generator: np.random.Generator):
    """LDA-G-RRT* with its iteration budget, run again with `_GLOBAL_RETRY_FACTOR` times the budget
    when that did not reach the goal (APPROXIMATE) or did not leave the start (TIMEOUT); when its
    tree cannot leave the start inside the safety barriers (INFEASIBLE by stall: the robot faces
    ground the retrained map now marks untraversable), run again with the barriers' half-angle
    widened by each factor of `_CONE_WIDENING` in turn. The local planner still turns at most
    dtheta_safe a step, so a wider cone only lets the global path bend sooner. Returns
    (plan, the cone factor used)."""
    gplan = plan_global(grid, current, goal, config, rng=generator)
    if gplan.status in (PlannerStatus.APPROXIMATE, PlannerStatus.TIMEOUT):
        bigger = dataclasses.replace(config, iterations=config.iterations * _GLOBAL_RETRY_FACTOR)
        gplan = plan_global(grid, current, goal, bigger, rng=generator)
    factor = 1.0
    for widen in _CONE_WIDENING:
        if not (gplan.status is PlannerStatus.INFEASIBLE and gplan.result.terminated_by == "stall"):
            break
        factor = widen
        wider = dataclasses.replace(config, dtheta_safe=min(config.dtheta_safe * widen, _MAX_CONE_RAD))
        gplan = plan_global(grid, current, goal, wider, rng=generator)
    return gplan, factor


def _epoch_body(row, gplan, current, goal, current_map, g_cfg, l_cfg, local_rng, predictor, config, velocity, stance,
                steps, since_retrain, simulator, terrain, seed, epoch) -> tuple[Execution | None, Any, str | None]:
    """Plan locally and walk one epoch. Returns (execution, step plan, failure or None)."""
    if gplan.status is not PlannerStatus.EXACT:
        return None, None, global_failure_message(gplan.result, current, goal)
    waypoint = gplan.reachable_local_waypoint(current, l_cfg.d_safe, l_cfg.dtheta_safe)
    if waypoint is None:
        return None, None, "the global plan has no local waypoint beyond the robot"
    target = current_map.foot.nearest_clear(waypoint, l_cfg.z_safe, config.target_shift_max_m)
    if target is None:
        return None, None, f"local target ({waypoint[0]:.2f}, {waypoint[1]:.2f}) has no room for the feet"
    if np.hypot(*(target - current[:2])) <= l_cfg.goal_radius_m:
        # Already at the target: only the goal's own foot-room point can be left (every other
        # local waypoint lies beyond the robot), so the robot stands as near the goal as its feet allow.
        return None, None, _AT_GOAL if np.hypot(*(waypoint - goal)) <= config.goal_radius_m else \
            f"the robot stands at local target ({target[0]:.2f}, {target[1]:.2f}) with no other waypoint ahead"
    t0 = time.perf_counter()
    local_cfg = dataclasses.replace(l_cfg, first_foot=stance)
    lplan = plan_local(current_map.foot, current, target, local_cfg, rng=local_rng, uncertainty=current_map.grid,
                       model_error=predictor)
    row["local_map"] = "footprint"
    if lplan.status is PlannerStatus.INVALID_START:
        # The retrained map puts ground above z_safe within a foot's offset of where the robot
        # stands: it stands there all the same, so it plans its way out on the centre-line map.
        lplan = plan_local(current_map.grid, current, target, local_cfg, rng=local_rng,
                           uncertainty=current_map.grid, model_error=predictor)
        row["local_map"] = "centre line"
    row["local_plan_s"] = time.perf_counter() - t0
    row["local_status"] = lplan.status.name
    if lplan.chosen_index is None or lplan.status not in (PlannerStatus.EXACT, PlannerStatus.APPROXIMATE) \
            or len(lplan.path) < 2:
        return None, None, f"local plan to ({target[0]:.2f}, {target[1]:.2f}) ended {lplan.status.name}"
    t0 = time.perf_counter()
    sp = plan_steps(lplan.path, lambda xs, ys: current_map.grid.height(np.stack([xs, ys], axis=-1)),
                    config.locomotion, limits=config.limits, initial_apex_velocity_m_s=velocity,
                    first_stance=stance)
    row["psp_s"] = time.perf_counter() - t0
    n_walk = len(lplan.path) - 1
    if config.retrain_every > 0:
        n_walk = min(n_walk, config.retrain_every - since_retrain)
    n_walk = max(1, min(n_walk, config.max_steps - steps))
    n_walk = _last_pose_to_leave(current_map.grid, lplan.path, n_walk, g_cfg)
    ex = simulator.execute(sp, terrain, seed=_epoch_seed(seed, epoch), limits=config.limits, max_steps=n_walk)
    failure = None
    if not ex.steps:
        failure = "the simulator walked no step"
    elif not ex.steps[-1].ok:
        bad = ex.steps[-1]
        failure = ("fell: " if bad.fell else "untraversable: ") + bad.reason
    return ex, sp, failure


def episode_record(result: EpisodeResult) -> dict[str, Any]:
    """The JSON record of an episode (run.json)."""
    t = result.terrain
    return {
        "outcome": {"reached_goal": result.reached_goal, "reason": result.reason},
        "kernel": result.config.gp.kernel,
        "backend": result.config.backend,
        "terrain": {"name": t.name, "source": t.source, "grid": list(t.shape), "extent_m": list(t.extent_m)},
        "seed": result.seed,
        "start": result.start.tolist(), "goal": result.goal.tolist(),
        "steps": int(result.metrics["steps"]),
        "total_time_s": result.timings["total_s"],
        "metrics": result.metrics,
        "timings": result.timings,
        "epochs": result.epochs,
        "executed": result.executed,
        "config": to_dict(result.config),
        **provenance(),
    }


SUMMARY_COLUMNS = (
    "kernel", "terrain", "seed", "backend", "reached_goal", "reason", "steps", "total_time_s",
    "retrain_every_steps", "path_error_m2", "path_error_mean_abs_m", "path_std_m", "env_error_sum_m",
    "env_error_mean_m", "env_std_m", "fit_time_s", "predict_time_s", "epochs", "mean_abs_deviation_m",
)
"""Columns of one run's CSV row, units in the names."""


def summary_row(record: dict[str, Any]) -> dict[str, Any]:
    """One flat row (`SUMMARY_COLUMNS`) of a run record (`episode_record`)."""
    m, t = record["metrics"], record["timings"]
    return {
        "kernel": record["kernel"], "terrain": record["terrain"]["name"], "seed": record["seed"],
        "backend": record["backend"], "reached_goal": record["outcome"]["reached_goal"],
        "reason": record["outcome"]["reason"], "steps": record["steps"], "total_time_s": record["total_time_s"],
        "retrain_every_steps": m["retrain_every_steps"], "path_error_m2": m["path_error_m2"],
        "path_error_mean_abs_m": m["path_error_mean_abs_m"], "path_std_m": m["path_std_m"],
        "env_error_sum_m": m["env_error_sum_m"], "env_error_mean_m": m["env_error_mean_m"],
        "env_std_m": m["env_std_m"], "fit_time_s": t["fit_s"], "predict_time_s": t["predict_s"],
        "epochs": m["epochs"], "mean_abs_deviation_m": m["mean_abs_deviation_m"],
    }


def _csv_text(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_episode(result: EpisodeResult, out_dir: Path) -> list[Path]:
    """Write run.json, epochs.csv and run.png into `out_dir`, all or nothing."""
    from ..report.run_figure import run_figure

    with staged_dir(out_dir) as stage:
        write_json_atomic(stage / "run.json", episode_record(result))
        with atomic_file(stage / "epochs.csv") as tmp:
            tmp.write_text(_csv_text(result.epochs, EPOCH_COLUMNS))
        run_figure(result, stage / "run.png")
    return [Path(out_dir) / name for name in ("run.json", "epochs.csv", "run.png")]
