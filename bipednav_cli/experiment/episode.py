"""`bipednav simulate`: the paper's Algorithm 1, from start to goal on an unknown terrain.

One episode runs the navigation loop (`navigation.navigate`) with the simulator as its walker
(`walkers.SimulatorWalker`) and this module's `EpisodeLearner`:
1. the range sensor samples around the start, and the terrain GP is fitted to those samples and
   the prior (`sampling.samples` random grid nodes) and predicted at the grid nodes: the map
   in force (`navigation.MapInForce`);
2. each planning epoch plans globally and locally on it and walks the phase-space plan on the
   TRUE terrain, at most up to the next retrain (`retrain_every` steps; 0: the whole local plan,
   retraining at each local waypoint as the paper does), and retrains early when the walk
   stopped before a foothold its own footholds showed to be too high or the map could not
   confirm (`Walk.stopped`);
3. after every step the range sensor takes its samples around the robot; at each retrain the GP
   conditions on the new samples, refits its hyperparameters (warm-started) and predicts the
   grid again, with the footholds stood on known traversable (`MapInForce`);
until the loop's verdict: the goal reached, a fall or an untraversable foothold, a planner
failure, or a budget spent (each run's outcome category, `records.OUTCOMES`).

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
from ..gp.regressor import TerrainGP
from ..outputs import atomic_file, staged_dir, write_json_atomic
from ..provenance import provenance
from ..records import EPOCHS_CSV, RUN_JSON, RUN_PNG
from ..seeding import rng
from ..sensing import RangeSensor, SensorConfig
from ..sim import SIMULATORS, capable_backends, check_backend_options, make_simulator
from ..terrain import Terrain
from .mapping import prior_samples
from . import navigation
from .navigation import EpochPlan, NavigationConfig, Navigator, RobotState, navigate
from .world import MapInForce
from .walkers import SimulatorWalker


@dataclasses.dataclass(frozen=True)
class EpisodeConfig(NavigationConfig):
    """The whole configuration of one episode: the navigation loop's (`NavigationConfig`) and
    the walk's, the sensor's and the retraining's."""

    sensor: SensorConfig = SensorConfig()
    backend: str = "pipm"
    """Simulator backend: a name in `sim.SIMULATORS`."""
    model_error: str = "default"
    """The model-error GP: "default" (the shipped one, learnt from the MuJoCo biped), "pipm" (the
    shipped one learnt from the exact point mass), "zero" (no deviation), or a path."""
    retrain_every: int = 20
    """Steps between retrains of the terrain GP; 0 retrains at each local waypoint."""
    max_steps: int = 2000
    """Step budget of the episode."""
    map_window_m: float | None = 20.0
    """Each retrain predicts the map again only within this distance of the robot (the square of
    half-side map_window_m around it) and keeps the rest of its last prediction; None: the whole
    map (the paper). Our addition, so that a retrain's cost follows the ground near the robot,
    not the size of the map: at 20 m no map of the paper's size reaches past it, so those runs
    predict everything, as before."""
    map_data_margin_m: float = 5.0
    """The window's posterior conditions on the observations within map_window_m plus this of
    the robot (`TerrainGP.condition_within`): ten of the Attentive Kernel's widest lengthscale
    (0.5 m), beyond which an observation changes a prediction in the window by nothing visible."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.retrain_every < 0:
            raise ConfigError("retrain_every must be non-negative")
        if self.max_steps < 1:
            raise ConfigError("max_steps must be at least 1")
        if self.map_window_m is not None and not self.map_window_m > 0:
            raise ConfigError("map_window_m must be positive (or None for the whole map)")
        if not self.map_data_margin_m >= 0:
            raise ConfigError("map_data_margin_m must be non-negative")


def mean_abs_deviation_m(executed: list[dict]) -> float:
    """The mean |Delta y| over the executed steps that have one (a step the robot fell on, or
    one that never reached its apex, has none: its record holds None or NaN); NaN when none has."""
    dy = [abs(float(e["lateral_deviation_m"])) for e in executed if e["lateral_deviation_m"] is not None]
    dy = [d for d in dy if np.isfinite(d)]
    return float(np.mean(dy)) if dy else float("nan")


def ineffective_rules(config: EpisodeConfig) -> dict[str, str]:
    """`navigation.ineffective_rules`, and `max_retraces` with a backend that cannot walk backward."""
    rules = navigation.ineffective_rules(config)
    if not SIMULATORS.get(config.backend).walks_backward:
        rules["max_retraces"] = (f"with backend {config.backend} (it cannot walk backward; "
                                 f"only {' and '.join(capable_backends('walks_backward'))} can)")
    return rules


EPOCH_COLUMNS = (
    "epoch", "steps", "n_train", "retrained", "fit_time_s", "predict_time_s", "global_plan_s",
    "local_plan_s", "psp_s", "sim_s", "env_error_sum_m", "env_error_mean_m", "env_std_m",
    "path_error_m2", "path_error_mean_abs_m", "path_std_m", "steps_walked", "global_status",
    "global_kept", "global_cone_factor", "global_map", "local_status", "local_map", "recovery", "foothold_stop",
    "looked", "goal_approach", "blocked_by",
)
"""Columns of epochs.csv, one row per planning epoch. The map of the epoch is the one measured;
`retrained` says it was fitted for this epoch (the first fit for epoch 0), and `fit_time_s` /
`predict_time_s` are what that fit and its grid prediction cost, plus the epoch's own foothold
predictions. `global_kept` says the global plan is the last epoch's route, kept (`keep_route`);
`foothold_stop` that the walk stopped before a planned foothold its own footholds showed to be
too high (`MapInForce.walkable_steps`), a look showed to be too high, or the phase-space plan
could not confirm below z_safe, which makes a retrain due; `looked` how many of the sensor's look
samples at the foothold it stopped before (or, standing, at the first foothold of a plan it could
not start) enter the map, which makes a retrain due as well; `goal_approach` that the epoch
planned to a point near the goal, the map leaving the goal itself no room for the feet
(`goal_approach_m`); `blocked_by` why the robot could not go on as planned (what cornered it, also
in an epoch that walked back, or the reason its plan's first step was infeasible), empty when it
did."""


class EpisodeResult(NamedTuple):
    """Everything an episode produced."""

    terrain: Terrain
    config: EpisodeConfig
    seed: int
    start: np.ndarray
    goal: np.ndarray
    reached_goal: bool
    reason: str
    category: str
    """The run's outcome, a key of `records.OUTCOMES`."""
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


def env_metrics(terrain: Terrain, mean: np.ndarray, var: np.ndarray) -> dict[str, float]:
    """Over the n grid cells: env_error_sum_m = sum_i |mu_i - z_i|, env_error_mean_m = that / n,
    env_std_m = mean_i sigma_i."""
    err = np.abs(mean - terrain.grid_heights())
    return {"env_error_sum_m": float(err.sum()), "env_error_mean_m": float(err.mean()),
            "env_std_m": float(np.mean(np.sqrt(np.maximum(var, 0.0))))}


def path_metrics(z_true: np.ndarray, mean: np.ndarray, std: np.ndarray) -> dict[str, float]:
    """Over the footholds k: path_error_m2 = mean_k (mu_k - z_k)^2, path_error_mean_abs_m =
    mean_k |mu_k - z_k|, path_std_m = mean_k sigma_k (NaN without a foothold)."""
    if len(z_true) == 0:
        return {"path_error_m2": float("nan"), "path_error_mean_abs_m": float("nan"), "path_std_m": float("nan")}
    err = mean - z_true
    return {"path_error_m2": float(np.mean(err ** 2)), "path_error_mean_abs_m": float(np.mean(np.abs(err))),
            "path_std_m": float(np.mean(std))}


class EpisodeLearner:
    """The episode's part of the loop (`navigation.Learner`): the range sensor around each
    walked apex, the footholds scored against the map in force before their samples reach it,
    and a retrain (conditioning on the new samples, warm-started refit, new grid prediction)
    every `retrain_every` steps (0: after every epoch)."""

    def __init__(self, terrain: Terrain, config: EpisodeConfig, sensor: RangeSensor, gp: TerrainGP,
                 world: MapInForce, prior_X: np.ndarray, start: np.ndarray) -> None:
        self.terrain, self.config, self.gp, self.world = terrain, config, gp, world
        self.sensor = sensor
        self.samples = [prior_X]
        self.pending_X: list[np.ndarray] = []
        self.pending_y: list[np.ndarray] = []
        self.since_retrain = 0
        self.retrained, self.refits = True, 0
        # The cost of the map each epoch plans on: the first fit for epoch 0, then each refit.
        self.map_fit_s, self.map_predict_s = gp.timings.fit_s, gp.timings.predict_s
        self.executed: list[dict[str, Any]] = []
        self.com_path = [np.array([*start[:2], np.nan])]
        self.footholds: list[np.ndarray] = []
        self.foothold_means: list[float] = []  # the map's mean at each foothold when the foot landed
        self.known_safe = stance_footholds(terrain, start, config.locomotion.lateral_foot_offset_m)
        self.path_true: list[float] = []
        self.path_mean: list[float] = []
        self.path_std: list[float] = []
        self.sense_s = 0.0
        self.rows: list[dict[str, Any]] = []
        self._gp_at_begin = gp.timings

    def budget(self) -> int | None:
        """retrain_every minus the steps walked since the last retrain; None for 0."""
        every = self.config.retrain_every
        return every - self.since_retrain if every > 0 else None

    def begin(self, epoch: int) -> dict[str, Any]:
        """The map's size and scores before the epoch plans on it."""
        self._gp_at_begin = self.gp.timings
        return {"n_train": self.gp.n_train, "retrained": self.retrained,
                **env_metrics(self.terrain, self.world.mean, self.world.var)}

    def observe(self, epoch: EpochPlan, row: dict[str, Any]) -> None:
        """Score the walk's footholds on the map in force, sense around its apexes."""
        walk = epoch.walk
        if walk is not None and walk.execution is not None:
            walked = walk.execution.steps
            fx = np.array([s.foothold_m for s in walked]).reshape(-1, 3)
            if len(fx):
                pred = self.gp.predict(fx[:, :2])
                fmean, fstd = np.asarray(pred.mean), np.sqrt(np.maximum(np.asarray(pred.var), 0.0))
                for s, m_k, s_k in zip(walked, fmean, fstd):
                    self.executed.append({**s.record(), "epoch": epoch.index, "predicted_height_m": float(m_k),
                                          "predicted_std_m": float(s_k)})
                on_map = np.isfinite(fx[:, 2])  # a foot off the map has no true height to score
                self.path_true.extend(fx[on_map, 2].tolist())
                self.path_mean.extend(fmean[on_map].tolist())
                self.path_std.extend(fstd[on_map].tolist())
                self.footholds.extend(fx)
                self.foothold_means.extend(fmean.tolist())
                self.com_path.extend(np.array([s.achieved_apex_m for s in walked]))
                t0 = time.perf_counter()
                Xs, ys = self.sensor.sense(np.array([s.achieved_apex_m[:2] for s in walked]))
                self.sense_s += time.perf_counter() - t0
                self.pending_X.append(Xs)
                self.pending_y.append(ys)
                self.samples.append(Xs)
            self.since_retrain += len(walked)
        if epoch.looked is not None:
            X, z = epoch.looked
            seen = np.isfinite(z)
            self.pending_X.append(X[seen])
            self.pending_y.append(z[seen])
            self.samples.append(X[seen])
        row.update(self.path_scores())

    def path_scores(self) -> dict[str, float]:
        """`path_metrics` over every foothold so far."""
        return path_metrics(np.array(self.path_true), np.array(self.path_mean), np.array(self.path_std))

    def finish(self, row: dict[str, Any], ending: bool) -> MapInForce | None:
        """The epoch's fit and prediction cost; the retrain when one is due and the run goes on."""
        row["fit_time_s"] = self.map_fit_s if self.retrained else 0.0
        row["predict_time_s"] = ((self.map_predict_s if self.retrained else 0.0)
                                 + self.gp.timings.predict_s - self._gp_at_begin.predict_s)
        self.retrained = False
        new_world = None
        due = self.config.retrain_every == 0 or self.since_retrain >= self.config.retrain_every
        if not ending and (due or row.get("foothold_stop") or row.get("looked")):
            before = self.gp.timings
            data_box = map_window(self.terrain, self.com_path[-1][:2],
                                  None if self.config.map_window_m is None
                                  else self.config.map_window_m + self.config.map_data_margin_m)
            self.gp.condition_within(data_box)
            self.gp.add_and_retrain(np.vstack(self.pending_X) if self.pending_X else np.empty((0, 2)),
                                    np.concatenate(self.pending_y) if self.pending_y else np.empty(0))
            self.pending_X, self.pending_y = [], []
            stood = np.column_stack([np.array(self.footholds).reshape(-1, 3), self.foothold_means])
            known = np.vstack([np.column_stack([self.known_safe, np.full(len(self.known_safe), np.nan)]), stood])
            window = map_window(self.terrain, self.com_path[-1][:2], self.config.map_window_m)
            new_world = self.world = predict_map(self.terrain, self.gp, self.config, known,
                                                 window=window, previous=self.world)
            self.since_retrain, self.retrained, self.refits = 0, True, self.refits + 1
            self.map_fit_s = self.gp.timings.fit_s - before.fit_s
            self.map_predict_s = self.gp.timings.predict_s - before.predict_s
        self.rows.append({c: row.get(c) for c in EPOCH_COLUMNS})
        return new_world


def stance_footholds(terrain: Terrain, start: np.ndarray, foot_offset_m: float) -> np.ndarray:
    """(2, 3): where the robot's two feet stand at the start, x_s +- F (-sin theta, cos theta),
    with the ground height under each: it stands there, so that ground is known traversable."""
    left = np.array([-np.sin(start[2]), np.cos(start[2])])
    feet = np.stack([start[:2] + foot_offset_m * left, start[:2] - foot_offset_m * left])
    return np.column_stack([feet, terrain.height(feet)])


def map_window(terrain: Terrain, centre_xy: np.ndarray,
               half_side_m: float | None) -> tuple[float, float, float, float] | None:
    """The square (x_min, x_max, y_min, y_max) of half-side `half_side_m` around `centre_xy`
    (moved onto the terrain's extent first: an apex a foot past the edge is still beside the
    map), or None when it holds the whole of the extent (or `half_side_m` is None): always so
    for a half-side at least the map's larger side."""
    if half_side_m is None:
        return None
    x0, x1, y0, y1 = terrain.extent_m
    cx = min(max(float(centre_xy[0]), x0), x1)
    cy = min(max(float(centre_xy[1]), y0), y1)
    box = (cx - half_side_m, cx + half_side_m, cy - half_side_m, cy + half_side_m)
    if box[0] <= x0 and box[1] >= x1 and box[2] <= y0 and box[3] >= y1:
        return None
    return box


def predict_map(terrain: Terrain, gp: TerrainGP, config: NavigationConfig,
                known_safe: np.ndarray | None = None, *, window: tuple[float, float, float, float] | None = None,
                previous: MapInForce | None = None) -> MapInForce:
    """The GP's prediction at the grid nodes as the map in force, the footholds stood on
    `known_safe` (`MapInForce`). With a `window` (x_min, x_max, y_min, y_max) and a `previous`
    map, only the nodes inside the window are predicted again; the others keep `previous`'s mean
    and variance."""
    points = terrain.grid_points()
    if window is None or previous is None:
        pred = gp.predict(points)
        mean, var = pred.mean, pred.var
    else:
        x0, x1, y0, y1 = window
        inside = (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)
        mean, var = np.array(previous.mean, copy=True), np.array(previous.var, copy=True)
        if inside.any():
            pred = gp.predict(points[inside])
            mean[inside], var[inside] = pred.mean, pred.var
    return MapInForce.from_prediction(terrain, mean, var, config.locomotion.lateral_foot_offset_m,
                                      config.traversability, known_safe)


def run_episode(terrain: Terrain, config: EpisodeConfig, seed: int, *,
                start: tuple[float, float, float] | None = None, goal: tuple[float, float] | None = None,
                model_error=None, on_epoch: Callable[[dict[str, Any]], None] | None = None,
                video: Path | None = None) -> EpisodeResult:
    """Run Algorithm 1 (see the module docstring). `model_error` overrides `config.model_error`;
    `on_epoch` hears each epoch's record as it ends (for progress bars); `video` (a backend that
    records one) records the whole walk into one file, written when the episode ends."""
    from ..model_error import load_predictor

    t_start = time.perf_counter()
    start_a = np.asarray(start if start is not None else terrain.default_start, np.float64)
    goal_a = np.asarray(goal if goal is not None else terrain.default_goal, np.float64)
    check_backend_options(config.backend, video=video)
    predictor = model_error if model_error is not None else load_predictor(config.model_error)
    simulator = make_simulator(config.backend, predictor, **({"video": video} if video is not None else {}))
    limits = config.safety_limits()
    loc = config.locomotion

    # The robot senses where it stands before its first plan, as after every step.
    sensor = RangeSensor(terrain, config.sensor, rng(seed, "sensor"), rng(seed, "look"))
    X0, y0 = prior_samples(terrain, config.sampling, seed)
    Xs, ys = sensor.sense(start_a[None, :2])
    X0, y0 = np.vstack([X0, Xs]), np.concatenate([y0, ys])
    gp = TerrainGP(config.gp, terrain.extent_m, seed)
    gp.fit(X0, y0)
    world = predict_map(terrain, gp, config, stance_footholds(terrain, start_a, loc.lateral_foot_offset_m))
    learner = EpisodeLearner(terrain, config, sensor, gp, world, X0, start_a)
    walker = SimulatorWalker(simulator, terrain, limits, seed, loc,
                             walks_backward=SIMULATORS.get(config.backend).walks_backward)
    navigator = Navigator(config, goal_a, walker, global_rng=rng(seed, "global_rrt"),
                          local_rng=rng(seed, "local_rrt"), model_error=predictor, max_steps=config.max_steps,
                          look=navigation.Look(sensor.look, sensor.look_std_m) if config.sensor.look_samples else None)
    hear = None if on_epoch is None else (lambda ep, row: on_epoch(learner.rows[-1]))
    try:
        nav = navigate(navigator, RobotState.at_start(start_a, loc), world, learner=learner, on_epoch=hear)
    finally:
        if video is not None:
            simulator.close_video()
    timings = {key: float(sum(r[key] or 0.0 for r in learner.rows))
               for key in ("global_plan_s", "local_plan_s", "psp_s", "sim_s")}
    timings = {"fit_s": gp.timings.fit_s, "predict_s": gp.timings.predict_s, **timings, "sense_s": learner.sense_s,
               "compile_s": gp.timings.compile_s, "total_s": time.perf_counter() - t_start}
    executed = learner.executed
    metrics = {**learner.path_scores(), **env_metrics(terrain, learner.world.mean, learner.world.var),
               "steps": nav.robot.steps, "epochs": len(learner.rows),
               # retrain_every = 0 retrains at each local waypoint: report the cadence that gave
               "retrain_every_steps": config.retrain_every if config.retrain_every > 0
               else (nav.robot.steps / learner.refits if learner.refits else float("nan")),
               "retrains": learner.refits,
               "mean_abs_deviation_m": mean_abs_deviation_m(executed),
               "total_time_s": timings["total_s"]}
    return EpisodeResult(terrain, config, seed, start_a, goal_a, nav.reached_goal, nav.reason, nav.category, learner.rows,
                         executed, np.array(learner.com_path), np.array(learner.footholds).reshape(-1, 3),
                         np.vstack(learner.samples), learner.world.mean, learner.world.var, metrics, timings)


def episode_record(result: EpisodeResult) -> dict[str, Any]:
    """The JSON record of an episode (run.json)."""
    t = result.terrain
    return {
        "outcome": {"reached_goal": result.reached_goal, "category": result.category, "reason": result.reason},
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
        "config": to_dict(result.config.resolved()),
        **provenance(),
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
        write_json_atomic(stage / RUN_JSON, episode_record(result))
        with atomic_file(stage / EPOCHS_CSV) as tmp:
            tmp.write_text(_csv_text(result.epochs, EPOCH_COLUMNS))
        run_figure(result, stage / RUN_PNG)
    return [Path(out_dir) / name for name in (RUN_JSON, EPOCHS_CSV, RUN_PNG)]
